//! The manipulation layer of the control stack (4.4.3, ch. 5): every base tick, from the
//! whole-model rigid-body terms the stack computed at the measured state, the residual
//! observers (one per arm on the fixed-base arm model, one on the floating-base model with the
//! measured base motion), the hand wrenches (eq. 4.13) and payload masses (eq. 4.21); every arm
//! tick the floating-base task-space impedance of each arm in task mode (eqs. 5.19-5.33), with
//! the joint-limit safety check (4.4.1) added to its joint torques. Arms in joint mode keep the
//! joint controller of the balancing stack (eq. 4.1).

use ballbot_arms::{
    first_coordinate, Arm, ArmsError, EndEffectorState, MassFactor, Pose, PoseSample, SafetyCheck, TaskSpaceConfig,
    TaskSpaceImpedance, TaskSpaceInput, TaskSpaceOutput,
};
use ballbot_estimation::{drive_generalised_forces, payload_mass, ResidualObserver, RigidBodyTerms, WrenchEstimator};
use ballbot_io::{ActuatorCommand, SensorFrame};
use ballbot_model::ballbot::{MAX_NV, NB};
use ballbot_model::{Data, FrameId, Model, ModelError};
use nalgebra::{SVector, Vector3, Vector6};

/// Samples of the wrench moving average (4.4.3): 50 at 500 Hz, 0.1 s.
pub const WRENCH_WINDOW: usize = 50;
const ARM_DOF: usize = 7;

/// Which observer's residual the hand wrenches are computed from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WrenchSource {
    /// Per-arm fixed-base observers (4.4.3).
    FixedBase,
    /// The arm rows of the floating-base observer (beyond the thesis).
    FloatingBase,
}

/// How an arm is controlled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmMode {
    /// The balancing stack's joint controller (eq. 4.1) on the scenario's joint references.
    Joint,
    /// Floating-base task-space impedance (ch. 5).
    Task,
}

/// Configuration of [`TaskSpaceArms`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskSpaceArmsConfig {
    /// Task-space controllers (left, right); `None`: the arm stays in joint mode.
    pub controllers: [Option<TaskSpaceConfig>; 2],
    /// Observer cut-off (1/s) and base period (s).
    pub observer_gain: f64,
    pub dt: f64,
    pub wrench_source: WrenchSource,
    /// Time at which the wrench estimates are tared (`W_0`, eq. 4.13), after the observers
    /// have converged.
    pub tare_at: f64,
    /// Damping of the wrench pseudo-inverse (m).
    pub wrench_damping: f64,
    /// Joint torque feedback `K_t` of the inner loop (eq. 4.1, Fig. 4.15):
    /// `tau_m = tau* + K_t (tau* - tau)`, `K_t < 1` for the sampled loop (as in
    /// `ballbot_arms::JointImpedance`); it cuts the joint friction the task feels to `1 / (1 + K_t)`.
    pub torque_feedback: f64,
    /// Integral gain `K_i` (1/s) of the same loop, beyond eq. 4.1: `+ K_i int(tau* - tau)`
    /// drives the torque reaching the link to the command, so the task feels no joint friction
    /// once a joint slides (stiction becomes a short breakaway). Sampled at the arm period `T`
    /// with one sample of delay the loop is stable for `K_i T < 2 (1 - K_t)`; the default is a
    /// tenth of that at `K_t = 0.5` and the 250 Hz arm loop.
    pub torque_integral: f64,
}

impl TaskSpaceArmsConfig {
    pub fn new(dt: f64) -> TaskSpaceArmsConfig {
        TaskSpaceArmsConfig {
            controllers: [None, None],
            observer_gain: 50.0,
            dt,
            wrench_source: WrenchSource::FloatingBase,
            tare_at: 0.5,
            wrench_damping: 1e-3,
            torque_feedback: 0.5,
            torque_integral: 25.0,
        }
    }
}

