//! Device clocks that disagree with the loop's, through the rig emulator on
//! the lockstep clock: the DAQ board's clock 5 s ahead and 200 ppm fast,
//! the tracker bridge's 3 s ahead and 200 ppm slow; then clocks behind
//! (−5 s at −200 ppm, −50 ms, against an epoch: the counters are unsigned,
//! as a board's free-running µs counter is); every link with 1 ms of
//! transmission jitter. The phase lock, the late-step count and the
//! tracking must be those of a run with the rig's own clocks, and the
//! estimated offsets and drifts within stated bounds of the emulator's true
//! values. Nothing here asserts on wall-clock time.

#[path = "hardware_common/mod.rs"]
mod hardware_common;

use hardware_common::*;
use serde_json::Value;

/// An emulated device clock: epoch (µs), offset (µs), drift (ppm).
#[derive(Clone, Copy)]
struct Clock {
    epoch_us: u64,
    offset_us: i64,
    drift_ppm: f64,
}

impl Clock {
    const fn new(epoch_us: u64, offset_us: i64, drift_ppm: f64) -> Self {
        Clock {
            epoch_us,
            offset_us,
            drift_ppm,
        }
    }

    /// The `[hardware.emulator.NAME]` table, with 1 ms of jitter.
    fn toml(&self, name: &str) -> String {
        format!(
            "[hardware.emulator.{name}]\nepoch_us = {}\noffset_us = {}\ndrift_ppm = {:.1}\njitter_us = 1000\n",
            self.epoch_us, self.offset_us, self.drift_ppm
        )
    }

    /// Device clock minus rig time at rig time `t_s`.
    fn offset_at(&self, t_s: f64) -> f64 {
        self.epoch_us as f64 + self.offset_us as f64 + self.drift_ppm * t_s
    }
}

/// A board that has been up an hour.
const HOUR_US: u64 = 3_600_000_000;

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

