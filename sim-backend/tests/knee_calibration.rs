//! The full knee against the neutral numbers of RIG.md, reached through
//! physical parameters only: isolated quadriceps loading at 15–60°, the DKB
//! peak P-F resultant at 80°, and the qualitative kinematic trends.

use sim_backend::knee::full::protocols::{
    DkbConfig, DkbSample, IsolatedConfig, Phase, deep_knee_bend, isolated_loading,
};
use sim_backend::knee::full::{FullKneeParams, KneeGeometry};
use std::sync::{Arc, OnceLock};

fn geometry() -> Arc<KneeGeometry> {
    static G: OnceLock<Arc<KneeGeometry>> = OnceLock::new();
    G.get_or_init(|| Arc::new(KneeGeometry::parametric(&FullKneeParams::default()).expect("geometry")))
        .clone()
}

fn dkb() -> &'static [DkbSample] {
    static S: OnceLock<Vec<DkbSample>> = OnceLock::new();
    S.get_or_init(|| {
        deep_knee_bend(
            &FullKneeParams::default(),
            Some(geometry()),
            &DkbConfig {
                cycles: 1,
                ..Default::default()
            },
        )
        .expect("dkb")
    })
}

fn at(phase: Phase, deg: f64) -> DkbSample {
    *dkb()
        .iter()
        .find(|s| s.phase == phase && s.flexion_deg == deg)
        .expect("sample")
}

#[test]
fn isolated_loading_matches_the_neutral_calibration() {
    let r = isolated_loading(&FullKneeParams::default(), Some(geometry()), &IsolatedConfig::default()).expect("run");
    for p in &r {
        println!(
            "{:>3}°: P-F [ml {:7.1}, ap {:7.1}, si {:7.1}] N, PT {:6.1} N, T-F {:6.1} N",
            p.flexion_deg, p.pf_force_n[0], p.pf_force_n[1], p.pf_force_n[2], p.patellar_tendon_n, p.tf_compression_n
        );
    }
    let ap: Vec<f64> = r.iter().map(|p| p.pf_force_n[1]).collect();
    let e15 = (ap[0] - 127.2) / 127.2;
    let e60 = (ap[3] - 963.5) / 963.5;
    assert!(e15.abs() < 0.15, "15°: {:.1} N ({:+.1} %)", ap[0], e15 * 100.0);
    assert!(e60.abs() < 0.15, "60°: {:.1} N ({:+.1} %)", ap[3], e60 * 100.0);
    assert!(ap.windows(2).all(|w| w[1] > w[0]), "monotonic in flexion: {ap:?}");
    for p in &r {
        assert!(
            p.pf_force_n[0].abs() < 111.0 && p.pf_force_n[2].abs() < 111.0,
            "other components {:?}",
            p.pf_force_n
        );
    }
}

#[test]
fn dkb_peak_resultant_at_80_degrees() {
    let peak = at(Phase::Flexing, 80.0)
        .pf_resultant_n
        .max(at(Phase::Extending, 80.0).pf_resultant_n);
    let target = 1.10 * 500.0;
    println!(
        "DKB neutral peak P-F resultant at 80°: {peak:.1} N ({:.1} % of quad)",
        peak / 5.0
    );
    assert!((peak - target).abs() / target < 0.15, "{peak} N vs {target} N");
}

