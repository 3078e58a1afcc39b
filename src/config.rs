//! Configuration of `ballbotd` (SPEC.md §4 executive, §9): TOML, every key documented in
//! `deploy/ballbotd.toml` (which is also the embedded default). Config files are layers over
//! that default, each holding only the keys it changes (`deploy/robot.toml`, `deploy/sim.toml`).
//! Unknown keys and bad values are errors that name the key, and the file.

use std::net::SocketAddr;

use ballbot_io::auth::{KeyError, LinkKey};
use ballbot_io::udp::{ChannelSet, DriverSpec};
use ballbot_io::MAX_DRIVERS;
use ballbot_sim::ModelError;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

/// The documented default configuration, embedded: the daemon runs on it without `--config`.
pub const DEFAULT_TOML: &str = include_str!("../deploy/ballbotd.toml");

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {reason}")]
    Read { path: String, reason: String },
    /// TOML syntax, an unknown key or a value of the wrong type (the message names the key).
    #[error("config: {0}")]
    Parse(String),
    #[error("config key `{key}` = {value}: {reason}")]
    Invalid { key: &'static str, value: String, reason: &'static str },
    /// A bad key of one `[[transport.udp.drivers]]` table (`index` counts from 0).
    #[error("config key `transport.udp.drivers[{index}].{key}` = {value}: {reason}")]
    Driver { index: usize, key: &'static str, value: String, reason: String },
    #[error("config key `transport.udp.drivers`: channel `{channel}` is owned by no board")]
    Unowned { channel: String },
    /// `transport.udp.key_file` names no usable key.
    #[error("config key `transport.udp.key_file`: {0}")]
    Key(#[from] KeyError),
    /// An override names a key inside something that is not a table of the config.
    #[error("config override `{key}`: {reason}")]
    Override { key: String, reason: &'static str },
    /// A layer's own fault (syntax, an unknown key, a value of the wrong type), named by file.
    #[error("{layer}: {source}")]
    Layer { layer: String, source: Box<ConfigError> },
}

/// A config as the daemon loads it: the embedded default with each file's keys laid over it.
#[derive(Clone, Debug, PartialEq)]
pub struct Loaded {
    pub config: Config,
    /// The effective TOML: what the log records and `ballbotd --print-config` prints.
    pub text: String,
    /// Where a relative `transport.udp.key_file` is taken from: the directory of the last file
    /// that set it, else of the last file (the current directory with none).
    pub key_dir: Option<PathBuf>,
}

impl Loaded {
    /// The link key of `transport.udp.key_file`, read and checked.
    pub fn link_key(&self) -> Result<Option<LinkKey>, ConfigError> {
        self.config.link_key(self.key_dir.as_deref())
    }
    pub fn key_path(&self) -> Option<PathBuf> {
        self.config.key_path(self.key_dir.as_deref())
    }
}

/// Largest config file read (bytes): the documented default is 12 KiB; a device or a runaway
/// file (`--config /dev/zero`) is refused, not read until memory runs out.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

fn read_capped(path: &Path) -> Result<String, String> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut text = String::new();
    file.take(MAX_CONFIG_BYTES + 1).read_to_string(&mut text).map_err(|e| e.to_string())?;
    if text.len() as u64 > MAX_CONFIG_BYTES {
        return Err(format!("larger than {MAX_CONFIG_BYTES} bytes"));
    }
    Ok(text)
}

/// Lay `layer` over `base`: tables merge key by key; any other value (an array of driver
/// tables included) replaces the base's whole.
fn merge(base: &mut toml::Table, layer: toml::Table) {
    for (key, value) in layer {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(l)) => merge(b, l),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub control: ControlConfig,
    pub realtime: RealtimeConfig,
    pub supervisor: SupervisorConfig,
    pub sim: SimSection,
    pub transport: TransportConfig,
    pub log: LogConfig,
    pub status: StatusConfig,
    pub services: ServicesConfig,
    pub plan: PlanConfig,
    pub foxglove: FoxgloveConfig,
}

/// The live view: the Foxglove WebSocket server.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FoxgloveConfig {
    /// "auto" (127.0.0.1:8765 on the simulator, off on the robot), "off", or `host:port`.
    pub listen: String,
}

/// Where `auto` serves the live view on the simulator.
pub const FOXGLOVE_SIM_LISTEN: &str = "127.0.0.1:8765";

impl FoxgloveConfig {
    /// The address to serve on, for a run on `transport`: `None` is off.
    pub fn address(&self, transport: TransportKind) -> Option<&str> {
        match (self.listen.as_str(), transport) {
            ("off", _) | ("auto", TransportKind::Udp) => None,
            ("auto", TransportKind::Sim) => Some(FOXGLOVE_SIM_LISTEN),
            (a, _) => Some(a),
        }
    }
}

/// A whole-body task of ch. 6 run once balancing: the offline plan (6.3.1) solved before the
/// loop starts, executed through the MPC (6.3.2).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanConfig {
    /// "" (none) or a whole-body experiment: wb-single-ee, wb-dual-ee, wb-base, wb-near-ee,
    /// wb-far-ee (their scenario tasks, without payloads).
    pub task: String,
    /// Time after the mode becomes `balancing` that the plan starts (s).
    pub start_s: f64,
    /// The MPC on its own thread (true) or inside the tick (deterministic, for simulation).
    pub mpc_thread: bool,
    /// Time after its knot begins by which an MPC step must reach the control loop (ms).
    pub mpc_deadline_ms: f64,
}

/// The whole-body tasks the daemon runs.
pub const PLAN_TASKS: [&str; 5] = ["wb-single-ee", "wb-dual-ee", "wb-base", "wb-near-ee", "wb-far-ee"];

/// The iceoryx2 services (`{prefix}/state`, `{prefix}/command`, `{prefix}/events`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServicesConfig {
    pub enabled: bool,
    pub prefix: String,
}

/// The base tick of the executive.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControlConfig {
    /// Base rate (Hz): 500 (2.3.2).
    pub rate_hz: f64,
    /// The arm loop runs every `arm_divider` base ticks.
    pub arm_divider: u64,
    /// Request balancing as soon as the daemon is up (otherwise it waits on its legs).
    pub balance_on_start: bool,
    /// The arm joints' safety check at their limits (4.4.1).
    pub safety_check: bool,
    /// How the COM-lean weighs a payload (one of [`PAYLOAD_SENSING`]): "none", the robot and
    /// the known hand loads (the default), or "two-dof-torque", a payload split between both
    /// hands weighed from the joint torques (3.2.3.1; the 2-DOF arms' lifts of 3.3).
    #[serde(default = "default_payload_sensing")]
    pub payload_sensing: String,
}

