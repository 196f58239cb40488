//! What is logged where (the table in the module docs): the static setup, and per frame
//! of each phase the pose, paths, camera image, features, scalars and events.

use qualnav::control::Vote;
use qualnav::drive::Frame;
use qualnav::klt::Point;
use qualnav::replay::{Decision, ReplayState};
use qualnav::route::Route;
use qualnav::teach::TeachStep;
use qualnav_scenes::Scene;
use qualnav_sim::physics::{GroundTruth, P3atConfig};

use super::{Phase, Recorder};
use crate::metrics::{ErrorSample, Polyline, PoseSample};
use crate::runner::TrialObserver;
use crate::spec::TrialSpec;

/// Annotation classes of `replay/camera/features`.
const CLASS_NO_VOTE: u16 = 0;
const CLASS_LEFT: u16 = 1;
const CLASS_RIGHT: u16 = 2;
const CLASS_LOST: u16 = 3;
const CLASS_MILESTONE: u16 = 4;

/// Trajectories in the 3D view keep a point every this many metres.
const PATH_SPACING_M: f32 = 0.02;

fn class_of(vote: Vote) -> u16 {
    match vote {
        Vote::Left => CLASS_LEFT,
        Vote::Right => CLASS_RIGHT,
        Vote::None => CLASS_NO_VOTE,
    }
}

/// Image-space position for Rerun: its pixel (0, 0) covers [0, 1)², the tracker's pixel
/// centres are at integer coordinates.
fn pixel(p: Point) -> [f32; 2] {
    [p.x + 0.5, p.y + 0.5]
}

/// A growing polyline, thinned to [`PATH_SPACING_M`].
#[derive(Default)]
pub(super) struct Path3 {
    points: Vec<[f32; 3]>,
}

impl Path3 {
    pub(super) fn push(&mut self, p: [f32; 3]) {
        let far = self.points.last().is_none_or(|q| {
            let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() >= PATH_SPACING_M
        });
        if far {
            self.points.push(p);
        }
    }
}

/// Per-phase state.
#[derive(Default)]
pub(super) struct ReplayTrack {
    segment: Option<usize>,
    state: Option<ReplayState>,
    /// Tracked feature positions of the previous frame (index, position), for "lost".
    previous: Vec<(usize, Point)>,
    path: Path3,
}

impl Recorder {
    pub(super) fn log_static_setup(&mut self) {
        self.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        let p3at = P3atConfig::default();
        let body_height_m = (p3at.body_top_m - p3at.ground_clearance_m) as f32;
        for phase in ["teach", "replay"] {
            let color = if phase == "teach" {
                rerun::Color::from_rgb(31, 90, 200)
            } else {
                rerun::Color::from_rgb(210, 40, 40)
            };
            self.log_static(
                &format!("world/{phase}/robot/body"),
                &rerun::Boxes3D::from_centers_and_sizes(
                    [[
                        0.0,
                        0.0,
                        p3at.ground_clearance_m as f32 + 0.5 * body_height_m,
                    ]],
                    [[
                        p3at.body_length_m as f32,
                        p3at.body_width_m as f32,
                        body_height_m,
                    ]],
                )
                .with_colors([color]),
            );
            self.log_static(
                &format!("world/{phase}/robot/heading"),
                &rerun::Arrows3D::from_vectors([[0.5, 0.0, 0.0]])
                    .with_origins([[0.0, 0.0, p3at.body_top_m as f32]])
                    .with_colors([color]),
            );
        }
        let classes: [(u16, &str, rerun::Rgba32); 5] = [
            (
                CLASS_NO_VOTE,
                "no vote",
                rerun::Rgba32::from_rgb(170, 170, 170),
            ),
            (
                CLASS_LEFT,
                "turn left",
                rerun::Rgba32::from_rgb(230, 40, 40),
            ),
            (
                CLASS_RIGHT,
                "turn right",
                rerun::Rgba32::from_rgb(40, 110, 240),
            ),
            (CLASS_LOST, "lost", rerun::Rgba32::from_rgb(250, 200, 0)),
            (
                CLASS_MILESTONE,
                "milestone position",
                rerun::Rgba32::from_rgb(40, 200, 80),
            ),
        ];
        self.log_static("replay/camera", &rerun::AnnotationContext::new(classes));
    }
}

fn translation(truth: &GroundTruth) -> [f32; 3] {
    let t = truth.world_from_robot.translation_m;
    [t[0] as f32, t[1] as f32, t[2] as f32]
}

