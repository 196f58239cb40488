//! The teaching phase of §IV-A: the [`Teacher`] is fed the timestamped frames of the
//! taught run, cuts them into non-overlapping segments of constant travel time (0.8 s),
//! selects up to 50 features in each segment's first frame, tracks them frame to frame
//! through the segment and stores those that survive: their 25×25 patch from the first
//! image and their coordinates in the first and the last (milestone) image. The last
//! frame of a segment is its milestone, and the next segment starts on that same frame.
//! Nothing else is learned.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::drive::{Frame, check_frame, frame_error_into};
use crate::image::Pyramid;
use crate::klt::{KltConfig, LostReason, Point, TrackStatus, select_features, track_features};
use crate::route::{Route, RouteSettings, Segment, StoredFeature};

/// Teaching parameters; `Default` gives the paper's values (§IV-A, §V).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TeachConfig {
    /// Travel time per segment, seconds (paper: 0.8 s).
    pub segment_duration_s: f64,
    /// Most features selected in a segment's first frame (paper: 50).
    pub max_features: usize,
    /// Side of the stored square gray-level patch, pixels; odd (paper: 25).
    pub patch_size: usize,
    /// A trailing segment cut short by the end of the run is kept when it lasted at least
    /// this fraction of `segment_duration_s` (shorter ones would give replay a milestone
    /// almost on top of the previous one). Default 0.5.
    pub min_final_segment_fraction: f64,
    /// Selection and tracking knobs; default `KltConfig::for_camera_frames()` (tuned for
    /// sensor noise, and a selection threshold low enough for a narrow lens).
    pub klt: KltConfig,
}

impl Default for TeachConfig {
    fn default() -> Self {
        Self {
            segment_duration_s: 0.8,
            max_features: 50,
            patch_size: 25,
            min_final_segment_fraction: 0.5,
            klt: KltConfig::for_camera_frames(),
        }
    }
}

/// Why teaching could not go on.
#[derive(Debug, Error, PartialEq)]
pub enum TeachError {
    /// A [`TeachConfig`] field is out of range (the message names it).
    #[error("invalid teaching configuration: {0}")]
    Config(String),
    /// A frame's size differs from the run's first frame's.
    #[error("frame {frame} is {got_width}×{got_height}, the run started at {width}×{height}")]
    FrameSize {
        /// Index of the frame in the run.
        frame: u64,
        /// The run's image width, pixels.
        width: usize,
        /// The run's image height, pixels.
        height: usize,
        /// The frame's width, pixels.
        got_width: usize,
        /// The frame's height, pixels.
        got_height: usize,
    },
    /// A frame's time is not finite or not after the previous frame's.
    #[error("frame {frame} has time {time_s} s, not after the previous frame's {previous_s} s")]
    TimeNotIncreasing {
        /// Index of the frame in the run.
        frame: u64,
        /// The frame's time, seconds.
        time_s: f64,
        /// The previous frame's time, seconds (−∞ before the first).
        previous_s: f64,
    },
    /// The first frame cannot hold a patch with a border around it.
    #[error("image of {width}×{height} is too small for {patch}×{patch} patches")]
    ImageTooSmall {
        /// The frame's width, pixels.
        width: usize,
        /// The frame's height, pixels.
        height: usize,
        /// The patch side, pixels.
        patch: usize,
    },
    /// The run ended before a segment could be closed.
    #[error(
        "the run is too short to make a segment: {frames} frame(s) over {duration_s} s, a segment needs {needed_s} s"
    )]
    TooShort {
        /// Frames seen.
        frames: u64,
        /// Time from the first to the last frame, seconds.
        duration_s: f64,
        /// The shortest segment that is kept, seconds.
        needed_s: f64,
    },
}

frame_error_into!(TeachError);

/// What one teaching step did.
#[derive(Clone, Debug, PartialEq)]
pub struct TeachStep {
    /// Index of this frame in the run (0 = first).
    pub frame_index: u64,
    /// The segment this frame now belongs to as a first or inner frame.
    pub segment: usize,
    /// Features of the current segment still tracked after this frame.
    pub tracked: usize,
    /// Features selected when the current segment started.
    pub selected: usize,
    /// When this frame was a milestone: the segment it closed and how many features were
    /// stored for it.
    pub closed: Option<(usize, usize)>,
    /// This frame's position of each tracked feature (for display).
    pub points: Vec<Point>,
    /// The features of the segment being tracked that the tracker lost in this frame:
    /// they will not be stored.
    pub dropped: Vec<DroppedFeature>,
}

