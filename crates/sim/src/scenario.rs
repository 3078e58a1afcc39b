//! A scenario as data: the simulator configuration, the initial state, the events and the
//! duration. The controller crates run their controllers against it.

use crate::error::SimError;
use crate::events::Event;
use crate::sim::{Sim, SimConfig};

#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    pub name: String,
    pub config: SimConfig,
    pub initial_q: Option<Vec<f64>>,
    pub initial_v: Option<Vec<f64>>,
    pub events: Vec<Event>,
    /// Simulated time (s).
    pub duration: f64,
}

impl Scenario {
    pub fn new(name: impl Into<String>, config: SimConfig, duration: f64) -> Scenario {
        Scenario { name: name.into(), config, initial_q: None, initial_v: None, events: Vec::new(), duration }
    }

    /// A simulator set to the scenario's start with its events scheduled.
    pub fn sim(&self) -> Result<Sim, SimError> {
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(SimError::InvalidConfig {
                field: "duration",
                reason: format!("{} must be positive", self.duration),
            });
        }
        let mut sim = Sim::new(self.config.clone())?;
        for e in &self.events {
            sim.schedule(e.clone())?;
        }
        sim.reset(self.initial_q.as_deref(), self.initial_v.as_deref())?;
        Ok(sim)
    }

    /// Number of simulator steps the scenario lasts.
    pub fn steps(&self) -> u64 {
        (self.duration / self.config.dt).round() as u64
    }
}
