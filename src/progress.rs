//! Progress on stderr for the long commands (`batch`, `run`, `sweep`, `teach`,
//! `replay`): `indicatif` bars when stderr is a terminal. Elsewhere (CI logs, pipes,
//! files) the bars are hidden and only the lines a command says get out — one per trial
//! or run — so logs stay short. Results go to stdout and files, never here.

use std::time::Duration;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use qualnav_experiments::Progress;

use crate::console::note;

/// Steps of a bar that counts one trial (its fraction done, in thousandths).
const TRIAL_STEPS: u64 = 1000;

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .expect("the templates here are valid")
        .progress_chars("█▉▊▋▌▍▎▏ ")
}

/// A bar on stderr counting `len` `unit`s, `done` of them before it starts (they do not
/// count towards its rate, so the ETA is for what is left).
pub fn counter(len: u64, done: u64, unit: &str) -> ProgressBar {
    let bar =
        ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr()).with_position(done);
    bar.set_style(style(&format!(
        "{{bar:30}} {{pos}}/{{len}} {unit}, {{msg}} [{{elapsed_precise}}, ETA {{eta}}]"
    )));
    bar.reset_eta();
    bar
}

/// Prints `line` on stderr above `bar`, or plainly when the bar is hidden.
pub fn say(bar: &ProgressBar, line: &str) {
    if bar.is_hidden() {
        note!("{line}");
    } else {
        bar.println(line);
    }
}

/// What one frame's progress reads like: the phase, segment, frame, simulated time.
pub fn describe(p: &Progress) -> String {
    if p.phase == "replay" {
        format!(
            "replay: segment {}/{}, frame {}, sim {:.1}/{:.0} s",
            p.segment, p.segments, p.frame, p.sim_time_s, p.sim_time_limit_s
        )
    } else {
        format!(
            "teach: segment {}, frame {}, sim {:.1} s",
            p.segment, p.frame, p.sim_time_s
        )
    }
}

/// The bars of `batch` and `run`: with several trials, one for the batch (trial k of
/// N, its ETA from the trials done and the current one's progress) and one for the
/// trial now running (phase, segment, frame, simulated time, ETA).
pub struct TrialBars {
    multi: MultiProgress,
    batch: Option<ProgressBar>,
    trial: ProgressBar,
    count: usize,
    index: usize,
}

impl TrialBars {
    pub fn new(count: usize) -> Self {
        let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
        let batch = (count > 1).then(|| {
            let bar = multi.add(ProgressBar::new(count as u64 * TRIAL_STEPS));
            bar.set_style(style("{bar:30} trial {msg} [{elapsed_precise}, ETA {eta}]"));
            bar
        });
        let trial = multi.add(ProgressBar::new(TRIAL_STEPS));
        trial.set_style(style("{bar:30} {prefix}: {msg} [ETA {eta}]"));
        trial.enable_steady_tick(Duration::from_millis(500));
        TrialBars {
            multi,
            batch,
            trial,
            count,
            index: 0,
        }
    }

    /// Trial `index` (0-based) starts; `label` names it.
    pub fn start(&mut self, index: usize, label: &str) {
        self.index = index;
        self.trial.set_prefix(label.to_string());
        self.trial.set_message("starting");
        self.trial.set_position(0);
        self.trial.reset_eta();
        if let Some(b) = &self.batch {
            b.set_message(format!("{}/{}", index + 1, self.count));
            b.set_position(index as u64 * TRIAL_STEPS);
        }
    }

    /// A frame of the running trial. Teaching and replay take about as long (the same
    /// path, similar speeds), so each is half the trial.
    pub fn update(&self, p: &Progress) {
        if self.trial.is_hidden() {
            return;
        }
        let half = if p.phase == "replay" { 0.5 } else { 0.0 };
        let done = ((half + 0.5 * p.fraction()) * TRIAL_STEPS as f64) as u64;
        self.trial.set_position(done);
        self.trial.set_message(describe(p));
        if let Some(b) = &self.batch {
            b.set_position(self.index as u64 * TRIAL_STEPS + done);
        }
    }

    /// Prints `line` above the bars (plainly when they are hidden).
    pub fn say(&self, line: &str) {
        if self.multi.is_hidden() {
            note!("{line}");
        } else {
            let _ = self.multi.println(line);
        }
    }

    /// Removes the bars from the terminal.
    pub fn finish(self) {
        self.trial.finish_and_clear();
        if let Some(b) = &self.batch {
            b.finish_and_clear();
        }
        let _ = self.multi.clear();
    }
}

/// The bar of the offline `teach` and `replay` commands: frame k of N with the
/// segment and the frame's time; nothing at all when stderr is no terminal (the
/// command's summary on stdout is its one line).
pub fn frames(len: usize) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::stderr());
    bar.set_style(style(
        "{bar:30} frame {pos}/{len}, {msg} [{elapsed_precise}, ETA {eta}]",
    ));
    bar
}
