//! The implant geometry a [`super::FullKnee`] contacts: femoral distance
//! fields (one for the condyles, one for the trochlea, or one shared field
//! for an imported femur), the insert and button contact surfaces, the
//! quadriceps wrap cylinder and the condylar vertices used for the lowest
//! points. Built from the parametric set or from STL files.

use super::contact::ContactSurface;
use super::params::FullKneeParams;
use super::straps::WrapCylinder;
use crate::mesh::{SdfError, SignedDistanceField, StlError, TriMesh, read_stl};
use nalgebra::{Matrix3, Vector3};
use std::path::Path;
use std::sync::Arc;
use thiserror::Error;

/// Errors building the geometry.
#[derive(Debug, Error)]
pub enum GeometryError {
    /// STL import failed.
    #[error(transparent)]
    Stl(#[from] StlError),
    /// Distance field failed.
    #[error(transparent)]
    Sdf(#[from] SdfError),
    /// A parameter is bad.
    #[error(transparent)]
    Param(#[from] super::params::ParamError),
}

/// Femoral vertices binned by the sagittal angle of their normal, per
/// condyle, to find the lowest points quickly.
#[derive(Debug, Clone)]
pub struct LowestPointIndex {
    /// Bins of 1° from −40° to 180°: per bin, per side, vertex positions.
    bins: Vec<[Vec<Vector3<f64>>; 2]>,
}

const BIN0: f64 = -40.0;
const NBINS: usize = 220;

impl LowestPointIndex {
    /// Index the condylar vertices of `mesh` (|x| > `min_ml`, mostly
    /// sagittal normals).
    pub fn new(mesh: &TriMesh, min_ml: f64) -> Self {
        let normals = mesh.vertex_normals();
        let mut bins = vec![[Vec::new(), Vec::new()]; NBINS];
        for (v, n) in mesh.vertices.iter().zip(&normals) {
            if v.x.abs() < min_ml || n.x.abs() > 0.7 {
                continue;
            }
            let a = (-n.y).atan2(-n.z).to_degrees();
            let b = (a - BIN0).floor();
            if b >= 0.0 && (b as usize) < NBINS {
                bins[b as usize][usize::from(v.x >= 0.0)].push(*v);
            }
        }
        LowestPointIndex { bins }
    }

    /// Lowest points (medial, lateral) in the tibial frame: the condylar
    /// points with the least tibial z, for a tibia at rotation `r`
    /// (tibia→femur) and origin `t` in the femur frame.
    pub fn lowest(&self, r: &Matrix3<f64>, t: &Vector3<f64>) -> [[f64; 3]; 2] {
        // The femoral normal at the lowest point is the tibia's −z.
        let down = r * -Vector3::z();
        let alpha = (-down.y).atan2(-down.z).to_degrees();
        let alpha = if alpha.is_finite() { alpha } else { 0.0 };
        let b = ((alpha - BIN0).floor() as i64).clamp(0, NBINS as i64 - 1) as usize;
        let rt = r.transpose();
        let mut out = [[0.0; 3]; 2];
        for (s, slot) in out.iter_mut().enumerate() {
            let mut best = f64::INFINITY;
            for bin in b.saturating_sub(4)..(b + 5).min(NBINS) {
                for v in &self.bins[bin][s] {
                    let p = rt * (v - t);
                    if p.z < best {
                        best = p.z;
                        *slot = [p.x, p.y, p.z];
                    }
                }
            }
        }
        out
    }
}

/// Everything geometric the contact model needs, shareable between models.
#[derive(Debug, Clone)]
pub struct KneeGeometry {
    /// Femoral field the insert contacts.
    pub femur_tf: Arc<SignedDistanceField>,
    /// Femoral field the button contacts.
    pub femur_pf: Arc<SignedDistanceField>,
    /// Insert surface (tibial frame).
    pub insert: ContactSurface,
    /// Button surface (patella frame).
    pub button: ContactSurface,
    /// Quadriceps wrap cylinder (femur frame).
    pub wrap: WrapCylinder,
    /// Lowest-point index of the femoral condyles.
    pub lowest: LowestPointIndex,
    /// Triangle counts (femur, insert, button) for reports.
    pub triangles: [usize; 3],
    /// Sagittal centre (y, z) and radius of the groove's distal arc, used
    /// for the initial guess.
    pub groove: (f64, f64, f64),
    /// M-L position of the groove at its arc top.
    pub groove_ml: f64,
}

impl KneeGeometry {
    /// The parametric implant set of `p.implant`, meshed at `p.mesh_edge_mm`.
    pub fn parametric(p: &FullKneeParams) -> Result<Self, GeometryError> {
        p.validate()?;
        let f = &p.implant.femur;
        let edge = p.mesh_edge_mm;
        let condyles = f.condyles_mesh(edge);
        let trochlea = f.trochlea_mesh(edge);
        let insert = p.implant.insert.mesh(f, edge);
        let button = p.implant.patella.mesh(p.patella_composite_mm, edge);
        let tf = SignedDistanceField::from_mesh(&condyles, p.sdf_spacing_mm, p.sdf_band_mm)?;
        let pf = SignedDistanceField::from_mesh(&trochlea, p.sdf_spacing_mm, p.sdf_band_mm)?;
        let (gy, gz) = f.groove_centre();
        Ok(KneeGeometry {
            femur_tf: Arc::new(tf),
            femur_pf: Arc::new(pf),
            insert: ContactSurface::from_mesh(&insert, 0.0),
            button: ContactSurface::from_mesh(&button, f64::NEG_INFINITY),
            wrap: WrapCylinder {
                cy: gy,
                cz: gz,
                r: f.r_trochlea + p.wrap_offset_mm,
            },
            lowest: LowestPointIndex::new(&condyles, 8.0),
            triangles: [
                condyles.triangles.len() + trochlea.triangles.len(),
                insert.triangles.len(),
                button.triangles.len(),
            ],
            groove: (gy, gz, f.r_trochlea),
            groove_ml: f.groove_ml,
        })
    }

    /// The geometry of `p` built on `self`, the parametric geometry of
    /// `built_from`: when both share the implant set and its meshing
    /// (`implant`, `mesh_edge_mm`, `sdf_spacing_mm`, `sdf_band_mm`), the
    /// femoral distance fields, the insert and the lowest-point index are
    /// shared, and only what the extensor mechanism changes is made again
    /// (the button, meshed at `p.patella_composite_mm`, and the wrap
    /// cylinder at `p.wrap_offset_mm`); otherwise it is built from scratch.
    /// A sensitivity sweep builds the implant once and each trial from it.
    pub fn for_params(&self, built_from: &FullKneeParams, p: &FullKneeParams) -> Result<Self, GeometryError> {
        p.validate()?;
        let same_implant = built_from.implant == p.implant
            && built_from.mesh_edge_mm == p.mesh_edge_mm
            && built_from.sdf_spacing_mm == p.sdf_spacing_mm
            && built_from.sdf_band_mm == p.sdf_band_mm;
        if !same_implant {
            return Self::parametric(p);
        }
        let mut g = self.clone();
        if built_from.patella_composite_mm != p.patella_composite_mm {
            let button = p.implant.patella.mesh(p.patella_composite_mm, p.mesh_edge_mm);
            g.triangles[2] = button.triangles.len();
            g.button = ContactSurface::from_mesh(&button, f64::NEG_INFINITY);
        }
        g.wrap.r = p.implant.femur.r_trochlea + p.wrap_offset_mm;
        Ok(g)
    }

    /// Surfaces from meshes already in the model's frames (mm): one femur
    /// mesh for both contacts, the insert in the tibial frame and the button
    /// in the patella frame. The wrap cylinder and the initial-guess groove
    /// come from the parametric dimensions in `p`.
    pub fn from_meshes(
        femur: &TriMesh,
        insert: &TriMesh,
        button: &TriMesh,
        p: &FullKneeParams,
    ) -> Result<Self, GeometryError> {
        p.validate()?;
        let sdf = Arc::new(SignedDistanceField::from_mesh(femur, p.sdf_spacing_mm, p.sdf_band_mm)?);
        let f = &p.implant.femur;
        let (gy, gz) = f.groove_centre();
        Ok(KneeGeometry {
            femur_tf: sdf.clone(),
            femur_pf: sdf,
            insert: ContactSurface::from_mesh(insert, 0.0),
            button: ContactSurface::from_mesh(button, f64::NEG_INFINITY),
            wrap: WrapCylinder {
                cy: gy,
                cz: gz,
                r: f.r_trochlea + p.wrap_offset_mm,
            },
            lowest: LowestPointIndex::new(femur, 8.0),
            triangles: [femur.triangles.len(), insert.triangles.len(), button.triangles.len()],
            groove: (gy, gz, f.r_trochlea),
            groove_ml: f.groove_ml,
        })
    }
}

/// The three surfaces of an STL implant set, already moved into the model's
/// frames by [`place_stl_set`].
#[derive(Debug, Clone)]
pub struct StlSet {
    /// Femoral component (femur frame).
    pub femur: TriMesh,
    /// Insert (tibial frame).
    pub insert: TriMesh,
    /// Patellar button (patella frame).
    pub button: TriMesh,
}

/// Read three STL surfaces in metres with OpenSim axes (x anterior or
/// posterior, y superior, z M-L) and place them in the model's frames:
/// `axes` maps each model axis (x lateral, y anterior, z superior) to
/// `(stl_axis, sign)`. The femur is shifted to the RIG.md origin rule, the
/// insert so that its lowest points sit at the femoral distal height and its
/// compartments are centred, the button so its apex is `composite` mm behind
/// the fixture's anterior face. Normals are oriented towards the joint.
pub fn place_stl_set(
    femur: &Path,
    insert: &Path,
    button: &Path,
    axes: [(usize, f64); 3],
    composite: f64,
) -> Result<StlSet, StlError> {
    let map = |v: &Vector3<f64>| {
        Vector3::new(
            v[axes[0].0] * axes[0].1,
            v[axes[1].0] * axes[1].1,
            v[axes[2].0] * axes[2].1,
        )
    };
    let m = Matrix3::from_fn(|i, j| if axes[i].0 == j { axes[i].1 } else { 0.0 });
    let mirror = m.determinant() < 0.0;
    let mut f = read_stl(femur, 1000.0)?;
    let mut ins = read_stl(insert, 1000.0)?;
    let mut b = read_stl(button, 1000.0)?;
    f.map_vertices(map, mirror);
    ins.map_vertices(map, mirror);
    b.map_vertices(map, mirror);
    // Femur: origin rule.
    let distal = f
        .vertices
        .iter()
        .min_by(|a, c| a.z.total_cmp(&c.z))
        .copied()
        .unwrap_or_default();
    let posterior = f
        .vertices
        .iter()
        .min_by(|a, c| a.y.total_cmp(&c.y))
        .copied()
        .unwrap_or_default();
    let fc = f.aabb().centre();
    let shift = Vector3::new(fc.x, distal.y, posterior.z);
    f.map_vertices(|v| v - shift, false);
    f.orient_at_extreme(&Vector3::z(), &(-Vector3::z()));
    let distal_z = distal.z - shift.z;
    // Insert: lowest point to the femoral distal height, centred M-L/A-P.
    let low = ins
        .vertices
        .iter()
        .min_by(|a, c| a.z.total_cmp(&c.z))
        .copied()
        .unwrap_or_default();
    let ic = ins.aabb().centre();
    let ishift = Vector3::new(ic.x, low.y, low.z - distal_z);
    ins.map_vertices(|v| v - ishift, false);
    ins.orient_at_extreme(&Vector3::z(), &Vector3::z());
    // Button: apex (most posterior) at −composite, centred.
    let apex = b
        .vertices
        .iter()
        .min_by(|a, c| a.y.total_cmp(&c.y))
        .copied()
        .unwrap_or_default();
    let bc = b.aabb().centre();
    let bshift = Vector3::new(bc.x, apex.y + composite, bc.z);
    b.map_vertices(|v| v - bshift, false);
    b.orient_at_extreme(&Vector3::y(), &(-Vector3::y()));
    Ok(StlSet {
        femur: f,
        insert: ins,
        button: b,
    })
}
