//! Triangle meshes from Wavefront OBJ files (`v`, `vt`, `f`; polygons fanned into
//! triangles). Enough for users' own props; everything else in a world is built from
//! primitives.

use std::path::Path;

use thiserror::Error;

/// Why an OBJ file could not be read.
#[derive(Debug, Error)]
pub enum MeshError {
    #[error("cannot read mesh {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("mesh {path}:{line}: {message}")]
    Syntax {
        path: String,
        line: usize,
        message: String,
    },
}

/// A triangle soup with optional texture coordinates, in the file's coordinates.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions `[x, y, z]`.
    pub positions: Vec<[f64; 3]>,
    /// Texture coordinates per vertex (0 when the file has none).
    pub uvs: Vec<[f64; 2]>,
    /// Triangles as indices into `positions`/`uvs`, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// Reads an OBJ file.
pub fn load_obj(path: &Path) -> Result<TriMesh, MeshError> {
    let text = std::fs::read_to_string(path).map_err(|source| MeshError::Io {
        path: path.display().to_string(),
        source,
    })?;
    parse_obj(&text).map_err(|(line, message)| MeshError::Syntax {
        path: path.display().to_string(),
        line,
        message,
    })
}

/// Parses OBJ text; errors are `(line, message)`.
pub fn parse_obj(text: &str) -> Result<TriMesh, (usize, String)> {
    let mut file_pos: Vec<[f64; 3]> = Vec::new();
    let mut file_uv: Vec<[f64; 2]> = Vec::new();
    let mut mesh = TriMesh::default();
    // Vertices are unique per (position, uv) pair.
    let mut map = std::collections::HashMap::new();
    for (n, raw) in text.lines().enumerate() {
        let line_no = n + 1;
        let line = raw.split('#').next().unwrap_or("").trim();
        let mut words = line.split_whitespace();
        let Some(tag) = words.next() else { continue };
        let nums =
            |words: std::str::SplitWhitespace, want: usize| -> Result<Vec<f64>, (usize, String)> {
                let v: Result<Vec<f64>, _> = words.take(want).map(str::parse::<f64>).collect();
                match v {
                    Ok(v) if v.len() == want && v.iter().all(|x| x.is_finite()) => Ok(v),
                    _ => Err((line_no, format!("expected {want} numbers after `{tag}`"))),
                }
            };
        match tag {
            "v" => {
                let v = nums(words, 3)?;
                file_pos.push([v[0], v[1], v[2]]);
            }
            "vt" => {
                let v = nums(words, 2)?;
                file_uv.push([v[0], v[1]]);
            }
            "f" => {
                let mut corner = Vec::new();
                for w in words {
                    let mut parts = w.split('/');
                    let resolve =
                        |s: Option<&str>, len: usize| -> Result<Option<usize>, (usize, String)> {
                            match s {
                                None | Some("") => Ok(None),
                                Some(s) => {
                                    let i: i64 = s
                                        .parse()
                                        .map_err(|_| (line_no, format!("bad index `{s}`")))?;
                                    let idx = if i > 0 { i - 1 } else { len as i64 + i };
                                    if idx < 0 || idx as usize >= len {
                                        return Err((line_no, format!("index {i} out of range")));
                                    }
                                    Ok(Some(idx as usize))
                                }
                            }
                        };
                    let vi = resolve(parts.next(), file_pos.len())?
                        .ok_or((line_no, "face corner without a vertex".to_string()))?;
                    let ti = resolve(parts.next(), file_uv.len())?;
                    let key = (vi, ti);
                    let next = mesh.positions.len() as u32;
                    let id = *map.entry(key).or_insert_with(|| {
                        mesh.positions.push(file_pos[vi]);
                        mesh.uvs.push(ti.map_or([0.0, 0.0], |t| file_uv[t]));
                        next
                    });
                    corner.push(id);
                }
                if corner.len() < 3 {
                    return Err((line_no, "a face needs at least 3 corners".to_string()));
                }
                for k in 1..corner.len() - 1 {
                    mesh.triangles.push([corner[0], corner[k], corner[k + 1]]);
                }
            }
            // Normals, groups, materials and smoothing are not used.
            _ => {}
        }
    }
    if mesh.triangles.is_empty() {
        return Err((0, "no faces".to_string()));
    }
    Ok(mesh)
}
