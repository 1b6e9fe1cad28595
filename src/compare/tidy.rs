//! The tidy CSV format (`docs/tidy-csv.md`): one row per sample and channel,
//! `condition, protocol, cycle, time_s, flexion_deg, channel, value`, units
//! fixed per channel (the channel's name ends in its unit). `#` lines before
//! the header carry the provenance. The wide equivalent (one column per
//! channel instead of `channel, value`) is read too.

use super::channel::{self, CHANNELS, N};
use super::data::{Protocol, Provenance, Run, Sample};
use super::error::CompareError;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// The long format's columns.
pub const COLUMNS: [&str; 7] = [
    "condition",
    "protocol",
    "cycle",
    "time_s",
    "flexion_deg",
    "channel",
    "value",
];

/// Write `runs` to `out` in the long format. Values are written with the
/// shortest text that reads back to the same `f64`.
pub fn write(runs: &[Run], out: &Path) -> Result<u64, CompareError> {
    let io = |e| CompareError::io(out, e);
    let f = std::fs::File::create(out).map_err(io)?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "# kneerig tidy CSV v1 (docs/tidy-csv.md)").map_err(io)?;
    for r in runs {
        let p = &r.provenance;
        let o = |v: &Option<String>| v.clone().unwrap_or_default();
        writeln!(
            w,
            "# source={} run_id={} git_revision={} config_hash={} backend={} profile={}",
            p.file.display(),
            o(&p.run_id),
            o(&p.git_revision),
            o(&p.config_hash),
            o(&p.backend),
            o(&p.profile)
        )
        .map_err(io)?;
    }
    writeln!(w, "{}", COLUMNS.join(",")).map_err(io)?;
    let mut rows = 0u64;
    let mut line = String::with_capacity(128);
    for r in runs {
        let (cond, proto) = (csv_field(&r.condition), r.protocol.name());
        for s in &r.samples {
            for (i, c) in CHANNELS.iter().enumerate() {
                if !r.present[i] {
                    continue;
                }
                line.clear();
                use std::fmt::Write as _;
                let _ = write!(
                    line,
                    "{cond},{proto},{},{},{},{},{}",
                    s.cycle, s.time_s, s.flexion_deg, c.name, s.values[i]
                );
                writeln!(w, "{line}").map_err(io)?;
                rows += 1;
            }
        }
    }
    w.flush().map_err(io)?;
    Ok(rows)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Provenance from the `# source=… run_id=…` lines of a tidy file.
fn provenance_lines(text: &str) -> Vec<BTreeMap<String, String>> {
    text.lines()
        .take_while(|l| l.starts_with('#'))
        .filter_map(|l| l.strip_prefix("# source="))
        .map(|l| {
            let mut m = BTreeMap::new();
            let mut key = "source".to_string();
            let mut val = String::new();
            for word in l.split(' ') {
                match word.split_once('=') {
                    Some((k, v)) if ["run_id", "git_revision", "config_hash", "backend", "profile"].contains(&k) => {
                        m.insert(std::mem::take(&mut key), std::mem::take(&mut val));
                        key = k.to_string();
                        val = v.to_string();
                    }
                    _ => {
                        if !val.is_empty() {
                            val.push(' ');
                        }
                        val.push_str(word);
                    }
                }
            }
            m.insert(key, val);
            m
        })
        .collect()
}

