//! Diagnostic for segment-start acquisition (§IV-B): runs a trial in the simulator,
//! keeps every teach and replay frame, and for every segment start the replayer made
//! (the first frame, and each milestone's minimum frame, where the next segment is
//! acquired) writes one CSV row per stored feature of the new segment:
//!
//! - `found`: the replayer's decision in that step holds the feature;
//! - `carried_dx/dy`: the median offset (current − milestone) of the previous segment's
//!   features in that frame, the replayer's prediction of the image motion;
//! - `klt_*`: the stored patch tracked from the predicted position with the acquisition
//!   settings (`acquire_min_displacement_px` stop, 50 iterations): status, displacement
//!   from the first-image position, NCC of the 25×25 patch there; `new_*`: the same with
//!   the frame tracker's stop (`klt.min_displacement_px`);
//! - `lam_raw`, `lam_blur`: λ_min of the 7×7 structure tensor (per pixel) at the feature
//!   in its teaching image, raw and after a 5-tap binomial blur (σ ≈ 1 px): a feature
//!   whose λ vanishes under the blur sits on pixel-scale texture or noise;
//! - `patch_std/mean`, `clip_*`: the stored patch's contrast, mean, clipped pixels;
//! - `best_ncc`, `best_dx/dy`: the best NCC of the patch over ±60 × ±20 px around its
//!   first-image position in the replay frame (is it in the frame at all, and where);
//! - `win_mean`, `clip_replay`: the replay window's mean and clipped pixels there.
//!
//! `cargo run --release -p qualnav-experiments --example diag_acquire -- TRIAL.toml OUT.csv`
use std::io::Write;

use qualnav::drive::Frame;
use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{KltConfig, Point, TrackStatus, track_features};
use qualnav::replay::Decision;
use qualnav::route::Route;
use qualnav::teach::TeachStep;
use qualnav_experiments::{TrialObserver, TrialSpec, run_trial_observed};
use qualnav_sim::physics::GroundTruth;

#[derive(Default)]
struct Rec {
    teach: Vec<(Vec<u8>, f64)>,
    replay: Vec<(Vec<u8>, f64)>,
    decisions: Vec<Decision>,
    route: Option<Route>,
}

impl TrialObserver for Rec {
    fn teach_frame(&mut self, frame: &Frame, _s: &TeachStep, _t: &GroundTruth) {
        self.teach
            .push((frame.image.pixels().to_vec(), frame.time_s));
    }
    fn taught(&mut self, route: &Route, _t: &[qualnav_experiments::metrics::PoseSample]) {
        self.route = Some(route.clone());
    }
    fn replay_frame(&mut self, frame: &Frame, d: &Decision, _t: &GroundTruth) {
        self.replay
            .push((frame.image.pixels().to_vec(), frame.time_s));
        self.decisions.push(d.clone());
    }
}

const W: usize = 320;
const H: usize = 240;

fn at(img: &[u8], x: i64, y: i64) -> Option<f32> {
    (x >= 0 && y >= 0 && (x as usize) < W && (y as usize) < H)
        .then(|| f32::from(img[y as usize * W + x as usize]))
}

/// NCC of patch (25x25) with img window centred at integer (cx, cy).
fn ncc(patch: &[u8], img: &[u8], cx: i64, cy: i64) -> Option<f32> {
    let (mut sp, mut si, mut spp, mut sii, mut spi) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for j in 0..25i64 {
        for i in 0..25i64 {
            let p = f64::from(patch[(j * 25 + i) as usize]);
            let v = f64::from(at(img, cx - 12 + i, cy - 12 + j)?);
            sp += p;
            si += v;
            spp += p * p;
            sii += v * v;
            spi += p * v;
        }
    }
    let n = 625.0;
    let c = spi - sp * si / n;
    let vp = spp - sp * sp / n;
    let vi = sii - si * si / n;
    (vp > 1e-6 && vi > 1e-6).then(|| (c / (vp * vi).sqrt()) as f32)
}

