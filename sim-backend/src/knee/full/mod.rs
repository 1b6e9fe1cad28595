//! The full knee model of issue 3: rigid femur, tibia and patella fixture
//! with their load-sensing bushings, elastic-foundation contact over
//! triangle meshes (parametric or STL), wrapping Kevlar straps and the
//! VIVO's load-controlled Grood–Suntay chain, solved as a quasi-static
//! equilibrium. Formulation, parameters and validation:
//! `docs/knee-model.md`.

mod active;
pub mod contact;
mod equilibrium;
pub mod foundation;
pub mod geometry;
pub mod grood_suntay;
mod init;
pub mod model;
pub mod params;
pub mod protocols;
pub mod protocols_height;
pub mod straps;
pub mod wrap_onset;
pub mod wrap_path;

pub use geometry::{GeometryError, KneeGeometry, StlSet, place_stl_set};
pub use model::{FullKnee, FullKneeDetails};
pub use params::{FullKneeParams, HeightRule, ParamError, PatellaHeight};
