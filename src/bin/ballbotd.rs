//! `ballbotd`: the controller daemon (SPEC.md §7). With no `--config` it runs the embedded
//! default (deploy/ballbotd.toml) on the built-in simulator, paced at 500 Hz real time.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use ballbot::config::{Config, TransportKind};
use ballbot::daemon::bridge::Bridge;
use ballbot::daemon::core::Core;
use ballbot::daemon::live::Live;
use ballbot::daemon::log::LogTarget;
use ballbot::daemon::marker::RunMarker;
use ballbot::daemon::notify::Notifier;
use ballbot::daemon::rt::{apply_realtime, MonotonicClock};
use ballbot::daemon::run::{exit_code, run, DaemonError, LoopOptions};
use ballbot::daemon::{log, sim_core};
use ballbot_io::udp::VERSION;
use ballbot_io::{Transport, UdpTransport};
use clap::Parser;

/// The CMU ballbot controller daemon.
#[derive(Debug, Parser)]
#[command(
    name = "ballbotd",
    version,
    about,
    after_help = "Exit codes: 0 stopped with the legs down; 1 could not start or run; 4 ended in e-stop; \
                  5 ended without the legs read down."
)]
struct Args {
    /// TOML config laid over the embedded default (deploy/ballbotd.toml), holding only the keys
    /// it changes (deploy/robot.toml, deploy/sim.toml); repeat to lay several in order.
    #[arg(long, action = clap::ArgAction::Append)]
    config: Vec<PathBuf>,
    /// Check the config (and the link key a UDP link names), say what it sets up, and exit:
    /// 0 valid, 1 not.
    #[arg(long, conflicts_with = "print_config")]
    check_config: bool,
    /// Print the effective config (the default with the files laid over it) and exit.
    #[arg(long)]
    print_config: bool,
    /// Directory of the run marker that makes a start after a run that did not stop with its
    /// legs down wait on the legs (default: $STATE_DIRECTORY, from systemd's StateDirectory=;
    /// neither: no marker).
    #[arg(long)]
    state_dir: Option<PathBuf>,
    /// Run on the built-in simulator whatever the config's transport says.
    #[arg(long)]
    sim: bool,
    /// Seconds to run before stopping safely (default: until SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// MCAP log of every tick, in this new file (an existing file is refused, never
    /// overwritten).
    #[arg(long, conflicts_with = "log_dir")]
    log: Option<PathBuf>,
    /// MCAP log of every tick, in a new file in this directory named by the start time and
    /// pid (`ballbotd-20261223T101500Z-1234.mcap`).
    #[arg(long)]
    log_dir: Option<PathBuf>,
    /// The Foxglove live view's address, `host:port` (port 0: a free one, which is said) or
    /// `off`, over the config's `foxglove.listen`.
    #[arg(long, value_name = "HOST:PORT|off")]
    foxglove: Option<String>,
}

/// How long the daemon waits for the drivers' first frame.
const DRIVER_WAIT: Duration = Duration::from_secs(10);

fn main() -> ExitCode {
    let args = Args::parse();
    match daemon(&args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("ballbotd: {e}");
            ExitCode::from(exit_code::FAILED)
        }
    }
}

/// How the whole-body task went (plan.task), on stderr: the control loop's view of every MPC
/// step and the MPC thread's step times.
fn report_plan<T: Transport>(core: &mut Core<T>) {
    let Some(wb) = core.take_wholebody() else { return };
    let c = *wb.counts();
    let plan = format!("plan {:.2} s in {} SQP iterations", wb.plan().solve_s, wb.plan().iterations);
    let phase = wb.phase();
    let times = match wb.finish() {
        Some(s) => format!(
            "MPC thread: {} steps, solve p50 {:.1} ms p99 {:.1} ms max {:.1} ms, {} failed, {} not handed over",
            s.steps, s.solve_p50_ms, s.solve_p99_ms, s.solve_max_ms, s.failed, s.dropped
        ),
        None => "MPC in the tick".into(),
    };
    eprintln!("ballbotd: whole-body task {phase:?}: {plan}; {} MPC steps, {} on time, {} late, {} failed, {} plans used; {times}", c.requested, c.on_time, c.late, c.failed, c.used);
}

