//! `ballbot replay FILE`: re-run the controllers and the supervisor on the sensor frames,
//! link counters and operator inputs a `ballbotd` log recorded, and compare every command
//! with the logged one (bit for bit: in simulation a replay is identical).
//!
//! The log is verified first: every chunk's CRC, the sections' CRCs, the summary's message
//! counts, the daemon's closing record, and every tick whole and in sequence. Any gap or
//! damage is an error naming it, unless the replay is asked to allow gaps: then it replays
//! the ticks before the first gap (the controllers' state is not in the log, so nothing after
//! a gap can be replayed truly) and reports every tick it skipped.

use std::collections::BTreeMap;
use std::path::Path;

use ballbot_io::{
    ActuatorCommand, DriverLinks, LegCommand, LinkStats, SensorFrame, Transport, TransportError, MAX_ARM,
};
use serde_json::Value;
use thiserror::Error;

use ballbot_arms::Arm;

use super::core::{Core, CoreError, EeTarget, Target, TickInputs};
use super::log::parse_request;
use super::wholebody::HandOff;
use crate::config::{Config, ConfigError};

#[derive(Debug, Error)]
pub enum ReplayError {
    #[error("cannot read {path}: {reason}")]
    Read { path: String, reason: String },
    #[error("{path} is damaged or has gaps: {problems}; nothing replayed (--allow-gaps replays the ticks before the first gap)")]
    Damaged { path: String, problems: String },
    #[error(transparent)]
    Log(#[from] super::log::LogError),
    #[error("{path} is not a ballbotd log: {reason}")]
    Format { path: String, reason: String },
    #[error("logged config: {0}")]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Core(#[from] CoreError),
}

/// One logged tick.
#[derive(Clone, Debug, Default)]
struct Logged {
    frame: Option<SensorFrame>,
    link: LinkStats,
    drivers: DriverLinks,
    inputs: TickInputs,
    handoff: HandOff,
    command: ActuatorCommand,
    mode: String,
    /// The tick's channels seen ([`WHOLE`] when all of them).
    seen: u8,
    /// A channel seen twice for this tick.
    twice: bool,
}

/// Every channel a tick writes: /sensors, /command, /estimates, /supervisor, /timing.
const WHOLE: u8 = 0b11111;

/// How to replay.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplayOptions {
    /// Replay the ticks before the first gap or damage instead of refusing the log.
    pub allow_gaps: bool,
}

/// What the replay found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// Ticks replayed (from tick 0, in sequence).
    pub ticks: u64,
    /// Ticks the run logged (by the daemon's closing record, or the last tick found).
    pub logged_ticks: u64,
    /// Tick ranges (inclusive) missing from the log.
    pub missing: Vec<(u64, u64)>,
    /// Ticks in the log but after the first gap, so not replayed.
    pub after_gap: u64,
    /// The damage and gaps found (empty: the log is whole).
    pub problems: Vec<String>,
    /// Ticks whose command differs from the log (any bit).
    pub differing: u64,
    pub first_difference: Option<u64>,
    /// Largest absolute torque difference (N m).
    pub max_difference: f64,
    /// Ticks whose supervisor mode differs.
    pub mode_differences: u64,
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn fill<const N: usize>(v: &Value, out: &mut [f64; N]) {
    if let Some(a) = v.as_array() {
        for (o, x) in out.iter_mut().zip(a) {
            *o = num(x);
        }
    }
}

fn pair(v: &Value) -> [f64; 2] {
    let mut out = [0.0; 2];
    fill(v, &mut out);
    out
}

struct ReplayTransport {
    ticks: Vec<Logged>,
    k: usize,
    period: f64,
    commands: Vec<ActuatorCommand>,
}

