//! End to end without the rig: the rig emulator (real ptys, a loopback TCP
//! cannelloni link) and the daemon with the hardware backend, as two real
//! processes, running the one-cycle DKB closed loop. Tracking, completeness
//! and the fault reactions are judged on the lockstep clock
//! (`hardware.lockstep`: each tick waits for the emulator's answer, so the
//! result does not depend on the host's load); a paced run and the
//! heartbeat loss run on the wall clock. No assertion is on a wall-clock
//! duration.

#[path = "hardware_common/mod.rs"]
mod hardware_common;

use hardware_common::*;
use serde_json::Value;

/// Every message of a finished run accounted for.
fn assert_complete(sum: &Value, bytes: &[u8]) {
    let link = &sum["link"];
    for l in ["daq", "tracker"] {
        for k in [
            "crc_errors",
            "malformed",
            "seq_gaps",
            "lost_frames",
            "sample_gaps",
            "queue_dropped",
            "stale",
        ] {
            assert_eq!(link[l][k], 0, "{l}.{k} in {link}");
        }
        assert!(link[l]["frames"].as_u64().unwrap() > 1000, "{link}");
    }
    let can = &link["can"];
    assert_eq!(can["queue_dropped"], 0, "{can}");
    assert_eq!(can["rx_errors"], 0, "{can}");
    assert_eq!(can["emcy"], 0, "{can}");
    // Every SYNC answered by TPDO1 and TPDO2.
    let syncs = can["syncs"].as_u64().unwrap();
    assert_eq!(can["tpdo1"].as_u64().unwrap(), syncs, "{can}");
    assert_eq!(can["tpdo2"].as_u64().unwrap(), syncs, "{can}");
    assert_eq!(sum["vivo_missing_steps"], 0, "{sum}");
    assert_eq!(sum["recording_dropped"], 0, "{sum}");
    // The DAQ's sample counter is contiguous in the recording.
    let seqs: Vec<u64> = json_of(bytes, "/quad/load")
        .iter()
        .map(|q| q["seq"].as_u64().unwrap())
        .collect();
    assert!(seqs.len() > 10_000, "{} quad samples", seqs.len());
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "gap in the recorded quad samples"
    );
    assert_eq!(
        json_of(bytes, "/vivo/step").len(),
        1000 + 1,
        "one cycle of 1000 steps and the end"
    );
    // The bring-up transcript travels with the recording.
    let summary = mcap::Summary::read(bytes).unwrap().expect("summary section");
    let meta = mcap::read::metadata(bytes, &summary.metadata_indexes[0]).unwrap();
    let bringup = &meta.metadata["hardware_bringup"];
    for step in [
        "NMT ResetNode",
        "PDO mapping",
        "NMT Start",
        "cia402: ready to switch on",
        "cia402: switched on",
    ] {
        assert!(bringup.contains(step), "{step:?} not in {bringup}");
    }
}

