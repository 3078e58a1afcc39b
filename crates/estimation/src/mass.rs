//! Payload mass of the 2-DOF arms from the shoulder joint torque (thesis 3.2.3.1).
//!
//! # The lever arm relative to gravity (eq. 3.12 vs 3.13, SPEC §5)
//!
//! Eq. 3.12 writes `tau = L m g sin(alpha)` with alpha "the angle between the gravity vector and
//! the lever arm", eq. 3.13 divides by `sin(alpha - phi)`. In our robot (robots/README.md) the
//! arm angle alpha is `left_j1`/`right_j1`, a rotation about the body's -y axis, 0 hanging
//! down, positive forward (+x); `lean_x = phi` rotates the body about the world +y axis,
//! positive tilting the top toward +x. A body-frame vector `v` is `R_y(phi) v` in the world,
//! and the arm's direction in the body frame is `R_y(-alpha) (0, 0, -1) = (sin a, 0, -cos a)`,
//! so in the world it is `R_y(phi - alpha) (0, 0, -1) = (sin(alpha - phi), 0, -cos(alpha - phi))`:
//! **the arm's angle to the downward vertical is `alpha - phi`**. Leaning forward (phi > 0,
//! the side the arm lifts toward) lowers the payload's lever; leaning back raises it. The
//! payload's height is `z = z_s - L cos(alpha - phi)`, the potential `V = m g z`, and the
//! generalised gravity on the joint (the torque that holds the arm, which the joint torque
//! sensor reads at rest) is `dV/d alpha = m g L sin(alpha - phi)`: eq. 3.13's sign is right
//! for our conventions and 3.12 is its `phi = 0` case.
//!
//! In 3D (lateral lean, yaw, the abduction joint `beta` of the 2-DOF arm) the same torque is
//! `m g a . (r x u)`, with `a = (0, -1, 0)` the flexion axis, `r = L R_y(-alpha) R_x(+-beta)
//! (0, 0, -1)` the shoulder-to-payload vector and `u` the world's up direction, all in the
//! body frame ([`lever_arm_3d`]); it reduces to `L cos(beta) sin(alpha - phi)` in the sagittal
//! plane ([`lever_arm`]).
//!
//! # Estimators
//!
//! - [`SeaMassEstimator`]: the closed form of eq. 3.13 / 3.15 per arm, with an optional arm
//!   tube mass (the thesis's arms are massless; ours carry 0.5 kg each, which 3.13 would read
//!   as 0.25 kg of payload per arm).
//! - [`ModelMassEstimator`]: model-based: the residual of the measured torques over the
//!   unloaded arm's generalised gravity from `ballbot-model`, divided (least squares over the
//!   arm's joints) by the gravity torque of 1 kg at the end effector, `-J_ee^T g`; optionally
//!   (`dynamic`) over the unloaded inverse dynamics, divided by `J_ee^T (a_ee - g)`, so the
//!   payload's own inertia during a lift does not read as mass.
//! - [`SiteMassEstimator`]: the whole body's payload at two sites (the hands, a plank across
//!   the forearms) from all arm joint torques, read at the terms of the tick's one
//!   [`Model::compute_all_terms`]: static (eq. 3.15 with the model's gravity) or through the
//!   measured motion of the body and arms (the inverse dynamics `M a + h` and the sites'
//!   accelerations `J a + Jdot v`).
//!
//! # Feeding the estimate back into the gravity compensation
//!
//! A joint torque sensor reads what the joint applies, i.e. what the controller commanded.
//! A static estimate (eq. 3.13, or the static model-based form) fed back into the arm's
//! gravity compensation therefore integrates the controller's PD torque with the estimator's
//! time constant `tau_f`: an integral action of time `tau_f` on top of the PD, stable only for
//! `tau_f > J / K_d` (arm inertia over damping gain). With the 20 ms default that needs stiff
//! gains (a loaded 2-DOF arm: `K_d > 80 N m s/rad`); with the measured arm acceleration
//! (`dynamic`, e.g. twice-differenced incremental encoders) the estimate is the payload the
//! physics sees whatever was commanded, and the loop is gone. The arms crate's simulator test
//! shows both.
//!
//! Both run every tick (thesis 3.3.1: "constantly updating at a frequency of 500 Hz, enabling
//! instantaneous changes in the payload"). Each arm's raw estimate goes through a first-order
//! low-pass with a small time constant, [`DEFAULT_TIME_CONSTANT`] = 20 ms: a payload change
//! reaches 95% of its step in 60 ms. Near the hanging pose the torque carries no information
//! about the mass (the lever vanishes); below a minimum lever the arm's estimate holds.

use ballbot_model::ballbot::MAX_ARM;
use ballbot_model::{Data, FrameId, Model};
use nalgebra::{DMatrix, DVector, Rotation3, SVector, Vector1, Vector3};

use crate::error::{finite, non_negative, positive, EstimationError};
use crate::filter::LowPass1;

/// Standard gravity used by the closed forms (m/s^2), as the URDF model's default.
pub const G: f64 = 9.81;
/// Arm length `L_arm` of the 2-DOF arms (Table 3.1).
pub const L_ARM: f64 = 0.56;
/// Default time constant of the mass low-pass (s).
pub const DEFAULT_TIME_CONSTANT: f64 = 0.02;
/// Default minimum lever arm (m) for an arm's reading to be used: 0.1 m is an arm angle of
/// about 10 deg from hanging on the 0.56 m arm.
pub const DEFAULT_MIN_LEVER: f64 = 0.1;

pub use ballbot_model::ballbot::Arm;

/// Sign of the abduction axis: +x on the left arm, -x on the right (mirror image).
fn abduction_sign(arm: Arm) -> f64 {
    match arm {
        Arm::Left => 1.0,
        Arm::Right => -1.0,
    }
}

/// eq. 3.13 (SPEC §5): lever arm relative to gravity, `L sin(alpha - phi)`, of a payload at the
/// tip of an arm of length `l_arm` at arm angle `alpha` (from hanging, positive forward) on a
/// body leaning `phi` in the arm's plane (positive forward).
#[inline]
pub fn lever_arm(l_arm: f64, alpha: f64, phi: f64) -> f64 {
    l_arm * (alpha - phi).sin()
}

