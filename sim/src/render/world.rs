//! The world pass: the lit, textured, depth-tested world (back faces culled) and the
//! sky into the perspective render, once per sub-frame of the exposure (motion blur),
//! and the per-frame uniforms it reads.

use std::ops::Range;

use qualnav_scenes::LightKey;

use super::math::{Mat4, interpolate, mat_mul, pose_to_mat, to_gpu};
use super::shadow::ShadowKey;
use super::{Renderer, clouds, cull};
use crate::camera::Pose3;

const NEAR_M: f64 = 0.05;
const FAR_M: f64 = 1000.0;

/// The world shader's per-sub-frame uniforms (world.wgsl's `Globals`).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Globals {
    view_proj: [[f32; 4]; 4],
    light_view_proj: [[f32; 4]; 4],
    sun: [f32; 4],
    fill: [f32; 4],
    light: [f32; 4],
    cloud: [f32; 4],
    cloud_offset: [f32; 4],
    zenith: [f32; 4],
    horizon: [f32; 4],
    cam_right: [f32; 4],
    cam_down: [f32; 4],
    cam_fwd: [f32; 4],
}

impl Renderer {
    /// Sub-frames over the exposure (motion blur): from the pose `exposure_s` before
    /// now (interpolated from the previous frame) to now; their times and poses.
    pub(super) fn subframe_poses(
        &self,
        world_from_camera: &Pose3,
        time_s: f64,
    ) -> Vec<(f64, Pose3)> {
        let k = self.subframes;
        let mut poses = Vec::with_capacity(k);
        for s in 0..k {
            let (t, pose) = match (self.camera.motion_blur, &self.previous) {
                (Some(mb), Some((t0, p0))) if k > 1 && time_s > *t0 => {
                    let back = mb.exposure_s * (k - 1 - s) as f64 / (k - 1) as f64;
                    let f = (1.0 - back / (time_s - t0)).clamp(0.0, 1.0);
                    (time_s - back, interpolate(p0, world_from_camera, f))
                }
                _ => (time_s, *world_from_camera),
            };
            poses.push((t, pose));
        }
        poses
    }

