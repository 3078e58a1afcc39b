//! One daemon tick, the same for the robot, the paced simulator and a replay: operator inputs
//! -> supervised executive tick (BallbotStack) -> hold station on a safe stop -> one
//! fixed-size [`Record`] for the log.

use ballbot_arms::{
    Arm, Pose, TaskSpaceConfig, MAX_HAND_ACCELERATION, MAX_HAND_ANGULAR_ACCELERATION, MAX_HAND_RATE, MAX_HAND_SPEED,
};
use ballbot_io::{ActuatorCommand, DriverLinks, LinkStats, SensorFrame, Transport};
use ballbot_model::ballbot::{Robot, Variant, MAX_NV};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::config::Config;
use crate::executive::{ExecError, Executive, Schedule};
use crate::supervisor::{Event, EventKind, Fault, Mode, Request, Supervisor, MAX_EVENTS};
use ballbot_control::stack::{BallbotStack, PayloadSensing, StackConfig, StackError};
use ballbot_control::taskspace::{effort, reach, ArmMode, TaskSpaceArms, TaskSpaceArmsConfig};

use super::wholebody::{HandOff, WholeBodyError, WholeBodyRun};

/// A station target for the ball and the yaw (an operator command).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Target {
    /// Ball position (m).
    pub ball: [f64; 2],
    /// Yaw (rad).
    pub yaw: f64,
}

/// An end-effector target (an operator command): the hand's pose in the world, reached by a
/// minimum-jerk move (5.4.2.1) from the hand's current reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EeTarget {
    pub hand: Arm,
    /// Position of the hand frame in the world (m).
    pub position: [f64; 3],
    /// Orientation of the hand frame in the world, quaternion `[x, y, z, w]`.
    pub orientation: [f64; 4],
    /// Duration of the move (s).
    pub duration: f64,
}

/// Longest end-effector move (s).
pub const MAX_EE_DURATION: f64 = 30.0;
/// Tolerance on the norm of an end-effector orientation quaternion.
pub const QUATERNION_TOLERANCE: f64 = 1e-6;

/// Farthest a target may lie from the origin (m): the flat station-keeping range.
pub const MAX_TARGET_DISTANCE: f64 = 5.0;
/// Largest planned lean of a commanded ball move (rad, 2 deg): a station target is reached by
/// a flat-planner move (3.1.5) no faster than this lean allows, not by a step of the reference.
pub const MOVE_LEAN: f64 = 0.035;

/// Why an operator command was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    #[error("target.{field} is not finite")]
    NonFinite { field: &'static str },
    #[error("target.ball is farther than 5 m from the origin")]
    OutOfRange,
    #[error("targets are accepted only while balancing")]
    NotBalancing,
    #[error("{0}")]
    Refused(&'static str),
    #[error("ee.{field} is not finite")]
    EeNonFinite { field: &'static str },
    #[error("ee.orientation is not a unit quaternion (norm off 1 by more than 1e-6)")]
    NonUnitQuaternion,
    #[error("ee.position is out of the {hand} arm's reach from its shoulder")]
    OutOfReach { hand: &'static str },
    #[error("ee.duration must be in (0, 30] s")]
    BadDuration,
    #[error(
        "ee.duration is too short for the {hand} hand's move: its {quantity} would peak beyond the arm's {MAX_HAND_SPEED} m/s, {MAX_HAND_ACCELERATION} m/s^2, {MAX_HAND_RATE} rad/s or {MAX_HAND_ANGULAR_ACCELERATION} rad/s^2"
    )]
    EeTooFast { hand: &'static str, quantity: &'static str },
    #[error("ee.hand: the {hand} arm has no task-space controller on this robot")]
    NoTaskSpace { hand: &'static str },
    #[error("target refused: the whole-body plan (plan.task) drives the ball")]
    PlanRunning,
}

/// Inputs of one tick from outside the control path (logged: a replay feeds them again).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickInputs {
    /// The tick before this one ended past its deadline.
    pub overrun: bool,
    /// The loop stalled before this tick: it started `supervisor.stall_ms` or more after the last.
    pub stalled: bool,
    pub request: Option<Request>,
    pub target: Option<Target>,
    pub ee: Option<EeTarget>,
}

/// Everything one tick did, fixed-size (it crosses the lock-free queue to the log writer).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    pub tick: u64,
    pub t: f64,
    pub received: bool,
    pub fresh: bool,
    pub arms_ran: bool,
    pub inputs: TickInputs,
    /// Outcome of the operator's request or target this tick.
    pub input_result: Option<CommandError>,
    pub mode: Mode,
    pub legs_phase: bool,
    pub frame: SensorFrame,
    pub command: ActuatorCommand,
    pub link: LinkStats,
    /// The link's counters per driver board (none in simulation).
    pub drivers: DriverLinks,
    pub loss_run: u32,
    /// Estimates: ball position (eq. 5.2), its reference, commanded lean, COM-lean, payload.
    pub ball: [f64; 2],
    pub ball_ref: [f64; 2],
    pub lean_command: [f64; 2],
    pub com_lean: [f64; 2],
    pub payload_kg: f64,
    /// Both hands' poses (left, right) from the measured configuration: position (m) and
    /// quaternion `[x, y, z, w]`; NaN without task-space arms.
    pub hands: [[f64; 7]; 2],
    /// Which arms run the task-space impedance (ch. 5) rather than the joint controller.
    pub task_mode: [bool; 2],
    /// Timing: the loop clock at wake-up, the lateness after the deadline (paced) or the
    /// period's deviation (driver-paced), and the tick's own duration (ns).
    pub wall_ns: u64,
    pub late_ns: u64,
    pub compute_ns: u64,
    /// Log time of the wake-up: Unix ns (`Clock::log_clock`).
    pub log_ns: u64,
    pub events: [Option<Event>; MAX_EVENTS],
    /// What crossed the MPC thread's rings (whole-body tasks).
    pub handoff: HandOff,
}

