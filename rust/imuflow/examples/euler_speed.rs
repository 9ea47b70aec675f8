//! Per-row cost of `to_euler` without Python (random unit quaternions, one thread):
//! `cargo run --release -p imuflow --example euler_speed [ROWS]`; `IMUFLOW_SIMD` picks the path.

use imuflow::rotation::{Sequence, to_euler};
mod common;

use std::hint::black_box;
use std::time::Instant;

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(200_000);
    let mut next = common::uniform();
    let q: Vec<[f64; 4]> = (0..n)
        .map(|_| {
            let r = [next(), next(), next(), next()];
            let m = r.iter().map(|x| x * x).sum::<f64>().sqrt();
            r.map(|x| x / m)
        })
        .collect();
    imuflow::batch::set_num_threads(1).expect("one thread");
    let zyx = Sequence::parse("ZYX").expect("a sequence");
    let mut best = f64::INFINITY;
    for _ in 0..40 {
        let t0 = Instant::now();
        black_box(to_euler(&zyx, black_box(&q)).expect("finite rows"));
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!("to_euler ZYX ({}): {:.2} ns/row", imuflow::simd::level().name(), best / n as f64 * 1e9);
}
