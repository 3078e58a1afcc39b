//! The controller exactly as `ballbotd` runs it (the same [`Core`]: the supervisor, the balance
//! and arm controllers, the estimators, the whole-body task), over a plant of the caller's
//! ([`ExternalPlant`]): each [`Controller::step`] hands in the plant's sensor frame and returns
//! the command for the period that starts, ros2_control's read -> update -> write with the
//! caller as the hardware. Operator requests and targets queue for the next step, as the
//! daemon's services hand them to its next tick.

use ballbot_io::{ActuatorCommand, ExternalPlant, SensorFrame};

use crate::config::Config;
use crate::daemon::core::{Core, CoreError, EeTarget, Record, Target, TickInputs};
use crate::supervisor::Request;

pub struct Controller {
    core: Core<ExternalPlant>,
    inputs: TickInputs,
}

impl Controller {
    /// The daemon's controller for `config` (its `[control]`, `[supervisor]`, `[sim] variant`
    /// and `[plan]`), at the config's control period.
    pub fn new(config: &Config) -> Result<Controller, CoreError> {
        Ok(Controller { core: Core::new(config, ExternalPlant::new(config.period()))?, inputs: TickInputs::default() })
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
        let inputs = std::mem::take(&mut self.inputs);
        self.core.tick(&inputs)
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
