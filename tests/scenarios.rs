//! The thesis's balancing experiments (SPEC.md §6) run as scenarios on the simulator with
//! sensor noise on, each against its thesis figure and its COM-lean ablation.
//! Figures the simulation does not reach are `#[ignore]`d with the measured number and the
//! reason; they are listed in the closing note of the balancing issue.

use ballbot::scenario::{run, Metrics, RunOptions};

#[path = "common/metrics.rs"]
mod metrics;
use metrics::{fell, metrics, num};

/// Percentage by which COM-lean reduces the largest ball error.
fn reduction(with: &Metrics, without: &Metrics) -> f64 {
    100.0 * (1.0 - num(with, "ball_error_max_m") / num(without, "ball_error_max_m"))
}

#[test]
fn lift_10kg_2dof_keeps_station_within_the_thesis_figures() {
    let on = metrics("lift-10kg-2dof", &[]);
    let off = metrics("lift-10kg-2dof", &["com_compensation=false"]);
    println!(
        "lift-10kg-2dof: max {:.4} m, steady {:.4} m; without COM-lean {:.4} m; reduction {:.0}%; mass {:.2} kg",
        num(&on, "ball_error_max_m"),
        num(&on, "ball_error_steady_m"),
        num(&off, "ball_error_max_m"),
        reduction(&on, &off),
        num(&on, "mass_estimate_kg")
    );
    assert!(!fell(&on));
    assert!(num(&on, "ball_error_max_m") <= 0.045);
    assert!(num(&on, "ball_error_steady_m") <= 0.02);
    // Thesis: 0.74 m without, 86% less with COM-lean.
    assert!(reduction(&on, &off) >= 86.0);
    assert!((num(&on, "mass_estimate_kg") - 10.0).abs() <= 0.5);
}

/// Largest per-axis ball error of the 2-DOF robot standing still (no payload, arms down) for
/// 25 s, on seed `seed` with `extra` overrides.
fn at_rest(seed: u64, extra: &[&str]) -> f64 {
    let seed = format!("seed={seed}");
    let mut o = vec!["payload_kg=0", "lift_deg=0", "duration_s=25", seed.as_str()];
    o.extend_from_slice(extra);
    let m = metrics("lift-10kg-2dof", &o);
    assert!(!fell(&m));
    num(&m, "ball_error_max_x_m").max(num(&m, "ball_error_max_y_m"))
}

#[test]
fn station_keeping_at_rest_stays_within_1_cm() {
    // Thesis 3.3.1: +-0.01 m when the arms are not in motion or carrying a payload. Standing
    // still, the whole error is the IMU lean bias, which the pure ball PD turns into a station
    // offset; the lean bias of the sensor model is calibrated to this figure.
    let calibrated: Vec<f64> = (0..10).map(|s| at_rest(s, &[])).collect();
    // The bias as a fixed share (0.3 deg) of the VN-100's +-0.5 deg would break it.
    let uncalibrated: Vec<f64> = (0..10).map(|s| at_rest(s, &["lean_bias_deg=0.3"])).collect();
    println!("at rest, seeds 0-9: per-axis max {calibrated:.4?} m; with a 0.3 deg lean bias {uncalibrated:.4?} m");
    assert!(calibrated.iter().all(|&e| e <= 0.01));
    assert!(uncalibrated.iter().filter(|&&e| e > 0.01).count() >= 5);
}

#[test]
fn max_payload_2dof_carries_15_kg_leaning_back_6_2_deg() {
    let on = metrics("max-payload-2dof", &[]);
    println!(
        "max-payload-2dof: lean while carrying {:.3} deg, yaw {:.2} deg, max ball error {:.4} m",
        num(&on, "lean_carry_deg"),
        num(&on, "yaw_final_deg"),
        num(&on, "ball_error_max_m")
    );
    assert!(!fell(&on));
    // 6.2 deg measured in the thesis; our arm tubes (0.5 kg each, massless in eq. 3.11) add 0.1.
    assert!((num(&on, "lean_carry_deg") - 6.2).abs() <= 0.2);
    assert!((num(&on, "yaw_final_deg") - 90.0).abs() <= 1.0);
    assert!((num(&on, "mass_estimate_kg") - 15.0).abs() <= 0.5);
}

