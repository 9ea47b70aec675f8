//! Strapdown mechanisation with an error-state Kalman filter and zero-velocity updates (Foxlin,
//! "Pedestrian tracking with shoe-mounted inertial sensors", IEEE CG&A 2005; Nilsson, Skog,
//! Händel, Hari, "Foot-mounted INS for everybody — an open-source embedded implementation"
//! (OpenShoe), IEEE/ION PLANS 2012), and the Rauch–Tung–Striebel smoother (Rauch, Tung,
//! Striebel, AIAA J. 3(8), 1965) in its error-state form.
//!
//! Nominal state: position `p`, velocity `v` (global frame, m, m/s), orientation `q` (sensor →
//! global) and, optionally, accelerometer and gyroscope biases `b_a`, `b_g` (sensor frame).
//! Mechanisation from sample `k` to `k+1` (`δt = t_{k+1} − t_k`; the gyroscope row `k` is the
//! rate over `[t_k, t_{k+1}]`, as in the simulator):
//!
//! `q_{k+1} = q_k ⊗ exp((ω_k − b_g) δt)`, `a_k = q_k ⊗ (f_k − b_a) ⊗ q_k* − g·up`,
//! `v_{k+1} = v_k + δt (a_k + a_{k+1})/2`, `p_{k+1} = p_k + δt (v_k + v_{k+1})/2`
//!
//! — the trapezoidal baseline of [`super::integrate`] applied to [`super::remove_gravity`].
//! Error state `δx = (δp, δv, δθ[, δb_a, δb_g])` with the attitude error in the global frame
//! (`q_true = exp(δθ) ⊗ q`): `δṗ = δv`, `δv̇ = −[f_G×] δθ − R δb_a + w_a`, `δθ̇ = −R δb_g + w_g`,
//! discretised as `F = I + A δt`, `Q = diag(…) δt` from noise densities. Updates (sequential
//! scalar, Joseph-free symmetric form) at zero-velocity samples: `v = 0` (ZUPT), with bias states
//! also `ω − b_g = 0` (ZARU); optionally `p_z = 0` (level walking) and the azimuth of the
//! horizontal magnetic field (heading aid, exact Jacobian including the dip coupling).
//! The error is injected into the nominal state after each update and reset to zero.
//!
//! Smoothing: with `x⁺_k` the corrected state, `x⁻_{k+1}` the state mechanised from it and
//! `P⁻_{k+1} = F P⁺_k Fᵀ + Q`, the backward pass is
//! `x^s_k = x⁺_k ⊞ P⁺_k Fᵀ (P⁻_{k+1})⁻¹ (x^s_{k+1} ⊟ x⁻_{k+1})`, `x^s_{N−1} = x⁺_{N−1}`, where
//! `⊟` takes position, velocity and bias differences and `δθ = log(q^s ⊗ q⁻*)`. Only `x⁺_k`,
//! `x⁻_{k+1}` with the step's mean specific force, and the upper triangle of `P⁺_k` are stored
//! (512 bytes per sample with 9 states); `F`, `Q` and `P⁻_{k+1}` are recomputed.

use crate::error::{Error, Result};
use crate::rotation::quaternion::{exp_rotvec, log_rotvec, rotate_vec};
use nalgebra::{Matrix3, Quaternion, SMatrix, SVector, UnitQuaternion, Vector3};

/// Filter settings (units in each field).
#[derive(Clone, Debug, PartialEq)]
pub struct EskfSettings {
    /// Accelerometer noise density driving the velocity error, m/s²/√Hz.
    pub acc_noise: f64,
    /// Gyroscope noise density driving the attitude error, rad/s/√Hz.
    pub gyr_noise: f64,
    /// Bias states: `None`, or the random-walk densities `(acc m/s³/√Hz, gyr rad/s²/√Hz)`.
    pub bias: Option<(f64, f64)>,
    /// Initial bias uncertainty `(acc m/s², gyr rad/s)` (with bias states).
    pub bias_sd: (f64, f64),
    /// Standard deviation of the zero-velocity pseudo-measurement, m/s.
    pub zupt_noise: f64,
    /// Standard deviation of the zero-angular-rate measurement (with bias states), rad/s.
    pub zaru_noise: f64,
    /// Level walking: standard deviation of `p_z = 0` at zero-velocity samples, m (`None`: off).
    pub level: Option<f64>,
    /// Magnetometer heading aid at zero-velocity samples: standard deviation, rad (`None`: off).
    pub heading: Option<f64>,
    /// Initial tilt and heading uncertainty, rad.
    pub init_attitude_sd: (f64, f64),
    /// Initial velocity uncertainty, m/s.
    pub init_vel_sd: f64,
    /// Gravity, m/s² (up is +z: the filter works in ENU).
    pub gravity: f64,
    /// Where zero-velocity updates lapse ([`Inputs::unaided`]): a pseudo-measurement `v = 0`
    /// whose information over each second equals one measurement of this standard deviation,
    /// m/s (per sample, variance `σ²·(1 s)/δt`). It bounds the velocity error — and the position
    /// error to linear growth — when no stance is found.
    pub unaided_noise: f64,
}

impl Default for EskfSettings {
    fn default() -> Self {
        EskfSettings {
            acc_noise: 0.5,
            gyr_noise: 0.01,
            bias: None,
            bias_sd: (0.1, 0.01),
            zupt_noise: 0.01,
            zaru_noise: 0.01,
            level: None,
            heading: None,
            init_attitude_sd: (0.02, 1e-3),
            init_vel_sd: 0.01,
            gravity: 9.81,
            unaided_noise: 1.0,
        }
    }
}

