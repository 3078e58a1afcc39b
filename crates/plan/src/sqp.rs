//! Sequential quadratic programming for least-squares NLPs (the transcription of 6.3.1):
//! minimise `1/2 |r(x)|^2` subject to `c(x) = 0` and linear inequalities `G x <= h`.
//!
//! Each iteration linearises about `x`, takes the Gauss-Newton Hessian `J_r^T J_r` plus the
//! second-order terms the problem supplies (and a small Levenberg term), solves the QP with
//! clarabel, and walks the step with a backtracking line search on the l1 merit
//! `f + nu (|c|_1 + |max(0, G x - h)|_1)`, whose full step is tested nonmonotonically
//! against the last two iterates (the Maratos effect otherwise halves most full steps near
//! the solution). No second-order correction: with the curvature terms it cost a second QP
//! almost every iteration and led wb-far-ee to a worse local minimum (measured: 43 SQP and
//! 1075 QP iterations to cost 1038.5, against 27 and 369 to 1011.8 without). The sparsity
//! patterns are fixed, so clarabel is set up once per solver and later QPs reuse its symbolic
//! factorisation through the update calls. Convergence is
//! reported as KKT residuals; a solve that stops short is an error, never a silent result.

use std::collections::BTreeMap;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::error::PlanError;

/// Fixed sparsity of a problem: entries `(row, col)` of the residual and equality Jacobians
/// in the order `evaluate` writes their values, and the constant linear inequalities.
#[derive(Clone, Debug, Default)]
pub struct Structure {
    pub n: usize,
    pub n_residual: usize,
    pub residual_pattern: Vec<(usize, usize)>,
    pub n_equality: usize,
    pub equality_pattern: Vec<(usize, usize)>,
    /// Linear inequalities `G x <= h` as triplets.
    pub inequality: Vec<(usize, usize, f64)>,
    pub inequality_rhs: Vec<f64>,
    /// Entries `(row, col)`, `row <= col`, of second-order terms the problem adds to the
    /// Gauss-Newton Hessian, in the order `evaluate` writes their values (repeats add up).
    pub curvature_pattern: Vec<(usize, usize)>,
}

/// Values at one point, in the patterns' order.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    pub residual: Vec<f64>,
    pub residual_jacobian: Vec<f64>,
    pub equality: Vec<f64>,
    pub equality_jacobian: Vec<f64>,
    /// Second-order terms of the cost's Hessian beyond `J_r^T J_r` (the sum with it stays
    /// positive semidefinite), in `curvature_pattern`'s order.
    pub curvature: Vec<f64>,
}

impl Evaluation {
    pub fn new(s: &Structure) -> Evaluation {
        Evaluation {
            residual: vec![0.0; s.n_residual],
            residual_jacobian: vec![0.0; s.residual_pattern.len()],
            equality: vec![0.0; s.n_equality],
            equality_jacobian: vec![0.0; s.equality_pattern.len()],
            curvature: vec![0.0; s.curvature_pattern.len()],
        }
    }
    /// The cost `1/2 |r|^2`.
    pub fn cost(&self) -> f64 {
        0.5 * self.residual.iter().map(|r| r * r).sum::<f64>()
    }
}

/// A least-squares NLP with fixed sparsity.
pub trait Problem {
    fn structure(&self) -> &Structure;
    /// Residuals, equalities and their Jacobians at `x`.
    fn evaluate(&mut self, x: &[f64], out: &mut Evaluation) -> Result<(), PlanError>;
}

/// Longest memory of the nonmonotone line search.
pub const MAX_NONMONOTONE_MEMORY: usize = 8;

/// Stopping rules and the line search.
#[derive(Clone, Copy, Debug)]
pub struct SqpSettings {
    pub max_iterations: usize,
    /// KKT stationarity tolerance, relative to `max(1, |grad f|_inf)`.
    pub tol_stationarity: f64,
    /// Converged also when the QP predicts a cost decrease below this, relative to
    /// `1 + cost`, at a feasible iterate (the Gauss-Newton tail is linear).
    pub tol_decrease: f64,
    /// Largest equality or bound violation accepted.
    pub tol_feasibility: f64,
    /// Armijo constant and backtracking factor of the line search.
    pub armijo: f64,
    /// The Armijo test of the full step compares against the largest merit of the last this
    /// many iterates (nonmonotone, after Grippo-Lampariello-Lucidi; 1 is the monotone test, at
    /// most [`MAX_NONMONOTONE_MEMORY`]); a shortened step against this iterate's merit. It lets
    /// full steps through where the l1 merit rejects them near the solution (the Maratos
    /// effect). Measured at 2 against 1 (SQP iterations): wb-single-ee 62 -> 15, wb-far-ee
    /// 28 -> 22, wb-near-ee 13 -> 11, wb-dual-ee 10 -> 10, wb-base 4 -> 4; with every full
    /// step nonmonotone, wb-far-ee at `base_weight=0 heading_weight=0` did not converge.
    pub nonmonotone_memory: usize,
    pub backtrack: f64,
    pub min_step: f64,
    /// Levenberg term added to the Gauss-Newton Hessian.
    pub levenberg: f64,
    /// Stop after this many iterations even if not converged and report them as converged
    /// (the real-time iteration of the MPC: 1). `None` for a full solve.
    pub real_time_iterations: Option<usize>,
    /// clarabel's duality-gap (absolute and relative) and feasibility tolerance of each QP.
    pub qp_tolerance: f64,
    /// Loosest QP tolerance: far from the solution a QP is solved to `1 %` of the relative
    /// cost decrease the previous one predicted, within `[qp_tolerance, qp_tolerance_max]`
    /// (an inexact SQP; the last QPs, which the convergence test reads, get `qp_tolerance`).
    /// Measured at 1e-4: the same SQP iterations and optima on every wb task, 6-18 % fewer
    /// interior-point iterations (wb-far-ee 346 -> 321, wb-dual-ee 93 -> 77).
    pub qp_tolerance_max: f64,
}

