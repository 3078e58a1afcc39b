//! Closed-loop tests of the balancing controller on the simulator (`ballbot-sim`), with the
//! default sensor model (noise, bias, quantisation, one tick of latency) and actuators (limits,
//! current-loop lag, friction). The controller runs at 500 Hz on the 1 ms simulator (every
//! second step, its torques held) and reads only the sensors. Run with `--nocapture` for the
//! measured figures.

use ballbot_balance::{
    BalanceConfig, BalanceController, BalanceDesign, BalanceInput, BalanceReference, BallbotParams, ComLean,
    DesignSpec, FlatPlan, Hand, TwoDofArms,
};
use ballbot_estimation::{BallOdometry, OdometryConfig, OdometryInput};
use ballbot_model::{Data, Model};
use ballbot_sim::{Attachment, Payload, Sim, SimConfig, Variant};

fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

const NB: usize = 5;
const DEG: f64 = std::f64::consts::PI / 180.0;

/// Minimum-jerk profile from `a` to `b` over `[t0, t0 + T]`: position and velocity.
fn min_jerk(a: f64, b: f64, t0: f64, duration: f64, t: f64) -> (f64, f64) {
    let u = ((t - t0) / duration).clamp(0.0, 1.0);
    let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
    let ds = if (0.0..1.0).contains(&u) { 30.0 * u * u * (1.0 - u) * (1.0 - u) / duration } else { 0.0 };
    (a + (b - a) * s, (b - a) * ds)
}

/// Per-tick measurements of a run.
#[derive(Default, Clone, Copy, Debug)]
struct Sample {
    t: f64,
    ball: [f64; 2],
    reference: [f64; 2],
    lean: [f64; 2],
    lean_command: [f64; 2],
    torque: [f64; 2],
}

/// The test rig: simulator, odometry, COM lean and controller, and the arm-shoulder PD.
struct Rig {
    sim: Sim,
    ctrl: BalanceController,
    odo: BallOdometry,
    com: ComLean,
    /// The controller's model and the workspace of its terms (the sim's differs: payloads).
    model: Model,
    data: Data,
    design: BalanceDesign,
    /// Model and workspace for the arm PD's gravity compensation (the simulator's, payloads included).
    grav_data: Data,
    n_arm: usize,
    u: Vec<f64>,
    arm_rate: Vec<f64>,
    last_arm: Vec<f64>,
    com_compensation: bool,
    started: bool,
    log: Vec<Sample>,
}

/// Arm joint targets (position, velocity) at time t for the PD-driven joints.
type ArmPlan = dyn Fn(f64) -> Vec<(usize, f64, f64)>;

impl Rig {
    fn new(variant: Variant, seed: u64, q0: &[f64], design_q: &[f64]) -> Rig {
        let mut config = SimConfig::new(variant);
        config.seed = seed;
        let mut sim = ok(Sim::new(config));
        ok(sim.reset(Some(q0), None));
        let model: Model = ok(Model::from_urdf_str(variant.urdf()));
        let params = ok(BallbotParams::from_model(&model, design_q));
        let spec = DesignSpec::default();
        let design = ok(BalanceDesign::new(&params, &spec));
        let ctrl = ok(BalanceController::new(BalanceConfig::from_design(&design)));
        let odo = ok(BallOdometry::new(OdometryConfig {
            dt: spec.dt,
            ball_radius: params.x.r,
            velocity_filter_tau: spec.velocity_filter_tau,
            flat_offset: [params.x.flat_offset(), params.y.flat_offset()],
            accel_per_lean: [params.x.accel_per_lean(), params.y.accel_per_lean()],
        }));
        let grav_data = Data::new(sim.plant().model());
        let com = ok(ComLean::new(&model));
        let data = Data::new(&model);
        let n_arm = sim.nv() - NB;
        let nu = sim.nu();
        Rig {
            sim,
            ctrl,
            odo,
            com,
            model,
            data,
            design,
            grav_data,
            n_arm,
            u: vec![0.0; nu],
            arm_rate: vec![0.0; n_arm],
            last_arm: vec![0.0; n_arm],
            com_compensation: true,
            started: false,
            log: Vec::new(),
        }
    }

