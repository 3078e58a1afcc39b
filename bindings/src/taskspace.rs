//! `ballbot.ResidualObserver` and `ballbot.TaskSpaceImpedance`: the wrench observer (4.4.3)
//! and the floating-base task-space impedance of one arm (ch. 5) on the 19-DOF 7-DOF ballbot,
//! usable on their own with `ballbot.Sim` (or any source of `q`, `v`, torques). Each object
//! holds its model and workspace; a call allocates only its returned numpy array.
//! Bad arguments raise ValueError naming the field (the Rust error text); non-unit quaternions,
//! targets out of reach and force targets under the motion law included.

use ballbot_arms::{
    first_coordinate, Arm, ArmsError, EndEffectorState, Pose, TaskLaw, TaskSpaceConfig,
    TaskSpaceImpedance as RsTaskSpace, TaskSpaceInput, TaskStatus,
};
use ballbot_estimation::{payload_mass, ResidualObserver as RsObserver, RigidBodyTerms, WrenchEstimator};
use ballbot_model::ballbot::{Variant, MAX_NV};
use ballbot_model::{Data, FrameId, Model};
use nalgebra::{SVector, Vector3, Vector6};
use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::{vec_arg, vec_out};

const URDF: &str = Variant::SevenDof.urdf();
const WINDOW: usize = 50;

/// A hand pose for Python: position (3,) and quaternion `[x, y, z, w]` (4,).
type PoseArrays<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

fn value_err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn arm_arg(name: &str) -> PyResult<Arm> {
    match name {
        "left" => Ok(Arm::Left),
        "right" => Ok(Arm::Right),
        _ => Err(PyValueError::new_err(format!("arm `{name}` must be \"left\" or \"right\""))),
    }
}

fn ee_frame(arm: Arm) -> &'static str {
    match arm {
        Arm::Left => "ee_left",
        Arm::Right => "ee_right",
    }
}

