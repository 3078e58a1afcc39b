//! URDF -> `Model`. The XML is read twice: `roxmltree` checks the structure and names every
//! element it rejects, then urdf-rs reads the values, which are validated here (urdf-rs fills
//! silent defaults and does no topology check).

use std::collections::{HashMap, HashSet};

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::error::ModelError;
use crate::model::{Frame, FrameKind, Joint, JointKind, Model};
use crate::spatial::{rpy, Inertia, Motion, Se3};

const KNOWN_JOINT_TYPES: [&str; 7] =
    ["revolute", "continuous", "prismatic", "fixed", "floating", "planar", "spherical"];

impl Model {
    /// Load a model from a URDF file.
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>) -> Result<Model, ModelError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ModelError::Io { path: path.display().to_string(), reason: e.to_string() })?;
        Model::from_urdf_str(&text)
    }

    /// Load a model from URDF text.
    pub fn from_urdf_str(text: &str) -> Result<Model, ModelError> {
        let limits = check_structure(text)?;
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Xml { reason: e.to_string() })?;
        build(&robot, &limits)
    }
}

/// Structural pass over the raw XML; returns, per joint name, whether it has a `<limit>`.
fn check_structure(text: &str) -> Result<HashMap<String, bool>, ModelError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| ModelError::Xml { reason: e.to_string() })?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(ModelError::NotARobot { found: root.tag_name().name().to_owned() });
    }
    let mut links = HashSet::new();
    let mut has_limit = HashMap::new();
    let mut n_links = 0usize;
    for (i, node) in root.children().filter(|n| n.is_element()).enumerate() {
        match node.tag_name().name() {
            "link" => {
                n_links += 1;
                let name = node.attribute("name").ok_or_else(|| ModelError::MissingAttribute {
                    element: format!("<link> #{}", i + 1),
                    attribute: "name",
                })?;
                if !links.insert(name.to_owned()) {
                    return Err(ModelError::DuplicateLink { link: name.to_owned() });
                }
            }
            "joint" => {
                let name = node.attribute("name").ok_or_else(|| ModelError::MissingAttribute {
                    element: format!("<joint> #{}", i + 1),
                    attribute: "name",
                })?;
                let kind = node.attribute("type").ok_or_else(|| ModelError::MissingAttribute {
                    element: format!("joint `{name}`"),
                    attribute: "type",
                })?;
                if !KNOWN_JOINT_TYPES.contains(&kind) {
                    return Err(ModelError::UnknownJointType { joint: name.to_owned(), kind: kind.to_owned() });
                }
                for (child, attr) in [("parent", "link"), ("child", "link")] {
                    let el = node.children().find(|c| c.has_tag_name(child)).ok_or_else(|| {
                        ModelError::MissingAttribute {
                            element: format!("joint `{name}`"),
                            attribute: child_attr_name(child),
                        }
                    })?;
                    if el.attribute(attr).is_none() {
                        return Err(ModelError::MissingAttribute {
                            element: format!("<{child}> of joint `{name}`"),
                            attribute: "link",
                        });
                    }
                }
                let limit = node.children().any(|c| c.has_tag_name("limit"));
                if has_limit.insert(name.to_owned(), limit).is_some() {
                    return Err(ModelError::DuplicateJoint { joint: name.to_owned() });
                }
            }
            _ => {}
        }
    }
    if n_links == 0 {
        return Err(ModelError::NoLinks);
    }
    Ok(has_limit)
}

fn child_attr_name(child: &str) -> &'static str {
    if child == "parent" {
        "parent"
    } else {
        "child"
    }
}

fn finite3(v: &[f64; 3], element: &str, field: &'static str) -> Result<Vector3<f64>, ModelError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(Vector3::new(v[0], v[1], v[2]))
    } else {
        Err(ModelError::NonFinite { element: element.to_owned(), field })
    }
}

/// Largest magnitude accepted for a length (m), a mass (kg) or an inertia (kg m^2): beyond
/// it the algorithms' products overflow, and no robot is that big.
const MAX_MAGNITUDE: f64 = 1e6;

