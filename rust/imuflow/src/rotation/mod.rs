//! Rotation maths (seed §III): quaternions (eqs. 10–11), rotation matrices (eqs. 3–9),
//! Euler angles in all 12 sequences (Table 1) and rotation vectors.
//!
//! Every batch function takes rows (`&[[f64; K]]`), lets a single row broadcast against many,
//! keeps NaN rows (missing data) to their own output rows and reports infinite input, zero norms
//! and non-rotation matrices as [`crate::Error`]s naming the argument and row.

pub mod align;
pub mod euler;
pub mod matrix;
pub mod quaternion;
pub mod resample;
pub mod rotvec;

pub use align::{Alignment, align_vectors, approx_equal, nearest_rotation};
pub use euler::{Sequence, from_euler, to_euler};
pub use matrix::{from_matrix, rot2d, rx, ry, rz, to_matrix};
pub use quaternion::{
    Quat, Vec3, angle_between, canonical, conjugate, inverse, make_continuous, mean, multiply, normalize,
    relative, rotate, slerp,
};
pub use resample::resample;
pub use rotvec::{from_axis_angle, from_rotvec, to_axis_angle, to_rotvec};
