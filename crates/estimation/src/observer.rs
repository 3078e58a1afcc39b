//! Residual momentum observers (4.4.3, eq. 4.12 in the standard form of De Luca et al. 2006,
//! SPEC.md §5) and the rigid-body terms they read.
//!
//! With `M q̈ + C q̇ + g = tau_m + tau_ext` the generalised momentum `p = M q̇` obeys
//! `ṗ = tau_m + C^T q̇ - g + tau_ext` (because `Ṁ = C + C^T`), so the residual
//!
//! `r = K [ p(t) - p(0) - int_0^t (tau_m + C^T q̇ - g + r) ds ]`
//!
//! obeys `ṙ = K (tau_ext - r)`: a first-order low-pass of the joint torque `tau_ext = J^T F`
//! of the wrench `F` the environment applies, without joint accelerations. Two versions:
//!
//! - per arm, on the fixed-base arm model ([`RigidBodyTerms::fixed_base`]): the body is taken
//!   as the arm's fixed base (4.4.3), so body motion shows in the residual;
//! - whole floating-base model (beyond the thesis): the 19 coordinates with the measured base
//!   motion (ball velocity from odometry, lean and yaw rates from the IMU), so that leaning and
//!   rolling are momentum, not contact. Its base rows also need the drive's generalised forces
//!   ([`drive_generalised_forces`]).
//!
//! The discrete form integrates with the previous residual (explicit Euler), so the error obeys
//! `e_k = (1 - K dt) e_{k-1}`: `K dt < 1` is required (checked) for a monotone response.

use ballbot_model::ballbot::{ARM0, BALL_X, BALL_Y, LEAN_X, LEAN_Y, MAX_NV, NB};
use ballbot_model::{Data, Model, ModelError};
use nalgebra::{SMatrix, SVector, Vector3};

use crate::error::{positive, EstimationError};

/// Coordinates of the whole 7-DOF ballbot (eq. 5.3).
pub const NV: usize = MAX_NV;
/// Joints of one arm.
pub const ARM_DOF: usize = 7;

/// The discrete residual momentum observer of `N` coordinates (eq. 4.12, standard form).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResidualObserver<const N: usize> {
    gain: SVector<f64, N>,
    dt: f64,
    p0: SVector<f64, N>,
    integral: SVector<f64, N>,
    residual: SVector<f64, N>,
    started: bool,
    rejected: u64,
}

/// One sample of the observer's inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResidualInput<const N: usize> {
    /// Generalised momentum `p = M(q) q̇`.
    pub momentum: SVector<f64, N>,
    /// Measured (or commanded) generalised input forces `tau_m`.
    pub torque: SVector<f64, N>,
    /// `C(q, q̇)^T q̇`.
    pub coriolis_transpose_v: SVector<f64, N>,
    /// Gravity torques `g(q)`.
    pub gravity: SVector<f64, N>,
}

impl<const N: usize> ResidualObserver<N> {
    /// Observer with per-coordinate gains `gain` (1/s, the cut-off frequencies of eq. 4.12)
    /// sampled every `dt` seconds; `gain * dt < 1`.
    pub fn new(gain: SVector<f64, N>, dt: f64) -> Result<Self, EstimationError> {
        let dt = positive("dt", dt)?;
        for &k in gain.iter() {
            positive("gain", k)?;
            if k * dt >= 1.0 {
                return Err(EstimationError::OutOfRange {
                    field: "gain",
                    value: k,
                    reason: "gain * dt must be below 1",
                });
            }
        }
        Ok(ResidualObserver {
            gain,
            dt,
            p0: SVector::zeros(),
            integral: SVector::zeros(),
            residual: SVector::zeros(),
            started: false,
            rejected: 0,
        })
    }

    /// One sample; returns the residual `r ≈ tau_ext`. The first sample sets `p(0)`. A sample
    /// with a non-finite entry is skipped (the residual holds) and counted.
    pub fn step(&mut self, input: &ResidualInput<N>) -> SVector<f64, N> {
        let finite = |v: &SVector<f64, N>| v.iter().all(|x| x.is_finite());
        if !(finite(&input.momentum)
            && finite(&input.torque)
            && finite(&input.coriolis_transpose_v)
            && finite(&input.gravity))
        {
            self.rejected += 1;
            return self.residual;
        }
        if !self.started {
            self.p0 = input.momentum;
            self.started = true;
        } else {
            self.integral += (input.torque + input.coriolis_transpose_v - input.gravity + self.residual) * self.dt;
        }
        // eq. 4.12 (De Luca et al. 2006): r = K [p - p(0) - int (tau_m + C^T q̇ - g + r)].
        self.residual = self.gain.component_mul(&(input.momentum - self.p0 - self.integral));
        self.residual
    }

