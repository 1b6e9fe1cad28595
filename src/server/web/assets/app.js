// The operator's page. One live stream (/api/v1/stream, decimated) feeds
// the plots; /api/v1/status once a second and /api/v1/runs every five feed
// the rest. Every request goes to the daemon that served this page.
"use strict";

const STREAM_URL = "/api/v1/stream?decimation=5"; // 20 events/s
const STATUS_MS = 1000;
const RUNS_MS = 5000;
const TOKEN_KEY = "kneerig.token";

const $ = (id) => document.getElementById(id);
const fmt = (v, d = 1) => (typeof v === "number" && isFinite(v) ? v.toFixed(d) : "—");

const page = {
  token: sessionStorage.getItem(TOKEN_KEY) || "",
  tokenRequired: false,
  authorized: false,
  limits: null,
  mode: null,
  status: null,
  faults: [], // {run, detected, cause, reaction, safe}
  runId: null,
};

// ---- messages -----------------------------------------------------------

function say(text, isError, where) {
  const el = where ? $(where) : $("message");
  el.textContent = text;
  el.classList.toggle("error", !!isError && !where);
  el.classList.toggle("ok", !isError && !!where);
}

// ---- the API ------------------------------------------------------------

// A request to the daemon: {ok, status, body}. The bearer token goes with
// every request once entered; the e-stop is sent without it on purpose.
async function api(method, path, body, opts = {}) {
  const headers = {};
  if (page.token && !opts.noToken) headers["Authorization"] = "Bearer " + page.token;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  try {
    const r = await fetch(path, {
      method,
      headers,
      body: body === undefined ? undefined : JSON.stringify(body),
      cache: "no-store",
      keepalive: !!opts.keepalive,
    });
    const text = await r.text();
    let json;
    try { json = JSON.parse(text); } catch (_) { json = { error: text }; }
    return { ok: r.ok, status: r.status, body: json };
  } catch (e) {
    return { ok: false, status: 0, body: { error: "the daemon did not answer: " + e.message } };
  }
}

// An answer that is not 2xx, as the operator should read it.
function explain(r) {
  const b = r.body || {};
  let text = (r.status ? r.status + ": " : "") + (b.error || "request failed");
  if (b.cause) text += " (cause: " + b.cause + ")";
  if (b.active && b.active.length) text += " [active: " + b.active.join(", ") + "]";
  return text;
}

async function act(what, method, path, body, where) {
  const r = await api(method, path, body);
  if (r.ok) say(what + ": done", false, where);
  else say(what + " refused — " + explain(r), true, where);
  pollStatus();
  pollRuns();
  return r;
}

// ---- access -------------------------------------------------------------

function applyAccess() {
  const allowed = page.authorized;
  document.querySelectorAll("button.guarded").forEach((b) => { b.disabled = !allowed; });
  $("setpoint-input").disabled = !allowed;
  $("profile-select").disabled = !allowed;
  const form = $("token-form");
  form.style.display = page.tokenRequired ? "" : "none";
  $("token-status").textContent = page.tokenRequired
    ? (allowed ? "token accepted" : "token needed for control")
    : "";
}

async function checkSession() {
  const r = await api("GET", "/api/v1/session");
  if (!r.ok) return;
  page.tokenRequired = !!r.body.token_required;
  page.authorized = !!r.body.authorized;
  applyAccess();
  return r.body;
}

$("token-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  page.token = $("token-input").value.trim();
  const s = await checkSession();
  if (s && s.authorized) {
    sessionStorage.setItem(TOKEN_KEY, page.token);
    $("token-input").value = "";
    say("token accepted", false);
  } else {
    sessionStorage.removeItem(TOKEN_KEY);
    page.token = "";
    $("token-input").value = "";
    say("that token was refused; the controls stay disabled", true);
  }
});

// ---- controls -----------------------------------------------------------

// Always enabled, never sends the token, and does not depend on the stream.
$("estop").addEventListener("click", async () => {
  const r = await api("POST", "/api/v1/estop", undefined, { noToken: true, keepalive: true });
  if (r.ok) say("E-STOP: actuator disabled, latch set" + (r.body.run ? " (run " + r.body.run + ")" : ""), true);
  else say("E-STOP request failed — " + explain(r) + " — use the hardware e-stop", true);
  pollStatus();
});

