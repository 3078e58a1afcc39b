//! The daemon's side of the iceoryx2 services (`{prefix}/state`, `/command`, `/events`), on a
//! thread of its own: the control thread only touches three preallocated lock-free SPSC
//! rings (records out, commands in, replies out), so no client, slow or dead, can delay a
//! tick. The bridge thread publishes every tick's state and events, takes requests (one per
//! tick reaches the loop), answers each with accepted or the reason, keeps the operator lock
//! (`authority`: who may command motion) and cleans up the resources of dead client processes.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ballbot_arms::Arm;
use ballbot_io::services::{
    command_kind, command_service, event_kind, events_service, hand, state_service, ClientName, CommandReply, EventMsg,
    StateMsg,
};
use iceoryx2::prelude::*;

use super::authority::{Action, Authority, Granted};

use super::core::{CommandError, EeTarget, Record, Target};
use super::log::request_name;
use super::rt::apply_realtime;
use crate::config::RealtimeConfig;
use crate::supervisor::{Cause, EventKind, Request};

/// An operator command for the loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Incoming {
    /// The bridge's own number for the pending request.
    pub id: u64,
    pub request: Option<Request>,
    pub target: Option<Target>,
    pub ee: Option<EeTarget>,
}

/// The control thread's end.
pub struct Bridge {
    records: rtrb::Producer<Record>,
    commands: rtrb::Consumer<Incoming>,
    replies: rtrb::Producer<(u64, Option<CommandError>)>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
    dropped: u64,
}

/// How often dead clients' resources are looked for.
const CLEANUP_PERIOD: Duration = Duration::from_secs(1);

impl Bridge {
    /// Start the bridge thread; `drivers` names the driver boards (config order) for the
    /// events; `Err` names what failed (the daemon says it once, runs on).
    /// `fifo_priority` > 0: the services thread runs SCHED_FIFO at it (below the control
    /// thread's, so a state to publish never delays a tick), on any CPU. A refusal is the
    /// control thread's too, which says it once.
    pub fn start(prefix: &str, drivers: &[String], fifo_priority: u32) -> Result<Bridge, String> {
        let (records, rx_records) = rtrb::RingBuffer::new(1024);
        let (tx_commands, commands) = rtrb::RingBuffer::new(64);
        let (replies, rx_replies) = rtrb::RingBuffer::new(64);
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let prefix = prefix.to_owned();
        let drivers = drivers.to_vec();
        let stop2 = Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name("ballbotd-services".into())
            .spawn(move || {
                apply_realtime(&RealtimeConfig { priority: fifo_priority, lock_memory: false, cpus: Vec::new() });
                serve(&prefix, &drivers, rx_records, tx_commands, rx_replies, &stop2, &ready_tx)
            })
            .map_err(|e| e.to_string())?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Bridge { records, commands, replies, stop, handle: Some(handle), dropped: 0 }),
            Ok(Err(e)) => {
                let _ = handle.join();
                Err(e)
            }
            Err(_) => Err("the services thread ended before it was ready".into()),
        }
    }

    /// Publish one tick (non-blocking; a full ring counts a drop).
    pub fn publish(&mut self, r: &Record) {
        if self.records.push(*r).is_err() {
            self.dropped += 1;
        }
    }
    /// The next operator command, if any.
    pub fn next_command(&mut self) -> Option<Incoming> {
        self.commands.pop().ok()
    }
    /// Answer the command `id`.
    pub fn reply(&mut self, id: u64, result: Option<CommandError>) {
        let _ = self.replies.push((id, result));
    }
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn state(r: &Record) -> StateMsg {
    let f = &r.frame;
    StateMsg {
        tick: r.tick,
        t: r.t,
        mode: r.mode as u32,
        legs_deployed: f.legs_deployed,
        lean: f.lean,
        yaw: f.yaw,
        rate: f.rate,
        ball: r.ball,
        ball_ref: r.ball_ref,
        ball_error: r.ball_error(),
        lean_command: r.lean_command,
        com_lean: r.com_lean,
        payload_kg: r.payload_kg,
        n_arm: f.n_arm,
        reserved: 0,
        arm_position: f.arm_position,
        arm_torque: f.arm_torque,
        drive: r.command.drive,
        yaw_torque: r.command.yaw,
        arm_command: r.command.arm,
        hand_pose: r.hands,
        task_mode: r.task_mode.map(u32::from),
        late_ns: r.late_ns,
        compute_ns: r.compute_ns,
        lost: r.link.lost,
        rejected: r.link.corrupt + r.link.replayed + r.link.out_of_window + r.link.unauthenticated + r.link.foreign,
        n_drivers: u32::try_from(r.drivers.n).unwrap_or(0),
        reserved3: 0,
        driver_lost: r.drivers.links.map(|l| l.lost),
        driver_rejected: r
            .drivers
            .links
            .map(|l| l.corrupt + l.replayed + l.out_of_window + l.unauthenticated + l.foreign),
    }
}

