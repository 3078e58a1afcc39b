//! The control stack of the balancing issue, as the executive schedules it: ball odometry
//! (eq. 5.2) and payload estimation from the joint torques, the balancing cascade with
//! COM-lean (3.3, 4.14-4.20), the flat planner's references (3.1.5, 3.2.4), and joint
//! torque-compliant arm control with gravity and payload compensation (4.1) and the joint-limit
//! safety check (4.4.1).

use ballbot_arms::min_jerk_profile;
use ballbot_arms::trajectory::{MIN_JERK_PEAK_ACCELERATION, MIN_JERK_PEAK_VELOCITY};
use ballbot_balance::{
    BalanceConfig, BalanceController, BalanceDesign, BalanceInput, BalanceReference, BallbotParams, ComLean,
    DesignSpec, FlatPlan,
};
use ballbot_estimation::{
    jacobian_column, BallOdometry, BallState, EstimationError, OdometryConfig, OdometryInput, PayloadSite,
    SiteMassConfig, SiteMassEstimator, SiteMassInput, VelocityEstimator, VelocityEstimatorConfig, VelocityFilterKind,
};
use ballbot_io::{ActuatorCommand, SensorFrame, MAX_ARM};
use ballbot_model::ballbot::{forearm_point, Arm, Robot, Variant, MAX_NV, NB};
use ballbot_model::{Data, FrameId, Model};
use nalgebra::{SVector, Vector3};

pub use crate::error::StackError;
use crate::joints::{JointGains, JointLoops, JointTick};
use crate::taskspace::TaskSpaceArms;
use crate::ControlStack;

/// How the payload mass is sensed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PayloadSensing {
    /// No payload sensed: the COM-lean uses the robot and the known hand loads
    /// ([`BallbotStack::set_hand_loads`]).
    None,
    /// A payload split between both hands, weighed from the joint torques (3.2.3.1).
    TwoDofTorque,
    /// A plank across both forearms (4.6.2.4), weighed from the joint torques.
    ForearmTorque,
    /// Loads in the hands weighed from the estimated hand wrenches (eq. 4.21, [`TaskSpaceArms`]).
    HandWrench,
}

/// Stack configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StackConfig {
    pub variant: Variant,
    pub com_compensation: bool,
    pub lean_rate_feedback: bool,
    pub design: DesignSpec,
    pub payload: PayloadSensing,
    /// Arm joint stiffness per N m of joint effort limit (1/rad) and damping ratio of it (s).
    pub arm_stiffness_per_effort: f64,
    pub arm_damping_time: f64,
    /// Integral time of the arm joint controller (s); 0 switches the integral off.
    pub arm_integral_time: f64,
    /// Time constant of the payload mass estimate (s).
    pub mass_filter_tau: f64,
    /// Where the plank weighed by `PayloadSensing::ForearmTorque` rests, as the fraction of
    /// the way from elbow to wrist (`SimConfig::plank_at`).
    pub plank_at: f64,
    /// Weigh the payload from the joint torques with the arm's and the load's accelerations
    /// (the inverse dynamics of the measured motion) instead of the static eq. 3.15; `false`
    /// is the static estimate, whose reading of the body's accelerations as load closes a loop
    /// through the COM-lean.
    pub payload_dynamics: bool,
    /// The joint-limit safety check (4.4.1) in the joint loops and under task-space control;
    /// on in `new` and in the daemon (`control.safety_check`).
    pub safety_check: bool,
}

impl StackConfig {
    pub fn new(variant: Variant) -> StackConfig {
        StackConfig {
            variant,
            com_compensation: true,
            lean_rate_feedback: true,
            design: DesignSpec::default(),
            payload: PayloadSensing::None,
            arm_stiffness_per_effort: 5.0,
            arm_damping_time: 0.08,
            arm_integral_time: 0.4,
            mass_filter_tau: 0.02,
            plank_at: 0.5,
            payload_dynamics: true,
            safety_check: true,
        }
    }
}

/// The references the scenario sets: ball path, yaw, arm joints.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct References {
    pub ball: [f64; 2],
    pub ball_vel: [f64; 2],
    pub yaw: f64,
    pub yaw_rate: f64,
    pub arm_q: [f64; MAX_ARM],
    pub arm_qd: [f64; MAX_ARM],
}

pub struct BallbotStack {
    config: StackConfig,
    n_arm: usize,
    controller: BalanceController,
    odometry: BallOdometry,
    com_lean: ComLean,
    params: BallbotParams,
    /// The robot's one model and the workspace of this tick's one pass of the rigid-body terms,
    /// which every consumer reads: gravity, payload estimate, hand loads, COM-lean, task space.
    model: Model,
    data: Data,
    /// The payload weighed from the joint torques (`PayloadSensing::{TwoDofTorque,
    /// ForearmTorque}`).
    payload: Option<SiteMassEstimator>,
    refs: References,
    plan: Option<FlatPlan>,
    plan_point: BalanceReference,
    // estimates
    /// The measured configuration: the ball from the odometry, lean, yaw and arm joints.
    q: [f64; MAX_NV],
    /// Arm joint rates from the incremental encoders, filtered.
    arm_rates: VelocityEstimator<MAX_ARM>,
    arm_rate: [f64; MAX_ARM],
    rate: [f64; 3],
    /// Model gravity torques at this tick's measured configuration (without payload).
    gravity: [f64; MAX_NV],
    mass: f64,
    /// Measured generalized velocity of this tick and its filtered derivative.
    accelerations: VelocityEstimator<MAX_NV>,
    velocity: [f64; MAX_NV],
    acceleration: [f64; MAX_NV],
    /// Known loads held in the hands (kg, left and right) and the hand frames: part of the
    /// arm model whose gravity the joint controller compensates (eq. 4.1).
    hand_loads: [f64; 2],
    hands: [FrameId; 2],
    /// Gravity torques of the hand loads on the arm joints at this tick.
    load_gravity: [f64; MAX_ARM],
    com: [f64; 2],
    com_rate: [f64; 2],
    lean_command: [f64; 2],
    /// Eq. 4.1 joint loops of both arms with the safety check (4.4.1).
    joint_loops: JointLoops,
    /// Arm joints beyond a soft limit at the last arm tick (bit `i`: arm joint `i`), and how
    /// many times a joint has entered that zone.
    limit_zone: u32,
    limit_entries: u64,
    /// Ball position and velocity from the odometry of the last balancing tick.
    ball: BallState,
    /// Observers and task-space arm control (ch. 5), when the scenario installs them.
    task_space: Option<Box<TaskSpaceArms>>,
}

