//! Plausibility of a file's units and time base: the checks a reader runs before it hands over a
//! recording.
//!
//! **Units.** Every unit a reader accepts is named here with its factor to the unit the library
//! computes in (rad/s, m/s², µT, s), so a declared unit converts in one place. A declared unit is
//! then checked against physics:
//! * accelerometer — the median specific-force norm is ≈ g on Earth (at rest exactly g, seed
//!   eq. 14; for human motion the median stays within a factor 2). Read in m/s² it must lie in
//!   [g/2, 2g]; the candidate unit whose reading does is the guess (g: ≈ 1, mg: ≈ 1000);
//! * gyroscope — the 99th percentile of the rate norm stays below [`GYR_LIMIT`] (the full scale
//!   of common MEMS gyroscopes is ±2000 °/s = 34.9 rad/s); deg/s read as rad/s exceeds it during
//!   any real motion (a walking foot reaches 600 °/s). A recording at rest cannot tell rad/s
//!   from deg/s: no guess then, never a false alarm;
//! * magnetometer — the median field norm is the Earth's field, 22–67 µT (World Magnetic Model);
//!   with margin for indoor disturbance, [`MAG_RANGE`] µT. Arbitrary units (`a.u.`, `counts`,
//!   such as Xsens's field normalised to 1 at calibration) are not checked.
//!
//! Non-finite rows (missing samples) are left out of every statistic.
//!
//! **Gaps.** The time base of the orientation filters ([`TimeBase`]) defines a gap: an interval
//! longer than [`GAP_FACTOR`](crate::filters::GAP_FACTOR) nominal periods (the median positive interval). Readers report
//! those gaps with the same definition; they never fill them.

use crate::error::{Error, Result};
use crate::filters::{Spacing, TimeBase};

/// Standard gravity (m/s²), the accelerometer's expected rest norm.
pub const GRAVITY: f64 = 9.80665;
/// The 99th percentile of the gyroscope norm above which rad/s is implausible (rad/s, ≈ 2300 °/s).
pub const GYR_LIMIT: f64 = 40.0;
/// The plausible range of the median magnetic field norm (µT).
pub const MAG_RANGE: (f64, f64) = (15.0, 100.0);

/// What a column holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quantity {
    /// Angular rate (to rad/s).
    Gyr,
    /// Specific force (to m/s²).
    Acc,
    /// Magnetic field (to µT; arbitrary units kept as they are).
    Mag,
    /// Time (to s).
    Time,
}

impl Quantity {
    /// `"gyr"`, `"acc"`, `"mag"` or `"time"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "gyr" => Ok(Quantity::Gyr),
            "acc" => Ok(Quantity::Acc),
            "mag" => Ok(Quantity::Mag),
            "time" => Ok(Quantity::Time),
            _ => Err(Error::Value {
                arg: "quantity",
                msg: format!("expected one of gyr, acc, mag, time, got {s:?}."),
            }),
        }
    }

    /// The accepted units: canonical name, factor to the computing unit (0 = arbitrary, kept),
    /// and the spellings recognised (compared after lower-casing and removing spaces).
    fn units(self) -> &'static [(&'static str, f64, &'static [&'static str])] {
        const DEG: f64 = std::f64::consts::PI / 180.0;
        match self {
            Quantity::Gyr => &[
                ("rad/s", 1.0, &["rad/s", "rads", "radps", "rad/sec", "rad.s^-1", "rad·s⁻¹"]),
                ("deg/s", DEG, &["deg/s", "°/s", "dps", "degps", "deg/sec", "degrees/s", "º/s"]),
            ],
            Quantity::Acc => &[
                ("m/s^2", 1.0, &["m/s^2", "m/s2", "m/s²", "ms^-2", "m·s⁻²", "m/s/s", "mps2"]),
                ("g", GRAVITY, &["g"]),
                ("mg", GRAVITY * 1e-3, &["mg"]),
            ],
            Quantity::Mag => &[
                ("uT", 1.0, &["ut", "µt", "μt", "microtesla"]),
                ("gauss", 100.0, &["gauss", "ga", "g"]),
                ("mgauss", 0.1, &["mgauss", "mga", "milligauss"]),
                ("nT", 1e-3, &["nt", "nanotesla"]),
                ("mT", 1e3, &["mt", "millitesla"]),
                ("a.u.", 0.0, &["a.u.", "au", "arb", "arbitrary", "counts", "count", "lsb", "raw", "any"]),
            ],
            Quantity::Time => &[
                ("s", 1.0, &["s", "sec", "seconds", "second"]),
                ("ms", 1e-3, &["ms", "msec", "milliseconds"]),
                ("us", 1e-6, &["us", "µs", "μs", "microseconds"]),
                ("ns", 1e-9, &["ns", "nanoseconds"]),
                ("min", 60.0, &["min", "minutes"]),
            ],
        }
    }

    fn name(self) -> &'static str {
        match self {
            Quantity::Gyr => "gyr",
            Quantity::Acc => "acc",
            Quantity::Mag => "mag",
            Quantity::Time => "time",
        }
    }
}

