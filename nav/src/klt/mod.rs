//! The Kanade–Lucas–Tomasi feature tracker of §III: Shi–Tomasi selection
//! ([`select_features`]) and the paper's *symmetric* pyramidal Lucas–Kanade with the
//! per-window gain α / bias β illumination model of §III-A ([`track_features`]).
//!
//! The tracker is organised as in Birchfield's `klt.c`: one config struct whose fields are
//! the tracker's knobs, select → track → (top up with `existing`). Images come in as
//! [`Pyramid`](crate::image::Pyramid)s so a frame's pyramid is built once and used both as
//! the `to` of one step and the `from` of the next.

pub mod points;
mod select;
mod track;

pub use select::select_features;
pub use track::track_features;

use serde::{Deserialize, Serialize};

/// A position in an image: pixels, origin top-left, x right, y down.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Column, pixels, right.
    pub x: f32,
    /// Row, pixels, down.
    pub y: f32,
}

impl Point {
    /// The point (x, y).
    pub fn new(x: f32, y: f32) -> Self {
        Self { x, y }
    }

    /// Euclidean distance to `other`, in pixels.
    pub fn distance(self, other: Point) -> f32 {
        ((self.x - other.x).powi(2) + (self.y - other.y).powi(2)).sqrt()
    }
}

/// How the tracker models the brightness change between the two windows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Illumination {
    /// Constant brightness: the plain symmetric Lucas–Kanade of §III (α = 1, β = 0).
    Constant,
    /// §III-A as the paper writes it: α, β solve E(I) = αE(J) + β and E(I²) = α²E(J²)
    /// (the second equation drops the cross terms of E[(αJ + β)²]).
    GainBiasPaper,
    /// §III-A with an exact moment match: α = σ(I)/σ(J), β = E(I) − αE(J), i.e. αJ + β has
    /// the mean and the standard deviation of I over the window.
    GainBiasMoments,
}

