//! The off-screen renderer: the simulated robot's eyes (ARCHITECTURE.md, "The simulator").
//!
//! Per frame: a depth-only pass from the sun into a shadow map, drawn only in the window
//! that holds what the camera sees within 30 m (into a texture of about the window's
//! size) and skipped while the sun, the occluders and that window stay put; the lit,
//! textured, depth-tested world (back faces culled; cloud shade looked up in a field
//! baked once) and the sky into an 8-bit image (linear, or sRGB-encoded for a camera
//! with little read noise) that covers the lens's undistorted field (supersampled); then
//! the sensor pass — the lens remap (true inverse distortion on the GPU), pixel-area
//! integration, vignetting, gain, noise, gamma, 8-bit clipping — and a read-back of gray
//! (for the navigator, paper §III) and RGBA (for viewing). GPU resources are made once; a
//! frame only writes uniforms.
//!
//! Where a webcam frame's time goes on Mesa's lavapipe (parking lot, measured 2026-12-15
//! by swapping one part at a time for a trivial one, two renderers alternating in one
//! process): the world pass's fragment shading a third (albedo lookup ~12 %, cloud 7 %,
//! shadow lookup 3 %), the sky 7–9 %, the world's triangles 6 %, the sensor pass about a
//! fifth (lens-map fetch 8 %, the render's sample 5 %, noise 4–6 %, vignetting 2.5 %), and
//! passes, clears, copy, map and gray conversion together a quarter. Redrawing the sun's
//! map adds a fifth: the casters' texels two fifths of that, their vertex pipeline and
//! the pass's clear a quarter each (sharing vertices between triangles saved only 1.4 %).

mod cull;
pub mod geometry;
mod gpu;

use std::f64::consts::PI;
use std::ops::Range;
use std::sync::Arc;

pub use gpu::{Gpu, use_one_more_rasteriser_thread};
use qualnav::image::GrayImage;
use qualnav_scenes::{LightKey, Lighting, Occluder, Scene, Sky};
use thiserror::Error;
use wgpu::util::DeviceExt;

use crate::camera::{CameraModel, Lens, Pose3};

/// Why rendering failed.
#[derive(Debug, Error)]
pub enum RenderError {
    #[error("{0}")]
    NoAdapter(String),
    #[error("cannot open the GPU device: {0}")]
    Device(String),
    #[error("texture: {0}")]
    Texture(String),
    #[error("mesh: {0}")]
    Mesh(String),
    #[error("camera model: {0}")]
    Camera(String),
    #[error("reading the frame back from the GPU failed: {0}")]
    Readback(String),
}

/// One rendered camera frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Simulated time of the exposure, seconds.
    pub time_s: f64,
    /// 8-bit gray, what the navigator sees.
    pub gray: GrayImage,
    /// 8-bit RGBA (alpha 255), row-major, for viewing: the read-back's rows as they
    /// are. Packing them to RGB took 28 µs of a webcam frame's 160 µs read-back (on the
    /// app thread, while the rasteriser waits), for the few callers that look at colour;
    /// they call [`rgb`](Self::rgb).
    pub rgba: Vec<u8>,
    /// The sensor gain this frame was exposed with.
    pub gain: f64,
}

impl Frame {
    /// Mean gray level, 0..=255.
    pub fn mean_gray(&self) -> f64 {
        let p = self.gray.pixels();
        p.iter().map(|&v| v as u64).sum::<u64>() as f64 / p.len() as f64
    }

    /// 8-bit RGB, row-major.
    pub fn rgb(&self) -> Vec<u8> {
        self.rgba
            .chunks_exact(4)
            .flat_map(|px| [px[0], px[1], px[2]])
            .collect()
    }
}

/// Side of the sun's shadow map, texels, and the half-width of ground it covers, metres.
const SHADOW_SIZE: u32 = 1024;
const SHADOW_HALF_M: f64 = 30.0;
/// The shadow map's centre moves in steps of this, metres: a whole number of texels (so
/// the texel grid stays fixed in the world and shadows do not crawl), and coarse enough
/// that a robot driving under a steady sun re-uses the same map for many frames.
const SHADOW_STEP_M: f64 = 64.0 * 2.0 * SHADOW_HALF_M / SHADOW_SIZE as f64;
/// Depth range of the sun's orthographic view, metres.
const SHADOW_DEPTH_M: f64 = 400.0;
/// Surfaces farther than this from the camera (horizontally) get no sun shadows,
/// metres. The sun's pass draws only the window of the map that holds the receivers
/// within this range in view (`shadow_window`): on Mesa's software rasterisers its
/// cost is the casters' area in the sun's view, and the buildings around a parking lot
/// fill most of the 60 m map. At 30 m a map texel (5.9 cm) is 0.11° of a webcam's
/// view, a fifth of a pixel: the shadows left out beyond are a few pixels wide.
const SHADOW_RANGE_M: f64 = 30.0;
/// The window is cut to whole tiles of llvmpipe's rasteriser (64 texels), which
/// skips the tiles outside the scissor, and so that a robot driving on keeps the same
/// window, and with it the map, for many frames.
const SHADOW_TILE: u32 = 64;
/// The map is drawn into a texture just large enough for the window (its sides rounded
/// up to this many texels, so that a handful of sizes serve every view): the sun's pass
/// clears its whole target, and on llvmpipe clearing the full 1024² map cost more than
/// drawing the window (4 MB of depth a frame; a webcam's window is at most 640 × 640).
const SHADOW_TARGET_STEP: u32 = 128;
/// The cloud field is baked once into a tileable texture `CLOUD_PERIOD_CELLS` cloud
/// sizes across, `CLOUD_TEXELS` texels a side (0.6 m a texel for 40 m clouds: finer
/// than the soft edge of a cloud shadow, so bilinear filtering keeps its shape).
const CLOUD_PERIOD_CELLS: f64 = 8.0;
const CLOUD_TEXELS: u32 = 512;
const NEAR_M: f64 = 0.05;
const FAR_M: f64 = 1000.0;
/// The perspective render holds exposed radiance (gain applied), clipped at 1 like the
/// sensor's full well, in 8 bits: linear when the camera's read noise hides the steps
/// (from `HDR_LINEAR_MIN_READ_NOISE`), else sRGB-encoded for precision in the shadows.
const HDR_SRGB_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const HDR_LINEAR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Read noise (linear, full well = 1) from which the render is stored linear. Its 8-bit
/// steps of 1/255 round the image by σ = 1/(255 √12) = 0.0011, in the texture itself
/// (fine detail of a dark surface is lost, not just noised), which the sensor's read
/// noise must bury: from this read noise it adds at most 2 % to the noise variance (the
/// webcam's 0.012: 0.8 %). The machine-vision camera's 0.004 (8 %) stays sRGB: stored
/// linear, its parking-lot trial lost its first segment's features. Linear storage
/// spares the world pass the sRGB encoding of every pixel and the sensor pass the
/// decoding of four texels per sample (measured: 6–7 % of the webcam frame on lavapipe).
const HDR_LINEAR_MIN_READ_NOISE: f64 = 0.008;
const LENS_MAP_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const OUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const MAX_SUBFRAMES: usize = 8;
const GLOBALS_STRIDE: u64 = 512;

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    sun: [f32; 4],
    light: [f32; 4],
    cloud: [f32; 4],
    cloud_offset: [f32; 4],
    zenith: [f32; 4],
    horizon: [f32; 4],
    cam_right: [f32; 4],
    cam_down: [f32; 4],
    cam_fwd: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct SensorUniform {
    size: [f32; 4],
    lens: [f32; 4],
    render: [f32; 4],
    noise: [f32; 4],
    seed: [u32; 4],
}

/// A 4×4 matrix, row-major, f64.
type Mat4 = [[f64; 4]; 4];

fn mat_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut r = [[0.0; 4]; 4];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

