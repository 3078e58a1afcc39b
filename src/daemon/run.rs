//! The daemon's loop: absolute deadlines on a clock, one [`Core`] tick each, the record to
//! the log queue, a status line every `status.period_s`, the systemd watchdog, and a safe
//! stop (hold station, then legs) on SIGTERM or at the end of `--duration`.

use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};

use ballbot_io::{DriverLinks, Transport};
use thiserror::Error;

use super::bridge::Bridge;
use super::core::{Core, CoreError, TickInputs};
use super::log::{LogError, LogSink};
use super::notify::Notifier;
use super::rt::{Clock, JitterStats, JitterSummary};
use crate::config::Config;
use crate::supervisor::{FaultCounts, Mode, Request};

#[derive(Debug, Error)]
pub enum DaemonError {
    #[error(transparent)]
    Core(#[from] CoreError),
    #[error(transparent)]
    Log(#[from] LogError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("{0}")]
    Setup(String),
}

/// How the loop runs.
pub struct LoopOptions<'a> {
    /// Simulated or wall-clock seconds to run before stopping safely (`None`: until SIGTERM).
    pub duration: Option<f64>,
    /// Sleep to absolute deadlines (false: the transport sets the pace, e.g. UDP drivers).
    pub pace: bool,
    /// Set by SIGTERM / SIGINT.
    pub stop: &'a AtomicBool,
    pub notifier: Option<&'a Notifier>,
    /// Status lines go here (stderr for the daemon).
    pub status: Option<&'a mut dyn Write>,
    /// The iceoryx2 services (state out, commands in).
    pub services: Option<&'a mut Bridge>,
}

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    pub ticks: u64,
    pub mode: Mode,
    /// The stop ended with the legs down.
    pub at_rest: bool,
    pub jitter: JitterSummary,
    pub counts: FaultCounts,
    pub log_dropped: u64,
    pub watchdog_pings: u64,
    /// The link's counters per driver board (UDP only).
    pub drivers: Option<DriverLinks>,
}

/// `ballbotd`'s exit codes: systemd and operators read from the code alone how a run ended.
pub mod exit_code {
    /// Stopped as asked (duration or SIGTERM), or safely after a fault, with the legs down.
    pub const STOPPED: u8 = 0;
    /// The daemon could not start or run: a bad config, a transport or log failure.
    pub const FAILED: u8 = 1;
    /// The run ended in e-stop: every torque cut.
    pub const ESTOP: u8 = 4;
    /// The run ended without the legs read down: the robot may still stand on its ball.
    pub const LEGS_NOT_DOWN: u8 = 5;
}

impl Summary {
    /// The exit code of the run this summarises ([`exit_code`]).
    pub fn exit_code(&self) -> u8 {
        if self.mode == Mode::EStop {
            exit_code::ESTOP
        } else if !self.at_rest {
            exit_code::LEGS_NOT_DOWN
        } else {
            exit_code::STOPPED
        }
    }
}

/// Time the loop waits for the legs after a stop before it gives up waiting (s).
const STOP_GRACE_S: f64 = 5.0;

