//! Test-only scene generator: a forward-moving pinhole camera ray-casting a textured
//! box-shaped corridor (two side walls, floor, ceiling, an end wall), each plane painted
//! with multi-scale value noise. Enough to give KLT real corners that expand away from
//! the focus of expansion as the camera moves forward, as in §II-A.
//!
//! World frame: x right, y up, z forward along the corridor; the camera looks along its
//! heading, `yaw_deg` positive to the left (counter-clockwise seen from above), like the
//! drive seam's turn rate.
#![allow(dead_code)] // each test binary uses a different part of this module

use qualnav::drive::{Base, BodyError, Camera, Frame, Velocity};
use qualnav::image::GrayImage;

pub const WIDTH: usize = 320;
pub const HEIGHT: usize = 240;
pub const FPS: f64 = 30.0;

/// A camera pose on the ground plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Lateral position, metres, positive right.
    pub x_m: f64,
    /// Position along the corridor, metres.
    pub z_m: f64,
    /// Heading, degrees, positive left.
    pub yaw_deg: f64,
}

/// The corridor and its camera.
#[derive(Clone, Debug)]
pub struct Scene {
    pub seed: u64,
    /// Side walls at x = ±half_width_m.
    pub half_width_m: f64,
    /// Camera height above the floor, metres.
    pub camera_height_m: f64,
    /// Ceiling height above the camera, metres.
    pub ceiling_above_m: f64,
    /// End wall at this z, metres.
    pub end_z_m: f64,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f64,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            seed: 7,
            half_width_m: 1.5,
            camera_height_m: 0.4,
            ceiling_above_m: 1.6,
            end_z_m: 9.0,
            hfov_deg: 60.0,
        }
    }
}

