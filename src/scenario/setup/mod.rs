//! The setup every scenario shares: the parameters every scenario has (noise, switches, the
//! design of the balancing gains), the simulator and the balancing stack they configure, and
//! the task-space hands of the manipulation experiments ([`hands`]).

pub(crate) mod hands;

use ballbot_sim::{ModelError, SensorConfig, SimConfig, Variant};

use super::params::{Params, Spec};
use ballbot_control::stack::{PayloadSensing, StackConfig};

/// Parameters every scenario has: noise, switches, and the design of the balancing gains.
pub(crate) fn common_specs() -> Vec<Spec> {
    let stack = StackConfig::new(Variant::TwoDof);
    vec![
        Spec::count("seed", 0, 0, u64::MAX, "sensor noise seed"),
        Spec::flag("noise", true, "sensor noise, bias and quantisation"),
        Spec::real(
            "lean_bias_deg",
            SensorConfig::default().imu_lean.bias_max.to_degrees(),
            0.0,
            2.0,
            "deg",
            "largest constant error of the IMU lean, drawn per axis from the seed",
        ),
        Spec::flag("com_compensation", true, "COM-lean feed-forward phi_m (the thesis's ablation switch)"),
        Spec::flag("lean_rate_feedback", true, "lean-rate feedback of eq. 4.20"),
        Spec::flag("friction", true, "joint friction in the simulator"),
        // The plant's departures from the model the controller keeps (model error).
        Spec::real("plant_body_mass_scale", 1.0, 0.2, 5.0, "", "the simulated body's mass and inertia times this"),
        Spec::real("plant_body_com_x_m", 0.0, -0.5, 0.5, "m", "the simulated body's COM moved forward"),
        Spec::real("plant_body_com_z_m", 0.0, -0.5, 0.5, "m", "the simulated body's COM moved up"),
        Spec::real(
            "plant_arm_mass_scale",
            1.0,
            0.2,
            5.0,
            "",
            "the simulated arm links' masses and inertias times this",
        ),
        Spec::real("plant_ball_radius_scale", 1.0, 0.5, 2.0, "", "the simulated ball's radius times this"),
        Spec::real("plant_drive_delay_ms", 0.0, 0.0, 50.0, "ms", "extra delay of the simulated drive and yaw torques"),
        Spec::real(
            "plant_current_lag_scale",
            1.0,
            0.0,
            100.0,
            "",
            "the simulated current loops' time constants times this",
        ),
        Spec::real("plant_imu_bias_x_deg", 0.0, -20.0, 20.0, "deg", "a constant error of the IMU's lean x"),
        Spec::real("plant_imu_bias_y_deg", 0.0, -20.0, 20.0, "deg", "a constant error of the IMU's lean y"),
        Spec::real("plant_floor_slope_x_deg", 0.0, -20.0, 20.0, "deg", "the floor descends toward +x"),
        Spec::real("plant_floor_slope_y_deg", 0.0, -20.0, 20.0, "deg", "the floor descends toward +y"),
        Spec::real(
            "plant_floor_friction",
            0.0,
            0.0,
            3.0,
            "",
            "ball-floor Coulomb friction; beyond it the ball slips (0: it never slips; else >= 0.02)",
        ),
        Spec::real(
            "plant_rolling_resistance",
            0.0,
            0.0,
            0.2,
            "",
            "the floor's rolling resistance, a fraction of the normal force",
        ),
        Spec::real(
            "settle_s",
            3.0,
            0.0,
            600.0,
            "s",
            "time after the last motion from which the error counts as steady",
        ),
        Spec::real("inner_omega", 10.0, 1.0, 60.0, "rad/s", "lean-loop pole pair natural frequency (gain design)"),
        Spec::real("inner_zeta", 0.7, 0.1, 2.0, "", "lean-loop pole pair damping"),
        Spec::real("outer_omega", 1.0, 0.1, 5.0, "rad/s", "ball-position pole pair natural frequency"),
        Spec::real("outer_zeta", 0.8, 0.1, 2.0, "", "ball-position pole pair damping"),
        Spec::real(
            "outer_integral",
            0.0,
            0.0,
            5.0,
            "rad/s",
            "ball-position integral pole (0: the thesis's pure PD, eq. 3.4)",
        ),
        Spec::real("yaw_omega", 4.0, 0.5, 40.0, "rad/s", "yaw loop triple pole"),
        Spec::real(
            "mass_filter_s",
            stack.mass_filter_tau,
            0.005,
            5.0,
            "s",
            "time constant of the payload mass estimate",
        ),
        Spec::flag(
            "payload_dynamics",
            stack.payload_dynamics,
            "weigh the payload with the measured accelerations (false: the static eq. 3.15)",
        ),
        Spec::flag("safety_check", stack.safety_check, "the arm joints' joint-limit safety check (4.4.1)"),
    ]
}

/// The simulator of `variant` with the noise, bias and friction of `p`.
pub(crate) fn sim_config(p: &Params, variant: Variant) -> SimConfig {
    let mut c = SimConfig::new(variant);
    c.seed = p.count("seed");
    c.sensors.noise = p.flag("noise");
    c.sensors.imu_lean.bias_max = p.real("lean_bias_deg").to_radians();
    c.friction = p.flag("friction");
    c.model_error = ModelError {
        body_mass_scale: p.real("plant_body_mass_scale"),
        body_com_offset: [p.real("plant_body_com_x_m"), p.real("plant_body_com_z_m")],
        arm_mass_scale: p.real("plant_arm_mass_scale"),
        ball_radius_scale: p.real("plant_ball_radius_scale"),
        drive_delay: p.real("plant_drive_delay_ms") * 1e-3,
        current_lag_scale: p.real("plant_current_lag_scale"),
        imu_lean_bias: [p.real("plant_imu_bias_x_deg").to_radians(), p.real("plant_imu_bias_y_deg").to_radians()],
        floor_slope: [p.real("plant_floor_slope_x_deg").to_radians(), p.real("plant_floor_slope_y_deg").to_radians()],
        floor_friction: p.real("plant_floor_friction"),
        rolling_resistance: p.real("plant_rolling_resistance"),
    };
    c
}

/// The balancing stack of `variant` with the switches and gain design of `p`, weighing the payload
/// by `payload`.
pub(crate) fn stack_config(p: &Params, variant: Variant, payload: PayloadSensing) -> StackConfig {
    let mut c = StackConfig::new(variant);
    c.com_compensation = p.flag("com_compensation");
    c.lean_rate_feedback = p.flag("lean_rate_feedback");
    c.design.inner.omega = p.real("inner_omega");
    c.design.inner.zeta = p.real("inner_zeta");
    c.design.outer.omega = p.real("outer_omega");
    c.design.outer.zeta = p.real("outer_zeta");
    c.design.outer_integral = p.real("outer_integral");
    c.design.yaw_omega = p.real("yaw_omega");
    c.mass_filter_tau = p.real("mass_filter_s");
    c.payload_dynamics = p.flag("payload_dynamics");
    c.safety_check = p.flag("safety_check");
    c.payload = payload;
    c
}
