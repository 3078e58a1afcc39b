//! Every supervisor fault injected into the simulated robot: the reaction and the time to
//! react (printed as the fault table's rows; run with `--nocapture` to see them).

use ballbot::config::Config;
use ballbot::daemon::core::{CommandError, Core, Record, Target, TickInputs};
use ballbot::supervisor::{Cause, EventKind, Fault, Mode, Request};
use ballbot_io::{ActuatorCommand, DriverLinks, LinkStats, SensorFrame, Transport, TransportError};
use ballbot_sim::SimTransport;
use ballbot_sim::{Sim, SimConfig, Variant};

const PERIOD: f64 = 0.002;
/// Faults are injected at 3 s, when the robot has balanced for 2 s.
const INJECT: u64 = 1500;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Injection {
    None,
    /// No sensor frame arrives.
    Silence,
    /// Each frame lost with this probability (seeded).
    Loss(f64),
    ImuNan,
    ImuOutOfRange,
    /// The IMU repeats its last reading.
    ImuStuck,
    /// One forged frame that reads 20 deg of lean (issue 16, observation 2).
    ForgedLean,
    /// One frame in which the left elbow's encoder jumps 1 rad.
    JointSpike,
    /// The left elbow's torque sensor reads 500 N m, five times its actuator's 100.8 N m peak
    /// (Table 4.3).
    TorqueSpike,
    /// The base board reads the legs down (its watchdog lowered them, issue 16 observation 4).
    LegsDown,
    /// The link rejects this many forged, replayed and corrupt frames every tick.
    Rejected(u64),
    /// A push on the body: wrench ([force; torque]) for a duration (s), once.
    Push([f64; 6], f64),
    /// The same push on both shoulders (left_link1, right_link1).
    ShoulderPush([f64; 6], f64),
    /// Three driver boards (base, left arm, right arm): the right arm's frames are lost, its
    /// joints keep their last readings.
    RightArmBoardSilence,
}

/// The right arm's joints on a 7-DOF robot.
const RIGHT_ARM: std::ops::Range<usize> = 7..14;

struct Faulty {
    inner: SimTransport,
    injection: Injection,
    window: (u64, u64),
    tick: u64,
    link: LinkStats,
    frozen: Option<SensorFrame>,
    rng: u64,
    boards: DriverLinks,
}

impl Faulty {
    fn active(&self) -> bool {
        self.tick >= self.window.0 && self.tick < self.window.1
    }
    fn uniform(&mut self) -> f64 {
        self.rng = self.rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.rng >> 11) as f64 / (1u64 << 53) as f64
    }
}

impl Transport for Faulty {
    fn read(&mut self) -> Result<SensorFrame, TransportError> {
        let mut f = self.inner.read()?;
        let silent_board = self.active() && self.injection == Injection::RightArmBoardSilence;
        let n = self.boards.n;
        for (i, b) in self.boards.links.iter_mut().take(n).enumerate() {
            if silent_board && i == 2 {
                b.lost += 1;
            } else {
                b.received += 1;
            }
        }
        if !self.active() {
            self.link.received += 1;
            return Ok(f);
        }
        match self.injection {
            Injection::Silence => return self.lose(),
            Injection::Loss(p) => {
                if self.uniform() < p {
                    return self.lose();
                }
            }
            Injection::ImuNan => f.lean[0] = f64::NAN,
            Injection::ImuOutOfRange => f.rate[1] = 50.0,
            Injection::ForgedLean => f.lean[0] = 20f64.to_radians(),
            Injection::JointSpike => f.arm_position[3] += 1.0,
            Injection::TorqueSpike => f.arm_torque[3] = 500.0,
            Injection::LegsDown => f.legs_deployed = 1,
            Injection::ImuStuck => {
                let frozen = *self.frozen.get_or_insert(f);
                f.lean = frozen.lean;
                f.rate = frozen.rate;
            }
            Injection::Rejected(n) => {
                self.link.foreign += n;
                self.link.replayed += n;
                self.link.corrupt += n;
            }
            Injection::Push(w, d) => {
                if self.tick == self.window.0 {
                    self.inner.sim_mut().push("body", w, d).unwrap_or_else(|e| panic!("{e}"));
                }
            }
            Injection::ShoulderPush(w, d) => {
                if self.tick == self.window.0 {
                    for link in ["left_link1", "right_link1"] {
                        self.inner.sim_mut().push(link, w, d).unwrap_or_else(|e| panic!("{e}"));
                    }
                }
            }
            Injection::RightArmBoardSilence => {
                let frozen = *self.frozen.get_or_insert(f);
                for j in RIGHT_ARM {
                    f.arm_position[j] = frozen.arm_position[j];
                    f.arm_position_incremental[j] = frozen.arm_position_incremental[j];
                    f.arm_torque[j] = frozen.arm_torque[j];
                }
            }
            Injection::None => {}
        }
        self.link.received += 1;
        Ok(f)
    }
    fn write(&mut self, command: &ActuatorCommand) -> Result<(), TransportError> {
        self.tick += 1;
        self.inner.write(command)
    }
    fn period(&self) -> f64 {
        self.inner.period()
    }
    fn link(&self) -> LinkStats {
        self.link
    }
    fn drivers(&self) -> DriverLinks {
        self.boards
    }
}

