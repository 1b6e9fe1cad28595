//! [`FullKnee`]: rigid femur, tibia and patella fixture; elastic-foundation
//! contact over the meshes; wrapping straps; the VIVO's Grood–Suntay chain
//! with per-DoF load-control PI; solved as a quasi-static equilibrium of
//! the secondary DoFs every `solve_period_ms`, outputs extrapolated to
//! first order in between.

use super::contact::{self, ContactEval, Friction};
use super::foundation::Foundation;
use super::geometry::{GeometryError, KneeGeometry};
use super::grood_suntay as gs;
use super::params::FullKneeParams;
use super::straps::QuadPath;
use super::wrap_path::GrooveObstacle;
use crate::knee::{DofTarget, KneeModel, KneeOutputs, VivoTargets};
use nalgebra::{Isometry3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

pub(super) type Vec12 = SVector<f64, 12>;
pub(super) type Mat12 = SMatrix<f64, 12, 12>;
/// A solved state: time, tibial coordinates, patella rotation and origin.
pub(super) type Snapshot = (f64, [f64; 6], Rotation3<f64>, Vector3<f64>);
/// Strap results: wrench on the patella, wrench on the tibia, quadriceps
/// path, tendon tension, tendon length, strap energy.
pub(super) type StrapTerms = ([Vector3<f64>; 2], [Vector3<f64>; 2], QuadPath, f64, f64, f64);

/// Length scale turning moments into forces for the merit function (mm).
pub(super) const MOMENT_ARM: f64 = 20.0;
/// Row scale of displacement-controlled DoFs (N per mm, N·mm per rad).
pub(super) const FIXED_ROW: f64 = 1e4;
/// Margin of the active vertex sets (mm).
pub(super) const ACTIVE_MARGIN: f64 = 0.3;
/// Margin of the candidate vertex sets (mm).
pub(super) const CANDIDATE_MARGIN: f64 = 1.5;
/// Transition width of the strap tension law (mm).
pub(super) const STRAP_W: f64 = 0.002;
/// Flexion from which the initial solve is continued to the requested one
/// (degrees).
pub(super) const INIT_FLEXION_DEG: f64 = 30.0;
/// Quadriceps tension the initial state is found at before the tension is
/// continued down to the requested one (N): at the rig's smallest loads
/// (100 N) the first solve converges from the geometric guess with any
/// boundary conditions, at the seating tension alone it may not (I-E free).
pub(super) const INIT_TENSION_N: f64 = 100.0;
/// Smallest quadriceps tension the equilibrium is solved at (N): a slack
/// strap leaves the patella's position undetermined (no load holds it
/// anywhere out of contact, and Newton wanders or diverges), so below this
/// tension the patella is held in its seat — the loaded equilibrium's
/// limit, in the groove with the patellar tendon just taut — and forces are
/// those of this tension (the rig's loads start at 100 N or more).
pub(super) const SEAT_TENSION_N: f64 = 10.0;
/// Distance a vertex may move from where its local contact model was built
/// before the model is rebuilt (mm).
pub(super) const REBUILD_MM: f64 = 0.25;

/// The equilibrium is lost ([`KneeModel::equilibrium_lost`]) after this
/// many consecutive solves that fail with a patella residual above
/// [`LOST_RESIDUAL_N`] (or 5 % of the tension, whichever is larger), or
/// with non-finite outputs (3 solves: 30–60 ms of rig time). A dislocated
/// patella (Q-angle 20°) fails every solve with residuals up to 590 N;
/// transient failures stay single (1 in 1306 solves in deep flexion) and
/// small (≤ 2 N on the DM surfaces' chatter, one solve at 40 N).
pub(super) const LOST_AFTER_SOLVES: u32 = 3;
/// Residual floor of a failing solve for [`LOST_AFTER_SOLVES`] (N).
pub(super) const LOST_RESIDUAL_N: f64 = 20.0;

/// Model-only truths beyond [`KneeOutputs`], from the latest solve.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FullKneeDetails {
    /// Centres of pressure of the T-F contact, tibial frame, [medial, lateral] (mm).
    pub tf_cop_mm: [[f64; 3]; 2],
    /// Centre of pressure of the P-F contact, patella frame (mm).
    pub pf_cop_mm: [f64; 3],
    /// T-F contact force on the tibia, tibial frame (N).
    pub tf_force_n: [f64; 3],
    /// T-F compressive load: the contact force along the tibia's −z (N).
    pub tf_compression_n: f64,
    /// Quadriceps wrap angle (degrees).
    pub wrap_angle_deg: f64,
    /// Quadriceps tension of the solve (N).
    pub quad_tension_n: f64,
    /// Patellar tendon length (mm).
    pub patellar_tendon_length_mm: f64,
    /// Patellar tendon stretch beyond its rest length (mm).
    pub patellar_tendon_stretch_mm: f64,
    /// Patellar tendon axial stiffness (N/mm).
    pub patellar_tendon_stiffness_n_mm: f64,
    /// Residual net force on the patella (N).
    pub patella_residual_n: f64,
    /// Residual net moment on the patella (N·m).
    pub patella_residual_nm: f64,
    /// Largest residual of a tibial DoF: load-controlled ones against the
    /// VIVO load (N or N·m), displacement ones ≈ 0.
    pub tibia_residual: f64,
    /// Newton iterations of the latest solve.
    pub iterations: usize,
    /// Whether the latest solve met the tolerances.
    pub converged: bool,
    /// Number of solves so far.
    pub solves: u64,
    /// Vertices in contact (insert, button).
    pub contacts: [usize; 2],
    /// Elastic energy stored in the contacts and straps (J).
    pub elastic_energy_j: f64,
}

