//! Replays one lockstep five-cycle DKB's records into the recorder, again
//! and again, and reports the recorder's CPU time per loop tick (min and
//! median over the repetitions): the recorder's own cost, without the
//! loop, the knee or the noise of two whole runs subtracted.
//!
//! `cargo run --release --example recorder_replay [REPS] [CPU] [CYCLES]`
//!
//! `REPLAY_ZSTD=L` replays at zstd level `L` instead of the config's;
//! `REPLAY_KEEP=FILE` keeps the first replay's recording as `FILE` (to
//! `cmp` the bytes two builds write). The file's hash is printed.

use kneerig::recording::record::Record;
use kneerig::recording::recorder::{self, RecordSink, RecorderOptions, RunMetadata};
use kneerig::run::{self, RunOverrides};
use kneerig::study::setup::{self, Patella, StudyRig};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

fn process_cpu_s() -> f64 {
    kneerig::study::bench::process_cpu_s()
}

fn main() {
    let mut args = std::env::args().skip(1);
    let reps: usize = args.next().and_then(|v| v.parse().ok()).unwrap_or(7);
    let cpu: usize = args.next().and_then(|v| v.parse().ok()).unwrap_or(1);
    let cycles: u32 = args.next().and_then(|v| v.parse().ok()).unwrap_or(5);
    let _ = kneerig::rt::apply_to_current_thread(&kneerig::rt::RtRequest {
        priority: 0,
        cpu: Some(cpu),
        lock_memory: false,
    });
    let rig = StudyRig::builtin().expect("built-in rig");
    let cfg = rig.config_for(Patella::Neutral).expect("config");
    let profile = setup::dkb_profile(80.0, cycles, setup::DKB_FREQUENCY_HZ, Patella::Neutral);
    let dir = std::env::temp_dir().join(format!("recorder-replay-{}", std::process::id()));
    let overrides = RunOverrides {
        clock: Some(kneerig::config::ClockMode::Lockstep),
        data_dir: Some(dir.clone()),
        ..RunOverrides::default()
    };
    let mut p = run::prepare(&cfg, &profile, &overrides).expect("prepare");
    let (producer, mut consumer) = rtrb::RingBuffer::<Record>::new(1 << 16);
    p.sink = RecordSink::to_queue(producer, true);
    let mut records: Vec<Record> = Vec::with_capacity(1 << 21);
    let s = run::run_to_end_with(p, Arc::new(AtomicBool::new(false)), &mut |_| {
        while let Ok(r) = consumer.pop() {
            records.push(r);
        }
    })
    .expect("run");
    while let Ok(r) = consumer.pop() {
        records.push(r);
    }
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("{} records over {} ticks", records.len(), s.ticks);
    let c = &cfg.config;
    let mut per_tick = Vec::new();
    let mut size = 0;
    for k in 0..reps {
        let path = dir.join(format!("replay-{k}.mcap"));
        let opts = RecorderOptions {
            capacity: c.recording.queue_capacity,
            zstd_level: std::env::var("REPLAY_ZSTD")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(c.recording.zstd_level),
            blocking: true,
            condyles: c.condyles(),
            encoding: kneerig::recording::proto::Encoding::Protobuf,
        };
        let cpu0 = process_cpu_s();
        let (mut sink, rec) = recorder::start(&path, RunMetadata::default(), opts).expect("start");
        for r in &records {
            sink.push(*r);
        }
        drop(sink);
        rec.finish().expect("finish");
        let cpu = process_cpu_s() - cpu0;
        size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        if k == 0 {
            use std::hash::{Hash, Hasher};
            let mut h = std::collections::hash_map::DefaultHasher::new();
            std::fs::read(&path).expect("read").hash(&mut h);
            eprintln!("file hash {:016x}", h.finish());
            if let Ok(keep) = std::env::var("REPLAY_KEEP") {
                let _ = std::fs::copy(&path, keep);
            }
        }
        let _ = std::fs::remove_file(&path);
        per_tick.push(cpu / s.ticks as f64 * 1e6);
    }
    let _ = std::fs::remove_dir_all(&dir);
    let mut sorted = per_tick.clone();
    sorted.sort_by(f64::total_cmp);
    println!(
        "recorder {:.3} us/tick min, {:.3} median ({:?}); {:.2} MB",
        sorted[0],
        sorted[sorted.len() / 2],
        per_tick
            .iter()
            .map(|v| (v * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>(),
        size as f64 / 1e6
    );
}