/// Observers, wrench estimates and task-space controllers of both arms. Holds no model: every
/// tick reads the terms of the stack's one `Model` and `Data`.
pub struct TaskSpaceArms {
    config: TaskSpaceArmsConfig,
    /// The tick's terms, copied for the arm tick.
    terms: RigidBodyTerms,
    q: SVector<f64, MAX_NV>,
    ee: [EndEffectorState; 2],
    frames: [FrameId; 2],
    shoulders: [FrameId; 2],
    /// The shoulders' positions at the tick's configuration (the spline's timing, 5.3.7).
    shoulder_positions: [Vector3<f64>; 2],
    /// The model's gravity acceleration (eq. 4.21).
    gravity_acceleration: Vector3<f64>,
    controllers: [Option<TaskSpaceImpedance>; 2],
    modes: [ArmMode; 2],
    arm_observers: [ResidualObserver<ARM_DOF>; 2],
    whole: ResidualObserver<MAX_NV>,
    wrench: [WrenchEstimator<ARM_DOF, WRENCH_WINDOW>; 2],
    outputs: [Option<TaskSpaceOutput>; 2],
    ball_radius: f64,
    drive: [f64; 2],
    yaw_torque: f64,
    /// Measured arm joint torques of this tick.
    torque: [f64; 14],
    /// Integral of each arm joint's torque error `tau* - tau` (N m s).
    torque_error_integral: [f64; 14],
    tared: bool,
    t: f64,
    model_ok: bool,
    /// The joint-limit safety check of each arm (4.4.1), from the stack's joint loops.
    safety: [Option<SafetyCheck<ARM_DOF>>; 2],
    /// The task-space controllers' period and the arm loop's, when they differ: the task arms
    /// are not run (the joint loops keep them) until the schedule matches.
    period_mismatch: Option<(f64, f64)>,
}

fn arm_of(k: usize) -> Arm {
    if k == 0 {
        Arm::Left
    } else {
        Arm::Right
    }
}

/// The shoulder frame of an arm (the J2 axis point, Table 4.2 "shoulder").
pub fn shoulder_frame(arm: Arm) -> &'static str {
    match arm {
        Arm::Left => "left_link2",
        Arm::Right => "right_link2",
    }
}

/// The arm's reach from its shoulder: the farthest the hand gets over the elbow's range (the
/// off-centre elbow puts the maximum a little past the straight arm's 0.7355 m, Table 4.2).
pub fn reach(model: &Model, arm: Arm) -> Result<f64, ModelError> {
    let mut data = Data::new(model);
    let mut q = vec![0.0; model.nv()];
    let elbow = first_coordinate(arm) + 3;
    let (lo, hi) = model.joints().get(elbow).map_or((0.0, 0.0), |j| (j.lower, j.upper));
    let shoulder = model.frame(shoulder_frame(arm))?;
    let hand = model.frame(if arm == Arm::Left { "ee_left" } else { "ee_right" })?;
    let mut best = 0.0f64;
    for k in 0..=400 {
        q[elbow] = lo + (hi - lo) * k as f64 / 400.0;
        model.forward_kinematics(&mut data, &q)?;
        let s = data.frame_placement(shoulder).map(|p| p.trans).unwrap_or_default();
        let e = data.frame_placement(hand).map(|p| p.trans).unwrap_or_default();
        best = best.max((e - s).norm());
    }
    Ok(best)
}

/// Effort limits of an arm's joints.
pub fn effort(model: &Model, arm: Arm) -> SVector<f64, ARM_DOF> {
    let a = first_coordinate(arm);
    SVector::from_fn(|i, _| model.joints().get(a + i).map_or(0.0, |j| j.effort))
}

