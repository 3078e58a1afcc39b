//! The controller exactly as `ballbotd` runs it (the same [`Core`]: the supervisor, the balance
//! and arm controllers, the estimators, the whole-body task), over a plant of the caller's
//! ([`ExternalPlant`]): each [`Controller::step`] hands in the plant's sensor frame and returns
//! the command for the period that starts, ros2_control's read -> update -> write with the
//! caller as the hardware. Operator requests and targets queue for the next step, as the
//! daemon's services hand them to its next tick. Arm joint moves ([`Controller::move_arms`])
//! drive the arm joint references as the scenarios' scripts do (an [`ArmPlan`]).

use ballbot_control::stack::{ArmPlan, StackError};
use ballbot_io::{ActuatorCommand, ExternalPlant, SensorFrame};
use ballbot_model::ballbot::Variant;

use crate::config::Config;
use crate::daemon::core::{variant, Core, CoreError, EeTarget, Record, Target, TickInputs};
use crate::supervisor::Request;

pub struct Controller {
    core: Core<ExternalPlant>,
    inputs: TickInputs,
    variant: Variant,
    period: f64,
    /// The arm joint moves queued by `move_arms`, sampled every step once there is one.
    arm_plan: Option<ArmPlan>,
    /// Time of the next step (s): the executive's.
    next_t: f64,
}

impl Controller {
    /// The daemon's controller for `config` (its `[control]`, `[supervisor]`, `[sim] variant`
    /// and `[plan]`), at the config's control period.
    pub fn new(config: &Config) -> Result<Controller, CoreError> {
        Ok(Controller {
            core: Core::new(config, ExternalPlant::new(config.period()))?,
            inputs: TickInputs::default(),
            variant: variant(config),
            period: config.period(),
            arm_plan: None,
            next_t: 0.0,
        })
    }

    /// Queue a minimum-jerk move of every arm joint to `q` (rad, both arms, left arm first)
    /// lasting `duration` s from `at` (the controller's time, s; `None`: the next step), after
    /// the moves queued before: the scenarios' arm script ([`ArmPlan`], which starts from the
    /// arms' zero pose, where the arm references start). Refused if `q` has not one value per
    /// arm joint, if the move would start before the last queued one ends, or if it would ask
    /// more of a joint than its velocity limit or the plan's acceleration limit, or while a
    /// whole-body task (`plan.task`) drives the arms. From the first move on, every step sets
    /// the arm joint references from the plan, before the tick, as the scenarios' scripts do.
    pub fn move_arms(&mut self, at: Option<f64>, q: &[f64], duration: f64) -> Result<(), StackError> {
        let dof = self.variant.arm_dof();
        if q.len() != 2 * dof || dof > 7 {
            return Err(StackError::Plan {
                reason: format!("move_arms: {} joint angles for {} arm joints", q.len(), 2 * dof),
            });
        }
        let (mut left, mut right) = ([0.0; 7], [0.0; 7]);
        for (k, (l, r)) in left.iter_mut().zip(right.iter_mut()).take(dof).enumerate() {
            *l = q.get(k).copied().unwrap_or(0.0);
            *r = q.get(dof + k).copied().unwrap_or(0.0);
        }
        if self.core.wholebody().is_some() {
            return Err(StackError::Plan {
                reason: "move_arms: the whole-body plan (plan.task) drives the arms".into(),
            });
        }
        let mut plan = match &self.arm_plan {
            Some(p) => p.clone(),
            None => ArmPlan::new(self.variant)?,
        };
        // A refused move leaves the plan as it was (and no plan before the first move).
        plan.arms_to(at.unwrap_or(self.next_t), &left, &right, duration)?;
        self.arm_plan = Some(plan);
        Ok(())
    }

    /// A mode request for the next step (the last one given wins).
    pub fn request(&mut self, request: Request) {
        self.inputs.request = Some(request);
    }

    /// A station target for the next step.
    pub fn set_target(&mut self, target: Target) {
        self.inputs.target = Some(target);
    }

    /// An end-effector target for the next step.
    pub fn set_ee_target(&mut self, ee: EeTarget) {
        self.inputs.ee = Some(ee);
    }

    /// One control period on the plant's `sensors` (`None`: this period's frame was lost):
    /// the tick's record, whose `command` goes to the plant now and whose `input_result`
    /// says why a queued request or target was refused.
    pub fn step(&mut self, sensors: Option<&SensorFrame>) -> Result<Record, CoreError> {
        if let Some(frame) = sensors {
            self.core.transport_mut().offer(frame);
        }
        if let Some(plan) = &self.arm_plan {
            let (q, qd) = plan.sample(self.next_t);
            let r = self.core.stack_mut().references_mut();
            r.arm_q = q;
            r.arm_qd = qd;
        }
        let inputs = std::mem::take(&mut self.inputs);
        let record = self.core.tick(&inputs)?;
        self.next_t = record.tick.saturating_add(1) as f64 * self.period;
        Ok(record)
    }

