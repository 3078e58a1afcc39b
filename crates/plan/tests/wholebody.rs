//! The whole-body NLP against finite differences, and small solves.

use ballbot_model::Model;
use ballbot_plan::nlp::WholeBody;
use ballbot_plan::sqp::{Evaluation, Problem};
use ballbot_plan::{EeTarget, Planner, Task};

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/cmu_ballbot_7dof.urdf")).unwrap()
}

fn reach_task(n: usize) -> Task {
    let mut t = Task::new(n, 0.1);
    t.weights.ee_position[1] = [100.0; 3];
    t.weights.ee_orientation[1] = [10.0; 3];
    t.targets.ee[1] = Some(EeTarget { position: [0.9, -0.3, 1.2], orientation_rpy: Some([0.0, -1.2, 0.0]) });
    t.payload_kg = [5.0, 5.0];
    t
}

#[test]
fn jacobians_match_finite_differences() {
    let m = ballbot_plan::model_with_payloads(&model(), [5.0, 5.0]).unwrap();
    let mut task = reach_task(4);
    task.v0 = Some((0..m.nv()).map(|j| 0.05 * (j as f64).sin()).collect());
    task.weights.posture = [0.5, 2.0];
    task.weights.heading = 3.0;
    let mut nlp = WholeBody::new(m.clone(), &task).unwrap();
    let s = nlp.structure().clone();
    let x: Vec<f64> = (0..s.n).map(|i| 0.05 * ((i as f64) * 0.7).sin()).collect();
    let mut e = Evaluation::new(&s);
    assert!(
        matches!(nlp.evaluate(&x[1..], &mut e), Err(ballbot_plan::PlanError::Dimension { what: "iterate", .. })),
        "a short iterate is a typed error"
    );
    nlp.evaluate(&x, &mut e).unwrap();
    let mut jr = vec![vec![0.0; s.n]; s.n_residual];
    for (k, &(r, c)) in s.residual_pattern.iter().enumerate() {
        jr[r][c] += e.residual_jacobian[k];
    }
    let mut jc = vec![vec![0.0; s.n]; s.n_equality];
    for (k, &(r, c)) in s.equality_pattern.iter().enumerate() {
        jc[r][c] += e.equality_jacobian[k];
    }
    let eps = 1e-6;
    let mut ep = Evaluation::new(&s);
    let mut em = Evaluation::new(&s);
    let mut worst: f64 = 0.0;
    for c in 0..s.n {
        let mut xp = x.clone();
        let mut xm = x.clone();
        xp[c] += eps;
        xm[c] -= eps;
        nlp.evaluate(&xp, &mut ep).unwrap();
        nlp.evaluate(&xm, &mut em).unwrap();
        for (r, row) in jr.iter().enumerate() {
            let fd = (ep.residual[r] - em.residual[r]) / (2.0 * eps);
            let err = (fd - row[c]).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
            assert!(err < 1e-5, "residual {r} column {c}: analytic {} fd {fd}", row[c]);
        }
        for (r, row) in jc.iter().enumerate() {
            let fd = (ep.equality[r] - em.equality[r]) / (2.0 * eps);
            let err = (fd - row[c]).abs() / (1.0 + fd.abs());
            assert!(err < 1e-5, "equality {r} column {c}: analytic {} fd {fd}", row[c]);
        }
    }
    assert!(worst < 1e-5);
}

#[test]
fn base_move_converges_and_balances() {
    let mut task = Task::new(30, 0.1);
    task.weights.base = [100.0; 2];
    task.targets.base = Some([0.5, 0.3]);
    let mut planner = Planner::new(&model(), &task).unwrap();
    let plan = planner
        .solve(None, &mut |it| {
            eprintln!(
                "it {:2} cost {:10.4e} viol {:9.2e} stat {:9.2e} step {:.3} |d| {:.2e} qp {}",
                it.iteration, it.cost, it.violation, it.stationarity, it.step, it.step_norm, it.qp_iterations
            )
        })
        .unwrap();
    eprintln!(
        "solve {:.3} s, {} iterations, profile {:?}, qp {:?}",
        plan.solve_s, plan.iterations, plan.profile, plan.qp_size
    );
    for k in &plan.knots {
        eprintln!("t {:.1} ball {:6.3} {:6.3} v {:6.3} lean {:6.3} {:6.3} yaw {:6.3} a_ball {:6.3} l {:7.2} k {:7.2} {:7.2} {:7.2}", k.t, k.q[0], k.q[1], k.v[0], k.q[2], k.q[3], k.q[4], k.a[0], k.h[0], k.h[3], k.h[4], k.h[5]);
    }
    let last = plan.knots.last().unwrap();
    assert!((last.q[0] - 0.5).abs() < 0.05 && (last.q[1] - 0.3).abs() < 0.05, "{:?}", &last.q[..2]);
    assert!(last.h.iter().all(|h| h.abs() < 1e-4), "{:?}", last.h);
}

