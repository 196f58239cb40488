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
//!
//! The teaching run is checked the same way: a stored feature whose milestone position
//! is off target was carried onto something else during its segment (*mistracked while
//! teaching*: the route holds a wrong correspondence), and a feature the tracker lost
//! before its milestone (*dropped*) is counted with the tracker's reason and checked
//! where it was last tracked. Correct tracks dropped for their residue say the image is
//! too noisy for its texture (dusk); tracks off target say the texture misleads the
//! tracker (look-alikes, an edge it slides along).
//!
//! A feature whose tracking window spans a depth edge where it was taught (two surfaces
//! at different depths: a leaf against what lies behind it) is counted apart among the
//! stored, mistracked and off-target ones: its corner is no point of either surface, so
//! it drifts off the point under its centre with the parallax even when the tracker
//! follows the corner faithfully. The off-target features *not* on a depth edge are the
//! ones the tracker carried off a point of one surface.

use std::collections::BTreeMap;

use qualnav::klt::Point;
use qualnav::replay::Decision;
use qualnav::route::Route;
use qualnav::teach::{DroppedFeature, TeachStep};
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
    /// Of `teach_stored`, those whose milestone position is off target: the tracker
    /// carried them onto something else while teaching, so the route stores a wrong
    /// correspondence (by the surface they were taught on).
    pub teach_mistracked: SurfaceCounts,
    /// Of `teach_stored`, those taught on the sky: no 3D point to check them against.
    pub teach_unchecked: usize,
    /// Of `teach_stored`, those whose tracking window spanned a depth edge where they
    /// were taught (`Census::spans_depth_edge`): the corner a tracker follows there is
    /// no point of either surface, so they drift off their point with the parallax even
    /// when tracked correctly.
    pub teach_stored_on_edge: SurfaceCounts,
    /// Of `teach_mistracked`, those on a depth edge where taught: the rest were carried
    /// off a point of one surface (a look-alike, an edge slid along).
    pub teach_mistracked_on_edge: SurfaceCounts,
    /// Every feature the tracker lost while teaching, before its segment's milestone (by
    /// the surface it was selected on).
    pub teach_dropped: SurfaceCounts,
    /// Of `teach_dropped`, those already off target where they were last tracked: the
    /// tracker had slid onto something else before it let them go.
    pub teach_dropped_off_target: SurfaceCounts,
    /// Of `teach_dropped`, those selected on the sky (not checked).
    pub teach_dropped_unchecked: usize,
    /// `teach_dropped` by the tracker's reason (`large_residue`, `out_of_image`, …).
    pub teach_dropped_by_reason: BTreeMap<&'static str, usize>,
    /// Every stored feature found again where a replay segment starts (or resumes).
    pub replay_found: SurfaceCounts,
    /// Of `replay_found`, those found off target (see the module docs), by the surface
    /// where they were found.
    pub replay_off_target: SurfaceCounts,
    /// Of `replay_found`, those taught on the sky: no 3D point to check them against.
    pub replay_unchecked: SurfaceCounts,
    /// Of `replay_off_target`, those taught on a depth edge.
    pub replay_off_target_on_edge: SurfaceCounts,
}

impl FeatureCensus {
    /// Found features whose place could be checked (taught on a surface, not the sky).
    pub fn replay_checked(&self) -> usize {
        self.replay_found.total() - self.replay_unchecked.total()
    }

    /// Stored features whose milestone position could be checked (not taught on the
    /// sky).
    pub fn teach_checked(&self) -> usize {
        self.teach_stored.total() - self.teach_unchecked
    }

    /// "12 of 3456 (0 %), 5 of them taught on a depth edge": the off-target count among
    /// the checked features found at replay segment starts.
    pub fn off_target_text(&self) -> String {
        with_edges(
            count_of_text(self.replay_off_target.total(), self.replay_checked()),
            self.replay_off_target_on_edge.total(),
            "taught on a depth edge",
        )
    }

    /// "12 of 3456 (0 %), 5 of them on a depth edge": the stored features mistracked
    /// while teaching, among the checked ones.
    pub fn mistracked_text(&self) -> String {
        with_edges(
            count_of_text(self.teach_mistracked.total(), self.teach_checked()),
            self.teach_mistracked_on_edge.total(),
            "on a depth edge",
        )
    }

