//! Every way a loaded run ends, through the rig emulator and the daemon as
//! two real processes on the lockstep clock (each tick waits for the
//! emulator, so nothing depends on the host's load): the normal end, a stop
//! request, the e-stop, a supervisor *ramp-down* reaction, a supervisor
//! *disable* reaction and a drive fault. For each, the force trace the
//! recording holds after the trigger, the state the drive ends in (from its
//! statusword and the emulator's own account of the stop ramps it ran) and
//! the option codes the bring-up wrote and read back. No assertion is on a
//! wall-clock duration.
//!
//! What is safe where (docs/hardware.md, "How the drive stops"): where the
//! loop still runs, the force comes down under control first (normal end,
//! stop, SIGINT/SIGTERM, ramp-down); where the loop stops the carriage at
//! once (e-stop, disable reactions) it asks the drive's quick stop (0x605A
//! = 2: the 0x6085 ramp, then *switch on disabled*); a drive in fault
//! follows 0x605E (power off at once).

#[path = "hardware_common/mod.rs"]
mod hardware_common;

use hardware_common::*;
use serde_json::Value;

/// `control.ramp_n_per_s` and `control.unload_to_n` of
/// configs/emulated-rig.toml.
const RAMP_N_PER_S: f64 = 250.0;
const UNLOAD_TO_N: f64 = 20.0;
/// CiA 402 statusword states (0x6041 with mask 0x006F).
const READY_TO_SWITCH_ON: u64 = 0x0021;
const SWITCH_ON_DISABLED: u64 = 0x0040;

/// One path's run: the summary, the recording's `/control` and
/// `/drive/feedback`, the emulator's session report.
struct PathRun {
    summary: Value,
    control: Vec<Value>,
    drive: Vec<Value>,
    report: Value,
    log: String,
}

/// Run the short DKB on the emulated rig in lockstep with `emu` emulator
/// arguments, `daemon` extra `kneerig run` arguments and the config text
/// edited by `edit`.
fn run_path(emu: &[&str], daemon: &[&str], edit: impl FnOnce(String) -> String) -> PathRun {
    let dir = tempfile::tempdir().unwrap();
    let s = setup_with(dir.path(), "hardware", edit);
    let (mut proc_, report) = start_emulator_reporting(&s, emu);
    let run = run_daemon_lockstep_with(&s, dir.path(), daemon);
    // `--once`: the emulator ends with the daemon's session and prints its
    // report (killed by `Proc`'s drop only if it does not, within 60 s).
    let child = proc_.0.as_mut().unwrap();
    for _ in 0..600 {
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    drop(proc_);
    let text = report.join().unwrap();
    let report = text
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<Value>(l).ok())
        .and_then(|v| v["sessions"].get(0).cloned())
        .unwrap_or_else(|| panic!("no session report from the emulator: {text:?}"));
    let bytes = recording(&run.summary);
    check_option_codes(&bytes);
    PathRun {
        control: json_of(&bytes, "/control"),
        drive: json_of(&bytes, "/drive/feedback"),
        summary: run.summary,
        report,
        log: run.log,
    }
}

/// The stop option codes and ramps were written and read back at bring-up
/// (the transcript in the recording's metadata).
fn check_option_codes(bytes: &[u8]) {
    let summary = mcap::Summary::read(bytes).unwrap().expect("summary section");
    let meta = mcap::read::metadata(bytes, &summary.metadata_indexes[0]).unwrap();
    let bringup = &meta.metadata["hardware_bringup"];
    for what in [
        "quick stop option code",
        "shutdown option code",
        "disable operation option code",
        "fault reaction option code",
        "profile deceleration",
        "quick stop deceleration",
    ] {
        let line = bringup
            .lines()
            .find(|l| l.contains(what))
            .unwrap_or_else(|| panic!("{what:?} not in the bring-up transcript:\n{bringup}"));
        assert!(line.contains("read back"), "{what}: {line}");
    }
}

/// The statusword's CiA 402 state bits of the last drive feedback.
fn final_drive_state(r: &PathRun) -> u64 {
    r.drive.last().expect("drive feedback")["statusword"].as_u64().unwrap() & 0x006F
}

/// Index of the first `/control` tick at or after rig time `t_us`.
fn tick_at(control: &[Value], t_us: u64) -> usize {
    control
        .iter()
        .position(|c| c["t_us"].as_u64().unwrap() >= t_us)
        .expect("tick after the trigger")
}

/// Index of the last `/control` tick with the actuator enabled.
fn last_enabled(control: &[Value]) -> usize {
    control
        .iter()
        .rposition(|c| c["enabled"] == true)
        .expect("an enabled tick")
}

fn f(v: &Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or(f64::NAN)
}