impl BallbotStack {
    pub fn new(config: StackConfig) -> Result<BallbotStack, StackError> {
        let model = Model::from_urdf_str(config.variant.urdf())?;
        let n_arm = model.nv() - NB;
        let q0 = vec![0.0; model.nv()];
        let params = BallbotParams::from_model(&model, &q0)?;
        let design = BalanceDesign::new(&params, &config.design)?;
        let mut bc = BalanceConfig::from_design(&design);
        bc.com_compensation = config.com_compensation;
        bc.lean_rate_feedback = config.lean_rate_feedback;
        let controller = BalanceController::new(bc)?;
        let odometry = BallOdometry::new(OdometryConfig {
            dt: config.design.dt,
            ball_radius: params.x.r,
            velocity_filter_tau: config.design.velocity_filter_tau,
            flat_offset: [params.x.flat_offset(), params.y.flat_offset()],
            accel_per_lean: [params.x.accel_per_lean(), params.y.accel_per_lean()],
        })?;
        let sites = match config.payload {
            PayloadSensing::ForearmTorque => Arm::BOTH.map(|arm| {
                forearm_point(&model, arm, config.plank_at).map(|(frame, offset)| PayloadSite { frame, offset })
            }),
            PayloadSensing::None | PayloadSensing::TwoDofTorque | PayloadSensing::HandWrench => {
                [model.frame("ee_left"), model.frame("ee_right")]
                    .map(|f| f.map(|frame| PayloadSite { frame, offset: Vector3::zeros() }))
            }
        };
        let [left, right] = sites;
        let sites = [left?, right?];
        let payload = match config.payload {
            PayloadSensing::TwoDofTorque | PayloadSensing::ForearmTorque => {
                Some(SiteMassEstimator::new(SiteMassConfig {
                    sites,
                    arm_first: NB,
                    n_arm,
                    time_constant: config.mass_filter_tau,
                    dt: config.design.dt,
                    dynamic: config.payload_dynamics,
                    min_sensitivity: MIN_PAYLOAD_SENSITIVITY,
                })?)
            }
            PayloadSensing::None | PayloadSensing::HandWrench => None,
        };
        fn rates<const N: usize>(dt: f64, time_constant: f64) -> Result<VelocityEstimator<N>, EstimationError> {
            VelocityEstimator::new(VelocityEstimatorConfig {
                dt,
                filter: VelocityFilterKind::BackwardEuler { time_constant },
            })
        }
        let arm_rates = rates(config.design.dt, ARM_RATE_FILTER_S)?;
        let accelerations = rates(config.design.dt, ACCELERATION_FILTER_S)?;
        let name = |s: &PayloadSite| model.frames().get(s.frame).map(|f| f.name.clone()).unwrap_or_default();
        let com_lean =
            ComLean::with_sites(&model, (&name(&sites[0]), sites[0].offset), (&name(&sites[1]), sites[1].offset))?;
        let hands = [model.frame("ee_left")?, model.frame("ee_right")?];
        let mut kp = [0.0; MAX_ARM];
        let mut kd = [0.0; MAX_ARM];
        let mut braking_time = [0.0; MAX_ARM];
        let data = Data::new(&model);
        let inertia = arm_inertia(&model, n_arm)?;
        for i in 0..n_arm.min(MAX_ARM) {
            let e = model.joints()[NB + i].effort;
            kp[i] = config.arm_stiffness_per_effort * e;
            kd[i] = kp[i] * config.arm_damping_time;
            if config.variant == Variant::SevenDof {
                // A PD sampled at 250 Hz stays stable only up to about 8 Hz; the light wrist
                // and forearm joints get softer gains than their torque allows.
                let (m, w) = (inertia.apparent[i], 2.0 * std::f64::consts::PI * ARM_BANDWIDTH_HZ);
                kp[i] = kp[i].min(m * w * w);
                kd[i] = kd[i].min(2.0 * m * w);
            }
            braking_time[i] = if kd[i] > 0.0 { inertia.largest[i] / kd[i] } else { 0.0 };
        }
        let gains = JointGains {
            kp,
            kd,
            braking_time,
            integral_time: config.arm_integral_time,
            safety_check: config.safety_check,
        };
        let joint_loops = JointLoops::new(&model, n_arm / 2, &gains)?;
        Ok(BallbotStack {
            config,
            n_arm,
            controller,
            odometry,
            com_lean,
            params,
            model,
            data,
            payload,
            refs: References::default(),
            plan: None,
            plan_point: BalanceReference::default(),
            q: [0.0; MAX_NV],
            arm_rates,
            arm_rate: [0.0; MAX_ARM],
            rate: [0.0; 3],
            gravity: [0.0; MAX_NV],
            mass: 0.0,
            accelerations,
            velocity: [0.0; MAX_NV],
            acceleration: [0.0; MAX_NV],
            hand_loads: [0.0; 2],
            hands,
            load_gravity: [0.0; MAX_ARM],
            com: [0.0; 2],
            com_rate: [0.0; 2],
            lean_command: [0.0; 2],
            joint_loops,
            limit_zone: 0,
            limit_entries: 0,
            ball: BallState::default(),
            task_space: None,
        })
    }

