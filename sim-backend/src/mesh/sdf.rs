//! Narrow-band signed-distance field of a triangle mesh on a regular grid,
//! sampled by trilinear interpolation (value and gradient).
//!
//! The sign comes from angle-weighted pseudo-normals (Bærentzen & Aanæs,
//! IEEE TVCG 11(3), 2005), so it is positive on the side the mesh normals
//! point to (outside the body) and negative inside, also near edges and
//! vertices. Exact distances are computed only within `band` of the surface;
//! everywhere else the field reads `+band` (no contact), which is all an
//! elastic-foundation contact with micrometre overclosures needs.

use super::sdf_band::{self, Band, Grid};
use super::trimesh::TriMesh;
use nalgebra::Vector3;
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
    /// `n − 1` per axis as floats: grid coordinates must lie below them.
    hi: [f64; 3],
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
        let grid = grid_of(mesh, h, band)?;
        let (origin, n) = (grid.origin, grid.n);
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let Band { values, best } = sdf_band::fill(mesh, &grid, band, threads);
        let inv_h = 1.0 / h;
        // Node gradients by central differences inside the band, so the
        // interpolated normal field is continuous across cells.
        let mut grads = vec![[0.0f32; 3]; values.len()];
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
            hi: n.map(|m| (m - 1) as f64),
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
        let Some((_, [i, j, k])) = self.grid_at(p) else {
            return self.band;
        };
        self.block_min(i, j, k)
    }

    /// The grid coordinates of `p` and the node below them per axis; `None`
    /// outside the grid (or for a non-finite `p`).
    #[inline]
    fn grid_at(&self, p: &Vector3<f64>) -> Option<(Vector3<f64>, [usize; 3])> {
        let g = (p - self.origin) * self.inv_h;
        // Float bounds first (also rejects NaN and huge values).
        let lim = |x: f64, hi: f64| x >= 0.0 && x < hi;
        if !(lim(g.x, self.hi[0]) && lim(g.y, self.hi[1]) && lim(g.z, self.hi[2])) {
            return None;
        }
        // in range, so truncating through i64 is the plain floor (and
        // cheaper than a saturating float-to-usize cast)
        Some((g, [g.x as i64 as usize, g.y as i64 as usize, g.z as i64 as usize]))
    }

    /// The lower bound of the block holding node (i, j, k).
    #[inline]
    fn block_min(&self, i: usize, j: usize, k: usize) -> f64 {
        self.coarse[i / COARSE + self.nc[0] * (j / COARSE + self.nc[1] * (k / COARSE))] as f64
    }

    /// [`Self::lower_bound`] at `p` and, where it is below `below`,
    /// [`Self::distance`] (else the bound again): the same two values from
    /// one grid transform, for the active-set scans.
    #[inline]
    pub fn bound_and_distance(&self, p: &Vector3<f64>, below: f64) -> (f64, f64) {
        let Some((g, [i, j, k])) = self.grid_at(p) else {
            return (self.band, self.band);
        };
        let lb = self.block_min(i, j, k);
        if lb >= below {
            return (lb, lb);
        }
        match self.cell_at(&g, [i, j, k]) {
            Some((rows, w)) => (lb, self.value_of(&rows, &w)),
            None => (lb, self.band),
        }
    }

    /// Signed distance at `p` (mesh units): `+band` outside the grid. The
    /// same trilinear value as [`Self::sample`], without the gradient (the
    /// active-set scans only need the value).
    #[inline]
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        let Some((rows, w)) = self.cell(p) else {
            return self.band;
        };
        self.value_of(&rows, &w)
    }

    /// Signed distance (trilinear) and gradient (trilinear interpolation of
    /// central-difference node gradients, continuous) at `p`. Outside the
    /// grid returns `(band, 0)`.
    #[inline]
    pub fn sample(&self, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
        let Some((rows, w)) = self.cell(p) else {
            return (self.band, Vector3::zeros());
        };
        // Trilinear value; trilinear interpolation of the central-difference
        // node gradients (a continuous normal field; the value's own
        // gradient jumps across cells).
        // value and gradient accumulated side by side (the same products
        // and sums per component as one at a time, in packed registers)
        let mut acc = [0.0f64; 4];
        for (&row, wr) in rows.iter().zip(w.chunks_exact(2)) {
            let pair = &self.nodes[row..row + 2];
            for (nd, wk) in pair.iter().zip(wr) {
                for (a, v) in acc.iter_mut().zip(nd) {
                    *a += *v as f64 * wk;
                }
            }
        }
        (acc[0], Vector3::new(acc[1], acc[2], acc[3]))
    }

    /// The grid cell holding `p` (the first node of each of its four
    /// x-edges) and the trilinear weights of its eight nodes (x fastest);
    /// `None` outside the grid (or for a non-finite `p`).
    #[inline]
    fn cell(&self, p: &Vector3<f64>) -> Option<([usize; 4], [f64; 8])> {
        let (g, ijk) = self.grid_at(p)?;
        self.cell_at(&g, ijk)
    }

    /// [`Self::cell`] from [`Self::grid_at`]'s coordinates and nodes.
    #[inline]
    fn cell_at(&self, g: &Vector3<f64>, [i, j, k]: [usize; 3]) -> Option<([usize; 4], [f64; 8])> {
        if i + 1 >= self.n[0] || j + 1 >= self.n[1] || k + 1 >= self.n[2] {
            return None;
        }
        let (fx, fy, fz) = (g.x - i as i64 as f64, g.y - j as i64 as f64, g.z - k as i64 as f64);
        let nx = self.n[0];
        let nxy = nx * self.n[1];
        let b = i + nx * j + nxy * k;
        // the cell's four x-edges (node pairs k, k + 1), in the weights' order
        let rows = [b, b + nx, b + nxy, b + nxy + nx];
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
        Some((rows, w))
    }

    /// The trilinear value of the cell from [`Self::cell_at`]: the weighted
    /// node values summed in the weights' order.
    #[inline]
    fn value_of(&self, rows: &[usize; 4], w: &[f64; 8]) -> f64 {
        let mut val = 0.0;
        for (&row, wr) in rows.iter().zip(w.chunks_exact(2)) {
            let pair = &self.nodes[row..row + 2];
            val += pair[0][0] as f64 * wr[0];
            val += pair[1][0] as f64 * wr[1];
        }
        val
    }
}

