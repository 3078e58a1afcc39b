//! A whole-body task of ch. 6 in the daemon (SPEC.md §4 executive): the offline plan (6.3.1)
//! solved before the loop starts, then the MPC (6.3.2) stepping once per 0.1 s knot, either
//! on its own thread, handing each plan to the 500 Hz loop through preallocated lock-free
//! rings of fixed-size [`PlanSlice`]s, or inside the tick (deterministic, for simulation and
//! replays). The control side turns the current plan into the balancing controller's ball,
//! yaw and lean references and the arms' joint references (6.23), judges every step against
//! its deadline and reports it to the supervisor, and on station keeping or a stop drops the
//! plan and holds. Nothing on the control side allocates, locks or blocks.

use std::collections::VecDeque;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ballbot_io::{SensorFrame, MAX_ARM};
use ballbot_model::ballbot::{ARM0, BALL_X, BALL_Y, LEAN_X, LEAN_Y, MAX_NV, NB, YAW};
use ballbot_model::{Data, Model};
use ballbot_plan::experiments::{Experiment, Setting};
use ballbot_plan::mpc::MAX_HORIZON;
use ballbot_plan::{along, virtual_lean, Mpc, MpcConfig, Plan, PlanError, Planner, Task};
use thiserror::Error;

use super::rt::leave_realtime;
use crate::config::Config;
use crate::supervisor::{Mode, MpcOutcome, Supervisor};
use ballbot_control::stack::BallbotStack;

/// Knots a hand-off holds: the start state and the horizon.
pub const MAX_KNOTS: usize = MAX_HORIZON + 1;
/// Slots of each ring between the control loop and the MPC thread.
const RING_SLOTS: usize = 4;
/// How long the idle MPC thread sleeps between looks at its request ring.
const IDLE_SLEEP: Duration = Duration::from_micros(200);

#[derive(Debug, Error)]
pub enum WholeBodyError {
    #[error("plan.task `{0}` is not a whole-body task")]
    UnknownTask(String),
    #[error("plan.task: {0}")]
    Plan(#[from] PlanError),
    #[error("the MPC thread: {0}")]
    Thread(String),
    #[error("plan.task `{task}`: the plan leans {planned_deg:.1} deg, beyond supervisor.lean_limit_deg = {limit_deg} (the supervisor would stop it)")]
    LeansTooFar { task: String, planned_deg: f64, limit_deg: f64 },
}

/// One MPC step's plan, fixed-size: it crosses the lock-free ring by value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanSlice {
    /// Offline knot the step started at: `q[0]`, `v[0]` are its start state.
    pub knot: usize,
    /// Knots held (horizon + 1).
    pub len: usize,
    pub q: [[f64; MAX_NV]; MAX_KNOTS],
    pub v: [[f64; MAX_NV]; MAX_KNOTS],
    /// Lean of the COM-aligned virtual ballbot (3.2.4) at each knot.
    pub lean: [[f64; 2]; MAX_KNOTS],
    /// The step failed; `q`, `v` are the shifted last valid plan.
    pub failed: bool,
    /// Time the step took (ns).
    pub solve_ns: u64,
}

/// What the control loop asks of the MPC: a step at offline knot `knot` from the measured
/// arm joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepRequest {
    pub knot: usize,
    pub arm_q: [f64; MAX_ARM],
}

/// What the MPC hand-off did in one tick, logged (`/mpc`) so that a replay of a run with the
/// MPC thread delivers each plan at the tick it arrived.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HandOff {
    /// A step was requested this tick: whether the request ring took it.
    pub requested: Option<bool>,
    /// Offline knots of the plans taken from the ring this tick, in order.
    pub received: [Option<u32>; RING_SLOTS],
}

impl HandOff {
    /// Nothing crossed the rings this tick.
    pub fn is_empty(&self) -> bool {
        self.requested.is_none() && self.received.iter().all(Option::is_none)
    }

    fn note_received(&mut self, knot: usize) {
        if let Some(slot) = self.received.iter_mut().find(|s| s.is_none()) {
            *slot = Some(u32::try_from(knot).unwrap_or(u32::MAX));
        }
    }
}

/// The experiment of a `plan.task` name.
pub fn experiment(name: &str) -> Option<Experiment> {
    Experiment::ALL.into_iter().find(|e| e.name() == name)
}