/// The text of a supervisor event, as the services and `ballbot.Controller` give it, and its kind.
pub fn event_text(kind: &EventKind, drivers: &[String]) -> (u32, String) {
    match kind {
        EventKind::Fault { fault, count } => (event_kind::FAULT, format!("fault:{} x{count}", fault.name())),
        EventKind::Driver { driver, fault, count } => {
            let name = drivers.get(usize::from(*driver)).cloned().unwrap_or_else(|| format!("driver{driver}"));
            (event_kind::FAULT, format!("fault:{} board {name} x{count}", fault.name()))
        }
        EventKind::Mode { from, to, cause } => {
            let cause = match cause {
                Cause::Request(r) => format!("request:{}", request_name(*r)),
                Cause::Fault(f) => format!("fault:{}", f.name()),
                Cause::TransitionDone => "transition-done".into(),
                Cause::HoldDone => "hold-done".into(),
            };
            (event_kind::MODE, format!("{} -> {} ({cause})", from.name(), to.name()))
        }
        EventKind::JointLimit { arm, joint } => {
            (event_kind::JOINT_LIMIT, format!("joint-limit:{}_j{joint}", arm.prefix()))
        }
    }
}

fn kind_name(kind: u32) -> &'static str {
    match kind {
        command_kind::TARGET => "target",
        command_kind::BALANCE => "balance",
        command_kind::STOP => "stop",
        command_kind::ESTOP => "estop",
        command_kind::RESET => "reset",
        command_kind::EE_TARGET => "ee-target",
        command_kind::LOCK => "lock",
        command_kind::UNLOCK => "unlock",
        _ => "unknown",
    }
}

