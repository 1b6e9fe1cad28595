//! Narrow-band signed-distance field of a triangle mesh on a regular grid,
//! sampled by trilinear interpolation (value and gradient).
//!
//! The sign comes from angle-weighted pseudo-normals (Bærentzen & Aanæs,
//! IEEE TVCG 11(3), 2005), so it is positive on the side the mesh normals
//! point to (outside the body) and negative inside, also near edges and
//! vertices. Exact distances are computed only within `band` of the surface;
//! everywhere else the field reads `+band` (no contact), which is all an
//! elastic-foundation contact with micrometre overclosures needs.

use super::geom::{Feature, closest_point_triangle};
use super::trimesh::TriMesh;
use nalgebra::Vector3;
use std::collections::HashMap;
use thiserror::Error;

/// Errors building a distance field.
#[derive(Debug, Error, PartialEq)]
pub enum SdfError {
    /// Grid spacing not positive and finite.
    #[error("SDF grid spacing {0} mm must be positive and finite")]
    BadSpacing(f64),
    /// Band not positive and finite.
    #[error("SDF band {0} mm must be positive and finite")]
    BadBand(f64),
    /// The grid would be too large.
    #[error("SDF grid of {cells} cells exceeds the limit of {limit}")]
    TooLarge {
        /// Requested cells.
        cells: usize,
        /// Limit.
        limit: usize,
    },
}

/// Maximum number of grid nodes (64 M).
const MAX_CELLS: usize = 64 << 20;

/// A sampled signed-distance field.
#[derive(Debug, Clone)]
pub struct SignedDistanceField {
    origin: Vector3<f64>,
    h: f64,
    inv_h: f64,
    n: [usize; 3],
    band: f64,
    /// Per node: signed distance and its gradient, interleaved for locality.
    nodes: Vec<[f32; 4]>,
    /// Per block of `COARSE`³ cells: the smallest node value of the block
    /// (its boundary nodes included), a lower bound of the trilinear field
    /// anywhere inside it.
    coarse: Vec<f32>,
    /// Blocks per axis.
    nc: [usize; 3],
}

/// Cells per axis of a [`SignedDistanceField`] lower-bound block.
const COARSE: usize = 4;

impl SignedDistanceField {
    /// Build the field of `mesh` with grid spacing `h` and an exact band of
    /// `band` either side of the surface (both in mesh units).
    pub fn from_mesh(mesh: &TriMesh, h: f64, band: f64) -> Result<Self, SdfError> {
        if !(h.is_finite() && h > 0.0) {
            return Err(SdfError::BadSpacing(h));
        }
        if !(band.is_finite() && band > 0.0) {
            return Err(SdfError::BadBand(band));
        }
        let bb = mesh.aabb();
        let pad = band + 2.0 * h;
        let origin = bb.min - Vector3::repeat(pad);
        let ext = bb.extent() + Vector3::repeat(2.0 * pad);
        let n = [
            (ext.x / h).ceil() as usize + 1,
            (ext.y / h).ceil() as usize + 1,
            (ext.z / h).ceil() as usize + 1,
        ];
        let cells = n[0].saturating_mul(n[1]).saturating_mul(n[2]);
        if cells > MAX_CELLS {
            return Err(SdfError::TooLarge {
                cells,
                limit: MAX_CELLS,
            });
        }
        let normals = PseudoNormals::new(mesh);
        let mut values = vec![band as f32; cells];
        let mut best = vec![f32::INFINITY; cells];
        let inv_h = 1.0 / h;
        for t in 0..mesh.triangles.len() {
            let [a, b, c] = mesh.corners(t);
            let lo = a.inf(&b).inf(&c) - Vector3::repeat(band);
            let hi = a.sup(&b).sup(&c) + Vector3::repeat(band);
            let i0 = idx_floor(lo, origin, inv_h, n);
            let i1 = idx_ceil(hi, origin, inv_h, n);
            for k in i0[2]..=i1[2] {
                for j in i0[1]..=i1[1] {
                    for i in i0[0]..=i1[0] {
                        let p = origin + Vector3::new(i as f64, j as f64, k as f64) * h;
                        let (q, feat) = closest_point_triangle(&p, &a, &b, &c);
                        let d = (p - q).norm();
                        if d > band {
                            continue;
                        }
                        let cell = i + n[0] * (j + n[1] * k);
                        if (d as f32) < best[cell] {
                            best[cell] = d as f32;
                            let nrm = normals.of(t, feat);
                            let s = if (p - q).dot(&nrm) >= 0.0 { 1.0 } else { -1.0 };
                            values[cell] = (s * d) as f32;
                        }
                    }
                }
            }
        }
        // Node gradients by central differences inside the band, so the
        // interpolated normal field is continuous across cells.
        let mut grads = vec![[0.0f32; 3]; cells];
        let (sx, sy, sz) = (1, n[0], n[0] * n[1]);
        for k in 1..n[2] - 1 {
            for j in 1..n[1] - 1 {
                for i in 1..n[0] - 1 {
                    let c = i + n[0] * (j + n[1] * k);
                    if !best[c].is_finite() {
                        continue;
                    }
                    let d = |s: usize| (values[c + s] - values[c - s]) * (0.5 / h) as f32;
                    grads[c] = [d(sx), d(sy), d(sz)];
                }
            }
        }
        let nodes = values.iter().zip(&grads).map(|(v, g)| [*v, g[0], g[1], g[2]]).collect();
        let (coarse, nc) = block_minima(&values, n);
        Ok(SignedDistanceField {
            origin,
            h,
            inv_h,
            n,
            band,
            nodes,
            coarse,
            nc,
        })
    }

