//! The arm joint loops of the running stack: eq. 4.1 through [`JointImpedance`] for each arm,
//! with the 4.4.1 safety check on the URDF joint limits, for 2-DOF or 7-DOF arms as the model
//! has them.

use ballbot_arms::{Arm, ArmsError, JointImpedance, JointImpedanceConfig, JointImpedanceInput, JointSample};
use ballbot_arms::{SafetyCheck, SafetyConfig};
use ballbot_io::MAX_ARM;
use ballbot_model::Model;
use nalgebra::SVector;

/// Distance of each soft joint limit inside its URDF limit (rad), 4.4.1: 0.1 rad (5.7 deg).
/// A joint at its Table 4.3 top speed `v` stops on its peak torque `tau` within
/// `v^2 m / (2 tau)` over its apparent inertia `m` (0.04 rad for the shoulder J2, the elbow J4
/// and the wrist J6 at the design poses); the zone is over twice that deep.
pub const SAFETY_MARGIN: f64 = 0.1;

/// The safety check's spring as a fraction of the joint's own stiffness `K_p`: the check's
/// tangent stiffness `k (1 + 2 e / w)` reaches `3 k` at the hard limit, so `k = K_p / 3` at
/// most doubles the joint's stiffness there and its fastest mode rises by `sqrt 2`, from the
/// 8 Hz the 250 Hz loop is designed for (`ARM_BANDWIDTH_HZ`) to 11.3 Hz, inside the 12 Hz the
/// gain test holds every coupled mode to.
pub const SAFETY_STIFFNESS_PER_KP: f64 = 1.0 / 3.0;

/// The safety check's outward damper as a fraction of the joint's own `K_d` (4.4.1): the
/// velocity feedback at most doubles in the zone, `2 K_d / m T <= 0.8` at 250 Hz.
const SAFETY_DAMPING_PER_KD: f64 = 1.0;

/// Bound of the joint loop's integral as a fraction of the effort limit: room for an unknown
/// payload's weight, not for a blocked joint.
const INTEGRAL_LIMIT: f64 = 0.5;

/// What one arm tick of the joint loops reads (arm coordinates: left arm, then right).
pub(crate) struct JointTick<'a> {
    pub q: &'a [f64],
    pub rate: &'a [f64],
    pub q_ref: &'a [f64; MAX_ARM],
    pub rate_ref: &'a [f64; MAX_ARM],
    /// Gravity of the arm and of its hand load (eq. 4.1's `g`).
    pub model_torque: &'a [f64; MAX_ARM],
    pub lean: [f64; 2],
    pub yaw: f64,
    pub period: f64,
}

/// Gains of the joint loops (arm coordinates), designed by the stack.
pub(crate) struct JointGains {
    pub kp: [f64; MAX_ARM],
    pub kd: [f64; MAX_ARM],
    /// The safety check's braking time per joint (s): its largest inertia over its `K_d`, the
    /// viscous stop of the joint's own damper (the check's damper is the reserve for the
    /// sampling and the rate filter's lag; with both counted a 2 rad elbow step stops 0.038
    /// rad from the hard limit, with one 0.068 rad).
    pub braking_time: [f64; MAX_ARM],
    pub integral_time: f64,
    pub safety_check: bool,
}

/// Eq. 4.1 joint loops of both arms (4.4.1), sized by the variant at run time.
#[derive(Clone, Debug)]
pub(crate) enum JointLoops {
    TwoDof(Box<[JointImpedance<2>; 2]>),
    SevenDof(Box<[JointImpedance<7>; 2]>),
}

impl JointLoops {
    /// Loops for the arms of `model` (2 or 7 joints per arm).
    pub fn new(model: &Model, arm_dof: usize, gains: &JointGains) -> Result<JointLoops, ArmsError> {
        match arm_dof {
            2 => Ok(JointLoops::TwoDof(Box::new([arm(model, Arm::Left, gains)?, arm(model, Arm::Right, gains)?]))),
            _ => Ok(JointLoops::SevenDof(Box::new([arm(model, Arm::Left, gains)?, arm(model, Arm::Right, gains)?]))),
        }
    }

