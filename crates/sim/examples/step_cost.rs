//! A fixed number of simulator steps of the bench's workload (`benches/step.rs`: the 7-DOF
//! robot leaning, arms swinging under a joint PD on the noisy encoders, default sensors,
//! friction and lag), for a repeatable cost per step under callgrind, which counts
//! instructions and is not disturbed by other load on the machine:
//!
//! ```text
//! cargo build -p ballbot-sim --release --example step_cost
//! valgrind --tool=callgrind --toggle-collect='step_cost::run' target/release/examples/step_cost rk4 20000
//! ```
//!
//! Arguments: the integrator (`rk4` or `euler`), the number of steps, and `legs` to run with
//! the legs deployed (the base locked: the ABA with locked joints).
//! With `--toggle-collect='step_cost::run'` callgrind counts only the steps (and the resets
//! after falls, about one step per thousand): the total divided by the step count is the
//! cost of one step.

use ballbot_sim::{Integrator, Sim, Variant};

#[path = "../benches/common/workload.rs"]
mod workload;
use workload::{sim, tick};

/// `steps` control ticks as the bench does them: read the sensors, a joint PD, step.
#[inline(never)]
fn run(sim: &mut Sim, steps: usize, legs: bool) -> f64 {
    let mut u = vec![0.0; sim.nu()];
    let mut acc = 0.0;
    for _ in 0..steps {
        if legs && !sim.state().legs_deployed {
            sim.deploy_legs();
        }
        acc += tick(sim, &mut u);
    }
    acc
}

fn main() {
    let mut args = std::env::args().skip(1);
    let integrator = match args.next().as_deref() {
        None | Some("rk4") => Integrator::Rk4,
        Some("euler") => Integrator::SemiImplicitEuler,
        Some(other) => panic!("unknown integrator {other} (rk4, euler)"),
    };
    let steps: usize = args.next().map(|s| s.parse().unwrap_or_else(|e| panic!("steps: {e}"))).unwrap_or(20_000);
    let legs = match args.next().as_deref() {
        None => false,
        Some("legs") => true,
        Some(other) => panic!("unknown option {other} (legs)"),
    };
    let mut s = sim(Variant::SevenDof, integrator);
    let checksum = run(&mut s, steps, legs);
    println!("{integrator:?}, legs {legs}: {steps} steps (checksum {checksum:.6e})");
}
