//! The whole-body planning experiments of 6.4 as scenarios: an offline plan (6.3.1) solved
//! before the run, then executed in the simulator through the balancing controller (ball
//! position and velocity references plus the planned lean of the COM-aligned virtual
//! ballbot as feed-forward; the cascade and its COM-lean keep balance) and the arm joint
//! impedance (6.23). By default the MPC of 6.3.2 runs in-tick every knot (0.1 s, for
//! determinism) and its solution becomes those references; it starts from the measured arm
//! state and from its own predicted base state (the cascade closes the base loop; from the
//! measured base state, `mpc_measured_base=true`, the loop does not keep balance). A failed
//! step keeps the last valid plan and is counted (`mpc_failures`).

use std::time::Instant;

use ballbot_model::ballbot::{ARM0, NB};
use ballbot_model::{Data, Model};
use ballbot_plan::experiments::{Experiment, Setting};
use ballbot_plan::{along, virtual_lean, Mpc, MpcConfig, Plan, Planner, Task};
use ballbot_sim::{Attachment, Payload, Sim, Variant};
use nalgebra::Vector3;

use crate::scenario::metrics::{Metric, Metrics};
use crate::scenario::params::{Params, Spec};
use crate::scenario::record::Recorder;
use crate::scenario::script::{ScenarioError, Script, Setup};
use crate::scenario::setup::{sim_config, stack_config};
use ballbot_control::stack::{BallbotStack, PayloadSensing};

/// Parameters of the whole-body scenarios, at the thesis's setting of the experiment.
pub(crate) fn specs(e: Experiment) -> Vec<Spec> {
    let s = e.setting();
    vec![
        Spec::count("horizon", s.horizon as u64, 2, 200, "offline plan knots N"),
        Spec::real("plan_dt", s.dt, 0.02, 0.5, "s", "time between knots"),
        Spec::real("payload_kg", s.payload_kg, 0.0, 10.0, "kg", "point payload in each hand"),
        Spec::real("left_arm_weight", s.left_arm_weight, 0.01, 1e6, "", "Q_qddot of the left arm (6.4.2.1: low, the free arm swings; high, it stays)"),
        Spec::real("momentum_rate_weight", s.momentum_rate_weight, 0.0, 1e6, "", "Q_hdot of the linear momentum rate, per unit mass"),
        Spec::real("angular_momentum_rate_weight", s.angular_momentum_rate_weight, 0.0, 1e6, "", "Q_hdot of the angular momentum rate, per unit mass"),
        Spec::real("com_weight", s.com_weight, 0.0, 1e6, "", "Q_com: ball under the COM"),
        Spec::real("base_weight", s.base_weight, 0.0, 1e6, "", "Q_S of the ball about its target (wb-base) or its start (the hand tasks)"),
        Spec::real("heading_weight", s.heading_weight, 0.0, 1e6, "", "Q_psi of the yaw about its initial heading (beyond 6.8; 0 is the thesis's cost)"),
        Spec::real("arm_posture_weight", s.arm_posture_weight, 0.0, 1e6, "", "Q_q of both arms about their initial joints (beyond 6.8; 0 is the thesis's cost)"),
        Spec::real("target_x", s.target[0], -5.0, 5.0, "m", "target x (hand or ball)"),
        Spec::real("target_y", s.target[1], -5.0, 5.0, "m", "target y (hand or ball)"),
        Spec::real("target_z", s.target[2], 0.0, 2.5, "m", "target height (hand)"),
        Spec::flag("mpc", true, "execute through the MPC of 6.3.2 (false: the offline plan through the balancing cascade)"),
        Spec::flag("mpc_measured_base", false, "start each MPC step from the measured ball, lean and yaw (default: the MPC's prediction, the cascade closing the base loop)"),
        Spec::count("mpc_horizon", 10, 1, 10, "MPC knots (<= 10, 6.3.2)"),
        Spec::real("mpc_tracking", 100.0, 0.0, 1e6, "", "weight of the MPC's tracking of the offline plan"),
        Spec::real("start_s", 0.5, 0.0, 10.0, "s", "time the plan starts"),
        Spec::real("duration_s", 8.0, 1.0, 60.0, "s", "simulated time"),
    ]
}

