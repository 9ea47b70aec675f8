//! Sensor characterisation: Allan deviation (IEEE Std 952-1997, Annex C), static calibration,
//! and the plausibility of a file's units and time base.

pub mod allan;
pub mod calibration;
pub mod plausibility;

pub use allan::{NoiseFit, allan_m, chi2_ppf, confidence_interval, edf, fit_noise, overlapping_adev};
