//! The manipulation experiments of 4.6.1 and ch. 5 as scenarios: the wrench estimate on legs,
//! task-space trajectory and posture control while balancing, and the applications of 5.5.
//! Each installs [`TaskSpaceArms`] in the balancing stack, scripts hand targets and
//! disturbances, and reports the hand metrics measured on the simulator's true state (as the
//! thesis measured them with an external camera, 5.4.1).

use ballbot_arms::admittance::{Admittance, AdmittanceConfig};
use ballbot_arms::{first_coordinate, Arm, ObjectFrame, Pose, PoseSample, PoseSpline, TaskSpaceConfig};
use ballbot_model::ballbot::MAX_NV;
use ballbot_model::{Data, FrameId, Model};
use ballbot_sim::{Attachment, BoxContact, FreeObject, Payload, Sim, Variant};
use nalgebra::{UnitQuaternion, Vector3, Vector6};

use super::catalog::{sim_config, stack_config};
use super::metrics::{Metric, Metrics};
use super::params::{Params, Spec};
use super::record::Recorder;
use super::runner::{ScenarioError, Script, Setup};
use super::stack::{BallbotStack, PayloadSensing, StackError};
use super::taskspace::{effort, reach, shoulder_frame, ArmMode, TaskSpaceArms, TaskSpaceArmsConfig, WrenchSource};

const DT: f64 = 0.002;

fn plan_err(e: ballbot_arms::ArmsError) -> ScenarioError {
    ScenarioError::Stack(StackError::Plan { reason: e.to_string() })
}

/// Joint pose of both arms (left, right) with the elbows bent and the hands in front.
fn hands_forward(shoulder_flexion: f64, elbow: f64, abduction: f64) -> Vec<f64> {
    let mut q = vec![0.0; MAX_NV];
    for (arm, sign) in [(Arm::Left, 1.0), (Arm::Right, -1.0)] {
        let a = first_coordinate(arm);
        q[a] = shoulder_flexion;
        q[a + 1] = abduction * sign;
        q[a + 3] = elbow;
    }
    q
}

/// The hand's true pose in the simulator.
struct Truth {
    model: Model,
    data: Data,
    frames: [FrameId; 2],
    shoulders: [FrameId; 2],
}

impl Truth {
    fn new(sim: &Sim) -> Result<Truth, ScenarioError> {
        let model = sim.plant().model().clone();
        let frame = |name: &str| model.frame(name).map_err(|e| ScenarioError::from(StackError::from(e)));
        let frames = [frame("ee_left")?, frame("ee_right")?];
        let shoulders = [frame(shoulder_frame(Arm::Left))?, frame(shoulder_frame(Arm::Right))?];
        Ok(Truth { data: Data::new(&model), model, frames, shoulders })
    }

    /// The shoulders' true positions at the configuration of the last `poses` call.
    fn shoulder_positions(&self) -> [Vector3<f64>; 2] {
        self.shoulders.map(|f| self.data.frame_placement(f).map_or(Vector3::repeat(f64::NAN), |p| p.trans))
    }