/// The task of experiment `e` with the scenario's parameters as its setting.
fn task(e: Experiment, p: &Params) -> Task {
    e.task(&Setting {
        horizon: p.count("horizon") as usize,
        dt: p.real("plan_dt"),
        payload_kg: p.real("payload_kg"),
        left_arm_weight: p.real("left_arm_weight"),
        momentum_rate_weight: p.real("momentum_rate_weight"),
        angular_momentum_rate_weight: p.real("angular_momentum_rate_weight"),
        com_weight: p.real("com_weight"),
        base_weight: p.real("base_weight"),
        heading_weight: p.real("heading_weight"),
        arm_posture_weight: p.real("arm_posture_weight"),
        target: [p.real("target_x"), p.real("target_y"), p.real("target_z")],
    })
}

/// Build the scenario: solve the offline plan, set up the simulator and the stack.
pub(crate) fn build(e: Experiment, p: &Params) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::SevenDof;
    let mut sim = Sim::new(sim_config(p, variant))?;
    let task = task(e, p);
    // The planner and the MPC add the task's payloads to the robot's own model; the
    // simulator's plant carries them from here on.
    let robot = sim.plant().model().clone();
    for (hand, kg) in [Attachment::LeftHand, Attachment::RightHand].into_iter().zip(task.payload_kg) {
        if kg > 0.0 {
            sim.add_payload(hand, Payload::point(kg))?;
        }
    }
    // The plan knows the payload (weighing it from the joint torques while the arms swing
    // reads their dynamic torques as mass and makes the COM-lean oscillate). The arms run
    // 6.23: joint PD plus the gravity of the arm and of the loads the task gives them, with
    // no integral (on the 5 kg hands an integral's lag makes the arm and the COM-lean
    // oscillate together at 1 Hz).
    let mut config = stack_config(p, variant, PayloadSensing::None);
    config.arm_integral_time = 0.0;
    let mut stack = BallbotStack::new(config)?;
    stack.set_hand_loads(task.payload_kg)?;
    let mut planner = Planner::new(&robot, &task)?;
    let plan = planner.solve(None, &mut |_| {})?;
    let mpc = if p.flag("mpc") {
        let config = MpcConfig {
            horizon: p.count("mpc_horizon") as usize,
            tracking_weight: p.real("mpc_tracking"),
            iterations: 1,
        };
        Some(Mpc::new(&robot, &task, &plan, config)?)
    } else {
        None
    };
    // The plan's model: the robot with the task's payloads.
    let model = planner.nlp.model.clone();
    let masses = [model.total_mass(), sim.plant().model().total_mass()];
    let start = p.real("start_s");
    let duration = p.real("duration_s").max(start + plan.dt * plan.knots.len() as f64);
    let steady_from = start + plan.dt * (plan.knots.len() - 1) as f64;
    let nv = model.nv();
    let mut data = Data::new(&model);
    let offline_lean = plan.knots.iter().map(|k| virtual_lean(&model, &mut data, &k.q)).collect();
    let script = WholeBodyScript {
        task,
        model,
        masses,
        plan,
        mpc,
        start,
        mpc_knot: None,
        mpc_q: Vec::new(),
        mpc_v: Vec::new(),
        mpc_times: Vec::new(),
        mpc_failures: 0,
        measured_base: p.flag("mpc_measured_base"),
        offline_lean,
        mpc_lean: Vec::new(),
        data,
        last_q: vec![0.0; nv],
        last_v: vec![0.0; nv],
        left_arm_max: 0.0,
        arm_max: 0.0,
        base_gap_max: [0.0; 2],
    };
    Ok((Setup { sim, stack, duration, steady_from }, Box::new(script)))
}

