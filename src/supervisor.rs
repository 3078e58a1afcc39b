//! The supervisor: one state machine (on legs -> transition -> balancing -> safe stop ->
//! e-stop) that owns every fault reaction of the daemon (SPEC.md §4 executive, §9). It runs
//! inside the executive's tick ([`Supervise`]): it judges each sensor frame before the
//! controllers see it and each command before the transport sends it. No allocation, no
//! panics: the events of a tick go into a fixed buffer the daemon drains into the log.

use ballbot_arms::Arm;
use ballbot_io::{ActuatorCommand, DriverLinks, LegCommand, LinkStats, SensorFrame, MAX_ARM, MAX_DRIVERS};
use ballbot_model::ballbot::ActuatorLimits;

use crate::config::SupervisorConfig;
use crate::executive::Supervise;

/// Operating mode.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Statically stable on the deployed legs (4.6.1): drive and yaw torques off, arms active.
    OnLegs = 0,
    /// Legs lifting, the balance controller running; becomes `Balancing` after `transition_s`.
    Transition = 1,
    Balancing = 2,
    /// Holding station on the balance controller (references frozen), then the legs go down;
    /// latched until a reset.
    SafeStop = 3,
    /// Every torque cut, legs down; latched until a reset.
    EStop = 4,
    /// Balancing with the whole-body plan dropped after a streak of late or failed MPC steps
    /// (6.3.2): the ball held where it was, the arms at their joint hold. `Balance` resumes.
    StationKeeping = 5,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::OnLegs => "on-legs",
            Mode::Transition => "transition",
            Mode::Balancing => "balancing",
            Mode::SafeStop => "safe-stop",
            Mode::EStop => "e-stop",
            Mode::StationKeeping => "station-keeping",
        }
    }
}

/// What went wrong.
#[repr(u8)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// Sensor frames missed their deadline (count: the boards whose frame is missing); a
    /// board's channels keep their last values, and without the base's frame (or any frame)
    /// the last command is reused.
    FrameLost = 0,
    /// `max_lost_frames` consecutive frames lost (or unusable), or the base board's frames
    /// lost: no sensors to balance on.
    DriverSilence = 1,
    /// Frames rejected by the transport (length, version, CRC): counted, never acted on.
    CorruptFrame = 2,
    /// Frames whose sequence number is not newer than the last: counted, never acted on.
    ReplayedFrame = 3,
    /// Frames from an address that is no configured driver: counted, never acted on.
    ForeignFrame = 4,
    /// A non-finite IMU or encoder reading: the frame is not acted on (counts as lost).
    ImuNonFinite = 5,
    /// IMU reading beyond its physical range: the frame is not acted on (counts as lost).
    ImuOutOfRange = 6,
    /// `imu_stuck_ticks` bit-identical IMU readings.
    ImuStuck = 7,
    /// Drive or yaw torque at its limit for `saturation_ticks`.
    TorqueSaturation = 8,
    /// Tilt beyond `lean_limit_deg`.
    LeanLimit = 9,
    /// Tilt beyond `estop_lean_deg`.
    LeanEStop = 10,
    /// `overrun_streak` consecutive ticks past their deadline.
    OverrunStreak = 11,
    /// An operator command was rejected.
    BadCommand = 12,
    /// The controllers produced a non-finite torque.
    ControllerNonFinite = 13,
    /// An MPC step was not handed to the control loop by its deadline: the last valid plan
    /// is kept.
    MpcDeadline = 14,
    /// An MPC step failed to solve: the last valid plan is kept.
    MpcFailed = 15,
    /// `max_lost_frames` consecutive frames of one arm-joint board lost: the base still
    /// reports, so the safe stop holds station before the legs go down.
    JointDriverSilence = 16,
    /// A reading its body cannot produce: changed faster than it can since the last accepted
    /// frame (a lean beyond the IMU's rate range, an arm joint beyond the fastest joint's speed),
    /// or an arm joint torque beyond its actuator's peak: the frame is not acted on (counts as
    /// lost).
    ImplausibleFrame = 17,
    /// The base board read the legs down for `LEGS_MISMATCH_S` while they were to be up (its
    /// own watchdog lowered them, or it refused the daemon's commands): the robot stands on
    /// its legs, so the stop lowers them at once.
    LegsMismatch = 18,
    /// The loop started a tick `stall_ms` or more after the last one (the process was held off
    /// the CPU or stopped): what it balanced on is stale.
    Stall = 19,
    /// Frames outside a board's session window: too far ahead of its last accepted one, or of
    /// a session not (yet) opened. Counted, never acted on.
    OutOfWindowFrame = 20,
    /// Intact frames without the link key's tag. Counted, never acted on.
    UnauthenticatedFrame = 21,
    /// A board says it refused datagrams sent to it as commands (a driver event, with how
    /// many since its last frame).
    CommandsRefused = 22,
    /// The base board says it applied none of the daemon's commands for `max_lost_frames`
    /// periods (lost or refused): its own watchdog is lowering the legs, so the stop lowers
    /// them at once.
    CommandsUnapplied = 23,
    /// A joint board says so: the stop holds station before the legs go down.
    JointCommandsUnapplied = 24,
    /// A board opened a new session (it restarted): a driver event.
    BoardRestarted = 25,
}

impl Fault {
    /// A safe stop for this fault lowers the legs at once instead of holding station: the
    /// sensors it would balance on are gone, or the robot already stands on its legs.
    fn lowers_legs_at_once(self) -> bool {
        matches!(self, Fault::DriverSilence | Fault::ImuStuck | Fault::LegsMismatch | Fault::CommandsUnapplied)
    }

    pub fn name(self) -> &'static str {
        match self {
            Fault::FrameLost => "frame-lost",
            Fault::DriverSilence => "driver-silence",
            Fault::CorruptFrame => "corrupt-frame",
            Fault::ReplayedFrame => "replayed-frame",
            Fault::ForeignFrame => "foreign-frame",
            Fault::ImuNonFinite => "imu-non-finite",
            Fault::ImuOutOfRange => "imu-out-of-range",
            Fault::ImuStuck => "imu-stuck",
            Fault::TorqueSaturation => "torque-saturation",
            Fault::LeanLimit => "lean-limit",
            Fault::LeanEStop => "lean-estop",
            Fault::OverrunStreak => "overrun-streak",
            Fault::BadCommand => "bad-command",
            Fault::ControllerNonFinite => "controller-non-finite",
            Fault::MpcDeadline => "mpc-deadline",
            Fault::MpcFailed => "mpc-failed",
            Fault::JointDriverSilence => "joint-driver-silence",
            Fault::ImplausibleFrame => "implausible-frame",
            Fault::LegsMismatch => "legs-mismatch",
            Fault::Stall => "stall",
            Fault::OutOfWindowFrame => "out-of-window-frame",
            Fault::UnauthenticatedFrame => "unauthenticated-frame",
            Fault::CommandsRefused => "commands-refused",
            Fault::CommandsUnapplied => "commands-unapplied",
            Fault::JointCommandsUnapplied => "joint-commands-unapplied",
            Fault::BoardRestarted => "board-restarted",
        }
    }
}

