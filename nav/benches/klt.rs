//! The "Must reach" benchmarks of issue 2, on a 320×240 textured frame pair, one thread:
//! Shi–Tomasi selection of 50 features (target ≤ 1.0 ms median) and tracking those 50
//! features across the pair with 3 pyramid levels, gain/bias on, pyramid building of both
//! frames included (target ≤ 0.35 ms median).
//!
//! Run: `cargo bench -p qualnav --bench klt`

#[path = "../tests/klt_common/mod.rs"]
mod klt_common;

use criterion::{Criterion, criterion_group, criterion_main};
use klt_common::Texture;
use qualnav::image::Pyramid;
use qualnav::klt::{Illumination, KltConfig, Point, select_features, track_features};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let texture = Texture::new(42);
    let first = texture.render(320, 240, 1.0, 0.0, |x, y| (x, y));
    let second = texture.render(320, 240, 1.0, 0.0, |x, y| (x - 1.3, y + 0.7));
    let config = KltConfig {
        pyramid_levels: 3,
        illumination: Illumination::GainBiasMoments,
        ..KltConfig::default()
    };
    let base = Pyramid::new(&first, 1);
    c.bench_function("select_50_320x240", |b| {
        b.iter(|| select_features(black_box(&base), &config, 50, &[]))
    });
    let points: Vec<Point> = select_features(&base, &config, 50, &[])
        .iter()
        .map(|s| s.point)
        .collect();
    assert_eq!(points.len(), 50);
    c.bench_function("track_50_320x240_3_levels_gain_bias_with_pyramids", |b| {
        b.iter(|| {
            let from = Pyramid::new(black_box(&first), 3);
            let to = Pyramid::new(black_box(&second), 3);
            track_features(&config, &from, &to, &points, None)
        })
    });
    let from = Pyramid::new(&first, 3);
    let to = Pyramid::new(&second, 3);
    c.bench_function("track_50_320x240_3_levels_gain_bias_tracking_only", |b| {
        b.iter(|| track_features(&config, black_box(&from), black_box(&to), &points, None))
    });
    c.bench_function("pyramid_320x240_3_levels", |b| {
        b.iter(|| Pyramid::new(black_box(&first), 3))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
