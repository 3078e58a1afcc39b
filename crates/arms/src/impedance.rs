//! Joint torque-compliant control with gravity compensation and torque feedback (4.4.1,
//! eq. 4.1, Fig. 4.15), with the joint-limit safety check in the loop.
//!
//! Per arm of `N` joints, every arm tick (250 Hz):
//!
//! 1. the reference `(q_d, qd_d, qdd_d)` is clamped into the soft joint limits (safety check,
//!    if configured to);
//! 2. the model torque is the arm's entries of the generalised gravity `g(q)` of the whole
//!    robot at the measured lean, yaw and arm configuration (eq. 4.1's `g(alpha)`), or, with
//!    `inertial_feedforward`, the inverse dynamics `M(q) qdd_d + C(q, qd) qd + g(q)` of the arm
//!    on a fixed body (RNEA) — both from `ballbot-model`, held with its `Data`;
//! 3. the joint torque command (eq. 4.1 without its last term)
//!    `tau_c = model + K_p (q_d - q) + K_d (qd_d - qd) + tau_i + tau_ff + tau_safety`,
//!    saturated, with the optional bounded integral `tau_i` (beyond eq. 4.1: it takes up a load
//!    the model lacks) stepped every tick by `K_p (q_d - q) T / T_i` over the arm period `T`,
//!    and `tau_safety` the safety check's (which governs the rest less the model torque, and
//!    discharges the integral's push toward a limit a joint is beyond);
//! 4. the torque-feedback inner loop `tau_m = tau_c + K_t (tau_c - tau)`, saturated to the URDF
//!    effort limits. Eq. 4.1 writes the measured torque `tau` subtracted from the command: the
//!    torque error `tau_c - tau` is what the inner loop acts on, and with `K_t = 1` and the
//!    feed-forward `tau_c` this is the DLR-style law of 4.4.1 (thesis ref. 55). It makes the link feel
//!    `1 / (1 + K_t)` of the joint friction. At 250 Hz with one sample of sensor delay the loop
//!    has a pole at `-K_t`, so `K_t < 1` is required (and checked).
//!
//! The arm's own payload (if known, e.g. from the mass estimator) is added to the model at the
//! end-effector frame with [`JointImpedance::set_payload`], which does not allocate either. A
//! caller that has the model torque already (the control stack computes the whole robot's
//! gravity once per tick) passes it in [`JointImpedanceInput::model_torque`] instead.
//!
//! # Gains
//!
//! Eq. 4.1 has constant diagonal `K_p`, `K_d`. A joint's inertia changes with the pose (the
//! 7-DOF arm's axial joints J3 and J5 by a factor of 20-50 between hanging and a bent elbow),
//! and the sampled loop (250 Hz, one sample of sensor delay, a velocity filter) is stable
//! only for `K_d / m` below about 100 rad/s, so constant gains must be sized on the smallest
//! inertia a joint sees and are soft at the heavy poses. The optional [`InertiaSchedule`]
//! (beyond the thesis) instead sets, every tick, `K_p = m_i(q) w_i^2`, `K_d = 2 zeta m_i(q) w_i`
//! with `m_i(q) = 1 / (M_arm(q)^-1)_ii` the joint's effective inertia from the CRBA: the same
//! bandwidth `w_i` at every pose.

use ballbot_model::{Data, Inertia, Model, Se3};
use nalgebra::{DVector, Matrix3, SVector, Vector3};

use crate::error::{check_vector, positive, ArmsError};
use crate::safety::{SafetyCheck, SafetyConfig, SafetyOutput};
use crate::trajectory::JointSample;

pub use ballbot_model::ballbot::Arm;

/// Configuration of [`JointImpedance`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointImpedanceConfig<const N: usize> {
    pub arm: Arm,
    /// Stiffness `K_p` (N m/rad) and damping `K_d` (N m s/rad), diagonal (eq. 4.1).
    pub kp: SVector<f64, N>,
    pub kd: SVector<f64, N>,
    /// Torque-feedback gain `K_t` per joint, in `[0, 1)` (0: no torque feedback).
    pub kt: SVector<f64, N>,
    /// Add the model gravity `g(q)` (eq. 4.1).
    pub gravity_compensation: bool,
    /// Use the inverse dynamics with the reference acceleration instead of `g(q)` alone.
    pub inertial_feedforward: bool,
    /// Fraction of the URDF effort limit (Table 4.3 peak torque) the output is saturated to.
    pub effort_scale: f64,
    /// The joint-limit safety check (4.4.1), on the URDF limits.
    pub safety: Option<SafetyConfig<N>>,
    /// Inertia-scaled gains instead of the constant `kp`, `kd` (module docs, "Gains").
    pub schedule: Option<InertiaSchedule<N>>,
    /// Integral time `T_i` (s) of the position integral `tau_i += K_p (q_d - q) T / T_i`;
    /// 0 switches it off.
    pub integral_time: f64,
    /// Bound of `|tau_i|` as a fraction of each joint's effort limit, in `[0, 1]`.
    pub integral_limit: f64,
}

