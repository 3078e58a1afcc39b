//! Ball position and velocity from the drive encoders and the IMU (eq. 5.2, `p = r (theta +
//! phi)`), the inputs of the outer loop.
//!
//! The velocity is the hard part: differencing the 4096-count drive encoders at 500 Hz gives
//! 0.14 m/s steps, and a plain low-pass on `p_dot` destroys the loop (the designed cascade
//! feeds back mostly the flat-output velocity `y_dot = p_dot + beta phi_dot`, whose two
//! parts cancel at high frequency; filtering one of them breaks the cancellation: a 20 ms
//! filter makes the design unstable). So the filter runs on `y_dot`, which the linear model
//! predicts without the torque (`y_ddot = k_phi psi`, `psi = phi - phi_m` the COM lean): a
//! complementary filter integrates the prediction and corrects it with the measurement at
//! time constant `tau`, and the ball velocity is `y_dot_hat - beta phi_dot`. The discrete
//! analysis of the balancing design (`ballbot_balance::design`) includes it.

use nalgebra::Vector2;

use crate::error::{positive, EstimationError};
use crate::filter::LowPass1;

/// Configuration of `BallOdometry`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryConfig {
    /// Sampling period (s).
    pub dt: f64,
    /// Ball radius (m).
    pub ball_radius: f64,
    /// Correction time constant of the velocity filter (s).
    pub velocity_filter_tau: f64,
    /// Flat-output offset `beta` per plane (m), `ballbot_balance::PlanarParams::flat_offset`.
    pub flat_offset: [f64; 2],
    /// `k_phi` per plane (m/s^2/rad), `ballbot_balance::PlanarParams::accel_per_lean`.
    pub accel_per_lean: [f64; 2],
}

impl OdometryConfig {
    pub fn validate(&self) -> Result<(), EstimationError> {
        positive("dt", self.dt)?;
        positive("ball_radius", self.ball_radius)?;
        positive("velocity_filter_tau", self.velocity_filter_tau)?;
        for b in self.flat_offset {
            positive("flat_offset", b)?;
        }
        for k in self.accel_per_lean {
            positive("accel_per_lean", k)?;
        }
        Ok(())
    }
}

/// Sensor readings of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct OdometryInput {
    /// Drive encoder ball angles relative to the body (rad).
    pub ball_angle: [f64; 2],
    /// IMU lean and lean rate.
    pub lean: [f64; 2],
    pub lean_rate: [f64; 2],
    /// Equilibrium (COM-over-ball) lean `phi_m` (rad): the model's prediction uses the COM lean.
    pub equilibrium_lean: [f64; 2],
}

/// Ball position and velocity on the floor.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BallState {
    pub position: [f64; 2],
    pub velocity: [f64; 2],
}

/// The ball odometry.
#[derive(Clone, Debug)]
pub struct BallOdometry {
    config: OdometryConfig,
    last_angle: [f64; 2],
    /// Flat-output velocity per plane: corrected toward the measurement at `tau`, then
    /// advanced by the model's prediction.
    y_dot: LowPass1<2>,
    started: bool,
}

impl BallOdometry {
    pub fn new(config: OdometryConfig) -> Result<BallOdometry, EstimationError> {
        config.validate()?;
        let y_dot = LowPass1::backward_euler(config.velocity_filter_tau, config.dt)?;
        Ok(BallOdometry { config, last_angle: [0.0; 2], y_dot, started: false })
    }

    pub fn config(&self) -> &OdometryConfig {
        &self.config
    }

    /// Forget the history (the next step starts from rest).
    pub fn reset(&mut self) {
        self.started = false;
        self.y_dot.reset();
    }

    /// One tick. Non-finite readings leave the state unchanged and give NaN position and
    /// the last predicted velocity.
    pub fn step(&mut self, i: &OdometryInput) -> BallState {
        let ok = [i.ball_angle, i.lean, i.lean_rate, i.equilibrium_lean].iter().flatten().all(|x| x.is_finite());
        if !ok {
            let y = self.y_dot.output();
            return BallState { position: [f64::NAN; 2], velocity: [y.x, y.y] };
        }
        let c = &self.config;
        let plane = |first: bool| {
            let pick = |a: [f64; 2]| if first { a[0] } else { a[1] };
            let (theta, phi, rate) = (pick(i.ball_angle), pick(i.lean), pick(i.lean_rate));
            let theta_dot = if self.started { (theta - pick(self.last_angle)) / c.dt } else { 0.0 };
            // eq. 5.2 and its rate.
            let p = c.ball_radius * (theta + phi);
            let p_dot = c.ball_radius * (theta_dot + rate);
            let prediction = c.dt * pick(c.accel_per_lean) * (phi - pick(i.equilibrium_lean));
            (p, p_dot + pick(c.flat_offset) * rate, prediction)
        };
        let ((p0, m0, y0), (p1, m1, y1)) = (plane(true), plane(false));
        // The first reading initialises the flat velocity (the filter's first sample).
        let corrected = self.y_dot.step(&Vector2::new(m0, m1));
        self.y_dot.reset_to(corrected + Vector2::new(y0, y1));
        self.last_angle = i.ball_angle;
        self.started = true;
        let ([b0, b1], [r0, r1]) = (c.flat_offset, i.lean_rate);
        BallState { position: [p0, p1], velocity: [corrected.x - b0 * r0, corrected.y - b1 * r1] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_is_eq_5_2_and_velocity_follows_a_steady_roll() {
        let c = OdometryConfig {
            dt: 0.002,
            ball_radius: 0.185,
            velocity_filter_tau: 0.05,
            flat_offset: [1.0, 1.0],
            accel_per_lean: [7.9, 7.9],
        };
        let mut o = BallOdometry::new(c).unwrap_or_else(|e| panic!("{e}"));
        // Ball rolling at 0.3 m/s, upright, quantised encoders.
        let q = 2.0 * std::f64::consts::PI / 4096.0;
        let mut s = BallState::default();
        for k in 0..2000 {
            let theta = ((0.3 * k as f64 * 0.002 / 0.185) / q).round() * q;
            s = o.step(&OdometryInput { ball_angle: [theta, 0.0], ..OdometryInput::default() });
        }
        assert!((s.velocity[0] - 0.3).abs() < 0.01, "{s:?}");
        assert!(s.velocity[1].abs() < 1e-12);
        let s = o.step(&OdometryInput { ball_angle: [1.0, 2.0], lean: [0.1, -0.1], ..OdometryInput::default() });
        assert!((s.position[0] - 0.185 * 1.1).abs() < 1e-15 && (s.position[1] - 0.185 * 1.9).abs() < 1e-15);
    }
}
