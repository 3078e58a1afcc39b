//! The "safety check" of Fig. 4.15 (4.4.1): "to ensure that no mechanical joint limits are
//! violated during operation, a unidirectional stiffening PD controller".
//!
//! Each joint has a soft limit a margin `w` inside each hard (URDF) limit. Beyond the soft
//! limit by `e > 0` the joint gets the restoring torque
//!
//! `tau = -s (k e (1 + e / w) + d max(v_out, 0))`, clipped so it never points outward,
//!
//! with `s` the outward direction (+1 at the upper limit, -1 at the lower), `v_out = s qd` the
//! outward velocity: a spring whose stiffness grows with the penetration (doubling at the hard
//! limit: "stiffening") and a damper that only brakes outward motion. It is zero inside the
//! soft limits and never pulls a joint toward a limit ("unidirectional"): moving back inward
//! is left to the nominal controller. Optionally the reference itself is clamped into the soft
//! limits, so a target beyond a limit is never commanded.

use nalgebra::SVector;

use crate::error::{check_vector, ArmsError};

/// Configuration of [`SafetyCheck`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyConfig<const N: usize> {
    /// Distance of each soft limit inside its hard limit (rad), `w`.
    pub margin: SVector<f64, N>,
    /// Spring `k` (N m/rad) and outward damper `d` (N m s/rad) beyond the soft limits.
    pub stiffness: SVector<f64, N>,
    pub damping: SVector<f64, N>,
    /// Clamp the reference position into the soft limits (and stop its outward velocity there).
    pub clamp_reference: bool,
}

/// Output of [`SafetyCheck::step`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyOutput<const N: usize> {
    /// Restoring torque (N m), zero inside the soft limits.
    pub torque: SVector<f64, N>,
    /// Joints beyond a soft limit this tick.
    pub active: [bool; N],
}

/// Unidirectional stiffening PD at the joint limits (4.4.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyCheck<const N: usize> {
    config: SafetyConfig<N>,
    soft_lower: SVector<f64, N>,
    soft_upper: SVector<f64, N>,
}

impl<const N: usize> SafetyCheck<N> {
    /// Soft limits `margin` inside the hard limits `lower`, `upper` (the URDF's). Joints
    /// without limits (infinite) never activate.
    pub fn new(lower: SVector<f64, N>, upper: SVector<f64, N>, config: SafetyConfig<N>) -> Result<Self, ArmsError> {
        check_vector("margin", &config.margin, true)?;
        check_vector("stiffness", &config.stiffness, true)?;
        check_vector("damping", &config.damping, true)?;
        for i in 0..N {
            let (lo, hi, w) = (lower[i], upper[i], config.margin[i]);
            if lo.is_nan() || hi.is_nan() || hi <= lo {
                return Err(ArmsError::OutOfRange {
                    field: "upper",
                    index: i,
                    value: hi,
                    reason: "the upper limit must be above the lower limit",
                });
            }
            if w <= 0.0 || (lo.is_finite() && hi.is_finite() && 2.0 * w >= hi - lo) {
                return Err(ArmsError::OutOfRange {
                    field: "margin",
                    index: i,
                    value: w,
                    reason: "must be positive and less than half the joint range",
                });
            }
        }
        Ok(SafetyCheck { soft_lower: lower + config.margin, soft_upper: upper - config.margin, config })
    }

    pub fn soft_lower(&self) -> &SVector<f64, N> {
        &self.soft_lower
    }
    pub fn soft_upper(&self) -> &SVector<f64, N> {
        &self.soft_upper
    }
    pub fn config(&self) -> &SafetyConfig<N> {
        &self.config
    }

