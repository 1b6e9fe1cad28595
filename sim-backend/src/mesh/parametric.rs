//! A parametric cruciate-retaining implant set: femoral component (two
//! three-radius J-curve condyles and a trochlear groove), a dished tibial
//! insert and a medialised dome patellar button, meshed at a chosen edge
//! length.
//!
//! Frames (mm, right knee): x lateral, y anterior, z superior.
//! * Femur: origin per RIG.md, where a superior vector from the most distal
//!   point meets an anterior vector from the most posterior point.
//! * Tibia: coincides with the femur frame at zero Grood–Suntay kinematics;
//!   the insert's dwell points sit under the femoral distal points.
//! * Patella fixture: origin on its anterior face, centred; the dome apex
//!   lies `composite_thickness` posterior of it.
//!
//! Default dimensions are the measured "DM" set documented in
//! `shared/geometry/tka-dm/README.md` (sagittal radii 39/27/18 mm, condyle
//! centres ±21–22 mm, groove depth ≈5 mm, sulcus angle ≈148°, insert
//! sagittal radius 52–58 mm, patellar dome 38.1 mm with a 19 mm sphere);
//! the arc transition angles were fitted so that the distal and posterior
//! extents match that mesh (distal point 24.7 mm below, posterior point
//! 28.3 mm behind the frame origin).

use super::trimesh::TriMesh;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Femoral component dimensions (mm, degrees).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FemurDims {
    /// Distal sagittal radius.
    pub r_distal: f64,
    /// Mid sagittal radius.
    pub r_mid: f64,
    /// Posterior sagittal radius.
    pub r_posterior: f64,
    /// Normal angle (from distal, towards posterior) where distal meets mid.
    pub alpha_distal_mid_deg: f64,
    /// Normal angle where mid meets posterior.
    pub alpha_mid_posterior_deg: f64,
    /// Most anterior normal angle of the condylar surface.
    pub alpha_start_deg: f64,
    /// Most posterior (deep-flexion) normal angle of the condylar surface.
    pub alpha_end_deg: f64,
    /// M-L distance of each condyle's centre from the origin.
    pub condyle_ml: f64,
    /// Coronal radius of the condyles.
    pub r_coronal: f64,
    /// Coronal half-angle covered by each condyle's surface.
    pub coronal_half_angle_deg: f64,
    /// Sagittal radius of the trochlear groove's distal arc.
    pub r_trochlea: f64,
    /// A-P position of the groove bottom on its straight proximal part.
    pub groove_ap: f64,
    /// S-I height where the straight proximal groove meets the arc.
    pub groove_arc_top: f64,
    /// S-I height of the top of the trochlear flange.
    pub groove_top: f64,
    /// Extension of the anterior surface above the flange (the bone's
    /// anterior cortex on which the patella rides in full extension), with
    /// the groove fading out linearly.
    pub anterior_extension: f64,
    /// Arc angle swept by the groove from its top (0 = anterior).
    pub groove_arc_deg: f64,
    /// Groove depth below the facets at the facet edge.
    pub groove_depth: f64,
    /// Sulcus angle of the groove's coronal section.
    pub sulcus_angle_deg: f64,
    /// Rounding of the groove bottom (hyperbola parameter).
    pub groove_rounding: f64,
    /// Frontal-plane inclination of the groove (lateral proximally).
    pub groove_inclination_deg: f64,
    /// M-L position of the groove where the straight part meets the arc.
    pub groove_ml: f64,
    /// How the lateral condyle's sagittal J-curve differs from the medial
    /// one (the fields above describe the medial condyle).
    pub lateral: LateralProfile,
}

/// The lateral condyle's sagittal J-curve relative to the medial one: the
/// medial curve offset outward by `radius_offset_mm` (every arc's radius
/// larger by it, centres moved with it, so the transition angles and the
/// tangency of the arcs stay) and shifted so that the lateral distal point
/// lies `distal_ap_mm` anterior of the medial one at the same height (both
/// condyles rest level on the insert in extension). Zero both for a
/// symmetric set.
///
/// At flexion θ (I-E and Ad-Ab zero) the lateral lowest point then lies
/// `distal_ap_mm·cos θ − radius_offset_mm·sin θ` anterior of the medial
/// one, and `distal_ap_mm·sin θ + radius_offset_mm·(cos θ − 1)` above it.
/// With the two equal both condyles reach equally far back (their most
/// posterior points tie in A-P, the lateral one `radius_offset_mm` higher)
/// as they reach equally low, so the RIG.md origin rule holds taking either
/// condyle's points; the origin is put at the medial condyle's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LateralProfile {
    /// Outward offset of the lateral J-curve: each sagittal radius this
    /// much larger than the medial one (mm).
    pub radius_offset_mm: f64,
    /// A-P position of the lateral distal point anterior of the medial
    /// one (mm).
    pub distal_ap_mm: f64,
}

