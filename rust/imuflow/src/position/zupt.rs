//! Zero-velocity detectors: Skog, Händel, Nilsson, Rantakokko, "Zero-velocity detection — an
//! algorithm evaluation", IEEE Trans. Biomed. Eng. 57(11):2657–2666, 2010.
//!
//! Over a window `Ω_n` of `W` samples centred on sample `n` (shortened at the ends of the
//! recording; NaN rows left out), with `ā` the window's mean specific force:
//!
//! * **SHOE** (stance hypothesis optimal detector, the generalised likelihood-ratio test, eq. 9):
//!   `T = (1/W) Σ_{k∈Ω} ( ‖a_k − g ā/‖ā‖‖² / σ_a² + ‖ω_k‖² / σ_ω² )`, zero velocity when `T < γ`.
//!   Dimensionless; with σ_a, σ_ω the noise levels it is χ²-like, and `γ` sets the physical
//!   thresholds `σ_a√γ` (m/s²) on the acceleration and `σ_ω√γ` (rad/s) on the angular rate.
//! * **ARED** (angular rate energy): `T = √((1/W) Σ ‖ω_k‖²)`, rad/s (Skog's `T·σ_ω²`, rooted).
//! * **AMVD** (acceleration moving variance): `T = √((1/W) Σ ‖a_k − ā‖²)`, m/s².
//! * **MAG** (acceleration magnitude): `T = √((1/W) Σ (‖a_k‖ − g)²)`, m/s².
//! * **Combined**: ARED, AMVD and MAG together; `T = max(T_i / threshold_i)`, zero velocity when
//!   `T < 1` (every test agrees).
//! * **Adaptive** (the default): the SHOE statistic with a threshold that follows the gait, in
//!   the spirit of the adaptive zero-velocity detection of Wagstaff, Peretroukhin & Kelly
//!   ("Improving foot-mounted inertial navigation through real-time motion classification",
//!   IPIN 2017; IEEE Sensors J. 2020), which picks a larger SHOE threshold for running than for
//!   walking. Here the threshold is set by the signal instead of a classifier:
//!   `γ_n = clamp(r · min_{|j−n| ≤ L/2} T_j, γ_min, γ_max)`, the lowest statistic over a stride
//!   window `L` (every stride has its stance, the quietest part of it) times a ratio `r`. Slow
//!   walking has its stance minima near the noise floor, so `γ_min` (OpenShoe's order) applies;
//!   running lifts the minima by decades, and the threshold follows, up to `γ_max` (the largest
//!   physical thresholds `σ_ω√γ_max`, `σ_a√γ_max` a foot in stance can show). The constants are
//!   chosen by leave-one-session-out evaluation on the PyShoe trials (`docs/position.md`).
//!
//! The ARED, AMVD and MAG statistics are root-mean-square values so that their thresholds are
//! physical. Window sums slide by one sample and are recomputed from scratch every 1024 samples
//! (at fixed sample indices), which bounds rounding drift at O(1) cost per sample.

use super::cadence::Cadence;
use crate::error::{Error, MAX_MAGNITUDE, Result, check_magnitude};
use crate::filters::timebase::NOMINAL_WINDOW;
use crate::filters::{Spacing, TimeBase};
use crate::rotation::quaternion::Vec3;

/// The smallest SHOE noise level accepted (m/s² or rad/s).
const MIN_SIGMA: f64 = 1e-9;

/// The test statistic of a detector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DetectorKind {
    /// Skog et al.'s GLRT (dimensionless).
    Shoe,
    /// RMS angular rate, rad/s.
    Ared,
    /// RMS deviation of the specific force from its window mean, m/s².
    Amvd,
    /// RMS deviation of the specific-force magnitude from `g`, m/s².
    Mag,
    /// ARED, AMVD and MAG all below their thresholds.
    Combined,
    /// The SHOE statistic with a threshold following the per-stride minimum.
    Adaptive,
}

impl DetectorKind {
    /// `"shoe"`, `"ared"`, `"amvd"`, `"mag"` or `"combined"` (case-insensitive).
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "shoe" => Ok(Self::Shoe),
            "ared" => Ok(Self::Ared),
            "amvd" => Ok(Self::Amvd),
            "mag" => Ok(Self::Mag),
            "combined" => Ok(Self::Combined),
            "adaptive" => Ok(Self::Adaptive),
            _ => Err(Error::Value {
                arg: "kind",
                msg: format!(
                    "expected \"adaptive\", \"shoe\", \"ared\", \"amvd\", \"mag\" or \"combined\", got {s:?}."
                ),
            }),
        }
    }
}

/// Detector settings (units in each field; defaults for walking at 100–1000 Hz).
#[derive(Clone, Debug, PartialEq)]
pub struct Detector {
    /// The test.
    pub kind: DetectorKind,
    /// Window length, s (default 0.05), at least one sample.
    pub window: f64,
    /// SHOE: accelerometer noise σ_a, m/s² (default 0.01).
    pub sigma_acc: f64,
    /// SHOE: gyroscope noise σ_ω, rad/s (default 0.1°/s).
    pub sigma_gyr: f64,
    /// SHOE: threshold γ (dimensionless, default 3·10⁴).
    pub gamma: f64,
    /// ARED threshold, rad/s (default 0.3).
    pub gyr_threshold: f64,
    /// AMVD threshold, m/s² (default 1).
    pub acc_var_threshold: f64,
    /// MAG threshold, m/s² (default 1).
    pub acc_mag_threshold: f64,
    /// Gravity, m/s² (default 9.81).
    pub gravity: f64,
    /// Zero-velocity runs shorter than this are discarded, s (0 keeps all).
    pub min_duration: f64,
    /// Adaptive: threshold over the window's lowest SHOE statistic (default 2).
    pub ratio: f64,
    /// Adaptive: the window of the lowest statistic, s (default 1.5, about a slow stride).
    pub stride_window: f64,
    /// Adaptive: lowest threshold (SHOE units, default 10⁴).
    pub gamma_min: f64,
    /// Adaptive: highest threshold (SHOE units, default 10⁶: 1.7 rad/s, 10 m/s²).
    pub gamma_max: f64,
    /// Adaptive: widen the stride window to at least this many stride periods (default 1: a
    /// window holds a stride), the period known at each sample from the rows up to it
    /// ([`Cadence`]), so that slow gait (a crawl's stances come seconds apart) still has a
    /// stance in every window (`None`: the fixed window). The window's half width follows by at
    /// most a sample per sample ([`StrideHalf`]).
    pub stride_periods: Option<f64>,
}

