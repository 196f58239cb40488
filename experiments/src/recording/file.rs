//! The recording's file: a hidden temporary beside the destination while the encoder
//! writes, checked for the stream footer and renamed into place when it has finished.

use std::path::{Path, PathBuf};

use qualnav_files::Staged;
use rerun::external::re_log_encoding::RRD_FOURCC;

use super::RecordingError;

/// The temporary file a recording to `path` is written to before the rename. The
/// directory must exist: a mistyped `--rerun` path is refused before the trial runs
/// rather than creating directories nobody asked for.
pub(super) fn begin(path: &Path) -> Result<Staged, RecordingError> {
    // `out/` would name the file `out` in the current directory.
    if path.as_os_str().to_string_lossy().ends_with('/') {
        return Err(RecordingError::File {
            path: path.to_path_buf(),
            message: "not a file name (expected e.g. out/trial.rrd)".into(),
        });
    }
    Ok(Staged::begin(path)?)
}

/// Renames the encoder's finished file into place at `path` once its footer is there.
pub(super) fn finish(path: PathBuf, staged: Staged) -> Result<PathBuf, RecordingError> {
    check_complete(staged.temp_path()).map_err(|message| RecordingError::File {
        path: path.clone(),
        message,
    })?;
    staged.commit()?;
    Ok(path)
}

/// A finished `.rrd` starts with the stream header's FourCC and ends with the stream
/// footer (`RRF2` `FOOT` and the footer count, the last 12 bytes); the encoder writes
/// the footer last, so a file cut short lacks it.
pub fn check_complete(path: &Path) -> Result<(), String> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = f.metadata().map_err(|e| e.to_string())?.len();
    if len < 24 {
        return Err(format!("only {len} bytes: not a finished Rerun recording"));
    }
    let mut head = [0u8; 4];
    f.read_exact(&mut head).map_err(|e| e.to_string())?;
    let mut tail = [0u8; 12];
    f.seek(SeekFrom::End(-12)).map_err(|e| e.to_string())?;
    f.read_exact(&mut tail).map_err(|e| e.to_string())?;
    if head != RRD_FOURCC {
        return Err(format!("starts with {head:?}, not a Rerun stream header"));
    }
    if tail[0..4] != RRD_FOURCC || &tail[4..8] != b"FOOT" {
        return Err("no stream footer: the Rerun encoder did not finish the file".into());
    }
    Ok(())
}
