//! Trial files: every shipped `experiments/*.toml` loads and points at an existing
//! world; each kind of bad file is refused with the file, line and field named.

use std::path::{Path, PathBuf};

use qualnav_experiments::{SpecError, TrialSpec, discover};

fn experiments_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

const GOOD: &str = r#"name = "t"
scene = "room.toml"

[teach]
waypoints_m = [[0.0, 0.0], [2.0, 0.0]]
forward_mps = 0.1
turn_rate_dps = 4.0

[replay]
forward_mps = 0.04
turn_rate_dps = 3.0
"#;

fn parse(text: &str) -> Result<TrialSpec, SpecError> {
    TrialSpec::parse(text, Path::new("bad.toml"), PathBuf::from("/nowhere"))
}

#[test]
fn every_shipped_trial_loads_and_its_world_exists() {
    let files = discover(&experiments_dir()).unwrap();
    assert!(files.len() >= 3, "{files:?}");
    assert!(files.iter().all(|f| f.file_name().unwrap() != "Cargo.toml"));
    let diagnostics = discover(&experiments_dir().join("diagnostics")).unwrap();
    assert!(diagnostics.len() >= 2, "{diagnostics:?}");
    for f in files.into_iter().chain(diagnostics) {
        let spec = TrialSpec::load(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(
            spec.scene_path().is_file(),
            "{}: scene {} missing",
            f.display(),
            spec.scene_path().display()
        );
        assert_eq!(
            spec.name,
            f.file_stem().unwrap().to_string_lossy(),
            "name should match the file"
        );
        qualnav_scenes::Scene::load(spec.scene_path())
            .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
}

#[test]
fn the_indoor_trial_carries_the_papers_speeds_and_numbers() {
    let spec = TrialSpec::load(experiments_dir().join("indoor-lab.toml")).unwrap();
    assert_eq!(spec.teach.forward_mps, 0.1);
    assert_eq!(spec.teach.turn_rate_dps, 4.0);
    assert_eq!(spec.replay_config().control.forward_speed_mps, 0.04);
    assert_eq!(spec.replay_config().control.turn_rate_dps, 3.0);
    assert_eq!(spec.paper.max_error_m, Some(0.35));
    assert_eq!(spec.paper.final_error_m, Some(0.03));
    assert!(
        (spec.path_length_m() - 10.0).abs() < 0.5,
        "{}",
        spec.path_length_m()
    );
}

#[test]
fn a_minimal_file_gets_the_papers_defaults() {
    let spec = parse(GOOD).unwrap();
    assert_eq!(spec.camera.preset, "webcam");
    assert_eq!(spec.nav.teach, qualnav::teach::TeachConfig::default());
    assert_eq!(spec.replay.start_offset.lateral_m, 0.0);
    assert_eq!(spec.scene_path(), PathBuf::from("/nowhere/room.toml"));
    // 3 × 2 m / 0.04 m/s + 60 s.
    assert!((spec.replay_time_limit_s() - 210.0).abs() < 1e-9);
}

/// What a batch orders its trials by: the path at the teaching speeds, then at the
/// replay speeds, at the camera's rate; a path with a corner adds its turn at each
/// phase's turn rate.
#[test]
fn the_expected_frames_count_both_phases_at_the_cameras_rate() {
    let spec = parse(GOOD).unwrap();
    // 15 Hz × (2 m / 0.1 m/s + 2 m / 0.04 m/s).
    assert!((spec.expected_frames() - 1050.0).abs() < 1e-9);
    let cornered = GOOD.replace(
        "[[0.0, 0.0], [2.0, 0.0]]",
        "[[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]",
    );
    let spec = parse(&cornered).unwrap();
    // 15 Hz × (3 m / 0.1 + 90° / 4 °/s + 3 m / 0.04 + 90° / 3 °/s).
    let want = 15.0 * (30.0 + 22.5 + 75.0 + 30.0);
    assert!((spec.expected_frames() - want).abs() < 1e-9);
}

#[test]
fn nav_overrides_reach_the_navigator_configs() {
    let text = format!("{GOOD}\n[nav.teach]\nsegment_duration_s = 1.2\nmax_features = 30\n");
    let spec = parse(&text).unwrap();
    assert_eq!(spec.nav.teach.segment_duration_s, 1.2);
    assert_eq!(spec.nav.teach.max_features, 30);
}

#[test]
fn unknown_field_is_named_with_its_line() {
    let text = GOOD.replace("forward_mps = 0.04", "forward_mps = 0.04\nfoward_speed = 1");
    let e = parse(&text).unwrap_err();
    assert!(matches!(e, SpecError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(11), "{e}");
    assert_eq!(e.field(), Some("replay.foward_speed"), "{e}");
    assert!(e.to_string().starts_with("bad.toml:11:"), "{e}");
}

#[test]
fn wrong_type_is_named_with_its_line() {
    let text = GOOD.replace("forward_mps = 0.1", "forward_mps = \"fast\"");
    let e = parse(&text).unwrap_err();
    assert!(matches!(e, SpecError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(6), "{e}");
    assert_eq!(e.field(), Some("teach.forward_mps"), "{e}");
}

#[test]
fn missing_section_is_an_error() {
    let text = GOOD.split("[replay]").next().unwrap().to_string();
    let e = parse(&text).unwrap_err();
    assert!(e.to_string().contains("replay"), "{e}");
}

#[test]
fn not_toml_is_an_error_with_a_line() {
    let e = parse("name = \"t\"\nscene = \n").unwrap_err();
    assert!(matches!(e, SpecError::Parse { .. }), "{e}");
    assert_eq!(e.line(), Some(2), "{e}");
}

#[test]
fn negative_speed_is_invalid_and_named() {
    let text = GOOD.replace("forward_mps = 0.04", "forward_mps = -0.04");
    let e = parse(&text).unwrap_err();
    assert!(matches!(e, SpecError::Invalid { .. }), "{e}");
    assert_eq!(e.field(), Some("replay.forward_mps"));
    assert_eq!(e.line(), Some(10), "{e}");
}

#[test]
fn one_waypoint_is_invalid() {
    let text = GOOD.replace("[[0.0, 0.0], [2.0, 0.0]]", "[[0.0, 0.0]]");
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("teach.waypoints_m"), "{e}");
    assert_eq!(e.line(), Some(5));
}

#[test]
fn teaching_faster_than_the_base_allows_is_invalid() {
    let text = GOOD.replace("forward_mps = 0.1", "forward_mps = 0.75");
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("teach.forward_mps"), "{e}");
    assert!(e.to_string().contains("max_forward_mps"), "{e}");
    let raised = format!("{text}\n[base]\nmax_forward_mps = 0.8\n");
    parse(&raised).unwrap();
}

#[test]
fn unknown_camera_preset_is_invalid() {
    let text = format!("{GOOD}\n[camera]\npreset = \"hasselblad\"\n");
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("camera.preset"), "{e}");
    assert_eq!(e.line(), Some(14), "{e}");
    assert!(e.to_string().contains("webcam"), "{e}");
}

#[test]
fn start_offset_out_of_range_is_invalid() {
    let text = GOOD.replace(
        "turn_rate_dps = 3.0",
        "turn_rate_dps = 3.0\nstart_offset = { lateral_m = 0.1, yaw_deg = 120 }",
    );
    let e = parse(&text).unwrap_err();
    assert_eq!(e.field(), Some("replay.start_offset.yaw_deg"), "{e}");
    assert_eq!(e.line(), Some(12), "{e}");
}

#[test]
fn name_that_is_not_a_directory_name_is_invalid() {
    let e = parse(&GOOD.replace("name = \"t\"", "name = \"../up\"")).unwrap_err();
    assert_eq!(e.field(), Some("name"), "{e}");
}

#[test]
fn missing_file_is_an_io_error_naming_it() {
    let e = TrialSpec::load("/nowhere/trial.toml").unwrap_err();
    assert!(matches!(e, SpecError::Io { .. }));
    assert!(e.to_string().contains("/nowhere/trial.toml"), "{e}");
}

#[test]
fn quick_cuts_the_path_to_its_first_metres() {
    let text = GOOD.replace(
        "[[0.0, 0.0], [2.0, 0.0]]",
        "[[0.0, 0.0], [2.0, 0.0], [2.0, 5.0]]",
    );
    let spec = parse(&text).unwrap();
    let q = spec.quick(3.0);
    assert_eq!(
        q.teach.waypoints_m,
        vec![[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]]
    );
    assert!((q.path_length_m() - 3.0).abs() < 1e-12);
    assert_eq!(spec.quick(100.0), spec);
}

#[test]
fn lighting_delay_must_be_finite_seconds_within_a_day() {
    for bad in ["-5", "nan", "1e9"] {
        let text = GOOD.replace(
            "turn_rate_dps = 3.0",
            &format!("turn_rate_dps = 3.0\nlighting_delay_s = {bad}"),
        );
        let e = parse(&text).unwrap_err();
        assert_eq!(e.field(), Some("replay.lighting_delay_s"), "{bad}: {e}");
        assert_eq!(e.line(), Some(12), "{bad}: {e}");
    }
    let text = GOOD.replace(
        "turn_rate_dps = 3.0",
        "turn_rate_dps = 3.0\nlighting_delay_s = 300",
    );
    assert_eq!(parse(&text).unwrap().replay.lighting_delay_s, 300.0);
}

#[test]
fn a_waypoint_with_an_extra_element_is_rejected() {
    let text = GOOD.replace("[[0.0, 0.0], [2.0, 0.0]]", "[[0, 0, \"x\"], [2.0, 0.0]]");
    let e = parse(&text).expect_err("a waypoint of three elements");
    assert_eq!(e.line(), Some(5), "{e}");
    assert!(e.to_string().contains("exactly 2"), "{e}");
}

#[test]
fn a_turn_rate_no_base_can_reach_is_rejected() {
    let text = GOOD.replace("turn_rate_dps = 4.0", "turn_rate_dps = 1e6");
    let e = parse(&text).expect_err("1e6 °/s");
    assert_eq!(e.field(), Some("teach.turn_rate_dps"), "{e}");
    assert_eq!(e.line(), Some(7), "{e}");
}

#[test]
fn a_camera_faster_than_the_physics_step_is_rejected() {
    let text = format!("{GOOD}\n[camera]\nrate_hz = 1e6\n");
    let e = parse(&text).expect_err("a 1 MHz camera");
    assert_eq!(e.field(), Some("camera.rate_hz"), "{e}");
    assert!(e.to_string().contains("physics step"), "{e}");
}

#[test]
fn camera_anti_aliasing_settings_reach_the_camera_and_are_checked() {
    type Get = fn(&qualnav_sim::camera::CameraModel) -> u32;
    let cases: [(&str, u32, u32, &str, Get); 2] = [
        ("supersample", 2, 5, "1..=4", |c| c.supersample),
        ("multisample", 4, 2, "1 or 4", |c| c.multisample),
    ];
    for (field, good, bad, expected, get) in cases {
        let with = |v: u32| format!("{GOOD}\n[camera]\nrate_hz = 15\n{field} = {v}\n");
        assert_eq!(get(&parse(&with(good)).unwrap().camera_model()), good);
        let preset = format!("{GOOD}\n[camera]\nrate_hz = 15\n");
        let webcam = qualnav_sim::camera::CameraModel::webcam();
        assert_eq!(get(&parse(&preset).unwrap().camera_model()), get(&webcam));
        let e = parse(&with(bad)).expect_err(field);
        assert_eq!(e.field(), Some(format!("camera.{field}").as_str()), "{e}");
        assert!(e.to_string().contains(expected), "{e}");
    }
}

#[test]
fn the_longest_exposure_reaches_the_camera_and_is_checked() {
    let with = |v: &str| format!("{GOOD}\n[camera]\nrate_hz = 15\nmax_exposure_gain = {v}\n");
    let model = parse(&with("4.5")).unwrap().camera_model();
    assert_eq!(model.max_exposure_gain, 4.5);
    assert_eq!(model.analog_gain(9.0), 2.0);
    for bad in ["0", "-1", "nan"] {
        let text = with(bad);
        let e = parse(&text).expect_err(bad);
        assert_eq!(e.field(), Some("camera.max_exposure_gain"), "{e}");
        let line = text
            .lines()
            .position(|l| l.starts_with("max_exposure"))
            .unwrap()
            + 1;
        assert_eq!(e.line(), Some(line), "{e}");
    }
}

#[test]
fn bad_navigator_settings_are_reported_at_load_with_line_and_field() {
    for (setting, field) in [
        ("lost_timeout_s = -1", "nav.replay.lost_timeout_s"),
        ("acquire_fraction = nan", "nav.replay.acquire_fraction"),
    ] {
        let text = format!("{GOOD}\n[nav.replay]\n{setting}\n");
        let e = parse(&text).expect_err(setting);
        assert_eq!(e.field(), Some(field), "{e}");
        let line = text.lines().position(|l| l == setting).unwrap() + 1;
        assert_eq!(e.line(), Some(line), "{e}");
    }
}

#[test]
fn huge_values_are_rejected_with_their_unit() {
    let text = format!("{GOOD}time_limit_s = 1e300\n");
    let e = parse(&text).expect_err("1e300 s");
    assert_eq!(e.field(), Some("replay.time_limit_s"), "{e}");
    assert!(e.to_string().contains(" s in magnitude"), "{e}");
}

#[test]
fn a_time_limit_shorter_than_the_path_takes_is_rejected() {
    let text = format!("{GOOD}time_limit_s = 0.001\n");
    let e = parse(&text).expect_err("0.001 s for 2 m at 0.04 m/s");
    assert_eq!(e.field(), Some("replay.time_limit_s"), "{e}");
    assert!(e.to_string().contains("shorter than the 50.0 s"), "{e}");
}
