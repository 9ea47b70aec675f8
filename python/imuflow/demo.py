"""``python -m imuflow demo``: imuflow end to end on built-in, simulated data (no downloads).

A 60 s recording of smooth random 3D motion (rotation and translation) is simulated with a typical
MEMS error model (:mod:`imuflow.simulate`) and a magnet brought near the sensor for 5 s; every
orientation filter (:mod:`imuflow.filters`) then estimates the orientation, and the BROAD error
metrics (:mod:`imuflow.metrics`) score it against the simulation's truth, 9D and 6D. The seed's
Fig. 5 gimbal-lock situation is shown first (:mod:`imuflow.rotation`).

Then a simulated upper-limb session (seed §V.2, :mod:`imuflow.kinematics`): four sensors on trunk,
upper arm, forearm and hand, mounted up to 20° off, MEMS errors, three reaching movements; the
offline orientation of each sensor, a static N-pose calibration, the ISB joint angles and the task
metrics, scored against the simulation's truth.

The report folder (``--out DIR``, by default ``imuflow-demo`` in the current directory) holds
``report.md`` (the tables as text), ``report.html`` (one self-contained page) and, with
matplotlib, the figures as PNG files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imuflow import filters, kinematics, metrics, rotation, simulate
from imuflow.errors import ImuflowError


def gimbal_lock_table() -> str:
    """Yaw/pitch/roll of a sensor pitched towards 90°: at 90° only yaw − roll is defined.

    >>> print(gimbal_lock_table().splitlines()[0])
    A sensor pitched towards 90° (seed Fig. 5): Euler angles break, the quaternion does not
    """
    lines = ["A sensor pitched towards 90° (seed Fig. 5): Euler angles break, the quaternion does not"]
    for pitch in (0.0, 45.0, 89.0, 90.0):
        q = rotation.from_euler("ZYX", [30.0, pitch, 20.0], degrees=True)
        ypr = rotation.to_euler(q, "ZYX", degrees=True, suppress_warnings=True)
        err = np.degrees(rotation.angle_between(q, rotation.from_euler("ZYX", ypr, degrees=True)))
        lines.append(
            f"  pitch {pitch:4.0f}°  q = {np.array2string(q, precision=4, floatmode='fixed')}"
            f"  yaw/pitch/roll = {np.array2string(ypr, precision=1, floatmode='fixed')}°"
            f"  round trip {err:.0e}°"
        )
    return "\n".join(lines)


def demo_recording(seed: int = 0) -> simulate.Recording:
    """The demo's recording: 60 s at 100 Hz, MEMS errors, a magnet near the sensor at 30–35 s."""
    motion = simulate.random_motion(60.0, 100.0, seed=seed, peak_rate=3.0, peak_acc=3.0)
    errors = simulate.ImuErrors(disturbances=[simulate.Disturbance(30.0, 35.0, [15.0, -10.0, 5.0])])
    return simulate.simulate(motion, errors, seed=seed, name="demo")


def filter_table(seed: int = 0) -> str:
    """Each filter's total / heading / inclination RMSE (°) on :func:`demo_recording`.

    >>> print(filter_table().splitlines()[0])
    Orientation filters on a simulated 60 s recording (MEMS errors, magnet at 30–35 s)
    """
    rec = demo_recording(seed)
    assert rec.quat is not None and rec.rate is not None
    rows: list[tuple[str, filters.Estimator]] = [
        ("GyroIntegrator", filters.GyroIntegrator()),
        ("EulerComplementaryFilter", filters.EulerComplementaryFilter()),
        ("Madgwick", filters.Madgwick()),
        ("Mahony", filters.Mahony()),
        ("KalmanFilter", filters.KalmanFilter()),
        ("ComplementaryFilter", filters.ComplementaryFilter()),
        ("OfflineEstimator", filters.OfflineEstimator()),
    ]
    lines = [
        "Orientation filters on a simulated 60 s recording (MEMS errors, magnet at 30–35 s)",
        f"{'RMSE in degrees':<31}{'9D total':>9}{'heading':>9}{'incl.':>7}{'6D total':>10}{'incl.':>7}",
    ]
    for name, f in rows:
        e9 = metrics.broad_errors(f.run(rec.gyr, rec.acc, rec.mag, rate=rec.rate).quat, rec.quat)
        q6 = f.run(rec.gyr, rec.acc, rate=rec.rate).quat
        e6 = metrics.broad_errors(q6, rec.quat, remove_heading=True)
        lines.append(
            f"{name:<31}{e9.total:9.2f}{e9.heading:9.2f}{e9.inclination:7.2f}{e6.total:10.2f}"
            f"{e6.inclination:7.2f}"
        )
    return "\n".join(lines)


