//! # qualnav-files — one output discipline for every writer
//!
//! Every file qualnav writes (routes, images, CSVs, reports, recordings) goes through
//! [`write_atomic`], [`write_csv_atomic`] (serde records through the `csv` crate) or a
//! [`Staged`] file, so that:
//!
//! - only regular files are written: an output path that exists and is something else (a
//!   directory, a device such as `/dev/full`, a FIFO) is refused before anything is
//!   written, instead of being replaced by a rename;
//! - a symbolic link is followed deliberately: the file it points at is replaced and the
//!   link stays (the shell's `>` does the same);
//! - the bytes reach the disk before the name does (temporary file beside the target,
//!   `fsync`, rename), so an interrupted run leaves either the previous file or the
//!   complete new one, never a half-written file under the final name;
//! - the temporary file has a recognisable name ([`TEMP_MARKER`]) and is removed on every
//!   error path; [`remove_stale_temps`] clears those left by a process that was killed.

mod csv_table;
mod staged_dir;
mod temps;

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

pub use csv_table::{Fixed, csv_bytes, header_of, write_csv_atomic};
pub use staged_dir::StagedDir;
pub use temps::{remove_live_temps, remove_stale_temps};

/// Part of every temporary file's name: `.<target name>.qualnav-tmp.<pid>`.
pub const TEMP_MARKER: &str = ".qualnav-tmp.";

/// Why an output could not be written. Every variant names the path the user gave.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{path}: exists and is not a regular file ({kind}); give a file path")]
    NotRegular { path: PathBuf, kind: &'static str },
    #[error("{path}: names no file (it ends in `..`, `/` or is empty)")]
    NoFileName { path: PathBuf },
    #[error("{path}: exists and is not a directory; give a directory path")]
    NotADirectory { path: PathBuf },
    #[error("{path}: the directory {dir} does not exist")]
    NoDirectory { path: PathBuf, dir: PathBuf },
    #[error("{path}: cannot {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
}

impl WriteError {
    fn io<'a>(path: &'a Path, action: &'static str) -> impl FnOnce(std::io::Error) -> Self + 'a {
        move |source| WriteError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }
}

/// Writes `bytes` to `path` atomically (see the crate docs). The parent directory must
/// exist: a typo in a directory name is an error, not a new directory tree.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let mut staged = Staged::begin(path)?;
    staged
        .file()
        .write_all(bytes)
        .map_err(WriteError::io(path, "write"))?;
    staged.commit()
}

/// Creates `dir` and its missing parents, for writers that make subdirectories of a
/// [`StagedDir`]: refused once a signal handler is removing this process's temporaries,
/// so a staged directory just removed is never made again.
pub fn create_dir_all(dir: &Path) -> Result<(), WriteError> {
    temps::guarded(|_| std::fs::create_dir_all(dir)).map_err(WriteError::io(dir, "create it"))
}

/// Checks that `dir` is a directory that accepts new files, or does not exist yet but
/// could be created (its nearest existing ancestor is a writable directory).
pub fn check_writable_dir(dir: &Path) -> Result<(), WriteError> {
    let mut probe = dir.to_path_buf();
    loop {
        match std::fs::metadata(&probe) {
            Ok(meta) if meta.is_dir() => break,
            Ok(_) => return Err(WriteError::NotADirectory { path: probe }),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if !probe.pop() || probe.as_os_str().is_empty() {
                    probe = PathBuf::from(".");
                    break;
                }
            }
            Err(e) => return Err(WriteError::io(&probe, "inspect")(e)),
        }
    }
    let test = probe.join(format!(".write-test{TEMP_MARKER}{}", std::process::id()));
    // Created and removed in one guarded step, so a Ctrl-C cannot exit between the two.
    temps::guarded(|_| {
        OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&test)?;
        let _ = std::fs::remove_file(&test);
        Ok(())
    })
    .map_err(WriteError::io(dir, "create files in it"))
}

/// A temporary file beside its target, for writers that stream (encoders, recorders).
/// [`Staged::commit`] syncs it and renames it over the target; dropping it uncommitted
/// removes it.
#[derive(Debug)]
pub struct Staged {
    /// The path as the user gave it (for messages).
    given: PathBuf,
    /// Where the bytes go: `given`, or the file a symbolic link at `given` points at.
    target: PathBuf,
    tmp: PathBuf,
    file: Option<File>,
}

