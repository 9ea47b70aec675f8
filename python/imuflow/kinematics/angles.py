"""Joint angles and positions along the chain: ISB angles (:func:`joint_angles`), their
inverse, forward kinematics and :func:`arm_kinematics` — faces over the core's
``kinematics::joints`` and ``kinematics::chain``."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from imuflow import _core, rotation
from imuflow._arrays import F64, as_float, as_int, as_real, as_rows, as_scalars
from imuflow.errors import DTypeError, ImuflowError, ShapeError
from imuflow.kinematics.model import (
    _B,
    _ID,  # noqa: F401  (docstring examples)
    DEFAULT_GIMBAL_TOL,
    JOINTS,
    SEGMENTS,
    ArmModel,
    _joint,
    _model,
    _quats,
    _side,
)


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
    ``(N, 3)``; ``hand`` is the wrist when no hand segment is given. The six are views of one
    ``(N, 18)`` array that the core writes in one pass (so each is strided, not contiguous).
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
        _model(model, required=True).lengths,
        model.shoulder_position,
    )
    return ArmPositions(*(out[:, 3 * k : 3 * k + 3] for k in range(6)))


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
    a, b, c = _core.kin_planar(s, e, w, _model(model, required=True).lengths)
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
    ``"upper_arm"``, ``"forearm"`` and optionally ``"trunk"`` and ``"hand"`` to global
    orientations of the anatomical frames (``(N, 4)``, all of one length, or ``(4,)``).
    Without a trunk the reference trunk is fixed and upright in the global frame (ENU, its
    ``Y`` along ``z``), facing global ``x`` (:class:`Calibration.segments` adds the trunk
    facing the calibration's direction instead), so arms hanging read shoulder elevation 0.

    >>> hang = _core.kin_upright(np.array([1.0, 0.0, 0.0]))[0]  # a segment hanging, facing x
    >>> k = arm_kinematics({"upper_arm": hang, "forearm": hang, "hand": hang})
    >>> float(k.shoulder.angles[0, 1]), k.elbow.angles + 0.0, np.round(k.positions.hand_trunk, 12) + 0.0
    (0.0, array([[0., 0., 0.]]), array([[ 0.  , -0.3 ,  0.18]]))
    """
    model = _model(model)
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
    trunk = seg["trunk"] if "trunk" in seg else _core.kin_upright(np.array([1.0, 0.0, 0.0]))
    s = model.side
    sh = joint_angles("shoulder", trunk, seg["upper_arm"], side=s, gimbal_tol=gimbal_tol)
    el = joint_angles("elbow", seg["upper_arm"], seg["forearm"], side=s, gimbal_tol=gimbal_tol)
    hand = seg.get("hand")
    wr = None if hand is None else joint_angles("wrist", seg["forearm"], hand, side=s, gimbal_tol=gimbal_tol)
    pos = forward_kinematics(model, trunk, seg["upper_arm"], seg["forearm"], hand)
    return ArmKinematics(sh, el, wr, pos, seg)


@dataclass
class HingeAngle:
    """A hinge joint's angle (:func:`hinge_angle`).

    ``angle`` (N,): rad, 0 at the zero rows, positive about ``j1``, NaN where a sensor is
    missing; ``delta`` (rad): the distal sensor's reference heading against the proximal one's
    (``Rz(delta) ⊗ q_distal``), from the hinge constraint; ``flipped``: ``j2`` pointed against
    ``j1`` and was turned; ``excitation`` (0–1): the axis' mean horizontal length (0: always
    vertical, ``delta`` undetermined); ``rms`` (rad): the axes' disagreement after ``delta``."""

    angle: F64
    delta: float
    flipped: bool
    excitation: float
    rms: float


