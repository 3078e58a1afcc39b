//! The 2-DOF payload experiments of 3.3 (lift-10kg-2dof, max-payload-2dof,
//! transport-handover-2dof, lift-yaw-place-2dof): a payload of unknown mass held in both
//! hands, weighed from the joint torques for the COM-lean while the robot station-keeps,
//! yaws or carries it with the flat planner; and push-recovery-2dof, a push on the body once
//! the payload is lifted.

use ballbot_arms::trajectory::min_jerk_profile;
use ballbot_sim::{Attachment, Payload, Sim, Variant};
use nalgebra::Vector3;

use super::hold::body_push;
use crate::scenario::metrics::{self, Metric, Metrics};
use crate::scenario::params::Params;
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::{sim_config, stack_config};
use ballbot_control::stack::{ArmPlan, BallbotStack, PayloadSensing};

/// Which of the section's experiments.
#[derive(Clone, Copy, PartialEq)]
pub(crate) enum LiftShape {
    Lift,
    CarryAndYaw,
    Transport,
    LiftYawPlace,
    Push,
}

/// The 2-DOF scenarios of 3.3: a payload of unknown mass held in both hands, the arms lifted
/// together (alpha = shoulder flexion), estimated every tick from the joint torques (3.2.3.1).
struct Lift2Dof {
    shape: LiftShape,
    payload_kg: f64,
    plan: ArmPlan,
    t_grasp: f64,
    t_release: f64,
    yaw_start: f64,
    yaw_end: f64,
    yaw: f64,
    grasped: bool,
    released: bool,
    /// The human takes the weight over this time (s).
    release_s: f64,
    transport: Option<(f64, f64, f64)>,
    /// A push: its time, wrench at the body origin and duration.
    push: Option<(f64, [f64; 6], f64)>,
    pushed: bool,
}

/// Build the experiment `shape`.
pub(crate) fn lift_2dof(p: &Params, shape: LiftShape) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::TwoDof;
    let sim = Sim::new(sim_config(p, variant))?;
    let stack = BallbotStack::new(stack_config(p, variant, PayloadSensing::TwoDofTorque))?;
    let alpha = p.real("lift_deg").to_radians();
    let duration = p.real("duration_s");
    let payload_kg = p.real("payload_kg");
    let t0 = p.real("lift_start_s");
    let lift = p.real("lift_s");
    let mut plan = ArmPlan::new(variant)?;
    let mut t_release = f64::INFINITY;
    let (mut yaw_start, mut yaw_end, mut yaw) = (f64::INFINITY, f64::INFINITY, 0.0);
    let mut transport = None;
    let mut push = None;
    let mut last_motion = t0 + lift;
    // Every 2-DOF scenario grasps the payload at t0 and lifts both arms (alpha = joint 1).
    plan.both_arms_joint(t0, 0, alpha, lift)?;
    match shape {
        LiftShape::Lift => {}
        LiftShape::Push => {
            let at = t0 + lift + p.real("push_delay_s");
            let d = p.real("push_s");
            let dir = p.real("push_dir_deg").to_radians();
            let force = Vector3::new(dir.cos(), dir.sin(), 0.0) * (p.real("push_ns") / d);
            push = Some((at, body_push(force, p.real("push_height_m")), d));
            last_motion = at + d;
        }
        LiftShape::CarryAndYaw | LiftShape::LiftYawPlace => {
            yaw = p.real("yaw_deg").to_radians();
            yaw_start = t0 + lift + 1.0;
            yaw_end = yaw_start + yaw.abs() / p.real("yaw_rate_deg_s").to_radians();
            last_motion = yaw_end;
            if shape == LiftShape::LiftYawPlace {
                let down = yaw_end + 1.0;
                plan.both_arms_joint(down, 0, 0.0, lift)?;
                t_release = down + lift + 0.5;
                last_motion = t_release;
            }
        }
        LiftShape::Transport => {
            // Then transport it with the flat planner.
            let start = t0 + lift + 2.5;
            let dist = p.real("distance_m");
            let time = (dist / p.real("speed_m_s")).max(0.5);
            transport = Some((start, time, dist));
            t_release = start + time + p.real("release_delay_s");
            last_motion = t_release + p.real("release_s");
        }
    }
    let steady_from = (last_motion + p.real("settle_s")).min(duration);
    let mut stack = stack;
    stack.initialise_arms(&plan.sample(0.0).0);
    let script = Lift2Dof {
        shape,
        payload_kg,
        plan,
        t_grasp: t0,
        t_release,
        yaw_start,
        yaw_end,
        yaw,
        grasped: false,
        released: false,
        release_s: if shape == LiftShape::Transport { p.real("release_s") } else { 0.0 },
        transport,
        push,
        pushed: false,
    };
    Ok((Setup { sim, stack, duration, steady_from }, Box::new(script)))
}