impl EskfSettings {
    /// Checks every setting.
    pub fn check(&self) -> Result<()> {
        let mut pos = vec![
            ("acc_noise", self.acc_noise),
            ("gyr_noise", self.gyr_noise),
            ("zupt_noise", self.zupt_noise),
            ("zaru_noise", self.zaru_noise),
            ("init_tilt_sd", self.init_attitude_sd.0),
            ("init_heading_sd", self.init_attitude_sd.1),
            ("init_vel_sd", self.init_vel_sd),
            ("gravity", self.gravity),
            ("unaided_noise", self.unaided_noise),
            ("acc_bias_sd", self.bias_sd.0),
            ("gyr_bias_sd", self.bias_sd.1),
        ];
        if let Some((a, g)) = self.bias {
            pos.push(("acc_bias_walk", a.max(f64::MIN_POSITIVE)));
            pos.push(("gyr_bias_walk", g.max(f64::MIN_POSITIVE)));
        }
        if let Some(l) = self.level {
            pos.push(("level_noise", l));
        }
        if let Some(h) = self.heading {
            pos.push(("heading_noise", h));
        }
        for (arg, x) in pos {
            if !(x.is_finite() && x > 0.0) {
                return Err(Error::Value {
                    arg,
                    msg: format!("expected a positive finite number, got {x}."),
                });
            }
        }
        super::gravity::check_gravity(self.gravity)?;
        Ok(())
    }
}

/// Nominal state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// Position, m (global).
    pub p: Vector3<f64>,
    /// Velocity, m/s (global).
    pub v: Vector3<f64>,
    /// Orientation, sensor → global (unit).
    pub q: Quaternion<f64>,
    /// Accelerometer bias, m/s² (sensor).
    pub ba: Vector3<f64>,
    /// Gyroscope bias, rad/s (sensor).
    pub bg: Vector3<f64>,
}

/// The inputs of one recording (already filled: finite rows), in ENU.
pub struct Inputs<'a> {
    /// Angular rate rows, rad/s.
    pub gyr: &'a [Vector3<f64>],
    /// Specific force rows, m/s².
    pub acc: &'a [Vector3<f64>],
    /// Magnetometer rows (any unit; NaN rows skipped) for the heading aid.
    pub mag: Option<&'a [[f64; 3]]>,
    /// Sample times, s.
    pub t: &'a [f64],
    /// Zero-velocity mask.
    pub zupt: &'a [bool],
    /// Samples where zero-velocity updates have lapsed for too long (the velocity
    /// pseudo-measurement of [`EskfSettings::unaided_noise`] applies there).
    pub unaided: &'a [bool],
}

/// The filter's output: one state per sample.
#[derive(Clone, Debug)]
pub struct Output {
    /// States (smoothed when asked).
    pub states: Vec<State>,
    /// Standard deviation of the position per axis, m (forward filter).
    pub pos_sd: Vec<[f64; 3]>,
}

#[inline(always)]
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[inline(always)]
fn rot(q: &Quaternion<f64>) -> Matrix3<f64> {
    UnitQuaternion::new_unchecked(*q).to_rotation_matrix().into_inner()
}

/// One mechanisation step; returns the next state, the mean global specific force and `R_k`.
#[inline(always)]
fn mech(
    x: &State,
    w: &Vector3<f64>,
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    dt: f64,
    g: f64,
) -> (State, Vector3<f64>) {
    let up = Vector3::new(0.0, 0.0, g);
    let mut q = x.q * exp_rotvec(&((w - x.bg) * dt));
    q /= q.norm();
    let f0 = rotate_vec(&x.q, &(a0 - x.ba));
    let f1 = rotate_vec(&q, &(a1 - x.ba));
    let v = x.v + (f0 + f1 - 2.0 * up) * (0.5 * dt);
    let p = x.p + (x.v + v) * (0.5 * dt);
    (State { p, v, q, ba: x.ba, bg: x.bg }, (f0 + f1) * 0.5)
}

/// The error-state transition `F = I + G` of one step, kept by its blocks (`G` is sparse):
/// `G[p,v] = δt I`, `G[v,θ] = −δt [f_G×]`, and with bias states `G[v,b_a] = G[θ,b_g] = −δt R`;
/// and the diagonal process noise `Q`.
struct Trans<const N: usize> {
    dt: f64,
    s3: Matrix3<f64>,
    rn: Matrix3<f64>,
    q: SVector<f64, N>,
}

#[inline(always)]
fn transition<const N: usize>(x: &State, f: &Vector3<f64>, dt: f64, s: &EskfSettings) -> Trans<N> {
    let mut q = SVector::<f64, N>::zeros();
    for i in 0..3 {
        // A floor on the position noise (1 mm/√h) keeps P⁻ invertible for the smoother.
        q[i] = 1e-12 * dt;
        q[3 + i] = s.acc_noise * s.acc_noise * dt;
        q[6 + i] = s.gyr_noise * s.gyr_noise * dt;
    }
    let mut rn = Matrix3::zeros();
    if N == 15 {
        rn = rot(&x.q) * (-dt);
        let (wa, wg) = s.bias.unwrap_or((0.0, 0.0));
        for i in 0..3 {
            q[9 + i] = (wa * wa).max(1e-16) * dt;
            q[12 + i] = (wg * wg).max(1e-18) * dt;
        }
    }
    Trans { dt, s3: skew(f) * (-dt), rn, q }
}

impl<const N: usize> Trans<N> {
    /// Column `c` of `G · M`.
    #[inline(always)]
    fn g_col(&self, m: &SMatrix<f64, N, N>, c: usize, out: &mut SMatrix<f64, N, N>) {
        let (dt, s3, rn) = (self.dt, &self.s3, &self.rn);
        for i in 0..3 {
            out[(i, c)] = dt * m[(3 + i, c)];
            let mut v = s3[(i, 0)] * m[(6, c)] + s3[(i, 1)] * m[(7, c)] + s3[(i, 2)] * m[(8, c)];
            if N == 15 {
                v += rn[(i, 0)] * m[(9, c)] + rn[(i, 1)] * m[(10, c)] + rn[(i, 2)] * m[(11, c)];
                out[(6 + i, c)] = rn[(i, 0)] * m[(12, c)] + rn[(i, 1)] * m[(13, c)] + rn[(i, 2)] * m[(14, c)];
            }
            out[(3 + i, c)] = v;
        }
    }