    /// The last residual.
    pub fn residual(&self) -> SVector<f64, N> {
        self.residual
    }
    /// Start again at the next sample.
    pub fn reset(&mut self) {
        self.started = false;
        self.integral = SVector::zeros();
        self.residual = SVector::zeros();
    }
    /// Samples skipped because of non-finite inputs.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// Mass matrix, gravity, nonlinear effects and `C^T q̇` of the whole 19-DOF model at one
/// configuration, in fixed-size storage (computed once a tick and shared by the observers and
/// the task-space controllers).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBodyTerms {
    pub mass: SMatrix<f64, NV, NV>,
    pub gravity: SVector<f64, NV>,
    /// `h(q, q̇) = C q̇ + g` (eq. 5.4).
    pub nonlinear: SVector<f64, NV>,
    /// `C(q, q̇)^T q̇` of the floating-base model.
    pub coriolis_transpose_v: SVector<f64, NV>,
    /// `C(q, q̇_a)^T q̇_a` with the base at rest (the arms' fixed-base model).
    pub coriolis_transpose_v_fixed: SVector<f64, NV>,
    /// The velocity with the base at rest.
    pub v_fixed: SVector<f64, NV>,
    pub v: SVector<f64, NV>,
}

impl Default for RigidBodyTerms {
    fn default() -> Self {
        RigidBodyTerms {
            mass: SMatrix::zeros(),
            gravity: SVector::zeros(),
            nonlinear: SVector::zeros(),
            coriolis_transpose_v: SVector::zeros(),
            coriolis_transpose_v_fixed: SVector::zeros(),
            v_fixed: SVector::zeros(),
            v: SVector::zeros(),
        }
    }
}

impl RigidBodyTerms {
    /// Fill every term at `(q, v)` (19 entries each) with one pass of `model`'s kinematics in
    /// `data` ([`Model::compute_all_terms`]); `data` keeps them for the frame Jacobians of the
    /// same tick ([`Model::frame_jacobian_at_terms`]).
    pub fn update(&mut self, model: &Model, data: &mut Data, q: &[f64], v: &[f64]) -> Result<(), ModelError> {
        if model.nv() != NV {
            return Err(ModelError::DimensionMismatch { argument: "model nv", expected: NV, got: model.nv() });
        }
        model.compute_all_terms(data, q, v)?;
        self.update_at_terms(model, data, v)
    }

    /// Copy every term from `model.compute_all_terms(data, q, v)` already in `data` (the tick's
    /// one pass, shared with the other readers); `data` keeps them readable.
    pub fn update_at_terms(&mut self, model: &Model, data: &mut Data, v: &[f64]) -> Result<(), ModelError> {
        if model.nv() != NV {
            return Err(ModelError::DimensionMismatch { argument: "model nv", expected: NV, got: model.nv() });
        }
        if v.len() != NV {
            return Err(ModelError::DimensionMismatch { argument: "v", expected: NV, got: v.len() });
        }
        self.v.copy_from_slice(v);
        self.v_fixed = self.v;
        self.v_fixed.fixed_rows_mut::<NB>(0).fill(0.0);
        let v_fixed = self.v_fixed;
        // Checks first that `data` is the model's and holds the terms.
        self.coriolis_transpose_v_fixed.copy_from(model.coriolis_transpose_v_at_terms(data, v_fixed.as_slice())?);
        self.mass.copy_from(&data.mass_matrix);
        self.gravity.copy_from(&data.gravity);
        self.nonlinear.copy_from(&data.nle);
        self.coriolis_transpose_v.copy_from(&data.coriolis_transpose_v);
        Ok(())
    }

    /// Momentum, `C^T q̇` and gravity of one arm's fixed-base model (rows and columns of the
    /// arm's joints, base at rest).
    pub fn fixed_base(&self, arm_first: usize, torque: SVector<f64, ARM_DOF>) -> ResidualInput<ARM_DOF> {
        let m = self.mass.fixed_view::<ARM_DOF, ARM_DOF>(arm_first, arm_first);
        let va = self.v.fixed_rows::<ARM_DOF>(arm_first);
        ResidualInput {
            momentum: m * va,
            torque,
            coriolis_transpose_v: self.coriolis_transpose_v_fixed.fixed_rows::<ARM_DOF>(arm_first).into_owned(),
            gravity: self.gravity.fixed_rows::<ARM_DOF>(arm_first).into_owned(),
        }
    }

