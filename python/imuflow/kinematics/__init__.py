"""The upper-limb kinematic chain (seed §V.2): calibration, ISB joint angles, arm and hand
positions, and rehabilitation task metrics.

The arm is a chain of rigid segments — trunk (the reference, fixed or carrying a sensor),
upper arm, forearm and optional hand — linked by the shoulder, elbow and wrist. Each segment
has an ISB anatomical frame (Wu et al., J. Biomech. 38(5), 2005): ``X`` anterior, ``Y`` along
the segment towards its proximal end (up in the anatomical position), ``Z`` to the subject's
right. A sensor's orientation is ``q_sensor = q_segment ⊗ m`` with ``m`` its *mounting*
(sensor → segment), found by calibration.

Joint angles (:func:`joint_angles`), per ISB:

* shoulder (humerus in thorax), Y–X–Y: ``R = Ry(plane)·Rx(−elevation)·Ry(axial)`` — plane of
  elevation (0 = abduction, 90° = forward flexion), elevation (positive; ISB's floating-axis
  angle is its negative), axial rotation (internal positive). Undefined plane at rest: rows
  within ``gimbal_tol`` of elevation 0° or 180° are flagged in ``gimbal``;
* elbow (forearm in humerus), Z–X–Y: flexion, carrying angle (as adduction: valgus negative),
  pronation (0 = fully supinated, palm forward; the N-pose's thumb-forward is 90°);
* wrist (hand in forearm), Z–X–Y: flexion (palmar positive), ulnar deviation, rotation.

Left arms are mirrored in the sagittal plane first, so each angle keeps its anatomical sign on
both sides. Positions (:func:`forward_kinematics`) follow the chain: relative to the shoulder in
the global frame, and relative to the trunk in the trunk's frame (e.g. the hand during a
nine-hole peg test). The seed's 2D planar chain is :func:`planar_kinematics`.

Calibration: :func:`calibrate_static` (a still N-pose, T-pose or any pose given as joint
angles; also aligns every sensor's heading to the trunk's), :func:`calibrate_functional`
(elbow flexion axis by Seel et al.'s hinge constraint, :func:`hinge_axis`), and the
magnetometer-free relative heading of the forearm against the upper arm from the elbow's 2-DoF
constraint (:func:`relative_heading`, Laidig et al. 2019).

Task metrics: :func:`repetitions`, :func:`range_of_motion`, :func:`path_length`,
:func:`movement_time`, :func:`reach_extent`, :func:`sparc`, :func:`ldlj`, all together in
:func:`task_metrics`. The simulator :func:`simulate_arm` produces one
:class:`~imuflow.recording.Recording` per sensor with exact ground truth.

The global frame is ENU (z up). Angles in radians (``degrees()`` converts), lengths in metres.

>>> import imuflow
>>> sim = simulate_arm("elbow_flexion", mount_error=np.radians(30), seed=1)
>>> q = {k: r.quat for k, r in sim.recordings.items()}  # true sensor orientations
>>> cal = calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
>>> kin = arm_kinematics(cal.segments(q), sim.model)
>>> err = kin.elbow.angles - sim.angles["elbow"]
>>> bool(np.abs(err).max() < 1e-9)
True
"""

from __future__ import annotations

import numpy as np  # noqa: F401  (the docstring example)

from imuflow.kinematics.angles import (
    DEFAULT_HEADING_WINDOW,
    ArmKinematics,
    ArmPositions,
    HingeAngle,
    JointAngles,
    TwoDofAngles,
    arm_kinematics,
    forward_kinematics,
    hinge_angle,
    joint_angles,
    planar_kinematics,
    segment_from_angles,
    spherical_angles,
    two_dof_angles,
)
from imuflow.kinematics.calibration import (
    N_POSE,  # noqa: F401  (module attributes, not in __all__)
    T_POSE,  # noqa: F401
    Calibration,
    ElbowAxis,
    Heading,
    HingeAxis,
    align_elbow_heading,
    calibrate,
    calibrate_functional,
    calibrate_static,
    elbow_axis,
    hinge_axis,
    orientations,
    pose_segments,
    relative_heading,
    still_window,
    upright_trunk,
)
from imuflow.kinematics.metrics import (
    RangeOfMotion,
    Repetition,
    TaskMetrics,
    ldlj,
    movement_time,
    path_length,
    range_of_motion,
    reach_extent,
    repetitions,
    sparc,
    task_metrics,
)
from imuflow.kinematics.model import _ID, DEFAULT_GIMBAL_TOL, JOINTS, SEGMENTS, ArmModel  # noqa: F401  (_ID: examples)
from imuflow.kinematics.simulation import ArmSimulation, simulate_arm

__all__ = [
    "DEFAULT_GIMBAL_TOL",
    "DEFAULT_HEADING_WINDOW",
    "JOINTS",
    "SEGMENTS",
    "ArmKinematics",
    "ArmModel",
    "ArmPositions",
    "ArmSimulation",
    "Calibration",
    "ElbowAxis",
    "Heading",
    "HingeAngle",
    "HingeAxis",
    "JointAngles",
    "RangeOfMotion",
    "Repetition",
    "TaskMetrics",
    "TwoDofAngles",
    "align_elbow_heading",
    "arm_kinematics",
    "calibrate",
    "calibrate_functional",
    "calibrate_static",
    "elbow_axis",
    "forward_kinematics",
    "hinge_angle",
    "hinge_axis",
    "joint_angles",
    "ldlj",
    "movement_time",
    "orientations",
    "path_length",
    "planar_kinematics",
    "pose_segments",
    "range_of_motion",
    "reach_extent",
    "relative_heading",
    "repetitions",
    "segment_from_angles",
    "simulate_arm",
    "sparc",
    "spherical_angles",
    "still_window",
    "task_metrics",
    "two_dof_angles",
    "upright_trunk",
]