impl Transport for ReplayTransport {
    fn read(&mut self) -> Result<SensorFrame, TransportError> {
        match self.ticks.get(self.k) {
            Some(t) => t.frame.ok_or(TransportError::Timeout),
            None => Err(TransportError::Disconnected { reason: "end of log".into() }),
        }
    }
    fn write(&mut self, command: &ActuatorCommand) -> Result<(), TransportError> {
        self.commands.push(*command);
        self.k += 1;
        Ok(())
    }
    fn period(&self) -> f64 {
        self.period
    }
    fn link(&self) -> LinkStats {
        self.ticks.get(self.k).map(|t| t.link).unwrap_or_default()
    }
    fn drivers(&self) -> DriverLinks {
        self.ticks.get(self.k).map(|t| t.drivers).unwrap_or_default()
    }
}

fn command_difference(a: &ActuatorCommand, b: &ActuatorCommand) -> Option<f64> {
    let va = a.drive.iter().chain(std::iter::once(&a.yaw)).chain(a.arm.iter());
    let vb = b.drive.iter().chain(std::iter::once(&b.yaw)).chain(b.arm.iter());
    let mut differs = a.legs != b.legs;
    let mut max = 0.0f64;
    for (x, y) in va.zip(vb) {
        if x.to_bits() != y.to_bits() {
            differs = true;
            max = max.max((x - y).abs());
        }
    }
    differs.then_some(max)
}

/// One tick's message on `topic` into its logged tick.
fn read_message(t: &mut Logged, topic: &str, v: &Value) {
    let bit = match topic {
        "/sensors" => 1,
        "/command" => 2,
        "/supervisor" => 4,
        "/estimates" => 8,
        "/timing" => 16,
        _ => 0,
    };
    t.twice |= t.seen & bit != 0;
    t.seen |= bit;
    match topic {
        "/sensors" if v["received"].as_bool() == Some(true) => {
            let mut f = SensorFrame {
                t: num(&v["t"]),
                seq: v["seq"].as_u64().unwrap_or(0),
                lean: pair(&v["lean"]),
                yaw: num(&v["yaw"]),
                ..SensorFrame::default()
            };
            fill(&v["rate"], &mut f.rate);
            f.ball_angle = pair(&v["ball_angle"]);
            f.n_arm = v["n_arm"].as_u64().unwrap_or(0).min(MAX_ARM as u64) as u32;
            f.legs_deployed = v["legs_deployed"].as_u64().unwrap_or(0) as u32;
            fill(&v["arm_position"], &mut f.arm_position);
            fill(&v["arm_position_incremental"], &mut f.arm_position_incremental);
            fill(&v["arm_torque"], &mut f.arm_torque);
            t.frame = Some(f);
        }
        "/command" => {
            let c = &mut t.command;
            c.seq = v["seq"].as_u64().unwrap_or(0);
            c.drive = pair(&v["drive"]);
            c.yaw = num(&v["yaw"]);
            fill(&v["arm"], &mut c.arm);
            c.legs = match v["legs"].as_u64() {
                Some(1) => LegCommand::Deploy,
                Some(2) => LegCommand::Retract,
                _ => LegCommand::Keep,
            };
        }
        "/supervisor" => {
            t.mode = v["mode"].as_str().unwrap_or_default().to_owned();
            let stats = |l: &Value| {
                let c = |k: &str| l[k].as_u64().unwrap_or(0);
                LinkStats {
                    received: c("received"),
                    lost: c("lost"),
                    corrupt: c("corrupt"),
                    replayed: c("replayed"),
                    out_of_window: c("out_of_window"),
                    unauthenticated: c("unauthenticated"),
                    foreign: c("foreign"),
                    resynchronised: c("resynchronised"),
                    refused_commands: c("refused_commands"),
                    overflow: c("overflow"),
                }
            };
            t.link = stats(&v["link"]);
            let boards = v["drivers"].as_array().map_or(&[][..], Vec::as_slice);
            t.drivers.n = boards.len().min(t.drivers.links.len());
            t.drivers.base = v["base_driver"].as_u64().unwrap_or(0) as usize;
            for ((slot, age), b) in t.drivers.links.iter_mut().zip(t.drivers.command_age.iter_mut()).zip(boards) {
                *slot = stats(b);
                *age = u8::try_from(b["command_age"].as_u64().unwrap_or(0)).unwrap_or(u8::MAX);
            }
        }
        "/inputs" => {
            t.inputs.overrun = v["overrun"].as_bool().unwrap_or(false);
            t.inputs.stalled = v["stalled"].as_bool().unwrap_or(false);
            t.inputs.request = v["request"].as_str().and_then(parse_request);
            if v["target"].is_object() {
                t.inputs.target = Some(Target { ball: pair(&v["target"]["ball"]), yaw: num(&v["target"]["yaw"]) });
            }
            let e = &v["ee"];
            if e.is_object() {
                let hand = if e["hand"].as_str() == Some("left") { Arm::Left } else { Arm::Right };
                let mut position = [0.0; 3];
                let mut orientation = [0.0; 4];
                fill(&e["position"], &mut position);
                fill(&e["orientation"], &mut orientation);
                t.inputs.ee = Some(EeTarget { hand, position, orientation, duration: num(&e["duration"]) });
            }
        }
        "/mpc" => {
            t.handoff.requested = v["requested"].as_bool();
            for (slot, k) in t.handoff.received.iter_mut().zip(v["received"].as_array().map_or(&[][..], Vec::as_slice))
            {
                *slot = k.as_u64().and_then(|k| u32::try_from(k).ok());
            }
        }
        _ => {}
    }
}

