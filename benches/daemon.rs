//! Daemon benches (SPEC.md §8): state publish-to-receive over iceoryx2, the logging cost on
//! the control thread per tick, the whole supervised tick, and the jitter of the real-time
//! clock's absolute-deadline sleeps on this machine. Percentiles that criterion does not
//! report are measured in the same binary and printed.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ballbot::config::RealtimeConfig;
use ballbot::config::{Config, DEFAULT_TOML};
use ballbot::daemon::core::TickInputs;
use ballbot::daemon::rt::{apply_realtime, Clock, JitterStats, MonotonicClock};
use ballbot::daemon::{log, sim_core};
use ballbot::supervisor::Request;
use ballbot_io::services::{state_service, StateMsg};
use criterion::{black_box, criterion_group, Criterion};
use iceoryx2::prelude::*;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted.get(((sorted.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(f64::NAN)
}

/// CLOCK_MONOTONIC in ns: one clock for both processes of the latency bench.
fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid timespec to write; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}

fn sleep_until_ns(abs: u64) {
    let ts = libc::timespec {
        tv_sec: (abs / 1_000_000_000) as libc::time_t,
        tv_nsec: (abs % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    while unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) }
        == libc::EINTR
    {}
}

/// Sample period of the latency bench (1 kHz, twice the control rate).
const PERIOD_NS: u64 = 1_000_000;
/// The subscriber wakes this long before each sample is due and polls until it arrives: more
/// than this VM's usual wake-up lateness (the jitter figure), so that it is waiting when the
/// sample is sent; half the period, so that a SCHED_FIFO poller stays within the kernel's RT
/// bandwidth (950 ms/s).
const PREWAKE_NS: u64 = 500_000;
/// The environment variable that turns this bench binary into the subscriber process.
const SUBSCRIBER_ENV: &str = "BALLBOT_BENCH_STATE_SUBSCRIBER";

/// The subscriber process (a client of `ballbot/state`): for each of the `n` samples due at
/// `epoch + k * PERIOD_NS`, sleep to `PREWAKE_NS` before it, poll until a sample arrives (or
/// the next is due), and print each received sample's publish-to-receive latency in ns, one
/// line a sample. A sample the publisher sends late is still measured from its own stamp.
fn state_subscriber(spec: &str) {
    let fields: Vec<&str> = spec.split(',').collect();
    let [prefix, n, epoch, realtime] = fields.as_slice() else { panic!("bad {SUBSCRIBER_ENV}: {spec}") };
    let (n, epoch): (u64, u64) = (n.parse().unwrap_or(0), epoch.parse().unwrap_or(0));
    set_log_level(LogLevel::Error);
    if *realtime == "1" {
        let g = apply_realtime(&RealtimeConfig { priority: 70, lock_memory: true, cpus: vec![0] });
        for r in &g.refusals {
            eprintln!("subscriber process: {r}");
        }
    }
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let service = state_service(&node, prefix).unwrap_or_else(|e| panic!("{e}"));
    let subscriber = service.subscriber_builder().create().unwrap_or_else(|e| panic!("{e:?}"));
    println!("ready");
    let mut out = String::with_capacity(12 * n as usize);
    let mut k = 0;
    while k < n {
        let due = epoch + k * PERIOD_NS;
        sleep_until_ns(due.saturating_sub(PREWAKE_NS));
        k += 1;
        while monotonic_ns() < due + PERIOD_NS - PREWAKE_NS {
            if let Ok(Some(s)) = subscriber.receive() {
                let now = monotonic_ns();
                out.push_str(&format!("{}\n", now.saturating_sub(s.late_ns)));
                k = s.tick + 1;
                break;
            }
        }
    }
    print!("{out}");
}

/// `ballbot/state` publish -> receive across two processes, as between the daemon and a
/// client: the publisher (this thread) sends `n` samples at 1 kHz on absolute deadlines and
/// stamps each with CLOCK_MONOTONIC just before its `send`; the subscriber (a child process)
/// waits for each as a periodic client does (`state_subscriber`). `realtime`: both SCHED_FIFO
/// and pinned to their own CPU (publisher 1, subscriber 0), memory locked, as the daemon runs.
fn iceoryx2_latency(n: u64, realtime: bool) {
    set_log_level(LogLevel::Error);
    if realtime {
        let g = apply_realtime(&RealtimeConfig { priority: 80, lock_memory: true, cpus: vec![1] });
        for r in &g.refusals {
            println!("publisher thread: {r}");
        }
    }
    let prefix = format!("ballbot-bench/{}-{}", std::process::id(), u8::from(realtime));
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let service = state_service(&node, &prefix).unwrap_or_else(|e| panic!("{e}"));
    let publisher = service.publisher_builder().create().unwrap_or_else(|e| panic!("{e:?}"));
    let epoch = monotonic_ns() + 300_000_000;
    let exe = std::env::current_exe().unwrap_or_else(|e| panic!("{e}"));
    let mut child = std::process::Command::new(exe)
        .env(SUBSCRIBER_ENV, format!("{prefix},{n},{epoch},{}", u8::from(realtime)))
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("subscriber process: {e}"));
    let stdout = child.stdout.take().unwrap_or_else(|| panic!("subscriber stdout"));
    let reader = std::thread::spawn(move || std::io::read_to_string(stdout).unwrap_or_default());
    // Each sample is loaned and written before its stamp: the stamp is taken just before
    // `send`, the publish itself (as `send_copy` would do after its own loan and copy).
    let mut send_us = Vec::with_capacity(n as usize);
    for k in 0..n {
        sleep_until_ns(epoch + k * PERIOD_NS);
        let Ok(sample) = publisher.loan_uninit() else { continue };
        let mut sample = sample.write_payload(StateMsg { tick: k, ..StateMsg::default() });
        let a = monotonic_ns();
        sample.payload_mut().late_ns = a;
        let _ = sample.send();
        send_us.push((monotonic_ns() - a) as f64 * 1e-3);
    }
    send_us.sort_by(f64::total_cmp);
    let _ = child.wait();
    let text = reader.join().unwrap_or_default();
    let ready = text.starts_with("ready");
    let mut lat: Vec<f64> = text.lines().filter_map(|l| l.parse::<u64>().ok()).map(|ns| ns as f64 * 1e-3).collect();
    lat.sort_by(f64::total_cmp);
    println!(
        "iceoryx2 ballbot/state publish->receive across processes ({} of {n} samples received{}, 1 kHz, {}): p50 {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.1} us; the send itself p50 {:.2} us, p99 {:.2} us",
        lat.len(),
        if ready { "" } else { ", subscriber not ready in time" },
        if realtime { "both SCHED_FIFO, pinned, memory locked" } else { "normal scheduling" },
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        percentile(&lat, 0.999),
        lat.last().copied().unwrap_or(f64::NAN),
        percentile(&send_us, 0.5),
        percentile(&send_us, 0.99)
    );
}

