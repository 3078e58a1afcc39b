//! Differentially flat rest-to-rest planner (3.1.5, after Shomin), planned about the
//! COM-aligned virtual ballbot (3.2.4, Fig. 3.6).
//!
//! Derivation (params.rs): `r (row 1) + (row 2)` of the linear planar model has no input,
//! `(r m11 + m12) p_ddot + (r m12 + m22) phi_ddot = m_B g l phi`, so with the flat output
//! `y = p + beta phi`, `beta = (r m12 + m22) / (r m11 + m12)`:
//!
//! ```text
//! y_ddot = k_phi phi,   k_phi = m_B g l / (r m11 + m12)
//! phi = y_ddot / k_phi,   p = y - beta y_ddot / k_phi,   tau = r (m11 p_ddot + m12 phi_ddot)
//! ```
//!
//! The state `(p, phi, p_dot, phi_dot)` is `(y, y_ddot, y_dot, y_dddot)` and the input needs
//! `y''''`, so a rest-to-rest move fixes `y` and its first four derivatives at both ends;
//! minimising the crackle `int (y^(5))^2` (Euler-Lagrange: `y^(10) = 0`) gives the 9th-order
//! polynomial `s(u) = 126 u^5 - 420 u^6 + 540 u^7 - 315 u^8 + 70 u^9`, `u = t / T`. The ball
//! path `p = y - (beta / k_phi) y_ddot` is itself a 9th-order polynomial (the thesis's
//! `theta_p(t)`), starting and ending at rest (position, velocity, acceleration; its jerk and
//! snap are those of `-(beta / k_phi) y^(5), y^(6)` there, not zero), and the lean `phi_p` is
//! zero with its rate and acceleration at both ends.
//!
//! Virtual ballbot (3.2.4): the parameters are those of the COM-aligned configuration
//! (`BallbotParams::from_model`: `l` is the ball-centre-to-COM distance of the current arm
//! and payload configuration), and `phi_p` is relative to the equilibrium lean `phi_m`: the
//! controller commands `phi_d = phi_m + phi_p + phi_fb`. The arm configuration is assumed
//! constant during the move, as 3.2.4 does.

use crate::error::{positive, BalanceError};
use crate::params::PlanarParams;

/// Coefficients of `s(u)` from `u^5` to `u^9`.
const MIN_CRACKLE: [f64; 5] = [126.0, -420.0, 540.0, -315.0, 70.0];

/// `d^k s / du^k` at `u` in [0, 1] (clamped outside: rest before and after).
fn smoothstep_derivative(u: f64, k: usize) -> f64 {
    if u <= 0.0 {
        return 0.0;
    }
    if u >= 1.0 {
        return if k == 0 { 1.0 } else { 0.0 };
    }
    let mut total = 0.0;
    for (i, c) in MIN_CRACKLE.iter().enumerate() {
        let n = i + 5;
        if k > n {
            continue;
        }
        // n! / (n - k)!
        let mut f = 1.0;
        for j in 0..k {
            f *= (n - j) as f64;
        }
        total += c * f * u.powi((n - k) as i32);
    }
    total
}

/// One sample of the plan (per plane: index 0 = x, 1 = y).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlanPoint {
    /// Ball position, velocity, acceleration (m, m/s, m/s^2).
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    pub acceleration: [f64; 2],
    /// Planned lean `phi_p` (relative to `phi_m`), its rate and acceleration.
    pub lean: [f64; 2],
    pub lean_rate: [f64; 2],
    pub lean_acceleration: [f64; 2],
    /// Feed-forward drive torque of the linear model (N m).
    pub drive_torque: [f64; 2],
    /// Flat output `y` and its derivatives 0..=4.
    pub flat: [[f64; 5]; 2],
}

/// A rest-to-rest straight-line move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlatPlan {
    params: [PlanarParams; 2],
    start: [f64; 2],
    goal: [f64; 2],
    duration: f64,
    t0: f64,
}

/// Peak of `|s''(u)|` on [0, 1] (at the two symmetric extrema), sampled once per process:
/// a re-plan inside a control tick reads the cached value.
fn peak_acceleration_factor() -> f64 {
    static PEAK: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *PEAK.get_or_init(|| (0..=2000).map(|i| smoothstep_derivative(i as f64 / 2000.0, 2).abs()).fold(0.0, f64::max))
}