    /// One arm tick into `command`; returns the joints beyond a soft limit (bit `i`: arm joint `i`).
    pub fn step(&mut self, tick: &JointTick, command: &mut [f64; MAX_ARM]) -> u32 {
        match self {
            JointLoops::TwoDof(arms) => {
                step_arm(&mut arms[0], 0, tick, command) | step_arm(&mut arms[1], 2, tick, command)
            }
            JointLoops::SevenDof(arms) => {
                step_arm(&mut arms[0], 0, tick, command) | step_arm(&mut arms[1], 7, tick, command)
            }
        }
    }

    /// The safety checks of 7-DOF arms (left, right), for the task-space layer.
    pub fn seven_dof_safety(&self) -> [Option<SafetyCheck<7>>; 2] {
        match self {
            JointLoops::SevenDof(arms) => [arms[0].safety().copied(), arms[1].safety().copied()],
            JointLoops::TwoDof(_) => [None, None],
        }
    }

    /// Stiffness, damping and effort limit per arm joint (arm coordinates).
    #[cfg(test)]
    pub fn gains(&self) -> ([f64; MAX_ARM], [f64; MAX_ARM], [f64; MAX_ARM]) {
        fn collect<const N: usize>(arms: &[JointImpedance<N>; 2], out: &mut [[f64; MAX_ARM]; 3]) {
            for (side, c) in arms.iter().enumerate() {
                for i in 0..N {
                    out[0][side * N + i] = c.config().kp[i];
                    out[1][side * N + i] = c.config().kd[i];
                    out[2][side * N + i] = c.effort_limits()[i];
                }
            }
        }
        let mut out = [[0.0; MAX_ARM]; 3];
        match self {
            JointLoops::TwoDof(arms) => collect(arms, &mut out),
            JointLoops::SevenDof(arms) => collect(arms, &mut out),
        }
        (out[0], out[1], out[2])
    }
}

/// The joint loop of one arm, with its gains from `gains` at its arm coordinates.
fn arm<const N: usize>(model: &Model, arm: Arm, gains: &JointGains) -> Result<JointImpedance<N>, ArmsError> {
    let first = if arm == Arm::Left { 0 } else { N };
    let pick = |g: &[f64; MAX_ARM]| SVector::<f64, N>::from_fn(|i, _| g.get(first + i).copied().unwrap_or(0.0));
    let (kp, kd) = (pick(&gains.kp), pick(&gains.kd));
    let mut config = JointImpedanceConfig::new(arm, kp, kd);
    config.integral_time = gains.integral_time;
    config.integral_limit = INTEGRAL_LIMIT;
    if gains.safety_check {
        config.safety = Some(SafetyConfig {
            margin: SVector::repeat(SAFETY_MARGIN),
            stiffness: kp * SAFETY_STIFFNESS_PER_KP,
            damping: kd * SAFETY_DAMPING_PER_KD,
            braking_time: pick(&gains.braking_time),
            clamp_reference: true,
        });
    }
    JointImpedance::with_given_model_torque(model, config)
}

/// One arm's tick from its arm coordinates `first..first + N`; a non-finite input writes NaN,
/// whose reaction the supervisor owns (`ControllerNonFinite`).
fn step_arm<const N: usize>(
    ctrl: &mut JointImpedance<N>,
    first: usize,
    tick: &JointTick,
    command: &mut [f64; MAX_ARM],
) -> u32 {
    let pick = |v: &[f64]| SVector::<f64, N>::from_fn(|i, _| v.get(first + i).copied().unwrap_or(f64::NAN));
    let mut input = JointImpedanceInput::holding(pick(tick.q));
    input.qd = pick(tick.rate);
    input.lean = tick.lean;
    input.yaw = tick.yaw;
    input.reference = JointSample { q: pick(tick.q_ref), qd: pick(tick.rate_ref), qdd: SVector::zeros() };
    input.model_torque = Some(pick(tick.model_torque));
    input.period = tick.period;
    let out = ctrl.step(&input);
    let mut zone = 0;
    for (i, slot) in command.iter_mut().skip(first).take(N).enumerate() {
        *slot = if out.valid { out.tau_motor[i] } else { f64::NAN };
        if out.safety_active[i] {
            zone |= 1 << (first + i);
        }
    }
    zone
}
