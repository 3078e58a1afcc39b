//! `ballbot.Sim`: the simulator of crates/sim (`ballbot-sim`) with numpy in and out.
//!
//! Inputs follow the model's rules (1-D float64 numpy arrays, contiguous or strided; other
//! types raise TypeError). Every Rust `SimError` becomes a `ballbot.SimError` (a ValueError),
//! stepping after a fall a `ballbot.FallenError` and an unknown frame a
//! `ballbot.SimUnknownFrameError` (also a `ballbot.UnknownFrameError` and a KeyError). A
//! rejected call leaves the simulator untouched.

use ballbot_model::ModelError as RsModelError;
use ballbot_sim::{
    Action, Attachment, Event, Integrator, Payload, Sensors as RsSensors, Sim as RsSim, SimConfig,
    SimError as RsSimError, SimState as RsSimState, Variant,
};
use nalgebra::{Matrix3, Vector3};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyError, PyTypeError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyInt, PyList, PyString, PyTuple, PyType};

use crate::{as_float64, describe, unknown_frame_error_type, vec_arg, vec_out};

pyo3::create_exception!(
    ballbot,
    SimError,
    pyo3::exceptions::PyValueError,
    "A simulator call was rejected (a ValueError): non-finite or wrong-length input, unknown\n\
     frame or attachment, non-physical payload, bad configuration or event. The message is the\n\
     Rust simulator's error text and names the argument at fault. The simulator's state is left\n\
     as it was before the call."
);

pyo3::create_exception!(
    ballbot,
    FallenError,
    SimError,
    "The robot has fallen (its tilt passed ``fall_angle``): ``step`` refuses to go on until\n\
     ``reset``. A ballbot.SimError; the state stays at the fall."
);

/// `ballbot.SimUnknownFrameError(SimError, UnknownFrameError)`, created at import.
static SIM_UNKNOWN_FRAME_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

pub(crate) fn sim_unknown_frame_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    SIM_UNKNOWN_FRAME_ERROR
        .get_or_try_init(py, || {
            let builtins = py.import("builtins")?;
            let dict = PyDict::new(py);
            dict.set_item("__module__", "ballbot")?;
            dict.set_item(
                "__doc__",
                "No frame with this name in the simulated robot. A ballbot.SimError and a\n\
                 ballbot.UnknownFrameError, so a ValueError and a KeyError too; str() gives the\n\
                 plain message.",
            )?;
            dict.set_item("__str__", builtins.getattr("BaseException")?.getattr("__str__")?)?;
            let bases = PyTuple::new(
                py,
                [py.get_type::<SimError>().into_any(), unknown_frame_error_type(py)?.clone().into_any()],
            )?;
            let ty = builtins.getattr("type")?.call1(("SimUnknownFrameError", bases, dict))?;
            Ok::<_, PyErr>(ty.cast_into::<PyType>()?.unbind())
        })
        .map(|t| t.bind(py))
}

/// Convert a Rust simulator error into the Python exception of its kind.
fn sim_err(e: RsSimError) -> PyErr {
    match e {
        RsSimError::Fallen { .. } => FallenError::new_err(e.to_string()),
        RsSimError::UnknownFrame { .. }
        | RsSimError::Model(RsModelError::UnknownFrame { .. })
        | RsSimError::Model(RsModelError::FrameOutOfRange { .. }) => {
            Python::attach(|py| match sim_unknown_frame_error_type(py) {
                Ok(ty) => PyErr::from_type(ty.clone(), (e.to_string(),)),
                Err(err) => err,
            })
        }
        other => SimError::new_err(other.to_string()),
    }
}

fn length_err(argument: &'static str, expected: usize, got: usize) -> PyErr {
    sim_err(RsSimError::InputLength { argument, expected, got })
}

fn attachment(name: &str) -> PyResult<Attachment> {
    Attachment::parse(name).ok_or_else(|| {
        SimError::new_err(format!(
            "payload: unknown attachment {name:?}: expected one of \"left_hand\", \"right_hand\", \
             \"both_hands\", \"forearms\" (or \"left\", \"right\", \"both\")"
        ))
    })
}

