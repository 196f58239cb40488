//! The feature census of a trial: what the navigator's features lie on — ground,
//! structure, vegetation, a moving occluder or sky — for the features selected and stored
//! while teaching and those found again at the replay's segment starts, from ray casts
//! into the simulated scene ([`qualnav_sim::census`]). It shows why a world is hard (a
//! route stored on asphalt grain, a wood of look-alike leaves), and it tells a stored
//! feature found at its taught place from one matched onto something else: a feature
//! found more than [`OFF_TARGET_PX`] from where its taught 3D point now projects is
//! counted *off target*.

use qualnav::replay::Decision;
use qualnav::route::Route;
use qualnav::teach::TeachStep;
use qualnav_sim::census::{Census, Surface};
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
}

/// Collects the census while a trial runs.
pub struct CensusTally {
    census: Census,
    census_counts: FeatureCensus,
    /// The robot's pose at every teach frame.
    teach_poses: Vec<RigidPose>,
    /// Per segment, per stored feature: its taught 3D point (None: sky).
    stored_points: Vec<Vec<Option<[f64; 3]>>>,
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
                        hit.and_then(|h| h.point_m)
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
                .flatten();
            let on_target = taught
                .and_then(|p| self.census.project(pose, p))
                .is_some_and(|q| q.distance(f.current) <= OFF_TARGET_PX);
            if !on_target {
                self.census_counts.replay_off_target.add(hit.surface);
            }
        }
    }

    pub fn finish(self) -> FeatureCensus {
        self.census_counts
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