fn within(x: f64, element: &str, field: &'static str) -> Result<(), ModelError> {
    if x.abs() <= MAX_MAGNITUDE {
        Ok(())
    } else {
        Err(ModelError::OutOfRange { element: element.to_owned(), field, value: x, max: MAX_MAGNITUDE })
    }
}

fn pose(p: &urdf_rs::Pose, element: &str) -> Result<Se3, ModelError> {
    let xyz = finite3(&p.xyz.0, element, "origin xyz")?;
    for x in xyz.iter() {
        within(*x, element, "origin xyz")?;
    }
    let r = finite3(&p.rpy.0, element, "origin rpy")?;
    Ok(Se3::new(rpy(r.x, r.y, r.z), xyz))
}

/// Inertia of a link in the link frame, validated.
fn link_inertia(link: &urdf_rs::Link) -> Result<Inertia, ModelError> {
    let element = format!("link `{}`", link.name);
    let inertial = &link.inertial;
    let mass = inertial.mass.value;
    if !mass.is_finite() {
        return Err(ModelError::NonFinite { element, field: "mass" });
    }
    if mass < 0.0 {
        return Err(ModelError::NegativeMass { link: link.name.clone(), mass });
    }
    within(mass, &element, "mass")?;
    let i = &inertial.inertia;
    let vals = [i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    if !vals.iter().all(|x| x.is_finite()) {
        return Err(ModelError::NonFinite { element, field: "inertia" });
    }
    for x in vals {
        within(x, &element, "inertia")?;
    }
    let local = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let eig = SymmetricEigen::new(local).eigenvalues;
    let mut m = [eig[0], eig[1], eig[2]];
    m.sort_by(|a, b| a.total_cmp(b));
    let scale = m[2].abs().max(f64::MIN_POSITIVE);
    let tol = 1e-9 * scale;
    // Moments that overflow to infinity would make the tolerance infinite and pass anything.
    if !tol.is_finite() || m[0] < -tol || m[0] + m[1] < m[2] - tol {
        return Err(ModelError::InertiaNotPositiveDefinite { link: link.name.clone(), moments: m });
    }
    let origin = pose(&inertial.origin, &format!("<inertial> of link `{}`", link.name))?;
    Ok(Inertia::new(mass, origin.trans, origin.rot * local * origin.rot.transpose()))
}

struct PendingJoint<'a> {
    joint: &'a urdf_rs::Joint,
    body: usize,
    parent_in_body: Se3,
}

