//! The in-process simulator behind the `Transport` trait: each `write` holds the command for
//! one control period and advances the simulator by as many steps as the period spans.

use ballbot_io::{ActuatorCommand, LegCommand, SensorFrame, Transport, TransportError, MAX_ARM};

use crate::error::SimError;
use crate::sim::{Sim, MAX_NU};

pub struct SimTransport {
    sim: Sim,
    steps_per_period: usize,
    seq: u64,
    inputs: [f64; MAX_NU],
}

impl SimTransport {
    /// Drive `sim` at `period` seconds per control tick (a whole number of simulator steps).
    pub fn new(sim: Sim, period: f64) -> Result<SimTransport, SimError> {
        let ratio = period / sim.dt();
        let steps = ratio.round();
        if !(steps >= 1.0 && (ratio - steps).abs() < 1e-9) {
            return Err(SimError::InvalidConfig {
                field: "control period",
                reason: format!("{period} s is not a whole number of {} s simulator steps", sim.dt()),
            });
        }
        Ok(SimTransport { sim, steps_per_period: steps as usize, seq: 0, inputs: [0.0; MAX_NU] })
    }

    pub fn sim(&self) -> &Sim {
        &self.sim
    }
    /// The simulator, for scripted disturbances (scenarios); the executive never calls it.
    pub fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }
}

fn to_transport_error(e: SimError) -> TransportError {
    match e {
        SimError::Fallen { t } => TransportError::Fallen { t },
        other => TransportError::Rejected { reason: other.to_string() },
    }
}

impl Transport for SimTransport {
    fn read(&mut self) -> Result<SensorFrame, TransportError> {
        let s = self.sim.sensors();
        let n = s.n_arm.min(MAX_ARM);
        let mut frame = SensorFrame {
            t: s.t,
            seq: self.seq,
            lean: s.lean,
            yaw: s.yaw,
            rate: s.rate,
            ball_angle: s.ball_angle,
            n_arm: n as u32,
            legs_deployed: u32::from(self.sim.state().legs_deployed),
            ..SensorFrame::default()
        };
        frame.arm_position[..n].copy_from_slice(&s.arm_position[..n]);
        frame.arm_position_incremental[..n].copy_from_slice(&s.arm_position_incremental[..n]);
        frame.arm_torque[..n].copy_from_slice(&s.arm_torque[..n]);
        Ok(frame)
    }

    fn write(&mut self, command: &ActuatorCommand) -> Result<(), TransportError> {
        if !command.is_finite() {
            return Err(TransportError::Rejected { reason: "non-finite command".into() });
        }
        let nu = self.sim.nu();
        let n_arm = nu.saturating_sub(3);
        command.write_inputs(n_arm, &mut self.inputs[..nu]);
        match command.legs {
            LegCommand::Deploy if !self.sim.state().legs_deployed => self.sim.deploy_legs(),
            LegCommand::Retract if self.sim.state().legs_deployed => self.sim.retract_legs(),
            _ => {}
        }
        for _ in 0..self.steps_per_period {
            self.sim.step(&self.inputs[..nu]).map_err(to_transport_error)?;
        }
        self.seq += 1;
        Ok(())
    }

    fn period(&self) -> f64 {
        self.sim.dt() * self.steps_per_period as f64
    }
}
