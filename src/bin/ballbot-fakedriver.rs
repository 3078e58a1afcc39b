//! `ballbot-fakedriver`: a motor-driver board on loopback, backed by the simulator, speaking
//! the UDP protocol of `crates/io/PROTOCOL.md`, so that `ballbotd` can be tested end to end
//! over real sockets. It is the clock (500 Hz, absolute deadlines): each period it applies the
//! newest command (reusing the last when none came; after 20 missed periods it cuts the drive
//! and deploys the legs itself), steps the simulator and sends a sensor frame. Fault
//! injection: seeded frame loss, a blackout, and forged / replayed / corrupt frames.

use std::net::{SocketAddr, UdpSocket};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use ballbot::daemon::rt::{Clock, MonotonicClock};
use ballbot_io::udp::{decode_command, encode_sensors, MAX_DATAGRAM};
use ballbot_io::{ActuatorCommand, LegCommand, SimTransport, Transport, TransportError};
use ballbot_sim::{Sim, SimConfig, Variant};
use clap::Parser;

#[derive(Debug, Parser)]
#[command(name = "ballbot-fakedriver", version, about = "Simulated motor drivers on UDP (crates/io/PROTOCOL.md)")]
struct Args {
    /// Address the driver binds.
    #[arg(long, default_value = "127.0.0.1:47100")]
    bind: SocketAddr,
    /// The daemon's address (the only one commands are taken from).
    #[arg(long, default_value = "127.0.0.1:47000")]
    daemon: SocketAddr,
    /// Robot variant: 7dof or 2dof.
    #[arg(long, default_value = "7dof")]
    variant: String,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Control rate (Hz).
    #[arg(long, default_value_t = 500.0)]
    rate: f64,
    /// Probability that a sensor frame is dropped (seeded by --seed).
    #[arg(long, default_value_t = 0.0)]
    loss: f64,
    /// Start of a blackout (s): no frames out, no commands in.
    #[arg(long)]
    blackout_at: Option<f64>,
    #[arg(long, default_value_t = 200.0)]
    blackout_ms: f64,
    /// From this time (s) to --forge-until, every --forge-every periods: one forged frame from
    /// --forge-bind, one replay of an old frame and one corrupt frame from the driver's port.
    #[arg(long)]
    forge_from: Option<f64>,
    #[arg(long, default_value_t = 2.0)]
    forge_until: f64,
    #[arg(long, default_value_t = 10)]
    forge_every: u64,
    #[arg(long, default_value = "127.0.0.1:0")]
    forge_bind: SocketAddr,
    /// Periods without a command before the driver deploys the legs itself.
    #[arg(long, default_value_t = 20)]
    max_missed: u64,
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
    refused: u64,
}

fn drive(args: &Args) -> Result<(), String> {
    let variant = Variant::parse(&args.variant).ok_or_else(|| format!("unknown variant {}", args.variant))?;
    if !(args.rate.is_finite() && args.rate > 0.0 && (0.0..=1.0).contains(&args.loss) && args.forge_every > 0) {
        return Err("--rate must be positive, --loss in [0, 1], --forge-every >= 1".into());
    }
    let period = 1.0 / args.rate;
    let mut sc = SimConfig::new(variant);
    sc.seed = args.seed;
    let mut sim = Sim::new(sc).map_err(|e| e.to_string())?;
    sim.deploy_legs();
    let mut robot = SimTransport::new(sim, period).map_err(|e| e.to_string())?;
    let socket = UdpSocket::bind(args.bind).map_err(|e| format!("bind {}: {e}", args.bind))?;
    socket.set_nonblocking(true).map_err(|e| e.to_string())?;
    let forger = match args.forge_from {
        Some(_) => Some(UdpSocket::bind(args.forge_bind).map_err(|e| format!("bind {}: {e}", args.forge_bind))?),
        None => None,
    };
    eprintln!("ballbot-fakedriver: {} simulator on {} for {} at {} Hz", args.variant, args.bind, args.daemon, args.rate);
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
    let mut last_seq = 0u64;
    let mut missed = 0u64;
    let mut seq = 0u64;
    let mut c = Counts::default();
    let mut k = 0u64;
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
        let blackout = args.blackout_at.is_some_and(|b| t >= b && t < b + args.blackout_ms * 1e-3);
        let mut fresh = false;
        while let Ok((n, from)) = socket.recv_from(&mut buf) {
            let decoded = decode_command(buf.get(..n).unwrap_or(&[]));
            match decoded {
                Ok((cmd, s)) if from == args.daemon && s > last_seq && !blackout => {
                    command = cmd;
                    last_seq = s;
                    fresh = true;
                }
                _ => c.refused += 1,
            }
        }
        if fresh {
            missed = 0;
            c.applied += 1;
        } else {
            missed += 1;
            c.reused += 1;
        }
        let mut applied = command;
        if missed >= args.max_missed {
            // The driver's own watchdog: no daemon, no balancing.
            applied.drive = [0.0; 2];
            applied.yaw = 0.0;
            applied.legs = LegCommand::Deploy;
            c.watchdog += 1;
        }
        match robot.write(&applied) {
            Ok(()) => {}
            Err(TransportError::Fallen { t }) => break Err(format!("the robot fell at t = {t:.3} s")),
            Err(e) => break Err(e.to_string()),
        }
        let frame = robot.read().map_err(|e| e.to_string())?;
        seq += 1;
        let n = encode_sensors(&frame, seq, clock.now_ns(), &mut out);
        let drop = uniform() < args.loss;
        if blackout || drop {
            c.dropped += 1;
        } else {
            let _ = socket.send_to(out.get(..n).unwrap_or(&[]), args.daemon);
            c.sent += 1;
        }
        if let (Some(from), Some(f)) = (args.forge_from, &forger) {
            if old_len == 0 && t >= from {
                // This frame, sent again later, is a replay.
                old = out;
                old_len = n;
            }
            if t >= from && t < args.forge_until && k.is_multiple_of(args.forge_every) {
                // A valid frame, newer than any, from a port that is not the driver's.
                let mut forged = [0u8; MAX_DATAGRAM];
                let fl = encode_sensors(&frame, seq + 1_000_000, 0, &mut forged);
                let _ = f.send_to(forged.get(..fl).unwrap_or(&[]), args.daemon);
                c.forged += 1;
                if old_len > 0 {
                    let _ = socket.send_to(old.get(..old_len).unwrap_or(&[]), args.daemon);
                    c.replayed += 1;
                }
                let mut bad = out;
                if let Some(b) = bad.get_mut(40) {
                    *b ^= 0x5a;
                }
                let _ = socket.send_to(bad.get(..n).unwrap_or(&[]), args.daemon);
                c.corrupt += 1;
            }
        }
        k += 1;
    };
    eprintln!(
        "ballbot-fakedriver: {k} periods; frames sent {} dropped {}; commands applied {} reused {} (watchdog {}) refused {}; injected forged {} replayed {} corrupt {}",
        c.sent, c.dropped, c.applied, c.reused, c.watchdog, c.refused, c.forged, c.replayed, c.corrupt
    );
    result
}
