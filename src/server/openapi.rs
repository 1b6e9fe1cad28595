//! The OpenAPI 3.1 document of the HTTP API, served at
//! `/api/v1/openapi.json`, generated from the code that serves it:
//! [`ROUTES`] lists every route the router routes (tests check both ways),
//! and every request body's schema is printed from the very
//! [`crate::server::validate::BodySpec`] its handler checks against
//! ([`crate::server::api_bodies::Bodies`], built from the config in force), so the
//! enums, bounds, required fields and the config's limits in the document
//! are the server's own and cannot drift from it.

use crate::server::api_bodies::Bodies;
use serde_json::{Value, json};
/// A recording's file name as [`crate::server::web::download::plain_name`]
/// accepts it (a test holds the two together).
pub const RECORDING_NAME_PATTERN: &str = "^[A-Za-z0-9_+:-][A-Za-z0-9_+:.-]*\\.mcap$";

/// Every route: method, path, whether it needs the bearer token, summary.
pub const ROUTES: &[(&str, &str, bool, &str)] = &[
    (
        "get",
        "/api/v1/status",
        false,
        "Daemon, run, loop, VIVO, links and their device clocks, hardware bring-up, recording, shadow model and supervisor status",
    ),
    (
        "get",
        "/api/v1/config",
        false,
        "The configuration in force (token redacted)",
    ),
    (
        "put",
        "/api/v1/setpoint",
        true,
        "Set the quadriceps force of a manual-mode run",
    ),
    (
        "get",
        "/api/v1/runs",
        false,
        "The active run and recent runs with their recordings",
    ),
    ("post", "/api/v1/runs", true, "Start a run of a configured profile"),
    (
        "post",
        "/api/v1/runs/current/stop",
        true,
        "Stop the active run: the force unloaded under control, then the actuator disabled (a second stop: at once)",
    ),
    (
        "post",
        "/api/v1/estop",
        false,
        "E-stop: disable the actuator now and latch",
    ),
    (
        "post",
        "/api/v1/estop/reset",
        true,
        "Clear the e-stop latch (refused while a run is active)",
    ),
    (
        "post",
        "/api/v1/tune",
        true,
        "Run the Ziegler–Nichols tuning experiment (no run may be active)",
    ),
    (
        "post",
        "/api/v1/faults/reset",
        true,
        "Reset a latched supervisor fault (409 while its cause persists); the faulted run ends",
    ),
    (
        "post",
        "/api/v1/quad/tare",
        true,
        "Tare the quadriceps cell (409 while the drive is enabled); after a quad_drift fault its cause clears once the tared cell reads a steady zero",
    ),
    (
        "post",
        "/api/v1/faults/inject",
        true,
        "Inject a fault into the simulated rig (sim backend only)",
    ),
    (
        "get",
        "/api/v1/stream",
        false,
        "Live telemetry as server-sent events at a chosen decimation",
    ),
    ("get", "/api/v1/metrics", false, "Prometheus metrics"),
    (
        "get",
        "/api/v1/session",
        false,
        "Whether a bearer token is configured and whether this request's is right (the operator's page)",
    ),
    (
        "get",
        "/api/v1/recordings/{file}",
        false,
        "Download one recording of the data folder (refused while the active run writes it)",
    ),
    ("get", "/api/v1/openapi.json", false, "This document"),
];

fn error_schema() -> Value {
    json!({"type": "object", "required": ["error"], "properties": {
        "error": {"type": "string", "description": "what was wrong, naming the bad value and where it came from"},
        "field": {"type": "string", "description": "the body field or query parameter at fault"},
        "limit": {"type": "string", "description": "the config key whose limit was crossed"},
        "min": {"type": "number", "description": "lowest accepted value, in the field's unit"},
        "max": {"type": "number", "description": "highest accepted value (or length), in the field's unit"},
        "available": {"type": "array", "items": {"type": "string"}, "description": "the names on offer"}}})
}

/// Statuses every route with a JSON body can answer before its handler
/// runs (the body guard, [`crate::server::validate::guard_body`]).
const BODY_GUARD: [&str; 4] = ["400", "408", "413", "415"];

