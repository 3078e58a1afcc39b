//! The control tick under test, shared by the allocation test (tests/no_alloc_tick.rs) and the
//! tick bench (benches/tick.rs): the scenario stack (`BallbotStack`: odometry, payload
//! estimate, COM-lean, balancing cascade, arm control) in the executive, fed by a transport
//! that replays sensor frames recorded from the simulator while the robot balances a payload
//! with its arms raised, so that every part of the tick does its full work.

use ballbot::executive::{Executive, Schedule};
use ballbot_control::stack::{BallbotStack, PayloadSensing, StackConfig};
use ballbot_io::{ActuatorCommand, SensorFrame, Transport, TransportError, MAX_ARM};
use ballbot_sim::SimTransport;
use ballbot_sim::{Attachment, Payload, Sim, SimConfig, Variant};

/// Replays recorded sensor frames in a loop; commands are accepted and dropped.
pub struct Replay {
    frames: Vec<SensorFrame>,
    next: usize,
    period: f64,
}

impl Transport for Replay {
    fn read(&mut self) -> Result<SensorFrame, TransportError> {
        let f = self.frames[self.next];
        self.next = (self.next + 1) % self.frames.len();
        Ok(f)
    }
    fn write(&mut self, _command: &ActuatorCommand) -> Result<(), TransportError> {
        Ok(())
    }
    fn period(&self) -> f64 {
        self.period
    }
}

/// The arm pose and payload of a variant: 2-DOF arms at alpha = 80 deg holding 10 kg in both
/// hands (3.3.1); 7-DOF elbows at 90 deg with 15 kg on a plank across the forearms (4.6.2.4).
fn setup(variant: Variant) -> (Sim, BallbotStack, [f64; MAX_ARM]) {
    let dof = variant.arm_dof();
    let mut arms = [0.0; MAX_ARM];
    let (sensing, attachment, payload) = match variant {
        Variant::TwoDof => {
            arms[0] = 80f64.to_radians();
            arms[dof] = arms[0];
            (PayloadSensing::TwoDofTorque, Attachment::BothHands, Payload::point(10.0))
        }
        Variant::SevenDof => {
            arms[3] = 90f64.to_radians();
            arms[dof + 3] = arms[3];
            (
                PayloadSensing::ForearmTorque,
                Attachment::Forearms,
                Payload::solid_box(15.0, [0.6, 0.3, 0.03], nalgebra::Vector3::zeros()),
            )
        }
    };
    let mut sim = Sim::new(SimConfig::new(variant)).unwrap_or_else(|e| panic!("{e}"));
    let mut q = vec![0.0; sim.nv()];
    q[5..5 + 2 * dof].copy_from_slice(&arms[..2 * dof]);
    sim.reset(Some(&q), None).unwrap_or_else(|e| panic!("{e}"));
    sim.add_payload(attachment, payload).unwrap_or_else(|e| panic!("{e}"));
    let mut config = StackConfig::new(variant);
    config.payload = sensing;
    let mut stack = BallbotStack::new(config).unwrap_or_else(|e| panic!("{e}"));
    stack.initialise_arms(&arms);
    (sim, stack, arms)
}

/// An executive over a fresh stack and a replay of `ticks` frames recorded after `settle`
/// seconds of closed-loop balancing on the simulator; the stack has run through the replay
/// once, so its estimates (payload mass included) are settled.
pub fn replayed(variant: Variant, settle: f64, ticks: usize) -> Executive<Replay, BallbotStack> {
    let schedule = Schedule::default();
    let (sim, stack, arms) = setup(variant);
    let transport = SimTransport::new(sim, schedule.period).unwrap_or_else(|e| panic!("{e}"));
    let mut exec = Executive::new(transport, stack, schedule).unwrap_or_else(|e| panic!("{e}"));
    let skip = (settle / schedule.period).round() as usize;
    let mut frames = Vec::with_capacity(ticks);
    for k in 0..skip + ticks {
        let tick = exec.step().unwrap_or_else(|e| panic!("recording at tick {k}: {e}"));
        assert!(!exec.transport().sim().state().fell, "the robot fell while recording");
        if k >= skip {
            frames.push(tick.frame);
        }
    }
    let (_, mut stack, _) = setup(variant);
    stack.initialise_arms(&arms);
    let replay = Replay { frames, next: 0, period: schedule.period };
    let mut exec = Executive::new(replay, stack, schedule).unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..ticks {
        exec.step().unwrap_or_else(|e| panic!("{e}"));
    }
    exec
}
