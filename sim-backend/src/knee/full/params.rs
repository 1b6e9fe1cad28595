//! The full knee's parameter set: implant dimensions and meshing, contact
//! materials, straps and fixtures, the five sensitivity-study parameters,
//! the VIVO's load-control PI gains and the numerics. Defaults are the
//! calibrated neutral set (see `docs/knee-model.md`); a TOML `[sim.knee]`
//! table can override any field.

use crate::mesh::ImplantDims;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A parameter value that makes no physical or numerical sense.
#[derive(Debug, Error, PartialEq)]
pub enum ParamError {
    /// A value outside its valid range.
    #[error("knee parameter `{name}` = {value} is out of range ({why})")]
    OutOfRange {
        /// Field name.
        name: &'static str,
        /// The bad value.
        value: f64,
        /// The valid range.
        why: &'static str,
    },
}

/// Patella height presets of the study, as RIG.md states them twice: a
/// patellar tendon length and a Blackburne–Peel ratio ([`HeightRule`]
/// says which sets the tendon).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PatellaHeight {
    /// 40 mm tendon listed, Blackburne–Peel 0.5.
    Baja,
    /// 60 mm tendon, Blackburne–Peel 0.8.
    Neutral,
    /// 80 mm tendon listed, Blackburne–Peel 1.0.
    Alta,
}

impl PatellaHeight {
    /// The patellar tendon length RIG.md lists (mm).
    pub fn tendon_mm(self) -> f64 {
        match self {
            PatellaHeight::Baja => 40.0,
            PatellaHeight::Neutral => 60.0,
            PatellaHeight::Alta => 80.0,
        }
    }

    /// The Blackburne–Peel ratio RIG.md gives the condition.
    pub fn blackburne_peel(self) -> f64 {
        match self {
            PatellaHeight::Baja => 0.5,
            PatellaHeight::Neutral => 0.8,
            PatellaHeight::Alta => 1.0,
        }
    }
}

/// Which of RIG.md's two statements of the patella heights sets the baja
/// and alta tendons (neutral is 60 mm under both; `protocols_height`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeightRule {
    /// The tendon lengths as listed: 40 / 60 / 80 mm.
    TendonLengths,
    /// The Blackburne–Peel ratios 0.5 / 0.8 / 1.0: the baja and alta
    /// tendons put the button's inferior articular pole (BP − 0.8) × its
    /// articular length from neutral's, read on the model at 30° of the
    /// flexing DKB (the calibrated set's rule, docs/knee-model.md §4
    /// "Fifth pass").
    #[default]
    BlackburnePeel,
}

