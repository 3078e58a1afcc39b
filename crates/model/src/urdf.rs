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

/// The largest URDF read (bytes): the shipped robots' are 30 KB, and meshes live in files.
pub const MAX_URDF_BYTES: usize = 8 << 20;
/// The deepest element nesting read: a URDF's is 5 (robot, link, visual, geometry, mesh); the
/// parsers recurse once per level, and 30 000 levels overflow the stack.
pub const MAX_URDF_DEPTH: usize = 64;

/// The text of a URDF file, refused before reading when it is larger than [`MAX_URDF_BYTES`].
pub fn read_urdf(path: impl AsRef<std::path::Path>) -> Result<String, ModelError> {
    let path = path.as_ref();
    let io = |e: std::io::Error| ModelError::Io { path: path.display().to_string(), reason: e.to_string() };
    let bytes = std::fs::metadata(path).map_err(io)?.len();
    if bytes > MAX_URDF_BYTES as u64 {
        return Err(ModelError::UrdfTooLarge { bytes, limit: MAX_URDF_BYTES });
    }
    std::fs::read_to_string(path).map_err(io)
}

/// How the URDF loader treats a link inertia that is physically invalid.
///
/// The default is lenient (`strict: false`), as in Python's `Model.from_urdf(path, strict=False)`:
/// loaded as given and reported as a [`UrdfWarning`] are a negative principal moment no larger
/// than [`inertia_tolerance`], moments that violate the triangle inequality (the inertia stays
/// positive definite, so every algorithm is well-posed, though no body has it; Pinocchio loads
/// both), and any defect on a link welded to the fixed root (whose inertia no algorithm reads).
/// A larger negative moment on a moving link (an indefinite spatial inertia: a motion with
/// negative kinetic energy), a negative mass or a non-finite value is refused. `strict: true`
/// refuses every defect beyond eigen-solver rounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct UrdfOptions {
    /// Refuse every invalid inertia ([`ModelError::InvalidInertia`]) instead of warning.
    pub strict: bool,
}

impl UrdfOptions {
    /// Warn about small inertia defects (the default).
    pub const LENIENT: UrdfOptions = UrdfOptions { strict: false };
    /// Refuse every inertia defect.
    pub const STRICT: UrdfOptions = UrdfOptions { strict: true };
}

/// What is wrong with a link's rotational inertia, from its principal moments
/// `m0 <= m1 <= m2` (kg m^2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InertiaDefect {
    /// `m0 < 0`: the spatial inertia is indefinite (some motion has a negative kinetic energy).
    NegativeMoment,
    /// `m2 > m0 + m1`: positive semi-definite, but no distribution of mass has these moments.
    TriangleInequality,
}

impl InertiaDefect {
    /// How the defect is named in messages.
    pub fn as_str(self) -> &'static str {
        match self {
            InertiaDefect::NegativeMoment => "a negative principal moment",
            InertiaDefect::TriangleInequality => "principal moments violating the triangle inequality",
        }
    }
}

impl std::fmt::Display for InertiaDefect {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Something wrong in a URDF that the lenient loader accepted; the model holds the values as
/// given (Pinocchio loads them unchanged too).
#[derive(Debug, Clone, PartialEq)]
pub enum UrdfWarning {
    /// The inertia of `link` has `defect` by `excess` kg m^2 (`-m0`, or `m2 - m0 - m1`):
    /// within `tolerance` ([`inertia_tolerance`]), a triangle-inequality violation (positive
    /// definite), or on a link welded to the fixed root (`welded_to_root`), whose inertia no
    /// algorithm reads.
    InvalidInertia {
        link: String,
        defect: InertiaDefect,
        moments: [f64; 3],
        excess: f64,
        tolerance: f64,
        welded_to_root: bool,
    },
}

impl std::fmt::Display for UrdfWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            UrdfWarning::InvalidInertia { link, defect, moments, excess, tolerance, welded_to_root } => {
                write!(
                    f,
                    "link `{link}` has an inertia with {defect}, by {excess:e} kg m^2 (principal moments {moments:?})"
                )?;
                if *excess <= *tolerance {
                    write!(f, ", within the tolerance {tolerance:e} kg m^2")?;
                } else if *welded_to_root {
                    write!(
                        f,
                        ", beyond the tolerance {tolerance:e} kg m^2 but welded to the fixed root, where no algorithm reads it"
                    )?;
                } else {
                    write!(f, ": no body has it, but it is positive definite, so every algorithm is well-posed")?;
                }
                write!(f, "; loaded as given (strict loading refuses it)")
            }
        }
    }
}

