//! Quaternions, scalar first `(w, x, y, z)`, Hamilton product (seed eqs. 10–11).
//!
//! An orientation `q` maps sensor-frame vectors into the global frame: `v_G = q ⊗ v_S ⊗ q*`.
//! Per-sample functions work on nalgebra's [`Quaternion`]; the batch functions take rows
//! `[w, x, y, z]` and follow the policy of [`crate::batch`] (NaN rows stay NaN rows).

use crate::batch::{Input, at, map_rows, never_invalid, overflow};
use crate::error::{Error, Result};
use nalgebra::{Matrix4, Quaternion, SymmetricEigen, Vector3};

/// A quaternion stored as one row `[w, x, y, z]`.
pub type Quat = [f64; 4];
/// A 3-vector stored as one row.
pub type Vec3 = [f64; 3];

/// Row to nalgebra quaternion.
#[inline]
pub fn quat(a: &Quat) -> Quaternion<f64> {
    Quaternion::new(a[0], a[1], a[2], a[3])
}

/// nalgebra quaternion to row.
#[inline]
pub fn row(q: &Quaternion<f64>) -> Quat {
    [q.w, q.i, q.j, q.k]
}

/// `q / |q|`; a zero quaternion gives NaN (the batch loop turns that into an error).
/// Components whose squares overflow or underflow (|x| ≳ 1e154 or ≲ 1e-154) are scaled by the
/// largest first, so `[1e300, 1e300, 0, 0]` normalises like `[1, 1, 0, 0]`.
#[inline]
pub fn unit(q: &Quaternion<f64>) -> Quaternion<f64> {
    let n2 = q.norm_squared();
    if n2 > 1e-290 && n2 < 1e290 {
        return q / n2.sqrt();
    }
    let m = q.coords.amax();
    if m > 0.0 && m.is_finite() {
        let s = q / m;
        s / s.norm()
    } else {
        Quaternion::new(f64::NAN, f64::NAN, f64::NAN, f64::NAN)
    }
}

/// Which of `N` squared norms lie in [`unit`]'s and [`tame`]'s direct range (no rescaling), as
/// a lane mask for the block kernels.
#[inline(always)]
pub(crate) fn tame_lanes<const N: usize>(n2: crate::simd::F<N>) -> crate::simd::M<N> {
    use crate::simd::F;
    F::splat(1e-290).lt(n2).and(n2.lt(F::splat(1e290)))
}

/// `q` scaled to a norm near 1 when its squared norm would overflow or underflow (for
/// the kernels that divide by `|q|²` instead of normalising).
#[inline]
pub fn tame(q: &Quat) -> Quat {
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if n2 > 1e-290 && n2 < 1e290 {
        return *q;
    }
    let m = q.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    if m > 0.0 && m.is_finite() { q.map(|x| x / m) } else { *q }
}

/// `v`'s direction and length, without the underflow or overflow of squaring its components
/// (a vector part of 1e-160 has a subnormal square); `None` for the zero vector.
pub fn direction(v: &Vector3<f64>) -> Option<(Vector3<f64>, f64)> {
    let m = v.amax();
    if m == 0.0 {
        return None;
    }
    let w = v / m;
    let n = w.norm();
    Some((w / n, n * m))
}

/// Rotates `v` by the unit quaternion `q`: `q ⊗ v ⊗ q*` (seed eq. 11), without forming products.
#[inline]
pub fn rotate_vec(q: &Quaternion<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let u = q.imag();
    let t = 2.0 * u.cross(v);
    v + q.w * t + u.cross(&t)
}

/// Rotates `v` by `q / |q|` with one division instead of a normalisation (zero `q` gives
/// non-finite values): `v + s·(w·(u×v) + u×(u×v))` with `s = 2/|q|²`.
#[inline]
fn rotate_vec_any(q: &Quaternion<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let n2 = q.norm_squared();
    if n2 > 1e-290 && n2 < 1e290 || n2.is_nan() {
        return rotate_vec_scaled(q, v, 2.0 / n2);
    }
    // |q|² over- or underflows: rescale first (rare, so the common path stays lean).
    let t = quat(&tame(&row(q)));
    rotate_vec_scaled(&t, v, 2.0 / t.norm_squared())
}

#[inline]
fn rotate_vec_scaled(q: &Quaternion<f64>, v: &Vector3<f64>, s: f64) -> Vector3<f64> {
    let u = q.imag();
    let c = u.cross(v);
    v + (c * q.w + u.cross(&c)) * s
}

