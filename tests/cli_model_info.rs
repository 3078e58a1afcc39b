//! `ballbot model info` end to end: the built binary on the 7-DOF ballbot URDF and on broken
//! URDFs, checking the output and the exit codes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ballbot(args: &[&str]) -> Output {
    match Command::new(env!("CARGO_BIN_EXE_ballbot")).args(args).output() {
        Ok(o) => o,
        Err(e) => panic!("cannot run ballbot: {e}"),
    }
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A fresh scratch directory for this test process.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ballbot-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    dir
}

/// A small branched robot, used when the repository robot is absent.
const FALLBACK: &str = r#"<robot name="fallback">
  <link name="base"/>
  <link name="a"><inertial><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="b"><inertial><origin xyz="0 0 1"/><mass value="1"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <joint name="ja" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="5" velocity="2"/></joint>
  <joint name="jb" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/><limit lower="0" upper="0.5" effort="50" velocity="1"/></joint>
</robot>"#;

/// The robot under test: the 7-DOF ballbot if present, else `FALLBACK` in a temp file.
fn robot() -> (PathBuf, bool) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("robots/cmu_ballbot_7dof.urdf");
    if path.exists() {
        return (path, true);
    }
    let path = scratch("fallback").join("fallback.urdf");
    if let Err(e) = std::fs::write(&path, FALLBACK) {
        panic!("cannot write {}: {e}", path.display());
    }
    (path, false)
}

#[test]
fn text_report_of_the_robot() {
    let (path, ballbot7) = robot();
    let o = ballbot(&["model", "info", &path.to_string_lossy()]);
    let out = stdout(&o);
    assert!(o.status.success(), "exit {:?}, stderr:\n{}", o.status, stderr(&o));
    assert!(stderr(&o).is_empty(), "{}", stderr(&o));
    for needle in ["nq = ", "total mass: ", "centre of mass at q = 0: [", "kinematic tree", "link masses:"] {
        assert!(out.contains(needle), "no `{needle}` in\n{out}");
    }
    if ballbot7 {
        assert!(out.starts_with("robot: cmu_ballbot_7dof\n"), "{out}");
        assert!(out.contains("nq = 19, nv = 19"), "{out}");
        // Every coordinate appears once, in order, with its joint.
        for k in 0..19 {
            assert_eq!(out.matches(&format!(", q[{k}], ")).count(), 1, "q[{k}] in\n{out}");
        }
        for joint in ["ball_x", "ball_y", "lean_x", "lean_y", "yaw", "left_j1", "left_j7", "right_j1", "right_j7"] {
            assert!(out.lines().any(|l| l.trim_start().starts_with(&format!("{joint}: "))), "joint {joint} in\n{out}");
        }
        assert!(out.lines().any(|l| l.trim_start().starts_with("ee_right_joint: fixed -> ee_right ")), "{out}");
        // The right arm hangs deeper in the tree than the ball joints.
        let indent = |name: &str| {
            out.lines()
                .find(|l| l.trim_start().starts_with(&format!("{name}: ")))
                .map(|l| l.len() - l.trim_start().len())
                .unwrap_or(0)
        };
        assert!(indent("right_j1") > indent("yaw") && indent("yaw") > indent("ball_x"), "{out}");
        assert!(out.lines().any(|l| l.split_whitespace().take(2).eq(["body", "81.65"])), "body mass row in\n{out}");
    } else {
        assert!(out.starts_with("robot: fallback\n"), "{out}");
        assert!(out.contains("nq = 2, nv = 2"), "{out}");
        assert!(out.contains("total mass: 3 kg"), "{out}");
    }
}

