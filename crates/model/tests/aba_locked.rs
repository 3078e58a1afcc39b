//! The ABA with locked joints (hybrid dynamics) against the reduced system it must solve,
//! `M_ff a_f = tau_f - (C v + g)_f` with `a_l = 0`, from CRBA and RNEA, on the branched test
//! robot and the 7-DOF ballbot, with locked joints moving or at rest.

mod common;

use ballbot_model::ballbot::Variant;
use ballbot_model::{Data, Model, ModelError};
use common::{Rng, BRANCHED_URDF};
use nalgebra::{DMatrix, DVector};

fn load(urdf: &str) -> Model {
    Model::from_urdf_str(urdf).unwrap_or_else(|e| panic!("{e}"))
}

/// Free-block solve from the mass matrix and the nonlinear effects.
fn reduced_solve(model: &Model, q: &[f64], v: &[f64], tau: &[f64], locked: &[bool]) -> Vec<f64> {
    let mut d = Data::new(model);
    let m = model.crba(&mut d, q).unwrap_or_else(|e| panic!("{e}")).clone();
    let nle = model.nonlinear_effects(&mut d, q, v).unwrap_or_else(|e| panic!("{e}")).clone();
    let free: Vec<usize> = (0..model.nv()).filter(|&k| !locked[k]).collect();
    let mff = DMatrix::from_fn(free.len(), free.len(), |i, j| m[(free[i], free[j])]);
    let rhs = DVector::from_fn(free.len(), |i, _| tau[free[i]] - nle[free[i]]);
    let af = mff.cholesky().unwrap_or_else(|| panic!("M_ff not positive definite")).solve(&rhs);
    let mut a = vec![0.0; model.nv()];
    for (i, &k) in free.iter().enumerate() {
        a[k] = af[i];
    }
    a
}

fn check(model: &Model, seed: u64, zero_locked_velocity: bool) {
    let nv = model.nv();
    let mut rng = Rng::new(seed);
    let mut data = Data::new(model);
    for trial in 0..6 {
        let q = rng.vec(nv, 1.0);
        let mut v = rng.vec(nv, 1.0);
        let tau = rng.vec(nv, 5.0);
        let locked: Vec<bool> = (0..nv).map(|k| (k + trial) % 3 == 0 || (trial == 5 && k < 5)).collect();
        if zero_locked_velocity {
            for k in 0..nv {
                if locked[k] {
                    v[k] = 0.0;
                }
            }
        }
        let expected = reduced_solve(model, &q, &v, &tau, &locked);
        let got = model.aba_locked(&mut data, &q, &v, &tau, &locked).unwrap_or_else(|e| panic!("{e}")).clone();
        let scale = expected.iter().fold(1.0f64, |m, x| m.max(x.abs()));
        for k in 0..nv {
            if locked[k] {
                assert_eq!(got[k], 0.0, "locked joint {k}");
            } else {
                assert!(
                    (got[k] - expected[k]).abs() <= 1e-9 * scale,
                    "trial {trial} joint {k}: {} vs {}",
                    got[k],
                    expected[k]
                );
            }
        }
    }
}

#[test]
fn locked_joints_hold_and_the_free_ones_solve_the_reduced_system() {
    let branched = load(BRANCHED_URDF);
    let ballbot = load(Variant::SevenDof.urdf());
    for model in [&branched, &ballbot] {
        check(model, 3, true);
        check(model, 4, false);
    }
}

#[test]
fn nothing_locked_is_the_plain_aba_and_a_wrong_mask_is_an_error() {
    let model = load(BRANCHED_URDF);
    let nv = model.nv();
    let mut rng = Rng::new(9);
    let (q, v, tau) = (rng.vec(nv, 1.0), rng.vec(nv, 1.0), rng.vec(nv, 1.0));
    let mut data = Data::new(&model);
    let plain = model.aba(&mut data, &q, &v, &tau).unwrap_or_else(|e| panic!("{e}")).clone();
    let free = model.aba_locked(&mut data, &q, &v, &tau, &vec![false; nv]).unwrap_or_else(|e| panic!("{e}")).clone();
    assert_eq!(plain, free);
    assert!(matches!(
        model.aba_locked(&mut data, &q, &v, &tau, &[false]),
        Err(ModelError::DimensionMismatch { argument: "locked", .. })
    ));
}