fn sim_rmse(profile_dir: &std::path::Path) -> f64 {
    let sim = setup(profile_dir, "sim");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_kneerig"))
        .args(["run", "--clock", "lockstep", "--json", "--config"])
        .arg(&sim.config)
        .arg("--data-dir")
        .arg(profile_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let sim_sum: Value = serde_json::from_slice(&out.stdout).unwrap();
    tracking(&recording(&sim_sum)).0
}

#[test]
fn dkb_closed_loop_through_the_emulator_tracks_like_the_simulated_backend() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup(dir.path(), "hardware");
    let _emu = start_emulator(&s, &[]);
    let run = run_daemon_lockstep(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    assert!(sum["error"].is_null(), "{sum}");
    assert_eq!(sum["backend"], "hardware");
    let bytes = recording(sum);
    assert_complete(sum, &bytes);
    let (rmse_hw, n) = tracking(&bytes);
    assert!(n > 9000, "{n} running ticks");
    let sim_dir = tempfile::tempdir().unwrap();
    let rmse_sim = sim_rmse(sim_dir.path());
    eprintln!(
        "lockstep tracking RMSE: hardware backend via emulator {rmse_hw:.3} N, simulated backend {rmse_sim:.3} N; link {}",
        sum["link"]
    );
    assert!(
        rmse_hw <= 2.0 * rmse_sim,
        "hardware {rmse_hw:.3} N vs sim {rmse_sim:.3} N"
    );
}

#[test]
fn paced_dkb_through_the_emulator_accounts_for_every_message() {
    let dir = tempfile::tempdir().unwrap();
    // This run judges the accounting of messages, steps and clocks on a
    // loaded host, not the supervisor's deadlines (the fault tests do): a
    // starved emulator may answer nothing for longer than the emulated
    // config's 400 ms.
    let s = setup_with(dir.path(), "hardware", |t| {
        t.replace("_deadline_ms = 400.0", "_deadline_ms = 5000.0")
    });
    let _emu = start_emulator(&s, &[]);
    let run = run_daemon(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    let bytes = recording(sum);
    assert_complete(sum, &bytes);
    // The status showed the links while the loop ran.
    assert!(
        run.statuses
            .iter()
            .any(|s| s["state"] == "running" && s["link"]["daq"]["frames"].as_u64().unwrap_or(0) > 0),
        "no link statistics in the status"
    );
    // Late steps come from the host's load only: a loop that skips ticks
    // leaves the emulator's device clock behind (its time counts SYNCs),
    // which the clock fit must take as a step rather than as a flood of late
    // VIVO steps. A freeze longer than the late limit (two step intervals,
    // 20 ms: at least 20 skipped ticks) makes its steps late until the fit
    // has seen the step (50 ms, five steps): at most one late episode per
    // skipped tick, and a few more.
    let overruns = sum["overruns"].as_u64().unwrap();
    let late = sum["vivo_late_steps"].as_u64().unwrap();
    let steps = sum["vivo_steps"].as_u64().unwrap();
    eprintln!(
        "paced: {steps} steps, {late} late episodes, {overruns} overruns; clocks {}",
        sum["clocks"]
    );
    assert!(late <= overruns + 5, "{late} late episodes, {overruns} overruns: {sum}");
    // Paced tracking depends on the host's load (a late sample is a late
    // sample); it is reported, and judged on the lockstep run above.
    let (rmse, _) = tracking(&bytes);
    eprintln!(
        "paced tracking RMSE via emulator {rmse:.3} N, {} overruns; link {}",
        sum["overruns"], sum["link"]
    );
}

#[test]
fn drive_fault_mid_run_stops_the_run_with_the_actuator_disabled() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup(dir.path(), "hardware");
    let _emu = start_emulator(&s, &["--drive-fault-at", "7.0"]);
    let run = run_daemon_lockstep(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "error", "{sum}\n--- daemon log ---\n{}", run.log);
    let err = sum["error"].as_str().unwrap();
    assert!(err.contains("EMCY 0x2310"), "{err}");
    // What status shows (the same link statistics).
    assert_eq!(sum["link"]["can"]["last_emcy_code"], 0x2310);
    assert_eq!(sum["link"]["can"]["emcy"], 1);
    assert!(run.log.contains("EMCY 0x2310"), "logged");
    let bytes = recording(sum);
    let ev = events(&bytes);
    assert!(ev.contains(&("device_fault".into(), 0x2310 as f64)), "{ev:?}");
    assert!(ev.iter().any(|(k, _)| k == "backend_error"), "{ev:?}");
    let faults = json_of(&bytes, "/drive/fault");
    assert!(
        faults.iter().any(|f| f["code"] == 0x2310 && f["source"] == "drive"),
        "{faults:?}"
    );
    // The fault came at rig time 7 s, in the running part.
    let fault_t = faults[0]["t_us"].as_u64().unwrap();
    assert!((7_000_000..7_010_000).contains(&fault_t), "fault at {fault_t} µs");
    // The statusword showed the fault and the actuator ended disabled.
    let fb = json_of(&bytes, "/drive/feedback");
    assert!(
        fb.iter().any(|d| d["statusword"].as_u64().unwrap() & 0x0008 != 0),
        "no fault bit seen"
    );
    let ctl = json_of(&bytes, "/control");
    assert_eq!(ctl.last().unwrap()["enabled"], false);
    assert_eq!(ctl.last().unwrap()["state"], "error");
}

#[test]
fn heartbeat_loss_stops_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup(dir.path(), "hardware");
    let _emu = start_emulator(&s, &["--heartbeat-loss-at", "6.0"]);
    let run = run_daemon(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "error", "{sum}\n--- daemon log ---\n{}", run.log);
    assert!(sum["error"].as_str().unwrap().contains("heartbeat lost"), "{sum}");
    assert_eq!(sum["link"]["can"]["heartbeat_lost"], true);
    assert!(
        run.statuses
            .iter()
            .any(|s| s["link"]["can"]["heartbeat_lost"] == true && s["state"] == "error"),
        "status shows it"
    );
    assert!(run.log.contains("heartbeat lost"));
    let bytes = recording(sum);
    let ev = events(&bytes);
    assert!(ev.contains(&("device_fault".into(), 0x8130 as f64)), "{ev:?}");
    let ctl = json_of(&bytes, "/control");
    assert_eq!(ctl.last().unwrap()["enabled"], false);
}

