//! `ballbotd` on UDP with `ballbot-fakedriver`'s 15 boards on loopback, balancing, under a
//! flood of 20 000 random and forged datagrams (issue 16, item 10), most of them sent from the
//! boards' own addresses (piped to the fake driver, which sends them from the board's socket):
//! random bytes, valid CRCs over garbage, bit-flipped frames, frames without the link's tag or
//! with another key's, authentic frames of sessions that are not the board's and numbered far
//! outside its window, commands, v2 frames, frames of the wrong length or channels, frames with
//! another board's id, and valid frames from an address that is no board's. Each one's fate is
//! known when it is made; the daemon must count every one exactly so, on the board it came
//! from, and never act on one: it balances through the flood, with no fault, to exit code 0.

use std::cell::Cell;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

use ballbot::config::{Config, DEFAULT_TOML};
use ballbot_io::auth::LinkKey;
use ballbot_io::udp::{encode_command, encode_sensors, ChannelSet, Header, MAX_DATAGRAM};
use ballbot_io::{ActuatorCommand, SensorFrame, MAX_ARM};
use ballbot_testkit::protocol::{authentic, intact, seal, u32_at};

/// The robot's link key of this test, written to the config's `link.key`.
const KEY: [u8; 16] = *b"flood test key!!";

/// Datagrams sent, and the pace: 8 every 2 ms period, 5 s in all.
const FORGED: usize = 20_000;
const PER_PERIOD: usize = 8;

fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
    r.unwrap_or_else(|e| panic!("{e}"))
}

/// The default config on UDP with the daemon and its 15 boards on free loopback ports; the
/// overrun and stall reactions relaxed as in tests/daemon.rs (a loaded 2-core machine's late
/// ticks are the machine's doing).
fn udp_config(dir: &Path) -> PathBuf {
    let sockets: Vec<UdpSocket> = (0..16).map(|_| ok(UdpSocket::bind("127.0.0.1:0"))).collect();
    let ports: Vec<u16> = sockets.iter().map(|s| ok(s.local_addr()).port()).collect();
    let prefix = format!("prefix = \"ballbot-test/{}\"", dir.file_name().and_then(|n| n.to_str()).unwrap_or("x"));
    let mut text = DEFAULT_TOML
        .replace("overrun_streak = 10", "overrun_streak = 500")
        .replace("stall_ms = 50.0", "stall_ms = 1000.0")
        .replace("period_s = 1.0", "period_s = 0.5")
        .replace("prefix = \"ballbot\"", &prefix)
        .replace("kind = \"sim\"", "kind = \"udp\"")
        .replace("bind = \"127.0.0.1:47000\"", &format!("bind = \"127.0.0.1:{}\"", ports[0]));
    for (i, port) in ports[1..].iter().enumerate() {
        let from = format!("address = \"127.0.0.1:{}\"", 47100 + i);
        assert!(text.contains(&from), "{from}");
        text = text.replace(&from, &format!("address = \"127.0.0.1:{port}\""));
    }
    let path = dir.join("ballbotd.toml");
    ok(std::fs::write(&path, text));
    let hex: String = KEY.iter().map(|b| format!("{b:02x}")).collect();
    let key = dir.join("link.key");
    ok(std::fs::write(&key, hex));
    use std::os::unix::fs::PermissionsExt;
    ok(std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)));
    path
}

/// A child whose stderr lines arrive on a channel.
fn spawn(mut cmd: Command) -> (Child, Receiver<String>) {
    let mut child = cmd
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("{:?}: {e}", cmd.get_program()));
    let stderr = child.stderr.take().unwrap_or_else(|| panic!("no stderr"));
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    (child, rx)
}

/// Lines until one contains `text` (at most `timeout`), all kept in `seen`.
fn wait_for(lines: &Receiver<String>, seen: &mut Vec<String>, text: &str, timeout: Duration) {
    let end = Instant::now() + timeout;
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        match lines.recv_timeout(left) {
            Ok(line) => {
                let found = line.contains(text);
                seen.push(line);
                if found {
                    return;
                }
            }
            Err(_) => break,
        }
    }
    panic!("no line with `{text}` within {timeout:?}; saw:\n{}", seen.join("\n"));
}

/// A count in `text` after `label` (e.g. "piped sent 12").
fn count(text: &str, label: &str) -> u64 {
    text.split(label)
        .nth(1)
        .and_then(|s| s.split(|c: char| !c.is_ascii_digit()).find(|x| !x.is_empty()))
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no `{label}` in {text}"))
}

/// xorshift64: the flood is the same on every run.
struct Rng(Cell<u64>);

