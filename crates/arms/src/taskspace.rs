//! Floating-base task-space impedance control of one arm on the whole 19-DOF model (ch. 5):
//! motion, force and compliance laws (eqs. 5.19, 5.25, 5.30), the dynamically consistent
//! null-space projection (5.31-5.32) with joint regulation (5.33), minimum-jerk pose
//! references (5.3.7), and the ball position command of method 2 (5.3.6.2).
//!
//! Per arm tick, with `M`, `h` of the whole model at the measured configuration (lean and yaw
//! from the IMU, ball from odometry, both arms), the end effector's Jacobian `J` (6 x 19) and
//! `J̇ q̇`:
//!
//! - `Lambda = (J M^-1 J^T)^-1`, `mu = Lambda (J M^-1 h - J̇ q̇)` (eq. 5.9);
//! - the task acceleration `ẍ*` of the law, with `e = x_d - x` and every law restoring
//!   (SPEC.md §5): motion `ẍ_d + Lambda^-1 (K_d e + B_d ė)` (5.16; the feed-forward `ẍ_d` of
//!   the reference added), force `K_fp e_f + K_fd ė_f - B_f ẋ` (5.22, `e_f = F_ext - F_d`, with
//!   a velocity damping `B_f` so that the law is stable in free space), compliance
//!   `ẍ_d + M_d^-1 (K_d e + B_d ė + e_f)` (5.27);
//! - the gains are physical (N/m, N m/rad): Tables 5.1 and 5.2 set `b_i = 2 sqrt(k_i m_i)`,
//!   critical damping of a spring `k_i` on a mass `m_i`, which is the task inertia `Lambda_ii`
//!   in the motion law (so 5.16's `K̄_d = Lambda^-1 K_d`) and `M_d` in the compliance law;
//! - `F* = Lambda ẍ* + mu - F_ext` and `tau = J^T F* + (I - J^T J^T#) tau_null` (5.31) with
//!   `J^T# = Lambda J M^-1` (5.32) and `tau_null = K_qp (q_d - q) - K_qd q̇ + h` (5.33 with the
//!   restoring sign, plus `h` so that the null space is gravity-compensated as well; the sum
//!   is `h + J^T Lambda (ẍ* - J̇ q̇) - J^T F_ext + N^T (K_qp (q_d - q) - K_qd q̇)`);
//! - the arm's 7 rows of `tau`, saturated to the effort limits. The ball and lean rows are not
//!   actuated by the arm: the balancing controller owns the ball (5.3.5), and sees the arms'
//!   reaction through its COM-lean.
//!
//! Bad input: targets are validated when set (finite, unit quaternion, within reach of the
//! shoulder) with a typed error, and the previous target stays; a force target under the motion
//! law is an error. In `step`, a non-finite input or a failed factorisation holds the last safe
//! command (status `Held`); an arm Jacobian whose smallest singular value falls below the
//! configured floor is reported `Singular` and its torques stay saturated to the effort limits.

use ballbot_model::ballbot::{Arm, ARM0, MAX_NV};
use ballbot_model::{Data, FrameId, Model, ModelError};
use nalgebra::{SMatrix, SVector, Vector2, Vector3, Vector6};

use crate::error::{check_vector, positive, ArmsError};
use crate::mass_factor::MassFactor;
use crate::pose::{at_rest, pose_error, pose_move_duration, Pose, PoseSample, PoseSpline};

/// Coordinates of the 19-DOF model (eq. 5.3).
pub const NV: usize = MAX_NV;
/// Joints of one arm.
pub const ARM_DOF: usize = 7;

/// Peak hand speeds and accelerations a move may ask of an arm: the shoulder joints' 2.2 rad/s
/// (Table 4.3) at the arm's 0.7 m reach and the elbow's 3.56 rad/s, with accelerations the
/// arm's peak torques give its links (thesis 5.4.2.1 peaks at 0.6 m/s).
pub const MAX_HAND_SPEED: f64 = 1.5;
pub const MAX_HAND_ACCELERATION: f64 = 10.0;
pub const MAX_HAND_RATE: f64 = 4.0;
pub const MAX_HAND_ANGULAR_ACCELERATION: f64 = 40.0;