impl Default for Detector {
    fn default() -> Self {
        Detector {
            kind: DetectorKind::Adaptive,
            window: 0.05,
            // OpenShoe's SHOE settings: thresholds σ_a√γ = 1.73 m/s² and σ_ω√γ = 0.30 rad/s.
            sigma_acc: 0.01,
            sigma_gyr: 0.1f64.to_radians(),
            gamma: 3e4,
            gyr_threshold: 0.3,
            acc_var_threshold: 1.0,
            acc_mag_threshold: 1.0,
            gravity: 9.81,
            min_duration: 0.0,
            ratio: 2.0,
            stride_window: 1.5,
            gamma_min: 1e4,
            gamma_max: 1e6,
            // Every window holds at least one stride (`docs/position.md`, twelfth session).
            stride_periods: Some(1.0),
        }
    }
}

impl Detector {
    /// Checks every setting.
    pub fn check(&self) -> Result<()> {
        let pos = [
            ("window", self.window),
            ("sigma_acc", self.sigma_acc),
            ("sigma_gyr", self.sigma_gyr),
            ("gamma", self.gamma),
            ("gyr_threshold", self.gyr_threshold),
            ("acc_var_threshold", self.acc_var_threshold),
            ("acc_mag_threshold", self.acc_mag_threshold),
            ("gravity", self.gravity),
            ("ratio", self.ratio),
            ("stride_window", self.stride_window),
            ("gamma_min", self.gamma_min),
            ("gamma_max", self.gamma_max),
        ];
        for (arg, x) in pos {
            if !(x.is_finite() && x > 0.0) {
                return Err(Error::Value {
                    arg,
                    msg: format!("expected a positive finite number, got {x}."),
                });
            }
        }
        // Bounds that keep the SHOE statistic finite for any accepted input (|x| ≤ MAX_MAGNITUDE):
        // noise levels far below any sensor's, gravity within the inputs' bound.
        for (arg, x) in [("sigma_acc", self.sigma_acc), ("sigma_gyr", self.sigma_gyr)] {
            if x < MIN_SIGMA {
                return Err(Error::Value {
                    arg,
                    msg: format!("expected at least {MIN_SIGMA:e}, got {x:e}."),
                });
            }
        }
        super::gravity::check_gravity(self.gravity)?;
        if let Some(c) = self.stride_periods
            && !(c.is_finite() && c > 0.0)
        {
            return Err(Error::Value {
                arg: "stride_periods",
                msg: format!("expected a positive finite number, got {c}."),
            });
        }
        if self.gamma_max < self.gamma_min {
            return Err(Error::Value {
                arg: "gamma_max",
                msg: format!("expected at least gamma_min ({}), got {}.", self.gamma_min, self.gamma_max),
            });
        }
        if !(self.min_duration.is_finite() && self.min_duration >= 0.0) {
            return Err(Error::Value {
                arg: "min_duration",
                msg: format!("expected a finite number of seconds ≥ 0, got {}.", self.min_duration),
            });
        }
        Ok(())
    }

    /// The window in samples for sample times `t` (at the [`nominal_period`]; at least 1).
    pub fn samples(&self, t: &[f64]) -> usize {
        self.window_samples(nominal_period(t))
    }

    /// The window in samples at sample period `dt` s (at least 1).
    pub fn window_samples(&self, dt: f64) -> usize {
        if dt > 0.0 { ((self.window / dt).round() as usize).max(1) } else { 1 }
    }

    /// Whether the statistic needs the specific-force magnitude (MAG and the combined test).
    pub(crate) fn needs_magnitude(&self) -> bool {
        matches!(self.kind, DetectorKind::Mag | DetectorKind::Combined)
    }

    /// The adaptive detector's stride window in samples at sample period `dt` s (at least 1).
    pub fn stride_samples(&self, dt: f64) -> usize {
        stride_samples(self.stride_window, dt)
    }

    /// The half widths of the adaptive detector's stride window sample by sample, at sample
    /// period `dt` s (`None` for a fixed window).
    pub(crate) fn stride_halves(&self, dt: f64) -> Option<StrideHalf> {
        match (self.kind, self.stride_periods) {
            (DetectorKind::Adaptive, Some(c)) => Some(StrideHalf::new(self.stride_window, c, dt)),
            _ => None,
        }
    }

    /// The widest half stride window in samples at sample period `dt` s (0 but for the
    /// adaptive detector): how far its threshold looks ahead.
    pub fn max_stride_half(&self, dt: f64) -> usize {
        match (self.kind, self.stride_halves(dt)) {
            (DetectorKind::Adaptive, Some(h)) => h.max_half(),
            (DetectorKind::Adaptive, None) => self.stride_samples(dt) / 2,
            _ => 0,
        }
    }
}

/// The adaptive detector's half stride window at each sample with `stride_periods = c`:
/// `round(max(L, c·T)/δt)/2` samples, `T` the stride period known from the rows up to the
/// sample ([`Cadence`]), changing by at most one sample per sample, so that both ends of the
/// window `[k − h_k, k + h_k]` never go back (a monotonic queue gives its exact minimum, in one
/// call and in a stream alike).
#[derive(Clone, Debug, PartialEq)]
pub struct StrideHalf {
    cad: Cadence,
    window: f64,
    c: f64,
    dt: f64,
    h: Option<usize>,
    /// The widest window asked for so far, s.
    widest: f64,
    /// The period the target was formed for, and the target (half width, samples).
    seen: Option<f64>,
    target: usize,
}

impl StrideHalf {
    fn new(window: f64, c: f64, dt: f64) -> Self {
        let target = stride_samples(window, dt) / 2;
        StrideHalf { cad: Cadence::new(dt), window, c, dt, h: None, widest: window, seen: None, target }
    }

    /// The half width at the next row (its angular rate `g`).
    #[inline(always)]
    pub(crate) fn next(&mut self, g: &Vec3) -> usize {
        let p = self.cad.push(g);
        self.retarget(p);
        self.step()
    }

