//! The simulated rig: drive train, strap chain, knee, VIVO program and
//! sensors composed into one machine that takes actuator commands and emits
//! the messages the real devices would, on rig (simulation) time.
//!
//! [`SimRig::advance_to`] runs fixed physics substeps up to the requested
//! time, so whoever calls it owns the clock: a lockstep controller advances
//! it one control period per tick, a paced one to the wall clock.

use crate::chain::ChainParams;
use crate::delay::DelayLine;
use crate::drive::{self, DriveInput, DriveState};
use crate::error::ParamError;
use crate::faults::{FaultInjector, FaultKind, FaultSpec};
use crate::knee::full::FullKnee;
use crate::knee::reduced::ReducedKnee;
use crate::knee::{KneeModel, KneeOutputs};
use crate::noise::{Gaussian, stream};
use crate::params::{KneeKind, RigParams};
use crate::sensors::{LoadCell, LoadCellParams, TrackedBody};
use crate::vivo::{VivoProgram, VivoRunner};
use firmware_protocol::{
    ActuatorCommand, DeviceFault, DriveFeedback, FaultSource, JointCoords, PfLoadSample, Pose, QuadLoadSample,
    RigidBody, TrackerFrame, VivoState, VivoStep, Wrench, statusword,
};
use nalgebra::Isometry3;

/// One message from a simulated device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SimMessage {
    /// Uniaxial quadriceps load cell sample.
    Quad(QuadLoadSample),
    /// Triaxial P-F cell sample.
    Pf(PfLoadSample),
    /// VIVO stepping command.
    Step(VivoStep),
    /// VIVO state (tibial load cell, stage kinematics).
    Vivo(VivoState),
    /// Tracker frame of one body.
    Tracker(TrackerFrame),
    /// Drive feedback at a SYNC.
    Drive(DriveFeedback),
}

/// Latest samples of every device, for callers that only want the newest.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimSamples {
    /// Latest quadriceps load sample.
    pub quad: QuadLoadSample,
    /// Latest P-F sample.
    pub pf: PfLoadSample,
    /// Latest VIVO step, if any yet.
    pub step: Option<VivoStep>,
    /// Latest VIVO state.
    pub vivo: VivoState,
    /// Latest tracker frame per body.
    pub tracker: [TrackerFrame; 3],
    /// Latest drive feedback.
    pub drive: DriveFeedback,
}

/// Model-only truths at the current time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimTruth {
    /// True quadriceps strap tension (N).
    pub quad_tension_n: f64,
    /// Strap chain stretch (mm; negative while slack).
    pub chain_stretch_mm: f64,
    /// Drive train state.
    pub drive: DriveState,
    /// The knee model's outputs.
    pub knee: KneeOutputs,
    /// T-F compressive load (N): the contact force along the tibia's −z,
    /// reported by the full knee only.
    pub tf_compression_n: Option<f64>,
}

/// The rig's knee: any model behind the trait, or the full knee kept as
/// itself so that its model-only details stay reachable.
enum RigKnee {
    Any(Box<dyn KneeModel>),
    Full(Box<FullKnee>),
}

impl RigKnee {
    fn full(&self) -> Option<&FullKnee> {
        match self {
            RigKnee::Any(_) => None,
            RigKnee::Full(k) => Some(k),
        }
    }
}

impl KneeModel for RigKnee {
    fn name(&self) -> &'static str {
        match self {
            RigKnee::Any(k) => k.name(),
            RigKnee::Full(k) => k.name(),
        }
    }

    fn step(&mut self, targets: &crate::knee::VivoTargets, quad_tension_n: f64, dt_s: f64) -> KneeOutputs {
        match self {
            RigKnee::Any(k) => k.step(targets, quad_tension_n, dt_s),
            RigKnee::Full(k) => k.step(targets, quad_tension_n, dt_s),
        }
    }

    fn outputs(&self) -> &KneeOutputs {
        match self {
            RigKnee::Any(k) => k.outputs(),
            RigKnee::Full(k) => k.outputs(),
        }
    }

    fn poses(&self) -> [Isometry3<f64>; 3] {
        match self {
            RigKnee::Any(k) => k.poses(),
            RigKnee::Full(k) => k.poses(),
        }
    }

    fn equilibrium_lost(&self) -> bool {
        match self {
            RigKnee::Any(k) => k.equilibrium_lost(),
            RigKnee::Full(k) => k.equilibrium_lost(),
        }
    }
}

