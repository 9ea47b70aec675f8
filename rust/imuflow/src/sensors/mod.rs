//! Sensor characterisation: Allan deviation (IEEE Std 952-1997, Annex C) and static calibration.

pub mod allan;
pub mod calibration;

pub use allan::{allan_m, overlapping_adev};
