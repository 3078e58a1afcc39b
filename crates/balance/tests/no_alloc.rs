//! The per-tick functions do not allocate: a counting global allocator around them.

use ballbot_balance::{
    BalanceConfig, BalanceController, BalanceDesign, BalanceInput, BalanceReference, BallbotParams, ComLean,
    DesignSpec, FlatPlan, Hand,
};
use ballbot_estimation::{BallOdometry, OdometryConfig, OdometryInput};
use ballbot_model::ballbot::Variant;
use ballbot_model::{Data, Model};

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn control_tick_does_not_allocate() {
    let model = ok(Model::from_urdf_str(Variant::SevenDof.urdf()));
    let params = ok(BallbotParams::from_model(&model, &[0.0; 19]));
    let spec = DesignSpec::default();
    let design = ok(BalanceDesign::new(&params, &spec));
    let mut ctrl = ok(BalanceController::new(BalanceConfig::from_design(&design)));
    let mut odo = ok(BallOdometry::new(OdometryConfig {
        dt: spec.dt,
        ball_radius: params.x.r,
        velocity_filter_tau: spec.velocity_filter_tau,
        flat_offset: [params.x.flat_offset(), params.y.flat_offset()],
        accel_per_lean: [params.x.accel_per_lean(), params.y.accel_per_lean()],
    }));
    let mut com = ok(ComLean::new(&model));
    let mut data = Data::new(&model);
    let mut q = [0.3; 19];
    q[..5].copy_from_slice(&[0.0, 0.0, 0.01, -0.01, 0.1]);
    let mut v = [0.1; 19];
    v[..5].copy_from_slice(&[0.0, 0.0, 0.0, 0.0, 0.01]);
    let plan = ok(FlatPlan::rest_to_rest([params.x, params.y], [0.0, 0.0], [1.0, 0.5], 4.0, 0.0));
    let rates = [0.1; 14];
    let before = ballbot_testkit::allocations();
    let mut acc = 0.0;
    for k in 0..1000 {
        let t = k as f64 * 0.002;
        ok(com.set_payload(Hand::Left, 0.001 * k as f64));
        ok(com.set_payload(Hand::Right, 0.002 * k as f64));
        ok(model.compute_all_terms(&mut data, &q, &v));
        let cl = ok(com.update(&model, &mut data, 0.01, &rates));
        let ball = odo.step(&OdometryInput {
            ball_angle: [0.001 * k as f64, 0.0],
            lean: [0.01, -0.01],
            lean_rate: [0.0; 2],
            equilibrium_lean: cl.lean,
        });
        let s = plan.sample(t);
        let out = ctrl.step(&BalanceInput {
            position: ball.position,
            velocity: ball.velocity,
            lean: [0.01, -0.01],
            lean_rate: [0.0; 2],
            yaw: 0.1,
            yaw_rate: 0.0,
            com_lean: cl.lean,
            com_lean_rate: cl.lean_rate,
            reference: BalanceReference {
                position: s.position,
                velocity: s.velocity,
                lean: s.lean,
                lean_rate: s.lean_rate,
                drive_torque: s.drive_torque,
                yaw: 0.0,
                yaw_rate: 0.0,
            },
        });
        acc += out.drive_torque[0];
    }
    let after = ballbot_testkit::allocations();
    assert!(acc.is_finite());
    assert_eq!(after - before, 0, "the control tick allocated {} times", after - before);
}
