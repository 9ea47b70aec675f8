//! What the speed examples share.

/// Uniform numbers in [−0.5, 0.5) from xorshift64 (G. Marsaglia, "Xorshift RNGs", J. Stat.
/// Softw. 8(14), 2003), the same sequence in every example.
#[allow(dead_code)] // not every example uses it
pub fn uniform() -> impl FnMut() -> f64 {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// `benches/bench_filters.py`'s kind of recording: a smooth rotation with noise at 285.714 Hz
/// (the noise matters: the rejection and rest logic branch on it), as gyr, acc, mag rows.
#[allow(dead_code)] // not every example uses it
pub fn bench_rows(n: usize) -> Vec<[[f64; 3]; 3]> {
    let mut next = uniform();
    let mut noise = move |s: f64| {
        // Sum of four uniforms: roughly normal, standard deviation `s`.
        let mut u = 0.0;
        for _ in 0..4 {
            u += next();
        }
        u * s * 3f64.sqrt()
    };
    (0..n)
        .map(|i| {
            let t = i as f64 / 285.714;
            let w = |k: f64| (0.7 * t + k).sin() + 0.3 * (2.3 * t + 2.0 * k).sin() + 0.005;
            let g = [w(0.0) + noise(0.01), w(1.0) + noise(0.01), w(2.0) + noise(0.01)];
            let a = [noise(0.3), noise(0.3), 9.81 + noise(0.3)];
            let m = [noise(1.0), 20.0 + noise(1.0), -40.0 + noise(1.0)];
            [g, a, m]
        })
        .collect()
}