    /// [`StrideHalf::next`] of each row of `gyr`, appended to `out`: bin by bin, the period
    /// changing only where a bin closes (its last row). Returns the least and the greatest
    /// half width appended (`(usize::MAX, 0)` for none).
    #[inline(always)]
    pub(crate) fn fill(&mut self, gyr: &[Vec3], out: &mut Vec<usize>) -> (usize, usize) {
        let (mut lo, mut hi) = (usize::MAX, 0);
        let mut rest = gyr;
        while !rest.is_empty() {
            let (took, full) = self.cad.add_rows(rest);
            rest = &rest[took..];
            let same = if full { took - 1 } else { took };
            let t = self.target;
            if self.h == Some(t) {
                out.extend(std::iter::repeat_n(t, same));
                if same > 0 {
                    (lo, hi) = (lo.min(t), hi.max(t));
                }
            } else {
                for _ in 0..same {
                    let h = self.step();
                    (lo, hi) = (lo.min(h), hi.max(h));
                    out.push(h);
                }
            }
            if full {
                let p = self.cad.close_bin();
                self.retarget(p);
                let h = self.step();
                (lo, hi) = (lo.min(h), hi.max(h));
                out.push(h);
            }
        }
        (lo, hi)
    }

    /// A new target where the period known `p` changed (once a second at most).
    #[inline(always)]
    fn retarget(&mut self, p: Option<f64>) {
        if p != self.seen {
            let w = self.window_for(p);
            self.widest = self.widest.max(w);
            (self.seen, self.target) = (p, stride_samples(w, self.dt) / 2);
        }
    }

    /// The half width one sample on: a sample closer to the target.
    #[inline(always)]
    fn step(&mut self) -> usize {
        let target = self.target;
        let h = match self.h {
            Some(h) => target.clamp(h.saturating_sub(1), h + 1),
            None => target,
        };
        self.h = Some(h);
        h
    }

    /// The stride window for the period `p` known, s: `max(L, c·T)`.
    fn window_for(&self, p: Option<f64>) -> f64 {
        p.map_or(self.window, |p| self.window.max(self.c * p))
    }

    /// The widest half width it can give.
    pub(crate) fn max_half(&self) -> usize {
        stride_samples(self.window_for(Some(self.cad.max_period())), self.dt) / 2
    }

    /// The widest stride window asked for so far, s.
    pub(crate) fn widest(&self) -> f64 {
        self.widest
    }

    /// The state as numbers.
    pub(crate) fn pack(&self, o: &mut Vec<f64>) {
        o.extend_from_slice(&[
            f64::from(u8::from(self.h.is_some())),
            self.h.unwrap_or(0) as f64,
            self.widest,
        ]);
        self.cad.pack(o);
    }

    /// The number of values [`StrideHalf::pack`] writes.
    pub(crate) fn packed_len(&self) -> usize {
        3 + self.cad.packed_len()
    }

    /// Restores [`StrideHalf::pack`]'s values (`None` if they are not a state of it).
    pub(crate) fn unpack(&mut self, v: &[f64]) -> Option<()> {
        if v.len() != self.packed_len() || !(v[1] >= 0.0 && v[1].fract() == 0.0 && v[1] < 2f64.powi(52)) {
            return None;
        }
        let h = match v[0] {
            0.0 => None,
            1.0 => Some(v[1] as usize),
            _ => return None,
        };
        let mut cad = self.cad.clone();
        cad.unpack(&v[3..])?;
        let w = self.window_for(cad.period());
        (self.h, self.widest, self.seen, self.target) =
            (h, v[2], cad.period(), stride_samples(w, self.dt) / 2);
        self.cad = cad;
        Some(())
    }
}

/// The lowest value over a window of a series whose ends never go back: a monotonic queue of
/// the candidates (index and value, NaN as +∞) in a ring that grows as needed.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct MinQueue {
    idx: Vec<usize>,
    val: Vec<f64>,
    /// Ring positions of the front and one past the back (counters; the ring is `mask + 1`).
    head: usize,
    tail: usize,
    mask: usize,
    /// The index the next value pushed has.
    next: usize,
}

impl MinQueue {
    /// An empty queue whose first value pushed has index `next`.
    pub(crate) fn new(next: usize) -> Self {
        MinQueue { idx: vec![0; 64], val: vec![0.0; 64], head: 0, tail: 0, mask: 63, next }
    }

    /// The index the next value pushed has.
    pub(crate) fn next(&self) -> usize {
        self.next
    }

    /// Pushes the value of index `next`.
    #[inline(always)]
    pub(crate) fn push(&mut self, x: f64) {
        let v = if x.is_nan() { f64::INFINITY } else { x };
        while self.tail != self.head && self.val[(self.tail - 1) & self.mask] >= v {
            self.tail -= 1;
        }
        if self.tail - self.head > self.mask {
            self.grow();
        }
        let i = self.tail & self.mask;
        (self.idx[i], self.val[i]) = (self.next, v);
        self.tail += 1;
        self.next += 1;
    }

    #[inline(never)]
    fn grow(&mut self) {
        let cap = 2 * (self.mask + 1);
        let (mut idx, mut val) = (vec![0; cap], vec![0.0; cap]);
        for (j, c) in (self.head..self.tail).enumerate() {
            (idx[j], val[j]) = (self.idx[c & self.mask], self.val[c & self.mask]);
        }
        (self.tail, self.head, self.mask, self.idx, self.val) = (self.tail - self.head, 0, cap - 1, idx, val);
    }

    /// The lowest value pushed from index `lo` on (+∞ for none).
    #[inline(always)]
    pub(crate) fn min(&mut self, lo: usize) -> f64 {
        while self.head != self.tail && self.idx[self.head & self.mask] < lo {
            self.head += 1;
        }
        if self.head == self.tail { f64::INFINITY } else { self.val[self.head & self.mask] }
    }
}

fn stride_samples(window: f64, dt: f64) -> usize {
    ((window / dt.max(f64::MIN_POSITIVE)).round() as usize).max(1)
}

