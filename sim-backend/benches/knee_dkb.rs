//! Per-step cost of the full knee over one DKB cycle (66,700 steps at
//! 1 kHz), for several solve periods. Run with
//! `cargo bench -p sim-backend --bench knee_dkb`. Prints µs per step and
//! the implied speed-up over real time for the knee model alone.

use sim_backend::knee::full::{FullKnee, FullKneeParams, KneeGeometry};
use sim_backend::knee::{KneeModel, VivoTargets};
use std::sync::Arc;
use std::time::Instant;

fn main() {
    let geo = Arc::new(KneeGeometry::parametric(&FullKneeParams::default()).expect("geometry"));
    for period in [5.0, 10.0, 20.0, 1000.0] {
        let p = FullKneeParams {
            solve_period_ms: period,
            ..Default::default()
        };
        let mut k = FullKnee::with_geometry(p, geo.clone()).expect("model");
        k.step(&VivoTargets::study(0.0, 200.0, true), 500.0, 0.001);
        let n = 66_700;
        let t0 = Instant::now();
        for i in 1..=n {
            let t = i as f64 * 0.001;
            let flex = 40.0 * (1.0 - (std::f64::consts::TAU * 0.015 * t).cos());
            std::hint::black_box(k.step(&VivoTargets::study(flex, 200.0, true), 500.0, 0.001));
        }
        let us = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
        println!(
            "solve period {period:>4} ms: {us:.2} µs/step ({:.0}× real time for the knee alone)",
            1000.0 / us
        );
    }
}