/// The task of a `plan.task` name: the experiment's at the thesis's setting, without payloads
/// (the daemon's robot carries none it knows of).
pub fn daemon_task(name: &str) -> Result<Task, WholeBodyError> {
    let e = experiment(name).ok_or_else(|| WholeBodyError::UnknownTask(name.to_owned()))?;
    Ok(e.task(&Setting { payload_kg: 0.0, ..e.setting() }))
}

/// The MPC with what a step needs around it: the start state from its own prediction and
/// the measured arms, and each knot's virtual lean.
pub struct MpcRunner {
    mpc: Mpc,
    model: Model,
    data: Data,
    plan: Plan,
    nv: usize,
    /// The last valid plan (its prediction is the next start's base state).
    last_valid: Option<PlanSlice>,
}

impl MpcRunner {
    pub fn new(model: &Model, task: &Task, plan: &Plan, config: MpcConfig) -> Result<MpcRunner, PlanError> {
        let mpc = Mpc::new(model, task, plan, config)?;
        let nv = model.nv().min(MAX_NV);
        Ok(MpcRunner { mpc, model: model.clone(), data: Data::new(model), plan: plan.clone(), nv, last_valid: None })
    }

    /// The start state of the step at `knot` (6.3.2 feeds the balancing cascade, which closes
    /// the base loop): the base (ball, lean, yaw) and every velocity from the last valid
    /// plan's prediction at this knot (the offline plan's before the first), the arm joints
    /// measured.
    fn start_state(&self, req: &StepRequest) -> ([f64; MAX_NV], [f64; MAX_NV]) {
        let (mut q, mut v) = ([0.0; MAX_NV], [0.0; MAX_NV]);
        let predicted = self.last_valid.as_ref().and_then(|s| {
            let i = req.knot.checked_sub(s.knot).filter(|&i| i < s.len)?;
            Some((*s.q.get(i)?, *s.v.get(i)?))
        });
        match predicted {
            Some((pq, pv)) => {
                q = pq;
                v = pv;
            }
            None => {
                if let Some(k) = self.plan.knots.get(req.knot).or(self.plan.knots.last()) {
                    for (dst, src) in q.iter_mut().zip(&k.q) {
                        *dst = *src;
                    }
                    for (dst, src) in v.iter_mut().zip(&k.v) {
                        *dst = *src;
                    }
                }
            }
        }
        for (dst, src) in q.iter_mut().skip(ARM0).take(self.nv.saturating_sub(NB)).zip(&req.arm_q) {
            *dst = *src;
        }
        (q, v)
    }

    /// One MPC step.
    pub fn step(&mut self, req: &StepRequest) -> PlanSlice {
        let start = Instant::now();
        let (q0, v0) = self.start_state(req);
        let nv = self.nv;
        let step = self.mpc.step(req.knot, &q0[..nv], &v0[..nv]);
        let mut slice = PlanSlice {
            knot: req.knot,
            len: 1,
            q: [[0.0; MAX_NV]; MAX_KNOTS],
            v: [[0.0; MAX_NV]; MAX_KNOTS],
            lean: [[0.0; 2]; MAX_KNOTS],
            failed: step.failed.is_some(),
            solve_ns: 0,
        };
        slice.q[0] = q0;
        slice.v[0] = v0;
        for ((dq, dv), (sq, sv)) in slice.q.iter_mut().zip(slice.v.iter_mut()).skip(1).zip(step.knots()) {
            for (d, s) in dq.iter_mut().zip(sq) {
                *d = *s;
            }
            for (d, s) in dv.iter_mut().zip(sv) {
                *d = *s;
            }
            slice.len += 1;
        }
        for (lean, q) in slice.lean.iter_mut().zip(&slice.q).take(slice.len) {
            *lean = virtual_lean(&self.model, &mut self.data, &q[..nv]);
        }
        slice.solve_ns = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
        if !slice.failed {
            self.last_valid = Some(slice);
        }
        slice
    }
}

/// MPC step times measured on the MPC thread.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MpcStats {
    pub steps: u64,
    pub failed: u64,
    /// Plans the control loop's ring had no room for.
    pub dropped: u64,
    pub solve_p50_ms: f64,
    pub solve_p99_ms: f64,
    pub solve_max_ms: f64,
}

