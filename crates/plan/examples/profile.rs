//! Where a solve's time goes: each whole-body task of 6.4 solved offline (N = 40, dt = 0.1 s)
//! with its iterations and profile, then the MPC (N = 10) stepped 60 times along each plan on
//! the plan's own model, with its p50 / p99 step time. `cargo run --release --example profile
//! -p ballbot-plan [task | mpc]` (`mpc`: wb-base alone); stable under `valgrind
//! --tool=callgrind`.

use ballbot_model::Model;
use ballbot_plan::experiments::Experiment;
use ballbot_plan::{Mpc, MpcConfig, Planner};

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/cmu_ballbot_7dof.urdf"))
        .expect("the 7-DOF URDF")
}

fn main() {
    let only = std::env::args().nth(1);
    let m = model();
    for e in Experiment::ALL {
        let (name, task) = (e.name(), e.thesis_task(40));
        let wanted = match only.as_deref() {
            None => true,
            Some("mpc") => name == "wb-base",
            Some(o) => o == name,
        };
        if !wanted {
            continue;
        }
        let mut planner = Planner::new(&m, &task).expect("a valid task");
        let verbose = std::env::var_os("PROFILE_VERBOSE").is_some();
        let plan = match planner.solve(None, &mut |it| {
            if verbose {
                println!(
                    "  it {:2} cost {:11.5e} merit {:11.5e} viol {:8.1e} stat {:8.1e} comp {:8.1e} step {:.3} |d| {:8.1e} pred {:8.1e} qp {}",
                    it.iteration, it.cost, it.merit, it.violation, it.stationarity, it.complementarity, it.step, it.step_norm, it.predicted_decrease, it.qp_iterations
                )
            }
        }) {
            Ok(p) => p,
            Err(e) => {
                println!("{name}: {e}");
                continue;
            }
        };
        let p = plan.profile;
        let qp_its: u32 = plan.history.iter().map(|i| i.qp_iterations).sum();
        println!(
            "{name}: {:.3} s, {} SQP iterations ({} QP iterations), cost {:.6e}, error {:.4} m: derivatives {:.3} s, assembly {:.3} s, QP {:.3} s, line search {:.3} s; QP {} variables, {} constraints, nnz P {}, A {}",
            plan.solve_s, plan.iterations, qp_its, plan.cost, plan.ee_error(&task).iter().copied().filter(|e| e.is_finite()).fold(0.0, f64::max), p.derivatives_s, p.assembly_s, p.qp_s, p.line_search_s, plan.qp_size[0], plan.qp_size[1], plan.qp_size[2], plan.qp_size[3]
        );
        let mut mpc = Mpc::new(&m, &task, &plan, MpcConfig::default()).expect("the MPC");
        let (mut q, mut v) = (plan.knots[0].q.clone(), plan.knots[0].v.clone());
        let mut times = Vec::new();
        let mut sum = ballbot_plan::sqp::Profile::default();
        for k in 0..60 {
            let step = mpc.step(k, &q, &v);
            if let Some(e) = &step.failed {
                println!("MPC step {k}: {e}");
            }
            times.push(step.solve_s);
            sum.derivatives_s += step.profile.derivatives_s;
            sum.assembly_s += step.profile.assembly_s;
            sum.qp_s += step.profile.qp_s;
            sum.line_search_s += step.profile.line_search_s;
            q.copy_from_slice(step.q(0).expect("a knot"));
            v.copy_from_slice(step.v(0).expect("a knot"));
        }
        let n = times.len() as f64;
        let first = times.first().copied().unwrap_or(f64::NAN);
        times.sort_by(f64::total_cmp);
        let pct = |p: f64| 1e3 * times[((p * (times.len() - 1) as f64).round() as usize).min(times.len() - 1)];
        println!(
            "  MPC N=10 along it, 60 steps: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms, first (with clarabel's setup) {:.2} ms; mean derivatives {:.2} ms, assembly {:.2} ms, QP {:.2} ms, line search {:.2} ms",
            pct(0.5),
            pct(0.99),
            pct(1.0),
            1e3 * first,
            1e3 * sum.derivatives_s / n,
            1e3 * sum.assembly_s / n,
            1e3 * sum.qp_s / n,
            1e3 * sum.line_search_s / n
        );
    }
}
