//! Zero-allocation proof of the MPC step (SPEC.md §1, §8; issue #7 item 2): after the first
//! step, which sets clarabel's workspace up, `Mpc::step` allocates nothing, on a valid step
//! and on a failed one (a NaN measured state, a typed error), clarabel's QP solve included.
//!
//! Published clarabel 0.11.1 allocates inside every `solve`: resetting its "solve" timer
//! dropped the nested timers' maps, which the next solve built again. The workspace uses it
//! with that patched (`vendor/clarabel/PATCHED.md`); the first test pins the patch on a QP of
//! its own.

use ballbot_model::Model;
use ballbot_plan::experiments::Experiment;
use ballbot_plan::{Mpc, MpcConfig, Planner, Task};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

use ballbot_testkit::allocations_during as count;

/// Allocations of one clarabel `solve` after the first, on a small QP with an equality and
/// inequalities, with the MPC's settings (no presolve, no verbose output).
fn clarabel_allocations_per_solve() -> u64 {
    let p = CscMatrix::new(3, 3, vec![0, 1, 2, 3], vec![0, 1, 2], vec![1.0, 2.0, 3.0]);
    let a = CscMatrix::new(4, 3, vec![0, 2, 4, 6], vec![0, 1, 0, 2, 0, 3], vec![1.0; 6]);
    let (q, b) = (vec![1.0, -1.0, 0.5], vec![1.0, 2.0, 2.0, 2.0]);
    let cones = [SupportedConeT::ZeroConeT(1), SupportedConeT::NonnegativeConeT(3)];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .build()
        .expect("settings");
    let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("a QP");
    solver.solve();
    let counts: Vec<u64> = (0..5)
        .map(|i| {
            let (q, pv, av) = (vec![1.0, -1.0 - i as f64, 0.5], vec![1.0, 2.0 + i as f64, 3.0], vec![1.0; 6]);
            let (updates, ok) = count(|| {
                solver.update_q(&q).is_ok()
                    && solver.update_P(&pv).is_ok()
                    && solver.update_A(&av).is_ok()
                    && solver.update_b(&b).is_ok()
            });
            assert!(ok, "updates with the same sparsity");
            assert_eq!(updates, 0, "clarabel's update calls allocate nothing");
            let (n, _) = count(|| solver.solve());
            assert_eq!(solver.solution.status, SolverStatus::Solved);
            n
        })
        .collect();
    assert!(counts.windows(2).all(|w| w[0] == w[1]), "the same count every solve: {counts:?}");
    counts[0]
}

#[test]
fn a_clarabel_solve_after_the_first_allocates_nothing() {
    assert_eq!(clarabel_allocations_per_solve(), 0);
}

/// Step the MPC 22 times along the offline plan of `task` on the plan's own model (the next
/// state is the MPC's first knot), step 12 from a NaN measured state; the allocations of each
/// step, and the final configuration.
fn steps_along_the_plan(task: &Task) -> (Vec<u64>, Vec<f64>) {
    let m = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/cmu_ballbot_7dof.urdf"))
        .expect("the 7-DOF URDF");
    let plan = Planner::new(&m, task).and_then(|mut p| p.solve(None, &mut |_| {})).expect("the offline plan");
    let mut mpc = Mpc::new(&m, task, &plan, MpcConfig::default()).expect("the MPC");
    let nv = m.nv();
    // The plant is the plan's own model: the next state is the MPC's first knot.
    let (mut q, mut v) = (plan.knots[0].q.clone(), plan.knots[0].v.clone());
    let (mut next_q, mut next_v) = (q.clone(), v.clone());
    let mut bad = q.clone();
    let mut counts = Vec::with_capacity(32);
    for k in 0..22 {
        // At step 12 a NaN in the measured state: a typed error before any QP, the last
        // plan kept (shifted).
        bad.copy_from_slice(&q);
        bad[7] = f64::NAN;
        let start = if k == 12 { &bad } else { &q };
        let (n, (failed, whole)) = count(|| {
            let step = mpc.step(k, start, &v);
            let whole = step.len() == 10
                && step
                    .knots()
                    .all(|(q, v)| q.len() == nv && v.len() == nv && q.iter().chain(v).all(|x| x.is_finite()));
            if let (Some(q), Some(v)) = (step.q(0), step.v(0)) {
                next_q.copy_from_slice(q);
                next_v.copy_from_slice(v);
            }
            (step.failed.clone(), whole)
        });
        assert!(whole, "step {k}: ten finite knots");
        if k == 12 {
            assert_eq!(failed, Some(ballbot_plan::PlanError::NonFiniteInitialState { index: 7 }));
            assert_eq!(n, 0, "a failed step allocates nothing");
        } else {
            assert!(failed.is_none(), "step {k}: {failed:?}");
        }
        q.copy_from_slice(&next_q);
        v.copy_from_slice(&next_v);
        counts.push(n);
    }
    (counts, q)
}

/// Step 0 sets clarabel up; every later step, valid (one QP) or failed (step 12, none),
/// allocates nothing.
fn assert_no_allocation_after_the_first_step(counts: &[u64]) {
    assert!(counts.iter().skip(1).all(|&n| n == 0), "allocations per step {counts:?}");
    println!("allocations per MPC step: {counts:?}");
}

#[test]
fn an_mpc_step_allocates_nothing_along_the_wb_base_plan() {
    let (counts, q) = steps_along_the_plan(&Experiment::Base.thesis_task(40));
    assert_no_allocation_after_the_first_step(&counts);
    assert!((q[0] - 1.0).hypot(q[1] - 1.0) < 0.5, "the ball moves toward the target: {:?}", &q[..2]);
}

/// The reach of wb-near-ee (6.4.3.1), the daemon's default task: the end-effector cost and its
/// curvature terms (the clipped Hessian of 6.8's position term) run in every evaluation.
#[test]
fn an_mpc_step_allocates_nothing_along_the_wb_near_ee_plan() {
    let (counts, _) = steps_along_the_plan(&Experiment::NearEe.thesis_task(40));
    assert_no_allocation_after_the_first_step(&counts);
}