/// What a supervisor event says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EventKind {
    /// A fault, with how many occurrences this tick.
    Fault { fault: Fault, count: u32 },
    /// The mode changed, and why.
    Mode { from: Mode, to: Mode, cause: Cause },
    /// A fault of one driver board (`driver`: its index in the config's list).
    Driver { driver: u8, fault: Fault, count: u32 },
    /// Joint `joint` (1-based, the URDF's `{arm}_j{joint}`) of `arm` entered its soft-limit
    /// zone, where the safety check (4.4.1) holds it off its hard limit. Raised once per entry.
    JointLimit { arm: Arm, joint: u8 },
}

/// Why the mode changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cause {
    Request(Request),
    Fault(Fault),
    /// `transition_s` elapsed with the legs up.
    TransitionDone,
    /// `hold_s` elapsed: the legs go down.
    HoldDone,
}

/// One supervisor event.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Event {
    pub tick: u64,
    pub kind: EventKind,
}

/// Operator requests.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Request {
    /// Lift the legs and balance (from on-legs).
    Balance,
    /// Hold station, then legs down (SIGTERM, an operator stop).
    Stop,
    /// Cut every torque now.
    EStop,
    /// Leave a latched safe stop or e-stop for on-legs (legs must be down).
    Reset,
}

/// How one MPC step went, as the control loop saw it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MpcOutcome {
    /// A valid plan arrived by its deadline.
    OnTime,
    /// No plan by the deadline.
    Late,
    /// The step failed to solve.
    Failed,
}

/// Events one tick can hold; more are counted in [`Supervisor::events_dropped`].
pub const MAX_EVENTS: usize = 8;

/// Counters of every fault since start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounts {
    /// Frames lost: per driver board on a link with boards (their sum), else periods.
    pub lost: u64,
    pub corrupt: u64,
    pub replayed: u64,
    pub out_of_window: u64,
    pub unauthenticated: u64,
    pub foreign: u64,
    /// Datagrams the boards say they refused as commands.
    pub commands_refused: u64,
    /// Sessions the boards opened after their first (restarts).
    pub board_restarts: u64,
    /// Datagrams the link's receive buffer dropped unread (the daemon was held off the CPU
    /// longer than the buffer holds).
    pub overflow: u64,
    pub imu_invalid: u64,
    /// Frames whose readings the robot cannot produce ([`Fault::ImplausibleFrame`]).
    pub implausible: u64,
    pub saturated_ticks: u64,
    pub overruns: u64,
    /// Ticks the loop started `stall_ms` or more after the last.
    pub stalls: u64,
    pub bad_commands: u64,
    pub mpc_late: u64,
    pub mpc_failed: u64,
}

pub struct Supervisor {
    config: SupervisorConfig,
    /// The actuators' limits (Table 4.3 for the 7-DOF arms): saturation and plausibility.
    limits: ActuatorLimits,
    period: f64,
    mode: Mode,
    /// Tick the mode was entered.
    since: u64,
    /// Safe stop: legs down (true) or still holding station.
    legs_phase: bool,
    link: LinkStats,
    loss_run: u32,
    /// Per driver board: counters at the last tick and the run of lost frames.
    drivers: DriverLinks,
    driver_runs: [u32; MAX_DRIVERS],
    /// Per board: its last frame said it applied no command for `max_lost_frames` periods.
    unapplied: [bool; MAX_DRIVERS],
    stuck_run: u32,
    last_imu: Option<[u64; 5]>,
    saturation_run: u32,
    overrun_run: u32,
    overrun_pending: bool,
    stall_pending: bool,
    /// Consecutive late or failed MPC steps.
    mpc_run: u32,
    counts: FaultCounts,
    events: [Event; MAX_EVENTS],
    n_events: usize,
    events_dropped: u64,
    /// The tick being judged, and the next one (a request between ticks takes effect there).
    tick: u64,
    next: u64,
    /// Arm joints in their soft-limit zone at the last [`Supervisor::note_joint_limits`].
    limit_zone: u32,
    /// The last frame acted on and the ticks since: what the next reading is judged against.
    last_accepted: Option<(SensorFrame, u64)>,
    /// Consecutive frames that read the legs down while they were to be up.
    legs_run: u32,
    /// Per arm joint, the tick it was last in its zone.
    limit_seen: [Option<u64>; MAX_ARM],
    /// `LIMIT_APPROACH_QUIET` and `LEGS_MISMATCH_S` in ticks.
    limit_quiet_ticks: u64,
    legs_mismatch_ticks: u32,
}

/// What a lean reading may differ from the last accepted one beyond the IMU's rate range over
/// the time between them (rad): its noise and quantisation (Table A.1), several times over.
const LEAN_NOISE: f64 = 0.005;
/// How long the legs may read down while they are to be up (s): beyond the retraction's own
/// time after the transition.
const LEGS_MISMATCH_S: f64 = 0.2;

/// The fastest an arm joint turns (rad/s): above Table 4.3's fastest, the wrists' 8.9 rad/s, and
/// one bound for every joint, since Table 4.3's speeds bound what a motor drives, not how fast a
/// joint is back-driven: gravity, a push or the other joints turn it faster (the simulated right
/// shoulder at 4 rad/s, 1.8 times its 2.2 rad/s, in `daemon_joint_limits`), and frames judged
/// against a last accepted one that real motion outruns would all be refused.
const MAX_ARM_JOINT_RATE: f64 = 12.0;
/// How far beyond its actuator's peak torque (Table 4.3) an arm joint's torque sensor may read:
/// it reads what the link transmits, and against a push or an impact the gear's friction and the
/// rotor's reflected inertia add to the motor's peak, but not half of it (Table A.1's sensors
/// themselves stop at 200, 80 and 20 N m, 1.7, 0.8 and 1.05 times the peaks). The motor's current
/// loop (10 kHz) swings its whole range within a tick, so no bound on the change per tick is
/// tighter than this one.
const ARM_TORQUE_MARGIN: f64 = 1.5;
/// What an arm encoder reading may differ beyond that (rad): its noise, several times over.
const ENCODER_NOISE: f64 = 0.005;