/// World up (+z) in the body frame for lean `[lean_x, lean_y]` and `yaw` (SPEC §3 base chain:
/// `R = R_y(lean_x) R_x(-lean_y) R_z(yaw)`, returns `R^T e_z`).
#[inline]
pub fn up_in_body(lean: [f64; 2], yaw: f64) -> Vector3<f64> {
    let r = Rotation3::from_axis_angle(&Vector3::y_axis(), lean[0])
        * Rotation3::from_axis_angle(&Vector3::x_axis(), -lean[1])
        * Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
    r.inverse_transform_vector(&Vector3::z())
}

/// eq. 3.12-3.13 in 3D: lever arm `a . (r x u)` of the shoulder flexion joint for a payload at
/// the tip of the 2-DOF arm at flexion `alpha` and abduction `beta`, `up` from [`up_in_body`].
#[inline]
pub fn lever_arm_3d(l_arm: f64, alpha: f64, beta: f64, arm: Arm, up: &Vector3<f64>) -> f64 {
    let (sa, ca) = alpha.sin_cos();
    let (sb, cb) = beta.sin_cos();
    // r = L R_y(-alpha) R_x(+-beta) (0, 0, -1); a = (0, -1, 0).
    let r = Vector3::new(sa * cb, abduction_sign(arm) * sb, -ca * cb) * l_arm;
    let a = Vector3::new(0.0, -1.0, 0.0);
    a.dot(&r.cross(up))
}

/// eq. 3.14: series-elastic joint torque `K_s * deflection`, with the deflection taken as motor
/// side minus link side (`theta_m - alpha`, positive while the spring holds a load in front).
/// The thesis writes `-K_s Delta alpha`, i.e. its deflection is link minus motor; with that
/// sign eq. 3.15 (`+K_s Delta alpha`) would not follow from 3.13, so we fix the sign here.
#[inline]
pub fn sea_torque(stiffness: f64, deflection: f64) -> f64 {
    stiffness * deflection
}

/// eq. 3.13: payload mass from the holding torque and the lever arm relative to gravity,
/// `tau / (g lever)`; `None` when the lever is too short to tell (`|lever| < min_lever`).
#[inline]
pub fn mass_from_torque(torque: f64, lever: f64, gravity: f64, min_lever: f64) -> Option<f64> {
    if lever.abs() < min_lever || !(torque.is_finite() && lever.is_finite()) {
        None
    } else {
        Some(torque / (gravity * lever))
    }
}

/// eq. 3.15: payload mass from the spring deflection, `K_s dalpha / (L g sin(alpha - phi))`.
#[inline]
pub fn mass_from_deflection(
    stiffness: f64,
    deflection: f64,
    l_arm: f64,
    alpha: f64,
    phi: f64,
    gravity: f64,
    min_lever: f64,
) -> Option<f64> {
    mass_from_torque(sea_torque(stiffness, deflection), lever_arm(l_arm, alpha, phi), gravity, min_lever)
}

/// First-order low-pass ([`LowPass1`]) on a mass estimate that holds while the estimate is
/// unobservable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassFilter {
    filter: LowPass1<1>,
}

impl MassFilter {
    /// Time constant `tau` (s), tick `dt` (s), starting at `initial` kg; exact sampling.
    pub fn new(time_constant: f64, dt: f64, initial: f64) -> Result<MassFilter, EstimationError> {
        MassFilter::starting_at(LowPass1::from_time_constant(time_constant, dt)?, initial)
    }
    /// The same with the backward-Euler step ([`LowPass1::backward_euler`]).
    pub fn backward_euler(time_constant: f64, dt: f64, initial: f64) -> Result<MassFilter, EstimationError> {
        MassFilter::starting_at(LowPass1::backward_euler(time_constant, dt)?, initial)
    }
    fn starting_at(mut filter: LowPass1<1>, initial: f64) -> Result<MassFilter, EstimationError> {
        filter.reset_to(Vector1::new(finite("initial_mass", initial)?));
        Ok(MassFilter { filter })
    }
    /// One tick: `Some(raw)` moves the estimate toward `raw`, `None` (or a non-finite raw)
    /// holds it.
    #[inline]
    pub fn step(&mut self, raw: Option<f64>) -> f64 {
        if let Some(m) = raw {
            self.filter.step(&Vector1::new(m));
        }
        self.mass()
    }
    pub fn mass(&self) -> f64 {
        self.filter.output().x
    }
    pub fn reset(&mut self, mass: f64) {
        self.filter.reset_to(Vector1::new(mass));
    }
}

/// What one arm's joint reports to the closed-form estimator.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ArmReading {
    /// Shoulder flexion angle alpha (rad, 0 hanging, positive forward).
    pub alpha: f64,
    /// Shoulder abduction angle (rad, positive away from the body).
    pub beta: f64,
    /// Measured flexion joint torque (N m, positive holding a load in front).
    pub torque: f64,
}

impl ArmReading {
    /// A reading from the series-elastic spring (eq. 3.14): deflection `theta_m - alpha`.
    pub fn from_deflection(alpha: f64, beta: f64, stiffness: f64, deflection: f64) -> ArmReading {
        ArmReading { alpha, beta, torque: sea_torque(stiffness, deflection) }
    }
}

/// Input of [`SeaMassEstimator`] and [`CalibratedMassEstimator`](crate::CalibratedMassEstimator):
/// the IMU lean and yaw and each arm's reading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeaMassInput<const A: usize> {
    /// `[lean_x, lean_y]` (rad).
    pub lean: [f64; 2],
    pub yaw: f64,
    pub arms: [ArmReading; A],
}

/// Output of the mass estimators. Sensor bias can make an empty arm's share slightly
/// negative: clamp at zero before using it as a physical mass.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassEstimate<const A: usize> {
    /// Filtered total payload (kg): the sum of the arms' shares.
    pub mass: f64,
    /// Filtered share carried by each arm (kg).
    pub per_arm: [f64; A],
    /// This tick's unfiltered share per arm (`None`: unobservable, the filter held).
    pub raw: [Option<f64>; A],
}

impl<const A: usize> MassEstimate<A> {
    /// Whether every arm's reading was used this tick.
    pub fn observable(&self) -> bool {
        self.raw.iter().all(|r| r.is_some())
    }
}

