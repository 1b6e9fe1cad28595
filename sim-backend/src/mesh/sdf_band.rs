//! The exact narrow band of a [`SignedDistanceField`](super::SignedDistanceField):
//! every grid node within `band` of the mesh gets the signed distance to
//! its closest triangle.
//!
//! The definition is the brute-force one ([`fill_reference`], kept for the
//! tests): each triangle in turn visits every node of its bounding box
//! grown by `band`, and a node takes a triangle's distance when it is
//! within the band and strictly smaller, as an `f32`, than the best so far
//! (so among equally close triangles the first one gives the sign).
//! [`fill`] gives bit for bit the same nodes, faster: within that same box
//! it visits, per row of nodes, only those a triangle can reach (the
//! triangle's bounding sphere and plane, each grown by the band) and skips
//! a node its sphere cannot bring below the node's best so far; those
//! bounds are conservative by a margin far above rounding, so no node that
//! the reference would update is skipped. Slabs of `SLAB` grid planes are
//! filled on as many threads as the machine has cores; each node is
//! written by one slab only, which visits the triangles in the same order.

use super::geom::{Feature, closest_point_triangle};
use super::trimesh::TriMesh;
use nalgebra::Vector3;
use std::collections::HashMap;
use std::sync::Mutex;

/// The grid a field is sampled on.
#[derive(Debug, Clone, Copy)]
pub(super) struct Grid {
    /// Position of node (0, 0, 0) (mesh units).
    pub origin: Vector3<f64>,
    /// Node spacing (mesh units).
    pub h: f64,
    /// Nodes per axis.
    pub n: [usize; 3],
}

/// The band's nodes: signed distance (`band` outside it) and unsigned
/// distance (`+∞` outside it), x fastest, then y, then z.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Band {
    /// Signed distance per node.
    pub values: Vec<f32>,
    /// Unsigned distance per node; infinite where no triangle is within the band.
    pub best: Vec<f32>,
}

/// Grid planes (z) per unit of work of [`fill`].
const SLAB: usize = 4;

/// Relative margin of the reach bounds (far above f64 rounding of
/// coordinates of a few hundred mesh units).
const REL: f64 = 1e-9;

/// The band of `mesh` on `grid`, as [`fill_reference`] gives it, on up to
/// `threads` threads.
pub(super) fn fill(mesh: &TriMesh, grid: &Grid, band: f64, threads: usize) -> Band {
    let cells = grid.n[0] * grid.n[1] * grid.n[2];
    let normals = PseudoNormals::new(mesh);
    let tris: Vec<TriBounds> = (0..mesh.triangles.len())
        .map(|t| TriBounds::new(mesh, t, grid, band))
        .collect();
    let mut values = vec![band as f32; cells];
    let mut best = vec![f32::INFINITY; cells];
    let plane = grid.n[0] * grid.n[1];
    let work: Vec<(usize, &mut [f32], &mut [f32])> = values
        .chunks_mut(SLAB * plane)
        .zip(best.chunks_mut(SLAB * plane))
        .enumerate()
        .map(|(s, (v, b))| (s * SLAB, v, b))
        .collect();
    let queue = Mutex::new(work);
    let worker = || {
        loop {
            let next = queue.lock().map(|mut q| q.pop()).unwrap_or(None);
            let Some((k0, v, b)) = next else { break };
            let k1 = k0 + v.len() / plane;
            fill_slab(mesh, &normals, &tris, grid, band, k0..k1, v, b);
        }
    };
    let threads = threads.clamp(1, grid.n[2].div_ceil(SLAB));
    std::thread::scope(|s| {
        for _ in 1..threads {
            s.spawn(worker);
        }
        worker();
    });
    Band { values, best }
}

/// What [`fill_slab`] needs of a triangle: its box of nodes (as the
/// reference computes it), bounding sphere and unit normal.
struct TriBounds {
    i0: [usize; 3],
    i1: [usize; 3],
    centre: Vector3<f64>,
    radius: f64,
    /// Unit normal, `None` for a degenerate triangle.
    normal: Option<Vector3<f64>>,
}

impl TriBounds {
    fn new(mesh: &TriMesh, t: usize, grid: &Grid, band: f64) -> Self {
        let [a, b, c] = mesh.corners(t);
        let (i0, i1) = node_box(&a, &b, &c, grid, band);
        let centre = (a + b + c) / 3.0;
        let radius = [a, b, c].iter().map(|v| (v - centre).norm()).fold(0.0, f64::max) * (1.0 + REL);
        let normal = (b - a).cross(&(c - a)).try_normalize(1e-300);
        TriBounds {
            i0,
            i1,
            centre,
            radius,
            normal,
        }
    }
}

