//! Calibration search over the full knee's extensor-mechanism dimensions,
//! against RIG.md's neutral data (`docs/knee-model.md` §4).
//!
//! The parameters searched are the rig's unknown set-up dimensions, never
//! an output: the tuberosity slot (A-P, S-I), the quadriceps sagittal angle
//! and the two strap hinges on the patella fixture (height above the dome
//! apex, distance from the patella centre). Each candidate runs the study's
//! protocols on the model (isolated loading, one 4 s cycle per flexion; one
//! DKB cycle at a 4 ms tick), and the objective scores them against:
//!
//! * isolated 15° / 60° P-F A-P within 12 % of 127.2 / 963.5 N, other
//!   components below 105 N (RIG.md: below about 111 N);
//! * DKB 80° P-F resultant within 12 % of 550 N;
//! * lowest-point A-P motion over 0–80° (flexing): medial +5 mm, lateral +1 mm;
//! * optionally (`--wrap`, issue 21) the rig's neutral wrap: the wrap
//!   contact force above 5 % of the quadriceps load by 65° of the DKB and
//!   growing with flexion to 80° (walled at 5.5 %, with the onset's
//!   distance from 60° as the gradient while it does not wrap), and with
//!   `--onset-from=DEG` not touching the femur before DEG (the rig wrapped
//!   "beyond about 60°": a wall on the neutral onset);
//! * constraints: each hinge at least 1 mm clear of the button and below
//!   16 mm (3 mm behind the dome's sphere centre, the stability bound), the
//!   S-I component flipping sign with the direction of motion, and the baja
//!   and alta conditions running a DKB at the 1 ms tick (without `--wrap` baja
//!   must also wrap by 75°; with it nothing about baja or alta but that they
//!   run is scored, so their predictions stay unfitted).
//!
//! ```text
//! cargo run --release -p sim-backend --example calibrate -- eval [key=value ...]
//! cargo run --release -p sim-backend --example calibrate -- search [--wrap [--onset-from=DEG]] [--bp-heights | --tendon-heights] [--no-heights | --heights-4ms] [--iterations=N] [key=value ...]
//! ```
//!
//! The baja and alta runs take their tendons from the height rule of the
//! set (`FullKneeParams::patella_heights`, `protocols_height`):
//! `--bp-heights` puts them where RIG.md's Blackburne–Peel ratios put the
//! patella, `--tendon-heights` at RIG.md's 40 / 80 mm.
//!
//! Keys are the `FullKneeParams` field names; unset ones keep their
//! defaults, and `search` starts from them.

use sim_backend::knee::full::protocols::{
    DkbConfig, DkbSample, IsolatedConfig, Phase, deep_knee_bend, isolated_loading,
};
use sim_backend::knee::full::protocols_height::params_for;
use sim_backend::knee::full::{FullKneeParams, HeightRule, KneeGeometry, PatellaHeight};
use std::sync::Arc;

/// The searched parameters with their bounds (mm or degrees).
const KEYS: [(&str, f64, f64); 7] = [
    ("tuberosity_ap_mm", 30.0, 80.0),
    ("tuberosity_si_mm", -85.0, -35.0),
    ("quad_sagittal_deg", -25.0, 10.0),
    ("quad_attach_height_mm", 4.0, 17.0),
    ("pt_attach_height_mm", 2.0, 17.0),
    ("quad_attach_si_mm", 19.0, 32.0),
    ("pt_attach_si_mm", 19.0, 32.0),
];

/// What one candidate produced on the neutral tendon.
#[derive(Debug, Clone, Copy)]
struct Metrics {
    ap15: f64,
    ap60: f64,
    other: f64,
    res80: f64,
    wrap_onset: f64,
    /// Wrap force over the quadriceps load at 65°, flexing.
    wrap65: f64,
    /// Flexing degrees in 65–80° where the wrap force did not grow over
    /// the previous 5°.
    wrap_not_growing: usize,
    d_medial: f64,
    d_lateral: f64,
    tibia_ap: f64,
    si_flips: usize,
    si_misordered: usize,
}

