//! The immutable kinematic tree: joints (one coordinate each), bodies with their inertias,
//! frames for every URDF link and joint.

use std::collections::HashMap;

use nalgebra::{Matrix3, Matrix6, Vector3};

use crate::error::ModelError;
use crate::spatial::{axis_angle, Inertia, Motion, Se3};

/// Kind of a moving joint. Every moving joint has one coordinate: `nq == nv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, within position limits.
    Revolute,
    /// Rotation about the axis without position limits (one angle, not Pinocchio's cos/sin).
    Continuous,
    /// Translation along the axis.
    Prismatic,
}

impl JointKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
        }
    }
}

/// Axis of a joint, specialised when it is a signed coordinate axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AxisKind {
    /// `sign * e_x`, `sign * e_y`, `sign * e_z` (the sign is folded into the coordinate).
    X(i8),
    Y(i8),
    Z(i8),
    General,
}

impl AxisKind {
    pub(crate) fn of(axis: &Vector3<f64>) -> AxisKind {
        let sign = |x: f64| if x > 0.0 { 1 } else { -1 };
        match (axis.x, axis.y, axis.z) {
            (x, y, z) if y == 0.0 && z == 0.0 && x.abs() == 1.0 => AxisKind::X(sign(x)),
            (x, y, z) if x == 0.0 && z == 0.0 && y.abs() == 1.0 => AxisKind::Y(sign(y)),
            (x, y, z) if x == 0.0 && y == 0.0 && z.abs() == 1.0 => AxisKind::Z(sign(z)),
            _ => AxisKind::General,
        }
    }
}

/// A moving joint and the body it carries (its child link with every link fixed to it).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Unit axis in the joint frame.
    pub axis: Vector3<f64>,
    /// The axis, specialised for the joint transform.
    pub axis_kind: AxisKind,
    /// Body this joint hangs from: 0 is the fixed root (universe), `k + 1` is joint `k`'s body.
    pub parent: usize,
    /// Placement of the joint frame in the parent body's frame at zero coordinate.
    pub placement: Se3,
    /// Inertia of the body carried by the joint, in the joint frame.
    pub inertia: Inertia,
    /// URDF link that moves with this joint.
    pub child_link: String,
    /// Position limits (infinite for continuous joints).
    pub lower: f64,
    pub upper: f64,
    /// Effort limit (N or N m) and velocity limit (m/s or rad/s) from the URDF.
    pub effort: f64,
    pub velocity: f64,
}

/// What a frame stands for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameKind {
    /// A URDF link.
    Link,
    /// A moving URDF joint.
    Joint,
    /// A fixed URDF joint.
    FixedJoint,
}

/// Index of a frame in `Model::frames()`.
pub type FrameId = usize;

/// A point mass fixed in a body (e.g. a payload held at a hand).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PointMass {
    /// The body it is fixed to (a frame's `body`).
    pub body: usize,
    /// Its position in the body's frame (m).
    pub point: Vector3<f64>,
    /// Its mass (kg).
    pub mass: f64,
}

/// A named frame rigidly attached to a body.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub name: String,
    pub kind: FrameKind,
    /// Body the frame is fixed to (0: the fixed root).
    pub body: usize,
    /// Placement of the frame in the body's frame.
    pub placement: Se3,
}

