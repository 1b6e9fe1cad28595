//! Physics checks of the full knee: strap stretch bounded by its stiffness,
//! static equilibrium of the patella, no energy growth in a passive release,
//! convergence in solve period and mesh resolution, determinism, parameter
//! validation and TOML overrides.

use sim_backend::knee::full::protocols::{DkbConfig, IsolatedConfig, deep_knee_bend, isolated_loading};
use sim_backend::knee::full::{FullKnee, FullKneeParams, KneeGeometry, ParamError};
use sim_backend::knee::{KneeModel, VivoTargets};
use std::sync::{Arc, OnceLock};

fn geometry() -> Arc<KneeGeometry> {
    static G: OnceLock<Arc<KneeGeometry>> = OnceLock::new();
    G.get_or_init(|| Arc::new(KneeGeometry::parametric(&FullKneeParams::default()).expect("geometry")))
        .clone()
}

fn knee() -> FullKnee {
    FullKnee::with_geometry(FullKneeParams::default(), geometry()).expect("model")
}

/// A short DKB step by step, checking every solve.
#[test]
fn strap_stretch_and_patella_equilibrium_hold_through_a_dkb() {
    let mut k = knee();
    let mut worst_res: f64 = 0.0;
    let mut worst_stretch: f64 = 0.0;
    let mut last = 0;
    for i in 0..=33_350 {
        let t = i as f64 * 0.001;
        let flex = 40.0 * (1.0 - (std::f64::consts::TAU * 0.015 * t).cos());
        let o = k.step(&VivoTargets::study(flex, 200.0, true), 500.0, 0.001);
        let d = *k.details();
        if d.solves == last {
            continue;
        }
        last = d.solves;
        assert!(d.converged, "solve {} at {flex:.1}° did not converge", d.solves);
        assert!(
            d.tibia_residual <= 0.1,
            "tibial load DoFs off their VIVO loads: {}",
            d.tibia_residual
        );
        worst_res = worst_res.max(d.patella_residual_n);
        // the softplus law never stretches beyond T/k plus its 2 µm transition width
        let allowed = o.patellar_tendon_n / d.patellar_tendon_stiffness_n_mm + 0.002 * 3.0;
        assert!(
            d.patellar_tendon_stretch_mm <= allowed,
            "stretch {} > {}",
            d.patellar_tendon_stretch_mm,
            allowed
        );
        worst_stretch = worst_stretch.max(d.patellar_tendon_stretch_mm);
    }
    println!("worst patella force residual {worst_res:.4} N, worst tendon stretch {worst_stretch:.4} mm");
    assert!(worst_res <= FullKneeParams::default().tol_force_n * 3.0_f64.sqrt());
    assert!(worst_stretch < 0.1, "inextensible: {worst_stretch} mm");
}

/// Quadriceps released from 1000 N to 0 at fixed flexion: the elastic energy
/// stored in contacts and straps must not grow.
#[test]
fn energy_does_not_grow_in_a_passive_release() {
    let mut k = knee();
    let targets = VivoTargets::study(45.0, 200.0, false);
    for _ in 0..200 {
        k.step(&targets, 1000.0, 0.001);
    }
    let mut last = f64::INFINITY;
    let mut solves = 0;
    for i in 0..2000 {
        let quad = 1000.0 * (1.0 - i as f64 / 2000.0);
        k.step(&targets, quad, 0.001);
        let d = *k.details();
        if d.solves != solves {
            solves = d.solves;
            assert!(
                d.elastic_energy_j <= last + 1e-7,
                "energy grew: {} → {} J at {quad} N",
                last,
                d.elastic_energy_j
            );
            last = d.elastic_energy_j;
        }
    }
    println!("stored energy after release: {last:.5} J");
}

#[test]
fn results_converge_with_the_solve_period() {
    let mut out = Vec::new();
    for period in [2.0, 5.0, 10.0, 20.0] {
        let p = FullKneeParams {
            solve_period_ms: period,
            ..Default::default()
        };
        let s = deep_knee_bend(
            &p,
            Some(geometry()),
            &DkbConfig {
                cycles: 1,
                max_flexion_deg: 80.0,
                ..Default::default()
            },
        )
        .expect("dkb");
        let pick = |deg: f64| {
            s.iter()
                .find(|x| x.flexion_deg == deg)
                .map(|x| x.pf_resultant_n)
                .unwrap_or(f64::NAN)
        };
        out.push((period, pick(30.0), pick(60.0), pick(80.0)));
    }
    for o in &out {
        println!(
            "period {:>4} ms: |P-F| 30° {:.2} N, 60° {:.2} N, 80° {:.2} N",
            o.0, o.1, o.2, o.3
        );
    }
    let r = out[0];
    for o in &out[1..] {
        for (a, b) in [(o.1, r.1), (o.2, r.2), (o.3, r.3)] {
            assert!((a - b).abs() / b < 0.01, "period {} ms: {a} vs {b}", o.0);
        }
    }
}

