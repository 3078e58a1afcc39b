//! COM-lean feed-forward `phi_m` from the full 3D centre of mass (4.5, eq. 4.15-4.19, with
//! SPEC §5's correction: the angle is `atan2(horizontal offset, height)`), payload-aware,
//! without allocation once built.
//!
//! The lean joints rotate the whole upper body rigidly about the ball centre, so the COM
//! relative to the ball centre in the (non-yawing) drive frame, `c(phi) = R(phi) c0`, with
//! `c0` the COM at zero lean for the current yaw and arm joints and `R = Ry(phi_x)
//! Rx(-phi_y)`. The lean that puts the COM over the ball is therefore closed-form and exact
//! (no fixed-point iteration): `phi_y = -atan2(c0_y, c0_z)`, `phi_x = -atan2(c0_x,
//! sqrt(c0_y^2 + c0_z^2))` (`params::equilibrium_lean_of`). Per plane this is eq. 4.17-4.19
//! with `atan2` for `acos`; the coupling of the two leans is kept exactly.

use ballbot_model::{Data, Inertia, Model};
use nalgebra::{Matrix3, Vector3};

use crate::error::BalanceError;
use crate::params::{check_ballbot, equilibrium_lean_of, BALL_X, BALL_Y, LEAN_X, LEAN_Y, MAX_NV, NB, YAW};

/// Which hand holds a payload.
pub use ballbot_model::ballbot::Arm as Hand;

/// The COM lean of one configuration.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ComLeanState {
    /// `phi_m`: the lean that puts the COM over the ball centre (rad), eq. 4.19.
    pub lean: [f64; 2],
    /// `phi_dot_m` for the given joint rates (rad/s); `phi_dot_G = -phi_dot_m`.
    pub lean_rate: [f64; 2],
    /// COM relative to the ball centre, drive frame, body upright (m).
    pub com: Vector3<f64>,
}

/// A payload attachment point: a body and a point in its frame.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Site {
    body: usize,
    point: Vector3<f64>,
}

/// The COM-lean computer: the robot model (with estimated payloads on the hands) and its workspace.
#[derive(Clone, Debug)]
pub struct ComLean {
    model: Model,
    data: Data,
    nv: usize,
    q: [f64; MAX_NV],
    sites: [Site; 2],
    /// Inertias of the two site bodies without payload.
    base: [Inertia; 2],
    payload: [f64; 2],
}

impl ComLean {
    /// The COM lean of `model` with payloads at the origins of the frames `ee_left` and `ee_right`.
    pub fn new(model: Model) -> Result<ComLean, BalanceError> {
        ComLean::with_sites(model, ("ee_left", Vector3::zeros()), ("ee_right", Vector3::zeros()))
    }

    /// The COM lean with payloads at `offset` in frame `frame`, for the left and right hand
    /// (e.g. the forearm midpoints for a plank carried on the forearms, 4.6.2.4).
    pub fn with_sites(
        model: Model,
        left: (&str, Vector3<f64>),
        right: (&str, Vector3<f64>),
    ) -> Result<ComLean, BalanceError> {
        check_ballbot(&model)?;
        let site = |(name, offset): (&str, Vector3<f64>), role: &'static str| -> Result<Site, BalanceError> {
            let id = model.frame_id(name).ok_or_else(|| BalanceError::UnknownFrame { name: name.to_owned(), role })?;
            let f = model.frames().get(id).ok_or_else(|| BalanceError::UnknownFrame { name: name.to_owned(), role })?;
            if f.body == 0 {
                return Err(BalanceError::UnknownFrame { name: name.to_owned(), role });
            }
            Ok(Site { body: f.body, point: f.placement.act_point(&offset) })
        };
        let sites = [site(left, "left payload site")?, site(right, "right payload site")?];
        let base = sites.map(|s| model.body_inertia(s.body).copied().unwrap_or_default());
        let data = Data::new(&model);
        let nv = model.nv();
        Ok(ComLean { model, data, nv, q: [0.0; MAX_NV], sites, base, payload: [0.0; 2] })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
    /// Number of arm coordinates `update` expects.
    pub fn n_arm(&self) -> usize {
        self.nv - NB
    }
    /// Current payload estimate of a hand (kg).
    pub fn payload(&self, hand: Hand) -> f64 {
        match hand {
            Hand::Left => self.payload[0],
            Hand::Right => self.payload[1],
        }
    }

