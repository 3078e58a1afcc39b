//! The daemon running a whole-body task (issue #7 item 2, SPEC.md §4 executive, §9): the
//! offline plan solved before the loop, the MPC in the tick or on its own thread with a
//! lock-free hand-off, and the faults of the MPC: a late step and a failed step keep the last
//! valid plan and are events; a streak of them falls back to station keeping.

use std::sync::atomic::AtomicBool;
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

use ballbot::config::Config;
use ballbot::daemon::core::{Core, Record, TickInputs};
use ballbot::daemon::rt::MonotonicClock;
use ballbot::daemon::run::{run, LoopOptions};
use ballbot::daemon::sim_core;
use ballbot::daemon::wholebody::Phase;
use ballbot::supervisor::{Cause, EventKind, Fault, Mode, Request};
use ballbot_sim::SimTransport;

const PERIOD: f64 = 0.002;

/// The tests on the wall clock run alone; the unpaced ones share the machine among themselves.
static MACHINE: RwLock<()> = RwLock::new(());

fn shared() -> RwLockReadGuard<'static, ()> {
    MACHINE.read().unwrap_or_else(|e| e.into_inner())
}

fn alone() -> RwLockWriteGuard<'static, ()> {
    MACHINE.write().unwrap_or_else(|e| e.into_inner())
}

fn config(task: &str, thread: bool, deadline_ms: f64) -> Config {
    let mut c = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    c.plan.task = task.into();
    c.plan.mpc_thread = thread;
    c.plan.mpc_deadline_ms = deadline_ms;
    c.plan.start_s = 0.5;
    c.services.enabled = false;
    c
}

/// `ticks` unpaced ticks, balancing requested at the first; every record.
fn ticks(core: &mut Core<SimTransport>, from: u64, n: u64) -> Vec<Record> {
    (from..from + n)
        .map(|k| {
            let inputs = if k == 0 {
                TickInputs { request: Some(Request::Balance), ..TickInputs::default() }
            } else {
                TickInputs::default()
            };
            core.tick(&inputs).unwrap_or_else(|e| panic!("tick {k}: {e}"))
        })
        .collect()
}

fn faults(records: &[Record], fault: Fault) -> Vec<u64> {
    records.iter().filter(|r| r.has_fault(fault)).map(|r| r.tick).collect()
}

/// Distance of the right hand to the wb-near-ee target (6.4.3.1).
fn hand_error(r: &Record) -> f64 {
    let h = r.hands[1];
    let t = [0.45, -0.3, 0.95];
    ((h[0] - t[0]).powi(2) + (h[1] - t[1]).powi(2) + (h[2] - t[2]).powi(2)).sqrt()
}

fn tilt_max_deg(records: &[Record]) -> f64 {
    records.iter().map(|r| r.frame.lean[0].hypot(r.frame.lean[1]).to_degrees()).fold(0.0, f64::max)
}

#[test]
fn wb_near_ee_in_tick_reaches_its_target_and_is_deterministic() {
    let _machine = shared();
    let go = || {
        let mut core = sim_core(&config("wb-near-ee", false, 50.0)).unwrap_or_else(|e| panic!("{e}"));
        let records = ticks(&mut core, 0, 5000);
        let wb = core.wholebody().unwrap_or_else(|| panic!("no whole-body task"));
        (records, *wb.counts(), wb.phase())
    };
    let (records, counts, phase) = go();
    let last = records.last().unwrap_or_else(|| panic!("no ticks"));
    let error = hand_error(last);
    println!(
        "in-tick wb-near-ee: {counts:?}, final right hand error {error:.4} m, tilt max {:.2} deg",
        tilt_max_deg(&records)
    );
    assert_eq!(phase, Phase::Done);
    assert_eq!(last.mode, Mode::Balancing);
    assert!(counts.requested >= 39, "{counts:?}");
    assert_eq!((counts.on_time, counts.late, counts.failed), (counts.requested, 0, 0));
    assert!(error < 0.05, "final hand {:?}", last.hands[1]);
    assert!(tilt_max_deg(&records) < 8.0);
    let (again, _, _) = go();
    assert!(
        records.iter().zip(&again).all(|(a, b)| a.command == b.command && a.frame == b.frame),
        "in-tick runs are bit-identical"
    );
}

