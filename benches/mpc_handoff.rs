//! The hand-off between the MPC thread and the 500 Hz loop (issue #7 item 2): one fixed-size
//! `PlanSlice` (horizon 10, 19 coordinates: 3.5 KB) pushed into the preallocated rtrb ring
//! and popped on the other side, as `MpcThread` does once per 0.1 s knot; and the request
//! the control loop sends the other way.
//! Run: `cargo bench --bench mpc_handoff -- --warm-up-time 1 --measurement-time 3`.

use std::hint::black_box;

use ballbot::daemon::wholebody::{PlanSlice, StepRequest, MAX_KNOTS};
use ballbot_model::ballbot::MAX_NV;
use criterion::{criterion_group, criterion_main, Criterion};

fn bench_handoff(c: &mut Criterion) {
    let mut group = c.benchmark_group("mpc hand-off");
    let slice = PlanSlice {
        knot: 3,
        len: MAX_KNOTS,
        q: [[0.1; MAX_NV]; MAX_KNOTS],
        v: [[0.2; MAX_NV]; MAX_KNOTS],
        lean: [[0.01; 2]; MAX_KNOTS],
        failed: false,
        solve_ns: 7_000_000,
    };
    let (mut tx, mut rx) = rtrb::RingBuffer::<PlanSlice>::new(4);
    group.bench_function("plan push + pop", |b| {
        b.iter(|| {
            let _ = tx.push(black_box(slice));
            black_box(rx.pop().map(|s| s.q[2][7]))
        })
    });
    let req = StepRequest { knot: 3, arm_q: [0.3; 14] };
    let (mut rtx, mut rrx) = rtrb::RingBuffer::<StepRequest>::new(4);
    group.bench_function("request push + pop", |b| {
        b.iter(|| {
            let _ = rtx.push(black_box(req));
            black_box(rrx.pop().map(|r| r.knot))
        })
    });
    group.finish();
}

criterion_group!(benches, bench_handoff);
criterion_main!(benches);
