//! wrench-estimate (4.6.1.1, Fig. 4.20): on legs, six masses held in turn in the right hand,
//! weighed from the hand wrench the residual observer estimates (4.4.3, eq. 4.21).

use ballbot_arms::Arm;
use ballbot_model::Model;
use ballbot_sim::{Attachment, Payload, Sim, Variant};

use crate::executive::Schedule;
use crate::scenario::metrics::{Metric, Metrics};
use crate::scenario::params::{Params, Spec};
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::hands::{
    hands_forward, hold_hands_from, robot, task_config, torque_feedback_spec, torque_integral_spec, ts,
};
use ballbot_control::stack::{BallbotStack, PayloadSensing, StackError};
use ballbot_control::taskspace::WrenchSource;

pub(crate) fn wrench_estimate_specs() -> Vec<Spec> {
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

pub(crate) fn wrench_estimate(p: &Params, schedule: &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let q = hands_forward(0.3, 1.4, 0.1);
    let source = if p.flag("floating_observer") { WrenchSource::FloatingBase } else { WrenchSource::FixedBase };
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).map_err(StackError::from)?;
    // Both hands held in task space (Table 5.2 gains, with a damped posture: the thesis's
    // K_qa,d = 0.01 leaves the null space undamped, and a moving arm is weighed worse): the
    // joint PD of the balancing stack, sized on the straight arm's inertia, is too stiff for
    // the bent arm's lighter shoulder.
    let mut configs = [
        Some(task_config(&model, Arm::Left, 2, &q, schedule)?),
        Some(task_config(&model, Arm::Right, 2, &q, schedule)?),
    ];
    for c in configs.iter_mut().flatten() {
        c.null_kp = nalgebra::SVector::from_element(p.real("null_kp"));
        c.null_kd = nalgebra::SVector::from_element(p.real("null_kd"));
    }
    let (sim, stack) = robot(p, &q, true, configs, PayloadSensing::HandWrench, source, schedule)?;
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
