//! The SocketCAN interface's bit rate: read by netlink (the `socketcan`
//! crate's `CanInterface`), set to `hardware.can.bitrate` when the daemon
//! may (`hardware.can.set_bitrate`, and it has CAP_NET_ADMIN): interface
//! down, bit timing, up; `ip link` is the fallback when netlink refuses.
//! When it cannot, the error names the interface and both bit rates. A
//! virtual interface (vcan) has no bit timing: a warning, and the daemon
//! goes on.

use super::super::HardwareError;
use crate::backend::bringup::{BringUpAction, BringUpStep};
use socketcan::CanInterface;

/// What to do about the interface's bit rate.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Plan {
    /// It is up at the configured rate.
    Keep,
    /// It has no bit timing (a virtual interface): nothing to set.
    Virtual,
    /// Set it (down, bit timing, up).
    Set,
    /// It must be set but the daemon may not: the reason.
    Refuse(String),
}

/// Decide from what the interface reports (`current` bit rate, `None`
/// for an interface without bit timing; `up`), the configured rate and
/// whether the daemon may change it.
pub fn plan(interface: &str, current: Option<u32>, up: bool, want: u32, allowed: bool) -> Plan {
    match current {
        None => Plan::Virtual,
        Some(c) if c == want && up => Plan::Keep,
        Some(_) if allowed => Plan::Set,
        Some(c) if c == want => Plan::Refuse(format!(
            "SocketCAN interface {interface} is down (bit rate {c} bit/s) and hardware.can.set_bitrate = false: bring it up (`ip link set {interface} up type can bitrate {want}`)"
        )),
        Some(c) => Plan::Refuse(format!(
            "SocketCAN interface {interface} is {} at {c} bit/s, not the configured {want} bit/s (hardware.can.bitrate), and hardware.can.set_bitrate = false: set it (`ip link set {interface} down; ip link set {interface} up type can bitrate {want}`) or change the config",
            if up { "up" } else { "down" }
        )),
    }
}

fn step(bitrate: u32, what: String) -> BringUpStep {
    BringUpStep {
        action: BringUpAction::CanBitrate,
        index: 0,
        sub: 0,
        value: bitrate as i64,
        what,
    }
}

fn set_by_netlink(i: &CanInterface, up: bool, want: u32) -> Result<(), String> {
    if up {
        i.bring_down().map_err(|e| format!("bring down: {e}"))?;
    }
    i.set_bitrate(want, None).map_err(|e| format!("set bit rate: {e}"))?;
    i.bring_up().map_err(|e| format!("bring up: {e}"))
}

fn set_by_ip_link(interface: &str, want: u32) -> Result<(), String> {
    let run = |args: &[&str]| -> Result<(), String> {
        let out = std::process::Command::new("ip")
            .args(args)
            .output()
            .map_err(|e| format!("`ip {}`: {e}", args.join(" ")))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "`ip {}`: {}",
                args.join(" "),
                String::from_utf8_lossy(&out.stderr).trim()
            ))
        }
    };
    let rate = want.to_string();
    run(&["link", "set", interface, "down"])?;
    run(&["link", "set", interface, "up", "type", "can", "bitrate", &rate])
}

/// Check the bit rate of `interface`, set it to `want` where `allowed`;
/// the bring-up step that says what was done.
pub fn ensure(interface: &str, want: u32, allowed: bool) -> Result<BringUpStep, HardwareError> {
    let i = CanInterface::open(interface).map_err(|e| {
        HardwareError::Can(format!(
            "SocketCAN interface {interface}: {e}: cannot check or set its bit rate ({want} bit/s)"
        ))
    })?;
    let d = i.details().map_err(|e| {
        HardwareError::Can(format!(
            "SocketCAN interface {interface}: reading its bit rate by netlink: {e} (configured {want} bit/s)"
        ))
    })?;
    let current = d.can.bit_timing.map(|t| t.bitrate).filter(|&b| b != 0);
    match plan(interface, current, d.is_up, want, allowed) {
        Plan::Keep => Ok(step(want, format!("CAN {interface}: up at {want} bit/s"))),
        Plan::Virtual => {
            tracing::warn!(
                interface,
                bitrate = want,
                "SocketCAN interface has no bit timing (virtual?): the configured bit rate is not applied"
            );
            Ok(step(
                0,
                format!("CAN {interface}: no bit timing (virtual interface); {want} bit/s not applied"),
            ))
        }
        Plan::Refuse(why) => Err(HardwareError::Can(why)),
        Plan::Set => {
            let was = current.map_or("unknown".to_string(), |c| format!("{c} bit/s"));
            let done = set_by_netlink(&i, d.is_up, want).or_else(|nl| {
                tracing::warn!(interface, error = %nl, "netlink refused; trying `ip link`");
                set_by_ip_link(interface, want).map_err(|ip| format!("netlink: {nl}; {ip}"))
            });
            match done {
                Ok(()) => {
                    tracing::info!(interface, from = %was, bitrate = want, "CAN bit rate set");
                    Ok(step(
                        want,
                        format!("CAN {interface}: bit rate set to {want} bit/s (was {was})"),
                    ))
                }
                Err(e) => Err(HardwareError::Can(format!(
                    "SocketCAN interface {interface} is {} at {was}; setting the configured {want} bit/s (hardware.can.bitrate) failed (needs CAP_NET_ADMIN): {e}",
                    if d.is_up { "up" } else { "down" }
                ))),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_name_the_interface_and_both_rates() {
        assert_eq!(plan("can0", Some(1_000_000), true, 1_000_000, false), Plan::Keep);
        assert_eq!(plan("can0", None, true, 1_000_000, true), Plan::Virtual);
        assert_eq!(plan("can0", Some(500_000), true, 1_000_000, true), Plan::Set);
        assert_eq!(plan("can0", Some(1_000_000), false, 1_000_000, true), Plan::Set);
        let Plan::Refuse(why) = plan("can1", Some(500_000), true, 1_000_000, false) else {
            panic!("must refuse")
        };
        assert!(
            why.contains("can1") && why.contains("500000") && why.contains("1000000") && why.contains("up"),
            "{why}"
        );
        let Plan::Refuse(why) = plan("can1", Some(1_000_000), false, 1_000_000, false) else {
            panic!("must refuse")
        };
        assert!(why.contains("can1") && why.contains("down"), "{why}");
    }

    #[test]
    fn a_missing_interface_is_a_clear_error() {
        let e = ensure("kneerig-no-such-can", 1_000_000, true).unwrap_err().to_string();
        assert!(e.contains("kneerig-no-such-can") && e.contains("1000000"), "{e}");
    }
}
