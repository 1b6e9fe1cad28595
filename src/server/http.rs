//! The HTTP API (axum), versioned under `/api/v1`. The server is a function
//! of its listener and a shutdown future, so tests run the real server on an
//! ephemeral port. Handlers never touch a loop directly: they read the
//! latest status snapshot and send bounded, range-checked commands, so
//! nothing a client sends can make the loop miss a deadline.
//!
//! Access: requests that change the rig's state (setpoint, runs, e-stop
//! reset) need `Authorization: Bearer <token>` when a token is configured;
//! the e-stop itself and every read are open. The OpenAPI document at
//! `/api/v1/openapi.json` describes exactly these routes.

use crate::run::runner::LoopCommand;
use crate::run::status::status_json;
use crate::server::api_bodies::Bodies;
use crate::server::listen::{ConnCounters, ConnLimits};
use crate::server::runs::{RunError, RunManager};
use crate::server::validate::BodyLimits;
use axum::Router;
use axum::body::Bytes;
use axum::extract::{Query, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post, put};
use serde::Deserialize;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::convert::Infallible;
use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use tokio::net::TcpListener;

/// Interval of the status snapshots the stream decimates (the loop
/// publishes status every 10 ticks, 10 ms at 1 kHz).
const STREAM_BASE: Duration = Duration::from_millis(10);
pub use crate::run::status::MAX_DECIMATION;

/// Shared state of the handlers.
#[derive(Clone)]
pub struct ApiState {
    mgr: Arc<RunManager>,
    token: Option<Arc<str>>,
    /// What each JSON body may hold, from the config in force; the
    /// document prints the same specs.
    bodies: Arc<Bodies>,
    /// Size and time a body may take (`[http]`).
    body_limits: BodyLimits,
    /// What the accept loop did (shown in `/metrics`).
    conns: Arc<ConnCounters>,
}

impl ApiState {
    /// State over the run manager; `token` guards state changes. The
    /// setpoint range comes from the manager's config (`[limits]`), as do
    /// every other body range and the body limits.
    pub fn new(mgr: Arc<RunManager>, token: Option<String>) -> Self {
        let cfg = &mgr.config().config;
        let bodies = Arc::new(Bodies::for_config(cfg, &mgr.profile_names()));
        let body_limits = BodyLimits {
            max_bytes: cfg.http.max_body_bytes,
            timeout: Duration::from_millis(cfg.http.body_timeout_ms),
        };
        ApiState {
            mgr,
            token: token.map(Arc::from),
            bodies,
            body_limits,
            conns: Arc::new(ConnCounters::default()),
        }
    }

    /// The body specs the handlers check against.
    pub fn bodies(&self) -> &Bodies {
        &self.bodies
    }
}

/// Routes that change the rig's state: each needs the token (when one is
/// configured) and has its body read by the body guard first. Add a new
/// state-changing route here.
fn guarded_routes() -> Router<ApiState> {
    Router::new()
        .route("/api/v1/setpoint", put(put_setpoint))
        .route("/api/v1/runs", post(post_runs))
        .route("/api/v1/runs/current/stop", post(stop_run))
        .route("/api/v1/estop/reset", post(estop_reset))
        .route("/api/v1/tune", post(post_tune))
        .route("/api/v1/faults/reset", post(faults_reset))
        .route("/api/v1/faults/inject", post(faults_inject))
        .route("/api/v1/quad/tare", post(quad_tare))
}

/// Routes open to every client (reads). Add a new read route here.
fn open_routes() -> Router<ApiState> {
    Router::new()
        .route("/api/v1/status", get(get_status))
        .route("/api/v1/config", get(get_config))
        .route("/api/v1/runs", get(get_runs))
        .route("/api/v1/stream", get(stream))
        .route("/api/v1/metrics", get(metrics))
        .route("/api/v1/openapi.json", get(openapi_json))
}

/// The e-stop: outside every guard (no token, no body read, no size or
/// media-type check), so nothing a client sends can keep it from latching.
fn estop_routes() -> Router<ApiState> {
    Router::new().route("/api/v1/estop", post(estop))
}