/// Parameters of [`super::FullKnee`]. Lengths mm, angles degrees, forces N,
/// moduli MPa unless the name says otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FullKneeParams {
    /// Parametric implant dimensions (ignored for surfaces loaded from STL).
    pub implant: ImplantDims,
    /// Target edge length of the parametric articular meshes.
    pub mesh_edge_mm: f64,
    /// Grid spacing of the femur's signed-distance fields.
    pub sdf_spacing_mm: f64,
    /// Width of the exact band of the distance fields.
    pub sdf_band_mm: f64,

    /// UHMWPE elastic modulus (Fregly et al. 2003: 463 MPa).
    pub poly_modulus_mpa: f64,
    /// UHMWPE Poisson ratio (0.46).
    pub poly_poisson: f64,
    /// Insert polyethylene layer thickness.
    pub insert_thickness_mm: f64,
    /// Patellar button polyethylene layer thickness.
    pub button_thickness_mm: f64,
    /// Coulomb friction coefficient CoCr on UHMWPE.
    pub friction: f64,
    /// Slip speed below which friction is regularised (stick).
    pub friction_slip_mm_s: f64,
    /// Time constant of the low-pass filter on the slip rates (ms).
    pub friction_filter_ms: f64,

    /// Sensitivity 1: A-P position of the tibial tuberosity slot (tibial frame).
    pub tuberosity_ap_mm: f64,
    /// S-I position of the tuberosity slot (tibial frame).
    pub tuberosity_si_mm: f64,
    /// M-L position of the tuberosity slot (tibial frame, + lateral).
    pub tuberosity_ml_mm: f64,
    /// Sensitivity 2: patellar tendon length (60 = neutral; the study presets
    /// set baja and alta by `patella_heights`).
    pub patellar_tendon_mm: f64,
    /// Sensitivity 3: patella composite thickness (anterior face to dome apex).
    pub patella_composite_mm: f64,
    /// Sensitivity 4: quadriceps sagittal angle (actuator's upper attachment
    /// anterior of the femoral S-I axis, seen from the knee centre).
    pub quad_sagittal_deg: f64,
    /// Sensitivity 5: Q-angle (upper attachment lateral of the S-I axis).
    pub q_angle_deg: f64,
    /// Distance of the quadriceps line-of-action reference point from the
    /// femoral origin.
    pub quad_reference_mm: f64,
    /// Height of the quadriceps strap hinge above the patella centre.
    pub quad_attach_si_mm: f64,
    /// Height of the quadriceps strap hinge above the dome apex (anterior,
    /// so the hinge line stays behind the dome's sphere centre for any
    /// composite thickness: a hanging, stable patella).
    pub quad_attach_height_mm: f64,
    /// The quadriceps strap leaves the patella fixture at its posterior
    /// face, next to the bone (where a real patella's tendon inserts), not
    /// inside the fixture at `quad_attach_height_mm`: the hinge's height
    /// above the dome apex becomes the button's base (the fixture's
    /// posterior face, `implant.patella.dome_height` above the apex) less
    /// half the strap thickness (the centreline of a strap lying on that
    /// face), at the same `quad_attach_si_mm`. The actuator's line of
    /// action is unchanged. Issue 21 candidate; `false` (default): today's
    /// hinge.
    pub quad_hinge_posterior_face: bool,
    /// How the actuator's line of action turns with flexion, in degrees of
    /// its sagittal angle (femur frame, + anterior) per degree of flexion:
    /// 0 (default) with the actuator on the femoral stage (the line fixed
    /// to the femur, today's model); 1 with the actuator on the VIVO's
    /// frame while the femur flexes on the upper stage about the F-E axis
    /// (the reference point fixed in the lab, so in the femur frame it
    /// turns anteriorly by the flexion about the femoral M-L axis through
    /// the origin). Issue 21 candidate.
    pub quad_line_flexion_ratio: f64,
    /// How the study's baja and alta presets set the tendon
    /// (`protocols_height::tendon_mm`); the knee itself runs on
    /// `patellar_tendon_mm` and ignores this.
    pub patella_heights: HeightRule,
    /// Distance of the patellar tendon hinge below the patella centre.
    pub pt_attach_si_mm: f64,
    /// Height of the patellar tendon hinge above the dome apex.
    pub pt_attach_height_mm: f64,

    /// Kevlar strap modulus (GPa, fabric effective).
    pub strap_modulus_gpa: f64,
    /// Strap width.
    pub strap_width_mm: f64,
    /// Strap thickness.
    pub strap_thickness_mm: f64,
    /// In-plane bending stiffness of a strap at its hinge (N·m/rad).
    pub hinge_bending_nm_rad: f64,
    /// Torsional stiffness of a slack strap (N·m/rad); tension adds T·b²/12L.
    pub strap_torsion_nm_rad: f64,
    /// Extra radius of the quadriceps wrap cylinder over the groove's arc.
    pub wrap_offset_mm: f64,
    /// The quadriceps strap wraps as a flat band of `strap_width_mm` on the
    /// groove's flanks, which it touches before the floor: the wrap
    /// cylinder grows by the flanks' height at half the strap width
    /// (`wrap_onset::band_lift_mm`, 0.24 mm for the parametric groove;
    /// issue 21). `false`: a line on the groove's floor.
    pub wrap_band_flanks: bool,
    /// The quadriceps strap wraps the straight groove and the anterior
    /// cortex above the arc as well (up to `groove_top + anterior_extension`
    /// of the implant; `wrap_path`, issue 21). `false`: the arc's cylinder
    /// alone, through which a strap running up and back toward the actuator
    /// could pass into the femur proximal to the arc.
    pub wrap_proximal_surface: bool,

    /// Mass of the patella fixture with its button (kg).
    pub patella_mass_kg: f64,
    /// Mass of the tibial fixture, tray and insert (kg).
    pub tibia_mass_kg: f64,
    /// Mass of the femoral fixture and component (kg).
    pub femur_mass_kg: f64,
    /// Principal moment of inertia of the patella fixture (kg·m²).
    pub patella_inertia_kgm2: f64,
    /// Gravity acting on the patella along −z of the lab (m/s²; 0 = tared).
    pub gravity_m_s2: f64,

    /// VIVO load-control proportional gain (per DoF, dimensionless).
    pub vivo_kp: f64,
    /// VIVO load-control integral gain (1/s).
    pub vivo_ki: f64,

    /// Period of the full contact-equilibrium solve (ms); the outputs are
    /// extrapolated to first order between solves (held instead with
    /// `hold_between_solves`).
    pub solve_period_ms: f64,
    /// Solve early, before the period is up, once the quadriceps tension
    /// has changed by more than this since the last solve (N; 0 = off). A
    /// strap taking up its slack raises the tension by ≈ 100 N within one
    /// period; the knee otherwise sees that only at its next solve. Such a
    /// solve resets the outputs' level but keeps the last interval's rate,
    /// and the period restarts from it (docs/knee-model.md §3).
    pub resolve_tension_n: f64,
    /// Hold the outputs of every solve until the next one instead of
    /// extrapolating them. Smooth too, but the force becomes a staircase a
    /// force loop tracks worse (DKB start-up RMSE 2.5 N against 0.32 N).
    pub hold_between_solves: bool,
    /// Force tolerance of the equilibrium (N).
    pub tol_force_n: f64,
    /// Moment tolerance of the equilibrium (N·mm).
    pub tol_moment_nmm: f64,
    /// Maximum Newton iterations per solve.
    pub max_iterations: usize,
}

