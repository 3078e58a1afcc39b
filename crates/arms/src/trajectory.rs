//! Joint-space trajectories for the scenario arm motions (3.3.1 "0 -> 80 deg in 2.5 s",
//! 4.6.2 arm extensions and flexions, the choreography): quintic (minimum-jerk) segments
//! through a fixed-capacity list of waypoints with hold times, re-planned from the current
//! position, velocity and acceleration when a new target arrives, so the reference never
//! jumps. Sampling at a time `t` is arithmetic on fixed-size values: no allocation.

use nalgebra::SVector;

use crate::error::{check_vector, positive, ArmsError};

/// Position, velocity and acceleration of `N` joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSample<const N: usize> {
    pub q: SVector<f64, N>,
    pub qd: SVector<f64, N>,
    pub qdd: SVector<f64, N>,
}

impl<const N: usize> JointSample<N> {
    /// At rest at `q`.
    pub fn at_rest(q: SVector<f64, N>) -> Self {
        JointSample { q, qd: SVector::zeros(), qdd: SVector::zeros() }
    }
}

/// Peak velocity of a rest-to-rest minimum-jerk move of `distance` in `duration`:
/// `15/8 d / T`.
pub const MIN_JERK_PEAK_VELOCITY: f64 = 15.0 / 8.0;
/// Peak acceleration factor of a rest-to-rest minimum-jerk move: `10 / sqrt(3) d / T^2`.
pub const MIN_JERK_PEAK_ACCELERATION: f64 = 5.773_502_691_896_258;

/// The normalised rest-to-rest minimum-jerk profile at one instant: `f(s)` and its first and
/// second derivatives in `s`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MinJerkProfile {
    pub position: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

/// eq. 5.37 from rest to rest in normalised time `s` (clamped to `[0, 1]`): `f = s^3 (10 - 15 s
/// + 6 s^2)`, `f' = 30 s^2 (1 - s)^2`, `f'' = 60 s (1 - s) (1 - 2 s)`; a move of `d` in `T`
/// is `d f`, `d f' / T`, `d f'' / T^2`.
#[inline]
pub fn min_jerk_profile(s: f64) -> MinJerkProfile {
    let s = s.clamp(0.0, 1.0);
    MinJerkProfile {
        position: s * s * s * (10.0 - 15.0 * s + 6.0 * s * s),
        velocity: 30.0 * s * s * (1.0 - s) * (1.0 - s),
        acceleration: 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    }
}

/// Shortest rest-to-rest minimum-jerk duration for `distance` within `max_velocity` and
/// `max_acceleration` (either may be infinite).
pub fn min_jerk_duration(distance: f64, max_velocity: f64, max_acceleration: f64) -> f64 {
    let d = distance.abs();
    let tv = MIN_JERK_PEAK_VELOCITY * d / max_velocity;
    let ta = (MIN_JERK_PEAK_ACCELERATION * d / max_acceleration).sqrt();
    tv.max(ta)
}

/// Quintic polynomial segment (SPEC §5: eq. 5.37 is 5th order) from a start state to an end
/// state in `duration`: the minimum-jerk profile when both ends are at rest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quintic<const N: usize> {
    t0: f64,
    duration: f64,
    /// Coefficients in normalised time `s = (t - t0) / T`: `q(s) = sum c_i s^i`.
    c: [SVector<f64, N>; 6],
}

impl<const N: usize> Quintic<N> {
    /// A segment that stays at `q` for ever.
    pub fn constant(t0: f64, q: SVector<f64, N>) -> Self {
        let z = SVector::zeros();
        Quintic { t0, duration: 1.0, c: [q, z, z, z, z, z] }
    }