fn build<'r>(robot: &'r urdf_rs::Robot, has_limit: &HashMap<String, bool>) -> Result<Model, ModelError> {
    let mut link_by_name: HashMap<&'r str, &'r urdf_rs::Link> = HashMap::new();
    for link in &robot.links {
        if link_by_name.insert(link.name.as_str(), link).is_some() {
            return Err(ModelError::DuplicateLink { link: link.name.clone() });
        }
    }
    let mut parent_joint: HashMap<&'r str, &'r str> = HashMap::new();
    let mut children: HashMap<&'r str, Vec<&'r urdf_rs::Joint>> = HashMap::new();
    let mut joint_names = HashSet::new();
    for joint in &robot.joints {
        if !joint_names.insert(joint.name.as_str()) {
            return Err(ModelError::DuplicateJoint { joint: joint.name.clone() });
        }
        for (role, link) in [("parent", &joint.parent.link), ("child", &joint.child.link)] {
            if !link_by_name.contains_key(link.as_str()) {
                return Err(ModelError::MissingLink { joint: joint.name.clone(), role, link: link.clone() });
            }
        }
        if let Some(first) = parent_joint.insert(joint.child.link.as_str(), joint.name.as_str()) {
            return Err(ModelError::MultipleParents {
                link: joint.child.link.clone(),
                first: first.to_owned(),
                second: joint.name.clone(),
            });
        }
        children.entry(joint.parent.link.as_str()).or_default().push(joint);
    }
    let roots: Vec<&str> =
        robot.links.iter().map(|l| l.name.as_str()).filter(|n| !parent_joint.contains_key(n)).collect();
    let root = match roots.as_slice() {
        [] => return Err(ModelError::Cycle { link: robot.links.first().map(|l| l.name.clone()).unwrap_or_default() }),
        [r] => *r,
        many => return Err(ModelError::MultipleRoots { roots: many.iter().map(|s| s.to_string()).collect() }),
    };

    let mut tree = TreeBuilder { joints: Vec::new(), frames: Vec::new(), inertias: vec![Inertia::ZERO], visited: 0 };
    let mut stack: Vec<PendingJoint<'r>> = Vec::new();
    let push_children = |stack: &mut Vec<PendingJoint<'r>>, link: &str, body: usize, link_in_body: Se3| {
        if let Some(kids) = children.get(link) {
            // Reverse, so that the first child in document order is visited first.
            for joint in kids.iter().rev() {
                stack.push(PendingJoint { joint, body, parent_in_body: link_in_body });
            }
        }
    };
    tree.add_link(link_by_name[root], 0, Se3::IDENTITY)?;
    push_children(&mut stack, root, 0, Se3::IDENTITY);
    // Depth-first preorder: a joint, then its child's whole subtree, then the next sibling.
    while let Some(PendingJoint { joint, body, parent_in_body }) = stack.pop() {
        let element = format!("joint `{}`", joint.name);
        let joint_in_body = parent_in_body.compose(&pose(&joint.origin, &element)?);
        let kind = match joint.joint_type {
            urdf_rs::JointType::Fixed => None,
            urdf_rs::JointType::Revolute => Some(JointKind::Revolute),
            urdf_rs::JointType::Continuous => Some(JointKind::Continuous),
            urdf_rs::JointType::Prismatic => Some(JointKind::Prismatic),
            ref other => {
                return Err(ModelError::UnsupportedJointType {
                    joint: joint.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                })
            }
        };
        let child = link_by_name[joint.child.link.as_str()];
        let (child_body, child_in_body) = match kind {
            None => {
                tree.frames.push(Frame {
                    name: joint.name.clone(),
                    kind: FrameKind::FixedJoint,
                    body,
                    placement: joint_in_body,
                });
                (body, joint_in_body)
            }
            Some(kind) => {
                tree.joints.push(moving_joint(joint, kind, body, joint_in_body, has_limit)?);
                tree.inertias.push(Inertia::ZERO);
                let new_body = tree.joints.len();
                tree.frames.push(Frame {
                    name: joint.name.clone(),
                    kind: FrameKind::Joint,
                    body: new_body,
                    placement: Se3::IDENTITY,
                });
                (new_body, Se3::IDENTITY)
            }
        };
        tree.add_link(child, child_body, child_in_body)?;
        push_children(&mut stack, child.name.as_str(), child_body, child_in_body);
    }
    if tree.visited != robot.links.len() {
        // Every link has at most one parent and the root is reached: the links not reached
        // hang on a cycle.
        let mut reached: HashSet<&str> = HashSet::new();
        for f in tree.frames.iter().filter(|f| f.kind == FrameKind::Link) {
            reached.insert(f.name.as_str());
        }
        let orphan = robot.links.iter().find(|l| !reached.contains(l.name.as_str())).map(|l| l.name.clone());
        return Err(ModelError::Cycle { link: orphan.unwrap_or_default() });
    }
    finish(robot.name.clone(), root.to_owned(), tree)
}

struct TreeBuilder {
    joints: Vec<Joint>,
    frames: Vec<Frame>,
    inertias: Vec<Inertia>,
    visited: usize,
}

impl TreeBuilder {
    fn add_link(&mut self, link: &urdf_rs::Link, body: usize, link_in_body: Se3) -> Result<(), ModelError> {
        let inertia = link_inertia(link)?;
        if let Some(slot) = self.inertias.get_mut(body) {
            *slot = slot.add(&link_in_body.act_inertia(&inertia));
        }
        self.frames.push(Frame { name: link.name.clone(), kind: FrameKind::Link, body, placement: link_in_body });
        self.visited += 1;
        Ok(())
    }
}

