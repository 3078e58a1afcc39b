//! `ballbot.Controller`: the controller exactly as `ballbotd` runs it (`ballbot::controller`,
//! the daemon's supervised core) over a plant of the caller's: `step(sensors)` hands in the
//! plant's readings (the `SensorFrame` fields) and returns the `Command` for the period that
//! starts (the `ActuatorCommand` fields), with the GIL released for the tick.

use std::path::PathBuf;
use std::time::Instant;

use ballbot::config::{Config, DEFAULT_TOML};
use ballbot::controller::Controller as RsController;
use ballbot::daemon::core::{EeTarget, Record, Target};
use ballbot::supervisor::Request;
use ballbot_arms::Arm;
use ballbot_io::{ActuatorCommand, LegCommand, SensorFrame, MAX_ARM};
use numpy::PyArray1;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};

use crate::{vec_arg, vec_out};

/// The daemon's controller over your plant.
///
/// ``Controller(config=None, variant=None, overrides=None)``: ``config`` a ``ballbotd`` TOML
/// file (default: the embedded ``deploy/ballbotd.toml``), ``variant`` ``"7dof"`` or ``"2dof"``
/// (``sim.variant``), ``overrides`` a dict of dotted keys to values
/// (``{"supervisor.lean_limit_deg": 6.0}``), validated as the daemon validates its config
/// (``ValueError`` naming the key). The supervisor is always in: the robot starts on its legs,
/// ``send(request="balance")`` lifts them, and every fault reaction of ``SAFETY.md`` applies.
#[pyclass(name = "Controller", module = "ballbot", unsendable)]
pub struct PyController {
    inner: RsController,
    config: Config,
    n_arm: usize,
    /// Wall time spent in the Rust ticks and their number (overhead measurements).
    tick_ns: u64,
    ticks: u64,
}

/// What one step commands, for the period that starts now.
#[pyclass(name = "Command", module = "ballbot", frozen)]
pub struct PyCommand {
    command: ActuatorCommand,
    n_arm: usize,
    /// The tick's number (from 0).
    #[pyo3(get)]
    tick: u64,
    /// The supervisor's mode after the tick: "on-legs", "transition", "balancing",
    /// "station-keeping", "safe-stop" or "e-stop".
    #[pyo3(get)]
    mode: &'static str,
    /// The sensors were acted on (not lost, not refused as implausible).
    #[pyo3(get)]
    fresh: bool,
    /// Why the request or target queued for this step was refused, or None.
    #[pyo3(get)]
    refused: Option<String>,
    /// The supervisor's events of the tick, as ``Client.events()`` words them
    /// (``"fault:implausible-frame x1"``, ``"balancing -> safe-stop (fault:lean-limit)"``).
    #[pyo3(get)]
    events: Vec<String>,
    /// The payload the COM-lean weighs (kg; 0 unless ``control.payload_sensing`` weighs one).
    #[pyo3(get)]
    payload_kg: f64,
    hands: [[f64; 7]; 2],
    /// Which arms (left, right) run the task-space impedance (ch. 5) rather than the joint
    /// controller, as ``Client.state()["task_mode"]``.
    #[pyo3(get)]
    task_mode: (bool, bool),
}

#[pymethods]
impl PyCommand {
    /// Drive torques of the ball, x and y (N m), shape (2,).
    #[getter]
    fn drive<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, &self.command.drive)
    }
    /// Yaw motor torque (N m).
    #[getter]
    fn yaw(&self) -> f64 {
        self.command.yaw
    }
    /// Arm joint torques (N m), shape (n_arm,), left arm first.
    #[getter]
    fn arm<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, self.command.arm.get(..self.n_arm).unwrap_or(&[]))
    }
    /// Both hands' poses (left, right) from the measured configuration, as
    /// ``Client.state()["hand_pose"]``: position (m) and quaternion ``[x, y, z, w]``, shape
    /// (7,) each; NaN without task-space arms (the 2-DOF robot).
    #[getter]
    fn hand_pose<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        (vec_out(py, &self.hands[0]), vec_out(py, &self.hands[1]))
    }
    /// The legs: "keep", "deploy" or "retract".
    #[getter]
    fn legs(&self) -> &'static str {
        match self.command.legs {
            LegCommand::Keep => "keep",
            LegCommand::Deploy => "deploy",
            LegCommand::Retract => "retract",
        }
    }
    /// The torques as ``ballbot.Sim``'s input vector ``[drive x, drive y, yaw, arm...]``.
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let mut u = [0.0; 3 + MAX_ARM];
        self.command.write_inputs(self.n_arm, &mut u);
        vec_out(py, u.get(..3 + self.n_arm).unwrap_or(&[]))
    }
    fn __repr__(&self) -> String {
        format!(
            "Command(tick={}, mode={:?}, drive=[{:.4}, {:.4}], yaw={:.4}, legs={:?})",
            self.tick,
            self.mode,
            self.command.drive[0],
            self.command.drive[1],
            self.command.yaw,
            self.legs()
        )
    }
}

