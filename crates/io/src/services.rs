//! The daemon's iceoryx2 services (zero-copy shared memory, no broker), their `#[repr(C)]`
//! payloads and the one place that opens them, so that the daemon, the Python client and the
//! benches agree on every attribute:
//! - `ballbot/state` (publish-subscribe): the robot state every tick.
//! - `ballbot/command` (request-response): targets, mode requests and the operator lock, each
//!   from a named client and answered with accepted or a reason.
//! - `ballbot/events` (publish-subscribe): supervisor faults and mode changes, the operator
//!   lock's changes and refusals.

use iceoryx2::node::Node;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{publish_subscribe, request_response};
use iceoryx2::service::Service;

/// Default prefix: the services are `ballbot/state`, `ballbot/command`, `ballbot/events`
/// (another prefix lets several daemons share a machine, e.g. in tests).
pub const DEFAULT_PREFIX: &str = "ballbot";
pub const STATE_SERVICE: &str = "state";
pub const COMMAND_SERVICE: &str = "command";
pub const EVENTS_SERVICE: &str = "events";

/// Subscribers, clients and nodes a service admits.
pub const MAX_CLIENTS: usize = 16;
/// Events a late subscriber still gets.
pub const EVENT_HISTORY: usize = 16;

/// The robot state of one tick.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("ballbot::State")]
pub struct StateMsg {
    pub tick: u64,
    /// Controller time (s).
    pub t: f64,
    /// Supervisor mode: 0 on legs, 1 transition, 2 balancing, 3 safe stop, 4 e-stop, 5 station keeping.
    pub mode: u32,
    pub legs_deployed: u32,
    /// IMU lean x, y (rad), yaw (rad), rates (rad/s).
    pub lean: [f64; 2],
    pub yaw: f64,
    pub rate: [f64; 3],
    /// Estimated ball position, its reference (m), and the error between them.
    pub ball: [f64; 2],
    pub ball_ref: [f64; 2],
    pub ball_error: f64,
    /// Commanded lean (rad), COM-lean (rad), payload estimate (kg).
    pub lean_command: [f64; 2],
    pub com_lean: [f64; 2],
    pub payload_kg: f64,
    pub n_arm: u32,
    pub reserved: u32,
    pub arm_position: [f64; 14],
    pub arm_torque: [f64; 14],
    /// The command sent this tick (N m).
    pub drive: [f64; 2],
    pub yaw_torque: f64,
    pub arm_command: [f64; 14],
    /// Hand poses (left, right) from the measured configuration, in the world: position (m)
    /// then quaternion `[x, y, z, w]`; NaN on a robot without task-space arms.
    pub hand_pose: [[f64; 7]; 2],
    /// Arms in task-space control (1) or in the joint controller (0), left, right.
    pub task_mode: [u32; 2],
    /// Timing (ns) and link counters.
    pub late_ns: u64,
    pub compute_ns: u64,
    pub lost: u64,
    pub rejected: u64,
    /// Driver boards of the UDP link (0 in simulation), and per board in config order: frames
    /// lost, and frames rejected (corrupt, replayed, foreign).
    pub n_drivers: u32,
    pub reserved3: u32,
    pub driver_lost: [u64; crate::MAX_DRIVERS],
    pub driver_rejected: [u64; crate::MAX_DRIVERS],
}

/// Kinds of [`EventMsg`].
pub mod event_kind {
    /// A supervisor fault.
    pub const FAULT: u32 = 0;
    /// A supervisor mode change.
    pub const MODE: u32 = 1;
    /// Dead clients found and their resources freed.
    pub const CLIENTS: u32 = 2;
    /// An arm joint's approach to its limit, held off by the safety check (4.4.1).
    pub const JOINT_LIMIT: u32 = 3;
    /// The operator lock taken, given back or released, a command refused for it, an e-stop:
    /// each naming the client.
    pub const AUTHORITY: u32 = 4;
}

/// Kinds of [`CommandRequest`].
pub mod command_kind {
    /// A station target: `ball`, `yaw`.
    pub const TARGET: u32 = 0;
    pub const BALANCE: u32 = 1;
    pub const STOP: u32 = 2;
    pub const ESTOP: u32 = 3;
    pub const RESET: u32 = 4;
    /// An end-effector target: `hand`, `position`, `orientation`, `duration`.
    pub const EE_TARGET: u32 = 5;
    /// Take the operator lock: only its holder may send motion commands (any client may e-stop).
    pub const LOCK: u32 = 6;
    /// Give the operator lock back (its holder only).
    pub const UNLOCK: u32 = 7;
}

/// Bytes of a client's name ([`CommandRequest::client`]).
pub const CLIENT_NAME_LEN: usize = 32;

/// Why a client name is refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ClientNameError {
    #[error("client name is empty")]
    Empty,
    #[error("client name is longer than 32 bytes")]
    TooLong,
    #[error("client name is not UTF-8")]
    NotUtf8,
    #[error("client name has a zero byte inside it or bytes after its padding")]
    BadPadding,
    #[error("client name has a control character")]
    Control,
}

