//! The world's sky, light and weather: sky colours, sun and ambient light with their
//! schedule over time (dusk), cloud shadows, indoor lamps (a fill light), and wind in the
//! leaves. Part of the scene data model (`model`), re-exported at the crate root.

use serde::Deserialize;

fn one() -> f64 {
    1.0
}

/// Sky colours (linear RGB), drawn as a vertical gradient scaled by the sky intensity
/// of the lighting schedule.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Sky {
    /// Colour straight up.
    #[serde(default = "zenith")]
    #[serde(deserialize_with = "crate::exact::array")]
    pub zenith_rgb: [f32; 3],
    /// Colour at the horizon.
    #[serde(default = "horizon")]
    #[serde(deserialize_with = "crate::exact::array")]
    pub horizon_rgb: [f32; 3],
}

fn zenith() -> [f32; 3] {
    [0.35, 0.5, 0.8]
}
fn horizon() -> [f32; 3] {
    [0.75, 0.8, 0.85]
}

impl Default for Sky {
    fn default() -> Self {
        Self {
            zenith_rgb: zenith(),
            horizon_rgb: horizon(),
        }
    }
}

/// The light at one instant (the unscheduled values, or one schedule key).
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LightKey {
    /// Time of this key, seconds (ignored for the base values).
    #[serde(default)]
    pub time_s: f64,
    /// Direction *towards* the sun: azimuth, degrees CCW from +x.
    #[serde(default = "sun_az")]
    pub sun_azimuth_deg: f64,
    /// Direction towards the sun: elevation above the horizon, degrees (0..=90).
    #[serde(default = "sun_el")]
    pub sun_elevation_deg: f64,
    /// Irradiance of the sun on a surface facing it, relative units (1 = bright day).
    #[serde(default = "sun_i")]
    pub sun_intensity: f64,
    /// Uniform ambient (sky) light on every surface, relative units.
    #[serde(default = "amb_i")]
    pub ambient_intensity: f64,
    /// Multiplier of the sky colours.
    #[serde(default = "one")]
    pub sky_intensity: f64,
}

fn sun_az() -> f64 {
    135.0
}
fn sun_el() -> f64 {
    50.0
}
fn sun_i() -> f64 {
    1.0
}
fn amb_i() -> f64 {
    0.35
}

impl Default for LightKey {
    fn default() -> Self {
        Self {
            time_s: 0.0,
            sun_azimuth_deg: sun_az(),
            sun_elevation_deg: sun_el(),
            sun_intensity: sun_i(),
            ambient_intensity: amb_i(),
            sky_intensity: 1.0,
        }
    }
}

/// Cloud shadows: a noise field of given cover drifting over the ground, dimming the sun.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Clouds {
    /// Fraction of the ground in cloud shadow, 0..=1.
    pub cover: f64,
    /// Typical cloud size, metres.
    #[serde(default = "cloud_scale")]
    pub scale_m: f64,
    /// Drift velocity `[x, y]`, metres per second.
    #[serde(default)]
    #[serde(deserialize_with = "crate::exact::array")]
    pub velocity_mps: [f64; 2],
    /// How much of the sun a cloud blocks, 0..=1.
    #[serde(default = "cloud_dark")]
    pub darkness: f64,
    #[serde(default)]
    pub seed: u64,
}

fn cloud_scale() -> f64 {
    30.0
}
fn cloud_dark() -> f64 {
    0.6
}

/// Wind in the leaves: each card of every `[[foliage]]` clump moves to and fro about its
/// place, `sway_m · sin(2π t / T + φ)` along its own direction, with its own phase φ
/// and its own period T within ±25 % of `period_s` (leaves do not flutter in step).
/// The cards move, their shadows in the sun's map with them; the census casts against
/// the moved cards. Other objects stand still.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Wind {
    /// Largest displacement of a card from its place, metres (0 ≤ sway_m ≤ 1).
    pub sway_m: f64,
    /// Mean period of a card's flutter, seconds.
    #[serde(default = "default_wind_period")]
    pub period_s: f64,
}

fn default_wind_period() -> f64 {
    1.0
}

/// Lighting: base values, an optional schedule over time, optional clouds, an optional
/// fill light.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Lighting {
    /// Direction towards the sun before the schedule: azimuth, degrees CCW from +x.
    #[serde(default = "sun_az")]
    pub sun_azimuth_deg: f64,
    /// Elevation of the sun above the horizon, degrees (0..=90).
    #[serde(default = "sun_el")]
    pub sun_elevation_deg: f64,
    /// Sun irradiance on a surface facing it, relative units (1 = bright day).
    #[serde(default = "sun_i")]
    pub sun_intensity: f64,
    /// Uniform ambient (sky) light on every surface, relative units.
    #[serde(default = "amb_i")]
    pub ambient_intensity: f64,
    /// Multiplier of the sky colours.
    #[serde(default = "one")]
    pub sky_intensity: f64,
    /// Keys in increasing `time_s`; the light is interpolated linearly between keys and
    /// held after the last (dusk: intensities falling over time). Before the first key
    /// the light blends from the values above (at t = 0) to it.
    #[serde(default)]
    pub schedule: Vec<LightKey>,
    #[serde(default)]
    pub clouds: Option<Clouds>,
    /// A light from one direction that casts no shadows (indoor lamps), unscheduled.
    #[serde(default)]
    pub fill: Option<Fill>,
}

