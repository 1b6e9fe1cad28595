//! Inputs of a comparison: recordings (MCAP from any backend) and tidy CSV
//! files, read into [`Run`]s — one protocol and condition each, a series of
//! phase-locked [`Sample`]s with every channel of [`super::channel`] — and
//! the provenance of each (file, run id, git revision, config hash).
//!
//! A recording is sampled at each `/kinematics/lowest_points` message (one
//! per complete tracker frame, 100 Hz; the last of the three derived
//! kinematics messages of a frame), holding the latest value of every other
//! channel. Only samples with the loop `running` and phase-locked are kept;
//! the cycle is the whole part of the VIVO phase (`/control`).

use super::channel::{self, N};
pub use super::data::{Protocol, Provenance, Run, Sample, sha256_hex};
use super::error::CompareError;
use mcap::records::Record;
use serde::Deserialize;
use sim_backend::VivoProgramKind;
use std::path::{Path, PathBuf};

/// The condition of a DKB named by a profile (`study-dkb-80-alta`): its last
/// `-` separated word, if a patella height.
pub fn patella_of(profile_name: &str) -> Option<&'static str> {
    let last = profile_name.rsplit('-').next()?;
    ["baja", "neutral", "alta"].into_iter().find(|p| *p == last)
}

/// A flexion as a condition name (`15`, `22.5`).
pub fn flexion_condition(deg: f64) -> String {
    format!("{deg}")
}

/// What a comparison reads of a recording's `profile.toml` attachment.
#[derive(Deserialize)]
struct Profile {
    name: String,
    vivo: sim_backend::VivoProgram,
}

/// Which recorded topic a message feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Slot {
    Quad,
    Pf,
    Control,
    Vivo,
    TfKin,
    PfKin,
    Truth,
    Lowest,
}

/// Which side of a recording is read: what the rig measured, or what its
/// shadow model predicted (`/shadow/*`, docs/shadow.md) beside the same
/// `/control` and the measured quadriceps force the model was driven by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The measured channels.
    Measured,
    /// The shadow model's channels.
    Shadow,
}

fn slot_of(topic: &str, side: Side) -> Option<Slot> {
    match side {
        Side::Measured => slot(topic),
        Side::Shadow => match topic {
            "/quad/load" | "/control" => slot(topic),
            t => slot(t.strip_prefix("/shadow")?)
                .filter(|s| *s != Slot::Quad && *s != Slot::Control && *s != Slot::Truth),
        },
    }
}

fn slot(topic: &str) -> Option<Slot> {
    Some(match topic {
        "/quad/load" => Slot::Quad,
        "/pf/load" => Slot::Pf,
        "/control" => Slot::Control,
        "/vivo/state" => Slot::Vivo,
        "/kinematics/tibiofemoral" => Slot::TfKin,
        "/kinematics/patellofemoral" => Slot::PfKin,
        "/sim/truth" => Slot::Truth,
        "/kinematics/lowest_points" => Slot::Lowest,
        _ => return None,
    })
}

#[derive(Deserialize)]
struct Quad {
    force_n: f64,
}

#[derive(Deserialize)]
struct Pf {
    ml_n: f64,
    ap_n: f64,
    si_n: f64,
}

#[derive(Deserialize)]
struct Control<'a> {
    state: &'a str,
    phase: Option<f64>,
}

#[derive(Deserialize)]
struct VivoKin {
    flexion_deg: f64,
}

#[derive(Deserialize)]
struct Vivo {
    kinematics: VivoKin,
}

#[derive(Deserialize)]
struct Coords {
    flexion_deg: f64,
    varus_deg: f64,
    internal_deg: f64,
    ml_mm: f64,
    ap_mm: f64,
    si_mm: f64,
}

#[derive(Deserialize)]
struct Kin {
    coords: Coords,
}

#[derive(Deserialize)]
struct Truth {
    patellar_tendon_n: f64,
    tf_contact_n: [f64; 2],
    tf_compression_n: Option<f64>,
}

#[derive(Deserialize)]
struct Lowest {
    t_us: u64,
    medial_mm: [f64; 3],
    lateral_mm: [f64; 3],
}

/// The latest payload of each topic, kept as bytes and parsed only when a
/// sample is taken: the 1 kHz channels are mostly never parsed.
#[derive(Default)]
struct Latest {
    quad: Vec<u8>,
    pf: Vec<u8>,
    control: Vec<u8>,
    vivo: Vec<u8>,
    tf: Vec<u8>,
    pfk: Vec<u8>,
    truth: Vec<u8>,
}

fn parse<'a, T: Deserialize<'a>>(path: &Path, topic: &str, b: &'a [u8]) -> Result<Option<T>, CompareError> {
    if b.is_empty() {
        return Ok(None);
    }
    serde_json::from_slice(b)
        .map(Some)
        .map_err(|e| CompareError::Recording {
            path: path.to_path_buf(),
            reason: format!("message on {topic}: {e}"),
        })
}

fn six(c: Coords) -> [f64; 6] {
    [c.flexion_deg, c.varus_deg, c.internal_deg, c.ml_mm, c.ap_mm, c.si_mm]
}

