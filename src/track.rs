//! `qualnav track` — the KLT tracker of §III (Shi–Tomasi selection, symmetric pyramidal
//! Lucas–Kanade with the §III-A gain/bias model, all in `qualnav::klt`) run on image files,
//! for users and for checks. Decoding images lives here, never in `nav`.

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{
    Illumination, KltConfig, Point, Track, TrackStatus, select_features, track_features,
};
use qualnav_files::Fixed;
use serde::Serialize;
use std::io::Write as _;
use std::path::{Path, PathBuf};

const AFTER_HELP: &str = "\
Features are selected in FRAME0 (Shi–Tomasi: both eigenvalues of the window's gradient
matrix large, best first, at least 10 px apart) or read from --points, then tracked frame
to frame through the sequence with the symmetric pyramidal Lucas–Kanade tracker of Chen &
Birchfield (ICRA 2006, §III), which models a per-window gain and bias between frames.

Input:
  FRAMEs        PNG or JPEG files of one size; colour is converted to gray.
  --points      CSV with the header `x,y`, one feature per line, in pixels of FRAME0,
                origin top-left, x right, y down.

Output (CSV, header first, to stdout unless --out is given):
  frame,id,x,y,status,alpha,beta,residue,contrast,reason
  frame    index of the frame in the command line (0 = FRAME0, the starting positions)
  id       0-based feature index: selection order (best first) or row of --points
  x,y      position in that frame, pixels (for a lost feature: where it was lost)
  status   `tracked` or `lost`; a lost feature stays lost
  alpha,beta  the window's gain and bias (FRAME0 ≈ alpha·frame + beta)
  residue  mean absolute intensity difference of the matched windows
  contrast standard deviation of the feature's window in FRAME0 about its best-fitting
           plane; a feature is lost when its residue exceeds both 8 and 0.4 × contrast
           (a wrong match has a residue of about 1.1 × contrast)
  reason   why a feature was lost: out_of_image, small_determinant, large_residue,
           not_converged (empty while tracked)

Examples:
  qualnav track a.png b.png c.png --out tracks.csv
  qualnav track a.png b.png --points corners.csv --window 9 --no-gain-bias";

/// Track features through a sequence of image files (KLT, §III).
#[derive(ClapArgs, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Image files (PNG, JPEG), at least two, all the same size.
    #[arg(value_name = "FRAME", num_args = 2.., required = true)]
    frames: Vec<PathBuf>,
    /// Start from these points (CSV `x,y`, pixels of the first frame) instead of selecting.
    #[arg(long, value_name = "POINTS.csv")]
    points: Option<PathBuf>,
    /// Most features to select in the first frame.
    #[arg(long, value_name = "N", default_value_t = 50)]
    max_features: usize,
    /// Tracking window side W (a W×W window, odd, 3 to 127).
    #[arg(long, value_name = "W", default_value_t = KltConfig::default().window)]
    window: usize,
    /// Pyramid levels (1 = no pyramid).
    #[arg(long, value_name = "L", default_value_t = KltConfig::default().pyramid_levels)]
    levels: usize,
    /// Switch the gain/bias illumination model off (plain symmetric Lucas–Kanade).
    #[arg(long)]
    no_gain_bias: bool,
    /// Write the CSV here (atomically) instead of to stdout.
    #[arg(long, value_name = "TRACKS.csv")]
    out: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    // One line per error: the context chain joined with ": ".
    track(args).map_err(|e| anyhow::anyhow!("{e:#}"))
}