impl Default for SqpSettings {
    fn default() -> Self {
        SqpSettings {
            max_iterations: 150,
            tol_stationarity: 1e-6,
            tol_feasibility: 1e-6,
            tol_decrease: 1e-6,
            armijo: 1e-4,
            nonmonotone_memory: 2,
            backtrack: 0.5,
            min_step: 1e-6,
            levenberg: 1e-6,
            real_time_iterations: None,
            qp_tolerance: 1e-7,
            qp_tolerance_max: 1e-4,
        }
    }
}

/// One SQP iteration, as printed by the progress callback.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Iteration {
    pub iteration: usize,
    pub cost: f64,
    pub merit: f64,
    /// KKT residuals at the iterate: stationarity of the Lagrangian (with the last QP's
    /// multipliers), largest constraint violation, largest complementarity product.
    pub stationarity: f64,
    pub violation: f64,
    pub complementarity: f64,
    /// Step length taken and the infinity norm of the full step.
    pub step: f64,
    pub step_norm: f64,
    /// Cost decrease the last QP predicted.
    pub predicted_decrease: f64,
    /// Interior-point iterations of the QP.
    pub qp_iterations: u32,
}

/// Where the time of a solve went (s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Profile {
    /// Residuals, constraints and their analytic Jacobians (the model's derivatives).
    pub derivatives_s: f64,
    /// Assembling the QP (Gauss-Newton Hessian, gradient, bounds).
    pub assembly_s: f64,
    /// clarabel setup and solves.
    pub qp_s: f64,
    /// Merit evaluations of the line search.
    pub line_search_s: f64,
    pub total_s: f64,
}

/// The outcome of a converged solve; its solution, iteration history and multipliers stay
/// in the solver's workspace ([`Sqp::x`], [`Sqp::history`], [`Sqp::equality_multipliers`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct Report {
    pub iterations: usize,
    pub converged: bool,
    pub last: Iteration,
    pub profile: Profile,
}

/// The buffers of a solve, sized at construction and reused by every solve, so that a solve
/// allocates nothing of its own.
#[derive(Debug, Default)]
struct Workspace {
    /// The iterate, the line search's trial point and the QP step.
    x: Vec<f64>,
    xt: Vec<f64>,
    d: Vec<f64>,
    eval: Evaluation,
    trial: Evaluation,
    /// Multipliers of the equalities and the inequalities from the last QP.
    multipliers: Vec<f64>,
    /// `G x` of the inequalities.
    gx: Vec<f64>,
    /// Gradient of the Lagrangian.
    lagrangian: Vec<f64>,
    history: Vec<Iteration>,
}

/// Where each triplet lands in a CSC matrix built from a pattern.
#[derive(Clone, Debug)]
struct Csc {
    matrix: CscMatrix<f64>,
}

fn csc_from(rows: usize, cols: usize, entries: &[(usize, usize)]) -> (Csc, Vec<usize>) {
    let mut order: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    for &(r, c) in entries {
        order.entry((c, r)).or_insert(0);
    }
    let mut colptr = vec![0usize; cols + 1];
    let mut rowval = Vec::with_capacity(order.len());
    for (i, ((c, r), slot)) in order.iter_mut().enumerate() {
        *slot = i;
        colptr[c + 1] += 1;
        rowval.push(*r);
    }
    for c in 0..cols {
        colptr[c + 1] += colptr[c];
    }
    let map = entries.iter().map(|&(r, c)| order[&(c, r)]).collect();
    let nnz = rowval.len();
    (Csc { matrix: CscMatrix::new(rows, cols, colptr, rowval, vec![0.0; nnz]) }, map)
}

