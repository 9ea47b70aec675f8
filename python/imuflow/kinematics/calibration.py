"""Sensor-to-segment calibration: static poses, the hinge axis (Seel et al. 2014), the
relative heading (Laidig et al. 2019) and the filters' orientations per sensor — a face over
the core's ``kinematics::calibration``."""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from imuflow import _core, rotation
from imuflow._arrays import F64, as_float, as_instance, as_real, as_rows
from imuflow.errors import DTypeError, ImuflowError, ImuflowWarning, ShapeError
from imuflow.kinematics.angles import arm_kinematics, joint_angles, segment_from_angles  # noqa: F401  (arm_kinematics: examples)
from imuflow.kinematics.model import _ID, JOINTS, SEGMENTS, ArmModel, _model, _quats, _side, _window
from imuflow.kinematics.simulation import simulate_arm  # noqa: F401  (docstring examples)
from imuflow.recording import Recording

N_POSE = {"shoulder": (0.0, 0.0, 0.0), "elbow": (0.0, 0.0, float(np.pi / 2)), "wrist": (0.0, 0.0, 0.0)}
"""The N-pose: arms hanging, elbows extended, thumbs forward (pronation 90°)."""
T_POSE = {
    "shoulder": (0.0, float(np.pi / 2), 0.0),
    "elbow": (0.0, 0.0, float(np.pi / 2)),
    "wrist": (0.0, 0.0, 0.0),
}
"""The T-pose: arms abducted to horizontal, elbows extended, palms down."""


def pose_segments(pose: str | Mapping[str, ArrayLike] = "n", side: str = "right") -> dict[str, F64]:
    """Each segment's orientation relative to the trunk's anatomical frame in a pose:
    ``"n"`` (:data:`N_POSE`), ``"t"`` (:data:`T_POSE`) or joint angles (rad) per joint
    (``{"shoulder": (plane, elevation, axial), "elbow": ..., "wrist": ...}``; a joint left
    out is at zero).

    >>> np.round(pose_segments("t")["upper_arm"], 6)
    array([ 0.707107, -0.707107,  0.      ,  0.      ])
    """
    if isinstance(pose, str):
        p = pose.lower()
        if p not in ("n", "t"):
            raise ImuflowError(f'Expected `pose` to be "n", "t" or joint angles per joint, got {pose!r}.')
        angles: Mapping[str, ArrayLike] = N_POSE if p == "n" else T_POSE
    elif not isinstance(pose, Mapping):
        raise DTypeError(
            f'Expected `pose` to be "n", "t" or joint angles per joint, got {type(pose).__name__}.'
        )
    else:
        angles = pose
        bad = set(angles) - set(JOINTS)
        if bad:
            raise ImuflowError(f"Unknown joints in `pose`: {sorted(bad)}; expected some of {list(JOINTS)}.")
    s = _side(side)
    out = {"trunk": _ID.copy()}
    prox = _ID
    for seg, joint in (("upper_arm", "shoulder"), ("forearm", "elbow"), ("hand", "wrist")):
        a = angles.get(joint, (0.0, 0.0, 0.0))
        prox = segment_from_angles(joint, prox, np.reshape(as_float(a, f"pose[{joint!r}]"), (1, 3)), side=s)[
            0
        ]
        out[seg] = prox
    return out


def upright_trunk(forward: ArrayLike) -> F64:
    """The upright trunk frame facing the horizontal part of ``forward`` (global, ENU).

    >>> np.round(rotation.rotate(upright_trunk([1.0, 0.0, 0.0]), [0.0, 0.0, 1.0]), 12)  # Z: right
    array([ 0., -1.,  0.])
    """
    return _core.kin_upright(as_float(forward, "forward").ravel())[0]


@dataclass
class HingeAxis:
    """A hinge axis in two sensors' frames (:func:`hinge_axis`): unit ``j1``, ``j2`` (3,),
    residual ``rms`` (rad/s), ``observability`` (0–1) and the ``samples`` used."""

    j1: F64
    j2: F64
    rms: float
    observability: float
    samples: int