/// The nominal sample period of times `t`, s: the filters' causal rule ([`TimeBase`]: the
/// median of the first [`NOMINAL_WINDOW`] intervals), 0 for fewer than two samples. It depends
/// on the first samples only, so a stream ([`super::stream::Tracker`]) knows the window lengths
/// as soon as it has them, and they are those of one call over the whole recording.
pub fn nominal_period(t: &[f64]) -> f64 {
    let m = t.len().min(NOMINAL_WINDOW + 1);
    let mut tb = TimeBase::default();
    match tb.next(m, Spacing::Timestamps(&t[..m])) {
        Ok(_) => tb.period().unwrap_or(0.0),
        Err(_) => 0.0,
    }
}

/// A detector's output.
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    /// Zero velocity per sample.
    pub mask: Vec<bool>,
    /// The test statistic per sample (NaN where the window holds no finite sample).
    pub stat: Vec<f64>,
    /// The threshold per sample (constant but for the adaptive detector; 1 for the combined).
    pub threshold: Vec<f64>,
    /// The window in samples.
    pub window: usize,
    /// The adaptive detector's widest stride window, s (with `stride_periods`, the widest
    /// `max(stride_window, c·T)` asked for; else the setting).
    pub stride_window: f64,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Sums {
    pub(crate) c: f64,
    pub(crate) a: [f64; 3],
    pub(crate) aa: f64,
    pub(crate) ww: f64,
    pub(crate) m: f64,
}

impl Sums {
    /// Adds (`s = 1`) or removes (`s = −1`) one row; `mag`: also the magnitude term (a square
    /// root per row, needed by MAG and the combined test only).
    #[inline(always)]
    pub(crate) fn add(&mut self, a: &Vec3, w: &Vec3, g: f64, s: f64, mag: bool) {
        let t = if mag { Term::of::<true>(a, w, g) } else { Term::of::<false>(a, w, g) };
        if s > 0.0 { self.push::<true>(&t) } else { self.pop::<true>(&t) }
    }

    /// Adds a row's terms (`MAG`: the magnitude term too). A row with a missing value adds
    /// zeros, which leaves every sum as it is: the sums start at +0 and never become −0
    /// (`x + y` is −0 only for two −0, `x − y` only for −0 − +0), and `x + 0 = x` for any other
    /// `x`. (`x + t` and `x − t` are exactly `x + s·t` for `s = ±1`: the sums are those of
    /// multiplying by the sign, without the products.)
    #[inline(always)]
    fn push<const MAG: bool>(&mut self, t: &Term) {
        self.c += t.c;
        for j in 0..3 {
            self.a[j] += t.a[j];
        }
        self.aa += t.aa;
        self.ww += t.ww;
        if MAG {
            self.m += t.m;
        }
    }

    /// Removes a row's terms (zeros for a row with a missing value, as [`Sums::push`]).
    #[inline(always)]
    fn pop<const MAG: bool>(&mut self, t: &Term) {
        self.c -= t.c;
        for j in 0..3 {
            self.a[j] -= t.a[j];
        }
        self.aa -= t.aa;
        self.ww -= t.ww;
        if MAG {
            self.m -= t.m;
        }
    }
}

/// One row's terms of the window sums (zeros for a row with a missing value: `c` 0, else 1).
#[derive(Clone, Copy, Debug, Default)]
struct Term {
    c: f64,
    a: [f64; 3],
    aa: f64,
    ww: f64,
    m: f64,
}

impl Term {
    #[inline(always)]
    fn of<const MAG: bool>(a: &Vec3, w: &Vec3, g: f64) -> Term {
        let aa = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
        let ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
        // Infinite values and those beyond ±MAX_MAGNITUDE (1e100) were rejected before, so the
        // sum of squares is finite, and NaN exactly when a value is.
        if (aa + ww).is_nan() {
            return Term::default();
        }
        let m = if MAG {
            let r = aa.sqrt() - g;
            r * r
        } else {
            0.0
        };
        Term { c: 1.0, a: *a, aa, ww, m }
    }
}

/// Runs detector `d` on `gyr` (rad/s) and `acc` (m/s²) sampled at times `t` (s).
pub fn detect(gyr: &[Vec3], acc: &[Vec3], t: &[f64], d: &Detector) -> Result<Detection> {
    d.check()?;
    let n = acc.len();
    if gyr.len() != n {
        return Err(Error::Length { args: ("gyr", "acc"), got: (n, gyr.len()) });
    }
    if t.len() != n {
        return Err(Error::Length { args: ("acc", "timestamps"), got: (n, t.len()) });
    }
    // One branch-free pass in the usual case (no value infinite or beyond the magnitude bound;
    // NaN is missing data); the checks that name the row only when it finds one.
    let suspect = |x: &[Vec3]| {
        x.iter().fold(false, |b, r| b | r.iter().fold(false, |b, v| b | (v.abs() > MAX_MAGNITUDE)))
    };
    if suspect(gyr) || suspect(acc) {
        for (arg, x) in [("gyr", gyr), ("acc", acc)] {
            if let Some(row) = x.iter().position(|r| r.iter().any(|v| v.is_infinite())) {
                return Err(Error::NonFinite { arg, row });
            }
            check_magnitude(arg, x)?;
        }
    }
    Ok(detect_checked(gyr, acc, t, d))
}

/// [`detect`] on inputs it would accept (settings checked, equal lengths, no infinite value
/// and none beyond the magnitude bound), as [`super::track`] has made sure before.
pub(crate) fn detect_checked(gyr: &[Vec3], acc: &[Vec3], t: &[f64], d: &Detector) -> Detection {
    crate::simd::dispatch(Detect { gyr, acc, t, d })
}

/// [`detect_rows`] compiled once per instruction set and chosen at run time (no fused
/// multiply-add: the same numbers on every path).
struct Detect<'a> {
    gyr: &'a [Vec3],
    acc: &'a [Vec3],
    t: &'a [f64],
    d: &'a Detector,
}

impl crate::simd::Kernel for Detect<'_> {
    type Output = Detection;
    #[inline(always)]
    fn run<const FMA: bool>(self) -> Detection {
        detect_rows(self.gyr, self.acc, self.t, self.d)
    }
}

