//! The task-space hands of the manipulation experiments (4.6.1, ch. 5): the 7-DOF robot with
//! [`TaskSpaceArms`] installed in the balancing stack, the task-space gains of Tables 5.1 and
//! 5.2, and the hands' true poses and errors, measured on the simulator's true state (as the
//! thesis measured them with an external camera, 5.4.1).

use ballbot_arms::{first_coordinate, Arm, Pose, TaskSpaceConfig};
use ballbot_model::ballbot::MAX_NV;
use ballbot_model::{Data, FrameId, Model};
use ballbot_sim::{Sim, Variant};
use nalgebra::{UnitQuaternion, Vector3};

use super::{sim_config, stack_config};
use crate::executive::Schedule;
use crate::scenario::metrics::{Metric, Metrics};
use crate::scenario::params::{Params, Spec};
use crate::scenario::script::ScenarioError;
use ballbot_control::stack::{BallbotStack, PayloadSensing, StackError};
use ballbot_control::taskspace::{
    effort, reach, shoulder_frame, ArmMode, TaskSpaceArms, TaskSpaceArmsConfig, WrenchSource,
};

/// An arm planning error as the scenario's error.
pub(crate) fn plan_err(e: ballbot_arms::ArmsError) -> ScenarioError {
    ScenarioError::Stack(StackError::Plan { reason: e.to_string() })
}

/// Joint pose of both arms (left, right) with the elbows bent and the hands in front; the
/// URDF mirrors the right shoulder's abduction axis (`right_j2` about -x), so the same angle
/// abducts both arms outward.
pub(crate) fn hands_forward(shoulder_flexion: f64, elbow: f64, abduction: f64) -> Vec<f64> {
    let mut q = vec![0.0; MAX_NV];
    for arm in [Arm::Left, Arm::Right] {
        let a = first_coordinate(arm);
        for (i, x) in [(0, shoulder_flexion), (1, abduction), (3, elbow)] {
            if let Some(q) = q.get_mut(a + i) {
                *q = x;
            }
        }
    }
    q
}

/// The hand's true pose in the simulator.
pub(crate) struct Truth {
    model: Model,
    data: Data,
    frames: [FrameId; 2],
    shoulders: [FrameId; 2],
}

impl Truth {
    pub(crate) fn new(sim: &Sim) -> Result<Truth, ScenarioError> {
        let model = sim.plant().model().clone();
        let frame = |name: &str| model.frame(name).map_err(|e| ScenarioError::from(StackError::from(e)));
        let frames = [frame("ee_left")?, frame("ee_right")?];
        let shoulders = [frame(shoulder_frame(Arm::Left))?, frame(shoulder_frame(Arm::Right))?];
        Ok(Truth { data: Data::new(&model), model, frames, shoulders })
    }

    /// The shoulders' true positions at the configuration of the last `poses` call.
    pub(crate) fn shoulder_positions(&self) -> [Vector3<f64>; 2] {
        self.shoulders.map(|f| self.data.frame_placement(f).map_or(Vector3::repeat(f64::NAN), |p| p.trans))
    }

    /// The hands' true poses (left, right).
    pub(crate) fn poses(&mut self, sim: &Sim) -> [Pose; 2] {
        let q = sim.state().q.as_slice();
        if self.model.forward_kinematics(&mut self.data, q).is_err() {
            return [Pose::new(Vector3::repeat(f64::NAN), UnitQuaternion::identity()); 2];
        }
        self.frames.map(|f| {
            self.data.frame_placement(f).map_or(Pose::new(Vector3::repeat(f64::NAN), UnitQuaternion::identity()), |p| {
                Pose::from_rotation(&p.rot, p.trans)
            })
        })
    }

    /// Linear velocity of the hands' origins (true state).
    pub(crate) fn velocities(&mut self, sim: &Sim) -> [Vector3<f64>; 2] {
        let (q, v) = (sim.state().q.as_slice(), sim.state().v.as_slice());
        let mut out = [Vector3::zeros(); 2];
        for (k, f) in self.frames.iter().enumerate() {
            if let Ok(j) = self.model.frame_jacobian(&mut self.data, q, *f) {
                out[k] = Vector3::new(
                    (0..v.len()).map(|c| j[(0, c)] * v[c]).sum(),
                    (0..v.len()).map(|c| j[(1, c)] * v[c]).sum(),
                    (0..v.len()).map(|c| j[(2, c)] * v[c]).sum(),
                );
            }
        }
        out
    }
}

/// Largest and last hand errors (true pose against the reference) over a time window.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct HandErrors {
    pub(crate) pos_max: f64,
    pub(crate) rot_max: f64,
    /// Largest rotation error about the world x and y axes (the thesis's "x and y axis").
    pub(crate) rot_xy_max: f64,
    pub(crate) pos_final: f64,
    pub(crate) rot_final: f64,
}

