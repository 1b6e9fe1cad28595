//! Import of the three real TKA contact surfaces in `shared/geometry/tka-dm`
//! (binary STL in metres): triangle counts and bounding boxes as its README
//! states, and the full knee model running contact against them. Skipped
//! with a message when the shared folder is absent.

use sim_backend::knee::full::{FullKnee, FullKneeDetails, FullKneeParams, KneeGeometry, place_stl_set};
use sim_backend::knee::{KneeModel, KneeOutputs, VivoTargets};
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

/// The DM set placed by the femoral origin rule, with the geometry of
/// parameters `p` built on its meshes.
fn dm_geometry(d: &std::path::Path, p: &FullKneeParams) -> Arc<KneeGeometry> {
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
    let geo = Arc::new(KneeGeometry::from_meshes(&set.femur, &set.insert, &set.button, p).expect("geometry"));
    assert_eq!(geo.triangles, [24_960, 15_042, 16_791]);
    geo
}

/// Flexion held, 200 N compression, the quadriceps ramped from 100 to
/// 500 N over 0.4 s and held 0.2 s; the state at the end and the number of
/// ticks with a patella residual above 5 N on the way.
fn ramp_on_dm(d: &std::path::Path, p: FullKneeParams, targets: VivoTargets) -> (KneeOutputs, FullKneeDetails, usize) {
    let geo = dm_geometry(d, &p);
    let mut knee = FullKnee::with_geometry(p, geo).expect("model");
    let mut o = knee.step(&targets, 100.0, 0.001);
    let mut off = 0;
    for i in 0..600 {
        let quad = 100.0 + (i as f64).min(400.0);
        o = knee.step(&targets, quad, 0.001);
        if knee.details().patella_residual_n > 5.0 {
            off += 1;
        }
    }
    let det = *knee.details();
    println!(
        "DM contact: pf {:?} tf {:?} pt {:.1} kinematics {:?} {off} ticks above 5 N details {det:?}",
        o.pf_force_n, o.tf_contact_n, o.patellar_tendon_n, o.tf_kinematics
    );
    (o, det, off)
}

fn assert_seated(o: &KneeOutputs, det: &FullKneeDetails) {
    assert!(o.pf_force_n.iter().all(|v| v.is_finite()));
    assert!(o.pf_force_n[1] > 50.0, "P-F contact carries load: {:?}", o.pf_force_n);
    assert!(
        o.tf_contact_n[0] > 20.0 && o.tf_contact_n[1] > 20.0,
        "both condyles: {:?}",
        o.tf_contact_n
    );
    assert!(det.contacts[0] > 10 && det.contacts[1] > 10);
    assert!(det.converged, "not converged: {det:?}");
    assert!(det.patella_residual_n < 1.0, "equilibrium: {}", det.patella_residual_n);
}

/// 45°, I-E held at 0° as in the DKB.
#[test]
fn full_knee_runs_contact_on_the_tka_dm_surfaces() {
    let Some(d) = dir() else { return };
    let (o, det, _) = ramp_on_dm(&d, FullKneeParams::default(), VivoTargets::study(45.0, 200.0, true));
    assert_seated(&o, &det);
}

/// The tendon hinge 0.5 mm higher than calibrated (9.5 mm, the search's
/// rounding, docs/knee-model.md §4): the set on which the DM runs with free
/// rotations were found to stall.
fn search_rounding() -> FullKneeParams {
    // the extensor set before issue 21's fifth pass, where this was found
    FullKneeParams {
        pt_attach_height_mm: 9.5,
        ..FullKneeParams::before_fifth_pass()
    }
}

/// 30°, I-E and Ad-Ab free (isolated loading's boundary conditions). The
/// DM insert is nearly flat coronally, so the free rotations are soft:
/// Newton from the initial guess wandered 7° off in I-E and stalled at
/// every start flexion, and the run went off the insert. The staged first
/// solve (rotations held, then released) finds the equilibrium near 0°.
#[test]
fn free_rotations_on_the_flat_dm_insert_start_by_a_staged_solve() {
    let Some(d) = dir() else { return };
    let (o, det, _) = ramp_on_dm(&d, search_rounding(), VivoTargets::study(30.0, 200.0, false));
    assert_seated(&o, &det);
    assert!(o.tf_kinematics[2].abs() < 3.0, "I-E {:.2}°", o.tf_kinematics[2]);
}

/// 60°, rotations free, on [`search_rounding`]. Here the quasi-static solves chatter
/// between two near-equilibria of the faceted DM surfaces (the tibia 9°
/// rotated; residuals up to ≈ 2 N against the 0.1 N tolerance, one solve
/// at 40 N: docs/knee-model.md §9). A solve that stalls is made again from
/// the last equilibrium with the rotations held, then released; without
/// that the residual grew to 20–33 N from 0.25 s on and stayed there
/// (≈ 400 of the 600 ticks above 5 N).
#[test]
fn a_stalled_solve_restarts_from_the_last_equilibrium() {
    let Some(d) = dir() else { return };
    let (o, det, off) = ramp_on_dm(&d, search_rounding(), VivoTargets::study(60.0, 200.0, false));
    assert!(off < 50, "{off} ticks with the patella residual above 5 N");
    assert!(o.pf_force_n[1] > 300.0, "P-F {:?}", o.pf_force_n);
    assert!(
        det.patella_residual_n < 2.0,
        "residual at the end {} N",
        det.patella_residual_n
    );
}