fn serve(
    prefix: &str,
    drivers: &[String],
    mut records: rtrb::Consumer<Record>,
    mut commands: rtrb::Producer<Incoming>,
    mut replies: rtrb::Consumer<(u64, Option<CommandError>)>,
    stop: &AtomicBool,
    ready: &std::sync::mpsc::Sender<Result<(), String>>,
) {
    set_log_level(LogLevel::Error);
    let setup = || -> Result<_, String> {
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| format!("iceoryx2 node: {e:?}"))?;
        let publisher = state_service(&node, prefix)
            .map_err(|e| e.to_string())?
            .publisher_builder()
            .create()
            .map_err(|e| format!("{prefix}/state publisher: {e:?}"))?;
        let events = events_service(&node, prefix)
            .map_err(|e| e.to_string())?
            .publisher_builder()
            .create()
            .map_err(|e| format!("{prefix}/events publisher: {e:?}"))?;
        let command = command_service(&node, prefix).map_err(|e| e.to_string())?;
        let server = command.server_builder().create().map_err(|e| format!("{prefix}/command server: {e:?}"))?;
        Ok((node, publisher, events, command, server))
    };
    let (node, publisher, events, command, server) = match setup() {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            s
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let mut pending = Vec::new();
    let mut authority = Authority::new();
    // The last refusal said: a client looping on a refused command floods no event history.
    let mut last_refusal = String::new();
    let mut next_id = 0u64;
    let mut last_cleanup = Instant::now();
    let (mut tick, mut t) = (0, 0.0);
    while !stop.load(Ordering::Relaxed) {
        let mut busy = false;
        while let Ok(r) = records.pop() {
            busy = true;
            (tick, t) = (r.tick, r.t);
            let _ = publisher.send_copy(state(&r));
            for e in r.events.iter().flatten() {
                let (kind, text) = event_text(&e.kind, drivers);
                let _ = events.send_copy(EventMsg::new(e.tick, r.t, kind, &text));
            }
        }
        while let Ok(Some(active)) = server.receive() {
            busy = true;
            let req = *active.payload();
            let say = |text: &str| {
                let _ = events.send_copy(EventMsg::new(tick, t, event_kind::AUTHORITY, text));
            };
            let who =
                ClientName::from_bytes(&req.client).map_or_else(|_| "an unnamed client".to_owned(), |n| n.to_string());
            let (action, request) = match req.kind {
                command_kind::ESTOP => (Action::EStop, Some(Request::EStop)),
                command_kind::LOCK => (Action::Lock, None),
                command_kind::UNLOCK => (Action::Unlock, None),
                command_kind::TARGET | command_kind::EE_TARGET => (Action::Motion, None),
                command_kind::BALANCE => (Action::Motion, Some(Request::Balance)),
                command_kind::STOP => (Action::Motion, Some(Request::Stop)),
                command_kind::RESET => (Action::Motion, Some(Request::Reset)),
                _ => {
                    let _ = active.send_copy(CommandReply::new(req.id, Err("unknown command kind")));
                    continue;
                }
            };
            // Judged before anything else is read: a refused client learns only who holds the lock.
            match authority.judge(active.origin(), &req.client, action) {
                Err(e) => {
                    let reason = e.to_string();
                    let text = format!("{who} {}: {reason}", kind_name(req.kind));
                    if text != last_refusal {
                        say(&text);
                        last_refusal = text;
                    }
                    let _ = active.send_copy(CommandReply::new(req.id, Err(&reason)));
                    continue;
                }
                Ok(Granted::Pass) if action == Action::EStop => say(&format!("e-stop from {who}")),
                Ok(Granted::Pass) => {}
                Ok(granted) => {
                    if granted == Granted::Taken {
                        say(&format!("lock: taken by {who}"));
                    } else if granted == Granted::Given {
                        say(&format!("lock: given back by {who}"));
                    }
                    let _ = active.send_copy(CommandReply::new(req.id, Ok(())));
                    continue;
                }
            }
            let mut ee = None;
            if req.kind == command_kind::EE_TARGET {
                let hand = match req.hand {
                    hand::LEFT => Arm::Left,
                    hand::RIGHT => Arm::Right,
                    _ => {
                        let _ =
                            active.send_copy(CommandReply::new(req.id, Err("ee.hand must be 0 (left) or 1 (right)")));
                        continue;
                    }
                };
                ee = Some(EeTarget {
                    hand,
                    position: req.position,
                    orientation: req.orientation,
                    duration: req.duration,
                });
            }
            let target = (request.is_none() && ee.is_none()).then_some(Target { ball: req.ball, yaw: req.yaw });
            next_id += 1;
            if commands.push(Incoming { id: next_id, request, target, ee }).is_err() {
                let _ = active.send_copy(CommandReply::new(req.id, Err("busy: too many commands queued")));
                continue;
            }
            pending.push((next_id, req.id, active));
        }
        while let Ok((id, result)) = replies.pop() {
            busy = true;
            if let Some(k) = pending.iter().position(|p| p.0 == id) {
                let (_, client_id, active) = pending.swap_remove(k);
                let reason = result.map(|e| e.to_string());
                let _ = active.send_copy(CommandReply::new(client_id, reason.as_deref().map_or(Ok(()), Err)));
            }
        }
        if last_cleanup.elapsed() >= CLEANUP_PERIOD {
            last_cleanup = Instant::now();
            // Requests of clients that went away are dropped; dead nodes' resources freed.
            pending.retain(|p| p.2.is_connected());
            let cleaned = node.try_cleanup_dead_nodes();
            if cleaned.cleanups + cleaned.failed_cleanups > 0 {
                let text =
                    format!("clients: {} dead cleaned up, {} could not be", cleaned.cleanups, cleaned.failed_cleanups);
                let _ = events.send_copy(EventMsg::new(tick, t, event_kind::CLIENTS, &text));
            }
            // The lock lives as long as its holder's client port (dropped, or its dead node cleaned).
            let released = authority.release_unless(|id| {
                let mut alive = false;
                command.dynamic_config().list_clients(|c| {
                    alive = c.client_id == id;
                    if alive {
                        CallbackProgression::Stop
                    } else {
                        CallbackProgression::Continue
                    }
                });
                alive
            });
            if let Some(name) = released {
                let text = format!("lock: released, its holder {name} is gone");
                let _ = events.send_copy(EventMsg::new(tick, t, event_kind::AUTHORITY, &text));
            }
        }
        if !busy {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_joint_limit_goes_out_as_its_own_event_kind_naming_the_joint() {
        let (kind, text) = event_text(&EventKind::JointLimit { arm: Arm::Right, joint: 6 }, &[]);
        assert_eq!((kind, text.as_str()), (event_kind::JOINT_LIMIT, "joint-limit:right_j6"));
        assert_ne!(event_kind::JOINT_LIMIT, event_kind::FAULT);
    }
}
