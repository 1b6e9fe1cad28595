//! Patella height of the three study conditions as a radiograph would read
//! it: the Blackburne–Peel ratio, i.e. the height of the inferior pole of
//! the button's articular surface above the tibial articular surface (the
//! mean S-I of the condyles' lowest points, tibial frame) over the
//! articular surface's length, on the flexing half of a DKB (500 N, 200 N,
//! I-E locked, 1 ms tick) at 20°, 30°, 45° and 60°.
//!
//! RIG.md gives the conditions both as tendon lengths (40 / 60 / 80 mm) and
//! as Blackburne–Peel ratios (0.5 / 0.8 / 1.0); this prints the ratio with
//! the button's own articular length and the one articular length that
//! fits RIG.md's three ratios best (least squares through the origin).
//!
//! `cargo run --release -p sim-backend --example patella_height`

use sim_backend::knee::full::protocols_height::{articular_length_mm, pole_above_tibia_mm};
use sim_backend::knee::full::{FullKnee, FullKneeParams, PatellaHeight};
use sim_backend::knee::{KneeModel, VivoTargets};

const ANGLES: [f64; 4] = [20.0, 30.0, 45.0, 60.0];

/// Pole height above the tibial articular surface (mm) at each of
/// `ANGLES`, and the button's articular length (mm).
fn heights(h: PatellaHeight) -> ([f64; 4], f64) {
    let p = FullKneeParams::with_height(h);
    let len = articular_length_mm(&p);
    let mut k = FullKnee::new(p).expect("the calibrated model builds");
    let dt = 0.001;
    let steps = (0.5 / 0.015 / dt) as usize;
    let mut out = [f64::NAN; 4];
    let mut next = 0;
    for i in 0..=steps {
        let flex = 60.0 * (1.0 - (std::f64::consts::TAU * 0.015 * i as f64 * dt).cos());
        k.step(&VivoTargets::study(flex, 200.0, true), 500.0, dt);
        if next < ANGLES.len() && flex + 1e-9 >= ANGLES[next] {
            out[next] = pole_above_tibia_mm(&k);
            next += 1;
        }
    }
    (out, len)
}

fn main() {
    let conds = [
        (PatellaHeight::Baja, 0.5),
        (PatellaHeight::Neutral, 0.8),
        (PatellaHeight::Alta, 1.0),
    ];
    let rows: Vec<_> = conds.iter().map(|&(h, bp)| (h, bp, heights(h))).collect();
    // Fit at 30° (where Blackburne–Peel is read): BP = height / L.
    let (num, den) = rows.iter().fold((0.0, 0.0), |(n, d), (_, bp, (hs, _))| {
        (n + hs[1] * bp, d + hs[1] * hs[1])
    });
    let l_fit = den / num;
    println!(
        "condition  RIG.md BP  pole height above the tibial surface (mm) at 20/30/45/60°   BP (button)   BP (L = {l_fit:.1} mm)"
    );
    for (h, bp, (hs, len)) in &rows {
        println!(
            "{:<9}  {bp:>9.2}  {:>8.1} {:>6.1} {:>6.1} {:>6.1}   {:>36.2}   {:>10.2}",
            format!("{h:?}"),
            hs[0],
            hs[1],
            hs[2],
            hs[3],
            hs[1] / len,
            hs[1] / l_fit
        );
    }
    println!("button articular length {:.1} mm", rows[0].2.1);
}
