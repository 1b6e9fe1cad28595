//! The operator's page, served by the daemon itself at `/`: static files
//! embedded in the binary (no build step, no CDN; uPlot vendored with its
//! licence under `assets/vendor/`), the session endpoint the page asks
//! whether a token is needed and whether the one it holds is right, and the
//! recordings' download endpoint ([`download`]).
//!
//! The page reads the live values from the existing `/api/v1/stream` (one
//! stream per page, decimated) and the slow ones from `/api/v1/status`
//! once a second; every request is answered by the async workers, never by
//! the loop thread, which only publishes snapshots.

pub mod download;

use crate::server::runs::RunManager;
use axum::Router;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde_json::json;
use std::sync::Arc;

/// One embedded file: its path under `/`, content type and bytes.
struct Asset {
    path: &'static str,
    content_type: &'static str,
    bytes: &'static [u8],
}

/// Every file the page loads; nothing else is served under `/`.
const ASSETS: &[Asset] = &[
    Asset {
        path: "/",
        content_type: "text/html; charset=utf-8",
        bytes: include_bytes!("assets/index.html"),
    },
    Asset {
        path: "/app.js",
        content_type: "text/javascript; charset=utf-8",
        bytes: include_bytes!("assets/app.js"),
    },
    Asset {
        path: "/app.css",
        content_type: "text/css; charset=utf-8",
        bytes: include_bytes!("assets/app.css"),
    },
    Asset {
        path: "/vendor/uPlot.iife.min.js",
        content_type: "text/javascript; charset=utf-8",
        bytes: include_bytes!("assets/vendor/uPlot.iife.min.js"),
    },
    Asset {
        path: "/vendor/uPlot.min.css",
        content_type: "text/css; charset=utf-8",
        bytes: include_bytes!("assets/vendor/uPlot.min.css"),
    },
    Asset {
        path: "/vendor/uPlot.LICENSE",
        content_type: "text/plain; charset=utf-8",
        bytes: include_bytes!("assets/vendor/uPlot.LICENSE"),
    },
    Asset {
        path: "/favicon.svg",
        content_type: "image/svg+xml",
        bytes: include_bytes!("assets/favicon.svg"),
    },
];

/// What the page's routes share.
#[derive(Clone)]
pub struct WebState {
    /// The daemon's runs (for the recordings' folder and the active run).
    pub mgr: Arc<RunManager>,
    /// The API's bearer token, when one is configured.
    pub token: Option<Arc<str>>,
}

/// The page's routes: the assets at `/`, `GET /api/v1/session` and
/// `GET /api/v1/recordings/{file}`. Merged into the API's router (of any
/// state: this one carries its own).
pub fn router<S: Clone + Send + Sync + 'static>(state: WebState) -> Router<S> {
    let mut r = Router::new();
    for a in ASSETS {
        r = r.route(a.path, get(move || async move { asset(a) }));
    }
    r.route("/api/v1/session", get(session))
        .route("/api/v1/recordings/{file}", get(download::recording))
        .with_state(state)
}

/// An embedded file. The page's own files are never cached, so a daemon
/// upgraded in the lab serves its new page at the next reload.
fn asset(a: &'static Asset) -> Response {
    let mut r = (StatusCode::OK, a.bytes).into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(a.content_type));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    // The page loads only what the daemon serves.
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'self'; img-src 'self' data:; style-src 'self' 'unsafe-inline'; connect-src 'self'",
        ),
    );
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    r
}

/// `GET /api/v1/session`: `token_required` (a token is configured) and
/// `authorized` (the request's bearer token is right, or none is needed).
/// The page enables its state-changing buttons only when `authorized`.
async fn session(axum::extract::State(s): axum::extract::State<WebState>, headers: HeaderMap) -> Response {
    axum::Json(json!({
        "token_required": s.token.is_some(),
        "authorized": crate::server::bearer::authorized(s.token.as_deref(), &headers),
    }))
    .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assets_are_embedded_and_load_nothing_from_outside() {
        for a in ASSETS {
            assert!(!a.bytes.is_empty(), "{} is empty", a.path);
            // The vendored library is as published; the icon's only URL is
            // its XML namespace, which loads nothing.
            if a.path.starts_with("/vendor/") || a.content_type.starts_with("image/") {
                continue;
            }
            let text = std::str::from_utf8(a.bytes).unwrap();
            for bad in ["http://", "https://", "//cdn", "@import"] {
                assert!(!text.contains(bad), "{} contains {bad:?}", a.path);
            }
        }
        let index = std::str::from_utf8(ASSETS[0].bytes).unwrap();
        for a in &ASSETS[1..] {
            if a.path.ends_with(".js") || a.path.ends_with(".css") {
                assert!(index.contains(a.path), "index.html does not load {}", a.path);
            }
        }
    }

    /// Every message path of the Foxglove layout names a recorded channel
    /// and a field of its schema, so the layout opens a recording with
    /// every plot filled.
    #[test]
    fn foxglove_layout_paths_exist_in_the_recordings() {
        let layout: serde_json::Value =
            serde_json::from_str(include_str!("../../../deploy/foxglove/kneerig.json")).unwrap();
        let mut paths = Vec::new();
        for (id, cfg) in layout["configById"].as_object().unwrap() {
            for p in cfg["paths"].as_array().into_iter().flatten() {
                paths.push((id.clone(), p["value"].as_str().unwrap().to_string()));
            }
            if let Some(t) = cfg["topicPath"].as_str() {
                paths.push((id.clone(), t.to_string()));
            }
        }
        assert!(paths.len() >= 20, "{paths:?}");
        for (id, path) in paths {
            let (topic, schema) = crate::recording::record::CHANNELS
                .iter()
                .filter(|(t, _)| path == *t || path.starts_with(&format!("{t}.")))
                .max_by_key(|(t, _)| t.len())
                .unwrap_or_else(|| panic!("{id}: {path} names no recorded channel"));
            let mut node = crate::recording::record::json_schema(schema);
            for field in path[topic.len()..].split('.').filter(|f| !f.is_empty()) {
                node = node["properties"][field].clone();
                assert!(!node.is_null(), "{id}: {path}: no field {field:?} in {schema}");
            }
        }
        // Every panel the layout tree shows is configured, and vice versa.
        fn leaves(v: &serde_json::Value, out: &mut Vec<String>) {
            match v {
                serde_json::Value::String(s) => out.push(s.clone()),
                serde_json::Value::Object(o) => {
                    for side in ["first", "second"] {
                        leaves(&o[side], out);
                    }
                }
                other => panic!("not a layout node: {other}"),
            }
        }
        let mut shown = Vec::new();
        leaves(&layout["layout"], &mut shown);
        shown.sort();
        let mut configured: Vec<String> = layout["configById"].as_object().unwrap().keys().cloned().collect();
        configured.sort();
        assert_eq!(shown, configured);
    }
}