/// 3 s of 500 Hz absolute-deadline sleeps: wake-up lateness, on this thread as it is
/// scheduled (`label`).
fn rt_jitter(label: &str) {
    let mut clock = MonotonicClock::start();
    let mut j = JitterStats::default();
    let mut lates = Vec::with_capacity(1500);
    for k in 1..=1500u64 {
        let deadline = k * 2_000_000;
        clock.sleep_until(deadline);
        let late = clock.now_ns().saturating_sub(deadline);
        j.record(late, false);
        lates.push(late as f64 * 1e-3);
    }
    lates.sort_by(f64::total_cmp);
    let s = j.summary();
    println!(
        "real-time clock, 500 Hz absolute-deadline sleeps for 3 s ({label}): lateness mean {:.1} us, p50 {:.1} us, p99 {:.1} us, max {:.1} us",
        s.mean_us,
        percentile(&lates, 0.5),
        percentile(&lates, 0.99),
        s.max_us
    );
}

fn benches(c: &mut Criterion) {
    iceoryx2_latency(10_000, false);
    std::thread::spawn(|| iceoryx2_latency(10_000, true)).join().unwrap_or_else(|_| panic!("latency thread"));
    rt_jitter("normal scheduling");
    // The same on a thread with the daemon's real-time setup, where the OS grants it.
    std::thread::spawn(|| {
        let grant = apply_realtime(&RealtimeConfig { priority: 80, lock_memory: true, cpus: vec![1] });
        match grant.refusals.first() {
            None => rt_jitter("SCHED_FIFO 80, mlockall, pinned to CPU 1"),
            Some(r) => println!("real-time setup refused ({r}): no SCHED_FIFO jitter figure"),
        }
    })
    .join()
    .unwrap_or_else(|_| panic!("jitter thread"));

    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let prefix = format!("ballbot-bench-same/{}", std::process::id());
    let service = state_service(&node, &prefix).unwrap_or_else(|e| panic!("{e}"));
    let publisher = service.publisher_builder().create().unwrap_or_else(|e| panic!("{e:?}"));
    let subscriber = service.subscriber_builder().create().unwrap_or_else(|e| panic!("{e:?}"));
    c.bench_function("iceoryx2 ballbot/state: publish then receive (same thread, no scheduling)", |b| {
        b.iter(|| {
            let _ = publisher.send_copy(black_box(StateMsg::default()));
            black_box(subscriber.receive().ok().flatten().map(|s| s.tick))
        })
    });

    let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    let mut core = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
    let mut record = core
        .tick(&TickInputs { request: Some(Request::Balance), ..TickInputs::default() })
        .unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..600 {
        record = core.tick(&TickInputs::default()).unwrap_or_else(|e| panic!("{e}"));
    }
    let dir = std::env::temp_dir().join(format!("ballbot-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let (mut sink, writer) = log::start(log::Outputs::file(&dir.join("bench.mcap")), DEFAULT_TOML, 64, 8192)
        .unwrap_or_else(|e| panic!("{e}"));
    // With the real MCAP writer thread, at the real 500 Hz pace for 2 s: each push timed.
    let mut push_us = Vec::with_capacity(1000);
    for _ in 0..1000 {
        let start = Instant::now();
        black_box(sink.push(black_box(&record)));
        push_us.push(start.elapsed().as_secs_f64() * 1e6);
        std::thread::sleep(Duration::from_millis(2));
    }
    push_us.sort_by(f64::total_cmp);
    println!(
        "log push with the MCAP writer running, 1000 ticks at 500 Hz: p50 {:.3} us, p99 {:.3} us, max {:.3} us ({} bytes a record, {} dropped)",
        percentile(&push_us, 0.5),
        percentile(&push_us, 0.99),
        push_us.last().copied().unwrap_or(f64::NAN),
        std::mem::size_of_val(&record),
        sink.dropped()
    );
    // The push itself (what LogSink::push does: one rtrb push of the record), with a consumer
    // thread draining the ring as fast as it can.
    let (mut producer, mut consumer) = rtrb::RingBuffer::new(8192);
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = Arc::clone(&stop);
    let drain = std::thread::spawn(move || {
        while !s2.load(Ordering::Relaxed) {
            while consumer.pop().is_ok() {}
            std::hint::spin_loop();
        }
    });
    c.bench_function("log: one record into the SPSC ring (control-thread cost per tick)", |b| {
        b.iter(|| {
            while producer.push(black_box(record)).is_err() {
                std::hint::spin_loop();
            }
        })
    });
    stop.store(true, Ordering::Relaxed);
    let _ = drain.join();
    c.bench_function("supervised tick: executive + BallbotStack + supervisor + simulator", |b| {
        b.iter(|| black_box(core.tick(&TickInputs::default()).map(|r| r.tick)))
    });
    let summary = writer.finish(sink).unwrap_or_else(|e| panic!("{e}"));
    println!("log writer wrote {} ticks", summary.ticks);
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(daemon, benches);

fn main() {
    match std::env::var(SUBSCRIBER_ENV) {
        Ok(spec) => state_subscriber(&spec),
        Err(_) => {
            daemon();
            Criterion::default().configure_from_args().final_summary();
        }
    }
}
