//! The camera model: resolution, field of view, mounting on the robot, lens distortion,
//! vignetting, exposure and auto-gain, sensor noise, the sRGB curve, 8-bit range, motion blur;
//! presets for the paper's two cameras (§V-C: Logitech QuickCam Pro 4000 webcam,
//! Imaging Source DFK 21F04 with an 8 mm lens). The navigator never sees any of this:
//! the paper's method needs no calibration (§I).
//!
//! Frames: the camera frame is x right, y down, z forward (optical axis); the robot frame
//! is x forward, y left, z up; the world frame is z up. Image coordinates are pixels
//! from the top-left corner of the image, so pixel `(i, j)` covers `[i, i+1) × [j, j+1)`
//! and the principal point is the image centre `(width/2, height/2)`.

/// The sRGB transfer curve (what webcams put out; close to gamma 2.2): linear signal
/// in 0..=1 to encoded value in 0..=1. The sensor's 8-bit output is `round(255 ·
/// srgb_encode(clip(signal)))`.
pub fn srgb_encode(linear: f64) -> f64 {
    let x = linear.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Inverse of [`srgb_encode`].
pub fn srgb_decode(encoded: f64) -> f64 {
    let x = encoded.clamp(0.0, 1.0);
    if x <= 0.040_45 {
        x / 12.92
    } else {
        ((x + 0.055) / 1.055).powf(2.4)
    }
}

/// A rigid transform `a_from_b`: rotation (row-major 3×3) then translation, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose3 {
    pub rotation: [[f64; 3]; 3],
    pub translation_m: [f64; 3],
}

impl Pose3 {
    pub const IDENTITY: Pose3 = Pose3 {
        rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        translation_m: [0.0, 0.0, 0.0],
    };

    /// From a position and yaw (about z, CCW), pitch (about the new y; positive tips
    /// the x axis down) and roll (about the new x), degrees: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_position_ypr(
        position_m: [f64; 3],
        yaw_deg: f64,
        pitch_deg: f64,
        roll_deg: f64,
    ) -> Pose3 {
        let (sy, cy) = yaw_deg.to_radians().sin_cos();
        let (sp, cp) = pitch_deg.to_radians().sin_cos();
        let (sr, cr) = roll_deg.to_radians().sin_cos();
        Pose3 {
            rotation: [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ],
            translation_m: position_m,
        }
    }

    /// A robot standing on flat ground at `(x, y)` facing `yaw_deg`.
    pub fn from_ground(x_m: f64, y_m: f64, yaw_deg: f64) -> Pose3 {
        Pose3::from_position_ypr([x_m, y_m, 0.0], yaw_deg, 0.0, 0.0)
    }

    /// From a unit quaternion `[w, x, y, z]` (as physics engines give) and a translation.
    pub fn from_quaternion(q: [f64; 4], translation_m: [f64; 3]) -> Pose3 {
        let [w, x, y, z] = q;
        let n = (w * w + x * x + y * y + z * z)
            .sqrt()
            .max(f64::MIN_POSITIVE);
        let (w, x, y, z) = (w / n, x / n, y / n, z / n);
        Pose3 {
            rotation: [
                [
                    1.0 - 2.0 * (y * y + z * z),
                    2.0 * (x * y - w * z),
                    2.0 * (x * z + w * y),
                ],
                [
                    2.0 * (x * y + w * z),
                    1.0 - 2.0 * (x * x + z * z),
                    2.0 * (y * z - w * x),
                ],
                [
                    2.0 * (x * z - w * y),
                    2.0 * (y * z + w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ],
            ],
            translation_m,
        }
    }

    /// `self * other`: with `self = a_from_b` and `other = b_from_c`, gives `a_from_c`.
    pub fn compose(&self, other: &Pose3) -> Pose3 {
        let (a, b) = (&self.rotation, &other.rotation);
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        Pose3 {
            rotation: r,
            translation_m: self.transform_point(other.translation_m),
        }
    }

    /// Maps a point from frame b to frame a.
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation_m;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + t[2],
        ]
    }

    /// `b_from_a` from `a_from_b`.
    pub fn inverse(&self) -> Pose3 {
        let r = &self.rotation;
        let rt = [
            [r[0][0], r[1][0], r[2][0]],
            [r[0][1], r[1][1], r[2][1]],
            [r[0][2], r[1][2], r[2][2]],
        ];
        let t = self.translation_m;
        let inv_t = [
            -(rt[0][0] * t[0] + rt[0][1] * t[1] + rt[0][2] * t[2]),
            -(rt[1][0] * t[0] + rt[1][1] * t[1] + rt[1][2] * t[2]),
            -(rt[2][0] * t[0] + rt[2][1] * t[1] + rt[2][2] * t[2]),
        ];
        Pose3 {
            rotation: rt,
            translation_m: inv_t,
        }
    }
}