#[test]
fn reach_beyond_the_arm_converges() {
    let task = reach_task(40);
    let mut planner = Planner::new(&model(), &task).unwrap();
    let plan = planner
        .solve(None, &mut |it| {
            eprintln!(
                "it {:2} cost {:10.4e} viol {:9.2e} stat {:9.2e} step {:.3} |d| {:.2e} qp {}",
                it.iteration, it.cost, it.violation, it.stationarity, it.step, it.step_norm, it.qp_iterations
            )
        })
        .unwrap();
    eprintln!(
        "solve {:.3} s, {} iterations, profile {:?}, qp {:?}",
        plan.solve_s, plan.iterations, plan.profile, plan.qp_size
    );
    for k in &plan.knots {
        eprintln!("t {:.1} ball {:6.3} {:6.3} lean {:6.3} {:6.3} ee_r {:6.3} {:6.3} {:6.3} l {:7.2} k {:7.2} {:7.2} {:7.2} left {:6.3} {:6.3}", k.t, k.q[0], k.q[1], k.q[2], k.q[3], k.ee[1][0], k.ee[1][1], k.ee[1][2], k.h[0], k.h[3], k.h[4], k.h[5], k.q[5], k.q[6]);
    }
    let err = plan.ee_error(&task)[1];
    assert!(err < 0.02, "final right-hand error {err}");
    assert!(plan.last.violation < 1e-6);
    // The target is beyond the arm: the ball moves towards it.
    let last = plan.knots.last().unwrap();
    assert!(last.q[0] > 0.05, "ball x {}", last.q[0]);
    assert!(last.h.iter().all(|h| h.abs() < 1e-6));
}

#[test]
fn bad_tasks_are_typed_errors_before_any_solve() {
    use ballbot_plan::PlanError;
    let m = model();
    let err = |t: &Task| Planner::new(&m, t).err().unwrap();
    assert_eq!(err(&reach_task(0)), PlanError::HorizonZero);
    // A horizon of 10^8 aborted on a 51 GB allocation; 1000 knots ran past 60 s.
    let max = ballbot_plan::MAX_PLAN_HORIZON;
    assert_eq!(err(&reach_task(100_000_000)), PlanError::PlanHorizonTooLong { n: 100_000_000, max });
    assert_eq!(err(&reach_task(max + 1)), PlanError::PlanHorizonTooLong { n: max + 1, max });
    // Three payloads for two hands: refused when read, not truncated.
    let three = Task::from_toml("horizon = 10\ndt = 0.1\npayload_kg = [5.0, 5.0, 5.0]\n").err().map(|e| e.to_string());
    assert!(three.as_deref().is_some_and(|e| e.contains("payload_kg has 3 entries")), "{three:?}");
    assert!(Task::from_toml("horizon = 10\ndt = 0.1\npayload_kg = [5.0, 2.0]\n").is_ok());
    let mut t = reach_task(10);
    t.targets.ee[1] = Some(EeTarget { position: [f64::NAN, 0.0, 1.0], orientation_rpy: Some([0.0; 3]) });
    assert!(matches!(err(&t), PlanError::NonFinite { field } if field.contains("position[0]")));
    let mut t = reach_task(10);
    t.targets.ee[1] = Some(EeTarget { position: [5.0, 0.0, 1.0], orientation_rpy: Some([0.0; 3]) });
    assert!(matches!(err(&t), PlanError::Unreachable { .. }));
    let mut t = reach_task(10);
    t.targets.ee[1] = Some(EeTarget { position: [0.5, 0.0, 3.5], orientation_rpy: Some([0.0; 3]) });
    assert!(matches!(err(&t), PlanError::Unreachable { .. }));
    let mut t = reach_task(10);
    t.weights.ee_position[1] = [0.0; 3];
    assert!(matches!(err(&t), PlanError::ContradictoryWeights { .. }));
    let mut t = reach_task(10);
    t.weights.base = [10.0; 2];
    assert!(matches!(err(&t), PlanError::ContradictoryWeights { .. }));
    let mut t = reach_task(10);
    t.weights.com[0] = -1.0;
    assert!(matches!(err(&t), PlanError::NegativeWeight { .. }));
    let mut t = reach_task(10);
    t.weights.posture[1] = -0.5;
    assert!(matches!(err(&t), PlanError::NegativeWeight { term, .. } if term == "weights.posture[right]"));
    let mut t = reach_task(10);
    t.weights.heading = -1.0;
    assert!(matches!(err(&t), PlanError::NegativeWeight { term, .. } if term == "weights.heading"));
    let mut t = reach_task(10);
    t.weights.heading = f64::NAN;
    assert!(matches!(err(&t), PlanError::NonFinite { field } if field == "weights.heading"));
    let mut t = reach_task(10);
    t.dt = 0.0;
    assert!(matches!(err(&t), PlanError::InvalidTimeStep { .. }));
    let mut t = reach_task(10);
    t.q0 = Some(vec![0.0; 3]);
    assert!(matches!(err(&t), PlanError::Dimension { .. }));
    let mut t = reach_task(10);
    let mut q0 = vec![0.0; m.nv()];
    q0[2] = 0.3;
    t.q0 = Some(q0);
    assert!(matches!(err(&t), PlanError::InitialOutsideLimits { .. }));
}