@dataclass
class Calibration:
    """Mountings (sensor → segment) per segment and how they were found.

    Attributes
    ----------
    mounts : dict of (4,)
        ``m`` per segment: ``q_segment = q_sensor ⊗ m*``.
    spread : dict of float
        The orientation spread (rad) of each sensor over the still window.
    forward : (3,)
        The facing direction used (global).
    method : str
        ``"static"``, ``"functional"`` (:func:`calibrate_functional`) or ``"static+functional"``
        (:func:`calibrate`: the joints' axes from the movement, the zero from the pose).
    hinge : HingeAxis or None
        The elbow's hinge fit (functional calibration).
    pose : dict of (4,)
        The pose's segment orientations relative to the trunk.
    headings : dict of float
        Per segment, a heading correction ``h`` (rad) of its sensor's reference frame (rotation
        about global ``z``): ``q_segment = Rz(h) ⊗ q_sensor ⊗ m*``. 0 (absent) for a static
        calibration, which absorbs the heading in the mounting.
    axes : dict of ElbowAxis
        The functional fits used, per joint (``"elbow"``: :func:`elbow_axis`).
    notes : list of str
        What :func:`calibrate` did and why (a fallback, a poor movement).
    """

    mounts: dict[str, F64]
    spread: dict[str, float]
    forward: F64
    method: str = "static"
    hinge: HingeAxis | None = None
    pose: dict[str, F64] = field(default_factory=dict)
    headings: dict[str, float] = field(default_factory=dict)
    axes: dict[str, ElbowAxis] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def segments(self, sensors: Mapping[str, ArrayLike]) -> dict[str, F64]:
        """Segment orientations ``Rz(h) ⊗ q_sensor ⊗ m*`` from sensor orientations (each
        ``(N, 4)``). Without a trunk sensor, ``"trunk"`` is the upright trunk facing
        ``forward`` (``(4,)``, fixed), the frame the pose was calibrated in."""
        out: dict[str, F64] = {}
        if "trunk" not in self.mounts and "trunk" not in sensors:
            out["trunk"] = upright_trunk(self.forward)
        for k, q in sensors.items():
            if k not in self.mounts:
                continue
            qs = _quats(q, k)
            h = self.headings.get(k, 0.0)
            if h:
                qs = rotation.multiply(_rz(h), qs)
            out[k] = rotation.multiply(qs, rotation.conjugate(self.mounts[k]))
        return out


def _rz(angle: float) -> F64:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


@dataclass
class ElbowAxis:
    """The elbow's flexion axis and the forearm sensor's relative heading (:func:`elbow_axis`).

    ``axis`` (3,): the flexion axis in the upper-arm sensor's frame; ``rms``: the forearm long
    axis' RMS distance from the plane perpendicular to it (sine); ``observability`` (0–1) of the
    plane; ``samples`` used; ``delta`` (rad): ``Rz(delta) ⊗ q_forearm`` is in the upper-arm
    sensor's reference; ``heading_contrast`` (0–1): how sharply the movement fixes ``delta``."""

    axis: F64
    rms: float
    observability: float
    samples: int
    delta: float
    heading_contrast: float


def elbow_axis(
    q_upper_arm: ArrayLike,
    q_forearm: ArrayLike,
    j2: ArrayLike,
    reference: ArrayLike,
    reference_long: ArrayLike,
    *,
    min_angle: float = float(np.radians(20.0)),
    delta_range: tuple[float, float] = (0.0, float(np.pi)),
) -> ElbowAxis:
    """The elbow's flexion axis (upper-arm sensor frame) and the forearm sensor's heading offset
    from two sensors' 6D orientations ``(N, 4)`` over a free movement (the core's
    ``kinematics::calibration::elbow_axis``: the 2-DoF elbow keeps the forearm's long axis
    ``j2`` (forearm sensor frame) perpendicular to the flexion axis, Laidig, Müller & Seel
    2017). ``reference``, ``reference_long``: the upper arm's expected flexion and long axes in
    its sensor frame (e.g. a static pose's), for the sign and to leave out rows within
    ``min_angle`` of extension; ``delta`` is searched in ``delta_range`` ``(centre,
    half-width)`` rad (the cost has spurious minima far from the right heading on real arms).
    An error when the movement does not determine them.
    """
    a, rms, obs, n, d, c = _core.kin_elbow_axis(
        _quats(q_upper_arm, "q_upper_arm"),
        _quats(q_forearm, "q_forearm"),
        as_float(j2, "j2").ravel(),
        as_float(reference, "reference").ravel(),
        as_float(reference_long, "reference_long").ravel(),
        as_real(min_angle, "min_angle"),
        (as_real(delta_range[0], "delta_range"), as_real(delta_range[1], "delta_range")),
    )
    return ElbowAxis(np.array(a), rms, obs, n, d, c)


