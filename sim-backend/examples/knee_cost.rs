//! What one full-knee DKB costs on the knee alone, and whether a change
//! kept its results: five cycles 0–80° (500 N, 1 ms tick, one step per
//! tick, the calibrated neutral set), CPU time per step (after the geometry
//! build), the work counters, and a hash of every step's outputs (equal
//! hashes: bit-identical outputs).
//!
//! `cargo run --release -p sim-backend --example knee_cost [-- CYCLES]`

use sim_backend::knee::full::{FullKnee, FullKneeParams, KneeGeometry};
use sim_backend::knee::{KneeModel, VivoTargets};
use std::hash::{Hash, Hasher};
use std::sync::Arc;

/// CPU time of this process (s), user + system, from `/proc/self/stat`.
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (tick(11) + tick(12)) / 100.0
}

fn main() {
    let cycles: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(5);
    let p = FullKneeParams::default();
    let geo = Arc::new(KneeGeometry::parametric(&p).expect("geometry"));
    let mut k = FullKnee::with_geometry(p, geo).expect("model");
    let dt = 0.001;
    let steps = (cycles as f64 / 0.015 / dt).round() as usize + 1;
    let mut h = std::collections::hash_map::DefaultHasher::new();
    let c0 = cpu_s();
    let t0 = std::time::Instant::now();
    for i in 0..steps {
        let t = i as f64 * dt;
        let flex = 40.0 * (1.0 - (std::f64::consts::TAU * 0.015 * t).cos());
        let o = k.step(&VivoTargets::study(flex, 200.0, true), 500.0, dt);
        for v in o.pf_force_n.iter().chain(&o.tf_kinematics).chain(&o.pf_kinematics) {
            v.to_bits().hash(&mut h);
        }
        o.quad_path_mm.to_bits().hash(&mut h);
        o.wrap_force_n.to_bits().hash(&mut h);
        for pose in &k.poses() {
            for v in pose.translation.vector.iter().chain(pose.rotation.coords.iter()) {
                v.to_bits().hash(&mut h);
            }
        }
    }
    let cpu = cpu_s() - c0;
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "{steps} steps: CPU {cpu:.2} s ({:.2} µs/step, {:.0}x real time), wall {wall:.2} s; counters {:?}; outputs hash {:016x}",
        1e6 * cpu / steps as f64,
        steps as f64 * dt / cpu,
        k.counters(),
        h.finish()
    );
}
