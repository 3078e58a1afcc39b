//! Every logged message, as a serde struct whose JSON Schema schemars generates: the daemon's
//! channels (written to its MCAP log and served live to Foxglove), a scenario run's and a
//! plan's. A message and its schema cannot drift apart: both come from one type.

use schemars::generate::SchemaSettings;
use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;

/// A message of a log channel: its topic and schema name.
pub trait Message: Serialize + JsonSchema {
    const TOPIC: &'static str;
    const SCHEMA: &'static str;
}

/// The JSON Schema (draft 2020-12) of `T`, as Foxglove reads it: subschemas inlined (it resolves
/// no `$ref`), titled by the schema name, and every number admitting `null`, which is how JSON
/// carries a NaN (a hand pose without task-space arms, a sensor fault).
pub fn json_schema<T: Message>() -> Vec<u8> {
    let generator = SchemaSettings::draft2020_12().with(|s| s.inline_subschemas = true).into_generator();
    let mut schema = generator.into_root_schema_for::<T>().to_value();
    nullable_numbers(&mut schema);
    if let Some(map) = schema.as_object_mut() {
        map.insert("title".into(), Value::from(T::SCHEMA));
    }
    schema.to_string().into_bytes()
}

fn nullable_numbers(v: &mut Value) {
    match v {
        Value::Object(map) => {
            if map.get("type").and_then(Value::as_str) == Some("number") {
                map.insert("type".into(), serde_json::json!(["number", "null"]));
            }
            map.values_mut().for_each(nullable_numbers);
        }
        Value::Array(items) => items.iter_mut().for_each(nullable_numbers),
        _ => {}
    }
}

/// `/config`, once: the effective config the run was started with (TOML), for replays.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Config<'a> {
    pub toml: &'a str,
}

impl Message for Config<'_> {
    const TOPIC: &'static str = "/config";
    const SCHEMA: &'static str = "ballbot.Config";
}

/// `/sensors`: the tick's sensor frame (the arm joints in use only).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Sensors<'a> {
    pub tick: u64,
    pub received: bool,
    pub fresh: bool,
    pub t: f64,
    pub seq: u64,
    pub lean: [f64; 2],
    pub yaw: f64,
    pub rate: [f64; 3],
    pub ball_angle: [f64; 2],
    pub n_arm: u32,
    pub legs_deployed: u32,
    #[schemars(length(max = 14))]
    pub arm_position: &'a [f64],
    #[schemars(length(max = 14))]
    pub arm_position_incremental: &'a [f64],
    #[schemars(length(max = 14))]
    pub arm_torque: &'a [f64],
}

impl Message for Sensors<'_> {
    const TOPIC: &'static str = "/sensors";
    const SCHEMA: &'static str = "ballbot.Sensors";
}

/// `/command`: what the tick sent to the drivers.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Command<'a> {
    pub tick: u64,
    pub seq: u64,
    pub drive: [f64; 2],
    pub yaw: f64,
    #[schemars(length(max = 14))]
    pub arm: &'a [f64],
    pub legs: u32,
}

impl Message for Command<'_> {
    const TOPIC: &'static str = "/command";
    const SCHEMA: &'static str = "ballbot.Command";
}

/// `/estimates`: ball position (eq. 5.2) and its reference, commanded lean, COM-lean, payload
/// and the hands' poses (position, quaternion `[x, y, z, w]`).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Estimates {
    pub tick: u64,
    pub ball: [f64; 2],
    pub ball_ref: [f64; 2],
    pub ball_error: f64,
    pub lean_command: [f64; 2],
    pub com_lean: [f64; 2],
    pub payload_kg: f64,
    pub hands: [[f64; 7]; 2],
    pub task_mode: [bool; 2],
}

impl Message for Estimates {
    const TOPIC: &'static str = "/estimates";
    const SCHEMA: &'static str = "ballbot.Estimates";
}

/// The link's frame counters (`ballbot_io::LinkStats`).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LinkStats {
    pub received: u64,
    pub lost: u64,
    pub corrupt: u64,
    pub replayed: u64,
    pub out_of_window: u64,
    pub unauthenticated: u64,
    pub foreign: u64,
    pub resynchronised: u64,
    pub refused_commands: u64,
    pub overflow: u64,
}