/// A minimum-jerk move of length 1 over 1 s peaks at this speed and acceleration (eq. 5.37).
const MIN_JERK_PEAK_SPEED: f64 = 1.875;
const MIN_JERK_PEAK_ACCELERATION: f64 = 5.773_502_691_896_258;

type Vec7 = SVector<f64, ARM_DOF>;

/// First coordinate of `arm` (left arm first).
pub fn first_coordinate(arm: Arm) -> usize {
    match arm {
        Arm::Left => ARM0,
        Arm::Right => ARM0 + ARM_DOF,
    }
}

/// The end effector's kinematics at one configuration in fixed-size storage.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndEffectorState {
    pub pose: Pose,
    /// Frame Jacobian (6 x 19, LOCAL_WORLD_ALIGNED, `[linear; angular]`).
    pub jacobian: SMatrix<f64, 6, NV>,
    /// `J̇ q̇`.
    pub jdot_v: Vector6<f64>,
    /// `J q̇`.
    pub twist: Vector6<f64>,
}

impl Default for EndEffectorState {
    fn default() -> Self {
        EndEffectorState {
            pose: Pose::new(Vector3::zeros(), nalgebra::UnitQuaternion::identity()),
            jacobian: SMatrix::zeros(),
            jdot_v: Vector6::zeros(),
            twist: Vector6::zeros(),
        }
    }
}

impl EndEffectorState {
    /// Fill from `model` at `(q, v)` for frame `frame`.
    pub fn update(
        &mut self,
        model: &Model,
        data: &mut Data,
        q: &[f64],
        v: &[f64],
        frame: FrameId,
    ) -> Result<(), ModelError> {
        let j = model.frame_jacobian(data, q, frame)?;
        if j.ncols() != NV {
            return Err(ModelError::DimensionMismatch { argument: "model nv", expected: NV, got: j.ncols() });
        }
        self.jacobian.copy_from(j);
        self.jdot_v = model.frame_jacobian_time_variation_v(data, q, v, frame)?;
        self.finish(data, v, frame);
        Ok(())
    }

    /// Fill from the terms `model.compute_all_terms(data, q, v)` left in `data` (the same values
    /// as [`Self::update`] at `(q, v)`, without another pass of the kinematics).
    pub fn update_at_terms(
        &mut self,
        model: &Model,
        data: &mut Data,
        v: &[f64],
        frame: FrameId,
    ) -> Result<(), ModelError> {
        let j = model.frame_jacobian_at_terms(data, frame)?;
        if j.ncols() != NV {
            return Err(ModelError::DimensionMismatch { argument: "model nv", expected: NV, got: j.ncols() });
        }
        self.jacobian.copy_from(j);
        self.jdot_v = model.frame_jacobian_time_variation_v_at_terms(data, frame)?;
        self.finish(data, v, frame);
        Ok(())
    }

    /// Pose and twist from the Jacobian and the frame placement in `data`.
    fn finish(&mut self, data: &Data, v: &[f64], frame: FrameId) {
        let placement = data.frame_placement(frame).copied().unwrap_or_default();
        self.pose = Pose::from_rotation(&placement.rot, placement.trans);
        let mut twist = Vector6::zeros();
        for (c, &vc) in v.iter().enumerate().take(NV) {
            twist += self.jacobian.column(c) * vc;
        }
        self.twist = twist;
    }
}

/// Which law of 5.3 the controller runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskLaw {
    /// Pose tracking (eq. 5.19).
    Motion,
    /// Wrench tracking (eq. 5.25).
    Force,
    /// Mass-spring-damper between pose error and wrench error (eq. 5.30).
    Compliance,
}