impl Default for LateralProfile {
    /// The calibrated asymmetry (docs/knee-model.md §4): fitted to the
    /// neutral DKB's lowest-point motion; the study's implant is not public.
    fn default() -> Self {
        LateralProfile {
            radius_offset_mm: 2.25,
            distal_ap_mm: 2.25,
        }
    }
}

impl LateralProfile {
    /// No asymmetry.
    pub const SYMMETRIC: LateralProfile = LateralProfile {
        radius_offset_mm: 0.0,
        distal_ap_mm: 0.0,
    };

    /// Largest magnitude accepted for either offset (mm).
    pub const MAX_OFFSET_MM: f64 = 10.0;
}

impl Default for FemurDims {
    fn default() -> Self {
        FemurDims {
            r_distal: 39.0,
            r_mid: 27.0,
            r_posterior: 18.0,
            alpha_distal_mid_deg: 8.0,
            alpha_mid_posterior_deg: 74.0,
            alpha_start_deg: -30.0,
            alpha_end_deg: 140.0,
            condyle_ml: 22.0,
            r_coronal: 25.0,
            coronal_half_angle_deg: 28.0,
            r_trochlea: 26.0,
            groove_ap: 32.0,
            groove_arc_top: 5.0,
            groove_top: 30.0,
            anterior_extension: 30.0,
            groove_arc_deg: 130.0,
            groove_depth: 5.3,
            sulcus_angle_deg: 148.0,
            groove_rounding: 5.0,
            groove_inclination_deg: 6.0,
            groove_ml: 0.0,
            lateral: LateralProfile::default(),
        }
    }
}

/// Tibial insert dimensions (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InsertDims {
    /// Sagittal dish radius.
    pub r_sagittal: f64,
    /// Coronal dish radius ("nearly flat").
    pub r_coronal: f64,
    /// A-P position of the dwell points.
    pub dwell_ap: f64,
    /// M-L half-width of each compartment.
    pub half_width: f64,
    /// A-P half-length of each compartment.
    pub half_length: f64,
}

impl Default for InsertDims {
    fn default() -> Self {
        InsertDims {
            r_sagittal: 55.0,
            r_coronal: 60.0,
            dwell_ap: 0.0,
            half_width: 15.0,
            half_length: 24.0,
        }
    }
}

/// Patellar button dimensions (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PatellaDims {
    /// Dome sphere radius.
    pub r_dome: f64,
    /// Dome height above its base.
    pub dome_height: f64,
    /// Medial offset of the dome on the fixture.
    pub medialisation: f64,
}

impl Default for PatellaDims {
    fn default() -> Self {
        PatellaDims {
            r_dome: 19.0,
            dome_height: 9.4,
            medialisation: 0.0,
        }
    }
}

/// The whole parametric implant set.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImplantDims {
    /// Femoral component.
    pub femur: FemurDims,
    /// Tibial insert.
    pub insert: InsertDims,
    /// Patellar button.
    pub patella: PatellaDims,
}

fn rad(d: f64) -> f64 {
    d.to_radians()
}

/// Sagittal outward normal at angle `a` (0 distal, +90° posterior): (y, z).
fn sag_n(a: f64) -> (f64, f64) {
    (-a.sin(), -a.cos())
}