/// A feature lost while teaching, before its segment's milestone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DroppedFeature {
    /// Where it was selected, in its segment's first image.
    pub first: Point,
    /// Where it was last tracked, in the previous frame.
    pub last: Point,
    /// Why the tracker lost it.
    pub reason: LostReason,
}

#[derive(Clone)]
struct Candidate {
    patch: Vec<u8>,
    first: Point,
    current: Point,
}

#[derive(Clone)]
struct OpenSegment {
    first_frame: u64,
    first_time_s: f64,
    selected: usize,
    candidates: Vec<Candidate>,
}

/// Builds a [`Route`] from the frames of a taught run (§IV-A).
#[derive(Clone)]
pub struct Teacher {
    config: TeachConfig,
    size: Option<(usize, usize)>,
    frames: u64,
    last_time_s: f64,
    start_time_s: f64,
    previous: Option<Pyramid>,
    open: Option<OpenSegment>,
    segments: Vec<Segment>,
}

impl Teacher {
    /// A teacher for a new run; fails if `config` is out of range.
    pub fn new(config: TeachConfig) -> Result<Self, TeachError> {
        if !(config.segment_duration_s.is_finite() && config.segment_duration_s > 0.0) {
            return Err(TeachError::Config(format!(
                "segment_duration_s must be positive, got {}",
                config.segment_duration_s
            )));
        }
        if config.patch_size == 0 || config.patch_size.is_multiple_of(2) {
            return Err(TeachError::Config(format!(
                "patch_size must be odd and positive, got {}",
                config.patch_size
            )));
        }
        if config.max_features == 0 {
            return Err(TeachError::Config("max_features must be at least 1".into()));
        }
        Ok(Self {
            config,
            size: None,
            frames: 0,
            last_time_s: f64::NEG_INFINITY,
            start_time_s: 0.0,
            previous: None,
            open: None,
            segments: Vec::new(),
        })
    }

    /// The configuration it was made with.
    pub fn config(&self) -> &TeachConfig {
        &self.config
    }

    /// Segments closed so far.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Feeds the next frame of the taught run.
    pub fn step(&mut self, frame: &Frame) -> Result<TeachStep, TeachError> {
        let frame_index = self.frames;
        let size = match self.size {
            Some(size) => size,
            None => {
                let (w, h) = (frame.image.width(), frame.image.height());
                if w < self.config.patch_size + 2 || h < self.config.patch_size + 2 {
                    return Err(TeachError::ImageTooSmall {
                        width: w,
                        height: h,
                        patch: self.config.patch_size,
                    });
                }
                self.size = Some((w, h));
                self.start_time_s = frame.time_s;
                (w, h)
            }
        };
        check_frame(frame_index, frame, size, self.last_time_s)?;
        let pyramid = Pyramid::new(&frame.image, self.config.klt.pyramid_levels);

        let mut closed = None;
        let mut dropped = Vec::new();
        if let (Some(open), Some(previous)) = (self.open.as_mut(), self.previous.as_ref()) {
            let points: Vec<Point> = open.candidates.iter().map(|c| c.current).collect();
            let tracks = track_features(&self.config.klt, previous, &pyramid, &points, None);
            let mut kept = Vec::with_capacity(open.candidates.len());
            for (mut c, t) in open.candidates.drain(..).zip(tracks) {
                match t.status {
                    TrackStatus::Tracked => {
                        c.current = t.point;
                        kept.push(c);
                    }
                    TrackStatus::Lost(reason) => dropped.push(DroppedFeature {
                        first: c.first,
                        last: c.current,
                        reason,
                    }),
                }
            }
            open.candidates = kept;
            // A small tolerance so that frame times like 12/15 s close a 0.8 s segment
            // despite rounding.
            let elapsed = frame.time_s - open.first_time_s;
            if elapsed + 1e-6 >= self.config.segment_duration_s {
                let index = self.segments.len();
                let stored = self.close(frame_index, frame.time_s);
                closed = Some((index, stored));
            }
        }
        if self.open.is_none() {
            self.open = Some(self.start_segment(&pyramid, frame_index, frame.time_s));
        }
        self.previous = Some(pyramid);
        self.frames += 1;
        self.last_time_s = frame.time_s;
        let open = self.open.as_ref().expect("a segment is open after a step");
        Ok(TeachStep {
            frame_index,
            segment: self.segments.len(),
            tracked: open.candidates.len(),
            selected: open.selected,
            closed,
            points: open.candidates.iter().map(|c| c.current).collect(),
            dropped,
        })
    }

