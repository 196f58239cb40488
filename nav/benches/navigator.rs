//! One `Replayer` step and one `Teacher` step on 320×240 frames with 50 features, single
//! thread (issue 3's "Must reach": ≤ 0.5 ms median each). The frames come from the test
//! corridor generator. A mid-segment step (pyramid + tracking + vote) is what runs on
//! almost every frame; the segment-start steps (selection, patch acquisition) run once
//! per 0.8 s segment and are measured separately for the record.
//!
//! Each step is measured twice: wall-clock time (criterion's default) and the thread's CPU
//! time (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, the `cpu/` group), which stays
//! meaningful when other processes share the cores.
//!
//! Run: `cargo bench -p qualnav --bench navigator`

#[path = "../tests/support/mod.rs"]
mod support;
mod thread_cpu;

use std::hint::black_box;

use criterion::measurement::Measurement;
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use qualnav::replay::{ReplayConfig, Replayer};
use qualnav::teach::{TeachConfig, Teacher};
use support::*;
use thread_cpu::ThreadCpuTime;

fn wall(c: &mut Criterion) {
    benches(c, "");
}

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    benches(c, "cpu/");
}

fn benches<M: Measurement + 'static>(c: &mut Criterion<M>, prefix: &str) {
    let scene = Scene::default();
    let frames = replay_frames(&scene, 0.0, 0.0, 1);
    // Teach with a few spare features, then keep exactly 50 survivors per segment.
    let mut teacher = Teacher::new(TeachConfig {
        max_features: 80,
        ..TeachConfig::default()
    })
    .unwrap();
    for f in &frames[..TAUGHT_FRAMES] {
        teacher.step(f).unwrap();
    }
    let mut route = teacher.finish().unwrap();
    for seg in &mut route.segments {
        seg.features.truncate(50);
    }
    // The measured steps are in segments 0 and 1.
    for seg in &route.segments[..2] {
        assert_eq!(seg.features.len(), 50, "survivors");
    }

    // Replayer positioned mid-segment 1, all 50 features tracked.
    let mut replayer = Replayer::new(route, ReplayConfig::default()).unwrap();
    let k = 36;
    for f in &frames[..k] {
        replayer.step(f).unwrap();
    }
    let tracked = replayer.clone().step(&frames[k]).unwrap().tracked;
    assert!(tracked >= 48, "{tracked} tracked");
    c.bench_function(
        &format!("{prefix}replayer_step_mid_segment_320x240_50_features"),
        |b| {
            b.iter_batched(
                || replayer.clone(),
                |mut r| black_box(r.step(black_box(&frames[k])).unwrap()),
                BatchSize::SmallInput,
            )
        },
    );

    // Replayer at the frame where it detects milestone 0 and acquires segment 1.
    let mut at_start = Replayer::new(replayer.route().clone(), ReplayConfig::default()).unwrap();
    let detect = 26;
    for f in &frames[..detect] {
        at_start.step(f).unwrap();
    }
    assert!(at_start.clone().step(&frames[detect]).unwrap().acquired);
    c.bench_function(
        &format!("{prefix}replayer_step_segment_start_acquire_50_patches"),
        |b| {
            b.iter_batched(
                || at_start.clone(),
                |mut r| black_box(r.step(black_box(&frames[detect])).unwrap()),
                BatchSize::SmallInput,
            )
        },
    );

    // Teacher mid-segment: 50 features tracked frame to frame.
    let mut teacher = Teacher::new(TeachConfig::default()).unwrap();
    for f in &frames[..k] {
        teacher.step(f).unwrap();
    }
    c.bench_function(
        &format!("{prefix}teacher_step_mid_segment_320x240_50_features"),
        |b| {
            b.iter_batched(
                || teacher.clone(),
                |mut t| black_box(t.step(black_box(&frames[k])).unwrap()),
                BatchSize::SmallInput,
            )
        },
    );

    // Teacher at a milestone: closes the segment and selects 50 new features.
    let mut teacher = Teacher::new(TeachConfig::default()).unwrap();
    for f in &frames[..48] {
        teacher.step(f).unwrap();
    }
    c.bench_function(
        &format!("{prefix}teacher_step_milestone_select_50_features"),
        |b| {
            b.iter_batched(
                || teacher.clone(),
                |mut t| black_box(t.step(black_box(&frames[48])).unwrap()),
                BatchSize::SmallInput,
            )
        },
    );
}

criterion_group!(navigator, wall);
criterion_group! {
    name = navigator_cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(navigator, navigator_cpu);