/// Absolute floor of the lenient inertia tolerance (kg m^2): a principal-moment defect this
/// small is numerical noise, e.g. the -3.5e-8 of a 1 mg placeholder link, and is below the
/// inertia of any real part (a robot hand's finger links have moments of 2e-6 and more).
pub const INERTIA_ABS_TOLERANCE: f64 = 1e-6;
/// Relative part of the lenient inertia tolerance: a defect below 1e-6 of the sum of the
/// moments is what printing them with 6 or 7 significant digits leaves.
pub const INERTIA_REL_TOLERANCE: f64 = 1e-6;
/// Below this fraction of the largest moment a defect is eigen-solver rounding, not a defect.
const INERTIA_ROUNDING: f64 = 1e-9;

/// The lenient tolerance on an inertia defect for the principal moments `m` (kg m^2):
/// `max(INERTIA_ABS_TOLERANCE, INERTIA_REL_TOLERANCE * (|m0| + |m1| + |m2|))`.
pub fn inertia_tolerance(m: [f64; 3]) -> f64 {
    INERTIA_ABS_TOLERANCE.max(INERTIA_REL_TOLERANCE * (m[0].abs() + m[1].abs() + m[2].abs()))
}

impl Model {
    /// Load a model from a URDF file, leniently ([`UrdfOptions::LENIENT`]); the warnings are
    /// dropped: [`Model::from_urdf_file_with`] returns them.
    pub fn from_urdf_file(path: impl AsRef<std::path::Path>) -> Result<Model, ModelError> {
        Model::from_urdf_str(&read_urdf(path)?)
    }

    /// Load a model from URDF text, leniently ([`UrdfOptions::LENIENT`]); the warnings are
    /// dropped: [`Model::from_urdf_str_with`] returns them.
    pub fn from_urdf_str(text: &str) -> Result<Model, ModelError> {
        Model::from_urdf_str_with(text, UrdfOptions::LENIENT).map(|(model, _)| model)
    }

    /// Load a model from a URDF file with `options`; returns it with the warnings.
    pub fn from_urdf_file_with(
        path: impl AsRef<std::path::Path>,
        options: UrdfOptions,
    ) -> Result<(Model, Vec<UrdfWarning>), ModelError> {
        Model::from_urdf_str_with(&read_urdf(path)?, options)
    }

    /// Load a model from URDF text with `options`; returns it with the warnings, in document
    /// order of the links.
    pub fn from_urdf_str_with(text: &str, options: UrdfOptions) -> Result<(Model, Vec<UrdfWarning>), ModelError> {
        check_size_and_depth(text)?;
        let (limits, geometry) = check_structure(text)?;
        // The model has no geometry: blank it, so that a defect in a <visual>, <collision> or
        // <material> that urdf-rs would refuse (an empty <texture/>, which Pinocchio loads)
        // refuses no model. Blanking keeps every line and column for urdf-rs's messages.
        let text = blank(text, &geometry);
        let robot = urdf_rs::read_from_string(&text).map_err(|e| ModelError::Xml { reason: e.to_string() })?;
        build(&robot, &limits, options)
    }
}

/// `text` with every character in the byte `ranges` (ascending, disjoint, on character
/// boundaries: roxmltree's element ranges) but newlines replaced by a space.
fn blank(text: &str, ranges: &[std::ops::Range<usize>]) -> String {
    let mut out = String::with_capacity(text.len());
    let mut at = 0;
    for r in ranges {
        if let (Some(keep), Some(gone)) = (text.get(at..r.start), text.get(r.start..r.end)) {
            out.push_str(keep);
            out.extend(gone.chars().map(|c| if c == '\n' { c } else { ' ' }));
            at = r.end;
        }
    }
    out.push_str(text.get(at..).unwrap_or_default());
    out
}