/// The values of `control.payload_sensing`.
pub const PAYLOAD_SENSING: [&str; 2] = ["none", "two-dof-torque"];

fn default_payload_sensing() -> String {
    "none".to_owned()
}

/// Real-time mode of the executive.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// SCHED_FIFO priority of the control thread (1..=99); 0 keeps normal scheduling.
    pub priority: u32,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) before the loop starts.
    pub lock_memory: bool,
    /// CPUs the control thread is pinned to (empty: no pinning).
    pub cpus: Vec<usize>,
}

/// Thresholds of the supervisor's fault reactions.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SupervisorConfig {
    /// Consecutive lost sensor frames before safe stop (libfranka stops after 20).
    pub max_lost_frames: u32,
    /// Tilt beyond which the supervisor stops safely (deg).
    pub lean_limit_deg: f64,
    /// Tilt beyond which the supervisor cuts the torques (e-stop, deg).
    pub estop_lean_deg: f64,
    /// IMU range: |lean| beyond this reading is out of range (deg).
    pub imu_lean_range_deg: f64,
    /// IMU range: |rate| beyond this is out of range (rad/s).
    pub imu_rate_range: f64,
    /// The IMU is stuck when this many consecutive readings are bit-identical.
    pub imu_stuck_ticks: u32,
    /// Consecutive ticks of a saturated drive or yaw torque before safe stop.
    pub saturation_ticks: u32,
    /// Consecutive overrun ticks before safe stop.
    pub overrun_streak: u32,
    /// Wall-clock time between two ticks beyond which the loop stalled (ms): a safe stop, on
    /// the simulator and on UDP alike.
    pub stall_ms: f64,
    /// Consecutive late or failed MPC steps before station keeping.
    pub mpc_fault_streak: u32,
    /// Time on the balance controller with the legs up before the mode is `balancing` (s).
    pub transition_s: f64,
    /// Time a safe stop holds station before the legs go down (s).
    pub hold_s: f64,
}

/// The built-in simulator (`--sim`, or `transport.kind = "sim"`).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSection {
    /// "7dof" or "2dof".
    pub variant: String,
    pub seed: u64,
    /// Sensor noise, bias and quantisation.
    pub noise: bool,
    /// How the simulated robot differs from the model the controller keeps (nominal when
    /// left out).
    #[serde(default)]
    pub model_error: ModelErrorSection,
}

/// `[sim.model_error]`: the plant's departures from the nominal URDF, in the config's units.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelErrorSection {
    pub body_mass_scale: f64,
    /// Forward (x) and up (z), m.
    pub body_com_offset_m: [f64; 2],
    pub arm_mass_scale: f64,
    pub ball_radius_scale: f64,
    pub drive_delay_ms: f64,
    pub current_lag_scale: f64,
    /// x, y (deg).
    pub imu_lean_bias_deg: [f64; 2],
    /// Descending toward +x, +y (deg).
    pub floor_slope_deg: [f64; 2],
    /// Coulomb friction between ball and floor (0: the ball never slips).
    pub floor_friction: f64,
    /// Rolling resistance, a fraction of the normal force.
    pub rolling_resistance: f64,
}

impl Default for ModelErrorSection {
    fn default() -> Self {
        ModelErrorSection::from(&ModelError::NOMINAL)
    }
}

impl From<&ModelError> for ModelErrorSection {
    fn from(e: &ModelError) -> Self {
        ModelErrorSection {
            body_mass_scale: e.body_mass_scale,
            body_com_offset_m: e.body_com_offset,
            arm_mass_scale: e.arm_mass_scale,
            ball_radius_scale: e.ball_radius_scale,
            drive_delay_ms: e.drive_delay * 1e3,
            current_lag_scale: e.current_lag_scale,
            imu_lean_bias_deg: e.imu_lean_bias.map(f64::to_degrees),
            floor_slope_deg: e.floor_slope.map(f64::to_degrees),
            floor_friction: e.floor_friction,
            rolling_resistance: e.rolling_resistance,
        }
    }
}