/// Configuration of [`TaskSpaceImpedance`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskSpaceConfig {
    pub arm: Arm,
    pub law: TaskLaw,
    /// `K_d = diag(k_tran, k_rot)` (N/m, N m/rad; Tables 5.1, 5.2).
    pub stiffness: Vector6<f64>,
    /// `B_d`; `None`: critical damping `b_i = 2 sqrt(k_i m_i)` (Tables 5.1, 5.2) with `m_i`
    /// the task inertia `Lambda_ii` (motion law) or `M_d` (compliance law), every tick.
    pub damping: Option<Vector6<f64>>,
    /// `M_d` of the compliance law (eq. 5.26, kg and kg m^2).
    pub inertia: Vector6<f64>,
    /// Force law gains `K_fp`, `K_fd` (eq. 5.22) and its velocity damping `B_f`.
    pub force_p: Vector6<f64>,
    pub force_d: Vector6<f64>,
    pub force_damping: Vector6<f64>,
    /// Null-space joint regulation `K_qp`, `K_qd` and posture `q_d` (eq. 5.33).
    pub null_kp: Vec7,
    pub null_kd: Vec7,
    pub null_posture: Vec7,
    /// Subtract the estimated external wrench in the motion law (eq. 5.19's `- F_ext`); off for
    /// free-space motion as in 5.4.2.1.
    pub wrench_feedback: bool,
    /// Smallest singular value of the arm's Jacobian below which the pose is reported singular.
    pub singular_value_floor: f64,
    /// Joint effort limits (N m).
    pub effort: Vec7,
    /// Reach of the arm from its shoulder (m): farther targets are refused.
    pub reach: f64,
    /// Pose spline timing: peak speed (m/s), peak rotation rate (rad/s), shortest move (s).
    pub peak_speed: f64,
    pub peak_rate: f64,
    pub min_duration: f64,
    /// Controller period (s), for the force-error derivative.
    pub dt: f64,
}

impl TaskSpaceConfig {
    /// Motion-law configuration with the Table 5.1 gains (5.4.2.1).
    pub fn table_5_1(arm: Arm, effort: Vec7, reach: f64) -> TaskSpaceConfig {
        TaskSpaceConfig {
            arm,
            law: TaskLaw::Motion,
            stiffness: Vector6::new(500.0, 500.0, 800.0, 50.0, 50.0, 50.0),
            damping: None,
            inertia: Vector6::from_element(1.0),
            force_p: Vector6::zeros(),
            force_d: Vector6::zeros(),
            force_damping: Vector6::zeros(),
            // Table 5.1 lists six null-space gains for seven joints (SPEC.md §5): all seven.
            null_kp: Vec7::from_element(1.0),
            null_kd: Vec7::from_element(0.01),
            null_posture: Vec7::zeros(),
            wrench_feedback: false,
            // The straight arm's smallest singular value is 0.037 (the 45 mm elbow offset keeps
            // the rank): it counts as singular.
            singular_value_floor: 0.05,
            effort,
            reach,
            peak_speed: 0.25,
            peak_rate: 0.8,
            min_duration: 0.5,
            dt: 0.004,
        }
    }

    /// The Table 5.2 gains (5.4.2.2).
    pub fn table_5_2(arm: Arm, effort: Vec7, reach: f64) -> TaskSpaceConfig {
        TaskSpaceConfig {
            stiffness: Vector6::new(800.0, 800.0, 600.0, 70.0, 70.0, 50.0),
            null_kp: Vec7::from_element(5.0),
            null_kd: Vec7::from_element(0.01),
            ..TaskSpaceConfig::table_5_1(arm, effort, reach)
        }
    }

    fn validate(&self) -> Result<(), ArmsError> {
        for (field, v) in [
            ("stiffness", &self.stiffness),
            ("inertia", &self.inertia),
            ("force_p", &self.force_p),
            ("force_d", &self.force_d),
            ("force_damping", &self.force_damping),
        ] {
            check_vector(field, v, true)?;
        }
        if let Some(b) = &self.damping {
            check_vector("damping", b, true)?;
        }
        for (index, &m) in self.inertia.iter().enumerate() {
            if m <= 0.0 {
                return Err(ArmsError::OutOfRange { field: "inertia", index, value: m, reason: "must be positive" });
            }
        }
        check_vector("null_kp", &self.null_kp, true)?;
        check_vector("null_kd", &self.null_kd, true)?;
        check_vector("null_posture", &self.null_posture, false)?;
        check_vector("effort", &self.effort, true)?;
        positive("singular_value_floor", self.singular_value_floor)?;
        positive("reach", self.reach)?;
        positive("peak_speed", self.peak_speed)?;
        positive("peak_rate", self.peak_rate)?;
        positive("min_duration", self.min_duration)?;
        positive("dt", self.dt)?;
        Ok(())
    }