    pub fn references(&self) -> &References {
        &self.refs
    }
    pub fn references_mut(&mut self) -> &mut References {
        &mut self.refs
    }
    /// The commanded lean `phi_d` of the last tick.
    pub fn lean_command(&self) -> [f64; 2] {
        self.lean_command
    }
    /// The COM-lean `phi_m` of the last tick.
    pub fn com_lean(&self) -> [f64; 2] {
        self.com
    }
    /// Estimated payload mass (kg).
    pub fn payload_estimate(&self) -> f64 {
        self.mass
    }

    /// The robot's model the stack runs on (every consumer of the tick reads its terms).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Install the observers and task-space arm control (made for this robot's model), with the
    /// joint loops' safety check.
    pub fn set_task_space(&mut self, mut arms: TaskSpaceArms) {
        arms.set_safety(self.joint_loops.seven_dof_safety());
        self.task_space = Some(Box::new(arms));
    }
    /// Arm joints beyond their soft limits at the last arm tick (4.4.1; bit `i`: arm joint `i`,
    /// left arm first), under joint or task-space control.
    pub fn joint_limit_zone(&self) -> u32 {
        self.limit_zone
    }
    /// Joints per arm (2 or 7).
    pub fn arm_dof(&self) -> usize {
        self.n_arm / 2
    }
    /// How many times an arm joint has entered its soft-limit zone.
    pub fn joint_limit_entries(&self) -> u64 {
        self.limit_entries
    }
    pub fn task_space(&self) -> Option<&TaskSpaceArms> {
        self.task_space.as_deref()
    }
    pub fn task_space_mut(&mut self) -> Option<&mut TaskSpaceArms> {
        self.task_space.as_deref_mut()
    }
    /// Ball position and velocity estimate of the last tick.
    pub fn ball_estimate(&self) -> BallState {
        self.ball
    }

    /// Start the arm references at `q` (no initial jump).
    pub fn initialise_arms(&mut self, q: &[f64; MAX_ARM]) {
        self.refs.arm_q = *q;
    }

    /// Follow a flat-planner ball move (3.1.5) from the current reference to `goal`, starting
    /// at `start` and lasting `duration`; call every tick.
    pub fn plan_ball_move(&mut self, t: f64, start: f64, duration: f64, goal: [f64; 2]) -> Result<(), StackError> {
        if self.plan.is_none() && t >= start {
            self.plan =
                Some(FlatPlan::rest_to_rest([self.params.x, self.params.y], self.refs.ball, goal, duration, start)?);
        }
        self.follow_ball_move(t);
        Ok(())
    }

    /// Replace any ball move by a flat-planner move (3.1.5) from the current reference to
    /// `goal`, starting at `t`, as fast as a planned lean of at most `max_lean` (rad) allows;
    /// `follow_ball_move` then advances it every tick.
    pub fn start_ball_move(&mut self, t: f64, goal: [f64; 2], max_lean: f64) -> Result<(), StackError> {
        let params = [self.params.x, self.params.y];
        let duration = FlatPlan::duration_for_lean(&params, self.refs.ball, goal, max_lean)?;
        self.plan = if duration > 0.0 {
            Some(FlatPlan::rest_to_rest(params, self.refs.ball, goal, duration, t)?)
        } else {
            None
        };
        Ok(())
    }

    /// Advance the ball move, if any, to time `t`.
    pub fn follow_ball_move(&mut self, t: f64) {
        if let Some(plan) = &self.plan {
            let p = plan.sample(t);
            self.refs.ball = p.position;
            self.refs.ball_vel = p.velocity;
            self.plan_point.lean = p.lean;
            self.plan_point.lean_rate = p.lean_rate;
            self.plan_point.drive_torque = p.drive_torque;
        }
    }

    /// Drop the ball move and its lean feed-forward: the references stay where they are.
    pub fn cancel_ball_move(&mut self) {
        self.plan = None;
        self.plan_point = BalanceReference::default();
    }

    /// Planned lean `phi_p` of the COM-aligned virtual ballbot and its rate (3.2.4), e.g. from
    /// a whole-body plan; the controller adds the COM-lean `phi_m` and the feedback.
    pub fn set_lean_feedforward(&mut self, lean: [f64; 2], lean_rate: [f64; 2]) {
        self.plan_point.lean = lean;
        self.plan_point.lean_rate = lean_rate;
    }

    /// Known loads held in the hands (kg, left and right; a point mass at each hand frame)
    /// that the joint controller's gravity compensation includes (eq. 4.1's `g` of the arm
    /// model with what it holds), and, where no payload is sensed, the COM-lean too.
    /// Rejects negative or non-finite masses.
    pub fn set_hand_loads(&mut self, loads: [f64; 2]) -> Result<(), StackError> {
        if loads.iter().any(|m| !m.is_finite() || *m < 0.0) {
            return Err(StackError::Plan {
                reason: format!("hand loads {loads:?} kg must be finite and not negative"),
            });
        }
        self.hand_loads = loads;
        Ok(())
    }

