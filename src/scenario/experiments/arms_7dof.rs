//! The 7-DOF arm experiments of 4.6.2 (single-arm-extension, double-arm-flexion, choreography,
//! lift-increasing-payload): the arms in joint impedance move through their poses, or hold a
//! plank that weights are added to, while the COM-lean keeps the robot balanced.

use ballbot_sim::{Attachment, Payload, Sim, Variant};

use crate::scenario::metrics::{self, Metric, Metrics};
use crate::scenario::params::Params;
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::{sim_config, stack_config};
use ballbot_control::stack::{ArmPlan, BallbotStack, PayloadSensing};

/// Which of the section's experiments.
#[derive(Clone, Copy, PartialEq)]
pub(crate) enum ArmShape {
    SingleExtension,
    DoubleFlexion,
    Choreography,
    IncreasingPayload,
}

struct Arms7Dof {
    plan: ArmPlan,
    shape: ArmShape,
    weights: Vec<(f64, f64)>,
    next_weight: usize,
    motion_axis_from: f64,
}

/// Joint indices of one 7-DOF arm (Table 4.3): shoulder flexion, elbow flexion.
const SHOULDER_FLEXION: usize = 0;
const ELBOW: usize = 3;

/// Build the experiment `shape`.
pub(crate) fn arms_7dof(p: &Params, shape: ArmShape) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::SevenDof;
    let sensing =
        if shape == ArmShape::IncreasingPayload { PayloadSensing::ForearmTorque } else { PayloadSensing::None };
    let (mut sim_config, mut stack_config) = (sim_config(p, variant), stack_config(p, variant, sensing));
    if shape == ArmShape::IncreasingPayload {
        // The simulated plank and the site the stack weighs it at are the same.
        sim_config.plank_at = p.real("plank_at");
        stack_config.plank_at = p.real("plank_at");
    }
    let sim = Sim::new(sim_config)?;
    let mut stack = BallbotStack::new(stack_config)?;
    let duration = p.real("duration_s");
    let mut plan = ArmPlan::new(variant)?;
    let mut weights = Vec::new();
    let last_motion = match shape {
        ArmShape::SingleExtension => {
            let (t0, dur) = (p.real("move_start_s"), p.real("move_s"));
            plan.arm_joint(t0, 1, SHOULDER_FLEXION, p.real("flexion_deg").to_radians(), dur)?;
            t0 + dur
        }
        ArmShape::DoubleFlexion => {
            let (t0, dur) = (p.real("move_start_s"), p.real("move_s"));
            plan.both_arms_joint(t0, ELBOW, p.real("elbow_deg").to_radians(), dur)?;
            t0 + dur
        }
        ArmShape::Choreography => {
            let k = 1.0 / p.real("speed_scale");
            let amplitude = p.real("amplitude");
            let d = |deg: f64| amplitude * deg.to_radians();
            // Poses (left arm; the right arm mirrors or counters), each reached in a move
            // whose peak speed is about 0.6 rad/s at speed_scale 1 and amplitude 1.
            let poses: [[f64; 7]; 6] = [
                [d(20.0), d(15.0), 0.0, d(50.0), 0.0, 0.0, 0.0],
                [d(30.0), d(30.0), d(30.0), d(30.0), d(45.0), d(30.0), 0.0],
                [d(10.0), d(45.0), d(-20.0), d(70.0), d(-45.0), d(-30.0), d(20.0)],
                [d(35.0), d(10.0), d(45.0), d(40.0), 0.0, d(20.0), 0.0],
                [d(20.0), d(40.0), 0.0, d(80.0), d(60.0), 0.0, d(-20.0)],
                [0.0; 7],
            ];
            let mut t = 2.0;
            for (i, pose) in poses.iter().enumerate() {
                // Asymmetric: on odd poses the right arm stays one pose behind; both arms end
                // at zero.
                let last = i + 1 == poses.len();
                let right = if i % 2 == 1 && !last { &poses[i - 1] } else { pose };
                let dur = 3.0 * k;
                plan.arms_to(t, pose, right, dur)?;
                t += dur + 1.5 * k;
            }
            t
        }
        ArmShape::IncreasingPayload => {
            // The robot balances with its arms hanging, raises the forearms to hold the plank
            // (Fig. 4.29 a), and the weights go on once it has settled.
            let (t0, dur) = (p.real("move_start_s"), p.real("move_s"));
            plan.both_arms_joint(t0, ELBOW, p.real("elbow_deg").to_radians(), dur)?;
            let (step, every, total) = (p.real("step_kg"), p.real("step_every_s"), p.real("payload_kg"));
            let mut m = 0.0;
            let mut t = t0 + dur + p.real("first_weight_after_s");
            while m < total - 1e-9 {
                m = (m + step).min(total);
                weights.push((t, m));
                t += every;
            }
            t
        }
    };
    stack.initialise_arms(&plan.sample(0.0).0);
    let steady_from = (last_motion + p.real("settle_s")).min(duration);
    let script = Arms7Dof { plan, shape, weights, next_weight: 0, motion_axis_from: steady_from };
    Ok((Setup { sim, stack, duration, steady_from }, Box::new(script)))
}

impl Script for Arms7Dof {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        while let Some(&(at, mass)) = self.weights.get(self.next_weight) {
            if t < at {
                break;
            }
            sim.add_payload(
                Attachment::Forearms,
                Payload::solid_box(mass, [0.6, 0.3, 0.03], nalgebra::Vector3::zeros()),
            )?;
            self.next_weight += 1;
        }
        let (q, qd) = self.plan.sample(t);
        let r = stack.references_mut();
        r.arm_q = q;
        r.arm_qd = qd;
        Ok(())
    }

    fn finish(&self, rec: &Recorder, m: &mut Metrics) {
        let from = self.motion_axis_from;
        m.insert("ball_error_steady_x_m".into(), Metric::Number(metrics::max_abs_after(rec, "ball_err_x", from)));
        m.insert("ball_error_steady_y_m".into(), Metric::Number(metrics::max_abs_after(rec, "ball_err_y", from)));
        if self.shape == ArmShape::IncreasingPayload {
            let end = rec.channel("t").and_then(|t| t.last().copied()).unwrap_or(0.0);
            let final_mass = self.weights.last().map_or(0.0, |w| w.1);
            m.insert("mass_true_kg".into(), Metric::Number(final_mass));
            m.insert(
                "mass_estimate_kg".into(),
                Metric::Number(metrics::mean_between(rec, "payload_est_kg", end - 1.0, end)),
            );
            m.insert(
                "lean_steady_deg".into(),
                Metric::Number(metrics::mean_between(rec, "lean_x", end - 1.0, end).to_degrees()),
            );
        }
    }
}
