//! The balancing controller (2.3.1, 3.2.1, 4.5): per vertical plane an outer PD (+ slow
//! integral) on the ball position giving the feedback lean `phi_fb` (eq. 3.4), the desired
//! lean `phi_d = phi_m + phi_p + phi_fb` (eq. 3.3 / 4.14) with a lean limit and a lean-rate
//! (slew) limit, and an inner PID on the lean giving the drive torque; the lean-rate feedback
//! of eq. 4.20; a decoupled yaw PID.
//!
//! How the lean-rate feedback enters (4.5 says only "a feedback term that outputs a ball
//! velocity command to zero out the body lean angle rate"): the cascade regulates the
//! COM-aligned virtual ballbot of 3.2.4, whose lean is the COM lean `psi = phi - phi_m`.
//! The proportional and integral terms already act on `psi` through `phi_d`. Two terms finish
//! the job when the arms move:
//! 1. the inner derivative acts on `phi_dot_d - phi_dot` with `phi_dot_d = phi_dot_m +
//!    phi_dot_p`, i.e. on the COM-lean rate `psi_dot` (= `-phi_dot_G` at the desired lean),
//!    driving it to zero. Acting on the body rate alone, it would brake every lean change
//!    the arms ask for;
//! 2. eq. 4.20 itself, `theta_dot_d = K_p phi_dot_G` with `phi_dot_G = -phi_dot_m`, is the ball
//!    velocity that lets `psi` stay zero while the arms shift the COM (`design::lean_rate_gain`
//!    derives `K_p` from the model); it is added to the ball velocity reference of the outer
//!    loop, so the outer loop does not fight that motion.
//!
//! Sign conventions (SPEC §3, DERIVATION.md §3): lean x > 0 tilts the top toward +x; drive
//! input 0 (1) moves the ball toward +x (+y) and tilts the body back, `Q_p = tau / r`,
//! `Q_phi = -tau`. Hence `tau = -(kp e + ki int e + kd e_dot)` with `e = phi_d - phi`.

use crate::design::{BalanceDesign, PlaneGains, YawGains};
use crate::error::{non_negative, positive, BalanceError};

/// Configuration of `BalanceController`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BalanceConfig {
    /// Controller period (s); 500 Hz on the robot (2.3.2).
    pub dt: f64,
    /// Ball radius (m), to turn the eq. 4.20 ball angular velocity into a ball velocity.
    pub ball_radius: f64,
    /// Cascade gains of plane x and plane y.
    pub gains: [PlaneGains; 2],
    pub yaw: YawGains,
    /// Largest desired lean per plane, |phi_d| (rad).
    pub lean_limit: f64,
    /// Largest rate of change of the desired lean and of the feed-forward lean rate (rad/s).
    pub lean_rate_limit: f64,
    /// Drive torque limit per axis (N m).
    pub drive_torque_limit: f64,
    /// Yaw torque limit (N m).
    pub yaw_torque_limit: f64,
    /// Largest torque the lean integral may contribute (N m).
    pub lean_integral_limit: f64,
    /// Largest lean the position integral may contribute (rad).
    pub position_integral_limit: f64,
    /// Largest torque the yaw integral may contribute (N m).
    pub yaw_integral_limit: f64,
    /// `K_p` of eq. 4.20 per plane (rad/s of ball angle per rad/s of COM angle).
    pub lean_rate_gain: [f64; 2],
    /// Use the COM-lean feed-forward `phi_m` (3.2.1, 4.5); `false` is the thesis's ablation.
    pub com_compensation: bool,
    /// Use the lean-rate feedback (eq. 4.20 and the COM-rate derivative term).
    pub lean_rate_feedback: bool,
}

