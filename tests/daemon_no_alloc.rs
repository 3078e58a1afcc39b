//! Zero-allocation proof of the daemon's control thread (SPEC.md §1, §8): a supervised tick
//! (executive, BallbotStack, supervisor), the record into the log queue, the real-time clock
//! and the jitter statistics touch no heap once started. A counting global allocator wraps
//! `System`, per thread so the log writer thread and other tests do not disturb it.

use ballbot::config::Config;
use ballbot::daemon::core::{EeTarget, Target, TickInputs};
use ballbot::daemon::rt::{Clock, JitterStats, MonotonicClock};
use ballbot::daemon::{log, sim_core};
use ballbot::supervisor::Request;

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

use ballbot_testkit::allocations;

#[test]
fn the_control_thread_allocates_nothing_per_tick() {
    let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    let mut core = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
    let dir = std::env::temp_dir().join(format!("ballbotd-noalloc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let (mut sink, writer) =
        log::start(log::Outputs::file(&dir.join("t.mcap")), ballbot::config::DEFAULT_TOML, 64, 4096)
            .unwrap_or_else(|e| panic!("{e}"));
    let mut clock = MonotonicClock::start();
    let mut jitter = JitterStats::default();
    let mut tick = |k: u64, inputs: &TickInputs| {
        let woke = clock.now_ns();
        clock.sleep_until(woke);
        let mut r = core.tick(inputs).unwrap_or_else(|e| panic!("tick {k}: {e}"));
        r.compute_ns = clock.now_ns() - woke;
        jitter.record(r.compute_ns, false);
        assert!(sink.push(&r));
        (r.input_result, r.task_mode)
    };
    tick(0, &TickInputs { request: Some(Request::Balance), ..TickInputs::default() });
    for k in 1..600 {
        tick(k, &TickInputs::default());
    }
    let before = allocations();
    for k in 600..2600 {
        // Operator inputs on the way: a target, a refused one, an overrun flag.
        let inputs = match k {
            700 => TickInputs { target: Some(Target { ball: [0.1, 0.0], yaw: 0.0 }), ..TickInputs::default() },
            800 => TickInputs { target: Some(Target { ball: [f64::NAN, 0.0], yaw: 0.0 }), ..TickInputs::default() },
            900 => TickInputs { overrun: true, ..TickInputs::default() },
            // An end-effector target: the right arm switches to task space; a refused one.
            1000 => TickInputs {
                ee: Some(EeTarget {
                    hand: ballbot_arms::Arm::Right,
                    position: [0.1, -0.25, 0.8],
                    orientation: [0.0, 0.0, 0.0, 1.0],
                    duration: 1.0,
                }),
                ..TickInputs::default()
            },
            1100 => TickInputs {
                ee: Some(EeTarget {
                    hand: ballbot_arms::Arm::Left,
                    position: [0.1, 0.25, 0.8],
                    orientation: [0.0, 0.0, 0.0, 2.0],
                    duration: 1.0,
                }),
                ..TickInputs::default()
            },
            2500 => TickInputs { request: Some(Request::Stop), ..TickInputs::default() },
            _ => TickInputs::default(),
        };
        let (result, task_mode) = tick(k, &inputs);
        if k == 1000 {
            assert_eq!((result, task_mode), (None, [false, true]), "the end-effector target is accepted");
        }
        if k == 1100 {
            assert!(result.is_some(), "the non-unit quaternion is refused");
        }
    }
    let during = allocations() - before;
    assert_eq!(during, 0, "{during} allocations in 2000 control ticks");
    let summary = writer.finish(sink).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(summary.ticks, 2600);
    let _ = std::fs::remove_dir_all(&dir);
}
