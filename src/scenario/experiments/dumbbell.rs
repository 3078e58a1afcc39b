//! dumbbell-lift (4.6.1.2, Figs. 4.21-4.22): on legs, the right arm in joint impedance lifts a
//! dumbbell to full extension and turns it at the shoulder, its torques against the actuators'
//! limits (Table 4.3).

use ballbot_sim::{Attachment, Payload, Sim, Variant};

use crate::scenario::metrics::{Metric, Metrics};
use crate::scenario::params::{Params, Spec};
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::{sim_config, stack_config};
use ballbot_control::stack::{ArmPlan, BallbotStack, PayloadSensing};

pub(crate) fn dumbbell_lift_specs() -> Vec<Spec> {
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
    plan: ArmPlan,
    mass: f64,
    effort: [f64; 14],
    peak: [f64; 14],
    tracking_max: f64,
    end: f64,
}

pub(crate) fn dumbbell_lift(p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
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
    let mut plan = ArmPlan::new(variant)?;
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
