//! The Rerun recording of a trial (feature `rerun`), read back with Rerun's own decoder:
//! the tiny trial (1.5 m in the test room) recorded to an `.rrd` file must be complete
//! (header, footer, manifest), hold every entity the recording promises (ARCHITECTURE.md
//! "Outputs": robot pose and paths in 3D, the camera images as 320×240 gray JPEG with the
//! features coloured by their vote, beside them the milestone image ahead, vote counts,
//! MSE with the milestones, eq. (1)'s y per feature and segment over time) with the right
//! archetypes, one row per frame, on the simulation's timelines only (no wall-clock
//! `log_time`), and its values must be the trial's own: per replay frame the votes
//! N_L/N_R, the MSE, the segment, each feature's vote class and y. The default blueprint
//! is in the file with every view. The Rerun CLI (`rerun rrd verify`, `rerun rrd stats`)
//! accepts the file and lists its entities, timelines and blueprint; without the CLI that
//! test is skipped, except under `QUALNAV_REQUIRE_RERUN_CLI=1` (CI). A missing directory
//! is refused before anything is written. Needs an off-screen wgpu adapter
//! (llvmpipe/lavapipe where there is no GPU).

mod rrd;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use qualnav::control::Vote;
use qualnav_experiments::recording::blueprint::VIEW_NAMES;
use qualnav_experiments::recording::{
    Phase, RERUN_VERSION, Recorder, RecordingOptions, check_complete,
};
use qualnav_experiments::{TrialResult, TrialSpec, run_trial_observed};
use rrd::cli::{rerun_cli, run_cli, stats_section};
use rrd::read_back;

/// (class, name, origin) of each view the default blueprint must have.
fn blueprint_views() -> BTreeSet<(String, String, String)> {
    let origins = [
        ("3D", "/world"),
        ("2D", "/replay/milestone_view"),
        ("2D", "/replay/camera"),
        ("TimeSeries", "/replay/votes"),
        ("TimeSeries", "/"),
        ("TimeSeries", "/replay/y"),
        ("TimeSeries", "/"),
        ("TextLog", "/"),
        ("TextDocument", "/summary"),
        ("2D", "/teach/camera"),
        ("TimeSeries", "/"),
        ("TimeSeries", "/"),
    ];
    VIEW_NAMES
        .iter()
        .zip(origins)
        .map(|(name, (class, origin))| (class.to_string(), name.to_string(), origin.to_string()))
        .collect()
}

fn timeline_set(phase: Phase) -> BTreeSet<String> {
    let (frame, time) = phase.timelines();
    BTreeSet::from([frame.to_string(), time.to_string()])
}

/// The tiny trial, recorded once for the tests of this file.
struct Recorded {
    path: PathBuf,
    result: TrialResult,
}

fn recorded() -> &'static Recorded {
    static RECORDED: OnceLock<Recorded> = OnceLock::new();
    RECORDED.get_or_init(|| {
        let spec =
            TrialSpec::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml"))
                .unwrap();
        // Kept after the tests (under the target directory) to look at with `rerun`.
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("recording-tiny");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("tiny.rrd");
        let mut recorder = Recorder::new(
            &spec.name,
            &RecordingOptions {
                file: Some(path.clone()),
                ..RecordingOptions::default()
            },
        )
        .unwrap();
        // While the trial runs only a hidden temporary file exists.
        assert!(!path.exists());
        let result = run_trial_observed(&spec, false, &mut |_| {}, &mut recorder).unwrap();
        let written = recorder.finish(&result).unwrap();
        assert_eq!(written.as_deref(), Some(path.as_path()));
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, ["tiny.rrd"], "temporary files left");
        Recorded { path, result }
    })
}

