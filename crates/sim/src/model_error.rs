//! How the simulated robot differs from the model its controller uses (issue 17, model error):
//! the controller keeps the nominal URDF while the plant's body is heavier or its COM elsewhere,
//! its arms heavier, its ball larger, its drive later and its current loops slower, its IMU
//! biased, or its floor sloped. [`ModelError::NOMINAL`] is the robot as modelled.

use ballbot_model::Model;
use nalgebra::Vector3;

use crate::error::SimError;
use crate::plant::{Variant, ARM0, YAW};

/// The plant's departures from the nominal model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelError {
    /// Mass (and rotational inertia) of the body (the link above the yaw joint: the body
    /// shell, electronics and batteries, without the arms) times this.
    pub body_mass_scale: f64,
    /// The body's COM moved by this (m): forward (x, the lean-x direction) and up (z).
    pub body_com_offset: [f64; 2],
    /// Mass and inertia of every arm link times this.
    pub arm_mass_scale: f64,
    /// The ball's radius in the rolling constraint and the drive's kinematics times this.
    pub ball_radius_scale: f64,
    /// Extra transport delay of the drive and yaw torques (s), on top of the sensor latency and
    /// the current loop.
    pub drive_delay: f64,
    /// Every actuator's current-loop time constant times this.
    pub current_lag_scale: f64,
    /// A constant error of the IMU's lean readings, x and y (rad), left after calibration.
    pub imu_lean_bias: [f64; 2],
    /// The floor's slope (rad): it descends toward +x by the first, toward +y by the second.
    /// Gravity tilts downhill in the floor's frame, and the IMU, reading its lean from
    /// gravity, reads the lean from the floor's normal plus the slope.
    pub floor_slope: [f64; 2],
    /// Coulomb friction coefficient between ball and floor, static and sliding alike: when the
    /// drive asks the floor for more than this times the normal force, the ball slips (and
    /// the drive encoders, reading the ball's rolling, no longer read its travel). 0: the ball
    /// grips whatever the force (rolls without slip, the thesis's assumption 6.2).
    pub floor_friction: f64,
    /// Rolling resistance of the floor (a carpet): a force of this times the normal force
    /// against the ball's rolling.
    pub rolling_resistance: f64,
}

/// Longest extra drive delay (s): beyond it the delay line would outgrow its fixed buffer.
pub const MAX_DRIVE_DELAY: f64 = 0.05;

impl ModelError {
    pub const NOMINAL: ModelError = ModelError {
        body_mass_scale: 1.0,
        body_com_offset: [0.0; 2],
        arm_mass_scale: 1.0,
        ball_radius_scale: 1.0,
        drive_delay: 0.0,
        current_lag_scale: 1.0,
        imu_lean_bias: [0.0; 2],
        floor_slope: [0.0; 2],
        floor_friction: 0.0,
        rolling_resistance: 0.0,
    };

