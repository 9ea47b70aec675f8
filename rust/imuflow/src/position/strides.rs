//! Stride segmentation at zero-velocity phases and per-stride parameters.
//!
//! A stride runs from one zero-velocity phase to the next. Its borders are the middles of the
//! phases (mid-stance), but no further than half the median phase duration from the phase's end
//! (start border) or start (end border), so that standing still before or after walking does not
//! count as stride time. The foot does not move within a phase, so the stride length does not
//! depend on this choice.
//!
//! Phases separated by less than [`MIN_SWING`] are one stance: no foot swings that fast (a
//! sprinter's swing lasts about 0.3 s), while a detector flickering at the ends of a stance, or
//! missing and saturated rows inside one (never zero-velocity samples), would otherwise split it
//! into extra strides.

use nalgebra::Vector3;

/// One stride.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stride {
    /// First sample.
    pub start: usize,
    /// Last sample.
    pub end: usize,
    /// Duration, s.
    pub duration: f64,
    /// Horizontal displacement, m.
    pub length: f64,
    /// `length / duration`, m/s.
    pub speed: f64,
    /// Largest height above the straight line joining the two borders, m.
    pub clearance: f64,
    /// Height change, m.
    pub height_change: f64,
}

/// The shortest swing between two stances, s.
pub const MIN_SWING: f64 = 0.15;

/// The zero-velocity phases `(first, last)` of a mask, those less than `min_gap` s apart (times
/// `t`) merged.
pub fn stances(zupt: &[bool], t: &[f64], min_gap: f64) -> Vec<(usize, usize)> {
    let mut out: Vec<(usize, usize)> = Vec::new();
    for (s, e) in phases(zupt) {
        match out.last_mut() {
            Some(last) if t[s] - t[last.1] < min_gap => last.1 = e,
            _ => out.push((s, e)),
        }
    }
    out
}

/// The zero-velocity phases `(first, last)` of a mask.
pub fn phases(zupt: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < zupt.len() {
        if zupt[k] {
            let s = k;
            while k < zupt.len() && zupt[k] {
                k += 1;
            }
            out.push((s, k - 1));
        } else {
            k += 1;
        }
    }
    out
}

/// The strides of a trajectory `pos` (m, z up) with its zero-velocity mask and times (s).
pub fn strides<P: Copy + Into<Vector3<f64>>>(pos: &[P], zupt: &[bool], t: &[f64]) -> Vec<Stride> {
    let pos_at = |k: usize| -> Vector3<f64> { pos[k].into() };
    let ph = stances(zupt, t, MIN_SWING);
    if ph.len() < 2 {
        return Vec::new();
    }
    let mut d: Vec<f64> = ph.iter().map(|&(s, e)| t[e] - t[s]).collect();
    let m = d.len() / 2;
    let half = 0.5 * *d.select_nth_unstable_by(m, |a, b| a.total_cmp(b)).1;
    let mid = |s: usize, e: usize| (s + e) / 2;
    let mut out = Vec::with_capacity(ph.len() - 1);
    for w in ph.windows(2) {
        let ((s0, e0), (s1, e1)) = (w[0], w[1]);
        let mut a = mid(s0, e0);
        while a < e0 && t[e0] - t[a] > half {
            a += 1;
        }
        let mut b = mid(s1, e1);
        while b > s1 && t[b] - t[s1] > half {
            b -= 1;
        }
        let (pa, pb) = (pos_at(a), pos_at(b));
        let length = (pb - pa).xy().norm();
        let duration = t[b] - t[a];
        let mut clearance: f64 = 0.0;
        for k in a..=b {
            let u = if duration > 0.0 { (t[k] - t[a]) / duration } else { 0.0 };
            clearance = clearance.max(pos_at(k).z - (pa.z + u * (pb.z - pa.z)));
        }
        let speed = if duration > 0.0 { length / duration } else { 0.0 };
        out.push(Stride { start: a, end: b, duration, length, speed, clearance, height_change: pb.z - pa.z });
    }
    out
}
