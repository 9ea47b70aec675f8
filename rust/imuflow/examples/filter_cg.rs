//! Instructions per sample of the ComplementaryFilter and KalmanFilter drivers under callgrind
//! (the Rust-level counts in docs/simd.md), and a digest of their outputs to check that a
//! change keeps them bit for bit:
//!
//! ```text
//! cargo build --release -p imuflow --example filter_cg
//! valgrind --tool=callgrind target/release/examples/filter_cg run FILTER MODE N [FILE]
//! target/release/examples/filter_cg hash [FILE...]
//! ```
//!
//! `time` instead of `run` prints the best of 7 calls in ns/sample.
//! `FILTER` is `cf`, `kalman`, `madgwick`, `mahony`, `euler` or `gyro` (defaults), `MODE` `9d` or `6d`; `N` samples go through `filters::run`
//! (the driver the binding calls, dispatched as `IMUFLOW_SIMD` says). The difference of two `N`
//! gives the per-sample cost. The data are `benches/bench_filters.py`'s kind (a smooth rotation
//! with noise at 285.714 Hz), or `FILE`: raw little-endian f64 rows of gyr, acc, mag (9 per row,
//! rad/s, m/s², any unit) with the rate in the name after the last `@` (`trial@285.714.f64`),
//! e.g. a BROAD trial written by
//! `np.hstack([f["imu_gyr"], f["imu_acc"], f["imu_mag"]]).tofile("/tmp/07@285.7142857142857.f64")`.
//! `hash` prints a digest of quat, bias, flags, sigma and the final state per set-up (defaults,
//! gates off, 6D, NED, jittered timestamps, missing rows) for the built-in data and each file:
//! the CF and Kalman lines first, then the other filters' (defaults).
use imuflow::filters::{
    Complementary, ComplementarySettings, Dt, EulerComplementary, Filter, GyroIntegrator, Job, Kalman,
    KalmanSettings, Madgwick, Mahony, run,
};
use imuflow::orientation::Frame;
use std::hint::black_box;

mod common;

type Rows = Vec<[f64; 3]>;

/// The recording: gyr, acc, mag rows and the rate.
struct Data {
    gyr: Rows,
    acc: Rows,
    mag: Rows,
    rate: f64,
}

fn bench_data(n: usize) -> Data {
    let rows = common::bench_rows(n);
    Data {
        gyr: rows.iter().map(|r| r[0]).collect(),
        acc: rows.iter().map(|r| r[1]).collect(),
        mag: rows.iter().map(|r| r[2]).collect(),
        rate: 285.714,
    }
}

fn file_data(path: &str) -> Data {
    let bytes = std::fs::read(path).expect("a readable file");
    let v: Vec<f64> =
        bytes.chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))).collect();
    let rate = path.rsplit('@').next().and_then(|s| s.trim_end_matches(".f64").parse().ok());
    let row = |r: &[f64], k: usize| [r[k], r[k + 1], r[k + 2]];
    Data {
        gyr: v.chunks_exact(9).map(|r| row(r, 0)).collect(),
        acc: v.chunks_exact(9).map(|r| row(r, 3)).collect(),
        mag: v.chunks_exact(9).map(|r| row(r, 6)).collect(),
        rate: rate.expect("the rate after '@' in the file name"),
    }
}

/// FNV-1a over 64-bit words.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn add(&mut self, x: u64) {
        for b in x.to_le_bytes() {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn floats<'a>(&mut self, xs: impl IntoIterator<Item = &'a f64>) {
        for x in xs {
            self.add(x.to_bits());
        }
    }
}

fn digest<F: Filter>(mut f: F, d: &Data, mag: bool, frame: Frame, dt: Dt<'_>) -> String {
    let job = Job::new(&d.gyr, &d.acc, mag.then_some(&d.mag[..]), dt, None).expect("a valid job");
    let o = run(&mut f, &job, frame).expect("a run");
    let mut h = [Fnv(0xcbf2_9ce4_8422_2325); 4];
    h[0].floats(o.quat.iter().flatten());
    h[1].floats(o.bias.iter().flatten());
    o.flags.iter().for_each(|&x| h[2].add(u64::from(x)));
    h[2].floats(o.sigma.iter().flatten());
    // Debug prints each float's shortest round-trip decimal: equal text, equal bits.
    format!("{:?}", f.state()).bytes().for_each(|b| h[3].add(u64::from(b)));
    h.iter().map(|x| format!("{:016x}", x.0)).collect::<Vec<_>>().join(" ")
}