impl BalanceConfig {
    /// Configuration from a gain design, with the default limits: lean 12 deg, lean rate
    /// 1.5 rad/s, integrals at a third of the torque limits and 3 deg of position-integral lean.
    pub fn from_design(d: &BalanceDesign) -> BalanceConfig {
        let drive = if d.params.drive_torque_limit > 0.0 { d.params.drive_torque_limit } else { 90.0 };
        let yaw = if d.params.yaw_torque_limit > 0.0 { d.params.yaw_torque_limit } else { 40.0 };
        BalanceConfig {
            dt: d.spec.dt,
            ball_radius: d.params.x.r,
            gains: d.gains,
            yaw: d.yaw,
            lean_limit: 12f64.to_radians(),
            lean_rate_limit: 1.5,
            drive_torque_limit: drive,
            yaw_torque_limit: yaw,
            lean_integral_limit: drive / 3.0,
            position_integral_limit: 3f64.to_radians(),
            yaw_integral_limit: yaw / 3.0,
            lean_rate_gain: d.lean_rate_gain,
            com_compensation: true,
            lean_rate_feedback: true,
        }
    }

    /// Reject a configuration the controller cannot run with; names the field.
    pub fn validate(&self) -> Result<(), BalanceError> {
        positive("dt", self.dt)?;
        positive("ball_radius", self.ball_radius)?;
        for g in &self.gains {
            g.validate()?;
        }
        non_negative("yaw.kp", self.yaw.kp)?;
        non_negative("yaw.ki", self.yaw.ki)?;
        non_negative("yaw.kd", self.yaw.kd)?;
        positive("lean_limit", self.lean_limit)?;
        if self.lean_limit >= std::f64::consts::FRAC_PI_2 {
            return Err(BalanceError::InvalidConfig {
                field: "lean_limit",
                value: self.lean_limit,
                reason: "must be below 90 deg",
            });
        }
        positive("lean_rate_limit", self.lean_rate_limit)?;
        positive("drive_torque_limit", self.drive_torque_limit)?;
        positive("yaw_torque_limit", self.yaw_torque_limit)?;
        non_negative("lean_integral_limit", self.lean_integral_limit)?;
        non_negative("position_integral_limit", self.position_integral_limit)?;
        non_negative("yaw_integral_limit", self.yaw_integral_limit)?;
        for k in self.lean_rate_gain {
            if !k.is_finite() {
                return Err(BalanceError::InvalidConfig {
                    field: "lean_rate_gain",
                    value: k,
                    reason: "must be finite",
                });
            }
        }
        Ok(())
    }
}

/// References of one tick: the planned ball trajectory, planned lean (3.2.4) and yaw.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BalanceReference {
    /// Desired ball position `P_s^d` (m) and velocity (m/s).
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    /// Planned lean `phi_p` and its rate (rad, rad/s), relative to `phi_m` (3.2.4).
    pub lean: [f64; 2],
    pub lean_rate: [f64; 2],
    /// Feed-forward drive torque of the plan (N m).
    pub drive_torque: [f64; 2],
    /// Desired yaw (rad) and yaw rate (rad/s).
    pub yaw: f64,
    pub yaw_rate: f64,
}

/// Measurements and feed-forward terms of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BalanceInput {
    /// Ball position and velocity (m, m/s), from the drive encoders and IMU (eq. 5.2, `BallOdometry`).
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    /// IMU lean and lean rate (rad, rad/s).
    pub lean: [f64; 2],
    pub lean_rate: [f64; 2],
    /// IMU yaw and yaw rate.
    pub yaw: f64,
    pub yaw_rate: f64,
    /// COM-lean feed-forward `phi_m` (eq. 4.19) and its rate `phi_dot_m` (= `-phi_dot_G`).
    pub com_lean: [f64; 2],
    pub com_lean_rate: [f64; 2],
    pub reference: BalanceReference,
}

/// Commands and diagnostics of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BalanceOutput {
    /// Drive torques (N m): input 0 moves the ball toward +x, input 1 toward +y.
    pub drive_torque: [f64; 2],
    /// Yaw torque (N m).
    pub yaw_torque: f64,
    /// Desired lean `phi_d` after the limits (rad), eq. 3.3.
    pub lean_command: [f64; 2],
    /// Feedback lean `phi_fb` (rad), eq. 3.4.
    pub lean_feedback: [f64; 2],
    /// Ball velocity command `r theta_dot_d` of eq. 4.20 (m/s).
    pub ball_velocity_command: [f64; 2],
    /// The lean command hit the lean or lean-rate limit.
    pub lean_limited: [bool; 2],
    /// The drive torque hit its limit.
    pub drive_saturated: [bool; 2],
    /// `false`: an input was not finite; the torques are zero and the state is unchanged.
    pub valid: bool,
}