/// The lens: how a ray's direction maps to the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Lens {
    /// Ideal perspective: `x = X/Z`.
    Pinhole,
    /// Radial Brown–Conrady: `x_d = x_u (1 + k1 r² + k2 r⁴)`, `r² = x_u² + y_u²`, in
    /// normalised coordinates (divided by the focal length). k1 < 0 is barrel.
    BrownConrady { k1: f64, k2: f64 },
    /// Equidistant fisheye: image radius `= f θ`, θ the angle off the optical axis.
    Fisheye,
}

/// Where the camera sits on the robot (robot frame: x forward, y left, z up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    /// Forward of the robot's origin, metres.
    pub forward_m: f64,
    /// Left of the robot's origin, metres.
    pub left_m: f64,
    /// Height of the optical centre above the robot's origin (ground), metres.
    pub height_m: f64,
    /// Downward tilt of the optical axis, degrees (the paper's camera looks straight
    /// ahead, §II: "optical axis parallel to the heading direction").
    pub pitch_down_deg: f64,
}

impl Default for Mount {
    fn default() -> Self {
        // On the front of a Pioneer 3-AT (body top ≈ 0.28 m), looking ahead.
        Mount {
            forward_m: 0.2,
            left_m: 0.0,
            height_m: 0.4,
            pitch_down_deg: 0.0,
        }
    }
}

impl Mount {
    /// `robot_from_camera`: the camera frame (x right, y down, z forward) in the robot.
    pub fn robot_from_camera(&self) -> Pose3 {
        // Camera axes in a level robot: right = -y, down = -z, forward = +x.
        let level = Pose3 {
            rotation: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]],
            translation_m: [0.0; 3],
        };
        let tilt = Pose3::from_position_ypr(
            [self.forward_m, self.left_m, self.height_m],
            0.0,
            self.pitch_down_deg,
            0.0,
        );
        tilt.compose(&level)
    }
}

/// Automatic gain like a webcam's: the gain moves towards the value that puts the mean
/// gray at `target_gray`, with a first-order lag.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AutoGain {
    /// Mean gray level the controller aims for (0..=255).
    pub target_gray: f64,
    /// Time constant of the adaptation, seconds: after a step in the light, the error
    /// in log brightness falls to 1/e in this time.
    pub time_constant_s: f64,
    /// Smallest and largest gain.
    pub min_gain: f64,
    pub max_gain: f64,
}

impl Default for AutoGain {
    fn default() -> Self {
        AutoGain {
            target_gray: 110.0,
            time_constant_s: 0.5,
            min_gain: 0.1,
            max_gain: 16.0,
        }
    }
}

/// Motion blur: the frame averages `samples` renders over the exposure, from the
/// previous frame's pose towards this one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionBlur {
    /// Exposure time, seconds.
    pub exposure_s: f64,
    /// Sub-frames averaged (2..=8).
    pub samples: u32,
}

