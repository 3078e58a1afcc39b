//! The MCAP log of every tick, written off the control thread: the control thread pushes a
//! fixed-size [`Record`] into a preallocated lock-free SPSC ring (rtrb: no allocation, no
//! lock, never blocks; a full ring counts a drop), and a writer thread encodes JSON messages
//! into a zstd-chunked, indexed MCAP file (readable by Foxglove and the Python `mcap`
//! package; each channel carries its JSON Schema, `schema`). Channels: /config (once),
//! /sensors, /command, /estimates, /supervisor, /timing every tick; /inputs, /events and /mpc
//! (what crossed the MPC thread's rings, for replays) when there are some.
//!
//! Logs are never lost: a log is created new (never over an existing file; `--log-dir` names
//! each run's file by its start time and pid), held under an exclusive lock while it is
//! written, its chunk closed at least every [`CHUNK_CLOSE_S`] of log time (SIGKILL loses at
//! most that much), and closed with a `ballbotd.run` metadata record of the ticks written and
//! dropped, which `ballbot replay` checks.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use serde_json::json;
use thiserror::Error;

use super::core::Record;
use crate::supervisor::{Cause, EventKind, Request};

/// Longest log time a chunk stays open (s): what a SIGKILL can lose.
pub const CHUNK_CLOSE_S: f64 = 1.0;

/// Name of the metadata record that closes a whole log: ticks written and dropped.
pub const RUN_METADATA: &str = "ballbotd.run";

#[derive(Debug, Error)]
pub enum LogError {
    #[error("cannot create log {path}: {reason}")]
    Create { path: String, reason: String },
    #[error("log {path} exists: a log is never overwritten (use a new name, or --log-dir)")]
    Exists { path: String },
    #[error("log {path} is locked by another process writing it")]
    Locked { path: String },
    #[error("cannot open log {path}: {reason}")]
    Open { path: String, reason: String },
    #[error("log {path}: {reason}")]
    Write { path: String, reason: String },
    #[error("the log writer thread panicked")]
    Panicked,
}

/// The control thread's end: pushing never allocates or blocks.
pub struct LogSink {
    producer: rtrb::Producer<Record>,
    /// Shared with the writer, which records the count in the log's last record.
    dropped: Arc<AtomicU64>,
}

impl LogSink {
    /// Queue one tick's record; `false` (and a drop counted) when the ring is full.
    pub fn push(&mut self, record: &Record) -> bool {
        match self.producer.push(*record) {
            Ok(()) => true,
            Err(_) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                false
            }
        }
    }
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Where a run's log goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LogTarget {
    /// This file, which must not exist.
    File(PathBuf),
    /// A new file in this directory (made if missing), named by the start time and pid.
    Dir(PathBuf),
}

impl LogTarget {
    /// The file a run starting at `now` with process id `pid` writes.
    pub fn path(&self, now: SystemTime, pid: u32) -> PathBuf {
        match self {
            LogTarget::File(p) => p.clone(),
            LogTarget::Dir(d) => {
                let stamp = humantime::format_rfc3339_seconds(now).to_string().replace([':', '-'], "");
                d.join(format!("ballbotd-{stamp}-{pid}.mcap"))
            }
        }
    }
}

/// Create the log file new and lock it: an existing file (a previous run's log, another
/// daemon's) is refused, never truncated.
fn create_new(path: &Path) -> Result<File, LogError> {
    let p = path.display().to_string();
    let file = OpenOptions::new().write(true).create_new(true).open(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::AlreadyExists {
            LogError::Exists { path: p.clone() }
        } else {
            LogError::Create { path: p.clone(), reason: e.to_string() }
        }
    })?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => Err(LogError::Locked { path: p }),
        Err(std::fs::TryLockError::Error(e)) => Err(LogError::Create { path: p, reason: format!("lock: {e}") }),
    }
}

/// Refuse a log that a running daemon holds (its writer's exclusive lock).
pub fn check_unlocked(path: &Path) -> Result<(), LogError> {
    let p = path.display().to_string();
    let file = File::open(path).map_err(|e| LogError::Open { path: p.clone(), reason: e.to_string() })?;
    match file.try_lock_shared() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(LogError::Locked { path: p }),
        Err(std::fs::TryLockError::Error(e)) => Err(LogError::Open { path: p, reason: format!("lock: {e}") }),
    }
}

