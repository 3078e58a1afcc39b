//! The arm controllers against the simulator (ballbot-sim), base on its legs, sensor noise,
//! bias, quantisation and latency on, joint friction and the current-loop lag on: the
//! controllers run every 4th 1 ms simulator step (250 Hz, 4.4.1), on the simulated sensors
//! only (absolute encoders for position, incremental-encoder differences for velocity, the
//! joint torque sensors for the torque loop and the mass estimate).

use ballbot_arms::{
    Arm, InertiaSchedule, JointImpedance, JointImpedanceConfig, JointImpedanceInput, JointImpedanceOutput, JointSample,
    JointTrajectory, SafetyConfig, Waypoint,
};
use ballbot_estimation::{
    ArmReading, ModelMassConfig, ModelMassEstimator, ModelMassInput, SeaMassConfig, SeaMassEstimator, SeaMassInput,
    VelocityEstimator, VelocityEstimatorConfig, VelocityFilterKind,
};
use ballbot_model::{Data, Model};
use ballbot_sim::{Attachment, Payload, Sensors, Sim, SimConfig, Variant};
use nalgebra::{SVector, Vector3};

const DEG: f64 = std::f64::consts::PI / 180.0;
const ARM_PERIOD: usize = 4;
const DT_ARM: f64 = 0.004;

fn arm_vector<const N: usize>(x: &[f64], arm: usize) -> SVector<f64, N> {
    SVector::from_fn(|i, _| x[arm * N + i])
}

/// Gains from the model, not guessed. The stability of a PD loop sampled at 250 Hz with a
/// sensor delay bounds `K_d / m` (the damping's crossover), so the gains are sized on the
/// smallest effective inertia of each joint over `configs` (arm coordinates, `payload` kg at
/// each hand): `m = 1 / (M_arm^-1)_ii`, the joint's inertia with the other joints free, the
/// smaller of the two inertias it can see. Then `K_p = m w^2`, `K_d = 2 zeta m w` (a
/// critically damped joint of bandwidth `w` at that pose; heavier poses are slower, and the
/// inertial feed-forward covers them when enabled).
fn model_gains<const N: usize>(
    variant: Variant,
    configs: &[[SVector<f64, N>; 2]],
    payload: f64,
    w: SVector<f64, N>,
    zeta: f64,
) -> (SVector<f64, N>, SVector<f64, N>) {
    let mut model = Model::from_urdf_str(variant.urdf()).unwrap();
    for name in ["ee_left", "ee_right"] {
        let f = model.frames()[model.frame_id(name).unwrap()].clone();
        let base = *model.body_inertia(f.body).unwrap();
        let p = f.placement.act_inertia(&ballbot_model::Inertia::new(
            payload,
            Vector3::zeros(),
            nalgebra::Matrix3::zeros(),
        ));
        model.set_body_inertia(f.body, base.add(&p)).unwrap();
    }
    let mut data = Data::new(&model);
    let mut m = SVector::<f64, N>::repeat(f64::INFINITY);
    for c in configs {
        let mut q = vec![0.0; model.nq()];
        for k in 0..2 {
            q[5 + k * N..5 + (k + 1) * N].copy_from_slice(c[k].as_slice());
        }
        let mm = model.crba(&mut data, &q).unwrap().clone();
        for k in 0..2 {
            let block = mm.view((5 + k * N, 5 + k * N), (N, N)).clone_owned();
            let inv = block.try_inverse().unwrap();
            for i in 0..N {
                m[i] = m[i].min(1.0 / inv[(i, i)]);
            }
        }
    }
    let kp = m.component_mul(&w).component_mul(&w);
    let kd = m.component_mul(&w) * (2.0 * zeta);
    (kp, kd)
}

/// Both arms' controllers and velocity estimators on one simulator.
struct Rig<const N: usize> {
    sim: Sim,
    ctrl: [JointImpedance<N>; 2],
    vel: [VelocityEstimator<N>; 2],
    u: Vec<f64>,
    last: [JointImpedanceOutput<N>; 2],
}

