//! `ballbotd`, the controller daemon (SPEC.md §4 executive, §7, §9): the supervised executive
//! over a transport, paced by a clock, logging every tick off the control thread.

pub mod authority;
pub mod bridge;
pub mod core;
pub mod live;
pub mod log;
pub mod marker;
pub mod notify;
pub mod replay;
pub mod rt;
pub mod run;
pub mod wholebody;

use ballbot_sim::SimTransport;
use ballbot_sim::{Sim, SimConfig};

use self::core::{variant, Core, CoreError};
use crate::config::Config;

/// The built-in simulator as the config describes it, standing on its legs.
pub fn sim_transport(config: &Config) -> Result<SimTransport, CoreError> {
    let mut sc = SimConfig::new(variant(config));
    sc.seed = config.sim.seed;
    sc.sensors.noise = config.sim.noise;
    sc.model_error = config.sim.model_error.model_error();
    let mut sim = Sim::new(sc).map_err(|e| CoreError::Plant(e.to_string()))?;
    sim.deploy_legs();
    SimTransport::new(sim, config.period()).map_err(|e| CoreError::Plant(e.to_string()))
}

/// The core on the built-in simulator.
pub fn sim_core(config: &Config) -> Result<Core<SimTransport>, CoreError> {
    Core::new(config, sim_transport(config)?)
}
