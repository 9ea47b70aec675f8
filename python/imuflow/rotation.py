"""Rotation maths: quaternions, rotation matrices, Euler angles and rotation vectors.

Implements the seed paper's §III (L. Bai, "3D Orientation Estimation Using Inertial Sensors"):
quaternions and vector rotation (eqs. 10–11), the 2D rotation (eqs. 3–5), the elementary
rotations ``Rx, Ry, Rz`` (eqs. 6–8), ``R_GS = Rz(ψ)·Ry(θ)·Rx(φ)`` (eq. 9, the intrinsic ``"ZYX"``
sequence), and Euler angles in all 12 sequences (Table 1) with gimbal-lock handling (§III.1).

Conventions
-----------
* Quaternions are scalar first ``(w, x, y, z)`` with the Hamilton product. An orientation ``q``
  maps sensor-frame vectors into the global frame: ``v_G = q ⊗ v_S ⊗ q*``.
* Batches are ``(N, 4)`` quaternions, ``(N, 3, 3)`` matrices, ``(N, 3)`` vectors or angles; one
  sample ``(4,)``, ``(3, 3)`` or ``(3,)`` works and returns the same rank. Where two arguments
  are taken, one sample broadcasts against many.
* Euler sequences are named as in scipy: upper case intrinsic, lower case extrinsic. Angles are
  given and returned in the order the sequence names the axes; for the seed's roll ``φ``, pitch
  ``θ`` and yaw ``ψ`` use ``"ZYX"`` with ``(ψ, θ, φ)``.
* Functions that read a quaternion as an orientation normalise it first (as scipy does);
  ``multiply`` and ``conjugate`` are the plain algebraic operations.

Missing data: a row containing NaN gives an all-NaN row of the result and nothing else;
infinite values, zero-norm quaternions and non-rotation matrices raise :mod:`imuflow.errors`
exceptions naming the argument and row. All loops run in Rust with the GIL released;
large batches use one thread per core (:func:`imuflow.set_num_threads` sets how many).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from imuflow import _core
from imuflow._arrays import F64, as_real, as_rows, as_scalars, shaped
from imuflow.errors import DTypeError, ImuflowError

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation

__all__ = [
    "Alignment",
    "align_vectors",
    "angle_between",
    "approx_equal",
    "canonical",
    "conjugate",
    "from_axis_angle",
    "from_euler",
    "from_matrix",
    "from_rotvec",
    "from_scipy",
    "inverse",
    "make_continuous",
    "mean",
    "multiply",
    "normalize",
    "relative",
    "resample",
    "rot2d",
    "rotate",
    "rx",
    "ry",
    "rz",
    "singularity_distance",
    "slerp",
    "to_axis_angle",
    "to_euler",
    "to_matrix",
    "to_rotvec",
    "to_scipy",
]

Q = (4,)
V = (3,)
M = (3, 3)


def _quat(q: ArrayLike, name: str = "q") -> tuple[F64, bool]:
    return as_rows(q, name, Q)


def _unary(fn: Any, q: ArrayLike) -> F64:
    a, single = _quat(q)
    return shaped(fn(a), single, Q)


def _binary(fn: Any, p: ArrayLike, q: ArrayLike, shape: tuple[int, ...] = Q) -> Any:
    (a, sa), (b, sb) = _quat(p, "p"), _quat(q, "q")
    return shaped(fn(a, b), sa and sb, shape)


def multiply(p: ArrayLike, q: ArrayLike) -> F64:
    """Hamilton product ``p ⊗ q`` (not normalised): first ``q``, then ``p``, as orientations.

    >>> multiply([0, 1, 0, 0], [0, 0, 1, 0])  # i ⊗ j = k
    array([0., 0., 0., 1.])
    """
    return _binary(_core.quat_multiply, p, q)


def conjugate(q: ArrayLike) -> F64:
    """``q* = (w, −x, −y, −z)``, the inverse rotation of a unit quaternion.

    >>> conjugate([1.0, 2.0, 3.0, 4.0])
    array([ 1., -2., -3., -4.])
    """
    return _unary(_core.quat_conjugate, q)


def inverse(q: ArrayLike) -> F64:
    """``q⁻¹ = q* / |q|²``; zero norm raises :class:`~imuflow.errors.ZeroNormError`.

    >>> inverse([2.0, 0.0, 0.0, 0.0])
    array([ 0.5, -0. , -0. , -0. ])
    """
    return _unary(_core.quat_inverse, q)


def normalize(q: ArrayLike) -> F64:
    """``q / |q|``; zero norm raises :class:`~imuflow.errors.ZeroNormError`.

    >>> normalize([0.0, 3.0, 0.0, 4.0])
    array([0. , 0.6, 0. , 0.8])
    """
    return _unary(_core.quat_normalize, q)


def canonical(q: ArrayLike) -> F64:
    """Normalised with ``w ≥ 0`` (``q`` and ``−q`` are one rotation; this picks one).

    >>> canonical([-1.0, 0.0, 0.0, 0.0])
    array([ 1., -0., -0., -0.])
    """
    return _unary(_core.quat_canonical, q)


def rotate(q: ArrayLike, v: ArrayLike, inverse: bool = False) -> F64:
    """Rotates vectors from the sensor to the global frame, ``q ⊗ v ⊗ q*`` (seed eq. 11).

    With ``inverse=True`` the global-frame vectors are expressed in the sensor frame instead
    (``q* ⊗ v ⊗ q``), e.g. to predict what an accelerometer reads of gravity.

    >>> q = from_euler("ZYX", [np.pi / 2, 0, 0])  # yaw 90°
    >>> rotate(q, [1.0, 0.0, 0.0]).round(12)
    array([0., 1., 0.])
    """
    (a, sa), (b, sb) = _quat(q), as_rows(v, "v", V)
    return shaped(_core.quat_rotate(a, b, bool(inverse)), sa and sb, V)


def relative(p: ArrayLike, q: ArrayLike) -> F64:
    """``conj(p) ⊗ q``: the rotation from ``p`` to ``q``, expressed in ``p``'s frame.

    >>> relative([1, 0, 0, 0], from_rotvec([0, 0, 0.5])).round(6)
    array([0.968912, 0.      , 0.      , 0.247404])
    """
    return _binary(_core.quat_relative, p, q)


def angle_between(p: ArrayLike, q: ArrayLike) -> Any:
    """The angle (rad, in [0, π]) of ``relative(p, q)``; sign-invariant.

    >>> round(angle_between([1, 0, 0, 0], from_rotvec([0, 0.3, 0])), 15)
    0.3
    """
    (a, sa), (b, sb) = _quat(p, "p"), _quat(q, "q")
    out = _core.quat_angle_between(a, b)
    return float(out[0]) if sa and sb else out


def slerp(p: ArrayLike, q: ArrayLike, t: ArrayLike) -> F64:
    """Spherical linear interpolation from ``p`` (``t = 0``) to ``q`` (``t = 1``), shorter arc.

    ``t`` is a scalar or ``(N,)``; ``p``, ``q`` and ``t`` broadcast against each other. ``t``
    outside [0, 1] extrapolates along the same great circle (``t = 2`` turns twice as far);
    the result is a unit quaternion for every finite ``t``. To interpolate a whole orientation
    series at new times use :func:`resample`.

    >>> float(angle_between(slerp([1, 0, 0, 0], from_rotvec([0, 0, 1.0]), 0.25), [1, 0, 0, 0]))
    0.25
    """
    (a, sa), (b, sb) = _quat(p, "p"), _quat(q, "q")
    tt, st = as_scalars(t, "t")
    return shaped(_core.quat_slerp(a, b, tt), sa and sb and st, Q)


def make_continuous(q: ArrayLike) -> F64:
    """Flips signs along a time series so consecutive samples stay close (``q ≡ −q``).

    NaN rows are kept and skipped (the next valid row is compared with the last valid one).

    >>> make_continuous([[1, 0, 0, 0], [-1, 0, 0, 0]])[:, 0]
    array([1., 1.])
    """
    a, single = _quat(q)
    return shaped(_core.quat_make_continuous(a), single, Q)


def mean(q: ArrayLike, weights: ArrayLike | None = None) -> F64:
    """The mean orientation, ``(4,)``, by the eigenvector method of Markley et al. (2007).

    Sign-invariant; ``weights`` (``(N,)``, one per row, non-negative, not all zero) are
    optional. NaN rows are left out; if every row is NaN the result is NaN. An empty ``q`` is an
    error (it has no mean).

    >>> mean([[1, 0, 0, 0], [-1, 0, 0, 0]])
    array([1., 0., 0., 0.])
    """
    a, _ = _quat(q)
    w = None if weights is None else as_scalars(weights, "weights")[0]
    return _core.quat_mean(a, w).reshape(4)


def _elementary(fn: Any, angle: ArrayLike, degrees: bool, shape: tuple[int, ...] = M) -> F64:
    a, single = as_scalars(angle, "angle")
    if degrees:
        a = np.deg2rad(a)
    return shaped(fn(a), single, shape)


def rx(angle: ArrayLike, degrees: bool = False) -> F64:
    """``Rx(φ)``, seed eq. 6; ``(3, 3)`` for a scalar, ``(N, 3, 3)`` for ``(N,)``.

    >>> rx(90, degrees=True).round(12)
    array([[ 1.,  0.,  0.],
           [ 0.,  0., -1.],
           [ 0.,  1.,  0.]])
    """
    return _elementary(_core.mat_rx, angle, degrees)


def ry(angle: ArrayLike, degrees: bool = False) -> F64:
    """``Ry(θ)``, seed eq. 7.

    >>> ry(90, degrees=True).round(12)
    array([[ 0.,  0.,  1.],
           [ 0.,  1.,  0.],
           [-1.,  0.,  0.]])
    """
    return _elementary(_core.mat_ry, angle, degrees)


def rz(angle: ArrayLike, degrees: bool = False) -> F64:
    """``Rz(ψ)``, seed eq. 8.

    >>> rz(90, degrees=True).round(12)
    array([[ 0., -1.,  0.],
           [ 1.,  0.,  0.],
           [ 0.,  0.,  1.]])
    """
    return _elementary(_core.mat_rz, angle, degrees)


def rot2d(angle: ArrayLike, degrees: bool = False) -> F64:
    """The 2D rotation ``R(θ)`` of seed eqs. 3–5; ``(2, 2)`` or ``(N, 2, 2)``.

    >>> rot2d(90, degrees=True).round(12) @ [1.0, 0.0]
    array([0., 1.])
    """
    return _elementary(_core.mat_rot2d, angle, degrees, (2, 2))


def to_matrix(q: ArrayLike) -> F64:
    """Rotation matrices ``R_GS`` (columns are the sensor axes in the global frame).

    >>> to_matrix(from_euler("ZYX", [0.1, 0.2, 0.3])).round(12).tolist() == (
    ...     rz(0.1) @ ry(0.2) @ rx(0.3)).round(12).tolist()
    True
    """
    a, single = _quat(q)
    return shaped(_core.quat_to_matrix(a), single, M)


def from_matrix(matrix: ArrayLike, atol: float = 1e-6) -> F64:
    """Rotation matrices to unit quaternions (``w ≥ 0``) by Shepperd's method.

    A matrix whose ``MᵀM`` or determinant deviates from ``I`` or 1 by more than ``atol`` raises
    :class:`~imuflow.errors.NotOrthonormalError` instead of being silently projected. A matrix
    within ``atol`` that is not a rotation to rounding is first replaced by its nearest rotation
    (the orthogonal polar factor by SVD, with the determinant fixed to +1; Frobenius-nearest),
    so ``atol=np.inf`` orthogonalises any non-zero matrix, as scipy's ``from_matrix`` does.

    >>> from_matrix(np.eye(3))
    array([1., 0., 0., 0.])
    >>> to_rotvec(from_matrix(0.5 * rz(90, degrees=True), atol=np.inf), degrees=True).round(9) + 0.0
    array([ 0.,  0., 90.])
    """
    a, single = as_rows(matrix, "matrix", M)
    return shaped(_core.quat_from_matrix(a, as_real(atol, "atol")), single, Q)


def from_euler(seq: str, angles: ArrayLike, degrees: bool = False) -> F64:
    """Euler angles to quaternions, for any of the 12 sequences (scipy's naming).

    ``angles`` is ``(N, 3)`` or ``(3,)``, in the order ``seq`` names the axes.

    >>> from_euler("ZYX", [90, 0, 0], degrees=True).round(6)  # yaw 90°
    array([0.707107, 0.      , 0.      , 0.707107])
    """
    a, single = as_rows(angles, "angles", V)
    if degrees:
        a = np.deg2rad(a)
    return shaped(_core.quat_from_euler(str(seq), a), single, Q)


def to_euler(q: ArrayLike, seq: str = "ZYX", degrees: bool = False, suppress_warnings: bool = False) -> F64:
    """Quaternions to Euler angles in the order ``seq`` names the axes.

    The default, ``"ZYX"``, gives the seed's ``(yaw ψ, pitch θ, roll φ)``. First and third angles
    are in [−π, π); the middle one in [−π/2, π/2] (Tait–Bryan) or [0, π] (proper Euler).

    Gimbal lock (middle angle within 1e-7 rad of ±π/2, or of 0/π for proper sequences): the first
    and third angles are not separable, the third is set to zero and one ``UserWarning`` is
    issued per call (unless ``suppress_warnings``); the rotation itself is still exact.

    >>> to_euler(from_euler("ZYX", [0.3, 0.2, 0.1])).round(12)
    array([0.3, 0.2, 0.1])
    """
    a, single = _quat(q)
    angles, locked = _core.quat_to_euler(a, str(seq))
    if locked and not suppress_warnings:
        warnings.warn(
            f"Gimbal lock detected in {locked} of {len(a)} rotations: the first and third angles "
            "are not separable there; the third angle is set to zero.",
            UserWarning,
            stacklevel=2,
        )
    if degrees:
        angles = np.rad2deg(angles)
    return shaped(angles, single, V)


def singularity_distance(angles: ArrayLike, seq: str = "ZYX", degrees: bool = False) -> Any:
    """How far Euler angles are from gimbal lock (§III.1): the middle angle's distance from its
    singular value, ±90° for Tait–Bryan sequences (``"ZYX"``: pitch), 0° or 180° for proper ones.

    ``angles`` ``(N, 3)`` or ``(3,)`` as :func:`to_euler` returns them (in degrees with
    ``degrees=True``, and the distance then too); NaN rows give NaN. Within a distance ``d`` an
    orientation error ``ε`` can become an error of up to ``ε/sin d`` in the first and third
    angles: plots shade the rows closer than a few degrees (:func:`imuflow.plot.orientation`).

    >>> singularity_distance([[30.0, 85.0, 20.0], [0.0, -90.0, 0.0]], "ZYX", degrees=True).round(9)
    array([5., 0.])
    """
    a, single = as_rows(angles, "angles", V)
    if degrees:
        a = np.deg2rad(a)
    d = _core.euler_singularity_distance(a, str(seq))
    if degrees:
        d = np.rad2deg(d)
    return d[0] if single else d


def from_rotvec(rotvec: ArrayLike, degrees: bool = False) -> F64:
    """Rotation vectors (axis × angle) to unit quaternions.

    >>> from_rotvec([0, 0, 180], degrees=True).round(12)
    array([0., 0., 0., 1.])
    """
    a, single = as_rows(rotvec, "rotvec", V)
    if degrees:
        a = np.deg2rad(a)
    return shaped(_core.quat_from_rotvec(a), single, Q)


def to_rotvec(q: ArrayLike, degrees: bool = False) -> F64:
    """Quaternions to rotation vectors with angle in [0, π].

    >>> to_rotvec([0, 0, 0, 1], degrees=True).round(9)
    array([  0.,   0., 180.])
    """
    a, single = _quat(q)
    out = _core.quat_to_rotvec(a)
    return shaped(np.rad2deg(out) if degrees else out, single, V)


def from_axis_angle(axis: ArrayLike, angle: ArrayLike, degrees: bool = False) -> F64:
    """Rotation by ``angle`` about ``axis`` (normalised here), seed eq. 10.

    >>> from_axis_angle([0, 0, 2], 90, degrees=True).round(6)
    array([0.707107, 0.      , 0.      , 0.707107])
    """
    (ax, sa), (an, sn) = as_rows(axis, "axis", V), as_scalars(angle, "angle")
    if degrees:
        an = np.deg2rad(an)
    return shaped(_core.quat_from_axis_angle(ax, an), sa and sn, Q)


def to_axis_angle(q: ArrayLike, degrees: bool = False) -> tuple[F64, Any]:
    """Unit axes and angles in [0, π]; the identity gets the axis ``(1, 0, 0)``.

    >>> axis, angle = to_axis_angle([0, 0, 0, 1])
    >>> axis, float(angle)
    (array([0., 0., 1.]), 3.141592653589793)
    """
    a, single = _quat(q)
    axis, angle = _core.quat_to_axis_angle(a)
    if degrees:
        angle = np.rad2deg(angle)
    if single:
        return axis.reshape(3), float(angle[0])
    return axis, angle


def to_scipy(q: ArrayLike) -> Rotation:
    """A :class:`scipy.spatial.transform.Rotation` of the same rotations (scipy imported lazily).

    >>> to_scipy([1.0, 0.0, 0.0, 0.0]).as_quat()  # scipy stores scalar last
    array([0., 0., 0., 1.])
    """
    from scipy.spatial.transform import Rotation

    a, single = _quat(q)
    if np.isnan(a).any():
        raise ImuflowError(
            f"Expected `q` to have no missing (NaN) rows for a scipy Rotation, got one in row "
            f"{int(np.argmax(np.isnan(a).any(axis=1)))}."
        )
    r = Rotation.from_quat(np.roll(normalize(a), -1, axis=1))
    return r[0] if single else r


def from_scipy(r: Rotation) -> F64:
    """Scalar-first quaternions of a :class:`scipy.spatial.transform.Rotation`.

    >>> from scipy.spatial.transform import Rotation
    >>> from_scipy(Rotation.identity())
    array([1., 0., 0., 0.])
    """
    as_quat = getattr(r, "as_quat", None)
    if not callable(as_quat):
        raise DTypeError(f"Expected `r` to be a scipy Rotation, got {type(r).__name__}.")
    xyzw = np.asarray(as_quat(), dtype=np.float64)
    return np.ascontiguousarray(np.roll(xyzw, 1, axis=-1))


@dataclass(frozen=True)
class Alignment:
    """The result of :func:`align_vectors`.

    Attributes
    ----------
    quat : (4,)
        The unit quaternion ``q`` (``w ≥ 0``) with ``a ≈ rotate(q, b)``.
    rssd : float
        ``√(Σ wᵢ |aᵢ − R bᵢ|²)`` (in the vectors' unit); infinitely weighted pairs count 0.
    sensitivity : (3, 3)
        The sensitivity matrix of the estimate (NaN for one pair or an infinite weight): with
        weights ``1/σᵢ²`` it is the covariance of the rotation-vector error in rad², as scipy's.
    """

    quat: F64
    rssd: float
    sensitivity: F64


def align_vectors(a: ArrayLike, b: ArrayLike, weights: ArrayLike | None = None) -> Alignment:
    """The rotation that best maps vectors ``b`` onto vectors ``a`` (Wahba's problem).

    Minimises ``½ Σ wᵢ |aᵢ − R bᵢ|²`` over rotations by the SVD of ``Σ wᵢ aᵢ bᵢᵀ`` (Kabsch),
    exactly as scipy's ``Rotation.align_vectors(a, b, weights)``: ``a`` are the vectors in the
    target frame (e.g. global), ``b`` the same vectors in the source frame (e.g. sensor), so the
    result is the orientation ``q`` with ``a ≈ rotate(q, b)``. ``weights`` are non-negative,
    one per pair; one may be ``inf`` (that pair is aligned exactly, the others about it). A
    single pair gives the shortest-arc rotation. Used to align an IMU with a reference system
    from matched directions (gravity and field, or axes of a calibration pose).

    >>> b = np.eye(3)[:2]                      # x and y of the sensor
    >>> a = rotate(from_rotvec([0, 0, 0.5]), b)  # ... seen in the global frame
    >>> r = align_vectors(a, b)
    >>> to_rotvec(r.quat).round(12) + 0.0, r.rssd < 1e-12
    (array([0. , 0. , 0.5]), True)
    """
    (aa, _), (bb, _) = as_rows(a, "a", V), as_rows(b, "b", V)
    w = None if weights is None else as_scalars(weights, "weights")[0]
    q, rssd, sens = _core.rot_align_vectors(aa, bb, w)
    return Alignment(q.reshape(4), float(rssd), sens)


def resample(times: ArrayLike, q: ArrayLike, new_times: ArrayLike) -> F64:
    """An orientation series ``q`` (one row per strictly increasing ``times``, s) at
    ``new_times`` (s), by slerp between neighbouring keys, as scipy's ``Slerp(times, r)(new)``.

    ``new_times`` must lie within ``[times[0], times[-1]]`` (no extrapolation; any order). Use it
    to put an IMU's orientations and a reference system's on common times. NaN keys make the
    intervals next to them NaN; NaN new times give NaN rows.

    >>> q = from_rotvec([[0, 0, 0], [0, 0, 1.0]])
    >>> to_rotvec(resample([0.0, 2.0], q, [0.5, 1.0])).round(12) + 0.0
    array([[0.  , 0.  , 0.25],
           [0.  , 0.  , 0.5 ]])
    """
    t, _ = as_scalars(times, "times")
    a, _ = _quat(q)
    nt, single = as_scalars(new_times, "new_times")
    return shaped(_core.rot_resample(t, a, nt), single, Q)


def approx_equal(p: ArrayLike, q: ArrayLike, atol: float = 1e-8, degrees: bool = False) -> Any:
    """Whether ``p`` and ``q`` are the same rotations within ``atol`` (rad, or degrees with
    ``degrees=True``), ``q ≡ −q``; broadcasts as :func:`angle_between`. As scipy's
    ``Rotation.approx_equal`` (whose default ``atol`` is also ~1e-8 rad). NaN rows are unequal.

    >>> approx_equal([1, 0, 0, 0], [-1, 0, 0, 1e-9]), approx_equal([1, 0, 0, 0], from_rotvec([0, 0, 0.1]))
    (True, False)
    """
    (a, sa), (b, sb) = _quat(p, "p"), _quat(q, "q")
    tol = as_real(atol, "atol")
    out = _core.rot_approx_equal(a, b, float(np.deg2rad(tol)) if degrees else tol)
    return bool(out[0]) if sa and sb else out
