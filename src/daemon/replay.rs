//! `ballbot replay FILE`: re-run the controllers and the supervisor on the sensor frames,
//! link counters and operator inputs a `ballbotd` log recorded, and compare every command
//! with the logged one (bit for bit: in simulation a replay is identical).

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
    seen: u8,
}

/// What the replay found.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    pub ticks: u64,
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

/// Replay the log at `path`.
pub fn replay(path: &Path) -> Result<ReplayReport, ReplayError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| ReplayError::Read { path: p.clone(), reason: e.to_string() })?;
    let format = |reason: String| ReplayError::Format { path: p.clone(), reason };
    let stream = mcap::MessageStream::new(&bytes).map_err(|e| format(e.to_string()))?;
    let mut config_text = None;
    let mut ticks: Vec<Logged> = Vec::new();
    for m in stream {
        // A log cut short (SIGKILL) replays up to its last whole chunk.
        let Ok(m) = m else { break };
        let v: Value = serde_json::from_slice(&m.data).map_err(|e| format(format!("{}: {e}", m.channel.topic)))?;
        if m.channel.topic == "/config" {
            config_text = v["toml"].as_str().map(str::to_owned);
            continue;
        }
        let Some(k) = v["tick"].as_u64() else { continue };
        let k = k as usize;
        if ticks.len() <= k {
            ticks.resize(k + 1, Logged::default());
        }
        let Some(t) = ticks.get_mut(k) else { continue };
        match m.channel.topic.as_str() {
            "/sensors" => {
                t.seen |= 1;
                if v["received"].as_bool() == Some(true) {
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
            }
            "/command" => {
                t.seen |= 2;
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
                t.seen |= 4;
                t.mode = v["mode"].as_str().unwrap_or_default().to_owned();
                let stats = |l: &Value| {
                    let c = |k: &str| l[k].as_u64().unwrap_or(0);
                    LinkStats {
                        received: c("received"),
                        lost: c("lost"),
                        corrupt: c("corrupt"),
                        replayed: c("replayed"),
                        foreign: c("foreign"),
                        overflow: c("overflow"),
                    }
                };
                t.link = stats(&v["link"]);
                let boards = v["drivers"].as_array().map_or(&[][..], Vec::as_slice);
                t.drivers.n = boards.len().min(t.drivers.links.len());
                t.drivers.base = v["base_driver"].as_u64().unwrap_or(0) as usize;
                for (slot, b) in t.drivers.links.iter_mut().zip(boards) {
                    *slot = stats(b);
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
                for (slot, k) in
                    t.handoff.received.iter_mut().zip(v["received"].as_array().map_or(&[][..], Vec::as_slice))
                {
                    *slot = k.as_u64().and_then(|k| u32::try_from(k).ok());
                }
            }
            _ => {}
        }
    }
    // Only whole ticks (a cut log may end mid-tick).
    let whole = ticks.iter().take_while(|t| t.seen == 7).count();
    ticks.truncate(whole);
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
