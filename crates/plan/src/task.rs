//! The planning task (6.3.1, 6.4): horizon, weights of the cost 6.8, targets, payloads,
//! initial state and limits; read from TOML or built in code, validated before any solve.

use ballbot_model::ballbot::{ARM0, BALL_X, BALL_Y, LEAN_X, LEAN_Y, NB, YAW};
use ballbot_model::Model;
use serde::Deserialize;

use crate::error::PlanError;

/// Weights of the cost 6.8 (diagonals of the `Q` matrices), index 0 the left hand, 1 the right.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Weights {
    /// `Q_EE,i`: end-effector position.
    pub ee_position: [[f64; 3]; 2],
    /// `Q_oEE,i`: end-effector orientation (rotation vector of the error).
    pub ee_orientation: [[f64; 3]; 2],
    /// `Q_S`: ball position.
    pub base: [f64; 2],
    /// `Q_com`: ball under the COM.
    pub com: [f64; 2],
    /// `Q_hdot`: centroidal momentum rate `[l-dot; k-dot]`, per unit of robot mass (m/s^2 and
    /// m^2/s^2: in newtons the term would outweigh every task at the thesis's weights).
    pub momentum_rate: [f64; 6],
    /// `Q_qddot`: joint accelerations, one weight per group.
    pub acceleration_base: f64,
    pub acceleration_left_arm: f64,
    pub acceleration_right_arm: f64,
    /// `Q_q`: each arm's joints about their initial configuration, left then right. Beyond
    /// the cost 6.8, which leaves the arm configurations free (0, the default, is 6.8 itself).
    pub posture: [f64; 2],
    /// `Q_psi`: the body's yaw about its initial heading. Beyond the cost 6.8, which leaves
    /// the yaw free (0, the default, is 6.8 itself).
    pub heading: f64,
}

impl Default for Weights {
    /// The thesis's "all other weights are the identity" (6.4.2.1), with no task.
    fn default() -> Self {
        Weights {
            ee_position: [[0.0; 3]; 2],
            ee_orientation: [[0.0; 3]; 2],
            base: [0.0; 2],
            com: [1.0; 2],
            momentum_rate: [1.0; 6],
            acceleration_base: 1.0,
            acceleration_left_arm: 1.0,
            acceleration_right_arm: 1.0,
            posture: [0.0; 2],
            heading: 0.0,
        }
    }
}

/// Desired end-effector pose: position (world) and optional orientation (roll, pitch, yaw).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EeTarget {
    pub position: [f64; 3],
    #[serde(default)]
    pub orientation_rpy: Option<[f64; 3]>,
}

/// Targets of the tasks; a target needs a weight and a weight needs a target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Deserialize)]
#[serde(from = "TargetsFile")]
pub struct Targets {
    /// Left then right hand.
    pub ee: [Option<EeTarget>; 2],
    pub base: Option<[f64; 2]>,
}

/// The targets as a task file names them (`[targets.ee_right]`, `targets.base`).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TargetsFile {
    #[serde(default)]
    ee_left: Option<EeTarget>,
    #[serde(default)]
    ee_right: Option<EeTarget>,
    #[serde(default)]
    base: Option<[f64; 2]>,
}

impl From<TargetsFile> for Targets {
    fn from(t: TargetsFile) -> Targets {
        Targets { ee: [t.ee_left, t.ee_right], base: t.base }
    }
}

/// Limits beyond the URDF's (6.18-6.20): the lean range the planner may use and the
/// acceleration limits, which the URDF does not carry.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    pub lean_rad: f64,
    pub ball_acceleration: f64,
    pub lean_acceleration: f64,
    pub yaw_acceleration: f64,
    pub arm_acceleration: f64,
    /// Fraction of the URDF velocity limits the plan may use.
    pub velocity_fraction: f64,
    /// The acceleration limits as hard constraints. The MPC keeps them in its cost only: a
    /// measured state off the model's dynamics can need more at its first knot, and a hard
    /// limit there would make every QP infeasible.
    pub acceleration_hard: bool,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            lean_rad: 0.15,
            ball_acceleration: 2.0,
            lean_acceleration: 4.0,
            yaw_acceleration: 4.0,
            arm_acceleration: 8.0,
            velocity_fraction: 0.8,
            acceleration_hard: true,
        }
    }
}

