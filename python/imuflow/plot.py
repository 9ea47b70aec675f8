"""Figures of imuflow's results (matplotlib, an optional extra: ``pip install 'imuflow[plot]'``).

Every function takes imuflow's result objects and returns a :class:`matplotlib.figure.Figure`
(save it with :func:`save`, show it with ``plt.show()``). Where no display is available, the
``Agg`` backend is selected (unless ``MPLBACKEND`` or an earlier ``pyplot`` import chose one).

* :func:`orientation` — Euler angles in a chosen sequence (seed Table 1; ``"ZYX"`` is eq. 9's
  yaw/pitch/roll), with the rows near gimbal lock (§III.1) shaded;
* :func:`error` — total, heading and inclination error against a reference (the metrics of
  BROAD: Laidig, Caruso, Cereatti & Seel, *Data* 6(7):72, 2021; :mod:`imuflow.metrics`);
* :func:`allan` — Allan deviation with the fitted noise terms (seed eq. 2; IEEE Std 952-1997;
  :mod:`imuflow.sensors`);
* :func:`trajectory` — a position track (seed §V.3) with its zero-velocity (stance) phases
  (:func:`imuflow.position.track`);
* :func:`joint_angles` — ISB joint angles (seed §V.2; Wu et al. 2005) with range of motion and
  gimbal-flagged rows (:mod:`imuflow.kinematics`);
* :func:`groups`, :func:`parameter` — an evaluation's bar chart per group and its
  error-versus-parameter curve (BROAD; :class:`imuflow.evaluate.Results`).

>>> import imuflow
>>> from imuflow import plot, simulate
>>> rec = simulate.simulate(simulate.random_motion(5.0, 50.0, seed=1), seed=1)
>>> fig = plot.orientation(imuflow.ComplementaryFilter().run(rec), rec)
>>> [ax.get_ylabel() for ax in fig.axes]
['yaw ψ (Z) (°)', 'pitch θ (Y) (°)', 'roll φ (X) (°)']
>>> plot.close(fig)
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from imuflow import metrics, rotation
from imuflow._arrays import F64, as_rows
from imuflow.errors import ImuflowError
from imuflow.evaluate.errors import MissingDependencyError
from imuflow.kinematics import DEFAULT_GIMBAL_TOL, ArmKinematics, JointAngles, range_of_motion
from imuflow.recording import Recording

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from imuflow.evaluate.results import Results
    from imuflow.position import TrackResult
    from imuflow.sensors import AllanDeviation

__all__ = [
    "allan",
    "close",
    "error",
    "groups",
    "joint_angles",
    "orientation",
    "parameter",
    "pyplot",
    "save",
    "trajectory",
]

#: Names of the seed's roll/pitch/yaw (eq. 9) for the intrinsic ``"ZYX"`` sequence.
_ZYX_NAMES = ("yaw ψ", "pitch θ", "roll φ")
_GIMBAL_COLOUR = "#f4c7c3"
_STANCE_COLOUR = "#c8e6c9"


def pyplot() -> Any:
    """``matplotlib.pyplot``, with the ``Agg`` backend where there is no display.

    Raises :class:`~imuflow.evaluate.MissingDependencyError` (an ``ImportError``) without
    matplotlib.
    """
    try:
        import matplotlib
    except ImportError:
        raise MissingDependencyError("Figures need matplotlib: pip install 'imuflow[plot]'.") from None
    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND") and _headless():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _headless() -> bool:
    if sys.platform.startswith(("win", "darwin")):
        return False
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def save(fig: Figure, path: str | os.PathLike[str], *, dpi: float = 100.0, close: bool = True) -> Path:
    """Saves ``fig`` to ``path`` (format from the suffix) at ``dpi``: a ``figsize`` of
    ``(w, h)`` inches gives ``w·dpi × h·dpi`` pixels. Closes the figure unless ``close=False``.
    An unwritable path raises :class:`~imuflow.errors.ImuflowError` naming it."""
    out = Path(path)
    try:
        fig.savefig(out, dpi=dpi)
    except OSError as e:
        raise ImuflowError(f"Could not write {str(out)!r}: {e.strerror or e}.") from e
    finally:
        if close:
            pyplot().close(fig)
    return out


def close(fig: Figure) -> None:
    """Releases ``fig`` (pyplot keeps every open figure until it is closed)."""
    pyplot().close(fig)


def _quat_of(x: Any, name: str) -> F64:
    """The orientation series of a result object (``.quat``) or an array ``(N, 4)``."""
    q = getattr(x, "quat", x)
    if q is None:
        raise ImuflowError(f"Expected `{name}` to hold an orientation (`quat`), got none.")
    return as_rows(q, name, (4,))[0]


def _time(n: int, recording: Recording | None, rate: float | None) -> tuple[F64, str]:
    if recording is not None:
        if len(recording) != n:
            raise ImuflowError(
                f"Expected the recording to have {n} samples like the result, got {len(recording)}."
            )
        return recording.time, "time (s)"
    if rate is not None:
        return np.arange(n) / float(rate), "time (s)"
    return np.arange(n, dtype=np.float64), "sample"


def _runs(mask: ArrayLike) -> list[tuple[int, int]]:
    """``(start, stop)`` of every run of true values (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _shade(ax: Any, t: F64, mask: ArrayLike, colour: str, label: str | None) -> int:
    """Shades the runs of ``mask`` over time ``t``; returns how many rows are shaded."""
    runs = _runs(mask)
    if not runs:
        return 0
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    # one collection for all runs: a recording can have hundreds, and a patch each is slow
    spans = [(float(t[a]), float(t[b - 1] + step - t[a])) for a, b in runs]
    ax.broken_barh(
        spans, (0.0, 1.0), transform=ax.get_xaxis_transform(), color=colour, lw=0, label=label, zorder=0
    )
    return int(sum(b - a for a, b in runs))


def _broken(y: F64, jump: float) -> F64:
    """A copy of ``y`` with NaN where it jumps by more than ``jump`` (a wrap at ±180°), so the
    line breaks there instead of crossing the plot."""
    out = np.array(y, dtype=np.float64)
    if len(out) > 1:
        big = np.abs(np.diff(out)) > jump
        out[1:][big] = np.nan
    return out


def orientation(
    result: Any,
    recording: Recording | None = None,
    *,
    seq: str = "ZYX",
    gimbal_tol: float = DEFAULT_GIMBAL_TOL,
    reference: bool = True,
    rate: float | None = None,
    title: str | None = None,
) -> Figure:
    """Orientation over time as Euler angles (degrees) in the sequence ``seq`` (scipy's names;
    seed Table 1), one panel per angle, with the rows within ``gimbal_tol`` (rad, default 5°)
    of gimbal lock shaded (:func:`imuflow.rotation.singularity_distance`): there the first and
    third angles are ill-defined and jump, while the quaternion stays smooth.

    ``result`` is anything with a ``quat`` (a :class:`~imuflow.filters.FilterResult`, a
    :class:`~imuflow.position.TrackResult`, a :class:`~imuflow.recording.Recording`) or an
    ``(N, 4)`` array. ``recording`` gives the time axis and, with ``reference``, its ``quat``
    drawn dashed; without it ``rate`` (Hz) or the sample number is the time axis.

    >>> pitch = np.radians(np.arange(0.5, 90.0))  # 0.5° to 89.5°
    >>> q = rotation.from_euler("ZYX", np.column_stack([np.zeros(90), pitch, np.zeros(90)]))
    >>> fig = orientation(q, rate=10.0)
    >>> fig.axes[1].get_legend_handles_labels()[1]  # 85.5° to 89.5° are within 5° of 90°
    ['estimate', 'within 5° of gimbal lock (5 rows)']
    >>> close(fig)
    """
    plt = pyplot()
    q = _quat_of(result, "result")
    t, xlabel = _time(len(q), recording, rate)
    ang = rotation.to_euler(q, seq, suppress_warnings=True)
    near = rotation.singularity_distance(ang, seq) <= float(gimbal_tol)
    deg = np.degrees(ang)
    ref = None
    if reference and recording is not None and recording.quat is not None:
        ref = np.degrees(rotation.to_euler(recording.quat, seq, suppress_warnings=True))
    names = _ZYX_NAMES if seq == "ZYX" else tuple(f"angle {k + 1}" for k in range(3))
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 6.5), sharex=True, layout="constrained")
    tol = np.degrees(float(gimbal_tol))
    for k, ax in enumerate(axes):
        ax.plot(t, _broken(deg[:, k], 180.0), lw=1.0, label="estimate")
        if ref is not None:
            ax.plot(t, _broken(ref[:, k], 180.0), "--", lw=0.9, color="0.3", label="reference")
        if near.any():
            _shade(ax, t, near, _GIMBAL_COLOUR, f"within {tol:.3g}° of gimbal lock ({int(near.sum())} rows)")
        ax.set_ylabel(f"{names[k]} ({seq[k].upper()}) (°)")
        ax.grid(alpha=0.3)
    axes[0].set_title(title or f"Orientation as {seq} Euler angles")
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small", loc="upper right")
    axes[-1].set_xlabel(xlabel)
    return fig


