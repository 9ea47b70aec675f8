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

/// Deterministic test inputs: xorshift64 (G. Marsaglia, "Xorshift RNGs", J. Stat. Softw. 8(14), 2003).
#[cfg(test)]
pub(crate) mod test_rng {
    pub struct Xorshift(pub u64);

    impl Xorshift {
        pub fn next_bits(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }

        /// Uniform in [−1, 1).
        pub fn uniform(&mut self) -> f64 {
            unit(self.next_bits())
        }

        /// Uniform in [−1, 1) times `10^(k − offset)`, `k` from the same draw's bits under
        /// `mask`: values of many magnitudes.
        pub fn spread(&mut self, mask: u64, offset: i32) -> f64 {
            let s = self.next_bits();
            unit(s) * 10f64.powi((s & mask) as i32 - offset)
        }
    }

    fn unit(bits: u64) -> f64 {
        (bits >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}
