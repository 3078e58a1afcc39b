//! The control-path `step`s of the arms and estimation crates do not touch the heap: a
//! counting global allocator around a few hundred ticks of each, after construction.

use ballbot_arms::{
    Arm, InertiaSchedule, JointImpedance, JointImpedanceConfig, JointImpedanceInput, JointSample, JointTrajectory,
    SafetyConfig, Waypoint,
};
use ballbot_estimation::{
    ArmReading, CalibratedMassConfig, CalibratedMassEstimator, CalibratedMassInput, ModelMassConfig,
    ModelMassEstimator, ModelMassInput, MovingAverage, SeaMassConfig, SeaMassEstimator, SeaMassInput,
    VelocityEstimator, VelocityEstimatorConfig, VelocityFilterKind,
};
use ballbot_model::ballbot::Variant;
use ballbot_model::Model;
use nalgebra::{SVector, Vector2, Vector3};

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

const URDF_7DOF: &str = Variant::SevenDof.urdf();
const URDF_2DOF: &str = Variant::TwoDof.urdf();

fn allocations_during(f: impl FnOnce()) -> u64 {
    ballbot_testkit::allocations_during(f).0
}

#[test]
fn control_path_steps_do_not_allocate() {
    type V7 = SVector<f64, 7>;
    let model7 = Model::from_urdf_str(URDF_7DOF).unwrap();
    let model2 = Model::from_urdf_str(URDF_2DOF).unwrap();
    let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::repeat(100.0), V7::repeat(5.0));
    cfg.kt = V7::repeat(0.5);
    cfg.inertial_feedforward = true;
    cfg.schedule = Some(InertiaSchedule { bandwidth: V7::repeat(50.0), damping: 1.0 });
    cfg.safety = Some(SafetyConfig {
        margin: V7::repeat(0.1),
        stiffness: V7::repeat(500.0),
        damping: V7::repeat(10.0),
        braking_time: V7::repeat(0.05),
        clamp_reference: true,
    });
    let mut arm = JointImpedance::new(model7, cfg).unwrap();
    let mut arm2 = JointImpedance::new(
        model2.clone(),
        JointImpedanceConfig::new(Arm::Right, Vector2::repeat(50.0), Vector2::repeat(2.0)),
    )
    .unwrap();
    let mut traj = JointTrajectory::<7, 4>::plan(
        0.0,
        &JointSample::at_rest(V7::zeros()),
        &[Waypoint::new(V7::repeat(0.5), 1.0, 0.5), Waypoint::new(V7::zeros(), 1.0, 0.0)],
    )
    .unwrap();
    let mut vel = VelocityEstimator::<7>::new(VelocityEstimatorConfig {
        dt: 0.004,
        filter: VelocityFilterKind::SecondOrder { cutoff_hz: 30.0, damping: 0.8 },
    })
    .unwrap();
    let mut avg = MovingAverage::<6, 25>::new();
    let mut model_mass =
        ModelMassEstimator::<2>::new(model2, ModelMassConfig { dynamic: true, ..ModelMassConfig::default() }).unwrap();
    let mut sea = SeaMassEstimator::new(SeaMassConfig::with_urdf_tubes()).unwrap();
    let mut calibrated = CalibratedMassEstimator::new(CalibratedMassConfig::default()).unwrap();
    let mut sink = 0.0;
    let n = allocations_during(|| {
        for k in 0..500 {
            let t = k as f64 * 0.004;
            if k == 200 {
                traj.retarget(t, V7::repeat(-0.3), 0.8).unwrap();
            }
            let r = traj.sample(t);
            let q = r.q * 0.99;
            let qd = vel.step(&q);
            let mut input = JointImpedanceInput::holding(q);
            input.qd = qd;
            input.reference = r;
            input.lean = [0.01, -0.02];
            input.tau_measured = V7::repeat(1.0);
            arm.set_payload(0.001 * k as f64, Vector3::zeros()).unwrap();
            let out = arm.step(&input);
            sink += out.tau_motor.sum();
            let out2 = arm2.step(&JointImpedanceInput::holding(Vector2::new(1.0, 0.1)));
            sink += out2.tau_motor.sum();
            sink += avg.step(&SVector::<f64, 6>::repeat(t)).sum();
            let mut mi = ModelMassInput::new([0.0; 2], 0.0, [Vector2::new(1.2, 0.0); 2], [Vector2::new(20.0, 0.0); 2]);
            mi.qd = [Vector2::new(0.3, 0.0); 2];
            mi.qdd = [Vector2::new(0.1, 0.0); 2];
            sink += model_mass.step(&mi).mass;
            let reading = ArmReading { alpha: 1.2, beta: 0.0, torque: 20.0 };
            sink += sea.step(&SeaMassInput { lean: [0.0; 2], yaw: 0.0, arms: [reading; 2] }).mass;
            sink += calibrated.step(&CalibratedMassInput { torque: -40.0, alpha: 1.2, phi: 0.0 }).0;
        }
    });
    assert!(sink.is_finite());
    assert_eq!(n, 0, "the control-path steps allocated {n} times");
}
