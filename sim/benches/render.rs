//! The full camera frame in a parking-lot-size world (issue 4 "Must reach"): sun shadow
//! pass, main pass, lens remap, noise, read-back to 320×240 gray. Run with
//! `WGPU_BACKEND=vulkan cargo bench -p qualnav-sim --bench render` (or `gl`).

use criterion::{Criterion, criterion_group, criterion_main};
use qualnav_scenes::Scene;
use qualnav_sim::camera::{CameraModel, Pose3};
use qualnav_sim::render::Renderer;

fn full_frame(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/parking_lot.toml");
    let scene = Scene::load(path).expect("parking lot world");
    let camera = CameraModel::webcam();
    let mut renderer = Renderer::new(&scene, &camera).expect("renderer");
    assert!(
        renderer.triangles >= 2000,
        "{} triangles",
        renderer.triangles
    );
    assert!(
        renderer.textured_objects >= 20,
        "{} objects",
        renderer.textured_objects
    );
    eprintln!(
        "render bench: adapter {}; {} triangles, {} textured objects, {}x{} webcam, render target {:?}",
        renderer.gpu().describe(),
        renderer.triangles,
        renderer.textured_objects,
        camera.width,
        camera.height,
        renderer.render_size()
    );
    let mut i = 0u64;
    c.bench_function("render/parking_lot_webcam_320x240", |b| {
        b.iter(|| {
            // Drive down the lane at 0.75 m/s, 30 frames per second.
            i += 1;
            let t = i as f64 / 30.0;
            let x = -25.0 + (0.75 * t) % 45.0;
            let frame = renderer
                .render(&Pose3::from_ground(x, 0.0, 0.0), t)
                .expect("frame");
            std::hint::black_box(frame.gray.pixels()[0])
        })
    });
    // The worst case: every frame stands 8 m from the last, so the sun's shadow map
    // (kept while the robot stays near the same spot) is redrawn every frame, as it is
    // whenever the sun or an occluder moves.
    c.bench_function(
        "render/parking_lot_webcam_320x240_shadow_every_frame",
        |b| {
            b.iter(|| {
                i += 1;
                let t = i as f64 / 30.0;
                let x = -25.0 + 8.0 * (i % 2) as f64 + (0.75 * t) % 30.0;
                let frame = renderer
                    .render(&Pose3::from_ground(x, 0.0, 0.0), t)
                    .expect("frame");
                std::hint::black_box(frame.gray.pixels()[0])
            })
        },
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(8));
    targets = full_frame
}
criterion_main!(benches);
