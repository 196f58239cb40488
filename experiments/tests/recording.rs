//! The Rerun recording of a trial (feature `rerun`), read back with Rerun's own decoder:
//! the tiny trial (1.5 m in the test room) recorded to an `.rrd` file must be complete
//! (header, footer, manifest), hold every entity the recording promises (ARCHITECTURE.md
//! "Outputs": robot pose and paths in 3D, the camera image with the features coloured by
//! their vote, vote counts, MSE and segment over time) with the right archetypes, one row
//! per frame, on the simulation's timelines only (no wall-clock `log_time`), and its
//! values must be the trial's own: per replay frame the votes N_L/N_R, the MSE, the
//! segment and each feature's vote class. A missing directory is refused before anything
//! is written. Needs an off-screen wgpu adapter (llvmpipe/lavapipe where there is no GPU).

use std::collections::{BTreeMap, BTreeSet};
use std::io::BufReader;
use std::path::Path;

use qualnav::control::Vote;
use qualnav_experiments::recording::{Phase, Recorder, RecordingOptions, check_complete};
use qualnav_experiments::{TrialSpec, run_trial_observed};
use re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

/// What the file holds for one entity path (without the leading `/`).
#[derive(Default, Debug)]
struct Entity {
    rows: usize,
    temporal_rows: usize,
    archetypes: BTreeSet<String>,
    components: BTreeSet<String>,
    timelines: BTreeSet<String>,
    /// Largest value per timeline (frames: index; times: nanoseconds).
    max_time: BTreeMap<String, i64>,
    /// `Scalars:scalars` per replay (or teach) frame.
    scalars: BTreeMap<i64, Vec<f64>>,
    /// `Points2D:class_ids` per frame.
    class_ids: BTreeMap<i64, Vec<u16>>,
}

struct ReadBack {
    entities: BTreeMap<String, Entity>,
    store_infos: usize,
    manifests: usize,
}

fn read_back(path: &Path) -> ReadBack {
    let file = std::fs::File::open(path).unwrap();
    let mut decoder = DecoderApp::decode_eager(BufReader::new(file)).expect("an RRD stream");
    let mut entities: BTreeMap<String, Entity> = BTreeMap::new();
    let mut store_infos = 0;
    let scalars = rerun::Scalars::descriptor_scalars().component;
    let class_ids = rerun::Points2D::descriptor_class_ids().component;
    for msg in decoder.by_ref() {
        match msg.expect("every message decodes") {
            LogMsg::SetStoreInfo(_) => store_infos += 1,
            LogMsg::ArrowMsg(_, arrow) => {
                let chunk = Chunk::from_arrow_msg(&arrow).expect("a chunk");
                let name = chunk
                    .entity_path()
                    .to_string()
                    .trim_start_matches('/')
                    .to_string();
                let e = entities.entry(name).or_default();
                e.rows += chunk.num_rows();
                if !chunk.is_static() {
                    e.temporal_rows += chunk.num_rows();
                }
                for d in chunk.component_descriptors() {
                    if let Some(a) = &d.archetype {
                        e.archetypes.insert(a.short_name().to_string());
                    }
                    e.components.insert(d.component.to_string());
                }
                // The frame of each row: on whichever phase's frame timeline it is.
                let mut frames: Option<Vec<i64>> = None;
                for (timeline, column) in chunk.timelines() {
                    e.timelines.insert(timeline.to_string());
                    let max = column.times_raw().iter().copied().max().unwrap_or(0);
                    let m = e.max_time.entry(timeline.to_string()).or_insert(max);
                    *m = (*m).max(max);
                    if timeline.as_str().ends_with("_frame") {
                        frames = Some(column.times_raw().to_vec());
                    }
                }
                if let Some(frames) = frames {
                    for (frame, v) in frames.iter().zip(chunk.iter_slices::<f64>(scalars)) {
                        e.scalars.insert(*frame, v.to_vec());
                    }
                    for (frame, v) in frames.iter().zip(chunk.iter_slices::<u16>(class_ids)) {
                        e.class_ids.insert(*frame, v.to_vec());
                    }
                }
            }
            LogMsg::BlueprintActivationCommand(_) => {}
        }
    }
    let manifests = decoder
        .rrd_manifests()
        .expect("footer manifests decode")
        .len();
    ReadBack {
        entities,
        store_infos,
        manifests,
    }
}

fn timeline_set(phase: Phase) -> BTreeSet<String> {
    let (frame, time) = phase.timelines();
    BTreeSet::from([frame.to_string(), time.to_string()])
}

#[test]
fn a_recorded_trial_reads_back_with_every_entity_and_the_trials_own_values() {
    let spec = TrialSpec::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml"))
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("tiny.rrd");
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
    check_complete(&path).unwrap();
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["tiny.rrd"], "temporary files left");
    let bytes = std::fs::metadata(&path).unwrap().len();
    println!(
        "{} teach + {} replay frames: {bytes} bytes",
        result.teach.frames, result.replay.frames
    );

    let back = read_back(&path);
    assert_eq!(back.store_infos, 1, "one recording in the file");
    assert_eq!(back.manifests, 1, "the footer's manifest");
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
        ("teach/camera/image", "Image", Phase::Teach, teach_frames),
        ("replay/camera/image", "Image", Phase::Replay, replay_frames),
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
        entity("replay/camera")
            .archetypes
            .contains("AnnotationContext"),
        "no legend for the vote classes"
    );
    // Milestone-image positions at every segment start (each segment driven once here).
    assert_eq!(
        entity("replay/camera/milestone").temporal_rows,
        result.replay.segments,
        "one milestone overlay per segment"
    );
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