impl Faulty {
    fn lose(&mut self) -> Result<SensorFrame, TransportError> {
        self.link.lost += 1;
        Err(TransportError::Timeout)
    }
}

fn core(injection: Injection, window: (u64, u64)) -> Core<Faulty> {
    let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    let mut sim = Sim::new(SimConfig::new(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"));
    // The robot starts standing on its legs.
    sim.deploy_legs();
    let inner = SimTransport::new(sim, PERIOD).unwrap_or_else(|e| panic!("{e}"));
    let boards =
        DriverLinks { n: if injection == Injection::RightArmBoardSilence { 3 } else { 0 }, ..DriverLinks::default() };
    let t = Faulty { inner, injection, window, tick: 0, link: LinkStats::default(), frozen: None, rng: 7, boards };
    Core::new(&config, t).unwrap_or_else(|e| panic!("{e}"))
}

/// Run `ticks` ticks; `inputs(k)` gives each tick's operator inputs (tick 0 asks to balance).
fn run(core: &mut Core<Faulty>, ticks: u64, mut inputs: impl FnMut(u64) -> TickInputs) -> Vec<Record> {
    (0..ticks)
        .map(|k| {
            let mut i = inputs(k);
            if k == 0 {
                i.request = Some(Request::Balance);
            }
            core.tick(&i).unwrap_or_else(|e| panic!("tick {k}: {e}"))
        })
        .collect()
}

fn no_inputs(_: u64) -> TickInputs {
    TickInputs::default()
}

/// First tick at or after `from` whose events change the mode to `to` for `cause`.
fn reaction(records: &[Record], from: u64, to: Mode, cause: Cause) -> Option<u64> {
    let hit = |r: &&Record| {
        r.events
            .iter()
            .flatten()
            .any(|e| matches!(e.kind, EventKind::Mode { to: t, cause: c, .. } if t == to && c == cause))
    };
    records.iter().filter(|r| r.tick >= from).find(hit).map(|r| r.tick)
}

fn row(fault: &str, reaction: &str, ticks: u64) {
    println!("FAULT | {fault} | {reaction} | {:.1} ms ({ticks} ticks)", ticks as f64 * PERIOD * 1e3);
}

fn first_tilt_above(records: &[Record], deg: f64) -> u64 {
    records
        .iter()
        .find(|r| (r.frame.lean[0].cos() * r.frame.lean[1].cos()).acos().to_degrees() > deg)
        .map_or(u64::MAX, |r| r.tick)
}

fn max_tilt_deg(records: &[Record]) -> f64 {
    records.iter().map(|r| (r.frame.lean[0].cos() * r.frame.lean[1].cos()).acos().to_degrees()).fold(0.0, f64::max)
}

#[test]
fn the_robot_balances_unfaulted_and_the_run_is_deterministic() {
    let a = run(&mut core(Injection::None, (0, 0)), 3000, no_inputs);
    let b = run(&mut core(Injection::None, (0, 0)), 3000, no_inputs);
    assert_eq!(a, b);
    let done = reaction(&a, 0, Mode::Balancing, Cause::TransitionDone).unwrap_or_else(|| panic!("never balanced"));
    assert_eq!(done, 500, "transition_s = 1 s at 500 Hz");
    assert!(a.iter().all(|r| r.frame.legs_deployed == u32::from(r.tick == 0)), "legs up from the first tick");
    let last = a.last().unwrap_or_else(|| panic!("no ticks"));
    assert_eq!(last.mode, Mode::Balancing);
    assert!(last.ball_error() < 0.05, "ball error {}", last.ball_error());
    assert!(max_tilt_deg(&a) < 2.0);
}

#[test]
fn driver_silence_ends_in_safe_stop_on_the_legs() {
    let mut c = core(Injection::Silence, (INJECT, INJECT + 100));
    let r = run(&mut c, INJECT + 400, no_inputs);
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::DriverSilence))
        .unwrap_or_else(|| panic!("no safe stop"));
    assert_eq!(k - INJECT, 19, "the 20th lost frame stops");
    let rest = r
        .iter()
        .filter(|x| x.tick >= k)
        .all(|x| x.mode == Mode::SafeStop && x.legs_phase && x.command.drive == [0.0; 2]);
    assert!(rest);
    assert_eq!(r.last().map(|x| x.frame.legs_deployed), Some(1));
    // While frames were lost the last command went out again.
    let lost = r.iter().find(|x| x.tick == INJECT).unwrap_or_else(|| panic!("no tick"));
    let before = r.iter().find(|x| x.tick == INJECT - 1).unwrap_or_else(|| panic!("no tick"));
    assert!(!lost.received && lost.command.drive == before.command.drive);
    row(
        "driver silence (20 frames lost in a row)",
        "safe stop, legs down at once (no sensors to hold station on)",
        k - INJECT + 1,
    );
}

