//! Which instruction set the vectorised kernels use: detected once at run time, and forced to a
//! lower level with the environment variable `IMUFLOW_SIMD` or [`set_level`].
//!
//! One wheel runs on every CPU of its architecture: kernels are compiled for several instruction
//! sets (`#[target_feature]` copies) and [`level`] picks one per call. `scalar` selects the
//! portable reference path everywhere, so the test suite can run on it (`IMUFLOW_SIMD=scalar`).
//! A request above what the CPU supports is lowered to what it supports, never trusted.

use std::sync::atomic::{AtomicU8, Ordering};

/// An instruction-set level, ordered from the portable path upwards.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Level {
    /// The portable scalar code: the reference every other level is tested against.
    Scalar = 1,
    /// SSE2 on x86-64 or NEON on aarch64: the architecture's baseline vectors.
    Baseline = 2,
    /// AVX2 with FMA (x86-64).
    Avx2 = 3,
    /// AVX-512 F/DQ/VL, with AVX2 and FMA (x86-64).
    Avx512 = 4,
}

impl Level {
    /// The level's name, as `IMUFLOW_SIMD` and Python spell it.
    pub fn name(self) -> &'static str {
        match self {
            Level::Scalar => "scalar",
            Level::Baseline => "baseline",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// The level named `name` (`"auto"` is the best the CPU supports).
    pub fn parse(name: &str) -> crate::Result<Level> {
        match name.trim().to_ascii_lowercase().as_str() {
            "scalar" => Ok(Level::Scalar),
            "baseline" | "sse2" | "neon" => Ok(Level::Baseline),
            "avx2" => Ok(Level::Avx2),
            "avx512" => Ok(Level::Avx512),
            "auto" | "" => Ok(detected()),
            other => Err(crate::Error::Value {
                arg: "level",
                msg: format!(
                    "expected one of 'auto', 'scalar', 'baseline', 'avx2', 'avx512', got {other:?}."
                ),
            }),
        }
    }

    fn from_u8(v: u8) -> Level {
        match v {
            1 => Level::Scalar,
            2 => Level::Baseline,
            3 => Level::Avx2,
            _ => Level::Avx512,
        }
    }
}

/// The best level this CPU supports.
pub fn detected() -> Level {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
        {
            return Level::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            return Level::Avx2;
        }
        Level::Baseline
    }
    #[cfg(target_arch = "aarch64")]
    {
        Level::Baseline
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        Level::Scalar
    }
}

/// 0 until the first call to [`level`] or [`set_level`].
static CURRENT: AtomicU8 = AtomicU8::new(0);

/// The level kernels use now: `IMUFLOW_SIMD` (read once) or [`set_level`], capped at [`detected`].
pub fn level() -> Level {
    match CURRENT.load(Ordering::Relaxed) {
        0 => {
            let wanted = std::env::var("IMUFLOW_SIMD").ok().and_then(|s| Level::parse(&s).ok());
            let l = wanted.map_or(detected(), |w| w.min(detected()));
            CURRENT.store(l as u8, Ordering::Relaxed);
            l
        }
        v => Level::from_u8(v),
    }
}

/// Use at most `wanted` from now on (capped at what the CPU supports); returns the level set.
pub fn set_level(wanted: Level) -> Level {
    let l = wanted.min(detected());
    CURRENT.store(l as u8, Ordering::Relaxed);
    l
}

/// A hot loop compiled once per instruction set: [`dispatch`] runs it with `FMA = true` inside an
/// AVX2+FMA `#[target_feature]` function where the CPU allows (and [`level`] permits), else with
/// `FMA = false` for the architecture's baseline vectors. The whole loop must live in `run` (and
/// its helpers be `#[inline(always)]`), so that the feature covers it and values stay in registers.
pub trait Kernel {
    /// What the loop returns.
    type Output;
    /// The loop; `FMA` says whether fused multiply-adds are native (see [`fmadd`]).
    fn run<const FMA: bool>(self) -> Self::Output;
}

