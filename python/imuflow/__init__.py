"""imuflow: raw IMU data to 3D orientation, position and upper-limb kinematics.

A Rust core (nalgebra) behind a NumPy API. Modules:

* :mod:`imuflow.rotation` — quaternions, rotation matrices, Euler angles (seed §III).
* :mod:`imuflow.orientation` — tilt and heading from accelerometer and magnetometer (seed §IV.1–2).
* :mod:`imuflow.filters` — gyro integration, complementary filters, Madgwick, Mahony, Kalman (§IV.3).
* :mod:`imuflow.simulate` — IMU simulator with a sensor-error model (ground truth for tests).
* :mod:`imuflow.sensors` — Allan deviation, static calibration, sensor selection (seed §II).
* :mod:`imuflow.datasets` — benchmark trials (BROAD) as :class:`~imuflow.recording.Recording`.
* :mod:`imuflow.metrics` — orientation error metrics (BROAD's total/heading/inclination RMSE).
* :mod:`imuflow.evaluate` — run filters on datasets, parameter search, peers (``imuflow evaluate``).
* :mod:`imuflow.position` — dead reckoning: gravity removal, zero-velocity updates, strides (§V.3).
* :mod:`imuflow.kinematics` — upper-limb chain: calibration, ISB joint angles, positions, metrics (§V.2).
* :mod:`imuflow.io` — files in and out: readers, result files (CSV, Parquet, HDF5).
* :mod:`imuflow.batch` — bulk reprocessing of a folder, all cores or a Dask cluster (``imuflow batch``).
* :mod:`imuflow.errors` — the exceptions, all :class:`ValueError` subclasses.

Quaternions are scalar first ``(w, x, y, z)``; an orientation maps sensor-frame vectors into the
global frame (ENU by default). Inputs are SI units: rad/s, m/s², seconds.
"""

from imuflow import (
    batch,
    datasets,
    errors,
    filters,
    io,
    kinematics,
    metrics,
    orientation,
    position,
    rotation,
    sensors,
    simulate,
)
from imuflow._core import num_threads, set_num_threads, set_simd, simd_level
from imuflow.filters import (
    ComplementaryFilter,
    EulerComplementaryFilter,
    GyroIntegrator,
    KalmanFilter,
    Madgwick,
    Mahony,
    OfflineEstimator,
    run_many,
)

__version__ = "0.1.0"

__all__ = [
    "ComplementaryFilter",
    "EulerComplementaryFilter",
    "GyroIntegrator",
    "KalmanFilter",
    "Madgwick",
    "Mahony",
    "OfflineEstimator",
    "__version__",
    "batch",
    "datasets",
    "errors",
    "filters",
    "io",
    "kinematics",
    "metrics",
    "num_threads",
    "orientation",
    "position",
    "rotation",
    "run_many",
    "sensors",
    "set_num_threads",
    "set_simd",
    "simd_level",
    "simulate",
]