    /// `F P Fᵀ + Q = P + GP + (GP)ᵀ + G(GP)ᵀ + Q`, with the sparse blocks of `G` only (the
    /// 9-state filter by its 3×3 blocks: [`Trans::propagate9`]).
    #[inline(always)]
    fn propagate(&self, p: &SMatrix<f64, N, N>) -> SMatrix<f64, N, N> {
        if N == 9 {
            let mut o = *p;
            self.propagate9(&mut o);
            return o;
        }
        let mut gp = SMatrix::<f64, N, N>::zeros();
        for c in 0..N {
            self.g_col(p, c, &mut gp);
        }
        let mut out = *p;
        for j in 0..N {
            for r in 0..N {
                out[(r, j)] += gp[(r, j)] + gp[(j, r)];
            }
        }
        // (GP)Gᵀ = G (GP)ᵀ, since P is symmetric.
        let gpt = gp.transpose();
        let mut ggt = SMatrix::<f64, N, N>::zeros();
        for c in 0..N {
            self.g_col(&gpt, c, &mut ggt);
        }
        for j in 0..N {
            for r in 0..N {
                out[(r, j)] += ggt[(r, j)];
            }
            out[(j, j)] += self.q[j];
        }
        out
    }

    /// `F P Fᵀ + Q` of the 9-state filter by blocks. With `P = [[A, B, C], [Bᵀ, D, E], [Cᵀ, Eᵀ, H]]`
    /// (position, velocity, attitude) and `F = [[I, δt I, 0], [0, I, S], [0, 0, I]]`:
    /// `P'pp = A + δt (B + Bᵀ) + δt² D`, `P'pθ = C + δt E`, `P'pv = B + δt D + P'pθ Sᵀ`,
    /// `P'vθ = E + S H`, `P'vv = D + S Eᵀ + P'vθ Sᵀ`, `P'θθ = H` — four 3×3 products instead of
    /// two 9×9 ones. The blocks above the diagonal are read (and all of `D` and `H`) and those of
    /// `P'` written and mirrored, so `P'` is exactly symmetric. In place, with no copy of `P`:
    /// each block is written once nothing computed after it reads its old value (`C`, `A`, `B`,
    /// then `D` and `E`, `H` last).
    #[inline(always)]
    fn propagate9(&self, p: &mut SMatrix<f64, N, N>) {
        let dt = self.dt;
        let sm = &self.s3;
        // S is skew (zero diagonal): row i has its entries at the two other indices (in order,
        // so the sums are those of the full products, the zero terms left out).
        let other = |i: usize| -> (usize, usize) {
            match i {
                0 => (1, 2),
                1 => (0, 2),
                _ => (0, 1),
            }
        };
        let put = |p: &mut SMatrix<f64, N, N>, r: usize, c: usize, v: f64| {
            p[(r, c)] = v;
            p[(c, r)] = v;
        };
        // P'pθ = C + δt E (into C).
        for i in 0..3 {
            for j in 0..3 {
                let v = p[(i, 6 + j)] + p[(3 + i, 6 + j)] * dt;
                put(p, i, 6 + j, v);
            }
        }
        // P'pp = A + δt (B + Bᵀ) + δt² D (into A; reads B and D).
        for i in 0..3 {
            for j in i..3 {
                let v = p[(i, j)] + (p[(i, 3 + j)] + p[(j, 3 + i)]) * dt + p[(3 + i, 3 + j)] * (dt * dt);
                put(p, i, j, v);
            }
        }
        // P'pv = B + δt D + P'pθ Sᵀ (into B), (X Sᵀ)(i, j) = Σ_k X(i, k) S(j, k).
        for i in 0..3 {
            for j in 0..3 {
                let (u, w) = other(j);
                let xst = p[(i, 6 + u)] * sm[(j, u)] + p[(i, 6 + w)] * sm[(j, w)];
                let v = p[(i, 3 + j)] + p[(3 + i, 3 + j)] * dt + xst;
                put(p, i, 3 + j, v);
            }
        }
        // P'vθ = E + S H, (S Y)(i, j) = Σ_k S(i, k) Y(k, j).
        let mut p_vt = [[0.0; 3]; 3];
        for i in 0..3 {
            let (u, w) = other(i);
            for j in 0..3 {
                p_vt[i][j] =
                    p[(3 + i, 6 + j)] + (sm[(i, u)] * p[(6 + u, 6 + j)] + sm[(i, w)] * p[(6 + w, 6 + j)]);
            }
        }
        // P'vv = D + S Eᵀ + P'vθ Sᵀ (into D), S Eᵀ (i, j) = Σ_k S(i, k) E(j, k).
        for i in 0..3 {
            let (u, w) = other(i);
            for j in i..3 {
                let se = sm[(i, u)] * p[(3 + j, 6 + u)] + sm[(i, w)] * p[(3 + j, 6 + w)];
                let (a, b) = other(j);
                let xst = p_vt[i][a] * sm[(j, a)] + p_vt[i][b] * sm[(j, b)];
                let v = p[(3 + i, 3 + j)] + se + xst;
                put(p, 3 + i, 3 + j, v);
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                put(p, 3 + i, 6 + j, p_vt[i][j]);
            }
            for j in i..3 {
                let v = p[(6 + i, 6 + j)];
                p[(6 + j, 6 + i)] = v;
            }
        }
        for j in 0..N {
            p[(j, j)] += self.q[j];
        }
    }

    /// `P ← F P Fᵀ + Q` in place.
    #[inline(always)]
    fn propagate_mut(&self, p: &mut SMatrix<f64, N, N>) {
        if N == 9 { self.propagate9(p) } else { *p = self.propagate(p) }
    }

    /// `Fᵀ y`.
    #[inline(always)]
    fn ft_mul(&self, y: &SVector<f64, N>) -> SVector<f64, N> {
        let mut o = *y;
        let (dt, s3, rn) = (self.dt, &self.s3, &self.rn);
        for m in 0..3 {
            o[3 + m] += dt * y[m];
            o[6 + m] += s3[(0, m)] * y[3] + s3[(1, m)] * y[4] + s3[(2, m)] * y[5];
            if N == 15 {
                o[9 + m] += rn[(0, m)] * y[3] + rn[(1, m)] * y[4] + rn[(2, m)] * y[5];
                o[12 + m] += rn[(0, m)] * y[6] + rn[(1, m)] * y[7] + rn[(2, m)] * y[8];
            }
        }
        o
    }
}