impl From<&ballbot_io::LinkStats> for LinkStats {
    fn from(l: &ballbot_io::LinkStats) -> LinkStats {
        LinkStats {
            received: l.received,
            lost: l.lost,
            corrupt: l.corrupt,
            replayed: l.replayed,
            out_of_window: l.out_of_window,
            unauthenticated: l.unauthenticated,
            foreign: l.foreign,
            resynchronised: l.resynchronised,
            refused_commands: l.refused_commands,
            overflow: l.overflow,
        }
    }
}

/// One driver board's counters and the age of its last command (ticks).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DriverLink<'a> {
    pub name: &'a str,
    pub received: u64,
    pub lost: u64,
    pub corrupt: u64,
    pub replayed: u64,
    pub out_of_window: u64,
    pub unauthenticated: u64,
    pub foreign: u64,
    pub resynchronised: u64,
    pub refused_commands: u64,
    pub command_age: u8,
}

/// `/supervisor`: the mode, the legs, and the link's health, whole and per board.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Supervisor<'a> {
    pub tick: u64,
    pub mode: &'a str,
    pub legs_phase: bool,
    pub loss_run: u32,
    pub link: LinkStats,
    #[schemars(length(max = 16))]
    pub drivers: Vec<DriverLink<'a>>,
    pub base_driver: usize,
}

impl Message for Supervisor<'_> {
    const TOPIC: &'static str = "/supervisor";
    const SCHEMA: &'static str = "ballbot.Supervisor";
}

/// `/timing`: the loop clock at wake-up, lateness and the tick's own duration (ns).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Timing {
    pub tick: u64,
    pub wall_ns: u64,
    pub late_ns: u64,
    pub compute_ns: u64,
    pub overrun: bool,
    pub arms_ran: bool,
}

impl Message for Timing {
    const TOPIC: &'static str = "/timing";
    const SCHEMA: &'static str = "ballbot.Timing";
}

/// A ball position and yaw target.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub ball: [f64; 2],
    pub yaw: f64,
}

/// A hand's pose target, reached by a minimum-jerk move of `duration` s.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EeTarget<'a> {
    pub hand: &'a str,
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub duration: f64,
}

/// `/inputs`, on the ticks that had some: what the operator asked and what came of it.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Inputs<'a> {
    pub tick: u64,
    pub overrun: bool,
    pub stalled: bool,
    pub request: Option<&'a str>,
    pub target: Option<Target>,
    pub ee: Option<EeTarget<'a>>,
    pub refused: Option<String>,
}

impl Message for Inputs<'_> {
    const TOPIC: &'static str = "/inputs";
    const SCHEMA: &'static str = "ballbot.Inputs";
}

/// One supervisor event.
#[derive(Serialize, JsonSchema)]
#[serde(untagged, deny_unknown_fields)]
pub enum Event<'a> {
    Fault { fault: &'a str, count: u32 },
    DriverFault { fault: &'a str, driver: &'a str, count: u32 },
    ModeChange { from: &'a str, to: &'a str, cause: String },
    JointLimit { joint_limit: String },
}

/// `/events`, on the ticks that had some.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Events<'a> {
    pub tick: u64,
    #[schemars(length(min = 1))]
    pub events: Vec<Event<'a>>,
}

impl Message for Events<'_> {
    const TOPIC: &'static str = "/events";
    const SCHEMA: &'static str = "ballbot.Events";
}

/// `/mpc`, on the ticks something crossed the MPC thread's rings (whole-body tasks).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MpcHandOff {
    pub tick: u64,
    pub requested: Option<bool>,
    #[schemars(length(max = 4))]
    pub received: Vec<u32>,
}

impl Message for MpcHandOff {
    const TOPIC: &'static str = "/mpc";
    const SCHEMA: &'static str = "ballbot.MpcHandOff";
}

/// `/robot_description`: the robot's URDF, as Foxglove's 3D panel takes it from a topic (the
/// `data` field of a `std_msgs/String`).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription<'a> {
    pub data: &'a str,
}

impl Message for RobotDescription<'_> {
    const TOPIC: &'static str = "/robot_description";
    const SCHEMA: &'static str = "std_msgs/String";
}

/// A scenario run's `/state`: the simulator's true configuration and velocity.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimState<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub v: &'a [f64],
    pub payload_kg: f64,
}

impl Message for SimState<'_> {
    const TOPIC: &'static str = "/state";
    const SCHEMA: &'static str = "ballbot.sim.State";
}