/// Size and nesting depth, from the bytes alone and without recursion, before either parser
/// (both recurse once per level): comments, CDATA, processing instructions and quoted attribute
/// values are skipped whole, so no markup hidden in them can hide a level.
fn check_size_and_depth(text: &str) -> Result<(), ModelError> {
    if text.len() > MAX_URDF_BYTES {
        return Err(ModelError::UrdfTooLarge { bytes: text.len() as u64, limit: MAX_URDF_BYTES });
    }
    let b = text.as_bytes();
    let find = |from: usize, pat: &[u8]| {
        b.get(from..).and_then(|rest| rest.windows(pat.len()).position(|w| w == pat)).map(|k| from + k + pat.len())
    };
    let (mut depth, mut i) = (0usize, 0usize);
    while let Some(start) = find(i, b"<").map(|k| k - 1) {
        let rest = b.get(start..).unwrap_or(&[]);
        let skip = [(&b"<!--"[..], &b"-->"[..]), (b"<![CDATA[", b"]]>"), (b"<?", b"?>")];
        if let Some((_, close)) = skip.iter().find(|(open, _)| rest.starts_with(open)) {
            i = find(start, close).unwrap_or(b.len());
            continue;
        }
        // The tag's end: the first `>` outside quotes.
        let mut quote = None;
        let mut end = b.len();
        for (k, &c) in rest.iter().enumerate().skip(1) {
            match (quote, c) {
                (None, b'"' | b'\'') => quote = Some(c),
                (Some(q), _) if c == q => quote = None,
                (None, b'>') => {
                    end = start + k;
                    break;
                }
                _ => {}
            }
        }
        match rest.get(1) {
            Some(b'/') => depth = depth.saturating_sub(1),
            Some(b'!') => {}
            _ if end > 0 && b.get(end - 1) == Some(&b'/') => {}
            _ => {
                depth += 1;
                if depth > MAX_URDF_DEPTH {
                    return Err(ModelError::UrdfTooDeep { limit: MAX_URDF_DEPTH });
                }
            }
        }
        i = end + 1;
    }
    Ok(())
}

/// Structural pass over the raw XML; returns, per joint name, whether it has a `<limit>`, and
/// the byte ranges of the geometry elements (a link's `<visual>` and `<collision>`, the robot's
/// `<material>`).
type Structure = (HashMap<String, bool>, Vec<std::ops::Range<usize>>);