impl FlatPlan {
    /// Move the ball from `start` to `goal` (m) in `duration` seconds from time `t0`, with
    /// the planar models of the virtual COM-aligned ballbot for plane x and plane y.
    pub fn rest_to_rest(
        params: [PlanarParams; 2],
        start: [f64; 2],
        goal: [f64; 2],
        duration: f64,
        t0: f64,
    ) -> Result<FlatPlan, BalanceError> {
        positive("duration", duration)?;
        if ![start, goal].iter().flatten().all(|x| x.is_finite()) || !t0.is_finite() {
            return Err(BalanceError::Plan { reason: "start, goal and t0 must be finite" });
        }
        Ok(FlatPlan { params, start, goal, duration, t0 })
    }

    /// Shortest duration whose planned lean stays within `max_lean` (rad) for this move.
    pub fn duration_for_lean(
        params: &[PlanarParams; 2],
        start: [f64; 2],
        goal: [f64; 2],
        max_lean: f64,
    ) -> Result<f64, BalanceError> {
        positive("max_lean", max_lean)?;
        let peak = peak_acceleration_factor();
        let mut t: f64 = 0.0;
        for k in 0..2 {
            let (d, p) = match k {
                0 => (goal[0] - start[0], &params[0]),
                _ => (goal[1] - start[1], &params[1]),
            };
            // |phi| <= |d| s''_max / (T^2 k_phi).
            t = t.max((d.abs() * peak / (p.accel_per_lean() * max_lean)).sqrt());
        }
        Ok(t)
    }

    pub fn duration(&self) -> f64 {
        self.duration
    }
    pub fn end_time(&self) -> f64 {
        self.t0 + self.duration
    }