#[test]
fn crc_corrupted_daq_frames_are_counted_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup(dir.path(), "hardware");
    let _emu = start_emulator(&s, &["--corrupt-daq-at", "6.0", "--corrupt-daq-frames", "5"]);
    let run = run_daemon_lockstep(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    let daq = &sum["link"]["daq"];
    assert_eq!(daq["crc_errors"], 5, "{daq}");
    // Each corrupted frame is a lost frame: five gaps of one.
    assert_eq!(daq["seq_gaps"], 5, "{daq}");
    assert_eq!(daq["lost_frames"], 5, "{daq}");
    let bytes = recording(sum);
    let ev = events(&bytes);
    assert!(ev.contains(&("device_fault".into(), 0x0101 as f64)), "{ev:?}");
    assert!(run.log.contains("DeviceFault"), "logged");
}

#[test]
fn torque_mode_dkb_tracks_within_2x_of_the_simulated_backend_and_records_its_bring_up() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup_with(dir.path(), "hardware", |t| {
        t.replace("mode = \"cyclic_sync_velocity\"", "mode = \"cst\"")
    });
    let _emu = start_emulator(&s, &[]);
    let run = run_daemon_lockstep(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    let bytes = recording(sum);
    assert_complete(sum, &bytes);
    // The loop commanded torques, not velocities.
    let ctl = json_of(&bytes, "/control");
    let running: Vec<&Value> = ctl.iter().filter(|c| c["state"] == "running").collect();
    assert!(running.iter().all(|c| c["command_mm_s"] == 0.0), "velocity commanded");
    let torque: Vec<f64> = running
        .iter()
        .map(|c| c["command_torque_nm"].as_f64().unwrap())
        .collect();
    // 500 N through the statics (5 mm, 2:1, 90 %) is 0.221 N·m.
    let mean = torque.iter().sum::<f64>() / torque.len() as f64;
    assert!((0.15..0.3).contains(&mean), "mean torque {mean} N·m");
    // Tracking: the torque loop runs without the drive's velocity loop, so
    // it meets the carriage's inertia and the screw's Coulomb friction
    // itself; within 2× of the simulated backend (velocity mode) as the
    // issue asks of the hardware backend.
    let (rmse_hw, n) = tracking(&bytes);
    assert!(n > 9000, "{n} running ticks");
    let sim_dir = tempfile::tempdir().unwrap();
    let rmse_sim = sim_rmse(sim_dir.path());
    eprintln!(
        "lockstep tracking RMSE, cyclic synchronous torque via emulator {rmse_hw:.3} N, simulated backend {rmse_sim:.3} N"
    );
    assert!(
        rmse_hw <= 2.0 * rmse_sim,
        "torque mode {rmse_hw:.3} N vs sim {rmse_sim:.3} N"
    );
    // The bring-up is in /events, step by step, before the loop started.
    let ev = json_of(&bytes, "/events");
    let bring: Vec<&Value> = ev.iter().filter(|e| e["kind"] == "bring_up").collect();
    let has = |action: &str, index: u64, sub: u64, value: i64| {
        bring.iter().any(|e| {
            let b = &e["bringup"];
            b["action"] == action && b["index"] == index && b["sub"] == sub && b["value"] == value
        })
    };
    assert!(has("nmt", 0, 0, 0x81), "NMT reset node in {bring:?}");
    assert!(has("sdo_write", 0x6060, 0, 10), "mode written");
    assert!(has("mode_readback", 0x6061, 0, 10), "mode read back");
    assert!(has("pdo_mapping", 0x1600, 2, 0x6071_0010), "target torque mapped");
    assert!(has("sdo_write", 0x1016, 1, 127 << 16 | 1000), "heartbeat consumer");
    assert!(has("controlword", 0x6040, 0, 0x0007), "switch on");
    assert!(has("nmt", 0, 0, 0x01), "NMT start");
    let first_loop = ev.iter().position(|e| e["kind"] == "loop_started").unwrap();
    assert!(
        ev.iter().take(first_loop).filter(|e| e["kind"] == "bring_up").count() == bring.len(),
        "bring-up events come before the loop's"
    );
    let steps: Vec<u64> = bring.iter().map(|e| e["bringup"]["step"].as_u64().unwrap()).collect();
    assert!(steps.windows(2).all(|w| w[1] == w[0] + 1), "{steps:?}");
}

