//! The whole-body planning experiments of 6.4 (SPEC.md §6) as scenarios: offline plans
//! solved by the SQP of crates/plan and executed in the simulator through the balancing
//! cascade and the arm joint impedance, with sensor noise on.

use ballbot::scenario::{run, Metrics, RunOptions};

#[path = "common/metrics.rs"]
mod metrics;
use metrics::{fell, metrics, num};

/// Balance kept: no fall, and the robot at rest at the end (momentum near zero).
fn assert_balanced(name: &str, m: &Metrics) {
    assert!(!fell(m), "{name} fell");
    assert!(
        num(m, "final_linear_momentum_per_kg") < 0.05,
        "{name}: final COM speed {}",
        num(m, "final_linear_momentum_per_kg")
    );
    assert!(
        num(m, "final_angular_momentum") < 2.0,
        "{name}: final angular momentum {}",
        num(m, "final_angular_momentum")
    );
}

fn report(name: &str, m: &Metrics) {
    println!(
        "{name}: plan {:.2} s in {} SQP iterations, MPC p50 {:.1} ms p99 {:.1} ms ({} failures), plan error {:.4} m, final error {:.4} m, lean max {:.1} deg (plan {:.1}), left arm max {:.3} rad (plan {:.3})",
        num(m, "plan_solve_s"),
        num(m, "plan_iterations"),
        num(m, "mpc_solve_p50_ms"),
        num(m, "mpc_solve_p99_ms"),
        num(m, "mpc_failures"),
        num(m, "plan_target_error_m"),
        num(m, "target_error_final_m"),
        num(m, "lean_max_deg"),
        num(m, "plan_lean_max_deg"),
        num(m, "left_arm_max_rad"),
        num(m, "plan_left_arm_max_rad")
    );
}

#[test]
fn wb_single_ee_free_arm_swings_or_body_leans() {
    let free = metrics("wb-single-ee", &[]);
    let held = metrics("wb-single-ee", &["left_arm_weight=1000"]);
    report("wb-single-ee (left arm free)", &free);
    report("wb-single-ee (left arm held)", &held);
    for (name, m) in [("free", &free), ("held", &held)] {
        // The plan's model carries the 5 kg in each hand once, as the simulated robot does.
        assert!(
            (num(m, "plan_mass_kg") - num(m, "robot_mass_kg")).abs() < 1e-9,
            "{name}: plan {} kg, robot {} kg",
            num(m, "plan_mass_kg"),
            num(m, "robot_mass_kg")
        );
        assert_balanced(name, m);
        assert!(num(m, "plan_target_error_m") < 0.01, "{name}: plan error {}", num(m, "plan_target_error_m"));
        assert!(num(m, "target_error_final_m") < 0.08, "{name}: final error {}", num(m, "target_error_final_m"));
    }
    // Fig. 6.4: with a low weight the free left arm swings to balance; Fig. 6.6: with a
    // high weight it stays at its zero configuration and the body leans more instead.
    assert!(num(&free, "plan_left_arm_max_rad") > 0.2);
    assert!(num(&held, "plan_left_arm_max_rad") < 0.02);
    // In the simulator the held arm is pushed off its zero by the body's motion through the
    // joint impedance; it moves far less than the free arm.
    assert!(num(&held, "left_arm_max_rad") < 0.5 * num(&free, "left_arm_max_rad"));
    assert!(num(&held, "plan_lean_max_deg") > num(&free, "plan_lean_max_deg"));
}

#[test]
fn wb_dual_ee_reaches_both_targets_and_momentum_returns_to_zero() {
    let m = metrics("wb-dual-ee", &[]);
    report("wb-dual-ee", &m);
    assert_balanced("wb-dual-ee", &m);
    assert_eq!(num(&m, "mpc_failures"), 0.0);
    assert!(num(&m, "mpc_steps") >= 39.0);
    assert!(num(&m, "plan_target_error_m") < 0.01);
    assert!(num(&m, "target_error_final_m") < 0.05);
}

#[test]
fn wb_base_reaches_one_one_by_leaning() {
    let m = metrics("wb-base", &[]);
    report("wb-base", &m);
    assert_balanced("wb-base", &m);
    assert!(num(&m, "target_error_final_m") < 0.05, "{}", num(&m, "target_error_final_m"));
    // The ball is driven by leaning into the motion (Fig. 6.10).
    assert!(num(&m, "plan_lean_max_deg") > 3.0);
}

/// 6.4.2.3: "minimal arm motion is used". The cost 6.8 leaves the arm configurations free:
/// at the thesis's weights its optimum drifts the arms up to 0.79 rad while the ball rolls,
/// for 0.4% of the cost, and ends with them raised. wb-base therefore holds the arms with a
/// posture weight (beyond 6.8); the ablation at zero weight is the drift.
#[test]
fn wb_base_barely_moves_the_arms() {
    let held = metrics("wb-base", &[]);
    let free = metrics("wb-base", &["arm_posture_weight=0"]);
    println!(
        "wb-base: arms up to {:.3} rad (plan {:.3}); without the posture weight {:.3} rad (plan {:.3})",
        num(&held, "arm_max_rad"),
        num(&held, "plan_arm_max_rad"),
        num(&free, "arm_max_rad"),
        num(&free, "plan_arm_max_rad")
    );
    assert!(num(&held, "plan_arm_max_rad") < 0.2, "{}", num(&held, "plan_arm_max_rad"));
    assert!(num(&held, "arm_max_rad") < 0.2, "{}", num(&held, "arm_max_rad"));
    assert!(num(&free, "plan_arm_max_rad") > 0.5, "{}", num(&free, "plan_arm_max_rad"));
    assert_balanced("wb-base without the posture weight", &free);
    assert!(num(&free, "target_error_final_m") < 0.05);
}