def signals(
    recording: Recording,
    result: Any = None,
    *,
    title: str | None = None,
) -> Figure:
    """The raw signals and a filter's diagnostics on one time axis: the gyroscope (°/s), the
    accelerometer (m/s²) and, when there is one, the magnetometer, one panel each with its three
    axes and its norm; with a :class:`~imuflow.filters.FilterResult` the rows where it found
    rest, skipped the accelerometer or magnetometer correction, held a missing gyroscope row or
    saw a gap are shaded on the panel they concern (rest and gaps on the gyroscope's).

    >>> from imuflow import simulate
    >>> import imuflow
    >>> rec = simulate.simulate(simulate.random_motion(4.0, 50.0, seed=2), seed=2)
    >>> fig = signals(rec, imuflow.ComplementaryFilter().run(rec))
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['gyroscope (°/s)', 'accelerometer (m/s²)', 'magnetometer (µT)']
    >>> close(fig)
    """
    plt = pyplot()
    t, xlabel = _time(len(recording), recording, None)
    panels: list[tuple[str, F64, list[tuple[str, str, str]]]] = [
        (
            "gyroscope (°/s)",
            np.degrees(recording.gyr),
            [("rest", _STANCE_COLOUR, "rest"), ("gap", "#ef9a9a", "gap")],
        ),
        (
            "accelerometer (m/s²)",
            np.asarray(recording.acc),
            [("acc_rejected", "#ffe0b2", "correction skipped")],
        ),
    ]
    if recording.mag is not None:
        panels.append(
            (
                "magnetometer (µT)",
                np.asarray(recording.mag),
                [("mag_rejected", "#e1bee7", "correction skipped")],
            )
        )
    if result is not None:
        panels[0][2].append(("gyr_missing", "#e0e0e0", "missing, held"))
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(9.0, 2.3 * len(panels) + 0.6), sharex=True, layout="constrained"
    )
    for ax, (label, x, flags) in zip(np.atleast_1d(axes), panels, strict=True):
        for k, axis in enumerate("xyz"):
            ax.plot(t, x[:, k], lw=0.7, label=axis)
        ax.plot(t, np.linalg.norm(x, axis=1), lw=0.9, color="k", label="norm")
        if result is not None:
            for name, colour, what in flags:
                mask = getattr(result, name, None)
                if mask is not None and np.any(mask):
                    _shade(ax, t, mask, colour, f"{what} ({int(np.sum(mask))} rows)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="x-small", loc="upper right", ncols=3)
    first = np.atleast_1d(axes)[0]
    first.set_title(
        title or f"Signals{' and diagnostics' if result is not None else ''}: {recording.name or 'recording'}"
    )
    np.atleast_1d(axes)[-1].set_xlabel(xlabel)
    return fig


def error(
    results: Any,
    recording: Recording,
    *,
    remove_heading: bool = False,
    title: str | None = None,
) -> Figure:
    """Error of one or several estimates against ``recording.quat`` over time (degrees): total,
    heading and inclination (BROAD; :func:`imuflow.metrics.error_series`), with each RMSE over the
    recording's scored samples (:attr:`~imuflow.recording.Recording.mask`) in the legend.

    ``results``: a result with ``quat`` (or an ``(N, 4)`` array), or a mapping name → result.
    ``remove_heading`` removes each estimate's constant heading offset first (6D estimates).

    >>> from imuflow import simulate, filters
    >>> rec = simulate.simulate(simulate.random_motion(5.0, 50.0, seed=2), seed=2)
    >>> fig = error({"gyro only": filters.GyroIntegrator().run(rec)}, rec)
    >>> [ax.get_ylabel() for ax in fig.axes]
    ['total (°)', 'heading (°)', 'inclination (°)']
    >>> close(fig)
    """
    if recording.quat is None:
        raise ImuflowError("Expected `recording` to have a reference orientation (`quat`), got none.")
    plt = pyplot()
    named = dict(results) if isinstance(results, Mapping) else {"estimate": results}
    t = recording.time
    mask = recording.mask
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 6.5), sharex=True, layout="constrained")
    for name, res in named.items():
        q = _quat_of(res, name)
        if len(q) != len(recording):
            raise ImuflowError(
                f"Expected `{name}` to have {len(recording)} samples like the recording, got {len(q)}."
            )
        if remove_heading:
            q, _ = metrics.remove_heading_offset(q, recording.quat, mask)
        e = metrics.error_series(q, recording.quat, degrees=True)
        for ax, series in zip(axes, (e.total, e.heading, e.inclination), strict=True):
            ax.plot(t, series, lw=1.0, label=f"{name}: RMSE {metrics.rmse(series, mask):.2f}°")
    if not mask.all():
        for ax in axes:
            _shade(ax, t, ~mask, "0.92", "not scored")
    for ax, label in zip(axes, ("total", "heading", "inclination"), strict=True):
        ax.set_ylabel(f"{label} (°)")
        ax.set_ylim(bottom=0.0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="upper left")
    axes[0].set_title(title or "Orientation error against the reference")
    axes[-1].set_xlabel("time (s)")
    return fig