struct WholeBodyScript {
    task: Task,
    model: Model,
    /// Total mass of the plan's model and of the simulated robot with what it holds (kg).
    masses: [f64; 2],
    plan: Plan,
    mpc: Option<Mpc>,
    start: f64,
    /// Offline knot of the last MPC step, and its solution (knot 0 the measured state).
    mpc_knot: Option<usize>,
    mpc_q: Vec<Vec<f64>>,
    mpc_v: Vec<Vec<f64>>,
    mpc_times: Vec<f64>,
    mpc_failures: u32,
    /// Start each MPC step from the measured base state instead of its prediction.
    measured_base: bool,
    /// COM angle about the ball centre (the virtual ballbot's lean, 3.2.4) at each offline
    /// knot and at each knot of the last MPC solution.
    offline_lean: Vec<[f64; 2]>,
    mpc_lean: Vec<[f64; 2]>,
    data: Data,
    last_q: Vec<f64>,
    last_v: Vec<f64>,
    left_arm_max: f64,
    arm_max: f64,
    /// Largest gap at an MPC step between the measured base and the start state the step
    /// used: ball (m) and lean (rad).
    base_gap_max: [f64; 2],
}

impl WholeBodyScript {
    /// Offline plan at time `tp` after its start: configuration linear between knots, the
    /// backward-Euler velocity of the interval.
    fn offline(&self, tp: f64) -> (Vec<f64>, Vec<f64>) {
        let knots = &self.plan.knots;
        let last = knots.len() - 1;
        let s = (tp / self.plan.dt).max(0.0);
        let k = (s.floor() as usize).min(last);
        if k >= last {
            return (knots[last].q.clone(), vec![0.0; knots[last].q.len()]);
        }
        let f = s - k as f64;
        let q = knots[k].q.iter().zip(&knots[k + 1].q).map(|(a, b)| a + f * (b - a)).collect();
        (q, knots[k + 1].v.clone())
    }

    /// MPC solution at time `tp`: from the measured state at its step along its knots.
    fn mpc_reference(&self, tp: f64, knot: usize) -> (Vec<f64>, Vec<f64>) {
        let s = (tp / self.plan.dt - knot as f64).max(0.0);
        let i = (s.floor() as usize).min(self.mpc_q.len().saturating_sub(1));
        let f = (s - i as f64).min(1.0);
        let a = &self.mpc_q[i];
        let b = self.mpc_q.get(i + 1).unwrap_or(a);
        let q = a.iter().zip(b).map(|(a, b)| a + f * (b - a)).collect();
        let v = self.mpc_v.get(i + 1).or(self.mpc_v.last()).cloned().unwrap_or_default();
        (q, v)
    }
}

