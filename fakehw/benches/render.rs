//! One stereo pair rendered into preallocated buffers, on one core:
//! `cargo bench -p myoflow-fakehw --bench render`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use glam::DVec2;
use myoflow_fakehw::camera::{RenderOptions, Scene, StereoCalibration, StereoRenderer};

fn render(c: &mut Criterion) {
    // The target is per core: keep OpenCV's warp from fanning out to a thread pool.
    opencv::core::set_num_threads(1).expect("setting OpenCV to one thread");
    let calib = StereoCalibration::kengoro_head();
    let mut renderer =
        StereoRenderer::new(&calib, RenderOptions::default()).expect("building the renderer");
    let n = renderer.image_bytes();
    let (mut left, mut right) = (vec![0u8; n], vec![0u8; n]);
    let sharp = Scene::sample_forehand();
    let mut blurred = sharp;
    // ~4 m/s across the view at 0.6 m: 32 px of blur in the 8 ms exposure.
    blurred.racket_image_velocity_px_s = Some(DVec2::new(4000.0, -1500.0));

    let mut group = c.benchmark_group("render");
    group.bench_function("stereo_pair", |b| {
        b.iter(|| {
            renderer
                .render(black_box(&sharp), &mut left, &mut right)
                .expect("render")
        })
    });
    group.bench_function("stereo_pair_motion_blur", |b| {
        b.iter(|| {
            renderer
                .render(black_box(&blurred), &mut left, &mut right)
                .expect("render")
        })
    });
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