@dataclass
class ArmSession:
    """The demo's upper-limb session: the simulation, the estimated kinematics and metrics."""

    sim: kinematics.ArmSimulation
    kin: kinematics.ArmKinematics
    metrics: kinematics.TaskMetrics
    #: Joint-angle RMSE against the truth (degrees) per joint and angle, gimbal-flagged rows left out.
    rmse: dict[str, dict[str, float]]
    #: Hand position RMSE in the trunk frame, m.
    hand_rmse: float


def arm_session(seed: int = 0) -> ArmSession:
    """Three simulated reaches, four sensors (±20° mountings, MEMS errors) → offline
    orientations → static N-pose calibration → ISB joint angles and task metrics.

    >>> s = arm_session()
    >>> len(s.metrics.repetitions), s.rmse["elbow"]["flexion"] < 5.0
    (3, True)
    """
    sim = kinematics.simulate_arm("reach", repetitions=1, mount_error=float(np.radians(20.0)), seed=seed)
    q = kinematics.orientations(sim.recordings, filters.OfflineEstimator())
    cal = kinematics.calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
    kin = kinematics.arm_kinematics(cal.segments(q), sim.model)
    rmse: dict[str, dict[str, float]] = {}
    for ja in (kin.shoulder, kin.elbow, kin.wrist):
        assert ja is not None
        ok = ~ja.gimbal & ~ja.missing
        d = np.degrees(np.angle(np.exp(1j * (ja.angles[ok] - sim.angles[ja.joint][ok]))))
        rmse[ja.joint] = {n: float(np.sqrt(np.mean(d[:, i] ** 2))) for i, n in enumerate(ja.names)}
    truth = kinematics.forward_kinematics(sim.model, *(sim.segments[k] for k in kinematics.SEGMENTS))
    hand = float(np.sqrt(np.mean(np.sum((kin.positions.hand_trunk - truth.hand_trunk) ** 2, axis=1))))
    return ArmSession(sim, kin, kinematics.task_metrics(kin, sim.rate), rmse, hand)


