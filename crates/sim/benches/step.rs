//! One simulator step (dynamics, actuators, sensors), the cost the real-time factor follows
//! from: `1 ms / time per step` at the default `dt` of 1 ms.
//!
//! Run: `cargo bench -p ballbot-sim --bench step -- --warm-up-time 1 --measurement-time 3`.
//!
//! - `step/7dof_rk4`: the default configuration (RK4, noise, friction, lag, latency).
//! - `step/7dof_semi_implicit_euler`: the same with one dynamics evaluation a step.
//! - `step/7dof_rk4_legs_deployed`: the base locked (legs down): the ABA with the locked
//!   joints held (`Model::aba_locked`).
//!
//! Under load from other processes these figures move by tens of percent; the instruction
//! count per step under callgrind (`examples/step_cost.rs`) is the repeatable measure.
//! - `step/2dof_rk4`: the robot of chapter 3.
//!
//! The robot starts leaning with the arms swinging under a joint PD on the noisy encoders;
//! when it falls (about 1 s in) it is reset, so every measured step is a live one (the reset
//! costs about one step per thousand).

use std::hint::black_box;

use ballbot_sim::{Integrator, Variant};
use criterion::{criterion_group, criterion_main, Criterion};

#[path = "common/workload.rs"]
mod workload;
use workload::{sim, tick};

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("step");
    let cases: [(&str, Variant, Integrator, bool); 4] = [
        ("7dof_rk4", Variant::SevenDof, Integrator::Rk4, false),
        ("7dof_semi_implicit_euler", Variant::SevenDof, Integrator::SemiImplicitEuler, false),
        ("7dof_rk4_legs_deployed", Variant::SevenDof, Integrator::Rk4, true),
        ("2dof_rk4", Variant::TwoDof, Integrator::Rk4, false),
    ];
    for (name, variant, integrator, legs) in cases {
        let mut s = sim(variant, integrator);
        if legs {
            s.deploy_legs();
        }
        let mut u = vec![0.0; s.nu()];
        group.bench_function(name, |b| {
            b.iter(|| {
                black_box(tick(&mut s, &mut u));
                if legs && !s.state().legs_deployed {
                    s.deploy_legs();
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
