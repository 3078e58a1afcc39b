//! The hands holding world poses while balancing (ch. 5): posture-under-push (5.4.2.2, Figs.
//! 5.7-5.8), both hands held while pushes move the ball and the body yaws; wine-glass (5.5.1,
//! Fig. 5.9), a free glass on the right palm through the pushes; cup-circle (5.5.2, Fig.
//! 5.10), the right hand carrying a cup on a horizontal circle. The objects are the
//! simulator's [`FreeObject`].

use ballbot_arms::trajectory::min_jerk_profile;
use ballbot_arms::{first_coordinate, Arm, Pose};
use ballbot_model::Model;
use ballbot_sim::{Attachment, FreeObject, Payload, Sim, Variant};
use nalgebra::Vector3;

use crate::executive::Schedule;
use crate::scenario::metrics::{Metric, Metrics};
use crate::scenario::params::{Params, Spec};
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::hands::{
    hands_forward, hold_hands_from, plan_err, robot, task_config, torque_feedback_spec, torque_integral_spec, ts,
    HandErrors, Truth,
};
use ballbot_control::stack::{BallbotStack, PayloadSensing, StackError};
use ballbot_control::taskspace::WrenchSource;

/// A push on the body `height` above the ball centre: `[force; moment]` at the body origin.
pub(crate) fn body_push(force: Vector3<f64>, height: f64) -> [f64; 6] {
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
    /// The base period the script ticks at (s).
    period: f64,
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

pub(crate) fn posture_under_push_specs() -> Vec<Spec> {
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

pub(crate) fn wine_glass_specs() -> Vec<Spec> {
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

pub(crate) fn cup_circle_specs() -> Vec<Spec> {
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

fn hold(p: &Params, schedule: &Schedule, shape: HoldShape) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    // Hands in front of the body, elbows bent, so that the arms can reach out as a push moves
    // the body back; the wrists flexed up.
    let mut q = hands_forward(p.real("shoulder_flexion_rad"), p.real("elbow_rad"), 0.15);
    for arm in Arm::BOTH {
        q[first_coordinate(arm) + 2] = 0.0;
        q[first_coordinate(arm) + 5] = -0.3;
    }
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    let configs = [task_config(&model, Arm::Left, 2, &q, schedule)?, task_config(&model, Arm::Right, 2, &q, schedule)?];
    let (mut sim, stack) =
        robot(p, &q, false, configs.map(Some), PayloadSensing::None, WrenchSource::FloatingBase, schedule)?;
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
        period: schedule.period,
        reach_ratio_max: 0.0,
    };
    Ok((Setup { sim, stack, duration, steady_from: duration }, Box::new(script)))
}

pub(crate) fn posture_under_push(p: &Params, schedule: &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    hold(p, schedule, HoldShape::PostureUnderPush)
}
pub(crate) fn wine_glass(p: &Params, schedule: &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    hold(p, schedule, HoldShape::WineGlass)
}
pub(crate) fn cup_circle(p: &Params, schedule: &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    hold(p, schedule, HoldShape::CupCircle)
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
            if t >= t0 && t <= t1 + self.period {
                let profile = min_jerk_profile((t - t0) / (t1 - t0));
                let r = stack.references_mut();
                r.yaw = from + (to - from) * profile.position;
                r.yaw_rate = (to - from) * profile.velocity / (t1 - t0);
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
            o.step(&actual[1].orientation, &velocity[1], self.period);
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
