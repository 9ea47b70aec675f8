//! The one error type of the core crate.
//!
//! Every fallible function returns [`Result`]; the binding crate maps each variant to one Python
//! exception class, so the message written here is the message a user reads.

use std::fmt;

/// What went wrong, with the name of the argument it concerns.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// Two arrays that must have matching lengths do not (and neither has length 1).
    Length {
        /// The two arguments.
        args: (&'static str, &'static str),
        /// The lengths received.
        got: (usize, usize),
    },
    /// An infinite value where a finite one (or a NaN row for missing data) is required.
    NonFinite {
        /// The argument.
        arg: &'static str,
        /// The first offending row.
        row: usize,
    },
    /// A quaternion or vector of zero norm where a direction is required.
    ZeroNorm {
        /// The argument.
        arg: &'static str,
        /// The first offending row.
        row: usize,
    },
    /// A matrix that is not a rotation (not orthonormal or with determinant −1).
    NotOrthonormal {
        /// The argument.
        arg: &'static str,
        /// The first offending row.
        row: usize,
        /// The largest deviation of `RᵀR` from the identity, or of det(R) from 1.
        deviation: f64,
    },
    /// A malformed or unknown Euler sequence.
    Sequence(String),
    /// Timestamps that do not increase strictly.
    Timestamps {
        /// The argument.
        arg: &'static str,
        /// The first row whose timestamp is not larger than the one before.
        row: usize,
    },
    /// Any other invalid argument value.
    Value {
        /// The argument.
        arg: &'static str,
        /// What is wrong with it.
        msg: String,
    },
}

/// Result alias of the core crate.
pub type Result<T> = std::result::Result<T, Error>;

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Length { args, got } => write!(
                f,
                "Expected `{}` and `{}` to have the same length (or length 1), got {} and {}.",
                args.0, args.1, got.0, got.1
            ),
            Error::NonFinite { arg, row } => write!(
                f,
                "Expected `{arg}` to be finite (NaN marks missing data), got an infinite value in row {row}."
            ),
            Error::ZeroNorm { arg, row } => {
                write!(f, "Expected `{arg}` to have non-zero norm, got zero norm in row {row}.")
            }
            Error::NotOrthonormal { arg, row, deviation } => write!(
                f,
                "Expected `{arg}` to be rotation matrices (orthonormal, det = +1), row {row} deviates by {deviation:.3e}."
            ),
            Error::Sequence(msg) => f.write_str(msg),
            Error::Timestamps { arg, row } => {
                write!(f, "Expected `{arg}` to increase strictly, got a non-increasing value at row {row}.")
            }
            Error::Value { arg, msg } => write!(f, "Invalid `{arg}`: {msg}"),
        }
    }
}

impl std::error::Error for Error {}

impl Error {
    /// The same error with its argument names translated by `names` (`(from, to)` pairs): a
    /// function that serves under other names (a generic joint as the elbow) reports its
    /// caller's.
    pub fn renamed(self, names: &[(&str, &'static str)]) -> Error {
        let to = |a: &'static str| names.iter().find(|(f, _)| *f == a).map_or(a, |(_, t)| *t);
        match self {
            Error::Length { args, got } => Error::Length { args: (to(args.0), to(args.1)), got },
            Error::NonFinite { arg, row } => Error::NonFinite { arg: to(arg), row },
            Error::ZeroNorm { arg, row } => Error::ZeroNorm { arg: to(arg), row },
            Error::NotOrthonormal { arg, row, deviation } => {
                Error::NotOrthonormal { arg: to(arg), row, deviation }
            }
            Error::Timestamps { arg, row } => Error::Timestamps { arg: to(arg), row },
            Error::Value { arg, msg } => Error::Value { arg: to(arg), msg },
            e @ Error::Sequence(_) => e,
        }
    }
}

/// The longest sample spacing accepted (s, ~32 years): a longer one is a unit error (a rate
/// of 1e-300 Hz, timestamps ×1e300), refused rather than integrated into NaN. Nanosecond
/// timestamps read as seconds (10⁷ "s" at 100 Hz) still pass.
pub const MAX_INTERVAL: f64 = 1e9;

/// A sampling rate (Hz) as every API takes it: finite, positive, and a period `1/rate` of at
/// most [`MAX_INTERVAL`] (so every spacing, and every time `k/rate` of a recording, is finite).
pub fn check_rate(arg: &'static str, rate: f64) -> Result<f64> {
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::Value { arg, msg: format!("expected a positive number of Hz, got {rate}.") });
    }
    if 1.0 / rate > MAX_INTERVAL {
        return Err(too_long(arg, "a rate (Hz) of", rate));
    }
    Ok(rate)
}

/// The error of a sample spacing beyond [`MAX_INTERVAL`]: `what` names it ("a period of", "in
/// row 3"), `x` is its value.
pub(crate) fn too_long(arg: &'static str, what: &str, x: f64) -> Error {
    Error::Value {
        arg,
        msg: format!(
            "expected sample spacings of at most {MAX_INTERVAL:e} s (a unit error?), got {what} {x:e}."
        ),
    }
}

/// Refuses a NaN or infinite timestamp (a time is never missing data) with an error naming `arg`
/// and the row.
pub fn check_times(arg: &'static str, t: &[f64]) -> Result<()> {
    match t.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(row) => {
            Err(Error::Value { arg, msg: format!("expected finite seconds, got {} in row {row}.", t[row]) })
        }
    }
}

/// An initial attitude `q0` as the filters and trackers take it: finite and of non-zero norm
/// (not normalised here: each caller keeps its own arithmetic).
pub fn check_q0(q: &[f64; 4]) -> Result<()> {
    if q.iter().any(|v| !v.is_finite()) {
        return Err(Error::Value {
            arg: "q0",
            msg: format!("expected a finite quaternion (w, x, y, z), got {q:?}."),
        });
    }
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm == 0.0 {
        return Err(Error::ZeroNorm { arg: "q0", row: 0 });
    }
    if !norm.is_finite() {
        return Err(Error::Value {
            arg: "q0",
            msg: format!("expected a norm within the double range, got {q:?}."),
        });
    }
    Ok(())
}

/// The largest magnitude a physical series may have (positions in m, velocities, speeds,
/// gyroscope and accelerometer readings): no sensor or trajectory comes near it, and below it
/// squares, sums of squares and their products with the settings' weights (≤ 10²⁴) stay finite.
pub const MAX_MAGNITUDE: f64 = 1e100;

/// Refuses a finite value of `x` beyond ±[`MAX_MAGNITUDE`] with an error naming `arg` and the
/// row (NaN, missing data, passes; infinities are the finiteness checks' to report).
pub fn check_magnitude<const K: usize>(arg: &'static str, x: &[[f64; K]]) -> Result<()> {
    match x.iter().position(|r| r.iter().any(|v| v.is_finite() && v.abs() > MAX_MAGNITUDE)) {
        None => Ok(()),
        Some(row) => Err(Error::Value {
            arg,
            msg: format!(
                "row {row} has a value of magnitude {:e}, beyond the physical range (±{MAX_MAGNITUDE:e}).",
                x[row].iter().fold(0.0_f64, |m, v| m.max(v.abs()))
            ),
        }),
    }
}
