//! The whole 500 Hz control tick with both arms in floating-base task-space impedance and both
//! observers (SPEC.md §8: <= 20 us median, <= 50 us p99.9): ball odometry, rigid-body terms of
//! the 19-DOF model, the per-arm and floating-base residual observers, both hand wrenches, the
//! balancing cascade with COM-lean, and (every tick here, the worst case; the executive runs it
//! every second tick) both arms' task-space laws.
//!
//! Run: `cargo bench --bench taskspace_tick -- --warm-up-time 1 --measurement-time 3`.
//! `tick/taskspace_amortised_arms_at_250_hz` is the executive's schedule (arms every second
//! tick).
//! Besides criterion's estimate, `tick/percentiles` prints the median, p99 and p99.9 of
//! individually timed ticks (criterion reports no tail percentiles), on the wall clock and in
//! the thread's CPU time (which leaves out what the OS takes), once with normal
//! scheduling and once on a thread set up as the daemon's control thread (SCHED_FIFO 80,
//! mlockall, pinned to CPU 1; what the OS refuses is printed).
//!
//! The sensor frames are recorded first from a closed-loop run on the simulator (sensor noise
//! on, the robot balancing with both hands held), then replayed into the stack.

use std::hint::black_box;
use std::time::Instant;

use ballbot::config::RealtimeConfig;
use ballbot::daemon::rt::apply_realtime;
use ballbot::executive::{ControlStack, Executive, Schedule};
use ballbot_arms::{Arm, TaskSpaceConfig};
use ballbot_control::stack::{BallbotStack, StackConfig};
use ballbot_control::taskspace::{effort, reach, ArmMode, TaskSpaceArms, TaskSpaceArmsConfig};
use ballbot_io::{ActuatorCommand, SensorFrame};
use ballbot_model::Model;
use ballbot_sim::SimTransport;
use ballbot_sim::{Sim, SimConfig, Variant};
use criterion::{criterion_group, criterion_main, Criterion};

