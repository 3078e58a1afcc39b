//! End-effector wrench from the residual (4.4.3, eq. 4.13) and payload mass from it (eq. 4.21).
//!
//! `W = J^T† r - W_0`, with `J^T† = (J J^T)^-1 J` the pseudo-inverse of `J^T` (6 x N,
//! `J` 6 x N of full row rank) and `W_0` the estimate when the estimator was tared (at start,
//! or on [`WrenchEstimator::tare`]), then a moving average of `L` samples. Near a singular
//! configuration `J J^T` is regularised by `lambda^2 I` (damped least squares) once its
//! smallest eigenvalue falls below `lambda^2`: the estimate saturates instead of blowing up,
//! and the output says so.

use nalgebra::{SMatrix, SVector, Vector3, Vector6};

use crate::error::{non_negative, EstimationError};
use crate::filter::MovingAverage;

/// One wrench estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchEstimate {
    /// `[force; moment]` the environment applies at the end effector (world-aligned).
    pub wrench: Vector6<f64>,
    /// The pseudo-inverse was damped (singular configuration).
    pub damped: bool,
}

/// Wrench estimator of an `N`-joint chain with an `L`-sample moving average.
#[derive(Clone, Copy, Debug)]
pub struct WrenchEstimator<const N: usize, const L: usize> {
    damping: f64,
    bias: Vector6<f64>,
    tare_next: bool,
    filter: MovingAverage<6, L>,
    last: WrenchEstimate,
}

impl<const N: usize, const L: usize> WrenchEstimator<N, L> {
    /// Estimator with damping `lambda` (N m / N, the singular-value floor of `J`).
    pub fn new(damping: f64) -> Result<Self, EstimationError> {
        Ok(WrenchEstimator {
            damping: non_negative("damping", damping)?,
            bias: Vector6::zeros(),
            tare_next: true,
            filter: MovingAverage::new(),
            last: WrenchEstimate { wrench: Vector6::zeros(), damped: false },
        })
    }

    /// Take the next raw estimate as the bias `W_0` (eq. 4.13) and restart the filter.
    pub fn tare(&mut self) {
        self.tare_next = true;
    }

    /// One sample: residual `r` (the joint torque of the external wrench) and the end
    /// effector's Jacobian `J` (6 x N) at this configuration.
    pub fn step(&mut self, residual: &SVector<f64, N>, jacobian: &SMatrix<f64, 6, N>) -> WrenchEstimate {
        let jjt = jacobian * jacobian.transpose();
        let lambda2 = self.damping * self.damping;
        // Every eigenvalue of J J^T is above lambda^2 iff J J^T - lambda^2 I is positive definite.
        let shift = SMatrix::<f64, 6, 6>::identity() * lambda2;
        let damped = (jjt - shift).cholesky().is_none();
        let a = if damped { jjt + shift } else { jjt };
        let Some(chol) = a.cholesky() else {
            return WrenchEstimate { damped: true, ..self.last };
        };
        // eq. 4.13: W = (J J^T)^-1 J r - W_0.
        let raw = chol.solve(&(jacobian * residual));
        if !raw.iter().all(|x| x.is_finite()) {
            return WrenchEstimate { damped: true, ..self.last };
        }
        if self.tare_next {
            self.bias = raw;
            self.filter = MovingAverage::new();
            self.tare_next = false;
        }
        let wrench = self.filter.step(&(raw - self.bias));
        self.last = WrenchEstimate { wrench, damped };
        self.last
    }

    /// The last estimate.
    pub fn last(&self) -> WrenchEstimate {
        self.last
    }
    /// The bias `W_0`.
    pub fn bias(&self) -> Vector6<f64> {
        self.bias
    }
}

/// Payload mass from the estimated force (eq. 4.21, `m = F_z / g` with `z` along gravity):
/// a load of mass `m` pulls the hand with `F = m g`, so `m = F . g / |g|^2`.
pub fn payload_mass(force: &Vector3<f64>, gravity: &Vector3<f64>) -> f64 {
    let g2 = gravity.norm_squared();
    if g2 > 0.0 {
        force.dot(gravity) / g2
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_the_wrench_of_a_redundant_chain_and_removes_the_bias() {
        // A 7 x 6 full-rank J^T; r = J^T F + bias torques.
        let j =
            SMatrix::<f64, 6, 7>::from_fn(|r, c| ((r * 7 + c) as f64 * 0.37).sin() + if r == c { 2.0 } else { 0.0 });
        let f = Vector6::new(1.0, -2.0, 30.0, 0.1, 0.2, -0.3);
        let bias = SVector::<f64, 7>::from_fn(|i, _| 0.05 * i as f64);
        let mut est = WrenchEstimator::<7, 4>::new(1e-3).unwrap();
        est.step(&bias, &j);
        let mut w = Vector6::zeros();
        for _ in 0..4 {
            w = est.step(&(j.transpose() * f + bias), &j).wrench;
        }
        assert!((w - f).norm() < 1e-9, "{w}");
    }

    #[test]
    fn a_singular_jacobian_is_damped_not_inverted() {
        let mut j = SMatrix::<f64, 6, 7>::zeros();
        for i in 0..5 {
            j[(i, i)] = 1.0;
        }
        let mut est = WrenchEstimator::<7, 1>::new(0.05).unwrap();
        est.step(&SVector::zeros(), &j);
        let out = est.step(&SVector::from_element(1.0), &j);
        assert!(out.damped);
        assert!(out.wrench.iter().all(|x| x.is_finite()));
        assert!(out.wrench[5].abs() < 1e-12);
    }

    #[test]
    fn mass_is_the_force_along_gravity() {
        let g = Vector3::new(0.0, 0.0, -9.81);
        assert!((payload_mass(&Vector3::new(0.3, 0.0, -2.0 * 9.81), &g) - 2.0).abs() < 1e-12);
    }
}