def _axis(m: F64, v: list[float]) -> F64:
    """A segment axis in its sensor's frame from the mounting ``m``."""
    return rotation.rotate(rotation.conjugate(m), v)


def calibrate(
    recordings: Mapping[str, Recording] | Sequence[Recording],
    orientations: Mapping[str, ArrayLike],
    *,
    side: str | None = None,
    model: ArmModel | None = None,
    window: slice | None = None,
    pose: str | Mapping[str, ArrayLike] = "n",
    forward: ArrayLike | None = None,
    trunk_axis: ArrayLike | None = None,
    max_spread: float = float(np.radians(3.0)),
    min_angle: float = float(np.radians(20.0)),
    max_heading: float = float(np.radians(90.0)),
) -> Calibration:
    """Calibrates an arm from a recording that has a still pose and, where it has one, free
    movement: the static pose (:func:`calibrate_static`, on ``window``, default the stillest
    second) gives every segment's long axis and the zero of every joint; when the elbow moves
    enough, its flexion axis and the forearm sensor's heading come from the movement
    (:func:`elbow_axis`), which a still pose cannot see (``method="static+functional"``).
    Otherwise a warning says why and the static calibration is returned (``method="static"``);
    ``notes`` says what was done, with the fit's residuals.

    The heading corrections (``Calibration.headings``) put the forearm and hand sensors in the
    upper-arm sensor's reference (6D filters each have their own heading), and the arm's
    heading so that the pose's humeral rotation is zero, as in the static pose.

    ``max_heading`` (rad) bounds how far the forearm's heading may move from the one the
    static pose implies. The side comes from ``model`` when given (``side`` must then agree),
    else from ``side`` (default ``"right"``).
    """
    s = _one_side(side, model)
    recs = _as_mapping(recordings, "recordings")
    _same_grid(recs)
    w = _window(window) if window is not None else still_window(recs, 1.0)
    static = calibrate_static(
        orientations, w, pose=pose, side=s, forward=forward, trunk_axis=trunk_axis, max_spread=max_spread
    )
    if not ("upper_arm" in static.mounts and "forearm" in static.mounts):
        msg = "static calibration only: no upper arm and forearm pair for a functional elbow axis"
        warnings.warn(msg, ImuflowWarning, stacklevel=2)
        static.notes.append(msg)
        return static
    m = static.mounts
    q = {k: _quats(orientations[k], k) for k in static.mounts}
    y1, z1 = _axis(m["upper_arm"], [0.0, 1.0, 0.0]), _axis(m["upper_arm"], [0.0, 0.0, 1.0])
    j2 = _axis(m["forearm"], [0.0, 1.0, 0.0])
    try:
        # The heading the static pose's axes imply over the movement, within ±max_heading.
        d0 = relative_heading(q["upper_arm"], q["forearm"], static)
        span = (d0.delta, as_real(max_heading, "max_heading"))
        ax = elbow_axis(q["upper_arm"], q["forearm"], j2, z1, y1, min_angle=min_angle, delta_range=span)
    except ImuflowError as e:
        msg = f"static calibration only: the elbow's functional axis could not be found ({e})"
        warnings.warn(msg, ImuflowWarning, stacklevel=2)
        static.notes.append(msg)
        return static
    mounts = dict(m)
    mounts["upper_arm"] = _core.kin_mount_from_axes(y1, ax.axis)[0]
    # The pose's mean orientations (the static calibration checked they are still).
    mean = {k: _core.kin_still_mean(q[k][w], np.pi)[0][0] for k in q}
    # The arm's heading: the pose's flexion axis along the static pose's (zero humeral rotation).
    zt = rotation.rotate(
        rotation.multiply(mean["upper_arm"], rotation.conjugate(m["upper_arm"])), [0.0, 0.0, 1.0]
    )
    zn = rotation.rotate(
        rotation.multiply(mean["upper_arm"], rotation.conjugate(mounts["upper_arm"])), [0.0, 0.0, 1.0]
    )
    h = float(np.arctan2(zt[1], zt[0]) - np.arctan2(zn[1], zn[0]))
    headings = {"upper_arm": h, "forearm": h + ax.delta}
    seg_pose = {
        "upper_arm": rotation.multiply(
            rotation.multiply(_rz(h), mean["upper_arm"]), rotation.conjugate(mounts["upper_arm"])
        )
    }
    p = static.pose
    # Distal segments: in the pose relative to their proximal one (the zero of the joint).
    for prox, dist in (("upper_arm", "forearm"), ("forearm", "hand")):
        if dist not in q:
            continue
        headings.setdefault(dist, headings[prox])
        target = rotation.multiply(seg_pose[prox], rotation.multiply(rotation.conjugate(p[prox]), p[dist]))
        sensor = rotation.multiply(_rz(headings[dist]), mean[dist])
        mounts[dist] = rotation.multiply(rotation.conjugate(target), sensor)
        seg_pose[dist] = target
    moved = np.degrees(np.arccos(np.clip(ax.axis @ z1, -1.0, 1.0)))
    note = (
        f"static+functional: elbow flexion axis {moved:.1f}° from the static pose's, plane residual "
        f"{np.degrees(np.arcsin(min(ax.rms, 1.0))):.1f}°, observability {ax.observability:.2f}, forearm "
        f"heading {np.degrees(ax.delta):.1f}° (contrast {ax.heading_contrast:.2f}), {ax.samples} samples"
    )
    return Calibration(
        mounts, static.spread, static.forward, "static+functional", None, p, headings, {"elbow": ax}, [note]
    )


