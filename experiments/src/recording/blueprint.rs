//! The default blueprint sent with every recording: the layout `rerun FILE.rrd` opens on.
//!
//! It is built for the replay (§IV-B), on the `replay_frame` timeline:
//!
//! - left, on top: the 3D world (`world`): scene, taught path, replayed path, the
//!   replaying robot and, in the teach colour, the teacher at the milestone ahead;
//! - left, below, side by side: the milestone image the replay is heading for (the
//!   segment's last teaching frame, §IV-A) and the replay camera, the features in both
//!   coloured by their vote (§II-D), in the replay camera with lines to their milestone
//!   positions;
//! - right: N_L and N_R (§II-D), the MSE against the milestone with each milestone marked
//!   at its minimum (Fig. 5), eq. (1)'s y per feature (Fig. 8) and the error to the taught
//!   path; below them tabs for the events, the summary, and the teaching phase (its
//!   camera and scalars, on `teach_frame`).
//!
//! The views name their entities explicitly, so one added to the recording later shows
//! in none of them until a view asks for it.

use rerun::RecordingStream;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use super::Phase;

/// The names of the default blueprint's views, in layout order (for tests).
pub const VIEW_NAMES: [&str; 12] = [
    "world: taught (blue) and replayed (red) paths",
    "teach: milestone image ahead",
    "replay camera",
    "N_L, N_R (§II-D)",
    "MSE to the milestone, px² (Fig. 5)",
    "y of eq. (1) per feature (Fig. 8)",
    "error to the taught path, m",
    "events",
    "summary",
    "teaching camera (teach_frame)",
    "teaching: segment, features (teach_frame)",
    "replay: features, segment, command",
];

/// The layout described in the module docs.
pub fn default_blueprint() -> Blueprint {
    let [
        world,
        milestone,
        camera,
        votes,
        mse,
        y,
        error,
        events,
        summary,
        teach_cam,
        teach,
        rest,
    ] = VIEW_NAMES;
    let images = Horizontal::new([
        Spatial2DView::new(milestone)
            .with_origin("/replay/milestone_view")
            .into(),
        Spatial2DView::new(camera)
            .with_origin("/replay/camera")
            .into(),
    ]);
    let left = Vertical::new([
        Spatial3DView::new(world).with_origin("/world").into(),
        images.into(),
    ])
    .with_row_shares([1.0, 1.0]);
    let tabs: ContainerLike = Tabs::new([
        TextLogView::new(events)
            .with_contents(["/replay/events", "/teach/events"])
            .into(),
        TextDocumentView::new(summary)
            .with_origin("/summary")
            .into(),
        Spatial2DView::new(teach_cam)
            .with_origin("/teach/camera")
            .into(),
        TimeSeriesView::new(teach)
            .with_contents(["/teach/segment", "/teach/features/**"])
            .into(),
        TimeSeriesView::new(rest)
            .with_contents([
                "/replay/features/**",
                "/replay/segment",
                "/replay/command/**",
            ])
            .into(),
    ])
    .into();
    let right = Vertical::new([
        TimeSeriesView::new(votes)
            .with_origin("/replay/votes")
            .into(),
        TimeSeriesView::new(mse)
            .with_contents(["/replay/mse_px2", "/replay/milestones"])
            .into(),
        TimeSeriesView::new(y).with_origin("/replay/y").into(),
        TimeSeriesView::new(error)
            .with_contents(["/replay/error_m"])
            .into(),
        tabs,
    ]);
    let (replay_frame, _) = Phase::Replay.timelines();
    Blueprint::new(Horizontal::new([left.into(), right.into()]).with_column_shares([3.0, 2.0]))
        .with_time_panel(TimePanel::new().with_timeline(replay_frame))
}

/// Sends the default blueprint to the recording (into its file, or to the viewer),
/// active and the recording's default.
pub fn send(rec: &RecordingStream) -> rerun::RecordingStreamResult<()> {
    default_blueprint().send(rec, BlueprintActivation::default())
}