/// A scalar measurement `z = H δx + noise` (variance `r`) with residual `res`, accumulated into
/// `dx` and `P`.
#[inline(always)]
fn scalar_update<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    dx: &mut SVector<f64, N>,
    h: &SVector<f64, N>,
    res: f64,
    r: f64,
) {
    let ph = *p * h;
    let s = h.dot(&ph) + r;
    if !(s > 0.0 && s.is_finite()) {
        return;
    }
    let k = ph / s;
    let innov = res - h.dot(dx);
    *dx += k * innov;
    *p -= k * ph.transpose();
    // Keep P symmetric against rounding.
    *p = (*p + p.transpose()) * 0.5;
}

/// [`scalar_update`] for `H = e_j` (one state measured directly): `P − P_j P_jᵀ / S` (symmetric
/// up to rounding; the 9-state propagation takes the upper triangle).
#[inline(always)]
fn unit_update<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    dx: &mut SVector<f64, N>,
    j: usize,
    res: f64,
    r: f64,
) {
    let ph: SVector<f64, N> = p.column(j).into_owned();
    let s = ph[j] + r;
    if !(s > 0.0 && s.is_finite()) {
        return;
    }
    let inv = 1.0 / s;
    let innov = res - dx[j];
    for i in 0..N {
        dx[i] += ph[i] * inv * innov;
    }
    if N == 9 {
        // One product per entry; the rounding asymmetry it leaves is dropped by the next
        // propagation, which reads the upper triangle only.
        for c in 0..N {
            let f = ph[c] * inv;
            for i in 0..N {
                p[(i, c)] -= ph[i] * f;
            }
        }
    } else {
        // Exactly symmetric (ph_i ph_c = ph_c ph_i), for the 15-state propagation.
        for c in 0..N {
            for i in 0..N {
                p[(i, c)] -= ph[i] * ph[c] * inv;
            }
        }
    }
}

/// The entry `P_ic` of a [`unit_update`] of column `ph` (`inv = 1/S`): `P_ic − ph_i ph_c / S`,
/// rounded as that function rounds it.
#[inline(always)]
fn unit_term<const N: usize>(pic: f64, ph: &[f64; N], inv: f64, i: usize, c: usize) -> f64 {
    if N == 9 { pic - ph[i] * (ph[c] * inv) } else { pic - ph[i] * ph[c] * inv }
}

/// Three [`unit_update`]s in a row, of the states `j..j + 3` (residuals `res`, variance `r`),
/// in one pass over `P` instead of three: the column each update reads is formed first (the
/// earlier updates applied to it), then every entry takes its three subtractions in the order
/// three passes would. The same operations on the same numbers: bit for bit [`unit_update`]'s
/// result (tested), a third of the loads and stores.
#[inline(always)]
fn unit_updates3<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    dx: &mut SVector<f64, N>,
    j: usize,
    res: [f64; 3],
    r: f64,
) {
    let mut ph = [[0.0; N]; 3];
    let mut inv = [0.0; 3];
    for u in 0..3 {
        let mut col: [f64; N] = std::array::from_fn(|i| p[(i, j + u)]);
        for v in 0..u {
            for i in 0..N {
                col[i] = unit_term(col[i], &ph[v], inv[v], i, j + u);
            }
        }
        let s = col[j + u] + r;
        if !(s > 0.0 && s.is_finite()) {
            // Rare (a covariance gone wrong): one update at a time, which skips this one.
            for (u, &x) in res.iter().enumerate() {
                unit_update(p, dx, j + u, x, r);
            }
            return;
        }
        inv[u] = 1.0 / s;
        ph[u] = col;
    }
    for u in 0..3 {
        let innov = res[u] - dx[j + u];
        for i in 0..N {
            dx[i] += ph[u][i] * inv[u] * innov;
        }
    }
    for c in 0..N {
        for i in 0..N {
            let mut x = p[(i, c)];
            for u in 0..3 {
                x = unit_term(x, &ph[u], inv[u], i, c);
            }
            p[(i, c)] = x;
        }
    }
}

#[inline(always)]
fn inject<const N: usize>(x: &mut State, dx: &SVector<f64, N>) {
    x.p += Vector3::new(dx[0], dx[1], dx[2]);
    x.v += Vector3::new(dx[3], dx[4], dx[5]);
    let q = exp_rotvec(&Vector3::new(dx[6], dx[7], dx[8])) * x.q;
    x.q = q / q.norm();
    if N == 15 {
        x.ba += Vector3::new(dx[9], dx[10], dx[11]);
        x.bg += Vector3::new(dx[12], dx[13], dx[14]);
    }
}

/// `a ⊟ b` in the error-state coordinates.
#[inline(always)]
fn difference<const N: usize>(a: &State, b: &State) -> SVector<f64, N> {
    let mut d = SVector::<f64, N>::zeros();
    let th = log_rotvec(&(a.q * b.q.conjugate()));
    for i in 0..3 {
        d[i] = a.p[i] - b.p[i];
        d[3 + i] = a.v[i] - b.v[i];
        d[6 + i] = th[i];
    }
    if N == 15 {
        for i in 0..3 {
            d[9 + i] = a.ba[i] - b.ba[i];
            d[12 + i] = a.bg[i] - b.bg[i];
        }
    }
    d
}

#[inline(always)]
fn pack<const N: usize>(p: &SMatrix<f64, N, N>, out: &mut Vec<f64>) {
    for i in 0..N {
        for j in i..N {
            out.push(p[(i, j)]);
        }
    }
}

#[inline(always)]
fn unpack<const N: usize>(s: &[f64]) -> SMatrix<f64, N, N> {
    let mut p = SMatrix::<f64, N, N>::zeros();
    let mut k = 0;
    for i in 0..N {
        for j in i..N {
            p[(i, j)] = s[k];
            p[(j, i)] = s[k];
            k += 1;
        }
    }
    p
}

/// `$body` once for each `$i` in `0..15`, as straight-line code: with the bounds the callers test
/// (`$i < N`, `k < j`) constant, the compiler drops the blocks out of range and indexes without
/// loops or checks.
macro_rules! unroll15 {
    ($i:ident, $body:block) => {
        unroll15!(@ $i, $body, 0 1 2 3 4 5 6 7 8 9 10 11 12 13 14)
    };
    (@ $i:ident, $body:block, $($v:literal)*) => {
        $({
            let $i: usize = $v;
            $body
        })*
    };
}