impl Default for FullKneeParams {
    fn default() -> Self {
        FullKneeParams {
            implant: ImplantDims::default(),
            mesh_edge_mm: 1.0,
            sdf_spacing_mm: 0.5,
            sdf_band_mm: 2.0,
            poly_modulus_mpa: 463.0,
            poly_poisson: 0.46,
            insert_thickness_mm: 8.0,
            button_thickness_mm: 7.0,
            friction: 0.04,
            friction_slip_mm_s: 0.2,
            friction_filter_ms: 50.0,
            tuberosity_ap_mm: 79.5,
            tuberosity_si_mm: -42.2,
            tuberosity_ml_mm: 0.0,
            patellar_tendon_mm: 60.0,
            patella_composite_mm: 22.0,
            quad_sagittal_deg: -15.7,
            q_angle_deg: 0.0,
            quad_reference_mm: 300.0,
            quad_attach_si_mm: 22.5,
            quad_attach_height_mm: 11.3,
            quad_hinge_posterior_face: false,
            quad_line_flexion_ratio: 0.0,
            patella_heights: HeightRule::BlackburnePeel,
            pt_attach_si_mm: 30.0,
            pt_attach_height_mm: 7.9,
            strap_modulus_gpa: 40.0,
            strap_width_mm: 6.0,
            strap_thickness_mm: 3.0,
            hinge_bending_nm_rad: 20.0,
            strap_torsion_nm_rad: 1.0,
            wrap_offset_mm: 1.5,
            wrap_band_flanks: true,
            wrap_proximal_surface: true,
            patella_mass_kg: 0.15,
            tibia_mass_kg: 2.0,
            femur_mass_kg: 2.0,
            patella_inertia_kgm2: 5e-5,
            gravity_m_s2: 0.0,
            vivo_kp: 0.2,
            vivo_ki: 40.0,
            solve_period_ms: 20.0,
            resolve_tension_n: 2.0,
            hold_between_solves: false,
            tol_force_n: 0.1,
            tol_moment_nmm: 5.0,
            max_iterations: 40,
        }
    }
}

impl FullKneeParams {
    /// The defaults with a patella-height preset's listed tendon length
    /// (RIG.md's 40 / 60 / 80 mm, whatever the height rule;
    /// `protocols_height::params_for` applies the rule).
    pub fn with_height(h: PatellaHeight) -> Self {
        FullKneeParams {
            patellar_tendon_mm: h.tendon_mm(),
            ..Self::default()
        }
    }

