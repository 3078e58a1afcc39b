//! Offline plan (N = 40, dt = 0.1 s; thesis: 21-38 s with Ipopt) on the 7-DOF ballbot with the
//! tasks of wb-single-ee (6.4.2.1), wb-base (6.4.2.3) and wb-far-ee (6.4.3.2), and one MPC
//! step (N = 10; thesis: about 50 ms) along the wb-base plan.

use ballbot_model::Model;
use ballbot_plan::experiments::Experiment;
use ballbot_plan::{Mpc, MpcConfig, Planner};
use criterion::{criterion_group, criterion_main, Criterion};

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/cmu_ballbot_7dof.urdf")).unwrap()
}

fn offline(c: &mut Criterion) {
    let m = model();
    let mut g = c.benchmark_group("offline_plan_n40");
    g.sample_size(10);
    for e in [Experiment::SingleEe, Experiment::Base, Experiment::FarEe] {
        let (name, task) = (e.name(), e.thesis_task(40));
        let mut planner = Planner::new(&m, &task).unwrap();
        let plan = planner.solve(None, &mut |_| {}).unwrap();
        let p = plan.profile;
        eprintln!(
            "{name}: {} iterations, {:.3} s: derivatives {:.1}%, assembly {:.1}%, QP {:.1}%, line search {:.1}%; QP {} variables, {} constraints, nnz P {}, A {}",
            plan.iterations,
            p.total_s,
            100.0 * p.derivatives_s / p.total_s,
            100.0 * p.assembly_s / p.total_s,
            100.0 * p.qp_s / p.total_s,
            100.0 * p.line_search_s / p.total_s,
            plan.qp_size[0],
            plan.qp_size[1],
            plan.qp_size[2],
            plan.qp_size[3]
        );
        g.bench_function(name, |b| b.iter(|| planner.solve(None, &mut |_| {}).unwrap()));
    }
    g.finish();
}

fn mpc(c: &mut Criterion) {
    let m = model();
    let task = Experiment::Base.thesis_task(40);
    let plan = Planner::new(&m, &task).unwrap().solve(None, &mut |_| {}).unwrap();
    let mut mpc = Mpc::new(&m, &task, &plan, MpcConfig::default()).unwrap();
    let mut g = c.benchmark_group("mpc_step_n10");
    // Steps along the plan, restarted at its start: each sample is one real-time iteration.
    let mut k = 0;
    g.bench_function("wb-base", |b| {
        b.iter(|| {
            let knot = &plan.knots[k % 30];
            let solve_s = mpc.step(k % 30, &knot.q, &knot.v).solve_s;
            k += 1;
            solve_s
        })
    });
    g.finish();
}

criterion_group!(benches, offline, mpc);
criterion_main!(benches);
