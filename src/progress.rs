//! Progress on stderr for the long commands (`batch`, `run`, `sweep`, `teach`,
//! `replay`): `indicatif` bars when stderr is a terminal. Elsewhere (CI logs, pipes,
//! files) the bars are hidden and only the lines a command says get out — one per trial
//! or run — so logs stay short. Results go to stdout and files, never here.

use std::sync::Mutex;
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

/// The bars of `batch` and `run`: with several trials, one for the batch (trials done of
/// N, its ETA from the trials done and the running ones' progress) and one per trial now
/// running — `batch --jobs` of them at once — with its phase, segment, frame, simulated
/// time and ETA. Workers share it: every method takes `&self`.
pub struct TrialBars {
    multi: MultiProgress,
    batch: Option<ProgressBar>,
    slots: Vec<ProgressBar>,
    count: usize,
    state: Mutex<BatchState>,
}

/// Where the batch stands, in steps (thousandths of a trial).
struct BatchState {
    finished: usize,
    /// The running trial's steps done, per slot (None when the slot is idle).
    running: Vec<Option<u64>>,
}

impl TrialBars {
    /// Bars for `count` trials run `slots` at a time.
    pub fn new(count: usize, slots: usize) -> Self {
        let slots = slots.max(1);
        let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
        let batch = (count > 1).then(|| {
            let bar = multi.add(ProgressBar::new(count as u64 * TRIAL_STEPS));
            bar.set_style(style(
                "{bar:30} trials {msg} [{elapsed_precise}, ETA {eta}]",
            ));
            bar
        });
        let slots = (0..slots)
            .map(|_| {
                let bar = multi.add(ProgressBar::new(TRIAL_STEPS));
                bar.set_style(style("{bar:30} {prefix}: {msg} [ETA {eta}]"));
                bar.enable_steady_tick(Duration::from_millis(500));
                bar
            })
            .collect::<Vec<_>>();
        let state = Mutex::new(BatchState {
            finished: 0,
            running: vec![None; slots.len()],
        });
        TrialBars {
            multi,
            batch,
            slots,
            count,
            state,
        }
    }

    /// A trial starts in `slot`; `label` names it.
    pub fn start(&self, slot: usize, label: &str) {
        let bar = &self.slots[slot];
        bar.set_prefix(label.to_string());
        bar.set_message("starting");
        bar.set_position(0);
        bar.reset_eta();
        self.set_batch(|s| s.running[slot] = Some(0));
    }

    /// A frame of the trial running in `slot`. Teaching and replay take about as long
    /// (the same path, similar speeds), so each is half the trial.
    pub fn update(&self, slot: usize, p: &Progress) {
        let bar = &self.slots[slot];
        if bar.is_hidden() {
            return;
        }
        let half = if p.phase == "replay" { 0.5 } else { 0.0 };
        let done = ((half + 0.5 * p.fraction()) * TRIAL_STEPS as f64) as u64;
        bar.set_position(done);
        bar.set_message(describe(p));
        self.set_batch(|s| s.running[slot] = Some(done));
    }

    /// The trial in `slot` is over (finished, lost or failed).
    pub fn done(&self, slot: usize) {
        self.slots[slot].set_message("done");
        self.set_batch(|s| {
            s.running[slot] = None;
            s.finished += 1;
        });
    }

    fn set_batch(&self, change: impl FnOnce(&mut BatchState)) {
        let Some(b) = &self.batch else { return };
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        change(&mut s);
        let running = s.running.iter().flatten().count();
        b.set_position(s.finished as u64 * TRIAL_STEPS + s.running.iter().flatten().sum::<u64>());
        b.set_message(format!(
            "{}/{} done, {running} running",
            s.finished, self.count
        ));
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
        for bar in &self.slots {
            bar.finish_and_clear();
        }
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