/// A 1-D float64 array of a fixed length, e.g. a wrench or a COM.
fn fixed_arg<const N: usize>(name: &'static str, obj: &Bound<'_, PyAny>) -> PyResult<[f64; N]> {
    let x = vec_arg(name, obj)?;
    if x.len() != N {
        return Err(length_err(name, N, x.len()));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&x);
    Ok(out)
}

/// A (3, 3) float64 array (any strides), or an array-like numpy converts to one.
fn mat3_arg(name: &'static str, obj: &Bound<'_, PyAny>) -> PyResult<Matrix3<f64>> {
    let converted = if obj.cast::<PyArray2<f64>>().is_ok() { None } else { as_float64(obj) };
    let arr = converted.as_ref().unwrap_or(obj).cast::<PyArray2<f64>>().map_err(|_| {
        PyTypeError::new_err(format!(
            "argument `{name}` must be a (3, 3) array of numbers (float64, or what numpy converts to it), got {}",
            describe(obj)
        ))
    })?;
    if arr.shape() != [3, 3] {
        return Err(SimError::new_err(format!("input `{name}` has shape {:?}, expected (3, 3)", arr.shape())));
    }
    let ro = arr.try_readonly().map_err(|e| SimError::new_err(format!("input `{name}`: {e}")))?;
    let a = ro.as_array();
    Ok(Matrix3::from_fn(|i, j| a[[i, j]]))
}

fn payload_arg(mass: f64, com: Option<&Bound<'_, PyAny>>, inertia: Option<&Bound<'_, PyAny>>) -> PyResult<Payload> {
    let mut p = Payload::point(mass);
    if let Some(c) = com {
        p.com = Vector3::from(fixed_arg::<3>("com", c)?);
    }
    if let Some(i) = inertia {
        p.inertia = mat3_arg("inertia", i)?;
    }
    p.validate().map_err(sim_err)?;
    Ok(p)
}

/// A snapshot of the simulated robot's state (returned by ``Sim.step``, ``Sim.reset`` and
/// ``Sim.state``; later steps do not change it).
///
/// ``q``, ``v``: coordinates and velocities, shape (nv,), in the order of SPEC.md section 3 and
/// ``Sim.joint_names``: ``q[0:2]`` ball position x, y (m); ``q[2]``, ``q[3]`` body lean about
/// x, y (rad); ``q[4]`` yaw (rad); then the left arm joints 1..k, then the right arm joints.
#[pyclass(name = "SimState", module = "ballbot", frozen)]
pub struct PySimState {
    /// Simulated time (s).
    #[pyo3(get)]
    t: f64,
    /// Coordinates, shape (nv,): ball x, y (m), lean x, lean y, yaw (rad), left arm, right arm.
    #[pyo3(get)]
    q: Py<PyArray1<f64>>,
    /// Velocities, shape (nv,), same order as ``q`` (m/s, rad/s).
    #[pyo3(get)]
    v: Py<PyArray1<f64>>,
    /// Ball angles relative to the body, shape (2,) (rad): what the drive encoders measure.
    #[pyo3(get)]
    theta: Py<PyArray1<f64>>,
    /// True once the body's tilt passed ``Sim.fall_angle`` (legs up).
    #[pyo3(get)]
    fell: bool,
    /// Time of the fall (s), or None.
    #[pyo3(get)]
    fall_time: Option<f64>,
    /// True while the legs are deployed (ball and body held still).
    #[pyo3(get)]
    legs_deployed: bool,
    /// Work done by the actuators since the reset (J).
    #[pyo3(get)]
    work_actuators: f64,
    /// Work done by pushes since the reset (J).
    #[pyo3(get)]
    work_external: f64,
    /// Energy dissipated by joint friction since the reset (J).
    #[pyo3(get)]
    dissipated: f64,
}