/// Configuration of [`SeaMassEstimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeaMassConfig<const A: usize> {
    /// Which arm each reading comes from (the abduction axis is mirrored).
    pub arms: [Arm; A],
    /// Arm length, shoulder to payload (m).
    pub l_arm: f64,
    pub gravity: f64,
    /// Mass of one arm tube (kg) and its COM's distance from the shoulder (m); 0 reproduces
    /// the thesis's massless arm (3.2.3).
    pub tube_mass: f64,
    pub tube_com: f64,
    /// Shortest lever arm (m) whose reading is used.
    pub min_lever: f64,
    /// Low-pass time constant (s) and tick (s).
    pub time_constant: f64,
    pub dt: f64,
}

impl SeaMassConfig<2> {
    /// The thesis's estimator (eq. 3.13, massless arms, Table 3.1) on both arms at 500 Hz.
    pub fn thesis() -> Self {
        SeaMassConfig {
            arms: Arm::BOTH,
            l_arm: L_ARM,
            gravity: G,
            tube_mass: 0.0,
            tube_com: 0.5 * L_ARM,
            min_lever: DEFAULT_MIN_LEVER,
            time_constant: DEFAULT_TIME_CONSTANT,
            dt: 0.002,
        }
    }
    /// The same with our URDF's 0.5 kg tubes, COM at mid-length (robots/README.md).
    pub fn with_urdf_tubes() -> Self {
        SeaMassConfig { tube_mass: 0.5, ..Self::thesis() }
    }
}

/// Closed-form payload estimator of eq. 3.13 / 3.15 on `A` arms sharing the payload: per arm
/// `m_i = tau_i / (g lever_i) - m_tube tube_com / L`, low-passed, summed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeaMassEstimator<const A: usize> {
    config: SeaMassConfig<A>,
    filters: [MassFilter; A],
}

impl<const A: usize> SeaMassEstimator<A> {
    /// eq. 3.13 / 3.15 estimator; each config field is validated and named on error.
    pub fn new(config: SeaMassConfig<A>) -> Result<Self, EstimationError> {
        positive("l_arm", config.l_arm)?;
        positive("gravity", config.gravity)?;
        non_negative("tube_mass", config.tube_mass)?;
        non_negative("tube_com", config.tube_com)?;
        positive("min_lever", config.min_lever)?;
        if config.min_lever >= config.l_arm {
            return Err(EstimationError::OutOfRange {
                field: "min_lever",
                value: config.min_lever,
                reason: "must be shorter than l_arm",
            });
        }
        let f = MassFilter::new(config.time_constant, config.dt, 0.0)?;
        Ok(SeaMassEstimator { config, filters: [f; A] })
    }

    pub fn config(&self) -> &SeaMassConfig<A> {
        &self.config
    }

    /// eq. 3.13 for one arm: the share of the payload it carries, or `None` if unobservable.
    #[inline]
    pub fn arm_mass(&self, arm: Arm, reading: &ArmReading, up: &Vector3<f64>) -> Option<f64> {
        let c = &self.config;
        let lever = lever_arm_3d(c.l_arm, reading.alpha, reading.beta, arm, up);
        mass_from_torque(reading.torque, lever, c.gravity, c.min_lever).map(|m| m - c.tube_mass * c.tube_com / c.l_arm)
    }

    /// One tick.
    pub fn step(&mut self, input: &SeaMassInput<A>) -> MassEstimate<A> {
        let up = up_in_body(input.lean, input.yaw);
        let mut out = MassEstimate { mass: 0.0, per_arm: [0.0; A], raw: [None; A] };
        for (k, (reading, arm)) in input.arms.iter().zip(self.config.arms.iter()).enumerate() {
            let raw = self.arm_mass(*arm, reading, &up);
            let Some(filter) = self.filters.get_mut(k) else {
                continue;
            };
            let m = filter.step(raw);
            if let (Some(p), Some(r)) = (out.per_arm.get_mut(k), out.raw.get_mut(k)) {
                *p = m;
                *r = raw;
            }
            out.mass += m;
        }
        out
    }

    /// Set every arm's estimate (e.g. a known payload at start-up).
    pub fn reset(&mut self, per_arm: f64) {
        self.filters.iter_mut().for_each(|f| f.reset(per_arm));
    }
}

/// Configuration of [`ModelMassEstimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelMassConfig {
    /// Shortest lever (m): an arm whose per-kg gravity torque `|J_ee^T g|` is below
    /// `g min_lever` holds its estimate.
    pub min_lever: f64,
    pub time_constant: f64,
    pub dt: f64,
    /// Account for the arm's motion (beyond eq. 3.12, which is static): the unloaded torque is
    /// the inverse dynamics `RNEA(q, qd, qdd)` and one kilogram at the end effector needs
    /// `J_ee^T (a_ee - g)`, with `a_ee = J qdd + Jdot qd` from the input's `qd`, `qdd` (e.g. the
    /// planned motion). The body is taken at rest.
    pub dynamic: bool,
}

impl Default for ModelMassConfig {
    fn default() -> Self {
        ModelMassConfig {
            min_lever: DEFAULT_MIN_LEVER,
            time_constant: DEFAULT_TIME_CONSTANT,
            dt: 0.002,
            dynamic: false,
        }
    }
}

/// Input of [`ModelMassEstimator`]: lean and yaw from the IMU, both arms' joint positions and
/// measured joint torques (left first).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelMassInput<const N: usize> {
    pub lean: [f64; 2],
    pub yaw: f64,
    pub q: [SVector<f64, N>; 2],
    pub torque: [SVector<f64, N>; 2],
    /// Joint velocities and accelerations, used only with `ModelMassConfig::dynamic`.
    pub qd: [SVector<f64, N>; 2],
    pub qdd: [SVector<f64, N>; 2],
}

impl<const N: usize> ModelMassInput<N> {
    /// A static reading (zero velocities and accelerations).
    pub fn new(lean: [f64; 2], yaw: f64, q: [SVector<f64, N>; 2], torque: [SVector<f64, N>; 2]) -> Self {
        ModelMassInput { lean, yaw, q, torque, qd: [SVector::zeros(); 2], qdd: [SVector::zeros(); 2] }
    }
}