fn fixed<const N: usize>(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<SVector<f64, N>> {
    let v = vec_arg(name, obj)?;
    if v.len() != N {
        return Err(PyValueError::new_err(format!("argument `{name}` has length {}, expected {N}", v.len())));
    }
    Ok(SVector::from_column_slice(&v))
}

fn model() -> PyResult<Model> {
    Model::from_urdf_str(URDF).map_err(value_err)
}

/// Residual momentum observer of the 7-DOF ballbot (eq. 4.12, standard form).
#[pyclass(module = "ballbot", name = "ResidualObserver", unsendable)]
pub struct PyResidualObserver {
    model: Model,
    data: Data,
    terms: RigidBodyTerms,
    observer: RsObserver<MAX_NV>,
    fixed_base: bool,
    frames: [FrameId; 2],
    wrench: [WrenchEstimator<7, WINDOW>; 2],
    ee: [EndEffectorState; 2],
    q: SVector<f64, MAX_NV>,
}

#[pymethods]
impl PyResidualObserver {
    #[new]
    #[pyo3(signature = (gain = 50.0, dt = 0.002, fixed_base = false, wrench_damping = 1e-3))]
    fn new(gain: f64, dt: f64, fixed_base: bool, wrench_damping: f64) -> PyResult<Self> {
        let model = model()?;
        let frames = [model.frame("ee_left").map_err(value_err)?, model.frame("ee_right").map_err(value_err)?];
        let w = WrenchEstimator::new(wrench_damping).map_err(value_err)?;
        Ok(PyResidualObserver {
            data: Data::new(&model),
            model,
            terms: RigidBodyTerms::default(),
            observer: RsObserver::new(SVector::from_element(gain), dt).map_err(value_err)?,
            fixed_base,
            frames,
            wrench: [w; 2],
            ee: [EndEffectorState::default(); 2],
            q: SVector::zeros(),
        })
    }

    /// One sample at configuration ``q``, velocity ``v`` (19 each) and generalised input forces
    /// ``tau`` (19: the drive's on the base coordinates, the measured joint torques on the
    /// arms). Returns the residual (19) ~ ``J^T F`` of the external wrenches. With
    /// ``fixed_base=True`` the arms' fixed-base model is used (base velocity taken as zero) and
    /// the base rows are zero. Also updates both hands' wrench estimates.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        tau: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q: SVector<f64, MAX_NV> = fixed("q", q)?;
        let v: SVector<f64, MAX_NV> = fixed("v", v)?;
        let tau: SVector<f64, MAX_NV> = fixed("tau", tau)?;
        self.q = q;
        self.terms.update(&self.model, &mut self.data, q.as_slice(), v.as_slice()).map_err(value_err)?;
        let r = if self.fixed_base {
            let mut r = SVector::<f64, MAX_NV>::zeros();
            let mut input = self.terms.floating_base(tau);
            input.momentum = self.terms.mass * self.terms.v_fixed;
            input.coriolis_transpose_v = self.terms.coriolis_transpose_v_fixed;
            let full = self.observer.step(&input);
            r.fixed_rows_mut::<14>(5).copy_from(&full.fixed_rows::<14>(5));
            r
        } else {
            self.observer.step(&self.terms.floating_base(tau))
        };
        for k in 0..2 {
            self.ee[k]
                .update(&self.model, &mut self.data, q.as_slice(), v.as_slice(), self.frames[k])
                .map_err(value_err)?;
            let a = first_coordinate(if k == 0 { Arm::Left } else { Arm::Right });
            let j = self.ee[k].jacobian.fixed_columns::<7>(a).into_owned();
            self.wrench[k].step(&r.fixed_rows::<7>(a).into_owned(), &j);
        }
        Ok(vec_out(py, r.as_slice()))
    }

    /// Take the next wrench estimates as the bias ``W_0`` (eq. 4.13).
    fn tare(&mut self) {
        for w in &mut self.wrench {
            w.tare();
        }
    }

    /// Filtered wrench ``[force; moment]`` the environment applies at a hand (eq. 4.13).
    fn wrench<'py>(&self, py: Python<'py>, arm: &str) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let w = self.wrench[arm_arg(arm)? as usize].last().wrench;
        Ok(vec_out(py, w.as_slice()))
    }

    /// Payload mass in a hand (kg, eq. 4.21).
    fn payload_mass(&self, arm: &str) -> PyResult<f64> {
        let w = self.wrench[arm_arg(arm)? as usize].last().wrench;
        Ok(payload_mass(&Vector3::new(w[0], w[1], w[2]), &self.model.gravity()))
    }

    /// The last residual.
    #[getter]
    fn residual<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, self.observer.residual().as_slice())
    }

    fn __repr__(&self) -> String {
        format!("ResidualObserver(fixed_base={})", if self.fixed_base { "True" } else { "False" })
    }
}

/// Floating-base task-space impedance of one arm of the 7-DOF ballbot (ch. 5).
#[pyclass(module = "ballbot", name = "TaskSpaceImpedance", unsendable)]
pub struct PyTaskSpaceImpedance {
    model: Model,
    data: Data,
    terms: RigidBodyTerms,
    ee: EndEffectorState,
    frame: FrameId,
    shoulder: FrameId,
    arm: Arm,
    ctrl: RsTaskSpace,
}

impl PyTaskSpaceImpedance {
    fn update(&mut self, q: &SVector<f64, MAX_NV>, v: &SVector<f64, MAX_NV>) -> PyResult<()> {
        self.terms.update(&self.model, &mut self.data, q.as_slice(), v.as_slice()).map_err(value_err)?;
        self.ee.update(&self.model, &mut self.data, q.as_slice(), v.as_slice(), self.frame).map_err(value_err)
    }

    fn shoulder_at(&mut self, q: &SVector<f64, MAX_NV>) -> PyResult<Vector3<f64>> {
        self.model.forward_kinematics(&mut self.data, q.as_slice()).map_err(value_err)?;
        Ok(self.data.frame_placement(self.shoulder).map_or(Vector3::repeat(f64::NAN), |p| p.trans))
    }
}

