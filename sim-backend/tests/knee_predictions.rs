//! Baja and alta (their tendons from the calibrated set's height rule:
//! where RIG.md's Blackburne–Peel ratios put the patella) run with the
//! neutral-calibrated parameters — predictions, not fits. Prints the P-F force
//! (A-P, S-I, resultant), T-F compressive load and wrap contact over
//! flexion (recorded in docs/knee-model.md) and checks they are physical.

use sim_backend::knee::full::PatellaHeight;
use sim_backend::knee::full::protocols::{Phase, predict_height};

#[test]
fn baja_and_alta_predictions() {
    let mut wrap80 = Vec::new();
    for h in [PatellaHeight::Baja, PatellaHeight::Neutral, PatellaHeight::Alta] {
        let (tendon, s) = predict_height(h, 1, 80.0).expect("dkb");
        println!("{h:?} ({tendon:.2} mm tendon), flexing:");
        println!("  flex   P-F ap    P-F si   |P-F|    T-F comp  wrap");
        for d in [15.0, 30.0, 45.0, 60.0, 70.0, 80.0] {
            let x = s
                .iter()
                .find(|x| x.phase == Phase::Flexing && x.flexion_deg == d)
                .expect("sample");
            println!(
                "  {:>4}  {:>8.1}  {:>8.1}  {:>7.1}  {:>8.1}  {:>6.1}",
                d, x.pf_force_n[1], x.pf_force_n[2], x.pf_resultant_n, x.tf_compression_n, x.wrap_force_n
            );
            assert!(x.pf_resultant_n.is_finite() && x.pf_resultant_n < 2000.0);
            assert!(x.tf_compression_n > 0.0);
            if d == 80.0 {
                wrap80.push(x.wrap_force_n);
            }
        }
    }
    // a lower patella wraps the quadriceps strap earlier
    assert!(
        wrap80[0] >= wrap80[1] && wrap80[1] >= wrap80[2],
        "wrap at 80°: {wrap80:?}"
    );
    assert!(wrap80[0] > 0.0, "baja wraps by 80°");
}

/// Lowest-point motion and axial rotation of baja and alta, predicted: the
/// medial-lateral difference is set by the condyles' shape alone (I-E held,
/// the femur level), so it is the same for every patella height; the common
/// motion (the femur's A-P position on the insert) is not.
#[test]
fn baja_and_alta_lowest_points() {
    let mut diff80 = Vec::new();
    for h in [PatellaHeight::Baja, PatellaHeight::Neutral, PatellaHeight::Alta] {
        let (_, s) = predict_height(h, 1, 80.0).expect("dkb");
        let at = |d: f64| {
            s.iter()
                .find(|x| x.phase == Phase::Flexing && x.flexion_deg == d)
                .expect("sample")
        };
        let x0 = at(0.0);
        println!("{h:?}, flexing: flex  Δmedial AP  Δlateral AP  axial rot  tibia AP  Ad-Ab");
        for d in (0..=80).step_by(10) {
            let x = at(d as f64);
            let dm = x.lowest_points_mm[0][1] - x0.lowest_points_mm[0][1];
            let dl = x.lowest_points_mm[1][1] - x0.lowest_points_mm[1][1];
            println!(
                "  {d:>4}  {dm:>10.2}  {dl:>11.2}  {:>9.2}  {:>8.2}  {:>5.2}",
                x.axial_rotation_deg, x.tf_kinematics[4], x.tf_kinematics[1]
            );
            assert!(x.axial_rotation_deg.is_finite() && x.tf_kinematics[1].abs() < 3.0);
            if d == 80 {
                diff80.push(dm - dl);
            }
        }
    }
    for d in &diff80 {
        assert!((d - diff80[1]).abs() < 0.5, "medial − lateral at 80°: {diff80:?}");
    }
}

#[test]
fn quadriceps_moment_arm_is_physical() {
    use sim_backend::knee::full::protocols::quad_moment_arm_mm;
    let (_, s) = predict_height(PatellaHeight::Neutral, 1, 80.0).expect("dkb");
    for d in [15.0, 45.0, 60.0] {
        let arm = quad_moment_arm_mm(&s, Phase::Flexing, d).expect("window");
        println!("neutral quadriceps moment arm at {d}°: {arm:.1} mm");
        // the strap lengthens with flexion by a lever of a few centimetres
        assert!(arm > 15.0 && arm < 80.0, "{arm}");
    }
}

/// RIG.md's two statements of the heights (issue 21, fifth pass): under
/// `tendon_lengths` the presets are the listed 40 / 60 / 80 mm, whose pole
/// steps (≈ 19 mm) are about twice and three times the Blackburne–Peel
/// steps for this button (9.8 and 6.6 mm); under `blackburne_peel` the baja and alta tendons put the
/// button's inferior articular pole (BP − 0.8) × its articular length from
/// neutral's, read on the model.
#[test]
fn patella_heights_follow_the_height_rule() {
    use sim_backend::knee::full::protocols_height::{articular_length_mm, pole_height_mm, tendon_mm};
    use sim_backend::knee::full::{FullKneeParams, HeightRule, KneeGeometry};
    use std::sync::Arc;
    let listed = FullKneeParams {
        patella_heights: HeightRule::TendonLengths,
        ..FullKneeParams::default()
    };
    let geo = Arc::new(KneeGeometry::parametric(&listed).expect("geometry"));
    for h in [PatellaHeight::Baja, PatellaHeight::Neutral, PatellaHeight::Alta] {
        assert_eq!(tendon_mm(&listed, Some(geo.clone()), h).expect("tendon"), h.tendon_mm());
    }
    let bp = FullKneeParams {
        patella_heights: HeightRule::BlackburnePeel,
        ..FullKneeParams::default()
    };
    let len = articular_length_mm(&bp);
    assert!(
        (len - 32.8).abs() < 0.1,
        "the DM button's articular length: {len:.2} mm"
    );
    let pole = |t: f64| {
        let p = FullKneeParams {
            patellar_tendon_mm: t,
            ..bp.clone()
        };
        pole_height_mm(&p, Some(geo.clone())).expect("pole")
    };
    let p0 = pole(60.0);
    let listed_step = p0 - pole(40.0);
    println!("pole at 30°: neutral {p0:.2} mm, 20 mm shorter tendon {listed_step:.2} mm lower");
    // RIG.md's baja step is 0.3 × the articular length: 9.8 mm
    assert!(listed_step > 1.5 * 0.3 * len, "{listed_step:.2} mm");
    assert_eq!(
        tendon_mm(&bp, Some(geo.clone()), PatellaHeight::Neutral).expect("tendon"),
        60.0
    );
    for h in [PatellaHeight::Baja, PatellaHeight::Alta] {
        let t = tendon_mm(&bp, Some(geo.clone()), h).expect("tendon");
        let step = pole(t) - p0;
        let want = (h.blackburne_peel() - 0.8) * len;
        println!("{h:?}: {t:.2} mm tendon, pole {step:+.2} mm from neutral (ratios: {want:+.2} mm)");
        assert!((step - want).abs() < 0.06, "{h:?}: {step:.3} vs {want:.3} mm");
        // between neutral's and the listed length
        assert!(
            (t - 60.0).signum() == (h.tendon_mm() - 60.0).signum() && (t - 60.0).abs() < 20.0,
            "{t}"
        );
    }
}
