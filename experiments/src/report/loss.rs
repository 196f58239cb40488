//! How a lost replay was lost, read from its decision log: in which segment, whether
//! its features fell away while it drove (the stop of §III-B) or its segment's start was
//! never found, how many it still tracked, and how long it stood looking. A lost trial's
//! summary says this in a sentence, so a reader sees the paper's reasons for failure
//! (§V: too few features at dusk or at a bare corner) without opening the CSV.

use qualnav::replay::ReplayState;

use crate::runner::DecisionRow;

/// How the replay was lost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LossAccount {
    /// The segment it was lost in (0-based, as in `decisions.csv`).
    pub segment: usize,
    /// That segment's stored features.
    pub stored: usize,
    /// Features tracked on the last frame it drove in that segment before its final stop;
    /// `None` when it never drove in it (the segment's start was not found).
    pub tracked_before_stop: Option<usize>,
    /// How long it stood stopped, looking, before it gave up, seconds.
    pub stopped_s: f64,
}

// `DecisionRow::state` holds `ReplayState::as_str`.
const DRIVING: &str = ReplayState::Driving.as_str();
const STOPPED: &str = ReplayState::OccludedStopped.as_str();
const LOST: &str = ReplayState::Lost.as_str();

/// The account of a replay whose last decision is `lost`; `None` for any other.
pub fn loss_account(decisions: &[DecisionRow]) -> Option<LossAccount> {
    let last = decisions.last().filter(|d| d.state == LOST)?;
    let first_stopped = decisions
        .iter()
        .rposition(|d| d.state != STOPPED && d.state != LOST)
        .map_or(0, |i| i + 1);
    let tracked_before_stop = first_stopped
        .checked_sub(1)
        .map(|i| &decisions[i])
        .filter(|d| d.segment == last.segment && d.state == DRIVING)
        .map(|d| d.tracked);
    Some(LossAccount {
        segment: last.segment,
        stored: last.stored,
        tracked_before_stop,
        stopped_s: last.time_s - decisions[first_stopped].time_s,
    })
}

impl LossAccount {
    /// One sentence for the trial's summary; `segments` is the route's count.
    pub fn sentence(&self, segments: usize) -> String {
        let place = format!(
            "in segment {} of {segments} (0-based, as in `decisions.csv`)",
            self.segment
        );
        match self.tracked_before_stop {
            Some(tracked) => format!(
                "**Lost** {place}: it was driving on {tracked} of the segment's {} stored \
                 features when they fell away, stopped (§III-B), and did not find enough of \
                 them again in {:.1} s.",
                self.stored, self.stopped_s
            ),
            None => format!(
                "**Lost** {place}, at its start: too few of the segment's {} stored features \
                 were found there, and not enough in {:.1} s stopped.",
                self.stored, self.stopped_s
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(frame: u64, segment: usize, state: &'static str, tracked: usize) -> DecisionRow {
        DecisionRow {
            frame,
            time_s: frame as f64 * 0.5,
            segment,
            state,
            command: "stop",
            n_left: 0,
            n_right: 0,
            tracked,
            stored: 12,
            mse_px2: None,
            milestone_frame: None,
            features: Vec::new(),
        }
    }

    #[test]
    fn features_falling_away_while_driving_are_told_with_the_count_before() {
        let log = [
            row(0, 3, DRIVING, 9),
            // An earlier stop it recovered from does not count.
            row(1, 3, STOPPED, 0),
            row(2, 3, DRIVING, 7),
            row(3, 3, DRIVING, 5),
            row(4, 3, STOPPED, 0),
            row(5, 3, STOPPED, 0),
            row(8, 3, LOST, 0),
        ];
        let a = loss_account(&log).unwrap();
        assert_eq!(a.segment, 3);
        assert_eq!(a.stored, 12);
        assert_eq!(a.tracked_before_stop, Some(5));
        assert!((a.stopped_s - 2.0).abs() < 1e-9);
        let s = a.sentence(10);
        assert!(
            s.contains("segment 3 of 10") && s.contains("driving on 5 of"),
            "{s}"
        );
    }

    #[test]
    fn a_start_not_found_is_told_as_such() {
        let log = [
            row(0, 3, DRIVING, 9),
            row(1, 4, STOPPED, 0),
            row(2, 4, LOST, 0),
        ];
        let a = loss_account(&log).unwrap();
        assert_eq!((a.segment, a.tracked_before_stop), (4, None));
        assert!(a.sentence(10).contains("at its start"));
        // Lost on its very first frame: nothing drove at all.
        let a = loss_account(&[row(0, 0, STOPPED, 0), row(1, 0, LOST, 0)]).unwrap();
        assert_eq!((a.segment, a.tracked_before_stop), (0, None));
    }

    #[test]
    fn only_a_lost_replay_has_an_account() {
        assert_eq!(loss_account(&[]), None);
        assert_eq!(loss_account(&[row(0, 0, DRIVING, 9)]), None);
        assert_eq!(
            loss_account(&[row(0, 0, ReplayState::Finished.as_str(), 9)]),
            None
        );
        // Timed out while stopped: not lost.
        assert_eq!(loss_account(&[row(0, 0, STOPPED, 0)]), None);
    }
}