    /// The command of the last step.
    pub fn command(&self) -> &ActuatorCommand {
        self.core.transport().command()
    }

    /// The supervised core, for what the record does not carry.
    pub fn core(&self) -> &Core<ExternalPlant> {
        &self.core
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::{sim_core, sim_transport};
    use crate::supervisor::Mode;
    use ballbot_io::Transport;

    #[test]
    fn over_the_built_in_simulator_it_commands_bit_for_bit_what_the_daemon_does() {
        let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        let mut daemon = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
        let mut plant = sim_transport(&config).unwrap_or_else(|e| panic!("{e}"));
        let mut controller = Controller::new(&config).unwrap_or_else(|e| panic!("{e}"));
        let target = Target { ball: [0.3, -0.2], yaw: 0.0 };
        for k in 0..3000u64 {
            let inputs = match k {
                0 => TickInputs { request: Some(Request::Balance), ..TickInputs::default() },
                1200 => TickInputs { target: Some(target), ..TickInputs::default() },
                _ => TickInputs::default(),
            };
            if let Some(r) = inputs.request {
                controller.request(r);
            }
            if let Some(t) = inputs.target {
                controller.set_target(t);
            }
            let expected = daemon.tick(&inputs).unwrap_or_else(|e| panic!("{e}"));
            let frame = plant.read().unwrap_or_else(|e| panic!("{e}"));
            let got = controller.step(Some(&frame)).unwrap_or_else(|e| panic!("{e}"));
            plant.write(&got.command).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(got.command, expected.command, "tick {k}");
            assert_eq!((got.mode, got.input_result), (expected.mode, expected.input_result), "tick {k}");
            assert_eq!(*controller.command(), got.command);
        }
        assert_eq!(controller.core().supervisor().mode(), Mode::Balancing);
    }

    #[test]
    fn arm_moves_set_the_arm_references_as_the_scenarios_plans_do() {
        let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        let mut plant = sim_transport(&config).unwrap_or_else(|e| panic!("{e}"));
        let mut controller = Controller::new(&config).unwrap_or_else(|e| panic!("{e}"));
        assert!(controller.move_arms(None, &[0.0; 3], 1.0).is_err(), "3 angles for 14 joints");
        let (mut left, right) = ([0.0; 7], [0.0; 7]);
        left[3] = 1.0;
        let mut q = [0.0; 14];
        q[3] = 1.0;
        assert!(controller.move_arms(Some(0.1), &q, 0.05).is_err(), "too fast");
        controller.move_arms(Some(0.1), &q, 1.0).unwrap_or_else(|e| panic!("{e}"));
        assert!(controller.move_arms(Some(0.5), &[0.0; 14], 1.0).is_err(), "overlaps");
        let mut expected = ArmPlan::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
        expected.arms_to(0.1, &left, &right, 1.0).unwrap_or_else(|e| panic!("{e}"));
        for k in 0..700u64 {
            let frame = plant.read().unwrap_or_else(|e| panic!("{e}"));
            let r = controller.step(Some(&frame)).unwrap_or_else(|e| panic!("{e}"));
            plant.write(&r.command).unwrap_or_else(|e| panic!("{e}"));
            let (q_ref, qd_ref) = expected.sample(k as f64 * config.period());
            let refs = controller.core().stack().references();
            assert_eq!((refs.arm_q, refs.arm_qd), (q_ref, qd_ref), "tick {k}");
        }
        assert_eq!(controller.core().stack().references().arm_q[3], 1.0);
    }

    #[test]
    fn lost_frames_are_the_supervisors_to_judge_and_requests_are_answered() {
        let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        let mut controller = Controller::new(&config).unwrap_or_else(|e| panic!("{e}"));
        controller.request(Request::Reset);
        let r = controller.step(None).unwrap_or_else(|e| panic!("{e}"));
        assert!(!r.received);
        assert!(r.input_result.is_some(), "reset refused: nothing is latched");
        for _ in 1..config.supervisor.max_lost_frames {
            assert!(!controller.step(None).unwrap_or_else(|e| panic!("{e}")).received);
        }
        assert_eq!(controller.core().supervisor().loss_run(), config.supervisor.max_lost_frames);
    }
}