def _one_side(side: str | None, model: ArmModel | None) -> str:
    """One source for the side: the model's, which ``side`` may repeat but not contradict."""
    if model is None:
        return _side(side if side is not None else "right")
    model = _model(model)
    if side is not None and _side(side) != model.side:
        raise ImuflowError(f"`side` is {side!r} but `model.side` is {model.side!r}: give one of them.")
    return model.side


def _as_mapping(recordings: Mapping[str, Recording] | Sequence[Recording], name: str) -> dict[str, Recording]:
    """Recordings by segment name; a list (e.g. from :func:`imuflow.io.read_all`) is keyed by
    each recording's ``name``, which must then be a segment name."""
    if isinstance(recordings, Mapping):
        return dict(recordings)
    out = {}
    for r in recordings:
        if not isinstance(r, Recording):
            raise DTypeError(
                f"Expected `{name}` to map segment names to Recordings, got a {type(r).__name__} in it."
            )
        out[str(r.name)] = r
    return out


def still_window(recordings: Mapping[str, Recording] | Sequence[Recording], duration: float = 1.0) -> slice:
    """The stillest ``duration``-second window common to all recordings (the smallest largest
    mean angular-rate norm), e.g. for a calibration pose.

    >>> sim = simulate_arm("reach", seed=0)
    >>> w = still_window(sim.recordings)
    >>> bool(np.ptp(sim.joints["hand"][w], axis=0).max() < 1e-12)  # the arm is at rest
    True
    """
    recs = list(recordings.values()) if isinstance(recordings, Mapping) else list(recordings)
    if not recs:
        raise ImuflowError("Expected at least one recording.")
    _same_grid(recordings if isinstance(recordings, Mapping) else {str(i): r for i, r in enumerate(recs)})
    start, n, _ = _core.kin_stillest_window(
        [r.gyr for r in recs], as_real(duration, "duration"), recs[0].nominal_rate
    )
    return slice(start, start + n)