def allan(
    deviations: AllanDeviation | Mapping[str, AllanDeviation],
    *,
    units: Mapping[str, str] | None = None,
    labels: Sequence[str] = ("x", "y", "z"),
    title: str | None = None,
) -> Figure:
    """Allan deviation on log–log axes, one panel per entry (e.g. ``{"gyr": ..., "acc": ...}``),
    with the fit ``σ²(τ) = N²/τ + (2 ln2/π)·B² + K²τ/3`` (dashed, per channel; seed eq. 2's
    noise density is ``N``) and its terms' asymptotes for the first channel: the random walk
    ``N/√τ`` (slope −½, read at τ = 1 s), the bias instability floor ``0.664·B`` and the rate
    random walk ``K√(τ/3)`` (slope +½, read at τ = 3 s). ``units`` per entry name the signal's
    unit (default: rad/s for ``gyr``, m/s² for ``acc``).

    >>> from imuflow.sensors import allan_deviation
    >>> a = allan_deviation(np.random.default_rng(0).normal(0, 0.01, (20_000, 3)), rate=100.0)
    >>> fig = allan({"gyr": a})
    >>> fig.axes[0].get_xscale(), fig.axes[0].get_yscale()
    ('log', 'log')
    >>> close(fig)
    """
    from imuflow.sensors import AllanDeviation

    plt = pyplot()
    named = {"signal": deviations} if isinstance(deviations, AllanDeviation) else dict(deviations)
    if not named:
        raise ImuflowError("Expected at least one Allan deviation to plot, got none.")
    default_units = {"gyr": "rad/s", "acc": "m/s²", "mag": "field unit"}
    units = {**default_units, **(units or {})}
    fig, axes = plt.subplots(
        1, len(named), figsize=(5.5 * len(named), 4.5), squeeze=False, layout="constrained"
    )
    for ax, (name, dev) in zip(axes[0], named.items(), strict=True):
        dev.plot(ax, fit=True, labels=tuple(labels))
        terms = dev.noise()
        tau = dev.tau
        n, b, k = (
            float(terms.random_walk[0]),
            float(terms.bias_instability[0]),
            float(terms.rate_random_walk[0]),
        )
        unit = units.get(name, "")
        if n > 0:
            ax.loglog(
                tau, n / np.sqrt(tau), ":", color="0.35", lw=1.0, label=f"{labels[0]}: N = {n:.3g} {unit}/√Hz"
            )
        if b > 0:
            ax.axhline(
                np.sqrt(2 * np.log(2) / np.pi) * b,
                color="0.5",
                ls="-.",
                lw=1.0,
                label=f"{labels[0]}: B = {b:.3g} {unit}",
            )
        if k > 0:
            ax.loglog(
                tau,
                k * np.sqrt(tau / 3),
                ":",
                color="0.65",
                lw=1.0,
                label=f"{labels[0]}: K = {k:.3g} {unit}/√s",
            )
        ax.set_ylabel(f"Allan deviation ({unit})" if unit else "Allan deviation")
        ax.set_title(f"{name}")
        lo = np.nanmin(dev.adev[dev.adev > 0]) if (dev.adev > 0).any() else 1e-12
        hi = np.nanmax(dev.adev) if np.isfinite(dev.adev).any() else 1.0
        ax.set_ylim(lo / 3, hi * 3)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize="small")
    if title:
        fig.suptitle(title)
    return fig