    /// "3012 of 3750 (80 %): large_residue 61 % · out_of_image 30 % · …; 410 of the 2900
    /// checked (14 %) already off target": the selected features teaching lost, why, and
    /// how many of them the tracker had carried off their point first.
    pub fn dropped_text(&self) -> String {
        let dropped = self.teach_dropped.total();
        if dropped == 0 {
            return "none".into();
        }
        let mut reasons: Vec<(&&str, &usize)> = self.teach_dropped_by_reason.iter().collect();
        reasons.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        let reasons = reasons
            .iter()
            .map(|(r, n)| format!("{r} {:.0} %", 100.0 * **n as f64 / dropped as f64))
            .collect::<Vec<_>>()
            .join(" · ");
        let checked = dropped - self.teach_dropped_unchecked;
        let off = self.teach_dropped_off_target.total();
        let mut text = format!(
            "{}: {reasons}",
            count_of_text(dropped, self.teach_selected.total())
        );
        if checked > 0 {
            text.push_str(&format!(
                "; {off} of the {checked} checked ({:.0} %) already off target",
                100.0 * off as f64 / checked as f64
            ));
        }
        text
    }
}

/// "share % of `whole`", or "—" when `whole` is 0 (the across-seeds and sweep tables).
pub fn share_of_text(part: usize, whole: usize) -> String {
    if whole == 0 {
        return "—".into();
    }
    format!("{:.0} % of {whole}", 100.0 * part as f64 / whole as f64)
}

/// "13 % of 141, 61 % of them on a depth edge": `part` of `whole`, and the share of
/// `part` whose window spanned a depth edge where taught (when any did).
pub(crate) fn share_with_edges(part: usize, whole: usize, on_edge: usize) -> String {
    let share = share_of_text(part, whole);
    if on_edge == 0 || part == 0 {
        share
    } else {
        format!(
            "{share}, {:.0} % of them on a depth edge",
            100.0 * on_edge as f64 / part as f64
        )
    }
}

/// `count` followed by how many of them were on a depth edge, when any were.
fn with_edges(count: String, on_edge: usize, what: &str) -> String {
    if on_edge == 0 {
        count
    } else {
        format!("{count}, {on_edge} of them {what}")
    }
}

/// "`part` of `whole` (share %)", or "—" when `whole` is 0.
fn count_of_text(part: usize, whole: usize) -> String {
    if whole == 0 {
        return "—".into();
    }
    format!(
        "{part} of {whole} ({:.0} %)",
        100.0 * part as f64 / whole as f64
    )
}

/// Collects the census while a trial runs.
pub struct CensusTally {
    census: Census,
    census_counts: FeatureCensus,
    /// The robot's pose at every teach frame, and the frame's time in seconds.
    teach_frames: Vec<(RigidPose, f64)>,
    /// The pose and time of the open teaching segment's first frame.
    segment_start: Option<(RigidPose, f64)>,
    /// Per segment, per stored feature: where it was taught.
    stored_points: Vec<Vec<TaughtPoint>>,
    /// Half the side of the tracker's window, pixels (the depth-edge test's window).
    window_half_px: i32,
}

/// Where a stored feature was taught.
#[derive(Clone, Copy)]
struct TaughtPoint {
    /// Its 3D point, followed as its surface moves (a leaf in the wind); None: sky.
    anchor: Option<Anchor>,
    /// Its window spanned a depth edge there.
    on_edge: bool,
}

impl CensusTally {
    /// A census of the features of a tracker whose window is `window_px` pixels wide.
    pub fn new(census: Census, window_px: usize) -> Self {
        Self {
            census,
            census_counts: FeatureCensus::default(),
            teach_frames: Vec::new(),
            segment_start: None,
            stored_points: Vec::new(),
            window_half_px: (window_px / 2) as i32,
        }
    }

    /// A teach frame: the robot stood at `pose` at `time_s`.
    pub fn teach_frame(&mut self, pose: &RigidPose, time_s: f64, step: &TeachStep) {
        // The features dropped in this frame belong to the segment opened before it
        // (a milestone frame closes that one before it opens the next).
        if let (Some(start), Some(&previous)) = (self.segment_start, self.teach_frames.last()) {
            for d in &step.dropped {
                self.dropped(start, previous, d);
            }
        }
        self.teach_frames.push((*pose, time_s));
        // A segment starts on the first frame and on every frame that closed one: its
        // candidates are then the features just selected.
        if step.frame_index == 0 || step.closed.is_some() {
            self.segment_start = Some((*pose, time_s));
            for &p in &step.points {
                let hit = self.census.look(pose, time_s, p);
                self.census_counts.teach_selected.add(hit.surface);
            }
        }
    }