def calibrate_static(
    orientations: Mapping[str, ArrayLike],
    window: slice,
    *,
    pose: str | Mapping[str, ArrayLike] = "n",
    side: str | None = None,
    forward: ArrayLike | None = None,
    trunk_axis: ArrayLike | None = None,
    max_spread: float = float(np.radians(2.0)),
    model: ArmModel | None = None,
) -> Calibration:
    """Mountings from a still pose (see :mod:`imuflow.kinematics.calibration` in the core).

    ``orientations`` maps segment names (:data:`SEGMENTS`) to their sensors' global orientations
    ``(N, 4)`` (from a filter, :func:`orientations`); ``window`` selects the still pose's rows;
    ``pose`` is the pose (:func:`pose_segments`). The facing direction is ``forward`` (global),
    or the trunk sensor's axis ``trunk_axis`` (sensor frame) that points anterior. The trunk is
    assumed upright in the pose. Each sensor must stay within ``max_spread`` (rad) of its mean
    over the window, else the pose was not still and an error names the sensor.

    Every sensor's heading is aligned to the trunk's by this: in the pose, all segment frames
    face ``forward``. With magnetometer-free orientations the alignment holds as long as the
    filters' headings do not drift apart (see :func:`relative_heading`).

    The side comes from ``model`` when given (``side`` may repeat it but not contradict it),
    else from ``side`` (default ``"right"``): one source, so a left arm's pronation cannot come
    out 180° off silently.
    """
    side = _one_side(side, model)
    if forward is None and trunk_axis is None:
        raise ImuflowError(
            "Give `forward` (the global facing direction) or `trunk_axis` (the trunk sensor's anterior axis)."
        )
    names = [k for k in SEGMENTS if k in orientations]
    unknown = set(orientations) - set(SEGMENTS)
    if unknown:
        raise ImuflowError(f"Unknown segments {sorted(unknown)}; expected some of {SEGMENTS}.")
    window = _window(window)
    means, spread = [], {}
    for k in names:
        q = _quats(orientations[k], k)[window]
        try:
            m, sp = _core.kin_still_mean(q, as_real(max_spread, "max_spread"))
        except ImuflowError as e:
            raise type(e)(f"Sensor `{k}`: {e}") from None
        means.append(m[0])
        spread[k] = sp
    mean = dict(zip(names, means, strict=True))
    if forward is None:
        assert trunk_axis is not None
        if "trunk" not in mean:
            raise ImuflowError("`trunk_axis` needs a trunk sensor in `orientations`.")
        fwd = rotation.rotate(mean["trunk"], as_float(trunk_axis, "trunk_axis").ravel())
    else:
        fwd = as_float(forward, "forward").ravel()
    ps = pose_segments(pose, side)
    mounts = _core.kin_static_pose(np.array(means), np.array([ps[k] for k in names]), fwd)
    return Calibration(dict(zip(names, mounts, strict=True)), spread, fwd, "static", None, ps)


def hinge_axis(
    gyr1: ArrayLike,
    gyr2: ArrayLike,
    *,
    min_rate: float = 0.2,
    q1: ArrayLike | None = None,
    q2: ArrayLike | None = None,
) -> HingeAxis:
    """A hinge joint's axis in both sensors' frames from their gyroscopes (Seel, Raisch &
    Schauer, Sensors 2014): ``‖ω₁ × j₁‖ = ‖ω₂ × j₂‖`` at every sample, solved by Gauss–Newton
    on the unit spheres from several starts. Rows where both rates are below ``min_rate``
    (rad/s) are left out. The signs of ``j1`` and ``j2`` are not determined. The movement must
    rotate both segments about other axes too; otherwise an error says the axis is unobservable.
    Given both sensors' orientations ``q1``, ``q2`` (``(N, 4)``, one row per gyroscope row; 6D
    ones suffice), the fit's local minima are checked against the hinge's heading-free
    inclination constraint ``(q1 j1)_z = ±(q2 j2)_z`` (core ``hinge_axis_with``): recommended,
    the gyroscope cost alone has spurious minima when the proximal segment rotates little.

    >>> from imuflow.simulate import ImuErrors
    >>> sim = simulate_arm("elbow_flexion", errors=ImuErrors.ideal())
    >>> r = sim.recordings
    >>> h = hinge_axis(r["upper_arm"].gyr, r["forearm"].gyr)
    >>> bool(abs(h.j1[2]) > 0.999)  # the flexion axis is the upper arm's Z (ideal mounting)
    True
    """
    a, _ = as_rows(gyr1, "gyr1", (3,))
    b, _ = as_rows(gyr2, "gyr2", (3,))
    if (q1 is None) != (q2 is None):
        raise ImuflowError("Give both `q1` and `q2` (the two sensors' orientations) or neither.")
    qs = (None, None) if q1 is None or q2 is None else (_quats(q1, "q1"), _quats(q2, "q2"))
    j1, j2, rms, obs, n = _core.kin_hinge_axis(a, b, as_real(min_rate, "min_rate"), *qs)
    return HingeAxis(j1[0], j2[0], rms, obs, n)