/// Everything one evaluation of the equilibrium produces.
#[derive(Debug, Clone, Copy)]
pub(super) struct Eval {
    pub(super) r: Vec12,
    pub(super) tf: ContactEval,
    pub(super) pf: ContactEval,
    pub(super) quad: QuadPath,
    pub(super) pt_tension: f64,
    pub(super) pt_len: f64,
    pub(super) tib_wrench: [Vector3<f64>; 2],
    pub(super) strap_energy: f64,
}

/// Number of scalar outputs extrapolated between solves.
const NY: usize = 32;

/// The full knee model.
#[derive(Debug, Clone)]
pub struct FullKnee {
    pub(super) p: FullKneeParams,
    pub(super) geo: Arc<KneeGeometry>,
    pub(super) law_tf: Foundation,
    pub(super) law_pf: Foundation,
    pub(super) fric: Friction,
    pub(super) quad_ref: Vector3<f64>,
    /// The quadriceps wrap obstacle: the geometry's cylinder, grown by the
    /// band's lift on the groove flanks (`wrap_band_flanks`), and the
    /// straight groove above it (`wrap_proximal_surface`).
    pub(super) wrap: GrooveObstacle,
    pub(super) quad_local: Vector3<f64>,
    pub(super) pt_local: Vector3<f64>,
    pub(super) tuberosity: Vector3<f64>,
    pub(super) k_pt: f64,
    pub(super) insert_low: Vector3<f64>,
    // state
    pub(super) q: [f64; 6],
    pub(super) pat_r: Rotation3<f64>,
    pub(super) pat_t: Vector3<f64>,
    pub(super) vivo_u: [f64; 6],
    pub(super) vivo_e: [f64; 6],
    pub(super) time: f64,
    pub(super) next_solve: f64,
    pub(super) initialised: bool,
    pub(super) last_solved: Option<Snapshot>,
    pub(super) before_last: Option<Snapshot>,
    /// The last solve that converged (the staged retry starts there).
    pub(super) last_converged: Option<Snapshot>,
    /// Consecutive solves that failed with a large residual
    /// ([`LOST_AFTER_SOLVES`]).
    pub(super) failing_solves: u32,
    pub(super) prev_tib: Option<(Rotation3<f64>, Vector3<f64>, f64)>,
    pub(super) prev_pat: Option<(Rotation3<f64>, Vector3<f64>, f64)>,
    pub(super) active_tf: Vec<u32>,
    pub(super) active_pf: Vec<u32>,
    pub(super) cand_tf: Vec<u32>,
    pub(super) cand_pf: Vec<u32>,
    pub(super) cand_pose: ([f64; 6], Vector3<f64>, Rotation3<f64>),
    pub(super) planes_tf: contact::LocalModels,
    pub(super) planes_pf: contact::LocalModels,
    /// Vertex → model slot maps of the insert and the button (all
    /// `u32::MAX` between updates).
    pub(super) scratch: [Vec<u32>; 2],
    pub(super) refresh_pose: ([f64; 6], Vector3<f64>, Rotation3<f64>),
    /// Motion bound accumulated over the picks since the last candidate scan (mm).
    pub(super) pick_odometer: f64,
    /// Per candidate (insert, button): odometer reading from which it must be
    /// checked again.
    pub(super) cand_next: [Vec<f64>; 2],
    pub(super) snaps: [(f64, [f64; NY]); 2],
    pub(super) jac: Mat12,
    pub(super) counters: std::cell::Cell<[u64; 4]>,
    pub(super) out: KneeOutputs,
    pub(super) details: FullKneeDetails,
}

