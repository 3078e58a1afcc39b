//! `ballbot model info`: what a URDF turns into. The model is loaded (and so validated) by
//! `ballbot-model`; the per-link masses and the fixed joints, which the model merges into its
//! bodies, are read from the same text with urdf-rs.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use ballbot_model::{Data, FrameKind, JointKind, Model, ModelError};
use serde_json::{json, Value};

/// A URDF link, in depth-first order.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkInfo {
    pub name: String,
    /// Mass from the URDF's `<inertial>` (0 if it has none).
    pub mass: f64,
    /// 0 for the root link.
    pub depth: usize,
    /// Joint whose child this link is (None for the root).
    pub parent_joint: Option<String>,
    /// Moving joint that carries this link (None: fixed to the root).
    pub moved_by: Option<String>,
}

/// A URDF joint, in depth-first order.
#[derive(Clone, Debug, PartialEq)]
pub struct JointInfo {
    pub name: String,
    /// `fixed`, `revolute`, `continuous` or `prismatic`.
    pub kind: String,
    pub parent_link: String,
    pub child_link: String,
    /// 1 for the joints on the root link.
    pub depth: usize,
    /// Coordinate index in `q` (None for fixed joints).
    pub coordinate: Option<usize>,
    /// Unit axis in the joint frame (moving joints only).
    pub axis: Option<[f64; 3]>,
    /// Position limits (infinite for continuous joints), effort and velocity limits (infinite
    /// when the URDF gives none); moving joints only.
    pub limits: Option<Limits>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
}

/// One line of the kinematic tree: a link, or a joint (which the text shows with its child).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TreeEntry {
    Link(usize),
    Joint(usize),
}

/// Everything `ballbot model info` prints.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelInfo {
    pub name: String,
    pub root_link: String,
    pub nq: usize,
    pub nv: usize,
    /// Mass of the moving bodies (the root link is fixed and not counted, as in Pinocchio).
    pub total_mass: f64,
    /// Centre of mass of the moving bodies at q = 0, world frame.
    pub com_at_zero: [f64; 3],
    pub links: Vec<LinkInfo>,
    pub joints: Vec<JointInfo>,
    /// Depth-first order of links and joints (root link, then each joint before its child's
    /// subtree, children in document order: the model's joint order).
    pub tree: Vec<TreeEntry>,
}