fn at(s: &[DkbSample], phase: Phase, deg: f64) -> Option<&DkbSample> {
    s.iter().find(|x| x.phase == phase && (x.flexion_deg - deg).abs() < 0.5)
}

fn metrics(p: &FullKneeParams, geo: &Arc<KneeGeometry>, dt: f64, max_flexion_deg: f64) -> Option<Metrics> {
    let icfg = IsolatedConfig {
        cycles: 1,
        period_s: 4.0,
        dt_s: 0.004,
        ..IsolatedConfig::default()
    };
    let iso = isolated_loading(p, Some(geo.clone()), &icfg).ok()?;
    let other = iso
        .iter()
        .map(|r| r.pf_force_n[0].abs().max(r.pf_force_n[2].abs()))
        .fold(0.0, f64::max);
    let dcfg = DkbConfig {
        cycles: 1,
        dt_s: dt,
        max_flexion_deg,
        ..DkbConfig::default()
    };
    let s = deep_knee_bend(p, Some(geo.clone()), &dcfg).ok()?;
    let (a0, a80) = (at(&s, Phase::Flexing, 0.0)?, at(&s, Phase::Flexing, 80.0)?);
    let wrap_onset = s
        .iter()
        .find(|x| x.phase == Phase::Flexing && x.wrap_force_n > 1.0)
        .map_or(f64::INFINITY, |x| x.flexion_deg);
    let w65 = at(&s, Phase::Flexing, 65.0)?;
    let wrap65 = w65.wrap_force_n / w65.quad_force_n.max(1.0);
    let mut wrap_not_growing = 0;
    for d in [70.0, 75.0, 80.0] {
        let (a, b) = (at(&s, Phase::Flexing, d - 5.0)?, at(&s, Phase::Flexing, d)?);
        wrap_not_growing += usize::from(b.wrap_force_n <= a.wrap_force_n);
    }
    let (mut si_flips, mut si_misordered) = (0, 0);
    for d in 20..=75 {
        let a = at(&s, Phase::Flexing, d as f64)?.pf_force_n[2];
        let b = at(&s, Phase::Extending, d as f64)?.pf_force_n[2];
        si_flips += usize::from(a > 0.0 && b < 0.0);
        si_misordered += usize::from(a <= b);
    }
    let m = Metrics {
        ap15: iso[0].pf_force_n[1],
        ap60: iso[iso.len() - 1].pf_force_n[1],
        other,
        res80: a80.pf_resultant_n,
        wrap_onset,
        wrap65,
        wrap_not_growing,
        d_medial: a80.lowest_points_mm[0][1] - a0.lowest_points_mm[0][1],
        d_lateral: a80.lowest_points_mm[1][1] - a0.lowest_points_mm[1][1],
        tibia_ap: a80.tf_kinematics[4] - a0.tf_kinematics[4],
        si_flips,
        si_misordered,
    };
    let finite = [m.ap15, m.ap60, m.other, m.res80, m.d_medial, m.d_lateral]
        .iter()
        .all(|x| x.is_finite());
    (finite && m.ap15 > 5.0 && m.res80 > 50.0 && m.res80 < 1500.0 && m.other < 600.0).then_some(m)
}

/// Squared error inside the tolerance, a steep wall outside it.
fn banded(rel: f64, tol: f64) -> f64 {
    let x = rel.abs() / tol;
    0.2 * x * x + if x > 1.0 { 50.0 * (x - 1.0) * (x - 1.0) } else { 0.0 }
}

/// With `--onset-from=DEG` (and `--wrap`): the neutral strap must not
/// touch the femur (wrap > 1 N) before DEG of the DKB (RIG.md's rig wrapped
/// "beyond about 60°"); 0 = no such wall.
static ONSET_FROM_DEG: std::sync::OnceLock<f64> = std::sync::OnceLock::new();