impl FemurDims {
    /// Centre and radius of the sagittal arc active at normal angle `a`
    /// (radians), before the origin shift.
    fn arc_raw(&self, a: f64) -> ((f64, f64), f64) {
        let a12 = rad(self.alpha_distal_mid_deg);
        let a23 = rad(self.alpha_mid_posterior_deg);
        let c1 = (0.0, self.r_distal);
        let n12 = sag_n(a12);
        let c2 = (
            c1.0 + (self.r_distal - self.r_mid) * n12.0,
            c1.1 + (self.r_distal - self.r_mid) * n12.1,
        );
        let n23 = sag_n(a23);
        let c3 = (
            c2.0 + (self.r_mid - self.r_posterior) * n23.0,
            c2.1 + (self.r_mid - self.r_posterior) * n23.1,
        );
        if a <= a12 {
            (c1, self.r_distal)
        } else if a <= a23 {
            (c2, self.r_mid)
        } else {
            (c3, self.r_posterior)
        }
    }

    /// Offset (y, z) that puts the frame origin per RIG.md.
    fn origin_shift(&self) -> (f64, f64) {
        let (c1, r1) = self.arc_raw(0.0);
        let distal_y = c1.0;
        let (c3, r3) = self.arc_raw(rad(90.0));
        let posterior_z = c3.1;
        let _ = (r1, r3);
        (distal_y, posterior_z)
    }

    /// Centre (y, z) and radius of the medial condyle's sagittal arc at
    /// normal angle `a` (radians) in the femoral frame.
    pub fn arc(&self, a: f64) -> ((f64, f64), f64) {
        let (c, r) = self.arc_raw(a);
        let s = self.origin_shift();
        ((c.0 - s.0, c.1 - s.1), r)
    }

    /// Centre (y, z) and radius of the sagittal arc at normal angle `a`
    /// (radians) of the condyle on `side` (negative medial, positive
    /// lateral: x is lateral in this right knee).
    pub fn arc_of(&self, side: f64, a: f64) -> ((f64, f64), f64) {
        let ((cy, cz), r) = self.arc(a);
        if side > 0.0 {
            let l = &self.lateral;
            ((cy + l.distal_ap_mm, cz + l.radius_offset_mm), r + l.radius_offset_mm)
        } else {
            ((cy, cz), r)
        }
    }

    /// The sagittal arcs of the condyle on `side` (see [`Self::arc_of`]),
    /// distal to posterior: centre (y, z), radius and the normal angles
    /// (degrees, 0 distal, 90 posterior) where each arc ends; the first
    /// starts at `alpha_start_deg`, the last ends at `alpha_end_deg`.
    pub fn sagittal_arcs(&self, side: f64) -> [((f64, f64), f64, f64); 3] {
        let ends = [
            self.alpha_distal_mid_deg,
            self.alpha_mid_posterior_deg,
            self.alpha_end_deg,
        ];
        let mids = [
            0.5 * (self.alpha_start_deg + ends[0]),
            0.5 * (ends[0] + ends[1]),
            0.5 * (ends[1] + ends[2]),
        ];
        std::array::from_fn(|k| {
            let (c, r) = self.arc_of(side, rad(mids[k]));
            (c, r, ends[k])
        })
    }

    /// Sagittal medial condyle profile point (y, z) at normal angle `a`
    /// (radians).
    pub fn profile(&self, a: f64) -> (f64, f64) {
        self.profile_of(-1.0, a)
    }

    /// Sagittal profile point (y, z) at normal angle `a` (radians) of the
    /// condyle on `side`.
    pub fn profile_of(&self, side: f64, a: f64) -> (f64, f64) {
        let (c, r) = self.arc_of(side, a);
        let n = sag_n(a);
        (c.0 + r * n.0, c.1 + r * n.1)
    }

    /// S-I height of the most distal point (negative).
    pub fn distal_z(&self) -> f64 {
        self.profile(0.0).1
    }

    /// Centre (y, z) of the groove's distal arc.
    pub fn groove_centre(&self) -> (f64, f64) {
        (self.groove_ap - self.r_trochlea, self.groove_arc_top)
    }

    /// M-L position of the groove bottom at height `z`.
    pub fn groove_x(&self, z: f64) -> f64 {
        self.groove_ml + (z - self.groove_arc_top) * rad(self.groove_inclination_deg).tan()
    }

    /// Condylar surface point and outward normal at sagittal normal angle
    /// `a` and coronal angle `b` (radians), for the condyle at `side`·ml.
    pub fn condyle_point(&self, side: f64, a: f64, b: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (c, r) = self.arc_of(side, a);
        let n = sag_n(a);
        let nv = Vector3::new(0.0, n.0, n.1);
        let spine = Vector3::new(side * self.condyle_ml, c.0, c.1) + nv * (r - self.r_coronal);
        let normal = Vector3::x() * b.sin() + nv * b.cos();
        (spine + normal * self.r_coronal, normal)
    }

