//! The full knee in the simulated rig under a closed quadriceps force loop
//! (lockstep, 1 kHz): the force must track from the start of the VIVO's
//! motion, with no start-up transient from the knee's initial state.

use firmware_protocol::ActuatorCommand;
use sim_backend::params::KneeKind;
use sim_backend::{RigParams, SimRig, VivoProgram};

/// A plain PI force loop with a setpoint ramp, as the daemon runs it:
/// returns the tracking errors (N) of every tick from `from_s` on, the
/// setpoint and the measured force of the last tick.
fn run_dkb(seconds: f64, from_s: f64) -> (Vec<f64>, f64, f64) {
    let params = RigParams {
        knee_model: KneeKind::Full,
        ..RigParams::default()
    };
    let mut rig = SimRig::new(params, VivoProgram::deep_knee_bend(), 7).expect("rig");
    rig.set_enabled(true);
    let (kp, ki, ramp, target) = (0.2, 4.0, 250.0, 500.0);
    let mut integral = 0.0;
    let mut errors = Vec::new();
    let (mut set, mut force) = (0.0, 0.0);
    let ticks = (seconds * 1000.0) as u64;
    for k in 1..=ticks {
        let t_us = k * 1000;
        rig.advance_to(t_us, &mut |_| {});
        let t = t_us as f64 * 1e-6;
        set = (ramp * t).min(target);
        force = rig.latest().quad.force_n as f64;
        let e = set - force;
        integral += ki * e * 1e-3;
        let ff = if set < target { ramp / 250.0 } else { 0.0 };
        let v = (ff + kp * e + integral).clamp(-50.0, 50.0);
        rig.command(&ActuatorCommand {
            seq: k as u32,
            t_us,
            velocity_mm_s: v as f32,
        });
        if t >= from_s {
            errors.push(e);
        }
    }
    (errors, set, force)
}

/// The VIVO starts its DKB 3 s after the rig; the setpoint reaches 500 N
/// after 2 s. From 2.5 s to 14 s (flexion 0 → 13°) the force stays on the
/// setpoint. Before the knee's initial state was found under a seating
/// tension, the patella started out of contact with a slack tendon and the
/// force collapsed to ≈ 250 N for ≈ 8 s once the VIVO moved.
#[test]
fn force_tracks_through_the_start_of_a_dkb() {
    let (errors, set, force) = run_dkb(14.0, 2.5);
    let max = errors.iter().fold(0.0_f64, |m, e| m.max(e.abs()));
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    println!("start-up tracking: RMSE {rmse:.3} N, max {max:.2} N; last set {set:.1} N, force {force:.1} N");
    assert!(max < 20.0, "tracking error up to {max:.1} N after the ramp");
    assert!(rmse < 5.0, "RMSE {rmse:.2} N");
}
