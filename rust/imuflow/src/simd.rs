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
    /// AVX-512 F/DQ/VL (x86-64).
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
        // SAFETY: `level` never exceeds `detected`, which checked AVX2 and FMA on this CPU.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_level_is_never_above_the_cpu() {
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
