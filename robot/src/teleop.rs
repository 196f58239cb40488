//! Teaching by hand (§IV-A, §V-A): the keyboard drives the robot at the teaching speeds
//! while the Teacher records. Terminals report key presses but, in general, not
//! releases, so the keys latch like a joystick held in place: ↑/W drives forward,
//! ↓/S backward (pressing the opposite direction first comes to a halt), ←/A and →/D
//! add a constant turn left or right (the opposite key straightens out), space stops,
//! Q, Esc or Ctrl-C ends teaching. The speeds are constant, as in the paper: 100 mm/s
//! and 4 °/s indoors by default.

use std::io::IsTerminal;
use std::time::Duration;

use crossterm::event::{self, Event, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use crossterm::terminal;
use qualnav::drive::Velocity;
use thiserror::Error;

use crate::safety::StopSignal;

/// The constant speeds a teaching run is driven at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TeachSpeeds {
    /// Forward speed while driving, m/s (paper indoors: 0.1; outdoors 0.75).
    pub forward_mps: f64,
    /// Turn rate while turning, °/s (paper indoors: 4; outdoors 6).
    pub turn_dps: f64,
}

impl Default for TeachSpeeds {
    fn default() -> Self {
        Self {
            forward_mps: 0.1,
            turn_dps: 4.0,
        }
    }
}

/// What a key asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyAction {
    Forward,
    Backward,
    Left,
    Right,
    Stop,
    Quit,
    Ignore,
}

/// Maps a key event to its action (arrow keys or WASD).
pub fn key_action(key: &KeyEvent) -> KeyAction {
    if key.kind == KeyEventKind::Release {
        return KeyAction::Ignore;
    }
    if key.modifiers.contains(KeyModifiers::CONTROL)
        && matches!(key.code, KeyCode::Char('c') | KeyCode::Char('C'))
    {
        return KeyAction::Quit;
    }
    match key.code {
        KeyCode::Up | KeyCode::Char('w') | KeyCode::Char('W') => KeyAction::Forward,
        KeyCode::Down | KeyCode::Char('s') | KeyCode::Char('S') => KeyAction::Backward,
        KeyCode::Left | KeyCode::Char('a') | KeyCode::Char('A') => KeyAction::Left,
        KeyCode::Right | KeyCode::Char('d') | KeyCode::Char('D') => KeyAction::Right,
        KeyCode::Char(' ') => KeyAction::Stop,
        KeyCode::Esc | KeyCode::Char('q') | KeyCode::Char('Q') => KeyAction::Quit,
        _ => KeyAction::Ignore,
    }
}

/// The latched command a teaching operator has set.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Teleop {
    speeds: TeachSpeeds,
    /// −1, 0 or +1: backward, halted, forward.
    drive: i8,
    /// −1, 0 or +1: right, straight, left.
    turn: i8,
}

impl Teleop {
    pub fn new(speeds: TeachSpeeds) -> Self {
        Self {
            speeds,
            drive: 0,
            turn: 0,
        }
    }

    /// Applies one action; returns false on Quit.
    pub fn apply(&mut self, action: KeyAction) -> bool {
        let step = |current: i8, toward: i8| if current == -toward { 0 } else { toward };
        match action {
            KeyAction::Forward => self.drive = step(self.drive, 1),
            KeyAction::Backward => self.drive = step(self.drive, -1),
            KeyAction::Left => self.turn = step(self.turn, 1),
            KeyAction::Right => self.turn = step(self.turn, -1),
            KeyAction::Stop => {
                self.drive = 0;
                self.turn = 0;
            }
            KeyAction::Quit => {
                self.drive = 0;
                self.turn = 0;
                return false;
            }
            KeyAction::Ignore => {}
        }
        true
    }

    pub fn velocity(&self) -> Velocity {
        Velocity {
            forward_mps: f64::from(self.drive) * self.speeds.forward_mps,
            turn_rate_dps: f64::from(self.turn) * self.speeds.turn_dps,
        }
    }
}