#[test]
fn wb_near_ee_with_the_mpc_thread_on_the_paced_daemon_loop() {
    let _machine = alone();
    let mut c = config("wb-near-ee", true, 50.0);
    // The machine is shared with builds and other tests: an overrun streak or a streak of
    // late steps here says nothing of the hand-off (both faults have tests of their own), so
    // both are at their largest values: 1 s of late ticks, 10 late steps (the MPC horizon).
    c.supervisor.overrun_streak = 500;
    c.supervisor.mpc_fault_streak = 10;
    c.supervisor.stall_ms = 1000.0;
    let mut core = sim_core(&c).unwrap_or_else(|e| panic!("{e}"));
    let stop = AtomicBool::new(false);
    let opts =
        LoopOptions { duration: Some(6.5), pace: true, stop: &stop, notifier: None, status: None, services: None };
    let summary = run(&mut core, &c, &mut MonotonicClock::start(), None, opts).unwrap_or_else(|e| panic!("{e}"));
    let wb = core.take_wholebody().unwrap_or_else(|| panic!("no whole-body task"));
    let counts = *wb.counts();
    let phase = wb.phase();
    let stats = wb.finish().unwrap_or_else(|| panic!("no MPC thread"));
    println!("threaded wb-near-ee: {counts:?}, MPC thread {stats:?}, jitter {:?}", summary.jitter);
    // The plan ran to its end before the stop, every step handed over; the supervisor was
    // never in station keeping.
    assert_eq!(phase, Phase::Done, "{counts:?}");
    assert!(counts.requested >= 39);
    assert_eq!(stats.steps, counts.requested);
    assert_eq!(counts.on_time + counts.late + counts.failed, counts.requested);
    assert_eq!(counts.failed, 0);
    assert!(counts.used >= counts.requested - counts.late);
    assert_eq!(summary.counts.mpc_late, counts.late);
    assert!(summary.at_rest, "the stop after the task ended on the legs");
}

#[test]
fn late_mpc_steps_fall_back_to_station_keeping() {
    let _machine = shared();
    // A deadline no MPC step can meet (1 tick of an unpaced loop, ~40 us).
    let c = config("wb-near-ee", true, 0.001);
    let mut core = sim_core(&c).unwrap_or_else(|e| panic!("{e}"));
    let records = ticks(&mut core, 0, 2500);
    let late = faults(&records, Fault::MpcDeadline);
    let fallback = records
        .iter()
        .find_map(|r| {
            r.events
                .iter()
                .flatten()
                .find(|e| matches!(e.kind, EventKind::Mode { to: Mode::StationKeeping, .. }))
                .map(|e| (r.tick, e.kind))
        })
        .unwrap_or_else(|| panic!("no station keeping; late at {late:?}"));
    let wb = core.wholebody().unwrap_or_else(|| panic!("no whole-body task"));
    let start = wb.counts().started_tick.unwrap_or_else(|| panic!("never started"));
    println!("late steps at ticks {late:?}; plan start {start}; station keeping at {fallback:?}");
    assert_eq!(
        fallback.1,
        EventKind::Mode { from: Mode::Balancing, to: Mode::StationKeeping, cause: Cause::Fault(Fault::MpcDeadline) }
    );
    // The streak of 3 (the default): three consecutive knots, each late one tick after it
    // began. Normally knots 0, 1 and 2; a loaded machine that stalls this loop for a whole
    // MPC step lets an early one arrive in time, and the streak starts a knot later.
    assert_eq!(late.len(), 3, "{late:?}");
    let knot = (0.1 / PERIOD) as u64;
    let first = late.first().map_or(0, |&k| k.saturating_sub(start + 1) / knot);
    assert!(first <= 3, "knot {first} is the first late one: {late:?}");
    assert_eq!(late, (first..first + 3).map(|k| start + k * knot + 1).collect::<Vec<_>>());
    assert_eq!(
        fallback.0,
        start + (first + 2) * knot + 1,
        "fallback {:.3} s after the plan began",
        (fallback.0 - start) as f64 * PERIOD
    );
    assert_eq!(wb.phase(), Phase::Dropped);
    // Station keeping holds the ball where it was.
    let at = records.iter().position(|r| r.tick == fallback.0).unwrap_or_else(|| panic!("tick"));
    let held = records[at].ball_ref;
    let after = records.last().unwrap_or_else(|| panic!("ticks"));
    assert_eq!(after.mode, Mode::StationKeeping);
    assert_eq!(held, records[at - 1].ball, "the ball reference is the ball where it was");
    // The arms hold the joints they were measured at.
    assert_eq!(core.stack().references().arm_q, records[at - 1].frame.arm_position);
    assert_eq!(core.stack().references().arm_qd, [0.0; 14]);
    assert!(after.ball_ref == held, "the reference stays");
    assert!(after.ball_error() < 0.05, "ball {:?} kept near {held:?}", after.ball);
    assert!(tilt_max_deg(&records) < 8.0);
    // A `balance` request resumes balancing; the plan stays dropped.
    let r = core
        .tick(&TickInputs { request: Some(Request::Balance), ..TickInputs::default() })
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.mode, Mode::Balancing);
    assert_eq!(core.supervisor().counts().mpc_late, 3);
}