fn hash(mut v: u64) -> u64 {
    // splitmix64 finaliser
    v = v.wrapping_add(0x9E37_79B9_7F4A_7C15);
    v = (v ^ (v >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    v = (v ^ (v >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    v ^ (v >> 31)
}

fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let h = hash(seed ^ hash((i as u64).wrapping_mul(0x1000_0000_01B3) ^ hash(j as u64)));
    (h >> 11) as f64 / (1u64 << 53) as f64
}

fn value_noise(seed: u64, u: f64, v: f64) -> f64 {
    let (i, j) = (u.floor(), v.floor());
    let (fu, fv) = (u - i, v - j);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (su, sv) = (s(fu), s(fv));
    let (i, j) = (i as i64, j as i64);
    let a = lattice(seed, i, j);
    let b = lattice(seed, i + 1, j);
    let c = lattice(seed, i, j + 1);
    let d = lattice(seed, i + 1, j + 1);
    let top = a + (b - a) * su;
    let bottom = c + (d - c) * su;
    top + (bottom - top) * sv
}

/// Multi-scale noise texture in [0, 1]: `octaves` octaves from 0.8 m down. An octave
/// whose wavelength shrinks below ~1 px fades to mid-gray (a cheap mip-map) so the far
/// end of a grazing surface does not alias into flicker; the fade starts that late so
/// that the texture a feature is made of does not change as the camera approaches.
fn texture(seed: u64, u: f64, v: f64, metres_per_px: f64, octaves: u64) -> f64 {
    let (mut sum, mut total, mut used) = (0.0, 0.0, 0.0);
    let mut wavelength = 0.8;
    let mut amplitude = 1.0;
    for octave in 0..octaves {
        let px = wavelength / metres_per_px.max(1e-6);
        let w = amplitude * ((px - 0.7) / 0.5).clamp(0.0, 1.0);
        if w > 0.0 {
            let seed = seed.wrapping_add(octave * 7919);
            sum += w * value_noise(seed, u / wavelength, v / wavelength);
        }
        used += w;
        total += amplitude;
        wavelength *= 0.5;
        amplitude *= 0.7;
    }
    (sum + 0.5 * (total - used)) / total
}

/// Sensor noise: zero-mean, roughly Gaussian (sum of 4 uniforms), `sigma` gray levels.
pub struct Noise {
    pub sigma: f64,
    pub seed: u64,
}

impl Scene {
    pub fn focal_px(&self) -> f64 {
        (WIDTH as f64 / 2.0) / (self.hfov_deg.to_radians() / 2.0).tan()
    }

    /// Renders the view from `pose`; `noise` adds sensor noise seeded per frame. Each
    /// pixel averages 2×2 rays (a box-filtered pixel), so the texture does not alias.
    pub fn render(&self, pose: Pose, noise: Option<&Noise>, frame_seed: u64) -> GrayImage {
        const SS: usize = 2;
        let (sin, cos) = pose.yaw_deg.to_radians().sin_cos();
        let mut pixels = Vec::with_capacity(WIDTH * HEIGHT);
        let mut rng = noise.map(|n| hash(n.seed ^ hash(frame_seed)));
        for py in 0..HEIGHT {
            for px in 0..WIDTH {
                let mut sum = 0.0;
                for j in 0..SS {
                    for i in 0..SS {
                        let ox = (i as f64 + 0.5) / SS as f64 - 0.5;
                        let oy = (j as f64 + 0.5) / SS as f64 - 0.5;
                        sum += self.ray(pose, sin, cos, px as f64 + ox, py as f64 + oy, SS);
                    }
                }
                let mut value = 40.0 + 180.0 * sum / (SS * SS) as f64;
                if let (Some(n), Some(state)) = (noise, rng.as_mut()) {
                    let mut s = 0.0;
                    for _ in 0..4 {
                        *state = hash(*state);
                        s += (*state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                    }
                    // Sum of 4 U(−½, ½) has variance 1/3.
                    value += n.sigma * s * 3f64.sqrt();
                }
                pixels.push(value.round().clamp(0.0, 255.0) as u8);
            }
        }
        GrayImage::new(WIDTH, HEIGHT, pixels).expect("size matches")
    }

    /// Texture value in [0, 1] seen along the ray through image point (x, y).
    fn ray(&self, pose: Pose, sin: f64, cos: f64, x: f64, y: f64, ss: usize) -> f64 {
        let f = self.focal_px();
        let (cx, cy) = ((WIDTH as f64 - 1.0) / 2.0, (HEIGHT as f64 - 1.0) / 2.0);
        let hw = self.half_width_m;
        let dx_c = (x - cx) / f;
        let dy = -(y - cy) / f;
        // Camera to world: yaw left turns the forward axis toward −x.
        let dx = dx_c * cos - sin;
        let dz = dx_c * sin + cos;
        let norm = (dx * dx + dy * dy + dz * dz).sqrt();
        let mut best = f64::INFINITY;
        let mut hit = (0.0, 0.0, 0u64);
        let mut consider = |t: f64, u: f64, v: f64, plane: u64| {
            if t > 1e-6 && t < best {
                best = t;
                hit = (u, v, plane);
            }
        };
        if dx > 0.0 {
            let t = (hw - pose.x_m) / dx;
            consider(t, pose.z_m + t * dz, t * dy, 1);
        } else if dx < 0.0 {
            let t = (-hw - pose.x_m) / dx;
            consider(t, pose.z_m + t * dz, t * dy, 2);
        }
        if dy < 0.0 {
            consider(self.camera_height_m / -dy, 0.0, 0.0, 3);
        } else if dy > 0.0 {
            consider(self.ceiling_above_m / dy, 0.0, 0.0, 4);
        }
        if dz > 0.0 {
            let t = (self.end_z_m - pose.z_m) / dz;
            consider(t, pose.x_m + t * dx, t * dy, 5);
        }
        let (u, v, plane) = hit;
        // Floor and ceiling are bare: seen at grazing angles, a textured floor aliases
        // into patterns that do not move with the scene. Walls use one brightness scale,
        // so the lines where planes meet are weak edges (an edge along the image motion
        // makes a feature slide: the aperture problem).
        if plane == 3 || plane == 4 {
            return 0.5;
        }
        let along_normal = if plane == 5 { dz } else { dx };
        // Footprint of one sub-sample along the most foreshortened direction.
        let cos_incidence = (along_normal.abs() / norm).max(1e-3);
        let metres_per_sample = best * norm / f / cos_incidence / ss as f64;
        texture(
            self.seed.wrapping_add(plane * 104_729),
            u,
            v,
            metres_per_sample,
            4,
        )
    }
}

/// Poses along the corridor's centre line at `speed_mps`, one per frame at [`FPS`],
/// displaced by `lateral_m` (positive right) and rotated by `yaw_deg` (positive left).
pub fn straight_path(frames: usize, speed_mps: f64, lateral_m: f64, yaw_deg: f64) -> Vec<Pose> {
    (0..frames)
        .map(|i| Pose {
            x_m: lateral_m,
            z_m: speed_mps * i as f64 / FPS,
            yaw_deg,
        })
        .collect()
}

/// Renders a sequence of frames at the poses, timestamped at [`FPS`].
pub fn render_frames(scene: &Scene, poses: &[Pose], noise: Option<&Noise>) -> Vec<Frame> {
    poses
        .iter()
        .enumerate()
        .map(|(i, &pose)| Frame {
            time_s: i as f64 / FPS,
            image: scene.render(pose, noise, i as u64),
        })
        .collect()
}

/// Blanks the left `fraction` of the image columns to a flat gray (an occluder).
pub fn blank(image: &mut GrayImage, fraction: f64) {
    let w = image.width();
    let cols = (fraction * w as f64).round() as usize;
    for row in image.pixels_mut().chunks_mut(w) {
        row[..cols].fill(128);
    }
}

/// A camera replaying recorded frames.
pub struct Recorded {
    frames: std::vec::IntoIter<Frame>,
}

impl Recorded {
    pub fn new(frames: Vec<Frame>) -> Self {
        Self {
            frames: frames.into_iter(),
        }
    }
}

impl Camera for Recorded {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        Ok(self.frames.next())
    }
}

/// A unicycle robot in the corridor: the camera renders its pose, the base integrates
/// the commanded velocity over each frame interval. `occluded(frame)` tells which frames
/// an occluder blanks 60 % of the view.
pub struct Body<'a> {
    pub scene: &'a Scene,
    pub pose: Pose,
    pub velocity: Velocity,
    pub frame: u64,
    pub max_frames: u64,
    pub noise: Noise,
    pub occluded: Box<dyn Fn(u64) -> bool + 'a>,
    pub commands: Vec<Velocity>,
    pub stops: usize,
    /// Forward acceleration and braking limit, m/s²; infinite (the default) takes each
    /// commanded speed at once.
    pub forward_accel_mps2: f64,
    /// Forward speed now, m/s: the commanded one, reached at `forward_accel_mps2`.
    pub forward_mps_now: f64,
}

impl<'a> Body<'a> {
    pub fn new(scene: &'a Scene, pose: Pose, max_frames: u64, noise: Noise) -> Self {
        Self {
            scene,
            pose,
            velocity: Velocity::STOP,
            frame: 0,
            max_frames,
            noise,
            occluded: Box::new(|_| false),
            commands: Vec::new(),
            stops: 0,
            forward_accel_mps2: f64::INFINITY,
            forward_mps_now: 0.0,
        }
    }

    fn advance(&mut self) {
        let dt = 1.0 / FPS;
        let yaw = self.pose.yaw_deg.to_radians();
        let step = self.forward_accel_mps2 * dt;
        let change = self.velocity.forward_mps - self.forward_mps_now;
        self.forward_mps_now += change.clamp(-step, step);
        // Forward is +z at yaw 0; yaw left turns it toward −x.
        self.pose.x_m -= self.forward_mps_now * dt * yaw.sin();
        self.pose.z_m += self.forward_mps_now * dt * yaw.cos();
        self.pose.yaw_deg += self.velocity.turn_rate_dps * dt;
    }
}

/// The camera and base of one body, split so the replay loop can borrow both.
pub struct BodyCamera<'b, 'a>(pub &'b std::cell::RefCell<Body<'a>>);
pub struct BodyBase<'b, 'a>(pub &'b std::cell::RefCell<Body<'a>>);

impl Camera for BodyCamera<'_, '_> {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        let mut body = self.0.borrow_mut();
        if body.frame >= body.max_frames {
            return Ok(None);
        }
        if body.frame > 0 {
            body.advance();
        }
        let i = body.frame;
        let mut image = body.scene.render(body.pose, Some(&body.noise), i);
        if (body.occluded)(i) {
            blank(&mut image, 0.6);
        }
        body.frame += 1;
        Ok(Some(Frame {
            time_s: i as f64 / FPS,
            image,
        }))
    }
}

impl Base for BodyBase<'_, '_> {
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
        let mut body = self.0.borrow_mut();
        body.velocity = velocity;
        body.commands.push(velocity);
        Ok(())
    }

    fn stop(&mut self) -> Result<(), BodyError> {
        let mut body = self.0.borrow_mut();
        body.velocity = Velocity::STOP;
        body.stops += 1;
        Ok(())
    }
}