    /// Grid spacing.
    pub fn spacing(&self) -> f64 {
        self.h
    }

    /// Width of the exact band (the value read far from the surface).
    pub fn band(&self) -> f64 {
        self.band
    }

    /// A lower bound of [`Self::distance`] at `p` from one table lookup (the
    /// smallest node value of the block of cells holding `p`; the band
    /// beyond the grid): scans that only want points closer than some
    /// margin reject most points with it.
    #[inline]
    pub fn lower_bound(&self, p: &Vector3<f64>) -> f64 {
        let g = (p - self.origin) * self.inv_h;
        let lim = |x: f64, n: usize| x >= 0.0 && x < (n - 1) as f64;
        if !(lim(g.x, self.n[0]) && lim(g.y, self.n[1]) && lim(g.z, self.n[2])) {
            return self.band;
        }
        let (i, j, k) = (g.x as usize / COARSE, g.y as usize / COARSE, g.z as usize / COARSE);
        self.coarse[i + self.nc[0] * (j + self.nc[1] * k)] as f64
    }

    /// Signed distance at `p` (mesh units): `+band` outside the grid. The
    /// same trilinear value as [`Self::sample`], without the gradient (the
    /// active-set scans only need the value).
    #[inline]
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        let Some((idx, w)) = self.cell(p) else {
            return self.band;
        };
        let mut val = 0.0;
        for (wk, &ik) in w.iter().zip(&idx) {
            val += self.nodes[ik][0] as f64 * wk;
        }
        val
    }

    /// Signed distance (trilinear) and gradient (trilinear interpolation of
    /// central-difference node gradients, continuous) at `p`. Outside the
    /// grid returns `(band, 0)`.
    #[inline]
    pub fn sample(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let Some((idx, w)) = self.cell(p) else {
            return (self.band, Vector3::zeros());
        };
        // Trilinear value; trilinear interpolation of the central-difference
        // node gradients (a continuous normal field; the value's own
        // gradient jumps across cells).
        let mut val = 0.0;
        let mut grad = Vector3::zeros();
        for (wk, &ik) in w.iter().zip(&idx) {
            let nd = self.nodes[ik];
            val += nd[0] as f64 * wk;
            grad += Vector3::new(nd[1] as f64, nd[2] as f64, nd[3] as f64) * *wk;
        }
        (val, grad)
    }

    /// The eight nodes of the grid cell holding `p` and their trilinear
    /// weights; `None` outside the grid (or for a non-finite `p`).
    #[inline]
    fn cell(&self, p: &Vector3<f64>) -> Option<([usize; 8], [f64; 8])> {
        let g = (p - self.origin) * self.inv_h;
        // Float bounds first (also rejects NaN and huge values).
        let lim = |x: f64, n: usize| x >= 0.0 && x < (n - 1) as f64;
        if !(lim(g.x, self.n[0]) && lim(g.y, self.n[1]) && lim(g.z, self.n[2])) {
            return None;
        }
        let (i, j, k) = (g.x as usize, g.y as usize, g.z as usize);
        if i + 1 >= self.n[0] || j + 1 >= self.n[1] || k + 1 >= self.n[2] {
            return None;
        }
        let (fx, fy, fz) = (g.x - i as f64, g.y - j as f64, g.z - k as f64);
        let nx = self.n[0];
        let nxy = nx * self.n[1];
        let b = i + nx * j + nxy * k;
        let idx = [
            b,
            b + 1,
            b + nx,
            b + nx + 1,
            b + nxy,
            b + nxy + 1,
            b + nxy + nx,
            b + nxy + nx + 1,
        ];
        let w = [
            (1.0 - fx) * (1.0 - fy) * (1.0 - fz),
            fx * (1.0 - fy) * (1.0 - fz),
            (1.0 - fx) * fy * (1.0 - fz),
            fx * fy * (1.0 - fz),
            (1.0 - fx) * (1.0 - fy) * fz,
            fx * (1.0 - fy) * fz,
            (1.0 - fx) * fy * fz,
            fx * fy * fz,
        ];
        Some((idx, w))
    }
}

