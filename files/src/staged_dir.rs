//! A run's output directory, all or nothing.

use std::path::{Path, PathBuf};

use crate::{TEMP_MARKER, WriteError, parent_dir, sync_dir, temps};

/// A directory of results built beside its target under a temporary name and moved into
/// place by [`StagedDir::commit`]. Until then the target keeps the previous complete
/// result (or stays absent); dropping an uncommitted `StagedDir` removes what was
/// written. Readers never see one run's files beside another's.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    tmp: PathBuf,
}

impl StagedDir {
    /// Creates the temporary directory for `target`, creating `target`'s parents if
    /// needed and clearing temporaries a killed run left beside it.
    pub fn begin(target: &Path) -> Result<Self, WriteError> {
        let name = target
            .file_name()
            .ok_or_else(|| WriteError::NoFileName {
                path: target.to_path_buf(),
            })?
            .to_string_lossy()
            .into_owned();
        if target.exists() && !target.is_dir() {
            return Err(WriteError::NotADirectory {
                path: target.to_path_buf(),
            });
        }
        let parent = parent_dir(target);
        std::fs::create_dir_all(parent).map_err(WriteError::io(target, "create its parent"))?;
        temps::remove_stale_temps(parent);
        let tmp = parent.join(format!(".{name}{TEMP_MARKER}{}", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)
                .map_err(WriteError::io(target, "clear an old temporary directory"))?;
        }
        temps::guarded(|registry| {
            std::fs::create_dir(&tmp)?;
            registry.register(&tmp);
            Ok(())
        })
        .map_err(WriteError::io(
            target,
            "create a temporary directory beside it",
        ))?;
        Ok(StagedDir {
            target: target.to_path_buf(),
            tmp,
        })
    }

    /// Where to write the results until [`StagedDir::commit`].
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Moves the results into place, replacing the previous ones. The previous
    /// directory is first renamed aside, so at every moment the target holds one
    /// complete run or nothing.
    pub fn commit(mut self) -> Result<(), WriteError> {
        let parent = parent_dir(&self.target).to_path_buf();
        let name = self.target.file_name().expect("checked in begin");
        let old = parent.join(format!(
            ".{}.old{TEMP_MARKER}{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        let had_previous = self.target.is_dir();
        // Both renames under the guard: a signal handler removing the temporary while
        // it is renamed could leave a half-emptied directory under the target's name.
        temps::guarded(|registry| {
            if had_previous {
                std::fs::rename(&self.target, &old)
                    .map_err(|e| io_context(e, "move the previous results aside"))?;
                registry.register(&old);
            }
            if let Err(e) = std::fs::rename(&self.tmp, &self.target) {
                if had_previous && std::fs::rename(&old, &self.target).is_ok() {
                    registry.unregister(&old);
                }
                return Err(io_context(e, "move the results into place"));
            }
            registry.unregister(&self.tmp);
            Ok(())
        })
        .map_err(WriteError::io(&self.target, "commit"))?;
        self.tmp = PathBuf::new();
        sync_dir(&parent);
        if had_previous {
            let _ = std::fs::remove_dir_all(&old);
            temps::unregister(&old);
        }
        Ok(())
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            let _ = std::fs::remove_dir_all(&self.tmp);
            temps::unregister(&self.tmp);
        }
    }
}

/// `error` with what was being done when it happened, for the one message a commit gives.
fn io_context(error: std::io::Error, action: &str) -> std::io::Error {
    std::io::Error::new(error.kind(), format!("{action}: {error}"))
}
