//! Validation of the simulator against independent physics (issue: simulator, item 7).

use ballbot_model::{Data, Model};
use ballbot_sim::plant::{ARM0, BALL_X, BALL_Y, LEAN_X, LEAN_Y};
use ballbot_sim::{
    Action, ActuatorConfig, Attachment, Event, Integrator, Payload, Plant, Sim, SimConfig, SimError, Variant,
};
use nalgebra::{DMatrix, Vector3};

fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

fn exact(variant: Variant) -> Sim {
    ok(Sim::new(SimConfig::exact(variant)))
}

/// Deterministic pseudo-random numbers in [-1, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// Worst relative energy drift over `steps` from a leaning start with both arms swinging.
fn energy_drift(variant: Variant, lean: f64, gravity: bool, steps: usize) -> (f64, f64) {
    let mut sim = exact(variant);
    if !gravity {
        sim.set_gravity(Vector3::zeros());
    }
    let n = sim.nv();
    let mut q = vec![0.0; n];
    let mut v = vec![0.0; n];
    q[LEAN_X] = lean;
    q[LEAN_Y] = -0.05;
    v[LEAN_X] = 0.3;
    v[BALL_X] = 0.2;
    for i in ARM0..n {
        q[i] = 0.3 * ((i as f64) * 0.7).sin();
        v[i] = ((i as f64) * 1.3).cos();
    }
    ok(sim.reset(Some(&q), Some(&v)));
    let e0 = ok(sim.energy());
    let u = vec![0.0; sim.nu()];
    let mut worst: f64 = 0.0;
    for k in 0..steps {
        ok(sim.step(&u));
        if k % 50 == 49 {
            worst = worst.max((ok(sim.energy()) - e0).abs());
        }
    }
    (worst / e0.abs(), sim.state().v.amax())
}

#[test]
fn energy_is_conserved_without_friction_and_inputs() {
    for variant in [Variant::SevenDof, Variant::TwoDof] {
        // Upright, leaning 0.08 rad: the free fall up to the fall angle (about 1 s).
        let (fall, _) = energy_drift(variant, 0.08, true, 1000);
        // 10 s with gravity, the body hanging below the ball (a stable pendulum): ball,
        // lean, yaw and both arms all in motion.
        let (hanging, vmax) = energy_drift(variant, 3.0, true, 10_000);
        // 10 s without gravity: the coupled motion alone.
        let (free, _) = energy_drift(variant, 0.08, false, 10_000);
        println!(
            "{}: energy drift, relative: fall from 0.08 rad over 1 s {fall:.2e}; hanging over 10 s {hanging:.2e} (joint speeds up to {vmax:.0} rad/s); no gravity over 10 s {free:.2e}",
            variant.name()
        );
        assert!(fall < 1e-4 && hanging < 1e-4 && free < 1e-4, "{}", variant.name());
    }
}

#[test]
fn semi_implicit_euler_drifts_more_than_rk4() {
    let mut cfg = SimConfig::exact(Variant::SevenDof);
    cfg.integrator = Integrator::SemiImplicitEuler;
    let mut sim = ok(Sim::new(cfg));
    let mut q = vec![0.0; sim.nv()];
    q[LEAN_X] = 0.05;
    ok(sim.reset(Some(&q), None));
    let e0 = ok(sim.energy());
    let u = vec![0.0; sim.nu()];
    for _ in 0..2000 {
        ok(sim.step(&u));
    }
    let drift = (ok(sim.energy()) - e0).abs() / e0;
    println!("semi-implicit Euler drift over 2 s: {drift:.3e}");
    assert!(drift > 1e-7);
}

/// Parameters of the planar model: the ball, and the rigid upper body (everything above the
/// lean joints) as one body, from the URDF data at the zero pose by the parallel-axis theorem.
struct PlanarParams {
    m_ball: f64,
    i_ball: f64,
    r: f64,
    m_body: f64,
    l: f64,
    i_yy: f64,
    i_xx: f64,
}

