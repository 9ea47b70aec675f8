//! The time base of a stream of chunks: sample spacing from a rate, a period, per-sample
//! intervals or timestamps; the nominal period; gaps; continuation across chunks.
//!
//! A recording fed in chunks must give the same spacing and the same gap flags as in one call,
//! so the time base is state: the last timestamp (the next chunk's first interval is measured
//! from it) and the nominal period, against which an interval longer than [`GAP_FACTOR`]
//! periods is flagged as a gap. The nominal period depends on earlier samples only: the median
//! of the positive intervals seen so far, until [`NOMINAL_WINDOW`] of them have been seen, then
//! fixed (a rate or a period fixes it at once). So a chunk boundary changes nothing. A gap is
//! integrated over with the rate held; the flag says the orientation there rests on that
//! assumption.

use super::Dt;
use super::state::Pack;
use crate::error::{Error, Result, check_rate, check_times, too_long};

/// Intervals longer than this many nominal periods are flagged as gaps.
pub const GAP_FACTOR: f64 = 3.0;

/// The number of first positive intervals whose median is the nominal period (odd: a middle
/// value; up to 7 of them may be gaps or jitter without moving it).
pub const NOMINAL_WINDOW: usize = 15;

pub use crate::error::MAX_INTERVAL;

/// How the samples of a chunk are spaced in time.
#[derive(Clone, Copy, Debug)]
pub enum Spacing<'a> {
    /// A sampling rate (Hz).
    Rate(f64),
    /// A sampling period (s).
    Period(f64),
    /// The time since the previous sample, per sample (s, ≥ 0).
    Intervals(&'a [f64]),
    /// The time of each sample (s, strictly increasing).
    Timestamps(&'a [f64]),
}

impl<'a> Spacing<'a> {
    /// The spacing given as exactly one of a rate (Hz), a period (s), per-sample intervals
    /// (s) and timestamps (s), as an API receives it.
    pub fn one_of(
        rate: Option<f64>,
        period: Option<f64>,
        intervals: Option<&'a [f64]>,
        timestamps: Option<&'a [f64]>,
    ) -> Result<Self> {
        match (rate, period, intervals, timestamps) {
            (Some(r), None, None, None) => Ok(Spacing::Rate(r)),
            (None, Some(p), None, None) => Ok(Spacing::Period(p)),
            (None, None, Some(d), None) => Ok(Spacing::Intervals(d)),
            (None, None, None, Some(t)) => Ok(Spacing::Timestamps(t)),
            _ => Err(Error::Value {
                arg: "rate",
                msg: "give exactly one of `rate` (Hz), `dt` (s) and `timestamps` (s).".into(),
            }),
        }
    }
}

/// The spacing of one chunk as the filters take it, with the gap flags.
#[derive(Clone, Debug, PartialEq)]
pub struct Timed {
    /// One period for every sample (length 1), or one interval per sample.
    pub dt: Vec<f64>,
    /// Whether the interval before each sample is a gap.
    pub gap: Vec<bool>,
}

impl Timed {
    /// The spacing as the driver reads it.
    pub fn dt(&self, n: usize) -> Dt<'_> {
        Dt::of(&self.dt, n)
    }
}

/// The time base's state (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TimeBase {
    /// The last timestamp seen (s), if the chunks so far had timestamps.
    pub last_time: Option<f64>,
    /// The nominal sampling period (s), once fixed.
    pub nominal: Option<f64>,
    /// The first positive intervals (s) while the nominal period is not fixed yet.
    first: [f64; NOMINAL_WINDOW],
    /// How many of `first` are filled.
    seen: usize,
}

impl TimeBase {
    /// A time base continuing after `last_time`, with a `nominal` period already fixed (or
    /// none yet): for a series read in blocks.
    pub fn continuing(last_time: Option<f64>, nominal: Option<f64>) -> Self {
        TimeBase { last_time, nominal, ..TimeBase::default() }
    }

