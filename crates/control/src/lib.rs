//! The running controller of the CMU ballbot: the one stack that the daemon, the scenario
//! runner and the Python bindings run. It composes the library parts (estimation, balance,
//! arms with the joint-limit safety check) and holds no algorithm of its own: each tick passes
//! typed values along sensing -> estimation -> balance -> arms -> command.

mod error;
mod joints;
pub mod stack;
pub mod taskspace;

pub use error::StackError;
pub use joints::{SAFETY_MARGIN, SAFETY_STIFFNESS_PER_KP};
pub use stack::{ArmPlan, BallbotStack, PayloadSensing, References, StackConfig};
pub use taskspace::{ArmMode, TaskSpaceArms, TaskSpaceArmsConfig, WrenchSource};

use ballbot_io::{ActuatorCommand, SensorFrame};

/// The controllers an executive schedules, in ros2_control's read -> update -> write order.
/// Each call is one pure step: no clocks, I/O or allocation. Every rate group is given its
/// own period, so no controller assumes the schedule.
pub trait ControlStack {
    /// Update the estimates from this tick's sensor frame.
    fn estimate(&mut self, frame: &SensorFrame, t: f64);
    /// Balancing (drive, yaw) at the base rate, `period` seconds apart: writes `drive` and `yaw`.
    fn balance(&mut self, t: f64, period: f64, command: &mut ActuatorCommand);
    /// The arms at the arm rate, `period` seconds apart: writes `arm` (held between arm ticks).
    fn arms(&mut self, t: f64, period: f64, command: &mut ActuatorCommand);
}