/// Model-based payload estimator: per arm `m_i = s . (tau - g_0(q)) / (s . s)` with `g_0` the
/// generalised gravity of the unloaded robot and `s = -J_ee^T g` the gravity torque of one
/// kilogram at the end effector `ee_{left,right}` (eq. 3.12 with the arm's own mass removed by
/// the model instead of neglected; optionally with the arm's motion, `ModelMassConfig::dynamic`). Works for any arm of `N` joints named `{side}_j1..N`.
/// Holds a `Model` and `Data`; `step` does not allocate.
#[derive(Clone, Debug)]
pub struct ModelMassEstimator<const N: usize> {
    model: Model,
    data: Data,
    q: DVector<f64>,
    v: DVector<f64>,
    a: DVector<f64>,
    lean: [usize; 3],
    joints: [[usize; N]; 2],
    ee: [FrameId; 2],
    min_sensitivity2: f64,
    dynamic: bool,
    filters: [MassFilter; 2],
}

impl<const N: usize> ModelMassEstimator<N> {
    /// `model` must be the robot without payload (the URDF as shipped).
    pub fn new(model: Model, config: ModelMassConfig) -> Result<Self, EstimationError> {
        let min_lever = positive("min_lever", config.min_lever)?;
        let f = MassFilter::new(config.time_constant, config.dt, 0.0)?;
        let index =
            |name: String| model.joint_index(&name).ok_or(EstimationError::UnknownName { field: "model joints", name });
        let lean = [index("lean_x".into())?, index("lean_y".into())?, index("yaw".into())?];
        let mut joints = [[0usize; N]; 2];
        let mut ee = [0usize; 2];
        for (k, arm) in Arm::BOTH.iter().enumerate() {
            for (j, slot) in joints[k].iter_mut().enumerate() {
                *slot = index(format!("{}_j{}", arm.prefix(), j + 1))?;
            }
            let frame = format!("ee_{}", arm.prefix());
            ee[k] =
                model.frame_id(&frame).ok_or(EstimationError::UnknownName { field: "model frames", name: frame })?;
        }
        let g = model.gravity().norm();
        let data = Data::new(&model);
        let q = DVector::zeros(model.nq());
        let (v, a) = (DVector::zeros(model.nv()), DVector::zeros(model.nv()));
        Ok(ModelMassEstimator {
            data,
            q,
            v,
            a,
            lean,
            joints,
            ee,
            min_sensitivity2: (g * min_lever).powi(2),
            dynamic: config.dynamic,
            filters: [f; 2],
            model,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Unloaded torque of both arms at the state in `self.q` (`self.v`, `self.a`): the
    /// generalised gravity `g_0(q)`, or with `dynamic` the inverse dynamics.
    fn unloaded_torque(&mut self) -> Option<[SVector<f64, N>; 2]> {
        let full = if self.dynamic {
            self.model.rnea(&mut self.data, self.q.as_slice(), self.v.as_slice(), self.a.as_slice()).ok()?
        } else {
            self.model.generalized_gravity(&mut self.data, self.q.as_slice()).ok()?
        };
        let mut g0 = [SVector::<f64, N>::zeros(); 2];
        for (g, joints) in g0.iter_mut().zip(self.joints.iter()) {
            for (slot, &j) in g.iter_mut().zip(joints.iter()) {
                *slot = *full.get(j)?;
            }
        }
        Some(g0)
    }

    /// Joint torque `s = J_ee^T (a_ee - g)` that one kilogram at arm `k`'s end effector needs
    /// (`a_ee = 0` when static: `-J_ee^T g`).
    fn unit_payload_torque(&mut self, k: usize) -> Option<SVector<f64, N>> {
        let joints = self.joints.get(k)?;
        let frame = *self.ee.get(k)?;
        let gravity = self.model.gravity();
        let bias = if self.dynamic {
            let dj = self
                .model
                .frame_jacobian_time_variation_v(&mut self.data, self.q.as_slice(), self.v.as_slice(), frame)
                .ok()?;
            Vector3::new(dj[0], dj[1], dj[2])
        } else {
            Vector3::zeros()
        };
        let jac = self.model.frame_jacobian(&mut self.data, self.q.as_slice(), frame).ok()?;
        let mut acc = bias - gravity;
        if self.dynamic {
            for &j in joints.iter() {
                let qdd = *self.a.get(j)?;
                acc += Vector3::new(*jac.get((0, j))?, *jac.get((1, j))?, *jac.get((2, j))?) * qdd;
            }
        }
        let mut s = SVector::<f64, N>::zeros();
        for (slot, &j) in s.iter_mut().zip(joints.iter()) {
            let col = Vector3::new(*jac.get((0, j))?, *jac.get((1, j))?, *jac.get((2, j))?);
            *slot = col.dot(&acc);
        }
        Some(s)
    }

    /// One tick.
    pub fn step(&mut self, input: &ModelMassInput<N>) -> MassEstimate<2> {
        let [ix, iy, iz] = self.lean;
        for (i, value) in [(ix, input.lean[0]), (iy, input.lean[1]), (iz, input.yaw)] {
            if let Some(slot) = self.q.get_mut(i) {
                *slot = value;
            }
        }
        for (k, joints) in self.joints.iter().enumerate() {
            let (Some(qa), Some(va), Some(aa)) = (input.q.get(k), input.qd.get(k), input.qdd.get(k)) else {
                continue;
            };
            for (i, &j) in joints.iter().enumerate() {
                if let (Some(q), Some(v), Some(a)) = (self.q.get_mut(j), self.v.get_mut(j), self.a.get_mut(j)) {
                    *q = qa[i];
                    *v = if self.dynamic { va[i] } else { 0.0 };
                    *a = if self.dynamic { aa[i] } else { 0.0 };
                }
            }
        }
        let state_ok = self.q.iter().chain(self.v.iter()).chain(self.a.iter()).all(|x| x.is_finite());
        let g0 = if state_ok { self.unloaded_torque() } else { None };
        let mut out = MassEstimate { mass: 0.0, per_arm: [0.0; 2], raw: [None; 2] };
        for k in 0..2 {
            let raw = g0.and_then(|g0| {
                let g0 = g0.get(k)?;
                let tau = input.torque.get(k)?;
                let s = self.unit_payload_torque(k)?;
                let ss = s.norm_squared();
                if ss < self.min_sensitivity2 || !tau.iter().all(|x| x.is_finite()) {
                    None
                } else {
                    Some(s.dot(&(tau - g0)) / ss)
                }
            });
            if let (Some(f), Some(p), Some(r)) = (self.filters.get_mut(k), out.per_arm.get_mut(k), out.raw.get_mut(k)) {
                *p = f.step(raw);
                *r = raw;
                out.mass += *p;
            }
        }
        out
    }

    /// Set both arms' estimates.
    pub fn reset(&mut self, per_arm: f64) {
        self.filters.iter_mut().for_each(|f| f.reset(per_arm));
    }
}

/// A point where the payload rests: a frame and an offset in it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PayloadSite {
    pub frame: FrameId,
    pub offset: Vector3<f64>,
}

/// Configuration of [`SiteMassEstimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SiteMassConfig {
    /// The two sites; the payload is split evenly between them.
    pub sites: [PayloadSite; 2],
    /// First generalised coordinate of the arms and their number (at most `MAX_ARM`).
    pub arm_first: usize,
    pub n_arm: usize,
    /// Time constant (s) and tick (s) of the backward-Euler mass filter.
    pub time_constant: f64,
    pub dt: f64,
    /// Weigh through the measured motion (beyond eq. 3.15): a static estimate reads the body's
    /// and the arms' accelerations as load, which closes a loop through the COM-lean.
    pub dynamic: bool,
    /// Smallest `sum_i s_i^2` ((N m / kg)^2) of the per-kilogram joint torques `s` below which
    /// the load has almost no lever (arms hanging down) and the estimate holds.
    pub min_sensitivity: f64,
}

/// One tick's readings of [`SiteMassEstimator`]; the terms of `(q, velocity)` are in the
/// `Data` given to [`SiteMassEstimator::step`].
#[derive(Clone, Copy, Debug)]
pub struct SiteMassInput<'a> {
    /// Measured arm joint torques (N m), `n_arm` of them.
    pub torque: &'a [f64],
    /// The measured generalised velocity of the terms and its filtered derivative (`nv`
    /// each; read only when dynamic).
    pub velocity: &'a [f64],
    pub acceleration: &'a [f64],
}

