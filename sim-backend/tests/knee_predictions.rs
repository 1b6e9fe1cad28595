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