/// Minimum node value of each block of `COARSE`³ cells (nodes
/// `COARSE·b ..= COARSE·(b+1)` per axis, clamped to the grid).
fn block_minima(values: &[f32], n: [usize; 3]) -> (Vec<f32>, [usize; 3]) {
    let nc = [0, 1, 2].map(|a| (n[a] - 1).div_ceil(COARSE).max(1));
    let mut out = vec![f32::INFINITY; nc[0] * nc[1] * nc[2]];
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let v = values[i + n[0] * (j + n[1] * k)];
                // a node on a block boundary belongs to both blocks
                let blocks = |x: usize, m: usize| {
                    let hi = (x / COARSE).min(m - 1);
                    let lo = if x.is_multiple_of(COARSE) && x > 0 {
                        x / COARSE - 1
                    } else {
                        hi
                    };
                    lo..=hi
                };
                for bk in blocks(k, nc[2]) {
                    for bj in blocks(j, nc[1]) {
                        for bi in blocks(i, nc[0]) {
                            let c = &mut out[bi + nc[0] * (bj + nc[1] * bk)];
                            *c = c.min(v);
                        }
                    }
                }
            }
        }
    }
    (out, nc)
}

fn idx_floor(p: Vector3<f64>, o: Vector3<f64>, inv_h: f64, n: [usize; 3]) -> [usize; 3] {
    let g = (p - o) * inv_h;
    [
        (g.x.floor().max(0.0) as usize).min(n[0] - 1),
        (g.y.floor().max(0.0) as usize).min(n[1] - 1),
        (g.z.floor().max(0.0) as usize).min(n[2] - 1),
    ]
}

fn idx_ceil(p: Vector3<f64>, o: Vector3<f64>, inv_h: f64, n: [usize; 3]) -> [usize; 3] {
    let g = (p - o) * inv_h;
    [
        (g.x.ceil().max(0.0) as usize).min(n[0] - 1),
        (g.y.ceil().max(0.0) as usize).min(n[1] - 1),
        (g.z.ceil().max(0.0) as usize).min(n[2] - 1),
    ]
}

/// Angle-weighted pseudo-normals of faces, edges and vertices.
struct PseudoNormals {
    face: Vec<Vector3<f64>>,
    vertex: Vec<Vector3<f64>>,
    edge: HashMap<(u32, u32), Vector3<f64>>,
    tris: Vec<[u32; 3]>,
}

impl PseudoNormals {
    fn new(mesh: &TriMesh) -> Self {
        let mut face = Vec::with_capacity(mesh.triangles.len());
        let mut vertex = vec![Vector3::zeros(); mesh.vertices.len()];
        let mut edge: HashMap<(u32, u32), Vector3<f64>> = HashMap::new();
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let n = mesh.face_normal(t);
            face.push(n);
            let c = mesh.corners(t);
            for k in 0..3 {
                let e1 = (c[(k + 1) % 3] - c[k]).try_normalize(1e-300);
                let e2 = (c[(k + 2) % 3] - c[k]).try_normalize(1e-300);
                if let (Some(e1), Some(e2)) = (e1, e2) {
                    let ang = e1.dot(&e2).clamp(-1.0, 1.0).acos();
                    vertex[tri[k] as usize] += n * ang;
                }
                let (a, b) = (tri[(k + 1) % 3], tri[(k + 2) % 3]);
                *edge.entry((a.min(b), a.max(b))).or_insert_with(Vector3::zeros) += n;
            }
        }
        PseudoNormals {
            face,
            vertex,
            edge,
            tris: mesh.triangles.clone(),
        }
    }

    fn of(&self, t: usize, f: Feature) -> Vector3<f64> {
        let tri = self.tris[t];
        match f {
            Feature::Face => self.face[t],
            Feature::Vertex(k) => self.vertex[tri[k as usize] as usize],
            Feature::Edge(k) => {
                let (a, b) = (tri[(k as usize + 1) % 3], tri[(k as usize + 2) % 3]);
                self.edge.get(&(a.min(b), a.max(b))).copied().unwrap_or(self.face[t])
            }
        }
    }
}