    /// `B_d`, given or critical for the masses `m`.
    pub fn damping_or_critical(&self, m: &Vector6<f64>) -> Vector6<f64> {
        self.damping.unwrap_or_else(|| self.stiffness.zip_map(m, |k, m| 2.0 * (k * m.max(0.0)).sqrt()))
    }
}

/// Input of one arm tick.
#[derive(Clone, Copy, Debug)]
pub struct TaskSpaceInput<'a> {
    pub t: f64,
    /// Whole-model mass matrix `M(q)` and `h(q, q̇)` (eq. 5.4).
    pub mass: &'a SMatrix<f64, NV, NV>,
    pub nonlinear: &'a SVector<f64, NV>,
    /// Whole-model velocity `q̇` (measured base motion and both arms).
    pub v: &'a SVector<f64, NV>,
    /// This arm's joint angles.
    pub q_arm: Vec7,
    pub end_effector: &'a EndEffectorState,
    /// Estimated wrench the environment applies at the end effector (world-aligned).
    pub wrench: Vector6<f64>,
}

/// What happened in a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TaskStatus {
    Ok,
    /// The arm's Jacobian is (nearly) singular: torques saturated to the effort limits.
    Singular,
    /// A non-finite input or failed factorisation: the last safe command is held.
    Held,
}

/// Output of one arm tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskSpaceOutput {
    /// Arm joint torques (N m).
    pub torque: Vec7,
    /// Pose error `[p_d - p; e_theta]`.
    pub error: Vector6<f64>,
    pub reference: PoseSample,
    /// Task acceleration `ẍ*` of the law (input of ball method 2).
    pub task_acceleration: Vector6<f64>,
    pub status: TaskStatus,
}

/// The floating-base task-space impedance controller of one arm.
#[derive(Clone, Copy, Debug)]
pub struct TaskSpaceImpedance {
    config: TaskSpaceConfig,
    first: usize,
    spline: PoseSpline,
    force_target: Vector6<f64>,
    last_force_error: Option<Vector6<f64>>,
    last: TaskSpaceOutput,
    started: bool,
}

impl TaskSpaceImpedance {
    pub fn new(config: TaskSpaceConfig) -> Result<TaskSpaceImpedance, ArmsError> {
        config.validate()?;
        let hold = Pose::new(Vector3::zeros(), nalgebra::UnitQuaternion::identity());
        Ok(TaskSpaceImpedance {
            first: first_coordinate(config.arm),
            config,
            spline: PoseSpline::hold(0.0, hold),
            force_target: Vector6::zeros(),
            last_force_error: None,
            last: TaskSpaceOutput {
                torque: Vec7::zeros(),
                error: Vector6::zeros(),
                reference: at_rest(hold),
                task_acceleration: Vector6::zeros(),
                status: TaskStatus::Held,
            },
            started: false,
        })
    }

    pub fn config(&self) -> &TaskSpaceConfig {
        &self.config
    }

    /// Hold the pose `pose` from time `t` (call once with the measured pose before the first
    /// step, so that the reference starts where the hand is).
    pub fn start(&mut self, t: f64, pose: Pose) -> Result<(), ArmsError> {
        if !(pose.is_finite() && t.is_finite()) {
            return Err(ArmsError::NotFinite { field: "start pose", index: 0, value: f64::NAN });
        }
        self.spline = PoseSpline::hold(t, pose);
        self.started = true;
        Ok(())
    }

    /// New pose target at time `t`: a minimum-jerk spline from the current reference, timed by
    /// the configured peak speed and rate. `shoulder` is the shoulder's world position now.
    pub fn set_target(&mut self, t: f64, target: Pose, shoulder: Vector3<f64>) -> Result<(), ArmsError> {
        let from = self.spline.sample(t);
        let duration = pose_move_duration(
            &from.pose,
            &target,
            self.config.peak_speed,
            self.config.peak_rate,
            self.config.min_duration,
        );
        self.set_target_in(t, target, shoulder, duration)
    }