#[test]
fn results_converge_with_mesh_resolution() {
    let cfg = IsolatedConfig {
        flexions_deg: vec![30.0, 60.0],
        period_s: 2.0,
        cycles: 1,
        ..Default::default()
    };
    let mut out = Vec::new();
    for edge in [1.5, 1.0, 0.7] {
        let p = FullKneeParams {
            mesh_edge_mm: edge,
            ..Default::default()
        };
        let r = isolated_loading(&p, None, &cfg).expect("run");
        out.push((edge, r[0].pf_force_n[1], r[1].pf_force_n[1]));
    }
    for o in &out {
        println!("edge {:.1} mm: P-F A-P 30° {:.1} N, 60° {:.1} N", o.0, o.1, o.2);
    }
    let fine = out[2];
    let mid = out[1];
    assert!((mid.1 - fine.1).abs() / fine.1 < 0.03 && (mid.2 - fine.2).abs() / fine.2 < 0.03);
}

#[test]
fn runs_are_deterministic() {
    let run = || {
        let mut k = knee();
        let mut v = Vec::new();
        for i in 0..500 {
            let o = k.step(
                &VivoTargets::study(30.0 + i as f64 * 0.01, 200.0, true),
                400.0 + i as f64,
                0.001,
            );
            v.push(o.pf_force_n);
        }
        v
    };
    assert_eq!(run(), run());
}

#[test]
fn bad_parameters_are_errors() {
    let p = FullKneeParams {
        friction: 2.0,
        ..Default::default()
    };
    assert!(matches!(
        FullKnee::new(p),
        Err(sim_backend::knee::full::GeometryError::Param(ParamError::OutOfRange {
            name: "friction",
            ..
        }))
    ));
    let p = FullKneeParams {
        patellar_tendon_mm: -1.0,
        ..Default::default()
    };
    assert!(p.validate().is_err());
    let p = FullKneeParams {
        poly_poisson: 0.5,
        ..Default::default()
    };
    assert!(p.validate().is_err());
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let p = FullKneeParams {
            resolve_tension_n: bad,
            ..Default::default()
        };
        assert!(
            matches!(
                p.validate(),
                Err(ParamError::OutOfRange {
                    name: "resolve_tension_n",
                    ..
                })
            ),
            "resolve_tension_n = {bad}"
        );
    }
}

#[test]
fn lateral_condyle_offsets_are_validated_naming_the_value() {
    let mut p = FullKneeParams::default();
    p.implant.femur.lateral.radius_offset_mm = 12.0;
    assert_eq!(
        p.validate(),
        Err(ParamError::OutOfRange {
            name: "implant.femur.lateral.radius_offset_mm",
            value: 12.0,
            why: "must be finite, within ±10 mm of the medial condyle",
        })
    );
    let mut p = FullKneeParams::default();
    p.implant.femur.lateral.distal_ap_mm = f64::NAN;
    let e = p.validate().unwrap_err().to_string();
    assert!(
        e.contains("implant.femur.lateral.distal_ap_mm") && e.contains("NaN"),
        "{e}"
    );
    // a lateral radius would go negative
    let mut p = FullKneeParams::default();
    p.implant.femur.r_posterior = 5.0;
    p.implant.femur.lateral.radius_offset_mm = -6.0;
    let e = p.validate().unwrap_err().to_string();
    assert!(e.contains("radius_offset_mm") && e.contains("-6"), "{e}");
    let p: FullKneeParams = toml::from_str("[implant.femur.lateral]\nradius_offset_mm = 0.0\n").expect("parse");
    assert_eq!(p.implant.femur.lateral.radius_offset_mm, 0.0);
    assert_eq!(
        p.implant.femur.lateral.distal_ap_mm, 2.25,
        "the other offset keeps its default"
    );
    assert!(toml::from_str::<FullKneeParams>("[implant.femur.lateral]\nradius = 1.0\n").is_err());
}

#[test]
fn toml_table_overrides_any_parameter() {
    let p: FullKneeParams =
        toml::from_str("patellar_tendon_mm = 40.0\nq_angle_deg = 5.0\n[implant.femur]\nr_distal = 41.0\n")
            .expect("parse");
    assert_eq!(p.patellar_tendon_mm, 40.0);
    assert_eq!(p.q_angle_deg, 5.0);
    assert_eq!(p.implant.femur.r_distal, 41.0);
    assert_eq!(p.implant.femur.r_mid, 27.0, "others keep their defaults");
    assert!(toml::from_str::<FullKneeParams>("no_such_key = 1.0").is_err());
}