#[test]
fn a_killed_daemon_leaves_the_drive_to_stop_itself() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup(dir.path(), "hardware");
    let (mut emu, emu_out) = start_emulator_reporting(&s, &[]);
    let (mut daemon, _out, err) = spawn_daemon(&s, dir.path());
    // Wait until the loop runs with the drive enabled; the status shows the
    // bring-up meanwhile.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(240);
    let mut seen = None;
    while std::time::Instant::now() < deadline {
        if let Some(st) = status(&s)
            && st["quad"]["enabled"] == true
            && st["state"] == "running"
        {
            seen = Some(st);
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let st = seen.unwrap_or_else(|| {
        let _ = daemon.0.as_mut().unwrap().kill();
        panic!("never running; daemon log: {}", err.join().unwrap())
    });
    let bringup = st["bringup"].as_array().expect("bring-up in the status");
    assert!(
        bringup
            .iter()
            .any(|b| b["action"] == "mode_readback" && b["value"] == 9),
        "{bringup:?}"
    );
    assert!(
        st["link"]["can"]["master_heartbeats"].as_u64().unwrap() > 0,
        "{}",
        st["link"]
    );
    // SIGKILL: nothing of the daemon runs any more, no shutdown is sent.
    let mut child = daemon.0.take().unwrap();
    child.kill().unwrap();
    let _ = child.wait();
    // The emulator (--once) ends its session when the drive has reacted.
    let t0 = std::time::Instant::now();
    while emu.0.as_mut().unwrap().try_wait().unwrap().is_none() {
        assert!(t0.elapsed().as_secs() < 60, "the emulator did not end its session");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = emu_out.join().unwrap();
    let line = out
        .lines()
        .find(|l| l.contains("\"sessions\""))
        .unwrap_or_else(|| panic!("{out}"));
    let v: Value = serde_json::from_str(line).unwrap();
    let r = &v["sessions"][0];
    assert_eq!(r["consumer"], serde_json::json!([127, 1000]), "{r}");
    let trip = &r["guard_trip"];
    assert_eq!(trip["from_state"], "operation enabled", "{r}");
    assert_eq!(trip["connected"], false, "{r}");
    assert!(trip["silent_ms"].as_f64().unwrap() > 1000.0, "{trip}");
    assert_eq!(r["cia402_states"].as_array().unwrap().last().unwrap(), "fault", "{r}");
    eprintln!(
        "drive stopped itself {} ms after the daemon's last heartbeat",
        trip["silent_ms"]
    );
}

/// The mean quadriceps reading over the first 20 ms of a lockstep run
/// through the emulator whose cell reads 25 N off zero, with the extra
/// `kneerig run` arguments; the run and its recording's events.
fn early_quad_reading(extra: &[&str]) -> (f64, Run, Vec<(String, f64)>) {
    let dir = tempfile::tempdir().unwrap();
    let s = setup_with(dir.path(), "hardware", |t| {
        format!("{t}\n[sim.quad_cell]\noffset_n = 25.0\n")
    });
    let _emu = start_emulator(&s, &[]);
    let run = run_daemon_lockstep_with(&s, dir.path(), extra);
    let bytes = recording(&run.summary);
    let early: Vec<f64> = json_of(&bytes, "/quad/load")
        .iter()
        .filter(|q| (2_000..20_000).contains(&q["t_us"].as_u64().unwrap()))
        .map(|q| q["force_n"].as_f64().unwrap())
        .collect();
    assert!(early.len() > 10, "{} early samples", early.len());
    let ev = events(&bytes);
    (early.iter().sum::<f64>() / early.len() as f64, run, ev)
}

#[test]
fn a_tare_goes_to_the_daq_board_and_zeroes_the_quadriceps_channel() {
    // Before the drive is enabled, and again while it pulls (refused).
    let (tared, run, ev) = early_quad_reading(&["--tare-at", "0", "--tare-at", "5"]);
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    let got: Vec<(&str, &str)> = sum["resets"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["outcome"].as_str().unwrap(), r["cause"].as_str().unwrap_or("")))
        .collect();
    assert_eq!(got, [("accepted", ""), ("refused", "drive_enabled")], "{sum}");
    assert!(ev.iter().any(|(k, _)| k == "quad_tare"), "{ev:?}");
    assert!(ev.iter().any(|(k, _)| k == "quad_tare_refused"), "{ev:?}");
    assert!(!ev.iter().any(|(k, _)| k == "device_fault"), "{ev:?}");
    // The DAQ board took the 25 N zero error off: the same run without the
    // tare reads it.
    let (untared, _, _) = early_quad_reading(&[]);
    eprintln!("early quadriceps reading: {untared:.2} N untared, {tared:.2} N tared");
    assert!(((untared - tared) - 25.0).abs() < 3.0, "{untared} vs {tared}");
}
