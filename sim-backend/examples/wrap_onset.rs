//! The wrap-onset study of issue 21 on the knee alone: the flexing half of
//! a DKB to 120° (500 N, 200 N, I-E locked, 0.015 Hz, 1 ms tick) for each
//! patella height, with the strap clearances of
//! `sim_backend::knee::full::wrap_onset` at every degree: where each
//! mechanism would make the strap touch the femur, the model's wrap force
//! against flexion with the calibrated set and its height rule against the
//! set before issue 21's fifth pass with RIG.md's tendon lengths (the
//! figures of `docs/wrap-onset/`), and how the onset moves with the
//! fixture's dimensions.
//!
//! `cargo run --release -p sim-backend --example wrap_onset [-- csv DIR]`
//!
//! `… -- heights [key=value …] [--no-neutral]` (the fifth pass) runs each
//! set (by default the previous calibration and the second pass's searches
//! A and B; or the one given) with the baja and alta tendons as RIG.md lists
//! them and as its Blackburne–Peel ratios give them: tendon, pole height,
//! onsets, wrap at 60/65/70/80°, |P-F| at 80° and the isolated 15° A-P per
//! height, and the neutral calibration figures of the tests.
//!
//! `… --example wrap_onset -- candidates` runs the third pass's candidates
//! instead (the hinge on the fixture's posterior face, the actuator's line
//! turning with flexion, both, the posterior face without the strap's half
//! thickness): per height the onset (wrap force > 0), the wrap force at
//! 60/65/70/80° over the quadriceps load, |P-F| over it at 80°, and the
//! neutral isolated A-P at 15° and 60° (one 4 s cycle to 1000 N), on the
//! set they were measured on (before the fifth pass).

use sim_backend::knee::full::wrap_onset::{MECHANISMS, WrapOnset};
use sim_backend::knee::full::{FullKnee, FullKneeParams, PatellaHeight};
use sim_backend::knee::{KneeModel, VivoTargets};

/// One degree of the flexing branch.
struct Row {
    flex: f64,
    wrap_n: f64,
    pf_n: f64,
    clear: [f64; 5],
    clear_woven: f64,
    hinge: [f64; 2],
}

fn run(p: FullKneeParams) -> Vec<Row> {
    run_on(FullKnee::new(p).expect("model"))
}

fn run_on(mut k: FullKnee) -> Vec<Row> {
    let solid = WrapOnset::solid_bending_n_mm2(&k);
    let w = WrapOnset::of(&k, solid);
    // a woven strap: its fibres slide, ≈ 1 % of the solid section's EI
    let woven = WrapOnset::of(&k, 0.01 * solid);
    let dt = 0.001;
    let half = 0.5 / 0.015;
    let steps = (half / dt) as usize;
    let mut rows = Vec::new();
    let mut next = 0.0;
    let mut path0 = None;
    for i in 0..=steps {
        let t = i as f64 * dt;
        let flex = 60.0 * (1.0 - (std::f64::consts::TAU * 0.015 * t).cos());
        let o = k.step(&VivoTargets::study(flex, 200.0, true), 500.0, dt);
        let p0 = *path0.get_or_insert(o.quad_path_mm);
        if flex + 1e-9 < next {
            continue;
        }
        let pose = k.poses()[2];
        let c = w.clearance(&pose, 500.0, o.quad_path_mm - p0);
        let h = w.hinge(&pose);
        rows.push(Row {
            flex: next,
            wrap_n: o.wrap_force_n,
            pf_n: o.pf_force_n.iter().map(|v| v * v).sum::<f64>().sqrt(),
            clear: c.values(),
            clear_woven: woven.clearance(&pose, 500.0, o.quad_path_mm - p0).bending_mm,
            hinge: [h.y, h.z],
        });
        next += 1.0;
    }
    rows
}

fn onset(rows: &[Row], f: impl Fn(&Row) -> f64) -> String {
    rows.iter()
        .find(|r| f(r) < 0.0)
        .map(|r| format!("{:.0}°", r.flex))
        .unwrap_or_else(|| "none".into())
}

fn at(rows: &[Row], deg: f64) -> &Row {
    rows.iter()
        .min_by(|a, b| (a.flex - deg).abs().total_cmp(&(b.flex - deg).abs()))
        .expect("rows")
}

