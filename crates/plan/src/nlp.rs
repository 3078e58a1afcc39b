//! The transcription of the NLP 6.3.1 at N knots, with the equalities that define variables
//! eliminated so that only the configurations `q[1..N]` remain:
//!
//! - backward Euler 6.12-6.13: `v[k] = (q[k] - q[k-1]) / dt`, `a[k] = (v[k] - v[k-1]) / dt`;
//! - momentum 6.11: `h[k] = A(q[k]) v[k]`; 6.14: `h-dot[k] = (h[k] - h[k-1]) / dt`;
//! - COM 6.17: `r[k] = com(q[k])`; 6.9 (with the erratum of 6.6): the ball-floor contact
//!   force `F[k] = l-dot[k] - m g`; 6.16 with `r-dot = l / m` is then 6.9 itself;
//! - 6.10 about the COM leaves two equalities per knot, the horizontal components of
//!   `k-dot = (c - r) x F` (the contact at `c = [P_S, 0]` transmits no horizontal moment;
//!   its vertical moment, which stops the ball spinning on the floor, is free).
//!
//! The trapezoidal COM rule 6.15 is not imposed: with 6.17 and the backward-Euler `q` it
//! would force `r-dot[k] = r-dot[k-1]` to first order, i.e. a COM that cannot accelerate.
//! Every knot's variables depend on `q[k-2..k]` only, so the QP stays block-banded.

use ballbot_model::ballbot::{BALL_X, BALL_Y};
use ballbot_model::{Data, FrameId, Model};
use nalgebra::allocator::Allocator;
use nalgebra::{
    ArrayStorage, Const, DMatrix, DefaultAllocator, DimDiff, DimSub, Matrix3, Rotation3, SMatrix, SymmetricEigen,
    Vector3, Vector6, U1,
};

use crate::error::PlanError;
use crate::sqp::{Evaluation, Problem, Structure};
use crate::task::Task;

/// Which knots a term reaches back to, and how it is written into the pattern.
struct Emit<'a> {
    /// Pattern mode: collect `(row, col)`; value mode: write values in order.
    pattern: Option<&'a mut Vec<(usize, usize)>>,
    values: &'a mut [f64],
    next: usize,
}

impl Emit<'_> {
    fn put(&mut self, row: usize, col: usize, value: f64) {
        match self.pattern.as_deref_mut() {
            Some(p) => p.push((row, col)),
            None => {
                if let Some(slot) = self.values.get_mut(self.next) {
                    *slot = value;
                }
            }
        }
        self.next += 1;
    }
}

/// Kinematic and centroidal quantities of one knot.
#[derive(Clone, Debug)]
pub struct Knot {
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    pub h: Vector6<f64>,
    /// `dh/dq` at fixed v, and `A(q)`.
    pub dh_dq: DMatrix<f64>,
    pub a: DMatrix<f64>,
    pub com: Vector3<f64>,
    pub com_jacobian: DMatrix<f64>,
    /// End-effector position, rotation and Jacobian per hand.
    pub ee_p: [Vector3<f64>; 2],
    pub ee_r: [Matrix3<f64>; 2],
    pub ee_j: [DMatrix<f64>; 2],
}

impl Knot {
    fn new(nv: usize) -> Knot {
        Knot {
            q: vec![0.0; nv],
            v: vec![0.0; nv],
            h: Vector6::zeros(),
            dh_dq: DMatrix::zeros(6, nv),
            a: DMatrix::zeros(6, nv),
            com: Vector3::zeros(),
            com_jacobian: DMatrix::zeros(3, nv),
            ee_p: [Vector3::zeros(); 2],
            ee_r: [Matrix3::identity(); 2],
            ee_j: [DMatrix::zeros(6, nv), DMatrix::zeros(6, nv)],
        }
    }
}

/// Rotation vector of `r` and the inverse of the left Jacobian of SO(3) at it.
fn log_and_jacobian(r: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let e = Rotation3::from_matrix_unchecked(*r).scaled_axis();
    let th = e.norm();
    let ex = ballbot_model::spatial::skew(&e);
    let c = if th < 1e-5 { 1.0 / 12.0 } else { 1.0 / (th * th) - (1.0 + th.cos()) / (2.0 * th * th.sin()) };
    (e, Matrix3::identity() - ex * 0.5 + ex * ex * c)
}

/// Hessian of the end-effector position cost `1/2 sum_c w_c^2 e_c^2` on the chain columns
/// `cols` of `jacobian` (LOCAL_WORLD_ALIGNED `[linear; angular]`, columns in chain order, so
/// a lower index is an ancestor): `sum_c w_c^2 (J_c J_c^T + e_c H_c)` with the position
/// Hessian `H_ab = omega_a x J_b` for `a <= b` (zero for the prismatic ball joints).
pub fn ee_position_hessian(jacobian: &DMatrix<f64>, cols: &[usize], w2: &[f64; 3], err: &Vector3<f64>) -> DMatrix<f64> {
    let mut h = DMatrix::zeros(cols.len(), cols.len());
    ee_position_hessian_into(jacobian, cols, w2, err, &mut h);
    h
}