/// The quaternion of a rotation by `angle` (rad) about the unit `axis`.
#[inline]
pub fn from_axis_angle_unit(axis: &Vector3<f64>, angle: f64) -> Quaternion<f64> {
    let (s, c) = (0.5 * angle).sin_cos();
    Quaternion::from_parts(c, axis * s)
}

/// The exponential map: rotation vector (rad) to unit quaternion, accurate near zero.
#[inline]
pub fn exp_rotvec(v: &Vector3<f64>) -> Quaternion<f64> {
    let angle = v.norm();
    if angle > 1e150 {
        // |v|² may overflow: the axis from the scaled vector (an angle beyond ~1.8e308 stays NaN).
        if let Some((n, a)) = direction(v) {
            return from_axis_angle_unit(&n, a);
        }
    }
    // sin(θ/2)/θ by its Taylor series where the division would lose precision.
    let scale = if angle <= 1e-3 {
        let a2 = angle * angle;
        0.5 - a2 / 48.0 + a2 * a2 / 3840.0
    } else {
        (0.5 * angle).sin() / angle
    };
    Quaternion::from_parts((0.5 * angle).cos(), v * scale)
}

/// The logarithm map: unit quaternion to rotation vector with angle in [0, π].
#[inline]
pub fn log_rotvec(q: &Quaternion<f64>) -> Vector3<f64> {
    let q = if q.w < 0.0 { -q } else { *q };
    let s = q.imag().norm();
    let angle = 2.0 * s.atan2(q.w);
    // θ/sin(θ/2) by its Taylor series near zero.
    let scale = if angle <= 1e-3 {
        let a2 = angle * angle;
        2.0 + a2 / 12.0 + 7.0 * a2 * a2 / 2880.0
    } else {
        angle / (0.5 * angle).sin()
    };
    q.imag() * scale
}

/// Rotation angle (rad, in [0, π]) of a unit quaternion, robust at both ends.
#[inline]
pub fn rotation_angle(q: &Quaternion<f64>) -> f64 {
    2.0 * q.imag().norm().atan2(q.w.abs())
}

fn check_unit(arg: &'static str) -> impl Fn(usize) -> Error {
    move |row| Error::ZeroNorm { arg, row }
}

/// Hamilton product `p ⊗ q` row by row (one row broadcasts). Not normalised.
///
/// ```
/// // i ⊗ j = k
/// let k = imuflow::rotation::multiply(&[[0.0, 1.0, 0.0, 0.0]], &[[0.0, 0.0, 1.0, 0.0]]).unwrap();
/// assert_eq!(k, vec![[0.0, 0.0, 0.0, 1.0]]);
/// ```
pub fn multiply(p: &[Quat], q: &[Quat]) -> Result<Vec<Quat>> {
    let inp = [Input::new("p", p), Input::new("q", q)];
    let bad = overflow("p", "the product of `p` and `q`");
    if p.len() == q.len() {
        // No broadcasting (the usual case): no test per row for a single row. A NaN or infinite
        // input value meets every component of the other factor, one of which is not zero (or
        // it gives 0·∞), so the outputs alone tell whether a row needs `map_rows`' policy.
        if let Some(done) = crate::batch::map_rows_finite(p.len(), |i| hamilton(&p[i], &q[i])) {
            return Ok(done);
        }
        map_rows(&inp, |i| hamilton(&p[i], &q[i]), bad)
    } else {
        map_rows(&inp, |i| hamilton(&at(p, i), &at(q, i)), bad)
    }
}

/// `p ⊗ q` of rows, written as `p_w·q + p_x·[−q_x, q_w, −q_z, q_y] + p_y·[−q_y, q_z, q_w, −q_x] +
/// p_z·[−q_z, −q_y, q_x, q_w]`: four lanes of the same operations, which the compiler turns into
/// whole-register multiplies, adds and shuffles, with each component summed in nalgebra's order
/// (bit for bit its product: `a + x·(−b)` is `a − x·b` exactly).
#[inline(always)]
pub fn hamilton(p: &Quat, q: &Quat) -> Quat {
    let [w, x, y, z] = *p;
    let b = [-q[1], q[0], -q[3], q[2]];
    let c = [-q[2], q[3], q[0], -q[1]];
    let d = [-q[3], -q[2], q[1], q[0]];
    std::array::from_fn(|k| w * q[k] + x * b[k] + y * c[k] + z * d[k])
}

/// `q*`, the conjugate.
pub fn conjugate(q: &[Quat]) -> Result<Vec<Quat>> {
    map_rows(&[Input::new("q", q)], |i| [q[i][0], -q[i][1], -q[i][2], -q[i][3]], never_invalid)
}