impl PySimState {
    fn new(py: Python<'_>, s: &RsSimState) -> PySimState {
        PySimState {
            t: s.t,
            q: vec_out(py, s.q.as_slice()).unbind(),
            v: vec_out(py, s.v.as_slice()).unbind(),
            theta: vec_out(py, &s.theta).unbind(),
            fell: s.fell,
            fall_time: s.fall_time,
            legs_deployed: s.legs_deployed,
            work_actuators: s.work_actuators,
            work_external: s.work_external,
            dissipated: s.dissipated,
        }
    }
}

#[pymethods]
impl PySimState {
    fn __repr__(&self, py: Python<'_>) -> String {
        let q = self.q.bind(py);
        let lean = |i: usize| q.get_owned(i).unwrap_or(f64::NAN);
        format!(
            "<ballbot.SimState t={:.4} s, ball=({:.4}, {:.4}) m, lean=({:.4}, {:.4}) rad, fell={}{}>",
            self.t,
            lean(0),
            lean(1),
            lean(2),
            lean(3),
            if self.fell { "True" } else { "False" },
            if self.legs_deployed { ", legs deployed" } else { "" }
        )
    }
}

/// What the controller sees this tick (``Sim.sensors``): readings with the configured bias,
/// noise, quantisation, sampling periods and latency (exact readings with ``noise=False``).
///
/// Arm arrays have length ``2 * arm_dof`` (left arm first, then right).
#[pyclass(name = "Sensors", module = "ballbot", frozen)]
pub struct PySensors {
    /// Time the readings were taken (s); with latency, earlier than ``Sim.state.t``.
    #[pyo3(get)]
    t: f64,
    /// IMU lean angles (lean x, lean y), shape (2,) (rad).
    #[pyo3(get)]
    lean: Py<PyArray1<f64>>,
    /// IMU yaw (rad).
    #[pyo3(get)]
    yaw: f64,
    /// IMU rates of lean x, lean y and yaw, shape (3,) (rad/s).
    #[pyo3(get)]
    rate: Py<PyArray1<f64>>,
    /// Drive encoders: ball angles relative to the body, shape (2,) (rad).
    #[pyo3(get)]
    ball_angle: Py<PyArray1<f64>>,
    /// Arm absolute encoders, shape (2 * arm_dof,) (rad).
    #[pyo3(get)]
    arm_position: Py<PyArray1<f64>>,
    /// Arm incremental (motor-side) encoders scaled to the joint, shape (2 * arm_dof,) (rad).
    #[pyo3(get)]
    arm_position_incremental: Py<PyArray1<f64>>,
    /// Arm joint torque sensors, shape (2 * arm_dof,) (N m).
    #[pyo3(get)]
    arm_torque: Py<PyArray1<f64>>,
}

impl PySensors {
    fn new(py: Python<'_>, s: &RsSensors) -> PySensors {
        let n = s.n_arm;
        PySensors {
            t: s.t,
            lean: vec_out(py, &s.lean).unbind(),
            yaw: s.yaw,
            rate: vec_out(py, &s.rate).unbind(),
            ball_angle: vec_out(py, &s.ball_angle).unbind(),
            arm_position: vec_out(py, &s.arm_position[..n]).unbind(),
            arm_position_incremental: vec_out(py, &s.arm_position_incremental[..n]).unbind(),
            arm_torque: vec_out(py, &s.arm_torque[..n]).unbind(),
        }
    }
}

#[pymethods]
impl PySensors {
    fn __repr__(&self, py: Python<'_>) -> String {
        let lean = self.lean.bind(py);
        format!(
            "<ballbot.Sensors t={:.4} s, lean=({:.4}, {:.4}) rad, yaw={:.4} rad>",
            self.t,
            lean.get_owned(0).unwrap_or(f64::NAN),
            lean.get_owned(1).unwrap_or(f64::NAN),
            self.yaw
        )
    }
}