$("start-run").addEventListener("click", () =>
  act("start " + $("profile-select").value, "POST", "/api/v1/runs", { profile: $("profile-select").value }, "control-message"));
$("stop-run").addEventListener("click", () => act("stop", "POST", "/api/v1/runs/current/stop", undefined, "control-message"));
$("setpoint-set").addEventListener("click", () => {
  const v = Number($("setpoint-input").value);
  if ($("setpoint-input").value === "" || !isFinite(v)) {
    say("enter a setpoint in N", true, "control-message");
    return;
  }
  act("setpoint " + v + " N", "PUT", "/api/v1/setpoint", { quad_force_n: v }, "control-message");
});
$("tare").addEventListener("click", () => act("tare", "POST", "/api/v1/quad/tare", undefined, "control-message"));
$("estop-reset").addEventListener("click", () => act("e-stop reset", "POST", "/api/v1/estop/reset", undefined, "control-message"));
$("faults-reset").addEventListener("click", () => act("fault reset", "POST", "/api/v1/faults/reset", undefined, "fault-message"));

// ---- plots --------------------------------------------------------------

const buf = { t: [], sp: [], meas: [], err: [], flex: [], ml: [], ap: [], si: [] };
let windowS = Number($("window-s").value);
$("window-s").addEventListener("change", () => { windowS = Number($("window-s").value); });

function makePlot(el, series, axes) {
  const opts = {
    width: Math.max(300, el.clientWidth),
    height: 200,
    legend: { live: false },
    cursor: { drag: { x: false, y: false } },
    scales: { x: { time: false } },
    series: [{ label: "rig time (s)" }, ...series],
    axes: [{ label: "rig time (s)" }, ...axes],
  };
  return new uPlot(opts, [[], ...series.map(() => [])], el);
}

const plots = {
  force: makePlot($("plot-force"), [
    { label: "setpoint (N)", stroke: "#1f5fbf", width: 1.5, scale: "N" },
    { label: "measured (N)", stroke: "#e0453a", width: 1.5, scale: "N" },
    { label: "error (N)", stroke: "#8a8f98", width: 1, scale: "err" },
  ], [{ scale: "N", label: "N" }, { scale: "err", side: 1, label: "error (N)", grid: { show: false } }]),
  flexion: makePlot($("plot-flexion"), [{ label: "flexion (°)", stroke: "#1a7f37", width: 1.5 }], [{ label: "°" }]),
  pf: makePlot($("plot-pf"), [
    { label: "M-L (N)", stroke: "#7b3fbf", width: 1.2 },
    { label: "A-P (N)", stroke: "#d98a00", width: 1.2 },
    { label: "S-I (N)", stroke: "#008b8b", width: 1.2 },
  ], [{ label: "N" }]),
};

window.addEventListener("resize", () => {
  for (const [name, p] of Object.entries(plots)) {
    p.setSize({ width: Math.max(300, $("plot-" + name).clientWidth), height: 200 });
  }
});

function trim() {
  const t = buf.t;
  if (!t.length) return;
  const from = t[t.length - 1] - windowS;
  let k = 0;
  while (k < t.length && t[k] < from) k++;
  if (k) for (const a of Object.values(buf)) a.splice(0, k);
}

// At most DRAW_MS between redraws: the values arrive at 20/s, the plots
// need not redraw that often, and a lab PC's browser stays light.
const DRAW_MS = 250;
let drawPending = false;
function draw() {
  if (drawPending) return;
  drawPending = true;
  setTimeout(() => requestAnimationFrame(() => {
    drawPending = false;
    plots.force.setData([buf.t, buf.sp, buf.meas, buf.err]);
    plots.flexion.setData([buf.t, buf.flex]);
    plots.pf.setData([buf.t, buf.ml, buf.ap, buf.si]);
  }), DRAW_MS);
}

