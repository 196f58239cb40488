//! Sun shadows: a depth-only pass from the sun into a shadow map, drawn only in the
//! window of the map that holds what the camera sees within `SHADOW_RANGE_M`, into a
//! texture of about the window's size, and skipped while the sun, the occluders and
//! that window stay put.
//!
//! On Mesa's software rasterisers the sun's pass costs the casters' area in the sun's
//! view, and the buildings around a parking lot fill most of a 60 m map: hence the
//! window, the small targets and the re-use of a map that is still right.

use std::f64::consts::PI;

use qualnav_scenes::{LightKey, Occluder};

use super::math::{Mat4, cross, dot, normalize, to_gpu};
use super::{DEPTH_FORMAT, Renderer, geometry, resources};
use crate::camera::Pose3;

/// Side of the sun's shadow map, texels, and the half-width of ground it covers, metres.
pub(super) const SHADOW_SIZE: u32 = 1024;
const SHADOW_HALF_M: f64 = 30.0;
/// The shadow map's centre moves in steps of this, metres: a whole number of texels (so
/// the texel grid stays fixed in the world and shadows do not crawl), and coarse enough
/// that a robot driving under a steady sun re-uses the same map for many frames.
const SHADOW_STEP_M: f64 = 64.0 * 2.0 * SHADOW_HALF_M / SHADOW_SIZE as f64;
/// Depth range of the sun's orthographic view, metres.
const SHADOW_DEPTH_M: f64 = 400.0;
/// Surfaces farther than this from the camera (horizontally) get no sun shadows,
/// metres. At 30 m a map texel (5.9 cm) is 0.11° of a webcam's view, a fifth of a
/// pixel: the shadows left out beyond are a few pixels wide.
pub(super) const SHADOW_RANGE_M: f64 = 30.0;
/// The window is cut to whole tiles of llvmpipe's rasteriser (64 texels), which
/// skips the tiles outside the scissor, and so that a robot driving on keeps the same
/// window, and with it the map, for many frames.
const SHADOW_TILE: u32 = 64;
/// The map is drawn into a texture just large enough for the window (its sides rounded
/// up to this many texels, so that a handful of sizes serve every view): the sun's pass
/// clears its whole target, and on llvmpipe clearing the full 1024² map costs more than
/// drawing the window (a webcam's window is at most 640 × 640).
const SHADOW_TARGET_STEP: u32 = 128;

/// What a drawn shadow map depends on: the sun's matrix, the window drawn, every
/// occluder's pose, and the time where leaves flutter in a wind (they cast as they move).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct ShadowKey {
    pub light_view_proj: [[f32; 4]; 4],
    pub window: [u32; 4],
    pub occluders: Vec<[[f32; 4]; 4]>,
    pub flutter_time_s: Option<f32>,
}

/// A depth texture that holds the sun's map for windows of up to its size, and the
/// material bind group that samples it.
pub(super) struct ShadowTarget {
    size: [u32; 2],
    view: wgpu::TextureView,
    pub material_bind: wgpu::BindGroup,
}

/// A frame's shadow map: what it depends on (the occluders' poses still to be added),
/// the sun's view, the size of target that holds its window, and that target's clip
/// space, which both the sun's pass and the lookup use.
pub(super) struct ShadowPlan {
    pub key: ShadowKey,
    light_view_proj: Mat4,
    target_size: [u32; 2],
    pub clip: Mat4,
}

/// Lowest and highest point of the static world and of every occluder on its path,
/// metres.
pub(super) fn receiver_heights(world: &geometry::WorldMesh, occluders: &[Occluder]) -> [f64; 2] {
    let mut z = [f64::INFINITY, f64::NEG_INFINITY];
    let mut take = |v: f64| {
        z[0] = z[0].min(v);
        z[1] = z[1].max(v);
    };
    world.statics.iter().for_each(|v| {
        let (z, reach) = (v.position[2] as f64, v.flutter_reach()[2]);
        take(z - reach);
        take(z + reach);
    });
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

impl Renderer {
    /// The shadow map that a camera at `world_from_camera` needs under `light`.
    pub(super) fn plan_shadow(&self, light: &LightKey, world_from_camera: &Pose3) -> ShadowPlan {
        let light_view_proj = self.light_matrix(light, world_from_camera);
        let key = ShadowKey {
            light_view_proj: to_gpu(&light_view_proj),
            window: self.shadow_window(&light_view_proj, world_from_camera),
            occluders: Vec::with_capacity(self.occluders.len()),
            flutter_time_s: None,
        };
        // The window's texels go to the top-left corner of a target of the next size up,
        // whose clip space both the sun's pass and the lookup use: the same texel grid,
        // shifted by whole texels.
        let [x0, y0, x1, y1] = key.window;
        let round_up = |v: u32| {
            v.div_ceil(SHADOW_TARGET_STEP)
                .clamp(1, SHADOW_SIZE / SHADOW_TARGET_STEP)
                * SHADOW_TARGET_STEP
        };
        let target_size = [round_up(x1 - x0), round_up(y1 - y0)];
        let clip = window_clip_from_world(
            &light_view_proj,
            [x0, y0, x0 + target_size[0], y0 + target_size[1]],
        );
        ShadowPlan {
            key,
            light_view_proj,
            target_size,
            clip,
        }
    }

    /// The sun's view at the current time (sub-frame `k - 1`), drawn only when it
    /// changed: the sun moved, an occluder moved, or the map's centre or window stepped
    /// on. Only the window is drawn; the rest stays cleared (lit).
    pub(super) fn encode_shadow_pass(
        &mut self,
        encoder: &mut wgpu::CommandEncoder,
        plan: &ShadowPlan,
        k: usize,
    ) {
        if self.shadow_key.as_ref() == Some(&plan.key) {
            return;
        }
        self.shadow_current = self.shadow_target(plan.target_size);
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
        let [x0, y0, x1, y1] = plan.key.window;
        if x1 > x0 && y1 > y0 {
            pass.set_pipeline(&self.pipelines.shadow);
            pass.set_scissor_rect(0, 0, x1 - x0, y1 - y0);
            let window_clip = window_clip_from_world(&plan.light_view_proj, plan.key.window);
            let casters = self.visible_ranges(&window_clip, true);
            let offset = (k - 1) as u32 * self.uniforms.globals_stride as u32;
            self.draw_geometry(&mut pass, k - 1, offset, &casters);
        }
    }

    /// The index of the shadow target of `size` texels, made on first use.
    fn shadow_target(&mut self, size: [u32; 2]) -> usize {
        if let Some(i) = self.shadow_targets.iter().position(|t| t.size == size) {
            return i;
        }
        let texture = resources::target_texture(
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
        let c = world_from_camera.translation_m;
        let (mid, half) = self.view_sector(world_from_camera);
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

    /// Centre azimuth and half-angle of the sector of ground the view spans, radians;
    /// the whole circle when the view looks (nearly) straight up or down.
    fn view_sector(&self, world_from_camera: &Pose3) -> (f64, f64) {
        let r = &world_from_camera.rotation;
        let azimuth_of = |x: f64, y: f64| {
            let d = [
                r[0][0] * x + r[0][1] * y + r[0][2],
                r[1][0] * x + r[1][1] * y + r[1][2],
            ];
            (d[0].hypot(d[1]) > 1e-3).then(|| d[1].atan2(d[0]))
        };
        let [tx, ty] = self.tan_half_fields();
        let corners = [(-tx, -ty), (tx, -ty), (-tx, ty), (tx, ty)];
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
        sector.unwrap_or((0.0, PI))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::CameraModel;
    use qualnav_scenes::Scene;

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
