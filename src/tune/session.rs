//! A guarded session on the rig for the tuning experiment: one tick at a
//! time through the [`RigBackend`] and a [`TickClock`], with the safety
//! rules applied on every tick. A device fault, a force outside the band
//! (once armed) or above the maximum ends the session with an error; the
//! caller then calls [`Session::abort`], which disables the actuator. A
//! pulling command is never sent while the force is at or above the
//! maximum. On the paced clock, a tick that finds the loop stalled for
//! [`MAX_MISSED`] periods or more aborts as well.

use super::TuneError;
use crate::backend::{RigBackend, RigEvent};
use crate::rt::clock::TickClock;
use firmware_protocol::ActuatorCommand;

/// The session.
pub struct Session<'a> {
    backend: &'a mut dyn RigBackend,
    clock: TickClock,
    /// Period (s).
    pub dt: f64,
    /// Rig time of the current tick (µs).
    pub t_us: u64,
    /// Latest quadriceps force (N).
    pub force_n: f64,
    /// What the session is doing, for error messages.
    pub phase: &'static str,
    band: Option<(f64, f64)>,
    max_force_n: f64,
    out_max_mm_s: f64,
    enabled: bool,
    seq: u32,
    /// Lowest and highest force seen while the band was armed (N).
    pub band_seen: Option<(f64, f64)>,
    /// Largest force seen (N).
    pub max_seen_n: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Periods missed (paced clock).
    pub missed: u64,
}

/// Periods a paced tick may miss in one go before the experiment aborts: a
/// stalled loop holds the last command (a relay's full amplitude) open.
pub const MAX_MISSED: u64 = 10;

impl<'a> Session<'a> {
    /// A session on `backend` ticking on `clock` every `period_us`; forces
    /// above `max_force_n` are never pulled towards; commands are limited to
    /// ±`out_max_mm_s`.
    pub fn new(
        backend: &'a mut dyn RigBackend,
        clock: TickClock,
        period_us: u32,
        max_force_n: f64,
        out_max_mm_s: f64,
    ) -> Self {
        Session {
            backend,
            clock,
            dt: period_us as f64 * 1e-6,
            t_us: 0,
            force_n: 0.0,
            phase: "start",
            band: None,
            max_force_n,
            out_max_mm_s,
            enabled: false,
            seq: 0,
            band_seen: None,
            max_seen_n: f64::NEG_INFINITY,
            ticks: 0,
            missed: 0,
        }
    }

    /// Rig time (s).
    pub fn t_s(&self) -> f64 {
        self.t_us as f64 * 1e-6
    }

    /// Arm (or disarm) the force band.
    pub fn set_band(&mut self, band: Option<(f64, f64)>) {
        self.band = band;
    }

    /// Enable the actuator.
    pub fn enable(&mut self) -> Result<(), TuneError> {
        self.backend.set_enabled(true)?;
        self.enabled = true;
        Ok(())
    }

    /// Wait for the next tick, take what the devices said, and check the
    /// safety rules; returns the force (N).
    pub fn sense(&mut self) -> Result<f64, TuneError> {
        let tick = self.clock.wait_next();
        self.t_us = tick.rig_time_us;
        self.ticks += 1;
        self.missed += tick.missed;
        if tick.missed >= MAX_MISSED {
            return Err(TuneError::Stalled {
                missed: tick.missed,
                t_s: self.t_s(),
                phase: self.phase,
            });
        }
        let mut fault = None;
        let mut force = None;
        self.backend.sync(self.t_us, &mut |ev| match ev {
            RigEvent::Quad(s) => force = Some(s.force_n as f64),
            RigEvent::Fault(f) => {
                fault.get_or_insert(f);
            }
            _ => {}
        })?;
        if let Some(f) = fault {
            return Err(TuneError::DeviceFault {
                device: f.source,
                code: f.code,
                t_s: self.t_s(),
                phase: self.phase,
            });
        }
        if let Some(f) = force {
            self.force_n = f;
        }
        let f = self.force_n;
        self.max_seen_n = self.max_seen_n.max(f);
        if let Some((lo, hi)) = self.band {
            let seen = self.band_seen.get_or_insert((f, f));
            seen.0 = seen.0.min(f);
            seen.1 = seen.1.max(f);
            if !(lo..=hi).contains(&f) {
                return Err(TuneError::ForceOutOfBand {
                    force_n: f,
                    lo,
                    hi,
                    t_s: self.t_s(),
                    phase: self.phase,
                });
            }
        }
        if f > self.max_force_n {
            return Err(TuneError::ForceAboveMax {
                force_n: f,
                max_n: self.max_force_n,
                t_s: self.t_s(),
                phase: self.phase,
            });
        }
        Ok(f)
    }

    /// Send the actuator velocity command (mm/s), limited to the output
    /// range and never pulling at or above the maximum force; returns what
    /// was sent.
    pub fn actuate(&mut self, velocity_mm_s: f64) -> Result<f64, TuneError> {
        let mut v = if velocity_mm_s.is_finite() {
            velocity_mm_s.clamp(-self.out_max_mm_s, self.out_max_mm_s)
        } else {
            0.0
        };
        if self.force_n >= self.max_force_n {
            v = v.min(0.0);
        }
        self.seq = self.seq.wrapping_add(1);
        self.backend.command(&ActuatorCommand {
            seq: self.seq,
            t_us: self.t_us,
            velocity_mm_s: v as f32,
            torque_nm: 0.0,
        })?;
        Ok(v)
    }

    /// Stop now: zero command and actuator disabled (errors ignored: this is
    /// the path out of an error).
    pub fn abort(&mut self) {
        self.seq = self.seq.wrapping_add(1);
        let _ = self.backend.command(&ActuatorCommand {
            seq: self.seq,
            t_us: self.t_us,
            velocity_mm_s: 0.0,
            torque_nm: 0.0,
        });
        let _ = self.backend.set_enabled(false);
        self.enabled = false;
    }

    /// Disable the actuator at the end of a successful session.
    pub fn finish(&mut self) -> Result<(), TuneError> {
        self.actuate(0.0)?;
        self.backend.set_enabled(false)?;
        self.enabled = false;
        Ok(())
    }

    /// Whether the actuator is enabled.
    pub fn enabled(&self) -> bool {
        self.enabled
    }
}
