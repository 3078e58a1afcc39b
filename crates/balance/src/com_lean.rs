//! COM-lean feed-forward `phi_m` from the full 3D centre of mass (4.5, eq. 4.15-4.19, with
//! SPEC §5's correction: the angle is `atan2(horizontal offset, height)`), payload-aware,
//! read from the tick's rigid-body terms without allocation.
//!
//! The lean joints rotate the whole upper body rigidly about the ball centre, so the COM
//! relative to the ball centre in the (non-yawing) drive frame, `c(phi) = R(phi) c0`, with
//! `c0` the COM at zero lean for the current yaw and arm joints and `R = Ry(phi_x)
//! Rx(-phi_y)`. `c0 = R(phi)^T c(phi)` at the measured lean is therefore exact, and the lean
//! that puts the COM over the ball is closed-form and exact (no fixed-point iteration):
//! `phi_y = -atan2(c0_y, c0_z)`, `phi_x = -atan2(c0_x, sqrt(c0_y^2 + c0_z^2))`
//! (`params::equilibrium_lean_of`). Per plane this is eq. 4.17-4.19 with `atan2` for `acos`;
//! the coupling of the two leans is kept exactly. The payloads are point masses at their sites,
//! added to the COM sums analytically: the robot's model is never copied or changed.

use ballbot_model::{Data, Model, PointMass};
use nalgebra::{Matrix3, Vector3};

use crate::error::BalanceError;
use crate::params::{check_ballbot, equilibrium_lean_of, LEAN_X, LEAN_Y, NB, YAW};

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

/// The COM-lean computer: the payload sites of the robot and the estimated payloads on them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ComLean {
    nv: usize,
    sites: [Site; 2],
    payload: [f64; 2],
    /// World orientation of the lean body with the body upright (from the joint placements).
    upright: Matrix3<f64>,
}

impl ComLean {
    /// The COM lean of `model` with payloads at the origins of the frames `ee_left` and `ee_right`.
    pub fn new(model: &Model) -> Result<ComLean, BalanceError> {
        ComLean::with_sites(model, ("ee_left", Vector3::zeros()), ("ee_right", Vector3::zeros()))
    }

    /// The COM lean with payloads at `offset` in frame `frame`, for the left and right hand
    /// (e.g. the forearm midpoints for a plank carried on the forearms, 4.6.2.4).
    pub fn with_sites(
        model: &Model,
        left: (&str, Vector3<f64>),
        right: (&str, Vector3<f64>),
    ) -> Result<ComLean, BalanceError> {
        check_ballbot(model)?;
        let site = |(name, offset): (&str, Vector3<f64>), role: &'static str| -> Result<Site, BalanceError> {
            let id = model.frame_id(name).ok_or_else(|| BalanceError::UnknownFrame { name: name.to_owned(), role })?;
            let f = model.frames().get(id).ok_or_else(|| BalanceError::UnknownFrame { name: name.to_owned(), role })?;
            if f.body == 0 {
                return Err(BalanceError::UnknownFrame { name: name.to_owned(), role });
            }
            Ok(Site { body: f.body, point: f.placement.act_point(&offset) })
        };
        let sites = [site(left, "left payload site")?, site(right, "right payload site")?];
        let nv = model.nv();
        let mut data = Data::new(model);
        model.forward_kinematics(&mut data, &vec![0.0; nv])?;
        let upright = data.joint_placement(LEAN_Y).map_or_else(Matrix3::identity, |x| x.rot);
        Ok(ComLean { nv, sites, payload: [0.0; 2], upright })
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
    /// tick from the wrench estimate (eq. 4.21).
    pub fn set_payload(&mut self, hand: Hand, mass: f64) -> Result<(), BalanceError> {
        check_payload(mass)?;
        match hand {
            Hand::Left => self.payload[0] = mass,
            Hand::Right => self.payload[1] = mass,
        }
        Ok(())
    }

    /// Set both hands' payload estimates at once.
    pub fn set_payloads(&mut self, left: f64, right: f64) -> Result<(), BalanceError> {
        check_payload(left)?;
        check_payload(right)?;
        self.payload = [left, right];
        Ok(())
    }