def trajectory(
    track: TrackResult,
    *,
    reference: ArrayLike | None = None,
    view: str = "2d",
    title: str | None = None,
) -> Figure:
    """A position track (:func:`imuflow.position.track`) with its zero-velocity (stance) samples.

    ``view="2d"``: the top view (x, y; equal axes) with stance samples marked and the start and
    end, beside the height over time with the stance phases shaded. ``view="3d"``: the path in 3D
    with stance samples marked. ``reference`` ``(N, 3)``: a true path, drawn dashed after
    :func:`imuflow.position.align_heading` (the heading of an inertial track is arbitrary).

    >>> from imuflow import position
    >>> walk = position.simulate_walk(strides=3, rate=100.0)
    >>> rec = walk.ideal()
    >>> res = position.track(rec.gyr, rec.acc, rate=100.0)
    >>> fig = trajectory(res, reference=walk.motion.pos)
    >>> fig.axes[0].get_xlabel(), fig.axes[1].get_ylabel()
    ('x (m)', 'height z (m)')
    >>> close(fig)
    """
    from imuflow import position

    plt = pyplot()
    pos, zupt, t = track.pos, np.asarray(track.zupt, dtype=bool), track.time
    # the reference turned about the vertical onto the estimate, from the estimate's start
    ref = None if reference is None else position.align_heading(reference, pos)[1]
    n = len(track.strides)
    head = title or (
        f"Trajectory: {n} strides, {position.distance(pos):.2f} m"
        + (f", mean stride {float(np.nanmean(track.strides.length)):.2f} m" if n else "")
    )
    v = str(view).lower()
    if v == "3d":
        fig = plt.figure(figsize=(7.5, 6.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], lw=1.0, label="estimate")
        ax.scatter(*pos[zupt].T, s=4, color="tab:green", label="zero velocity (stance)")
        if ref is not None:
            ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "--", color="0.3", lw=0.9, label="reference")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(head)
        ax.legend(fontsize="small")
        return fig
    if v != "2d":
        raise ImuflowError(f'Expected `view` to be "2d" or "3d", got {view!r}.')
    fig, (top, side) = plt.subplots(
        1, 2, figsize=(11.0, 4.8), layout="constrained", gridspec_kw={"width_ratios": [1.0, 1.3]}
    )
    top.plot(pos[:, 0], pos[:, 1], lw=1.0, label="estimate")
    top.plot(pos[zupt, 0], pos[zupt, 1], ".", ms=2.5, color="tab:green", label="zero velocity (stance)")
    if ref is not None:
        top.plot(ref[:, 0], ref[:, 1], "--", color="0.3", lw=0.9, label="reference (heading aligned)")
    top.plot(*pos[0, :2], "o", color="k", ms=5, label="start")
    top.plot(*pos[-1, :2], "s", color="tab:red", ms=5, label="end")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_title("top view")
    top.grid(alpha=0.3)
    top.legend(fontsize="small")
    side.plot(t, pos[:, 2], lw=1.0, label="estimate")
    if ref is not None:
        side.plot(t, ref[:, 2], "--", color="0.3", lw=0.9, label="reference")
    _shade(side, t, zupt, _STANCE_COLOUR, "zero velocity (stance)")
    side.set_xlabel("time (s)")
    side.set_ylabel("height z (m)")
    side.grid(alpha=0.3)
    side.legend(fontsize="small")
    fig.suptitle(head)
    return fig


