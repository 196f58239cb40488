//! The renderer's GPU resources besides its pipelines: uniform buffers with their bind
//! groups, the albedo texture array, render targets, vertex buffers, and the material
//! bind group that joins the albedo, the shadow map and the cloud field.

use wgpu::util::DeviceExt;

use super::math::{pose_to_mat, to_gpu};
use super::pipelines::Layouts;
use super::{Gpu, RenderError, geometry};
use crate::camera::Pose3;

/// Sub-frames of motion blur the globals buffer has room for.
pub(super) const MAX_SUBFRAMES: usize = 8;
/// Bytes a sub-frame's globals take at least (before the device's offset alignment).
const GLOBALS_STRIDE: u64 = 512;

/// A bind group over `resources`, bound at 0, 1, 2… in order.
pub(super) fn bind_group<'a>(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    resources: impl IntoIterator<Item = wgpu::BindingResource<'a>>,
) -> wgpu::BindGroup {
    let entries: Vec<_> = resources
        .into_iter()
        .enumerate()
        .map(|(binding, resource)| wgpu::BindGroupEntry {
            binding: binding as u32,
            resource,
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout,
        entries: &entries,
    })
}

/// A 2D texture of one level, to render into or sample.
pub(super) fn target_texture(
    device: &wgpu::Device,
    label: &str,
    size: [u32; 2],
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    multisampled_target(device, label, size, format, usage, 1)
}

/// A 2D render target of one level with `samples` samples per pixel.
pub(super) fn multisampled_target(
    device: &wgpu::Device,
    label: &str,
    size: [u32; 2],
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
    samples: u32,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: samples,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// The uniform buffers with one slot per sub-frame (globals) and per drawn model (the
/// static world's identity, then every occluder in every sub-frame), and their bind
/// groups, bound with dynamic offsets.
pub(super) struct Uniforms {
    pub globals_buffer: wgpu::Buffer,
    pub globals_bind: wgpu::BindGroup,
    pub globals_stride: u64,
    pub model_buffer: wgpu::Buffer,
    pub model_bind: wgpu::BindGroup,
    pub model_stride: u64,
}

impl Uniforms {
    pub(super) fn new(
        gpu: &Gpu,
        layouts: &Layouts,
        subframes: usize,
        occluders: usize,
        globals_size: u64,
    ) -> Uniforms {
        let device = &gpu.device;
        let align = gpu.limits.min_uniform_buffer_offset_alignment as u64;
        let globals_stride = GLOBALS_STRIDE.div_ceil(align) * align;
        let model_stride = 64u64.div_ceil(align) * align;
        let buffer = |label, size| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let globals_buffer = buffer("globals", globals_stride * MAX_SUBFRAMES as u64);
        let model_slots = 1 + subframes * occluders;
        let model_buffer = buffer("models", model_stride * model_slots as u64);
        let identity = to_gpu(&pose_to_mat(&Pose3::IDENTITY));
        gpu.queue
            .write_buffer(&model_buffer, 0, bytemuck::cast_slice(&identity));
        let slot = |buffer, size| {
            wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer,
                offset: 0,
                size: wgpu::BufferSize::new(size),
            })
        };
        let globals_slot = slot(&globals_buffer, globals_size);
        let globals_bind = bind_group(device, "globals", &layouts.globals, [globals_slot]);
        let model_bind = bind_group(device, "model", &layouts.model, [slot(&model_buffer, 64)]);
        Uniforms {
            globals_buffer,
            globals_bind,
            globals_stride,
            model_buffer,
            model_bind,
            model_stride,
        }
    }
}

/// What a material bind group is made of besides the shadow map.
pub(super) struct MaterialParts {
    pub layout: wgpu::BindGroupLayout,
    pub albedo_view: wgpu::TextureView,
    pub albedo_sampler: wgpu::Sampler,
    pub shadow_sampler: wgpu::Sampler,
    pub cloud_view: wgpu::TextureView,
    pub cloud_sampler: wgpu::Sampler,
}

impl MaterialParts {
    pub(super) fn bind_group(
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
        bind_group(device, "material", &self.layout, resources)
    }
}

/// The sampler of the sun's shadow map: a filtered depth comparison.
pub(super) fn shadow_sampler(device: &wgpu::Device) -> wgpu::Sampler {
    device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("shadow"),
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        compare: Some(wgpu::CompareFunction::LessEqual),
        ..Default::default()
    })
}

/// The albedo texture array with a full mip chain (box-filtered on the CPU), one layer
/// per distinct material, and its sampler.
pub(super) fn albedo_array(
    gpu: &Gpu,
    layers: &geometry::Layers,
) -> Result<(wgpu::TextureView, wgpu::Sampler), RenderError> {
    let tex_size = qualnav_scenes::texture::TEXTURE_SIZE as u32;
    let count = layers.textures.len() as u32;
    if count > gpu.limits.max_texture_array_layers {
        return Err(RenderError::Texture(format!(
            "{count} distinct materials exceed the device's {} texture layers",
            gpu.limits.max_texture_array_layers
        )));
    }
    let mip_levels = tex_size.ilog2() + 1;
    let albedo = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some("albedo"),
        size: wgpu::Extent3d {
            width: tex_size,
            height: tex_size,
            depth_or_array_layers: gl_safe_layers(count),
        },
        mip_level_count: mip_levels,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::Rgba8UnormSrgb,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    for (layer, tex) in layers.textures.iter().enumerate() {
        let mut level: Vec<[u8; 4]> = tex.rgba.clone();
        let mut side = tex_size;
        for mip in 0..mip_levels {
            gpu.queue.write_texture(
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
    let view = albedo.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::D2Array),
        ..Default::default()
    });
    let sampler = gpu.device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("albedo"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        address_mode_w: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        mipmap_filter: wgpu::MipmapFilterMode::Linear,
        ..Default::default()
    });
    Ok((view, sampler))
}

/// A vertex buffer holding `data`.
pub(super) fn vertex_buffer(
    device: &wgpu::Device,
    label: &str,
    data: &[geometry::Vertex],
) -> wgpu::Buffer {
    // An empty buffer is not allowed; a degenerate triangle stands in.
    let fallback = [bytemuck::Zeroable::zeroed(); 3];
    let contents = if data.is_empty() { &fallback[..] } else { data };
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(contents),
        usage: wgpu::BufferUsages::VERTEX,
    })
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