    /// The spacing of the next `n` samples; the state moves on only when the chunk is valid.
    pub fn next(&mut self, n: usize, spacing: Spacing<'_>) -> Result<Timed> {
        let mut last = self.last_time;
        let dt = match spacing {
            Spacing::Rate(rate) => {
                // Positive: 1/rate of the largest finite rate is 5.6e-309.
                let period = 1.0 / check_rate("rate", rate)?;
                return Ok(self.fixed(n, period));
            }
            Spacing::Period(period) => {
                if !(period.is_finite() && period > 0.0) {
                    return Err(Error::Value {
                        arg: "dt",
                        msg: format!("expected a positive number of seconds, got {period}."),
                    });
                }
                if period > MAX_INTERVAL {
                    return Err(too_long("dt", "a period of", period));
                }
                return Ok(self.fixed(n, period));
            }
            Spacing::Intervals(d) => {
                if d.len() != n {
                    return Err(Error::Length { args: ("gyr", "dt"), got: (n, d.len()) });
                }
                if let Some(row) = d.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                    return Err(Error::Value {
                        arg: "dt",
                        msg: format!("expected finite non-negative seconds, got {} in row {row}.", d[row]),
                    });
                }
                if let Some(row) = d.iter().position(|x| *x > MAX_INTERVAL) {
                    return Err(too_long("dt", &format!("in row {row}"), d[row]));
                }
                d.to_vec()
            }
            Spacing::Timestamps(t) => {
                if t.len() != n {
                    return Err(Error::Length { args: ("gyr", "timestamps"), got: (n, t.len()) });
                }
                check_times("timestamps", t)?;
                if let Some(row) = (1..n).find(|&i| t[i] <= t[i - 1]) {
                    return Err(Error::Timestamps { arg: "timestamps", row });
                }
                let mut d = vec![0.0; n];
                for i in 1..n {
                    d[i] = t[i] - t[i - 1];
                }
                if let Some(row) = d.iter().position(|x| *x > MAX_INTERVAL) {
                    return Err(too_long("timestamps", &format!("an interval before row {row} of"), d[row]));
                }
                if n > 0 {
                    match last {
                        Some(l) if t[0] <= l => {
                            return Err(Error::Value {
                                arg: "timestamps",
                                msg: format!(
                                    "expected the chunk to continue after the previous chunk's last time {l}, got {} in row 0.",
                                    t[0]
                                ),
                            });
                        }
                        Some(l) if t[0] - l > MAX_INTERVAL => {
                            return Err(too_long("timestamps", "an interval before row 0 of", t[0] - l));
                        }
                        Some(l) => d[0] = t[0] - l,
                        // The first sample initialises; its own interval is taken as the next one.
                        None => d[0] = if n > 1 { d[1] } else { 0.0 },
                    }
                    last = Some(t[n - 1]);
                }
                d
            }
        };
        let mut gap = Vec::with_capacity(n);
        let mut state = *self;
        for &d in &dt {
            let nominal = state.observe(d);
            gap.push(nominal.is_some_and(|p| d > GAP_FACTOR * p));
        }
        *self = TimeBase { last_time: last, ..state };
        Ok(Timed { dt, gap })
    }

    /// The nominal period now: fixed, or the median of the positive intervals seen so far
    /// (`None` before any).
    pub fn period(&self) -> Option<f64> {
        self.nominal.or_else(|| median_positive(&self.first[..self.seen]))
    }

    /// Takes in one interval; returns the nominal period it is judged against (`None` before
    /// any positive interval).
    fn observe(&mut self, d: f64) -> Option<f64> {
        if let Some(p) = self.nominal {
            return Some(p);
        }
        if d > 0.0 {
            self.first[self.seen] = d;
            self.seen += 1;
        }
        let m = median_positive(&self.first[..self.seen]);
        if self.seen == NOMINAL_WINDOW {
            self.nominal = m;
        }
        m
    }

    fn fixed(&mut self, n: usize, period: f64) -> Timed {
        let nominal = *self.nominal.get_or_insert(period);
        Timed { dt: vec![period], gap: vec![period > GAP_FACTOR * nominal; n] }
    }
}

