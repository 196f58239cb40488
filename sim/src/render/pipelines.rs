//! The renderer's bind group layouts and render pipelines: the sun's depth-only pass,
//! the world and the sky (plain, and additive for motion blur's sub-frames), the sensor
//! pass and the lens map.

use super::{DEPTH_FORMAT, LENS_MAP_FORMAT, OUT_FORMAT, geometry};

/// The bind group layouts: per-sub-frame globals, per-model matrix, material (albedo,
/// shadow map, cloud field), sensor.
pub(super) struct Layouts {
    pub globals: wgpu::BindGroupLayout,
    pub model: wgpu::BindGroupLayout,
    pub material: wgpu::BindGroupLayout,
    pub sensor: wgpu::BindGroupLayout,
}

/// The pipelines a frame uses.
pub(super) struct Pipelines {
    pub shadow: wgpu::RenderPipeline,
    pub world: wgpu::RenderPipeline,
    pub world_blend: wgpu::RenderPipeline,
    /// Depth only, before each blended sub-frame (motion blur).
    pub world_depth: wgpu::RenderPipeline,
    pub sky: wgpu::RenderPipeline,
    pub sky_blend: wgpu::RenderPipeline,
    pub sensor: wgpu::RenderPipeline,
}

impl Layouts {
    pub(super) fn new(device: &wgpu::Device) -> Layouts {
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
        let layout = |label, entries: &[wgpu::BindGroupLayoutEntry]| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries,
            })
        };
        let filterable = wgpu::TextureSampleType::Float { filterable: true };
        let d2 = wgpu::TextureViewDimension::D2;
        let filtering = wgpu::SamplerBindingType::Filtering;
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        Layouts {
            globals: layout("globals", &[uniform_entry(0, vf, true)]),
            model: layout(
                "model",
                &[uniform_entry(0, wgpu::ShaderStages::VERTEX, true)],
            ),
            material: layout(
                "material",
                &[
                    texture_entry(0, filterable, wgpu::TextureViewDimension::D2Array),
                    sampler_entry(1, filtering),
                    texture_entry(2, wgpu::TextureSampleType::Depth, d2),
                    sampler_entry(3, wgpu::SamplerBindingType::Comparison),
                    texture_entry(4, filterable, d2),
                    sampler_entry(5, filtering),
                ],
            ),
            sensor: layout(
                "sensor",
                &[
                    uniform_entry(0, fs, false),
                    texture_entry(1, filterable, d2),
                    sampler_entry(2, filtering),
                    texture_entry(3, wgpu::TextureSampleType::Float { filterable: false }, d2),
                ],
            ),
        }
    }
}

fn depth_state(write: bool, compare: wgpu::CompareFunction) -> wgpu::DepthStencilState {
    wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    }
}

/// What the pipelines of world.wgsl share.
struct WorldShader<'a> {
    device: &'a wgpu::Device,
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    hdr_format: wgpu::TextureFormat,
    /// The world and sky passes' samples per pixel (the sun's depth pass has one).
    multisample: wgpu::MultisampleState,
}

impl WorldShader<'_> {
    const VERTEX_ATTRIBUTES: [wgpu::VertexAttribute; 7] = wgpu::vertex_attr_array![
        0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Float32x3, 4 => Uint32,
        5 => Float32x4, 6 => Float32
    ];

    fn vertex_layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<geometry::Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &Self::VERTEX_ATTRIBUTES,
        }
    }

    /// Every surface is wound counter-clockwise seen from the side it shows (sheets are
    /// emitted twice, once per side: `geometry`), so back faces are culled: in the main
    /// pass they would be shaded and then covered, in the sun's pass they would be
    /// drawn for nothing.
    fn primitive() -> wgpu::PrimitiveState {
        wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: Some(wgpu::Face::Back),
            ..Default::default()
        }
    }

    fn shadow(&self, layout: &wgpu::PipelineLayout) -> wgpu::RenderPipeline {
        self.device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("shadow"),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module: &self.module,
                    entry_point: Some("vs_shadow"),
                    compilation_options: Default::default(),
                    buffers: &[Some(Self::vertex_layout())],
                },
                primitive: Self::primitive(),
                depth_stencil: Some(depth_state(true, wgpu::CompareFunction::Less)),
                multisample: Default::default(),
                fragment: None,
                multiview_mask: None,
                cache: None,
            })
    }

    /// The world's geometry, or (`sky`) the full-screen sky, into the perspective render.
    fn pipeline(
        &self,
        sky: bool,
        blend: Option<wgpu::BlendState>,
        depth: wgpu::DepthStencilState,
        write_mask: wgpu::ColorWrites,
    ) -> wgpu::RenderPipeline {
        let vertex_layouts = [Some(Self::vertex_layout())];
        let (label, vs, fs, buffers, primitive) = if sky {
            ("sky", "vs_sky", "fs_sky", &[][..], Default::default())
        } else {
            (
                "world",
                "vs_main",
                "fs_main",
                &vertex_layouts[..],
                Self::primitive(),
            )
        };
        self.device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&self.layout),
                vertex: wgpu::VertexState {
                    module: &self.module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers,
                },
                primitive,
                depth_stencil: Some(depth),
                multisample: self.multisample,
                fragment: Some(wgpu::FragmentState {
                    module: &self.module,
                    entry_point: Some(fs),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: self.hdr_format,
                        blend,
                        write_mask,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
    }
}

