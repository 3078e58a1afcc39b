//! Issue 15: the arm loops run at the arm period `arm_divider * period` the executive gives
//! them, so arm dividers 1, 2 and 4 (500, 250, 125 Hz) give the same joint-loop and task-space
//! dynamics in physical units, up to the sampling difference. The 7-DOF robot stands on its
//! legs (the base is held: the arm alone moves), sensor noise off, joint friction and the
//! current-loop lag on; an unknown 1 kg at the right hand is the load the joint loop's integral
//! takes up.

use ballbot::executive::{Executive, Schedule};
use ballbot_arms::{first_coordinate, Arm, Pose, TaskSpaceConfig};
use ballbot_control::stack::{ArmPlan, BallbotStack, StackConfig};
use ballbot_control::taskspace::{effort, reach, ArmMode, TaskSpaceArms, TaskSpaceArmsConfig};
use ballbot_io::MAX_ARM;
use ballbot_model::Data;
use ballbot_sim::{Attachment, Payload, Sim, SimConfig, SimTransport, Variant};
use nalgebra::Vector3;

const PERIOD: f64 = 0.002;
const DOF: usize = 7;
const RIGHT: usize = 1;
const SHOULDER: usize = 0;
const ELBOW: usize = 3;
/// The right arm's starting pose: shoulder flexed, elbow bent (hand in front of the body).
const SHOULDER_Q: f64 = 0.5;
const ELBOW_Q: f64 = 1.0;
/// The hand load the stack does not know (kg): the joint integral takes up its weight.
const UNKNOWN_LOAD: f64 = 1.0;

