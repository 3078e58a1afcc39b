//! The CMU ballbot's description, in one place: its variants and their URDFs, the coordinates
//! as every crate indexes them (SPEC.md §3, eq. 5.3 / 6.1: `q = [ball x, ball y, lean x,
//! lean y, yaw, left arm, right arm]`), which arm is which, the ball radius and the actuator
//! limits (`Robot`).

use nalgebra::Vector3;

use crate::data::Data;
use crate::error::ModelError;
use crate::model::{FrameId, Model};

/// Ball position x, y (prismatic), lean x, lean y (revolute), yaw (continuous).
pub const BALL_X: usize = 0;
pub const BALL_Y: usize = 1;
pub const LEAN_X: usize = 2;
pub const LEAN_Y: usize = 3;
pub const YAW: usize = 4;
/// First arm coordinate; the left arm comes first, then the right.
pub const ARM0: usize = 5;
/// Number of base coordinates.
pub const NB: usize = 5;
/// Largest number of arm joints (two 7-DOF arms).
pub const MAX_ARM: usize = 14;
/// Largest number of coordinates of a shipped ballbot.
pub const MAX_NV: usize = NB + MAX_ARM;
/// URDF joint names of the base coordinates, in coordinate order.
pub const BASE_JOINTS: [&str; NB] = ["ball_x", "ball_y", "lean_x", "lean_y", "yaw"];

/// Which robot: the ballbot with two 7-DOF arms (ch. 4-6) or with two 2-DOF arms (ch. 3).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    SevenDof,
    TwoDof,
}

impl Variant {
    /// The URDF shipped in `robots/`.
    pub const fn urdf(&self) -> &'static str {
        match self {
            Variant::SevenDof => include_str!("../../../robots/cmu_ballbot_7dof.urdf"),
            Variant::TwoDof => include_str!("../../../robots/cmu_ballbot_2dof.urdf"),
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            Variant::SevenDof => "7dof",
            Variant::TwoDof => "2dof",
        }
    }
    pub fn parse(s: &str) -> Option<Variant> {
        match s {
            "7dof" => Some(Variant::SevenDof),
            "2dof" => Some(Variant::TwoDof),
            _ => None,
        }
    }
    /// Joints per arm.
    pub fn arm_dof(&self) -> usize {
        match self {
            Variant::SevenDof => 7,
            Variant::TwoDof => 2,
        }
    }
}

/// Ball radius the thesis gives (2.2: 185 mm); both URDFs put the `ball_x` joint this high.
pub const BALL_RADIUS: f64 = 0.185;
/// Table 4.3: peak output torque of the 7-DOF arm's joints 1-7 (N m), the URDF's `effort`.
pub const ARM_PEAK_TORQUE: [f64; 7] = [120.0, 120.0, 100.8, 100.8, 19.0, 19.0, 19.0];
/// Table 4.3: maximum velocity of the 7-DOF arm's joints 1-7 (rpm), the URDF's `velocity` in rad/s.
pub const ARM_MAX_RPM: [f64; 7] = [21.0, 21.0, 34.0, 34.0, 85.0, 85.0, 85.0];

/// Ball radius (m): the height of the `ball_x` joint above the floor (2.2: 185 mm); 0 if the
/// model has no joints, which `ActuatorLimits::from_model` rejects.
pub fn ball_radius(model: &Model) -> f64 {
    model.joints().get(BALL_X).map_or(0.0, |j| j.placement.trans.z)
}

/// The output limits of one actuator.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ActuatorLimit {
    /// Peak torque (N m).
    pub torque: f64,
    /// Maximum velocity (rad/s).
    pub velocity: f64,
}

/// The actuator limits of a ballbot, read from its URDF's `<limit>` elements: the 7-DOF arm
/// joints' are Table 4.3's (peak torque, maximum velocity); the drive's, the yaw motor's and
/// the 2-DOF arms' are assumed (`robots/README.md`: the thesis gives no data for them).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatorLimits {
    /// The drive (IMBD) per axis, at the ball: the `ball_x` force effort times the ball radius
    /// (ball torque, N m) and the `ball_x` speed over the radius (ball rate, rad/s).
    pub drive: ActuatorLimit,
    /// The yaw motor: the `yaw` joint's effort and velocity.
    pub yaw: ActuatorLimit,
    /// The arm joints in coordinate order, left arm first; `arm_joints` of them are used.
    arm: [ActuatorLimit; MAX_ARM],
    arm_joints: usize,
}

