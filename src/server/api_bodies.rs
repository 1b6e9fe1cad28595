//! The request bodies of the HTTP API, as [`BodySpec`]s built from the
//! config in force: the setpoint range of `[limits]`, the profiles on
//! offer, the tuning ranges of `[tune]`, and per fault kind the ranges of
//! an injection. The handlers check every body against these before they
//! act, and the OpenAPI document prints the same specs, so both always say
//! the same and show the limits in force.

use crate::config::tune::Method;
use crate::server::validate::{BodySpec, Field, Kind, Shape};
use crate::tune::rules::Rule;
use axum::http::StatusCode;
use sim_backend::FaultKind;

/// Longest tuning file name `POST /api/v1/tune` accepts (characters).
pub const MAX_FILE_NAME: usize = 64;

/// Latest rig time a fault may be injected at (s): one day.
pub const MAX_AT_S: f64 = 86_400.0;

/// Longest an injected fault may last (s): one day.
pub const MAX_DURATION_S: f64 = 86_400.0;

/// The body specs of one daemon (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Bodies {
    /// `PUT /api/v1/setpoint`.
    pub setpoint: BodySpec,
    /// `POST /api/v1/runs`.
    pub runs: BodySpec,
    /// `POST /api/v1/tune` (an empty body is `{}`).
    pub tune: BodySpec,
    /// `POST /api/v1/faults/inject`.
    pub inject: BodySpec,
}

fn num(min: Option<(f64, bool)>, max: Option<(f64, bool)>) -> Kind {
    Kind::Number { min, max }
}

/// The range of an injection's `magnitude` per kind (lowest, highest,
/// unit), `None` for a kind that has no magnitude. Chosen so that every
/// accepted fault is one the supervisor detects and an operator can reset
/// once its duration is over: e.g. a strap slips by at most 50 mm (the
/// carriage's travel takes it up), a drift is at most 10 000 N/s.
pub fn magnitude_range(kind: FaultKind) -> Option<(f64, f64, &'static str)> {
    match kind {
        FaultKind::QuadSpike => Some((1.0, 10_000.0, "N")),
        FaultKind::PfDrift => Some((-10_000.0, 10_000.0, "N/s")),
        FaultKind::PfOverload => Some((1.0, 20_000.0, "N")),
        FaultKind::StrapSlack => Some((0.1, 50.0, "mm")),
        FaultKind::FlexionDrift => Some((-500.0, 500.0, "deg/s")),
        FaultKind::QuadDrift => Some((-10_000.0, 10_000.0, "N/s")),
        _ => None,
    }
}

