//! The deep knee bend to 120° of the sensitivity study (`--max-flexion
//! 120`): every equilibrium solve past 80° is checked, and the quadriceps
//! strap must wrap the trochlea in deep flexion, for the neutral set, for
//! the quadriceps sagittal angle at +2 SD (the case that lost the T-F
//! contact when the condylar surface ended at 125°) and for the patellar
//! tendon at −2 SD (50 mm: the patella ran off the end of a 100° trochlear
//! arc).

use sim_backend::knee::full::{FullKnee, FullKneeParams, KneeGeometry};
use sim_backend::knee::{KneeModel, VivoTargets};
use std::sync::Arc;

fn dkb_to_120(params: FullKneeParams, geo: Arc<KneeGeometry>, label: &str) {
    let mut k = FullKnee::with_geometry(params, geo).expect("model");
    let (mut solves, mut failed, mut worst, mut last) = (0usize, 0usize, 0.0_f64, 0u64);
    let (mut max_flex, mut wrap_at_top, mut pf_at_top) = (0.0_f64, 0.0, 0.0);
    let steps = (1.0 / 0.015 / 0.001) as usize;
    for i in 0..=steps {
        let t = i as f64 * 0.001;
        let flex = 60.0 * (1.0 - (std::f64::consts::TAU * 0.015 * t).cos());
        let o = k.step(&VivoTargets::study(flex, 200.0, true), 500.0, 0.001);
        assert!(
            o.pf_force_n.iter().all(|v| v.is_finite()),
            "{label}: finite at {flex:.1}°"
        );
        assert!(!k.equilibrium_lost(), "{label}: equilibrium lost at {flex:.1}°");
        let d = *k.details();
        if d.solves == last {
            continue;
        }
        last = d.solves;
        if flex > max_flex {
            max_flex = flex;
            wrap_at_top = o.wrap_force_n;
            pf_at_top = (o.pf_force_n[0].powi(2) + o.pf_force_n[1].powi(2) + o.pf_force_n[2].powi(2)).sqrt();
        }
        if flex < 80.0 {
            continue;
        }
        solves += 1;
        if !d.converged {
            failed += 1;
        }
        worst = worst.max(d.patella_residual_n).max(d.tibia_residual);
    }
    println!(
        "{label}, 80–120°: {solves} solves, {failed} not converged, worst residual {worst:.2} N; \
         at {max_flex:.1}°: wrap {wrap_at_top:.1} N, |P-F| {pf_at_top:.1} N"
    );
    assert!(max_flex > 119.9, "{label}: reached {max_flex:.1}°");
    assert!(failed * 100 <= solves, "{label}: {failed} of {solves} solves failed");
    assert!(worst < 10.0, "{label}: worst residual {worst:.1} N (quadriceps 500 N)");
    assert!(wrap_at_top > 50.0, "{label}: strap wraps at 120°: {wrap_at_top:.1} N");
    assert!(
        (250.0..1000.0).contains(&pf_at_top),
        "{label}: |P-F| at 120°: {pf_at_top:.1} N"
    );
}

#[test]
fn dkb_to_120_degrees_converges_and_wraps() {
    let p = FullKneeParams::default();
    let geo = Arc::new(KneeGeometry::parametric(&p).expect("geometry"));
    dkb_to_120(p.clone(), geo.clone(), "neutral");
    let steep = FullKneeParams {
        quad_sagittal_deg: p.quad_sagittal_deg + 5.0,
        ..p.clone()
    };
    dkb_to_120(steep, geo.clone(), "quadriceps sagittal +2 SD");
    let short = FullKneeParams {
        patellar_tendon_mm: p.patellar_tendon_mm - 10.0,
        ..p
    };
    dkb_to_120(short, geo, "patellar tendon −2 SD");
}
