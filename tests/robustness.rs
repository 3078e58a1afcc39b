//! The controller against a robot that differs from its model (issue 17, model error): the
//! simulated plant's body 10% heavier or lighter, its COM 2 cm higher or lower, its drive 4 ms
//! later, while the controller keeps the nominal URDF. lift-10kg-2dof must still meet its
//! thesis target (3.3.1, Fig. 3.7: ball error <= 0.045 m transient, <= 0.02 m steady) on each
//! of 10 noise seeds, with the daemon's controller: the thesis's ball PD plus the daemon's
//! ball-position integral (pole 0.3 rad/s, `DesignSpec::default`). The ablation, the thesis's
//! pure PD, is measured beside it: a body-mass error leaves it a steady ball error the
//! COM-lean feed-forward, built on the nominal mass, does not remove.

use ballbot::scenario::Metrics;

#[path = "common/metrics.rs"]
mod metrics;
use metrics::{fell, metrics, num};

const SEEDS: u64 = 10;

/// The model errors whose bounds the issue names, as scenario overrides.
const ERRORS: [&str; 6] = [
    "plant_body_mass_scale=1.1",
    "plant_body_mass_scale=0.9",
    "plant_body_com_z_m=0.02",
    "plant_body_com_z_m=-0.02",
    "plant_drive_delay_ms=4",
    "plant_body_mass_scale=1.0",
];

/// The worst transient and steady ball errors over the seeds, and whether any run fell.
fn worst(error: &str, integral: f64) -> (f64, f64, bool) {
    let mut out = (0.0f64, 0.0f64, false);
    for seed in 0..SEEDS {
        let seed = format!("seed={seed}");
        let integral = format!("outer_integral={integral}");
        let m: Metrics = metrics("lift-10kg-2dof", &[error, &seed, &integral]);
        out = (out.0.max(num(&m, "ball_error_max_m")), out.1.max(num(&m, "ball_error_steady_m")), out.2 || fell(&m));
    }
    out
}

#[test]
fn lift_10kg_2dof_meets_its_thesis_target_with_the_body_10_percent_off_its_com_2_cm_off_and_the_drive_4_ms_late() {
    let daemon = ballbot_balance::DesignSpec::default().outer_integral;
    assert!(daemon > 0.0, "the daemon's controller has the ball-position integral");
    println!("| plant error | max, daemon (m) | steady, daemon (m) | max, thesis PD (m) | steady, thesis PD (m) |");
    println!("|---|---|---|---|---|");
    for error in ERRORS {
        let (max, steady, fell) = worst(error, daemon);
        let (pd_max, pd_steady, pd_fell) = worst(error, 0.0);
        println!("| {error} | {max:.4} | {steady:.4} | {pd_max:.4} | {pd_steady:.4} |");
        assert!(!fell && !pd_fell, "{error}: a run fell");
        assert!(max <= 0.045 && steady <= 0.02, "{error}: max {max:.4} m, steady {steady:.4} m over {SEEDS} seeds");
        assert!(steady <= pd_steady + 1e-3, "{error}: the integral leaves no more steady error than the pure PD");
    }
}

/// A floor that lets the ball slip (DERIVATION.md §10): the lift asks the floor for little, and
/// holds its target on every seed down to a friction coefficient of 0.05; on ice (0.02) the
/// drive spins the ball, the controller reads travel that is not there, and the robot falls.
#[test]
fn lift_10kg_2dof_meets_its_target_on_a_floor_of_friction_0_05_and_falls_on_ice() {
    let daemon = format!("outer_integral={}", ballbot_balance::DesignSpec::default().outer_integral);
    let mut fell_on_ice = 0;
    for seed in 0..SEEDS {
        let seed = format!("seed={seed}");
        let m = metrics("lift-10kg-2dof", &["plant_floor_friction=0.05", &seed, &daemon]);
        let (max, steady) = (num(&m, "ball_error_max_m"), num(&m, "ball_error_steady_m"));
        assert!(!fell(&m) && max <= 0.045 && steady <= 0.02, "{seed}: max {max:.4} m, steady {steady:.4} m");
        fell_on_ice += usize::from(fell(&metrics("lift-10kg-2dof", &["plant_floor_friction=0.02", &seed, &daemon])));
    }
    assert_eq!(fell_on_ice, SEEDS as usize, "on ice every seed falls");
}

/// push-recovery-2dof, the scenario of the push table (docs/ROBUSTNESS.md): with no payload, a
/// 0.1 s push of 80 N s 1 m above the ball centre carries the ball over a metre and is
/// recovered on every seed, the ball back within 0.01 m; one of 130 N s is not.
#[test]
fn a_push_of_80_n_s_at_1_m_is_recovered_and_one_of_130_n_s_is_not() {
    let daemon = format!("outer_integral={}", ballbot_balance::DesignSpec::default().outer_integral);
    for seed in 0..SEEDS {
        let seed = format!("seed={seed}");
        // 15 s after the push the ball is back where it was pushed from.
        let m = metrics("push-recovery-2dof", &["push_ns=80", "duration_s=25", "settle_s=15", &seed, &daemon]);
        let (excursion, back) = (num(&m, "push_excursion_m"), num(&m, "ball_error_steady_m"));
        assert!(!fell(&m) && (0.5..3.0).contains(&excursion), "{seed}: excursion {excursion:.3} m");
        assert!(back < 0.01, "{seed}: the ball comes back to {back:.4} m");
    }
    assert!(fell(&metrics("push-recovery-2dof", &["push_ns=130", &daemon])));
}
