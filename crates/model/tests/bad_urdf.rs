//! Bad URDFs (SPEC.md §9): every defect is rejected with the specific `ModelError` variant that
//! names the element, and no input whatsoever makes the loader or the algorithms panic.

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};

use ballbot_model::{Data, InertiaDefect, Model, ModelError, UrdfOptions, UrdfWarning};
use common::{Rng, BRANCHED_URDF};
use proptest::prelude::*;

/// A valid two-link robot; the tests below break one thing in it at a time.
const GOOD: &str = r#"<?xml version="1.0"?>
<robot name="t">
  <link name="base"/>
  <link name="arm">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="2"/>
  </joint>
</robot>
"#;

/// `GOOD` with `from` (which must occur exactly once) replaced by `to`.
fn with(from: &str, to: &str) -> String {
    assert_eq!(GOOD.matches(from).count(), 1, "`{from}` must occur once in GOOD");
    GOOD.replacen(from, to, 1)
}

/// `GOOD` with `extra` inserted before `</robot>`.
fn plus(extra: &str) -> String {
    GOOD.replacen("</robot>", &format!("{extra}\n</robot>"), 1)
}

fn err(text: &str) -> ModelError {
    match Model::from_urdf_str(text) {
        Ok(m) => panic!("expected an error, got a model with {} joints from\n{text}", m.nv()),
        Err(e) => e,
    }
}

/// The error's message names every one of `names`.
fn assert_names(e: &ModelError, names: &[&str]) {
    let msg = e.to_string();
    for n in names {
        assert!(msg.contains(n), "message `{msg}` does not name `{n}`");
    }
}

#[test]
fn the_template_is_valid() {
    let m = Model::from_urdf_str(GOOD).expect("GOOD loads");
    assert_eq!(m.nv(), 1);
    assert_eq!(m.joint_names(), ["j1"]);
}

#[test]
fn malformed_xml() {
    let e = err(&GOOD.replacen("</link>", "", 1));
    match &e {
        ModelError::Xml { reason } => assert!(reason.contains("link"), "reason `{reason}` names no element"),
        other => panic!("expected Xml, got {other:?}"),
    }
    assert!(e.to_string().starts_with("malformed URDF XML"));
    for text in ["", "not xml at all", "<robot name=\"t\"><link name=\"a\"></robot>", "<robot name=\"t\">"] {
        assert!(matches!(err(text), ModelError::Xml { .. }), "{text:?}");
    }
}

#[test]
fn not_a_robot() {
    let e = err("<model name=\"t\"><link name=\"a\"/></model>");
    assert_eq!(e, ModelError::NotARobot { found: "model".into() });
    assert_names(&e, &["<model>"]);
}

#[test]
fn no_links() {
    assert_eq!(err("<robot name=\"t\"/>"), ModelError::NoLinks);
}

#[test]
fn missing_name_attributes() {
    let e = err(&with("<link name=\"base\"/>", "<link/>"));
    assert!(
        matches!(&e, ModelError::MissingAttribute { attribute: "name", element } if element.contains("<link>")),
        "{e:?}"
    );
    let e = err(&with("<joint name=\"j1\" type=\"revolute\">", "<joint type=\"revolute\">"));
    assert!(
        matches!(&e, ModelError::MissingAttribute { attribute: "name", element } if element.contains("<joint>")),
        "{e:?}"
    );
    let e = err(&with(" type=\"revolute\"", ""));
    assert_eq!(e, ModelError::MissingAttribute { element: "joint `j1`".into(), attribute: "type" });
    assert_names(&e, &["`j1`", "type"]);
    let e = err(&with("<child link=\"arm\"/>", ""));
    assert_eq!(e, ModelError::MissingAttribute { element: "joint `j1`".into(), attribute: "child" });
    let e = err(&with("<parent link=\"base\"/>", "<parent/>"));
    assert_eq!(e, ModelError::MissingAttribute { element: "<parent> of joint `j1`".into(), attribute: "link" });
}

#[test]
fn joint_naming_a_missing_link() {
    let e = err(&with("<child link=\"arm\"/>", "<child link=\"ghost\"/>"));
    assert_eq!(e, ModelError::MissingLink { joint: "j1".into(), role: "child", link: "ghost".into() });
    assert_names(&e, &["`j1`", "`ghost`", "child"]);
    let e = err(&with("<parent link=\"base\"/>", "<parent link=\"nowhere\"/>"));
    assert_eq!(e, ModelError::MissingLink { joint: "j1".into(), role: "parent", link: "nowhere".into() });
    assert_names(&e, &["`j1`", "`nowhere`", "parent"]);
}

#[test]
fn doubled_link() {
    let e = err(&plus("<link name=\"arm\"/>"));
    assert_eq!(e, ModelError::DuplicateLink { link: "arm".into() });
    assert_names(&e, &["`arm`"]);
}

#[test]
fn doubled_joint() {
    let e = err(&plus(
        "<link name=\"arm2\"/><joint name=\"j1\" type=\"fixed\"><parent link=\"arm\"/><child link=\"arm2\"/></joint>",
    ));
    assert_eq!(e, ModelError::DuplicateJoint { joint: "j1".into() });
    assert_names(&e, &["`j1`"]);
}

#[test]
fn link_with_two_parents() {
    let e = err(&plus("<joint name=\"j2\" type=\"fixed\"><parent link=\"base\"/><child link=\"arm\"/></joint>"));
    assert_eq!(e, ModelError::MultipleParents { link: "arm".into(), first: "j1".into(), second: "j2".into() });
    assert_names(&e, &["`arm`", "`j1`", "`j2`"]);
}