/// The MPC on its own thread: requests in, plans out, each through a preallocated SPSC ring
/// (rtrb: wait-free push and pop of a fixed-size value, no allocation, no lock).
pub struct MpcThread {
    requests: rtrb::Producer<StepRequest>,
    plans: rtrb::Consumer<PlanSlice>,
    handle: Option<JoinHandle<MpcStats>>,
}

impl MpcThread {
    /// Start the thread; it builds its MPC first (an error is returned here). It leaves the
    /// real-time class and the CPUs `control_cpus` of the control thread it was spawned from.
    pub fn start(
        model: &Model,
        task: &Task,
        plan: &Plan,
        config: MpcConfig,
        control_cpus: &[usize],
    ) -> Result<MpcThread, WholeBodyError> {
        let (requests, mut inbox) = rtrb::RingBuffer::<StepRequest>::new(RING_SLOTS);
        let (mut outbox, plans) = rtrb::RingBuffer::<PlanSlice>::new(RING_SLOTS);
        let (ready_tx, ready_rx) = mpsc::sync_channel::<Result<(), PlanError>>(1);
        let (model, task, plan) = (model.clone(), task.clone(), plan.clone());
        let control_cpus = control_cpus.to_vec();
        let handle = std::thread::Builder::new()
            .name("ballbotd-mpc".into())
            .spawn(move || {
                leave_realtime(&control_cpus);
                let mut runner = match MpcRunner::new(&model, &task, &plan, config) {
                    Ok(r) => {
                        let _ = ready_tx.send(Ok(()));
                        r
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return MpcStats::default();
                    }
                };
                // One step per knot of the plan: the step times never grow the buffer.
                let mut times = Vec::with_capacity(plan.knots.len());
                let mut stats = MpcStats::default();
                loop {
                    match inbox.pop() {
                        Ok(req) => {
                            let slice = runner.step(&req);
                            times.push(slice.solve_ns as f64 * 1e-6);
                            stats.steps += 1;
                            stats.failed += u64::from(slice.failed);
                            if outbox.push(slice).is_err() {
                                stats.dropped += 1;
                            }
                        }
                        Err(_) if inbox.is_abandoned() => break,
                        Err(_) => std::thread::sleep(IDLE_SLEEP),
                    }
                }
                times.sort_by(f64::total_cmp);
                let pct =
                    |p: f64| times.get(((times.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(f64::NAN);
                stats.solve_p50_ms = pct(0.5);
                stats.solve_p99_ms = pct(0.99);
                stats.solve_max_ms = times.last().copied().unwrap_or(f64::NAN);
                stats
            })
            .map_err(|e| WholeBodyError::Thread(e.to_string()))?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(MpcThread { requests, plans, handle: Some(handle) }),
            Ok(Err(e)) => Err(WholeBodyError::Plan(e)),
            Err(_) => Err(WholeBodyError::Thread("it ended before its MPC was built".into())),
        }
    }

    /// Ask for a step (never blocks; `false` when the ring is full).
    pub fn request(&mut self, req: StepRequest) -> bool {
        self.requests.push(req).is_ok()
    }

    /// The next plan handed over, if any (never blocks).
    pub fn receive(&mut self) -> Option<PlanSlice> {
        self.plans.pop().ok()
    }

    /// Stop the thread (after its step in progress) and collect its step times.
    pub fn finish(mut self) -> MpcStats {
        let Some(handle) = self.handle.take() else { return MpcStats::default() };
        drop(self);
        handle.join().unwrap_or_default()
    }
}

/// A logged run's MPC thread, replayed: each step is computed when it was requested (the
/// thread stepped its requests in order, from nothing else), and its plan is delivered at the
/// tick the log says it arrived.
struct Replayed {
    runner: MpcRunner,
    /// The logged hand-offs, by tick.
    handoffs: Vec<HandOff>,
    /// Plans computed and not yet delivered, in request order.
    computed: VecDeque<PlanSlice>,
    /// The tick being delivered and how many of its logged arrivals were taken.
    delivering: (u64, usize),
}

impl Replayed {
    fn logged(&self, tick: u64) -> HandOff {
        usize::try_from(tick).ok().and_then(|t| self.handoffs.get(t)).copied().unwrap_or_default()
    }

    /// A request at `tick`: stepped now if the logged run's ring took it.
    fn request(&mut self, tick: u64, req: &StepRequest) -> bool {
        let sent = self.logged(tick).requested.unwrap_or(false);
        if sent {
            let slice = self.runner.step(req);
            self.computed.push_back(slice);
        }
        sent
    }

    /// The next plan the logged run took at `tick`; plans its ring dropped are skipped.
    fn next_plan(&mut self, tick: u64) -> Option<PlanSlice> {
        if self.delivering.0 != tick {
            self.delivering = (tick, 0);
        }
        let arrivals = self.logged(tick).received;
        while let Some(&Some(knot)) = arrivals.get(self.delivering.1) {
            self.delivering.1 += 1;
            while let Some(slice) = self.computed.pop_front() {
                if u32::try_from(slice.knot).ok() == Some(knot) {
                    return Some(slice);
                }
            }
        }
        None
    }
}

/// Where the MPC runs.
enum Executor {
    InTick(Box<MpcRunner>),
    Thread(MpcThread),
    Replayed(Box<Replayed>),
}

impl Executor {
    /// Hand a step request to the MPC thread (or the replayed one): whether it was taken.
    fn send(&mut self, tick: u64, req: &StepRequest) -> bool {
        match self {
            Executor::Thread(t) => t.request(*req),
            Executor::Replayed(r) => r.request(tick, req),
            Executor::InTick(_) => false,
        }
    }

    /// The next plan handed over at `tick`, if any (never blocks).
    fn next_plan(&mut self, tick: u64) -> Option<PlanSlice> {
        match self {
            Executor::Thread(t) => t.receive(),
            Executor::Replayed(r) => r.next_plan(tick),
            Executor::InTick(_) => None,
        }
    }
}

/// Where the task is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Waiting for the mode to become `balancing`.
    Waiting,
    /// Balancing: the plan starts at tick `start`.
    Running { start: u64 },
    /// The offline plan ran to its end; its last knot is held.
    Done,
    /// Dropped (station keeping or a stop): the robot holds where it was.
    Dropped,
}

/// What the control side counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunCounts {
    pub requested: u64,
    pub on_time: u64,
    pub late: u64,
    pub failed: u64,
    /// Valid plans taken into use (on time or late).
    pub used: u64,
    /// Tick the phase became `Running`, `Done`, `Dropped`.
    pub started_tick: Option<u64>,
    pub done_tick: Option<u64>,
    pub dropped_tick: Option<u64>,
}

