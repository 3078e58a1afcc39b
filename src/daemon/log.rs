//! The telemetry of every tick, written off the control thread: the control thread pushes a
//! fixed-size [`Record`] into a preallocated lock-free SPSC ring (rtrb: no allocation, no
//! lock, never blocks; a full ring counts a drop), and a writer thread encodes each tick's
//! messages ([`crate::messages`], JSON with generated schemas) once, and writes them to the
//! MCAP log ([`ballbot_io::McapLog`], zstd-chunked and indexed) and to the live Foxglove view
//! ([`super::live`]) on the same channels: /config and /robot_description (once; every second
//! live), /sensors, /command, /estimates, /supervisor, /timing every tick; /inputs, /events and
//! /mpc when there are some; /tf (`foxglove.FrameTransforms`, forward kinematics of the
//! measured configuration) at 50 Hz or more; /log (`foxglove.Log`), one per event. Message
//! times are the realtime clock at the start plus the loop clock's offset.
//!
//! Logs are never lost: a log is created new (never over an existing file; `--log-dir` names
//! each run's file by its start time and pid), held under an exclusive lock while it is
//! written, its chunk closed at least every [`CHUNK_CLOSE_S`] of log time (SIGKILL loses at
//! most that much), and closed with a `ballbotd.run` metadata record of the ticks written and
//! dropped, which `ballbot replay` checks.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use ballbot_io::{Chunking, LogClock, LogOptions, McapLog, Schema, MAX_DRIVERS};
use foxglove::messages::{log::Level, Timestamp};
use foxglove::Encode;
use serde::Serialize;
use thiserror::Error;

use super::core::Record;
use super::live::{FrameTree, Live, Topic};
use crate::messages as msg;
use crate::supervisor::{Cause, EventKind, Mode, Request};

/// Longest log time a chunk stays open (s): what a SIGKILL can lose.
pub const CHUNK_CLOSE_S: f64 = 1.0;

/// Name of the metadata record that closes a whole log: ticks written and dropped.
pub const RUN_METADATA: &str = "ballbotd.run";

/// Slowest rate of the frame tree on /tf (Hz).
pub const TF_MIN_HZ: f64 = 50.0;

/// Period of the live view's repeats of /config and /robot_description, for clients that
/// connect later (s).
const LIVE_REPEAT_S: f64 = 1.0;

#[derive(Debug, Error)]
pub enum LogError {
    #[error(transparent)]
    Mcap(#[from] ballbot_io::LogError),
    #[error("cannot open log {path}: {reason}")]
    Open { path: String, reason: String },
    #[error("the live view's frame tree: {0}")]
    FrameTree(String),
    #[error("cannot start the log writer thread: {0}")]
    Thread(String),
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

/// Refuse a log that a running daemon holds (its writer's exclusive lock).
pub fn check_unlocked(path: &Path) -> Result<(), LogError> {
    let p = path.display().to_string();
    let file = File::open(path).map_err(|e| LogError::Open { path: p.clone(), reason: e.to_string() })?;
    match file.try_lock_shared() {
        Ok(()) => Ok(()),
        Err(std::fs::TryLockError::WouldBlock) => Err(ballbot_io::LogError::Locked { path: p }.into()),
        Err(std::fs::TryLockError::Error(e)) => Err(LogError::Open { path: p, reason: format!("lock: {e}") }),
    }
}

/// What the writer wrote.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LogSummary {
    pub ticks: u64,
    /// Messages written to the file.
    pub messages: u64,
}

/// The writer thread; [`LogWriter::finish`] waits for it to drain the ring and close the file.
pub struct LogWriter {
    handle: JoinHandle<Result<LogSummary, LogError>>,
    path: Option<PathBuf>,
}

impl LogWriter {
    /// The file being written, if any.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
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
        match path {
            Some(p) => std::fs::remove_file(&p).map_err(|e| {
                ballbot_io::LogError::Write { path: p.display().to_string(), reason: format!("remove: {e}") }.into()
            }),
            None => Ok(()),
        }
    }
}