fn planar_params(plant: &Plant) -> PlanarParams {
    let m = plant.model();
    let mut d = Data::new(m);
    let q = vec![0.0; m.nv()];
    ok(m.forward_kinematics(&mut d, &q));
    let mut mass = 0.0;
    let mut mc = Vector3::zeros();
    let upper: Vec<usize> = (LEAN_X + 1..=m.nv()).collect();
    for &b in &upper {
        let i = m.body_inertia(b).copied().unwrap_or_default();
        let x = d.joint_placement(b - 1).copied().unwrap_or_default();
        mass += i.mass;
        mc += x.act_point(&i.com) * i.mass;
    }
    let c = mc / mass;
    let mut ic = nalgebra::Matrix3::zeros();
    for &b in &upper {
        let i = m.body_inertia(b).copied().unwrap_or_default();
        let x = d.joint_placement(b - 1).copied().unwrap_or_default();
        let p = x.act_point(&i.com) - c;
        ic += x.rot * i.rot_com * x.rot.transpose()
            + (nalgebra::Matrix3::identity() * p.norm_squared() - p * p.transpose()) * i.mass;
    }
    let ball = m.body_inertia(BALL_Y + 1).copied().unwrap_or_default();
    // The body pivots about the ball centre, where the lean joints sit.
    let pivot = d.joint_placement(LEAN_X).map(|x| x.trans.z).unwrap_or_default();
    PlanarParams {
        m_ball: ball.mass,
        i_ball: plant.ball_inertia(),
        r: plant.ball_radius(),
        m_body: mass,
        l: c.z - pivot,
        i_yy: ic[(1, 1)],
        i_xx: ic[(0, 0)],
    }
}

/// Unstable pole of the linearised planar ballbot (DERIVATION.md §Linearisation):
/// s^2 = m_B g l (m_b + I_b/r^2 + m_B) / det(M).
fn analytic_pole(p: &PlanarParams, i_body: f64, g: f64) -> f64 {
    let m11 = p.m_ball + p.i_ball / (p.r * p.r) + p.m_body;
    let m12 = p.m_body * p.l;
    let m22 = p.m_body * p.l * p.l + i_body;
    (p.m_body * g * p.l * m11 / (m11 * m22 - m12 * m12)).sqrt()
}

#[test]
fn unstable_pole_matches_the_analytic_planar_linearisation() {
    for variant in [Variant::SevenDof, Variant::TwoDof] {
        let mut sim = exact(variant);
        let n = sim.nv();
        for i in ARM0..n {
            ok(sim.set_locked(i, true));
        }
        // Upright equilibrium of the rigid robot: lean so that the COM is over the ball.
        let q0 = vec![0.0; n];
        let v0 = vec![0.0; n];
        let tau = vec![0.0; sim.nu()];
        let h = 1e-6;
        let base = 5;
        let mut a = DMatrix::zeros(2 * base, 2 * base);
        for j in 0..2 * base {
            let (mut qp, mut vp, mut qn, mut vn) = (q0.clone(), v0.clone(), q0.clone(), v0.clone());
            if j < base {
                qp[j] += h;
                qn[j] -= h;
            } else {
                vp[j - base] += h;
                vn[j - base] -= h;
            }
            let fp = ok(sim.forward_dynamics(&qp, &vp, &tau));
            let fn_ = ok(sim.forward_dynamics(&qn, &vn, &tau));
            for i in 0..base {
                a[(i, j)] = if j == i + base { 1.0 } else { 0.0 };
                a[(base + i, j)] = (fp[i] - fn_[i]) / (2.0 * h);
            }
        }
        let eig = a.complex_eigenvalues();
        let mut poles: Vec<f64> = eig.iter().filter(|z| z.im.abs() < 1e-6 && z.re > 1e-3).map(|z| z.re).collect();
        poles.sort_by(|x, y| x.total_cmp(y));
        let p = planar_params(sim.plant());
        let g = 9.81;
        let sx = analytic_pole(&p, p.i_yy, g);
        let sy = analytic_pole(&p, p.i_xx, g);
        println!("{}: simulator unstable poles {poles:?}; analytic x-plane {sx:.6}, y-plane {sy:.6} 1/s (m_B {:.3} kg, l {:.4} m)", variant.name(), p.m_body, p.l);
        assert_eq!(poles.len(), 2, "{}: expected one unstable pole per plane", variant.name());
        let (lo, hi) = (sx.min(sy), sx.max(sy));
        assert!((poles[0] - lo).abs() / lo < 0.01, "{}: {} vs {lo}", variant.name(), poles[0]);
        assert!((poles[1] - hi).abs() / hi < 0.01, "{}: {} vs {hi}", variant.name(), poles[1]);
    }
}