/// The SQP solver of one problem structure: the QP's sparsity, the Gauss-Newton product
/// plan and the clarabel workspace, built once and reused by every solve.
pub struct Sqp {
    pub settings: SqpSettings,
    structure: Structure,
    /// Upper triangle of `J_r^T J_r + levenberg I` plus the problem's curvature terms.
    p: Csc,
    /// For each residual row, its entries (index into the residual values, column).
    rows: Vec<Vec<(usize, usize)>>,
    /// For each row, the P slots of the products of its entry pairs (a <= b in column).
    pair_slots: Vec<Vec<usize>>,
    diag_slots: Vec<usize>,
    curvature_slots: Vec<usize>,
    /// Lifted residual rows (see `LIFT_ENTRIES`), their P slots (unit diagonal) and, per
    /// Jacobian entry of a lifted row, its index in the residual values and its slot in A.
    lifted: Vec<usize>,
    lift_diag_slots: Vec<usize>,
    lift_entries: Vec<(usize, usize)>,
    a: Csc,
    eq_map: Vec<usize>,
    solver: Option<DefaultSolver<f64>>,
    /// Gradient of the cost, and the QP's linear term (the rows that are not lifted).
    g: Vec<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    ws: Workspace,
}

/// Residual rows with more Jacobian entries than this are lifted into the QP as variables
/// `s = r + J d` with the cost `1/2 |s|^2`: the momentum-rate rows, which reach three knots,
/// and the COM and end-effector rows of a knot. Their `J^T J` would fill knot blocks of P;
/// as rows of A they stay sparse. Measured (callgrind): lifting rows above 24 entries (the
/// momentum rate only) took P from 35397 to 9297 nonzeros (N = 40) and the MPC step from 55M
/// to 47M instructions; above 8, P 2543 nonzeros, MPC 44M, wb-far-ee 9.40G -> 8.95G,
/// wb-dual-ee 2.75G -> 2.85G.
const LIFT_ENTRIES: usize = 8;

impl Sqp {
    pub fn new(structure: Structure, settings: SqpSettings) -> Sqp {
        let n = structure.n;
        let mut rows: Vec<Vec<(usize, usize)>> = vec![Vec::new(); structure.n_residual];
        for (i, &(r, c)) in structure.residual_pattern.iter().enumerate() {
            rows[r].push((i, c));
        }
        let lifted: Vec<usize> = (0..rows.len()).filter(|&r| rows[r].len() > LIFT_ENTRIES).collect();
        let lifted_rows: Vec<Vec<(usize, usize)>> = lifted.iter().map(|&r| std::mem::take(&mut rows[r])).collect();
        let m_lift = lifted.len();
        let n_qp = n + m_lift;
        let mut p_entries: Vec<(usize, usize)> = (0..n_qp).map(|i| (i, i)).collect();
        for row in &rows {
            for &(_, ca) in row {
                for &(_, cb) in row {
                    if ca <= cb {
                        p_entries.push((ca, cb));
                    }
                }
            }
        }
        let n_gauss_newton = p_entries.len();
        p_entries.extend(structure.curvature_pattern.iter().copied());
        let (p, p_map) = csc_from(n_qp, n_qp, &p_entries);
        let diag_slots = p_map[..n].to_vec();
        let lift_diag_slots = p_map[n..n_qp].to_vec();
        let curvature_slots = p_map[n_gauss_newton..].to_vec();
        let mut next = n_qp;
        let mut pair_slots = Vec::with_capacity(rows.len());
        for row in &rows {
            let mut slots = Vec::new();
            for &(_, ca) in row {
                for &(_, cb) in row {
                    if ca <= cb {
                        slots.push(p_map[next]);
                        next += 1;
                    }
                }
            }
            pair_slots.push(slots);
        }
        let m_eq = structure.n_equality;
        let m_in = structure.inequality_rhs.len();
        // Rows of A: equalities, lifted residuals `s - J d = r`, inequalities.
        let n_eq = structure.equality_pattern.len();
        let mut a_entries = structure.equality_pattern.clone();
        let mut lift_values = Vec::new();
        for (l, row) in lifted_rows.iter().enumerate() {
            for &(i, c) in row {
                a_entries.push((m_eq + l, c));
                lift_values.push(i);
            }
        }
        let n_lift_entries = a_entries.len();
        a_entries.extend((0..m_lift).map(|l| (m_eq + l, n + l)));
        a_entries.extend(structure.inequality.iter().map(|&(r, c, _)| (r + m_eq + m_lift, c)));
        let (a, a_map) = csc_from(m_eq + m_lift + m_in, n_qp, &a_entries);
        let eq_map = a_map[..n_eq].to_vec();
        let lift_entries = lift_values.into_iter().zip(a_map[n_eq..n_lift_entries].iter().copied()).collect();
        let mut a = a;
        for &slot in &a_map[n_lift_entries..n_lift_entries + m_lift] {
            a.matrix.nzval[slot] += 1.0;
        }
        for (k, &(_, _, v)) in structure.inequality.iter().enumerate() {
            a.matrix.nzval[a_map[n_lift_entries + m_lift + k]] += v;
        }
        Sqp {
            settings,
            p,
            rows,
            pair_slots,
            diag_slots,
            curvature_slots,
            lifted,
            lift_diag_slots,
            lift_entries,
            a,
            eq_map,
            solver: None,
            g: vec![0.0; n],
            q: vec![0.0; n_qp],
            b: vec![0.0; m_eq + m_lift + m_in],
            ws: Workspace {
                x: vec![0.0; n],
                xt: vec![0.0; n],
                d: vec![0.0; n],
                eval: Evaluation::new(&structure),
                trial: Evaluation::new(&structure),
                multipliers: vec![0.0; m_eq + m_in],
                gx: vec![0.0; m_in],
                lagrangian: vec![0.0; n],
                history: Vec::with_capacity(settings.max_iterations + 1),
            },
            structure,
        }
    }