#[test]
fn a_late_step_below_the_streak_keeps_the_plan_and_balancing() {
    let _machine = shared();
    // Every step misses its 1-tick deadline, and the streak is the largest allowed, the MPC
    // horizon of 10: each late step is an event, the supervisor stays balancing through 9 of
    // them, and the plans that arrive late are used; the 10th falls back to station keeping.
    let mut c = config("wb-near-ee", true, 0.001);
    c.supervisor.mpc_fault_streak = 10;
    let mut core = sim_core(&c).unwrap_or_else(|e| panic!("{e}"));
    let mut records = Vec::new();
    while faults(&records, Fault::MpcDeadline).len() < 9 && records.len() < 5000 {
        records.extend(ticks(&mut core, records.len() as u64, 1));
    }
    let wb = core.wholebody().unwrap_or_else(|| panic!("no whole-body task"));
    println!("{:?}", wb.counts());
    assert_eq!(faults(&records, Fault::MpcDeadline).len(), 9);
    assert!(records.iter().all(|r| r.mode != Mode::StationKeeping));
    assert!(matches!(wb.phase(), Phase::Running { .. }));
    while faults(&records, Fault::MpcDeadline).len() < 10 && records.len() < 5000 {
        records.extend(ticks(&mut core, records.len() as u64, 1));
    }
    let last = records.last().unwrap_or_else(|| panic!("no ticks"));
    assert_eq!(last.mode, Mode::StationKeeping, "the 10th late step in a row");
    // Late plans still arrived and were used: the task went on until the streak.
    let wb = core.wholebody().unwrap_or_else(|| panic!("no whole-body task"));
    assert!(wb.counts().used >= 1, "{:?}", wb.counts());
}