def calibrate_functional(
    static: Calibration,
    recordings: Mapping[str, Recording],
    window: slice,
    movement: slice | None = None,
    *,
    pronation: float | None = None,
    min_rate: float = 0.2,
) -> Calibration:
    """Refines the upper arm's and forearm's mountings functionally: each segment's ``Y`` axis
    from its accelerometer during the still N-pose ``window`` (the segments hang vertically),
    the rotation about it from the elbow's flexion axis (:func:`hinge_axis` over ``movement``,
    default all rows, of the upper-arm and forearm gyroscopes), signed like ``static``'s. No
    heading is involved. The other segments keep ``static``'s mountings. The gyroscopes' biases
    are taken as their means over ``window``.

    The flexion axis is the upper arm's ``Z``; in the forearm's frame it is ``Ry(−p)·Z`` for
    the forearm's pronation ``p`` during the movement: ``pronation`` (rad), by default the
    pose's (90° in the N-pose: flex the elbow with the thumb up). The movement must flex the
    elbow without pronating, while the upper arm moves too (``hinge_axis`` refuses otherwise).
    The pose of ``static`` must have the upper arm and forearm vertical (the N-pose).

    >>> sim = simulate_arm("elbow_flexion", mount_error=np.radians(30), seed=3)
    >>> rec = sim.recordings
    >>> q = {k: r.quat for k, r in rec.items()}
    >>> cal = calibrate_functional(calibrate_static(q, sim.still, forward=[1, 0, 0]), rec, sim.still)
    >>> err = rotation.angle_between(cal.mounts["forearm"], sim.mounts["forearm"])
    >>> bool(np.degrees(err) < 2.0)
    True
    """
    as_instance(static, Calibration, "static", "a kinematics.Calibration")
    window = _window(window)
    movement = None if movement is None else _window(movement, "movement")
    for seg in ("upper_arm", "forearm"):
        if seg not in static.mounts or seg not in recordings:
            raise ImuflowError(f"Functional calibration needs the `{seg}` sensor.")
        y = rotation.rotate(static.pose.get(seg, _ID), [0.0, 1.0, 0.0])
        if y[1] < np.cos(np.radians(5.0)):
            raise ImuflowError(f"Functional calibration needs a pose with the `{seg}` vertical (the N-pose).")
    if pronation is None:
        rel = rotation.multiply(rotation.conjugate(static.pose["upper_arm"]), static.pose["forearm"])
        pronation = float(joint_angles("elbow", _ID, rel).angles[0, 2])
    mv = movement if movement is not None else slice(None)
    ua, fa = recordings["upper_arm"], recordings["forearm"]
    # The gyroscope biases from the still pose: the hinge fit is sensitive to them when the
    # upper arm turns slowly.
    b1, b2 = (np.nanmean(r.gyr[window], axis=0) for r in (ua, fa))
    h = hinge_axis(ua.gyr[mv] - b1, fa.gyr[mv] - b2, min_rate=min_rate)
    p = as_real(pronation, "pronation")
    # The flexion axis in each segment's frame, and the turn about Y from the axes' frame to it.
    axis = {"upper_arm": np.array([0.0, 0.0, 1.0]), "forearm": np.array([-np.sin(p), 0.0, np.cos(p)])}
    turn = {"upper_arm": _ID, "forearm": np.array([np.cos(p / 2), 0.0, -np.sin(p / 2), 0.0])}
    mounts = dict(static.mounts)
    for seg, j in (("upper_arm", h.j1), ("forearm", h.j2)):
        y = np.nanmean(recordings[seg].acc[window], axis=0)
        ref = rotation.rotate(rotation.conjugate(static.mounts[seg]), axis[seg])
        z = j if float(np.dot(j, ref)) >= 0 else -j
        mounts[seg] = rotation.multiply(turn[seg], _core.kin_mount_from_axes(y, z)[0])
    return Calibration(mounts, static.spread, static.forward, "functional", h, static.pose)