/// Everything about the simulated camera.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraModel {
    /// Image width and height, pixels.
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view of the focal length, degrees: for the pinhole and
    /// Brown–Conrady lenses `f = (width/2) / tan(hfov/2)`; for the fisheye
    /// `f = (width/2) / (hfov/2 in radians)`. Barrel distortion makes the true field wider.
    pub hfov_deg: f64,
    pub lens: Lens,
    pub mount: Mount,
    /// Fraction by which the image corners are darkened (`1 - v r²`, r = 1 at the corner).
    pub vignetting: f64,
    /// Linear gain applied to the scene radiance (the starting gain with auto-gain).
    pub exposure_gain: f64,
    pub auto_gain: Option<AutoGain>,
    /// Read noise, standard deviation as a fraction of full scale.
    pub read_noise: f64,
    /// Shot noise, standard deviation at full scale (it grows as the square root of the
    /// signal), fraction of full scale.
    pub shot_noise: f64,
    /// The largest gain reached by lengthening the exposure alone. Beyond it the gain is
    /// the sensor's analog gain, which amplifies the read and shot noise with the signal
    /// (a camera's auto-exposure lengthens the exposure to the frame period first, then
    /// raises the gain): a dim scene brightened by gain stays as noisy as it was dim.
    /// The presets take unit gain as half the longest exposure, so 2.
    pub max_exposure_gain: f64,
    /// Seed of the sensor noise.
    pub seed: u64,
    pub motion_blur: Option<MotionBlur>,
    /// Render this many samples per pixel along each axis before the lens remap
    /// (anti-aliasing, like a real sensor integrating over its pixel area).
    pub supersample: u32,
    /// Rasteriser samples per render pixel, 1 or 4 (multisample anti-aliasing): each
    /// pixel is covered by four depth-tested samples and shaded once per triangle, so
    /// the edges between surfaces are integrated over the pixel as a sensor does, while
    /// the textures inside surfaces are filtered already (mip-mapped). At one sample an
    /// edge steps a whole pixel under a subpixel motion. Cheaper than `supersample`,
    /// which shades every sample. The webcam and machine-vision presets use 4 (their
    /// pixels integrate light, and aliased edges cost tracks: results/README.md); the
    /// ideal camera point-samples.
    pub multisample: u32,
}

impl Default for CameraModel {
    fn default() -> Self {
        CameraModel::webcam()
    }
}

/// Names of the presets, for the CLI.
pub const PRESETS: [&str; 3] = ["webcam", "machine-vision", "ideal"];

impl CameraModel {
    /// The paper's consumer webcam (Logitech QuickCam Pro 4000): wide, noticeably
    /// barrel-distorted, noisy, auto-gain, sRGB-encoded, 320×240.
    pub fn webcam() -> CameraModel {
        CameraModel {
            width: 320,
            height: 240,
            hfov_deg: 58.0,
            lens: Lens::BrownConrady {
                k1: -0.22,
                k2: 0.05,
            },
            mount: Mount::default(),
            vignetting: 0.35,
            exposure_gain: 1.0,
            auto_gain: Some(AutoGain::default()),
            read_noise: 0.012,
            shot_noise: 0.02,
            max_exposure_gain: 2.0,
            seed: 1,
            motion_blur: None,
            supersample: 1,
            multisample: 4,
        }
    }

    /// The machine-vision camera of §V-C (Imaging Source DFK 21F04, 8 mm lens on a
    /// 1/4" sensor: about 25° horizontal), little distortion, low noise.
    pub fn machine_vision() -> CameraModel {
        CameraModel {
            width: 320,
            height: 240,
            hfov_deg: 25.4,
            lens: Lens::BrownConrady { k1: -0.02, k2: 0.0 },
            mount: Mount::default(),
            vignetting: 0.08,
            exposure_gain: 1.0,
            auto_gain: Some(AutoGain {
                time_constant_s: 0.25,
                ..AutoGain::default()
            }),
            read_noise: 0.004,
            shot_noise: 0.008,
            max_exposure_gain: 2.0,
            seed: 1,
            motion_blur: None,
            supersample: 1,
            multisample: 4,
        }
    }

    /// A perfect pinhole camera without noise, vignetting or auto-gain (for tests and
    /// for looking at worlds).
    pub fn ideal() -> CameraModel {
        CameraModel {
            width: 320,
            height: 240,
            hfov_deg: 60.0,
            lens: Lens::Pinhole,
            mount: Mount::default(),
            vignetting: 0.0,
            exposure_gain: 1.0,
            auto_gain: None,
            read_noise: 0.0,
            shot_noise: 0.0,
            max_exposure_gain: 2.0,
            seed: 0,
            motion_blur: None,
            supersample: 1,
            multisample: 1,
        }
    }

    /// The part of `gain` that is the sensor's analog gain (≥ 1), amplifying its noise.
    pub fn analog_gain(&self, gain: f64) -> f64 {
        (gain / self.max_exposure_gain).max(1.0)
    }

