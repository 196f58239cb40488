//! The gain/bias illumination model of §III-A — the "Must show" gain/bias item of issue 2:
//! with J = αI + β (clipped to 0..255) plus a 1–3 px shift, the gain/bias tracker keeps
//! ≥ 95 % of the features whose window in J is not saturated, with median error ≤ 0.1 px,
//! while the plain symmetric tracker does measurably worse on the same frames. Also compares
//! the paper's literal moment equations with the exact moment match (the default).

mod klt_common;

use klt_common::{Rng, Texture, Warp, quantile};
use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{Illumination, KltConfig, Point, select_features, track_features};
use std::sync::OnceLock;

const W: usize = 320;
const H: usize = 240;
const GAINS: [f32; 3] = [0.6, 1.5, 1.8];
const BIASES: [f32; 2] = [-30.0, 30.0];

/// Under 10 % of the W×W window around `p` (nearest pixel) is 0 or 255.
fn unsaturated(image: &GrayImage, p: Point, n: usize) -> bool {
    let half = (n / 2) as i64;
    let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
    let mut saturated = 0;
    for y in cy - half..=cy + half {
        for x in cx - half..=cx + half {
            match image.get(x as usize, y as usize) {
                Some(0) | Some(255) => saturated += 1,
                Some(_) => {}
                None => return false,
            }
        }
    }
    (saturated as f32) < 0.1 * (n * n) as f32
}

struct Score {
    /// Features with an unsaturated window in J.
    eligible: usize,
    /// Of those, tracked to within 0.5 px.
    kept: usize,
    /// Errors of the tracked eligible features.
    errors: Vec<f32>,
}

impl Score {
    fn kept_fraction(&self) -> f32 {
        self.kept as f32 / self.eligible as f32
    }
}

/// One test case: a first frame, the second under gain, bias and a shift, and the shift.
struct Case {
    first: GrayImage,
    second: GrayImage,
    warp: Warp,
}

/// Every (gain, bias) combination, rendered once and shared by the tests of this file.
fn cases() -> &'static [Case] {
    static CASES: OnceLock<Vec<Case>> = OnceLock::new();
    CASES.get_or_init(|| {
        let mut rng = Rng::new(7);
        let mut cases = Vec::new();
        for (k, &gain) in GAINS.iter().enumerate() {
            for (m, &bias) in BIASES.iter().enumerate() {
                let texture = Texture::new(100 + (k * 2 + m) as u64);
                // A 1–3 px shift in a random direction.
                let (len, dir) = (rng.range(1.0, 3.0), rng.range(0.0, std::f32::consts::TAU));
                let warp = Warp::translation(len * dir.cos(), len * dir.sin());
                let first = texture.render(W, H, 1.0, 0.0, |x, y| (x, y));
                let second = texture.render(W, H, gain, bias, |x, y| {
                    let p = warp.invert(Point::new(x, y));
                    (p.x, p.y)
                });
                cases.push(Case {
                    first,
                    second,
                    warp,
                });
            }
        }
        cases
    })
}

/// Tracks every case with `model`.
fn score(model: Illumination) -> Score {
    let config = KltConfig {
        illumination: model,
        ..KltConfig::default()
    };
    let n = config.effective_window();
    let mut s = Score {
        eligible: 0,
        kept: 0,
        errors: Vec::new(),
    };
    for case in cases() {
        let (pa, pb) = (
            Pyramid::new(&case.first, config.pyramid_levels),
            Pyramid::new(&case.second, config.pyramid_levels),
        );
        let points: Vec<Point> = select_features(&pa, &config, 150, &[])
            .iter()
            .map(|f| f.point)
            .collect();
        for (p, t) in points
            .iter()
            .zip(track_features(&config, &pa, &pb, &points, None))
        {
            let truth = case.warp.apply(*p);
            if !unsaturated(&case.second, truth, n) {
                continue;
            }
            s.eligible += 1;
            if t.status.is_tracked() {
                let e = t.point.distance(truth);
                s.errors.push(e);
                if e <= 0.5 {
                    s.kept += 1;
                }
            }
        }
    }
    s
}

fn report(name: &str, s: &Score) {
    eprintln!(
        "{name}: eligible={} kept={:.3} median={:.4} p95={:.4}",
        s.eligible,
        s.kept_fraction(),
        quantile(&s.errors, 0.5),
        quantile(&s.errors, 0.95)
    );
}

#[test]
fn gain_bias_tracker_survives_gain_and_bias_changes_the_plain_one_does_not() {
    let gain_bias = score(Illumination::GainBiasMoments);
    let plain = score(Illumination::Constant);
    report("gain/bias (moments)", &gain_bias);
    report("plain", &plain);
    assert!(gain_bias.eligible >= 300, "too few eligible features");
    assert!(gain_bias.kept_fraction() >= 0.95);
    assert!(quantile(&gain_bias.errors, 0.5) <= 0.1);
    // Same frames, same features: the plain tracker loses far more of them.
    assert_eq!(plain.eligible, gain_bias.eligible);
    assert!(
        plain.kept_fraction() <= gain_bias.kept_fraction() - 0.3,
        "plain tracker kept {:.3}",
        plain.kept_fraction()
    );
}

#[test]
fn exact_moment_match_tracks_better_than_the_papers_equations() {
    let moments = score(Illumination::GainBiasMoments);
    let paper = score(Illumination::GainBiasPaper);
    report("gain/bias (moments)", &moments);
    report("gain/bias (paper)", &paper);
    assert!(moments.kept_fraction() >= paper.kept_fraction());
    assert!(quantile(&moments.errors, 0.5) <= quantile(&paper.errors, 0.5));
}