#[test]
fn a_recorded_trial_reads_back_with_every_entity_and_the_trials_own_values() {
    let Recorded { path, result } = recorded();
    check_complete(path).unwrap();
    let bytes = std::fs::metadata(path).unwrap().len();
    println!(
        "{} teach + {} replay frames: {bytes} bytes",
        result.teach.frames, result.replay.frames
    );

    let back = read_back(path);
    assert_eq!(back.recordings.len(), 1, "one recording in the file");
    assert_eq!(back.blueprints.len(), 1, "and its blueprint");
    assert!(back.manifests >= 1, "the footer's manifest");
    let entities = &back.entities;
    for (name, e) in entities {
        println!(
            "{name}: {} rows ({} temporal), {:?}, {:?}",
            e.rows, e.temporal_rows, e.archetypes, e.timelines
        );
    }
    let entity = |name: &str| {
        entities
            .get(name)
            .unwrap_or_else(|| panic!("{name} not recorded; have {:?}", entities.keys()))
    };
    let teach_frames = result.teach.frames as usize;
    let replay_frames = result.replay.frames as usize;
    assert!(teach_frames > 20 && replay_frames > 20);
    // Every frame (image_every = 1): pose, image, features, scalars — each on its phase's
    // timelines and no other.
    for (name, archetype, phase, rows) in [
        (
            "world/teach/robot",
            "Transform3D",
            Phase::Teach,
            teach_frames,
        ),
        (
            "world/replay/robot",
            "Transform3D",
            Phase::Replay,
            replay_frames,
        ),
        (
            "teach/camera/image",
            "EncodedImage",
            Phase::Teach,
            teach_frames,
        ),
        (
            "replay/camera/image",
            "EncodedImage",
            Phase::Replay,
            replay_frames,
        ),
        (
            "teach/camera/features",
            "Points2D",
            Phase::Teach,
            teach_frames,
        ),
        (
            "replay/camera/features",
            "Points2D",
            Phase::Replay,
            replay_frames,
        ),
        (
            "replay/camera/to_milestone",
            "LineStrips2D",
            Phase::Replay,
            replay_frames,
        ),
        ("teach/segment", "Scalars", Phase::Teach, teach_frames),
        (
            "teach/features/tracked",
            "Scalars",
            Phase::Teach,
            teach_frames,
        ),
        (
            "replay/votes/n_left",
            "Scalars",
            Phase::Replay,
            replay_frames,
        ),
        (
            "replay/votes/n_right",
            "Scalars",
            Phase::Replay,
            replay_frames,
        ),
        (
            "replay/features/tracked",
            "Scalars",
            Phase::Replay,
            replay_frames,
        ),
        (
            "replay/features/stored",
            "Scalars",
            Phase::Replay,
            replay_frames,
        ),
        ("replay/segment", "Scalars", Phase::Replay, replay_frames),
        (
            "replay/command/turn_rate_dps",
            "Scalars",
            Phase::Replay,
            replay_frames,
        ),
        ("replay/error_m", "Scalars", Phase::Replay, replay_frames),
    ] {
        let e = entity(name);
        assert!(e.archetypes.contains(archetype), "{name}: {e:?}");
        assert_eq!(e.temporal_rows, rows, "{name}");
        assert_eq!(e.timelines, timeline_set(phase), "{name}: timelines");
    }
    assert!(
        !entities
            .values()
            .any(|e| e.timelines.contains("log_time") || e.timelines.contains("log_tick")),
        "a wall-clock timeline was recorded"
    );

    // The values are the trial's: per replay frame N_L, N_R, the segment, the MSE (only
    // where features were tracked) and each tracked feature's vote as its class.
    let class_of = |v: Vote| match v {
        Vote::None => 0u16,
        Vote::Left => 1,
        Vote::Right => 2,
    };
    let with_mse = result
        .decisions
        .iter()
        .filter(|d| d.mse_px2.is_some())
        .count();
    assert!(with_mse > 20);
    assert_eq!(entity("replay/mse_px2").temporal_rows, with_mse);
    let mut votes_seen = BTreeSet::new();
    for d in &result.decisions {
        let f = d.frame as i64;
        let at = |name: &str| -> f64 {
            let v = entity(name)
                .scalars
                .get(&f)
                .unwrap_or_else(|| panic!("{name}: no value at replay frame {f}"));
            assert_eq!(v.len(), 1, "{name} at {f}");
            v[0]
        };
        assert_eq!(at("replay/votes/n_left"), d.n_left as f64, "frame {f}");
        assert_eq!(at("replay/votes/n_right"), d.n_right as f64, "frame {f}");
        assert_eq!(at("replay/segment"), d.segment as f64, "frame {f}");
        assert_eq!(at("replay/features/tracked"), d.tracked as f64, "frame {f}");
        match d.mse_px2 {
            Some(m) => assert_eq!(at("replay/mse_px2"), f64::from(m), "frame {f}"),
            None => assert!(!entity("replay/mse_px2").scalars.contains_key(&f)),
        }
        let classes = &entity("replay/camera/features").class_ids[&f];
        let expected: Vec<u16> = d.features.iter().map(|x| class_of(x.vote)).collect();
        // The tracked features first, in order; then any lost since the last frame.
        assert_eq!(&classes[..expected.len()], &expected[..], "frame {f}");
        assert!(
            classes[expected.len()..].iter().all(|&c| c == 3),
            "frame {f}"
        );
        votes_seen.extend(expected);
    }
    // A real replay corrects its heading: both turn votes occur, as do abstentions.
    assert_eq!(votes_seen, BTreeSet::from([0, 1, 2]), "vote classes seen");
    assert!(
        entity("replay").archetypes.contains("AnnotationContext"),
        "no legend for the vote classes"
    );
    // Milestone-image positions at every segment start (each segment driven once here).
    assert_eq!(
        entity("replay/camera/milestone").temporal_rows,
        result.replay.segments,
        "one milestone overlay per segment"
    );
    // Beside each replay frame, the milestone image it heads for (a teaching frame, as
    // JPEG) and where the teacher took it, at every segment start; the segment's stored
    // features in it, classed by the vote of the same feature now (or "not tracked").
    for name in ["replay/milestone_view/image", "world/milestone/robot"] {
        let e = entity(name);
        assert_eq!(e.temporal_rows, result.replay.segments, "{name}");
        assert_eq!(
            e.timelines,
            timeline_set(Phase::Replay),
            "{name}: timelines"
        );
    }
    let in_milestone = entity("replay/milestone_view/features");
    assert_eq!(in_milestone.temporal_rows, replay_frames);
    for d in &result.decisions {
        let classes = &in_milestone.class_ids[&(d.frame as i64)];
        assert_eq!(classes.len(), d.stored, "frame {}", d.frame);
        for (i, c) in classes.iter().enumerate() {
            let expected = d
                .features
                .iter()
                .find(|f| usize::from(f.index) == i)
                .map_or(5, |f| class_of(f.vote));
            assert_eq!(*c, expected, "frame {} feature {i}", d.frame);
        }
    }
    // Eq. (1)'s y per feature (Fig. 8), one series per stored feature, with its bounds.
    let mut y_values = 0;
    for d in &result.decisions {
        let f = d.frame as i64;
        for x in &d.features {
            let y = &entity(&format!("replay/y/{}", x.index)).scalars[&f];
            assert_eq!(y, &[f64::from(x.normalized)], "frame {f}");
            y_values += 1;
        }
        assert_eq!(entity("replay/y/bounds").scalars[&f], [0.0, 1.0]);
    }
    assert!(y_values > 10 * replay_frames, "{y_values} values of y");
    // The milestones on the MSE (Fig. 5): at the frame of the MSE minimum, its value.
    let milestones = entity("replay/milestones");
    let marked: Vec<(i64, f64)> = result
        .decisions
        .iter()
        .filter_map(|d| d.milestone_frame)
        .filter_map(|m| {
            let at = result.decisions.iter().find(|d| d.frame == m)?;
            Some((m as i64, f64::from(at.mse_px2?)))
        })
        .collect();
    assert!(marked.len() >= result.replay.segments_reached.saturating_sub(1));
    assert_eq!(milestones.temporal_rows, marked.len());
    for (frame, mse) in marked {
        assert_eq!(milestones.scalars[&frame], [mse], "milestone at {frame}");
    }
    assert!(milestones.archetypes.contains("SeriesPoints"));
    // Every camera image is a 320×240 gray JPEG (the webcam preset, the paper's size).
    for name in [
        "teach/camera/image",
        "replay/camera/image",
        "replay/milestone_view/image",
    ] {
        let e = entity(name);
        assert_eq!(
            e.media_types,
            BTreeSet::from(["image/jpeg".to_string()]),
            "{name}"
        );
        assert_eq!(e.blobs.len(), e.temporal_rows, "{name}");
        for (frame, jpeg) in &e.blobs {
            let size = image::ImageReader::new(std::io::Cursor::new(jpeg))
                .with_guessed_format()
                .unwrap()
                .into_dimensions()
                .unwrap();
            assert_eq!(size, (320, 240), "{name} at {frame}");
        }
        let (_, first) = e.blobs.first_key_value().unwrap();
        let decoded = image::load_from_memory(first).unwrap();
        assert_eq!(decoded.color(), image::ColorType::L8, "{name}: gray");
    }
    // The default blueprint: each view of the layout, on the replay's frame timeline.
    let views: BTreeSet<(String, String, String)> = back
        .views
        .iter()
        .map(|v| (v.class.clone(), v.name.clone(), v.origin.clone()))
        .collect();
    let expected = blueprint_views();
    assert_eq!(views, expected);
    assert_eq!(back.default_blueprints, 1, "the blueprint is the default");
    for name in ["viewport", "time_panel"] {
        assert!(
            back.blueprint_entities.contains(name),
            "{name}: {:?}",
            back.blueprint_entities
        );
    }
    // Milestones reached and state changes as events.
    assert!(entity("replay/events").archetypes.contains("TextLog"));
    assert!(entity("replay/events").temporal_rows > result.replay.segments_reached);
    // Static: scene, waypoints, robot shapes, the taught path, the summary.
    for (name, archetype) in [
        ("world", "ViewCoordinates"),
        ("world/scene/ground", "Boxes3D"),
        ("world/waypoints", "Points3D"),
        ("world/teach/robot/body", "Boxes3D"),
        ("world/replay/robot/heading", "Arrows3D"),
        ("world/taught_path", "LineStrips3D"),
        ("summary", "TextDocument"),
    ] {
        let e = entity(name);
        assert!(e.archetypes.contains(archetype), "{name}: {e:?}");
        assert!(e.rows > 0 && e.temporal_rows == 0, "{name} is not static");
    }
    // The teaching path grows at each segment closed; the replayed one at each milestone
    // and ends where the robot came to rest (after the last frame).
    assert!(entity("world/teach/path").temporal_rows >= result.teach.segments - 1);
    let replay_path = entity("world/replay/path");
    assert!(replay_path.temporal_rows > result.replay.segments_reached);
    let (_, replay_time) = Phase::Replay.timelines();
    let rest_s = replay_path.max_time[replay_time] as f64 * 1e-9;
    assert!(
        (rest_s - result.replay.sim_time_s).abs() < 0.01,
        "{rest_s} vs {}",
        result.replay.sim_time_s
    );
    // Simulated time, not wall time: the robot's last pose is at the last frame's time.
    let last_frame_s = result.decisions.last().unwrap().time_s;
    let robot_s = entity("world/replay/robot").max_time[replay_time] as f64 * 1e-9;
    assert!(
        (robot_s - last_frame_s).abs() < 1e-6,
        "{robot_s} vs {last_frame_s}"
    );
}

