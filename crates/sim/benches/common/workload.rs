//! The workload of the step bench and of `examples/step_cost.rs`: the robot leaning, the
//! arms swinging under a joint PD on the noisy encoders, reset when it falls.

use std::hint::black_box;

use ballbot_sim::plant::{ARM0, LEAN_X, LEAN_Y};
use ballbot_sim::{Integrator, Sim, SimConfig, Variant};

/// The robot of `variant` leaning, its arms swinging.
pub fn sim(variant: Variant, integrator: Integrator) -> Sim {
    let mut cfg = SimConfig::new(variant);
    cfg.integrator = integrator;
    let mut sim = Sim::new(cfg).unwrap_or_else(|e| panic!("{e}"));
    let n = sim.nv();
    let mut q = vec![0.0; n];
    let mut v = vec![0.0; n];
    q[LEAN_X] = 0.05;
    q[LEAN_Y] = -0.02;
    for i in ARM0..n {
        q[i] = 0.3 * ((i as f64) * 0.7).sin();
        v[i] = 0.5 * ((i as f64) * 1.3).cos();
    }
    sim.reset(Some(&q), Some(&v)).unwrap_or_else(|e| panic!("{e}"));
    sim
}

/// One control tick: read the sensors, a joint PD on the arms, step; the lean after it.
#[inline]
pub fn tick(sim: &mut Sim, u: &mut [f64]) -> f64 {
    if sim.state().fell {
        sim.reset(None, None).unwrap_or_else(|e| panic!("{e}"));
    }
    let s = *sim.sensors();
    for (x, p) in u.iter_mut().skip(3).zip(s.arm_position.iter()) {
        *x = -20.0 * p;
    }
    let state = sim.step(black_box(u)).unwrap_or_else(|e| panic!("{e}"));
    state.q[LEAN_X]
}