    /// The extensor set calibrated before issue 21's fifth pass
    /// (docs/knee-model.md §4: tuberosity slot A-P 61 / S-I −42.5 mm,
    /// sagittal angle −5°, hinges 14.5 / 20 mm and 9 / 27.5 mm, a solve on a
    /// 10 N change of tension, RIG.md's listed tendon lengths), for the
    /// before/after figures and the scenario tests that were found on it.
    pub fn before_fifth_pass() -> Self {
        FullKneeParams {
            tuberosity_ap_mm: 61.0,
            tuberosity_si_mm: -42.5,
            quad_sagittal_deg: -5.0,
            quad_attach_height_mm: 14.5,
            quad_attach_si_mm: 20.0,
            pt_attach_height_mm: 9.0,
            pt_attach_si_mm: 27.5,
            patella_heights: HeightRule::TendonLengths,
            resolve_tension_n: 10.0,
            ..Self::default()
        }
    }

    /// The extensor dimension named `key` (its field name: the tuberosity
    /// slot, the quadriceps line and hinge, the tendon hinge, the patellar
    /// tendon), for the tools that set them by name (`examples/calibrate.rs`,
    /// `examples/wrap_onset.rs`); `None` for any other name.
    pub fn extensor_mut(&mut self, key: &str) -> Option<&mut f64> {
        Some(match key {
            "tuberosity_ap_mm" => &mut self.tuberosity_ap_mm,
            "tuberosity_si_mm" => &mut self.tuberosity_si_mm,
            "quad_sagittal_deg" => &mut self.quad_sagittal_deg,
            "quad_attach_height_mm" => &mut self.quad_attach_height_mm,
            "quad_attach_si_mm" => &mut self.quad_attach_si_mm,
            "pt_attach_height_mm" => &mut self.pt_attach_height_mm,
            "pt_attach_si_mm" => &mut self.pt_attach_si_mm,
            "patellar_tendon_mm" => &mut self.patellar_tendon_mm,
            _ => return None,
        })
    }