impl ActuatorLimits {
    /// The limits of a ballbot model: base coordinates first (`BASE_JOINTS`), a positive ball
    /// radius, then at most `MAX_ARM` arm joints.
    pub fn from_model(model: &Model) -> Result<ActuatorLimits, ModelError> {
        if let Some((joint, index)) = base_mismatch(model) {
            return Err(ModelError::NotABallbot { joint, index });
        }
        let r = ball_radius(model);
        if !(r.is_finite() && r > 0.0) {
            return Err(ModelError::BallRadius { value: r });
        }
        let joints = model.joints();
        // base_mismatch found every base joint at its coordinate.
        let (Some(ball), Some(yaw)) = (joints.get(BALL_X), joints.get(YAW)) else {
            return Err(ModelError::NotABallbot { joint: "yaw", index: YAW });
        };
        let arms = joints.get(ARM0..).unwrap_or_default();
        if arms.len() > MAX_ARM {
            return Err(ModelError::ArmJoints { got: arms.len(), max: MAX_ARM });
        }
        let mut arm = [ActuatorLimit::default(); MAX_ARM];
        for (limit, j) in arm.iter_mut().zip(arms) {
            *limit = ActuatorLimit { torque: j.effort, velocity: j.velocity };
        }
        Ok(ActuatorLimits {
            drive: ActuatorLimit { torque: ball.effort * r, velocity: ball.velocity / r },
            yaw: ActuatorLimit { torque: yaw.effort, velocity: yaw.velocity },
            arm,
            arm_joints: arms.len(),
        })
    }

    /// The arm joints' limits in coordinate order (left arm, then right).
    pub fn arm(&self) -> &[ActuatorLimit] {
        self.arm.get(..self.arm_joints).unwrap_or_default()
    }
}

/// The robot's description the simulator, the controllers and the supervisor share: which
/// variant, its ball radius and its actuator limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Robot {
    pub variant: Variant,
    /// Ball radius (m, 2.2: 185 mm).
    pub ball_radius: f64,
    pub limits: ActuatorLimits,
}

impl Robot {
    /// The description of a shipped variant, from its URDF.
    pub fn new(variant: Variant) -> Result<Robot, ModelError> {
        Robot::from_model(&Model::from_urdf_str(variant.urdf())?, variant)
    }

    /// The description of a ballbot model with `variant`'s arms (e.g. a shipped URDF with
    /// other inertias).
    pub fn from_model(model: &Model, variant: Variant) -> Result<Robot, ModelError> {
        let limits = ActuatorLimits::from_model(model)?;
        let nv = NB + 2 * variant.arm_dof();
        if model.nv() != nv {
            return Err(ModelError::VariantMismatch { variant: variant.name(), nv, got: model.nv() });
        }
        Ok(Robot { variant, ball_radius: ball_radius(model), limits })
    }
}

/// The first base joint that is missing or not at its coordinate, with that coordinate.
pub fn base_mismatch(model: &Model) -> Option<(&'static str, usize)> {
    BASE_JOINTS
        .iter()
        .enumerate()
        .find(|(index, joint)| model.joint_index(joint) != Some(*index))
        .map(|(index, joint)| (*joint, index))
}

/// Which arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Arm {
    Left,
    Right,
}

impl Arm {
    pub const BOTH: [Arm; 2] = [Arm::Left, Arm::Right];
    /// Prefix of the arm's joint and frame names in the URDFs (`left_j1`, `ee_left`).
    pub fn prefix(&self) -> &'static str {
        match self {
            Arm::Left => "left",
            Arm::Right => "right",
        }
    }
}

/// The body's tilt from the vertical (rad) for the leans about x and y: the angle between the
/// body axis and the world z axis.
pub fn tilt(lean_x: f64, lean_y: f64) -> f64 {
    (lean_x.cos() * lean_y.cos()).clamp(-1.0, 1.0).acos()
}

