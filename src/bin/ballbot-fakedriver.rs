//! `ballbot-fakedriver`: the robot's motor-driver boards on loopback, backed by one simulator,
//! speaking protocol v3 of `crates/io/PROTOCOL.md` (with the config's link key, when it names
//! one), so that `ballbotd` can be tested end to end over real sockets. It serves every board
//! of a `ballbotd` config from one process (one socket per board's address; `--boards` serves a
//! subset, the others stay silent). It is the clock (500 Hz, absolute deadlines): each period
//! each board applies the newest valid command for its channels (reusing the last when none
//! came; after 20 missed periods the base board cuts the drive and deploys the legs, a joint
//! board cuts its torque), the simulator steps, and each board sends the sensor frame of its
//! channels with its command status. Fault injection: seeded frame loss per board, a blackout
//! of all or some boards, forged / replayed / corrupt frames, frames from one board's address
//! carrying the base board's id, boards that reboot (a new session) or refuse every command,
//! and any datagram a test pipes in to be sent from a board's own address.

use std::io::Read;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, Receiver};
use std::sync::Arc;

use ballbot::config::Config;
use ballbot::daemon::core::variant;
use ballbot::daemon::rt::{Clock, MonotonicClock};
use ballbot_io::auth::{new_epoch, LinkKey};
use ballbot_io::sequence::SessionWindow;
use ballbot_io::udp::{encode_sensors, open, ChannelSet, CommandStatus, DriverSpec, Header, Kind, MAX_DATAGRAM};
use ballbot_io::{ActuatorCommand, LegCommand, Transport, TransportError};
use ballbot_sim::SimTransport;
use ballbot_sim::{Sim, SimConfig};
use clap::Parser;

#[derive(Debug, Parser)]
#[command(name = "ballbot-fakedriver", version, about = "Simulated motor-driver boards on UDP (crates/io/PROTOCOL.md)")]
struct Args {
    /// The `ballbotd` config whose `[transport.udp]` boards to serve, laid over the embedded
    /// default as `ballbotd --config` lays it (repeatable); the daemon's address is its
    /// `transport.udp.bind`, the robot its `sim.variant`.
    #[arg(long, action = clap::ArgAction::Append)]
    config: Vec<PathBuf>,
    /// Serve only these boards (by name, comma-separated; default: all).
    #[arg(long, value_delimiter = ',')]
    boards: Vec<String>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Control rate (Hz).
    #[arg(long, default_value_t = 500.0)]
    rate: f64,
    /// Probability that a board's sensor frame is dropped, each board on its own (seeded).
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// Start of a blackout (s): no frames out, no commands in.
    #[arg(long)]
    blackout_at: Option<f64>,
    #[arg(long, default_value_t = 200.0)]
    blackout_ms: f64,
    /// Boards the blackout hits (by name, comma-separated; default: all).
    #[arg(long, value_delimiter = ',')]
    blackout_boards: Vec<String>,
    /// From this time (s) to --forge-until, every --forge-every periods: one forged base frame
    /// from --forge-bind, one replay of an old base frame and one corrupt frame from the base
    /// board's port, and with --impostor one base frame from that board's port.
    #[arg(long)]
    forge_from: Option<f64>,
    #[arg(long, default_value_t = 2.0)]
    forge_until: f64,
    #[arg(long, default_value_t = 10)]
    forge_every: u64,
    #[arg(long, default_value = "127.0.0.1:0")]
    forge_bind: SocketAddr,
    /// A board whose port sends frames claiming the base board's id (a miswired board).
    #[arg(long)]
    impostor: Option<String>,
    /// Datagrams to send from the boards' own sockets, read from stdin (a test's forgeries),
    /// each after that period's frames: a record is the board's index in the config (u8), the
    /// datagram's length (u16, little-endian) and its bytes.
    #[arg(long)]
    inject_stdin: bool,
    /// Periods without a command before a board acts on its own (legs down / torque off).
    #[arg(long, default_value_t = 20)]
    max_missed: u64,
    /// The link key instead of the config's `transport.udp.key_file` (a board of another key).
    #[arg(long)]
    key_file: Option<PathBuf>,
    /// At this time (s) the --reboot-boards restart: a new session, numbered from 1, and a new
    /// window over the daemon's commands.
    #[arg(long)]
    reboot_at: Option<f64>,
    /// Boards that reboot (by name, comma-separated; default: the base board).
    #[arg(long, value_delimiter = ',')]
    reboot_boards: Vec<String>,
    /// From this time (s) the --refuse-boards refuse every command (a board whose key or
    /// window no longer matches the daemon's), and say so in their frames.
    #[arg(long)]
    refuse_from: Option<f64>,
    /// Boards that refuse (by name, comma-separated; default: the base board).
    #[arg(long, value_delimiter = ',')]
    refuse_boards: Vec<String>,
    /// Seconds to run (default: until SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    match drive(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ballbot-fakedriver: {e}");
            ExitCode::from(1)
        }
    }
}

