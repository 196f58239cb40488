//! What is logged per replay frame (the table in the module docs), and the teaching
//! frames the replay is shown beside.
//!
//! The replay's timelines also carry what the replay is heading for: at each segment
//! start the segment's milestone image (its last teaching frame, §IV-A: the image whose
//! feature coordinates the replay compares with, §IV-B) in `replay/milestone_view`, and
//! where the teacher stood when it took it (`world/milestone/robot`). So on
//! `replay_frame` the teach and replay views of the default blueprint show the same
//! features, coloured by the same votes, in the image the robot sees and in the one it
//! steers towards.

use qualnav::drive::Frame;
use qualnav::image::GrayImage;
use qualnav::klt::Point;
use qualnav::replay::{Decision, ReplayState};
use qualnav::route::Route;
use qualnav_sim::physics::GroundTruth;

use super::entities::{
    CLASS_LOST, CLASS_MILESTONE, CLASS_UNTRACKED, Path3, class_of, pixel, pose, replayed_colour,
    samples_strip, strip, translation,
};
use super::{Phase, Recorder};
use crate::metrics::PoseSample;

/// The replay's state between frames.
#[derive(Default)]
pub(super) struct ReplayTrack {
    segment: Option<usize>,
    state: Option<ReplayState>,
    /// Tracked feature positions of the previous frame (index, position), for "lost".
    previous: Vec<(usize, Point)>,
    path: Path3,
    /// (frame, time, MSE) of every replay frame so far: a milestone is confirmed a few
    /// frames after its MSE minimum, and is marked back at the minimum (Fig. 5).
    mse: Vec<(u64, f64, Option<f32>)>,
    /// How many `replay/y/<feature>` series have their style logged.
    y_series: usize,
}

/// The teaching frames that are milestone images, for the replay's milestone view.
#[derive(Default)]
pub(super) struct MilestoneViews {
    /// (teaching frame index, JPEG, teacher's pose) of each frame that closed a segment.
    closed: Vec<(u64, Vec<u8>, rerun::Transform3D)>,
    /// The latest teaching frame: teaching's end may close the last segment on it.
    last: Option<(u64, GrayImage, rerun::Transform3D)>,
    /// Per segment, its milestone image and pose (after teaching).
    by_segment: Vec<Option<(Vec<u8>, rerun::Transform3D)>>,
}

impl Recorder {
    pub(super) fn keep_milestone(&mut self, frame: u64, jpeg: Vec<u8>, pose: rerun::Transform3D) {
        self.views.closed.push((frame, jpeg, pose));
    }

    pub(super) fn keep_last_teach_frame(
        &mut self,
        frame: u64,
        image: &GrayImage,
        pose: rerun::Transform3D,
    ) {
        match &mut self.views.last {
            // Reuses the buffer: no allocation per frame.
            Some((f, kept, p)) if kept.width() == image.width() => {
                *f = frame;
                kept.pixels_mut().copy_from_slice(image.pixels());
                *p = pose;
            }
            _ => self.views.last = Some((frame, image.clone(), pose)),
        }
    }

    /// After teaching: each segment's milestone image, found by its teaching frame.
    pub(super) fn match_milestone_views(&mut self, route: &Route) {
        let mut by_segment = Vec::with_capacity(route.segments.len());
        for seg in &route.segments {
            let kept = self
                .views
                .closed
                .iter()
                .find(|(f, _, _)| *f == seg.milestone_frame)
                .map(|(_, jpeg, pose)| (jpeg.clone(), pose.clone()));
            let view = match kept {
                Some(v) => Some(v),
                None => match self.views.last.take() {
                    Some((f, image, pose)) if f == seg.milestone_frame => {
                        self.encode(&image).map(|jpeg| (jpeg, pose))
                    }
                    other => {
                        self.views.last = other;
                        None
                    }
                },
            };
            by_segment.push(view);
        }
        self.views.by_segment = by_segment;
        self.views.closed = Vec::new();
        self.views.last = None;
    }

    pub(super) fn log_replay_frame(&mut self, frame: &Frame, d: &Decision, truth: &GroundTruth) {
        self.set_time(Phase::Replay, d.frame_index, frame.time_s);
        self.log("world/replay/robot", &pose(truth));
        self.replay.path.push(translation(truth));
        self.log_replay_scalars(d, truth, frame.time_s);

        let new_segment = self.replay.segment != Some(d.segment);
        if new_segment || d.acquired {
            self.replay.previous.clear();
        }
        if new_segment {
            self.log_segment_start(d.segment);
        }
        let lost: Vec<Point> = self
            .replay
            .previous
            .iter()
            .filter(|(i, _)| !d.features.iter().any(|f| f.index == *i))
            .map(|(_, p)| *p)
            .collect();
        if d.frame_index.is_multiple_of(self.image_every) || new_segment || d.acquired {
            self.log_image("replay/camera/image", &frame.image);
            self.log_features(d, &lost);
        }
        self.replay.previous = d.features.iter().map(|f| (f.index, f.current)).collect();
        self.log_replay_events(d);
        if d.milestone.is_some() || d.state.is_terminal() {
            let path = strip(&self.replay.path.points, replayed_colour(), 0.015);
            self.log("world/replay/path", &path);
        }
        self.replay.segment = Some(d.segment);
        self.replay.state = Some(d.state);
    }

