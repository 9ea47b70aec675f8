//! The rotation that best aligns two sets of vectors (Wahba's problem, SIAM Review 7(3), 1965),
//! and the nearest rotation to any 3×3 matrix.
//!
//! [`align_vectors`] minimises `½ Σ wᵢ |aᵢ − R bᵢ|²` over rotations `R` by the SVD of the
//! attitude profile matrix `B = Σ wᵢ aᵢ bᵢᵀ` with the determinant correction of the Kabsch
//! algorithm (Markley, J. Astronaut. Sci. 36(3), 1988), and gives the sensitivity matrix of
//! the estimate (Markley & Crassidis, *Fundamentals of Spacecraft Attitude Determination*,
//! §5.5): exactly what scipy's `Rotation.align_vectors` computes. One infinite weight (or a
//! single pair) aligns that pair exactly and the others as well as possible about it.
//! [`nearest_rotation`] is the same projection of one matrix (the orthogonal polar factor with
//! the sign of its smallest singular direction fixed), as scipy's `from_matrix` applies.

use super::matrix::{Mat3, quat_of};
use super::quaternion::{Quat, Vec3, direction, exp_rotvec, from_axis_angle_unit, rotate_vec, row};
use crate::error::{Error, Result};
use nalgebra::{Matrix3, Quaternion, Vector3};

/// The result of [`align_vectors`].
#[derive(Clone, Debug, PartialEq)]
pub struct Alignment {
    /// The unit quaternion `q` (w ≥ 0) with `aᵢ ≈ q ⊗ bᵢ ⊗ q*`.
    pub quat: Quat,
    /// `√(Σ wᵢ |aᵢ − R bᵢ|²)`, infinitely weighted pairs counted as 0.
    pub rssd: f64,
    /// The sensitivity matrix (row-major; NaN when a weight is infinite or for one pair): the
    /// covariance of the rotation-vector error, up to the measurements' variance, when the
    /// weights are inverse variances.
    pub sensitivity: Mat3,
}

fn mat(m: &Matrix3<f64>) -> Mat3 {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[3 * r + c] = m[(r, c)];
        }
    }
    out
}

/// The rotation (row-major) nearest in the Frobenius norm to `m`: `U·diag(1, 1, det(UVᵀ))·Vᵀ`
/// of its SVD `m = U·S·Vᵀ`. `None` for a zero or non-finite matrix.
pub fn nearest_rotation(m: &Mat3) -> Option<Mat3> {
    if !m.iter().all(|x| x.is_finite()) {
        return None;
    }
    let scale = m.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if scale == 0.0 {
        return None;
    }
    // Scaled to unit size first: the projection does not depend on the scale.
    let b = Matrix3::from_row_slice(m) / scale;
    Some(mat(&kabsch(&b).0))
}

/// `(U·diag(1, 1, d)·Vᵀ, s with the sign of its smallest value flipped when d = −1)`, with
/// `d = det(U)·det(V)`, formed as `u₁v₁ᵀ + u₂v₂ᵀ + (u₁×u₂)(v₁×v₂)ᵀ` (`d·u₃ = u₁×u₂` for an
/// orthonormal `U`), so the third singular vectors, poorly defined when `B` is nearly of rank
/// two (two vectors, or coplanar ones), are not used.
///
/// The SVD is nalgebra's general one (Golub–Kahan) on a dynamically sized copy: for `Matrix3`
/// nalgebra switches to an eigen-decomposition of `BᵀB`, which squares the condition number
/// (1.8e-7 rad lost on an exact two-vector problem with s₁/s₀ ≈ 1e-5, where scipy's LAPACK
/// SVD gives 5e-13) and whose ordering has failed (dimforge/nalgebra#1215).
fn kabsch(b: &Matrix3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    // Entries 1e-30 times the largest change no digit of the rotation, but nalgebra's SVD can
    // lose 0.03 rad on them (an entry of 1e-136 beside ones); `polish` then sees them all.
    let big = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let flushed = b.map(|x| if x.abs() < 1e-30 * big { 0.0 } else { x });
    let svd = nalgebra::DMatrix::from_column_slice(3, 3, flushed.as_slice()).svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return (Matrix3::identity(), Vector3::zeros());
    };
    let (u, vt) = (Matrix3::from_column_slice(u.as_slice()), Matrix3::from_column_slice(vt.as_slice()));
    let mut s = Vector3::from_column_slice(svd.singular_values.as_slice());
    // The two largest singular values' vectors, in whatever order they come.
    let mut k = [0, 1, 2];
    k.sort_by(|&i, &j| s[j].total_cmp(&s[i]));
    let (u1, u2) = (u.column(k[0]).into_owned(), u.column(k[1]).into_owned());
    let (v1, v2) = (vt.row(k[0]).transpose(), vt.row(k[1]).transpose());
    let r = u1 * v1.transpose() + u2 * v2.transpose() + u1.cross(&u2) * v1.cross(&v2).transpose();
    if u.determinant() * vt.determinant() < 0.0 {
        s[k[2]] = -s[k[2]];
    }
    (polish(&r, b), s)
}

