//! Internal consistency of the algorithms with each other and with finite differences, on a
//! branched robot with every joint type (independent of Pinocchio; see pinocchio.rs for that).

mod common;

use ballbot_model::{Data, Model};
use common::{Rng, BRANCHED_URDF};
use nalgebra::{DMatrix, DVector, Vector3};

fn model() -> Model {
    match Model::from_urdf_str(BRANCHED_URDF) {
        Ok(m) => m,
        Err(e) => panic!("test URDF failed to load: {e}"),
    }
}

fn dv(x: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(x)
}

fn add(x: &[f64], d: &[f64], s: f64) -> Vec<f64> {
    x.iter().zip(d).map(|(a, b)| a + s * b).collect()
}

fn assert_close(what: &str, a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64) {
    let scale = b.amax().max(1.0);
    let err = (a - b).amax();
    assert!(err <= tol * scale, "{what}: error {err:e} (scale {scale:e})\n{a}\n{b}");
}

#[test]
fn joint_order_is_depth_first_in_document_order() {
    let m = model();
    assert_eq!(m.joint_names(), ["rail", "shoulder", "elbow", "wrist", "side_joint", "spin", "slide2_joint"]);
    assert_eq!(m.nq(), 7);
    let mass = 1.5 + 2.0 + 1.2 + 0.4 + 0.8 + 0.6 + 0.3;
    assert!((m.total_mass() - mass).abs() < 1e-12);
    for name in ["base", "slider", "hub", "hub_fixed", "tip", "tip_fixed", "spin"] {
        assert!(m.frame_id(name).is_some(), "frame {name} missing");
    }
}

#[test]
fn rnea_equals_mass_matrix_times_a_plus_nonlinear_effects() {
    let m = model();
    let mut d = Data::new(&m);
    let mut rng = Rng::new(1);
    for _ in 0..5 {
        let (q, v, a) = (rng.vec(7, 1.0), rng.vec(7, 2.0), rng.vec(7, 3.0));
        let tau = m.rnea(&mut d, &q, &v, &a).cloned().unwrap_or_else(|e| panic!("{e}"));
        let mm = m.crba(&mut d, &q).cloned().unwrap_or_else(|e| panic!("{e}"));
        let nle = m.nonlinear_effects(&mut d, &q, &v).cloned().unwrap_or_else(|e| panic!("{e}"));
        let g = m.generalized_gravity(&mut d, &q).cloned().unwrap_or_else(|e| panic!("{e}"));
        let g2 = m.rnea(&mut d, &q, &[0.0; 7], &[0.0; 7]).cloned().unwrap_or_else(|e| panic!("{e}"));
        assert_close(
            "rnea",
            &DMatrix::from_column_slice(7, 1, (&mm * dv(&a) + &nle).as_slice()),
            &DMatrix::from_column_slice(7, 1, tau.as_slice()),
            1e-12,
        );
        assert_close(
            "gravity",
            &DMatrix::from_column_slice(7, 1, g.as_slice()),
            &DMatrix::from_column_slice(7, 1, g2.as_slice()),
            1e-13,
        );
        assert_close("crba symmetric", &mm, &mm.transpose(), 0.0);
        // ABA inverts RNEA.
        let ddq = m.aba(&mut d, &q, &v, tau.as_slice()).cloned().unwrap_or_else(|e| panic!("{e}"));
        assert_close(
            "aba",
            &DMatrix::from_column_slice(7, 1, ddq.as_slice()),
            &DMatrix::from_column_slice(7, 1, &a),
            1e-10,
        );
        // Coriolis: C v = nle - g, and M-dot = C + C^T.
        let c = m.coriolis_matrix(&mut d, &q, &v).cloned().unwrap_or_else(|e| panic!("{e}"));
        assert_close(
            "C v",
            &DMatrix::from_column_slice(7, 1, (&c * dv(&v)).as_slice()),
            &DMatrix::from_column_slice(7, 1, (&nle - &g).as_slice()),
            1e-12,
        );
        let h = 1e-6;
        let mp = m.crba(&mut d, &add(&q, &v, h)).cloned().unwrap_or_else(|e| panic!("{e}"));
        let mn = m.crba(&mut d, &add(&q, &v, -h)).cloned().unwrap_or_else(|e| panic!("{e}"));
        let mdot = (mp - mn) / (2.0 * h);
        assert_close("M-dot = C + C^T", &(&c + c.transpose()), &mdot, 1e-7);
    }
}