    /// New pose target reached in `duration` seconds.
    pub fn set_target_in(
        &mut self,
        t: f64,
        target: Pose,
        shoulder: Vector3<f64>,
        duration: f64,
    ) -> Result<(), ArmsError> {
        if !(target.is_finite() && t.is_finite() && shoulder.iter().all(|x| x.is_finite())) {
            return Err(ArmsError::NotFinite { field: "target", index: 0, value: f64::NAN });
        }
        let norm = target.orientation.coords.norm();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(ArmsError::NonUnitQuaternion { norm });
        }
        let distance = (target.position - shoulder).norm();
        if distance > self.config.reach {
            return Err(ArmsError::TargetOutOfReach { distance, reach: self.config.reach });
        }
        positive("duration", duration)?;
        let from = self.spline.sample(t);
        // Refused rather than time-scaled: the caller asked for this duration.
        let (d, angle) =
            ((target.position - from.pose.position).norm(), from.pose.orientation.angle_to(&target.orientation));
        let peaks = [
            ("speed", MIN_JERK_PEAK_SPEED * d / duration, MAX_HAND_SPEED, "m/s"),
            ("acceleration", MIN_JERK_PEAK_ACCELERATION * d / (duration * duration), MAX_HAND_ACCELERATION, "m/s^2"),
            ("rate", MIN_JERK_PEAK_SPEED * angle / duration, MAX_HAND_RATE, "rad/s"),
            (
                "angular acceleration",
                MIN_JERK_PEAK_ACCELERATION * angle / (duration * duration),
                MAX_HAND_ANGULAR_ACCELERATION,
                "rad/s^2",
            ),
        ];
        if let Some(&(quantity, peak, limit, unit)) = peaks.iter().find(|(_, peak, limit, _)| peak > limit) {
            return Err(ArmsError::MoveTooFast { quantity, peak, limit, unit });
        }
        self.spline = PoseSpline::plan(t, &from, target, duration)?;
        self.started = true;
        Ok(())
    }

    /// Desired wrench `F_d` of the environment on the end effector (eq. 5.20); only under the
    /// force and compliance laws.
    pub fn set_force_target(&mut self, wrench: Vector6<f64>) -> Result<(), ArmsError> {
        if self.config.law == TaskLaw::Motion {
            return Err(ArmsError::ForceTargetInMotionMode);
        }
        check_vector("force target", &wrench, false)?;
        self.force_target = wrench;
        Ok(())
    }

    /// The current pose target.
    pub fn target(&self) -> &Pose {
        self.spline.goal()
    }
    /// The reference at `t`.
    pub fn reference(&self, t: f64) -> PoseSample {
        self.spline.sample(t)
    }
    pub fn last(&self) -> &TaskSpaceOutput {
        &self.last
    }

    fn held(&mut self) -> TaskSpaceOutput {
        self.last.status = TaskStatus::Held;
        self.last
    }

    /// One arm tick.
    pub fn step(&mut self, input: &TaskSpaceInput) -> TaskSpaceOutput {
        self.step_factored(input, MassFactor::new(input.mass).as_ref())
    }

    /// One arm tick with the factor of `input.mass` computed once for both arms (`None`: not
    /// positive definite, the last safe command is held).
    pub fn step_factored(&mut self, input: &TaskSpaceInput, factor: Option<&MassFactor>) -> TaskSpaceOutput {
        let ee = input.end_effector;
        let all_finite = |s: &[f64]| s.iter().all(|x| x.is_finite());
        let finite = input.t.is_finite()
            && [
                input.mass.as_slice(),
                input.nonlinear.as_slice(),
                input.v.as_slice(),
                input.q_arm.as_slice(),
                input.wrench.as_slice(),
            ]
            .into_iter()
            .all(all_finite)
            && [ee.jacobian.as_slice(), ee.jdot_v.as_slice(), ee.twist.as_slice()].into_iter().all(all_finite)
            && ee.pose.is_finite();
        if !(finite && self.started) {
            return self.held();
        }
        let c = &self.config;
        let reference = self.spline.sample(input.t);
        let e = pose_error(&ee.pose, &reference.pose);
        let ed = reference.twist - ee.twist;
        let Some(factor) = factor else {
            return self.held();
        };
        let j = &ee.jacobian;
        let j_minv = factor.right_solve(j);
        let lambda_inv = j * j_minv.transpose();
        let ja = j.fixed_columns::<ARM_DOF>(self.first);
        let floor2 = c.singular_value_floor * c.singular_value_floor;
        // The smallest singular value is above the floor iff J_a J_a^T - floor^2 I is positive
        // definite.
        let singular = (ja * ja.transpose() - SMatrix::<f64, 6, 6>::identity() * floor2).cholesky().is_none();
        let Some(lambda_chol) = lambda_inv.cholesky() else {
            return self.held();
        };
        let lambda = lambda_chol.inverse();
        let e_f = input.wrench - self.force_target;
        let xdd = match c.law {
            // eq. 5.16 with the reference's feed-forward acceleration, K̄_d = Lambda^-1 K_d.
            TaskLaw::Motion => {
                let b = c.damping_or_critical(&lambda.diagonal());
                reference.acceleration + lambda_inv * (c.stiffness.component_mul(&e) + b.component_mul(&ed))
            }
            // eq. 5.22 plus velocity damping.
            TaskLaw::Force => {
                let de_f = self.last_force_error.map_or(Vector6::zeros(), |prev| (e_f - prev) / c.dt);
                c.force_p.component_mul(&e_f) + c.force_d.component_mul(&de_f)
                    - c.force_damping.component_mul(&ee.twist)
            }
            // eq. 5.27: M_d (ë) + B_d ė + K_d e = e_f, restoring with e = x_d - x.
            TaskLaw::Compliance => {
                let b = c.damping_or_critical(&c.inertia);
                reference.acceleration
                    + (c.stiffness.component_mul(&e) + b.component_mul(&ed) + e_f).component_div(&c.inertia)
            }
        };
        self.last_force_error = Some(e_f);
        // eq. 5.9: mu = Lambda (J M^-1 h - J̇ q̇).
        let mu = lambda * (j_minv * input.nonlinear - ee.jdot_v);
        let f_ext = if c.law == TaskLaw::Motion && !c.wrench_feedback { Vector6::zeros() } else { input.wrench };
        let force = lambda * xdd + mu - f_ext;
        // eq. 5.33 (restoring) plus h, on this arm's joints.
        let mut tau_null = *input.nonlinear;
        let qd_arm = input.v.fixed_rows::<ARM_DOF>(self.first);
        let regulation = c.null_kp.component_mul(&(c.null_posture - input.q_arm)) - c.null_kd.component_mul(&qd_arm);
        let mut rows = tau_null.fixed_rows_mut::<ARM_DOF>(self.first);
        rows += regulation;
        // eqs. 5.31-5.32: tau = J^T F + (I - J^T J^T#) tau_null, J^T# = Lambda J M^-1.
        let jt_sharp_tau = lambda * (j_minv * tau_null);
        let tau = j.transpose() * (force - jt_sharp_tau) + tau_null;
        let mut torque = tau.fixed_rows::<ARM_DOF>(self.first).into_owned();
        if !torque.iter().all(|x| x.is_finite()) {
            return self.held();
        }
        for (t, limit) in torque.iter_mut().zip(c.effort.iter()) {
            *t = t.clamp(-limit, *limit);
        }
        self.last = TaskSpaceOutput {
            torque,
            error: e,
            reference,
            task_acceleration: xdd,
            status: if singular { TaskStatus::Singular } else { TaskStatus::Ok },
        };
        self.last
    }
}