/// A validated client name: UTF-8 without control characters, 1 to 32 bytes, zero padded.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct ClientName([u8; CLIENT_NAME_LEN]);

impl ClientName {
    pub fn new(name: &str) -> Result<ClientName, ClientNameError> {
        let mut b = [0u8; CLIENT_NAME_LEN];
        b.get_mut(..name.len()).ok_or(ClientNameError::TooLong)?.copy_from_slice(name.as_bytes());
        ClientName::from_bytes(&b)
    }
    /// The name of a request's zero-padded field, checked.
    pub fn from_bytes(b: &[u8; CLIENT_NAME_LEN]) -> Result<ClientName, ClientNameError> {
        let n = b.iter().position(|&c| c == 0).unwrap_or(CLIENT_NAME_LEN);
        let (name, pad) = b.split_at(n);
        if n == 0 {
            return Err(ClientNameError::Empty);
        }
        if pad.iter().any(|&c| c != 0) {
            return Err(ClientNameError::BadPadding);
        }
        let s = std::str::from_utf8(name).map_err(|_| ClientNameError::NotUtf8)?;
        if s.chars().any(char::is_control) {
            return Err(ClientNameError::Control);
        }
        Ok(ClientName(*b))
    }
    pub fn bytes(&self) -> [u8; CLIENT_NAME_LEN] {
        self.0
    }
    pub fn as_str(&self) -> &str {
        let n = self.0.iter().position(|&c| c == 0).unwrap_or(CLIENT_NAME_LEN);
        self.0.get(..n).and_then(|b| std::str::from_utf8(b).ok()).unwrap_or("")
    }
}

impl std::fmt::Display for ClientName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::fmt::Debug for ClientName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

/// Hands of an end-effector target ([`CommandRequest::hand`]).
pub mod hand {
    pub const LEFT: u32 = 0;
    pub const RIGHT: u32 = 1;
}

/// A request on `ballbot/command`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("ballbot::CommandRequest")]
pub struct CommandRequest {
    pub id: u64,
    pub kind: u32,
    pub reserved: u32,
    pub ball: [f64; 2],
    pub yaw: f64,
    /// End-effector target ([`command_kind::EE_TARGET`]): which hand ([`hand`]), the hand's
    /// position in the world (m), its orientation `[x, y, z, w]` and the move's duration (s).
    pub hand: u32,
    pub reserved2: u32,
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub duration: f64,
    /// The sending client's name ([`ClientName`]): UTF-8, zero padded; the daemon refuses a
    /// request without a valid one.
    pub client: [u8; CLIENT_NAME_LEN],
}

/// Bytes of text a reply or an event carries.
pub const TEXT_LEN: usize = 96;

/// The answer to one [`CommandRequest`].
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("ballbot::CommandReply")]
pub struct CommandReply {
    pub id: u64,
    pub accepted: u32,
    pub reason_len: u32,
    pub reason: [u8; TEXT_LEN],
}

fn text(s: &str) -> ([u8; TEXT_LEN], u32) {
    let mut out = [0u8; TEXT_LEN];
    let mut n = s.len().min(TEXT_LEN);
    while !s.is_char_boundary(n) {
        n -= 1;
    }
    out[..n].copy_from_slice(&s.as_bytes()[..n]);
    (out, n as u32)
}

fn read_text(b: &[u8; TEXT_LEN], len: u32) -> &str {
    let n = (len as usize).min(TEXT_LEN);
    std::str::from_utf8(&b[..n]).unwrap_or("")
}

impl CommandReply {
    pub fn new(id: u64, result: Result<(), &str>) -> CommandReply {
        let (reason, reason_len) = text(result.err().unwrap_or(""));
        CommandReply { id, accepted: u32::from(result.is_ok()), reason_len, reason }
    }
    pub fn reason(&self) -> &str {
        read_text(&self.reason, self.reason_len)
    }
}

/// A supervisor event: a fault or a mode change, as text (`fault:imu-stuck x1`,
/// `balancing -> safe-stop (fault:driver-silence)`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("ballbot::Event")]
pub struct EventMsg {
    pub tick: u64,
    pub t: f64,
    /// One of [`event_kind`].
    pub kind: u32,
    pub text_len: u32,
    pub text: [u8; TEXT_LEN],
}

impl EventMsg {
    pub fn new(tick: u64, t: f64, kind: u32, s: &str) -> EventMsg {
        let (text, text_len) = text(s);
        EventMsg { tick, t, kind, text_len, text }
    }
    pub fn text(&self) -> &str {
        read_text(&self.text, self.text_len)
    }
}

/// Why a service could not be opened.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("iceoryx2 service {service}: {reason}")]
pub struct ServiceError {
    pub service: String,
    pub reason: String,
}

