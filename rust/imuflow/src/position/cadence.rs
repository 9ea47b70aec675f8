//! The stride period of a foot recording from its past, for the adaptive detector's widened
//! stride window ([`super::zupt::Detector::stride_periods`]).
//!
//! The period known at a sample depends on the rows up to it only, so that [`super::track`]
//! and the streaming tracker ([`super::stream::Tracker`]) use the same window at every sample:
//! the lag of the first strong peak of the autocorrelation of `|ω|` (means over 0.05 s bins)
//! over the last [`HISTORY`] s, updated every [`UPDATE_BINS`] bins (≈ 1 s). The lagged products
//! are running sums over the history (one bin in, one out: O(lags) per bin), summed afresh every
//! [`AFRESH_BINS`] bins (≈ 3.4 min; at fixed bin indices) against rounding drift.

use crate::rotation::quaternion::Vec3;

/// The history of the period estimate, s: four of the longest periods (5 s), twice what an
/// autocorrelation needs to tell a period from its multiple.
pub const HISTORY: f64 = 20.0;
/// The bins of `|ω|`, s.
const BIN: f64 = 0.05;
/// The lags searched, s: from a fast run's stride to a crawl's.
const LAG_MIN: f64 = 0.4;
const LAG_MAX: f64 = 5.0;
/// Bins between two estimates (≈ 1 s).
pub const UPDATE_BINS: usize = 20;
/// Estimates whose median is the period known (a lag taken once for another peak does not move
/// the window).
const MEDIAN_OF: usize = 5;
/// Bins between two fresh summations of the running sums.
const AFRESH_BINS: usize = 4096;
/// Room for the local maxima among the lags (every lag of a plateau is one).
const PEAKS: usize = (LAG_MAX / BIN) as usize + 1;

/// `a_k = (a_k − x·old_k) + y·new_k`, element by element (a function of its own, so that the
/// compiler knows the slices apart and uses vectors: the same operations on every path).
#[inline(always)]
fn slide(a: &mut [f64], old: &[f64], x: f64, new: &[f64], y: f64) {
    for ((a, o), n) in a.iter_mut().zip(old).zip(new) {
        *a = (*a - x * o) + y * n;
    }
}

/// The causal stride period estimate (see the module docs); its state pickles
/// ([`Cadence::pack`], [`Cadence::unpack`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Cadence {
    /// Rows per bin, the bin length (s), bins of history, the lags searched (bins).
    b: usize,
    bs: f64,
    hist: usize,
    lo: usize,
    kmax: usize,
    // --- state ---
    /// The open bin: sum and count of its finite `|ω|`, its rows.
    sum: f64,
    cnt: usize,
    rows: usize,
    /// The last bin's value (a bin without any finite row takes it).
    last: f64,
    /// Bins closed.
    nbins: usize,
    /// The last `hist` bins, newest first from slot `hist − 1 − (j mod hist)` of bin `j`, and
    /// again `hist` slots on (so that a run of lags is one slice).
    ring: Vec<f64>,
    /// The same bins oldest first: bin `j` in slot `j mod hist` (and `hist` slots on).
    fwd: Vec<f64>,
    /// `Σ y_i y_{i+k}` over the pairs in the history, k = 0..=kmax+1.
    a: Vec<f64>,
    /// `Σ y_i` over the history.
    w: f64,
    period: Option<f64>,
    /// The last estimates, s (0 for none), oldest first.
    recent: [f64; MEDIAN_OF],
    /// Scratch: the autocorrelation at lags 0..=kmax+1.
    ac: Vec<f64>,
}

impl Cadence {
    /// The estimator for sample period `dt` s (none found for a period that is not positive).
    pub fn new(dt: f64) -> Self {
        let dt = if dt > 0.0 && dt.is_finite() { dt } else { f64::INFINITY };
        let b = ((BIN / dt).round() as usize).max(1);
        let bs = b as f64 * dt;
        // Bounded by the lags and history of 0.05 s bins (a bin of rows can be shorter only at
        // rates whose row count per bin does not fit a usize).
        let kmax = ((LAG_MAX / bs).round() as usize).min((LAG_MAX / BIN) as usize);
        // At least twice the longest lag and its neighbour, so that a pair never wraps.
        let hist = ((HISTORY / bs).round() as usize).min((HISTORY / BIN) as usize).max(2 * kmax + 4);
        Cadence {
            b,
            bs,
            hist,
            lo: ((LAG_MIN / bs).round() as usize).max(1),
            kmax,
            sum: 0.0,
            cnt: 0,
            rows: 0,
            last: 0.0,
            nbins: 0,
            ring: vec![0.0; 2 * hist],
            fwd: vec![0.0; 2 * hist],
            a: vec![0.0; kmax + 2],
            w: 0.0,
            period: None,
            recent: [0.0; MEDIAN_OF],
            ac: vec![0.0; kmax + 2],
        }
    }