impl ModelErrorSection {
    /// The simulator's model error.
    pub fn model_error(&self) -> ModelError {
        ModelError {
            body_mass_scale: self.body_mass_scale,
            body_com_offset: self.body_com_offset_m,
            arm_mass_scale: self.arm_mass_scale,
            ball_radius_scale: self.ball_radius_scale,
            drive_delay: self.drive_delay_ms * 1e-3,
            current_lag_scale: self.current_lag_scale,
            imu_lean_bias: self.imu_lean_bias_deg.map(f64::to_radians),
            floor_slope: self.floor_slope_deg.map(f64::to_radians),
            floor_friction: self.floor_friction,
            rolling_resistance: self.rolling_resistance,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransportKind {
    Sim,
    Udp,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransportConfig {
    pub kind: TransportKind,
    pub udp: UdpConfig,
}

/// UDP to the motor drivers (crates/io/PROTOCOL.md).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UdpConfig {
    /// Local address the daemon binds.
    pub bind: SocketAddr,
    /// How long a read waits for the first board's sensor frame of a period (ms).
    pub timeout_ms: f64,
    /// From the period's first frame, how long a read waits for the other boards' (ms).
    pub assembly_ms: f64,
    /// The socket's receive buffer asked of the kernel (KiB): frames that come while the
    /// daemon is held off the CPU wait there, and what does not fit is dropped unread.
    pub receive_buffer_kib: u32,
    /// The robot's link key (PROTOCOL.md v3, authentication); relative to the directory of
    /// the config file that sets it. Absent or "": the link is unauthenticated.
    #[serde(default)]
    pub key_file: Option<PathBuf>,
    /// The drivers: only these peers are accepted.
    pub drivers: Vec<DriverEndpoint>,
}

/// One motor-driver board (PROTOCOL.md v3).
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverEndpoint {
    /// Unique name, used in the log and the status.
    pub name: String,
    /// The board's id on the wire (0..=15), unique.
    pub id: u8,
    pub address: SocketAddr,
    /// The channels it owns: `base`, `left_arm`, `right_arm`, or joints by URDF name
    /// (`left_j1` ..); every channel owned by exactly one board.
    pub channels: Vec<String>,
}

/// The channel names a config may use, for error messages.
const CHANNEL_NAMES: &str = "base, left_arm, right_arm, left_j1.., right_j1..";

/// The MCAP log of every tick.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogConfig {
    /// Uncompressed chunk size (KiB); a chunk also closes after 1 s of log time, so SIGKILL
    /// loses at most the smaller of the two.
    pub chunk_kib: u64,
    /// Ticks the queue between the control thread and the writer holds.
    pub queue_ticks: usize,
}

#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatusConfig {
    /// Period of the one-line status on stderr (s); 0 switches it off.
    pub period_s: f64,
}

/// Most consecutive lost frames before the stop (frames).
const MAX_LOST_FRAMES: u32 = 50;
/// Most ticks of a stuck IMU or a saturated drive before the stop (0.5 s at 500 Hz).
const MAX_FAULT_TICKS: u32 = 250;
/// Longest wall-clock gap between two ticks that is not yet a stall (ms).
const MAX_STALL_MS: f64 = 1000.0;
/// Most consecutive late ticks before the stop: 1 s at 500 Hz, the longest `stall_ms`. A loop
/// that catches up after a hiccup is late for about as long as the hiccup lasted, so a loop
/// behind its schedule for longer is as blind as one that stalled.
const MAX_OVERRUN_STREAK: u32 = 500;
/// Most consecutive late or failed MPC steps before station keeping: the kept plan reaches the
/// MPC horizon ahead (6.3.2, N = 10 knots, 1 s); beyond its end there is nothing to follow.
const MAX_MPC_FAULT_STREAK: u32 = ballbot_plan::mpc::MAX_HORIZON as u32;

/// A number as its shortest readable text: Rust prints 1e308 with all its 309 digits.
fn compact(text: String) -> String {
    match text.parse::<f64>() {
        Ok(x) if text.len() > 16 => format!("{x:e}"),
        _ => text,
    }
}

/// Why a link address cannot be used, if it cannot: port 0 (the kernel's choice, which no
/// board knows) or the unspecified address (a board's frames name one address).
fn unusable_address(a: &SocketAddr) -> Option<&'static str> {
    if a.port() == 0 {
        Some("port 0 is the kernel's choice, not an address a board can use")
    } else if a.ip().is_unspecified() {
        Some("the unspecified address (0.0.0.0 or ::) names no one interface")
    } else {
        None
    }
}