    fn poses(&mut self, sim: &Sim) -> [Pose; 2] {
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
    fn velocities(&mut self, sim: &Sim) -> [Vector3<f64>; 2] {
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
struct HandErrors {
    pos_max: f64,
    rot_max: f64,
    /// Largest rotation error about the world x and y axes (the thesis's "x and y axis").
    rot_xy_max: f64,
    pos_final: f64,
    rot_final: f64,
}

impl HandErrors {
    fn add(&mut self, actual: &Pose, reference: &Pose) {
        let p = (actual.position - reference.position).norm();
        let r = actual.orientation.angle_to(&reference.orientation);
        let axis = (reference.orientation * actual.orientation.inverse()).scaled_axis();
        self.pos_max = self.pos_max.max(p);
        self.rot_max = self.rot_max.max(r);
        self.rot_xy_max = self.rot_xy_max.max(axis.x.abs().max(axis.y.abs()));
        self.pos_final = p;
        self.rot_final = r;
    }

    fn report(&self, m: &mut Metrics) {
        m.insert("ee_pos_error_max_m".into(), Metric::Number(self.pos_max));
        m.insert("ee_rot_error_max_rad".into(), Metric::Number(self.rot_max));
        m.insert("ee_pos_error_final_m".into(), Metric::Number(self.pos_final));
        m.insert("ee_rot_error_final_rad".into(), Metric::Number(self.rot_final));
    }
}

/// The task-space configuration of Table 5.1 or 5.2 for `arm`, holding the posture of `q`.
fn task_config(model: &Model, arm: Arm, table: u32, q: &[f64]) -> Result<TaskSpaceConfig, ScenarioError> {
    let r = reach(model, arm).map_err(StackError::from)?;
    let mut c = if table == 1 {
        TaskSpaceConfig::table_5_1(arm, effort(model, arm), r)
    } else {
        TaskSpaceConfig::table_5_2(arm, effort(model, arm), r)
    };
    c.dt = 2.0 * DT;
    let a = first_coordinate(arm);
    c.null_posture = nalgebra::SVector::<f64, 7>::from_fn(|i, _| q.get(a + i).copied().unwrap_or(0.0));
    Ok(c)
}

/// Build the 7-DOF robot at joint pose `q` (legs deployed if asked) with the stack and the
/// task-space arms.
fn robot(
    p: &Params,
    q: &[f64],
    legs: bool,
    configs: [Option<TaskSpaceConfig>; 2],
    payload: PayloadSensing,
    source: WrenchSource,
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
    let mut c = TaskSpaceArmsConfig::new(DT);
    c.controllers = configs;
    c.wrench_source = source;
    c.torque_feedback = torque_feedback;
    c.torque_integral = torque_integral;
    // The controller's model of the robot, without the payloads it does not know about.
    let model = Model::from_urdf_str(variant.urdf()).map_err(StackError::from)?;
    stack.set_task_space(TaskSpaceArms::new(model, c)?);
    Ok((sim, stack))
}

fn ts(stack: &mut BallbotStack) -> Result<&mut TaskSpaceArms, ScenarioError> {
    stack
        .task_space_mut()
        .ok_or_else(|| ScenarioError::Stack(StackError::Plan { reason: "no task-space arms installed".into() }))
}

/// Switch both arms (those with controllers) to task mode at `from`, holding the hands.
fn hold_hands_from(stack: &mut BallbotStack, t: f64, from: f64) -> Result<(), ScenarioError> {
    let arms = ts(stack)?;
    for arm in Arm::BOTH {
        if t >= from && arms.mode(arm) == ArmMode::Joint && arms.target(arm).is_some() {
            arms.set_mode(arm, ArmMode::Task, t).map_err(plan_err)?;
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// wrench-estimate (4.6.1.1)

pub(super) fn wrench_estimate_specs() -> Vec<Spec> {
    vec![
        Spec::real("mass_step_kg", 1.0, 0.1, 2.0, "kg", "the six masses are 1..6 times this"),
        Spec::real("hold_s", 4.0, 1.0, 60.0, "s", "time each mass is held"),
        Spec::real("gap_s", 1.5, 0.5, 60.0, "s", "empty hand between masses"),
        torque_feedback_spec(0.0),
        torque_integral_spec(),
        Spec::real("null_kp", 20.0, 0.0, 500.0, "N m/rad", "posture stiffness of the holding arms (eq. 5.33)"),
        Spec::real("null_kd", 2.0, 0.0, 50.0, "N m s/rad", "posture damping of the holding arms (eq. 5.33)"),
        Spec::flag(
            "floating_observer",
            true,
            "wrench from the floating-base observer (false: the per-arm fixed-base observer of 4.4.3)",
        ),
        Spec::real("duration_s", 36.0, 1.0, 600.0, "s", "simulated time"),
    ]
}

struct WrenchEstimate {
    /// (start, end, mass) of each hold.
    holds: Vec<(f64, f64, f64)>,
    next: usize,
    holding: bool,
    /// Sum and count of the right hand's mass estimate (eq. 4.21 on its wrench, 4.13) over
    /// the settled end of each hold.
    weighed: Vec<(f64, f64)>,
}

/// The window at the end of each hold over which the mass is read (s): the arm has settled.
const WEIGH_WINDOW_S: f64 = 1.5;

pub(super) fn wrench_estimate(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let q = hands_forward(0.3, 1.4, 0.1);
    let source = if p.flag("floating_observer") { WrenchSource::FloatingBase } else { WrenchSource::FixedBase };
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    // Both hands held in task space (Table 5.2 gains, with a damped posture: the thesis's
    // K_qa,d = 0.01 leaves the null space undamped, and a moving arm is weighed worse): the
    // joint PD of the balancing stack, sized on the straight arm's inertia, is too stiff for
    // the bent arm's lighter shoulder.
    let mut configs = [Some(task_config(&model, Arm::Left, 2, &q)?), Some(task_config(&model, Arm::Right, 2, &q)?)];
    for c in configs.iter_mut().flatten() {
        c.null_kp = nalgebra::SVector::from_element(p.real("null_kp"));
        c.null_kd = nalgebra::SVector::from_element(p.real("null_kd"));
    }
    let (sim, stack) = robot(p, &q, true, configs, PayloadSensing::HandWrench, source)?;
    let (hold, gap, step) = (p.real("hold_s"), p.real("gap_s"), p.real("mass_step_kg"));
    let mut holds = Vec::new();
    let mut t = 2.0;
    for k in 1..=6 {
        holds.push((t, t + hold, k as f64 * step));
        t += hold + gap;
    }
    let duration = p.real("duration_s").max(t);
    Ok((
        Setup { sim, stack, duration, steady_from: duration },
        Box::new(WrenchEstimate { weighed: vec![(0.0, 0.0); holds.len()], holds, next: 0, holding: false }),
    ))
}

impl Script for WrenchEstimate {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        hold_hands_from(stack, t, 0.05)?;
        if let (Some(&(_, end, _)), Some(w)) = (self.holds.get(self.next), self.weighed.get_mut(self.next)) {
            if self.holding && t >= end - WEIGH_WINDOW_S {
                // The hand that holds the mass weighs it (4.6.1.1: the right arm's estimate).
                w.0 += ts(stack)?.hand_payload(Arm::Right);
                w.1 += 1.0;
            }
        }
        if let Some(&(start, end, mass)) = self.holds.get(self.next) {
            if !self.holding && t >= start {
                sim.add_payload(Attachment::RightHand, Payload::point(mass))?;
                self.holding = true;
            }
            if self.holding && t >= end {
                sim.remove_payload(Attachment::RightHand)?;
                self.holding = false;
                self.next += 1;
            }
        }
        Ok(())
    }

    fn finish(&self, _rec: &Recorder, m: &mut Metrics) {
        let mut errors = Vec::new();
        for (k, (&(_, _, mass), &(sum, n))) in self.holds.iter().zip(self.weighed.iter()).enumerate() {
            let est = if n > 0.0 { sum / n } else { f64::NAN };
            m.insert(format!("mass_{}_estimate_kg", k + 1), Metric::Number(est));
            m.insert(format!("mass_{}_true_kg", k + 1), Metric::Number(mass));
            errors.push(100.0 * (est - mass).abs() / mass);
        }
        let max = errors.iter().copied().fold(0.0, f64::max);
        let mean = errors.iter().sum::<f64>() / errors.len().max(1) as f64;
        m.insert(
            "force_error_max_pct".into(),
            Metric::Number(if errors.iter().all(|e| e.is_finite()) { max } else { f64::NAN }),
        );
        m.insert("force_error_mean_pct".into(), Metric::Number(mean));
    }
}

// ---------------------------------------------------------------------------------------
// ee-min-jerk (5.4.2.1)

pub(super) fn ee_min_jerk_specs() -> Vec<Spec> {
    vec![
        Spec::real("distance_m", 0.27, 0.0, 0.4, "m", "length of the hand's translation"),
        Spec::real("turn_deg", 90.0, 0.0, 120.0, "deg", "turn of the hand about the world y axis"),
        Spec::real("move_s", 5.5, 0.5, 30.0, "s", "duration of the minimum-jerk move (thesis: < 6 s)"),
        Spec::real("move_start_s", 2.0, 0.5, 60.0, "s", "start of the move"),
        torque_feedback_spec(0.5),
        torque_integral_spec(),
        Spec::real("duration_s", 12.0, 1.0, 600.0, "s", "simulated time"),
    ]
}

struct EeMinJerk {
    start: f64,
    move_s: f64,
    distance: f64,
    turn: f64,
    planned: bool,
    truth: Truth,
    errors: HandErrors,
    final_errors: HandErrors,
    goal: Option<Pose>,
}

pub(super) fn ee_min_jerk(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    // Forearm forward, the right wrist flexed 0.75 rad: the 90 deg turn about y takes the
    // wrist (limits +-90 deg) through the middle of its range.
    let mut q = hands_forward(0.2, 1.4, 0.15);
    q[first_coordinate(Arm::Right) + 5] = 0.75;
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    let right = task_config(&model, Arm::Right, 1, &q)?;
    let (sim, stack) = robot(p, &q, false, [None, Some(right)], PayloadSensing::None, WrenchSource::FloatingBase)?;
    let truth = Truth::new(&sim)?;
    let duration = p.real("duration_s");
    let script = EeMinJerk {
        start: p.real("move_start_s"),
        move_s: p.real("move_s"),
        distance: p.real("distance_m"),
        turn: p.real("turn_deg").to_radians(),
        planned: false,
        truth,
        errors: HandErrors::default(),
        final_errors: HandErrors::default(),
        goal: None,
    };
    Ok((Setup { sim, stack, duration, steady_from: duration }, Box::new(script)))
}

impl Script for EeMinJerk {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        let arms = ts(stack)?;
        if t >= 0.2 && arms.mode(Arm::Right) == ArmMode::Joint {
            arms.set_mode(Arm::Right, ArmMode::Task, t).map_err(plan_err)?;
        }
        if !self.planned && t >= self.start {
            // The move starts at the hand's measured pose P_0 (5.4.2.1): the arm, at rest since
            // the start transient, holds again where stiction left it (up to 2 cm from the
            // hold of t = 0.2 s).
            arms.set_mode(Arm::Right, ArmMode::Task, t).map_err(plan_err)?;
            let from = arms.reference(Arm::Right, t).map_or(arms.hand_pose(Arm::Right), |r| r.pose);
            // Up and in by `distance`; the palm turned about the world y axis.
            let d = Vector3::new(-0.3, 0.2, 0.9).normalize() * self.distance;
            let goal = Pose::new(
                from.position + d,
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.turn) * from.orientation,
            );
            arms.set_target(Arm::Right, t, goal, Some(self.move_s)).map_err(plan_err)?;
            self.goal = Some(goal);
            self.planned = true;
        }
        if self.planned {
            let reference = arms.reference(Arm::Right, t).map(|r| r.pose);
            let actual = self.truth.poses(sim)[1];
            if let Some(r) = reference {
                self.errors.add(&actual, &r);
            }
            if let Some(g) = self.goal {
                self.final_errors.add(&actual, &g);
            }
        }
        Ok(())
    }

    fn hand_errors(&self) -> Option<[f64; 2]> {
        Some([0.0, self.errors.pos_final])
    }

    fn finish(&self, _rec: &Recorder, m: &mut Metrics) {
        let mut e = self.errors;
        e.pos_final = self.final_errors.pos_final;
        e.rot_final = self.final_errors.rot_final;
        e.report(m);
    }
}

// ---------------------------------------------------------------------------------------
// posture-under-push (5.4.2.2), wine-glass (5.5.1), cup-circle (5.5.2)

/// A push on the body `height` above the ball centre: `[force; moment]` at the body origin.
fn body_push(force: Vector3<f64>, height: f64) -> [f64; 6] {
    let m = Vector3::new(0.0, 0.0, height).cross(&force);
    [force.x, force.y, force.z, m.x, m.y, m.z]
}

/// What a free object on the palm reports: whether it stayed, and how close it came.
fn report_object(o: &FreeObject, m: &mut Metrics, prefix: &str) {
    m.insert(format!("{prefix}_force_ratio_max"), Metric::Number(o.force_ratio_max()));
    m.insert(format!("{prefix}_force_ratio_limit"), Metric::Number(o.force_ratio_limit()));
    m.insert(format!("{prefix}_tilt_max_deg"), Metric::Number(o.tilt_max().to_degrees()));
    m.insert(format!("{prefix}_stayed"), Metric::Flag(o.stayed()));
}

#[derive(Clone, Copy, PartialEq)]
enum HoldShape {
    PostureUnderPush,
    WineGlass,
    CupCircle,
}

/// Both hands in task space holding world poses while the body is pushed and yawed, or the
/// right hand on a circle.
struct HoldScript {
    shape: HoldShape,
    truth: Truth,
    /// (time, force, duration) pushes on the body.
    pushes: Vec<(f64, Vector3<f64>, f64)>,
    next_push: usize,
    push_height: f64,
    /// (start, end, from, to) yaw reference moves.
    yaws: Vec<(f64, f64, f64, f64)>,
    /// Time from which the yaw phase counts.
    yaw_from: f64,
    measure_from: f64,
    targets: Option<[Pose; 2]>,
    translation: [HandErrors; 2],
    yawing: [HandErrors; 2],
    object: Option<FreeObject>,
    object_spec: (f64, f64, f64),
    circle: Option<(f64, f64, f64)>,
    radius_error_max: f64,
    /// Each arm's reach from its shoulder (m).
    reach: [f64; 2],
    /// Largest distance of a held target from its (moving) shoulder, in reaches.
    reach_ratio_max: f64,
}

/// The four body pushes (+-x, +-y) of posture-under-push and wine-glass (5.4.2.2, 5.5.1).
fn push_specs() -> Vec<Spec> {
    vec![
        Spec::real(
            "push_n",
            40.0,
            0.0,
            1000.0,
            "N",
            "horizontal push on the body (each of four, +-x, +-y; 40 N for 1 s moves the ball 0.2 m)",
        ),
        Spec::real("push_s", 1.0, 0.01, 10.0, "s", "duration of each push"),
        Spec::real("push_height_m", 1.0, 0.0, 1.7, "m", "height of the push above the ball centre"),
    ]
}

/// The held pose of both arms: shoulder flexion (J1) and elbow (J4), defaults given.
fn hold_pose_specs(shoulder_flexion: f64, elbow: f64) -> [Spec; 2] {
    [
        Spec::real(
            "shoulder_flexion_rad",
            shoulder_flexion,
            -1.5,
            1.5,
            "rad",
            "both shoulders' flexion (J1) in the held pose; negative draws the elbows back",
        ),
        Spec::real(
            "elbow_rad",
            elbow,
            0.0,
            2.79,
            "rad",
            "both elbows (J4) in the held pose; larger brings the hands in",
        ),
    ]
}

/// Joint torque feedback `K_t` around the task-space command (eq. 4.1), default `default`.
fn torque_feedback_spec(default: f64) -> Spec {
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
fn torque_integral_spec() -> Spec {
    Spec::real("torque_integral", TaskSpaceArmsConfig::new(DT).torque_integral, 0.0, 200.0, "1/s", "integral gain K_i of the joint torque loop, which takes the joint friction out of the link torque (0: eq. 4.1 alone)")
}

pub(super) fn posture_under_push_specs() -> Vec<Spec> {
    let mut specs = push_specs();
    specs.extend([
        Spec::real("yaw_deg", 30.0, 0.0, 90.0, "deg", "body yaw of the second phase, +- (Fig. 5.8)"),
        torque_feedback_spec(0.5),
        torque_integral_spec(),
        Spec::real("duration_s", 44.0, 1.0, 600.0, "s", "simulated time"),
    ]);
    specs.extend(hold_pose_specs(POSTURE_POSE.0, POSTURE_POSE.1));
    specs
}

pub(super) fn wine_glass_specs() -> Vec<Spec> {
    let mut specs = push_specs();
    specs.extend([
        Spec::real("glass_kg", 0.3, 0.0, 2.0, "kg", "mass of the filled glass"),
        Spec::real("mu", 0.5, 0.05, 2.0, "", "friction coefficient glass-palm"),
        Spec::real("base_radius_m", 0.035, 0.005, 0.2, "m", "radius of the glass's foot"),
        Spec::real("com_height_m", 0.09, 0.01, 0.5, "m", "height of the filled glass's centre of mass above the palm"),
        torque_feedback_spec(0.5),
        torque_integral_spec(),
        Spec::real("duration_s", 24.0, 1.0, 600.0, "s", "simulated time"),
    ]);
    specs.extend(hold_pose_specs(OBJECT_POSE.0, OBJECT_POSE.1));
    specs
}

pub(super) fn cup_circle_specs() -> Vec<Spec> {
    let mut specs = vec![
        Spec::real("radius_m", 0.08, 0.0, 0.2, "m", "radius of the horizontal circle"),
        Spec::real("period_s", 8.0, 1.0, 60.0, "s", "time of one circle"),
        Spec::real("loops", 2.0, 0.5, 10.0, "", "circles"),
        Spec::real("cup_kg", 0.3, 0.0, 2.0, "kg", "mass of the cup of water"),
        Spec::real(
            "spill_deg",
            15.0,
            1.0,
            45.0,
            "deg",
            "tilt of the apparent gravity in the cup at which the water spills",
        ),
        torque_feedback_spec(0.5),
        torque_integral_spec(),
        Spec::real("duration_s", 24.0, 1.0, 600.0, "s", "simulated time"),
    ];
    specs.extend(hold_pose_specs(OBJECT_POSE.0, OBJECT_POSE.1));
    specs
}

/// The held pose (shoulder flexion, elbow; rad) of wine-glass and cup-circle: the hands 0.52 m
/// in front of the shoulders and 0.23 m below, the forearms near level, the palms up. Their
/// figures are the object's; wine-glass's -x push takes the targets 6% beyond the reach, and
/// the glass stays.
const OBJECT_POSE: (f64, f64) = (0.0, 1.8);

/// The held pose of posture-under-push: the elbows drawn back and bent further, the hands
/// 0.43 m in front of the shoulders and 0.19 m below. The -x push carries the shoulders back
/// and leans them; from `OBJECT_POSE` that takes the targets 0.06 m beyond the arm's reach
/// (`ee_target_reach_max` 1.08), from this pose they stay within it (0.96).
const POSTURE_POSE: (f64, f64) = (-0.3, 2.2);

fn hold(p: &Params, shape: HoldShape) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    // Hands in front of the body, elbows bent, so that the arms can reach out as a push moves
    // the body back; the wrists flexed up.
    let mut q = hands_forward(p.real("shoulder_flexion_rad"), p.real("elbow_rad"), 0.15);
    for arm in Arm::BOTH {
        q[first_coordinate(arm) + 2] = 0.0;
        q[first_coordinate(arm) + 5] = -0.3;
    }
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    let configs = [task_config(&model, Arm::Left, 2, &q)?, task_config(&model, Arm::Right, 2, &q)?];
    let (mut sim, stack) = robot(p, &q, false, configs.map(Some), PayloadSensing::None, WrenchSource::FloatingBase)?;
    let truth = Truth::new(&sim)?;
    let duration = p.real("duration_s");
    let mut pushes = Vec::new();
    let mut yaws = Vec::new();
    let mut yaw_from = f64::INFINITY;
    let mut circle = None;
    let mut object_spec = (0.5, 0.035, 0.09);
    match shape {
        HoldShape::PostureUnderPush | HoldShape::WineGlass => {
            let (f, d) = (p.real("push_n"), p.real("push_s"));
            for (k, dir) in [Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y()].iter().enumerate() {
                pushes.push((4.0 + 5.0 * k as f64, dir * f, d));
            }
            if shape == HoldShape::PostureUnderPush {
                let yaw = p.real("yaw_deg").to_radians();
                yaw_from = 24.0;
                yaws = vec![(24.0, 27.0, 0.0, yaw), (30.0, 36.0, yaw, -yaw), (38.0, 41.0, -yaw, 0.0)];
            } else {
                sim.add_payload(Attachment::RightHand, Payload::point(p.real("glass_kg")))?;
                object_spec = (p.real("mu"), p.real("base_radius_m"), p.real("com_height_m"));
            }
        }
        HoldShape::CupCircle => {
            sim.add_payload(Attachment::RightHand, Payload::point(p.real("cup_kg")))?;
            circle = Some((p.real("radius_m"), p.real("period_s"), p.real("loops")));
            // A cup of water: it spills where the apparent gravity tilts by `spill_deg`.
            object_spec = (p.real("spill_deg").to_radians().tan(), 1.0, 1.0);
        }
    }
    let script = HoldScript {
        shape,
        truth,
        pushes,
        next_push: 0,
        push_height: if shape == HoldShape::CupCircle { 0.0 } else { p.real("push_height_m") },
        yaws,
        yaw_from,
        measure_from: 2.0,
        targets: None,
        translation: [HandErrors::default(); 2],
        yawing: [HandErrors::default(); 2],
        object: None,
        object_spec,
        circle,
        radius_error_max: 0.0,
        reach: configs.map(|c| c.reach),
        reach_ratio_max: 0.0,
    };
    Ok((Setup { sim, stack, duration, steady_from: duration }, Box::new(script)))
}

pub(super) fn posture_under_push(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    hold(p, HoldShape::PostureUnderPush)
}
pub(super) fn wine_glass(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    hold(p, HoldShape::WineGlass)
}
pub(super) fn cup_circle(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    hold(p, HoldShape::CupCircle)
}

impl Script for HoldScript {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        hold_hands_from(stack, t, 0.05)?;
        while let Some(&(at, f, d)) = self.pushes.get(self.next_push) {
            if t < at {
                break;
            }
            sim.push("body", body_push(f, self.push_height), d)?;
            self.next_push += 1;
        }
        for &(t0, t1, from, to) in &self.yaws {
            if t >= t0 && t <= t1 + DT {
                let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
                let (f, df) = (s * s * s * (10.0 - 15.0 * s + 6.0 * s * s), 30.0 * s * s * (1.0 - s) * (1.0 - s));
                let r = stack.references_mut();
                r.yaw = from + (to - from) * f;
                r.yaw_rate = (to - from) * df / (t1 - t0);
            }
        }
        let actual = self.truth.poses(sim);
        let velocity = self.truth.velocities(sim);
        if t < self.measure_from {
            return Ok(());
        }
        let arms = ts(stack)?;
        let targets = match self.targets {
            Some(x) => x,
            None => {
                // Hold the hands where the references are now (world frame, 5.4.2.2).
                let x = [
                    arms.reference(Arm::Left, t).map_or(actual[0], |r| r.pose),
                    arms.reference(Arm::Right, t).map_or(actual[1], |r| r.pose),
                ];
                self.targets = Some(x);
                let (mu, r, h) = self.object_spec;
                if self.shape != HoldShape::PostureUnderPush {
                    self.object = Some(FreeObject::new(sim, mu, r, h, &actual[1].orientation)?);
                }
                x
            }
        };
        for ((target, shoulder), reach) in targets.iter().zip(self.truth.shoulder_positions()).zip(self.reach) {
            self.reach_ratio_max = self.reach_ratio_max.max((target.position - shoulder).norm() / reach);
        }
        let mut reference = targets;
        if let Some((radius, period, loops)) = self.circle {
            let start = self.measure_from + 1.0;
            let end = start + period * loops;
            // The hand starts at the circle's +x point; the circle is horizontal about a centre
            // `radius` behind it. Each tick the spline is re-planned 0.3 s ahead on the circle.
            let lead = 0.3;
            let phase = |t: f64| 2.0 * std::f64::consts::PI * ((t - start).clamp(0.0, end - start)) / period;
            let on_circle = |t: f64| {
                targets[1].position + Vector3::new(radius * (phase(t).cos() - 1.0), radius * phase(t).sin(), 0.0)
            };
            if t >= start - lead && t <= end + lead {
                let goal = Pose::new(on_circle(t + lead), targets[1].orientation);
                arms.set_target(Arm::Right, t, goal, Some(lead)).map_err(plan_err)?;
            }
            if t >= start && t <= end {
                let centre = targets[1].position - Vector3::new(radius, 0.0, 0.0);
                let d = actual[1].position - centre;
                self.radius_error_max = self.radius_error_max.max((d.xy().norm() - radius).abs().max(d.z.abs()));
            }
            reference[1] = arms.reference(Arm::Right, t).map_or(targets[1], |r| r.pose);
        }
        let yawing = t >= self.yaw_from;
        for k in 0..2 {
            if yawing {
                self.yawing[k].add(&actual[k], &reference[k]);
            } else {
                self.translation[k].add(&actual[k], &reference[k]);
            }
        }
        if let Some(o) = self.object.as_mut() {
            o.step(&actual[1].orientation, &velocity[1], DT);
        }
        Ok(())
    }

    fn hand_errors(&self) -> Option<[f64; 2]> {
        // The phase that is measuring now holds the last errors.
        let phase = if self.yawing[0].pos_max > 0.0 { &self.yawing } else { &self.translation };
        Some([phase[0].pos_final, phase[1].pos_final])
    }

    fn finish(&self, _rec: &Recorder, m: &mut Metrics) {
        let worst = |e: &[HandErrors; 2]| HandErrors {
            pos_max: e[0].pos_max.max(e[1].pos_max),
            rot_max: e[0].rot_max.max(e[1].rot_max),
            rot_xy_max: e[0].rot_xy_max.max(e[1].rot_xy_max),
            pos_final: e[0].pos_final.max(e[1].pos_final),
            rot_final: e[0].rot_final.max(e[1].rot_final),
        };
        let tr = worst(&self.translation);
        tr.report(m);
        m.insert("ee_target_reach_max".into(), Metric::Number(self.reach_ratio_max));
        m.insert("ee_rot_error_xy_max_rad".into(), Metric::Number(tr.rot_xy_max));
        if self.yaw_from.is_finite() {
            let y = worst(&self.yawing);
            m.insert("ee_pos_error_yaw_max_m".into(), Metric::Number(y.pos_max));
            m.insert("ee_rot_error_yaw_max_rad".into(), Metric::Number(y.rot_max));
            m.insert("ee_pos_error_final_m".into(), Metric::Number(y.pos_final));
            m.insert("ee_rot_error_final_rad".into(), Metric::Number(y.rot_final));
        }
        if let Some(o) = &self.object {
            report_object(o, m, if self.shape == HoldShape::CupCircle { "cup" } else { "glass" });
        }
        if self.circle.is_some() {
            m.insert("circle_radius_error_max_m".into(), Metric::Number(self.radius_error_max));
        }
    }
}

// ---------------------------------------------------------------------------------------
// box-pick (5.5.3)

pub(super) fn box_pick_specs() -> Vec<Spec> {
    let mut specs = vec![
        Spec::real("box_kg", 2.0, 0.0, 10.0, "kg", "mass of the box"),
        Spec::real("clearance_m", 0.03, 0.0, 0.2, "m", "gap between each hand and the box at the start"),
        Spec::real(
            "squeeze_m",
            0.07,
            0.0,
            0.2,
            "m",
            "how far inside the box's width the separation target goes (the hands' 800 N/m in series with the sides)",
        ),
    ];
    specs.extend(box_contact_specs());
    specs.extend([
        torque_feedback_spec(0.5),
        torque_integral_spec(),
        Spec::real("duration_s", 14.0, 1.0, 600.0, "s", "simulated time"),
    ]);
    specs
}

/// The box's sides and the lift, shared by box-pick and box-pick-legs.
fn box_contact_specs() -> [Spec; 4] {
    [
        Spec::real("contact_stiffness", 3000.0, 100.0, 1e5, "N/m", "stiffness of the box's sides"),
        Spec::real("mu", 0.6, 0.05, 2.0, "", "friction coefficient hand-box"),
        Spec::real("lift_m", 0.15, 0.0, 0.4, "m", "lift height of the object frame"),
        Spec::real("lift_s", 3.0, 0.5, 30.0, "s", "duration of the lift"),
    ]
}

/// Both hands squeeze the box in the object frame and lift it while balancing.
struct BoxPick {
    truth: Truth,
    contact: BoxContact,
    clearance: f64,
    squeeze: f64,
    lift: f64,
    lift_s: f64,
    frame: Option<ObjectFrame>,
    start_z: f64,
    squeeze_estimated: f64,
    lift_achieved: f64,
    errors: [HandErrors; 2],
}

const SQUEEZE_AT: f64 = 2.0;
const GRASP_AT: f64 = 4.0;
const LIFT_AT: f64 = 4.5;

pub(super) fn box_pick(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let q = hands_forward(0.0, 1.8, 0.15);
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    let configs = [Some(task_config(&model, Arm::Left, 2, &q)?), Some(task_config(&model, Arm::Right, 2, &q)?)];
    // The box is weighed from both hands' wrenches (eq. 4.21) for the COM-lean.
    let (sim, stack) = robot(p, &q, false, configs, PayloadSensing::HandWrench, WrenchSource::FloatingBase)?;
    let script = BoxPick {
        truth: Truth::new(&sim)?,
        contact: box_contact(p)?,
        clearance: p.real("clearance_m"),
        squeeze: p.real("squeeze_m"),
        lift: p.real("lift_m"),
        lift_s: p.real("lift_s"),
        frame: None,
        start_z: 0.0,
        squeeze_estimated: 0.0,
        lift_achieved: 0.0,
        errors: [HandErrors::default(); 2],
    };
    Ok((Setup { sim, stack, duration: p.real("duration_s"), steady_from: p.real("duration_s") }, Box::new(script)))
}

impl Script for BoxPick {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        hold_hands_from(stack, t, 0.05)?;
        let actual = self.truth.poses(sim);
        let arms = ts(stack)?;
        if t < 1.0 {
            return Ok(());
        }
        let frame = match self.frame {
            Some(f) => f,
            None => {
                // The object frame of the hands as they are; the box fills the gap but the
                // clearance on each side.
                let (l, r) = (
                    arms.reference(Arm::Left, t).map_or(actual[0], |x| x.pose),
                    arms.reference(Arm::Right, t).map_or(actual[1], |x| x.pose),
                );
                let f = ObjectFrame::from_hands(&l, &r);
                self.contact.set_width(f.separation - 2.0 * self.clearance);
                self.start_z = f.pose.position.z;
                self.frame = Some(f);
                let (hl, hr) = f.hands();
                arms.set_target(Arm::Left, t, hl, Some(0.5)).map_err(plan_err)?;
                arms.set_target(Arm::Right, t, hr, Some(0.5)).map_err(plan_err)?;
                f
            }
        };
        let plan = |arms: &mut TaskSpaceArms, f: ObjectFrame, d: f64| -> Result<(), ScenarioError> {
            let (hl, hr) = f.hands();
            arms.set_target(Arm::Left, t, hl, Some(d)).map_err(plan_err)?;
            arms.set_target(Arm::Right, t, hr, Some(d)).map_err(plan_err)
        };
        if (t - SQUEEZE_AT).abs() < 0.5 * DT {
            let f = ObjectFrame { separation: self.contact.width() - self.squeeze, ..frame };
            self.frame = Some(f);
            plan(arms, f, 1.5)?;
        }
        if (t - LIFT_AT).abs() < 0.5 * DT && self.contact.held() {
            let mut f = self.frame.unwrap_or(frame);
            f.pose.position.z += self.lift;
            self.frame = Some(f);
            plan(arms, f, self.lift_s)?;
        }
        // The box's sides on the hands.
        self.contact.step(
            sim,
            actual.map(|h| h.position),
            &(frame.pose.orientation * Vector3::y()),
            t >= GRASP_AT,
            DT,
        )?;
        if self.contact.held() {
            let y = frame.pose.orientation * Vector3::y();
            let mid = 0.5 * (actual[0].position + actual[1].position);
            self.lift_achieved = mid.z - self.start_z;
            // The squeeze as the left hand's wrench estimate feels it (the box pushes it +y).
            self.squeeze_estimated = arms.wrench(Arm::Left).fixed_rows::<3>(0).dot(&y);
        }
        for (k, arm) in Arm::BOTH.iter().enumerate() {
            if let Some(r) = arms.reference(*arm, t) {
                self.errors[k].add(&actual[k], &r.pose);
            }
        }
        Ok(())
    }

    fn hand_errors(&self) -> Option<[f64; 2]> {
        Some([self.errors[0].pos_final, self.errors[1].pos_final])
    }

    fn finish(&self, rec: &Recorder, m: &mut Metrics) {
        let end = rec.channel("t").and_then(|t| t.last().copied()).unwrap_or(0.0);
        m.insert(
            "mass_estimate_kg".into(),
            Metric::Number(super::metrics::mean_between(rec, "payload_est_kg", end - 1.0, end)),
        );
        let e = HandErrors {
            pos_max: self.errors[0].pos_max.max(self.errors[1].pos_max),
            rot_max: self.errors[0].rot_max.max(self.errors[1].rot_max),
            rot_xy_max: 0.0,
            pos_final: self.errors[0].pos_final.max(self.errors[1].pos_final),
            rot_final: self.errors[0].rot_final.max(self.errors[1].rot_final),
        };
        e.report(m);
        m.insert("box_lift_m".into(), Metric::Number(self.lift_achieved));
        report_box(&self.contact, m);
        m.insert("squeeze_force_estimated_n".into(), Metric::Number(self.squeeze_estimated));
    }
}

// ---------------------------------------------------------------------------------------
// dumbbell-lift (4.6.1.2)

pub(super) fn dumbbell_lift_specs() -> Vec<Spec> {
    vec![
        Spec::real(
            "dumbbell_kg",
            6.8,
            0.0,
            10.0,
            "kg",
            "mass of the dumbbell in the right hand (the 1.2 kg BH-280 hand is in the model)",
        ),
        Spec::real("speed_scale", 1.0, 0.2, 3.0, "", "speed of the motion (1: each move in 3-4 s)"),
        Spec::real("duration_s", 26.0, 1.0, 600.0, "s", "simulated time"),
    ]
}

/// Right arm joint indices (Table 4.3): shoulder flexion, elbow flexion.
const SHOULDER: usize = 0;
const ELBOW_FLEXION: usize = 3;

/// On legs the right arm, in joint impedance (eq. 4.1), lifts a dumbbell from hanging to
/// elbow flexion, over the turret, to full extension, and turns it about the shoulder at full
/// extension (Figs. 4.21-4.22).
struct DumbbellLift {
    plan: super::stack::ArmPlan,
    mass: f64,
    effort: [f64; 14],
    peak: [f64; 14],
    tracking_max: f64,
    end: f64,
}

pub(super) fn dumbbell_lift(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::SevenDof;
    let mut sim = Sim::new(sim_config(p, variant))?;
    sim.deploy_legs();
    let mut stack = BallbotStack::new(stack_config(p, variant, PayloadSensing::None))?;
    // The arm's model holds the dumbbell it was handed (eq. 4.1's gravity compensation).
    let mass = p.real("dumbbell_kg");
    stack.set_hand_loads([0.0, mass])?;
    let k = 1.0 / p.real("speed_scale");
    let d = f64::to_radians;
    let right = 1;
    let mut plan = super::stack::ArmPlan::new(variant);
    // Zero configuration to elbow flexion.
    plan.arm_joint(1.0, right, ELBOW_FLEXION, d(90.0), 3.0 * k)?;
    // The mass over the turret: the upper arm raised, the forearm across above the head.
    let mut t = 1.0 + 4.0 * k;
    plan.arm_joint(t, right, SHOULDER, d(150.0), 4.0 * k)?;
    t += 5.0 * k;
    // Full extension forward.
    let mut extended = plan.sample(f64::INFINITY).0;
    extended[7 + SHOULDER] = d(90.0);
    extended[7 + ELBOW_FLEXION] = 0.0;
    let pose = |q: &[f64; 14], side: usize| -> [f64; 7] { std::array::from_fn(|i| q[7 * side + i]) };
    plan.arms_to(t, &pose(&extended, 0), &pose(&extended, 1), 4.0 * k)?;
    t += 5.0 * k;
    // Shoulder rotation at full extension: down to 30 deg and back to horizontal.
    plan.arm_joint(t, right, SHOULDER, d(30.0), 3.0 * k)?;
    t += 3.5 * k;
    plan.arm_joint(t, right, SHOULDER, d(90.0), 3.0 * k)?;
    t += 3.0 * k;
    stack.initialise_arms(&plan.sample(0.0).0);
    let model = sim.plant().model();
    let effort =
        std::array::from_fn(|i| model.joints().get(ballbot_model::ballbot::ARM0 + i).map_or(0.0, |j| j.effort));
    let duration = p.real("duration_s").max(t + 1.0);
    let script = DumbbellLift { plan, mass, effort, peak: [0.0; 14], tracking_max: 0.0, end: t };
    Ok((Setup { sim, stack, duration, steady_from: duration }, Box::new(script)))
}

impl Script for DumbbellLift {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        if t == 0.0 && self.mass > 0.0 {
            sim.add_payload(Attachment::RightHand, Payload::point(self.mass))?;
        }
        let (q, qd) = self.plan.sample(t);
        let r = stack.references_mut();
        r.arm_q = q;
        r.arm_qd = qd;
        // The torques the arm's actuators apply (the commands within their limits).
        for (peak, u) in self.peak.iter_mut().zip(sim.applied_torques().iter().skip(3)) {
            *peak = peak.max(u.abs());
        }
        if t <= self.end {
            let right = sim.state().q.as_slice().iter().skip(ballbot_model::ballbot::ARM0 + 7).zip(q.iter().skip(7));
            self.tracking_max = right.fold(self.tracking_max, |m, (a, b)| m.max((a - b).abs()));
        }
        Ok(())
    }

