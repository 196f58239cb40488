//! What is logged where (the table in the module docs): the static setup, and per frame
//! of each phase the pose, paths, camera image, features, scalars and events.

use qualnav::control::Vote;
use qualnav::drive::Frame;
use qualnav::klt::Point;
use qualnav::replay::Decision;
use qualnav::route::Route;
use qualnav::teach::TeachStep;
use qualnav_scenes::Scene;
use qualnav_sim::physics::{GroundTruth, P3atConfig};

use super::{Phase, Recorder};
use crate::metrics::{ErrorSample, Polyline, PoseSample};
use crate::runner::TrialObserver;
use crate::spec::TrialSpec;

/// Annotation classes of the features in `replay/camera` and `replay/milestone_view`
/// (the context is logged on `replay`, so both views share the legend and colours).
pub(super) const CLASS_NO_VOTE: u16 = 0;
pub(super) const CLASS_LEFT: u16 = 1;
pub(super) const CLASS_RIGHT: u16 = 2;
pub(super) const CLASS_LOST: u16 = 3;
pub(super) const CLASS_MILESTONE: u16 = 4;
pub(super) const CLASS_UNTRACKED: u16 = 5;

/// Trajectories in the 3D view keep a point every this many metres.
const PATH_SPACING_M: f32 = 0.02;

pub(super) fn class_of(vote: Vote) -> u16 {
    match vote {
        Vote::Left => CLASS_LEFT,
        Vote::Right => CLASS_RIGHT,
        Vote::None => CLASS_NO_VOTE,
    }
}

/// Image-space position for Rerun: its pixel (0, 0) covers [0, 1)², the tracker's pixel
/// centres are at integer coordinates.
pub(super) fn pixel(p: Point) -> [f32; 2] {
    [p.x + 0.5, p.y + 0.5]
}

/// A growing polyline, thinned to [`PATH_SPACING_M`].
#[derive(Default)]
pub(super) struct Path3 {
    pub(super) points: Vec<[f32; 3]>,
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

impl Recorder {
    pub(super) fn log_static_setup(&mut self) {
        self.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        let p3at = P3atConfig::default();
        let body_height_m = (p3at.body_top_m - p3at.ground_clearance_m) as f32;
        // `world/milestone/robot`: where the teacher stood when it took the milestone
        // image the replay is heading for (the teach colour, half transparent).
        for (robot, color) in [
            ("teach", taught_colour()),
            ("replay", replayed_colour()),
            (
                "milestone",
                rerun::Color::from_unmultiplied_rgba(31, 90, 200, 110),
            ),
        ] {
            self.log_static(
                &format!("world/{robot}/robot/body"),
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
                &format!("world/{robot}/robot/heading"),
                &rerun::Arrows3D::from_vectors([[0.5, 0.0, 0.0]])
                    .with_origins([[0.0, 0.0, p3at.body_top_m as f32]])
                    .with_colors([color]),
            );
        }
        let classes: [(u16, &str, rerun::Rgba32); 6] = [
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
            (
                CLASS_UNTRACKED,
                "stored, not tracked now",
                rerun::Rgba32::from_rgb(90, 90, 90),
            ),
        ];
        self.log_static("replay", &rerun::AnnotationContext::new(classes));
        self.log_series_styles();
    }