pub(super) fn dof_target_value(t: &DofTarget, k: usize) -> f64 {
    let rot = k < 3;
    match *t {
        DofTarget::Displacement(v) => {
            if rot {
                v.to_radians()
            } else {
                v
            }
        }
        DofTarget::Load(v) => {
            if rot {
                v * 1000.0
            } else {
                v
            }
        }
    }
}

impl FullKnee {
    /// A knee with the parametric implant set of `params`.
    pub fn new(params: FullKneeParams) -> Result<Self, GeometryError> {
        let geo = Arc::new(KneeGeometry::parametric(&params)?);
        Self::with_geometry(params, geo)
    }

    /// A knee on prebuilt (e.g. shared or STL) geometry.
    pub fn with_geometry(params: FullKneeParams, geo: Arc<KneeGeometry>) -> Result<Self, GeometryError> {
        params.validate()?;
        let p = params;
        let k_found = p.foundation_modulus();
        let f = &p.implant.femur;
        let base = Vector3::new(f.groove_ml, f.groove_ap + p.quad_attach_height_mm, 0.0);
        let dir = p.quad_line_dir();
        let mut cylinder = geo.wrap;
        if p.wrap_band_flanks {
            cylinder.r += super::wrap_path::band_lift_mm(f, 0.5 * p.strap_width_mm);
        }
        let wrap = GrooveObstacle {
            cylinder,
            // without the straight part: a top edge at the arc's centre
            top_z: if p.wrap_proximal_surface {
                f.groove_top + f.anterior_extension
            } else {
                f64::NEG_INFINITY
            },
        };
        let insert_low = geo
            .insert
            .points
            .iter()
            .min_by(|a, b| a.z.total_cmp(&b.z))
            .copied()
            .unwrap_or_default();
        let mut k = FullKnee {
            law_tf: Foundation {
                modulus: k_found,
                thickness: p.insert_thickness_mm,
            },
            law_pf: Foundation {
                modulus: k_found,
                thickness: p.button_thickness_mm,
            },
            fric: Friction {
                mu: p.friction,
                eps: p.friction_slip_mm_s,
            },
            quad_ref: base + dir * p.quad_reference_mm,
            wrap,
            quad_local: Vector3::new(
                0.0,
                p.quad_hinge_height_mm() - p.patella_composite_mm,
                p.quad_attach_si_mm,
            ),
            pt_local: Vector3::new(0.0, p.pt_attach_height_mm - p.patella_composite_mm, -p.pt_attach_si_mm),
            tuberosity: Vector3::new(p.tuberosity_ml_mm, p.tuberosity_ap_mm, p.tuberosity_si_mm),
            k_pt: p.strap_stiffness(p.patellar_tendon_mm),
            insert_low,
            q: [0.0; 6],
            pat_r: Rotation3::identity(),
            pat_t: Vector3::zeros(),
            vivo_u: [0.0; 6],
            vivo_e: [0.0; 6],
            time: 0.0,
            next_solve: 0.0,
            initialised: false,
            last_solved: None,
            before_last: None,
            last_converged: None,
            failing_solves: 0,
            prev_tib: None,
            prev_pat: None,
            active_tf: Vec::new(),
            active_pf: Vec::new(),
            cand_tf: Vec::new(),
            cand_pf: Vec::new(),
            cand_pose: ([f64::NAN; 6], Vector3::zeros(), Rotation3::identity()),
            planes_tf: contact::LocalModels::default(),
            planes_pf: contact::LocalModels::default(),
            scratch: [Vec::new(), Vec::new()],
            refresh_pose: ([f64::NAN; 6], Vector3::zeros(), Rotation3::identity()),
            pick_odometer: 0.0,
            cand_next: [Vec::new(), Vec::new()],
            snaps: [(0.0, [0.0; NY]); 2],
            jac: Mat12::zeros(),
            counters: std::cell::Cell::new([0; 4]),
            out: KneeOutputs::default(),
            details: FullKneeDetails::default(),
            p,
            geo,
        };
        k.out = KneeOutputs::default();
        Ok(k)
    }

