//! The full camera frame in a parking-lot-size world (issue 4 "Must reach"): sun shadow
//! pass, main pass, lens remap, noise, read-back to 320×240 gray. Run with
//! `WGPU_BACKEND=vulkan cargo bench -p qualnav-sim --bench render` (or `gl`).
//!
//! Besides criterion's wall-clock times it prints, for each case, a profile of 200
//! frames taken outside the timed loop: the process's CPU time per frame split by
//! thread (on Mesa's software rasterisers the work is the app thread, lavapipe's queue
//! thread and the llvmpipe rasteriser threads; wall time on a shared 2-core machine
//! mostly measures the other processes), and read syscalls per frame, which should be
//! 0: llvmpipe reloading an evicted shader variant from Mesa's disk cache every frame
//! (what made lavapipe slow once) shows up there.
//!
//! A third case times the reference frame on the same device: a trivial
//! full-screen shader into 320×240 and its read-back. A shared machine's speed drifts
//! between runs, so the reference says how fast the machine was when the other two ran
//! (its figures when the target was set: `docs/render-profile.md`).

use criterion::{Criterion, criterion_group};
use qualnav_scenes::Scene;
use qualnav_sim::camera::{CameraModel, Pose3};
use qualnav_sim::render::{Gpu, Renderer};

/// Pose at frame `i`: down the lane at 0.75 m/s, 30 frames per second. With
/// `jump`, every other frame stands 8 m on, so the sun's shadow map (kept while the
/// robot stays near the same spot) is redrawn every frame, as it is whenever the sun or
/// an occluder moves.
fn pose(i: u64, jump: bool) -> (Pose3, f64) {
    let t = i as f64 / 30.0;
    let x = if jump {
        -25.0 + 8.0 * (i % 2) as f64 + (0.75 * t) % 30.0
    } else {
        -25.0 + (0.75 * t) % 45.0
    };
    (Pose3::from_ground(x, 0.0, 0.0), t)
}

/// Per-thread CPU time so far, milliseconds, from `/proc/self/task/*/schedstat`.
fn thread_cpu_ms() -> Vec<(String, f64)> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    tasks
        .flatten()
        .map(|t| {
            let dir = t.path();
            let name = std::fs::read_to_string(dir.join("comm")).unwrap_or_default();
            let ns: f64 = std::fs::read_to_string(dir.join("schedstat"))
                .ok()
                .and_then(|s| s.split(' ').next().and_then(|v| v.parse().ok()))
                .unwrap_or(0.0);
            let id = t.file_name().to_string_lossy().into_owned();
            (format!("{}:{id}", name.trim()), ns * 1e-6)
        })
        .collect()
}

/// Read syscalls so far (`syscr` of `/proc/self/io`).
fn read_syscalls() -> f64 {
    std::fs::read_to_string("/proc/self/io")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("syscr: ").and_then(|v| v.parse().ok()))
        })
        .unwrap_or(f64::NAN)
}

fn cpu_profile(renderer: &mut Renderer, label: &str, start: u64, jump: bool) {
    const FRAMES: u64 = 200;
    let (cpu0, reads0) = (thread_cpu_ms(), read_syscalls());
    let wall = std::time::Instant::now();
    for i in start..start + FRAMES {
        let (p, t) = pose(i, jump);
        renderer.render(&p, t).expect("frame");
    }
    let wall_ms = wall.elapsed().as_secs_f64() * 1e3 / FRAMES as f64;
    let reads = (read_syscalls() - reads0) / FRAMES as f64;
    let mut total = 0.0;
    let mut threads = String::new();
    for (name, ms) in thread_cpu_ms() {
        let before = cpu0.iter().find(|(n, _)| *n == name).map_or(0.0, |c| c.1);
        let per_frame = (ms - before) / FRAMES as f64;
        total += per_frame;
        if per_frame >= 0.05 {
            threads += &format!(" {name} {per_frame:.2}");
        }
    }
    eprintln!(
        "{label}: {FRAMES} frames: CPU {total:.2} ms/frame (by thread:{threads}), \
         wall {wall_ms:.2} ms/frame, read syscalls {reads:.2}/frame (load {})",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .split(' ')
            .next()
            .unwrap_or("?")
    );
}

