//! One test per fault class on the simulated rig, lockstep, short profile
//! (configs/sim-safety.toml; the strap faults with the knee held still,
//! configs/sim-safety-hold.toml): the fault is injected from the command
//! line, detected within its configured deadline, the reaction happens (the
//! force ramps down within the configured time, or the drive is disabled at
//! once), the state ends faulted, the recording holds the transition and
//! stays readable, and a reset (`--reset-at`) is refused while the fault
//! lasts and accepted once its cause has cleared. All times are rig times.

mod common;

use common::*;
use kneerig::safety::matrix::expected_cause;
use kneerig::safety::{FaultCause, Reaction, SafetySection};
use serde_json::Value;
use sim_backend::{FaultKind, FaultSpec};

const INJECT_AT_S: f64 = 3.0;
/// Loop period and the 1 kHz sample interval (s).
const TICK_S: f64 = 0.001;

struct Outcome {
    summary: Value,
    bytes: Vec<u8>,
}

fn run_with(inject: &str) -> Outcome {
    run_scripted(inject, &[])
}

fn run_scripted(inject: &str, script: &[String]) -> Outcome {
    // A slack or broken strap is trusted again only once it pulls: with the
    // knee standing still a re-clamped strap does; in the knee bend the
    // braked carriage leaves it slack as the knee extends.
    let config = if inject.starts_with("strap_") {
        "configs/sim-safety-hold.toml"
    } else {
        "configs/sim-safety.toml"
    };
    let dir = tempfile::tempdir().unwrap();
    let out = kneerig()
        .arg("run")
        .arg("--config")
        .arg(root().join(config))
        .args(["--clock", "lockstep", "--json", "--data-dir"])
        .arg(dir.path())
        .args(["--inject", inject])
        .args(script)
        .output()
        .expect("kneerig runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "a faulted run exits 3\n{stderr}");
    assert!(stderr.contains("supervisor"), "the recorder logs the transitions");
    let summary: Value = serde_json::from_slice(&out.stdout).expect("JSON summary");
    let path = summary["recording"].as_str().unwrap().to_string();
    let bytes = read_file(path.as_ref());
    // Readable to the end: every message decodes.
    let all = messages(&bytes, |_| true);
    assert!(all.len() > 1000);
    Outcome { summary, bytes }
}

/// The configured detection deadline of a cause (s), beyond the fault's
/// onset in the rig.
fn deadline_s(c: FaultCause, s: &SafetySection) -> f64 {
    let ms = |v: f64| v * 1e-3;
    match c {
        FaultCause::QuadStale => ms(s.quad_deadline_ms),
        FaultCause::PfStale => ms(s.pf_deadline_ms),
        FaultCause::DriveStale => ms(s.drive_deadline_ms),
        FaultCause::TrackerStale => ms(s.tracker_deadline_ms),
        // Frames come at 100 Hz: the first occluded one up to 10 ms late.
        FaultCause::TrackerOcclusion => ms(s.occlusion_ms) + 0.010,
        FaultCause::QuadFrozen | FaultCause::PfFrozen => ms(s.frozen_ms),
        // The cell's 500 Hz bandwidth takes a few samples to fall below the
        // slack force.
        FaultCause::QuadSlack => ms(s.slack_time_ms) + 0.005,
        // 2 step intervals of 20 ms (loop.late_step_factor = 2).
        FaultCause::StepSync => 0.040 + 0.020,
        // The VIVO state comes at 100 Hz: the last one up to 10 ms before
        // the onset.
        FaultCause::VivoStale => ms(s.vivo_deadline_ms) + 0.010,
        _ => 0.0,
    }
}

/// Reset attempts for a fault injected by `spec` (which lasts a while):
/// one just before the injection ends, while the cause persists, and one
/// after it has cleared (one-shot causes stay for `safety.event_clear_ms`;
/// a drifting cell needs a tare and a steady zero). Returns the command
/// line and the two times.
fn reset_script(spec: &FaultSpec, cause: FaultCause, cfg: &SafetySection) -> (Vec<String>, f64, f64) {
    let end = spec.at_s + spec.duration_s.expect("the tests inject faults that end");
    let refuse_at = end - 0.1;
    let mut args = vec!["--reset-at".to_string(), format!("{refuse_at}")];
    let accept_at = if cause == FaultCause::QuadDrift {
        let tare_at = end + 0.5;
        args.extend(["--tare-at".to_string(), format!("{tare_at}")]);
        tare_at + cfg.tare_steady_ms * 1e-3 + 0.5
    } else {
        end + cfg.event_clear_ms * 1e-3 + 0.5
    };
    args.extend(["--reset-at".to_string(), format!("{accept_at}")]);
    (args, refuse_at, accept_at)
}

fn check(kind: FaultKind, inject: &str, max_detect_s: Option<f64>) -> Outcome {
    let spec = FaultSpec::parse(inject).unwrap();
    let cfg0 = SafetySection::default();
    let (script, refuse_at, accept_at) = reset_script(&spec, expected_cause(kind), &cfg0);
    let o = run_scripted(inject, &script);
    let s = &o.summary;
    let cfg = SafetySection::default();
    let cause = expected_cause(kind);
    let faults = s["faults"].as_array().unwrap();
    let f = &faults[0];
    assert_eq!(f["kind"], kind.name(), "{s}");
    assert_eq!(f["injected_at_s"], INJECT_AT_S);
    assert_eq!(f["cause"], cause.name(), "{s}");
    assert_eq!(f["reaction"], cause.reaction().name());
    let detected = f["detected_at_s"].as_f64().unwrap();
    let limit = max_detect_s.unwrap_or_else(|| deadline_s(cause, &cfg)) + 2.0 * TICK_S;
    let latency = detected - INJECT_AT_S;
    assert!(
        (0.0..=limit).contains(&latency),
        "{}: detected {latency:.4} s after injection, deadline {limit:.4} s",
        kind.name()
    );
    eprintln!(
        "{}: detected after {:.1} ms as {}",
        kind.name(),
        latency * 1e3,
        cause.name()
    );
    assert_eq!(s["state"], "faulted");
    // The reset: refused while the cause persists, accepted once cleared.
    let resets = s["resets"].as_array().expect("scripted resets");
    let outcome = |at: f64| {
        resets
            .iter()
            .find(|r| r["command"] == "reset" && (r["at_s"].as_f64().unwrap() - at).abs() < 1e-3)
            .unwrap_or_else(|| panic!("no reset at {at} s: {resets:?}"))
    };
    let first = outcome(refuse_at);
    assert_eq!(
        first["outcome"],
        "refused",
        "{}: reset while the fault lasts: {first}",
        kind.name()
    );
    let second = outcome(accept_at);
    assert_eq!(
        second["outcome"],
        "accepted",
        "{}: reset once cleared: {resets:?}",
        kind.name()
    );
    assert_eq!(s["supervisor_state"], "idle");
    assert_eq!(f["state"], "idle");
    eprintln!(
        "  reset at {refuse_at:.2} s: {} ({}); at {:.2} s: accepted",
        first["outcome"],
        first["cause"],
        second["at_s"].as_f64().unwrap()
    );

    // The recording holds the transition with its cause.
    let sup = json_of(&o.bytes, "/supervisor");
    let tr = sup
        .iter()
        .find(|r| r["cause"] == cause.name())
        .unwrap_or_else(|| panic!("no /supervisor record for {}: {sup:?}", cause.name()));
    assert_eq!(tr["t_us"].as_f64().unwrap() * 1e-6, detected);
    assert!(sup.iter().any(|r| r["to"] == "faulted"), "{sup:?}");
    let last = sup.last().unwrap();
    assert_eq!(
        (&last["cause"], &last["to"]),
        (&serde_json::json!("reset"), &serde_json::json!("idle"))
    );

    // The reaction.
    let ctl = json_of(&o.bytes, "/control");
    let t_det = (detected * 1e6).round() as u64;
    let after: Vec<&Value> = ctl.iter().filter(|c| c["t_us"].as_u64().unwrap() >= t_det).collect();
    match cause.reaction() {
        Reaction::Disable => {
            assert_eq!(tr["to"], "faulted");
            assert!(
                after.iter().all(|c| c["enabled"] == false),
                "the drive is disabled from the detecting tick on"
            );
            if kind == FaultKind::LinkLoss {
                // No feedback while the link is down: the drive's own
                // guarding disabled it, which its return confirms.
                let safe = f["safe_at_s"].as_f64().unwrap_or_else(|| panic!("safe_at_s: {f}"));
                let by = f["safe_by"].as_str().unwrap_or_else(|| panic!("safe_by: {f}"));
                assert!(by.contains("guarding") && by.contains("link's return"), "{by}");
                assert!(safe > detected, "{f}");
                eprintln!("  safe at {safe:.3} s: {by}");
            } else {
                assert_eq!(f["safe_by"], "the drive's statusword showed it disabled", "{f}");
                let safe = f["safe_at_s"].as_f64().expect("drive confirmed disabled");
                assert!(
                    safe - detected <= 0.005,
                    "drive disabled {:.4} s after detection",
                    safe - detected
                );
                eprintln!(
                    "  drive confirmed disabled {:.1} ms after detection",
                    (safe - detected) * 1e3
                );
            }
        }
        Reaction::RampDown => {
            assert_eq!(tr["to"], "holding");
            let f0 = after[0]["setpoint_n"].as_f64().unwrap();
            let ramp_s = (f0 - cfg.hold_n) / cfg.ramp_down_n_per_s;
            let safe = f["safe_at_s"].as_f64().expect("reached the hold");
            assert_eq!(f["safe_by"], "the force reached the hold", "{f}");
            assert!(
                safe - detected <= ramp_s + 0.25,
                "force at the hold {:.3} s after detection; the ramp takes {ramp_s:.3} s",
                safe - detected
            );
            // The setpoint never rose and fell at the configured rate.
            for w in after.windows(2) {
                let (a, b) = (
                    w[0]["setpoint_n"].as_f64().unwrap(),
                    w[1]["setpoint_n"].as_f64().unwrap(),
                );
                assert!(b <= a + 1e-9, "setpoint rose during the ramp");
                assert!(
                    a - b <= cfg.ramp_down_n_per_s * TICK_S + 1e-6,
                    "ramp faster than configured"
                );
            }
            // Held, then disabled.
            let hold = sup
                .iter()
                .find(|r| r["cause"] == "hold_complete")
                .expect("hold completed");
            let t_hold = hold["t_us"].as_f64().unwrap() * 1e-6;
            assert!(t_hold - detected >= ramp_s + cfg.hold_s - 0.01, "held too short");
            assert!(ctl.last().unwrap()["enabled"] == false);
            eprintln!(
                "  force at the hold {:.1} ms after detection (ramp {:.0} ms), disabled at {:.3} s",
                (safe - detected) * 1e3,
                ramp_s * 1e3,
                t_hold
            );
        }
        Reaction::None => unreachable!(),
    }
    o
}

macro_rules! fault_test {
    ($name:ident, $kind:expr, $inject:literal) => {
        fault_test!($name, $kind, $inject, None);
    };
    ($name:ident, $kind:expr, $inject:literal, $max:expr) => {
        #[test]
        fn $name() {
            let spec = FaultSpec::parse($inject).unwrap();
            assert_eq!(spec.kind, $kind);
            check($kind, $inject, $max);
        }
    };
}

fault_test!(quad_cell_dropout_is_stale, FaultKind::QuadDropout, "quad_dropout@3+2.5");
fault_test!(quad_cell_stuck_is_frozen, FaultKind::QuadStuck, "quad_stuck@3+2.5");
fault_test!(
    quad_cell_spike_trips_the_rate_limit,
    FaultKind::QuadSpike,
    "quad_spike@3+2.5"
);
fault_test!(quad_cell_nan_is_invalid, FaultKind::QuadNan, "quad_nan@3+2.5");
fault_test!(pf_cell_dropout_is_stale, FaultKind::PfDropout, "pf_dropout@3+2.5");
fault_test!(
    pf_drift_ends_in_overload,
    FaultKind::PfDrift,
    "pf_drift@3+2.5",
    Some(1.0)
);
fault_test!(pf_load_spike_is_an_overload, FaultKind::PfOverload, "pf_overload@3+1.5");
fault_test!(
    tracker_occlusion,
    FaultKind::TrackerOcclusion,
    "tracker_occlusion@3+2.5"
);
fault_test!(
    tracker_dropout_is_stale,
    FaultKind::TrackerDropout,
    "tracker_dropout@3+2.5"
);
fault_test!(strap_slack, FaultKind::StrapSlack, "strap_slack@3+2.5", Some(0.150));
fault_test!(
    strap_break_is_a_sudden_load_loss,
    FaultKind::StrapBreak,
    "strap_break@3+2.5"
);
fault_test!(drive_fault_emcy, FaultKind::DriveFault, "drive_fault@3+2.5", Some(0.0));
fault_test!(
    link_loss_is_drive_feedback_stale,
    FaultKind::LinkLoss,
    "link_loss@3+1.5"
);
fault_test!(vivo_stall_is_step_sync_loss, FaultKind::VivoStall, "vivo_stall@3+2.5");
fault_test!(
    flexion_drift_leaves_the_range,
    FaultKind::FlexionDrift,
    "flexion_drift@3+2.5",
    Some(2.0)
);

// The cell drifts at 200 N/s; the loop follows it, so the strap's true
// tension falls while the cell reads the setpoint. The residual against the
// drive's torque (within ±10 N on a healthy run) reaches the 100 N bound
// after (100 + 10) / 200 = 0.55 s, plus the 2 Hz filter's ~80 ms lag, then
// must stay beyond it 0.5 s.
fault_test!(
    quad_cell_drift_disagrees_with_the_drive_torque,
    FaultKind::QuadDrift,
    "quad_drift@3+2.5",
    Some(0.55 + 0.1 + 0.5)
);
fault_test!(
    vivo_state_stream_stale_while_steps_go_on,
    FaultKind::VivoStateStale,
    "vivo_state_stale@3+2.5"
);

#[test]
fn the_drive_fault_is_in_the_recording_as_emcy_and_fault_bit() {
    let o = run_with("drive_fault@3");
    let faults = json_of(&o.bytes, "/drive/fault");
    assert!(
        faults.iter().any(|f| f["code"] == 0x2310 && f["source"] == "drive"),
        "{faults:?}"
    );
    let fb = json_of(&o.bytes, "/drive/feedback");
    assert!(fb.iter().any(|d| d["statusword"].as_u64().unwrap() & 0x0008 != 0));
    let ev = json_of(&o.bytes, "/events");
    assert!(ev.iter().any(|e| e["kind"] == "device_fault"));
}

#[test]
fn a_healthy_run_has_no_faults() {
    let dir = tempfile::tempdir().unwrap();
    let s = run_lockstep(&root().join("configs/sim-safety.toml"), dir.path(), &[]);
    assert_eq!(s["state"], "done", "{s}");
    assert_eq!(s["supervisor_state"], "idle");
    assert_eq!(s["faults"], serde_json::json!([]));
    let bytes = read_file(s["recording"].as_str().unwrap().as_ref());
    let sup: Vec<String> = json_of(&bytes, "/supervisor")
        .iter()
        .map(|r| r["to"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(sup, ["armed", "running", "idle"]);
}

#[test]
fn faults_from_the_config_are_injected_too() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(root().join("configs/sim-safety.toml"))
        .unwrap()
        .replace(
            "profile = \"profiles/",
            &format!("profile = \"{}/configs/profiles/", root().display()),
        )
        .replace("# [[sim.faults]]", "[[sim.faults]]")
        .replace("# kind = ", "kind = ")
        .replace("# at_s = ", "at_s = ")
        .replace("# duration_s = ", "duration_s = ")
        .replace("# magnitude = ", "magnitude = ");
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = kneerig()
        .arg("run")
        .arg("--config")
        .arg(&cfg)
        .args(["--json", "--data-dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    let s: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["faults"][0]["kind"], "pf_overload", "{s}");
    assert_eq!(s["faults"][0]["cause"], "pf_overload");
    assert_eq!(s["supervisor_state"], "faulted");
}

#[test]
fn bad_fault_specs_name_the_problem() {
    let out = kneerig()
        .args(["run", "--config"])
        .arg(root().join("configs/sim-safety.toml"))
        .args(["--inject", "meteor@3"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("meteor") && err.contains("drive_fault"), "{err}");
    let out = kneerig().arg("faults").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for k in FaultKind::ALL {
        assert!(text.contains(k.name()), "{text}");
    }
}

// A tare does not clear a cell that keeps drifting: its zero leaves the
// ±`safety.tare_steady_n` band again, and the reset stays refused.
#[test]
fn a_tare_does_not_clear_a_cell_that_still_drifts() {
    let script: Vec<String> = [
        "--reset-at",
        "5",
        "--tare-at",
        "6",
        "--reset-at",
        "7.5",
        "--reset-at",
        "9",
    ]
    .map(String::from)
    .to_vec();
    let o = run_scripted("quad_drift@3", &script);
    let s = &o.summary;
    assert_eq!(s["faults"][0]["cause"], "quad_drift", "{s}");
    let resets = s["resets"].as_array().unwrap();
    let got: Vec<(&str, &str)> = resets
        .iter()
        .map(|r| (r["command"].as_str().unwrap(), r["outcome"].as_str().unwrap()))
        .collect();
    assert_eq!(
        got,
        [
            ("reset", "refused"),
            ("tare", "accepted"),
            ("reset", "refused"),
            ("reset", "refused")
        ]
    );
    for r in resets.iter().filter(|r| r["command"] == "reset") {
        assert_eq!(r["cause"], "quad_drift", "{r}");
    }
    assert_eq!(s["supervisor_state"], "faulted");
    let ev = json_of(&o.bytes, "/events");
    assert!(ev.iter().any(|e| e["kind"] == "quad_tare"), "the tare is recorded");
    assert_eq!(ev.iter().filter(|e| e["kind"] == "reset_refused").count(), 3);
}

// The strap is under load while the drive is enabled: a tare then would
// hide that load, so it is refused.
#[test]
fn a_tare_is_refused_while_the_drive_is_enabled() {
    let dir = tempfile::tempdir().unwrap();
    let out = kneerig()
        .arg("run")
        .arg("--config")
        .arg(root().join("configs/sim-safety.toml"))
        .args(["--clock", "lockstep", "--json", "--data-dir"])
        .arg(dir.path())
        .args(["--tare-at", "3"])
        .output()
        .expect("kneerig runs");
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let s: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["resets"][0]["outcome"], "refused", "{s}");
    assert_eq!(s["resets"][0]["cause"], "drive_enabled");
    assert_eq!(s["state"], "done");
}