impl TaskSpaceArms {
    /// The layer for the robot `model` (sizes, frames, ball radius and gravity are read from it;
    /// every tick then runs on the terms of the same robot's model).
    pub fn new(model: &Model, config: TaskSpaceArmsConfig) -> Result<TaskSpaceArms, crate::error::StackError> {
        let plan = |e: ArmsError| crate::error::StackError::Plan { reason: e.to_string() };
        let est = |e: ballbot_estimation::EstimationError| crate::error::StackError::Plan { reason: e.to_string() };
        if !(0.0..1.0).contains(&config.torque_feedback) {
            return Err(crate::error::StackError::Plan {
                reason: format!("torque_feedback {} must be in [0, 1)", config.torque_feedback),
            });
        }
        // The torque loop runs at each controller's own period (the arm loop's).
        for arm_period in config.controllers.iter().flatten().map(|c| c.dt) {
            if !(config.torque_integral >= 0.0
                && config.torque_integral * arm_period < 2.0 * (1.0 - config.torque_feedback))
            {
                return Err(crate::error::StackError::Plan {
                    reason: format!("torque_integral {} 1/s must be >= 0 and below 2 (1 - K_t) / T = {} 1/s for the sampled torque loop", config.torque_integral, 2.0 * (1.0 - config.torque_feedback) / arm_period),
                });
            }
        }
        if model.nv() != MAX_NV {
            return Err(crate::error::StackError::Plan {
                reason: format!(
                    "task-space control needs the 19-DOF ballbot, the model has {} coordinates",
                    model.nv()
                ),
            });
        }
        let frames = [model.frame("ee_left")?, model.frame("ee_right")?];
        let shoulders = [model.frame(shoulder_frame(Arm::Left))?, model.frame(shoulder_frame(Arm::Right))?];
        let mut controllers = [None, None];
        for (slot, cfg) in controllers.iter_mut().zip(config.controllers.iter()) {
            if let Some(c) = cfg {
                *slot = Some(TaskSpaceImpedance::new(*c).map_err(plan)?);
            }
        }
        let k = config.observer_gain;
        let arm_obs = ResidualObserver::new(SVector::from_element(k), config.dt).map_err(est)?;
        let whole = ResidualObserver::new(SVector::from_element(k), config.dt).map_err(est)?;
        let wrench = WrenchEstimator::new(config.wrench_damping).map_err(est)?;
        let ball_radius = ballbot_balance::params::ball_radius(model);
        // Until the first tick, the shoulders of the zero configuration.
        let mut data = Data::new(model);
        model.forward_kinematics(&mut data, &[0.0; MAX_NV])?;
        let shoulder_positions =
            shoulders.map(|f| data.frame_placement(f).map_or(Vector3::repeat(f64::NAN), |p| p.trans));
        Ok(TaskSpaceArms {
            config,
            terms: RigidBodyTerms::default(),
            q: SVector::zeros(),
            ee: [EndEffectorState::default(); 2],
            frames,
            shoulders,
            shoulder_positions,
            gravity_acceleration: model.gravity(),
            controllers,
            modes: [ArmMode::Joint; 2],
            arm_observers: [arm_obs; 2],
            whole,
            wrench: [wrench; 2],
            outputs: [None, None],
            ball_radius,
            drive: [0.0; 2],
            yaw_torque: 0.0,
            torque: [0.0; 14],
            torque_error_integral: [0.0; 14],
            tared: false,
            t: 0.0,
            model_ok: false,
            safety: [None, None],
            period_mismatch: None,
        })
    }

    /// The drive and yaw torques the balancer commanded this tick (inputs of the floating-base
    /// observer's base rows).
    pub fn record_drive(&mut self, drive: [f64; 2], yaw: f64) {
        self.drive = drive;
        self.yaw_torque = yaw;
    }