/// The longest plan (knots): the experiments of 6.4 plan 40, and 1000 knots ran past 60 s.
pub const MAX_PLAN_HORIZON: usize = 250;

/// Exactly two payloads, left then right: a third is an error, not ignored.
fn two_payloads<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 2], D::Error> {
    let v = <Vec<f64> as serde::Deserialize>::deserialize(d)?;
    <[f64; 2]>::try_from(v.as_slice()).map_err(|_| {
        serde::de::Error::custom(format!("payload_kg has {} entries; it takes two, left then right", v.len()))
    })
}

/// A planning task.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// Number of knots after the initial one (N).
    pub horizon: usize,
    /// Time between knots (s).
    pub dt: f64,
    #[serde(default)]
    pub weights: Weights,
    #[serde(default)]
    pub targets: Targets,
    #[serde(default)]
    pub limits: Limits,
    /// Point payload in each hand (kg), left then right.
    #[serde(default, deserialize_with = "two_payloads")]
    pub payload_kg: [f64; 2],
    /// Initial configuration and velocity (6.21); zeros if absent.
    #[serde(default)]
    pub q0: Option<Vec<f64>>,
    #[serde(default)]
    pub v0: Option<Vec<f64>>,
    /// Terminal constraint `h[N] = 0, h-dot[N] = 0` (6.22); the MPC drops it.
    #[serde(default = "yes")]
    pub terminal_momentum: bool,
}

fn yes() -> bool {
    true
}

impl Task {
    /// A task with the default weights and no target.
    pub fn new(horizon: usize, dt: f64) -> Task {
        Task {
            horizon,
            dt,
            weights: Weights::default(),
            targets: Targets::default(),
            limits: Limits::default(),
            payload_kg: [0.0; 2],
            q0: None,
            v0: None,
            terminal_momentum: true,
        }
    }

    /// Read a task from TOML text.
    pub fn from_toml(text: &str) -> Result<Task, PlanError> {
        toml::from_str(text).map_err(|e| PlanError::Parse { reason: e.to_string() })
    }

    /// Every number of the task, named, for the finiteness check.
    fn numbers(&self) -> Vec<(String, f64)> {
        let w = &self.weights;
        let mut out = vec![("dt".to_owned(), self.dt)];
        for (i, side) in ["left", "right"].iter().enumerate() {
            for c in 0..3 {
                out.push((format!("weights.ee_position[{side}][{c}]"), w.ee_position[i][c]));
                out.push((format!("weights.ee_orientation[{side}][{c}]"), w.ee_orientation[i][c]));
            }
            if let Some(t) = &self.targets.ee[i] {
                for c in 0..3 {
                    out.push((format!("targets.ee[{side}].position[{c}]"), t.position[c]));
                    if let Some(r) = t.orientation_rpy {
                        out.push((format!("targets.ee[{side}].orientation_rpy[{c}]"), r[c]));
                    }
                }
            }
            out.push((format!("payload_kg[{side}]"), self.payload_kg[i]));
            out.push((format!("weights.posture[{side}]"), w.posture[i]));
        }
        for c in 0..2 {
            out.push((format!("weights.base[{c}]"), w.base[c]));
            out.push((format!("weights.com[{c}]"), w.com[c]));
            if let Some(b) = self.targets.base {
                out.push((format!("targets.base[{c}]"), b[c]));
            }
        }
        for c in 0..6 {
            out.push((format!("weights.momentum_rate[{c}]"), w.momentum_rate[c]));
        }
        out.push(("weights.heading".into(), w.heading));
        out.push(("weights.acceleration_base".into(), w.acceleration_base));
        out.push(("weights.acceleration_left_arm".into(), w.acceleration_left_arm));
        out.push(("weights.acceleration_right_arm".into(), w.acceleration_right_arm));
        let l = &self.limits;
        for (name, v) in [
            ("limits.lean_rad", l.lean_rad),
            ("limits.ball_acceleration", l.ball_acceleration),
            ("limits.lean_acceleration", l.lean_acceleration),
            ("limits.yaw_acceleration", l.yaw_acceleration),
            ("limits.arm_acceleration", l.arm_acceleration),
            ("limits.velocity_fraction", l.velocity_fraction),
        ] {
            out.push((name.into(), v));
        }
        for (name, x) in [("q0", &self.q0), ("v0", &self.v0)] {
            if let Some(x) = x {
                for (i, v) in x.iter().enumerate() {
                    out.push((format!("{name}[{i}]"), *v));
                }
            }
        }
        out
    }