/// [`ee_position_hessian`] into `h` (`cols.len()` square), allocation-free.
pub fn ee_position_hessian_into(
    jacobian: &DMatrix<f64>,
    cols: &[usize],
    w2: &[f64; 3],
    err: &Vector3<f64>,
    h: &mut DMatrix<f64>,
) {
    let at = |r: usize, c: usize| jacobian.get((r, c)).copied().unwrap_or(0.0);
    let lin = |c: usize| Vector3::new(at(0, c), at(1, c), at(2, c));
    let ang = |c: usize| Vector3::new(at(3, c), at(4, c), at(5, c));
    for (ia, &a) in cols.iter().enumerate() {
        for (ib, &b) in cols.iter().enumerate().skip(ia) {
            let (ja, jb) = (lin(a), lin(b));
            let second = ang(a).cross(&jb);
            let v: f64 = (0..3).map(|c| w2[c] * (ja[c] * jb[c] + err[c] * second[c])).sum();
            if let Some(x) = h.get_mut((ia, ib)) {
                *x = v;
            }
            if let Some(x) = h.get_mut((ib, ia)) {
                *x = v;
            }
        }
    }
}

/// The nearest positive semidefinite matrix to the symmetric `h` (negative eigenvalues
/// clipped to zero), in place and allocation-free: nalgebra's `SymmetricEigen` on a
/// stack matrix for chains of up to 16 columns (the ballbot's hands: 12), the Jacobi
/// iteration of [`clip_to_psd_jacobi`] beyond (on the heap `SymmetricEigen` allocates).
pub fn clip_to_psd(h: &mut DMatrix<f64>, v: &mut DMatrix<f64>, l: &mut [f64]) {
    macro_rules! by_size {
        ($($n:literal)*) => {
            match h.nrows() {
                $($n => clip_to_psd_fixed::<$n>(h, v, l),)*
                _ => clip_to_psd_jacobi(h, v, l),
            }
        };
    }
    by_size!(1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16)
}

/// Iterations of nalgebra's implicit symmetric QR at most before the Jacobi iteration takes
/// over (it converges in a few per eigenvalue).
const QR_ITERATIONS: usize = 1000;

/// [`clip_to_psd`] for an `N x N` `h` through a stack copy.
fn clip_to_psd_fixed<const N: usize>(h: &mut DMatrix<f64>, vectors: &mut DMatrix<f64>, values: &mut [f64])
where
    Const<N>: DimSub<U1>,
    DefaultAllocator: Allocator<DimDiff<Const<N>, U1>>,
{
    if h.shape() != (N, N) {
        return;
    }
    let mut columns = [[0.0; N]; N];
    for (column, source) in columns.iter_mut().zip(h.column_iter()) {
        for (x, y) in column.iter_mut().zip(source.iter()) {
            *x = *y;
        }
    }
    let Some(e) = SymmetricEigen::<f64, Const<N>>::try_new(
        SMatrix::from_array_storage(ArrayStorage(columns)),
        f64::EPSILON,
        QR_ITERATIONS,
    ) else {
        clip_to_psd_jacobi(h, vectors, values);
        return;
    };
    let l = e.eigenvalues.map(|l| l.max(0.0));
    let v = &e.eigenvectors;
    for i in 0..N {
        for j in i..N {
            let x: f64 = (0..N).map(|k| v[(i, k)] * l[k] * v[(j, k)]).sum();
            h[(i, j)] = x;
            h[(j, i)] = x;
        }
    }
}

/// Sweeps of the Jacobi eigenvalue iteration at most (it converges quadratically: a few
/// sweeps on the 12-column hand chains).
const JACOBI_SWEEPS: usize = 50;