/// Immutable kinematic and inertial description of a robot (Pinocchio's `Model`). Joints are
/// in depth-first order over the URDF tree, children in document order; joint `k` moves
/// coordinate `k` and body `k + 1`.
#[derive(Clone, Debug)]
pub struct Model {
    pub(crate) name: String,
    pub(crate) root_link: String,
    pub(crate) joints: Vec<Joint>,
    pub(crate) frames: Vec<Frame>,
    pub(crate) frame_index: HashMap<String, FrameId>,
    pub(crate) joint_index: HashMap<String, usize>,
    /// Parent body of each body (`parents[0] == 0`).
    pub(crate) parents: Vec<usize>,
    /// Motion subspace of each body's joint in its joint frame (`subspaces[0]` unused).
    pub(crate) subspaces: Vec<Motion>,
    /// Inertia of each body in its frame (`inertias[0]` is the root's, which never moves).
    pub(crate) inertias: Vec<Inertia>,
    /// The same inertias as 6x6 matrices.
    pub(crate) inertia_matrices: Vec<Matrix6<f64>>,
    /// Reflected rotor inertia on each coordinate, added to the mass matrix diagonal
    /// (Pinocchio's `armature`).
    pub(crate) armature: Vec<f64>,
    pub(crate) gravity: Vector3<f64>,
    pub(crate) total_mass: f64,
}