def hinge_angle(
    q_proximal: ArrayLike,
    q_distal: ArrayLike,
    j1: ArrayLike,
    j2: ArrayLike,
    *,
    zero: slice = slice(0, 1),
    heading_window: int | None = None,
    rate: float | None = None,
) -> HingeAngle:
    """The angle of any hinge (1-DoF) joint — a knee, a finger joint, a robot's revolute joint —
    from its two sensors' orientations ``(N, 4)`` (6D ones suffice: each may have its own
    heading) and the hinge axis in each sensor's frame (e.g. :func:`hinge_axis`, whose signs
    need not agree). The heading between the references comes from the hinge constraint (the
    axis is one line in both, least squares over all rows); the angle is measured from its
    mean over the rows ``zero`` (default: the first). ``heading_window`` (rows): fit the heading
    per row over the rows within this many of it instead, to follow 6D filters whose headings
    drift apart; given the sampling ``rate`` (Hz), the window is :data:`DEFAULT_HEADING_WINDOW`
    seconds unless ``heading_window`` says otherwise (recommended for 6D orientations). The
    core's ``kinematics::joints::hinge_angle``.

    >>> from imuflow import rotation
    >>> t = np.linspace(0.0, 2.0, 201)
    >>> thigh = rotation.from_axis_angle([1.0, 0.0, 0.0], 0.5 * np.sin(t))
    >>> knee = np.radians(60.0) * (1 - np.cos(3 * t)) / 2
    >>> shank = rotation.multiply(thigh, rotation.from_axis_angle([0.0, 1.0, 0.0], knee))
    >>> shank6d = rotation.multiply([np.cos(0.4), 0.0, 0.0, np.sin(0.4)], shank)  # its own heading
    >>> h = hinge_angle(thigh, shank6d, [0.0, 1.0, 0.0], [0.0, -1.0, 0.0])
    >>> bool(np.abs(h.angle - knee).max() < 1e-9), round(float(h.delta), 6), h.flipped
    (True, -0.8, True)
    """
    a, _ = as_rows(q_proximal, "q_proximal", (4,))
    angle, d, flipped, ex, rms = _core.kin_hinge_angle(
        a,
        _quats(q_distal, "q_distal"),
        as_float(j1, "j1").ravel(),
        as_float(j2, "j2").ravel(),
        _zero_rows(zero, len(a)),
        _heading_rows(heading_window, rate),
    )
    return HingeAngle(angle, d, flipped, ex, rms)


DEFAULT_HEADING_WINDOW = 10.0
"""Seconds either side of each row over which :func:`hinge_angle` and :func:`two_dof_angles`
fit the heading between the sensors' references when given the ``rate``: 6D filters' headings
drift apart, which one constant cannot follow. Chosen by leave-one-seed-out cross-validation
on simulated 3–5-segment chains (``python benches/kinematics_joints.py``: ±10 s in every fold;
held-out hinge RMSE at 40 Hz mean 1.95°, worst 3.82°, against 8.1° / 23.6° with one heading)."""


def _heading_rows(heading_window: int | None, rate: float | None) -> int | None:
    """The heading window in rows: ``heading_window`` when given, else
    :data:`DEFAULT_HEADING_WINDOW` seconds at ``rate``, else ``None`` (one heading)."""
    if heading_window is not None:
        return as_int(heading_window, "heading_window", 1)
    if rate is None:
        return None
    r = as_real(rate, "rate")
    if not (np.isfinite(r) and r > 0):
        raise ImuflowError(f"Expected `rate` to be finite and positive (Hz), got {r}.")
    return int(max(1.0, round(min(DEFAULT_HEADING_WINDOW * r, 2.0**40))))  # 2⁴⁰: beyond any recording


def _zero_rows(zero: slice, n: int) -> tuple[int, int]:
    """A joint's zero rows as a contiguous ``(start, stop)``."""
    if not isinstance(zero, slice):
        raise ImuflowError(f"Expected `zero` to be a slice of rows, got {type(zero).__name__}.")
    start, stop, step = zero.indices(n)
    if step != 1:
        raise ImuflowError(f"Expected `zero` to be a contiguous slice of rows, got step {step}.")
    return start, stop


@dataclass
class TwoDofAngles:
    """A 2-DoF joint's angles (:func:`two_dof_angles`).

    ``angles`` (N, 2): rad, the rotation about ``j1`` (proximal) and about ``j2`` (distal), 0 at
    the zero rows, NaN where a sensor is missing; ``residual`` (N,): rad, how far the distal
    axis leaves the cone it sweeps about ``j1`` (0 for an ideal 2-DoF joint); ``delta`` (rad):
    the distal sensor's reference heading against the proximal one's (``Rz(delta) ⊗
    q_distal``), from the constraint; ``cos_angle``: the cosine of the axes' angle (given or
    fitted); ``excitation``: how well the rows fix ``delta`` (below 0.1: poorly); ``rms``: the
    constraint's residual (cosine units)."""

    angles: F64
    residual: F64
    delta: float
    cos_angle: float
    excitation: float
    rms: float