    /// The quadriceps line-of-action reference point (femur frame) at
    /// flexion `flex_rad`: fixed to the femur unless the line turns with
    /// flexion (`quad_line_flexion_ratio`), then turned anteriorly about
    /// the femoral M-L axis through the origin.
    pub(super) fn quad_reference(&self, flex_rad: f64) -> Vector3<f64> {
        let ratio = self.p.quad_line_flexion_ratio;
        if ratio == 0.0 {
            return self.quad_ref;
        }
        let (s, c) = (ratio * flex_rad).sin_cos();
        let a = self.quad_ref;
        Vector3::new(a.x, a.y * c + a.z * s, -a.y * s + a.z * c)
    }

    /// The parameters.
    pub fn params(&self) -> &FullKneeParams {
        &self.p
    }

    /// The shared geometry.
    pub fn geometry(&self) -> &Arc<KneeGeometry> {
        &self.geo
    }

    /// Model-only truths of the latest solve.
    pub fn details(&self) -> &FullKneeDetails {
        &self.details
    }

    /// Work counters: contact evaluations, vertex-evaluations, local
    /// models rebuilt, candidate vertices rescanned.
    pub fn counters(&self) -> [u64; 4] {
        self.counters.get()
    }

    /// Rig time so far (s).
    pub fn time_s(&self) -> f64 {
        self.time
    }

