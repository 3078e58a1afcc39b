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
//!
//! A spring the 250 Hz loop can sample is weaker than the controller's own drive, so in the
//! zone the check also governs the nominal torque `tau_n` (the controller's torque less its
//! model torque): its outward part is cut by the fraction `min(1, 2 e / w)`, so from halfway
//! into the zone on nothing but the model torque and the check push the joint, and a joint
//! driven into the zone comes to rest there, `w / 2` inside its hard limit. Where the caller
//! knows the arm's inertia, [`SafetyCheck::acceleration_cut`] also cuts the outward
//! acceleration that the other joints' torques drive through it.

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
    /// Time constant (s) of the viscous stop that the nominal damping and the check's damper
    /// give a joint, `m / (K_d + d)` over its inertia `m`: a joint moving toward a limit
    /// faster than its distance to the soft limit over this time has its outward drive cut, so
    /// the dampers stop it in that distance; zero disables braking.
    pub braking_time: SVector<f64, N>,
    /// Clamp the reference position into the soft limits (and stop its outward velocity there).
    pub clamp_reference: bool,
}

/// Output of [`SafetyCheck::step`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyOutput<const N: usize> {
    /// Torque to add to the controller's (N m): the restoring PD less the governed part of the
    /// nominal torque; zero inside the soft limits.
    pub torque: SVector<f64, N>,
    /// Joints beyond a soft limit this tick.
    pub active: [bool; N],
    /// The limit each governed joint is beyond or brakes toward: +1 upper, -1 lower, 0 neither.
    pub side: SVector<f64, N>,
}

impl<const N: usize> SafetyOutput<N> {
    /// Nothing to add: every joint inside its soft limits.
    pub fn inactive() -> Self {
        SafetyOutput { torque: SVector::zeros(), active: [false; N], side: SVector::zeros() }
    }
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
        check_vector("braking_time", &config.braking_time, true)?;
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

    /// The limit joint `i` is beyond or brakes toward (+1 upper, -1 lower) and how far beyond
    /// its soft limit it is (rad, zero while it brakes inside).
    fn governs(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>, i: usize) -> Option<(f64, f64)> {
        if q[i] > self.soft_upper[i] {
            return Some((1.0, q[i] - self.soft_upper[i]));
        }
        if q[i] < self.soft_lower[i] {
            return Some((-1.0, self.soft_lower[i] - q[i]));
        }
        let to_soft = if qd[i] > 0.0 { self.soft_upper[i] - q[i] } else { q[i] - self.soft_lower[i] };
        let tb = self.config.braking_time[i];
        (tb > 0.0 && qd[i].abs() * tb > to_soft).then_some((qd[i].signum(), 0.0))
    }

    /// The limit each joint is beyond or brakes toward (+1 upper, -1 lower, 0 neither).
    pub fn zone(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>) -> SVector<f64, N> {
        SVector::from_fn(|i, _| self.governs(q, qd, i).map_or(0.0, |(side, _)| side))
    }

    /// Torque to add to the nominal torque `nominal` (the controller's, less its model torque)
    /// at joint positions `q` and velocities `qd`.
    pub fn step(&self, q: &SVector<f64, N>, qd: &SVector<f64, N>, nominal: &SVector<f64, N>) -> SafetyOutput<N> {
        let mut out = SafetyOutput::inactive();
        for (i, active) in out.active.iter_mut().enumerate() {
            let Some((side, e)) = self.governs(q, qd, i) else { continue };
            let (k, d, w) = (self.config.stiffness[i], self.config.damping[i], self.config.margin[i]);
            let outward = (side * qd[i]).max(0.0);
            let push = if e > 0.0 { (k * e * (1.0 + e / w) + d * outward).max(0.0) } else { d * outward };
            let governed = (side * nominal[i]).max(0.0) * cut(e, w);
            out.torque[i] = -side * (push + governed);
            out.side[i] = side;
            *active = e > 0.0;
        }
        out
    }

