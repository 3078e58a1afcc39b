//! The ball on a floor that does not hold it (issue 17, model error): Coulomb friction between
//! ball and floor, slip and grip again, and rolling resistance (DERIVATION.md §10).

use ballbot_model::Data;
use ballbot_sim::plant::{BALL_X, BALL_Y, LEAN_X};
use ballbot_sim::{ModelError, Sim, SimConfig, Variant};

fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

fn sim(e: ModelError) -> Sim {
    let mut c = SimConfig::exact(Variant::TwoDof);
    c.model_error = e;
    ok(Sim::new(c))
}

/// Energy now minus energy at the start, less the work done on the robot and plus what friction
/// dissipated: zero for a simulator that keeps its books.
fn imbalance(s: &mut Sim, e0: f64) -> f64 {
    let st = s.state().clone();
    ok(s.energy()) - e0 - st.work_actuators - st.work_external + st.dissipated
}

#[test]
fn a_floor_that_is_never_asked_for_more_than_it_holds_changes_nothing_bit_for_bit() {
    let mut rigid = sim(ModelError::NOMINAL);
    let mut grippy = sim(ModelError { floor_friction: 3.0, ..ModelError::NOMINAL });
    for k in 0..2000 {
        let u = [2.0 * (k as f64 * 0.01).sin(), -1.0, 0.3, 0.1, 0.0, 0.0, 0.0];
        let (a, b) = (rigid.step(&u).cloned(), grippy.step(&u).cloned());
        assert_eq!(a, b, "step {k}");
    }
    assert!(!grippy.state().slipping);
}

#[test]
fn a_drive_torque_beyond_friction_spins_the_ball_and_the_encoders_lose_its_travel() {
    let mu = 0.05;
    let mut s = sim(ModelError { floor_friction: mu, ..ModelError::NOMINAL });
    let mut rigid = sim(ModelError::NOMINAL);
    let r = s.plant().ball_radius();
    let weight = s.plant().model().total_mass() * 9.81;
    let e0 = ok(s.energy());
    // 30 N m on the ball asks the floor for about 300 N; it holds mu times the weight.
    let push = [30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let com_x = |s: &Sim| {
        let model = s.plant().model();
        let mut data = Data::new(model);
        ok(model.center_of_mass(&mut data, s.state().q.as_slice())).x
    };
    let mut slipped = 0;
    let mut worst: f64 = 0.0;
    let mut com = Vec::new();
    for k in 1..=100 {
        ok(s.step(&push));
        ok(rigid.step(&push));
        slipped += usize::from(s.state().slipping);
        worst = worst.max(imbalance(&mut s, e0).abs());
        if k % 40 == 20 {
            com.push((com_x(&s), com_x(&rigid)));
        }
    }
    assert!(slipped >= 99, "the ball slipped from the first step or so: {slipped} of 100");
    let st = s.state().clone();
    assert!(st.roll[0] > st.v[BALL_X] + 1.0, "the ball spins faster than it travels: {:?} {}", st.roll, st.v[BALL_X]);
    // The floor's force on the robot is sliding friction alone, mu times the weight along the
    // slip: the centre of mass accelerates at mu g, as a block sliding on the floor would.
    let second_difference = |c: [f64; 3]| (c[2] - 2.0 * c[1] + c[0]) / (0.04 * 0.04);
    let slipping = second_difference([com[0].0, com[1].0, com[2].0]);
    let gripping = second_difference([com[0].1, com[1].1, com[2].1]);
    assert!((slipping - mu * 9.81).abs() < 0.01 * mu * 9.81, "COM acceleration {slipping} m/s^2; mu g = {}", mu * 9.81);
    assert!(gripping > 3.0 * mu * 9.81, "without slip the COM accelerates at {gripping} m/s^2");
    assert!(st.dissipated > 0.0);
    // Encoders and IMU read the ball's rolling, not its travel: odometry overstates it.
    let odometry = r * (st.theta[0] + st.q[LEAN_X]);
    assert!(odometry > st.q[BALL_X] + 0.05, "odometry {odometry} m, travel {} m", st.q[BALL_X]);
    eprintln!("energy books off by {worst:.3e} J while slipping");
    assert!(worst < 1e-6, "energy books off by {worst} J");

    // The drive stops: friction brings the rolling back to the ball's speed and it grips again.
    let mut gripped_at = None;
    for k in 0..500 {
        ok(s.step(&[0.0; 7]));
        if !s.state().slipping && gripped_at.is_none() {
            gripped_at = Some(k);
        }
        worst = worst.max(imbalance(&mut s, e0).abs());
    }
    let st = s.state().clone();
    assert!(gripped_at.is_some_and(|k| k < 200), "{gripped_at:?}");
    assert!(!st.slipping && st.roll == [st.v[BALL_X], st.v[BALL_Y]]);
    // The sliding force turns over within the step the slip ends in: integrated as smooth over
    // one step, the books would be off by about the work of friction against one step's change
    // of slip (3.3 times it, measured before the substeps); the 20 substeps of that step cut it
    // by 20 and more.
    let (limit, h) = (mu * weight, s.dt());
    let one_step = limit * (limit * h / s.plant().ball_rolling_mass()) * h;
    eprintln!("energy books off by {worst:.3e} J on returning to grip; one step of friction {one_step:.3e} J");
    assert!(worst < one_step / 20.0, "energy books off by {worst} J; one step of friction {one_step} J");
}

#[test]
fn rolling_resistance_brakes_a_rolling_ball_and_the_loss_is_dissipated() {
    let start = |s: &mut Sim| {
        let n = s.nv();
        let mut v = vec![0.0; n];
        v[BALL_X] = 0.5;
        v[BALL_Y] = -0.3;
        ok(s.reset(None, Some(&v)));
    };
    let (mut free, mut carpet) =
        (sim(ModelError::NOMINAL), sim(ModelError { rolling_resistance: 0.02, ..ModelError::NOMINAL }));
    start(&mut free);
    start(&mut carpet);
    let e0 = ok(carpet.energy());
    for _ in 0..300 {
        ok(free.step(&[0.0; 7]));
        ok(carpet.step(&[0.0; 7]));
    }
    let (f, c) = (free.state().clone(), carpet.state().clone());
    assert!(c.q[BALL_X] < f.q[BALL_X] - 1e-3 && c.q[BALL_Y] > f.q[BALL_Y] + 1e-3, "{:?} {:?}", c.q, f.q);
    assert!(c.dissipated > 0.0 && f.dissipated == 0.0);
    assert!(imbalance(&mut carpet, e0).abs() < 1e-6, "{}", imbalance(&mut carpet, e0));
}