/// The tracker's knobs. `Default` gives the values used throughout qualnav; the paper gives
/// none of them, so they follow Birchfield's KLT (whose tracker the paper used) where it
/// has one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KltConfig {
    /// Side of the square window W, pixels (odd; even values are rounded up; 3 to 127).
    /// Default 7 (KLT's 7×7).
    pub window: usize,
    /// Pyramid levels used by the tracker (1 = no pyramid). Default 4: each level
    /// doubles the shift a 7×7 window can pull in, and with gain/bias on 4 levels are
    /// what it takes to track ±15 px shifts to within 0.5 px
    /// (`nav/tests/klt_accuracy.rs`); with 3 a share of them is lost.
    pub pyramid_levels: usize,
    /// Selection threshold on the smaller eigenvalue of Z / (W·W), i.e. the mean of g gᵀ
    /// over the window, in (intensity levels per pixel)². Default 10; the navigator's
    /// [`KltConfig::for_camera_frames`] uses 3 (see there why).
    pub min_eigenvalue: f32,
    /// Minimum distance between selected features (and from `existing` ones), pixels.
    /// Default 10 (KLT's `mindist`).
    pub min_distance_px: f32,
    /// No feature is selected closer than this to the image edge, pixels. Never less than
    /// the half window plus 2, so a selected feature is always trackable at level 0.
    /// Default 8.
    pub border_px: usize,
    /// Maximum Newton iterations per pyramid level (at most [`KltConfig::MAX_ITERATIONS`]
    /// are honoured). Default 20.
    pub max_iterations: usize,
    /// Iteration stops when the update is smaller than this, pixels. Default 0.01.
    pub min_displacement_px: f32,
    /// A feature is lost when the mean absolute residue |I − (αJ + β)| over the final
    /// window exceeds the larger of this, intensity levels, and `max_relative_residue` ×
    /// the window's contrast. Default 8, a little under KLT's 10: with α and β free, a
    /// 7×7 window of smooth texture can fit a wrong place with a residue of 6–10, while
    /// true matches of clean frames stay near 1 (`nav/tests/klt_robustness.rs`). It is
    /// set in the gray levels of the images as they come; the residue is measured on the
    /// smoothed level 0 the tracker reads ([`Pyramid::tracking_level`]), where pixel
    /// noise is [`Pyramid::tracking_noise_gain`] (about 0.41) as strong, so the limit is
    /// scaled by that gain (else noise-free wrong matches of low contrast, smoothed
    /// alike, would pass it).
    ///
    /// [`Pyramid::tracking_level`]: crate::image::Pyramid::tracking_level
    /// [`Pyramid::tracking_noise_gain`]: crate::image::Pyramid::tracking_noise_gain
    pub max_residue: f32,
    /// The residue limit's part that scales with the window: a feature is kept while its
    /// mean absolute residue is at most this multiple of the window's contrast — the
    /// standard deviation of its window in the first image (smoothed, as tracked) about
    /// the window's best-fitting plane (even if that exceeds `max_residue`). A residue in gray levels
    /// grows with the window's texture for a true match too (the resampling error of a
    /// subpixel shift, a small rotation or scale change is proportional to it), so an
    /// absolute limit alone rejects the strongest windows — the best features — first. A
    /// wrong match is told by its residue *relative* to the contrast: after the gain/bias
    /// fit of §III-A, αJ + β has the mean and σ of I, so the mean absolute residue is
    /// about 0.8·σ·√(2(1 − ρ)) for windows correlated at ρ: 1.13 σ for an unrelated place,
    /// 0.36 σ for ρ = 0.9. The plane is left out because a smooth brightness ramp
    /// resamples without error at the right place and correlates highly with any similar
    /// ramp elsewhere: its σ says nothing about a match. Default 0.4, between the 0.36 σ
    /// of a good match and the 1.13 σ of an unrelated place: it keeps the strongly
    /// textured true matches that the absolute limit alone rejects, and no more wrong
    /// ones (`nav/tests/klt_photos.rs` pins both on real photographs). 0 turns it off.
    pub max_relative_residue: f32,
    /// A feature is lost when det(Z / (W·W)) falls below this, (intensity/pixel)⁴: the
    /// window has too little texture to solve Z d = e. Default 0.01.
    pub min_determinant: f32,
    /// Brightness model (§III-A). Default [`Illumination::GainBiasMoments`], which tracks
    /// better than the paper's literal equations (see `nav/tests/klt_gain_bias.rs`).
    pub illumination: Illumination,
}

impl KltConfig {
    /// The tracker as the navigator runs it on camera frames (the default of
    /// `TeachConfig::klt` and `ReplayConfig::klt`). Sensor noise of a webcam (σ ≈ 5–6
    /// gray levels) makes the subpixel iteration jitter by more than the 0.01 px that
    /// clean images converge to — most features would be lost as not converged — so it
    /// stops at 0.1 px, as Birchfield's KLT does. The same noise lifts the residue of
    /// true matches to up to about 10 gray levels on a pair of frames that differ only by
    /// noise, so the absolute residue limit is 12;
    /// the contrast-scaled limit ([`KltConfig::max_relative_residue`]) stays at its
    /// default.
    ///
    /// The selection threshold is 3 (gray/px)², not [`KltConfig::default`]'s 10: the
    /// navigator must work with any uncalibrated camera without changing parameters
    /// (§V-C), and a threshold in gray levels per pixel depends on the lens. Through a
    /// lens of 2.3× the webcam's focal length (the simulated 8 mm machine-vision camera)
    /// the same surfaces are magnified 2.3×, their gradients that much weaker and λ about
    /// 5× smaller: an outdoor frame then has only a handful of points at 10, nearly all
    /// on one side, and features on one side of the centre only vote for one turn. A
    /// low-noise camera (σ ≈ 1.5) puts the noise's own λ ≈ σ²/2 ≈ 1 below 3; a webcam's
    /// noise puts many more than 50 points of a frame above 10, so its 50 best features
    /// are the same with either threshold.
    pub fn for_camera_frames() -> Self {
        Self {
            min_displacement_px: 0.1,
            max_residue: 12.0,
            min_eigenvalue: 3.0,
            ..Self::default()
        }
    }
}