/// The calibrated set (the defaults) with the tendon of `h` under its
/// height rule (`protocols_height`).
fn preset(h: PatellaHeight) -> FullKneeParams {
    sim_backend::knee::full::protocols_height::params_for(&FullKneeParams::default(), None, h)
        .expect("the calibrated set's patella height")
}

/// The calibrated set before issue 21's fifth pass (slot A-P 61 / S-I
/// −42.5 mm, sagittal angle −5°, hinges 14.5 mm / 20 mm and 9 mm / 27.5 mm,
/// a solve on a 10 N change of tension) with RIG.md's listed tendon lengths.
fn previous(h: PatellaHeight) -> FullKneeParams {
    FullKneeParams {
        patellar_tendon_mm: h.tendon_mm(),
        ..FullKneeParams::before_fifth_pass()
    }
}

/// The third pass's candidates (module doc), each on the three heights.
fn candidates() {
    use sim_backend::knee::full::KneeGeometry;
    use sim_backend::knee::full::protocols::{IsolatedConfig, isolated_loading};
    use std::sync::Arc;
    let geo = Arc::new(KneeGeometry::parametric(&FullKneeParams::default()).expect("geometry"));
    type Set = fn(&mut FullKneeParams);
    let sets: [(&str, Set); 8] = [
        ("today (hinge 14.5 mm above the apex, line fixed to the femur)", |_| {}),
        ("(a) hinge on the posterior face, strap centreline (7.9 mm)", |p| {
            p.quad_hinge_posterior_face = true
        }),
        ("(a') hinge on the posterior face itself (9.4 mm)", |p| {
            p.quad_attach_height_mm = 9.4
        }),
        ("(b) line on the VIVO frame (ratio 1)", |p| {
            p.quad_line_flexion_ratio = 1.0
        }),
        ("(b/2) line turning half the flexion (ratio 0.5)", |p| {
            p.quad_line_flexion_ratio = 0.5
        }),
        ("(a)+(b)", |p| {
            p.quad_hinge_posterior_face = true;
            p.quad_line_flexion_ratio = 1.0;
        }),
        ("(-b/4) line turning back a quarter of the flexion (ratio -0.25)", |p| {
            p.quad_line_flexion_ratio = -0.25
        }),
        ("(a)+(-b/4)", |p| {
            p.quad_hinge_posterior_face = true;
            p.quad_line_flexion_ratio = -0.25;
        }),
    ];
    let heights = [
        ("baja", PatellaHeight::Baja),
        ("neutral", PatellaHeight::Neutral),
        ("alta", PatellaHeight::Alta),
    ];
    for (label, set) in sets {
        println!("# {label}");
        let mut neutral = previous(PatellaHeight::Neutral);
        set(&mut neutral);
        let icfg = IsolatedConfig {
            flexions_deg: vec![15.0, 60.0],
            cycles: 1,
            period_s: 4.0,
            ..IsolatedConfig::default()
        };
        match isolated_loading(&neutral, Some(geo.clone()), &icfg) {
            Ok(iso) => println!(
                "  neutral isolated A-P 15° {:.1} N, 60° {:.1} N; other ≤ {:.1} N",
                iso[0].pf_force_n[1],
                iso[iso.len() - 1].pf_force_n[1],
                iso.iter()
                    .map(|r| r.pf_force_n[0].abs().max(r.pf_force_n[2].abs()))
                    .fold(0.0, f64::max)
            ),
            Err(e) => println!("  neutral isolated: {e}"),
        }
        for (name, h) in heights {
            let mut p = previous(h);
            set(&mut p);
            let rows = run_on(FullKnee::with_geometry(p, geo.clone()).expect("model"));
            let pct = |d: f64| 100.0 * at(&rows, d).wrap_n / 500.0;
            println!(
                "  {name:8} onset {:>5}  wrap 60/65/70/80° {:5.1} / {:5.1} / {:5.1} / {:5.1} %  |P-F|/quad 80° {:5.1} %  hinge 60° (y {:.1}, z {:.1})",
                onset(&rows, |r| -r.wrap_n),
                pct(60.0),
                pct(65.0),
                pct(70.0),
                pct(80.0),
                at(&rows, 80.0).pf_n / 5.0,
                at(&rows, 60.0).hinge[0],
                at(&rows, 60.0).hinge[1],
            );
        }
    }
}

