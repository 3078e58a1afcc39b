//! The continuous-time dynamics of the ballbot on top of the rigid-body model: the rolling
//! constraint, the drive (IMBD) between ball and body, the yaw motor, the arms, external
//! wrenches and locked coordinates (legs). Derivation: `DERIVATION.md`.

use ballbot_model::ballbot::Robot;
use ballbot_model::{Data, FrameId, Inertia, Model};
use nalgebra::{DVector, Vector3};

use crate::error::SimError;

/// Coordinates of the ballbot (SPEC.md §3).
pub use ballbot_model::ballbot::{Variant, ARM0, BALL_X, BALL_Y, LEAN_X, LEAN_Y, MAX_ARM, MAX_NV, NB, YAW};

/// The rigid-body model of the ballbot with its rolling ball, and workspaces for its dynamics.
#[derive(Clone, Debug)]
pub struct Plant {
    pub(crate) model: Model,
    pub(crate) data: Data,
    robot: Robot,
    ball_inertia: f64,
    /// Inertias of the bodies as loaded, before payloads.
    base_inertias: Vec<Inertia>,
    /// Coordinates held fixed (legs deployed, or a test's locked arms).
    locked: [bool; MAX_NV],
    any_locked: bool,
    /// Generalised force and acceleration workspaces.
    pub(crate) gen_force: DVector<f64>,
    pub(crate) qdd: DVector<f64>,
}

/// The drive's state: ball-angle rates (encoder rates) and the IMBD frame axes.
#[derive(Clone, Copy, Debug)]
pub struct DriveKinematics {
    /// `theta_dot` of eq. 5.2: ball rotation relative to the IMBD about its y axis (ball x
    /// motion) and about its -x axis (ball y motion).
    pub theta_dot: [f64; 2],
    /// IMBD x and y axes in the world.
    pub e_x: Vector3<f64>,
    pub e_y: Vector3<f64>,
}

impl Plant {
    /// The plant of a shipped variant.
    pub fn new(variant: Variant) -> Result<Plant, SimError> {
        Plant::from_model(Model::from_urdf_str(variant.urdf())?, variant)
    }

