//! The box picks: box-pick-legs (4.6.1.3, Fig. 4.23), on legs, each arm's task-space
//! admittance on its wrench estimate squeezing and lifting the box, and box-pick (5.5.3,
//! Fig. 5.11), balancing, both hands squeezing it through the object frame. The box and its
//! contact are the simulator's [`BoxContact`].

use ballbot_arms::admittance::{Admittance, AdmittanceConfig};
use ballbot_arms::{first_coordinate, Arm, ObjectFrame, Pose, PoseSample, PoseSpline};
use ballbot_model::ballbot::MAX_NV;
use ballbot_model::{Data, FrameId, Model};
use ballbot_sim::{BoxContact, Sim, Variant};
use nalgebra::{UnitQuaternion, Vector3, Vector6};

use crate::executive::Schedule;
use crate::scenario::metrics::{self, Metric, Metrics};
use crate::scenario::params::{Params, Spec};
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::hands::{
    hands_forward, hold_hands_from, plan_err, robot, task_config, torque_feedback_spec, torque_integral_spec, ts,
    HandErrors, Truth,
};
use crate::scenario::setup::{sim_config, stack_config};
use ballbot_control::stack::{ArmPlan, BallbotStack, PayloadSensing, StackError};
use ballbot_control::taskspace::{TaskSpaceArms, TaskSpaceArmsConfig, WrenchSource};

pub(crate) fn box_pick_specs() -> Vec<Spec> {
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
    /// The base period the script ticks at (s).
    period: f64,
}

const SQUEEZE_AT: f64 = 2.0;
const GRASP_AT: f64 = 4.0;
const LIFT_AT: f64 = 4.5;

pub(crate) fn box_pick(p: &Params, schedule: &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let q = hands_forward(0.0, 1.8, 0.15);
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    let configs = [
        Some(task_config(&model, Arm::Left, 2, &q, schedule)?),
        Some(task_config(&model, Arm::Right, 2, &q, schedule)?),
    ];
    // The box is weighed from both hands' wrenches (eq. 4.21) for the COM-lean.
    let (sim, stack) = robot(p, &q, false, configs, PayloadSensing::HandWrench, WrenchSource::FloatingBase, schedule)?;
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
        period: schedule.period,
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
        if (t - SQUEEZE_AT).abs() < 0.5 * self.period {
            let f = ObjectFrame { separation: self.contact.width() - self.squeeze, ..frame };
            self.frame = Some(f);
            plan(arms, f, 1.5)?;
        }
        if (t - LIFT_AT).abs() < 0.5 * self.period && self.contact.held() {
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
            self.period,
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
            Metric::Number(metrics::mean_between(rec, "payload_est_kg", end - 1.0, end)),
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

pub(crate) fn box_pick_legs_specs() -> Vec<Spec> {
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
    plan: ArmPlan,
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
    /// The schedule the script ticks at: its base period and the arm loop's divider.
    schedule: Schedule,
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

pub(crate) fn box_pick_legs(p: &Params, schedule: &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::SevenDof;
    let mut sim = Sim::new(sim_config(p, variant))?;
    sim.deploy_legs();
    let mut stack = BallbotStack::new(stack_config(p, variant, PayloadSensing::None))?;
    // The wrench observers of both arms (4.4.3; the arms stay in joint mode).
    let model = Model::from_urdf_str(variant.urdf()).map_err(StackError::from)?;
    let mut c = TaskSpaceArmsConfig::new(schedule.period);
    c.wrench_source = WrenchSource::FixedBase;
    stack.set_task_space(TaskSpaceArms::new(&model, c)?);
    // From hanging to the hands beside the box (joint impedance, 4.4.1).
    let pregrasp = hands_forward(0.0, 1.8, 0.15);
    let pose = |side: usize| -> [f64; 7] { std::array::from_fn(|i| pregrasp[5 + 7 * side + i]) };
    let mut plan = ArmPlan::new(variant)?;
    plan.arms_to(0.5, &pose(0), &pose(1), APPROACH_S)?;
    stack.initialise_arms(&plan.sample(0.0).0);
    let (k, m) = (p.real("admittance_stiffness"), p.real("admittance_mass"));
    let stiffness = Vector6::new(k, k, k, 0.1 * k, 0.1 * k, 0.1 * k);
    let inertia = Vector6::new(m, m, m, 0.02 * m, 0.02 * m, 0.02 * m);
    let config = AdmittanceConfig {
        inertia,
        damping: stiffness.zip_map(&inertia, |k, m| 2.0 * (k * m).sqrt()),
        stiffness,
        dt: schedule.arm_period(),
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
        schedule: *schedule,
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
        if (t - LEGS_SQUEEZE_AT).abs() < 0.5 * self.schedule.period {
            replan = Some((ObjectFrame { separation: self.contact.width() - self.squeeze, ..frame }, 1.5));
        }
        if (t - LEGS_LIFT_AT).abs() < 0.5 * self.schedule.period && self.contact.held() {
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
        if self.ticks.is_multiple_of(self.schedule.arm_divider) {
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
            self.schedule.period,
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
