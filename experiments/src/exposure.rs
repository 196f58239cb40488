//! How bright the camera's frames were, how much contrast they held and how far the
//! sensor's gain amplified its noise, teaching and replaying. The paper's dusk failure
//! (§V-B) is "the lack of contrast in the image ... made more acute because of the
//! limited dynamic range of the CMOS sensor in the webcam": the simulated webcam's
//! auto-gain keeps the mean gray up as the light fades, so the fading shows as the gain
//! (and with it the noise) rising more than as the gray levels falling; a trial's
//! summary shows both, beside the features the replay could no longer find.

use std::cell::Cell;
use std::rc::Rc;

use qualnav::drive::BodyError;
use qualnav::image::GrayImage;
use qualnav_sim::physics::RigidPose;
use qualnav_sim::render::Renderer;
use qualnav_sim::seam::FrameSource;
use serde::Serialize;

use crate::report::median_and_p90;

/// One frame's (or a run's median) brightness, contrast and gain; gray levels 0–255.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ImageStats {
    /// Mean gray level.
    pub mean_gray: f64,
    /// RMS contrast: the standard deviation of the gray levels (the noise's included).
    pub rms_contrast: f64,
    /// The sensor's analog gain (≥ 1): how many times its read and shot noise were
    /// amplified with the signal (`CameraModel::analog_gain`).
    pub analog_gain: f64,
}

impl ImageStats {
    /// The statistics of one frame exposed with `analog_gain` (the gray statistics zero
    /// for an empty image).
    pub fn of(image: &GrayImage, analog_gain: f64) -> ImageStats {
        let pixels = image.pixels();
        if pixels.is_empty() {
            return ImageStats {
                analog_gain,
                ..ImageStats::default()
            };
        }
        let (sum, sum_sq) = pixels.iter().fold((0u64, 0u64), |(s, q), &p| {
            let p = u64::from(p);
            (s + p, q + p * p)
        });
        let n = pixels.len() as f64;
        let mean = sum as f64 / n;
        let variance = (sum_sq as f64 / n - mean * mean).max(0.0);
        ImageStats {
            mean_gray: mean,
            rms_contrast: variance.sqrt(),
            analog_gain,
        }
    }
}

/// The renderer as the simulation's frame source, noting in a cell the analog gain of
/// every frame it renders, for the trial to read beside the frame.
pub struct GainMeter(pub Renderer, pub Rc<Cell<f64>>);

impl FrameSource for GainMeter {
    fn render(
        &mut self,
        world_from_robot: &RigidPose,
        time_s: f64,
    ) -> Result<GrayImage, BodyError> {
        // The gain this frame is exposed with; the renderer adapts it after the frame.
        let gain = self.0.gain();
        let image = FrameSource::render(&mut self.0, world_from_robot, time_s)?;
        self.1.set(self.0.camera().analog_gain(gain));
        Ok(image)
    }
}

/// A run's frames, summarised: the median of each statistic over the frames and the
/// last frame's (where a lost replay stood).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ExposureSummary {
    pub median: ImageStats,
    pub last: ImageStats,
}

/// Collects every frame's statistics.
#[derive(Debug, Default)]
pub struct ExposureLog {
    frames: Vec<ImageStats>,
}

impl ExposureLog {
    pub fn frame(&mut self, image: &GrayImage, analog_gain: f64) {
        self.frames.push(ImageStats::of(image, analog_gain));
    }

    /// The medians and the last frame (all zero when no frame came).
    pub fn summary(&self) -> ExposureSummary {
        let median_of = |value: fn(&ImageStats) -> f64| {
            median_and_p90(self.frames.iter().map(value).collect()).map_or(0.0, |(m, _)| m)
        };
        ExposureSummary {
            median: ImageStats {
                mean_gray: median_of(|s| s.mean_gray),
                rms_contrast: median_of(|s| s.rms_contrast),
                analog_gain: median_of(|s| s.analog_gain),
            },
            last: self.frames.last().copied().unwrap_or_default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_two_level_image_has_its_mean_and_half_its_spread() {
        // Half the pixels 40, half 120: mean 80, standard deviation 40.
        let image = GrayImage::from_fn(8, 4, |x, _| if x < 4 { 40 } else { 120 });
        let s = ImageStats::of(&image, 2.5);
        assert!((s.mean_gray - 80.0).abs() < 1e-9);
        assert!((s.rms_contrast - 40.0).abs() < 1e-9);
        assert_eq!(s.analog_gain, 2.5);
        let flat = ImageStats::of(&GrayImage::from_fn(8, 4, |_, _| 17), 1.0);
        assert_eq!(flat.rms_contrast, 0.0);
    }

    #[test]
    fn the_summary_takes_medians_over_frames_and_keeps_the_last() {
        let mut log = ExposureLog::default();
        for (level, gain) in [(10u8, 1.0), (200, 4.0), (30, 3.0), (50, 2.0)] {
            let image = GrayImage::from_fn(4, 4, |x, _| if x < 2 { 0 } else { level });
            log.frame(&image, gain);
        }
        let s = log.summary();
        // Means 5, 100, 15, 25: median (15 + 25) / 2; contrasts are half the level.
        assert!((s.median.mean_gray - 20.0).abs() < 1e-9);
        assert!((s.median.rms_contrast - 20.0).abs() < 1e-9);
        assert!((s.median.analog_gain - 2.5).abs() < 1e-9);
        assert!((s.last.mean_gray - 25.0).abs() < 1e-9);
        assert_eq!(s.last.analog_gain, 2.0);
        assert_eq!(ExposureLog::default().summary(), ExposureSummary::default());
    }
}
