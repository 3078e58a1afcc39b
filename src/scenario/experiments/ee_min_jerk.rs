//! ee-min-jerk (5.4.2.1, Figs. 5.5-5.6, Table 5.1): balancing, the right hand follows a
//! minimum-jerk move with a turn in task space; the errors are the true hand pose's.

use ballbot_arms::{first_coordinate, Arm, Pose};
use ballbot_model::Model;
use ballbot_sim::{Sim, Variant};
use nalgebra::{UnitQuaternion, Vector3};

use crate::executive::Schedule;
use crate::scenario::metrics::Metrics;
use crate::scenario::params::{Params, Spec};
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::hands::{
    hands_forward, plan_err, robot, task_config, torque_feedback_spec, torque_integral_spec, ts, HandErrors, Truth,
};
use ballbot_control::stack::{BallbotStack, PayloadSensing, StackError};
use ballbot_control::taskspace::{ArmMode, WrenchSource};

pub(crate) fn ee_min_jerk_specs() -> Vec<Spec> {
    vec![
        Spec::real("distance_m", 0.27, 0.0, 0.4, "m", "length of the hand's translation"),
        Spec::real("turn_deg", -90.0, -120.0, 120.0, "deg", "turn of the hand about the world y axis"),
        Spec::real("wrist_flex_rad", 0.0, -1.4, 1.4, "rad", "the right wrist's flexion J6 at the start"),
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

pub(crate) fn ee_min_jerk(p: &Params, schedule: &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    // Forearm forward, the wrist straight. The 0.24 m rise flexes the shoulder and elbow by
    // 1.1 rad, so a hand tipped up (-90 deg about y) leaves the wrist (limits +-90 deg) 0.45 rad
    // to turn; tipped down it would need 2.7 rad of its 3.1 rad range, 0.35 rad past its stop
    // from the 0.75 rad flexion this scenario once started at.
    let mut q = hands_forward(0.2, 1.4, 0.15);
    q[first_coordinate(Arm::Right) + 5] = p.real("wrist_flex_rad");
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    let right = task_config(&model, Arm::Right, 1, &q, schedule)?;
    let (sim, stack) =
        robot(p, &q, false, [None, Some(right)], PayloadSensing::None, WrenchSource::FloatingBase, schedule)?;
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
