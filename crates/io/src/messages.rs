//! Messages between the executive and the robot, fixed-size and `#[repr(C)]` so that they can
//! cross process boundaries unchanged.

/// Arm joints on the robot (two 7-DOF arms; the 2-DOF robot uses the first entries).
pub use ballbot_model::ballbot::MAX_ARM;

/// One reading of every sensor.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensorFrame {
    /// Time the readings were taken (s).
    pub t: f64,
    /// Frame counter.
    pub seq: u64,
    /// IMU lean x, lean y (rad) and yaw (rad); their rates (rad/s).
    pub lean: [f64; 2],
    pub yaw: f64,
    pub rate: [f64; 3],
    /// Drive encoders: ball angles relative to the body (rad, eq. 5.2).
    pub ball_angle: [f64; 2],
    /// Arm joints in use (left arm first).
    pub n_arm: u32,
    pub legs_deployed: u32,
    /// Arm absolute encoders (rad), incremental encoders (rad), joint torques (N m).
    pub arm_position: [f64; MAX_ARM],
    pub arm_position_incremental: [f64; MAX_ARM],
    pub arm_torque: [f64; MAX_ARM],
}

/// Commands for one control period.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ActuatorCommand {
    pub seq: u64,
    /// Drive torques (N m): index 0 moves the ball toward +x, index 1 toward +y.
    pub drive: [f64; 2],
    /// Yaw motor torque (N m).
    pub yaw: f64,
    /// Arm joint torques (N m), left arm first.
    pub arm: [f64; MAX_ARM],
    /// What the legs do (4.6.1: statically stable on the legs).
    pub legs: LegCommand,
}

/// Leg command of one control period.
#[repr(u32)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LegCommand {
    /// Leave the legs as they are.
    #[default]
    Keep = 0,
    /// Put the legs down: the robot stands statically stable.
    Deploy = 1,
    /// Lift the legs: the robot must balance.
    Retract = 2,
}

impl ActuatorCommand {
    /// The command as the simulator's input vector `[drive x, drive y, yaw, arm...]`.
    pub fn write_inputs(&self, n_arm: usize, out: &mut [f64]) {
        if let Some(slot) = out.get_mut(0) {
            *slot = self.drive[0];
        }
        if let Some(slot) = out.get_mut(1) {
            *slot = self.drive[1];
        }
        if let Some(slot) = out.get_mut(2) {
            *slot = self.yaw;
        }
        for (dst, src) in out.iter_mut().skip(3).zip(self.arm.iter().take(n_arm)) {
            *dst = *src;
        }
    }

    /// Every value finite.
    pub fn is_finite(&self) -> bool {
        self.drive.iter().chain(std::iter::once(&self.yaw)).chain(self.arm.iter()).all(|x| x.is_finite())
    }
}