/// A scenario run's `/command`.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimCommand<'a> {
    pub t: f64,
    pub seq: u64,
    pub drive: [f64; 2],
    pub yaw: f64,
    pub arm: &'a [f64],
}

impl Message for SimCommand<'_> {
    const TOPIC: &'static str = "/command";
    const SCHEMA: &'static str = "ballbot.sim.Command";
}

/// A scenario run's `/sensors`.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimSensors<'a> {
    pub t: f64,
    pub lean: [f64; 2],
    pub yaw: f64,
    pub rate: [f64; 3],
    pub ball_angle: [f64; 2],
    pub arm_position: &'a [f64],
    pub arm_torque: &'a [f64],
}

impl Message for SimSensors<'_> {
    const TOPIC: &'static str = "/sensors";
    const SCHEMA: &'static str = "ballbot.sim.Sensors";
}

/// A plan's `/plan/knot`: one knot of the whole-body plan (6.3.1).
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanKnot<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub v: &'a [f64],
    pub a: &'a [f64],
    pub h: [f64; 6],
    pub hdot: [f64; 6],
    pub com: [f64; 3],
    pub contact_force: [f64; 3],
    pub ee_left: [f64; 3],
    pub ee_right: [f64; 3],
}

impl Message for PlanKnot<'_> {
    const TOPIC: &'static str = "/plan/knot";
    const SCHEMA: &'static str = "ballbot.PlanKnot";
}

/// A plan's `/plan/report`, once: how the solve went.
#[derive(Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanReport {
    pub iterations: usize,
    pub solve_s: f64,
    pub cost: f64,
    pub stationarity: f64,
    pub violation: f64,
}

impl Message for PlanReport {
    const TOPIC: &'static str = "/plan/report";
    const SCHEMA: &'static str = "ballbot.PlanReport";
}

/// A channel of `T` on `log`.
pub fn channel<T: Message>(log: &mut ballbot_io::McapLog) -> Result<ballbot_io::Channel, ballbot_io::LogError> {
    log.json_channel(T::TOPIC, T::SCHEMA, &json_schema::<T>())
}

/// Write `message` at `time_ns` on `channel` of `log`.
pub fn write<T: Message>(
    log: &mut ballbot_io::McapLog,
    channel: ballbot_io::Channel,
    time_ns: u64,
    message: &T,
) -> Result<(), ballbot_io::LogError> {
    let bytes = serde_json::to_vec(message).map_err(|e| ballbot_io::LogError::Write {
        path: log.path().display().to_string(),
        reason: format!("{}: {e}", T::TOPIC),
    })?;
    log.write(channel, time_ns, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn schema<T: Message>() -> Value {
        serde_json::from_slice(&json_schema::<T>()).unwrap_or_else(|e| panic!("{}: {e}", T::SCHEMA))
    }

    #[test]
    fn schemas_are_inlined_objects_of_required_fields_and_nullable_numbers() {
        let s = schema::<Estimates>();
        assert_eq!(s["title"], "ballbot.Estimates");
        assert_eq!(s["type"], "object");
        assert_eq!(s["additionalProperties"], false);
        let required: Vec<&str> = s["required"].as_array().into_iter().flatten().filter_map(Value::as_str).collect();
        assert!(required.contains(&"hands") && required.contains(&"ball_error"), "{required:?}");
        assert_eq!(s["properties"]["ball_error"]["type"], serde_json::json!(["number", "null"]));
        assert_eq!(s["properties"]["hands"]["items"]["items"]["type"], serde_json::json!(["number", "null"]));
        let text = String::from_utf8(json_schema::<Supervisor>()).unwrap_or_default();
        assert!(!text.contains("$ref") && text.contains("\"overflow\""), "{text}");
    }

    #[test]
    fn a_nan_is_logged_as_null_which_its_schema_admits() {
        let e = Estimates {
            tick: 1,
            ball: [0.0; 2],
            ball_ref: [0.0; 2],
            ball_error: 0.0,
            lean_command: [0.0; 2],
            com_lean: [0.0; 2],
            payload_kg: 0.0,
            hands: [[f64::NAN; 7]; 2],
            task_mode: [false; 2],
        };
        let text = serde_json::to_string(&e).unwrap_or_default();
        assert!(text.contains("\"hands\":[[null,null,null,null,null,null,null]"), "{text}");
    }
}
