//! The CMU ballbot's coordinates as every crate indexes them (SPEC.md §3, eq. 5.3 / 6.1):
//! `q = [ball x, ball y, lean x, lean y, yaw, left arm, right arm]`, and which arm is which.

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
    pub fn urdf(&self) -> &'static str {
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