/// [`clip_to_psd`] of any size, in place: `h = V max(L, 0) V^T` from the cyclic Jacobi eigenvalue
/// iteration (Golub and Van Loan, Matrix Computations, 8.5; the update of Numerical Recipes
/// 11.1), on the preallocated eigenvector matrix `v` and eigenvalue buffer `l` (nalgebra's
/// `SymmetricEigen` allocates its own).
pub fn clip_to_psd_jacobi(h: &mut DMatrix<f64>, v: &mut DMatrix<f64>, l: &mut [f64]) {
    let m = h.nrows();
    if h.ncols() != m || v.nrows() != m || v.ncols() != m || l.len() != m {
        return;
    }
    v.fill_with_identity();
    // Column-major storage: entry (r, c) at r + c m.
    let (a, vs) = (h.as_mut_slice(), v.as_mut_slice());
    for sweep in 0..JACOBI_SWEEPS {
        let off: f64 = (1..m).map(|c| a[c * m..c * m + c].iter().map(|x| x * x).sum::<f64>()).sum();
        let diagonal: f64 = (0..m).map(|p| a[p + p * m] * a[p + p * m]).sum();
        if off <= f64::EPSILON * f64::EPSILON * diagonal {
            break;
        }
        for p in 0..m {
            for q in p + 1..m {
                let apq = a[p + q * m];
                let (app, aqq) = (a[p + p * m], a[q + q * m]);
                // After the first sweeps an entry below the diagonal's rounding is dropped.
                let g = 100.0 * apq.abs();
                if sweep > 3 && app.abs() + g == app.abs() && aqq.abs() + g == aqq.abs() {
                    a[p + q * m] = 0.0;
                    a[q + p * m] = 0.0;
                    continue;
                }
                if apq == 0.0 {
                    continue;
                }
                // The rotation that zeroes (p, q): t the tangent of its angle, the smaller root.
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                a[p + p * m] = app - t * apq;
                a[q + q * m] = aqq + t * apq;
                a[p + q * m] = 0.0;
                a[q + p * m] = 0.0;
                for r in (0..m).filter(|&r| r != p && r != q) {
                    let (arp, arq) = (a[r + p * m], a[r + q * m]);
                    let (np, nq) = (c * arp - s * arq, s * arp + c * arq);
                    a[r + p * m] = np;
                    a[r + q * m] = nq;
                    a[p + r * m] = np;
                    a[q + r * m] = nq;
                }
                for r in 0..m {
                    let (vrp, vrq) = (vs[r + p * m], vs[r + q * m]);
                    vs[r + p * m] = c * vrp - s * vrq;
                    vs[r + q * m] = s * vrp + c * vrq;
                }
            }
        }
    }
    for (k, l) in l.iter_mut().enumerate() {
        *l = a[k + k * m].max(0.0);
    }
    for i in 0..m {
        for j in i..m {
            let x: f64 = (0..m).map(|k| vs[i + k * m] * l[k] * vs[j + k * m]).sum();
            a[i + j * m] = x;
            a[j + i * m] = x;
        }
    }
}

/// Buffers of one hand's curvature term, sized to its chain at construction.
#[derive(Clone, Debug)]
struct CurvatureWork {
    exact: DMatrix<f64>,
    gauss_newton: DMatrix<f64>,
    vectors: DMatrix<f64>,
    values: Vec<f64>,
}

impl CurvatureWork {
    fn new(m: usize) -> CurvatureWork {
        CurvatureWork {
            exact: DMatrix::zeros(m, m),
            gauss_newton: DMatrix::zeros(m, m),
            vectors: DMatrix::zeros(m, m),
            values: vec![0.0; m],
        }
    }
}

/// The whole-body NLP: its data, weights, targets and the per-knot cache.
pub struct WholeBody {
    pub model: Model,
    data: Data,
    pub n: usize,
    pub dt: f64,
    nv: usize,
    mass: f64,
    gravity: Vector3<f64>,
    ee_frames: [FrameId; 2],
    /// Columns of the configuration each hand depends on (its chain).
    ee_cols: [Vec<usize>; 2],
    sqrt_ee_p: [[f64; 3]; 2],
    sqrt_ee_o: [[f64; 3]; 2],
    ee_target_p: [Vector3<f64>; 2],
    ee_target_r: [Matrix3<f64>; 2],
    sqrt_base: [f64; 2],
    base_target: [f64; 2],
    sqrt_com: [f64; 2],
    sqrt_hdot: [f64; 6],
    sqrt_acc: Vec<f64>,
    /// Offline-plan tracking of the MPC: weight and the reference configurations of knots
    /// 1..N, concatenated (empty until `set_tracking`).
    sqrt_track: f64,
    track: Vec<f64>,
    /// Square roots of the posture weights and the posture (the task's initial configuration).
    sqrt_posture: Vec<f64>,
    posture: Vec<f64>,
    terminal: bool,
    /// Knot 0 (fixed, 6.21) and the virtual knot -1 with `v[0] = (q[0] - q[-1]) / dt`.
    pub q0: Vec<f64>,
    pub v0: Vec<f64>,
    h0: Vector6<f64>,
    pub knots: Vec<Knot>,
    structure: Structure,
    rhs_parts: Vec<RhsPart>,
    curvature_work: [CurvatureWork; 2],
}

/// One linear inequality row: its bound and its terms `(knot, coefficient)` on coordinate `j`;
/// the terms on the fixed knots 0 and -1 move to the right-hand side.
#[derive(Clone, Copy, Debug)]
struct RhsPart {
    bound: f64,
    j: usize,
    terms: [(isize, f64); 3],
    kind: Limit,
}

/// Which limit a row is; position and velocity rows widen to hold the initial state, so that
/// a measured state beyond a limit (the MPC's) leaves the QP feasible and is steered back.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Limit {
    Upper,
    Lower,
    Velocity,
    Acceleration,
}