function onTelemetry(d) {
  if (typeof d.rig_time_s !== "number") {
    setState(d.state);
    return;
  }
  // A new run restarts rig time: start the plots afresh.
  if (buf.t.length && d.rig_time_s < buf.t[buf.t.length - 1]) for (const a of Object.values(buf)) a.length = 0;
  buf.t.push(d.rig_time_s);
  buf.sp.push(d.setpoint_n);
  buf.meas.push(d.measured_n);
  buf.err.push(d.setpoint_n - d.measured_n);
  buf.flex.push(d.flexion_deg);
  const pf = d.pf_force_n || [NaN, NaN, NaN];
  buf.ml.push(pf[0]); buf.ap.push(pf[1]); buf.si.push(pf[2]);
  trim();
  draw();
  $("setpoint").textContent = fmt(d.setpoint_n);
  $("measured").textContent = fmt(d.measured_n);
  $("error").textContent = fmt(d.setpoint_n - d.measured_n, 2);
  $("flexion").textContent = fmt(d.flexion_deg, 2);
  $("phase").textContent = fmt(d.phase, 3);
  $("pf-ml").textContent = fmt(pf[0]);
  $("pf-ap").textContent = fmt(pf[1]);
  $("pf-si").textContent = fmt(pf[2]);
  $("command").textContent = fmt(d.command_mm_s, 2);
  $("rig-time").textContent = "t = " + fmt(d.rig_time_s, 1) + " s";
  setState(d.state);
}

// ---- the stream ---------------------------------------------------------

let stream = null;
function openStream() {
  stream = new EventSource(STREAM_URL);
  stream.addEventListener("open", () => streamUp(true));
  stream.addEventListener("telemetry", (ev) => {
    streamUp(true);
    try { onTelemetry(JSON.parse(ev.data)); } catch (_) { /* a malformed event is skipped */ }
  });
  // EventSource reconnects by itself; the page only says it is down.
  stream.addEventListener("error", () => streamUp(false));
}

function streamUp(up) {
  const el = $("stream-status");
  el.textContent = up ? "live" : "stream down";
  el.className = "badge " + (up ? "ok" : "down");
}

// ---- status, once a second ----------------------------------------------

function setState(state) {
  if (!state) return;
  const el = $("state");
  el.textContent = state;
  const bad = ["estopped", "faulted", "error"], warn = ["holding", "stopping", "stopped", "unloading", "preload"];
  el.className = "badge " + (bad.includes(state) ? "bad" : warn.includes(state) ? "warn" : state === "idle" ? "" : "ok");
}

// An RtOutcome: {"outcome": "granted" | "not_requested" | "refused", "detail"?}.
const grant = (o) => {
  const k = o && o.outcome;
  if (k === "granted") return '<span class="granted">granted</span>';
  if (k === "not_requested") return "not requested";
  if (k === "refused") return '<span class="refused">refused</span>';
  return "—";
};

function text(id, v) { $(id).textContent = v; }

function renderStatus(s) {
  page.status = s;
  // The state comes from the stream too; from here it is right while the
  // stream is down.
  setState(s.state);
  text("backend", s.backend ? s.backend + " rig" : "");
  const q = s.quad || {};
  text("drive-enabled", q.enabled === undefined ? "—" : q.enabled ? "enabled" : "disabled");
  text("torque", fmt(q.command_torque_nm, 3));
  text("manual-target", fmt(q.manual_target_n));
  text("mode", (s.mode || "—") + (s.profile ? " / " + s.profile : ""));
  text("gains", s.gains ? s.gains.source + (s.gains.tuning_file ? " (" + s.gains.tuning_file + ")" : "") : "—");
  if (s.tracking) {
    text("rmse", fmt(s.tracking.rmse_n, 2));
    text("max-error", fmt(s.tracking.max_abs_error_n, 2));
  }
  const v = s.vivo || {};
  text("cycle", v.cycle == null ? "—" : v.cycle);
  text("step", v.step == null ? "—" : v.step + " / " + v.steps_per_cycle);
  text("steps-bad", v.missing_steps === undefined ? "—" : v.missing_steps + " / " + v.late_steps);
  const tl = s.tibial_load;
  text("tibial", tl ? fmt(tl.fx_n) + " / " + fmt(tl.fy_n) + " / " + fmt(tl.fz_n) : "—");
  const l = s.loop || {};
  text("period", l.period_us ?? "—");
  text("clock", s.clock || "—");
  text("ticks", l.ticks ?? "—");
  text("overruns", l.overruns ?? "—");
  const lat = l.latency_us;
  text("latency", lat ? [lat.p50_us, lat.p99_us, lat.p999_us, lat.max_us].map((x) => fmt(x, 0)).join(" / ") + " µs" : "—");
  text("busy", fmt(l.max_busy_us, 0));
  const rt = l.realtime;
  $("realtime").innerHTML = rt
    ? "SCHED_FIFO " + grant(rt.sched_fifo) + " (prio " + rt.priority + "), CPU " + grant(rt.cpu_pinning) +
      (rt.cpu == null ? "" : " (" + rt.cpu + ")") + ", mlockall " + grant(rt.mlockall)
    : "—";
  const r = s.recording || {};
  text("rec-path", r.path || "—");
  text("rec-queued", r.queued ?? "—");
  text("rec-written", r.written ?? "—");
  text("rec-dropped", r.dropped ?? "—");
  text("rec-errors", r.errors ?? "—");
  renderLinks(s.link);
  renderSupervisor(s);
  renderShadow(s.shadow);
}

