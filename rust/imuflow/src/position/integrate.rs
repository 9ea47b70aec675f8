//! Trapezoidal strapdown integration, the seed's dead-reckoning baseline (§V.3):
//! `v_{k+1} = v_k + δt_k (a_k + a_{k+1})/2`, `p_{k+1} = p_k + δt_k (v_k + v_{k+1})/2`.
//!
//! It is kept as the reference every drift-controlled estimate is compared with: without
//! zero-velocity information its position error grows with the square of time.

use super::fill_missing;
use crate::error::{Result, check_magnitude};
use crate::rotation::quaternion::Vec3;
use nalgebra::Vector3;

/// Velocity and position by the trapezoidal rule from `acc` (m/s², one row per time `t`, s),
/// starting at `v0` and `p0`. NaN rows are missing samples: the acceleration is interpolated
/// linearly in time across them (held before the first and after the last finite row).
pub fn integrate(acc: &[Vec3], t: &[f64], v0: Vec3, p0: Vec3) -> Result<(Vec<Vec3>, Vec<Vec3>)> {
    // Below the physical range no sum overflows (spacings are at most `MAX_INTERVAL`).
    check_magnitude("acc", acc)?;
    check_magnitude("v0", &[v0])?;
    check_magnitude("p0", &[p0])?;
    let (a, _) = fill_missing(acc, t, "acc")?;
    let n = a.len();
    let (mut vel, mut pos) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut v, mut p) = (Vector3::from(v0), Vector3::from(p0));
    for k in 0..n {
        if k > 0 {
            let dt = t[k] - t[k - 1];
            let vn = v + (a[k - 1] + a[k]) * (0.5 * dt);
            p += (v + vn) * (0.5 * dt);
            v = vn;
        }
        vel.push([v.x, v.y, v.z]);
        pos.push([p.x, p.y, p.z]);
    }
    Ok((vel, pos))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_acceleration_is_exact_in_velocity() {
        let t: Vec<f64> = (0..11).map(|k| k as f64 * 0.1).collect();
        let acc = vec![[1.0, 0.0, 0.0]; 11];
        let (v, p) = integrate(&acc, &t, [0.0; 3], [0.0; 3]).unwrap();
        assert!((v[10][0] - 1.0).abs() < 1e-12);
        assert!((p[10][0] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn values_beyond_the_physical_range_are_refused() {
        let t: Vec<f64> = (0..100).map(|k| k as f64).collect();
        let acc = vec![[1.7e308, 0.0, 0.0]; 100];
        let e = integrate(&acc, &t, [0.0; 3], [0.0; 3]).unwrap_err();
        assert!(e.to_string().contains("acc"), "{e}");
        let ok = vec![[1.0, 0.0, 0.0]; 100];
        assert!(integrate(&ok, &t, [1.7e308, 0.0, 0.0], [0.0; 3]).unwrap_err().to_string().contains("v0"));
    }
}