    fn lock_arms_except(&mut self, free: &[usize]) {
        for i in 0..self.n_arm {
            ok(self.sim.set_locked(NB + i, !free.contains(&i)));
        }
    }

    fn set_com_compensation(&mut self, on: bool) {
        self.com_compensation = on;
        self.ctrl.set_com_compensation(on);
    }

    /// One controller tick (500 Hz) then two simulator steps with the torques held.
    fn tick(&mut self, reference: &BalanceReference, arms: &ArmPlan) {
        let s = *self.sim.sensors();
        let dt = self.ctrl.config().dt;
        let arm_q = s.arm_position.get(..self.n_arm).unwrap_or(&[]).to_vec();
        let arm_inc = s.arm_position_incremental.get(..self.n_arm).unwrap_or(&[]).to_vec();
        // Joint rates from the incremental encoders, low-passed (10 ms).
        let a = dt / (0.01 + dt);
        for ((rate, now), last) in self.arm_rate.iter_mut().zip(&arm_inc).zip(&self.last_arm) {
            let raw = if self.started { (now - last) / dt } else { 0.0 };
            *rate += a * (raw - *rate);
        }
        self.last_arm.copy_from_slice(&arm_inc);
        self.started = true;
        let mut q = vec![0.0, 0.0, s.lean[0], s.lean[1], s.yaw];
        q.extend_from_slice(&arm_q);
        let mut v = vec![0.0, 0.0, s.rate[0], s.rate[1], s.rate[2]];
        v.extend_from_slice(&self.arm_rate);
        ok(self.model.compute_all_terms(&mut self.data, &q, &v));
        let cl = ok(self.com.update(&self.model, &mut self.data, s.rate[2], &self.arm_rate));
        let eq = if self.com_compensation { cl.lean } else { [0.0; 2] };
        let ball = self.odo.step(&OdometryInput {
            ball_angle: s.ball_angle,
            lean: s.lean,
            lean_rate: [s.rate[0], s.rate[1]],
            equilibrium_lean: eq,
        });
        let input = BalanceInput {
            position: ball.position,
            velocity: ball.velocity,
            lean: s.lean,
            lean_rate: [s.rate[0], s.rate[1]],
            yaw: s.yaw,
            yaw_rate: s.rate[2],
            com_lean: cl.lean,
            com_lean_rate: cl.lean_rate,
            reference: *reference,
        };
        let out = self.ctrl.step(&input);
        assert!(out.valid);
        self.u[0] = out.drive_torque[0];
        self.u[1] = out.drive_torque[1];
        self.u[2] = out.yaw_torque;
        // Arm PD + gravity compensation (sensed configuration) on the free joints.
        let mut q = vec![0.0; self.sim.nv()];
        q[2] = s.lean[0];
        q[3] = s.lean[1];
        q[4] = s.yaw;
        q[NB..].copy_from_slice(&arm_q);
        let g = ok(self.sim.plant().model().generalized_gravity(&mut self.grav_data, &q)).clone();
        for (j, qd, vd) in arms(self.sim.state().t) {
            let (kp, kd) = (400.0, 40.0);
            self.u[3 + j] = g[NB + j] + kp * (qd - arm_q[j]) + kd * (vd - self.arm_rate[j]);
        }
        let st = self.sim.state();
        self.log.push(Sample {
            t: st.t,
            ball: [st.q[0], st.q[1]],
            reference: reference.position,
            lean: [st.q[2], st.q[3]],
            lean_command: out.lean_command,
            torque: out.drive_torque,
        });
        for _ in 0..2 {
            ok(self.sim.step(&self.u));
        }
    }

