//! The patella heights of the study's three conditions (issue 21, fifth
//! pass). RIG.md states them twice: as patellar tendon lengths (40 / 60 /
//! 80 mm) and as Blackburne–Peel ratios (0.5 / 0.8 / 1.0). For the DM
//! button (articular length 32.8 mm) the two disagree: 20 mm of tendon
//! moves the patella's inferior articular pole ≈ 19 mm, where the ratios'
//! steps are 9.8 mm and 6.6 mm (docs/knee-model.md §4, "A fourth check").
//! This module owns the reading of a height off the model (the pole above
//! the tibial articular surface on the flexing DKB at 30°, as
//! `examples/patella_height.rs` reads it) and the tendon length each
//! [`HeightRule`] gives a condition: the listed length, or the one that
//! puts the pole `(BP − BP_neutral) × articular length` from the neutral
//! condition's pole, found on the model by secant iteration.

use super::geometry::{GeometryError, KneeGeometry};
use super::model::FullKnee;
use super::params::{FullKneeParams, HeightRule, PatellaHeight};
use crate::knee::{KneeModel, VivoTargets};
use nalgebra::Point3;
use std::f64::consts::TAU;
use std::sync::Arc;
use thiserror::Error;

/// Flexion at which a height is read (degrees; a Blackburne–Peel
/// radiograph is taken in ≈ 30° of flexion).
pub const READ_FLEXION_DEG: f64 = 30.0;
/// The pole height the tendon search must reach (mm).
const TOLERANCE_MM: f64 = 0.05;
/// Secant iterations before the search gives up.
const MAX_ITERATIONS: usize = 8;
/// Tendon lengths the search may try (mm).
const TENDON_RANGE_MM: (f64, f64) = (20.0, 120.0);

/// Why a condition's tendon length could not be found.
#[derive(Debug, Error)]
pub enum HeightError {
    /// The geometry for the run could not be built.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The model's pole height did not come out finite.
    #[error("patella height: the pole height at {READ_FLEXION_DEG}° is not finite with a {tendon_mm} mm tendon")]
    NotFinite {
        /// The tendon length of the run.
        tendon_mm: f64,
    },
    /// The secant search did not reach the target height.
    #[error(
        "patella height {height:?}: no tendon length in {lo}–{hi} mm puts the pole within {TOLERANCE_MM} mm of {target_mm:.2} mm (last {tendon_mm:.2} mm, pole {pole_mm:.2} mm)",
        lo = TENDON_RANGE_MM.0,
        hi = TENDON_RANGE_MM.1
    )]
    NoTendon {
        /// The condition.
        height: PatellaHeight,
        /// The pole height sought (mm above the tibial surface).
        target_mm: f64,
        /// The last tendon length tried (mm).
        tendon_mm: f64,
        /// Its pole height (mm).
        pole_mm: f64,
    },
}

/// Articular length of the button (mm): the diameter of its base circle,
/// the length a Blackburne–Peel ratio divides by.
pub fn articular_length_mm(params: &FullKneeParams) -> f64 {
    2.0 * params.implant.patella.base_radius()
}

/// Height of the button's inferior articular pole (its base circle's
/// inferior edge, patella frame: `dome_height` anterior of the dome apex,
/// the base radius inferior) above the tibial articular surface (the mean
/// S-I of the condyles' lowest points, tibial frame) of `knee` as its last
/// step left it, mm.
pub fn pole_above_tibia_mm(knee: &FullKnee) -> f64 {
    let b = &knee.params().implant.patella;
    let [_, tibia, patella] = knee.poses();
    let pole = tibia.inverse() * (patella * Point3::new(0.0, b.dome_height, -b.base_radius()));
    let lp = knee.outputs().lowest_points_mm;
    pole.z - 0.5 * (lp[0][2] + lp[1][2])
}