impl<const N: usize> Rig<N> {
    fn new(variant: Variant, configs: [JointImpedanceConfig<N>; 2]) -> Rig<N> {
        let mut sim = Sim::new(SimConfig::new(variant)).unwrap();
        sim.deploy_legs();
        let model = sim.plant().model().clone();
        // The controller's model is the URDF as shipped (the simulator's plant adds the ball's
        // rolling armature, which does not enter the arms' gravity).
        let urdf = Model::from_urdf_str(variant.urdf()).unwrap();
        assert_eq!(urdf.nv(), model.nv());
        let ctrl = configs.map(|c| JointImpedance::new(urdf.clone(), c).unwrap());
        let vel_cfg =
            VelocityEstimatorConfig { dt: DT_ARM, filter: VelocityFilterKind::FirstOrder { cutoff_hz: 100.0 } };
        let vel = [VelocityEstimator::new(vel_cfg).unwrap(), VelocityEstimator::new(vel_cfg).unwrap()];
        let nu = sim.nu();
        let q0 = SVector::zeros();
        let mut c0 = ctrl.clone();
        let last = [c0[0].step(&JointImpedanceInput::holding(q0)), c0[1].step(&JointImpedanceInput::holding(q0))];
        Rig { sim, ctrl, vel, u: vec![0.0; nu], last }
    }

    fn sensors(&self) -> Sensors {
        *self.sim.sensors()
    }

    /// One arm tick on the current sensor readings: the commands in `u`.
    fn control(&mut self, refs: &[JointSample<N>; 2]) {
        let s = self.sensors();
        #[allow(clippy::needless_range_loop)]
        for k in 0..2 {
            let q = arm_vector::<N>(&s.arm_position, k);
            let qd = self.vel[k].step(&arm_vector::<N>(&s.arm_position_incremental, k));
            let input = JointImpedanceInput {
                q,
                qd,
                tau_measured: arm_vector::<N>(&s.arm_torque, k),
                lean: s.lean,
                yaw: s.yaw,
                reference: refs[k],
                tau_ff: SVector::zeros(),
                model_torque: None,
                period: DT_ARM,
            };
            let out = self.ctrl[k].step(&input);
            assert!(out.valid);
            for j in 0..N {
                self.u[3 + k * N + j] = out.tau_motor[j];
            }
            self.last[k] = out;
        }
    }

    fn advance(&mut self, steps: usize) {
        for _ in 0..steps {
            self.sim.step(&self.u).unwrap();
        }
    }

    /// One arm tick, then `ARM_PERIOD` simulator steps.
    fn tick(&mut self, refs: &[JointSample<N>; 2]) {
        self.control(refs);
        self.advance(ARM_PERIOD);
    }

    /// True arm joint positions.
    fn q_true(&self, arm: usize) -> SVector<f64, N> {
        SVector::from_fn(|i, _| self.sim.state().q[5 + arm * N + i])
    }
}

