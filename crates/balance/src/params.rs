//! The planar linear ballbot model (crates/sim/DERIVATION.md §7, Nagarajan's planar model) and
//! its parameters derived from a `ballbot_model::Model` at a configuration.
//!
//! Per vertical plane: ball position `p`, lean `phi` about the ball centre; ball mass `m_b`,
//! inertia `I_b` about a diameter, radius `r`; the rigid upper body of mass `m_B`, COM at
//! distance `l` from the ball centre, inertia `I_B` about its COM. Drive torque `tau` with the
//! generalised forces `Q_p = tau / r`, `Q_phi = -tau` (DERIVATION.md §3). Linearised:
//!
//! ```text
//! [ m11  m12 ] [p_ddot  ]   [ 0            ]   [ 1/r ]
//! [ m12  m22 ] [phi_ddot] = [ m_B g l phi  ] + [ -1  ] tau
//! m11 = m_b + I_b/r^2 + m_B,  m12 = m_B l,  m22 = m_B l^2 + I_B
//! ```
//!
//! Two consequences used throughout the crate:
//! - the lean dynamics do not depend on the ball position: `phi_ddot = a phi - b tau`;
//! - `r (row 1) + (row 2)` has no input: with the flat output `y = p + beta phi`,
//!   `y_ddot = k_phi phi` (the torque-free moment balance about the contact point).

use ballbot_model::ballbot::ActuatorLimits;
use ballbot_model::{Data, Inertia, Model};
use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

use crate::error::{positive, BalanceError};

/// Coordinates of the ballbot (SPEC.md §3); the allocation-free parts of the crate size their
/// buffers for `MAX_NV` coordinates, the largest shipped ballbot.
pub use ballbot_model::ballbot::{ball_radius, BALL_X, BALL_Y, LEAN_X, LEAN_Y, MAX_NV, NB, YAW};

/// Check that `model` has the ballbot base `ball_x, ball_y, lean_x, lean_y, yaw` first.
pub fn check_ballbot(model: &Model) -> Result<(), BalanceError> {
    if let Some((joint, index)) = ballbot_model::ballbot::base_mismatch(model) {
        return Err(BalanceError::NotABallbot { joint, index });
    }
    if model.nv() > MAX_NV {
        return Err(BalanceError::TooManyCoordinates { nv: model.nv(), max: MAX_NV });
    }
    Ok(())
}

/// Parameters of the planar ballbot in one vertical plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanarParams {
    /// Ball mass (kg).
    pub m_ball: f64,
    /// Ball inertia about a diameter (kg m^2).
    pub i_ball: f64,
    /// Ball radius (m).
    pub r: f64,
    /// Mass of everything above the lean joints (kg).
    pub m_body: f64,
    /// Distance from the ball centre to the upper body's COM (m).
    pub l: f64,
    /// Upper-body inertia about its COM, about the plane's normal (kg m^2).
    pub i_body: f64,
    /// Gravity (m/s^2).
    pub g: f64,
}