/// `obj[name]` for a mapping, else `obj.name`.
fn field<'py>(obj: &Bound<'py, PyAny>, name: &str) -> PyResult<Bound<'py, PyAny>> {
    match obj.cast::<PyDict>() {
        Ok(d) => d.get_item(name)?.ok_or_else(|| PyValueError::new_err(format!("sensors: no `{name}`"))),
        Err(_) => obj.getattr(name),
    }
}

fn fixed<const N: usize>(obj: &Bound<'_, PyAny>, name: &'static str) -> PyResult<[f64; N]> {
    let value = field(obj, name)?;
    let x = vec_arg(name, &value)?;
    <[f64; N]>::try_from(&x[..])
        .map_err(|_| PyValueError::new_err(format!("sensors.{name} has {} values, expected {N}", x.len())))
}

fn arm(obj: &Bound<'_, PyAny>, name: &'static str, n: usize, out: &mut [f64; MAX_ARM]) -> PyResult<()> {
    let value = field(obj, name)?;
    let x = vec_arg(name, &value)?;
    match out.get_mut(..n) {
        Some(dst) if x.len() == n => {
            dst.copy_from_slice(&x);
            Ok(())
        }
        _ => Err(PyValueError::new_err(format!("sensors.{name} has {} values, expected {n}", x.len()))),
    }
}

fn scalar(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    field(obj, name)?.extract::<f64>()
}

/// A TOML value of a Python override.
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        Ok(toml::Value::Boolean(v.extract()?))
    } else if v.is_instance_of::<PyInt>() {
        Ok(toml::Value::Integer(v.extract()?))
    } else if v.is_instance_of::<PyFloat>() {
        Ok(toml::Value::Float(v.extract()?))
    } else if v.is_instance_of::<PyString>() {
        Ok(toml::Value::String(v.extract()?))
    } else if let Ok(items) = v.extract::<Vec<Bound<'_, PyAny>>>() {
        items.iter().map(|x| toml_value(key, x)).collect::<PyResult<Vec<_>>>().map(toml::Value::Array)
    } else {
        Err(PyTypeError::new_err(format!("override {key}: a bool, int, float, str or a list of them")))
    }
}