impl Latest {
    /// The sample at a lowest-points message, if the loop is phase-locked.
    fn sample(&self, path: &Path, lowest: &[u8]) -> Result<Option<Sample>, CompareError> {
        let Some(ctl) = parse::<Control>(path, "/control", &self.control)? else {
            return Ok(None);
        };
        let (true, Some(phase)) = (ctl.state == "running", ctl.phase) else {
            return Ok(None);
        };
        let Some(l) = parse::<Lowest>(path, "/kinematics/lowest_points", lowest)? else {
            return Ok(None);
        };
        let mut v = [f64::NAN; N];
        if let Some(q) = parse::<Quad>(path, "/quad/load", &self.quad)? {
            v[channel::QUAD] = q.force_n;
        }
        if let Some(p) = parse::<Pf>(path, "/pf/load", &self.pf)? {
            v[1..4].copy_from_slice(&[p.ml_n, p.ap_n, p.si_n]);
        }
        if let Some(k) = parse::<Kin>(path, "/kinematics/tibiofemoral", &self.tf)? {
            v[4..10].copy_from_slice(&six(k.coords));
        }
        if let Some(k) = parse::<Kin>(path, "/kinematics/patellofemoral", &self.pfk)? {
            v[10..16].copy_from_slice(&six(k.coords));
        }
        v[16..19].copy_from_slice(&l.medial_mm);
        v[19..22].copy_from_slice(&l.lateral_mm);
        if let Some(t) = parse::<Truth>(path, "/sim/truth", &self.truth)? {
            v[22] = t.tf_compression_n.unwrap_or(f64::NAN);
            v[23] = t.tf_contact_n[0];
            v[24] = t.tf_contact_n[1];
            v[25] = t.patellar_tendon_n;
        }
        let flexion_deg =
            parse::<Vivo>(path, "/vivo/state", &self.vivo)?.map_or(f64::NAN, |s| s.kinematics.flexion_deg);
        Ok(Some(Sample {
            time_s: l.t_us as f64 * 1e-6,
            cycle: phase.max(0.0).floor() as u32,
            flexion_deg,
            values: v,
        }))
    }
}

/// A recording read: the run, or what it lacks.
pub fn read_mcap(path: &Path, condition: Option<&str>, progress: &indicatif::ProgressBar) -> Result<Run, CompareError> {
    read_mcap_side(path, condition, progress, Side::Measured)
}