#[test]
fn task_reads_from_toml() {
    let t = Task::from_toml(
        r#"
        horizon = 40
        dt = 0.1
        payload_kg = [5.0, 5.0]
        [weights]
        ee_position = [[0.0, 0.0, 0.0], [100.0, 100.0, 100.0]]
        ee_orientation = [[0.0, 0.0, 0.0], [10.0, 10.0, 10.0]]
        [targets.ee_right]
        position = [0.9, -0.3, 1.2]
        orientation_rpy = [0.0, -1.2, 0.0]
        "#,
    )
    .unwrap();
    assert_eq!(t, reach_task(40));
    assert!(matches!(Task::from_toml("horizon = 4\ndt = 0.1\nbogus = 1"), Err(ballbot_plan::PlanError::Parse { .. })));
}

#[test]
fn mpc_follows_the_offline_plan_in_closed_loop_on_the_model() {
    use ballbot_plan::{Mpc, MpcConfig};
    let mut task = Task::new(30, 0.1);
    task.weights.base = [100.0; 2];
    task.targets.base = Some([0.5, 0.3]);
    let m = model();
    let mut planner = Planner::new(&m, &task).unwrap();
    let plan = planner.solve(None, &mut |_| {}).unwrap();
    let mut mpc = Mpc::new(&m, &task, &plan, MpcConfig::default()).unwrap();
    // The plant is the plan's own model: the next state is the MPC's first knot, with a
    // disturbance on the ball velocity at knot 5.
    let mut q = plan.knots[0].q.clone();
    let mut v = plan.knots[0].v.clone();
    let mut times = Vec::new();
    for k in 0..40 {
        if k == 5 {
            v[0] += 0.05;
        }
        let step = mpc.step(k, &q, &v);
        assert!(step.failed.is_none(), "step {k}: {:?}", step.failed);
        times.push(step.solve_s);
        if k == 20 {
            let p = step.profile;
            eprintln!("MPC step profile: total {:.2} ms: derivatives {:.2} ms, assembly {:.2} ms, QP {:.2} ms, line search {:.2} ms", 1e3 * step.solve_s, 1e3 * p.derivatives_s, 1e3 * p.assembly_s, 1e3 * p.qp_s, 1e3 * p.line_search_s);
        }
        q.copy_from_slice(step.q(0).unwrap());
        v.copy_from_slice(step.v(0).unwrap());
    }
    times.sort_by(f64::total_cmp);
    eprintln!(
        "MPC N=10 step: median {:.2} ms, max {:.2} ms",
        1e3 * times[times.len() / 2],
        1e3 * times[times.len() - 1]
    );
    assert!((q[0] - 0.5).abs() < 0.03 && (q[1] - 0.3).abs() < 0.03, "{:?}", &q[..2]);
    assert!(v.iter().all(|x| x.abs() < 0.05), "{v:?}");
    assert!(matches!(
        Mpc::new(&m, &task, &plan, MpcConfig { horizon: 11, ..MpcConfig::default() }),
        Err(ballbot_plan::PlanError::HorizonTooLong { .. })
    ));
}