fn responses(method: &str, path: &str) -> Value {
    let err = json!({"description": "error", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}});
    let ok_json = |d: &str| json!({"description": d, "content": {"application/json": {"schema": {"type": "object"}}}});
    let with = |ok: (&str, Value), errors: &[&str]| {
        let mut r = json!({});
        r[ok.0] = ok.1;
        for code in errors {
            r[*code] = err.clone();
        }
        r
    };
    let body_errors = |extra: &[&'static str]| {
        let mut v: Vec<&str> = BODY_GUARD.to_vec();
        v.extend_from_slice(extra);
        v
    };
    match (method, path) {
        ("put", "/api/v1/setpoint") => with(
            ("200", ok_json("accepted")),
            &body_errors(&["401", "409", "422", "503"]),
        ),
        ("post", "/api/v1/runs") => with(
            ("201", ok_json("run started")),
            &body_errors(&["401", "404", "409", "500"]),
        ),
        ("post", "/api/v1/tune") => with(
            ("200", ok_json("tuning result")),
            &body_errors(&["401", "409", "422", "500"]),
        ),
        ("post", "/api/v1/faults/inject") => with(
            ("200", ok_json("injected")),
            &body_errors(&["401", "409", "422", "503"]),
        ),
        ("post", "/api/v1/runs/current/stop")
        | ("post", "/api/v1/estop/reset")
        | ("post", "/api/v1/faults/reset")
        | ("post", "/api/v1/quad/tare") => with(("200", ok_json("done")), &["401", "409"]),
        ("post", "/api/v1/estop") => with(("200", ok_json("latched (idempotent; answered in every state)")), &[]),
        ("get", "/api/v1/stream") => json!({
            "200": {"description": "event stream of `telemetry` events", "content": {"text/event-stream": {"schema": {"type": "string"}}}},
            "400": err, "422": err}),
        ("get", "/api/v1/recordings/{file}") => {
            let mut r = with(
                (
                    "200",
                    json!({"description": "the MCAP file", "content": {"application/octet-stream": {"schema": {"type": "string", "format": "binary"}}}}),
                ),
                &["403", "404", "409", "422", "500"],
            );
            r["404"]["description"] = json!("no such recording in the data folder");
            r
        }
        ("get", "/api/v1/metrics") => {
            json!({"200": {"description": "Prometheus text", "content": {"text/plain": {"schema": {"type": "string"}}}}})
        }
        _ => json!({"200": ok_json("ok")}),
    }
}

fn body(bodies: &Bodies, method: &str, path: &str) -> Option<Value> {
    let (spec, required) = match (method, path) {
        ("put", "/api/v1/setpoint") => (&bodies.setpoint, true),
        ("post", "/api/v1/runs") => (&bodies.runs, true),
        // An empty body is `{}`: every setting from `[tune]`.
        ("post", "/api/v1/tune") => (&bodies.tune, false),
        ("post", "/api/v1/faults/inject") => (&bodies.inject, true),
        _ => return None,
    };
    Some(json!({"required": required, "content": {"application/json": {"schema": spec.schema()}}}))
}

