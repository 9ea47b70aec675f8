"""The README's first command: the demo runs on built-in data and its table makes sense."""

from __future__ import annotations

import subprocess
import sys


def test_python_m_imuflow_demo_runs_and_fusion_beats_gyro_only():
    out = subprocess.run(
        [sys.executable, "-m", "imuflow", "demo"], capture_output=True, text=True, check=True
    )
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