/// From `from`, the setpoint comes down (never up) at no more than `rate`
/// N/s to `to`, the measured force follows it, and the actuator goes off
/// only after both are down: the controlled unload.
fn assert_unloaded_under_control(r: &PathRun, from: usize, rate: f64, to: f64, states: &[&str]) {
    let c = &r.control;
    let off = last_enabled(c);
    assert!(
        off > from,
        "the actuator went off at the trigger (tick {from}, last enabled {off})"
    );
    let f0 = f(&c[from], "setpoint_n");
    assert!(f0 > 200.0, "loaded at the trigger: {}", c[from]);
    let dt = 1e-3;
    // The tick the setpoint reached `to`: the one that switches the
    // actuator off (normal end, stop), or one while it holds there.
    let reach = from
        + c[from..]
            .iter()
            .position(|c| f(c, "setpoint_n") <= to + 1e-6)
            .unwrap_or_else(|| panic!("setpoint never down to {to} N: {}", c[off]));
    assert!(
        reach <= off + 1,
        "the actuator went off at {off}, before the setpoint was down ({reach})"
    );
    for w in c[from..=reach].windows(2) {
        let (a, b) = (f(&w[0], "setpoint_n"), f(&w[1], "setpoint_n"));
        assert!(b <= a + 1e-6, "setpoint up during the unload: {a} → {b}");
        assert!(a - b <= rate * dt + 1e-3, "faster than {rate} N/s: {a} → {b}");
    }
    for x in &c[from + 1..=off] {
        let st = x["state"].as_str().unwrap();
        assert!(states.contains(&st), "state {st} during the unload");
    }
    let meas_off = f(&c[off], "measured_n");
    assert!(meas_off < to + 30.0, "measured {meas_off} N when the actuator went off");
    let ticks = (reach - from) as f64;
    let expected = (f0 - to) / rate / dt;
    assert!(
        ticks >= expected * 0.99 && ticks <= expected * 1.01 + 2.0,
        "{ticks} ticks of unload for {f0:.0} → {to} N at {rate} N/s"
    );
    eprintln!(
        "unload: {f0:.1} N → {to} N in {ticks} ticks; measured {meas_off:.1} N at the last enabled tick ({})",
        off as i64 - reach as i64
    );
}

/// The drive's stop ramps as the emulator ran them: (from, to, t0, t1, v0).
fn ramps(r: &PathRun) -> Vec<(String, String, f64, f64, f64)> {
    serde_json::from_value(r.report["ramps"].clone()).unwrap_or_default()
}

#[test]
fn a_normal_end_unloads_then_shuts_down_on_the_slow_down_ramp() {
    let r = run_path(&[], &[], |t| t);
    assert_eq!(r.summary["state"], "done", "{}\n{}", r.summary, r.log);
    let c = &r.control;
    let from = c.iter().position(|c| c["state"] == "unloading").expect("unloading");
    assert_unloaded_under_control(&r, from - 1, RAMP_N_PER_S, UNLOAD_TO_N, &["unloading", "done"]);
    assert_eq!(
        final_drive_state(&r),
        READY_TO_SWITCH_ON,
        "0x605B's shutdown ends in ready to switch on"
    );
    let states: Vec<String> = serde_json::from_value(r.report["cia402_states"].clone()).unwrap();
    assert_eq!(
        states.last().map(String::as_str),
        Some("ready to switch on"),
        "{states:?}"
    );
}

#[test]
fn a_stop_unloads_under_control_then_shuts_down() {
    let r = run_path(&[], &["--stop-at", "7.0"], |t| t);
    assert_eq!(r.summary["state"], "stopped", "{}\n{}", r.summary, r.log);
    let from = tick_at(&r.control, 7_000_000);
    assert_eq!(r.control[from]["state"], "stopping", "{}", r.control[from]);
    assert_unloaded_under_control(&r, from, RAMP_N_PER_S, UNLOAD_TO_N, &["stopping", "stopped"]);
    assert_eq!(final_drive_state(&r), READY_TO_SWITCH_ON);
    assert_eq!(r.summary["resets"][0]["command"], "stop", "{}", r.summary);
    // The same run asked twice: the second request disables at once.
    let r2 = run_path(&[], &["--stop-at", "7.0", "--stop-at", "7.5"], |t| t);
    assert_eq!(r2.summary["state"], "stopped");
    let off = last_enabled(&r2.control);
    let t_off = r2.control[off]["t_us"].as_u64().unwrap();
    assert!((7_499_000..7_502_000).contains(&t_off), "off at {t_off} µs");
    assert!(f(&r2.control[off], "setpoint_n") > 200.0, "{}", r2.control[off]);
}