/// The neutral calibration figures of the tests (`knee_calibration`: three
/// 10 s isolated cycles per angle, one DKB cycle to 80° at 1 ms).
fn neutral_targets(p: &FullKneeParams, geo: &std::sync::Arc<sim_backend::knee::full::KneeGeometry>) -> String {
    use sim_backend::knee::full::protocols::{DkbConfig, IsolatedConfig, Phase, deep_knee_bend, isolated_loading};
    let iso = match isolated_loading(p, Some(geo.clone()), &IsolatedConfig::default()) {
        Ok(r) => r,
        Err(e) => return format!("isolated: {e}"),
    };
    let other = iso
        .iter()
        .map(|r| r.pf_force_n[0].abs().max(r.pf_force_n[2].abs()))
        .fold(0.0, f64::max);
    let dkb = match deep_knee_bend(
        p,
        Some(geo.clone()),
        &DkbConfig {
            cycles: 1,
            ..DkbConfig::default()
        },
    ) {
        Ok(s) => s,
        Err(e) => return format!("dkb: {e}"),
    };
    let at = |ph: Phase, d: f64| dkb.iter().find(|s| s.phase == ph && s.flexion_deg == d).copied();
    let (Some(f0), Some(f80), Some(e80)) = (
        at(Phase::Flexing, 0.0),
        at(Phase::Flexing, 80.0),
        at(Phase::Extending, 80.0),
    ) else {
        return "dkb: no 0°/80° samples".into();
    };
    let peak = f80.pf_resultant_n.max(e80.pf_resultant_n);
    format!(
        "isolated A-P 15/30/45/60° {:.1} / {:.1} / {:.1} / {:.1} N ({:+.1} % / {:+.1} %), other <= {:.1} N; DKB 80° {:.1} N ({:.1} %); lowest points {:+.2} / {:+.2} mm",
        iso[0].pf_force_n[1],
        iso[1].pf_force_n[1],
        iso[2].pf_force_n[1],
        iso[3].pf_force_n[1],
        100.0 * (iso[0].pf_force_n[1] - 127.2) / 127.2,
        100.0 * (iso[3].pf_force_n[1] - 963.5) / 963.5,
        other,
        peak,
        peak / 5.0,
        f80.lowest_points_mm[0][1] - f0.lowest_points_mm[0][1],
        f80.lowest_points_mm[1][1] - f0.lowest_points_mm[1][1],
    )
}

