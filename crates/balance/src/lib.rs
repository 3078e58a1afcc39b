//! Balancing controller of the ballbot (thesis ch. 3, 4.5): the two planar PD-PID cascades
//! (outer PD on ball position -> desired lean, inner PID on lean -> ball torque), the yaw PID,
//! COM-lean compensation `phi_d = phi_m + phi_p + phi_fb` (eq. 3.3, 4.14), lean-rate feedback
//! (eq. 4.20) and the differentially flat navigation planner (3.1.5, 3.2.4).
//!
//! - [`params`]: the planar linear model (crates/sim/DERIVATION.md §7) and its parameters
//!   from a `ballbot_model::Model` at a configuration (the COM-aligned virtual ballbot).
//! - [`design`]: gains by pole placement mapped exactly onto the cascade; closed-loop poles
//!   (continuous and 500 Hz discrete), margins, the `ballbot gains` report.
//! - [`controller`]: [`BalanceController`], the per-tick control law.
//! - [`com_lean`]: `phi_m` from the 3D COM with payload estimates (eq. 4.15-4.19).
//! - [`two_dof`]: the closed forms of the 2-DOF arms (eq. 3.11, 3.13, 3.16, corrected).
//! - [`planner`]: the minimum-crackle flat planner.
//!
//! Controllers are pure: `step(&mut self, input) -> output`, no clocks, threads, I/O,
//! allocation or panics inside; configurations are validated at construction with
//! [`BalanceError`].

pub mod com_lean;
pub mod controller;
pub mod design;
mod error;
pub mod params;
pub mod planner;
pub mod two_dof;

pub use com_lean::{ComLean, ComLeanState, Hand};
pub use controller::{BalanceConfig, BalanceController, BalanceInput, BalanceOutput, BalanceReference};
pub use design::{report, BalanceDesign, DesignSpec, Margins, PlaneGains, PolePair, YawGains};
pub use error::BalanceError;
pub use params::{BallbotParams, PlanarParams};
pub use planner::{FlatPlan, PlanPoint};
pub use two_dof::TwoDofArms;
