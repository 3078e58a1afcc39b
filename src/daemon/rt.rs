//! Real-time mode of the executive: a clock abstraction (simulated time for tests, the
//! monotonic clock with absolute-deadline sleeps for the robot), the OS real-time setup
//! (SCHED_FIFO, mlockall, CPU affinity; refused -> said once, runs on), and period-jitter
//! statistics.

use crate::config::RealtimeConfig;

/// Time source of the loop (ns since the clock's start).
pub trait Clock {
    fn now_ns(&self) -> u64;
    /// The log time of `now_ns() == 0`: the realtime clock at the start (simulated time: the
    /// reproducible start, `LogClock::reproducible`).
    fn log_clock(&self) -> ballbot_io::LogClock;
    /// Sleep until `deadline_ns` (absolute); returns at once if it has passed.
    fn sleep_until(&mut self, deadline_ns: u64);
}

/// Simulated time: sleeping jumps to the deadline, so runs are as fast as the CPU allows and
/// bit-identical (the default for tests and scenarios).
#[derive(Clone, Copy, Debug, Default)]
pub struct SimClock {
    now: u64,
}

impl Clock for SimClock {
    fn now_ns(&self) -> u64 {
        self.now
    }
    fn log_clock(&self) -> ballbot_io::LogClock {
        ballbot_io::LogClock::reproducible()
    }
    fn sleep_until(&mut self, deadline_ns: u64) {
        self.now = self.now.max(deadline_ns);
    }
}

/// CLOCK_MONOTONIC with `clock_nanosleep(TIMER_ABSTIME)`: deadlines do not drift with the
/// time the loop takes.
#[derive(Clone, Copy, Debug)]
pub struct MonotonicClock {
    origin: u64,
    log: ballbot_io::LogClock,
}

fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: `ts` is a valid timespec to write; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64).saturating_mul(1_000_000_000).saturating_add(ts.tv_nsec as u64)
}

impl MonotonicClock {
    pub fn start() -> MonotonicClock {
        MonotonicClock { origin: monotonic_ns(), log: ballbot_io::LogClock::wall() }
    }
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns().saturating_sub(self.origin)
    }
    fn log_clock(&self) -> ballbot_io::LogClock {
        self.log
    }
    fn sleep_until(&mut self, deadline_ns: u64) {
        let abs = self.origin.saturating_add(deadline_ns);
        let ts = libc::timespec {
            tv_sec: (abs / 1_000_000_000) as libc::time_t,
            tv_nsec: (abs % 1_000_000_000) as libc::c_long,
        };
        // EINTR (a signal) returns early: sleep again to the same absolute deadline.
        loop {
            // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
            let r =
                unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, libc::TIMER_ABSTIME, &ts, std::ptr::null_mut()) };
            if r != libc::EINTR {
                break;
            }
        }
    }
}

/// What the OS granted of the real-time setup; each refusal is one line to say once.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RealtimeGrant {
    pub fifo_priority: Option<u32>,
    pub memory_locked: bool,
    pub pinned: Vec<usize>,
    pub refusals: Vec<String>,
}

/// Apply the real-time setup to the calling thread (the control thread).
pub fn apply_realtime(config: &RealtimeConfig) -> RealtimeGrant {
    let mut g = RealtimeGrant::default();
    let errno = || std::io::Error::last_os_error();
    if config.priority > 0 {
        let param = libc::sched_param { sched_priority: config.priority as libc::c_int };
        // SAFETY: pid 0 is the calling thread; `param` is valid.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            g.fifo_priority = Some(config.priority);
        } else {
            g.refusals.push(format!(
                "SCHED_FIFO priority {} refused ({}): running with normal scheduling",
                config.priority,
                errno()
            ));
        }
    }
    if config.lock_memory {
        // SAFETY: plain flags.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            g.memory_locked = true;
        } else {
            g.refusals.push(format!("mlockall refused ({}): memory not locked", errno()));
        }
    }
    if !config.cpus.is_empty() {
        // SAFETY: cpu_set_t is plain data; CPU_SET stays within it (indices are validated
        // against CPU_SETSIZE by the config).
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in &config.cpus {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r == 0 {
            g.pinned = config.cpus.clone();
        } else {
            g.refusals.push(format!("CPU affinity {:?} refused ({}): not pinned", config.cpus, errno()));
        }
    }
    g
}

