//! Input/output of the controller: the [`Transport`] between the executive and the robot
//! (the motor drivers, or the simulator, which implements it in `ballbot-sim`: the executive cannot tell them apart), and the
//! message types that cross it, the UDP driver protocol (`PROTOCOL.md`) and the MCAP log.

pub mod auth;
mod frames;
mod mcap_log;
pub mod mcap_scan;
mod messages;
pub mod plant;
pub mod sequence;
pub mod services;
pub mod udp;

pub use mcap_log::{Channel, Chunking, LogClock, LogError, LogOptions, McapLog, Schema};
pub use messages::{ActuatorCommand, LegCommand, SensorFrame, MAX_ARM};
pub use plant::ExternalPlant;
pub use udp::UdpTransport;

use thiserror::Error;

/// Why a read or a write failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TransportError {
    #[error("no sensor data within the deadline")]
    Timeout,
    #[error("the robot is gone: {reason}")]
    Disconnected { reason: String },
    #[error("command rejected: {reason}")]
    Rejected { reason: String },
    #[error("the robot fell at t = {t:.3} s")]
    Fallen { t: f64 },
}

/// The robot as the executive sees it: read the sensors, write the actuator commands
/// (ros2_control's read -> update -> write). One `write` ends a control period.
pub trait Transport {
    /// Latest sensor frame.
    fn read(&mut self) -> Result<SensorFrame, TransportError>;
    /// Send the commands for the period that starts now.
    fn write(&mut self, command: &ActuatorCommand) -> Result<(), TransportError>;
    /// Control period the transport is driven at (s).
    fn period(&self) -> f64;
    /// Counters of the link since it opened (an in-process link loses nothing).
    fn link(&self) -> LinkStats {
        LinkStats::default()
    }
    /// The same counters per driver board (none for an in-process link).
    fn drivers(&self) -> DriverLinks {
        DriverLinks::default()
    }
}

/// Driver boards one link holds (protocol v3 ids 0..16): the base and 14 joint boards fit.
pub const MAX_DRIVERS: usize = 16;

/// Per-board counters of a link to several driver boards (PROTOCOL.md v3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriverLinks {
    /// Boards in use: `links[..n]`, in config order.
    pub n: usize,
    /// The board owning the base channels (IMU, drive encoders, drive and yaw motors, legs).
    pub base: usize,
    pub links: [LinkStats; MAX_DRIVERS],
    /// Per board, from its last accepted frame: periods since it last applied a command of the
    /// daemon (0: the last period's).
    pub command_age: [u8; MAX_DRIVERS],
}

impl DriverLinks {
    /// The boards' counters in config order.
    pub fn active(&self) -> &[LinkStats] {
        self.links.get(..self.n).unwrap_or(&[])
    }
}

/// Cumulative frame counters of a transport's link to the drivers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Sensor frames accepted.
    pub received: u64,
    /// Periods without the board's frame within the deadline (summed over the boards).
    pub lost: u64,
    /// Frames rejected: bad length, version, flags, channel mask or CRC.
    pub corrupt: u64,
    /// Frames rejected for their sequence number ([`sequence`]): of the board's session but not
    /// newer than its last accepted one (a replay).
    pub replayed: u64,
    /// Frames rejected outside the acceptance window ([`sequence`]): too far ahead of the
    /// board's last accepted one (a jump), or of another session not (yet) opened.
    pub out_of_window: u64,
    /// Intact frames rejected for their authentication tag: missing on a link with a key, of
    /// another key, or present on a link without one.
    pub unauthenticated: u64,
    /// Sessions a board opened after its first (a restart of the board).
    pub resynchronised: u64,
    /// Commands of the daemon, or datagrams sent as such, the board says it refused (from its
    /// frames' command status).
    pub refused_commands: u64,
    /// Frames rejected: from an address that is not a configured board, or from a board's
    /// address carrying another board's id.
    pub foreign: u64,
    /// Datagrams the socket's receive buffer dropped before they were read (the kernel's
    /// count, for the whole link: whose they were is not known).
    pub overflow: u64,
}