    /// Gravity torques `-m J_p^T g` of the hand loads, read at this tick's terms.
    fn update_load_gravity(&mut self) -> Result<(), StackError> {
        self.load_gravity = [0.0; MAX_ARM];
        let gvec = self.model.gravity();
        for (frame, mass) in self.hands.iter().zip(self.hand_loads.iter()) {
            if *mass == 0.0 {
                continue;
            }
            let jac = self.model.frame_jacobian_at_terms(&mut self.data, *frame)?;
            for (i, g) in self.load_gravity.iter_mut().enumerate().take(self.n_arm) {
                *g -= mass * jacobian_column(jac, NB + i).0.dot(&gvec);
            }
        }
        Ok(())
    }

    /// The measured generalized velocity (ball from the odometry, lean and yaw rates from the
    /// IMU, filtered arm rates; on legs the base stands still, 4.6.1) and, for the payload's
    /// inverse dynamics, its filtered derivative.
    fn update_motion(&mut self, differentiate: bool, on_legs: bool) {
        let n = self.n_arm.min(MAX_ARM);
        let mut v = [0.0; MAX_NV];
        if !on_legs {
            v[0] = self.ball.velocity[0];
            v[1] = self.ball.velocity[1];
            v[2..5].copy_from_slice(&self.rate);
        }
        v[NB..NB + n].copy_from_slice(&self.arm_rate[..n]);
        if differentiate {
            self.acceleration = self.accelerations.step(&SVector::from(v)).into();
        }
        self.velocity = v;
    }
}

impl ControlStack for BallbotStack {
    fn estimate(&mut self, frame: &SensorFrame, _t: f64) {
        // Sensing: the measured configuration and rates.
        let n = self.n_arm.min(MAX_ARM);
        self.q[2] = frame.lean[0];
        self.q[3] = frame.lean[1];
        self.q[4] = frame.yaw;
        self.q[NB..NB + n].copy_from_slice(&frame.arm_position[..n]);
        self.rate = frame.rate;
        let mut increments = SVector::<f64, MAX_ARM>::zeros();
        for (dst, src) in increments.iter_mut().zip(frame.arm_position_incremental.iter()).take(n) {
            *dst = *src;
        }
        self.arm_rate = self.arm_rates.step(&increments).into();
        let dynamic = self.payload.as_ref().is_some_and(|p| p.config().dynamic);
        let on_legs = frame.legs_deployed != 0;
        self.update_motion(dynamic, on_legs);
        // On legs the base stays where the legs were deployed (4.6.1).
        if !on_legs {
            self.q[0] = self.ball.position[0];
            self.q[1] = self.ball.position[1];
        }
        let nv = self.model.nv();
        // The tick's one pass of the rigid-body terms at the measured state; a refused pass
        // leaves none, so every reader below fails with a typed error instead of reading stale
        // terms.
        let terms = self.model.compute_all_terms(&mut self.data, &self.q[..nv], &self.velocity[..nv]).is_ok();
        if terms {
            self.gravity[..nv].copy_from_slice(self.data.gravity.as_slice());
        } else {
            self.gravity = [0.0; MAX_NV];
        }
        if let Some(ts) = self.task_space.as_deref_mut() {
            ts.estimate(frame, &self.model, &mut self.data, &self.q[..nv], &self.velocity[..nv]);
        }
        // Estimation: the payload (the torque sensors have their first reading after the first
        // step), the hand loads' gravity, the COM-lean with the loads, the ball.
        if self.config.payload == PayloadSensing::HandWrench {
            self.mass = self.task_space.as_deref().map_or(0.0, |ts| ts.payload_estimate());
        } else if let Some(estimator) = self.payload.as_mut().filter(|_| frame.t > 0.1) {
            let input = SiteMassInput {
                torque: &frame.arm_torque[..n],
                velocity: &self.velocity[..nv],
                acceleration: &self.acceleration[..nv],
            };
            let weighed = if terms { estimator.step(&self.model, &mut self.data, &input).ok() } else { None };
            if let Some(mass) = weighed {
                self.mass = mass;
            } else {
                estimator.reset(0.0);
                self.mass = 0.0;
            }
        }
        if !(terms && self.update_load_gravity().is_ok()) {
            self.load_gravity = [0.0; MAX_ARM];
        }
        // Unsensed, the COM-lean counts the known hand loads; sensed, the estimate split evenly.
        let loads = if self.config.payload == PayloadSensing::None { self.hand_loads } else { [0.5 * self.mass; 2] };
        let _ = self.com_lean.set_payloads(loads[0], loads[1]);
        if let Ok(cl) = self.com_lean.update(&self.model, &mut self.data, frame.rate[2], &self.arm_rate[..n]) {
            self.com = cl.lean;
            self.com_rate = cl.lean_rate;
        }
        // eq. 5.2: the ball from the drive encoders, the odometry's prediction about the COM-lean.
        self.ball = self.odometry.step(&OdometryInput {
            ball_angle: frame.ball_angle,
            lean: frame.lean,
            lean_rate: [frame.rate[0], frame.rate[1]],
            equilibrium_lean: if self.config.com_compensation { self.com } else { [0.0; 2] },
        });
    }