fn name(prefix: &str, service: &str) -> Result<ServiceName, ServiceError> {
    let full = format!("{prefix}/{service}");
    ServiceName::new(&full).map_err(|e| ServiceError { service: full.clone(), reason: format!("{e:?}") })
}

fn failed(prefix: &str, service: &str, e: impl std::fmt::Debug) -> ServiceError {
    ServiceError { service: format!("{prefix}/{service}"), reason: format!("{e:?}") }
}

/// `{prefix}/state`: the newest sample only (a slow reader skips, never blocks the daemon).
pub fn state_service<S: Service>(
    node: &Node<S>,
    prefix: &str,
) -> Result<publish_subscribe::PortFactory<S, StateMsg, ()>, ServiceError> {
    node.service_builder(&name(prefix, STATE_SERVICE)?)
        .publish_subscribe::<StateMsg>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(1)
        .history_size(1)
        .max_publishers(1)
        .max_subscribers(MAX_CLIENTS)
        .max_nodes(MAX_CLIENTS + 1)
        .open_or_create()
        .map_err(|e| failed(prefix, STATE_SERVICE, e))
}

/// `{prefix}/events`.
pub fn events_service<S: Service>(
    node: &Node<S>,
    prefix: &str,
) -> Result<publish_subscribe::PortFactory<S, EventMsg, ()>, ServiceError> {
    node.service_builder(&name(prefix, EVENTS_SERVICE)?)
        .publish_subscribe::<EventMsg>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(EVENT_HISTORY)
        .history_size(EVENT_HISTORY)
        .max_publishers(1)
        .max_subscribers(MAX_CLIENTS)
        .max_nodes(MAX_CLIENTS + 1)
        .open_or_create()
        .map_err(|e| failed(prefix, EVENTS_SERVICE, e))
}

/// `{prefix}/command`.
pub fn command_service<S: Service>(
    node: &Node<S>,
    prefix: &str,
) -> Result<request_response::PortFactory<S, CommandRequest, (), CommandReply, ()>, ServiceError> {
    node.service_builder(&name(prefix, COMMAND_SERVICE)?)
        .request_response::<CommandRequest, CommandReply>()
        .max_servers(1)
        .max_clients(MAX_CLIENTS)
        .max_nodes(MAX_CLIENTS + 1)
        .max_active_requests_per_client(4)
        .open_or_create()
        .map_err(|e| failed(prefix, COMMAND_SERVICE, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texts_are_cut_at_a_character_boundary() {
        let long = "é".repeat(100);
        let r = CommandReply::new(3, Err(&long));
        assert_eq!(r.accepted, 0);
        assert_eq!(r.reason(), "é".repeat(48));
        assert_eq!(CommandReply::new(4, Ok(())).reason(), "");
        assert_eq!(EventMsg::new(1, 0.5, 1, "on-legs -> transition").text(), "on-legs -> transition");
    }

    #[test]
    fn client_names_are_checked_at_the_edge() {
        let a = ClientName::new("operator-a").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a.as_str(), "operator-a");
        assert_eq!(ClientName::from_bytes(&a.bytes()), Ok(a));
        assert_eq!(ClientName::new(&"x".repeat(32)).map(|n| n.as_str().len()), Ok(32));
        assert_eq!(ClientName::new(""), Err(ClientNameError::Empty));
        assert_eq!(ClientName::new(&"x".repeat(33)), Err(ClientNameError::TooLong));
        assert_eq!(ClientName::new("a\nb"), Err(ClientNameError::Control));
        assert_eq!(ClientName::new("a\0b"), Err(ClientNameError::BadPadding));
        let mut b = [0u8; CLIENT_NAME_LEN];
        b[..2].copy_from_slice(&[0xff, 0xfe]);
        assert_eq!(ClientName::from_bytes(&b), Err(ClientNameError::NotUtf8));
        assert_eq!(ClientName::from_bytes(&[0u8; CLIENT_NAME_LEN]), Err(ClientNameError::Empty));
    }

    #[test]
    fn state_goes_from_publisher_to_subscriber() {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .unwrap_or_else(|e| panic!("{e:?}"));
        let unique = format!("ballbot/test-{}", std::process::id());
        let service = node
            .service_builder(&unique.as_str().try_into().unwrap_or_else(|e| panic!("{e:?}")))
            .publish_subscribe::<StateMsg>()
            .open_or_create()
            .unwrap_or_else(|e| panic!("{e:?}"));
        let publisher = service.publisher_builder().create().unwrap_or_else(|e| panic!("{e:?}"));
        let subscriber = service.subscriber_builder().create().unwrap_or_else(|e| panic!("{e:?}"));
        publisher
            .send_copy(StateMsg { tick: 7, ball_error: 0.25, ..StateMsg::default() })
            .unwrap_or_else(|e| panic!("{e:?}"));
        let got = subscriber.receive().unwrap_or_else(|e| panic!("{e:?}")).map(|s| *s);
        assert_eq!(got.map(|s| (s.tick, s.ball_error)), Some((7, 0.25)));
    }
}