    /// Base tick: end effectors, observers and wrenches at the measured state `(q, v)` (the
    /// stack's: the ball from the odometry, lean, yaw and arm joints), from the terms
    /// `model.compute_all_terms(data, q, v)` of this tick, which `data` keeps. Terms that are
    /// missing or of another model stop the task-space arms until the next tick.
    pub fn estimate(&mut self, frame: &SensorFrame, model: &Model, data: &mut Data, q: &[f64], v: &[f64]) {
        self.t = frame.t;
        for (dst, src) in self.q.iter_mut().zip(q.iter()) {
            *dst = *src;
        }
        self.model_ok = q.len() == MAX_NV
            && self.terms.update_at_terms(model, data, v).is_ok()
            && (0..2).all(|k| self.ee[k].update_at_terms(model, data, v, self.frames[k]).is_ok());
        for (position, shoulder) in self.shoulder_positions.iter_mut().zip(self.shoulders) {
            *position = match model.frame_placement_at_terms(data, shoulder) {
                Ok(p) if self.model_ok => p.trans,
                _ => Vector3::repeat(f64::NAN),
            };
        }
        if !self.model_ok {
            return;
        }
        let mut tau = SVector::<f64, MAX_NV>::zeros();
        let base = drive_generalised_forces(frame.lean, self.ball_radius, self.drive, self.yaw_torque);
        tau.fixed_rows_mut::<NB>(0).copy_from(&base);
        for (dst, src) in tau.iter_mut().skip(NB).zip(frame.arm_torque.iter()) {
            *dst = *src;
        }
        for (dst, src) in self.torque.iter_mut().zip(frame.arm_torque.iter()) {
            *dst = *src;
        }
        let r_whole = self.whole.step(&self.terms.floating_base(tau));
        if !self.tared && frame.t >= self.config.tare_at {
            self.tare();
        }
        for k in 0..2 {
            let a = first_coordinate(arm_of(k));
            let r_arm =
                self.arm_observers[k].step(&self.terms.fixed_base(a, tau.fixed_rows::<ARM_DOF>(a).into_owned()));
            let r = match self.config.wrench_source {
                WrenchSource::FixedBase => r_arm,
                WrenchSource::FloatingBase => r_whole.fixed_rows::<ARM_DOF>(a).into_owned(),
            };
            let j = self.ee[k].jacobian.fixed_columns::<ARM_DOF>(a).into_owned();
            self.wrench[k].step(&r, &j);
        }
    }

    /// Tare both wrench estimates now (`W_0` of eq. 4.13).
    pub fn tare(&mut self) {
        for w in &mut self.wrench {
            w.tare();
        }
        self.tared = true;
    }

    /// The joint-limit safety checks (4.4.1) of the arms (left, right) in task mode.
    pub fn set_safety(&mut self, safety: [Option<SafetyCheck<ARM_DOF>>; 2]) {
        self.safety = safety;
    }

    /// The task-space controllers' period against the arm loop's, if they differ (the task arms
    /// then stay under the joint loops).
    pub fn period_error(&self) -> Option<crate::error::StackError> {
        self.period_mismatch
            .map(|(configured, scheduled)| crate::error::StackError::ArmPeriod { configured, scheduled })
    }