/// `P v` for `P` stored by [`pack`]: nalgebra's `P * v` (a column at a time, each row's
/// products summed in column order, so the same bits), read from the packed triangle without
/// unpacking it.
#[inline(always)]
fn packed_mul<const N: usize>(s: &[f64], v: &SVector<f64, N>) -> SVector<f64, N> {
    // Row i of the upper triangle starts at i N − i (i − 1) / 2.
    let at = |i: usize, j: usize| {
        let (r, c) = if i <= j { (i, j) } else { (j, i) };
        s[r * N - r * r.saturating_sub(1) / 2 + (c - r)]
    };
    let mut out = SVector::<f64, N>::zeros();
    unroll15!(i, {
        if i < N {
            let mut x = at(i, 0) * v[0];
            unroll15!(j, {
                if 0 < j && j < N {
                    x += at(i, j) * v[j];
                }
            });
            out[i] = x;
        }
    });
    out
}

/// Runs the filter from the initial orientation `q0` (at the origin, at rest), forward, then the
/// smoother when `smooth`.
pub fn run(inp: &Inputs<'_>, q0: Quaternion<f64>, s: &EskfSettings, smooth: bool) -> Result<Output> {
    s.check()?;
    Ok(if s.bias.is_some() { run_n::<15>(inp, q0, s, smooth) } else { run_n::<9>(inp, q0, s, smooth) })
}

/// The forward pass on the best instruction set ([`Run`]), then the smoother's backward pass
/// on the baseline one: on AVX2 it ran 1.18× slower (timed on an AMD EPYC, with fewer
/// instructions), where the forward pass runs 0.94× and the detector 0.79×.
fn run_n<const N: usize>(inp: &Inputs<'_>, q0: Quaternion<f64>, s: &EskfSettings, smooth: bool) -> Output {
    let mut pass = crate::simd::dispatch(Run::<N> { inp, q0, s, smooth });
    if smooth {
        backward::<N>(inp, s, &mut pass);
    }
    Output { states: pass.states, pos_sd: pass.pos_sd }
}

/// [`forward`] compiled once per instruction set and chosen at run time ([`crate::simd::dispatch`]):
/// on AVX2 the covariance's 9-long columns take 2 `ymm` instructions instead of 4 `xmm`. No
/// fused multiply-add is used (`FMA` is ignored), and Rust neither fuses nor reorders
/// floating-point operations, so every path gives the same numbers bit for bit (tested), as the
/// [`super::Tracker`], which runs the same step, must.
struct Run<'a, 'b, const N: usize> {
    inp: &'a Inputs<'b>,
    q0: Quaternion<f64>,
    s: &'a EskfSettings,
    smooth: bool,
}

impl<const N: usize> crate::simd::Kernel for Run<'_, '_, N> {
    type Output = Pass;
    #[inline(always)]
    fn run<const FMA: bool>(self) -> Pass {
        forward::<N>(self.inp, self.q0, self.s, self.smooth)
    }
}

/// The forward pass's output, and with `smooth` what the backward pass needs: the upper
/// triangle of each `P⁺_k` and each step's mechanised state with its mean specific force.
struct Pass {
    states: Vec<State>,
    pos_sd: Vec<[f64; 3]>,
    store: Vec<f64>,
    pred: Vec<(State, Vector3<f64>)>,
}

#[inline(always)]
fn updates<const N: usize>(
    x: &mut State,
    p: &mut SMatrix<f64, N, N>,
    gyr: &Vector3<f64>,
    mag: Option<&[f64; 3]>,
    s: &EskfSettings,
    mag_ref: Option<Vector3<f64>>,
) {
    let mut dx = SVector::<f64, N>::zeros();
    let rv = s.zupt_noise * s.zupt_noise;
    unit_updates3(p, &mut dx, 3, [-x.v[0], -x.v[1], -x.v[2]], rv);
    if N == 15 {
        // At rest the gyroscope reads its bias: ω − b_g = δb_g.
        let rz = s.zaru_noise * s.zaru_noise;
        let bg = gyr - x.bg;
        unit_updates3(p, &mut dx, 12, [bg[0], bg[1], bg[2]], rz);
    }
    if let Some(sd) = s.level {
        unit_update(p, &mut dx, 2, -x.p.z, sd * sd);
    }
    if let (Some(sd), Some(&m), Some(r)) = (s.heading, mag, mag_ref)
        && m.iter().all(|v| v.is_finite())
    {
        let mg = rotate_vec(&x.q, &Vector3::from(m));
        let mh2 = mg.x * mg.x + mg.y * mg.y;
        if mh2 > 1e-6 * mg.norm_squared() {
            // Azimuth error of the horizontal field against the reference direction; its
            // Jacobian in δθ includes the coupling of tilt errors through the dip.
            let e = mg.y.atan2(mg.x) - r.y.atan2(r.x);
            let e = (e + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI;
            let mut h = SVector::<f64, N>::zeros();
            h[6] = -mg.z * mg.x / mh2;
            h[7] = -mg.z * mg.y / mh2;
            h[8] = 1.0;
            scalar_update(p, &mut dx, &h, -e, sd * sd);
        }
    }
    inject(x, &dx);
}

/// The forward filter as a step function over its state: the causal estimate, sample by
/// sample, whether the samples come in one call ([`run`]) or in chunks
/// ([`super::stream::Tracker`]).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Forward<const N: usize> {
    /// The nominal state after the last sample.
    pub x: State,
    /// The error-state covariance after the last sample.
    pub p: SMatrix<f64, N, N>,
    /// The last sample's angular rate, specific force and time (none before the first).
    pub prev: Option<(Vector3<f64>, Vector3<f64>, f64)>,
    /// The heading aid's reference direction (the horizontal field at the start).
    pub mag_ref: Option<Vector3<f64>>,
}

impl<const N: usize> Forward<N> {
    /// At the origin, at rest, with orientation `q0` and the initial covariance of `s`.
    pub fn new(q0: Quaternion<f64>, s: &EskfSettings) -> Self {
        let x = State {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: q0 / q0.norm(),
            ba: Vector3::zeros(),
            bg: Vector3::zeros(),
        };
        let mut p = SMatrix::<f64, N, N>::zeros();
        let (tilt, yaw) = s.init_attitude_sd;
        for i in 0..3 {
            p[(3 + i, 3 + i)] = s.init_vel_sd * s.init_vel_sd;
            p[(i, i)] = 1e-12;
        }
        p[(6, 6)] = tilt * tilt;
        p[(7, 7)] = tilt * tilt;
        p[(8, 8)] = yaw * yaw;
        if N == 15 {
            for i in 0..3 {
                p[(9 + i, 9 + i)] = s.bias_sd.0 * s.bias_sd.0;
                p[(12 + i, 12 + i)] = s.bias_sd.1 * s.bias_sd.1;
            }
        }
        Forward { x, p, prev: None, mag_ref: None }
    }

