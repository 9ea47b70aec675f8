"""The upper-limb kinematic chain (seed §V.2): calibration, ISB joint angles, arm and hand
positions, and rehabilitation task metrics.

The arm is a chain of rigid segments — trunk (the reference, fixed or carrying a sensor),
upper arm, forearm and optional hand — linked by the shoulder, elbow and wrist. Each segment
has an ISB anatomical frame (Wu et al., J. Biomech. 38(5), 2005): ``X`` anterior, ``Y`` along
the segment towards its proximal end (up in the anatomical position), ``Z`` to the subject's
right. A sensor's orientation is ``q_sensor = q_segment ⊗ m`` with ``m`` its *mounting*
(sensor → segment), found by calibration.

Joint angles (:func:`joint_angles`), per ISB:

* shoulder (humerus in thorax), Y–X–Y: ``R = Ry(plane)·Rx(−elevation)·Ry(axial)`` — plane of
  elevation (0 = abduction, 90° = forward flexion), elevation (positive; ISB's floating-axis
  angle is its negative), axial rotation (internal positive). Undefined plane at rest: rows
  within ``gimbal_tol`` of elevation 0° or 180° are flagged in ``gimbal``;
* elbow (forearm in humerus), Z–X–Y: flexion, carrying angle (as adduction: valgus negative),
  pronation (0 = fully supinated, palm forward; the N-pose's thumb-forward is 90°);
* wrist (hand in forearm), Z–X–Y: flexion (palmar positive), ulnar deviation, rotation.

Left arms are mirrored in the sagittal plane first, so each angle keeps its anatomical sign on
both sides. Positions (:func:`forward_kinematics`) follow the chain: relative to the shoulder in
the global frame, and relative to the trunk in the trunk's frame (e.g. the hand during a
nine-hole peg test). The seed's 2D planar chain is :func:`planar_kinematics`.

Calibration: :func:`calibrate_static` (a still N-pose, T-pose or any pose given as joint
angles; also aligns every sensor's heading to the trunk's), :func:`calibrate_functional`
(elbow flexion axis by Seel et al.'s hinge constraint, :func:`hinge_axis`), and the
magnetometer-free relative heading of the forearm against the upper arm from the elbow's 2-DoF
constraint (:func:`relative_heading`, Laidig et al. 2019).

Task metrics: :func:`repetitions`, :func:`range_of_motion`, :func:`path_length`,
:func:`movement_time`, :func:`reach_extent`, :func:`sparc`, :func:`ldlj`, all together in
:func:`task_metrics`. The simulator :func:`simulate_arm` produces one
:class:`~imuflow.recording.Recording` per sensor with exact ground truth.

The global frame is ENU (z up). Angles in radians (``degrees()`` converts), lengths in metres.

>>> import imuflow
>>> sim = simulate_arm("elbow_flexion", mount_error=np.radians(30), seed=1)
>>> q = {k: r.quat for k, r in sim.recordings.items()}  # true sensor orientations
>>> cal = calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
>>> kin = arm_kinematics(cal.segments(q), sim.model)
>>> err = kin.elbow.angles - sim.angles["elbow"]
>>> bool(np.abs(err).max() < 1e-9)
True
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow import _core, rotation
from imuflow._arrays import F64, as_float, as_int, as_real, as_rows, as_scalars
from imuflow.errors import DTypeError, ImuflowError, ShapeError
from imuflow.recording import Recording

__all__ = [
    "DEFAULT_GIMBAL_TOL",
    "JOINTS",
    "SEGMENTS",
    "ArmKinematics",
    "ArmModel",
    "ArmPositions",
    "ArmSimulation",
    "Calibration",
    "Heading",
    "HingeAxis",
    "JointAngles",
    "RangeOfMotion",
    "Repetition",
    "TaskMetrics",
    "arm_kinematics",
    "calibrate_functional",
    "calibrate_static",
    "forward_kinematics",
    "hinge_axis",
    "joint_angles",
    "ldlj",
    "movement_time",
    "orientations",
    "path_length",
    "planar_kinematics",
    "pose_segments",
    "range_of_motion",
    "reach_extent",
    "relative_heading",
    "repetitions",
    "segment_from_angles",
    "simulate_arm",
    "sparc",
    "still_window",
    "task_metrics",
    "upright_trunk",
]

SEGMENTS = ("trunk", "upper_arm", "forearm", "hand")
"""Segment names, proximal to distal."""

JOINTS: dict[str, tuple[str, str, str]] = {
    "shoulder": ("plane_of_elevation", "elevation", "axial_rotation"),
    "elbow": ("flexion", "carrying_angle", "pronation"),
    "wrist": ("flexion", "ulnar_deviation", "rotation"),
}
"""The three angles of each joint, in the order of its ISB decomposition."""

DEFAULT_GIMBAL_TOL = float(np.radians(5.0))
"""Rows closer than this (rad) to a decomposition's singularity are flagged: within 5°, an
orientation error ε becomes an error of up to ε/sin(5°) ≈ 11ε in the first and third angles."""

_ID = np.array([1.0, 0.0, 0.0, 0.0])
_B = NDArray[np.bool_]


def _side(side: str) -> str:
    s = str(side).lower()
    if s not in ("right", "left"):
        raise ImuflowError(f'Expected `side` to be "right" or "left", got {side!r}.')
    return s


@dataclass(frozen=True)
class ArmModel:
    """The chain's geometry.

    Attributes
    ----------
    side : {"right", "left"}
        Which arm.
    upper_arm, forearm, hand : float
        Segment lengths, m (shoulder–elbow, elbow–wrist, wrist–hand end point); defaults are
        adult averages (Winter 2009, 1.75 m subject).
    shoulder : (3,) float or None
        The shoulder's position in the trunk frame (X anterior, Y up, Z right), m;
        ``None``: ``(0, 0.35, ±0.18)``, to the arm's side.

    >>> ArmModel(side="left").shoulder_position
    array([ 0.  ,  0.35, -0.18])
    """

    side: str = "right"
    upper_arm: float = 0.30
    forearm: float = 0.25
    hand: float = 0.10
    shoulder: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "side", _side(self.side))

    @property
    def lengths(self) -> tuple[float, float, float]:
        """``(upper_arm, forearm, hand)`` in m."""
        return (float(self.upper_arm), float(self.forearm), float(self.hand))

    @property
    def shoulder_position(self) -> F64:
        """The shoulder in the trunk frame, m."""
        if self.shoulder is None:
            return np.array([0.0, 0.35, 0.18 if self.side == "right" else -0.18])
        a = as_float(self.shoulder, "shoulder").ravel()
        if a.shape != (3,):
            raise ShapeError(f"Expected `shoulder` to have 3 values, got shape {np.shape(self.shoulder)}.")
        return a


def _quats(x: ArrayLike, name: str) -> F64:
    a, _ = as_rows(x, name, (4,))
    return a


@dataclass
class JointAngles:
    """ISB angles of one joint over time.

    Attributes
    ----------
    joint : str
        ``"shoulder"``, ``"elbow"`` or ``"wrist"``.
    side : str
        ``"right"`` or ``"left"``.
    angles : (N, 3) float64
        Angles in rad, in the order of :data:`JOINTS` ``[joint]``; NaN rows where a segment is missing.
    gimbal : (N,) bool
        Rows within the tolerance of the singularity: the first and third angle are ill-defined
        (for the shoulder at rest: the plane of elevation; its whole rotation about ``Y`` is
        then in the axial rotation).
    missing : (N,) bool
        Rows where a segment's orientation was missing (NaN).
    """

    joint: str
    side: str
    angles: F64
    gimbal: _B
    missing: _B

    @property
    def names(self) -> tuple[str, str, str]:
        """Names of the three angles."""
        return JOINTS[self.joint]

    def __getitem__(self, name: str) -> F64:
        """One angle by name, rad: ``ja["flexion"]``."""
        try:
            return self.angles[:, self.names.index(name)]
        except ValueError:
            raise ImuflowError(f"Expected one of {self.names} for the {self.joint}, got {name!r}.") from None

    def degrees(self) -> F64:
        """``angles`` in degrees."""
        return np.degrees(self.angles)

    def __len__(self) -> int:
        return len(self.angles)


def _joint(joint: str) -> str:
    j = str(joint).lower()
    if j not in JOINTS:
        raise ImuflowError(f'Expected `joint` to be "shoulder", "elbow" or "wrist", got {joint!r}.')
    return j


def joint_angles(
    joint: str,
    proximal: ArrayLike,
    distal: ArrayLike,
    *,
    side: str = "right",
    gimbal_tol: float = DEFAULT_GIMBAL_TOL,
) -> JointAngles:
    """ISB angles of ``joint`` from the global orientations ``(N, 4)`` (or ``(4,)``, which
    broadcasts: a fixed trunk) of its proximal and distal segments' anatomical frames.

    The joint rotation is ``q_proximal* ⊗ q_distal`` (mirrored for a left arm), decomposed as
    the module docs say; ``gimbal_tol`` (rad) sets the flag.

    >>> from scipy.spatial.transform import Rotation
    >>> r = Rotation.from_euler("ZXY", [80, -5, 40], degrees=True).as_quat(scalar_first=True)
    >>> ja = joint_angles("elbow", _ID, r)
    >>> np.round(ja.degrees(), 9)
    array([[80., -5., 40.]])
    >>> joint_angles("shoulder", _ID, _ID).gimbal  # arm at rest: plane of elevation undefined
    array([ True])
    """
    j, s = _joint(joint), _side(side)
    p, d = _quats(proximal, "proximal"), _quats(distal, "distal")
    a, g, m = _core.kin_joint_angles(j, s, p, d, as_real(gimbal_tol, "gimbal_tol"))
    return JointAngles(j, s, a, g, m)


def segment_from_angles(
    joint: str, proximal: ArrayLike, angles: ArrayLike, *, side: str = "right", degrees: bool = False
) -> F64:
    """The distal segment's global orientation ``(N, 4)`` from the proximal one's and the
    joint's ISB angles ``(N, 3)`` (the inverse of :func:`joint_angles`).

    >>> q = segment_from_angles("elbow", _ID, [90.0, 0.0, 0.0], degrees=True)
    >>> np.round(rotation.rotate(q, [0.0, -1.0, 0.0]), 12) + 0.0  # the forearm points forward
    array([[1., 0., 0.]])
    """
    a, _ = as_rows(angles, "angles", (3,))
    if degrees:
        a = np.radians(a)
    return _core.kin_distal_from_angles(_joint(joint), _side(side), _quats(proximal, "proximal"), a)


@dataclass
class ArmPositions:
    """Joint positions over time, m.

    ``elbow``, ``wrist``, ``hand``: relative to the shoulder, global frame (the seed's shoulder
    reference frame). ``elbow_trunk``, ``wrist_trunk``, ``hand_trunk``: in the trunk's frame
    (X anterior, Y up, Z right) relative to its origin (the seed's trunk reference frame). All
    ``(N, 3)``; ``hand`` is the wrist when no hand segment is given.
    """

    elbow: F64
    wrist: F64
    hand: F64
    elbow_trunk: F64
    wrist_trunk: F64
    hand_trunk: F64


def forward_kinematics(
    model: ArmModel,
    trunk: ArrayLike,
    upper_arm: ArrayLike,
    forearm: ArrayLike,
    hand: ArrayLike | None = None,
) -> ArmPositions:
    """Elbow, wrist and hand positions from the segments' global orientations (seed §V.2):
    each segment hangs from its proximal joint along its ``−Y`` axis, ``p_elbow =
    R_upper_arm·(0, −L_upper_arm, 0)``, and so on. A ``(4,)`` orientation broadcasts.

    >>> p = forward_kinematics(ArmModel(), _ID, _ID, _ID)
    >>> p.wrist, p.wrist_trunk  # hanging: 0.55 m below the shoulder
    (array([[ 0.  , -0.55,  0.  ]]), array([[ 0.  , -0.2 ,  0.18]]))
    """
    h = None if hand is None else _quats(hand, "hand")
    out = _core.kin_forward(
        _quats(trunk, "trunk"),
        _quats(upper_arm, "upper_arm"),
        _quats(forearm, "forearm"),
        h,
        model.lengths,
        model.shoulder_position,
    )
    return ArmPositions(*out)


def planar_kinematics(
    model: ArmModel, shoulder: ArrayLike, elbow: ArrayLike, wrist: ArrayLike | None = None
) -> tuple[F64, F64, F64]:
    """The seed's planar chain: elbow, wrist and hand ``(N, 2)`` positions ``(x anterior, y
    up)`` relative to the shoulder from the flexion angles (rad, 0 = hanging) of the shoulder,
    elbow and wrist: ``p_elbow = L₁(sin θ₁, −cos θ₁)``,
    ``p_wrist = p_elbow + L₂(sin(θ₁+θ₂), −cos(θ₁+θ₂))``.

    >>> e, w, h = planar_kinematics(ArmModel(hand=0.0), np.pi / 2, np.pi / 2)
    >>> np.round(w, 12)  # upper arm forward, forearm up
    array([[0.3 , 0.25]])
    """
    s, _ = as_scalars(shoulder, "shoulder")
    e, _ = as_scalars(elbow, "elbow")
    w = None if wrist is None else as_scalars(wrist, "wrist")[0]
    a, b, c = _core.kin_planar(s, e, w, model.lengths)
    return a, b, c


@dataclass
class ArmKinematics:
    """Joint angles and positions of one arm.

    ``shoulder``, ``elbow``: :class:`JointAngles`; ``wrist``: one too when a hand segment was
    given, else ``None``; ``positions``: :class:`ArmPositions`; ``segments``: the anatomical
    frames' global orientations used.
    """

    shoulder: JointAngles
    elbow: JointAngles
    wrist: JointAngles | None
    positions: ArmPositions
    segments: dict[str, F64]


def arm_kinematics(
    segments: Mapping[str, ArrayLike],
    model: ArmModel | None = None,
    *,
    gimbal_tol: float = DEFAULT_GIMBAL_TOL,
) -> ArmKinematics:
    """Joint angles and positions from segment orientations: ``segments`` maps
    ``"upper_arm"``, ``"forearm"`` and optionally ``"trunk"`` (absent: a fixed upright trunk
    with the identity orientation) and ``"hand"`` to global orientations of the anatomical
    frames (``(N, 4)``, all of one length, or ``(4,)``).

    >>> k = arm_kinematics({"upper_arm": _ID, "forearm": _ID, "hand": _ID})
    >>> k.elbow.angles + 0.0, k.positions.hand_trunk
    (array([[0., 0., 0.]]), array([[ 0.  , -0.3 ,  0.18]]))
    """
    model = model or ArmModel()
    missing = [k for k in ("upper_arm", "forearm") if k not in segments]
    if missing:
        raise ImuflowError(f"Expected `segments` to have {missing}; got {sorted(segments)}.")
    unknown = set(segments) - set(SEGMENTS)
    if unknown:
        raise ImuflowError(f"Unknown segments {sorted(unknown)}; expected some of {SEGMENTS}.")
    seg = {k: _quats(v, k) for k, v in segments.items()}
    lengths = {k: len(v) for k, v in seg.items() if len(v) != 1}
    if len(set(lengths.values())) > 1:
        raise ShapeError(
            f"Expected the segments to cover the same samples (one length, or a single row), got {lengths}."
        )
    trunk = seg.get("trunk", _ID[None, :])
    s = model.side
    sh = joint_angles("shoulder", trunk, seg["upper_arm"], side=s, gimbal_tol=gimbal_tol)
    el = joint_angles("elbow", seg["upper_arm"], seg["forearm"], side=s, gimbal_tol=gimbal_tol)
    hand = seg.get("hand")
    wr = None if hand is None else joint_angles("wrist", seg["forearm"], hand, side=s, gimbal_tol=gimbal_tol)
    pos = forward_kinematics(model, trunk, seg["upper_arm"], seg["forearm"], hand)
    return ArmKinematics(sh, el, wr, pos, seg)


# ----------------------------------------------------------------------------------------------
# Calibration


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
        ``"static"`` or ``"functional"``.
    hinge : HingeAxis or None
        The elbow's hinge fit (functional calibration).
    """

    mounts: dict[str, F64]
    spread: dict[str, float]
    forward: F64
    method: str = "static"
    hinge: HingeAxis | None = None
    pose: dict[str, F64] = field(default_factory=dict)

    def segments(self, sensors: Mapping[str, ArrayLike]) -> dict[str, F64]:
        """Segment orientations ``q_sensor ⊗ m*`` from sensor orientations (each ``(N, 4)``)."""
        out = {}
        for k, q in sensors.items():
            if k not in self.mounts:
                continue
            out[k] = rotation.multiply(_quats(q, k), rotation.conjugate(self.mounts[k]))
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
    rate = recs[0].nominal_rate
    n = max(1, round(as_real(duration, "duration") * rate))
    start, _ = _core.kin_stillest_window([r.gyr for r in recs], n)
    return slice(start, start + n)