    /// Turn a converged evaluation into the flat output vector and details.
    fn outputs_of(&mut self, ev: &Eval, tension: f64) -> [f64; NY] {
        let (rt, ot) = gs::pose(&self.q);
        let rti = rt.inverse();
        let pri = self.pat_r.inverse();
        let mut y = [0.0; NY];
        y[0] = ev.quad.length;
        let fpf = pri * ev.pf.force;
        y[1..4].copy_from_slice(fpf.as_slice());
        // Stage wrench on the tibia = −(knee's wrench), tibial frame, N·m.
        let f = rti * -ev.tib_wrench[0];
        let m = rti * -ev.tib_wrench[1] / 1000.0;
        y[4..7].copy_from_slice(f.as_slice());
        y[7..10].copy_from_slice(m.as_slice());
        for k in 0..6 {
            y[10 + k] = if k < 3 { self.q[k].to_degrees() } else { self.q[k] };
        }
        let pk = gs::coordinates(&self.pat_r, &self.pat_t);
        for k in 0..6 {
            y[16 + k] = if k < 3 { pk[k].to_degrees() } else { pk[k] };
        }
        y[22] = ev.pt_tension;
        y[23] = ev.quad.wrap_force_per_n.norm() * tension.max(0.0);
        y[24] = ev.tf.side_force[0].norm();
        y[25] = ev.tf.side_force[1].norm();
        let lp = self.geo.lowest.lowest(rt.matrix(), &ot);
        y[26..29].copy_from_slice(&lp[0]);
        y[29..32].copy_from_slice(&lp[1]);
        // details
        let d = &mut self.details;
        for s in 0..2 {
            if ev.tf.side_normal[s] > 0.0 {
                let c = rti * (ev.tf.side_cop[s] - ot);
                d.tf_cop_mm[s] = [c.x, c.y, c.z];
            } else {
                d.tf_cop_mm[s] = [0.0; 3];
            }
        }
        if ev.pf.side_normal[0] + ev.pf.side_normal[1] > 0.0 {
            let c = pri * (ev.pf.side_cop[1] - self.pat_t);
            d.pf_cop_mm = [c.x, c.y, c.z];
        }
        let ftf = rti * ev.tf.force;
        d.tf_force_n = [ftf.x, ftf.y, ftf.z];
        d.tf_compression_n = -ftf.z;
        d.wrap_angle_deg = ev.quad.wrap_angle.to_degrees();
        d.quad_tension_n = tension;
        d.patellar_tendon_length_mm = ev.pt_len;
        d.patellar_tendon_stretch_mm = ev.pt_len - self.p.patellar_tendon_mm;
        d.patellar_tendon_stiffness_n_mm = self.k_pt;
        d.patella_residual_n = Vector3::new(ev.r[6], ev.r[7], ev.r[8]).norm();
        d.patella_residual_nm = Vector3::new(ev.r[9], ev.r[10], ev.r[11]).norm() / 1000.0;
        d.tibia_residual = (0..6)
            .map(|k| if k < 3 { ev.r[k].abs() / 1000.0 } else { ev.r[k].abs() })
            .fold(0.0, f64::max);
        d.contacts = [ev.tf.in_contact, ev.pf.in_contact];
        d.elastic_energy_j = (ev.tf.energy + ev.pf.energy + ev.strap_energy) / 1000.0;
        d.solves += 1;
        y
    }

    fn write_outputs(&mut self, y: &[f64; NY]) {
        let o = &mut self.out;
        o.quad_path_mm = y[0];
        o.pf_force_n.copy_from_slice(&y[1..4]);
        o.tibial_load.copy_from_slice(&y[4..10]);
        o.tf_kinematics.copy_from_slice(&y[10..16]);
        o.pf_kinematics.copy_from_slice(&y[16..22]);
        o.patellar_tendon_n = y[22];
        o.wrap_force_n = y[23];
        o.tf_contact_n = [y[24], y[25]];
        o.lowest_points_mm = [[y[26], y[27], y[28]], [y[29], y[30], y[31]]];
    }

    fn update_vivo(&mut self, targets: &VivoTargets, dt: f64) {
        for k in 0..6 {
            if let DofTarget::Load(_) = targets.dofs[k] {
                let target = dof_target_value(&targets.dofs[k], k);
                if !self.initialised {
                    self.vivo_u[k] = target;
                    self.vivo_e[k] = 0.0;
                    continue;
                }
                // The load cell reads the stage load at equilibrium.
                let e = target - self.vivo_u[k];
                self.vivo_u[k] += self.p.vivo_kp * (e - self.vivo_e[k]) + self.p.vivo_ki * e * dt;
                self.vivo_e[k] = e;
            } else {
                self.vivo_u[k] = 0.0;
                self.vivo_e[k] = 0.0;
            }
        }
    }

