//! `DIR/report.html`: one self-contained page (figures inline as SVG, no
//! script, no network) with the alignment, the four tables, the figures and
//! the provenance of every input.

use super::data::Provenance;
use super::tables::{Table, esc};
use super::{align, figures::Figure, metrics};
use std::fmt::Write as _;

fn provenance_rows(side: &str, p: &[Provenance], out: &mut String) {
    for r in p {
        let o = |v: &Option<String>| esc(v.as_deref().unwrap_or("–"));
        let _ = writeln!(
            out,
            "<tr><td>{side}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td><code>{}</code></td></tr>",
            esc(&r.file.display().to_string()),
            r.format,
            o(&r.run_id),
            o(&r.profile),
            o(&r.backend),
            o(&r.git_revision),
            o(&r.config_hash)
        );
    }
}

/// The report's HTML.
pub fn html(tables: &[Table], figs: &[Figure], experiment: &[Provenance], model: &[Provenance]) -> String {
    let mut s = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>kneerig compare: model against experiment</title>\n<style>body{font-family:sans-serif;margin:2em;max-width:1400px}table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #bbb;padding:2px 6px;font-size:13px;text-align:right}th{background:#eee}td:first-child,td:nth-child(2){text-align:left}figure{margin:1em 0}svg{max-width:100%;height:auto}code{font-size:11px}</style></head><body>\n<h1>Model against experiment</h1>\n",
    );
    let _ = writeln!(
        s,
        "<h2>Alignment and metrics</h2><ul><li>{}</li><li>{}</li><li>{}</li></ul>",
        esc(align::ISOLATED_TEXT),
        esc(align::DKB_TEXT),
        esc(metrics::TEXT)
    );
    s.push_str("<h2>Tables</h2>\n");
    for t in tables {
        s.push_str(&t.html());
    }
    s.push_str("<h2>Figures</h2>\n");
    for f in figs {
        let _ = writeln!(
            s,
            "<figure id=\"{}\">{}<figcaption>{} (data: {}.csv)</figcaption></figure>",
            f.id,
            f.svg,
            esc(&f.title),
            f.id
        );
    }
    s.push_str("<h2>Inputs</h2>\n<table><tr><th>side</th><th>file</th><th>format</th><th>run id</th><th>profile</th><th>backend</th><th>git revision</th><th>config hash (SHA-256)</th></tr>\n");
    provenance_rows("experiment", experiment, &mut s);
    provenance_rows("model", model, &mut s);
    let _ = writeln!(
        s,
        "</table>\n<p>Made by kneerig {} (git {}).</p>\n</body></html>",
        env!("CARGO_PKG_VERSION"),
        esc(env!("KNEERIG_GIT_REVISION"))
    );
    s
}