/// Right-hand sides of the limits 6.18-6.20 (`parts`, one per row) for the initial state
/// `(q0, v0)`, into `rhs`.
fn inequality_rhs(parts: &[RhsPart], q0: &[f64], v0: &[f64], dt: f64, rhs: &mut [f64]) {
    for (r, p) in rhs.iter_mut().zip(parts) {
        let (Some(&q), Some(&v)) = (q0.get(p.j), v0.get(p.j)) else { continue };
        let fixed = |i: isize| if i == 0 { q } else { q - v * dt };
        let bound = match p.kind {
            Limit::Upper => p.bound.max(q),
            Limit::Lower => p.bound.max(-q),
            Limit::Velocity => p.bound.max(v.abs() * dt),
            Limit::Acceleration => p.bound,
        };
        *r = bound - p.terms.iter().filter(|(i, _)| *i < 1).map(|&(i, c)| c * fixed(i)).sum::<f64>();
    }
}

/// Equality rows are scaled to metres (balance) and m/s (momentum) for conditioning.
const BALANCE_ROWS: usize = 2;

impl WholeBody {
    /// The NLP of `task` on `model` (payloads already attached), validated.
    pub fn new(model: Model, task: &Task) -> Result<WholeBody, PlanError> {
        WholeBody::with_tracking(model, task, 0.0)
    }

    /// The same with a term tracking reference configurations at weight `track` (the MPC's
    /// anchor to the offline plan, set by `set_tracking`).
    pub fn with_tracking(model: Model, task: &Task, track: f64) -> Result<WholeBody, PlanError> {
        task.validate(&model)?;
        let nv = model.nv();
        let n = task.horizon;
        let mut data = Data::new(&model);
        let ee_frames = [model.frame("ee_left")?, model.frame("ee_right")?];
        let probe: Vec<f64> = (0..nv).map(|i| 0.1 + 0.05 * i as f64).collect();
        let mut ee_cols: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
        for (i, f) in ee_frames.iter().enumerate() {
            let j = model.frame_jacobian(&mut data, &probe, *f)?;
            ee_cols[i] = (0..nv).filter(|&c| (0..6).any(|r| j[(r, c)] != 0.0)).collect();
        }
        let w = &task.weights;
        let sq = |x: f64| x.sqrt();
        let mut ee_target_p = [Vector3::zeros(); 2];
        let mut ee_target_r = [Matrix3::identity(); 2];
        for i in 0..2 {
            if let Some(t) = &task.targets.ee[i] {
                ee_target_p[i] = Vector3::from(t.position);
                if let Some(r) = t.orientation_rpy {
                    ee_target_r[i] = ballbot_model::spatial::rpy(r[0], r[1], r[2]);
                }
            }
        }
        let q0 = task.initial_q(&model);
        let v0 = task.initial_v(&model);
        let h0 = model.centroidal_momentum(&mut data, &q0, &v0)?;
        let mass = model.total_mass();
        let gravity = model.gravity();
        let mut nlp = WholeBody {
            data,
            n,
            dt: task.dt,
            nv,
            mass,
            gravity,
            ee_frames,
            sqrt_ee_p: w.ee_position.map(|a| a.map(sq)),
            sqrt_ee_o: w.ee_orientation.map(|a| a.map(sq)),
            ee_target_p,
            ee_target_r,
            sqrt_base: w.base.map(sq),
            base_target: task.targets.base.unwrap_or([0.0; 2]),
            sqrt_com: w.com.map(sq),
            sqrt_hdot: w.momentum_rate.map(sq),
            sqrt_acc: task.acceleration_weights(&model).iter().map(|x| x.sqrt()).collect(),
            sqrt_track: track.max(0.0).sqrt(),
            track: Vec::with_capacity(if track > 0.0 { n * nv } else { 0 }),
            sqrt_posture: task.posture_weights(&model).iter().map(|x| x.sqrt()).collect(),
            posture: q0.clone(),
            terminal: task.terminal_momentum,
            q0,
            v0,
            h0,
            knots: (0..n).map(|_| Knot::new(nv)).collect(),
            structure: Structure::default(),
            rhs_parts: Vec::new(),
            curvature_work: [CurvatureWork::new(ee_cols[0].len()), CurvatureWork::new(ee_cols[1].len())],
            ee_cols,
            model,
        };
        nlp.structure = nlp.build_structure(task)?;
        Ok(nlp)
    }

    /// Reference configurations `q_ref[k]` (k = 1..N, concatenated) of the tracking term.
    pub fn set_tracking(&mut self, refs: &[f64]) -> Result<(), PlanError> {
        if refs.len() != self.n * self.nv {
            return Err(PlanError::Dimension {
                what: "tracking references",
                expected: self.n * self.nv,
                got: refs.len(),
            });
        }
        self.track.clear();
        self.track.extend_from_slice(refs);
        Ok(())
    }