#[test]
fn cycles() {
    // Two links, each the child of the other: no root at all.
    let two = r#"<robot name="c">
      <link name="a"/><link name="b"/>
      <joint name="ab" type="continuous"><parent link="a"/><child link="b"/></joint>
      <joint name="ba" type="continuous"><parent link="b"/><child link="a"/></joint>
    </robot>"#;
    let e = err(two);
    assert_eq!(e, ModelError::Cycle { link: "a".into() });
    assert_names(&e, &["`a`"]);
    // A valid tree plus a detached loop: the root exists but the loop is never reached.
    let e = err(&plus(
        r#"<link name="c"/><link name="d"/>
        <joint name="cd" type="fixed"><parent link="c"/><child link="d"/></joint>
        <joint name="dc" type="fixed"><parent link="d"/><child link="c"/></joint>"#,
    ));
    assert_eq!(e, ModelError::Cycle { link: "c".into() });
    assert_names(&e, &["`c`"]);
    // A link that is its own parent.
    let e = err(&plus(
        r#"<link name="loop"/><joint name="self" type="fixed"><parent link="loop"/><child link="loop"/></joint>"#,
    ));
    assert_eq!(e, ModelError::Cycle { link: "loop".into() });
}

#[test]
fn two_roots() {
    let e = err(&plus("<link name=\"orphan\"/>"));
    assert_eq!(e, ModelError::MultipleRoots { roots: vec!["base".into(), "orphan".into()] });
    assert_names(&e, &["base", "orphan"]);
}

#[test]
fn unknown_joint_type() {
    let e = err(&with("type=\"revolute\"", "type=\"banana\""));
    assert_eq!(e, ModelError::UnknownJointType { joint: "j1".into(), kind: "banana".into() });
    assert_names(&e, &["`j1`", "`banana`"]);
}

#[test]
fn unsupported_joint_types() {
    for kind in ["floating", "planar", "spherical"] {
        let e = err(&with("type=\"revolute\"", &format!("type=\"{kind}\"")));
        assert_eq!(e, ModelError::UnsupportedJointType { joint: "j1".into(), kind: kind.into() });
        assert_names(&e, &["`j1`", kind]);
    }
}

#[test]
fn negative_mass() {
    let e = err(&with("<mass value=\"1\"/>", "<mass value=\"-1\"/>"));
    assert_eq!(e, ModelError::NegativeMass { link: "arm".into(), mass: -1.0 });
    assert_names(&e, &["`arm`", "-1"]);
}

/// The one defect, refused by the lenient (default) and the strict loader alike.
fn refused_in_both_modes(text: &str) -> ModelError {
    let lenient = err(text);
    let strict = match Model::from_urdf_str_with(text, UrdfOptions::STRICT) {
        Ok((m, _)) => panic!("strict loading gave a model with {} joints", m.nv()),
        Err(e) => e,
    };
    match (&lenient, &strict) {
        (
            ModelError::InvalidInertia { link: a, defect: d, moments: ma, excess: ea, .. },
            ModelError::InvalidInertia { link: b, defect: e, moments: mb, excess: eb, .. },
        ) => assert!(a == b && d == e && ma == mb && ea == eb, "{lenient:?} vs {strict:?}"),
        _ => assert_eq!(lenient, strict),
    }
    lenient
}

#[test]
fn grossly_invalid_inertias_are_refused_in_both_modes() {
    let inertia = "ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"";
    // A negative principal moment: -0.1 is 0.1 kg m^2 beyond 0, far above the 1e-6 tolerated.
    let e = refused_in_both_modes(&with(inertia, "ixx=\"-0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\""));
    match &e {
        ModelError::InvalidInertia { link, defect, moments, excess, tolerance } => {
            assert_eq!(link, "arm");
            assert_eq!(*defect, InertiaDefect::NegativeMoment);
            assert!((moments[0] + 0.1).abs() < 1e-12 && (moments[2] - 0.1).abs() < 1e-12, "{moments:?}");
            assert!((excess - 0.1).abs() < 1e-12, "{excess}");
            assert_eq!(*tolerance, 1e-6);
        }
        other => panic!("expected InvalidInertia, got {other:?}"),
    }
    assert_names(&e, &["`arm`", "negative principal moment", "1e-1"]);
    // Positive moments that violate the triangle inequality (Ixx + Iyy < Izz) by 0.3: no body
    // has them, but the inertia is positive definite. Lenient loads them with a warning, as
    // Pinocchio loads them; strict refuses.
    let triangle = with(inertia, "ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.5\"");
    let (_, w) = Model::from_urdf_str_with(&triangle, UrdfOptions::LENIENT).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        matches!(
            w.as_slice(),
            [UrdfWarning::InvalidInertia { defect: InertiaDefect::TriangleInequality, welded_to_root: false, .. }]
        ),
        "{w:?}"
    );
    assert!(w[0].to_string().contains("positive definite"), "{}", w[0]);
    let e =
        Model::from_urdf_str_with(&triangle, UrdfOptions::STRICT).err().unwrap_or_else(|| panic!("strict loads it"));
    match &e {
        ModelError::InvalidInertia { link, defect, moments, excess, .. } => {
            assert_eq!(link, "arm");
            assert_eq!(*defect, InertiaDefect::TriangleInequality);
            assert!((moments[2] - 0.5).abs() < 1e-12, "{moments:?}");
            assert!((excess - 0.3).abs() < 1e-12, "{excess}");
        }
        other => panic!("expected InvalidInertia, got {other:?}"),
    }
    assert_names(&e, &["`arm`", "triangle inequality"]);
    // Off-diagonal terms that make a diagonal-looking matrix indefinite (moments -0.1, 0.1, 0.3).
    let e =
        refused_in_both_modes(&with(inertia, "ixx=\"0.1\" ixy=\"0.2\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\""));
    assert!(
        matches!(&e, ModelError::InvalidInertia { link, defect: InertiaDefect::NegativeMoment, .. } if link == "arm"),
        "{e:?}"
    );
    // A point mass (zero inertia) and a massless link are fine, strictly too.
    let point = with(inertia, "ixx=\"0\" ixy=\"0\" ixz=\"0\" iyy=\"0\" iyz=\"0\" izz=\"0\"");
    assert!(Model::from_urdf_str_with(&point, UrdfOptions::STRICT).is_ok_and(|(_, w)| w.is_empty()));
    // Negative mass stays refused in both modes.
    let neg = with("<mass value=\"1\"/>", "<mass value=\"-1\"/>");
    assert!(matches!(Model::from_urdf_str_with(&neg, UrdfOptions::STRICT), Err(ModelError::NegativeMass { .. })));
}

