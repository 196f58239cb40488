//! `qualnav render` the way a user runs it: a world file and a pose in, a PNG out;
//! bad input gives a clear message, a non-zero exit and no output file.

use std::path::{Path, PathBuf};
use std::process::Command;

fn qualnav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qualnav"))
}

fn world(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

#[test]
fn renders_the_parking_lot_to_a_png_of_the_asked_size() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let status = qualnav()
        .args(["render"])
        .arg(world("parking_lot.toml"))
        .args([
            "--pose", "-25,0,0", "--camera", "webcam", "--time", "2", "--size", "160x120",
        ])
        .arg("--out")
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let img = image::open(&out).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (160, 120));
    // A real view: sky above, ground below, and texture in between, not a flat fill.
    let lum = |x: u32, y: u32| img.get_pixel(x, y).0.iter().map(|&c| c as u32).sum::<u32>();
    let values: std::collections::BTreeSet<u32> = (0..160)
        .step_by(4)
        .flat_map(|x| (0..120).step_by(4).map(move |y| (x, y)))
        .map(|(x, y)| lum(x, y))
        .collect();
    assert!(values.len() > 50, "only {} distinct levels", values.len());
    // The gray variant is a one-channel PNG.
    let gray_out = dir.path().join("gray.png");
    let status = qualnav()
        .args(["render"])
        .arg(world("lab.toml"))
        .args(["--pose", "-1,0,0", "--camera", "machine-vision", "--gray"])
        .arg("--out")
        .arg(&gray_out)
        .status()
        .unwrap();
    assert!(status.success());
    let g = image::open(&gray_out).unwrap();
    assert_eq!(g.color(), image::ColorType::L8);
    assert_eq!((g.width(), g.height()), (320, 240));
}

fn fails_with(args: &[&str], scene: &Path, expect: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("frame.png");
    let o = qualnav()
        .arg("render")
        .arg(scene)
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success(), "should fail: {args:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    for e in expect {
        assert!(err.contains(e), "stderr lacks `{e}`:\n{err}");
    }
    assert!(!out.exists(), "nothing may be written on failure");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "no temporary files left"
    );
}

#[test]
fn bad_pose_size_and_preset_are_rejected() {
    let w = world("ramp.toml");
    fails_with(&["--pose", "1,2"], &w, &["--pose", "X,Y,YAW_DEG"]);
    fails_with(&["--pose", "1,x,0"], &w, &["`x` is not a number"]);
    fails_with(&["--pose", "0,0,0", "--size", "320by240"], &w, &["--size"]);
    fails_with(
        &["--pose", "0,0,0", "--camera", "pinhole9"],
        &w,
        &["unknown camera preset", "webcam"],
    );
}

#[test]
fn bad_scene_file_is_reported_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        "name = \"bad\"\n\n[[box]]\npose = { position_m = [1, 0, 0] }\nsize_m = [1, -1, 1]\nmaterial = { texture = \"bricks\" }\n",
    )
    .unwrap();
    fails_with(&["--pose", "0,0,0"], &bad, &["bad.toml:5", "box[0].size_m"]);
    fails_with(
        &["--pose", "0,0,0"],
        &dir.path().join("missing.toml"),
        &["missing.toml"],
    );
}