    /// Ends the run and returns the route. A trailing partial segment is kept if it
    /// lasted at least `min_final_segment_fraction` of a segment.
    pub fn finish(mut self) -> Result<Route, TeachError> {
        if let Some(open) = &self.open {
            let elapsed = self.last_time_s - open.first_time_s;
            if self.frames > open.first_frame + 1
                && elapsed + 1e-6
                    >= self.config.min_final_segment_fraction * self.config.segment_duration_s
            {
                self.close(self.frames - 1, self.last_time_s);
            }
        }
        if self.segments.is_empty() {
            return Err(TeachError::TooShort {
                frames: self.frames,
                duration_s: if self.frames > 0 {
                    self.last_time_s - self.start_time_s
                } else {
                    0.0
                },
                needed_s: self.config.segment_duration_s * self.config.min_final_segment_fraction,
            });
        }
        let (w, h) = self.size.expect("frames were seen if a segment closed");
        Ok(Route {
            settings: RouteSettings {
                image_width: w as u32,
                image_height: h as u32,
                segment_duration_s: self.config.segment_duration_s,
                patch_size: self.config.patch_size as u32,
                max_features: self.config.max_features as u32,
            },
            segments: self.segments,
        })
    }

    /// Closes the open segment at `frame_index` (its milestone); returns how many
    /// features were stored.
    fn close(&mut self, frame_index: u64, time_s: f64) -> usize {
        let open = self.open.take().expect("close needs an open segment");
        let features: Vec<StoredFeature> = open
            .candidates
            .into_iter()
            .map(|c| StoredFeature {
                patch: c.patch,
                first: c.first,
                milestone: c.current,
            })
            .collect();
        let stored = features.len();
        self.segments.push(Segment {
            first_frame: open.first_frame,
            milestone_frame: frame_index,
            first_time_s: open.first_time_s,
            milestone_time_s: time_s,
            features,
        });
        stored
    }

    fn start_segment(&self, pyramid: &Pyramid, frame_index: u64, time_s: f64) -> OpenSegment {
        let half = self.config.patch_size / 2;
        // Keep selected features far enough from the border that their whole patch lies
        // inside the image.
        let mut select_config = self.config.klt.clone();
        select_config.border_px = select_config.border_px.max(half + 1);
        let selected = select_features(pyramid, &select_config, self.config.max_features, &[]);
        let candidates: Vec<Candidate> = selected
            .iter()
            .filter_map(|s| {
                extract_patch(pyramid, s.point, self.config.patch_size).map(|patch| Candidate {
                    patch,
                    first: s.point,
                    current: s.point,
                })
            })
            .collect();
        OpenSegment {
            first_frame: frame_index,
            first_time_s: time_s,
            selected: candidates.len(),
            candidates,
        }
    }
}

/// The `size × size` patch centred on `center` (bilinear, so a sub-pixel feature sits
/// exactly at the patch centre), or `None` if it does not fit inside the image.
pub(crate) fn extract_patch(pyramid: &Pyramid, center: Point, size: usize) -> Option<Vec<u8>> {
    let image = pyramid.level(0);
    let half = (size / 2) as f32;
    let mut patch = Vec::with_capacity(size * size);
    for j in 0..size {
        for i in 0..size {
            let v = image.bilinear(center.x - half + i as f32, center.y - half + j as f32)?;
            patch.push(v.round().clamp(0.0, 255.0) as u8);
        }
    }
    Some(patch)
}
