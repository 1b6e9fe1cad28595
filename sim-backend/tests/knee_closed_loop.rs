//! The full knee in the simulated rig under a closed quadriceps force loop
//! (lockstep, 1 kHz): the force must track from the first tick, with no
//! start-up transient from the knee's initial state, for the DKB (I-E
//! locked, from extension) and for isolated loading (I-E free, held at 60°).

use firmware_protocol::{ActuatorCommand, DeviceFault, FaultSource};
use sim_backend::knee::KneeModel;
use sim_backend::knee::full::{FullKnee, FullKneeParams, KneeGeometry};
use sim_backend::params::KneeKind;
use sim_backend::rig::KNEE_EQUILIBRIUM_LOST;
use sim_backend::{RigParams, SimRig, VivoProgram};
use std::sync::{Arc, OnceLock};

fn geometry() -> Arc<KneeGeometry> {
    static G: OnceLock<Arc<KneeGeometry>> = OnceLock::new();
    G.get_or_init(|| Arc::new(KneeGeometry::parametric(&FullKneeParams::default()).expect("geometry")))
        .clone()
}

/// Tracking of a force-loop run from `from_s` on.
struct Tracking {
    rmse: f64,
    max_error: f64,
    /// Largest change of the knee's quadriceps strap path between two ticks
    /// (mm): what the strap chain (250 N/mm) turns into a force step.
    max_path_step: f64,
    last_force: f64,
    /// Device faults the rig reported, with their rig time (s).
    faults: Vec<(f64, DeviceFault)>,
}

/// A plain PI force loop with a setpoint ramp to `target_n`, as the daemon
/// runs it, for `seconds` of rig time.
fn run(program: VivoProgram, target_n: f64, seconds: f64, from_s: f64) -> Tracking {
    run_with(FullKneeParams::default(), program, target_n, seconds, from_s)
}

/// [`run`] with a knee of the given parameters (same geometry).
fn run_with(knee_params: FullKneeParams, program: VivoProgram, target_n: f64, seconds: f64, from_s: f64) -> Tracking {
    run_on(geometry(), knee_params, program, target_n, seconds, from_s)
}

/// [`run_with`] on the given geometry.
fn run_on(
    geo: Arc<KneeGeometry>,
    knee_params: FullKneeParams,
    program: VivoProgram,
    target_n: f64,
    seconds: f64,
    from_s: f64,
) -> Tracking {
    let params = RigParams {
        knee_model: KneeKind::Full,
        full_knee: knee_params,
        ..RigParams::default()
    };
    let knee: Box<dyn KneeModel> = Box::new(FullKnee::with_geometry(params.full_knee.clone(), geo).expect("knee"));
    let mut rig = SimRig::with_knee(params, program, 7, knee).expect("rig");
    rig.set_enabled(true);
    let (kp, ki, ramp) = (0.2, 4.0, 250.0);
    let mut integral = 0.0;
    let (mut sum2, mut n, mut max_error, mut max_step) = (0.0, 0.0_f64, 0.0_f64, 0.0_f64);
    let mut last = 0.0;
    let mut last_path = rig.truth().knee.quad_path_mm;
    let mut faults = Vec::new();
    for k in 1..=(seconds * 1000.0) as u64 {
        let t_us = k * 1000;
        rig.advance_to(t_us, &mut |_| {});
        let t = t_us as f64 * 1e-6;
        if let Some(f) = rig.take_device_fault() {
            faults.push((t, f));
        }
        let set = (ramp * t).min(target_n);
        let force = rig.latest().quad.force_n as f64;
        let e = set - force;
        integral += ki * e * 1e-3;
        let ff = if set < target_n { ramp / 250.0 } else { 0.0 };
        let v = (ff + kp * e + integral).clamp(-50.0, 50.0);
        rig.command(&ActuatorCommand {
            seq: k as u32,
            t_us,
            velocity_mm_s: v as f32,
            torque_nm: 0.0,
        });
        let path = rig.truth().knee.quad_path_mm;
        max_step = max_step.max((path - last_path).abs());
        last_path = path;
        last = force;
        if t >= from_s {
            sum2 += e * e;
            n += 1.0;
            max_error = max_error.max(e.abs());
        }
    }
    Tracking {
        rmse: (sum2 / n.max(1.0)).sqrt(),
        max_error,
        max_path_step: max_step,
        last_force: last,
        faults,
    }
}