/// `q⁻¹ = q* / |q|²`; zero norm is an error.
pub fn inverse(q: &[Quat]) -> Result<Vec<Quat>> {
    map_rows(
        &[Input::new("q", q)],
        |i| {
            // q*/|q|² as (q*/m)/(|q/m|²·m) with m the largest component: no overflow of |q|².
            let m = q[i].iter().fold(0.0f64, |a, x| a.max(x.abs()));
            let s = q[i].map(|x| x / m);
            let d = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2] + s[3] * s[3]) * m;
            if m > 0.0 { [s[0] / d, -s[1] / d, -s[2] / d, -s[3] / d] } else { [f64::NAN; 4] }
        },
        check_unit("q"),
    )
}

/// `q / |q|`; zero norm is an error.
pub fn normalize(q: &[Quat]) -> Result<Vec<Quat>> {
    map_rows(&[Input::new("q", q)], |i| row(&unit(&quat(&q[i]))), check_unit("q"))
}

/// Rotates vectors `v` by orientations `q` (normalised first): `q ⊗ v ⊗ q*`, or with
/// `inverse` `q* ⊗ v ⊗ q` (global to sensor frame).
///
/// ```
/// use imuflow::rotation::rotate;
/// let half = std::f64::consts::FRAC_1_SQRT_2;
/// let yaw90 = [half, 0.0, 0.0, half];
/// let v = rotate(&[yaw90], &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], false).unwrap();
/// assert!((v[0][1] - 1.0).abs() < 1e-15 && (v[1][0] + 1.0).abs() < 1e-15);
/// ```
pub fn rotate(q: &[Quat], v: &[Vec3], inverse: bool) -> Result<Vec<Vec3>> {
    let s = if inverse { -1.0 } else { 1.0 };
    let inp = [Input::new("q", q), Input::new("v", v)];
    map_rows(
        &inp,
        |i| {
            // The inverse rotation by the conjugate, as a sign rather than a branch in the loop.
            let [w, x, y, z] = at(q, i);
            let r = Quaternion::new(w, s * x, s * y, s * z);
            rotate_vec_any(&r, &Vector3::from(at(v, i))).into()
        },
        check_unit("q"),
    )
}

/// Normalised, with `w ≥ 0` (and the first non-zero component positive when `w = 0`), so that
/// each rotation has exactly one representative.
pub fn canonical(q: &[Quat]) -> Result<Vec<Quat>> {
    map_rows(&[Input::new("q", q)], |i| canonical_one(&unit(&quat(&q[i]))), check_unit("q"))
}

fn canonical_one(u: &Quaternion<f64>) -> Quat {
    let r = row(u);
    let lead = r.iter().copied().find(|x| *x != 0.0).unwrap_or(1.0);
    if lead < 0.0 { [-r[0], -r[1], -r[2], -r[3]] } else { r }
}

/// `conj(p) ⊗ q` of the normalised inputs: the rotation from `p` to `q`, in `p`'s frame.
pub fn relative(p: &[Quat], q: &[Quat]) -> Result<Vec<Quat>> {
    let inp = [Input::new("p", p), Input::new("q", q)];
    let pi = |i| unit(&quat(&at(p, i)));
    let qi = |i| unit(&quat(&at(q, i)));
    map_rows(&inp, |i| row(&(pi(i).conjugate() * qi(i))), |i| zero_of_two(p, q, i))
}

/// The angle (rad, in [0, π]) of `relative(p, q)`.
pub fn angle_between(p: &[Quat], q: &[Quat]) -> Result<Vec<f64>> {
    let inp = [Input::new("p", p), Input::new("q", q)];
    let out = map_rows(
        &inp,
        |i| {
            let r = unit(&quat(&at(p, i))).conjugate() * unit(&quat(&at(q, i)));
            [rotation_angle(&r)]
        },
        |i| zero_of_two(p, q, i),
    )?;
    Ok(out.into_iter().map(|[a]| a).collect())
}

fn zero_of_two(p: &[Quat], q: &[Quat], i: usize) -> Error {
    let row_of = |s: &[Quat]| if s.len() == 1 { 0 } else { i };
    if quat(&at(p, i)).norm() == 0.0 {
        Error::ZeroNorm { arg: "p", row: row_of(p) }
    } else {
        Error::ZeroNorm { arg: "q", row: row_of(q) }
    }
}

