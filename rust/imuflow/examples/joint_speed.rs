//! Per-row cost of `joint_angles` without Python (random unit quaternion pairs, one thread):
//! `cargo run --release -p imuflow --example joint_speed [ROWS] [RUNS] [JOINT] [SIDE] [TOL]`
//! (JOINT `shoulder`, `elbow` or `both`, the default, alternating; SIDE `right` or `left`; TOL
//! the gimbal tolerance in degrees, by default Python's 5°);
//! `IMUFLOW_SIMD` picks the path. Under `valgrind --tool=callgrind` it gives instructions per
//! row (the difference of two row counts).

use imuflow::kinematics::joints::{Joint, Side, joint_angles};
mod common;

use std::hint::black_box;
use std::time::Instant;

fn main() {
    let arg = |k: usize| std::env::args().nth(k);
    let n: usize = arg(1).and_then(|a| a.parse().ok()).unwrap_or(200_000);
    let runs: usize = arg(2).and_then(|a| a.parse().ok()).unwrap_or(20);
    let joints: Vec<Joint> = match arg(3).as_deref() {
        None | Some("both") => vec![Joint::Shoulder, Joint::Elbow],
        Some(j) => vec![Joint::parse(j).expect("a joint")],
    };
    let side = Side::parse(arg(4).as_deref().unwrap_or("right")).expect("a side");
    let tol = arg(5).and_then(|a| a.parse::<f64>().ok()).unwrap_or(5.0).to_radians();
    let mut next = common::uniform();
    let mut quats = || -> Vec<[f64; 4]> {
        (0..n)
            .map(|_| {
                let r = [next(), next(), next(), next()];
                let m = r.iter().map(|x| x * x).sum::<f64>().sqrt();
                r.map(|x| x / m)
            })
            .collect()
    };
    let (p, d) = (quats(), quats());
    imuflow::batch::set_num_threads(1).expect("one thread");
    let mut best = vec![f64::INFINITY; joints.len()];
    for _ in 0..runs {
        // Alternating, so that both joints see the same state of the machine.
        for (j, joint) in joints.iter().enumerate() {
            let t0 = Instant::now();
            black_box(joint_angles(*joint, side, black_box(&p), &d, tol).expect("finite rows"));
            best[j] = best[j].min(t0.elapsed().as_secs_f64());
        }
    }
    for (j, joint) in joints.iter().enumerate() {
        let level = imuflow::simd::level().name();
        println!("joint_angles {joint:?} {side:?} ({level}): {:.2} ns/row", best[j] / n as f64 * 1e9);
    }
}