    fn run_until(&mut self, t_end: f64, reference: &dyn Fn(f64) -> BalanceReference, arms: &ArmPlan) {
        while self.sim.state().t < t_end - 1e-9 {
            let r = reference(self.sim.state().t);
            self.tick(&r, arms);
        }
    }

    /// Largest ball position error (norm) over samples with `t` in `[t0, t1]`.
    fn max_error(&self, t0: f64, t1: f64) -> f64 {
        self.log
            .iter()
            .filter(|s| s.t >= t0 && s.t <= t1)
            .map(|s| (s.ball[0] - s.reference[0]).hypot(s.ball[1] - s.reference[1]))
            .fold(0.0, f64::max)
    }
    fn max_error_axis(&self, t0: f64, t1: f64, k: usize) -> f64 {
        self.log
            .iter()
            .filter(|s| s.t >= t0 && s.t <= t1)
            .map(|s| (s.ball[k] - s.reference[k]).abs())
            .fold(0.0, f64::max)
    }
    fn mean_lean(&self, t0: f64, t1: f64, k: usize) -> f64 {
        let v: Vec<f64> = self.log.iter().filter(|s| s.t >= t0 && s.t <= t1).map(|s| s.lean[k]).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    }
    fn max_abs_lean(&self, t0: f64, t1: f64) -> f64 {
        self.log
            .iter()
            .filter(|s| s.t >= t0 && s.t <= t1)
            .map(|s| s.lean[0].abs().max(s.lean[1].abs()))
            .fold(0.0, f64::max)
    }
    fn torque_rms(&self, t0: f64, t1: f64) -> f64 {
        let v: Vec<f64> = self
            .log
            .iter()
            .filter(|s| s.t >= t0 && s.t <= t1)
            .map(|s| s.torque[0] * s.torque[0] + s.torque[1] * s.torque[1])
            .collect();
        (v.iter().sum::<f64>() / v.len().max(1) as f64).sqrt()
    }
}

fn station(_: f64) -> BalanceReference {
    BalanceReference::default()
}

fn no_arms(_: f64) -> Vec<(usize, f64, f64)> {
    Vec::new()
}

#[test]
fn a_balances_at_station_for_20_s() {
    for seed in [0u64, 1, 2] {
        let n = 19;
        let q0 = vec![0.0; n];
        let mut rig = Rig::new(Variant::SevenDof, seed, &q0, &q0);
        rig.lock_arms_except(&[]);
        rig.run_until(20.0, &station, &no_arms);
        assert!(!rig.sim.state().fell);
        let settled = rig.max_error(5.0, 20.0);
        println!(
            "(a) seed {seed}: station 20 s, ball error max {:.4} m (t >= 5 s), {:.4} m overall; lean max {:.3} deg; drive torque rms {:.2} N m",
            settled,
            rig.max_error(0.0, 20.0),
            rig.max_abs_lean(5.0, 20.0) / DEG,
            rig.torque_rms(5.0, 20.0)
        );
        assert!(settled < 0.02, "seed {seed}: {settled}");
    }
}

#[test]
fn b_recovers_from_a_push() {
    let n = 19;
    let q0 = vec![0.0; n];
    let mut rig = Rig::new(Variant::SevenDof, 0, &q0, &q0);
    rig.lock_arms_except(&[]);
    rig.run_until(3.0, &station, &no_arms);
    // 60 N horizontal at 1.0 m above the ball centre for 0.3 s (18 N s), along x, then y.
    let (f, h, dur) = (60.0, 1.0, 0.3);
    ok(rig.sim.push("body", [f, 0.0, 0.0, 0.0, f * h, 0.0], dur));
    rig.run_until(13.0, &station, &no_arms);
    ok(rig.sim.push("body", [0.0, -f, 0.0, f * h, 0.0, 0.0], dur));
    rig.run_until(23.0, &station, &no_arms);
    assert!(!rig.sim.state().fell);
    let (ex, ey) = (rig.max_error_axis(3.0, 13.0, 0), rig.max_error_axis(13.0, 23.0, 1));
    let (fx, fy) = (rig.max_error(11.0, 13.0), rig.max_error(21.0, 23.0));
    println!(
        "(b) push 60 N x 0.3 s at 1 m: excursion x {ex:.3} m, y {ey:.3} m; error 8-10 s after each push {fx:.4} / {fy:.4} m; lean max {:.2} deg",
        rig.max_abs_lean(3.0, 23.0) / DEG
    );
    assert!(fx < 0.02 && fy < 0.02);
    assert!(ex < 0.5 && ey < 0.5);
}