    /// Restoring torque for joint positions `q` and velocities `qd`.
    pub fn step(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SafetyOutput<N> {
        let mut out = SafetyOutput { torque: SVector::zeros(), active: [false; N] };
        for (i, active) in out.active.iter_mut().enumerate() {
            let (side, e) = if q[i] > self.soft_upper[i] {
                (1.0, q[i] - self.soft_upper[i])
            } else if q[i] < self.soft_lower[i] {
                (-1.0, self.soft_lower[i] - q[i])
            } else {
                continue;
            };
            let (k, d, w) = (self.config.stiffness[i], self.config.damping[i], self.config.margin[i]);
            let outward = (side * qd[i]).max(0.0);
            let push = (k * e * (1.0 + e / w) + d * outward).max(0.0);
            out.torque[i] = -side * push;
            *active = true;
        }
        out
    }

    /// The reference clamped into the soft limits (if configured): a position beyond a limit
    /// is replaced by the limit, and there its outward velocity and acceleration by zero.
    pub fn clamp_reference(&self, q: &mut SVector<f64, N>, qd: &mut SVector<f64, N>, qdd: &mut SVector<f64, N>) {
        if !self.config.clamp_reference {
            return;
        }
        for i in 0..N {
            if q[i] >= self.soft_upper[i] {
                q[i] = self.soft_upper[i];
                qd[i] = qd[i].min(0.0);
                qdd[i] = qdd[i].min(0.0);
            } else if q[i] <= self.soft_lower[i] {
                q[i] = self.soft_lower[i];
                qd[i] = qd[i].max(0.0);
                qdd[i] = qdd[i].max(0.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn check(clamp: bool) -> SafetyCheck<2> {
        let cfg = SafetyConfig {
            margin: Vector2::new(0.1, 0.1),
            stiffness: Vector2::new(100.0, 100.0),
            damping: Vector2::new(5.0, 5.0),
            clamp_reference: clamp,
        };
        SafetyCheck::new(Vector2::new(-1.0, -0.5), Vector2::new(1.0, 2.0), cfg).unwrap()
    }

    #[test]
    fn inactive_inside_and_restoring_outside() {
        let s = check(false);
        let out = s.step(&Vector2::new(0.89, -0.39), &Vector2::new(10.0, -10.0));
        assert_eq!(out.torque, Vector2::zeros());
        assert_eq!(out.active, [false, false]);
        // 0.05 beyond the upper soft limit, at rest: -k e (1 + e / w).
        let out = s.step(&Vector2::new(0.95, 0.0), &Vector2::zeros());
        assert!((out.torque[0] + 100.0 * 0.05 * 1.5).abs() < 1e-12 && out.active[0]);
        // Lower side: pushes up; outward (negative) velocity adds damping.
        let out = s.step(&Vector2::new(0.0, -0.45), &Vector2::new(0.0, -2.0));
        assert!((out.torque[1] - (100.0 * 0.05 * 1.5 + 5.0 * 2.0)).abs() < 1e-12);
        // Stiffening: the stiffness at the hard limit is twice the initial one.
        let (a, b) = (
            s.step(&Vector2::new(0.9 + 1e-6, 0.0), &Vector2::zeros()),
            s.step(&Vector2::new(1.0, 0.0), &Vector2::zeros()),
        );
        assert!((a.torque[0] / 1e-6 + 100.0).abs() < 1e-2);
        assert!((b.torque[0] + 100.0 * 0.1 * 2.0).abs() < 1e-12);
    }

    #[test]
    fn never_pulls_toward_the_limit() {
        let s = check(false);
        for k in 0..200 {
            let q = 0.9 + 0.001 * k as f64;
            for v in [-50.0, -1.0, 0.0, 1.0, 50.0] {
                let t = s.step(&Vector2::new(q, -0.4 - 0.001 * k as f64), &Vector2::new(v, -v));
                assert!(t.torque[0] <= 0.0 && t.torque[1] >= 0.0, "q {q} v {v}: {t:?}");
                // Moving inward fast: the damper does not brake the return.
                if v < 0.0 && k > 0 {
                    assert!((t.torque[0] + 100.0 * (q - 0.9) * (1.0 + (q - 0.9) / 0.1)).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn reference_clamping() {
        let s = check(true);
        let (mut q, mut qd, mut qdd) = (Vector2::new(1.5, -3.0), Vector2::new(2.0, 1.0), Vector2::new(1.0, -1.0));
        s.clamp_reference(&mut q, &mut qd, &mut qdd);
        assert_eq!(q, Vector2::new(0.9, -0.4));
        assert_eq!(qd, Vector2::new(0.0, 1.0));
        assert_eq!(qdd, Vector2::new(0.0, 0.0));
        let (mut q2, mut qd2, mut qdd2) = (Vector2::new(1.5, -3.0), Vector2::new(2.0, 1.0), Vector2::new(1.0, -1.0));
        check(false).clamp_reference(&mut q2, &mut qd2, &mut qdd2);
        assert_eq!(q2, Vector2::new(1.5, -3.0));
    }

    #[test]
    fn configs_are_validated() {
        let cfg = SafetyConfig {
            margin: Vector2::new(0.1, 2.0),
            stiffness: Vector2::new(1.0, 1.0),
            damping: Vector2::new(0.0, 0.0),
            clamp_reference: true,
        };
        assert!(matches!(
            SafetyCheck::new(Vector2::new(-1.0, -1.0), Vector2::new(1.0, 1.0), cfg),
            Err(ArmsError::OutOfRange { field: "margin", index: 1, .. })
        ));
        let cfg = SafetyConfig { margin: Vector2::new(0.1, 0.1), stiffness: Vector2::new(-1.0, 1.0), ..cfg };
        assert!(matches!(
            SafetyCheck::new(Vector2::new(-1.0, -1.0), Vector2::new(1.0, 1.0), cfg),
            Err(ArmsError::Negative { field: "stiffness", index: 0, .. })
        ));
        // Unlimited joints are accepted and never activate.
        let cfg = SafetyConfig { stiffness: Vector2::new(1.0, 1.0), ..cfg };
        let s = SafetyCheck::new(Vector2::new(f64::NEG_INFINITY, -1.0), Vector2::new(f64::INFINITY, 1.0), cfg).unwrap();
        assert!(!s.step(&Vector2::new(1e9, 0.0), &Vector2::zeros()).active[0]);
    }
}
