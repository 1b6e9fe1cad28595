//! Idle, trickling and half-sent connections (issue 14): 200 of them held
//! open, the e-stop and the status still answer (within 1 s and 2 s), and
//! the idle ones are closed after the configured timeout. Also with the
//! open-file limit at 128 (soft and hard), where the connection bound is
//! lowered to fit and the longest-idle connections make room.

mod hardening_common;

use hardening_common::{Spawned, config_copy};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// Connections held open by the test.
const HELD: usize = 200;

/// Open `HELD` connections: a third send nothing, a third half a request
/// head, a third a head and part of the body it announces.
fn hold(addr: &str) -> Vec<TcpStream> {
    (0..HELD)
        .map(|i| {
            let mut s = TcpStream::connect(addr).unwrap();
            match i % 3 {
                0 => {}
                1 => s
                    .write_all(b"GET /api/v1/status HTTP/1.1\r\nHost: x\r\nX-Slow: ")
                    .unwrap(),
                _ => s
                    .write_all(
                        b"PUT /api/v1/setpoint HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n\
                          Content-Length: 100\r\n\r\n{\"quad_",
                    )
                    .unwrap(),
            }
            s
        })
        .collect()
}

/// A request on a fresh connection with a client timeout; its status.
fn timed(method: &str, url: &str, timeout: Duration) -> Result<u16, String> {
    let agent = ureq::AgentBuilder::new().timeout(timeout).build();
    match agent.request(method, url).call() {
        Ok(r) => Ok(r.status()),
        Err(ureq::Error::Status(c, _)) => Ok(c),
        Err(e) => Err(e.to_string()),
    }
}

/// Wait until every held connection is closed by the server (EOF or reset
/// after whatever answer it got), at most `within`; the number still open.
fn open_after(mut held: Vec<TcpStream>, within: Duration) -> usize {
    let deadline = Instant::now() + within;
    for s in &held {
        s.set_read_timeout(Some(Duration::from_millis(200))).unwrap();
    }
    let mut open: Vec<bool> = vec![true; held.len()];
    while Instant::now() < deadline && open.iter().any(|&o| o) {
        for (s, o) in held.iter_mut().zip(open.iter_mut()).filter(|(_, o)| **o) {
            let mut buf = [0u8; 1024];
            match s.read(&mut buf) {
                Ok(0) => *o = false,
                Ok(_) => {}
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(_) => *o = false,
            }
            if Instant::now() >= deadline {
                break;
            }
        }
    }
    open.iter().filter(|&&o| o).count()
}

fn check(d: &mut Spawned, idle_close_within: Duration) {
    d.wait_for("the manual run", 30, |s| s["state"] == "manual");
    let held = hold(&d.addr);
    // Let the server accept them all.
    std::thread::sleep(Duration::from_millis(200));
    let estop = timed("POST", &format!("{}/estop", d.base), Duration::from_secs(1));
    assert_eq!(estop, Ok(200), "e-stop with {HELD} idle connections held");
    let status = timed("GET", &format!("{}/status", d.base), Duration::from_secs(2));
    assert_eq!(status, Ok(200), "status with {HELD} idle connections held");
    assert!(d.alive());
    let open = open_after(held, idle_close_within);
    assert_eq!(open, 0, "connections the server left open");
    assert_eq!(d.status()["supervisor"]["estop_latched"], true);
}

#[test]
fn idle_connections_are_closed_after_the_timeout_and_never_starve_the_estop() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_copy(
        "sim-manual.toml",
        "header_timeout_ms = 1500\nbody_timeout_ms = 1500",
        dir.path(),
    );
    let mut d = Spawned::start(&cfg, &dir.path().join("data"), None);
    // 200 fit the default bound (256): nothing is evicted, the timeouts close them.
    check(&mut d, Duration::from_secs(20));
    let (status, log) = d.signal_and_wait("INT");
    assert!(status.success(), "{status}\n{}", log.join("\n"));
}

#[test]
fn with_128_open_files_the_bound_shrinks_and_the_idle_make_room() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_copy(
        "sim-manual.toml",
        "header_timeout_ms = 1500\nbody_timeout_ms = 1500",
        dir.path(),
    );
    let mut d = Spawned::start(&cfg, &dir.path().join("data"), Some(128));
    check(&mut d, Duration::from_secs(20));
    let log = d.log.lock().unwrap().join("\n");
    assert!(log.contains("bound lowered"), "{log}");
    let (status, log) = d.signal_and_wait("INT");
    assert!(status.success(), "{status}\n{}", log.join("\n"));
}