impl ModelInfo {
    /// Load and describe a URDF file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<ModelInfo, ModelError> {
        ModelInfo::from_urdf_str(&ballbot_model::read_urdf(path)?)
    }

    /// Load and describe URDF text.
    pub fn from_urdf_str(text: &str) -> Result<ModelInfo, ModelError> {
        let model = Model::from_urdf_str(text)?;
        // The model validated the text, so this parse succeeds; map the error all the same.
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Xml { reason: e.to_string() })?;
        Ok(describe(&model, &robot))
    }

    /// The human-readable report.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "robot: {}", self.name);
        let _ = writeln!(s, "nq = {}, nv = {}", self.nq, self.nv);
        let root_mass = self.links.iter().find(|l| l.depth == 0).map_or(0.0, |l| l.mass);
        let _ = write!(s, "total mass: {} kg (moving bodies", num(self.total_mass));
        if root_mass != 0.0 {
            let _ = write!(s, "; the fixed root link `{}` adds {} kg", self.root_link, num(root_mass));
        }
        let _ = writeln!(s, ")");
        let c = self.com_at_zero;
        let _ = writeln!(s, "centre of mass at q = 0: [{}, {}, {}] m", num(c[0]), num(c[1]), num(c[2]));
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "kinematic tree (joint: type, coordinate, axis, limits, effort, velocity -> child link, mass):"
        );
        for entry in &self.tree {
            match *entry {
                TreeEntry::Link(i) => {
                    let l = &self.links[i];
                    if l.depth == 0 {
                        let _ = writeln!(s, "{} (root, fixed) {} kg", l.name, num(l.mass));
                    }
                }
                TreeEntry::Joint(i) => {
                    let j = &self.joints[i];
                    let indent = "  ".repeat(j.depth);
                    let child_mass = self.links.iter().find(|l| l.name == j.child_link).map_or(0.0, |l| l.mass);
                    let _ = writeln!(
                        s,
                        "{indent}{}: {} -> {} {} kg",
                        j.name,
                        joint_summary(j),
                        j.child_link,
                        num(child_mass)
                    );
                }
            }
        }
        let _ = writeln!(s);
        let _ = writeln!(s, "link masses:");
        let w = self.links.iter().map(|l| l.name.len()).max().unwrap_or(4).max(4);
        let _ = writeln!(s, "  {:<w$}  {:>12}  moved by", "link", "mass [kg]");
        for l in &self.links {
            let moved_by = l.moved_by.as_deref().unwrap_or("(fixed to root)");
            let _ = writeln!(s, "  {:<w$}  {:>12}  {moved_by}", l.name, num(l.mass));
        }
        let _ = writeln!(s, "  {:<w$}  {:>12}", "total", num(self.links.iter().map(|l| l.mass).sum()));
        s
    }

    /// The same report as JSON (non-finite limits are `null`: no limit).
    pub fn to_json(&self) -> Value {
        let finite = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
        let joints: Vec<Value> = self
            .joints
            .iter()
            .map(|j| {
                let mut v = json!({
                    "name": j.name,
                    "type": j.kind,
                    "parent": j.parent_link,
                    "child": j.child_link,
                    "depth": j.depth,
                    "coordinate": j.coordinate,
                    "axis": j.axis,
                });
                if let (Some(l), Some(obj)) = (j.limits, v.as_object_mut()) {
                    obj.insert("lower".into(), finite(l.lower));
                    obj.insert("upper".into(), finite(l.upper));
                    obj.insert("effort".into(), finite(l.effort));
                    obj.insert("velocity".into(), finite(l.velocity));
                }
                v
            })
            .collect();
        let links: Vec<Value> = self
            .links
            .iter()
            .map(|l| {
                json!({
                    "name": l.name,
                    "mass": l.mass,
                    "depth": l.depth,
                    "parent_joint": l.parent_joint,
                    "moved_by": l.moved_by,
                })
            })
            .collect();
        json!({
            "name": self.name,
            "root_link": self.root_link,
            "nq": self.nq,
            "nv": self.nv,
            "total_mass": self.total_mass,
            "com_at_zero": self.com_at_zero,
            "joint_names": self.joints.iter().filter(|j| j.coordinate.is_some()).map(|j| j.name.as_str()).collect::<Vec<_>>(),
            "joints": joints,
            "links": links,
        })
    }

    /// `to_json` pretty-printed, with a final newline.
    pub fn to_json_string(&self) -> String {
        let mut s = serde_json::to_string_pretty(&self.to_json()).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
        s.push('\n');
        s
    }
}

