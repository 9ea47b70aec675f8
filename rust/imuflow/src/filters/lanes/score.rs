//! The BROAD error metrics in the core (D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD — A
//! Benchmark for Robust Inertial Orientation Estimation", Data 6(7):72, 2021), fed block by block
//! as a filter produces its output, so that a parameter grid is scored without per-setting
//! orientation or error arrays.
//!
//! With the error quaternion `e = q_est ⊗ q_ref*` (not normalised: only ratios are used):
//! total error `2·atan2(|e_xyz|, |e_w|)` (= `2·acos(|ê_w|)`), heading error
//! `2·atan2(|e_z|, |e_w|)`, inclination error `2·atan2(|e_xy|, |e_wz|)` (= `2·acos(|ê_wz|)`),
//! in degrees, over the scored rows (mask true and reference finite); a non-finite estimate on
//! a scored row makes every value NaN. The arctangent forms are the better-conditioned
//! equivalents of `python/imuflow/metrics.py`'s arccosines: the two agree to ~1e-9° (stated and
//! checked in `tests/test_lanes.py`), not bit for bit. For 6D estimates the constant heading
//! offset (circular mean of `2·atan2(e_z, e_w)` with `e_w ≥ 0`) is removed first, which needs
//! the scored rows' error quaternions: they are kept then, and for percentiles.

use crate::fastmath::atan;
use crate::rotation::quaternion::Quat;

/// One of the three BROAD errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// Total error.
    Total,
    /// Heading error (about the vertical).
    Heading,
    /// Inclination error (the tilt part).
    Inclination,
}

impl Which {
    /// From its name in `imuflow.evaluate` (`"total"`, `"heading"`, `"inclination"`).
    pub fn parse(s: &str) -> crate::Result<Which> {
        match s {
            "total" => Ok(Which::Total),
            "heading" => Ok(Which::Heading),
            "inclination" => Ok(Which::Inclination),
            _ => Err(crate::Error::Value {
                arg: "metrics",
                msg: format!("expected 'total', 'heading' or 'inclination', got {s:?}."),
            }),
        }
    }
}

/// A summary of one error over the scored rows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Stat {
    /// Root mean square.
    Rmse,
    /// Mean.
    Mean,
    /// Maximum.
    Max,
    /// Percentile `q` (0–100), linear interpolation as NumPy's default.
    Pct(f64),
}

impl Stat {
    /// From its name in `imuflow.metrics.statistic` (`"rmse"`, `"mean"`, `"max"`, `"p<q>"`).
    pub fn parse(s: &str) -> crate::Result<Stat> {
        let bad = || crate::Error::Value {
            arg: "metrics",
            msg: format!("expected a statistic 'rmse', 'mean', 'max' or 'p<0-100>', got {s:?}."),
        };
        match s {
            "rmse" => Ok(Stat::Rmse),
            "mean" => Ok(Stat::Mean),
            "max" => Ok(Stat::Max),
            _ => match s.strip_prefix('p').and_then(|q| q.parse::<f64>().ok()) {
                Some(q) if (0.0..=100.0).contains(&q) => Ok(Stat::Pct(q)),
                _ => Err(bad()),
            },
        }
    }
}

/// The metrics to compute: `(error, statistic)` each.
#[derive(Clone, Debug, Default)]
pub struct Scoring {
    /// In the order of the output values.
    pub metrics: Vec<(Which, Stat)>,
}

/// A recording's reference orientation: `quat` one row per sample (NaN rows are not scored),
/// `mask` the rows to score (`None`: all).
#[derive(Clone, Copy, Debug)]
pub struct Reference<'a> {
    /// Reference orientations (sensor → the estimate's frame).
    pub quat: &'a [Quat],
    /// Rows to score.
    pub mask: Option<&'a [bool]>,
}

/// One run's scores.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Score {
    /// One value per metric of the [`Scoring`], degrees.
    pub values: Vec<f64>,
    /// The heading offset removed (degrees), if it was removed.
    pub heading_offset: Option<f64>,
    /// Scored rows.
    pub samples: usize,
}

const DEG: f64 = 180.0 / std::f64::consts::PI;

/// `e = q ⊗ r*`.
#[inline(always)]
fn error_quat(q: &Quat, r: &Quat) -> Quat {
    let ([qw, qx, qy, qz], [rw, rx, ry, rz]) = (*q, *r);
    [
        qw * rw + qx * rx + qy * ry + qz * rz,
        -qw * rx + qx * rw - qy * rz + qz * ry,
        -qw * ry + qx * rz + qy * rw - qz * rx,
        -qw * rz - qx * ry + qy * rx + qz * rw,
    ]
}

/// The three errors (degrees) of an error quaternion: total, heading, inclination.
#[inline(always)]
fn errors(e: &Quat) -> [f64; 3] {
    let [w, x, y, z] = *e;
    let (aw, az) = (w.abs(), z.abs());
    let xy2 = x * x + y * y;
    // atan of the ratio: an infinite ratio (|e_w| = 0) gives π/2, as atan2 does.
    let total = 2.0 * DEG * atan((xy2 + z * z).sqrt() / aw);
    let heading = 2.0 * DEG * atan(az / aw);
    let incl = 2.0 * DEG * atan(xy2.sqrt() / (w * w + z * z).sqrt());
    [total, heading, incl]
}

/// Accumulates one run's scores (see the module docs).
#[derive(Clone, Debug)]
pub struct Scorer<'a> {
    refr: Reference<'a>,
    scoring: &'a Scoring,
    remove: bool,
    /// Keep the error quaternions (heading offset or percentiles).
    keep: bool,
    kept: Vec<Quat>,
    /// Per error: sum of squares, sum, maximum.
    sums: [[f64; 3]; 3],
    n: usize,
    bad: bool,
}

