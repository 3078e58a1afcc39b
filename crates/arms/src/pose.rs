//! End-effector poses, the orientation error of eqs. 5.13-5.14, minimum-jerk pose splines with
//! slerp orientation (5.3.7) and the dual-arm object frame (5.5.3).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3, Vector6};

use crate::error::ArmsError;
use crate::trajectory::{min_jerk_profile, JointSample, MinJerkProfile, Quintic};

/// A world-frame pose: position and orientation (`[x, y, z, w]` quaternion, SPEC.md §3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub position: Vector3<f64>,
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    pub fn new(position: Vector3<f64>, orientation: UnitQuaternion<f64>) -> Pose {
        Pose { position, orientation }
    }

    /// Pose from a position and a raw quaternion `[x, y, z, w]`, which must be finite and of
    /// unit norm within `1e-6` (it is not silently normalised).
    pub fn from_parts(position: [f64; 3], quaternion: [f64; 4]) -> Result<Pose, ArmsError> {
        for (index, &value) in position.iter().enumerate() {
            if !value.is_finite() {
                return Err(ArmsError::NotFinite { field: "position", index, value });
            }
        }
        for (index, &value) in quaternion.iter().enumerate() {
            if !value.is_finite() {
                return Err(ArmsError::NotFinite { field: "quaternion", index, value });
            }
        }
        let [x, y, z, w] = quaternion;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        let norm = q.norm();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(ArmsError::NonUnitQuaternion { norm });
        }
        Ok(Pose { position: Vector3::from(position), orientation: UnitQuaternion::new_unchecked(q) })
    }

    /// Pose from a rotation matrix and a position.
    pub fn from_rotation(rotation: &Matrix3<f64>, position: Vector3<f64>) -> Pose {
        Pose {
            position,
            orientation: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*rotation)),
        }
    }

    /// Every entry finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().chain(self.orientation.coords.iter()).all(|x| x.is_finite())
    }
}

/// Orientation error (eqs. 5.13-5.14): `e_theta = R_ee eps`, `eps` the vector part of the unit
/// quaternion of `R_d^e = R_ee^T R_d`, taken with a non-negative scalar part (the shorter way).
/// It is `sin(theta / 2)` times the rotation axis (world frame) that turns `R_ee` into `R_d`.
pub fn orientation_error(actual: &UnitQuaternion<f64>, desired: &UnitQuaternion<f64>) -> Vector3<f64> {
    let rel = actual.inverse() * desired;
    let eps = if rel.w < 0.0 { -rel.imag() } else { rel.imag() };
    actual * eps
}

/// Angle (rad) between two orientations.
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

/// Pose error `e_x = [p_d - p; e_theta]` (eq. 5.11 with the restoring sign, SPEC.md §5).
pub fn pose_error(actual: &Pose, desired: &Pose) -> Vector6<f64> {
    let el = desired.position - actual.position;
    let eo = orientation_error(&actual.orientation, &desired.orientation);
    Vector6::new(el.x, el.y, el.z, eo.x, eo.y, eo.z)
}

/// A reference sample: pose, twist and acceleration (`[linear; angular]`, world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSample {
    pub pose: Pose,
    pub twist: Vector6<f64>,
    pub acceleration: Vector6<f64>,
}

/// Minimum-jerk pose spline (5.3.7): position by a quintic (eq. 5.37 when it starts at rest),
/// orientation by slerp along a minimum-jerk profile. Re-planned from the current reference
/// sample, so a new target never makes the reference jump: position, velocity and acceleration
/// stay continuous; the orientation stays continuous and its rate restarts from the new
/// profile (zero at the start of the new segment).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseSpline {
    position: Quintic<3>,
    start: UnitQuaternion<f64>,
    /// Rotation axis (world frame) and angle from `start` to the goal.
    axis: Vector3<f64>,
    angle: f64,
    t0: f64,
    duration: f64,
    goal: Pose,
}

impl PoseSpline {
    /// Stay at `pose`.
    pub fn hold(t: f64, pose: Pose) -> PoseSpline {
        PoseSpline {
            position: Quintic::constant(t, pose.position),
            start: pose.orientation,
            axis: Vector3::x(),
            angle: 0.0,
            t0: t,
            duration: 1.0,
            goal: pose,
        }
    }

    /// From the sample `from` at time `t0` to rest at `goal` in `duration` seconds.
    pub fn plan(t0: f64, from: &PoseSample, goal: Pose, duration: f64) -> Result<PoseSpline, ArmsError> {
        let start = JointSample {
            q: from.pose.position,
            qd: from.twist.fixed_rows::<3>(0).into_owned(),
            qdd: from.acceleration.fixed_rows::<3>(0).into_owned(),
        };
        let position = Quintic::new(t0, &start, &JointSample::at_rest(goal.position), duration)?;
        let rel = from.pose.orientation.inverse() * goal.orientation;
        let (axis, angle) =
            rel.axis_angle().map_or((Vector3::x(), 0.0), |(a, angle)| (from.pose.orientation * a.into_inner(), angle));
        Ok(PoseSpline { position, start: from.pose.orientation, axis, angle, t0, duration, goal })
    }

