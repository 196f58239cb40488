//! Writing to the terminal without panicking.
//!
//! `println!` panics when stdout is a closed pipe (`qualnav route inspect R | head -1`)
//! or a full device, even after the command's real work is done. Every line of results
//! goes through [`outln!`], which returns an error instead; `main` ends quietly with
//! exit 0 when the reader has gone ([`is_closed_pipe`]) and with a one-line error
//! otherwise. Progress and diagnostics go through [`note!`]: when stderr itself is
//! gone there is no one left to tell, so a failed write is dropped.

use std::fmt;
use std::io::Write;

/// stdout could not be written.
#[derive(Debug, thiserror::Error)]
#[error("cannot write to stdout: {0}")]
pub struct StdoutError(#[source] pub std::io::Error);

/// Writes one line of output to stdout.
pub fn write_line(args: fmt::Arguments) -> Result<(), StdoutError> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .map_err(StdoutError)
}

/// Writes to stderr, dropping the text if stderr cannot be written.
pub fn write_note(args: fmt::Arguments, newline: bool) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_fmt(args);
    if newline {
        let _ = err.write_all(b"\n");
    }
}

/// Flushes stdout at the end of a command, so a full disk is reported, not lost.
pub fn flush() -> Result<(), StdoutError> {
    std::io::stdout().lock().flush().map_err(StdoutError)
}

/// Whether `error` comes from a reader that closed its end of the pipe.
pub fn is_closed_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// `println!` that returns `Result<(), StdoutError>` instead of panicking.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::console::write_line(format_args!($($arg)*))
    };
}

/// `eprintln!` that never panics.
macro_rules! note {
    () => {
        $crate::console::write_note(format_args!(""), true)
    };
    ($($arg:tt)*) => {
        $crate::console::write_note(format_args!($($arg)*), true)
    };
}

/// `eprint!` that never panics (no newline: the robot's raw-terminal progress lines).
#[cfg(feature = "robot")]
macro_rules! note_raw {
    ($($arg:tt)*) => {
        $crate::console::write_note(format_args!($($arg)*), false)
    };
}

#[cfg(feature = "robot")]
pub(crate) use note_raw;
pub(crate) use {note, outln};