#[test]
fn transport_handover_2dof_tracks_the_plan_and_weighs_the_payload() {
    let on = metrics("transport-handover-2dof", &[]);
    let off = metrics("transport-handover-2dof", &["com_compensation=false"]);
    // The static estimate (eq. 3.15) has to be slow: fast, it reads the body's accelerations as
    // load and oscillates with the COM-lean.
    let static_estimate = metrics("transport-handover-2dof", &["payload_dynamics=false", "mass_filter_s=0.15"]);
    println!("transport-handover-2dof: max {:.4} m, after release {:.4} m, mass {:.2} kg; without COM-lean {:.4} m; static 0.15 s estimate {:.4} m after release", num(&on, "ball_error_max_m"), num(&on, "ball_error_after_release_m"), num(&on, "mass_estimate_kg"), num(&off, "ball_error_max_m"), num(&static_estimate, "ball_error_after_release_m"));
    assert!(!fell(&on));
    assert!((num(&on, "mass_estimate_kg") - 10.0).abs() <= 0.5);
    assert!(num(&off, "ball_error_max_m") > 3.0 * num(&on, "ball_error_max_m"));
    assert!(num(&on, "ball_error_after_release_m") < 0.75 * num(&static_estimate, "ball_error_after_release_m"));
}

#[test]
fn transport_handover_2dof_ball_within_2_cm_after_the_release() {
    // The human takes the weight over the thesis's mean hand-off time (5 s, 3.3.2).
    for seed in 0..6 {
        let s = format!("seed={seed}");
        let on = metrics("transport-handover-2dof", &[&s]);
        println!(
            "transport-handover-2dof seed {seed}: {:.4} m after the release",
            num(&on, "ball_error_after_release_m")
        );
        assert!(!fell(&on));
        assert!(num(&on, "ball_error_after_release_m") <= 0.02);
    }
    // Dropped at once, the load leaves the COM 5.7 cm behind the ball, which must pass under
    // it: no controller keeps that within 2 cm. Over 2 s the ball PD cannot move the COM in time.
    let sudden = metrics("transport-handover-2dof", &["release_s=0"]);
    let quick = metrics("transport-handover-2dof", &["release_s=2"]);
    println!(
        "transport-handover-2dof: sudden {:.4} m, over 2 s {:.4} m",
        num(&sudden, "ball_error_after_release_m"),
        num(&quick, "ball_error_after_release_m")
    );
    assert!(!fell(&sudden) && num(&sudden, "ball_error_after_release_m") > 0.057);
}

#[test]
fn lift_yaw_place_2dof_keeps_station_through_lift_yaw_and_set_down() {
    let on = metrics("lift-yaw-place-2dof", &[]);
    let off = metrics("lift-yaw-place-2dof", &["com_compensation=false"]);
    println!(
        "lift-yaw-place-2dof: max {:.4} m, yaw {:.2} deg; without COM-lean {:.4} m",
        num(&on, "ball_error_max_m"),
        num(&on, "yaw_final_deg"),
        num(&off, "ball_error_max_m")
    );
    assert!(!fell(&on));
    assert!(num(&on, "ball_error_max_m") <= 0.045);
    assert!((num(&on, "yaw_final_deg") - 90.0).abs() <= 1.0);
    assert!(reduction(&on, &off) >= 86.0);
}

#[test]
fn single_arm_extension_cuts_the_ball_error_as_the_thesis_reports() {
    let on = metrics("single-arm-extension", &[]);
    let off = metrics("single-arm-extension", &["com_compensation=false"]);
    println!(
        "single-arm-extension: max {:.4} m (steady x {:.4}, y {:.4}); without {:.4} m; reduction {:.0}%",
        num(&on, "ball_error_max_m"),
        num(&on, "ball_error_steady_x_m"),
        num(&on, "ball_error_steady_y_m"),
        num(&off, "ball_error_max_m"),
        reduction(&on, &off)
    );
    assert!(!fell(&on));
    assert!(reduction(&on, &off) >= 87.0);
    assert!(num(&on, "ball_error_steady_x_m") <= 0.15);
    assert!(num(&on, "ball_error_steady_y_m") <= 0.05);
}

#[test]
fn double_arm_flexion_cuts_the_ball_error_as_the_thesis_reports() {
    let on = metrics("double-arm-flexion", &[]);
    let off = metrics("double-arm-flexion", &["com_compensation=false"]);
    println!(
        "double-arm-flexion: max {:.4} m, steady {:.4} m; without {:.4} m; reduction {:.0}%",
        num(&on, "ball_error_max_m"),
        num(&on, "ball_error_steady_m"),
        num(&off, "ball_error_max_m"),
        reduction(&on, &off)
    );
    assert!(!fell(&on));
    assert!(reduction(&on, &off) >= 85.0);
    assert!(num(&on, "ball_error_steady_m") <= 0.15);
}