/// Normal scheduling, and every CPU but `control_cpus` (all if that leaves none), for the
/// calling thread: a thread inherits the SCHED_FIFO class and the pinning of the control
/// thread that spawned it, and a 10-20 ms solve at the control thread's priority on its CPU
/// would hold the 500 Hz loop off. Lowering the class and widening the affinity to online
/// CPUs are always permitted.
pub fn leave_realtime(control_cpus: &[usize]) {
    // SAFETY: pid 0 is the calling thread; `param` and `set` are valid plain data, and every
    // CPU_SET index is below CPU_SETSIZE.
    unsafe {
        let param = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
        let online = usize::try_from(libc::sysconf(libc::_SC_NPROCESSORS_ONLN))
            .unwrap_or(1)
            .clamp(1, libc::CPU_SETSIZE as usize);
        let spare = (0..online).any(|c| !control_cpus.contains(&c));
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in (0..online).filter(|c| !spare || !control_cpus.contains(c)) {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// Bins of the lateness histogram (1 us wide, up to 20 ms; the last collects the rest).
const BINS: usize = 20_000;

/// Period jitter: how late each tick started after its absolute deadline. Fixed storage.
#[derive(Clone, Debug)]
pub struct JitterStats {
    count: u64,
    overruns: u64,
    sum_ns: f64,
    max_ns: u64,
    histogram: Box<[u32; BINS]>,
}

impl Default for JitterStats {
    fn default() -> Self {
        JitterStats { count: 0, overruns: 0, sum_ns: 0.0, max_ns: 0, histogram: Box::new([0; BINS]) }
    }
}

/// A summary of [`JitterStats`] (us).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JitterSummary {
    pub ticks: u64,
    pub overruns: u64,
    pub mean_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
}

impl JitterStats {
    /// One tick woke `late_ns` after its deadline; `overrun`: it ended past the next one.
    pub fn record(&mut self, late_ns: u64, overrun: bool) {
        self.count += 1;
        self.overruns += u64::from(overrun);
        self.sum_ns += late_ns as f64;
        self.max_ns = self.max_ns.max(late_ns);
        let bin = ((late_ns / 1000) as usize).min(BINS - 1);
        if let Some(b) = self.histogram.get_mut(bin) {
            *b = b.saturating_add(1);
        }
    }

    pub fn summary(&self) -> JitterSummary {
        let target = (self.count as f64 * 0.99).ceil() as u64;
        let mut seen = 0u64;
        let mut p99 = 0.0;
        for (i, &n) in self.histogram.iter().enumerate() {
            seen += u64::from(n);
            if seen >= target && n > 0 {
                p99 = (i + 1) as f64;
                break;
            }
        }
        JitterSummary {
            ticks: self.count,
            overruns: self.overruns,
            mean_us: if self.count > 0 { self.sum_ns / self.count as f64 / 1000.0 } else { 0.0 },
            p99_us: p99,
            max_us: self.max_ns as f64 / 1000.0,
        }
    }

    pub fn reset(&mut self) {
        self.count = 0;
        self.overruns = 0;
        self.sum_ns = 0.0;
        self.max_ns = 0;
        self.histogram.fill(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sim_clock_jumps_to_deadlines() {
        let mut c = SimClock::default();
        c.sleep_until(2_000_000);
        assert_eq!(c.now_ns(), 2_000_000);
        c.sleep_until(1_000_000);
        assert_eq!(c.now_ns(), 2_000_000);
    }

    #[test]
    fn monotonic_sleeps_reach_their_absolute_deadline() {
        let mut c = MonotonicClock::start();
        for k in 1..=20u64 {
            let deadline = k * 2_000_000;
            c.sleep_until(deadline);
            assert!(c.now_ns() >= deadline);
        }
    }

    #[test]
    fn jitter_percentiles_come_from_the_histogram() {
        let mut j = JitterStats::default();
        for k in 0..1000u64 {
            j.record(if k < 990 { 3_500 } else { 50_000 }, k == 999);
        }
        let s = j.summary();
        assert_eq!((s.ticks, s.overruns), (1000, 1));
        assert_eq!(s.p99_us, 4.0);
        assert_eq!(s.max_us, 50.0);
        j.reset();
        assert_eq!(j.summary().ticks, 0);
    }

    #[test]
    fn refused_realtime_is_reported_not_fatal() {
        let g = apply_realtime(&RealtimeConfig { priority: 0, lock_memory: false, cpus: vec![] });
        assert_eq!(g, RealtimeGrant::default());
        let g = apply_realtime(&RealtimeConfig { priority: 0, lock_memory: false, cpus: vec![0] });
        assert!(g.pinned == vec![0] || g.refusals.len() == 1);
    }
}