/// The control side of a whole-body task.
pub struct WholeBodyRun {
    plan: Plan,
    offline_lean: Vec<[f64; 2]>,
    executor: Executor,
    start_ticks: u64,
    deadline_ticks: u64,
    period: f64,
    phase: Phase,
    current: Option<PlanSlice>,
    requested: Option<usize>,
    /// The knot whose plan is awaited, and the tick of its deadline.
    pending: Option<(usize, u64)>,
    counts: RunCounts,
    /// This tick's hand-off.
    handoff: HandOff,
}

impl WholeBodyRun {
    /// Solve the offline plan of `config.plan.task` (before the loop starts) and start its MPC.
    /// With `replay` (the logged hand-offs of a run with the MPC thread), the thread's steps
    /// are replayed instead.
    pub fn new(config: &Config, model: &Model, replay: Option<Vec<HandOff>>) -> Result<WholeBodyRun, WholeBodyError> {
        let task = daemon_task(&config.plan.task)?;
        let mut planner = Planner::new(model, &task)?;
        let plan = planner.solve(None, &mut |_| {})?;
        let planned = plan.knots.iter().map(|k| k.q[LEAN_X].hypot(k.q[LEAN_Y])).fold(0.0, f64::max).to_degrees();
        if planned >= config.supervisor.lean_limit_deg {
            return Err(WholeBodyError::LeansTooFar {
                task: config.plan.task.clone(),
                planned_deg: planned,
                limit_deg: config.supervisor.lean_limit_deg,
            });
        }
        let mpc = MpcConfig::default();
        let executor = match (config.plan.mpc_thread, replay) {
            (true, Some(handoffs)) => Executor::Replayed(Box::new(Replayed {
                runner: MpcRunner::new(model, &task, &plan, mpc)?,
                handoffs,
                computed: VecDeque::new(),
                delivering: (0, 0),
            })),
            (true, None) => Executor::Thread(MpcThread::start(model, &task, &plan, mpc, &config.realtime.cpus)?),
            (false, _) => Executor::InTick(Box::new(MpcRunner::new(model, &task, &plan, mpc)?)),
        };
        let mut data = Data::new(model);
        let offline_lean = plan.knots.iter().map(|k| virtual_lean(model, &mut data, &k.q)).collect();
        let period = config.period();
        Ok(WholeBodyRun {
            plan,
            offline_lean,
            executor,
            start_ticks: (config.plan.start_s / period).round() as u64,
            deadline_ticks: ((config.plan.mpc_deadline_ms * 1e-3 / period).ceil() as u64).max(1),
            period,
            phase: Phase::Waiting,
            current: None,
            requested: None,
            pending: None,
            counts: RunCounts::default(),
            handoff: HandOff::default(),
        })
    }

