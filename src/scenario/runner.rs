//! Running a scenario: the simulator behind the `Transport`, the executive over the control
//! stack, the scenario's script before each tick, a recorder, and the optional MCAP log and
//! PNG plot.

use std::path::PathBuf;

use ballbot_io::{LogClock, McapLog, TransportError};

use crate::messages as msg;
use ballbot_sim::{Sim, SimTransport};

use super::metrics::{self, Metric, Metrics};
use super::params::Params;
use super::plot::{plot, Panel};
use super::record::Recorder;
use super::registry::{find, Definition, CATALOG};
use super::script::{ScenarioError, Script, Setup};
use crate::executive::{ExecError, Executive, Schedule};

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Noise seed (overrides the `seed` parameter).
    pub seed: Option<u64>,
    pub mcap: Option<PathBuf>,
    pub plot: Option<PathBuf>,
    /// Print progress to stderr every simulated second.
    pub progress: bool,
    /// Start of the MCAP log's times (Unix ns); `None`: `SOURCE_DATE_EPOCH` if set, else now.
    pub log_start_ns: Option<u64>,
}

/// The result of a run.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub name: String,
    pub metrics: Metrics,
    pub series: Recorder,
    /// The parameters as run (key, value).
    pub params: Vec<(String, String)>,
}

/// Recorder channels of the hand errors (scripts with [`Script::hand_errors`]).
const HAND_CHANNELS: [&str; 2] = ["hand_err_left", "hand_err_right"];

/// Run the scenario `name` with `key=value` overrides.
pub fn run(name: &str, overrides: &[String], options: &RunOptions) -> Result<Outcome, ScenarioError> {
    run_observed(name, overrides, options, &mut |_, _| true)
}

/// [`run`], calling `observe(t, duration)` (simulated seconds) after every simulated second and
/// `observe(duration, duration)` once the run is over (a fall included); when it returns false
/// the run stops with [`ScenarioError::Interrupted`].
pub fn run_observed(
    name: &str,
    overrides: &[String],
    options: &RunOptions,
    observe: &mut dyn FnMut(f64, f64) -> bool,
) -> Result<Outcome, ScenarioError> {
    let def = find(name).ok_or_else(|| ScenarioError::UnknownScenario {
        name: name.to_owned(),
        valid: CATALOG.iter().map(|d| d.name.to_owned()).collect(),
    })?;
    let mut params = def.params();
    for o in overrides {
        params.apply(o)?;
    }
    if let Some(seed) = options.seed {
        params.set("seed", &seed.to_string())?;
    }
    // The scenario is built for the schedule it runs at.
    let schedule = Schedule::default();
    let (setup, mut script) = (def.build)(&params, &schedule)?;
    execute(def, &params, schedule, setup, script.as_mut(), options, observe)
}

const CHANNELS: [&str; 18] = [
    "t",
    "ball_x",
    "ball_y",
    "ball_ref_x",
    "ball_ref_y",
    "ball_err_x",
    "ball_err_y",
    "lean_x",
    "lean_y",
    "lean_cmd_x",
    "lean_cmd_y",
    "tilt",
    "yaw",
    "yaw_ref",
    "payload_kg",
    "payload_est_kg",
    "com_lean_x",
    "com_lean_y",
];