    /// The quintic matching position, velocity and acceleration at both ends.
    pub fn new(t0: f64, from: &JointSample<N>, to: &JointSample<N>, duration: f64) -> Result<Self, ArmsError> {
        positive("duration", duration)?;
        if !t0.is_finite() {
            return Err(ArmsError::NotFinite { field: "t0", index: 0, value: t0 });
        }
        for (field, v) in [
            ("from.q", &from.q),
            ("from.qd", &from.qd),
            ("from.qdd", &from.qdd),
            ("to.q", &to.q),
            ("to.qd", &to.qd),
            ("to.qdd", &to.qdd),
        ] {
            check_vector(field, v, false)?;
        }
        let t = duration;
        let c0 = from.q;
        let c1 = from.qd * t;
        let c2 = from.qdd * (0.5 * t * t);
        let d = to.q - c0 - c1 - c2;
        let e = to.qd * t - c1 - c2 * 2.0;
        let f = to.qdd * (t * t) - c2 * 2.0;
        let c3 = d * 10.0 - e * 4.0 + f * 0.5;
        let c4 = d * -15.0 + e * 7.0 - f;
        let c5 = d * 6.0 - e * 3.0 + f * 0.5;
        Ok(Quintic { t0, duration, c: [c0, c1, c2, c3, c4, c5] })
    }

    /// Rest-to-rest minimum-jerk move from `from` to `to`.
    pub fn min_jerk(t0: f64, from: SVector<f64, N>, to: SVector<f64, N>, duration: f64) -> Result<Self, ArmsError> {
        Quintic::new(t0, &JointSample::at_rest(from), &JointSample::at_rest(to), duration)
    }

    pub fn start_time(&self) -> f64 {
        self.t0
    }
    pub fn end_time(&self) -> f64 {
        self.t0 + self.duration
    }

    /// State at time `t`: the start state before `t0`; after the end, the end state moved on
    /// at its end velocity (at rest for minimum-jerk moves).
    pub fn sample(&self, t: f64) -> JointSample<N> {
        let [c0, c1, c2, c3, c4, c5] = &self.c;
        let inv = 1.0 / self.duration;
        if t.is_nan() || t <= self.t0 {
            return JointSample { q: *c0, qd: c1 * inv, qdd: c2 * (2.0 * inv * inv) };
        }
        let s = (t - self.t0) * inv;
        if s > 1.0 + 1e-12 {
            let q1 = c0 + c1 + c2 + c3 + c4 + c5;
            let v1 = (c1 + c2 * 2.0 + c3 * 3.0 + c4 * 4.0 + c5 * 5.0) * inv;
            return JointSample { q: q1 + v1 * (t - self.end_time()), qd: v1, qdd: SVector::zeros() };
        }
        let s = s.min(1.0);
        let q = c0 + (c1 + (c2 + (c3 + (c4 + c5 * s) * s) * s) * s) * s;
        let dq = c1 + (c2 * 2.0 + (c3 * 3.0 + (c4 * 4.0 + c5 * (5.0 * s)) * s) * s) * s;
        let ddq = c2 * 2.0 + (c3 * 6.0 + (c4 * 12.0 + c5 * (20.0 * s)) * s) * s;
        JointSample { q, qd: dq * inv, qdd: ddq * (inv * inv) }
    }
}

/// A target of the trajectory: reach `q` in `duration` seconds, then stay `hold` seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint<const N: usize> {
    pub q: SVector<f64, N>,
    pub duration: f64,
    pub hold: f64,
}

impl<const N: usize> Waypoint<N> {
    pub fn new(q: SVector<f64, N>, duration: f64, hold: f64) -> Self {
        Waypoint { q, duration, hold }
    }
}

/// Minimum-jerk trajectory through up to `M` waypoints with hold times: the first segment
/// starts from the state the trajectory was planned from (continuous position, velocity and
/// acceleration), each later one from rest at the previous waypoint. After the last waypoint
/// it stays there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointTrajectory<const N: usize, const M: usize> {
    segments: [Quintic<N>; M],
    holds: [f64; M],
    len: usize,
    rest: SVector<f64, N>,
}