    /// `phi_m` and its rate (eq. 4.15-4.19, exact closed form) at the configuration of the
    /// terms `model.compute_all_terms(data, q, v)` of this tick, for the yaw rate and arm joint
    /// rates `yaw_rate`, `arm_rates` (left arm first), through the COM Jacobian with the payloads.
    /// `data` keeps the terms; its COM and COM Jacobian are overwritten.
    pub fn update(
        &self,
        model: &Model,
        data: &mut Data,
        yaw_rate: f64,
        arm_rates: &[f64],
    ) -> Result<ComLeanState, BalanceError> {
        if model.nv() != self.nv {
            return Err(BalanceError::DimensionMismatch {
                argument: "model coordinates",
                expected: self.nv,
                got: model.nv(),
            });
        }
        let n_arm = self.n_arm();
        if arm_rates.len() != n_arm {
            return Err(BalanceError::DimensionMismatch {
                argument: "arm rates",
                expected: n_arm,
                got: arm_rates.len(),
            });
        }
        let points =
            [0, 1].map(|k| PointMass { body: self.sites[k].body, point: self.sites[k].point, mass: self.payload[k] });
        let (com, j) = model.center_of_mass_and_jacobian_at_terms(data, &points)?;
        let column = |c: usize| Vector3::from_fn(|r, _| j.get((r, c)).copied().unwrap_or(0.0));
        let mut c_dot = column(YAW) * yaw_rate;
        for (k, qd) in arm_rates.iter().enumerate() {
            c_dot += column(NB + k) * *qd;
        }
        let centre = data.joint_placement(LEAN_X).map(|x| x.trans).unwrap_or_default();
        // `R(phi)^T`: the lean body's orientation back to upright.
        let to_upright =
            data.joint_placement(LEAN_Y).map_or_else(Matrix3::identity, |x| self.upright * x.rot.transpose());
        let c = to_upright * (com - centre);
        let c_dot = to_upright * c_dot;
        Ok(ComLeanState { lean: equilibrium_lean_of(&c), lean_rate: equilibrium_lean_rate(&c, &c_dot), com: c })
    }
}

