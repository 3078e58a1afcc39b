//! The offline trajectory optimisation (6.3.1): a task in, a validated NLP, an SQP solve, and
//! the plan out as per-knot trajectories (configuration, velocity, acceleration, centroidal
//! momentum and rate, COM, contact force, end-effector positions).

use ballbot_arms::trajectory::min_jerk_profile;
use std::time::Instant;

use ballbot_model::spatial::Inertia;
use ballbot_model::Model;
use nalgebra::{Matrix3, Vector3};

use crate::error::PlanError;
use crate::nlp::WholeBody;
use crate::sqp::{Iteration, Profile, Sqp, SqpSettings};
use crate::task::{arm_reach, Task};
use ballbot_model::ballbot::{BALL_X, BALL_Y};

/// The model with the task's point payloads at the hands.
pub fn model_with_payloads(model: &Model, payload_kg: [f64; 2]) -> Result<Model, PlanError> {
    let mut m = model.clone();
    for (name, kg) in ["ee_left", "ee_right"].iter().zip(payload_kg) {
        if kg == 0.0 {
            continue;
        }
        let f = m.frame(name)?;
        let frame = m.frames()[f].clone();
        let body = frame.body;
        let old = *m.body_inertia(body).ok_or(PlanError::UnknownFrame { name: name.to_string() })?;
        let point = Inertia::new(kg, frame.placement.trans, Matrix3::zeros());
        m.set_body_inertia(body, old.add(&point))?;
    }
    Ok(m)
}

/// One knot of a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct KnotState {
    pub t: f64,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    pub a: Vec<f64>,
    /// Centroidal momentum `[l; k]` and its rate.
    pub h: [f64; 6],
    pub hdot: [f64; 6],
    pub com: [f64; 3],
    /// Ball-floor contact force (6.9).
    pub contact_force: [f64; 3],
    /// End-effector positions, left then right.
    pub ee: [[f64; 3]; 2],
}

/// A solved plan and how the solve went.
#[derive(Clone, Debug)]
pub struct Plan {
    pub dt: f64,
    pub knots: Vec<KnotState>,
    pub iterations: usize,
    pub last: Iteration,
    pub history: Vec<Iteration>,
    pub profile: Profile,
    pub solve_s: f64,
    /// Final cost and the QP size (variables, constraints, nonzeros of P and A).
    pub cost: f64,
    pub qp_size: [usize; 4],
}

impl Plan {
    /// Final distance of each hand to its target (NaN without a target).
    pub fn ee_error(&self, task: &Task) -> [f64; 2] {
        let last = self.knots.last();
        [0, 1].map(|i| match (&task.targets.ee[i], last) {
            (Some(t), Some(k)) => (Vector3::from(k.ee[i]) - Vector3::from(t.position)).norm(),
            _ => f64::NAN,
        })
    }
}

/// The offline planner: NLP and SQP built once, solvable again with new targets.
pub struct Planner {
    pub nlp: WholeBody,
    pub sqp: Sqp,
    task: Task,
}

impl Planner {
    /// Validate `task` (typed error before any solve) and transcribe it on `model`.
    pub fn new(model: &Model, task: &Task) -> Result<Planner, PlanError> {
        task.validate(model)?;
        let m = model_with_payloads(model, task.payload_kg)?;
        let nlp = WholeBody::new(m, task)?;
        let sqp = Sqp::new(crate::sqp::Problem::structure(&nlp).clone(), SqpSettings::default());
        Ok(Planner { nlp, sqp, task: task.clone() })
    }

