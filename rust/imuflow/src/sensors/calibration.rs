//! Static calibration: gyroscope bias from a rest window, accelerometer bias and scale from a
//! multi-position routine, magnetometer hard and soft iron from an ellipsoid fit.

use crate::error::{Error, Result, check_magnitude};
use crate::rotation::quaternion::Vec3;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Gyroscope bias from a window at rest.
#[derive(Clone, Debug, PartialEq)]
pub struct GyroBias {
    /// Mean rate over the window, rad/s.
    pub bias: Vec3,
    /// Standard deviation per axis, rad/s (the white noise seen at the sampling rate).
    pub std: Vec3,
    /// Largest departure of a short-window mean from the window mean, rad/s (the motion test).
    pub departure: f64,
    /// Samples used (finite rows).
    pub samples: usize,
}

fn finite_rows(x: &[Vec3], arg: &'static str) -> Result<Vec<Vec3>> {
    if let Some(k) = x.iter().position(|r| r.iter().any(|v| v.is_infinite())) {
        return Err(Error::NonFinite { arg, row: k });
    }
    // Beyond the physical range the means' squares overflow.
    check_magnitude(arg, x)?;
    Ok(x.iter().copied().filter(|r| r.iter().all(|v| v.is_finite())).collect())
}

/// Largest |moving mean of `w` samples − overall mean| over rows and axes, with its row.
fn departure(x: &[Vec3], w: usize, f: impl Fn(&Vec3) -> Vec3) -> (f64, usize) {
    let n = x.len();
    let mean: Vec3 = std::array::from_fn(|j| x.iter().map(|r| f(r)[j]).sum::<f64>() / n as f64);
    let mut s = [0.0; 3];
    let (mut worst, mut at) = (0.0f64, 0);
    for k in 0..n {
        let v = f(&x[k]);
        for j in 0..3 {
            s[j] += v[j];
        }
        if k >= w {
            let old = f(&x[k - w]);
            for j in 0..3 {
                s[j] -= old[j];
            }
        }
        if k + 1 >= w {
            for j in 0..3 {
                let d = (s[j] / w as f64 - mean[j]).abs();
                if d > worst {
                    (worst, at) = (d, k + 1 - w);
                }
            }
        }
    }
    (worst, at)
}

