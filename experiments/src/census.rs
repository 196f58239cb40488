//! The feature census of a trial: what the navigator's features lie on — ground,
//! structure, vegetation, a moving occluder or sky — for the features selected and stored
//! while teaching and those found again at the replay's segment starts, from ray casts
//! into the simulated scene ([`qualnav_sim::census`]). It shows why a world is hard (a
//! route stored on asphalt grain, a wood of look-alike leaves), and it tells a stored
//! feature found at its taught place from one matched onto something else: a feature
//! found more than [`OFF_TARGET_PX`] from where its taught 3D point now projects is
//! counted *off target*. A feature taught on the sky (a leaf's or a roof's edge against
//! it) has no 3D point, so where it is found cannot be checked: those are counted apart,
//! not as off target.

use qualnav::klt::Point;
use qualnav::replay::Decision;
use qualnav::route::Route;
use qualnav::teach::TeachStep;
use qualnav_sim::census::{Anchor, Census, Surface};
use qualnav_sim::physics::RigidPose;
use serde::Serialize;

/// A feature found at a segment start farther than this from where its taught point
/// projects, pixels, is off target (KLT's own error is well under a pixel; a feature on a
/// depth edge moves with the parallax of its two sides and can reach a few pixels).
pub const OFF_TARGET_PX: f32 = 3.0;

/// Counts of features by the surface they lie on.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SurfaceCounts {
    pub ground: usize,
    pub structure: usize,
    pub vegetation: usize,
    pub occluder: usize,
    pub sky: usize,
}

impl SurfaceCounts {
    fn add(&mut self, surface: Surface) {
        *match surface {
            Surface::Ground => &mut self.ground,
            Surface::Structure => &mut self.structure,
            Surface::Vegetation => &mut self.vegetation,
            Surface::Occluder => &mut self.occluder,
            Surface::Sky => &mut self.sky,
        } += 1;
    }

    /// Adds `other`'s counts to these.
    pub fn merge(&mut self, other: &SurfaceCounts) {
        self.ground += other.ground;
        self.structure += other.structure;
        self.vegetation += other.vegetation;
        self.occluder += other.occluder;
        self.sky += other.sky;
    }

    pub fn total(&self) -> usize {
        self.ground + self.structure + self.vegetation + self.occluder + self.sky
    }

    /// The counts in [`Surface::ALL`] order.
    pub fn by_surface(&self) -> [(Surface, usize); 5] {
        [
            (Surface::Ground, self.ground),
            (Surface::Structure, self.structure),
            (Surface::Vegetation, self.vegetation),
            (Surface::Occluder, self.occluder),
            (Surface::Sky, self.sky),
        ]
    }

    /// "ground 41 % · structure 52 % · …" (kinds with no feature left out).
    pub fn shares(&self) -> String {
        let total = self.total();
        if total == 0 {
            return "—".into();
        }
        self.by_surface()
            .iter()
            .filter(|(_, n)| *n > 0)
            .map(|(s, n)| format!("{} {:.0} %", s.as_str(), 100.0 * *n as f64 / total as f64))
            .collect::<Vec<_>>()
            .join(" · ")
    }
}

/// A trial's census.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FeatureCensus {
    /// Every feature selected while teaching (at each segment's first image).
    pub teach_selected: SurfaceCounts,
    /// Every feature stored in the route (survived its whole segment).
    pub teach_stored: SurfaceCounts,
    /// Every stored feature found again where a replay segment starts (or resumes).
    pub replay_found: SurfaceCounts,
    /// Of `replay_found`, those found off target (see the module docs), by the surface
    /// where they were found.
    pub replay_off_target: SurfaceCounts,
    /// Of `replay_found`, those taught on the sky: no 3D point to check them against.
    pub replay_unchecked: SurfaceCounts,
}

impl FeatureCensus {
    /// Found features whose place could be checked (taught on a surface, not the sky).
    pub fn replay_checked(&self) -> usize {
        self.replay_found.total() - self.replay_unchecked.total()
    }

