//! The HTTP API (axum), versioned under `/api/v1`. The server is a function
//! of its listener and a shutdown future, so tests run the real server on an
//! ephemeral port. Handlers never touch the loop directly: they read the
//! latest status snapshot and send bounded, range-checked commands.

use crate::config::ControlMode;
use crate::control::runner::LoopCommand;
use crate::recorder::RecorderCounters;
use crate::status::{LoopStatus, StaticStatus, status_json};
use axum::Router;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, put};
use serde::Deserialize;
use serde_json::json;
use std::future::Future;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use tokio::net::TcpListener;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct ApiState {
    inner: Arc<ApiInner>,
}

struct ApiInner {
    status: Mutex<triple_buffer::Output<LoopStatus>>,
    info: Arc<StaticStatus>,
    commands: crossbeam_channel::Sender<LoopCommand>,
    mode: ControlMode,
    quad_min_n: f64,
    quad_max_n: f64,
    recorder: Option<Arc<RecorderCounters>>,
}

impl ApiState {
    /// State over the loop's status output and command channel.
    pub fn new(
        status: triple_buffer::Output<LoopStatus>,
        info: Arc<StaticStatus>,
        commands: crossbeam_channel::Sender<LoopCommand>,
        mode: ControlMode,
        quad_limits_n: (f64, f64),
        recorder: Option<Arc<RecorderCounters>>,
    ) -> Self {
        ApiState {
            inner: Arc::new(ApiInner {
                status: Mutex::new(status),
                info,
                commands,
                mode,
                quad_min_n: quad_limits_n.0,
                quad_max_n: quad_limits_n.1,
                recorder,
            }),
        }
    }

    fn snapshot(&self) -> LoopStatus {
        let mut out = self.inner.status.lock().unwrap_or_else(|e| e.into_inner());
        *out.read()
    }
}

/// The API's routes.
pub fn router(state: ApiState) -> Router {
    Router::new()
        .route("/api/v1/status", get(get_status))
        .route("/api/v1/setpoint", put(put_setpoint))
        .with_state(state)
}

/// Serve the API on `listener` until `shutdown` completes.
pub async fn serve(
    listener: TcpListener,
    state: ApiState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(listener, router(state))
        .with_graceful_shutdown(shutdown)
        .await
}

fn error(code: StatusCode, body: serde_json::Value) -> Response {
    (code, axum::Json(body)).into_response()
}

async fn get_status(State(s): State<ApiState>) -> Response {
    let snap = s.snapshot();
    let (written, errors) = s.inner.recorder.as_ref().map_or((0, 0), |c| {
        (c.written.load(Ordering::Relaxed), c.errors.load(Ordering::Relaxed))
    });
    axum::Json(status_json(&snap, &s.inner.info, written, errors)).into_response()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SetpointBody {
    quad_force_n: f64,
}

async fn put_setpoint(State(s): State<ApiState>, body: Bytes) -> Response {
    let req: SetpointBody = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => {
            return error(
                StatusCode::BAD_REQUEST,
                json!({"error": format!("body must be JSON {{\"quad_force_n\": number}}: {e}"), "field": "quad_force_n"}),
            );
        }
    };
    let f = req.quad_force_n;
    let (lo, hi) = (s.inner.quad_min_n, s.inner.quad_max_n);
    if !f.is_finite() || f < lo || f > hi {
        let limit = if f < lo {
            "limits.quad_min_n"
        } else {
            "limits.quad_max_n"
        };
        return error(
            StatusCode::UNPROCESSABLE_ENTITY,
            json!({
                "error": format!("quad_force_n = {f} is outside [{lo}, {hi}] N ({limit})"),
                "field": "quad_force_n",
                "limit": limit,
                "min": lo,
                "max": hi,
            }),
        );
    }
    let state = s.snapshot().state;
    if s.inner.mode != ControlMode::Manual || state.is_terminal() {
        return error(
            StatusCode::CONFLICT,
            json!({
                "error": format!(
                    "setpoint is driven by the {} (state {}); PUT /api/v1/setpoint needs manual mode",
                    if s.inner.mode == ControlMode::Manual { "run's end" } else { "profile" },
                    state.name()
                ),
                "mode": s.inner.mode.name(),
                "state": state.name(),
            }),
        );
    }
    match s.inner.commands.try_send(LoopCommand::SetSetpoint(f)) {
        Ok(()) => (StatusCode::OK, axum::Json(json!({"accepted": true, "quad_force_n": f}))).into_response(),
        Err(_) => error(
            StatusCode::SERVICE_UNAVAILABLE,
            json!({"error": "loop command queue is full; retry"}),
        ),
    }
}
