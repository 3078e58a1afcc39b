//! Where a solve's time goes: each whole-body task of 6.4 solved offline (N = 40, dt = 0.1 s)
//! with its iterations and profile, then the MPC (N = 10) stepped along the wb-base plan on
//! the plan's own model, with its p50 / p99 step time. `cargo run --release --example profile
//! -p ballbot-plan [task]`; stable under `valgrind --tool=callgrind`.

use ballbot_model::Model;
use ballbot_plan::{EeTarget, Mpc, MpcConfig, Planner, Task};

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/cmu_ballbot_7dof.urdf")).expect("the 7-DOF URDF")
}

/// The tasks of the wb-* scenarios (src/scenario/wholebody.rs).
fn tasks() -> Vec<(&'static str, Task)> {
    let forward = Some([0.0, -1.2, 0.0]);
    let mut single = Task::new(40, 0.1);
    single.weights.ee_position[1] = [100.0; 3];
    single.weights.ee_orientation[1] = [10.0; 3];
    single.targets.ee[1] = Some(EeTarget { position: [0.9, -0.3, 1.2], orientation_rpy: forward });
    single.payload_kg = [5.0, 5.0];
    let mut dual = Task::new(40, 0.1);
    for (i, y) in [(0, 0.25), (1, -0.25)] {
        dual.weights.ee_position[i] = [100.0, 100.0, 1000.0];
        dual.weights.ee_orientation[i] = [50.0; 3];
        dual.targets.ee[i] = Some(EeTarget { position: [0.7, y, 1.1], orientation_rpy: forward });
    }
    let mut base = Task::new(40, 0.1);
    base.weights.base = [100.0; 2];
    base.targets.base = Some([1.0, 1.0]);
    let mut near = Task::new(40, 0.1);
    near.weights.acceleration_left_arm = 100.0;
    near.weights.ee_position[1] = [150.0; 3];
    near.targets.ee[1] = Some(EeTarget { position: [0.45, -0.3, 0.95], orientation_rpy: None });
    let mut far = Task::new(40, 0.1);
    far.weights.acceleration_left_arm = 100.0;
    far.weights.ee_position[1] = [100.0; 3];
    far.targets.ee[1] = Some(EeTarget { position: [1.54, 0.97, 1.21], orientation_rpy: None });
    vec![("wb-single-ee", single), ("wb-dual-ee", dual), ("wb-base", base), ("wb-near-ee", near), ("wb-far-ee", far)]
}

fn main() {
    let only = std::env::args().nth(1);
    let m = model();
    for (name, task) in tasks() {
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
        if name != "wb-base" || only.as_deref().is_some_and(|o| o != "mpc") {
            continue;
        }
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
            "MPC N=10 (wb-base, 60 steps): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms, first (with clarabel's setup) {:.2} ms; mean derivatives {:.2} ms, assembly {:.2} ms, QP {:.2} ms, line search {:.2} ms",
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
