//! Simulator of the CMU ballbot, built on `ballbot-model`: 3D dynamics of the ball rolling
//! without slip, body lean and yaw and both arms (`plant`), actuators with limits, current-loop
//! lag and friction (`actuators`), sensors with seeded noise, bias, quantisation and latency
//! (`sensors`), payloads (`payload`), pushes, legs and events scripted in time (`events`),
//! fall detection, and props with their contact physics (`props`). The physics is derived in `DERIVATION.md`.

pub mod actuators;
mod error;
pub mod events;
pub mod model_error;
pub mod payload;
pub mod plant;
pub mod props;
pub mod sensors;
mod sim;
mod sim_transport;

pub use error::SimError;
pub use events::{Action, Event};
pub use model_error::ModelError;
pub use payload::{Attachment, Payload};
pub use plant::{Plant, Variant};
pub use props::{BoxContact, FreeObject};
pub use sensors::{SensorConfig, Sensors};
pub use sim::{ActuatorConfig, Integrator, Sim, SimConfig, SimState, MAX_NU};
pub use sim_transport::SimTransport;
