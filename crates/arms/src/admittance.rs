//! Task-space admittance of one arm on a fixed base (4.4.2, Fig. 4.16, eq. 4.6): reference
//! dynamics driven by the external wrench, integrated to joint references for the joint
//! controller (eq. 4.1).
//!
//! `ẍ_ref = M_d^-1 [ -D_d ė - K_s e + F_virt + F_ext ]` with `e = X_ref - X_des`,
//! `ė = Ẋ_ref - Ẋ_des` (eq. 4.6, the orientation part of `e` the error of eqs. 4.8-4.9), Euler
//! integrated to `Ẋ_ref`, `X_ref`; the joint references follow by the damped pseudo-inverse of
//! the arm's fixed-base Jacobian at the reference joints, with a closed-loop correction of the
//! drift between `X_ref` and the forward kinematics of `q_ref`:
//! `q̇_ref = J^+ (Ẋ_ref + K_c (X_ref - FK(q_ref)))`, `q_ref += q̇_ref dt` ("integrated using
//! Euler integration", 4.4.2).

use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector3, Vector6};

use crate::error::{check_vector, positive, ArmsError};
use crate::pose::{pose_error, Pose, PoseSample};

type Vec7 = SVector<f64, 7>;

/// Configuration of [`Admittance`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdmittanceConfig {
    /// `M_d`, `D_d`, `K_s` of eq. 4.6 (diagonal, `[linear; angular]`).
    pub inertia: Vector6<f64>,
    pub damping: Vector6<f64>,
    pub stiffness: Vector6<f64>,
    /// Period (s).
    pub dt: f64,
    /// Damping of the pseudo-inverse (m): the joint rates stay bounded near singularities.
    pub pseudo_inverse_damping: f64,
    /// Drift correction gain `K_c` (1/s).
    pub drift_gain: f64,
    /// Joint rate limit (rad/s), a documented saturation of `q̇_ref`.
    pub max_joint_rate: f64,
}

/// Joint references of one tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdmittanceOutput {
    pub q_ref: Vec7,
    pub qd_ref: Vec7,
    /// The reference pose and twist of eq. 4.6.
    pub pose: Pose,
    pub twist: Vector6<f64>,
}

/// The admittance reference of one arm.
#[derive(Clone, Copy, Debug)]
pub struct Admittance {
    config: AdmittanceConfig,
    pose: Pose,
    twist: Vector6<f64>,
    q_ref: Vec7,
    qd_ref: Vec7,
}

impl Admittance {
    /// Start at rest at joint references `q` whose end-effector pose is `pose`.
    pub fn new(config: AdmittanceConfig, q: Vec7, pose: Pose) -> Result<Admittance, ArmsError> {
        check_vector("inertia", &config.inertia, true)?;
        check_vector("damping", &config.damping, true)?;
        check_vector("stiffness", &config.stiffness, true)?;
        for (index, &m) in config.inertia.iter().enumerate() {
            if m <= 0.0 {
                return Err(ArmsError::OutOfRange { field: "inertia", index, value: m, reason: "must be positive" });
            }
        }
        positive("dt", config.dt)?;
        positive("pseudo_inverse_damping", config.pseudo_inverse_damping)?;
        positive("max_joint_rate", config.max_joint_rate)?;
        if !(config.drift_gain.is_finite() && config.drift_gain >= 0.0 && config.drift_gain * config.dt < 1.0) {
            return Err(ArmsError::OutOfRange {
                field: "drift_gain",
                index: 0,
                value: config.drift_gain,
                reason: "must be non-negative with drift_gain * dt < 1",
            });
        }
        check_vector("q", &q, false)?;
        Ok(Admittance { config, pose, twist: Vector6::zeros(), q_ref: q, qd_ref: Vec7::zeros() })
    }

    /// The joint references now.
    pub fn q_ref(&self) -> &Vec7 {
        &self.q_ref
    }