    /// A plant from a ballbot model: coordinates `ball_x, ball_y, lean_x, lean_y, yaw` first,
    /// then the arms; its ball radius and actuator limits are the model's `Robot` description.
    pub fn from_model(mut model: Model, variant: Variant) -> Result<Plant, SimError> {
        let robot = Robot::from_model(&model, variant)?;
        let nv = model.nv();
        let ball_radius = robot.ball_radius;
        // The ball body only translates in the tree; its rotational inertia enters through the
        // rolling constraint as reflected inertia I_b / r^2 on the ball coordinates.
        let ball = model.body_inertia(BALL_Y + 1).copied().unwrap_or_default();
        let ball_inertia = ball.rot_com[(0, 0)];
        let armature = ball_inertia / (ball_radius * ball_radius);
        model.set_armature(BALL_X, armature)?;
        model.set_armature(BALL_Y, armature)?;
        let base_inertias = (0..=nv).map(|b| model.body_inertia(b).copied().unwrap_or_default()).collect();
        let data = Data::new(&model);
        Ok(Plant {
            data,
            robot,
            ball_inertia,
            base_inertias,
            locked: [false; MAX_NV],
            any_locked: false,
            gen_force: DVector::zeros(nv),
            qdd: DVector::zeros(nv),
            model,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }
    /// Whether the ball grips the floor: gripping, its rotational inertia rides on the ball
    /// coordinates as armature (it rolls with them); slipping, it spins on its own and the
    /// simulator integrates its rolling apart.
    pub(crate) fn set_ball_grip(&mut self, grips: bool) {
        let r = self.robot.ball_radius;
        let armature = if grips { self.ball_inertia / (r * r) } else { 0.0 };
        for c in [BALL_X, BALL_Y] {
            // The ball coordinates exist and the armature is finite: this cannot fail.
            let _ = self.model.set_armature(c, armature);
        }
    }
    /// The ball's rotational inertia reflected onto its rolling, `I_b / r^2` (kg).
    pub fn ball_rolling_mass(&self) -> f64 {
        let r = self.robot.ball_radius;
        self.ball_inertia / (r * r)
    }
    /// The ball's radius in the rolling constraint and the drive's kinematics times `scale` (a
    /// plant whose ball differs from its model's); the ball's own inertia stays.
    pub fn scale_ball_radius(&mut self, scale: f64) {
        let r = self.robot.ball_radius * scale;
        self.robot.ball_radius = r;
        self.set_ball_grip(true);
    }
    /// The robot's description: variant, ball radius, actuator limits.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }
    pub fn variant(&self) -> Variant {
        self.robot.variant
    }
    pub fn nv(&self) -> usize {
        self.model.nv()
    }
    /// Number of inputs: drive x, drive y, yaw, arm joints.
    pub fn nu(&self) -> usize {
        self.model.nv() - 2
    }
    pub fn ball_radius(&self) -> f64 {
        self.robot.ball_radius
    }
    /// Rotational inertia of the ball about any diameter.
    pub fn ball_inertia(&self) -> f64 {
        self.ball_inertia
    }
    /// Coordinate of input `i`: the drive inputs act through the rolling constraint, the
    /// others on their own coordinate.
    pub fn input_coordinate(&self, i: usize) -> usize {
        if i < 2 {
            i
        } else {
            i + 2
        }
    }
    /// Inertia of body `b` as loaded (before payloads).
    pub fn base_inertia(&self, body: usize) -> Option<&Inertia> {
        self.base_inertias.get(body)
    }
    pub(crate) fn set_body_inertia(&mut self, body: usize, inertia: Inertia) -> Result<(), SimError> {
        self.model.set_body_inertia(body, inertia)?;
        Ok(())
    }

    /// Lock or free coordinate `i` (its acceleration is held at zero while locked).
    pub fn set_locked(&mut self, i: usize, locked: bool) {
        if let Some(slot) = self.locked.get_mut(i) {
            *slot = locked;
        }
        self.any_locked = self.locked.iter().any(|&l| l);
    }
    pub fn is_locked(&self, i: usize) -> bool {
        self.locked.get(i).copied().unwrap_or(false)
    }

    /// Drive kinematics at `(q, v)`: the IMBD frame is the body frame before the yaw bearing,
    /// `R = Ry(lean_x) Rx(-lean_y)`.
    pub fn drive_kinematics(&self, q: &[f64], v: &[f64]) -> DriveKinematics {
        self.drive_kinematics_rolling(q, v, [v[BALL_X], v[BALL_Y]])
    }

    /// Drive kinematics with the ball rolling at `roll` (m/s, `r` times its angular velocity
    /// about `+y` and `-x`), which is the ball's velocity while it grips the floor and differs
    /// from it while it slips.
    pub fn drive_kinematics_rolling(&self, q: &[f64], v: &[f64], roll: [f64; 2]) -> DriveKinematics {
        let (sx, cx) = q[LEAN_X].sin_cos();
        let (sy, cy) = q[LEAN_Y].sin_cos();
        let e_x = Vector3::new(cx, 0.0, -sx);
        let e_y = Vector3::new(-sy * sx, cy, -sy * cx);
        let r = self.robot.ball_radius;
        let w_ball = Vector3::new(-roll[1] / r, roll[0] / r, 0.0);
        let w_imbd = Vector3::new(0.0, v[LEAN_X], 0.0) - e_x * v[LEAN_Y];
        let rel = w_ball - w_imbd;
        DriveKinematics { theta_dot: [rel.dot(&e_y), -rel.dot(&e_x)], e_x, e_y }
    }

    /// Generalised forces of the inputs `tau` (drive x, drive y, yaw, arms): the drive torque
    /// acts on the ball and, reacted, on the IMBD; its power is `tau . theta_dot`.
    pub fn input_forces(&self, q: &[f64], v: &[f64], tau: &[f64], out: &mut DVector<f64>) -> DriveKinematics {
        self.input_forces_rolling(q, v, [v[BALL_X], v[BALL_Y]], tau, out)
    }

    /// [`Plant::input_forces`] with the ball rolling at `roll`: the entries of the ball
    /// coordinates are then the drive's force on the ball's rolling (`tau_w / r`).
    pub fn input_forces_rolling(
        &self,
        q: &[f64],
        v: &[f64],
        roll: [f64; 2],
        tau: &[f64],
        out: &mut DVector<f64>,
    ) -> DriveKinematics {
        out.fill(0.0);
        let dk = self.drive_kinematics_rolling(q, v, roll);
        let tw = dk.e_y * tau[0] - dk.e_x * tau[1];
        let r = self.robot.ball_radius;
        out[BALL_X] += tw.y / r;
        out[BALL_Y] -= tw.x / r;
        out[LEAN_X] -= tw.y;
        out[LEAN_Y] += tw.dot(&dk.e_x);
        for (i, t) in tau.iter().enumerate().skip(2) {
            out[i + 2] += t;
        }
        dk
    }

    /// Set `gen_force` to the generalised forces of the inputs.
    pub(crate) fn set_input_forces(&mut self, q: &[f64], v: &[f64], roll: [f64; 2], tau: &[f64]) -> DriveKinematics {
        let mut out = std::mem::take(&mut self.gen_force);
        let dk = self.input_forces_rolling(q, v, roll, tau, &mut out);
        self.gen_force = out;
        dk
    }

    /// Add the generalised force of wrench `w` (`[force; moment]`, world-aligned, at the
    /// frame's origin) on frame `frame`.
    /// Returns the wrench's power at velocity `v`.
    pub fn add_wrench(&mut self, q: &[f64], frame: FrameId, w: &[f64; 6], v: &[f64]) -> Result<f64, SimError> {
        let j = self.model.frame_jacobian(&mut self.data, q, frame)?;
        let mut power = 0.0;
        for k in 0..j.ncols() {
            let mut s = 0.0;
            for (r, wr) in w.iter().enumerate() {
                s += j[(r, k)] * wr;
            }
            self.gen_force[k] += s;
            power += s * v.get(k).copied().unwrap_or(0.0);
        }
        Ok(power)
    }

    /// Accelerations for the generalised force in `self.gen_force`; locked coordinates get
    /// zero acceleration and the rest solve the reduced system (the ABA with the locked
    /// joints held, `Model::aba_locked`).
    pub fn accelerations(&mut self, q: &[f64], v: &[f64]) -> Result<&DVector<f64>, SimError> {
        let qdd = if self.any_locked {
            let locked = self.locked.get(..self.nv()).unwrap_or(&[]);
            self.model.aba_locked(&mut self.data, q, v, self.gen_force.as_slice(), locked)?
        } else {
            self.model.aba(&mut self.data, q, v, self.gen_force.as_slice())?
        };
        self.qdd.copy_from(qdd);
        Ok(&self.qdd)
    }

    /// Total mechanical energy: kinetic (with the ball's rolling inertia) plus gravitational.
    pub fn energy(&mut self, q: &[f64], v: &[f64]) -> Result<f64, SimError> {
        let m = self.model.crba(&mut self.data, q)?;
        let mut ke = 0.0;
        for i in 0..v.len() {
            for j in 0..v.len() {
                ke += 0.5 * v[i] * m[(i, j)] * v[j];
            }
        }
        let com = self.model.center_of_mass(&mut self.data, q)?;
        let pe = -self.model.total_mass() * self.model.gravity().dot(&com);
        Ok(ke + pe)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drive_axes_match_the_model_jacobian_of_the_imbd() {
        let mut p = Plant::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
        let mut q = vec![0.0; p.nv()];
        let mut v = vec![0.0; p.nv()];
        q[LEAN_X] = 0.13;
        q[LEAN_Y] = -0.21;
        v[LEAN_X] = 0.7;
        v[LEAN_Y] = -0.4;
        v[BALL_X] = 0.3;
        v[BALL_Y] = -0.2;
        let f = p.model.frame("lean_y_link").unwrap_or_else(|e| panic!("{e}"));
        let j = p.model.frame_jacobian(&mut p.data, &q, f).cloned().unwrap_or_else(|e| panic!("{e}"));
        let w = (&j * DVector::from_column_slice(&v)).rows(3, 3).into_owned();
        let dk = p.drive_kinematics(&q, &v);
        let w_imbd = Vector3::new(0.0, v[LEAN_X], 0.0) - dk.e_x * v[LEAN_Y];
        assert!((w - w_imbd).amax() < 1e-14);
        p.model.forward_kinematics(&mut p.data, &q).unwrap_or_else(|e| panic!("{e}"));
        let rot = p.data.frame_placement(f).map(|m| m.rot).unwrap_or_else(|| panic!("frame"));
        assert!((rot.column(0) - dk.e_x).amax() < 1e-14);
        assert!((rot.column(1) - dk.e_y).amax() < 1e-14);
    }

    #[test]
    fn input_power_equals_generalised_force_power() {
        let p = Plant::new(Variant::SevenDof).unwrap_or_else(|e| panic!("{e}"));
        let n = p.nv();
        let q: Vec<f64> = (0..n).map(|i| 0.05 * i as f64 - 0.3).collect();
        let v: Vec<f64> = (0..n).map(|i| 0.11 * i as f64 - 0.9).collect();
        let tau: Vec<f64> = (0..p.nu()).map(|i| 3.0 - 0.4 * i as f64).collect();
        let mut qf = DVector::zeros(n);
        let dk = p.input_forces(&q, &v, &tau, &mut qf);
        let power_gen = qf.dot(&DVector::from_column_slice(&v));
        let mut power_in = tau[0] * dk.theta_dot[0] + tau[1] * dk.theta_dot[1];
        for i in 2..p.nu() {
            power_in += tau[i] * v[i + 2];
        }
        assert!((power_gen - power_in).abs() < 1e-12 * power_in.abs().max(1.0));
    }
}