impl<const N: usize, const M: usize> JointTrajectory<N, M> {
    /// Stay at `q`.
    pub fn hold(q: SVector<f64, N>) -> Self {
        JointTrajectory { segments: [Quintic::constant(0.0, q); M], holds: [0.0; M], len: 0, rest: q }
    }

    /// Plan from state `from` at time `t0` through `waypoints`.
    pub fn plan(t0: f64, from: &JointSample<N>, waypoints: &[Waypoint<N>]) -> Result<Self, ArmsError> {
        let mut out = JointTrajectory::hold(from.q);
        out.set(t0, from, waypoints)?;
        Ok(out)
    }

    fn set(&mut self, t0: f64, from: &JointSample<N>, waypoints: &[Waypoint<N>]) -> Result<(), ArmsError> {
        if waypoints.len() > M {
            return Err(ArmsError::TooManyWaypoints { count: waypoints.len(), capacity: M });
        }
        let mut segments = self.segments;
        let mut holds = [0.0; M];
        let mut start = *from;
        let mut t = t0;
        for (k, w) in waypoints.iter().enumerate() {
            if !(w.hold.is_finite() && w.hold >= 0.0) {
                return Err(ArmsError::Negative { field: "waypoint.hold", index: k, value: w.hold });
            }
            let seg = Quintic::new(t, &start, &JointSample::at_rest(w.q), w.duration)?;
            if let (Some(s), Some(h)) = (segments.get_mut(k), holds.get_mut(k)) {
                *s = seg;
                *h = w.hold;
            }
            start = JointSample::at_rest(w.q);
            t = seg.end_time() + w.hold;
        }
        check_vector("from.q", &from.q, false)?;
        self.segments = segments;
        self.holds = holds;
        self.len = waypoints.len();
        self.rest = if waypoints.is_empty() { from.q } else { start.q };
        Ok(())
    }

    /// Re-plan at time `t` from the trajectory's own state at `t` (no jump in position,
    /// velocity or acceleration). On error the trajectory is unchanged.
    pub fn replan(&mut self, t: f64, waypoints: &[Waypoint<N>]) -> Result<(), ArmsError> {
        let now = self.sample(t);
        self.set(t, &now, waypoints)
    }

    /// Re-plan at time `t` from a measured state (e.g. after the arm was pushed off the
    /// reference, so that the new reference starts where the arm is).
    pub fn replan_from(&mut self, t: f64, from: &JointSample<N>, waypoints: &[Waypoint<N>]) -> Result<(), ArmsError> {
        self.set(t, from, waypoints)
    }

    /// A new single target: reach `q` in `duration` from the current reference state.
    pub fn retarget(&mut self, t: f64, q: SVector<f64, N>, duration: f64) -> Result<(), ArmsError> {
        self.replan(t, &[Waypoint::new(q, duration, 0.0)])
    }

    /// Reference at time `t`.
    pub fn sample(&self, t: f64) -> JointSample<N> {
        let mut active: Option<(&Quintic<N>, f64)> = None;
        for (seg, hold) in self.segments.iter().zip(self.holds.iter()).take(self.len) {
            if active.is_some() && t < seg.start_time() {
                break;
            }
            active = Some((seg, *hold));
        }
        match active {
            None => JointSample::at_rest(self.rest),
            Some((seg, _)) => {
                if t <= seg.end_time() {
                    seg.sample(t)
                } else {
                    // Holding at the waypoint (the segment ends at rest).
                    JointSample::at_rest(seg.sample(seg.end_time()).q)
                }
            }
        }
    }

    /// Time the last hold ends (the plan's start time if there are no waypoints).
    pub fn end_time(&self) -> f64 {
        match self.len.checked_sub(1).and_then(|k| self.segments.get(k).zip(self.holds.get(k))) {
            Some((seg, hold)) => seg.end_time() + hold,
            None => f64::NEG_INFINITY,
        }
    }

