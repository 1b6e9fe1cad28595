//! An indexed triangle mesh with welded vertices, per-vertex normals and
//! areas (what an elastic-foundation contact needs), bounding boxes and
//! rigid transforms.

use nalgebra::{Isometry3, Point3, Vector3};
use thiserror::Error;

/// Errors building or checking a mesh.
#[derive(Debug, Error, PartialEq)]
pub enum MeshError {
    /// The mesh has no triangles.
    #[error("mesh has no triangles")]
    Empty,
    /// A triangle refers to a vertex that does not exist.
    #[error("triangle {triangle} refers to vertex {index}, but the mesh has {count} vertices")]
    BadIndex {
        /// Triangle number.
        triangle: usize,
        /// Offending vertex index.
        index: u32,
        /// Number of vertices.
        count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate {value}")]
    NonFinite {
        /// Vertex number.
        vertex: usize,
        /// The bad value.
        value: f64,
    },
}

/// Axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vector3<f64>,
    /// Maximum corner.
    pub max: Vector3<f64>,
}

impl Aabb {
    /// The empty box (grows with [`Aabb::grow`]).
    pub fn empty() -> Self {
        Aabb {
            min: Vector3::repeat(f64::INFINITY),
            max: Vector3::repeat(f64::NEG_INFINITY),
        }
    }
    /// Grow to contain `p`.
    pub fn grow(&mut self, p: &Vector3<f64>) {
        self.min = self.min.inf(p);
        self.max = self.max.sup(p);
    }
    /// Size along each axis.
    pub fn extent(&self) -> Vector3<f64> {
        self.max - self.min
    }
    /// Centre of the box.
    pub fn centre(&self) -> Vector3<f64> {
        (self.min + self.max) * 0.5
    }
}