/// Nodes `k_range` (z planes) of the band, `values`/`best` holding exactly
/// those planes.
#[allow(clippy::too_many_arguments)]
fn fill_slab(
    mesh: &TriMesh,
    normals: &PseudoNormals,
    tris: &[TriBounds],
    grid: &Grid,
    band: f64,
    k_range: std::ops::Range<usize>,
    values: &mut [f32],
    best: &mut [f32],
) {
    let (origin, h, n) = (grid.origin, grid.h, grid.n);
    let inv_h = 1.0 / h;
    let reach = band * (1.0 + REL) + REL;
    let base = k_range.start * n[0] * n[1];
    for (t, tb) in tris.iter().enumerate() {
        let k0 = tb.i0[2].max(k_range.start);
        let k1 = tb.i1[2].min(k_range.end - 1);
        if k0 > k1 {
            continue;
        }
        let [a, b, c] = mesh.corners(t);
        let m = tb.centre;
        let rs = reach + tb.radius;
        for k in k0..=k1 {
            let z = origin.z + k as f64 * h;
            let dz2 = (z - m.z) * (z - m.z);
            for j in tb.i0[1]..=tb.i1[1] {
                let y = origin.y + j as f64 * h;
                let rem = rs * rs - dz2 - (y - m.y) * (y - m.y);
                if rem < 0.0 {
                    continue;
                }
                // x within the sphere grown by the band ...
                let w = rem.sqrt();
                let mut lo = ((m.x - w - origin.x) * inv_h).floor() - 1.0;
                let mut hi = ((m.x + w - origin.x) * inv_h).ceil() + 1.0;
                // ... and within the plane's slab of half-width `band`
                if let Some(u) = tb.normal {
                    let s0 = u.dot(&(Vector3::new(origin.x, y, z) - a));
                    let slope = u.x * h;
                    if slope.abs() < 1e-12 {
                        if s0.abs() > reach * (1.0 + REL) + REL {
                            continue;
                        }
                    } else {
                        let (p, q) = ((-reach - s0) / slope, (reach - s0) / slope);
                        lo = lo.max(p.min(q).floor() - 1.0);
                        hi = hi.min(p.max(q).ceil() + 1.0);
                    }
                }
                let i_lo = lo.max(tb.i0[0] as f64) as usize;
                let i_hi = hi.min(tb.i1[0] as f64);
                if i_hi < i_lo as f64 {
                    continue;
                }
                for i in i_lo..=i_hi as usize {
                    let p = origin + Vector3::new(i as f64, j as f64, k as f64) * h;
                    let cell = i + n[0] * (j + n[1] * k) - base;
                    let bst = best[cell];
                    if bst.is_finite() {
                        // the sphere's nearest point is no closer than the best
                        let lim = bst as f64 * (1.0 + 1e-6) + REL + tb.radius;
                        if (p - m).norm_squared() > lim * lim {
                            continue;
                        }
                    }
                    update(&p, t, &a, &b, &c, normals, band, &mut values[cell], &mut best[cell]);
                }
            }
        }
    }
}

/// Triangle `t`'s candidate for the node at `p`: the reference's rule.
#[allow(clippy::too_many_arguments)]
#[inline]
fn update(
    p: &Vector3<f64>,
    t: usize,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
    normals: &PseudoNormals,
    band: f64,
    value: &mut f32,
    best: &mut f32,
) {
    let (q, feat) = closest_point_triangle(p, a, b, c);
    let d = (p - q).norm();
    if d > band {
        return;
    }
    if (d as f32) < *best {
        *best = d as f32;
        let nrm = normals.of(t, feat);
        let s = if (p - q).dot(&nrm) >= 0.0 { 1.0 } else { -1.0 };
        *value = (s * d) as f32;
    }
}

/// The nodes of a triangle's bounding box grown by `band`, clamped to the grid.
fn node_box(a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>, grid: &Grid, band: f64) -> ([usize; 3], [usize; 3]) {
    let lo = a.inf(b).inf(c) - Vector3::repeat(band);
    let hi = a.sup(b).sup(c) + Vector3::repeat(band);
    let inv_h = 1.0 / grid.h;
    let (o, n) = (grid.origin, grid.n);
    let gl = (lo - o) * inv_h;
    let gh = (hi - o) * inv_h;
    let at = |g: f64, r: fn(f64) -> f64, n: usize| (r(g).max(0.0) as usize).min(n - 1);
    (
        [
            at(gl.x, f64::floor, n[0]),
            at(gl.y, f64::floor, n[1]),
            at(gl.z, f64::floor, n[2]),
        ],
        [
            at(gh.x, f64::ceil, n[0]),
            at(gh.y, f64::ceil, n[1]),
            at(gh.z, f64::ceil, n[2]),
        ],
    )
}

/// The band by definition: every node of every triangle's box.
#[cfg(test)]
pub(super) fn fill_reference(mesh: &TriMesh, grid: &Grid, band: f64) -> Band {
    let n = grid.n;
    let cells = n[0] * n[1] * n[2];
    let normals = PseudoNormals::new(mesh);
    let mut values = vec![band as f32; cells];
    let mut best = vec![f32::INFINITY; cells];
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let (i0, i1) = node_box(&a, &b, &c, grid, band);
        for k in i0[2]..=i1[2] {
            for j in i0[1]..=i1[1] {
                for i in i0[0]..=i1[0] {
                    let p = grid.origin + Vector3::new(i as f64, j as f64, k as f64) * grid.h;
                    let cell = i + n[0] * (j + n[1] * k);
                    update(&p, t, &a, &b, &c, &normals, band, &mut values[cell], &mut best[cell]);
                }
            }
        }
    }
    Band { values, best }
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
