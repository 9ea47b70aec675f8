"""The README's first command: the demo runs on built-in data, its tables make sense, and it
writes a short report folder (text always; HTML page and figures with matplotlib)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


def run_demo(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "imuflow", "demo", *args], capture_output=True, text=True, check=True, cwd=cwd
    )


def test_python_m_imuflow_demo_runs_and_fusion_beats_gyro_only(tmp_path: Path):
    out = run_demo(tmp_path)
    rows = {}
    for line in out.stdout.splitlines():
        parts = line.rsplit(None, 5)
        if len(parts) == 6 and parts[0] in {"GyroIntegrator", "ComplementaryFilter", "KalmanFilter"}:
            rows[parts[0]] = [float(x) for x in parts[1:]]
    assert set(rows) == {"GyroIntegrator", "ComplementaryFilter", "KalmanFilter"}
    # Gyro-only integration drifts with the simulated bias; fusion must do far better (9D total).
    assert rows["ComplementaryFilter"][0] < 0.5 * rows["GyroIntegrator"][0]
    assert rows["KalmanFilter"][0] < 0.5 * rows["GyroIntegrator"][0]
    assert "Gimbal" in out.stdout or "90°" in out.stdout
    # the upper-limb session: elbow flexion tracked within a few degrees, three reaches
    flexion = [ln.split() for ln in out.stdout.splitlines() if ln.split()[:2] == ["elbow", "flexion"]]
    assert len(flexion) == 1 and float(flexion[0][2]) < 5.0
    reps = [
        ln.split()[0] for ln in out.stdout.splitlines() if ln.strip() and ln.split()[0] in {"1", "2", "3"}
    ]
    assert reps == ["1", "2", "3"]
    # the default report folder, in the current directory
    folder = tmp_path / "imuflow-demo"
    assert (folder / "report.md").is_file() and (folder / "report.html").is_file()
    assert "imuflow-demo" in out.stdout.splitlines()[-1]


def test_demo_report_folder(tmp_path: Path):
    pytest.importorskip("matplotlib")
    out_dir = tmp_path / "r"
    run_demo(tmp_path, "--out", str(out_dir))
    names = sorted(p.name for p in out_dir.iterdir())
    assert names == ["error.png", "joint_angles.png", "orientation.png", "report.html", "report.md"]
    md = (out_dir / "report.md").read_text(encoding="utf-8")
    assert "## Upper-limb session" in md and "elbow" in md
    html = (out_dir / "report.html").read_text(encoding="utf-8")
    assert html.count('src="data:image/png;base64,') == 3 and "<script" not in html


def test_demo_without_matplotlib_writes_the_text_report(tmp_path: Path):
    code = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from imuflow.cli import main\n"
        f"sys.exit(main(['demo', '--out', {str(tmp_path / 'r')!r}]))\n"
    )
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    names = sorted(p.name for p in (tmp_path / "r").iterdir())
    assert names == ["report.html", "report.md"]
    html = (tmp_path / "r" / "report.html").read_text(encoding="utf-8")
    assert "Figures need matplotlib" in html and "base64" not in html


def test_demo_no_report_writes_nothing(tmp_path: Path):
    run_demo(tmp_path, "--no-report")
    assert list(tmp_path.iterdir()) == []