#[test]
fn a_five_percent_frame_loss_is_counted_and_ridden_through() {
    let mut c = core(Injection::Loss(0.05), (INJECT, u64::MAX));
    let r = run(&mut c, INJECT + 2500, no_inputs);
    let last = r.last().unwrap_or_else(|| panic!("no ticks"));
    assert_eq!(last.mode, Mode::Balancing);
    let lost = r.iter().filter(|x| !x.received).count() as u64;
    assert_eq!(c.supervisor().counts().lost, lost);
    assert!(lost > 80 && lost < 180, "{lost} lost of 2500");
    assert!(max_tilt_deg(&r) < 2.0 && last.ball_error() < 0.05, "{}", last.ball_error());
    row("frame loss 5% (single losses)", "counted, last command reused, keeps balancing", 0);
}

#[test]
fn a_silent_joint_board_holds_station_on_the_base_sensors_then_lowers_the_legs() {
    let mut c = core(Injection::RightArmBoardSilence, (INJECT, INJECT + 100));
    let r = run(&mut c, INJECT + 700, no_inputs);
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::JointDriverSilence))
        .unwrap_or_else(|| panic!("no safe stop"));
    assert_eq!(k - INJECT, 19, "the board's 20th lost frame stops");
    let at = r.iter().find(|x| x.tick == k).unwrap_or_else(|| panic!("no tick"));
    assert!(
        at.events
            .iter()
            .flatten()
            .any(|e| e.kind == EventKind::Driver { driver: 2, fault: Fault::JointDriverSilence, count: 1 }),
        "the board is named"
    );
    assert!(
        r.iter().filter(|x| x.tick >= INJECT && x.tick <= k).all(|x| x.fresh),
        "the controllers ran on the base's frames throughout"
    );
    let hold = reaction(&r, k, Mode::SafeStop, Cause::HoldDone).unwrap_or_else(|| panic!("no legs"));
    assert_eq!(hold - k, 500, "hold_s = 1 s");
    assert_eq!(r.last().map(|x| x.frame.legs_deployed), Some(1));
    assert!(max_tilt_deg(&r) < 2.0);
    assert_eq!(c.supervisor().counts().lost, 100);
    row(
        "one joint board silent (20 frames lost in a row)",
        "safe stop: hold station 1 s on the base's sensors, then legs",
        k - INJECT + 1,
    );
}

