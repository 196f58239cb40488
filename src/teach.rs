//! `qualnav teach` — the teaching phase (§IV-A) on recorded frames: a directory of images
//! in name order, timestamped at a constant frame rate, becomes a route file.

use crate::console::outln;
use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use qualnav::teach::{TeachConfig, Teacher};
use std::path::PathBuf;

use crate::offline::{FramesArgs, frames_help};

/// Teach a route from recorded frames (§IV-A).
#[derive(ClapArgs, Debug)]
#[command(after_help = "\
DIR holds the frames of the taught run as PNG or JPEG files, taken in name order (name
them frame_0000.png, frame_0001.png, ...); frame i is at time i/FPS. The route stores,
per 0.8 s segment, the features that survived it (25×25 patch, first and milestone
coordinates). Example:
  qualnav teach --frames run1/ --fps 15 --out run1.route")]
#[command(mut_args(frames_help("Directory of the taught run's frames (PNG/JPEG, name order)")))]
pub struct Args {
    #[command(flatten)]
    frames: FramesArgs,
    /// Route file to write.
    #[arg(long, value_name = "ROUTE")]
    out: PathBuf,
    /// Segment length, seconds of travel time.
    #[arg(long, default_value_t = TeachConfig::default().segment_duration_s, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    segment_s: f64,
    /// Most features selected per segment.
    #[arg(long, default_value_t = TeachConfig::default().max_features)]
    max_features: usize,
    /// Teach on the real robot instead (`--robot PORT --camera DEV|DIR`).
    #[cfg(feature = "robot")]
    #[command(flatten)]
    robot: crate::robot::TeachRobotArgs,
}

pub fn run(args: Args) -> Result<()> {
    let config = TeachConfig {
        segment_duration_s: args.segment_s,
        max_features: args.max_features,
        ..TeachConfig::default()
    };
    #[cfg(feature = "robot")]
    if args.robot.wants_robot() {
        return args.robot.teach(&args.out, config);
    }
    crate::interrupt::remove_temporaries_on_signal();
    let frames_dir = args.frames.dir()?;
    let mut teacher = Teacher::new(config).context("invalid teaching options")?;
    let mut frames = args.frames.open()?;
    let bar = crate::progress::frames(frames.len());
    let mut index = 0;
    while let Some(frame) = frames.next_frame()? {
        let step = teacher
            .step(&frame)
            .with_context(|| format!("teaching failed at {}", frames.file(index).display()))?;
        if let Some((segment, stored)) = step.closed {
            log::debug!("segment {segment}: {stored} features stored");
        }
        index += 1;
        bar.set_position(index as u64);
        bar.set_message(format!("segment {}, {:.1} s", step.segment, frame.time_s));
    }
    bar.finish_and_clear();
    let route = teacher
        .finish()
        .with_context(|| format!("cannot make a route from {}", frames_dir.display()))?;
    let bytes = route.to_bytes().context("cannot encode the route")?;
    qualnav_files::write_atomic(&args.out, &bytes)?;
    outln!(
        "taught {} segments ({} features) from {} frames; route written to {}",
        route.segments.len(),
        route.feature_count(),
        frames.len(),
        args.out.display()
    )?;
    Ok(())
}