// The shadow model's channels beside the rig's (GET /api/v1/status "shadow").
function renderShadow(sh) {
  const body = $("shadow-channels");
  body.textContent = "";
  if (!sh) {
    text("shadow-state", "no shadow on this run (kneerig run --shadow, docs/shadow.md)");
    return;
  }
  text("shadow-state", "model " + sh.state + " at " + fmt(sh.rig_time_s, 1) + " s; " + sh.warnings + " warning(s)" +
    (sh.diverging.length ? ", diverging now: " + sh.diverging.join(", ") : "") +
    "; skipped " + sh.skipped + ", dropped " + sh.loop_dropped + "; reaction " + sh.reaction);
  for (const [name, c] of Object.entries(sh.channels)) {
    const tr = document.createElement("tr");
    if (c.warning) tr.className = "bad";
    cell(tr, name);
    cell(tr, fmt(c.measured, 2));
    cell(tr, fmt(c.predicted, 2));
    cell(tr, fmt(c.diff, 2));
    cell(tr, fmt(c.rmse, 2));
    cell(tr, fmt(c.bound_rmse, 1) + " / " + fmt(c.bound_abs, 1));
    cell(tr, c.warning ? "DIVERGING" : c.warnings ? "ok (" + c.warnings + " before)" : "ok");
    body.appendChild(tr);
  }
}

function renderLinks(link) {
  const el = $("links");
  if (!link) {
    el.textContent = "no device links (simulated rig)";
    return;
  }
  const rows = [];
  const walk = (prefix, o) => {
    for (const [k, v] of Object.entries(o)) {
      if (v && typeof v === "object") walk(prefix + k + ".", v);
      else rows.push("<tr><th>" + prefix + k + "</th><td>" + v + "</td></tr>");
    }
  };
  walk("", link);
  el.innerHTML = '<table class="kv">' + rows.join("") + "</table>";
}

function renderSupervisor(s) {
  const sup = s.supervisor || {};
  const el = $("supervisor-state");
  el.textContent = "supervisor " + (sup.state || "—");
  el.className = "badge " + (sup.fault_latched || sup.estop_latched ? "bad" : "");
  text("sup-detail", (sup.state || "—") + (sup.cause ? " — " + sup.cause + ", " + sup.reaction : "") +
    (sup.last_refusal ? " (last reset refused: " + sup.last_refusal + ")" : ""));
  text("sup-active", sup.active && sup.active.length ? sup.active.join(", ") : "none");
  text("estop-latch", sup.estop_latched ? "e-stop LATCHED" : "e-stop not latched");
  // A fault this page has not listed yet.
  if (sup.cause && typeof sup.detected_at_s === "number") {
    const run = (s.recording && s.recording.path) || s.profile || "";
    const seen = page.faults.find((f) => f.run === run && f.detected === sup.detected_at_s);
    if (seen) seen.safe = sup.safe_at_s;
    else page.faults.unshift({ run, detected: sup.detected_at_s, cause: sup.cause, reaction: sup.reaction, safe: sup.safe_at_s });
    renderFaults();
  }
}