    pub fn plan(&self) -> &Plan {
        &self.plan
    }
    pub fn phase(&self) -> Phase {
        self.phase
    }
    pub fn counts(&self) -> &RunCounts {
        &self.counts
    }
    /// What crossed the MPC rings in the last tick.
    pub fn handoff(&self) -> HandOff {
        self.handoff
    }
    /// The plan in use (the last valid MPC step).
    pub fn current(&self) -> Option<&PlanSlice> {
        self.current.as_ref()
    }

    /// Stop the MPC thread and collect its step times (`None` in-tick).
    pub fn finish(self) -> Option<MpcStats> {
        match self.executor {
            Executor::Thread(t) => Some(t.finish()),
            Executor::InTick(_) | Executor::Replayed(_) => None,
        }
    }

    /// Before the executive's tick `tick`: follow the plan (or drop it and hold), given the
    /// last admitted frame, the ball position estimated from it, and the supervisor's mode.
    pub fn drive(
        &mut self,
        tick: u64,
        frame: &SensorFrame,
        ball: [f64; 2],
        stack: &mut BallbotStack,
        supervisor: &mut Supervisor,
    ) {
        self.handoff = HandOff::default();
        let mode = supervisor.mode();
        let start = match (self.phase, mode) {
            (Phase::Done | Phase::Dropped, _) => return,
            (Phase::Waiting, Mode::Balancing) => {
                let start = tick.saturating_add(self.start_ticks);
                self.phase = Phase::Running { start };
                self.counts.started_tick = Some(start);
                start
            }
            (Phase::Waiting, Mode::OnLegs | Mode::Transition) => return,
            (Phase::Running { start }, Mode::Balancing) => start,
            _ => {
                self.drop_plan(tick, frame, ball, stack);
                return;
            }
        };
        while let Some(slice) = self.executor.next_plan(tick) {
            self.arrive(&slice, supervisor);
        }
        if self.pending.is_some_and(|(_, deadline)| tick >= deadline) {
            self.pending = None;
            report(&mut self.counts, supervisor, MpcOutcome::Late);
        }
        if supervisor.mode() != Mode::Balancing {
            self.drop_plan(tick, frame, ball, stack);
            return;
        }
        let Some(elapsed) = tick.checked_sub(start) else { return };
        let tp = elapsed as f64 * self.period;
        let dt = self.plan.dt;
        let knots = self.plan.knots.len();
        let knot = (tp / dt + 1e-9).floor() as usize;
        if knot + 1 >= knots {
            self.hold_final(stack, tp);
            self.phase = Phase::Done;
            self.counts.done_tick = Some(tick);
            return;
        }
        if self.requested != Some(knot) {
            self.requested = Some(knot);
            self.counts.requested += 1;
            let req = StepRequest { knot, arm_q: frame.arm_position };
            if let Executor::InTick(runner) = &mut self.executor {
                let slice = runner.step(&req);
                let outcome = if slice.failed { MpcOutcome::Failed } else { MpcOutcome::OnTime };
                report(&mut self.counts, supervisor, outcome);
                accept(&mut self.current, &mut self.counts, &slice);
            } else {
                if self.pending.take().is_some() {
                    report(&mut self.counts, supervisor, MpcOutcome::Late);
                }
                // A full ring leaves the request unsent: its deadline passes and reports it.
                self.handoff.requested = Some(self.executor.send(tick, &req));
                self.pending = Some((knot, tick.saturating_add(self.deadline_ticks)));
            }
            if supervisor.mode() != Mode::Balancing {
                self.drop_plan(tick, frame, ball, stack);
                return;
            }
        }
        self.follow(stack, tp);
    }

