//! The `kneerig` binary: parses the command line and hands over to the
//! library; errors are reported here, at the edge, with their causes.

use anyhow::Context;
use clap::Parser;
use kneerig::cli::{BenchCommand, Cli, Command, SimCommand};
use kneerig::config::LoadedConfig;
use kneerig::profile::LoadedProfile;
use kneerig::run::{self, RunOverrides};
use std::process::ExitCode;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("kneerig: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn real_main() -> anyhow::Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run(args) => {
            let cfg = LoadedConfig::load(&args.config)?;
            let overrides = RunOverrides {
                clock: args.clock,
                http: args.http,
                data_dir: args.data_dir,
                seed: args.seed,
                inject: args.inject,
                reset_at_s: args.reset_at,
                tare_at_s: args.tare_at,
                stop_at_s: args.stop_at,
                estop_at_s: args.estop_at,
                priority: args.priority,
                cpu: args.cpu,
                knee_geometry: None,
                shadow: args.shadow,
            };
            let summary = kneerig::cli::run_daemon(cfg, overrides).context("run failed")?;
            if args.json {
                println!("{}", serde_json::to_string(&summary)?);
            } else {
                println!("run ended: {}", summary.state);
                println!(
                    "quadriceps tracking: RMSE {:.3} N, max |error| {:.3} N over {} samples",
                    summary.quad_rmse_n, summary.quad_max_abs_error_n, summary.tracking_samples
                );
                println!(
                    "rig time {:.1} s in {:.2} s wall ({:.0}x real time), {} overruns",
                    summary.rig_time_s, summary.wall_time_s, summary.realtime_factor, summary.overruns
                );
                println!(
                    "VIVO steps {} (missing {}, late {})",
                    summary.vivo_steps, summary.vivo_missing_steps, summary.vivo_late_steps
                );
                println!("supervisor: {}", summary.supervisor_state);
                // Times to the millisecond; "-" where there is none (an
                // e-stop is not injected, a fault may never be detected).
                let at = |t: Option<f64>| t.map_or("-".to_string(), |t| format!("{t:.3} s"));
                for f in &summary.faults {
                    println!(
                        "fault {}: injected {}, detected {} ({}), reaction {}, safe {}",
                        f.kind,
                        at(f.injected_at_s),
                        at(f.detected_at_s),
                        f.cause.unwrap_or("-"),
                        f.reaction.unwrap_or("-"),
                        at(f.safe_at_s)
                    );
                }
                if let Some(p) = &summary.recording {
                    println!(
                        "recording: {} ({} messages, {} dropped)",
                        p.display(),
                        summary.recording_messages,
                        summary.recording_dropped
                    );
                }
            }
            Ok(if summary.error.is_some() {
                ExitCode::from(1)
            } else if summary.supervisor_state == "faulted" || summary.faults.iter().any(|f| f.cause != Some("estop")) {
                // The run ended on a fault (reset or not): its recording and
                // summary are complete, but a script must not take it for a
                // clean run. An e-stop is the operator's own choice.
                ExitCode::from(3)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Sim(cmd) => sim_command(cmd),
        Command::Sweep(args) => Ok(kneerig::sweep::cli::sweep_command(args)?),
        Command::Bench(BenchCommand::Sweep(args)) => Ok(kneerig::sweep::cli::bench_command(args)?),
        Command::Bench(BenchCommand::Dkb(args)) => {
            let rig = kneerig::study::StudyRig::from_option(args.config.as_deref())?;
            let r = kneerig::study::bench::bench_dkb_on(
                &rig,
                args.patella,
                args.cycles,
                &args.data_dir,
                args.cpu,
                args.pairs,
            )
            .context("bench dkb failed")?;
            if args.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                for m in &r.measured {
                    println!(
                        "{:<40} {:>8} ticks {:>7.1} s rig  {:>6.2} s wall ({:>5.0}x)  {:>6.2} s CPU ({:>5.0}x, {:.2} µs/tick)",
                        m.what,
                        m.ticks,
                        m.rig_time_s,
                        m.wall_s,
                        m.realtime_factor_wall,
                        m.cpu_s,
                        m.realtime_factor_cpu,
                        m.cpu_us_per_tick
                    );
                }
                let b = &r.breakdown;
                println!(
                    "per tick: knee step {:.2} µs (alone), full knee in the loop {:.2} µs, loop + rest of rig {:.2} µs, recorder {:.2} µs",
                    b.knee_step_us, b.full_knee_in_loop_us, b.loop_and_rig_us, b.recorder_us
                );
                println!(
                    "closed-loop {}-cycle DKB at {} µs, recorded: {:.0}x real time on one core (CPU time; target {:.0}x: {}){}; geometry build {:.2} s; quadriceps RMSE {:.2} N",
                    r.cycles,
                    r.period_us,
                    r.realtime_factor_one_core,
                    kneerig::study::bench::TARGET_FACTOR,
                    if r.meets_target { "met" } else { "NOT met" },
                    r.pinned_cpu
                        .map(|c| format!(", every thread pinned to CPU {c}"))
                        .unwrap_or_default(),
                    r.geometry_build_s,
                    r.quad_rmse_n
                );
                println!(
                    "recorded run: {:.2}x the CPU time of the unrecorded one; recording {:.1} MB",
                    r.recorded_over_unrecorded_cpu,
                    r.recording_bytes.unwrap_or(0) as f64 * 1e-6
                );
                if r.pairs.len() > 1 {
                    let ratios: Vec<String> = r.pairs.iter().map(|p| format!("{:.3}", p.ratio)).collect();
                    println!(
                        "{} pairs (unrecorded, recorded), CPU ratios {} (median {:.3}; the figures above are its pair); fastest recorded / fastest unrecorded {:.3}",
                        r.pairs.len(),
                        ratios.join(" "),
                        r.recorded_over_unrecorded_cpu,
                        r.fastest_recorded_over_fastest_unrecorded_cpu
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Loop(args)) => {
            let r = kneerig::bench::bench_loop(&args)?;
            if args.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "loop at {} µs: {} ticks, wake-up latency p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs, {} overruns",
                    r.period_us, r.ticks, r.p50_us, r.p99_us, r.p999_us, r.max_us, r.overruns
                );
                println!("real-time: {}", serde_json::to_string(&r.realtime)?);
                if let (Some(f), Some(w)) = (r.lockstep_dkb_realtime_factor, r.lockstep_dkb_wall_s) {
                    println!("lockstep DKB: {w:.2} s wall, {f:.0}x real time");
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Shadow(args)) => {
            let r = kneerig::bench::shadow::bench_shadow(&args).context("bench shadow failed")?;
            if args.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                let t = &r.timing;
                for w in &t.windows {
                    println!(
                        "shadow {:>3}: {:>6} ticks, {:>4} overruns ({:.2}‰), p99 {:.0} µs",
                        if w.pages > 0 { "on" } else { "off" },
                        w.ticks,
                        w.overruns,
                        w.overrun_per_mille,
                        w.p99_us
                    );
                }
                println!(
                    "overruns ‰ off {:?} on {:?}; p99 µs off {:?} on {:?}; within range: {}",
                    t.overrun_per_mille_without,
                    t.overrun_per_mille_with,
                    t.p99_us_without,
                    t.p99_us_with,
                    t.within_range
                );
                println!(
                    "model cost per tick: mean {:.1} µs, max {:.0} µs (real-time factor {:.1}); {} ticks, {} skipped, {} dropped by the loop",
                    r.step_cost_us.0, r.step_cost_us.1, r.model_realtime_factor, r.inputs, r.skipped, r.loop_dropped
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Pages(args)) => {
            let r = kneerig::bench::pages::bench_pages(&args)?;
            if args.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                for w in &r.windows {
                    println!(
                        "{} pages: {} ticks, {} overruns ({:.2} per 1000), p99 {:.0} µs, {} stream events, {} request errors",
                        w.pages, w.ticks, w.overruns, w.overrun_per_mille, w.p99_us, w.stream_events, w.request_errors
                    );
                }
                println!(
                    "without pages: overruns {:.2}–{:.2} per 1000, p99 {:.0}–{:.0} µs; with: {:.2}–{:.2} per 1000, p99 {:.0}–{:.0} µs; within range: {}",
                    r.overrun_per_mille_without[0],
                    r.overrun_per_mille_without[1],
                    r.p99_us_without[0],
                    r.p99_us_without[1],
                    r.overrun_per_mille_with[0],
                    r.overrun_per_mille_with[1],
                    r.p99_us_with[0],
                    r.p99_us_with[1],
                    r.within_range
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Http(args)) => {
            let r = kneerig::bench::http::bench_http(&args)?;
            if args.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                println!(
                    "GET /status: {} requests in {:.1} s ({:.0}/s), p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms, {} errors",
                    r.status_requests,
                    r.seconds,
                    r.status_rate_per_s,
                    r.status_p50_ms,
                    r.status_p99_ms,
                    r.status_max_ms,
                    r.status_errors
                );
                println!(
                    "GET /stream: {} events; loop overruns {} (unloaded {:.0} s before: {}), worst tick body {:.0} µs, recorder drops {}",
                    r.stream_events,
                    r.loop_overruns,
                    r.unloaded_seconds,
                    r.loop_overruns_unloaded,
                    r.loop_max_busy_us,
                    r.recorder_dropped
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Inspect { file, json } => {
            let i = kneerig::recording::mcaptools::inspect(&file)?;
            if json {
                println!("{}", serde_json::to_string(&i)?);
                return Ok(ExitCode::SUCCESS);
            }
            println!(
                "{} ({} bytes){}",
                i.path.display(),
                i.bytes,
                if i.finalised {
                    ""
                } else {
                    "  NOT FINALISED: try `kneerig recover`"
                }
            );
            if let Some((a, b)) = i.time_range_s {
                println!("time range: {a:.3} s – {b:.3} s ({:.3} s)", b - a);
            }
            println!("{} messages on {} channels:", i.messages, i.channels.len());
            for c in &i.channels {
                println!(
                    "  {:<28} {:>9}  {:<26} {:.3}–{:.3} s",
                    c.topic,
                    c.messages,
                    c.schema,
                    c.first_s.unwrap_or(0.0),
                    c.last_s.unwrap_or(0.0)
                );
            }
            for (name, kv) in &i.metadata {
                println!("metadata {name}:");
                for (k, v) in kv {
                    println!("  {k} = {v}");
                }
            }
            if !i.attachments.is_empty() {
                println!("attachments: {}", i.attachments.join(", "));
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Export {
            file,
            csv,
            tidy,
            condition,
        } => {
            if let Some(csv) = csv {
                let files = kneerig::recording::mcaptools::export_csv(&file, &csv)?;
                for (p, rows) in files {
                    println!("{} ({rows} rows)", p.display());
                }
            }
            if let Some(tidy) = tidy {
                let rows = kneerig::compare::export_tidy(&file, &tidy, condition.as_deref())?;
                println!("{} ({rows} rows, tidy)", tidy.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Compare(args) => {
            if let Some(f) = &args.shadowed {
                let input = kneerig::compare::Input::parse(f);
                let r = kneerig::compare::run_shadowed(&input, &args.out).context("compare failed")?;
                if args.json {
                    println!("{}", serde_json::to_string(&r)?);
                } else {
                    print!("{}", r.markdown());
                }
                return Ok(ExitCode::SUCCESS);
            }
            compare_command(&args.experiment, &args.model, &args.out, args.json)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench(BenchCommand::Compare(args)) => {
            let r = kneerig::bench::compare::bench_compare(&kneerig::bench::compare::BenchOptions {
                experiment: args.experiment,
                model: args.model,
                data_dir: args.data_dir,
                repeat: args.repeat,
                cpu: args.cpu,
            })
            .context("bench compare failed")?;
            if args.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print!("{}", r.text());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Recover { file, out } => {
            let out = out.unwrap_or_else(|| file.with_extension("recovered.mcap"));
            let r = kneerig::recording::mcaptools::recover(&file, &out)?;
            println!(
                "recovered {} messages up to {:.3} s into {}{}",
                r.messages,
                r.last_time_s.unwrap_or(0.0),
                r.out.display(),
                r.stopped_at
                    .map(|s| format!(" (the file ends damaged: {s})"))
                    .unwrap_or_default()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Emulate(args) => {
            emulate(&args)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Tune(args) => {
            let cfg = LoadedConfig::load(&args.config)?;
            let req = kneerig::tune::TuneRequest {
                flexion_deg: args.flexion,
                preload_n: args.preload,
                method: args.method,
                rule: args.rule,
                clock: args.clock,
                seed: args.seed,
                step_report: !args.no_step_report,
                estop: None,
            };
            let r = kneerig::tune::run_tuning(&cfg, &req).context("tuning failed")?;
            r.write(&args.out)?;
            if args.json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print_tuning(&r, &args.out);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Faults { markdown } => {
            if markdown {
                print!(
                    "{}",
                    kneerig::safety::matrix::markdown(&kneerig::safety::SafetySection::default())
                );
            } else {
                for k in sim_backend::FaultKind::ALL {
                    println!("{:<18} {}", k.name(), k.description());
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Check { config } => {
            let cfg = LoadedConfig::load(&config)?;
            let profile = LoadedProfile::load(&cfg.profile_path())?;
            let gains = kneerig::tune::file::resolve_gains(&cfg)?;
            println!(
                "{}: ok (profile {}: {}; gains from {}{})",
                config.display(),
                profile.path.display(),
                profile.profile.name,
                gains.source(),
                gains
                    .tuning_file
                    .as_ref()
                    .map(|p| format!(" {}", p.display()))
                    .unwrap_or_default()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn print_tuning(r: &kneerig::tune::TuningResult, out: &std::path::Path) {
    println!(
        "{} experiment on the {} backend at {:.0}° flexion, {:.0} N preload: force stayed in {:.1}–{:.1} N (band {:.0}–{:.0} N)",
        r.method,
        r.backend,
        r.flexion_deg,
        r.preload_n,
        r.force_range_n[0],
        r.force_range_n[1],
        r.band_n[0],
        r.band_n[1]
    );
    println!(
        "Ku = {:.4} (mm/s)/N, Tu = {:.2} ms from {} cycles",
        r.ku,
        r.tu_s * 1e3,
        r.cycles_used
    );
    if let Some(rel) = &r.relay {
        println!(
            "relay: a = {:.2} N (first harmonic; peak {:.2} N), d = {} mm/s, ε = {} N; spread: period {:.2} %, amplitude {:.2} %",
            rel.amplitude_n,
            rel.peak_amplitude_n,
            rel.relay_amplitude_mm_s,
            rel.hysteresis_n,
            rel.period_spread * 100.0,
            rel.amplitude_spread * 100.0
        );
        if rel.refined {
            println!(
                "relay refined from two points ({:.1}° at {:.1} Hz, {:.1}° at {:.1} Hz); describing function alone: Ku = {:.4}, Tu = {:.2} ms",
                rel.phase_at_omega_deg,
                rel.omega_rad_s / std::f64::consts::TAU,
                rel.second_phase_deg.unwrap_or(f64::NAN),
                rel.second_omega_rad_s.unwrap_or(f64::NAN) / std::f64::consts::TAU,
                rel.ku_describing_function,
                rel.tu_describing_function_s * 1e3
            );
        }
    }
    println!(
        "{} rule: kp = {:.4}, ki = {:.3}, kd = {:.6}, d_filter_hz = {:.1}",
        r.rule, r.kp, r.ki, r.kd, r.d_filter_hz
    );
    if let Some(s) = &r.step_response {
        let opt = |v: Option<f64>| v.map_or("never".to_string(), |v| format!("{:.1} ms", v * 1e3));
        println!(
            "step response {:.0} → {:.0} N on the simulated rig: rise {}, overshoot {:.1} %, settling (±{:.1} N) {}, steady-state error {:.2} N",
            s.from_n,
            s.to_n,
            opt(s.rise_time_s),
            s.overshoot_pct,
            s.settling_tolerance_n,
            opt(s.settling_time_s),
            s.steady_state_error_n
        );
    }
    println!("tuning file: {}", out.display());
}

/// `kneerig compare` (and `sim … --compare-to`): the tables on stdout as
/// Markdown, or the whole report as JSON.
fn compare_command(
    experiment: &[String],
    model: &[String],
    out: &std::path::Path,
    json: bool,
) -> anyhow::Result<kneerig::compare::CompareReport> {
    use kneerig::compare::Input;
    let e: Vec<Input> = experiment.iter().map(|s| Input::parse(s)).collect();
    let m: Vec<Input> = model.iter().map(|s| Input::parse(s)).collect();
    let r = kneerig::compare::run(&e, &m, out, true).context("compare failed")?;
    if json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print!("{}", r.markdown());
    }
    Ok(r)
}

fn sim_command(cmd: SimCommand) -> anyhow::Result<ExitCode> {
    use kneerig::study::execute::RunContext;
    let common = match &cmd {
        SimCommand::Isolated(a) => &a.common,
        SimCommand::Dkb(a) => &a.common,
    };
    let mut rig = kneerig::study::StudyRig::from_option(common.config.as_deref())?;
    if let Some(seed) = common.seed {
        rig.base.config.rig.seed = seed;
    }
    let ctx = RunContext {
        data_dir: common.data_dir.clone(),
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        stop: run::signal_flag()?,
        jobs: common.jobs,
        ..RunContext::default()
    };
    let json = common.json;
    let ok = match cmd {
        SimCommand::Isolated(a) => {
            let opts = kneerig::study::isolated::IsolatedOptions {
                flexions_deg: a.flexions,
                patella: a.patella,
                cycles: a.cycles,
                frequency_hz: a.frequency_hz,
            };
            let r = kneerig::study::isolated::run_isolated(&rig, &opts, &ctx).context("sim isolated failed")?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print!("{}", kneerig::study::table::isolated_text(&r));
            }
            compare_to(&a.compare_to, &r.runs, &a.compare_out, json)?;
            r.all_completed()
        }
        SimCommand::Dkb(a) => {
            let opts = kneerig::study::dkb::DkbOptions {
                patella: a.patella,
                max_flexion_deg: a.max_flexion,
                cycles: a.cycles,
                frequency_hz: a.frequency_hz,
            };
            let r = kneerig::study::dkb::run_dkb(&rig, &opts, &ctx).context("sim dkb failed")?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print!("{}", kneerig::study::table::dkb_text(&r, a.table_step));
            }
            compare_to(&a.compare_to, &r.runs, &a.compare_out, json)?;
            r.all_completed()
        }
    };
    // A run that did not reach its end (fault, stop, error) still reports
    // what it recorded, but a script must not take it for a clean study.
    Ok(if ok { ExitCode::SUCCESS } else { ExitCode::from(3) })
}

/// `kneerig emulate`: bind, print one JSON line `{"ready": …}` on stdout,
/// serve until SIGINT/SIGTERM (or one session with `--once`), print the
/// session reports as one JSON line.
fn emulate(args: &kneerig::cli::EmulateArgs) -> anyhow::Result<()> {
    use kneerig::hardware::emulator::{Emulator, EmulatorSetup, FaultPlan};
    use std::io::Write;
    use std::sync::Arc;
    use std::sync::atomic::AtomicBool;
    let cfg = LoadedConfig::load(&args.config)?;
    let profile = LoadedProfile::load(&cfg.profile_path())?;
    let c = &cfg.config;
    let setup = EmulatorSetup {
        hardware: c.hardware.clone(),
        sim: c.sim.clone(),
        program: profile.profile.vivo,
        seed: args.seed.unwrap_or(c.rig.seed),
        period_us: c.loop_.period_us,
        faults: FaultPlan {
            drive_fault_at_s: args.drive_fault_at,
            heartbeat_loss_at_s: args.heartbeat_loss_at,
            corrupt_daq_at_s: args.corrupt_daq_at,
            corrupt_daq_frames: if args.corrupt_daq_at.is_some() {
                args.corrupt_daq_frames
            } else {
                0
            },
            start_in_fault: args.start_in_fault,
        },
        once: args.once,
    };
    let mut emu = Emulator::bind(setup).with_context(|| {
        format!(
            "{}: binding the emulator (gateway {}, ptys {} and {})",
            cfg.path.display(),
            c.hardware.can.gateway,
            c.hardware.daq.port.display(),
            c.hardware.tracker.port.display()
        )
    })?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone())?;
    }
    let [daq, tracker] = emu.links();
    let ready = serde_json::json!({
        "ready": true,
        "gateway": emu.gateway()?.to_string(),
        "daq": daq,
        "tracker": tracker,
    });
    println!("{ready}");
    std::io::stdout().flush()?;
    tracing::info!(gateway = %emu.gateway()?, "emulator ready");
    let reports = emu.serve(&stop)?;
    println!("{}", serde_json::json!({ "sessions": reports }));
    for p in emu.links().into_iter().flatten() {
        let _ = std::fs::remove_file(p);
    }
    Ok(())
}

/// `sim … --compare-to EXP…`: the runs' recordings as the model side.
fn compare_to(
    experiment: &[String],
    runs: &[kneerig::study::report::RunInfo],
    out: &std::path::Path,
    json: bool,
) -> anyhow::Result<()> {
    use kneerig::compare::Input;
    if experiment.is_empty() {
        return Ok(());
    }
    let e: Vec<Input> = experiment.iter().map(|s| Input::parse(s)).collect();
    let m: Vec<Input> = runs
        .iter()
        .filter_map(|r| r.recording.clone())
        .map(|path| Input { condition: None, path })
        .collect();
    let r = kneerig::compare::run(&e, &m, out, true).context("compare failed")?;
    if !json {
        print!("{}", r.markdown());
    }
    eprintln!("comparison written to {}", r.out.join("report.html").display());
    Ok(())
}