/// A joint that re-enters its soft-limit zone within this time of leaving it (s) continues the
/// same approach: held off its limit it crosses in and out many times a second, and with its
/// reference clamped to the soft limit it rests there, creeping out and back over seconds.
const LIMIT_APPROACH_QUIET: f64 = 3.0;

impl Supervisor {
    /// Starts on the legs.
    pub fn new(config: SupervisorConfig, limits: ActuatorLimits, period: f64) -> Supervisor {
        let blank = Event { tick: 0, kind: EventKind::Fault { fault: Fault::FrameLost, count: 0 } };
        Supervisor {
            config,
            limits,
            period,
            mode: Mode::OnLegs,
            since: 0,
            legs_phase: true,
            link: LinkStats::default(),
            loss_run: 0,
            drivers: DriverLinks::default(),
            driver_runs: [0; MAX_DRIVERS],
            unapplied: [false; MAX_DRIVERS],
            stuck_run: 0,
            last_imu: None,
            saturation_run: 0,
            overrun_run: 0,
            overrun_pending: false,
            stall_pending: false,
            mpc_run: 0,
            counts: FaultCounts::default(),
            events: [blank; MAX_EVENTS],
            n_events: 0,
            events_dropped: 0,
            tick: 0,
            next: 0,
            limit_zone: 0,
            limit_seen: [None; MAX_ARM],
            limit_quiet_ticks: (LIMIT_APPROACH_QUIET / period).ceil() as u64,
            legs_mismatch_ticks: (LEGS_MISMATCH_S / period).ceil() as u32,
            last_accepted: None,
            legs_run: 0,
        }
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }
    /// In safe stop, whether the legs phase has begun.
    pub fn legs_phase(&self) -> bool {
        self.legs_phase
    }
    pub fn counts(&self) -> &FaultCounts {
        &self.counts
    }
    /// The events since the last [`Supervisor::clear_events`].
    pub fn events(&self) -> &[Event] {
        self.events.get(..self.n_events).unwrap_or(&[])
    }
    /// Forget the events (the daemon logs them after every tick, then clears).
    pub fn clear_events(&mut self) {
        self.n_events = 0;
    }
    pub fn events_dropped(&self) -> u64 {
        self.events_dropped
    }
    /// Current run of consecutive lost or unusable frames.
    pub fn loss_run(&self) -> u32 {
        self.loss_run
    }
    /// Current runs of consecutive lost frames per driver board (config order).
    pub fn driver_runs(&self) -> &[u32] {
        self.driver_runs.get(..self.drivers.n).unwrap_or(&[])
    }

    /// On the ball with the legs up: every mode the balance controller drives.
    pub fn upright(&self) -> bool {
        matches!(self.mode, Mode::Transition | Mode::Balancing | Mode::StationKeeping)
    }

    /// Current run of consecutive late or failed MPC steps.
    pub fn mpc_run(&self) -> u32 {
        self.mpc_run
    }

    /// How the MPC step of this knot went (the control loop reports each knot once). A late
    /// or failed step is an event; `mpc_fault_streak` of them in a row while balancing fall
    /// back to station keeping.
    pub fn report_mpc(&mut self, outcome: MpcOutcome) {
        self.tick = self.next;
        let fault = match outcome {
            MpcOutcome::OnTime => {
                self.mpc_run = 0;
                return;
            }
            MpcOutcome::Late => {
                self.counts.mpc_late += 1;
                Fault::MpcDeadline
            }
            MpcOutcome::Failed => {
                self.counts.mpc_failed += 1;
                Fault::MpcFailed
            }
        };
        self.fault(fault, 1);
        self.mpc_run = self.mpc_run.saturating_add(1);
        if self.mpc_run >= self.config.mpc_fault_streak && self.mode == Mode::Balancing {
            self.enter(Mode::StationKeeping, Cause::Fault(fault));
        }
    }

    /// Stopped with the legs down (where SIGTERM may exit).
    pub fn at_rest(&self, frame: &SensorFrame) -> bool {
        frame.legs_deployed != 0 && matches!(self.mode, Mode::OnLegs | Mode::SafeStop | Mode::EStop)
    }

    /// The next tick ends past its deadline (the real-time clock reports it before the tick).
    pub fn note_overrun(&mut self, overran: bool) {
        self.overrun_pending = overran;
    }

    /// The loop stalled before the next tick (the wall clock reports it before the tick).
    pub fn note_stall(&mut self, stalled: bool) {
        self.stall_pending = stalled;
    }

