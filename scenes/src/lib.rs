//! Scene descriptions for the qualnav simulator: worlds as TOML, procedural textures,
//! validation.
//!
//! A world file (`scenes/*.toml`) lists ground (`[[plane]]`, `[[ramp]]`,
//! `[[heightfield]]`), static objects (`[[box]]`, `[[cylinder]]`, `[[billboard]]`,
//! `[[mesh]]`, `[[foliage]]`), moving occluders (`[[occluder]]`), `[lighting]` and `[sky]`; see
//! [`model`] for every field. Units: metres, degrees, seconds; z up, yaw CCW about +z
//! from +x. Loading rejects unknown fields and bad values with an error naming the
//! file, the line and the field.
//!
//! The worlds stand for the places of the paper's trials (Chen & Birchfield, §V).

pub mod bounds;
pub mod coplanar;
pub mod exact;
pub mod foliage;
pub mod mesh;
pub mod model;
pub mod texture;
pub mod toml_locate;
mod validate;
pub mod weather;

use std::path::{Path, PathBuf};

pub use foliage::Foliage;
pub use model::*;
pub use texture::TextureName;
use thiserror::Error;
pub use weather::*;

/// Why a scene could not be loaded.
#[derive(Debug, Error)]
pub enum SceneError {
    #[error("cannot read scene file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The file is not valid TOML, or a field is unknown, missing or of the wrong type.
    #[error("{}:{line}: {field}: {message}", file.display())]
    Parse {
        file: PathBuf,
        line: usize,
        /// Dotted path of the offending field (`box[2].material.texture`), or `(file)`.
        field: String,
        message: String,
    },
    /// The file parses but a value is out of range or inconsistent.
    #[error("{}:{line}: {field}: {message}", file.display())]
    Invalid {
        file: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
    /// A file the scene refers to (image, mesh) is missing or unreadable.
    #[error("{}:{line}: {field}: {message}", file.display())]
    Asset {
        file: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
}

impl SceneError {
    /// The line (1-based) in the scene file the error points at, when there is one.
    pub fn line(&self) -> Option<usize> {
        match self {
            SceneError::Io { .. } => None,
            SceneError::Parse { line, .. }
            | SceneError::Invalid { line, .. }
            | SceneError::Asset { line, .. } => Some(*line),
        }
    }

    /// The field the error names, when there is one.
    pub fn field(&self) -> Option<&str> {
        match self {
            SceneError::Io { .. } => None,
            SceneError::Parse { field, .. }
            | SceneError::Invalid { field, .. }
            | SceneError::Asset { field, .. } => Some(field),
        }
    }
}

impl Scene {
    /// Loads and validates a world file; relative asset paths resolve against its
    /// directory.
    pub fn load(path: impl AsRef<Path>) -> Result<Scene, SceneError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Self::parse(&text, path, base)
    }

    /// Parses and validates a world given as a string; relative asset paths resolve
    /// against the current directory. Errors name the file as `<string>`.
    pub fn from_toml_str(text: &str) -> Result<Scene, SceneError> {
        Self::parse(text, Path::new("<string>"), PathBuf::new())
    }

    /// Parses `text` as if read from `file`, resolving assets against `base_dir`.
    pub fn parse(text: &str, file: &Path, base_dir: PathBuf) -> Result<Scene, SceneError> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| {
            let (line, field) = toml_locate::parse_error_at(text, &e);
            SceneError::Parse {
                file: file.to_path_buf(),
                line,
                field,
                message: e.message().trim().to_string(),
            }
        })?;
        scene.base_dir = base_dir;
        validate::validate(&scene, text, file)?;
        // Last, every number against what its unit allows; the checks above give the
        // more specific messages first.
        if let Ok(doc) = toml::de::DeTable::parse(text) {
            bounds::check_numbers(doc.get_ref()).map_err(|b| SceneError::Invalid {
                file: file.to_path_buf(),
                line: toml_locate::line_of(text, b.offset),
                field: b.field,
                message: b.message,
            })?;
        }
        Ok(scene)
    }

    /// Resolves a path from the scene file against its directory.
    pub fn resolve(&self, relative: &Path) -> PathBuf {
        if relative.is_absolute() {
            relative.to_path_buf()
        } else {
            self.base_dir.join(relative)
        }
    }

    /// Total number of static objects (boxes, cylinders, billboards, meshes, foliage
    /// clumps).
    pub fn object_count(&self) -> usize {
        self.boxes.len()
            + self.cylinders.len()
            + self.billboards.len()
            + self.meshes.len()
            + self.foliage.len()
    }
}