    /// Set the estimated payload mass held by `hand` (a point mass at its site), e.g. every
    /// tick from the wrench estimate (eq. 4.21). No allocation: the two site bodies are
    /// recomputed from their payload-free inertias.
    pub fn set_payload(&mut self, hand: Hand, mass: f64) -> Result<(), BalanceError> {
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(BalanceError::InvalidConfig {
                field: "payload mass",
                value: mass,
                reason: "must be finite and non-negative",
            });
        }
        match hand {
            Hand::Left => self.payload[0] = mass,
            Hand::Right => self.payload[1] = mass,
        }
        self.apply_payloads()
    }

    /// Set both hands' payload estimates at once.
    pub fn set_payloads(&mut self, left: f64, right: f64) -> Result<(), BalanceError> {
        for m in [left, right] {
            if !(m.is_finite() && m >= 0.0) {
                return Err(BalanceError::InvalidConfig {
                    field: "payload mass",
                    value: m,
                    reason: "must be finite and non-negative",
                });
            }
        }
        self.payload = [left, right];
        self.apply_payloads()
    }

    fn apply_payloads(&mut self) -> Result<(), BalanceError> {
        let [s0, s1] = self.sites;
        let [b0, b1] = self.base;
        let [m0, m1] = self.payload;
        let point = |m: f64, s: &Site| Inertia::new(m, s.point, Matrix3::zeros());
        if s0.body == s1.body {
            let total = b0.add(&point(m0, &s0)).add(&point(m1, &s1));
            self.model.set_body_inertia(s0.body, total)?;
        } else {
            self.model.set_body_inertia(s0.body, b0.add(&point(m0, &s0)))?;
            self.model.set_body_inertia(s1.body, b1.add(&point(m1, &s1)))?;
        }
        Ok(())
    }

    fn load(&mut self, lean: [f64; 2], yaw: f64, arms: &[f64]) -> Result<(), BalanceError> {
        let n_arm = self.n_arm();
        if arms.len() != n_arm {
            return Err(BalanceError::DimensionMismatch {
                argument: "arm positions",
                expected: n_arm,
                got: arms.len(),
            });
        }
        self.q = [0.0; MAX_NV];
        self.q[BALL_X] = 0.0;
        self.q[BALL_Y] = 0.0;
        self.q[LEAN_X] = lean[0];
        self.q[LEAN_Y] = lean[1];
        self.q[YAW] = yaw;
        if let Some(dst) = self.q.get_mut(NB..self.nv) {
            dst.copy_from_slice(arms);
        }
        Ok(())
    }

    /// COM relative to the ball centre (world-aligned) with the body at `lean`, yaw and arm
    /// joints `arms` (left arm first). The ball's own mass sits at the centre.
    pub fn com_at(&mut self, lean: [f64; 2], yaw: f64, arms: &[f64]) -> Result<Vector3<f64>, BalanceError> {
        self.load(lean, yaw, arms)?;
        let q = self.q.get(..self.nv).unwrap_or(&[]);
        let com = self.model.center_of_mass(&mut self.data, q)?;
        let centre = self.data.joint_placement(LEAN_X).map(|x| x.trans).unwrap_or_default();
        Ok(com - centre)
    }

    /// `phi_m` for yaw and arm joints (eq. 4.15-4.19, exact closed form).
    pub fn update(&mut self, yaw: f64, arms: &[f64]) -> Result<ComLeanState, BalanceError> {
        let c = self.com_at([0.0, 0.0], yaw, arms)?;
        Ok(ComLeanState { lean: equilibrium_lean_of(&c), lean_rate: [0.0; 2], com: c })
    }

    /// `phi_m` and its rate for joint rates `yaw_rate`, `arm_rates`, through the COM Jacobian.
    pub fn update_with_rates(
        &mut self,
        yaw: f64,
        arms: &[f64],
        yaw_rate: f64,
        arm_rates: &[f64],
    ) -> Result<ComLeanState, BalanceError> {
        if arm_rates.len() != arms.len() {
            return Err(BalanceError::DimensionMismatch {
                argument: "arm rates",
                expected: arms.len(),
                got: arm_rates.len(),
            });
        }
        self.load([0.0, 0.0], yaw, arms)?;
        let q = self.q.get(..self.nv).unwrap_or(&[]);
        // One pass of the kinematics for the COM and its Jacobian.
        let (com, j) = self.model.center_of_mass_and_jacobian(&mut self.data, q)?;
        let mut c_dot = Vector3::zeros();
        for row in 0..3 {
            let mut s = j.get((row, YAW)).copied().unwrap_or(0.0) * yaw_rate;
            for (k, qd) in arm_rates.iter().enumerate() {
                s += j.get((row, NB + k)).copied().unwrap_or(0.0) * qd;
            }
            if let Some(x) = c_dot.get_mut(row) {
                *x = s;
            }
        }
        let centre = self.data.joint_placement(LEAN_X).map(|x| x.trans).unwrap_or_default();
        let c = com - centre;
        let lean = equilibrium_lean_of(&c);
        Ok(ComLeanState { lean, lean_rate: equilibrium_lean_rate(&c, &c_dot), com: c })
    }
}