    /// The reference at time `t`.
    pub fn sample(&self, t: f64) -> PoseSample {
        let p = self.position.sample(t);
        let s = if t.is_finite() { (t - self.t0) / self.duration } else { 0.0 };
        let MinJerkProfile { position: f, velocity: df, acceleration: ddf } = min_jerk_profile(s);
        let inv = 1.0 / self.duration;
        let orientation =
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(self.axis), f * self.angle) * self.start;
        let w = self.axis * (self.angle * df * inv);
        let dw = self.axis * (self.angle * ddf * inv * inv);
        PoseSample {
            pose: Pose { position: p.q, orientation },
            twist: Vector6::new(p.qd.x, p.qd.y, p.qd.z, w.x, w.y, w.z),
            acceleration: Vector6::new(p.qdd.x, p.qdd.y, p.qdd.z, dw.x, dw.y, dw.z),
        }
    }

    pub fn goal(&self) -> &Pose {
        &self.goal
    }
    pub fn end_time(&self) -> f64 {
        self.t0 + self.duration
    }
}

/// Duration of a minimum-jerk pose move within a peak linear speed `v_peak` (m/s) and a peak
/// rotation rate `w_peak` (rad/s), at least `min_duration`: the peak of eq. 5.38 is
/// `15/8 d / T`.
pub fn pose_move_duration(from: &Pose, to: &Pose, v_peak: f64, w_peak: f64, min_duration: f64) -> f64 {
    let d = (to.position - from.position).norm();
    let a = from.orientation.angle_to(&to.orientation);
    (1.875 * d / v_peak).max(1.875 * a / w_peak).max(min_duration)
}

/// The dual-arm object frame (5.5.3): a pose of the point between both hands and the hands'
/// separation along the object's y axis (left hand at `+y`). The hands mirror each other
/// through the object's x-z plane: `R_left = R_obj S R_grasp S`, `R_right = R_obj R_grasp`,
/// `S = diag(1, -1, 1)`, with `R_grasp` the right hand's orientation in the object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectFrame {
    pub pose: Pose,
    pub separation: f64,
    /// Right hand's orientation in the object frame.
    pub grasp: UnitQuaternion<f64>,
}

impl ObjectFrame {
    /// Validated: finite pose, non-negative finite separation.
    pub fn new(pose: Pose, separation: f64, grasp: UnitQuaternion<f64>) -> Result<ObjectFrame, ArmsError> {
        if !pose.is_finite() {
            return Err(ArmsError::NotFinite { field: "object pose", index: 0, value: f64::NAN });
        }
        if !(separation.is_finite() && separation >= 0.0) {
            return Err(ArmsError::Negative { field: "separation", index: 0, value: separation });
        }
        Ok(ObjectFrame { pose, separation, grasp })
    }

    /// The object frame of two hand poses: midpoint, separation, and the orientation of the
    /// right hand's frame with its y axis turned to point from the right hand to the left.
    pub fn from_hands(left: &Pose, right: &Pose) -> ObjectFrame {
        let d = left.position - right.position;
        let separation = d.norm();
        let y = if separation > 1e-9 { d / separation } else { right.orientation * Vector3::y() };
        // Keep the right hand's x axis as well as it goes, orthogonal to y.
        let x0 = right.orientation * Vector3::x();
        let x = (x0 - y * x0.dot(&y)).try_normalize(1e-9).unwrap_or_else(|| y.cross(&Vector3::z()).normalize());
        let z = x.cross(&y);
        let obj =
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])));
        let grasp = obj.inverse() * right.orientation;
        ObjectFrame {
            pose: Pose { position: 0.5 * (left.position + right.position), orientation: obj },
            separation,
            grasp,
        }
    }

    /// The hand poses (left, right).
    pub fn hands(&self) -> (Pose, Pose) {
        let r = self.pose.orientation;
        let half = r * Vector3::new(0.0, 0.5 * self.separation, 0.0);
        let s = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let g = self.grasp.to_rotation_matrix().into_inner();
        let left_local = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(s * g * s));
        (
            Pose { position: self.pose.position + half, orientation: r * left_local },
            Pose { position: self.pose.position - half, orientation: r * self.grasp },
        )
    }
}