/// A periodic sample clock on integer microseconds without drift.
#[derive(Debug, Clone, Copy)]
struct SampleClock {
    rate_hz: f64,
    k: u64,
    /// When sample `k` is due (µs), kept: `due` is asked every substep.
    next_us: u64,
}

impl SampleClock {
    fn new(rate_hz: f64) -> Self {
        SampleClock {
            rate_hz,
            k: 0,
            next_us: Self::at(rate_hz, 0),
        }
    }
    /// When sample `k` is due at `rate_hz` (µs).
    fn at(rate_hz: f64, k: u64) -> u64 {
        crate::exact::round(k as f64 * 1e6 / rate_hz) as u64
    }
    /// Whether a sample is due at or before `t_us`; advances if so.
    fn due(&mut self, t_us: u64) -> bool {
        if self.next_us <= t_us {
            self.k += 1;
            self.next_us = Self::at(self.rate_hz, self.k);
            true
        } else {
            false
        }
    }
}

/// The whole simulated rig.
pub struct SimRig {
    p: RigParams,
    t_us: u64,
    drive: DriveState,
    knee: RigKnee,
    vivo: VivoRunner,
    quad_cell: LoadCell,
    pf_cells: [LoadCell; 3],
    tibial_cells: [LoadCell; 6],
    tracker: [TrackedBody; 3],
    commands: DelayLine<(f32, f32)>,
    enables: DelayLine<bool>,
    velocity_cmd_mm_s: f64,
    torque_cmd_nm: f64,
    /// The drive runs a torque mode: it takes the commands' torque.
    torque_mode: bool,
    taut_path_mm: f64,
    path_mm: f64,
    path_rate_mm_s: f64,
    tension_n: f64,
    stretch_mm: f64,
    knee_due_us: u64,
    daq_clock: SampleClock,
    tracker_clock: SampleClock,
    vivo_clock: SampleClock,
    seq: u32,
    latest: SimSamples,
    faults: FaultInjector,
    /// An EMCY the drive raised, not yet collected.
    pending_fault: Option<DeviceFault>,
    /// The knee model reported a lost equilibrium at its last step.
    knee_lost: bool,
    /// The reading a stuck quadriceps cell repeats, once it has stuck.
    stuck_quad_n: Option<f32>,
    /// The quadriceps amplifier's zero set by the last tare (N).
    quad_tare_n: f32,
    /// Since when every link has been quiet (µs).
    link_down_since: Option<u64>,
    /// Whether the drive is in fault (power stage held off).
    drive_fault: bool,
}

/// How long a slipping strap clamp takes to slip by the fault's magnitude (µs).
pub const STRAP_SLIP_US: u64 = 100_000;

/// Error code of the simulated VIVO's [`DeviceFault`] when the knee model
/// lost its equilibrium ([`KneeModel::equilibrium_lost`]): CiA 301's
/// device-specific range (0xFF00–0xFFFF).
pub const KNEE_EQUILIBRIUM_LOST: u16 = 0xFF01;

/// How long the drive's heartbeat guarding waits without commands before it
/// disables itself (µs).
pub const DRIVE_GUARD_US: u64 = 20_000;

/// Strap tension of the full knee's first step at the start pose (N), which
/// seats the patella and fixes the taut strap path the chain's slack is
/// measured from.
pub const FULL_KNEE_SEAT_N: f64 = 20.0;

impl std::fmt::Debug for SimRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimRig")
            .field("t_us", &self.t_us)
            .field("knee", &self.knee.name())
            .finish_non_exhaustive()
    }
}

