//! The quadriceps strap's wrap on the full knee through the daemon's loop
//! (issue 21): `kneerig sim dkb` on the lockstep clock, one cycle to 110°
//! for each patella height, with the calibrated set (its baja and alta
//! tendons where RIG.md's Blackburne–Peel ratios put the patella,
//! docs/knee-model.md §4 "Fifth pass"). What the rig showed: neutral and
//! baja wrapping the femur by ≈ 60–65° and more with flexion, alta less.
//! The calibrated mesh (the dev profile builds the knee optimised), at
//! 0.05 Hz (20 s of rig time per height).

use kneerig::study::dkb::{Direction, DkbOptions, DkbReport, run_dkb};
use kneerig::study::execute::RunContext;
use kneerig::study::{Patella, StudyRig};

/// The built-in study rig plus `extra` `[sim.full_knee]` lines. (The
/// coarse mesh of `tests/study.rs` faults the neutral run on `quad_rate`
/// while extending through ≈ 100° at this speed: a 67 kN/s step of the
/// strap force there.)
fn rig(dir: &std::path::Path, extra: &str) -> StudyRig {
    let text = kneerig::study::setup::BUILTIN_TEXT;
    assert!(
        text.trim_end().ends_with("[sim.full_knee]"),
        "the built-in config changed its last table"
    );
    let p = dir.join("study.toml");
    std::fs::write(&p, format!("{}\n{extra}", text.trim_end())).unwrap();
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
fn neutral_and_baja_wrap_by_65_degrees_and_alta_less_than_neutral() {
    let [baja, neutral, alta] = [Patella::Baja, Patella::Neutral, Patella::Alta].map(|p| dkb(p, ""));
    let onsets = [onset(&baja), onset(&neutral), onset(&alta)];
    println!("wrap onsets (> 5 % of the quadriceps load), baja / neutral / alta: {onsets:?}");
    for d in (0..=110).step_by(5) {
        let d = d as f64;
        let (b, n, a) = (at(&baja, d), at(&neutral, d), at(&alta, d));
        println!(
            "{d:5}°  wrap {:7.1} {:7.1} {:7.1} N   |P-F| / quad {:5.1} {:5.1} {:5.1} %",
            b.0,
            n.0,
            a.0,
            b.1 / 5.0,
            n.1 / 5.0,
            a.1 / 5.0
        );
    }
    // the rig: neutral and baja wrap beyond about 60°, carrying part of
    // the quadriceps load into the femur, more with flexion (baja touches
    // the cortex above the groove from early flexion, docs/knee-model.md
    // §5: growing from 60° or its onset, whichever comes later)
    for (name, r, o) in [("baja", &baja, onsets[0]), ("neutral", &neutral, onsets[1])] {
        let o = o.unwrap_or_else(|| panic!("{name} wraps"));
        assert!(o <= 65.0, "{name}: wrap above 5 % of the quadriceps load from {o}°");
        let mut last = 0.0;
        for d in (o.max(60.0) as usize..=110).step_by(5) {
            let w = at(r, d as f64).0;
            assert!(w > last, "{name} wrap at {d}°: {w:.1} N after {last:.1} N");
            last = w;
        }
    }
    // a lower patella wraps more at every angle, and sooner (the earlier
    // version of this test's ordering, kept)
    for d in (50..=110).step_by(5) {
        let (b, n, a) = (at(&baja, d as f64).0, at(&neutral, d as f64).0, at(&alta, d as f64).0);
        assert!(b + 1.0 >= n && n + 1.0 >= a, "at {d}°: {b:.1} / {n:.1} / {a:.1} N");
    }
    assert!(onsets[0] < onsets[1], "baja's onset after neutral's: {onsets:?}");
    // alta wraps less than neutral at every degree up to 80°
    for d in 0..=80 {
        let (a, n) = (at(&alta, d as f64).0, at(&neutral, d as f64).0);
        assert!(a <= n && (n < 1.0 || a < n), "at {d}°: alta {a:.1} N, neutral {n:.1} N");
    }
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
