//! The OpenAPI 3.1 document of the HTTP API, served at
//! `/api/v1/openapi.json`. [`ROUTES`] lists every route the server routes;
//! tests check the document against it and against the running server.

use serde_json::{Value, json};

/// Every route: method, path, whether it needs the bearer token, summary.
pub const ROUTES: &[(&str, &str, bool, &str)] = &[
    (
        "get",
        "/api/v1/status",
        false,
        "Daemon, run, loop, VIVO, links, hardware bring-up, recording and supervisor status",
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
        "Stop the active run (actuator disabled at once)",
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
    ("get", "/api/v1/openapi.json", false, "This document"),
];

fn error_schema() -> Value {
    json!({"type": "object", "required": ["error"], "properties": {
        "error": {"type": "string"}, "field": {"type": "string"}, "limit": {"type": "string"},
        "min": {"type": "number"}, "max": {"type": "number"}}})
}

fn responses(method: &str, path: &str) -> Value {
    let err = json!({"description": "error", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}});
    let ok_json = |d: &str| json!({"description": d, "content": {"application/json": {"schema": {"type": "object"}}}});
    match (method, path) {
        ("put", "/api/v1/setpoint") => {
            json!({"200": ok_json("accepted"), "400": err, "401": err, "409": err, "422": err, "503": err})
        }
        ("post", "/api/v1/runs") => {
            json!({"201": ok_json("run started"), "400": err, "401": err, "404": err, "409": err})
        }
        ("post", "/api/v1/tune") => {
            json!({"200": ok_json("tuning result"), "400": err, "401": err, "409": err, "422": err, "500": err})
        }
        ("post", "/api/v1/faults/inject") => {
            json!({"200": ok_json("injected"), "400": err, "401": err, "409": err, "422": err})
        }
        ("post", "/api/v1/runs/current/stop")
        | ("post", "/api/v1/estop/reset")
        | ("post", "/api/v1/faults/reset")
        | ("post", "/api/v1/quad/tare") => {
            json!({"200": ok_json("done"), "401": err, "409": err})
        }
        ("get", "/api/v1/stream") => json!({
            "200": {"description": "event stream of `telemetry` events", "content": {"text/event-stream": {"schema": {"type": "string"}}}},
            "400": err, "422": err}),
        ("get", "/api/v1/metrics") => {
            json!({"200": {"description": "Prometheus text", "content": {"text/plain": {"schema": {"type": "string"}}}}})
        }
        _ => json!({"200": ok_json("ok")}),
    }
}

fn body(method: &str, path: &str) -> Option<Value> {
    let schema = match (method, path) {
        ("put", "/api/v1/setpoint") => {
            json!({"type": "object", "required": ["quad_force_n"], "additionalProperties": false,
            "properties": {"quad_force_n": {"type": "number", "description": "N, within limits.quad_min_n..limits.quad_max_n"}}})
        }
        ("post", "/api/v1/runs") => json!({"type": "object", "required": ["profile"], "additionalProperties": false,
            "properties": {"profile": {"type": "string", "description": "name of a configured profile"}}}),
        ("post", "/api/v1/tune") => json!({"type": "object", "additionalProperties": false, "properties": {
            "flexion_deg": {"type": "number"}, "preload_n": {"type": "number"},
            "method": {"type": "string", "enum": ["relay", "ultimate"]},
            "rule": {"type": "string"},
            "out": {"type": "string", "description": "file name under <data_dir>/tuning/"}}}),
        ("post", "/api/v1/faults/inject") => {
            json!({"type": "object", "required": ["kind"], "additionalProperties": false,
            "properties": {
                "kind": {"type": "string", "enum": sim_backend::FaultKind::ALL.map(|k| k.name())},
                "at_s": {"type": "number", "minimum": 0, "description": "rig time the fault starts (s); now when absent"},
                "duration_s": {"type": "number", "exclusiveMinimum": 0, "description": "to the end of the run when absent"},
                "magnitude": {"type": "number", "description": "unit per kind (see docs/faults.md)"}}})
        }
        _ => return None,
    };
    Some(json!({"required": true, "content": {"application/json": {"schema": schema}}}))
}

/// The document.
pub fn document() -> Value {
    let mut paths = serde_json::Map::new();
    for &(method, path, guarded, summary) in ROUTES {
        let mut op = json!({"summary": summary, "operationId": format!("{method}_{}", path.trim_start_matches("/api/v1/").replace(['/', '.'], "_")), "responses": responses(method, path)});
        if guarded {
            op["security"] = json!([{"bearer": []}]);
        }
        if let Some(b) = body(method, path) {
            op["requestBody"] = b;
        }
        if path == "/api/v1/stream" {
            op["parameters"] = json!([{"name": "decimation", "in": "query", "required": false,
                "schema": {"type": "integer", "minimum": 1, "maximum": crate::status::MAX_DECIMATION, "default": 10},
                "description": "one event per this many 10 ms status snapshots"}]);
        }
        let entry = paths.entry(path.to_string()).or_insert_with(|| json!({}));
        entry[method] = op;
    }
    json!({
        "openapi": "3.1.0",
        "info": {"title": "kneerig", "version": env!("CARGO_PKG_VERSION"),
                 "description": "HTTP API of the knee rig's quadriceps force controller."},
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

    #[test]
    fn every_route_is_documented_once() {
        let d = document();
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
}
