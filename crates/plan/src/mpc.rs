//! The MPC of 6.3.2: the NLP of 6.3.1 on a short horizon (N <= 10) without the terminal
//! momentum constraint, anchored to the offline plan by a tracking term, warm-started from
//! the shifted offline plan and then from its own shifted last solution, and solved as a
//! real-time iteration (one QP and its line search per step). A failed step keeps the last
//! valid solution and says so; the caller raises the event. Every buffer of a step is sized
//! at construction: after the first step (clarabel's setup) a step allocates nothing, valid
//! or failed, clarabel's solve included (`tests/mpc_no_alloc.rs`, `vendor/clarabel/PATCHED.md`).

use std::time::Instant;

use ballbot_model::Model;

use crate::error::PlanError;
use crate::nlp::WholeBody;
use crate::planner::{model_with_payloads, Plan};
use crate::sqp::{Problem, Profile, Sqp, SqpSettings};
use crate::task::Task;

/// Largest MPC horizon (6.3.2).
pub const MAX_HORIZON: usize = 10;
/// Lean range of the MPC (rad), below the simulator's fall angle.
pub const MPC_LEAN_RAD: f64 = 0.3;
/// QP tolerance of the real-time iteration: one QP about a shifted guess needs no tighter
/// (measured, N = 10: 9.4 interior-point iterations a step, at most 12, at clarabel's 1e-7;
/// 8.2, at most 9, at 1e-5; from 1e-5 to 1e-4, 60 steps along the wb-dual-ee plan take 12%
/// fewer instructions and along wb-far-ee 9% (callgrind), and the five wb scenarios end
/// within 1e-4 m of their 1e-5 final errors).
pub const MPC_QP_TOLERANCE: f64 = 1e-4;

/// MPC settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcConfig {
    pub horizon: usize,
    /// Weight of the offline-plan tracking term on every coordinate.
    pub tracking_weight: f64,
    /// SQP iterations per step (1: real-time iteration).
    pub iterations: usize,
}

impl Default for MpcConfig {
    fn default() -> Self {
        MpcConfig { horizon: MAX_HORIZON, tracking_weight: 100.0, iterations: 1 }
    }
}

/// One MPC step's result: the planned configurations and velocities of knots 1..N (or the
/// last valid ones) and how the step went. Its storage is sized when the MPC is built and
/// rewritten by every step.
#[derive(Clone, Debug)]
pub struct MpcStep {
    /// Knots 1..N, concatenated (`nv` values each).
    q: Vec<f64>,
    v: Vec<f64>,
    nv: usize,
    /// Solve time of this step (s).
    pub solve_s: f64,
    /// KKT residuals of the step's solution (violation of the balance equalities, stationarity).
    pub violation: f64,
    pub stationarity: f64,
    /// Where the step's time went.
    pub profile: Profile,
    /// The step failed and the previous solution (shifted) is returned.
    pub failed: Option<PlanError>,
}

impl MpcStep {
    fn new(n: usize, nv: usize) -> MpcStep {
        MpcStep {
            q: vec![0.0; n * nv],
            v: vec![0.0; n * nv],
            nv,
            solve_s: 0.0,
            violation: f64::NAN,
            stationarity: f64::NAN,
            profile: Profile::default(),
            failed: None,
        }
    }

    /// Number of knots (the horizon N).
    pub fn len(&self) -> usize {
        self.q.len().checked_div(self.nv).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }

    /// Configuration of knot `k + 1` (`k` in 0..N).
    pub fn q(&self, k: usize) -> Option<&[f64]> {
        self.q.get(k * self.nv..(k + 1) * self.nv)
    }

    /// Backward-Euler velocity of knot `k + 1` (6.12).
    pub fn v(&self, k: usize) -> Option<&[f64]> {
        self.v.get(k * self.nv..(k + 1) * self.nv)
    }

    /// Configurations and velocities of knots 1..N.
    pub fn knots(&self) -> impl Iterator<Item = (&[f64], &[f64])> {
        let nv = self.nv.max(1);
        self.q.chunks_exact(nv).zip(self.v.chunks_exact(nv))
    }
}

/// The MPC. Every buffer a step needs is sized here: after the first step (which sets up
/// clarabel's workspace) a step allocates nothing.
pub struct Mpc {
    nlp: WholeBody,
    sqp: Sqp,
    /// Offline plan configurations, knot 0..N_offline.
    reference: Vec<Vec<f64>>,
    /// The tracking references of the step's knots 1..N, concatenated.
    refs: Vec<f64>,
    /// The step's initial guess (knots 1..N).
    guess: Vec<f64>,
    /// The last valid solution (knots 1..N, concatenated), if there is one.
    last: Vec<f64>,
    has_last: bool,
    /// The configuration the output's knot 1 follows (its velocity's backward difference):
    /// the measured one, or on a failed step the knot before the kept plan's first.
    origin: Vec<f64>,
    out: MpcStep,
    nv: usize,
}

/// `x` (knots 1..N of `nv` values) shifted by one knot, the last knot held: knot k of `out`
/// is knot `min(k + 1, N - 1)` of `x` (0-based).
fn shift_into(x: &[f64], nv: usize, out: &mut [f64]) {
    let n = x.len().checked_div(nv).unwrap_or(0);
    for (k, dst) in out.chunks_exact_mut(nv.max(1)).enumerate() {
        let i = (k + 1).min(n.saturating_sub(1));
        if let Some(src) = x.get(i * nv..(i + 1) * nv) {
            dst.copy_from_slice(src);
        }
    }
}