/// A unit of a quantity: its canonical name and its factor to the computing unit (rad/s, m/s²,
/// µT, s); `factor == 0` marks arbitrary magnetometer units, which are kept as they are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unit {
    /// Canonical name (`"deg/s"`, `"m/s^2"`, `"uT"`, `"a.u."`, `"ms"`, ...).
    pub name: &'static str,
    /// Multiply a value in this unit by this to get the computing unit (0: arbitrary).
    pub factor: f64,
}

/// The unit `text` names for quantity `q` (case and spaces ignored), or an error listing them.
pub fn unit(q: Quantity, text: &str) -> Result<Unit> {
    let key: String = text.chars().filter(|c| !c.is_whitespace()).collect::<String>();
    let lower = key.to_lowercase();
    let table = q.units();
    // "G" alone is gauss for a magnetometer but g for an accelerometer: each table has its own.
    for &(name, factor, spellings) in table {
        if spellings.contains(&lower.as_str()) || name.eq_ignore_ascii_case(&key) {
            return Ok(Unit { name, factor });
        }
    }
    let names: Vec<&str> = table.iter().map(|u| u.0).collect();
    Err(Error::Value {
        arg: "units",
        msg: format!("unknown {} unit {text:?}; expected one of {}.", q.name(), names.join(", ")),
    })
}

/// The result of [`check_units`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnitCheck {
    /// The statistic, in the computing unit after the declared conversion: the median norm
    /// (acc, mag) or the 99th-percentile norm (gyr); NaN without finite rows.
    pub statistic: f64,
    /// Whether the declared unit is plausible (true when it cannot be checked).
    pub plausible: bool,
    /// The unit the values look like: the declared one when plausible, another candidate whose
    /// reading is plausible, or `None` when no candidate is (or nothing can be said).
    pub guess: Option<&'static str>,
}

/// Checks `data` (raw values of quantity `q` in the `declared` unit) against physics (see the
/// module docs) and guesses the unit they are in.
pub fn check_units(q: Quantity, data: &[[f64; 3]], declared: &str) -> Result<UnitCheck> {
    let u = unit(q, declared)?;
    let norms: Vec<f64> = data
        .iter()
        .filter(|r| r.iter().all(|x| x.is_finite()))
        .map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt())
        .collect();
    let unchecked = UnitCheck { statistic: f64::NAN, plausible: true, guess: None };
    if norms.is_empty() || (q == Quantity::Mag && u.factor == 0.0) || q == Quantity::Time {
        let statistic = if norms.is_empty() { f64::NAN } else { quantile(&norms, 0.5) };
        return Ok(UnitCheck { statistic, ..unchecked });
    }
    let (raw, ok): (f64, fn(f64) -> bool) = match q {
        Quantity::Acc => (quantile(&norms, 0.5), |v| (0.5 * GRAVITY..=2.0 * GRAVITY).contains(&v)),
        Quantity::Mag => (quantile(&norms, 0.5), |v| (MAG_RANGE.0..=MAG_RANGE.1).contains(&v)),
        // Only an upper bound: a gyroscope at rest reads near zero in any unit.
        Quantity::Gyr => (quantile(&norms, 0.99), |v| v <= GYR_LIMIT),
        Quantity::Time => unreachable!("returned above"),
    };
    let statistic = raw * u.factor;
    if ok(statistic) {
        return Ok(UnitCheck { statistic, plausible: true, guess: Some(u.name) });
    }
    let guess = q
        .units()
        .iter()
        .find(|&&(name, factor, _)| factor > 0.0 && name != u.name && ok(raw * factor))
        .map(|u| u.0);
    Ok(UnitCheck { statistic, plausible: false, guess })
}