#[test]
fn dkb_qualitative_trends() {
    let f = |d| at(Phase::Flexing, d);
    // tibia translates posteriorly relative to the femur with flexion
    assert!(
        f(60.0).tf_kinematics[4] < f(0.0).tf_kinematics[4] - 1.0,
        "A-P {} → {}",
        f(0.0).tf_kinematics[4],
        f(60.0).tf_kinematics[4]
    );
    // patella translates medially with flexion (M-L negative = medial)
    assert!(
        f(80.0).pf_kinematics[3] < f(20.0).pf_kinematics[3] - 1.0,
        "M-L {} → {}",
        f(20.0).pf_kinematics[3],
        f(80.0).pf_kinematics[3]
    );
    // P-F I-E rotation negligible
    for s in dkb() {
        assert!(
            s.pf_kinematics[2].abs() < 6.0,
            "P-F I-E {} at {}",
            s.pf_kinematics[2],
            s.flexion_deg
        );
    }
    // S-I component: friction makes it more superior while flexing than
    // while extending, and it changes sign between directions somewhere.
    let mut flips = Vec::new();
    for d in 20..=75 {
        let (a, b) = (f(d as f64).pf_force_n[2], at(Phase::Extending, d as f64).pf_force_n[2]);
        assert!(a > b, "S-I at {d}°: flexing {a} extending {b}");
        if a > 0.0 && b < 0.0 {
            flips.push(d);
        }
    }
    let pf_ie = dkb().iter().map(|s| s.pf_kinematics[2].abs()).fold(0.0, f64::max);
    println!(
        "tibia A-P {:.2} → {:.2} (60°) → {:.2} mm (80°); patella M-L {:.2} (20°) → {:.2} mm (80°); |P-F I-E| ≤ {pf_ie:.2}°",
        f(0.0).tf_kinematics[4],
        f(60.0).tf_kinematics[4],
        f(80.0).tf_kinematics[4],
        f(20.0).pf_kinematics[3],
        f(80.0).pf_kinematics[3]
    );
    println!(
        "S-I flips at {flips:?}; 60°: {:.1} N flexing, {:.1} N extending",
        f(60.0).pf_force_n[2],
        at(Phase::Extending, 60.0).pf_force_n[2]
    );
    let flips = flips.len();
    assert!(flips > 0, "S-I sign flips with the direction of motion");
}

/// Lowest-point A-P motion from extension, flexing: `[medial, lateral]` (mm).
fn lowest_motion(s: &[DkbSample], d: f64) -> [f64; 2] {
    let at = |deg: f64| {
        s.iter()
            .find(|x| x.phase == Phase::Flexing && x.flexion_deg == deg)
            .expect("sample")
    };
    let (a, b) = (at(0.0), at(d));
    [
        b.lowest_points_mm[0][1] - a.lowest_points_mm[0][1],
        b.lowest_points_mm[1][1] - a.lowest_points_mm[1][1],
    ]
}

#[test]
fn dkb_lowest_points_and_axial_rotation() {
    let f = |d| at(Phase::Flexing, d);
    println!("flex  medial AP  lateral AP  Δmedial  Δlateral  axial rot  tibia AP  Ad-Ab");
    for d in (0..=80).step_by(10) {
        let s = f(d as f64);
        let m = lowest_motion(dkb(), d as f64);
        println!(
            "{d:>4}  {:>9.2}  {:>10.2}  {:>7.2}  {:>8.2}  {:>9.2}  {:>8.2}  {:>5.2}",
            s.lowest_points_mm[0][1],
            s.lowest_points_mm[1][1],
            m[0],
            m[1],
            s.axial_rotation_deg,
            s.tf_kinematics[4],
            s.tf_kinematics[1]
        );
    }
    // RIG.md: the medial lowest point moves anteriorly about 5 mm, the
    // lateral about 1 mm, over the range. The difference comes from the
    // condylar asymmetry, the common part from where the extensor mechanism
    // holds the femur on the insert (docs/knee-model.md §4): each within
    // 1 mm of RIG.md's figure by 80°, both anterior.
    let [med, lat] = lowest_motion(dkb(), 80.0);
    assert!(med - lat > 3.0, "medial {med:.2} mm vs lateral {lat:.2} mm");
    assert!((med - 5.0).abs() < 1.0, "medial lowest point: {med:.2} mm (≈ +5)");
    assert!(
        lat > 0.0 && (lat - 1.0).abs() < 1.0,
        "lateral lowest point: {lat:.2} mm (≈ +1)"
    );
    // The axial rotation from the lowest points turns steadily with
    // flexion (medial ahead: the tibia internal, negative), by ≥ 4° over 0–80°.
    let rot: Vec<f64> = (0..=80).step_by(10).map(|d| f(d as f64).axial_rotation_deg).collect();
    assert!(
        rot.windows(2).all(|w| w[1] < w[0] + 0.1),
        "rotation with flexion {rot:?}"
    );
    assert!(rot[8] < rot[0] - 4.0, "rotation over 0–80°: {rot:?}");
    // The femur stays level on the insert: Ad-Ab within ±1.5°.
    for s in dkb() {
        assert!(
            s.tf_kinematics[1].abs() < 1.5,
            "Ad-Ab {} at {}",
            s.tf_kinematics[1],
            s.flexion_deg
        );
    }
}
