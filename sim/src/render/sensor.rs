//! The sensor pass and the read-back: the lens remap (true inverse distortion on the
//! GPU, computed once into a lens map), pixel-area integration, vignetting, gain, noise,
//! gamma and 8-bit clipping (sensor.wgsl), then gray (for the navigator, paper §III)
//! and RGBA (for viewing) read back from the GPU; and the auto-gain that follows.

use qualnav::image::GrayImage;

use super::{Frame, LENS_MAP_FORMAT, OUT_FORMAT, RenderError, Renderer, resources};
use crate::camera::{CameraModel, Lens};

/// The sensor shader's uniforms (sensor.wgsl's `Sensor`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct SensorUniform {
    size: [f32; 4],
    lens: [f32; 4],
    render: [f32; 4],
    noise: [f32; 4],
    seed: [u32; 4],
}

/// The sensor pass's uniforms, bind group, output image and read-back buffer.
pub(super) struct SensorPass {
    buffer: wgpu::Buffer,
    bind: wgpu::BindGroup,
    output: wgpu::Texture,
    output_view: wgpu::TextureView,
    readback: wgpu::Buffer,
    padded_row_bytes: u32,
}

/// What drawing the lens map needs, once: the map and a bind group that reads no map.
pub(super) struct LensMap {
    view: wgpu::TextureView,
    bind: wgpu::BindGroup,
}

impl SensorPass {
    /// The sensor pass of `camera`, reading the perspective render `hdr_view`.
    pub(super) fn new(
        device: &wgpu::Device,
        camera: &CameraModel,
        layout: &wgpu::BindGroupLayout,
        hdr_view: &wgpu::TextureView,
    ) -> (SensorPass, LensMap) {
        let attach = wgpu::TextureUsages::RENDER_ATTACHMENT;
        let sampled = wgpu::TextureUsages::TEXTURE_BINDING;
        let target = |label, size, format, usage| {
            resources::target_texture(device, label, size, format, usage)
        };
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
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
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
        let bind_with = |map: &wgpu::TextureView| {
            let bound = [
                buffer.as_entire_binding(),
                wgpu::BindingResource::TextureView(hdr_view),
                wgpu::BindingResource::Sampler(&hdr_sampler),
                wgpu::BindingResource::TextureView(map),
            ];
            resources::bind_group(device, "sensor", layout, bound)
        };
        let map_bind = bind_with(&placeholder_view);
        let bind = bind_with(&lens_map_view);
        let sensor = SensorPass {
            buffer,
            bind,
            output,
            output_view,
            readback,
            padded_row_bytes,
        };
        let map = LensMap {
            view: lens_map_view,
            bind: map_bind,
        };
        (sensor, map)
    }
}

impl Renderer {
    /// Computes the lens remap on the GPU, once: where each output sub-sample's ray
    /// lands in the perspective render, and its vignetting.
    pub(super) fn draw_lens_map(&self, pipeline: &wgpu::RenderPipeline, map: &LensMap) {
        let sensor = self.sensor_uniform([0, 0]);
        self.gpu
            .queue
            .write_buffer(&self.sensor.buffer, 0, bytemuck::bytes_of(&sensor));
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("lens map"),
            });
        let clear = wgpu::LoadOp::Clear(wgpu::Color::BLACK);
        let target = (&map.view, clear);
        self.encode_full_screen(&mut encoder, "lens map", target, pipeline, &map.bind);
        self.gpu.queue.submit([encoder.finish()]);
    }

    /// Writes the sensor uniforms of the frame at `time_s`.
    pub(super) fn write_sensor_uniform(&self, time_s: f64) {
        let noise_seed = {
            // The same camera seed and time give the same noise.
            let h = self.camera.seed ^ time_s.to_bits().wrapping_mul(0x9E37_79B9_7F4A_7C15);
            [(h & 0xFFFF_FFFF) as u32, (h >> 32) as u32]
        };
        let sensor = self.sensor_uniform(noise_seed);
        self.gpu
            .queue
            .write_buffer(&self.sensor.buffer, 0, bytemuck::bytes_of(&sensor));
    }

    /// The sensor pass into the output image and its copy into the read-back buffer.
    pub(super) fn encode_sensor_pass(&self, encoder: &mut wgpu::CommandEncoder) {
        let s = &self.sensor;
        let pipeline = &self.pipelines.sensor;
        // The full-screen triangle writes every pixel: nothing to clear.
        let target = (&s.output_view, wgpu::LoadOp::Load);
        self.encode_full_screen(encoder, "sensor", target, pipeline, &s.bind);
        let (w, h) = (self.camera.width, self.camera.height);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &s.output,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &s.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(s.padded_row_bytes),
                    rows_per_image: Some(h),
                },
            },
            wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
        );
    }

    /// A pass that draws the full-screen triangle of sensor.wgsl into a `target` view,
    /// loaded as it says.
    fn encode_full_screen(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        label: &str,
        (view, load): (&wgpu::TextureView, wgpu::LoadOp<wgpu::Color>),
        pipeline: &wgpu::RenderPipeline,
        bind: &wgpu::BindGroup,
    ) {
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some(label),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load,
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
            noise: [
                c.read_noise as f32,
                c.shot_noise as f32,
                c.analog_gain(self.gain) as f32,
                0.0,
            ],
            // The per-frame part of the shader's noise hash (see sensor.wgsl).
            seed: [pcg(seed[0] ^ pcg(seed[1])), 0, 0, 0],
        }
    }

    /// The frame at `time_s` from the read-back buffer, once the GPU has finished it.
    pub(super) fn read_frame(&self, time_s: f64) -> Result<Frame, RenderError> {
        let (gray, rgba) = self.read_back()?;
        let (w, h) = (self.camera.width, self.camera.height);
        let gray = GrayImage::new(w as usize, h as usize, gray)
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        Ok(Frame {
            time_s,
            gray,
            rgba,
            gain: self.gain,
        })
    }

    /// The frame's gray and RGBA from the read-back buffer.
    fn read_back(&self) -> Result<(Vec<u8>, Vec<u8>), RenderError> {
        let readback = &self.sensor.readback;
        let slice = readback.slice(..);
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
            let rows = data.chunks(self.sensor.padded_row_bytes as usize);
            for (row, gray_row) in rows.zip(gray.chunks_exact_mut(w)) {
                let row = &row[..4 * w];
                rgba.extend_from_slice(row);
                for (px, g) in row.chunks_exact(4).zip(gray_row.iter_mut()) {
                    *g = luma(px[0], px[1], px[2]);
                }
            }
        }
        readback.unmap();
        Ok((gray, rgba))
    }

    /// Auto-gain: moves the gain so the mean gray approaches the target, a fraction
    /// `1 - exp(-dt/τ)` of the way (in log brightness) per frame.
    pub(super) fn adapt_gain(&mut self, frame: &Frame) {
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