impl PlanarParams {
    /// Validated parameters.
    pub fn new(
        m_ball: f64,
        i_ball: f64,
        r: f64,
        m_body: f64,
        l: f64,
        i_body: f64,
        g: f64,
    ) -> Result<PlanarParams, BalanceError> {
        let check = |field: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(value)
            } else {
                Err(BalanceError::InvalidParameter { field, value, reason: "must be finite and positive" })
            }
        };
        let p = PlanarParams {
            m_ball: check("m_ball", m_ball)?,
            i_ball: if i_ball.is_finite() && i_ball >= 0.0 {
                i_ball
            } else {
                return Err(BalanceError::InvalidParameter {
                    field: "i_ball",
                    value: i_ball,
                    reason: "must be finite and non-negative",
                });
            },
            r: check("r", r)?,
            m_body: check("m_body", m_body)?,
            l: check("l", l)?,
            i_body: if i_body.is_finite() && i_body >= 0.0 {
                i_body
            } else {
                return Err(BalanceError::InvalidParameter {
                    field: "i_body",
                    value: i_body,
                    reason: "must be finite and non-negative",
                });
            },
            g: check("g", g)?,
        };
        Ok(p)
    }

    /// Mass-matrix entry `m_b + I_b / r^2 + m_B` (DERIVATION.md §7).
    pub fn m11(&self) -> f64 {
        self.m_ball + self.i_ball / (self.r * self.r) + self.m_body
    }
    /// Mass-matrix entry `m_B l`.
    pub fn m12(&self) -> f64 {
        self.m_body * self.l
    }
    /// Mass-matrix entry `m_B l^2 + I_B`.
    pub fn m22(&self) -> f64 {
        self.m_body * self.l * self.l + self.i_body
    }
    /// Determinant of the mass matrix.
    pub fn det(&self) -> f64 {
        self.m11() * self.m22() - self.m12() * self.m12()
    }
    /// `a` in `phi_ddot = a phi - b tau`: `m11 m_B g l / det` (1/s^2).
    pub fn lean_stiffness(&self) -> f64 {
        self.m11() * self.m_body * self.g * self.l / self.det()
    }
    /// `b` in `phi_ddot = a phi - b tau`: `(m11 + m12 / r) / det` (rad/s^2 per N m).
    pub fn lean_input_gain(&self) -> f64 {
        (self.m11() + self.m12() / self.r) / self.det()
    }
    /// The open-loop unstable pole `sqrt(a)` (1/s), DERIVATION.md §7.
    pub fn unstable_pole(&self) -> f64 {
        self.lean_stiffness().sqrt()
    }
    /// `k_phi = m_B g l / (r m11 + m12)`: ball acceleration per lean at rest lean (m/s^2/rad).
    pub fn accel_per_lean(&self) -> f64 {
        self.m_body * self.g * self.l / (self.r * self.m11() + self.m12())
    }
    /// `beta = (r m12 + m22) / (r m11 + m12)`: the flat output is `y = p + beta phi` (m).
    pub fn flat_offset(&self) -> f64 {
        (self.r * self.m12() + self.m22()) / (self.r * self.m11() + self.m12())
    }
    /// Ball acceleration `p_ddot = c_phi phi + c_tau tau`: returns `(c_phi, c_tau)`.
    pub fn ball_accel_coefficients(&self) -> (f64, f64) {
        let d = self.det();
        (-self.m12() * self.m_body * self.g * self.l / d, (self.m22() / self.r + self.m12()) / d)
    }
    /// Drive torque that produces accelerations `(p_ddot, phi_ddot)` at lean `phi`: the first
    /// row of the model, `tau = r (m11 p_ddot + m12 phi_ddot)`.
    pub fn torque_for(&self, p_ddot: f64, phi_ddot: f64) -> f64 {
        self.r * (self.m11() * p_ddot + self.m12() * phi_ddot)
    }
    /// Continuous state space `x_dot = A x + B tau`, `x = [p, phi, p_dot, phi_dot]`.
    pub fn state_space(&self) -> (Matrix4<f64>, Vector4<f64>) {
        let (c_phi, c_tau) = self.ball_accel_coefficients();
        let a = self.lean_stiffness();
        let b = self.lean_input_gain();
        let am = Matrix4::new(
            0.0, 0.0, 1.0, 0.0, //
            0.0, 0.0, 0.0, 1.0, //
            0.0, c_phi, 0.0, 0.0, //
            0.0, a, 0.0, 0.0,
        );
        (am, Vector4::new(0.0, 0.0, c_tau, -b))
    }
}

/// Everything the gain design needs from a robot model at one configuration: the two planar
/// models of the COM-aligned virtual ballbot (3.2.4), the yaw inertia and limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallbotParams {
    /// Plane of lean x (motion along x, rotation about y: `I_B = I_yy`).
    pub x: PlanarParams,
    /// Plane of lean y (motion along y, rotation about x: `I_B = I_xx`).
    pub y: PlanarParams,
    /// Inertia of the yawing body and arms about the yaw axis (kg m^2).
    pub yaw_inertia: f64,
    /// Equilibrium (COM-over-ball) lean of this configuration, rad (eq. 4.19, corrected).
    pub equilibrium_lean: [f64; 2],
    /// Drive torque limit (N m): `ActuatorLimits::drive`, the URDF's ball force times the radius.
    pub drive_torque_limit: f64,
    /// Yaw torque limit (N m): `ActuatorLimits::yaw`, the URDF's yaw effort.
    pub yaw_torque_limit: f64,
    /// Height above the ball centre of the COM of the arm bodies (with what they hold), body
    /// upright: where the arms' momentum acts, for the gain of eq. 4.20 (m).
    pub arm_com_height: f64,
}