/// The channels, in the order both outputs declare them.
#[derive(Clone, Copy)]
enum Ch {
    Config,
    Sensors,
    Command,
    Estimates,
    Supervisor,
    Timing,
    Inputs,
    Events,
    Mpc,
    RobotDescription,
    Tf,
    Log,
}

/// The telemetry's channels, indexed by [`Ch`].
pub fn topics() -> Vec<Topic> {
    vec![
        Topic::json::<msg::Config>(),
        Topic::json::<msg::Sensors>(),
        Topic::json::<msg::Command>(),
        Topic::json::<msg::Estimates>(),
        Topic::json::<msg::Supervisor>(),
        Topic::json::<msg::Timing>(),
        Topic::json::<msg::Inputs>(),
        Topic::json::<msg::Events>(),
        Topic::json::<msg::MpcHandOff>(),
        Topic::json::<msg::RobotDescription>(),
        Topic::foxglove::<foxglove::messages::FrameTransforms>("/tf"),
        Topic::foxglove::<foxglove::messages::Log>("/log"),
    ]
}

/// Where the telemetry goes: the MCAP file (created new, locked) and the live view.
pub struct Outputs<'a> {
    pub file: Option<&'a Path>,
    pub live: Option<Live>,
}

impl<'a> Outputs<'a> {
    /// The file only.
    pub fn file(path: &'a Path) -> Outputs<'a> {
        Outputs { file: Some(path), live: None }
    }
}

/// Start the writer on `outputs`; `config` (TOML) goes to /config for replays.
pub fn start(
    outputs: Outputs<'_>,
    config: &str,
    chunk_kib: u64,
    queue_ticks: usize,
) -> Result<(LogSink, LogWriter), LogError> {
    let topics = topics();
    let file = match outputs.file {
        Some(path) => {
            let create = |reason: String| ballbot_io::LogError::Create { path: path.display().to_string(), reason };
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir).map_err(|e| create(format!("directory {}: {e}", dir.display())))?;
            }
            // Chunks are closed by the writer at tick boundaries (`Writer::record`), so that a
            // killed log holds whole ticks only.
            let mut log = McapLog::create_new(path, LogOptions { library: "ballbotd", chunking: Chunking::Manual })?;
            let mut channels = Vec::with_capacity(topics.len());
            for t in &topics {
                let schema = Schema { name: &t.schema_name, encoding: &t.schema_encoding, data: &t.schema };
                channels.push(log.channel(t.topic, Some(&schema), &t.message_encoding, &BTreeMap::new())?);
            }
            Some(FileLog { log, channels })
        }
        None => None,
    };
    let parsed = crate::config::Config::from_toml(config).ok();
    // Driver boards are logged by name (the record holds their config index), named once here.
    let configured: Vec<String> =
        parsed.as_ref().map(|c| c.transport.udp.drivers.iter().map(|d| d.name.clone()).collect()).unwrap_or_default();
    let drivers: Arc<[String]> =
        (0..MAX_DRIVERS).map(|i| configured.get(i).cloned().unwrap_or_else(|| format!("driver{i}"))).collect();
    let variant = parsed.as_ref().map_or(ballbot_model::ballbot::Variant::SevenDof, super::core::variant);
    let rate_hz = parsed.as_ref().map_or(500.0, |c| c.control.rate_hz);
    let urdf = variant.urdf();
    let model = ballbot_model::Model::from_urdf_str(urdf).map_err(|e| LogError::FrameTree(e.to_string()))?;
    let tree = FrameTree::new(urdf, model).map_err(LogError::FrameTree)?;
    // The once-only messages, encoded once: written at the start, repeated to live clients.
    let encode = |m: Result<Vec<u8>, serde_json::Error>| {
        m.map_err(|e| {
            LogError::from(ballbot_io::LogError::Write { path: "(log)".into(), reason: format!("encode: {e}") })
        })
    };
    let config_msg = encode(serde_json::to_vec(&msg::Config { toml: config }))?;
    let description_msg = encode(serde_json::to_vec(&msg::RobotDescription { data: urdf }))?;
    let dropped = Arc::new(AtomicU64::new(0));
    let path = file.as_ref().map(|f| f.log.path().to_path_buf());
    let mut writer = Writer {
        file,
        live: outputs.live,
        summary: LogSummary::default(),
        drivers,
        dropped: Arc::clone(&dropped),
        chunk_t: 0.0,
        chunk_bytes: 0,
        chunk_limit: chunk_kib * 1024,
        tree,
        tf_every: ((rate_hz / TF_MIN_HZ).floor() as u64).max(1),
        buf: Vec::with_capacity(4096),
        config_msg,
        description_msg,
        repeated_ns: 0,
    };
    writer.write_once(LogClock::wall().start_ns())?;
    let (producer, consumer) = rtrb::RingBuffer::new(queue_ticks);
    let handle = std::thread::Builder::new()
        .name("ballbotd-log".into())
        .spawn(move || writer.run(consumer))
        .map_err(|e| LogError::Thread(e.to_string()))?;
    Ok((LogSink { producer, dropped }, LogWriter { handle, path }))
}