    /// The last iterate of the last solve (its solution when it converged).
    pub fn x(&self) -> &[f64] {
        &self.ws.x
    }

    /// The iterations of the last solve.
    pub fn history(&self) -> &[Iteration] {
        &self.ws.history
    }

    /// Multipliers of the equalities from the last solve's last QP.
    pub fn equality_multipliers(&self) -> &[f64] {
        self.ws.multipliers.get(..self.structure.n_equality).unwrap_or(&[])
    }

    pub fn structure(&self) -> &Structure {
        &self.structure
    }

    /// New right-hand sides of the linear inequalities (same rows).
    pub fn set_inequality_rhs(&mut self, rhs: &[f64]) -> Result<(), PlanError> {
        if rhs.len() != self.structure.inequality_rhs.len() {
            return Err(PlanError::Dimension {
                what: "inequality right-hand side",
                expected: self.structure.inequality_rhs.len(),
                got: rhs.len(),
            });
        }
        self.structure.inequality_rhs.copy_from_slice(rhs);
        Ok(())
    }

    /// Non-zeros of the QP's Hessian (upper triangle) and constraint matrix.
    pub fn qp_nonzeros(&self) -> (usize, usize) {
        (self.p.matrix.nzval.len(), self.a.matrix.nzval.len())
    }

