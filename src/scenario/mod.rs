//! The scenario runner: the thesis experiments as named scenarios run on the simulator through
//! the executive (`ballbot scenario list | run NAME`, `ballbot.scenario.run` in Python).
//! Each scenario declares typed parameters (every one an override), scripts its references
//! and disturbances in time, and reports JSON metrics; it can write an MCAP log of every tick
//! and a PNG laid out as the thesis figures.
//!
//! The modules form a DAG: the [`registry`] of scenarios on top; the runner over it; the
//! experiments (`experiments/`, one per experiment or thesis section) under the registry,
//! each on the common setup (`setup`), the script types ([`script`]), and the parameters,
//! metrics and recorder.

mod experiments;
pub mod metrics;
pub mod params;
pub mod plot;
pub mod record;
pub mod registry;
mod runner;
pub mod script;
mod setup;
pub mod sweep;

pub use metrics::{Metric, Metrics};
pub use params::{ParamError, Params, Spec, Value};
pub use record::Recorder;
pub use registry::{find, Definition, CATALOG};
pub use runner::{run, run_observed, Outcome, RunOptions};
pub use script::{Build, ScenarioError, Script, Setup};
