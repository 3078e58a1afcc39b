//! `ballbotd` end to end on the built-in simulator, as a process: SIGTERM stops safely with
//! a complete log, SIGKILL leaves a readable one, sd_notify READY and the watchdog cadence,
//! and the systemd unit verifies.

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use ballbot::config::DEFAULT_TOML;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ballbotd-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    dir
}

/// The default config with the overrun and stall reactions relaxed to their largest values (1 s
/// each): these tests share a loaded 2-core machine, where a streak of late ticks or a 40 ms
/// stall is the machine's doing, not the daemon's (the stall test sets its own bound).
fn config(dir: &Path, extra: &[(&str, &str)]) -> PathBuf {
    let prefix = format!("prefix = \"ballbot-test/{}\"", dir.file_name().and_then(|n| n.to_str()).unwrap_or("x"));
    let mut text = DEFAULT_TOML
        .replace("overrun_streak = 10", "overrun_streak = 500")
        .replace("stall_ms = 50.0", "stall_ms = 1000.0")
        .replace("period_s = 1.0", "period_s = 0.5")
        .replace("prefix = \"ballbot\"", &prefix);
    for (from, to) in extra {
        assert!(text.contains(from), "{from}");
        text = text.replace(from, to);
    }
    let path = dir.join("ballbotd.toml");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    path
}

struct Daemon {
    child: Child,
    lines: Receiver<(Instant, String)>,
    seen: Vec<String>,
}

fn spawn(config: &Path, args: &[&str], env: &[(&str, &str)]) -> Daemon {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ballbotd"));
    cmd.arg("--config").arg(config).args(args).stderr(Stdio::piped()).stdout(Stdio::null());
    for (k, v) in env {
        cmd.env(k, v);
    }
    let mut child = cmd.spawn().unwrap_or_else(|e| panic!("{e}"));
    let stderr = child.stderr.take().unwrap_or_else(|| panic!("no stderr"));
    let (tx, lines) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send((Instant::now(), line)).is_err() {
                break;
            }
        }
    });
    Daemon { child, lines, seen: Vec::new() }
}