#[test]
fn gravity_compensated_pd_tracks_min_jerk_moves_of_both_7dof_arms() {
    type V7 = SVector<f64, 7>;
    // Both arms at once, every joint moving: out in 2.5 s, hold 1.5 s, back in 2.5 s, hold 1 s.
    let goal = [
        V7::from_column_slice(&[60.0, 30.0, 20.0, 70.0, 30.0, 20.0, 20.0]) * DEG,
        V7::from_column_slice(&[-40.0, 45.0, -30.0, 90.0, -30.0, -20.0, 10.0]) * DEG,
    ];
    let zero = V7::zeros();
    let mid = [(goal[0] * 0.5), (goal[1] * 0.5)];
    let bandwidth = |hz: f64| V7::repeat(hz * 2.0 * std::f64::consts::PI);
    // Constant gains (eq. 4.1): 8 Hz, critically damped, on each joint's lightest pose.
    let (kp, kd) = model_gains::<7>(Variant::SevenDof, &[[zero, zero], goal, mid], 0.0, bandwidth(8.0), 1.0);
    println!(
        "7-DOF constant gains from the model: kp {:.1?} N m/rad, kd {:.2?} N m s/rad",
        kp.as_slice(),
        kd.as_slice()
    );
    let run = |kt: f64, inertial: bool, scheduled: bool| {
        let cfg = |arm| {
            let mut c = JointImpedanceConfig::new(arm, kp, kd);
            c.kt = V7::repeat(kt);
            c.inertial_feedforward = inertial;
            if scheduled {
                c.schedule = Some(InertiaSchedule { bandwidth: bandwidth(10.0), damping: 1.0 });
            }
            c
        };
        let mut rig = Rig::<7>::new(Variant::SevenDof, [cfg(Arm::Left), cfg(Arm::Right)]);
        let plans = goal.map(|g| {
            JointTrajectory::<7, 4>::plan(
                0.0,
                &JointSample::at_rest(zero),
                &[Waypoint::new(g, 2.5, 1.5), Waypoint::new(zero, 2.5, 1.0)],
            )
            .unwrap()
        });
        let (mut moving, mut holding, mut fin) = (V7::zeros(), V7::zeros(), 0.0f64);
        let mut max_torque = V7::zeros();
        let steps = (plans[0].end_time() / DT_ARM).round() as usize;
        for n in 0..steps {
            let t = n as f64 * DT_ARM;
            let refs = [plans[0].sample(t), plans[1].sample(t)];
            rig.tick(&refs);
            let t1 = t + DT_ARM;
            for (k, plan) in plans.iter().enumerate() {
                let e = (rig.q_true(k) - plan.sample(t1).q).abs();
                // Settled holds: 0.5 s after each move ends.
                if (t1 > 3.0 && t1 <= 4.0) || t1 > 7.0 {
                    holding = holding.sup(&e);
                } else {
                    moving = moving.sup(&e);
                }
                if n + 1 == steps {
                    fin = fin.max(e.amax());
                }
                max_torque = max_torque.sup(&rig.last[k].tau_motor.abs());
            }
        }
        (moving / DEG, holding / DEG, fin / DEG, max_torque)
    };
    let mut results = Vec::new();
    for (name, kt, inertial, scheduled) in [
        ("eq. 4.1: PD + g(q), no torque loop", 0.0, false, false),
        ("PD + g(q), torque loop K_t = 0.5", 0.5, false, false),
        ("PD + RNEA feed-forward, K_t = 0.5", 0.5, true, false),
        ("inertia-scheduled 10 Hz + RNEA, K_t = 0.5", 0.5, true, true),
    ] {
        let (m, h, f, tq) = run(kt, inertial, scheduled);
        println!(
            "7-DOF {name}: max error moving {:.3} deg (per joint {:.2?}), settled holds {:.3} deg (per joint {:.2?}), final {f:.3} deg; peak |tau| {:.1?} N m",
            m.amax(),
            m.as_slice(),
            h.amax(),
            h.as_slice(),
            tq.as_slice()
        );
        results.push((m.amax(), h.amax()));
    }
    // Friction (Coulomb 1 / 0.8 / 0.2 N m) against the soft gains of the light axial joints
    // J3 and J5 dominates the constant-gain errors; the encoder bias (up to 0.125 deg) is the
    // floor of every figure (errors are against the true joint angles).
    assert!(results[0].0 < 12.0 && results[0].1 < 2.0, "{results:?}");
    assert!(results[1].0 < 10.0 && results[1].1 < 2.5, "{results:?}");
    assert!(results[2].0 < 5.0 && results[2].1 < 2.5, "{results:?}");
    assert!(results[3].0 < 2.5 && results[3].1 < 0.5, "{results:?}");
}

