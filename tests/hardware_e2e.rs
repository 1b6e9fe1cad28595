//! End to end without the rig: the rig emulator (real ptys, a loopback TCP
//! cannelloni link) and the daemon with the hardware backend, as two real
//! processes, running the one-cycle DKB closed loop on the paced clock.
//! Each scenario's reaction is judged from the summary, the status and the
//! recording. No assertion is on a wall-clock duration.

#[path = "hardware_common/mod.rs"]
mod hardware_common;

use hardware_common::*;

#[test]
fn dkb_closed_loop_through_the_emulator_tracks_like_the_simulated_backend() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup(dir.path(), "hardware");
    let _emu = start_emulator(&s, &[]);
    let run = run_daemon(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    assert!(sum["error"].is_null(), "{sum}");
    assert_eq!(sum["backend"], "hardware");
    let link = &sum["link"];
    // Every message accounted for.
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
    let syncs = can["syncs"].as_u64().unwrap();
    assert_eq!(can["tpdo1"], can["tpdo2"], "{can}");
    // Every SYNC answered.
    assert_eq!(can["tpdo1"].as_u64().unwrap(), syncs, "{can}");
    assert_eq!(sum["vivo_missing_steps"], 0, "{sum}");
    assert_eq!(sum["recording_dropped"], 0, "{sum}");

    let bytes = recording(sum);
    // The bring-up transcript travels with the recording.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary section");
    let meta = mcap::read::metadata(&bytes, &summary.metadata_indexes[0]).unwrap();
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
    // The DAQ's sample counter is contiguous in the recording.
    let seqs: Vec<u64> = json_of(&bytes, "/quad/load")
        .iter()
        .map(|q| q["seq"].as_u64().unwrap())
        .collect();
    assert!(seqs.len() > 10_000, "{} quad samples", seqs.len());
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "gap in the recorded quad samples"
    );
    let steps = json_of(&bytes, "/vivo/step");
    assert_eq!(steps.len(), 1000 + 1, "one cycle of 1000 steps and the end");
    let (rmse_hw, n) = tracking(&bytes);
    assert!(n > 9000, "{n} running ticks");

    // The same profile on the simulated backend (lockstep).
    let sim_dir = tempfile::tempdir().unwrap();
    let sim = setup(sim_dir.path(), "sim");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_kneerig"))
        .args(["run", "--clock", "lockstep", "--json", "--config"])
        .arg(&sim.config)
        .arg("--data-dir")
        .arg(sim_dir.path())
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let sim_sum: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let (rmse_sim, _) = tracking(&recording(&sim_sum));
    eprintln!(
        "tracking RMSE: hardware backend via emulator {rmse_hw:.3} N, simulated backend {rmse_sim:.3} N; link {link}"
    );
    assert!(
        rmse_hw <= 2.0 * rmse_sim,
        "hardware {rmse_hw:.3} N vs sim {rmse_sim:.3} N"
    );
}

#[test]
fn drive_fault_mid_run_stops_the_run_with_the_actuator_disabled() {
    let dir = tempfile::tempdir().unwrap();
    let s = setup(dir.path(), "hardware");
    let _emu = start_emulator(&s, &["--drive-fault-at", "7.0"]);
    let run = run_daemon(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "error", "{sum}\n--- daemon log ---\n{}", run.log);
    let err = sum["error"].as_str().unwrap();
    assert!(err.contains("EMCY 0x2310"), "{err}");
    assert_eq!(sum["link"]["can"]["last_emcy_code"], 0x2310);
    assert!(
        run.statuses
            .iter()
            .any(|s| s["link"]["can"]["last_emcy_code"] == 0x2310 && s["state"] == "error"),
        "status shows it"
    );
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
    let run = run_daemon(&s, dir.path());
    let sum = &run.summary;
    assert_eq!(sum["state"], "done", "{sum}\n--- daemon log ---\n{}", run.log);
    let daq = &sum["link"]["daq"];
    assert_eq!(daq["crc_errors"], 5, "{daq}");
    // Each corrupted frame is a lost frame: five gaps of one.
    assert_eq!(daq["seq_gaps"], 5, "{daq}");
    assert_eq!(daq["lost_frames"], 5, "{daq}");
    assert_eq!(
        run.statuses.last().unwrap()["link"]["daq"]["crc_errors"],
        5,
        "status shows them"
    );
    let bytes = recording(sum);
    let ev = events(&bytes);
    assert!(ev.contains(&("device_fault".into(), 0x0101 as f64)), "{ev:?}");
    assert!(run.log.contains("DeviceFault"), "logged");
}
