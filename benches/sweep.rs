//! Sweep throughput (issue 17: on 2 cores at least 1.8x that of one core): the same 16 rows of a
//! shortened lift-10kg-2dof (4 s simulated each) run by the local backend on 1 thread and on 2
//! threads, every iteration from an empty journal, so that every row runs.
//!
//! Criterion reports the rows per second of both. After it, the two are timed again in
//! alternation (so that a neighbour's load falls on both alike) and the median rows per second,
//! the 2-thread/1-thread ratio, the CPU time per wall-clock second and the context switches per
//! row are printed. A ratio short of 2 with under 2 CPU-seconds per second is either the threads
//! waiting on each other (voluntary switches: a lock) or the process not getting the second core
//! from a busy machine (involuntary switches: preempted).
//! Run: `cargo bench --bench sweep`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use ballbot::scenario::sweep::{journal_path, run_local, Axis, Sweep};
use criterion::{criterion_group, Criterion, Throughput};

const ROWS: u64 = 16;

fn sweep() -> Sweep {
    let axis = Axis::parse("plant_body_mass_scale=0.9,0.95,1.05,1.1").unwrap_or_else(|e| panic!("{e}"));
    Sweep {
        scenario: "lift-10kg-2dof".into(),
        fixed: vec!["duration_s=4".into(), "lift_start_s=1".into(), "settle_s=1".into()],
        axes: vec![axis],
        random: None,
        seeds: ROWS / 4,
    }
}

fn table() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ballbot-bench-sweep-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir.join("sweep.csv")
}

/// Every row of the sweep, from an empty journal, on `jobs` threads.
fn run_all(s: &Sweep, out: &Path, jobs: usize) {
    let _ = std::fs::remove_file(journal_path(out));
    let rows = run_local(s, out, jobs, &|_, _| {}).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rows.len() as u64, ROWS);
}

fn bench_sweep(c: &mut Criterion) {
    let (s, out) = (sweep(), table());
    let mut group = c.benchmark_group(format!("sweep {ROWS} rows"));
    group.sample_size(10).throughput(Throughput::Elements(ROWS));
    for jobs in [1, 2] {
        group.bench_function(format!("jobs={jobs}"), |b| b.iter(|| run_all(&s, &out, jobs)));
    }
    group.finish();
}

criterion_group!(benches, bench_sweep);

/// This process so far, all threads: CPU seconds, voluntary and involuntary context switches.
fn usage() -> [f64; 3] {
    // SAFETY: an all-zero rusage is a valid value for getrusage to overwrite.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `ru` is a valid rusage to write; RUSAGE_SELF always exists.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    [tv(ru.ru_utime) + tv(ru.ru_stime), ru.ru_nvcsw as f64, ru.ru_nivcsw as f64]
}

/// `rounds` alternating timings of 1 and 2 threads: the median rows per second of each, their
/// ratio, the CPU-seconds per second each got, and its CPU time and context switches per row.
fn speedup(rounds: usize) {
    let (s, out) = (sweep(), table());
    let mut runs = [Vec::new(), Vec::new()];
    for _ in 0..rounds {
        for (k, jobs) in [1, 2].into_iter().enumerate() {
            let (wall, before) = (Instant::now(), usage());
            run_all(&s, &out, jobs);
            let secs = wall.elapsed().as_secs_f64();
            let after = usage();
            let per_row = |i: usize| (after[i] - before[i]) / ROWS as f64;
            runs[k].push([ROWS as f64 / secs, (after[0] - before[0]) / secs, per_row(0) * 1e3, per_row(1), per_row(2)]);
        }
    }
    let median = |k: usize, i: usize| {
        let mut v: Vec<f64> = runs[k].iter().map(|r| r[i]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (k, jobs) in [1, 2].into_iter().enumerate() {
        println!(
            "sweep throughput, {jobs} thread(s): {:.2} rows/s, {:.2} CPU-s/s, {:.1} CPU-ms per row, {:.1} voluntary \
             and {:.1} involuntary context switches per row (medians of {rounds} rounds of {ROWS} rows)",
            median(k, 0),
            median(k, 1),
            median(k, 2),
            median(k, 3),
            median(k, 4)
        );
    }
    println!("sweep throughput ratio, 2 threads / 1 thread: {:.2}", median(1, 0) / median(0, 0));
}

fn main() {
    benches();
    // Only when benchmarking (`cargo test --benches` runs each bench once as a smoke test).
    if std::env::args().any(|a| a == "--bench") {
        speedup(7);
    }
    Criterion::default().configure_from_args().final_summary();
}