#[inline(always)]
fn detect_rows(gyr: &[Vec3], acc: &[Vec3], t: &[f64], d: &Detector) -> Detection {
    let n = acc.len();
    let dt = nominal_period(t);
    let w = d.window_samples(dt);
    let g = d.gravity;
    // One loop per statistic (no test of the kind per sample; the magnitude term only where
    // it is used).
    let stat = match d.kind {
        DetectorKind::Shoe | DetectorKind::Adaptive => {
            window_stats::<false>(gyr, acc, w, g, |s| shoe(s, d, g))
        }
        DetectorKind::Ared => window_stats::<false>(gyr, acc, w, g, ared),
        DetectorKind::Amvd => window_stats::<false>(gyr, acc, w, g, amvd),
        DetectorKind::Mag => window_stats::<true>(gyr, acc, w, g, mag),
        DetectorKind::Combined => window_stats::<true>(gyr, acc, w, g, |s| combined(s, d)),
    };
    let mut sw = d.stride_window;
    let adapt = |x: f64| adaptive_threshold(d, x);
    let thr = match (d.kind, d.stride_halves(dt)) {
        (DetectorKind::Adaptive, Some(mut sh)) => {
            let mut halves = Vec::with_capacity(n);
            let (lo, hi) = sh.fill(gyr, &mut halves);
            sw = sh.widest();
            window_min_map(&stat, |k| halves[k], lo, hi, adapt)
        }
        (DetectorKind::Adaptive, None) => {
            let h = d.stride_samples(dt) / 2;
            window_min_map(&stat, |_| h, h, h, adapt)
        }
        _ => vec![threshold(d); n],
    };
    let mut mask: Vec<bool> = stat.iter().zip(&thr).map(|(&x, &g)| x < g).collect();
    if d.min_duration > 0.0 {
        drop_short_runs(&mut mask, t, d.min_duration);
    }
    Detection { mask, stat, threshold: thr, window: w, stride_window: sw }
}

/// The statistic `f` of the sums over a window of `w` rows centred on each row (shortened at
/// the ends): sliding sums, each row's terms added as it enters and removed as it leaves,
/// summed afresh every 1024 rows (at fixed row indices) against the rounding of long running
/// sums. `MAG`: with the magnitude term.
#[inline(always)]
fn window_stats<const MAG: bool>(
    gyr: &[Vec3],
    acc: &[Vec3],
    w: usize,
    g: f64,
    f: impl Fn(&Sums) -> f64,
) -> Vec<f64> {
    let n = acc.len();
    let (back, ahead) = ((w - 1) / 2, w / 2);
    let mut stat = Vec::with_capacity(n);
    let term = |i: usize| Term::of::<MAG>(&acc[i], &gyr[i], g);
    // A row's terms, formed as it enters, are kept until it leaves `w` rows later: a ring of
    // more than `min(w, n)` slots (the rows of one window never share one).
    let mask = (w.min(n) + 1).next_power_of_two() - 1;
    let mut ring = vec![Term::default(); mask + 1];
    let mut k0 = 0;
    while k0 < n {
        let k1 = (k0 + 1024).min(n);
        let (l, h) = (k0.saturating_sub(back), (k0 + ahead).min(n - 1));
        let mut s = Sums::default();
        for i in l..=h {
            let t = term(i);
            ring[i & mask] = t;
            s.push::<MAG>(&t);
        }
        stat.push(f(&s));
        // Then the row `k + ahead` enters (while there is one) and the row `k − back − 1`
        // leaves (once there is one), in that order: rows k0 + 1..a only enter, a..b both,
        // b..k1 only leave.
        let a = (back + 1).clamp(k0 + 1, k1);
        let b = n.saturating_sub(ahead).clamp(a, k1);
        for k in k0 + 1..a {
            if k + ahead < n {
                let t = term(k + ahead);
                ring[(k + ahead) & mask] = t;
                s.push::<MAG>(&t);
            }
            stat.push(f(&s));
        }
        for k in a..b {
            let (t, out) = (term(k + ahead), ring[(k - back - 1) & mask]);
            ring[(k + ahead) & mask] = t;
            s.push::<MAG>(&t);
            s.pop::<MAG>(&out);
            stat.push(f(&s));
        }
        for k in b..k1 {
            s.pop::<MAG>(&ring[(k - back - 1) & mask]);
            stat.push(f(&s));
        }
        k0 = k1;
    }
    stat
}

/// `min_{|j−k| ≤ h} x_j` for every `k` (NaN left out; +∞ where all are NaN), O(n) whatever
/// `h`: van Herk (1992) / Gil & Werman (1993), as [`window_min_map`] forms it.
pub fn sliding_min(x: &[f64], h: usize) -> Vec<f64> {
    window_min_map(x, |_| h, h, h, |m| m)
}