fn record_command(r: &Record, n_arm: usize) -> PyCommand {
    PyCommand {
        command: r.command,
        n_arm,
        tick: r.tick,
        mode: r.mode.name(),
        fresh: r.fresh,
        refused: r.input_result.map(|e| e.to_string()),
        events: r.events.iter().flatten().map(|e| ballbot::daemon::bridge::event_text(&e.kind, &[]).1).collect(),
        payload_kg: r.payload_kg,
        hands: r.hands,
        task_mode: (r.task_mode[0], r.task_mode[1]),
    }
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (config = None, variant = None, overrides = None))]
    fn new(config: Option<PathBuf>, variant: Option<&str>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let text = match &config {
            Some(p) => std::fs::read_to_string(p)
                .map_err(|e| PyValueError::new_err(format!("cannot read config {}: {e}", p.display())))?,
            None => DEFAULT_TOML.to_owned(),
        };
        let mut changes = Vec::new();
        if let Some(v) = variant {
            changes.push(("sim.variant".to_owned(), toml::Value::String(v.to_owned())));
        }
        for (k, v) in overrides.into_iter().flat_map(|d| d.iter()) {
            let key: String = k.extract()?;
            let value = toml_value(&key, &v)?;
            changes.push((key, value));
        }
        let config = Config::from_toml_with(&text, &changes).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let inner = RsController::new(&config).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        let n_arm = 2 * ballbot::daemon::core::variant(&config).arm_dof();
        Ok(PyController { inner, config, n_arm, tick_ns: 0, ticks: 0 })
    }

    /// One control period on the plant's ``sensors``: a dict or an object (``ballbot.Sensors``)
    /// with ``t``, ``lean`` (2,), ``yaw``, ``rate`` (3,), ``ball_angle`` (2,), ``arm_position``,
    /// ``arm_position_incremental``, ``arm_torque`` (n_arm,), float64 arrays, and
    /// ``legs_deployed`` (or give it here); ``None`` for a lost frame. Returns the ``Command``
    /// for the period that starts now; the GIL is released during the tick.
    #[pyo3(signature = (sensors, legs_deployed = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        sensors: Option<&Bound<'_, PyAny>>,
        legs_deployed: Option<bool>,
    ) -> PyResult<PyCommand> {
        let frame = match sensors {
            None => None,
            Some(s) => {
                let legs = match legs_deployed {
                    Some(l) => l,
                    None => field(s, "legs_deployed")?.is_truthy()?,
                };
                let mut f = SensorFrame {
                    t: scalar(s, "t")?,
                    lean: fixed(s, "lean")?,
                    yaw: scalar(s, "yaw")?,
                    rate: fixed(s, "rate")?,
                    ball_angle: fixed(s, "ball_angle")?,
                    n_arm: self.n_arm as u32,
                    legs_deployed: u32::from(legs),
                    ..SensorFrame::default()
                };
                arm(s, "arm_position", self.n_arm, &mut f.arm_position)?;
                arm(s, "arm_position_incremental", self.n_arm, &mut f.arm_position_incremental)?;
                arm(s, "arm_torque", self.n_arm, &mut f.arm_torque)?;
                Some(f)
            }
        };
        let inner = &mut self.inner;
        let (record, ns) = py.detach(|| {
            let start = Instant::now();
            let r = inner.step(frame.as_ref());
            (r, start.elapsed().as_nanos())
        });
        self.tick_ns += u64::try_from(ns).unwrap_or(u64::MAX);
        self.ticks += 1;
        let record = record.map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok(record_command(&record, self.n_arm))
    }

    /// Queue a station target (``ball=(x, y)`` in m, ``yaw`` in rad) or a mode request
    /// (``request="balance" | "stop" | "estop" | "reset"``) for the next step, as
    /// ``ballbot.Client.send`` does for the daemon; its refusal, if any, is the next
    /// ``Command.refused``. ``ValueError`` for an unknown request.
    #[pyo3(signature = (ball = None, yaw = 0.0, request = None))]
    fn send(&mut self, ball: Option<(f64, f64)>, yaw: f64, request: Option<&str>) -> PyResult<()> {
        match (request, ball) {
            (Some(r), None) => {
                let r = match r {
                    "balance" => Request::Balance,
                    "stop" => Request::Stop,
                    "estop" => Request::EStop,
                    "reset" => Request::Reset,
                    r => {
                        return Err(PyValueError::new_err(format!(
                            "unknown request {r:?}: balance, stop, estop or reset"
                        )))
                    }
                };
                self.inner.request(r);
            }
            (None, Some((x, y))) => self.inner.set_target(Target { ball: [x, y], yaw }),
            _ => return Err(PyValueError::new_err("give either ball=(x, y) [and yaw] or request=...")),
        }
        Ok(())
    }

    /// Queue an end-effector target for the next step, as ``ballbot.Client.send_ee``: ``hand``
    /// "left" or "right", ``position`` (x, y, z) in the world (m), ``quaternion`` (x, y, z, w),
    /// reached in ``duration`` s by a minimum-jerk move.
    fn send_ee(
        &mut self,
        hand: &str,
        position: (f64, f64, f64),
        quaternion: (f64, f64, f64, f64),
        duration: f64,
    ) -> PyResult<()> {
        let hand = match hand {
            "left" => Arm::Left,
            "right" => Arm::Right,
            h => return Err(PyValueError::new_err(format!("unknown hand {h:?}: left or right"))),
        };
        let (px, py_, pz) = position;
        let (qx, qy, qz, qw) = quaternion;
        self.inner.set_ee_target(EeTarget { hand, position: [px, py_, pz], orientation: [qx, qy, qz, qw], duration });
        Ok(())
    }

    /// Queue a minimum-jerk move of every arm joint to ``q`` (rad, ``n_arm`` values, left arm
    /// first) lasting ``duration`` s, starting at ``at`` (the controller's time, s: the next
    /// step's by default), after the moves queued before: the scenarios' arm script, which
    /// starts from the arms' zero pose (where the arm references start). From the first move
    /// on, every step sets the arm joint references (position and rate) from the plan before
    /// the tick, as our simulator's scenarios do. ``ValueError`` if ``q`` has the wrong length,
    /// the move would start before the last one ends, or it would ask more of a joint than its
    /// velocity limit or the plan's acceleration limit (20 rad/s^2).
    #[pyo3(signature = (q, duration, at = None))]
    fn move_arms(&mut self, q: &Bound<'_, PyAny>, duration: f64, at: Option<f64>) -> PyResult<()> {
        let q = vec_arg("q", q)?;
        self.inner.move_arms(at, &q, duration).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// Control period (s): call ``step`` once per period of plant time.
    #[getter]
    fn period(&self) -> f64 {
        self.config.period()
    }
    /// Robot variant: "7dof" or "2dof".
    #[getter]
    fn variant(&self) -> String {
        self.config.sim.variant.clone()
    }
    /// Arm joints in the sensors and commands (both arms, left first).
    #[getter]
    fn n_arm(&self) -> usize {
        self.n_arm
    }
    /// The supervisor's mode.
    #[getter]
    fn mode(&self) -> &'static str {
        self.inner.core().supervisor().mode().name()
    }
    /// Mean wall time of the Rust ticks so far (ns): ``step``'s own time less this is the
    /// binding's overhead.
    #[getter]
    fn mean_tick_ns(&self) -> f64 {
        if self.ticks == 0 {
            0.0
        } else {
            self.tick_ns as f64 / self.ticks as f64
        }
    }
}

pub(crate) fn add_to_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyController>()?;
    m.add_class::<PyCommand>()?;
    Ok(())
}