def joint_angles(
    kinematics: ArmKinematics | JointAngles | Sequence[JointAngles],
    rate: float | None = None,
    *,
    truth: Mapping[str, ArrayLike] | None = None,
    title: str | None = None,
) -> Figure:
    """ISB joint angles over time (degrees), one panel per joint, each angle's range of motion
    (:func:`imuflow.kinematics.range_of_motion`, gimbal-flagged rows left out of the first and
    third angles) in the legend and as dotted lines at its minimum and maximum, and the rows near
    the decomposition's singularity shaded.

    ``kinematics``: an :class:`~imuflow.kinematics.ArmKinematics` (shoulder, elbow and wrist
    when there is one) or :class:`~imuflow.kinematics.JointAngles`. ``rate`` (Hz) gives the time
    axis; ``truth`` maps a joint name to its true angles ``(N, 3)`` in rad (e.g.
    :attr:`~imuflow.kinematics.ArmSimulation.angles`), drawn dashed.

    >>> from imuflow import kinematics
    >>> sim = kinematics.simulate_arm("elbow_flexion", repetitions=1)
    >>> kin = kinematics.arm_kinematics(sim.segments, sim.model)
    >>> fig = joint_angles(kin, sim.rate, truth=sim.angles)
    >>> [ax.get_title() for ax in fig.axes]
    ['shoulder', 'elbow', 'wrist']
    >>> close(fig)
    """
    plt = pyplot()
    if isinstance(kinematics, ArmKinematics):
        joints = [j for j in (kinematics.shoulder, kinematics.elbow, kinematics.wrist) if j is not None]
    elif isinstance(kinematics, JointAngles):
        joints = [kinematics]
    else:
        joints = list(kinematics)
    if not joints:
        raise ImuflowError("Expected joint angles to plot, got none.")
    t, xlabel = _time(len(joints[0]), None, rate)
    fig, axes = plt.subplots(
        len(joints), 1, figsize=(9.0, 2.6 * len(joints) + 0.6), sharex=True, layout="constrained"
    )
    axes = np.atleast_1d(axes)
    for ax, ja in zip(axes, joints, strict=True):
        rom = range_of_motion(ja)
        deg = ja.degrees()
        true = None if truth is None or ja.joint not in truth else np.degrees(np.asarray(truth[ja.joint]))
        for k, name in enumerate(ja.names):
            (line,) = ax.plot(
                t,
                _broken(deg[:, k], 180.0),
                lw=1.0,
                label=f"{name.replace('_', ' ')}: ROM {np.degrees(rom.range[k]):.1f}°",
            )
            if true is not None:
                ax.plot(t, _broken(true[:, k], 180.0), "--", lw=0.8, color=line.get_color())
            for v in (rom.minimum[k], rom.maximum[k]):
                if np.isfinite(v):
                    ax.axhline(np.degrees(v), color=line.get_color(), ls=":", lw=0.7)
        if ja.gimbal.any():
            _shade(ax, t, ja.gimbal, _GIMBAL_COLOUR, f"near the singularity ({int(ja.gimbal.sum())} rows)")
        ax.set_title(ja.joint)
        ax.set_ylabel("angle (°)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="upper right", title="dashed: truth" if true is not None else None)
    axes[-1].set_xlabel(xlabel)
    if title:
        fig.suptitle(title)
    return fig


def groups(results: Results, metric: str = "total", group_order: Sequence[str] | None = None) -> Figure:
    """An evaluation's bar chart: per group, each filter's mean ``metric`` RMSE at its best
    single setting for all trials (BROAD's presentation; :func:`imuflow.evaluate.results.group_table`).

    >>> from imuflow.recording import Recording
    >>> from imuflow.evaluate import evaluate
    >>> q = np.tile([1.0, 0, 0, 0], (10, 1))
    >>> rec = Recording(gyr=np.zeros((10, 3)), acc=np.ones((10, 3)), rate=10.0, quat=q, name="t")
    >>> fig = groups(evaluate({"perfect": lambda g, a, m, r: q}, [rec], workers=1))
    >>> fig.axes[0].get_ylabel()
    'total RMSE (°)'
    >>> close(fig)
    """
    from imuflow.evaluate.results import group_table

    plt = pyplot()
    rows = group_table(results, metric, "best", group_order)
    filters = results.filters
    x = np.arange(len(rows))
    w = 0.8 / max(len(filters), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.7 * len(rows) * max(1, len(filters)) ** 0.5), 4.0))
    for i, f in enumerate(filters):
        ax.bar(x + (i - (len(filters) - 1) / 2) * w, [r[f] for r in rows], w, label=f)
    ax.set_xticks(x, [r["group"] for r in rows], rotation=45, ha="right")
    ax.set_ylabel(f"{metric} RMSE (°)")
    ax.set_title("Mean RMSE per group (best single setting for all trials)")
    ax.legend(fontsize="small")
    fig.tight_layout()
    return fig