    /// Arm tick, `period` seconds after the last: the task-mode arms' torques into `command`,
    /// with the safety check's torque on each joint beyond a soft limit. Returns the task-mode
    /// joints beyond a soft limit (bit `i`: arm joint `i`).
    pub fn arms(&mut self, t: f64, period: f64, command: &mut ActuatorCommand) -> u32 {
        let any_task = self.modes.iter().zip(self.controllers.iter()).any(|(m, c)| *m == ArmMode::Task && c.is_some());
        if !(any_task && self.model_ok) {
            return 0;
        }
        // The controllers' force-law derivative and the torque loop's gain bound (checked in
        // `new`) were designed at their configured period: run only on that schedule.
        self.period_mismatch = self
            .controllers
            .iter()
            .flatten()
            .map(|c| c.config().dt)
            .find(|dt| (dt - period).abs() > 1e-9 * period.abs())
            .map(|dt| (dt, period));
        if self.period_mismatch.is_some() {
            return 0;
        }
        let mut zone = 0;
        // One factor of M for both arms (eqs. 5.9, 5.32).
        let factor = MassFactor::new(&self.terms.mass);
        for k in 0..2 {
            if self.modes[k] != ArmMode::Task || !self.model_ok {
                continue;
            }
            let a = first_coordinate(arm_of(k));
            let ee = self.ee[k];
            let wrench = self.wrench[k].last().wrench;
            let Some(ctrl) = self.controllers[k].as_mut() else { continue };
            let input = TaskSpaceInput {
                t,
                mass: &self.terms.mass,
                nonlinear: &self.terms.nonlinear,
                v: &self.terms.v,
                q_arm: self.q.fixed_rows::<ARM_DOF>(a).into_owned(),
                end_effector: &ee,
                wrench,
            };
            let out = ctrl.step_factored(&input, factor.as_ref());
            let (kt, ki) = (self.config.torque_feedback, self.config.torque_integral);
            let limits = ctrl.config().effort;
            let mut torque = out.torque;
            // 4.4.1: the null space or the task may drive a joint toward its limit; the check
            // governs the task torque less its gravity and holds the joint off, added before the
            // torque loop so the loop delivers it too.
            if let Some(check) = &self.safety[k] {
                let v_arm = self.terms.v.fixed_rows::<ARM_DOF>(a).into_owned();
                let nominal = torque - self.terms.gravity.fixed_rows::<ARM_DOF>(a);
                let held = check.step(&input.q_arm, &v_arm, &nominal);
                torque += held.torque;
                // The other joints' task torques drive a governed joint through the arm's
                // inertia (the base held): its outward acceleration is cut too.
                if held.side.iter().any(|s| *s != 0.0) {
                    let inertia = self.terms.mass.fixed_view::<ARM_DOF, ARM_DOF>(a, a).into_owned();
                    if let Some(factor) = inertia.cholesky() {
                        let qdd = factor.solve(&(torque - self.terms.nonlinear.fixed_rows::<ARM_DOF>(a)));
                        torque += inertia * check.acceleration_cut(&input.q_arm, &v_arm, &qdd);
                    }
                }
                for (i, active) in held.active.iter().enumerate() {
                    if *active {
                        zone |= 1 << (a - NB + i);
                    }
                }
            }
            let integrals = self.torque_error_integral.iter_mut().skip(a - NB);
            for (i, ((dst, src), integral)) in
                command.arm.iter_mut().skip(a - NB).zip(torque.iter()).zip(integrals).enumerate()
            {
                let measured = self.torque.get(a - NB + i).copied().unwrap_or(*src);
                let limit = limits.get(i).copied().unwrap_or(0.0);
                *dst = torque_loop(*src, measured, integral, TorqueLoop { kt, ki, period, limit });
            }
            self.outputs[k] = Some(out);
        }
        zone
    }

    /// Switch an arm's mode at time `t`; task mode starts holding the measured hand pose.
    pub fn set_mode(&mut self, arm: Arm, mode: ArmMode, t: f64) -> Result<(), ArmsError> {
        let k = arm as usize;
        if mode == ArmMode::Task {
            let pose = self.ee[k].pose;
            let Some(ctrl) = self.controllers[k].as_mut() else {
                return Err(ArmsError::UnknownName {
                    what: "task-space controller for arm",
                    name: arm.prefix().into(),
                });
            };
            ctrl.start(t, pose)?;
            let a = first_coordinate(arm) - NB;
            for integral in self.torque_error_integral.iter_mut().skip(a).take(ARM_DOF) {
                *integral = 0.0;
            }
        }
        self.modes[k] = mode;
        Ok(())
    }

