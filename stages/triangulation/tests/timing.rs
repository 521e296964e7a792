//! Per-frame cost of `Triangulator::step`, for the report; asserts nothing about time.
//!
//! `cargo test --release -p myoflow-triangulation --test timing -- --ignored --nocapture`

mod common;

use std::time::{Duration, Instant};

use common::*;
use myoflow_model::Motion;
use myoflow_schema::Targets;
use myoflow_triangulation::{Clock, PartCosts, Search};

/// Monotonic ns since the first call: the clock the triangulator's part costs are read with.
fn now_ns() -> u64 {
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_nanos() as u64
}

fn percentile(v: &mut [Duration], p: f64) -> Duration {
    v.sort();
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn run(threads: i32) {
    opencv::core::set_num_threads(threads).expect("OpenCV threads");
    let mut fx = Fixture::new(3);
    let robot = fx.robot.clone();
    let motion = Motion::load(workspace_path("config/motions/forehand.toml"), &robot).unwrap();
    let mut q = vec![0.0; robot.dof()];
    // The swing at 30 fps from well before to after the hit, twice over.
    let frames: Vec<_> = (0..2)
        .flat_map(|_| (0..45).map(|i| 0.8 + f64::from(i) / 30.0))
        .map(|t| {
            motion.sample(t, &mut q);
            scene_at(&robot, &q, CORK).0
        })
        .collect();
    let mut tri = fx.triangulator();
    tri.set_clock(Clock::new(now_ns));
    let mut out = Targets::default();
    let (mut window, mut full, mut first) = (Vec::new(), Vec::new(), None);
    let mut parts: [[Vec<Duration>; 4]; 2] = Default::default();
    for scene in &frames {
        let h = fx.render(scene);
        let t0 = Instant::now();
        tri.step(&h, &fx.left, &fx.right, &mut out).unwrap();
        let dt = t0.elapsed();
        let r = tri.last_report();
        if first.is_none() {
            first = Some(dt);
            continue;
        }
        let all_window = r
            .marker_search
            .iter()
            .chain(&r.shuttle_search)
            .all(|s| *s == Search::Window);
        let costs = r.costs.as_array().map(Duration::from_nanos);
        let kind = usize::from(!all_window);
        for (v, c) in parts[kind].iter_mut().zip(costs) {
            v.push(c);
        }
        if all_window {
            window.push(dt);
        } else {
            full.push(dt);
        }
    }
    let first = first.unwrap_or_default();
    println!(
        "OpenCV threads {threads}: first frame (whole left image, right along the band) {:.2} ms",
        first.as_secs_f64() * 1e3
    );
    for (kind, (name, v)) in [
        ("tracking (marker and cork in windows)", &mut window),
        (
            "a band or full-frame search (marker facing away or lost)",
            &mut full,
        ),
    ]
    .into_iter()
    .enumerate()
    {
        if v.is_empty() {
            continue;
        }
        let p50s: Vec<String> = PartCosts::NAMES
            .iter()
            .zip(&mut parts[kind])
            .map(|(n, p)| format!("{n} {:.2}", percentile(p, 0.5).as_secs_f64() * 1e3))
            .collect();
        println!("    parts p50, ms: {}", p50s.join(", "));
        let n = v.len();
        println!(
            "  {name}: {n} frames, p50 {:.2} ms, p90 {:.2} ms, max {:.2} ms",
            percentile(v, 0.5).as_secs_f64() * 1e3,
            percentile(v, 0.9).as_secs_f64() * 1e3,
            percentile(v, 1.0).as_secs_f64() * 1e3,
        );
    }
}

#[test]
#[ignore = "measurement for the report; run in release with --nocapture"]
fn per_frame_time() {
    run(1);
    run(2);
}