#[test]
fn failed_mpc_steps_keep_the_last_plan_and_fall_back_to_station_keeping() {
    let _machine = shared();
    use ballbot::daemon::wholebody::WholeBodyRun;
    use ballbot::executive::Supervise;
    use ballbot::supervisor::Supervisor;
    use ballbot_control::stack::{BallbotStack, StackConfig};
    use ballbot_io::{ActuatorCommand, DriverLinks, LinkStats, SensorFrame};
    use ballbot_sim::Variant;

    // In the tick, so that every knot's step is judged at once. A NaN arm encoder reaches the
    // MPC (the supervisor would refuse the frame; here the MPC is driven directly): its solve
    // fails with a typed error, the last valid plan stays in use.
    let mut c = config("wb-near-ee", false, 50.0);
    c.supervisor.transition_s = 0.0;
    let model = ballbot_model::Model::from_urdf_str(Variant::SevenDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
    let mut wb = WholeBodyRun::new(&c, &model, None).unwrap_or_else(|e| panic!("{e}"));
    let mut stack = BallbotStack::new(StackConfig::new(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"));
    let robot = ballbot_model::ballbot::Robot::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
    let mut sup = Supervisor::new(c.supervisor.clone(), robot.limits, PERIOD);
    sup.request(Request::Balance).unwrap_or_else(|e| panic!("{e}"));
    let mut frame = SensorFrame { n_arm: 14, ..SensorFrame::default() };
    let mut events = Vec::new();
    let start_ticks = (c.plan.start_s / PERIOD).round() as u64;
    let knot = (0.1 / PERIOD) as u64;
    for k in 0..(start_ticks + 6 * knot) {
        // Knot 2 on, the right arm's first encoder reads NaN.
        let x = 1e-4 * (k as f64 * 0.7).sin();
        frame.lean = [x, -x];
        frame.rate = [x, x, -x];
        if k == start_ticks + 2 * knot {
            frame.arm_position[7] = f64::NAN;
        }
        // As in the daemon's tick: the plan first, then the supervised executive tick.
        wb.drive(k, &frame, [0.0; 2], &mut stack, &mut sup);
        let ok = sup.admit(
            k,
            Some(&SensorFrame { arm_position: [0.0; 14], ..frame }),
            &LinkStats::default(),
            &DriverLinks::default(),
        );
        let mut cmd = ActuatorCommand::default();
        sup.supervise(k, &frame, &mut cmd, ok);
        events.extend(sup.events().iter().copied());
        sup.clear_events();
    }
    let failed: Vec<u64> = events
        .iter()
        .filter(|e| e.kind == EventKind::Fault { fault: Fault::MpcFailed, count: 1 })
        .map(|e| e.tick)
        .collect();
    let fallback = events
        .iter()
        .find(|e| matches!(e.kind, EventKind::Mode { to: Mode::StationKeeping, .. }))
        .unwrap_or_else(|| panic!("no station keeping: {events:?}"));
    let start = wb.counts().started_tick.unwrap_or_else(|| panic!("never started"));
    println!("failed steps at {failed:?}, plan start {start}, station keeping at {}", fallback.tick);
    assert_eq!(failed, vec![start + 2 * knot, start + 3 * knot, start + 4 * knot]);
    assert_eq!(
        fallback.kind,
        EventKind::Mode { from: Mode::Balancing, to: Mode::StationKeeping, cause: Cause::Fault(Fault::MpcFailed) }
    );
    assert_eq!(fallback.tick, start + 4 * knot);
    assert_eq!(
        *wb.counts(),
        ballbot::daemon::wholebody::RunCounts {
            requested: 5,
            on_time: 2,
            late: 0,
            failed: 3,
            used: 2,
            started_tick: Some(start),
            done_tick: None,
            dropped_tick: Some(start + 4 * knot)
        }
    );
    // The plan in use stayed the last valid one (knot 1's) until the fallback.
    assert_eq!(wb.current().map(|p| p.knot), Some(1));
    assert_eq!(sup.mode(), Mode::StationKeeping);
    assert_eq!(sup.counts().mpc_failed, 3);
}

/// Run wb-near-ee on the daemon loop for 6.5 s, logged, and replay the log.
fn logged_and_replayed(thread: bool) -> (ballbot::daemon::replay::ReplayReport, u64, Option<Phase>, u64) {
    use ballbot::daemon::log;
    use ballbot::daemon::rt::SimClock;
    let text = ballbot::config::DEFAULT_TOML
        .replace("task = \"\"", "task = \"wb-near-ee\"")
        .replace("enabled = true", "enabled = false");
    // On the wall clock a loaded machine can make a streak of overruns or late steps, and
    // the fallback to station keeping that follows is logged and replayed like any plan; this
    // test is about the replay of handed-over plans, so the streaks are at their largest values.
    let text = if thread {
        text.replace("overrun_streak = 10", "overrun_streak = 500")
            .replace("mpc_fault_streak = 3", "mpc_fault_streak = 10")
            .replace("stall_ms = 50.0", "stall_ms = 1000.0")
    } else {
        text.replace("mpc_thread = true", "mpc_thread = false")
    };
    let c = Config::from_toml(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((c.plan.task.as_str(), c.plan.mpc_thread), ("wb-near-ee", thread));
    if thread {
        assert_eq!((c.supervisor.overrun_streak, c.supervisor.mpc_fault_streak), (500, 10));
    }
    let dir = std::env::temp_dir().join(format!("ballbotd-wb-replay-{}-{thread}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("wb.mcap");
    let (mut sink, writer) = log::start(log::Outputs::file(&path), &text, 64, 8192).unwrap_or_else(|e| panic!("{e}"));
    let mut core = sim_core(&c).unwrap_or_else(|e| panic!("{e}"));
    let stop = AtomicBool::new(false);
    let opts =
        LoopOptions { duration: Some(6.5), pace: true, stop: &stop, notifier: None, status: None, services: None };
    // The MPC thread's plans arrive when its steps end: on the wall clock, not repeatably.
    let summary = if thread {
        run(&mut core, &c, &mut MonotonicClock::start(), Some(&mut sink), opts)
    } else {
        run(&mut core, &c, &mut SimClock::default(), Some(&mut sink), opts)
    };
    let summary = summary.unwrap_or_else(|e| panic!("{e}"));
    let wb = core.take_wholebody();
    let phase = wb.as_ref().map(|w| w.phase());
    let received = wb.as_ref().map_or(0, |w| w.counts().on_time + w.counts().late);
    // Join the MPC thread before the log is closed.
    if let Some(w) = wb {
        w.finish();
    }
    writer.finish(sink).unwrap_or_else(|e| panic!("{e}"));
    let r = ballbot::daemon::replay::replay(&path, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    let _ = std::fs::remove_dir_all(&dir);
    (r, summary.ticks, phase, received)
}

#[test]
fn a_log_of_a_whole_body_task_with_the_mpc_in_the_tick_replays_bit_for_bit() {
    let _machine = shared();
    let (r, ticks, phase, _) = logged_and_replayed(false);
    assert_eq!(phase, Some(Phase::Done));
    assert_eq!(r.ticks, ticks);
    assert_eq!((r.differing, r.mode_differences), (0, 0), "{r:?}");
}

/// The MPC thread's plans arrive at ticks no run repeats; the log's /mpc channel says which
/// tick took which plan, and the replay delivers each there.
#[test]
fn a_log_of_a_whole_body_task_with_the_mpc_thread_replays_bit_for_bit() {
    let _machine = alone();
    let (r, ticks, phase, received) = logged_and_replayed(true);
    println!("threaded wb-near-ee: {ticks} ticks, {received} plans handed over, phase {phase:?}; replay {r:?}");
    assert!(received >= 10, "{received} plans");
    assert_eq!(r.ticks, ticks);
    assert_eq!((r.differing, r.mode_differences), (0, 0), "{r:?}");
}

#[test]
fn a_task_whose_plan_leans_beyond_the_supervisors_limit_is_refused_before_the_loop() {
    let _machine = shared();
    // wb-base plans 9.8 deg of lean to roll to [1, 1] m in 4 s; the supervisor stops at 8.
    match sim_core(&config("wb-base", false, 50.0)) {
        Err(e) => {
            let text = e.to_string();
            assert!(text.contains("wb-base") && text.contains("supervisor.lean_limit_deg"), "{text}");
        }
        Ok(_) => panic!("wb-base accepted with an 8 deg lean limit"),
    }
    let mut c = config("wb-base", false, 50.0);
    c.supervisor.lean_limit_deg = 12.0;
    assert!(sim_core(&c).is_ok());
}