impl Pipelines {
    /// The pipelines, rendering into a perspective render of `hdr_format` and a sensor
    /// pass of `supersample` samples per pixel along each axis; and the lens map's.
    pub(super) fn new(
        device: &wgpu::Device,
        layouts: &Layouts,
        hdr_format: wgpu::TextureFormat,
        supersample: u32,
        multisample: u32,
    ) -> (Pipelines, wgpu::RenderPipeline) {
        let pipeline_layout = |label, groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: groups,
                immediate_size: 0,
            })
        };
        let (globals, model) = (Some(&layouts.globals), Some(&layouts.model));
        let world = WorldShader {
            device,
            module: device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("world.wgsl"),
                source: wgpu::ShaderSource::Wgsl(include_str!("world.wgsl").into()),
            }),
            layout: pipeline_layout("world", &[globals, model, Some(&layouts.material)]),
            hdr_format,
            multisample: wgpu::MultisampleState {
                count: multisample,
                ..Default::default()
            },
        };
        let sensor_layout = pipeline_layout("sensor", &[Some(&layouts.sensor)]);
        let (sensor, lens_map) = sensor_pipelines(device, &sensor_layout, supersample);
        let additive = wgpu::BlendState {
            color: wgpu::BlendComponent {
                src_factor: wgpu::BlendFactor::One,
                dst_factor: wgpu::BlendFactor::One,
                operation: wgpu::BlendOperation::Add,
            },
            alpha: wgpu::BlendComponent::REPLACE,
        };
        use wgpu::CompareFunction::{Less, LessEqual};
        let (all, none) = (wgpu::ColorWrites::ALL, wgpu::ColorWrites::empty());
        // The sky is drawn after the geometry at the far plane, where nothing else is.
        let sky_depth = depth_state(false, LessEqual);
        let pipelines = Pipelines {
            shadow: world.shadow(&pipeline_layout("shadow", &[globals, model])),
            world: world.pipeline(false, None, depth_state(true, Less), all),
            // Motion blur adds sub-frames: each must add only its visible surfaces, so a
            // depth-only pass lays the nearest depth first and the blended pass draws
            // the fragments at that depth (without it, surfaces drawn before the nearer
            // one in front of them would be added too).
            world_depth: world.pipeline(false, None, depth_state(true, Less), none),
            world_blend: world.pipeline(false, Some(additive), depth_state(false, LessEqual), all),
            sky: world.pipeline(true, None, sky_depth.clone(), all),
            sky_blend: world.pipeline(true, Some(additive), sky_depth, all),
            sensor,
        };
        (pipelines, lens_map)
    }
}

/// The sensor pass's pipeline and the lens map's, of sensor.wgsl with `supersample`
/// samples per pixel along each axis.
fn sensor_pipelines(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    supersample: u32,
) -> (wgpu::RenderPipeline, wgpu::RenderPipeline) {
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("sensor.wgsl"),
        source: wgpu::ShaderSource::Wgsl(include_str!("sensor.wgsl").into()),
    });
    let ss_constant = [("SS", supersample as f64)];
    let make = |entry: &str, format| {
        let options = wgpu::PipelineCompilationOptions {
            constants: &ss_constant,
            ..Default::default()
        };
        device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some(entry),
            layout: Some(layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_full"),
                compilation_options: options.clone(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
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
    (
        make("fs_sensor", OUT_FORMAT),
        make("fs_lensmap", LENS_MAP_FORMAT),
    )
}