/// The executive over the simulator with arm divider `k` and, with `task`, the right arm's
/// task-space controller at the arm period.
fn executive(k: u64, task: bool) -> (Executive<SimTransport, BallbotStack>, Schedule) {
    let schedule = Schedule { period: PERIOD, arm_divider: k };
    let mut config = SimConfig::new(Variant::SevenDof);
    config.sensors.noise = false;
    let mut sim = Sim::new(config).unwrap_or_else(|e| panic!("{e}"));
    let mut q = vec![0.0; sim.nv()];
    let mut arms = [0.0; MAX_ARM];
    for side in 0..2 {
        arms[side * DOF + SHOULDER] = SHOULDER_Q;
        arms[side * DOF + ELBOW] = ELBOW_Q;
    }
    let first = first_coordinate(Arm::Left);
    q[first..first + 2 * DOF].copy_from_slice(&arms[..2 * DOF]);
    sim.reset(Some(&q), None).unwrap_or_else(|e| panic!("{e}"));
    sim.deploy_legs();
    if UNKNOWN_LOAD > 0.0 {
        sim.add_payload(Attachment::RightHand, Payload::point(UNKNOWN_LOAD)).unwrap_or_else(|e| panic!("{e}"));
    }
    let mut stack = BallbotStack::new(StackConfig::new(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"));
    stack.initialise_arms(&arms);
    stack.references_mut().arm_q = arms;
    if task {
        let model = stack.model();
        let mut c = TaskSpaceArmsConfig::new(schedule.arm_period());
        let reach = reach(model, Arm::Right).unwrap_or_else(|e| panic!("{e}"));
        let mut controller = TaskSpaceConfig::table_5_2(Arm::Right, effort(model, Arm::Right), reach);
        controller.dt = schedule.arm_period();
        c.controllers[RIGHT] = Some(controller);
        let arms = TaskSpaceArms::new(model, c).unwrap_or_else(|e| panic!("{e}"));
        stack.set_task_space(arms);
    }
    let transport = SimTransport::new(sim, PERIOD).unwrap_or_else(|e| panic!("{e}"));
    (Executive::new(transport, stack, schedule).unwrap_or_else(|e| panic!("{e}")), schedule)
}

/// Right elbow coordinate in the simulator.
fn elbow() -> usize {
    first_coordinate(Arm::Right) + ELBOW
}

/// Joint loop: the right elbow holds 1.0 rad against the unknown load (the integral takes it
/// up), moves to 1.5 rad by a minimum-jerk move of 0.5 s at 1.5 s, then steps to 1.45 rad at
/// 3.0 s. Returns the true elbow angle after every base tick (t = (i + 1) T).
const MOVE_AT: f64 = 1.5;
const MOVE_TO: f64 = 1.5;
const MOVE_FOR: f64 = 0.5;
const STEP_AT: f64 = 3.0;
const STEP_TO: f64 = 1.45;
const JOINT_END: f64 = 4.5;

fn joint_run(k: u64) -> Vec<f64> {
    let (mut exec, _) = executive(k, false);
    let mut plan = ArmPlan::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
    plan.hold_both_arms_joint(SHOULDER, SHOULDER_Q);
    plan.hold_both_arms_joint(ELBOW, ELBOW_Q);
    plan.arm_joint(MOVE_AT, RIGHT, ELBOW, MOVE_TO, MOVE_FOR).unwrap_or_else(|e| panic!("{e}"));
    let ticks = (JOINT_END / PERIOD).round() as usize;
    let mut out = Vec::with_capacity(ticks);
    for _ in 0..ticks {
        let t = exec.time();
        let (mut q, qd) = plan.sample(t);
        if t >= STEP_AT - 1e-9 {
            q[RIGHT * DOF + ELBOW] = STEP_TO;
        }
        let refs = exec.stack_mut().references_mut();
        refs.arm_q = q;
        refs.arm_qd = qd;
        exec.step().unwrap_or_else(|e| panic!("k = {k}, t = {t}: {e}"));
        out.push(exec.transport().sim().state().q[elbow()]);
    }
    out
}

/// Index of the sample at time `t` (the sample after tick `i` is at `(i + 1) T`).
fn at(t: f64) -> usize {
    (t / PERIOD).round() as usize - 1
}

/// Overshoot (fraction of the step) and 2 % settling time (s) of the step at `STEP_AT`.
fn step_response(q: &[f64]) -> (f64, f64) {
    let from = q[at(STEP_AT)];
    let size = STEP_TO - from;
    let after = &q[at(STEP_AT)..];
    let overshoot = after.iter().map(|x| (x - STEP_TO) / size).fold(f64::NEG_INFINITY, f64::max).max(0.0);
    let last_out = after.iter().rposition(|x| ((x - STEP_TO) / size).abs() > 0.02).unwrap_or(0);
    (overshoot, (last_out + 1) as f64 * PERIOD)
}

fn max_gap(a: &[f64], b: &[f64], from: usize, to: usize) -> f64 {
    a[from..to].iter().zip(&b[from..to]).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// Time (s) at which the sag under the unknown load first falls back below a fifth of its
/// peak: the integral (`T_i` = 0.4 s) takes the load up at a rate set in physical time.
fn recovery(q: &[f64]) -> f64 {
    let hold = &q[..at(MOVE_AT)];
    let sag = hold.iter().map(|x| ELBOW_Q - x).fold(f64::NEG_INFINITY, f64::max);
    let peak = hold.iter().position(|x| ELBOW_Q - x >= sag).unwrap_or(0);
    let back = hold[peak..].iter().position(|x| ELBOW_Q - x < 0.2 * sag).map_or(hold.len(), |i| i + peak);
    (back + 1) as f64 * PERIOD
}

#[test]
fn joint_loop_dynamics_do_not_depend_on_the_arm_divider() {
    let runs: Vec<(u64, Vec<f64>)> = [1, 2, 4].into_iter().map(|k| (k, joint_run(k))).collect();
    let base = &runs[0].1;
    let n = base.len();
    let mut gaps = Vec::new();
    for (k, q) in &runs {
        let mv = max_gap(q, base, at(MOVE_AT), at(STEP_AT));
        let step = max_gap(q, base, at(STEP_AT), n);
        let (os, ts) = step_response(q);
        println!(
            "k = {k}: elbow gap to k = 1: move {mv:.5} rad, step {step:.5} rad; load taken up (sag < 20 %) at \
             {:.3} s; step overshoot {:.1} %, 2 % settling {ts:.3} s; final {:.5} rad",
            recovery(q),
            100.0 * os,
            q[n - 1]
        );
        gaps.push((mv.max(step), recovery(q)));
    }
    // The zero-order hold of the arm torque over `k` base ticks delays it by `(k - 1) T / 2`
    // against k = 1: at the move's peak rate (1.875 * 0.5 rad / 0.5 s = 1.9 rad/s) 1.9 mrad
    // for k = 2. The elbow's lightly damped ~2.5 Hz mode with the hand load (it hunts on the
    // joint friction: the step never settles into 2 %, at any k) rings on that perturbation;
    // the measured k = 2 gap is 6 mrad, and the tolerance is 12 mrad (6 ZOH delays).
    let peak_rate = 1.875 * (MOVE_TO - ELBOW_Q) / MOVE_FOR;
    let tolerance = 6.0 * 0.5 * PERIOD * peak_rate;
    assert!(gaps[1].0 < tolerance, "k = 2 departs {} rad from k = 1 (tolerance {tolerance})", gaps[1].0);
    // The integral acts in physical time: the load is taken up at the same time within 5 %
    // (measured: the same 2 ms tick). A loop integrating over a fixed 4 ms would take it up
    // twice as fast at k = 1.
    let (r1, r2) = (gaps[0].1, gaps[1].1);
    assert!((r2 - r1).abs() < 0.05 * r1, "load taken up at {r1} s (k = 1) and {r2} s (k = 2)");
    // Documented limit: at k = 4 (125 Hz) the gains designed for 250 Hz chatter at ~25 Hz
    // (a 20 ms alternation of +-0.03 rad on top of the move); measured gap 0.05-0.09 rad. It
    // stays bounded (no divergence) and takes the load up within 10 % of k = 1's time.
    let (g4, r4) = gaps[2];
    assert!(g4 > tolerance, "k = 4 now tracks k = 1 within {g4} rad: update the documented limit");
    assert!(g4 < 0.15, "k = 4 departs {g4} rad from k = 1: beyond the documented chatter");
    assert!((r4 - r1).abs() < 0.1 * r1, "load taken up at {r1} s (k = 1) and {r4} s (k = 4)");
}

/// Task space: the right arm switches to task mode at 0.5 s holding its hand, and the hand's
/// target moves 5 cm forward and 3 cm up by a minimum-jerk move of 0.5 s at 1.0 s. Returns the
/// true hand position after every base tick.
const TASK_AT: f64 = 0.5;
const HAND_AT: f64 = 1.0;
const HAND_FOR: f64 = 0.5;
const HAND_END: f64 = 2.5;
const HAND_MOVE: [f64; 3] = [0.05, 0.0, 0.03];

/// The true hand positions of a run and its goal.
type HandRun = (Vec<Vector3<f64>>, Vector3<f64>);

fn task_run(k: u64) -> HandRun {
    let (mut exec, _) = executive(k, true);
    let model = exec.transport().sim().plant().model().clone();
    let mut data = Data::new(&model);
    let frame = model.frame("ee_right").unwrap_or_else(|e| panic!("{e}"));
    let ticks = (HAND_END / PERIOD).round() as usize;
    let mut out = Vec::with_capacity(ticks);
    let mut goal = Vector3::repeat(f64::NAN);
    for _ in 0..ticks {
        let t = exec.time();
        let ts = exec.stack_mut().task_space_mut().unwrap_or_else(|| panic!("no task-space arms"));
        if (t - TASK_AT).abs() < 0.5 * PERIOD {
            ts.set_mode(Arm::Right, ArmMode::Task, t).unwrap_or_else(|e| panic!("{e}"));
        }
        if (t - HAND_AT).abs() < 0.5 * PERIOD {
            let hand = ts.hand_pose(Arm::Right);
            goal = hand.position + Vector3::from(HAND_MOVE);
            let target = Pose::new(goal, hand.orientation);
            ts.set_target(Arm::Right, t, target, Some(HAND_FOR)).unwrap_or_else(|e| panic!("{e}"));
        }
        exec.step().unwrap_or_else(|e| panic!("k = {k}, t = {t}: {e}"));
        let q = exec.transport().sim().state().q.clone();
        model.forward_kinematics(&mut data, q.as_slice()).unwrap_or_else(|e| panic!("{e}"));
        out.push(data.frame_placement(frame).map_or(Vector3::repeat(f64::NAN), |p| p.trans));
    }
    if let Some(e) = exec.stack().task_space().and_then(|ts| ts.period_error()) {
        panic!("k = {k}: {e}");
    }
    (out, goal)
}

#[test]
fn task_space_dynamics_do_not_depend_on_the_arm_divider() {
    let runs: Vec<(u64, HandRun)> = [1, 2, 4].into_iter().map(|k| (k, task_run(k))).collect();
    let (base, _) = &runs[0].1;
    let n = base.len();
    for (k, (p, goal)) in &runs {
        let gap = |from: usize, to: usize| (from..to).map(|i| (p[i] - base[i]).norm()).fold(0.0, f64::max);
        let travel = (p[n - 1] - p[at(HAND_AT)]).norm();
        println!(
            "k = {k}: hand gap to k = 1: hold {:.5} m, move {:.5} m, after {:.5} m; travel {travel:.4} m, final error {:.5} m",
            gap(0, at(HAND_AT)),
            gap(at(HAND_AT), at(HAND_AT + HAND_FOR)),
            gap(at(HAND_AT + HAND_FOR), n),
            (p[n - 1] - goal).norm()
        );
    }
    let gap = |p: &[Vector3<f64>]| (0..n).map(|i| (p[i] - base[i]).norm()).fold(0.0, f64::max);
    let final_error = |r: &HandRun| (r.0[n - 1] - r.1).norm();
    let e1 = final_error(&runs[0].1);
    // The zero-order hold delays the hand by `(k - 1) T / 2` = 1 ms at k = 2, 0.2 mm at the
    // move's peak speed (1.875 * 5.8 cm / 0.5 s); the gap is dominated instead by the switch to
    // task mode, whose transient (the hand held against the unknown load) rings differently
    // per sampling: measured 11 mm before the move, 7.5 mm during and after it. Tolerance:
    // twice the measured k = 2 gap, 4 cm at k = 4 (measured 3.1 cm, all of it before the move
    // starts; 1.6 cm during and after it).
    let (g2, g4) = (gap(&runs[1].1 .0), gap(&runs[2].1 .0));
    assert!(g2 < 0.022, "k = 2 hand departs {g2} m from k = 1");
    assert!(g4 < 0.04, "k = 4 hand departs {g4} m from k = 1");
    // Where the hand comes to rest against the unknown load (stiffness and the torque loop's
    // integral, in physical units) agrees within 1 mm: measured 0.01 mm (k = 2), 0.2 mm (k = 4).
    for (k, r) in &runs[1..] {
        let e = final_error(r);
        assert!((e - e1).abs() < 1e-3, "k = {k}: hand at rest {e} m from the goal, k = 1 {e1} m");
    }
}