    /// Names, colours and markers of the time series (the default blueprint's plots).
    fn log_series_styles(&mut self) {
        let line = |name: &str, color: rerun::Color| {
            rerun::SeriesLines::new()
                .with_names([name])
                .with_colors([color])
        };
        let red = rerun::Color::from_rgb(230, 40, 40);
        let blue = rerun::Color::from_rgb(40, 110, 240);
        let gray = rerun::Color::from_rgb(150, 150, 150);
        self.log_static("replay/votes/n_left", &line("N_L (turn left)", red));
        self.log_static("replay/votes/n_right", &line("N_R (turn right)", blue));
        self.log_static(
            "replay/mse_px2",
            &line("MSE of x against the milestone, px²", gray),
        );
        self.log_static(
            "replay/milestones",
            &rerun::SeriesPoints::new()
                .with_names(["milestone (MSE minimum)"])
                .with_colors([rerun::Color::from_rgb(40, 200, 80)])
                .with_markers([rerun::components::MarkerShape::Diamond])
                .with_marker_sizes([5.0]),
        );
        self.log_static(
            "replay/y/bounds",
            &rerun::SeriesLines::new()
                .with_names(["y = 0 (below: turn left)", "y = 1 (above: turn right)"])
                .with_colors([red, blue]),
        );
        self.log_static(
            "replay/error_m",
            &line("distance to the taught path, m", replayed_colour()),
        );
    }
}

pub(super) fn translation(truth: &GroundTruth) -> [f32; 3] {
    let t = truth.world_from_robot.translation_m;
    [t[0] as f32, t[1] as f32, t[2] as f32]
}

pub(super) fn pose(truth: &GroundTruth) -> rerun::Transform3D {
    let q = truth.world_from_robot.rotation_xyzw;
    rerun::Transform3D::from_translation_rotation(
        translation(truth),
        rerun::Quaternion::from_xyzw([q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]),
    )
}

pub(super) fn strip(
    points: &[[f32; 3]],
    color: rerun::Color,
    radius_m: f32,
) -> rerun::LineStrips3D {
    rerun::LineStrips3D::new([points.to_vec()])
        .with_colors([color])
        .with_radii([rerun::Radius::new_scene_units(radius_m)])
}

/// The taught path's colour in 3D (blue, as in the trajectory plot).
pub(super) fn taught_colour() -> rerun::Color {
    rerun::Color::from_rgb(31, 90, 200)
}

/// The replayed path's colour in 3D (red, as in the trajectory plot).
pub(super) fn replayed_colour() -> rerun::Color {
    rerun::Color::from_rgb(210, 40, 40)
}

/// A ground-truth path as one 3D line.
pub(super) fn samples_strip(samples: &[PoseSample], color: rerun::Color) -> rerun::LineStrips3D {
    let points: Vec<[f32; 3]> = samples
        .iter()
        .map(|p| [p.x_m as f32, p.y_m as f32, p.z_m as f32])
        .collect();
    strip(&points, color, 0.015)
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
        // A frame that closes a segment is that segment's milestone image: kept (as
        // JPEG) for the replay's view of the milestone ahead. The last frame may close
        // the last segment when teaching ends, so it is kept raw until then.
        if step.closed.is_some()
            && let Some(jpeg) = self.encode(&frame.image)
        {
            self.keep_milestone(step.frame_index, jpeg.clone(), pose(truth));
            self.log_jpeg("teach/camera/image", jpeg);
        } else if step.frame_index.is_multiple_of(self.image_every) || segment_start {
            self.log_image("teach/camera/image", &frame.image);
        }
        self.keep_last_teach_frame(step.frame_index, &frame.image, pose(truth));
        if step.frame_index.is_multiple_of(self.image_every) || segment_start {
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
            let path = strip(&self.teach_path.points, taught_colour(), 0.015);
            self.log("world/teach/path", &path);
        }
    }

    fn taught(&mut self, route: &Route, taught: &[PoseSample]) {
        self.match_milestone_views(route);
        self.milestones = route
            .segments
            .iter()
            .map(|s| s.features.iter().map(|f| f.milestone).collect())
            .collect();
        self.taught = Some(Polyline::new(
            taught.iter().map(|p| [p.x_m, p.y_m]).collect(),
        ));
        let path = samples_strip(taught, taught_colour());
        // Static, under its own entity (static data would hide the temporal growing
        // path of `world/teach/path`): the whole route stays in view during the replay.
        self.log_static("world/taught_path", &path);
    }

    fn replay_frame(&mut self, frame: &Frame, d: &Decision, truth: &GroundTruth) {
        self.log_replay_frame(frame, d, truth);
    }

    fn replay_ended(&mut self, replayed: &[PoseSample], _errors: &[ErrorSample]) {
        self.log_replay_end(replayed);
    }
}