    fn finish(&self, _rec: &Recorder, m: &mut Metrics) {
        let ratio = self
            .peak
            .iter()
            .zip(self.effort.iter())
            .map(|(p, e)| if *e > 0.0 { p / e } else { f64::INFINITY })
            .fold(0.0, f64::max);
        m.insert("arm_torque_peak_ratio".into(), Metric::Number(ratio));
        for (k, name) in [
            "shoulder_flexion",
            "shoulder_abduction",
            "upper_arm_rotation",
            "elbow",
            "forearm_rotation",
            "wrist_flexion",
            "wrist_rotation",
        ]
        .iter()
        .enumerate()
        {
            m.insert(format!("right_{name}_torque_peak_nm"), Metric::Number(self.peak[7 + k]));
        }
        m.insert("arm_tracking_error_max_rad".into(), Metric::Number(self.tracking_max));
        m.insert("mass_true_kg".into(), Metric::Number(self.mass));
    }
}

// ---------------------------------------------------------------------------------------
// box-pick-legs (4.6.1.3)

pub(super) fn box_pick_legs_specs() -> Vec<Spec> {
    let mut specs = vec![
        Spec::real("box_kg", 0.5, 0.0, 5.0, "kg", "mass of the (empty) box"),
        Spec::real("clearance_m", 0.03, 0.0, 0.2, "m", "gap between each hand and the box when the admittance takes over"),
        Spec::real("squeeze_m", 0.1, 0.0, 0.2, "m", "how far inside the box's width the separation target goes (the admittance and the joint stiffness in series with the sides)"),
    ];
    specs.extend(box_contact_specs());
    specs.extend([
        Spec::real(
            "admittance_stiffness",
            300.0,
            10.0,
            5000.0,
            "N/m",
            "translational stiffness K_s of the admittance (eq. 4.6); rotation: a tenth, N m/rad",
        ),
        Spec::real(
            "admittance_mass",
            2.0,
            0.1,
            50.0,
            "kg",
            "reference inertia M_d of the admittance (eq. 4.6); critically damped",
        ),
        Spec::real("duration_s", 14.0, 1.0, 600.0, "s", "simulated time"),
    ]);
    specs
}