/// Diffuse light from one direction that casts no shadows: the lamps of an indoor
/// world. Lit by ambient light alone, every surface of one paint is as bright as any
/// other whichever way it faces, so a room's corners and edges vanish; under real
/// ceiling lamps a wall facing them is brighter than one turned away, the floor
/// brighter than the ceiling, and those edges are what a tracker finds in a bare room.
/// One direction for the whole world (the lamps' mean), no fall-off with distance, and
/// no shadows (many lamps soften them away); constant over time.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Fill {
    /// Direction *towards* the lamps: azimuth, degrees CCW from +x.
    pub azimuth_deg: f64,
    /// Direction towards the lamps: elevation above the horizon, degrees (0..=90).
    pub elevation_deg: f64,
    /// Irradiance on a surface facing the lamps, relative units (as `sun_intensity`).
    pub intensity: f64,
}

impl Fill {
    /// Unit vector towards the lamps, world frame.
    pub fn direction(&self) -> [f64; 3] {
        direction(self.azimuth_deg, self.elevation_deg)
    }
}

impl Default for Lighting {
    fn default() -> Self {
        let k = LightKey::default();
        Self {
            sun_azimuth_deg: k.sun_azimuth_deg,
            sun_elevation_deg: k.sun_elevation_deg,
            sun_intensity: k.sun_intensity,
            ambient_intensity: k.ambient_intensity,
            sky_intensity: k.sky_intensity,
            schedule: Vec::new(),
            clouds: None,
            fill: None,
        }
    }
}

impl Lighting {
    /// The unscheduled light (the values at t = 0 before any key).
    pub fn base(&self) -> LightKey {
        LightKey {
            time_s: 0.0,
            sun_azimuth_deg: self.sun_azimuth_deg,
            sun_elevation_deg: self.sun_elevation_deg,
            sun_intensity: self.sun_intensity,
            ambient_intensity: self.ambient_intensity,
            sky_intensity: self.sky_intensity,
        }
    }

    /// The light at simulated time `time_s`.
    pub fn at(&self, time_s: f64) -> LightKey {
        let keys = &self.schedule;
        let base = self.base();
        let Some(first) = keys.first() else {
            return LightKey { time_s, ..base };
        };
        if time_s <= first.time_s {
            // Before the schedule starts, blend from the base values at t = 0.
            if first.time_s <= 0.0 || time_s <= 0.0 {
                let held = if time_s >= first.time_s { *first } else { base };
                return LightKey { time_s, ..held };
            }
            return lerp_key(&base, first, time_s / first.time_s, time_s);
        }
        for pair in keys.windows(2) {
            let (a, b) = (&pair[0], &pair[1]);
            if time_s <= b.time_s {
                let span = b.time_s - a.time_s;
                let f = if span > 0.0 {
                    (time_s - a.time_s) / span
                } else {
                    1.0
                };
                return lerp_key(a, b, f, time_s);
            }
        }
        let mut last = *keys.last().unwrap_or(first);
        last.time_s = time_s;
        last
    }
}

fn lerp_key(a: &LightKey, b: &LightKey, f: f64, time_s: f64) -> LightKey {
    let l = |x: f64, y: f64| x + (y - x) * f;
    // Azimuth the short way round.
    let mut d_az = (b.sun_azimuth_deg - a.sun_azimuth_deg) % 360.0;
    if d_az > 180.0 {
        d_az -= 360.0;
    } else if d_az < -180.0 {
        d_az += 360.0;
    }
    LightKey {
        time_s,
        sun_azimuth_deg: a.sun_azimuth_deg + d_az * f,
        sun_elevation_deg: l(a.sun_elevation_deg, b.sun_elevation_deg),
        sun_intensity: l(a.sun_intensity, b.sun_intensity),
        ambient_intensity: l(a.ambient_intensity, b.ambient_intensity),
        sky_intensity: l(a.sky_intensity, b.sky_intensity),
    }
}

impl LightKey {
    /// Unit vector from the ground towards the sun, world frame.
    pub fn sun_direction(&self) -> [f64; 3] {
        direction(self.sun_azimuth_deg, self.sun_elevation_deg)
    }
}

/// Unit vector at azimuth `azimuth_deg` (CCW from +x) and elevation `elevation_deg`.
fn direction(azimuth_deg: f64, elevation_deg: f64) -> [f64; 3] {
    let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]
}