    /// "12 of 3456 (0 %)": the off-target count among the checked features.
    pub fn off_target_text(&self) -> String {
        let checked = self.replay_checked();
        if checked == 0 {
            return "—".into();
        }
        let off = self.replay_off_target.total();
        format!(
            "{off} of {checked} ({:.0} %)",
            100.0 * off as f64 / checked as f64
        )
    }
}

/// Collects the census while a trial runs.
pub struct CensusTally {
    census: Census,
    census_counts: FeatureCensus,
    /// The robot's pose at every teach frame.
    teach_poses: Vec<RigidPose>,
    /// Per segment, per stored feature: its taught 3D point, followed as its surface
    /// moves (a leaf in the wind); None: sky.
    stored_points: Vec<Vec<Option<Anchor>>>,
}

impl CensusTally {
    pub fn new(census: Census) -> Self {
        Self {
            census,
            census_counts: FeatureCensus::default(),
            teach_poses: Vec::new(),
            stored_points: Vec::new(),
        }
    }

    /// A teach frame: the robot stood at `pose` at `time_s`.
    pub fn teach_frame(&mut self, pose: &RigidPose, time_s: f64, step: &TeachStep) {
        self.teach_poses.push(*pose);
        // A segment starts on the first frame and on every frame that closed one: its
        // candidates are then the features just selected.
        if step.frame_index == 0 || step.closed.is_some() {
            for &p in &step.points {
                let hit = self.census.look(pose, time_s, p);
                self.census_counts.teach_selected.add(hit.surface);
            }
        }
    }

    /// The route as taught: classifies its stored features in their first images.
    pub fn taught(&mut self, route: &Route) {
        self.stored_points = route
            .segments
            .iter()
            .map(|seg| {
                let pose = self.teach_poses.get(seg.first_frame as usize).copied();
                seg.features
                    .iter()
                    .map(|f| {
                        let hit =
                            pose.map(|pose| self.census.look(&pose, seg.first_time_s, f.first));
                        let surface = hit.map_or(Surface::Sky, |h| h.surface);
                        self.census_counts.teach_stored.add(surface);
                        hit.and_then(|h| h.anchor(seg.first_time_s))
                    })
                    .collect()
            })
            .collect();
    }

    /// A replay frame: the robot stood at `pose` at `time_s`.
    pub fn replay_frame(&mut self, pose: &RigidPose, time_s: f64, decision: &Decision) {
        if !decision.acquired {
            return;
        }
        for f in &decision.features {
            let hit = self.census.look(pose, time_s, f.current);
            self.census_counts.replay_found.add(hit.surface);
            let taught = self
                .stored_points
                .get(decision.segment)
                .and_then(|s| s.get(f.index))
                .copied()
                .flatten()
                .map(|a| a.at(time_s));
            match found_place(&self.census, pose, taught, f.current) {
                FoundPlace::OnTarget => {}
                FoundPlace::OffTarget => self.census_counts.replay_off_target.add(hit.surface),
                FoundPlace::Unchecked => self.census_counts.replay_unchecked.add(hit.surface),
            }
        }
    }

    pub fn finish(self) -> FeatureCensus {
        self.census_counts
    }
}

/// Where a stored feature was found, against where its taught point (where it now
/// stands, `taught_m`) projects.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum FoundPlace {
    /// Within [`OFF_TARGET_PX`] of the taught point's projection.
    OnTarget,
    /// Farther, or the taught point is out of view: matched onto something else.
    OffTarget,
    /// Taught on the sky: no 3D point to check against.
    Unchecked,
}

fn found_place(
    census: &Census,
    pose: &RigidPose,
    taught_m: Option<[f64; 3]>,
    found: Point,
) -> FoundPlace {
    let Some(taught_m) = taught_m else {
        return FoundPlace::Unchecked;
    };
    match census.project(pose, taught_m) {
        Some(q) if q.distance(found) <= OFF_TARGET_PX => FoundPlace::OnTarget,
        _ => FoundPlace::OffTarget,
    }
}