    /// Check the task against the model: every rule a solve relies on, as a typed error.
    pub fn validate(&self, model: &Model) -> Result<(), PlanError> {
        if self.horizon == 0 {
            return Err(PlanError::HorizonZero);
        }
        if self.horizon > MAX_PLAN_HORIZON {
            return Err(PlanError::PlanHorizonTooLong { n: self.horizon, max: MAX_PLAN_HORIZON });
        }
        for (field, v) in self.numbers() {
            if !v.is_finite() {
                return Err(PlanError::NonFinite { field });
            }
        }
        if self.dt <= 0.0 || self.dt > 1.0 {
            return Err(PlanError::InvalidTimeStep { dt: self.dt });
        }
        let nv = model.nv();
        for (what, x) in [("q0", &self.q0), ("v0", &self.v0)] {
            if let Some(x) = x {
                if x.len() != nv {
                    return Err(PlanError::Dimension { what, expected: nv, got: x.len() });
                }
            }
        }
        let w = &self.weights;
        let named: Vec<(String, f64)> = self
            .numbers()
            .into_iter()
            .filter(|(n, _)| n.starts_with("weights.") || n.starts_with("payload_kg"))
            .collect();
        for (term, value) in named {
            if value < 0.0 {
                return Err(PlanError::NegativeWeight { term, value });
            }
        }
        let l = &self.limits;
        for (name, v) in [
            ("lean", l.lean_rad),
            ("ball acceleration", l.ball_acceleration),
            ("lean acceleration", l.lean_acceleration),
            ("yaw acceleration", l.yaw_acceleration),
            ("arm acceleration", l.arm_acceleration),
            ("velocity fraction", l.velocity_fraction),
        ] {
            if v <= 0.0 {
                return Err(PlanError::InvalidLimits {
                    coordinate: name.into(),
                    reason: format!("{v} must be positive"),
                });
            }
        }
        if l.velocity_fraction > 1.0 {
            return Err(PlanError::InvalidLimits {
                coordinate: "velocity fraction".into(),
                reason: format!("{} exceeds the URDF limit (1)", l.velocity_fraction),
            });
        }
        // A target needs a weight, a weight needs a target.
        for (i, side) in ["left", "right"].iter().enumerate() {
            let wp = w.ee_position[i].iter().any(|&x| x > 0.0);
            let wo = w.ee_orientation[i].iter().any(|&x| x > 0.0);
            match &self.targets.ee[i] {
                None if wp || wo => {
                    return Err(PlanError::ContradictoryWeights {
                        reason: format!("{side} end-effector weighted but has no target"),
                    })
                }
                Some(_) if !wp => {
                    return Err(PlanError::ContradictoryWeights {
                        reason: format!("{side} end-effector target has zero position weight"),
                    })
                }
                Some(t) if wo && t.orientation_rpy.is_none() => {
                    return Err(PlanError::ContradictoryWeights {
                        reason: format!("{side} end-effector orientation weighted but no orientation target"),
                    })
                }
                Some(t) if !wo && t.orientation_rpy.is_some() => {
                    return Err(PlanError::ContradictoryWeights {
                        reason: format!("{side} end-effector orientation target has zero weight"),
                    })
                }
                _ => {}
            }
        }
        let wb = w.base.iter().any(|&x| x > 0.0);
        match self.targets.base {
            None if wb => {
                return Err(PlanError::ContradictoryWeights { reason: "base weighted but has no target".into() })
            }
            Some(_) if !wb => {
                return Err(PlanError::ContradictoryWeights { reason: "base target has zero weight".into() })
            }
            _ => {}
        }
        if self.targets.ee.iter().all(|t| t.is_none()) && self.targets.base.is_none() {
            return Err(PlanError::ContradictoryWeights {
                reason: "no task: neither an end-effector nor a base target".into(),
            });
        }
        for (name, a) in [
            ("left arm", w.acceleration_left_arm),
            ("right arm", w.acceleration_right_arm),
            ("base", w.acceleration_base),
        ] {
            if a == 0.0 {
                return Err(PlanError::ContradictoryWeights {
                    reason: format!(
                        "zero acceleration weight on the {name}: the regularisation 6.8 keeps the problem well posed"
                    ),
                });
            }
        }
        // Limits and the initial state.
        let (lower, upper) = self.position_limits(model);
        let q0 = self.initial_q(model);
        for j in 0..nv {
            let name = model.joints()[j].name.clone();
            if lower[j] > upper[j] {
                return Err(PlanError::InvalidLimits {
                    coordinate: name,
                    reason: format!("lower {} > upper {}", lower[j], upper[j]),
                });
            }
            if q0[j] < lower[j] || q0[j] > upper[j] {
                return Err(PlanError::InitialOutsideLimits {
                    coordinate: name,
                    value: q0[j],
                    lower: lower[j],
                    upper: upper[j],
                });
            }
        }
        // A rest-to-rest plan must reach its targets in its horizon; the MPC's short horizon
        // (no terminal constraint) only looks ahead.
        if self.terminal_momentum {
            self.check_reach(model, &q0)?;
        }
        Ok(())
    }