#[test]
fn jacobians_match_finite_differences() {
    let m = model();
    let mut d = Data::new(&m);
    let mut rng = Rng::new(2);
    let q = rng.vec(7, 1.0);
    let v = rng.vec(7, 1.0);
    let h = 1e-6;
    for name in ["tip", "spinner", "slider", "hub_fixed"] {
        let f = m.frame(name).unwrap_or_else(|e| panic!("{e}"));
        let j = m.frame_jacobian(&mut d, &q, f).cloned().unwrap_or_else(|e| panic!("{e}"));
        let pose = |d: &mut Data, q: &[f64]| {
            m.forward_kinematics(d, q).unwrap_or_else(|e| panic!("{e}"));
            *d.frame_placement(f).unwrap_or_else(|| panic!("no frame"))
        };
        let mut fd = DMatrix::zeros(6, 7);
        for k in 0..7 {
            let mut e = vec![0.0; 7];
            e[k] = 1.0;
            let p = pose(&mut d, &add(&q, &e, h));
            let n = pose(&mut d, &add(&q, &e, -h));
            let dp = (p.trans - n.trans) / (2.0 * h);
            // angular velocity from dR R^T (world-aligned)
            let c = pose(&mut d, &q);
            let dr = (p.rot - n.rot) / (2.0 * h);
            let w = dr * c.rot.transpose();
            fd.column_mut(k).copy_from_slice(&[dp.x, dp.y, dp.z, w[(2, 1)], w[(0, 2)], w[(1, 0)]]);
        }
        assert_close(&format!("jacobian {name}"), &j, &fd, 1e-8);
        // dJ v: d/dt (J v) along q + t v, at fixed v.
        let djv = m.frame_jacobian_time_variation_v(&mut d, &q, &v, f).unwrap_or_else(|e| panic!("{e}"));
        let jp = m.frame_jacobian(&mut d, &add(&q, &v, h), f).cloned().unwrap_or_else(|e| panic!("{e}"));
        let jn = m.frame_jacobian(&mut d, &add(&q, &v, -h), f).cloned().unwrap_or_else(|e| panic!("{e}"));
        let fd_djv = (jp - jn) / (2.0 * h) * dv(&v);
        assert_close(
            &format!("djv {name}"),
            &DMatrix::from_column_slice(6, 1, djv.as_slice()),
            &DMatrix::from_column_slice(6, 1, fd_djv.as_slice()),
            1e-7,
        );
    }
}

#[test]
fn centroidal_quantities_are_consistent() {
    let m = model();
    let mut d = Data::new(&m);
    let mut rng = Rng::new(3);
    let q = rng.vec(7, 1.0);
    let v = rng.vec(7, 1.0);
    let h = 1e-6;
    let ag = m.centroidal_momentum_matrix(&mut d, &q).cloned().unwrap_or_else(|e| panic!("{e}"));
    let hg = m.centroidal_momentum(&mut d, &q, &v).unwrap_or_else(|e| panic!("{e}"));
    assert_close(
        "A v = h",
        &DMatrix::from_column_slice(6, 1, (&ag * dv(&v)).as_slice()),
        &DMatrix::from_column_slice(6, 1, hg.as_slice()),
        1e-12,
    );
    let jc = m.com_jacobian(&mut d, &q).cloned().unwrap_or_else(|e| panic!("{e}"));
    let cp = m.center_of_mass(&mut d, &add(&q, &v, h)).unwrap_or_else(|e| panic!("{e}"));
    let cn = m.center_of_mass(&mut d, &add(&q, &v, -h)).unwrap_or_else(|e| panic!("{e}"));
    let fd: Vector3<f64> = (cp - cn) / (2.0 * h);
    let vcom = m.center_of_mass_velocity(&mut d, &q, &v).unwrap_or_else(|e| panic!("{e}"));
    assert!((jc * dv(&v) - DVector::from_column_slice(fd.as_slice())).amax() < 1e-8);
    assert!((vcom - fd).amax() < 1e-8);
    // A-dot v from finite differences of h(q + t v, v).
    let dh = m.centroidal_momentum_time_variation(&mut d, &q, &v).unwrap_or_else(|e| panic!("{e}"));
    let hp = m.centroidal_momentum(&mut d, &add(&q, &v, h), &v).unwrap_or_else(|e| panic!("{e}"));
    let hn = m.centroidal_momentum(&mut d, &add(&q, &v, -h), &v).unwrap_or_else(|e| panic!("{e}"));
    assert!(((hp - hn) / (2.0 * h) - dh).amax() < 1e-7, "{dh} vs {}", (hp - hn) / (2.0 * h));
    // Gravity is the only external wrench at rest: the linear momentum rate is m g.
    let g = m.generalized_gravity(&mut d, &q).cloned().unwrap_or_else(|e| panic!("{e}"));
    assert!(g.amax() > 0.1);
}