/// Equilibrium lean that puts a COM at `c` (relative to the ball centre, drive frame, body
/// upright) over the ball centre, for the body rotation `Ry(phi_x) Rx(-phi_y)`: eq. 4.17-4.19
/// with SPEC §5's atan2, in exact closed form (the lean rotates the upper body rigidly).
pub fn equilibrium_lean_of(c: &Vector3<f64>) -> [f64; 2] {
    // Rx(-phi_y) zeroes the y component: phi_y = -atan2(c_y, c_z); then the height is
    // rho = sqrt(c_y^2 + c_z^2) and Ry(phi_x) zeroes x: phi_x = -atan2(c_x, rho).
    let phi_y = -c.y.atan2(c.z);
    let rho = c.y.hypot(c.z);
    let phi_x = -c.x.atan2(rho);
    [phi_x, phi_y]
}

/// Rotation of the body by leans `(phi_x, phi_y)`: `Ry(phi_x) Rx(-phi_y)` (DERIVATION.md §1).
pub fn lean_rotation(lean: [f64; 2]) -> Matrix3<f64> {
    let (sx, cx) = lean[0].sin_cos();
    let (sy, cy) = lean[1].sin_cos();
    let ry = Matrix3::new(cx, 0.0, sx, 0.0, 1.0, 0.0, -sx, 0.0, cx);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cy, sy, 0.0, -sy, cy);
    ry * rx
}

/// Upper-body (bodies above the lean joints) mass, COM relative to the ball centre and
/// composite inertia about that COM, all in the world frame, after `forward_kinematics`.
fn upper_body(model: &Model, data: &Data) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let centre = data.joint_placement(LEAN_X).map(|x| x.trans).unwrap_or_default();
    let mut total = Inertia::ZERO;
    for b in (LEAN_X + 1)..=model.nv() {
        let i = model.body_inertia(b).copied().unwrap_or_default();
        if let Some(x) = data.joint_placement(b - 1) {
            total = total.add(&x.act_inertia(&i));
        }
    }
    (total.mass, total.com - centre, total.rot_com)
}

impl BallbotParams {
    /// Parameters of the COM-aligned virtual ballbot (3.2.4, Fig. 3.6) of `model` with the arm
    /// joints and yaw of `q` (ball position and lean in `q` are ignored): the upper body is
    /// leaned to its equilibrium, so `l` is the ball-centre-to-COM distance and `I_B` its
    /// composite inertia about the COM. The ball's mass and inertia come from the `ball` body.
    pub fn from_model(model: &Model, q: &[f64]) -> Result<BallbotParams, BalanceError> {
        check_ballbot(model)?;
        let nv = model.nv();
        if q.len() != nv {
            return Err(BalanceError::DimensionMismatch { argument: "q", expected: nv, got: q.len() });
        }
        let r = positive("ball radius (ball_x joint height)", ball_radius(model))?;
        let g = model.gravity().norm();
        let mut data = Data::new(model);
        let mut qq = q.to_vec();
        for k in [BALL_X, BALL_Y, LEAN_X, LEAN_Y] {
            qq[k] = 0.0;
        }
        model.forward_kinematics(&mut data, &qq)?;
        let (_, c0, _) = upper_body(model, &data);
        // Yaw inertia about the yaw axis (vertical through the ball centre, body upright).
        let mut yaw_inertia = 0.0;
        let axis_origin = data.joint_placement(YAW).map(|x| x.trans).unwrap_or_default();
        for b in (YAW + 1)..=nv {
            let i = model.body_inertia(b).copied().unwrap_or_default();
            if let Some(x) = data.joint_placement(b - 1) {
                let w = x.act_inertia(&i);
                let d = w.com - axis_origin;
                yaw_inertia += w.rot_com[(2, 2)] + w.mass * (d.x * d.x + d.y * d.y);
            }
        }
        let mut arms = Inertia::ZERO;
        for b in (NB + 1)..=nv {
            let i = model.body_inertia(b).copied().unwrap_or_default();
            if let Some(x) = data.joint_placement(b - 1) {
                arms = arms.add(&x.act_inertia(&i));
            }
        }
        let centre = data.joint_placement(LEAN_X).map(|x| x.trans).unwrap_or_default();
        let arm_com_height = if arms.mass > 0.0 { arms.com.z - centre.z } else { c0.z };
        let lean = equilibrium_lean_of(&c0);
        qq[LEAN_X] = lean[0];
        qq[LEAN_Y] = lean[1];
        model.forward_kinematics(&mut data, &qq)?;
        let (m_body, c, ic) = upper_body(model, &data);
        let ball = model.body_inertia(BALL_Y + 1).copied().unwrap_or_default();
        let l = c.norm();
        let x = PlanarParams::new(ball.mass, ball.rot_com[(1, 1)], r, m_body, l, ic[(1, 1)], g)?;
        let y = PlanarParams::new(ball.mass, ball.rot_com[(0, 0)], r, m_body, l, ic[(0, 0)], g)?;
        let limits = ActuatorLimits::from_model(model)?;
        let (drive_torque_limit, yaw_torque_limit) = (limits.drive.torque, limits.yaw.torque);
        Ok(BallbotParams {
            x,
            y,
            yaw_inertia,
            equilibrium_lean: lean,
            drive_torque_limit,
            yaw_torque_limit,
            arm_com_height,
        })
    }