    /// A preset by name (`webcam`, `machine-vision`, `ideal`).
    pub fn preset(name: &str) -> Option<CameraModel> {
        match name {
            "webcam" => Some(Self::webcam()),
            "machine-vision" => Some(Self::machine_vision()),
            "ideal" => Some(Self::ideal()),
            _ => None,
        }
    }

    /// Focal length, pixels.
    pub fn focal_px(&self) -> f64 {
        let half = self.hfov_deg.to_radians() / 2.0;
        match self.lens {
            Lens::Fisheye => self.width as f64 / 2.0 / half,
            _ => self.width as f64 / 2.0 / half.tan(),
        }
    }

    /// Principal point, pixels.
    pub fn principal_point(&self) -> [f64; 2] {
        [self.width as f64 / 2.0, self.height as f64 / 2.0]
    }

    /// Distorted normalised coordinates of the ray `(x_u, y_u, 1)`.
    pub fn distort(&self, xu: f64, yu: f64) -> [f64; 2] {
        match self.lens {
            Lens::Pinhole => [xu, yu],
            Lens::BrownConrady { k1, k2 } => {
                let r2 = xu * xu + yu * yu;
                let k = 1.0 + k1 * r2 + k2 * r2 * r2;
                [xu * k, yu * k]
            }
            Lens::Fisheye => {
                let r = xu.hypot(yu);
                if r < 1e-12 {
                    return [xu, yu];
                }
                let theta = r.atan();
                [xu * theta / r, yu * theta / r]
            }
        }
    }

    /// Inverse of [`distort`](Self::distort): the undistorted ray of a distorted point
    /// (Newton iterations on the radius; exact for the fisheye).
    pub fn undistort(&self, xd: f64, yd: f64) -> [f64; 2] {
        match self.lens {
            Lens::Pinhole => [xd, yd],
            Lens::BrownConrady { k1, k2 } => {
                let rd = xd.hypot(yd);
                if rd < 1e-12 {
                    return [xd, yd];
                }
                // Solve ru (1 + k1 ru² + k2 ru⁴) = rd.
                let mut ru = rd;
                for _ in 0..20 {
                    let r2 = ru * ru;
                    let f = ru * (1.0 + k1 * r2 + k2 * r2 * r2) - rd;
                    let df = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2;
                    ru -= f / df;
                }
                [xd * ru / rd, yd * ru / rd]
            }
            Lens::Fisheye => {
                let theta = xd.hypot(yd);
                if theta < 1e-12 {
                    return [xd, yd];
                }
                let r = theta.tan();
                [xd * r / theta, yd * r / theta]
            }
        }
    }

    /// Projects a point in the camera frame to image pixels (continuous coordinates),
    /// or `None` behind the camera.
    pub fn project(&self, p_in_camera: [f64; 3]) -> Option<[f64; 2]> {
        if p_in_camera[2] <= 1e-9 {
            return None;
        }
        let [xd, yd] = self.distort(
            p_in_camera[0] / p_in_camera[2],
            p_in_camera[1] / p_in_camera[2],
        );
        let f = self.focal_px();
        let [cx, cy] = self.principal_point();
        Some([cx + f * xd, cy + f * yd])
    }