/// Spherical linear interpolation from `p` (t = 0) to `q` (t = 1) along the shorter arc.
/// `t` outside [0, 1] extrapolates.
pub fn slerp(p: &[Quat], q: &[Quat], t: &[f64]) -> Result<Vec<Quat>> {
    let inp = [Input::new("p", p), Input::new("q", q), Input::scalars("t", t)];
    map_rows(
        &inp,
        |i| {
            let a = unit(&quat(&at(p, i)));
            let b = unit(&quat(&at(q, i)));
            let step = log_rotvec(&(a.conjugate() * b)) * at(t, i);
            row(&(a * exp_rotvec(&step)))
        },
        |i| zero_of_two(p, q, i),
    )
}

/// Flips signs along a time series so that consecutive quaternions have a non-negative dot
/// product (`q` and `−q` are the same rotation). NaN rows are kept and skipped.
pub fn make_continuous(q: &[Quat]) -> Result<Vec<Quat>> {
    if let Some(k) = q.as_flattened().iter().position(|x| x.is_infinite()) {
        return Err(Error::NonFinite { arg: "q", row: k / 4 });
    }
    let mut out = q.to_vec();
    let mut last: Option<Quat> = None;
    for r in out.iter_mut() {
        if r.iter().any(|x| x.is_nan()) {
            *r = [f64::NAN; 4];
            continue;
        }
        if let Some(l) = last
            && l[0] * r[0] + l[1] * r[1] + l[2] * r[2] + l[3] * r[3] < 0.0
        {
            r.iter_mut().for_each(|x| *x = -*x);
        }
        last = Some(*r);
    }
    Ok(out)
}