/// Time derivative of `equilibrium_lean_of(c)` for `c_dot`.
pub fn equilibrium_lean_rate(c: &Vector3<f64>, c_dot: &Vector3<f64>) -> [f64; 2] {
    let yz = c.y * c.y + c.z * c.z;
    let rho = yz.sqrt();
    if rho.is_nan() || rho <= 0.0 {
        return [0.0, 0.0];
    }
    let phi_y_dot = -(c.z * c_dot.y - c.y * c_dot.z) / yz;
    let rho_dot = (c.y * c_dot.y + c.z * c_dot.z) / rho;
    let phi_x_dot = -(rho * c_dot.x - c.x * rho_dot) / (c.x * c.x + yz);
    [phi_x_dot, phi_y_dot]
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballbot_model::ballbot::Variant;

    fn com_lean(urdf: &str) -> ComLean {
        ComLean::new(Model::from_urdf_str(urdf).unwrap_or_else(|e| panic!("{e}"))).unwrap_or_else(|e| panic!("{e}"))
    }

    const URDF7: &str = Variant::SevenDof.urdf();
    const URDF2: &str = Variant::TwoDof.urdf();

    #[test]
    fn at_phi_m_the_com_is_over_the_ball() {
        let mut c = com_lean(URDF7);
        let arms: Vec<f64> =
            (0..14).map(|k| 0.3 * (k as f64 * 1.7).sin() + if k % 7 == 0 { 1.2 } else { 0.0 }).collect();
        for (yaw, left, right) in [(0.0, 0.0, 0.0), (0.7, 5.0, 0.0), (-2.0, 2.0, 7.5)] {
            c.set_payloads(left, right).unwrap_or_else(|e| panic!("{e}"));
            let s = c.update(yaw, &arms).unwrap_or_else(|e| panic!("{e}"));
            let w = c.com_at(s.lean, yaw, &arms).unwrap_or_else(|e| panic!("{e}"));
            assert!(w.x.abs() < 1e-9 && w.y.abs() < 1e-9, "{w:?} at {:?}", s.lean);
            assert!(s.lean.iter().all(|l| l.abs() > 1e-4));
        }
    }

    #[test]
    fn readme_checks_of_the_shipped_robots() {
        // robots/README.md: 7-DOF zero pose -0.079 deg; one arm forward (left_j1 = 90 deg)
        // -2.06 deg; 2-DOF with its 0.5 kg tubes, 7.5 kg per hand, both j1 = 90 deg: -6.288 deg.
        let mut c = com_lean(URDF7);
        let mut arms = [0.0; 14];
        let z = c.update(0.0, &arms).unwrap_or_else(|e| panic!("{e}"));
        assert!((z.lean[0].to_degrees() + 0.079).abs() < 1e-3, "{:?}", z.lean);
        arms[0] = std::f64::consts::FRAC_PI_2;
        let one = c.update(0.0, &arms).unwrap_or_else(|e| panic!("{e}"));
        assert!((one.lean[0].to_degrees() + 2.06).abs() < 5e-3, "{:?}", one.lean);
        let mut c2 = com_lean(URDF2);
        c2.set_payloads(7.5, 7.5).unwrap_or_else(|e| panic!("{e}"));
        let a = std::f64::consts::FRAC_PI_2;
        let s = c2.update(0.0, &[a, 0.0, a, 0.0]).unwrap_or_else(|e| panic!("{e}"));
        assert!((s.lean[0].to_degrees() + 6.288).abs() < 1e-3 && s.lean[1].abs() < 1e-12, "{:?}", s.lean);
    }

    #[test]
    fn lean_rate_is_the_derivative_of_the_lean() {
        let mut c = com_lean(URDF7);
        c.set_payload(Hand::Right, 3.0).unwrap_or_else(|e| panic!("{e}"));
        let arms: Vec<f64> = (0..14).map(|k| 0.2 * k as f64 - 1.0).collect();
        let rates: Vec<f64> = (0..14).map(|k| 0.5 - 0.07 * k as f64).collect();
        let (yaw, yaw_rate) = (0.4, 0.3);
        let s = c.update_with_rates(yaw, &arms, yaw_rate, &rates).unwrap_or_else(|e| panic!("{e}"));
        let h = 1e-6;
        let plus: Vec<f64> = arms.iter().zip(&rates).map(|(q, v)| q + h * v).collect();
        let minus: Vec<f64> = arms.iter().zip(&rates).map(|(q, v)| q - h * v).collect();
        let lp = c.update(yaw + h * yaw_rate, &plus).unwrap_or_else(|e| panic!("{e}")).lean;
        let lm = c.update(yaw - h * yaw_rate, &minus).unwrap_or_else(|e| panic!("{e}")).lean;
        for k in 0..2 {
            let fd = (lp[k] - lm[k]) / (2.0 * h);
            assert!((fd - s.lean_rate[k]).abs() < 1e-7, "{fd} vs {}", s.lean_rate[k]);
        }
    }

    #[test]
    fn bad_payload_and_sites_are_typed_errors() {
        let mut c = com_lean(URDF7);
        assert!(matches!(c.set_payload(Hand::Left, -1.0), Err(BalanceError::InvalidConfig { .. })));
        assert!(matches!(c.update(0.0, &[0.0; 3]), Err(BalanceError::DimensionMismatch { .. })));
        let m = Model::from_urdf_str(URDF7).unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(
            ComLean::with_sites(m, ("nope", Vector3::zeros()), ("ee_right", Vector3::zeros())),
            Err(BalanceError::UnknownFrame { .. })
        ));
    }
}