/// Run with `daq` and `tracker` clocks and compare with `aligned` (the run
/// with the rig's own clocks): the same steps, missing and late counts, the
/// VIVO's start at the same loop time, the same tracking; the estimates
/// within their bounds of the true clocks.
fn like_aligned(aligned: &(Value, Vec<u8>, String), daq: Clock, tracker: Clock) {
    let (aligned, bytes_a, _) = aligned;
    let (skewed, bytes_s, log) = run(&format!("{}\n{}", daq.toml("daq_clock"), tracker.toml("tracker_clock")));
    for k in ["vivo_steps", "vivo_missing_steps", "vivo_late_steps"] {
        assert_eq!(aligned[k], skewed[k], "{k}: aligned {aligned}\nskewed {skewed}");
    }
    assert!(aligned["vivo_steps"].as_u64().unwrap() > 100, "{aligned}");
    assert_eq!(skewed["vivo_late_steps"], 0, "{skewed}");
    // The VIVO starts at the same loop time (within one DAQ period and the
    // jitter), though its first step is stamped seconds off on the device.
    let (ta, ts) = (
        first_event_at(bytes_a, "vivo_started").expect("vivo_started"),
        first_event_at(&bytes_s, "vivo_started").expect("vivo_started"),
    );
    assert!(
        (ta - ts).abs() <= 0.003,
        "vivo_started at {ta} s aligned, {ts} s skewed"
    );
    let (rmse_a, na) = tracking(bytes_a);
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
    let (true_daq, true_tracker) = (daq.offset_at(rig_s), tracker.offset_at(rig_s));
    let d = &c["daq"];
    let t = &c["tracker"];
    let f = |v: &Value, k: &str| v[k].as_f64().unwrap();
    eprintln!(
        "clocks: daq offset error {:.0} µs, drift {:.1} ppm (true {}), jitter {:.0} µs, uncertainty {:.0} µs; \
         tracker offset error {:.0} µs, drift {:.1} ppm (true {}), jitter {:.0} µs, uncertainty {:.0} µs; \
         tracking RMSE {rmse_s:.3} N vs {rmse_a:.3} N aligned",
        f(d, "offset_us") - true_daq,
        f(d, "drift_ppm"),
        daq.drift_ppm,
        f(d, "jitter_us"),
        f(d, "uncertainty_us"),
        f(t, "offset_us") - true_tracker,
        f(t, "drift_ppm"),
        tracker.drift_ppm,
        f(t, "jitter_us"),
        f(t, "uncertainty_us"),
    );
    // Bounds: offsets within 300 µs (the newest stamp's distance from the
    // fit, one drift error over the window), drifts within 20 ppm (the
    // bound `rt::clocksync` states): the emulator holds a jittered frame to
    // the SYNC nearest its send time, so each bucket's least delay is 0.
    for (name, v, truth, clock) in [("daq", d, true_daq, daq), ("tracker", t, true_tracker, tracker)] {
        assert!((f(v, "offset_us") - truth).abs() < 300.0, "{name}: {c}");
        assert!((f(v, "drift_ppm") - clock.drift_ppm).abs() < 20.0, "{name}: {c}");
        assert!(f(v, "jitter_us") > 100.0, "{name}: the jitter is seen: {c}");
        assert_eq!(v["out_of_bounds"], false, "{name}: {c}");
        assert_eq!(v["steps"], 0, "{name}: no clock step: {c}");
    }
    assert!(!log.contains("beyond hardware.clocks bounds"), "{log}");
    assert!(!log.contains("device clock stepped"), "{log}");
    // The recording carries the estimates through the run on `/clock/sync`,
    // once a second of rig time, each within the same bounds of the true
    // offsets once the fit has its drift (4 complete 0.5 s buckets).
    let syncs = json_of(&bytes_s, "/clock/sync");
    assert!(
        (syncs.len() as f64 - rig_s).abs() <= 2.0,
        "{} /clock/sync records in {rig_s} s of rig time",
        syncs.len()
    );
    let mut checked = 0;
    for r in &syncs {
        let t_s = r["t_us"].as_f64().unwrap() * 1e-6;
        if t_s < 4.0 {
            continue;
        }
        for (name, clock) in [("daq", daq), ("tracker", tracker)] {
            let off = r[name]["offset_us"].as_f64().unwrap();
            assert!(
                (off - clock.offset_at(t_s)).abs() < 300.0,
                "{name} at {t_s} s: {off} µs, true {}: {r}",
                clock.offset_at(t_s)
            );
            assert_eq!(r[name]["steps"], 0, "{r}");
        }
        checked += 1;
    }
    assert!(checked >= 5, "{checked} /clock/sync records after 4 s");
    // Each device message records both times: its payload keeps the
    // device's stamp, its MCAP log time is the aligned loop time: the stamp
    // less the device clock's true offset, within the same bound (after
    // 4 s, the fit having its drift).
    let keep =
        |t: &str| matches!(t, "/quad/load" | "/pf/load" | "/vivo/step" | "/vivo/state") || t.starts_with("/tracker/");
    let msgs = kneerig::recording::decode::json_messages(&bytes_s, keep).expect("valid MCAP");
    let mut n = 0usize;
    for (topic, log_ns, v) in &msgs {
        let log_us = *log_ns as f64 / 1000.0;
        let clock = if topic.starts_with("/tracker/") { tracker } else { daq };
        let stamp = v["t_us"].as_f64().unwrap();
        // The rig time the stamp was taken at (the offset's drift over the
        // offset itself is below a microsecond here).
        let t_true = stamp - clock.offset_at(log_us * 1e-6);
        if t_true < 4e6 {
            continue;
        }
        let err = t_true - log_us;
        assert!(
            err.abs() < 300.0,
            "{topic}: stamp {stamp} µs, log time {log_us} µs, error {err} µs"
        );
        n += 1;
    }
    assert!(n > 10_000, "{n} device messages checked");
}

fn aligned_run() -> (Value, Vec<u8>, String) {
    let a = run("");
    // The aligned run's clocks agree with the loop's.
    let ca = &a.0["clocks"]["daq"];
    assert!(ca["offset_us"].as_f64().unwrap().abs() < 300.0, "{ca}");
    assert!(ca["drift_ppm"].as_f64().unwrap().abs() < 20.0, "{ca}");
    a
}

#[test]
fn disagreeing_device_clocks_lock_and_track_as_aligned_ones() {
    like_aligned(
        &aligned_run(),
        Clock::new(0, 5_000_000, 200.0),
        Clock::new(0, 3_000_000, -200.0),
    );
}

#[test]
fn device_clocks_behind_the_loop_lock_and_track_as_aligned_ones() {
    let aligned = aligned_run();
    // The DAQ (whose stamps carry the VIVO steps) 5 s behind and slow, the
    // tracker 50 ms behind; then the DAQ 50 ms behind (the case that made
    // 995 of 997 steps late before alignment) and the tracker 5 s behind
    // and fast.
    like_aligned(
        &aligned,
        Clock::new(HOUR_US, -5_000_000, -200.0),
        Clock::new(HOUR_US, -50_000, 0.0),
    );
    like_aligned(
        &aligned,
        Clock::new(HOUR_US, -50_000, 0.0),
        Clock::new(HOUR_US, -5_000_000, 200.0),
    );
}