impl Bodies {
    /// The specs for `cfg`, offering `profiles` to `POST /api/v1/runs`.
    pub fn for_config(cfg: &crate::config::Config, profiles: &[String]) -> Self {
        let lim = &cfg.limits;
        let setpoint = BodySpec::Object(Shape {
            fields: vec![
                Field::new(
                    "quad_force_n",
                    true,
                    num(Some((lim.quad_min_n, false)), Some((lim.quad_max_n, false))),
                    format!(
                        "quadriceps force setpoint (N), within limits.quad_min_n–limits.quad_max_n = {}–{} N",
                        lim.quad_min_n, lim.quad_max_n
                    ),
                )
                .limits(Some("limits.quad_min_n"), Some("limits.quad_max_n")),
            ],
        });
        let runs = BodySpec::Object(Shape {
            fields: vec![Field::new(
                "profile",
                true,
                Kind::OneOf {
                    values: profiles.to_vec(),
                    unknown: StatusCode::NOT_FOUND,
                },
                "name of a configured profile (control.profile, control.profiles)",
            )],
        });
        let t = &cfg.tune;
        let preload_max = t.max_force_n - t.band_n.max(t.step_n);
        let tune = BodySpec::Object(Shape {
            fields: vec![
                Field::new(
                    "flexion_deg",
                    false,
                    num(Some((-10.0, false)), Some((150.0, false))),
                    format!(
                        "knee flexion held during the experiment (deg); tune.flexion_deg = {} when absent",
                        t.flexion_deg
                    ),
                ),
                Field::new(
                    "preload_n",
                    false,
                    num(Some((t.band_n, true)), Some((preload_max, false))),
                    format!(
                        "force the relay works around (N): above tune.band_n = {} N, at most tune.max_force_n − \
                         max(tune.band_n, tune.step_n) = {preload_max} N; tune.preload_n = {} N when absent",
                        t.band_n, t.preload_n
                    ),
                )
                .limits(Some("tune.band_n"), Some("tune.max_force_n")),
                Field::new(
                    "method",
                    false,
                    Kind::OneOf {
                        values: <Method as clap::ValueEnum>::value_variants()
                            .iter()
                            .map(|m| m.name().to_string())
                            .collect(),
                        unknown: StatusCode::UNPROCESSABLE_ENTITY,
                    },
                    "experiment that finds Ku and Tu; tune.method when absent",
                ),
                Field::new(
                    "rule",
                    false,
                    Kind::OneOf {
                        values: <Rule as clap::ValueEnum>::value_variants()
                            .iter()
                            .map(|r| r.name().to_string())
                            .collect(),
                        unknown: StatusCode::UNPROCESSABLE_ENTITY,
                    },
                    "Ziegler–Nichols rule; tune.rule when absent",
                ),
                Field::new(
                    "out",
                    false,
                    Kind::FileName { max_len: MAX_FILE_NAME },
                    "tuning file to write, one plain name under <data_dir>/tuning/",
                ),
            ],
        });
        let inject = BodySpec::Tagged {
            tag: "kind",
            variants: FaultKind::ALL
                .iter()
                .map(|&k| (k.name().to_string(), inject_shape(k)))
                .collect(),
        };
        Bodies {
            setpoint,
            runs,
            tune,
            inject,
        }
    }
}

fn inject_shape(kind: FaultKind) -> Shape {
    let mut fields = vec![
        Field::new(
            "kind",
            true,
            Kind::OneOf {
                values: vec![kind.name().to_string()],
                unknown: StatusCode::UNPROCESSABLE_ENTITY,
            },
            kind.description(),
        ),
        Field::new(
            "at_s",
            false,
            num(Some((0.0, false)), Some((MAX_AT_S, false))),
            "rig time the fault starts (s); now when absent",
        ),
        Field::new(
            "duration_s",
            false,
            num(Some((0.0, true)), Some((MAX_DURATION_S, false))),
            "how long it lasts (s); to the end of the run when absent",
        ),
    ];
    if let Some((lo, hi, unit)) = magnitude_range(kind) {
        let (d, _) = kind.default_magnitude();
        fields.push(Field::new(
            "magnitude",
            false,
            num(Some((lo, false)), Some((hi, false))),
            format!("size of the fault ({unit}), {lo}–{hi}; {d} {unit} when absent"),
        ));
    }
    Shape { fields }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_range_is_inside_what_the_rig_accepts() {
        let cfg = crate::config::Config::default();
        let b = Bodies::for_config(&cfg, &["dkb-500".to_string()]);
        // The wedging injection of issue 14 is refused, naming the range.
        let e = b
            .inject
            .check(br#"{"kind":"strap_slack","magnitude":-1e300}"#, "inject")
            .unwrap_err();
        assert_eq!(e.status, StatusCode::UNPROCESSABLE_ENTITY);
        assert_eq!(e.body["field"], "magnitude");
        assert_eq!(e.body["min"], 0.1);
        // The defaults of every kind are inside its range.
        for k in FaultKind::ALL {
            if let Some((lo, hi, _)) = magnitude_range(k) {
                let d = k.default_magnitude().0;
                assert!((lo..=hi).contains(&d), "{}", k.name());
            }
        }
        // The tuning defaults pass their own spec.
        let t = &cfg.tune;
        let body = format!(r#"{{"flexion_deg": {}, "preload_n": {}}}"#, t.flexion_deg, t.preload_n);
        b.tune.check(body.as_bytes(), "tune").unwrap();
        assert_eq!(
            b.runs.check(br#"{"profile": "nope"}"#, "runs").unwrap_err().status,
            StatusCode::NOT_FOUND
        );
    }
}