#[test]
fn usable_as_a_trait_object_and_survives_bad_inputs() {
    let mut k: Box<dyn KneeModel> = Box::new(knee());
    assert_eq!(k.name(), "full");
    let t = VivoTargets::study(30.0, 200.0, false);
    k.step(&t, 300.0, 0.001);
    let o = k.step(&t, f64::NAN, 0.001);
    assert!(o.quad_path_mm.is_finite());
    let o = k.step(&t, 300.0, -1.0);
    assert!(o.pf_force_n.iter().all(|v| v.is_finite()));
    assert_eq!(k.outputs().quad_path_mm, o.quad_path_mm);
}

/// The sensitivity study varies five extensor parameters; at ±2 SD each
/// (and two mixed corners) every equilibrium solve of a 0–80° DKB must
/// converge with the patella in equilibrium and the tendon taut.
#[test]
fn sensitivity_corners_converge_through_a_dkb() {
    let sd = [2.5, 5.0, 3.0, 2.5, 2.5];
    let corners: [[f64; 5]; 7] = [
        [2.0, 0.0, 0.0, 0.0, 0.0],
        [-2.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, -2.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 2.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 2.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, -2.0],
        [1.5, -1.5, 1.5, -1.5, 1.5],
    ];
    for c in corners {
        let mut p = FullKneeParams::default();
        p.tuberosity_ap_mm += c[0] * sd[0];
        p.patellar_tendon_mm += c[1] * sd[1];
        p.patella_composite_mm += c[2] * sd[2];
        p.quad_sagittal_deg += c[3] * sd[3];
        p.q_angle_deg += c[4] * sd[4];
        let geo = if c[2] == 0.0 {
            geometry()
        } else {
            Arc::new(KneeGeometry::parametric(&p).expect("geometry"))
        };
        let mut k = FullKnee::with_geometry(p, geo).expect("model");
        let mut last = 0;
        for i in 0..=66_700 {
            let t = i as f64 * 0.001;
            let flex = 40.0 * (1.0 - (std::f64::consts::TAU * 0.015 * t).cos());
            let o = k.step(&VivoTargets::study(flex, 200.0, true), 500.0, 0.001);
            let d = *k.details();
            if d.solves != last {
                last = d.solves;
                assert!(d.converged && d.patella_residual_n < 0.2, "{c:?} at {flex:.1}°: {d:?}");
                assert!(
                    o.patellar_tendon_n > 100.0,
                    "{c:?} at {flex:.1}°: tendon {}",
                    o.patellar_tendon_n
                );
            }
        }
    }
}

/// The Newton tangent (analytic contact, Grood–Suntay map, strap
/// differences) agrees with central differences of the full residual over
/// the free DoFs.
#[test]
fn newton_tangent_matches_finite_differences() {
    let mut k = knee();
    let t = VivoTargets::study(40.0, 200.0, false);
    for _ in 0..100 {
        k.step(&t, 600.0, 0.001);
    }
    let (a, n) = k.jacobian_check(&t, 600.0);
    // flexion (row/column 0) is displacement-controlled: its column is
    // never used (the DoF does not move) and is zeroed by design
    let free = |m: &nalgebra::SMatrix<f64, 12, 12>| m.view((1, 1), (11, 11)).abs().max();
    let scale = free(&n);
    let err = free(&(a - n));
    println!("tangent error {:.2e} of {:.2e}", err, scale);
    assert!(err < 2e-3 * scale, "max |J − J_fd| = {err:e} (scale {scale:e})");
}

/// A start that diverged: with the tuberosity slot far anterior and high
/// (the search's set of docs/knee-model.md §4, tendon hinge at 9.5 mm, with
/// its slot 1 mm lower) and the baja tendon, the first solve at 30° did not
/// converge and the whole DKB ran away (patella metres off the femur). The
/// first solve is now retried from 45°; the run must start in contact and
/// stay in equilibrium.
#[test]
fn a_diverging_first_solve_is_retried_from_another_flexion() {
    // the extensor set before issue 21's fifth pass, where this was found
    let p = FullKneeParams {
        tuberosity_si_mm: -43.5,
        pt_attach_height_mm: 9.5,
        patellar_tendon_mm: 40.0,
        ..FullKneeParams::before_fifth_pass()
    };
    let mut knee = FullKnee::with_geometry(p, geometry()).expect("model");
    for k in 0..=2000 {
        let flex = 20.0 * k as f64 / 2000.0;
        knee.step(&VivoTargets::study(flex, 200.0, true), 500.0, 0.001);
        let d = knee.details();
        let patella = knee.poses()[2].translation.vector;
        assert!(patella.norm() < 150.0, "patella at {patella:?} ({flex:.2}°)");
        if k % 20 == 0 {
            assert!(
                d.patella_residual_n < 2.0,
                "residual {} N at {flex:.2}°",
                d.patella_residual_n
            );
        }
    }
    let o = knee.outputs();
    assert!(o.pf_force_n[1] > 50.0, "P-F contact at 20°: {:?}", o.pf_force_n);
    assert!(
        o.tf_contact_n[0] > 20.0 && o.tf_contact_n[1] > 20.0,
        "T-F {:?}",
        o.tf_contact_n
    );
}