#[test]
fn choreography_keeps_the_ball_within_5_cm() {
    let on = metrics("choreography", &[]);
    let off = metrics("choreography", &["com_compensation=false"]);
    println!(
        "choreography: ball {:.4} m, lean {:.2} deg; without {:.4} m",
        num(&on, "ball_error_max_m"),
        num(&on, "lean_max_deg"),
        num(&off, "ball_error_max_m")
    );
    assert!(!fell(&on));
    assert!(num(&on, "ball_error_max_m") <= 0.05);
    assert!(num(&off, "ball_error_max_m") > 5.0 * num(&on, "ball_error_max_m"));
    // The lean is what balance needs for the poses: it peaks where the COM-lean phi_m does.
    println!(
        "choreography: lean {:.3} deg, COM-lean {:.3} deg",
        num(&on, "lean_max_deg"),
        num(&on, "com_lean_max_deg")
    );
    assert!((num(&on, "lean_max_deg") - num(&on, "com_lean_max_deg")).abs() <= 0.1);
}

#[test]
fn choreography_leans_at_most_2_deg() {
    // The thesis gives no poses; what its text says of them is that balancing them takes up to
    // 2 deg of lean. The scenario's poses are scaled (`amplitude` 0.45) to that envelope, so
    // the figure checks that the controller leans no further than balance needs, on any seed.
    for seed in 0..4 {
        let s = format!("seed={seed}");
        let on = metrics("choreography", &[&s]);
        println!(
            "choreography seed {seed}: lean {:.3} deg, COM-lean {:.3} deg, ball {:.4} m",
            num(&on, "lean_max_deg"),
            num(&on, "com_lean_max_deg"),
            num(&on, "ball_error_max_m")
        );
        assert!(num(&on, "com_lean_max_deg") <= 2.0);
        assert!(num(&on, "lean_max_deg") <= 2.0);
        assert!(num(&on, "ball_error_max_m") <= 0.05);
    }
    // The poses at full scale need 3 deg, and the lean follows them there too.
    let wide = metrics("choreography", &["amplitude=1"]);
    println!(
        "choreography at amplitude 1: lean {:.3} deg, COM-lean {:.3} deg, ball {:.4} m",
        num(&wide, "lean_max_deg"),
        num(&wide, "com_lean_max_deg"),
        num(&wide, "ball_error_max_m")
    );
    assert!(num(&wide, "com_lean_max_deg") > 2.5);
    assert!((num(&wide, "lean_max_deg") - num(&wide, "com_lean_max_deg")).abs() <= 0.1);
    assert!(num(&wide, "ball_error_max_m") <= 0.05);
}

#[test]
fn lift_increasing_payload_balances_15_and_21_kg_on_the_forearms() {
    let on = metrics("lift-increasing-payload", &[]);
    let off = metrics("lift-increasing-payload", &["com_compensation=false"]);
    let max = metrics("lift-increasing-payload", &["payload_kg=21"]);
    println!("lift-increasing-payload: 15 kg: ball {:.4} m, lean {:.2} deg, estimate {:.2} kg; without COM-lean {:.4} m; 21 kg: lean {:.2} deg", num(&on, "ball_error_max_m"), num(&on, "lean_steady_deg"), num(&on, "mass_estimate_kg"), num(&off, "ball_error_max_m"), num(&max, "lean_steady_deg"));
    assert!(!fell(&on) && !fell(&max));
    assert!(num(&on, "ball_error_max_m") <= 0.2);
    assert!(num(&max, "ball_error_max_m") <= 0.2);
    assert!(num(&off, "ball_error_max_m") > 2.0 * num(&on, "ball_error_max_m"));
    // The plank weighed from the joint torques (4.6.1.1: within 11% worst case).
    assert!((num(&on, "mass_estimate_kg") - 15.0).abs() <= 0.5);
    assert!((num(&max, "mass_estimate_kg") - 21.0).abs() <= 0.5);
    // More payload, more lean back (the lean's sign: backward is negative lean x).
    assert!(num(&max, "lean_steady_deg") < num(&on, "lean_steady_deg") - 0.3 && num(&on, "lean_steady_deg") < -3.0);
}

