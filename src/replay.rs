//! `qualnav replay` — the replay phase (§IV-B) on recorded frames: the navigator decides
//! on every frame of a directory as if it were driving, and the decisions are written as
//! CSV. Open loop: the frames are fixed, so this shows what the navigator would command.

use crate::console::outln;
use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use qualnav::control::{Command, ControlConfig};
use qualnav::replay::{ReplayConfig, ReplayState, Replayer};
use qualnav_files::Fixed;
use serde::Serialize;
use std::path::PathBuf;

use crate::offline::{FramesArgs, frames_help};
use crate::route_cmd::load_route;

/// Replay a route on recorded frames and log the decisions (§IV-B).
#[derive(ClapArgs, Debug)]
#[command(after_help = "\
Writes one CSV row per frame, header first:
  frame,time_s,segment,state,n_left,n_right,command,mse_px2,tracked,file
  state     driving | occluded_stopped | finished | lost
  n_left, n_right   the votes N_L, N_R (§II-D)
  command   straight | left | right | stop
  mse_px2   mean squared x error against the milestone, px² (empty: no features)
and prints a summary. Example:
  qualnav replay --route run1.route --frames run2/ --fps 15 --out decisions.csv")]
#[command(mut_args(frames_help("Directory of the replay run's frames (PNG/JPEG, name order)")))]
pub struct Args {
    /// Route file written by `qualnav teach`.
    #[arg(long, value_name = "ROUTE")]
    route: PathBuf,
    #[command(flatten)]
    frames: FramesArgs,
    /// Decisions CSV to write.
    #[arg(long, value_name = "CSV", default_value = "decisions.csv")]
    out: PathBuf,
    /// Dead zone around the image centre, pixels.
    #[arg(long, default_value_t = ControlConfig::default().dead_zone_px, allow_negative_numbers = true, value_parser = crate::numbers::non_negative_f32)]
    dead_zone_px: f32,
    /// Seconds stopped without re-acquiring the features before giving up (lost).
    #[arg(long, default_value_t = ReplayConfig::default().lost_timeout_s, allow_negative_numbers = true, value_parser = crate::numbers::non_negative)]
    lost_timeout_s: f64,
    /// Replay on the real robot instead (`--robot PORT --camera DEV|DIR`); prints each
    /// decision instead of writing the CSV.
    #[cfg(feature = "robot")]
    #[command(flatten)]
    robot: crate::robot::RobotArgs,
}

/// One row of the decisions CSV (the header in the help above).
#[derive(Serialize)]
struct DecisionRow {
    frame: u64,
    time_s: Fixed<6>,
    segment: usize,
    state: &'static str,
    n_left: usize,
    n_right: usize,
    command: &'static str,
    mse_px2: Option<Fixed<4>>,
    tracked: usize,
    /// The frame's file name; quoted by the CSV writer when it needs it.
    file: String,
}

const HEADER: &[&str] = &[
    "frame", "time_s", "segment", "state", "n_left", "n_right", "command", "mse_px2", "tracked",
    "file",
];

pub fn run(args: Args) -> Result<()> {
    let route = load_route(&args.route)?;
    let segments = route.segments.len();
    let config = ReplayConfig {
        control: ControlConfig {
            dead_zone_px: args.dead_zone_px,
            ..ControlConfig::default()
        },
        lost_timeout_s: args.lost_timeout_s,
        ..ReplayConfig::default()
    };
    #[cfg(feature = "robot")]
    if args.robot.port.is_some() {
        return crate::robot::replay(&args.robot, route, config);
    }
    crate::interrupt::remove_temporaries_on_signal();
    // Without --frames (and without the robot) fail before the route is checked.
    args.frames.dir()?;
    let config = config.for_recorded_frames();
    let mut replayer = Replayer::new(route, config).context("cannot replay this route")?;
    let mut frames = args.frames.open()?;
    let mut rows = Vec::new();
    let (mut straight, mut left, mut right, mut stopped) = (0usize, 0usize, 0usize, 0usize);
    let mut milestones = Vec::new();
    let mut last_state = ReplayState::Driving;
    let mut last_segment = 0;
    let bar = crate::progress::frames(frames.len());
    let mut index = 0;
    while let Some(frame) = frames.next_frame()? {
        let file = frames.file(index).to_path_buf();
        let d = replayer
            .step(&frame)
            .with_context(|| format!("replay failed at {}", file.display()))?;
        match d.command {
            Command::Straight => straight += 1,
            Command::Left => left += 1,
            Command::Right => right += 1,
            Command::Stop => stopped += 1,
        }
        if let Some(m) = d.milestone {
            milestones.push((m.segment, m.minimum_frame));
        }
        rows.push(DecisionRow {
            frame: d.frame_index,
            time_s: Fixed(d.time_s),
            segment: d.segment,
            state: d.state.as_str(),
            n_left: d.votes.n_left,
            n_right: d.votes.n_right,
            command: d.command.as_str(),
            mse_px2: d.mse_px2.map(|m| Fixed(f64::from(m))),
            tracked: d.tracked,
            file: file
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
        });
        last_state = d.state;
        last_segment = d.segment;
        index += 1;
        bar.set_position(index as u64);
        bar.set_message(format!(
            "segment {}/{segments}, {:.1} s",
            d.segment, d.time_s
        ));
    }
    bar.finish_and_clear();
    qualnav_files::write_csv_atomic(&args.out, HEADER, rows)?;
    let end = match last_state {
        ReplayState::Finished => "finished: reached the last milestone".to_string(),
        ReplayState::Lost => format!("LOST in segment {last_segment}"),
        ReplayState::OccludedStopped => {
            format!("frames ran out while stopped (occluded) in segment {last_segment}")
        }
        ReplayState::Driving => format!("frames ran out while driving in segment {last_segment}"),
    };
    outln!("replayed {index} frames against {segments} segments: {end}")?;
    outln!("  commands: straight {straight}, left {left}, right {right}, stop {stopped}")?;
    let reached: Vec<String> = milestones.iter().map(|(s, f)| format!("{s}@{f}")).collect();
    outln!(
        "  milestones reached (segment@frame): {}",
        if reached.is_empty() {
            "none".into()
        } else {
            reached.join(" ")
        }
    )?;
    outln!("  decisions written to {}", args.out.display())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_names_the_record_fields() {
        let row = DecisionRow {
            frame: 0,
            time_s: Fixed(0.0),
            segment: 0,
            state: "driving",
            n_left: 0,
            n_right: 0,
            command: "straight",
            mse_px2: None,
            tracked: 0,
            file: "f.png".into(),
        };
        assert_eq!(qualnav_files::header_of(&row), HEADER);
    }
}
