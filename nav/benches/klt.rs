//! The "Must reach" benchmarks of issue 2, on a 320×240 textured frame pair, one thread:
//! Shi–Tomasi selection of 50 features (target ≤ 1.0 ms median) and tracking those 50
//! features across the pair with 3 pyramid levels, gain/bias on, pyramid building of both
//! frames included (target ≤ 0.35 ms median).
//!
//! Each benchmark is measured twice: wall-clock time (criterion's default) and the
//! thread's CPU time (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`), which stays meaningful
//! when other processes share the cores.
//!
//! Run: `cargo bench -p qualnav --bench klt`

#[path = "../tests/klt_common/mod.rs"]
mod klt_common;

mod thread_cpu;

use criterion::measurement::{Measurement, WallTime};
use criterion::{Criterion, criterion_group, criterion_main};
use klt_common::Texture;
use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{Illumination, KltConfig, Point, select_features, track_features};
use std::hint::black_box;
use thread_cpu::ThreadCpuTime;

struct Setup {
    first: GrayImage,
    second: GrayImage,
    config: KltConfig,
    points: Vec<Point>,
}

fn setup() -> Setup {
    let texture = Texture::new(42);
    let first = texture.render(320, 240, 1.0, 0.0, |x, y| (x, y));
    let second = texture.render(320, 240, 1.0, 0.0, |x, y| (x - 1.3, y + 0.7));
    let config = KltConfig {
        pyramid_levels: 3,
        illumination: Illumination::GainBiasMoments,
        ..KltConfig::default()
    };
    let points: Vec<Point> = select_features(&Pyramid::new(&first, 1), &config, 50, &[])
        .iter()
        .map(|s| s.point)
        .collect();
    assert_eq!(points.len(), 50);
    Setup {
        first,
        second,
        config,
        points,
    }
}

fn run<M: Measurement + 'static>(c: &mut Criterion<M>, clock: &str, s: &Setup) {
    let config = &s.config;
    let base = Pyramid::new(&s.first, 1);
    c.bench_function(&format!("{clock}/select_50_320x240"), |b| {
        b.iter(|| select_features(black_box(&base), config, 50, &[]))
    });
    c.bench_function(
        &format!("{clock}/track_50_320x240_3_levels_gain_bias_with_pyramids"),
        |b| {
            b.iter(|| {
                let from = Pyramid::new(black_box(&s.first), 3);
                let to = Pyramid::new(black_box(&s.second), 3);
                track_features(config, &from, &to, &s.points, None)
            })
        },
    );
    let from = Pyramid::new(&s.first, 3);
    let to = Pyramid::new(&s.second, 3);
    c.bench_function(
        &format!("{clock}/track_50_320x240_3_levels_gain_bias_tracking_only"),
        |b| b.iter(|| track_features(config, black_box(&from), black_box(&to), &s.points, None)),
    );
    c.bench_function(&format!("{clock}/pyramid_320x240_3_levels"), |b| {
        b.iter(|| Pyramid::new(black_box(&s.first), 3))
    });
}

fn wall(c: &mut Criterion<WallTime>) {
    run(c, "wall", &setup());
}

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    run(c, "thread_cpu", &setup());
}

criterion_group!(wall_benches, wall);
criterion_group! {
    name = cpu_benches;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(wall_benches, cpu_benches);
