"""imuflow: raw IMU data to 3D orientation, position and upper-limb kinematics.

A Rust core (nalgebra) behind a NumPy API. Modules:

* :mod:`imuflow.rotation` — quaternions, rotation matrices, Euler angles (seed §III).
* :mod:`imuflow.errors` — the exceptions, all :class:`ValueError` subclasses.

Quaternions are scalar first ``(w, x, y, z)``; an orientation maps sensor-frame vectors into the
global frame (ENU by default). Inputs are SI units: rad/s, m/s², seconds.
"""

# Orientation filters (issue 4).
from imuflow import errors, filters, orientation, rotation
from imuflow._core import num_threads, set_num_threads
from imuflow.filters import (
    ComplementaryFilter,
    EulerComplementaryFilter,
    GyroIntegrator,
    KalmanFilter,
    Madgwick,
    Mahony,
    run_many,
)

__version__ = "0.1.0"

__all__ = ["__version__", "errors", "num_threads", "rotation", "set_num_threads"]
__all__ += [
    "ComplementaryFilter",
    "EulerComplementaryFilter",
    "GyroIntegrator",
    "KalmanFilter",
    "Madgwick",
    "Mahony",
    "filters",
    "orientation",
    "run_many",
]