#[test]
fn a_single_nan_reading_is_skipped_and_a_persistent_one_stops() {
    let mut c = core(Injection::ImuNan, (INJECT, INJECT + 1));
    let r = run(&mut c, INJECT + 500, no_inputs);
    assert!(r.iter().all(|x| x.tick < 500 || x.mode == Mode::Balancing));
    let bad = r.iter().find(|x| x.tick == INJECT).unwrap_or_else(|| panic!("no tick"));
    assert!(bad.received && !bad.fresh && bad.has_fault(Fault::ImuNonFinite));
    assert_eq!(c.supervisor().counts().imu_invalid, 1);

    let mut c = core(Injection::ImuNan, (INJECT, u64::MAX));
    let r = run(&mut c, INJECT + 100, no_inputs);
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::DriverSilence))
        .unwrap_or_else(|| panic!("no safe stop"));
    assert_eq!(k - INJECT, 19);
    assert!(r.iter().all(|x| x.command.is_finite()));
    row("IMU NaN", "frame not acted on (last command reused); persistent: safe stop, legs", k - INJECT + 1);
}

#[test]
fn an_out_of_range_imu_reading_is_not_acted_on() {
    let mut c = core(Injection::ImuOutOfRange, (INJECT, u64::MAX));
    let r = run(&mut c, INJECT + 100, no_inputs);
    assert!(r.iter().find(|x| x.tick == INJECT).is_some_and(|x| !x.fresh && x.has_fault(Fault::ImuOutOfRange)));
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::DriverSilence))
        .unwrap_or_else(|| panic!("no safe stop"));
    assert_eq!(k - INJECT, 19);
    row("IMU out of range (rate 50 rad/s)", "frame not acted on; persistent: safe stop, legs", k - INJECT + 1);
}

#[test]
fn one_forged_20_deg_lean_or_one_joint_spike_is_not_believed_and_stops_nothing() {
    // Observation 2 of issue 16: one forged frame reading 20 deg took the balancing robot to
    // e-stop. A lean cannot change faster than the IMU's rate range, nor a joint faster than
    // the fastest joint turns.
    for injection in [Injection::ForgedLean, Injection::JointSpike] {
        let mut c = core(injection, (INJECT, INJECT + 1));
        let r = run(&mut c, INJECT + 500, no_inputs);
        let at = r.iter().find(|x| x.tick == INJECT).unwrap_or_else(|| panic!("no tick {INJECT}"));
        assert!(!at.fresh && at.has_fault(Fault::ImplausibleFrame), "{injection:?}: the frame was acted on");
        assert!(r.iter().all(|x| x.tick < INJECT || x.mode == Mode::Balancing), "{injection:?}: the mode changed");
        assert_eq!(c.supervisor().counts().implausible, 1, "{injection:?}");
        let after: Vec<Record> = r.into_iter().filter(|x| x.tick != INJECT).collect();
        assert!(max_tilt_deg(&after) < 2.0, "{injection:?}: {} deg", max_tilt_deg(&after));
    }
    row("one forged 20 deg lean, or a 1 rad joint spike", "frame not acted on; balancing goes on", 1);
}