impl HandErrors {
    pub(crate) fn add(&mut self, actual: &Pose, reference: &Pose) {
        let p = (actual.position - reference.position).norm();
        let r = actual.orientation.angle_to(&reference.orientation);
        let axis = (reference.orientation * actual.orientation.inverse()).scaled_axis();
        self.pos_max = self.pos_max.max(p);
        self.rot_max = self.rot_max.max(r);
        self.rot_xy_max = self.rot_xy_max.max(axis.x.abs().max(axis.y.abs()));
        self.pos_final = p;
        self.rot_final = r;
    }

    pub(crate) fn report(&self, m: &mut Metrics) {
        m.insert("ee_pos_error_max_m".into(), Metric::Number(self.pos_max));
        m.insert("ee_rot_error_max_rad".into(), Metric::Number(self.rot_max));
        m.insert("ee_pos_error_final_m".into(), Metric::Number(self.pos_final));
        m.insert("ee_rot_error_final_rad".into(), Metric::Number(self.rot_final));
    }
}

/// The task-space configuration of Table 5.1 or 5.2 for `arm`, holding the posture of `q`,
/// run at the arm loop's period of `schedule`.
pub(crate) fn task_config(
    model: &Model,
    arm: Arm,
    table: u32,
    q: &[f64],
    schedule: &Schedule,
) -> Result<TaskSpaceConfig, ScenarioError> {
    let r = reach(model, arm).map_err(StackError::from)?;
    let mut c = if table == 1 {
        TaskSpaceConfig::table_5_1(arm, effort(model, arm), r)
    } else {
        TaskSpaceConfig::table_5_2(arm, effort(model, arm), r)
    };
    c.dt = schedule.arm_period();
    let a = first_coordinate(arm);
    c.null_posture = nalgebra::SVector::<f64, 7>::from_fn(|i, _| q.get(a + i).copied().unwrap_or(0.0));
    Ok(c)
}

/// Build the 7-DOF robot at joint pose `q` (legs deployed if asked) with the stack and the
/// task-space arms, at the base period of `schedule`.
pub(crate) fn robot(
    p: &Params,
    q: &[f64],
    legs: bool,
    configs: [Option<TaskSpaceConfig>; 2],
    payload: PayloadSensing,
    source: WrenchSource,
    schedule: &Schedule,
) -> Result<(Sim, BallbotStack), ScenarioError> {
    let torque_feedback = p.real("torque_feedback");
    let torque_integral = p.real("torque_integral");
    let variant = Variant::SevenDof;
    let mut sim = Sim::new(sim_config(p, variant))?;
    sim.reset(Some(q), None)?;
    if legs {
        sim.deploy_legs();
    }
    let mut stack = BallbotStack::new(stack_config(p, variant, payload))?;
    let mut arm_q = [0.0; ballbot_io::MAX_ARM];
    for (dst, src) in arm_q.iter_mut().zip(q.iter().skip(5)) {
        *dst = *src;
    }
    stack.initialise_arms(&arm_q);
    let mut c = TaskSpaceArmsConfig::new(schedule.period);
    c.controllers = configs;
    c.wrench_source = source;
    c.torque_feedback = torque_feedback;
    c.torque_integral = torque_integral;
    // The controller's model of the robot, without the payloads it does not know about.
    let model = Model::from_urdf_str(variant.urdf()).map_err(StackError::from)?;
    stack.set_task_space(TaskSpaceArms::new(&model, c)?);
    Ok((sim, stack))
}

/// The task-space arms the experiment installed.
pub(crate) fn ts(stack: &mut BallbotStack) -> Result<&mut TaskSpaceArms, ScenarioError> {
    stack
        .task_space_mut()
        .ok_or_else(|| ScenarioError::Stack(StackError::Plan { reason: "no task-space arms installed".into() }))
}

/// Switch both arms (those with controllers) to task mode at `from`, holding the hands.
pub(crate) fn hold_hands_from(stack: &mut BallbotStack, t: f64, from: f64) -> Result<(), ScenarioError> {
    let arms = ts(stack)?;
    for arm in Arm::BOTH {
        if t >= from && arms.mode(arm) == ArmMode::Joint && arms.target(arm).is_some() {
            arms.set_mode(arm, ArmMode::Task, t).map_err(plan_err)?;
        }
    }
    Ok(())
}

/// Joint torque feedback `K_t` around the task-space command (eq. 4.1), default `default`.
pub(crate) fn torque_feedback_spec(default: f64) -> Spec {
    Spec::real(
        "torque_feedback",
        default,
        0.0,
        0.95,
        "",
        "joint torque feedback K_t around the task-space command (eq. 4.1)",
    )
}

/// Integral gain `K_i` of the joint torque loop (beyond eq. 4.1).
pub(crate) fn torque_integral_spec() -> Spec {
    Spec::real("torque_integral", TaskSpaceArmsConfig::new(Schedule::default().period).torque_integral, 0.0, 200.0, "1/s", "integral gain K_i of the joint torque loop, which takes the joint friction out of the link torque (0: eq. 4.1 alone)")
}
