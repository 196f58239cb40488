//! The `qualnav` binary built with `--features robot`, driven as a user would: an
//! emulated P3-AT (`qualnav robot emulate`) on TCP loopback, `robot check`, and
//! `robot replay` of a route taught from recorded frames, following it to the end;
//! plus clear, non-zero failures for a missing port, camera or terminal.

#![cfg(feature = "robot")]

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use qualnav::drive::Frame;
use qualnav::image::GrayImage;
use qualnav::teach::{TeachConfig, Teacher};

#[path = "../robot/tests/common/frames.rs"]
mod frames;
use frames::forward_frames;

const BIN: &str = env!("CARGO_BIN_EXE_qualnav");

/// `qualnav robot emulate` on a free port; returns the child and `tcp:127.0.0.1:PORT`.
struct EmulatorProcess {
    child: Child,
    port: String,
}

impl Drop for EmulatorProcess {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_emulator() -> EmulatorProcess {
    let mut child = Command::new(BIN)
        .args(["robot", "emulate", "--listen", "127.0.0.1:0"])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("start qualnav robot emulate");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(rest) = line.split("listening on ").nth(1) {
                let _ = tx.send(rest.split_whitespace().next().unwrap_or("").to_string());
            }
        }
    });
    let port = rx
        .recv_timeout(Duration::from_secs(10))
        .expect("emulator announced its port");
    EmulatorProcess { child, port }
}

fn write_pngs(dir: &Path, images: &[GrayImage]) {
    std::fs::create_dir_all(dir).unwrap();
    for (i, g) in images.iter().enumerate() {
        image::GrayImage::from_raw(g.width() as u32, g.height() as u32, g.pixels().to_vec())
            .unwrap()
            .save(dir.join(format!("frame_{i:06}.png")))
            .unwrap();
    }
}

#[test]
fn check_connects_reports_and_closes() {
    let emu = start_emulator();
    let out = Command::new(BIN)
        .args(["robot", "check", "--robot", &emu.port, "--seconds", "1"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("emulated (Pioneer/p3at)"), "{stderr}");
    assert!(stdout.contains("battery  12.8 V"), "{stdout}");
    assert!(stdout.contains("motors on"), "{stdout}");
    assert!(stdout.contains("closed cleanly"), "{stdout}");
}

#[test]
fn replay_follows_a_route_on_the_emulated_robot() {
    let tmp = tempfile::tempdir().unwrap();
    let images = forward_frames(44, 0.01, 11);
    // Teach offline from the first 36 frames (15 fps) with the real Teacher.
    let mut teacher = Teacher::new(TeachConfig::default()).unwrap();
    for (i, image) in images[..36].iter().enumerate() {
        teacher
            .step(&Frame {
                time_s: i as f64 / 15.0,
                image: image.clone(),
            })
            .unwrap();
    }
    let route = teacher.finish().unwrap();
    let route_path = tmp.path().join("lab.route");
    std::fs::write(&route_path, route.to_bytes().unwrap()).unwrap();
    let frames_dir = tmp.path().join("frames");
    write_pngs(&frames_dir, &images);

    let emu = start_emulator();
    let out = Command::new(BIN)
        .args(["robot", "replay", "--robot", &emu.port, "--camera"])
        .arg(&frames_dir)
        .arg("--route")
        .arg(&route_path)
        .args(["--camera-fps", "15", "--max-speed", "0.3"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let n = route.segments.len();
    let frames_run: usize = stderr
        .split("Finished after ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("run did not finish: {stderr}"));
    assert!(
        stderr.contains(&format!("{n} of {n} milestones")),
        "{stderr}"
    );
    // The last milestone lies at taught frame 35; the MSE must rise after it.
    assert!((36..=44).contains(&frames_run), "{frames_run}");
    assert!(stderr.contains("motors disabled"), "{stderr}");
    // One line per frame with state, votes and command.
    let lines: Vec<&str> = stdout.lines().filter(|l| l.contains(" seg ")).collect();
    assert_eq!(lines.len(), frames_run, "{stdout}");
    assert!(
        lines
            .iter()
            .any(|l| l.contains("driving") && l.contains("+0.040 m/s"))
    );
    assert!(lines.last().unwrap().contains("finished"));
}

#[test]
fn qualnav_replay_with_robot_drives_the_emulated_robot() {
    let tmp = tempfile::tempdir().unwrap();
    let images = forward_frames(44, 0.01, 11);
    let frames_dir = tmp.path().join("frames");
    write_pngs(&frames_dir, &images[..36]);
    // Teach offline with `qualnav teach --frames`, replay on the robot with
    // `qualnav replay --robot`: the same commands, two bodies.
    let route_path = tmp.path().join("r.route");
    let out = Command::new(BIN)
        .args(["teach", "--frames"])
        .arg(&frames_dir)
        .args(["--fps", "15", "--out"])
        .arg(&route_path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let replay_dir = tmp.path().join("replay");
    write_pngs(&replay_dir, &images);
    let emu = start_emulator();
    let out = Command::new(BIN)
        .args(["replay", "--robot", &emu.port, "--camera"])
        .arg(&replay_dir)
        .arg("--route")
        .arg(&route_path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("replay ended: Finished"), "{stderr}");
    assert!(stderr.contains("motors disabled"), "{stderr}");
    // --frames and --robot are two different bodies: not both.
    let out = Command::new(BIN)
        .args(["replay", "--robot", &emu.port, "--frames"])
        .arg(&replay_dir)
        .arg("--route")
        .arg(&route_path)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("cannot be used with"));
}

#[test]
fn bad_robot_arguments_fail_clearly() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let out = Command::new(BIN)
            .args(args)
            .stdin(Stdio::null())
            .output()
            .unwrap();
        (
            out.status.success(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (ok, err) = run(&["robot", "check", "--robot", "/dev/qualnav-no-port"]);
    assert!(!ok && err.contains("/dev/qualnav-no-port"), "{err}");
    let (ok, err) = run(&["robot", "check", "--robot", "tcp:localhost:notaport"]);
    assert!(!ok && err.contains("port must be a number"), "{err}");
    let (ok, err) = run(&["robot", "check", "--robot", "/dev/ttyS0", "--baud", "1234"]);
    assert!(!ok && err.contains("unsupported baud rate 1234"), "{err}");
    let route = tmp.path().join("r.route");
    std::fs::write(&route, b"not a route").unwrap();
    let (ok, err) = run(&[
        "robot",
        "replay",
        "--robot",
        "tcp:127.0.0.1:1",
        "--camera",
        "/dev/video-none",
        "--route",
        route.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("r.route"), "{err}");
    let out = tmp.path().join("out.route");
    let (ok, err) = run(&[
        "robot",
        "teach",
        "--robot",
        "tcp:127.0.0.1:1",
        "--camera",
        tmp.path().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("interactive terminal"), "{err}");
    assert!(!out.exists(), "nothing half-written");
    let (ok, err) = run(&[
        "teach",
        "--robot",
        "tcp:127.0.0.1:1",
        "--camera",
        tmp.path().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("interactive terminal"), "{err}");
    assert!(!out.exists(), "nothing half-written");
    let (ok, err) = run(&["teach", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("--frames"), "{err}");
    let (ok, err) = run(&[
        "robot",
        "check",
        "--robot",
        "tcp:127.0.0.1:1",
        "--max-speed",
        "5",
    ]);
    assert!(!ok && err.contains("--max-speed"), "{err}");
}