/// The VIVO starts its DKB 3 s after the rig; the setpoint reaches 500 N
/// after 2 s. From 2.5 s to 14 s (flexion 0 → 13°) the force stays on the
/// setpoint. With the patella's start state found at zero tension, the
/// patella started out of contact with a slack tendon and the force
/// collapsed to ≈ 250 N for ≈ 8 s once the VIVO moved.
#[test]
fn force_tracks_through_the_start_of_a_dkb() {
    let r = run(VivoProgram::deep_knee_bend(), 500.0, 14.0, 2.5);
    println!(
        "DKB start-up: RMSE {:.3} N, max {:.2} N, largest strap path step {:.4} mm; last force {:.1} N",
        r.rmse, r.max_error, r.max_path_step, r.last_force
    );
    assert!(
        r.max_error < 20.0,
        "tracking error up to {:.1} N after the ramp",
        r.max_error
    );
    assert!(r.rmse < 5.0, "RMSE {:.2} N", r.rmse);
    assert!(r.faults.is_empty(), "{:?}", r.faults);
}

/// Isolated loading's boundary conditions at 60° (I-E, varus, M-L, A-P at
/// zero load): the ramp from a slack strap is smooth. When the start state
/// was solved at the requested (zero) tension the patella snapped back to
/// its loaded seat once the strap pulled: a 0.28 mm step of the strap path,
/// ≈ 70 N in one tick through the strap chain, beyond the supervisor's
/// force-rate limit.
#[test]
fn force_ramps_smoothly_in_isolated_loading_at_60_degrees() {
    let r = run(VivoProgram::hold(60.0, 0.05, 1), 300.0, 3.0, 1.5);
    println!(
        "isolated 60° start-up: RMSE {:.3} N, max {:.2} N, largest strap path step {:.4} mm",
        r.rmse, r.max_error, r.max_path_step
    );
    // 0.04 mm remain: the first-order extrapolation between solves missing
    // the path's curvature while the force rises fast after the slack is
    // taken up (0.2 s, ≈ 75 N).
    assert!(
        r.max_path_step < 0.1,
        "strap path jumped {:.3} mm in one tick",
        r.max_path_step
    );
    assert!(r.max_error < 10.0, "tracking error up to {:.1} N", r.max_error);
}

/// The calibrated set (docs/knee-model.md §4) seats its patella with more
/// give at low tension. When the strap takes up its slack, the tension
/// rises by ≈ 100 N within one 20 ms solve period. Solving only on the
/// period, the strap path then steps 0.22 mm in a tick, and the force
/// alternates from one solve to the next. The default schedule solves
/// early on a 10 N change of tension, resets the outputs' level there while
/// keeping the last interval's rate, and restarts the period from it: the
/// ramp is smooth at 60° and through the
/// start of a DKB, with the DKB's tracking as good as the period alone
/// gives. Holding the outputs between every pair of solves
/// (`hold_between_solves`) is smooth too, but makes the force a staircase
/// the loop tracks 8× worse.
#[test]
fn tension_triggered_solves_keep_a_compliant_seat_smooth() {
    let set = FullKneeParams::default();
    assert!(set.resolve_tension_n > 0.0 && !set.hold_between_solves);
    let periodic = FullKneeParams {
        resolve_tension_n: 0.0,
        ..set.clone()
    };
    let plain = run_with(periodic.clone(), VivoProgram::hold(60.0, 0.05, 1), 300.0, 3.0, 1.5);
    let plain_dkb = run_with(periodic, VivoProgram::deep_knee_bend(), 500.0, 14.0, 2.5);
    let iso = run_with(set.clone(), VivoProgram::hold(60.0, 0.05, 1), 300.0, 3.0, 1.5);
    let dkb = run_with(set.clone(), VivoProgram::deep_knee_bend(), 500.0, 14.0, 2.5);
    let held = FullKneeParams {
        hold_between_solves: true,
        ..set
    };
    let held_dkb = run_with(held, VivoProgram::deep_knee_bend(), 500.0, 14.0, 2.5);
    println!(
        "largest strap path step at 60°: period only {:.4} mm, tension-triggered {:.4} mm; \
         DKB start: period only {:.4} mm RMSE {:.2} N, tension-triggered {:.4} mm RMSE {:.2} N, \
         every output held {:.4} mm RMSE {:.2} N",
        plain.max_path_step,
        iso.max_path_step,
        plain_dkb.max_path_step,
        plain_dkb.rmse,
        dkb.max_path_step,
        dkb.rmse,
        held_dkb.max_path_step,
        held_dkb.rmse
    );
    assert!(
        plain.max_path_step > 0.15,
        "the period alone steps: {:.3} mm",
        plain.max_path_step
    );
    assert!(iso.max_path_step < 0.1, "isolated 60°: {:.3} mm", iso.max_path_step);
    assert!(
        iso.max_error < 10.0,
        "isolated 60°: tracking error up to {:.1} N",
        iso.max_error
    );
    assert!(dkb.max_path_step < 0.1, "DKB start: {:.3} mm", dkb.max_path_step);
    assert!(
        dkb.max_error < 5.0 && dkb.rmse < 1.0,
        "DKB start: max {:.1} N, RMSE {:.2} N",
        dkb.max_error,
        dkb.rmse
    );
    assert!(
        held_dkb.rmse > 2.0 * dkb.rmse,
        "holding every output: RMSE {:.2} N",
        held_dkb.rmse
    );
}

