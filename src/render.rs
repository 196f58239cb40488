//! `qualnav render`: one frame of a world through a camera model, for looking at worlds
//! and debugging them; `--bench N` times the full frame.

use crate::console::outln;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use qualnav_scenes::Scene;
use qualnav_sim::camera::{CameraModel, PRESETS, Pose3};
use qualnav_sim::render::Renderer;

/// Render one camera frame of a scene to a PNG.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// World file (scenes/*.toml).
    scene: PathBuf,
    /// Robot pose on the ground: X,Y in metres and yaw in degrees (CCW from +x).
    #[arg(long, allow_hyphen_values = true)]
    pose: String,
    /// Camera preset: webcam, machine-vision or ideal.
    #[arg(long, default_value = "webcam")]
    camera: String,
    /// Simulated time, seconds (lighting schedule, occluders).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true, value_parser = crate::numbers::non_negative)]
    time: f64,
    /// Image size WIDTHxHEIGHT.
    #[arg(long, default_value = "320x240")]
    size: String,
    /// Samples per pixel along each axis before the lens remap (1..=4; preset's if absent).
    #[arg(long)]
    supersample: Option<u32>,
    /// Rasteriser samples per pixel: 1, or 4 for multisample anti-aliasing of edges
    /// (preset's if absent).
    #[arg(long)]
    multisample: Option<u32>,
    /// Write the gray image (what the navigator sees) instead of RGB.
    #[arg(long)]
    gray: bool,
    /// Output PNG.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Render N frames (advancing time by 1/30 s) and print frames per second.
    #[arg(long)]
    bench: Option<u32>,
}

fn parse_pose(s: &str) -> anyhow::Result<[f64; 3]> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        bail!("--pose must be X,Y,YAW_DEG (three comma-separated numbers), got `{s}`");
    }
    let mut v = [0.0; 3];
    for (slot, p) in v.iter_mut().zip(&parts) {
        *slot = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .with_context(|| format!("--pose: `{p}` is not a number (in `{s}`)"))?;
    }
    Ok(v)
}

fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--size must be WIDTHxHEIGHT, got `{s}`"))?;
    let p = |t: &str| {
        t.trim()
            .parse::<u32>()
            .ok()
            .filter(|&v| (1..=4096).contains(&v))
            .with_context(|| format!("--size: `{t}` is not a size in 1..=4096 (in `{s}`)"))
    };
    Ok((p(w)?, p(h)?))
}

pub fn run(args: Args) -> anyhow::Result<()> {
    crate::interrupt::remove_temporaries_on_signal();
    let [x, y, yaw] = parse_pose(&args.pose)?;
    let (width, height) = parse_size(&args.size)?;
    let mut camera = CameraModel::preset(&args.camera).with_context(|| {
        format!(
            "unknown camera preset `{}` (one of {})",
            args.camera,
            PRESETS.join(", ")
        )
    })?;
    camera.width = width;
    camera.height = height;
    if let Some(ss) = args.supersample {
        camera.supersample = ss;
    }
    if let Some(ms) = args.multisample {
        camera.multisample = ms;
    }
    if args.out.is_none() && args.bench.is_none() {
        bail!("give --out FRAME.png, --bench N, or both");
    }
    let scene = Scene::load(&args.scene)?;
    let mut renderer = Renderer::new(&scene, &camera)
        .with_context(|| format!("cannot set up rendering of {}", args.scene.display()))?;
    let pose = Pose3::from_ground(x, y, yaw);

    if let Some(n) = args.bench {
        if n == 0 {
            bail!("--bench needs at least 1 frame");
        }
        // One frame outside the timing: shader compilation and first uploads.
        renderer.render(&pose, args.time)?;
        let start = Instant::now();
        for i in 0..n {
            renderer.render(&pose, args.time + (i + 1) as f64 / 30.0)?;
        }
        let secs = start.elapsed().as_secs_f64();
        outln!(
            "{n} frames {width}x{height} in {secs:.3} s: {:.1} frames/s ({:.2} ms/frame); \
             adapter {}; {} triangles, {} textured objects, render target {:?}; gain {:.2}",
            n as f64 / secs,
            1000.0 * secs / n as f64,
            renderer.gpu().describe(),
            renderer.triangles,
            renderer.textured_objects,
            renderer.render_size(),
            renderer.gain(),
        )?;
    }
    if let Some(out) = &args.out {
        let frame = renderer.render(&pose, args.time)?;
        let image = if args.gray {
            image::DynamicImage::ImageLuma8(
                image::GrayImage::from_raw(width, height, frame.gray.pixels().to_vec())
                    .context("gray frame has the wrong size")?,
            )
        } else {
            image::DynamicImage::ImageRgb8(
                image::RgbImage::from_raw(width, height, frame.rgb())
                    .context("rgb frame has the wrong size")?,
            )
        };
        let mut png = Vec::new();
        image
            .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .with_context(|| format!("cannot write {}", out.display()))?;
        qualnav_files::write_atomic(out, &png)?;
        log::info!(
            "wrote {} (mean gray {:.1})",
            out.display(),
            frame.mean_gray()
        );
    }
    Ok(())
}