fn describe<'r>(model: &Model, robot: &'r urdf_rs::Robot) -> ModelInfo {
    let mass_of: HashMap<&str, f64> = robot.links.iter().map(|l| (l.name.as_str(), l.inertial.mass.value)).collect();
    let mut children: HashMap<&'r str, Vec<&'r urdf_rs::Joint>> = HashMap::new();
    let mut parent_joint: HashMap<&str, &str> = HashMap::new();
    for j in &robot.joints {
        children.entry(j.parent.link.as_str()).or_default().push(j);
        parent_joint.insert(j.child.link.as_str(), j.name.as_str());
    }
    // Which moving joint carries each link: the model's link frames know their body.
    let moved_by: HashMap<&str, &str> = model
        .frames()
        .iter()
        .filter(|f| f.kind == FrameKind::Link && f.body > 0)
        .filter_map(|f| model.joints().get(f.body - 1).map(|j| (f.name.as_str(), j.name.as_str())))
        .collect();

    let mut links = Vec::new();
    let mut joints = Vec::new();
    let mut tree = Vec::new();
    let add_link = |links: &mut Vec<LinkInfo>, tree: &mut Vec<TreeEntry>, name: &str, depth: usize| {
        tree.push(TreeEntry::Link(links.len()));
        links.push(LinkInfo {
            name: name.to_owned(),
            mass: mass_of.get(name).copied().unwrap_or(0.0),
            depth,
            parent_joint: parent_joint.get(name).map(|s| s.to_string()),
            moved_by: moved_by.get(name).map(|s| s.to_string()),
        });
    };
    // Iterative depth-first walk, children in document order (the model's joint order).
    let root = model.root_link();
    add_link(&mut links, &mut tree, root, 0);
    let mut stack: Vec<(&'r urdf_rs::Joint, usize)> = Vec::new();
    let push = |stack: &mut Vec<(&'r urdf_rs::Joint, usize)>, link: &str, depth: usize| {
        if let Some(kids) = children.get(link) {
            stack.extend(kids.iter().rev().map(|j| (*j, depth + 1)));
        }
    };
    push(&mut stack, root, 0);
    while let Some((j, depth)) = stack.pop() {
        let coordinate = model.joint_index(&j.name);
        let moving = coordinate.and_then(|k| model.joints().get(k));
        tree.push(TreeEntry::Joint(joints.len()));
        joints.push(JointInfo {
            name: j.name.clone(),
            kind: moving.map_or("fixed", |m| m.kind.as_str()).to_owned(),
            parent_link: j.parent.link.clone(),
            child_link: j.child.link.clone(),
            depth,
            coordinate,
            axis: moving.map(|m| [m.axis.x, m.axis.y, m.axis.z]),
            limits: moving.map(|m| Limits { lower: m.lower, upper: m.upper, effort: m.effort, velocity: m.velocity }),
        });
        add_link(&mut links, &mut tree, &j.child.link, depth);
        push(&mut stack, &j.child.link, depth);
    }

    let mut data = Data::new(model);
    let zeros = vec![0.0; model.nq()];
    let com = model.center_of_mass(&mut data, &zeros).map_or([f64::NAN; 3], |c| [c.x, c.y, c.z]);
    ModelInfo {
        name: model.name().to_owned(),
        root_link: root.to_owned(),
        nq: model.nq(),
        nv: model.nv(),
        total_mass: model.total_mass(),
        com_at_zero: com,
        links,
        joints,
        tree,
    }
}

/// `revolute, q[3], axis (0, 0, 1), limits [-1, 1] rad, effort 10 N m, velocity 2 rad/s`.
fn joint_summary(j: &JointInfo) -> String {
    let (Some(k), Some(a), Some(l)) = (j.coordinate, j.axis, j.limits) else {
        return j.kind.clone();
    };
    let prismatic = j.kind == JointKind::Prismatic.as_str();
    let (pos, eff, vel) = if prismatic { ("m", "N", "m/s") } else { ("rad", "N m", "rad/s") };
    let limits = if l.lower.is_finite() || l.upper.is_finite() {
        format!("limits [{}, {}] {pos}", num(l.lower), num(l.upper))
    } else {
        "no position limits".to_owned()
    };
    let with_unit =
        |x: f64, unit: &str| if x.is_finite() { format!("{} {unit}", num(x)) } else { "unlimited".to_owned() };
    format!(
        "{}, q[{k}], axis ({}, {}, {}), {limits}, effort {}, velocity {}",
        j.kind,
        num(a[0]),
        num(a[1]),
        num(a[2]),
        with_unit(l.effort, eff),
        with_unit(l.velocity, vel)
    )
}

/// A number with at most 6 decimals and no trailing zeros (`-0` prints as `0`).
fn num(x: f64) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let s = format!("{x:.6}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.') } else { s.as_str() };
    if s == "-0" {
        "0".to_owned()
    } else {
        s.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const URDF: &str = r#"<robot name="demo">
      <link name="base"><inertial><mass value="5"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <link name="slider"><inertial><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
      <link name="bracket"><inertial><origin xyz="0 0 1"/><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
      <link name="wheel"><inertial><mass value="1.5"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
      <link name="arm"><inertial><origin xyz="1 0 0"/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
      <joint name="rail" type="prismatic"><parent link="base"/><child link="slider"/><axis xyz="2 0 0"/><limit lower="-0.5" upper="0.5" effort="100" velocity="1"/></joint>
      <joint name="mount" type="fixed"><parent link="slider"/><child link="bracket"/></joint>
      <joint name="spin" type="continuous"><parent link="bracket"/><child link="wheel"/><axis xyz="0 0 1"/></joint>
      <joint name="shoulder" type="revolute"><parent link="base"/><child link="arm"/><origin xyz="0 0 2"/><axis xyz="0 1 0"/><limit lower="-1.5" upper="1.5" effort="20" velocity="3"/></joint>
    </robot>"#;

    fn info() -> ModelInfo {
        match ModelInfo::from_urdf_str(URDF) {
            Ok(i) => i,
            Err(e) => panic!("demo URDF: {e}"),
        }
    }

    #[test]
    fn tree_is_depth_first_in_document_order() {
        let i = info();
        assert_eq!(i.name, "demo");
        assert_eq!((i.nq, i.nv), (3, 3));
        let names: Vec<&str> = i.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["rail", "mount", "spin", "shoulder"]);
        let depths: Vec<usize> = i.joints.iter().map(|j| j.depth).collect();
        assert_eq!(depths, [1, 2, 3, 1]);
        let coords: Vec<Option<usize>> = i.joints.iter().map(|j| j.coordinate).collect();
        assert_eq!(coords, [Some(0), None, Some(1), Some(2)]);
        assert_eq!(i.joints[0].axis, Some([1.0, 0.0, 0.0]), "the axis is normalised");
        assert_eq!(i.joints[2].limits.map(|l| l.lower), Some(f64::NEG_INFINITY));
        let links: Vec<(&str, Option<&str>)> =
            i.links.iter().map(|l| (l.name.as_str(), l.moved_by.as_deref())).collect();
        assert_eq!(
            links,
            [
                ("base", None),
                ("slider", Some("rail")),
                ("bracket", Some("rail")),
                ("wheel", Some("spin")),
                ("arm", Some("shoulder"))
            ]
        );
    }

    #[test]
    fn mass_and_com() {
        let i = info();
        assert!((i.total_mass - 5.0).abs() < 1e-12, "the fixed root's 5 kg is not counted");
        // slider 2 kg at 0, bracket 0.5 kg at z 1, wheel 1.5 kg at 0, arm 1 kg at (1, 0, 2).
        let expect = [1.0 / 5.0, 0.0, (0.5 + 2.0) / 5.0];
        for (got, want) in i.com_at_zero.iter().zip(expect) {
            assert!((got - want).abs() < 1e-12, "{:?}", i.com_at_zero);
        }
    }

    #[test]
    fn text_report() {
        let t = info().to_text();
        for line in [
            "robot: demo",
            "nq = 3, nv = 3",
            "total mass: 5 kg (moving bodies; the fixed root link `base` adds 5 kg)",
            "centre of mass at q = 0: [0.2, 0, 0.5] m",
            "base (root, fixed) 5 kg",
            "  rail: prismatic, q[0], axis (1, 0, 0), limits [-0.5, 0.5] m, effort 100 N, velocity 1 m/s -> slider 2 kg",
            "    mount: fixed -> bracket 0.5 kg",
            "      spin: continuous, q[1], axis (0, 0, 1), no position limits, effort unlimited, velocity unlimited -> wheel 1.5 kg",
            "  shoulder: revolute, q[2], axis (0, 1, 0), limits [-1.5, 1.5] rad, effort 20 N m, velocity 3 rad/s -> arm 1 kg",
        ] {
            assert!(t.lines().any(|l| l == line), "missing line `{line}` in\n{t}");
        }
        let table: Vec<&str> = t.lines().skip_while(|l| *l != "link masses:").collect();
        assert_eq!(table.len(), 1 + 1 + 5 + 1, "{t}");
        assert!(table[2].split_whitespace().eq(["base", "5", "(fixed", "to", "root)"]), "{}", table[2]);
        assert!(table[5].split_whitespace().eq(["wheel", "1.5", "spin"]), "{}", table[5]);
        assert!(table[7].split_whitespace().eq(["total", "10"]), "{}", table[7]);
    }

    #[test]
    fn json_report() {
        let j = info().to_json();
        assert_eq!(j["name"], "demo");
        assert_eq!(j["nq"], 3);
        assert_eq!(j["joint_names"], json!(["rail", "spin", "shoulder"]));
        assert_eq!(j["joints"][1]["type"], "fixed");
        assert!(j["joints"][1].get("lower").is_none());
        assert_eq!(j["joints"][2]["lower"], Value::Null, "continuous: no limit");
        assert_eq!(j["joints"][3]["upper"], 1.5);
        assert_eq!(j["joints"][3]["coordinate"], 2);
        assert_eq!(j["links"][3]["mass"], 1.5);
        assert_eq!(j["links"][3]["moved_by"], "spin");
        assert_eq!(j["links"][0]["moved_by"], Value::Null);
        let back: Value = serde_json::from_str(&info().to_json_string()).expect("valid JSON");
        assert_eq!(back, j);
    }

    #[test]
    fn errors_are_model_errors() {
        let bad = URDF.replace("type=\"continuous\"", "type=\"banana\"");
        assert_eq!(
            ModelInfo::from_urdf_str(&bad),
            Err(ModelError::UnknownJointType { joint: "spin".into(), kind: "banana".into() })
        );
    }

    #[test]
    fn numbers() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(0.1234567), "0.123457");
        assert_eq!(num(81.65), "81.65");
        assert_eq!(num(f64::INFINITY), "inf");
    }
}