#[test]
fn a_valid_inertia_on_the_triangle_boundary_loads_strictly_without_warning() {
    // diag(0.1, 0.1, 0.2) turned 45 degrees about x: m2 = m0 + m1 exactly (a thin disc), which the
    // eigen-solver rounds by ~1e-17 either way; (1, 1, 1e-7) is a thin rod.
    for inertia in [
        "ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.15\" iyz=\"0.05\" izz=\"0.15\"",
        "ixx=\"1\" ixy=\"0\" ixz=\"0\" iyy=\"1\" iyz=\"0\" izz=\"1e-7\"",
    ] {
        let text = with("ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"", inertia);
        let (_, warnings) = Model::from_urdf_str_with(&text, UrdfOptions::STRICT).unwrap_or_else(|e| panic!("{e}"));
        assert!(warnings.is_empty(), "{warnings:?}");
    }
}

/// A one-link pendulum about z whose COM is on the axis: its 1x1 mass matrix is the `izz` of the
/// file, whatever the other entries.
fn tiny_pendulum(ixx: &str, iyy: &str, izz: &str) -> String {
    with(
        "<mass value=\"1\"/>\n      <inertia ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"/>",
        &format!("<mass value=\"1e-6\"/>\n      <inertia ixx=\"{ixx}\" ixy=\"0\" ixz=\"0\" iyy=\"{iyy}\" iyz=\"0\" izz=\"{izz}\"/>"),
    )
}

#[test]
fn a_slightly_invalid_inertia_loads_as_given_with_warnings_and_strict_refuses_it() {
    // The principal moments of tiago's antenna links (example-robot-data): -3.5e-8 is a negative
    // moment by 3.5e-8, and 9.1e-8 > -3.5e-8 + 3.5e-8 violates the triangle inequality by 9.1e-8;
    // both are within the 1e-6 kg m^2 tolerated.
    let text = tiny_pendulum("-3.5e-8", "3.5e-8", "9.1e-8");
    let (model, warnings) = Model::from_urdf_str_with(&text, UrdfOptions::LENIENT).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(warnings.len(), 2, "{warnings:?}");
    let expected = [(InertiaDefect::NegativeMoment, 3.5e-8), (InertiaDefect::TriangleInequality, 9.1e-8)];
    for (w, (kind, by)) in warnings.iter().zip(expected) {
        let UrdfWarning::InvalidInertia { link, defect, moments, excess, tolerance, welded_to_root } = w;
        assert_eq!((link.as_str(), *defect, *welded_to_root), ("arm", kind, false));
        assert_eq!(*moments, [-3.5e-8, 3.5e-8, 9.1e-8]);
        assert!((excess - by).abs() < 1e-20, "{excess} != {by}");
        assert_eq!(*tolerance, 1e-6);
        let msg = w.to_string();
        for part in ["`arm`", kind.as_str(), "within the tolerance", "loaded as given"] {
            assert!(msg.contains(part), "`{msg}` does not say `{part}`");
        }
    }
    // Kept as given, not clamped: the mass matrix is the file's izz.
    let mut data = Data::new(&model);
    let m = model.crba(&mut data, &[0.3]).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(m[(0, 0)], 9.1e-8);
    // The default entry point is the lenient one.
    assert!(Model::from_urdf_str(&text).is_ok());
    // Strict: the first defect, named.
    match Model::from_urdf_str_with(&text, UrdfOptions::STRICT) {
        Err(ModelError::InvalidInertia { link, defect, excess, tolerance, .. }) => {
            assert_eq!((link.as_str(), defect), ("arm", InertiaDefect::NegativeMoment));
            assert!((excess - 3.5e-8).abs() < 1e-20 && tolerance < 1e-15, "{excess} {tolerance}");
        }
        other => panic!("expected InvalidInertia, got {other:?}"),
    }
}

#[test]
fn the_tolerance_is_1e6_absolute_or_1e6_of_the_moments() {
    assert_eq!(ballbot_model::inertia_tolerance([0.0, 1e-3, 1e-3]), 1e-6);
    assert!((ballbot_model::inertia_tolerance([3.0, 3.0, 4.0]) - 1e-5).abs() < 1e-20);
    // Just within and just beyond the absolute tolerance (a negative m0 also violates the
    // triangle inequality, by at least |m0|: m2 >= m1 > m1 + m0).
    let (_, w) = Model::from_urdf_str_with(&tiny_pendulum("-0.9e-6", "1e-3", "1e-3"), UrdfOptions::LENIENT)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        matches!(
            w.as_slice(),
            [
                UrdfWarning::InvalidInertia { defect: InertiaDefect::NegativeMoment, .. },
                UrdfWarning::InvalidInertia { defect: InertiaDefect::TriangleInequality, .. }
            ]
        ),
        "{w:?}"
    );
    let e = refused_in_both_modes(&tiny_pendulum("-1.1e-6", "1e-3", "1e-3"));
    assert!(matches!(e, ModelError::InvalidInertia { defect: InertiaDefect::NegativeMoment, .. }), "{e:?}");
    // The relative part: moments summing to 12 kg m^2 tolerate 1.2e-5.
    let (_, w) = Model::from_urdf_str_with(&tiny_pendulum("3", "3", "6.000009"), UrdfOptions::LENIENT)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(w.as_slice(), [UrdfWarning::InvalidInertia { defect: InertiaDefect::TriangleInequality, .. }]));
    // Beyond it, a triangle-inequality violation still loads leniently (positive definite).
    let (_, w) = Model::from_urdf_str_with(&tiny_pendulum("3", "3", "6.00002"), UrdfOptions::LENIENT)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(w.as_slice(), [UrdfWarning::InvalidInertia { defect: InertiaDefect::TriangleInequality, .. }]));
    assert!(Model::from_urdf_str_with(&tiny_pendulum("3", "3", "6.00002"), UrdfOptions::STRICT).is_err());
}