impl Rng {
    fn next(&self) -> u64 {
        let mut x = self.0.get();
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0.set(x);
        x
    }
    fn below(&self, n: u64) -> u64 {
        self.next() % n
    }
    fn bytes(&self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

/// How the daemon must count a datagram.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fate {
    Corrupt,
    Unauthenticated,
    /// Refused by the board's session window: replayed or out of window.
    Window,
    Foreign,
}

const FATES: usize = 4;

/// A sensor frame of board `id` owning `ch`, of a random session (the boards draw theirs at
/// random too: one of these is the board's own with odds of 2^-32), numbered `seq`, with any
/// bits as values, tagged with `key`.
fn frame(rng: &Rng, id: u8, ch: ChannelSet, seq: u64, key: Option<&LinkKey>) -> Vec<u8> {
    let v = || f64::from_bits(rng.next());
    let mut f = SensorFrame { t: v(), lean: [v(), v()], yaw: v(), rate: [v(), v(), v()], ..SensorFrame::default() };
    for j in 0..MAX_ARM {
        (f.arm_position[j], f.arm_torque[j]) = (v(), v());
    }
    let mut buf = [0u8; MAX_DATAGRAM];
    let h =
        Header { driver: id, channels: ch, epoch: rng.next() as u32, seq, stamp_ns: rng.next(), ..Header::default() };
    let n = encode_sensors(&h, &f, key, &mut buf);
    buf[..n].to_vec()
}

/// What the daemon's checks make of `b` from board `id` owning `ch` (PROTOCOL.md's order); an
/// authentic frame of the board's id and channels is refused by its window, being of a random
/// session (two in a row of one session never come).
fn judged(b: &[u8], id: u8, ch: ChannelSet) -> Fate {
    if !intact(b, 1) {
        Fate::Corrupt
    } else if !authentic(b, Some(&KEY)) {
        Fate::Unauthenticated
    } else if b[8] != id {
        Fate::Foreign
    } else if u32_at(b, 12) != ch.bits() {
        Fate::Corrupt
    } else {
        Fate::Window
    }
}

/// One forged datagram from board `board` (its id and channels) and the fate it is made for.
fn forge(rng: &Rng, id: u8, ch: ChannelSet) -> (Vec<u8>, Fate) {
    let k = LinkKey::from_bytes(KEY);
    let key = Some(&k);
    let seq = || rng.next();
    loop {
        let (b, fate) = match rng.below(12) {
            0 => (rng.bytes(rng.below(1100) as usize), Fate::Corrupt),
            1 => {
                // A valid start and a valid CRC over garbage.
                let mut b = rng.bytes(44 + rng.below(500) as usize);
                b[..6].copy_from_slice(&[b'B', b'B', b'O', b'T', 3, 1]);
                seal(&mut b);
                (b, Fate::Corrupt)
            }
            2 => {
                // Up to three bits flipped: CRC-32 catches them all in frames this short.
                let mut b = frame(rng, id, ch, seq(), key);
                for _ in 0..1 + rng.below(3) {
                    let bit = rng.below(b.len() as u64 * 8) as usize;
                    b[bit / 8] ^= 1 << (bit % 8);
                }
                (b, Fate::Corrupt)
            }
            3 | 4 => (frame(rng, id, ch, seq(), key), Fate::Window),
            5 => {
                let mut buf = [0u8; MAX_DATAGRAM];
                let h = Header { driver: id, channels: ch, epoch: rng.next() as u32, seq: seq(), ..Header::default() };
                let n = encode_command(&h, &ActuatorCommand::default(), key, &mut buf);
                (buf[..n].to_vec(), Fate::Corrupt)
            }
            6 => {
                // Cut short, extended, or another board's channels (with a valid tag and CRC).
                let mut b = frame(rng, id, ch, seq(), key);
                match rng.below(3) {
                    0 => b.truncate(rng.below(b.len() as u64) as usize),
                    1 => b.extend(rng.bytes(1 + rng.below(100) as usize)),
                    _ => {
                        let other = ChannelSet::from_bits(1 + rng.below((1 << 15) - 1) as u32).unwrap_or(ch);
                        b = frame(rng, id, other, seq(), key);
                    }
                }
                (b, Fate::Corrupt)
            }
            7 => {
                // A v2 frame, sealed.
                let mut b = frame(rng, id, ch, seq(), key);
                b[4] = 2;
                seal(&mut b);
                (b, Fate::Corrupt)
            }
            8 => {
                let other = loop {
                    let other = rng.next() as u8;
                    if other != id {
                        break other;
                    }
                };
                (frame(rng, other, ch, seq(), key), Fate::Foreign)
            }
            9 => (frame(rng, id, ch, seq(), None), Fate::Unauthenticated),
            10 => {
                let other = LinkKey::from_bytes(rng.next().to_le_bytes().repeat(2).try_into().unwrap_or([1; 16]));
                (frame(rng, id, ch, seq(), Some(&other)), Fate::Unauthenticated)
            }
            _ => {
                // The forger's own tag: a byte of the tag changed, the CRC made right.
                let mut b = frame(rng, id, ch, seq(), key);
                let at = b.len() - 4 - 16 + rng.below(16) as usize;
                b[at] ^= 1 + rng.below(255) as u8;
                seal(&mut b);
                (b, Fate::Unauthenticated)
            }
        };
        // The design's fate is the protocol's; random bytes that happen to make a valid frame
        // (the same channels drawn, a miraculous CRC) are drawn again.
        match judged(&b, id, ch) {
            f if f == fate => return (b, fate),
            _ if fate == Fate::Corrupt => {}
            other => panic!("a datagram made to be {fate:?} reads as {other:?}"),
        }
    }
}

/// The last `/supervisor` message of the log, and the mode-change causes.
fn log_end(path: &Path) -> (serde_json::Value, Vec<String>, f64) {
    let bytes = ok(std::fs::read(path));
    let (mut last, mut causes, mut tilt) = (serde_json::Value::Null, Vec::new(), 0.0f64);
    for m in ok(mcap::MessageStream::new(&bytes)).filter_map(Result::ok) {
        match m.channel.topic.as_str() {
            "/supervisor" => last = ok(serde_json::from_slice(&m.data)),
            "/events" => {
                let v: serde_json::Value = ok(serde_json::from_slice(&m.data));
                for e in v["events"].as_array().into_iter().flatten() {
                    if let Some(c) = e["cause"].as_str() {
                        causes.push(c.to_owned());
                    }
                }
            }
            "/sensors" => {
                let v: serde_json::Value = ok(serde_json::from_slice(&m.data));
                let (a, b) = (v["lean"][0].as_f64().unwrap_or(0.0), v["lean"][1].as_f64().unwrap_or(0.0));
                tilt = tilt.max((a.cos() * b.cos()).acos().to_degrees());
            }
            _ => {}
        }
    }
    (last, causes, tilt)
}

fn pipe(stdin: &mut ChildStdin, board: usize, b: &[u8]) {
    let len = u16::try_from(b.len()).unwrap_or_else(|e| panic!("{e}"));
    let mut record = vec![board as u8];
    record.extend(len.to_le_bytes());
    record.extend(b);
    ok(stdin.write_all(&record));
}

#[test]
fn a_flood_of_forged_datagrams_is_counted_exactly_and_never_acted_on() {
    let dir = std::env::temp_dir().join(format!("ballbotd-test-{}-fuzz-datagrams", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    ok(std::fs::create_dir_all(&dir));
    let cfg = udp_config(&dir);
    let config = ok(Config::load(std::slice::from_ref(&cfg))).config;
    let layout = ok(config.udp_layout());
    let names: Vec<String> = config.transport.udp.drivers.iter().map(|d| d.name.clone()).collect();
    let daemon: SocketAddr = config.transport.udp.bind;
    let log = dir.join("run.mcap");

    let mut driver = Command::new(env!("CARGO_BIN_EXE_ballbot-fakedriver"));
    driver.arg("--config").arg(&cfg).args(["--inject-stdin", "--duration", "60"]).stdin(Stdio::piped());
    let (mut driver, driver_lines) = spawn(driver);
    let mut stdin = driver.stdin.take().unwrap_or_else(|| panic!("no stdin"));
    let mut ballbotd = Command::new(env!("CARGO_BIN_EXE_ballbotd"));
    ballbotd.arg("--config").arg(&cfg).args(["--duration", "12", "--log"]).arg(&log);
    let (mut d, lines) = spawn(ballbotd);
    let mut seen = Vec::new();
    wait_for(&lines, &mut seen, "mode=balancing", Duration::from_secs(20));

    // The flood: a third on the base board, the rest on the joint boards and from no board.
    let stranger = ok(UdpSocket::bind("127.0.0.1:0"));
    let rng = Rng(Cell::new(0x9E37_79B9_7F4A_7C15));
    let mut expected = vec![[0u64; FATES]; layout.len()];
    let mut from_stranger = 0u64;
    let key = LinkKey::from_bytes(KEY);
    let start = Instant::now();
    for k in 0..FORGED {
        if k % PER_PERIOD == 0 {
            let due = start + Duration::from_millis(2 * (k / PER_PERIOD) as u64);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        match rng.below(12) {
            0 => {
                let d = &layout[rng.below(layout.len() as u64) as usize];
                let b = frame(&rng, d.id, d.channels, rng.below(1 << 20), Some(&key));
                ok(stranger.send_to(&b, daemon));
                from_stranger += 1;
            }
            r => {
                let board = if r < 5 { 0 } else { 1 + rng.below(layout.len() as u64 - 1) as usize };
                let d = &layout[board];
                let (b, fate) = forge(&rng, d.id, d.channels);
                expected[board][fate as usize] += 1;
                pipe(&mut stdin, board, &b);
            }
        }
    }
    drop(stdin);
    let flood_s = start.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(100));
    assert!(ok(d.try_wait()).is_none(), "the daemon ended before the flood did:\n{}", seen.join("\n"));

    let end = Instant::now() + Duration::from_secs(40);
    let status = loop {
        if let Some(s) = ok(d.try_wait()) {
            break s;
        }
        assert!(Instant::now() < end, "ballbotd did not exit");
        std::thread::sleep(Duration::from_millis(20));
    };
    seen.extend(lines.try_iter());
    // SAFETY: our own child's pid.
    unsafe { libc::kill(driver.id() as libc::pid_t, libc::SIGTERM) };
    ok(driver.wait());
    let driver_out: Vec<String> = driver_lines.try_iter().collect();
    let driver_out = driver_out.join("\n");
    assert_eq!(status.code(), Some(0), "{}", seen.join("\n"));
    let summary = seen.iter().find(|l| l.contains("stopped in")).cloned().unwrap_or_default();
    assert!(summary.contains("stopped in safe-stop") && summary.contains("legs down: true"), "{summary}");
    let piped: u64 = expected.iter().flatten().sum();
    assert_eq!((count(&driver_out, "piped sent "), count(&driver_out, "unsent ")), (piped, 0), "{driver_out}");

    // Balancing throughout: the only mode changes are the start's and the stop's.
    let (last, causes, tilt) = log_end(&log);
    assert_eq!(causes, ["request:balance", "transition-done", "request:stop", "hold-done"], "no fault");
    assert!(tilt < 3.0, "max tilt {tilt} deg");

    // Every forged datagram counted once, as made, on the board whose address it came from.
    let n = |v: &serde_json::Value, k: &str| v[k].as_u64().unwrap_or_else(|| panic!("no {k} in {v}"));
    let link = &last["link"];
    let overflow = n(link, "overflow");
    let boards = last["drivers"].as_array().unwrap_or_else(|| panic!("no drivers in {last}"));
    assert_eq!(boards.len(), layout.len());
    let ticks = n(&last, "tick") + 1;
    for ((b, want), name) in boards.iter().zip(&expected).zip(&names) {
        assert_eq!(b["name"].as_str(), Some(name.as_str()));
        let got = [n(b, "corrupt"), n(b, "unauthenticated"), n(b, "replayed") + n(b, "out_of_window"), n(b, "foreign")];
        assert!(got.iter().zip(want).all(|(g, w)| g <= w), "{name}: counted {got:?}, sent {want:?}");
        if overflow == 0 {
            assert_eq!(got, *want, "{name}: corrupt, unauthenticated, replayed or out of window, foreign");
        }
        assert_eq!(n(b, "resynchronised"), 0, "{name}: no forged run opened a session");
        // Each tick a board's real frame was taken or its loss counted: the flood hid none.
        assert!(n(b, "received") + n(b, "lost") >= ticks, "{name}: {b} in {ticks} ticks");
    }
    let totals = [
        n(link, "corrupt"),
        n(link, "unauthenticated"),
        n(link, "replayed") + n(link, "out_of_window"),
        n(link, "foreign"),
    ];
    let foreign = Fate::Foreign as usize;
    let sent =
        [0, 1, 2, 3].map(|f| expected.iter().map(|e| e[f]).sum::<u64>() + if f == foreign { from_stranger } else { 0 });
    assert!(totals.iter().zip(&sent).all(|(t, s)| t <= s), "counted {totals:?}, sent {sent:?}");
    // A datagram the kernel dropped unread (the daemon held off the CPU longer than its receive
    // buffer holds) is counted as overflow, whoever sent it.
    let short = sent.iter().sum::<u64>() - totals.iter().sum::<u64>();
    assert!(short <= overflow, "{short} datagrams neither counted nor dropped unread (overflow {overflow})");
    if overflow == 0 {
        assert_eq!(totals, sent, "corrupt, unauthenticated, replayed or out of window, foreign in all");
        assert_eq!(totals.iter().sum::<u64>(), FORGED as u64);
    }
    let lost: u64 = boards.iter().map(|b| n(b, "lost")).sum();
    println!(
        "FUZZ | {FORGED} forged datagrams in {flood_s:.1} s over UDP ({piped} from the boards' addresses, {from_stranger} from no board's) | counted corrupt {} unauthenticated {} replayed or out of window {} foreign {} (sent {sent:?}), overflow {overflow} | {ticks} ticks, no fault, {lost} board frames lost, max tilt {tilt:.2} deg",
        totals[0], totals[1], totals[2], totals[3]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
