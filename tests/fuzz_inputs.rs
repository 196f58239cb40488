//! Fuzz targets for the inputs a user feeds qualnav: scene files, trial files and route
//! files. Each target runs under `cargo test` with bolero's random engine (1,000 inputs
//! a target, a few seconds: what CI runs); for a long run set `BOLERO_RANDOM_ITERATIONS`
//! (see `docs/fuzzing.md`). The inputs are edits of the committed files and of a
//! synthetic route, so they reach the validators behind the parsers.
//!
//! Properties: nothing panics; every error names the file and, where it has one, a line
//! inside the file; whatever is accepted holds only finite numbers of a size the
//! simulator can draw, and a route that loads encodes back to the same route.

mod common;
mod fuzz;

use std::path::{Path, PathBuf};

use fuzz::mutate::{Choices, mutated, seed_files};
use qualnav::route::Route;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every float in an accepted file must be finite and at most this large in magnitude.
/// Worlds are a few hundred metres across and trials last hours at most; a larger value
/// is a typo or an attack, and the renderer cannot draw it.
const MAX_ACCEPTED_MAGNITUDE: f64 = 1e7;

fn check_numbers(value: &toml::Value, path: &str, text: &str) {
    match value {
        toml::Value::Float(f) => assert!(
            f.is_finite() && f.abs() <= MAX_ACCEPTED_MAGNITUDE,
            "accepted {path} = {f}\n--- file ---\n{text}"
        ),
        toml::Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                check_numbers(v, &format!("{path}[{i}]"), text);
            }
        }
        toml::Value::Table(t) => {
            for (k, v) in t {
                check_numbers(v, &format!("{path}.{k}"), text);
            }
        }
        _ => {}
    }
}

fn check_error(message: &str, line: Option<usize>, file: &Path, text: &str) {
    let name = file.display().to_string();
    assert!(
        message.contains(&name),
        "error does not name the file {name}: {message}"
    );
    if let Some(line) = line {
        let lines = text.lines().count().max(1);
        assert!(
            (1..=lines + 1).contains(&line),
            "error names line {line} of a {lines}-line file: {message}"
        );
    }
}

#[test]
fn scene_files_never_panic_and_accept_only_drawable_numbers() {
    let dir = repo().join("scenes");
    let seeds = seed_files(&dir);
    let file = dir.join("fuzzed.toml");
    bolero::check!().for_each(|bytes: &[u8]| {
        let text = mutated(&seeds, bytes);
        match qualnav_scenes::Scene::parse(&text, &file, dir.clone()) {
            Ok(_) => {
                let value: toml::Value = toml::from_str(&text).expect("accepted TOML parses");
                check_numbers(&value, "", &text);
            }
            Err(e) => check_error(&e.to_string(), e.line(), &file, &text),
        }
    });
}

#[test]
fn trial_files_never_panic_and_accept_only_drawable_numbers() {
    let dir = repo().join("experiments");
    let seeds = seed_files(&dir);
    let file = dir.join("fuzzed.toml");
    bolero::check!().for_each(|bytes: &[u8]| {
        let text = mutated(&seeds, bytes);
        match qualnav_experiments::spec::TrialSpec::parse(&text, &file, dir.clone()) {
            Ok(_) => {
                let value: toml::Value = toml::from_str(&text).expect("accepted TOML parses");
                check_numbers(&value, "", &text);
            }
            Err(e) => check_error(&e.to_string(), e.line(), &file, &text),
        }
    });
}

/// The route file's header length (magic, version, reserved, length, CRC).
const HEADER_LEN: usize = 24;

#[test]
fn route_bytes_never_panic_and_what_loads_round_trips() {
    let valid = common::sample_route(2)
        .to_bytes()
        .expect("sample route encodes");
    bolero::check!().for_each(|bytes: &[u8]| {
        let mut c = Choices::new(bytes);
        let mut file = valid.clone();
        let fix_header = !c.byte().is_multiple_of(4);
        for _ in 0..1 + c.below(6) {
            let at = c.below(file.len().max(1));
            let last = file.len() - 1;
            match c.below(5) {
                0 => file[at.min(last)] ^= 1 << (c.byte() % 8),
                1 => file[at.min(last)] = c.byte(),
                2 => file.insert(at, c.byte()),
                3 if file.len() > 1 => {
                    file.remove(at.min(last));
                }
                _ => file.truncate(at),
            }
            if file.is_empty() {
                break;
            }
        }
        // Most edits keep a consistent header, so the payload decoder itself is fuzzed.
        if fix_header && file.len() >= HEADER_LEN {
            let payload_len = (file.len() - HEADER_LEN) as u64;
            file[12..20].copy_from_slice(&payload_len.to_le_bytes());
            let crc = crc32fast::hash(&file[HEADER_LEN..]);
            file[20..24].copy_from_slice(&crc.to_le_bytes());
        }
        if let Ok(route) = Route::from_bytes(&file) {
            let again = route.to_bytes().expect("a loaded route encodes");
            assert_eq!(
                Route::from_bytes(&again).expect("re-encoded route loads"),
                route
            );
        }
    });
}

#[test]
fn points_csv_never_panics_and_accepts_only_points_in_the_image() {
    let seeds = [
        "x,y\n10,20\n100.5,200.25\n".to_owned(),
        "x,y\n0,0\n319,239\n\n160,120\n".to_owned(),
        "x,y\n 1.5 , 2.5 \n3,4\n".to_owned(),
    ];
    bolero::check!().for_each(|bytes: &[u8]| {
        let text = mutated(&seeds, bytes);
        let (w, h) = (320, 240);
        if let Ok(points) = qualnav::klt::points::parse_points_csv(&text, w, h) {
            assert!(!points.is_empty());
            for p in points {
                assert!(
                    (0.0..=319.0).contains(&p.x) && (0.0..=239.0).contains(&p.y),
                    "accepted {p:?} from\n{text}"
                );
            }
        }
    });
}