/// Where a plank carried across both forearms rests on `arm` (4.6.2.4): the point `fraction`
/// of the way from the elbow (`j4`) to the wrist (`j6`) joint on a 7-DOF arm (elbow to wrist
/// 353.5 mm, Table 4.2), on the distal forearm link `link5`; along the tube (`link2` to the
/// end effector) on a 2-DOF arm. 0.5 is the forearm midpoint. Returned as the link's frame and
/// the point in that frame's coordinates.
pub fn forearm_point(model: &Model, arm: Arm, fraction: f64) -> Result<(FrameId, Vector3<f64>), ModelError> {
    if !(0.0..=1.0).contains(&fraction) {
        return Err(ModelError::OutOfRange {
            element: format!("{} forearm point", arm.prefix()),
            field: "fraction (0 elbow .. 1 wrist)",
            value: fraction,
            max: 1.0,
        });
    }
    let side = arm.prefix();
    let seven = model.joint_index(&format!("{side}_j5")).is_some();
    let (link, from, to) = if seven {
        (format!("{side}_link5"), format!("{side}_j4"), format!("{side}_j6"))
    } else {
        (format!("{side}_link2"), format!("{side}_link2"), format!("ee_{side}"))
    };
    let (link, from, to) = (model.frame(&link)?, model.frame(&from)?, model.frame(&to)?);
    let mut data = Data::new(model);
    model.forward_kinematics(&mut data, &vec![0.0; model.nv()])?;
    let place = |f: FrameId| {
        data.frame_placement(f).copied().ok_or(ModelError::FrameOutOfRange { index: f, count: model.frames().len() })
    };
    let (a, b) = (place(from)?.trans, place(to)?.trans);
    Ok((link, place(link)?.inverse().act_point(&(a + (b - a) * fraction))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_robots_carry_the_thesis_values() {
        for variant in [Variant::SevenDof, Variant::TwoDof] {
            let robot = Robot::new(variant).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(robot.ball_radius, BALL_RADIUS);
            assert_eq!(robot.limits.arm().len(), 2 * variant.arm_dof());
            // robots/README.md: 500 N ball force and 40 N m yaw torque, assumed.
            assert_eq!(robot.limits.drive.torque, 500.0 * BALL_RADIUS);
            assert_eq!(robot.limits.yaw.torque, 40.0);
        }
        let seven = Robot::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
        let (left, right) = seven.limits.arm().split_at(7);
        for side in [left, right] {
            for ((limit, torque), rpm) in side.iter().zip(ARM_PEAK_TORQUE).zip(ARM_MAX_RPM) {
                assert_eq!(limit.torque, torque);
                // The URDF rounds the rad/s to 10 digits.
                assert!((limit.velocity - rpm * std::f64::consts::TAU / 60.0).abs() < 1e-9, "{limit:?}");
            }
        }
    }

    #[test]
    fn a_model_that_is_not_the_variant_is_rejected() {
        let two = Model::from_urdf_str(Variant::TwoDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(
            Robot::from_model(&two, Variant::SevenDof),
            Err(ModelError::VariantMismatch { nv: 19, got: 9, .. })
        ));
        let arm = r#"<robot name="arm"><link name="a"/><link name="b"><inertial><mass value="1"/>
            <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
            <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
            <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
        let arm = Model::from_urdf_str(arm).unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(ActuatorLimits::from_model(&arm), Err(ModelError::NotABallbot { joint: "ball_x", index: 0 })));
    }

    #[test]
    fn forearm_points_of_the_shipped_robots() {
        let seven = Model::from_urdf_str(Variant::SevenDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        let two = Model::from_urdf_str(Variant::TwoDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        for (model, arm_length) in [(&seven, 0.3535), (&two, 0.56)] {
            let mut data = Data::new(model);
            model.forward_kinematics(&mut data, &vec![0.0; model.nv()]).unwrap_or_else(|e| panic!("{e}"));
            for arm in Arm::BOTH {
                let side = arm.prefix();
                let (a, b) = if model.nv() == 19 {
                    (format!("{side}_j4"), format!("{side}_j6"))
                } else {
                    (format!("{side}_link2"), format!("ee_{side}"))
                };
                let pa = data
                    .frame_placement(model.frame(&a).unwrap_or_else(|e| panic!("{e}")))
                    .map(|m| m.trans)
                    .unwrap_or_default();
                let pb = data
                    .frame_placement(model.frame(&b).unwrap_or_else(|e| panic!("{e}")))
                    .map(|m| m.trans)
                    .unwrap_or_default();
                // The elbow is off-centre, so the joint origins are a little further apart than
                // the Table 4.2 length.
                assert!(((pb - pa).norm() - arm_length).abs() < 0.01, "{}", (pb - pa).norm());
                for fraction in [0.0, 0.5, 0.8, 1.0] {
                    let (frame, point) = forearm_point(model, arm, fraction).unwrap_or_else(|e| panic!("{e}"));
                    let world =
                        data.frame_placement(frame).map(|m| m.act_point(&point)).unwrap_or_else(|| panic!("no frame"));
                    assert!(
                        ((world - pa).norm() - fraction * (pb - pa).norm()).abs() < 1e-12
                            && ((world - pa).norm() + (world - pb).norm() - (pb - pa).norm()).abs() < 1e-12
                    );
                }
            }
            for bad in [-0.1, 1.5, f64::NAN] {
                assert!(matches!(forearm_point(model, Arm::Left, bad), Err(ModelError::OutOfRange { .. })), "{bad}");
            }
        }
    }
}
