//! Trial files (`experiments/*.toml`): one paper trial each (paper §V; ARCHITECTURE.md "Scenes
//! and trials") — the world, the camera, the taught path and speeds, the replay speeds,
//! the start perturbation, latency, navigator overrides, the seed, and the numbers the
//! paper reports for the side-by-side table.
//!
//! Parsing is strict (`deny_unknown_fields`); every error names the file, the line and
//! the field, and what was expected.

use std::path::{Path, PathBuf};

use qualnav::replay::ReplayConfig;
use qualnav::teach::TeachConfig;
use qualnav_scenes::toml_locate;
use serde::{Deserialize, Serialize};

use crate::progress::teach_duration_s;

/// Why a trial file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or a field unknown, missing or of the wrong type.
    #[error("{file}:{line}: field `{field}`: {message}")]
    Parse {
        file: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
    /// Parses, but a value is out of range or inconsistent.
    #[error("{file}:{line}: field `{field}`: {message}")]
    Invalid {
        file: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
}

impl SpecError {
    /// The 1-based line the error points at, when there is one.
    pub fn line(&self) -> Option<usize> {
        match self {
            SpecError::Io { .. } => None,
            SpecError::Parse { line, .. } | SpecError::Invalid { line, .. } => Some(*line),
        }
    }

    /// The field the error names, when there is one.
    pub fn field(&self) -> Option<&str> {
        match self {
            SpecError::Io { .. } => None,
            SpecError::Parse { field, .. } | SpecError::Invalid { field, .. } => Some(field),
        }
    }
}

/// What the paper reports for this trial (§V), for the summary table.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperResult {
    /// Paper's outcome in words: `succeeds`, `fails`, `fails occasionally`.
    pub outcome: String,
    /// Maximum distance from the taught path, metres.
    pub max_error_m: Option<f64>,
    /// Final error, metres.
    pub final_error_m: Option<f64>,
    /// Share of the path with error below 0.2 m (0–1).
    pub share_below_0_2_m: Option<f64>,
    /// Path length, metres.
    pub path_length_m: Option<f64>,
    /// Where in the paper (section, figure).
    pub source: String,
}

impl PaperResult {
    /// The paper's outcome, or "—" where it gives none.
    pub fn outcome_text(&self) -> &str {
        if self.outcome.is_empty() {
            "—"
        } else {
            &self.outcome
        }
    }

    /// The paper's maximum and final error as "0.35 m", or "—" where it gives none.
    pub fn errors_text(&self) -> [String; 2] {
        [self.max_error_m, self.final_error_m].map(|v| v.map_or("—".into(), |v| format!("{v} m")))
    }
}

/// The camera: a preset of the simulator's camera model plus the few fields a trial may
/// change.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraSpec {
    /// `webcam` (the paper's QuickCam Pro 4000), `machine-vision` (§V-C) or `ideal`.
    pub preset: String,
    /// Image width, pixels (preset's when absent; the paper: 320).
    pub width: Option<u32>,
    /// Image height, pixels (preset's when absent; the paper: 240).
    pub height: Option<u32>,
    /// Horizontal field of view, degrees (preset's when absent).
    pub hfov_deg: Option<f64>,
    /// Frames per second of simulated time (paper's cameras: 15–30 Hz).
    pub rate_hz: f64,
    /// Samples per pixel along each axis, 1..=4 (preset's when absent): a real sensor
    /// integrates the light over each pixel, so an edge between two surfaces moves
    /// smoothly with a subpixel motion of the camera; at 1 sample such an edge steps a
    /// whole pixel at a time.
    pub supersample: Option<u32>,
    /// Rasteriser samples per pixel, 1 or 4 (preset's when absent): multisample
    /// anti-aliasing of the edges between surfaces, cheaper than `supersample`.
    pub multisample: Option<u32>,
    /// The largest gain reached by lengthening the exposure (preset's when absent):
    /// beyond it the auto-gain is analog gain, which amplifies the sensor's noise with
    /// the signal, so a dim scene stays noisy however bright it is made.
    pub max_exposure_gain: Option<f64>,
}