    /// An operator request; `Err` names why it is refused in this mode (also an event).
    pub fn request(&mut self, r: Request) -> Result<(), &'static str> {
        self.tick = self.next;
        let refused = match (r, self.mode) {
            (Request::EStop, Mode::EStop) => None,
            (Request::EStop, _) => {
                self.enter(Mode::EStop, Cause::Request(r));
                None
            }
            (Request::Stop, Mode::Transition | Mode::Balancing | Mode::StationKeeping) => {
                self.enter(Mode::SafeStop, Cause::Request(r));
                None
            }
            (Request::Stop, _) => None,
            (Request::Balance, Mode::OnLegs) => {
                self.enter(Mode::Transition, Cause::Request(r));
                None
            }
            (Request::Balance, Mode::StationKeeping) => {
                self.mpc_run = 0;
                self.enter(Mode::Balancing, Cause::Request(r));
                None
            }
            (Request::Balance, Mode::Transition | Mode::Balancing) => None,
            (Request::Balance, _) => Some("balance refused: a safe stop or e-stop is latched (reset first)"),
            (Request::Reset, Mode::SafeStop | Mode::EStop) if self.legs_phase => {
                self.enter(Mode::OnLegs, Cause::Request(r));
                None
            }
            (Request::Reset, Mode::SafeStop | Mode::EStop) => Some("reset refused: the legs are not down yet"),
            (Request::Reset, _) => Some("reset refused: nothing is latched"),
        };
        match refused {
            None => Ok(()),
            Some(reason) => {
                self.reject_command();
                Err(reason)
            }
        }
    }

    /// The arm joints in their soft-limit zone after this tick's arm loop (bit `i`: arm joint
    /// `i`, left arm first, arms of `arm_dof` joints; `BallbotStack::joint_limit_zone`): each
    /// approach of a joint to its limit (its entry into the zone after
    /// `LIMIT_APPROACH_QUIET` outside it) raises one event.
    pub fn note_joint_limits(&mut self, zone: u32, arm_dof: usize) {
        let entered = zone & !self.limit_zone;
        self.limit_zone = zone;
        for i in 0..MAX_ARM {
            if zone & (1 << i) == 0 {
                continue;
            }
            let last = self.limit_seen.get_mut(i).and_then(|seen| seen.replace(self.tick));
            let new_approach = last.is_none_or(|t| self.tick.saturating_sub(t) > self.limit_quiet_ticks);
            if entered & (1 << i) != 0 && new_approach {
                let (arm, joint) = if i < arm_dof { (Arm::Left, i) } else { (Arm::Right, i - arm_dof) };
                self.push(EventKind::JointLimit { arm, joint: u8::try_from(joint + 1).unwrap_or(u8::MAX) });
            }
        }
    }

    /// An operator command was refused at the edge (bad target, refused request): counted.
    pub fn reject_command(&mut self) {
        self.counts.bad_commands += 1;
        self.fault(Fault::BadCommand, 1);
    }

    fn push(&mut self, kind: EventKind) {
        match self.events.get_mut(self.n_events) {
            Some(slot) => {
                *slot = Event { tick: self.tick, kind };
                self.n_events += 1;
            }
            None => self.events_dropped += 1,
        }
    }

    fn fault(&mut self, fault: Fault, count: u32) {
        if count > 0 {
            self.push(EventKind::Fault { fault, count });
        }
    }

    fn enter(&mut self, to: Mode, cause: Cause) {
        if to == self.mode {
            return;
        }
        let from = self.mode;
        self.mode = to;
        self.since = self.tick;
        // A safe stop holds station unless the sensors it would balance on are gone, or the
        // robot already stands on its legs.
        self.legs_phase = match (to, cause) {
            (Mode::SafeStop, Cause::Fault(f)) if f.lowers_legs_at_once() => true,
            (Mode::SafeStop, _) => !matches!(from, Mode::Transition | Mode::Balancing | Mode::StationKeeping),
            _ => true,
        };
        self.saturation_run = 0;
        self.push(EventKind::Mode { from, to, cause });
    }

    /// A fault whose reaction is a safe stop (or nothing more if already stopping).
    fn safe_stop(&mut self, fault: Fault) {
        self.fault(fault, 1);
        if self.upright() {
            self.enter(Mode::SafeStop, Cause::Fault(fault));
        } else if self.mode == Mode::SafeStop && !self.legs_phase && fault.lowers_legs_at_once() {
            self.legs_phase = true;
        }
    }

    fn elapsed(&self) -> f64 {
        self.tick.saturating_sub(self.since) as f64 * self.period
    }

    fn judge_frame(&mut self, frame: &SensorFrame) -> bool {
        let imu = [frame.lean[0], frame.lean[1], frame.rate[0], frame.rate[1], frame.rate[2]];
        let finite = imu.iter().all(|x| x.is_finite())
            && frame.yaw.is_finite()
            && frame.ball_angle.iter().all(|x| x.is_finite())
            && frame
                .arm_position
                .iter()
                .chain(frame.arm_torque.iter())
                .chain(frame.arm_position_incremental.iter())
                .all(|x| x.is_finite());
        if !finite {
            self.counts.imu_invalid += 1;
            self.fault(Fault::ImuNonFinite, 1);
            return false;
        }
        let lean_range = self.config.imu_lean_range_deg.to_radians();
        let in_range = frame.lean.iter().all(|x| x.abs() <= lean_range)
            && frame.rate.iter().all(|x| x.abs() <= self.config.imu_rate_range);
        if !in_range {
            self.counts.imu_invalid += 1;
            self.fault(Fault::ImuOutOfRange, 1);
            return false;
        }
        // In every mode: the arms are controlled on the legs too, on these torques.
        let torque_beyond =
            frame.arm_torque.iter().zip(self.limits.arm()).any(|(t, l)| t.abs() > ARM_TORQUE_MARGIN * l.torque);
        // While it balances; on its legs the robot stands whatever a board reads, and a board's
        // first frames after its boot are the anchor.
        let balancing = self.upright() || (self.mode == Mode::SafeStop && !self.legs_phase);
        let jumped = self.last_accepted.filter(|_| balancing).is_some_and(|(last, tick)| {
            let dt = self.tick.saturating_sub(tick).max(1) as f64 * self.period;
            let lean_step = self.config.imu_rate_range * dt + LEAN_NOISE;
            let lean_jumped = frame.lean.iter().zip(&last.lean).any(|(a, b)| (a - b).abs() > lean_step);
            let joint_step = MAX_ARM_JOINT_RATE * dt + ENCODER_NOISE;
            let joint_jumped =
                frame.arm_position.iter().zip(&last.arm_position).any(|(a, b)| (a - b).abs() > joint_step);
            lean_jumped || joint_jumped
        });
        if torque_beyond || jumped {
            self.counts.implausible += 1;
            self.fault(Fault::ImplausibleFrame, 1);
            return false;
        }
        self.last_accepted = Some((*frame, self.tick));
        let bits = imu.map(f64::to_bits);
        self.stuck_run = if self.last_imu == Some(bits) { self.stuck_run.saturating_add(1) } else { 0 };
        self.last_imu = Some(bits);
        true
    }
}

fn delta(now: u64, before: u64) -> u32 {
    u32::try_from(now.saturating_sub(before)).unwrap_or(u32::MAX)
}