    /// Every departure within the range the simulator takes: `Err((field, reason))` names
    /// the first that is not.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        let bad = |field: &'static str, reason: &'static str| Err((field, reason));
        let scale = |x: f64| x.is_finite() && (0.2..=5.0).contains(&x);
        if !scale(self.body_mass_scale) {
            return bad("body_mass_scale", "must be in [0.2, 5]");
        }
        if !scale(self.arm_mass_scale) {
            return bad("arm_mass_scale", "must be in [0.2, 5]");
        }
        if !(self.ball_radius_scale.is_finite() && (0.5..=2.0).contains(&self.ball_radius_scale)) {
            return bad("ball_radius_scale", "must be in [0.5, 2]");
        }
        if !(self.current_lag_scale.is_finite() && (0.0..=100.0).contains(&self.current_lag_scale)) {
            return bad("current_lag_scale", "must be in [0, 100]");
        }
        if !(self.drive_delay.is_finite() && (0.0..=MAX_DRIVE_DELAY).contains(&self.drive_delay)) {
            return bad("drive_delay", "must be in [0, 0.05] s (50 ms)");
        }
        if !self.body_com_offset.iter().all(|x| x.is_finite() && x.abs() <= 0.5) {
            return bad("body_com_offset", "each must be within 0.5 m");
        }
        let angle = |a: &[f64; 2]| a.iter().all(|x| x.is_finite() && x.abs() <= 0.35);
        if !angle(&self.imu_lean_bias) {
            return bad("imu_lean_bias", "each must be within 0.35 rad (20 deg)");
        }
        if !angle(&self.floor_slope) {
            return bad("floor_slope", "each must be within 0.35 rad (20 deg)");
        }
        let mu = self.floor_friction;
        if !(mu.is_finite() && (mu == 0.0 || (0.02..=3.0).contains(&mu))) {
            return bad("floor_friction", "must be 0 (no slip) or in [0.02, 3]");
        }
        if !(self.rolling_resistance.is_finite() && (0.0..=0.2).contains(&self.rolling_resistance)) {
            return bad("rolling_resistance", "must be in [0, 0.2]");
        }
        Ok(())
    }

    /// Whether the ball can slip on the floor.
    pub(crate) fn slips(&self) -> bool {
        self.floor_friction > 0.0
    }

    pub(crate) fn validate(&self) -> Result<(), SimError> {
        self.check().map_err(|(field, reason)| SimError::InvalidConfig { field, reason: reason.to_owned() })
    }

    /// The plant's rigid-body model from the nominal one: body and arm inertias, gravity.
    pub(crate) fn apply_to(&self, model: &mut Model, variant: Variant) -> Result<(), SimError> {
        let body = YAW + 1;
        if let Some(b) = model.body_inertia(body).copied() {
            let s = self.body_mass_scale;
            let [dx, dz] = self.body_com_offset;
            let com = b.com + Vector3::new(dx, 0.0, dz);
            model.set_body_inertia(body, ballbot_model::Inertia::new(b.mass * s, com, b.rot_com * s))?;
        }
        let n_arm = 2 * variant.arm_dof();
        for link in (ARM0 + 1)..=(ARM0 + n_arm) {
            if let Some(a) = model.body_inertia(link).copied() {
                let s = self.arm_mass_scale;
                model.set_body_inertia(link, ballbot_model::Inertia::new(a.mass * s, a.com, a.rot_com * s))?;
            }
        }
        let [sx, sy] = self.floor_slope;
        if sx == 0.0 && sy == 0.0 {
            return Ok(());
        }
        let g = model.gravity().norm();
        // Gravity in the floor's frame: its downhill components, the rest along -z.
        let downhill = Vector3::new(sx.sin(), sy.sin(), 0.0) * g;
        let normal = (g * g - downhill.norm_squared()).max(0.0).sqrt();
        model.set_gravity(Vector3::new(downhill.x, downhill.y, -normal));
        Ok(())
    }

    /// What the IMU adds to the true lean from the floor's normal (rad).
    pub(crate) fn lean_offset(&self) -> [f64; 2] {
        [self.imu_lean_bias[0] + self.floor_slope[0], self.imu_lean_bias[1] + self.floor_slope[1]]
    }
}

