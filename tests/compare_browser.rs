//! The compare figures render in a real browser: headless Chromium (Debian's
//! `chromium`) takes a screenshot of each SVG; the screenshot must not be
//! blank and must show exactly the expected series' colours, each over a
//! line's worth of pixels (a legend swatch alone is far fewer).

#[path = "compare_common/mod.rs"]
mod compare_common;

use compare_common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The series colours of `src/compare/svg.rs`, as RGB.
const PALETTE: [(&str, [u8; 3]); 6] = [
    ("#1f77b4", [0x1f, 0x77, 0xb4]),
    ("#d62728", [0xd6, 0x27, 0x28]),
    ("#2ca02c", [0x2c, 0xa0, 0x2c]),
    ("#9467bd", [0x94, 0x67, 0xbd]),
    ("#ff7f0e", [0xff, 0x7f, 0x0e]),
    ("#8c564b", [0x8c, 0x56, 0x4b]),
];

/// Pixels of a line's worth: a legend swatch is 28 × 2.
const LINE_PIXELS: usize = 300;

fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser"].iter().find_map(|c| {
        Command::new(c)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .ok()
            .filter(|s| s.success())
            .map(|_| PathBuf::from(c))
    })
}

/// The SVG's width and height attributes.
fn size(svg: &str) -> (u32, u32) {
    let attr = |name: &str| -> u32 {
        let k = svg.find(&format!("{name}=\"")).unwrap() + name.len() + 2;
        let v = &svg[k..k + svg[k..].find('"').unwrap()];
        v.parse::<f64>().unwrap().ceil() as u32
    };
    (attr("width"), attr("height"))
}

/// Screenshot of `svg` by headless Chromium: RGB rows.
fn screenshot(browser: &Path, svg: &Path, dir: &Path) -> (u32, u32, Vec<u8>) {
    let (w, h) = size(&std::fs::read_to_string(svg).unwrap());
    let png = dir.join(format!("{}.png", svg.file_stem().unwrap().to_string_lossy()));
    let profile = tempfile::tempdir().unwrap();
    let mut child = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--screenshot={}", png.display()))
        .arg(format!("--window-size={w},{h}"))
        .arg(format!("file://{}", svg.display()))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(90);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("chromium did not finish the screenshot of {}", svg.display());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let decoder = png::Decoder::new(std::fs::File::open(&png).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let rgb: Vec<u8> = buf[..info.buffer_size()]
        .chunks(channels)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width, info.height, rgb)
}

/// Pixels of each palette colour (±6 per channel), and of anything not white.
fn census(rgb: &[u8]) -> ([usize; 6], usize) {
    let mut n = [0usize; 6];
    let mut ink = 0;
    for p in rgb.chunks(3) {
        if p.iter().any(|&c| c < 245) {
            ink += 1;
        }
        for (k, (_, c)) in PALETTE.iter().enumerate() {
            if p.iter().zip(c).all(|(a, b)| a.abs_diff(*b) <= 6) {
                n[k] += 1;
            }
        }
    }
    (n, ink)
}

/// `csv` with `c` added to every value.
fn shifted(csv: &Path, c: f64, out: &Path) {
    let mut o = String::new();
    for line in std::fs::read_to_string(csv).unwrap().lines() {
        let f: Vec<&str> = line.split(',').collect();
        match f.last().and_then(|v| v.parse::<f64>().ok()) {
            Some(v) if f.len() == 7 && !line.starts_with('#') => {
                o.push_str(&format!("{},{}\n", f[..6].join(","), v + c))
            }
            _ => {
                o.push_str(line);
                o.push('\n');
            }
        }
    }
    std::fs::write(out, o).unwrap();
}

#[test]
fn the_svg_figures_render_in_headless_chromium_with_every_series() {
    let Some(browser) = chromium() else {
        if tool_missing("chromium", "apt-get update && apt-get install -y chromium") {
            return;
        }
        unreachable!()
    };
    let dir = tempfile::tempdir().unwrap();
    let (e, m) = (dir.path().join("e"), dir.path().join("m"));
    std::fs::create_dir_all(&e).unwrap();
    std::fs::create_dir_all(&m).unwrap();
    let (de, dm) = (sim_dkb(&e, 1, "neutral"), sim_dkb(&m, 2, "neutral"));
    let (ce, cm) = (dir.path().join("e.csv"), dir.path().join("m.csv"));
    export_tidy(&de, &ce);
    export_tidy(&dm, &cm);
    // Three conditions from the one pair, each shifted by its own constant
    // so that their lines do not overlap, named on the command line.
    let mut exp = Vec::new();
    let mut model = Vec::new();
    for (k, c) in ["baja", "neutral", "alta"].iter().enumerate() {
        for (src, side) in [(&ce, &mut exp), (&cm, &mut model)] {
            let p = dir
                .path()
                .join(format!("{c}-{}", src.file_name().unwrap().to_string_lossy()));
            shifted(src, 3.0 * k as f64, &p);
            side.push(format!("{c}={}", p.display()));
        }
    }
    exp.extend(args(&sim_isolated(&e, 1)));
    model.extend(args(&sim_isolated(&m, 2)));
    let out = dir.path().join("out");
    let r = compare(&exp, &model, &out);
    assert_eq!(r["figures"].as_array().unwrap().len(), 6, "{}", r["figures"]);
    // Expected colours: one per condition (baja, neutral, alta) in the DKB
    // figures; experiment and model in the isolated one.
    let cases: [(&str, &[&str]); 3] = [
        ("fig1-pf-force-isolated", &["#1f77b4", "#d62728"]),
        ("fig2-tf-kinematics", &["#1f77b4", "#2ca02c", "#d62728"]),
        ("fig5-pf-loads", &["#1f77b4", "#2ca02c", "#d62728"]),
    ];
    for (id, want) in cases {
        let svg = out.join(format!("{id}.svg"));
        let (w, h, rgb) = screenshot(&browser, &svg, dir.path());
        let (n, ink) = census(&rgb);
        let total = (w * h) as usize;
        eprintln!("{id}: {w}x{h}, {ink} pixels not white, palette {n:?}");
        assert!(ink > total / 50, "{id}: blank screenshot ({ink} of {total} pixels)");
        let drawn: Vec<&str> = PALETTE
            .iter()
            .zip(n)
            .filter(|(_, k)| *k >= LINE_PIXELS)
            .map(|((c, _), _)| *c)
            .collect();
        let mut want_sorted = want.to_vec();
        want_sorted.sort();
        let mut drawn_sorted = drawn.clone();
        drawn_sorted.sort();
        assert_eq!(drawn_sorted, want_sorted, "{id}: series colours drawn {n:?}");
        // And as many series paths as conditions × sides × panels.
        let text = std::fs::read_to_string(&svg).unwrap();
        let panels = if id == "fig2-tf-kinematics" { 6 } else { 3 };
        let per_panel = if id == "fig1-pf-force-isolated" { 2 } else { 6 };
        assert_eq!(text.matches(r#"class="series""#).count(), panels * per_panel, "{id}");
    }
}