/// Runs the daemon; the exit code of how the run ended ([`exit_code`]).
fn daemon(args: &Args) -> Result<u8, DaemonError> {
    let loaded = Config::load(&args.config)?;
    if args.print_config {
        print!("{}", loaded.text);
        return Ok(exit_code::STOPPED);
    }
    let text = loaded.text.clone();
    let mut config = loaded.config.clone();
    if args.sim {
        config.transport.kind = TransportKind::Sim;
    }
    // The link key is part of a valid config for the UDP link: read before the log is opened.
    let key = match config.transport.kind {
        TransportKind::Udp => loaded.link_key()?,
        TransportKind::Sim => None,
    };
    if args.check_config {
        let link = match (config.transport.kind, loaded.key_path()) {
            (TransportKind::Sim, _) => format!("the {} simulator", config.sim.variant),
            (TransportKind::Udp, Some(k)) => format!(
                "{} driver boards over UDP on {}, authenticated by {}",
                config.transport.udp.drivers.len(),
                config.transport.udp.bind,
                k.display()
            ),
            (TransportKind::Udp, None) => format!(
                "{} driver boards over UDP on {}, UNAUTHENTICATED",
                config.transport.udp.drivers.len(),
                config.transport.udp.bind
            ),
        };
        let task = match config.plan.task.as_str() {
            "" => String::new(),
            t => format!("; whole-body task {t}"),
        };
        println!(
            "config valid: {link}; {} Hz; balance on start {}; real-time priority {}{task}",
            config.control.rate_hz, config.control.balance_on_start, config.realtime.priority
        );
        return Ok(exit_code::STOPPED);
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(DaemonError::Setup(format!("--duration {d} must be a positive number of seconds")));
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .map_err(|e| DaemonError::Setup(format!("signal handler: {e}")))?;
    }
    let notifier = Notifier::from_env();
    let state_dir = args.state_dir.clone().or_else(|| {
        let dirs = std::env::var_os("STATE_DIRECTORY")?;
        dirs.to_str().and_then(|d| d.split(':').next()).filter(|d| !d.is_empty()).map(PathBuf::from)
    });
    let marker = match &state_dir {
        Some(dir) => {
            let (marker, left) = RunMarker::start(dir)?;
            if let Some(left) = left {
                config.control.balance_on_start = false;
                eprintln!("ballbotd: the last run did not stop with its legs down ({left}): on the legs, waiting for an operator's balance request");
                if let Some(n) = &notifier {
                    n.status("on-legs: the last run did not stop with its legs down; waiting for an operator");
                }
            }
            Some(marker)
        }
        None => None,
    };
    let mut services = if config.services.enabled {
        let boards: Vec<String> = config.transport.udp.drivers.iter().map(|d| d.name.clone()).collect();
        match Bridge::start(&config.services.prefix, &boards, config.realtime.priority.saturating_sub(1)) {
            Ok(b) => Some(b),
            Err(e) => {
                eprintln!("ballbotd: iceoryx2 services unavailable ({e}): running without them");
                None
            }
        }
    } else {
        None
    };
    let mut status = std::io::stderr();
    // Opened once the config is valid and before the drivers are awaited, so that a log path
    // in use fails the start at once.
    let target = match (&args.log, &args.log_dir) {
        (Some(f), _) => Some(LogTarget::File(f.clone())),
        (None, Some(d)) => Some(LogTarget::Dir(d.clone())),
        (None, None) => None,
    };
    let path = target.map(|t| t.path(std::time::SystemTime::now(), std::process::id()));
    let listen = match &args.foxglove {
        Some(a) if a == "off" => None,
        Some(a) => Some(a.as_str()),
        None => config.foxglove.address(config.transport.kind),
    };
    // The live view is an aid, never a condition of running: a port in use is said and the
    // daemon runs without it.
    let live = listen.and_then(|addr| match Live::start(addr, &log::topics()) {
        Ok(l) => {
            eprintln!(
                "ballbotd: Foxglove live view on ws://{}:{} (open it in Foxglove or Lichtblick)",
                addr.rsplit_once(':').map_or(addr, |(h, _)| h),
                l.port()
            );
            Some(l)
        }
        Err(e) => {
            eprintln!("ballbotd: warning: {e}: running without the live view");
            None
        }
    });
    let (mut sink, writer) = if path.is_some() || live.is_some() {
        let outputs = log::Outputs { file: path.as_deref(), live };
        let (s, w) = log::start(outputs, &text, config.log.chunk_kib, config.log.queue_ticks)?;
        if let Some(p) = w.path() {
            eprintln!("ballbotd: logging to {}", p.display());
        }
        (Some(s), Some(w))
    } else {
        (None, None)
    };
    // The control thread's real-time setup, after the services and log threads started:
    // they keep their own scheduling and CPUs (a log writer compressing a chunk at the
    // control thread's SCHED_FIFO priority, on its CPU, would hold off its ticks).
    let grant = apply_realtime(&config.realtime);
    for refusal in &grant.refusals {
        eprintln!("ballbotd: {refusal}");
    }
    let mut started = false;
    let mut looped = || match config.transport.kind {
        TransportKind::Sim => {
            let mut core = sim_core(&config)?;
            let mut clock = MonotonicClock::start();
            eprintln!("ballbotd: {} simulator at {} Hz (real time)", config.sim.variant, config.control.rate_hz);
            started = true;
            let o = LoopOptions {
                duration: args.duration,
                pace: true,
                stop: &stop,
                notifier: notifier.as_ref(),
                status: Some(&mut status),
                services: services.as_mut(),
            };
            let summary = run(&mut core, &config, &mut clock, sink.as_mut(), o);
            report_plan(&mut core);
            summary
        }
        TransportKind::Udp => {
            let u = &config.transport.udp;
            let layout = config.udp_layout()?;
            let n_arm = 2 * ballbot::daemon::core::variant(&config).arm_dof();
            let mut udp = UdpTransport::new(
                u.bind,
                &layout,
                n_arm,
                Duration::from_secs_f64(u.timeout_ms * 1e-3),
                Duration::from_secs_f64(u.assembly_ms * 1e-3),
                config.period(),
                key,
            )
            .map_err(|e| DaemonError::Setup(e.to_string()))?;
            match (&key, loaded.key_path()) {
                (Some(_), Some(file)) => eprintln!("ballbotd: link authenticated (key file {})", file.display()),
                _ => eprintln!("ballbotd: warning: link unauthenticated (no transport.udp.key_file): any host that can send from a board's address can steer the robot"),
            }
            let asked = u.receive_buffer_kib as usize * 1024;
            let honoured = udp.reserve_receive_buffer(asked).map_err(|e| DaemonError::Setup(e.to_string()))? / 1024;
            if honoured < u.receive_buffer_kib as usize {
                eprintln!("ballbotd: warning: receive buffer {honoured} KiB of the {} KiB asked (net.core.rmem_max caps it); frames that come while the daemon is held off the CPU longer than it holds are dropped", u.receive_buffer_kib);
            } else {
                eprintln!("ballbotd: receive buffer {honoured} KiB");
            }
            let names: Vec<&str> = u.drivers.iter().map(|d| d.name.as_str()).collect();
            eprintln!("ballbotd: waiting for the {} driver boards ({}) on {}", layout.len(), names.join(", "), u.bind);
            let start = Instant::now();
            while udp.read().is_err() || !udp.all_heard() {
                if start.elapsed() > DRIVER_WAIT || stop.load(Ordering::Relaxed) {
                    let silent: Vec<&str> = udp
                        .drivers()
                        .active()
                        .iter()
                        .zip(&names)
                        .filter(|(l, _)| l.received == 0)
                        .map(|(_, n)| *n)
                        .collect();
                    let l = udp.link();
                    let refused = match (l.unauthenticated, l.corrupt) {
                        (0, 0) => String::new(),
                        (a, c) => format!(
                            " ({a} frames refused unauthenticated, {c} corrupt: do the boards hold this link's key and speak protocol v{VERSION}?)"
                        ),
                    };
                    return Err(DaemonError::Setup(format!(
                        "no sensor frame within {DRIVER_WAIT:?} from the driver boards {}{refused}",
                        silent.join(", ")
                    )));
                }
            }
            udp.clear_link();
            let mut core = Core::new(&config, udp)?;
            let mut clock = MonotonicClock::start();
            eprintln!("ballbotd: drivers up; the drivers set the pace");
            started = true;
            let o = LoopOptions {
                duration: args.duration,
                pace: false,
                stop: &stop,
                notifier: notifier.as_ref(),
                status: Some(&mut status),
                services: services.as_mut(),
            };
            let summary = run(&mut core, &config, &mut clock, sink.as_mut(), o);
            report_plan(&mut core);
            summary
        }
    };
    let summary = looped();
    // The log is closed whatever ended the loop (a transport failure included); the log of a
    // start that failed before the first tick holds nothing and is removed.
    let has_file = writer.as_ref().and_then(|w| w.path()).is_some();
    let logged = match (writer, sink, &summary) {
        (Some(w), Some(s), Err(_)) if !started => {
            let path = w.path().map(|p| p.display().to_string());
            w.discard(s)?;
            if let Some(path) = path {
                eprintln!("ballbotd: the start failed before the first tick: log {path} removed");
            }
            None
        }
        (Some(w), Some(s), _) => Some(w.finish(s)),
        _ => None,
    };
    let summary = summary?;
    // A failed log (a full disk) does not hide how the run ended: the summary is said first.
    let (logged, log_error) = match logged {
        Some(Err(e)) => (None, Some(e)),
        Some(Ok(l)) => (Some(l), None),
        None => (None, None),
    };
    let boards = match &summary.drivers {
        Some(d) => {
            let each: Vec<String> = d
                .active()
                .iter()
                .zip(&config.transport.udp.drivers)
                .map(|(l, e)| {
                    let window = l.replayed + l.out_of_window;
                    format!(
                        "{} {}/{}/{}/{window}/{}/{}",
                        e.name, l.lost, l.corrupt, l.unauthenticated, l.foreign, l.refused_commands
                    )
                })
                .collect();
            format!(
                "; per board lost/corrupt/unauthenticated/replayed+out-of-window/foreign/commands-refused: {}",
                each.join(", ")
            )
        }
        None => String::new(),
    };
    let j = &summary.jitter;
    eprintln!(
        "ballbotd: stopped in {} after {} ticks (legs down: {}); jitter mean {:.1} us p99 {:.0} us max {:.0} us; overruns {}; lost frames {}; rejected corrupt {} unauthenticated {} replayed {} out-of-window {} foreign {}; commands refused by the boards {}; board restarts {}; receive-buffer overflow {}; log {}{}",
        summary.mode.name(),
        summary.ticks,
        summary.at_rest,
        j.mean_us,
        j.p99_us,
        j.max_us,
        j.overruns,
        summary.counts.lost,
        summary.counts.corrupt,
        summary.counts.unauthenticated,
        summary.counts.replayed,
        summary.counts.out_of_window,
        summary.counts.foreign,
        summary.counts.commands_refused,
        summary.counts.board_restarts,
        summary.counts.overflow,
        match logged {
            Some(_) if !has_file => format!("off (live view only, {} ticks dropped)", summary.log_dropped),
            Some(l) => format!("{} ticks, {} messages, {} dropped", l.ticks, l.messages, summary.log_dropped),
            None if log_error.is_some() => "FAILED".into(),
            None => "off".into(),
        },
        boards
    );
    let code = summary.exit_code();
    match code {
        exit_code::ESTOP => eprintln!("ballbotd: the run ended in e-stop (exit {code})"),
        exit_code::LEGS_NOT_DOWN => eprintln!("ballbotd: the run ended without the legs read down (exit {code})"),
        _ => {}
    }
    match log_error {
        // The run's own failure codes say more than the log's; the log error is said either way.
        Some(e) if code == exit_code::STOPPED => Err(e.into()),
        Some(e) => {
            eprintln!("ballbotd: {e}");
            Ok(code)
        }
        None => {
            if let (Some(m), exit_code::STOPPED) = (marker, code) {
                m.clear()?;
            }
            Ok(code)
        }
    }
}