/// A fast shallow DKB (0–40° at 0.2 Hz: up to 25°/s, 6.6× the study's
/// peak rate) on the coarse geometry of the daemon's short study test
/// (1.5 mm edges, 1 mm field), whose facets make the tension jump and the
/// trigger fire. A tension-triggered solve must carry the motion on:
/// holding its outputs until the next solve (the first form of the
/// trigger) froze the quadriceps path while the knee flexed 0.5° per
/// period, the path then stepped at the next solve, and through the daemon
/// that tripped the supervisor's force-rate limit.
#[test]
fn a_tension_triggered_solve_keeps_the_motion() {
    let coarse = FullKneeParams {
        mesh_edge_mm: 1.5,
        sdf_spacing_mm: 1.0,
        ..FullKneeParams::default()
    };
    let geo = Arc::new(KneeGeometry::parametric(&coarse).expect("geometry"));
    let program = VivoProgram {
        motion: sim_backend::VivoProgramKind::Cosine {
            min_deg: 0.0,
            max_deg: 40.0,
        },
        frequency_hz: 0.2,
        cycles: 1,
        ..VivoProgram::deep_knee_bend()
    };
    let r = run_on(geo, coarse, program, 500.0, 8.0, 3.0);
    println!(
        "fast DKB: RMSE {:.2} N, max {:.1} N, largest strap path step {:.4} mm",
        r.rmse, r.max_error, r.max_path_step
    );
    // measured 0.048 mm and 11.2 N; the held form 0.106 mm and 23.0 N
    assert!(r.max_path_step < 0.08, "path step {:.3} mm", r.max_path_step);
    assert!(r.max_error < 15.0, "tracking error up to {:.1} N", r.max_error);
}

/// A set-up the patella cannot sit in: a Q-angle of 20° (a typing slip for
/// 2.0) pulls it off the groove laterally, and every solve fails with
/// residuals of hundreds of newtons. The rig must say so, as a fault of the
/// simulated VIVO (the supervisor disables on it), not carry on with
/// outputs that are no longer physics; the calibrated knee never does.
#[test]
fn a_knee_that_loses_its_equilibrium_is_reported_as_a_vivo_fault() {
    // on the extensor set before issue 21's fifth pass (with the present
    // one the loss is reported 7 times between 0.3 s and 1.2 s)
    let slip = FullKneeParams {
        q_angle_deg: 20.0,
        ..FullKneeParams::before_fifth_pass()
    };
    let r = run_with(slip, VivoProgram::hold(30.0, 0.05, 1), 300.0, 2.0, 1.5);
    println!("Q-angle 20°: faults {:?}", r.faults);
    let lost: Vec<_> = r
        .faults
        .iter()
        .filter(|(_, f)| f.source == FaultSource::Vivo && f.code == KNEE_EQUILIBRIUM_LOST)
        .collect();
    assert_eq!(lost.len(), 1, "reported once: {:?}", r.faults);
    let ok = run(VivoProgram::hold(30.0, 0.05, 1), 300.0, 2.0, 1.5);
    assert!(ok.faults.is_empty(), "{:?}", ok.faults);
}
