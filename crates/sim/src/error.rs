//! Typed errors of the simulator. A rejected call leaves the state untouched.

use ballbot_model::ModelError;
use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    #[error("robot model: {0}")]
    Model(#[from] ModelError),
    #[error("input `{argument}` has length {got}, expected {expected}")]
    InputLength { argument: &'static str, expected: usize, got: usize },
    #[error("input `{argument}`[{index}] is not finite ({value})")]
    NonFiniteInput { argument: &'static str, index: usize, value: f64 },
    #[error("the robot fell at t = {t:.3} s; reset before stepping again")]
    Fallen { t: f64 },
    #[error("no frame named `{name}`")]
    UnknownFrame { name: String },
    #[error("payload: {reason}")]
    InvalidPayload { reason: String },
    #[error("configuration `{field}`: {reason}")]
    InvalidConfig { field: &'static str, reason: String },
    #[error("at most {capacity} pushes can be active at once")]
    TooManyPushes { capacity: usize },
    #[error("event at t = {t}: {reason}")]
    InvalidEvent { t: f64, reason: String },
}