#[test]
fn lift_increasing_payload_leans_as_the_thesis_reports() {
    // The thesis does not place the plank; `plank_at` 0.8 (of the way from elbow to wrist) is
    // fitted to its 15 kg lean of 4.6 deg. Its 21 kg lean of 5.3 deg is then a prediction.
    let on = metrics("lift-increasing-payload", &[]);
    let max = metrics("lift-increasing-payload", &["payload_kg=21"]);
    println!(
        "lift-increasing-payload: lean {:.3} deg at 15 kg, {:.3} deg at 21 kg",
        num(&on, "lean_steady_deg"),
        num(&max, "lean_steady_deg")
    );
    assert!((num(&on, "lean_steady_deg").abs() - 4.6).abs() <= 0.1);
    assert!((num(&max, "lean_steady_deg").abs() - 5.3).abs() <= 0.2);
    // On every seed the estimate settles, and with it the lean.
    let mut oscillating = 0;
    for seed in 1..=5 {
        let s = format!("seed={seed}");
        let m = metrics("lift-increasing-payload", &["payload_kg=21", &s]);
        println!(
            "  seed {seed}: lean {:.3} deg, estimate {:.2} kg, ball {:.4} m",
            num(&m, "lean_steady_deg"),
            num(&m, "mass_estimate_kg"),
            num(&m, "ball_error_max_m")
        );
        assert!(!fell(&m) && num(&m, "ball_error_max_m") <= 0.2);
        assert!((num(&m, "mass_estimate_kg") - 21.0).abs() <= 0.5);
        assert!((num(&m, "lean_steady_deg").abs() - 5.3).abs() <= 0.2);
        // The static estimate (eq. 3.15) reads the body's accelerations as load: at 0.15 s it
        // closes a 1 Hz loop through the COM-lean and the forearm joint torques.
        let fast =
            metrics("lift-increasing-payload", &["payload_kg=21", &s, "mass_filter_s=0.15", "payload_dynamics=false"]);
        if (num(&fast, "mass_estimate_kg") - 21.0).abs() > 5.0 {
            oscillating += 1;
        }
    }
    assert!(oscillating >= 2, "{oscillating} of 5 seeds oscillate with the static 0.15 s estimate");
}

#[test]
fn seven_dof_arms_hold_still_and_weigh_nothing_before_the_first_weight() {
    // The weights go on from 7 s; before, the forearms are raised and held at 90 deg: a guard
    // on the arm loops and the estimate (an arm limit cycle reads as a payload).
    let m = metrics("lift-increasing-payload", &["duration_s=6.9"]);
    assert!(num(&m, "mass_estimate_kg").abs() <= 0.5, "{}", num(&m, "mass_estimate_kg"));
    assert!(num(&m, "ball_error_max_m") <= 0.05);
}

#[test]
fn same_seed_same_metrics_and_bad_overrides_are_named() {
    let a = metrics("double-arm-flexion", &["duration_s=4"]);
    let b = metrics("double-arm-flexion", &["duration_s=4"]);
    assert_eq!(a, b);
    let c = metrics("double-arm-flexion", &["duration_s=4", "seed=7"]);
    assert_ne!(a, c);
    let bad = |o: &[&str]| {
        run("double-arm-flexion", &o.iter().map(|s| s.to_string()).collect::<Vec<_>>(), &RunOptions::default())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    assert!(bad(&["mass=3"]).contains("unknown parameter `mass`") && bad(&["mass=3"]).contains("elbow_deg"));
    assert!(bad(&["elbow_deg=lots"]).contains("must be a number"));
    assert!(bad(&["elbow_deg=500"]).contains("outside its range"));
    let unknown = run("no-such-scenario", &[], &RunOptions::default()).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(unknown.contains("lift-10kg-2dof"));
}

#[test]
fn a_run_writes_an_mcap_log_and_a_png() {
    let dir = std::env::temp_dir().join(format!("ballbot-scenario-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let options =
        RunOptions { mcap: Some(dir.join("run.mcap")), plot: Some(dir.join("run.png")), ..RunOptions::default() };
    let out = run("single-arm-extension", &["duration_s=3".to_string()], &options).unwrap_or_else(|e| panic!("{e}"));
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap_or_else(|e| panic!("{e}"));
    let png = std::fs::read(dir.join("run.png")).unwrap_or_else(|e| panic!("{e}"));
    assert!(png.starts_with(&[0x89, b'P', b'N', b'G']));
    // Three channels (state, command, sensors) per tick.
    assert!(bytes.len() > 1000, "{}", bytes.len());
    assert_eq!(out.series.len(), 1500);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_same_scenario_and_seed_give_a_bit_identical_log_timed_from_its_start() {
    let dir = std::env::temp_dir().join(format!("ballbot-scenario-same-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let start = 1_766_534_400_000_000_000;
    let log = |name: &str| {
        let options = RunOptions { mcap: Some(dir.join(name)), log_start_ns: Some(start), ..RunOptions::default() };
        run("lift-10kg-2dof", &["duration_s=1".to_string()], &options).unwrap_or_else(|e| panic!("{e}"));
        std::fs::read(dir.join(name)).unwrap_or_else(|e| panic!("{e}"))
    };
    let (a, b) = (log("a.mcap"), log("b.mcap"));
    assert!(a == b, "two runs of one seed differ");
    let times: Vec<u64> = mcap::MessageStream::new(&a)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(|m| m.ok())
        .map(|m| m.log_time)
        .collect();
    let (first, last) = (times.iter().min().copied().unwrap_or(0), times.iter().max().copied().unwrap_or(0));
    assert_eq!(first, start, "the log starts at its start");
    assert!((last - first) as f64 * 1e-9 > 0.99 && (last - first) as f64 * 1e-9 < 1.01, "{}", last - first);
    let _ = std::fs::remove_dir_all(&dir);
}