/// Both 7-DOF arms raised forward to 90 deg shoulder flexion in 2 s (j1 PD with gravity
/// compensation, the other arm joints locked), then held; returns (max error, steady error).
fn arms_raised(com_compensation: bool, lean_rate_feedback: bool) -> (f64, f64, f64, bool) {
    let n = 19;
    let q0 = vec![0.0; n];
    let mut rig = Rig::new(Variant::SevenDof, 0, &q0, &q0);
    rig.lock_arms_except(&[0, 7]);
    rig.set_com_compensation(com_compensation);
    rig.ctrl.set_lean_rate_feedback(lean_rate_feedback);
    let raise = |t: f64| {
        let (q, v) = min_jerk(0.0, 90.0 * DEG, 1.0, 2.0, t);
        vec![(0usize, q, v), (7usize, q, v)]
    };
    rig.run_until(1.0, &station, &raise);
    let mut fell = false;
    while rig.sim.state().t < 20.0 - 1e-9 {
        if rig.sim.state().fell {
            fell = true;
            break;
        }
        let t = rig.sim.state().t;
        rig.tick(&station(t), &raise);
    }
    fell |= rig.sim.state().fell;
    (rig.max_error(0.0, 20.0), rig.max_error(12.0, 20.0), rig.mean_lean(15.0, 20.0, 0), fell)
}

#[test]
fn c_holds_station_with_both_arms_raised_and_com_lean_matters() {
    let (on_max, on_steady, on_lean, on_fell) = arms_raised(true, true);
    let (nr_max, nr_steady, _, nr_fell) = arms_raised(true, false);
    let (off_max, off_steady, off_lean, off_fell) = arms_raised(false, true);
    println!(
        "(c) arms 0 -> 90 deg flexion in 2 s: COM-lean on: ball error max {on_max:.3} m, steady {on_steady:.4} m, lean {:.2} deg; \
         without the lean-rate terms: max {nr_max:.3} m, steady {nr_steady:.4} m (fell {nr_fell}); \
         COM-lean off: max {off_max:.3} m, steady {off_steady:.4} m, lean {:.2} deg, fell {off_fell}; reduction {:.0}%",
        on_lean / DEG,
        off_lean / DEG,
        100.0 * (1.0 - on_max / off_max)
    );
    assert!(!on_fell);
    assert!(on_max < 0.15 && on_steady < 0.02, "{on_max} {on_steady}");
    assert!(off_fell || off_max > 3.0 * on_max, "ablation must degrade: {off_max} vs {on_max}");
}