/// [`pole_above_tibia_mm`] at [`READ_FLEXION_DEG`] of
/// the flexing half of a DKB (500 N, 200 N, I-E locked, 0.015 Hz to 80°,
/// 1 ms tick) with `params` as given (its `patellar_tendon_mm`).
pub fn pole_height_mm(params: &FullKneeParams, geo: Option<Arc<KneeGeometry>>) -> Result<f64, HeightError> {
    let geo = match geo {
        Some(g) => g,
        None => Arc::new(KneeGeometry::parametric(params)?),
    };
    let mut k = FullKnee::with_geometry(params.clone(), geo)?;
    let (dt, f, max) = (0.001, 0.015, 80.0);
    let mut i = 0usize;
    loop {
        let flex = 0.5 * max * (1.0 - (TAU * f * i as f64 * dt).cos());
        k.step(&VivoTargets::study(flex, 200.0, true), 500.0, dt);
        if flex + 1e-9 >= READ_FLEXION_DEG {
            let h = pole_above_tibia_mm(&k);
            return if h.is_finite() {
                Ok(h)
            } else {
                Err(HeightError::NotFinite {
                    tendon_mm: params.patellar_tendon_mm,
                })
            };
        }
        i += 1;
    }
}

/// The patellar tendon length (mm) of `height` under `params.patella_heights`:
/// [`PatellaHeight::tendon_mm`] for [`HeightRule::TendonLengths`]; for
/// [`HeightRule::BlackburnePeel`] neutral keeps its 60 mm and baja / alta
/// get the length that puts the pole `(BP − 0.8) × articular length` from
/// neutral's, read on the model with `params`' other dimensions.
pub fn tendon_mm(
    params: &FullKneeParams,
    geo: Option<Arc<KneeGeometry>>,
    height: PatellaHeight,
) -> Result<f64, HeightError> {
    let neutral = PatellaHeight::Neutral;
    if params.patella_heights == HeightRule::TendonLengths || height == neutral {
        return Ok(height.tendon_mm());
    }
    let geo = match geo {
        Some(g) => g,
        None => Arc::new(KneeGeometry::parametric(params)?),
    };
    let pole = |tendon: f64| {
        let p = FullKneeParams {
            patellar_tendon_mm: tendon,
            ..params.clone()
        };
        pole_height_mm(&p, Some(geo.clone()))
    };
    let l0 = neutral.tendon_mm();
    let h0 = pole(l0)?;
    let target = h0 + (height.blackburne_peel() - neutral.blackburne_peel()) * articular_length_mm(params);
    // secant from neutral and a first step of the pole's offset (the
    // tendon runs nearly along S-I)
    let (mut a, mut ha) = (l0, h0);
    let mut b = (l0 + (target - h0)).clamp(TENDON_RANGE_MM.0, TENDON_RANGE_MM.1);
    let mut hb = pole(b)?;
    for _ in 0..MAX_ITERATIONS {
        if (hb - target).abs() <= TOLERANCE_MM {
            return Ok(b);
        }
        let slope = (hb - ha) / (b - a);
        if !(slope.is_finite() && slope > 0.0) {
            break;
        }
        let c = (b + (target - hb) / slope).clamp(TENDON_RANGE_MM.0, TENDON_RANGE_MM.1);
        (a, ha) = (b, hb);
        b = c;
        hb = pole(b)?;
    }
    if (hb - target).abs() <= TOLERANCE_MM {
        return Ok(b);
    }
    Err(HeightError::NoTendon {
        height,
        target_mm: target,
        tendon_mm: b,
        pole_mm: hb,
    })
}

/// `params` with the tendon of `height` under its height rule
/// ([`tendon_mm`]).
pub fn params_for(
    params: &FullKneeParams,
    geo: Option<Arc<KneeGeometry>>,
    height: PatellaHeight,
) -> Result<FullKneeParams, HeightError> {
    Ok(FullKneeParams {
        patellar_tendon_mm: tendon_mm(params, geo, height)?,
        ..params.clone()
    })
}
