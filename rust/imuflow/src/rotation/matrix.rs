//! Rotation matrices (seed eqs. 3–9): the 2D rotation `R(θ)` (eqs. 3–5), the elementary
//! `Rx(φ)`, `Ry(θ)`, `Rz(ψ)` exactly as eqs. 6–8, and matrix ⇄ quaternion conversion.
//! `R_GS = Rz(ψ)·Ry(θ)·Rx(φ)` (eq. 9) is the intrinsic `"ZYX"` sequence of [`super::euler`].
//!
//! Matrices are rows of 9 values in row-major order (`m[3 * r + c]`), matching NumPy `(N, 3, 3)`.

use super::quaternion::{Quat, quat, tame, unit};
use crate::batch::{Input, map_rows, never_invalid};
use crate::error::{Error, Result};

/// A 3×3 matrix, row-major.
pub type Mat3 = [f64; 9];

/// `Rx(φ)` (seed eq. 6).
#[inline]
pub fn rx_one(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c]
}

/// `Ry(θ)` (seed eq. 7).
#[inline]
pub fn ry_one(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c]
}

/// `Rz(ψ)` (seed eq. 8).
#[inline]
pub fn rz_one(a: f64) -> Mat3 {
    let (s, c) = a.sin_cos();
    [c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0]
}

fn elementary(a: &[f64], f: fn(f64) -> Mat3) -> Result<Vec<Mat3>> {
    map_rows(&[Input::scalars("angle", a)], |i| f(a[i]), never_invalid)
}

/// `Rx` of each angle (rad).
pub fn rx(a: &[f64]) -> Result<Vec<Mat3>> {
    elementary(a, rx_one)
}

/// `Ry` of each angle (rad).
pub fn ry(a: &[f64]) -> Result<Vec<Mat3>> {
    elementary(a, ry_one)
}

/// `Rz` of each angle (rad).
pub fn rz(a: &[f64]) -> Result<Vec<Mat3>> {
    elementary(a, rz_one)
}

/// The 2D rotation `R(θ)` of seed eq. 5, row-major 2×2.
pub fn rot2d(a: &[f64]) -> Result<Vec<[f64; 4]>> {
    map_rows(
        &[Input::scalars("angle", a)],
        |i| {
            let (s, c) = a[i].sin_cos();
            [c, -s, s, c]
        },
        never_invalid,
    )
}

/// The rotation matrix of a unit quaternion (columns are the sensor axes in the global frame).
#[inline]
pub fn matrix_of(q: &Quat) -> Mat3 {
    matrix_scaled(q, 2.0)
}

/// The rotation matrix of `q / |q|` with one division instead of a normalisation; a zero
/// quaternion gives non-finite entries.
#[inline]
fn matrix_of_any(q: &Quat) -> Mat3 {
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if !(n2 > 1e-290 && n2 < 1e290) {
        // |q|² over- or underflows: rescale first (rare).
        let t = tame(q);
        return matrix_scaled(&t, 2.0 / (t[0] * t[0] + t[1] * t[1] + t[2] * t[2] + t[3] * t[3]));
    }
    matrix_scaled(q, 2.0 / n2)
}

/// `I + s·(w[u]× + [u]×²)` written out, with `s = 2/|q|²`.
#[inline]
fn matrix_scaled(q: &Quat, s: f64) -> Mat3 {
    let [w, x, y, z] = *q;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    [
        1.0 - s * (yy + zz),
        s * (xy - wz),
        s * (xz + wy),
        s * (xy + wz),
        1.0 - s * (xx + zz),
        s * (yz - wx),
        s * (xz - wy),
        s * (yz + wx),
        1.0 - s * (xx + yy),
    ]
}