#[test]
fn end_effector_position_hessian_matches_finite_differences() {
    use ballbot_plan::nlp::ee_position_hessian;
    use nalgebra::Vector3;
    let m = model();
    let mut data = ballbot_model::Data::new(&m);
    let frame = m.frame("ee_right").unwrap();
    let q: Vec<f64> = (0..m.nv()).map(|i| 0.3 * ((i as f64) * 1.3).sin()).collect();
    let target = Vector3::new(1.2, -0.4, 0.9);
    let w2 = [100.0, 50.0, 10.0];
    let cols: Vec<usize> = (0..m.nv()).collect();
    // Gradient of 1/2 sum_c w_c^2 e_c^2: J_lin^T (w^2 e).
    let gradient = |data: &mut ballbot_model::Data, q: &[f64]| -> Vec<f64> {
        let j = m.frame_jacobian(data, q, frame).unwrap().clone();
        let e = data.frame_placement(frame).unwrap().trans - target;
        (0..m.nv()).map(|c| (0..3).map(|r| j[(r, c)] * w2[r] * e[r]).sum()).collect()
    };
    let j = m.frame_jacobian(&mut data, &q, frame).unwrap().clone();
    let e = data.frame_placement(frame).unwrap().trans - target;
    let h = ee_position_hessian(&j, &cols, &w2, &e);
    let eps = 1e-6;
    for a in 0..m.nv() {
        let mut qp = q.clone();
        let mut qm = q.clone();
        qp[a] += eps;
        qm[a] -= eps;
        let (gp, gm) = (gradient(&mut data, &qp), gradient(&mut data, &qm));
        for b in 0..m.nv() {
            let fd = (gp[b] - gm[b]) / (2.0 * eps);
            assert!((fd - h[(b, a)]).abs() < 1e-5 * (1.0 + fd.abs()), "H[{b}][{a}]: analytic {} fd {fd}", h[(b, a)]);
        }
    }
}

/// Every experiment of 6.4 at the thesis's setting, and the ablations the scenarios offer,
/// converge (a line-search change once left wb-far-ee without its Q_S and heading weights
/// cycling for 150 iterations).
#[test]
fn the_experiments_and_their_ablations_converge() {
    use ballbot_plan::experiments::{Experiment, Setting};
    let m = model();
    let (single, far, base) = (Experiment::SingleEe.setting(), Experiment::FarEe.setting(), Experiment::Base.setting());
    let mut cases: Vec<(String, Experiment, Setting)> =
        Experiment::ALL.iter().map(|&e| (e.name().to_owned(), e, e.setting())).collect();
    cases.extend([
        (
            "wb-single-ee left_arm_weight=1000".to_owned(),
            Experiment::SingleEe,
            Setting { left_arm_weight: 1000.0, ..single },
        ),
        ("wb-single-ee base_weight=0".to_owned(), Experiment::SingleEe, Setting { base_weight: 0.0, ..single }),
        ("wb-base arm_posture_weight=0".to_owned(), Experiment::Base, Setting { arm_posture_weight: 0.0, ..base }),
        ("wb-far-ee heading_weight=0".to_owned(), Experiment::FarEe, Setting { heading_weight: 0.0, ..far }),
        ("wb-far-ee base_weight=0".to_owned(), Experiment::FarEe, Setting { base_weight: 0.0, ..far }),
        (
            "wb-far-ee base_weight=0 heading_weight=0".to_owned(),
            Experiment::FarEe,
            Setting { base_weight: 0.0, heading_weight: 0.0, ..far },
        ),
    ]);
    for (name, e, setting) in &cases {
        let plan = Planner::new(&m, &e.task(setting)).and_then(|mut p| p.solve(None, &mut |_| {}));
        match plan {
            Ok(p) => println!("{name}: {} SQP iterations, cost {:.4}", p.iterations, p.cost),
            Err(err) => panic!("{name}: {err}"),
        }
    }
}