    /// The longest period it can find, s.
    pub fn max_period(&self) -> f64 {
        if self.kmax == 0 { 0.0 } else { self.kmax as f64 * self.bs }
    }

    /// The period known (s), `None` before one is found.
    pub fn period(&self) -> Option<f64> {
        self.period
    }

    /// Takes the next row's angular rate (NaN rows left out) and returns the period known
    /// after it.
    #[inline(always)]
    pub fn push(&mut self, g: &Vec3) -> Option<f64> {
        if self.add_rows(std::slice::from_ref(g)).1 {
            self.close();
        }
        self.period
    }

    /// Takes the rows of `g` up to the open bin's end without closing the bin: how many it
    /// took, and whether the bin is full (then [`Cadence::close_bin`] closes it, as
    /// [`Cadence::push`] of its last row does).
    #[inline(always)]
    pub(crate) fn add_rows(&mut self, g: &[Vec3]) -> (usize, bool) {
        let took = (self.b - self.rows).min(g.len());
        let (mut sum, mut cnt) = (self.sum, self.cnt);
        for r in &g[..took] {
            let m = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            // A NaN row adds +0 (the sum of magnitudes is never −0: it stays as it is).
            let ok = !m.is_nan();
            sum += if ok { m } else { 0.0 };
            cnt += usize::from(ok);
        }
        (self.sum, self.cnt, self.rows) = (sum, cnt, self.rows + took);
        (took, self.rows == self.b)
    }

    /// Closes the full bin [`Cadence::add_rows`] filled; the period known after it.
    #[inline(always)]
    pub(crate) fn close_bin(&mut self) -> Option<f64> {
        self.close();
        self.period
    }

    /// Closes a bin (inlined, so that its loops are compiled for the caller's instruction set:
    /// element by element, the same numbers on every path).
    #[inline(always)]
    fn close(&mut self) {
        let v = if self.cnt > 0 { self.sum / self.cnt as f64 } else { self.last };
        (self.sum, self.cnt, self.rows, self.last) = (0.0, 0, 0, v);
        let (h, j, nk) = (self.hist, self.nbins, self.kmax + 2);
        let (p, f) = (h - 1 - j % h, j % h);
        self.ring[p] = v;
        self.ring[p + h] = v;
        if j >= h {
            // Bin j − h leaves (its slots are bin j's): its pairs with the bins after it go,
            // and bin j's pairs with the bins before it come, each sum in that order (one pass).
            let ys = self.fwd[f];
            slide(&mut self.a, &self.fwd[f..f + nk], ys, &self.ring[p..p + nk], v);
            self.w -= ys;
        } else {
            let pairs = nk.min(j + 1);
            for (a, y) in self.a[..pairs].iter_mut().zip(&self.ring[p..p + pairs]) {
                *a += v * y;
            }
        }
        self.fwd[f] = v;
        self.fwd[f + h] = v;
        self.w += v;
        self.nbins += 1;
        if self.nbins.is_multiple_of(AFRESH_BINS) {
            self.afresh();
        }
        if self.nbins.is_multiple_of(UPDATE_BINS) {
            let p = self.estimate().unwrap_or(0.0);
            self.recent.rotate_left(1);
            self.recent[MEDIAN_OF - 1] = p;
            let mut r = self.recent;
            r.sort_by(f64::total_cmp);
            let m = r[MEDIAN_OF / 2];
            self.period = (m > 0.0).then_some(m);
        }
    }

    /// The running sums summed afresh over the history.
    #[inline(never)]
    fn afresh(&mut self) {
        let (h, nk) = (self.hist, self.kmax + 2);
        let nb = self.nbins.min(h);
        // The newest bin's slot (older ones follow); before the first bin, nothing is summed.
        let p = self.nbins.checked_sub(1).map_or(0, |n| h - 1 - n % h);
        let y = &self.ring[p..p + nb];
        self.w = y.iter().sum();
        for (k, a) in self.a.iter_mut().enumerate().take(nk) {
            *a = if k < nb { y[k..].iter().zip(y).map(|(u, v)| u * v).sum() } else { 0.0 };
        }
    }