/// The census as a Markdown table (a trial's summary).
pub fn census_md(c: &FeatureCensus) -> String {
    let mut out = String::from(
        "| features | n | ground | structure | vegetation | occluder | sky |\n|---|---|---|---|---|---|---|\n",
    );
    let rows = [
        ("selected while teaching", &c.teach_selected),
        ("stored in the route", &c.teach_stored),
        ("found at replay segment starts", &c.replay_found),
        ("… of them off target", &c.replay_off_target),
        (
            "… of them taught on the sky (not checked)",
            &c.replay_unchecked,
        ),
    ];
    for (label, counts) in rows {
        let total = counts.total();
        let cell = |n: usize| {
            if total == 0 {
                "—".to_string()
            } else {
                format!("{:.0} %", 100.0 * n as f64 / total as f64)
            }
        };
        out.push_str(&format!(
            "| {label} | {total} | {} | {} | {} | {} | {} |\n",
            cell(counts.ground),
            cell(counts.structure),
            cell(counts.vegetation),
            cell(counts.occluder),
            cell(counts.sky)
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use qualnav_scenes::Scene;
    use qualnav_sim::camera::CameraModel;

    /// A wall 10 m ahead of the robot, sky above it.
    const WORLD: &str = r#"
name = "wall ahead"
[[box]]
pose = { position_m = [10.5, 0, 0] }
size_m = [1, 6, 2.5]
material = { texture = "bricks" }
"#;

    #[test]
    fn a_found_feature_is_checked_against_its_taught_point_unless_taught_on_the_sky() {
        let scene = Scene::from_toml_str(WORLD).expect("the test world parses");
        let camera = CameraModel::webcam();
        let census = Census::new(&scene, &camera).expect("census");
        let robot = RigidPose {
            translation_m: [0.0, 0.0, 0.0],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        };
        let (w, h) = (camera.width as f32, camera.height as f32);
        let on_wall = Point::new(w / 2.0, h / 2.0);
        let hit = census.look(&robot, 0.0, on_wall);
        assert_eq!(hit.surface, Surface::Structure);
        let taught = hit.point_m;
        assert!(taught.is_some(), "the wall gives a 3D point");
        let place = |found: Point| found_place(&census, &robot, taught, found);
        assert_eq!(place(on_wall), FoundPlace::OnTarget);
        let near = Point::new(on_wall.x + OFF_TARGET_PX - 0.5, on_wall.y);
        assert_eq!(place(near), FoundPlace::OnTarget);
        let beside = Point::new(on_wall.x + OFF_TARGET_PX + 1.0, on_wall.y);
        assert_eq!(place(beside), FoundPlace::OffTarget);
        // A point behind the camera projects nowhere: whatever was found is not it.
        let behind = Some([-5.0, 0.0, 1.0]);
        assert_eq!(
            found_place(&census, &robot, behind, on_wall),
            FoundPlace::OffTarget
        );
        // Taught on the sky (above the wall): nothing to check, wherever it is found.
        let sky = census.look(&robot, 0.0, Point::new(w / 2.0, 2.0));
        assert_eq!(sky.surface, Surface::Sky);
        assert_eq!(
            found_place(&census, &robot, sky.point_m, on_wall),
            FoundPlace::Unchecked
        );
    }

    #[test]
    fn off_target_share_counts_only_the_checked_features() {
        let mut c = FeatureCensus::default();
        c.replay_found.structure = 8;
        c.replay_found.sky = 2;
        c.replay_unchecked.sky = 2;
        c.replay_off_target.structure = 2;
        assert_eq!(c.replay_checked(), 8);
        assert_eq!(c.off_target_text(), "2 of 8 (25 %)");
        c.replay_unchecked.structure = 8;
        assert_eq!(c.off_target_text(), "—");
    }
}
