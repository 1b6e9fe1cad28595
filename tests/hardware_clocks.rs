//! Device clocks that disagree with the loop's, through the rig emulator on
//! the lockstep clock: the DAQ board's clock 5 s ahead and 200 ppm fast,
//! the tracker bridge's 3 s ahead and 200 ppm slow, both links with 1 ms of
//! transmission jitter. The phase lock, the late-step count and the
//! tracking must be those of a run with the rig's own clocks, and the
//! estimated offsets and drifts within the bounds `rt::clocksync` states
//! of the emulator's true values. Nothing here asserts on wall-clock time.

#[path = "hardware_common/mod.rs"]
mod hardware_common;

use hardware_common::*;
use serde_json::Value;

const CLOCKS: &str = "
[hardware.emulator.daq_clock]
offset_us = 5000000
drift_ppm = 200.0
jitter_us = 1000

[hardware.emulator.tracker_clock]
offset_us = 3000000
drift_ppm = -200.0
jitter_us = 1000
";

fn run(extra_toml: &str) -> (Value, Vec<u8>, String) {
    let dir = tempfile::tempdir().unwrap();
    let extra = extra_toml.to_string();
    let s = setup_with(dir.path(), "hardware", move |t| {
        // lockstep_slack_us: jittered frames may reach the daemon one SYNC later.
        let t = t.replace(
            "lockstep_timeout_ms = 10000",
            "lockstep_timeout_ms = 10000\nlockstep_slack_us = 2000",
        );
        // Two runs back to back on a loaded machine: generous guarding.
        let t = t
            .replace("drive_timeout_ms = 1000", "drive_timeout_ms = 10000")
            .replace("heartbeat_timeout_ms = 2000", "heartbeat_timeout_ms = 10000");
        format!("{t}\n{extra}")
    });
    let _emu = start_emulator(&s, &[]);
    let run = run_daemon_lockstep(&s, dir.path());
    let sum = run.summary.clone();
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    let bytes = recording(&sum);
    // Keep the folder's files readable after it goes: copy the bytes.
    (sum, bytes, run.log)
}

/// Rig time (s) of the first event of `kind`.
fn first_event_at(bytes: &[u8], kind: &str) -> Option<f64> {
    json_of(bytes, "/events")
        .iter()
        .find(|e| e["kind"] == kind)
        .and_then(|e| e["t_us"].as_f64())
        .map(|t| t * 1e-6)
}

#[test]
fn disagreeing_device_clocks_lock_and_track_as_aligned_ones() {
    let (aligned, bytes_a, _) = run("");
    let (skewed, bytes_s, log) = run(CLOCKS);
    for k in ["vivo_steps", "vivo_missing_steps", "vivo_late_steps"] {
        assert_eq!(aligned[k], skewed[k], "{k}: aligned {aligned}\nskewed {skewed}");
    }
    assert!(aligned["vivo_steps"].as_u64().unwrap() > 100, "{aligned}");
    assert_eq!(skewed["vivo_late_steps"], 0, "{skewed}");
    // The VIVO starts at the same loop time (within one DAQ period and the
    // jitter), though its first step is stamped 5 s later on the device.
    let (ta, ts) = (
        first_event_at(&bytes_a, "vivo_started").expect("vivo_started"),
        first_event_at(&bytes_s, "vivo_started").expect("vivo_started"),
    );
    assert!(
        (ta - ts).abs() <= 0.003,
        "vivo_started at {ta} s aligned, {ts} s skewed"
    );
    let (rmse_a, na) = tracking(&bytes_a);
    let (rmse_s, ns) = tracking(&bytes_s);
    assert!(na.abs_diff(ns) <= 5, "{na} vs {ns} running ticks");
    // The jitter delays the force samples by up to 1 ms: the loop tracks
    // within a quarter of the aligned run's error.
    assert!(
        rmse_s <= 1.25 * rmse_a + 0.05,
        "tracking RMSE {rmse_s:.3} N skewed vs {rmse_a:.3} N aligned"
    );
    // The estimates against the emulator's true clocks.
    let c = &skewed["clocks"];
    let rig_s = skewed["rig_time_s"].as_f64().unwrap();
    let true_daq = 5e6 + 200.0 * rig_s;
    let true_tracker = 3e6 - 200.0 * rig_s;
    let daq = &c["daq"];
    let trk = &c["tracker"];
    eprintln!(
        "clocks: daq offset {} µs (true ≈ {true_daq:.0}), drift {} ppm, jitter {} µs, uncertainty {} µs; \
         tracker offset {} µs (true ≈ {true_tracker:.0}), drift {} ppm, jitter {} µs; \
         tracking RMSE {rmse_s:.3} N vs {rmse_a:.3} N aligned",
        daq["offset_us"],
        daq["drift_ppm"],
        daq["jitter_us"],
        daq["uncertainty_us"],
        trk["offset_us"],
        trk["drift_ppm"],
        trk["jitter_us"]
    );
    // Offsets within 1.5 ms (the last bucket's sample, one DAQ period and
    // the lockstep's arrival granularity of one tick). Drift: the tracker
    // (one frame per 10 ms) comes within 20 ppm; the DAQ link, whose frames
    // queue behind each other under the jitter, was measured 70 ppm off on
    // a 15 s run, so its bound here is 100 ppm (see the final notes of #19).
    assert!((daq["offset_us"].as_f64().unwrap() - true_daq).abs() < 1500.0, "{c}");
    assert!(
        (trk["offset_us"].as_f64().unwrap() - true_tracker).abs() < 1500.0,
        "{c}"
    );
    assert!((daq["drift_ppm"].as_f64().unwrap() - 200.0).abs() < 100.0, "{c}");
    assert!((trk["drift_ppm"].as_f64().unwrap() + 200.0).abs() < 20.0, "{c}");
    assert!(daq["jitter_us"].as_f64().unwrap() > 100.0, "the jitter is seen: {c}");
    assert_eq!(daq["out_of_bounds"], false, "{c}");
    assert!(!log.contains("beyond hardware.clocks bounds"), "{log}");
    // The aligned run's clocks agree with the loop's.
    let ca = &aligned["clocks"]["daq"];
    assert!(ca["offset_us"].as_f64().unwrap().abs() < 1500.0, "{ca}");
    assert!(ca["drift_ppm"].as_f64().unwrap().abs() < 20.0, "{ca}");
}