#[test]
fn the_rerun_cli_verifies_the_recording_and_lists_its_entities_timelines_and_blueprint() {
    let Some(cli) = rerun_cli() else {
        return;
    };
    let version = run_cli(&cli, &["--version".as_ref()]);
    assert!(
        version.starts_with(&format!("rerun-cli {RERUN_VERSION} ")),
        "the viewer must match the SDK: {version}"
    );
    let Recorded { path, .. } = recorded();
    let verified = run_cli(&cli, &["rrd".as_ref(), "verify".as_ref(), path.as_os_str()]);
    assert!(
        verified.contains("1 file verified without error"),
        "{verified}"
    );

    let stats = run_cli(&cli, &["rrd".as_ref(), "stats".as_ref(), path.as_os_str()]);
    let entities: BTreeSet<&str> = stats_section(&stats, "Num chunks per entity")
        .iter()
        .filter_map(|l| l.split(':').next())
        .collect();
    for e in [
        "/world/taught_path",
        "/world/replay/robot",
        "/world/milestone/robot",
        "/teach/camera/image",
        "/replay/camera/image",
        "/replay/camera/features",
        "/replay/camera/to_milestone",
        "/replay/milestone_view/image",
        "/replay/milestone_view/features",
        "/replay/votes/n_left",
        "/replay/votes/n_right",
        "/replay/mse_px2",
        "/replay/milestones",
        "/replay/y/0",
        "/replay/error_m",
        // The blueprint's store.
        "/viewport",
        "/time_panel",
    ] {
        assert!(entities.contains(e), "stats lack {e}: {entities:?}");
    }
    // The simulation's timelines, and the blueprint's own: the SDK writes the blueprint
    // with `log_time`, so that may occur, but only on the blueprint's chunks.
    let timelines: BTreeMap<&str, usize> = stats_section(&stats, "Num chunks per index")
        .iter()
        .filter_map(|l| l.split_once(": "))
        .map(|(name, n)| (name, n.trim().parse().unwrap()))
        .collect();
    let names: BTreeSet<&str> = timelines
        .keys()
        .copied()
        .filter(|t| *t != "log_time")
        .collect();
    assert_eq!(
        names,
        BTreeSet::from([
            "blueprint",
            "replay_frame",
            "replay_time",
            "teach_frame",
            "teach_time"
        ]),
        "{stats}"
    );
    if let Some(wall) = timelines.get("log_time") {
        assert!(
            *wall <= timelines["blueprint"],
            "log_time in the recording: {stats}"
        );
    }
    let components = stats_section(&stats, "Num chunks per component").join("\n");
    for c in [
        "EncodedImage:blob",
        "EncodedImage:media_type",
        "ViewBlueprint:class_identifier",
        "ViewportBlueprint:root_container",
        "TimePanelBlueprint:timeline",
    ] {
        assert!(components.contains(c), "stats lack {c}: {components}");
    }
    assert!(
        stats.contains("num_manifests = 2 (one per recording)"),
        "the recording and its blueprint: {stats}"
    );
}

