//! The tuning experiment on analytic plants whose ultimate gain and period
//! are known: the same experiment code as on the rig, behind the same
//! backend trait, on the lockstep clock.

use kneerig::config::tune::{Method, TuneSettings};
use kneerig::control::pid::PidParams;
use kneerig::rt::clock::TickClock;
use kneerig::tune::TuneError;
use kneerig::tune::experiment::{self, ExperimentReport};
use kneerig::tune::plant::LinearPlant;

/// Settings for a noise-free plant of unit-ish gain held at 10 around a
/// band of ±2.
fn settings(method: Method) -> TuneSettings {
    TuneSettings {
        preload_n: 10.0,
        band_n: 2.0,
        max_force_n: 20.0,
        method,
        relay_amplitude_mm_s: 1.0,
        hysteresis_n: 0.002,
        cycles: 10,
        warmup_cycles: 3,
        max_spread: 0.05,
        growth_floor_n: 0.05,
        ramp_n_per_s: 10.0,
        ramp_kp: 0.3,
        ramp_ki: 1.5,
        settle_s: 4.0,
        timeout_s: 120.0,
        unload_to_n: 1.0,
        ultimate_kp_start: 0.5,
        ultimate_kp_factor: 1.2,
        ultimate_step_n: 0.5,
        ultimate_observe_s: 4.0,
        ultimate_max_steps: 60,
        step_n: 1.0,
        ..TuneSettings::default()
    }
}

fn base() -> PidParams {
    PidParams {
        ff1: 0.0,
        out_max_mm_s: 1000.0,
        rate_max_mm_s2: 1e9,
        ..PidParams::default()
    }
}

fn tune(plant: &mut LinearPlant, s: &TuneSettings) -> Result<ExperimentReport, TuneError> {
    experiment::run(plant, TickClock::lockstep(1000), 1000, s, &base(), None)
}

fn within(what: &str, est: f64, truth: f64, tol: f64) {
    let e = (est - truth) / truth;
    assert!(
        e.abs() <= tol,
        "{what}: estimated {est:.5}, true {truth:.5} ({:+.2} %)",
        e * 100.0
    );
}

#[test]
fn relay_on_third_order_plant_finds_ku_8_over_k_and_tu() {
    let k = 1.0;
    let t = 0.1;
    let mut p = LinearPlant::third_order(k, t);
    let (ku, tu) = (8.0 / k, 2.0 * std::f64::consts::PI / (3f64.sqrt() / t));
    let r = tune(&mut p, &settings(Method::Relay)).unwrap();
    eprintln!("third order: {:#?}", r.relay);
    within("Ku", r.ku, ku, 0.05);
    within("Tu", r.tu_s, tu, 0.05);
    let relay = r.relay.unwrap();
    assert!(relay.consistent && relay.cycles_used == 10);
    assert!(relay.refined);
    // The describing function alone has its known bias on a third-order
    // lag: the harmonics make the relay switch a little late, the limit
    // cycle sits slightly below ωu and Ku comes out about 6 % low.
    within("Ku (describing function)", relay.ku_describing_function, ku, 0.08);
    within("Tu (describing function)", relay.tu_describing_function_s, tu, 0.05);
    assert!(relay.ku_describing_function < ku);
    // It stayed in its band.
    assert!(r.band_seen_n.0 >= 8.0 && r.band_seen_n.1 <= 12.0, "{:?}", r.band_seen_n);
}

#[test]
fn relay_on_lag_dominated_fopdt_plant_finds_ku_and_tu() {
    // L/T = 0.1: the force cycle is nearly triangular; the first-harmonic
    // amplitude keeps Ku right where the peak amplitude would be ~18 % low.
    let mut p = LinearPlant::fopdt(1.0, 0.5, 0.05);
    let (ku, tu) = p.ultimate();
    let r = tune(&mut p, &settings(Method::Relay)).unwrap();
    within("Ku", r.ku, ku, 0.05);
    within("Tu", r.tu_s, tu, 0.05);
    let relay = r.relay.unwrap();
    assert!(relay.ku_from_peak < 0.9 * ku, "{relay:?}");
}

#[test]
fn relay_without_refinement_reports_the_describing_function() {
    let mut p = LinearPlant::fopdt(2.0, 0.2, 0.05);
    let (ku, tu) = p.ultimate();
    let s = TuneSettings {
        relay_refine: false,
        ..settings(Method::Relay)
    };
    let r = tune(&mut p, &s).unwrap();
    let relay = r.relay.unwrap();
    assert!(!relay.refined && relay.second_omega_rad_s.is_none());
    assert_eq!(
        (r.ku, r.tu_s),
        (relay.ku_describing_function, relay.tu_describing_function_s)
    );
    // Ku = 4d/(π·√(a² − ε²)) with 4d/π the relay's first harmonic.
    let eps = s.hysteresis_n;
    let expect = relay.relay_fundamental_mm_s / (relay.amplitude_n.powi(2) - eps * eps).sqrt();
    assert!((r.ku - expect).abs() < 1e-12);
    assert!((relay.relay_fundamental_mm_s - 4.0 / std::f64::consts::PI).abs() < 0.01);
    within("Ku", r.ku, ku, 0.05);
    within("Tu", r.tu_s, tu, 0.05);
}