    fn balance(&mut self, _t: f64, _period: f64, command: &mut ActuatorCommand) {
        let (ball, lean_rate) = (self.ball, [self.rate[0], self.rate[1]]);
        let reference = BalanceReference {
            position: self.refs.ball,
            velocity: self.refs.ball_vel,
            yaw: self.refs.yaw,
            yaw_rate: self.refs.yaw_rate,
            ..self.plan_point
        };
        let out = self.controller.step(&BalanceInput {
            position: ball.position,
            velocity: ball.velocity,
            lean: [self.q[2], self.q[3]],
            lean_rate,
            yaw: self.q[4],
            yaw_rate: self.rate[2],
            com_lean: self.com,
            com_lean_rate: self.com_rate,
            reference,
        });
        command.drive = out.drive_torque;
        command.yaw = out.yaw_torque;
        self.lean_command = out.lean_command;
        if let Some(ts) = self.task_space.as_deref_mut() {
            ts.record_drive(out.drive_torque, out.yaw_torque);
        }
    }

    fn arms(&mut self, t: f64, period: f64, command: &mut ActuatorCommand) {
        // eq. 4.1: gravity compensation of the arm and its hand load plus a stiffness and
        // damping about the reference; the integral takes up an unknown payload's weight
        // without the estimate feeding back into the arm (the estimate reads the same torque
        // sensors). Every arm runs it; task-mode arms' torques are replaced below.
        let mut model_torque = [0.0; MAX_ARM];
        for ((m, g), load) in model_torque.iter_mut().zip(self.gravity.iter().skip(NB)).zip(self.load_gravity) {
            *m = g + load;
        }
        let n = self.n_arm.min(MAX_ARM);
        let tick = JointTick {
            q: self.q.get(NB..NB + n).unwrap_or(&[]),
            rate: &self.arm_rate[..n],
            q_ref: &self.refs.arm_q,
            rate_ref: &self.refs.arm_qd,
            model_torque: &model_torque,
            lean: [self.q[2], self.q[3]],
            yaw: self.q[4],
            period,
        };
        let mut zone = self.joint_loops.step(&tick, &mut command.arm);
        if let Some(ts) = self.task_space.as_deref_mut() {
            zone |= ts.arms(t, period, command);
        }
        self.limit_entries += u64::from((zone & !self.limit_zone).count_ones());
        self.limit_zone = zone;
    }
}

/// Bandwidth of the 7-DOF arm joint loops (Hz): a PD sampled at 250 Hz with a sample of
/// latency and a filtered velocity keeps its phase margin up to about this.
const ARM_BANDWIDTH_HZ: f64 = 8.0;

/// Time constant of the measured accelerations the payload estimate uses (s).
const ACCELERATION_FILTER_S: f64 = 0.02;

/// Time constant of the arm joint rates from the incremental encoders (s).
const ARM_RATE_FILTER_S: f64 = 0.01;

/// The payload estimate holds below this `sum s_i^2` of the per-kilogram joint torques
/// ((N m / kg)^2): the load has almost no lever arm (arms hanging down).
const MIN_PAYLOAD_SENSITIVITY: f64 = 0.1;