/// Newton steps of `max tr(Rᵀ B)` over `R = R₀ exp([δ]×)`: the SVD's vectors can be off by
/// 1e-7 rad when `B` is close to rank two (nalgebra's Golub–Kahan; LAPACK gives 1e-16 there),
/// and each step squares that error. With the gradient `gᵢ = tr([eᵢ]×ᵀ S)` and Hessian
/// `Hᵢⱼ = ½ tr(([eᵢ]×[eⱼ]× + [eⱼ]×[eᵢ]×)ᵀ S)` of `S = Rᵀ B`, `δ = −H⁻¹ g`. A step that is
/// not small (a maximum not unique, as for collinear vectors) is not taken.
fn polish(r0: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    let e: [Matrix3<f64>; 3] = [Vector3::x(), Vector3::y(), Vector3::z()].map(|v| v.cross_matrix());
    let mut r = *r0;
    for _ in 0..4 {
        let s = r.transpose() * b;
        let g = Vector3::from_fn(|i, _| (e[i].transpose() * s).trace());
        let h = Matrix3::from_fn(|i, j| 0.5 * ((e[i] * e[j] + e[j] * e[i]).transpose() * s).trace());
        match h.lu().solve(&-g) {
            Some(d) if d.iter().all(|x| x.is_finite()) && d.norm() < 0.1 => {
                r *= nalgebra::Rotation3::new(d).into_inner();
                if d.norm() < 1e-12 {
                    break;
                }
            }
            _ => break,
        }
    }
    r
}

/// The rotation that best maps the vectors `b` onto the vectors `a` (see the module docs),
/// with optional non-negative `weights` (one of them may be infinite).
///
/// ```
/// use imuflow::rotation::align::align_vectors;
/// // b rotated by 90° about z gives a.
/// let a = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]];
/// let b = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let r = align_vectors(&a, &b, None).unwrap();
/// let h = std::f64::consts::FRAC_1_SQRT_2;
/// assert!((r.quat[0] - h).abs() < 1e-12 && (r.quat[3] - h).abs() < 1e-12 && r.rssd < 1e-12);
/// ```
pub fn align_vectors(a: &[Vec3], b: &[Vec3], weights: Option<&[f64]>) -> Result<Alignment> {
    let n = a.len();
    if b.len() != n {
        return Err(Error::Length { args: ("a", "b"), got: (n, b.len()) });
    }
    if n == 0 {
        return Err(Error::Value { arg: "a", msg: "expected at least one vector, got none.".into() });
    }
    for (name, v) in [("a", a), ("b", b)] {
        if let Some(row) = v.iter().position(|r| !r.iter().all(|x| x.is_finite())) {
            return Err(if v[row].iter().any(|x| x.is_nan()) {
                Error::Value { arg: name, msg: format!("expected finite vectors, got NaN in row {row}.") }
            } else {
                Error::NonFinite { arg: name, row }
            });
        }
    }
    let ones = vec![1.0; n];
    let w = match weights {
        Some(w) if w.len() != n => return Err(Error::Length { args: ("a", "weights"), got: (n, w.len()) }),
        Some(w) => w,
        None => &ones,
    };
    if let Some(row) = w.iter().position(|x| x.is_nan() || *x < 0.0) {
        return Err(Error::Value {
            arg: "weights",
            msg: format!("expected non-negative weights, got {} in row {row}.", w[row]),
        });
    }
    let inf: Vec<usize> = (0..n).filter(|&i| w[i].is_infinite()).collect();
    if inf.len() > 1 {
        return Err(Error::Value {
            arg: "weights",
            msg: format!("expected at most one infinite weight, got {}.", inf.len()),
        });
    }
    if n == 1 || !inf.is_empty() {
        return Ok(align_primary(a, b, w, inf.first().copied().unwrap_or(0)));
    }
    // Scaled so that B's entries neither overflow nor underflow (the rotation does not depend
    // on a common scale of the weights or of either set of vectors; rssd is scaled back).
    let sa = max_abs(a.as_flattened());
    let sb = max_abs(b.as_flattened());
    let sw = max_abs(w);
    if sa == 0.0 || sb == 0.0 || sw == 0.0 {
        return Err(Error::Value {
            arg: if sw == 0.0 {
                "weights"
            } else if sa == 0.0 {
                "a"
            } else {
                "b"
            },
            msg: "expected at least one non-zero vector pair with positive weight.".into(),
        });
    }
    let mut bm = Matrix3::zeros();
    for i in 0..n {
        let (ai, bi) = (Vector3::from(a[i]) / sa, Vector3::from(b[i]) / sb);
        bm += ai * bi.transpose() * (w[i] / sw);
    }
    let (c, s) = kabsch(&bm);
    // Σ wᵢ|aᵢ − R bᵢ|² summed term by term, in units of the larger scale: the expansion
    // Σ wᵢ(|aᵢ|² + |bᵢ|²) − 2Σs cancels near an exact fit, and nalgebra's small singular
    // values can be 1e-4 relative off on a nearly rank-2 B.
    let m = sa.max(sb);
    let ssd: f64 = (0..n)
        .map(|i| {
            let e = Vector3::from(a[i]) / m - c * (Vector3::from(b[i]) / m);
            (w[i] / sw) * e.norm_squared()
        })
        .sum();
    let rssd = m * sw.sqrt() * ssd.sqrt();
    let zeta = (s[0] + s[1]) * (s[1] + s[2]) * (s[2] + s[0]);
    let kappa = s[0] * s[1] + s[1] * s[2] + s[2] * s[0];
    // scipy's mean(w)/ζ·(κI + BBᵀ) in the original units: B = sw·sa·sb·B̂, ζ and κ scale alike.
    let mean_w = w.iter().sum::<f64>() / n as f64;
    let unit = sw * sa * sb;
    let sens = (Matrix3::identity() * kappa + bm * bm.transpose()) * (mean_w / (zeta * unit));
    let sensitivity = if sens.iter().all(|x| x.is_finite()) { mat(&sens) } else { [f64::INFINITY; 9] };
    Ok(Alignment { quat: quat_of(&mat(&c)), rssd, sensitivity })
}

fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// Pair `k` aligned exactly (shortest arc), then the rotation about `a_k` that best aligns the
/// others (scipy's `_align_vectors_fixed`).
fn align_primary(a: &[Vec3], b: &[Vec3], w: &[f64], k: usize) -> Alignment {
    let n = a.len();
    let (Some((ap, _)), Some((bp, _))) = (direction(&Vector3::from(a[k])), direction(&Vector3::from(b[k])))
    else {
        let nan = [f64::NAN; 4];
        return Alignment { quat: nan, rssd: f64::NAN, sensitivity: [f64::NAN; 9] };
    };
    let q_pri = shortest_arc(&bp, &ap);
    // The angle about a_k from weighted sums of the secondary pairs (common scales cancel in
    // the atan2, so vectors and weights are scaled to avoid overflow).
    let others = || (0..n).filter(move |&i| i != k);
    let (sa, sb) = (max_abs(a.as_flattened()), max_abs(b.as_flattened()));
    let sw = others().map(|i| w[i]).fold(0.0, f64::max);
    let (mut sin_sum, mut cos_sum) = (0.0, 0.0);
    if sw > 0.0 {
        for i in others() {
            let (ai, bi) = (Vector3::from(a[i]) / sa, Vector3::from(b[i]) / sb);
            let wi = w[i] / sw;
            let c = rotate_vec(&q_pri, &bi);
            sin_sum += wi * c.cross(&ai).dot(&ap);
            cos_sum += wi * (c.dot(&ai) - c.dot(&ap) * ai.dot(&ap));
        }
    }
    let phi = if sin_sum == 0.0 && cos_sum == 0.0 { 0.0 } else { sin_sum.atan2(cos_sum) };
    let q = from_axis_angle_unit(&ap, phi) * q_pri;
    let mut ssd = 0.0;
    for i in 0..n {
        // The infinitely weighted pair aligns exactly: it counts 0 (a single pair counts).
        if w[i].is_infinite() || (i == k && n > 1) {
            continue;
        }
        let e = Vector3::from(a[i]) - rotate_vec(&q, &Vector3::from(b[i]));
        ssd += w[i] * e.norm_squared();
    }
    let u = if q.w < 0.0 { -q } else { q };
    Alignment { quat: row(&u), rssd: ssd.sqrt(), sensitivity: [f64::NAN; 9] }
}