#[derive(Debug, Error)]
pub enum TeleopError {
    #[error("keyboard teaching needs an interactive terminal (stdin is not a TTY)")]
    NotATerminal,
    #[error("terminal: {0}")]
    Terminal(#[from] std::io::Error),
    #[error("the base refused a command: {0}")]
    Base(String),
}

/// Puts the terminal in raw mode (keys arrive one by one, Ctrl-C becomes a key) and
/// restores it when dropped, also during a panic.
pub struct RawMode(());

impl RawMode {
    pub fn enable() -> Result<RawMode, TeleopError> {
        if !std::io::stdin().is_terminal() {
            return Err(TeleopError::NotATerminal);
        }
        terminal::enable_raw_mode()?;
        Ok(RawMode(()))
    }
}

impl Drop for RawMode {
    fn drop(&mut self) {
        let _ = terminal::disable_raw_mode();
    }
}

/// Reads keys until Quit or until `stop` is raised by someone else, sending each new
/// command to `command`. Raises `stop` when the operator quits. Call with raw mode on.
pub fn run_keyboard(
    speeds: TeachSpeeds,
    stop: &StopSignal,
    mut command: impl FnMut(Velocity) -> Result<(), String>,
    mut on_change: impl FnMut(Velocity),
) -> Result<(), TeleopError> {
    let mut teleop = Teleop::new(speeds);
    let result = (|| {
        while !stop.is_raised() {
            if !event::poll(Duration::from_millis(50))? {
                continue;
            }
            if let Event::Key(key) = event::read()? {
                let action = key_action(&key);
                if action == KeyAction::Ignore {
                    continue;
                }
                let keep_going = teleop.apply(action);
                command(teleop.velocity()).map_err(TeleopError::Base)?;
                on_change(teleop.velocity());
                if !keep_going {
                    return Ok(());
                }
            }
        }
        Ok(())
    })();
    stop.raise();
    let _ = command(Velocity::STOP);
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(code: KeyCode) -> KeyEvent {
        KeyEvent::new(code, KeyModifiers::NONE)
    }

    #[test]
    fn arrows_and_wasd_map_to_the_same_actions() {
        assert_eq!(key_action(&key(KeyCode::Up)), KeyAction::Forward);
        assert_eq!(key_action(&key(KeyCode::Char('w'))), KeyAction::Forward);
        assert_eq!(key_action(&key(KeyCode::Down)), KeyAction::Backward);
        assert_eq!(key_action(&key(KeyCode::Char('S'))), KeyAction::Backward);
        assert_eq!(key_action(&key(KeyCode::Left)), KeyAction::Left);
        assert_eq!(key_action(&key(KeyCode::Char('a'))), KeyAction::Left);
        assert_eq!(key_action(&key(KeyCode::Right)), KeyAction::Right);
        assert_eq!(key_action(&key(KeyCode::Char('d'))), KeyAction::Right);
        assert_eq!(key_action(&key(KeyCode::Char(' '))), KeyAction::Stop);
        assert_eq!(key_action(&key(KeyCode::Esc)), KeyAction::Quit);
        assert_eq!(
            key_action(&KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL)),
            KeyAction::Quit
        );
        assert_eq!(key_action(&key(KeyCode::Char('x'))), KeyAction::Ignore);
    }

    #[test]
    fn keys_latch_at_the_teaching_speeds() {
        let mut t = Teleop::new(TeachSpeeds::default());
        assert_eq!(t.velocity(), Velocity::STOP);
        t.apply(KeyAction::Forward);
        assert_eq!(
            t.velocity(),
            Velocity {
                forward_mps: 0.1,
                turn_rate_dps: 0.0
            }
        );
        t.apply(KeyAction::Left);
        assert_eq!(t.velocity().turn_rate_dps, 4.0);
        // The opposite key straightens out before turning the other way.
        t.apply(KeyAction::Right);
        assert_eq!(t.velocity().turn_rate_dps, 0.0);
        t.apply(KeyAction::Right);
        assert_eq!(t.velocity().turn_rate_dps, -4.0);
        t.apply(KeyAction::Backward);
        assert_eq!(t.velocity().forward_mps, 0.0);
        t.apply(KeyAction::Stop);
        assert_eq!(t.velocity(), Velocity::STOP);
        t.apply(KeyAction::Forward);
        assert!(!t.apply(KeyAction::Quit));
        assert_eq!(t.velocity(), Velocity::STOP);
    }
}