fn hash(d: &Data, name: &str) {
    let n = d.gyr.len();
    // Jittered spacing, and a copy with missing rows and a rest phase (as tests/test_filters_bitwise.py).
    let jitter: Vec<f64> = (0..n).map(|i| (1.0 + 0.2 * ((i * 7919) % 13) as f64 / 13.0) / d.rate).collect();
    let mut holes = Data { gyr: d.gyr.clone(), acc: d.acc.clone(), mag: d.mag.clone(), rate: d.rate };
    for i in (0..n).step_by(997) {
        holes.gyr[i] = [f64::NAN; 3];
        holes.acc[(i + 300) % n] = [f64::NAN; 3];
        holes.mag[(i + 600) % n] = [f64::NAN; 3];
    }
    for r in holes.gyr.iter_mut().skip(n / 3).take(n / 10) {
        *r = [0.003, -0.002, 0.001];
    }
    for r in holes.acc.iter_mut().skip(n / 3).take(n / 10) {
        *r = [0.1, 0.2, 9.8];
    }
    let fixed = Dt::Fixed(1.0 / d.rate);
    let cf_off = ComplementarySettings { mag_heading_gate: None, ..Default::default() };
    let cf_motion = ComplementarySettings { tau_bias_motion: Some(30.0), ..Default::default() };
    let k_off = KalmanSettings { mag_gate: None, ..Default::default() };
    let k_gate = KalmanSettings { acc_gate: Some(1.0), rest_detection: false, ..Default::default() };
    let cf = |s: &ComplementarySettings| Complementary::with_settings(s.clone()).unwrap();
    let k = |s: &KalmanSettings| Kalman::with_settings(s.clone()).unwrap();
    let (mut lines, mut others) = (Vec::new(), Vec::new());
    for (data, tag) in [(d, ""), (&holes, "+holes")] {
        for mag in [true, false] {
            let m = if mag { "9d" } else { "6d" };
            for (frame, fr) in [(Frame::Enu, "ENU"), (Frame::Ned, "NED")] {
                for (dt, dn) in [(fixed, "rate"), (Dt::PerSample(&jitter), "jitter")] {
                    let key = format!("{name}{tag}/{m}/{fr}/{dn}");
                    lines
                        .push(format!("cf/{key} {}", digest(Complementary::default(), data, mag, frame, dt)));
                    lines.push(format!("cf_off/{key} {}", digest(cf(&cf_off), data, mag, frame, dt)));
                    lines.push(format!("kalman/{key} {}", digest(Kalman::default(), data, mag, frame, dt)));
                    lines.push(format!("kalman_off/{key} {}", digest(k(&k_off), data, mag, frame, dt)));
                    if fr == "ENU" {
                        lines.push(format!(
                            "cf_motion/{key} {}",
                            digest(cf(&cf_motion), data, mag, frame, dt)
                        ));
                        lines.push(format!(
                            "kalman_accgate/{key} {}",
                            digest(k(&k_gate), data, mag, frame, dt)
                        ));
                    }
                    others.push(format!(
                        "madgwick/{key} {}",
                        digest(Madgwick::default(), data, mag, frame, dt)
                    ));
                    others.push(format!("mahony/{key} {}", digest(Mahony::default(), data, mag, frame, dt)));
                    others.push(format!(
                        "euler/{key} {}",
                        digest(EulerComplementary::default(), data, mag, frame, dt)
                    ));
                    others.push(format!(
                        "gyro/{key} {}",
                        digest(GyroIntegrator::default(), data, mag, frame, dt)
                    ));
                }
            }
        }
    }
    lines.append(&mut others);
    for l in lines {
        println!("{l}");
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    match a.get(1).map(String::as_str) {
        Some(what @ ("run" | "time")) => {
            let n: usize = a[4].parse().expect("N");
            let d = a.get(5).map_or_else(|| bench_data(n), |p| file_data(p));
            let n = n.min(d.gyr.len());
            let mag = match a[3].as_str() {
                "9d" => Some(&d.mag[..n]),
                "6d" => None,
                m => panic!("mode {m}: 9d or 6d"),
            };
            let job = Job::new(&d.gyr[..n], &d.acc[..n], mag, Dt::Fixed(1.0 / d.rate), None).expect("a job");
            fn go<F: Filter>(mut f: F, job: &Job<'_>) -> Option<usize> {
                black_box(run(&mut f, job, Frame::Enu).map(|o| o.quat.len()).ok())
            }
            let once = || match a[2].as_str() {
                "cf" => go(Complementary::default(), &job),
                "kalman" => go(Kalman::default(), &job),
                "madgwick" => go(Madgwick::default(), &job),
                "mahony" => go(Mahony::default(), &job),
                "euler" => go(EulerComplementary::default(), &job),
                "gyro" => go(GyroIntegrator::default(), &job),
                f => panic!("filter {f}: cf, kalman, madgwick, mahony, euler or gyro"),
            };
            if what == "run" {
                once();
            } else {
                // Best of 7 calls, ns/sample (wall clock: noise while other processes run).
                let best = (0..7)
                    .map(|_| {
                        let t0 = std::time::Instant::now();
                        once();
                        t0.elapsed().as_secs_f64()
                    })
                    .fold(f64::INFINITY, f64::min);
                println!("{:.1}", best / n as f64 * 1e9);
            }
        }
        Some("hash") => {
            hash(&bench_data(20_000), "bench");
            for p in &a[2..] {
                let name = p.rsplit('/').next().unwrap_or(p).split('@').next().unwrap_or(p);
                hash(&file_data(p), name);
            }
        }
        _ => eprintln!("usage: filter_cg run|time FILTER 9d|6d N [FILE] | filter_cg hash [FILE...]"),
    }
}