pub fn run<T: Transport, C: Clock>(
    core: &mut Core<T>,
    config: &Config,
    clock: &mut C,
    mut sink: Option<&mut LogSink>,
    mut opts: LoopOptions<'_>,
) -> Result<Summary, DaemonError> {
    let period = config.period();
    let period_ns = (period * 1e9).round() as u64;
    let max_ticks = opts.duration.map(|d| (d / period).round() as u64);
    let status_ticks =
        if config.status.period_s > 0.0 { ((config.status.period_s / period).round() as u64).max(1) } else { u64::MAX };
    let watchdog_ticks = opts
        .notifier
        .and_then(|n| n.watchdog_usec())
        .map(|us| ((us as f64 * 1e-6 / 2.0 / period).floor() as u64).max(1));
    let grace_ticks = ((config.supervisor.hold_s + STOP_GRACE_S) / period).round() as u64;
    let mut jitter = JitterStats::default();
    let mut window = JitterStats::default();
    let log_clock = clock.log_clock();
    let mut deadline = clock.now_ns();
    let mut last_woke = deadline;
    let stall_ns = (config.supervisor.stall_ms * 1e6).round() as u64;
    let mut window_start = deadline;
    let mut overran = false;
    let mut stop_at: Option<u64> = None;
    let mut pings = 0u64;
    let mut tick = 0u64;
    let mut at_rest = false;
    let mut mode = None;
    if let Some(n) = opts.notifier {
        n.notify("READY=1");
    }
    loop {
        if opts.pace {
            clock.sleep_until(deadline);
        }
        let woke = clock.now_ns();
        let late =
            if opts.pace { woke.saturating_sub(deadline) } else { woke.saturating_sub(last_woke).abs_diff(period_ns) };
        // The same wall-clock monitor whoever sets the pace (the clock, or the boards' frames).
        let stalled = tick > 0 && woke.saturating_sub(last_woke) >= stall_ns;
        last_woke = woke;
        let mut inputs = TickInputs { overrun: overran, stalled, ..TickInputs::default() };
        if tick == 0 && config.control.balance_on_start {
            inputs.request = Some(Request::Balance);
        }
        if stop_at.is_none() && (opts.stop.load(Ordering::Relaxed) || max_ticks.is_some_and(|m| tick >= m)) {
            stop_at = Some(tick);
            inputs.request = Some(Request::Stop);
            if let Some(n) = opts.notifier {
                n.notify("STOPPING=1");
            }
        }
        let mut incoming = None;
        if inputs.request.is_none() {
            if let Some(c) = opts.services.as_deref_mut().and_then(Bridge::next_command) {
                inputs.request = c.request;
                inputs.target = c.target;
                inputs.ee = c.ee;
                incoming = Some(c.id);
            }
        }
        let mut record = core.tick(&inputs)?;
        if let Some(n) = opts.notifier {
            if mode != Some(record.mode) {
                mode = Some(record.mode);
                n.status(record.mode.name());
            }
        }
        let end = clock.now_ns();
        deadline = deadline.saturating_add(period_ns);
        if !opts.pace {
            deadline = end;
        }
        overran = opts.pace && end > deadline;
        record.wall_ns = woke;
        record.log_ns = log_clock.at_ns(woke);
        record.late_ns = late;
        record.compute_ns = end.saturating_sub(woke);
        jitter.record(late, overran);
        window.record(late, overran);
        if let Some(s) = sink.as_deref_mut() {
            s.push(&record);
        }
        if let Some(b) = opts.services.as_deref_mut() {
            if let Some(id) = incoming {
                b.reply(id, record.input_result);
            }
            b.publish(&record);
        }
        tick += 1;
        if let (Some(n), Some(every)) = (opts.notifier, watchdog_ticks) {
            if tick.is_multiple_of(every) && n.notify("WATCHDOG=1") {
                pings += 1;
            }
        }
        if tick.is_multiple_of(status_ticks) {
            if let Some(out) = opts.status.as_deref_mut() {
                let w = window.summary();
                let elapsed = end.saturating_sub(window_start) as f64 * 1e-9;
                let rate = if elapsed > 0.0 { w.ticks as f64 / elapsed } else { 0.0 };
                let c = core.supervisor().counts();
                let _ = writeln!(
                    out,
                    "ballbotd t={:7.2} s mode={:<10} rate={:6.1} Hz jitter mean={:6.1} us p99={:5.0} us max={:6.0} us overruns={} ball_error={:.3} m lost={} rejected={} overflow={}",
                    record.t + period,
                    record.mode.name(),
                    rate,
                    w.mean_us,
                    w.p99_us,
                    w.max_us,
                    jitter.summary().overruns,
                    record.ball_error(),
                    c.lost,
                    c.corrupt + c.replayed + c.out_of_window + c.unauthenticated + c.foreign,
                    c.overflow,
                );
            }
            window.reset();
            window_start = end;
        }
        if let Some(k) = stop_at {
            if core.supervisor().at_rest(&record.frame) {
                at_rest = true;
                break;
            }
            if tick.saturating_sub(k) > grace_ticks {
                break;
            }
        }
    }
    Ok(Summary {
        ticks: tick,
        mode: core.supervisor().mode(),
        at_rest,
        jitter: jitter.summary(),
        counts: *core.supervisor().counts(),
        log_dropped: sink.map_or(0, |s| s.dropped()),
        watchdog_pings: pings,
        drivers: Some(core.transport().drivers()).filter(|d| d.n > 0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::rt::SimClock;
    use crate::daemon::sim_core;

    /// The embedded config's daemon loop on the simulator for `seconds`, timed by `clock`.
    fn simulated_run(seconds: f64, clock: &mut impl crate::daemon::rt::Clock) -> Summary {
        let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        let mut core = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
        let stop = AtomicBool::new(false);
        let opts = LoopOptions {
            duration: Some(seconds),
            pace: true,
            stop: &stop,
            notifier: None,
            status: None,
            services: None,
        };
        run(&mut core, &config, clock, None, opts).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn the_same_loop_runs_on_simulated_time_and_stops_safely() {
        let s = simulated_run(2.0, &mut SimClock::default());
        // 1000 ticks, the stop at tick 1000, 500 ticks (1 s) holding station, the legs commanded
        // at tick 1500 and read down at tick 1501.
        assert_eq!((s.ticks, s.mode, s.at_rest), (1502, Mode::SafeStop, true));
        assert_eq!(s.exit_code(), exit_code::STOPPED);
        assert_eq!((s.jitter.overruns, s.jitter.max_us), (0, 0.0), "simulated time is never late");
        assert_eq!(s, simulated_run(2.0, &mut SimClock::default()), "deterministic");
    }

    /// Simulated time that stalls `stall_ns` once, before tick `at`.
    struct StallingClock {
        clock: SimClock,
        ticks: u64,
        at: u64,
        stall_ns: u64,
    }

    impl crate::daemon::rt::Clock for StallingClock {
        fn now_ns(&self) -> u64 {
            self.clock.now_ns()
        }
        fn log_clock(&self) -> ballbot_io::LogClock {
            self.clock.log_clock()
        }
        fn sleep_until(&mut self, deadline_ns: u64) {
            self.ticks += 1;
            let extra = if self.ticks == self.at { self.stall_ns } else { 0 };
            self.clock.sleep_until(deadline_ns + extra);
        }
    }

    #[test]
    fn a_stall_on_the_wall_clock_is_a_safe_stop_and_a_shorter_one_is_not() {
        let go = |stall_ms: f64| {
            let mut clock =
                StallingClock { clock: SimClock::default(), ticks: 0, at: 1000, stall_ns: (stall_ms * 1e6) as u64 };
            simulated_run(3.0, &mut clock).counts.stalls
        };
        assert_eq!(go(300.0), 1, "the 300 ms stall");
        // The tick's own 2 ms period comes on top of the stall.
        let bound = Config::embedded().map(|c| c.supervisor.stall_ms).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(go(bound - 4.0), 0, "a stall inside the bound");
    }

    #[test]
    fn a_run_that_ends_in_e_stop_or_without_the_legs_down_exits_non_zero() {
        let s = simulated_run(0.1, &mut SimClock::default());
        assert_eq!(s.exit_code(), exit_code::STOPPED, "{s:?}");
        let up = Summary { mode: Mode::SafeStop, at_rest: false, ..s.clone() };
        assert_eq!(up.exit_code(), exit_code::LEGS_NOT_DOWN);
        for at_rest in [true, false] {
            assert_eq!(Summary { mode: Mode::EStop, at_rest, ..s.clone() }.exit_code(), exit_code::ESTOP);
        }
    }
}