    /// Trochlear surface point at sagittal arclength `s` (negative above the
    /// arc, along the straight part) and M-L offset `u` from the groove.
    pub fn trochlea_point(&self, s: f64, u: f64) -> Vector3<f64> {
        let slope = rad((180.0 - self.sulcus_angle_deg) * 0.5).tan();
        let b = self.groove_rounding;
        // above the flange the groove fades out into the anterior cortex
        let above = (-s - (self.groove_top - self.groove_arc_top)).max(0.0);
        let fade = (1.0 - above / self.anterior_extension.max(1e-9)).clamp(0.0, 1.0);
        let h = slope * ((u * u + b * b).sqrt() - b) * (0.3 + 0.7 * fade);
        let (cy, cz) = self.groove_centre();
        let (spine_y, spine_z, my, mz) = if s <= 0.0 {
            (self.groove_ap, self.groove_arc_top - s, 1.0, 0.0)
        } else {
            let phi = s / self.r_trochlea;
            (
                cy + self.r_trochlea * phi.cos(),
                cz - self.r_trochlea * phi.sin(),
                phi.cos(),
                -phi.sin(),
            )
        };
        Vector3::new(self.groove_x(spine_z) + u, spine_y + h * my, spine_z + h * mz)
    }

    /// Half-width of the trochlear facets (where the groove depth is reached).
    pub fn facet_half_width(&self) -> f64 {
        let slope = rad((180.0 - self.sulcus_angle_deg) * 0.5).tan();
        let b = self.groove_rounding;
        let t = self.groove_depth / slope + b;
        (t * t - b * b).max(0.0).sqrt()
    }

    /// Mesh of both condyles at roughly `edge` mm.
    pub fn condyles_mesh(&self, edge: f64) -> TriMesh {
        let a0 = rad(self.alpha_start_deg);
        let a1 = rad(self.alpha_end_deg);
        let bmax = rad(self.coronal_half_angle_deg);
        let na = (((a1 - a0) * self.r_distal) / edge).ceil().max(2.0) as usize;
        let nb = ((2.0 * bmax * self.r_coronal) / edge).ceil().max(2.0) as usize;
        let mut meshes = Vec::new();
        for side in [-1.0, 1.0] {
            let pts = grid(na, nb, |i, j| {
                let a = a0 + (a1 - a0) * i as f64 / na as f64;
                let b = -bmax + 2.0 * bmax * j as f64 / nb as f64;
                Some(self.condyle_point(side, a, b).0)
            });
            meshes.push(grid_mesh(na + 1, nb + 1, &pts));
        }
        let mut m = merge(meshes);
        m.orient_at_extreme(&Vector3::z(), &(-Vector3::z()));
        m
    }

    /// Mesh of the trochlear groove and facets at roughly `edge` mm.
    pub fn trochlea_mesh(&self, edge: f64) -> TriMesh {
        let s0 = -(self.groove_top - self.groove_arc_top + self.anterior_extension);
        let s1 = rad(self.groove_arc_deg) * self.r_trochlea;
        let w = self.facet_half_width();
        let ns = ((s1 - s0) / edge).ceil().max(2.0) as usize;
        let nu = (2.0 * w / edge).ceil().max(2.0) as usize;
        let pts = grid(ns, nu, |i, j| {
            let s = s0 + (s1 - s0) * i as f64 / ns as f64;
            let u = -w + 2.0 * w * j as f64 / nu as f64;
            Some(self.trochlea_point(s, u))
        });
        let mut m = grid_mesh(ns + 1, nu + 1, &pts);
        m.orient_at_extreme(&(-Vector3::y()), &Vector3::y());
        m
    }
}

impl InsertDims {
    /// Height of the articular surface above the dwell points at (x, y) in
    /// the compartment centred at `xc`.
    pub fn dish_height(&self, x: f64, y: f64, xc: f64) -> Option<f64> {
        let dy = y - self.dwell_ap;
        let dx = x - xc;
        if dy.abs() >= self.r_sagittal || dx.abs() >= self.r_coronal {
            return None;
        }
        Some(
            self.r_sagittal - (self.r_sagittal * self.r_sagittal - dy * dy).sqrt() + self.r_coronal
                - (self.r_coronal * self.r_coronal - dx * dx).sqrt(),
        )
    }

