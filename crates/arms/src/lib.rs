//! Arm controllers (thesis 4.1, 4.4, ch. 5). First part: joint torque-compliant control with
//! gravity compensation and torque feedback (4.4.1, eq. 4.1, Fig. 4.15), the "safety check"
//! unidirectional stiffening PD at the joint limits (4.4.1), and minimum-jerk joint
//! trajectories with waypoints, holds and re-planning for the scenario arm motions.
//!
//! Controllers are structs with their configuration and state and a `step(&mut self, input)
//! -> output` that does no I/O, no allocation and cannot panic; configurations are validated
//! at construction with errors that name the field. Arms of any number of joints `N` (7 for
//! the ch. 4 arms, 2 for the ch. 3 arms) use fixed-size `SVector<f64, N>`.
//!
//! Task space (ch. 5, 4.4.2): floating-base task-space impedance of each arm on the whole
//! 19-DOF model with motion, force and compliance laws and the dynamically consistent
//! null-space projection, ball position method 2 ([`taskspace`]); minimum-jerk pose splines
//! with slerp orientation and the dual-arm object frame ([`pose`]); fixed-base task-space
//! admittance ([`admittance`]).

pub mod admittance;
mod error;
pub mod impedance;
pub mod mass_factor;
pub mod pose;
pub mod safety;
pub mod taskspace;
pub mod trajectory;

pub use admittance::{Admittance, AdmittanceConfig, AdmittanceOutput};
pub use error::ArmsError;
pub use impedance::{
    Arm, InertiaSchedule, JointImpedance, JointImpedanceConfig, JointImpedanceInput, JointImpedanceOutput,
};
pub use mass_factor::MassFactor;
pub use pose::{
    orientation_error, pose_error, pose_move_duration, rotation_angle, ObjectFrame, Pose, PoseSample, PoseSpline,
};
pub use safety::{SafetyCheck, SafetyConfig, SafetyOutput};
pub use taskspace::{
    first_coordinate, BallIntegration, EndEffectorState, TaskLaw, TaskSpaceConfig, TaskSpaceImpedance, TaskSpaceInput,
    TaskSpaceOutput, TaskStatus, MAX_HAND_ACCELERATION, MAX_HAND_ANGULAR_ACCELERATION, MAX_HAND_RATE, MAX_HAND_SPEED,
};
pub use trajectory::{
    min_jerk_duration, min_jerk_profile, JointSample, JointTrajectory, MinJerkProfile, Quintic, Waypoint,
};