/// Gains scaled by the joint's effective inertia at the current pose: `K_p = m_i(q) w_i^2`,
/// `K_d = 2 zeta m_i(q) w_i`, `m_i(q) = 1 / (M_arm(q)^-1)_ii`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InertiaSchedule<const N: usize> {
    /// Closed-loop bandwidth per joint (rad/s).
    pub bandwidth: SVector<f64, N>,
    /// Damping ratio.
    pub damping: f64,
}

impl<const N: usize> JointImpedanceConfig<N> {
    /// Gains `kp`, `kd`, no torque feedback, gravity compensation on, no safety check.
    pub fn new(arm: Arm, kp: SVector<f64, N>, kd: SVector<f64, N>) -> Self {
        JointImpedanceConfig {
            arm,
            kp,
            kd,
            kt: SVector::zeros(),
            gravity_compensation: true,
            inertial_feedforward: false,
            effort_scale: 1.0,
            safety: None,
            schedule: None,
            integral_time: 0.0,
            integral_limit: 0.0,
        }
    }
}

/// Input of one arm tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointImpedanceInput<const N: usize> {
    /// Measured joint positions and (filtered) velocities.
    pub q: SVector<f64, N>,
    pub qd: SVector<f64, N>,
    /// Measured joint torques (torque sensors, N m).
    pub tau_measured: SVector<f64, N>,
    /// IMU lean `[lean_x, lean_y]` and yaw (rad).
    pub lean: [f64; 2],
    pub yaw: f64,
    /// Reference from the trajectory generator.
    pub reference: JointSample<N>,
    /// Extra feed-forward torque (N m), e.g. from a task-space or whole-body controller.
    pub tau_ff: SVector<f64, N>,
    /// The model torque computed by the caller (used instead of `g(q)` or the inverse
    /// dynamics of this controller's own model); `None`: computed here.
    pub model_torque: Option<SVector<f64, N>>,
    /// The arm loop's period (s), the integral's time step; finite and not negative.
    pub period: f64,
}

impl<const N: usize> JointImpedanceInput<N> {
    /// Hold the measured position, everything else zero.
    pub fn holding(q: SVector<f64, N>) -> Self {
        JointImpedanceInput {
            q,
            qd: SVector::zeros(),
            tau_measured: SVector::zeros(),
            lean: [0.0; 2],
            yaw: 0.0,
            reference: JointSample::at_rest(q),
            tau_ff: SVector::zeros(),
            model_torque: None,
            period: 0.0,
        }
    }
}

/// Output of one arm tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointImpedanceOutput<const N: usize> {
    /// Motor torque command after the torque-feedback loop and saturation (N m): send this.
    pub tau_motor: SVector<f64, N>,
    /// Joint torque command `tau_c` (saturated).
    pub tau_command: SVector<f64, N>,
    /// Model torque used: `g(q)` or the inverse dynamics.
    pub model_torque: SVector<f64, N>,
    /// Safety-check torque and the joints beyond a soft limit.
    pub safety_torque: SVector<f64, N>,
    pub safety_active: [bool; N],
    /// Stiffness and damping used this tick (the schedule's, or the constant ones).
    pub kp: SVector<f64, N>,
    pub kd: SVector<f64, N>,
    /// Joints whose output hit the effort limit.
    pub saturated: [bool; N],
    /// `false`: a position, velocity or reference input was not finite and the output is zero
    /// (the supervisor owns the reaction). A non-finite torque reading only skips the
    /// torque feedback.
    pub valid: bool,
}

impl<const N: usize> JointImpedanceOutput<N> {
    fn zero() -> Self {
        JointImpedanceOutput {
            tau_motor: SVector::zeros(),
            tau_command: SVector::zeros(),
            model_torque: SVector::zeros(),
            safety_torque: SVector::zeros(),
            safety_active: [false; N],
            kp: SVector::zeros(),
            kd: SVector::zeros(),
            saturated: [false; N],
            valid: false,
        }
    }
}

