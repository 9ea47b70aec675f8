//! Per-sample cost of the filters' core loops, without Python or output allocation:
//! `cargo run --release -p imuflow --example filter_speed [NAME]`.

use imuflow::filters::{Complementary, Dt, Filter, GyroIntegrator, Job, Kalman, Madgwick, Mahony, run};
use imuflow::orientation::Frame;
use nalgebra::Vector3;
use std::hint::black_box;

mod common;
use std::time::Instant;

fn data(n: usize) -> Vec<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
    let v = Vector3::from;
    common::bench_rows(n).into_iter().map(|[g, a, m]| (v(g), v(a), v(m))).collect()
}

/// Whether the optional command-line argument selects `name` (for `perf record`).
fn selected(name: &str) -> bool {
    std::env::args().nth(1).is_none_or(|only| name.contains(&only))
}

/// Prints the best of nine runs of `body` over `n` samples, in ns/sample.
fn report(name: &str, n: usize, mut body: impl FnMut()) {
    let mut best = f64::INFINITY;
    for _ in 0..9 {
        let t0 = Instant::now();
        body();
        best = best.min(t0.elapsed().as_secs_f64());
    }
    println!("{name:<28}{:8.1} ns/sample", best / n as f64 * 1e9);
}

type Data = [(Vector3<f64>, Vector3<f64>, Vector3<f64>)];

/// The update loop alone, one sample at a time.
fn time<F: Filter>(name: &str, f: F, d: &Data, mag: bool) {
    if !selected(name) {
        return;
    }
    report(name, d.len(), || {
        let mut g = f.clone();
        for (w, a, m) in d {
            black_box(g.update(w, a, if mag { Some(m) } else { None }, 0.0035));
            black_box(g.quat());
        }
    });
}

/// The whole driver (`filters::run`: input checks, frame conversion, output vectors), as the
/// Python binding calls it.
fn time_run<F: Filter>(name: &str, f: F, d: &Data) {
    if !selected(name) {
        return;
    }
    let gyr: Vec<[f64; 3]> = d.iter().map(|x| x.0.into()).collect();
    let acc: Vec<[f64; 3]> = d.iter().map(|x| x.1.into()).collect();
    let mag: Vec<[f64; 3]> = d.iter().map(|x| x.2.into()).collect();
    let job = Job::new(&gyr, &acc, Some(&mag), Dt::Fixed(0.0035), None).expect("a valid job");
    report(name, d.len(), || {
        let mut g = f.clone();
        black_box(run(&mut g, &job, Frame::Enu).map(|o| o.quat.len()).ok());
    });
}

/// The update loop writing the three outputs in place (what the driver adds on top of it is
/// its checks and per-sample dispatch).
fn time_out<F: Filter>(name: &str, f: F, d: &Data) {
    if !selected(name) {
        return;
    }
    report(name, d.len(), || {
        let mut g = f.clone();
        let mut q = vec![[0.0; 4]; d.len()];
        let mut b = vec![[0.0; 3]; d.len()];
        let mut fl = vec![0u8; d.len()];
        for (((w, a, m), (q, b)), fl) in d.iter().zip(q.iter_mut().zip(&mut b)).zip(&mut fl) {
            *fl = g.update(w, a, Some(m), 0.0035);
            let x = g.quat();
            *q = [x.w, x.i, x.j, x.k];
            let y = g.bias();
            *b = [y.x, y.y, y.z];
        }
        black_box((&q, &b, &fl));
    });
}

fn main() {
    let d = data(1_000_000);
    time("GyroIntegrator", GyroIntegrator::default(), &d, false);
    time("Complementary 9D", Complementary::default(), &d, true);
    time("Complementary 6D", Complementary::default(), &d, false);
    time("Madgwick 9D", Madgwick::default(), &d, true);
    time("Mahony 9D", Mahony::default(), &d, true);
    time("Kalman 9D", Kalman::default(), &d, true);
    time_run("run: Complementary 9D", Complementary::default(), &d);
    time_out("out: Complementary 9D", Complementary::default(), &d);
    time_out("out: Mahony 9D", Mahony::default(), &d);
    time_run("run: Mahony 9D", Mahony::default(), &d);
    time_run("run: Kalman 9D", Kalman::default(), &d);
}
