//! STL import, binary and ASCII, into a welded [`TriMesh`].
//!
//! Binary is recognised by its size (84 + 50·n bytes for the n triangles
//! its header announces); anything else starting with `solid` is parsed as
//! ASCII. Every malformed input is an [`StlError`], never a panic.

use super::trimesh::{MeshError, TriMesh};
use nalgebra::Vector3;
use std::path::Path;
use thiserror::Error;

/// Errors reading an STL file.
#[derive(Debug, Error)]
pub enum StlError {
    /// The file could not be read.
    #[error("cannot read STL file {path}: {source}")]
    Io {
        /// The path.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Shorter than a binary header and not ASCII.
    #[error("STL data of {len} bytes is neither binary (needs at least 84 bytes) nor ASCII")]
    TooShort {
        /// Length in bytes.
        len: usize,
    },
    /// Binary size does not match the triangle count.
    #[error("binary STL announces {count} triangles ({expected} bytes) but has {len} bytes")]
    SizeMismatch {
        /// Announced triangle count.
        count: u32,
        /// Expected length.
        expected: usize,
        /// Actual length.
        len: usize,
    },
    /// A malformed ASCII line.
    #[error("ASCII STL line {line}: {what}")]
    Ascii {
        /// 1-based line number.
        line: usize,
        /// What was wrong.
        what: String,
    },
    /// The triangles do not make a valid mesh.
    #[error("STL mesh is invalid: {0}")]
    Mesh(#[from] MeshError),
    /// The scale factor is not a positive finite number.
    #[error("STL scale factor {0} must be positive and finite")]
    BadScale(f64),
}

/// Read an STL file, multiplying coordinates by `scale` (1000 for a file in
/// metres to get millimetres) and welding coincident corners.
pub fn read_stl(path: impl AsRef<Path>, scale: f64) -> Result<TriMesh, StlError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| StlError::Io {
        path: path.display().to_string(),
        source,
    })?;
    read_stl_bytes(&bytes, scale)
}

/// Parse STL data from memory (see [`read_stl`]).
pub fn read_stl_bytes(bytes: &[u8], scale: f64) -> Result<TriMesh, StlError> {
    if !(scale.is_finite() && scale > 0.0) {
        return Err(StlError::BadScale(scale));
    }
    let soup = if bytes.len() >= 84 {
        let count = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]);
        let expected = 84usize.saturating_add((count as usize).saturating_mul(50));
        if expected == bytes.len() {
            parse_binary(bytes, count as usize, scale)
        } else if bytes.starts_with(b"solid") {
            parse_ascii(bytes, scale)?
        } else {
            return Err(StlError::SizeMismatch {
                count,
                expected,
                len: bytes.len(),
            });
        }
    } else if bytes.starts_with(b"solid") {
        parse_ascii(bytes, scale)?
    } else {
        return Err(StlError::TooShort { len: bytes.len() });
    };
    // Weld at a micrometre-scale tolerance relative to the units in use.
    let tol = 1e-6 * scale;
    Ok(TriMesh::from_soup(&soup, tol)?)
}

fn parse_binary(bytes: &[u8], count: usize, scale: f64) -> Vec<[Vector3<f64>; 3]> {
    let f = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    (0..count)
        .map(|i| {
            let o = 84 + 50 * i + 12;
            let v = |k: usize| {
                let b = o + 12 * k;
                Vector3::new(f(b) as f64, f(b + 4) as f64, f(b + 8) as f64) * scale
            };
            [v(0), v(1), v(2)]
        })
        .collect()
}

fn parse_ascii(bytes: &[u8], scale: f64) -> Result<Vec<[Vector3<f64>; 3]>, StlError> {
    let text = std::str::from_utf8(bytes).map_err(|e| StlError::Ascii {
        line: 0,
        what: format!("not UTF-8: {e}"),
    })?;
    let mut soup = Vec::new();
    let mut corners: Vec<Vector3<f64>> = Vec::with_capacity(3);
    let mut in_loop = false;
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let mut words = raw.split_whitespace();
        match words.next() {
            Some("vertex") => {
                if !in_loop {
                    return Err(StlError::Ascii {
                        line,
                        what: "vertex outside an outer loop".into(),
                    });
                }
                let mut c = [0.0; 3];
                for slot in &mut c {
                    let w = words.next().ok_or_else(|| StlError::Ascii {
                        line,
                        what: "vertex needs three coordinates".into(),
                    })?;
                    *slot = w.parse::<f64>().map_err(|_| StlError::Ascii {
                        line,
                        what: format!("bad coordinate {w:?}"),
                    })?;
                }
                corners.push(Vector3::new(c[0], c[1], c[2]) * scale);
            }
            Some("outer") => {
                in_loop = true;
                corners.clear();
            }
            Some("endloop") => {
                if corners.len() != 3 {
                    return Err(StlError::Ascii {
                        line,
                        what: format!("facet has {} vertices, expected 3", corners.len()),
                    });
                }
                soup.push([corners[0], corners[1], corners[2]]);
                in_loop = false;
            }
            _ => {}
        }
    }
    if in_loop {
        return Err(StlError::Ascii {
            line: text.lines().count(),
            what: "unterminated outer loop".into(),
        });
    }
    Ok(soup)
}