/// min eigenvalue of mean g g^T over 7x7 at (x,y), central differences, of `img` (f32).
fn lambda(img: &[f32], x: i64, y: i64) -> f32 {
    let (mut a, mut b, mut c) = (0f32, 0f32, 0f32);
    for j in -3..=3 {
        for i in -3..=3 {
            let (px, py) = ((x + i) as usize, (y + j) as usize);
            let gx = 0.5 * (img[py * W + px + 1] - img[py * W + px - 1]);
            let gy = 0.5 * (img[(py + 1) * W + px] - img[(py - 1) * W + px]);
            a += gx * gx;
            b += gx * gy;
            c += gy * gy;
        }
    }
    let (a, b, c) = (a / 49.0, b / 49.0, c / 49.0);
    let t = 0.5 * (a + c);
    t - ((0.25 * (a - c) * (a - c)) + b * b).sqrt()
}

fn blur(img: &[u8]) -> Vec<f32> {
    let k = [1.0f32, 4.0, 6.0, 4.0, 1.0];
    let f: Vec<f32> = img.iter().map(|&v| f32::from(v)).collect();
    let mut t = vec![0f32; W * H];
    for y in 0..H {
        for x in 0..W {
            let mut s = 0.0;
            for (o, w) in k.iter().enumerate() {
                let xx = (x as i64 + o as i64 - 2).clamp(0, W as i64 - 1) as usize;
                s += w * f[y * W + xx];
            }
            t[y * W + x] = s / 16.0;
        }
    }
    let mut out = vec![0f32; W * H];
    for y in 0..H {
        for x in 0..W {
            let mut s = 0.0;
            for (o, w) in k.iter().enumerate() {
                let yy = (y as i64 + o as i64 - 2).clamp(0, H as i64 - 1) as usize;
                s += w * t[yy * W + x];
            }
            out[y * W + x] = s / 16.0;
        }
    }
    out
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, trial, out_csv] = args.as_slice() else {
        return Err("usage: diag_acquire TRIAL.toml OUT.csv".into());
    };
    let spec = TrialSpec::load(trial)?;
    let mut rec = Rec::default();
    let result = run_trial_observed(&spec, false, &mut |_| {}, &mut rec)?;
    eprintln!(
        "outcome {:?} segments {}/{}",
        result.replay.outcome, result.replay.segments_reached, result.replay.segments
    );
    let route = rec.route.ok_or("the trial taught no route")?;
    let mut klt = spec.nav.replay.klt.clone();
    klt.min_displacement_px = klt.min_displacement_px.min(0.001);
    klt.max_iterations = klt.max_iterations.max(50);
    let mut out = std::io::BufWriter::new(std::fs::File::create(out_csv)?);
    writeln!(
        out,
        "new_status,new_ncc,segment,feature,carried_dx,carried_dy,klt_status,klt_dx,klt_dy,klt_ncc,found,x,y,lam_raw,lam_blur,patch_std,patch_mean,clip_teach,best_ncc,best_dx,best_dy,ncc_found,win_mean,clip_replay,stored,acq_frame,teach_frame"
    )?;
    // Acquisition events: decision with milestone (acquired at minimum frame), or first.
    let mut events: Vec<(usize, usize, usize)> = Vec::new(); // (segment, acq replay frame, decision idx)
    for (k, d) in rec.decisions.iter().enumerate() {
        if let Some(m) = d.milestone
            && d.segment == m.segment + 1
        {
            events.push((d.segment, m.minimum_frame as usize, k));
        }
    }
    if !rec.decisions.is_empty() {
        events.insert(0, (0, 0, 0));
    }
    for (seg, acq, k) in events {
        let s = &route.segments[seg];
        let teach_img = &rec.teach[s.first_frame as usize].0;
        let tb = blur(teach_img);
        let replay_img = &rec.replay[acq].0;
        let d = &rec.decisions[k];
        // The offset the replayer carried: previous segment's features in the frame of
        // the minimum (current - milestone), median.
        let (mut cx, mut cy): (Vec<f32>, Vec<f32>) = rec.decisions[acq]
            .features
            .iter()
            .filter(|_| seg > 0 && rec.decisions[acq].segment + 1 == seg)
            .map(|f| (f.current.x - f.milestone.x, f.current.y - f.milestone.y))
            .unzip();
        let med = |v: &mut Vec<f32>| {
            if v.is_empty() {
                return f32::NAN;
            }
            v.sort_by(|a, b| a.total_cmp(b));
            v[v.len() / 2]
        };
        let (cdx, cdy) = (med(&mut cx), med(&mut cy));
        let replay_pyr = Pyramid::new(
            &GrayImage::new(W, H, replay_img.clone())?,
            klt.pyramid_levels,
        );
        for (fi, f) in s.features.iter().enumerate() {
            let found = d.features.iter().find(|x| x.index == fi);
            let patch_pyr = Pyramid::new(
                &GrayImage::new(25, 25, f.patch.clone())?,
                klt.pyramid_levels,
            );
            let guess = if cdx.is_finite() {
                Point::new(f.first.x + cdx, f.first.y + cdy)
            } else {
                f.first
            };
            // The patch tracked to the frame from the guess, its status and its NCC there.
            let track_with = |k: &KltConfig| {
                let t = track_features(
                    k,
                    &patch_pyr,
                    &replay_pyr,
                    &[Point::new(12.0, 12.0)],
                    Some(&[guess]),
                )[0];
                let status = match t.status {
                    TrackStatus::Tracked => "tracked",
                    TrackStatus::Lost(r) => r.as_str(),
                };
                let at_ncc = ncc(
                    &f.patch,
                    replay_img,
                    t.point.x.round() as i64,
                    t.point.y.round() as i64,
                )
                .unwrap_or(f32::NAN);
                (t, status, at_ncc)
            };
            let (t, kst, kncc) = track_with(&klt);
            let mut klt_new = klt.clone();
            klt_new.min_displacement_px = spec.nav.replay.klt.min_displacement_px;
            let (_, nst, nncc) = track_with(&klt_new);
            let (fx, fy) = (f.first.x.round() as i64, f.first.y.round() as i64);
            let lr = lambda(
                &teach_img.iter().map(|&v| f32::from(v)).collect::<Vec<_>>(),
                fx,
                fy,
            );
            let lb = lambda(&tb, fx, fy);
            let n = 625.0f32;
            let pm = f.patch.iter().map(|&v| f32::from(v)).sum::<f32>() / n;
            let ps = (f
                .patch
                .iter()
                .map(|&v| (f32::from(v) - pm).powi(2))
                .sum::<f32>()
                / n)
                .sqrt();
            let clip_t = f.patch.iter().filter(|&&v| v >= 254 || v <= 1).count();
            let mut best = (f32::NEG_INFINITY, 0i64, 0i64);
            for dy in -20..=20i64 {
                for dx in -60..=60i64 {
                    if let Some(v) = ncc(&f.patch, replay_img, fx + dx, fy + dy)
                        && v > best.0
                    {
                        best = (v, dx, dy);
                    }
                }
            }
            let (bx, by) = (fx + best.1, fy + best.2);
            let mut wm = 0f32;
            let mut clip_r = 0;
            for j in -12..=12 {
                for i in -12..=12 {
                    let v = at(replay_img, bx + i, by + j).unwrap_or(0.0);
                    wm += v;
                    if !(1.5..=253.5).contains(&v) {
                        clip_r += 1;
                    }
                }
            }
            wm /= n;
            let ncc_found = found
                .map(|x| {
                    ncc(
                        &f.patch,
                        replay_img,
                        x.current.x.round() as i64,
                        x.current.y.round() as i64,
                    )
                    .unwrap_or(f32::NAN)
                })
                .unwrap_or(f32::NAN);
            writeln!(
                out,
                "{nst},{nncc:.3},{seg},{fi},{cdx:.1},{cdy:.1},{kst},{:.1},{:.1},{kncc:.3},{},{:.1},{:.1},{lr:.1},{lb:.2},{ps:.1},{pm:.1},{clip_t},{:.3},{},{},{ncc_found:.3},{wm:.1},{clip_r},{},{acq},{}",
                t.point.x - f.first.x,
                t.point.y - f.first.y,
                u8::from(found.is_some()),
                f.first.x,
                f.first.y,
                best.0,
                best.1,
                best.2,
                s.features.len(),
                s.first_frame
            )?;
        }
    }
    out.flush()?;
    Ok(())
}
