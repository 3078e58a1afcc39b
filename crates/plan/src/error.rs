//! Typed errors of the planner: bad tasks (rejected before any solve), and solves that fail.
//! The errors a real-time MPC step can meet (a non-finite state or iterate, a failed QP, a
//! failed line search) carry no heap data, so that a failed step allocates nothing.

use thiserror::Error;

#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    #[error("the horizon must have at least one knot (N = 0)")]
    HorizonZero,
    #[error("the MPC horizon is {n} knots; at most {max}")]
    HorizonTooLong { n: usize, max: usize },
    #[error("the plan's horizon is {n} knots; at most {max} (a solve's time and memory grow with it)")]
    PlanHorizonTooLong { n: usize, max: usize },
    #[error("time step dt = {dt} must be finite and positive")]
    InvalidTimeStep { dt: f64 },
    #[error("`{field}` is not a finite number")]
    NonFinite { field: String },
    #[error("`initial state[{index}]` is not a finite number")]
    NonFiniteInitialState { index: usize },
    #[error("`iterate[{index}]` is not a finite number")]
    NonFiniteIterate { index: usize },
    #[error("weight `{term}` = {value} is negative")]
    NegativeWeight { term: String, value: f64 },
    #[error("contradictory weights: {reason}")]
    ContradictoryWeights { reason: String },
    #[error("target `{target}` is unreachable: {reason}")]
    Unreachable { target: String, reason: String },
    #[error("limits of `{coordinate}`: {reason}")]
    InvalidLimits { coordinate: String, reason: String },
    #[error("initial state: `{coordinate}` = {value} is outside its limits [{lower}, {upper}]")]
    InitialOutsideLimits { coordinate: String, value: f64, lower: f64, upper: f64 },
    #[error("`{what}` has length {got}, expected {expected}")]
    Dimension { what: &'static str, expected: usize, got: usize },
    #[error("task file: {reason}")]
    Parse { reason: String },
    #[error("unknown frame `{name}`")]
    UnknownFrame { name: String },
    #[error("model: {0}")]
    Model(#[from] ballbot_model::ModelError),
    #[error("QP subproblem failed: {reason}")]
    Qp { reason: String },
    #[error("QP subproblem failed: QP status {status:?} after {iterations} iterations")]
    QpStatus { status: clarabel::solver::SolverStatus, iterations: u32 },
    #[error("line search failed at SQP iteration {iteration} (merit {merit:.6e}, slope {slope:.3e}, violation {violation:.3e})")]
    LineSearch { iteration: usize, merit: f64, slope: f64, violation: f64 },
    #[error(
        "SQP did not converge in {iterations} iterations (stationarity {stationarity:.3e}, violation {violation:.3e})"
    )]
    NotConverged { iterations: usize, stationarity: f64, violation: f64 },
}