/// `f(min x_j over |j − k| ≤ h_k, 0 ≤ j < n)` for every `k`, NaN left out (+∞ for none), for
/// half widths `h_k = half(k)` between `lo` and `hi` that change by at most one per sample,
/// so that both ends of the window never go back. Over the series padded with `hi` values +∞
/// on each side (the window then never shortens), in blocks of `b = 2 lo + 1` samples, the
/// minima of each block's prefixes and suffixes (van Herk 1992, Gil & Werman 1993): a window
/// of at least `b` samples from `l` to `u` is its first block's suffix from `l`, its last
/// block's prefix to `u` and the whole blocks between (none while the half width is `lo`,
/// e.g. all of a walk). Exact: a minimum does no rounding, whatever the order.
#[inline(always)]
fn window_min_map(
    x: &[f64],
    half: impl Fn(usize) -> usize,
    lo: usize,
    hi: usize,
    f: impl Fn(f64) -> f64,
) -> Vec<f64> {
    let n = x.len();
    if n == 0 {
        return Vec::new();
    }
    // A window wider than the series is the whole series (and 2h + 1 cannot overflow).
    let (lo, pad) = (lo.min(n), hi.min(n));
    let b = 2 * lo + 1;
    let len = (n + 2 * pad).div_ceil(b) * b;
    // NaN never reaches a comparison: `if v < m { v } else { m }` is one `minsd`.
    let min = |m: f64, v: f64| if v < m { v } else { m };
    let mut suf = vec![f64::INFINITY; len];
    for (o, &v) in suf[pad..pad + n].iter_mut().zip(x) {
        *o = if v.is_nan() { f64::INFINITY } else { v };
    }
    let mut pre = vec![f64::INFINITY; len];
    for (p, s) in pre.chunks_exact_mut(b).zip(suf.chunks_exact(b)) {
        let mut run = f64::INFINITY;
        for (o, &v) in p.iter_mut().zip(s) {
            run = min(run, v);
            *o = run;
        }
    }
    for s in suf.chunks_exact_mut(b) {
        let mut run = f64::INFINITY;
        for o in s.iter_mut().rev() {
            run = min(run, *o);
            *o = run;
        }
    }
    // The output is written over the suffix minima (no fresh array): `k ≤ l`, so every read
    // is at or ahead of the writes.
    // The starts of the blocks after those of the window's ends (moved on as the ends move).
    let next_block = |i: usize| (i / b + 1) * b;
    let (mut k, mut nl, mut nu) = (0, 0, 0);
    while k < n {
        let h = half(k).min(n);
        if h == lo {
            // A run of the shortest window: one block's suffix and the next one's prefix.
            let mut e = k + 1;
            while e < n && half(e).min(n) == lo {
                e += 1;
            }
            let (l, u) = (k + pad - lo, k + pad + lo);
            for i in 0..e - k {
                suf[k + i] = f(min(suf[l + i], pre[u + i]));
            }
            (k, nl) = (e, 0);
            continue;
        }
        let (l, u) = (k + pad - h, k + pad + h);
        if nl == 0 {
            (nl, nu) = (next_block(l), next_block(u));
        }
        while l >= nl {
            nl += b;
        }
        while u >= nu {
            nu += b;
        }
        let mut m = min(suf[l], pre[u]);
        let mut s = nl;
        while s + b < nu {
            m = min(m, pre[s + b - 1]);
            s += b;
        }
        suf[k] = f(m);
        k += 1;
    }
    suf.truncate(n);
    suf
}

/// The threshold a statistic is compared with (the adaptive detector's floor).
pub(crate) fn threshold(d: &Detector) -> f64 {
    match d.kind {
        DetectorKind::Shoe => d.gamma,
        DetectorKind::Ared => d.gyr_threshold,
        DetectorKind::Amvd => d.acc_var_threshold,
        DetectorKind::Mag => d.acc_mag_threshold,
        DetectorKind::Combined => 1.0,
        DetectorKind::Adaptive => d.gamma_min,
    }
}

/// The adaptive threshold over a window whose lowest statistic is `lowest`: `ratio` times it,
/// within `[gamma_min, gamma_max]`.
#[inline(always)]
pub(crate) fn adaptive_threshold(d: &Detector, lowest: f64) -> f64 {
    (d.ratio * lowest).clamp(d.gamma_min, d.gamma_max)
}

/// The statistic of detector `d` over window sums `s` (NaN for a window without a finite row).
#[inline(always)]
pub(crate) fn statistic(s: &Sums, d: &Detector, g: f64) -> f64 {
    match d.kind {
        DetectorKind::Shoe | DetectorKind::Adaptive => shoe(s, d, g),
        DetectorKind::Ared => ared(s),
        DetectorKind::Amvd => amvd(s),
        DetectorKind::Mag => mag(s),
        DetectorKind::Combined => combined(s, d),
    }
}

// The count is a sum of ±1: an exact integer (no rounding needed).

#[inline(always)]
fn shoe(s: &Sums, d: &Detector, g: f64) -> f64 {
    if s.c < 0.5 {
        return f64::NAN;
    }
    let c = s.c;
    let na = (s.a[0] * s.a[0] + s.a[1] * s.a[1] + s.a[2] * s.a[2]).sqrt();
    let acc = (s.aa - 2.0 * g * na + c * g * g).max(0.0);
    (acc / (d.sigma_acc * d.sigma_acc) + s.ww.max(0.0) / (d.sigma_gyr * d.sigma_gyr)) / c
}

#[inline(always)]
fn ared(s: &Sums) -> f64 {
    if s.c < 0.5 { f64::NAN } else { (s.ww.max(0.0) / s.c).sqrt() }
}

#[inline(always)]
fn amvd(s: &Sums) -> f64 {
    if s.c < 0.5 {
        return f64::NAN;
    }
    let c = s.c;
    let na = (s.a[0] * s.a[0] + s.a[1] * s.a[1] + s.a[2] * s.a[2]).sqrt();
    (s.aa / c - (na / c) * (na / c)).max(0.0).sqrt()
}

#[inline(always)]
fn mag(s: &Sums) -> f64 {
    if s.c < 0.5 { f64::NAN } else { (s.m.max(0.0) / s.c).sqrt() }
}

#[inline(always)]
fn combined(s: &Sums, d: &Detector) -> f64 {
    if s.c < 0.5 {
        return f64::NAN;
    }
    (ared(s) / d.gyr_threshold).max(amvd(s) / d.acc_var_threshold).max(mag(s) / d.acc_mag_threshold)
}

