//! Sample times, and the one policy for timestamps that repeat or go back.
//!
//! Real recordings carry timestamps that do not increase: x-io's `short_walk.csv` has 205 rows
//! that repeat the previous row exactly (time and data), each next to a spacing of two periods,
//! i.e. the logger re-sent a sample where one was lost. Such a row is not a new measurement.
//! **Policy**: a row whose timestamp is not larger than the last kept one is dropped (it is
//! repeated or goes back); the kept rows keep their own timestamps, so a lost sample stays a
//! longer interval instead of shifting all later samples by one period (which is what re-gridding
//! every row at the nominal rate would do). Callers map each dropped row to the estimate of the
//! kept row before it, so outputs keep one row per input row.

use crate::error::{Error, Result, check_times};
use crate::filters::{Spacing, TimeBase};

/// Sample times in seconds from the first sample: `k / rate`, or `timestamps − timestamps[0]`
/// (which must be finite and increase strictly). Exactly one of `rate` and `timestamps`; they are
/// checked as the filters check them ([`TimeBase`]).
pub fn times(rate: Option<f64>, timestamps: Option<&[f64]>, n: usize) -> Result<Vec<f64>> {
    if let Some(ts) = timestamps
        && ts.len() != n
    {
        return Err(Error::Length { args: ("acc", "timestamps"), got: (n, ts.len()) });
    }
    TimeBase::default().next(n, Spacing::one_of(rate, None, None, timestamps)?)?;
    Ok(match (rate, timestamps) {
        (_, Some(ts)) => {
            let t0 = ts.first().copied().unwrap_or(0.0);
            ts.iter().map(|t| t - t0).collect()
        }
        (Some(r), None) => (0..n).map(|k| k as f64 / r).collect(),
        (None, None) => unreachable!("Spacing::one_of refuses a missing spacing"),
    })
}

/// What [`repair_timestamps`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct Repair {
    /// For every input row, the kept row whose estimate it takes (itself when kept).
    pub source: Vec<usize>,
    /// The kept rows, increasing.
    pub kept: Vec<usize>,
    /// Dropped rows whose timestamp equals the last kept one.
    pub repeated: usize,
    /// Dropped rows whose timestamp is smaller than the last kept one.
    pub backwards: usize,
}

/// Applies the module's policy: drops every row whose timestamp is not larger than the last
/// kept one. Non-finite timestamps are an error.
pub fn repair_timestamps(ts: &[f64]) -> Result<Repair> {
    check_times("timestamps", ts)?;
    let mut source = Vec::with_capacity(ts.len());
    let mut kept = Vec::with_capacity(ts.len());
    let (mut repeated, mut backwards) = (0, 0);
    for (k, &t) in ts.iter().enumerate() {
        match kept.last() {
            Some(&j) if t <= ts[j] => {
                if t == ts[j] {
                    repeated += 1;
                } else {
                    backwards += 1;
                }
                source.push(j);
            }
            _ => {
                kept.push(k);
                source.push(k);
            }
        }
    }
    Ok(Repair { source, kept, repeated, backwards })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeated_and_backward_rows_are_dropped() {
        let r = repair_timestamps(&[0.0, 0.1, 0.1, 0.3, 0.2, 0.4]).unwrap();
        assert_eq!(r.kept, vec![0, 1, 3, 5]);
        assert_eq!(r.source, vec![0, 1, 1, 3, 3, 5]);
        assert_eq!((r.repeated, r.backwards), (1, 1));
        assert!(repair_timestamps(&[0.0, f64::NAN]).is_err());
    }

    #[test]
    fn times_check_their_input() {
        assert_eq!(times(Some(2.0), None, 3).unwrap(), vec![0.0, 0.5, 1.0]);
        assert_eq!(times(None, Some(&[5.0, 5.5]), 2).unwrap(), vec![0.0, 0.5]);
        assert!(matches!(times(None, Some(&[1.0, 1.0]), 2), Err(Error::Timestamps { row: 1, .. })));
        assert!(times(None, None, 2).is_err());
        assert!(times(Some(0.0), None, 2).is_err());
    }
}
