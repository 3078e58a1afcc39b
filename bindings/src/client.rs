//! `ballbot.Client`: a running `ballbotd` over iceoryx2 (shared memory, same user, no
//! broker). `state()` reads the newest `ballbot/state` sample, `send(...)` a target or a
//! mode request on `ballbot/command` and waits for the answer (each request names the client;
//! motion needs the operator lock: `lock()`, `unlock()`), `events()` drains
//! `ballbot/events`. A client that dies is cleaned up by the daemon; it never slows the loop.

use std::time::{Duration, Instant};

use ballbot_io::services::{
    command_kind, command_service, event_kind, events_service, state_service, ClientName, CommandReply, CommandRequest,
    EventMsg, StateMsg, DEFAULT_PREFIX,
};
use iceoryx2::port::client::Client as RrClient;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use numpy::PyArray1;
use pyo3::exceptions::{PyConnectionError, PyTimeoutError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

const MODES: [&str; 6] = ["on-legs", "transition", "balancing", "safe-stop", "e-stop", "station-keeping"];

/// A connection to a running ``ballbotd`` (same machine, same user).
///
/// ``Client(prefix="ballbot", name=None)`` opens ``{prefix}/state``, ``{prefix}/command`` and
/// ``{prefix}/events``; it raises ``ConnectionError`` when they cannot be opened. Every
/// command names the client ``name`` (default ``python-<pid>``; 1 to 32 bytes of UTF-8
/// without control characters, else ``ValueError``).
#[pyclass(name = "Client", module = "ballbot", unsendable)]
pub struct PyClient {
    node: Node<ipc::Service>,
    state: Subscriber<ipc::Service, StateMsg, ()>,
    events: Subscriber<ipc::Service, EventMsg, ()>,
    command: RrClient<ipc::Service, CommandRequest, (), CommandReply, ()>,
    name: ClientName,
    next_id: u64,
    /// The newest state received, kept for the calls that find nothing new.
    last_state: Option<StateMsg>,
}

fn connection(e: impl std::fmt::Display) -> PyErr {
    PyConnectionError::new_err(e.to_string())
}

#[pymethods]
impl PyClient {
    #[new]
    // The default spelled out: PyO3 renders a const default as `...` in __text_signature__.
    #[pyo3(signature = (prefix = DEFAULT_PREFIX, name = None), text_signature = "(prefix='ballbot', name=None)")]
    fn new(prefix: &str, name: Option<&str>) -> PyResult<PyClient> {
        let name = match name {
            Some(n) => ClientName::new(n),
            None => ClientName::new(&format!("python-{}", std::process::id())),
        }
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        set_log_level(LogLevel::Error);
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| connection(format!("iceoryx2 node: {e:?}")))?;
        let state = state_service(&node, prefix)
            .map_err(connection)?
            .subscriber_builder()
            .create()
            .map_err(|e| connection(format!("{prefix}/state: {e:?}")))?;
        let events = events_service(&node, prefix)
            .map_err(connection)?
            .subscriber_builder()
            .create()
            .map_err(|e| connection(format!("{prefix}/events: {e:?}")))?;
        let command = command_service(&node, prefix)
            .map_err(connection)?
            .client_builder()
            .create()
            .map_err(|e| connection(format!("{prefix}/command: {e:?}")))?;
        Ok(PyClient { node, state, events, command, name, next_id: 0, last_state: None })
    }

    /// The newest state as a dict (``tick``, ``t``, ``mode``, ``ball``, ``ball_ref``,
    /// ``ball_error``, ``lean``, ``yaw``, ``rate``, ``arm_position``, ``arm_torque``, ``drive``,
    /// ``yaw_torque``, ``arm_command``, ``payload_kg``, ``late_ns``, ``compute_ns``, ``lost``,
    /// ``rejected``, and per motor-driver board in config order ``driver_lost`` and
    /// ``driver_rejected``, lists, empty on the simulator; arrays as numpy float64), or
    /// ``None`` when nothing arrived yet; a call that finds nothing newer returns the last.
    fn state<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        while let Some(s) = self.state.receive().map_err(|e| connection(format!("{e:?}")))? {
            self.last_state = Some(*s);
        }
        let Some(s) = self.last_state else { return Ok(None) };
        let d = PyDict::new(py);
        let n = (s.n_arm as usize).min(14);
        let arr = |v: &[f64]| PyArray1::from_slice(py, v);
        d.set_item("tick", s.tick)?;
        d.set_item("t", s.t)?;
        d.set_item("mode", MODES.get(s.mode as usize).copied().unwrap_or("unknown"))?;
        d.set_item("legs_deployed", s.legs_deployed != 0)?;
        d.set_item("lean", arr(&s.lean))?;
        d.set_item("yaw", s.yaw)?;
        d.set_item("rate", arr(&s.rate))?;
        d.set_item("ball", arr(&s.ball))?;
        d.set_item("ball_ref", arr(&s.ball_ref))?;
        d.set_item("ball_error", s.ball_error)?;
        d.set_item("lean_command", arr(&s.lean_command))?;
        d.set_item("com_lean", arr(&s.com_lean))?;
        d.set_item("payload_kg", s.payload_kg)?;
        d.set_item("arm_position", arr(&s.arm_position[..n]))?;
        d.set_item("arm_torque", arr(&s.arm_torque[..n]))?;
        d.set_item("drive", arr(&s.drive))?;
        d.set_item("yaw_torque", s.yaw_torque)?;
        d.set_item("arm_command", arr(&s.arm_command[..n]))?;
        d.set_item("hand_pose", (arr(&s.hand_pose[0]), arr(&s.hand_pose[1])))?;
        d.set_item("task_mode", (s.task_mode[0] != 0, s.task_mode[1] != 0))?;
        d.set_item("late_ns", s.late_ns)?;
        d.set_item("compute_ns", s.compute_ns)?;
        d.set_item("lost", s.lost)?;
        d.set_item("rejected", s.rejected)?;
        let boards = (s.n_drivers as usize).min(s.driver_lost.len());
        d.set_item("driver_lost", s.driver_lost.get(..boards).unwrap_or(&[]).to_vec())?;
        d.set_item("driver_rejected", s.driver_rejected.get(..boards).unwrap_or(&[]).to_vec())?;
        Ok(Some(d))
    }

    /// Send a station target (``ball=(x, y)`` in m, ``yaw`` in rad) or a mode request
    /// (``request="balance" | "stop" | "estop" | "reset"``) and wait for the daemon's answer:
    /// ``(accepted, reason)``. Raises ``TimeoutError`` when no answer comes within ``timeout``
    /// seconds, ``ValueError`` for an unknown request.
    #[pyo3(signature = (ball = None, yaw = 0.0, request = None, timeout = 2.0))]
    fn send(
        &mut self,
        py: Python<'_>,
        ball: Option<(f64, f64)>,
        yaw: f64,
        request: Option<&str>,
        timeout: f64,
    ) -> PyResult<(bool, String)> {
        let kind = match (request, ball) {
            (Some("balance"), None) => command_kind::BALANCE,
            (Some("stop"), None) => command_kind::STOP,
            (Some("estop"), None) => command_kind::ESTOP,
            (Some("reset"), None) => command_kind::RESET,
            (None, Some(_)) => command_kind::TARGET,
            (Some(r), None) => {
                return Err(PyValueError::new_err(format!("unknown request {r:?}: balance, stop, estop or reset")))
            }
            _ => return Err(PyValueError::new_err("give either ball=(x, y) [and yaw] or request=...")),
        };
        let (x, y) = ball.unwrap_or((0.0, 0.0));
        self.request(py, CommandRequest { kind, ball: [x, y], yaw, ..CommandRequest::default() }, timeout)
    }

    /// Send an end-effector target: ``hand`` "left" or "right", ``position`` (x, y, z) of the
    /// hand in the world (m), ``quaternion`` (x, y, z, w) of its orientation, reached in
    /// ``duration`` s by a minimum-jerk move from the hand's current reference; the arm's first
    /// target switches it to task-space control holding where it is. Waits for the daemon's
    /// answer ``(accepted, reason)``. Raises ``ValueError`` for an unknown hand.
    #[pyo3(signature = (hand, position, quaternion, duration, timeout = 2.0))]
    fn send_ee(
        &mut self,
        py: Python<'_>,
        hand: &str,
        position: (f64, f64, f64),
        quaternion: (f64, f64, f64, f64),
        duration: f64,
        timeout: f64,
    ) -> PyResult<(bool, String)> {
        let hand = match hand {
            "left" => ballbot_io::services::hand::LEFT,
            "right" => ballbot_io::services::hand::RIGHT,
            h => return Err(PyValueError::new_err(format!("unknown hand {h:?}: left or right"))),
        };
        let (px, py_, pz) = position;
        let (qx, qy, qz, qw) = quaternion;
        let req = CommandRequest {
            kind: command_kind::EE_TARGET,
            hand,
            position: [px, py_, pz],
            orientation: [qx, qy, qz, qw],
            duration,
            ..CommandRequest::default()
        };
        self.request(py, req, timeout)
    }

    /// Take the operator lock: until ``unlock()`` (or this client's end, its process's too),
    /// only this client's motion commands (targets, balance, stop, reset, end-effector
    /// targets) are accepted; any client may still e-stop. ``(accepted, reason)``: refused
    /// naming the holder while another client holds it.
    #[pyo3(signature = (timeout = 2.0))]
    fn lock(&mut self, py: Python<'_>, timeout: f64) -> PyResult<(bool, String)> {
        self.request(py, CommandRequest { kind: command_kind::LOCK, ..CommandRequest::default() }, timeout)
    }

    /// Give the operator lock back; refused when this client does not hold it.
    #[pyo3(signature = (timeout = 2.0))]
    fn unlock(&mut self, py: Python<'_>, timeout: f64) -> PyResult<(bool, String)> {
        self.request(py, CommandRequest { kind: command_kind::UNLOCK, ..CommandRequest::default() }, timeout)
    }

    /// The name this client's commands carry.
    #[getter]
    fn name(&self) -> String {
        self.name.to_string()
    }

    /// Daemon events since the last call: a list of dicts ``{tick, t, kind, text}``
    /// (``kind`` "fault", "mode" or "joint-limit" from the supervisor, "clients" when the
    /// daemon freed the resources of dead clients, "authority" for the operator lock taken,
    /// given back or released, a command refused for it, and e-stops, naming the client).
    fn events<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let mut out = Vec::new();
        while let Some(e) = self.events.receive().map_err(|e| connection(format!("{e:?}")))? {
            let d = PyDict::new(py);
            d.set_item("tick", e.tick)?;
            d.set_item("t", e.t)?;
            let kind = match e.kind {
                event_kind::FAULT => "fault",
                event_kind::MODE => "mode",
                event_kind::CLIENTS => "clients",
                event_kind::JOINT_LIMIT => "joint-limit",
                event_kind::AUTHORITY => "authority",
                _ => "unknown",
            };
            d.set_item("kind", kind)?;
            d.set_item("text", e.text())?;
            out.push(d);
        }
        Ok(out)
    }

    /// The iceoryx2 node's name (for diagnostics).
    #[getter]
    fn node_id(&self) -> String {
        format!("{:?}", self.node.id())
    }
}

impl PyClient {
    /// Number `req`, send it and wait for its answer.
    fn request(&mut self, py: Python<'_>, mut req: CommandRequest, timeout: f64) -> PyResult<(bool, String)> {
        self.next_id += 1;
        req.id = self.next_id;
        req.client = self.name.bytes();
        let pending = self.command.send_copy(req).map_err(|e| connection(format!("{e:?}")))?;
        let end = Instant::now() + Duration::from_secs_f64(timeout.max(0.0));
        loop {
            if let Some(reply) = pending.receive().map_err(|e| connection(format!("{e:?}")))? {
                if reply.id == req.id {
                    return Ok((reply.accepted != 0, reply.reason().to_owned()));
                }
            }
            if Instant::now() > end {
                return Err(PyTimeoutError::new_err(format!("no answer from ballbotd within {timeout} s")));
            }
            py.check_signals()?;
            py.detach(|| std::thread::sleep(Duration::from_micros(200)));
        }
    }
}

pub(crate) fn add_to_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyClient>()
}