/// Arm poses (one 7-DOF arm; both arms take it) over which the arm gains are designed: hanging,
/// elbow at 90 deg, shoulder flexed 90 deg, both, and a multi-joint pose.
const ARM_DESIGN_POSES: [[f64; 7]; 5] = [
    [0.0; 7],
    [0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
    [std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [std::f64::consts::FRAC_PI_2, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0],
    [0.7, 0.5, 0.5, 1.2, 0.5, 0.5, 0.3],
];

/// Smallest apparent inertia of each arm joint over `ARM_DESIGN_POSES`: `1 / (A^-1)_ii` of the
/// arm's block `A` of the joint-space inertia, the inertia the joint drives when the others
/// yield. The diagonal `A_ii` overstates it many times where the light wrist and the forearm
/// couple (14 times at the elbow), and gains placed on `A_ii` close the coupled velocity loops
/// at up to 1100 1/s, four times what a 250 Hz loop can sample: the arms limit-cycle at 36 Hz.
/// Also the largest diagonal `A_ii`, the most a joint's own drive has to stop.
fn arm_inertia(model: &Model, n_arm: usize) -> Result<ArmInertia, StackError> {
    let mut data = Data::new(model);
    let dof = n_arm / 2;
    let mut out = ArmInertia { apparent: [f64::INFINITY; MAX_ARM], largest: [0.0; MAX_ARM] };
    let mut q = vec![0.0; model.nv()];
    for pose in ARM_DESIGN_POSES {
        for side in 0..2 {
            for (k, angle) in pose.iter().take(dof).enumerate() {
                q[NB + side * dof + k] = *angle;
            }
        }
        let m = model.crba(&mut data, &q)?;
        for side in 0..2 {
            let first = NB + side * dof;
            let block = m.view((first, first), (dof, dof)).clone_owned();
            let inverse = block.clone().cholesky().ok_or(StackError::ArmInertia)?.inverse();
            for k in 0..dof {
                let a = &mut out.apparent[side * dof + k];
                *a = a.min(1.0 / inverse[(k, k)]);
                let l = &mut out.largest[side * dof + k];
                *l = l.max(block[(k, k)]);
            }
        }
    }
    Ok(out)
}

/// Inertias of the arm joints over `ARM_DESIGN_POSES` (kg m^2, arm coordinates).
struct ArmInertia {
    apparent: [f64; MAX_ARM],
    largest: [f64; MAX_ARM],
}

/// Arm joint references as minimum-jerk moves at given times (the scenario's arm script).
#[derive(Clone, Debug)]
pub struct ArmPlan {
    n_arm: usize,
    arm_dof: usize,
    /// Maximum velocity of each arm joint (rad/s): the URDF's, Table 4.3 on the 7-DOF arms.
    velocity: [f64; MAX_ARM],
    start: [f64; MAX_ARM],
    /// (start time, duration, from, to), in time order.
    moves: Vec<(f64, f64, [f64; MAX_ARM], [f64; MAX_ARM])>,
}

/// Largest peak acceleration a joint move may ask of an arm joint (rad/s^2). The thesis states
/// none: the weakest joint, the 7-DOF shoulder, gets 45 rad/s^2 from its 120 N m peak (Table
/// 4.3) beyond the outstretched arm's weight, and this is less than half of it, leaving torque
/// for a payload and the feedback (the 6.18-6.20 plan asks 8 rad/s^2).
pub const MAX_JOINT_ACCELERATION: f64 = 20.0;

impl ArmPlan {
    /// An empty plan for `variant`'s arms, its moves held to their joints' limits.
    pub fn new(variant: Variant) -> Result<ArmPlan, StackError> {
        let arm_dof = variant.arm_dof();
        let mut velocity = [0.0; MAX_ARM];
        for (v, limit) in velocity.iter_mut().zip(Robot::new(variant)?.limits.arm()) {
            *v = limit.velocity;
        }
        Ok(ArmPlan { n_arm: 2 * arm_dof, arm_dof, velocity, start: [0.0; MAX_ARM], moves: Vec::new() })
    }

    fn last(&self) -> [f64; MAX_ARM] {
        self.moves.last().map_or(self.start, |m| m.3)
    }

    fn push(&mut self, at: f64, duration: f64, to: [f64; MAX_ARM]) -> Result<(), StackError> {
        let end = self.moves.last().map_or(f64::NEG_INFINITY, |m| m.0 + m.1);
        if !(duration > 0.0 && at.is_finite()) || at < end - 1e-12 {
            return Err(StackError::Plan {
                reason: format!("a move at {at} s for {duration} s overlaps the previous one (ends {end} s)"),
            });
        }
        let from = self.last();
        // Refused rather than time-scaled, as an end-effector move is: the caller chose the duration.
        for (i, ((a, b), limit)) in from.iter().zip(&to).zip(&self.velocity).take(self.n_arm).enumerate() {
            let (arm, k) = if i < self.arm_dof { (Arm::Left, i) } else { (Arm::Right, i - self.arm_dof) };
            let joint = u8::try_from(k + 1).unwrap_or(u8::MAX);
            let distance = (b - a).abs();
            let velocity = MIN_JERK_PEAK_VELOCITY * distance / duration;
            if velocity > *limit {
                return Err(StackError::JointTooFast { arm, joint, peak: velocity, limit: *limit });
            }
            let acceleration = MIN_JERK_PEAK_ACCELERATION * distance / (duration * duration);
            if acceleration > MAX_JOINT_ACCELERATION {
                return Err(StackError::JointAccelerationTooHigh {
                    arm,
                    joint,
                    peak: acceleration,
                    limit: MAX_JOINT_ACCELERATION,
                });
            }
        }
        self.moves.push((at, duration, from, to));
        Ok(())
    }

    /// Hold joint `joint` of both arms at `angle` from the start.
    pub fn hold_both_arms_joint(&mut self, joint: usize, angle: f64) {
        for side in 0..2 {
            if let Some(q) = self.start.get_mut(side * self.arm_dof + joint) {
                *q = angle;
            }
        }
    }

    /// Move joint `joint` of both arms to `angle` in `duration` from `at`.
    pub fn both_arms_joint(&mut self, at: f64, joint: usize, angle: f64, duration: f64) -> Result<(), StackError> {
        let mut to = self.last();
        for side in 0..2 {
            if let Some(q) = to.get_mut(side * self.arm_dof + joint) {
                *q = angle;
            }
        }
        self.push(at, duration, to)
    }

    /// Move joint `joint` of arm `side` (0 left, 1 right) to `angle`.
    pub fn arm_joint(
        &mut self,
        at: f64,
        side: usize,
        joint: usize,
        angle: f64,
        duration: f64,
    ) -> Result<(), StackError> {
        let mut to = self.last();
        if let Some(q) = to.get_mut(side * self.arm_dof + joint) {
            *q = angle;
        }
        self.push(at, duration, to)
    }

    /// Move both arms to whole poses (left, right; 7-DOF arms).
    pub fn arms_to(&mut self, at: f64, left: &[f64; 7], right: &[f64; 7], duration: f64) -> Result<(), StackError> {
        let mut to = self.last();
        for k in 0..self.arm_dof.min(7) {
            to[k] = left[k];
            to[self.arm_dof + k] = right[k];
        }
        self.push(at, duration, to)
    }

    /// Reference position and velocity at `t`.
    pub fn sample(&self, t: f64) -> ([f64; MAX_ARM], [f64; MAX_ARM]) {
        let mut q = self.start;
        let mut qd = [0.0; MAX_ARM];
        for (t0, dur, from, to) in &self.moves {
            if t < *t0 {
                break;
            }
            let profile = min_jerk_profile((t - t0) / dur);
            let (s, ds) = (profile.position, profile.velocity / dur);
            for i in 0..self.n_arm {
                q[i] = from[i] + (to[i] - from[i]) * s;
                qd[i] = (to[i] - from[i]) * ds;
            }
        }
        (q, qd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DMatrix, DVector, SymmetricEigen};

    /// Over the design poses, the fastest undamped mode (Hz) of the arm joint loops
    /// `A q'' = -K q - D q'` and the fastest rate of their velocity feedback `D / A` (1/s).
    fn fastest_arm_modes(model: &Model, kp: &[f64], kd: &[f64]) -> (f64, f64) {
        let mut data = Data::new(model);
        let mut q = vec![0.0; model.nv()];
        let (mut stiff, mut damp): (f64, f64) = (0.0, 0.0);
        for pose in ARM_DESIGN_POSES {
            q[NB..NB + 7].copy_from_slice(&pose);
            let a = model.crba(&mut data, &q).unwrap_or_else(|e| panic!("{e}")).view((NB, NB), (7, 7)).clone_owned();
            let l_inv = a
                .cholesky()
                .unwrap_or_else(|| panic!("not positive definite"))
                .l()
                .try_inverse()
                .unwrap_or_else(|| panic!("singular"));
            let modal = |g: &[f64]| {
                SymmetricEigen::new(
                    &l_inv * DMatrix::from_diagonal(&DVector::from_column_slice(&g[..7])) * l_inv.transpose(),
                )
                .eigenvalues
                .max()
            };
            stiff = stiff.max(modal(kp).sqrt() / (2.0 * std::f64::consts::PI));
            damp = damp.max(modal(kd));
        }
        (stiff, damp)
    }

    #[test]
    fn hand_loads_are_validated_and_weigh_on_the_arm_joints() {
        let mut stack = BallbotStack::new(StackConfig::new(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"));
        assert!(stack.set_hand_loads([-1.0, 0.0]).is_err());
        assert!(stack.set_hand_loads([0.0, f64::NAN]).is_err());
        // The right arm straight forward: 2 kg at the hand weighs m g r on the shoulder.
        stack.q[NB + 7] = std::f64::consts::FRAC_PI_2;
        stack.set_hand_loads([0.0, 2.0]).unwrap_or_else(|e| panic!("{e}"));
        let nv = stack.model.nv();
        let v = [0.0; MAX_NV];
        stack.model.compute_all_terms(&mut stack.data, &stack.q[..nv], &v[..nv]).unwrap_or_else(|e| panic!("{e}"));
        stack.update_load_gravity().unwrap_or_else(|e| panic!("{e}"));
        stack.model.forward_kinematics(&mut stack.data, &stack.q[..nv]).unwrap_or_else(|e| panic!("{e}"));
        let hand = stack.data.frame_placement(stack.hands[1]).map(|p| p.trans).unwrap_or_default();
        let shoulder = stack
            .data
            .frame_placement(stack.model.frame("right_link1").unwrap_or_else(|e| panic!("{e}")))
            .map(|p| p.trans)
            .unwrap_or_default();
        // The shoulder flexion axis is lateral: the lever is the forward distance.
        let lever = (hand - shoulder).x.abs();
        assert!(
            (stack.load_gravity[7].abs() - 2.0 * 9.81 * lever).abs() < 1e-6 * lever,
            "{} vs {}",
            stack.load_gravity[7],
            2.0 * 9.81 * lever
        );
        assert!(stack.load_gravity[..7].iter().all(|g| *g == 0.0));
    }

    #[test]
    fn the_stack_weighs_the_payload_from_the_joint_torques_of_its_frames() {
        // The 2-DOF arms at 80 deg hold 10 kg split between the hands, the body at rest: the
        // torque sensors read the arms' gravity plus the load's.
        let mut config = StackConfig::new(Variant::TwoDof);
        config.payload = PayloadSensing::TwoDofTorque;
        config.com_compensation = false;
        let mut stack = BallbotStack::new(config).unwrap_or_else(|e| panic!("{e}"));
        let model = Model::from_urdf_str(Variant::TwoDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        let mut data = Data::new(&model);
        let (alpha, mass) = (80f64.to_radians(), 10.0);
        let arms = [alpha, 0.0, alpha, 0.0];
        let mut q = vec![0.0; model.nv()];
        q[NB..].copy_from_slice(&arms);
        let mut frame = SensorFrame::default();
        frame.arm_position[..4].copy_from_slice(&arms);
        frame.arm_position_incremental[..4].copy_from_slice(&arms);
        let gravity = model.generalized_gravity(&mut data, &q).unwrap_or_else(|e| panic!("{e}")).clone_owned();
        frame.arm_torque[..4].copy_from_slice(&gravity.as_slice()[NB..]);
        for hand in ["ee_left", "ee_right"] {
            let id = model.frame(hand).unwrap_or_else(|e| panic!("{e}"));
            let jac = model.frame_jacobian(&mut data, &q, id).unwrap_or_else(|e| panic!("{e}"));
            for i in 0..4 {
                frame.arm_torque[i] -= 0.5 * mass * jacobian_column(jac, NB + i).0.dot(&model.gravity());
            }
        }
        for k in 0..500 {
            frame.t = k as f64 * 0.002;
            stack.estimate(&frame, frame.t);
        }
        assert!((stack.payload_estimate() - mass).abs() < 1e-6, "{}", stack.payload_estimate());
    }

    #[test]
    fn seven_dof_arm_gains_hold_every_coupled_mode_at_250_hz() {
        let stack = BallbotStack::new(StackConfig::new(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"));
        let arm_period = 2.0 * stack.config.design.dt;
        let (kp, kd, effort) = stack.joint_loops.gains();
        let (stiff, damp) = fastest_arm_modes(&stack.model, &kp, &kd);
        assert!(stiff <= 1.5 * ARM_BANDWIDTH_HZ, "fastest arm mode {stiff} Hz");
        assert!(damp * arm_period <= 1.0, "velocity feedback {damp} 1/s at {arm_period} s");
        // Gains placed on the diagonal of the inertia, as before, close the coupled velocity
        // loops far faster than the 250 Hz loop can sample them (a 36 Hz limit cycle).
        let mut data = Data::new(&stack.model);
        let m =
            stack.model.crba(&mut data, &vec![0.0; stack.model.nv()]).unwrap_or_else(|e| panic!("{e}")).clone_owned();
        let w = 2.0 * std::f64::consts::PI * ARM_BANDWIDTH_HZ;
        let kp_diagonal: Vec<f64> = (0..7).map(|i| (5.0 * effort[i]).min(m[(NB + i, NB + i)] * w * w)).collect();
        let kd_diagonal: Vec<f64> =
            (0..7).map(|i| (0.08 * kp_diagonal[i]).min(2.0 * m[(NB + i, NB + i)] * w)).collect();
        let (_, damp_diagonal) = fastest_arm_modes(&stack.model, &kp_diagonal, &kd_diagonal);
        assert!(damp_diagonal * arm_period > 4.0, "{damp_diagonal}");
        // Both arms get the same gains.
        assert_eq!(kp[..7], kp[7..14]);
    }

    #[test]
    fn a_joint_move_beyond_its_joints_table_4_3_speed_or_the_acceleration_limit_is_refused() {
        use ballbot_model::ballbot::ARM_MAX_RPM;
        let mut plan = ArmPlan::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
        let shoulder = ARM_MAX_RPM[0] * std::f64::consts::TAU / 60.0;
        // The right shoulder (2.2 rad/s) 1 rad in 0.8 s peaks at 2.34 rad/s: refused, named; the
        // same move in 0.9 s (2.08 rad/s) and a wrist's 1 rad in 0.8 s are taken.
        match plan.arm_joint(1.0, 1, 0, 1.0, 0.8) {
            Err(e @ StackError::JointTooFast { arm: Arm::Right, joint: 1, peak, limit }) => {
                assert!((peak - MIN_JERK_PEAK_VELOCITY / 0.8).abs() < 1e-12 && (limit - shoulder).abs() < 1e-9);
                let text = e.to_string();
                assert!(text.contains("right_j1") && text.contains("2.344") && text.contains("2.199"), "{text}");
            }
            other => panic!("{other:?}"),
        }
        plan.arm_joint(1.0, 1, 0, 1.0, 0.9).unwrap_or_else(|e| panic!("{e}"));
        plan.arm_joint(2.0, 0, 6, 1.0, 0.8).unwrap_or_else(|e| panic!("{e}"));
        // A short quick move of the left wrist: 0.1 rad in 0.15 s is 1.25 rad/s, within its
        // 8.9 rad/s, but 25.7 rad/s^2.
        match plan.arm_joint(3.0, 0, 4, 0.1, 0.15) {
            Err(e @ StackError::JointAccelerationTooHigh { arm: Arm::Left, joint: 5, limit, .. }) => {
                assert_eq!(limit, MAX_JOINT_ACCELERATION);
                assert!(e.to_string().contains("left_j5"), "{e}");
            }
            other => panic!("{other:?}"),
        }
        // A refused move leaves the plan as it was: the next starts where the last taken one ends.
        plan.arm_joint(3.0, 0, 4, 0.1, 0.2).unwrap_or_else(|e| panic!("{e}"));
        let (q, _) = plan.sample(10.0);
        assert_eq!((q[7], q[6], q[4]), (1.0, 1.0, 0.1));
        // The 2-DOF arms' assumed 2 rad/s (robots/README.md).
        let mut two = ArmPlan::new(Variant::TwoDof).unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(two.both_arms_joint(0.0, 0, 1.4, 1.0), Err(StackError::JointTooFast { joint: 1, .. })));
        two.both_arms_joint(0.0, 0, 1.4, 2.5).unwrap_or_else(|e| panic!("{e}"));
    }

    /// The acceleration limit is what every arm joint's peak torque (Table 4.3) gives its arm
    /// twice over, beyond the arm's weight, over poses through the joints' ranges.
    #[test]
    fn every_arm_joint_can_give_twice_the_joint_acceleration_limit() {
        for variant in [Variant::SevenDof, Variant::TwoDof] {
            let model = Model::from_urdf_str(variant.urdf()).unwrap_or_else(|e| panic!("{e}"));
            let mut data = Data::new(&model);
            let nv = model.nv();
            let (mut inertia, mut weight) = ([0.0f64; MAX_ARM], [0.0f64; MAX_ARM]);
            let mut seed = 7u64;
            for _ in 0..2000 {
                let mut q = vec![0.0; nv];
                for (i, x) in q.iter_mut().enumerate().skip(NB) {
                    seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
                    let j = &model.joints()[i];
                    let (lo, hi) = (j.lower.max(-std::f64::consts::PI), j.upper.min(std::f64::consts::PI));
                    *x = lo + (hi - lo) * u;
                }
                let m = model.crba(&mut data, &q).unwrap_or_else(|e| panic!("{e}")).clone();
                let g = model.generalized_gravity(&mut data, &q).unwrap_or_else(|e| panic!("{e}"));
                for i in 0..nv - NB {
                    inertia[i] = inertia[i].max(m[(NB + i, NB + i)]);
                    weight[i] = weight[i].max(g[NB + i].abs());
                }
            }
            for i in 0..nv - NB {
                let j = &model.joints()[NB + i];
                let reach = (j.effort - weight[i]) / inertia[i];
                assert!(reach >= 2.0 * MAX_JOINT_ACCELERATION, "{} gives {reach:.1} rad/s^2", j.name);
            }
        }
    }
}