    /// A plan handed over by the MPC thread: the awaited one reports its step to the
    /// supervisor; a valid newer one is taken into use.
    fn arrive(&mut self, slice: &PlanSlice, supervisor: &mut Supervisor) {
        self.handoff.note_received(slice.knot);
        if self.pending.is_some_and(|(k, _)| k == slice.knot) {
            self.pending = None;
            let outcome = if slice.failed { MpcOutcome::Failed } else { MpcOutcome::OnTime };
            report(&mut self.counts, supervisor, outcome);
        }
        accept(&mut self.current, &mut self.counts, slice);
    }

    /// References at plan time `tp` from the current MPC plan (the offline plan before the
    /// first one arrives).
    fn follow(&self, stack: &mut BallbotStack, tp: f64) {
        let dt = self.plan.dt;
        let (q, v, lean, rate) = match &self.current {
            Some(c) => {
                let s = (tp / dt - c.knot as f64).max(0.0);
                let last = c.len.saturating_sub(1);
                let i = (s.floor() as usize).min(last);
                let f = (s - i as f64).min(1.0);
                let a = c.q.get(i);
                let b = c.q.get((i + 1).min(last));
                let v = c.v.get((i + 1).min(last));
                let (lean, rate) = along(c.lean.get(..c.len).unwrap_or(&[]), s, dt);
                match (a, b, v) {
                    (Some(a), Some(b), Some(v)) => (interpolate(a, b, f), *v, lean, rate),
                    _ => return,
                }
            }
            None => {
                let s = (tp / dt).max(0.0);
                let last = self.plan.knots.len().saturating_sub(1);
                let k = (s.floor() as usize).min(last);
                let f = s - k as f64;
                let (Some(a), Some(b)) = (self.plan.knots.get(k), self.plan.knots.get((k + 1).min(last))) else {
                    return;
                };
                let (lean, rate) = along(&self.offline_lean, s, dt);
                (interpolate(&fixed(&a.q), &fixed(&b.q), f), fixed(&b.v), lean, rate)
            }
        };
        stack.set_lean_feedforward(lean, rate);
        set_references(stack, &q, &v);
    }

    /// The plan's last knot, at rest.
    fn hold_final(&self, stack: &mut BallbotStack, tp: f64) {
        let Some(k) = self.plan.knots.last() else { return };
        let (lean, _) = along(&self.offline_lean, tp / self.plan.dt, self.plan.dt);
        stack.set_lean_feedforward(lean, [0.0; 2]);
        set_references(stack, &fixed(&k.q), &[0.0; MAX_NV]);
    }

    /// Station keeping: the ball held where it is, the yaw where it is, the arms at their
    /// measured joints, at rest.
    fn drop_plan(&mut self, tick: u64, frame: &SensorFrame, ball: [f64; 2], stack: &mut BallbotStack) {
        self.phase = Phase::Dropped;
        self.pending = None;
        self.counts.dropped_tick = Some(tick);
        stack.cancel_ball_move();
        stack.set_lean_feedforward([0.0; 2], [0.0; 2]);
        let r = stack.references_mut();
        r.ball = ball;
        r.ball_vel = [0.0; 2];
        r.yaw = frame.yaw;
        r.yaw_rate = 0.0;
        r.arm_q = frame.arm_position;
        r.arm_qd = [0.0; MAX_ARM];
    }
}

fn report(counts: &mut RunCounts, supervisor: &mut Supervisor, outcome: MpcOutcome) {
    match outcome {
        MpcOutcome::OnTime => counts.on_time += 1,
        MpcOutcome::Late => counts.late += 1,
        MpcOutcome::Failed => counts.failed += 1,
    }
    supervisor.report_mpc(outcome);
}

/// A valid plan newer than the one in use replaces it.
fn accept(current: &mut Option<PlanSlice>, counts: &mut RunCounts, slice: &PlanSlice) {
    if !slice.failed && current.is_none_or(|c| slice.knot > c.knot) {
        *current = Some(*slice);
        counts.used += 1;
    }
}

fn fixed(x: &[f64]) -> [f64; MAX_NV] {
    let mut out = [0.0; MAX_NV];
    for (d, s) in out.iter_mut().zip(x) {
        *d = *s;
    }
    out
}

fn interpolate(a: &[f64; MAX_NV], b: &[f64; MAX_NV], f: f64) -> [f64; MAX_NV] {
    let mut out = [0.0; MAX_NV];
    for ((o, a), b) in out.iter_mut().zip(a).zip(b) {
        *o = a + f * (b - a);
    }
    out
}