/// What the writer wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LogSummary {
    pub ticks: u64,
    pub messages: u64,
}

/// The writer thread; [`LogWriter::finish`] waits for it to drain the ring and close the file.
pub struct LogWriter {
    handle: JoinHandle<Result<LogSummary, LogError>>,
    path: PathBuf,
}

impl LogWriter {
    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Drop the sink first (the writer stops once the ring is empty and abandoned).
    pub fn finish(self, sink: LogSink) -> Result<LogSummary, LogError> {
        drop(sink);
        self.handle.join().map_err(|_| LogError::Panicked)?
    }

    /// Close and delete the log of a run that never ticked (its start failed): it holds
    /// nothing but /config, and a failed start leaves no file behind.
    pub fn discard(self, sink: LogSink) -> Result<(), LogError> {
        let path = self.path.clone();
        self.finish(sink)?;
        std::fs::remove_file(&path)
            .map_err(|e| LogError::Write { path: path.display().to_string(), reason: format!("remove: {e}") })
    }
}

/// Create `path` new (locked) and start the writer; `config` (TOML) goes to /config for
/// replays.
pub fn start(path: &Path, config: &str, chunk_kib: u64, queue_ticks: usize) -> Result<(LogSink, LogWriter), LogError> {
    let create = |reason: String| LogError::Create { path: path.display().to_string(), reason };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| create(format!("directory {}: {e}", dir.display())))?;
    }
    let file = create_new(path)?;
    let writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // Chunks are closed by the writer thread at tick boundaries (`Mcap::record`), so
        // that a killed log holds whole ticks only.
        .chunk_size(None)
        .profile("")
        .library("ballbotd")
        .create(file)
        .map_err(|e| create(e.to_string()))?;
    // Driver boards are logged by name (the record holds their config index).
    let drivers = crate::config::Config::from_toml(config)
        .map(|c| c.transport.udp.drivers.into_iter().map(|d| d.name).collect())
        .unwrap_or_default();
    let dropped = Arc::new(AtomicU64::new(0));
    let mut log = Mcap::new(writer, path.to_path_buf(), drivers, Arc::clone(&dropped), chunk_kib * 1024)?;
    log.write_config(config)?;
    let (producer, consumer) = rtrb::RingBuffer::new(queue_ticks);
    let handle = std::thread::Builder::new()
        .name("ballbotd-log".into())
        .spawn(move || log.run(consumer))
        .map_err(|e| create(e.to_string()))?;
    Ok((LogSink { producer, dropped }, LogWriter { handle, path: path.to_path_buf() }))
}

/// The log's channels: topic and schema name (`schema::channel_schema`).
pub(crate) const CHANNELS: [(&str, &str); 9] = [
    ("/config", "ballbot.Config"),
    ("/sensors", "ballbot.Sensors"),
    ("/command", "ballbot.Command"),
    ("/estimates", "ballbot.Estimates"),
    ("/supervisor", "ballbot.Supervisor"),
    ("/timing", "ballbot.Timing"),
    ("/inputs", "ballbot.Inputs"),
    ("/events", "ballbot.Events"),
    ("/mpc", "ballbot.MpcHandOff"),
];

struct Mcap {
    writer: mcap::Writer<File>,
    path: PathBuf,
    channels: [u16; 9],
    sequence: u32,
    summary: LogSummary,
    drivers: Vec<String>,
    dropped: Arc<AtomicU64>,
    /// Log time the open chunk began (s).
    chunk_t: f64,
    /// Uncompressed bytes in the open chunk, and the size that closes it.
    chunk_bytes: u64,
    chunk_limit: u64,
}