#[derive(Default, Debug)]
struct Counts {
    sent: u64,
    dropped: u64,
    applied: u64,
    reused: u64,
    watchdog: u64,
    forged: u64,
    replayed: u64,
    corrupt: u64,
    impostor: u64,
    refused: u64,
    reboots: u64,
    /// Datagrams from stdin sent, and those that could not be (no such board, a send error).
    piped: u64,
    unsent: u64,
}

/// One simulated board.
struct Board {
    name: String,
    spec: DriverSpec,
    socket: UdpSocket,
    /// The daemon's commands' session window (one forged number blinds no board), this
    /// board's session and the number of its last frame.
    commands: SessionWindow,
    epoch: u32,
    seq: u64,
    missed: u64,
    /// Datagrams refused as commands in this session.
    refused: u32,
    blackout: bool,
    reboots: bool,
    refuses: bool,
}

impl Board {
    /// A new session: what a reboot does to the board's link state.
    fn restart(&mut self) -> Result<(), String> {
        self.epoch = new_epoch().map_err(|e| e.to_string())?;
        self.seq = 0;
        self.commands = SessionWindow::default();
        self.refused = 0;
        Ok(())
    }
}

fn config(args: &Args) -> Result<(Config, Option<LinkKey>), String> {
    let loaded = Config::load(&args.config).map_err(|e| e.to_string())?;
    let key = match &args.key_file {
        Some(k) => Some(LinkKey::load(k).map_err(|e| e.to_string())?),
        None => loaded.link_key().map_err(|e| e.to_string())?,
    };
    Ok((loaded.config, key))
}

/// Whether board `name` is in `list` (an empty list: the base board alone).
fn listed(list: &[String], name: &str, spec: &DriverSpec) -> bool {
    if list.is_empty() {
        spec.channels.has_base()
    } else {
        list.iter().any(|b| b == name)
    }
}