#[test]
fn relay_on_fopdt_plant_finds_ku_and_tu() {
    let mut p = LinearPlant::fopdt(2.0, 0.2, 0.05);
    let (ku, tu) = p.ultimate();
    let r = tune(&mut p, &settings(Method::Relay)).unwrap();
    eprintln!("fopdt: true ku {ku} tu {tu}; {:#?}", r.relay);
    within("Ku", r.ku, ku, 0.05);
    within("Tu", r.tu_s, tu, 0.05);
}

#[test]
fn relay_on_integrating_plant_with_delay_like_the_rig() {
    // The rig's structure: velocity command in, force out, k/s with delay
    // and the drive's lag, ten times slower than the simulated rig so that
    // the 1 ms sampling (which belongs to the loop, and which the relay
    // rightly measures on the rig) does not blur the comparison with the
    // continuous-time ultimate point.
    let mut p = LinearPlant::new(250.0, true, vec![0.02], 0.02);
    let (ku, tu) = p.ultimate();
    let s = TuneSettings {
        preload_n: 300.0,
        band_n: 60.0,
        max_force_n: 600.0,
        relay_amplitude_mm_s: 2.0,
        hysteresis_n: 0.2,
        ramp_n_per_s: 200.0,
        ramp_kp: 0.01,
        ramp_ki: 0.05,
        growth_floor_n: 3.0,
        settle_s: 1.0,
        unload_to_n: 20.0,
        step_n: 100.0,
        ..settings(Method::Relay)
    };
    let r = tune(&mut p, &s).unwrap();
    eprintln!("integrator: true ku {ku} tu {tu}; {:#?}", r.relay);
    within("Ku", r.ku, ku, 0.05);
    within("Tu", r.tu_s, tu, 0.05);
    // Delay and lag of equal size behind an integrator give the force a
    // strongly non-sinusoidal cycle: the describing function alone reads Ku
    // about 10 % low and Tu about 8 % long, both on the conservative side.
    let relay = r.relay.unwrap();
    within("Ku (describing function)", relay.ku_describing_function, ku, 0.12);
    assert!(relay.ku_describing_function < ku && relay.tu_describing_function_s > tu);
}

#[test]
fn ultimate_gain_procedure_on_third_order_plant() {
    let k = 2.0;
    let t = 0.1;
    let mut p = LinearPlant::third_order(k, t);
    let (ku, tu) = (8.0 / k, 2.0 * std::f64::consts::PI / (3f64.sqrt() / t));
    let s = TuneSettings {
        preload_n: 10.0,
        ultimate_kp_start: 0.25,
        ramp_kp: 0.15,
        ramp_ki: 0.75,
        ..settings(Method::Ultimate)
    };
    let r = tune(&mut p, &s).unwrap();
    eprintln!("ultimate: {:#?}", r.ultimate);
    within("Ku", r.ku, ku, 0.05);
    within("Tu", r.tu_s, tu, 0.05);
}

#[test]
fn paced_clock_runs_the_same_experiment() {
    // The rig's clock: wall-time paced. A cheap plant keeps every tick far
    // inside its period; the result matches the lockstep one.
    let s = TuneSettings {
        cycles: 4,
        warmup_cycles: 2,
        settle_s: 1.0,
        ..settings(Method::Relay)
    };
    let mut p = LinearPlant::fopdt(2.0, 0.2, 0.05);
    let paced = experiment::run(&mut p, TickClock::paced(1000), 1000, &s, &base(), None);
    let mut q = LinearPlant::fopdt(2.0, 0.2, 0.05);
    let lockstep = tune(&mut q, &s).unwrap();
    match paced {
        Ok(r) => {
            eprintln!("paced: {} s of rig time", r.rig_time_s);
            within("Ku paced vs lockstep", r.ku, lockstep.ku, 0.02);
            within("Tu paced vs lockstep", r.tu_s, lockstep.tu_s, 0.02);
        }
        // A machine too loaded to keep a 1 ms period: the stall guard must
        // have stopped it, nothing else.
        Err(e) => {
            eprintln!("paced: {e}");
            assert!(matches!(e, TuneError::Stalled { .. }), "{e}")
        }
    }
}