#[test]
fn one_forged_torque_spike_stops_nothing_and_a_persistent_one_is_a_safe_stop() {
    // Item 2 of issue 16: a joint torque its actuator cannot produce is no reading.
    let mut c = core(Injection::TorqueSpike, (INJECT, INJECT + 1));
    let r = run(&mut c, INJECT + 500, no_inputs);
    let at = r.iter().find(|x| x.tick == INJECT).unwrap_or_else(|| panic!("no tick {INJECT}"));
    assert!(at.received && !at.fresh && at.has_fault(Fault::ImplausibleFrame), "the frame was acted on");
    assert!(r.iter().all(|x| x.tick < 500 || x.mode == Mode::Balancing), "the mode changed");
    assert_eq!(c.supervisor().counts().implausible, 1);
    assert!(r.iter().all(|x| x.frame.arm_torque[3].abs() < 500.0 || !x.fresh), "the spike reached the controllers");
    assert!(max_tilt_deg(&r) < 2.0);

    let mut c = core(Injection::TorqueSpike, (INJECT, u64::MAX));
    let r = run(&mut c, INJECT + 300, no_inputs);
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::DriverSilence))
        .unwrap_or_else(|| panic!("no safe stop"));
    assert_eq!(k - INJECT, 19, "the 20th implausible frame in a row stops");
    assert_eq!(c.supervisor().counts().implausible, 300);
    assert!(r.iter().filter(|x| x.tick >= k).all(|x| x.mode == Mode::SafeStop && x.legs_phase));
    assert_eq!(r.last().map(|x| x.frame.legs_deployed), Some(1));
    row(
        "arm torque beyond 1.5 x its peak (500 N m at the elbow)",
        "frame not acted on; persistent: safe stop, legs",
        k - INJECT + 1,
    );
}

#[test]
fn legs_that_read_down_while_balancing_are_a_fault_and_the_stop_lowers_them() {
    // Observation 4 of issue 16: the base board's legs were down for 5934 ticks while the
    // daemon reported balancing.
    let mut c = core(Injection::LegsDown, (INJECT, u64::MAX));
    let r = run(&mut c, INJECT + 300, no_inputs);
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::LegsMismatch))
        .unwrap_or_else(|| panic!("no safe stop for the legs"));
    assert_eq!(k - INJECT + 1, 100, "0.2 s of frames reading the legs down");
    assert!(r
        .iter()
        .filter(|x| x.tick > k)
        .all(|x| x.command.legs == ballbot_io::LegCommand::Deploy && x.command.drive == [0.0; 2]));
    row("legs read down while balancing", "safe stop, legs down at once", k - INJECT + 1);
}

#[test]
fn a_stuck_imu_stops_on_the_legs() {
    let mut c = core(Injection::ImuStuck, (INJECT, u64::MAX));
    let r = run(&mut c, INJECT + 200, no_inputs);
    let k =
        reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::ImuStuck)).unwrap_or_else(|| panic!("no safe stop"));
    // 25 identical readings: the first frozen one plus 24 repeats.
    assert_eq!(k - INJECT, 24);
    assert!(r.iter().filter(|x| x.tick >= k).all(|x| x.legs_phase));
    row("IMU stuck (25 identical readings)", "safe stop, legs down at once", k - INJECT + 1);
}

#[test]
fn forged_replayed_and_corrupt_frames_are_counted_and_change_nothing() {
    let clean = run(&mut core(Injection::None, (0, 0)), INJECT + 500, no_inputs);
    let mut c = core(Injection::Rejected(3), (INJECT, INJECT + 250));
    let r = run(&mut c, INJECT + 500, no_inputs);
    let counts = c.supervisor().counts();
    assert_eq!((counts.foreign, counts.replayed, counts.corrupt), (750, 750, 750));
    for (a, b) in clean.iter().zip(&r) {
        assert_eq!(a.command, b.command, "tick {}", a.tick);
        assert_eq!(a.mode, b.mode);
    }
    assert!(r
        .iter()
        .filter(|x| x.tick >= INJECT && x.tick < INJECT + 250)
        .all(|x| x.has_fault(Fault::ForeignFrame) && x.has_fault(Fault::ReplayedFrame)));
    row("forged / replayed / corrupt frames", "counted, ignored, logged; commands bit-identical", 0);
}