    /// The plan at time `t` (before `t0`: at rest at `start`; after the end: at rest at `goal`).
    pub fn sample(&self, t: f64) -> PlanPoint {
        let u = (t - self.t0) / self.duration;
        let mut out = PlanPoint::default();
        let plane = |k0: bool| {
            let (p, a, b) = if k0 {
                (&self.params[0], self.start[0], self.goal[0])
            } else {
                (&self.params[1], self.start[1], self.goal[1])
            };
            let d = b - a;
            let mut y = [0.0; 7];
            let mut scale = 1.0;
            for (k, yk) in y.iter_mut().enumerate() {
                *yk = d * smoothstep_derivative(u, k) * scale;
                scale /= self.duration;
            }
            y[0] += a;
            let (k_phi, beta) = (p.accel_per_lean(), p.flat_offset());
            let lean = [y[2] / k_phi, y[3] / k_phi, y[4] / k_phi];
            let ball = [y[0] - beta * lean[0], y[1] - beta * lean[1], y[2] - beta * lean[2]];
            let tau = p.torque_for(ball[2], lean[2]);
            (ball, lean, tau, [y[0], y[1], y[2], y[3], y[4]])
        };
        let (b0, l0, t0, f0) = plane(true);
        let (b1, l1, t1, f1) = plane(false);
        out.position = [b0[0], b1[0]];
        out.velocity = [b0[1], b1[1]];
        out.acceleration = [b0[2], b1[2]];
        out.lean = [l0[0], l1[0]];
        out.lean_rate = [l0[1], l1[1]];
        out.lean_acceleration = [l0[2], l1[2]];
        out.drive_torque = [t0, t1];
        out.flat = [f0, f1];
        out
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::params::BallbotParams;
    use ballbot_model::ballbot::Variant;
    use ballbot_model::Model;

    fn params() -> [PlanarParams; 2] {
        let m = Model::from_urdf_str(Variant::SevenDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        let p = BallbotParams::from_model(&m, &vec![0.0; m.nv()]).unwrap_or_else(|e| panic!("{e}"));
        [p.x, p.y]
    }

    #[test]
    fn boundary_conditions_are_exact() {
        // s and its derivatives: s(0) = 0, s(1) = 1, s^(k)(0) = s^(k)(1) = 0 for k = 1..4.
        for k in 0..5 {
            let (at0, at1) = (smoothstep_derivative(1e-300, k), smoothstep_derivative(1.0 - 1e-16, k));
            assert!(at0.abs() < 1e-12, "s^({k})(0) = {at0}");
            assert!((at1 - if k == 0 { 1.0 } else { 0.0 }).abs() < 1e-9, "s^({k})(1) = {at1}");
        }
        // Exactly at the polynomial's end points (no clamping): sum of coefficients.
        let c = MIN_CRACKLE;
        let at1 = |k: usize| {
            (0..5)
                .map(|i| {
                    let n = i + 5;
                    let f: f64 = (0..k).map(|j| (n - j) as f64).product();
                    c[i] * f
                })
                .sum::<f64>()
        };
        assert_eq!(at1(0), 1.0);
        for k in 1..5 {
            assert_eq!(at1(k), 0.0, "derivative {k}");
        }
        assert!(at1(5).abs() > 0.0);
        let plan =
            FlatPlan::rest_to_rest(params(), [0.2, -0.1], [1.2, 0.4], 4.0, 1.0).unwrap_or_else(|e| panic!("{e}"));
        for t in [1.0, 5.0] {
            let s = plan.sample(t);
            let want = if t < 2.0 { [0.2, -0.1] } else { [1.2, 0.4] };
            for k in 0..2 {
                assert!((s.position[k] - want[k]).abs() < 1e-12);
                assert!(s.velocity[k].abs() < 1e-12 && s.acceleration[k].abs() < 1e-12);
                assert!(s.lean[k].abs() < 1e-12 && s.lean_rate[k].abs() < 1e-12 && s.drive_torque[k].abs() < 1e-9);
            }
        }
    }

    #[test]
    fn lean_profile_reproduces_the_ball_acceleration_through_the_linear_model() {
        let pp = params();
        let plan = FlatPlan::rest_to_rest(pp, [0.0, 0.0], [1.0, -0.5], 3.0, 0.0).unwrap_or_else(|e| panic!("{e}"));
        // 1. The torque-free moment balance holds along the plan.
        for i in 0..=300 {
            let s = plan.sample(i as f64 * 0.01);
            for k in 0..2 {
                let p = &pp[k];
                let lhs =
                    (p.r * p.m11() + p.m12()) * s.acceleration[k] + (p.r * p.m12() + p.m22()) * s.lean_acceleration[k];
                let rhs = p.m_body * p.g * p.l * s.lean[k];
                assert!((lhs - rhs).abs() < 1e-9 * rhs.abs().max(1.0), "{lhs} vs {rhs}");
            }
        }
        // 2. The feed-forward torque drives the (open-loop unstable) linear model along the
        // plan: RK4 with the plan's initial state.
        for k in 0..2 {
            let p = &pp[k];
            let (a, b) = p.state_space();
            let h = 1e-4;
            let mut x = nalgebra::Vector4::zeros();
            let f = |x: &nalgebra::Vector4<f64>, t: f64| a * x + b * plan.sample(t).drive_torque[k];
            let mut worst: f64 = 0.0;
            for n in 0..30_000 {
                let t = n as f64 * h;
                let k1 = f(&x, t);
                let k2 = f(&(x + k1 * (h / 2.0)), t + h / 2.0);
                let k3 = f(&(x + k2 * (h / 2.0)), t + h / 2.0);
                let k4 = f(&(x + k3 * h), t + h);
                x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
                let s = plan.sample(t + h);
                worst = worst.max((x[0] - s.position[k]).abs()).max((x[1] - s.lean[k]).abs());
            }
            println!("plane {k}: linear model driven by the plan's torque, worst deviation {worst:.2e}");
            assert!(worst < 1e-6, "{worst}");
        }
    }

    #[test]
    fn duration_for_lean_respects_the_lean() {
        let pp = params();
        let max_lean = 2f64.to_radians();
        let t = FlatPlan::duration_for_lean(&pp, [0.0, 0.0], [1.0, 0.0], max_lean).unwrap_or_else(|e| panic!("{e}"));
        let plan = FlatPlan::rest_to_rest(pp, [0.0, 0.0], [1.0, 0.0], t, 0.0).unwrap_or_else(|e| panic!("{e}"));
        let peak = (0..=1000).map(|i| plan.sample(i as f64 * t / 1000.0).lean[0].abs()).fold(0.0, f64::max);
        assert!(peak <= max_lean * (1.0 + 1e-6) && peak > 0.99 * max_lean, "{peak} in {t} s");
    }
}