impl Mcap {
    fn new(
        mut writer: mcap::Writer<File>,
        path: PathBuf,
        drivers: Vec<String>,
        dropped: Arc<AtomicU64>,
        chunk_limit: u64,
    ) -> Result<Mcap, LogError> {
        let mut channels = [0u16; 9];
        for (slot, (topic, schema)) in channels.iter_mut().zip(CHANNELS) {
            let err = |e: mcap::McapError| LogError::Create { path: path.display().to_string(), reason: e.to_string() };
            let body = super::schema::channel_schema(schema).map_or_else(String::new, |v| v.to_string());
            let s = writer.add_schema(schema, "jsonschema", body.as_bytes()).map_err(err)?;
            *slot = writer.add_channel(s, topic, "json", &BTreeMap::new()).map_err(err)?;
        }
        Ok(Mcap {
            writer,
            path,
            channels,
            sequence: 0,
            summary: LogSummary::default(),
            drivers,
            dropped,
            chunk_t: 0.0,
            chunk_bytes: 0,
            chunk_limit,
        })
    }

    fn message(&mut self, channel: usize, t: f64, value: &serde_json::Value) -> Result<(), LogError> {
        let ns = (t.max(0.0) * 1e9).round() as u64;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: self.channels.get(channel).copied().unwrap_or(0),
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        let bytes = value.to_string();
        self.writer
            .write_to_known_channel(&header, bytes.as_bytes())
            .map_err(|e| LogError::Write { path: self.path.display().to_string(), reason: e.to_string() })?;
        self.summary.messages += 1;
        self.chunk_bytes += bytes.len() as u64;
        Ok(())
    }

    fn driver_name(&self, i: usize) -> String {
        self.drivers.get(i).cloned().unwrap_or_else(|| format!("driver{i}"))
    }

    fn write_config(&mut self, config: &str) -> Result<(), LogError> {
        self.message(0, 0.0, &json!({ "toml": config }))
    }