/// The fifth pass (issue 21): each set with the baja and alta tendons as
/// RIG.md lists them and as its Blackburne–Peel ratios give them
/// (`protocols_height`). `sets`: label and key=value overrides.
fn heights(sets: &[(String, Vec<(String, f64)>)], with_neutral: bool) {
    use sim_backend::knee::full::protocols::{IsolatedConfig, isolated_loading};
    use sim_backend::knee::full::protocols_height::{pole_height_mm, tendon_mm};
    use sim_backend::knee::full::{HeightRule, KneeGeometry};
    use std::sync::Arc;
    let geo = Arc::new(KneeGeometry::parametric(&FullKneeParams::default()).expect("geometry"));
    for (label, keys) in sets {
        let mut base = FullKneeParams::default();
        for (k, v) in keys {
            *base.extensor_mut(k).unwrap_or_else(|| panic!("unknown key {k}")) = *v;
        }
        println!("# {label} {keys:?}");
        if with_neutral {
            println!("  neutral: {}", neutral_targets(&base, &geo));
        }
        for rule in [HeightRule::TendonLengths, HeightRule::BlackburnePeel] {
            let rp = FullKneeParams {
                patella_heights: rule,
                ..base.clone()
            };
            println!("  {rule:?}:");
            for h in [PatellaHeight::Baja, PatellaHeight::Neutral, PatellaHeight::Alta] {
                let tendon = match tendon_mm(&rp, Some(geo.clone()), h) {
                    Ok(t) => t,
                    Err(e) => {
                        println!("    {h:?}: {e}");
                        continue;
                    }
                };
                let p = FullKneeParams {
                    patellar_tendon_mm: tendon,
                    ..rp.clone()
                };
                let pole = pole_height_mm(&p, Some(geo.clone())).unwrap_or(f64::NAN);
                let ap15 = isolated_loading(
                    &p,
                    Some(geo.clone()),
                    &IsolatedConfig {
                        flexions_deg: vec![15.0],
                        ..IsolatedConfig::default()
                    },
                )
                .map(|r| r[0].pf_force_n[1])
                .unwrap_or(f64::NAN);
                let rows = run_on(FullKnee::with_geometry(p, geo.clone()).expect("model"));
                let pct = |d: f64| 100.0 * at(&rows, d).wrap_n / 500.0;
                let growing = (60..=80)
                    .step_by(5)
                    .map(|d| at(&rows, d as f64).wrap_n)
                    .collect::<Vec<_>>()
                    .windows(2)
                    .all(|w| w[1] > w[0]);
                println!(
                    "    {:8} tendon {tendon:5.1} mm pole(30°) {pole:5.1} mm  onset {:>5} (>5 %: {:>5})  wrap 60/65/70/80° {:5.1} / {:5.1} / {:5.1} / {:5.1} % (growing 60-80: {growing})  |P-F|/quad 80° {:5.1} %  isolated 15° A-P {ap15:6.1} N",
                    format!("{h:?}"),
                    onset(&rows, |r| -r.wrap_n),
                    onset(&rows, |r| 0.05 * 500.0 - r.wrap_n),
                    pct(60.0),
                    pct(65.0),
                    pct(70.0),
                    pct(80.0),
                    at(&rows, 80.0).pf_n / 5.0,
                );
            }
        }
    }
}