fn execute(
    def: &Definition,
    params: &Params,
    schedule: Schedule,
    setup: Setup,
    script: &mut dyn Script,
    options: &RunOptions,
    observe: &mut dyn FnMut(f64, f64) -> bool,
) -> Result<Outcome, ScenarioError> {
    let Setup { sim, stack, duration, steady_from } = setup;
    let n_arm = sim.nu() - 3;
    let transport = SimTransport::new(sim, schedule.period)?;
    let mut exec = Executive::new(transport, stack, schedule)?;
    let mut names: Vec<String> = CHANNELS.iter().map(|s| s.to_string()).collect();
    let joint_names: Vec<String> =
        exec.transport().sim().plant().model().joint_names().iter().skip(5).map(|s| s.to_string()).collect();
    for j in &joint_names {
        names.push(format!("q_{j}"));
    }
    let limits: Vec<(f64, f64)> =
        exec.transport().sim().plant().model().joints().iter().skip(5).map(|j| (j.lower, j.upper)).collect();
    let mut limit_margin = f64::INFINITY;
    for j in &joint_names {
        names.push(format!("q_{j}_ref"));
    }
    let hand_column = script.hand_errors().map(|_| names.len());
    if hand_column.is_some() {
        names.extend(HAND_CHANNELS.iter().map(|s| s.to_string()));
    }
    let mut rec = Recorder::new(&names.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    let mut log = match &options.mcap {
        Some(path) => Some(TickLog::create(path, options.log_start_ns)?),
        None => None,
    };
    let ticks = (duration / schedule.period).round() as u64;
    let mut fell = false;
    let mut row = vec![0.0; names.len()];
    for k in 0..ticks {
        let t = exec.time();
        {
            let (transport, stack) = exec.parts_mut();
            script.tick(t, transport.sim_mut(), stack)?;
        }
        let tick = match exec.step() {
            Ok(tick) => tick,
            Err(ExecError::Transport(TransportError::Fallen { .. })) => {
                fell = true;
                break;
            }
            Err(e) => return Err(e.into()),
        };
        let sim = exec.transport().sim();
        let s = sim.state();
        let stack = exec.stack();
        let refs = stack.references();
        row[0] = s.t;
        row[1] = s.q[0];
        row[2] = s.q[1];
        row[3] = refs.ball[0];
        row[4] = refs.ball[1];
        row[5] = s.q[0] - refs.ball[0];
        row[6] = s.q[1] - refs.ball[1];
        row[7] = s.q[2];
        row[8] = s.q[3];
        let lc = stack.lean_command();
        row[9] = lc[0];
        row[10] = lc[1];
        row[11] = ballbot_model::ballbot::tilt(s.q[2], s.q[3]);
        row[12] = s.q[4];
        row[13] = refs.yaw;
        row[14] = sim.payload_mass();
        row[15] = stack.payload_estimate();
        let cl = stack.com_lean();
        row[16] = cl[0];
        row[17] = cl[1];
        let arm = CHANNELS.len();
        for i in 0..n_arm {
            row[arm + i] = s.q[5 + i];
            row[arm + n_arm + i] = refs.arm_q[i];
        }
        for (q, (lower, upper)) in s.q.iter().skip(5).zip(&limits) {
            limit_margin = limit_margin.min((q - lower).min(upper - q));
        }
        if let (Some(c), Some(e)) = (hand_column, script.hand_errors()) {
            for (dst, src) in row.iter_mut().skip(c).zip(e.iter()) {
                *dst = *src;
            }
        }
        rec.push(&row);
        if let Some(log) = log.as_mut() {
            log.write(&tick, sim)?;
        }
        if s.fell {
            fell = true;
            break;
        }
        if k % 500 == 499 && !observe(s.t, duration) {
            return Err(ScenarioError::Interrupted { t: s.t });
        }
        if options.progress && k % 500 == 499 {
            eprintln!(
                "{}: t = {:5.1} / {:.1} s  ball error {:.3} m  lean {:.2} deg",
                def.name,
                s.t,
                duration,
                row[5].hypot(row[6]),
                row[11].to_degrees()
            );
        }
    }
    if let Some(log) = log {
        log.finish()?;
    }
    // The run is over (to its end or to a fall): the observer sees it complete.
    if !observe(duration, duration) {
        return Err(ScenarioError::Interrupted { t: duration });
    }
    let mut m = metrics::standard(&rec, fell, steady_from);
    // The closest any arm joint came to its URDF limit (negative: beyond it), the 4.4.1 check's
    // figure of merit.
    if limit_margin.is_finite() {
        m.insert("arm_limit_margin_min_rad".into(), Metric::Number(limit_margin));
    }
    script.finish(&rec, &mut m);
    if let Some(path) = &options.plot {
        draw(def, &rec, &joint_names, path)?;
    }
    let p = params.iter().map(|(s, v)| (s.key.to_owned(), v.to_string())).collect();
    m.entry("mass_true_kg".into())
        .or_insert_with(|| Metric::Number(rec.channel("payload_kg").and_then(|c| c.last().copied()).unwrap_or(0.0)));
    Ok(Outcome { name: def.name.to_owned(), metrics: m, series: rec, params: p })
}

fn draw(def: &Definition, rec: &Recorder, joints: &[String], path: &std::path::Path) -> Result<(), ScenarioError> {
    let arm: Vec<String> = joints.iter().map(|j| format!("q_{j}")).collect();
    let arm_series: Vec<(&str, &str, f64)> = arm
        .iter()
        .zip(joints)
        .filter(|(name, _)| rec.channel(name).is_some_and(|c| c.iter().any(|v| v.abs() > 1e-3)))
        .map(|(n, j)| (n.as_str(), j.as_str(), 180.0 / std::f64::consts::PI))
        .collect();
    let mut panels = vec![
        Panel { title: "arm joint angles", y_label: "angle (deg)", series: arm_series },
        Panel {
            title: "ball position",
            y_label: "position (m)",
            series: vec![
                ("ball_x", "ball x", 1.0),
                ("ball_y", "ball y", 1.0),
                ("ball_ref_x", "x reference", 1.0),
                ("ball_ref_y", "y reference", 1.0),
            ],
        },
        Panel {
            title: "body lean",
            y_label: "lean (deg)",
            series: vec![
                ("lean_x", "lean x", 180.0 / std::f64::consts::PI),
                ("lean_y", "lean y", 180.0 / std::f64::consts::PI),
                ("lean_cmd_x", "commanded x", 180.0 / std::f64::consts::PI),
                ("lean_cmd_y", "commanded y", 180.0 / std::f64::consts::PI),
                ("com_lean_x", "COM-lean x", 180.0 / std::f64::consts::PI),
                ("com_lean_y", "COM-lean y", 180.0 / std::f64::consts::PI),
            ],
        },
        Panel {
            title: "payload",
            y_label: "mass (kg)",
            series: vec![("payload_kg", "true", 1.0), ("payload_est_kg", "estimated", 1.0)],
        },
    ];
    if rec.channel(HAND_CHANNELS[0]).is_some() {
        let series = [("hand_err_left", "left hand"), ("hand_err_right", "right hand")]
            .into_iter()
            .filter(|(name, _)| rec.channel(name).is_some_and(|c| c.iter().any(|v| v.abs() > 1e-6)))
            .map(|(name, label)| (name, label, 1.0))
            .collect();
        panels.insert(
            1,
            Panel { title: "hand position error (true pose against the reference)", y_label: "error (m)", series },
        );
    }
    let title = format!("{} ({})", def.name, def.thesis);
    plot(rec, &title, &panels, path).map_err(|reason| ScenarioError::Plot { path: path.display().to_string(), reason })
}

/// The per-tick MCAP log of a run: state, commands, sensors. Its times are the start (the
/// reproducible `SOURCE_DATE_EPOCH` if set, else the wall clock) plus simulated time.
struct TickLog {
    log: McapLog,
    clock: LogClock,
    state: ballbot_io::Channel,
    command: ballbot_io::Channel,
    sensors: ballbot_io::Channel,
}

impl TickLog {
    fn create(path: &std::path::Path, start_ns: Option<u64>) -> Result<TickLog, ScenarioError> {
        let mut log = McapLog::create(path)?;
        let state = msg::channel::<msg::SimState>(&mut log)?;
        let command = msg::channel::<msg::SimCommand>(&mut log)?;
        let sensors = msg::channel::<msg::SimSensors>(&mut log)?;
        let clock = start_ns.map_or_else(LogClock::reproducible, LogClock::at_unix_ns);
        Ok(TickLog { log, clock, state, command, sensors })
    }

    fn write(&mut self, tick: &crate::executive::Tick, sim: &Sim) -> Result<(), ScenarioError> {
        let s = sim.state();
        let n = (tick.frame.n_arm as usize).min(tick.frame.arm_position.len());
        let state = msg::SimState { t: s.t, q: s.q.as_slice(), v: s.v.as_slice(), payload_kg: sim.payload_mass() };
        let c = &tick.command;
        let command =
            msg::SimCommand { t: tick.t, seq: c.seq, drive: c.drive, yaw: c.yaw, arm: c.arm.get(..n).unwrap_or(&[]) };
        let f = &tick.frame;
        let sensors = msg::SimSensors {
            t: f.t,
            lean: f.lean,
            yaw: f.yaw,
            rate: f.rate,
            ball_angle: f.ball_angle,
            arm_position: f.arm_position.get(..n).unwrap_or(&[]),
            arm_torque: f.arm_torque.get(..n).unwrap_or(&[]),
        };
        msg::write(&mut self.log, self.state, self.clock.at(s.t), &state)?;
        msg::write(&mut self.log, self.command, self.clock.at(tick.t), &command)?;
        msg::write(&mut self.log, self.sensors, self.clock.at(f.t), &sensors)?;
        Ok(())
    }

    fn finish(self) -> Result<(), ScenarioError> {
        Ok(self.log.finish()?)
    }
}