struct FileLog {
    log: McapLog,
    channels: Vec<ballbot_io::Channel>,
}

struct Writer {
    file: Option<FileLog>,
    live: Option<Live>,
    summary: LogSummary,
    /// Every board index's name.
    drivers: Arc<[String]>,
    dropped: Arc<AtomicU64>,
    /// Log time the open chunk began (s).
    chunk_t: f64,
    /// Uncompressed bytes in the open chunk, and the size that closes it.
    chunk_bytes: u64,
    chunk_limit: u64,
    tree: FrameTree,
    /// Ticks between frame trees.
    tf_every: u64,
    /// The message being encoded (reused).
    buf: Vec<u8>,
    /// /config and /robot_description, encoded.
    config_msg: Vec<u8>,
    description_msg: Vec<u8>,
    /// Log time of the live view's last repeat of /config and /robot_description (ns).
    repeated_ns: u64,
}

impl Writer {
    /// Write the message in `buf` on `ch` to both outputs.
    fn emit(&mut self, ch: Ch, time_ns: u64) -> Result<(), LogError> {
        if let Some(f) = self.file.as_mut() {
            if let Some(&c) = f.channels.get(ch as usize) {
                f.log.write(c, time_ns, &self.buf)?;
                self.summary.messages += 1;
                self.chunk_bytes += self.buf.len() as u64;
            }
        }
        if let Some(l) = &self.live {
            l.send(ch as usize, time_ns, &self.buf);
        }
        Ok(())
    }

