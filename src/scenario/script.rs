//! What a scenario is to the runner: the [`Setup`] it builds (simulator, stack, duration), the
//! [`Script`] it runs before each tick, and the [`ScenarioError`] of either.

use ballbot_io::LogError;
use ballbot_sim::{Sim, SimError};
use thiserror::Error;

use super::metrics::Metrics;
use super::params::{ParamError, Params};
use super::record::Recorder;
use crate::executive::{ExecError, Schedule};
use ballbot_control::stack::{BallbotStack, StackError};

/// Why a scenario could not be built or run.
#[derive(Debug, Error)]
pub enum ScenarioError {
    #[error("unknown scenario `{name}`; scenarios: {}", valid.join(", "))]
    UnknownScenario { name: String, valid: Vec<String> },
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    #[error("executive: {0}")]
    Exec(#[from] ExecError),
    #[error("controllers: {0}")]
    Stack(#[from] StackError),
    #[error("plan: {0}")]
    Plan(#[from] ballbot_plan::PlanError),
    #[error("log: {0}")]
    Log(#[from] LogError),
    #[error("plot {path}: {reason}")]
    Plot { path: String, reason: String },
    #[error("stopped by its progress observer at t = {t:.3} s")]
    Interrupted { t: f64 },
}

/// What a scenario sets up before the loop.
pub struct Setup {
    pub sim: Sim,
    pub stack: BallbotStack,
    /// Simulated time (s).
    pub duration: f64,
    /// Ball error after this time counts as steady state.
    pub steady_from: f64,
}

/// The scenario's part of every tick: references and disturbances in time.
pub trait Script {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError>;
    /// Scenario-specific metrics, once the run is over.
    fn finish(&self, _rec: &Recorder, _metrics: &mut Metrics) {}
    /// The hands' position errors against their references this tick (left, right; m),
    /// recorded as `hand_err_left`, `hand_err_right` and drawn in the plot; `None`: the
    /// scenario has no hand references.
    fn hand_errors(&self) -> Option<[f64; 2]> {
        None
    }
}

/// What builds a scenario from its parameters, for the executive's `schedule` the runner runs
/// it at: its setup and its script.
pub type Build = fn(&Params, &Schedule) -> Result<(Setup, Box<dyn Script>), ScenarioError>;
