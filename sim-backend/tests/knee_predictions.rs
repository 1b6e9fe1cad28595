//! Baja (40 mm) and alta (80 mm) patellar tendons run with the neutral-
//! calibrated parameters — predictions, not fits. Prints the P-F force
//! (A-P, S-I, resultant), T-F compressive load and wrap contact over
//! flexion (recorded in docs/knee-model.md) and checks they are physical.

use sim_backend::knee::full::PatellaHeight;
use sim_backend::knee::full::protocols::{Phase, predict_height};

#[test]
fn baja_and_alta_predictions() {
    let mut wrap80 = Vec::new();
    for h in [PatellaHeight::Baja, PatellaHeight::Neutral, PatellaHeight::Alta] {
        let s = predict_height(h, 1, 80.0).expect("dkb");
        println!("{h:?} ({} mm tendon), flexing:", h.tendon_mm());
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
        let s = predict_height(h, 1, 80.0).expect("dkb");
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
    let s = predict_height(PatellaHeight::Neutral, 1, 80.0).expect("dkb");
    for d in [15.0, 45.0, 60.0] {
        let arm = quad_moment_arm_mm(&s, Phase::Flexing, d).expect("window");
        println!("neutral quadriceps moment arm at {d}°: {arm:.1} mm");
        // the strap lengthens with flexion by a lever of a few centimetres
        assert!(arm > 15.0 && arm < 80.0, "{arm}");
    }
}