/// [`read_mcap`] of one `side` of a (shadowed) recording.
pub fn read_mcap_side(
    path: &Path,
    condition: Option<&str>,
    progress: &indicatif::ProgressBar,
    side: Side,
) -> Result<Run, CompareError> {
    let rec = |reason: String| CompareError::Recording {
        path: path.to_path_buf(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| CompareError::io(path, e))?;
    let opts = enumset::enum_set!(mcap::read::Options::IgnoreEndMagic);
    let records = mcap::read::ChunkFlattener::new_with_options(&bytes, opts).map_err(|e| rec(e.to_string()))?;
    let mut decoder = crate::recording::decode::Decoder::new();
    let mut scratch = Vec::new();
    let mut latest = Latest::default();
    let mut samples = Vec::new();
    let mut meta: Option<std::collections::BTreeMap<String, String>> = None;
    let mut profile_text = None;
    let mut config_hash = None;
    let mut count = 0u64;
    for r in records {
        // A file cut short still gives what it holds up to the damage.
        let Ok(r) = r else { break };
        match r {
            Record::Message { .. } => {
                count += 1;
                if count.is_multiple_of(65536) {
                    progress.inc(65536);
                }
            }
            Record::Metadata(m) if m.name == "kneerig.run" => meta = Some(m.metadata),
            Record::Attachment { header, data, .. } => match header.name.as_str() {
                "profile.toml" => profile_text = Some(String::from_utf8_lossy(&data).to_string()),
                "config.toml" => config_hash = Some(sha256_hex(&data)),
                _ => {}
            },
            _ => {}
        }
    }
    // The samples, batches expanded, in the order the recorder wrote them;
    // a file cut short gives what it holds up to the damage.
    crate::recording::samples::for_each_sample(
        &bytes,
        |t| slot_of(t, side).is_some(),
        true,
        |channel, _, data| {
            let Some(s) = slot_of(&channel.topic, side) else {
                return Ok(());
            };
            let json = decoder.json(channel, data).map_err(|e| rec(e.to_string()))?;
            let keep = |b: &mut Vec<u8>| {
                b.clear();
                b.extend_from_slice(json);
            };
            match s {
                Slot::Quad => keep(&mut latest.quad),
                Slot::Pf => keep(&mut latest.pf),
                Slot::Control => keep(&mut latest.control),
                Slot::Vivo => keep(&mut latest.vivo),
                Slot::TfKin => keep(&mut latest.tf),
                Slot::PfKin => keep(&mut latest.pfk),
                Slot::Truth => keep(&mut latest.truth),
                Slot::Lowest => {
                    keep(&mut scratch);
                    if let Some(s) = latest.sample(path, &scratch)? {
                        samples.push(s);
                    }
                }
            }
            Ok(())
        },
        rec,
    )?;
    let meta = meta.unwrap_or_default();
    let profile: Option<Profile> = profile_text.as_deref().and_then(|t| toml::from_str(t).ok());
    let name = profile
        .as_ref()
        .map(|p| p.name.clone())
        .or_else(|| meta.get("profile").cloned());
    let provenance = Provenance {
        file: path.to_path_buf(),
        format: "mcap",
        run_id: meta.get("run_id").cloned(),
        git_revision: meta.get("git_revision").cloned(),
        config_hash,
        backend: match side {
            Side::Measured => meta.get("backend").cloned(),
            Side::Shadow => Some("shadow".into()),
        },
        profile: name.clone(),
    };
    let Some(profile) = profile else {
        return Err(CompareError::Missing {
            path: path.to_path_buf(),
            what: "no readable profile.toml attachment: the protocol (isolated or DKB) is unknown".into(),
        });
    };
    let (protocol, derived) = match profile.vivo.motion {
        VivoProgramKind::Hold { flexion_deg } => (Protocol::Isolated, Some(flexion_condition(flexion_deg))),
        VivoProgramKind::Cosine { .. } => (Protocol::Dkb, patella_of(&profile.name).map(str::to_string)),
    };
    let Some(condition) = condition.map(str::to_string).or(derived) else {
        return Err(CompareError::Missing {
            path: path.to_path_buf(),
            what: format!(
                "profile `{}` names no patella condition (…-baja, …-neutral, …-alta): name it on the command line as CONDITION=FILE",
                profile.name
            ),
        });
    };
    if samples.is_empty() {
        return Err(CompareError::Missing {
            path: path.to_path_buf(),
            what: "no phase-locked sample with tracker kinematics (/control running, /kinematics/lowest_points)".into(),
        });
    }
    let run = Run::new(provenance, protocol, condition, samples);
    for (i, what) in [(channel::QUAD, "/quad/load"), (channel::PF_FORCE[0], "/pf/load")] {
        if !run.present[i] {
            return Err(CompareError::Missing {
                path: path.to_path_buf(),
                what: format!("channel {what} is not recorded"),
            });
        }
    }
    if run.samples.is_empty() {
        return Err(CompareError::Missing {
            path: path.to_path_buf(),
            what: "no sample holds every channel (is /vivo/state recorded?)".into(),
        });
    }
    Ok(run)
}

/// One command-line input: `[CONDITION=]FILE`.
#[derive(Debug, Clone, PartialEq)]
pub struct Input {
    /// The condition named on the command line.
    pub condition: Option<String>,
    /// The file.
    pub path: PathBuf,
}

impl Input {
    /// Parse `[CONDITION=]FILE` (a file that exists with `=` in its name is
    /// taken as a file).
    pub fn parse(s: &str) -> Self {
        if !Path::new(s).exists()
            && let Some((c, p)) = s.split_once('=')
            && !c.is_empty()
            && !c.contains('/')
        {
            return Input {
                condition: Some(c.to_string()),
                path: PathBuf::from(p),
            };
        }
        Input {
            condition: None,
            path: PathBuf::from(s),
        }
    }
}

/// Read every input: a `.csv` is a tidy CSV (possibly several runs), anything
/// else a recording. A progress bar counts messages on a terminal.
pub fn read_inputs(inputs: &[Input], progress: bool) -> Result<Vec<Run>, CompareError> {
    let bar = if progress && std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        indicatif::ProgressBar::new_spinner()
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} reading {msg}: {pos} messages")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    let mut out = Vec::new();
    for i in inputs {
        bar.set_message(i.path.display().to_string());
        if i.path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) {
            let mut runs = super::tidy::read(&i.path)?;
            if let Some(c) = &i.condition {
                for r in &mut runs {
                    r.condition = c.clone();
                }
            }
            out.extend(runs);
        } else {
            out.push(read_mcap(&i.path, i.condition.as_deref(), &bar)?);
        }
    }
    bar.finish_and_clear();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conditions_come_from_profile_names_and_the_command_line() {
        assert_eq!(patella_of("study-dkb-80-alta"), Some("alta"));
        assert_eq!(patella_of("dkb-500"), None);
        assert_eq!(flexion_condition(15.0), "15");
        let i = Input::parse("baja=/no/such/x.mcap");
        assert_eq!(i.condition.as_deref(), Some("baja"));
        assert_eq!(i.path, PathBuf::from("/no/such/x.mcap"));
        assert_eq!(Input::parse("/no/such/x.mcap").condition, None);
    }

    #[test]
    fn samples_lacking_a_present_channel_are_dropped() {
        let mut a = Sample {
            time_s: 0.0,
            cycle: 0,
            flexion_deg: 1.0,
            values: [1.0; N],
        };
        a.values[3] = f64::NAN;
        let mut b = a;
        b.values[3] = 2.0;
        b.values[25] = f64::NAN;
        let r = Run::new(Provenance::default(), Protocol::Dkb, "x".into(), vec![a, b]);
        assert_eq!(r.samples.len(), 1);
        assert!(r.present[3] && !r.present[25]);
    }
}
