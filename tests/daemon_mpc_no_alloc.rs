//! Zero-allocation proof of the daemon's MPC thread work (SPEC.md §1, §8; issue #7 item 2):
//! after the first step, `MpcRunner::step` (start state, the MPC step, the fixed-size plan
//! slice with each knot's virtual lean) allocates nothing on the daemon's default task,
//! wb-near-ee, valid or failed, clarabel's QP solve included (its timers patched,
//! `vendor/clarabel/PATCHED.md`).

use ballbot::daemon::wholebody::{daemon_task, MpcRunner, StepRequest};
use ballbot_io::MAX_ARM;
use ballbot_model::Model;
use ballbot_plan::{MpcConfig, Planner};

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

use ballbot_testkit::allocations_during as count;

#[test]
fn the_mpc_threads_step_allocates_nothing_after_the_first() {
    let model = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/robots/cmu_ballbot_7dof.urdf"))
        .unwrap_or_else(|e| panic!("{e}"));
    let task = daemon_task("wb-near-ee").unwrap_or_else(|e| panic!("{e}"));
    let plan =
        Planner::new(&model, &task).and_then(|mut p| p.solve(None, &mut |_| {})).unwrap_or_else(|e| panic!("{e}"));
    let mut runner = MpcRunner::new(&model, &task, &plan, MpcConfig::default()).unwrap_or_else(|e| panic!("{e}"));
    let arms = [0.01; MAX_ARM];
    let mut counts = Vec::with_capacity(16);
    for knot in 0..12 {
        let mut arm_q = arms;
        if knot == 6 {
            arm_q[3] = f64::NAN;
        }
        let (n, slice) = count(|| runner.step(&StepRequest { knot, arm_q }));
        assert_eq!(slice.failed, knot == 6, "knot {knot}");
        counts.push(n);
    }
    println!("allocations per MpcRunner step: {counts:?}");
    for (knot, &n) in counts.iter().enumerate().skip(1) {
        assert_eq!(n, 0, "knot {knot}: {counts:?}");
    }
}