#[test]
fn paced_run_with_disagreeing_clocks_counts_every_step_and_steps_only_with_overruns() {
    // On the wall clock (host load decides the overruns): counts and ratios
    // only. The DAQ 5 s ahead and fast, the tracker 50 ms behind (against
    // an epoch), both jittered.
    let dir = tempfile::tempdir().unwrap();
    let clocks = format!(
        "{}\n{}",
        Clock::new(0, 5_000_000, 200.0).toml("daq_clock"),
        Clock::new(HOUR_US, -50_000, 0.0).toml("tracker_clock")
    );
    // Counts and clocks are judged here, not the supervisor's deadlines
    // (the fault tests do): a starved emulator may answer nothing for
    // longer than the emulated config's 400 ms (as hardware_e2e's paced run).
    let s = setup_with(dir.path(), "hardware", move |t| {
        let t = t.replace("_deadline_ms = 400.0", "_deadline_ms = 5000.0");
        format!("{t}\n{clocks}")
    });
    let _emu = start_emulator(&s, &[]);
    let run = run_daemon(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    let n = |k: &str| sum[k].as_u64().unwrap_or_else(|| panic!("{k} in {sum}"));
    let (steps, missing, late, overruns) = (
        n("vivo_steps"),
        n("vivo_missing_steps"),
        n("vivo_late_steps"),
        n("overruns"),
    );
    let c = &sum["clocks"];
    let clock_steps = c["daq"]["steps"].as_u64().unwrap() + c["tracker"]["steps"].as_u64().unwrap();
    eprintln!(
        "paced, skewed clocks: {steps} steps, {missing} missing, {late} late, {overruns} overruns, {clock_steps} clock steps; clocks {c}"
    );
    // One cycle of 1000 steps and the end, none missing.
    assert_eq!(steps, 1001, "{sum}");
    assert_eq!(missing, 0, "{sum}");
    // Late only where the host froze the loop (see hardware_e2e's paced run).
    assert!(late <= overruns + 5, "{late} late episodes, {overruns} overruns: {c}");
    // The emulator's device time falls back only by skipped ticks, and a
    // step is at least `clocks.step_us` (5 ticks): per link, at most one
    // step per five overruns.
    assert!(
        clock_steps <= 2 * overruns / 5,
        "{clock_steps} clock steps, {overruns} overruns: {c}"
    );
    // `/metrics` through the run (once the loop has link statistics):
    // every clock figure per link, the step counters never going back and
    // ending at most at the summary's, the DAQ's offset 5 s less what the
    // skipped ticks took from the emulator's SYNC-counting device time.
    let with_clocks: Vec<&String> = run
        .metrics
        .iter()
        .filter(|m| m.contains("kneerig_clock_daq_offset_us"))
        .collect();
    assert!(
        with_clocks.len() >= 3 && with_clocks.len() + 2 >= run.metrics.len(),
        "{} of {} metrics snapshots with the clocks",
        with_clocks.len(),
        run.metrics.len()
    );
    let value = |text: &str, name: &str| -> f64 {
        text.lines()
            .find_map(|l| l.strip_prefix(name).and_then(|r| r.strip_prefix(' ')))
            .unwrap_or_else(|| panic!("{name} not in /metrics:\n{text}"))
            .trim()
            .parse()
            .unwrap()
    };
    for link in ["daq", "tracker"] {
        let mut last = 0.0;
        for m in &with_clocks {
            for k in ["offset_us", "drift_ppm", "jitter_us"] {
                assert!(value(m, &format!("kneerig_clock_{link}_{k}")).is_finite());
            }
            let steps = value(m, &format!("kneerig_clock_{link}_steps_total"));
            assert!(steps >= last, "{link} steps_total went back: {last} → {steps}");
            last = steps;
        }
        assert!(last <= c[link]["steps"].as_f64().unwrap(), "{link}: {last} vs {c}");
    }
    let off = value(with_clocks.last().unwrap(), "kneerig_clock_daq_offset_us");
    let lost_us = overruns as f64 * 1000.0;
    assert!(
        off <= 5_000_000.0 + 50_000.0 && off >= 5_000_000.0 - lost_us - 50_000.0,
        "DAQ offset {off} µs ({overruns} overruns)"
    );
}