/// The API's routes.
pub fn router(state: ApiState) -> Router {
    let guard = middleware::from_fn_with_state(state.body_limits, crate::server::validate::guard_body);
    // Layers added later run first: the token is checked before the body
    // is read.
    let guarded = guarded_routes()
        .route_layer(guard.clone())
        .route_layer(middleware::from_fn_with_state(state.clone(), require_token));
    Router::new()
        .merge(open_routes().route_layer(guard))
        .merge(guarded)
        .merge(crate::server::web::router(crate::server::web::WebState {
            mgr: state.mgr.clone(),
            token: state.token.clone(),
        }))
        .merge(estop_routes())
        .fallback(not_found)
        .with_state(state)
}

/// The routes of the reserved connection share ([`crate::server::listen`]): the
/// e-stop and the status only; anything else is 503.
pub fn reserved_router(state: ApiState) -> Router {
    Router::new()
        .route("/api/v1/status", get(get_status))
        .merge(estop_routes())
        .fallback(|| async {
            error(
                StatusCode::SERVICE_UNAVAILABLE,
                json!({"error": "every connection is busy; only POST /api/v1/estop and GET /api/v1/status are served now"}),
            )
        })
        .with_state(state)
}

async fn not_found(req: Request) -> Response {
    error(
        StatusCode::NOT_FOUND,
        json!({"error": format!("no route {} {}; see /api/v1/openapi.json", req.method(), req.uri().path())}),
    )
}

/// Serve the API on `listener` until `shutdown` completes, within the
/// connection limits of the config's `[http]` (clamped to the open-file
/// limit; see [`crate::server::listen`]).
pub async fn serve(
    listener: TcpListener,
    state: ApiState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let http = &state.mgr.config().config.http;
    let wanted = ConnLimits::from_config(http);
    let limits = match crate::server::fdlimit::nofile() {
        Ok((soft, _)) => {
            let (l, cut) = wanted.clamped(soft);
            if cut {
                tracing::warn!(
                    nofile = soft,
                    max_connections = l.max_connections,
                    reserved = l.reserved,
                    "the open-file limit is too low for http.max_connections + http.reserved_connections; bound lowered"
                );
            }
            l
        }
        Err(e) => {
            tracing::warn!(error = %e, "could not read the open-file limit; the connection bound is as configured");
            wanted
        }
    };
    tracing::info!(
        max_connections = limits.max_connections,
        reserved = limits.reserved,
        header_timeout_ms = limits.header_timeout.as_millis() as u64,
        "http connection limits"
    );
    let counters = state.conns.clone();
    crate::server::listen::serve(
        listener,
        router(state.clone()),
        reserved_router(state),
        limits,
        counters,
        shutdown,
    )
    .await
}

fn error(code: StatusCode, body: Value) -> Response {
    (code, axum::Json(body)).into_response()
}

/// Run blocking work (starting runs, resets, tuning) off the async
/// workers; a panic in it becomes a 500 naming `what`.
async fn blocking<T: Send + 'static>(what: &str, f: impl FnOnce() -> T + Send + 'static) -> Result<T, Response> {
    tokio::task::spawn_blocking(f).await.map_err(|_| {
        error(
            StatusCode::INTERNAL_SERVER_ERROR,
            json!({"error": format!("{what} panicked")}),
        )
    })
}

async fn require_token(State(s): State<ApiState>, headers: HeaderMap, req: Request, next: Next) -> Response {
    if let Some(token) = &s.token
        && crate::server::bearer::given(&headers) != Some(&**token)
    {
        let mut r = error(
            StatusCode::UNAUTHORIZED,
            json!({"error": "this request changes the rig's state and needs `Authorization: Bearer <token>`"}),
        );
        r.headers_mut()
            .insert(header::WWW_AUTHENTICATE, header::HeaderValue::from_static("Bearer"));
        return r;
    }
    next.run(req).await
}