impl SimRig {
    /// A rig with the knee model its parameters select, at rest at the
    /// program's starting flexion, drive disabled.
    pub fn new(params: RigParams, program: VivoProgram, seed: u64) -> Result<Self, ParamError> {
        params.validate()?;
        program.validate()?;
        let flexion0 = program.flexion_deg(0.0);
        let knee = match params.knee_model {
            KneeKind::Reduced => RigKnee::Any(Box::new(ReducedKnee::new(params.reduced_knee, flexion0))),
            KneeKind::Full => RigKnee::Full(Box::new(
                FullKnee::new(params.full_knee.clone()).map_err(|e| ParamError::Model(e.to_string()))?,
            )),
        };
        Self::build(params, program, seed, knee)
    }

    /// A rig with the full knee on prebuilt geometry `geo` (shared between
    /// rigs: see `KneeGeometry::for_params`), whatever `params.knee_model`
    /// says.
    pub fn with_full_knee_geometry(
        params: RigParams,
        program: VivoProgram,
        seed: u64,
        geo: std::sync::Arc<crate::knee::full::KneeGeometry>,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        program.validate()?;
        let knee =
            FullKnee::with_geometry(params.full_knee.clone(), geo).map_err(|e| ParamError::Model(e.to_string()))?;
        Self::build(params, program, seed, RigKnee::Full(Box::new(knee)))
    }

    /// A rig around a given knee model.
    pub fn with_knee(
        params: RigParams,
        program: VivoProgram,
        seed: u64,
        knee: Box<dyn KneeModel>,
    ) -> Result<Self, ParamError> {
        Self::build(params, program, seed, RigKnee::Any(knee))
    }

    fn build(params: RigParams, program: VivoProgram, seed: u64, knee: RigKnee) -> Result<Self, ParamError> {
        params.validate()?;
        program.validate()?;
        let cell = |p: LoadCellParams, id: u64| LoadCell::new(p, Gaussian::new(seed, id));
        let pf = params.pf_cell;
        let tib = params.tibial_cell;
        let moment = LoadCellParams {
            noise_rms_n: tib.noise_rms_n * 0.1,
            resolution_n: tib.resolution_n * 0.1,
            full_scale_n: tib.full_scale_n * 0.1,
            offset_n: tib.offset_n * 0.1,
            ..tib
        };
        let tr = params.tracker;
        // One unloaded step at the program's start pose, so every model
        // reports its real geometry (path length, poses) before the first
        // tick. The full knee takes it under a nominal pull: with none its
        // patella is indeterminate and the first equilibrium solve cannot
        // converge.
        let mut knee = knee;
        let pull = if knee.full().is_some() { FULL_KNEE_SEAT_N } else { 0.0 };
        knee.step(&program.targets(0.0), pull, params.knee_dt_us as f64 * 1e-6);
        let path_mm = knee.outputs().quad_path_mm;
        let latency_slots = (params.command_latency_us / params.physics_dt_us.max(1)) as usize + 8;
        Ok(SimRig {
            t_us: 0,
            drive: DriveState::default(),
            vivo: VivoRunner::new(program),
            quad_cell: cell(params.quad_cell, stream::QUAD_CELL),
            pf_cells: [0, 1, 2].map(|i| cell(pf, stream::PF_CELL + i)),
            tibial_cells: [0, 1, 2, 3, 4, 5].map(|i| cell(if i < 3 { tib } else { moment }, stream::TIBIAL_CELL + i)),
            tracker: [0, 1, 2].map(|i| TrackedBody::new(tr, Gaussian::new(seed, stream::TRACKER + i))),
            commands: DelayLine::new(params.command_latency_us, latency_slots),
            enables: DelayLine::new(params.command_latency_us, 8),
            velocity_cmd_mm_s: 0.0,
            torque_cmd_nm: 0.0,
            torque_mode: false,
            taut_path_mm: path_mm + params.chain.initial_slack_mm,
            path_mm,
            path_rate_mm_s: 0.0,
            tension_n: 0.0,
            stretch_mm: -params.chain.initial_slack_mm,
            knee_due_us: 0,
            daq_clock: SampleClock::new(params.daq_rate_hz),
            tracker_clock: SampleClock::new(params.tracker.rate_hz),
            vivo_clock: SampleClock::new(params.vivo_state_rate_hz),
            seq: 0,
            latest: SimSamples::default(),
            faults: FaultInjector::new(&params.faults),
            pending_fault: None,
            knee_lost: false,
            stuck_quad_n: None,
            quad_tare_n: 0.0,
            link_down_since: None,
            drive_fault: false,
            knee,
            p: params,
        })
    }

