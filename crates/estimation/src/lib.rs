//! State and contact estimation (thesis 3.2.3.1, 4.4.3): payload mass of the 2-DOF arms from
//! the series-elastic shoulder joints (eqs. 3.12-3.15, with the lever arm relative to gravity
//! derived in [`mass`]), the quadratic calibration map of eq. 3.17 and its least-squares fit,
//! filtered joint velocities from encoder differences and a moving-average filter; the residual
//! momentum observers per arm and for the whole floating-base model (eq. 4.12, standard form)
//! with the end-effector wrench (eq. 4.13) and payload mass (eq. 4.21) from them; the ball
//! position and velocity from the drive encoders and the IMU (eq. 5.2, [`odometry`]).
//!
//! Every estimator is a struct with its configuration and state and a `step(&mut self,
//! input) -> output` that does no I/O, no allocation and cannot panic; configurations are
//! validated at construction with errors that name the field. The calibration fit is offline
//! and allocates.

pub mod calibration;
mod error;
pub mod filter;
pub mod mass;
pub mod observer;
pub mod odometry;
pub mod wrench;

pub use calibration::{
    fit_quadratic, CalibratedMassConfig, CalibratedMassEstimator, CalibratedMassInput, CalibrationSample, FitReport,
    QuadraticMassModel,
};
pub use error::EstimationError;
pub use filter::{LowPass1, LowPass2, MovingAverage, VelocityEstimator, VelocityEstimatorConfig, VelocityFilterKind};
pub use mass::{
    jacobian_column, lever_arm, lever_arm_3d, mass_from_deflection, mass_from_torque, sea_torque, up_in_body, Arm,
    ArmReading, MassEstimate, MassFilter, ModelMassConfig, ModelMassEstimator, ModelMassInput, PayloadSite,
    SeaMassConfig, SeaMassEstimator, SeaMassInput, SiteMassConfig, SiteMassEstimator, SiteMassInput,
};
pub use observer::{arm_first, drive_generalised_forces, ResidualInput, ResidualObserver, RigidBodyTerms};
pub use odometry::{BallOdometry, BallState, OdometryConfig, OdometryInput};
pub use wrench::{payload_mass, WrenchEstimate, WrenchEstimator};