/// Stay-at-rest sample of `pose`.
pub fn at_rest(pose: Pose) -> PoseSample {
    PoseSample { pose, twist: Vector6::zeros(), acceleration: Vector6::zeros() }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rot(axis: Vector3<f64>, angle: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle)
    }

    #[test]
    fn orientation_error_is_half_angle_sine_about_the_world_axis() {
        let a = rot(Vector3::new(0.3, -0.2, 1.0), 0.7);
        let turn = rot(Vector3::y(), 0.4);
        let d = turn * a;
        let e = orientation_error(&a, &d);
        assert!((e - Vector3::y() * (0.2f64).sin()).norm() < 1e-12, "{e}");
        // The shorter way: a turn of 350 deg reads as -10 deg.
        let e2 = orientation_error(&a, &(rot(Vector3::y(), 350f64.to_radians()) * a));
        assert!(e2.y < 0.0);
    }

    #[test]
    fn pose_from_parts_rejects_non_unit_and_nan_quaternions() {
        assert!(matches!(Pose::from_parts([0.0; 3], [0.0, 0.0, 0.0, 1.1]), Err(ArmsError::NonUnitQuaternion { .. })));
        assert!(matches!(
            Pose::from_parts([0.0, f64::NAN, 0.0], [0.0, 0.0, 0.0, 1.0]),
            Err(ArmsError::NotFinite { .. })
        ));
        assert!(Pose::from_parts([0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]).is_ok());
    }

    #[test]
    fn spline_is_min_jerk_from_rest_and_slerps_the_orientation() {
        let from = Pose::new(Vector3::new(0.4, -0.3, 1.0), UnitQuaternion::identity());
        let goal = Pose::new(Vector3::new(0.5, -0.1, 1.2), rot(Vector3::y(), std::f64::consts::FRAC_PI_2));
        let s = PoseSpline::plan(1.0, &at_rest(from), goal, 4.0).unwrap();
        let mid = s.sample(3.0);
        // eq. 5.37 at t/d = 1/2: halfway; eq. 5.38: peak speed 15/8 d / T.
        assert!((mid.pose.position - 0.5 * (from.position + goal.position)).norm() < 1e-12);
        let v = (goal.position - from.position).norm() * 1.875 / 4.0;
        assert!((mid.twist.fixed_rows::<3>(0).norm() - v).abs() < 1e-12);
        assert!((mid.pose.orientation.angle() - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let end = s.sample(5.0 + 1.0);
        assert!((end.pose.position - goal.position).norm() < 1e-12);
        assert!(end.pose.orientation.angle_to(&goal.orientation) < 1e-12);
        // Angular velocity agrees with the difference of orientations.
        let h = 1e-6;
        let (a, b) = (s.sample(2.0), s.sample(2.0 + h));
        let w = (b.pose.orientation * a.pose.orientation.inverse()).scaled_axis() / h;
        assert!((w - a.twist.fixed_rows::<3>(3)).norm() < 1e-5, "{w}");
    }

    #[test]
    fn re_planning_mid_move_keeps_position_and_velocity_continuous() {
        let from = Pose::new(Vector3::new(0.4, -0.3, 1.0), UnitQuaternion::identity());
        let goal = Pose::new(Vector3::new(0.6, -0.3, 1.0), rot(Vector3::z(), 0.5));
        let s = PoseSpline::plan(0.0, &at_rest(from), goal, 2.0).unwrap();
        let now = s.sample(0.8);
        let other = Pose::new(Vector3::new(0.4, 0.0, 1.3), rot(Vector3::x(), -0.3));
        let s2 = PoseSpline::plan(0.8, &now, other, 2.0).unwrap();
        let next = s2.sample(0.8);
        assert!((next.pose.position - now.pose.position).norm() < 1e-12);
        assert!((next.twist.fixed_rows::<3>(0) - now.twist.fixed_rows::<3>(0)).norm() < 1e-12);
        assert!(next.pose.orientation.angle_to(&now.pose.orientation) < 1e-12);
    }

    #[test]
    fn object_frame_mirrors_the_hands_and_round_trips() {
        let obj = ObjectFrame::new(
            Pose::new(Vector3::new(0.5, 0.0, 1.1), rot(Vector3::z(), 0.3)),
            0.4,
            rot(Vector3::x(), -std::f64::consts::FRAC_PI_2),
        )
        .unwrap();
        let (l, r) = obj.hands();
        assert!(((l.position - r.position).norm() - 0.4).abs() < 1e-12);
        // Mirrored palms: each hand's z axis (palm normal) mirrors the other's through the
        // object's x-z plane.
        let to_obj = obj.pose.orientation.inverse();
        let zl = to_obj * (l.orientation * Vector3::z());
        let zr = to_obj * (r.orientation * Vector3::z());
        assert!((zl - Vector3::new(zr.x, -zr.y, zr.z)).norm() < 1e-12);
        let back = ObjectFrame::from_hands(&l, &r);
        assert!((back.pose.position - obj.pose.position).norm() < 1e-12);
        assert!((back.separation - 0.4).abs() < 1e-12);
        let (l2, r2) = back.hands();
        assert!(l2.orientation.angle_to(&l.orientation) < 1e-9 && r2.orientation.angle_to(&r.orientation) < 1e-9);
        assert!(ObjectFrame::new(obj.pose, -0.1, obj.grasp).is_err());
    }
}