    /// Writes every sub-frame's globals and occluder models, adding the occluders'
    /// poses at the current time (the last sub-frame) to `shadow_key`, and that time
    /// where leaves flutter.
    pub(super) fn write_world_uniforms(
        &self,
        light: &LightKey,
        poses: &[(f64, Pose3)],
        shadow_clip: &Mat4,
        shadow_key: &mut ShadowKey,
    ) {
        let k = self.subframes;
        // The gain scales radiance before the 8-bit render target clips it, as exposure
        // does before a sensor saturates; sub-frames share it.
        let weight = (self.gain / k as f64) as f32;
        let u = &self.uniforms;
        for (s, (t, pose)) in poses.iter().enumerate() {
            let globals = self.globals(light, *t, pose, shadow_clip, weight);
            if s == k - 1 && self.leaves_flutter {
                shadow_key.flutter_time_s = Some(*t as f32);
            }
            self.gpu.queue.write_buffer(
                &u.globals_buffer,
                s as u64 * u.globals_stride,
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
                    &u.model_buffer,
                    slot as u64 * u.model_stride,
                    bytemuck::cast_slice(&model),
                );
            }
        }
    }

    /// One world pass per sub-frame into the perspective render: the geometry, then
    /// the sky.
    pub(super) fn encode_world_passes(
        &self,
        encoder: &mut wgpu::CommandEncoder,
        poses: &[(f64, Pose3)],
    ) {
        let k = self.subframes;
        let p = &self.pipelines;
        for (s, (_, pose)) in poses.iter().enumerate() {
            // Multisampled, the sub-frames add up in the samples, which are resolved
            // into the perspective render once, after the last.
            let (view, resolve_target) = match &self.msaa_view {
                Some(msaa) => (msaa, (s + 1 == poses.len()).then_some(&self.hdr_view)),
                None => (&self.hdr_view, None),
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("world"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target,
                    ops: wgpu::Operations {
                        // Without blending, geometry and sky cover every pixel: nothing
                        // to clear. Blended sub-frames add up from black.
                        load: if s == 0 && k > 1 {
                            wgpu::LoadOp::Clear(wgpu::Color::BLACK)
                        } else {
                            wgpu::LoadOp::Load
                        },
                        // Once resolved, the samples are not needed again: the next frame
                        // covers or clears every one of them.
                        store: if resolve_target.is_some() {
                            wgpu::StoreOp::Discard
                        } else {
                            wgpu::StoreOp::Store
                        },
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
            let offset = s as u32 * self.uniforms.globals_stride as u32;
            pass.set_bind_group(
                2,
                &self.shadow_targets[self.shadow_current].material_bind,
                &[],
            );
            let visible = self.visible_ranges(&self.clip_from_world(pose), false);
            if blend {
                pass.set_pipeline(&p.world_depth);
                self.draw_geometry(&mut pass, s, offset, &visible);
            }
            pass.set_pipeline(if blend { &p.world_blend } else { &p.world });
            self.draw_geometry(&mut pass, s, offset, &visible);
            // The sky last, at the far plane: the depth test leaves it only the pixels
            // no geometry covered, so it is shaded once per sky pixel.
            pass.set_pipeline(if blend { &p.sky_blend } else { &p.sky });
            pass.set_bind_group(0, &self.uniforms.globals_bind, &[offset]);
            pass.set_bind_group(1, &self.uniforms.model_bind, &[0]);
            pass.draw(0..3, 0..1);
        }
    }

    /// Draws the static world (the vertex `ranges` that `visible_ranges` left) and every
    /// occluder as they stand in sub-frame `s`.
    pub(super) fn draw_geometry(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        s: usize,
        globals_offset: u32,
        ranges: &[Range<u32>],
    ) {
        let u = &self.uniforms;
        pass.set_bind_group(0, &u.globals_bind, &[globals_offset]);
        pass.set_bind_group(1, &u.model_bind, &[0]);
        pass.set_vertex_buffer(0, self.static_vertices.slice(..));
        for r in ranges {
            pass.draw(r.clone(), 0..1);
        }
        for (o, (buffer, count)) in self.occluder_vertices.iter().enumerate() {
            let slot = 1 + s * self.occluders.len() + o;
            pass.set_bind_group(1, &u.model_bind, &[(slot as u64 * u.model_stride) as u32]);
            pass.set_vertex_buffer(0, buffer.slice(..));
            pass.draw(0..*count, 0..1);
        }
    }

    /// The static vertex ranges that can show in the view `clip_from_world`: the casters
    /// only (the sun's pass) or the whole static world.
    pub(super) fn visible_ranges(
        &self,
        clip_from_world: &Mat4,
        casters_only: bool,
    ) -> Vec<Range<u32>> {
        let mut ranges = Vec::new();
        cull::draw_ranges(&self.caster_chunks, clip_from_world, &mut ranges);
        if !casters_only {
            let mut ground = Vec::new();
            cull::draw_ranges(&self.ground_chunks, clip_from_world, &mut ground);
            ranges.extend(ground);
        }
        ranges
    }

    /// Tangents of the perspective render's half fields of view, horizontal and vertical.
    pub(super) fn tan_half_fields(&self) -> [f64; 2] {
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
        let (cloud, cloud_offset) = clouds::cloud_uniforms(self.lighting.clouds.as_ref(), time_s);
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
            fill: self.lighting.fill.map_or([0.0; 4], |f| {
                let d = f.direction();
                [d[0] as f32, d[1] as f32, d[2] as f32, f.intensity as f32]
            }),
            light: [
                light.ambient_intensity as f32,
                light.sky_intensity as f32,
                time_s as f32,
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
}
