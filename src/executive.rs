//! The deterministic multi-rate executive: every base tick (500 Hz) it reads the sensors,
//! estimates, runs the balancing loop, runs the arm loop on every `arm_divider`-th tick,
//! supervises, and writes the commands, in that fixed order (ros2_control's read -> update ->
//! write). Time comes from a clock the executive is given; in simulation it is the tick count.

use ballbot_io::{ActuatorCommand, DriverLinks, LinkStats, SensorFrame, Transport, TransportError};
use thiserror::Error;

pub use ballbot_control::ControlStack;

/// The supervise stage of a tick ([`Executive::step_supervised`]): judges each sensor frame
/// before the controllers see it and each command before it is written.
pub trait Supervise {
    /// Judge this tick's frame (`None`: none arrived within the deadline) and the link's
    /// counters, in total and per driver board; `true` lets the controllers run on the frame,
    /// `false` reuses the last command.
    fn admit(&mut self, tick: u64, frame: Option<&SensorFrame>, link: &LinkStats, drivers: &DriverLinks) -> bool;
    /// Judge the command (`fresh`: computed this tick) and replace what the mode forbids.
    fn supervise(&mut self, tick: u64, frame: &SensorFrame, command: &mut ActuatorCommand, fresh: bool);
}

/// Schedule of the executive.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    /// Base period (s): 0.002 (500 Hz, the balancing loop of 2.3.2).
    pub period: f64,
    /// The arm loop runs every `arm_divider` base ticks (2: 250 Hz).
    pub arm_divider: u64,
}

impl Schedule {
    /// Period of the arm loop (s): `arm_divider` base periods.
    pub fn arm_period(&self) -> f64 {
        self.arm_divider as f64 * self.period
    }
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule { period: 0.002, arm_divider: 2 }
    }
}

/// Why the executive stopped.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ExecError {
    #[error("transport: {0}")]
    Transport(#[from] TransportError),
    #[error("sensor frame at tick {tick} holds a non-finite {field}")]
    BadSensor { tick: u64, field: &'static str },
    #[error("the controllers produced a non-finite command at tick {tick}")]
    BadCommand { tick: u64 },
    #[error("schedule: {reason}")]
    BadSchedule { reason: String },
}

/// What one tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick {
    pub index: u64,
    pub t: f64,
    pub arms_ran: bool,
    /// The controllers ran on a fresh frame (a supervised tick may reuse the last command).
    pub fresh: bool,
    /// A frame arrived (`frame` is it, even if the supervisor refused it); otherwise `frame`
    /// is the last one the controllers ran on.
    pub received: bool,
    pub frame: SensorFrame,
    pub command: ActuatorCommand,
}

pub struct Executive<T: Transport, C: ControlStack> {
    transport: T,
    stack: C,
    schedule: Schedule,
    tick: u64,
    command: ActuatorCommand,
    /// Last frame the controllers ran on (a supervised tick without a usable frame reuses it).
    last_frame: SensorFrame,
}

impl<T: Transport, C: ControlStack> Executive<T, C> {
    pub fn new(transport: T, stack: C, schedule: Schedule) -> Result<Self, ExecError> {
        if !(schedule.period > 0.0 && schedule.arm_divider >= 1) {
            return Err(ExecError::BadSchedule { reason: format!("{schedule:?}") });
        }
        if (transport.period() - schedule.period).abs() > 1e-12 {
            return Err(ExecError::BadSchedule {
                reason: format!(
                    "transport period {} s differs from the base period {} s",
                    transport.period(),
                    schedule.period
                ),
            });
        }
        Ok(Executive {
            transport,
            stack,
            schedule,
            tick: 0,
            command: ActuatorCommand::default(),
            last_frame: SensorFrame::default(),
        })
    }

    pub fn transport(&self) -> &T {
        &self.transport
    }
    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }
    pub fn stack(&self) -> &C {
        &self.stack
    }
    pub fn stack_mut(&mut self) -> &mut C {
        &mut self.stack
    }
    /// The transport and the stack together (a scenario script scripts both between ticks).
    pub fn parts_mut(&mut self) -> (&mut T, &mut C) {
        (&mut self.transport, &mut self.stack)
    }
    /// Time of the next tick.
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.schedule.period
    }

    /// One base tick: read -> estimate -> balance -> (arms) -> supervise -> write.
    pub fn step(&mut self) -> Result<Tick, ExecError> {
        let t = self.time();
        let frame = self.transport.read()?;
        check_frame(&frame, self.tick)?;
        self.stack.estimate(&frame, t);
        self.stack.balance(t, self.schedule.period, &mut self.command);
        let arms_ran = self.tick.is_multiple_of(self.schedule.arm_divider);
        if arms_ran {
            self.stack.arms(t, self.schedule.arm_period(), &mut self.command);
        }
        if !self.command.is_finite() {
            return Err(ExecError::BadCommand { tick: self.tick });
        }
        self.command.seq = self.tick;
        self.transport.write(&self.command)?;
        let tick = Tick { index: self.tick, t, arms_ran, fresh: true, received: true, frame, command: self.command };
        self.tick += 1;
        Ok(tick)
    }

    /// One supervised base tick: read -> admit -> estimate -> balance -> (arms) -> supervise ->
    /// write. A lost or unusable frame skips the controllers and the last command goes out
    /// again (as the supervisor leaves it); only transport failures other than a timeout end it.
    pub fn step_supervised<S: Supervise>(&mut self, supervisor: &mut S) -> Result<Tick, ExecError> {
        let t = self.time();
        let read = match self.transport.read() {
            Ok(frame) => Some(frame),
            Err(TransportError::Timeout) => None,
            Err(e) => return Err(e.into()),
        };
        let link = self.transport.link();
        let drivers = self.transport.drivers();
        let fresh = supervisor.admit(self.tick, read.as_ref(), &link, &drivers);
        let mut arms_ran = false;
        if let (true, Some(frame)) = (fresh, read) {
            self.last_frame = frame;
            self.stack.estimate(&frame, t);
            self.stack.balance(t, self.schedule.period, &mut self.command);
            arms_ran = self.tick.is_multiple_of(self.schedule.arm_divider);
            if arms_ran {
                self.stack.arms(t, self.schedule.arm_period(), &mut self.command);
            }
        }
        let received = read.is_some();
        let fresh = fresh && received;
        supervisor.supervise(self.tick, &self.last_frame, &mut self.command, fresh);
        self.command.seq = self.tick;
        self.transport.write(&self.command)?;
        let frame = read.unwrap_or(self.last_frame);
        let tick = Tick { index: self.tick, t, arms_ran, fresh, received, frame, command: self.command };
        self.tick += 1;
        Ok(tick)
    }
}

fn check_frame(f: &SensorFrame, tick: u64) -> Result<(), ExecError> {
    let bad = |field| Err(ExecError::BadSensor { tick, field });
    if !f.lean.iter().all(|x| x.is_finite()) {
        return bad("lean");
    }
    if !f.yaw.is_finite() || !f.rate.iter().all(|x| x.is_finite()) {
        return bad("yaw or rate");
    }
    if !f.ball_angle.iter().all(|x| x.is_finite()) {
        return bad("ball angle");
    }
    if !f.arm_position.iter().chain(f.arm_torque.iter()).all(|x| x.is_finite()) {
        return bad("arm position or torque");
    }
    Ok(())
}
