//! The MPC of 6.3.2: the NLP of 6.3.1 on a short horizon (N <= 10) without the terminal
//! momentum constraint, anchored to the offline plan by a tracking term, warm-started from
//! the shifted offline plan and then from its own shifted last solution, and solved as a
//! real-time iteration (one QP and its line search per step). A failed step keeps the last
//! valid solution and says so; the caller raises the event.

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
/// 8.2, at most 9, at 1e-5).
pub const MPC_QP_TOLERANCE: f64 = 1e-5;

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
/// last valid ones) and how the step went.
#[derive(Clone, Debug)]
pub struct MpcStep {
    pub q: Vec<Vec<f64>>,
    pub v: Vec<Vec<f64>>,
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

/// The MPC.
pub struct Mpc {
    nlp: WholeBody,
    sqp: Sqp,
    /// Offline plan configurations, knot 0..N_offline.
    reference: Vec<Vec<f64>>,
    /// The last valid solution (knots 1..N, concatenated).
    last: Option<Vec<f64>>,
    nv: usize,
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
        let settings = SqpSettings { real_time_iterations: Some(config.iterations), qp_tolerance: MPC_QP_TOLERANCE, qp_tolerance_max: MPC_QP_TOLERANCE, ..SqpSettings::default() };
        let sqp = Sqp::new(nlp.structure().clone(), settings);
        let nv = nlp.q0.len();
        Ok(Mpc { nlp, sqp, reference: plan.knots.iter().map(|k| k.q.clone()).collect(), last: None, nv })
    }

    pub fn horizon(&self) -> usize {
        self.nlp.n
    }

    /// Offline reference at knot `k` (held at the end).
    fn reference_at(&self, k: usize) -> &[f64] {
        let i = k.min(self.reference.len().saturating_sub(1));
        self.reference.get(i).map(|v| v.as_slice()).unwrap_or(&[])
    }

    /// One step from the measured state `(q, v)` at offline knot `knot` (time `knot * dt`).
    pub fn step(&mut self, knot: usize, q: &[f64], v: &[f64]) -> MpcStep {
        let start = Instant::now();
        let n = self.nlp.n;
        let nv = self.nv;
        let refs: Vec<Vec<f64>> = (1..=n).map(|k| self.reference_at(knot + k).to_vec()).collect();
        // Warm start: the shifted last solution, else the offline plan.
        let guess: Vec<f64> = match &self.last {
            Some(x) => (1..=n).flat_map(|k| x[k.min(n - 1) * nv..(k.min(n - 1) + 1) * nv].to_vec()).collect(),
            None => refs.iter().flatten().copied().collect(),
        };
        let outcome = self.nlp.set_initial(q, v).and_then(|_| {
            self.sqp.set_inequality_rhs(&self.nlp.structure().inequality_rhs)?;
            self.nlp.set_tracking(refs);
            self.sqp.solve(&mut self.nlp, &guess, &mut |_| {})
        });
        let (mut violation, mut stationarity, mut profile) = (f64::NAN, f64::NAN, Profile::default());
        let failed = match outcome {
            Ok(report) => {
                violation = report.last.violation;
                stationarity = report.last.stationarity;
                profile = report.profile;
                self.last = Some(report.x);
                None
            }
            Err(e) => {
                // Keep the last valid plan, shifted by the step that passed.
                if let Some(x) = self.last.take() {
                    self.last = Some((1..=n).flat_map(|k| x[k.min(n - 1) * nv..(k.min(n - 1) + 1) * nv].to_vec()).collect());
                }
                Some(e)
            }
        };
        let x = self.last.clone().unwrap_or_else(|| guess.clone());
        let qs: Vec<Vec<f64>> = (0..n).map(|k| x[k * nv..(k + 1) * nv].to_vec()).collect();
        let vs: Vec<Vec<f64>> = (0..n)
            .map(|k| {
                let prev: &[f64] = if k == 0 { q } else { &qs[k - 1] };
                (0..nv).map(|j| (qs[k][j] - prev[j]) / self.nlp.dt).collect()
            })
            .collect();
        MpcStep { q: qs, v: vs, solve_s: start.elapsed().as_secs_f64(), violation, stationarity, profile, failed }
    }
}