impl Supervise for Supervisor {
    fn admit(&mut self, tick: u64, frame: Option<&SensorFrame>, link: &LinkStats, drivers: &DriverLinks) -> bool {
        self.tick = tick;
        self.next = tick.saturating_add(1);
        let corrupt = delta(link.corrupt, self.link.corrupt);
        let replayed = delta(link.replayed, self.link.replayed);
        let out_of_window = delta(link.out_of_window, self.link.out_of_window);
        let unauthenticated = delta(link.unauthenticated, self.link.unauthenticated);
        let foreign = delta(link.foreign, self.link.foreign);
        self.counts.overflow += u64::from(delta(link.overflow, self.link.overflow));
        self.link = *link;
        self.counts.corrupt += u64::from(corrupt);
        self.counts.replayed += u64::from(replayed);
        self.counts.out_of_window += u64::from(out_of_window);
        self.counts.unauthenticated += u64::from(unauthenticated);
        self.counts.foreign += u64::from(foreign);
        self.fault(Fault::CorruptFrame, corrupt);
        self.fault(Fault::ReplayedFrame, replayed);
        self.fault(Fault::OutOfWindowFrame, out_of_window);
        self.fault(Fault::UnauthenticatedFrame, unauthenticated);
        self.fault(Fault::ForeignFrame, foreign);

        if self.overrun_pending {
            self.counts.overruns += 1;
            self.overrun_run = self.overrun_run.saturating_add(1);
        } else {
            self.overrun_run = 0;
        }
        if self.overrun_run == self.config.overrun_streak {
            self.safe_stop(Fault::OverrunStreak);
        }
        if std::mem::take(&mut self.stall_pending) {
            self.counts.stalls += 1;
            self.safe_stop(Fault::Stall);
        }

        // Per board (PROTOCOL.md v3): a board's missing frame is a loss of that board; its run
        // of max_lost_frames is its silence, named in the log.
        let mut base_silent = false;
        // The first joint board to fall silent this tick, and how many did.
        let mut joint_silent: Option<(u8, u32)> = None;
        let mut boards_lost = 0u32;
        // The boards' own word on the daemon's commands (PROTOCOL.md v3, command status): the
        // first board whose age reached max_lost_frames this tick, and how many did. The daemon
        // sends from its first tick, so a board's age counts from then on.
        let mut base_unapplied = false;
        let mut joint_unapplied: Option<(u8, u32)> = None;
        let sending = tick >= u64::from(self.config.max_lost_frames) + 2;
        for (i, now) in drivers.active().iter().enumerate() {
            let before = self.drivers.links.get(i).copied().unwrap_or_default();
            let driver = u8::try_from(i).unwrap_or(u8::MAX);
            let refused = delta(now.refused_commands, before.refused_commands);
            if refused > 0 {
                self.counts.commands_refused += u64::from(refused);
                self.push(EventKind::Driver { driver, fault: Fault::CommandsRefused, count: refused });
            }
            let restarts = delta(now.resynchronised, before.resynchronised);
            if restarts > 0 {
                self.counts.board_restarts += u64::from(restarts);
                self.push(EventKind::Driver { driver, fault: Fault::BoardRestarted, count: restarts });
            }
            let age = drivers.command_age.get(i).copied().unwrap_or(0);
            let unapplied = sending && u32::from(age) >= self.config.max_lost_frames;
            if let Some(flag) = self.unapplied.get_mut(i) {
                if unapplied && !*flag {
                    if i == drivers.base {
                        base_unapplied = true;
                    } else {
                        joint_unapplied = Some(joint_unapplied.map_or((driver, 1), |(d, n)| (d, n.saturating_add(1))));
                    }
                }
                *flag = unapplied;
            }
        }
        for (i, now) in drivers.active().iter().enumerate() {
            let lost = delta(now.lost, self.drivers.links.get(i).map_or(0, |l| l.lost));
            boards_lost = boards_lost.saturating_add(lost);
            let Some(run) = self.driver_runs.get_mut(i) else { break };
            *run = if lost > 0 { run.saturating_add(1) } else { 0 };
            if *run == self.config.max_lost_frames {
                if i == drivers.base {
                    base_silent = true;
                } else {
                    let driver = u8::try_from(i).unwrap_or(u8::MAX);
                    joint_silent = Some(joint_silent.map_or((driver, 1), |(d, n)| (d, n.saturating_add(1))));
                }
            }
        }
        self.drivers = *drivers;
        if base_silent {
            // The base's silence first: no sensors to hold station on, the legs go down at once.
            self.push(EventKind::Driver {
                driver: u8::try_from(drivers.base).unwrap_or(u8::MAX),
                fault: Fault::DriverSilence,
                count: 1,
            });
            self.safe_stop(Fault::DriverSilence);
        }
        if let Some((driver, count)) = joint_silent {
            // One event per tick names the first board (count: how many fell silent).
            self.push(EventKind::Driver { driver, fault: Fault::JointDriverSilence, count });
            self.safe_stop(Fault::JointDriverSilence);
        }
        if base_unapplied {
            let driver = u8::try_from(drivers.base).unwrap_or(u8::MAX);
            self.push(EventKind::Driver { driver, fault: Fault::CommandsUnapplied, count: 1 });
            self.safe_stop(Fault::CommandsUnapplied);
        }
        if let Some((driver, count)) = joint_unapplied {
            self.push(EventKind::Driver { driver, fault: Fault::JointCommandsUnapplied, count });
            self.safe_stop(Fault::JointCommandsUnapplied);
        }
        let usable = match frame {
            None => {
                // With boards, what was lost is counted per board; without, the period.
                self.counts.lost += if drivers.n > 0 { u64::from(boards_lost) } else { 1 };
                self.fault(Fault::FrameLost, boards_lost.max(1));
                false
            }
            Some(f) => {
                self.counts.lost += u64::from(boards_lost);
                self.fault(Fault::FrameLost, boards_lost);
                self.judge_frame(f)
            }
        };
        self.loss_run = if usable { 0 } else { self.loss_run.saturating_add(1) };
        if self.loss_run == self.config.max_lost_frames && !base_silent {
            self.safe_stop(Fault::DriverSilence);
        }
        let Some(f) = frame.filter(|_| usable) else { return false };
        if self.stuck_run.saturating_add(1) == self.config.imu_stuck_ticks {
            self.safe_stop(Fault::ImuStuck);
        }
        let tilt = ballbot_model::ballbot::tilt(f.lean[0], f.lean[1]);
        if tilt > self.config.estop_lean_deg.to_radians() && self.mode != Mode::EStop && f.legs_deployed == 0 {
            self.fault(Fault::LeanEStop, 1);
            self.enter(Mode::EStop, Cause::Fault(Fault::LeanEStop));
        } else if tilt > self.config.lean_limit_deg.to_radians() && self.upright() {
            self.safe_stop(Fault::LeanLimit);
        }
        let legs_up = match self.mode {
            Mode::Balancing | Mode::StationKeeping => true,
            Mode::Transition => self.elapsed() >= self.config.transition_s,
            Mode::SafeStop => !self.legs_phase,
            Mode::OnLegs | Mode::EStop => false,
        };
        self.legs_run = if legs_up && f.legs_deployed != 0 { self.legs_run.saturating_add(1) } else { 0 };
        if self.legs_run == self.legs_mismatch_ticks {
            self.safe_stop(Fault::LegsMismatch);
        }
        match self.mode {
            Mode::Transition if f.legs_deployed == 0 && self.elapsed() >= self.config.transition_s => {
                self.enter(Mode::Balancing, Cause::TransitionDone)
            }
            Mode::SafeStop if !self.legs_phase && self.elapsed() >= self.config.hold_s => {
                self.legs_phase = true;
                self.push(EventKind::Mode { from: Mode::SafeStop, to: Mode::SafeStop, cause: Cause::HoldDone });
            }
            _ => {}
        }
        true
    }