    /// The largest undistorted normalised `|x|` and `|y|` any output pixel looks along:
    /// the perspective render before the remap must cover this.
    pub fn undistorted_extent(&self) -> [f64; 2] {
        let f = self.focal_px();
        let (w, h) = (self.width as f64, self.height as f64);
        let mut ext = [0.0f64, 0.0f64];
        // Border of the output image, sampled densely (barrel maxima lie at corners,
        // pincushion maxima may lie at edge midpoints).
        let n = 64;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            for (px, py) in [(t * w, 0.0), (t * w, h), (0.0, t * h), (w, t * h)] {
                let [xu, yu] = self.undistort((px - w / 2.0) / f, (py - h / 2.0) / f);
                ext[0] = ext[0].max(xu.abs());
                ext[1] = ext[1].max(yu.abs());
            }
        }
        ext
    }

    /// Checks the model's values; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 || self.width > 4096 || self.height > 4096 {
            return Err(format!(
                "size {}×{} must be 1..=4096 on each side",
                self.width, self.height
            ));
        }
        let max_fov = if matches!(self.lens, Lens::Fisheye) {
            170.0
        } else {
            150.0
        };
        if !(self.hfov_deg > 1.0 && self.hfov_deg < max_fov) {
            return Err(format!(
                "hfov_deg {} must be in 1..{max_fov}",
                self.hfov_deg
            ));
        }
        if let Lens::BrownConrady { k1, k2 } = self.lens {
            // The radial map must stay monotonic over the image, or it folds.
            let [xd, yd] = [
                self.width as f64 / 2.0 / self.focal_px(),
                self.height as f64 / 2.0 / self.focal_px(),
            ];
            let rd = xd.hypot(yd);
            let [xu, yu] = self.undistort(xd, yd);
            let ru = xu.hypot(yu);
            let back = ru * (1.0 + k1 * ru * ru + k2 * ru.powi(4));
            let slope = 1.0 + 3.0 * k1 * ru * ru + 5.0 * k2 * ru.powi(4);
            if !(back - rd).abs().lt(&1e-6) || slope <= 0.0 {
                return Err(format!(
                    "lens k1 = {k1}, k2 = {k2} folds the image at this field of view"
                ));
            }
        }
        let in01 = |v: f64| (0.0..=1.0).contains(&v);
        if !in01(self.vignetting) {
            return Err("vignetting must be in 0..=1".into());
        }
        if !(self.exposure_gain > 0.0 && self.exposure_gain.is_finite()) {
            return Err("exposure_gain must be > 0".into());
        }
        if !(self.max_exposure_gain > 0.0 && self.max_exposure_gain.is_finite()) {
            return Err("max_exposure_gain must be > 0".into());
        }
        if !(in01(self.read_noise) && in01(self.shot_noise)) {
            return Err("read_noise and shot_noise must be in 0..=1".into());
        }
        if !(1..=4).contains(&self.supersample) {
            return Err("supersample must be 1..=4".into());
        }
        if !matches!(self.multisample, 1 | 4) {
            return Err("multisample must be 1 or 4".into());
        }
        if let Some(ag) = &self.auto_gain
            && !(ag.time_constant_s > 0.0
                && ag.min_gain > 0.0
                && ag.max_gain >= ag.min_gain
                && (1.0..=254.0).contains(&ag.target_gray))
        {
            return Err(
                "auto_gain: time_constant_s > 0, 0 < min_gain <= max_gain, target_gray in 1..=254"
                    .into(),
            );
        }
        if let Some(mb) = &self.motion_blur
            && !(mb.exposure_s > 0.0 && (2..=8).contains(&mb.samples))
        {
            return Err("motion_blur: exposure_s > 0 and samples in 2..=8".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistort_inverts_distort() {
        for cam in [
            CameraModel::webcam(),
            CameraModel::machine_vision(),
            CameraModel {
                lens: Lens::Fisheye,
                hfov_deg: 120.0,
                ..CameraModel::ideal()
            },
        ] {
            for &(x, y) in &[(0.3, -0.2), (0.05, 0.4), (-0.5, -0.35)] {
                let [xd, yd] = cam.distort(x, y);
                let [xu, yu] = cam.undistort(xd, yd);
                assert!((xu - x).abs() < 1e-9 && (yu - y).abs() < 1e-9, "{cam:?}");
            }
        }
    }

    #[test]
    fn mount_looks_forward_from_its_height() {
        let m = Mount::default();
        let robot_from_camera = m.robot_from_camera();
        // A point 5 m ahead on the optical axis is 5 m forward of the camera in the robot.
        let p = robot_from_camera.transform_point([0.0, 0.0, 5.0]);
        assert!((p[0] - (m.forward_m + 5.0)).abs() < 1e-12 && (p[2] - m.height_m).abs() < 1e-12);
        // Image right is robot right (-y).
        let r = robot_from_camera.transform_point([1.0, 0.0, 0.0]);
        assert!((r[1] - (-1.0)).abs() < 1e-12);
        let back = robot_from_camera.inverse().compose(&robot_from_camera);
        for i in 0..3 {
            assert!((back.rotation[i][i] - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn presets_validate() {
        for name in PRESETS {
            CameraModel::preset(name).unwrap().validate().unwrap();
        }
        let mv = CameraModel::machine_vision();
        assert!((25.0..=30.0).contains(&mv.hfov_deg));
    }
}