/// The document, with the body specs (and so the limits) in force.
pub fn document(bodies: &Bodies) -> Value {
    let mut paths = serde_json::Map::new();
    for &(method, path, guarded, summary) in ROUTES {
        let mut op = json!({"summary": summary, "operationId": format!("{method}_{}", path.trim_start_matches("/api/v1/").replace(['/', '.'], "_")), "responses": responses(method, path)});
        if guarded {
            op["security"] = json!([{"bearer": []}]);
            op["responses"]["401"] = json!({"description": "no or wrong bearer token",
                "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}});
        }
        if let Some(b) = body(bodies, method, path) {
            op["requestBody"] = b;
        }
        if path == "/api/v1/stream" {
            op["parameters"] = json!([{"name": "decimation", "in": "query", "required": false,
                "schema": {"type": "integer", "minimum": 1, "maximum": crate::run::status::MAX_DECIMATION, "default": 10},
                "description": "one event per this many 10 ms status snapshots"}]);
        }
        if path == "/api/v1/recordings/{file}" {
            op["parameters"] = json!([{"name": "file", "in": "path", "required": true,
                "schema": {"type": "string", "pattern": RECORDING_NAME_PATTERN, "maxLength": 255},
                "description": "a recording's plain file name in the data folder, e.g. run-20261217-101500-dkb-500.mcap"}]);
        }
        let entry = paths.entry(path.to_string()).or_insert_with(|| json!({}));
        entry[method] = op;
    }
    json!({
        "openapi": "3.1.0",
        "info": {"title": "kneerig", "version": env!("CARGO_PKG_VERSION"),
                 "description": "HTTP API of the knee rig's quadriceps force controller. Request bodies are JSON \
                     objects (`application/json`, else 415) of at most http.max_body_bytes (else 413), sent \
                     within http.body_timeout_ms (else 408); every error has the Error shape."},
        "paths": paths,
        "components": {
            "schemas": {"Error": error_schema()},
            "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer"}}
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc() -> Value {
        let cfg = crate::config::Config::default();
        document(&Bodies::for_config(&cfg, &["dkb-500".to_string()]))
    }

    /// The documented file-name pattern and the download's own check take
    /// the same characters, first and later.
    #[test]
    fn the_recording_name_pattern_is_the_downloads_check() {
        use crate::server::web::download::plain_name;
        let class = |i: usize| {
            let p = RECORDING_NAME_PATTERN;
            let open = p.match_indices('[').nth(i).unwrap().0;
            let close = open + p[open..].find(']').unwrap();
            let set = &p[open + 1..close];
            move |c: char| {
                (set.contains("A-Z") && c.is_ascii_uppercase())
                    || (set.contains("a-z") && c.is_ascii_lowercase())
                    || (set.contains("0-9") && c.is_ascii_digit())
                    || set.replace("A-Z", "").replace("a-z", "").replace("0-9", "").contains(c)
            }
        };
        let (first, rest) = (class(0), class(1));
        for c in (32u8..127).map(char::from) {
            assert_eq!(plain_name(&format!("{c}a.mcap")), first(c), "first character {c:?}");
            assert_eq!(plain_name(&format!("a{c}.mcap")), rest(c), "later character {c:?}");
        }
        assert!(!plain_name(".mcap") && !plain_name("a.mcapx") && plain_name("a.mcap"));
    }

    #[test]
    fn every_route_is_documented_once() {
        let d = doc();
        let mut n = 0;
        for (path, item) in d["paths"].as_object().unwrap() {
            for (method, op) in item.as_object().unwrap() {
                assert!(ROUTES.iter().any(|r| r.0 == method && r.1 == path), "{method} {path}");
                assert!(op["responses"].is_object());
                n += 1;
            }
        }
        assert_eq!(n, ROUTES.len());
    }

    #[test]
    fn the_config_limits_and_enums_are_in_the_document() {
        let d = doc();
        let cfg = crate::config::Config::default();
        let sp = &d["paths"]["/api/v1/setpoint"]["put"]["requestBody"]["content"]["application/json"]["schema"];
        assert_eq!(sp["properties"]["quad_force_n"]["maximum"], cfg.limits.quad_max_n);
        assert_eq!(sp["properties"]["quad_force_n"]["minimum"], cfg.limits.quad_min_n);
        let tune = &d["paths"]["/api/v1/tune"]["post"]["requestBody"]["content"]["application/json"]["schema"];
        assert_eq!(tune["properties"]["rule"]["enum"].as_array().unwrap().len(), 6);
        assert!(tune["properties"]["out"]["maxLength"].is_number());
        let runs = &d["paths"]["/api/v1/runs"]["post"]["requestBody"]["content"]["application/json"]["schema"];
        assert_eq!(runs["properties"]["profile"]["enum"], json!(["dkb-500"]));
        // Every rule the server parses is in the enum, and nothing else.
        for r in tune["properties"]["rule"]["enum"].as_array().unwrap() {
            serde_json::from_value::<crate::tune::rules::Rule>(r.clone()).unwrap();
        }
    }
}