fn main() {
    if std::env::args().any(|a| a == "candidates") {
        candidates();
        return;
    }
    if std::env::args().nth(1).as_deref() == Some("heights") {
        let custom: Vec<(String, f64)> = std::env::args()
            .skip(2)
            .filter_map(|a| {
                let (k, v) = a.split_once('=')?;
                Some((k.to_string(), v.parse().ok()?))
            })
            .collect();
        let kv = |v: [f64; 7]| {
            [
                "tuberosity_ap_mm",
                "tuberosity_si_mm",
                "quad_sagittal_deg",
                "quad_attach_height_mm",
                "quad_attach_si_mm",
                "pt_attach_height_mm",
                "pt_attach_si_mm",
            ]
            .iter()
            .zip(v)
            .map(|(k, v)| (k.to_string(), v))
            .collect::<Vec<_>>()
        };
        let sets = if custom.is_empty() {
            vec![
                (
                    "previous calibration".to_string(),
                    kv([61.0, -42.5, -5.0, 14.5, 20.0, 9.0, 27.5]),
                ),
                ("the calibrated set (defaults)".to_string(), vec![]),
                ("search A".to_string(), kv([78.8, -38.6, -15.3, 12.5, 19.2, 10.4, 26.3])),
                ("search B".to_string(), kv([79.9, -38.9, -16.1, 12.7, 19.0, 7.9, 28.7])),
            ]
        } else {
            vec![("custom".to_string(), custom)]
        };
        heights(&sets, !std::env::args().any(|a| a == "--no-neutral"));
        return;
    }
    let csv_dir = std::env::args().skip_while(|a| a != "csv").nth(1);
    let heights = [
        ("baja", PatellaHeight::Baja),
        ("neutral", PatellaHeight::Neutral),
        ("alta", PatellaHeight::Alta),
    ];
    println!("# wrap onset per mechanism (flexing, 500 N), and the clearance at 60° (mm)");
    for (name, h) in heights {
        let rows = run(preset(h));
        let r60 = at(&rows, 60.0);
        let mut line = format!("{name:8}");
        for (k, m) in MECHANISMS.iter().enumerate() {
            line += &format!("  {m} {} ({:+.1})", onset(&rows, |r| r.clear[k]), r60.clear[k]);
        }
        line += &format!(
            "  bending-woven {} ({:+.1})  hinge at 60° y {:.1} z {:.1}",
            onset(&rows, |r| r.clear_woven),
            r60.clear_woven,
            r60.hinge[0],
            r60.hinge[1]
        );
        println!("{line}");
    }
    println!(
        "\n# wrap force (N) and |P-F| (N) against flexion: after (the calibrated set, its height rule) / before (issue 21's fifth pass: the previous set, RIG.md's tendon lengths)"
    );
    let mut tables = Vec::new();
    for (name, h) in heights {
        let after = run(preset(h));
        let before = run(previous(h));
        let a80 = at(&after, 80.0);
        let b80 = at(&before, 80.0);
        println!(
            "{name:8} P-F/quad at 80°: {:.1} % after, {:.1} % before; onset {} after, {} before; tendon {:.2} / {:.2} mm",
            a80.pf_n / 5.0,
            b80.pf_n / 5.0,
            onset(&after, |r| -r.wrap_n),
            onset(&before, |r| -r.wrap_n),
            preset(h).patellar_tendon_mm,
            previous(h).patellar_tendon_mm,
        );
        for d in [50, 55, 60, 65, 70, 80, 90, 100, 110, 120] {
            let (a, b) = (at(&after, d as f64), at(&before, d as f64));
            println!(
                "  {d:3}°  wrap {:6.1} / {:6.1} N ({:5.1} / {:5.1} %)   |P-F| {:6.1} / {:6.1} N",
                a.wrap_n,
                b.wrap_n,
                a.wrap_n / 5.0,
                b.wrap_n / 5.0,
                a.pf_n,
                b.pf_n
            );
        }
        tables.push((name, after, before));
    }
    println!("\n# neutral onset (wrap force > 0) against the fixture's dimensions, one at a time");
    let base = FullKneeParams::default();
    type Set = fn(&mut FullKneeParams, f64);
    let knobs: [(&str, Set, [f64; 4]); 5] = [
        (
            "quad_attach_height_mm",
            |p, v| p.quad_attach_height_mm = v,
            [14.5, 10.5, 6.5, 2.5],
        ),
        (
            "quad_attach_si_mm",
            |p, v| p.quad_attach_si_mm = v,
            [20.0, 15.0, 10.0, 5.0],
        ),
        (
            "quad_sagittal_deg",
            |p, v| p.quad_sagittal_deg = v,
            [-5.0, -7.5, -10.0, -15.0],
        ),
        (
            "patella_composite_mm",
            |p, v| p.patella_composite_mm = v,
            [22.0, 19.0, 16.0, 25.0],
        ),
        (
            "quad_reference_mm",
            |p, v| p.quad_reference_mm = v,
            [300.0, 200.0, 150.0, 500.0],
        ),
    ];
    for (key, set, values) in knobs {
        let mut line = format!("{key:22}");
        for v in values {
            let mut p = base.clone();
            set(&mut p, v);
            let rows = run(p);
            line += &format!(
                "  {v}: onset {} (60°: {:+.1} mm, |P-F|80 {:.0} N)",
                onset(&rows, |r| -r.wrap_n),
                at(&rows, 60.0).clear[1],
                at(&rows, 80.0).pf_n
            );
        }
        println!("{line}");
    }
    if let Some(dir) = csv_dir {
        std::fs::create_dir_all(&dir).expect("csv dir");
        let mut text = String::from("patella,model,flexion_deg,wrap_force_n,pf_resultant_n\n");
        for (name, after, before) in &tables {
            for (model, rows) in [("after", after), ("before", before)] {
                for r in rows.iter() {
                    text += &format!("{name},{model},{},{:.3},{:.3}\n", r.flex, r.wrap_n, r.pf_n);
                }
            }
        }
        let path = std::path::Path::new(&dir).join("wrap-force.csv");
        std::fs::write(&path, text).expect("write csv");
        println!("\nwrote {}", path.display());
        let colours = ["rgb(200,60,40)", "rgb(40,90,200)", "rgb(40,150,60)"];
        let mut wrap = Vec::new();
        let mut pf = Vec::new();
        for (k, (name, after, before)) in tables.iter().enumerate() {
            for (model, rows, dashed) in [("after", after, false), ("before", before, true)] {
                let label = format!("{name}, {model}");
                let pts = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| (r.flex, f(r))).collect::<Vec<_>>();
                wrap.push((label.clone(), colours[k], dashed, pts(&|r| 100.0 * r.wrap_n / 500.0)));
                pf.push((label, colours[k], dashed, pts(&|r| 100.0 * r.pf_n / 500.0)));
            }
        }
        for (file, title, ylabel, series) in [
            (
                "wrap-force.svg",
                "Quadriceps wrap contact force, DKB flexing, 500 N (model alone)",
                "wrap force / quadriceps load (%)",
                &wrap,
            ),
            (
                "pf-resultant.svg",
                "P-F resultant, DKB flexing, 500 N (model alone); study: 110 % at 80° (neutral)",
                "|P-F| / quadriceps load (%)",
                &pf,
            ),
        ] {
            let path = std::path::Path::new(&dir).join(file);
            std::fs::write(&path, svg_lines(title, ylabel, series)).expect("write svg");
            println!("wrote {}", path.display());
        }
    }
}

