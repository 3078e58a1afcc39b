//! Zero-allocation proof of the full 500 Hz control tick (SPEC.md §1, §8): `Executive::step`
//! over the scenario stack (odometry, payload estimate from the joint torques, COM-lean with
//! the estimated payload, balancing cascade, lean-rate feedback, arm joint control) does not
//! touch the heap, on arm ticks and on balance-only ticks, for both robot variants. A counting
//! global allocator wraps `System`; the count is per thread so that other tests running in
//! parallel do not disturb it.

mod common;

use ballbot_sim::Variant;
use common::tick::replayed;

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

use ballbot_testkit::allocations;

/// Run 1000 ticks and count the allocations of arm ticks and of balance-only ticks apart.
fn check(variant: Variant) {
    let mut exec = replayed(variant, 2.0, 500);
    // The counter sees this thread's allocations.
    let before = allocations();
    let probe = std::hint::black_box(vec![0u8; 16]);
    assert_eq!(allocations() - before, 1);
    drop(probe);
    let (mut arm_ticks, mut other_ticks) = (0u32, 0u32);
    let (mut arm_allocs, mut other_allocs) = (0u64, 0u64);
    let mut estimate = 0.0;
    for _ in 0..1000 {
        let before = allocations();
        let tick = exec.step();
        let n = allocations() - before;
        let tick = tick.unwrap_or_else(|e| panic!("{variant:?}: {e}"));
        if tick.arms_ran {
            arm_ticks += 1;
            arm_allocs += n;
        } else {
            other_ticks += 1;
            other_allocs += n;
        }
        estimate = exec.stack().payload_estimate();
    }
    assert_eq!((arm_ticks, other_ticks), (500, 500));
    // The payload estimate is live (the replay is of a robot holding 10 or 15 kg).
    assert!(estimate > 5.0, "{variant:?}: payload estimate {estimate} kg: the estimator did not run");
    assert_eq!(arm_allocs, 0, "{variant:?}: {arm_allocs} allocations in {arm_ticks} arm ticks");
    assert_eq!(other_allocs, 0, "{variant:?}: {other_allocs} allocations in {other_ticks} balance-only ticks");
}

#[test]
fn the_7dof_tick_does_not_allocate() {
    check(Variant::SevenDof);
}

#[test]
fn the_2dof_tick_does_not_allocate() {
    check(Variant::TwoDof);
}