    /// The lag of the first strong peak of the autocorrelation over the history (mean
    /// removed), between `LAG_MIN` and `LAG_MAX`, at most half the history held: the shortest
    /// lag whose local maximum reaches 0.8 of the highest, so that a multiple of the period is
    /// not taken for it; `None` without a positive peak.
    #[inline(never)]
    fn estimate(&mut self) -> Option<f64> {
        let h = self.hist;
        let nb = self.nbins.min(h);
        let hi = self.kmax.min(nb / 2).min(nb.saturating_sub(2));
        if hi < self.lo {
            return None;
        }
        let newest = h - 1 - (self.nbins - 1) % h;
        let oldest = newest + nb - 1;
        let (w, mu) = (self.w, self.w / nb as f64);
        let mm = mu * mu;
        // Σ over the pairs at lag k of (y_i − μ)(y_{i+k} − μ): the pairs leave out the k newest
        // bins on one side and the k oldest on the other.
        let n1 = hi + 2;
        let (ac, a) = (&mut self.ac[..n1], &self.a[..n1]);
        let newer = &self.ring[newest..newest + n1];
        let older = &self.ring[oldest + 1 - n1..=oldest];
        let (mut head, mut tail, mut m) = (0.0, 0.0, nb as f64);
        for k in 0..n1 {
            // m = nb − k pairs (exact: small integers).
            ac[k] = (a[k] - mu * ((w - tail) + (w - head)) + mm * m) / m;
            tail += newer[k];
            head += older[n1 - 1 - k];
            m -= 1.0;
        }
        // The local maxima (positive) among lags lo..=hi, in order; then the first reaching 0.8
        // of the highest (a maximum does no rounding: the same whatever the order).
        let mut peaks = [0usize; PEAKS];
        let (mut np, mut top) = (0, f64::NEG_INFINITY);
        let ac = &self.ac[..n1];
        for k in self.lo..=hi {
            let x = ac[k];
            if x > 0.0 && x >= ac[k - 1] && x >= ac[k + 1] {
                peaks[np] = k;
                np += 1;
                top = top.max(x);
            }
        }
        peaks[..np].iter().find(|&&k| ac[k] >= 0.8 * top).map(|&k| k as f64 * self.bs)
    }

    /// The state as numbers (the constants follow from the sample period).
    pub(crate) fn pack(&self, o: &mut Vec<f64>) {
        o.extend_from_slice(&[self.sum, self.cnt as f64, self.rows as f64, self.last, self.nbins as f64]);
        o.extend_from_slice(&self.ring[..self.hist]);
        o.extend_from_slice(&self.a);
        o.push(self.w);
        o.extend_from_slice(&[f64::from(u8::from(self.period.is_some())), self.period.unwrap_or(0.0)]);
        o.extend_from_slice(&self.recent);
    }

    /// The number of values [`Cadence::pack`] writes.
    pub(crate) fn packed_len(&self) -> usize {
        5 + self.hist + self.a.len() + 3 + MEDIAN_OF
    }

    /// Restores [`Cadence::pack`]'s values (`None` if they are not a state of this estimator).
    pub(crate) fn unpack(&mut self, v: &[f64]) -> Option<()> {
        if v.len() != self.packed_len() {
            return None;
        }
        let count = |x: f64| {
            (x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x < 2f64.powi(52)).then_some(x as usize)
        };
        let (cnt, rows, nbins) = (count(v[1])?, count(v[2])?, count(v[4])?);
        if cnt > rows || rows >= self.b {
            return None;
        }
        let h = self.hist;
        let (ring, rest) = v[5..].split_at(h);
        let (a, rest) = rest.split_at(self.a.len());
        let period = match rest[1] {
            0.0 => None,
            1.0 => Some(rest[2]),
            _ => return None,
        };
        self.recent.copy_from_slice(&rest[3..]);
        (self.sum, self.cnt, self.rows, self.last, self.nbins) = (v[0], cnt, rows, v[3], nbins);
        self.ring[..h].copy_from_slice(ring);
        self.ring[h..].copy_from_slice(ring);
        // Slot h − 1 − i of the newest-first ring is slot i of the oldest-first one.
        for (i, y) in ring.iter().rev().enumerate() {
            self.fwd[i] = *y;
            self.fwd[i + h] = *y;
        }
        self.a.copy_from_slice(a);
        self.w = rest[0];
        self.period = period;
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_running_sums_equal_fresh_sums() {
        // Past the fresh summation at 4096 bins and a full history turned over many times.
        let gyr: Vec<Vec3> = (0..50_000)
            .map(|k| [((k * 7919) % 101) as f64 * 0.01, (k as f64 * 0.004).sin() * 3.0, 0.0])
            .collect();
        let mut c = Cadence::new(0.005);
        for (k, g) in gyr.iter().enumerate() {
            c.push(g);
            if k % 3331 == 0 || k == 49_999 {
                let mut fresh = c.clone();
                fresh.afresh();
                for (x, y) in c.a.iter().zip(&fresh.a) {
                    assert!((x - y).abs() <= 1e-9 * y.abs().max(1.0), "{k}: {x} {y}");
                }
                assert!((c.w - fresh.w).abs() <= 1e-9 * fresh.w.abs().max(1.0));
            }
        }
    }
}
