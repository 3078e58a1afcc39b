//! The manipulation experiments of 4.6.1 and ch. 5 (SPEC.md §6) run as scenarios on the
//! simulator with sensor noise and joint friction on, each against its thesis figure. Figures
//! the simulation does not reach are `#[ignore]`d with the measured number and the reason.

use ballbot::scenario::{run, Metric, Metrics, RunOptions, CATALOG};

#[path = "common/metrics.rs"]
mod metrics;
use metrics::{fell, metrics, num};

fn hand(name: &str, m: &Metrics) {
    println!(
        "{name}: hand error max {:.4} m / {:.4} rad, final {:.4} m / {:.4} rad; ball max {:.3} m",
        num(m, "ee_pos_error_max_m"),
        num(m, "ee_rot_error_max_rad"),
        num(m, "ee_pos_error_final_m"),
        num(m, "ee_rot_error_final_rad"),
        num(m, "ball_error_max_m")
    );
}

fn weigh(overrides: &[&str]) -> Metrics {
    let m = metrics("wrench-estimate", overrides);
    let est: Vec<f64> = (1..=6).map(|k| num(&m, &format!("mass_{k}_estimate_kg"))).collect();
    println!(
        "wrench-estimate {overrides:?}: estimates {est:.3?} kg; error worst {:.2}%, mean {:.2}%",
        num(&m, "force_error_max_pct"),
        num(&m, "force_error_mean_pct")
    );
    m
}

#[test]
fn wrench_estimate_weighs_six_masses_within_the_thesis_errors_on_frictionless_joints() {
    // Thesis 4.6.1.1: within 11% worst, 6.8% mean (sensor noise and biases on).
    for observer in ["floating_observer=true", "floating_observer=false"] {
        let m = weigh(&["friction=false", observer]);
        assert!(num(&m, "force_error_max_pct") <= 11.0);
        assert!(num(&m, "force_error_mean_pct") <= 6.8);
    }
}

#[test]
fn wrench_estimate_weighs_six_masses_within_the_thesis_errors() {
    // Thesis 4.6.1.1: within 11% worst, 6.8% mean (sensor noise and biases, joint friction on).
    let m = weigh(&[]);
    assert!(num(&m, "force_error_max_pct") <= 11.0);
    assert!(num(&m, "force_error_mean_pct") <= 6.8);
}

#[test]
fn ee_min_jerk_keeps_the_thesis_angular_bound() {
    let m = metrics("ee-min-jerk", &[]);
    hand("ee-min-jerk", &m);
    assert!(!fell(&m));
    // Thesis 5.4.2.1: orientation within 0.1 rad.
    assert!(num(&m, "ee_rot_error_max_rad") <= 0.1);
}

#[test]
fn ee_min_jerk_reaches_the_thesis_final_errors() {
    // Thesis 5.4.2.1: final 0.007 m and 0.0277 rad, with the joints' friction on.
    for seed in 0..3 {
        let s = format!("seed={seed}");
        let m = metrics("ee-min-jerk", &[&s]);
        hand(&format!("ee-min-jerk seed {seed}"), &m);
        assert!(num(&m, "ee_pos_error_final_m") <= 0.007);
        assert!(num(&m, "ee_rot_error_final_rad") <= 0.0277);
    }
}

#[test]
fn ee_min_jerk_tracks_within_1_cm() {
    // Thesis 5.4.2.1: within 0.01 m through the move, on each seed.
    for seed in 0..3 {
        let s = format!("seed={seed}");
        assert!(num(&metrics("ee-min-jerk", &[&s]), "ee_pos_error_max_m") <= 0.01);
    }
    // Without the torque loop's integral the hand feels the joints' friction: 1 N m Coulomb at
    // the shoulder, 1 / (1 + K_t) of it through eq. 4.1, against the Table 5.1 500 N/m. It lags
    // through the move; where it comes to rest depends on where stiction holds the joints.
    let proportional = metrics("ee-min-jerk", &["torque_integral=0"]);
    hand("ee-min-jerk, eq. 4.1 torque feedback alone", &proportional);
    assert!(num(&proportional, "ee_pos_error_max_m") > 0.01);
}

#[test]
fn ee_min_jerk_without_friction_tracks_within_1_cm() {
    let m = metrics("ee-min-jerk", &["friction=false"]);
    hand("ee-min-jerk (no friction)", &m);
    assert!(num(&m, "ee_pos_error_max_m") <= 0.01);
    // Thesis 5.4.2.1: final 0.007 m and 0.0277 rad.
    assert!(num(&m, "ee_pos_error_final_m") <= 0.007);
    assert!(num(&m, "ee_rot_error_final_rad") <= 0.0277);
}