impl Script for Lift2Dof {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        if !self.grasped && t >= self.t_grasp && self.payload_kg > 0.0 {
            sim.add_payload(Attachment::BothHands, Payload::point(self.payload_kg))?;
            self.grasped = true;
        }
        if !self.released && t >= self.t_release {
            let left = 1.0 - (t - self.t_release) / self.release_s.max(1e-9);
            if left <= 1e-9 {
                sim.remove_payload(Attachment::BothHands)?;
                self.released = true;
            } else {
                sim.set_payload_mass(Attachment::BothHands, self.payload_kg * left)?;
            }
        }
        let (q, qd) = self.plan.sample(t);
        let r = stack.references_mut();
        r.arm_q = q;
        r.arm_qd = qd;
        if self.yaw_start.is_finite() {
            let profile = min_jerk_profile((t - self.yaw_start) / (self.yaw_end - self.yaw_start));
            r.yaw = self.yaw * profile.position;
            r.yaw_rate = self.yaw * profile.velocity / (self.yaw_end - self.yaw_start);
        }
        if let Some((start, time, dist)) = self.transport {
            stack.plan_ball_move(t, start, time, [dist, 0.0])?;
        }
        if let Some((at, wrench, d)) = self.push {
            if !self.pushed && t >= at {
                sim.push("body", wrench, d)?;
                self.pushed = true;
            }
        }
        Ok(())
    }

    fn finish(&self, rec: &Recorder, m: &mut Metrics) {
        let end = rec.channel("t").and_then(|t| t.last().copied()).unwrap_or(0.0);
        // Fig. 3.7's transient: from the lift's start, the robot station-keeping before it.
        let from_lift = metrics::max_norm_after(rec, "ball_err_x", "ball_err_y", self.t_grasp);
        m.insert("ball_error_from_lift_m".into(), Metric::Number(from_lift));
        m.insert("mass_true_kg".into(), Metric::Number(if self.released { 0.0 } else { self.payload_kg }));
        if self.shape == LiftShape::Transport {
            // The estimate while carrying, and the ball error after the sudden removal.
            let carry_end = self.t_release - 0.5;
            let est = metrics::mean_between(rec, "payload_est_kg", carry_end - 2.0, carry_end);
            m.insert("mass_estimate_kg".into(), Metric::Number(est));
            m.insert("mass_true_kg".into(), Metric::Number(self.payload_kg));
            m.insert(
                "ball_error_after_release_m".into(),
                Metric::Number(metrics::max_abs_after(rec, "ball_err_x", self.t_release).max(metrics::max_abs_after(
                    rec,
                    "ball_err_y",
                    self.t_release,
                ))),
            );
        } else {
            let est = metrics::mean_between(rec, "payload_est_kg", end - 1.0, end);
            m.insert("mass_estimate_kg".into(), Metric::Number(est));
        }
        if let Some((at, _, _)) = self.push {
            let excursion =
                metrics::max_abs_after(rec, "ball_err_x", at).max(metrics::max_abs_after(rec, "ball_err_y", at));
            m.insert("push_excursion_m".into(), Metric::Number(excursion));
        }
        let lean = metrics::mean_between(rec, "lean_x", end - 1.0, end);
        m.insert("lean_steady_deg".into(), Metric::Number(lean.to_degrees()));
        if self.yaw_start.is_finite() {
            // The lean while carrying, before the yaw turns it into the other plane.
            let carry = metrics::mean_between(rec, "tilt", self.yaw_start - 1.0, self.yaw_start);
            m.insert("lean_carry_deg".into(), Metric::Number(carry.to_degrees()));
            let yaw = metrics::mean_between(rec, "yaw", end - 0.5, end);
            m.insert("yaw_final_deg".into(), Metric::Number(yaw.to_degrees()));
        }
    }
}