fn pose(truth: &GroundTruth) -> rerun::Transform3D {
    let q = truth.world_from_robot.rotation_xyzw;
    rerun::Transform3D::from_translation_rotation(
        translation(truth),
        rerun::Quaternion::from_xyzw([q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]),
    )
}

fn strip(points: &[[f32; 3]], color: rerun::Color, radius_m: f32) -> rerun::LineStrips3D {
    rerun::LineStrips3D::new([points.to_vec()])
        .with_colors([color])
        .with_radii([rerun::Radius::new_scene_units(radius_m)])
}

impl TrialObserver for Recorder {
    fn trial_started(&mut self, spec: &TrialSpec, scene: &Scene) {
        let tint = |t: [f32; 3]| {
            rerun::Color::from_rgb(
                (t[0].clamp(0.0, 1.0) * 255.0) as u8,
                (t[1].clamp(0.0, 1.0) * 255.0) as u8,
                (t[2].clamp(0.0, 1.0) * 255.0) as u8,
            )
        };
        let yaw = |deg: f64| {
            let h = 0.5 * deg.to_radians();
            rerun::Quaternion::from_xyzw([0.0, 0.0, h.sin() as f32, h.cos() as f32])
        };
        if !scene.planes.is_empty() {
            let planes = &scene.planes;
            self.log_static(
                "world/scene/ground",
                &rerun::Boxes3D::from_centers_and_sizes(
                    planes
                        .iter()
                        .map(|p| [p.center_m[0] as f32, p.center_m[1] as f32, p.z_m as f32]),
                    planes
                        .iter()
                        .map(|p| [p.size_m[0] as f32, p.size_m[1] as f32, 0.0]),
                )
                .with_colors(planes.iter().map(|p| tint(p.material.tint))),
            );
        }
        if !scene.boxes.is_empty() {
            let boxes = &scene.boxes;
            self.log_static(
                "world/scene/objects",
                &rerun::Boxes3D::from_centers_and_sizes(
                    boxes.iter().map(|b| {
                        let p = b.pose.position_m;
                        [p[0] as f32, p[1] as f32, (p[2] + 0.5 * b.size_m[2]) as f32]
                    }),
                    boxes
                        .iter()
                        .map(|b| [b.size_m[0] as f32, b.size_m[1] as f32, b.size_m[2] as f32]),
                )
                .with_quaternions(boxes.iter().map(|b| yaw(b.pose.yaw_deg)))
                .with_colors(boxes.iter().map(|b| tint(b.material.tint))),
            );
        }
        if !scene.cylinders.is_empty() {
            let cyl = &scene.cylinders;
            self.log_static(
                "world/scene/cylinders",
                &rerun::Cylinders3D::from_lengths_and_radii(
                    cyl.iter().map(|c| c.height_m as f32),
                    cyl.iter().map(|c| c.radius_m as f32),
                )
                .with_centers(cyl.iter().map(|c| {
                    let p = c.pose.position_m;
                    [p[0] as f32, p[1] as f32, (p[2] + 0.5 * c.height_m) as f32]
                }))
                .with_colors(cyl.iter().map(|c| tint(c.material.tint))),
            );
        }
        if !scene.ramps.is_empty() {
            // The running surface's outline: foot edge, top edge.
            let outlines: Vec<Vec<[f32; 3]>> = scene
                .ramps
                .iter()
                .map(|r| {
                    let (s, c) = r.pose.yaw_deg.to_radians().sin_cos();
                    let p = r.pose.position_m;
                    let at = |along: f64, across: f64, up: f64| {
                        [
                            (p[0] + along * c - across * s) as f32,
                            (p[1] + along * s + across * c) as f32,
                            (p[2] + up) as f32,
                        ]
                    };
                    let w = 0.5 * r.width_m;
                    vec![
                        at(0.0, -w, 0.0),
                        at(r.length_m, -w, r.rise_m),
                        at(r.length_m, w, r.rise_m),
                        at(0.0, w, 0.0),
                        at(0.0, -w, 0.0),
                    ]
                })
                .collect();
            self.log_static("world/scene/ramps", &rerun::LineStrips3D::new(outlines));
        }
        let waypoints: Vec<[f32; 3]> = spec
            .teach
            .waypoints_m
            .iter()
            .map(|w| [w[0] as f32, w[1] as f32, 0.02])
            .collect();
        self.log_static(
            "world/waypoints",
            &rerun::Points3D::new(waypoints)
                .with_radii([rerun::Radius::new_scene_units(0.05)])
                .with_colors([rerun::Color::from_rgb(120, 120, 120)]),
        );
    }