/// A line chart as SVG text (the style of the sweep's figures: no fonts
/// embedded, no rasteriser): flexion 0–120° on x, `series` as polylines
/// (dashed where asked), a legend, and a mark at 60° and 80°.
/// One line of [`svg_lines`]: label, colour, dashed, (flexion, value) points.
type Series<'a> = (String, &'a str, bool, Vec<(f64, f64)>);

fn svg_lines(title: &str, ylabel: &str, series: &[Series]) -> String {
    use std::fmt::Write as _;
    let (w, h, l, r, t, b) = (720.0, 420.0, 70.0, 170.0, 40.0, 50.0);
    let ymax = series
        .iter()
        .flat_map(|s| s.3.iter().map(|p| p.1))
        .fold(10.0_f64, f64::max);
    let ymax = (ymax / 20.0).ceil() * 20.0;
    let x = |f: f64| l + (w - l - r) * f / 120.0;
    let y = |v: f64| h - b - (h - t - b) * v / ymax;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(s, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(s, r#"<text x="{l}" y="20" font-size="12">{title}</text>"#);
    for k in 0..=6 {
        let f = 20.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{0}" y1="{1}" x2="{0}" y2="{2}" stroke="rgb(230,230,230)"/><text x="{0}" y="{3}" text-anchor="middle">{f}°</text>"#,
            x(f),
            y(0.0),
            y(ymax),
            h - b + 16.0
        );
    }
    for k in 0..=4 {
        let v = ymax * k as f64 / 4.0;
        let _ = writeln!(
            s,
            r#"<line x1="{0}" y1="{2}" x2="{1}" y2="{2}" stroke="rgb(230,230,230)"/><text x="{3}" y="{4}" text-anchor="end">{v:.0}</text>"#,
            x(0.0),
            x(120.0),
            y(v),
            l - 6.0,
            y(v) + 4.0
        );
    }
    for f in [60.0, 80.0] {
        let _ = writeln!(
            s,
            r#"<line x1="{0}" y1="{1}" x2="{0}" y2="{2}" stroke="rgb(150,150,150)" stroke-dasharray="2,3"/>"#,
            x(f),
            y(0.0),
            y(ymax)
        );
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">flexion</text><text transform="translate(16,{}) rotate(-90)" text-anchor="middle">{ylabel}</text>"#,
        x(60.0),
        h - 12.0,
        y(ymax / 2.0)
    );
    for (k, (name, colour, dashed, pts)) in series.iter().enumerate() {
        let dash = if *dashed { r#" stroke-dasharray="6,4""# } else { "" };
        let mut d = String::new();
        for (f, v) in pts {
            let _ = write!(d, "{:.1},{:.1} ", x(*f), y(*v));
        }
        let _ = writeln!(
            s,
            r#"<polyline fill="none" stroke="{colour}" stroke-width="1.6"{dash} points="{}"/>"#,
            d.trim_end()
        );
        let ly = t + 16.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{0}" y1="{ly}" x2="{1}" y2="{ly}" stroke="{colour}" stroke-width="1.6"{dash}/><text x="{2}" y="{3}">{name}</text>"#,
            w - r + 10.0,
            w - r + 34.0,
            w - r + 40.0,
            ly + 4.0
        );
    }
    s.push_str("</svg>\n");
    s
}