#[test]
fn an_estop_quick_stops_the_carriage_and_powers_off() {
    let r = run_path(&[], &["--estop-at", "7.0"], |t| t);
    assert_eq!(r.summary["state"], "estopped", "{}\n{}", r.summary, r.log);
    let c = &r.control;
    let from = tick_at(c, 7_000_000);
    let off = last_enabled(c);
    assert!(
        off < from,
        "enabled after the e-stop: last enabled tick {off}, e-stop {from}"
    );
    assert!(f(&c[from], "measured_n") > 300.0, "loaded at the e-stop: {}", c[from]);
    // The drive: quick stop (0x0002), its 0x6085 ramp from the carriage's
    // speed, then switch on disabled (0x605A = 2), not shutdown's ramp.
    let cws: Vec<u64> = serde_json::from_value(r.report["controlwords"].clone()).unwrap();
    assert!(cws.contains(&0x0002), "no quick stop sent: {cws:?}");
    let rs = ramps(&r);
    let qs: Vec<_> = rs.iter().filter(|x| x.0 == "quick stop active").collect();
    assert_eq!(qs.len(), 1, "{rs:?}");
    assert_eq!(qs[0].1, "switch on disabled", "{rs:?}");
    // At 5000 mm/s² the carriage's few mm/s stop within a few ms.
    assert!(qs[0].3 - qs[0].2 < 0.02, "quick stop ramp {:?}", qs[0]);
    assert!(
        !rs.iter().any(|x| x.1 == "ready to switch on"),
        "a shutdown ramp ran: {rs:?}"
    );
    assert_eq!(final_drive_state(&r), SWITCH_ON_DISABLED);
    // The force after: the braked carriage holds the tendon; it does not
    // rise beyond what the flexing knee adds in the ticks the run has left.
    let f0 = f(&c[from], "measured_n");
    let after = c[from..].iter().map(|c| f(c, "measured_n")).fold(f64::MIN, f64::max);
    eprintln!(
        "e-stop at {f0:.1} N; highest force after {after:.1} N over {} ticks",
        c.len() - from
    );
    assert!(after < f0 + 50.0, "{f0} → {after}");
}

#[test]
fn a_ramp_down_reaction_unloads_to_the_hold_force_and_a_disable_reaction_quick_stops() {
    // P-F A-P beyond 150 N (reached as the knee flexes under 500 N):
    // pf_overload, ramp-down to `safety.hold_n` at `safety.ramp_down_n_per_s`.
    let r = run_path(&[], &[], |t| t.replace("[safety]\n", "[safety]\npf_max_ap_n = 150.0\n"));
    let faults = &r.summary["faults"];
    assert_eq!(faults[0]["cause"], "pf_overload", "{}\n{}", r.summary, r.log);
    let c = &r.control;
    let from = c.iter().position(|c| c["state"] == "holding").expect("holding");
    assert_unloaded_under_control(&r, from - 1, 500.0, 20.0, &["holding", "faulted"]);
    // A disable reaction: the carriage faster than 2 mm/s (the preload's
    // approach or the flexion).
    let r = run_path(&[], &[], |t| {
        t.replace("[safety]\n", "[safety]\nvelocity_max_mm_s = 2.0\n")
    });
    assert_eq!(
        r.summary["faults"][0]["cause"], "velocity_limit",
        "{}\n{}",
        r.summary, r.log
    );
    assert_eq!(r.summary["state"], "faulted", "{}", r.summary);
    let rs = ramps(&r);
    assert!(
        rs.iter()
            .any(|x| x.0 == "quick stop active" && x.1 == "switch on disabled"),
        "no quick stop ramp: {rs:?}"
    );
    assert_eq!(final_drive_state(&r), SWITCH_ON_DISABLED);
}

#[test]
fn a_drive_fault_powers_off_at_once_as_0x605e_says() {
    let r = run_path(&["--drive-fault-at", "7.0"], &[], |t| t);
    assert_eq!(r.summary["state"], "error", "{}\n{}", r.summary, r.log);
    // 0x605E = 0: no ramp; the drive sits in fault, power stage off.
    let rs = ramps(&r);
    assert!(rs.is_empty(), "a ramp ran after the fault: {rs:?}");
    let sw = r.drive.last().unwrap()["statusword"].as_u64().unwrap();
    assert_ne!(sw & 0x0008, 0, "fault bit: 0x{sw:04X}");
    assert_eq!(sw & 0x0004, 0, "operation enabled: 0x{sw:04X}");
    let c = &r.control;
    let from = tick_at(c, 7_000_000);
    let f0 = f(&c[from], "measured_n");
    let after = c[from..].iter().map(|c| f(c, "measured_n")).fold(f64::MIN, f64::max);
    eprintln!("drive fault at {f0:.1} N; highest force after {after:.1} N");
    assert!(after < f0 + 50.0, "{f0} → {after}");
}