    /// Replace the fixed initial state (the MPC's measured state); the limits' right-hand
    /// sides follow (`structure().inequality_rhs`).
    pub fn set_initial(&mut self, q0: &[f64], v0: &[f64]) -> Result<(), PlanError> {
        if q0.len() != self.nv || v0.len() != self.nv {
            return Err(PlanError::Dimension { what: "initial state", expected: self.nv, got: q0.len().min(v0.len()) });
        }
        if let Some(index) = q0.iter().chain(v0).position(|x| !x.is_finite()) {
            return Err(PlanError::NonFiniteInitialState { index });
        }
        self.q0.copy_from_slice(q0);
        self.v0.copy_from_slice(v0);
        self.h0 = self.model.centroidal_momentum(&mut self.data, q0, v0)?;
        inequality_rhs(&self.rhs_parts, &self.q0, &self.v0, self.dt, &mut self.structure.inequality_rhs);
        Ok(())
    }

    fn build_structure(&mut self, task: &Task) -> Result<Structure, PlanError> {
        let nv = self.nv;
        let n = self.n;
        let x: Vec<f64> = (0..n).flat_map(|_| self.q0.clone()).collect();
        self.update_knots(&x)?;
        let mut rp = Vec::new();
        let n_residual = self.residuals(&mut Emit { pattern: Some(&mut rp), values: &mut [], next: 0 }, &mut []);
        let mut ep = Vec::new();
        let n_equality = self.equalities(&mut Emit { pattern: Some(&mut ep), values: &mut [], next: 0 }, &mut []);
        let mut cp = Vec::new();
        let mut work = std::mem::replace(&mut self.curvature_work, [CurvatureWork::new(0), CurvatureWork::new(0)]);
        self.curvature(&mut work, &mut Emit { pattern: Some(&mut cp), values: &mut [], next: 0 });
        self.curvature_work = work;
        // Linear inequalities 6.18-6.20 on q[k], q[k] - q[k-1], q[k] - 2 q[k-1] + q[k-2].
        let (lower, upper) = task.position_limits(&self.model);
        let vmax = task.velocity_limits(&self.model);
        let amax = task.acceleration_limits(&self.model);
        let mut ineq = Vec::new();
        let mut parts = Vec::new();
        for k in 1..=n {
            for j in 0..nv {
                let mut row = |terms: [(isize, f64); 3], bound: f64, kind: Limit| {
                    if !bound.is_finite() {
                        return;
                    }
                    let r = parts.len();
                    for &(i, c) in &terms {
                        if i >= 1 && c != 0.0 {
                            ineq.push((r, (i as usize - 1) * nv + j, c));
                        }
                    }
                    parts.push(RhsPart { bound, j, terms, kind });
                };
                let k = k as isize;
                row([(k, 1.0), (k, 0.0), (k, 0.0)], upper[j], Limit::Upper);
                row([(k, -1.0), (k, 0.0), (k, 0.0)], -lower[j], Limit::Lower);
                let dv = vmax[j] * self.dt;
                row([(k, 1.0), (k - 1, -1.0), (k, 0.0)], dv, Limit::Velocity);
                row([(k, -1.0), (k - 1, 1.0), (k, 0.0)], dv, Limit::Velocity);
                let da = if task.limits.acceleration_hard { amax[j] * self.dt * self.dt } else { f64::INFINITY };
                row([(k, 1.0), (k - 1, -2.0), (k - 2, 1.0)], da, Limit::Acceleration);
                row([(k, -1.0), (k - 1, 2.0), (k - 2, -1.0)], da, Limit::Acceleration);
            }
        }
        let mut rhs = vec![0.0; parts.len()];
        inequality_rhs(&parts, &self.q0, &self.v0, self.dt, &mut rhs);
        self.rhs_parts = parts;
        Ok(Structure {
            n: n * nv,
            n_residual,
            residual_pattern: rp,
            n_equality,
            equality_pattern: ep,
            inequality: ineq,
            inequality_rhs: rhs,
            curvature_pattern: cp,
        })
    }