    /// The change of the joint accelerations `qdd` (what the whole torque gives through the
    /// arm's inertia) that cuts each governed joint's outward acceleration by the fraction that
    /// [`step`](Self::step) cuts its nominal torque, zero on the other joints: the torque
    /// `M dqdd` stops what the other joints' torques drive through the coupling of `M`, and
    /// leaves their own motion as it was.
    pub fn acceleration_cut(
        &self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        qdd: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        SVector::from_fn(|i, _| match self.governs(q, qd, i) {
            Some((side, e)) => -side * (side * qdd[i]).max(0.0) * cut(e, self.config.margin[i]),
            None => 0.0,
        })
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

/// The fraction of a governed joint's outward drive that is cut, `e` beyond its soft limit of
/// margin `w`: all of it while it brakes inside; beyond, growing to all of it halfway in.
fn cut(e: f64, w: f64) -> f64 {
    if e > 0.0 {
        (2.0 * e / w).min(1.0)
    } else {
        1.0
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
            braking_time: Vector2::zeros(),
            clamp_reference: clamp,
        };
        SafetyCheck::new(Vector2::new(-1.0, -0.5), Vector2::new(1.0, 2.0), cfg).unwrap()
    }

    #[test]
    fn inactive_inside_and_restoring_outside() {
        let s = check(false);
        let out = s.step(&Vector2::new(0.89, -0.39), &Vector2::new(10.0, -10.0), &Vector2::zeros());
        assert_eq!(out.torque, Vector2::zeros());
        assert_eq!(out.active, [false, false]);
        // 0.05 beyond the upper soft limit, at rest: -k e (1 + e / w).
        let out = s.step(&Vector2::new(0.95, 0.0), &Vector2::zeros(), &Vector2::zeros());
        assert!((out.torque[0] + 100.0 * 0.05 * 1.5).abs() < 1e-12 && out.active[0]);
        // Lower side: pushes up; outward (negative) velocity adds damping.
        let out = s.step(&Vector2::new(0.0, -0.45), &Vector2::new(0.0, -2.0), &Vector2::zeros());
        assert!((out.torque[1] - (100.0 * 0.05 * 1.5 + 5.0 * 2.0)).abs() < 1e-12);
        // Stiffening: the stiffness at the hard limit is twice the initial one.
        let (a, b) = (
            s.step(&Vector2::new(0.9 + 1e-6, 0.0), &Vector2::zeros(), &Vector2::zeros()),
            s.step(&Vector2::new(1.0, 0.0), &Vector2::zeros(), &Vector2::zeros()),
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
                let t = s.step(&Vector2::new(q, -0.4 - 0.001 * k as f64), &Vector2::new(v, -v), &Vector2::zeros());
                assert!(t.torque[0] <= 0.0 && t.torque[1] >= 0.0, "q {q} v {v}: {t:?}");
                // Moving inward fast: the damper does not brake the return.
                if v < 0.0 && k > 0 {
                    assert!((t.torque[0] + 100.0 * (q - 0.9) * (1.0 + (q - 0.9) / 0.1)).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn the_outward_nominal_torque_is_cut_to_nothing_halfway_into_the_zone() {
        let s = check(false);
        let nominal = Vector2::new(40.0, -40.0);
        assert_eq!(s.step(&Vector2::new(0.5, 0.0), &Vector2::zeros(), &nominal), SafetyOutput::inactive());
        for e in [0.0125, 0.025, 0.05, 0.1, 0.15] {
            let out = s.step(&Vector2::new(0.9 + e, -0.4 - e), &Vector2::zeros(), &nominal);
            let spring = 100.0 * e * (1.0 + e / 0.1);
            let kept = 40.0 * (1.0 - 2.0 * e / 0.1).max(0.0);
            assert!((nominal[0] + out.torque[0] - (kept - spring)).abs() < 1e-9, "e {e}: {out:?}");
            assert!((nominal[1] + out.torque[1] - (spring - kept)).abs() < 1e-9, "e {e}: {out:?}");
            assert_eq!(out.side, Vector2::new(1.0, -1.0));
        }
        // An inward nominal torque is left to act.
        let out = s.step(&Vector2::new(0.95, 0.0), &Vector2::zeros(), &Vector2::new(-40.0, 0.0));
        assert!((out.torque[0] + 100.0 * 0.05 * 1.5).abs() < 1e-12);
    }

    #[test]
    fn a_joint_too_fast_to_stop_in_its_distance_is_braked() {
        let cfg = SafetyConfig { braking_time: Vector2::new(0.1, 0.1), ..*check(false).config() };
        let s = SafetyCheck::new(Vector2::new(-1.0, -0.5), Vector2::new(1.0, 2.0), cfg).unwrap();
        let nominal = Vector2::new(40.0, 0.0);
        // 0.4 rad from the soft limit the dampers stop 3.9 rad/s within 0.39 rad: left alone.
        let slow = s.step(&Vector2::new(0.5, 0.0), &Vector2::new(3.9, 0.0), &nominal);
        assert_eq!(slow, SafetyOutput::inactive());
        // At 4.1 rad/s the outward drive is cut and the check's damper brakes too.
        let fast = s.step(&Vector2::new(0.5, 0.0), &Vector2::new(4.1, 0.0), &nominal);
        assert!((fast.torque[0] + 40.0 + 5.0 * 4.1).abs() < 1e-12, "{fast:?}");
        assert_eq!((fast.active[0], fast.side[0]), (false, 1.0));
        assert_eq!(s.zone(&Vector2::new(0.5, 0.0), &Vector2::new(4.1, 0.0)), Vector2::new(1.0, 0.0));
        // Moving away from the nearer limit, or pushed inward, is never braked.
        let away = s.step(&Vector2::new(0.5, 0.0), &Vector2::new(-9.0, 0.0), &Vector2::new(-40.0, 0.0));
        assert_eq!(away, SafetyOutput::inactive());
        let inward = s.step(&Vector2::new(0.5, 0.0), &Vector2::new(4.1, 0.0), &Vector2::new(-40.0, 0.0));
        assert!((inward.torque[0] + 5.0 * 4.1).abs() < 1e-12);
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
            braking_time: Vector2::new(0.0, 0.0),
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
        assert!(!s.step(&Vector2::new(1e9, 0.0), &Vector2::zeros(), &Vector2::zeros()).active[0]);
    }

    #[test]
    fn the_outward_acceleration_of_a_governed_joint_is_cut_and_no_other_joint_moves() {
        let s = check(false);
        let qdd = Vector2::new(3.0, -2.0);
        // Both inside and slow: nothing to cut.
        assert_eq!(s.acceleration_cut(&Vector2::new(0.5, 0.5), &Vector2::zeros(), &qdd), Vector2::zeros());
        // Joint 0 a quarter into its upper zone, accelerating outward: half of it is cut; an
        // inward acceleration is left alone, and joint 1 (inside) keeps its own.
        let half = s.acceleration_cut(&Vector2::new(0.925, 0.5), &Vector2::zeros(), &qdd);
        assert!((half[0] + 1.5).abs() < 1e-12 && half[1] == 0.0, "{half:?}");
        let inward = s.acceleration_cut(&Vector2::new(0.95, 0.5), &Vector2::zeros(), &Vector2::new(-3.0, 0.0));
        assert_eq!(inward, Vector2::zeros());
        // From halfway in, all of it; joint 1 at its lower hard limit, accelerating down, too.
        let all = s.acceleration_cut(&Vector2::new(1.0, -0.5), &Vector2::zeros(), &qdd);
        assert!((all[0] + 3.0).abs() < 1e-12 && (all[1] - 2.0).abs() < 1e-12, "{all:?}");
    }
}