#[test]
fn safety_check_keeps_a_joint_commanded_beyond_its_limit_near_the_soft_limit() {
    type V7 = SVector<f64, 7>;
    let zero = V7::zeros();
    let w = V7::from_column_slice(&[6.0, 6.0, 6.0, 6.0, 8.0, 8.0, 8.0]) * (2.0 * std::f64::consts::PI);
    let (kp, kd) = model_gains::<7>(Variant::SevenDof, &[[zero, zero]], 0.0, w, 1.0);
    let margin = 5.0 * DEG;
    let run = |clamp: bool| {
        let cfg = |arm| {
            let mut c = JointImpedanceConfig::new(arm, kp, kd);
            c.kt = V7::repeat(0.5);
            // Stiffness ten times the joint's, damping likewise.
            c.safety = Some(SafetyConfig {
                margin: V7::repeat(margin),
                stiffness: kp * 10.0,
                damping: kd * 3.0,
                braking_time: V7::zeros(),
                clamp_reference: clamp,
            });
            c
        };
        let mut rig = Rig::<7>::new(Variant::SevenDof, [cfg(Arm::Left), cfg(Arm::Right)]);
        let (lower, upper) = rig.ctrl[0].limits();
        let (lo4, hi6) = (lower[3], upper[5]);
        // Left elbow (j4, -30 deg) commanded to -60 deg; right wrist flexion (j6, +90 deg) to 130.
        let mut goal_l = zero;
        goal_l[3] = -60.0 * DEG;
        let mut goal_r = zero;
        goal_r[5] = 130.0 * DEG;
        let plans = [goal_l, goal_r].map(|g| {
            JointTrajectory::<7, 2>::plan(0.0, &JointSample::at_rest(zero), &[Waypoint::new(g, 1.5, 2.0)]).unwrap()
        });
        let (mut pen_l, mut pen_r) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        for n in 0..(3.5 / DT_ARM) as usize {
            let t = n as f64 * DT_ARM;
            rig.tick(&[plans[0].sample(t), plans[1].sample(t)]);
            // Penetration beyond the soft limit (negative: inside).
            pen_l = pen_l.max((lo4 + margin) - rig.q_true(0)[3]);
            pen_r = pen_r.max(rig.q_true(1)[5] - (hi6 - margin));
        }
        (pen_l / DEG, pen_r / DEG)
    };
    let (l0, r0) = run(false);
    println!("safety check, reference NOT clamped (target 30 / 40 deg past the hard limit): max beyond the soft limit: elbow {l0:.2} deg, wrist {r0:.2} deg (margin to the hard limit 5 deg)");
    let (l1, r1) = run(true);
    println!("safety check, reference clamped: max beyond the soft limit: elbow {l1:.2} deg, wrist {r1:.2} deg");
    assert!(l0 < 3.0 && r0 < 3.0, "the stiffening PD alone holds within 3 deg of the soft limit: {l0} {r0}");
    assert!(l1 < 1.0 && r1 < 1.0, "{l1} {r1}");
}

