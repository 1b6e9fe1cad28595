//! Triangle meshes for the implant surfaces: the mesh type itself, binary
//! and ASCII STL import, a parametric cruciate-retaining implant set, and
//! narrow-band signed-distance fields that the contact model samples.
//!
//! Units are millimetres throughout this module; STL files in metres are
//! scaled on import (see [`stl::read_stl`]).

pub mod geom;
pub mod parametric;
pub mod sdf;
mod sdf_band;
pub mod stl;
pub mod trimesh;

pub use parametric::{FemurDims, ImplantDims, InsertDims, LateralProfile, PatellaDims};
pub use sdf::{SdfError, SignedDistanceField};
pub use stl::{StlError, read_stl, read_stl_bytes};
pub use trimesh::{Aabb, MeshError, TriMesh};