/// The mean orientation by the eigenvector method (Markley, Cheng, Crassidis, Oshman 2007,
/// "Averaging Quaternions", J. Guid. Control Dyn. 30(4)): the principal eigenvector of
/// `Σ wᵢ qᵢ qᵢᵀ` over normalised `qᵢ`. Sign-invariant; NaN rows (or NaN weights) are left out.
/// Returns NaN when every row is NaN; no rows, negative or all-zero weights are an error.
///
/// ```
/// let m = imuflow::rotation::mean(&[[1.0, 0.0, 0.0, 0.0], [-1.0, 0.0, 0.0, 0.0]], None).unwrap();
/// assert_eq!(m, [1.0, 0.0, 0.0, 0.0]);
/// ```
pub fn mean(q: &[Quat], weights: Option<&[f64]>) -> Result<Quat> {
    if q.is_empty() {
        return Err(Error::Value { arg: "q", msg: "expected at least one quaternion, got none.".into() });
    }
    // Weights relative to the largest, so that 1e300 weights do not overflow the sum.
    let mut wmax = 1.0;
    if let Some(w) = weights {
        if w.len() != q.len() {
            return Err(Error::Value {
                arg: "weights",
                msg: format!("expected one weight per row of `q` ({}), got {}.", q.len(), w.len()),
            });
        }
        wmax = w.iter().copied().filter(|x| x.is_finite()).fold(0.0, f64::max);
        if wmax == 0.0 {
            wmax = 1.0;
        }
        if let Some(row) = w.iter().position(|x| x.is_infinite() || *x < 0.0) {
            return Err(Error::Value {
                arg: "weights",
                msg: format!("expected finite non-negative weights, got {} in row {row}.", w[row]),
            });
        }
    }
    let mut m = Matrix4::<f64>::zeros();
    let mut total = 0.0;
    for (i, r) in q.iter().enumerate() {
        if r.iter().any(|x| x.is_infinite()) {
            return Err(Error::NonFinite { arg: "q", row: i });
        }
        let wi = weights.map_or(1.0, |w| w[i] / wmax);
        if r.iter().any(|x| x.is_nan()) || wi.is_nan() {
            continue;
        }
        let u = unit(&quat(r));
        if u.w.is_nan() {
            return Err(Error::ZeroNorm { arg: "q", row: i });
        }
        m += u.coords * u.coords.transpose() * wi;
        total += wi;
    }
    if total == 0.0 {
        if weights.is_some() && q.iter().any(|r| r.iter().all(|x| x.is_finite())) {
            return Err(Error::Value {
                arg: "weights",
                msg: "expected at least one positive weight.".into(),
            });
        }
        return Ok([f64::NAN; 4]);
    }
    let eig = SymmetricEigen::new(m);
    let k = eig.eigenvalues.imax();
    let c = eig.eigenvectors.column(k);
    // nalgebra stores quaternion coordinates as (i, j, k, w).
    Ok(canonical_one(&Quaternion::new(c[3], c[0], c[1], c[2])))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    fn unit_quat() -> impl Strategy<Value = Quat> {
        prop::array::uniform4(-1.0f64..1.0)
            .prop_filter("non-zero", |q| quat(q).norm() > 1e-3)
            .prop_map(|q| row(&unit(&quat(&q))))
    }

    #[test]
    fn hamilton_basis() {
        // i ⊗ j = k, j ⊗ i = −k
        let i = [0.0, 1.0, 0.0, 0.0];
        let j = [0.0, 0.0, 1.0, 0.0];
        assert_eq!(multiply(&[i], &[j]).unwrap()[0], [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(multiply(&[j], &[i]).unwrap()[0], [0.0, 0.0, 0.0, -1.0]);
    }

    #[test]
    fn rotate_z_by_90_degrees() {
        let q = row(&from_axis_angle_unit(&Vector3::z(), std::f64::consts::FRAC_PI_2));
        let v = rotate(&[q], &[[1.0, 0.0, 0.0]], false).unwrap()[0];
        assert!(close(&v, &[0.0, 1.0, 0.0], 1e-15));
        let back = rotate(&[q], &[v], true).unwrap()[0];
        assert!(close(&back, &[1.0, 0.0, 0.0], 1e-15));
    }

    #[test]
    fn zero_norm_and_infinity_are_errors() {
        assert_eq!(normalize(&[[0.0; 4]]).unwrap_err(), Error::ZeroNorm { arg: "q", row: 0 });
        assert_eq!(
            rotate(&[[1.0, 0.0, 0.0, 0.0]], &[[f64::INFINITY, 0.0, 0.0]], false).unwrap_err(),
            Error::NonFinite { arg: "v", row: 0 }
        );
    }

    #[test]
    fn multiply_without_the_input_test_keeps_the_row_policy() {
        // Every non-finite input value, in any component of either factor, with zero, finite
        // and non-finite partners: found from the outputs alone, then settled by `map_rows`.
        let base = [[0.5, -0.5, 0.5, 0.5], [0.0; 4], [1.0, 2.0, 3.0, 4.0]];
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for k in 0..8 {
                for other in base {
                    let (mut p, mut q) = (vec![base[0], other, base[2]], vec![other, base[2], base[0]]);
                    if k < 4 {
                        p[1][k] = bad
                    } else {
                        q[1][k - 4] = bad
                    }
                    let got = multiply(&p, &q);
                    if bad.is_nan() {
                        let got = got.unwrap();
                        assert!(got[1].iter().all(|x| x.is_nan()), "{bad} at {k}, {other:?}");
                        assert_eq!(got[0], hamilton(&p[0], &q[0]));
                    } else {
                        let arg = if k < 4 { "p" } else { "q" };
                        assert_eq!(got.unwrap_err(), Error::NonFinite { arg, row: 1 }, "{bad} at {k}");
                    }
                }
            }
        }
        let huge = [[1e300; 4]];
        assert!(matches!(multiply(&huge, &huge), Err(Error::Value { arg: "p", .. })));
    }

    #[test]
    fn mean_of_symmetric_spread_is_the_centre() {
        let a = row(&from_axis_angle_unit(&Vector3::x(), 0.3));
        let b = row(&from_axis_angle_unit(&Vector3::x(), -0.3));
        let m = mean(&[a, [-b[0], -b[1], -b[2], -b[3]]], None).unwrap();
        assert!(close(&m, &[1.0, 0.0, 0.0, 0.0], 1e-12));
    }

    proptest! {
        #[test]
        fn exp_log_round_trip(q in unit_quat()) {
            let back = exp_rotvec(&log_rotvec(&quat(&q)));
            let d = (quat(&q).coords.dot(&back.coords)).abs();
            prop_assert!((d - 1.0).abs() < 1e-12);
        }

        #[test]
        fn rotation_preserves_norm_and_inverse_undoes(q in unit_quat(), v in prop::array::uniform3(-10.0f64..10.0)) {
            let w = rotate(&[q], &[v], false).unwrap()[0];
            let n = |x: &Vec3| (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            prop_assert!((n(&w) - n(&v)).abs() < 1e-12);
            let back = rotate(&[q], &[w], true).unwrap()[0];
            prop_assert!(close(&back, &v, 1e-12));
        }

        #[test]
        fn slerp_endpoints(p in unit_quat(), q in unit_quat()) {
            let s = slerp(&[p], &[q], &[0.0, 1.0]).unwrap();
            prop_assert!(angle_between(&[p], &[s[0]]).unwrap()[0] < 1e-7);
            prop_assert!(angle_between(&[q], &[s[1]]).unwrap()[0] < 1e-7);
        }
    }
}