/// The speed of the taught run in the tests, m/s (the paper's outdoor teaching speed).
pub const SPEED_MPS: f64 = 0.75;
/// Sensor noise of the test camera, gray levels.
pub const SIGMA: f64 = 1.0;
/// Frames of the taught run: five 0.8 s segments at 30 fps, plus the final milestone.
pub const TAUGHT_FRAMES: usize = 121;
/// Extra frames rendered past the end of the taught path for replay, so the last
/// milestone can be passed (and detected) as in a real run.
pub const OVERRUN_FRAMES: usize = 6;

/// The taught run: along the corridor's centre line.
pub fn taught_frames(scene: &Scene) -> Vec<Frame> {
    let poses = straight_path(TAUGHT_FRAMES, SPEED_MPS, 0.0, 0.0);
    render_frames(
        scene,
        &poses,
        Some(&Noise {
            sigma: SIGMA,
            seed: 1,
        }),
    )
}

/// A replay run along the taught path displaced by `lateral_m` and yawed by `yaw_deg`,
/// with its own sensor noise.
pub fn replay_frames(scene: &Scene, lateral_m: f64, yaw_deg: f64, seed: u64) -> Vec<Frame> {
    let poses = straight_path(
        TAUGHT_FRAMES + OVERRUN_FRAMES,
        SPEED_MPS,
        lateral_m,
        yaw_deg,
    );
    render_frames(scene, &poses, Some(&Noise { sigma: SIGMA, seed }))
}

/// Teaches a route from frames with the default (paper) configuration.
pub fn teach(frames: &[Frame]) -> qualnav::route::Route {
    let mut teacher = qualnav::teach::Teacher::new(qualnav::teach::TeachConfig::default())
        .expect("default config is valid");
    for frame in frames {
        teacher
            .step(frame)
            .expect("teaching frames are well formed");
    }
    teacher.finish().expect("the run is long enough")
}