fn pose_to_mat(p: &Pose3) -> Mat4 {
    let r = &p.rotation;
    let t = &p.translation_m;
    [
        [r[0][0], r[0][1], r[0][2], t[0]],
        [r[1][0], r[1][1], r[1][2], t[1]],
        [r[2][0], r[2][1], r[2][2], t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// Column-major f32, as WGSL's `mat4x4` reads it.
/// Lowest and highest point of the static world and of every occluder on its path,
/// metres.
fn receiver_heights(world: &geometry::WorldMesh, occluders: &[Occluder]) -> [f64; 2] {
    let mut z = [f64::INFINITY, f64::NEG_INFINITY];
    let mut take = |v: f64| {
        z[0] = z[0].min(v);
        z[1] = z[1].max(v);
    };
    world
        .statics
        .iter()
        .for_each(|v| take(v.position[2] as f64));
    for (mesh, occ) in world.occluders.iter().zip(occluders) {
        mesh.iter()
            .for_each(|v| take(occ.z_m + v.position[2] as f64));
    }
    if z[0] > z[1] { [0.0, 0.0] } else { z }
}

/// The sun's clip space narrowed to a `window` of the shadow map's texels: the window's
/// edges become the clip volume's. Used to cull the casters a window can hold, and as
/// the clip space of the texture that holds the window (`ShadowTarget`).
fn window_clip_from_world(light_view_proj: &Mat4, window: [u32; 4]) -> Mat4 {
    let n = SHADOW_SIZE as f64;
    let [x0, y0, x1, y1] = window.map(|v| v as f64);
    // Texel x = (clip x + 1) n / 2; texel y = (1 − clip y) n / 2.
    let (cx, hx) = ((x0 + x1) / n - 1.0, (x1 - x0) / n);
    let (cy, hy) = (1.0 - (y0 + y1) / n, (y1 - y0) / n);
    let mut m = *light_view_proj;
    // The sun's view is orthographic: its last row is (0, 0, 0, 1).
    for (row, c, h) in [(0, cx, hx), (1, cy, hy)] {
        m[row] = m[row].map(|v| v / h);
        m[row][3] -= c / h;
    }
    m
}

/// A 2D texture of one level, to render into or sample.
fn target_texture(
    device: &wgpu::Device,
    label: &str,
    size: [u32; 2],
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

fn to_gpu(m: &Mat4) -> [[f32; 4]; 4] {
    let mut c = [[0.0f32; 4]; 4];
    for (i, row) in m.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            c[j][i] = *v as f32;
        }
    }
    c
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt().max(1e-30);
    [a[0] / n, a[1] / n, a[2] / n]
}

/// Rotation matrix → unit quaternion `[w, x, y, z]`.
fn quat_from(r: &[[f64; 3]; 3]) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [
            (r[2][1] - r[1][2]) / s,
            0.25 * s,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
        ]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [
            (r[0][2] - r[2][0]) / s,
            (r[0][1] + r[1][0]) / s,
            0.25 * s,
            (r[1][2] + r[2][1]) / s,
        ]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [
            (r[1][0] - r[0][1]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            0.25 * s,
        ]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

/// Pose between `a` (f = 0) and `b` (f = 1): linear position, normalised-lerp rotation.
fn interpolate(a: &Pose3, b: &Pose3, f: f64) -> Pose3 {
    let (qa, mut qb) = (quat_from(&a.rotation), quat_from(&b.rotation));
    if qa.iter().zip(&qb).map(|(x, y)| x * y).sum::<f64>() < 0.0 {
        qb = qb.map(|v| -v);
    }
    let q: Vec<f64> = qa.iter().zip(&qb).map(|(x, y)| x + (y - x) * f).collect();
    let t = a.translation_m;
    let u = b.translation_m;
    Pose3::from_quaternion(
        [q[0], q[1], q[2], q[3]],
        [
            t[0] + (u[0] - t[0]) * f,
            t[1] + (u[1] - t[1]) * f,
            t[2] + (u[2] - t[2]) * f,
        ],
    )
}

/// What a drawn shadow map depends on: the sun's matrix, the window drawn, and every
/// occluder's pose.
#[derive(Clone, Debug, PartialEq)]
struct ShadowKey {
    light_view_proj: [[f32; 4]; 4],
    window: [u32; 4],
    occluders: Vec<[[f32; 4]; 4]>,
}

/// A depth texture that holds the sun's map for windows of up to its size, and the
/// material bind group that samples it.
struct ShadowTarget {
    size: [u32; 2],
    view: wgpu::TextureView,
    material_bind: wgpu::BindGroup,
}

/// What a material bind group is made of besides the shadow map.
struct MaterialParts {
    layout: wgpu::BindGroupLayout,
    albedo_view: wgpu::TextureView,
    albedo_sampler: wgpu::Sampler,
    shadow_sampler: wgpu::Sampler,
    cloud_view: wgpu::TextureView,
    cloud_sampler: wgpu::Sampler,
}

impl MaterialParts {
    fn bind_group(
        &self,
        device: &wgpu::Device,
        shadow_view: &wgpu::TextureView,
    ) -> wgpu::BindGroup {
        let view = wgpu::BindingResource::TextureView;
        let sampler = wgpu::BindingResource::Sampler;
        let resources = [
            view(&self.albedo_view),
            sampler(&self.albedo_sampler),
            view(shadow_view),
            sampler(&self.shadow_sampler),
            view(&self.cloud_view),
            sampler(&self.cloud_sampler),
        ];
        let entries: Vec<_> = resources
            .into_iter()
            .enumerate()
            .map(|(binding, resource)| wgpu::BindGroupEntry {
                binding: binding as u32,
                resource,
            })
            .collect();
        device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("material"),
            layout: &self.layout,
            entries: &entries,
        })
    }
}

/// Off-screen renderer of one scene through one camera model.
pub struct Renderer {
    gpu: Arc<Gpu>,
    camera: CameraModel,
    lighting: Lighting,
    /// Seconds added to the simulated time when the lighting schedule is read (see
    /// [`Renderer::set_lighting_delay_s`]).
    lighting_delay_s: f64,
    sky: Sky,
    occluders: Vec<Occluder>,
    // Render target geometry (pixels) and focal length (pixels per normalised unit).
    render_size: [u32; 2],
    render_focal_px: f64,
    subframes: usize,

    shadow_pipeline: wgpu::RenderPipeline,
    world_pipeline: wgpu::RenderPipeline,
    world_blend_pipeline: wgpu::RenderPipeline,
    /// Depth only, before each blended sub-frame (motion blur).
    world_depth_pipeline: wgpu::RenderPipeline,
    sky_pipeline: wgpu::RenderPipeline,
    sky_blend_pipeline: wgpu::RenderPipeline,
    sensor_pipeline: wgpu::RenderPipeline,

    globals_buffer: wgpu::Buffer,
    globals_bind: wgpu::BindGroup,
    model_buffer: wgpu::Buffer,
    model_bind: wgpu::BindGroup,
    model_stride: u64,
    material: MaterialParts,
    sensor_buffer: wgpu::Buffer,
    sensor_bind: wgpu::BindGroup,

    static_vertices: wgpu::Buffer,
    /// The static world in chunks with bounding boxes, for frustum culling: the shadow
    /// casters, then the flat ground (which the sun's pass leaves out).
    caster_chunks: Vec<cull::Chunk>,
    ground_chunks: Vec<cull::Chunk>,
    occluder_vertices: Vec<(wgpu::Buffer, u32)>,

    /// Shadow-map textures by size, made when a window first needs one.
    shadow_targets: Vec<ShadowTarget>,
    /// The target that holds the map `shadow_key` describes.
    shadow_current: usize,
    hdr_view: wgpu::TextureView,
    depth_view: wgpu::TextureView,
    output: wgpu::Texture,
    output_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row_bytes: u32,

    gain: f64,
    previous: Option<(f64, Pose3)>,
    /// What the shadow map now holds. A frame with the same key draws nothing new into
    /// it, so it keeps it.
    shadow_key: Option<ShadowKey>,
    /// Lowest and highest point of anything that can receive a shadow, metres.
    receiver_z_m: [f64; 2],
    /// Triangles in the world's static geometry plus occluders.
    pub triangles: usize,
    /// Static objects drawn with a texture.
    pub textured_objects: usize,
}

impl Renderer {
    /// Builds every GPU resource for `scene` seen through `camera`, on the shared device.
    pub fn new(scene: &Scene, camera: &CameraModel) -> Result<Renderer, RenderError> {
        Self::with_gpu(Gpu::shared()?, scene, camera)
    }

    /// As [`new`](Self::new), on a given device.
    pub fn with_gpu(
        gpu: Arc<Gpu>,
        scene: &Scene,
        camera: &CameraModel,
    ) -> Result<Renderer, RenderError> {
        camera.validate().map_err(RenderError::Camera)?;
        let world = geometry::build(scene)?;
        let device = &gpu.device;
        let queue = &gpu.queue;

        // The perspective render must cover every ray the lens maps into the image.
        let ss = camera.supersample as f64;
        let mut focal = camera.focal_px() * ss;
        let [ex, ey] = camera.undistorted_extent();
        // 2048: the lens map stores render-pixel integers in f16, exact up to 2048.
        let max_side = gpu.limits.max_texture_dimension_2d.min(2048) as f64;
        let need = |f: f64| [(2.0 * ex * f).ceil() + 4.0, (2.0 * ey * f).ceil() + 4.0];
        let mut size = need(focal);
        if size[0] > max_side || size[1] > max_side {
            // Very wide lenses: fewer pixels per ray at the centre rather than no image.
            focal *= (max_side - 4.0) / size[0].max(size[1]);
            size = need(focal);
        }
        let render_size = [size[0] as u32, size[1] as u32];

        let hdr_format = if camera.read_noise >= HDR_LINEAR_MIN_READ_NOISE {
            HDR_LINEAR_FORMAT
        } else {
            HDR_SRGB_FORMAT
        };
        let world_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("world.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("world.wgsl").into()),
        });
        let sensor_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("sensor.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("sensor.wgsl").into()),
        });

        let uniform_entry = |binding, visibility, dynamic| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: dynamic,
                min_binding_size: None,
            },
            count: None,
        };
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let globals_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("globals"),
            entries: &[uniform_entry(0, vf, true)],
        });
        let model_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("model"),
            entries: &[uniform_entry(0, wgpu::ShaderStages::VERTEX, true)],
        });
        let fs = wgpu::ShaderStages::FRAGMENT;
        let texture_entry = |binding, sample_type, view_dimension| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: fs,
            ty: wgpu::BindingType::Texture {
                sample_type,
                view_dimension,
                multisampled: false,
            },
            count: None,
        };
        let sampler_entry = |binding, kind| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: fs,
            ty: wgpu::BindingType::Sampler(kind),
            count: None,
        };
        let filterable = wgpu::TextureSampleType::Float { filterable: true };
        let d2 = wgpu::TextureViewDimension::D2;
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &[
                texture_entry(0, filterable, wgpu::TextureViewDimension::D2Array),
                sampler_entry(1, wgpu::SamplerBindingType::Filtering),
                texture_entry(2, wgpu::TextureSampleType::Depth, d2),
                sampler_entry(3, wgpu::SamplerBindingType::Comparison),
                texture_entry(4, filterable, d2),
                sampler_entry(5, wgpu::SamplerBindingType::Filtering),
            ],
        });
        let sensor_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("sensor"),
            entries: &[
                uniform_entry(0, fs, false),
                texture_entry(1, filterable, d2),
                sampler_entry(2, wgpu::SamplerBindingType::Filtering),
                texture_entry(3, wgpu::TextureSampleType::Float { filterable: false }, d2),
            ],
        });

        let world_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("world"),
            bind_group_layouts: &[
                Some(&globals_layout),
                Some(&model_layout),
                Some(&material_layout),
            ],
            immediate_size: 0,
        });
        let shadow_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow"),
            bind_group_layouts: &[Some(&globals_layout), Some(&model_layout)],
            immediate_size: 0,
        });
        let sensor_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("sensor"),
                bind_group_layouts: &[Some(&sensor_layout)],
                immediate_size: 0,
            });

        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<geometry::Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![
                0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Float32x3, 4 => Uint32
            ],
        };
        let depth_state = |write: bool, compare| wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(write),
            depth_compare: Some(compare),
            stencil: wgpu::StencilState::default(),
            bias: wgpu::DepthBiasState::default(),
        };
        // Every surface is wound counter-clockwise seen from the side it shows (sheets
        // are emitted twice, once per side: `geometry`), so back faces are culled: in
        // the main pass they would be shaded and then covered, in the sun's pass they
        // would be drawn for nothing (measured: 1.0 ms less CPU a frame, 2.7 ms when
        // the shadow map is redrawn).
        let primitive = wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: Some(wgpu::Face::Back),
            ..Default::default()
        };
        let shadow_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow"),
            layout: Some(&shadow_layout),
            vertex: wgpu::VertexState {
                module: &world_shader,
                entry_point: Some("vs_shadow"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout.clone())],
            },
            primitive,
            depth_stencil: Some(depth_state(true, wgpu::CompareFunction::Less)),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let additive = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent::REPLACE,
        };
        let make_world = |blend: Option<wgpu::BlendState>,
                          depth: wgpu::DepthStencilState,
                          write_mask: wgpu::ColorWrites| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("world"),
                layout: Some(&world_layout),
                vertex: wgpu::VertexState {
                    module: &world_shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(vertex_layout.clone())],
                },
                primitive,
                depth_stencil: Some(depth),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &world_shader,
                    entry_point: Some("fs_main"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: hdr_format,
                        blend,
                        write_mask,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let make_sky = |blend: Option<wgpu::BlendState>| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("sky"),
                layout: Some(&world_layout),
                vertex: wgpu::VertexState {
                    module: &world_shader,
                    entry_point: Some("vs_sky"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                // Drawn after the geometry at the far plane, where nothing else is.
                depth_stencil: Some(depth_state(false, wgpu::CompareFunction::LessEqual)),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &world_shader,
                    entry_point: Some("fs_sky"),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: hdr_format,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let all = wgpu::ColorWrites::ALL;
        let world_pipeline = make_world(None, depth_state(true, wgpu::CompareFunction::Less), all);
        // Motion blur adds sub-frames: each must add only its visible surfaces, so a
        // depth-only pass lays the nearest depth first and the blended pass draws the
        // fragments at that depth (without it, surfaces drawn before the nearer one in
        // front of them would be added too).
        let world_depth_pipeline = make_world(
            None,
            depth_state(true, wgpu::CompareFunction::Less),
            wgpu::ColorWrites::empty(),
        );
        let world_blend_pipeline = make_world(
            Some(additive),
            depth_state(false, wgpu::CompareFunction::LessEqual),
            all,
        );
        let sky_pipeline = make_sky(None);
        let sky_blend_pipeline = make_sky(Some(additive));
        let ss_constant = [("SS", camera.supersample as f64)];
        let make_sensor = |entry: &str, format| {
            let options = wgpu::PipelineCompilationOptions {
                constants: &ss_constant,
                ..Default::default()
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(entry),
                layout: Some(&sensor_pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &sensor_shader,
                    entry_point: Some("vs_full"),
                    compilation_options: options.clone(),
                    buffers: &[],
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: None,
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &sensor_shader,
                    entry_point: Some(entry),
                    compilation_options: options,
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: None,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let sensor_pipeline = make_sensor("fs_sensor", OUT_FORMAT);
        let lens_map_pipeline = make_sensor("fs_lensmap", LENS_MAP_FORMAT);

        // Uniform buffers with one slot per sub-frame (globals) and per drawn model.
        let subframes = camera
            .motion_blur
            .map_or(1, |m| m.samples as usize)
            .min(MAX_SUBFRAMES);
        let align = gpu.limits.min_uniform_buffer_offset_alignment as u64;
        let globals_stride = GLOBALS_STRIDE.div_ceil(align) * align;
        let model_stride = 64u64.div_ceil(align) * align;
        let globals_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("globals"),
            size: globals_stride * MAX_SUBFRAMES as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let model_slots = 1 + subframes * world.occluders.len();
        let model_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("models"),
            size: model_stride * model_slots as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let identity = to_gpu(&pose_to_mat(&Pose3::IDENTITY));
        queue.write_buffer(&model_buffer, 0, bytemuck::cast_slice(&identity));
        let globals_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("globals"),
            layout: &globals_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &globals_buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(std::mem::size_of::<Globals>() as u64),
                }),
            }],
        });
        let model_bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("model"),
            layout: &model_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &model_buffer,
                    offset: 0,
                    size: wgpu::BufferSize::new(64),
                }),
            }],
        });

        // Albedo texture array with a full mip chain (box-filtered on the CPU).
        let tex_size = qualnav_scenes::texture::TEXTURE_SIZE as u32;
        let layers = world.layers.textures.len() as u32;
        if layers > gpu.limits.max_texture_array_layers {
            return Err(RenderError::Texture(format!(
                "{layers} distinct materials exceed the device's {} texture layers",
                gpu.limits.max_texture_array_layers
            )));
        }
        let mip_levels = tex_size.ilog2() + 1;
        let albedo = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("albedo"),
            size: wgpu::Extent3d {
                width: tex_size,
                height: tex_size,
                depth_or_array_layers: gl_safe_layers(layers),
            },
            mip_level_count: mip_levels,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        for (layer, tex) in world.layers.textures.iter().enumerate() {
            let mut level: Vec<[u8; 4]> = tex.rgba.clone();
            let mut side = tex_size;
            for mip in 0..mip_levels {
                queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &albedo,
                        mip_level: mip,
                        origin: wgpu::Origin3d {
                            x: 0,
                            y: 0,
                            z: layer as u32,
                        },
                        aspect: wgpu::TextureAspect::All,
                    },
                    bytemuck::cast_slice(&level),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(4 * side),
                        rows_per_image: Some(side),
                    },
                    wgpu::Extent3d {
                        width: side,
                        height: side,
                        depth_or_array_layers: 1,
                    },
                );
                if side > 1 {
                    level = downsample(&level, side as usize);
                    side /= 2;
                }
            }
        }
        let albedo_view = albedo.create_view(&wgpu::TextureViewDescriptor {
            dimension: Some(wgpu::TextureViewDimension::D2Array),
            ..Default::default()
        });
        let albedo_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("albedo"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            address_mode_w: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });

        let cloud = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("cloud cover"),
            size: wgpu::Extent3d {
                width: CLOUD_TEXELS,
                height: CLOUD_TEXELS,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &cloud,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            &cloud_cover_texels(scene.lighting.clouds.as_ref()),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(CLOUD_TEXELS),
                rows_per_image: Some(CLOUD_TEXELS),
            },
            wgpu::Extent3d {
                width: CLOUD_TEXELS,
                height: CLOUD_TEXELS,
                depth_or_array_layers: 1,
            },
        );
        let cloud_view = cloud.create_view(&Default::default());
        // The cloud field has one level: a sampler without mipmap filtering, so the
        // rasteriser fetches 4 texels, not 8.
        let cloud_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("cloud cover"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });

        let target =
            |label, size, format, usage| target_texture(device, label, size, format, usage);
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let sampled = wgpu::TextureUsages::TEXTURE_BINDING;
        let shadow_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let hdr = target("hdr", render_size, hdr_format, attach | sampled);
        let hdr_view = hdr.create_view(&Default::default());
        let depth = target("depth", render_size, DEPTH_FORMAT, attach);
        let depth_view = depth.create_view(&Default::default());
        let output = target(
            "output",
            [camera.width, camera.height],
            OUT_FORMAT,
            attach | wgpu::TextureUsages::COPY_SRC,
        );
        let output_view = output.create_view(&Default::default());
        let padded_row_bytes = (4 * camera.width).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: padded_row_bytes as u64 * camera.height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });

        let material = MaterialParts {
            layout: material_layout,
            albedo_view,
            albedo_sampler,
            shadow_sampler,
            cloud_view,
            cloud_sampler,
        };
        let sensor_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("sensor"),
            size: std::mem::size_of::<SensorUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let hdr_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("hdr"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let ssu = camera.supersample;
        let lens_map = target(
            "lens map",
            [camera.width * ssu, camera.height * ssu],
            LENS_MAP_FORMAT,
            attach | sampled,
        );
        let lens_map_view = lens_map.create_view(&Default::default());
        // The map pass reads no lens map; a 1×1 stand-in fills the binding then.
        let placeholder = target("placeholder", [1, 1], LENS_MAP_FORMAT, sampled);
        let placeholder_view = placeholder.create_view(&Default::default());
        let sensor_bind_with = |map: &wgpu::TextureView| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("sensor"),
                layout: &sensor_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: sensor_buffer.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::TextureView(&hdr_view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 2,
                        resource: wgpu::BindingResource::Sampler(&hdr_sampler),
                    },
                    wgpu::BindGroupEntry {
                        binding: 3,
                        resource: wgpu::BindingResource::TextureView(map),
                    },
                ],
            })
        };
        let map_bind = sensor_bind_with(&placeholder_view);
        let sensor_bind = sensor_bind_with(&lens_map_view);

        let vertex_buffer = |label, data: &[geometry::Vertex]| {
            // An empty buffer is not allowed; a degenerate triangle stands in.
            let fallback = [bytemuck::Zeroable::zeroed(); 3];
            let contents = if data.is_empty() { &fallback[..] } else { data };
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytemuck::cast_slice(contents),
                usage: wgpu::BufferUsages::VERTEX,
            })
        };
        let static_vertices = vertex_buffer("static", &world.statics);
        let occluder_vertices = world
            .occluders
            .iter()
            .map(|v| (vertex_buffer("occluder", v), v.len() as u32))
            .collect();
        let triangles =
            (world.statics.len() + world.occluders.iter().map(Vec::len).sum::<usize>()) / 3;

        let renderer = Renderer {
            camera: camera.clone(),
            lighting: scene.lighting.clone(),
            lighting_delay_s: 0.0,
            sky: scene.sky.clone(),
            occluders: scene.occluders.clone(),
            render_size,
            render_focal_px: focal,
            subframes,
            shadow_pipeline,
            world_pipeline,
            world_blend_pipeline,
            world_depth_pipeline,
            sky_pipeline,
            sky_blend_pipeline,
            sensor_pipeline,
            globals_buffer,
            globals_bind,
            model_buffer,
            model_bind,
            model_stride,
            material,
            sensor_buffer,
            sensor_bind,
            caster_chunks: cull::chunks(&world.statics, 0..world.casters),
            ground_chunks: cull::chunks(&world.statics, world.casters..world.statics.len()),
            static_vertices,
            occluder_vertices,
            shadow_targets: Vec::new(),
            shadow_current: 0,
            hdr_view,
            depth_view,
            output,
            output_view,
            readback,
            padded_row_bytes,
            gain: camera.exposure_gain,
            previous: None,
            shadow_key: None,
            receiver_z_m: receiver_heights(&world, &scene.occluders),
            triangles,
            textured_objects: world.textured_objects,
            gpu,
        };
        renderer.draw_lens_map(&lens_map_pipeline, &map_bind, &lens_map_view);
        Ok(renderer)
    }

    /// Computes the lens remap on the GPU, once: where each output sub-sample's ray
    /// lands in the perspective render, and its vignetting.
    fn draw_lens_map(
        &self,
        pipeline: &wgpu::RenderPipeline,
        bind: &wgpu::BindGroup,
        view: &wgpu::TextureView,
    ) {
        let sensor = self.sensor_uniform([0, 0]);
        self.gpu
            .queue
            .write_buffer(&self.sensor_buffer, 0, bytemuck::bytes_of(&sensor));
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("lens map"),
            });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("lens map"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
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
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, bind, &[]);
            pass.draw(0..3, 0..1);
        }
        self.gpu.queue.submit([encoder.finish()]);
    }

    /// The device this renderer draws on.
    pub fn gpu(&self) -> &Arc<Gpu> {
        &self.gpu
    }

    /// The camera model.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Reads the scene's lighting schedule `delay_s` seconds later than the simulated
    /// time (0 by default): a run made that long after another one, later in the day, in
    /// the same world. Occluders and clouds keep the simulated time.
    pub fn set_lighting_delay_s(&mut self, delay_s: f64) {
        self.lighting_delay_s = delay_s;
    }

    /// The gain the next frame will be exposed with.
    pub fn gain(&self) -> f64 {
        self.gain
    }

    /// Size of the internal perspective render (pixels), before the lens remap.
    pub fn render_size(&self) -> [u32; 2] {
        self.render_size
    }

    /// Renders the frame the camera (mounted on the robot at `world_from_robot`) sees at
    /// simulated time `time_s`. Occluders stand where their paths put them at that
    /// time; with auto-gain the gain adapts from the previous frames.
    pub fn render(&mut self, world_from_robot: &Pose3, time_s: f64) -> Result<Frame, RenderError> {
        let world_from_camera = world_from_robot.compose(&self.camera.mount.robot_from_camera());
        let light = self.lighting.at(time_s + self.lighting_delay_s);

        // Sub-frames over the exposure (motion blur): from the pose `exposure_s` before
        // now (interpolated from the previous frame) to now.
        let k = self.subframes;
        let mut poses = Vec::with_capacity(k);
        for s in 0..k {
            let (t, pose) = match (self.camera.motion_blur, &self.previous) {
                (Some(mb), Some((t0, p0))) if k > 1 && time_s > *t0 => {
                    let back = mb.exposure_s * (k - 1 - s) as f64 / (k - 1) as f64;
                    let f = (1.0 - back / (time_s - t0)).clamp(0.0, 1.0);
                    (time_s - back, interpolate(p0, &world_from_camera, f))
                }
                _ => (time_s, world_from_camera),
            };
            poses.push((t, pose));
        }
        // The gain scales radiance before the 8-bit render target clips it, as exposure
        // does before a sensor saturates; sub-frames share it.
        let weight = (self.gain / k as f64) as f32;

        let light_view_proj = self.light_matrix(&light, &world_from_camera);
        let mut shadow_key = ShadowKey {
            light_view_proj: to_gpu(&light_view_proj),
            window: self.shadow_window(&light_view_proj, &world_from_camera),
            occluders: Vec::with_capacity(self.occluders.len()),
        };
        // The window's texels go to the top-left corner of a target of the next size up,
        // whose clip space both the sun's pass and the lookup use: the same texel grid,
        // shifted by whole texels.
        let [x0, y0, x1, y1] = shadow_key.window;
        let round_up = |v: u32| {
            v.div_ceil(SHADOW_TARGET_STEP)
                .clamp(1, SHADOW_SIZE / SHADOW_TARGET_STEP)
                * SHADOW_TARGET_STEP
        };
        let target_size = [round_up(x1 - x0), round_up(y1 - y0)];
        let shadow_clip = window_clip_from_world(
            &light_view_proj,
            [x0, y0, x0 + target_size[0], y0 + target_size[1]],
        );
        let align = self.globals_stride();
        for (s, (t, pose)) in poses.iter().enumerate() {
            let globals = self.globals(&light, *t, pose, &shadow_clip, weight);
            self.gpu.queue.write_buffer(
                &self.globals_buffer,
                s as u64 * align,
                bytemuck::bytes_of(&globals),
            );
            for (o, occ) in self.occluders.iter().enumerate() {
                let p = occ.pose_at(*t);
                let m = Pose3::from_position_ypr(p.position_m, p.yaw_deg, 0.0, 0.0);
                let slot = 1 + s * self.occluders.len() + o;
                let model = to_gpu(&pose_to_mat(&m));
                if s == k - 1 {
                    shadow_key.occluders.push(model);
                }
                self.gpu.queue.write_buffer(
                    &self.model_buffer,
                    slot as u64 * self.model_stride,
                    bytemuck::cast_slice(&model),
                );
            }
        }
        let noise_seed = {
            // The same camera seed and time give the same noise.
            let h = self.camera.seed ^ time_s.to_bits().wrapping_mul(0x9E37_79B9_7F4A_7C15);
            [(h & 0xFFFF_FFFF) as u32, (h >> 32) as u32]
        };
        let sensor = self.sensor_uniform(noise_seed);
        self.gpu
            .queue
            .write_buffer(&self.sensor_buffer, 0, bytemuck::bytes_of(&sensor));

        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        // The sun's view at the current time (sub-frame k - 1), drawn only when it
        // changed: the sun moved, an occluder moved, or the map's centre or window
        // stepped on. Only the window is drawn; the rest stays cleared (lit).
        let shadow_fresh = self.shadow_key.as_ref() == Some(&shadow_key);
        if !shadow_fresh {
            self.shadow_current = self.shadow_target(target_size);
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("shadow"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.shadow_targets[self.shadow_current].view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if x1 > x0 && y1 > y0 {
                pass.set_pipeline(&self.shadow_pipeline);
                pass.set_scissor_rect(0, 0, x1 - x0, y1 - y0);
                let window_clip = window_clip_from_world(&light_view_proj, shadow_key.window);
                let casters = self.visible_ranges(&window_clip, true);
                self.draw_geometry(&mut pass, k - 1, (k - 1) as u32 * align as u32, &casters);
            }
        }
        for (s, (_, pose)) in poses.iter().enumerate() {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("world"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.hdr_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        // Without blending, geometry and sky cover every pixel: nothing
                        // to clear. Blended sub-frames add up from black.
                        load: if s == 0 && k > 1 {
                            wgpu::LoadOp::Clear(wgpu::Color::BLACK)
                        } else {
                            wgpu::LoadOp::Load
                        },
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let blend = k > 1;
            let offset = s as u32 * align as u32;
            pass.set_bind_group(
                2,
                &self.shadow_targets[self.shadow_current].material_bind,
                &[],
            );
            let visible = self.visible_ranges(&self.clip_from_world(pose), false);
            if blend {
                pass.set_pipeline(&self.world_depth_pipeline);
                self.draw_geometry(&mut pass, s, offset, &visible);
            }
            pass.set_pipeline(if blend {
                &self.world_blend_pipeline
            } else {
                &self.world_pipeline
            });
            self.draw_geometry(&mut pass, s, offset, &visible);
            // The sky last, at the far plane: the depth test leaves it only the pixels
            // no geometry covered, so it is shaded once per sky pixel.
            pass.set_pipeline(if blend {
                &self.sky_blend_pipeline
            } else {
                &self.sky_pipeline
            });
            pass.set_bind_group(0, &self.globals_bind, &[offset]);
            pass.set_bind_group(1, &self.model_bind, &[0]);
            pass.draw(0..3, 0..1);
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("sensor"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.output_view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        // The full-screen triangle writes every pixel.
                        load: wgpu::LoadOp::Load,
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.sensor_pipeline);
            pass.set_bind_group(0, &self.sensor_bind, &[]);
            pass.draw(0..3, 0..1);
        }
        let (w, h) = (self.camera.width, self.camera.height);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.output,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row_bytes),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
        self.gpu.queue.submit([encoder.finish()]);
        self.shadow_key = Some(shadow_key);

        let (gray, rgba) = self.read_back()?;
        let gray = GrayImage::new(w as usize, h as usize, gray)
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let frame = Frame {
            time_s,
            gray,
            rgba,
            gain: self.gain,
        };
        self.adapt_gain(&frame);
        self.previous = Some((time_s, world_from_camera));
        Ok(frame)
    }

    /// The index of the shadow target of `size` texels, made on first use.
    fn shadow_target(&mut self, size: [u32; 2]) -> usize {
        if let Some(i) = self.shadow_targets.iter().position(|t| t.size == size) {
            return i;
        }
        let texture = target_texture(
            &self.gpu.device,
            "shadow",
            size,
            DEPTH_FORMAT,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        );
        let view = texture.create_view(&Default::default());
        let material_bind = self.material.bind_group(&self.gpu.device, &view);
        self.shadow_targets.push(ShadowTarget {
            size,
            view,
            material_bind,
        });
        self.shadow_targets.len() - 1
    }

    fn globals_stride(&self) -> u64 {
        let align = self.gpu.limits.min_uniform_buffer_offset_alignment as u64;
        GLOBALS_STRIDE.div_ceil(align) * align
    }

    /// Draws the static world (the vertex `ranges` that `visible_ranges` left) and every
    /// occluder as they stand in sub-frame `s`.
    fn draw_geometry(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        s: usize,
        globals_offset: u32,
        ranges: &[Range<u32>],
    ) {
        pass.set_bind_group(0, &self.globals_bind, &[globals_offset]);
        pass.set_bind_group(1, &self.model_bind, &[0]);
        pass.set_vertex_buffer(0, self.static_vertices.slice(..));
        for r in ranges {
            pass.draw(r.clone(), 0..1);
        }
        for (o, (buffer, count)) in self.occluder_vertices.iter().enumerate() {
            let slot = 1 + s * self.occluders.len() + o;
            pass.set_bind_group(
                1,
                &self.model_bind,
                &[(slot as u64 * self.model_stride) as u32],
            );
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..*count, 0..1);
        }
    }

    /// The static vertex ranges that can show in the view `clip_from_world`: the casters
    /// only (the sun's pass) or the whole static world.
    fn visible_ranges(&self, clip_from_world: &Mat4, casters_only: bool) -> Vec<Range<u32>> {
        let mut ranges = Vec::new();
        cull::draw_ranges(&self.caster_chunks, clip_from_world, &mut ranges);
        if !casters_only {
            let mut ground = Vec::new();
            cull::draw_ranges(&self.ground_chunks, clip_from_world, &mut ground);
            ranges.extend(ground);
        }
        ranges
    }

    /// Orthographic view from the sun over the ground around the camera, snapped to
    /// whole shadow texels so shadows do not crawl as the robot moves.
    fn light_matrix(&self, light: &LightKey, world_from_camera: &Pose3) -> Mat4 {
        let sun = light.sun_direction();
        let f = [-sun[0], -sun[1], -sun[2]];
        let up_hint = if f[2].abs() > 0.99 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        };
        let r = normalize(cross(f, up_hint));
        let u = cross(r, f);
        // Centre on the ground ahead of the camera, where shadows are seen.
        let c = world_from_camera.translation_m;
        let fwd = [
            world_from_camera.rotation[0][2],
            world_from_camera.rotation[1][2],
            0.0,
        ];
        let fl = (fwd[0] * fwd[0] + fwd[1] * fwd[1]).sqrt();
        let ahead = if fl > 1e-6 {
            SHADOW_HALF_M * 0.6 / fl
        } else {
            0.0
        };
        let step = |v: f64| (v / SHADOW_STEP_M).round() * SHADOW_STEP_M;
        let focus = [
            step(c[0] + fwd[0] * ahead),
            step(c[1] + fwd[1] * ahead),
            0.0,
        ];
        let texel = 2.0 * SHADOW_HALF_M / SHADOW_SIZE as f64;
        let snap = |v: f64| (v / texel).round() * texel;
        let (fx, fy) = (snap(dot(r, focus)), snap(dot(u, focus)));
        let fz = dot(f, focus) - SHADOW_DEPTH_M / 2.0;
        [
            [
                r[0] / SHADOW_HALF_M,
                r[1] / SHADOW_HALF_M,
                r[2] / SHADOW_HALF_M,
                -fx / SHADOW_HALF_M,
            ],
            [
                u[0] / SHADOW_HALF_M,
                u[1] / SHADOW_HALF_M,
                u[2] / SHADOW_HALF_M,
                -fy / SHADOW_HALF_M,
            ],
            [
                f[0] / SHADOW_DEPTH_M,
                f[1] / SHADOW_DEPTH_M,
                f[2] / SHADOW_DEPTH_M,
                -fz / SHADOW_DEPTH_M,
            ],
            [0.0, 0.0, 0.0, 1.0],
        ]
    }

    /// The texels of the sun's map, `[x0, y0, x1, y1)`, that hold every point the camera
    /// at `world_from_camera` can see within `SHADOW_RANGE_M`: the sector of ground its
    /// view spans (from the azimuths of the render's corner rays) out to that range, at
    /// every height a receiver has, seen from the sun; cut outward to whole tiles.
    fn shadow_window(&self, light_view_proj: &Mat4, world_from_camera: &Pose3) -> [u32; 4] {
        let r = &world_from_camera.rotation;
        let c = world_from_camera.translation_m;
        let azimuth_of = |x: f64, y: f64| {
            let d = [
                r[0][0] * x + r[0][1] * y + r[0][2],
                r[1][0] * x + r[1][1] * y + r[1][2],
            ];
            (d[0].hypot(d[1]) > 1e-3).then(|| d[1].atan2(d[0]))
        };
        let [tx, ty] = self.tan_half_fields();
        let corners = [(-tx, -ty), (tx, -ty), (-tx, ty), (tx, ty)];
        // Centre azimuth and half-angle of the sector; the whole circle when the view
        // looks (nearly) straight up or down.
        let sector = azimuth_of(0.0, 0.0).and_then(|mid| {
            let mut half = 0.0f64;
            for (x, y) in corners {
                let az = azimuth_of(x, y)?;
                let off = (az - mid + PI).rem_euclid(2.0 * PI) - PI;
                half = half.max(off.abs());
            }
            // A margin for the rays between the corners.
            let half = half + 2f64.to_radians();
            (half < 0.45 * PI).then_some((mid, half))
        });
        let (mid, half) = sector.unwrap_or((0.0, PI));
        // The sector's arc by chords that lie outside it.
        let steps = (2.0 * half / 10f64.to_radians()).ceil().max(1.0);
        let step = 2.0 * half / steps;
        let reach = SHADOW_RANGE_M / (step / 2.0).cos();
        let mut ground = vec![[c[0], c[1]]];
        for i in 0..=steps as usize {
            let a = mid - half + step * i as f64;
            ground.push([c[0] + reach * a.cos(), c[1] + reach * a.sin()]);
        }
        let n = SHADOW_SIZE as f64;
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for [x, y] in ground {
            for z in self.receiver_z_m {
                let p = [x, y, z, 1.0];
                let row = |k: usize| (0..4).map(|j| light_view_proj[k][j] * p[j]).sum::<f64>();
                let texel = [(row(0) * 0.5 + 0.5) * n, (0.5 - row(1) * 0.5) * n];
                for k in 0..2 {
                    lo[k] = lo[k].min(texel[k]);
                    hi[k] = hi[k].max(texel[k]);
                }
            }
        }
        let tile = SHADOW_TILE as f64;
        let down = |v: f64| ((v / tile).floor() * tile).clamp(0.0, n) as u32;
        let up = |v: f64| ((v / tile).ceil() * tile).clamp(0.0, n) as u32;
        [down(lo[0]), down(lo[1]), up(hi[0]), up(hi[1])]
    }

    /// Tangents of the perspective render's half fields of view, horizontal and vertical.
    fn tan_half_fields(&self) -> [f64; 2] {
        let [rw, rh] = self.render_size;
        [
            rw as f64 / 2.0 / self.render_focal_px,
            rh as f64 / 2.0 / self.render_focal_px,
        ]
    }

    /// The perspective render's world-to-clip matrix for a camera at `world_from_camera`.
    fn clip_from_world(&self, world_from_camera: &Pose3) -> Mat4 {
        let [tx, ty] = self.tan_half_fields();
        let a = FAR_M / (FAR_M - NEAR_M);
        let b = -FAR_M * NEAR_M / (FAR_M - NEAR_M);
        // Camera frame (x right, y down, z forward) to clip (x right, y up, z 0..1).
        let proj: Mat4 = [
            [1.0 / tx, 0.0, 0.0, 0.0],
            [0.0, -1.0 / ty, 0.0, 0.0],
            [0.0, 0.0, a, b],
            [0.0, 0.0, 1.0, 0.0],
        ];
        let view = pose_to_mat(&world_from_camera.inverse());
        mat_mul(&proj, &view)
    }

    fn globals(
        &self,
        light: &LightKey,
        time_s: f64,
        world_from_camera: &Pose3,
        light_vp: &Mat4,
        weight: f32,
    ) -> Globals {
        let [tx, ty] = self.tan_half_fields();
        let view_proj = self.clip_from_world(world_from_camera);
        let sun = light.sun_direction();
        let col = |j: usize, w: f64| {
            let r = &world_from_camera.rotation;
            [r[0][j] as f32, r[1][j] as f32, r[2][j] as f32, w as f32]
        };
        // Where the baked cloud field (see `cloud_cover_texels`) lies over the ground
        // now: it drifts with the wind.
        let (cloud, cloud_offset) = match &self.lighting.clouds {
            Some(c) => (
                [
                    0.0,
                    (1.0 / (c.scale_m * CLOUD_PERIOD_CELLS)) as f32,
                    c.darkness as f32,
                    1.0,
                ],
                [
                    (c.velocity_mps[0] * time_s) as f32,
                    (c.velocity_mps[1] * time_s) as f32,
                    0.0,
                    0.0,
                ],
            ),
            None => ([0.0; 4], [0.0; 4]),
        };
        let rgb4 = |c: [f32; 3]| [c[0], c[1], c[2], 1.0];
        Globals {
            view_proj: to_gpu(&view_proj),
            light_view_proj: to_gpu(light_vp),
            sun: [
                sun[0] as f32,
                sun[1] as f32,
                sun[2] as f32,
                light.sun_intensity as f32,
            ],
            light: [
                light.ambient_intensity as f32,
                light.sky_intensity as f32,
                0.0,
                weight,
            ],
            cloud,
            cloud_offset,
            zenith: rgb4(self.sky.zenith_rgb),
            horizon: rgb4(self.sky.horizon_rgb),
            cam_right: col(0, tx),
            cam_down: col(1, ty),
            cam_fwd: col(2, 0.0),
        }
    }

    fn sensor_uniform(&self, seed: [u32; 2]) -> SensorUniform {
        let c = &self.camera;
        let (kind, k1, k2) = match c.lens {
            Lens::Pinhole => (0.0, 0.0, 0.0),
            Lens::BrownConrady { k1, k2 } => (1.0, k1, k2),
            Lens::Fisheye => (2.0, 0.0, 0.0),
        };
        SensorUniform {
            size: [
                c.width as f32,
                c.height as f32,
                self.render_size[0] as f32,
                self.render_size[1] as f32,
            ],
            lens: [kind, k1 as f32, k2 as f32, c.focal_px() as f32],
            render: [
                self.render_focal_px as f32,
                c.supersample as f32,
                1.0,
                c.vignetting as f32,
            ],
            noise: [c.read_noise as f32, c.shot_noise as f32, 0.0, 0.0],
            // The per-frame part of the shader's noise hash (see sensor.wgsl).
            seed: [pcg(seed[0] ^ pcg(seed[1])), 0, 0, 0],
        }
    }

    /// The frame's gray and RGBA from the read-back buffer.
    fn read_back(&self) -> Result<(Vec<u8>, Vec<u8>), RenderError> {
        let slice = self.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.gpu
            .device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        // Row by row, the RGBA copied whole: this loop runs on the app thread while the
        // rasteriser threads wait for the next frame, so every microsecond counts.
        let mut gray = vec![0u8; w * h];
        let mut rgba = Vec::with_capacity(4 * w * h);
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            let rows = data.chunks(self.padded_row_bytes as usize);
            for (row, gray_row) in rows.zip(gray.chunks_exact_mut(w)) {
                let row = &row[..4 * w];
                rgba.extend_from_slice(row);
                for (px, g) in row.chunks_exact(4).zip(gray_row.iter_mut()) {
                    *g = luma(px[0], px[1], px[2]);
                }
            }
        }
        self.readback.unmap();
        Ok((gray, rgba))
    }

    /// Auto-gain: moves the gain so the mean gray approaches the target, a fraction
    /// `1 - exp(-dt/τ)` of the way (in log brightness) per frame.
    fn adapt_gain(&mut self, frame: &Frame) {
        let Some(ag) = self.camera.auto_gain else {
            return;
        };
        let Some((t0, _)) = self.previous else { return };
        let dt = frame.time_s - t0;
        if dt <= 0.0 {
            return;
        }
        let lin = |gray: f64| crate::camera::srgb_decode(gray.max(0.5) / 255.0);
        let ratio = (lin(ag.target_gray) / lin(frame.mean_gray())).clamp(1.0 / 64.0, 64.0);
        let step = 1.0 - (-dt / ag.time_constant_s).exp();
        self.gain = (self.gain * ratio.powf(step)).clamp(ag.min_gain, ag.max_gain);
    }
}