/// An indexed triangle mesh. Triangles are counter-clockwise seen from the
/// side their normal points to (for a contact surface: towards the other
/// body).
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    /// Vertex positions.
    pub vertices: Vec<Vector3<f64>>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Build and validate a mesh.
    pub fn new(vertices: Vec<Vector3<f64>>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        for (i, v) in vertices.iter().enumerate() {
            if let Some(value) = v.iter().copied().find(|c| !c.is_finite()) {
                return Err(MeshError::NonFinite { vertex: i, value });
            }
        }
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&index) = tri.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(MeshError::BadIndex {
                    triangle: t,
                    index,
                    count: vertices.len(),
                });
            }
        }
        Ok(TriMesh { vertices, triangles })
    }

    /// Build from a triangle soup (three corners per triangle, as in STL),
    /// welding corners closer than `tol` into shared vertices.
    pub fn from_soup(corners: &[[Vector3<f64>; 3]], tol: f64) -> Result<Self, MeshError> {
        use std::collections::HashMap;
        let inv = 1.0 / tol.max(1e-12);
        let mut map: HashMap<(i64, i64, i64), u32> = HashMap::new();
        let mut vertices = Vec::new();
        let mut triangles = Vec::with_capacity(corners.len());
        for tri in corners {
            let mut idx = [0u32; 3];
            for (k, p) in tri.iter().enumerate() {
                if let Some(value) = p.iter().copied().find(|c| !c.is_finite()) {
                    return Err(MeshError::NonFinite {
                        vertex: vertices.len(),
                        value,
                    });
                }
                let key = (
                    (p.x * inv).round() as i64,
                    (p.y * inv).round() as i64,
                    (p.z * inv).round() as i64,
                );
                idx[k] = *map.entry(key).or_insert_with(|| {
                    vertices.push(*p);
                    (vertices.len() - 1) as u32
                });
            }
            if idx[0] != idx[1] && idx[1] != idx[2] && idx[0] != idx[2] {
                triangles.push(idx);
            }
        }
        TriMesh::new(vertices, triangles)
    }

    /// Corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [Vector3<f64>; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.vertices[a as usize],
            self.vertices[b as usize],
            self.vertices[c as usize],
        ]
    }

    /// Unit normal of triangle `t` (zero for a degenerate one).
    pub fn face_normal(&self, t: usize) -> Vector3<f64> {
        let [a, b, c] = self.corners(t);
        (b - a)
            .cross(&(c - a))
            .try_normalize(1e-300)
            .unwrap_or_else(Vector3::zeros)
    }

    /// Area of triangle `t`.
    pub fn face_area(&self, t: usize) -> f64 {
        let [a, b, c] = self.corners(t);
        0.5 * (b - a).cross(&(c - a)).norm()
    }

    /// Total area.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len()).map(|t| self.face_area(t)).sum()
    }

    /// Bounding box.
    pub fn aabb(&self) -> Aabb {
        let mut b = Aabb::empty();
        for v in &self.vertices {
            b.grow(v);
        }
        b
    }

    /// Per-vertex area: a third of the area of each incident triangle, so
    /// the vertex areas sum to the mesh area.
    pub fn vertex_areas(&self) -> Vec<f64> {
        let mut a = vec![0.0; self.vertices.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let third = self.face_area(t) / 3.0;
            for &i in tri {
                a[i as usize] += third;
            }
        }
        a
    }

    /// Area-weighted vertex normals (unit).
    pub fn vertex_normals(&self) -> Vec<Vector3<f64>> {
        let mut n = vec![Vector3::zeros(); self.vertices.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let [a, b, c] = self.corners(t);
            let w = (b - a).cross(&(c - a));
            for &i in tri {
                n[i as usize] += w;
            }
        }
        n.into_iter()
            .map(|v| v.try_normalize(1e-300).unwrap_or_else(Vector3::zeros))
            .collect()
    }

    /// Mean edge length.
    pub fn mean_edge(&self) -> f64 {
        let mut s = 0.0;
        for t in 0..self.triangles.len() {
            let [a, b, c] = self.corners(t);
            s += (b - a).norm() + (c - b).norm() + (a - c).norm();
        }
        s / (3 * self.triangles.len()) as f64
    }

    /// Apply a rigid transform (translation in the mesh's units).
    pub fn transform(&mut self, iso: &Isometry3<f64>) {
        for v in &mut self.vertices {
            *v = (iso * Point3::from(*v)).coords;
        }
    }

    /// Map every vertex through `f` (e.g. an axis permutation with a
    /// change of units). If `f` mirrors space, pass `mirror = true` so the
    /// winding is reversed and the normals keep their side.
    pub fn map_vertices(&mut self, f: impl Fn(&Vector3<f64>) -> Vector3<f64>, mirror: bool) {
        for v in &mut self.vertices {
            *v = f(v);
        }
        if mirror {
            self.flip();
        }
    }

    /// Reverse every triangle's winding (flips the normals).
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }

    /// Make the normals at the vertex extreme along `axis` point along
    /// `towards` (flipping the whole mesh if needed). Returns whether it
    /// flipped. Use on an open contact surface whose STL winding is unknown:
    /// e.g. the femur's most distal vertex must have a distal normal.
    pub fn orient_at_extreme(&mut self, axis: &Vector3<f64>, towards: &Vector3<f64>) -> bool {
        let Some((imin, _)) = self
            .vertices
            .iter()
            .enumerate()
            .map(|(i, v)| (i, v.dot(axis)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
        else {
            return false;
        };
        let normals = self.vertex_normals();
        if normals[imin].dot(towards) < 0.0 {
            self.flip();
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weld_and_areas() {
        let a = Vector3::new(0.0, 0.0, 0.0);
        let b = Vector3::new(1.0, 0.0, 0.0);
        let c = Vector3::new(1.0, 1.0, 0.0);
        let d = Vector3::new(0.0, 1.0, 0.0);
        let m = TriMesh::from_soup(&[[a, b, c], [a, c, d]], 1e-9).unwrap();
        assert_eq!(m.vertices.len(), 4);
        assert!((m.area() - 1.0).abs() < 1e-12);
        assert!((m.vertex_areas().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!((m.vertex_normals()[0] - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn bad_index_is_an_error() {
        let e = TriMesh::new(vec![Vector3::zeros()], vec![[0, 1, 2]]).unwrap_err();
        assert!(matches!(e, MeshError::BadIndex { index: 1, .. }));
        assert_eq!(TriMesh::new(vec![], vec![]).unwrap_err(), MeshError::Empty);
    }
}