#[test]
fn any_defect_of_a_link_welded_to_the_root_is_a_warning_when_lenient() {
    // A dummy root link with a thin-rod inertia (0, 0, 3e-6) is the go1/b1/anymal pattern; a
    // sensor fixed to it, the anymal_c cameras'. No algorithm reads them (they are the world's).
    let text = plus(
        r#"<link name="camera"><inertial><mass value="0.16"/>
             <inertia ixx="1" ixy="0" ixz="0" iyy="-0.5" iyz="0" izz="3"/></inertial></link>
           <joint name="mount" type="fixed"><parent link="base"/><child link="camera"/></joint>"#,
    )
    .replacen(
        "<link name=\"base\"/>",
        r#"<link name="base"><inertial><mass value="1e-6"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="3e-6"/></inertial></link>"#,
        1,
    );
    let (model, warnings) = Model::from_urdf_str_with(&text, UrdfOptions::LENIENT).unwrap_or_else(|e| panic!("{e}"));
    let got: Vec<(&str, InertiaDefect, bool)> = warnings
        .iter()
        .map(|UrdfWarning::InvalidInertia { link, defect, welded_to_root, .. }| {
            (link.as_str(), *defect, *welded_to_root)
        })
        .collect();
    assert_eq!(
        got,
        [
            ("base", InertiaDefect::TriangleInequality, true),
            ("camera", InertiaDefect::NegativeMoment, true),
            ("camera", InertiaDefect::TriangleInequality, true),
        ]
    );
    assert!(warnings[0].to_string().contains("welded to the fixed root"), "{}", warnings[0]);
    assert_eq!(model.nv(), 1);
    match Model::from_urdf_str_with(&text, UrdfOptions::STRICT) {
        Err(ModelError::InvalidInertia { link, defect: InertiaDefect::TriangleInequality, .. }) => {
            assert_eq!(link, "base")
        }
        other => panic!("expected InvalidInertia, got {other:?}"),
    }
    // The same camera on the moving arm is refused in both modes.
    let moving = text.replacen(
        "<parent link=\"base\"/><child link=\"camera\"/>",
        "<parent link=\"arm\"/><child link=\"camera\"/>",
        1,
    );
    let e = err(&moving);
    assert!(matches!(&e, ModelError::InvalidInertia { link, .. } if link == "camera"), "{e:?}");
}

#[test]
fn geometry_the_model_does_not_read_refuses_nothing() {
    // An empty <texture/> (icub's and romeo's in example-robot-data), which urdf-rs refuses and
    // Pinocchio loads, in a link's visual material and in a robot-level material.
    let text = with(
        "<link name=\"arm\">",
        "<link name=\"arm\">\n    <visual><geometry><box size=\"1 1 1\"/></geometry>\n      <material name=\"m\"><texture /></material></visual>\n    <collision><geometry><mesh/></geometry></collision>",
    )
    .replacen("<link name=\"base\"/>", "<material name=\"grey\"><texture/></material>\n  <link name=\"base\"/>", 1);
    let m = Model::from_urdf_str_with(&text, UrdfOptions::STRICT).unwrap_or_else(|e| panic!("{e}")).0;
    assert_eq!(m.joint_names(), ["j1"]);
    // Malformed XML inside a visual is still malformed XML.
    let bad = with("<link name=\"arm\">", "<link name=\"arm\"><visual><geometry></visual>");
    assert!(matches!(err(&bad), ModelError::Xml { .. }));
}

