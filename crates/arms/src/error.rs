//! Typed errors of the arm controllers' configurations and trajectory requests.

use thiserror::Error;

/// A bad controller configuration or trajectory request. Each variant names the field.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ArmsError {
    #[error("`{field}`[{index}] = {value} must be finite and non-negative")]
    Negative { field: &'static str, index: usize, value: f64 },
    #[error("`{field}` = {value} must be finite and positive")]
    NotPositive { field: &'static str, value: f64 },
    #[error("`{field}`[{index}] = {value} is not a finite number")]
    NotFinite { field: &'static str, index: usize, value: f64 },
    #[error("`{field}`[{index}] = {value}: {reason}")]
    OutOfRange { field: &'static str, index: usize, value: f64, reason: &'static str },
    #[error("the model has no {what} `{name}`")]
    UnknownName { what: &'static str, name: String },
    #[error("arm `{arm}`: expected {expected} joints, the model has {found}")]
    ArmDof { arm: &'static str, expected: usize, found: usize },
    #[error("trajectory: {count} waypoints exceed the capacity of {capacity}")]
    TooManyWaypoints { count: usize, capacity: usize },
    #[error("quaternion norm {norm} is not 1 (within 1e-6)")]
    NonUnitQuaternion { norm: f64 },
    #[error("target {distance:.3} m from the shoulder is out of the arm's reach of {reach:.3} m")]
    TargetOutOfReach { distance: f64, reach: f64 },
    #[error("the move would peak at a hand {quantity} of {peak:.3} {unit}, beyond the {limit} {unit} a hand may move")]
    MoveTooFast { quantity: &'static str, peak: f64, limit: f64, unit: &'static str },
    #[error("a force target needs the force or compliance law; the controller runs the motion law")]
    ForceTargetInMotionMode,
    #[error("model error in `{field}`: {source}")]
    Model {
        field: &'static str,
        #[source]
        source: ballbot_model::ModelError,
    },
}

pub(crate) fn check_vector<const N: usize>(
    field: &'static str,
    v: &nalgebra::SVector<f64, N>,
    non_negative: bool,
) -> Result<(), ArmsError> {
    for (index, &value) in v.iter().enumerate() {
        if !value.is_finite() {
            return Err(ArmsError::NotFinite { field, index, value });
        }
        if non_negative && value < 0.0 {
            return Err(ArmsError::Negative { field, index, value });
        }
    }
    Ok(())
}

pub(crate) fn positive(field: &'static str, value: f64) -> Result<f64, ArmsError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ArmsError::NotPositive { field, value })
    }
}
