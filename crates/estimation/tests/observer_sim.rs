//! The residual observers against the simulator: a known push on the right hand must read as
//! `r -> J^T F` and the wrench estimate as `F` (SPEC.md §5, eq. 4.12 erratum); with the robot
//! free to lean, the whole floating-base observer must not read the body motion as contact
//! while the per-arm fixed-base observer does.

use ballbot_estimation::{arm_first, ResidualObserver, RigidBodyTerms, WrenchEstimator};
use ballbot_model::ballbot::{MAX_NV, NB};
use ballbot_model::{Data, Model};
use ballbot_sim::{Sim, SimConfig, Variant};
use nalgebra::{SMatrix, SVector, Vector6};

const F: [f64; 6] = [12.0, -6.0, 20.0, 0.5, -0.8, 0.3];

struct Rig {
    sim: Sim,
    model: Model,
    data: Data,
    terms: RigidBodyTerms,
    q_hold: Vec<f64>,
}

impl Rig {
    fn new(legs: bool) -> Rig {
        let mut sim = Sim::new(SimConfig::exact(Variant::SevenDof)).unwrap();
        let mut q = vec![0.0; MAX_NV];
        // Right elbow bent 90 deg, hand forward: a well-conditioned J.
        q[arm_first(true) + 1] = -0.3;
        q[arm_first(true) + 3] = 1.5;
        q[arm_first(false) + 3] = 0.8;
        sim.reset(Some(&q), None).unwrap();
        if legs {
            sim.deploy_legs();
        }
        let model = sim.plant().model().clone();
        let data = Data::new(&model);
        Rig { sim, model, data, terms: RigidBodyTerms::default(), q_hold: q }
    }

    /// Hold the arms with a PD plus the model gravity (2 ms control period).
    fn control(&mut self) -> Vec<f64> {
        let s = self.sim.state().clone();
        self.terms.update(&self.model, &mut self.data, s.q.as_slice(), s.v.as_slice()).unwrap();
        let mut u = vec![0.0; self.sim.nu()];
        for i in 0..14 {
            let c = NB + i;
            // 3 Hz on the joint's own inertia: well inside what a 2 ms loop holds.
            let w = 2.0 * std::f64::consts::PI * 3.0;
            let m = self.terms.mass[(c, c)];
            u[3 + i] = self.terms.gravity[c] + m * w * w * (self.q_hold[c] - s.q[c]) - 1.4 * m * w * s.v[c];
        }
        u
    }

    fn jacobian(&mut self) -> SMatrix<f64, 6, MAX_NV> {
        let q = self.sim.state().q.clone();
        let frame = self.model.frame("ee_right").unwrap();
        let j = self.model.frame_jacobian(&mut self.data, q.as_slice(), frame).unwrap();
        SMatrix::<f64, 6, MAX_NV>::from_fn(|r, c| j[(r, c)])
    }
}

fn arm_torques(sim: &Sim) -> SVector<f64, MAX_NV> {
    let mut tau = SVector::<f64, MAX_NV>::zeros();
    for i in 0..14 {
        tau[NB + i] = sim.sensors().arm_torque[i];
    }
    tau
}