#[test]
fn json_report_of_the_robot() {
    let (path, ballbot7) = robot();
    let o = ballbot(&["model", "info", "--json", &path.to_string_lossy()]);
    assert!(o.status.success(), "exit {:?}, stderr:\n{}", o.status, stderr(&o));
    let j: serde_json::Value = match serde_json::from_slice(&o.stdout) {
        Ok(j) => j,
        Err(e) => panic!("stdout is not JSON ({e}):\n{}", stdout(&o)),
    };
    let nv = j["nv"].as_u64().unwrap_or(0) as usize;
    assert_eq!(j["nq"], j["nv"]);
    assert_eq!(j["joint_names"].as_array().map(|a| a.len()), Some(nv));
    let links = j["links"].as_array().cloned().unwrap_or_default();
    let joints = j["joints"].as_array().cloned().unwrap_or_default();
    assert_eq!(links.len(), joints.len() + 1, "a tree has one more link than joints");
    let link_mass: f64 = links.iter().filter_map(|l| l["mass"].as_f64()).sum();
    let total = j["total_mass"].as_f64().unwrap_or(f64::NAN);
    assert!(total > 0.0 && total <= link_mass + 1e-9, "total {total}, links {link_mass}");
    assert_eq!(j["com_at_zero"].as_array().map(|a| a.len()), Some(3));
    if ballbot7 {
        assert_eq!(j["name"], "cmu_ballbot_7dof");
        assert_eq!(nv, 19);
        assert_eq!(j["joint_names"][0], "ball_x");
        let yaw = joints.iter().find(|x| x["name"] == "yaw").cloned().unwrap_or_default();
        assert_eq!(yaw["type"], "continuous");
        let ee = joints.iter().find(|x| x["name"] == "ee_right_joint").cloned().unwrap_or_default();
        assert_eq!(ee["type"], "fixed");
        assert_eq!(ee["coordinate"], serde_json::Value::Null);
        // The COM at q = 0 is above the ball, below the shoulders.
        let z = j["com_at_zero"][2].as_f64().unwrap_or(f64::NAN);
        assert!(z > 0.185 && z < 1.3, "COM height {z}");
    } else {
        assert_eq!(j["name"], "fallback");
    }
}

#[test]
fn broken_urdfs_exit_2_with_the_model_error() {
    let dir = scratch("broken");
    let cases = [
        ("malformed.urdf", "<robot name=\"x\"><link name=\"a\"></robot>", "malformed URDF XML"),
        (
            "banana.urdf",
            &FALLBACK.replace("type=\"prismatic\"", "type=\"banana\""),
            "joint `jb` has unknown type `banana`",
        ),
        ("ghost.urdf", &FALLBACK.replace("<child link=\"b\"/>", "<child link=\"ghost\"/>"), "`ghost`"),
        ("mass.urdf", &FALLBACK.replace("<mass value=\"2\"/>", "<mass value=\"-2\"/>"), "link `a` has a negative mass"),
        // 30 000 levels deep: it aborted the CLI with a stack overflow (exit 134).
        (
            "deep.urdf",
            &format!(
                "<robot name=\"r\"><link name=\"a\">{}{}</link></robot>",
                "<x>".repeat(30_000),
                "</x>".repeat(30_000)
            ),
            "deeper than 64 levels",
        ),
        ("large.urdf", &format!("<robot name=\"r\">{}</robot>", " ".repeat(9 << 20)), "more than the 8388608 read"),
    ];
    for (file, text, message) in cases {
        let path = dir.join(file);
        if let Err(e) = std::fs::write(&path, text) {
            panic!("cannot write {}: {e}", path.display());
        }
        for json in [false, true] {
            let mut args = vec!["model", "info"];
            if json {
                args.push("--json");
            }
            let p = path.to_string_lossy().into_owned();
            args.push(&p);
            let o = ballbot(&args);
            assert_eq!(o.status.code(), Some(2), "{file}: stdout\n{}\nstderr\n{}", stdout(&o), stderr(&o));
            assert!(o.stdout.is_empty(), "{file}: {}", stdout(&o));
            let err = stderr(&o);
            assert!(err.starts_with("error: ") && err.contains(message), "{file}: `{err}` lacks `{message}`");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_file_and_usage_errors() {
    let o = ballbot(&["model", "info", "/nonexistent/robot.urdf"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("cannot read URDF file /nonexistent/robot.urdf"), "{}", stderr(&o));
    let o = ballbot(&["model", "info"]);
    assert_eq!(o.status.code(), Some(2), "clap usage error");
    let o = ballbot(&["model", "--help"]);
    assert!(o.status.success());
    assert!(stdout(&o).contains("info"), "{}", stdout(&o));
}
