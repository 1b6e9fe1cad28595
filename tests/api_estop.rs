//! The e-stop under bursts (issue 14): 1,000 `POST /api/v1/estop` at 1 ms
//! intervals from 4 clients, in every state of the daemon (running,
//! starting, ending, faulted, already latched, between runs), in manual
//! and in profile mode: every answer is 200, the daemon is alive after each
//! burst with the latch set, an operator can clear it through the API, and
//! SIGINT still ends the daemon cleanly.

mod hardening_common;

use hardening_common::{Spawned, config_copy};
use std::time::Duration;

/// E-stops per burst, over `CLIENTS` clients.
const BURST: usize = 1000;
const CLIENTS: usize = 4;

/// Every status of a burst of e-stops from `CLIENTS` keep-alive clients,
/// each sending `BURST / CLIENTS` requests 1 ms apart (0 = no answer).
fn burst(d: &Spawned) -> Vec<u16> {
    let url = format!("{}/estop", d.base);
    let clients: Vec<_> = (0..CLIENTS)
        .map(|_| {
            let url = url.clone();
            std::thread::spawn(move || {
                let agent = ureq::AgentBuilder::new().timeout(Duration::from_secs(10)).build();
                (0..BURST / CLIENTS)
                    .map(|_| {
                        let code = match agent.post(&url).call() {
                            Ok(r) => r.status(),
                            Err(ureq::Error::Status(c, _)) => c,
                            Err(_) => 0,
                        };
                        std::thread::sleep(Duration::from_millis(1));
                        code
                    })
                    .collect::<Vec<u16>>()
            })
        })
        .collect();
    clients.into_iter().flat_map(|h| h.join().unwrap()).collect()
}

/// A burst in state `what`: all 200, the daemon alive, the latch set.
fn burst_in(d: &mut Spawned, what: &str) {
    let codes = burst(d);
    assert_eq!(codes.len(), BURST);
    let bad: Vec<&u16> = codes.iter().filter(|&&c| c != 200).collect();
    assert!(
        bad.is_empty(),
        "{what}: {} of {BURST} e-stops not 200: {bad:?}",
        bad.len()
    );
    assert!(d.alive(), "{what}: the daemon ended");
    let s = d.status();
    assert_eq!(s["supervisor"]["estop_latched"], true, "{what}: {s}");
    assert_eq!(s["state"], "estopped", "{what}: {s}");
}

/// Clear whatever the burst left latched, so the next run can start.
fn clear(d: &Spawned) {
    d.wait_no_run();
    let (code, body) = d.request("POST", "/faults/reset", None, true);
    assert_eq!(code, 200, "{body}");
    let (code, body) = d.request("POST", "/estop/reset", None, true);
    assert_eq!(code, 200, "{body}");
    assert_eq!(d.status()["supervisor"]["estop_latched"], false);
}

fn start_run(d: &Spawned, profile: &str) {
    let (code, body) = d.request("POST", "/runs", Some(&format!(r#"{{"profile": "{profile}"}}"#)), true);
    assert_eq!(code, 201, "{body}");
}

fn first_profile(d: &Spawned) -> String {
    let (_, cfg) = d.request("GET", "/config", None, false);
    cfg["profiles"][0].as_str().unwrap().to_string()
}

#[test]
fn estop_bursts_in_every_state_of_a_manual_daemon() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_copy("sim-manual.toml", "", dir.path());
    let mut d = Spawned::start(&cfg, &dir.path().join("data"), None);
    let profile = first_profile(&d);

    // Running (the run the daemon starts with).
    d.wait_for("the manual run", 30, |s| s["state"] == "manual");
    burst_in(&mut d, "running");
    let runs = d.request("GET", "/runs", None, false).1;
    d.wait_no_run();

    // Already latched, between runs.
    burst_in(&mut d, "latched, no run");
    clear(&d);
    assert!(
        runs["current"].is_null() || runs["current"]["state"] == "estopped",
        "{runs}"
    );

    // Between runs, not latched.
    burst_in(&mut d, "between runs");
    clear(&d);

    // Starting: the burst begins while the run is being prepared; the run
    // is refused (latched first) or e-stopped at its first tick.
    let base = d.base.clone();
    let starter = std::thread::spawn(move || {
        let r = ureq::post(&format!("{base}/runs"))
            .set("authorization", &format!("Bearer {}", hardening_common::TOKEN))
            .set("content-type", "application/json")
            .send_string(&format!(r#"{{"profile": "{profile}"}}"#));
        match r {
            Ok(r) => r.status(),
            Err(ureq::Error::Status(c, _)) => c,
            Err(_) => 0,
        }
    });
    std::thread::sleep(Duration::from_millis(2));
    burst_in(&mut d, "starting");
    let started = starter.join().unwrap();
    assert!(started == 201 || started == 409, "start during the burst: {started}");
    clear(&d);

    // Ending: a stop asked, the burst while the loop winds down.
    let profile = first_profile(&d);
    start_run(&d, &profile);
    d.wait_for("the manual run", 30, |s| s["state"] == "manual");
    let (code, body) = d.request("POST", "/runs/current/stop", None, true);
    assert_eq!(code, 200, "{body}");
    burst_in(&mut d, "ending");
    clear(&d);

    // Faulted: a drive fault, the run stays up faulted; the burst e-stops it.
    start_run(&d, &profile);
    d.wait_for("the manual run", 30, |s| s["state"] == "manual");
    let (code, body) = d.request("POST", "/faults/inject", Some(r#"{"kind": "drive_fault"}"#), true);
    assert_eq!(code, 200, "{body}");
    d.wait_for("the fault", 30, |s| s["supervisor"]["state"] == "faulted");
    burst_in(&mut d, "faulted");
    clear(&d);

    // The daemon goes on: a new run starts and runs.
    start_run(&d, &profile);
    d.wait_for("the manual run", 30, |s| s["state"] == "manual");
    let (status, log) = d.signal_and_wait("INT");
    assert!(status.success(), "{status}\n{}", log.join("\n"));
    assert!(!log.iter().any(|l| l.contains("panicked")), "{}", log.join("\n"));
}

#[test]
fn estop_bursts_in_profile_mode_and_sigint_still_ends_the_daemon() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_copy("sim-dkb.toml", "", dir.path());
    let mut d = Spawned::start(&cfg, &dir.path().join("data"), None);
    // Preload or running: the profile's run.
    d.wait_for("the profile run", 30, |s| s["daemon"]["active_run"] == true);
    burst_in(&mut d, "profile run");
    d.wait_no_run();
    burst_in(&mut d, "latched after a profile run");
    clear(&d);
    let profile = first_profile(&d);
    start_run(&d, &profile);
    d.wait_for("the profile run", 30, |s| s["daemon"]["active_run"] == true);
    let (status, log) = d.signal_and_wait("INT");
    assert!(status.success(), "{status}\n{}", log.join("\n"));
}