    /// Number of waypoints planned.
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// The final waypoint (where the trajectory comes to rest).
    pub fn final_position(&self) -> SVector<f64, N> {
        self.rest
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector1, Vector2};

    const DEG: f64 = std::f64::consts::PI / 180.0;

    #[test]
    fn min_jerk_profile_boundary_values_and_peaks() {
        let q = Quintic::min_jerk(1.0, Vector1::new(0.0), Vector1::new(80.0 * DEG), 2.5).unwrap();
        let s0 = q.sample(1.0);
        let s1 = q.sample(3.5);
        assert_eq!(s0.q[0], 0.0);
        assert!((s1.q[0] - 80.0 * DEG).abs() < 1e-12 && s1.qd[0].abs() < 1e-12 && s1.qdd[0].abs() < 1e-9);
        let mid = q.sample(2.25);
        assert!((mid.q[0] - 40.0 * DEG).abs() < 1e-12);
        assert!((mid.qd[0] - MIN_JERK_PEAK_VELOCITY * 80.0 * DEG / 2.5).abs() < 1e-12);
        // The classical profile 10 s^3 - 15 s^4 + 6 s^5.
        for k in 0..=50 {
            let s = k as f64 / 50.0;
            let x = q.sample(1.0 + 2.5 * s).q[0] / (80.0 * DEG);
            assert!((x - (10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5))).abs() < 1e-12);
        }
        // Peak acceleration at s = 1/2 - sqrt(3)/6.
        let s = 0.5 - 3f64.sqrt() / 6.0;
        let a = q.sample(1.0 + 2.5 * s).qdd[0];
        assert!((a - MIN_JERK_PEAK_ACCELERATION * 80.0 * DEG / 6.25).abs() < 1e-9);
        assert!(
            (min_jerk_duration(80.0 * DEG, MIN_JERK_PEAK_VELOCITY * 80.0 * DEG / 2.5, f64::INFINITY) - 2.5).abs()
                < 1e-12
        );
    }

    #[test]
    fn the_normalised_profile_is_the_rest_to_rest_quintic() {
        let q = Quintic::min_jerk(0.0, Vector1::new(0.0), Vector1::new(1.0), 1.0).unwrap();
        for k in 0..=40 {
            let s = k as f64 / 40.0;
            let (p, exact) = (min_jerk_profile(s), q.sample(s));
            assert!((p.position - exact.q[0]).abs() < 1e-14, "s {s}");
            assert!((p.velocity - exact.qd[0]).abs() < 1e-13, "s {s}");
            assert!((p.acceleration - exact.qdd[0]).abs() < 1e-12, "s {s}");
        }
        // Clamped outside the move: at rest at either end.
        assert_eq!(min_jerk_profile(-0.5), MinJerkProfile::default());
        assert_eq!(min_jerk_profile(1.5), MinJerkProfile { position: 1.0, velocity: 0.0, acceleration: 0.0 });
    }

    #[test]
    fn general_quintic_matches_both_end_states_and_derivatives_are_consistent() {
        let from = JointSample { q: Vector2::new(0.3, -1.0), qd: Vector2::new(0.5, 2.0), qdd: Vector2::new(-3.0, 1.0) };
        let to = JointSample { q: Vector2::new(1.0, 0.0), qd: Vector2::new(0.0, -0.4), qdd: Vector2::new(0.2, 0.0) };
        let seg = Quintic::new(0.5, &from, &to, 1.7).unwrap();
        let a = seg.sample(0.5);
        let b = seg.sample(2.2);
        for (x, y) in [(a.q, from.q), (a.qd, from.qd), (a.qdd, from.qdd), (b.q, to.q), (b.qd, to.qd), (b.qdd, to.qdd)] {
            assert!((x - y).amax() < 1e-9, "{x} vs {y}");
        }
        // Finite differences of q and qd.
        let h = 1e-6;
        for &t in &[0.7, 1.3, 2.0] {
            let (m, p, c) = (seg.sample(t - h), seg.sample(t + h), seg.sample(t));
            assert!(((p.q - m.q) / (2.0 * h) - c.qd).amax() < 1e-6);
            assert!(((p.qd - m.qd) / (2.0 * h) - c.qdd).amax() < 1e-5);
        }
    }

    #[test]
    fn waypoints_with_holds_lift_hold_and_back() {
        // "0 -> 80 deg in 2.5 s, hold 3 s, back in 2.5 s".
        let up = Vector1::new(80.0 * DEG);
        let traj = JointTrajectory::<1, 4>::plan(
            0.0,
            &JointSample::at_rest(Vector1::new(0.0)),
            &[Waypoint::new(up, 2.5, 3.0), Waypoint::new(Vector1::new(0.0), 2.5, 0.0)],
        )
        .unwrap();
        assert_eq!(traj.len(), 2);
        assert!((traj.end_time() - 8.0).abs() < 1e-12);
        assert_eq!(traj.sample(-1.0).q[0], 0.0);
        assert!((traj.sample(1.25).q[0] - 40.0 * DEG).abs() < 1e-12);
        for t in [2.5, 3.0, 5.5] {
            let s = traj.sample(t);
            assert!((s.q[0] - up[0]).abs() < 1e-12 && s.qd[0].abs() < 1e-12, "t {t}: {s:?}");
        }
        assert!((traj.sample(6.75).q[0] - 40.0 * DEG).abs() < 1e-12);
        assert!(traj.sample(8.0).q[0].abs() < 1e-12 && traj.sample(100.0).q[0].abs() < 1e-12);
        // Continuity everywhere on a fine grid (no jump at the segment boundaries).
        let mut prev = traj.sample(0.0);
        for k in 1..=9000 {
            let s = traj.sample(k as f64 * 1e-3);
            assert!((s.q - prev.q).amax() < 2e-3 && (s.qd - prev.qd).amax() < 5e-3);
            prev = s;
        }
    }

    #[test]
    fn replanning_mid_motion_never_jumps() {
        let mut traj = JointTrajectory::<2, 3>::plan(
            0.0,
            &JointSample::at_rest(Vector2::zeros()),
            &[Waypoint::new(Vector2::new(1.0, -0.5), 2.0, 1.0)],
        )
        .unwrap();
        let t = 0.8;
        let before = traj.sample(t);
        assert!(before.qd.amax() > 0.1);
        traj.retarget(t, Vector2::new(-0.4, 0.2), 1.5).unwrap();
        let after = traj.sample(t);
        assert!(
            (after.q - before.q).amax() < 1e-12
                && (after.qd - before.qd).amax() < 1e-12
                && (after.qdd - before.qdd).amax() < 1e-9
        );
        let end = traj.sample(t + 1.5);
        assert!((end.q - Vector2::new(-0.4, 0.2)).amax() < 1e-12 && end.qd.amax() < 1e-12);
        // A bad request leaves the plan as it was.
        let saved = traj;
        assert!(matches!(
            traj.retarget(1.0, Vector2::new(0.0, f64::NAN), 1.0),
            Err(ArmsError::NotFinite { field: "to.q", index: 1, .. })
        ));
        assert!(matches!(
            traj.retarget(1.0, Vector2::zeros(), 0.0),
            Err(ArmsError::NotPositive { field: "duration", .. })
        ));
        let w = [Waypoint::new(Vector2::zeros(), 1.0, 0.0); 4];
        assert!(matches!(traj.replan(1.0, &w), Err(ArmsError::TooManyWaypoints { count: 4, capacity: 3 })));
        assert_eq!(traj, saved);
    }

    #[test]
    fn empty_trajectory_holds() {
        let traj = JointTrajectory::<2, 2>::hold(Vector2::new(0.1, 0.2));
        assert_eq!(traj.sample(3.0), JointSample::at_rest(Vector2::new(0.1, 0.2)));
        assert!(traj.is_empty());
    }
}