    /// Mesh of both compartments at roughly `edge` mm; dwell points at
    /// `(±femur.condyle_ml, dwell_ap, femur.distal_z())`.
    pub fn mesh(&self, femur: &FemurDims, edge: f64) -> TriMesh {
        let nx = (2.0 * self.half_width / edge).ceil().max(2.0) as usize;
        let ny = (2.0 * self.half_length / edge).ceil().max(2.0) as usize;
        let z0 = femur.distal_z();
        let mut meshes = Vec::new();
        for side in [-1.0, 1.0] {
            let xc = side * femur.condyle_ml;
            let pts = grid(nx, ny, |i, j| {
                let x = xc - self.half_width + 2.0 * self.half_width * i as f64 / nx as f64;
                let y = self.dwell_ap - self.half_length + 2.0 * self.half_length * j as f64 / ny as f64;
                self.dish_height(x, y, xc).map(|h| Vector3::new(x, y, z0 + h))
            });
            meshes.push(grid_mesh(nx + 1, ny + 1, &pts));
        }
        let mut m = merge(meshes);
        m.orient_at_extreme(&Vector3::z(), &Vector3::z());
        m
    }
}

impl PatellaDims {
    /// Base radius of the dome.
    pub fn base_radius(&self) -> f64 {
        let r = self.r_dome;
        let h = self.dome_height.min(r);
        (r * r - (r - h) * (r - h)).sqrt()
    }

    /// Mesh of the dome at roughly `edge` mm, apex at y = `-composite`.
    pub fn mesh(&self, composite: f64, edge: f64) -> TriMesh {
        let rb = self.base_radius();
        let n = (2.0 * rb / edge).ceil().max(2.0) as usize;
        let r = self.r_dome;
        let cy = -composite + r;
        let xm = -self.medialisation;
        let pts = grid(n, n, |i, j| {
            let x = -rb + 2.0 * rb * i as f64 / n as f64;
            let z = -rb + 2.0 * rb * j as f64 / n as f64;
            let rr = x * x + z * z;
            // keep a small margin past the rim so the cap is closed to rb
            if rr > (rb + 0.5 * edge) * (rb + 0.5 * edge) {
                return None;
            }
            let rr = rr.min(rb * rb);
            Some(Vector3::new(xm + x, cy - (r * r - rr).sqrt(), z))
        });
        let mut m = grid_mesh(n + 1, n + 1, &pts);
        m.orient_at_extreme(&Vector3::y(), &(-Vector3::y()));
        m
    }

    /// Sphere centre of the dome in the patella frame.
    pub fn centre(&self, composite: f64) -> Vector3<f64> {
        Vector3::new(-self.medialisation, -composite + self.r_dome, 0.0)
    }
}

/// Sample `(n+1)×(m+1)` points row-major.
fn grid(n: usize, m: usize, f: impl Fn(usize, usize) -> Option<Vector3<f64>>) -> Vec<Option<Vector3<f64>>> {
    let mut v = Vec::with_capacity((n + 1) * (m + 1));
    for i in 0..=n {
        for j in 0..=m {
            v.push(f(i, j));
        }
    }
    v
}

/// Triangulate a row-major grid of optional points, skipping quads with a
/// missing corner and dropping unused points.
fn grid_mesh(rows: usize, cols: usize, pts: &[Option<Vector3<f64>>]) -> TriMesh {
    let mut index = vec![u32::MAX; pts.len()];
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    let mut id = |k: usize, vertices: &mut Vec<Vector3<f64>>| -> u32 {
        if index[k] == u32::MAX
            && let Some(p) = pts[k]
        {
            vertices.push(p);
            index[k] = (vertices.len() - 1) as u32;
        }
        index[k]
    };
    for i in 0..rows - 1 {
        for j in 0..cols - 1 {
            let k00 = i * cols + j;
            let k01 = k00 + 1;
            let k10 = k00 + cols;
            let k11 = k10 + 1;
            if [k00, k01, k10, k11].iter().any(|&k| pts[k].is_none()) {
                continue;
            }
            let a = id(k00, &mut vertices);
            let b = id(k10, &mut vertices);
            let c = id(k11, &mut vertices);
            let d = id(k01, &mut vertices);
            triangles.push([a, b, c]);
            triangles.push([a, c, d]);
        }
    }
    TriMesh { vertices, triangles }
}