    /// Before a solve: the poses of the previous solve and the time since,
    /// for the implicit friction.
    fn set_previous(&mut self) {
        if let Some((t0, q0, pr0, pt0)) = self.last_solved {
            let dt = self.time - t0;
            if dt > 0.0 {
                let (r0, o0) = gs::pose(&q0);
                self.prev_tib = Some((r0, o0, dt));
                self.prev_pat = Some((pr0, pt0, dt));
                return;
            }
        }
        self.prev_tib = None;
        self.prev_pat = None;
    }

    /// Count consecutive failing solves for [`KneeModel::equilibrium_lost`].
    fn count_failing(&mut self, y: &[f64; NY]) {
        let d = &self.details;
        let limit = LOST_RESIDUAL_N.max(0.05 * d.quad_tension_n);
        let failed = !d.converged && d.patella_residual_n > limit;
        if failed || y.iter().any(|v| !v.is_finite()) {
            self.failing_solves = self.failing_solves.saturating_add(1);
        } else {
            self.failing_solves = 0;
        }
    }

    fn record_solved(&mut self) {
        self.before_last = self.last_solved;
        self.last_solved = Some((self.time, self.q, self.pat_r, self.pat_t));
        if self.details.converged {
            self.last_converged = self.last_solved;
        }
    }

    /// Linear predictor of the secondary DoFs from the last two solves
    /// (warm start for Newton).
    fn predict(&mut self) {
        if let (Some((t0, q0, r0, p0)), Some((t1, q1, r1, p1))) = (self.before_last, self.last_solved)
            && t1 > t0
        {
            let s = ((self.time - t1) / (t1 - t0)).min(1.0);
            for ((q, a), b) in self.q.iter_mut().zip(&q1).zip(&q0) {
                *q = a + (a - b) * s;
            }
            self.pat_t = p1 + (p1 - p0) * s;
            self.pat_r = Rotation3::new(gs::small_rotvec(&(r1 * r0.inverse())) * s) * r1;
        }
    }
}