/// The PCG hash of sensor.wgsl, bit for bit (wrapping u32 arithmetic as WGSL's).
fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// Gray from gamma-encoded RGB as a webcam's Y channel is made (Rec. 601 luma, Y′ =
/// 0.299 R′ + 0.587 G′ + 0.114 B′), rounded.
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((299 * r as u32 + 587 * g as u32 + 114 * b as u32 + 500) / 1000) as u8
}

/// Array-layer count that the GL backend reads as a 2D array: it guesses the view
/// dimension from the layer count (1 → 2D, 6 or a multiple of 6 → cube), so avoid those.
fn gl_safe_layers(layers: u32) -> u32 {
    let mut n = layers.max(2);
    if n.is_multiple_of(6) {
        n += 1;
    }
    n
}

/// The cloud field, one tile of `CLOUD_PERIOD_CELLS` cloud sizes a side: how much of
/// each point is covered, 0..=255. Three octaves of tileable value noise, thresholded
/// softly at the level that leaves exactly the scene's `cover` of the tile in shade.
/// Baked once because llvmpipe shades every ground pixel: one filtered 8-bit lookup
/// costs a fraction of the twelve lattice hashes per pixel it replaces.
fn cloud_cover_texels(clouds: Option<&qualnav_scenes::model::Clouds>) -> Vec<u8> {
    use qualnav_scenes::texture::value_noise;
    let side = CLOUD_TEXELS as usize;
    let Some(c) = clouds else {
        return vec![0; side * side];
    };
    let cells = CLOUD_PERIOD_CELLS as i64;
    let noise: Vec<f64> = (0..side * side)
        .map(|i| {
            let u = ((i % side) as f64 + 0.5) / side as f64;
            let v = ((i / side) as f64 + 0.5) / side as f64;
            0.5 * value_noise(u, v, cells, c.seed)
                + 0.3 * value_noise(u, v, 2 * cells, c.seed ^ 0x5bd1)
                + 0.2 * value_noise(u, v, 4 * cells, c.seed ^ 0x9e37)
        })
        .collect();
    // The level that `cover` of the field lies above.
    let mut sorted = noise.clone();
    sorted.sort_by(f64::total_cmp);
    let at = ((1.0 - c.cover.clamp(0.0, 1.0)) * (sorted.len() - 1) as f64).round() as usize;
    let threshold = sorted[at];
    // Soft edges: the shade ramps up over ±0.04 of noise around the level (a few metres).
    noise
        .iter()
        .map(|&n| {
            let t = ((n - (threshold - 0.04)) / 0.08).clamp(0.0, 1.0);
            (t * t * (3.0 - 2.0 * t) * 255.0).round() as u8
        })
        .collect()
}