impl Script for WholeBodyScript {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        let s = sim.state();
        self.last_q.copy_from_slice(s.q.as_slice());
        self.last_v.copy_from_slice(s.v.as_slice());
        let n_arm = s.q.len() - NB;
        let left = (0..n_arm / 2).map(|i| s.q[ARM0 + i].abs()).fold(0.0, f64::max);
        let arms = (0..n_arm).map(|i| s.q[ARM0 + i].abs()).fold(0.0, f64::max);
        self.left_arm_max = self.left_arm_max.max(left);
        self.arm_max = self.arm_max.max(arms);
        let tp = t - self.start;
        if tp < 0.0 {
            return Ok(());
        }
        let knot = (tp / self.plan.dt + 1e-9).floor() as usize;
        let (q, v) = match self.mpc.as_mut() {
            Some(mpc) if knot + 1 < self.plan.knots.len() => {
                if self.mpc_knot != Some(knot) {
                    let t0 = Instant::now();
                    // The base state (ball, lean, yaw) and every velocity are the MPC's own
                    // prediction: the balancing cascade closes the base loop on its references
                    // at 500 Hz. The arm positions are measured (a measured arm velocity, held
                    // by the acceleration cost, would persist and run the arm away).
                    let (mut q0, mut v0) = (self.last_q.clone(), self.last_v.clone());
                    if !self.measured_base {
                        let (q, v) = match (self.mpc_q.get(1), self.mpc_v.get(1)) {
                            (Some(q), Some(v)) => (q.clone(), v.clone()),
                            _ => (self.plan.knots[knot].q.clone(), self.plan.knots[knot].v.clone()),
                        };
                        q0[..NB].copy_from_slice(&q[..NB]);
                        v0.copy_from_slice(&v);
                    }
                    let gap = [
                        (self.last_q[0] - q0[0]).hypot(self.last_q[1] - q0[1]),
                        (self.last_q[2] - q0[2]).hypot(self.last_q[3] - q0[3]),
                    ];
                    self.base_gap_max = [self.base_gap_max[0].max(gap[0]), self.base_gap_max[1].max(gap[1])];
                    let step = mpc.step(knot, &q0, &v0);
                    self.mpc_times.push(t0.elapsed().as_secs_f64());
                    if step.failed.is_some() {
                        self.mpc_failures += 1;
                    }
                    self.mpc_q = std::iter::once(q0).chain(step.knots().map(|(q, _)| q.to_vec())).collect();
                    self.mpc_v = std::iter::once(v0).chain(step.knots().map(|(_, v)| v.to_vec())).collect();
                    let (model, data) = (&self.model, &mut self.data);
                    self.mpc_lean = self.mpc_q.iter().map(|q| virtual_lean(model, data, q)).collect();
                    self.mpc_knot = Some(knot);
                }
                let (lean, rate) = along(&self.mpc_lean, tp / self.plan.dt - knot as f64, self.plan.dt);
                stack.set_lean_feedforward(lean, rate);
                self.mpc_reference(tp, knot)
            }
            _ => {
                let (lean, rate) = along(&self.offline_lean, tp / self.plan.dt, self.plan.dt);
                stack.set_lean_feedforward(lean, rate);
                self.offline(tp)
            }
        };
        let r = stack.references_mut();
        r.ball = [q[0], q[1]];
        r.ball_vel = [v[0], v[1]];
        r.yaw = q[4];
        r.yaw_rate = v[4];
        let n = n_arm.min(r.arm_q.len());
        r.arm_q[..n].copy_from_slice(&q[ARM0..ARM0 + n]);
        r.arm_qd[..n].copy_from_slice(&v[ARM0..ARM0 + n]);
        Ok(())
    }

    fn finish(&self, _rec: &Recorder, m: &mut Metrics) {
        let plan = &self.plan;
        m.insert("plan_solve_s".into(), Metric::Number(plan.solve_s));
        m.insert("plan_iterations".into(), Metric::Number(plan.iterations as f64));
        m.insert("plan_mass_kg".into(), Metric::Number(self.masses[0]));
        m.insert("robot_mass_kg".into(), Metric::Number(self.masses[1]));
        m.insert("plan_stationarity".into(), Metric::Number(plan.last.stationarity));
        m.insert("plan_violation".into(), Metric::Number(plan.last.violation));
        let mut times: Vec<f64> = self.mpc_times.clone();
        times.sort_by(f64::total_cmp);
        let pct =
            |p: f64| times.get(((times.len() as f64 - 1.0) * p).round() as usize).map(|t| 1e3 * t).unwrap_or(f64::NAN);
        m.insert("mpc_solve_p50_ms".into(), Metric::Number(pct(0.5)));
        m.insert("mpc_solve_p99_ms".into(), Metric::Number(pct(0.99)));
        m.insert("mpc_steps".into(), Metric::Number(times.len() as f64));
        m.insert("mpc_failures".into(), Metric::Number(self.mpc_failures as f64));
        m.insert("mpc_ball_gap_max_m".into(), Metric::Number(self.base_gap_max[0]));
        m.insert("mpc_lean_gap_max_deg".into(), Metric::Number(self.base_gap_max[1].to_degrees()));
        // Final target error of the simulated robot, and of the plan.
        let mut data = Data::new(&self.model);
        let hand_error = |q: &[f64], data: &mut Data, i: usize| -> Option<f64> {
            let target = self.task.targets.ee[i]?;
            let frame = self.model.frame_id(["ee_left", "ee_right"][i])?;
            self.model.forward_kinematics(data, q).ok()?;
            Some((data.frame_placement(frame)?.trans - Vector3::from(target.position)).norm())
        };
        // The hands' targets where there are any (the ball's target then is its start).
        let error = |q: &[f64], data: &mut Data| -> f64 {
            match self.task.targets.base {
                Some(b) if self.task.targets.ee.iter().all(Option::is_none) => (q[0] - b[0]).hypot(q[1] - b[1]),
                _ => (0..2).filter_map(|i| hand_error(q, data, i)).fold(0.0, f64::max),
            }
        };
        let final_plan = plan.knots.last().map(|k| k.q.clone()).unwrap_or_default();
        m.insert("target_error_final_m".into(), Metric::Number(error(&self.last_q, &mut data)));
        m.insert("plan_target_error_m".into(), Metric::Number(error(&final_plan, &mut data)));
        let h = self.model.centroidal_momentum(&mut data, &self.last_q, &self.last_v).unwrap_or_default();
        let mass = self.model.total_mass();
        m.insert("final_linear_momentum_per_kg".into(), Metric::Number(Vector3::new(h[0], h[1], h[2]).norm() / mass));
        m.insert("final_angular_momentum".into(), Metric::Number(Vector3::new(h[3], h[4], h[5]).norm()));
        m.insert("left_arm_max_rad".into(), Metric::Number(self.left_arm_max));
        m.insert("arm_max_rad".into(), Metric::Number(self.arm_max));
        let n_arm = final_plan.len().saturating_sub(NB);
        let plan_left =
            plan.knots.iter().flat_map(|k| &k.q[ARM0..ARM0 + n_arm / 2]).fold(0.0f64, |a, x| a.max(x.abs()));
        let plan_lean = plan.knots.iter().map(|k| k.q[2].hypot(k.q[3])).fold(0.0f64, f64::max);
        let plan_arms = plan.knots.iter().flat_map(|k| &k.q[ARM0..]).fold(0.0f64, |a, x| a.max(x.abs()));
        m.insert("plan_left_arm_max_rad".into(), Metric::Number(plan_left));
        m.insert("plan_arm_max_rad".into(), Metric::Number(plan_arms));
        m.insert("plan_lean_max_deg".into(), Metric::Number(plan_lean.to_degrees()));
        let plan_yaw = plan.knots.iter().map(|k| k.q[4].abs()).fold(0.0f64, f64::max);
        m.insert("plan_yaw_max_deg".into(), Metric::Number(plan_yaw.to_degrees()));
        m.insert("ball_final_x_m".into(), Metric::Number(self.last_q[0]));
        m.insert("ball_final_y_m".into(), Metric::Number(self.last_q[1]));
        // Over the plan's knots, in one kinematics pass: how far the right hand crosses the
        // robot's mid-plane (its offset to the left of the ball in the body's heading,
        // 6.4.3.2; negative: it stays on its side), and the hands' least distance from the
        // body's axis (its cylinder: 0.184 m).
        let frames = [self.model.frame_id("body"), self.model.frame_id("ee_left"), self.model.frame_id("ee_right")];
        let (mut crossing, mut clearance) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in &plan.knots {
            if self.model.forward_kinematics(&mut data, &k.q).is_err() {
                continue;
            }
            let [Some(body), Some(left), Some(right)] =
                frames.map(|f| f.and_then(|f| data.frame_placement(f).copied()))
            else {
                continue;
            };
            let axis = body.rot.column(2).into_owned();
            for hand in [&left, &right] {
                let x = hand.trans - body.trans;
                clearance = clearance.min((x - axis * x.dot(&axis)).norm());
            }
            let d = right.trans - Vector3::new(k.q[0], k.q[1], 0.0);
            let (sin, cos) = k.q[4].sin_cos();
            crossing = crossing.max(cos * d.y - sin * d.x);
        }
        m.insert("plan_right_hand_crossing_m".into(), Metric::Number(crossing));
        m.insert("plan_hand_body_distance_min_m".into(), Metric::Number(clearance));
        m.insert("yaw_final_deg".into(), Metric::Number(self.last_q[4].to_degrees()));
        m.insert("yaw_rate_final_deg_s".into(), Metric::Number(self.last_v[4].to_degrees()));
    }
}
