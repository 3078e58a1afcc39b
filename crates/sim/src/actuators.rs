//! Actuator models: torque and velocity limits (Table 4.3), the motor current loop as a
//! first-order lag, and joint friction (viscous, Coulomb, stiction).

/// Friction of one joint: `b v + (F_c + (F_s - F_c) exp(-(v / v_s)^2)) tanh(v / v_eps)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Friction {
    /// Viscous coefficient (N m s/rad).
    pub viscous: f64,
    /// Coulomb level (N m).
    pub coulomb: f64,
    /// Breakaway (stiction) level (N m), at least the Coulomb level.
    pub stiction: f64,
    /// Stribeck velocity (rad/s).
    pub stribeck_velocity: f64,
    /// Velocity over which the friction sign is smoothed (rad/s).
    pub smoothing_velocity: f64,
}

impl Friction {
    pub const NONE: Friction =
        Friction { viscous: 0.0, coulomb: 0.0, stiction: 0.0, stribeck_velocity: 0.01, smoothing_velocity: 1e-3 };

    /// Friction torque opposing velocity `v`.
    #[inline]
    pub fn torque(&self, v: f64) -> f64 {
        if self.viscous == 0.0 && self.coulomb == 0.0 && self.stiction == 0.0 {
            return 0.0;
        }
        let s = v / self.stribeck_velocity;
        let level = self.coulomb + (self.stiction - self.coulomb) * (-s * s).exp();
        self.viscous * v + level * (v / self.smoothing_velocity).tanh()
    }
}

/// One actuator channel (drive x, drive y, yaw or an arm joint).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Actuator {
    /// Peak torque at the output (N m); commands are clamped to +-this.
    pub torque_limit: f64,
    /// Output velocity beyond which the motor can no longer push further (rad/s).
    pub velocity_limit: f64,
    /// Time constant of the current loop (s); 0 for an ideal source.
    pub lag_time_constant: f64,
    pub friction: Friction,
}

/// Torque the actuator applies over one step `dt`, from command `u`, current output
/// velocity `v` and lag state `state` (updated to its value at the end of the step).
/// Returns the mean applied torque over the step (the lag integrated exactly for a
/// piecewise-constant command).
#[inline]
pub fn applied_torque(act: &Actuator, u: f64, v: f64, dt: f64, state: &mut f64) -> f64 {
    let mut cmd = u.clamp(-act.torque_limit, act.torque_limit);
    if v.abs() >= act.velocity_limit && cmd * v > 0.0 {
        cmd = 0.0;
    }
    if act.lag_time_constant <= 0.0 {
        *state = cmd;
        return cmd;
    }
    let x0 = *state;
    let r = dt / act.lag_time_constant;
    let decay = (-r).exp();
    *state = cmd + (x0 - cmd) * decay;
    cmd + (x0 - cmd) * (1.0 - decay) / r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lag_mean_is_the_exact_integral_of_the_first_order_response() {
        let act =
            Actuator { torque_limit: 10.0, velocity_limit: 5.0, lag_time_constant: 2e-4, friction: Friction::NONE };
        let mut state = 1.0;
        let mean = applied_torque(&act, 4.0, 0.0, 1e-3, &mut state);
        // Riemann sum of x(t) = 4 + (1 - 4) e^{-t/tau} over [0, 1 ms].
        let n = 100_000;
        let h = 1e-3 / n as f64;
        let num: f64 = (0..n).map(|k| 4.0 - 3.0 * (-(k as f64 + 0.5) * h / 2e-4).exp()).sum::<f64>() / n as f64;
        assert!((mean - num).abs() < 1e-9);
        assert!((state - (4.0 - 3.0 * (-5.0f64).exp())).abs() < 1e-12);
    }

    #[test]
    fn limits_clamp_and_cut_torque_beyond_the_velocity_limit() {
        let act =
            Actuator { torque_limit: 10.0, velocity_limit: 2.0, lag_time_constant: 0.0, friction: Friction::NONE };
        let mut s = 0.0;
        assert_eq!(applied_torque(&act, 50.0, 0.0, 1e-3, &mut s), 10.0);
        assert_eq!(applied_torque(&act, 5.0, 2.5, 1e-3, &mut s), 0.0);
        assert_eq!(applied_torque(&act, -5.0, 2.5, 1e-3, &mut s), -5.0);
    }

    #[test]
    fn friction_opposes_motion_and_peaks_at_breakaway() {
        let f =
            Friction { viscous: 0.1, coulomb: 1.0, stiction: 1.5, stribeck_velocity: 0.05, smoothing_velocity: 1e-3 };
        assert!(f.torque(0.5) > 1.0 && f.torque(-0.5) < -1.0);
        assert!(f.torque(0.005) > f.torque(0.3) - 0.1 * 0.3);
        assert_eq!(f.torque(0.0), 0.0);
    }
}
