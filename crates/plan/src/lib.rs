//! Whole-body centroidal trajectory optimisation and MPC (thesis ch. 6), solved by SQP with
//! clarabel for the QP subproblems and analytic derivatives from `ballbot-model`.
//!
//! - [`task`]: the task (cost 6.8 weights, targets, payloads, limits), validated up front;
//! - [`nlp`]: the transcription of 6.3.1 on the configurations alone (the collocation
//!   equalities eliminate velocities, accelerations, momentum, contact force and COM);
//! - [`sqp`]: Gauss-Newton SQP, clarabel QPs, l1 merit line search, KKT report;
//! - [`planner`]: the offline plan;
//! - [`mpc`]: the short-horizon MPC around it (6.3.2);
//! - [`follow`]: the lean feed-forward of a plan, read along its knots;
//! - [`experiments`]: the tasks of the experiments of 6.4.

mod error;
pub mod experiments;
pub mod follow;
pub mod mpc;
pub mod nlp;
pub mod planner;
pub mod sqp;
pub mod task;

pub use error::PlanError;
pub use follow::{along, virtual_lean};
pub use mpc::{Mpc, MpcConfig, MpcStep};
pub use planner::{model_with_payloads, KnotState, Plan, Planner};
pub use task::{EeTarget, Limits, Targets, Task, Weights, MAX_PLAN_HORIZON};
