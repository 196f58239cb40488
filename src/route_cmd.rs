//! `qualnav route` — look into route files (§IV-A's teaching database).

use crate::console::outln;
use anyhow::{Context, Result};
use clap::{Args as ClapArgs, Subcommand};
use qualnav::route::Route;
use std::path::{Path, PathBuf};

/// Inspect route files.
#[derive(ClapArgs, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: RouteCommand,
}

#[derive(Subcommand, Debug)]
enum RouteCommand {
    /// Print a route's settings and its segments (frames, times, features).
    Inspect {
        /// Route file written by `qualnav teach`.
        route: PathBuf,
    },
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        RouteCommand::Inspect { route } => inspect(&route),
    }
}

/// Reads and checks a route file.
pub fn load_route(path: &Path) -> Result<Route> {
    let bytes = std::fs::read(path)
        .with_context(|| format!("cannot read route file {}", path.display()))?;
    Route::from_bytes(&bytes).with_context(|| format!("{} is not a usable route", path.display()))
}

fn inspect(path: &Path) -> Result<()> {
    let route = load_route(path)?;
    let s = &route.settings;
    outln!("route {}", path.display())?;
    outln!("  image           {}×{} px", s.image_width, s.image_height)?;
    outln!("  segment length  {} s", s.segment_duration_s)?;
    outln!("  patch           {}×{} px", s.patch_size, s.patch_size)?;
    outln!("  max features    {} per segment", s.max_features)?;
    outln!(
        "  segments        {} ({} features)",
        route.segments.len(),
        route.feature_count()
    )?;
    outln!("  segment  frames      time_s          features")?;
    for (i, seg) in route.segments.iter().enumerate() {
        outln!(
            "  {i:>7}  {:>4}..{:<5}  {:>6.2}..{:<6.2}  {:>8}",
            seg.first_frame,
            seg.milestone_frame,
            seg.first_time_s,
            seg.milestone_time_s,
            seg.features.len()
        )?;
    }
    Ok(())
}