    /// `q[k]` for k in -1..=N (k >= 1 from `x`).
    fn q_at<'a>(&'a self, x: &'a [f64], k: isize, j: usize) -> f64 {
        match k {
            k if k >= 1 => x[(k as usize - 1) * self.nv + j],
            0 => self.q0[j],
            _ => self.q0[j] - self.v0[j] * self.dt,
        }
    }

    /// Kinematics and centroidal quantities of every knot at `x`.
    fn update_knots(&mut self, x: &[f64]) -> Result<(), PlanError> {
        let nv = self.nv;
        for k in 1..=self.n {
            let mut knot = std::mem::replace(&mut self.knots[k - 1], Knot::new(0));
            for j in 0..nv {
                knot.q[j] = self.q_at(x, k as isize, j);
                knot.v[j] = (knot.q[j] - self.q_at(x, k as isize - 1, j)) / self.dt;
            }
            let m = &self.model;
            knot.h = m.centroidal_momentum_derivatives(&mut self.data, &knot.q, &knot.v, &mut knot.dh_dq)?;
            knot.a.copy_from(m.centroidal_momentum_matrix(&mut self.data, &knot.q)?);
            knot.com_jacobian.copy_from(m.com_jacobian(&mut self.data, &knot.q)?);
            knot.com = self.data.com;
            for i in 0..2 {
                knot.ee_j[i].copy_from(m.frame_jacobian(&mut self.data, &knot.q, self.ee_frames[i])?);
                if let Some(p) = self.data.frame_placement(self.ee_frames[i]) {
                    knot.ee_p[i] = p.trans;
                    knot.ee_r[i] = p.rot;
                }
            }
            self.knots[k - 1] = knot;
        }
        Ok(())
    }

    /// `h[k]` (k = 0..N).
    fn h(&self, k: usize) -> Vector6<f64> {
        if k == 0 {
            self.h0
        } else {
            self.knots[k - 1].h
        }
    }

    /// `dh[k] / dq[k - back]` for back = 0 or 1 (zero for knots before 1).
    fn dh(&self, k: usize, back: usize, r: usize, j: usize) -> f64 {
        if k == 0 {
            return 0.0;
        }
        let kn = &self.knots[k - 1];
        match back {
            0 => kn.dh_dq[(r, j)] + kn.a[(r, j)] / self.dt,
            _ => -kn.a[(r, j)] / self.dt,
        }
    }

    /// `d h-dot[k] / d q[k - back]`, back = 0, 1, 2.
    fn dhdot(&self, k: usize, back: usize, r: usize, j: usize) -> f64 {
        let now = if back <= 1 { self.dh(k, back, r, j) } else { 0.0 };
        let before = if back >= 1 && k >= 1 { self.dh(k - 1, back - 1, r, j) } else { 0.0 };
        (now - before) / self.dt
    }

    /// Knots k - back that are decision variables, with their block column offset.
    fn blocks(&self, k: usize, depth: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..depth).filter(move |&b| k > b).map(move |b| (b, (k - b - 1) * self.nv))
    }

    /// The residuals of the cost 6.8 and of the posture and tracking terms (knots 1..N; knot 0
    /// is fixed), written through `e`.
    fn residuals(&self, e: &mut Emit, r: &mut [f64]) -> usize {
        let nv = self.nv;
        let dt2 = self.dt * self.dt;
        let mut row = 0;
        let set = |r: &mut [f64], row: usize, v: f64| {
            if let Some(s) = r.get_mut(row) {
                *s = v;
            }
        };
        for k in 1..=self.n {
            let kn = &self.knots[k - 1];
            let col0 = (k - 1) * nv;
            for i in 0..2 {
                if self.sqrt_ee_p[i].iter().any(|&w| w > 0.0) {
                    let err = kn.ee_p[i] - self.ee_target_p[i];
                    for c in 0..3 {
                        let w = self.sqrt_ee_p[i][c];
                        set(r, row, w * err[c]);
                        for &j in &self.ee_cols[i] {
                            e.put(row, col0 + j, w * kn.ee_j[i][(c, j)]);
                        }
                        row += 1;
                    }
                }
                if self.sqrt_ee_o[i].iter().any(|&w| w > 0.0) {
                    let (err, jinv) = log_and_jacobian(&(kn.ee_r[i] * self.ee_target_r[i].transpose()));
                    for c in 0..3 {
                        let w = self.sqrt_ee_o[i][c];
                        set(r, row, w * err[c]);
                        for &j in &self.ee_cols[i] {
                            let jw = Vector3::new(kn.ee_j[i][(3, j)], kn.ee_j[i][(4, j)], kn.ee_j[i][(5, j)]);
                            e.put(row, col0 + j, w * (jinv.row(c) * jw)[0]);
                        }
                        row += 1;
                    }
                }
            }
            for (c, coord) in [BALL_X, BALL_Y].into_iter().enumerate() {
                if self.sqrt_base[c] > 0.0 {
                    set(r, row, self.sqrt_base[c] * (kn.q[coord] - self.base_target[c]));
                    e.put(row, col0 + coord, self.sqrt_base[c]);
                    row += 1;
                }
            }
            for (c, coord) in [BALL_X, BALL_Y].into_iter().enumerate() {
                if self.sqrt_com[c] > 0.0 {
                    let w = self.sqrt_com[c];
                    set(r, row, w * (kn.q[coord] - kn.com[c]));
                    for j in 0..nv {
                        let d = if j == coord { 1.0 } else { 0.0 } - kn.com_jacobian[(c, j)];
                        e.put(row, col0 + j, w * d);
                    }
                    row += 1;
                }
            }
            let hdot = (self.h(k) - self.h(k - 1)) / self.dt;
            for c in 0..6 {
                let w = self.sqrt_hdot[c] / self.mass;
                if w > 0.0 {
                    set(r, row, w * hdot[c]);
                    for (b, off) in self.blocks(k, 3) {
                        for j in 0..nv {
                            e.put(row, off + j, w * self.dhdot(k, b, c, j));
                        }
                    }
                    row += 1;
                }
            }
            for j in 0..nv {
                let w = self.sqrt_acc[j];
                let x = |i: isize| -> f64 {
                    if i >= 1 {
                        self.knots[i as usize - 1].q[j]
                    } else if i == 0 {
                        self.q0[j]
                    } else {
                        self.q0[j] - self.v0[j] * self.dt
                    }
                };
                let k = k as isize;
                set(r, row, w * (x(k) - 2.0 * x(k - 1) + x(k - 2)) / dt2);
                for (b, c) in [(0, 1.0), (1, -2.0), (2, 1.0)] {
                    if k - b >= 1 {
                        e.put(row, (k - b - 1) as usize * nv + j, w * c / dt2);
                    }
                }
                row += 1;
            }
            for (j, ((&w, &p), &q)) in self.sqrt_posture.iter().zip(&self.posture).zip(&kn.q).enumerate() {
                if w > 0.0 {
                    set(r, row, w * (q - p));
                    e.put(row, col0 + j, w);
                    row += 1;
                }
            }
            if self.sqrt_track > 0.0 {
                for j in 0..nv {
                    let target = self.track.get(col0 + j).copied().unwrap_or(kn.q[j]);
                    set(r, row, self.sqrt_track * (kn.q[j] - target));
                    e.put(row, col0 + j, self.sqrt_track);
                    row += 1;
                }
            }
        }
        row
    }

    /// Second-order terms of the end-effector position cost (6.8), whose residuals stay large
    /// over the early knots of a far reach: per knot and hand, the term's exact Hessian
    /// clipped to positive semidefinite, less the `J^T J` part the Gauss-Newton Hessian has.
    /// Without them the Gauss-Newton tail converges linearly (wb-far-ee: 66 iterations).
    fn curvature(&self, work: &mut [CurvatureWork; 2], e: &mut Emit) {
        for k in 1..=self.n {
            let kn = &self.knots[k - 1];
            let col0 = (k - 1) * self.nv;
            for (i, w) in work.iter_mut().enumerate() {
                if !self.sqrt_ee_p[i].iter().any(|&w| w > 0.0) {
                    continue;
                }
                let w2 = self.sqrt_ee_p[i].map(|w| w * w);
                let cols = &self.ee_cols[i];
                let err = kn.ee_p[i] - self.ee_target_p[i];
                ee_position_hessian_into(&kn.ee_j[i], cols, &w2, &err, &mut w.exact);
                ee_position_hessian_into(&kn.ee_j[i], cols, &w2, &Vector3::zeros(), &mut w.gauss_newton);
                clip_to_psd(&mut w.exact, &mut w.vectors, &mut w.values);
                for (ia, &a) in cols.iter().enumerate() {
                    for (ib, &b) in cols.iter().enumerate().skip(ia) {
                        let correction = w.exact.get((ia, ib)).copied().unwrap_or(0.0)
                            - w.gauss_newton.get((ia, ib)).copied().unwrap_or(0.0);
                        e.put(col0 + a, col0 + b, correction);
                    }
                }
            }
        }
    }

    /// The equalities: balance 6.10 at every knot, the terminal momentum 6.22.
    fn equalities(&self, e: &mut Emit, c: &mut [f64]) -> usize {
        let nv = self.nv;
        let mut row = 0;
        let set = |c: &mut [f64], row: usize, v: f64| {
            if let Some(s) = c.get_mut(row) {
                *s = v;
            }
        };
        let mg = self.mass * self.gravity.norm();
        for k in 1..=self.n {
            let kn = &self.knots[k - 1];
            let hdot = (self.h(k) - self.h(k - 1)) / self.dt;
            let ldot = Vector3::new(hdot[0], hdot[1], hdot[2]);
            let kdot = Vector3::new(hdot[3], hdot[4], hdot[5]);
            let f = ldot - self.gravity * self.mass;
            let contact = Vector3::new(kn.q[BALL_X], kn.q[BALL_Y], 0.0);
            let u = contact - kn.com;
            let tau = u.cross(&f);
            let fx = ballbot_model::spatial::skew(&f);
            let ux = ballbot_model::spatial::skew(&u);
            for axis in 0..BALANCE_ROWS {
                set(c, row, (kdot[axis] - tau[axis]) / mg);
                for (b, off) in self.blocks(k, 3) {
                    for j in 0..nv {
                        let dl = Vector3::new(self.dhdot(k, b, 0, j), self.dhdot(k, b, 1, j), self.dhdot(k, b, 2, j));
                        // d tau = -[F]x du + [u]x dF, du = dc - dr (only at knot k).
                        let mut dtau = ux * dl;
                        if b == 0 {
                            let du = Vector3::new(
                                if j == BALL_X { 1.0 } else { 0.0 } - kn.com_jacobian[(0, j)],
                                if j == BALL_Y { 1.0 } else { 0.0 } - kn.com_jacobian[(1, j)],
                                -kn.com_jacobian[(2, j)],
                            );
                            dtau -= fx * du;
                        }
                        e.put(row, off + j, (self.dhdot(k, b, 3 + axis, j) - dtau[axis]) / mg);
                    }
                }
                row += 1;
            }
        }
        if self.terminal {
            // 6.22, h[N] = 0 and h-dot[N] = 0 (so h[N - 1] = 0), through the sufficient linear
            // condition v[N] = v[N - 1] = 0 (h = A(q) v): the robot at rest at the end.
            for k in [self.n, self.n - 1] {
                if k == 0 {
                    continue;
                }
                let kn = &self.knots[k - 1];
                for j in 0..nv {
                    set(c, row, kn.v[j]);
                    for (b, off) in self.blocks(k, 2) {
                        e.put(row, off + j, if b == 0 { 1.0 / self.dt } else { -1.0 / self.dt });
                    }
                    row += 1;
                }
            }
        }
        row
    }

    /// Contact force at knot k (6.9).
    pub fn contact_force(&self, k: usize) -> Vector3<f64> {
        let hdot = (self.h(k) - self.h(k.max(1) - 1)) / self.dt;
        Vector3::new(hdot[0], hdot[1], hdot[2]) - self.gravity * self.mass
    }
    /// Centroidal momentum and its rate at knot k.
    pub fn momentum(&self, k: usize) -> (Vector6<f64>, Vector6<f64>) {
        let hdot = if k == 0 { Vector6::zeros() } else { (self.h(k) - self.h(k - 1)) / self.dt };
        (self.h(k), hdot)
    }
}