/// The median of the positive values (the mean of the middle two for an even count), as NumPy's.
fn median_positive(d: &[f64]) -> Option<f64> {
    let mut pos: Vec<f64> = d.iter().copied().filter(|&x| x > 0.0).collect();
    let m = pos.len();
    if m == 0 {
        return None;
    }
    let (_, hi, _) = pos.select_nth_unstable_by(m / 2, f64::total_cmp);
    let hi = *hi;
    if m % 2 == 1 {
        return Some(hi);
    }
    let lo = pos[..m / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some(lo + (hi - lo) * 0.5)
}

/// Packed as `[has last time, last time, has nominal, nominal, seen, first…]`.
impl Pack for TimeBase {
    const LEN: usize = 5 + NOMINAL_WINDOW;
    fn pack(&self, out: &mut Vec<f64>) {
        for v in [self.last_time, self.nominal] {
            out.extend_from_slice(&[f64::from(u8::from(v.is_some())), v.unwrap_or(0.0)]);
        }
        out.push(self.seen as f64);
        out.extend_from_slice(&self.first);
    }
    fn unpack(s: &mut &[f64]) -> Self {
        let [a, b, c, d, k] = <[f64; 5]>::unpack(s);
        let first = <[f64; NOMINAL_WINDOW]>::unpack(s);
        // A count outside 0..=NOMINAL_WINDOW (a state edited by hand) is clamped, never indexed.
        let seen = if k.is_finite() { k.clamp(0.0, NOMINAL_WINDOW as f64) as usize } else { 0 };
        TimeBase { last_time: (a != 0.0).then_some(b), nominal: (c != 0.0).then_some(d), first, seen }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_continue_across_chunks() {
        let t: Vec<f64> = (0..10).map(|i| 0.01 * i as f64 + if i >= 6 { 0.05 } else { 0.0 }).collect();
        let mut whole = TimeBase::default();
        let one = whole.next(10, Spacing::Timestamps(&t)).unwrap();
        let mut chunked = TimeBase::default();
        let mut dt = chunked.next(4, Spacing::Timestamps(&t[..4])).unwrap().dt;
        dt.extend(chunked.next(6, Spacing::Timestamps(&t[4..])).unwrap().dt);
        assert_eq!(dt, one.dt);
        // The nominal period depends on earlier samples only: the same state either way.
        assert_eq!(whole, chunked);
        assert_eq!(one.gap, (0..10).map(|i| i == 6).collect::<Vec<_>>());
        // Going back at a chunk boundary is refused and leaves the state as it was.
        let before = chunked;
        assert!(chunked.next(1, Spacing::Timestamps(&[0.0])).is_err());
        assert_eq!(chunked, before);
    }

    #[test]
    fn gap_flags_do_not_depend_on_where_chunks_end() {
        // 100 Hz with jitter, a spacing change to 50 Hz halfway and gaps: every cut gives the
        // flags and the state of one call (the nominal period was fixed by the first chunk).
        let mut t = vec![0.0];
        for i in 1..200 {
            let d = if i < 100 { 0.01 } else { 0.02 } * (1.0 + 0.05 * ((i * 7919) % 13) as f64 / 13.0);
            let d = if i % 37 == 0 { 5.0 * d } else { d };
            t.push(t[i - 1] + d);
        }
        let mut whole = TimeBase::default();
        let one = whole.next(t.len(), Spacing::Timestamps(&t)).unwrap();
        assert!(one.gap.iter().filter(|&&g| g).count() >= 5);
        for cut in [2, 3, 7, 14, 15, 16, 40, 101, 199] {
            let mut tb = TimeBase::default();
            let mut gap = tb.next(cut, Spacing::Timestamps(&t[..cut])).unwrap().gap;
            gap.extend(tb.next(t.len() - cut, Spacing::Timestamps(&t[cut..])).unwrap().gap);
            assert_eq!(gap, one.gap, "cut at {cut}");
            assert_eq!(tb, whole, "cut at {cut}");
        }
    }

    #[test]
    fn median_as_numpy() {
        assert_eq!(median_positive(&[0.0, 3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median_positive(&[4.0, 1.0, 2.0, 3.0, 0.0]), Some(2.5));
        assert_eq!(median_positive(&[0.0]), None);
    }

    #[test]
    fn rates_and_periods() {
        let mut tb = TimeBase::default();
        assert_eq!(tb.next(3, Spacing::Rate(100.0)).unwrap(), Timed { dt: vec![0.01], gap: vec![false; 3] });
        assert_eq!(tb.next(2, Spacing::Period(0.05)).unwrap().gap, [true, true]);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-320] {
            assert!(tb.next(1, Spacing::Rate(bad)).is_err(), "{bad}");
        }
        assert!(tb.next(2, Spacing::Intervals(&[0.1])).is_err());
        let packed = crate::filters::state::to_values(&tb);
        assert_eq!(crate::filters::state::from_values::<TimeBase>(&packed).unwrap(), tb);
    }
}