/// Joint impedance controller of one arm (eq. 4.1, Fig. 4.15).
#[derive(Clone, Debug)]
pub struct JointImpedance<const N: usize> {
    config: JointImpedanceConfig<N>,
    /// The arm's own model, for its model torque and inertia; `None` when the caller gives the
    /// model torque every tick ([`JointImpedance::with_given_model_torque`]).
    dynamics: Option<Box<ArmDynamics>>,
    base: [usize; 3],
    joints: [usize; N],
    effort: SVector<f64, N>,
    lower: SVector<f64, N>,
    upper: SVector<f64, N>,
    safety: Option<SafetyCheck<N>>,
    /// The position integral `tau_i` (N m).
    integral: SVector<f64, N>,
}

/// The model, workspace and configuration an arm computes its own model torque with.
#[derive(Clone, Debug)]
struct ArmDynamics {
    model: Model,
    data: Data,
    q: DVector<f64>,
    v: DVector<f64>,
    a: DVector<f64>,
    ee_body: usize,
    ee_placement: Se3,
    ee_body_inertia: Inertia,
    payload: Inertia,
}

impl<const N: usize> JointImpedance<N> {
    /// A controller for `config.arm` of `model` (the robot's URDF model, without payload);
    /// the arm's joints are `{left,right}_j1..N` and its end effector `ee_{left,right}`.
    pub fn new(model: Model, config: JointImpedanceConfig<N>) -> Result<Self, ArmsError> {
        let mut arm = JointImpedance::build(&model, config)?;
        let ee_name = format!("ee_{}", config.arm.prefix());
        let ee = model.frame_id(&ee_name).ok_or(ArmsError::UnknownName { what: "frame", name: ee_name })?;
        let frame =
            model.frames().get(ee).cloned().ok_or(ArmsError::UnknownName { what: "frame", name: format!("#{ee}") })?;
        let ee_body_inertia = model.body_inertia(frame.body).copied().unwrap_or_default();
        let nv = model.nv();
        arm.dynamics = Some(Box::new(ArmDynamics {
            data: Data::new(&model),
            q: DVector::zeros(nv),
            v: DVector::zeros(nv),
            a: DVector::zeros(nv),
            ee_body: frame.body,
            ee_placement: frame.placement,
            ee_body_inertia,
            payload: Inertia::ZERO,
            model,
        }));
        Ok(arm)
    }

    /// A controller that holds no model: every tick's input gives its model torque
    /// ([`JointImpedanceInput::model_torque`]), as the control stack does from its one model.
    /// Without a model it has no inertia schedule (`config.schedule` is rejected), and a tick
    /// that compensates gravity but is given no model torque outputs nothing (`valid` false).
    pub fn with_given_model_torque(model: &Model, config: JointImpedanceConfig<N>) -> Result<Self, ArmsError> {
        if config.schedule.is_some() {
            return Err(ArmsError::OutOfRange {
                field: "schedule",
                index: 0,
                value: f64::NAN,
                reason: "an inertia schedule needs the arm's model (JointImpedance::new)",
            });
        }
        JointImpedance::build(model, config)
    }

    /// The controller without its own model.
    fn build(model: &Model, config: JointImpedanceConfig<N>) -> Result<Self, ArmsError> {
        check_vector("kp", &config.kp, true)?;
        check_vector("kd", &config.kd, true)?;
        check_vector("kt", &config.kt, true)?;
        for (index, &value) in config.kt.iter().enumerate() {
            if value >= 1.0 {
                return Err(ArmsError::OutOfRange {
                    field: "kt",
                    index,
                    value,
                    reason: "the torque loop with one sample of delay needs K_t < 1",
                });
            }
        }
        if let Some(sch) = &config.schedule {
            check_vector("schedule.bandwidth", &sch.bandwidth, true)?;
            positive("schedule.damping", sch.damping)?;
        }
        if !(config.integral_time.is_finite() && config.integral_time >= 0.0) {
            return Err(ArmsError::Negative { field: "integral_time", index: 0, value: config.integral_time });
        }
        if !(0.0..=1.0).contains(&config.integral_limit) {
            return Err(ArmsError::OutOfRange {
                field: "integral_limit",
                index: 0,
                value: config.integral_limit,
                reason: "a fraction of the effort limit, in [0, 1]",
            });
        }
        let scale = positive("effort_scale", config.effort_scale)?;
        if scale > 1.0 {
            return Err(ArmsError::OutOfRange {
                field: "effort_scale",
                index: 0,
                value: scale,
                reason: "at most 1 (the URDF effort limit)",
            });
        }
        let index = |name: String| model.joint_index(&name).ok_or(ArmsError::UnknownName { what: "joint", name });
        let base = [index("lean_x".into())?, index("lean_y".into())?, index("yaw".into())?];
        let prefix = config.arm.prefix();
        let mut joints = [0usize; N];
        let found = (1..).take_while(|k| model.joint_index(&format!("{prefix}_j{k}")).is_some()).count();
        if found != N {
            return Err(ArmsError::ArmDof { arm: prefix, expected: N, found });
        }
        for (k, slot) in joints.iter_mut().enumerate() {
            *slot = index(format!("{prefix}_j{}", k + 1))?;
        }
        let js = model.joints();
        let pick = |f: fn(&ballbot_model::Joint) -> f64| {
            SVector::<f64, N>::from_fn(|i, _| joints.get(i).and_then(|&j| js.get(j)).map(f).unwrap_or(0.0))
        };
        let effort = pick(|j| j.effort) * scale;
        let (lower, upper) = (pick(|j| j.lower), pick(|j| j.upper));
        let safety = match config.safety {
            Some(s) => Some(SafetyCheck::new(lower, upper, s)?),
            None => None,
        };
        Ok(JointImpedance {
            config,
            dynamics: None,
            base,
            joints,
            effort,
            lower,
            upper,
            safety,
            integral: SVector::zeros(),
        })
    }

