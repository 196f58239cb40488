//! The off-screen renderer: the simulated robot's eyes (ARCHITECTURE.md, "The
//! simulator").
//!
//! Per frame: a depth-only pass from the sun into a shadow map (`shadow`); the lit,
//! textured, depth-tested world (back faces culled; cloud shade looked up in a field
//! baked once, `clouds`) and the sky into an 8-bit image (linear, or sRGB-encoded for a
//! camera with little read noise) that covers the lens's undistorted field
//! (supersampled; `world`); then the sensor pass — the lens remap (true inverse
//! distortion on the GPU), pixel-area integration, vignetting, gain, noise, gamma, 8-bit
//! clipping — and a read-back of gray (for the navigator, paper §III) and RGBA (for
//! viewing; `sensor`). GPU resources are made once (`pipelines`, `resources`); a frame
//! only writes uniforms.
//!
//! The simulator mostly runs on Mesa's software rasterisers (llvmpipe, lavapipe), where
//! a frame's time goes to fragment shading, to the triangles sent, and to passes and
//! clears: hence the culling (`cull`), the sun's pass drawn only where and when it is
//! needed, the baked cloud field and the 8-bit render. Where the time went when this was
//! measured: `docs/render-profile.md`.

mod clouds;
mod cull;
pub mod geometry;
mod gpu;
pub(crate) mod math;
mod painter;
mod pipelines;
mod resources;
mod sensor;
mod shadow;
mod world;

use std::sync::Arc;

pub use gpu::{Gpu, use_one_more_rasteriser_thread};
use qualnav::image::GrayImage;
use qualnav_scenes::{Lighting, Occluder, Scene, Sky};
pub use sensor::luma;
use thiserror::Error;

use crate::camera::{CameraModel, Pose3};
use pipelines::{Layouts, Pipelines};
use resources::{MaterialParts, Uniforms};
use sensor::SensorPass;
use shadow::{ShadowKey, ShadowTarget};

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
    /// are. Packing them to RGB would cost every frame's read-back (on the app thread,
    /// while the rasteriser waits) for the few callers that look at colour; they call
    /// [`rgb`](Self::rgb).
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