    /// Rig time (µs).
    pub fn time_us(&self) -> u64 {
        self.t_us
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &RigParams {
        &self.p
    }

    /// The VIVO program it runs.
    pub fn program(&self) -> &VivoProgram {
        self.vivo.program()
    }

    /// Whether the VIVO has announced the end of its program.
    pub fn vivo_finished(&self) -> bool {
        self.vivo.finished()
    }

    /// Send an actuator command now; the drive acts on it after the command
    /// latency.
    pub fn command(&mut self, cmd: &ActuatorCommand) {
        self.commands.push(self.t_us, (cmd.velocity_mm_s, cmd.torque_nm));
    }

    /// Run the drive in a torque mode (`true`: the commands' `torque_nm`
    /// goes to the motor, the velocity loop bypassed) or a velocity mode
    /// (`false`, the default: `velocity_mm_s` into the velocity loop).
    pub fn set_torque_mode(&mut self, on: bool) {
        self.torque_mode = on;
    }

    /// Enable or disable the drive's power stage (after the command latency).
    pub fn set_enabled(&mut self, enabled: bool) {
        self.enables.push(self.t_us, enabled);
    }

    /// Stall the VIVO for `dt_us` (it stops stepping and moving).
    pub fn stall_vivo(&mut self, dt_us: u64) {
        self.vivo.stall(dt_us);
    }

    /// Inject a fault (see [`crate::faults`]); refused when the rig holds
    /// its maximum.
    pub fn inject(&mut self, spec: FaultSpec) -> Result<(), &'static str> {
        self.faults.push(spec)
    }

    /// Tare the quadriceps cell: its amplifier's zero is set so that the
    /// present noiseless reading (zero error and drift included) reads
    /// 0 N. With the strap unloaded that removes a zero offset; under load
    /// it hides the load, as on the rig.
    pub fn tare_quad(&mut self) {
        let t = self.t_us;
        let drift = self
            .faults
            .active(FaultKind::QuadDrift, t)
            .map_or(0.0, |s| s.magnitude() * t.saturating_sub(s.start_us()) as f64 * 1e-6);
        let zero = self.quad_cell.noiseless() + drift;
        if zero.is_finite() {
            self.quad_tare_n = zero as f32;
        }
    }

    /// The faults the rig holds.
    pub fn faults(&self) -> &[FaultSpec] {
        self.faults.specs()
    }

    /// The EMCY the drive raised since the last call, if any.
    pub fn take_device_fault(&mut self) -> Option<DeviceFault> {
        self.pending_fault.take()
    }

    /// Latest sample of each device.
    pub fn latest(&self) -> &SimSamples {
        &self.latest
    }

    /// Model-only truths.
    pub fn truth(&self) -> SimTruth {
        SimTruth {
            quad_tension_n: self.tension_n,
            chain_stretch_mm: self.stretch_mm,
            drive: self.drive,
            knee: *self.knee.outputs(),
            tf_compression_n: self.knee.full().map(|k| k.details().tf_compression_n),
        }
    }