/// Payload mass from the arm joint torques: the torque sensors read the arms' inverse dynamics
/// plus `-m J^T (g - a)` of the load at the sites (split evenly), `a` the sites'
/// accelerations; least squares over the arm joints, then a low-pass. Static (eq. 3.15 with the
/// model's gravity): `a = 0` and the inverse dynamics are the gravity torques. Holds no model:
/// it reads the terms the tick computed; `step` does not allocate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SiteMassEstimator {
    config: SiteMassConfig,
    filter: MassFilter,
}

impl SiteMassEstimator {
    pub fn new(config: SiteMassConfig) -> Result<SiteMassEstimator, EstimationError> {
        if config.n_arm > MAX_ARM {
            return Err(EstimationError::Dimension { argument: "n_arm", expected: MAX_ARM, got: config.n_arm });
        }
        positive("min_sensitivity", config.min_sensitivity)?;
        let filter = MassFilter::backward_euler(config.time_constant, config.dt, 0.0)?;
        Ok(SiteMassEstimator { config, filter })
    }

    pub fn config(&self) -> &SiteMassConfig {
        &self.config
    }
    /// The filtered estimate (kg).
    pub fn mass(&self) -> f64 {
        self.filter.mass()
    }
    pub fn reset(&mut self, mass: f64) {
        self.filter.reset(mass);
    }

    /// One tick at the terms of [`Model::compute_all_terms`] in `data` (an error if they are
    /// not there); returns the filtered estimate (kg).
    pub fn step(&mut self, model: &Model, data: &mut Data, input: &SiteMassInput) -> Result<f64, EstimationError> {
        let c = self.config;
        let nv = model.nv();
        let field = |source| EstimationError::Model { field: "payload site terms", source };
        for (argument, got, expected) in [
            ("torque", input.torque.len(), c.n_arm),
            ("velocity", input.velocity.len(), nv),
            ("acceleration", input.acceleration.len(), nv),
        ] {
            if got < expected {
                return Err(EstimationError::Dimension { argument, expected, got });
            }
        }
        // The arms' inverse dynamics: `M a + h` of the measured motion, or the gravity torques.
        let mut inverse_dynamics = [0.0; MAX_ARM];
        if c.dynamic {
            let (m, h) = (&data.mass_matrix, &data.nle);
            for (i, t) in inverse_dynamics.iter_mut().enumerate().take(c.n_arm) {
                let row = c.arm_first + i;
                let inertial: f64 = input
                    .acceleration
                    .iter()
                    .take(nv)
                    .enumerate()
                    .map(|(col, a)| m.get((row, col)).copied().unwrap_or(0.0) * a)
                    .sum();
                *t = h.get(row).copied().unwrap_or(0.0) + inertial;
            }
        } else {
            for (t, g) in inverse_dynamics.iter_mut().zip(data.gravity.iter().skip(c.arm_first)) {
                *t = *g;
            }
        }
        let gvec = model.gravity();
        let mut lever = [0.0; MAX_ARM];
        for s in c.sites {
            // The site's acceleration `J a_q + Jdot v`: that of the frame origin (linear and
            // angular) and the frame's angular velocity, carried to the site below.
            let motion = if c.dynamic {
                let bias = model.frame_jacobian_time_variation_v_at_terms(data, s.frame).map_err(field)?;
                let jac = model.frame_jacobian_at_terms(data, s.frame).map_err(field)?;
                let (mut lin, mut ang, mut omega) =
                    (bias.fixed_rows::<3>(0).into_owned(), bias.fixed_rows::<3>(3).into_owned(), Vector3::zeros());
                for (col, (aq, vq)) in input.acceleration.iter().zip(input.velocity.iter()).enumerate().take(nv) {
                    let (jl, ja) = jacobian_column(jac, col);
                    lin += jl * *aq;
                    ang += ja * *aq;
                    omega += ja * *vq;
                }
                Some((lin, ang, omega))
            } else {
                model.frame_jacobian_at_terms(data, s.frame).map_err(field)?;
                None
            };
            let r = data.frame_placement(s.frame).map(|m| m.rot * s.offset).unwrap_or_default();
            let jac = &data.jacobian;
            let site_acceleration = motion
                .map_or(Vector3::zeros(), |(lin, ang, omega)| lin + ang.cross(&r) + omega.cross(&omega.cross(&r)));
            let load = gvec - site_acceleration;
            for (i, l) in lever.iter_mut().enumerate().take(c.n_arm) {
                let (lin, ang) = jacobian_column(jac, c.arm_first + i);
                // Point Jacobian of the site: v_p = v_o + w x r.
                let jp = lin + ang.cross(&r);
                *l += 0.5 * jp.dot(&load);
            }
        }
        let mut num = 0.0;
        let mut den = 0.0;
        for ((l, torque), expected) in lever.iter().zip(input.torque.iter()).zip(inverse_dynamics.iter()).take(c.n_arm)
        {
            num -= l * (torque - expected);
            den += l * l;
        }
        let raw = (den > c.min_sensitivity).then(|| (num / den).max(0.0));
        Ok(self.filter.step(raw))
    }
}

