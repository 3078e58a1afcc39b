//! Zero-allocation proof of the daemon's control thread while a whole-body task runs with the
//! MPC on its own thread (SPEC.md §1, §8; issue #7 item 2): every tick from the plan's start
//! to its end (requests to the MPC thread, plans handed back through the lock-free ring, the
//! deadline judged, references followed) touches no heap on the control thread. The counting
//! allocator counts per thread, so the MPC thread's own allocations do not count here.

use ballbot::config::Config;
use ballbot::daemon::core::TickInputs;
use ballbot::daemon::rt::{Clock, MonotonicClock};
use ballbot::daemon::sim_core;
use ballbot::daemon::wholebody::Phase;
use ballbot::supervisor::{Mode, Request};

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

use ballbot_testkit::allocations;

#[test]
fn the_control_thread_allocates_nothing_while_the_mpc_thread_plans() {
    let mut config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    config.plan.task = "wb-near-ee".into();
    config.plan.mpc_thread = true;
    config.plan.start_s = 0.2;
    // On a loaded machine steps may be late; the fallback would end the task early, so the
    // streak is the largest allowed (10 steps, the MPC horizon).
    config.supervisor.mpc_fault_streak = 10;
    let mut core = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
    let mut clock = MonotonicClock::start();
    let period_ns = 2_000_000;
    let mut deadline = clock.now_ns();
    let mut tick = |k: u64, core: &mut ballbot::daemon::core::Core<ballbot_sim::SimTransport>| {
        clock.sleep_until(deadline);
        deadline += period_ns;
        let inputs = if k == 0 {
            TickInputs { request: Some(Request::Balance), ..TickInputs::default() }
        } else {
            TickInputs::default()
        };
        core.tick(&inputs).unwrap_or_else(|e| panic!("tick {k}: {e}"))
    };
    // Up to balancing, before the plan starts.
    let mut k = 0;
    while core.wholebody().map(|w| w.phase()) == Some(Phase::Waiting) {
        tick(k, &mut core);
        k += 1;
    }
    let before = allocations();
    let mut n = 0;
    let mut hand = [f64::NAN; 3];
    while matches!(core.wholebody().map(|w| w.phase()), Some(Phase::Running { .. })) && n < 3000 {
        let r = tick(k, &mut core);
        assert_eq!(r.mode, Mode::Balancing);
        hand = [r.hands[1][0], r.hands[1][1], r.hands[1][2]];
        k += 1;
        n += 1;
    }
    let during = allocations() - before;
    // The right hand reached the wb-near-ee target (6.4.3.1) through the threaded MPC.
    let target = [0.45, -0.3, 0.95];
    let error = ((hand[0] - target[0]).powi(2) + (hand[1] - target[1]).powi(2) + (hand[2] - target[2]).powi(2)).sqrt();
    let wb = core.take_wholebody().unwrap_or_else(|| panic!("no task"));
    let counts = *wb.counts();
    assert_eq!(wb.phase(), Phase::Done, "{counts:?}");
    assert!(counts.used >= 30, "plans from the MPC thread were used: {counts:?}");
    assert_eq!(during, 0, "{during} allocations in {n} control ticks with the MPC thread running");
    let stats = wb.finish().unwrap_or_else(|| panic!("no thread"));
    println!("{n} ticks, {counts:?}, {stats:?}, right hand {error:.4} m from its target");
    assert!(error < 0.05, "right hand at {hand:?}, {error} m from {target:?}");
}
