//! Per-sample cost of `smooth::smooth` as the offline pipeline calls it (heading: 2 columns,
//! acceleration: 3; local lines, the kernel twice):
//! `cargo run --release -p imuflow --example smooth_speed`.

use imuflow::smooth::smooth;
use std::hint::black_box;
use std::time::Instant;

fn main() {
    let n = 50_000;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.0035).collect();
    let w = vec![1.0; n];
    for cols in [2, 3] {
        let x: Vec<f64> = (0..n * cols).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut best = f64::INFINITY;
        for _ in 0..std::env::var("REPS").ok().and_then(|v| v.parse().ok()).unwrap_or(30) {
            let t0 = Instant::now();
            black_box(smooth(&x, cols, &w, &t, 9.0, 2, 1).unwrap());
            best = best.min(t0.elapsed().as_secs_f64());
        }
        println!("smooth, {cols} columns, order 2, lines{:8.1} ns/sample", best / n as f64 * 1e9);
    }
}