def two_dof_angles(
    q_proximal: ArrayLike,
    q_distal: ArrayLike,
    j1: ArrayLike,
    j2: ArrayLike,
    *,
    zero: slice = slice(0, 1),
    cos_angle: float | None = None,
    heading_window: int | None = None,
    rate: float | None = None,
) -> TwoDofAngles:
    """The two angles of any 2-DoF joint — an elbow's flexion and pronation, a knee's flexion
    and ab/adduction, a universal joint — from its two sensors' orientations ``(N, 4)`` (6D ones
    suffice) and its axes: ``j1`` fixed in the proximal sensor's frame, ``j2`` in the distal
    one's, so that the joint rotation is ``Rot(j1, a) · C · Rot(j2, b)``. The heading between
    the references comes from the constraint that the axes keep their angle (Laidig et al.
    2017/2019), whose cosine ``cos_angle`` is fitted too unless given; the angles are 0 at the
    mean pose over the rows ``zero``. ``heading_window`` and ``rate`` as for
    :func:`hinge_angle`: given the ``rate``, the heading is fitted per row over
    :data:`DEFAULT_HEADING_WINDOW` seconds either side. The core's
    ``kinematics::joints::two_dof_angles``.

    >>> from imuflow import rotation
    >>> t = np.linspace(0.0, 4.0, 401)
    >>> upper = rotation.from_axis_angle([1.0, 0.0, 0.0], 0.6 * np.sin(t))
    >>> flex, pron = 1.2 * np.sin(0.7 * t) ** 2, 0.8 * np.sin(1.3 * t)
    >>> fore = rotation.multiply(upper, rotation.from_axis_angle([0.0, 0.0, 1.0], flex))
    >>> fore = rotation.multiply(fore, rotation.from_axis_angle([0.0, 1.0, 0.0], pron))
    >>> fore6d = rotation.multiply([np.cos(0.3), 0.0, 0.0, np.sin(0.3)], fore)  # its own heading
    >>> j = two_dof_angles(upper, fore6d, [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    >>> bool(np.abs(j.angles - np.c_[flex, pron]).max() < 1e-9), round(j.delta, 6)
    (True, -0.6)
    >>> round(j.cos_angle, 9) + 0.0
    0.0
    """
    a, _ = as_rows(q_proximal, "q_proximal", (4,))
    angles, residual, d, c, ex, rms = _core.kin_two_dof_angles(
        a,
        _quats(q_distal, "q_distal"),
        as_float(j1, "j1").ravel(),
        as_float(j2, "j2").ravel(),
        None if cos_angle is None else as_real(cos_angle, "cos_angle"),
        _zero_rows(zero, len(a)),
        _heading_rows(heading_window, rate),
    )
    return TwoDofAngles(angles, residual, d, c, ex, rms)


def spherical_angles(
    q_proximal: ArrayLike,
    q_distal: ArrayLike,
    *,
    zero: slice = slice(0, 1),
    delta: float = 0.0,
    seq: str = "ZXY",
    degrees: bool = False,
) -> F64:
    """A spherical (3-DoF) joint — a shoulder, a hip, a ball joint — as the distal sensor's
    rotation in the proximal sensor's frame since the zero pose (the mean over the rows
    ``zero``; identity there): ``r ⊗ C*`` with ``r = q_proximal* ⊗ Rz(delta) ⊗ q_distal``, as
    Euler angles of scipy's naming ``seq`` (:func:`imuflow.rotation.to_euler`; upper case
    intrinsic) ``(N, 3)``, as a rotation vector (``seq="rotvec"``) ``(N, 3)`` or as quaternions
    (``seq="quat"``) ``(N, 4)``. No constraint of a spherical joint fixes the heading between
    the references: ``delta`` (rad) is given — 0 when both share one (9D orientations, or
    references aligned at the start), or from a neighbouring hinge (:func:`hinge_angle`).
    The core's ``kinematics::joints::spherical``.

    >>> from imuflow import rotation
    >>> prox = rotation.from_axis_angle([0.0, 1.0, 0.0], np.linspace(0.0, 1.0, 5))
    >>> rel = rotation.from_euler("ZXY", [[0.0, 0.0, 0.0], [0.5, 0.2, -0.3]] * 2 + [[0.1, 0.0, 0.0]])
    >>> dist = rotation.multiply(prox, rel)
    >>> np.round(spherical_angles(prox, dist)[1], 12)
    array([ 0.5,  0.2, -0.3])
    """
    a, _ = as_rows(q_proximal, "q_proximal", (4,))
    r = _core.kin_spherical(
        a, _quats(q_distal, "q_distal"), as_real(delta, "delta"), _zero_rows(zero, len(a))
    )
    if not isinstance(seq, str):
        raise DTypeError(f"Expected `seq` to be a string, got {type(seq).__name__}.")
    if seq == "quat":
        return r
    if seq == "rotvec":
        return rotation.to_rotvec(r, degrees=degrees)
    return rotation.to_euler(r, seq, degrees=degrees)