@dataclass
class Heading:
    """A heading offset between two sensors' reference frames (:func:`relative_heading`).

    ``delta`` (rad): ``Rz(delta) ⊗ q2`` is in sensor 1's reference; ``rms``: the constraint's
    residual; ``excitation``: its sensitivity to ``delta`` (below 0.1: poorly determined, e.g.
    the elbow's axes stayed near vertical); ``samples`` used; ``cos_angle``: the cosine of the
    axes' angle, given or fitted."""

    delta: float
    rms: float
    excitation: float
    samples: int
    cos_angle: float = 0.0

    def apply(self, q2: ArrayLike) -> F64:
        """``Rz(delta) ⊗ q2``: sensor 2's orientations in sensor 1's heading."""
        rz = np.array([np.cos(self.delta / 2), 0.0, 0.0, np.sin(self.delta / 2)])
        return rotation.multiply(rz, _quats(q2, "q2"))


def relative_heading(
    q_upper_arm: ArrayLike,
    q_forearm: ArrayLike,
    calibration: Calibration,
    *,
    carrying_angle: float | None = 0.0,
) -> Heading:
    """Magnetometer-free heading of the forearm sensor's reference frame against the upper
    arm's, from the elbow's 2-DoF constraint (Laidig, Lehmann, Bégin & Seel, IEEE EMBC 2019):
    the flexion axis (upper arm ``Z``) and the pronation axis (forearm ``Y``) keep a constant
    angle, ``(q₁ j₁)·Rz(δ)(q₂ j₂) = sin(carrying_angle)``; ``δ`` is fitted as one constant over
    the rows given (pass windows to follow a drift). The axes come from ``calibration``.
    ``carrying_angle=None`` fits the axes' constant angle with ``δ`` (the residual's mean is
    removed, as :func:`two_dof_angles` does); ``Heading.cos_angle`` reports the cosine used.

    Rating: the constraint leaves ``δ`` unobservable while both axes are vertical and is weak
    when the elbow moves little; ``Heading.excitation`` reports it. On the simulated tasks with
    MEMS errors it recovers a 6D filter's heading offset to about 1–2° (``tests/test_kinematics.py``).
    """
    as_instance(calibration, Calibration, "calibration", "a kinematics.Calibration")
    j1 = rotation.rotate(rotation.conjugate(calibration.mounts["upper_arm"]), [0.0, 0.0, 1.0])
    j2 = rotation.rotate(rotation.conjugate(calibration.mounts["forearm"]), [0.0, 1.0, 0.0])
    d, rms, ex, n, c = _core.kin_relative_heading(
        _quats(q_upper_arm, "q_upper_arm"),
        _quats(q_forearm, "q_forearm"),
        j1,
        j2,
        None if carrying_angle is None else float(np.sin(as_real(carrying_angle, "carrying_angle"))),
    )
    return Heading(d, rms, ex, n, c)