#[pymethods]
impl PyTaskSpaceImpedance {
    /// ``arm``: "left" or "right"; ``gains``: "table_5_1" or "table_5_2" (the thesis's);
    /// ``law``: "motion" (eq. 5.19), "force" (5.25) or "compliance" (5.30); ``dt``: period.
    #[new]
    #[pyo3(signature = (arm = "right", gains = "table_5_1", law = "motion", dt = 0.004))]
    fn new(arm: &str, gains: &str, law: &str, dt: f64) -> PyResult<Self> {
        let arm = arm_arg(arm)?;
        let model = model()?;
        let a = first_coordinate(arm);
        let effort = SVector::<f64, 7>::from_fn(|i, _| model.joints().get(a + i).map_or(0.0, |j| j.effort));
        let shoulder = model.frame(if arm == Arm::Left { "left_link2" } else { "right_link2" }).map_err(value_err)?;
        let frame = model.frame(ee_frame(arm)).map_err(value_err)?;
        let mut data = Data::new(&model);
        let zero = vec![0.0; model.nv()];
        model.forward_kinematics(&mut data, &zero).map_err(value_err)?;
        let s = data.frame_placement(shoulder).map(|p| p.trans).unwrap_or_default();
        let e = data.frame_placement(frame).map(|p| p.trans).unwrap_or_default();
        let reach = (e - s).norm();
        let mut c = match gains {
            "table_5_1" => TaskSpaceConfig::table_5_1(arm, effort, reach),
            "table_5_2" => TaskSpaceConfig::table_5_2(arm, effort, reach),
            other => {
                return Err(PyValueError::new_err(format!("gains `{other}` must be \"table_5_1\" or \"table_5_2\"")))
            }
        };
        c.law = match law {
            "motion" => TaskLaw::Motion,
            "force" => TaskLaw::Force,
            "compliance" => TaskLaw::Compliance,
            other => {
                return Err(PyValueError::new_err(format!(
                    "law `{other}` must be \"motion\", \"force\" or \"compliance\""
                )))
            }
        };
        c.dt = dt;
        let ctrl = RsTaskSpace::new(c).map_err(value_err)?;
        Ok(PyTaskSpaceImpedance {
            data,
            model,
            terms: RigidBodyTerms::default(),
            ee: EndEffectorState::default(),
            frame,
            shoulder,
            arm,
            ctrl,
        })
    }

    /// Coordinates of this arm's joints in ``q`` (its torques go to ``Sim`` inputs
    /// ``3 + (coordinate - 5)``).
    #[getter]
    fn joint_indices(&self) -> Vec<usize> {
        let a = first_coordinate(self.arm);
        (a..a + 7).collect()
    }

    /// The hand pose at ``q``: ``(position (3,), quaternion [x, y, z, w] (4,))``.
    fn hand_pose<'py>(&mut self, py: Python<'py>, q: &Bound<'py, PyAny>) -> PyResult<PoseArrays<'py>> {
        let q: SVector<f64, MAX_NV> = fixed("q", q)?;
        self.update(&q, &SVector::zeros())?;
        let p = self.ee.pose;
        Ok((vec_out(py, p.position.as_slice()), vec_out(py, p.orientation.coords.as_slice())))
    }

    /// Hold the hand pose of configuration ``q`` from time ``t`` (call before the first step).
    fn start(&mut self, t: f64, q: &Bound<'_, PyAny>) -> PyResult<()> {
        let q: SVector<f64, MAX_NV> = fixed("q", q)?;
        self.update(&q, &SVector::zeros())?;
        self.ctrl.start(t, self.ee.pose).map_err(value_err)
    }