    /// Whether the targets can be reached within the horizon at the velocity limit.
    fn check_reach(&self, model: &Model, q0: &[f64]) -> Result<(), PlanError> {
        let t = self.horizon as f64 * self.dt;
        let ball_speed = model.joints()[BALL_X].velocity * self.limits.velocity_fraction;
        // Rest to rest at the acceleration and speed limits.
        let a = self.limits.ball_acceleration;
        let travel = if ball_speed * ball_speed / a < a * t * t / 4.0 {
            ball_speed * (t - ball_speed / a)
        } else {
            a * t * t / 4.0
        };
        let (reach, height) = reach_and_height(model);
        let lean_reach = height * self.limits.lean_rad.sin();
        if let Some(b) = self.targets.base {
            let d = (b[0] - q0[BALL_X]).hypot(b[1] - q0[BALL_Y]);
            if d > travel {
                return Err(PlanError::Unreachable {
                    target: "base".into(),
                    reason: format!("{d:.2} m away; the ball covers at most {travel:.2} m in {t:.1} s"),
                });
            }
        }
        for (i, side) in ["left", "right"].iter().enumerate() {
            if let Some(e) = &self.targets.ee[i] {
                let p = e.position;
                let top = height + reach;
                if p[2] < 0.0 || p[2] > top {
                    return Err(PlanError::Unreachable {
                        target: format!("{side} end-effector"),
                        reason: format!("height {:.2} m outside [0, {top:.2}] m", p[2]),
                    });
                }
                let d = (p[0] - q0[BALL_X]).hypot(p[1] - q0[BALL_Y]);
                let most = travel + reach + lean_reach;
                if d > most {
                    return Err(PlanError::Unreachable {
                        target: format!("{side} end-effector"),
                        reason: format!("{d:.2} m away; ball, lean and arm reach {most:.2} m in {t:.1} s"),
                    });
                }
            }
        }
        Ok(())
    }