fn objective(m: &Metrics, wrap: bool) -> f64 {
    let mut f = banded((m.ap15 - 127.2) / 127.2, 0.12)
        + banded((m.ap60 - 963.5) / 963.5, 0.12)
        + banded((m.res80 - 550.0) / 550.0, 0.12)
        + 50.0 * ((m.other - 105.0).max(0.0) / 20.0).powi(2)
        + ((m.d_medial - 5.0) / 1.5).powi(2)
        + ((m.d_lateral - 1.0) / 1.5).powi(2)
        + 100.0 * m.si_misordered as f64;
    if m.si_flips == 0 {
        f += 5.0;
    }
    if wrap {
        // wall at 5.5 % of the quadriceps load by 65° (5 % with a margin
        // for the 1 ms tick and the daemon's loop), the onset's distance
        // beyond 60° as the gradient while the strap does not wrap by then
        f += 50.0 * ((0.055 - m.wrap65).max(0.0) / 0.02).powi(2)
            + ((m.wrap_onset.min(85.0) - 60.0).max(0.0) / 5.0).powi(2)
            + 5.0 * m.wrap_not_growing as f64;
        let from = ONSET_FROM_DEG.get().copied().unwrap_or(0.0);
        f += 10.0 * ((from - m.wrap_onset).max(0.0) / 5.0).powi(2);
    }
    f
}

/// Hinge placement: clear of the button (base radius 16.4 mm, 9.4 mm high)
/// and 3 mm behind the dome's sphere centre.
fn placement_penalty(p: &FullKneeParams) -> f64 {
    let clear = |si: f64, h: f64| (17.4 - si).max(0.0).min((10.4 - h).max(0.0));
    let stable = |h: f64| (h - 16.0).max(0.0);
    50.0 * (clear(p.quad_attach_si_mm, p.quad_attach_height_mm).powi(2)
        + clear(p.pt_attach_si_mm, p.pt_attach_height_mm).powi(2)
        + stable(p.quad_attach_height_mm).powi(2)
        + stable(p.pt_attach_height_mm).powi(2))
}

/// Baja and alta must run a DKB at the 1 ms tick; baja wraps by 75°.
/// With `wrap` (the neutral wrap scored) baja is not asked to wrap. `dt`:
/// the tick of those runs (the constraint is the 1 ms tick; `--heights-4ms`
/// scores them at 4 ms during a search, four times cheaper, and the best set
/// at 1 ms).
fn heights_penalty(p: &FullKneeParams, geo: &Arc<KneeGeometry>, wrap: bool) -> f64 {
    heights_penalty_at(p, geo, wrap, 0.001)
}

fn heights_penalty_at(p: &FullKneeParams, geo: &Arc<KneeGeometry>, wrap: bool, dt: f64) -> f64 {
    let mut f = 0.0;
    let baja_by = if wrap { f64::INFINITY } else { 75.0 };
    for (height, wrap_by) in [(PatellaHeight::Baja, baja_by), (PatellaHeight::Alta, f64::INFINITY)] {
        let Ok(q) = params_for(p, Some(geo.clone()), height) else {
            f += 100.0;
            continue;
        };
        match metrics(&q, geo, dt, 80.0) {
            Some(h) if h.wrap_onset > wrap_by => f += ((h.wrap_onset.min(100.0) - wrap_by) / 5.0).powi(2),
            Some(_) => {}
            None => f += 100.0,
        }
    }
    f
}

struct Search {
    base: FullKneeParams,
    geo: Arc<KneeGeometry>,
    wrap: bool,
    /// Score the baja and alta runs in every evaluation (`--no-heights`:
    /// only once, on the best set, six times faster).
    heights: bool,
    /// The tick of the baja and alta runs during the search.
    heights_dt: f64,
    evaluations: usize,
}

impl Search {
    fn params(&self, x: &[f64; 7]) -> FullKneeParams {
        let mut p = self.base.clone();
        for ((k, _, _), v) in KEYS.iter().zip(x) {
            *p.extensor_mut(k).expect("searched key") = *v;
        }
        p
    }

