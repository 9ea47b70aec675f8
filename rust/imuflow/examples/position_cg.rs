//! Instructions per sample of the position pipeline under callgrind (the Rust-level counts in
//! docs/position.md): `cargo build --release -p imuflow --example position_cg`, then
//! `valgrind --tool=callgrind target/release/examples/position_cg N what` with `what` one of
//! fwd, rts, adaptive, fixed (`stride_periods: None`), shoe, stream; the difference of two N gives the per-sample cost.
use imuflow::position::{self, Detector, DetectorKind, TrackSettings, Tracker};
use imuflow::simulate::{self, Frame, ImuErrors, MagneticField, walking};
use std::hint::black_box;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: usize = a[1].parse().unwrap();
    let what = a[2].as_str();
    let w = walking::walking(&walking::WalkSettings { strides: 120_000 / 220 + 10, ..Default::default() })
        .unwrap();
    let sim =
        simulate::simulate(&w.motion, Frame::Enu, 9.81, &MagneticField::default(), &ImuErrors::mems(), 1)
            .unwrap();
    let (g, ac) = (&sim.gyr[..n], &sim.acc[..n]);
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 200.0).collect();
    match what {
        "fwd" | "rts" => {
            let s = TrackSettings { smooth: what == "rts", ..Default::default() };
            let r = position::track(g, ac, None, Some(200.0), None, None, None, None, &s).unwrap();
            black_box(&r.pos);
        }
        "adaptive" | "shoe" | "fixed" => {
            let d = Detector {
                kind: if what == "shoe" { DetectorKind::Shoe } else { DetectorKind::Adaptive },
                stride_periods: if what == "fixed" { None } else { Detector::default().stride_periods },
                ..Default::default()
            };
            black_box(position::detect(g, ac, &t, &d).unwrap().mask);
        }
        _ => {
            let mut tr =
                Tracker::new(&TrackSettings { smooth: false, ..Default::default() }, Some(200.0), None)
                    .unwrap();
            for k in (0..n).step_by(1000) {
                black_box(tr.update(&g[k..(k + 1000).min(n)], &ac[k..(k + 1000).min(n)], None).unwrap().pos);
            }
            black_box(tr.finish().unwrap().pos);
        }
    }
}