    /// Initial configuration (zeros if absent).
    pub fn initial_q(&self, model: &Model) -> Vec<f64> {
        self.q0.clone().unwrap_or_else(|| vec![0.0; model.nv()])
    }
    pub fn initial_v(&self, model: &Model) -> Vec<f64> {
        self.v0.clone().unwrap_or_else(|| vec![0.0; model.nv()])
    }

    /// Position limits 6.18: the URDF's, the lean limited to the task's range, none on the
    /// ball position and the yaw.
    pub fn position_limits(&self, model: &Model) -> (Vec<f64>, Vec<f64>) {
        let mut lower = model.lower_limits();
        let mut upper = model.upper_limits();
        for j in [BALL_X, BALL_Y, YAW] {
            lower[j] = f64::NEG_INFINITY;
            upper[j] = f64::INFINITY;
        }
        for j in [LEAN_X, LEAN_Y] {
            lower[j] = lower[j].max(-self.limits.lean_rad);
            upper[j] = upper[j].min(self.limits.lean_rad);
        }
        (lower, upper)
    }

    /// Velocity limits 6.19 (a fraction of the URDF's).
    pub fn velocity_limits(&self, model: &Model) -> Vec<f64> {
        model.velocity_limits().iter().map(|v| v * self.limits.velocity_fraction).collect()
    }

    /// Acceleration limits 6.20.
    pub fn acceleration_limits(&self, model: &Model) -> Vec<f64> {
        let l = &self.limits;
        (0..model.nv())
            .map(|j| match j {
                BALL_X | BALL_Y => l.ball_acceleration,
                LEAN_X | LEAN_Y => l.lean_acceleration,
                YAW => l.yaw_acceleration,
                _ => l.arm_acceleration,
            })
            .collect()
    }

    /// `Q_qddot` per coordinate.
    pub fn acceleration_weights(&self, model: &Model) -> Vec<f64> {
        let w = &self.weights;
        per_group(model, w.acceleration_base, w.acceleration_left_arm, w.acceleration_right_arm)
    }

    /// The posture weight of every coordinate: the heading weight on the yaw, 0 on the rest
    /// of the base.
    pub fn posture_weights(&self, model: &Model) -> Vec<f64> {
        let mut w = per_group(model, 0.0, self.weights.posture[0], self.weights.posture[1]);
        if let Some(yaw) = w.get_mut(YAW) {
            *yaw = self.weights.heading;
        }
        w
    }
}

/// One value per coordinate: `base` on the base's, `left` and `right` on each arm's joints.
fn per_group(model: &Model, base: f64, left: f64, right: f64) -> Vec<f64> {
    let n_arm = (model.nv() - NB) / 2;
    (0..model.nv())
        .map(|j| {
            if j < ARM0 {
                base
            } else if j < ARM0 + n_arm {
                left
            } else {
                right
            }
        })
        .collect()
}

/// Arm reach from the shoulder (sum of the arm's link offsets).
pub(crate) fn arm_reach(model: &Model) -> f64 {
    reach_and_height(model).0
}

/// Arm reach from the shoulder (sum of the arm's link offsets) and shoulder height.
fn reach_and_height(model: &Model) -> (f64, f64) {
    let joints = model.joints();
    let first = joints.iter().position(|j| j.name.starts_with("right_")).unwrap_or(joints.len());
    let reach: f64 =
        joints.iter().skip(first + 1).filter(|j| j.name.starts_with("right_")).map(|j| j.placement.trans.norm()).sum();
    let ee =
        model.frame_id("ee_right").and_then(|f| model.frames().get(f)).map(|f| f.placement.trans.norm()).unwrap_or(0.0);
    let shoulder = joints.get(first).map(|j| j.placement.trans.z).unwrap_or(0.0);
    let ball = joints.first().map(|j| j.placement.trans.z).unwrap_or(0.0);
    (reach + ee + 0.05, shoulder + ball)
}