    fn log_replay_scalars(&mut self, d: &Decision, truth: &GroundTruth, time_s: f64) {
        self.scalar("replay/votes/n_left", d.votes.n_left as f64);
        self.scalar("replay/votes/n_right", d.votes.n_right as f64);
        self.scalar("replay/features/tracked", d.tracked as f64);
        self.scalar("replay/features/stored", d.stored as f64);
        if let Some(mse) = d.mse_px2 {
            self.scalar("replay/mse_px2", f64::from(mse));
        }
        self.scalar("replay/segment", d.segment as f64);
        self.scalar("replay/command/turn_rate_dps", d.velocity.turn_rate_dps);
        self.scalar("replay/command/forward_mps", d.velocity.forward_mps);
        let t = truth.world_from_robot.translation_m;
        if let Some((error_m, _)) = self.taught.as_ref().map(|p| p.nearest([t[0], t[1]])) {
            self.scalar("replay/error_m", error_m);
        }
        // Eq. (1)'s normalized coordinate y of each tracked feature, one series per
        // stored feature of the segment (Fig. 8): below 0 votes left, above 1 right.
        for f in &d.features {
            while self.replay.y_series <= f.index {
                let i = self.replay.y_series;
                self.log_static(
                    &format!("replay/y/{i}"),
                    &rerun::SeriesPoints::new()
                        .with_names([format!("feature {i}")])
                        .with_marker_sizes([1.5]),
                );
                self.replay.y_series += 1;
            }
            self.scalar(&format!("replay/y/{}", f.index), f64::from(f.normalized));
        }
        self.scalar_pair("replay/y/bounds", [0.0, 1.0]);
        self.replay.mse.push((d.frame_index, time_s, d.mse_px2));
        // Marked where the MSE had its minimum, on that frame's time (Fig. 5).
        if let Some(m) = d.milestone
            && let Some(&(_, minimum_s, Some(mse))) = self
                .replay
                .mse
                .iter()
                .rev()
                .find(|(frame, _, _)| *frame == m.minimum_frame)
        {
            self.set_time(Phase::Replay, m.minimum_frame, minimum_s);
            self.scalar("replay/milestones", f64::from(mse));
            self.set_time(Phase::Replay, d.frame_index, time_s);
        }
    }

    /// The milestone image the replay now heads for, and where it was taken.
    fn log_segment_start(&mut self, segment: usize) {
        if let Some(points) = self.milestones.get(segment) {
            let milestone = rerun::Points2D::new(points.iter().map(|p| pixel(*p)))
                .with_class_ids([CLASS_MILESTONE])
                .with_radii([rerun::Radius::new_ui_points(4.0)])
                .with_show_labels(false);
            self.log("replay/camera/milestone", &milestone);
        }
        if let Some(Some((jpeg, pose))) = self.views.by_segment.get(segment) {
            let (jpeg, pose) = (jpeg.clone(), pose.clone());
            self.log_jpeg("replay/milestone_view/image", jpeg);
            self.log("world/milestone/robot", &pose);
        }
    }

    /// The tracked features in the current image (class = vote) and in the milestone
    /// image (same class; stored ones not tracked now in their own class), the lost ones,
    /// and a line from each to its milestone position.
    fn log_features(&mut self, d: &Decision, lost: &[Point]) {
        let positions = d
            .features
            .iter()
            .map(|f| pixel(f.current))
            .chain(lost.iter().map(|p| pixel(*p)));
        let classes = d
            .features
            .iter()
            .map(|f| class_of(f.vote))
            .chain(lost.iter().map(|_| CLASS_LOST));
        let features = rerun::Points2D::new(positions)
            .with_class_ids(classes)
            .with_radii([rerun::Radius::new_ui_points(3.0)])
            .with_show_labels(false);
        self.log("replay/camera/features", &features);
        let lines = rerun::LineStrips2D::new(
            d.features
                .iter()
                .map(|f| vec![pixel(f.current), pixel(f.milestone)]),
        )
        .with_class_ids(d.features.iter().map(|f| class_of(f.vote)))
        .with_radii([rerun::Radius::new_ui_points(1.0)])
        .with_show_labels(false);
        self.log("replay/camera/to_milestone", &lines);

        let Some(stored) = self.milestones.get(d.segment) else {
            return;
        };
        let mut classes = vec![CLASS_UNTRACKED; stored.len()];
        for f in &d.features {
            if let Some(c) = classes.get_mut(f.index) {
                *c = class_of(f.vote);
            }
        }
        let in_milestone = rerun::Points2D::new(stored.iter().map(|p| pixel(*p)))
            .with_class_ids(classes)
            .with_radii([rerun::Radius::new_ui_points(3.0)])
            .with_show_labels(false);
        self.log("replay/milestone_view/features", &in_milestone);
    }

    fn log_replay_events(&mut self, d: &Decision) {
        let mut events = Vec::new();
        if let Some(m) = d.milestone {
            events.push(format!(
                "milestone of segment {} reached (MSE minimum at frame {}, confirmed at frame {})",
                m.segment, m.minimum_frame, m.detected_frame
            ));
        }
        if d.acquired {
            events.push(format!(
                "segment {}: {} of {} stored features acquired",
                d.segment, d.tracked, d.stored
            ));
        }
        if self.replay.state != Some(d.state) {
            events.push(format!("state: {}", d.state.as_str()));
        }
        for e in events {
            self.log("replay/events", &rerun::TextLog::new(e));
        }
    }

    pub(super) fn log_replay_end(&mut self, replayed: &[PoseSample]) {
        // Where the robot came to rest after the stop (latency, deceleration): the whole
        // replayed path, at the time of its last sample.
        if let Some(last) = replayed.last() {
            let (_, time_timeline) = Phase::Replay.timelines();
            self.rec.set_duration_secs(time_timeline, last.time_s);
            self.log(
                "world/replay/path",
                &samples_strip(replayed, replayed_colour()),
            );
        }
    }
}