    /// New pose target (minimum-jerk spline from the current reference in `duration` s, or
    /// timed by the configured peak speeds when `None`).
    pub fn set_target(&mut self, arm: Arm, t: f64, target: Pose, duration: Option<f64>) -> Result<(), ArmsError> {
        let k = arm as usize;
        let shoulder = self.shoulder(arm);
        let Some(ctrl) = self.controllers[k].as_mut() else {
            return Err(ArmsError::UnknownName { what: "task-space controller for arm", name: arm.prefix().into() });
        };
        match duration {
            Some(d) => ctrl.set_target_in(t, target, shoulder, d),
            None => ctrl.set_target(t, target, shoulder),
        }
    }

    /// Desired wrench of an arm under the force or compliance law.
    pub fn set_force_target(&mut self, arm: Arm, wrench: Vector6<f64>) -> Result<(), ArmsError> {
        match self.controllers[arm as usize].as_mut() {
            Some(c) => c.set_force_target(wrench),
            None => Err(ArmsError::UnknownName { what: "task-space controller for arm", name: arm.prefix().into() }),
        }
    }

    /// The shoulder's position at the last tick's configuration.
    fn shoulder(&self, arm: Arm) -> Vector3<f64> {
        self.shoulder_positions[arm as usize]
    }

    /// The estimated hand pose (from the measured configuration).
    pub fn hand_pose(&self, arm: Arm) -> Pose {
        self.ee[arm as usize].pose
    }
    /// The hand's reference at `t` (task mode).
    pub fn reference(&self, arm: Arm, t: f64) -> Option<PoseSample> {
        self.controllers[arm as usize].as_ref().map(|c| c.reference(t))
    }
    pub fn target(&self, arm: Arm) -> Option<Pose> {
        self.controllers[arm as usize].as_ref().map(|c| *c.target())
    }
    pub fn mode(&self, arm: Arm) -> ArmMode {
        self.modes[arm as usize]
    }
    pub fn output(&self, arm: Arm) -> Option<&TaskSpaceOutput> {
        self.outputs[arm as usize].as_ref()
    }
    /// The filtered hand wrench the environment applies (eq. 4.13).
    pub fn wrench(&self, arm: Arm) -> Vector6<f64> {
        self.wrench[arm as usize].last().wrench
    }
    /// Residual of the floating-base observer.
    pub fn floating_residual(&self) -> SVector<f64, MAX_NV> {
        self.whole.residual()
    }
    /// Payload mass in one hand from its wrench (eq. 4.21).
    pub fn hand_payload(&self, arm: Arm) -> f64 {
        payload_mass(&self.wrench(arm).fixed_rows::<3>(0).into_owned(), &self.gravity_acceleration)
    }
    /// Payload mass in both hands (kg, not below zero); zero until the wrenches are tared,
    /// before which they carry the observers' start and the unknown bias `W_0`.
    pub fn payload_estimate(&self) -> f64 {
        if !self.tared {
            return 0.0;
        }
        (self.hand_payload(Arm::Left) + self.hand_payload(Arm::Right)).max(0.0)
    }
    /// Gravity torques `g(q)` at the measured configuration of this tick, if its terms were
    /// computed.
    pub fn gravity(&self) -> Option<&SVector<f64, MAX_NV>> {
        self.model_ok.then_some(&self.terms.gravity)
    }
    /// The whole-model terms of this tick.
    pub fn terms(&self) -> &RigidBodyTerms {
        &self.terms
    }
    pub fn end_effector(&self, arm: Arm) -> &EndEffectorState {
        &self.ee[arm as usize]
    }
}

/// Gains and limits of one joint's torque loop around the command.
#[derive(Clone, Copy, Debug)]
struct TorqueLoop {
    kt: f64,
    ki: f64,
    /// Sample period (s).
    period: f64,
    /// Effort limit (N m).
    limit: f64,
}

