//! Import of the three real TKA contact surfaces in `shared/geometry/tka-dm`
//! (binary STL in metres): triangle counts and bounding boxes as its README
//! states, and the full knee model running contact against them. Skipped
//! with a message when the shared folder is absent.

use sim_backend::knee::full::{FullKnee, FullKneeParams, KneeGeometry, place_stl_set};
use sim_backend::knee::{KneeModel, VivoTargets};
use sim_backend::mesh::read_stl;
use std::path::PathBuf;
use std::sync::Arc;

fn dir() -> Option<PathBuf> {
    let d = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/geometry/tka-dm/"));
    if d.join("femoral-component-contact.stl").exists() {
        Some(d)
    } else {
        println!("skipping: {} not present", d.display());
        None
    }
}

#[test]
fn tka_dm_surfaces_import_with_the_documented_counts_and_boxes() {
    let Some(d) = dir() else { return };
    // (file, triangles, bbox min, bbox max) in metres, from the README
    let cases = [
        (
            "femoral-component-contact.stl",
            24_960,
            [-0.0322, -0.0351, -0.0372],
            [0.0342, 0.0198, 0.0378],
        ),
        (
            "patellar-button-contact.stl",
            16_791,
            [0.0012, -0.0190, -0.0190],
            [0.0106, 0.0191, 0.0191],
        ),
        (
            "tibial-insert-contact.stl",
            15_042,
            [-0.0262, 0.0059, -0.0396],
            [0.0207, 0.0154, 0.0396],
        ),
    ];
    for (file, tris, lo, hi) in cases {
        let m = read_stl(d.join(file), 1.0).expect("import");
        assert_eq!(m.triangles.len(), tris, "{file}");
        let bb = m.aabb();
        for k in 0..3 {
            assert!((bb.min[k] - lo[k]).abs() < 6e-5, "{file} min[{k}] {}", bb.min[k]);
            assert!((bb.max[k] - hi[k]).abs() < 6e-5, "{file} max[{k}] {}", bb.max[k]);
        }
        assert!(m.vertices.len() < 3 * tris / 2, "{file}: corners were welded");
    }
}

#[test]
fn full_knee_runs_contact_on_the_tka_dm_surfaces() {
    let Some(d) = dir() else { return };
    // OpenSim axes: x anterior-negative, y superior, z M-L (left);
    // model: x lateral (right knee) = −z, y anterior = −x, z superior = y.
    let set = place_stl_set(
        &d.join("femoral-component-contact.stl"),
        &d.join("tibial-insert-contact.stl"),
        &d.join("patellar-button-contact.stl"),
        [(2, -1.0), (0, -1.0), (1, 1.0)],
        22.0,
    )
    .expect("STL set");
    // the femoral origin rule: distal point at y = 0, posterior point at z = 0
    let fb = set.femur.aabb();
    assert!(fb.min.z < -20.0 && fb.min.y < -25.0, "femur placed: {fb:?}");
    let p = FullKneeParams::default();
    let geo = Arc::new(KneeGeometry::from_meshes(&set.femur, &set.insert, &set.button, &p).expect("geometry"));
    assert_eq!(geo.triangles, [24_960, 15_042, 16_791]);
    let mut knee = FullKnee::with_geometry(p, geo).expect("model");
    let targets = VivoTargets::study(45.0, 200.0, false);
    let mut o = knee.step(&targets, 100.0, 0.001);
    for i in 0..600 {
        let quad = 100.0 + (i as f64).min(400.0);
        o = knee.step(&targets, quad, 0.001);
    }
    let det = *knee.details();
    println!(
        "DM contact: pf {:?} tf {:?} pt {:.1} details {det:?}",
        o.pf_force_n, o.tf_contact_n, o.patellar_tendon_n
    );
    assert!(o.pf_force_n.iter().all(|v| v.is_finite()));
    assert!(o.pf_force_n[1] > 50.0, "P-F contact carries load: {:?}", o.pf_force_n);
    assert!(
        o.tf_contact_n[0] > 20.0 && o.tf_contact_n[1] > 20.0,
        "both condyles: {:?}",
        o.tf_contact_n
    );
    assert!(det.contacts[0] > 10 && det.contacts[1] > 10);
    assert!(det.patella_residual_n < 1.0, "equilibrium: {}", det.patella_residual_n);
}