    /// One sample: mechanisation from the previous one (none for the first), then the
    /// zero-velocity updates (`zupt`) or, where they lapsed (`unaided`), the pseudo-measurement.
    /// Returns the mechanised state before the updates and the mean global specific force of
    /// the step (what the smoother's backward pass needs), none for the first sample.
    #[inline(always)]
    pub fn step(
        &mut self,
        gyr: &Vector3<f64>,
        acc: &Vector3<f64>,
        mag: Option<&[f64; 3]>,
        t: f64,
        zupt: bool,
        unaided: bool,
        s: &EskfSettings,
    ) -> Option<(State, Vector3<f64>)> {
        let prev = self.prev.replace((*gyr, *acc, t));
        let mut pred = None;
        if let Some((g0, a0, t0)) = prev {
            let dt = t - t0;
            let (xn, f) = mech(&self.x, &g0, &a0, acc, dt, s.gravity);
            transition::<N>(&self.x, &f, dt, s).propagate_mut(&mut self.p);
            self.x = xn;
            pred = Some((xn, f));
        }
        if zupt {
            updates(&mut self.x, &mut self.p, gyr, mag, s, self.mag_ref);
        } else if let (true, Some((_, _, t0))) = (unaided, prev) {
            let rv = s.unaided_noise * s.unaided_noise / (t - t0).max(1e-9);
            let mut dx = SVector::<f64, N>::zeros();
            let v = self.x.v;
            unit_updates3(&mut self.p, &mut dx, 3, [-v[0], -v[1], -v[2]], rv);
            inject(&mut self.x, &dx);
        }
        pred
    }

    /// Standard deviation of the position per axis, m.
    #[inline(always)]
    pub fn pos_sd(&self) -> [f64; 3] {
        let p = &self.p;
        [p[(0, 0)].max(0.0).sqrt(), p[(1, 1)].max(0.0).sqrt(), p[(2, 2)].max(0.0).sqrt()]
    }
}

/// The forward filter alone, its states not stored: `each(state, pos_sd)` sees every sample's
/// corrected state as it is formed, bit for bit what [`run`] without smoothing returns, so that
/// a caller writes only the outputs it keeps (a 9-state `State` is 128 bytes, the outputs
/// need 80; fresh pages cost more than the filter's arithmetic: `docs/position.md`, Speed).
pub fn run_each(
    inp: &Inputs<'_>,
    q0: Quaternion<f64>,
    s: &EskfSettings,
    each: impl FnMut(&State, [f64; 3]),
) -> Result<()> {
    s.check()?;
    if s.bias.is_some() {
        crate::simd::dispatch(Each::<15, _> { inp, q0, s, each })
    } else {
        crate::simd::dispatch(Each::<9, _> { inp, q0, s, each })
    }
    Ok(())
}

/// [`run_each`]'s loop under [`crate::simd::dispatch`], as [`Run`].
struct Each<'a, 'b, const N: usize, F> {
    inp: &'a Inputs<'b>,
    q0: Quaternion<f64>,
    s: &'a EskfSettings,
    each: F,
}

impl<const N: usize, F: FnMut(&State, [f64; 3])> crate::simd::Kernel for Each<'_, '_, N, F> {
    type Output = ();
    #[inline(always)]
    fn run<const FMA: bool>(self) {
        let mut each = self.each;
        forward_each::<N>(self.inp, self.q0, self.s, |f, _| each(&f.x, f.pos_sd()));
    }
}

#[inline(always)]
fn forward<const N: usize>(inp: &Inputs<'_>, q0: Quaternion<f64>, s: &EskfSettings, smooth: bool) -> Pass {
    let n = inp.acc.len();
    let mut states = Vec::with_capacity(n);
    let mut pos_sd = Vec::with_capacity(n);
    let mut store = Vec::with_capacity(if smooth { n * N * (N + 1) / 2 } else { 0 });
    let mut pred = Vec::with_capacity(if smooth { n } else { 0 });
    forward_each::<N>(inp, q0, s, |f, p| {
        states.push(f.x);
        pos_sd.push(f.pos_sd());
        if smooth {
            pack(&f.p, &mut store);
            pred.extend(p);
        }
    });
    Pass { states, pos_sd, store, pred }
}

/// The forward pass, `each(filter, mechanised state and mean specific force)` after every
/// sample.
#[inline(always)]
fn forward_each<const N: usize>(
    inp: &Inputs<'_>,
    q0: Quaternion<f64>,
    s: &EskfSettings,
    mut each: impl FnMut(&Forward<N>, Option<(State, Vector3<f64>)>),
) {
    let n = inp.acc.len();
    if n == 0 {
        return;
    }
    let mut f = Forward::<N>::new(q0, s);
    // Heading reference: the horizontal field at the start, seen with the initial attitude.
    f.mag_ref = match (s.heading, inp.mag) {
        (Some(_), Some(m)) => {
            m.iter().find(|r| r.iter().all(|v| v.is_finite())).map(|r| rotate_vec(&f.x.q, &Vector3::from(*r)))
        }
        _ => None,
    };
    for k in 0..n {
        let p = f.step(
            &inp.gyr[k],
            &inp.acc[k],
            inp.mag.map(|m| &m[k]),
            inp.t[k],
            inp.zupt[k],
            inp.unaided[k],
            s,
        );
        each(&f, p);
    }
}