fn flag(m: &Metrics, key: &str) -> bool {
    matches!(m.get(key), Some(Metric::Flag(true)))
}

#[test]
fn posture_under_push_holds_orientation_and_the_yaw_phase_within_the_thesis_figures() {
    let m = metrics("posture-under-push", &[]);
    hand("posture-under-push", &m);
    println!(
        "posture-under-push: rot x/y max {:.4} rad; yaw phase {:.4} m / {:.4} rad",
        num(&m, "ee_rot_error_xy_max_rad"),
        num(&m, "ee_pos_error_yaw_max_m"),
        num(&m, "ee_rot_error_yaw_max_rad")
    );
    assert!(!fell(&m));
    // The pushes move the ball +-0.2 m as in Fig. 5.8 (a).
    assert!((num(&m, "ball_error_max_m") - 0.2).abs() <= 0.03);
    // Thesis 5.4.2.2: +-4 deg about x and y; within 0.1 m while yawed +-30 deg.
    assert!(num(&m, "ee_rot_error_xy_max_rad") <= 4f64.to_radians());
    assert!(num(&m, "ee_pos_error_yaw_max_m") <= 0.1);
}

#[test]
fn posture_under_push_holds_the_hands_within_5_cm() {
    let m = metrics("posture-under-push", &[]);
    println!(
        "posture-under-push: hand error max {:.4} m, targets at most {:.3} reaches from the shoulders",
        num(&m, "ee_pos_error_max_m"),
        num(&m, "ee_target_reach_max")
    );
    // Thesis 5.4.2.2: within 0.05 m while the pushes move the ball +-0.2 m; the held targets
    // stay within the arms' reach of the moving shoulders.
    assert!(num(&m, "ee_target_reach_max") < 1.0);
    assert!(num(&m, "ee_pos_error_max_m") <= 0.05);
    // Held 0.09 m farther forward (the objects' pose), the -x push carries the targets beyond the
    // reach, and no control law holds a hand there.
    let far = metrics("posture-under-push", &["shoulder_flexion_rad=0", "elbow_rad=1.8"]);
    println!(
        "posture-under-push, hands 0.52 m out: hand error max {:.4} m, targets at most {:.3} reaches",
        num(&far, "ee_pos_error_max_m"),
        num(&far, "ee_target_reach_max")
    );
    assert!(num(&far, "ee_target_reach_max") > 1.0);
    assert!(num(&far, "ee_pos_error_max_m") > 0.05);
}

#[test]
fn wine_glass_neither_slides_nor_tips_while_pushed() {
    let m = metrics("wine-glass", &[]);
    hand("wine-glass", &m);
    println!(
        "wine-glass: contact force ratio {:.3} (limit {:.3}), apparent tilt {:.1} deg",
        num(&m, "glass_force_ratio_max"),
        num(&m, "glass_force_ratio_limit"),
        num(&m, "glass_tilt_max_deg")
    );
    assert!(!fell(&m));
    assert!(num(&m, "ball_error_max_m") >= 0.15, "the pushes must move the robot");
    assert!(flag(&m, "glass_stayed"));
    // The check is live: four times the push (the ball runs 0.8 m) makes the glass slide.
    let hard = metrics("wine-glass", &["push_n=160"]);
    println!("wine-glass at 160 N: ratio {:.3}", num(&hard, "glass_force_ratio_max"));
    assert!(!flag(&hard, "glass_stayed"));
}

#[test]
fn cup_circle_tracks_the_circle_with_the_cup_upright() {
    let m = metrics("cup-circle", &[]);
    hand("cup-circle", &m);
    println!(
        "cup-circle: radius error {:.4} m, cup tilt {:.1} deg",
        num(&m, "circle_radius_error_max_m"),
        num(&m, "cup_tilt_max_deg")
    );
    assert!(!fell(&m));
    assert!(num(&m, "circle_radius_error_max_m") <= 0.02);
    assert!(num(&m, "ee_rot_error_max_rad") <= 0.05);
    assert!(flag(&m, "cup_stayed"));
}

