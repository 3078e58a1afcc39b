//! A plant outside the controller's process or crates (MuJoCo, a Python model, a test rig)
//! behind the same [`Transport`] as the simulator and the motor drivers: the plant's sensor
//! frame is handed in before each tick and the tick's command taken out after it.

use crate::messages::{ActuatorCommand, SensorFrame};
use crate::{Transport, TransportError};

/// The external plant's side of the link: one frame in, one command out, per period.
#[derive(Clone, Debug)]
pub struct ExternalPlant {
    frame: Option<SensorFrame>,
    command: ActuatorCommand,
    period: f64,
    seq: u64,
}

impl ExternalPlant {
    /// A plant driven at `period` (s).
    pub fn new(period: f64) -> ExternalPlant {
        ExternalPlant { frame: None, command: ActuatorCommand::default(), period, seq: 0 }
    }

    /// The plant's sensors for the next tick; without one the tick's frame is lost.
    pub fn offer(&mut self, frame: &SensorFrame) {
        self.seq += 1;
        self.frame = Some(SensorFrame { seq: self.seq, ..*frame });
    }

    /// The command of the last tick, for the period that starts now.
    pub fn command(&self) -> &ActuatorCommand {
        &self.command
    }
}

impl Transport for ExternalPlant {
    fn read(&mut self) -> Result<SensorFrame, TransportError> {
        self.frame.take().ok_or(TransportError::Timeout)
    }

    fn write(&mut self, command: &ActuatorCommand) -> Result<(), TransportError> {
        self.command = *command;
        Ok(())
    }

    fn period(&self) -> f64 {
        self.period
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_is_read_once_and_the_command_kept_until_the_next() {
        let mut p = ExternalPlant::new(0.002);
        assert_eq!(p.read(), Err(TransportError::Timeout), "nothing offered: a lost frame");
        p.offer(&SensorFrame { t: 1.0, lean: [0.1, 0.0], ..SensorFrame::default() });
        let f = p.read().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((f.t, f.lean, f.seq), (1.0, [0.1, 0.0], 1));
        assert_eq!(p.read(), Err(TransportError::Timeout), "read once");
        let c = ActuatorCommand { drive: [1.0, 2.0], ..ActuatorCommand::default() };
        assert!(p.write(&c).is_ok());
        assert_eq!(p.command().drive, [1.0, 2.0]);
        assert_eq!(p.period(), 0.002);
    }
}