/// Halves an RGBA8 image (2×2 box filter).
fn downsample(src: &[[u8; 4]], side: usize) -> Vec<[u8; 4]> {
    let half = side / 2;
    let mut out = Vec::with_capacity(half * half);
    for y in 0..half {
        for x in 0..half {
            let mut acc = [0u32; 4];
            for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                let p = src[(2 * y + dy) * side + 2 * x + dx];
                for c in 0..4 {
                    acc[c] += p[c] as u32;
                }
            }
            out.push(acc.map(|v| ((v + 2) / 4) as u8));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clouds(cover: f64, seed: u64) -> qualnav_scenes::model::Clouds {
        qualnav_scenes::model::Clouds {
            cover,
            scale_m: 40.0,
            velocity_mps: [1.0, 0.0],
            darkness: 0.5,
            seed,
        }
    }

    /// The baked field keeps the scene's promise: `cover` is the fraction of the ground
    /// in cloud shadow (a texel counts when more than half covered), for light and
    /// heavy cloud and more than one seed; seeds give different fields; no clouds, no
    /// cover. The tile wraps without a seam: opposite edges differ no more than
    /// neighbouring texels inside do.
    #[test]
    fn baked_cloud_field_covers_the_scenes_fraction_and_tiles() {
        let side = CLOUD_TEXELS as usize;
        for seed in [3, 11] {
            for cover in [0.2, 0.3, 0.5, 0.7] {
                let t = cloud_cover_texels(Some(&clouds(cover, seed)));
                let shaded = t.iter().filter(|&&c| c > 127).count() as f64 / t.len() as f64;
                assert!(
                    (shaded - cover).abs() < 0.01,
                    "cover {cover}, seed {seed}: {shaded:.3} of the ground shaded"
                );
                let step = |a: u8, b: u8| (a as i32 - b as i32).abs();
                let inner = (0..side)
                    .map(|y| step(t[y * side + side / 2], t[y * side + side / 2 + 1]))
                    .max()
                    .unwrap();
                let seam = (0..side)
                    .map(|y| step(t[y * side + side - 1], t[y * side]))
                    .max()
                    .unwrap();
                assert!(seam <= inner.max(8), "seam step {seam} vs inner {inner}");
            }
        }
        assert_ne!(
            cloud_cover_texels(Some(&clouds(0.5, 3))),
            cloud_cover_texels(Some(&clouds(0.5, 11)))
        );
        assert!(cloud_cover_texels(None).iter().all(|&c| c == 0));
    }

    /// Every point the camera sees within `SHADOW_RANGE_M`, at any height a receiver
    /// has, lies in the window of the sun's map that is drawn, whichever way the camera
    /// looks; and the culling matrix of the window is the sun's view cut to it.
    #[test]
    fn shadow_window_holds_every_receiver_in_range() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/parking_lot.toml");
        let scene = Scene::load(path).expect("parking lot world");
        let r = Renderer::new(&scene, &CameraModel::webcam()).expect("renderer");
        let light = r.lighting.at(0.0);
        let [tx, ty] = r.tan_half_fields();
        let [z_lo, z_hi] = r.receiver_z_m;
        assert!(z_lo < 0.0 && z_hi > 10.0, "{z_lo}..{z_hi}");
        let n = SHADOW_SIZE as f64;
        let mut checked = 0;
        for (x, y) in [(-10.0, 0.0), (12.0, 3.0), (30.0, -20.0)] {
            for yaw in (0..360).step_by(15) {
                let robot = Pose3::from_ground(x, y, yaw as f64);
                let cam = robot.compose(&r.camera.mount.robot_from_camera());
                let light_vp = r.light_matrix(&light, &cam);
                let window = r.shadow_window(&light_vp, &cam);
                let [x0, y0, x1, y1] = window;
                let area = ((x1 - x0) * (y1 - y0)) as f64;
                assert!(area < 0.6 * n * n, "yaw {yaw}: window {window:?}");
                let cull = window_clip_from_world(&light_vp, window);
                let (c, rot) = (cam.translation_m, cam.rotation);
                for i in 0..=16 {
                    for j in 0..=12 {
                        let d = [
                            tx * (i as f64 / 8.0 - 1.0),
                            ty * (j as f64 / 6.0 - 1.0),
                            1.0,
                        ];
                        let dir: [f64; 3] =
                            std::array::from_fn(|k| (0..3).map(|m| rot[k][m] * d[m]).sum());
                        for z in [z_lo, 0.0, 2.0, (z_lo + z_hi) / 2.0, z_hi] {
                            let t = (z - c[2]) / dir[2];
                            let p: [f64; 3] = std::array::from_fn(|k| c[k] + t * dir[k]);
                            let range = (p[0] - c[0]).hypot(p[1] - c[1]);
                            if !(t > 0.0 && range <= SHADOW_RANGE_M) {
                                continue;
                            }
                            let h = [p[0], p[1], p[2], 1.0];
                            let row =
                                |m: &Mat4, k: usize| (0..4).map(|j| m[k][j] * h[j]).sum::<f64>();
                            let texel = [
                                (row(&light_vp, 0) * 0.5 + 0.5) * n,
                                (0.5 - row(&light_vp, 1) * 0.5) * n,
                            ];
                            assert!(
                                (x0 as f64..x1 as f64).contains(&texel[0])
                                    && (y0 as f64..y1 as f64).contains(&texel[1]),
                                "yaw {yaw}: {p:?} at texel {texel:?} outside {window:?}"
                            );
                            let clip = [row(&cull, 0), row(&cull, 1)];
                            let want = [
                                2.0 * (texel[0] - x0 as f64) / (x1 - x0) as f64 - 1.0,
                                1.0 - 2.0 * (texel[1] - y0 as f64) / (y1 - y0) as f64,
                            ];
                            assert!(
                                (clip[0] - want[0]).abs() < 1e-9
                                    && (clip[1] - want[1]).abs() < 1e-9,
                                "{clip:?} vs {want:?}"
                            );
                            checked += 1;
                        }
                    }
                }
            }
        }
        assert!(checked > 10_000, "{checked} points checked");
    }

    /// A kept shadow map must give the very frame a freshly drawn one gives: render a
    /// frame after one far away (map redrawn) and after one in the same shadow step (map
    /// kept), and compare both with a new renderer's first frame. (Keeping the far
    /// pose's map instead fails: the parked cars' shadows are in view.)
    #[test]
    fn kept_shadow_map_gives_the_frame_a_fresh_one_gives() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenes/parking_lot.toml");
        let scene = Scene::load(path).expect("parking lot world");
        let mut camera = CameraModel::webcam();
        // Fixed gain: the frames differ only by how the shadow map came to be.
        camera.auto_gain = None;
        let pose = Pose3::from_ground(-10.0, 0.0, 20.0);
        let near = Pose3::from_ground(-10.1, 0.05, 20.0);
        let far = Pose3::from_ground(12.0, 3.0, 200.0);
        let t = 4.0;

        let fresh = Renderer::new(&scene, &camera)
            .expect("renderer")
            .render(&pose, t)
            .expect("frame");
        let mut kept = Renderer::new(&scene, &camera).expect("renderer");
        kept.render(&far, t).expect("frame");
        let key_far = kept.shadow_key.clone();
        let after_far = kept.render(&pose, t).expect("frame");
        assert_ne!(kept.shadow_key, key_far, "a far pose's map is redrawn");
        let key_pose = kept.shadow_key.clone();
        kept.render(&near, t).expect("frame");
        assert_eq!(
            kept.shadow_key, key_pose,
            "the same shadow step keeps the map"
        );
        let after_near = kept.render(&pose, t).expect("frame");
        assert!(
            fresh.gray == after_far.gray,
            "redrawn map changed the frame"
        );
        assert!(fresh.gray == after_near.gray, "kept map changed the frame");
    }
}