    fn record(&mut self, r: &Record) -> Result<(), LogError> {
        let f = &r.frame;
        let n = (f.n_arm as usize).min(f.arm_position.len());
        let arm = |a: &[f64]| a.get(..n).unwrap_or(&[]).to_vec();
        self.message(1, r.t, &json!({
            "tick": r.tick, "received": r.received, "fresh": r.fresh,
            "t": f.t, "seq": f.seq, "lean": f.lean, "yaw": f.yaw, "rate": f.rate, "ball_angle": f.ball_angle,
            "n_arm": f.n_arm, "legs_deployed": f.legs_deployed,
            "arm_position": arm(&f.arm_position), "arm_position_incremental": arm(&f.arm_position_incremental), "arm_torque": arm(&f.arm_torque),
        }))?;
        let c = &r.command;
        self.message(2, r.t, &json!({ "tick": r.tick, "seq": c.seq, "drive": c.drive, "yaw": c.yaw, "arm": arm(&c.arm), "legs": c.legs as u32 }))?;
        self.message(
            3,
            r.t,
            &json!({
                "tick": r.tick, "ball": r.ball, "ball_ref": r.ball_ref, "ball_error": r.ball_error(),
                "lean_command": r.lean_command, "com_lean": r.com_lean, "payload_kg": r.payload_kg,
                "hands": r.hands, "task_mode": r.task_mode,
            }),
        )?;
        let l = &r.link;
        let drivers: Vec<serde_json::Value> = r
            .drivers
            .active()
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let age = r.drivers.command_age.get(i).copied().unwrap_or(0);
                json!({ "name": self.driver_name(i), "received": l.received, "lost": l.lost, "corrupt": l.corrupt, "replayed": l.replayed, "out_of_window": l.out_of_window, "unauthenticated": l.unauthenticated, "foreign": l.foreign, "resynchronised": l.resynchronised, "refused_commands": l.refused_commands, "command_age": age })
            })
            .collect();
        self.message(4, r.t, &json!({
            "tick": r.tick, "mode": r.mode.name(), "legs_phase": r.legs_phase, "loss_run": r.loss_run,
            "link": { "received": l.received, "lost": l.lost, "corrupt": l.corrupt, "replayed": l.replayed, "out_of_window": l.out_of_window, "unauthenticated": l.unauthenticated, "foreign": l.foreign, "resynchronised": l.resynchronised, "refused_commands": l.refused_commands, "overflow": l.overflow },
            "drivers": drivers, "base_driver": r.drivers.base,
        }))?;
        self.message(5, r.t, &json!({ "tick": r.tick, "wall_ns": r.wall_ns, "late_ns": r.late_ns, "compute_ns": r.compute_ns, "overrun": r.inputs.overrun, "arms_ran": r.arms_ran }))?;
        let i = &r.inputs;
        if i.request.is_some() || i.target.is_some() || i.ee.is_some() || i.overrun || i.stalled {
            let request = i.request.map(request_name);
            let target = i.target.map(|t| json!({ "ball": t.ball, "yaw": t.yaw }));
            let ee = i.ee.map(|e| json!({ "hand": e.hand.prefix(), "position": e.position, "orientation": e.orientation, "duration": e.duration }));
            let result = r.input_result.map(|e| e.to_string());
            self.message(6, r.t, &json!({ "tick": r.tick, "overrun": i.overrun, "stalled": i.stalled, "request": request, "target": target, "ee": ee, "refused": result }))?;
        }
        let events: Vec<serde_json::Value> = r
            .events
            .iter()
            .flatten()
            .map(|e| match e.kind {
                EventKind::Fault { fault, count } => json!({ "fault": fault.name(), "count": count }),
                EventKind::Driver { driver, fault, count } => {
                    json!({ "fault": fault.name(), "driver": self.driver_name(usize::from(driver)), "count": count })
                }
                EventKind::Mode { from, to, cause } => {
                    json!({ "from": from.name(), "to": to.name(), "cause": cause_name(cause) })
                }
                EventKind::JointLimit { arm, joint } => {
                    json!({ "joint_limit": format!("{}_j{joint}", arm.prefix()) })
                }
            })
            .collect();
        if !events.is_empty() {
            self.message(7, r.t, &json!({ "tick": r.tick, "events": events }))?;
        }
        let h = &r.handoff;
        if !h.is_empty() {
            let received: Vec<u32> = h.received.iter().flatten().copied().collect();
            self.message(8, r.t, &json!({ "tick": r.tick, "requested": h.requested, "received": received }))?;
        }
        self.summary.ticks += 1;
        if r.t - self.chunk_t >= CHUNK_CLOSE_S || self.chunk_bytes >= self.chunk_limit {
            self.chunk_t = r.t;
            self.chunk_bytes = 0;
            self.writer.flush().map_err(|e| self.write_error(e))?;
        }
        Ok(())
    }

    fn write_error(&self, e: mcap::McapError) -> LogError {
        LogError::Write { path: self.path.display().to_string(), reason: e.to_string() }
    }

    fn run(mut self, mut consumer: rtrb::Consumer<Record>) -> Result<LogSummary, LogError> {
        loop {
            let mut any = false;
            while let Ok(r) = consumer.pop() {
                self.record(&r)?;
                any = true;
            }
            if consumer.is_abandoned() && consumer.is_empty() {
                break;
            }
            if !any {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        let run = BTreeMap::from([
            ("ticks".to_owned(), self.summary.ticks.to_string()),
            ("dropped".to_owned(), self.dropped.load(Ordering::Relaxed).to_string()),
        ]);
        let metadata = mcap::records::Metadata { name: RUN_METADATA.into(), metadata: run };
        self.writer.write_metadata(&metadata).map_err(|e| self.write_error(e))?;
        self.writer.finish().map_err(|e| self.write_error(e))?;
        Ok(self.summary)
    }
}

pub fn request_name(r: Request) -> &'static str {
    match r {
        Request::Balance => "balance",
        Request::Stop => "stop",
        Request::EStop => "estop",
        Request::Reset => "reset",
    }
}

pub fn parse_request(s: &str) -> Option<Request> {
    [Request::Balance, Request::Stop, Request::EStop, Request::Reset].into_iter().find(|r| request_name(*r) == s)
}

fn cause_name(c: Cause) -> String {
    match c {
        Cause::Request(r) => format!("request:{}", request_name(r)),
        Cause::Fault(f) => format!("fault:{}", f.name()),
        Cause::TransitionDone => "transition-done".into(),
        Cause::HoldDone => "hold-done".into(),
    }
}