/// The unit quaternion (w ≥ 0) of a rotation matrix by Shepperd's method (J. Guid. Control 1(3),
/// 1978): pivot on the largest of the trace and the diagonal, so no square root of a small
/// number is taken, for any angle.
#[inline]
pub fn quat_of(m: &Mat3) -> Quat {
    let (m00, m11, m22) = (m[0], m[4], m[8]);
    let tr = m00 + m11 + m22;
    let q = if tr >= m00 && tr >= m11 && tr >= m22 {
        let s = 2.0 * (1.0 + tr).sqrt();
        [0.25 * s, (m[7] - m[5]) / s, (m[2] - m[6]) / s, (m[3] - m[1]) / s]
    } else if m00 >= m11 && m00 >= m22 {
        let s = 2.0 * (1.0 + m00 - m11 - m22).sqrt();
        [(m[7] - m[5]) / s, 0.25 * s, (m[1] + m[3]) / s, (m[2] + m[6]) / s]
    } else if m11 >= m22 {
        let s = 2.0 * (1.0 + m11 - m00 - m22).sqrt();
        [(m[2] - m[6]) / s, (m[1] + m[3]) / s, 0.25 * s, (m[5] + m[7]) / s]
    } else {
        let s = 2.0 * (1.0 + m22 - m00 - m11).sqrt();
        [(m[3] - m[1]) / s, (m[2] + m[6]) / s, (m[5] + m[7]) / s, 0.25 * s]
    };
    let u = unit(&quat(&q));
    let s = if u.w < 0.0 { -1.0 } else { 1.0 };
    [s * u.w, s * u.i, s * u.j, s * u.k]
}

/// The largest deviation of `MᵀM` from `I`, and of `det M` from 1.
pub fn orthonormality_error(m: &Mat3) -> f64 {
    let mut worst: f64 = 0.0;
    for a in 0..3 {
        for b in 0..3 {
            let dot: f64 = (0..3).map(|r| m[3 * r + a] * m[3 * r + b]).sum();
            worst = worst.max((dot - if a == b { 1.0 } else { 0.0 }).abs());
        }
    }
    let det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
        + m[2] * (m[3] * m[7] - m[4] * m[6]);
    worst.max((det - 1.0).abs())
}

/// Quaternions to rotation matrices (inputs are normalised; zero norm is an error).
pub fn to_matrix(q: &[Quat]) -> Result<Vec<Mat3>> {
    if crate::simd::level() > crate::simd::Level::Scalar
        && let Some(done) = to_matrix_rows(q)
    {
        return Ok(done);
    }
    map_rows(&[Input::new("q", q)], |i| matrix_of_any(&q[i]), |row| Error::ZeroNorm { arg: "q", row })
}

/// [`matrix_of_any`] of every row, bit for bit, in one loop without a branch
/// ([`crate::batch::fill_rows`], vectorised across rows): rows whose `|q|²` is out of range or
/// not finite are redone afterwards as [`map_rows`] would (a NaN row gives a NaN row); an
/// infinite or zero row gives `None` (the caller then takes the reference path, which reports it).
fn to_matrix_rows(q: &[Quat]) -> Option<Vec<Mat3>> {
    let in_range = |q: &Quat| {
        let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
        (n2, n2 > 1e-290 && n2 < 1e290)
    };
    let (mut out, rare) = crate::batch::fill_rows(q.len(), |i| {
        let (n2, fast) = in_range(&q[i]);
        (matrix_scaled(&q[i], 2.0 / n2), u64::from(!fast))
    });
    if rare != 0 {
        for (o, q) in out.iter_mut().zip(q) {
            if in_range(q).1 {
                continue;
            }
            if q.iter().any(|x| x.is_infinite()) {
                return None;
            }
            if q.iter().any(|x| x.is_nan()) {
                *o = [f64::NAN; 9];
                continue;
            }
            *o = matrix_of_any(q);
            if !o.iter().all(|x| x.is_finite()) {
                return None;
            }
        }
    }
    Some(out)
}