def arm_tables(s: ArmSession) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The session's joint-angle table (RMSE, estimated and true range of motion, degrees) and
    its per-repetition task-metrics table."""
    angles = []
    for ja in (s.kin.shoulder, s.kin.elbow, s.kin.wrist):
        assert ja is not None
        rom = kinematics.range_of_motion(ja).range
        true_rom = kinematics.range_of_motion(s.sim.angles[ja.joint][~ja.gimbal]).range
        for i, n in enumerate(ja.names):
            angles.append(
                {
                    "joint": ja.joint,
                    "angle": n,
                    "RMSE (°)": s.rmse[ja.joint][n],
                    "ROM (°)": float(np.degrees(rom[i])),
                    "true ROM (°)": float(np.degrees(true_rom[i])),
                }
            )
    m = s.metrics
    reps = [
        {
            "repetition": k + 1,
            "movement time (s)": float(m.movement_time[k]),
            "hand path (m)": float(m.path_length[k]),
            "reach (m)": float(m.reach_extent[k]),
            "SPARC": float(m.sparc[k]),
            "elbow flexion ROM (°)": float(np.degrees(m.rom["elbow"].range[k, 0])),
        }
        for k in range(len(m.repetitions))
    ]
    return angles, reps


def _text_table(rows: list[dict[str, Any]]) -> str:
    cols = list(rows[0])
    cells = [[f"{v:.2f}" if isinstance(v, float) else str(v) for v in r.values()] for r in rows]
    width = [max(len(c), *(len(r[i]) for r in cells)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.rjust(w) for c, w in zip(cols, width, strict=True))]
    lines += ["  ".join(v.rjust(w) for v, w in zip(r, width, strict=True)) for r in cells]
    return "\n".join("  " + line for line in lines)


def arm_text(s: ArmSession) -> str:
    """The session as console text."""
    angles, reps = arm_tables(s)
    return "\n".join(
        [
            "A simulated upper-limb session (seed §V.2): 3 reaches, 4 sensors mounted up to 20° off,",
            "  MEMS errors; offline orientations, static N-pose calibration, ISB joint angles vs the truth",
            _text_table(angles),
            f"  hand position in the trunk frame: RMSE {1000 * s.hand_rmse:.1f} mm",
            _text_table(reps),
        ]
    )


def write_report(out_dir: str | os.PathLike[str], gimbal: str, table: str, s: ArmSession) -> list[Path]:
    """The demo's report folder: ``report.md`` always; ``report.html`` (self-contained) and, with
    matplotlib, the figures ``orientation.png``, ``error.png`` and ``joint_angles.png``."""
    from imuflow import report

    d = Path(out_dir)
    angles, reps = arm_tables(s)
    md = "\n".join(
        [
            "# imuflow demo",
            "",
            "## Gimbal lock (seed Fig. 5)",
            "",
            "```",
            gimbal,
            "```",
            "",
            "## Orientation filters",
            "",
            "```",
            table,
            "```",
            "",
            "## Upper-limb session",
            "",
            "```",
            arm_text(s),
            "```",
            "",
        ]
    )
    try:
        d.mkdir(parents=True, exist_ok=True)
        (d / "report.md").write_text(md, encoding="utf-8")
    except OSError as e:
        raise ImuflowError(f"Could not write the demo report to {str(d)!r}: {e.strerror or e}.") from e
    files = [d / "report.md"]
    figs: dict[str, Any] = {}
    try:
        from imuflow import plot

        plot.pyplot()
    except ImportError:
        note = "Figures need matplotlib: pip install 'imuflow[plot]'."
    else:
        note = ""
        rec = demo_recording()
        res = filters.ComplementaryFilter().run(rec)
        figs["orientation"] = plot.orientation(res, rec, title="ComplementaryFilter on the demo recording")
        figs["error"] = plot.error(
            {"ComplementaryFilter": res, "GyroIntegrator": filters.GyroIntegrator().run(rec)}, rec
        )
        figs["joint_angles"] = plot.joint_angles(
            s.kin, s.sim.rate, truth=s.sim.angles, title="Reaching, right arm"
        )
        for name, fig in figs.items():  # drawn once: the same PNG in its file and on the page
            figs[name] = img = report.figure_image(fig)
            try:
                (d / f"{name}.png").write_bytes(img.png)
            except OSError as e:
                raise ImuflowError(f"Could not write {str(d / name)!r}.png: {e.strerror or e}.") from e
            files.append(d / f"{name}.png")
    sections = [
        report.Section("Gimbal lock (seed Fig. 5)", [report.Preformatted(gimbal)]),
        report.Section(
            "Orientation filters on a simulated recording",
            [report.Preformatted(table), *(figs[k] for k in ("orientation", "error") if k in figs)],
        ),
        report.Section(
            "A simulated upper-limb session",
            [
                "Three reaches with four sensors mounted up to 20° off and MEMS errors: offline "
                "orientations, a static N-pose calibration and the ISB joint angles, against the "
                "simulation's truth (gimbal-flagged rows left out). Hand position RMSE in the trunk "
                f"frame: {1000 * s.hand_rmse:.1f} mm.",
                report.Table(angles, "Joint angles"),
                report.Table(reps, "Task metrics per repetition"),
                *([figs["joint_angles"]] if "joint_angles" in figs else [note]),
            ],
        ),
    ]
    files.append(report.write_html(d / "report.html", "imuflow demo", sections))
    return files


def main(out_dir: str | os.PathLike[str] | None = None) -> None:
    """Prints the demo's tables; with ``out_dir`` also writes its report folder there."""
    gimbal, table = gimbal_lock_table(), filter_table()
    print(gimbal)
    print()
    print(table)
    print()
    session = arm_session()
    print(arm_text(session))
    if out_dir is not None:
        files = write_report(out_dir, gimbal, table, session)
        print()
        print("report:", ", ".join(str(f) for f in files))