    fn cost(&mut self, x: &[f64; 7]) -> (f64, Option<Metrics>) {
        self.evaluations += 1;
        let p = self.params(x);
        match metrics(&p, &self.geo, 0.004, 80.0) {
            Some(m) => {
                let mut f = objective(&m, self.wrap) + placement_penalty(&p);
                if self.heights {
                    f += heights_penalty_at(&p, &self.geo, self.wrap, self.heights_dt);
                }
                (f, Some(m))
            }
            None => (1e9, None),
        }
    }

    fn clamp(x: &mut [f64; 7]) {
        for (v, (_, lo, hi)) in x.iter_mut().zip(KEYS) {
            *v = v.clamp(lo, hi);
        }
    }

    /// Nelder–Mead (reflection 1, expansion 2, contraction ½, shrink ½).
    fn nelder_mead(&mut self, x0: [f64; 7], iterations: usize) -> ([f64; 7], f64, Option<Metrics>) {
        let mut simplex = vec![{
            let (f, m) = self.cost(&x0);
            (x0, f, m)
        }];
        for i in 0..7 {
            let mut x = x0;
            x[i] += 0.08 * (KEYS[i].2 - KEYS[i].1);
            Self::clamp(&mut x);
            let (f, m) = self.cost(&x);
            simplex.push((x, f, m));
        }
        for it in 0..iterations {
            simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
            if it % 10 == 0 {
                eprintln!(
                    "iteration {it:>3}/{iterations}, {} evaluations: best {:.3} at {:?}",
                    self.evaluations,
                    simplex[0].1,
                    simplex[0].0.map(|v| (v * 100.0).round() / 100.0)
                );
            }
            let mut c = [0.0; 7];
            for s in &simplex[..7] {
                for (ci, si) in c.iter_mut().zip(&s.0) {
                    *ci += si / 7.0;
                }
            }
            let worst = simplex[7].0;
            let along = |t: f64| {
                let mut x = [0.0; 7];
                for i in 0..7 {
                    x[i] = c[i] + t * (worst[i] - c[i]);
                }
                Self::clamp(&mut x);
                x
            };
            let xr = along(-1.0);
            let (fr, mr) = self.cost(&xr);
            if fr < simplex[0].1 {
                let xe = along(-2.0);
                let (fe, me) = self.cost(&xe);
                simplex[7] = if fe < fr { (xe, fe, me) } else { (xr, fr, mr) };
            } else if fr < simplex[6].1 {
                simplex[7] = (xr, fr, mr);
            } else {
                let xc = along(0.5);
                let (fc, mc) = self.cost(&xc);
                if fc < simplex[7].1 {
                    simplex[7] = (xc, fc, mc);
                } else {
                    let best = simplex[0].0;
                    for s in simplex.iter_mut().skip(1) {
                        for (v, b) in s.0.iter_mut().zip(&best) {
                            *v = b + 0.5 * (*v - b);
                        }
                        (s.1, s.2) = self.cost(&s.0);
                    }
                }
            }
        }
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        simplex.swap_remove(0)
    }
}

fn print(label: &str, p: &FullKneeParams, m: Option<Metrics>, wrap: bool) {
    println!("{label}:");
    let mut q = p.clone();
    for (k, _, _) in KEYS {
        println!("  {k} = {}", *q.extensor_mut(k).expect("key"));
    }
    match m {
        Some(m) => {
            println!(
                "  isolated A-P 15° {:.1} N, 60° {:.1} N, other components ≤ {:.1} N; DKB 80° resultant {:.1} N",
                m.ap15, m.ap60, m.other, m.res80
            );
            println!(
                "  lowest points 0–80°: medial {:+.2} mm, lateral {:+.2} mm (tibia A-P {:+.2} mm); wrap onset {}°; S-I flips at {} angles",
                m.d_medial, m.d_lateral, m.tibia_ap, m.wrap_onset, m.si_flips
            );
            println!(
                "  wrap at 65° {:.1} % of the quadriceps load, not growing at {} of 70/75/80°",
                100.0 * m.wrap65,
                m.wrap_not_growing
            );
            println!("  objective {:.3}", objective(&m, wrap) + placement_penalty(p));
        }
        None => println!("  the neutral protocols did not run to a finite result"),
    }
}