def align_elbow_heading(
    orientations: Mapping[str, ArrayLike],
    calibration: Calibration,
    *,
    carrying_angle: float | None = None,
    warn_delta: float = float(np.radians(45.0)),
) -> tuple[dict[str, F64], Heading]:
    """The upper-arm and forearm sensors' orientations with their relative heading taken from
    the elbow's 2-DoF constraint (:func:`relative_heading`, Laidig et al. 2019) instead of
    their filters, for :meth:`Calibration.segments`.

    Each filter's heading (9D: from a magnetometer; 6D: its own drift) carries an error of its
    own, and the elbow inherits their difference whole: with the arm hanging it is a pronation
    error one to one. The constraint fixes the difference ``δ`` (one constant over the rows
    given, on top of ``calibration.headings``) but not the common part, so each sensor takes
    half: ``Rz(−δ/2) ⊗ q_upper_arm`` and ``Rz(δ/2) ⊗ q_forearm`` — of two independent errors of
    equal size, the estimate that moves each the least. Other sensors are returned unchanged.
    The axes' angle is fitted with ``δ`` unless ``carrying_angle`` (rad) is given
    (:func:`relative_heading`): a constant part of the filters' relative inclination error
    then goes into it rather than into ``δ``. Use it on each session (the filters' errors
    differ from one recording to the next), with rows that flex the elbow away from a vertical
    flexion axis (``Heading.excitation``). The elbow's axes in the sensors' frames must be
    right: a functional calibration (:func:`calibrate`, :func:`calibrate_functional`) or a
    static one on 9D orientations — not a static one on 6D orientations, whose mountings hold
    each sensor's own heading offset as a turn about the long axis (there ``δ`` comes out
    wrong: pronation errors of 120–140° on ``benches/kinematics_6d.py``). A ``δ`` beyond
    ``warn_delta`` (rad) gives an :class:`~imuflow.errors.ImuflowWarning` saying so (on that
    bench: 97–177° in that misuse, at most 21° otherwise).

    >>> from imuflow import rotation
    >>> sim = simulate_arm("reach", seed=2)
    >>> q = {k: r.quat for k, r in sim.recordings.items()}  # true orientations
    >>> cal = calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
    >>> q6 = dict(q, forearm=rotation.multiply([np.cos(0.2), 0.0, 0.0, np.sin(0.2)], q["forearm"]))
    >>> aligned, h = align_elbow_heading(q6, cal)  # the forearm's reference turned by 0.4 rad
    >>> round(h.delta, 6)
    -0.4
    >>> e = arm_kinematics(cal.segments(aligned), sim.model).elbow.angles - sim.angles["elbow"]
    >>> bool(np.abs(e).max() < 1e-6)
    True
    """
    as_instance(calibration, Calibration, "calibration", "a kinematics.Calibration")
    for k in ("upper_arm", "forearm"):
        if k not in orientations or k not in calibration.mounts:
            raise ImuflowError(f"Aligning the elbow's heading needs the `{k}` sensor and its mounting.")
    q = {k: _quats(v, k) for k, v in orientations.items()}
    # In the calibration's headings, as Calibration.segments will put them.
    hd = calibration.headings
    ua, fa = (rotation.multiply(_rz(hd.get(k, 0.0)), q[k]) for k in ("upper_arm", "forearm"))
    h = relative_heading(ua, fa, calibration, carrying_angle=carrying_angle)
    if abs(h.delta) > as_real(warn_delta, "warn_delta"):
        warnings.warn(
            f"The elbow's sensors needed a heading correction of {np.degrees(h.delta):.1f}° on top of the "
            "calibration's: its axes may not fit these orientations (a static pose on 6D orientations "
            "holds each sensor's heading in its mounting; use `calibrate`).",
            ImuflowWarning,
            stacklevel=2,
        )
    out = dict(q)
    out["upper_arm"] = rotation.multiply(_rz(-0.5 * h.delta), q["upper_arm"])
    out["forearm"] = rotation.multiply(_rz(0.5 * h.delta), q["forearm"])
    return out, h


def _same_grid(recordings: Mapping[str, Recording]) -> None:
    """The chain pairs samples row by row: every sensor must have one rate and one length."""
    rates = {k: r.nominal_rate for k, r in recordings.items()}
    if len({round(v, 9) for v in rates.values()}) > 1:
        raise ImuflowError(f"Expected all sensors at one sampling rate, got {rates} Hz; resample them first.")
    lengths = {k: len(r) for k, r in recordings.items()}
    if len(set(lengths.values())) > 1:
        raise ShapeError(f"Expected all sensors to cover the same samples, got lengths {lengths}.")


def orientations(
    recordings: Mapping[str, Recording] | Sequence[Recording], filter: Any = None
) -> dict[str, F64]:
    """Each sensor's orientation by ``filter`` (default: ``ComplementaryFilter()``), all in
    parallel (:func:`imuflow.run_many`); the first failure raises, naming the sensor. All
    recordings must share one rate and length (else an error: resample them first).
    ``recordings`` maps segment names to recordings, or is a list of them (as
    :func:`imuflow.io.read_all` returns) keyed by each one's ``name``."""
    recordings = _as_mapping(recordings, "recordings")
    from imuflow.filters import ComplementaryFilter, run_many

    f = filter if filter is not None else ComplementaryFilter()
    names = list(recordings)
    _same_grid(recordings)
    results = run_many(f, [recordings[k] for k in names])
    out = {}
    for k, r in zip(names, results, strict=True):
        if isinstance(r, Exception):
            raise type(r)(f"Sensor `{k}`: {r}")
        out[k] = r.quat
    return out
