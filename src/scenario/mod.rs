//! The scenario runner: the thesis experiments as named scenarios run on the simulator through
//! the executive (`ballbot scenario list | run NAME`, `ballbot.scenario.run` in Python).
//! Each scenario declares typed parameters (every one an override), scripts its references
//! and disturbances in time, and reports JSON metrics; it can write an MCAP log of every tick
//! and a PNG laid out as the thesis figures.

pub mod catalog;
pub mod manipulation;
pub mod metrics;
pub mod params;
pub mod plot;
pub mod record;
mod runner;
pub mod wholebody;

pub use ballbot_control::{stack, taskspace};
pub use catalog::{find, Definition, CATALOG};
pub use metrics::{Metric, Metrics};
pub use params::{ParamError, Params, Spec, Value};
pub use record::Recorder;
pub use runner::{run, Outcome, RunOptions, ScenarioError};