impl Config {
    /// Parse and validate.
    pub fn from_toml(text: &str) -> Result<Config, ConfigError> {
        let c: Config = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string().trim_end().to_owned()))?;
        c.validate()?;
        Ok(c)
    }

    /// Parse `text` with `overrides` applied, each a dotted key (`control.rate_hz`,
    /// `supervisor.lean_limit_deg`) and its TOML value, then validate the whole; an override of a
    /// key the config does not have is an error naming it, as in a file.
    pub fn from_toml_with(text: &str, overrides: &[(String, toml::Value)]) -> Result<Config, ConfigError> {
        let mut doc: toml::Table = text.parse().map_err(|e: toml::de::Error| ConfigError::Parse(e.to_string()))?;
        for (key, value) in overrides {
            let bad = |reason| ConfigError::Override { key: key.clone(), reason };
            let mut parts: Vec<&str> = key.split('.').collect();
            let last = parts.pop().filter(|k| !k.is_empty()).ok_or_else(|| bad("is empty"))?;
            let mut table = &mut doc;
            for part in parts {
                table = table.get_mut(part).and_then(toml::Value::as_table_mut).ok_or_else(|| bad("names no table"))?;
            }
            table.insert(last.to_owned(), value.clone());
        }
        let text = toml::to_string(&doc).map_err(|e| ConfigError::Parse(e.to_string()))?;
        Config::from_toml(&text)
    }

    /// The embedded default with the files `layers` laid over it in order, each holding only
    /// the keys it changes; none: the default. A file's syntax, unknown keys and wrongly typed
    /// values are errors naming it; the values are validated together, once all are laid.
    pub fn load(layers: &[PathBuf]) -> Result<Loaded, ConfigError> {
        let parse = |text: &str| text.parse::<toml::Table>().map_err(|e| ConfigError::Parse(e.to_string()));
        let mut doc = parse(DEFAULT_TOML)?;
        let mut key_dir = None;
        let dir_of = |path: &Path| path.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        for path in layers {
            let name = path.display().to_string();
            let in_layer = |e: ConfigError| ConfigError::Layer { layer: name.clone(), source: Box::new(e) };
            let text = read_capped(path).map_err(|reason| ConfigError::Read { path: name.clone(), reason })?;
            let layer = parse(&text).map_err(in_layer)?;
            let sets_key = layer.get("transport").and_then(|t| t.get("udp")).and_then(|u| u.get("key_file")).is_some();
            // The layer's own keys and types, checked on the default alone: its fault, named.
            let mut alone = parse(DEFAULT_TOML)?;
            merge(&mut alone, layer.clone());
            toml::Value::Table(alone).try_into::<Config>().map_err(|e| in_layer(ConfigError::Parse(e.to_string())))?;
            merge(&mut doc, layer);
            if sets_key {
                key_dir = Some(dir_of(path));
            }
        }
        let key_dir = key_dir.or_else(|| layers.last().map(|p| dir_of(p)));
        let text = toml::to_string(&doc).map_err(|e| ConfigError::Parse(e.to_string()))?;
        let config = Config::from_toml(&text)?;
        Ok(Loaded { config, text: if layers.is_empty() { DEFAULT_TOML.to_owned() } else { text }, key_dir })
    }

    /// The embedded default (`deploy/ballbotd.toml`).
    pub fn embedded() -> Result<Config, ConfigError> {
        Config::from_toml(DEFAULT_TOML)
    }

    /// The link key of `transport.udp.key_file`, read and checked; a relative path is taken
    /// from `config_dir` (the config file's directory; the current one for the embedded config).
    pub fn link_key(&self, config_dir: Option<&Path>) -> Result<Option<LinkKey>, ConfigError> {
        match self.key_path(config_dir) {
            Some(path) => Ok(Some(LinkKey::load(&path)?)),
            None => Ok(None),
        }
    }

    /// Where `transport.udp.key_file` is, taken from `config_dir` when relative.
    pub fn key_path(&self, config_dir: Option<&Path>) -> Option<PathBuf> {
        let file = self.transport.udp.key_file.as_ref().filter(|f| !f.as_os_str().is_empty())?;
        Some(match config_dir {
            Some(dir) if file.is_relative() => dir.join(file),
            _ => file.clone(),
        })
    }

    /// Control period (s).
    pub fn period(&self) -> f64 {
        1.0 / self.control.rate_hz
    }

    /// The driver boards of `transport.udp` as the link takes them, validated: 1 to 16 boards,
    /// unique names, ids and addresses (none the daemon's own), known channel names for the
    /// robot variant, every channel owned by exactly one board.
    pub fn udp_layout(&self) -> Result<Vec<DriverSpec>, ConfigError> {
        let u = &self.transport.udp;
        if u.drivers.is_empty() || u.drivers.len() > MAX_DRIVERS {
            return Err(ConfigError::Invalid {
                key: "transport.udp.drivers",
                value: format!("{} boards", u.drivers.len()),
                reason: "the udp transport needs 1 to 16 driver boards",
            });
        }
        let variant = ballbot_sim::Variant::parse(&self.sim.variant).unwrap_or(ballbot_sim::Variant::SevenDof);
        let arm_dof = variant.arm_dof();
        let bad = |index: usize, key: &'static str, value: String, reason: String| {
            Err(ConfigError::Driver { index, key, value, reason })
        };
        let mut specs: Vec<DriverSpec> = Vec::with_capacity(u.drivers.len());
        let mut owner: Vec<(ChannelSet, usize)> = Vec::new();
        for (i, d) in u.drivers.iter().enumerate() {
            let earlier = u.drivers.get(..i).unwrap_or(&[]);
            if d.name.is_empty() {
                return bad(i, "name", "\"\"".into(), "must not be empty".into());
            }
            if let Some(k) = earlier.iter().position(|e| e.name == d.name) {
                return bad(i, "name", format!("{:?}", d.name), format!("already names drivers[{k}]"));
            }
            if usize::from(d.id) >= MAX_DRIVERS {
                return bad(i, "id", d.id.to_string(), "must be in 0..=15".into());
            }
            if let Some(k) = earlier.iter().position(|e| e.id == d.id) {
                return bad(
                    i,
                    "id",
                    d.id.to_string(),
                    format!("already the id of drivers[{k}] ({})", u.drivers.get(k).map_or("", |e| e.name.as_str())),
                );
            }
            if let Some(reason) = unusable_address(&d.address) {
                return bad(i, "address", d.address.to_string(), reason.into());
            }
            if d.address == u.bind {
                return bad(i, "address", d.address.to_string(), "is the daemon's own transport.udp.bind".into());
            }
            if let Some(k) = earlier.iter().position(|e| e.address == d.address) {
                return bad(i, "address", d.address.to_string(), format!("already the address of drivers[{k}]"));
            }
            if d.channels.is_empty() {
                return bad(i, "channels", "[]".into(), "a board owns at least one channel".into());
            }
            let mut set = ChannelSet::EMPTY;
            for name in &d.channels {
                let Some(c) = ChannelSet::parse(name, arm_dof) else {
                    return bad(
                        i,
                        "channels",
                        format!("{name:?}"),
                        format!(
                            "unknown channel for the {} robot (channels: {CHANNEL_NAMES}{arm_dof})",
                            variant.name()
                        ),
                    );
                };
                if let Some((_, k)) = owner.iter().find(|(o, _)| !o.intersection(c).is_empty()) {
                    let by = u.drivers.get(*k).map_or("", |e| e.name.as_str());
                    return bad(
                        i,
                        "channels",
                        format!("{name:?}"),
                        format!("already owned by drivers[{k}] ({by}): every channel has exactly one board"),
                    );
                }
                owner.push((c, i));
                set = set.union(c);
            }
            specs.push(DriverSpec { id: d.id, address: d.address, channels: set });
        }
        let all = ChannelSet::BASE.union(ChannelSet::joints_below(2 * arm_dof));
        let owned = specs.iter().fold(ChannelSet::EMPTY, |a, s| a.union(s.channels));
        if owned != all {
            let missing = ChannelSet::from_bits(all.bits() & !owned.bits()).unwrap_or_default();
            let name = if missing.has_base() {
                "base".to_owned()
            } else {
                missing.joints().next().map_or(String::new(), |j| {
                    format!("{}_j{}", if j < arm_dof { "left" } else { "right" }, j % arm_dof + 1)
                })
            };
            return Err(ConfigError::Unowned { channel: name });
        }
        Ok(specs)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let invalid = |key: &'static str, value: &dyn std::fmt::Display, reason: &'static str| {
            Err(ConfigError::Invalid { key, value: compact(value.to_string()), reason })
        };
        let c = &self.control;
        if !(c.rate_hz.is_finite() && (10.0..=10_000.0).contains(&c.rate_hz)) {
            return invalid("control.rate_hz", &c.rate_hz, "must be in [10, 10000] Hz");
        }
        if !(1..=100).contains(&c.arm_divider) {
            return invalid("control.arm_divider", &c.arm_divider, "must be in [1, 100]");
        }
        if !PAYLOAD_SENSING.contains(&c.payload_sensing.as_str()) {
            return invalid("control.payload_sensing", &c.payload_sensing, "must be \"none\" or \"two-dof-torque\"");
        }
        if let Err((field, reason)) = self.sim.model_error.model_error().check() {
            return invalid("sim.model_error", &field, reason);
        }
        let r = &self.realtime;
        if r.priority > 99 {
            return invalid(
                "realtime.priority",
                &r.priority,
                "SCHED_FIFO priorities are 1..=99 (0: normal scheduling)",
            );
        }
        if let Some(cpu) = r.cpus.iter().find(|&&c| c >= libc::CPU_SETSIZE as usize) {
            return invalid("realtime.cpus", cpu, "CPU index beyond CPU_SETSIZE");
        }
        let s = &self.supervisor;
        // A reaction that can be configured away is no reaction: every fault's detection stays
        // within a bound a balancing robot survives (a 2 s blackout leans it 10.6 deg).
        if !(1..=MAX_LOST_FRAMES).contains(&s.max_lost_frames) {
            return invalid("supervisor.max_lost_frames", &s.max_lost_frames, "must be in [1, 50] frames");
        }
        let angle = |key, v: f64| {
            if v.is_finite() && v > 0.0 && v < 90.0 {
                Ok(())
            } else {
                invalid(key, &v, "must be in (0, 90) deg")
            }
        };
        angle("supervisor.lean_limit_deg", s.lean_limit_deg)?;
        angle("supervisor.estop_lean_deg", s.estop_lean_deg)?;
        angle("supervisor.imu_lean_range_deg", s.imu_lean_range_deg)?;
        if s.estop_lean_deg <= s.lean_limit_deg {
            return invalid("supervisor.estop_lean_deg", &s.estop_lean_deg, "must be above supervisor.lean_limit_deg");
        }
        // A limit the IMU cannot read is never reached.
        if s.imu_lean_range_deg <= s.estop_lean_deg {
            return invalid(
                "supervisor.estop_lean_deg",
                &s.estop_lean_deg,
                "must be below supervisor.imu_lean_range_deg, the most the IMU reads",
            );
        }
        if !(s.imu_rate_range.is_finite() && s.imu_rate_range > 0.0) {
            return invalid("supervisor.imu_rate_range", &s.imu_rate_range, "must be positive (rad/s)");
        }
        if !(2..=MAX_FAULT_TICKS).contains(&s.imu_stuck_ticks) {
            return invalid("supervisor.imu_stuck_ticks", &s.imu_stuck_ticks, "must be in [2, 250] ticks");
        }
        if !(s.stall_ms.is_finite() && (5.0..=MAX_STALL_MS).contains(&s.stall_ms)) {
            return invalid("supervisor.stall_ms", &s.stall_ms, "must be in [5, 1000] ms");
        }
        if !(1..=MAX_FAULT_TICKS).contains(&s.saturation_ticks) {
            return invalid("supervisor.saturation_ticks", &s.saturation_ticks, "must be in [1, 250] ticks");
        }
        if !(1..=MAX_OVERRUN_STREAK).contains(&s.overrun_streak) {
            return invalid("supervisor.overrun_streak", &s.overrun_streak, "must be in [1, 500] ticks");
        }
        if !(1..=MAX_MPC_FAULT_STREAK).contains(&s.mpc_fault_streak) {
            return invalid(
                "supervisor.mpc_fault_streak",
                &s.mpc_fault_streak,
                "must be in [1, 10] MPC steps (the MPC horizon: the kept plan ends there)",
            );
        }
        if !(s.transition_s.is_finite() && (0.0..=60.0).contains(&s.transition_s)) {
            return invalid("supervisor.transition_s", &s.transition_s, "must be in [0, 60] s");
        }
        if !(s.hold_s.is_finite() && (0.0..=60.0).contains(&s.hold_s)) {
            return invalid("supervisor.hold_s", &s.hold_s, "must be in [0, 60] s");
        }
        if ballbot_sim::Variant::parse(&self.sim.variant).is_none() {
            return invalid("sim.variant", &self.sim.variant, "must be \"7dof\" or \"2dof\"");
        }
        let u = &self.transport.udp;
        if !(u.timeout_ms.is_finite() && u.timeout_ms > 0.0 && u.timeout_ms <= 1000.0) {
            return invalid("transport.udp.timeout_ms", &u.timeout_ms, "must be in (0, 1000] ms");
        }
        if !(u.assembly_ms.is_finite() && u.assembly_ms > 0.0 && u.assembly_ms <= u.timeout_ms) {
            return invalid("transport.udp.assembly_ms", &u.assembly_ms, "must be in (0, transport.udp.timeout_ms] ms");
        }
        if !(64..=65_536).contains(&u.receive_buffer_kib) {
            return invalid("transport.udp.receive_buffer_kib", &u.receive_buffer_kib, "must be in [64, 65536] KiB");
        }
        if let Some(reason) = unusable_address(&u.bind) {
            return invalid("transport.udp.bind", &u.bind, reason);
        }
        if self.transport.kind == TransportKind::Udp {
            self.udp_layout()?;
        }
        if !(1..=65_536).contains(&self.log.chunk_kib) {
            return invalid("log.chunk_kib", &self.log.chunk_kib, "must be in [1, 65536] KiB");
        }
        let listen = self.foxglove.listen.as_str();
        if !matches!(listen, "auto" | "off") && listen.parse::<std::net::SocketAddr>().is_err() {
            return invalid("foxglove.listen", &listen, "must be \"auto\", \"off\" or host:port (an IP address)");
        }
        if !(16..=1 << 20).contains(&self.log.queue_ticks) {
            return invalid("log.queue_ticks", &self.log.queue_ticks, "must be in [16, 1048576]");
        }
        let p = &self.services.prefix;
        if p.is_empty() || p.len() > 64 || !p.chars().all(|c| c.is_ascii_alphanumeric() || "_-/".contains(c)) {
            return invalid("services.prefix", p, "must be 1-64 characters of a-z, A-Z, 0-9, _, - and /");
        }
        let p = &self.plan;
        if !(p.task.is_empty() || PLAN_TASKS.contains(&p.task.as_str())) {
            return invalid(
                "plan.task",
                &p.task,
                "must be \"\" or one of wb-single-ee, wb-dual-ee, wb-base, wb-near-ee, wb-far-ee",
            );
        }
        if !(p.start_s.is_finite() && (0.0..=600.0).contains(&p.start_s)) {
            return invalid("plan.start_s", &p.start_s, "must be in [0, 600] s");
        }
        if !(p.mpc_deadline_ms.is_finite() && p.mpc_deadline_ms > 0.0 && p.mpc_deadline_ms <= 1000.0) {
            return invalid("plan.mpc_deadline_ms", &p.mpc_deadline_ms, "must be in (0, 1000] ms");
        }
        if !p.task.is_empty() && self.sim.variant != "7dof" {
            return invalid("plan.task", &p.task, "whole-body tasks need the 7dof robot");
        }
        let period = self.status.period_s;
        if !(period == 0.0 || (0.1..=3600.0).contains(&period)) {
            return invalid("status.period_s", &period, "must be 0 (off) or in [0.1, 3600] s");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(key_line: &str, replacement: &str) -> String {
        let mut found = false;
        let out = DEFAULT_TOML
            .lines()
            .map(|l| {
                if !found && l.starts_with(key_line) {
                    found = true;
                    replacement.to_owned()
                } else {
                    l.to_owned()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        assert!(found, "default config has no line starting with {key_line}");
        out
    }

    #[test]
    fn the_embedded_default_parses() {
        let c = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.control.rate_hz, 500.0);
        assert_eq!(c.supervisor.max_lost_frames, 20);
        assert_eq!(c.transport.kind, TransportKind::Sim);
        assert!((c.period() - 0.002).abs() < 1e-15);
    }

    #[test]
    fn an_unknown_key_is_an_error_naming_it() {
        let text = with("max_lost_frames", "max_lost_frames = 20\nmax_lost_framez = 3");
        let e = Config::from_toml(&text).unwrap_err().to_string();
        assert!(e.contains("max_lost_framez"), "{e}");
    }

    #[test]
    fn a_wrong_type_names_the_key() {
        let e = Config::from_toml(&with("rate_hz", "rate_hz = \"fast\"")).unwrap_err().to_string();
        assert!(e.contains("rate_hz"), "{e}");
    }

    #[test]
    fn the_link_key_is_read_from_beside_the_config_and_a_readable_one_is_refused() {
        let dir = std::env::temp_dir().join(format!("ballbot-config-key-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let c = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.key_path(Some(&dir)), Some(dir.join("link.key")), "the robot's config names one");
        assert!(matches!(c.link_key(Some(&dir)), Err(ConfigError::Key(KeyError::Read { .. }))), "missing");
        let key = LinkKey::generate(&dir.join("link.key")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.link_key(Some(&dir)), Ok(Some(key)));
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir.join("link.key"), std::fs::Permissions::from_mode(0o604))
            .unwrap_or_else(|e| panic!("{e}"));
        let e = c.link_key(Some(&dir)).map(|_| ()).unwrap_err().to_string();
        assert!(e.starts_with("config key `transport.udp.key_file`: key file") && e.contains("mode 0604"), "{e}");
        let absolute = with("key_file", &format!("key_file = \"{}\"", dir.join("k").display()));
        let c = Config::from_toml(&absolute).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.key_path(Some(Path::new("/elsewhere"))), Some(dir.join("k")), "an absolute path stays");
        let none = DEFAULT_TOML.replace("key_file = \"link.key\"\n", "");
        let c = Config::from_toml(&none).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.link_key(Some(&dir)), Ok(None), "no key: an unauthenticated link");
    }

    #[test]
    fn config_files_are_layers_over_the_default_holding_only_what_they_change() {
        let dir = std::env::temp_dir().join(format!("ballbot-config-layers-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("etc")).unwrap_or_else(|e| panic!("{e}"));
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
            p
        };
        let d = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        let none = Config::load(&[]).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((none.config.clone(), none.text.as_str(), none.key_dir.clone()), (d.clone(), DEFAULT_TOML, None));
        let robot = Config::load(&[PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/robot.toml"))])
            .unwrap_or_else(|e| panic!("{e}"));
        let r = &robot.config;
        assert_eq!(
            (r.transport.kind, r.control.balance_on_start, r.realtime.priority),
            (TransportKind::Udp, false, 80)
        );
        assert!(r.realtime.lock_memory && r.transport.udp.drivers.len() == 15);
        assert_eq!(robot.key_path(), Some(PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/link.key"))));
        assert_eq!(
            (&r.supervisor, &r.log, r.control.rate_hz),
            (&d.supervisor, &d.log, d.control.rate_hz),
            "the rest is the default's"
        );
        let sim = Config::load(&[PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/sim.toml"))])
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(sim.config, d, "sim.toml restates the default's simulator");
        assert_eq!(sim.config.foxglove.address(sim.config.transport.kind), Some(FOXGLOVE_SIM_LISTEN));
        assert_eq!(r.foxglove.address(r.transport.kind), None, "no live view on the robot unless asked");
        let task = Config::load(&[
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/sim.toml")),
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/wb-base-task.toml")),
        ])
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((task.config.plan.task.as_str(), task.config.supervisor.lean_limit_deg), ("wb-base", 18.0));
        // Later layers win key by key; an array of driver tables is replaced whole; the key is
        // taken from the directory of the file that named it; "" names none.
        let a = write("etc/a.toml", "[control]\nrate_hz = 400.0\n[transport.udp]\nkey_file = \"robot.key\"\n");
        let b = write(
            "b.toml",
            "[control]\narm_divider = 4\n[[transport.udp.drivers]]\nname = \"all\"\nid = 0\naddress = \"127.0.0.1:47100\"\nchannels = [\"base\", \"left_arm\", \"right_arm\"]\n",
        );
        let ab = Config::load(&[a.clone(), b.clone()]).unwrap_or_else(|e| panic!("{e}"));
        let default_key = Config::load(std::slice::from_ref(&b)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(default_key.key_path(), Some(dir.join("link.key")), "the default's key beside the last file");
        assert_eq!((ab.config.control.rate_hz, ab.config.control.arm_divider), (400.0, 4));
        assert_eq!(ab.config.transport.udp.drivers.len(), 1);
        assert_eq!(ab.key_path(), Some(dir.join("etc/robot.key")));
        let unkeyed = write("c.toml", "[transport.udp]\nkey_file = \"\"\n");
        assert_eq!(Config::load(&[a.clone(), unkeyed]).map(|l| l.key_path()), Ok(None));
        // A layer's unknown key or wrong type is its fault, named; values are judged together.
        let typo = write("typo.toml", "[control]\nbalance_on_strat = true\n");
        let e = Config::load(&[a.clone(), typo]).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!("{}: ", dir.join("typo.toml").display())) && e.contains("balance_on_strat"),
            "{e}"
        );
        let wrong = write("wrong.toml", "[control]\nrate_hz = \"fast\"\n");
        assert!(Config::load(&[wrong]).unwrap_err().to_string().contains("wrong.toml"));
        let bad = write("bad.toml", "[control]\nrate_hz = 5.0\n");
        assert!(Config::load(&[bad]).unwrap_err().to_string().contains("control.rate_hz"));
        let missing = dir.join("missing.toml");
        assert!(matches!(Config::load(&[missing]), Err(ConfigError::Read { .. })));
        let e = Config::load(&[PathBuf::from("/dev/zero")]).unwrap_err().to_string();
        assert!(e.contains("/dev/zero") && e.contains("larger than"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_simulated_plants_model_error_is_read_and_held_to_its_ranges() {
        let c = Config::from_toml(&with("drive_delay_ms", "drive_delay_ms = 4.0")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.sim.model_error.model_error().drive_delay, 0.004);
        assert_eq!(Config::embedded().map(|c| c.sim.model_error.model_error()), Ok(ballbot_sim::ModelError::NOMINAL));
        let e = Config::from_toml(&with("drive_delay_ms", "drive_delay_ms = 60.0")).unwrap_err().to_string();
        assert!(e.contains("`sim.model_error` = drive_delay") && e.contains("50 ms"), "{e}");
        let e = Config::from_toml(&with("body_mass_scale", "body_mass_scale = -1.0")).unwrap_err().to_string();
        assert!(e.contains("body_mass_scale"), "{e}");
        let c = Config::from_toml(&with("floor_friction", "floor_friction = 0.4")).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.sim.model_error.model_error().floor_friction, 0.4);
        let e = Config::from_toml(&with("floor_friction", "floor_friction = 0.01")).unwrap_err().to_string();
        assert!(e.contains("floor_friction") && e.contains("no slip"), "{e}");
        let e = Config::from_toml(&with("rolling_resistance", "rolling_resistance = nan")).unwrap_err().to_string();
        assert!(e.contains("rolling_resistance"), "{e}");
    }

    #[test]
    fn overrides_change_only_their_keys_and_unknown_ones_are_named() {
        let over = |k: &str, v: toml::Value| Config::from_toml_with(DEFAULT_TOML, &[(k.to_owned(), v)]);
        let c = over("supervisor.lean_limit_deg", toml::Value::Float(6.0)).unwrap_or_else(|e| panic!("{e}"));
        let d = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.supervisor.lean_limit_deg, 6.0);
        assert_eq!(Config { supervisor: d.supervisor.clone(), ..c }, d, "nothing else changed");
        let c = over("sim.variant", toml::Value::String("2dof".into())).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(c.sim.variant, "2dof");
        let e = over("supervisor.lean_limit", toml::Value::Float(6.0)).unwrap_err().to_string();
        assert!(e.contains("lean_limit"), "{e}");
        let e = over("control.rate_hz.x", toml::Value::Float(6.0)).unwrap_err().to_string();
        assert_eq!(e, "config override `control.rate_hz.x`: names no table");
        let e = over("supervisor.lean_limit_deg", toml::Value::Float(80.0)).unwrap_err();
        assert!(matches!(e, ConfigError::Invalid { .. }) && e.to_string().contains("lean_limit_deg"), "{e}");
    }

    #[test]
    fn a_huge_value_is_shown_in_exponent_form() {
        match Config::from_toml(&with("rate_hz", "rate_hz = 1e308")) {
            Err(e @ ConfigError::Invalid { .. }) => {
                assert!(e.to_string().contains("= 1e308:"), "{e}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn bad_values_name_the_key() {
        let cases = [
            ("rate_hz", "rate_hz = 0.0", "control.rate_hz"),
            ("priority", "priority = 120", "realtime.priority"),
            ("max_lost_frames", "max_lost_frames = 0", "supervisor.max_lost_frames"),
            ("estop_lean_deg", "estop_lean_deg = 1.0", "supervisor.estop_lean_deg"),
            ("lean_limit_deg", "lean_limit_deg = nan", "supervisor.lean_limit_deg"),
            ("variant", "variant = \"3dof\"", "sim.variant"),
            ("timeout_ms", "timeout_ms = -1.0", "transport.udp.timeout_ms"),
            ("assembly_ms", "assembly_ms = 4.0", "transport.udp.assembly_ms"),
            ("receive_buffer_kib", "receive_buffer_kib = 8", "transport.udp.receive_buffer_kib"),
            ("queue_ticks", "queue_ticks = 2", "log.queue_ticks"),
            ("listen", "listen = \"localhost:8765\"", "foxglove.listen"),
            ("listen", "listen = \"on\"", "foxglove.listen"),
            ("prefix", "prefix = \"a b\"", "services.prefix"),
            ("mpc_fault_streak", "mpc_fault_streak = 0", "supervisor.mpc_fault_streak"),
            ("task", "task = \"wb-moon\"", "plan.task"),
            ("start_s", "start_s = -1.0", "plan.start_s"),
            ("mpc_deadline_ms", "mpc_deadline_ms = 0.0", "plan.mpc_deadline_ms"),
            // Safety values that would switch a reaction off or put it out of the IMU's reach.
            ("max_lost_frames", "max_lost_frames = 4294967295", "supervisor.max_lost_frames"),
            ("max_lost_frames", "max_lost_frames = 51", "supervisor.max_lost_frames"),
            ("imu_stuck_ticks", "imu_stuck_ticks = 4294967295", "supervisor.imu_stuck_ticks"),
            ("saturation_ticks", "saturation_ticks = 251", "supervisor.saturation_ticks"),
            ("estop_lean_deg", "estop_lean_deg = 8.0", "supervisor.estop_lean_deg"),
            ("estop_lean_deg", "estop_lean_deg = 30.0", "supervisor.estop_lean_deg"),
            ("lean_limit_deg", "lean_limit_deg = 45.0", "supervisor.estop_lean_deg"),
            ("period_s", "period_s = 1e-300", "status.period_s"),
            ("stall_ms", "stall_ms = 1e9", "supervisor.stall_ms"),
            ("stall_ms", "stall_ms = 0.0", "supervisor.stall_ms"),
            ("overrun_streak", "overrun_streak = 0", "supervisor.overrun_streak"),
            ("overrun_streak", "overrun_streak = 501", "supervisor.overrun_streak"),
            ("overrun_streak", "overrun_streak = 1000000", "supervisor.overrun_streak"),
            ("mpc_fault_streak", "mpc_fault_streak = 11", "supervisor.mpc_fault_streak"),
            ("mpc_fault_streak", "mpc_fault_streak = 1000000", "supervisor.mpc_fault_streak"),
            ("period_s", "period_s = -1.0", "status.period_s"),
            ("bind", "bind = \"0.0.0.0:47000\"", "transport.udp.bind"),
            ("bind", "bind = \"127.0.0.1:0\"", "transport.udp.bind"),
        ];
        for (line, replacement, key) in cases {
            let text = with(line, replacement);
            match Config::from_toml(&text) {
                Err(ConfigError::Invalid { key: k, .. }) => assert_eq!(k, key, "{replacement}"),
                other => panic!("{replacement}: expected an invalid {key}, got {other:?}"),
            }
        }
    }

    #[test]
    fn the_streaks_are_taken_up_to_their_bounds_and_the_messages_name_them() {
        let text = with("overrun_streak", &format!("overrun_streak = {MAX_OVERRUN_STREAK}"));
        let text = text.replace("mpc_fault_streak = 3", &format!("mpc_fault_streak = {MAX_MPC_FAULT_STREAK}"));
        let c = Config::from_toml(&text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((c.supervisor.overrun_streak, c.supervisor.mpc_fault_streak), (500, 10));
        assert!((f64::from(MAX_OVERRUN_STREAK) * c.period() * 1e3 - MAX_STALL_MS).abs() < 1e-9);
        let e = Config::from_toml(&with("overrun_streak", "overrun_streak = 501")).unwrap_err().to_string();
        assert!(e.contains("[1, 500]"), "{e}");
        let e = Config::from_toml(&with("mpc_fault_streak", "mpc_fault_streak = 11")).unwrap_err().to_string();
        assert!(e.contains("[1, 10]"), "{e}");
    }

    /// The default config on the UDP transport with `boards` as its driver tables.
    fn udp_with(boards: &str) -> String {
        let text = DEFAULT_TOML.replace("kind = \"sim\"", "kind = \"udp\"");
        let (start, end) = (text.find("[[transport.udp.drivers]]").unwrap_or(0), text.find("[log]").unwrap_or(0));
        format!("{}{boards}\n{}", &text[..start], &text[end..])
    }

    fn board(name: &str, id: u8, port: u16, channels: &str) -> String {
        format!("[[transport.udp.drivers]]\nname = \"{name}\"\nid = {id}\naddress = \"127.0.0.1:{port}\"\nchannels = {channels}\n")
    }

    fn driver_error(text: &str) -> (usize, &'static str, String) {
        match Config::from_toml(text) {
            Err(ConfigError::Driver { index, key, reason, .. }) => (index, key, reason),
            other => panic!("expected a driver key error, got {other:?}"),
        }
    }

    #[test]
    fn the_default_layout_is_the_base_and_one_board_per_joint() {
        let c = Config::from_toml(&DEFAULT_TOML.replace("kind = \"sim\"", "kind = \"udp\""))
            .unwrap_or_else(|e| panic!("{e}"));
        let layout = c.udp_layout().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(layout.len(), 15);
        assert_eq!((layout[0].id, layout[0].channels), (0, ChannelSet::BASE));
        for (k, d) in layout.iter().enumerate().skip(1) {
            assert_eq!(
                (usize::from(d.id), d.channels.joints().collect::<Vec<_>>()),
                (k, vec![k - 1]),
                "{}",
                c.transport.udp.drivers[k].name
            );
        }
        let whole_arms = udp_with(
            &[
                board("base", 0, 47100, "[\"base\"]"),
                board("left", 1, 47101, "[\"left_arm\"]"),
                board("right", 2, 47102, "[\"right_arm\"]"),
            ]
            .concat(),
        );
        let c = Config::from_toml(&whole_arms).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(
            c.udp_layout().map(|l| l.iter().map(|d| d.channels.n_joints()).collect::<Vec<_>>()),
            Ok(vec![0, 7, 7])
        );
    }

    #[test]
    fn a_bad_layout_names_the_board_and_the_key() {
        let b = |extra: &str| {
            udp_with(
                &[board("base", 0, 47100, "[\"base\"]"), board("left", 1, 47101, "[\"left_arm\"]"), extra.to_owned()]
                    .concat(),
            )
        };
        let right = board("right", 2, 47102, "[\"right_arm\"]");
        assert!(Config::from_toml(&b(&right)).is_ok());
        let cases = [
            (board("right", 2, 47102, "[\"right_arm\", \"right_j8\"]"), 2, "channels", "unknown channel"),
            (board("right", 2, 47102, "[\"right_arm\", \"legs\"]"), 2, "channels", "unknown channel"),
            (
                board("right", 2, 47102, "[\"right_arm\", \"left_j3\"]"),
                2,
                "channels",
                "already owned by drivers[1] (left)",
            ),
            (board("right", 2, 47102, "[]"), 2, "channels", "at least one channel"),
            (board("right", 1, 47102, "[\"right_arm\"]"), 2, "id", "already the id of drivers[1] (left)"),
            (board("right", 16, 47102, "[\"right_arm\"]"), 2, "id", "0..=15"),
            (board("right", 2, 47101, "[\"right_arm\"]"), 2, "address", "already the address of drivers[1]"),
            (board("right", 2, 47000, "[\"right_arm\"]"), 2, "address", "transport.udp.bind"),
            (board("right", 2, 0, "[\"right_arm\"]"), 2, "address", "port 0"),
            (board("left", 2, 47102, "[\"right_arm\"]"), 2, "name", "already names drivers[1]"),
        ];
        for (extra, index, key, reason) in cases {
            let (i, k, r) = driver_error(&b(&extra));
            assert_eq!((i, k), (index, key), "{extra}");
            assert!(r.contains(reason), "{extra}: {r}");
        }
        let e = Config::from_toml(&b(&board(
            "right",
            2,
            47102,
            "[\"right_j1\", \"right_j2\", \"right_j3\", \"right_j4\", \"right_j5\", \"right_j6\"]",
        )))
        .unwrap_err();
        assert_eq!(e, ConfigError::Unowned { channel: "right_j7".into() });
        assert!(e.to_string().contains("transport.udp.drivers"), "{e}");
        assert!(matches!(Config::from_toml(&b("")), Err(ConfigError::Unowned { channel }) if channel == "right_j1"));
        let e = Config::from_toml(&udp_with("drivers = []")).unwrap_err();
        assert!(matches!(&e, ConfigError::Invalid { key: "transport.udp.drivers", .. }), "{e}");
        // A key the board tables do not have, e.g. v1's idea of a role, is named.
        let e = Config::from_toml(&b(&format!("{right}role = \"arm\"\n"))).unwrap_err().to_string();
        assert!(e.contains("role"), "{e}");
        // The 7-DOF layout does not fit the 2-DOF robot: its third joints do not exist.
        let two = DEFAULT_TOML
            .replace("kind = \"sim\"", "kind = \"udp\"")
            .replace("variant = \"7dof\"", "variant = \"2dof\"");
        let (i, k, r) = driver_error(&two);
        assert_eq!((i, k), (3, "channels"), "{r}");
        assert!(r.contains("\"left_j3\"") || r.contains("2dof"), "{r}");
    }

    #[test]
    fn a_missing_key_is_named() {
        let text = with("hold_s", "");
        let e = Config::from_toml(&text).unwrap_err().to_string();
        assert!(e.contains("hold_s"), "{e}");
    }
}