/// The perspective render holds exposed radiance (gain applied), clipped at 1 like the
/// sensor's full well, in 8 bits: linear when the camera's read noise hides the steps
/// (from `HDR_LINEAR_MIN_READ_NOISE`), else sRGB-encoded for precision in the shadows.
const HDR_SRGB_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const HDR_LINEAR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
/// Read noise (linear, full well = 1) from which the render is stored linear. Its 8-bit
/// steps of 1/255 round the image by σ = 1/(255 √12) = 0.0011, in the texture itself
/// (fine detail of a dark surface is lost, not just noised), which the sensor's read
/// noise must bury: from this read noise it adds at most 2 % to the noise variance (the
/// webcam's 0.012: 0.8 %). The machine-vision camera's 0.004 would add 8 % and lose the
/// dark detail its features need, so it stays sRGB. Linear storage spares the world pass
/// the sRGB encoding of every pixel and the sensor pass the decoding of four texels per
/// sample.
const HDR_LINEAR_MIN_READ_NOISE: f64 = 0.008;
const LENS_MAP_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const OUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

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

    pipelines: Pipelines,
    uniforms: Uniforms,
    material: MaterialParts,
    sensor: SensorPass,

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
    /// The multisampled target the world is drawn into when `camera.multisample` > 1.
    msaa_view: Option<wgpu::TextureView>,
    depth_view: wgpu::TextureView,

    gain: f64,
    previous: Option<(f64, Pose3)>,
    /// What the shadow map now holds. A frame with the same key draws nothing new into
    /// it, so it keeps it.
    shadow_key: Option<ShadowKey>,
    /// Lowest and highest point of anything that can receive a shadow, metres.
    receiver_z_m: [f64; 2],
    /// Whether leaves flutter in a wind (then every frame's shadow map is drawn anew).
    leaves_flutter: bool,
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
        let (render_size, focal) = perspective_render(&gpu, camera);
        let hdr_format = if camera.read_noise >= HDR_LINEAR_MIN_READ_NOISE {
            HDR_LINEAR_FORMAT
        } else {
            HDR_SRGB_FORMAT
        };
        let layouts = Layouts::new(device);
        // Four samples per pixel are guaranteed for these formats by WebGPU (no adapter
        // feature needed), and the camera allows only 1 or 4.
        let samples = camera.multisample;
        let (pipelines, lens_map_pipeline) =
            Pipelines::new(device, &layouts, hdr_format, camera.supersample, samples);
        let subframes = camera
            .motion_blur
            .map_or(1, |m| m.samples as usize)
            .min(resources::MAX_SUBFRAMES);
        let globals_size = std::mem::size_of::<world::Globals>() as u64;
        let occluder_count = world.occluders.len();
        let uniforms = Uniforms::new(&gpu, &layouts, subframes, occluder_count, globals_size);
        let (albedo_view, albedo_sampler) = resources::albedo_array(&gpu, &world.layers)?;
        let clouds = scene.lighting.clouds.as_ref();
        let (cloud_view, cloud_sampler) = clouds::cloud_field(device, &gpu.queue, clouds);

        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let sampled = wgpu::TextureUsages::TEXTURE_BINDING;
        let target = |label, format, usage| {
            let texture = resources::target_texture(device, label, render_size, format, usage);
            texture.create_view(&Default::default())
        };
        let hdr_view = target("hdr", hdr_format, attach | sampled);
        // With multisampling the world is drawn into a target of `samples` samples per
        // pixel, resolved into `hdr_view` at the end of the last pass; the depth has the
        // world's samples per pixel either way.
        let multisampled = |label, format| {
            resources::multisampled_target(device, label, render_size, format, attach, samples)
                .create_view(&Default::default())
        };
        let msaa_view = (samples > 1).then(|| multisampled("hdr msaa", hdr_format));
        let depth_view = multisampled("depth", DEPTH_FORMAT);
        let (sensor, lens_map) = SensorPass::new(device, camera, &layouts.sensor, &hdr_view);
        let material = MaterialParts {
            layout: layouts.material,
            albedo_view,
            albedo_sampler,
            shadow_sampler: resources::shadow_sampler(device),
            cloud_view,
            cloud_sampler,
        };

        let static_vertices = resources::vertex_buffer(device, "static", &world.statics);
        let occluder_vertices = world
            .occluders
            .iter()
            .map(|v| {
                (
                    resources::vertex_buffer(device, "occluder", v),
                    v.len() as u32,
                )
            })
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
            pipelines,
            uniforms,
            material,
            sensor,
            caster_chunks: cull::chunks(&world.statics, 0..world.casters),
            ground_chunks: cull::chunks(&world.statics, world.casters..world.statics.len()),
            static_vertices,
            occluder_vertices,
            shadow_targets: Vec::new(),
            shadow_current: 0,
            hdr_view,
            msaa_view,
            depth_view,
            gain: camera.exposure_gain,
            previous: None,
            shadow_key: None,
            receiver_z_m: shadow::receiver_heights(&world, &scene.occluders),
            leaves_flutter: world.statics.iter().any(|v| v.flutter_rate != 0.0),
            triangles,
            textured_objects: world.textured_objects,
            gpu,
        };
        renderer.draw_lens_map(&lens_map_pipeline, &lens_map);
        Ok(renderer)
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
        let poses = self.subframe_poses(&world_from_camera, time_s);
        let mut shadow = self.plan_shadow(&light, &world_from_camera);
        self.write_world_uniforms(&light, &poses, &shadow.clip, &mut shadow.key);
        self.write_sensor_uniform(time_s);

        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        self.encode_shadow_pass(&mut encoder, &shadow, self.subframes);
        self.encode_world_passes(&mut encoder, &poses);
        self.encode_sensor_pass(&mut encoder);
        self.gpu.queue.submit([encoder.finish()]);
        self.shadow_key = Some(shadow.key);

        let frame = self.read_frame(time_s)?;
        self.adapt_gain(&frame);
        self.previous = Some((time_s, world_from_camera));
        Ok(frame)
    }
}

/// Size (pixels) and focal length (pixels per normalised unit) of the perspective
/// render, which must cover every ray the lens maps into the image.
fn perspective_render(gpu: &Gpu, camera: &CameraModel) -> ([u32; 2], f64) {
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
    ([size[0] as u32, size[1] as u32], focal)
}