/// Phases of box-pick-legs (s): joint impedance to the pre-grasp pose, admittance from
/// `ADMIT_AT`, squeeze, grasp, lift.
const APPROACH_S: f64 = 3.0;
const ADMIT_AT: f64 = 4.0;
const LEGS_SQUEEZE_AT: f64 = 4.5;
const LEGS_GRASP_AT: f64 = 6.5;
const LEGS_LIFT_AT: f64 = 7.0;

/// One arm's admittance and the desired pose it follows.
struct AdmittanceArm {
    admittance: Admittance,
    desired: PoseSpline,
}

/// On legs the arms, in joint impedance (4.4.1), move the hands beside the box; the task-space
/// admittance of each arm (4.4.2, eq. 4.6), driven by the hand wrench estimate (4.4.3),
/// then integrates their joint references to squeeze the box in the object frame (5.5.3) and
/// lift it (Fig. 4.23).
struct BoxPickLegs {
    plan: super::stack::ArmPlan,
    model: Model,
    data: Data,
    frames: [FrameId; 2],
    config: AdmittanceConfig,
    arms: Option<[AdmittanceArm; 2]>,
    truth: Truth,
    contact: BoxContact,
    frame: Option<ObjectFrame>,
    clearance: f64,
    squeeze: f64,
    lift: f64,
    lift_s: f64,
    start_z: f64,
    lift_achieved: f64,
    ticks: u64,
}