/// Ball position command of method 2 (5.3.6.2, eq. 5.36): each arm's task acceleration `ẍ*`
/// is integrated to `ẋ*`, mapped to a ball velocity `Ṗ_S = J_Ps^T ẋ*` (`J_Ps` the Jacobian
/// columns of the ball coordinates), weighted by `alpha_P` per arm and integrated (Euler) to
/// the ball position command. The ball speed saturates at `max_speed` (documented saturation:
/// a target out of reach cannot run the ball away).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallIntegration {
    alpha: [f64; 2],
    dt: f64,
    max_speed: f64,
    task_velocity: [Vector6<f64>; 2],
    position: Vector2<f64>,
    velocity: Vector2<f64>,
}

impl BallIntegration {
    /// `alpha` per arm (left, right) in [0, 1].
    pub fn new(alpha: [f64; 2], dt: f64, max_speed: f64, start: [f64; 2]) -> Result<BallIntegration, ArmsError> {
        for (index, &a) in alpha.iter().enumerate() {
            if !(0.0..=1.0).contains(&a) {
                return Err(ArmsError::OutOfRange { field: "alpha_P", index, value: a, reason: "must be in [0, 1]" });
            }
        }
        positive("dt", dt)?;
        positive("max_speed", max_speed)?;
        Ok(BallIntegration {
            alpha,
            dt,
            max_speed,
            task_velocity: [Vector6::zeros(); 2],
            position: Vector2::from(start),
            velocity: Vector2::zeros(),
        })
    }