    /// The planar model of plane `k` (0: x, 1: y).
    pub fn plane(&self, k: usize) -> &PlanarParams {
        if k == 0 {
            &self.x
        } else {
            &self.y
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballbot_model::ballbot::Variant;

    fn model(urdf: &str) -> Model {
        Model::from_urdf_str(urdf).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn unstable_poles_match_the_simulator_linearisation() {
        // DERIVATION.md §7 table (simulator linearised by central differences, arms locked):
        // 7-DOF 5.48930 / 5.38027, 2-DOF 5.05092 / 5.04716 1/s. Our parameters come from the
        // COM-aligned pose, which is within 0.08 deg of upright for these robots.
        let cases = [(Variant::SevenDof.urdf(), 5.48930, 5.38027), (Variant::TwoDof.urdf(), 5.05092, 5.04716)];
        for (urdf, sx, sy) in cases {
            let m = model(urdf);
            let p = BallbotParams::from_model(&m, &vec![0.0; m.nv()]).unwrap_or_else(|e| panic!("{e}"));
            assert!((p.x.unstable_pole() - sx).abs() / sx < 2e-4, "{} vs {sx}", p.x.unstable_pole());
            assert!((p.y.unstable_pole() - sy).abs() / sy < 2e-4, "{} vs {sy}", p.y.unstable_pole());
        }
    }

    #[test]
    fn flat_output_eliminates_the_input() {
        let m = model(Variant::SevenDof.urdf());
        let p = BallbotParams::from_model(&m, &vec![0.0; m.nv()]).unwrap_or_else(|e| panic!("{e}")).x;
        let (a, b) = p.state_space();
        // y = p + beta phi: y_ddot = (row p_ddot + beta row phi_ddot) x; no tau, k_phi on phi.
        let beta = p.flat_offset();
        let row = a.row(2) + a.row(3) * beta;
        let input = b[2] + beta * b[3];
        assert!(input.abs() < 1e-12, "{input}");
        assert!((row[1] - p.accel_per_lean()).abs() < 1e-9 * p.accel_per_lean());
        assert!(row[0].abs() + row[2].abs() + row[3].abs() < 1e-12);
    }

    #[test]
    fn closed_form_lean_rotates_the_com_over_the_ball() {
        let c = Vector3::new(0.07, -0.04, 0.8);
        let lean = equilibrium_lean_of(&c);
        let w = lean_rotation(lean) * c;
        assert!(w.x.abs() < 1e-15 && w.y.abs() < 1e-15 && w.z > 0.0);
    }
}