impl Staged {
    /// Creates the temporary file for `path` after checking that `path` may be written.
    pub fn begin(path: &Path) -> Result<Self, WriteError> {
        let given = path;
        let target = resolve(path)?;
        let name = target
            .file_name()
            .ok_or_else(|| WriteError::NoFileName {
                path: given.to_path_buf(),
            })?
            .to_string_lossy()
            .into_owned();
        let dir = parent_dir(&target);
        if !dir.is_dir() {
            return Err(WriteError::NoDirectory {
                path: given.to_path_buf(),
                dir: dir.to_path_buf(),
            });
        }
        let tmp = dir.join(format!(".{name}{TEMP_MARKER}{}", std::process::id()));
        let file = temps::guarded(|registry| {
            let file = OpenOptions::new()
                .write(true)
                .create(true)
                .truncate(true)
                .open(&tmp)?;
            registry.register(&tmp);
            Ok(file)
        })
        .map_err(WriteError::io(given, "create a temporary file beside it"))?;
        Ok(Staged {
            given: given.to_path_buf(),
            target,
            tmp,
            file: Some(file),
        })
    }

    /// The temporary file's path, for writers that open the file themselves.
    pub fn temp_path(&self) -> &Path {
        &self.tmp
    }

    /// The open temporary file.
    pub fn file(&mut self) -> &mut File {
        self.file
            .as_mut()
            .expect("the file is open until commit consumes the Staged")
    }

    /// Syncs the temporary file and renames it over the target.
    pub fn commit(mut self) -> Result<(), WriteError> {
        let given = self.given.clone();
        let file = self.file.take().expect("commit runs once");
        file.sync_all().map_err(WriteError::io(&given, "sync"))?;
        drop(file);
        // The target may have been replaced by something else since `begin`.
        resolve(&self.given)?;
        temps::guarded(|registry| {
            std::fs::rename(&self.tmp, &self.target)?;
            registry.unregister(&self.tmp);
            Ok(())
        })
        .map_err(WriteError::io(&given, "rename"))?;
        self.tmp = PathBuf::new();
        sync_dir(parent_dir(&self.target));
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            let _ = std::fs::remove_file(&self.tmp);
            temps::unregister(&self.tmp);
        }
    }
}

/// The file that writing `path` will replace: `path` itself, or what a symbolic link at
/// `path` points at. Refuses anything that exists and is not a regular file.
fn resolve(path: &Path) -> Result<PathBuf, WriteError> {
    if path.file_name().is_none() {
        return Err(WriteError::NoFileName {
            path: path.to_path_buf(),
        });
    }
    let mut target = path.to_path_buf();
    // Follow a chain of links by hand so a dangling link's target is still written.
    for _ in 0..40 {
        match std::fs::symlink_metadata(&target) {
            Ok(meta) if meta.file_type().is_symlink() => {
                let link = std::fs::read_link(&target).map_err(WriteError::io(path, "read"))?;
                target = parent_dir(&target).join(link);
            }
            Ok(meta) if meta.is_file() => return Ok(target),
            Ok(meta) => {
                return Err(WriteError::NotRegular {
                    path: path.to_path_buf(),
                    kind: kind_of(&meta.file_type(), "not a regular file"),
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(target),
            Err(e) => return Err(WriteError::io(path, "inspect")(e)),
        }
    }
    Err(WriteError::Io {
        path: path.to_path_buf(),
        action: "follow its symbolic links",
        source: std::io::Error::other("too many levels of symbolic links"),
    })
}

/// Makes a rename in `dir` durable. Not every filesystem supports syncing a directory,
/// and the renamed file is already in place, so a failure here is ignored.
fn sync_dir(dir: &Path) {
    if let Ok(dir) = File::open(dir) {
        let _ = dir.sync_all();
    }
}

fn parent_dir(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

fn kind_of(file_type: &std::fs::FileType, fallback: &'static str) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_char_device() {
            return "a character device";
        }
        if file_type.is_block_device() {
            return "a block device";
        }
        if file_type.is_fifo() {
            return "a named pipe";
        }
        if file_type.is_socket() {
            return "a socket";
        }
    }
    if file_type.is_dir() {
        return "a directory";
    }
    fallback
}

#[cfg(test)]
mod tests;