    /// One tick with each arm's `ẍ*` and end-effector Jacobian; returns (position, velocity).
    pub fn step(
        &mut self,
        task_acceleration: [Vector6<f64>; 2],
        jacobians: [&SMatrix<f64, 6, NV>; 2],
    ) -> ([f64; 2], [f64; 2]) {
        let mut v = Vector2::zeros();
        for k in 0..2 {
            let xdd = task_acceleration[k];
            if xdd.iter().all(|x| x.is_finite()) {
                self.task_velocity[k] += xdd * self.dt;
            }
            let jps = jacobians[k].fixed_columns::<2>(0);
            v += (jps.transpose() * self.task_velocity[k]) * self.alpha[k];
        }
        let speed = v.norm();
        if speed > self.max_speed {
            v *= self.max_speed / speed;
        }
        if v.iter().all(|x| x.is_finite()) {
            self.velocity = v;
            self.position += v * self.dt;
        }
        ([self.position.x, self.position.y], [self.velocity.x, self.velocity.y])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ball_method_2_integrates_the_task_acceleration_through_j_ps_weighted_by_alpha() {
        // J_Ps of a hand: the ball columns move the hand 1:1 in x and y.
        let mut j = SMatrix::<f64, 6, NV>::zeros();
        j[(0, 0)] = 1.0;
        j[(1, 1)] = 1.0;
        let mut b = BallIntegration::new([0.0, 0.5], 0.01, 10.0, [1.0, 2.0]).unwrap();
        let xdd = Vector6::new(0.2, -0.4, 1.0, 0.0, 0.0, 0.0);
        let (mut p, mut v) = ([0.0; 2], [0.0; 2]);
        for _ in 0..100 {
            (p, v) = b.step([xdd * 10.0, xdd], [&j, &j]);
        }
        // After 1 s: x-dot* = xdd * 1 s; only the right arm counts, at alpha 0.5 (eq. 5.36).
        assert!((v[0] - 0.1).abs() < 1e-12 && (v[1] + 0.2).abs() < 1e-12, "{v:?}");
        // Euler sum of the ramp: 0.5 * 0.2 * dt^2 * (1 + ... + 100).
        assert!((p[0] - (1.0 + 0.5 * 0.2 * 1e-4 * 5050.0)).abs() < 1e-12, "{p:?}");
        assert!(BallIntegration::new([1.2, 0.0], 0.01, 1.0, [0.0; 2]).is_err());
    }

    #[test]
    fn ball_method_2_saturates_the_ball_speed() {
        let mut j = SMatrix::<f64, 6, NV>::zeros();
        j[(0, 0)] = 1.0;
        let mut b = BallIntegration::new([1.0, 1.0], 0.01, 0.3, [0.0; 2]).unwrap();
        let mut v = [0.0; 2];
        for _ in 0..1000 {
            (_, v) = b.step([Vector6::new(5.0, 0.0, 0.0, 0.0, 0.0, 0.0); 2], [&j, &j]);
        }
        assert!((v[0] - 0.3).abs() < 1e-12);
    }
}