/// Clears runs of `true` shorter than `min` seconds.
pub fn drop_short_runs(mask: &mut [bool], t: &[f64], min: f64) {
    let n = mask.len();
    let mut k = 0;
    while k < n {
        if !mask[k] {
            k += 1;
            continue;
        }
        let s = k;
        while k < n && mask[k] {
            k += 1;
        }
        if t[k - 1] - t[s] < min {
            mask[s..k].iter_mut().for_each(|m| *m = false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_is_detected_and_motion_is_not() {
        let n = 300;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 100.0).collect();
        let mut acc = vec![[0.0, 0.0, 9.81]; n];
        let mut gyr = vec![[0.0; 3]; n];
        for k in 100..200 {
            acc[k] = [5.0, 0.0, 9.81];
            gyr[k] = [0.0, 2.0, 0.0];
        }
        for kind in ["adaptive", "shoe", "ared", "amvd", "mag", "combined"] {
            let d = Detector { kind: DetectorKind::parse(kind).unwrap(), ..Default::default() };
            let r = detect(&gyr, &acc, &t, &d).unwrap();
            assert!(r.mask[50] && r.mask[250], "{kind}");
            if kind != "amvd" {
                assert!(!r.mask[150], "{kind}");
            }
        }
    }

    #[test]
    fn sliding_sums_match_direct_sums() {
        let n = 3000;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 200.0).collect();
        let acc: Vec<Vec3> =
            (0..n).map(|k| [(k as f64 * 0.1).sin(), 0.3, 9.8 + (k as f64 * 0.07).cos()]).collect();
        let gyr: Vec<Vec3> = (0..n).map(|k| [(k as f64 * 0.05).sin(), 0.1, 0.0]).collect();
        let d = Detector { kind: DetectorKind::Shoe, ..Default::default() };
        let r = detect(&gyr, &acc, &t, &d).unwrap();
        let w = r.window;
        for k in [0usize, 5, 1023, 1500, 2999] {
            let (l, h) = (k.saturating_sub((w - 1) / 2), (k + w / 2).min(n - 1));
            let mut s = Sums::default();
            for i in l..=h {
                s.add(&acc[i], &gyr[i], d.gravity, 1.0, true);
            }
            let direct = statistic(&s, &d, d.gravity);
            assert!((direct - r.stat[k]).abs() <= 1e-9 * direct.abs().max(1.0));
        }
    }

    #[test]
    fn a_window_wider_than_the_recording_is_the_whole_recording() {
        let (t, gyr, acc, _) = crawl(500);
        for kind in ["adaptive", "shoe", "combined"] {
            let kind = DetectorKind::parse(kind).unwrap();
            let huge = Detector { kind, window: 1e9, stride_window: 1e9, ..Default::default() };
            let whole = Detector { kind, window: 5.0, stride_window: 5.0, ..Default::default() };
            let (a, b) = (detect(&gyr, &acc, &t, &huge).unwrap(), detect(&gyr, &acc, &t, &whole).unwrap());
            assert_eq!((a.stat, a.threshold, a.mask), (b.stat, b.threshold, b.mask));
        }
    }

    #[test]
    fn sliding_min_matches_direct_min() {
        let x: Vec<f64> =
            (0..200).map(|k| if k % 37 == 5 { f64::NAN } else { ((k * 7919) % 101) as f64 }).collect();
        for h in [0usize, 1, 3, 10, 250, usize::MAX / 2, usize::MAX] {
            let m = sliding_min(&x, h);
            for k in 0..x.len() {
                let direct = x[k.saturating_sub(h)..=k.saturating_add(h).min(x.len() - 1)]
                    .iter()
                    .filter(|v| !v.is_nan())
                    .fold(f64::INFINITY, |a, &b| a.min(b));
                assert_eq!(m[k], direct, "h {h} k {k}");
            }
        }
    }

    #[test]
    fn window_min_over_changing_half_widths_is_the_direct_min() {
        // Half widths stepping by at most one, from the shortest to over three times it (whole
        // blocks between the ends), runs of the shortest between; NaN values and the ends.
        let x: Vec<f64> =
            (0..3000).map(|k| if k % 41 == 7 { f64::NAN } else { ((k * 7919) % 1009) as f64 }).collect();
        for lo in [0usize, 1, 5, 40] {
            let mut h = lo;
            let halves: Vec<usize> = (0..x.len())
                .map(|k| {
                    let target = if (k / 400) % 2 == 1 { 3 * lo + 7 } else { lo };
                    h = target.clamp(h.saturating_sub(1), h + 1);
                    h
                })
                .collect();
            let hi = *halves.iter().max().unwrap();
            let m = window_min_map(&x, |k| halves[k], lo, hi, |m| m);
            for (k, &h) in halves.iter().enumerate() {
                let direct = x[k.saturating_sub(h)..=(k + h).min(x.len() - 1)]
                    .iter()
                    .filter(|v| !v.is_nan())
                    .fold(f64::INFINITY, |a, &b| a.min(b));
                assert_eq!(m[k], direct, "lo {lo} k {k} h {h}");
            }
        }
    }

    #[test]
    fn stride_half_widths_in_bins_equal_those_row_by_row() {
        // The crawl's widening window and NaN rows, filled in pieces cut inside bins.
        let (_, mut gyr, _, _) = crawl(6000);
        for r in gyr.iter_mut().skip(2500).take(37) {
            *r = [f64::NAN; 3];
        }
        let d = Detector { stride_periods: Some(1.25), ..Default::default() };
        let mut one = d.stride_halves(0.005).unwrap();
        let rows: Vec<usize> = gyr.iter().map(|g| one.next(g)).collect();
        let mut sh = d.stride_halves(0.005).unwrap();
        let mut filled = Vec::new();
        let (mut lo, mut hi) = (usize::MAX, 0);
        let mut s = 0;
        for e in [1, 7, 10, 23, 1999, 2000, 4567, 6000] {
            let (l, h) = sh.fill(&gyr[s..e], &mut filled);
            (lo, hi) = (lo.min(l), hi.max(h));
            s = e;
        }
        assert_eq!(filled, rows);
        assert_eq!(sh, one);
        assert_eq!((lo, hi), (*rows.iter().min().unwrap(), *rows.iter().max().unwrap()));
        assert!(hi > lo + 100, "{lo} {hi}");
    }

    #[test]
    fn adaptive_threshold_follows_a_high_floor_and_stays_in_its_bounds() {
        // A "running" foot: stances whose quietest samples still turn at 0.8 rad/s.
        let n = 2000;
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 200.0).collect();
        let acc = vec![[0.0, 0.0, 9.81]; n];
        let gyr: Vec<Vec3> = (0..n)
            .map(|k| [0.0, 0.8 + 6.0 * (std::f64::consts::PI * t[k] / 0.7).sin().powi(2), 0.0])
            .collect();
        let shoe =
            detect(&gyr, &acc, &t, &Detector { kind: DetectorKind::Shoe, ..Default::default() }).unwrap();
        assert!(!shoe.mask.iter().any(|&z| z));
        let d = Detector::default();
        let r = detect(&gyr, &acc, &t, &d).unwrap();
        assert!(r.mask.iter().any(|&z| z) && r.mask.iter().filter(|&&z| z).count() < n / 3);
        assert!(r.threshold.iter().all(|&g| (d.gamma_min..=d.gamma_max).contains(&g)));
        assert_eq!(r.stat, shoe.stat);
    }

    /// A crawl-like foot at 200 Hz: a 3 s cycle of 0.6 s still, 0.4 s fast, 1.6 s slow (0.2
    /// rad/s: above the floor, but the quietest part of a 1.5 s window), 0.4 s fast.
    fn crawl(n: usize) -> (Vec<f64>, Vec<Vec3>, Vec<Vec3>, Vec<bool>) {
        let t: Vec<f64> = (0..n).map(|k| k as f64 / 200.0).collect();
        let phase = |x: f64| x.rem_euclid(3.0);
        let w = |x: f64| match phase(x) {
            p if p < 0.6 => 0.0,
            p if !(1.0..2.6).contains(&p) => 3.0,
            _ => 0.2,
        };
        let gyr = t.iter().map(|&x| [0.0, w(x), 0.0]).collect();
        let acc = vec![[0.0, 0.0, 9.81]; n];
        // The middle of each slow part, clear of the windows' reach into the fast parts.
        let slow = t.iter().map(|&x| (1.4..2.2).contains(&phase(x))).collect();
        (t, gyr, acc, slow)
    }

    /// The period known after every row of `gyr` at period `dt`.
    fn periods(gyr: &[Vec3], dt: f64) -> Vec<Option<f64>> {
        let mut c = Cadence::new(dt);
        gyr.iter().map(|g| c.push(g)).collect()
    }

    #[test]
    fn stride_period_is_the_cycle_not_a_multiple_or_a_part() {
        let (t, gyr, _, _) = crawl(6000);
        let p = periods(&gyr, t[1] - t[0]);
        // Known once the history holds two cycles (6 s) in most of the last five estimates
        // (one a second), from the past only: a row's period does not depend on the rows after it.
        assert!(p[..1199].iter().all(|p| p.is_none() || (p.unwrap() - 3.0).abs() > 0.05));
        for x in &p[1800..] {
            assert!((x.unwrap() - 3.0).abs() <= 0.05, "{x:?}");
        }
        let mut cut = gyr[..3000].to_vec();
        cut.extend(vec![[0.0, 9.0, 0.0]; 3000]);
        assert_eq!(periods(&cut, 0.005)[..3000], p[..3000]);
        // A walking-like cycle of 1.1 s with a weaker half-period bump.
        let walk: Vec<Vec3> = t
            .iter()
            .map(|&x| {
                let a = (std::f64::consts::PI * x / 1.1).sin().powi(2);
                [0.0, 4.0 * a * a + 0.5 * (2.0 * std::f64::consts::PI * x / 0.55).sin().abs(), 0.0]
            })
            .collect();
        let p = periods(&walk, 0.005);
        assert!((p[5999].unwrap() - 1.1).abs() <= 0.05, "{:?}", p[5999]);
        // The crawl after the walk: the history forgets the walk within its 20 s.
        let mut both = walk.clone();
        both.extend(crawl(8000).1);
        let p = periods(&both, 0.005);
        assert!((p[6000 + 7999].unwrap() - 3.0).abs() <= 0.05, "{:?}", p[13999]);
        assert!(periods(&vec![[0.0; 3]; 2000], 0.005).iter().all(|p| p.is_none()));
        assert!(periods(&walk[..100], 0.005).iter().all(|p| p.is_none()));
        assert!(periods(&walk, 0.0).iter().all(|p| p.is_none()));
        // NaN rows are left out; a bin of NaN rows holds the last bin's value.
        let mut holes = walk.clone();
        for r in holes.iter_mut().skip(2000).take(300) {
            *r = [f64::NAN; 3];
        }
        assert!((periods(&holes, 0.005)[5999].unwrap() - 1.1).abs() <= 0.05);
    }

    #[test]
    fn stride_periods_keep_a_slow_gaits_motion_out_of_its_stances() {
        let (t, gyr, acc, slow) = crawl(6000);
        let fixed = detect(&gyr, &acc, &t, &Detector { stride_periods: None, ..Default::default() }).unwrap();
        assert_eq!(fixed.stride_window, 1.5);
        let d = Detector { stride_periods: Some(1.25), ..Default::default() };
        let wide = detect(&gyr, &acc, &t, &d).unwrap();
        assert!((wide.stride_window - 3.75).abs() < 0.1, "{}", wide.stride_window);
        assert_eq!(wide.stat, fixed.stat);
        // Once the period is known (9 s) and the window has widened (≤ 1.1 s more):
        let known = 2100;
        let passed = |m: &[bool]| m.iter().zip(&slow).skip(known).filter(|(z, s)| **z && **s).count();
        let n_slow = slow.iter().skip(known).filter(|&&s| s).count();
        // The fixed window passes the slow motion for stance; the widened one does not, and
        // keeps every still stance.
        assert!(passed(&fixed.mask) > n_slow * 9 / 10, "{} of {n_slow}", passed(&fixed.mask));
        assert_eq!(passed(&wide.mask), 0);
        for k in 0..t.len() {
            if gyr[k][1] == 0.0
                && (k > 10 && gyr[k - 10][1] == 0.0 && gyr.get(k + 10).is_some_and(|g| g[1] == 0.0))
            {
                assert!(wide.mask[k], "{k}");
            }
        }
        // The threshold is the exact minimum over the time-varying window.
        let mut sh = d.stride_halves(0.005).unwrap();
        for k in 0..t.len() {
            let h = sh.next(&gyr[k]);
            let m = wide.stat[k.saturating_sub(h)..=(k + h).min(t.len() - 1)]
                .iter()
                .fold(f64::INFINITY, |a, &b| a.min(b));
            assert_eq!(wide.threshold[k], (d.ratio * m).clamp(d.gamma_min, d.gamma_max), "{k}");
        }
        assert_eq!(d.max_stride_half(0.005), 625);
        // Not for the fixed detectors, and a bad value is refused.
        let shoe = Detector { kind: DetectorKind::Shoe, stride_periods: Some(1.25), ..Default::default() };
        assert!(shoe.stride_halves(0.005).is_none());
        assert_eq!(detect(&gyr, &acc, &t, &shoe).unwrap().stride_window, 1.5);
        for c in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let bad = Detector { stride_periods: Some(c), ..Default::default() };
            assert!(detect(&gyr, &acc, &t, &bad).is_err());
        }
    }
}