impl Default for CameraSpec {
    fn default() -> Self {
        Self {
            preset: "webcam".into(),
            width: None,
            height: None,
            hfov_deg: None,
            rate_hz: 15.0,
            supersample: None,
            multisample: None,
            max_exposure_gain: None,
        }
    }
}

/// The teaching run: a simulated person drives the waypoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TeachSpec {
    /// Waypoints `[x, y]` in the world, metres; the robot starts on the first, facing
    /// the second.
    #[serde(deserialize_with = "qualnav_scenes::exact::vec_of_arrays")]
    pub waypoints_m: Vec<[f64; 2]>,
    /// Teaching forward speed, m/s (paper indoors 0.1, outdoors 0.75).
    pub forward_mps: f64,
    /// Teaching turn rate, deg/s (paper indoors 4, outdoors 6).
    pub turn_rate_dps: f64,
}

/// Where the replay starts, relative to the taught start pose.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StartOffset {
    /// Sideways, metres, positive to the left of the start heading.
    pub lateral_m: f64,
    /// Heading offset, degrees, positive = turned left (CCW).
    pub yaw_deg: f64,
}

/// The replay run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplaySpec {
    /// Replay forward speed, m/s (paper indoors 0.04, outdoors 0.35).
    pub forward_mps: f64,
    /// Replay turn rate, deg/s (paper indoors 3, outdoors 4).
    pub turn_rate_dps: f64,
    /// Start perturbation.
    #[serde(default)]
    pub start_offset: StartOffset,
    /// The replay is cut off after this much simulated time, seconds (a trial that
    /// goes wrong must end). Default: 3 × path length / forward speed + 60 s.
    pub time_limit_s: Option<f64>,
    /// The replay happens this many seconds after the teaching, as far as the scene's
    /// lighting schedule goes: e.g. a route taught in the evening sun and replayed as it
    /// sets (the simulation clock itself restarts at 0 for the replay). Default 0.
    #[serde(default)]
    pub lighting_delay_s: f64,
}

/// Navigator parameter overrides (the nav crate's serde configs; their `Default` is the
/// paper's). Replay speeds come from [`ReplaySpec`] and override `replay.control`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavSpec {
    pub teach: TeachConfig,
    pub replay: ReplayConfig,
}

/// One trial file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialSpec {
    /// Short name (the results directory); defaults to the file stem.
    #[serde(default)]
    pub name: String,
    /// What this trial reproduces (free text).
    #[serde(default)]
    pub description: String,
    /// World file, relative to the trial file's directory.
    pub scene: PathBuf,
    /// Seed for the camera's sensor noise.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The simulated base: command latency (the paper's reason to slow replay down),
    /// speed and acceleration limits (defaults: the P3-AT's datasheet).
    #[serde(default)]
    pub base: qualnav_sim::base::BaseConfig,
    #[serde(default)]
    pub camera: CameraSpec,
    pub teach: TeachSpec,
    pub replay: ReplaySpec,
    #[serde(default)]
    pub nav: NavSpec,
    #[serde(default)]
    pub paper: PaperResult,
    /// Directory of the trial file (set on load; relative paths resolve against it).
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// The trial file itself (set on load).
    #[serde(skip)]
    pub file: PathBuf,
}

fn default_seed() -> u64 {
    1
}