/// Rotation matrices to unit quaternions (w ≥ 0). A matrix whose [`orthonormality_error`]
/// exceeds `atol` is an error, so a scaled, sheared or reflecting matrix is never silently
/// turned into some rotation; one within `atol` (beyond rounding) is first projected onto its
/// nearest rotation ([`super::align::nearest_rotation`], as scipy does), so `atol = ∞`
/// orthogonalises any non-zero matrix.
///
/// ```
/// use imuflow::rotation::{from_matrix, matrix::rz_one};
/// let q = from_matrix(&[rz_one(std::f64::consts::PI)], 1e-9).unwrap();
/// assert!((q[0][3] - 1.0).abs() < 1e-15); // 180° about z
/// assert!(from_matrix(&[[2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]], 1e-9).is_err());
/// ```
pub fn from_matrix(m: &[Mat3], atol: f64) -> Result<Vec<Quat>> {
    if atol.is_nan() || atol < 0.0 {
        return Err(Error::Value {
            arg: "atol",
            msg: format!("expected a non-negative tolerance (or infinity to skip the check), got {atol}."),
        });
    }
    if crate::simd::level() > crate::simd::Level::Scalar
        && let Some(done) = from_matrix_rows(m, atol)
    {
        return Ok(done);
    }
    map_rows(
        &[Input::new("matrix", m)],
        |i| quat_of_checked(&m[i], atol),
        |row| Error::NotOrthonormal { arg: "matrix", row, deviation: orthonormality_error(&m[row]) },
    )
}

/// [`quat_of`] of a rotation to rounding, of its nearest rotation within `atol`, else NaN.
#[inline]
fn quat_of_checked(m: &Mat3, atol: f64) -> Quat {
    let e = orthonormality_error(m);
    if e <= 1e-12 {
        quat_of(m)
    } else if e <= atol {
        // Within the tolerance but not a rotation to rounding: its nearest rotation
        // (Shepperd's method on the matrix as given would return some other rotation).
        super::align::nearest_rotation(m).map_or([f64::NAN; 4], |r| quat_of(&r))
    } else {
        [f64::NAN; 4]
    }
}

/// [`quat_of_checked`] of every row with [`shepperd_branch_free`], in one loop without a branch
/// ([`crate::batch::fill_rows`], vectorised across rows); rows that are not rotations to
/// rounding (or not finite) then take the per-row code, and an infinite row or one beyond `atol`
/// gives `None` (the caller then takes the reference path, which reports it).
fn from_matrix_rows(m: &[Mat3], atol: f64) -> Option<Vec<Quat>> {
    let (mut out, rare) = crate::batch::fill_rows(m.len(), |i| {
        let (q, fast) = shepperd_branch_free(&m[i]);
        (q, u64::from(!fast))
    });
    if rare != 0 {
        for (o, m) in out.iter_mut().zip(m) {
            if shepperd_branch_free(m).1 {
                continue;
            }
            let q = quat_of_checked(m, atol);
            if q[0].is_nan() && m.iter().all(|x| x.is_finite()) || m.iter().any(|x| x.is_infinite()) {
                return None;
            }
            *o = if m.iter().any(|x| x.is_nan()) { [f64::NAN; 4] } else { q };
        }
    }
    Some(out)
}