    /// clarabel's settings. One Ruiz equilibration pass, not the default ten: the scaling is
    /// computed once from the first QP and reapplied to every later one, and on these QPs
    /// (Gauss-Newton blocks of very different magnitude, constraints already scaled) the full
    /// equilibration costs interior-point iterations (measured: MPC N = 10, 17 -> 9.4
    /// iterations a QP; offline N = 40, 14-17 -> 8-15). No iterative refinement of the KKT
    /// solves: the same interior-point iterations and optima on every wb task and the MPC,
    /// 19 % fewer instructions a QP (callgrind); the termination tolerances are unchanged.
    fn settings_qp(tolerance: f64) -> DefaultSettings<f64> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .equilibrate_max_iter(1)
            .iterative_refinement_enable(false)
            .max_iter(100)
            .tol_gap_abs(tolerance)
            .tol_gap_rel(tolerance)
            .tol_feas(tolerance)
            .tol_ktratio(1e-5)
            .build()
            .unwrap_or_default()
    }

    /// Solve from `x0`, calling `progress` after every iteration. The solution and the
    /// iteration history stay in the workspace ([`Sqp::x`], [`Sqp::history`]); a solve
    /// allocates nothing (clarabel's first QP sets its workspace up).
    pub fn solve<P: Problem + ?Sized>(
        &mut self,
        problem: &mut P,
        x0: &[f64],
        progress: &mut dyn FnMut(&Iteration),
    ) -> Result<Report, PlanError> {
        let n = self.structure.n;
        if x0.len() != n {
            return Err(PlanError::Dimension { what: "initial guess", expected: n, got: x0.len() });
        }
        // The workspace moves out for the solve (an empty one holds no heap memory) and back.
        let mut ws = std::mem::take(&mut self.ws);
        let outcome = self.iterate(&mut ws, problem, x0, progress);
        self.ws = ws;
        outcome
    }

    fn iterate<P: Problem + ?Sized>(
        &mut self,
        ws: &mut Workspace,
        problem: &mut P,
        x0: &[f64],
        progress: &mut dyn FnMut(&Iteration),
    ) -> Result<Report, PlanError> {
        let start = Instant::now();
        let m_eq = self.structure.n_equality;
        let m_lift = self.lifted.len();
        let Workspace { x, xt, d, eval, trial, multipliers, gx, lagrangian, history } = ws;
        x.copy_from_slice(x0);
        multipliers.iter_mut().for_each(|m| *m = 0.0);
        history.clear();
        history.reserve(self.settings.max_iterations + 1);
        let mut profile = Profile::default();
        let mut nu: f64 = 1.0;
        let mut have_multipliers = false;
        let t = Instant::now();
        problem.evaluate(x, eval)?;
        profile.derivatives_s += t.elapsed().as_secs_f64();
        let mut levenberg = self.settings.levenberg;
        let memory = self.settings.nonmonotone_memory.clamp(1, MAX_NONMONOTONE_MEMORY);
        // Cost and constraint violation of the last iterates, weighed with the current penalty.
        let mut recent = [(f64::NEG_INFINITY, 0.0); MAX_NONMONOTONE_MEMORY];
        let mut predicted = f64::INFINITY;
        // Whether the last QP was solved to `qp_tolerance` (the convergence test needs it).
        let mut last_qp_tight = false;
        for iteration in 0..self.settings.max_iterations {
            // Gradient and Gauss-Newton Hessian.
            let t = Instant::now();
            self.g.iter_mut().for_each(|g| *g = 0.0);
            for (i, &(r, c)) in self.structure.residual_pattern.iter().enumerate() {
                add(&mut self.g, c, at(&eval.residual_jacobian, i) * at(&eval.residual, r));
            }
            let pv = &mut self.p.matrix.nzval;
            pv.iter_mut().for_each(|v| *v = 0.0);
            for &s in &self.diag_slots {
                add(pv, s, levenberg);
            }
            for &s in &self.lift_diag_slots {
                add(pv, s, 1.0);
            }
            for (&s, &v) in self.curvature_slots.iter().zip(&eval.curvature) {
                add(pv, s, v);
            }
            for (row, slots) in self.rows.iter().zip(&self.pair_slots) {
                let mut k = 0;
                for &(ia, ca) in row {
                    let ja = at(&eval.residual_jacobian, ia);
                    for &(ib, cb) in row {
                        if ca <= cb {
                            if let Some(&slot) = slots.get(k) {
                                add(pv, slot, ja * at(&eval.residual_jacobian, ib));
                            }
                            k += 1;
                        }
                    }
                }
            }
            let av = &mut self.a.matrix.nzval;
            for &slot in &self.eq_map {
                set(av, slot, 0.0);
            }
            for (&slot, &j) in self.eq_map.iter().zip(&eval.equality_jacobian) {
                add(av, slot, j);
            }
            // The lifted rows: `s - J d = r` in A and b, out of the QP's linear term.
            for (q, g) in self.q.iter_mut().zip(&self.g) {
                *q = *g;
            }
            for &(i, slot) in &self.lift_entries {
                set(av, slot, 0.0);
                if let Some(&(r, c)) = self.structure.residual_pattern.get(i) {
                    add(&mut self.q, c, -(at(&eval.residual_jacobian, i) * at(&eval.residual, r)));
                }
            }
            for &(i, slot) in &self.lift_entries {
                add(av, slot, -at(&eval.residual_jacobian, i));
            }
            for (b, c) in self.b.iter_mut().zip(&eval.equality) {
                *b = -c;
            }
            let mut lifted_cost = 0.0;
            for (b, &r) in self.b.iter_mut().skip(m_eq).zip(&self.lifted) {
                let r = at(&eval.residual, r);
                *b = r;
                lifted_cost += 0.5 * r * r;
            }
            inequality_values(&self.structure, x, gx);
            for ((b, h), gx) in self.b.iter_mut().skip(m_eq + m_lift).zip(&self.structure.inequality_rhs).zip(gx.iter())
            {
                *b = h - gx;
            }
            // KKT residuals at x with the last multipliers.
            let (violation, l1) = constraint_violation(&self.structure, eval, gx);
            let gnorm = self.g.iter().fold(0.0f64, |a, g| a.max(g.abs()));
            let (stationarity, complementarity) = if have_multipliers {
                let s = &mut *lagrangian;
                s.copy_from_slice(&self.g);
                for (&(r, c), &j) in self.structure.equality_pattern.iter().zip(&eval.equality_jacobian) {
                    add(s, c, j * at(multipliers, r));
                }
                for &(r, c, v) in &self.structure.inequality {
                    add(s, c, v * at(multipliers, m_eq + r));
                }
                let comp = multipliers
                    .iter()
                    .skip(m_eq)
                    .zip(self.b.iter().skip(m_eq + m_lift))
                    .map(|(m, b)| (m * b).abs())
                    .fold(0.0, f64::max);
                (s.iter().fold(0.0f64, |a, v| a.max(v.abs())), comp)
            } else {
                (f64::INFINITY, f64::INFINITY)
            };
            profile.assembly_s += t.elapsed().as_secs_f64();
            let cost = eval.cost();
            let kkt = stationarity <= self.settings.tol_stationarity * gnorm.max(1.0)
                && complementarity <= self.settings.tol_stationarity * gnorm.max(1.0);
            let flat = predicted.abs() < self.settings.tol_decrease * (1.0 + cost);
            let stationary = have_multipliers && violation <= self.settings.tol_feasibility && (kkt || flat);
            let converged = stationary && last_qp_tight;
            if converged || self.settings.real_time_iterations.is_some_and(|k| iteration >= k) {
                let last = Iteration {
                    iteration,
                    cost,
                    merit: cost + nu * l1,
                    stationarity,
                    violation,
                    complementarity,
                    step: 0.0,
                    step_norm: 0.0,
                    predicted_decrease: predicted,
                    qp_iterations: 0,
                };
                history.push(last);
                progress(&last);
                profile.total_s = start.elapsed().as_secs_f64();
                return Ok(Report { iterations: iteration, converged, last, profile });
            }
            // The QP.
            let t = Instant::now();
            // Inexact SQP: the QP's tolerance follows the last predicted decrease; a stationary
            // iterate reached through a loose QP is confirmed by a tight one.
            let relative = if stationary {
                0.0
            } else if predicted.is_finite() {
                0.01 * predicted.abs() / (1.0 + cost)
            } else {
                f64::INFINITY
            };
            let tolerance = relative
                .clamp(self.settings.qp_tolerance, self.settings.qp_tolerance_max.max(self.settings.qp_tolerance));
            last_qp_tight = tolerance <= self.settings.qp_tolerance;
            let (qp_iterations, qp_objective) = self.solve_qp(tolerance, d, multipliers)?;
            predicted = lifted_cost - qp_objective;
            profile.qp_s += t.elapsed().as_secs_f64();
            have_multipliers = true;
            // Line search on the l1 merit.
            let t = Instant::now();
            let zmax = multipliers.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            if nu < 1.1 * zmax {
                nu = 2.0 * zmax;
            }
            let merit0 = cost + nu * l1;
            recent.rotate_right(1);
            recent[0] = (cost, l1);
            let reference =
                recent.iter().take(memory).filter(|(c, _)| c.is_finite()).fold(merit0, |a, &(c, v)| a.max(c + nu * v));
            let slope = self.g.iter().zip(d.iter()).map(|(g, d)| g * d).sum::<f64>() - nu * l1;
            let step_norm = d.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let mut alpha = 1.0;
            let mut accepted = false;
            let mut evals = 0.0;
            while alpha >= self.settings.min_step {
                for ((xt, x), d) in xt.iter_mut().zip(x.iter()).zip(d.iter()) {
                    *xt = x + alpha * d;
                }
                let te = Instant::now();
                problem.evaluate(xt, trial)?;
                evals += te.elapsed().as_secs_f64();
                inequality_values(&self.structure, xt, gx);
                let (_, l1t) = constraint_violation(&self.structure, trial, gx);
                let merit = trial.cost() + nu * l1t;
                // The full step against the nonmonotone reference, a shortened one against this
                // iterate's merit.
                let against = if alpha >= 1.0 { reference } else { merit0 };
                if merit <= against + self.settings.armijo * alpha * slope.min(0.0) || step_norm < 1e-12 {
                    accepted = true;
                    break;
                }
                alpha *= self.settings.backtrack;
            }
            levenberg = if alpha >= 1.0 {
                (levenberg * 0.1).max(self.settings.levenberg)
            } else if alpha < 0.3 {
                (levenberg * 10.0).min(1e6)
            } else {
                levenberg
            };
            profile.derivatives_s += evals;
            profile.line_search_s += t.elapsed().as_secs_f64() - evals;
            if !accepted {
                return Err(PlanError::LineSearch { iteration, merit: merit0, slope, violation });
            }
            std::mem::swap(x, xt);
            std::mem::swap(eval, trial);
            let it = Iteration {
                iteration,
                cost,
                merit: merit0,
                stationarity,
                violation,
                complementarity,
                step: alpha,
                step_norm,
                predicted_decrease: predicted,
                qp_iterations,
            };
            history.push(it);
            progress(&it);
        }
        let last = history.last().copied().unwrap_or_default();
        Err(PlanError::NotConverged {
            iterations: self.settings.max_iterations,
            stationarity: last.stationarity,
            violation: last.violation,
        })
    }

    /// One QP over `(d, s)`: `min 1/2 d'Pd + q'd + 1/2 |s|^2  s.t.  J_c d = -c,  s - J_l d = r_l,
    /// G d <= h - G x` (`l` the lifted residual rows). Writes the step `d` and the multipliers
    /// of the equalities and inequalities; returns the interior-point iterations and the
    /// QP's objective.
    fn solve_qp(&mut self, tolerance: f64, d: &mut [f64], multipliers: &mut [f64]) -> Result<(u32, f64), PlanError> {
        let m_eq = self.structure.n_equality;
        let m_zero = m_eq + self.lifted.len();
        let m_in = self.structure.inequality_rhs.len();
        let s = match self.solver.as_mut() {
            Some(s) => {
                if s.settings().tol_feas != tolerance {
                    s.update_settings(Self::settings_qp(tolerance))
                        .map_err(|e| PlanError::Qp { reason: format!("update settings: {e}") })?;
                }
                s.update_P(&self.p.matrix.nzval).map_err(|e| PlanError::Qp { reason: format!("update P: {e}") })?;
                s.update_q(&self.q).map_err(|e| PlanError::Qp { reason: format!("update q: {e}") })?;
                s.update_A(&self.a.matrix.nzval).map_err(|e| PlanError::Qp { reason: format!("update A: {e}") })?;
                s.update_b(&self.b).map_err(|e| PlanError::Qp { reason: format!("update b: {e}") })?;
                s
            }
            None => {
                let mut cones = Vec::with_capacity(2);
                if m_zero > 0 {
                    cones.push(SupportedConeT::ZeroConeT(m_zero));
                }
                if m_in > 0 {
                    cones.push(SupportedConeT::NonnegativeConeT(m_in));
                }
                let s = DefaultSolver::new(
                    &self.p.matrix,
                    &self.q,
                    &self.a.matrix,
                    &self.b,
                    &cones,
                    Self::settings_qp(tolerance),
                )
                .map_err(|e| PlanError::Qp { reason: e.to_string() })?;
                self.solver.insert(s)
            }
        };
        s.solve();
        let sol = &s.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                for (d, x) in d.iter_mut().zip(&sol.x) {
                    *d = *x;
                }
                let z = sol.z.get(..m_eq).into_iter().flatten().chain(sol.z.get(m_zero..).into_iter().flatten());
                for (m, z) in multipliers.iter_mut().zip(z) {
                    *m = *z;
                }
                Ok((sol.iterations, sol.obj_val))
            }
            status => Err(PlanError::QpStatus { status, iterations: sol.iterations }),
        }
    }
}

