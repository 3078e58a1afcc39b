//! One full 500 Hz control tick (SPEC.md §8: <= 20 us median, <= 50 us p99.9; issue #4:
//! <= 10 us median): `Executive::step` over the scenario stack — read, ball odometry, payload
//! estimate from the joint torques, COM-lean with the estimated payload, balancing cascade with
//! lean-rate feedback, arm joint control on every second tick (amortised), write — fed by a
//! replay of sensor frames recorded from the simulator with the arms raised under a payload.
//!
//! Criterion gives the amortised median; after it, the latency of single ticks (arm ticks and
//! balance-only ticks apart) is timed one by one and its percentiles printed.
//! Run: `cargo bench --bench tick -- --warm-up-time 1 --measurement-time 3`.

#[path = "../tests/common/tick.rs"]
mod tick;

use std::hint::black_box;
use std::time::Instant;

use ballbot_sim::Variant;
use criterion::{criterion_group, Criterion};

const VARIANTS: [(&str, Variant); 2] = [("7dof", Variant::SevenDof), ("2dof", Variant::TwoDof)];

fn bench_tick(c: &mut Criterion) {
    let mut group = c.benchmark_group("control tick");
    for (name, variant) in VARIANTS {
        let mut exec = tick::replayed(variant, 2.0, 500);
        group.bench_function(name, |b| b.iter(|| black_box(exec.step().map(|t| t.command.drive[0]))));
    }
    group.finish();
}

criterion_group!(benches, bench_tick);

/// Percentile `p` (0..1) of sorted samples.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// Time `n` single ticks and print the percentiles of arm ticks and balance-only ticks.
fn latency(n: usize) {
    for (name, variant) in VARIANTS {
        let mut exec = tick::replayed(variant, 2.0, 500);
        let (mut arm, mut other) = (Vec::with_capacity(n / 2), Vec::with_capacity(n / 2));
        for _ in 0..n {
            let start = Instant::now();
            let tick = black_box(exec.step());
            let us = start.elapsed().as_secs_f64() * 1e6;
            match tick {
                Ok(t) if t.arms_ran => arm.push(us),
                Ok(_) => other.push(us),
                Err(e) => panic!("{name}: {e}"),
            }
        }
        let mut all: Vec<f64> = arm.iter().chain(other.iter()).copied().collect();
        for (label, samples) in [("all ticks", &mut all), ("arm ticks", &mut arm), ("balance-only ticks", &mut other)] {
            samples.sort_by(f64::total_cmp);
            println!(
                "control tick {name} {label:<18} ({} ticks): p50 {:6.2} us  p99 {:6.2} us  p99.9 {:6.2} us  max {:7.2} us",
                samples.len(),
                percentile(samples, 0.5),
                percentile(samples, 0.99),
                percentile(samples, 0.999),
                samples.last().copied().unwrap_or(f64::NAN)
            );
        }
    }
}

fn main() {
    benches();
    // Only when benchmarking (`cargo test --benches` runs each bench once as a smoke test).
    if std::env::args().any(|a| a == "--bench") {
        latency(200_000);
    }
    Criterion::default().configure_from_args().final_summary();
}