    /// New pose target at ``t`` (``position`` (3,), ``quaternion`` [x, y, z, w] of unit norm):
    /// a minimum-jerk spline from the current reference, in ``duration`` s or timed by the
    /// gains' peak speeds. ``q`` gives the shoulder position for the reach check. Raises
    /// ValueError (target out of reach, non-unit quaternion, NaN) and keeps the old target.
    #[pyo3(signature = (t, position, quaternion, q, duration = None))]
    fn set_target(
        &mut self,
        t: f64,
        position: &Bound<'_, PyAny>,
        quaternion: &Bound<'_, PyAny>,
        q: &Bound<'_, PyAny>,
        duration: Option<f64>,
    ) -> PyResult<()> {
        let p: SVector<f64, 3> = fixed("position", position)?;
        let quat: SVector<f64, 4> = fixed("quaternion", quaternion)?;
        let q: SVector<f64, MAX_NV> = fixed("q", q)?;
        let pose = Pose::from_parts([p[0], p[1], p[2]], [quat[0], quat[1], quat[2], quat[3]]).map_err(value_err)?;
        let shoulder = self.shoulder_at(&q)?;
        let r: Result<(), ArmsError> = match duration {
            Some(d) => self.ctrl.set_target_in(t, pose, shoulder, d),
            None => self.ctrl.set_target(t, pose, shoulder),
        };
        r.map_err(value_err)
    }

    /// Desired wrench of the environment on the hand (force and compliance laws only).
    fn set_force_target(&mut self, wrench: &Bound<'_, PyAny>) -> PyResult<()> {
        let w: Vector6<f64> = fixed("wrench", wrench)?;
        self.ctrl.set_force_target(w).map_err(value_err)
    }

    /// One arm tick at time ``t``, configuration ``q`` and velocity ``v`` (19 each) with the
    /// estimated hand wrench ``wrench`` (6, default zero): the arm's 7 joint torques. A
    /// non-finite input holds the last safe command (``status`` "held").
    #[pyo3(signature = (t, q, v, wrench = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        v: &Bound<'py, PyAny>,
        wrench: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q: SVector<f64, MAX_NV> = fixed("q", q)?;
        let v: SVector<f64, MAX_NV> = fixed("v", v)?;
        let w: Vector6<f64> = match wrench {
            Some(w) => fixed("wrench", w)?,
            None => Vector6::zeros(),
        };
        let finite = q.iter().chain(v.iter()).all(|x| x.is_finite());
        if finite {
            self.update(&q, &v)?;
        }
        let a = first_coordinate(self.arm);
        let ee = if finite {
            self.ee
        } else {
            EndEffectorState { pose: Pose::new(Vector3::repeat(f64::NAN), self.ee.pose.orientation), ..self.ee }
        };
        let input = TaskSpaceInput {
            t,
            mass: &self.terms.mass,
            nonlinear: &self.terms.nonlinear,
            v: &self.terms.v,
            q_arm: q.fixed_rows::<7>(a).into_owned(),
            end_effector: &ee,
            wrench: w,
        };
        let out = self.ctrl.step(&input);
        Ok(vec_out(py, out.torque.as_slice()))
    }

    /// Status of the last step: "ok", "singular" or "held".
    #[getter]
    fn status(&self) -> &'static str {
        match self.ctrl.last().status {
            TaskStatus::Ok => "ok",
            TaskStatus::Singular => "singular",
            TaskStatus::Held => "held",
        }
    }

    /// Pose error ``[p_d - p; e_theta]`` of the last step (eqs. 5.11-5.14).
    #[getter]
    fn error<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, self.ctrl.last().error.as_slice())
    }

    /// The reference position at ``t``.
    fn reference_position<'py>(&self, py: Python<'py>, t: f64) -> Bound<'py, PyArray1<f64>> {
        vec_out(py, self.ctrl.reference(t).pose.position.as_slice())
    }

    fn __repr__(&self) -> String {
        format!("TaskSpaceImpedance(arm=\"{}\", law={:?})", self.arm.prefix(), self.ctrl.config().law)
    }
}

pub(crate) fn add_to_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyResidualObserver>()?;
    m.add_class::<PyTaskSpaceImpedance>()?;
    Ok(())
}