/// Motor torque for the link torque command `command` given the measured link torque:
/// eq. 4.1's torque feedback `K_t (tau* - tau)` and the integral `K_i int(tau* - tau)`, whose
/// share is bounded to a tenth of the effort limit (room for the joint friction, not for a
/// blocked joint) and held while the output saturates.
fn torque_loop(command: f64, measured: f64, integral: &mut f64, g: TorqueLoop) -> f64 {
    let e = command - measured;
    let bound = if g.ki > 0.0 { 0.1 * g.limit / g.ki } else { 0.0 };
    let next = (*integral + g.period * e).clamp(-bound, bound);
    let raw = command + g.kt * e + g.ki * next;
    let out = raw.clamp(-g.limit, g.limit);
    if out == raw || (e > 0.0) != (raw > 0.0) {
        *integral = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The link receives the motor torque less a friction `f` opposing the motion; the
    /// sensor's reading reaches the loop one sample late.
    fn run(ki: f64, kt: f64, steps: usize) -> Vec<f64> {
        let g = TorqueLoop { kt, ki, period: 0.004, limit: 100.0 };
        let (command, friction) = (10.0, 1.0);
        let (mut integral, mut measured) = (0.0, 0.0);
        (0..steps)
            .map(|_| {
                let motor = torque_loop(command, measured, &mut integral, g);
                measured = motor - friction;
                measured
            })
            .collect()
    }

    #[test]
    fn the_integral_takes_the_friction_out_of_the_link_torque() {
        // eq. 4.1 alone leaves f / (1 + K_t) of the friction on the link.
        let p = run(0.0, 0.5, 500);
        assert!((p[499] - (10.0 - 1.0 / 1.5)).abs() < 1e-9, "{}", p[499]);
        // With the default integral the link gets the command within 1e-6 N m in 2 s.
        let i = run(25.0, 0.5, 500);
        assert!((i[499] - 10.0).abs() < 1e-6, "{}", i[499]);
        // Beyond 2 (1 - K_t) / T the sampled loop diverges.
        let unstable = run(260.0, 0.5, 500);
        assert!(unstable[400..].iter().any(|m| (m - 10.0).abs() > 1.0));
    }

    #[test]
    fn the_integral_is_bounded_and_held_in_saturation() {
        let g = TorqueLoop { kt: 0.5, ki: 25.0, period: 0.004, limit: 20.0 };
        let mut integral = 0.0;
        // A blocked joint: the link never gets the torque; the integral stops at its bound.
        for _ in 0..10_000 {
            torque_loop(5.0, 0.0, &mut integral, g);
        }
        assert!((25.0 * integral - 2.0).abs() < 1e-12, "{integral}");
        // Saturated output: no further winding up.
        let mut held = 0.01;
        assert_eq!(torque_loop(19.0, 0.0, &mut held, g), 20.0);
        assert_eq!(held, 0.01);
    }

    #[test]
    fn the_torque_loop_gains_are_validated() {
        let model =
            Model::from_urdf_str(ballbot_model::ballbot::Variant::SevenDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        let mut c = TaskSpaceArmsConfig::new(0.002);
        // The torque loop runs at the controllers' period: 250 Hz, as the arm loop.
        let controller = |arm: Arm, dt: f64| {
            let mut t = TaskSpaceConfig::table_5_1(
                arm,
                effort(&model, arm),
                reach(&model, arm).unwrap_or_else(|e| panic!("{e}")),
            );
            t.dt = dt;
            Some(t)
        };
        c.controllers = [controller(Arm::Left, 0.004), controller(Arm::Right, 0.004)];
        c.torque_integral = 250.0;
        assert!(TaskSpaceArms::new(&model, c)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
            .contains("torque_integral"));
        c.torque_integral = -1.0;
        assert!(TaskSpaceArms::new(&model, c).is_err());
        c.torque_integral = 25.0;
        assert!(TaskSpaceArms::new(&model, c).is_ok());
        // An arm loop at the base rate samples twice as often: twice the integral is stable.
        c.controllers = [controller(Arm::Left, 0.002), controller(Arm::Right, 0.002)];
        c.torque_integral = 250.0;
        assert!(TaskSpaceArms::new(&model, c).is_ok());
    }
}