/// `A⁻¹ b` by the Cholesky factor of `A` (its lower triangle read), `None` when the
/// factorisation fails: nalgebra's `A.cholesky()?.solve(b)` operation for operation (its
/// left-looking column updates, divisions and the solves' sums in its order, so the same bits:
/// tested), unrolled (nalgebra's generic column views run 1.6 k instructions at N = 9).
#[inline(always)]
fn cholesky_solve<const N: usize>(a: &SMatrix<f64, N, N>, b: &SVector<f64, N>) -> Option<SVector<f64, N>> {
    const { assert!(N <= 15, "unrolled up to 15 states") };
    // l[j][i] = L(i, j): by columns, as nalgebra stores it.
    let mut l = [[0.0; N]; N];
    unroll15!(j, {
        if j < N {
            unroll15!(i, {
                if j <= i && i < N {
                    let mut v = a[(i, j)];
                    unroll15!(k, {
                        if k < j {
                            v += -l[k][j] * l[k][i];
                        }
                    });
                    l[j][i] = v;
                }
            });
            let d = l[j][j];
            // nalgebra's test: zero, or no square root (negative or NaN).
            if d.is_nan() || d <= 0.0 {
                return None;
            }
            let d = d.sqrt();
            l[j][j] = d;
            unroll15!(i, {
                if j < i && i < N {
                    l[j][i] /= d;
                }
            });
        }
    });
    let mut x = *b;
    unroll15!(i, {
        if i < N {
            let c = x[i] / l[i][i];
            x[i] = c;
            unroll15!(r, {
                if i < r && r < N {
                    x[r] += -c * l[i][r];
                }
            });
        }
    });
    unroll15!(u, {
        if u < N {
            let i = N - 1 - u;
            // nalgebra's dot product of the rows below i: eight accumulators over a full group
            // of eight rows (at most one here), then one sum.
            let mut acc = [0.0; 8];
            let full = N - 1 - i >= 8;
            if full {
                unroll15!(w, {
                    if w < 8 {
                        acc[w] += l[i][i + 1 + w] * x[i + 1 + w];
                    }
                });
            }
            let mut dot = 0.0;
            unroll15!(w, {
                if w < 4 {
                    dot += acc[w] + acc[w + 4];
                }
            });
            unroll15!(r, {
                if i + 1 + if full { 8 } else { 0 } <= r && r < N {
                    dot += l[i][r] * x[r];
                }
            });
            x[i] = (x[i] - dot) / l[i][i];
        }
    });
    Some(x)
}