    /// Run the physics up to `t_us`, handing every message the devices
    /// produce on the way to `out`, then the drive's feedback for this SYNC.
    pub fn advance_to(&mut self, t_us: u64, out: &mut dyn FnMut(SimMessage)) {
        let dt_us = self.p.physics_dt_us;
        while self.t_us + dt_us <= t_us {
            self.substep(dt_us, out);
        }
        let fault_bit = if self.drive_fault { statusword::FAULT } else { 0 };
        let fb = DriveFeedback {
            t_us: self.t_us,
            position_mm: self.drive.position_mm(&self.p.drive) as f32,
            velocity_mm_s: self.drive.velocity_mm_s(&self.p.drive) as f32,
            torque_nm: self.drive.torque_nm as f32,
            statusword: self.drive.statusword() | fault_bit,
        };
        self.latest.drive = fb;
        if self.link_down_since.is_none() {
            out(SimMessage::Drive(fb));
        }
    }

    /// One-shot and continuous effects of the injected faults at `now`,
    /// before the physics step.
    fn apply_faults(&mut self, now: u64, dt_us: u64) {
        while let Some(s) = self.faults.take_starting(now) {
            if s.kind == FaultKind::DriveFault {
                self.pending_fault = Some(DeviceFault {
                    t_us: now,
                    source: FaultSource::Drive,
                    code: 0x2310,
                    register: 0x03,
                });
            }
        }
        self.drive_fault = self.faults.active(FaultKind::DriveFault, now).is_some();
        if self.drive_fault {
            self.drive.enabled = false;
        }
        if self.faults.active(FaultKind::LinkLoss, now).is_some() {
            let since = *self.link_down_since.get_or_insert(now);
            if now.saturating_sub(since) >= DRIVE_GUARD_US {
                self.drive.enabled = false;
            }
        } else {
            self.link_down_since = None;
        }
        if self.faults.active(FaultKind::VivoStall, now).is_some() {
            self.vivo.stall(dt_us);
        }
    }

    fn substep(&mut self, dt_us: u64, out: &mut dyn FnMut(SimMessage)) {
        let dt = dt_us as f64 * 1e-6;
        let now = self.t_us;
        let link_down = self.link_down_since.is_some();
        if let Some(on) = self.enables.pop_due(now)
            && !link_down
        {
            self.drive.enabled = on;
        }
        if let Some((v, t)) = self.commands.pop_due(now)
            && !link_down
        {
            self.velocity_cmd_mm_s = v as f64;
            self.torque_cmd_nm = t as f64;
        }
        self.apply_faults(now, dt_us);
        if now >= self.knee_due_us {
            let kdt = self.p.knee_dt_us as f64 * 1e-6;
            let targets = self.vivo.program().targets(self.vivo.phase(now));
            let o = self.knee.step(&targets, self.tension_n, kdt);
            self.path_rate_mm_s = (o.quad_path_mm - self.path_mm) / kdt;
            self.path_mm = o.quad_path_mm;
            self.knee_due_us = now + self.p.knee_dt_us;
            let lost = self.knee.equilibrium_lost();
            if lost && !self.knee_lost {
                // The VIVO's own fault report stands in for "the specimen's
                // model failed": the supervisor disables on it.
                self.pending_fault = Some(DeviceFault {
                    t_us: now,
                    source: FaultSource::Vivo,
                    code: KNEE_EQUILIBRIUM_LOST,
                    register: 0x01,
                });
            }
            self.knee_lost = lost;
        }
        let chain: &ChainParams = &self.p.chain;
        let x = self.drive.position_mm(&self.p.drive);
        // A clamp slips by the fault's magnitude over STRAP_SLIP_US.
        let slip_mm = self.faults.active(FaultKind::StrapSlack, now).map_or(0.0, |s| {
            s.magnitude() * (now.saturating_sub(s.start_us()) as f64 / STRAP_SLIP_US as f64).min(1.0)
        });
        self.stretch_mm = x + self.path_mm - self.taut_path_mm - slip_mm;
        let rate = self.drive.velocity_mm_s(&self.p.drive) + self.path_rate_mm_s;
        self.tension_n = if self.faults.active(FaultKind::StrapBreak, now).is_some() {
            0.0
        } else {
            chain.tension_n(self.stretch_mm, rate)
        };
        drive::step(
            &self.p.drive,
            &mut self.drive,
            if self.torque_mode {
                DriveInput::Torque(self.torque_cmd_nm)
            } else {
                DriveInput::Velocity(self.velocity_cmd_mm_s)
            },
            self.tension_n,
            dt,
        );

        let (mut pf, tibial) = {
            let k = self.knee.outputs();
            (k.pf_force_n, k.tibial_load)
        };
        self.quad_cell.update(self.tension_n, dt);
        if let Some(s) = self.faults.active(FaultKind::PfOverload, now) {
            pf[1] += s.magnitude();
        }
        for (c, v) in self.pf_cells.iter_mut().zip(pf) {
            c.update(v, dt);
        }
        for (c, v) in self.tibial_cells.iter_mut().zip(tibial) {
            c.update(v, dt);
        }
        self.t_us += dt_us;
        let link_down = self.link_down_since.is_some();
        self.emit(&mut |m| {
            if !link_down {
                out(m)
            }
        });
    }