/// Ball, yaw and arm references from a configuration and velocity of the plan.
fn set_references(stack: &mut BallbotStack, q: &[f64; MAX_NV], v: &[f64; MAX_NV]) {
    let r = stack.references_mut();
    r.ball = [q[BALL_X], q[BALL_Y]];
    r.ball_vel = [v[BALL_X], v[BALL_Y]];
    r.yaw = q[YAW];
    r.yaw_rate = v[YAW];
    for (d, s) in r.arm_q.iter_mut().zip(q.iter().skip(ARM0)) {
        *d = *s;
    }
    for (d, s) in r.arm_qd.iter_mut().zip(v.iter().skip(ARM0)) {
        *d = *s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PLAN_TASKS;
    use ballbot_sim::Variant;

    #[test]
    fn the_mpc_thread_leaves_the_control_threads_fifo_class_and_cpu() {
        let policy = std::thread::spawn(|| {
            // SAFETY: the calling thread; valid plain data.
            let fifo =
                unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &libc::sched_param { sched_priority: 1 }) } == 0;
            leave_realtime(&[0]);
            // SAFETY: as above.
            let (policy, mut set) = unsafe { (libc::sched_getscheduler(0), std::mem::zeroed::<libc::cpu_set_t>()) };
            // SAFETY: as above.
            let ok = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } == 0;
            // SAFETY: index 0 < CPU_SETSIZE.
            let on_0 = unsafe { libc::CPU_ISSET(0, &set) };
            (fifo, policy, ok, on_0)
        })
        .join()
        .unwrap_or_else(|_| panic!("thread"));
        // SAFETY: a plain query.
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        println!("SCHED_FIFO granted here: {}", policy.0);
        assert_eq!(policy.1, libc::SCHED_OTHER);
        assert!(policy.2);
        assert_eq!(policy.3, online <= 1, "off the control thread's CPU 0 when another is online");
    }

    #[test]
    fn every_configurable_task_is_an_experiment_and_others_are_refused() {
        assert!(PLAN_TASKS.iter().all(|t| experiment(t).is_some()));
        assert!(matches!(daemon_task("wb-moon"), Err(WholeBodyError::UnknownTask(_))));
        let t = daemon_task("wb-single-ee").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(t.payload_kg, [0.0; 2]);
    }

    #[test]
    fn a_step_starts_from_its_own_prediction_with_the_arms_measured_and_a_failed_one_keeps_the_last_plan() {
        let model = Model::from_urdf_str(Variant::SevenDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        let task = daemon_task("wb-near-ee").unwrap_or_else(|e| panic!("{e}"));
        let plan =
            Planner::new(&model, &task).and_then(|mut p| p.solve(None, &mut |_| {})).unwrap_or_else(|e| panic!("{e}"));
        let mut r = MpcRunner::new(&model, &task, &plan, MpcConfig::default()).unwrap_or_else(|e| panic!("{e}"));
        let arms = [0.01; MAX_ARM];
        let s0 = r.step(&StepRequest { knot: 0, arm_q: arms });
        assert!(!s0.failed);
        assert_eq!(s0.len, MAX_KNOTS);
        // The first step's base is the offline plan's; the arms are the measured ones.
        assert_eq!(s0.q[0][..NB], plan.knots[0].q[..NB]);
        assert_eq!(s0.q[0][ARM0..], arms[..]);
        let s1 = r.step(&StepRequest { knot: 1, arm_q: arms });
        assert_eq!(s1.q[0][..NB], s0.q[1][..NB], "base from the last plan's prediction");
        assert_eq!(s1.v[0], s0.v[1], "every velocity from the prediction");
        let mut bad = arms;
        bad[3] = f64::NAN;
        let s2 = r.step(&StepRequest { knot: 2, arm_q: bad });
        assert!(s2.failed);
        // The failed step is not a prediction: the next starts from the last valid plan's.
        let s3 = r.step(&StepRequest { knot: 3, arm_q: arms });
        assert!(!s3.failed);
        assert_eq!(s3.q[0][..NB], s1.q[2][..NB]);
        assert!(s3.solve_ns > 0);
        assert!(s3.lean.iter().take(s3.len).all(|l| l.iter().all(|x| x.is_finite())));
    }
}