    /// A feature lost while teaching: what it was selected on, why it was lost, and
    /// whether it was still on its point where it was last tracked (the previous frame).
    /// `start` and `previous`: the pose and time of the segment's first frame and of the
    /// frame before this one.
    fn dropped(
        &mut self,
        (start, start_time_s): (RigidPose, f64),
        (previous, previous_time_s): (RigidPose, f64),
        d: &DroppedFeature,
    ) {
        let hit = self.census.look(&start, start_time_s, d.first);
        let counts = &mut self.census_counts;
        counts.teach_dropped.add(hit.surface);
        *counts
            .teach_dropped_by_reason
            .entry(d.reason.as_str())
            .or_default() += 1;
        let point = hit.anchor(start_time_s).map(|a| a.at(previous_time_s));
        match found_place(&self.census, &previous, point, d.last) {
            FoundPlace::OnTarget => {}
            FoundPlace::OffTarget => counts.teach_dropped_off_target.add(hit.surface),
            FoundPlace::Unchecked => counts.teach_dropped_unchecked += 1,
        }
    }

    /// The route as taught: classifies its stored features in their first images, and
    /// checks each one's milestone position against where its taught point then
    /// projects (the tracker may have carried it onto a look-alike while teaching).
    pub fn taught(&mut self, route: &Route) {
        self.stored_points = route
            .segments
            .iter()
            .map(|seg| {
                let pose = self.teach_frames.get(seg.first_frame as usize).map(|f| f.0);
                let milestone_pose = self.teach_frames.get(seg.milestone_frame as usize);
                seg.features
                    .iter()
                    .map(|f| {
                        let hit =
                            pose.map(|pose| self.census.look(&pose, seg.first_time_s, f.first));
                        let surface = hit.map_or(Surface::Sky, |h| h.surface);
                        let on_edge = pose.is_some_and(|pose| {
                            let half = self.window_half_px;
                            self.census
                                .spans_depth_edge(&pose, seg.first_time_s, f.first, half)
                        });
                        let counts = &mut self.census_counts;
                        counts.teach_stored.add(surface);
                        if on_edge {
                            counts.teach_stored_on_edge.add(surface);
                        }
                        let anchor = hit.and_then(|h| h.anchor(seg.first_time_s));
                        match (anchor, milestone_pose) {
                            (Some(a), Some((at, _))) => {
                                let point = Some(a.at(seg.milestone_time_s));
                                let place = found_place(&self.census, at, point, f.milestone);
                                if place == FoundPlace::OffTarget {
                                    counts.teach_mistracked.add(surface);
                                    if on_edge {
                                        counts.teach_mistracked_on_edge.add(surface);
                                    }
                                }
                            }
                            _ => counts.teach_unchecked += 1,
                        }
                        TaughtPoint { anchor, on_edge }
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
            self.found(pose, time_s, (decision.segment, f.index), f.current);
        }
    }

    /// Stored feature `index` of `segment` found at `at` by the robot at `pose` at
    /// `time_s` (a replay segment start).
    fn found(
        &mut self,
        pose: &RigidPose,
        time_s: f64,
        (segment, index): (usize, usize),
        at: Point,
    ) {
        let hit = self.census.look(pose, time_s, at);
        self.census_counts.replay_found.add(hit.surface);
        let taught = self
            .stored_points
            .get(segment)
            .and_then(|s| s.get(index))
            .copied();
        let point = taught.and_then(|t| t.anchor).map(|a| a.at(time_s));
        let counts = &mut self.census_counts;
        match found_place(&self.census, pose, point, at) {
            FoundPlace::OnTarget => {}
            FoundPlace::OffTarget => {
                counts.replay_off_target.add(hit.surface);
                if taught.is_some_and(|t| t.on_edge) {
                    counts.replay_off_target_on_edge.add(hit.surface);
                }
            }
            FoundPlace::Unchecked => counts.replay_unchecked.add(hit.surface),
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
        ("dropped while teaching", &c.teach_dropped),
        (
            "… of them already off target when dropped",
            &c.teach_dropped_off_target,
        ),
        ("stored in the route", &c.teach_stored),
        (
            "… of them on a depth edge where taught",
            &c.teach_stored_on_edge,
        ),
        (
            "… of them off their point at the milestone (mistracked while teaching)",
            &c.teach_mistracked,
        ),
        ("… … of those on a depth edge", &c.teach_mistracked_on_edge),
        ("found at replay segment starts", &c.replay_found),
        ("… of them off target", &c.replay_off_target),
        (
            "… … of those taught on a depth edge",
            &c.replay_off_target_on_edge,
        ),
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
mod tests;