fn drive(args: &Args) -> Result<(), String> {
    if !(args.rate.is_finite() && args.rate > 0.0 && (0.0..=1.0).contains(&args.loss) && args.forge_every > 0) {
        return Err("--rate must be positive, --loss in [0, 1], --forge-every >= 1".into());
    }
    let (config, key) = config(args)?;
    let key = key.as_ref();
    let layout = config.udp_layout().map_err(|e| e.to_string())?;
    let daemon = config.transport.udp.bind;
    let names: Vec<&str> = config.transport.udp.drivers.iter().map(|d| d.name.as_str()).collect();
    let lists = [&args.boards, &args.blackout_boards, &args.reboot_boards, &args.refuse_boards];
    for n in lists.into_iter().flatten().chain(&args.impostor) {
        if !names.contains(&n.as_str()) {
            return Err(format!("no board named {n} in the config (boards: {})", names.join(", ")));
        }
    }
    let mut boards = Vec::new();
    for (spec, name) in layout.iter().zip(&names) {
        if !args.boards.is_empty() && !args.boards.iter().any(|b| b == name) {
            continue;
        }
        let socket = UdpSocket::bind(spec.address).map_err(|e| format!("bind {} for {name}: {e}", spec.address))?;
        socket.set_nonblocking(true).map_err(|e| e.to_string())?;
        let blackout = args.blackout_boards.is_empty() || args.blackout_boards.iter().any(|b| b == name);
        boards.push(Board {
            name: (*name).to_owned(),
            spec: *spec,
            socket,
            commands: SessionWindow::default(),
            epoch: new_epoch().map_err(|e| e.to_string())?,
            seq: 0,
            missed: 0,
            refused: 0,
            blackout,
            reboots: listed(&args.reboot_boards, name, spec),
            refuses: listed(&args.refuse_boards, name, spec),
        });
    }
    let base = boards.iter().position(|b| b.spec.channels.has_base());
    let impostor = args.impostor.as_ref().and_then(|n| boards.iter().position(|b| &b.name == n));
    let period = 1.0 / args.rate;
    let mut sc = SimConfig::new(variant(&config));
    sc.seed = args.seed;
    let mut sim = Sim::new(sc).map_err(|e| e.to_string())?;
    sim.deploy_legs();
    let mut robot = SimTransport::new(sim, period).map_err(|e| e.to_string())?;
    let forger = match args.forge_from {
        Some(_) => Some(UdpSocket::bind(args.forge_bind).map_err(|e| format!("bind {}: {e}", args.forge_bind))?),
        None => None,
    };
    let served: Vec<&str> = boards.iter().map(|b| b.name.as_str()).collect();
    eprintln!(
        "ballbot-fakedriver: {} simulator, {} boards ({}) for {daemon} at {} Hz, {}",
        config.sim.variant,
        boards.len(),
        served.join(", "),
        args.rate,
        if key.is_some() { "authenticated" } else { "unauthenticated" }
    );
    let period_ns = (period * 1e9).round() as u64;
    let ticks = args.duration.map(|d| (d / period).round() as u64);
    let mut clock = MonotonicClock::start();
    let mut rng = args.seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
    let mut uniform = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut buf = [0u8; MAX_DATAGRAM];
    let mut out = [0u8; MAX_DATAGRAM];
    let mut old = [0u8; MAX_DATAGRAM];
    let mut old_len = 0;
    let mut command = ActuatorCommand::default();
    let mut c = Counts::default();
    let mut k = 0u64;
    let piped = if args.inject_stdin { Some(pipe_in()) } else { None };
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(signal, Arc::clone(&stop)).map_err(|e| e.to_string())?;
    }
    let result = loop {
        if ticks.is_some_and(|n| k >= n) || stop.load(Ordering::Relaxed) {
            break Ok(());
        }
        clock.sleep_until(k * period_ns);
        let t = k as f64 * period;
        let in_blackout = args.blackout_at.is_some_and(|b| t >= b && t < b + args.blackout_ms * 1e-3);
        let rebooting = args.reboot_at.is_some_and(|r| t >= r && t - period < r);
        let refusing = args.refuse_from.is_some_and(|r| t >= r);
        for b in &mut boards {
            if rebooting && b.reboots {
                b.restart()?;
                c.reboots += 1;
            }
            let dark = in_blackout && b.blackout;
            let mut fresh = false;
            while let Ok((n, from)) = b.socket.recv_from(&mut buf) {
                if dark {
                    continue;
                }
                match open(buf.get(..n).unwrap_or(&[]), Kind::Command, key) {
                    Ok(f)
                        if from == daemon
                            && !(refusing && b.refuses)
                            && f.header.driver == b.spec.id
                            && f.header.channels == b.spec.channels
                            && b.commands.judge(f.header.epoch, f.header.seq).accepted() =>
                    {
                        f.command_into(&mut command);
                        fresh = true;
                    }
                    _ => {
                        c.refused += 1;
                        b.refused = b.refused.wrapping_add(1);
                    }
                }
            }
            if fresh {
                b.missed = 0;
                c.applied += 1;
            } else {
                b.missed += 1;
                c.reused += 1;
            }
        }
        let mut applied = command;
        for b in boards.iter().filter(|b| b.missed >= args.max_missed) {
            // The board's own watchdog: no daemon, no balancing, no joint torque.
            cut(&mut applied, b.spec.channels);
            c.watchdog += 1;
        }
        match robot.write(&applied) {
            Ok(()) => {}
            Err(TransportError::Fallen { t }) => break Err(format!("the robot fell at t = {t:.3} s")),
            Err(e) => break Err(e.to_string()),
        }
        let frame = robot.read().map_err(|e| e.to_string())?;
        let now = clock.now_ns();
        for b in &mut boards {
            b.seq += 1;
            let status = CommandStatus { age: u8::try_from(b.missed).unwrap_or(u8::MAX), refused: b.refused };
            let h = Header {
                driver: b.spec.id,
                channels: b.spec.channels,
                epoch: b.epoch,
                seq: b.seq,
                stamp_ns: now,
                status,
            };
            let n = encode_sensors(&h, &frame, key, &mut out);
            let drop = uniform() < args.loss;
            if (in_blackout && b.blackout) || drop {
                c.dropped += 1;
            } else {
                let _ = b.socket.send_to(out.get(..n).unwrap_or(&[]), daemon);
                c.sent += 1;
            }
        }
        if let (Some(from), Some(base)) = (args.forge_from, base.and_then(|i| boards.get(i))) {
            let h = Header {
                driver: base.spec.id,
                channels: base.spec.channels,
                epoch: base.epoch,
                seq: base.seq,
                stamp_ns: now,
                ..Header::default()
            };
            let n = encode_sensors(&h, &frame, key, &mut out);
            if old_len == 0 && t >= from {
                // This frame, sent again later, is a replay.
                old = out;
                old_len = n;
            }
            if t >= from && t < args.forge_until && k.is_multiple_of(args.forge_every) {
                // A valid frame, newer than any, from a port that is not the board's.
                let mut forged = [0u8; MAX_DATAGRAM];
                let ahead = Header { seq: h.seq + 1_000_000, stamp_ns: 0, ..h };
                let fl = encode_sensors(&ahead, &frame, key, &mut forged);
                if let Some(f) = &forger {
                    let _ = f.send_to(forged.get(..fl).unwrap_or(&[]), daemon);
                    c.forged += 1;
                }
                if let Some(b) = impostor.and_then(|i| boards.get(i)) {
                    // A valid base frame from another board's port.
                    let _ = b.socket.send_to(forged.get(..fl).unwrap_or(&[]), daemon);
                    c.impostor += 1;
                }
                if old_len > 0 {
                    let _ = base.socket.send_to(old.get(..old_len).unwrap_or(&[]), daemon);
                    c.replayed += 1;
                }
                let mut bad = out;
                if let Some(x) = bad.get_mut(40) {
                    *x ^= 0x5a;
                }
                let _ = base.socket.send_to(bad.get(..n).unwrap_or(&[]), daemon);
                c.corrupt += 1;
            }
        }
        for (index, datagram) in piped.iter().flat_map(|p| p.try_iter()) {
            let from = names.get(usize::from(index)).and_then(|n| boards.iter().find(|b| b.name == *n));
            match from.map(|b| b.socket.send_to(&datagram, daemon)) {
                Some(Ok(n)) if n == datagram.len() => c.piped += 1,
                _ => c.unsent += 1,
            }
        }
        k += 1;
    };
    eprintln!(
        "ballbot-fakedriver: {k} periods; frames sent {} dropped {}; commands applied {} reused {} (watchdog {}) refused {}; reboots {}; injected forged {} replayed {} corrupt {} impostor {}; piped sent {} unsent {}",
        c.sent, c.dropped, c.applied, c.reused, c.watchdog, c.refused, c.reboots, c.forged, c.replayed, c.corrupt, c.impostor, c.piped, c.unsent
    );
    result
}

/// The records of `--inject-stdin`, read on a thread of their own (the loop never blocks on
/// stdin): (board index, datagram), until stdin closes or a record is cut short.
fn pipe_in() -> Receiver<(u8, Vec<u8>)> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let mut stdin = std::io::stdin().lock();
        let mut head = [0u8; 3];
        while stdin.read_exact(&mut head).is_ok() {
            let mut datagram = vec![0u8; usize::from(u16::from_le_bytes([head[1], head[2]]))];
            if stdin.read_exact(&mut datagram).is_err() || tx.send((head[0], datagram)).is_err() {
                break;
            }
        }
    });
    rx
}

/// A board's watchdog: the base cuts drive and yaw and deploys the legs; a joint cuts its torque.
fn cut(c: &mut ActuatorCommand, ch: ChannelSet) {
    if ch.has_base() {
        c.drive = [0.0; 2];
        c.yaw = 0.0;
        c.legs = LegCommand::Deploy;
    }
    for j in ch.joints() {
        if let Some(a) = c.arm.get_mut(j) {
            *a = 0.0;
        }
    }
}