#[test]
fn a_push_beyond_the_lean_limit_stops_safely() {
    // A steady 2 x 55 N push at the shoulders: the robot leans into it, past 8 deg, without
    // saturating its drives.
    let mut c = core(Injection::ShoulderPush([55.0, 0.0, 0.0, 0.0, 0.0, 0.0], 3.0), (INJECT, INJECT + 1));
    let r = run(&mut c, INJECT + 1500, no_inputs);
    let modes: Vec<_> = r
        .iter()
        .flat_map(|x| x.events.iter().flatten().filter(|e| matches!(e.kind, EventKind::Mode { .. })).copied())
        .collect();
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::LeanLimit))
        .unwrap_or_else(|| panic!("no safe stop; max tilt {:.1} deg; {modes:?}", max_tilt_deg(&r)));
    let hold = reaction(&r, k, Mode::SafeStop, Cause::HoldDone).unwrap_or_else(|| panic!("no legs"));
    assert_eq!(hold - k, 500, "hold_s = 1 s");
    assert_eq!(r.last().map(|x| x.frame.legs_deployed), Some(1));
    let cross = first_tilt_above(&r, 8.0);
    assert_eq!(k, cross, "the tick that reads the tilt reacts");
    row(
        "lean beyond 8 deg (steady 2 x 55 N at the shoulders)",
        "safe stop: hold station 1 s, then legs",
        k - cross + 1,
    );
}

#[test]
fn a_tilt_beyond_the_estop_angle_cuts_the_torques() {
    let mut c = core(Injection::Push([1500.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.2), (INJECT, INJECT + 1));
    let r = run(&mut c, INJECT + 500, no_inputs);
    let k = reaction(&r, INJECT, Mode::EStop, Cause::Fault(Fault::LeanEStop))
        .unwrap_or_else(|| panic!("no e-stop; max tilt {:.1} deg", max_tilt_deg(&r)));
    assert!(r
        .iter()
        .filter(|x| x.tick >= k)
        .all(|x| x.command.drive == [0.0; 2] && x.command.arm.iter().all(|&a| a == 0.0)));
    let cross = first_tilt_above(&r, 15.0);
    assert_eq!(k, cross, "the tick that reads the tilt reacts");
    row("tilt beyond 15 deg (1500 N push for 0.2 s)", "e-stop: every torque cut, legs down", k - cross + 1);
}

#[test]
fn a_sustained_yaw_torque_saturates_and_stops() {
    // 120 N m about the vertical for 1 s: the 40 N m yaw motor cannot hold it.
    let mut c = core(Injection::Push([0.0, 0.0, 0.0, 0.0, 0.0, 120.0], 1.0), (INJECT, INJECT + 1));
    let r = run(&mut c, INJECT + 500, no_inputs);
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::TorqueSaturation))
        .unwrap_or_else(|| panic!("no safe stop"));
    let first =
        r.iter().find(|x| x.tick >= INJECT && x.command.yaw.abs() >= 0.999 * 40.0).map(|x| x.tick).unwrap_or(INJECT);
    assert_eq!(k - first, 49, "50 saturated ticks");
    row("torque saturation (yaw held at 40 N m, 50 ticks)", "safe stop: hold station, then legs", k - first + 1);
}

#[test]
fn an_overrun_streak_stops_safely() {
    let mut c = core(Injection::None, (0, 0));
    let r = run(&mut c, INJECT + 100, |k| TickInputs {
        overrun: (INJECT..INJECT + 10).contains(&k),
        ..TickInputs::default()
    });
    let k = reaction(&r, INJECT, Mode::SafeStop, Cause::Fault(Fault::OverrunStreak))
        .unwrap_or_else(|| panic!("no safe stop"));
    assert_eq!(k - INJECT, 9);
    let mut c = core(Injection::None, (0, 0));
    let r = run(&mut c, INJECT + 100, |k| TickInputs {
        overrun: (INJECT..INJECT + 9).contains(&k),
        ..TickInputs::default()
    });
    assert_eq!(r.last().map(|x| x.mode), Some(Mode::Balancing), "9 overruns are not a streak of 10");
    assert_eq!(c.supervisor().counts().overruns, 9);
    row("overrun streak (10 ticks late)", "safe stop: hold station, then legs", k - INJECT + 1);
}