fn track(args: Args) -> Result<()> {
    crate::interrupt::remove_temporaries_on_signal();
    if args.window < 3 || args.window > KltConfig::MAX_WINDOW || args.window.is_multiple_of(2) {
        bail!(
            "--window must be odd, from 3 to {}, got {}",
            KltConfig::MAX_WINDOW,
            args.window
        );
    }
    if args.levels == 0 {
        bail!("--levels must be at least 1");
    }
    if args.max_features == 0 {
        bail!("--max-features must be at least 1");
    }
    let config = KltConfig {
        window: args.window,
        pyramid_levels: args.levels,
        illumination: if args.no_gain_bias {
            Illumination::Constant
        } else {
            KltConfig::default().illumination
        },
        ..KltConfig::default()
    };

    // Read and check everything before any output exists.
    let frames = args
        .frames
        .iter()
        .map(|p| load_gray(p))
        .collect::<Result<Vec<_>>>()?;
    let (w, h) = (frames[0].width(), frames[0].height());
    for (path, frame) in args.frames.iter().zip(&frames).skip(1) {
        if (frame.width(), frame.height()) != (w, h) {
            bail!(
                "frame {} is {}×{} but {} is {w}×{h}; all frames must have the same size",
                path.display(),
                frame.width(),
                frame.height(),
                args.frames[0].display()
            );
        }
    }
    let prev_pyramid = Pyramid::new(&frames[0], config.pyramid_levels);
    let starts: Vec<Point> = match &args.points {
        Some(path) => read_points(path, w, h)?,
        None => {
            let selected = select_features(&prev_pyramid, &config, args.max_features, &[]);
            log::info!(
                "selected {} features in {}",
                selected.len(),
                args.frames[0].display()
            );
            selected.iter().map(|s| s.point).collect()
        }
    };
    let mut prev = prev_pyramid;

    let mut rows = Vec::new();
    let mut state: Vec<Track> = starts
        .iter()
        .map(|&point| Track {
            point,
            status: TrackStatus::Tracked,
            alpha: 1.0,
            beta: 0.0,
            residue: 0.0,
            contrast: 0.0,
        })
        .collect();
    push_rows(&mut rows, 0, &state);
    for (k, frame) in frames.iter().enumerate().skip(1) {
        let next = Pyramid::new(frame, config.pyramid_levels);
        let active: Vec<usize> = (0..state.len())
            .filter(|&i| state[i].status.is_tracked())
            .collect();
        let points: Vec<Point> = active.iter().map(|&i| state[i].point).collect();
        let tracks = track_features(&config, &prev, &next, &points, None);
        for (&i, t) in active.iter().zip(tracks) {
            state[i] = t;
        }
        push_rows(&mut rows, k, &state);
        let alive = state.iter().filter(|t| t.status.is_tracked()).count();
        log::debug!("frame {k}: {alive} of {} features tracked", state.len());
        prev = next;
    }

    match &args.out {
        Some(path) => Ok(qualnav_files::write_csv_atomic(path, HEADER, rows)?),
        None => {
            let csv = qualnav_files::csv_bytes(HEADER, rows).context("cannot write the CSV")?;
            let mut stdout = std::io::stdout().lock();
            stdout
                .write_all(&csv)
                .and_then(|()| stdout.flush())
                .context("cannot write to stdout")
        }
    }
}

fn load_gray(path: &Path) -> Result<GrayImage> {
    let decoded = image::ImageReader::open(path)
        .with_context(|| format!("cannot read frame {}", path.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read frame {}", path.display()))?
        .decode()
        .with_context(|| format!("cannot decode frame {} as PNG or JPEG", path.display()))?;
    let gray = decoded.to_luma8();
    let (w, h) = (gray.width() as usize, gray.height() as usize);
    GrayImage::new(w, h, gray.into_raw())
        .with_context(|| format!("frame {} has no pixels", path.display()))
}

/// Reads `x,y` rows (header `x,y`); every point must be finite and inside the frame.
fn read_points(path: &Path, w: usize, h: usize) -> Result<Vec<Point>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read points file {}", path.display()))?;
    qualnav::klt::points::parse_points_csv(&text, w, h).map_err(|e| match e.line() {
        Some(line) => anyhow::anyhow!("{}:{line}: {e}", path.display()),
        None => anyhow::anyhow!("{}: {e}", path.display()),
    })
}

/// One row of the output: a feature in a frame.
#[derive(Serialize)]
struct TrackRow {
    frame: usize,
    id: usize,
    x: Fixed<3>,
    y: Fixed<3>,
    status: &'static str,
    alpha: Fixed<4>,
    beta: Fixed<3>,
    residue: Fixed<3>,
    contrast: Fixed<3>,
    reason: &'static str,
}

const HEADER: &[&str] = &[
    "frame", "id", "x", "y", "status", "alpha", "beta", "residue", "contrast", "reason",
];

fn push_rows(rows: &mut Vec<TrackRow>, frame: usize, tracks: &[Track]) {
    for (id, t) in tracks.iter().enumerate() {
        let (status, reason) = match t.status {
            TrackStatus::Tracked => ("tracked", ""),
            TrackStatus::Lost(r) => ("lost", r.as_str()),
        };
        rows.push(TrackRow {
            frame,
            id,
            x: Fixed(f64::from(t.point.x)),
            y: Fixed(f64::from(t.point.y)),
            status,
            alpha: Fixed(f64::from(t.alpha)),
            beta: Fixed(f64::from(t.beta)),
            residue: Fixed(f64::from(t.residue)),
            contrast: Fixed(f64::from(t.contrast)),
            reason,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_names_the_record_fields() {
        let row = TrackRow {
            frame: 0,
            id: 0,
            x: Fixed(0.0),
            y: Fixed(0.0),
            status: "tracked",
            alpha: Fixed(1.0),
            beta: Fixed(0.0),
            residue: Fixed(0.0),
            contrast: Fixed(0.0),
            reason: "",
        };
        assert_eq!(qualnav_files::header_of(&row), HEADER);
    }
}