#[test]
fn d_two_dof_with_15_kg_at_90_deg_leans_back_6_2_deg() {
    let n = 9;
    let mut q0 = vec![0.0; n];
    let alpha = 90.0 * DEG;
    q0[NB] = alpha;
    q0[NB + 2] = alpha;
    let mut rig = Rig::new(Variant::TwoDof, 0, &q0, &q0);
    rig.lock_arms_except(&[]);
    // Lift the 15 kg gradually (3 s ramp after 1 s), the estimate following (perfect estimator).
    let ramp = |t: f64| (15.0 * (t - 1.0) / 3.0).clamp(0.0, 15.0);
    while rig.sim.state().t < 20.0 - 1e-9 {
        let t = rig.sim.state().t;
        let m = ramp(t);
        if m > 0.0 {
            if rig.sim.payload(Attachment::BothHands).is_none() {
                ok(rig.sim.add_payload(Attachment::BothHands, Payload::point(m)));
            } else {
                ok(rig.sim.set_payload_mass(Attachment::BothHands, m));
            }
        }
        ok(rig.com.set_payload(Hand::Left, m / 2.0));
        ok(rig.com.set_payload(Hand::Right, m / 2.0));
        rig.tick(&station(t), &no_arms);
    }
    assert!(!rig.sim.state().fell);
    let lean = rig.mean_lean(15.0, 20.0, 0) / DEG;
    let eq311 = TwoDofArms::default().equilibrium_lean(15.0, alpha) / DEG;
    // The 3D COM lean of the URDF (0.5 kg tubes) with the same payload.
    ok(rig.model.compute_all_terms(&mut rig.data, &[0.0, 0.0, 0.0, 0.0, 0.0, alpha, 0.0, alpha, 0.0], &[0.0; 9]));
    let model_lean = ok(rig.com.update(&rig.model, &mut rig.data, 0.0, &[0.0; 4])).lean[0] / DEG;
    let cmd = rig.log.iter().filter(|s| s.t >= 15.0).map(|s| s.lean_command[0]).sum::<f64>()
        / rig.log.iter().filter(|s| s.t >= 15.0).count() as f64
        / DEG;
    println!(
        "(d) 2-DOF, 15 kg at alpha = 90 deg: steady lean {lean:.3} deg (commanded {cmd:.3}); eq. 3.11 corrected {eq311:.3} deg; 3D COM lean of the URDF {model_lean:.3} deg; thesis 6.2 deg back; ball error max {:.4} m, steady {:.4} m",
        rig.max_error(0.0, 20.0),
        rig.max_error(10.0, 20.0)
    );
    // The URDF's 0.5 kg tubes add 0.1 deg to the massless closed form (robots/README.md).
    assert!((lean - eq311).abs() < 0.2, "{lean} vs {eq311}");
    assert!((lean - model_lean).abs() < 0.05, "{lean} vs {model_lean}");
    assert!(rig.max_error(10.0, 20.0) < 0.02);
}

#[test]
fn e_tracks_a_one_metre_flat_plan() {
    let n = 19;
    let q0 = vec![0.0; n];
    let mut rig = Rig::new(Variant::SevenDof, 0, &q0, &q0);
    rig.lock_arms_except(&[]);
    let p = rig.design.params;
    let t0 = 2.0;
    let duration = 5.0;
    let plan = ok(FlatPlan::rest_to_rest([p.x, p.y], [0.0, 0.0], [1.0, 0.0], duration, t0));
    let reference = |t: f64| {
        let s = plan.sample(t);
        BalanceReference {
            position: s.position,
            velocity: s.velocity,
            lean: s.lean,
            lean_rate: s.lean_rate,
            drive_torque: s.drive_torque,
            yaw: 0.0,
            yaw_rate: 0.0,
        }
    };
    rig.run_until(t0 + duration + 5.0, &reference, &no_arms);
    assert!(!rig.sim.state().fell);
    let during = rig.max_error(t0, t0 + duration);
    let after = rig.max_error(t0 + duration + 2.0, t0 + duration + 5.0);
    let end = rig.log.last().map(|s| s.ball).unwrap_or_default();
    let peak_lean = rig.max_abs_lean(t0, t0 + duration) / DEG;
    println!(
        "(e) flat plan 1 m in {duration} s: tracking error max {during:.4} m during the move, {after:.4} m from 2 s after; final ball ({:.4}, {:.4}) m; peak lean {peak_lean:.2} deg (plan {:.2})",
        end[0],
        end[1],
        (0..=500).map(|i| plan.sample(t0 + i as f64 * duration / 500.0).lean[0].abs()).fold(0.0, f64::max) / DEG
    );
    assert!(during < 0.05, "{during}");
    assert!(after < 0.02, "{after}");
}