    pub fn config(&self) -> &JointImpedanceConfig<N> {
        &self.config
    }
    /// Effort limits used for saturation (N m).
    pub fn effort_limits(&self) -> &SVector<f64, N> {
        &self.effort
    }
    /// Hard (URDF) joint limits.
    pub fn limits(&self) -> (&SVector<f64, N>, &SVector<f64, N>) {
        (&self.lower, &self.upper)
    }
    pub fn safety(&self) -> Option<&SafetyCheck<N>> {
        self.safety.as_ref()
    }
    /// Coordinates of this arm's joints in the model.
    pub fn joint_indices(&self) -> &[usize; N] {
        &self.joints
    }

    /// Change the stiffness and damping (e.g. softer for contact); validated, no allocation.
    pub fn set_gains(&mut self, kp: SVector<f64, N>, kd: SVector<f64, N>) -> Result<(), ArmsError> {
        check_vector("kp", &kp, true)?;
        check_vector("kd", &kd, true)?;
        self.config.kp = kp;
        self.config.kd = kd;
        Ok(())
    }

    /// A point payload of `mass` kg at `com` in the end-effector frame, for the gravity
    /// compensation (and the inertial feed-forward). Replaces the previous payload; no
    /// allocation, callable every tick.
    pub fn set_payload(&mut self, mass: f64, com: Vector3<f64>) -> Result<(), ArmsError> {
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(ArmsError::Negative { field: "payload mass", index: 0, value: mass });
        }
        if let Some((index, &value)) = com.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(ArmsError::NotFinite { field: "payload com", index, value });
        }
        let Some(d) = self.dynamics.as_mut() else {
            return Err(ArmsError::UnknownName {
                what: "model of the arm (its model torque is given)",
                name: "payload".into(),
            });
        };
        let payload = d.ee_placement.act_inertia(&Inertia::new(mass, com, Matrix3::zeros()));
        d.model
            .set_body_inertia(d.ee_body, d.ee_body_inertia.add(&payload))
            .map_err(|source| ArmsError::Model { field: "payload", source })?;
        d.payload = payload;
        Ok(())
    }

    /// The position integral `tau_i` (N m).
    pub fn integral(&self) -> &SVector<f64, N> {
        &self.integral
    }

    /// Payload mass currently compensated (kg).
    pub fn payload_mass(&self) -> f64 {
        self.dynamics.as_ref().map_or(0.0, |d| d.payload.mass)
    }

    /// Model torque on the arm's joints at the configuration in `self.q` (and `self.v`,
    /// `self.a` for the inertial feed-forward).
    fn model_torque(&mut self, inertial: bool) -> Option<SVector<f64, N>> {
        let d = self.dynamics.as_deref_mut()?;
        let tau = if inertial {
            d.model.rnea(&mut d.data, d.q.as_slice(), d.v.as_slice(), d.a.as_slice()).ok()?
        } else {
            d.model.generalized_gravity(&mut d.data, d.q.as_slice()).ok()?
        };
        let mut out = SVector::<f64, N>::zeros();
        for (slot, &j) in out.iter_mut().zip(self.joints.iter()) {
            *slot = *tau.get(j)?;
        }
        Some(out)
    }

    /// Effective joint inertias `1 / (M_arm^-1)_ii` at the configuration in `self.q` (CRBA).
    fn effective_inertia(&mut self) -> Option<SVector<f64, N>> {
        let d = self.dynamics.as_deref_mut()?;
        let m = d.model.crba(&mut d.data, d.q.as_slice()).ok()?;
        let mut block = nalgebra::SMatrix::<f64, N, N>::zeros();
        for (a, &ja) in self.joints.iter().enumerate() {
            for (b, &jb) in self.joints.iter().enumerate() {
                block[(a, b)] = *m.get((ja, jb))?;
            }
        }
        let inv = block.cholesky()?.inverse();
        let mut out = SVector::<f64, N>::zeros();
        for (i, slot) in out.iter_mut().enumerate() {
            let d = inv[(i, i)];
            if d.is_nan() || d <= 0.0 {
                return None;
            }
            *slot = 1.0 / d;
        }
        Some(out)
    }

    /// One arm tick.
    pub fn step(&mut self, input: &JointImpedanceInput<N>) -> JointImpedanceOutput<N> {
        let r = &input.reference;
        let finite = |v: &SVector<f64, N>| v.iter().all(|x| x.is_finite());
        let inputs_ok = finite(&input.q)
            && finite(&input.qd)
            && finite(&r.q)
            && finite(&r.qd)
            && finite(&r.qdd)
            && finite(&input.tau_ff)
            && input.model_torque.as_ref().is_none_or(finite)
            && input.period.is_finite()
            && input.period >= 0.0
            && input.lean.iter().all(|x| x.is_finite())
            && input.yaw.is_finite();
        if !inputs_ok {
            return JointImpedanceOutput::zero();
        }
        let (mut q_ref, mut qd_ref, mut qdd_ref) = (r.q, r.qd, r.qdd);
        if let Some(check) = &self.safety {
            check.clamp_reference(&mut q_ref, &mut qd_ref, &mut qdd_ref);
        }
        let c = self.config;
        // The full configuration: measured lean and yaw, this arm's joints; the other arm and
        // the ball position do not enter this arm's gravity or inverse dynamics. Only the own
        // model torque and the inertia schedule read it.
        if let (true, Some(d)) = (input.model_torque.is_none() || c.schedule.is_some(), self.dynamics.as_deref_mut()) {
            let [ix, iy, iz] = self.base;
            for (i, value) in [(ix, input.lean[0]), (iy, input.lean[1]), (iz, input.yaw)] {
                if let Some(slot) = d.q.get_mut(i) {
                    *slot = value;
                }
            }
            for (k, &j) in self.joints.iter().enumerate() {
                if let (Some(q), Some(v), Some(a)) = (d.q.get_mut(j), d.v.get_mut(j), d.a.get_mut(j)) {
                    *q = input.q[k];
                    *v = input.qd[k];
                    *a = qdd_ref[k];
                }
            }
        }
        let model = if let Some(given) = input.model_torque {
            Some(given)
        } else if c.inertial_feedforward {
            self.model_torque(true)
        } else if c.gravity_compensation {
            self.model_torque(false)
        } else {
            Some(SVector::zeros())
        };
        let Some(model) = model else {
            return JointImpedanceOutput::zero();
        };
        let (kp, kd) = match c.schedule {
            None => (c.kp, c.kd),
            Some(sch) => match self.effective_inertia() {
                Some(m) => {
                    let mw = m.component_mul(&sch.bandwidth);
                    (mw.component_mul(&sch.bandwidth), mw * (2.0 * sch.damping))
                }
                None => return JointImpedanceOutput::zero(),
            },
        };
        let e = q_ref - input.q;
        let stiffness = kp.component_mul(&e);
        let damping = kd.component_mul(&(qd_ref - input.qd));
        if c.integral_time > 0.0 {
            for (i, integral) in self.integral.iter_mut().enumerate() {
                let bound = c.integral_limit * self.effort[i];
                *integral = (*integral + stiffness[i] * input.period / c.integral_time).clamp(-bound, bound);
            }
        }
        let safety = match &self.safety {
            Some(check) => {
                // Anti-windup at the limits: what the integral stored pushing a joint toward
                // the limit it is beyond or brakes toward is discharged, not left to drive it on.
                let zone = check.zone(&input.q, &input.qd);
                for (integral, side) in self.integral.iter_mut().zip(zone.iter()) {
                    if side * *integral > 0.0 {
                        *integral = 0.0;
                    }
                }
                check.step(&input.q, &input.qd, &(stiffness + damping + self.integral + input.tau_ff))
            }
            None => SafetyOutput::inactive(),
        };
        let mut tau_c = model + stiffness + damping + self.integral + input.tau_ff + safety.torque;
        let mut saturated = [false; N];
        for (i, s) in saturated.iter_mut().enumerate() {
            let lim = self.effort[i];
            if tau_c[i].abs() > lim {
                tau_c[i] = tau_c[i].clamp(-lim, lim);
                *s = true;
            }
        }
        let mut tau_m =
            if finite(&input.tau_measured) { tau_c + c.kt.component_mul(&(tau_c - input.tau_measured)) } else { tau_c };
        for (i, s) in saturated.iter_mut().enumerate() {
            let lim = self.effort[i];
            if tau_m[i].abs() > lim {
                tau_m[i] = tau_m[i].clamp(-lim, lim);
                *s = true;
            }
        }
        JointImpedanceOutput {
            tau_motor: tau_m,
            tau_command: tau_c,
            model_torque: model,
            safety_torque: safety.torque,
            safety_active: safety.active,
            kp,
            kd,
            saturated,
            valid: true,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballbot_model::ballbot::Variant;
    use nalgebra::{SVector, Vector2};

    const URDF_7DOF: &str = Variant::SevenDof.urdf();
    const URDF_2DOF: &str = Variant::TwoDof.urdf();

    type V7 = SVector<f64, 7>;

    fn seven(arm: Arm) -> JointImpedance<7> {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        JointImpedance::new(model, JointImpedanceConfig::new(arm, V7::repeat(100.0), V7::repeat(5.0))).unwrap()
    }

    #[test]
    fn gravity_term_is_the_whole_body_generalised_gravity_of_the_arm() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let mut data = Data::new(&model);
        for arm in Arm::BOTH {
            let mut c = seven(arm);
            let qa = V7::from_column_slice(&[0.7, 0.3, -0.2, 1.1, 0.4, -0.3, 0.2]);
            let lean = [0.05, -0.03];
            let mut input = JointImpedanceInput::holding(qa);
            input.lean = lean;
            input.yaw = 0.4;
            let out = c.step(&input);
            assert!(out.valid);
            let mut q = vec![0.0; model.nq()];
            q[2] = lean[0];
            q[3] = lean[1];
            q[4] = 0.4;
            let first = c.joint_indices()[0];
            q[first..first + 7].copy_from_slice(qa.as_slice());
            // The other arm somewhere else: it does not change this arm's gravity.
            let other = if first == 5 { 12 } else { 5 };
            q[other..other + 7].copy_from_slice(&[1.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]);
            let g = model.generalized_gravity(&mut data, &q).unwrap();
            for k in 0..7 {
                assert!((out.model_torque[k] - g[first + k]).abs() < 1e-12);
                assert!((out.tau_motor[k] - g[first + k]).abs() < 1e-12, "at the reference the command is g(q)");
            }
        }
    }

    #[test]
    fn a_controller_without_its_model_runs_on_the_given_model_torque() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let cfg = JointImpedanceConfig::new(Arm::Right, V7::repeat(100.0), V7::repeat(5.0));
        let mut own = JointImpedance::new(model.clone(), cfg).unwrap();
        let mut given = JointImpedance::with_given_model_torque(&model, cfg).unwrap();
        let mut input = JointImpedanceInput::holding(V7::from_column_slice(&[0.7, 0.3, -0.2, 1.1, 0.4, -0.3, 0.2]));
        input.reference.q[3] = 1.0;
        assert!(!given.step(&input).valid, "gravity compensation without a model torque");
        let reference = own.step(&input);
        input.model_torque = Some(reference.model_torque);
        assert_eq!(given.step(&input), reference);
        assert!(given.set_payload(1.0, Vector3::zeros()).is_err());
        let scheduled = JointImpedanceConfig {
            schedule: Some(InertiaSchedule { bandwidth: V7::repeat(30.0), damping: 0.9 }),
            ..cfg
        };
        assert!(JointImpedance::with_given_model_torque(&model, scheduled).is_err());
    }

    #[test]
    fn pd_torque_feedback_and_saturation() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::repeat(100.0), V7::repeat(5.0));
        cfg.gravity_compensation = false;
        cfg.kt = V7::repeat(0.5);
        let mut c = JointImpedance::new(model, cfg).unwrap();
        let mut input = JointImpedanceInput::holding(V7::zeros());
        input.reference.q[0] = 0.1;
        input.reference.qd[1] = 0.2;
        input.tau_measured[0] = 4.0;
        input.tau_ff[2] = 1.5;
        let out = c.step(&input);
        assert!(
            (out.tau_command[0] - 10.0).abs() < 1e-12
                && (out.tau_command[1] - 1.0).abs() < 1e-12
                && (out.tau_command[2] - 1.5).abs() < 1e-12
        );
        // tau_m = tau_c + K_t (tau_c - tau).
        assert!((out.tau_motor[0] - (10.0 + 0.5 * (10.0 - 4.0))).abs() < 1e-12);
        assert!((out.tau_motor[1] - 1.5).abs() < 1e-12);
        // Saturation to the URDF effort (wrist 19 N m, shoulder 120 N m).
        input.reference.q[6] = 10.0;
        input.reference.q[0] = 5.0;
        let out = c.step(&input);
        assert_eq!(out.tau_motor[6], 19.0);
        assert_eq!(out.tau_motor[0], 120.0);
        assert!(out.saturated[6] && out.saturated[0] && !out.saturated[3]);
        // A NaN torque reading skips the torque loop only; a NaN position zeroes the output.
        input.reference.q = V7::zeros();
        input.reference.q[0] = 0.1;
        input.tau_measured[0] = f64::NAN;
        let out = c.step(&input);
        assert!(out.valid && (out.tau_motor[0] - 10.0).abs() < 1e-12);
        input.q[3] = f64::NAN;
        let out = c.step(&input);
        assert!(!out.valid && out.tau_motor == V7::zeros());
    }

    #[test]
    fn payload_raises_the_gravity_compensation_by_the_payload_torque() {
        let model = Model::from_urdf_str(URDF_2DOF).unwrap();
        let mut c = JointImpedance::<2>::new(
            model,
            JointImpedanceConfig::new(Arm::Right, Vector2::repeat(50.0), Vector2::repeat(2.0)),
        )
        .unwrap();
        let alpha = 1.2;
        let lean = -0.06;
        let mut input = JointImpedanceInput::holding(Vector2::new(alpha, 0.0));
        input.lean = [lean, 0.0];
        let bare = c.step(&input).tau_motor;
        c.set_payload(5.0, Vector3::zeros()).unwrap();
        let loaded = c.step(&input).tau_motor;
        // eq. 3.13 lever relative to gravity.
        let expected = 5.0 * 9.81 * 0.56 * (alpha - lean).sin();
        assert!((loaded[0] - bare[0] - expected).abs() < 1e-9, "{} vs {expected}", loaded[0] - bare[0]);
        assert_eq!(c.payload_mass(), 5.0);
        c.set_payload(0.0, Vector3::zeros()).unwrap();
        assert!((c.step(&input).tau_motor - bare).amax() < 1e-12);
        assert!(matches!(
            c.set_payload(-1.0, Vector3::zeros()),
            Err(ArmsError::Negative { field: "payload mass", .. })
        ));
    }

    #[test]
    fn inertial_feedforward_is_the_inverse_dynamics() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let mut data = Data::new(&model);
        let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::zeros(), V7::zeros());
        cfg.inertial_feedforward = true;
        let mut c = JointImpedance::new(model.clone(), cfg).unwrap();
        let qa = V7::from_column_slice(&[0.4, 0.2, 0.1, 0.9, 0.0, 0.1, 0.0]);
        let qd = V7::from_column_slice(&[0.5, -0.2, 0.1, 0.3, 0.0, 0.2, 0.1]);
        let qdd = V7::from_column_slice(&[1.0, 0.5, -0.3, 2.0, 0.1, 0.0, -1.0]);
        let mut input = JointImpedanceInput::holding(qa);
        input.qd = qd;
        input.reference = JointSample { q: qa, qd, qdd };
        let out = c.step(&input);
        let (mut q, mut v, mut a) = (vec![0.0; 19], vec![0.0; 19], vec![0.0; 19]);
        q[5..12].copy_from_slice(qa.as_slice());
        v[5..12].copy_from_slice(qd.as_slice());
        a[5..12].copy_from_slice(qdd.as_slice());
        let tau = model.rnea(&mut data, &q, &v, &a).unwrap();
        for k in 0..7 {
            assert!((out.tau_command[k] - tau[5 + k]).abs() < 1e-10);
        }
    }

    #[test]
    fn safety_check_in_the_loop_clamps_the_reference_and_pushes_back() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::repeat(50.0), V7::zeros());
        cfg.gravity_compensation = false;
        cfg.safety = Some(SafetyConfig {
            margin: V7::repeat(0.1),
            stiffness: V7::repeat(200.0),
            damping: V7::repeat(5.0),
            braking_time: V7::zeros(),
            clamp_reference: true,
        });
        let mut c = JointImpedance::new(model, cfg).unwrap();
        let (lower, _) = c.limits();
        let lo4 = lower[3];
        assert!((lo4 + 30f64.to_radians()).abs() < 1e-4, "j4 lower limit -30 deg: {lo4}");
        // Elbow 0.05 rad past its soft limit, reference far beyond the hard limit.
        let mut input = JointImpedanceInput::holding(V7::zeros());
        input.q[3] = lo4 + 0.05;
        input.reference.q[3] = lo4 - 1.0;
        let out = c.step(&input);
        assert!(out.safety_active[3] && out.safety_torque[3] > 0.0);
        // Clamped reference: the PD pulls toward the soft limit (inward), never past it.
        let pd = 50.0 * (lo4 + 0.1 - input.q[3]);
        assert!((out.tau_command[3] - pd - out.safety_torque[3]).abs() < 1e-12 && out.tau_command[3] > 0.0);
    }

    #[test]
    fn inertia_schedule_scales_the_gains_with_the_effective_inertia() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let mut data = Data::new(&model);
        let mut cfg = JointImpedanceConfig::new(Arm::Right, V7::zeros(), V7::zeros());
        let w = V7::repeat(30.0);
        cfg.schedule = Some(InertiaSchedule { bandwidth: w, damping: 0.9 });
        let mut c = JointImpedance::new(model.clone(), cfg).unwrap();
        let mut gains = Vec::new();
        for elbow in [0.0, 1.4] {
            let qa = V7::from_column_slice(&[0.3, 0.2, 0.0, elbow, 0.0, 0.0, 0.0]);
            let out = c.step(&JointImpedanceInput::holding(qa));
            let mut q = vec![0.0; 19];
            q[12..19].copy_from_slice(qa.as_slice());
            let m = model.crba(&mut data, &q).unwrap().view((12, 12), (7, 7)).clone_owned().try_inverse().unwrap();
            for i in 0..7 {
                let mi = 1.0 / m[(i, i)];
                assert!(
                    (out.kp[i] - mi * 900.0).abs() < 1e-9 * out.kp[i].max(1.0)
                        && (out.kd[i] - 2.0 * 0.9 * 30.0 * mi).abs() < 1e-9 * out.kd[i].max(1.0)
                );
            }
            gains.push(out.kp[2]);
        }
        // The axial shoulder joint J3 is far heavier with the elbow bent.
        assert!(gains[1] > 10.0 * gains[0], "{gains:?}");
    }

    #[test]
    fn a_given_model_torque_and_the_bounded_integral_over_the_period() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::repeat(100.0), V7::repeat(5.0));
        cfg.integral_time = 0.4;
        cfg.integral_limit = 0.5;
        let mut c = JointImpedance::new(model, cfg).unwrap();
        let mut input = JointImpedanceInput::holding(V7::zeros());
        input.model_torque = Some(V7::repeat(2.0));
        input.reference.q[0] = 0.1;
        input.period = 0.004;
        // tau = given + K_p e + K_d ed + tau_i, tau_i stepped first by K_p e T / T_i.
        let out = c.step(&input);
        let step = 100.0 * 0.1 * 0.004 / 0.4;
        assert_eq!(out.model_torque, V7::repeat(2.0));
        assert_eq!(out.tau_motor[0], 2.0 + 100.0 * 0.1 + step);
        assert_eq!(out.tau_motor[1], 2.0);
        // Twice the period, twice the step: the same integral in physical time.
        input.period = 0.008;
        c.step(&input);
        assert!((c.integral()[0] - 3.0 * step).abs() < 1e-15);
        // Bounded to half the shoulder's 120 N m.
        for _ in 0..100_000 {
            c.step(&input);
        }
        assert_eq!(c.integral()[0], 60.0);
        // A non-finite period or given torque is refused like any other input.
        input.period = f64::NAN;
        assert!(!c.step(&input).valid);
        input.period = 0.004;
        input.model_torque = Some(V7::repeat(f64::INFINITY));
        assert!(!c.step(&input).valid);
    }

    #[test]
    fn configs_are_validated_by_field() {
        let model = Model::from_urdf_str(URDF_7DOF).unwrap();
        let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::repeat(1.0), V7::repeat(1.0));
        cfg.kt[2] = 1.0;
        assert!(matches!(
            JointImpedance::new(model.clone(), cfg),
            Err(ArmsError::OutOfRange { field: "kt", index: 2, .. })
        ));
        let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::repeat(1.0), V7::repeat(1.0));
        cfg.kd[4] = -1.0;
        assert!(matches!(
            JointImpedance::new(model.clone(), cfg),
            Err(ArmsError::Negative { field: "kd", index: 4, .. })
        ));
        let mut cfg = JointImpedanceConfig::new(Arm::Left, V7::repeat(1.0), V7::repeat(1.0));
        cfg.integral_limit = 1.5;
        assert!(matches!(
            JointImpedance::new(model.clone(), cfg),
            Err(ArmsError::OutOfRange { field: "integral_limit", .. })
        ));
        cfg.integral_limit = 0.5;
        cfg.integral_time = -1.0;
        assert!(matches!(
            JointImpedance::new(model.clone(), cfg),
            Err(ArmsError::Negative { field: "integral_time", .. })
        ));
        let cfg = JointImpedanceConfig::new(Arm::Left, Vector2::repeat(1.0), Vector2::repeat(1.0));
        assert!(matches!(JointImpedance::<2>::new(model, cfg), Err(ArmsError::ArmDof { expected: 2, found: 7, .. })));
    }
}
