"""The chain's model: segment and joint names, :class:`ArmModel` (side, lengths, shoulder)
and the argument checks shared by the other modules."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow._arrays import F64, as_float, as_instance, as_rows
from imuflow.errors import DTypeError, ImuflowError, ShapeError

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


def _model(model: ArmModel | None, *, required: bool = False) -> ArmModel:
    """``model``, checked (an :class:`ArmModel`), or the default one where it may be None."""
    if model is None and not required:
        return ArmModel()
    return as_instance(model, ArmModel, "model", "a kinematics.ArmModel")


def _window(window: Any, name: str = "window") -> slice:
    """A window of rows: a slice of integer (or None) bounds and no step."""
    if not (
        isinstance(window, slice)
        and window.step in (None, 1)
        and all(
            b is None or (isinstance(b, (int, np.integer)) and not isinstance(b, bool))
            for b in (window.start, window.stop)
        )
    ):
        raise DTypeError(
            f"Expected `{name}` to be a slice of rows (e.g. slice(100, 200)), got {window!r:.60}."
        )
    return window


def _quats(x: ArrayLike, name: str) -> F64:
    a, _ = as_rows(x, name, (4,))
    return a


def _joint(joint: str) -> str:
    j = str(joint).lower()
    if j not in JOINTS:
        raise ImuflowError(f'Expected `joint` to be "shoulder", "elbow" or "wrist", got {joint!r}.')
    return j