    /// Check ranges; the first bad value is reported.
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos: [(&'static str, f64); 13] = [
            ("mesh_edge_mm", self.mesh_edge_mm),
            ("sdf_spacing_mm", self.sdf_spacing_mm),
            ("sdf_band_mm", self.sdf_band_mm),
            ("poly_modulus_mpa", self.poly_modulus_mpa),
            ("insert_thickness_mm", self.insert_thickness_mm),
            ("button_thickness_mm", self.button_thickness_mm),
            ("friction_slip_mm_s", self.friction_slip_mm_s),
            ("patellar_tendon_mm", self.patellar_tendon_mm),
            ("patella_composite_mm", self.patella_composite_mm),
            ("quad_reference_mm", self.quad_reference_mm),
            ("strap_modulus_gpa", self.strap_modulus_gpa),
            ("solve_period_ms", self.solve_period_ms),
            ("tol_force_n", self.tol_force_n),
        ];
        for (name, value) in pos {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError::OutOfRange {
                    name,
                    value,
                    why: "must be positive and finite",
                });
            }
        }
        if !(self.resolve_tension_n.is_finite() && self.resolve_tension_n >= 0.0) {
            return Err(ParamError::OutOfRange {
                name: "resolve_tension_n",
                value: self.resolve_tension_n,
                why: "must be finite and ≥ 0 (0 = off)",
            });
        }
        if !(self.quad_line_flexion_ratio.is_finite() && self.quad_line_flexion_ratio.abs() <= 1.5) {
            return Err(ParamError::OutOfRange {
                name: "quad_line_flexion_ratio",
                value: self.quad_line_flexion_ratio,
                why: "must be finite, within ±1.5 degrees per degree of flexion",
            });
        }
        if !(self.poly_poisson > -1.0 && self.poly_poisson < 0.5) {
            return Err(ParamError::OutOfRange {
                name: "poly_poisson",
                value: self.poly_poisson,
                why: "-1 < nu < 0.5",
            });
        }
        if !(0.0..=1.0).contains(&self.friction) {
            return Err(ParamError::OutOfRange {
                name: "friction",
                value: self.friction,
                why: "0 ≤ mu ≤ 1",
            });
        }
        let lat = &self.implant.femur.lateral;
        let max = crate::mesh::LateralProfile::MAX_OFFSET_MM;
        for (name, value) in [
            ("implant.femur.lateral.radius_offset_mm", lat.radius_offset_mm),
            ("implant.femur.lateral.distal_ap_mm", lat.distal_ap_mm),
        ] {
            if !(value.is_finite() && value.abs() <= max) {
                return Err(ParamError::OutOfRange {
                    name,
                    value,
                    why: "must be finite, within ±10 mm of the medial condyle",
                });
            }
        }
        let f = &self.implant.femur;
        let smallest = f.r_distal.min(f.r_mid).min(f.r_posterior) + lat.radius_offset_mm;
        if smallest <= 0.0 {
            return Err(ParamError::OutOfRange {
                name: "implant.femur.lateral.radius_offset_mm",
                value: lat.radius_offset_mm,
                why: "every lateral sagittal radius (medial radius + offset) must stay positive",
            });
        }
        if self.mesh_edge_mm < 0.1 || self.sdf_spacing_mm < 0.1 {
            return Err(ParamError::OutOfRange {
                name: "mesh_edge_mm/sdf_spacing_mm",
                value: self.mesh_edge_mm.min(self.sdf_spacing_mm),
                why: "at least 0.1 mm",
            });
        }
        Ok(())
    }

    /// Elastic-foundation modulus (1−ν)E / ((1+ν)(1−2ν)) in MPa.
    pub fn foundation_modulus(&self) -> f64 {
        let nu = self.poly_poisson;
        (1.0 - nu) * self.poly_modulus_mpa / ((1.0 + nu) * (1.0 - 2.0 * nu))
    }

    /// Unit direction of the quadriceps line of action from its base point
    /// toward the reference point (femur frame): the quadriceps sagittal
    /// angle anterior, the Q-angle lateral.
    pub fn quad_line_dir(&self) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::new(
            self.q_angle_deg.to_radians().tan(),
            self.quad_sagittal_deg.to_radians().tan(),
            1.0,
        )
        .normalize()
    }

    /// Height of the quadriceps hinge above the dome apex (mm):
    /// `quad_attach_height_mm`, or the posterior face's strap centreline
    /// with `quad_hinge_posterior_face`.
    pub fn quad_hinge_height_mm(&self) -> f64 {
        if self.quad_hinge_posterior_face {
            self.implant.patella.dome_height - 0.5 * self.strap_thickness_mm
        } else {
            self.quad_attach_height_mm
        }
    }

    /// Axial stiffness of a strap of length `len_mm` (N/mm).
    pub fn strap_stiffness(&self, len_mm: f64) -> f64 {
        self.strap_modulus_gpa * 1e3 * self.strap_width_mm * self.strap_thickness_mm / len_mm.max(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quadriceps_hinge_sits_on_the_posterior_face_only_when_asked() {
        let p = FullKneeParams::default();
        assert_eq!(p.quad_hinge_height_mm(), p.quad_attach_height_mm);
        let face = FullKneeParams {
            quad_hinge_posterior_face: true,
            ..p.clone()
        };
        // the button's base (9.4 mm above the apex) less half the 3 mm strap
        assert!((face.quad_hinge_height_mm() - 7.9).abs() < 1e-12);
        assert_eq!(p.quad_line_flexion_ratio, 0.0);
    }

    #[test]
    fn a_line_turning_with_flexion_is_validated() {
        for bad in [f64::NAN, 2.0, -1.6] {
            let p = FullKneeParams {
                quad_line_flexion_ratio: bad,
                ..FullKneeParams::default()
            };
            assert!(
                matches!(
                    p.validate(),
                    Err(ParamError::OutOfRange {
                        name: "quad_line_flexion_ratio",
                        ..
                    })
                ),
                "{bad}"
            );
        }
        let ok = FullKneeParams {
            quad_line_flexion_ratio: 1.0,
            ..FullKneeParams::default()
        };
        assert!(ok.validate().is_ok());
    }
}