/// The `p` quantile of `v` (linear interpolation between order statistics, as NumPy's default).
fn quantile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_unstable_by(f64::total_cmp);
    let h = p * (s.len() - 1) as f64;
    let (lo, frac) = (h.floor() as usize, h - h.floor());
    let hi = (lo + 1).min(s.len() - 1);
    s[lo] + (s[hi] - s[lo]) * frac
}

/// One gap in a series of timestamps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gap {
    /// The first sample after the gap.
    pub row: usize,
    /// The time of the sample before the gap (s).
    pub start: f64,
    /// The interval spanning the gap (s).
    pub interval: f64,
    /// The samples missing in it at the nominal period (`round(interval / nominal) − 1`).
    pub missing: usize,
}

/// The gaps of strictly increasing timestamps `ts` (s), by the filters' definition (an interval
/// longer than [`GAP_FACTOR`](crate::filters::GAP_FACTOR) nominal periods), and the nominal period (NaN for fewer than two
/// samples).
pub fn gaps(ts: &[f64]) -> Result<(Vec<Gap>, f64)> {
    gaps_after(ts, None, None)
}

/// [`gaps`] of one block of a longer series read in pieces: `last_time` is the previous block's
/// last timestamp (the interval from it to `ts[0]` is checked too), `nominal` the period found
/// in the blocks before (fixed from the first block on, so a block's gaps do not depend on where
/// it was cut).
pub fn gaps_after(ts: &[f64], last_time: Option<f64>, nominal: Option<f64>) -> Result<(Vec<Gap>, f64)> {
    let mut base = TimeBase::continuing(last_time, nominal);
    let timed = base.next(ts.len(), Spacing::Timestamps(ts))?;
    let nominal = if ts.len() + usize::from(last_time.is_some()) < 2 {
        f64::NAN
    } else {
        base.period().unwrap_or(f64::NAN)
    };
    let out = timed
        .gap
        .iter()
        .enumerate()
        .filter_map(|(row, &g)| {
            // Row 0 of a first block has no interval before it (its own is the next one's).
            let start = if row > 0 { ts[row - 1] } else { last_time? };
            g.then(|| {
                let interval = timed.dt[row];
                Gap {
                    row,
                    start,
                    interval,
                    missing: ((interval / nominal).round() as usize).saturating_sub(1),
                }
            })
        })
        .collect();
    Ok((out, nominal))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize, f: impl Fn(usize) -> [f64; 3]) -> Vec<[f64; 3]> {
        (0..n).map(f).collect()
    }

    #[test]
    fn units_parse_and_convert() {
        assert_eq!(unit(Quantity::Gyr, "deg/s").unwrap().factor, std::f64::consts::PI / 180.0);
        assert_eq!(unit(Quantity::Gyr, "°/s").unwrap().name, "deg/s");
        assert_eq!(unit(Quantity::Acc, "m/s²").unwrap().name, "m/s^2");
        assert_eq!(unit(Quantity::Acc, "G").unwrap().name, "g");
        assert_eq!(unit(Quantity::Mag, "G").unwrap().name, "gauss");
        assert_eq!(unit(Quantity::Mag, "µT").unwrap().factor, 1.0);
        assert_eq!(unit(Quantity::Mag, "counts").unwrap().factor, 0.0);
        assert_eq!(unit(Quantity::Time, "us").unwrap().factor, 1e-6);
        let e = unit(Quantity::Gyr, "furlong").unwrap_err().to_string();
        assert!(e.contains("furlong") && e.contains("deg/s"), "{e}");
    }

    #[test]
    fn accelerometer_in_g_is_found() {
        let g = rows(100, |i| [0.01 * (i % 3) as f64, 0.0, 1.0]);
        let c = check_units(Quantity::Acc, &g, "m/s^2").unwrap();
        assert!(!c.plausible && c.guess == Some("g"), "{c:?}");
        assert!((c.statistic - 1.0).abs() < 0.01);
        let ok = check_units(Quantity::Acc, &g, "g").unwrap();
        assert!(ok.plausible && ok.guess == Some("g"));
        let si: Vec<[f64; 3]> = g.iter().map(|r| r.map(|x| x * GRAVITY)).collect();
        // m/s² declared as g reads ≈ 96 m/s²: m/s² is the guess.
        assert_eq!(check_units(Quantity::Acc, &si, "g").unwrap().guess, Some("m/s^2"));
        let counts: Vec<[f64; 3]> = g.iter().map(|r| r.map(|x| x * 16384.0)).collect();
        let c = check_units(Quantity::Acc, &counts, "m/s^2").unwrap();
        assert!(!c.plausible && c.guess.is_none());
    }

    #[test]
    fn gyroscope_in_deg_per_second_is_found_only_in_motion() {
        let walk = rows(1000, |i| [0.0, 600.0 * ((i as f64) * 0.05).sin(), 0.0]);
        let c = check_units(Quantity::Gyr, &walk, "rad/s").unwrap();
        assert!(!c.plausible && c.guess == Some("deg/s"), "{c:?}");
        assert!(check_units(Quantity::Gyr, &walk, "deg/s").unwrap().plausible);
        let rest = rows(1000, |_| [0.3, -0.2, 0.1]);
        assert!(check_units(Quantity::Gyr, &rest, "rad/s").unwrap().plausible);
    }

    #[test]
    fn magnetometer_in_gauss_and_missing_rows() {
        let mut m = rows(50, |_| [0.2, 0.0, -0.4]);
        m[3] = [f64::NAN; 3];
        let c = check_units(Quantity::Mag, &m, "uT").unwrap();
        assert!(!c.plausible && c.guess == Some("gauss"), "{c:?}");
        assert!(check_units(Quantity::Mag, &m, "gauss").unwrap().plausible);
        assert!(check_units(Quantity::Mag, &m, "a.u.").unwrap().plausible);
        let none = check_units(Quantity::Mag, &[[f64::NAN; 3]], "uT").unwrap();
        assert!(none.plausible && none.statistic.is_nan());
    }

    #[test]
    fn gaps_use_the_filters_definition() {
        let mut t: Vec<f64> = (0..20).map(|i| i as f64 * 0.01).collect();
        for x in &mut t[10..] {
            *x += 0.05; // five samples lost before row 10: an interval of six periods
        }
        t[15] += 0.001; // jitter is no gap
        let (g, nominal) = gaps(&t).unwrap();
        assert!((nominal - 0.01).abs() < 1e-12);
        assert_eq!(g.len(), 1);
        assert_eq!((g[0].row, g[0].missing), (10, 5));
        assert!((g[0].interval - 0.06).abs() < 1e-12 && (g[0].start - 0.09).abs() < 1e-12);
        // Two periods (one lost sample) are within GAP_FACTOR = 3.
        assert!(gaps(&[0.0, 0.01, 0.03, 0.04]).unwrap().0.is_empty());
        assert!(gaps(&[0.0, 0.0]).is_err());
        assert!(gaps(&[]).unwrap().0.is_empty());
    }
}