fn moving_joint(
    joint: &urdf_rs::Joint,
    kind: JointKind,
    parent: usize,
    placement: Se3,
    has_limit: &HashMap<String, bool>,
) -> Result<Joint, ModelError> {
    let element = format!("joint `{}`", joint.name);
    let mut axis = finite3(&joint.axis.xyz.0, &element, "axis")?;
    let mut norm = axis.norm();
    if !norm.is_finite() {
        // Components above ~1e154 overflow the squared norm; rescale, or `axis / inf` is zero.
        axis /= axis.amax();
        norm = axis.norm();
    }
    if norm < 1e-12 {
        return Err(ModelError::ZeroAxis { joint: joint.name.clone() });
    }
    let axis = axis / norm;
    let lim = &joint.limit;
    let limited = has_limit.get(&joint.name).copied().unwrap_or(false);
    let invalid = |reason: String| ModelError::InvalidLimit { joint: joint.name.clone(), reason };
    for (field, x) in [
        ("limit lower", lim.lower),
        ("limit upper", lim.upper),
        ("limit effort", lim.effort),
        ("limit velocity", lim.velocity),
    ] {
        if x.is_nan() {
            return Err(ModelError::NonFinite { element: element.clone(), field });
        }
    }
    let (lower, upper) = match kind {
        JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        JointKind::Revolute | JointKind::Prismatic => {
            if !limited {
                return Err(ModelError::MissingLimit { joint: joint.name.clone(), kind: kind.as_str().to_owned() });
            }
            if lim.lower > lim.upper {
                return Err(invalid(format!("lower {} is above upper {}", lim.lower, lim.upper)));
            }
            (lim.lower, lim.upper)
        }
    };
    let (effort, velocity) = if limited || kind != JointKind::Continuous {
        (lim.effort, lim.velocity)
    } else {
        (f64::INFINITY, f64::INFINITY)
    };
    if effort < 0.0 {
        return Err(invalid(format!("negative effort {effort}")));
    }
    if velocity < 0.0 {
        return Err(invalid(format!("negative velocity {velocity}")));
    }
    Ok(Joint {
        name: joint.name.clone(),
        kind,
        axis,
        axis_kind: crate::model::AxisKind::of(&axis),
        parent,
        placement,
        inertia: Inertia::ZERO,
        child_link: joint.child.link.clone(),
        lower,
        upper,
        effort,
        velocity,
    })
}

fn finish(name: String, root_link: String, tree: TreeBuilder) -> Result<Model, ModelError> {
    let TreeBuilder { mut joints, frames, inertias, .. } = tree;
    if joints.is_empty() {
        return Err(ModelError::NoMovingJoint);
    }
    let nv = joints.len();
    let mut parents = vec![0usize; joints.len() + 1];
    let mut subspaces = vec![Motion::ZERO; joints.len() + 1];
    for (k, j) in joints.iter_mut().enumerate() {
        parents[k + 1] = j.parent;
        subspaces[k + 1] = match j.kind {
            JointKind::Prismatic => Motion::new(j.axis, Vector3::zeros()),
            JointKind::Revolute | JointKind::Continuous => Motion::new(Vector3::zeros(), j.axis),
        };
        j.inertia = inertias[k + 1];
    }
    let total_mass = inertias.iter().skip(1).map(|i| i.mass).sum();
    let mut frame_index = HashMap::new();
    for (i, f) in frames.iter().enumerate() {
        let entry = frame_index.entry(f.name.clone()).or_insert(i);
        if f.kind == FrameKind::Link {
            *entry = i;
        }
    }
    let joint_index = joints.iter().enumerate().map(|(k, j)| (j.name.clone(), k)).collect();
    Ok(Model {
        name,
        root_link,
        joints,
        frames,
        frame_index,
        joint_index,
        parents,
        subspaces,
        inertia_matrices: inertias.iter().map(|i| i.to_matrix()).collect(),
        armature: vec![0.0; nv],
        inertias,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        total_mass,
    })
}