    /// One tick: desired pose `desired`, measured external wrench `f_ext`, virtual wrench
    /// `f_virt`, and the fixed-base arm Jacobian and end-effector pose at `q_ref` (the caller
    /// evaluates them on the model). Non-finite inputs hold the references.
    pub fn step(
        &mut self,
        desired: &PoseSample,
        f_ext: &Vector6<f64>,
        f_virt: &Vector6<f64>,
        jacobian: &SMatrix<f64, 6, 7>,
        pose_at_q_ref: &Pose,
    ) -> AdmittanceOutput {
        let finite = desired.pose.is_finite()
            && desired
                .twist
                .iter()
                .chain(f_ext.iter())
                .chain(f_virt.iter())
                .chain(jacobian.iter())
                .all(|x| x.is_finite())
            && pose_at_q_ref.is_finite();
        if finite {
            let c = &self.config;
            // e = X_ref - X_des (eq. 4.6), i.e. minus the error toward the desired pose.
            let e = -pose_error(&self.pose, &desired.pose);
            let ed = self.twist - desired.twist;
            let xdd = (-c.damping.component_mul(&ed) - c.stiffness.component_mul(&e) + f_virt + f_ext)
                .component_div(&c.inertia);
            self.twist += xdd * c.dt;
            let v = Vector3::new(self.twist[0], self.twist[1], self.twist[2]);
            let w = Vector3::new(self.twist[3], self.twist[4], self.twist[5]);
            self.pose.position += v * c.dt;
            self.pose.orientation = UnitQuaternion::from_scaled_axis(w * c.dt) * self.pose.orientation;
            let drift = pose_error(pose_at_q_ref, &self.pose);
            let xd_cmd = self.twist + drift * c.drift_gain;
            let jjt = jacobian * jacobian.transpose()
                + SMatrix::<f64, 6, 6>::identity() * (c.pseudo_inverse_damping * c.pseudo_inverse_damping);
            if let Some(chol) = jjt.cholesky() {
                let mut qd = jacobian.transpose() * chol.solve(&xd_cmd);
                let peak = qd.amax();
                if peak > c.max_joint_rate {
                    qd *= c.max_joint_rate / peak;
                }
                if qd.iter().all(|x| x.is_finite()) {
                    self.qd_ref = qd;
                    self.q_ref += qd * c.dt;
                }
            }
        }
        AdmittanceOutput { q_ref: self.q_ref, qd_ref: self.qd_ref, pose: self.pose, twist: self.twist }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::at_rest;

    /// A 7-joint chain whose end effector moves as `x = A q` (linear, for the test).
    fn linear_arm() -> SMatrix<f64, 6, 7> {
        SMatrix::<f64, 6, 7>::from_fn(|r, c| {
            if r == c {
                1.0
            } else if c == 6 {
                0.2
            } else {
                0.0
            }
        })
    }

    fn config() -> AdmittanceConfig {
        AdmittanceConfig {
            inertia: Vector6::from_element(2.0),
            damping: Vector6::from_element(40.0),
            stiffness: Vector6::new(200.0, 200.0, 200.0, 20.0, 20.0, 20.0),
            dt: 0.004,
            pseudo_inverse_damping: 1e-3,
            drift_gain: 20.0,
            max_joint_rate: 2.0,
        }
    }

    fn pose_of(a: &SMatrix<f64, 6, 7>, q: &Vec7) -> Pose {
        let x = a * q;
        Pose::new(Vector3::new(x[0], x[1], x[2]), UnitQuaternion::from_scaled_axis(Vector3::new(x[3], x[4], x[5])))
    }

    #[test]
    fn yields_by_f_over_k_and_tracks_the_desired_pose() {
        let a = linear_arm();
        let start = Pose::new(Vector3::zeros(), UnitQuaternion::identity());
        let mut adm = Admittance::new(config(), Vec7::zeros(), start).unwrap();
        let goal = at_rest(Pose::new(Vector3::new(0.1, -0.05, 0.02), UnitQuaternion::identity()));
        let push = Vector6::new(0.0, 0.0, 10.0, 0.0, 0.0, 0.0);
        let mut out = adm.step(&goal, &push, &Vector6::zeros(), &a, &start);
        for _ in 0..2000 {
            let p = pose_of(&a, &out.q_ref);
            out = adm.step(&goal, &push, &Vector6::zeros(), &a, &p);
        }
        // Steady state of eq. 4.6: K_s e = F_ext.
        let expected = goal.pose.position + Vector3::new(0.0, 0.0, 10.0 / 200.0);
        assert!((out.pose.position - expected).norm() < 1e-6, "{}", out.pose.position);
        // The joint references realise the reference pose.
        assert!((pose_of(&a, &out.q_ref).position - out.pose.position).norm() < 1e-4);
    }

    #[test]
    fn rejects_bad_gains_and_holds_on_nan() {
        let mut c = config();
        c.inertia[2] = 0.0;
        assert!(Admittance::new(c, Vec7::zeros(), Pose::new(Vector3::zeros(), UnitQuaternion::identity())).is_err());
        let a = linear_arm();
        let start = Pose::new(Vector3::zeros(), UnitQuaternion::identity());
        let mut adm = Admittance::new(config(), Vec7::zeros(), start).unwrap();
        let nan = Vector6::from_element(f64::NAN);
        let out = adm.step(&at_rest(start), &nan, &Vector6::zeros(), &a, &start);
        assert_eq!(out.q_ref, Vec7::zeros());
    }
}