/// The CMU ballbot simulator: the ball rolling without slip, body lean and yaw, both arms,
/// actuators (limits, current-loop lag, friction), sensors (seeded noise, bias, quantisation,
/// latency), payloads, pushes, legs and fall detection (crates/sim, DERIVATION.md).
///
/// ``Sim(variant="7dof", seed=0, dt=0.001, noise=True, *, integrator="rk4", fall_angle=None)``:
/// ``variant`` ``"7dof"`` (two 7-DOF arms: nv 19, nu 17) or ``"2dof"`` (nv 9, nu 7); ``seed``
/// of the sensor noise (same seed, same inputs: bit-identical runs); ``dt`` the step (s, in
/// (0, 0.01]); ``noise=False`` gives the exact configuration (no sensor noise, bias,
/// quantisation or latency, frictionless joints, no fall detection); ``integrator`` ``"rk4"``
/// or ``"semi_implicit_euler"``; ``fall_angle`` the tilt (rad) past which the robot has fallen
/// (default 20 deg, or pi with ``noise=False``).
///
/// Inputs ``u`` (``step``) are the actuator torques in ``input_names`` order (N m): the drive
/// torques rolling the ball along x and y, the yaw motor, then the arm joints. Arrays are 1-D
/// numpy float64 (other dtypes and lists raise TypeError); a wrong length or a NaN raises
/// SimError naming the argument, and leaves the simulator untouched.
#[pyclass(name = "Sim", module = "ballbot")]
pub struct PySim {
    sim: RsSim,
    zeros_u: Vec<f64>,
    zeros_v: Vec<f64>,
}

impl PySim {
    fn wrap(sim: RsSim) -> PySim {
        PySim { zeros_u: vec![0.0; sim.nu()], zeros_v: vec![0.0; sim.nv()], sim }
    }

    fn coordinate(&self, coordinate: &Bound<'_, PyAny>) -> PyResult<usize> {
        let nv = self.sim.nv();
        if let Ok(s) = coordinate.cast::<PyString>() {
            let name = s.to_cow()?;
            self.sim
                .plant()
                .model()
                .joint_index(&name)
                .ok_or_else(|| PyKeyError::new_err(format!("no moving joint named `{name}`")))
        } else if let Ok(i) = coordinate.cast::<PyInt>() {
            match i.extract::<i64>() {
                Ok(k) if k >= 0 && (k as usize) < nv => Ok(k as usize),
                _ => Err(SimError::new_err(format!("coordinate {i} is out of range (the robot has {nv} coordinates)"))),
            }
        } else {
            Err(PyTypeError::new_err(format!(
                "argument `coordinate` must be a joint name (str) or index (int), got {}",
                describe(coordinate)
            )))
        }
    }

    fn schedule(&mut self, t: f64, action: Action) -> PyResult<()> {
        self.sim.schedule(Event::new(t, action)).map_err(sim_err)
    }
}

#[pymethods]
impl PySim {
    #[new]
    #[pyo3(signature = (variant = "7dof", seed = 0, dt = 0.001, noise = true, *, integrator = "rk4", fall_angle = None))]
    fn new(
        variant: &str,
        seed: u64,
        dt: f64,
        noise: bool,
        integrator: &str,
        fall_angle: Option<f64>,
    ) -> PyResult<PySim> {
        let v = Variant::parse(variant).ok_or_else(|| {
            SimError::new_err(format!("unknown ballbot variant {variant:?}: expected \"7dof\" or \"2dof\""))
        })?;
        let mut cfg = if noise { SimConfig::new(v) } else { SimConfig::exact(v) };
        cfg.seed = seed;
        cfg.dt = dt;
        cfg.integrator = match integrator {
            "rk4" => Integrator::Rk4,
            "semi_implicit_euler" | "euler" => Integrator::SemiImplicitEuler,
            other => {
                return Err(SimError::new_err(format!(
                    "configuration `integrator`: unknown {other:?}: expected \"rk4\" or \"semi_implicit_euler\""
                )))
            }
        };
        if let Some(a) = fall_angle {
            cfg.fall_angle = a;
        }
        RsSim::new(cfg).map(PySim::wrap).map_err(sim_err)
    }