fn main() {
    let mut args = std::env::args().skip(1);
    let mode = args.next().unwrap_or_else(|| "eval".into());
    let mut base = FullKneeParams::default();
    let (mut wrap, mut heights, mut heights_dt, mut iterations) = (false, true, 0.001, 120);
    for a in args {
        if let Some(n) = a.strip_prefix("--iterations=") {
            iterations = n.parse().unwrap_or_else(|_| {
                eprintln!("--iterations: `{n}` is not a count");
                std::process::exit(2)
            });
            continue;
        }
        if a == "--wrap" {
            wrap = true;
            continue;
        }
        if a == "--heights-4ms" {
            heights_dt = 0.004;
            continue;
        }
        if let Some(n) = a.strip_prefix("--onset-from=") {
            let deg = n.parse().unwrap_or_else(|_| {
                eprintln!("--onset-from: `{n}` is not an angle");
                std::process::exit(2)
            });
            let _ = ONSET_FROM_DEG.set(deg);
            continue;
        }
        if a == "--bp-heights" {
            base.patella_heights = HeightRule::BlackburnePeel;
            continue;
        }
        if a == "--tendon-heights" {
            base.patella_heights = HeightRule::TendonLengths;
            continue;
        }
        if a == "--no-heights" {
            heights = false;
            continue;
        }
        let Some((k, v)) = a.split_once('=') else {
            eprintln!("expected key=value, got `{a}`");
            std::process::exit(2);
        };
        let Ok(v) = v.parse::<f64>() else {
            eprintln!("`{k}`: `{v}` is not a number");
            std::process::exit(2);
        };
        match base.extensor_mut(k) {
            Some(f) => *f = v,
            None => {
                eprintln!(
                    "unknown key `{k}` (keys: {:?} and patellar_tendon_mm)",
                    KEYS.map(|k| k.0)
                );
                std::process::exit(2);
            }
        }
    }
    eprintln!("building the parametric geometry …");
    let geo = Arc::new(KneeGeometry::parametric(&base).expect("parametric geometry"));
    match mode.as_str() {
        "eval" => {
            let m = metrics(&base, &geo, 0.004, 80.0);
            print("candidate", &base, m, wrap);
            println!("  baja/alta penalty {:.3}", heights_penalty(&base, &geo, wrap));
            for height in [PatellaHeight::Baja, PatellaHeight::Alta] {
                let q = match params_for(&base, Some(geo.clone()), height) {
                    Ok(q) => q,
                    Err(e) => {
                        println!("  {height:?}: {e}");
                        continue;
                    }
                };
                let tendon = q.patellar_tendon_mm;
                match metrics(&q, &geo, 0.001, 80.0) {
                    Some(h) => println!("  {height:?}, {tendon:.2} mm tendon: {h:?}"),
                    None => println!("  {height:?}, {tendon:.2} mm tendon: no finite, physical run at the 1 ms tick"),
                }
            }
        }
        "search" => {
            let mut s = Search {
                base: base.clone(),
                geo,
                wrap,
                heights,
                heights_dt,
                evaluations: 0,
            };
            let mut x0 = [0.0; 7];
            for (v, (k, _, _)) in x0.iter_mut().zip(KEYS) {
                *v = *base.extensor_mut(k).expect("key");
            }
            let (x, mut f, m) = s.nelder_mead(x0, iterations);
            let best = s.params(&x);
            if !heights || heights_dt != 0.001 {
                f = objective(&m.expect("a finite best"), wrap)
                    + placement_penalty(&best)
                    + heights_penalty(&best, &s.geo, wrap);
            }
            print("best", &best, m, wrap);
            println!(
                "  objective with the baja/alta runs {f:.3} ({} evaluations)",
                s.evaluations
            );
        }
        other => {
            eprintln!("unknown mode `{other}` (eval or search)");
            std::process::exit(2);
        }
    }
}