#[test]
fn two_dof_arms_lift_10kg_to_80_deg_and_the_mass_estimate_reads_10kg() {
    type V2 = SVector<f64, 2>;
    let up = V2::new(80.0 * DEG, 0.0);
    let zero: V2 = V2::zeros();
    // The payload changes the arm's inertia thirty-fold (0.05 kg m^2 for the tube, 1.6 kg m^2
    // with 5 kg at the hand). Gains sized for the loaded arm go unstable when the payload is
    // removed, so they are sized on the bare arm (8 Hz); the payload is carried by the gravity
    // compensation with the estimated mass (`set_payload` below).
    let w = V2::repeat(8.0 * 2.0 * std::f64::consts::PI);
    let (kp, kd) = model_gains::<2>(Variant::TwoDof, &[[zero, zero], [up, up]], 0.0, w, 1.0);
    println!(
        "2-DOF gains from the model (bare arm, 8 Hz): kp {:.1?} N m/rad, kd {:.2?} N m s/rad",
        kp.as_slice(),
        kd.as_slice()
    );
    let cfg = |arm| {
        let mut c = JointImpedanceConfig::new(arm, kp, kd);
        c.kt = V2::repeat(0.5);
        c
    };
    let mut rig = Rig::<2>::new(Variant::TwoDof, [cfg(Arm::Left), cfg(Arm::Right)]);
    rig.sim.add_payload(Attachment::BothHands, Payload::point(10.0)).unwrap();
    // Mass estimators at 500 Hz. In the loop (feeding the gravity compensation): the
    // model-based estimator with the arms' measured motion. A static torque-based estimate fed
    // back into the gravity compensation closes an integral loop (the torque sensor reads what
    // was commanded: the estimate integrates the PD torque with time constant tau_f), unstable
    // unless tau_f > J / K_d (here 1.6 / 5.3 = 0.3 s); with the measured acceleration the
    // estimate no longer depends on the command. For comparison, not in the loop: the static
    // model-based form and the closed forms of eq. 3.13 with and without the tube.
    let model = Model::from_urdf_str(Variant::TwoDof.urdf()).unwrap();
    let mut est = ModelMassEstimator::<2>::new(
        model.clone(),
        ModelMassConfig { dt: 0.002, dynamic: true, ..ModelMassConfig::default() },
    )
    .unwrap();
    let mut est_static =
        ModelMassEstimator::<2>::new(model, ModelMassConfig { dt: 0.002, ..ModelMassConfig::default() }).unwrap();
    let mut thesis = SeaMassEstimator::new(SeaMassConfig::thesis()).unwrap();
    let mut tubes = SeaMassEstimator::new(SeaMassConfig::with_urdf_tubes()).unwrap();
    // Arm velocity and acceleration for the estimator: incremental-encoder differences
    // low-passed at 40 Hz, differentiated again and low-passed at 15 Hz (500 Hz).
    let mut mvel = VelocityEstimator::<4>::new(VelocityEstimatorConfig {
        dt: 0.002,
        filter: VelocityFilterKind::FirstOrder { cutoff_hz: 40.0 },
    })
    .unwrap();
    let mut macc = VelocityEstimator::<4>::new(VelocityEstimatorConfig {
        dt: 0.002,
        filter: VelocityFilterKind::FirstOrder { cutoff_hz: 15.0 },
    })
    .unwrap();
    let plan =
        JointTrajectory::<2, 2>::plan(0.0, &JointSample::at_rest(zero), &[Waypoint::new(up, 2.5, 10.0)]).unwrap();
    let removal = 6.0;
    let (mut e_lift, mut e_hold) = (0.0f64, 0.0f64);
    let (mut m_min, mut m_max) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut th_sum, mut tu_sum, mut n_sum) = (0.0, 0.0, 0);
    let (mut est_lift_worst, mut static_lift_worst) = (0.0f64, 0.0f64);
    let mut removal_settle = None;
    let mut after_removal_err: f64 = 0.0;
    let mut late_err: f64 = 0.0;
    for n in 0..(8.0 / DT_ARM) as usize {
        let t = n as f64 * DT_ARM;
        if (t - removal).abs() < 1e-9 {
            rig.sim.remove_payload(Attachment::BothHands).unwrap();
        }
        let r = plan.sample(t);
        // The estimators run twice an arm tick (every 2 ms, the 500 Hz of 3.3.1) on the latest
        // readings; the arm tick uses the newest estimate.
        let mut estimate = None;
        for half in 0..2 {
            let s = rig.sensors();
            let mut input = ModelMassInput::new(
                s.lean,
                s.yaw,
                [arm_vector(&s.arm_position, 0), arm_vector(&s.arm_position, 1)],
                [arm_vector(&s.arm_torque, 0), arm_vector(&s.arm_torque, 1)],
            );
            // The arms' measured velocity and acceleration: incremental-encoder differences,
            // low-passed, differentiated again and low-passed (500 Hz).
            let qd4 = mvel.step(&SVector::<f64, 4>::from_fn(|i, _| s.arm_position_incremental[i]));
            let qdd4 = macc.step(&qd4);
            input.qd = [V2::new(qd4[0], qd4[1]), V2::new(qd4[2], qd4[3])];
            input.qdd = [V2::new(qdd4[0], qdd4[1]), V2::new(qdd4[2], qdd4[3])];
            let e = est.step(&input);
            let es = est_static.step(&input);
            let reading = |k: usize| ArmReading {
                alpha: s.arm_position[2 * k],
                beta: s.arm_position[2 * k + 1],
                torque: s.arm_torque[2 * k],
            };
            let sea = SeaMassInput { lean: s.lean, yaw: s.yaw, arms: [reading(0), reading(1)] };
            let (a, b) = (thesis.step(&sea), tubes.step(&sea));
            if half == 0 {
                for k in 0..2 {
                    rig.ctrl[k].set_payload(e.per_arm[k].max(0.0), Vector3::zeros()).unwrap();
                }
                rig.control(&[r, r]);
            }
            rig.advance(ARM_PERIOD / 2);
            estimate = Some((e, a, b, es));
        }
        let (e, a, b, es) = estimate.unwrap();
        let t1 = t + DT_ARM;
        let err = (rig.q_true(0) - plan.sample(t1).q).amax().max((rig.q_true(1) - plan.sample(t1).q).amax());
        if t1 <= 2.5 {
            e_lift = e_lift.max(err);
            if t1 > 0.8 {
                est_lift_worst = est_lift_worst.max((e.mass - 10.0).abs());
                static_lift_worst = static_lift_worst.max((es.mass - 10.0).abs());
            }
        } else if t1 >= 3.5 && t1 < removal {
            e_hold = e_hold.max(err);
            m_min = m_min.min(e.mass);
            m_max = m_max.max(e.mass);
            th_sum += a.mass;
            tu_sum += b.mass;
            n_sum += 1;
        } else if t1 > removal {
            after_removal_err = after_removal_err.max(err);
            if t1 > removal + 1.0 {
                late_err = late_err.max(err);
            }
            if removal_settle.is_none() && e.mass.abs() < 0.5 {
                removal_settle = Some(t1 - removal);
            }
        }
        // Keep the arm rig honest: the payload's supporting torque stays inside 42 N m.
        assert!(rig.last[0].tau_motor.amax() <= 42.0 + 1e-9);
    }
    println!("2-DOF lift 10 kg 0 -> 80 deg in 2.5 s on legs (model-based estimate in the gravity compensation): max tracking error lifting {:.3} deg, holding {:.3} deg", e_lift / DEG, e_hold / DEG);
    println!("  model-based mass estimate (with the measured motion, in the loop) while holding (3.5-6 s): {m_min:.3} .. {m_max:.3} kg; during the lift after 0.8 s (alpha > 15 deg): worst error {est_lift_worst:.3} kg (static form: {static_lift_worst:.3} kg)");
    println!(
        "  closed form eq. 3.13 (massless arm, thesis): mean {:.3} kg; with the 0.5 kg tubes: mean {:.3} kg",
        th_sum / n_sum as f64,
        tu_sum / n_sum as f64
    );
    println!("  payload removed at 6 s: estimate below 0.5 kg after {:.0} ms; largest arm excursion afterwards {:.2} deg, from 1 s after {:.3} deg", removal_settle.unwrap_or(f64::NAN) * 1e3, after_removal_err / DEG, late_err / DEG);
    assert!((m_min - 10.0).abs() < 0.5 && (m_max - 10.0).abs() < 0.5, "{m_min} {m_max}");
    assert!(((tu_sum / n_sum as f64) - 10.0).abs() < 0.5);
    assert!(e_hold / DEG < 0.5, "{}", e_hold / DEG);
    assert!(removal_settle.is_some_and(|t| t < 0.1));
    assert!(est_lift_worst < 1.0, "{est_lift_worst}");
    assert!(e_lift / DEG < 4.0 && late_err / DEG < 0.5, "{} {}", e_lift / DEG, late_err / DEG);
}
