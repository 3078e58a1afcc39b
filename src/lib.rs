//! Executive of the ballbot controller: the deterministic multi-rate scheduler, the supervisor
//! state machine, configuration, and the command-line front ends (`ballbot`, `ballbotd`).

pub mod cli;
pub mod config;
pub mod controller;
pub mod daemon;

pub mod executive;
pub mod messages;
pub mod scenario;
pub mod supervisor;
