"""The arm simulator: multi-sensor recordings of arm tasks with exact truth — a face over the
core's ``simulate::arm``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from imuflow import _core
from imuflow._arrays import F64, as_int, as_real
from imuflow.kinematics.model import _ID, JOINTS, SEGMENTS, ArmModel, _model, _quats
from imuflow.recording import Recording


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

    model = _model(model)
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