#[test]
fn non_finite_numbers() {
    let non_finite = |text: String, element: &str, field: &'static str| {
        let e = err(&text);
        assert_eq!(e, ModelError::NonFinite { element: element.to_owned(), field }, "{text}");
        assert_names(&e, &[element, field]);
    };
    for bad in ["nan", "NaN", "inf", "-inf", "1e400"] {
        non_finite(
            with("<origin xyz=\"0 0 0.2\"", &format!("<origin xyz=\"0 {bad} 0.2\"")),
            "joint `j1`",
            "origin xyz",
        );
        non_finite(
            with("xyz=\"0 0 0.2\" rpy=\"0 0 0\"", &format!("xyz=\"0 0 0.2\" rpy=\"{bad} 0 0\"")),
            "joint `j1`",
            "origin rpy",
        );
        non_finite(
            with("<origin xyz=\"0 0 0.1\"", &format!("<origin xyz=\"0 0 {bad}\"")),
            "<inertial> of link `arm`",
            "origin xyz",
        );
        non_finite(with("<axis xyz=\"0 0 1\"/>", &format!("<axis xyz=\"0 {bad} 1\"/>")), "joint `j1`", "axis");
        non_finite(with("<mass value=\"1\"/>", &format!("<mass value=\"{bad}\"/>")), "link `arm`", "mass");
        non_finite(with("ixy=\"0\" ixz", &format!("ixy=\"{bad}\" ixz")), "link `arm`", "inertia");
        non_finite(with("izz=\"0.1\"", &format!("izz=\"{bad}\"")), "link `arm`", "inertia");
    }
    // Limits may be infinite (no limit) but not NaN.
    non_finite(with("lower=\"-1\"", "lower=\"nan\""), "joint `j1`", "limit lower");
    non_finite(with("upper=\"1\"", "upper=\"NaN\""), "joint `j1`", "limit upper");
    non_finite(with("effort=\"10\"", "effort=\"nan\""), "joint `j1`", "limit effort");
    non_finite(with("velocity=\"2\"", "velocity=\"nan\""), "joint `j1`", "limit velocity");
}

#[test]
fn zero_axis() {
    let e = err(&with("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 0 0\"/>"));
    assert_eq!(e, ModelError::ZeroAxis { joint: "j1".into() });
    assert_names(&e, &["`j1`"]);
}

#[test]
fn revolute_and_prismatic_need_a_limit() {
    let limit = "<limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"2\"/>";
    let e = err(&with(limit, ""));
    assert_eq!(e, ModelError::MissingLimit { joint: "j1".into(), kind: "revolute".into() });
    assert_names(&e, &["`j1`", "revolute", "<limit>"]);
    let e = err(&with(limit, "").replacen("type=\"revolute\"", "type=\"prismatic\"", 1));
    assert_eq!(e, ModelError::MissingLimit { joint: "j1".into(), kind: "prismatic".into() });
    // A continuous joint needs none.
    assert!(Model::from_urdf_str(&with(limit, "").replacen("type=\"revolute\"", "type=\"continuous\"", 1)).is_ok());
}

#[test]
fn invalid_limits() {
    let e = err(&with("lower=\"-1\" upper=\"1\"", "lower=\"1\" upper=\"-1\""));
    match &e {
        ModelError::InvalidLimit { joint, reason } => {
            assert_eq!(joint, "j1");
            assert!(reason.contains("lower") && reason.contains("upper"), "{reason}");
        }
        other => panic!("expected InvalidLimit, got {other:?}"),
    }
    assert_names(&e, &["`j1`", "lower", "upper"]);
    for (from, to, word) in
        [("effort=\"10\"", "effort=\"-10\"", "effort"), ("velocity=\"2\"", "velocity=\"-2\"", "velocity")]
    {
        let e = err(&with(from, to));
        assert!(
            matches!(&e, ModelError::InvalidLimit { joint, reason } if joint == "j1" && reason.contains(word)),
            "{e:?}"
        );
    }
    // lower == upper is a (locked) valid joint.
    assert!(Model::from_urdf_str(&with("lower=\"-1\" upper=\"1\"", "lower=\"0.5\" upper=\"0.5\"")).is_ok());
}

