//! Sensor characterisation: Allan deviation (IEEE Std 952-1997, Annex C) and static calibration.

pub mod allan;
pub mod calibration;

pub use allan::{NoiseFit, allan_m, chi2_ppf, confidence_interval, edf, fit_noise, overlapping_adev};