/// The smallest rotation taking the unit vector `from` to the unit vector `to`; for opposite
/// vectors, a half turn about an axis perpendicular to `from`.
fn shortest_arc(from: &Vector3<f64>, to: &Vector3<f64>) -> Quaternion<f64> {
    let cross = from.cross(to);
    let angle = cross.norm().atan2(from.dot(to));
    if angle < 1e-3 {
        // sin θ ≈ θ: the cross product is the rotation vector to O(θ³), refined by the series.
        let t2 = angle * angle;
        return exp_rotvec(&(cross * (1.0 + t2 / 6.0 + 7.0 * t2 * t2 / 360.0)));
    }
    if angle > std::f64::consts::PI - 1e-3 {
        // Flip by π about an axis perpendicular to `from`, then the small rest.
        let i = (0..3).min_by(|&x, &y| from[x].abs().total_cmp(&from[y].abs())).unwrap_or(0);
        let perp = direction(&from.cross(&Vector3::ith(i, 1.0))).map_or(Vector3::x(), |(d, _)| d);
        let flip = from_axis_angle_unit(&perp, std::f64::consts::PI);
        return shortest_arc(&rotate_vec(&flip, from), to) * flip;
    }
    from_axis_angle_unit(&(cross / cross.norm()), angle)
}

/// Whether each pair of rotations is within `atol` rad (`q ≡ −q`) — scipy's
/// `Rotation.approx_equal`. NaN rows compare unequal.
pub fn approx_equal(p: &[Quat], q: &[Quat], atol: f64) -> Result<Vec<bool>> {
    if atol.is_nan() || atol < 0.0 {
        return Err(Error::Value {
            arg: "atol",
            msg: format!("expected a non-negative angle (rad), got {atol}."),
        });
    }
    let angles = super::quaternion::angle_between(p, q)?;
    Ok(angles.iter().map(|a| *a <= atol).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::matrix::rz_one;
    use crate::rotation::quaternion::quat;

    #[test]
    fn nearest_rotation_of_a_scaled_rotation_is_the_rotation() {
        use crate::rotation::matrix::from_matrix;
        let r = rz_one(std::f64::consts::FRAC_PI_2);
        let half = r.map(|x| 0.5 * x);
        let q = from_matrix(&[half], f64::INFINITY).unwrap()[0];
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - h).abs() < 1e-15 && (q[3] - h).abs() < 1e-15, "{q:?}");
        assert!(from_matrix(&[[0.0; 9]], f64::INFINITY).is_err());
        assert!(from_matrix(&[half], 0.1).is_err());
    }

    #[test]
    fn aligns_noise_free_vectors_exactly() {
        let q = [0.9, 0.1, -0.3, 0.2];
        let n = quat(&q).norm();
        let q = q.map(|x| x / n);
        let b = [[1.0, 2.0, 3.0], [-1.0, 0.5, 0.0], [0.0, 0.0, 2.0]];
        let a: Vec<Vec3> = b.iter().map(|v| rotate_vec(&quat(&q), &Vector3::from(*v)).into()).collect();
        let r = align_vectors(&a, &b, None).unwrap();
        let d: f64 = (0..4).map(|k| r.quat[k] * q[k]).sum();
        assert!((d.abs() - 1.0).abs() < 1e-12 && r.rssd < 1e-7, "{r:?}");
        // One pair, and an infinite weight.
        let one = align_vectors(&a[..1], &b[..1], None).unwrap();
        let got = rotate_vec(&quat(&one.quat), &Vector3::from(b[0]));
        assert!((got - Vector3::from(a[0])).norm() < 1e-12);
        let w = [1.0, f64::INFINITY, 1.0];
        let r = align_vectors(&a, &b, Some(&w)).unwrap();
        let d: f64 = (0..4).map(|k| r.quat[k] * q[k]).sum();
        assert!((d.abs() - 1.0).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn two_vectors_of_very_different_lengths_align_to_rounding() {
        // B of rank two with s₁/s₀ ≈ 1e-5 (hypothesis found it): 1.8e-7 rad off with nalgebra's
        // 3×3 SVD (an eigen-decomposition of BᵀB), 3e-12 with the general one.
        let q = [0.9, 0.1, -0.3, 0.2];
        let n = quat(&q).norm();
        let q = q.map(|x| x / n);
        let b = [[1.0, 1.0, 8.0], [0.0, 0.125, 0.0]];
        let a: Vec<Vec3> = b.iter().map(|v| rotate_vec(&quat(&q), &Vector3::from(*v)).into()).collect();
        for w in [[1.0, 1.0], [0.38, 1.77], [2.0, 0.1]] {
            let r = align_vectors(&a, &b, Some(&w)).unwrap();
            let angle = crate::rotation::quaternion::rotation_angle(&(quat(&q).conjugate() * quat(&r.quat)));
            assert!(angle < 1e-11, "{angle:e} {r:?}");
        }
    }

    #[test]
    fn opposite_primary_vectors() {
        let a = [[-1.0, 0.0, 0.0]];
        let b = [[1.0, 0.0, 0.0]];
        let r = align_vectors(&a, &b, None).unwrap();
        let got = rotate_vec(&quat(&r.quat), &Vector3::from(b[0]));
        assert!((got - Vector3::from(a[0])).norm() < 1e-12, "{r:?}");
    }
}
