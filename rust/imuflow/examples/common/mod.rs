//! What the speed examples share.

/// Uniform numbers in [−0.5, 0.5) from xorshift64 (G. Marsaglia, "Xorshift RNGs", J. Stat.
/// Softw. 8(14), 2003), the same sequence in every example.
pub fn uniform() -> impl FnMut() -> f64 {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}