/// Read a tidy CSV (long or wide): one run per protocol and condition.
pub fn read(path: &Path) -> Result<Vec<Run>, CompareError> {
    let text = std::fs::read_to_string(path).map_err(|e| CompareError::io(path, e))?;
    let bad = |line: u64, reason: String| CompareError::Csv {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let mut rd = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let header: Vec<String> = rd
        .headers()
        .map_err(|e| bad(1, e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let col = |name: &str| -> Result<usize, CompareError> {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| CompareError::Missing {
                path: path.to_path_buf(),
                what: format!("column `{name}` (the header is: {})", header.join(",")),
            })
    };
    let [ci, pi, cy, ti, fi] = [
        col("condition")?,
        col("protocol")?,
        col("cycle")?,
        col("time_s")?,
        col("flexion_deg")?,
    ];
    // Long: `channel, value`; wide: a column per channel.
    let long = match (
        header.iter().position(|h| h == "channel"),
        header.iter().position(|h| h == "value"),
    ) {
        (Some(c), Some(v)) => Some((c, v)),
        _ => None,
    };
    let wide: Vec<(usize, usize)> = header
        .iter()
        .enumerate()
        .filter_map(|(k, h)| channel::index(h).map(|i| (k, i)))
        .collect();
    if long.is_none() && wide.is_empty() {
        return Err(CompareError::Missing {
            path: path.to_path_buf(),
            what: "columns `channel, value` (long format) or a column per channel (wide format)".into(),
        });
    }
    type Key = (Protocol, String);
    let mut runs: BTreeMap<Key, Vec<Sample>> = BTreeMap::new();
    let mut last: Option<(Key, u32, u64)> = None;
    let mut rec = csv::StringRecord::new();
    let mut line = 1u64;
    loop {
        match rd.read_record(&mut rec) {
            Ok(true) => {}
            Ok(false) => break,
            Err(e) => return Err(bad(line + 1, e.to_string())),
        }
        line = rec.position().map_or(line + 1, |p| p.line());
        let field = |k: usize| rec.get(k).unwrap_or("");
        let num = |k: usize| -> Result<f64, CompareError> {
            let s = field(k);
            s.parse::<f64>()
                .map_err(|_| bad(line, format!("column `{}`: {s:?} is not a number", header[k])))
        };
        let protocol = Protocol::parse(field(pi))
            .ok_or_else(|| bad(line, format!("protocol {:?}: `isolated` or `dkb`", field(pi))))?;
        let key = (protocol, field(ci).to_string());
        let cycle: u32 = field(cy)
            .parse()
            .map_err(|_| bad(line, format!("cycle {:?} is not a whole number ≥ 0", field(cy))))?;
        let time_s = num(ti)?;
        if !time_s.is_finite() {
            return Err(bad(line, format!("time_s {:?} is not a finite number", field(ti))));
        }
        let flexion_deg = num(fi)?;
        let same = last
            .as_ref()
            .is_some_and(|(k, c, t)| *k == key && *c == cycle && *t == time_s.to_bits());
        let samples = runs.entry(key.clone()).or_default();
        if !same || samples.is_empty() {
            samples.push(Sample {
                time_s,
                cycle,
                flexion_deg,
                values: [f64::NAN; N],
            });
            last = Some((key, cycle, time_s.to_bits()));
        }
        let s = samples.last_mut().expect("pushed above");
        if let Some((c, v)) = long {
            let name = field(c);
            let i = channel::index(name).ok_or_else(|| {
                bad(
                    line,
                    format!(
                        "unknown channel {name:?} (known: {})",
                        CHANNELS.iter().map(|c| c.name).collect::<Vec<_>>().join(", ")
                    ),
                )
            })?;
            s.values[i] = num(v)?;
        } else {
            for &(k, i) in &wide {
                if !field(k).is_empty() {
                    s.values[i] = num(k)?;
                }
            }
        }
    }
    if runs.is_empty() {
        return Err(CompareError::Missing {
            path: path.to_path_buf(),
            what: "no data rows".into(),
        });
    }
    let prov = provenance_lines(&text);
    let hash = super::data::sha256_hex(text.as_bytes());
    let get = |k: &str| prov.first().and_then(|m| m.get(k)).filter(|v| !v.is_empty()).cloned();
    let provenance = Provenance {
        file: path.to_path_buf(),
        format: "tidy-csv",
        run_id: if prov.len() > 1 {
            Some(
                prov.iter()
                    .filter_map(|m| m.get("run_id").cloned())
                    .collect::<Vec<_>>()
                    .join(" "),
            )
        } else {
            get("run_id")
        },
        git_revision: get("git_revision"),
        config_hash: get("config_hash").or(Some(format!("file sha256 {hash}"))),
        backend: get("backend"),
        profile: get("profile"),
    };
    let mut out = Vec::new();
    for ((protocol, condition), mut samples) in runs {
        samples.sort_by(|a, b| {
            (a.cycle, a.time_s)
                .partial_cmp(&(b.cycle, b.time_s))
                .expect("finite times")
        });
        let run = Run::new(provenance.clone(), protocol, condition.clone(), samples);
        if run.samples.is_empty() {
            return Err(CompareError::Missing {
                path: path.to_path_buf(),
                what: format!("{} {condition}: no sample holds every channel", protocol.name()),
            });
        }
        out.push(run);
    }
    Ok(out)
}