/// The RTS backward pass over a forward pass run with `smooth`.
fn backward<const N: usize>(inp: &Inputs<'_>, s: &EskfSettings, pass: &mut Pass) {
    let Pass { states, store, pred, .. } = pass;
    let n = states.len();
    if n > 1 {
        let m = N * (N + 1) / 2;
        for k in (0..n - 1).rev() {
            let xk = states[k];
            let pk = &store[k * m..(k + 1) * m];
            let dt = inp.t[k + 1] - inp.t[k];
            // The forward pass's mechanisation from k to k + 1, exactly as recomputing it would give.
            let (xm, f) = pred[k];
            let tr = transition::<N>(&xk, &f, dt, s);
            let mut pm = unpack::<N>(pk);
            tr.propagate_mut(&mut pm);
            let d = difference::<N>(&states[k + 1], &xm);
            // P⁻ is positive definite (the position noise floor); should rounding break that, a
            // relative jitter on the diagonal restores it, and failing that the step is skipped.
            let y = match cholesky_solve(&pm, &d) {
                Some(y) => y,
                None => {
                    let mut pj = pm;
                    for i in 0..N {
                        pj[(i, i)] += 1e-12 * pm[(i, i)].abs().max(1e-18);
                    }
                    match cholesky_solve(&pj, &d) {
                        Some(y) => y,
                        None => continue,
                    }
                }
            };
            let dk = packed_mul::<N>(pk, &tr.ft_mul(&y));
            if dk.iter().all(|v| v.is_finite()) {
                inject(&mut states[k], &dk);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dense<const N: usize>(t: &Trans<N>) -> SMatrix<f64, N, N> {
        let mut f = SMatrix::<f64, N, N>::identity();
        for i in 0..3 {
            f[(i, 3 + i)] = t.dt;
            for j in 0..3 {
                f[(3 + i, 6 + j)] = t.s3[(i, j)];
                if N == 15 {
                    f[(3 + i, 9 + j)] = t.rn[(i, j)];
                    f[(6 + i, 12 + j)] = t.rn[(i, j)];
                }
            }
        }
        f
    }

    fn check<const N: usize>(bias: bool) {
        let s = EskfSettings { bias: bias.then_some((1e-3, 1e-5)), ..Default::default() };
        let q = Quaternion::new(0.9, 0.1, -0.3, 0.2);
        let x = State {
            p: Vector3::zeros(),
            v: Vector3::zeros(),
            q: q / q.norm(),
            ba: Vector3::zeros(),
            bg: Vector3::zeros(),
        };
        let t = transition::<N>(&x, &Vector3::new(1.0, -2.0, 9.0), 0.01, &s);
        let a = SMatrix::<f64, N, N>::from_fn(|i, j| {
            ((i * 7 + j * 3) % 11) as f64 * 0.1 + if i == j { 2.0 } else { 0.0 }
        });
        let p = a * a.transpose();
        let f = dense(&t);
        let mut want = f * p * f.transpose();
        for i in 0..N {
            want[(i, i)] += t.q[i];
        }
        assert!((t.propagate(&p) - want).abs().max() < 1e-12);
        let y = SVector::<f64, N>::from_fn(|i, _| i as f64 - 3.0);
        assert!((t.ft_mul(&y) - f.transpose() * y).abs().max() < 1e-12);
    }

    fn fused_updates_are_three_single_ones<const N: usize>() {
        let a = SMatrix::<f64, N, N>::from_fn(|i, j| ((i * 5 + j * 7) % 13) as f64 * 0.07 - 0.3);
        let p0 = a * a.transpose() + SMatrix::<f64, N, N>::identity() * 0.01;
        for j in [3, N - 3] {
            let (mut p1, mut p3) = (p0, p0);
            let (mut d1, mut d3) = (SVector::<f64, N>::zeros(), SVector::<f64, N>::zeros());
            d1[0] = 0.25;
            d3[0] = 0.25;
            let res = [0.3, -1.7, 0.01];
            for (u, &x) in res.iter().enumerate() {
                unit_update(&mut p1, &mut d1, j + u, x, 1e-4);
            }
            unit_updates3(&mut p3, &mut d3, j, res, 1e-4);
            assert_eq!(p1, p3);
            assert_eq!(d1, d3);
            // An update the covariance cannot take is skipped by both.
            let mut bad = p0;
            bad[(j + 1, j + 1)] = f64::NAN;
            let (mut p1, mut p3) = (bad, bad);
            let (mut d1, mut d3) = (SVector::<f64, N>::zeros(), SVector::<f64, N>::zeros());
            for (u, &x) in res.iter().enumerate() {
                unit_update(&mut p1, &mut d1, j + u, x, 1e-4);
            }
            unit_updates3(&mut p3, &mut d3, j, res, 1e-4);
            assert_eq!(format!("{p1:?}{d1:?}"), format!("{p3:?}{d3:?}"));
        }
    }

    #[test]
    fn fused_zupt_updates_match_sequential_ones_bit_for_bit() {
        fused_updates_are_three_single_ones::<9>();
        fused_updates_are_three_single_ones::<15>();
    }

    /// Swinging inputs at 200 Hz with stances, and unaided swings near the end.
    struct Swings {
        t: Vec<f64>,
        gyr: Vec<Vector3<f64>>,
        acc: Vec<Vector3<f64>>,
        zupt: Vec<bool>,
        unaided: Vec<bool>,
    }

    impl Swings {
        fn new() -> Self {
            let n = 3000;
            let wave = |k: usize, f: f64| (k as f64 * f).sin();
            Swings {
                t: (0..n).map(|k| k as f64 / 200.0).collect(),
                gyr: (0..n).map(|k| Vector3::new(0.3 * wave(k, 0.05), 2.0 * wave(k, 0.031), 0.1)).collect(),
                acc: (0..n).map(|k| Vector3::new(wave(k, 0.07), 0.2, 9.81 + 2.0 * wave(k, 0.029))).collect(),
                zupt: (0..n).map(|k| k % 220 < 90).collect(),
                unaided: (0..n).map(|k| k > 2500 && k % 220 >= 90).collect(),
            }
        }

        fn inputs(&self) -> Inputs<'_> {
            Inputs {
                gyr: &self.gyr,
                acc: &self.acc,
                mag: None,
                t: &self.t,
                zupt: &self.zupt,
                unaided: &self.unaided,
            }
        }
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        use crate::simd::Kernel;
        let swings = Swings::new();
        let inp = swings.inputs();
        let q0 = Quaternion::new(0.9, 0.1, -0.3, 0.2);
        for bias in [false, true] {
            let s = EskfSettings { bias: bias.then_some((1e-3, 1e-5)), ..Default::default() };
            for smooth in [false, true] {
                let best = run(&inp, q0, &s, smooth).unwrap();
                let mut base = if bias {
                    Run::<15> { inp: &inp, q0, s: &s, smooth }.run::<false>()
                } else {
                    Run::<9> { inp: &inp, q0, s: &s, smooth }.run::<false>()
                };
                if smooth {
                    if bias {
                        backward::<15>(&inp, &s, &mut base)
                    } else {
                        backward::<9>(&inp, &s, &mut base)
                    }
                }
                assert_eq!(best.states, base.states);
                assert_eq!(best.pos_sd, base.pos_sd);
            }
        }
    }

    fn cholesky_solve_is_nalgebras<const N: usize>() {
        let mut rng = crate::test_rng::Xorshift(0x9e37_79b9_7f4a_7c15u64);
        // Uniform in [−0.5, 0.5).
        let mut next = move || 0.5 * rng.uniform();
        for trial in 0..2000 {
            let g = SMatrix::<f64, N, N>::from_fn(|_, _| next());
            // Well and badly conditioned, scaled over decades, and (some) not positive definite.
            let scale = 10f64.powi(trial % 13 - 6);
            let mut a = g * g.transpose() * scale;
            match trial % 5 {
                0 => a[(N - 1, N - 1)] = -a[(N - 1, N - 1)],
                1 => a[(2, 2)] = 0.0,
                2 => a += SMatrix::<f64, N, N>::identity() * (1e-9 * scale),
                _ => {}
            }
            // Garbage above the diagonal: both read the lower triangle only.
            a[(0, N - 1)] = next();
            let b = SVector::<f64, N>::from_fn(|_, _| next() * scale);
            let want = a.cholesky().map(|c| c.solve(&b));
            let got = cholesky_solve(&a, &b);
            assert_eq!(format!("{want:?}"), format!("{got:?}"), "trial {trial}");
        }
    }

    #[test]
    fn run_each_sees_the_states_run_returns() {
        let swings = Swings::new();
        let inp = swings.inputs();
        let q0 = Quaternion::new(0.9, 0.1, -0.3, 0.2);
        for bias in [false, true] {
            let s = EskfSettings { bias: bias.then_some((1e-3, 1e-5)), ..Default::default() };
            let want = run(&inp, q0, &s, false).unwrap();
            let (mut states, mut pos_sd) = (Vec::new(), Vec::new());
            run_each(&inp, q0, &s, |x, d| {
                states.push(*x);
                pos_sd.push(d);
            })
            .unwrap();
            assert_eq!(states, want.states);
            assert_eq!(pos_sd, want.pos_sd);
        }
    }

    #[test]
    fn packed_product_is_nalgebras() {
        let a = SMatrix::<f64, 15, 15>::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 0.13 - 0.4);
        let p = a * a.transpose() * (1.0 / 3.0);
        let v = SVector::<f64, 15>::from_fn(|i, _| (i as f64 * 0.7).sin() * 1e3);
        let mut s = Vec::new();
        pack(&p, &mut s);
        assert_eq!(packed_mul::<15>(&s, &v), p * v);
        let p9 = p.fixed_view::<9, 9>(3, 3).into_owned();
        let v9 = v.fixed_rows::<9>(2).into_owned();
        s.clear();
        pack(&p9, &mut s);
        assert_eq!(packed_mul::<9>(&s, &v9), p9 * v9);
    }

    #[test]
    fn cholesky_solve_matches_nalgebra_bit_for_bit() {
        cholesky_solve_is_nalgebras::<9>();
        cholesky_solve_is_nalgebras::<15>();
    }

    #[test]
    fn sparse_propagation_matches_the_dense_product() {
        check::<9>(false);
        check::<15>(true);
    }
}
