//! imuflow: IMU data to 3D orientation, position and upper-limb kinematics.
//!
//! The pure-Rust core of the project, built on nalgebra and usable without Python. It follows
//! L. Bai, "3D Orientation Estimation Using Inertial Sensors" (the seed paper of the project);
//! each module names the equations it implements.
//!
//! Conventions: quaternions are scalar first `(w, x, y, z)` with the Hamilton product, and an
//! orientation maps sensor-frame vectors into the global frame (`v_G = q ⊗ v_S ⊗ q*`).
//!
//! ```
//! use imuflow::rotation::{from_euler, rotate, Sequence};
//! // Yaw 90° (intrinsic ZYX = yaw, pitch, roll) turns the sensor's x axis to global y.
//! let q = from_euler(&Sequence::parse("ZYX").unwrap(), &[[std::f64::consts::FRAC_PI_2, 0.0, 0.0]]).unwrap();
//! let v = rotate(&q, &[[1.0, 0.0, 0.0]], false).unwrap();
//! assert!((v[0][1] - 1.0).abs() < 1e-15);
//! ```

pub mod batch;
pub mod error;
pub mod fastmath;
pub mod filters;
pub mod kinematics;
pub mod offline;
pub mod orientation;
pub mod position;
pub mod rotation;
pub mod sensors;
pub mod simd;
pub mod simulate;
pub mod text;

pub use batch::{num_threads, set_num_threads};
pub use error::{Error, Result};