fn check_payload(mass: f64) -> Result<(), BalanceError> {
    if mass.is_finite() && mass >= 0.0 {
        Ok(())
    } else {
        Err(BalanceError::InvalidConfig {
            field: "payload mass",
            value: mass,
            reason: "must be finite and non-negative",
        })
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
    use ballbot_model::ballbot::{forearm_point, Arm, Variant};
    use ballbot_model::Inertia;

    const URDF7: &str = Variant::SevenDof.urdf();
    const URDF2: &str = Variant::TwoDof.urdf();

    fn ok<T, E: std::fmt::Display>(r: Result<T, E>) -> T {
        r.unwrap_or_else(|e| panic!("{e}"))
    }

    fn model(urdf: &str) -> Model {
        ok(Model::from_urdf_str(urdf))
    }

    fn coordinates(ball: [f64; 2], lean: [f64; 2], yaw: f64, arms: &[f64]) -> Vec<f64> {
        let mut q = vec![ball[0], ball[1], lean[0], lean[1], yaw];
        q.extend_from_slice(arms);
        q
    }

    /// The tick's terms at `q` with the yaw and arm rates in `v` (the base moving too).
    fn terms(model: &Model, data: &mut Data, q: &[f64], yaw_rate: f64, arm_rates: &[f64]) {
        let mut v = vec![0.3, -0.2, 0.05, -0.04, yaw_rate];
        v.extend_from_slice(arm_rates);
        ok(model.compute_all_terms(data, q, &v));
    }

    /// The previous implementation: the payloads loaded into a copy of the model, its COM and
    /// COM Jacobian at zero lean and the ball at the origin.
    fn model_copy(model: &Model, sites: [(&str, Vector3<f64>); 2], payload: [f64; 2]) -> Model {
        let mut loaded = model.clone();
        for ((name, offset), m) in sites.iter().zip(payload) {
            let f = &model.frames()[ok(model.frame(name))];
            let base = *ok(loaded.body_inertia(f.body).ok_or("body"));
            let point = Inertia::new(m, f.placement.act_point(offset), Matrix3::zeros());
            ok(loaded.set_body_inertia(f.body, base.add(&point)));
        }
        loaded
    }

    fn old_state(loaded: &Model, yaw: f64, arms: &[f64], yaw_rate: f64, arm_rates: &[f64]) -> ComLeanState {
        let mut data = Data::new(loaded);
        let q = coordinates([0.0; 2], [0.0; 2], yaw, arms);
        let (com, j) = ok(loaded.center_of_mass_and_jacobian(&mut data, &q));
        let mut c_dot = j.column(YAW).into_owned() * yaw_rate;
        for (k, qd) in arm_rates.iter().enumerate() {
            c_dot += j.column(NB + k) * *qd;
        }
        let c_dot = Vector3::new(c_dot[0], c_dot[1], c_dot[2]);
        let c = com - ok(data.joint_placement(LEAN_X).ok_or("centre")).trans;
        ComLeanState { lean: equilibrium_lean_of(&c), lean_rate: equilibrium_lean_rate(&c, &c_dot), com: c }
    }

    fn arms7() -> Vec<f64> {
        (0..14).map(|k| 0.3 * (k as f64 * 1.7).sin() + if k % 7 == 0 { 1.2 } else { 0.0 }).collect()
    }

    #[test]
    fn the_shared_terms_give_the_model_copys_com_lean() {
        // Hand sites and (7-DOF) forearm sites, payloads on either or both hands, the body
        // leaning and the ball away from the origin: equal to rounding.
        let m7 = model(URDF7);
        let forearm = Arm::BOTH.map(|arm| ok(forearm_point(&m7, arm, 0.5)));
        let name = |id: usize| m7.frames()[id].name.clone();
        let (fl, fr) = (name(forearm[0].0), name(forearm[1].0));
        let hands = [("ee_left", Vector3::zeros()), ("ee_right", Vector3::new(0.01, -0.02, 0.03))];
        let arms = arms7();
        let rates: Vec<f64> = (0..14).map(|k| 0.5 - 0.07 * k as f64).collect();
        let mut worst: f64 = 0.0;
        for sites in [hands, [(fl.as_str(), forearm[0].1), (fr.as_str(), forearm[1].1)]] {
            let com = ok(ComLean::with_sites(&m7, sites[0], sites[1]));
            let mut data = Data::new(&m7);
            for (ball, lean, yaw, payload) in [
                ([0.0, 0.0], [0.0, 0.0], 0.0, [0.0, 0.0]),
                ([1.5, -2.0], [0.04, -0.03], 0.7, [5.0, 0.0]),
                ([-30.0, 12.0], [-0.1, 0.08], -2.0, [2.0, 7.5]),
            ] {
                let mut com = com;
                ok(com.set_payloads(payload[0], payload[1]));
                terms(&m7, &mut data, &coordinates(ball, lean, yaw, &arms), 0.3, &rates);
                let new = ok(com.update(&m7, &mut data, 0.3, &rates));
                let old = old_state(&model_copy(&m7, sites, payload), yaw, &arms, 0.3, &rates);
                for k in 0..2 {
                    worst =
                        worst.max((new.lean[k] - old.lean[k]).abs()).max((new.lean_rate[k] - old.lean_rate[k]).abs());
                }
                worst = worst.max((new.com - old.com).abs().max());
                // The terms are still those of the tick.
                assert!(m7.frame_jacobian_at_terms(&mut data, ok(m7.frame("ee_left"))).is_ok());
            }
        }
        assert!(worst < 1e-12, "{worst:e}");
    }

    #[test]
    fn at_phi_m_the_com_is_over_the_ball() {
        let m7 = model(URDF7);
        let mut c = ok(ComLean::new(&m7));
        let mut data = Data::new(&m7);
        let arms = arms7();
        let zeros = [0.0; 14];
        for (yaw, left, right) in [(0.0, 0.0, 0.0), (0.7, 5.0, 0.0), (-2.0, 2.0, 7.5)] {
            ok(c.set_payloads(left, right));
            // Measured at some lean; the COM-lean does not depend on it.
            terms(&m7, &mut data, &coordinates([0.4, 0.1], [0.05, 0.02], yaw, &arms), 0.0, &zeros);
            let s = ok(c.update(&m7, &mut data, 0.0, &zeros));
            let loaded =
                model_copy(&m7, [("ee_left", Vector3::zeros()), ("ee_right", Vector3::zeros())], [left, right]);
            let mut d = Data::new(&loaded);
            let w = ok(loaded.center_of_mass(&mut d, &coordinates([0.0; 2], s.lean, yaw, &arms)))
                - ok(d.joint_placement(LEAN_X).ok_or("centre")).trans;
            assert!(w.x.abs() < 1e-9 && w.y.abs() < 1e-9, "{w:?} at {:?}", s.lean);
            assert!(s.lean.iter().all(|l| l.abs() > 1e-4));
        }
    }

    #[test]
    fn readme_checks_of_the_shipped_robots() {
        // robots/README.md: 7-DOF zero pose -0.079 deg; one arm forward (left_j1 = 90 deg)
        // -2.06 deg; 2-DOF with its 0.5 kg tubes, 7.5 kg per hand, both j1 = 90 deg: -6.288 deg.
        let m7 = model(URDF7);
        let c = ok(ComLean::new(&m7));
        let mut data = Data::new(&m7);
        let mut arms = [0.0; 14];
        terms(&m7, &mut data, &coordinates([0.0; 2], [0.0; 2], 0.0, &arms), 0.0, &arms);
        let z = ok(c.update(&m7, &mut data, 0.0, &[0.0; 14]));
        assert!((z.lean[0].to_degrees() + 0.079).abs() < 1e-3, "{:?}", z.lean);
        arms[0] = std::f64::consts::FRAC_PI_2;
        terms(&m7, &mut data, &coordinates([0.0; 2], [-0.03, 0.0], 0.0, &arms), 0.0, &[0.0; 14]);
        let one = ok(c.update(&m7, &mut data, 0.0, &[0.0; 14]));
        assert!((one.lean[0].to_degrees() + 2.06).abs() < 5e-3, "{:?}", one.lean);
        let m2 = model(URDF2);
        let mut c2 = ok(ComLean::new(&m2));
        ok(c2.set_payloads(7.5, 7.5));
        let mut data = Data::new(&m2);
        let a = std::f64::consts::FRAC_PI_2;
        terms(&m2, &mut data, &coordinates([0.0; 2], [0.0; 2], 0.0, &[a, 0.0, a, 0.0]), 0.0, &[0.0; 4]);
        let s = ok(c2.update(&m2, &mut data, 0.0, &[0.0; 4]));
        assert!((s.lean[0].to_degrees() + 6.288).abs() < 1e-3 && s.lean[1].abs() < 1e-12, "{:?}", s.lean);
    }

    #[test]
    fn lean_rate_is_the_derivative_of_the_lean() {
        let m7 = model(URDF7);
        let mut c = ok(ComLean::new(&m7));
        ok(c.set_payload(Hand::Right, 3.0));
        let mut data = Data::new(&m7);
        let arms: Vec<f64> = (0..14).map(|k| 0.2 * k as f64 - 1.0).collect();
        let rates: Vec<f64> = (0..14).map(|k| 0.5 - 0.07 * k as f64).collect();
        let (yaw, yaw_rate, lean) = (0.4, 0.3, [0.06, -0.05]);
        terms(&m7, &mut data, &coordinates([0.0; 2], lean, yaw, &arms), yaw_rate, &rates);
        let s = ok(c.update(&m7, &mut data, yaw_rate, &rates));
        let h = 1e-6;
        let mut at = |sign: f64| {
            let q: Vec<f64> = arms.iter().zip(&rates).map(|(q, v)| q + sign * h * v).collect();
            terms(&m7, &mut data, &coordinates([0.0; 2], lean, yaw + sign * h * yaw_rate, &q), 0.0, &[0.0; 14]);
            ok(c.update(&m7, &mut data, 0.0, &[0.0; 14])).lean
        };
        let (lp, lm) = (at(1.0), at(-1.0));
        for k in 0..2 {
            let fd = (lp[k] - lm[k]) / (2.0 * h);
            assert!((fd - s.lean_rate[k]).abs() < 1e-7, "{fd} vs {}", s.lean_rate[k]);
        }
    }

    #[test]
    fn bad_payloads_sites_and_terms_are_typed_errors() {
        let m7 = model(URDF7);
        let mut c = ok(ComLean::new(&m7));
        assert!(matches!(c.set_payload(Hand::Left, -1.0), Err(BalanceError::InvalidConfig { .. })));
        assert!(matches!(c.set_payloads(1.0, f64::NAN), Err(BalanceError::InvalidConfig { .. })));
        let mut data = Data::new(&m7);
        // No terms computed yet.
        assert!(matches!(c.update(&m7, &mut data, 0.0, &[0.0; 14]), Err(BalanceError::Model(_))));
        terms(&m7, &mut data, &[0.0; 19], 0.0, &[0.0; 14]);
        assert!(matches!(c.update(&m7, &mut data, 0.0, &[0.0; 3]), Err(BalanceError::DimensionMismatch { .. })));
        let m2 = model(URDF2);
        assert!(matches!(
            c.update(&m2, &mut Data::new(&m2), 0.0, &[0.0; 4]),
            Err(BalanceError::DimensionMismatch { .. })
        ));
        assert!(matches!(
            ComLean::with_sites(&m7, ("nope", Vector3::zeros()), ("ee_right", Vector3::zeros())),
            Err(BalanceError::UnknownFrame { .. })
        ));
    }
}