/// The reference frame: one full-screen triangle with a trivial shader into a 320×240
/// RGBA target, copied to a buffer (rows padded to 256 bytes) and mapped for reading.
struct TrivialFrame {
    pipeline: wgpu::RenderPipeline,
    view: wgpu::TextureView,
    target: wgpu::Texture,
    readback: wgpu::Buffer,
}

const TRIVIAL_W: u32 = 320;
const TRIVIAL_H: u32 = 240;
const TRIVIAL_ROW_BYTES: u32 = 4 * TRIVIAL_W; // 1280, already a multiple of 256

impl TrivialFrame {
    fn new(gpu: &Gpu) -> TrivialFrame {
        let device = &gpu.device;
        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("trivial"),
            source: wgpu::ShaderSource::Wgsl(
                "@vertex fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
                    let p = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
                    return vec4<f32>(p, 0.0, 1.0);
                }
                @fragment fn fs(@builtin(position) p: vec4<f32>) -> @location(0) vec4<f32> {
                    return vec4<f32>(p.x / 320.0, p.y / 240.0, 0.5, 1.0);
                }"
                .into(),
            ),
        });
        let format = wgpu::TextureFormat::Rgba8Unorm;
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("trivial"),
            layout: None,
            vertex: wgpu::VertexState {
                module: &shader,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: Default::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &shader,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(format.into())],
            }),
            multiview_mask: None,
            cache: None,
        });
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("trivial"),
            size: wgpu::Extent3d {
                width: TRIVIAL_W,
                height: TRIVIAL_H,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("trivial read-back"),
            size: (TRIVIAL_ROW_BYTES * TRIVIAL_H) as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        TrivialFrame {
            pipeline,
            view: target.create_view(&Default::default()),
            target,
            readback,
        }
    }

    /// Draws, reads back, and returns one byte of the frame.
    fn frame(&self, gpu: &Gpu) -> u8 {
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("trivial"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.draw(0..3, 0..1);
        }
        encoder.copy_texture_to_buffer(
            self.target.as_image_copy(),
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(TRIVIAL_ROW_BYTES),
                    rows_per_image: Some(TRIVIAL_H),
                },
            },
            wgpu::Extent3d {
                width: TRIVIAL_W,
                height: TRIVIAL_H,
                depth_or_array_layers: 1,
            },
        );
        gpu.queue.submit([encoder.finish()]);
        let slice = self.readback.slice(..);
        slice.map_async(wgpu::MapMode::Read, |r| r.expect("map the read-back"));
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .expect("poll");
        let byte = slice.get_mapped_range().expect("mapped")[4 * (TRIVIAL_W as usize + 1)];
        self.readback.unmap();
        byte
    }
}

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
        "render bench: adapter {}; {} triangles, {} textured objects, {}x{} webcam, \
         supersample {}, render target {:?}, {} logical CPUs, LP_NUM_THREADS={}",
        renderer.gpu().describe(),
        renderer.triangles,
        renderer.textured_objects,
        camera.width,
        camera.height,
        camera.supersample,
        renderer.render_size(),
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        std::env::var("LP_NUM_THREADS").unwrap_or_default(),
    );
    let mut i = 0u64;
    c.bench_function("render/parking_lot_webcam_320x240", |b| {
        b.iter(|| {
            i += 1;
            let (p, t) = pose(i, false);
            let frame = renderer.render(&p, t).expect("frame");
            std::hint::black_box(frame.gray.pixels()[0])
        })
    });
    cpu_profile(&mut renderer, "static sun", i + 1, false);
    i += 1000;
    c.bench_function(
        "render/parking_lot_webcam_320x240_shadow_every_frame",
        |b| {
            b.iter(|| {
                i += 1;
                let (p, t) = pose(i, true);
                let frame = renderer.render(&p, t).expect("frame");
                std::hint::black_box(frame.gray.pixels()[0])
            })
        },
    );
    cpu_profile(&mut renderer, "shadow every frame", i + 1, true);

    let gpu = renderer.gpu().clone();
    let trivial = TrivialFrame::new(&gpu);
    c.bench_function("render/reference_trivial_fullscreen_320x240", |b| {
        b.iter(|| std::hint::black_box(trivial.frame(&gpu)))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(8));
    targets = full_frame
}

fn main() {
    // As the `qualnav` binary does. SAFETY: no other thread exists yet.
    unsafe { qualnav_sim::render::use_one_more_rasteriser_thread() };
    benches();
    Criterion::default().configure_from_args().final_summary();
}