#[test]
fn on_legs_a_push_on_the_hand_reads_as_j_transpose_f_and_its_wrench() {
    let mut rig = Rig::new(true);
    let dt = 0.002;
    let mut arm = ResidualObserver::<7>::new(SVector::from_element(100.0), dt).unwrap();
    let mut whole = ResidualObserver::<MAX_NV>::new(SVector::from_element(100.0), dt).unwrap();
    let mut wrench = WrenchEstimator::<7, 10>::new(1e-3).unwrap();
    let a0 = arm_first(true);
    let mut last = (SVector::<f64, 7>::zeros(), SVector::<f64, MAX_NV>::zeros(), Vector6::zeros());
    for k in 0..1000 {
        if k == 250 {
            rig.sim.push("ee_right", F, 10.0).unwrap();
        }
        let u = rig.control();
        let tau = arm_torques(&rig.sim);
        let r_arm = arm.step(&rig.terms.fixed_base(a0, tau.fixed_rows::<7>(a0).into_owned()));
        let r_whole = whole.step(&rig.terms.floating_base(tau));
        let j = rig.jacobian();
        let ja = j.fixed_columns::<7>(a0).into_owned();
        let w = wrench.step(&r_arm, &ja).wrench;
        last = (r_arm - ja.transpose() * Vector6::from(F), r_whole, w);
        for _ in 0..2 {
            rig.sim.step(&u).unwrap();
        }
        if k == 200 {
            // Before the push: nothing.
            assert!(r_arm.norm() < 0.05, "{r_arm}");
        }
    }
    let (arm_err, r_whole, w) = last;
    let j = rig.jacobian();
    let expected = j.transpose() * Vector6::from(F);
    println!(
        "arm residual error {:.2e}, whole arm rows error {:.2e}, wrench {w:?}",
        arm_err.norm(),
        (r_whole - expected).fixed_rows::<14>(NB).norm()
    );
    assert!(arm_err.norm() < 1e-3 * expected.norm(), "{arm_err}");
    assert!((r_whole - expected).fixed_rows::<14>(NB).norm() < 1e-3 * expected.norm());
    assert!((w - Vector6::from(F)).norm() < 1e-3 * Vector6::from(F).norm(), "{w}");
}

#[test]
fn free_to_lean_the_floating_base_observer_does_not_read_body_motion_as_contact() {
    let mut rig = Rig::new(false);
    // Start the body rocking: a lean rate, no drive torque (the base rows' input is zero).
    let mut v = vec![0.0; MAX_NV];
    v[2] = 0.15;
    v[3] = -0.1;
    v[4] = 0.5;
    let q = rig.sim.state().q.clone();
    rig.sim.reset(Some(q.as_slice()), Some(&v)).unwrap();
    let dt = 0.002;
    let a0 = arm_first(true);
    let mut arm = ResidualObserver::<7>::new(SVector::from_element(100.0), dt).unwrap();
    let mut whole = ResidualObserver::<MAX_NV>::new(SVector::from_element(100.0), dt).unwrap();
    let (mut worst_arm, mut worst_whole) = (0.0f64, 0.0f64);
    let mut final_whole = 0.0;
    for k in 0..250 {
        if k == 100 {
            rig.sim.push("ee_right", F, 10.0).unwrap();
        }
        let u = rig.control();
        let tau = arm_torques(&rig.sim);
        let r_arm = arm.step(&rig.terms.fixed_base(a0, tau.fixed_rows::<7>(a0).into_owned()));
        let r_whole = whole.step(&rig.terms.floating_base(tau));
        let j = rig.jacobian();
        let pushing = k >= 100;
        let expected = if pushing { j.transpose() * Vector6::from(F) } else { SVector::zeros() };
        if k > 40 && !(100..130).contains(&k) {
            worst_arm = worst_arm.max((r_arm - expected.fixed_rows::<7>(a0)).norm());
            let e = (r_whole - expected).fixed_rows::<14>(NB).norm();
            worst_whole = worst_whole.max(e);
            final_whole = e;
        }
        for _ in 0..2 {
            rig.sim.step(&u).unwrap();
        }
    }
    let tilt = rig.sim.state().q[2].hypot(rig.sim.state().q[3]);
    println!("lean {:.1} deg: fixed-base arm residual error {worst_arm:.3} N m, floating-base {worst_whole:.2e} N m (final {final_whole:.2e})", tilt.to_degrees());
    // What remains is the O(dt) error of sampling the momentum balance at 2 ms while the
    // unbalanced body falls through 20 deg (lean rate > 1 rad/s), 1% of the push's torque.
    assert!(worst_whole < 0.25, "{worst_whole}");
    assert!(worst_arm > 50.0 * worst_whole, "the fixed-base model should see the body motion: {worst_arm}");
}