    fn teach_frame(&mut self, frame: &Frame, step: &TeachStep, truth: &GroundTruth) {
        self.set_time(Phase::Teach, step.frame_index, frame.time_s);
        self.log("world/teach/robot", &pose(truth));
        self.teach_path.push(translation(truth));
        self.scalar("teach/segment", step.segment as f64);
        self.scalar("teach/features/tracked", step.tracked as f64);
        self.scalar("teach/features/selected", step.selected as f64);
        // A segment's first frame is the previous one's milestone (§IV-A).
        let segment_start = step.closed.is_some() || step.frame_index == 0;
        if step.frame_index.is_multiple_of(self.image_every) || segment_start {
            self.log_image("teach/camera/image", &frame.image);
            self.log(
                "teach/camera/features",
                &rerun::Points2D::new(step.points.iter().map(|p| pixel(*p)))
                    .with_colors([rerun::Color::from_rgb(0, 220, 220)])
                    .with_radii([rerun::Radius::new_ui_points(3.0)]),
            );
        }
        if let Some((segment, stored)) = step.closed {
            self.log(
                "teach/events",
                &rerun::TextLog::new(format!(
                    "segment {segment} closed: {stored} features stored; segment {} starts with {} selected",
                    step.segment, step.selected
                )),
            );
            let path = strip(
                &self.teach_path.points,
                rerun::Color::from_rgb(31, 90, 200),
                0.015,
            );
            self.log("world/teach/path", &path);
        }
    }

    fn taught(&mut self, route: &Route, taught: &[PoseSample]) {
        self.milestones = route
            .segments
            .iter()
            .map(|s| s.features.iter().map(|f| f.milestone).collect())
            .collect();
        self.taught = Some(Polyline::new(
            taught.iter().map(|p| [p.x_m, p.y_m]).collect(),
        ));
        let points: Vec<[f32; 3]> = taught
            .iter()
            .map(|p| [p.x_m as f32, p.y_m as f32, p.z_m as f32])
            .collect();
        let path = strip(&points, rerun::Color::from_rgb(31, 90, 200), 0.015);
        // Static, under its own entity (static data would hide the temporal growing
        // path of `world/teach/path`): the whole route stays in view during the replay.
        self.log_static("world/taught_path", &path);
    }

    fn replay_frame(&mut self, frame: &Frame, d: &Decision, truth: &GroundTruth) {
        self.set_time(Phase::Replay, d.frame_index, frame.time_s);
        self.log("world/replay/robot", &pose(truth));
        self.replay.path.push(translation(truth));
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

        let new_segment = self.replay.segment != Some(d.segment);
        if new_segment || d.acquired {
            self.replay.previous.clear();
        }
        let milestone = self
            .milestones
            .get(d.segment)
            .filter(|_| new_segment)
            .map(|points| {
                rerun::Points2D::new(points.iter().map(|p| pixel(*p)))
                    .with_class_ids([CLASS_MILESTONE])
                    .with_radii([rerun::Radius::new_ui_points(4.0)])
            });
        if let Some(milestone) = milestone {
            self.log("replay/camera/milestone", &milestone);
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
                .with_radii([rerun::Radius::new_ui_points(3.0)]);
            self.log("replay/camera/features", &features);
            let lines = rerun::LineStrips2D::new(
                d.features
                    .iter()
                    .map(|f| vec![pixel(f.current), pixel(f.milestone)]),
            )
            .with_class_ids(d.features.iter().map(|f| class_of(f.vote)))
            .with_radii([rerun::Radius::new_ui_points(1.0)]);
            self.log("replay/camera/to_milestone", &lines);
        }
        self.replay.previous = d.features.iter().map(|f| (f.index, f.current)).collect();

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
        if d.milestone.is_some() || d.state.is_terminal() {
            let path = strip(
                &self.replay.path.points,
                rerun::Color::from_rgb(210, 40, 40),
                0.015,
            );
            self.log("world/replay/path", &path);
        }
        self.replay.segment = Some(d.segment);
        self.replay.state = Some(d.state);
    }

    fn replay_ended(&mut self, replayed: &[PoseSample], _errors: &[ErrorSample]) {
        // Where the robot came to rest after the stop (latency, deceleration): the whole
        // replayed path, at the time of its last sample.
        if let Some(last) = replayed.last() {
            let (_, time_timeline) = Phase::Replay.timelines();
            self.rec.set_duration_secs(time_timeline, last.time_s);
            let points: Vec<[f32; 3]> = replayed
                .iter()
                .map(|p| [p.x_m as f32, p.y_m as f32, p.z_m as f32])
                .collect();
            let path = strip(&points, rerun::Color::from_rgb(210, 40, 40), 0.015);
            self.log("world/replay/path", &path);
        }
    }
}