#[test]
fn wb_near_ee_reaches_within_the_thesis_error() {
    let m = metrics("wb-near-ee", &[]);
    report("wb-near-ee", &m);
    assert_balanced("wb-near-ee", &m);
    // Hardware: < 0.01 m in x-y, < 0.07 m in z.
    assert!(num(&m, "target_error_final_m") < 0.05);
    // The left arm is held by its acceleration weight (Fig. 6.12).
    assert!(num(&m, "plan_left_arm_max_rad") < 0.02);
    // Within the arm's reach, "without navigating": the ball stays near its start.
    assert!(num(&m, "ball_final_x_m").hypot(num(&m, "ball_final_y_m")) < 0.15);
}

/// 6.4.3.2: beyond reach, the robot rolls diagonally toward the target and "the right arm has
/// to cross the mid-plane of the robot". The cost 6.8 leaves the yaw free, and without the
/// heading weight (beyond 6.8, the ablation) the optimum turns the body instead, so that the
/// right shoulder faces the target and the arm stays on its side.
#[test]
fn wb_far_ee_rolls_diagonally_and_the_right_arm_crosses_the_mid_plane() {
    let m = metrics("wb-far-ee", &[]);
    let free = metrics("wb-far-ee", &["heading_weight=0"]);
    report("wb-far-ee", &m);
    let shape = |name: &str, m: &Metrics| {
        println!(
            "wb-far-ee ({name}): ball ends at {:.3}, {:.3} m; yaw up to {:.1} deg; the planned right hand up to {:.3} m left of the mid-plane, the hands at least {:.3} m from the body's axis",
            num(m, "ball_final_x_m"),
            num(m, "ball_final_y_m"),
            num(m, "plan_yaw_max_deg"),
            num(m, "plan_right_hand_crossing_m"),
            num(m, "plan_hand_body_distance_min_m")
        )
    };
    shape("heading held", &m);
    shape("heading free", &free);
    assert_balanced("wb-far-ee", &m);
    assert!(num(&m, "plan_target_error_m") < 0.05);
    assert!(num(&m, "target_error_final_m") < 0.08);
    // Diagonally toward the target.
    assert!(
        num(&m, "ball_final_x_m") > 0.6 && num(&m, "ball_final_y_m") > 0.6,
        "ball at {} {}",
        num(&m, "ball_final_x_m"),
        num(&m, "ball_final_y_m")
    );
    // The body keeps facing forward, and while the robot rolls the right hand crosses to the
    // left of the mid-plane, outside the body's 0.184 m cylinder.
    assert!(num(&m, "plan_yaw_max_deg") < 20.0);
    assert!(num(&m, "plan_right_hand_crossing_m") > 0.05, "{}", num(&m, "plan_right_hand_crossing_m"));
    assert!(num(&m, "plan_hand_body_distance_min_m") > 0.184);
    // The ablation reaches the target too, but by turning the body.
    assert!(num(&free, "plan_target_error_m") < 0.05);
    assert!(num(&free, "plan_yaw_max_deg") > 90.0, "{}", num(&free, "plan_yaw_max_deg"));
    assert!(num(&free, "plan_right_hand_crossing_m") < 0.0);
}

#[test]
fn offline_plan_without_the_mpc_also_reaches_and_balances() {
    let m = metrics("wb-base", &["mpc=false"]);
    assert_balanced("wb-base open loop", &m);
    assert!(num(&m, "target_error_final_m") < 0.05);
    assert!(num(&m, "mpc_solve_p50_ms").is_nan());
}

/// 6.3.2 feeds the MPC's output to the balancing cascade, which closes the base loop at
/// 500 Hz: each MPC step starts from its own predicted base (ball, lean, yaw) and velocities,
/// with the arm joints measured. That start is only sound while the cascade keeps the real
/// base near the prediction; started from the measured base instead (the ablation
/// `mpc_measured_base=true`) the loop loses balance on wb-base, the most dynamic task.
#[test]
fn wb_base_mpc_starts_from_its_own_prediction_which_the_cascade_tracks() {
    let m = metrics("wb-base", &[]);
    println!(
        "wb-base: measured base within {:.3} m and {:.2} deg of the MPC's predicted start",
        num(&m, "mpc_ball_gap_max_m"),
        num(&m, "mpc_lean_gap_max_deg")
    );
    assert!(!fell(&m));
    assert!(num(&m, "mpc_ball_gap_max_m") < 0.1, "{}", num(&m, "mpc_ball_gap_max_m"));
    assert!(num(&m, "mpc_lean_gap_max_deg") < 5.0, "{}", num(&m, "mpc_lean_gap_max_deg"));
    let ablation = metrics("wb-base", &["mpc_measured_base=true"]);
    println!(
        "wb-base from the measured base: lean max {:.1} deg, fell {}",
        num(&ablation, "lean_max_deg"),
        fell(&ablation)
    );
    assert!(
        fell(&ablation),
        "from the measured base the 0.1 s centroidal model (no ball inertia or drive) does not hold the simulated base"
    );
}

#[test]
fn wb_near_ee_is_deterministic() {
    let o = RunOptions::default();
    let a = run("wb-near-ee", &["duration_s=4".to_string()], &o).unwrap();
    let b = run("wb-near-ee", &["duration_s=4".to_string()], &o).unwrap();
    assert_eq!(a.series.data, b.series.data);
}