fn check_structure(text: &str) -> Result<Structure, ModelError> {
    let doc = roxmltree::Document::parse(text).map_err(|e| ModelError::Xml { reason: e.to_string() })?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(ModelError::NotARobot { found: root.tag_name().name().to_owned() });
    }
    let mut links = HashSet::new();
    let mut has_limit = HashMap::new();
    let mut n_links = 0usize;
    let mut geometry = Vec::new();
    for (i, node) in root.children().filter(|n| n.is_element()).enumerate() {
        match node.tag_name().name() {
            "material" => geometry.push(node.range()),
            "link" => {
                n_links += 1;
                geometry.extend(
                    node.children()
                        .filter(|c| c.has_tag_name("visual") || c.has_tag_name("collision"))
                        .map(|c| c.range()),
                );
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
    Ok((has_limit, geometry))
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

/// Inertia of a link in the link frame, validated: a defect the options tolerate is pushed
/// onto `warnings` and the inertia kept as given. `welded_to_root`: the link is the root or
/// fixed to it, so that its inertia is the world's, which no algorithm reads.
fn link_inertia(
    link: &urdf_rs::Link,
    welded_to_root: bool,
    options: UrdfOptions,
    warnings: &mut Vec<UrdfWarning>,
) -> Result<Inertia, ModelError> {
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
    check_moments(&link.name, m, welded_to_root, options, warnings)?;
    let origin = pose(&inertial.origin, &format!("<inertial> of link `{}`", link.name))?;
    Ok(Inertia::new(mass, origin.trans, origin.rot * local * origin.rot.transpose()))
}

/// The two inertia defects of the sorted principal moments `m`, each refused or warned about.
fn check_moments(
    link: &str,
    m: [f64; 3],
    welded_to_root: bool,
    options: UrdfOptions,
    warnings: &mut Vec<UrdfWarning>,
) -> Result<(), ModelError> {
    let rounding = INERTIA_ROUNDING * m[2].abs().max(f64::MIN_POSITIVE);
    let tolerance = inertia_tolerance(m);
    for (defect, excess) in
        [(InertiaDefect::NegativeMoment, -m[0]), (InertiaDefect::TriangleInequality, m[2] - m[0] - m[1])]
    {
        // Moments that overflow to infinity would make the excess NaN or infinite.
        if excess.is_finite() && excess <= rounding {
            continue;
        }
        let tolerated = excess <= tolerance || welded_to_root || defect == InertiaDefect::TriangleInequality;
        if !options.strict && excess.is_finite() && tolerated {
            warnings.push(UrdfWarning::InvalidInertia {
                link: link.to_owned(),
                defect,
                moments: m,
                excess,
                tolerance,
                welded_to_root,
            });
            continue;
        }
        return Err(ModelError::InvalidInertia {
            link: link.to_owned(),
            defect,
            moments: m,
            excess,
            tolerance: if options.strict { rounding } else { tolerance },
        });
    }
    Ok(())
}

struct PendingJoint<'a> {
    joint: &'a urdf_rs::Joint,
    body: usize,
    parent_in_body: Se3,
}

fn build<'r>(
    robot: &'r urdf_rs::Robot,
    has_limit: &HashMap<String, bool>,
    options: UrdfOptions,
) -> Result<(Model, Vec<UrdfWarning>), ModelError> {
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

    let mut tree = TreeBuilder {
        joints: Vec::new(),
        frames: Vec::new(),
        inertias: vec![Inertia::ZERO],
        visited: 0,
        options,
        warnings: Vec::new(),
    };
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
    let warnings = std::mem::take(&mut tree.warnings);
    Ok((finish(robot.name.clone(), root.to_owned(), tree)?, warnings))
}

struct TreeBuilder {
    joints: Vec<Joint>,
    frames: Vec<Frame>,
    inertias: Vec<Inertia>,
    visited: usize,
    options: UrdfOptions,
    warnings: Vec<UrdfWarning>,
}

impl TreeBuilder {
    fn add_link(&mut self, link: &urdf_rs::Link, body: usize, link_in_body: Se3) -> Result<(), ModelError> {
        // Body 0 is the fixed world: the root link and the links fixed to it.
        let inertia = link_inertia(link, body == 0, self.options, &mut self.warnings)?;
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
    // No moving joint (a drone's URDF, all of whose joints are fixed) is a model with nv = 0, as
    // in Pinocchio: its frames have placements, and every algorithm returns empty arrays.
    let TreeBuilder { mut joints, frames, inertias, .. } = tree;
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
    // A fold from +0.0: `sum` of no body would be -0.0.
    let total_mass = inertias.iter().skip(1).fold(0.0, |m, i| m + i.mass);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn nested(open: &str, close: &str, n: usize) -> String {
        format!("<robot name=\"r\">{}{}</robot>", open.repeat(n), close.repeat(n))
    }

    #[test]
    fn the_shipped_robots_are_within_the_bounds() {
        for v in [crate::ballbot::Variant::SevenDof, crate::ballbot::Variant::TwoDof] {
            assert_eq!(check_size_and_depth(v.urdf()), Ok(()));
        }
    }

    #[test]
    fn a_deep_urdf_is_refused_before_any_parser_recurses() {
        // 30 000 levels overflowed the CLI's stack (exit 134).
        let deep = nested("<x>", "</x>", 30_000);
        assert_eq!(Model::from_urdf_str(&deep).err(), Some(ModelError::UrdfTooDeep { limit: MAX_URDF_DEPTH }));
        // The robot element is a level: MAX_URDF_DEPTH - 1 inside it pass, one more does not.
        assert_eq!(check_size_and_depth(&nested("<x>", "</x>", MAX_URDF_DEPTH - 1)), Ok(()));
        assert!(check_size_and_depth(&nested("<x>", "</x>", MAX_URDF_DEPTH)).is_err());
        // Self-closing elements, comments and declarations are no level.
        let flat =
            format!("<?xml version=\"1.0\"?><!-- <a> --><robot name=\"r\">{}</robot>", "<x a=\"1\"/>".repeat(1000));
        assert_eq!(check_size_and_depth(&flat), Ok(()));
    }

    #[test]
    fn closing_tags_hidden_in_comments_cdata_or_attributes_hide_no_level() {
        for open in ["<x><!-- </x> -->", "<x><![CDATA[</x>]]>", "<x a=\"></x>\">", "<x a='/>'>"] {
            let text = nested(open, "</x>", 2 * MAX_URDF_DEPTH);
            assert_eq!(check_size_and_depth(&text), Err(ModelError::UrdfTooDeep { limit: MAX_URDF_DEPTH }), "{open}");
        }
    }

    #[test]
    fn a_large_urdf_is_refused() {
        let big = format!("<robot name=\"r\">{}</robot>", " ".repeat(MAX_URDF_BYTES));
        assert!(matches!(Model::from_urdf_str(&big), Err(ModelError::UrdfTooLarge { .. })));
    }
}