/// State of one plane's cascade.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct PlaneState {
    /// Integral of the ball position error (m s).
    position_integral: f64,
    /// Integral of the lean error (rad s).
    lean_integral: f64,
    /// Last desired lean (for the slew limit).
    last_command: f64,
}

/// One plane's inputs, gathered from the two-plane arrays.
#[derive(Clone, Copy, Debug)]
struct PlaneInput {
    position: f64,
    velocity: f64,
    lean: f64,
    lean_rate: f64,
    com_lean: f64,
    com_lean_rate: f64,
    ref_position: f64,
    ref_velocity: f64,
    ref_lean: f64,
    ref_lean_rate: f64,
    ref_torque: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct PlaneOutput {
    torque: f64,
    lean_command: f64,
    lean_feedback: f64,
    velocity_command: f64,
    lean_limited: bool,
    saturated: bool,
}

/// The balancing controller: two planar cascades and the yaw PID.
#[derive(Clone, Debug)]
pub struct BalanceController {
    config: BalanceConfig,
    planes: [PlaneState; 2],
    yaw_integral: f64,
    started: bool,
}

fn clamp_abs(x: f64, limit: f64) -> f64 {
    x.clamp(-limit, limit)
}

/// Wrap an angle to (-pi, pi].
fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = a - two_pi * (a / two_pi).round();
    if w <= -std::f64::consts::PI {
        w + two_pi
    } else {
        w
    }
}

impl BalanceController {
    /// A controller at rest (integrators zero); the first step starts the lean command from
    /// the measured lean.
    pub fn new(config: BalanceConfig) -> Result<BalanceController, BalanceError> {
        config.validate()?;
        Ok(BalanceController { config, planes: [PlaneState::default(); 2], yaw_integral: 0.0, started: false })
    }

    pub fn config(&self) -> &BalanceConfig {
        &self.config
    }

    /// Switch the COM-lean feed-forward on or off at run time (ablation).
    pub fn set_com_compensation(&mut self, on: bool) {
        self.config.com_compensation = on;
    }

    /// Switch the lean-rate feedback on or off at run time.
    pub fn set_lean_rate_feedback(&mut self, on: bool) {
        self.config.lean_rate_feedback = on;
    }

    /// Clear the integrators; the next step restarts the lean command from the measured lean.
    pub fn reset(&mut self) {
        self.planes = [PlaneState::default(); 2];
        self.yaw_integral = 0.0;
        self.started = false;
    }

    /// One control tick.
    pub fn step(&mut self, input: &BalanceInput) -> BalanceOutput {
        if !finite_input(input) {
            return BalanceOutput::default();
        }
        let c = self.config;
        let r = &input.reference;
        let plane = |k0: bool| -> PlaneInput {
            let pick = |a: [f64; 2]| if k0 { a[0] } else { a[1] };
            PlaneInput {
                position: pick(input.position),
                velocity: pick(input.velocity),
                lean: pick(input.lean),
                lean_rate: pick(input.lean_rate),
                com_lean: pick(input.com_lean),
                com_lean_rate: pick(input.com_lean_rate),
                ref_position: pick(r.position),
                ref_velocity: pick(r.velocity),
                ref_lean: pick(r.lean),
                ref_lean_rate: pick(r.lean_rate),
                ref_torque: pick(r.drive_torque),
            }
        };
        let [g0, g1] = c.gains;
        let [k0, k1] = c.lean_rate_gain;
        let [s0, s1] = &mut self.planes;
        let started = self.started;
        let o0 = plane_step(&c, &g0, k0, s0, &plane(true), started);
        let o1 = plane_step(&c, &g1, k1, s1, &plane(false), started);
        self.started = true;
        let yaw_torque = self.yaw_step(input);
        BalanceOutput {
            drive_torque: [o0.torque, o1.torque],
            yaw_torque,
            lean_command: [o0.lean_command, o1.lean_command],
            lean_feedback: [o0.lean_feedback, o1.lean_feedback],
            ball_velocity_command: [o0.velocity_command, o1.velocity_command],
            lean_limited: [o0.lean_limited, o1.lean_limited],
            drive_saturated: [o0.saturated, o1.saturated],
            valid: true,
        }
    }

