//! Per-row cost of the arm's forward kinematics without Python (random quaternions, one
//! thread): `cargo run --release -p imuflow --example forward_speed [ROWS]`; `IMUFLOW_SIMD`
//! picks the path. Under `valgrind --tool=callgrind` it gives instructions per row.

use imuflow::kinematics::{Lengths, forward};
mod common;

use std::hint::black_box;
use std::time::Instant;

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(200_000);
    let runs: usize = std::env::args().nth(2).and_then(|a| a.parse().ok()).unwrap_or(20);
    let mut next = common::uniform();
    let mut quats = || -> Vec<[f64; 4]> { (0..n).map(|_| [next(), next(), next(), next()]).collect() };
    let (t, u, f, h) = (quats(), quats(), quats(), quats());
    imuflow::batch::set_num_threads(1).expect("one thread");
    let l = Lengths::default();
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let t0 = Instant::now();
        black_box(forward(&t, &u, &f, Some(black_box(&h)), &l, [0.0, 0.35, 0.18]).expect("finite rows"));
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!("forward kinematics ({}): {:.2} ns/row", imuflow::simd::level().name(), best / n as f64 * 1e9);
}