impl<'a> Scorer<'a> {
    /// A scorer of one run against `refr`, removing the heading offset if `remove`.
    pub fn new(refr: &Reference<'a>, remove: bool, scoring: &'a Scoring) -> Self {
        let keep = remove || scoring.metrics.iter().any(|(_, s)| matches!(s, Stat::Pct(_)));
        Scorer {
            refr: *refr,
            scoring,
            remove,
            keep,
            kept: Vec::new(),
            sums: [[0.0, 0.0, f64::NEG_INFINITY]; 3],
            n: 0,
            bad: false,
        }
    }

    #[inline(always)]
    fn add(&mut self, err: [f64; 3]) {
        for (s, x) in self.sums.iter_mut().zip(err) {
            s[0] += x * x;
            s[1] += x;
            s[2] = if x > s[2] || x.is_nan() { x } else { s[2] };
        }
    }

    /// The estimate's rows `at..at + q.len()`.
    pub fn feed(&mut self, at: usize, q: &[Quat]) {
        let refs = &self.refr.quat[at..at + q.len()];
        let mask = self.refr.mask.map(|m| &m[at..at + q.len()]);
        for (k, (qe, r)) in q.iter().zip(refs).enumerate() {
            if mask.is_some_and(|m| !m[k]) || !r.iter().all(|x| x.is_finite()) {
                continue;
            }
            self.n += 1;
            if !qe.iter().all(|x| x.is_finite()) {
                self.bad = true;
                continue;
            }
            let e = error_quat(qe, r);
            if self.keep {
                self.kept.push(e);
            } else {
                self.add(errors(&e));
            }
        }
    }

    /// The scores.
    pub fn finish(mut self) -> Score {
        let mut offset = None;
        let mut per: [Vec<f64>; 3] = Default::default();
        let pct = self.scoring.metrics.iter().any(|(_, s)| matches!(s, Stat::Pct(_)));
        if self.keep {
            let kept = std::mem::take(&mut self.kept);
            let mut rot = None;
            if self.remove {
                let (mut s, mut c) = (0.0, 0.0);
                for e in &kept {
                    let (w, z) = if e[0] < 0.0 { (-e[0], -e[3]) } else { (e[0], e[3]) };
                    let r2 = w * w + z * z;
                    if r2 > 0.0 {
                        s += 2.0 * w * z / r2;
                        c += (w * w - z * z) / r2;
                    } else {
                        c += 1.0;
                    }
                }
                let d = if kept.is_empty() { f64::NAN } else { s.atan2(c) };
                offset = Some(d * DEG);
                if d.is_finite() {
                    let (sn, cs) = (-0.5 * d).sin_cos();
                    rot = Some((cs, sn));
                }
            }
            for e in &kept {
                let e = match rot {
                    Some((c, s)) => {
                        let [w, x, y, z] = *e;
                        [c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w]
                    }
                    None => *e,
                };
                let err = errors(&e);
                self.add(err);
                if pct {
                    for (p, x) in per.iter_mut().zip(err) {
                        p.push(x);
                    }
                }
            }
        }
        let n = self.n;
        let values = self
            .scoring
            .metrics
            .iter()
            .map(|&(which, stat)| {
                if self.bad || n == 0 {
                    return f64::NAN;
                }
                let i = which as usize;
                let s = &self.sums[i];
                match stat {
                    Stat::Rmse => (s[0] / n as f64).sqrt(),
                    Stat::Mean => s[1] / n as f64,
                    Stat::Max => s[2],
                    Stat::Pct(q) => percentile(&mut per[i], q),
                }
            })
            .collect();
        Score { values, heading_offset: offset, samples: n }
    }
}

/// NumPy's default (linear) percentile `q` of `x` (reordered in place).
fn percentile(x: &mut [f64], q: f64) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.sort_unstable_by(f64::total_cmp);
    let pos = q / 100.0 * (x.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(x.len() - 1);
    let t = pos - lo as f64;
    let (a, b) = (x[lo], x[hi]);
    if t >= 0.5 { b - (b - a) * (1.0 - t) } else { a + (b - a) * t }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_of_known_rotations() {
        let r = [1.0, 0.0, 0.0, 0.0];
        let h = 0.3f64; // rad about z, then about x
        let about_z = [(h / 2.0).cos(), 0.0, 0.0, (h / 2.0).sin()];
        let about_x = [(h / 2.0).cos(), (h / 2.0).sin(), 0.0, 0.0];
        let ez = errors(&error_quat(&about_z, &r));
        let ex = errors(&error_quat(&about_x, &r));
        for (got, want) in ez.iter().zip([h * DEG, h * DEG, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{got} {want}");
        }
        for (got, want) in ex.iter().zip([h * DEG, 0.0, h * DEG]) {
            assert!((got - want).abs() < 1e-12, "{got} {want}");
        }
        let scoring = Scoring { metrics: vec![(Which::Total, Stat::Rmse), (Which::Total, Stat::Pct(50.0))] };
        let refs = [r; 3];
        let mask = [true, true, false];
        let reference = Reference { quat: &refs, mask: Some(&mask) };
        // A constant heading offset is removed entirely.
        let mut s = Scorer::new(&reference, true, &scoring);
        s.feed(0, &[about_z; 3]);
        let sc = s.finish();
        assert_eq!(sc.samples, 2);
        assert!(sc.values[0] < 1e-12 && (sc.heading_offset.unwrap() - h * DEG).abs() < 1e-12);
    }
}