    /// Yaw PID on the IMU yaw (2.3.1), with a clamped, conditionally integrated integral.
    fn yaw_step(&mut self, input: &BalanceInput) -> f64 {
        let c = &self.config;
        let g = &c.yaw;
        let e = wrap(input.reference.yaw - input.yaw);
        let e_dot = input.reference.yaw_rate - input.yaw_rate;
        let limit = if g.ki > 0.0 { c.yaw_integral_limit / g.ki } else { 0.0 };
        let integral = clamp_abs(self.yaw_integral + c.dt * e, limit);
        let raw = g.kp * e + g.ki * integral + g.kd * e_dot;
        let tau = clamp_abs(raw, c.yaw_torque_limit);
        if tau == raw || (raw > 0.0) != (e > 0.0) {
            self.yaw_integral = integral;
        }
        tau
    }
}

fn finite_input(i: &BalanceInput) -> bool {
    let r = &i.reference;
    let arrays = [
        i.position,
        i.velocity,
        i.lean,
        i.lean_rate,
        i.com_lean,
        i.com_lean_rate,
        r.position,
        r.velocity,
        r.lean,
        r.lean_rate,
        r.drive_torque,
    ];
    arrays.iter().flatten().all(|x| x.is_finite())
        && [i.yaw, i.yaw_rate, r.yaw, r.yaw_rate].iter().all(|x| x.is_finite())
}