#[test]
fn only_fixed_joints_make_a_model_without_coordinates() {
    // As Pinocchio loads it (example-robot-data's drones): nv = 0, the frames placed, the
    // algorithms' results empty; the arm, welded to the world, is excluded from the mass.
    let m = Model::from_urdf_str(&with("type=\"revolute\"", "type=\"fixed\"")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((m.nv(), m.total_mass().to_bits()), (0, 0.0f64.to_bits()));
    let mut data = Data::new(&m);
    let arm = m.frame_id("arm").unwrap_or_else(|| panic!("no frame `arm`"));
    m.forward_kinematics(&mut data, &[]).unwrap_or_else(|e| panic!("{e}"));
    let pose = data.frame_placement(arm).unwrap_or_else(|| panic!("no placement"));
    assert_eq!(pose.trans.as_slice(), [0.0, 0.0, 0.2]);
    assert_eq!(m.crba(&mut data, &[]).map(|x| x.shape()), Ok((0, 0)));
    assert_eq!(m.rnea(&mut data, &[], &[], &[]).map(|x| x.len()), Ok(0));
    assert_eq!(m.aba(&mut data, &[], &[], &[]).map(|x| x.len()), Ok(0));
    assert!(matches!(m.rnea(&mut data, &[1.0], &[], &[]), Err(ModelError::DimensionMismatch { .. })));
    // The world-frame algorithms' reference point is the mean of no body origin: the origin.
    let bias = m.frame_jacobian_time_variation_v(&mut data, &[], &[], arm).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(bias, nalgebra::Vector6::zeros());
    assert!(m.center_of_mass(&mut data, &[]).is_ok_and(|c| c.iter().all(|x| x.is_finite())));
}

#[test]
fn unreadable_file() {
    let e = match Model::from_urdf_file("/nonexistent/dir/robot.urdf") {
        Ok(_) => panic!("a missing file loaded"),
        Err(e) => e,
    };
    assert!(matches!(&e, ModelError::Io { path, .. } if path == "/nonexistent/dir/robot.urdf"), "{e:?}");
    assert_names(&e, &["/nonexistent/dir/robot.urdf"]);
}

/// Well-formed documents that exercise odd corners of the two XML readers: none may panic.
#[test]
fn odd_documents_do_not_panic() {
    let limit = "<limit lower=\"-1\" upper=\"1\" effort=\"10\" velocity=\"2\"/>";
    let chain = {
        let mut s = String::from("<robot name=\"chain\"><link name=\"l0\"/>");
        for k in 1..=2000 {
            s.push_str(&format!(
                "<link name=\"l{k}\"><inertial><mass value=\"0.1\"/><inertia ixx=\"1e-3\" ixy=\"0\" ixz=\"0\" iyy=\"1e-3\" iyz=\"0\" izz=\"1e-3\"/></inertial></link>\
                 <joint name=\"j{k}\" type=\"continuous\"><parent link=\"l{}\"/><child link=\"l{k}\"/><origin xyz=\"0 0 0.01\"/><axis xyz=\"0 1 0\"/></joint>",
                k - 1
            ));
        }
        s.push_str("</robot>");
        s
    };
    let docs: Vec<(&str, String)> = vec![
        ("DTD entity", format!("<!DOCTYPE robot [<!ENTITY m \"2\">]>{}", GOOD.replacen("<?xml version=\"1.0\"?>", "", 1).replacen("value=\"1\"", "value=\"&m;\"", 1))),
        ("character references", with("<mass value=\"1\"/>", "<mass value=\"&#49;\"/>")),
        ("byte order mark", format!("\u{feff}{}", GOOD.replacen("<?xml version=\"1.0\"?>", "", 1))),
        ("comments and CDATA", with("<axis xyz=\"0 0 1\"/>", "<!-- c --><axis xyz=\"0 0 1\"/><![CDATA[ <joint> ]]><?pi x?>")),
        ("xacro namespace", GOOD.replacen("<robot name=\"t\">", "<robot name=\"t\" xmlns:xacro=\"http://www.ros.org/wiki/xacro\"><xacro:property name=\"p\" value=\"1\"/>", 1)),
        ("URDF 1.2, no limit values", with(limit, "<limit velocity=\"2\"/>").replacen("<robot name=\"t\">", "<robot name=\"t\" version=\"1.2\">", 1)),
        ("URDF 1.2, upper < lower", with("lower=\"-1\" upper=\"1\"", "lower=\"1\" upper=\"-1\"").replacen("<robot name=\"t\">", "<robot name=\"t\" version=\"1.2\">", 1)),
        ("URDF 1.2, NaN limit", with("lower=\"-1\"", "lower=\"nan\"").replacen("<robot name=\"t\">", "<robot name=\"t\" version=\"1.2\">", 1)),
        ("URDF 1.1 quaternion", with("rpy=\"0 0 0\"/>\n    <axis", "quat_xyzw=\"0 0 0.7071 0.7071\"/>\n    <axis").replacen("<robot name=\"t\">", "<robot name=\"t\" version=\"1.1\">", 1)),
        ("URDF 1.1 zero quaternion", with("rpy=\"0 0 0\"/>\n    <axis", "quat_xyzw=\"0 0 0 0\"/>\n    <axis").replacen("<robot name=\"t\">", "<robot name=\"t\" version=\"1.1\">", 1)),
        ("two inertials", with("</inertial>", "</inertial><inertial><mass value=\"3\"/></inertial>")),
        ("two axes", with("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"0 0 1\"/><axis xyz=\"1 0 0\"/>")),
        ("two limits", with(limit, &format!("{limit}{limit}"))),
        ("two parents elements", with("<parent link=\"base\"/>", "<parent link=\"base\"/><parent link=\"arm\"/>")),
        ("nested robot", plus("<robot name=\"inner\"><link name=\"x\"/></robot>")),
        ("empty names", with("<link name=\"base\"/>", "<link name=\"\"/>").replacen("<parent link=\"base\"/>", "<parent link=\"\"/>", 1)),
        ("axis of huge numbers", with("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"1e308 1e308 1e308\"/>")),
        ("axis of tiny numbers", with("<axis xyz=\"0 0 1\"/>", "<axis xyz=\"1e-300 0 0\"/>")),
        ("huge inertia", with("izz=\"0.1\"", "izz=\"1e308\"")),
        ("subnormal inertia", with("ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"", "ixx=\"1e-320\" ixy=\"0\" ixz=\"0\" iyy=\"1e-320\" iyz=\"0\" izz=\"1e-320\"")),
        ("huge full inertia", with("ixx=\"0.1\" ixy=\"0\" ixz=\"0\" iyy=\"0.1\" iyz=\"0\" izz=\"0.1\"", "ixx=\"1e308\" ixy=\"1e308\" ixz=\"1e308\" iyy=\"1e308\" iyz=\"1e308\" izz=\"1e308\"")),
        ("huge mass", with("<mass value=\"1\"/>", "<mass value=\"1e308\"/>")),
        ("huge origin", with("<origin xyz=\"0 0 0.2\"", "<origin xyz=\"1e308 -1e308 1e308\"")),
        ("2000-link chain", chain),
    ];
    for (what, text) in &docs {
        let loaded = catch_unwind(|| Model::from_urdf_str(text));
        match loaded {
            Err(_) => panic!("the loader panicked on: {what}"),
            Ok(Ok(model)) => {
                if model.nv() <= 100 {
                    let ran = catch_unwind(AssertUnwindSafe(|| exercise(&model, 7)));
                    assert!(ran.is_ok(), "an algorithm panicked on: {what}");
                }
            }
            Ok(Err(_)) => {}
        }
    }
    // The ones with a definite answer.
    let load =
        |what: &str| docs.iter().find(|(w, _)| *w == what).map(|(_, t)| Model::from_urdf_str(t)).expect("listed");
    assert!(matches!(load("URDF 1.2, upper < lower"), Err(ModelError::Xml { reason }) if reason.contains("j1")));
    assert!(matches!(load("URDF 1.2, NaN limit"), Err(ModelError::Xml { reason }) if reason.contains("j1")));
    // Components whose squares overflow still give a unit axis (once normalised to zero).
    match load("axis of huge numbers") {
        Ok(m) => assert!((m.joints()[0].axis.norm() - 1.0).abs() < 1e-12, "axis {}", m.joints()[0].axis),
        Err(e) => panic!("huge axis: {e}"),
    }
    assert_eq!(load("axis of tiny numbers").err(), Some(ModelError::ZeroAxis { joint: "j1".into() }));
    assert!(matches!(load("DTD entity"), Err(ModelError::Xml { .. })));
    // Entries of 1e308 are beyond the physical range (their moments would overflow).
    assert!(
        matches!(load("huge full inertia"), Err(ModelError::OutOfRange { element, field: "inertia", .. }) if element.contains("arm"))
    );
    assert!(matches!(load("two inertials"), Err(ModelError::Xml { reason }) if reason.contains("inertial")));
    match load("2000-link chain") {
        Ok(m) => assert_eq!(m.nv(), 2000),
        Err(e) => panic!("long chain: {e}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Fuzzing: mutate BRANCHED_URDF and check that nothing panics.

/// Attribute values the mutator substitutes.
const VALUES: [&str; 14] =
    ["nan", "-1", "1e400", "", "0", "-0", "inf", "-inf", "1e-320", "1e308", "0 0 0", "nan nan nan", "1 2", "base"];
/// Bytes the mutator inserts, weighted towards XML syntax.
const BYTES: &[u8] = b"<>/=\"' \n&;!?-.0123456789eEaxnN\x00\xff";

/// One edit of the document. The numbers pick positions (modulo what is available).
#[derive(Clone, Debug)]
enum Edit {
    DeleteByte(usize),
    InsertByte(usize, u8),
    ReplaceByte(usize, u8),
    ReplaceAttribute(usize, usize),
    DeleteElement(usize),
    DuplicateElement(usize),
    DeleteRange(usize, usize),
}

fn edit_strategy() -> impl Strategy<Value = Edit> {
    prop_oneof![
        1 => any::<usize>().prop_map(Edit::DeleteByte),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(p, b)| Edit::InsertByte(p, BYTES[b % BYTES.len()])),
        1 => (any::<usize>(), any::<u8>()).prop_map(|(p, b)| Edit::ReplaceByte(p, b)),
        4 => (any::<usize>(), any::<usize>()).prop_map(|(a, v)| Edit::ReplaceAttribute(a, v)),
        2 => any::<usize>().prop_map(Edit::DeleteElement),
        2 => any::<usize>().prop_map(Edit::DuplicateElement),
        1 => (any::<usize>(), 1usize..40).prop_map(|(p, n)| Edit::DeleteRange(p, n)),
    ]
}

/// Byte ranges of the attribute values (between the quotes) of `doc`.
fn attribute_values(doc: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i + 1 < doc.len() {
        if doc[i] == b'=' && doc[i + 1] == b'"' {
            let start = i + 2;
            if let Some(len) = doc[start..].iter().position(|&c| c == b'"') {
                out.push((start, start + len));
                i = start + len;
            }
        }
        i += 1;
    }
    out
}

/// Byte ranges of the elements of `doc`: self-closing tags `<x .../>` and `<x ...>...</x>`
/// pairs (found by name, good enough for the well-formed seed documents).
fn elements(doc: &[u8]) -> Vec<(usize, usize)> {
    let find = |from: usize, pat: &[u8]| doc[from..].windows(pat.len()).position(|w| w == pat).map(|p| from + p);
    let mut out = Vec::new();
    for start in (0..doc.len()).filter(|&i| doc[i] == b'<') {
        let name_end =
            (start + 1..doc.len()).find(|&i| !(doc[i].is_ascii_alphanumeric() || doc[i] == b'_')).unwrap_or(doc.len());
        if name_end == start + 1 {
            continue;
        }
        let Some(gt) = find(start, b">") else { continue };
        if doc[gt - 1] == b'/' {
            out.push((start, gt + 1));
        } else {
            let mut close = b"</".to_vec();
            close.extend_from_slice(&doc[start + 1..name_end]);
            close.push(b'>');
            if let Some(c) = find(gt, &close) {
                out.push((start, c + close.len()));
            }
        }
    }
    out
}

fn apply(doc: &mut Vec<u8>, edit: &Edit) {
    let n = doc.len();
    match *edit {
        Edit::DeleteByte(p) if n > 0 => {
            doc.remove(p % n);
        }
        Edit::InsertByte(p, b) => doc.insert(p % (n + 1), b),
        Edit::ReplaceByte(p, b) if n > 0 => doc[p % n] = b,
        Edit::ReplaceAttribute(a, v) => {
            let attrs = attribute_values(doc);
            if !attrs.is_empty() {
                let (s, e) = attrs[a % attrs.len()];
                doc.splice(s..e, VALUES[v % VALUES.len()].bytes());
            }
        }
        Edit::DeleteElement(k) => {
            let els = elements(doc);
            if !els.is_empty() {
                let (s, e) = els[k % els.len()];
                doc.drain(s..e);
            }
        }
        Edit::DuplicateElement(k) => {
            let els = elements(doc);
            if !els.is_empty() {
                let (s, e) = els[k % els.len()];
                let copy: Vec<u8> = doc[s..e].to_vec();
                doc.splice(e..e, copy);
            }
        }
        Edit::DeleteRange(p, len) if n > 0 => {
            let s = p % n;
            doc.drain(s..(s + len).min(n));
        }
        _ => {}
    }
}

/// Run every algorithm on `model` with random (sometimes non-finite, sometimes wrongly sized)
/// inputs; they may return errors but must not panic.
fn exercise(model: &Model, seed: u64) {
    let mut rng = Rng::new(seed);
    let nv = model.nv();
    let mut data = Data::new(model);
    let nframes = model.frames().len();
    for round in 0..3 {
        let len = if round == 2 && seed.is_multiple_of(7) { nv + 1 } else { nv };
        let mut x = || -> Vec<f64> {
            let mut v = rng.vec(len, 3.0);
            if round == 1 && !v.is_empty() {
                let k = (seed as usize) % v.len();
                v[k] = [f64::NAN, f64::INFINITY, -1e300][(seed as usize / 3) % 3];
            }
            v
        };
        let (q, v, a, tau) = (x(), x(), x(), x());
        let frame = (seed as usize).wrapping_add(round) % (nframes + 1); // sometimes out of range
        let d = &mut data;
        let _ = model.forward_kinematics(d, &q);
        let _ = model.frame_jacobian(d, &q, frame);
        let _ = model.frame_jacobian_time_variation_v(d, &q, &v, frame);
        let _ = model.rnea(d, &q, &v, &a);
        let _ = model.crba(d, &q);
        let _ = model.aba(d, &q, &v, &tau);
        let _ = model.generalized_gravity(d, &q);
        let _ = model.nonlinear_effects(d, &q, &v);
        let _ = model.coriolis_matrix(d, &q, &v);
        let _ = model.center_of_mass(d, &q);
        let _ = model.center_of_mass_velocity(d, &q, &v);
        let _ = model.com_jacobian(d, &q);
        let _ = model.centroidal_momentum_matrix(d, &q);
        let _ = model.centroidal_momentum(d, &q, &v);
        let _ = model.centroidal_momentum_time_variation(d, &q, &v);
        let _ = d.frame_placement(frame);
        let _ = d.joint_placement(round);
    }
    // Data made for another model is rejected, not indexed out of bounds.
    if let Ok(other) = Model::from_urdf_str(GOOD) {
        let mut wrong = Data::new(&other);
        let q = vec![0.0; nv];
        let _ = model.forward_kinematics(&mut wrong, &q);
        let _ = model.crba(&mut wrong, &q);
        let _ = model.aba(&mut wrong, &q, &q, &q);
        let _ = model.centroidal_momentum_time_variation(&mut wrong, &q, &q);
    }
}

proptest! {
    // 4000 cases by default (about a second in release); `PROPTEST_CASES=200000` for a long run.
    #![proptest_config(ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(4000),
        failure_persistence: None,
        .. ProptestConfig::default()
    })]

    #[test]
    fn mutated_urdf_never_panics(edits in prop::collection::vec(edit_strategy(), 1..5), seed in any::<u64>()) {
        let mut doc = BRANCHED_URDF.as_bytes().to_vec();
        for e in &edits {
            apply(&mut doc, e);
        }
        let text = String::from_utf8_lossy(&doc).into_owned();
        let loaded = catch_unwind(|| Model::from_urdf_str(&text));
        prop_assert!(loaded.is_ok(), "the loader panicked on\n{text}");
        if let Ok(Ok(model)) = loaded {
            let ran = catch_unwind(AssertUnwindSafe(|| exercise(&model, seed)));
            prop_assert!(ran.is_ok(), "an algorithm panicked on the model of\n{text}");
        }
    }
}

