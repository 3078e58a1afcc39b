//! Zero-allocation proof (SPEC.md §1, §8): once `Model` and `Data` exist, no algorithm touches
//! the heap. A counting global allocator wraps `System`; the count is per thread so the test
//! harness and other tests running in parallel do not disturb it.

mod common;

use ballbot_model::ballbot::Variant;
use ballbot_model::{Data, Model, ReferenceFrame};
use common::{Rng, BRANCHED_URDF};

#[global_allocator]
static GLOBAL: ballbot_testkit::CountingAllocator = ballbot_testkit::CountingAllocator;

use ballbot_testkit::allocations_during as count;

/// Run every algorithm once on a random state and return the allocation count of each.
fn allocations_per_algorithm(model: &Model, frame: &str, seed: u64) -> Vec<(&'static str, u64)> {
    let frame = match model.frame_id(frame) {
        Some(f) => f,
        None => panic!("no frame `{frame}`"),
    };
    let mut data = Data::new(model);
    let mut rng = Rng::new(seed);
    let nv = model.nv();
    let (q, v, a, tau) = (rng.vec(nv, 1.0), rng.vec(nv, 1.0), rng.vec(nv, 1.0), rng.vec(nv, 1.0));
    let d = &mut data;
    let mut out = Vec::with_capacity(32);
    // Every call must succeed: an error path is allowed to allocate, so it would prove nothing.
    macro_rules! check {
        ($name:expr, $call:expr) => {{
            let (n, r) = count(|| $call.is_ok());
            assert!(r, "{} failed on a valid input", $name);
            out.push(($name, n));
        }};
    }
    // Warm up once (nothing lazily initialised should count; there is nothing, but be fair).
    let _ = model.forward_kinematics(d, &q);
    check!("forward_kinematics", model.forward_kinematics(d, &q));
    check!("frame_jacobian", model.frame_jacobian(d, &q, frame));
    check!("frame_jacobian_time_variation_v", model.frame_jacobian_time_variation_v(d, &q, &v, frame));
    for rf in ReferenceFrame::ALL {
        check!("frame_jacobian_in", model.frame_jacobian_in(d, &q, frame, rf));
        check!("frame_jacobian_time_variation", model.frame_jacobian_time_variation(d, &q, &v, frame, rf));
        check!("frame_bias_acceleration", model.frame_bias_acceleration(d, &q, &v, frame, rf));
    }
    check!("rnea", model.rnea(d, &q, &v, &a));
    check!("crba", model.crba(d, &q));
    check!("aba", model.aba(d, &q, &v, &tau));
    let locked: Vec<bool> = (0..nv).map(|k| k % 3 == 1).collect();
    check!("aba_locked", model.aba_locked(d, &q, &v, &tau, &locked));
    check!("generalized_gravity", model.generalized_gravity(d, &q));
    check!("nonlinear_effects", model.nonlinear_effects(d, &q, &v));
    check!("coriolis_matrix", model.coriolis_matrix(d, &q, &v));
    check!("center_of_mass", model.center_of_mass(d, &q));
    check!("center_of_mass_velocity", model.center_of_mass_velocity(d, &q, &v));
    check!("com_jacobian", model.com_jacobian(d, &q));
    check!("centroidal_momentum_matrix", model.centroidal_momentum_matrix(d, &q));
    check!("centroidal_momentum", model.centroidal_momentum(d, &q, &v));
    check!("centroidal_momentum_time_variation", model.centroidal_momentum_time_variation(d, &q, &v));
    // Accessors used on the control path.
    let (n, _) = count(|| d.frame_placement(frame).map(|p| p.trans));
    out.push(("Data::frame_placement", n));
    let (n, _) = count(|| model.frame_id("no such frame"));
    out.push(("Model::frame_id", n));
    out
}

fn assert_no_allocations(robot: &str, model: &Model, frame: &str) {
    for seed in 0..3 {
        let counts = allocations_per_algorithm(model, frame, seed);
        let offenders: Vec<_> = counts.iter().filter(|(_, n)| *n != 0).collect();
        assert!(offenders.is_empty(), "{robot}: algorithms allocated (name, allocations): {offenders:?}");
    }
}

#[test]
fn the_counter_counts() {
    let (n, v) = count(|| vec![1u8; 16]);
    assert_eq!(n, 1);
    assert_eq!(v.len(), 16);
    let (n, _) = count(|| Data::new(&Model::from_urdf_str(BRANCHED_URDF).expect("branched URDF loads")));
    assert!(n > 0, "creating a model and its data allocates, and the counter must see it");
}

#[test]
fn no_algorithm_allocates_on_the_branched_robot() {
    let model = Model::from_urdf_str(BRANCHED_URDF).expect("branched URDF loads");
    assert_no_allocations("branched", &model, "tip");
}

#[test]
fn no_algorithm_allocates_on_the_7dof_ballbot() {
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).expect("7-DOF ballbot URDF loads");
    assert_eq!(model.nv(), 19);
    assert_no_allocations("cmu_ballbot_7dof", &model, "ee_right");
}

#[test]
fn no_algorithm_allocates_on_the_2dof_ballbot() {
    let model = Model::from_urdf_str(Variant::TwoDof.urdf()).expect("2-DOF ballbot URDF loads");
    let frame = model.frames().last().map(|f| f.name.clone()).expect("a frame");
    assert_no_allocations("cmu_ballbot_2dof", &model, &frame);
}