def calibrate_static(
    orientations: Mapping[str, ArrayLike],
    window: slice,
    *,
    pose: str | Mapping[str, ArrayLike] = "n",
    side: str = "right",
    forward: ArrayLike | None = None,
    trunk_axis: ArrayLike | None = None,
    max_spread: float = float(np.radians(2.0)),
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
    """
    if forward is None and trunk_axis is None:
        raise ImuflowError(
            "Give `forward` (the global facing direction) or `trunk_axis` (the trunk sensor's anterior axis)."
        )
    names = [k for k in SEGMENTS if k in orientations]
    unknown = set(orientations) - set(SEGMENTS)
    if unknown:
        raise ImuflowError(f"Unknown segments {sorted(unknown)}; expected some of {SEGMENTS}.")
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


def hinge_axis(gyr1: ArrayLike, gyr2: ArrayLike, *, min_rate: float = 0.2) -> HingeAxis:
    """A hinge joint's axis in both sensors' frames from their gyroscopes (Seel, Raisch &
    Schauer, Sensors 2014): ``‖ω₁ × j₁‖ = ‖ω₂ × j₂‖`` at every sample, solved by Gauss–Newton
    on the unit spheres from several starts. Rows where both rates are below ``min_rate``
    (rad/s) are left out. The signs of ``j1`` and ``j2`` are not determined. The movement must
    rotate both segments about other axes too; otherwise an error says the axis is unobservable.

    >>> from imuflow.simulate import ImuErrors
    >>> sim = simulate_arm("elbow_flexion", errors=ImuErrors.ideal())
    >>> r = sim.recordings
    >>> h = hinge_axis(r["upper_arm"].gyr, r["forearm"].gyr)
    >>> bool(abs(h.j1[2]) > 0.999)  # the flexion axis is the upper arm's Z (ideal mounting)
    True
    """
    a, _ = as_rows(gyr1, "gyr1", (3,))
    b, _ = as_rows(gyr2, "gyr2", (3,))
    j1, j2, rms, obs, n = _core.kin_hinge_axis(a, b, as_real(min_rate, "min_rate"))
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
    the elbow's axes stayed near vertical); ``samples`` used."""

    delta: float
    rms: float
    excitation: float
    samples: int

    def apply(self, q2: ArrayLike) -> F64:
        """``Rz(delta) ⊗ q2``: sensor 2's orientations in sensor 1's heading."""
        rz = np.array([np.cos(self.delta / 2), 0.0, 0.0, np.sin(self.delta / 2)])
        return rotation.multiply(rz, _quats(q2, "q2"))


def relative_heading(
    q_upper_arm: ArrayLike,
    q_forearm: ArrayLike,
    calibration: Calibration,
    *,
    carrying_angle: float = 0.0,
) -> Heading:
    """Magnetometer-free heading of the forearm sensor's reference frame against the upper
    arm's, from the elbow's 2-DoF constraint (Laidig, Lehmann, Bégin & Seel, IEEE EMBC 2019):
    the flexion axis (upper arm ``Z``) and the pronation axis (forearm ``Y``) keep a constant
    angle, ``(q₁ j₁)·Rz(δ)(q₂ j₂) = sin(carrying_angle)``; ``δ`` is fitted as one constant over
    the rows given (pass windows to follow a drift). The axes come from ``calibration``.

    Rating: the constraint leaves ``δ`` unobservable while both axes are vertical and is weak
    when the elbow moves little; ``Heading.excitation`` reports it. On the simulated tasks with
    MEMS errors it recovers a 6D filter's heading offset to about 1–2° (``tests/test_kinematics.py``).
    """
    j1 = rotation.rotate(rotation.conjugate(calibration.mounts["upper_arm"]), [0.0, 0.0, 1.0])
    j2 = rotation.rotate(rotation.conjugate(calibration.mounts["forearm"]), [0.0, 1.0, 0.0])
    d, rms, ex, n = _core.kin_relative_heading(
        _quats(q_upper_arm, "q_upper_arm"),
        _quats(q_forearm, "q_forearm"),
        j1,
        j2,
        float(np.sin(carrying_angle)),
    )
    return Heading(d, rms, ex, n)


def _same_grid(recordings: Mapping[str, Recording]) -> None:
    """The chain pairs samples row by row: every sensor must have one rate and one length."""
    rates = {k: r.nominal_rate for k, r in recordings.items()}
    if len({round(v, 9) for v in rates.values()}) > 1:
        raise ImuflowError(f"Expected all sensors at one sampling rate, got {rates} Hz; resample them first.")
    lengths = {k: len(r) for k, r in recordings.items()}
    if len(set(lengths.values())) > 1:
        raise ShapeError(f"Expected all sensors to cover the same samples, got lengths {lengths}.")


def orientations(recordings: Mapping[str, Recording], filter: Any = None) -> dict[str, F64]:
    """Each sensor's orientation by ``filter`` (default: ``ComplementaryFilter()``), all in
    parallel (:func:`imuflow.run_many`); the first failure raises, naming the sensor. All
    recordings must share one rate and length (else an error: resample them first)."""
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


# ----------------------------------------------------------------------------------------------
# Task metrics


@dataclass(frozen=True)
class Repetition:
    """Sample indices of one repetition: ``start`` (minimum), ``peak``, ``end`` (minimum)."""

    start: int
    peak: int
    end: int

    @property
    def rows(self) -> slice:
        """The repetition's rows, ``start`` to ``end`` inclusive."""
        return slice(self.start, self.end + 1)


def repetitions(x: ArrayLike, *, prominence: float) -> list[Repetition]:
    """Repetitions of a signal (a joint angle, the hand's distance) by hysteresis: a peak
    counts once ``x`` has risen ``prominence`` (same unit) above the minimum before it and
    fallen ``prominence`` below it; each runs from the minimum before its peak to the one after.

    >>> x = np.sin(np.linspace(0, 6 * np.pi, 600) - np.pi / 2)
    >>> [(r.start, r.peak, r.end) for r in repetitions(x, prominence=1.0)]
    [(0, 100, 200), (200, 299, 399), (399, 499, 599)]
    """
    a, _ = as_scalars(x, "x")
    return [Repetition(*r) for r in _core.kin_repetitions(a, as_real(prominence, "prominence"))]


@dataclass
class RangeOfMotion:
    """Per angle (columns): ``minimum``, ``maximum`` and ``range`` = max − min, in the input's
    unit; ``(k,)`` over all rows, or ``(R, k)`` per repetition."""

    minimum: F64
    maximum: F64

    @property
    def range(self) -> F64:
        return self.maximum - self.minimum


def range_of_motion(
    angles: JointAngles | ArrayLike, reps: Sequence[Repetition] | None = None, *, include_gimbal: bool = False
) -> RangeOfMotion:
    """Range of motion of each angle, over all rows or per repetition, ignoring missing rows
    and (for :class:`JointAngles`, unless ``include_gimbal``) gimbal-flagged rows, whose first
    and third angles are undefined.

    >>> rom = range_of_motion(np.array([[0.0, 1.0], [0.5, -1.0], [0.2, 0.0]]))
    >>> rom.range
    array([0.5, 2. ])
    """
    if isinstance(angles, JointAngles):
        a = angles.angles.copy()
        if not include_gimbal:
            a[angles.gimbal, 0] = np.nan
            a[angles.gimbal, 2] = np.nan
    else:
        a = as_float(angles, "angles")
        a = a[:, None] if a.ndim == 1 else a.copy()
    parts = [a] if reps is None else [a[r.rows] for r in reps]
    lo = np.array([_nan_reduce(np.nanmin, p) for p in parts])
    hi = np.array([_nan_reduce(np.nanmax, p) for p in parts])
    if reps is None:
        return RangeOfMotion(lo[0], hi[0])
    return RangeOfMotion(lo.reshape(len(parts), -1), hi.reshape(len(parts), -1))


def _nan_reduce(f: Any, a: F64) -> F64:
    out = np.full(a.shape[1], np.nan)
    ok = np.isfinite(a).any(axis=0)
    if ok.any():
        out[ok] = f(a[:, ok], axis=0)
    return out


def path_length(pos: ArrayLike) -> float:
    """Length (m) of a path of positions ``(N, 3)``; missing rows break it (gaps not bridged).

    >>> path_length([[0, 0, 0], [3, 4, 0], [3, 4, 1]])
    6.0
    """
    p, _ = as_rows(pos, "pos", (3,))
    return float(_core.kin_path_length(p))


def _speed(pos: F64, rate: float) -> F64:
    return np.asarray(np.linalg.norm(np.gradient(pos, 1.0 / rate, axis=0), axis=1), dtype=np.float64)


def movement_time(speed: ArrayLike, rate: float, *, fraction: float = 0.05) -> float:
    """Duration (s) from the first to the last sample at which ``speed`` reaches ``fraction``
    of its peak (onset/offset at 5 % of peak speed, a common clinical choice); NaN when
    there is no sample.

    >>> t = np.linspace(0, 1, 101)
    >>> round(movement_time(np.sin(np.pi * t) ** 2, 100.0), 2)
    0.84
    """
    s, _ = as_scalars(speed, "speed")
    b = _core.kin_movement_bounds(s, as_real(fraction, "fraction"))
    r = as_real(rate, "rate")
    if not (np.isfinite(r) and r > 0):
        raise ImuflowError(f"Invalid `rate`: expected a positive number of Hz, got {r}.")
    return float("nan") if b is None else (b[1] - b[0]) / r


def reach_extent(pos: ArrayLike, reference: ArrayLike = (0.0, 0.0, 0.0)) -> float:
    """The largest distance (m) of ``pos`` ``(N, 3)`` from ``reference`` (missing rows ignored).

    >>> reach_extent([[0.3, 0.0, 0.4], [0.0, 0.1, 0.0]])
    0.5
    """
    p, _ = as_rows(pos, "pos", (3,))
    ref, _ = as_rows(reference, "reference", (3,))
    if len(ref) != 1:
        raise ShapeError(f"Expected `reference` to have shape (3,), got {np.shape(reference)}.")
    d = np.linalg.norm(p - ref[0], axis=1)
    return float(np.nanmax(d)) if np.isfinite(d).any() else float("nan")


def sparc(speed: ArrayLike, rate: float, *, max_frequency: float = 10.0, threshold: float = 0.05) -> float:
    """Spectral arc length of a speed profile (Balasubramanian et al., J. NeuroEng. Rehabil.
    12:112, 2015; adaptive cut-off below ``max_frequency`` Hz at magnitude ``threshold``).
    0 is perfectly smooth; a minimum-jerk profile scores −1.4 to −1.6 (the padding's resolution).

    >>> t = np.linspace(0, 1, 101)
    >>> round(sparc(30 * t**2 * (1 - t) ** 2, 100.0), 2)
    -1.41
    """
    s, _ = as_scalars(speed, "speed")
    return float(
        _core.kin_sparc(
            s, as_real(rate, "rate"), as_real(max_frequency, "max_frequency"), as_real(threshold, "threshold")
        )
    )


def ldlj(velocity: ArrayLike, rate: float) -> float:
    """Log dimensionless jerk (Hogan & Sternad, J. Mot. Behav. 41(6), 2009) of a velocity
    profile ``(N, 3)`` or a speed ``(N,)``: ``−ln(T³/v_peak² ∫‖d²v/dt²‖² dt)``; closer to 0
    is smoother.

    >>> t = np.linspace(0, 1, 101)
    >>> round(ldlj(30 * t**2 * (1 - t) ** 2, 100.0), 2)
    -5.3
    """
    v = as_float(velocity, "velocity")
    if v.ndim == 1:
        v = np.column_stack([v, np.zeros_like(v), np.zeros_like(v)])
    v, _ = as_rows(v, "velocity", (3,))
    return float(_core.kin_ldlj(v, as_real(rate, "rate")))


@dataclass
class TaskMetrics:
    """Metrics per repetition of a task (arrays of length R, one per repetition).

    ``repetitions``; ``movement_time`` (s); ``path_length`` (m, of the hand in the trunk frame);
    ``reach_extent`` (m, the hand's largest distance from the shoulder); ``sparc`` and ``ldlj``
    of the hand's speed; ``rom``: per joint a :class:`RangeOfMotion` per repetition (rad).
    """

    repetitions: list[Repetition]
    movement_time: F64
    path_length: F64
    reach_extent: F64
    sparc: F64
    ldlj: F64
    rom: dict[str, RangeOfMotion]


def task_metrics(
    kin: ArmKinematics,
    rate: float,
    *,
    signal: ArrayLike | None = None,
    prominence: float = 0.05,
) -> TaskMetrics:
    """Repetitions and their metrics. Repetitions are segmented on ``signal`` (default: the
    hand's distance from the shoulder, m, with ``prominence`` in the same unit); each one's
    hand metrics come from the trunk-frame hand position (the seed's trunk reference, as in the
    nine-hole peg test).

    >>> sim = simulate_arm("reach", repetitions=1, seed=0)
    >>> kin = arm_kinematics(sim.segments, sim.model)
    >>> m = task_metrics(kin, sim.rate)
    >>> len(m.repetitions), bool(np.all(m.reach_extent > 0.5))
    (3, True)
    """
    hand = kin.positions.hand_trunk
    x = np.linalg.norm(kin.positions.hand, axis=1) if signal is None else as_scalars(signal, "signal")[0]
    reps = repetitions(x, prominence=prominence)
    speed = _speed(hand, as_real(rate, "rate"))
    mt, pl, ext, sp, lj = [], [], [], [], []
    for r in reps:
        rows = r.rows
        s = speed[rows]
        mt.append(movement_time(s, rate))
        pl.append(path_length(hand[rows]))
        ext.append(reach_extent(kin.positions.hand[rows]))
        ok = bool(np.isfinite(s).all() and len(s) > 2)
        sp.append(sparc(s, rate) if ok else np.nan)
        vel = np.gradient(hand[rows], 1.0 / rate, axis=0)
        lj.append(ldlj(vel, rate) if ok else np.nan)
    rom = {"shoulder": range_of_motion(kin.shoulder, reps), "elbow": range_of_motion(kin.elbow, reps)}
    if kin.wrist is not None:
        rom["wrist"] = range_of_motion(kin.wrist, reps)
    return TaskMetrics(reps, np.array(mt), np.array(pl), np.array(ext), np.array(sp), np.array(lj), rom)


# ----------------------------------------------------------------------------------------------
# Simulation


@dataclass
class ArmSimulation:
    """A simulated arm task with its truth.

    Attributes
    ----------
    recordings : dict of Recording
        One per sensor (:data:`SEGMENTS`), with the error model applied; each ``quat`` is the
        sensor's true orientation.
    angles : dict of (N, 3)
        True ISB angles (rad) of ``"shoulder"``, ``"elbow"`` and ``"wrist"``.
    segments : dict of (N, 4)
        True global orientations of the segments' anatomical frames.
    joints : dict of (N, 3)
        True global positions (m) of ``"shoulder"``, ``"elbow"``, ``"wrist"`` and ``"hand"``.
    mounts : dict of (4,)
        True mountings (sensor → segment).
    still : slice
        The still N-pose at the start.
    model : ArmModel
    task : str
    rate : float
    """

    recordings: dict[str, Recording]
    angles: dict[str, F64]
    segments: dict[str, F64]
    joints: dict[str, F64]
    mounts: dict[str, F64]
    still: slice
    model: ArmModel
    task: str
    rate: float


def simulate_arm(
    task: str = "reach",
    *,
    model: ArmModel | None = None,
    repetitions: int = 3,
    rate: float = 100.0,
    rest: float = 3.0,
    move_time: float = 1.0,
    trunk_sway: float = 0.0,
    heading: float = 0.0,
    mounts: ArrayLike | None = None,
    mount_error: float = 0.0,
    errors: Any = None,
    seed: int = 0,
) -> ArmSimulation:
    """A multi-sensor arm motion from known joint angles and mountings, with exact truth.

    ``task``: ``"reach"`` (three forward targets), ``"nine_hole_peg"`` (pick-up point to nine
    holes on a 3 × 3 grid), ``"elbow_flexion"`` (with the upper arm moving too) or
    ``"pronation"``; each repeated ``repetitions`` times, with ``move_time``-second minimum-jerk
    moves between waypoints and ``rest`` seconds of still N-pose at both ends. ``trunk_sway``
    (rad) sways the trunk after the first rest; ``heading`` (rad, from global x) is where the
    subject faces. ``mounts`` ``(4, 4)`` are the nominal mountings (trunk, upper arm, forearm,
    hand; default identity), each turned by ZYX angles drawn uniformly in ``±mount_error`` rad.
    ``errors``: the :class:`~imuflow.simulate.ImuErrors` of every sensor (default: typical
    MEMS; ``ImuErrors.ideal()`` for noise-free data); each sensor draws its own errors.

    >>> sim = simulate_arm("pronation", repetitions=1)
    >>> sorted(sim.recordings), round(float(np.degrees(sim.angles["elbow"][:, 2].max())))
    (['forearm', 'hand', 'trunk', 'upper_arm'], 165)
    """
    from imuflow import simulate as sim

    model = model or ArmModel()
    nominal = np.tile(_ID, (4, 1)) if mounts is None else _quats(mounts, "mounts")
    m = _core.sim_mount_errors(nominal, as_real(mount_error, "mount_error"), as_int(seed, "seed", 0, 2**59))
    angles, segs, joints, sensors, still = _core.sim_arm(
        str(task).lower(),
        model.side,
        as_int(repetitions, "repetitions", 0),
        as_real(rate, "rate"),
        as_real(rest, "rest"),
        as_real(move_time, "move_time"),
        model.lengths,
        model.shoulder_position,
        as_real(trunk_sway, "trunk_sway"),
        as_real(heading, "heading"),
        m,
    )
    err = errors if errors is not None else sim.ImuErrors()
    recs = {}
    for k, (name, (q, p, a, nxt)) in enumerate(zip(SEGMENTS, sensors, strict=True)):
        motion = sim.Motion(q, p, rate, acc=a, next_quat=nxt[0], name=f"{task}:{name}")
        recs[name] = sim.simulate(motion, err, seed=int(seed) * 16 + k + 1)
    return ArmSimulation(
        recordings=recs,
        angles=dict(zip(JOINTS, angles, strict=True)),
        segments=dict(zip(SEGMENTS, segs, strict=True)),
        joints=dict(zip(("shoulder", "elbow", "wrist", "hand"), joints, strict=True)),
        mounts=dict(zip(SEGMENTS, m, strict=True)),
        still=slice(0, int(still)),
        model=model,
        task=str(task).lower(),
        rate=as_real(rate, "rate"),
    )
