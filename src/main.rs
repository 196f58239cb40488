//! `qualnav` — the command-line front end of the testbed.
//!
//! Each subcommand lives in its own module (`src/<name>.rs`) exposing an `Args` struct
//! (clap) and `run(args) -> anyhow::Result<()>`; this file only sets the process up
//! (Mesa's rasteriser threads, logging) and dispatches.

use clap::{Parser, Subcommand};

mod console;
mod interrupt;
mod numbers;
mod progress;

// --- subcommand modules (one line each) ---
mod batch;
mod offline;
mod render;
mod replay;
#[cfg(feature = "robot")]
mod robot;
mod route_cmd;
mod sweep;
mod teach;
mod track;

/// Teach-and-replay qualitative visual navigation (Chen & Birchfield, ICRA 2006).
#[derive(Parser)]
#[command(name = "qualnav", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    // --- subcommands (one variant each) ---
    /// Run the paper's trials in simulation; write results/ (summary, metrics, plots).
    Batch(batch::Args),
    /// Run one trial file in simulation (teach, then replay) and write its results.
    Run(batch::RunArgs),
    /// Run a trial over a grid of settings × seeds: here, or as a Slurm job array.
    Sweep(sweep::Args),
    /// The real Pioneer 3-AT: check, emulate, teach, replay (built with --features robot).
    #[cfg(feature = "robot")]
    Robot(robot::Args),
    /// Render one camera frame of a world (or time frames with --bench).
    Render(render::Args),
    Track(track::Args),
    /// Teach a route from a directory of recorded frames (§IV-A).
    Teach(teach::Args),
    /// Replay a route on a directory of recorded frames; write decisions as CSV (§IV-B).
    Replay(replay::Args),
    /// Inspect route files.
    Route(route_cmd::Args),
}

fn main() -> std::process::ExitCode {
    // SAFETY: no other thread exists yet; Mesa reads the variable later, when the
    // renderer opens its device.
    unsafe { qualnav_sim::render::use_one_more_rasteriser_thread() };
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let cli = Cli::parse();
    match dispatch(cli.command).and_then(|()| Ok(console::flush()?)) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // The reader of our output has gone (`| head`): nothing is wrong with the work.
        Err(e) if console::is_closed_pipe(&e) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            console::note!("Error: {e:?}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn dispatch(command: Command) -> anyhow::Result<()> {
    match command {
        // --- dispatch (one arm each) ---
        Command::Batch(args) => batch::run(args),
        Command::Run(args) => batch::run_single(args),
        Command::Sweep(args) => sweep::run(args),
        #[cfg(feature = "robot")]
        Command::Robot(args) => robot::run(args),
        Command::Render(args) => render::run(args),
        Command::Track(args) => track::run(args),
        Command::Teach(args) => teach::run(args),
        Command::Replay(args) => replay::run(args),
        Command::Route(args) => route_cmd::run(args),
    }
}
