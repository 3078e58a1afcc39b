//! Typed errors of the estimators' configurations and of the offline fitting routine.

use thiserror::Error;

/// A bad estimator configuration or fitting input. Each variant names the field.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EstimationError {
    #[error("config field `{field}` = {value} must be finite and positive")]
    NotPositive { field: &'static str, value: f64 },
    #[error("config field `{field}` = {value} must be finite and non-negative")]
    Negative { field: &'static str, value: f64 },
    #[error("config field `{field}` = {value} is not a finite number")]
    NotFinite { field: &'static str, value: f64 },
    #[error("config field `{field}` = {value}: {reason}")]
    OutOfRange { field: &'static str, value: f64, reason: &'static str },
    #[error("the model has no joint or frame `{name}` (config field `{field}`)")]
    UnknownName { field: &'static str, name: String },
    #[error("model error in `{field}`: {source}")]
    Model {
        field: &'static str,
        #[source]
        source: ballbot_model::ModelError,
    },
    #[error("`{argument}` has {got} entries, {expected} expected")]
    Dimension { argument: &'static str, expected: usize, got: usize },
    #[error("calibration data: {reason}")]
    Fit { reason: String },
}

/// `Ok(value)` if `value` is finite and positive, else `NotPositive` naming `field`.
pub(crate) fn positive(field: &'static str, value: f64) -> Result<f64, EstimationError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(EstimationError::NotPositive { field, value })
    }
}

/// `Ok(value)` if `value` is finite and non-negative, else `Negative` naming `field`.
pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<f64, EstimationError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(EstimationError::Negative { field, value })
    }
}

/// `Ok(value)` if `value` is finite, else `NotFinite` naming `field`.
pub(crate) fn finite(field: &'static str, value: f64) -> Result<f64, EstimationError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(EstimationError::NotFinite { field, value })
    }
}