    fn emit(&mut self, out: &mut dyn FnMut(SimMessage)) {
        let t = self.t_us;
        let since = |s: &FaultSpec| t.saturating_sub(s.start_us()) as f64 * 1e-6;
        if let Some(step) = self.vivo.poll_step(t) {
            self.latest.step = Some(step);
            out(SimMessage::Step(step));
        }
        while self.daq_clock.due(t) {
            self.seq = self.seq.wrapping_add(1);
            let mut force_n = self.quad_cell.sample() as f32;
            if self.faults.active(FaultKind::QuadStuck, t).is_some() {
                force_n = *self.stuck_quad_n.get_or_insert(force_n);
            } else {
                self.stuck_quad_n = None;
            }
            if let Some(s) = self.faults.active(FaultKind::QuadSpike, t)
                && t.saturating_sub(s.start_us()) % 100_000 < 1000
            {
                force_n += s.magnitude() as f32;
            }
            if let Some(s) = self.faults.active(FaultKind::QuadDrift, t) {
                force_n += (s.magnitude() * since(s)) as f32;
            }
            force_n -= self.quad_tare_n;
            if self.faults.active(FaultKind::QuadNan, t).is_some() {
                force_n = f32::NAN;
            }
            let quad = QuadLoadSample {
                seq: self.seq,
                t_us: t,
                force_n,
            };
            let [ml, mut ap, si] = self.pf_cells.each_mut().map(|c| c.sample() as f32);
            if let Some(s) = self.faults.active(FaultKind::PfDrift, t) {
                ap += (s.magnitude() * since(s)) as f32;
            }
            let pf = PfLoadSample {
                seq: self.seq,
                t_us: t,
                ml_n: ml,
                ap_n: ap,
                si_n: si,
            };
            self.latest.quad = quad;
            self.latest.pf = pf;
            if self.faults.active(FaultKind::QuadDropout, t).is_none() {
                out(SimMessage::Quad(quad));
            }
            if self.faults.active(FaultKind::PfDropout, t).is_none() {
                out(SimMessage::Pf(pf));
            }
        }
        while self.vivo_clock.due(t) {
            let load = self.tibial_cells.each_mut().map(|c| c.sample() as f32);
            let mut k = self.knee.outputs().tf_kinematics.map(|v| v as f32);
            if let Some(s) = self.faults.active(FaultKind::FlexionDrift, t) {
                k[0] += (s.magnitude() * since(s)) as f32;
            }
            let state = VivoState {
                seq: self.vivo_clock.k as u32,
                t_us: t,
                tibial_load: Wrench::from(load),
                kinematics: JointCoords::from(k),
            };
            if self.faults.active(FaultKind::VivoStateStale, t).is_none() {
                self.latest.vivo = state;
                out(SimMessage::Vivo(state));
            }
        }
        while self.tracker_clock.due(t) {
            let frame = self.tracker_clock.k as u32;
            let poses = self.knee.poses();
            let occluded = self.faults.active(FaultKind::TrackerOcclusion, t).is_some();
            let dropout = self.faults.active(FaultKind::TrackerDropout, t).is_some();
            for body in RigidBody::ALL {
                let i = body.index();
                let (m, rms) = self.tracker[i].measure(&poses[i]);
                let hidden = occluded && body == RigidBody::Patella;
                let f = TrackerFrame {
                    frame,
                    t_us: t,
                    body,
                    visible: !hidden,
                    pose: if hidden { Pose::default() } else { pose_of(&m) },
                    rms_mm: if hidden { 0.0 } else { rms as f32 },
                };
                self.latest.tracker[i] = f;
                if !dropout {
                    out(SimMessage::Tracker(f));
                }
            }
        }
    }
}