/// [`quat_of`] with Shepperd's four cases as selects (the same order), normalised once (below;
/// within 1.5 ε of [`quat_of`] over 10⁶ random rotations), and whether the matrix is a rotation to
/// rounding: the sum of the seven deviations' magnitudes ≤ 1e-12
/// (it bounds [`orthonormality_error`]'s maximum, and a NaN fails it), so a row it passes is
/// one [`quat_of_checked`] takes Shepperd's path on too; the rare others take that code.
#[inline(always)]
fn shepperd_branch_free(m: &Mat3) -> (Quat, bool) {
    let det = m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6])
        + m[2] * (m[3] * m[7] - m[4] * m[6]);
    let mut deviation = (det - 1.0).abs();
    for a in 0..3 {
        for c in a..3 {
            let dot = m[a] * m[c] + m[3 + a] * m[3 + c] + m[6 + a] * m[6 + c];
            deviation += (dot - if a == c { 1.0 } else { 0.0 }).abs();
        }
    }
    let tr = m[0] + m[4] + m[8];
    let c0 = (tr >= m[0]) & (tr >= m[4]) & (tr >= m[8]);
    let c1 = !c0 & (m[0] >= m[4]) & (m[0] >= m[8]);
    let c2 = !c0 & !c1 & (m[4] >= m[8]);
    let pick = |v: [f64; 4]| {
        if c0 {
            v[0]
        } else if c1 {
            v[1]
        } else if c2 {
            v[2]
        } else {
            v[3]
        }
    };
    // In case k, s·q has component k equal to s²/4 = the case's argument and the others equal
    // to their numerators: the unit quaternion is that vector over its norm, so one square root
    // and one division, not `s = 2√arg`, four divisions by `s` and four by the norm.
    let arg = [1.0 + tr, 1.0 + m[0] - m[4] - m[8], 1.0 + m[4] - m[0] - m[8], 1.0 + m[8] - m[0] - m[4]];
    let (a, b, c) = (m[7] - m[5], m[2] - m[6], m[3] - m[1]);
    let (d, e, f) = (m[1] + m[3], m[2] + m[6], m[5] + m[7]);
    let v =
        [pick([arg[0], a, b, c]), pick([a, arg[1], d, e]), pick([b, d, arg[2], f]), pick([c, e, f, arg[3]])];
    let norm = (v[1] * v[1] + v[2] * v[2] + v[3] * v[3] + v[0] * v[0]).sqrt();
    // w ≥ 0, as `quat_of` (which keeps a −0.0 too).
    let inv = if v[0] < 0.0 { -1.0 } else { 1.0 } / norm;
    (v.map(|x| x * inv), deviation <= 1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::quaternion::row;
    use proptest::prelude::*;

    fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
        let mut c = [0.0; 9];
        for r in 0..3 {
            for k in 0..3 {
                c[3 * r + k] = (0..3).map(|j| a[3 * r + j] * b[3 * j + k]).sum();
            }
        }
        c
    }

    #[test]
    fn seed_eq9_expanded_form() {
        // R_GS = Rz(ψ)·Ry(θ)·Rx(φ), compared with the expanded matrix of seed eq. 9.
        let (phi, theta, psi): (f64, f64, f64) = (0.3, -0.7, 1.9);
        let r = mul(&rz_one(psi), &mul(&ry_one(theta), &rx_one(phi)));
        let (sf, cf, st, ct, sp, cp) = (phi.sin(), phi.cos(), theta.sin(), theta.cos(), psi.sin(), psi.cos());
        let expected = [
            ct * cp,
            sf * st * cp - cf * sp,
            cf * st * cp + sf * sp,
            ct * sp,
            sf * st * sp + cf * cp,
            cf * st * sp - sf * cp,
            -st,
            sf * ct,
            cf * ct,
        ];
        for k in 0..9 {
            assert!((r[k] - expected[k]).abs() < 1e-15, "element {k}");
        }
    }

    #[test]
    fn block_path_matches_the_reference_rows() {
        let mut rng = crate::test_rng::Xorshift(0x2545_f491_4f6c_dd1du64);
        let mut next = move || rng.uniform();
        let mut m: Vec<Mat3> = (0..2001).map(|_| matrix_of_any(&[next(), next(), next(), next()])).collect();
        // Each of Shepperd's cases at its edges: the identity, half turns about each axis, ties.
        let edges = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]];
        for (k, q) in
            edges.iter().chain(&[[0.5, 0.5, 0.5, 0.5], [0.0, 0.5f64.sqrt(), 0.5f64.sqrt(), 0.0]]).enumerate()
        {
            m[k] = matrix_of(q);
        }
        m[9] = m[9].map(|x| x as f32 as f64); // a rotation to 1e-7: its nearest rotation
        m[10][3] = f64::NAN; // missing: a NaN row
        let want = from_matrix(&m, 1e-6).unwrap();
        let reference: Vec<Quat> = m.iter().map(|m| quat_of_checked(m, 1e-6)).collect();
        let mut runs = crate::simd::on_each_level(|| from_matrix_rows(&m, 1e-6).unwrap());
        runs.push(want);
        for got in runs {
            for (r, (g, w)) in got.iter().zip(&reference).enumerate() {
                if r == 10 {
                    assert!(g.iter().chain(w).all(|x| x.is_nan()));
                    continue;
                }
                assert!((0..4).all(|k| (g[k] - w[k]).abs() <= 4.0 * f64::EPSILON), "row {r}: {g:?} vs {w:?}");
            }
        }
        // Beyond the tolerance, or infinite: the block path gives up and the reference reports it.
        m[20][0] += 1e-3;
        assert!(from_matrix_rows(&m, 1e-6).is_none());
        assert!(matches!(from_matrix(&m, 1e-6), Err(Error::NotOrthonormal { row: 20, .. })));
        m[20] = m[21];
        m[30][8] = f64::INFINITY;
        assert!(matches!(from_matrix(&m, 1e-6), Err(Error::NonFinite { row: 30, .. })));
    }

    #[test]
    fn to_matrix_rows_match_the_reference_bit_for_bit() {
        let mut rng = crate::test_rng::Xorshift(0x9e37_79b9_7f4a_7c15u64);
        let mut next = move || rng.uniform() - 0.5;
        let mut q: Vec<Quat> = (0..1001).map(|_| [next(), next(), next(), next()]).collect();
        // Norms that over- or underflow when squared (rescaled), and a NaN row.
        q[3] = [1e-200, 2e-200, 0.0, -3e-200];
        q[4] = [1e200, 0.0, -1e200, 5e199];
        q[5] = [5e-324, 0.0, 0.0, 0.0];
        q[6][2] = f64::NAN;
        let reference =
            map_rows(&[Input::new("q", &q)], |i| matrix_of_any(&q[i]), |_| unreachable!()).unwrap();
        let mut runs = crate::simd::on_each_level(|| to_matrix_rows(&q).unwrap());
        runs.push(to_matrix(&q).unwrap());
        for got in runs {
            for (r, (g, w)) in got.iter().zip(&reference).enumerate() {
                assert_eq!(g.map(f64::to_bits), w.map(f64::to_bits), "row {r}");
            }
        }
        // A zero or infinite row: the block path gives up and the reference reports it.
        q[7] = [0.0; 4];
        assert!(to_matrix_rows(&q).is_none());
        assert_eq!(to_matrix(&q).unwrap_err(), Error::ZeroNorm { arg: "q", row: 7 });
        q[7] = q[8];
        q[2][1] = f64::INFINITY;
        assert!(to_matrix_rows(&q).is_none());
        assert!(matches!(to_matrix(&q), Err(Error::NonFinite { arg: "q", row: 2 })));
    }

    #[test]
    fn non_rotation_is_an_error() {
        let scaled = [2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(matches!(from_matrix(&[scaled], 1e-6), Err(Error::NotOrthonormal { row: 0, .. })));
        let reflect = [-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(matches!(from_matrix(&[reflect], 1e-6), Err(Error::NotOrthonormal { .. })));
    }

    proptest! {
        #[test]
        fn matrix_round_trip(q in prop::array::uniform4(-1.0f64..1.0).prop_filter("nz", |q| quat(q).norm() > 1e-3)) {
            let u = row(&unit(&quat(&q)));
            let u = if u[0] < 0.0 { [-u[0], -u[1], -u[2], -u[3]] } else { u };
            let back = quat_of(&matrix_of(&u));
            prop_assert!(orthonormality_error(&matrix_of(&u)) < 1e-14);
            let d = (0..4).map(|k| u[k] * back[k]).sum::<f64>().abs();
            prop_assert!((d - 1.0).abs() < 1e-13);
        }
    }
}
