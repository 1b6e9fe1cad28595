//! The quadriceps strap's wrap on the full knee through the daemon's loop
//! (issue 21): `kneerig sim dkb` on the lockstep clock, one cycle to 110°
//! for each patella height. The strap wraps the femur (arc, straight groove
//! and cortex above it) in baja before neutral, alta least; the wrap force
//! grows with flexion once it wraps. The study's onset (≈ 60° in neutral)
//! is not reproduced (docs/knee-model.md §4), so the assertions are the
//! orderings and the onsets the model has. The full knee is slow in the
//! dev profile: a coarse mesh, 0.05 Hz (20 s of rig time per height).

use kneerig::study::dkb::{Direction, DkbOptions, DkbReport, run_dkb};
use kneerig::study::execute::RunContext;
use kneerig::study::{Patella, StudyRig};

/// Coarse geometry as in `tests/study.rs` (P-F within 0.5 % of the
/// calibrated mesh), plus `extra` `[sim.full_knee]` lines.
fn rig(dir: &std::path::Path, extra: &str) -> StudyRig {
    let text = kneerig::study::setup::BUILTIN_TEXT;
    assert!(
        text.trim_end().ends_with("[sim.full_knee]"),
        "the built-in config changed its last table"
    );
    let p = dir.join("study.toml");
    std::fs::write(
        &p,
        format!("{}\nmesh_edge_mm = 1.5\nsdf_spacing_mm = 1.0\n{extra}", text.trim_end()),
    )
    .unwrap();
    StudyRig::load(&p).unwrap()
}

fn dkb(patella: Patella, extra: &str) -> DkbReport {
    let dir = tempfile::tempdir().unwrap();
    let opts = DkbOptions {
        patella,
        max_flexion_deg: 110.0,
        cycles: 1,
        frequency_hz: 0.05,
    };
    let ctx = RunContext {
        data_dir: Some(dir.path().to_path_buf()),
        ..RunContext::default()
    };
    let r = run_dkb(&rig(dir.path(), extra), &opts, &ctx).unwrap();
    assert!(r.all_completed(), "{patella:?}: {:?}", r.runs);
    r
}

/// Flexing wrap force (N) and |P-F| (N) at `deg`.
fn at(r: &DkbReport, deg: f64) -> (f64, f64) {
    let s = r
        .samples
        .iter()
        .find(|s| s.phase == Direction::Flexing && s.flexion_deg == deg)
        .unwrap_or_else(|| panic!("no flexing sample at {deg}°"));
    (s.wrap_force_n, s.pf_force_n.resultant)
}

/// First flexing degree with a wrap force above 5 % of the quadriceps load.
fn onset(r: &DkbReport) -> Option<f64> {
    r.samples
        .iter()
        .filter(|s| s.phase == Direction::Flexing)
        .find(|s| s.wrap_force_n > 0.05 * s.quad_force_n)
        .map(|s| s.flexion_deg)
}

#[test]
fn the_strap_wraps_earliest_in_baja_and_least_in_alta() {
    let [baja, neutral, alta] = [Patella::Baja, Patella::Neutral, Patella::Alta].map(|p| dkb(p, ""));
    let onsets = [onset(&baja), onset(&neutral), onset(&alta)];
    println!("wrap onsets (> 5 % of the quadriceps load), baja / neutral / alta: {onsets:?}");
    for d in (50..=110).step_by(5) {
        let d = d as f64;
        let (b, n, a) = (at(&baja, d).0, at(&neutral, d).0, at(&alta, d).0);
        println!("{d:5}°  wrap {b:7.1} {n:7.1} {a:7.1} N");
        // a lower patella wraps more at every angle; alta least
        assert!(b + 1.0 >= n && n + 1.0 >= a, "at {d}°: {b:.1} / {n:.1} / {a:.1} N");
    }
    // baja: above 5 % by 80° (the study: by ≈ 60°), growing with flexion
    let b = onsets[0].expect("baja wraps");
    assert!(b <= 80.0, "baja onset {b}°");
    let mut last = 0.0;
    for d in (b as usize..=110).step_by(5) {
        let w = at(&baja, d as f64).0;
        assert!(w > last, "baja wrap at {d}°: {w:.1} N after {last:.1} N");
        last = w;
    }
    // neutral: by 110° (the study: by ≈ 60°), after baja
    let n = onsets[1].expect("neutral wraps by 110°");
    assert!(n > b && n <= 110.0, "neutral onset {n}°");
    assert!(at(&neutral, 110.0).0 > at(&neutral, n).0);
    // alta: no wrap up to 80°, and never more than neutral
    assert!(at(&alta, 80.0).0 < 1.0);
    // the neutral calibration's 80° P-F resultant stays within 110 % ± 15 %
    let pf80 = at(&neutral, 80.0).1 / 500.0;
    assert!(
        (0.935..=1.265).contains(&pf80),
        "neutral |P-F| / quadriceps at 80°: {pf80:.3}"
    );
}

#[test]
fn the_straight_groove_above_the_arc_brings_the_baja_wrap_forward() {
    // the line model's arc alone (the model before issue 21) against the
    // strap over the straight groove and cortex too
    let arc_only = dkb(
        Patella::Baja,
        "wrap_band_flanks = false\nwrap_proximal_surface = false\n",
    );
    let whole = dkb(Patella::Baja, "");
    let first = |r: &DkbReport| {
        r.samples
            .iter()
            .filter(|s| s.phase == Direction::Flexing)
            .find(|s| s.wrap_force_n > 0.5)
            .map(|s| s.flexion_deg)
            .expect("baja wraps")
    };
    let (before, after) = (first(&arc_only), first(&whole));
    println!("baja wrap onset: {before}° (arc only), {after}° (arc, groove, cortex)");
    assert!(after + 3.0 <= before, "onset {after}° vs {before}°");
    // once both wrap they carry about the same load (within 10 %)
    let (a, b) = (at(&whole, 100.0).0, at(&arc_only, 100.0).0);
    assert!((a - b).abs() < 0.1 * b, "at 100°: {a:.1} vs {b:.1} N");
}