    /// Initial guess (the linearisation point of the first QP, the planner's only warm start
    /// since clarabel has none): the posture held, and the ball rolled on a minimum-jerk path
    /// over the first 70 % of the horizon to where the task needs it: the base target, or
    /// within half an arm's reach of the farthest hand target.
    pub fn initial_guess(&self) -> Vec<f64> {
        let nlp = &self.nlp;
        let nv = nlp.q0.len();
        let start = [nlp.q0[BALL_X], nlp.q0[BALL_Y]];
        let goal = match self.task.targets.base {
            Some(b) => b,
            None => {
                let reach = 0.5 * arm_reach(&nlp.model);
                self.task.targets.ee.iter().flatten().fold(start, |g, t| {
                    let d = [t.position[0] - start[0], t.position[1] - start[1]];
                    let n = d[0].hypot(d[1]);
                    if n <= reach {
                        g
                    } else {
                        [start[0] + d[0] * (1.0 - reach / n), start[1] + d[1] * (1.0 - reach / n)]
                    }
                })
            }
        };
        let mut x = Vec::with_capacity(nlp.n * nv);
        for k in 1..=nlp.n {
            let blend = min_jerk_profile(k as f64 / (0.7 * nlp.n as f64)).position;
            for j in 0..nv {
                let carried = nlp.q0[j] + nlp.v0[j] * nlp.dt * k as f64;
                x.push(match j {
                    BALL_X => carried + blend * (goal[0] - start[0]),
                    BALL_Y => carried + blend * (goal[1] - start[1]),
                    _ => carried,
                });
            }
        }
        x
    }

    /// Solve from `guess` (or the standing guess), reporting every SQP iteration.
    pub fn solve(&mut self, guess: Option<&[f64]>, progress: &mut dyn FnMut(&Iteration)) -> Result<Plan, PlanError> {
        let start = Instant::now();
        let x0 = match guess {
            Some(g) => g.to_vec(),
            None => self.initial_guess(),
        };
        let report = self.sqp.solve(&mut self.nlp, &x0, progress)?;
        let solve_s = start.elapsed().as_secs_f64();
        let mut eval = crate::sqp::Evaluation::new(crate::sqp::Problem::structure(&self.nlp));
        crate::sqp::Problem::evaluate(&mut self.nlp, self.sqp.x(), &mut eval)?;
        let s = self.sqp.structure();
        let (pnz, anz) = self.sqp.qp_nonzeros();
        let qp_size = [s.n, s.n_equality + s.inequality_rhs.len(), pnz, anz];
        Ok(Plan {
            dt: self.nlp.dt,
            knots: self.knots(),
            iterations: report.iterations,
            last: report.last,
            history: self.sqp.history().to_vec(),
            profile: report.profile,
            solve_s,
            cost: eval.cost(),
            qp_size,
        })
    }

    /// The knots of the last evaluated iterate, knot 0 included.
    fn knots(&self) -> Vec<KnotState> {
        let nlp = &self.nlp;
        let nv = nlp.q0.len();
        let mut out = Vec::with_capacity(nlp.n + 1);
        let mut prev_v = nlp.v0.clone();
        let mut data = ballbot_model::Data::new(&nlp.model);
        for k in 0..=nlp.n {
            let (q, v) = if k == 0 {
                (nlp.q0.clone(), nlp.v0.clone())
            } else {
                (nlp.knots[k - 1].q.clone(), nlp.knots[k - 1].v.clone())
            };
            let a: Vec<f64> =
                if k == 0 { vec![0.0; nv] } else { (0..nv).map(|j| (v[j] - prev_v[j]) / nlp.dt).collect() };
            let (h, hdot) = nlp.momentum(k);
            let f = if k == 0 { -nlp.model.gravity() * nlp.model.total_mass() } else { nlp.contact_force(k) };
            let com = nlp.model.center_of_mass(&mut data, &q).unwrap_or_default();
            let mut ee = [[0.0; 3]; 2];
            if nlp.model.forward_kinematics(&mut data, &q).is_ok() {
                for (i, name) in ["ee_left", "ee_right"].iter().enumerate() {
                    if let Some(p) = nlp.model.frame_id(name).and_then(|f| data.frame_placement(f)) {
                        ee[i] = [p.trans.x, p.trans.y, p.trans.z];
                    }
                }
            }
            prev_v = v.clone();
            out.push(KnotState {
                t: k as f64 * nlp.dt,
                q,
                v,
                a,
                h: [h[0], h[1], h[2], h[3], h[4], h[5]],
                hdot: [hdot[0], hdot[1], hdot[2], hdot[3], hdot[4], hdot[5]],
                com: [com.x, com.y, com.z],
                contact_force: [f.x, f.y, f.z],
                ee,
            });
        }
        out
    }
}