    /// Inputs of the whole floating-base observer with generalised input forces `torque`.
    pub fn floating_base(&self, torque: SVector<f64, NV>) -> ResidualInput<NV> {
        ResidualInput {
            momentum: self.mass * self.v,
            torque,
            coriolis_transpose_v: self.coriolis_transpose_v,
            gravity: self.gravity,
        }
    }
}

/// First coordinate of an arm (left first, eq. 5.3).
pub fn arm_first(right: bool) -> usize {
    if right {
        ARM0 + ARM_DOF
    } else {
        ARM0
    }
}

/// Generalised forces on the base coordinates of the drive torques `drive` (N m; index 0 rolls
/// the ball toward +x) at lean `lean`: the drive acts on the ball and, reacted, on the inverse
/// mouse-ball drive (IMBD, the body frame before the yaw bearing, `R = Ry(lean_x) Rx(-lean_y)`);
/// the yaw torque acts on the yaw coordinate.
pub fn drive_generalised_forces(
    lean: [f64; 2],
    ball_radius: f64,
    drive: [f64; 2],
    yaw_torque: f64,
) -> SVector<f64, NB> {
    let (sx, cx) = lean[0].sin_cos();
    let (sy, cy) = lean[1].sin_cos();
    let e_x = Vector3::new(cx, 0.0, -sx);
    let e_y = Vector3::new(-sy * sx, cy, -sy * cx);
    let tw = e_y * drive[0] - e_x * drive[1];
    let mut out = SVector::<f64, NB>::zeros();
    out[BALL_X] = tw.y / ball_radius;
    out[BALL_Y] = -tw.x / ball_radius;
    out[LEAN_X] = -tw.y;
    out[LEAN_Y] = tw.dot(&e_x);
    out[NB - 1] = yaw_torque;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residual_is_a_first_order_lag_of_a_constant_external_torque() {
        // One coordinate, M = 2, no gravity: p grows by tau_ext dt each step.
        let dt = 0.002;
        let k = 50.0;
        let mut obs = ResidualObserver::<1>::new(SVector::from([k]), dt).unwrap();
        let tau_ext = 3.0;
        let mut p = 0.0;
        let mut r = 0.0;
        for i in 0..1000 {
            r = obs.step(&ResidualInput {
                momentum: SVector::from([p]),
                torque: SVector::from([0.5]),
                coriolis_transpose_v: SVector::zeros(),
                gravity: SVector::zeros(),
            })[0];
            p += (0.5 + tau_ext) * dt;
            if i == (1.0 / (k * dt)) as usize {
                // One time constant: about 63% of the step.
                assert!((r / tau_ext - 0.63).abs() < 0.03, "r = {r}");
            }
        }
        assert!((r - tau_ext).abs() < 1e-9, "r = {r}");
    }

    #[test]
    fn gains_must_keep_the_discrete_observer_monotone() {
        assert!(ResidualObserver::<2>::new(SVector::from([10.0, 600.0]), 0.002).is_err());
        assert!(ResidualObserver::<2>::new(SVector::from([10.0, -1.0]), 0.002).is_err());
        assert!(ResidualObserver::<2>::new(SVector::from([10.0, 100.0]), 0.0).is_err());
    }

    #[test]
    fn a_non_finite_sample_is_skipped() {
        let mut obs = ResidualObserver::<1>::new(SVector::from([20.0]), 0.002).unwrap();
        let good = ResidualInput {
            momentum: SVector::from([0.0]),
            torque: SVector::from([1.0]),
            coriolis_transpose_v: SVector::zeros(),
            gravity: SVector::zeros(),
        };
        obs.step(&good);
        let r = obs.step(&good);
        let bad = ResidualInput { torque: SVector::from([f64::NAN]), ..good };
        assert_eq!(obs.step(&bad), r);
        assert_eq!(obs.rejected(), 1);
    }

    #[test]
    fn drive_forces_at_zero_lean_push_the_ball_and_react_on_the_lean() {
        let f = drive_generalised_forces([0.0, 0.0], 0.185, [1.0, 0.0], 0.5);
        assert!((f[BALL_X] - 1.0 / 0.185).abs() < 1e-12);
        assert!((f[LEAN_X] + 1.0).abs() < 1e-12);
        assert_eq!(f[NB - 1], 0.5);
    }
}
