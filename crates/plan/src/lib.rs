//! Whole-body centroidal trajectory optimisation and MPC (thesis ch. 6), solved by SQP with
//! clarabel for the QP subproblems and analytic derivatives from `ballbot-model`.

mod error;
pub mod sqp;

pub use error::PlanError;