impl Problem for WholeBody {
    fn structure(&self) -> &Structure {
        &self.structure
    }

    fn evaluate(&mut self, x: &[f64], out: &mut Evaluation) -> Result<(), PlanError> {
        // The edge of the evaluation: past it every index follows from the structure.
        if x.len() != self.structure.n {
            return Err(PlanError::Dimension { what: "iterate", expected: self.structure.n, got: x.len() });
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(PlanError::NonFiniteIterate { index });
        }
        self.update_knots(x)?;
        let mut r = std::mem::take(&mut out.residual);
        self.residuals(&mut Emit { pattern: None, values: &mut out.residual_jacobian, next: 0 }, &mut r);
        out.residual = r;
        let mut c = std::mem::take(&mut out.equality);
        self.equalities(&mut Emit { pattern: None, values: &mut out.equality_jacobian, next: 0 }, &mut c);
        out.equality = c;
        // The buffers move out for the evaluation (empty ones hold no heap memory) and back.
        let mut work = std::mem::replace(&mut self.curvature_work, [CurvatureWork::new(0), CurvatureWork::new(0)]);
        self.curvature(&mut work, &mut Emit { pattern: None, values: &mut out.curvature, next: 0 });
        self.curvature_work = work;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The clipped matrix against nalgebra's eigendecomposition, on indefinite symmetric
    /// matrices of the hand chains' size and others.
    #[test]
    fn clip_to_psd_matches_the_eigendecomposition() {
        for (m, seed) in [(1, 0.3), (2, 1.1), (5, 0.7), (12, 0.2), (12, 2.9), (19, 1.7)] {
            let a =
                DMatrix::from_fn(m, m, |i, j| ((i * 7 + j * 3) as f64 * seed).sin() + if i == j { 0.3 } else { 0.0 });
            let h = (&a + a.transpose()) * 0.5;
            let e = SymmetricEigen::new(h.clone());
            let expected = &e.eigenvectors
                * DMatrix::from_diagonal(&e.eigenvalues.map(|l| l.max(0.0)))
                * e.eigenvectors.transpose();
            let (mut got, mut v, mut l) = (h.clone(), DMatrix::zeros(m, m), vec![0.0; m]);
            clip_to_psd(&mut got, &mut v, &mut l);
            let (mut jacobi, mut v, mut l) = (h.clone(), DMatrix::zeros(m, m), vec![0.0; m]);
            clip_to_psd_jacobi(&mut jacobi, &mut v, &mut l);
            let err_jacobi = (&jacobi - &expected).abs().max();
            assert!(err_jacobi < 1e-12 * (1.0 + h.abs().max()), "m = {m}, Jacobi: {err_jacobi:e}");
            let err = (&got - &expected).abs().max();
            assert!(err < 1e-12 * (1.0 + h.abs().max()), "m = {m}: {err:e}");
            assert!(SymmetricEigen::new(got).eigenvalues.iter().all(|&l| l > -1e-12), "m = {m}: not PSD");
        }
    }
}