impl KneeModel for FullKnee {
    fn name(&self) -> &'static str {
        "full"
    }

    fn step(&mut self, targets: &VivoTargets, quad_tension_n: f64, dt_s: f64) -> KneeOutputs {
        let dt = if dt_s.is_finite() && dt_s > 0.0 { dt_s } else { 0.0 };
        // Below the seating tension the patella stays in its seat (see
        // `SEAT_TENSION_N`): the equilibrium is solved at the seating
        // tension, so a slack or barely taut strap leaves the state (and the
        // strap path the rig sees) where the loaded knee has it.
        let tension = if quad_tension_n.is_finite() {
            quad_tension_n.max(SEAT_TENSION_N)
        } else {
            SEAT_TENSION_N
        };
        self.time += dt;
        self.update_vivo(targets, dt);
        let period = self.p.solve_period_ms * 1e-3;
        if !self.initialised {
            // Continuation from a flexion where the patella is engaged in
            // the groove down (or up) to the requested one: the extended
            // knee alone is near-degenerate (straps almost collinear).
            let ev2 = self.initial_solve(targets, tension);
            let y = self.outputs_of(&ev2, tension);
            self.snaps = [(self.time - period, y), (self.time, y)];
            self.write_outputs(&y);
            self.last_solved = Some((self.time, self.q, self.pat_r, self.pat_t));
            if self.details.converged {
                self.last_converged = self.last_solved;
            }
            self.next_solve = self.time + period;
            self.initialised = true;
            return self.out;
        }
        let retension =
            self.p.resolve_tension_n > 0.0 && (tension - self.details.quad_tension_n).abs() > self.p.resolve_tension_n;
        let scheduled = self.time >= self.next_solve - 1e-9 * period;
        if scheduled || retension {
            self.set_previous();
            if self.details.converged {
                self.predict();
            }
            let mut ev = self.solve(targets, tension, self.p.max_iterations);
            if !self.details.converged {
                // Retry once from fresh contact sets and local models: a
                // vertex entering contact outside the active band, or a
                // model built far from where the contact now sits, makes
                // the residual jump under Newton's feet.
                self.refresh_active(true);
                self.planes_tf = contact::LocalModels::default();
                self.planes_pf = contact::LocalModels::default();
                ev = self.solve(targets, tension, 4 * self.p.max_iterations);
            }
            if !self.details.converged
                && let Some((_, q, pr, pt)) = self.last_converged
            {
                // Start again from the last equilibrium, with the free
                // rotations held there first, then released.
                (self.q, self.pat_r, self.pat_t) = (q, pr, pt);
                self.refresh_active(true);
                ev = self.solve_staged(targets, tension, 4 * self.p.max_iterations);
            }
            self.record_solved();
            let y = self.outputs_of(&ev, tension);
            self.count_failing(&y);
            if retension && !scheduled {
                // A tension-triggered solve resets the level and keeps the
                // rate of the last interval, and the schedule restarts from
                // it: extrapolated from two solves closer than a period,
                // the jump the trigger caught would be carried on; held, the
                // outputs would miss the motion (at 25°/s the quadriceps
                // path moves 0.4 mm in a period).
                let (t0, y0) = self.snaps[0];
                let (t1, y1) = self.snaps[1];
                let mut base = y;
                for k in 0..NY {
                    base[k] -= y1[k] - y0[k];
                }
                self.snaps = [(self.time - (t1 - t0), base), (self.time, y)];
                self.next_solve = self.time + period;
            } else {
                self.snaps = [self.snaps[1], (self.time, y)];
            }
            self.write_outputs(&y);
            while self.next_solve <= self.time + 1e-9 * period {
                self.next_solve += period;
            }
        } else if self.p.hold_between_solves {
            let y = self.snaps[1].1;
            self.write_outputs(&y);
        } else {
            let (t0, y0) = self.snaps[0];
            let (t1, y1) = self.snaps[1];
            let s = if t1 > t0 { (self.time - t1) / (t1 - t0) } else { 0.0 };
            let mut y = [0.0; NY];
            for k in 0..NY {
                y[k] = y1[k] + (y1[k] - y0[k]) * s;
            }
            self.write_outputs(&y);
        }
        self.out
    }

    fn outputs(&self) -> &KneeOutputs {
        &self.out
    }

    fn poses(&self) -> [Isometry3<f64>; 3] {
        let pose_of = |k: &[f64; 6]| {
            let q = [
                k[0].to_radians(),
                k[1].to_radians(),
                k[2].to_radians(),
                k[3],
                k[4],
                k[5],
            ];
            let (r, t) = gs::pose(&q);
            Isometry3::from_parts(Translation3::from(t), UnitQuaternion::from_rotation_matrix(&r))
        };
        [
            Isometry3::identity(),
            pose_of(&self.out.tf_kinematics),
            pose_of(&self.out.pf_kinematics),
        ]
    }

    fn equilibrium_lost(&self) -> bool {
        self.failing_solves >= LOST_AFTER_SOLVES
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_of_action_turns_anteriorly_with_flexion_on_the_vivo_frame() {
        let fixed = FullKnee::new(FullKneeParams::default()).expect("knee");
        let a0 = fixed.quad_reference(0.0);
        assert_eq!(fixed.quad_reference(1.0), a0, "fixed to the femur by default");
        let turning = FullKnee::with_geometry(
            FullKneeParams {
                quad_line_flexion_ratio: 1.0,
                ..FullKneeParams::default()
            },
            fixed.geo.clone(),
        )
        .expect("knee");
        assert_eq!(turning.quad_reference(0.0), a0);
        let flex = 60f64.to_radians();
        let a = turning.quad_reference(flex);
        // same distance from the F-E axis, turned anteriorly by the flexion
        assert!((a.norm() - a0.norm()).abs() < 1e-9);
        let angle = |v: &Vector3<f64>| v.y.atan2(v.z);
        assert!((angle(&a) - angle(&a0) - flex).abs() < 1e-12);
        assert!(a.y > a0.y + 200.0, "{a:?}");
    }
}