#[test]
fn rolling_kinematics_holds_along_a_planar_trajectory() {
    let mut sim = exact(Variant::TwoDof);
    let r = sim.plant().ball_radius();
    let mut u = vec![0.0; sim.nu()];
    let mut worst: f64 = 0.0;
    for k in 0..1500 {
        let t = k as f64 * 1e-3;
        u[0] = 8.0 * (3.0 * t).sin();
        let s = ok(sim.step(&u));
        let (p, phi, th) = (s.q[BALL_X], s.q[LEAN_X], s.theta[0]);
        worst = worst.max((p - r * (th + phi)).abs());
        assert!(s.q[BALL_Y].abs() < 1e-12 && s.q[LEAN_Y].abs() < 1e-12);
    }
    println!("rolling constraint residual |p - r(theta + phi)| <= {worst:.2e} m");
    assert!(worst < 1e-9);
    assert!(sim.state().q[BALL_X].abs() > 0.01, "the ball moved");
}

#[test]
fn arms_on_locked_base_match_fixed_base_aba() {
    let mut sim = exact(Variant::SevenDof);
    sim.deploy_legs();
    let mut urdf = Variant::SevenDof.urdf().to_owned();
    for j in ["ball_x", "ball_y", "lean_x", "lean_y", "yaw"] {
        for kind in ["prismatic", "revolute", "continuous"] {
            urdf = urdf.replace(
                &format!(r#"<joint name="{j}" type="{kind}">"#),
                &format!(r#"<joint name="{j}" type="fixed">"#),
            );
        }
    }
    let arms = ok(Model::from_urdf_str(&urdf));
    assert_eq!(arms.nv(), 14);
    let mut data = Data::new(&arms);
    let mut rng = Rng(7);
    for _ in 0..5 {
        let n = sim.nv();
        let mut q = vec![0.0; n];
        let mut v = vec![0.0; n];
        let mut tau = vec![0.0; sim.nu()];
        for i in ARM0..n {
            q[i] = rng.next();
            v[i] = rng.next();
            tau[i - 2] = 10.0 * rng.next();
        }
        let qdd = ok(sim.forward_dynamics(&q, &v, &tau));
        let fixed = ok(arms.aba(&mut data, &q[ARM0..], &v[ARM0..], &tau[3..])).clone();
        for i in 0..14 {
            assert!(
                (qdd[ARM0 + i] - fixed[i]).abs() < 1e-9 * fixed.amax().max(1.0),
                "joint {i}: {} vs {}",
                qdd[ARM0 + i],
                fixed[i]
            );
        }
        assert!(qdd[..5].iter().all(|&x| x == 0.0));
    }
}

#[test]
fn energy_change_equals_actuator_work() {
    let mut cfg = SimConfig::exact(Variant::SevenDof);
    let plant = ok(Plant::new(Variant::SevenDof));
    cfg.actuators = Some(ActuatorConfig::from_plant(&plant).ideal());
    let mut sim = ok(Sim::new(cfg));
    let e0 = ok(sim.energy());
    let mut rng = Rng(42);
    let mut u = vec![0.0; sim.nu()];
    for k in 0..3000 {
        if k % 10 == 0 {
            for (i, x) in u.iter_mut().enumerate() {
                *x = rng.next()
                    * if i < 2 {
                        20.0
                    } else if i == 2 {
                        10.0
                    } else {
                        15.0
                    };
            }
        }
        ok(sim.step(&u));
    }
    let de = ok(sim.energy()) - e0;
    let w = sim.state().work_actuators;
    let rel = (de - w).abs() / w.abs().max(de.abs());
    println!("energy change {de:.6} J, actuator work {w:.6} J, relative mismatch {rel:.2e}");
    assert!(w.abs() > 1.0, "the inputs did work");
    assert!(rel < 1e-4);
}

fn time_to_fall(payload_kg: f64) -> f64 {
    let mut sim = exact(Variant::SevenDof);
    let n = sim.nv();
    let mut q = vec![0.0; n];
    // Arms raised forward (shoulder flexion 90 deg), rigid; a small forward lean.
    q[ARM0] = std::f64::consts::FRAC_PI_2;
    q[ARM0 + 7] = std::f64::consts::FRAC_PI_2;
    q[LEAN_X] = 0.01;
    for i in ARM0..n {
        ok(sim.set_locked(i, true));
    }
    ok(sim.reset(Some(&q), None));
    if payload_kg > 0.0 {
        ok(sim.add_payload(Attachment::BothHands, Payload::point(payload_kg)));
    }
    let u = vec![0.0; sim.nu()];
    while sim.state().t < 5.0 {
        let s = ok(sim.step(&u));
        if s.q[LEAN_X] > 20f64.to_radians() {
            return s.t;
        }
    }
    f64::INFINITY
}

#[test]
fn a_heavier_payload_held_forward_falls_forward_faster() {
    let t0 = time_to_fall(0.0);
    let t10 = time_to_fall(10.0);
    println!("open-loop time to 20 deg lean: {t0:.3} s without payload, {t10:.3} s with 10 kg");
    assert!(t10 < t0 && t0.is_finite());
}

#[test]
fn same_seed_is_bit_identical_and_seeds_differ() {
    let run = |seed: u64| {
        let mut cfg = SimConfig::new(Variant::SevenDof);
        cfg.seed = seed;
        let mut sim = ok(Sim::new(cfg));
        ok(sim.schedule(Event::new(0.0, Action::DeployLegs)));
        ok(sim.schedule(Event::new(
            2.0,
            Action::AttachPayload { at: Attachment::RightHand, payload: Payload::point(3.0) },
        )));
        ok(sim.schedule(Event::new(
            4.0,
            Action::Push { frame: "ee_left".into(), wrench: [0.0, 20.0, 0.0, 0.0, 0.0, 0.0], duration: 0.5 },
        )));
        ok(sim.schedule(Event::new(6.0, Action::RemovePayload { at: Attachment::RightHand })));
        ok(sim.reset(None, None));
        let nu = sim.nu();
        let mut u = vec![0.0; nu];
        // A joint PD on the noisy encoders, so that the noise reaches the state.
        for _ in 0..10_000 {
            let s = *sim.sensors();
            for (i, ui) in u.iter_mut().enumerate().skip(3) {
                let j = i - 3;
                *ui = -40.0 * (s.arm_position[j] - 0.2) - 2.0 * sim.state().v[i + 2];
            }
            ok(sim.step(&u));
        }
        (sim.state().clone(), *sim.sensors())
    };
    let (a, sa) = run(1);
    let (b, sb) = run(1);
    let (c, _) = run(2);
    assert_eq!(a, b);
    assert_eq!(sa, sb);
    assert_ne!(a.q, c.q);
}

#[test]
fn bad_inputs_are_typed_errors_and_leave_the_state_untouched() {
    let mut sim = ok(Sim::new(SimConfig::new(Variant::SevenDof)));
    let before = sim.state().clone();
    let mut u = vec![0.0; sim.nu()];
    u[4] = f64::NAN;
    assert!(matches!(sim.step(&u), Err(SimError::NonFiniteInput { argument: "u", index: 4, .. })));
    u[4] = f64::INFINITY;
    assert!(matches!(sim.step(&u), Err(SimError::NonFiniteInput { .. })));
    assert!(matches!(sim.step(&[0.0; 3]), Err(SimError::InputLength { expected: 17, got: 3, .. })));
    assert_eq!(sim.state(), &before);
    assert!(matches!(sim.push("no_such_frame", [1.0; 6], 0.1), Err(SimError::UnknownFrame { .. })));
    assert!(matches!(
        sim.add_payload(Attachment::LeftHand, Payload::point(-1.0)),
        Err(SimError::InvalidPayload { .. })
    ));
    let mut bad = Payload::point(2.0);
    bad.inertia = nalgebra::Matrix3::from_diagonal(&Vector3::new(1.0, 0.1, 0.1));
    assert!(matches!(sim.add_payload(Attachment::LeftHand, bad), Err(SimError::InvalidPayload { .. })));
    assert_eq!(sim.payload_mass(), 0.0);
    assert!(matches!(sim.schedule(Event::new(f64::NAN, Action::DeployLegs)), Err(SimError::InvalidEvent { .. })));
    // A fall is detected with its time, and stepping after it is an error.
    let mut q = vec![0.0; sim.nv()];
    q[LEAN_X] = 0.1;
    ok(sim.reset(Some(&q), None));
    let zero = vec![0.0; sim.nu()];
    let mut fell_at = None;
    for _ in 0..5000 {
        let s = ok(sim.step(&zero));
        if s.fell {
            fell_at = s.fall_time;
            break;
        }
    }
    let t = fell_at.unwrap_or_else(|| panic!("the open-loop robot did not fall"));
    let after = sim.state().clone();
    assert!(matches!(sim.step(&zero), Err(SimError::Fallen { .. })));
    assert_eq!(sim.state(), &after);
    println!("open-loop fall from 0.1 rad detected at t = {t:.3} s");
}

#[test]
fn sensors_report_the_state_within_their_accuracy_one_tick_late() {
    let mut sim = ok(Sim::new(SimConfig::new(Variant::SevenDof)));
    let mut q = vec![0.0; sim.nv()];
    q[LEAN_X] = 0.01;
    q[ARM0 + 3] = 0.5;
    ok(sim.reset(Some(&q), None));
    sim.deploy_legs();
    let u = vec![0.0; sim.nu()];
    let prev = sim.state().clone();
    ok(sim.step(&u));
    let s = *sim.sensors();
    assert!((s.lean[0] - prev.q[LEAN_X]).abs() < 0.5f64.to_radians());
    assert!((s.arm_position[3] - prev.q[ARM0 + 3]).abs() < 0.25f64.to_radians() + 1e-3);
    let res = 2.0 * std::f64::consts::PI / 16384.0;
    assert!(((s.arm_position[3] / res) - (s.arm_position[3] / res).round()).abs() < 1e-6);
    assert!(s.t < sim.state().t);
}

#[test]
fn an_arm_held_in_stick_slip_reads_its_links_gravity_load_on_average() {
    // Exact sensors and ideal torque sources, friction on: every joint gets its gravity
    // torque at the current pose plus 30% of its stiction, which its friction takes up; the
    // wrists stick and slip (their velocity changes sign hundreds of times). The torque reaching
    // the link over a hold, what a sensor between gearbox and link reads, is the gravity load
    // (the momentum stays near zero); a reading of the applied torque minus the friction at the
    // step's end velocity was off it by up to the whole stiction.
    let mut config = SimConfig::exact(Variant::SevenDof);
    config.friction = true;
    let mut sim = ok(Sim::new(config));
    let n = sim.nv();
    let mut q0 = vec![0.0; n];
    for side in 0..2 {
        let a = ARM0 + 7 * side;
        q0[a] = 0.6;
        q0[a + 1] = 0.3 * if side == 0 { 1.0 } else { -1.0 };
        q0[a + 3] = 1.2;
        q0[a + 5] = 0.4;
    }
    ok(sim.reset(Some(&q0), None));
    sim.deploy_legs();
    let model = sim.plant().model().clone();
    let mut data = Data::new(&model);
    let stiction = ActuatorConfig::from_plant(sim.plant()).arm.map(|a| a.friction.stiction);
    let mut u = vec![0.0; sim.nu()];
    let (mut read, mut load) = ([0.0; 14], [0.0; 14]);
    let mut flips = [0u32; 14];
    let mut last = [0.0f64; 14];
    let mut samples = 0.0;
    for step in 0..3000 {
        let g = ok(model.generalized_gravity(&mut data, sim.state().q.as_slice())).clone();
        for i in 0..14 {
            u[3 + i] = g[ARM0 + i] + 0.3 * stiction[i % 7];
        }
        ok(sim.step(&u));
        if step >= 1000 {
            let g = ok(model.generalized_gravity(&mut data, sim.state().q.as_slice())).clone();
            let s = *sim.sensors();
            samples += 1.0;
            for i in 0..14 {
                read[i] += s.arm_torque[i];
                load[i] += g[ARM0 + i];
                let v = sim.state().v[ARM0 + i];
                if v * last[i] < 0.0 {
                    flips[i] += 1;
                }
                last[i] = v;
            }
        }
    }
    assert!(flips[4] > 100 && flips[11] > 100, "the wrists must stick and slip: {flips:?}");
    for i in 0..14 {
        let error = (read[i] - load[i]).abs() / samples / stiction[i % 7];
        assert!(error < 0.01, "joint {i}: mean reading off the gravity load by {error} of the stiction");
    }
}