/// One plane of the cascade.
fn plane_step(
    c: &BalanceConfig,
    g: &PlaneGains,
    lean_rate_gain: f64,
    s: &mut PlaneState,
    i: &PlaneInput,
    started: bool,
) -> PlaneOutput {
    let dt = c.dt;
    let (phi_m, phi_m_dot) = if c.com_compensation { (i.com_lean, i.com_lean_rate) } else { (0.0, 0.0) };
    // eq. 4.20: theta_dot_d = K_p phi_dot_G, phi_dot_G = -phi_dot_m (eq. 4.19); as a ball velocity.
    let velocity_command = if c.lean_rate_feedback { c.ball_radius * lean_rate_gain * (-phi_m_dot) } else { 0.0 };
    // Outer loop, eq. 3.4 (+ integral): phi_fb = Kp (p_d - p) + Ki int(p_d - p) + Kd (v_d - v).
    let e_p = i.ref_position - i.position;
    let e_v = i.ref_velocity + velocity_command - i.velocity;
    let p_limit = if g.ki_pos > 0.0 { c.position_integral_limit / g.ki_pos } else { 0.0 };
    let position_integral = clamp_abs(s.position_integral + dt * e_p, p_limit);
    let lean_feedback = g.kp_pos * e_p + g.ki_pos * position_integral + g.kd_pos * e_v;
    // eq. 3.3 / 4.14: phi_d = phi_m + phi_p + phi_fb, slew- and magnitude-limited.
    let raw = phi_m + i.ref_lean + lean_feedback;
    let last = if started { s.last_command } else { i.lean };
    let step = c.lean_rate_limit * dt;
    let lean_command = clamp_abs(raw.clamp(last - step, last + step), c.lean_limit);
    let lean_limited = lean_command != raw;
    if !lean_limited {
        s.position_integral = position_integral;
    }
    s.last_command = lean_command;
    // Inner PID on the lean; the derivative acts on the COM-lean rate (module docs).
    let rate_ff = if c.lean_rate_feedback { phi_m_dot } else { 0.0 };
    let lean_rate_d = clamp_abs(rate_ff + i.ref_lean_rate, c.lean_rate_limit);
    let e = lean_command - i.lean;
    let e_dot = lean_rate_d - i.lean_rate;
    let l_limit = if g.ki_lean > 0.0 { c.lean_integral_limit / g.ki_lean } else { 0.0 };
    let lean_integral = clamp_abs(s.lean_integral + dt * e, l_limit);
    let raw_torque = -(g.kp_lean * e + g.ki_lean * lean_integral + g.kd_lean * e_dot) + i.ref_torque;
    let torque = clamp_abs(raw_torque, c.drive_torque_limit);
    let saturated = torque != raw_torque;
    // Conditional integration: keep integrating unless that drives the torque deeper into
    // saturation (integrating e > 0 lowers the torque).
    if !saturated || (raw_torque > 0.0) == (e > 0.0) {
        s.lean_integral = lean_integral;
    }
    PlaneOutput { torque, lean_command, lean_feedback, velocity_command, lean_limited, saturated }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::DesignSpec;
    use crate::params::BallbotParams;
    use ballbot_model::ballbot::Variant;
    use ballbot_model::Model;

    fn controller() -> BalanceController {
        let m = Model::from_urdf_str(Variant::SevenDof.urdf()).unwrap_or_else(|e| panic!("{e}"));
        let p = BallbotParams::from_model(&m, &vec![0.0; m.nv()]).unwrap_or_else(|e| panic!("{e}"));
        let d = BalanceDesign::new(&p, &DesignSpec::default()).unwrap_or_else(|e| panic!("{e}"));
        BalanceController::new(BalanceConfig::from_design(&d)).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn signs_are_restoring() {
        let mut c = controller();
        // Body leaning forward (+x), at the desired ball position: the drive must roll the
        // ball forward (positive torque about the drive y axis) to get under it.
        let out = c.step(&BalanceInput { lean: [0.02, -0.02], ..BalanceInput::default() });
        assert!(out.valid);
        assert!(out.drive_torque[0] > 0.0 && out.drive_torque[1] < 0.0, "{out:?}");
        // Ball behind its reference: lean forward to get moving.
        c.reset();
        let out = c.step(&BalanceInput {
            reference: BalanceReference { position: [0.1, -0.1], ..BalanceReference::default() },
            ..BalanceInput::default()
        });
        assert!(out.lean_feedback[0] > 0.0 && out.lean_feedback[1] < 0.0, "{out:?}");
        // Yaw short of its reference: positive yaw torque, through the wrap at pi.
        c.reset();
        let out = c.step(&BalanceInput {
            yaw: 3.1,
            reference: BalanceReference { yaw: -3.1, ..BalanceReference::default() },
            ..BalanceInput::default()
        });
        assert!(out.yaw_torque > 0.0);
    }

    #[test]
    fn limits_hold_and_bad_input_is_refused() {
        let mut c = controller();
        let cfg = *c.config();
        let mut input = BalanceInput {
            reference: BalanceReference { position: [50.0, 0.0], ..BalanceReference::default() },
            ..BalanceInput::default()
        };
        let mut last = 0.0;
        for _ in 0..2000 {
            let out = c.step(&input);
            assert!(out.lean_command[0].abs() <= cfg.lean_limit + 1e-15);
            assert!((out.lean_command[0] - last).abs() <= cfg.lean_rate_limit * cfg.dt + 1e-12);
            assert!(out.drive_torque.iter().all(|t| t.abs() <= cfg.drive_torque_limit));
            last = out.lean_command[0];
        }
        assert!((last - cfg.lean_limit).abs() < 1e-12);
        input.lean[1] = f64::NAN;
        let out = c.step(&input);
        assert!(!out.valid && out.drive_torque == [0.0, 0.0]);
    }

    #[test]
    fn com_lean_shifts_the_equilibrium_without_ball_error() {
        // At the COM-lean equilibrium (lean = phi_m, ball at its reference, at rest) the
        // controller asks for nothing; without the feed-forward it asks for torque.
        let mut c = controller();
        let input = BalanceInput { lean: [-0.08, 0.03], com_lean: [-0.08, 0.03], ..BalanceInput::default() };
        let out = c.step(&input);
        assert!(out.drive_torque.iter().all(|t| t.abs() < 1e-9), "{out:?}");
        c.reset();
        c.set_com_compensation(false);
        let out = c.step(&input);
        assert!(out.drive_torque.iter().all(|t| t.abs() > 1.0), "{out:?}");
    }

    #[test]
    fn rejects_bad_config() {
        let c = controller();
        let mut cfg = *c.config();
        cfg.dt = 0.0;
        assert!(matches!(BalanceController::new(cfg), Err(BalanceError::InvalidConfig { field: "dt", .. })));
        let mut cfg = *c.config();
        cfg.gains[1].kd_lean = -1.0;
        assert!(matches!(BalanceController::new(cfg), Err(BalanceError::InvalidConfig { field: "kd_lean", .. })));
    }
}