fn merge(meshes: Vec<TriMesh>) -> TriMesh {
    let mut out = TriMesh {
        vertices: Vec::new(),
        triangles: Vec::new(),
    };
    for m in meshes {
        let off = out.vertices.len() as u32;
        out.vertices.extend(m.vertices);
        out.triangles
            .extend(m.triangles.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn femoral_origin_rule() {
        let f = FemurDims::default();
        let d = f.profile(0.0);
        let p = f.profile(90f64.to_radians());
        assert!(d.0.abs() < 1e-9, "distal point A-P {}", d.0);
        assert!(p.1.abs() < 1e-9, "posterior point S-I {}", p.1);
        assert!((d.1 + 24.7).abs() < 0.6, "distal depth {}", d.1);
        assert!((p.0 + 28.3).abs() < 0.6, "posterior depth {}", p.0);
    }

    #[test]
    fn profile_is_continuous() {
        let f = FemurDims::default();
        for side in [-1.0, 1.0] {
            for a in [8.0f64, 74.0] {
                let p0 = f.profile_of(side, (a - 1e-6).to_radians());
                let p1 = f.profile_of(side, (a + 1e-6).to_radians());
                assert!(
                    (p0.0 - p1.0).abs() < 1e-5 && (p0.1 - p1.1).abs() < 1e-5,
                    "side {side} at {a}°"
                );
            }
        }
    }

    #[test]
    fn lateral_profile_is_the_offset_medial_one() {
        let f = FemurDims::default();
        let l = f.lateral;
        // distal points level, the lateral one `distal_ap_mm` anterior
        let (m0, l0) = (f.profile_of(-1.0, 0.0), f.profile_of(1.0, 0.0));
        assert!((l0.1 - m0.1).abs() < 1e-9 && (l0.0 - m0.0 - l.distal_ap_mm).abs() < 1e-9);
        // lowest points at flexion θ: the lateral one d·cosθ − δ·sinθ ahead
        // and d·sinθ + δ·(cosθ − 1) above the medial one (tibial frame)
        for deg in [10.0f64, 40.0, 80.0, 120.0] {
            let t = deg.to_radians();
            let low = |side: f64| {
                let (y, z) = f.profile_of(side, t);
                (y * t.cos() - z * t.sin(), y * t.sin() + z * t.cos())
            };
            let (m, la) = (low(-1.0), low(1.0));
            let ap = l.distal_ap_mm * t.cos() - l.radius_offset_mm * t.sin();
            let si = l.distal_ap_mm * t.sin() + l.radius_offset_mm * (t.cos() - 1.0);
            assert!((la.0 - m.0 - ap).abs() < 1e-9, "A-P at {deg}°");
            assert!((la.1 - m.1 - si).abs() < 1e-9, "S-I at {deg}°");
        }
        // with equal offsets (the defaults) both condyles reach equally far
        // back, as they reach equally low: the origin rule holds for either
        let (mp, lp) = (
            f.profile_of(-1.0, 90f64.to_radians()),
            f.profile_of(1.0, 90f64.to_radians()),
        );
        assert_eq!(l.distal_ap_mm, l.radius_offset_mm);
        assert!((mp.0 - lp.0).abs() < 1e-9, "{mp:?} {lp:?}");
        assert!((lp.1 - mp.1 - l.radius_offset_mm).abs() < 1e-9, "{mp:?} {lp:?}");
        // the symmetric set has identical condyles
        let s = FemurDims {
            lateral: LateralProfile::SYMMETRIC,
            ..f
        };
        assert_eq!(s.sagittal_arcs(-1.0), s.sagittal_arcs(1.0));
        let arcs = f.sagittal_arcs(1.0);
        assert!((arcs[0].1 - f.r_distal - l.radius_offset_mm).abs() < 1e-12);
        assert_eq!(arcs[2].2, f.alpha_end_deg);
    }
}