    fn supervise(&mut self, _tick: u64, _frame: &SensorFrame, command: &mut ActuatorCommand, fresh: bool) {
        if fresh && !command.is_finite() {
            self.fault(Fault::ControllerNonFinite, 1);
            self.enter(Mode::EStop, Cause::Fault(Fault::ControllerNonFinite));
        }
        if fresh && self.upright() {
            let saturated = command.drive.iter().any(|d| d.abs() >= 0.999 * self.limits.drive.torque)
                || command.yaw.abs() >= 0.999 * self.limits.yaw.torque;
            if saturated {
                self.counts.saturated_ticks += 1;
                self.saturation_run = self.saturation_run.saturating_add(1);
            } else {
                self.saturation_run = 0;
            }
            if self.saturation_run == self.config.saturation_ticks {
                self.safe_stop(Fault::TorqueSaturation);
            }
        }
        match self.mode {
            Mode::OnLegs => {
                command.drive = [0.0; 2];
                command.yaw = 0.0;
                command.legs = LegCommand::Deploy;
            }
            Mode::Transition | Mode::Balancing | Mode::StationKeeping => command.legs = LegCommand::Retract,
            Mode::SafeStop if !self.legs_phase => command.legs = LegCommand::Keep,
            Mode::SafeStop => {
                command.drive = [0.0; 2];
                command.yaw = 0.0;
                command.legs = LegCommand::Deploy;
            }
            Mode::EStop => {
                command.drive = [0.0; 2];
                command.yaw = 0.0;
                command.arm = [0.0; MAX_ARM];
                command.legs = LegCommand::Deploy;
            }
        }
        // Whatever the controllers produced, what leaves is finite.
        if !command.is_finite() {
            *command = ActuatorCommand { legs: LegCommand::Deploy, ..ActuatorCommand::default() };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use ballbot_model::ballbot::{Robot, Variant, ARM_PEAK_TORQUE};

    fn supervisor() -> Supervisor {
        let c = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        let robot = Robot::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
        Supervisor::new(c.supervisor, robot.limits, 0.002)
    }

    fn frame(k: u64, legs: bool) -> SensorFrame {
        let x = 1e-4 * (k as f64 * 0.7).sin();
        SensorFrame {
            seq: k,
            lean: [x, -x],
            rate: [x, x, -x],
            legs_deployed: u32::from(legs),
            ..SensorFrame::default()
        }
    }

    fn tick(s: &mut Supervisor, k: u64, f: Option<&SensorFrame>, cmd: &mut ActuatorCommand) -> bool {
        let ok = s.admit(k, f, &LinkStats::default(), &DriverLinks::default());
        let fr = f.copied().unwrap_or_default();
        s.supervise(k, &fr, cmd, ok);
        ok
    }

    #[test]
    fn one_approach_to_a_joint_limit_is_one_event_however_often_the_joint_crosses_in() {
        let mut s = supervisor();
        let mut cmd = ActuatorCommand::default();
        let limit_events =
            |s: &Supervisor| s.events().iter().filter(|e| matches!(e.kind, EventKind::JointLimit { .. })).count();
        let mut events = 0;
        // The left elbow (bit 3) chatters at its soft limit for 0.4 s, and the right wrist J6
        // (bit 7 + 5) enters once.
        for k in 0..200u64 {
            tick(&mut s, k, Some(&frame(k, true)), &mut cmd);
            let chatter = if k % 3 == 0 { 1 << 3 } else { 0 };
            s.note_joint_limits(chatter | if k == 150 { 1 << 12 } else { 0 }, 7);
            events += limit_events(&s);
            s.clear_events();
        }
        assert_eq!(events, 2);
        // Out of its zone for longer than LIMIT_APPROACH_QUIET, the elbow's next entry is a new
        // approach, with its 1-based joint number.
        let back = 200 + (LIMIT_APPROACH_QUIET / 0.002) as u64 + 2;
        for k in 200..=back {
            tick(&mut s, k, Some(&frame(k, true)), &mut cmd);
            s.note_joint_limits(if k == back { 1 << 3 } else { 0 }, 7);
            if k == back {
                assert_eq!(s.events().last().map(|e| e.kind), Some(EventKind::JointLimit { arm: Arm::Left, joint: 4 }));
            }
            s.clear_events();
        }
    }

    #[test]
    fn an_arm_torque_beyond_its_peak_torque_is_not_believed_and_a_back_driven_joint_is() {
        let robot = Robot::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
        let arm = robot.limits.arm();
        let mut s = supervisor();
        let mut cmd = ActuatorCommand::default();
        // On the legs too, the arms are controlled on their torques.
        let mut f = frame(0, true);
        f.arm_torque[4] = 1.6 * ARM_PEAK_TORQUE[4];
        assert!(!tick(&mut s, 0, Some(&f), &mut cmd));
        s.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
        for k in 1..600 {
            tick(&mut s, k, Some(&frame(k, false)), &mut cmd);
        }
        assert_eq!(s.mode(), Mode::Balancing);
        let mut k = 600;
        // Every joint's torque sensor: up to 1.5 times its peak torque it is believed, beyond
        // it is not, whichever the sign.
        for (j, limit) in arm.iter().enumerate() {
            assert_eq!(limit.torque, ARM_PEAK_TORQUE[j % 7]);
            for (factor, believed) in [(1.4, true), (-1.4, true), (1.6, false), (-1.6, false)] {
                let mut f = frame(k, false);
                f.arm_torque[j] = factor * limit.torque;
                assert_eq!(tick(&mut s, k, Some(&f), &mut cmd), believed, "joint {j} at {factor} x its peak");
                k += 1;
            }
        }
        // A shoulder back-driven at 4 rad/s, beyond its 2.2 rad/s (Table 4.3), is believed; any
        // joint beyond 12 rad/s over the tick is not.
        let mut f = frame(k, false);
        f.arm_position[0] = 4.0 * 0.002;
        assert!(arm[0].velocity < 2.3 && tick(&mut s, k, Some(&f), &mut cmd));
        let mut g = frame(k + 1, false);
        g.arm_position = f.arm_position;
        g.arm_position[6] += 12.5 * 0.002 + ENCODER_NOISE;
        assert!(!tick(&mut s, k + 1, Some(&g), &mut cmd));
        assert_eq!(s.counts().implausible, 1 + 2 * 14 + 1);
        assert_eq!(s.mode(), Mode::Balancing, "single implausible frames stop nothing");
    }

    #[test]
    fn a_non_finite_command_is_an_e_stop_and_nothing_of_it_goes_out() {
        let mut s = supervisor();
        let mut cmd = ActuatorCommand { drive: [f64::NAN, 0.0], arm: [1.0; MAX_ARM], ..ActuatorCommand::default() };
        tick(&mut s, 0, Some(&frame(0, true)), &mut cmd);
        assert_eq!(s.mode(), Mode::EStop);
        assert_eq!((cmd.drive, cmd.arm, cmd.legs), ([0.0; 2], [0.0; MAX_ARM], LegCommand::Deploy));
        assert!(s.events().iter().any(|e| e.kind == EventKind::Fault { fault: Fault::ControllerNonFinite, count: 1 }));
    }

    #[test]
    fn requests_walk_the_modes() {
        let mut s = supervisor();
        let mut c = ActuatorCommand { drive: [5.0, 5.0], ..ActuatorCommand::default() };
        tick(&mut s, 0, Some(&frame(0, true)), &mut c);
        assert_eq!((s.mode(), c.drive, c.legs), (Mode::OnLegs, [0.0; 2], LegCommand::Deploy));
        assert!(s.request(Request::Reset).is_err());
        assert_eq!(s.counts().bad_commands, 1);
        s.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
        for k in 1..=600 {
            let mut c = ActuatorCommand { drive: [5.0, 5.0], ..ActuatorCommand::default() };
            tick(&mut s, k, Some(&frame(k, false)), &mut c);
            assert_eq!(c.legs, LegCommand::Retract);
            assert_eq!(c.drive, [5.0, 5.0]);
        }
        assert_eq!(s.mode(), Mode::Balancing);
        s.request(Request::Stop).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((s.mode(), s.legs_phase()), (Mode::SafeStop, false));
        assert!(s.request(Request::Balance).is_err());
        for k in 601..=1200 {
            let mut c = ActuatorCommand { drive: [5.0, 5.0], ..ActuatorCommand::default() };
            tick(&mut s, k, Some(&frame(k, false)), &mut c);
        }
        assert!(s.legs_phase());
        s.request(Request::Reset).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.mode(), Mode::OnLegs);
    }

    #[test]
    fn a_loss_run_of_the_configured_length_stops_and_shorter_ones_do_not() {
        let mut s = supervisor();
        s.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
        let mut c = ActuatorCommand::default();
        let mut k = 0;
        for _ in 0..1001 {
            let lost = k % 40 >= 21;
            let f = frame(k, false);
            tick(&mut s, k, if lost { None } else { Some(&f) }, &mut c);
            k += 1;
        }
        assert_eq!(s.mode(), Mode::Balancing);
        for _ in 0..19 {
            tick(&mut s, k, None, &mut c);
            k += 1;
        }
        assert_eq!(s.mode(), Mode::Balancing);
        tick(&mut s, k, None, &mut c);
        assert_eq!((s.mode(), s.legs_phase()), (Mode::SafeStop, true));
        assert_eq!(c.legs, LegCommand::Deploy);
    }

    /// Three boards (base first); `lost` says whose frame is missing this tick.
    fn boards_tick(s: &mut Supervisor, k: u64, links: &mut DriverLinks, lost: [bool; 3]) {
        s.clear_events();
        for (l, gone) in links.links.iter_mut().zip(lost) {
            if gone {
                l.lost += 1;
            } else {
                l.received += 1;
            }
        }
        let f = frame(k, false);
        let f = (!lost[0]).then_some(&f);
        s.admit(k, f, &LinkStats::default(), links);
        s.supervise(k, &frame(k, false), &mut ActuatorCommand::default(), f.is_some());
    }

    fn balancing(s: &mut Supervisor, links: &mut DriverLinks) -> u64 {
        s.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
        for k in 0..600 {
            boards_tick(s, k, links, [false; 3]);
        }
        assert_eq!(s.mode(), Mode::Balancing);
        600
    }

    fn driver_events(s: &Supervisor) -> Vec<(u8, Fault, u32)> {
        s.events()
            .iter()
            .filter_map(|e| {
                if let EventKind::Driver { driver, fault, count } = e.kind {
                    Some((driver, fault, count))
                } else {
                    None
                }
            })
            .collect()
    }

    #[test]
    fn boards_that_stop_applying_the_daemons_commands_are_a_fault_and_their_refusals_are_named() {
        // At start the boards have applied nothing yet (their age is high): the daemon's first
        // commands are on their way, and no fault is raised for it.
        let mut s = supervisor();
        let mut links = DriverLinks { n: 3, base: 0, command_age: [255; MAX_DRIVERS], ..DriverLinks::default() };
        for k in 0..3 {
            boards_tick(&mut s, k, &mut links, [false; 3]);
        }
        links.command_age = [0; MAX_DRIVERS];
        let mut k = balancing(&mut s, &mut links);
        // A joint board refuses: its refusals are counted and named, and at max_lost_frames
        // periods without an applied command the stop holds station (the base still reports).
        for age in 1..=20u8 {
            links.command_age[2] = age;
            links.links[2].refused_commands += 3;
            boards_tick(&mut s, k, &mut links, [false; 3]);
            k += 1;
            let expected = if age < 20 {
                vec![(2, Fault::CommandsRefused, 3)]
            } else {
                vec![(2, Fault::CommandsRefused, 3), (2, Fault::JointCommandsUnapplied, 1)]
            };
            assert_eq!(driver_events(&s), expected, "age {age}");
        }
        assert_eq!((s.mode(), s.legs_phase()), (Mode::SafeStop, false));
        assert_eq!(s.counts().commands_refused, 60);
        boards_tick(&mut s, k, &mut links, [false; 3]);
        assert!(driver_events(&s).is_empty(), "one fault per run of unapplied commands");
        // The base board: the stop lowers the legs at once, its watchdog is lowering them.
        let mut s = supervisor();
        let mut links = DriverLinks { n: 3, base: 0, ..DriverLinks::default() };
        let mut k = balancing(&mut s, &mut links);
        links.command_age[0] = 19;
        boards_tick(&mut s, k, &mut links, [false; 3]);
        k += 1;
        assert_eq!(s.mode(), Mode::Balancing);
        links.command_age[0] = 20;
        boards_tick(&mut s, k, &mut links, [false; 3]);
        assert_eq!(driver_events(&s), [(0, Fault::CommandsUnapplied, 1)]);
        assert_eq!((s.mode(), s.legs_phase()), (Mode::SafeStop, true));
        // A board's restart is named, and is no stop by itself.
        let mut s = supervisor();
        let mut links = DriverLinks { n: 3, base: 0, ..DriverLinks::default() };
        let k = balancing(&mut s, &mut links);
        links.links[1].resynchronised = 1;
        boards_tick(&mut s, k, &mut links, [false; 3]);
        assert_eq!(driver_events(&s), [(1, Fault::BoardRestarted, 1)]);
        assert_eq!((s.mode(), s.counts().board_restarts), (Mode::Balancing, 1));
    }

    #[test]
    fn a_silent_joint_board_holds_station_then_legs_and_is_named() {
        let mut s = supervisor();
        let mut links = DriverLinks { n: 3, base: 0, ..DriverLinks::default() };
        let mut k = balancing(&mut s, &mut links);
        // Runs of 19 on either joint board, interleaved, are no silence.
        for i in 0..180 {
            boards_tick(&mut s, k, &mut links, [false, i % 20 != 19, i % 20 < 10]);
            k += 1;
        }
        assert_eq!(s.mode(), Mode::Balancing);
        assert_eq!(s.counts().lost, links.links[1].lost + links.links[2].lost, "counted per board");
        for _ in 0..19 {
            boards_tick(&mut s, k, &mut links, [false, false, true]);
            k += 1;
        }
        assert_eq!((s.mode(), s.driver_runs()), (Mode::Balancing, &[0, 0, 19][..]));
        boards_tick(&mut s, k, &mut links, [false, false, true]);
        assert_eq!((s.mode(), s.legs_phase()), (Mode::SafeStop, false), "the base still reports: hold station");
        assert_eq!(driver_events(&s), [(2, Fault::JointDriverSilence, 1)]);
        assert!(s.events().iter().any(|e| e.kind
            == EventKind::Mode {
                from: Mode::Balancing,
                to: Mode::SafeStop,
                cause: Cause::Fault(Fault::JointDriverSilence)
            }));
    }

    #[test]
    fn a_silent_base_board_stops_with_the_legs_down_at_once() {
        let mut s = supervisor();
        let mut links = DriverLinks { n: 3, base: 0, ..DriverLinks::default() };
        let mut k = balancing(&mut s, &mut links);
        for _ in 0..19 {
            boards_tick(&mut s, k, &mut links, [true, true, true]);
            k += 1;
        }
        assert_eq!(s.mode(), Mode::Balancing);
        boards_tick(&mut s, k, &mut links, [true, true, true]);
        assert_eq!((s.mode(), s.legs_phase()), (Mode::SafeStop, true));
        assert_eq!(
            driver_events(&s),
            [(0, Fault::DriverSilence, 1), (1, Fault::JointDriverSilence, 2)],
            "the base and the first joint board named; events stay few"
        );
        let modes: Vec<_> = s.events().iter().filter(|e| matches!(e.kind, EventKind::Mode { .. })).collect();
        assert_eq!(modes.len(), 1);
        assert_eq!(
            modes[0].kind,
            EventKind::Mode { from: Mode::Balancing, to: Mode::SafeStop, cause: Cause::Fault(Fault::DriverSilence) }
        );
        assert_eq!(s.events_dropped(), 0);
    }

    #[test]
    fn an_mpc_fault_streak_falls_back_to_station_keeping_and_an_on_time_step_resets_it() {
        let mut s = supervisor();
        s.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
        let mut c = ActuatorCommand::default();
        for k in 0..600 {
            tick(&mut s, k, Some(&frame(k, false)), &mut c);
        }
        assert_eq!(s.mode(), Mode::Balancing);
        // Two faults, an on-time step, two more: no streak of 3.
        for o in [MpcOutcome::Late, MpcOutcome::Failed, MpcOutcome::OnTime, MpcOutcome::Failed, MpcOutcome::Late] {
            s.report_mpc(o);
        }
        assert_eq!((s.mode(), s.mpc_run()), (Mode::Balancing, 2));
        s.report_mpc(MpcOutcome::Late);
        assert_eq!(s.mode(), Mode::StationKeeping);
        assert!(s.events().iter().any(|e| e.kind
            == EventKind::Mode {
                from: Mode::Balancing,
                to: Mode::StationKeeping,
                cause: Cause::Fault(Fault::MpcDeadline)
            }));
        assert_eq!((s.counts().mpc_late, s.counts().mpc_failed), (3, 2));
        // Station keeping balances: legs up, drive torques pass; a stop is a safe stop.
        let mut c = ActuatorCommand { drive: [5.0, 5.0], ..ActuatorCommand::default() };
        tick(&mut s, 600, Some(&frame(600, false)), &mut c);
        assert_eq!((c.legs, c.drive), (LegCommand::Retract, [5.0, 5.0]));
        s.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((s.mode(), s.mpc_run()), (Mode::Balancing, 0));
        s.report_mpc(MpcOutcome::Late);
        s.report_mpc(MpcOutcome::Late);
        s.report_mpc(MpcOutcome::Late);
        s.request(Request::Stop).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((s.mode(), s.legs_phase()), (Mode::SafeStop, false));
    }

    #[test]
    fn a_non_finite_command_never_leaves() {
        let mut s = supervisor();
        s.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
        let mut c = ActuatorCommand { drive: [f64::NAN, 0.0], ..ActuatorCommand::default() };
        tick(&mut s, 0, Some(&frame(0, false)), &mut c);
        assert_eq!(s.mode(), Mode::EStop);
        assert!(c.is_finite());
        assert_eq!(c.drive, [0.0; 2]);
    }
}