#[test]
fn box_pick_squeezes_lifts_and_holds_the_box_while_balancing() {
    let m = metrics("box-pick", &[]);
    hand("box-pick", &m);
    println!(
        "box-pick: lifted {:.3} m, squeeze {:.1} N (min while lifted {:.1} N, estimated {:.1} N)",
        num(&m, "box_lift_m"),
        num(&m, "squeeze_force_max_n"),
        num(&m, "squeeze_force_min_lifted_n"),
        num(&m, "squeeze_force_estimated_n")
    );
    assert!(!fell(&m));
    assert!(flag(&m, "box_held"));
    // Lifted by at least 80% of the 0.15 m (the hands sag under the box by weight / stiffness).
    assert!(num(&m, "box_lift_m") >= 0.12);
    // The wrench observer feels the squeeze it applies.
    let (est, true_min) = (num(&m, "squeeze_force_estimated_n"), num(&m, "squeeze_force_min_lifted_n"));
    assert!((est - true_min).abs() <= 0.1 * true_min);
    // And weighs the box from both hands' wrenches (eq. 4.21) for the COM-lean.
    println!("box-pick: mass estimate {:.3} kg (true {:.1})", num(&m, "mass_estimate_kg"), num(&m, "mass_true_kg"));
    assert!((num(&m, "mass_estimate_kg") - num(&m, "mass_true_kg")).abs() <= 0.1 * num(&m, "mass_true_kg"));
}

#[test]
fn dumbbell_lift_stays_well_below_the_actuator_limits_and_tracks_the_motion() {
    let m = metrics("dumbbell-lift", &[]);
    println!(
        "dumbbell-lift: peak torque {:.3} of the limit (shoulder {:.1} N m, elbow {:.1} N m, wrist {:.1} N m), tracking {:.4} rad",
        num(&m, "arm_torque_peak_ratio"),
        num(&m, "right_shoulder_flexion_torque_peak_nm"),
        num(&m, "right_elbow_torque_peak_nm"),
        num(&m, "right_wrist_flexion_torque_peak_nm"),
        num(&m, "arm_tracking_error_max_rad")
    );
    // Thesis 4.6.1.2: the 6.8 kg lift needs torques well below the Table 4.3 limits; the arm
    // follows the motion (Fig. 4.21).
    assert!(num(&m, "arm_torque_peak_ratio") <= 0.9);
    assert!(num(&m, "arm_tracking_error_max_rad") <= 0.05);
    // The shoulder carries the load at full extension: the lift is real.
    assert!(num(&m, "right_shoulder_flexion_torque_peak_nm") >= 6.8 * 9.81 * 0.7);
}

#[test]
fn box_pick_legs_lifts_the_box_with_both_arms_without_squashing_it() {
    let m = metrics("box-pick-legs", &[]);
    println!(
        "box-pick-legs: lifted {:.3} m, squeeze max {:.1} N (min while lifted {:.1} N)",
        num(&m, "box_lift_m"),
        num(&m, "squeeze_force_max_n"),
        num(&m, "squeeze_force_min_lifted_n")
    );
    // Thesis 4.6.1.3: both arms pick the box up (Fig. 4.23) ...
    assert!(flag(&m, "box_held"));
    assert!(num(&m, "box_lift_m") >= 0.8 * 0.15);
    // ... and their compliance keeps it from being squashed: the squeeze stays under a tenth
    // of what rigid hands closing 0.1 m inside its 3000 N/m sides would press (300 N).
    assert!(num(&m, "squeeze_force_max_n") <= 0.1 * 3000.0 * 0.1);
    assert!(num(&m, "squeeze_force_min_lifted_n") > 0.0);
}

#[test]
fn the_hand_error_series_is_recorded_for_the_plot_and_matches_the_metric() {
    let out = match run("ee-min-jerk", &[], &RunOptions::default()) {
        Ok(out) => out,
        Err(e) => panic!("{e}"),
    };
    let series = out.series.channel("hand_err_right").unwrap_or_else(|| panic!("no hand_err_right channel"));
    let max = series.iter().copied().fold(0.0, f64::max);
    assert_eq!(max, num(&out.metrics, "ee_pos_error_max_m"));
    // Balancing-only scenarios have no hand channels.
    let plain = match run("single-arm-extension", &["duration_s=2".to_string()], &RunOptions::default()) {
        Ok(out) => out,
        Err(e) => panic!("{e}"),
    };
    assert!(plain.series.channel("hand_err_right").is_none());
}

#[test]
fn every_scenario_keeps_the_arm_joints_inside_their_limits_and_without_the_check_one_does_not() {
    // 4.4.1: the safety check holds each arm joint at least 0.04 rad inside its URDF limits
    // (tests/daemon_joint_limits.rs: a joint driven into its 0.1 rad zone rests halfway in).
    for def in &CATALOG {
        let margin = num(&metrics(def.name, &[]), "arm_limit_margin_min_rad");
        println!("{}: arm joints at least {margin:.4} rad inside their limits", def.name);
        assert!(margin >= 0.04, "{}: an arm joint came within {margin} rad of its limit", def.name);
    }
    // Without it, the yaw phase of posture-under-push adducts the shoulders past their stops.
    let off = num(&metrics("posture-under-push", &["safety_check=false"]), "arm_limit_margin_min_rad");
    assert!(off < 0.0, "posture-under-push without the check: {off} rad inside");
}