fn pose_of(m: &Isometry3<f64>) -> Pose {
    let q = m.rotation.quaternion();
    let t = m.translation.vector;
    Pose {
        q_wxyz: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        t_mm: [t.x as f32, t.y as f32, t.z as f32],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> SimRig {
        SimRig::new(RigParams::default(), VivoProgram::hold(30.0, 0.1, 1), 42).unwrap()
    }

    #[test]
    fn emits_samples_at_their_rates() {
        let mut r = rig();
        let mut counts = [0usize; 6];
        for k in 1..=1000u64 {
            r.advance_to(k * 1000, &mut |m| {
                let i = match m {
                    SimMessage::Quad(_) => 0,
                    SimMessage::Pf(_) => 1,
                    SimMessage::Step(_) => 2,
                    SimMessage::Vivo(_) => 3,
                    SimMessage::Tracker(_) => 4,
                    SimMessage::Drive(_) => 5,
                };
                counts[i] += 1;
            });
        }
        // Samples at 0, 1, …, 1000 ms (DAQ), 0, 10, …, 1000 ms (VIVO state and
        // tracker, three bodies), drive feedback once per advance.
        assert_eq!(counts[0], 1001);
        assert_eq!(counts[1], 1001);
        assert_eq!(counts[3], 101);
        assert_eq!(counts[4], 303);
        assert_eq!(counts[5], 1000);
    }

    #[test]
    fn pulling_takes_up_slack_then_builds_force() {
        let mut r = rig();
        r.set_enabled(true);
        let mut t = 0;
        let mut first_force_at = None;
        for k in 1..=3000u64 {
            t = k * 1000;
            let cmd = ActuatorCommand {
                seq: k as u32,
                t_us: t,
                velocity_mm_s: 2.0,
                torque_nm: 0.0,
            };
            r.command(&cmd);
            r.advance_to(t, &mut |_| {});
            if first_force_at.is_none() && r.truth().quad_tension_n > 0.0 {
                first_force_at = Some(t);
            }
        }
        // 2 mm of slack at 2 mm/s plus the latency and the loop's rise.
        let at = first_force_at.expect("strap never went taut");
        assert!((900_000..1_300_000).contains(&at), "taut at {at} µs");
        let f = r.truth().quad_tension_n;
        let expected = 250.0 * 2.0 * (t - at) as f64 * 1e-6;
        assert!((f - expected).abs() < 0.1 * expected, "{f} vs {expected}");
    }

    #[test]
    fn same_seed_same_samples() {
        let run = || {
            let mut r = rig();
            r.set_enabled(true);
            let mut v = Vec::new();
            for k in 1..=500u64 {
                r.command(&ActuatorCommand {
                    seq: 0,
                    t_us: 0,
                    velocity_mm_s: 5.0,
                    torque_nm: 0.0,
                });
                r.advance_to(k * 1000, &mut |m| {
                    if let SimMessage::Quad(q) = m {
                        v.push(q.force_n.to_bits());
                    }
                });
            }
            v
        };
        assert_eq!(run(), run());
    }
}