function renderFaults() {
  const tb = $("fault-list");
  if (!page.faults.length) return;
  tb.innerHTML = "";
  for (const f of page.faults.slice(0, 20)) {
    const tr = document.createElement("tr");
    for (const v of [fmt(f.detected, 3), f.cause, f.reaction, fmt(f.safe, 3), f.run.split("/").pop()]) {
      const td = document.createElement("td");
      td.textContent = v;
      tr.appendChild(td);
    }
    tb.appendChild(tr);
  }
}

async function pollStatus() {
  const r = await api("GET", "/api/v1/status");
  if (r.ok) renderStatus(r.body);
}

// ---- runs ---------------------------------------------------------------

function cell(tr, v) {
  const td = document.createElement("td");
  if (v instanceof Node) td.appendChild(v);
  else td.textContent = v;
  tr.appendChild(td);
}

async function pollRuns() {
  const r = await api("GET", "/api/v1/runs");
  if (!r.ok) return;
  const tb = $("runs");
  tb.innerHTML = "";
  const rows = (r.body.current ? [Object.assign({}, r.body.current, { active: true })] : []).concat(r.body.runs || []);
  if (!rows.length) {
    tb.innerHTML = '<tr><td colspan="10" class="muted">no runs yet</td></tr>';
    return;
  }
  for (const run of rows) {
    const tr = document.createElement("tr");
    const s = run.summary || {};
    cell(tr, run.id);
    cell(tr, run.profile);
    cell(tr, run.active ? run.state + " (active)" : run.state);
    cell(tr, (run.started_at || "").replace("T", " ").replace(/\..*$/, ""));
    cell(tr, fmt(s.quad_rmse_n, 2));
    cell(tr, fmt(s.quad_max_abs_error_n, 2));
    cell(tr, fmt(s.rig_time_s, 1));
    cell(tr, s.overruns ?? "—");
    cell(tr, s.faults ? s.faults.map((f) => f.cause || f.kind).join(", ") || "none" : "—");
    const name = run.recording ? run.recording.split("/").pop() : null;
    if (name && !run.active) {
      const a = document.createElement("a");
      a.href = "/api/v1/recordings/" + encodeURIComponent(name);
      a.textContent = name;
      a.setAttribute("download", name);
      cell(tr, a);
    } else cell(tr, name ? name + " (being written)" : "—");
    tb.appendChild(tr);
    // Faults of ended runs join the list with their run.
    for (const f of s.faults || []) {
      if (typeof f.detected_at_s !== "number") continue;
      if (!page.faults.find((x) => x.run === run.recording && x.detected === f.detected_at_s)) {
        page.faults.push({ run: run.recording || run.id, detected: f.detected_at_s, cause: f.cause || f.kind, reaction: f.reaction, safe: f.safe_at_s });
        renderFaults();
      }
    }
  }
}

// ---- start --------------------------------------------------------------

async function loadConfig() {
  const r = await api("GET", "/api/v1/config");
  if (!r.ok) return;
  const sel = $("profile-select");
  sel.innerHTML = "";
  for (const p of r.body.profiles || []) {
    const o = document.createElement("option");
    o.value = o.textContent = p;
    sel.appendChild(o);
  }
  const c = r.body.config || {};
  page.mode = c.control && c.control.mode;
  const lim = c.limits || {};
  page.limits = lim;
  const inp = $("setpoint-input");
  if (typeof lim.quad_min_n === "number") inp.min = lim.quad_min_n;
  if (typeof lim.quad_max_n === "number") inp.max = lim.quad_max_n;
  text("limits", "limits " + fmt(lim.quad_min_n, 0) + "–" + fmt(lim.quad_max_n, 0) + " N" +
    (page.mode === "manual" ? "" : " (manual mode only; this config runs profiles)"));
}

applyAccess();
checkSession();
loadConfig();
openStream();
pollStatus();
pollRuns();
setInterval(pollStatus, STATUS_MS);
setInterval(pollRuns, RUNS_MS);