fn status_value(s: &ApiState) -> Value {
    let estop = s.mgr.estop_latched();
    let active = s.mgr.active();
    let mut v = match s.mgr.view() {
        Some(view) => {
            let snap = view.snapshot();
            status_json(
                &snap,
                &view.info,
                view.counters.written.load(Ordering::Relaxed),
                view.counters.errors.load(Ordering::Relaxed),
            )
        }
        None => json!({"state": "idle"}),
    };
    let run_state = v["state"].clone();
    if estop {
        v["state"] = json!("estopped");
    }
    let fault = s.mgr.fault_latched();
    let mut sup = match v.get("supervisor") {
        Some(x) if x.is_object() && active => x.clone(),
        _ => json!({"state": if fault.is_some() { "faulted" } else { "idle" }, "cause": fault, "active": []}),
    };
    if estop {
        sup["state"] = json!("estopped");
    }
    sup["run_state"] = run_state;
    sup["estop_latched"] = json!(estop);
    sup["fault_latched"] = json!(fault.is_some() || sup["state"] == "faulted" || sup["state"] == "holding");
    v["supervisor"] = sup;
    v["daemon"] = json!({"active_run": active, "profiles": s.mgr.profile_names()});
    v
}

async fn get_status(State(s): State<ApiState>) -> Response {
    axum::Json(status_value(&s)).into_response()
}