/// Tick ranges (inclusive) that are not whole, up to `logged` ticks: from the ticks found
/// (a map, so that a forged tick number costs no memory).
fn missing_ranges(ticks: &BTreeMap<u64, Logged>, logged: u64) -> Vec<(u64, u64)> {
    let mut out: Vec<(u64, u64)> = Vec::new();
    let mut next = 0u64;
    for (&k, t) in ticks.range(..logged) {
        if k > next {
            match out.last_mut() {
                Some((_, end)) if *end + 1 == next => *end = k - 1,
                _ => out.push((next, k - 1)),
            }
        }
        if t.seen != WHOLE {
            match out.last_mut() {
                Some((_, end)) if *end + 1 == k => *end = k,
                _ => out.push((k, k)),
            }
        }
        next = k + 1;
    }
    if logged > next {
        match out.last_mut() {
            Some((_, end)) if *end + 1 == next => *end = logged - 1,
            _ => out.push((next, logged - 1)),
        }
    }
    out
}

/// Replay the log at `path`, verified first ([`ReplayOptions`]).
pub fn replay(path: &Path, options: ReplayOptions) -> Result<ReplayReport, ReplayError> {
    let p = path.display().to_string();
    super::log::check_unlocked(path)?;
    let bytes = std::fs::read(path).map_err(|e| ReplayError::Read { path: p.clone(), reason: e.to_string() })?;
    let format = |reason: String| ReplayError::Format { path: p.clone(), reason };
    let mut config_text = None;
    let mut ticks: BTreeMap<u64, Logged> = BTreeMap::new();
    let mut bad_json: Option<String> = None;
    let scanned = ballbot_io::mcap_scan::scan(&bytes, &mut |channel, _, data| {
        // The views derived from the ticks (/tf, /log: Foxglove's protobuf messages) replay
        // nothing; a tick missing from the JSON channels is found below.
        if channel.message_encoding != "json" {
            return;
        }
        let Ok(v) = serde_json::from_slice::<Value>(data) else {
            bad_json.get_or_insert_with(|| channel.topic.clone());
            return;
        };
        if channel.topic == "/config" {
            config_text = v["toml"].as_str().map(str::to_owned);
            return;
        }
        if let Some(k) = v["tick"].as_u64() {
            read_message(ticks.entry(k).or_default(), &channel.topic, &v);
        }
    });
    if let Some(topic) = bad_json {
        return Err(format(format!("{topic}: a message that is not JSON")));
    }
    let mut problems: Vec<String> = scanned.damage.iter().map(ToString::to_string).collect();
    let run = scanned.metadata.iter().find(|(name, _)| name == super::log::RUN_METADATA).map(|(_, m)| m);
    let closing = |k: &str| run.and_then(|m| m.get(k)).and_then(|v| v.parse::<u64>().ok());
    let found = ticks.last_key_value().map_or(0, |(&k, _)| k.saturating_add(1));
    let logged_ticks = closing("ticks").unwrap_or(found).max(found);
    if let Some(d) = closing("dropped").filter(|&d| d > 0) {
        problems.push(format!("the daemon dropped {d} ticks' records (its log queue was full)"));
    }
    let twice: Vec<u64> = ticks.iter().filter(|(_, t)| t.twice).map(|(&k, _)| k).collect();
    if let Some(k) = twice.first() {
        problems.push(format!("{} ticks logged twice (first {k})", twice.len()));
    }
    let missing = missing_ranges(&ticks, logged_ticks);
    if !missing.is_empty() {
        let n: u64 = missing.iter().map(|(a, b)| b - a + 1).sum();
        let shown: Vec<String> = missing.iter().take(8).map(|(a, b)| format!("{a}..={b}")).collect();
        let more = if missing.len() > 8 { format!(" and {} more ranges", missing.len() - 8) } else { String::new() };
        problems.push(format!("{n} of {logged_ticks} ticks missing: {}{more}", shown.join(", ")));
    }
    if !problems.is_empty() && !options.allow_gaps {
        return Err(ReplayError::Damaged { path: p.clone(), problems: problems.join("; ") });
    }
    // The ticks before the first gap (all of them in a whole log).
    let whole = (0u64..).zip(ticks.iter()).take_while(|(k, (&at, t))| *k == at && t.seen == WHOLE && !t.twice).count();
    let after_gap = ticks.values().skip(whole).filter(|t| t.seen == WHOLE).count() as u64;
    let ticks: Vec<Logged> = ticks.into_values().take(whole).collect();
    let config = Config::from_toml(&config_text.ok_or_else(|| format("no /config message".into()))?)?;
    // A whole-body task's MPC thread is replayed in the tick: each step computed when it was
    // requested, its plan delivered at the tick the log says it arrived.
    let handoffs: Option<Vec<HandOff>> = config.plan.mpc_thread.then(|| ticks.iter().map(|t| t.handoff).collect());
    let logged_commands: Vec<ActuatorCommand> = ticks.iter().map(|t| t.command).collect();
    let logged_modes: Vec<String> = ticks.iter().map(|t| t.mode.clone()).collect();
    let inputs: Vec<TickInputs> = ticks.iter().map(|t| t.inputs).collect();
    let transport = ReplayTransport { ticks, k: 0, period: config.period(), commands: Vec::with_capacity(whole) };
    let mut core = Core::replaying(&config, transport, handoffs)?;
    let mut report = ReplayReport {
        ticks: whole as u64,
        logged_ticks,
        missing,
        after_gap,
        problems,
        differing: 0,
        first_difference: None,
        max_difference: 0.0,
        mode_differences: 0,
    };
    for (k, i) in inputs.iter().enumerate() {
        let r = core.tick(i)?;
        if logged_modes.get(k).map(String::as_str) != Some(r.mode.name()) {
            report.mode_differences += 1;
        }
    }
    for (k, (replayed, logged)) in core.transport().commands.iter().zip(&logged_commands).enumerate() {
        if let Some(d) = command_difference(replayed, logged) {
            report.differing += 1;
            report.first_difference.get_or_insert(k as u64);
            report.max_difference = report.max_difference.max(d);
        }
    }
    Ok(report)
}