/// The grid of `mesh`'s field: its bounding box grown by `band` and two
/// spacings each side.
fn grid_of(mesh: &TriMesh, h: f64, band: f64) -> Result<Grid, SdfError> {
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
    Ok(Grid { origin, h, n })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{FemurDims, ImplantDims};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn assert_same_band(mesh: &TriMesh, h: f64, band: f64, what: &str) {
        let grid = grid_of(mesh, h, band).unwrap();
        let want = sdf_band::fill_reference(mesh, &grid, band);
        let inside = want.best.iter().filter(|b| b.is_finite()).count();
        assert!(inside > 1000, "{what}: only {inside} nodes in the band");
        for threads in [1, 3] {
            let got = sdf_band::fill(mesh, &grid, band, threads);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for (name, g, w) in [("values", &got.values, &want.values), ("best", &got.best, &want.best)] {
                let (g, w) = (bits(g), bits(w));
                let diff = g.iter().zip(&w).position(|(a, b)| a != b);
                assert!(
                    diff.is_none(),
                    "{what}, {threads} threads: {name} differ at node {diff:?}"
                );
            }
        }
    }

    /// The lookups as first written (eight node indices, float-to-usize
    /// casts, one node at a time): the reference the faster ones must
    /// match bit for bit. Returns the lower bound, the distance and the
    /// gradient.
    fn reference(f: &SignedDistanceField, p: &Vector3<f64>) -> (f64, f64, Vector3<f64>) {
        let g = (p - f.origin) * f.inv_h;
        let lim = |x: f64, n: usize| x >= 0.0 && x < (n - 1) as f64;
        if !(lim(g.x, f.n[0]) && lim(g.y, f.n[1]) && lim(g.z, f.n[2])) {
            return (f.band, f.band, Vector3::zeros());
        }
        let (i, j, k) = (g.x as usize, g.y as usize, g.z as usize);
        let lb = f.coarse[i / COARSE + f.nc[0] * (j / COARSE + f.nc[1] * (k / COARSE))] as f64;
        let (fx, fy, fz) = (g.x - i as f64, g.y - j as f64, g.z - k as f64);
        let (nx, nxy) = (f.n[0], f.n[0] * f.n[1]);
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
        let mut val = 0.0;
        let mut grad = Vector3::zeros();
        for (wk, &ik) in w.iter().zip(&idx) {
            let nd = f.nodes[ik];
            val += nd[0] as f64 * wk;
            grad += Vector3::new(nd[1] as f64, nd[2] as f64, nd[3] as f64) * *wk;
        }
        (lb, val, grad)
    }

    /// The lookups (bound, distance, value and gradient, the scans' fused
    /// bound and distance) give the reference's bits at points all over
    /// the grid and beyond it. Checked by breaking them: summing a cell's
    /// x-edge pairs in the wrong order, or reading the bound of the
    /// neighbouring block, fails here.
    #[test]
    fn the_lookups_are_bit_identical_to_the_reference() {
        let mesh = FemurDims::default().trochlea_mesh(1.5);
        let f = SignedDistanceField::from_mesh(&mesh, 1.0, 2.0).expect("field");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let lo = f.origin - Vector3::repeat(3.0);
        let span = f.n.map(|m| (m - 1) as f64 * f.h + 6.0);
        // a Weyl sequence: deterministic, dense in the box
        let frac = |k: usize, a: f64| (k as f64 * a).fract();
        let mut near = 0;
        for k in 0..200_000 {
            let p = lo
                + Vector3::new(
                    frac(k, 0.754_877_666) * span[0],
                    frac(k, 0.569_840_290) * span[1],
                    frac(k, 0.362_281_826) * span[2],
                );
            let (lb, d, g) = reference(&f, &p);
            near += usize::from(d < f.band);
            assert_eq!(bits(&[f.lower_bound(&p)]), bits(&[lb]), "bound at {p:?}");
            assert_eq!(bits(&[f.distance(&p)]), bits(&[d]), "distance at {p:?}");
            let (v, gr) = f.sample(&p);
            assert_eq!(
                bits(&[v, gr.x, gr.y, gr.z]),
                bits(&[d, g.x, g.y, g.z]),
                "sample at {p:?}"
            );
            for below in [0.3, 1.5] {
                let want = if lb < below { d } else { lb };
                assert_eq!(
                    bits(&[f.bound_and_distance(&p, below).0, f.bound_and_distance(&p, below).1]),
                    bits(&[lb, want]),
                    "bound and distance below {below} at {p:?}"
                );
            }
        }
        assert!(near > 5_000, "only {near} points in the band");
    }

    #[test]
    fn the_band_is_bit_identical_to_the_brute_force_one() {
        let f = FemurDims::default();
        // the calibrated knee's meshing and the tests' coarse one
        for (edge, h) in [(1.0, 0.5), (1.5, 1.0)] {
            assert_same_band(&f.condyles_mesh(edge), h, 2.0, &format!("condyles at {edge}/{h} mm"));
            assert_same_band(&f.trochlea_mesh(edge), h, 2.0, &format!("trochlea at {edge}/{h} mm"));
        }
        let p = ImplantDims::default().patella;
        // a mesh at an oblique orientation, off the grid's axes
        let mut button = p.mesh(10.0, 0.8);
        button.transform(&Isometry3::from_parts(
            Translation3::new(0.3, -1.7, 2.9),
            UnitQuaternion::from_euler_angles(0.4, -0.7, 1.1),
        ));
        assert_same_band(&button, 0.37, 1.3, "rotated button");
    }
}