/// `v[i]`, zero outside `v` (every index of the solve comes from maps built with the
/// structure, so none is outside; no index can panic on the step path).
fn at(v: &[f64], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(0.0)
}

/// `v[i] += x` (nothing outside `v`).
fn add(v: &mut [f64], i: usize, x: f64) {
    if let Some(s) = v.get_mut(i) {
        *s += x;
    }
}

/// `v[i] = x` (nothing outside `v`).
fn set(v: &mut [f64], i: usize, x: f64) {
    if let Some(s) = v.get_mut(i) {
        *s = x;
    }
}

/// `G x` of the linear inequalities, into `gx`.
fn inequality_values(structure: &Structure, x: &[f64], gx: &mut [f64]) {
    gx.iter_mut().for_each(|g| *g = 0.0);
    for &(r, c, v) in &structure.inequality {
        if let (Some(g), Some(x)) = (gx.get_mut(r), x.get(c)) {
            *g += v * x;
        }
    }
}

/// Largest violation of the equalities and the linear inequalities (`gx = G x`), and the l1
/// sum.
fn constraint_violation(structure: &Structure, e: &Evaluation, gx: &[f64]) -> (f64, f64) {
    let mut inf: f64 = 0.0;
    let mut l1 = 0.0;
    for c in &e.equality {
        inf = inf.max(c.abs());
        l1 += c.abs();
    }
    for (g, h) in gx.iter().zip(&structure.inequality_rhs) {
        let v = (g - h).max(0.0);
        inf = inf.max(v);
        l1 += v;
    }
    (inf, l1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min 1/2 |x - p|^2 on the unit circle, with x_0 <= bound: a closed-form solution.
    struct Circle {
        s: Structure,
        p: [f64; 2],
    }

    impl Circle {
        fn new(p: [f64; 2], bound: f64) -> Circle {
            let s = Structure {
                n: 2,
                n_residual: 2,
                residual_pattern: vec![(0, 0), (1, 1)],
                n_equality: 1,
                equality_pattern: vec![(0, 0), (0, 1)],
                inequality: vec![(0, 0, 1.0)],
                inequality_rhs: vec![bound],
                curvature_pattern: Vec::new(),
            };
            Circle { s, p }
        }
    }

    impl Problem for Circle {
        fn structure(&self) -> &Structure {
            &self.s
        }
        fn evaluate(&mut self, x: &[f64], out: &mut Evaluation) -> Result<(), PlanError> {
            out.residual[0] = x[0] - self.p[0];
            out.residual[1] = x[1] - self.p[1];
            out.residual_jacobian.copy_from_slice(&[1.0, 1.0]);
            out.equality[0] = x[0] * x[0] + x[1] * x[1] - 1.0;
            out.equality_jacobian.copy_from_slice(&[2.0 * x[0], 2.0 * x[1]]);
            Ok(())
        }
    }

    #[test]
    fn projects_onto_the_circle() {
        let mut prob = Circle::new([1.0, 2.0], 10.0);
        let mut sqp = Sqp::new(
            prob.s.clone(),
            SqpSettings { tol_stationarity: 1e-8, tol_feasibility: 1e-10, tol_decrease: 0.0, ..SqpSettings::default() },
        );
        let mut its = 0;
        let r = sqp.solve(&mut prob, &[1.0, 0.0], &mut |_| its += 1).unwrap();
        let e = 5f64.sqrt();
        assert!(r.converged);
        let x = sqp.x();
        assert!((x[0] - 1.0 / e).abs() < 1e-7 && (x[1] - 2.0 / e).abs() < 1e-7, "{x:?}");
        assert!(r.last.violation < 1e-10 && r.last.stationarity < 1e-7);
        assert_eq!(its, sqp.history().len());
    }

    #[test]
    fn active_bound_is_respected() {
        // Target far right, bound x_0 <= 0.5: the solution is (0.5, sqrt(0.75)).
        let mut prob = Circle::new([3.0, 1.0], 0.5);
        let mut sqp = Sqp::new(
            prob.s.clone(),
            SqpSettings { tol_stationarity: 1e-8, tol_feasibility: 1e-10, tol_decrease: 0.0, ..SqpSettings::default() },
        );
        let r = sqp.solve(&mut prob, &[0.0, 1.0], &mut |_| {}).unwrap();
        let x = sqp.x();
        assert!((x[0] - 0.5).abs() < 1e-7 && (x[1] - 0.75f64.sqrt()).abs() < 1e-7, "{x:?}");
        assert!(r.last.complementarity < 1e-6);
    }

    /// `1/2 |x - p|^2 + 1/2 (sum x - 1)^2` on 30 variables: the sum row is lifted into the QP.
    struct DenseRow {
        s: Structure,
        p: Vec<f64>,
    }

    impl Problem for DenseRow {
        fn structure(&self) -> &Structure {
            &self.s
        }
        fn evaluate(&mut self, x: &[f64], out: &mut Evaluation) -> Result<(), PlanError> {
            let n = x.len();
            for ((r, x), p) in out.residual.iter_mut().zip(x).zip(&self.p) {
                *r = x - p;
            }
            out.residual_jacobian.iter_mut().for_each(|j| *j = 1.0);
            out.residual[n] = x.iter().sum::<f64>() - 1.0;
            Ok(())
        }
    }

    #[test]
    fn a_lifted_dense_row_gives_the_least_squares_solution() {
        let n = 30;
        let mut pattern: Vec<(usize, usize)> = (0..n).map(|i| (i, i)).collect();
        pattern.extend((0..n).map(|i| (n, i)));
        let s = Structure {
            n,
            n_residual: n + 1,
            residual_pattern: pattern,
            inequality: vec![(0, 0, 1.0)],
            inequality_rhs: vec![10.0],
            ..Structure::default()
        };
        let p: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let mut prob = DenseRow { s: s.clone(), p: p.clone() };
        let mut sqp = Sqp::new(s, SqpSettings::default());
        assert_eq!(sqp.lifted, vec![n]);
        sqp.solve(&mut prob, &vec![0.0; n], &mut |_| {}).unwrap();
        // Normal equations: x = p - t 1 with t = (sum p - 1) / (n + 1).
        let t = (p.iter().sum::<f64>() - 1.0) / (n as f64 + 1.0);
        for (i, (x, p)) in sqp.x().iter().zip(&p).enumerate() {
            assert!((x - (p - t)).abs() < 1e-6, "x[{i}] = {x} against {}", p - t);
        }
    }

    #[test]
    fn iteration_limit_is_an_error() {
        let mut prob = Circle::new([1.0, 2.0], 10.0);
        let mut sqp = Sqp::new(prob.s.clone(), SqpSettings { max_iterations: 1, ..SqpSettings::default() });
        assert!(matches!(
            sqp.solve(&mut prob, &[1.0, 0.0], &mut |_| {}),
            Err(PlanError::NotConverged { iterations: 1, .. })
        ));
    }

    #[test]
    fn infeasible_qp_is_an_error() {
        // Bound x_0 <= -2 leaves no point of the circle: the linearised QP becomes infeasible
        // or the line search cannot reduce the merit.
        let mut prob = Circle::new([1.0, 2.0], -2.0);
        let mut sqp = Sqp::new(prob.s.clone(), SqpSettings::default());
        assert!(sqp.solve(&mut prob, &[1.0, 0.0], &mut |_| {}).is_err());
    }
}