/// The linear and angular parts of column `c` of a 6 x nv frame Jacobian (zero beyond it).
pub fn jacobian_column(jac: &DMatrix<f64>, c: usize) -> (Vector3<f64>, Vector3<f64>) {
    let at = |r: usize| jac.get((r, c)).copied().unwrap_or(0.0);
    (Vector3::new(at(0), at(1), at(2)), Vector3::new(at(3), at(4), at(5)))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use ballbot_model::Inertia;
    use nalgebra::{Matrix3, Vector2};

    pub(crate) const URDF_2DOF: &str = ballbot_model::ballbot::Variant::TwoDof.urdf();

    /// The 2-DOF model with point masses `m[k]` at `ee_left` / `ee_right`.
    pub(crate) fn loaded(m: [f64; 2]) -> Model {
        let mut model = Model::from_urdf_str(URDF_2DOF).unwrap();
        for (k, name) in ["ee_left", "ee_right"].iter().enumerate() {
            let id = model.frame_id(name).unwrap();
            let f = model.frames()[id].clone();
            let base = *model.body_inertia(f.body).unwrap();
            let payload = f.placement.act_inertia(&Inertia::new(m[k], Vector3::zeros(), Matrix3::zeros()));
            model.set_body_inertia(f.body, base.add(&payload)).unwrap();
        }
        model
    }

    /// Full 2-DOF coordinates: lean, yaw, both arms `[j1, j2]`.
    pub(crate) fn q2(lean: [f64; 2], yaw: f64, arms: [[f64; 2]; 2]) -> Vec<f64> {
        vec![0.3, -0.2, lean[0], lean[1], yaw, arms[0][0], arms[0][1], arms[1][0], arms[1][1]]
    }

    fn gravity_torques(model: &Model, q: &[f64]) -> [[f64; 2]; 2] {
        let mut data = Data::new(model);
        let g = model.generalized_gravity(&mut data, q).unwrap();
        [[g[5], g[6]], [g[7], g[8]]]
    }

    #[test]
    fn the_arm_angle_to_gravity_is_alpha_minus_lean() {
        // FK of the massless-tube tip: the direction from the shoulder in the world.
        let model = Model::from_urdf_str(URDF_2DOF).unwrap();
        let mut data = Data::new(&model);
        let (alpha, phi) = (1.2, 0.15);
        let q = q2([phi, 0.0], 0.0, [[alpha, 0.0], [alpha, 0.0]]);
        model.forward_kinematics(&mut data, &q).unwrap();
        let ee = data.frame_placement(model.frame_id("ee_left").unwrap()).unwrap().trans;
        let sh = data.frame_placement(model.frame_id("left_j1").unwrap()).unwrap().trans;
        let d = (ee - sh) / L_ARM;
        assert!((d.x - (alpha - phi).sin()).abs() < 1e-12);
        assert!((d.z + (alpha - phi).cos()).abs() < 1e-12);
        assert!(d.y.abs() < 1e-12);
    }

    #[test]
    fn lever_arm_matches_the_model_gravity_torque_of_a_payload() {
        // Torque of a 7 kg payload alone = generalised gravity (loaded - unloaded), any lean,
        // yaw and abduction; the planar form is its sagittal case.
        let m = 7.0;
        let unloaded = Model::from_urdf_str(URDF_2DOF).unwrap();
        let heavy = loaded([m, m]);
        for &(lx, ly, yaw, alpha, beta) in &[
            (0.0, 0.0, 0.0, 1.4, 0.0),
            (-0.108, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0),
            (0.2, 0.0, 0.0, 0.3, 0.0),
            (0.1, -0.07, 0.4, 0.9, 0.3),
            (-0.05, 0.12, -1.1, 2.2, 0.8),
        ] {
            let q = q2([lx, ly], yaw, [[alpha, beta], [alpha, beta]]);
            let (g1, g0) = (gravity_torques(&heavy, &q), gravity_torques(&unloaded, &q));
            let up = up_in_body([lx, ly], yaw);
            for (k, arm) in Arm::BOTH.iter().enumerate() {
                let payload = g1[k][0] - g0[k][0];
                let lever = lever_arm_3d(L_ARM, alpha, beta, *arm, &up);
                let g = unloaded.gravity().norm();
                assert!((payload - m * g * lever).abs() < 1e-9, "{arm:?} q {q:?}: {payload} vs {}", m * g * lever);
                if ly == 0.0 && yaw == 0.0 {
                    assert!((lever - lever_arm(L_ARM, alpha, lx) * beta.cos()).abs() < 1e-12);
                }
            }
        }
        // The sign: leaning forward (toward the load) shortens the lever.
        assert!(lever_arm(L_ARM, 1.0, 0.1) < lever_arm(L_ARM, 1.0, 0.0));
        assert!(lever_arm(L_ARM, 1.0, -0.1) > lever_arm(L_ARM, 1.0, 0.0));
    }

    #[test]
    fn closed_form_with_and_without_the_tube_on_model_torques() {
        // Static torques from the model (payload + 0.5 kg tube) read by eq. 3.13: the thesis
        // form is biased by the tube (0.25 kg per arm), the tube-corrected form is exact.
        let total = 10.0;
        let model = loaded([total / 2.0, total / 2.0]);
        let mut thesis = SeaMassEstimator::new(SeaMassConfig::thesis()).unwrap();
        let mut tubes = SeaMassEstimator::new(SeaMassConfig::with_urdf_tubes()).unwrap();
        for &(alpha, phi) in &[(1.396, -0.05), (0.5, 0.02), (std::f64::consts::FRAC_PI_2, -0.108)] {
            let q = q2([phi, 0.0], 0.0, [[alpha, 0.0], [alpha, 0.0]]);
            let g = gravity_torques(&model, &q);
            let input = SeaMassInput {
                lean: [phi, 0.0],
                yaw: 0.0,
                arms: [
                    ArmReading { alpha, beta: 0.0, torque: g[0][0] },
                    ArmReading { alpha, beta: 0.0, torque: g[1][0] },
                ],
            };
            thesis.reset(0.0);
            tubes.reset(0.0);
            let (mut a, mut b) = (thesis.step(&input), tubes.step(&input));
            for _ in 0..200 {
                a = thesis.step(&input);
                b = tubes.step(&input);
            }
            assert!((a.mass - (total + 0.5)).abs() < 1e-6, "thesis form {}", a.mass);
            assert!((b.mass - total).abs() < 1e-6, "with tubes {}", b.mass);
        }
    }

    #[test]
    fn model_based_estimate_is_exact_on_static_torques_for_any_pose() {
        let model = loaded([6.0, 3.5]);
        let mut est =
            ModelMassEstimator::<2>::new(Model::from_urdf_str(URDF_2DOF).unwrap(), ModelMassConfig::default()).unwrap();
        for &(lx, ly, yaw, a, b) in
            &[(0.0, 0.0, 0.0, 1.396, 0.0), (0.1, -0.05, 0.7, 0.8, 0.4), (-0.1, 0.0, 0.0, 2.0, 0.0)]
        {
            let q = q2([lx, ly], yaw, [[a, b], [a * 0.9, b]]);
            let g = gravity_torques(&model, &q);
            let input = ModelMassInput::new(
                [lx, ly],
                yaw,
                [Vector2::new(a, b), Vector2::new(a * 0.9, b)],
                [Vector2::new(g[0][0], g[0][1]), Vector2::new(g[1][0], g[1][1])],
            );
            est.reset(0.0);
            let first = est.step(&input);
            assert!((first.raw[0].unwrap() - 6.0).abs() < 1e-9 && (first.raw[1].unwrap() - 3.5).abs() < 1e-9);
            let mut out = first;
            for _ in 0..300 {
                out = est.step(&input);
            }
            assert!((out.mass - 9.5).abs() < 1e-6, "{out:?}");
        }
    }

    #[test]
    fn dynamic_model_based_estimate_is_exact_on_inverse_dynamics_torques() {
        // Torques of a moving loaded arm (RNEA with the payload): the static form reads the
        // payload's inertial torque as mass, the dynamic form is exact.
        let model = loaded([5.0, 5.0]);
        let mut data = Data::new(&model);
        let (a, ad, add) = (0.4, 0.9, 1.3);
        let q = q2([0.0; 2], 0.0, [[a, 0.1], [a, 0.1]]);
        let v = [0.0, 0.0, 0.0, 0.0, 0.0, ad, 0.0, ad, 0.0];
        let acc = [0.0, 0.0, 0.0, 0.0, 0.0, add, 0.0, add, 0.0];
        let tau = model.rnea(&mut data, &q, &v, &acc).unwrap().clone();
        let qa = [Vector2::new(a, 0.1), Vector2::new(a, 0.1)];
        let mut input =
            ModelMassInput::new([0.0; 2], 0.0, qa, [Vector2::new(tau[5], tau[6]), Vector2::new(tau[7], tau[8])]);
        input.qd = [Vector2::new(ad, 0.0); 2];
        input.qdd = [Vector2::new(add, 0.0); 2];
        let unloaded = Model::from_urdf_str(URDF_2DOF).unwrap();
        let mut stat = ModelMassEstimator::<2>::new(unloaded.clone(), ModelMassConfig::default()).unwrap();
        let mut dynm =
            ModelMassEstimator::<2>::new(unloaded, ModelMassConfig { dynamic: true, ..ModelMassConfig::default() })
                .unwrap();
        let (s, d) = (stat.step(&input), dynm.step(&input));
        assert!((d.raw[0].unwrap() - 5.0).abs() < 1e-9 && (d.raw[1].unwrap() - 5.0).abs() < 1e-9, "{d:?}");
        assert!((s.raw[0].unwrap() - 5.0).abs() > 0.3, "{s:?}");
    }

    #[test]
    fn unobservable_when_hanging_and_the_step_response_has_the_documented_time_constant() {
        let mut est = SeaMassEstimator::new(SeaMassConfig::thesis()).unwrap();
        let reading = |alpha: f64, m: f64| ArmReading { alpha, beta: 0.0, torque: m * G * L_ARM * alpha.sin() };
        // Hanging: no information, the estimate holds at its value.
        let out = est.step(&SeaMassInput { lean: [0.0; 2], yaw: 0.0, arms: [reading(0.05, 5.0), reading(0.05, 5.0)] });
        assert!(!out.observable() && out.mass == 0.0);
        // A 10 kg payload appears at 80 deg: 1 - exp(-t / 20 ms).
        let dt = 0.002;
        let mut t = 0.0;
        let mut m = 0.0;
        while t < 0.06 - 1e-12 {
            m = est
                .step(&SeaMassInput { lean: [0.0; 2], yaw: 0.0, arms: [reading(1.396, 5.0), reading(1.396, 5.0)] })
                .mass;
            t += dt;
        }
        let expected = 10.0 * (1.0 - (-0.06f64 / DEFAULT_TIME_CONSTANT).exp());
        assert!((m - expected).abs() < 1e-9, "{m} vs {expected}");
        assert!(m > 9.5);
    }

    #[test]
    fn deflection_form_agrees_with_the_torque_form() {
        let ks = 300.0;
        let (alpha, phi) = (1.2, -0.04);
        let m = 4.0;
        let tau = m * G * lever_arm(L_ARM, alpha, phi);
        let defl = tau / ks;
        let via = mass_from_deflection(ks, defl, L_ARM, alpha, phi, G, 0.1).unwrap();
        assert!((via - m).abs() < 1e-12);
        let r = ArmReading::from_deflection(alpha, 0.0, ks, defl);
        assert!((r.torque - tau).abs() < 1e-12);
        assert_eq!(mass_from_deflection(ks, defl, L_ARM, 0.01, 0.0, G, 0.1), None);
    }

    #[test]
    fn the_payload_is_weighed_through_the_motion_of_the_body_and_arms() {
        use ballbot_model::ballbot::{forearm_point, Variant, NB};
        // A body that leans, yaws and rolls, arms moving, all with accelerations: the torque
        // sensors read the arms' inverse dynamics plus the load of 6 kg at the sites (the 2-DOF
        // hands; a plank on the 7-DOF forearms), whose accelerations come here from second
        // differences of the sites' positions.
        for variant in [Variant::TwoDof, Variant::SevenDof] {
            let model = Model::from_urdf_str(variant.urdf()).unwrap();
            let mut data = Data::new(&model);
            let sites = match variant {
                Variant::TwoDof => ["ee_left", "ee_right"]
                    .map(|n| PayloadSite { frame: model.frame(n).unwrap(), offset: Vector3::zeros() }),
                Variant::SevenDof => Arm::BOTH.map(|arm| {
                    let (frame, offset) = forearm_point(&model, arm, 0.8).unwrap();
                    PayloadSite { frame, offset }
                }),
            };
            let nv = model.nv();
            let pick = |values: [f64; 5], arm: f64, i: usize| {
                values
                    .get(i)
                    .copied()
                    .unwrap_or(arm * (1.0 + 0.1 * i as f64) * if i.is_multiple_of(2) { 1.0 } else { -0.5 })
            };
            let q: Vec<f64> = (0..nv).map(|i| pick([0.3, -0.2, 0.05, -0.03, 0.4], 0.6, i)).collect();
            let v: Vec<f64> = (0..nv).map(|i| pick([0.4, -0.3, 0.3, -0.2, 0.5], 0.5, i)).collect();
            let a: Vec<f64> = (0..nv).map(|i| pick([1.5, 0.8, -2.5, 1.8, 1.0], 2.0, i)).collect();
            let mass = 6.0;
            let h = 1e-4;
            let mut torque = model.rnea(&mut data, &q, &v, &a).unwrap().as_slice()[NB..].to_vec();
            let mut site_position = |q: &[f64], s: &PayloadSite| {
                model.forward_kinematics(&mut data, q).unwrap();
                data.frame_placement(s.frame).map(|m| m.trans + m.rot * s.offset).unwrap()
            };
            for s in &sites {
                let at = |t: f64| -> Vec<f64> { (0..nv).map(|i| q[i] + v[i] * t + 0.5 * a[i] * t * t).collect() };
                let (before, now, after) =
                    (site_position(&at(-h), s), site_position(&at(0.0), s), site_position(&at(h), s));
                let load = model.gravity() - (after - 2.0 * now + before) / (h * h);
                // The site's point Jacobian, by central differences along each coordinate.
                for (i, t) in torque.iter_mut().enumerate() {
                    let mut dq = q.clone();
                    dq[NB + i] += h;
                    let plus = site_position(&dq, s);
                    dq[NB + i] -= 2.0 * h;
                    let minus = site_position(&dq, s);
                    *t -= 0.5 * mass * ((plus - minus) / (2.0 * h)).dot(&load);
                }
            }
            model.compute_all_terms(&mut data, &q, &v).unwrap();
            let mut weigh = |dynamic: bool| {
                let config = SiteMassConfig {
                    sites,
                    arm_first: NB,
                    n_arm: nv - NB,
                    time_constant: 0.02,
                    dt: 0.002,
                    dynamic,
                    min_sensitivity: 0.1,
                };
                let mut est = SiteMassEstimator::new(config).unwrap();
                let input = SiteMassInput { torque: &torque, velocity: &v, acceleration: &a };
                (0..2000).map(|_| est.step(&model, &mut data, &input).unwrap()).last().unwrap()
            };
            let dynamic = weigh(true);
            assert!((dynamic - mass).abs() < 1e-5 * mass, "{variant:?}: {dynamic}");
            // The static estimate (eq. 3.15) takes the accelerations for load.
            let fixed = weigh(false);
            assert!((fixed - mass).abs() > 0.05 * mass, "{variant:?}: {fixed}");
        }
    }

    #[test]
    fn the_site_estimate_needs_the_terms_and_checks_its_inputs() {
        let model = Model::from_urdf_str(URDF_2DOF).unwrap();
        let mut data = Data::new(&model);
        let site = PayloadSite { frame: model.frame("ee_left").unwrap(), offset: Vector3::zeros() };
        let config = SiteMassConfig {
            sites: [site; 2],
            arm_first: 5,
            n_arm: 4,
            time_constant: 0.02,
            dt: 0.002,
            dynamic: true,
            min_sensitivity: 0.1,
        };
        let mut est = SiteMassEstimator::new(config).unwrap();
        let zeros = [0.0; 9];
        let input = SiteMassInput { torque: &zeros[..4], velocity: &zeros, acceleration: &zeros };
        assert!(matches!(est.step(&model, &mut data, &input), Err(EstimationError::Model { .. })));
        let short = SiteMassInput { velocity: &zeros[..3], ..input };
        assert!(matches!(est.step(&model, &mut data, &short), Err(EstimationError::Dimension { .. })));
        assert!(SiteMassEstimator::new(SiteMassConfig { n_arm: 15, ..config }).is_err());
    }

    #[test]
    fn configs_are_validated_by_field() {
        let bad = SeaMassConfig { l_arm: -1.0, ..SeaMassConfig::thesis() };
        assert_eq!(
            SeaMassEstimator::new(bad).unwrap_err(),
            EstimationError::NotPositive { field: "l_arm", value: -1.0 }
        );
        let bad = SeaMassConfig { min_lever: 0.7, ..SeaMassConfig::thesis() };
        assert!(matches!(SeaMassEstimator::new(bad), Err(EstimationError::OutOfRange { field: "min_lever", .. })));
        let bad = SeaMassConfig { time_constant: 0.0, ..SeaMassConfig::thesis() };
        assert!(matches!(SeaMassEstimator::new(bad), Err(EstimationError::NotPositive { field: "time_constant", .. })));
        let seven = Model::from_urdf_str(URDF_2DOF).unwrap();
        assert!(matches!(
            ModelMassEstimator::<7>::new(seven, ModelMassConfig::default()),
            Err(EstimationError::UnknownName { .. })
        ));
    }
}
