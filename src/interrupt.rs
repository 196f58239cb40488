//! Ctrl-C and SIGTERM while a command writes its outputs.
//!
//! Outputs are written to temporary files and directories beside their targets and
//! renamed into place when complete (`qualnav-files`). On a signal the handler removes
//! every temporary still open, so an interrupted command leaves the previous results
//! or nothing, never a `.qualnav-tmp` file; then it exits with 130 as shells expect.
//! (A `kill -9` cannot be caught: the next run into the same directory removes what it
//! left.) Robot commands install their own handler, which stops the robot first.

use crate::console::note;

/// Installs the handler; a second call, or one after the robot's, changes nothing.
pub fn remove_temporaries_on_signal() {
    let _ = ctrlc::set_handler(|| {
        let removed = qualnav_files::remove_live_temps();
        note!("interrupted: {removed} unfinished output(s) removed");
        std::process::exit(130);
    });
}