async fn get_config(State(s): State<ApiState>) -> Response {
    let cfg = s.mgr.config();
    let mut c = serde_json::to_value(&cfg.config).unwrap_or(Value::Null);
    if c["http"]["token"].is_string() {
        c["http"]["token"] = json!("<redacted>");
    }
    axum::Json(json!({"path": cfg.path.display().to_string(), "config": c, "profiles": s.mgr.profile_names()}))
        .into_response()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SetpointBody {
    quad_force_n: f64,
}

async fn put_setpoint(State(s): State<ApiState>, body: Bytes) -> Response {
    // The range (limits.quad_min_n–limits.quad_max_n) is the spec's.
    let req: SetpointBody = match s
        .bodies
        .setpoint
        .parse(&body, r#"PUT /api/v1/setpoint body {"quad_force_n": number}"#)
    {
        Ok(r) => r,
        Err(e) => return e.into_response(),
    };
    let f = req.quad_force_n;
    let Some(view) = s.mgr.view().filter(|_| s.mgr.active()) else {
        return error(
            StatusCode::CONFLICT,
            json!({"error": "no run is active", "state": "idle"}),
        );
    };
    let state = view.snapshot().state;
    if view.info.mode != "manual" || state.is_terminal() || state == crate::control::sequencer::RunState::Holding {
        return error(
            StatusCode::CONFLICT,
            json!({
                "error": format!(
                    "setpoint is driven by the {} (state {}); PUT /api/v1/setpoint needs a manual-mode run",
                    if view.info.mode == "manual" { "run's end" } else { "profile" },
                    state.name()
                ),
                "mode": view.info.mode,
                "state": state.name(),
            }),
        );
    }
    match view.commands.try_send(LoopCommand::SetSetpoint(f)) {
        Ok(()) => (StatusCode::OK, axum::Json(json!({"accepted": true, "quad_force_n": f}))).into_response(),
        Err(_) => error(
            StatusCode::SERVICE_UNAVAILABLE,
            json!({"error": "loop command queue is full; retry"}),
        ),
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunBody {
    profile: String,
}

fn run_error(e: RunError) -> Response {
    let code = match &e {
        RunError::Busy(_)
        | RunError::EStopLatched
        | RunError::NoRun
        | RunError::FaultLatched(_)
        | RunError::FaultPersists { .. }
        | RunError::NotSim(_)
        | RunError::FaultTableFull { .. }
        | RunError::DriveEnabled => StatusCode::CONFLICT,
        RunError::CommandsFull => StatusCode::SERVICE_UNAVAILABLE,
        RunError::UnknownProfile { .. } => StatusCode::NOT_FOUND,
        RunError::Daemon(_) => StatusCode::INTERNAL_SERVER_ERROR,
    };
    let mut body = json!({"error": e.to_string()});
    if let RunError::FaultPersists { cause, active } = &e {
        body["cause"] = json!(cause);
        body["active"] = json!(active);
    }
    if let RunError::UnknownProfile { available, .. } = &e {
        body["field"] = json!("profile");
        body["available"] = json!(available);
    }
    error(code, body)
}

async fn post_runs(State(s): State<ApiState>, body: Bytes) -> Response {
    let req: RunBody = match s
        .bodies
        .runs
        .parse(&body, r#"POST /api/v1/runs body {"profile": name}"#)
    {
        Ok(r) => r,
        Err(e) => return e.into_response(),
    };
    let mgr = s.mgr.clone();
    match blocking("starting the run", move || mgr.start(Some(&req.profile))).await {
        Ok(Ok(info)) => (StatusCode::CREATED, axum::Json(json!({"run": info}))).into_response(),
        Ok(Err(e)) => run_error(e),
        Err(resp) => resp,
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TuneBody {
    flexion_deg: Option<f64>,
    preload_n: Option<f64>,
    method: Option<crate::config::tune::Method>,
    rule: Option<crate::tune::rules::Rule>,
    /// One plain file name (checked by the spec: no separators, no NUL,
    /// at most [`crate::server::api_bodies::MAX_FILE_NAME`] characters) under
    /// `<data_dir>/tuning/`.
    out: Option<String>,
}

async fn post_tune(State(s): State<ApiState>, body: Bytes) -> Response {
    // The whole body is checked before the experiment starts.
    let body: &[u8] = if body.is_empty() { b"{}" } else { &body };
    let req: TuneBody = match s.bodies.tune.parse(
        body,
        "POST /api/v1/tune body {flexion_deg?, preload_n?, method?, rule?, out?}",
    ) {
        Ok(r) => r,
        Err(e) => return e.into_response(),
    };
    let mgr = s.mgr.clone();
    let result = blocking("tuning", move || {
        let _guard = match mgr.begin_tuning() {
            Ok(g) => g,
            Err(e) => return Err(run_error(e)),
        };
        let treq = crate::tune::TuneRequest {
            flexion_deg: req.flexion_deg,
            preload_n: req.preload_n,
            method: req.method,
            rule: req.rule,
            clock: None,
            seed: mgr.overrides().seed,
            step_report: true,
            // An e-stop during the experiment aborts it, actuator off.
            estop: Some(mgr.estop_latch()),
        };
        let cfg = mgr.config();
        // Every setting the request overrides, checked against the rest of
        // `[tune]` before the rig moves.
        crate::tune::settings_for(cfg, &treq).map_err(|e| {
            error(
                StatusCode::UNPROCESSABLE_ENTITY,
                json!({"error": format!("tuning refused: {e}")}),
            )
        })?;
        let tuned = crate::tune::run_tuning(cfg, &treq).map_err(|e| {
            let code = if matches!(e, crate::tune::TuneError::Invalid { .. }) {
                StatusCode::UNPROCESSABLE_ENTITY
            } else {
                StatusCode::CONFLICT
            };
            error(code, json!({"error": format!("tuning failed: {e}")}))
        })?;
        let written = match &req.out {
            Some(name) => {
                let dir = mgr
                    .overrides()
                    .data_dir
                    .clone()
                    .unwrap_or(cfg.config.recording.data_dir.clone());
                let path = dir.join("tuning").join(name);
                tuned
                    .write(&path)
                    .map_err(|e| error(StatusCode::INTERNAL_SERVER_ERROR, json!({"error": e.to_string()})))?;
                Some(path.display().to_string())
            }
            None => None,
        };
        Ok((tuned, written))
    })
    .await;
    match result {
        Ok(Ok((tuned, written))) => axum::Json(json!({"result": tuned, "written": written})).into_response(),
        Ok(Err(resp)) | Err(resp) => resp,
    }
}

async fn get_runs(State(s): State<ApiState>) -> Response {
    let (current, runs) = s.mgr.runs();
    axum::Json(json!({"current": current, "runs": runs})).into_response()
}

async fn stop_run(State(s): State<ApiState>) -> Response {
    match s.mgr.stop_current() {
        Ok(id) => axum::Json(json!({"stopping": id})).into_response(),
        Err(e) => run_error(e),
    }
}

async fn estop(State(s): State<ApiState>) -> Response {
    let run = s.mgr.estop();
    axum::Json(json!({"estop": true, "run": run})).into_response()
}

async fn estop_reset(State(s): State<ApiState>) -> Response {
    let mgr = s.mgr.clone();
    match blocking("reset", move || mgr.estop_reset()).await {
        Ok(Ok(())) => axum::Json(json!({"estop": false})).into_response(),
        Ok(Err(e)) => run_error(e),
        Err(resp) => resp,
    }
}

async fn faults_reset(State(s): State<ApiState>) -> Response {
    let mgr = s.mgr.clone();
    match blocking("reset", move || mgr.faults_reset()).await {
        Ok(Ok(had)) => axum::Json(json!({"reset": had})).into_response(),
        Ok(Err(e)) => run_error(e),
        Err(resp) => resp,
    }
}

async fn quad_tare(State(s): State<ApiState>) -> Response {
    let mgr = s.mgr.clone();
    match blocking("tare", move || mgr.quad_tare()).await {
        Ok(Ok(run)) => axum::Json(json!({"tare": true, "run": run})).into_response(),
        Ok(Err(e)) => run_error(e),
        Err(resp) => resp,
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InjectBody {
    kind: String,
    #[serde(default)]
    at_s: Option<f64>,
    #[serde(default)]
    duration_s: Option<f64>,
    #[serde(default)]
    magnitude: Option<f64>,
}

async fn faults_inject(State(s): State<ApiState>, body: Bytes) -> Response {
    let kinds: Vec<&str> = sim_backend::FaultKind::ALL.iter().map(|k| k.name()).collect();
    // Per kind: the ranges of at_s, duration_s and magnitude.
    let what = r#"POST /api/v1/faults/inject body {"kind": name, "at_s"?, "duration_s"?, "magnitude"?}"#;
    let req: InjectBody = match s.bodies.inject.parse(&body, what) {
        Ok(r) => r,
        Err(e) => return e.into_response(),
    };
    let Some(kind) = sim_backend::FaultKind::parse(&req.kind) else {
        return error(
            StatusCode::UNPROCESSABLE_ENTITY,
            json!({"error": format!("unknown fault kind {:?}", req.kind), "field": "kind", "available": kinds}),
        );
    };
    // Now, unless a rig time is given.
    let now_s = s.mgr.view().map_or(0.0, |v| v.snapshot().rig_time_us as f64 * 1e-6);
    let spec = sim_backend::FaultSpec {
        kind,
        at_s: req.at_s.unwrap_or(now_s),
        duration_s: req.duration_s,
        magnitude: req.magnitude,
    };
    if let Err(sim_backend::ParamError::OutOfRange { key, value, reason }) = spec.validate() {
        let field = key.rsplit('.').next().unwrap_or(key);
        return error(
            StatusCode::UNPROCESSABLE_ENTITY,
            json!({"error": format!("{field} = {value}: {reason}"), "field": field}),
        );
    }
    match s.mgr.inject(spec) {
        Ok(run) => axum::Json(json!({"injected": spec, "run": run})).into_response(),
        Err(e) => run_error(e),
    }
}

/// The telemetry of one stream event.
fn telemetry(s: &ApiState) -> Value {
    let Some(view) = s.mgr.view() else {
        return json!({"state": "idle"});
    };
    let st = view.snapshot();
    json!({
        "rig_time_s": st.rig_time_us as f64 * 1e-6,
        "state": if s.mgr.estop_latched() { "estopped" } else { st.state.name() },
        "setpoint_n": st.setpoint_n,
        "measured_n": st.measured_n,
        "command_mm_s": st.command_mm_s,
        "flexion_deg": st.flexion_deg,
        "pf_force_n": st.pf_force_n,
        "phase": st.phase,
        "overruns": st.overruns,
    })
}

async fn stream(State(s): State<ApiState>, Query(q): Query<HashMap<String, String>>) -> Response {
    if let Some(k) = q.keys().find(|k| k.as_str() != "decimation") {
        return error(
            StatusCode::BAD_REQUEST,
            json!({"error": format!("unknown query parameter {k:?}"), "field": k}),
        );
    }
    let decimation = match q.get("decimation").map(|v| v.parse::<u32>()) {
        None => 10,
        Some(Ok(d)) if (1..=MAX_DECIMATION).contains(&d) => d,
        Some(_) => {
            return error(
                StatusCode::UNPROCESSABLE_ENTITY,
                json!({"error": format!("decimation must be an integer 1–{MAX_DECIMATION}"), "field": "decimation",
                       "min": 1, "max": MAX_DECIMATION}),
            );
        }
    };
    let period = STREAM_BASE * decimation;
    let events = futures_util::stream::unfold((s, tokio::time::interval(period)), |(s, mut tick)| async move {
        tick.tick().await;
        let ev = Event::default()
            .event("telemetry")
            .json_data(telemetry(&s))
            .unwrap_or_default();
        Some((Ok::<_, Infallible>(ev), (s, tick)))
    });
    Sse::new(events).keep_alive(KeepAlive::default()).into_response()
}

async fn metrics(State(s): State<ApiState>) -> Response {
    let mut out = String::new();
    let mut metric = |name: &str, kind: &str, help: &str, value: f64| {
        out.push_str(&format!("# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}\n"));
    };
    let view = s.mgr.view();
    let snap = view.as_ref().map(|v| v.snapshot()).unwrap_or_default();
    let (written, errors) = view.as_ref().map_or((0, 0), |v| {
        (
            v.counters.written.load(Ordering::Relaxed),
            v.counters.errors.load(Ordering::Relaxed),
        )
    });
    metric(
        "kneerig_loop_ticks_total",
        "counter",
        "Control loop ticks.",
        snap.ticks as f64,
    );
    metric(
        "kneerig_loop_overruns_total",
        "counter",
        "Loop deadlines missed.",
        snap.overruns as f64,
    );
    metric(
        "kneerig_loop_busy_max_seconds",
        "gauge",
        "Longest loop body.",
        snap.max_busy_ns as f64 * 1e-9,
    );
    metric(
        "kneerig_quad_setpoint_newtons",
        "gauge",
        "Quadriceps setpoint.",
        snap.setpoint_n,
    );
    metric(
        "kneerig_quad_measured_newtons",
        "gauge",
        "Measured quadriceps force.",
        snap.measured_n,
    );
    metric(
        "kneerig_quad_error_newtons",
        "gauge",
        "Setpoint minus measured.",
        snap.setpoint_n - snap.measured_n,
    );
    metric(
        "kneerig_quad_tracking_rmse_newtons",
        "gauge",
        "Tracking RMSE of the run so far.",
        snap.tracking.rmse_n(),
    );
    metric(
        "kneerig_vivo_missing_steps_total",
        "counter",
        "VIVO steps that never arrived.",
        snap.missing_steps as f64,
    );
    metric(
        "kneerig_vivo_late_steps_total",
        "counter",
        "Late VIVO step episodes.",
        snap.late_steps as f64,
    );
    metric(
        "kneerig_link_errors_total",
        "counter",
        "Device link errors (damaged or lost frames; 0 without device links).",
        snap.link.map_or(0, |l| l.errors()) as f64,
    );
    let conns = &s.conns;
    for (name, kind, help, v) in [
        (
            "kneerig_http_connections_accepted_total",
            "counter",
            "Connections accepted into the full share.",
            conns.accepted.load(Ordering::Relaxed) as f64,
        ),
        (
            "kneerig_http_connections_reserved_total",
            "counter",
            "Connections served from the reserved share (e-stop and status only).",
            conns.reserved.load(Ordering::Relaxed) as f64,
        ),
        (
            "kneerig_http_connections_evicted_total",
            "counter",
            "Idle connections closed to make room (http.max_connections reached).",
            conns.evicted.load(Ordering::Relaxed) as f64,
        ),
        (
            "kneerig_http_connections_refused_total",
            "counter",
            "Connections closed at once: both shares busy.",
            conns.refused.load(Ordering::Relaxed) as f64,
        ),
        (
            "kneerig_http_accept_errors_total",
            "counter",
            "Accept errors (e.g. EMFILE).",
            conns.accept_errors.load(Ordering::Relaxed) as f64,
        ),
        (
            "kneerig_http_connections_open",
            "gauge",
            "Connections open now.",
            conns.open.load(Ordering::Relaxed) as f64,
        ),
    ] {
        metric(name, kind, help, v);
    }
    if let Some(c) = snap.link.map(|l| l.clocks) {
        for (link, k) in [("daq", c.daq), ("tracker", c.tracker)] {
            let e = k.estimate;
            metric(
                &format!("kneerig_clock_{link}_offset_us"),
                "gauge",
                "Device clock minus loop clock (µs).",
                e.offset_us,
            );
            metric(
                &format!("kneerig_clock_{link}_drift_ppm"),
                "gauge",
                "Device clock rate error against the loop's (ppm).",
                e.drift_ppm,
            );
            metric(
                &format!("kneerig_clock_{link}_jitter_us"),
                "gauge",
                "Residual jitter of the device's samples over the clock fit (µs).",
                e.jitter_us,
            );
            metric(
                &format!("kneerig_clock_{link}_steps_total"),
                "counter",
                "Steps of the device clock against the loop's, each restarting its fit.",
                e.steps as f64,
            );
        }
    }
    metric(
        "kneerig_recorder_queue_depth",
        "gauge",
        "Records queued, not yet written.",
        snap.records_pushed.saturating_sub(written) as f64,
    );
    metric(
        "kneerig_recorder_dropped_total",
        "counter",
        "Records dropped (queue full).",
        snap.records_dropped as f64,
    );
    metric(
        "kneerig_recorder_written_total",
        "counter",
        "Messages written to the recording.",
        written as f64,
    );
    metric(
        "kneerig_recorder_errors_total",
        "counter",
        "Recording write errors.",
        errors as f64,
    );
    metric(
        "kneerig_supervisor_faults_total",
        "counter",
        "Faults the supervisor detected in the current run.",
        snap.supervisor.faults as f64,
    );
    metric(
        "kneerig_supervisor_latched",
        "gauge",
        "1 while a fault or the e-stop is latched.",
        (snap.supervisor.state.latched() || s.mgr.fault_latched().is_some()) as u8 as f64,
    );
    metric(
        "kneerig_estop_latched",
        "gauge",
        "1 while the e-stop is latched.",
        s.mgr.estop_latched() as u8 as f64,
    );
    out.push_str("# HELP kneerig_loop_latency_seconds Wake-up latency of the loop thread.\n");
    out.push_str("# TYPE kneerig_loop_latency_seconds histogram\n");
    let mut cum = 0u64;
    let mut last_edge = 0.0;
    for (edge_us, count) in snap.latency.buckets() {
        cum += count as u64;
        if edge_us.is_finite()
            && (count > 0 || (edge_us as u64).is_multiple_of(100) || edge_us < 10.0)
            && edge_us > last_edge
        {
            out.push_str(&format!(
                "kneerig_loop_latency_seconds_bucket{{le=\"{}\"}} {cum}\n",
                edge_us * 1e-6
            ));
            last_edge = edge_us;
        }
    }
    let s_sum = snap.latency.summary();
    out.push_str(&format!(
        "kneerig_loop_latency_seconds_bucket{{le=\"+Inf\"}} {}\n",
        s_sum.count
    ));
    out.push_str(&format!("kneerig_loop_latency_seconds_sum {}\n", snap.latency.sum_s()));
    out.push_str(&format!("kneerig_loop_latency_seconds_count {}\n", s_sum.count));
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out).into_response()
}

async fn openapi_json(State(s): State<ApiState>) -> Response {
    axum::Json(crate::server::openapi::document(&s.bodies)).into_response()
}