/// The box of the scenario's parameters (`box_kg`, `contact_stiffness`, `mu`); its width is
/// set when the hands are placed.
fn box_contact(p: &Params) -> Result<BoxContact, ScenarioError> {
    Ok(BoxContact::new(p.real("box_kg"), p.real("contact_stiffness"), p.real("mu"))?)
}

/// What the box reports: held or not, its squeeze, its mass.
fn report_box(b: &BoxContact, m: &mut Metrics) {
    m.insert("box_width_m".into(), Metric::Number(b.width()));
    m.insert("box_held".into(), Metric::Flag(b.held()));
    m.insert("squeeze_force_max_n".into(), Metric::Number(b.squeeze_max()));
    m.insert("squeeze_force_min_lifted_n".into(), Metric::Number(b.squeeze_min_lifted().unwrap_or(0.0)));
    m.insert("mass_true_kg".into(), Metric::Number(b.mass()));
}

pub(super) fn box_pick_legs(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::SevenDof;
    let mut sim = Sim::new(sim_config(p, variant))?;
    sim.deploy_legs();
    let mut stack = BallbotStack::new(stack_config(p, variant, PayloadSensing::None))?;
    // The wrench observers of both arms (4.4.3; the arms stay in joint mode).
    let model = Model::from_urdf_str(variant.urdf()).map_err(StackError::from)?;
    let mut c = TaskSpaceArmsConfig::new(DT);
    c.wrench_source = WrenchSource::FixedBase;
    stack.set_task_space(TaskSpaceArms::new(model.clone(), c)?);
    // From hanging to the hands beside the box (joint impedance, 4.4.1).
    let pregrasp = hands_forward(0.0, 1.8, 0.15);
    let pose = |side: usize| -> [f64; 7] { std::array::from_fn(|i| pregrasp[5 + 7 * side + i]) };
    let mut plan = super::stack::ArmPlan::new(variant);
    plan.arms_to(0.5, &pose(0), &pose(1), APPROACH_S)?;
    stack.initialise_arms(&plan.sample(0.0).0);
    let (k, m) = (p.real("admittance_stiffness"), p.real("admittance_mass"));
    let stiffness = Vector6::new(k, k, k, 0.1 * k, 0.1 * k, 0.1 * k);
    let inertia = Vector6::new(m, m, m, 0.02 * m, 0.02 * m, 0.02 * m);
    let config = AdmittanceConfig {
        inertia,
        damping: stiffness.zip_map(&inertia, |k, m| 2.0 * (k * m).sqrt()),
        stiffness,
        dt: 2.0 * DT,
        pseudo_inverse_damping: 1e-2,
        drift_gain: 20.0,
        max_joint_rate: 1.5,
    };
    let frames =
        [model.frame("ee_left").map_err(StackError::from)?, model.frame("ee_right").map_err(StackError::from)?];
    let script = BoxPickLegs {
        plan,
        data: Data::new(&model),
        model,
        frames,
        config,
        arms: None,
        truth: Truth::new(&sim)?,
        contact: box_contact(p)?,
        frame: None,
        clearance: p.real("clearance_m"),
        squeeze: p.real("squeeze_m"),
        lift: p.real("lift_m"),
        lift_s: p.real("lift_s"),
        start_z: 0.0,
        lift_achieved: 0.0,
        ticks: 0,
    };
    Ok((Setup { sim, stack, duration: p.real("duration_s"), steady_from: p.real("duration_s") }, Box::new(script)))
}