impl Model {
    /// Name of the robot from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Name of the root link (fixed to the world).
    pub fn root_link(&self) -> &str {
        &self.root_link
    }
    /// Number of position coordinates (equal to `nv`).
    pub fn nq(&self) -> usize {
        self.joints.len()
    }
    /// Number of velocity coordinates.
    pub fn nv(&self) -> usize {
        self.joints.len()
    }
    /// Moving joints in coordinate order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
    /// Names of the moving joints in coordinate order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }
    /// Coordinate index of the joint named `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint_index.get(name).copied()
    }
    /// All frames: every link and every joint of the URDF.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }
    pub fn frame_names(&self) -> Vec<&str> {
        self.frames.iter().map(|f| f.name.as_str()).collect()
    }
    /// Frame called `name`; a link wins over a joint of the same name.
    pub fn frame_id(&self, name: &str) -> Option<FrameId> {
        self.frame_index.get(name).copied()
    }
    /// Frame called `name`, or an error that names it.
    pub fn frame(&self, name: &str) -> Result<FrameId, ModelError> {
        self.frame_id(name).ok_or_else(|| ModelError::UnknownFrame { name: name.to_owned() })
    }
    /// Total mass of the moving bodies (the root link is fixed and not counted, as in Pinocchio).
    pub fn total_mass(&self) -> f64 {
        self.total_mass
    }
    /// Gravity acceleration in the world frame (default `[0, 0, -9.81]`).
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }
    pub fn set_gravity(&mut self, g: Vector3<f64>) {
        self.gravity = g;
    }
    /// Parent body of body `b` (0 is the fixed root).
    pub fn parent(&self, body: usize) -> usize {
        self.parents.get(body).copied().unwrap_or(0)
    }
    /// Inertia of body `b` in its own frame.
    pub fn body_inertia(&self, body: usize) -> Option<&Inertia> {
        self.inertias.get(body)
    }
    /// Lower position limits in coordinate order.
    pub fn lower_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.lower).collect()
    }
    /// Upper position limits in coordinate order.
    pub fn upper_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.upper).collect()
    }
    /// Effort limits in coordinate order.
    pub fn effort_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.effort).collect()
    }
    /// Velocity limits in coordinate order.
    pub fn velocity_limits(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.velocity).collect()
    }
    /// Armature (reflected inertia added to the diagonal of the mass matrix) per coordinate.
    pub fn armature(&self) -> &[f64] {
        &self.armature
    }
    /// Set the armature of coordinate `joint`; it must be finite and non-negative.
    pub fn set_armature(&mut self, joint: usize, value: f64) -> Result<(), ModelError> {
        if !(value.is_finite() && value >= 0.0) {
            let name = self.joints.get(joint).map(|j| j.name.clone()).unwrap_or_default();
            return Err(ModelError::InvalidArmature { joint: name, value });
        }
        match self.armature.get_mut(joint) {
            Some(slot) => {
                *slot = value;
                Ok(())
            }
            None => Err(ModelError::DimensionMismatch { argument: "joint", expected: self.joints.len(), got: joint }),
        }
    }
    /// Replace the inertia of body `body` (1..=nv, in the body frame), e.g. to attach a
    /// payload. The total mass follows.
    pub fn set_body_inertia(&mut self, body: usize, inertia: Inertia) -> Result<(), ModelError> {
        if body == 0 || body > self.joints.len() {
            return Err(ModelError::DimensionMismatch { argument: "body", expected: self.joints.len(), got: body });
        }
        let finite = inertia.mass.is_finite()
            && inertia.com.iter().all(|x| x.is_finite())
            && inertia.rot_com.iter().all(|x| x.is_finite());
        if !finite || inertia.mass < 0.0 {
            return Err(ModelError::NegativeMass {
                link: self.joints[body - 1].child_link.clone(),
                mass: inertia.mass,
            });
        }
        self.inertias[body] = inertia;
        self.inertia_matrices[body] = inertia.to_matrix();
        self.joints[body - 1].inertia = inertia;
        self.total_mass = self.inertias.iter().skip(1).map(|i| i.mass).sum();
        Ok(())
    }
    /// Number of bodies including the fixed root.
    pub(crate) fn nbodies(&self) -> usize {
        self.joints.len() + 1
    }

    /// Placement of body `b` in its parent body for coordinate `q` (`liMi`).
    #[inline]
    pub(crate) fn joint_transform(&self, joint: &Joint, q: f64) -> Se3 {
        let pl = &joint.placement;
        match joint.kind {
            JointKind::Revolute | JointKind::Continuous => {
                let r = &pl.rot;
                let rot = match joint.axis_kind {
                    AxisKind::X(s) => {
                        let (sn, c) = (q * f64::from(s)).sin_cos();
                        let (c1, c2) = (r.column(1), r.column(2));
                        Matrix3::from_columns(&[r.column(0).into(), c1 * c + c2 * sn, c2 * c - c1 * sn])
                    }
                    AxisKind::Y(s) => {
                        let (sn, c) = (q * f64::from(s)).sin_cos();
                        let (c0, c2) = (r.column(0), r.column(2));
                        Matrix3::from_columns(&[c0 * c - c2 * sn, r.column(1).into(), c0 * sn + c2 * c])
                    }
                    AxisKind::Z(s) => {
                        let (sn, c) = (q * f64::from(s)).sin_cos();
                        let (c0, c1) = (r.column(0), r.column(1));
                        Matrix3::from_columns(&[c0 * c + c1 * sn, c1 * c - c0 * sn, r.column(2).into()])
                    }
                    AxisKind::General => r * axis_angle(&joint.axis, q),
                };
                Se3 { rot, trans: pl.trans }
            }
            JointKind::Prismatic => Se3 { rot: pl.rot, trans: pl.trans + pl.rot * (joint.axis * q) },
        }
    }

    pub(crate) fn check_len(&self, argument: &'static str, x: &[f64]) -> Result<(), ModelError> {
        if x.len() == self.joints.len() {
            Ok(())
        } else {
            Err(ModelError::DimensionMismatch { argument, expected: self.joints.len(), got: x.len() })
        }
    }

    /// Unit axis of the joint of body `b`, in its frame.
    #[inline]
    pub(crate) fn subspaces_axis(&self, b: usize) -> Vector3<f64> {
        let s = &self.subspaces[b];
        if s.ang.norm_squared() > 0.0 {
            s.ang
        } else {
            s.lin
        }
    }

    pub(crate) fn check_data(&self, data: &crate::data::Data) -> Result<(), ModelError> {
        let nb = self.nbodies();
        if data.o_m_i.len() == nb && data.o_m_f.len() == self.frames.len() && data.tau.len() == self.joints.len() {
            Ok(())
        } else {
            Err(ModelError::DataMismatch { data_bodies: data.o_m_i.len(), model_bodies: nb })
        }
    }

    pub(crate) fn check_frame(&self, frame: FrameId) -> Result<&Frame, ModelError> {
        self.frames.get(frame).ok_or(ModelError::FrameOutOfRange { index: frame, count: self.frames.len() })
    }
}