/// The gyroscope bias of a window at rest (NaN rows are left out). The window is refused when a
/// `window`-sample mean of `gyr` departs from the window mean by more than `threshold` rad/s, or,
/// when `acc` is given, a `window`-sample mean of its norm departs by more than `acc_threshold`
/// m/s²: that is motion, not bias.
pub fn gyro_bias(
    gyr: &[Vec3],
    acc: Option<&[Vec3]>,
    window: usize,
    threshold: f64,
    acc_threshold: f64,
) -> Result<GyroBias> {
    if let Some(a) = acc
        && a.len() != gyr.len()
    {
        return Err(Error::Length { args: ("gyr", "acc"), got: (gyr.len(), a.len()) });
    }
    let g = finite_rows(gyr, "gyr")?;
    let w = window.max(1);
    if g.len() < 2 * w {
        return Err(Error::Value {
            arg: "gyr",
            msg: format!(
                "expected at least {} finite samples (twice the motion window), got {}.",
                2 * w,
                g.len()
            ),
        });
    }
    let n = g.len() as f64;
    let bias: Vec3 = std::array::from_fn(|j| g.iter().map(|r| r[j]).sum::<f64>() / n);
    let std: Vec3 =
        std::array::from_fn(|j| (g.iter().map(|r| (r[j] - bias[j]).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    let (dep, row) = departure(&g, w, |r| *r);
    if dep > threshold {
        return Err(Error::Value {
            arg: "gyr",
            msg: format!(
                "the window is not at rest: the {w}-sample mean near finite row {row} departs from the window mean by \
                 {dep:.3e} rad/s (threshold {threshold:.3e}); choose a rest period or raise `threshold`."
            ),
        });
    }
    if let Some(a) = acc {
        let a = finite_rows(a, "acc")?;
        if a.len() >= w {
            let (d, row) = departure(&a, w, |r| [Vector3::from(*r).norm(), 0.0, 0.0]);
            if d > acc_threshold {
                return Err(Error::Value {
                    arg: "acc",
                    msg: format!(
                        "the window is not at rest: the {w}-sample mean of |acc| near finite row {row} departs by \
                         {d:.3e} m/s² (threshold {acc_threshold:.3e})."
                    ),
                });
            }
        }
    }
    Ok(GyroBias { bias, std, departure: dep, samples: g.len() })
}

/// Accelerometer bias and scale from static positions.
#[derive(Clone, Debug, PartialEq)]
pub struct AccCalibration {
    /// Bias `b`, m/s².
    pub bias: Vec3,
    /// Scale-factor error `s` (fraction): the model is `a_meas = diag(1 + s)·a + b`.
    pub scale: Vec3,
    /// RMS of `|a| − g` over the positions after correction, m/s².
    pub rms: f64,
}

/// Fits `a_meas = diag(1 + s)·a + b` with `|a| = gravity` to the mean specific force of at
/// least six static positions (each axis up and down is the classic routine) by Gauss–Newton.
pub fn accelerometer(means: &[Vec3], gravity: f64) -> Result<AccCalibration> {
    if means.len() < 6 {
        return Err(Error::Value {
            arg: "positions",
            msg: format!(
                "expected at least 6 static positions (each axis up and down), got {}.",
                means.len()
            ),
        });
    }
    if !(gravity.is_finite() && gravity > 0.0) {
        return Err(Error::Value {
            arg: "gravity",
            msg: format!("expected a positive finite magnitude, got {gravity}."),
        });
    }
    if let Some(k) = means.iter().position(|r| !r.iter().all(|v| v.is_finite())) {
        return Err(Error::NonFinite { arg: "positions", row: k });
    }
    // The fit is scale-free: it runs in units of `gravity` (so 1e300 m/s² readings with a
    // matching gravity fit like 9.81), and the bias is scaled back.
    let means: Vec<Vec3> = means.iter().map(|r| r.map(|v| v / gravity)).collect();
    let (unit, gravity) = (gravity, 1.0);
    let mut p = SVector::<f64, 6>::zeros(); // b (3), s (3)
    for _ in 0..100 {
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = SVector::<f64, 6>::zeros();
        for a in &means {
            let u = Vector3::from_fn(|j, _| (a[j] - p[j]) / (1.0 + p[3 + j]));
            let nu = u.norm();
            let r = nu - gravity;
            let mut jac = SVector::<f64, 6>::zeros();
            for j in 0..3 {
                jac[j] = -u[j] / (nu * (1.0 + p[3 + j]));
                jac[3 + j] = -u[j] * u[j] / (nu * (1.0 + p[3 + j]));
            }
            jtj += jac * jac.transpose();
            jtr += jac * r;
        }
        let step = jtj.cholesky().map(|c| c.solve(&jtr)).ok_or_else(|| Error::Value {
            arg: "positions",
            msg: "the positions do not determine bias and scale: point each axis up and down.".into(),
        })?;
        p -= step;
        if step.norm() < 1e-13 * (1.0 + p.norm()) {
            break;
        }
    }
    let rms = (means
        .iter()
        .map(|a| {
            let u = Vector3::from_fn(|j, _| (a[j] - p[j]) / (1.0 + p[3 + j]));
            (u.norm() - gravity).powi(2)
        })
        .sum::<f64>()
        / means.len() as f64)
        .sqrt();
    if !(p.iter().all(|x| x.is_finite()) && rms.is_finite()) {
        return Err(Error::Value { arg: "positions", msg: "the fit did not converge.".into() });
    }
    let b = [p[0] * unit, p[1] * unit, p[2] * unit];
    Ok(AccCalibration { bias: b, scale: [p[3], p[4], p[5]], rms: rms * unit })
}

/// Magnetometer hard and soft iron from an ellipsoid fit.
#[derive(Clone, Debug, PartialEq)]
pub struct MagCalibration {
    /// Hard iron (ellipsoid centre) `h`, field unit.
    pub hard_iron: Vec3,
    /// Correction `W` (symmetric, positive definite, row-major): `m = W·(m_meas − h)` lies on a
    /// sphere of radius `radius`. For `m_meas = S·m + h` with symmetric `S`, `W = S⁻¹`.
    pub correction: [f64; 9],
    /// The sphere's radius, field unit.
    pub radius: f64,
    /// RMS of `|W·(m_meas − h)| − radius`, field unit.
    pub rms: f64,
}

/// Fits the quadric `xᵀAx + 2vᵀx = 1` to magnetometer samples by linear least squares (NaN rows
/// left out), then `h = −A⁻¹v` and `W = r·(A/k)^{1/2}` with `k = 1 + hᵀAh`. `radius = None`
/// keeps the volume: `r = det((A/k)^{1/2})^{−1/3}`. Needs samples spread over many directions.
pub fn magnetometer(mag: &[Vec3], radius: Option<f64>) -> Result<MagCalibration> {
    let m = finite_rows(mag, "mag")?;
    if m.len() < 9 {
        return Err(Error::Value {
            arg: "mag",
            msg: format!("expected at least 9 finite samples, got {}.", m.len()),
        });
    }
    // Centre and scale first so the normal equations are well conditioned.
    let n = m.len() as f64;
    let c0 = Vector3::from_fn(|j, _| m.iter().map(|r| r[j]).sum::<f64>() / n);
    let s0 = (m.iter().map(|r| (Vector3::from(*r) - c0).norm_squared()).sum::<f64>() / n).sqrt();
    if s0.is_nan() || s0 <= 0.0 {
        return Err(Error::Value { arg: "mag", msg: "all samples are equal.".into() });
    }
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    let mut atb = SVector::<f64, 9>::zeros();
    for r in &m {
        let x = (Vector3::from(*r) - c0) / s0;
        let d = SVector::<f64, 9>::from([
            x.x * x.x,
            x.y * x.y,
            x.z * x.z,
            2.0 * x.x * x.y,
            2.0 * x.x * x.z,
            2.0 * x.y * x.z,
            2.0 * x.x,
            2.0 * x.y,
            2.0 * x.z,
        ]);
        ata += d * d.transpose();
        atb += d;
    }
    let spread = || Error::Value {
        arg: "mag",
        msg: "the samples do not determine an ellipsoid: rotate the sensor through many directions.".into(),
    };
    let p = ata.cholesky().map(|c| c.solve(&atb)).ok_or_else(spread)?;
    let a = Matrix3::new(p[0], p[3], p[4], p[3], p[1], p[5], p[4], p[5], p[2]);
    let v = Vector3::new(p[6], p[7], p[8]);
    let ainv = a.try_inverse().ok_or_else(spread)?;
    let h = -(ainv * v);
    let k = 1.0 + (h.transpose() * a * h)[0];
    let eig = (a / k).symmetric_eigen();
    if k.is_nan() || k <= 0.0 || eig.eigenvalues.iter().any(|&l| l.is_nan() || l <= 0.0) {
        return Err(spread());
    }
    let sqrt = eig.eigenvectors
        * Matrix3::from_diagonal(&eig.eigenvalues.map(f64::sqrt))
        * eig.eigenvectors.transpose();
    // Back to the original units: x = (m − c0)/s0, so centre c0 + s0·h and W scales by 1/s0.
    let hard = c0 + h * s0;
    let unit_w = sqrt / s0;
    let r = radius.unwrap_or_else(|| unit_w.determinant().powf(-1.0 / 3.0));
    if !(r.is_finite() && r > 0.0) {
        return Err(Error::Value {
            arg: "radius",
            msg: format!("expected a positive field strength, got {r}."),
        });
    }
    let w = unit_w * r;
    // Relative to r inside the sum, so a field strength near 1e300 does not overflow squared.
    let rms = r
        * (m.iter().map(|x| ((unit_w * (Vector3::from(*x) - hard)).norm() - 1.0).powi(2)).sum::<f64>() / n)
            .sqrt();
    let wt = w.transpose(); // column-major storage: the transpose's slice is row-major.
    let mut correction = [0.0; 9];
    correction.copy_from_slice(wt.as_slice());
    Ok(MagCalibration { hard_iron: [hard.x, hard.y, hard.z], correction, radius: r, rms })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ellipsoid_fit_inverts_a_symmetric_distortion_and_gyro_bias_refuses_motion() {
        let s = Matrix3::new(1.2, 0.1, 0.0, 0.1, 0.9, 0.05, 0.0, 0.05, 1.1);
        let h = Vector3::new(3.0, -2.0, 5.0);
        let mut r = crate::simulate::rng::Rng::stream(1, 1);
        let m: Vec<Vec3> = (0..500)
            .map(|_| {
                let u = Vector3::from(r.normal3()).normalize() * 50.0;
                let v = s * u + h;
                [v.x, v.y, v.z]
            })
            .collect();
        let c = magnetometer(&m, Some(50.0)).unwrap();
        let w = Matrix3::from_row_slice(&c.correction);
        assert!((w - s.try_inverse().unwrap()).abs().max() < 1e-9);
        assert!((Vector3::from(c.hard_iron) - h).abs().max() < 1e-9);
        let still: Vec<Vec3> = (0..200).map(|_| [0.01, 0.0, 0.0]).collect();
        assert!((gyro_bias(&still, None, 10, 0.02, 0.2).unwrap().bias[0] - 0.01).abs() < 1e-15);
        let turning: Vec<Vec3> = (0..200).map(|k| [if k > 100 { 0.5 } else { 0.0 }, 0.0, 0.0]).collect();
        assert!(gyro_bias(&turning, None, 10, 0.02, 0.2).is_err());
    }

    #[test]
    fn six_position_routine_recovers_bias_and_scale() {
        let (b, s, g) = ([0.1, -0.2, 0.05], [0.01, -0.02, 0.005], 9.81);
        let mut means = vec![];
        for j in 0..3 {
            for sign in [1.0, -1.0] {
                let mut a = [0.0; 3];
                a[j] = sign * g;
                means.push(std::array::from_fn(|i| (1.0 + s[i]) * a[i] + b[i]));
            }
        }
        let c = accelerometer(&means, g).unwrap();
        for i in 0..3 {
            assert!((c.bias[i] - b[i]).abs() < 1e-10 && (c.scale[i] - s[i]).abs() < 1e-10);
        }
    }
}