#[test]
fn a_missing_directory_is_refused_before_anything_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no-such-dir/run.rrd");
    let err = Recorder::new(
        "t",
        &RecordingOptions {
            file: Some(path.clone()),
            ..RecordingOptions::default()
        },
    )
    .err()
    .expect("a recording into a missing directory");
    let msg = err.to_string();
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(msg.contains("does not exist"), "{msg}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // A directory given where a file is expected.
    let err = Recorder::new(
        "t",
        &RecordingOptions {
            file: Some(dir.path().to_path_buf()),
            ..RecordingOptions::default()
        },
    )
    .err()
    .expect("a directory as the recording's file");
    assert!(err.to_string().contains("directory"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn an_unfinished_recording_leaves_nothing_and_a_truncated_one_is_not_complete() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("r.rrd");
    let recorder = Recorder::new(
        "empty",
        &RecordingOptions {
            file: Some(path.clone()),
            ..RecordingOptions::default()
        },
    )
    .unwrap();
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "the temporary"
    );
    // Dropped unfinished (a trial that failed): nothing is left behind.
    drop(recorder);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);

    // A finished recording passes the footer check; cut short, it fails.
    let rec = rerun::RecordingStreamBuilder::new("t").save(&path).unwrap();
    rec.log("x", &rerun::Scalars::single(1.0)).unwrap();
    rec.flush_blocking().unwrap();
    drop(rec);
    check_complete(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 7]).unwrap();
    let err = check_complete(&path).unwrap_err();
    assert!(err.contains("footer"), "{err}");
    std::fs::write(&path, b"not a recording at all, just text").unwrap();
    assert!(check_complete(&path).is_err());
}