/// Runs `k` on the best path allowed: the only place in the crate that enters a
/// `#[target_feature]` function for the rotation kernels.
#[allow(unsafe_code)] // Calling a `target_feature` function; the feature is checked first.
#[inline]
pub fn dispatch<K: Kernel>(k: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    if level() >= Level::Avx2 {
        // SAFETY: `level` never exceeds `detected`, which checked AVX2 and FMA on this CPU
        // (for `Avx512` too).
        return unsafe { run_avx2(k) };
    }
    k.run::<false>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn run_avx2<K: Kernel>(k: K) -> K::Output {
    k.run::<true>()
}

/// `a·b + c`: one fused instruction on the FMA path, a multiply and an add elsewhere (where
/// `mul_add` would call the slow software `fma`).
#[inline(always)]
pub fn fmadd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// `N` `f64` lanes (structure of arrays: one value of each of `N` rows). Every operation is a
/// loop over the lanes with no branch, which the compiler turns into vector instructions:
/// [`F4`] is one `ymm` on the AVX2 path and two `xmm` on the SSE2 baseline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct F<const N: usize>(pub [f64; N]);

/// A lane mask (a vector of all-ones/all-zero lanes once vectorised; as `bool`s the selects are
/// blends, which the vectoriser handles better than bitwise selects on integer lanes).
#[derive(Clone, Copy, Debug)]
pub struct M<const N: usize>(pub [bool; N]);

/// Four lanes (one `ymm` register).
pub type F4 = F<4>;
/// The mask of [`F4`].
pub type M4 = M<4>;

impl<const N: usize> F<N> {
    /// Every lane `x`.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        F([x; N])
    }
    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        F(std::array::from_fn(|i| f(self.0[i])))
    }
    #[inline(always)]
    fn zip(self, b: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        F(std::array::from_fn(|i| f(self.0[i], b.0[i])))
    }
    #[inline(always)]
    fn test(self, b: Self, f: impl Fn(f64, f64) -> bool) -> M<N> {
        M(std::array::from_fn(|i| f(self.0[i], b.0[i])))
    }
    /// Lane-wise `|x|`.
    #[inline(always)]
    pub fn abs(self) -> Self {
        self.map(f64::abs)
    }
    /// Lane-wise square root.
    #[inline(always)]
    pub fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }
    /// `self·b + c` (fused where the path has FMA).
    #[inline(always)]
    pub fn fmadd<const FMA: bool>(self, b: Self, c: Self) -> Self {
        F(std::array::from_fn(|i| fmadd::<FMA>(self.0[i], b.0[i], c.0[i])))
    }
    /// Lane-wise minimum (`b` where either is NaN).
    #[inline(always)]
    pub fn min(self, b: Self) -> Self {
        self.zip(b, |x, y| if x < y { x } else { y })
    }
    /// Lane-wise `self < b`.
    #[inline(always)]
    pub fn lt(self, b: Self) -> M<N> {
        self.test(b, |x, y| x < y)
    }
    /// Lane-wise `self <= b`.
    #[inline(always)]
    pub fn le(self, b: Self) -> M<N> {
        self.test(b, |x, y| x <= y)
    }
    /// Lane-wise `self == b`.
    #[inline(always)]
    pub fn eq(self, b: Self) -> M<N> {
        self.test(b, |x, y| x == y)
    }
    /// Lanes whose sign bit is set (−0.0 included).
    #[inline(always)]
    pub fn negative(self) -> M<N> {
        M(std::array::from_fn(|i| self.0[i].is_sign_negative()))
    }
    /// `|self|` with the sign of `s`.
    #[inline(always)]
    pub fn copysign(self, s: Self) -> Self {
        self.zip(s, f64::copysign)
    }
}

impl<const N: usize> M<N> {
    /// `a` where the mask is set, else `b` (a blend, no branch).
    #[inline(always)]
    pub fn select(self, a: F<N>, b: F<N>) -> F<N> {
        F(std::array::from_fn(|i| if self.0[i] { a.0[i] } else { b.0[i] }))
    }
    /// Lane-wise or.
    #[inline(always)]
    pub fn or(self, b: Self) -> Self {
        M(std::array::from_fn(|i| self.0[i] | b.0[i]))
    }
    /// Lane-wise and.
    #[inline(always)]
    pub fn and(self, b: Self) -> Self {
        M(std::array::from_fn(|i| self.0[i] & b.0[i]))
    }
    /// How many lanes are set.
    #[inline(always)]
    pub fn count(self) -> usize {
        self.0.iter().map(|m| usize::from(*m)).sum()
    }
    /// Whether any lane is set.
    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.iter().fold(false, |a, m| a | m)
    }
}

macro_rules! binop {
    ($tr:ident, $m:ident, $op:tt) => {
        impl<const N: usize> std::ops::$tr for F<N> {
            type Output = Self;
            #[inline(always)]
            fn $m(self, b: Self) -> Self {
                self.zip(b, |x, y| x $op y)
            }
        }
    };
}
binop!(Add, add, +);
binop!(Sub, sub, -);
binop!(Mul, mul, *);
binop!(Div, div, /);

impl<const N: usize> std::ops::Neg for F<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|x| -x)
    }
}

/// Serialises the tests that change the level (it is global).
#[cfg(test)]
static LEVEL_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Holds the level steady (no test's [`on_each_level`] changes it) while the guard lives, for
/// tests that compare the results of several dispatched calls bit for bit.
#[cfg(test)]
pub(crate) fn hold_level() -> std::sync::MutexGuard<'static, ()> {
    LEVEL_LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// `f()` on the baseline, on AVX2 (where the CPU has it) and on the best level of this CPU
/// (dispatched kernels run on each instruction set), for tests; the level is restored afterwards.
#[cfg(test)]
pub(crate) fn on_each_level<R>(f: impl Fn() -> R) -> Vec<R> {
    let _guard = hold_level();
    let before = level();
    let out = [Level::Baseline, Level::Avx2.min(detected()), detected()].map(|l| {
        set_level(l);
        f()
    });
    set_level(before);
    out.into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_level_is_never_above_the_cpu() {
        let _guard = LEVEL_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        let before = level();
        assert_eq!(set_level(Level::Avx512), detected());
        assert_eq!(set_level(Level::Scalar), Level::Scalar);
        assert_eq!(level(), Level::Scalar);
        set_level(before);
    }

    #[test]
    fn names_parse_back() {
        for l in [Level::Scalar, Level::Baseline, Level::Avx2, Level::Avx512] {
            assert_eq!(Level::parse(l.name()).unwrap(), l);
        }
        assert_eq!(Level::parse("auto").unwrap(), detected());
        assert!(Level::parse("mmx").is_err());
    }
}