#[test]
fn bad_commands_are_refused_with_a_reason_and_change_nothing() {
    let clean = run(&mut core(Injection::None, (0, 0)), INJECT + 10, no_inputs);
    let mut c = core(Injection::None, (0, 0));
    let bad = [
        Target { ball: [f64::NAN, 0.0], yaw: 0.0 },
        Target { ball: [9.0, 0.0], yaw: 0.0 },
        Target { ball: [0.0; 2], yaw: f64::INFINITY },
    ];
    let r = run(&mut c, INJECT + 10, |k| TickInputs {
        target: bad.get(k.saturating_sub(INJECT) as usize).copied().filter(|_| k >= INJECT),
        ..TickInputs::default()
    });
    let results: Vec<_> =
        r.iter().filter(|x| x.tick >= INJECT && x.tick < INJECT + 3).map(|x| x.input_result).collect();
    assert_eq!(
        results,
        [
            Some(CommandError::NonFinite { field: "ball" }),
            Some(CommandError::OutOfRange),
            Some(CommandError::NonFinite { field: "yaw" })
        ]
    );
    assert_eq!(c.supervisor().counts().bad_commands, 3);
    for (a, b) in clean.iter().zip(&r) {
        assert_eq!(a.command, b.command);
    }
    // A target while on the legs is refused too; a good one while balancing is taken, and the
    // reference reaches it by a planned move, not a step.
    let mut c = core(Injection::None, (0, 0));
    let r = run(&mut c, 2600, |k| TickInputs {
        target: (k == 10 || k == 599).then_some(Target { ball: [0.2, 0.0], yaw: 0.0 }),
        ..TickInputs::default()
    });
    assert_eq!(r.get(10).and_then(|x| x.input_result), Some(CommandError::NotBalancing));
    assert_eq!(r.get(599).map(|x| x.input_result), Some(None));
    let refs: Vec<f64> = r.iter().skip(599).map(|x| x.ball_ref[0]).collect();
    assert!(refs.windows(2).all(|w| (w[1] - w[0]).abs() < 2e-3), "the reference moves smoothly");
    assert_eq!(refs.last(), Some(&0.2));
    row("bad command (NaN, out of range, wrong mode)", "refused with a reason, counted, loop unchanged", 0);
}

#[test]
fn a_stop_holds_station_where_the_ball_is_then_lowers_the_legs() {
    let mut c = core(Injection::None, (0, 0));
    let mut r = run(&mut c, 601, |k| match k {
        600 => TickInputs { target: Some(Target { ball: [0.3, 0.0], yaw: 0.0 }), ..TickInputs::default() },
        _ => TickInputs::default(),
    });
    // The stop comes halfway through the planned move, at its fastest.
    while r.last().map(|x| x.ball_ref[0]).unwrap_or_default() < 0.15 {
        r.push(c.tick(&TickInputs::default()).unwrap_or_else(|e| panic!("{e}")));
    }
    let stop = r.len() as u64;
    r.push(
        c.tick(&TickInputs { request: Some(Request::Stop), ..TickInputs::default() }).unwrap_or_else(|e| panic!("{e}")),
    );
    r.extend((0..900).map(|_| c.tick(&TickInputs::default()).unwrap_or_else(|e| panic!("{e}"))));
    let at_stop = r.get(stop as usize).unwrap_or_else(|| panic!("no tick"));
    assert_eq!(at_stop.mode, Mode::SafeStop);
    assert!(at_stop.ball[0] > 0.01 && at_stop.ball[0] < 0.29, "mid-move: {:?}", at_stop.ball);
    let held = r.get(stop as usize + 1).map(|x| x.ball_ref).unwrap_or_default();
    assert_eq!(held, at_stop.ball, "the reference is where the ball was");
    let legs = reaction(&r, stop, Mode::SafeStop, Cause::HoldDone).unwrap_or_else(|| panic!("no legs"));
    assert_eq!(legs, stop + 500);
    let at_legs = r.get(legs as usize).unwrap_or_else(|| panic!("no tick"));
    assert!((at_legs.ball[0] - held[0]).abs() < 0.05, "held within 5 cm: {:?} vs {held:?}", at_legs.ball);
    assert_eq!(r.last().map(|x| x.frame.legs_deployed), Some(1));
}