    /// Encode `message` into `buf` and emit it.
    fn json<T: Serialize>(&mut self, ch: Ch, time_ns: u64, message: &T) -> Result<(), LogError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, message).map_err(|e| self.encode_error(e.to_string()))?;
        self.emit(ch, time_ns)
    }

    fn foxglove<T: Encode>(&mut self, ch: Ch, time_ns: u64, message: &T) -> Result<(), LogError> {
        self.buf.clear();
        message.encode(&mut self.buf).map_err(|e| self.encode_error(e.to_string()))?;
        self.emit(ch, time_ns)
    }

    fn encode_error(&self, reason: String) -> LogError {
        let path = self.file.as_ref().map_or_else(|| "(live view)".into(), |f| f.log.path().display().to_string());
        ballbot_io::LogError::Write { path, reason: format!("encode: {reason}") }.into()
    }

    /// /config and /robot_description: into the file once, and live.
    fn write_once(&mut self, time_ns: u64) -> Result<(), LogError> {
        for (ch, bytes) in [(Ch::Config, self.config_msg.clone()), (Ch::RobotDescription, self.description_msg.clone())]
        {
            self.buf = bytes;
            self.emit(ch, time_ns)?;
        }
        self.repeated_ns = time_ns;
        Ok(())
    }

    /// The live view's repeat of the once-only channels, for clients that joined since.
    fn repeat_live(&mut self, time_ns: u64) {
        let Some(live) = &self.live else { return };
        if time_ns.saturating_sub(self.repeated_ns) < (LIVE_REPEAT_S * 1e9) as u64 || live.clients() == 0 {
            return;
        }
        self.repeated_ns = time_ns;
        live.send(Ch::Config as usize, time_ns, &self.config_msg);
        live.send(Ch::RobotDescription as usize, time_ns, &self.description_msg);
    }

    fn record(&mut self, r: &Record) -> Result<(), LogError> {
        self.summary.ticks += 1;
        // A live view with nobody watching and no file: nothing to encode.
        if self.file.is_none() && self.live.as_ref().is_none_or(|l| l.clients() == 0) {
            return Ok(());
        }
        let ns = r.log_ns;
        let f = &r.frame;
        let n = (f.n_arm as usize).min(f.arm_position.len());
        let sensors = msg::Sensors {
            tick: r.tick,
            received: r.received,
            fresh: r.fresh,
            t: f.t,
            seq: f.seq,
            lean: f.lean,
            yaw: f.yaw,
            rate: f.rate,
            ball_angle: f.ball_angle,
            n_arm: f.n_arm,
            legs_deployed: f.legs_deployed,
            arm_position: used(&f.arm_position, n),
            arm_position_incremental: used(&f.arm_position_incremental, n),
            arm_torque: used(&f.arm_torque, n),
        };
        self.json(Ch::Sensors, ns, &sensors)?;
        let c = &r.command;
        let command = msg::Command {
            tick: r.tick,
            seq: c.seq,
            drive: c.drive,
            yaw: c.yaw,
            arm: used(&c.arm, n),
            legs: c.legs as u32,
        };
        self.json(Ch::Command, ns, &command)?;
        let estimates = msg::Estimates {
            tick: r.tick,
            ball: r.ball,
            ball_ref: r.ball_ref,
            ball_error: r.ball_error(),
            lean_command: r.lean_command,
            com_lean: r.com_lean,
            payload_kg: r.payload_kg,
            hands: r.hands,
            task_mode: r.task_mode,
        };
        self.json(Ch::Estimates, ns, &estimates)?;
        let names = Arc::clone(&self.drivers);
        let drivers = r
            .drivers
            .active()
            .iter()
            .zip(names.iter())
            .enumerate()
            .map(|(i, (l, name))| msg::DriverLink {
                name,
                received: l.received,
                lost: l.lost,
                corrupt: l.corrupt,
                replayed: l.replayed,
                out_of_window: l.out_of_window,
                unauthenticated: l.unauthenticated,
                foreign: l.foreign,
                resynchronised: l.resynchronised,
                refused_commands: l.refused_commands,
                command_age: r.drivers.command_age.get(i).copied().unwrap_or(0),
            })
            .collect();
        let supervisor = msg::Supervisor {
            tick: r.tick,
            mode: r.mode.name(),
            legs_phase: r.legs_phase,
            loss_run: r.loss_run,
            link: (&r.link).into(),
            drivers,
            base_driver: r.drivers.base,
        };
        self.json(Ch::Supervisor, ns, &supervisor)?;
        let timing = msg::Timing {
            tick: r.tick,
            wall_ns: r.wall_ns,
            late_ns: r.late_ns,
            compute_ns: r.compute_ns,
            overrun: r.inputs.overrun,
            arms_ran: r.arms_ran,
        };
        self.json(Ch::Timing, ns, &timing)?;
        let i = &r.inputs;
        if i.request.is_some() || i.target.is_some() || i.ee.is_some() || i.overrun || i.stalled {
            let inputs = msg::Inputs {
                tick: r.tick,
                overrun: i.overrun,
                stalled: i.stalled,
                request: i.request.map(request_name),
                target: i.target.map(|t| msg::Target { ball: t.ball, yaw: t.yaw }),
                ee: i.ee.map(|e| msg::EeTarget {
                    hand: e.hand.prefix(),
                    position: e.position,
                    orientation: e.orientation,
                    duration: e.duration,
                }),
                refused: r.input_result.map(|e| e.to_string()),
            };
            self.json(Ch::Inputs, ns, &inputs)?;
        }
        let kinds: Vec<EventKind> = r.events.iter().flatten().map(|e| e.kind).collect();
        if !kinds.is_empty() {
            let driver_names: Vec<&str> = kinds
                .iter()
                .map(|k| match k {
                    EventKind::Driver { driver, .. } => {
                        names.get(usize::from(*driver)).map_or("driver?", String::as_str)
                    }
                    _ => "",
                })
                .collect();
            let events = kinds
                .iter()
                .zip(driver_names.iter().copied())
                .map(|(k, name)| match *k {
                    EventKind::Fault { fault, count } => msg::Event::Fault { fault: fault.name(), count },
                    EventKind::Driver { fault, count, .. } => {
                        msg::Event::DriverFault { fault: fault.name(), driver: name, count }
                    }
                    EventKind::Mode { from, to, cause } => {
                        msg::Event::ModeChange { from: from.name(), to: to.name(), cause: cause_name(cause) }
                    }
                    EventKind::JointLimit { arm, joint } => {
                        msg::Event::JointLimit { joint_limit: format!("{}_j{joint}", arm.prefix()) }
                    }
                })
                .collect();
            self.json(Ch::Events, ns, &msg::Events { tick: r.tick, events })?;
            for (k, name) in kinds.iter().zip(driver_names.iter().copied()) {
                let (level, message) = log_line(k, name);
                let line = foxglove::messages::Log {
                    timestamp: Some(timestamp(ns)),
                    level: level as i32,
                    message,
                    name: "ballbotd".into(),
                    file: String::new(),
                    line: 0,
                };
                self.foxglove(Ch::Log, ns, &line)?;
            }
        }
        let h = &r.handoff;
        if !h.is_empty() {
            let received = h.received.iter().flatten().copied().collect();
            self.json(Ch::Mpc, ns, &msg::MpcHandOff { tick: r.tick, requested: h.requested, received })?;
        }
        if r.tick.is_multiple_of(self.tf_every) {
            let tf = self.tree.transforms(r, ns).map_err(LogError::FrameTree)?;
            self.foxglove(Ch::Tf, ns, &tf)?;
        }
        self.repeat_live(ns);
        if r.t - self.chunk_t >= CHUNK_CLOSE_S || self.chunk_bytes >= self.chunk_limit {
            self.chunk_t = r.t;
            self.chunk_bytes = 0;
            if let Some(f) = self.file.as_mut() {
                f.log.close_chunk()?;
            }
        }
        Ok(())
    }

    fn run(mut self, mut consumer: rtrb::Consumer<Record>) -> Result<LogSummary, LogError> {
        let outcome = self.drain(&mut consumer);
        if let Some(live) = self.live.take() {
            live.stop();
        }
        outcome?;
        if let Some(mut f) = self.file.take() {
            let run = BTreeMap::from([
                ("ticks".to_owned(), self.summary.ticks.to_string()),
                ("dropped".to_owned(), self.dropped.load(Ordering::Relaxed).to_string()),
            ]);
            f.log.metadata(RUN_METADATA, run)?;
            f.log.finish()?;
        }
        Ok(self.summary)
    }

    fn drain(&mut self, consumer: &mut rtrb::Consumer<Record>) -> Result<(), LogError> {
        loop {
            let mut any = false;
            while let Ok(r) = consumer.pop() {
                self.record(&r)?;
                any = true;
            }
            if consumer.is_abandoned() && consumer.is_empty() {
                return Ok(());
            }
            if !any {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
    }
}

/// The arm joints in use.
fn used(a: &[f64], n: usize) -> &[f64] {
    a.get(..n).unwrap_or(&[])
}

fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

/// An event as a line of Foxglove's log panel.
fn log_line(k: &EventKind, driver: &str) -> (Level, String) {
    match *k {
        EventKind::Fault { fault, count } => (Level::Warning, format!("fault {} (count {count})", fault.name())),
        EventKind::Driver { fault, count, .. } => {
            (Level::Warning, format!("driver board {driver}: fault {} (count {count})", fault.name()))
        }
        EventKind::Mode { from, to, cause } => {
            let level = if to == Mode::EStop { Level::Error } else { Level::Info };
            (level, format!("mode {} -> {} ({})", from.name(), to.name(), cause_name(cause)))
        }
        EventKind::JointLimit { arm, joint } => {
            (Level::Warning, format!("joint limit reached: {}_j{joint}", arm.prefix()))
        }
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