impl TrialSpec {
    /// Reads and checks a trial file.
    pub fn load(path: impl AsRef<Path>) -> Result<TrialSpec, SpecError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        let base_dir = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        Self::parse(&text, path, base_dir)
    }

    /// Parses `text` as if read from `file`, resolving paths against `base_dir`.
    pub fn parse(text: &str, file: &Path, base_dir: PathBuf) -> Result<TrialSpec, SpecError> {
        let mut spec: TrialSpec = toml::from_str(text).map_err(|e| {
            let (line, field) = toml_locate::parse_error_at(text, &e);
            SpecError::Parse {
                file: file.to_path_buf(),
                line,
                field,
                message: e.message().trim().to_string(),
            }
        })?;
        spec.base_dir = base_dir;
        spec.file = file.to_path_buf();
        if spec.name.is_empty() {
            spec.name = file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "trial".into());
        }
        spec.validate(text)?;
        Ok(spec)
    }

    /// The world file's path.
    pub fn scene_path(&self) -> PathBuf {
        if self.scene.is_absolute() {
            self.scene.clone()
        } else {
            self.base_dir.join(&self.scene)
        }
    }

    /// Length of the waypoint polyline, metres.
    pub fn path_length_m(&self) -> f64 {
        self.teach
            .waypoints_m
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum()
    }

    /// About how many frames a run of this trial renders: the path driven at the
    /// teaching speeds, then again at the replay speeds, at the camera's rate (a lost
    /// replay renders fewer). What a batch orders its trials by, longest first.
    pub fn expected_frames(&self) -> f64 {
        let wp = &self.teach.waypoints_m;
        let teach = teach_duration_s(wp, self.teach.forward_mps, self.teach.turn_rate_dps);
        let replay = teach_duration_s(wp, self.replay.forward_mps, self.replay.turn_rate_dps);
        self.camera.rate_hz * (teach + replay)
    }

    /// The same trial cut to the first `length_m` metres of its path (`--quick`): a
    /// smoke run of every trial in minutes. The time limit, when given, is scaled down.
    pub fn quick(&self, length_m: f64) -> TrialSpec {
        let mut spec = self.clone();
        let full = self.path_length_m();
        if full <= length_m {
            return spec;
        }
        let wp = &self.teach.waypoints_m;
        let mut out = vec![wp[0]];
        let mut left = length_m;
        for w in wp.windows(2) {
            let d = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            if d >= left {
                let t = left / d;
                out.push([
                    w[0][0] + t * (w[1][0] - w[0][0]),
                    w[0][1] + t * (w[1][1] - w[0][1]),
                ]);
                break;
            }
            out.push(w[1]);
            left -= d;
        }
        // A cut that lands within 5 cm of a waypoint would make a degenerate leg.
        if out.len() > 2 {
            let n = out.len();
            if (out[n - 1][0] - out[n - 2][0]).hypot(out[n - 1][1] - out[n - 2][1]) < 0.05 {
                out.pop();
            }
        }
        spec.teach.waypoints_m = out;
        spec.replay.time_limit_s = self.replay.time_limit_s.map(|t| t * length_m / full + 60.0);
        spec
    }

    /// The replay's simulated-time limit, seconds.
    pub fn replay_time_limit_s(&self) -> f64 {
        self.replay
            .time_limit_s
            .unwrap_or(3.0 * self.path_length_m() / self.replay.forward_mps + 60.0)
    }

    /// The camera model the trial asks for.
    pub fn camera_model(&self) -> qualnav_sim::camera::CameraModel {
        // The preset name was checked by `validate`.
        let mut model =
            qualnav_sim::camera::CameraModel::preset(&self.camera.preset).unwrap_or_default();
        if let Some(w) = self.camera.width {
            model.width = w;
        }
        if let Some(h) = self.camera.height {
            model.height = h;
        }
        if let Some(f) = self.camera.hfov_deg {
            model.hfov_deg = f;
        }
        if let Some(n) = self.camera.supersample {
            model.supersample = n;
        }
        if let Some(n) = self.camera.multisample {
            model.multisample = n;
        }
        if let Some(g) = self.camera.max_exposure_gain {
            model.max_exposure_gain = g;
        }
        model.seed = self.seed;
        model
    }

    /// The replay configuration with the trial's speeds.
    pub fn replay_config(&self) -> ReplayConfig {
        let mut config = self.nav.replay.clone();
        config.control.forward_speed_mps = self.replay.forward_mps;
        config.control.turn_rate_dps = self.replay.turn_rate_dps;
        // The simulated person teaches at the trial's speed: the guard against early
        // milestones can use the taught length (`ReplayConfig::taught_speed_mps`).
        config
            .taught_speed_mps
            .get_or_insert(self.teach.forward_mps);
        config
    }

    fn validate(&self, text: &str) -> Result<(), SpecError> {
        let invalid = |field: &str, message: String| SpecError::Invalid {
            file: self.file.clone(),
            line: toml_locate::line_of_field(text, field),
            field: field.to_string(),
            message,
        };
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(
                    field,
                    format!("expected a positive number, got {v}"),
                ))
            }
        };
        if !is_directory_name(&self.name) {
            return Err(invalid(
                "name",
                format!(
                    "expected letters, digits, '-' or '_' (it names a directory), got {:?}",
                    self.name
                ),
            ));
        }
        if qualnav_sim::camera::CameraModel::preset(&self.camera.preset).is_none() {
            return Err(invalid(
                "camera.preset",
                format!(
                    "expected one of {:?}, got {:?}",
                    qualnav_sim::camera::PRESETS,
                    self.camera.preset
                ),
            ));
        }
        for (field, v) in [
            ("camera.width", self.camera.width),
            ("camera.height", self.camera.height),
        ] {
            if let Some(v) = v
                && !(16..=4096).contains(&v)
            {
                return Err(invalid(
                    field,
                    format!("expected 16..=4096 pixels, got {v}"),
                ));
            }
        }
        if let Some(f) = self.camera.hfov_deg
            && !(f.is_finite() && f > 1.0 && f < 179.0)
        {
            return Err(invalid(
                "camera.hfov_deg",
                format!("expected 1–179 degrees, got {f}"),
            ));
        }
        if let Some(n) = self.camera.supersample
            && !(1..=4).contains(&n)
        {
            return Err(invalid(
                "camera.supersample",
                format!("expected 1..=4 samples per pixel along each axis, got {n}"),
            ));
        }
        if let Some(n) = self.camera.multisample
            && !matches!(n, 1 | 4)
        {
            return Err(invalid(
                "camera.multisample",
                format!("expected 1 or 4 samples per pixel, got {n}"),
            ));
        }
        if let Some(g) = self.camera.max_exposure_gain {
            positive("camera.max_exposure_gain", g)?;
        }
        positive("camera.rate_hz", self.camera.rate_hz)?;
        self.base.validate().map_err(|e| invalid("base", e))?;
        if self.teach.forward_mps > self.base.max_forward_mps {
            return Err(invalid(
                "teach.forward_mps",
                format!(
                    "{} m/s is above the base's max_forward_mps = {} (raise base.max_forward_mps)",
                    self.teach.forward_mps, self.base.max_forward_mps
                ),
            ));
        }
        let wp = &self.teach.waypoints_m;
        if wp.len() < 2 {
            return Err(invalid(
                "teach.waypoints_m",
                format!("expected at least 2 waypoints, got {}", wp.len()),
            ));
        }
        if let Some(i) = wp
            .iter()
            .position(|p| !(p[0].is_finite() && p[1].is_finite()))
        {
            return Err(invalid(
                "teach.waypoints_m",
                format!("waypoint {i} is not a finite point: {:?}", wp[i]),
            ));
        }
        if let Some(i) = wp
            .windows(2)
            .position(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]) < 0.05)
        {
            return Err(invalid(
                "teach.waypoints_m",
                format!(
                    "waypoints {i} and {} are less than 5 cm apart: {:?}, {:?}",
                    i + 1,
                    wp[i],
                    wp[i + 1]
                ),
            ));
        }
        if self.replay.forward_mps > self.base.max_forward_mps {
            return Err(invalid(
                "replay.forward_mps",
                format!(
                    "{} m/s is above the base's max_forward_mps = {}",
                    self.replay.forward_mps, self.base.max_forward_mps
                ),
            ));
        }
        positive("teach.forward_mps", self.teach.forward_mps)?;
        positive("teach.turn_rate_dps", self.teach.turn_rate_dps)?;
        positive("replay.forward_mps", self.replay.forward_mps)?;
        positive("replay.turn_rate_dps", self.replay.turn_rate_dps)?;
        if let Some(t) = self.replay.time_limit_s {
            positive("replay.time_limit_s", t)?;
            // A limit the robot cannot meet even driving straight at full replay speed is
            // a mistake, not a trial: say so instead of reporting a timeout.
            let needed_s = self.path_length_m() / self.replay.forward_mps;
            if t < needed_s {
                return Err(invalid(
                    "replay.time_limit_s",
                    format!(
                        "{t} s is shorter than the {needed_s:.1} s the path takes at replay.forward_mps = {} m/s",
                        self.replay.forward_mps
                    ),
                ));
            }
        }
        let delay = self.replay.lighting_delay_s;
        if !(delay.is_finite() && (0.0..=86_400.0).contains(&delay)) {
            return Err(invalid(
                "replay.lighting_delay_s",
                format!("expected seconds from 0 to 86400 (a day), got {delay}"),
            ));
        }
        let o = self.replay.start_offset;
        if !(o.lateral_m.is_finite() && o.lateral_m.abs() <= 10.0) {
            return Err(invalid(
                "replay.start_offset.lateral_m",
                format!("expected metres within ±10, got {}", o.lateral_m),
            ));
        }
        if !(o.yaw_deg.is_finite() && o.yaw_deg.abs() <= 90.0) {
            return Err(invalid(
                "replay.start_offset.yaw_deg",
                format!("expected degrees within ±90, got {}", o.yaw_deg),
            ));
        }
        if let Some(s) = self.paper.share_below_0_2_m
            && !(0.0..=1.0).contains(&s)
        {
            return Err(invalid(
                "paper.share_below_0_2_m",
                format!("expected a share between 0 and 1, got {s}"),
            ));
        }
        for (field, rate) in [
            ("teach.turn_rate_dps", self.teach.turn_rate_dps),
            ("replay.turn_rate_dps", self.replay.turn_rate_dps),
        ] {
            if rate > self.base.max_turn_rate_dps {
                return Err(invalid(
                    field,
                    format!(
                        "{rate} °/s is above the base's max_turn_rate_dps = {} (raise base.max_turn_rate_dps)",
                        self.base.max_turn_rate_dps
                    ),
                ));
            }
        }
        // Frames are taken at physics steps: a faster camera would give two frames the
        // same time.
        let step_hz = qualnav_sim::physics::PhysicsConfig::default().step_hz;
        if self.camera.rate_hz > step_hz {
            return Err(invalid(
                "camera.rate_hz",
                format!(
                    "expected at most {step_hz} Hz (the physics step rate), got {}",
                    self.camera.rate_hz
                ),
            ));
        }
        // The navigator checks its own configuration; name the section it lives in.
        qualnav::teach::Teacher::new(self.nav.teach.clone())
            .map_err(|e| invalid("nav.teach", e.to_string()))?;
        self.replay_config().validate_settings().map_err(|e| {
            let detail = match e {
                qualnav::replay::ReplayError::Config(m) => m,
                other => other.to_string(),
            };
            invalid(&nav_replay_field(&detail), detail)
        })?;
        // Last, every number against what its unit allows (a huge size parses but is
        // never drawn); the checks above give the more specific messages first.
        if let Ok(doc) = toml::de::DeTable::parse(text) {
            qualnav_scenes::bounds::check_numbers(doc.get_ref()).map_err(|b| {
                SpecError::Invalid {
                    file: self.file.clone(),
                    line: toml_locate::line_of(text, b.offset),
                    field: b.field,
                    message: b.message,
                }
            })?;
        }
        Ok(())
    }
}

/// Whether `name` can name a results directory: letters, digits, '-' and '_' only.
pub(crate) fn is_directory_name(name: &str) -> bool {
    !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// The field a navigator configuration error is about: its messages begin with the
/// field's name (`lost_timeout_s must be …`).
fn nav_replay_field(message: &str) -> String {
    let name = message
        .split(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '.'))
        .next()
        .unwrap_or_default();
    if name.is_empty() {
        "nav.replay".into()
    } else {
        format!("nav.replay.{name}")
    }
}