impl Default for ModelError {
    fn default() -> Self {
        ModelError::NOMINAL
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{LEAN_X, LEAN_Y};
    use crate::{Sim, SimConfig};

    fn sim(e: ModelError) -> Sim {
        let mut c = SimConfig::exact(Variant::TwoDof);
        c.model_error = e;
        Sim::new(c).unwrap_or_else(|err| panic!("{err}"))
    }

    #[test]
    fn the_nominal_plant_is_the_model_bit_for_bit() {
        let (mut a, mut b) = (
            sim(ModelError::NOMINAL),
            Sim::with_plant(
                SimConfig::exact(Variant::TwoDof),
                crate::Plant::new(Variant::TwoDof).unwrap_or_else(|e| panic!("{e}")),
            )
            .unwrap_or_else(|e| panic!("{e}")),
        );
        let q0 = [0.0, 0.0, 0.02, -0.01, 0.0, 0.1, 0.2, -0.1, 0.3];
        a.reset(Some(&q0), None).unwrap_or_else(|e| panic!("{e}"));
        b.reset(Some(&q0), None).unwrap_or_else(|e| panic!("{e}"));
        for _ in 0..200 {
            let u = [1.0, -0.5, 0.2, 0.0, 0.0, 0.0, 0.0];
            let (sa, sb) = (a.step(&u).cloned(), b.step(&u).cloned());
            assert_eq!(sa, sb);
        }
    }

    #[test]
    fn each_departure_changes_its_part_of_the_plant() {
        let nominal = sim(ModelError::NOMINAL);
        let body = |s: &Sim| s.plant().model().body_inertia(YAW + 1).copied().unwrap_or_default();
        let arm = |s: &Sim| s.plant().model().body_inertia(ARM0 + 1).copied().unwrap_or_default();
        let heavy = sim(ModelError {
            body_mass_scale: 1.1,
            body_com_offset: [0.01, 0.02],
            arm_mass_scale: 2.0,
            ..ModelError::NOMINAL
        });
        assert!((body(&heavy).mass - 1.1 * body(&nominal).mass).abs() < 1e-12);
        assert!((body(&heavy).com - body(&nominal).com - Vector3::new(0.01, 0.0, 0.02)).norm() < 1e-12);
        assert!((arm(&heavy).mass - 2.0 * arm(&nominal).mass).abs() < 1e-12);
        let big = sim(ModelError { ball_radius_scale: 1.1, ..ModelError::NOMINAL });
        assert!((big.plant().ball_radius() - 1.1 * nominal.plant().ball_radius()).abs() < 1e-15);
        // The drive's torques arrive 3 steps (3 ms) late; the arms' do not.
        let mut late = sim(ModelError { drive_delay: 0.003, ..ModelError::NOMINAL });
        let mut applied = Vec::new();
        for _ in 0..5 {
            late.step(&[1.0, 0.0, 0.5, 0.25, 0.0, 0.0, 0.0]).unwrap_or_else(|e| panic!("{e}"));
            applied.push((late.applied_torques()[0], late.applied_torques()[2], late.applied_torques()[3]));
        }
        assert_eq!(applied, [(0.0, 0.0, 0.25), (0.0, 0.0, 0.25), (0.0, 0.0, 0.25), (1.0, 0.5, 0.25), (1.0, 0.5, 0.25)]);
        // On a slope the IMU reads the lean from gravity: the lean from the floor plus the
        // slope (and its bias); gravity has its downhill part.
        let slope = [0.03, -0.02];
        let mut tilted = sim(ModelError { floor_slope: slope, imu_lean_bias: [0.01, 0.0], ..ModelError::NOMINAL });
        tilted.deploy_legs();
        tilted.step(&[0.0; 7]).unwrap_or_else(|e| panic!("{e}"));
        let (q, lean) = (&tilted.state().q, tilted.sensors().lean);
        assert!((lean[0] - q[LEAN_X] - 0.04).abs() < 1e-12 && (lean[1] - q[LEAN_Y] + 0.02).abs() < 1e-12, "{lean:?}");
        let g = tilted.plant().model().gravity();
        assert!((g.x - 9.81 * 0.03f64.sin()).abs() < 1e-9 && (g.y + 9.81 * 0.02f64.sin()).abs() < 1e-9, "{g:?}");
        assert!((g.norm() - 9.81).abs() < 1e-12);
    }

    #[test]
    fn departures_beyond_their_ranges_are_refused_naming_the_field() {
        for (e, field) in [
            (ModelError { body_mass_scale: 0.0, ..ModelError::NOMINAL }, "body_mass_scale"),
            (ModelError { drive_delay: 0.06, ..ModelError::NOMINAL }, "drive_delay"),
            (ModelError { floor_slope: [f64::NAN, 0.0], ..ModelError::NOMINAL }, "floor_slope"),
            (ModelError { body_com_offset: [0.0, 0.6], ..ModelError::NOMINAL }, "body_com_offset"),
            (ModelError { floor_friction: 0.01, ..ModelError::NOMINAL }, "floor_friction"),
            (ModelError { floor_friction: f64::INFINITY, ..ModelError::NOMINAL }, "floor_friction"),
            (ModelError { rolling_resistance: -0.01, ..ModelError::NOMINAL }, "rolling_resistance"),
        ] {
            let mut c = SimConfig::exact(Variant::TwoDof);
            c.model_error = e;
            assert!(matches!(Sim::new(c), Err(SimError::InvalidConfig { field: f, .. }) if f == field), "{field}");
        }
    }
}