impl Mpc {
    /// The MPC of `task` (the offline task; horizon and terminal constraint are replaced)
    /// around the offline `plan`.
    pub fn new(model: &Model, task: &Task, plan: &Plan, config: MpcConfig) -> Result<Mpc, PlanError> {
        if config.horizon == 0 {
            return Err(PlanError::HorizonZero);
        }
        if config.horizon > MAX_HORIZON {
            return Err(PlanError::HorizonTooLong { n: config.horizon, max: MAX_HORIZON });
        }
        if !(config.tracking_weight.is_finite() && config.tracking_weight >= 0.0) {
            return Err(PlanError::NegativeWeight { term: "tracking_weight".into(), value: config.tracking_weight });
        }
        let mut t = task.clone();
        t.horizon = config.horizon;
        t.terminal_momentum = false;
        // The measured lean may leave the plan's range; the MPC may use the fall range.
        t.limits.lean_rad = t.limits.lean_rad.max(MPC_LEAN_RAD);
        t.limits.acceleration_hard = false;
        t.dt = plan.dt;
        let m = model_with_payloads(model, task.payload_kg)?;
        let nlp = WholeBody::with_tracking(m, &t, config.tracking_weight)?;
        let settings = SqpSettings {
            real_time_iterations: Some(config.iterations),
            qp_tolerance: MPC_QP_TOLERANCE,
            qp_tolerance_max: MPC_QP_TOLERANCE,
            ..SqpSettings::default()
        };
        let sqp = Sqp::new(nlp.structure().clone(), settings);
        let (n, nv) = (nlp.n, nlp.q0.len());
        let reference: Vec<Vec<f64>> = plan.knots.iter().map(|k| k.q.clone()).collect();
        if let Some(k) = reference.iter().position(|q| q.len() != nv) {
            return Err(PlanError::Dimension {
                what: "offline plan knot",
                expected: nv,
                got: reference.get(k).map_or(0, Vec::len),
            });
        }
        Ok(Mpc {
            nlp,
            sqp,
            reference,
            refs: vec![0.0; n * nv],
            guess: vec![0.0; n * nv],
            last: vec![0.0; n * nv],
            has_last: false,
            origin: vec![0.0; nv],
            out: MpcStep::new(n, nv),
            nv,
        })
    }

    pub fn horizon(&self) -> usize {
        self.nlp.n
    }

    /// One step from the measured state `(q, v)` at offline knot `knot` (time `knot * dt`).
    pub fn step(&mut self, knot: usize, q: &[f64], v: &[f64]) -> &MpcStep {
        let start = Instant::now();
        let nv = self.nv;
        // The offline reference of knots 1..N, held at the plan's end.
        let end = self.reference.len().saturating_sub(1);
        for (k, dst) in self.refs.chunks_exact_mut(nv.max(1)).enumerate() {
            if let Some(src) = self.reference.get((knot + k + 1).min(end)) {
                dst.copy_from_slice(src);
            }
        }
        // Warm start: the shifted last solution, else the offline plan.
        if self.has_last {
            shift_into(&self.last, nv, &mut self.guess);
        } else {
            self.guess.copy_from_slice(&self.refs);
        }
        let (nlp, sqp) = (&mut self.nlp, &mut self.sqp);
        let outcome = nlp.set_initial(q, v).and_then(|_| {
            sqp.set_inequality_rhs(&nlp.structure().inequality_rhs)?;
            nlp.set_tracking(&self.refs)?;
            sqp.solve(nlp, &self.guess, &mut |_| {})
        });
        let out = &mut self.out;
        (out.violation, out.stationarity, out.profile) = (f64::NAN, f64::NAN, Profile::default());
        out.failed = match outcome {
            Ok(report) => {
                out.violation = report.last.violation;
                out.stationarity = report.last.stationarity;
                out.profile = report.profile;
                self.last.copy_from_slice(self.sqp.x());
                self.has_last = true;
                self.origin.copy_from_slice(q);
                None
            }
            Err(e) => {
                // Keep the last valid plan, shifted by the step that passed; without one, the
                // offline plan from the step's knot.
                let end = self.reference.len().saturating_sub(1);
                match (self.has_last, self.last.get(..nv)) {
                    (true, Some(first)) => {
                        self.origin.copy_from_slice(first);
                        let n = self.last.len();
                        self.last.copy_within(nv.min(n).., 0);
                    }
                    _ => {
                        if let Some(r) = self.reference.get(knot.min(end)) {
                            self.origin.copy_from_slice(r);
                        }
                    }
                }
                Some(e)
            }
        };
        let x = if self.has_last { &self.last } else { &self.guess };
        out.q.copy_from_slice(x);
        let dt = self.nlp.dt;
        let mut prev: &[f64] = &self.origin;
        for (qk, vk) in out.q.chunks_exact(nv.max(1)).zip(out.v.chunks_exact_mut(nv.max(1))) {
            for ((v, a), b) in vk.iter_mut().zip(qk).zip(prev) {
                *v = (a - b) / dt;
            }
            prev = qk;
        }
        out.solve_s = start.elapsed().as_secs_f64();
        &self.out
    }
}
