//! The shipped robots against the thesis's numbers (SPEC.md §3, robots/README.md).

mod common;

use ballbot_model::{Data, Inertia, Model};
use nalgebra::{Matrix3, Vector3};

fn urdf(name: &str) -> String {
    let path = common::repo_root().join("robots").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn link_mass(robot: &urdf_rs::Robot, link: &str) -> f64 {
    robot
        .links
        .iter()
        .find(|l| l.name == link)
        .map(|l| l.inertial.mass.value)
        .unwrap_or_else(|| panic!("no link {link}"))
}

#[test]
fn each_7dof_arm_weighs_12_9_kg_and_the_hand_1_2_kg() {
    let robot = urdf_rs::read_from_string(&urdf("cmu_ballbot_7dof.urdf")).unwrap_or_else(|e| panic!("{e}"));
    for side in ["left", "right"] {
        let arm: f64 = (1..=7).map(|k| link_mass(&robot, &format!("{side}_link{k}"))).sum();
        assert!((arm - 12.9).abs() < 1e-9, "{side} arm weighs {arm} kg");
        assert!((link_mass(&robot, &format!("{side}_hand")) - 1.2).abs() < 1e-12);
    }
    let m = Model::from_urdf_str(&urdf("cmu_ballbot_7dof.urdf")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m.nv(), 19);
    assert_eq!(m.joint_names()[..5], ["ball_x", "ball_y", "lean_x", "lean_y", "yaw"],);
}

/// Eq. 3.11 corrected (SPEC.md §5): the lean back that puts the COM over the ball,
/// `atan2(horizontal offset, height)`.
fn eq_3_11(m_body: f64, l_com: f64, l_joint: f64, l_arm: f64, m_load: f64, alpha: f64) -> f64 {
    (l_arm * m_load * alpha.sin()).atan2(m_body * l_com + m_load * (l_joint - l_arm * alpha.cos()))
}

#[test]
fn table_3_1_gives_the_measured_6_2_deg_for_15_kg_at_90_deg() {
    // Table 3.1 read back from the 2-DOF URDF.
    let text = urdf("cmu_ballbot_2dof.urdf");
    let mut m = Model::from_urdf_str(&text).unwrap_or_else(|e| panic!("{e}"));
    let body = m.joint_index("yaw").map(|k| k + 1).unwrap_or_else(|| panic!("no yaw"));
    let body_inertia = *m.body_inertia(body).unwrap_or_else(|| panic!("no body"));
    let mut d = Data::new(&m);
    let mut q = vec![0.0; m.nv()];
    m.forward_kinematics(&mut d, &q).unwrap_or_else(|e| panic!("{e}"));
    let pos = |d: &Data, m: &Model, name: &str| {
        d.frame_placement(m.frame(name).unwrap_or_else(|e| panic!("{e}")))
            .map(|x| x.trans)
            .unwrap_or_else(|| panic!("{name}"))
    };
    let centre = pos(&d, &m, "lean_x");
    let shoulder = pos(&d, &m, "left_j1");
    let hand = pos(&d, &m, "ee_left");
    let (m_body, l_com) = (body_inertia.mass, body_inertia.com.z);
    let l_joint = shoulder.z - centre.z;
    let l_arm = (hand - shoulder).norm();
    assert!((m_body - 81.65).abs() < 1e-9 && (l_com - 0.71).abs() < 1e-9, "body {m_body} kg at {l_com} m");
    assert!((l_joint - 1.3).abs() < 1e-9 && (l_arm - 0.56).abs() < 1e-9, "shoulder {l_joint} m, arm {l_arm} m");
    let alpha = std::f64::consts::FRAC_PI_2;
    let closed = eq_3_11(m_body, l_com, l_joint, l_arm, 15.0, alpha).to_degrees();
    println!("eq. 3.11 with Table 3.1: {closed:.3} deg (thesis: 6.2 deg measured)");
    assert!((closed - 6.2).abs() < 0.05);

    // The same from the model's 3D COM: massless arms as the thesis assumes, 7.5 kg at each
    // hand, arms at alpha = 90 deg; lean back until the COM is over the ball.
    for k in ["left_j1", "left_j2", "right_j1", "right_j2"] {
        let b = m.joint_index(k).map(|i| i + 1).unwrap_or_else(|| panic!("{k}"));
        m.set_body_inertia(b, Inertia::ZERO).unwrap_or_else(|e| panic!("{e}"));
    }
    for (side, joint) in [("ee_left", "left_j2"), ("ee_right", "right_j2")] {
        let f = &m.frames()[m.frame(side).unwrap_or_else(|e| panic!("{e}"))];
        let b = m.joint_index(joint).map(|i| i + 1).unwrap_or_else(|| panic!("{joint}"));
        assert_eq!(f.body, b);
        let load = f.placement.act_inertia(&Inertia::new(7.5, Vector3::zeros(), Matrix3::zeros()));
        m.set_body_inertia(b, load).unwrap_or_else(|e| panic!("{e}"));
    }
    let mut d = Data::new(&m);
    for k in ["left_j1", "right_j1"] {
        q[m.joint_index(k).unwrap_or(0)] = alpha;
    }
    let lean_x = m.joint_index("lean_x").unwrap_or(0);
    let mut lean = 0.0;
    for _ in 0..50 {
        q[lean_x] = lean;
        let c = m.center_of_mass(&mut d, &q).unwrap_or_else(|e| panic!("{e}"));
        let rel = c - centre;
        lean -= rel.x.atan2(rel.z);
    }
    q[lean_x] = lean;
    let c = m.center_of_mass(&mut d, &q).unwrap_or_else(|e| panic!("{e}"));
    assert!((c.x - centre.x).abs() < 1e-12, "COM not over the ball");
    println!("model COM-lean: {:.6} deg back", -lean.to_degrees());
    assert!((-lean.to_degrees() - closed).abs() < 1e-6);
}