#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    #[error("controllers: {0}")]
    Stack(#[from] StackError),
    #[error("executive: {0}")]
    Exec(#[from] ExecError),
    #[error("robot model: {0}")]
    Plant(String),
    #[error(transparent)]
    WholeBody(#[from] WholeBodyError),
}

pub struct Core<T: Transport> {
    exec: Executive<T, BallbotStack>,
    supervisor: Supervisor,
    ball_radius: f64,
    /// The whole-body task of `plan.task`, if any.
    wholebody: Option<WholeBodyRun>,
    /// The last admitted sensor frame and the index of the next tick.
    last_frame: SensorFrame,
    next_tick: u64,
}

/// The robot variant of a validated config.
pub fn variant(config: &Config) -> Variant {
    Variant::parse(&config.sim.variant).unwrap_or(Variant::SevenDof)
}

impl<T: Transport> Core<T> {
    pub fn new(config: &Config, transport: T) -> Result<Core<T>, CoreError> {
        Core::replaying(config, transport, None)
    }

    /// A core whose whole-body task, if it ran the MPC thread, replays the logged `handoffs`.
    pub fn replaying(config: &Config, transport: T, handoffs: Option<Vec<HandOff>>) -> Result<Core<T>, CoreError> {
        let variant = variant(config);
        let mut sc = StackConfig::new(variant);
        sc.design.dt = config.period();
        sc.safety_check = config.control.safety_check;
        if config.control.payload_sensing == "two-dof-torque" {
            sc.payload = PayloadSensing::TwoDofTorque;
        }
        let mut stack = BallbotStack::new(sc)?;
        let robot = Robot::from_model(stack.model(), variant).map_err(StackError::from)?;
        let schedule = Schedule { period: config.period(), arm_divider: config.control.arm_divider };
        // The offline plan is solved here, before the loop starts.
        let wholebody =
            if config.plan.task.is_empty() { None } else { Some(WholeBodyRun::new(config, stack.model(), handoffs)?) };
        if stack.model().nv() == MAX_NV {
            // Both arms get the Table 5.1 task-space impedance; they stay in joint mode until
            // their first end-effector target, which switches them holding the measured pose.
            let model = stack.model();
            let mut c = TaskSpaceArmsConfig::new(config.period());
            for (slot, arm) in c.controllers.iter_mut().zip(Arm::BOTH) {
                let mut t =
                    TaskSpaceConfig::table_5_1(arm, effort(model, arm), reach(model, arm).map_err(StackError::from)?);
                t.dt = schedule.arm_period();
                *slot = Some(t);
            }
            let arms = TaskSpaceArms::new(model, c)?;
            stack.set_task_space(arms);
        }
        let exec = Executive::new(transport, stack, schedule)?;
        let supervisor = Supervisor::new(config.supervisor.clone(), robot.limits, config.period());
        Ok(Core {
            exec,
            supervisor,
            ball_radius: robot.ball_radius,
            wholebody,
            last_frame: SensorFrame::default(),
            next_tick: 0,
        })
    }

    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }
    pub fn transport(&self) -> &T {
        self.exec.transport()
    }
    pub fn transport_mut(&mut self) -> &mut T {
        self.exec.transport_mut()
    }
    pub fn stack(&self) -> &BallbotStack {
        self.exec.stack()
    }
    /// The stack, e.g. to set arm joint references between ticks.
    pub fn stack_mut(&mut self) -> &mut BallbotStack {
        self.exec.stack_mut()
    }
    /// The whole-body task of `plan.task`, if any.
    pub fn wholebody(&self) -> Option<&WholeBodyRun> {
        self.wholebody.as_ref()
    }
    /// Take the whole-body task out (to stop its MPC thread and read its step times).
    pub fn take_wholebody(&mut self) -> Option<WholeBodyRun> {
        self.wholebody.take()
    }

    /// Ball position from a frame (eq. 5.2).
    fn ball_of(&self, frame: &SensorFrame) -> [f64; 2] {
        [
            self.ball_radius * (frame.ball_angle[0] + frame.lean[0]),
            self.ball_radius * (frame.ball_angle[1] + frame.lean[1]),
        ]
    }

    /// A new station target (validated; refused ones are counted by the supervisor).
    fn set_target(&mut self, target: &Target) -> Result<(), CommandError> {
        let check = || {
            if !(target.ball.iter().all(|x| x.is_finite())) {
                return Err(CommandError::NonFinite { field: "ball" });
            }
            if !target.yaw.is_finite() {
                return Err(CommandError::NonFinite { field: "yaw" });
            }
            if target.ball[0].hypot(target.ball[1]) > MAX_TARGET_DISTANCE {
                return Err(CommandError::OutOfRange);
            }
            if self.supervisor.mode() != Mode::Balancing {
                return Err(CommandError::NotBalancing);
            }
            if self.wholebody.as_ref().is_some_and(|w| matches!(w.phase(), super::wholebody::Phase::Running { .. })) {
                return Err(CommandError::PlanRunning);
            }
            Ok(())
        };
        check()?;
        let t = self.exec.time();
        let stack = self.exec.stack_mut();
        stack.start_ball_move(t, target.ball, MOVE_LEAN).map_err(|_| CommandError::OutOfRange)?;
        let r = stack.references_mut();
        r.yaw = target.yaw;
        r.yaw_rate = 0.0;
        Ok(())
    }

    /// A new end-effector target (validated; the arm's first one switches it to task space
    /// holding its measured pose, every one re-plans from the current reference).
    fn set_ee_target(&mut self, ee: &EeTarget) -> Result<(), CommandError> {
        let hand = ee.hand.prefix();
        if !ee.position.iter().all(|x| x.is_finite()) {
            return Err(CommandError::EeNonFinite { field: "position" });
        }
        if !ee.orientation.iter().all(|x| x.is_finite()) {
            return Err(CommandError::EeNonFinite { field: "orientation" });
        }
        if !ee.duration.is_finite() {
            return Err(CommandError::EeNonFinite { field: "duration" });
        }
        let [x, y, z, w] = ee.orientation;
        let q = Quaternion::new(w, x, y, z);
        if (q.norm() - 1.0).abs() > QUATERNION_TOLERANCE {
            return Err(CommandError::NonUnitQuaternion);
        }
        if !(ee.duration > 0.0 && ee.duration <= MAX_EE_DURATION) {
            return Err(CommandError::BadDuration);
        }
        if self.supervisor.mode() != Mode::Balancing {
            return Err(CommandError::NotBalancing);
        }
        let t = self.exec.time();
        let arms = self.exec.stack_mut().task_space_mut().ok_or(CommandError::NoTaskSpace { hand })?;
        if arms.target(ee.hand).is_none() {
            return Err(CommandError::NoTaskSpace { hand });
        }
        let pose = Pose::new(Vector3::from(ee.position), UnitQuaternion::new_normalize(q));
        let previous = arms.mode(ee.hand);
        if previous == ArmMode::Joint {
            arms.set_mode(ee.hand, ArmMode::Task, t).map_err(|_| CommandError::NoTaskSpace { hand })?;
        }
        let planned = arms.set_target(ee.hand, t, pose, Some(ee.duration));
        if planned.is_err() && previous == ArmMode::Joint {
            // A refused first target leaves the arm in the joint controller it was in.
            let _ = arms.set_mode(ee.hand, ArmMode::Joint, t);
        }
        planned.map_err(|e| match e {
            ballbot_arms::ArmsError::NonUnitQuaternion { .. } => CommandError::NonUnitQuaternion,
            ballbot_arms::ArmsError::NotFinite { .. } => CommandError::EeNonFinite { field: "position" },
            ballbot_arms::ArmsError::NotPositive { .. } => CommandError::BadDuration,
            ballbot_arms::ArmsError::MoveTooFast { quantity, .. } => CommandError::EeTooFast { hand, quantity },
            _ => CommandError::OutOfReach { hand },
        })
    }

    /// One tick. Only transport failures other than lost frames end the loop.
    pub fn tick(&mut self, inputs: &TickInputs) -> Result<Record, CoreError> {
        let mut input_result = None;
        if let Some(r) = inputs.request {
            if let Err(reason) = self.supervisor.request(r) {
                input_result = Some(CommandError::Refused(reason));
            }
        }
        if let Some(target) = &inputs.target {
            if let Err(e) = self.set_target(target) {
                self.supervisor.reject_command();
                input_result = Some(e);
            }
        }
        if let Some(ee) = &inputs.ee {
            if let Err(e) = self.set_ee_target(ee) {
                self.supervisor.reject_command();
                input_result = Some(e);
            }
        }
        self.supervisor.note_overrun(inputs.overrun);
        self.supervisor.note_stall(inputs.stalled);
        if let Some(wb) = self.wholebody.as_mut() {
            let ball = [
                self.ball_radius * (self.last_frame.ball_angle[0] + self.last_frame.lean[0]),
                self.ball_radius * (self.last_frame.ball_angle[1] + self.last_frame.lean[1]),
            ];
            wb.drive(self.next_tick, &self.last_frame, ball, self.exec.stack_mut(), &mut self.supervisor);
        }
        let t = self.exec.time();
        self.exec.stack_mut().follow_ball_move(t);
        let tick = self.exec.step_supervised(&mut self.supervisor)?;
        let stack = self.exec.stack();
        self.supervisor.note_joint_limits(stack.joint_limit_zone(), stack.arm_dof());
        self.next_tick = tick.index.saturating_add(1);
        if tick.fresh {
            self.last_frame = tick.frame;
        }
        let frame = &tick.frame;
        let ball = self.ball_of(frame);
        let entered_stop = self
            .supervisor
            .events()
            .iter()
            .any(|e| matches!(e.kind, EventKind::Mode { to: Mode::SafeStop, from, .. } if from != Mode::SafeStop));
        if entered_stop {
            // Hold station: the ball reference becomes where the ball is (eq. 5.2), at rest.
            let stack = self.exec.stack_mut();
            stack.cancel_ball_move();
            let r = stack.references_mut();
            if tick.fresh {
                r.ball = ball;
            }
            r.ball_vel = [0.0; 2];
            r.yaw = frame.yaw;
            r.yaw_rate = 0.0;
        }
        let mut events = [None; MAX_EVENTS];
        for (slot, e) in events.iter_mut().zip(self.supervisor.events()) {
            *slot = Some(*e);
        }
        self.supervisor.clear_events();
        let f = &self.exec.stack().references().ball;
        let stack = self.exec.stack();
        let mut hands = [[f64::NAN; 7]; 2];
        let mut task_mode = [false; 2];
        if let Some(arms) = stack.task_space() {
            for ((h, m), arm) in hands.iter_mut().zip(task_mode.iter_mut()).zip(Arm::BOTH) {
                let p = arms.hand_pose(arm);
                let o = p.orientation.coords;
                *h = [p.position.x, p.position.y, p.position.z, o.x, o.y, o.z, o.w];
                *m = arms.mode(arm) == ArmMode::Task;
            }
        }
        Ok(Record {
            tick: tick.index,
            t: tick.t,
            received: tick.received,
            fresh: tick.fresh,
            arms_ran: tick.arms_ran,
            inputs: *inputs,
            input_result,
            mode: self.supervisor.mode(),
            legs_phase: self.supervisor.legs_phase(),
            frame: tick.frame,
            command: tick.command,
            link: self.exec.transport().link(),
            drivers: self.exec.transport().drivers(),
            loss_run: self.supervisor.loss_run(),
            ball,
            ball_ref: *f,
            lean_command: stack.lean_command(),
            com_lean: stack.com_lean(),
            payload_kg: stack.payload_estimate(),
            hands,
            task_mode,
            wall_ns: 0,
            log_ns: 0,
            late_ns: 0,
            compute_ns: 0,
            events,
            handoff: self.wholebody.as_ref().map(WholeBodyRun::handoff).unwrap_or_default(),
        })
    }
}

impl Record {
    /// Ball error from the reference (m).
    pub fn ball_error(&self) -> f64 {
        (self.ball[0] - self.ball_ref[0]).hypot(self.ball[1] - self.ball_ref[1])
    }

    /// This tick raised `fault`.
    pub fn has_fault(&self, fault: Fault) -> bool {
        self.events.iter().flatten().any(
            |e| matches!(e.kind, EventKind::Fault { fault: f, .. } | EventKind::Driver { fault: f, .. } if f == fault),
        )
    }
}