impl Daemon {
    /// Wait (at most `timeout`) for a line containing `text`.
    fn wait_for(&mut self, text: &str, timeout: Duration) -> String {
        let end = Instant::now() + timeout;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok((_, line)) => {
                    self.seen.push(line.clone());
                    if line.contains(text) {
                        return line;
                    }
                }
                Err(_) => break,
            }
        }
        panic!("no line with `{text}` within {timeout:?}; saw:\n{}", self.seen.join("\n"));
    }

    fn signal(&self, signal: libc::c_int) {
        // SAFETY: our own child's pid.
        let r = unsafe { libc::kill(self.child.id() as libc::pid_t, signal) };
        assert_eq!(r, 0);
    }

    fn wait_exit(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let end = Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait().unwrap_or_else(|e| panic!("{e}")) {
                for (_, line) in self.lines.try_iter() {
                    self.seen.push(line);
                }
                return status;
            }
            if Instant::now() > end {
                let _ = self.child.kill();
                panic!("ballbotd did not exit within {timeout:?}; saw:\n{}", self.seen.join("\n"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Ticks in a finished line `... after N ticks ...`.
fn ticks_run(line: &str) -> u64 {
    line.split(" after ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no tick count in `{line}`"))
}

/// `/sensors` ticks readable from a (possibly truncated) MCAP file, and the uncompressed bytes
/// of every message read.
fn logged_ticks(path: &Path) -> (Vec<u64>, u64) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    let mut ticks = Vec::new();
    let mut total = 0u64;
    let stream = mcap::MessageStream::new(&bytes).unwrap_or_else(|e| panic!("{e}"));
    for m in stream {
        let Ok(m) = m else { break };
        total += m.data.len() as u64;
        if m.channel.topic == "/sensors" {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
            ticks.push(v["tick"].as_u64().unwrap_or_else(|| panic!("no tick")));
        }
    }
    (ticks, total)
}

#[test]
fn sigterm_holds_station_then_legs_and_leaves_a_complete_log() {
    let _turn = one_driver_pair_at_a_time();
    let dir = scratch("sigterm");
    let cfg = config(&dir, &[]);
    let log = dir.join("run.mcap");
    let mut d = spawn(&cfg, &["--log", log.to_str().unwrap_or_default()], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    d.signal(libc::SIGTERM);
    let status = d.wait_exit(Duration::from_secs(20));
    assert!(status.success(), "{status:?}\n{}", d.seen.join("\n"));
    let last = d
        .seen
        .iter()
        .find(|l| l.contains("stopped in"))
        .cloned()
        .unwrap_or_else(|| panic!("no summary:\n{}", d.seen.join("\n")));
    assert!(last.contains("stopped in safe-stop") && last.contains("legs down: true"), "{last}");
    let n = ticks_run(&last);
    let (ticks, _) = logged_ticks(&log);
    assert_eq!(ticks.len() as u64, n, "ticks logged == ticks run");
    assert!(ticks.iter().enumerate().all(|(i, &t)| t == i as u64));
    assert!(last.contains(&format!("log {n} ticks")) && last.contains(" 0 dropped"), "{last}");

    // The log says what happened: balancing, then the stop's safe stop and its legs.
    let bytes = std::fs::read(&log).unwrap_or_else(|e| panic!("{e}"));
    let events: Vec<String> = mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/events")
        .map(|m| String::from_utf8_lossy(&m.data).into_owned())
        .collect();
    let all = events.join("\n");
    for cause in ["request:balance", "transition-done", "request:stop", "hold-done"] {
        assert!(all.contains(cause), "{cause} missing in\n{all}");
    }

    // The Python `mcap` package reads it, summary and statistics included (when installed;
    // CI installs it).
    let script = format!(
        "from mcap.reader import make_reader\nr = make_reader(open({:?}, 'rb'))\ns = r.get_summary()\nn = sum(1 for _, c, _ in r.iter_messages() if c.topic == '/sensors')\nprint(n, s.statistics.message_count, len(s.chunk_indexes))",
        log.display().to_string()
    );
    match Command::new("python3").args(["-c", &script]).output() {
        Ok(out) if out.status.success() => {
            let text = String::from_utf8_lossy(&out.stdout);
            let fields: Vec<u64> = text.split_whitespace().filter_map(|s| s.parse().ok()).collect();
            assert_eq!(fields.first(), Some(&n), "{text}");
            assert!(fields.get(2).is_some_and(|&c| c > 1), "chunked: {text}");
        }
        Ok(out) if std::env::var_os("CI").is_none() => {
            eprintln!("python mcap reader not run: {}", String::from_utf8_lossy(&out.stderr))
        }
        other => panic!("python mcap reader: {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sigkill_leaves_a_log_that_reads_up_to_its_last_chunk() {
    // Its replays and extra daemons load both cores: not beside a UDP run (see the lock).
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("sigkill");
    let cfg = config(&dir, &[("chunk_kib = 64", "chunk_kib = 32")]);
    let log = dir.join("run.mcap");
    let mut d = spawn(&cfg, &["--log", log.to_str().unwrap_or_default()], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    let line = d.wait_for("ballbotd t=", Duration::from_secs(5));
    // Give the writer time beyond the status line (generously: a loaded machine may starve
    // it), then kill without warning.
    std::thread::sleep(Duration::from_millis(500));
    d.signal(libc::SIGKILL);
    d.wait_exit(Duration::from_secs(10));
    let t: f64 = line
        .split("t=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    let ticks_by_status = (t * 500.0).round() as u64;
    let (ticks, bytes) = logged_ticks(&log);
    assert!(!ticks.is_empty());
    assert!(ticks.iter().enumerate().all(|(i, &k)| k == i as u64), "contiguous from tick 0");
    let per_tick = bytes as f64 / ticks.len() as f64;
    let ticks_per_chunk = (32.0 * 1024.0 / per_tick).ceil() as u64;
    let lost = ticks_by_status.saturating_sub(ticks.len() as u64);
    assert!(
        lost <= ticks_per_chunk,
        "{} ticks read, {ticks_by_status} run by the last status line, a chunk holds {ticks_per_chunk}",
        ticks.len()
    );
    println!(
        "SIGKILL: {} ticks readable, {ticks_by_status} run at the last status line, chunk = {ticks_per_chunk} ticks",
        ticks.len()
    );
    // The standard seeking reader fails on the killed file (observation 7 of issue 16) ...
    let python = |path: &Path| {
        let script = format!(
            "from mcap.reader import make_reader\nr = make_reader(open({:?}, 'rb'))\nprint(sum(1 for _, c, _ in r.iter_messages() if c.topic == '/sensors'))",
            path.display().to_string()
        );
        Command::new("python3").args(["-c", &script]).output().ok().filter(|_| python_mcap())
    };
    if let Some(out) = python(&log) {
        assert!(!out.status.success(), "the killed log read whole: {}", String::from_utf8_lossy(&out.stdout));
    }
    // ... which the replay refuses, naming the cut ...
    let replay = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_ballbot")).arg("replay").args(args).output();
        let out = out.unwrap_or_else(|e| panic!("{e}"));
        (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr))
    };
    let (code, text) = replay(&[log.to_str().unwrap_or_default()]);
    assert!(code == Some(3) && text.contains("without its summary (killed or truncated)"), "{code:?} {text}");
    // ... and `ballbot log recover` makes whole: the standard reader reads every tick.
    let out = Command::new(env!("CARGO_BIN_EXE_ballbot")).args(["log", "recover"]).arg(&log).output();
    let out = out.unwrap_or_else(|e| panic!("{e}"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let recovered = dir.join("run.recovered.mcap");
    if let Some(out) = python(&recovered) {
        let n: Option<u64> = String::from_utf8_lossy(&out.stdout).trim().parse().ok();
        assert_eq!(n, Some(ticks.len() as u64), "{}", String::from_utf8_lossy(&out.stderr));
    }
    // Chunks close at tick boundaries: every tick the killed log holds is whole and replays.
    let (code, text) = replay(&["--allow-gaps", recovered.to_str().unwrap_or_default()]);
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains(&format!("replayed {} of the {} ticks", ticks.len(), ticks.len())), "{text}");
    assert!(text.contains("skipped: recovered from") && text.contains("identical: every replayed command"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The Python `mcap` package is there (CI installs it; elsewhere its checks are skipped).
fn python_mcap() -> bool {
    let ok = Command::new("python3").args(["-c", "import mcap"]).output().is_ok_and(|o| o.status.success());
    assert!(ok || std::env::var_os("CI").is_none(), "CI runs without the Python mcap package");
    ok
}

#[test]
fn a_log_is_never_overwritten_nor_shared_and_a_failed_start_leaves_none() {
    // Its replays and extra daemons load both cores: not beside a UDP run (see the lock).
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("never-lost");
    let cfg = config(&dir, &[]);
    let log = dir.join("run.mcap");
    let mut d = spawn(&cfg, &["--duration", "3", "--log", log.to_str().unwrap_or_default()], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    // While it runs: a second daemon on the same path is refused, and the log is locked.
    let second = Command::new(env!("CARGO_BIN_EXE_ballbotd"))
        .args(["--sim", "--duration", "1", "--log"])
        .arg(&log)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(second.status.code() == Some(1) && err.contains("exists: a log is never overwritten"), "{err}");
    let check = Command::new(env!("CARGO_BIN_EXE_ballbot")).args(["log", "check"]).arg(&log).output();
    let check = check.unwrap_or_else(|e| panic!("{e}"));
    assert!(String::from_utf8_lossy(&check.stderr).contains("locked by another process"), "{check:?}");
    assert!(d.wait_exit(Duration::from_secs(30)).success());
    let first = std::fs::read(&log).unwrap_or_else(|e| panic!("{e}"));
    let check = Command::new(env!("CARGO_BIN_EXE_ballbot")).args(["log", "check"]).arg(&log).output();
    let check = check.unwrap_or_else(|e| panic!("{e}"));
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stdout));
    // After it: the same path is still refused, and the first run's log is untouched.
    let again = Command::new(env!("CARGO_BIN_EXE_ballbotd"))
        .args(["--sim", "--duration", "1", "--log"])
        .arg(&log)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(again.status.code(), Some(1));
    assert!(std::fs::read(&log).is_ok_and(|b| b == first), "the first log changed");

    // --log-dir: every run its own file, named by its start time and pid.
    let logs = dir.join("logs");
    for _ in 0..2 {
        let run = Command::new(env!("CARGO_BIN_EXE_ballbotd"))
            .args(["--sim", "--duration", "0.2", "--log-dir"])
            .arg(&logs)
            .output()
            .unwrap_or_else(|e| panic!("{e}"));
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    }
    let names: Vec<String> = std::fs::read_dir(&logs)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    assert!(names.iter().all(|n| n.starts_with("ballbotd-20") && n.ends_with(".mcap") && n.contains('T')), "{names:?}");

    // A start that fails after the log was opened (the UDP port taken) leaves no log behind.
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"));
    let port = taken.local_addr().map(|a| a.port()).unwrap_or_else(|e| panic!("{e}"));
    let udp = config(
        &dir,
        &[
            ("kind = \"sim\"", "kind = \"udp\""),
            ("bind = \"127.0.0.1:47000\"", &format!("bind = \"127.0.0.1:{port}\"")),
        ],
    );
    ballbot_io::auth::LinkKey::generate(&dir.join("link.key")).unwrap_or_else(|e| panic!("{e}"));
    let failed_dir = dir.join("failed");
    let failed = Command::new(env!("CARGO_BIN_EXE_ballbotd"))
        .arg("--config")
        .arg(&udp)
        .arg("--log-dir")
        .arg(&failed_dir)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    let err = String::from_utf8_lossy(&failed.stderr);
    assert_eq!(failed.status.code(), Some(1), "{err}");
    assert!(err.contains("removed"), "{err}");
    let left = std::fs::read_dir(&failed_dir).map(|d| d.count()).unwrap_or(0);
    assert_eq!(left, 0, "a failed start left a log: {err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_damaged_log_is_refused_naming_the_damage_and_allow_gaps_replays_what_is_there() {
    // Its replays and extra daemons load both cores: not beside a UDP run (see the lock).
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("damaged");
    let cfg = config(&dir, &[]);
    let log = dir.join("run.mcap");
    let mut d = spawn(&cfg, &["--duration", "3", "--log", log.to_str().unwrap_or_default()], &[]);
    assert!(d.wait_exit(Duration::from_secs(30)).success());
    let bytes = std::fs::read(&log).unwrap_or_else(|e| panic!("{e}"));
    let whole = ballbot::daemon::replay::replay(&log, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(whole.problems.is_empty() && whole.ticks == whole.logged_ticks && whole.ticks > 2000, "{whole:?}");
    let n = bytes.len();
    let mut flipped = bytes.clone();
    for k in 0..10 {
        if let Some(b) = flipped.get_mut(n / 3 + k * 997) {
            *b ^= 0x04;
        }
    }
    let mut zeroed = bytes.clone();
    for b in zeroed.iter_mut().skip(n / 2).take(4096) {
        *b = 0;
    }
    let cut = bytes.get(..n * 3 / 5).unwrap_or(&[]).to_vec();
    for (name, damaged) in [("flipped", flipped), ("zeroed", zeroed), ("cut", cut)] {
        let path = dir.join(format!("{name}.mcap"));
        std::fs::write(&path, &damaged).unwrap_or_else(|e| panic!("{e}"));
        let out = Command::new(env!("CARGO_BIN_EXE_ballbot")).arg("replay").arg(&path).output();
        let out = out.unwrap_or_else(|e| panic!("{e}"));
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{name}: {err}");
        // A cut log has lost its end with its summary: what is missing is not known, only that.
        let named = if name == "cut" { "without its summary" } else { "ticks missing" };
        assert!(err.contains("is damaged or has gaps") && err.contains(named), "{name}: {err}");
        assert!(!String::from_utf8_lossy(&out.stdout).contains("identical"), "{name}");
        let r = ballbot::daemon::replay::replay(&path, ballbot::daemon::replay::ReplayOptions { allow_gaps: true })
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let missing: u64 = r.missing.iter().map(|(a, b)| b - a + 1).sum();
        assert!(r.ticks < whole.ticks && (missing > 0 || name == "cut"), "{name}: {r:?}");
        assert_eq!(
            r.ticks + missing + r.after_gap,
            r.logged_ticks,
            "{name}: every tick replayed, missing or after the gap"
        );
        assert_eq!((r.differing, r.mode_differences), (0, 0), "{name}: what is there replays bit for bit");
        println!(
            "{name}: replayed {} of {} ticks, {missing} missing, {} after the gap; {:?}",
            r.ticks, r.logged_ticks, r.after_gap, r.problems
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ready_and_the_watchdog_cadence_reach_our_notify_socket() {
    let _turn = one_driver_pair_at_a_time();
    let dir = scratch("notify");
    let cfg = config(&dir, &[]);
    let socket_path = dir.join("notify.sock");
    let socket = UnixDatagram::bind(&socket_path).unwrap_or_else(|e| panic!("{e}"));
    socket.set_read_timeout(Some(Duration::from_millis(200))).unwrap_or_else(|e| panic!("{e}"));
    let sock = socket_path.to_str().unwrap_or_default();
    // 200 ms watchdog: WATCHDOG=1 every 100 ms.
    let mut d = spawn(&cfg, &["--duration", "3"], &[("NOTIFY_SOCKET", sock), ("WATCHDOG_USEC", "200000")]);
    let mut got: Vec<(Instant, String)> = Vec::new();
    let start = Instant::now();
    let mut buf = [0u8; 256];
    while start.elapsed() < Duration::from_secs(25) {
        match socket.recv(&mut buf) {
            Ok(n) => {
                let msg = String::from_utf8_lossy(buf.get(..n).unwrap_or(&[])).into_owned();
                let done = msg == "STOPPING=1";
                got.push((Instant::now(), msg));
                if done {
                    break;
                }
            }
            Err(_) if d.child.try_wait().ok().flatten().is_some() => break,
            Err(_) => {}
        }
    }
    let status = d.wait_exit(Duration::from_secs(20));
    assert!(status.success());
    assert_eq!(got.first().map(|g| g.1.as_str()), Some("READY=1"));
    assert_eq!(got.last().map(|g| g.1.as_str()), Some("STOPPING=1"));
    // `systemctl status` follows the mode: said once per change, from the loop.
    let statuses: Vec<&str> = got.iter().filter_map(|g| g.1.strip_prefix("STATUS=")).collect();
    assert_eq!(statuses, ["transition", "balancing"], "{got:?}");
    let pings: Vec<Instant> = got.iter().filter(|g| g.1 == "WATCHDOG=1").map(|g| g.0).collect();
    // 3 s at one ping per 50 ticks (100 ms): 30 (exact in ticks; the wall clock may stretch).
    assert_eq!(pings.len(), 30, "{got:?}");
    let gaps: Vec<f64> = pings.windows(2).map(|w| (w[1] - w[0]).as_secs_f64()).collect();
    let max_gap = gaps.iter().copied().fold(0.0, f64::max);
    let mean_gap = gaps.iter().sum::<f64>() / gaps.len() as f64;
    assert!((0.08..0.14).contains(&mean_gap), "mean gap {mean_gap} s");
    assert!(max_gap < 0.2, "a gap of {max_gap} s would trip a 200 ms watchdog");
    println!("watchdog: {} pings, mean gap {:.1} ms, max {:.1} ms", pings.len(), mean_gap * 1e3, max_gap * 1e3);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_systemd_unit_verifies_where_systemd_analyze_exists() {
    let _turn = one_driver_pair_at_a_time();
    let Ok(out) = Command::new("systemd-analyze").arg("--version").output() else {
        eprintln!("systemd-analyze not installed: unit not verified");
        return;
    };
    assert!(out.status.success());
    let dir = scratch("unit");
    let unit = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/ballbotd.service"))
        .unwrap_or_else(|e| panic!("{e}"));
    for key in [
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
        "User=ballbot",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "AmbientCapabilities=CAP_SYS_NICE",
        "CapabilityBoundingSet=CAP_SYS_NICE",
        "LogsDirectory=ballbot",
    ] {
        assert!(unit.lines().any(|l| l.starts_with(key)), "{key}");
    }
    // A restart after a failure logs to a new file: never over the failed run's log.
    let exec = unit.lines().find(|l| l.starts_with("ExecStart=")).unwrap_or_default();
    assert!(exec.contains("--log-dir /var/log/ballbot") && !exec.contains("--log "), "{exec}");
    let unit = unit.replace("/usr/bin/ballbotd", env!("CARGO_BIN_EXE_ballbotd"));
    let path = dir.join("ballbotd.service");
    std::fs::write(&path, unit).unwrap_or_else(|e| panic!("{e}"));
    let out = Command::new("systemd-analyze").arg("verify").arg(&path).output().unwrap_or_else(|e| panic!("{e}"));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_config_names_the_key_and_fails() {
    let _turn = one_driver_pair_at_a_time();
    let dir = scratch("badcfg");
    let cfg = config(&dir, &[("max_lost_frames = 20", "max_lost_frames = 20\nmax_lost_frame = 3")]);
    let out = Command::new(env!("CARGO_BIN_EXE_ballbotd"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("max_lost_frame"), "{err}");
    // Named by its file, said once: the prefix `config:` printed twice was a finding of issue 16.
    assert!(
        err.contains(&format!("ballbotd: {}: config: ", cfg.display())) && !err.contains("config: config"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn replay_reproduces_the_log_bit_for_bit_and_spots_a_tampered_command() {
    let _turn = one_driver_pair_at_a_time();
    let dir = scratch("replay");
    let cfg = config(&dir, &[]);
    let log = dir.join("run.mcap");
    let mut d = spawn(&cfg, &["--duration", "2", "--log", log.to_str().unwrap_or_default()], &[]);
    assert!(d.wait_exit(Duration::from_secs(30)).success());
    let r = ballbot::daemon::replay::replay(&log, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(r.ticks > 1500);
    assert_eq!((r.differing, r.mode_differences), (0, 0), "{r:?}");
    let out =
        Command::new(env!("CARGO_BIN_EXE_ballbot")).arg("replay").arg(&log).output().unwrap_or_else(|e| panic!("{e}"));
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("identical"));

    // The same log with one command nudged by 1e-9 N m at tick 1000.
    let bytes = std::fs::read(&log).unwrap_or_else(|e| panic!("{e}"));
    let tampered = dir.join("tampered.mcap");
    let mut w =
        mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&tampered).unwrap_or_else(|e| panic!("{e}"))))
            .unwrap_or_else(|e| panic!("{e}"));
    for m in mcap::MessageStream::new(&bytes).unwrap_or_else(|e| panic!("{e}")) {
        let mut m = m.unwrap_or_else(|e| panic!("{e}"));
        if m.channel.topic == "/command" {
            let mut v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
            if v["tick"] == 1000 {
                let d0 = v["drive"][0].as_f64().unwrap_or(0.0);
                v["drive"][0] = serde_json::json!(d0 + 1e-9);
                m.data = std::borrow::Cow::Owned(v.to_string().into_bytes());
            }
        }
        w.write(&m).unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    drop(w);
    let r = ballbot::daemon::replay::replay(&tampered, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((r.differing, r.first_difference), (1, Some(1000)), "{r:?}");
    assert!(r.max_difference > 0.0 && r.max_difference < 1e-8);
    let out = Command::new(env!("CARGO_BIN_EXE_ballbot"))
        .arg("replay")
        .arg(&tampered)
        .output()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(out.status.code(), Some(3));
    let _ = std::fs::remove_dir_all(&dir);
}

// ---- over UDP, with ballbot-fakedriver on loopback ----

/// `n` distinct free UDP ports: each socket stays bound until all are chosen, so that the OS
/// cannot hand the same port out twice.
fn free_ports(n: usize) -> Vec<u16> {
    let sockets: Vec<std::net::UdpSocket> =
        (0..n).map(|_| std::net::UdpSocket::bind("127.0.0.1:0").unwrap_or_else(|e| panic!("{e}"))).collect();
    sockets.iter().map(|s| s.local_addr().map(|a| a.port()).unwrap_or_else(|e| panic!("{e}"))).collect()
}

/// Boards of the default layout: the base (id 0) and one per SENSO-Joint.
const BOARDS: u16 = 15;

/// The default config on the UDP transport, its daemon and its 15 boards on free ports.
fn udp_config(dir: &Path) -> PathBuf {
    let ports = free_ports(1 + usize::from(BOARDS));
    let mut swaps = vec![
        ("kind = \"sim\"".to_owned(), "kind = \"udp\"".to_owned()),
        ("bind = \"127.0.0.1:47000\"".to_owned(), format!("bind = \"127.0.0.1:{}\"", ports[0])),
    ];
    for (i, port) in (0..BOARDS).zip(&ports[1..]) {
        swaps.push((format!("address = \"127.0.0.1:{}\"", 47100 + i), format!("address = \"127.0.0.1:{port}\"")));
    }
    let swaps: Vec<(&str, &str)> = swaps.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect();
    let path = config(dir, &swaps);
    // The robot's config names `link.key` beside it: the daemon and the fake driver share it.
    ballbot_io::auth::LinkKey::generate(&dir.join("link.key")).unwrap_or_else(|e| panic!("{e}"));
    path
}

/// The daemon runs of these tests take turns: two daemons side by side on a 2-core machine,
/// at normal scheduling, preempt each other (ticks computed in 2-30 ms instead of 0.1 ms),
/// and that tests the machine: the UDP run with 5 % loss then tilted 3.2-9 deg where alone it
/// tilts 0.4 deg. On the robot the control thread runs SCHED_FIFO on its own CPU.
#[test]
fn a_start_after_a_run_that_did_not_stop_with_its_legs_down_waits_on_the_legs() {
    let _turn = one_driver_pair_at_a_time();
    let dir = scratch("marker");
    let cfg = config(&dir, &[]);
    let state = dir.join("state");
    std::fs::create_dir_all(&state).unwrap_or_else(|e| panic!("{e}"));
    let marker = state.join(ballbot::daemon::marker::MARKER);
    let state_arg = state.to_str().unwrap_or_default();
    // A run killed in its stride leaves its marker.
    let mut d = spawn(&cfg, &["--state-dir", state_arg], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    assert!(marker.exists(), "a run under way is marked");
    d.child.kill().unwrap_or_else(|e| panic!("{e}"));
    let _ = d.child.wait();
    assert!(marker.exists(), "a killed run leaves its marker");
    // The next start (the service manager's restart, with balance_on_start = true) does not
    // balance: on its legs, waiting for an operator, it says why; a stop with the legs down
    // then clears the marker.
    let mut d = spawn(&cfg, &["--state-dir", state_arg, "--duration", "2"], &[]);
    d.wait_for("the last run did not stop with its legs down (pid", Duration::from_secs(20));
    let stopped = d.wait_for("ballbotd: stopped in", Duration::from_secs(20));
    assert!(d.wait_exit(Duration::from_secs(20)).success());
    assert!(stopped.contains("stopped in on-legs") && stopped.contains("legs down: true"), "{stopped}");
    assert!(!d.seen.iter().any(|l| l.contains("mode=transition") || l.contains("mode=balancing")), "{:?}", d.seen);
    assert!(!marker.exists(), "a stop with the legs down clears the marker");
    // And with no marker left, the start balances as configured.
    let mut d = spawn(&cfg, &["--state-dir", state_arg, "--duration", "3"], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    assert!(d.wait_exit(Duration::from_secs(20)).success());
    assert!(!marker.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

fn one_driver_pair_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static PAIR: std::sync::Mutex<()> = std::sync::Mutex::new(());
    PAIR.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The fake driver serving every board of `cfg`.
fn fakedriver(cfg: &Path, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_ballbot-fakedriver"))
        .arg("--config")
        .arg(cfg)
        .args(args)
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Stop the fake driver (SIGTERM) and take its summary.
fn driver_output(child: Child) -> String {
    // SAFETY: our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let out = child.wait_with_output().unwrap_or_else(|e| panic!("{e}"));
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A count in `text` after `label ` (e.g. "lost frames 12").
fn count(text: &str, label: &str) -> u64 {
    text.split(label)
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).find(|x| !x.is_empty()))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no `{label}` in {text}"))
}

/// Mode-change causes with their tick, the max tilt (deg), and per tick (tick, received, wall ns).
type Story = (Vec<(u64, String)>, f64, Vec<(u64, bool, u64)>);

/// The /events, /sensors and /timing of a log.
fn log_story(path: &Path) -> Story {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    let mut causes = Vec::new();
    let mut tilt = 0.0f64;
    let mut wall = std::collections::HashMap::new();
    let mut received = Vec::new();
    let json = mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .filter(|m| m.channel.message_encoding == "json");
    for m in json {
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
        let tick = v["tick"].as_u64().unwrap_or(0);
        match m.channel.topic.as_str() {
            "/events" => {
                for e in v["events"].as_array().into_iter().flatten() {
                    if let Some(c) = e["cause"].as_str() {
                        causes.push((tick, c.to_owned()));
                    }
                }
            }
            "/sensors" => {
                let (a, b) = (v["lean"][0].as_f64().unwrap_or(0.0), v["lean"][1].as_f64().unwrap_or(0.0));
                tilt = tilt.max((a.cos() * b.cos()).acos().to_degrees());
                received.push((tick, v["received"].as_bool().unwrap_or(false), 0));
            }
            "/timing" => {
                wall.insert(tick, v["wall_ns"].as_u64().unwrap_or(0));
            }
            _ => {}
        }
    }
    for r in &mut received {
        r.2 = wall.get(&r.0).copied().unwrap_or(0);
    }
    (causes, tilt, received)
}

/// The per-board counters of the last `/supervisor` message: name -> (lost, corrupt, replayed, foreign).
fn board_counts(path: &Path) -> Vec<(String, [u64; 4])> {
    let v = last_supervisor(path);
    let c = |d: &serde_json::Value, k: &str| d[k].as_u64().unwrap_or_else(|| panic!("no {k} in {d}"));
    v["drivers"]
        .as_array()
        .unwrap_or_else(|| panic!("no drivers in {v}"))
        .iter()
        .map(|d| {
            (
                d["name"].as_str().unwrap_or_default().to_owned(),
                [c(d, "lost"), c(d, "corrupt"), c(d, "replayed"), c(d, "foreign")],
            )
        })
        .collect()
}

/// The ticks at which board `name` lost a frame (its lost counter rose).
fn board_lost_ticks(path: &Path, name: &str) -> Vec<u64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    let mut last = 0;
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/supervisor")
    {
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
        let lost = v["drivers"]
            .as_array()
            .into_iter()
            .flatten()
            .find(|d| d["name"] == name)
            .and_then(|d| d["lost"].as_u64())
            .unwrap_or(0);
        if lost > last {
            out.push(v["tick"].as_u64().unwrap_or(0));
        }
        last = lost;
    }
    out
}

/// The sample time of each tick's sensor frame (the base board's clock).
fn frame_times(path: &Path) -> std::collections::HashMap<u64, f64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/sensors")
        .map(|m| {
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
            (v["tick"].as_u64().unwrap_or(0), v["t"].as_f64().unwrap_or(f64::NAN))
        })
        .collect()
}

/// The ticks of the `/events` entries of fault `name`.
fn fault_events(path: &Path, name: &str) -> Vec<u64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/events")
    {
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
        let tick = v["tick"].as_u64().unwrap_or(0);
        out.extend(v["events"].as_array().into_iter().flatten().filter(|e| e["fault"] == name).map(|_| tick));
    }
    out
}

/// The `/events` entries naming a driver board: (tick, fault, board).
fn board_events(path: &Path) -> Vec<(u64, String, String)> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/events")
    {
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_else(|e| panic!("{e}"));
        for e in v["events"].as_array().into_iter().flatten() {
            if let (Some(f), Some(d)) = (e["fault"].as_str(), e["driver"].as_str()) {
                out.push((v["tick"].as_u64().unwrap_or(0), f.to_owned(), d.to_owned()));
            }
        }
    }
    out
}

#[test]
fn over_udp_with_five_percent_frame_loss_on_every_board_the_robot_keeps_its_balance_for_ten_seconds() {
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-loss");
    let cfg = udp_config(&dir);
    let log = dir.join("run.mcap");
    let driver = fakedriver(&cfg, &["--loss", "0.05", "--seed", "3", "--duration", "60"]);
    let mut d = spawn(&cfg, &["--duration", "10", "--log", log.to_str().unwrap_or_default()], &[]);
    let status = d.wait_exit(Duration::from_secs(40));
    assert!(status.success(), "{}", d.seen.join("\n"));
    let last = d.seen.iter().find(|l| l.contains("stopped in")).cloned().unwrap_or_default();
    assert!(last.contains("stopped in safe-stop") && last.contains("legs down: true"), "{last}");
    let ticks = ticks_run(&last);
    let lost = count(&last, "lost frames ");
    assert!(ticks >= 5500, "{last}");
    // Every board loses about 5% of its frames on its own (the loopback adds late ones).
    let boards = board_counts(&log);
    assert_eq!(boards.len(), usize::from(BOARDS));
    for (name, [l, ..]) in &boards {
        let share = *l as f64 / ticks as f64;
        assert!((0.02..0.12).contains(&share), "{name}: {l} lost of {ticks}");
    }
    assert_eq!(boards.iter().map(|b| b.1[0]).sum::<u64>(), lost, "the total is the boards' sum");
    let (causes, tilt, _) = log_story(&log);
    let names: Vec<&str> = causes.iter().map(|c| c.1.as_str()).collect();
    assert_eq!(names, ["request:balance", "transition-done", "request:stop", "hold-done"], "no fault stopped it");
    assert!(tilt < 3.0, "max tilt {tilt} deg");
    // Replayed through the controllers, the UDP run is bit-identical too.
    let r = ballbot::daemon::replay::replay(&log, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((r.ticks, r.differing, r.mode_differences), (ticks, 0, 0));
    let share = lost as f64 / (ticks * u64::from(BOARDS)) as f64;
    println!("UDP 5% loss on each of {BOARDS} boards: {ticks} ticks, {lost} board frames lost ({:.1}%), max tilt {tilt:.2} deg", share * 100.0);
    let _ = driver_output(driver);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_200_ms_blackout_of_every_board_ends_in_a_safe_stop_with_the_legs_down_at_once() {
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-blackout");
    let cfg = udp_config(&dir);
    let log = dir.join("run.mcap");
    let driver = fakedriver(&cfg, &["--blackout-at", "3.5", "--blackout-ms", "200", "--duration", "60"]);
    let mut d = spawn(&cfg, &["--duration", "6", "--log", log.to_str().unwrap_or_default()], &[]);
    assert!(d.wait_exit(Duration::from_secs(40)).success(), "{}", d.seen.join("\n"));
    let last = d.seen.iter().find(|l| l.contains("stopped in")).cloned().unwrap_or_default();
    assert!(last.contains("legs down: true"), "{last}");
    let (causes, _, received) = log_story(&log);
    let stop = causes
        .iter()
        .find(|c| c.1 == "fault:driver-silence")
        .unwrap_or_else(|| panic!("no driver-silence stop: {causes:?}"));
    assert!(causes.iter().any(|c| c.1 == "transition-done" && c.0 < stop.0));
    assert!(
        !causes.iter().any(|c| c.1 == "hold-done" && c.0 > stop.0 && c.0 < stop.0 + 400),
        "no station hold without the base's sensors"
    );
    // The run of lost ticks that ended in the stop: exactly max_lost_frames long.
    let run: Vec<_> = received.iter().filter(|r| r.0 <= stop.0).rev().take_while(|r| !r.1).collect();
    assert_eq!(run.len(), 20, "lost run before the stop");
    // The base board's silence is named, at the stop.
    let named = board_events(&log);
    assert!(named.iter().any(|e| e.0 == stop.0 && e.1 == "driver-silence" && e.2 == "base"), "{named:?}");
    let first_lost = run.last().map(|r| r.2).unwrap_or(0);
    let stop_wall = received.iter().find(|r| r.0 == stop.0).map(|r| r.2).unwrap_or(0);
    let last_frame_wall = received.iter().filter(|r| r.0 < stop.0 && r.1).map(|r| r.2).max().unwrap_or(0);
    let react_ms = (stop_wall - last_frame_wall) as f64 * 1e-6;
    assert!(react_ms < 200.0, "reacted {react_ms} ms after the last frame, within the blackout");
    println!("FAULT | blackout of all boards 200 ms over UDP | safe stop, legs down | {react_ms:.1} ms after the last frame ({} lost ticks from {:.1} ms)", run.len(), (stop_wall - first_lost) as f64 * 1e-6);
    let out = driver_output(driver);
    assert!(count(&out, "watchdog ") > 0, "the boards' own watchdogs held the legs during the blackout: {out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_300_ms_stall_of_the_daemon_on_udp_is_seen_and_stops_it_safely() {
    // Observation 3 of issue 16: the daemon stopped for 300 ms (SIGSTOP) on UDP went on
    // balancing with no fault while the boards' own watchdogs put the legs down.
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-stall");
    let cfg = udp_config(&dir);
    let text = std::fs::read_to_string(&cfg).unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(&cfg, text.replace("stall_ms = 1000.0", "stall_ms = 50.0")).unwrap_or_else(|e| panic!("{e}"));
    let log = dir.join("run.mcap");
    let driver = fakedriver(&cfg, &["--duration", "60"]);
    let mut d = spawn(&cfg, &["--duration", "6", "--log", log.to_str().unwrap_or_default()], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(500));
    let pid = d.child.id() as libc::pid_t;
    // SAFETY: our own child's pid.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let status = d.wait_exit(Duration::from_secs(40));
    let (causes, _, _) = log_story(&log);
    // The tick the stop interrupted reads the newest queued frames, in which the base board
    // says it has applied no command for the whole stall (protocol v3): that stops the robot
    // with the legs down, and the next tick's start sees the stall itself.
    let stop = causes.iter().find(|c| c.1.starts_with("fault:")).unwrap_or_else(|| panic!("no fault stop: {causes:?}"));
    assert!(["fault:stall", "fault:commands-unapplied"].contains(&stop.1.as_str()), "{causes:?}");
    assert!(causes.iter().any(|c| c.1 == "transition-done" && c.0 < stop.0), "{causes:?}");
    let stalls = fault_events(&log, "stall");
    assert!(stalls.len() == 1 && stalls[0] <= stop.0 + 1, "the stall is seen by the next tick: {stalls:?} {causes:?}");
    let last = d.seen.iter().find(|l| l.contains("stopped in")).cloned().unwrap_or_default();
    assert!(last.contains("stopped in safe-stop") && last.contains("legs down: true"), "{last}");
    assert!(status.success(), "{status:?}\n{}", d.seen.join("\n"));
    let out = driver_output(driver);
    assert!(count(&out, "watchdog ") > 0, "the boards' own watchdogs acted during the stall: {out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_200_ms_blackout_of_the_right_elbow_board_alone_holds_station_then_lowers_the_legs() {
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-board-blackout");
    let cfg = udp_config(&dir);
    let log = dir.join("run.mcap");
    let driver = fakedriver(
        &cfg,
        &["--blackout-at", "3.5", "--blackout-ms", "200", "--blackout-boards", "right_j4", "--duration", "60"],
    );
    let mut d = spawn(&cfg, &["--duration", "6", "--log", log.to_str().unwrap_or_default()], &[]);
    assert!(d.wait_exit(Duration::from_secs(40)).success(), "{}", d.seen.join("\n"));
    let last = d.seen.iter().find(|l| l.contains("stopped in")).cloned().unwrap_or_default();
    assert!(last.contains("stopped in safe-stop") && last.contains("legs down: true"), "{last}");
    let (causes, _, received) = log_story(&log);
    let stop = causes.iter().find(|c| c.1.starts_with("fault:")).unwrap_or_else(|| panic!("no fault stop: {causes:?}"));
    assert_eq!(stop.1, "fault:joint-driver-silence", "{causes:?}");
    // Only that board went silent: the frames kept coming, the stop holds station for hold_s.
    let named = board_events(&log);
    assert_eq!(
        named.iter().filter(|e| e.1.ends_with("silence")).map(|e| (e.0, e.2.as_str())).collect::<Vec<_>>(),
        [(stop.0, "right_j4")],
        "{named:?}"
    );
    assert!(
        received.iter().filter(|r| r.0 > stop.0.saturating_sub(100) && r.0 <= stop.0).filter(|r| !r.1).count() < 10,
        "the base kept reporting"
    );
    let hold =
        causes.iter().find(|c| c.1 == "hold-done" && c.0 > stop.0).unwrap_or_else(|| panic!("no hold: {causes:?}"));
    // hold_s = 1 s: the legs go down on the first tick with the base's frame from 500 ticks on
    // (the supervisor decides nothing on a tick without one).
    let due = received.iter().find(|r| r.0 >= stop.0 + 500 && r.1).map(|r| r.0);
    assert_eq!(Some(hold.0), due, "hold_s = 1 s from tick {}", stop.0);
    let boards = board_counts(&log);
    let lost = |n: &str| boards.iter().find(|b| b.0 == n).map_or(0, |b| b.1[0]);
    // The blackout's ~100 periods are right_j4's alone, beyond what every board loses where a
    // loaded machine preempts the fake driver (a whole period, or between its 15 sends so that
    // a board's frame misses the 0.5 ms assembly window).
    let most_other = boards.iter().filter(|b| b.0 != "right_j4").map(|b| b.1[0]).max().unwrap_or(0);
    assert!((80..=200).contains(&lost("right_j4").saturating_sub(most_other)), "{boards:?}");
    // The board's own run of lost frames, tick by tick: exactly max_lost_frames at the stop.
    let runs = board_lost_ticks(&log, "right_j4");
    let run: Vec<u64> = runs
        .iter()
        .copied()
        .filter(|&k| k <= stop.0)
        .rev()
        .enumerate()
        .take_while(|(i, k)| *k == stop.0 - *i as u64)
        .map(|(_, k)| k)
        .collect();
    assert_eq!(run.len(), 20, "right_j4's lost run before the stop");
    let wall = |k: u64| received.iter().find(|r| r.0 == k).map_or(0, |r| r.2);
    let react_ms = (wall(stop.0) - wall(run.last().copied().unwrap_or(stop.0))) as f64 * 1e-6 + 2.0;
    println!("FAULT | one joint board (right_j4) blacked out 200 ms over UDP | safe stop: hold station 1 s, then legs | {react_ms:.1} ms from its first lost frame (20 lost in a row)");
    let _ = driver_output(driver);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_daemon_does_not_start_without_every_board_and_names_the_silent_one() {
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-missing-board");
    let cfg = udp_config(&dir);
    let served = [
        "base", "left_j1", "left_j2", "left_j3", "left_j4", "left_j5", "left_j6", "left_j7", "right_j1", "right_j2",
        "right_j3", "right_j4", "right_j5", "right_j6",
    ]
    .join(",");
    let driver = fakedriver(&cfg, &["--boards", &served, "--duration", "60"]);
    let mut d = spawn(&cfg, &["--duration", "2"], &[]);
    let status = d.wait_exit(Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "{}", d.seen.join("\n"));
    let err = d
        .seen
        .iter()
        .find(|l| l.contains("no sensor frame"))
        .cloned()
        .unwrap_or_else(|| panic!("{}", d.seen.join("\n")));
    assert!(err.ends_with("from the driver boards right_j7"), "{err}");
    let _ = driver_output(driver);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn forged_replayed_corrupt_and_misaddressed_frames_are_counted_and_ignored() {
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-forged");
    let cfg = udp_config(&dir);
    let log = dir.join("run.mcap");
    let driver = fakedriver(
        &cfg,
        &[
            "--forge-from",
            "2.0",
            "--forge-until",
            "3.0",
            "--forge-every",
            "10",
            "--impostor",
            "left_j3",
            "--duration",
            "60",
        ],
    );
    let mut d = spawn(&cfg, &["--duration", "4", "--log", log.to_str().unwrap_or_default()], &[]);
    assert!(d.wait_exit(Duration::from_secs(40)).success(), "{}", d.seen.join("\n"));
    let last = d.seen.iter().find(|l| l.contains("stopped in")).cloned().unwrap_or_default();
    let out = driver_output(driver);
    let injected = |label: &str| count(out.split("injected").nth(1).unwrap_or_default(), label);
    let rejected = |label: &str| count(last.split("rejected").nth(1).unwrap_or_default(), label);
    for label in ["forged ", "replayed ", "corrupt ", "impostor "] {
        assert_eq!(injected(label), 50, "{out}");
    }
    assert!(
        d.seen.iter().any(|l| l.contains("receive buffer")),
        "the granted receive buffer is reported: {}",
        d.seen.join("\n")
    );
    // A datagram the kernel dropped unread (the daemon held off the CPU longer than its receive
    // buffer holds) is never judged: each kind may then be short, by the overflow at most in all.
    let overflow = count(&last, "receive-buffer overflow ");
    let judged = |rejected: u64, injected: u64| rejected <= injected && rejected + overflow >= injected;
    // Foreign: the other port's frames (on no board) and left_j3's frames claiming the base's id.
    let kinds = [
        ("foreign ", injected("forged ") + injected("impostor ")),
        ("replayed ", injected("replayed ")),
        ("corrupt ", injected("corrupt ")),
    ];
    for (label, sent) in kinds {
        assert!(
            judged(rejected(label), sent),
            "{label}: {} of {sent}, overflow {overflow}\n{last}\n{out}",
            rejected(label)
        );
    }
    let unjudged: u64 = kinds.iter().map(|(label, sent)| sent - rejected(label)).sum();
    assert!(unjudged <= overflow, "{unjudged} injected frames neither rejected nor dropped unread\n{last}");
    let boards = board_counts(&log);
    let of = |n: &str| boards.iter().find(|b| b.0 == n).map(|b| b.1).unwrap_or_else(|| panic!("{n}"));
    assert!(
        judged(of("left_j3")[3], 50),
        "the misaddressed frames are counted on the board they came from: {boards:?}"
    );
    assert!(judged(of("base")[1], 50) && judged(of("base")[2], 50) && of("base")[3] == 0, "{boards:?}");
    let (causes, tilt, _) = log_story(&log);
    assert!(causes.iter().all(|c| !c.1.starts_with("fault:")), "{causes:?}");
    assert!(tilt < 3.0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The last `/supervisor` message of a log.
fn last_supervisor(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{e}"));
    let last = mcap::MessageStream::new(&bytes)
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/supervisor")
        .last()
        .unwrap_or_else(|| panic!("no /supervisor"));
    serde_json::from_slice(&last.data).unwrap_or_else(|e| panic!("{e}"))
}

/// Board `name`'s entry of the last `/supervisor` message.
fn last_board(path: &Path, name: &str) -> serde_json::Value {
    let v = last_supervisor(path);
    v["drivers"]
        .as_array()
        .into_iter()
        .flatten()
        .find(|d| d["name"] == name)
        .cloned()
        .unwrap_or_else(|| panic!("no {name} in {v}"))
}

#[test]
fn rebooted_boards_open_a_new_session_on_their_fifth_frame_and_the_robot_keeps_its_balance() {
    // Protocol v3: a board that restarts draws a new session epoch and numbers its frames from
    // 1; the daemon opens the new session on its fifth consecutive frame, and the board's new
    // window takes the daemon's next command.
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-reboot");
    let cfg = udp_config(&dir);
    let log = dir.join("run.mcap");
    let driver = fakedriver(&cfg, &["--reboot-at", "3.0", "--reboot-boards", "base,right_j4", "--duration", "60"]);
    let mut d = spawn(&cfg, &["--duration", "5", "--log", log.to_str().unwrap_or_default()], &[]);
    assert!(d.wait_exit(Duration::from_secs(40)).success(), "{}", d.seen.join("\n"));
    assert!(d.seen.iter().any(|l| l.contains("link authenticated")), "{}", d.seen.join("\n"));
    let (causes, tilt, _) = log_story(&log);
    let names: Vec<&str> = causes.iter().map(|c| c.1.as_str()).collect();
    assert_eq!(names, ["request:balance", "transition-done", "request:stop", "hold-done"], "no fault stopped it");
    assert!(tilt < 3.0, "max tilt {tilt} deg");
    for board in ["base", "right_j4"] {
        let b = last_board(&log, board);
        assert_eq!((b["resynchronised"].as_u64(), b["out_of_window"].as_u64()), (Some(1), Some(4)), "{board}: {b}");
    }
    assert_eq!(last_board(&log, "left_j1")["resynchronised"].as_u64(), Some(0));
    let restarts: Vec<String> =
        board_events(&log).into_iter().filter(|e| e.1 == "board-restarted").map(|e| e.2).collect();
    assert_eq!(restarts.len(), 2, "{restarts:?}");
    assert!(restarts.contains(&"base".to_owned()) && restarts.contains(&"right_j4".to_owned()), "{restarts:?}");
    let out = driver_output(driver);
    assert_eq!(count(&out, "reboots "), 2, "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_base_board_that_refuses_the_daemons_commands_is_seen_and_the_legs_go_down_at_once() {
    // Issue 16, observation 4: the base board refused 5954 of the daemon's commands while the
    // daemon reported balancing. In v3 the board says so in every frame.
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-refuse");
    let cfg = udp_config(&dir);
    let log = dir.join("run.mcap");
    let driver = fakedriver(&cfg, &["--refuse-from", "3.0", "--duration", "60"]);
    let mut d = spawn(&cfg, &["--duration", "5", "--log", log.to_str().unwrap_or_default()], &[]);
    assert!(d.wait_exit(Duration::from_secs(40)).success(), "{}", d.seen.join("\n"));
    let last = d.seen.iter().find(|l| l.contains("stopped in")).cloned().unwrap_or_default();
    assert!(last.contains("stopped in safe-stop") && last.contains("legs down: true"), "{last}");
    assert!(count(&last, "commands refused by the boards ") > 0, "{last}");
    let (causes, _, received) = log_story(&log);
    let stop = causes.iter().find(|c| c.1.starts_with("fault:")).unwrap_or_else(|| panic!("no fault stop: {causes:?}"));
    assert_eq!(stop.1, "fault:commands-unapplied", "{causes:?}");
    assert!(
        !causes.iter().any(|c| c.1 == "hold-done" && c.0 > stop.0 && c.0 < stop.0 + 400),
        "the base board's watchdog is lowering the legs: no station hold"
    );
    let named = board_events(&log);
    let first_refusal = named
        .iter()
        .find(|e| e.1 == "commands-refused" && e.2 == "base")
        .map(|e| e.0)
        .unwrap_or_else(|| panic!("no commands-refused event: {named:?}"));
    assert!(named.iter().any(|e| e.0 == stop.0 && e.1 == "commands-unapplied" && e.2 == "base"), "{named:?}");
    assert!(named.iter().all(|e| e.2 == "base"), "no other board refused: {named:?}");
    // The frame that reports the first refusal says age 1, the one that stops the robot age 20
    // (max_lost_frames): 19 of the board's periods apart, 18 to 20 as the daemon read them (a
    // loaded machine's tick takes the newest of two queued frames), however many ticks ran.
    let ticks = stop.0 - first_refusal;
    let board_t = frame_times(&log);
    let periods = (board_t[&stop.0] - board_t[&first_refusal]) / 0.002;
    assert!(
        (17.5..=20.5).contains(&periods),
        "stopped {periods:.1} board periods after the first refusal was reported"
    );
    let wall = |k: u64| received.iter().find(|r| r.0 == k).map_or(0, |r| r.2);
    let react_ms = (wall(stop.0) - wall(first_refusal)) as f64 * 1e-6;
    println!("FAULT | the base board refuses every command over UDP | safe stop, legs at once | {react_ms:.1} ms ({ticks} ticks) after its first reported refusal");
    let out = driver_output(driver);
    assert!(count(&out, "refused ") > 0, "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn boards_of_another_key_are_refused_and_the_daemon_does_not_start_and_says_why() {
    let _pair = one_driver_pair_at_a_time();
    let dir = scratch("udp-wrong-key");
    let cfg = udp_config(&dir);
    let other = dir.join("other.key");
    ballbot_io::auth::LinkKey::generate(&other).unwrap_or_else(|e| panic!("{e}"));
    let driver = fakedriver(&cfg, &["--key-file", other.to_str().unwrap_or_default(), "--duration", "60"]);
    let mut d = spawn(&cfg, &["--duration", "2"], &[]);
    let status = d.wait_exit(Duration::from_secs(30));
    assert_eq!(status.code(), Some(1), "{}", d.seen.join("\n"));
    let err = d
        .seen
        .iter()
        .find(|l| l.contains("no sensor frame"))
        .cloned()
        .unwrap_or_else(|| panic!("{}", d.seen.join("\n")));
    assert!(count(&err, "(") > 0 && err.contains("frames refused unauthenticated"), "{err}");
    let _ = driver_output(driver);
    // A key file others may read is refused before anything starts, naming it.
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(dir.join("link.key"), std::fs::Permissions::from_mode(0o644))
        .unwrap_or_else(|e| panic!("{e}"));
    let mut d = spawn(&cfg, &["--duration", "2"], &[]);
    assert_eq!(d.wait_exit(Duration::from_secs(30)).code(), Some(1));
    assert!(
        d.seen.iter().any(|l| l.contains("transport.udp.key_file") && l.contains("mode 0644")),
        "{}",
        d.seen.join("\n")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A command client of its own (its own iceoryx2 node and client port), named `name`.
struct Operator {
    _node: iceoryx2::node::Node<iceoryx2::prelude::ipc::Service>,
    client: iceoryx2::port::client::Client<
        iceoryx2::prelude::ipc::Service,
        ballbot_io::services::CommandRequest,
        (),
        ballbot_io::services::CommandReply,
        (),
    >,
    name: [u8; ballbot_io::services::CLIENT_NAME_LEN],
    next_id: u64,
}

impl Operator {
    fn new(prefix: &str, name: &str) -> Operator {
        use iceoryx2::prelude::*;
        set_log_level(LogLevel::Error);
        let node = NodeBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .unwrap_or_else(|e| panic!("{e:?}"));
        let client = ballbot_io::services::command_service(&node, prefix)
            .unwrap_or_else(|e| panic!("{e}"))
            .client_builder()
            .create()
            .unwrap_or_else(|e| panic!("{e:?}"));
        let name = ballbot_io::services::ClientName::new(name).unwrap_or_else(|e| panic!("{e}")).bytes();
        Operator { _node: node, client, name, next_id: 0 }
    }

    /// Send `req` numbered, with the name it carries, and wait for the answer.
    fn send(&mut self, mut req: ballbot_io::services::CommandRequest) -> (bool, String) {
        self.next_id += 1;
        req.id = self.next_id;
        let pending = self.client.send_copy(req).unwrap_or_else(|e| panic!("{e:?}"));
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            if let Some(r) = pending.receive().unwrap_or_else(|e| panic!("{e:?}")) {
                assert_eq!(r.id, req.id);
                return (r.accepted == 1, r.reason().to_owned());
            }
            assert!(Instant::now() < end, "no reply");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn ask(&mut self, kind: u32, ball: [f64; 2]) -> (bool, String) {
        self.send(ballbot_io::services::CommandRequest { kind, ball, client: self.name, ..Default::default() })
    }
}

fn ok() -> (bool, String) {
    (true, String::new())
}

fn no(reason: &str) -> (bool, String) {
    (false, reason.to_owned())
}

fn services_prefix(dir: &Path) -> String {
    format!("ballbot-test/{}", dir.file_name().and_then(|n| n.to_str()).unwrap_or("x"))
}

#[test]
fn commands_over_iceoryx2_are_answered_with_accepted_or_a_reason() {
    let _turn = one_driver_pair_at_a_time();
    use ballbot_io::services::{command_kind, state_service};
    use iceoryx2::prelude::*;
    let dir = scratch("services");
    let cfg = config(&dir, &[]);
    let prefix = services_prefix(&dir);
    let mut d = spawn(&cfg, &["--duration", "5"], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let state = state_service(&node, &prefix)
        .unwrap_or_else(|e| panic!("{e}"))
        .subscriber_builder()
        .create()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let mut op = Operator::new(&prefix, "test-operator");
    // Motion needs the operator lock: nobody holds it yet.
    let not_locked = "refused: motion commands need the operator lock and nobody holds it (send lock first)";
    assert_eq!(op.ask(command_kind::TARGET, [0.1, 0.0]), no(not_locked));
    assert_eq!(op.ask(command_kind::LOCK, [0.0; 2]), ok());
    assert_eq!(op.ask(command_kind::TARGET, [0.1, 0.0]), ok());
    assert_eq!(op.ask(command_kind::TARGET, [f64::NAN, 0.0]), no("target.ball is not finite"));
    assert_eq!(op.ask(command_kind::RESET, [0.0; 2]), no("reset refused: nothing is latched"));
    assert_eq!(op.ask(99, [0.0; 2]), no("unknown command kind"));
    let end = Instant::now() + Duration::from_secs(5);
    let s = loop {
        if let Some(s) = state.receive().unwrap_or_else(|e| panic!("{e:?}")) {
            if s.ball_ref[0] == 0.1 {
                break *s;
            }
        }
        assert!(Instant::now() < end, "the target never reached the state");
        std::thread::sleep(Duration::from_millis(1));
    };
    assert_eq!(s.mode, 2);
    // A run that ends in e-stop says so in its exit code.
    assert_eq!(op.ask(command_kind::ESTOP, [0.0; 2]), ok());
    let status = d.wait_exit(Duration::from_secs(20));
    assert_eq!(status.code(), Some(i32::from(ballbot::daemon::run::exit_code::ESTOP)), "{}", d.seen.join("\n"));
    assert!(d.seen.iter().any(|l| l.contains("the run ended in e-stop")), "{}", d.seen.join("\n"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Run by `the_operator_lock_...` as a child process: take the lock and hold it until killed.
#[test]
#[ignore = "a child process of the_operator_lock_admits_only_its_holder_and_any_client_e_stops"]
fn lock_holder_child() {
    let prefix = std::env::var("BALLBOT_TEST_LOCK_PREFIX").unwrap_or_else(|e| panic!("{e}"));
    let mut op = Operator::new(&prefix, "doomed-holder");
    assert_eq!(op.ask(ballbot_io::services::command_kind::LOCK, [0.0; 2]), ok());
    println!("locked");
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

#[test]
fn the_operator_lock_admits_only_its_holder_and_any_client_e_stops() {
    let _turn = one_driver_pair_at_a_time();
    use ballbot_io::services::{command_kind, event_kind, events_service, hand, state_service, CommandRequest};
    use iceoryx2::prelude::*;
    let dir = scratch("authority");
    let cfg = config(&dir, &[]);
    let prefix = services_prefix(&dir);
    let mut d = spawn(&cfg, &["--duration", "10"], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    let (mut a, mut b) = (Operator::new(&prefix, "operator-a"), Operator::new(&prefix, "operator-b"));
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let state = state_service(&node, &prefix)
        .unwrap_or_else(|e| panic!("{e}"))
        .subscriber_builder()
        .create()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let events = events_service(&node, &prefix)
        .unwrap_or_else(|e| panic!("{e}"))
        .subscriber_builder()
        .create()
        .unwrap_or_else(|e| panic!("{e:?}"));
    let mut said = Vec::new();
    let drain = |said: &mut Vec<String>| {
        while let Some(e) = events.receive().unwrap_or_else(|e| panic!("{e:?}")) {
            if e.kind == event_kind::AUTHORITY {
                said.push(e.text().to_owned());
            }
        }
    };
    let newest = || {
        let mut last = None;
        let end = Instant::now() + Duration::from_secs(2);
        while last.is_none() && Instant::now() < end {
            while let Some(s) = state.receive().unwrap_or_else(|e| panic!("{e:?}")) {
                last = Some(*s);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        last.unwrap_or_else(|| panic!("no state"))
    };

    // A takes the lock; every motion command of B is refused naming A and never reaches the loop.
    let station = newest().ball_ref;
    assert_eq!(a.ask(command_kind::LOCK, [0.0; 2]), ok());
    let held = no("refused: the operator lock is held by operator-a");
    assert_eq!(b.ask(command_kind::LOCK, [0.0; 2]), held);
    for kind in [command_kind::TARGET, command_kind::BALANCE, command_kind::STOP, command_kind::RESET] {
        assert_eq!(b.ask(kind, [0.2, 0.0]), held, "kind {kind}");
    }
    assert_eq!(b.ask(command_kind::RESET, [0.0; 2]), held, "a repeat, refused again");
    let ee = CommandRequest {
        kind: command_kind::EE_TARGET,
        hand: hand::RIGHT,
        duration: 2.0,
        client: b.name,
        ..Default::default()
    };
    assert_eq!(b.send(ee), held);
    assert_eq!(b.ask(command_kind::UNLOCK, [0.0; 2]), no("unlock refused: the operator lock is held by operator-a"));
    // A request without a valid name is refused at the edge.
    let unnamed = CommandRequest { kind: command_kind::LOCK, ..Default::default() };
    assert_eq!(b.send(unnamed), no("refused: client name is empty"));
    let mut bad = [0u8; 32];
    bad[..3].copy_from_slice(&[0x6f, 0xff, 0x6b]);
    assert_eq!(
        b.send(CommandRequest { kind: command_kind::LOCK, client: bad, ..Default::default() }),
        no("refused: client name is not UTF-8")
    );
    drain(&mut said);
    // B's refused commands moved nothing; the holder's target is followed.
    std::thread::sleep(Duration::from_millis(100));
    let s = newest();
    assert_eq!((s.ball_ref, s.mode), (station, 2));
    assert_eq!(a.ask(command_kind::TARGET, [0.1, 0.0]), ok());
    let end = Instant::now() + Duration::from_secs(5);
    while newest().ball_ref[0] != 0.1 {
        assert!(Instant::now() < end, "the holder's target never reached the state");
    }
    assert_eq!(a.ask(command_kind::UNLOCK, [0.0; 2]), ok());
    assert_eq!(a.ask(command_kind::UNLOCK, [0.0; 2]), no("unlock refused: nobody holds the operator lock"));
    drain(&mut said);

    // A holder that dies (SIGKILL) gives the lock up once the daemon has cleaned up its node.
    let mut child = Command::new(std::env::current_exe().unwrap_or_else(|e| panic!("{e}")))
        .args(["--exact", "lock_holder_child", "--ignored", "--nocapture", "--test-threads", "1"])
        .env("BALLBOT_TEST_LOCK_PREFIX", &prefix)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("{e}"));
    let mut out = BufReader::new(child.stdout.take().unwrap_or_else(|| panic!("no stdout")));
    let mut line = String::new();
    while !line.contains("locked") {
        line.clear();
        assert!(out.read_line(&mut line).unwrap_or_else(|e| panic!("{e}")) > 0, "the holder child ended");
    }
    assert_eq!(b.ask(command_kind::LOCK, [0.0; 2]), no("refused: the operator lock is held by doomed-holder"));
    child.kill().unwrap_or_else(|e| panic!("{e}"));
    let _ = child.wait();
    let killed = Instant::now();
    while b.ask(command_kind::LOCK, [0.0; 2]) != ok() {
        assert!(killed.elapsed() < Duration::from_secs(5), "the dead holder's lock was never released");
        std::thread::sleep(Duration::from_millis(50));
    }

    // B holds it now: A is refused naming B, and A's e-stop, from a client without the lock, stops the robot.
    assert_eq!(a.ask(command_kind::TARGET, [0.0, 0.0]), no("refused: the operator lock is held by operator-b"));
    assert_eq!(a.ask(command_kind::ESTOP, [0.0; 2]), ok());
    let end = Instant::now() + Duration::from_secs(2);
    while newest().mode != 4 {
        assert!(Instant::now() < end, "the e-stop never reached the state");
    }
    drain(&mut said);
    for text in [
        "lock: taken by operator-a",
        "operator-b balance: refused: the operator lock is held by operator-a",
        "an unnamed client lock: refused: client name is empty",
        "lock: given back by operator-a",
        "lock: taken by doomed-holder",
        "lock: released, its holder doomed-holder is gone",
        "lock: taken by operator-b",
        "e-stop from operator-a",
    ] {
        assert!(said.iter().any(|s| s.starts_with(text)), "no event `{text}` in {said:#?}");
    }
    // A refusal repeated back to back is said once: a client looping on it floods no history.
    let repeats = said.iter().filter(|s| s.starts_with("operator-b reset: refused")).count();
    assert_eq!(repeats, 1, "{said:#?}");
    let status = d.wait_exit(Duration::from_secs(20));
    assert_eq!(status.code(), Some(i32::from(ballbot::daemon::run::exit_code::ESTOP)), "{}", d.seen.join("\n"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Permission bits of `path` beyond the owner's.
fn group_other_bits(path: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path)
        .map(|m| m.permissions().mode() & 0o077)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn dir_files(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir).map(|r| r.flatten().map(|e| e.path()).collect()).unwrap_or_default()
}

fn toml_value<'a>(text: &'a str, key: &str) -> &'a str {
    let line = text.lines().find(|l| l.starts_with(&format!("{key} = "))).unwrap_or_else(|| panic!("no {key}: {text}"));
    line.split(" = ").nth(1).unwrap_or_default().trim_matches('"')
}

#[test]
fn the_services_shared_memory_is_open_only_to_the_daemons_user() {
    let _turn = one_driver_pair_at_a_time();
    let dir = scratch("permissions");
    let cfg = config(&dir, &[]);
    let prefix = services_prefix(&dir);
    let mut d = spawn(&cfg, &["--duration", "3"], &[]);
    d.wait_for("mode=balancing", Duration::from_secs(20));
    // The services' static configs name them; their ids name the shared memory.
    let root = Path::new("/tmp/iceoryx2");
    let (mut checked, mut hashes, mut dynamic) = (Vec::new(), Vec::new(), Vec::new());
    for f in dir_files(&root.join("services")) {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        if text.contains(&format!("service_name = \"{prefix}/")) {
            hashes.push(toml_value(&text, "service_hash").to_owned());
            let id = |k: &str| toml_value(&text, k).parse::<u128>().unwrap_or_else(|e| panic!("{k}: {e}"));
            dynamic.push(format!("_{}.dynamic", (id("unique_value") << 64) | id("payload_value")));
            checked.push(f);
        }
    }
    assert_eq!(hashes.len(), 3, "state, command, events: {hashes:?}");
    // The daemon's node: the one node tagged with its services; its ports' data segments.
    let mut ports = Vec::new();
    for node in dir_files(&root.join("nodes")).into_iter().filter(|p| p.is_dir()) {
        let files = dir_files(&node);
        if hashes.iter().any(|h| files.iter().any(|f| f.ends_with(format!("iox2_{h}.service_tag")))) {
            for f in files {
                let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_owned();
                if let Some(port) = name.strip_prefix("iox2_").and_then(|n| n.strip_suffix(".port_tag")) {
                    ports.push(format!("_{port}.data"));
                }
                checked.push(f);
            }
            let id = node.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_owned();
            let monitor = dir_files(&root.join("nodes")).into_iter().filter(|f| {
                f.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with(&format!("iox2_{id}.")))
            });
            checked.extend(monitor);
            checked.push(node);
        }
    }
    assert_eq!(ports.len(), 3, "the state and events publishers and the command server: {ports:?}");
    let shm: Vec<PathBuf> = dir_files(Path::new("/dev/shm"))
        .into_iter()
        .filter(|f| {
            let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default();
            ports.iter().chain(&dynamic).any(|s| name.ends_with(s.as_str()))
        })
        .collect();
    assert_eq!(shm.len(), 6, "3 services' dynamic configs and 3 ports' data segments: {shm:?}");
    checked.extend(shm);
    // Directories (0750) may let the group list names; no file opens to anyone but the owner.
    let open: Vec<_> =
        checked.iter().filter(|f| group_other_bits(f) & if f.is_dir() { 0o027 } else { 0o077 } != 0).collect();
    assert!(open.is_empty(), "open beyond the daemon's user: {open:?}");
    assert!(d.wait_exit(Duration::from_secs(20)).success(), "{}", d.seen.join("\n"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn refused_real_time_setup_is_said_once_and_the_daemon_runs_on() {
    let _turn = one_driver_pair_at_a_time();
    let dir = scratch("rt-refused");
    let cfg = config(&dir, &[("priority = 0", "priority = 80"), ("lock_memory = false", "lock_memory = true")]);
    let daemon = env!("CARGO_BIN_EXE_ballbotd");
    let cfg_s = cfg.to_str().unwrap_or_default();
    // SAFETY: plain getter.
    let root = unsafe { libc::geteuid() } == 0;
    let args = ["--config", cfg_s, "--duration", "1"];
    let out = if root {
        // Root holds CAP_SYS_NICE and CAP_IPC_LOCK: drop them as systemd would without
        // AmbientCapabilities (RLIMIT_RTPRIO is 0 by default).
        match Command::new("setpriv")
            .args(["--inh-caps=-sys_nice,-ipc_lock", "--bounding-set=-sys_nice,-ipc_lock", daemon])
            .args(args)
            .output()
        {
            Ok(o) => o,
            Err(e) => {
                eprintln!("setpriv unavailable ({e}): refusal not tested as root");
                return;
            }
        }
    } else {
        Command::new(daemon).args(args).output().unwrap_or_else(|e| panic!("{e}"))
    };
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let fifo = err.lines().filter(|l| l.contains("SCHED_FIFO priority 80 refused")).count();
    assert_eq!(fifo, 1, "{err}");
    assert!(err.lines().filter(|l| l.contains("mlockall refused")).count() <= 1, "{err}");
    assert!(err.contains("stopped in safe-stop") && err.contains("legs down: true"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Scheduling policy and real-time priority of each thread of process `pid`, by name
/// (`/proc/PID/task/TID/stat`, fields 40 and 41).
fn thread_policies(pid: u32) -> Vec<(String, u32, u32)> {
    let mut out = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).into_iter().flatten().flatten() {
        let stat = std::fs::read_to_string(task.path().join("stat")).unwrap_or_default();
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
        let name = stat.get(open + 1..close).unwrap_or_default().to_owned();
        let fields: Vec<&str> = stat.get(close + 2..).unwrap_or_default().split_whitespace().collect();
        // After the name: field 3 is fields[0], so rt_priority (40) is [37], policy (41) [38].
        let (Some(prio), Some(policy)) =
            (fields.get(37).and_then(|f| f.parse().ok()), fields.get(38).and_then(|f| f.parse().ok()))
        else {
            continue;
        };
        out.push((name, policy, prio));
    }
    out
}

#[test]
fn only_the_control_thread_runs_at_the_real_time_priority() {
    let _turn = one_driver_pair_at_a_time();
    // SAFETY: plain getter.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: SCHED_FIFO would be refused; thread priorities not tested");
        return;
    }
    let dir = scratch("rt-threads");
    let cfg = config(&dir, &[("priority = 0", "priority = 80"), ("cpus = []", "cpus = [1]")]);
    let log = dir.join("run.mcap");
    let mut d = spawn(&cfg, &["--sim", "--duration", "3", "--log", log.to_str().unwrap_or_default()], &[]);
    d.wait_for("simulator at", Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(500));
    let threads = thread_policies(d.child.id());
    assert!(d.wait_exit(Duration::from_secs(30)).success(), "{}", d.seen.join("\n"));
    let find = |name: &str| threads.iter().find(|t| t.0 == name).map(|t| (t.1, t.2));
    const FIFO: u32 = 1;
    assert_eq!(find("ballbotd"), Some((FIFO, 80)), "the control thread: {threads:?}");
    assert_eq!(find("ballbotd-servic"), Some((FIFO, 79)), "the iceoryx2 services below it: {threads:?}");
    assert_eq!(find("ballbotd-log"), Some((0, 0)), "the log writer at normal scheduling: {threads:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
