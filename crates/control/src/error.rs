//! Why the running controller could not be built or configured.

use ballbot_balance::BalanceError;
use ballbot_estimation::EstimationError;
use ballbot_model::ballbot::Arm;
use ballbot_model::ModelError;
use thiserror::Error;

/// Why a [`crate::BallbotStack`] or its task-space layer was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StackError {
    #[error("balance: {0}")]
    Balance(#[from] BalanceError),
    #[error("model: {0}")]
    Model(#[from] ModelError),
    #[error("estimation: {0}")]
    Estimation(#[from] EstimationError),
    #[error("arm plan: {reason}")]
    Plan { reason: String },
    /// A joint move whose peak velocity is beyond its joint's maximum velocity (Table 4.3).
    #[error("arm plan: the move of {side}_j{joint} peaks at {peak:.3} rad/s, beyond the joint's {limit:.3} rad/s", side = arm.prefix())]
    JointTooFast { arm: Arm, joint: u8, peak: f64, limit: f64 },
    /// A joint move whose peak acceleration is beyond `stack::MAX_JOINT_ACCELERATION`.
    #[error("arm plan: the move of {side}_j{joint} peaks at {peak:.3} rad/s^2, beyond the joints' {limit} rad/s^2", side = arm.prefix())]
    JointAccelerationTooHigh { arm: Arm, joint: u8, peak: f64, limit: f64 },
    #[error("the arm joint-space inertia is not positive definite at a gain design pose")]
    ArmInertia,
    #[error("arm joint controller: {0}")]
    Arms(#[from] ballbot_arms::ArmsError),
    #[error("the task-space controllers run at {configured} s, the arm loop at {scheduled} s")]
    ArmPeriod { configured: f64, scheduled: f64 },
}