def parameter(results: Results, filter: str, metric: str = "total") -> Figure | None:
    """Mean ``metric`` RMSE versus the one varied parameter of ``filter`` (per main group, with
    the best value marked); ``None`` unless exactly one parameter varies in the grid."""
    from imuflow.evaluate.results import main_groups

    settings = sorted(k for (f, k) in results.params if f == filter)
    ps = [results.params[(filter, k)] for k in settings]
    varied = [n for n in (ps[0] if ps else {}) if len({repr(p.get(n)) for p in ps}) > 1]
    if len(varied) != 1:
        return None
    name = varied[0]
    xs = np.array([float(p[name]) for p in ps])
    v = results.values(filter, metric)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for g in main_groups(results):
        ax.plot(xs, v[:, results.members(g)].mean(axis=1), marker=".", label=g or "all trials")
    best = results.best(metric)[filter]
    ax.axvline(
        float(best.params[name]), color="0.5", linestyle=":", label=f"best {name}={best.params[name]:.3g}"
    )
    if xs.min() > 0 and xs.max() / xs.min() > 20:
        ax.set_xscale("log")
    ax.set_xlabel(name)
    ax.set_ylabel(f"mean {metric} RMSE (°)")
    ax.set_title(f"{filter}: error vs {name}")
    ax.legend(fontsize="small")
    fig.tight_layout()
    return fig