    fn __repr__(&self) -> String {
        let c = self.sim.config();
        format!(
            "<ballbot.Sim '{}': nv={}, nu={}, dt={} s, t={:.4} s, seed={}, noise={}, {}>",
            c.variant.name(),
            self.sim.nv(),
            self.sim.nu(),
            c.dt,
            self.sim.state().t,
            c.seed,
            if c.sensors.noise { "on" } else { "off" },
            if self.sim.state().fell {
                "fallen"
            } else if self.sim.state().legs_deployed {
                "legs deployed"
            } else {
                "balancing"
            }
        )
    }

    /// An independent copy in the same state (payloads, pushes, events, noise generator): the
    /// two then run identically under the same inputs.
    fn copy(&self) -> PySim {
        PySim::wrap(self.sim.clone())
    }
    fn __copy__(&self) -> PySim {
        self.copy()
    }
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> PySim {
        self.copy()
    }

    /// ``"7dof"`` or ``"2dof"``.
    #[getter]
    fn variant(&self) -> &'static str {
        self.sim.config().variant.name()
    }
    /// Seed of the sensor noise.
    #[getter]
    fn seed(&self) -> u64 {
        self.sim.config().seed
    }
    /// Integration step (s).
    #[getter]
    fn dt(&self) -> f64 {
        self.sim.dt()
    }
    /// True unless built with ``noise=False`` (the exact configuration).
    #[getter]
    fn noise(&self) -> bool {
        self.sim.config().sensors.noise
    }
    /// ``"rk4"`` or ``"semi_implicit_euler"``.
    #[getter]
    fn integrator(&self) -> &'static str {
        match self.sim.config().integrator {
            Integrator::Rk4 => "rk4",
            Integrator::SemiImplicitEuler => "semi_implicit_euler",
        }
    }
    /// Tilt from vertical (rad) past which the robot has fallen.
    #[getter]
    fn fall_angle(&self) -> f64 {
        self.sim.config().fall_angle
    }
    /// Number of position coordinates (19 for 7-DOF, 9 for 2-DOF; equal to ``nv``).
    #[getter]
    fn nq(&self) -> usize {
        self.sim.nv()
    }
    /// Number of velocity coordinates.
    #[getter]
    fn nv(&self) -> usize {
        self.sim.nv()
    }
    /// Number of inputs (17 for 7-DOF, 7 for 2-DOF): ball x, ball y, yaw, left arm, right arm.
    #[getter]
    fn nu(&self) -> usize {
        self.sim.nu()
    }
    /// Joints per arm (7 or 2).
    #[getter]
    fn arm_dof(&self) -> usize {
        self.sim.config().variant.arm_dof()
    }
    /// Ball radius (m).
    #[getter]
    fn ball_radius(&self) -> f64 {
        self.sim.plant().ball_radius()
    }
    /// Names of the coordinates in ``q`` / ``v`` order: ``ball_x, ball_y, lean_x, lean_y, yaw,
    /// left_j1.., right_j1..``.
    #[getter]
    fn joint_names<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, self.sim.plant().model().joint_names())
    }
    /// Names of the inputs in ``u`` order: ``ball_x, ball_y`` (drive torques, N m, rolling the
    /// ball along x and y against the body), ``yaw`` (yaw motor), then the arm joints. Input
    /// ``i`` acts on coordinate ``i`` for the drive and ``i + 2`` for the others.
    #[getter]
    fn input_names<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        let names = self.sim.plant().model().joint_names();
        let plant = self.sim.plant();
        PyList::new(py, (0..self.sim.nu()).map(|i| names[plant.input_coordinate(i)]))
    }

    /// Simulated time (s).
    #[getter]
    fn t(&self) -> f64 {
        self.sim.state().t
    }
    /// The current state (a new SimState snapshot).
    #[getter]
    fn state(&self, py: Python<'_>) -> PySimState {
        PySimState::new(py, self.sim.state())
    }
    /// What the sensors report this tick (a new Sensors snapshot).
    #[getter]
    fn sensors(&self, py: Python<'_>) -> PySensors {
        PySensors::new(py, self.sim.sensors())
    }
    /// Mean torque each actuator applied over the last step, shape (nu,) (N m): the command
    /// after the limits and the current-loop lag.
    #[getter]
    fn applied_torques<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, self.sim.applied_torques())
    }
    /// Total mass of the payloads held (kg).
    #[getter]
    fn payload_mass(&self) -> f64 {
        self.sim.payload_mass()
    }

    /// Back to time 0 at ``q``, ``v`` (float64 arrays of shape (nv,); zeros when omitted).
    /// Payloads and pushes are removed and the legs retracted, scheduled events rewound (and
    /// those at t = 0 applied), the sensor noise re-seeded; locks set by ``set_locked`` stay.
    /// Returns the state.
    #[pyo3(signature = (q = None, v = None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        q: Option<&Bound<'_, PyAny>>,
        v: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<PySimState> {
        let q = q.map(|x| vec_arg("q", x)).transpose()?;
        let v = v.map(|x| vec_arg("v", x)).transpose()?;
        let q = q.as_deref().unwrap_or(&self.zeros_v);
        let v = v.as_deref().unwrap_or(&self.zeros_v);
        self.sim.reset(Some(q), Some(v)).map_err(sim_err)?;
        Ok(PySimState::new(py, self.sim.state()))
    }

    /// Advance one step ``dt`` with input torques ``u`` (float64, shape (nu,), in
    /// ``input_names`` order; zeros when omitted) and return the new state. Raises SimError for
    /// a wrong length or a non-finite entry, FallenError once the robot has fallen; the state
    /// is then untouched.
    #[pyo3(signature = (u = None))]
    fn step(&mut self, py: Python<'_>, u: Option<&Bound<'_, PyAny>>) -> PyResult<PySimState> {
        let state = match u {
            Some(u) => {
                let u = vec_arg("u", u)?;
                self.sim.step(&u)
            }
            None => self.sim.step(&self.zeros_u),
        }
        .map_err(sim_err)?;
        Ok(PySimState::new(py, state))
    }

    /// Total mechanical energy of the robot and its payloads (J): kinetic (with the ball's
    /// rolling inertia) plus gravitational.
    fn energy(&mut self) -> PyResult<f64> {
        self.sim.energy().map_err(sim_err)
    }

    /// Accelerations ``dv/dt``, shape (nv,), at ``q``, ``v`` with input torques ``tau`` (shape
    /// (nu,)) applied directly: no limits, lag or friction; payloads, locks, legs and active
    /// pushes count. For linearisation and model checks; the state is not changed.
    fn forward_dynamics<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (q, v, tau) = (vec_arg("q", q)?, vec_arg("v", v)?, vec_arg("tau", tau)?);
        let a = self.sim.forward_dynamics(&q, &v, &tau).map_err(sim_err)?;
        Ok(vec_out(py, &a))
    }

    /// Attach (or replace) a payload now. ``where``: ``"left_hand"``, ``"right_hand"``,
    /// ``"both_hands"`` (one object, half at each hand) or ``"forearms"`` (a plank across both
    /// forearms, half on each); ``mass`` (kg, > 0); ``com`` (float64, shape (3,), m) in the
    /// holding frame (end effector, or forearm link), default its origin; ``inertia`` (float64,
    /// shape (3, 3), kg m^2) about the COM, default zero (a point mass). Raises SimError for a
    /// non-physical payload or an unknown ``where``.
    #[pyo3(signature = (r#where, mass, com = None, inertia = None))]
    fn add_payload(
        &mut self,
        r#where: &str,
        mass: f64,
        com: Option<&Bound<'_, PyAny>>,
        inertia: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let at = attachment(r#where)?;
        let p = payload_arg(mass, com, inertia)?;
        self.sim.add_payload(at, p).map_err(sim_err)
    }

    /// Remove the payload at ``where`` now; returns whether there was one.
    fn remove_payload(&mut self, r#where: &str) -> PyResult<bool> {
        let at = attachment(r#where)?;
        self.sim.remove_payload(at).map(|p| p.is_some()).map_err(sim_err)
    }

    /// Change the mass (kg) of the payload held at ``where`` now, keeping its shape (COM, and
    /// inertia scaled with the mass). SimError if there is none.
    fn set_payload_mass(&mut self, r#where: &str, mass: f64) -> PyResult<()> {
        let at = attachment(r#where)?;
        self.sim.set_payload_mass(at, mass).map_err(sim_err)
    }

    /// Mass (kg) of the payload at ``where``, or None.
    fn payload(&self, r#where: &str) -> PyResult<Option<f64>> {
        let at = attachment(r#where)?;
        Ok(self.sim.payload(at).map(|p| p.mass))
    }

    /// Push frame ``frame`` (a frame name, e.g. ``"body"``, ``"ee_left"``) with ``wrench``
    /// ``[force (N); moment (N m)]`` (float64, shape (6,), world axes, at the frame origin) for
    /// ``duration`` seconds from now. SimUnknownFrameError (a KeyError) for an unknown frame.
    fn push(&mut self, frame: &str, wrench: &Bound<'_, PyAny>, duration: f64) -> PyResult<()> {
        let w = fixed_arg::<6>("wrench", wrench)?;
        self.sim.push(frame, w, duration).map_err(sim_err)
    }

    /// The arm joints' friction (Coulomb and viscous: N m, N m s/rad), in ``input_names`` order
    /// from the first arm joint (DERIVATION.md, actuators).
    #[getter]
    fn arm_friction(&self) -> Vec<(f64, f64)> {
        self.sim.actuators().iter().skip(3).map(|a| (a.friction.coulomb, a.friction.viscous)).collect()
    }

    /// Deploy the legs now: the ball and body are held where they are, at rest (the arms
    /// move on). No fall is detected while the legs are down.
    fn deploy_legs(&mut self) {
        self.sim.deploy_legs();
    }

    /// Retract the legs now: the robot must balance again.
    fn retract_legs(&mut self) {
        self.sim.retract_legs();
    }

    /// Lock (``locked=True``) or free a coordinate (index or joint name), e.g. rigid arms:
    /// its velocity is set to zero and its acceleration held at zero. Locks stay across
    /// ``reset``; ``deploy_legs``/``retract_legs`` and ``reset`` set the base coordinates.
    #[pyo3(signature = (coordinate, locked = true))]
    fn set_locked(&mut self, coordinate: &Bound<'_, PyAny>, locked: bool) -> PyResult<()> {
        let i = self.coordinate(coordinate)?;
        self.sim.set_locked(i, locked).map_err(sim_err)?;
        Ok(())
    }

    /// Whether a coordinate (index or joint name) is locked.
    fn is_locked(&self, coordinate: &Bound<'_, PyAny>) -> PyResult<bool> {
        let i = self.coordinate(coordinate)?;
        Ok(self.sim.plant().is_locked(i))
    }

    /// Schedule a push (see ``push``) at simulated time ``t`` (s). Scheduled events stay
    /// across ``reset`` (rewound); an event in the past raises SimError.
    fn schedule_push(&mut self, t: f64, frame: &str, wrench: &Bound<'_, PyAny>, duration: f64) -> PyResult<()> {
        let w = fixed_arg::<6>("wrench", wrench)?;
        self.schedule(t, Action::Push { frame: frame.to_owned(), wrench: w, duration })
    }

    /// Schedule attaching a payload (see ``add_payload``) at time ``t`` (s).
    #[pyo3(signature = (t, r#where, mass, com = None, inertia = None))]
    fn schedule_payload(
        &mut self,
        t: f64,
        r#where: &str,
        mass: f64,
        com: Option<&Bound<'_, PyAny>>,
        inertia: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let at = attachment(r#where)?;
        let payload = payload_arg(mass, com, inertia)?;
        self.schedule(t, Action::AttachPayload { at, payload })
    }

    /// Schedule a change of payload mass (see ``set_payload_mass``) at time ``t`` (s).
    fn schedule_set_payload_mass(&mut self, t: f64, r#where: &str, mass: f64) -> PyResult<()> {
        let at = attachment(r#where)?;
        self.schedule(t, Action::SetPayloadMass { at, mass })
    }

    /// Schedule removing the payload at ``where`` at time ``t`` (s).
    fn schedule_remove_payload(&mut self, t: f64, r#where: &str) -> PyResult<()> {
        let at = attachment(r#where)?;
        self.schedule(t, Action::RemovePayload { at })
    }

    /// Schedule deploying the legs at time ``t`` (s).
    fn schedule_deploy_legs(&mut self, t: f64) -> PyResult<()> {
        self.schedule(t, Action::DeployLegs)
    }

    /// Schedule retracting the legs at time ``t`` (s).
    fn schedule_retract_legs(&mut self, t: f64) -> PyResult<()> {
        self.schedule(t, Action::RetractLegs)
    }
}

/// Register the simulator's classes and exceptions in `ballbot._native`.
/// The simulator's sensor models (2.3.1, Table A.1: noise, per-run bias, quantisation, sampling
/// periods and latency), for a plant of the caller's (``ballbot.mujoco``).
///
/// ``SensorModel(variant="7dof", seed=0, noise=True)``; ``sample(t, q, v, theta, arm_torque)``
/// takes the true state in the simulator's coordinates (``q``, ``v``: ball x, y, lean x, lean y,
/// yaw, the arms), the drive encoders' true ball angles ``theta`` (2,) and the arm links'
/// transmitted torques, and returns the ``Sensors`` the controller gets now.
#[pyclass(name = "SensorModel", module = "ballbot")]
pub struct PySensorModel {
    model: ballbot_sim::sensors::SensorModel,
    nv: usize,
    n_arm: usize,
}

#[pymethods]
impl PySensorModel {
    #[new]
    #[pyo3(signature = (variant = "7dof", seed = 0, noise = true))]
    fn new(variant: &str, seed: u64, noise: bool) -> PyResult<PySensorModel> {
        let v = Variant::parse(variant).ok_or_else(|| {
            SimError::new_err(format!("unknown ballbot variant {variant:?}: expected \"7dof\" or \"2dof\""))
        })?;
        let cfg = if noise { SimConfig::new(v) } else { SimConfig::exact(v) };
        let n_arm = 2 * v.arm_dof();
        Ok(PySensorModel {
            model: ballbot_sim::sensors::SensorModel::new(cfg.sensors, seed, v.arm_dof()),
            nv: 5 + n_arm,
            n_arm,
        })
    }

    fn sample(
        &mut self,
        py: Python<'_>,
        t: f64,
        q: &Bound<'_, PyAny>,
        v: &Bound<'_, PyAny>,
        theta: &Bound<'_, PyAny>,
        arm_torque: &Bound<'_, PyAny>,
    ) -> PyResult<PySensors> {
        let (q, v) = (vec_arg("q", q)?, vec_arg("v", v)?);
        let arm_torque = vec_arg("arm_torque", arm_torque)?;
        let theta: [f64; 2] = fixed_arg("theta", theta)?;
        for (name, x, n) in [("q", &q, self.nv), ("v", &v, self.nv), ("arm_torque", &arm_torque, self.n_arm)] {
            if x.len() != n {
                return Err(length_err(name, n, x.len()));
            }
        }
        let truth = ballbot_sim::sensors::Truth { t, q: &q, v: &v, theta, arm_torque: &arm_torque };
        Ok(PySensors::new(py, &self.model.sample(&truth)))
    }
}

pub(crate) fn add_to_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySensorModel>()?;
    let py = m.py();
    m.add_class::<PySim>()?;
    m.add_class::<PySimState>()?;
    m.add_class::<PySensors>()?;
    m.add("SimError", py.get_type::<SimError>())?;
    m.add("FallenError", py.get_type::<FallenError>())?;
    m.add("SimUnknownFrameError", sim_unknown_frame_error_type(py)?)?;
    Ok(())
}
