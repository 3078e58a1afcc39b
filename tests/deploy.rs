//! The robot's deployment (issue 18, item 2): the systemd unit's confinement, measured offline
//! by `systemd-analyze security`, and the .deb that `cargo deb` builds from the release
//! binaries, unpacked into a scratch root and checked file by file. Under `CI=true` both tools
//! must be there (`.ci/run` installs cargo-deb); elsewhere a missing one is said and its check
//! skipped.

use std::path::{Path, PathBuf};
use std::process::Command;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true")
}

/// Whether `program --version` runs; a missing tool fails the test under CI.
fn have(program: &str, args: &[&str]) -> bool {
    let ok = Command::new(program).args(args).output().is_ok_and(|o| o.status.success());
    assert!(ok || !in_ci(), "{program} is missing (CI=true: .ci/run installs it)");
    if !ok {
        eprintln!("skipped: {program} {} is not installed", args.join(" "));
    }
    ok
}

/// `systemd-analyze security --offline=yes`'s overall exposure of `unit`.
fn exposure(unit: &Path) -> f64 {
    let out = Command::new("systemd-analyze")
        .args(["security", "--offline=yes"])
        .arg(unit)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let text = String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    let line = text.lines().find(|l| l.contains("Overall exposure level")).unwrap_or_else(|| panic!("{text}"));
    let value = line.rsplit(':').next().and_then(|v| v.split_whitespace().next()).and_then(|v| v.parse().ok());
    value.unwrap_or_else(|| panic!("no exposure in {line:?}"))
}

#[test]
fn the_unit_is_confined_to_an_exposure_of_at_most_2_5() {
    if !have("systemd-analyze", &["--version"]) {
        return;
    }
    let unit = Path::new(ROOT).join("deploy/ballbotd.service");
    let e = exposure(&unit);
    println!("systemd-analyze security: exposure {e}");
    assert!(e <= 2.5, "exposure {e}");
}

/// `dpkg-deb -c`'s listing: path (without the leading `./`) and mode string.
fn listing(deb: &Path) -> Vec<(String, String)> {
    let out = Command::new("dpkg-deb").arg("-c").arg(deb).output().unwrap_or_else(|e| panic!("{e}"));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            let mode = f.next()?.to_owned();
            let path = f.nth(4)?.trim_start_matches("./").to_owned();
            Some((path, mode))
        })
        .collect()
}

#[test]
fn the_deb_installs_the_daemon_its_unit_configs_user_and_directories() {
    if !(have("dpkg-deb", &["--version"]) && have(&cargo(), &["deb", "--version"])) {
        return;
    }
    let scratch = std::env::temp_dir().join(format!("ballbot-deb-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).unwrap_or_else(|e| panic!("{e}"));
    let deb = scratch.join("ballbot.deb");
    // The release binaries this test run was built with (`cargo test --release`).
    let built = Command::new(cargo())
        .args(["deb", "--no-build", "--strip", "--fast", "--output"])
        .arg(&deb)
        .current_dir(ROOT)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(built.status.success(), "cargo deb: {}", String::from_utf8_lossy(&built.stderr));
    let files = listing(&deb);
    let mode = |path: &str| files.iter().find(|(p, _)| p == path).map(|(_, m)| m.clone());
    for (path, want) in [
        ("usr/bin/ballbotd", "-rwxr-xr-x"),
        ("usr/bin/ballbot", "-rwxr-xr-x"),
        ("usr/bin/ballbot-fakedriver", "-rwxr-xr-x"),
        ("etc/ballbot/robot.toml", "-rw-r-----"),
        ("etc/ballbot/sim.toml", "-rw-r-----"),
        ("usr/lib/sysusers.d/ballbot.conf", "-rw-r--r--"),
        ("usr/lib/tmpfiles.d/ballbot.conf", "-rw-r--r--"),
        ("usr/share/doc/ballbot/ballbotd.toml", "-rw-r--r--"),
        ("usr/share/doc/ballbot/OPERATOR.md", "-rw-r--r--"),
    ] {
        assert_eq!(mode(path).as_deref(), Some(want), "{path} in {files:?}");
    }
    let unit = files
        .iter()
        .map(|(p, _)| p.as_str())
        .find(|p| p.ends_with("systemd/system/ballbotd.service"))
        .unwrap_or_else(|| panic!("no unit in {files:?}"));
    // Unpacked into a scratch root: the files are the repository's, and the binary runs.
    let root = scratch.join("root");
    let x = Command::new("dpkg-deb").arg("-x").arg(&deb).arg(&root).status().unwrap_or_else(|e| panic!("{e}"));
    assert!(x.success());
    for (packaged, source) in [
        (unit, "deploy/ballbotd.service"),
        ("etc/ballbot/robot.toml", "deploy/robot.toml"),
        ("usr/lib/sysusers.d/ballbot.conf", "deploy/ballbot.sysusers"),
        ("usr/lib/tmpfiles.d/ballbot.conf", "deploy/ballbot.tmpfiles"),
    ] {
        let read = |p: PathBuf| std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert_eq!(read(root.join(packaged)), read(Path::new(ROOT).join(source)), "{packaged}");
    }
    let sysusers = std::fs::read_to_string(root.join("usr/lib/sysusers.d/ballbot.conf")).unwrap_or_default();
    assert!(sysusers.lines().any(|l| l.starts_with("u ballbot ")), "{sysusers}");
    let check = Command::new(root.join("usr/bin/ballbotd"))
        .arg("--config")
        .arg(root.join("etc/ballbot/sim.toml"))
        .arg("--check-config")
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stderr));
    assert!(String::from_utf8_lossy(&check.stdout).starts_with("config valid: the 7dof simulator"));
    // The control files: the configs are conffiles; the postinst makes the user and the
    // directories and registers the unit without enabling or starting it.
    let control = scratch.join("control");
    let e = Command::new("dpkg-deb").arg("-e").arg(&deb).arg(&control).status().unwrap_or_else(|e| panic!("{e}"));
    assert!(e.success());
    let conffiles = std::fs::read_to_string(control.join("conffiles")).unwrap_or_default();
    assert!(
        conffiles.contains("/etc/ballbot/robot.toml") && conffiles.contains("/etc/ballbot/sim.toml"),
        "{conffiles}"
    );
    let postinst = std::fs::read_to_string(control.join("postinst")).unwrap_or_default();
    let sysusers_at = postinst.find("systemd-sysusers").unwrap_or_else(|| panic!("{postinst}"));
    let tmpfiles_at = postinst.find("systemd-tmpfiles --create ballbot.conf").unwrap_or_else(|| panic!("{postinst}"));
    assert!(sysusers_at < tmpfiles_at, "the user exists before its directories are made: {postinst}");
    assert!(postinst.contains("deb-systemd-helper") && !postinst.contains("#DEBHELPER#"), "{postinst}");
    // Neither an install nor an upgrade starts or restarts the daemon: the operator does.
    assert!(!postinst.contains("try-restart") && !postinst.contains("invoke start"), "{postinst}");
    let fields = Command::new("dpkg-deb").arg("-f").arg(&deb).args(["Package", "Depends"]).output();
    let fields = fields.map(|o| String::from_utf8_lossy(&o.stdout).into_owned()).unwrap_or_default();
    assert!(fields.contains("Package: ballbot") && fields.contains("systemd"), "{fields}");
    let size = std::fs::metadata(&deb).map(|m| m.len()).unwrap_or(0);
    println!("{}: {} KiB, {} entries, unit at /{unit}", deb.display(), size / 1024, files.len());
    let _ = std::fs::remove_dir_all(&scratch);
}

fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned())
}
