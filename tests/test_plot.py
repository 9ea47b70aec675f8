"""Figures (imuflow.plot): each is saved to a PNG of the expected pixel size that is not blank,
and shows what it claims (gimbal-lock rows, fitted Allan terms, stance phases, ranges of motion)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import imuflow
from imuflow import kinematics, position, rotation, simulate
from imuflow.evaluate import evaluate
from imuflow.recording import Recording
from imuflow.sensors import allan_deviation

pytest.importorskip("matplotlib")

from imuflow import plot


def png_stats(path: Path) -> tuple[tuple[int, int], int, float]:
    """(width, height), the number of distinct colours and the share of non-white pixels."""
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    rgb = np.round(img[..., :3] * 255).astype(np.uint8).reshape(-1, 3)
    colours = len(np.unique(rgb, axis=0))
    ink = float(np.mean(rgb.min(axis=1) < 245))
    return (img.shape[1], img.shape[0]), colours, ink


def check_png(path: Path, size: tuple[int, int]) -> None:
    assert path.is_file()
    got, colours, ink = png_stats(path)
    assert got == size
    assert colours > 20, f"{path.name}: only {colours} colours"
    assert ink > 0.02, f"{path.name}: {ink:.1%} of the pixels are not white"


def save(fig, tmp_path: Path, name: str, dpi: float = 100.0) -> tuple[Path, tuple[int, int]]:
    w, h = fig.get_size_inches()
    out = plot.save(fig, tmp_path / f"{name}.png", dpi=dpi)
    return out, (round(w * dpi), round(h * dpi))


@pytest.fixture(scope="module")
def rec() -> Recording:
    return simulate.simulate(simulate.random_motion(10.0, 100.0, seed=3), seed=3, name="sim")


def test_orientation_png_and_gimbal_rows(tmp_path: Path, rec) -> None:
    # pitch ramps through 90° and back: the rows within 5° of the singularity are shaded
    pitch = np.radians(np.concatenate([np.linspace(0, 90, 181), np.linspace(90, 0, 181)]))
    n = len(pitch)
    q = rotation.from_euler("ZYX", np.column_stack([np.full(n, 0.5), pitch, np.full(n, -0.3)]))
    fig = plot.orientation(q, rate=50.0, gimbal_tol=np.radians(5.2))
    expected = int(np.sum(np.abs(np.degrees(pitch) - 90.0) <= 5.2))
    assert expected == 22  # 85°…90° in 0.5° steps, up and down
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert f"within 5.2° of gimbal lock ({expected} rows)" in labels
    # the shaded spans cover [first, last] locked sample in time
    (spans,) = [c for c in fig.axes[0].collections if c.get_label().startswith("within")]
    assert len(spans.get_paths()) == 1  # one run of rows, from 85° up to 85° down
    out, size = save(fig, tmp_path, "gimbal")
    check_png(out, size)
    # A filter result with the recording's reference, other sequence
    res = imuflow.ComplementaryFilter().run(rec)
    fig = plot.orientation(res, rec, seq="xyz")
    assert [ax.get_ylabel() for ax in fig.axes] == ["angle 1 (X) (°)", "angle 2 (Y) (°)", "angle 3 (Z) (°)"]
    assert "reference" in fig.axes[0].get_legend_handles_labels()[1]
    out, size = save(fig, tmp_path, "orientation")
    check_png(out, size)


def test_orientation_rejects_mismatched_recording(rec) -> None:
    with pytest.raises(imuflow.errors.ImuflowError, match="samples"):
        plot.orientation(np.tile([1.0, 0, 0, 0], (5, 1)), rec)


def test_error_png_and_rmse_in_legend(tmp_path: Path, rec) -> None:
    results = {
        "complementary": imuflow.ComplementaryFilter().run(rec),
        "gyro": imuflow.GyroIntegrator().run(rec),
    }
    fig = plot.error(results, rec)
    labels = fig.axes[0].get_legend_handles_labels()[1]
    rmse = imuflow.metrics.broad_errors(results["gyro"].quat, rec.quat).total
    assert f"gyro: RMSE {rmse:.2f}°" in labels
    out, size = save(fig, tmp_path, "error")
    check_png(out, size)
    with pytest.raises(imuflow.errors.ImuflowError, match="reference"):
        plot.error(results["gyro"], Recording(gyr=rec.gyr, acc=rec.acc, rate=rec.rate))


def test_allan_png_with_fitted_terms(tmp_path: Path) -> None:
    density = 0.01 * simulate.DPS
    errors = simulate.ImuErrors.ideal()
    errors.gyr = simulate.SensorErrors(noise_density=density)
    errors.acc = simulate.SensorErrors(noise_density=1e-3)
    r = simulate.simulate(simulate.stationary(600.0, 100.0), errors, seed=1)
    devs = {"gyr": allan_deviation(r, signal="gyr"), "acc": allan_deviation(r, signal="acc")}
    fig = plot.allan(devs)
    assert len(fig.axes) == 2
    labels = fig.axes[0].get_legend_handles_labels()[1]
    n = devs["gyr"].noise().random_walk[0]
    assert abs(n - density) / density < 0.05
    assert f"x: N = {n:.3g} rad/s/√Hz" in labels
    out, size = save(fig, tmp_path, "allan")
    check_png(out, size)


@pytest.mark.parametrize("view", ["2d", "3d"])
def test_trajectory_png_with_stance(tmp_path: Path, view: str) -> None:
    walk = position.simulate_walk(strides=4, rate=100.0)
    r = walk.ideal()
    res = position.track(r.gyr, r.acc, rate=100.0)
    fig = plot.trajectory(res, reference=walk.motion.pos, view=view)
    ax = fig.axes[0]
    assert "zero velocity (stance)" in ax.get_legend_handles_labels()[1]
    assert "4 strides" in (fig._suptitle.get_text() if view == "2d" else ax.get_title())
    out, size = save(fig, tmp_path, f"trajectory_{view}")
    check_png(out, size)
    with pytest.raises(imuflow.errors.ImuflowError, match="view"):
        plot.trajectory(res, view="side")


def test_joint_angles_png_with_range_of_motion(tmp_path: Path) -> None:
    sim = kinematics.simulate_arm("elbow_flexion", repetitions=1)
    kin = kinematics.arm_kinematics(sim.segments, sim.model)
    fig = plot.joint_angles(kin, sim.rate, truth=sim.angles)
    assert [a.get_title() for a in fig.axes] == ["shoulder", "elbow", "wrist"]
    rom = np.degrees(kinematics.range_of_motion(kin.elbow).range[0])
    labels = fig.axes[1].get_legend_handles_labels()[1]
    assert f"flexion: ROM {rom:.1f}°" in labels
    assert rom > 60.0
    out, size = save(fig, tmp_path, "joints")
    check_png(out, size)
    # one joint alone, time in samples
    fig = plot.joint_angles(kin.elbow)
    assert len(fig.axes) == 1 and fig.axes[0].get_xlabel() == "sample"
    plot.close(fig)


def test_evaluation_figures(tmp_path: Path) -> None:
    recs = [
        simulate.simulate(simulate.random_motion(5.0, 50.0, seed=s), seed=s, name=f"t{s}") for s in (1, 2)
    ]
    res = evaluate({"complementary": ("complementary", {"tau_acc": [0.5, 2.0, 8.0]})}, recs, workers=1)
    fig = plot.groups(res)
    out, size = save(fig, tmp_path, "groups")
    check_png(out, size)
    fig = plot.parameter(res, "complementary")
    assert fig is not None and fig.axes[0].get_xlabel() == "tau_acc"
    out, size = save(fig, tmp_path, "parameter")
    check_png(out, size)
    # the report's file writers are these figures saved
    from imuflow import report

    fig = plot.groups(res)
    w, h = fig.get_size_inches()
    plot.close(fig)
    p = report.plot_groups(res, tmp_path / "groups2.png")  # at 120 dpi
    check_png(p, (round(w * 120), round(h * 120)))


def test_save_reports_an_unwritable_path(tmp_path: Path, rec) -> None:
    fig = plot.orientation(rec)
    with pytest.raises(imuflow.errors.ImuflowError, match="Could not write"):
        plot.save(fig, tmp_path / "no" / "such" / "dir" / "x.png")


def test_agg_backend_when_headless() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND")}
    code = "from imuflow import plot; plot.pyplot(); import matplotlib; print(matplotlib.get_backend())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip().lower() == "agg"


def test_without_matplotlib_a_clear_error() -> None:
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from imuflow import plot\n"
        "try:\n    plot.pyplot()\nexcept ImportError as e:\n    print(type(e).__name__, e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.startswith("MissingDependencyError") and "imuflow[plot]" in out.stdout