impl BoxPickLegs {
    /// Fixed-base Jacobian (arm columns) and hand pose of each arm at joint references `q_ref`.
    fn kinematics(&mut self, q_ref: &[f64; 14]) -> Result<[(nalgebra::SMatrix<f64, 6, 7>, Pose); 2], ScenarioError> {
        let mut q = [0.0; MAX_NV];
        for (dst, src) in q.iter_mut().skip(5).zip(q_ref.iter()) {
            *dst = *src;
        }
        let mut out =
            [(nalgebra::SMatrix::<f64, 6, 7>::zeros(), Pose::new(Vector3::zeros(), UnitQuaternion::identity())); 2];
        for (k, arm) in Arm::BOTH.iter().enumerate() {
            let a = first_coordinate(*arm);
            let j = self.model.frame_jacobian(&mut self.data, &q, self.frames[k]).map_err(StackError::from)?;
            out[k].0 = nalgebra::SMatrix::<f64, 6, 7>::from_fn(|r, c| j[(r, a + c)]);
            out[k].1 =
                self.data.frame_placement(self.frames[k]).map_or(out[k].1, |p| Pose::from_rotation(&p.rot, p.trans));
        }
        Ok(out)
    }
}

impl Script for BoxPickLegs {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        self.ticks += 1;
        let actual = self.truth.poses(sim);
        if t < ADMIT_AT {
            let (q, qd) = self.plan.sample(t);
            let r = stack.references_mut();
            r.arm_q = q;
            r.arm_qd = qd;
            return Ok(());
        }
        let q_ref = stack.references().arm_q;
        if self.arms.is_none() {
            // The admittance takes over at the joint references; the object frame of the
            // hands there; the box fills the gap but the clearance on each side.
            let kin = self.kinematics(&q_ref)?;
            let frame = ObjectFrame::from_hands(&kin[0].1, &kin[1].1);
            self.contact.set_width(frame.separation - 2.0 * self.clearance);
            self.start_z = frame.pose.position.z;
            self.frame = Some(frame);
            let make = |k: usize| -> Result<AdmittanceArm, ScenarioError> {
                let q = nalgebra::SVector::<f64, 7>::from_fn(|i, _| q_ref[7 * k + i]);
                Ok(AdmittanceArm {
                    admittance: Admittance::new(self.config, q, kin[k].1).map_err(plan_err)?,
                    desired: PoseSpline::hold(t, kin[k].1),
                })
            };
            self.arms = Some([make(0)?, make(1)?]);
        }
        let frame = self.frame.unwrap_or_else(|| ObjectFrame::from_hands(&actual[0], &actual[1]));
        let mut replan = None;
        if (t - LEGS_SQUEEZE_AT).abs() < 0.5 * DT {
            replan = Some((ObjectFrame { separation: self.contact.width() - self.squeeze, ..frame }, 1.5));
        }
        if (t - LEGS_LIFT_AT).abs() < 0.5 * DT && self.contact.held() {
            let mut f = frame;
            f.pose.position.z += self.lift;
            replan = Some((f, self.lift_s));
        }
        if let (Some((f, d)), Some(arms)) = (replan, self.arms.as_mut()) {
            self.frame = Some(f);
            let (hl, hr) = f.hands();
            for (a, goal) in arms.iter_mut().zip([hl, hr]) {
                let from: PoseSample = a.desired.sample(t);
                a.desired = PoseSpline::plan(t, &from, goal, d).map_err(plan_err)?;
            }
        }
        // The arm loop (250 Hz): each arm's admittance on its hand wrench estimate.
        if self.ticks.is_multiple_of(2) {
            let kin = self.kinematics(&q_ref)?;
            let wrench =
                stack.task_space().map_or([Vector6::zeros(); 2], |ts| [ts.wrench(Arm::Left), ts.wrench(Arm::Right)]);
            if let Some(arms) = self.arms.as_mut() {
                let r = stack.references_mut();
                for (k, a) in arms.iter_mut().enumerate() {
                    let out =
                        a.admittance.step(&a.desired.sample(t), &wrench[k], &Vector6::zeros(), &kin[k].0, &kin[k].1);
                    for (dst, src) in r.arm_q.iter_mut().skip(7 * k).zip(out.q_ref.iter()) {
                        *dst = *src;
                    }
                    for (dst, src) in r.arm_qd.iter_mut().skip(7 * k).zip(out.qd_ref.iter()) {
                        *dst = *src;
                    }
                }
            }
        }
        let frame = self.frame.unwrap_or(frame);
        self.contact.step(
            sim,
            actual.map(|h| h.position),
            &(frame.pose.orientation * Vector3::y()),
            t >= LEGS_GRASP_AT,
            DT,
        )?;
        if self.contact.held() {
            self.lift_achieved = 0.5 * (actual[0].position.z + actual[1].position.z) - self.start_z;
        }
        Ok(())
    }

    fn finish(&self, _rec: &Recorder, m: &mut Metrics) {
        m.insert("box_lift_m".into(), Metric::Number(self.lift_achieved));
        report_box(&self.contact, m);
    }
}