fn stack() -> BallbotStack {
    let model = Model::from_urdf_str(Variant::SevenDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
    let mut stack = BallbotStack::new(StackConfig::new(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"));
    let mut c = TaskSpaceArmsConfig::new(0.002);
    for (slot, arm) in c.controllers.iter_mut().zip(Arm::BOTH) {
        let r = reach(&model, arm).unwrap_or_else(|e| panic!("{e}"));
        *slot = Some(TaskSpaceConfig::table_5_2(arm, effort(&model, arm), r));
    }
    stack.set_task_space(TaskSpaceArms::new(&model, c).unwrap_or_else(|e| panic!("{e}")));
    stack
}

/// Frames of a 2 s closed-loop run, the stack left in task mode on both arms.
fn recorded() -> (BallbotStack, Vec<SensorFrame>) {
    let sim = Sim::new(SimConfig::new(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"));
    let transport = SimTransport::new(sim, 0.002).unwrap_or_else(|e| panic!("{e}"));
    let mut exec = Executive::new(transport, stack(), Schedule::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut frames = Vec::with_capacity(1000);
    for k in 0..1000 {
        if k == 10 {
            let ts = exec.stack_mut().task_space_mut().unwrap_or_else(|| panic!("task space"));
            for arm in Arm::BOTH {
                ts.set_mode(arm, ArmMode::Task, 0.02).unwrap_or_else(|e| panic!("{e}"));
            }
        }
        let tick = exec.step().unwrap_or_else(|e| panic!("{e}"));
        frames.push(tick.frame);
    }
    let (_, stack) = exec.parts_mut();
    let stack = std::mem::replace(stack, self::stack());
    (stack, frames)
}

#[inline]
fn tick(stack: &mut BallbotStack, frame: &SensorFrame, t: f64, command: &mut ActuatorCommand) {
    stack.estimate(frame, t);
    let schedule = Schedule::default();
    stack.balance(t, schedule.period, command);
    stack.arms(t, schedule.arm_period(), command);
}

fn bench_tick(c: &mut Criterion) {
    let (mut stack, frames) = recorded();
    let mut command = ActuatorCommand::default();
    let mut k = 0usize;
    c.bench_function("tick/taskspace_both_arms_both_observers", |b| {
        b.iter(|| {
            let f = &frames[k % frames.len()];
            tick(&mut stack, black_box(f), f.t, &mut command);
            k += 1;
            black_box(command.arm[0]);
        })
    });
    // As the executive schedules it: the arms every second tick (250 Hz).
    let schedule = Schedule::default();
    let mut k2 = 0usize;
    c.bench_function("tick/taskspace_amortised_arms_at_250_hz", |b| {
        b.iter(|| {
            let f = &frames[k2 % frames.len()];
            stack.estimate(black_box(f), f.t);
            stack.balance(f.t, schedule.period, &mut command);
            if (k2 as u64).is_multiple_of(schedule.arm_divider) {
                stack.arms(f.t, schedule.arm_period(), &mut command);
            }
            k2 += 1;
            black_box(command.arm[0]);
        })
    });
    // Tail percentiles of individually timed ticks (arms every tick): with normal scheduling,
    // then as the daemon runs the tick (SCHED_FIFO 80, memory locked, pinned to CPU 1) where
    // the OS grants it.
    // Beside each, the machine's own tail: a fixed arithmetic chain as long as the median tick,
    // timed the same way. Its work never varies, so its tail is what the machine adds.
    let mut timed_tick = |i: usize| {
        let f = &frames[i % frames.len()];
        tick(&mut stack, black_box(f), f.t, &mut command);
    };
    let chain = chain_length_like(&mut timed_tick);
    println!("tick/percentiles normal: {}", percentiles(&mut timed_tick));
    println!(
        "tick/percentiles normal, fixed arithmetic chain ({chain} steps): {}",
        percentiles(&mut |_| fixed_chain(chain))
    );
    let rt = RealtimeConfig { priority: 80, lock_memory: true, cpus: vec![1] };
    let line = std::thread::scope(|s| {
        s.spawn(|| {
            let grant = apply_realtime(&rt);
            let what =
                format!("fifo {:?}, locked {}, pinned {:?}", grant.fifo_priority, grant.memory_locked, grant.pinned);
            let refusals = grant.refusals.iter().map(|r| format!("; {r}")).collect::<String>();
            let ticks = percentiles(&mut timed_tick);
            let control = percentiles(&mut |_| fixed_chain(chain));
            format!("{ticks} ({what}{refusals})\ntick/percentiles realtime, fixed arithmetic chain: {control}")
        })
        .join()
        .unwrap_or_else(|_| "the real-time thread panicked".into())
    });
    println!("tick/percentiles realtime: {line}");
}

/// A dependent chain of `n` multiply-adds: the same work every call.
fn fixed_chain(n: u64) {
    let mut x = black_box(1.0f64);
    for _ in 0..n {
        x = x.mul_add(black_box(0.999_999_9), 1e-9);
    }
    black_box(x);
}

/// The chain length whose time matches the median of `tick`'s.
fn chain_length_like(tick: &mut dyn FnMut(usize)) -> u64 {
    let median = |f: &mut dyn FnMut(usize)| {
        let mut t: Vec<f64> = (0..2001)
            .map(|i| {
                let start = Instant::now();
                f(i);
                start.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[1000]
    };
    let tick_s = median(tick);
    let probe = 10_000;
    let chain_s = median(&mut |_| fixed_chain(probe));
    ((tick_s / chain_s.max(1e-12)) * probe as f64).round().max(1.0) as u64
}

/// This thread's CPU time (ns): what the tick itself spent, without the time the OS gave the
/// CPU to something else.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0;
    if ok {
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    } else {
        0
    }
}

/// Median, p99, p99.9 and max of 20 000 individually timed calls of `work` (ticks), on the
/// wall clock and in the thread's CPU time.
fn percentiles(work: &mut dyn FnMut(usize)) -> String {
    let n = 20_000;
    let mut wall = Vec::with_capacity(n);
    let mut cpu = Vec::with_capacity(n);
    for i in 0..n {
        let c0 = thread_cpu_ns();
        let start = Instant::now();
        work(i);
        wall.push(start.elapsed().as_secs_f64() * 1e6);
        cpu.push(thread_cpu_ns().saturating_sub(c0) as f64 * 1e-3);
    }
    let line = |times: &mut [f64]| {
        times.sort_by(f64::total_cmp);
        let pct = |p: f64| times[((p * n as f64) as usize).min(n - 1)];
        format!(
            "median {:.2} us, p99 {:.2} us, p99.9 {:.2} us, max {:.2} us",
            pct(0.5),
            pct(0.99),
            pct(0.999),
            times[n - 1]
        )
    };
    format!("wall clock {}; thread CPU time {} ({n} ticks)", line(&mut wall), line(&mut cpu))
}

criterion_group!(benches, bench_tick);
criterion_main!(benches);
