//! What a trial reports while it runs ([`Progress`], once a frame, from
//! `crate::runner`), and how far along that is, so a caller can show an estimate of
//! the time left without knowing how the runner works.

/// What the runner reports on every frame while it works (the CLI draws it as progress
/// bars on stderr). Plain numbers: the runner does not know how they are shown.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// `"teach"` or `"replay"`.
    pub phase: &'static str,
    pub frame: u64,
    /// Current segment (teach: segments cut so far).
    pub segment: usize,
    /// Segments in the route (replay only).
    pub segments: usize,
    pub sim_time_s: f64,
    pub sim_time_limit_s: f64,
    /// Simulated time the phase should take: teach, the path at the teaching speed
    /// with its turns in place; replay, how long teaching took.
    pub expected_s: f64,
}

impl Progress {
    /// How far the phase has come, 0..=1: teach by simulated time against
    /// [`Progress::expected_s`]; replay by milestones (segments) reached, which does not
    /// depend on the replay's speed.
    pub fn fraction(&self) -> f64 {
        let f = if self.phase == "replay" {
            self.segment as f64 / self.segments.max(1) as f64
        } else {
            self.sim_time_s / self.expected_s.max(1e-9)
        };
        f.clamp(0.0, 1.0)
    }
}

/// How long the simulated person takes to drive `waypoints_m`: each leg at
/// `forward_mps`, each change of heading turned in place at `turn_rate_dps`.
pub(crate) fn teach_duration_s(
    waypoints_m: &[[f64; 2]],
    forward_mps: f64,
    turn_rate_dps: f64,
) -> f64 {
    let legs: Vec<([f64; 2], f64)> = waypoints_m
        .windows(2)
        .map(|w| {
            let d = [w[1][0] - w[0][0], w[1][1] - w[0][1]];
            (d, d[1].atan2(d[0]))
        })
        .collect();
    let driving: f64 = legs.iter().map(|(d, _)| d[0].hypot(d[1])).sum::<f64>() / forward_mps;
    let turning_deg: f64 = legs
        .windows(2)
        .map(|p| {
            let turn = p[1].1 - p[0].1;
            let wrapped = (turn + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            wrapped.abs().to_degrees()
        })
        .sum();
    driving + turning_deg / turn_rate_dps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(phase: &'static str, segment: usize, sim_time_s: f64) -> Progress {
        Progress {
            phase,
            frame: 1,
            segment,
            segments: 10,
            sim_time_s,
            sim_time_limit_s: 100.0,
            expected_s: 20.0,
        }
    }

    #[test]
    fn teach_counts_time_and_replay_counts_milestones() {
        assert_eq!(at("teach", 3, 5.0).fraction(), 0.25);
        assert_eq!(at("teach", 3, 50.0).fraction(), 1.0);
        assert_eq!(at("replay", 4, 99.0).fraction(), 0.4);
    }

    #[test]
    fn teaching_an_l_takes_both_legs_and_the_quarter_turn() {
        let wp = [[0.0, 0.0], [2.0, 0.0], [2.0, 3.0]];
        let t = teach_duration_s(&wp, 0.5, 30.0);
        assert!((t - (10.0 + 3.0)).abs() < 1e-9, "{t}");
    }
}