impl Default for KltConfig {
    fn default() -> Self {
        Self {
            window: 7,
            pyramid_levels: 4,
            min_eigenvalue: 10.0,
            min_distance_px: 10.0,
            border_px: 8,
            max_iterations: 20,
            min_displacement_px: 0.01,
            max_residue: 8.0,
            max_relative_residue: 0.4,
            min_determinant: 0.01,
            illumination: Illumination::GainBiasMoments,
        }
    }
}

impl KltConfig {
    /// The window side actually used: odd, at least 3 and at most
    /// [`KltConfig::MAX_WINDOW`].
    pub fn effective_window(&self) -> usize {
        self.window.clamp(3, Self::MAX_WINDOW) | 1
    }

    /// Largest window side honoured; larger values are clamped to it.
    pub const MAX_WINDOW: usize = 127;

    /// Largest iteration count honoured per level; larger values are clamped to it.
    pub const MAX_ITERATIONS: usize = 1000;
}

/// A selected feature.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Selected {
    /// Where it is, pixels.
    pub point: Point,
    /// The smaller eigenvalue of Z / (W·W) at the point: the feature's quality.
    pub min_eigenvalue: f32,
}

/// Why a feature was lost.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum LostReason {
    /// The window left the image (or the input position was not a finite point inside it).
    OutOfImage,
    /// Z is (nearly) singular: too little texture in the window.
    SmallDeterminant,
    /// The final residue exceeded both [`KltConfig::max_residue`] and
    /// [`KltConfig::max_relative_residue`] × the window's contrast.
    LargeResidue,
    /// No convergence within [`KltConfig::max_iterations`] at the finest level.
    NotConverged,
    /// Moved unlike the other features (set by the replayer, not by the tracker: a
    /// feature that slipped to a wrong place; `ReplayConfig::max_motion_deviation_px`).
    Inconsistent,
}

impl LostReason {
    /// A short lower-case name (`out_of_image`, ...), e.g. for CSV output.
    pub fn as_str(self) -> &'static str {
        match self {
            LostReason::OutOfImage => "out_of_image",
            LostReason::SmallDeterminant => "small_determinant",
            LostReason::LargeResidue => "large_residue",
            LostReason::NotConverged => "not_converged",
            LostReason::Inconsistent => "inconsistent",
        }
    }
}

/// Outcome of tracking one feature.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TrackStatus {
    /// Found in the second image.
    Tracked,
    /// Not found, and why.
    Lost(LostReason),
}

impl TrackStatus {
    /// Whether the feature was found.
    pub fn is_tracked(self) -> bool {
        self == TrackStatus::Tracked
    }
}

/// One feature's result from [`track_features`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// Position in `to` (for a lost feature: the last estimate, or the initial guess).
    pub point: Point,
    /// Found or lost.
    pub status: TrackStatus,
    /// Final gain α of the window (I ≈ αJ + β); 1 with [`Illumination::Constant`].
    pub alpha: f32,
    /// Final bias β, intensity levels; 0 with [`Illumination::Constant`].
    pub beta: f32,
    /// Mean absolute residue |I − (αJ + β)| over the final window of the smoothed level
    /// 0, intensity levels (0 when the tracker never got a full window to compare).
    pub residue: f32,
    /// The window's contrast, intensity levels: the standard deviation of the feature's
    /// window in the first image at full resolution (smoothed, as tracked) about its
    /// best-fitting plane, which
    /// the residue limit scales with ([`KltConfig::max_relative_residue`]); 0 when the
    /// window was never sampled.
    pub contrast: f32,
}