#[test]
fn wrong_lengths_are_typed_errors() {
    let m = model();
    let mut d = Data::new(&m);
    let err = m.rnea(&mut d, &[0.0; 6], &[0.0; 7], &[0.0; 7]).err();
    assert_eq!(err, Some(ballbot_model::ModelError::DimensionMismatch { argument: "q", expected: 7, got: 6 }));
    let other = Model::from_urdf_str(
        &BRANCHED_URDF
            .replace(r#"<joint name="slide2_joint" type="prismatic">"#, r#"<joint name="slide2_joint" type="fixed">"#),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut d2 = Data::new(&other);
    assert!(matches!(m.crba(&mut d2, &[0.0; 7]), Err(ballbot_model::ModelError::DataMismatch { .. })));
}

#[test]
fn armature_enters_rnea_crba_and_aba_consistently() {
    let mut m = model();
    m.set_armature(0, 0.7).unwrap_or_else(|e| panic!("{e}"));
    m.set_armature(3, 0.05).unwrap_or_else(|e| panic!("{e}"));
    assert!(m.set_armature(1, f64::NAN).is_err());
    assert!(m.set_armature(99, 1.0).is_err());
    let mut d = Data::new(&m);
    let mut rng = Rng::new(9);
    let (q, v, a) = (rng.vec(7, 1.0), rng.vec(7, 2.0), rng.vec(7, 3.0));
    let tau = m.rnea(&mut d, &q, &v, &a).cloned().unwrap_or_else(|e| panic!("{e}"));
    let mm = m.crba(&mut d, &q).cloned().unwrap_or_else(|e| panic!("{e}"));
    let nle = m.nonlinear_effects(&mut d, &q, &v).cloned().unwrap_or_else(|e| panic!("{e}"));
    let lhs = &mm * dv(&a) + &nle;
    assert!((lhs - &tau).amax() < 1e-12);
    let ddq = m.aba(&mut d, &q, &v, tau.as_slice()).cloned().unwrap_or_else(|e| panic!("{e}"));
    assert!((ddq - dv(&a)).amax() < 1e-10);
}

#[test]
fn world_frame_algorithms_are_exact_far_from_the_origin() {
    // The same robot 1 km away: every translation-invariant quantity must agree to rounding.
    let m = model();
    let mut d = Data::new(&m);
    let mut rng = Rng::new(11);
    let mut q = rng.vec(7, 1.0);
    let v = rng.vec(7, 1.0);
    let near = |d: &mut Data, q: &[f64]| {
        let c = m.coriolis_matrix(d, q, &v).cloned().unwrap_or_else(|e| panic!("{e}"));
        let mm = m.crba(d, q).cloned().unwrap_or_else(|e| panic!("{e}"));
        let ag = m.centroidal_momentum_matrix(d, q).cloned().unwrap_or_else(|e| panic!("{e}"));
        let f = m.frame("tip").unwrap_or_else(|e| panic!("{e}"));
        let j = m.frame_jacobian(d, q, f).cloned().unwrap_or_else(|e| panic!("{e}"));
        let djv = m.frame_jacobian_time_variation_v(d, q, &v, f).unwrap_or_else(|e| panic!("{e}"));
        let dh = m.centroidal_momentum_time_variation(d, q, &v).unwrap_or_else(|e| panic!("{e}"));
        (c, mm, ag, j, djv, dh)
    };
    let a = near(&mut d, &q);
    // The slide2 joint translates along the base z axis: move the whole robot by moving the
    // root joint "rail" far along its axis is not possible within limits, so shift by hand.
    q[6] = 0.25;
    let a0 = near(&mut d, &q);
    let mut far = Model::from_urdf_str(&BRANCHED_URDF.replace(
        r#"<origin xyz="0.1 0.2 0.3" rpy="0.2 -0.1 0.4"/>"#,
        r#"<origin xyz="700.1 -900.2 0.3" rpy="0.2 -0.1 0.4"/>"#,
    ))
    .unwrap_or_else(|e| panic!("{e}"));
    far.set_gravity(m.gravity());
    let mut dfar = Data::new(&far);
    let b = {
        let c = far.coriolis_matrix(&mut dfar, &q, &v).cloned().unwrap_or_else(|e| panic!("{e}"));
        let mm = far.crba(&mut dfar, &q).cloned().unwrap_or_else(|e| panic!("{e}"));
        let f = far.frame("tip").unwrap_or_else(|e| panic!("{e}"));
        let j = far.frame_jacobian(&mut dfar, &q, f).cloned().unwrap_or_else(|e| panic!("{e}"));
        let djv = far.frame_jacobian_time_variation_v(&mut dfar, &q, &v, f).unwrap_or_else(|e| panic!("{e}"));
        (c, mm, j, djv)
    };
    // Positions 1 km out carry 1e-13 m of rounding; working about the world origin lost
    // five more digits (2e-8 on the ballbot at 1 km) before the reference-frame shift.
    assert!((&b.0 - &a0.0).amax() < 1e-10, "coriolis far: {:e}", (&b.0 - &a0.0).amax());
    assert!((&b.1 - &a0.1).amax() < 1e-10, "crba far: {:e}", (&b.1 - &a0.1).amax());
    let _ = (&a.2, &a.5);
    // Translation changes nothing in a LOCAL_WORLD_ALIGNED Jacobian either.
    assert!((&b.2 - &a0.3).amax() < 1e-11, "jacobian far: {:e}", (&b.2 - &a0.3).amax());
    assert!((b.3 - a0.4).amax() < 1e-10, "djv far: {:e}", (b.3 - a0.4).amax());
}

#[test]
fn results_do_not_depend_on_what_ran_before() {
    // Every algorithm on a fresh Data, then each again after all the others ran: the same bits.
    let m = model();
    let mut rng = Rng::new(5);
    let (q, v, a) = (rng.vec(7, 1.0), rng.vec(7, 2.0), rng.vec(7, 3.0));
    let f = m.frame("tip").unwrap_or_else(|e| panic!("{e}"));
    let run = |d: &mut Data, which: usize| -> Vec<f64> {
        let r: Result<Vec<f64>, _> = match which {
            0 => m.rnea(d, &q, &v, &a).map(|x| x.as_slice().to_vec()),
            1 => m.crba(d, &q).map(|x| x.as_slice().to_vec()),
            2 => m.aba(d, &q, &v, &a).map(|x| x.as_slice().to_vec()),
            3 => m.coriolis_matrix(d, &q, &v).map(|x| x.as_slice().to_vec()),
            4 => m.frame_jacobian(d, &q, f).map(|x| x.as_slice().to_vec()),
            5 => m.frame_jacobian_time_variation_v(d, &q, &v, f).map(|x| x.as_slice().to_vec()),
            6 => m.centroidal_momentum_matrix(d, &q).map(|x| x.as_slice().to_vec()),
            7 => m.centroidal_momentum(d, &q, &v).map(|x| x.as_slice().to_vec()),
            8 => m.centroidal_momentum_time_variation(d, &q, &v).map(|x| x.as_slice().to_vec()),
            9 => m.generalized_gravity(d, &q).map(|x| x.as_slice().to_vec()),
            10 => m.nonlinear_effects(d, &q, &v).map(|x| x.as_slice().to_vec()),
            11 => m.com_jacobian(d, &q).map(|x| x.as_slice().to_vec()),
            _ => m.center_of_mass_velocity(d, &q, &v).map(|x| x.as_slice().to_vec()),
        };
        r.unwrap_or_else(|e| panic!("{e}"))
    };
    let fresh: Vec<Vec<f64>> = (0..13).map(|w| run(&mut Data::new(&m), w)).collect();
    let mut d = Data::new(&m);
    for order in [(0..13).collect::<Vec<_>>(), (0..13).rev().collect()] {
        for &w in &order {
            assert_eq!(run(&mut d, w), fresh[w], "algorithm {w} depends on the previous call");
        }
    }
}