/// The mutator reaches the deep validation (not only XML errors) and also leaves valid models.
#[test]
fn mutator_covers_the_validation() {
    let mut rng = Rng::new(42);
    let mut kinds = std::collections::BTreeSet::new();
    let mut ok = 0;
    for _ in 0..600 {
        let mut doc = BRANCHED_URDF.as_bytes().to_vec();
        let pick = |rng: &mut Rng| ((rng.uniform() + 1.0) * 1e6) as usize;
        let edit = match pick(&mut rng) % 3 {
            0 => Edit::ReplaceAttribute(pick(&mut rng), pick(&mut rng)),
            1 => Edit::DeleteElement(pick(&mut rng)),
            _ => Edit::DuplicateElement(pick(&mut rng)),
        };
        apply(&mut doc, &edit);
        match Model::from_urdf_str(&String::from_utf8_lossy(&doc)) {
            Ok(_) => ok += 1,
            Err(e) => {
                let dbg = format!("{e:?}");
                kinds.insert(dbg.split([' ', '{', '(']).next().unwrap_or_default().to_owned());
            }
        }
    }
    assert!(ok > 0, "no mutant loaded");
    for kind in [
        "Xml",
        "NonFinite",
        "DuplicateLink",
        "DuplicateJoint",
        "MissingLink",
        "MultipleRoots",
        "Cycle",
        "MissingLimit",
        "InvalidLimit",
        "InvalidInertia",
        "UnknownJointType",
    ] {
        assert!(kinds.contains(kind), "the mutator never produced {kind}: {kinds:?}");
    }
}

#[test]
fn huge_finite_values_are_out_of_range() {
    let doc = common::BRANCHED_URDF.replace(r#"<mass value="1.5"/>"#, r#"<mass value="1e308"/>"#);
    match ballbot_model::Model::from_urdf_str(&doc) {
        Err(ballbot_model::ModelError::OutOfRange { element, field: "mass", .. }) => {
            assert!(element.contains("slider"))
        }
        other => panic!("{other:?}"),
    }
    let doc = common::BRANCHED_URDF.replace(r#"<origin xyz="0 0 0.4"/>"#, r#"<origin xyz="0 0 1e300"/>"#);
    assert!(matches!(
        ballbot_model::Model::from_urdf_str(&doc),
        Err(ballbot_model::ModelError::OutOfRange { field: "origin xyz", .. })
    ));
}
