//! The whole-body experiments of 6.4 as tasks, at the thesis's weights ("all other weights
//! matrices are the identity"): one definition for the scenarios, the daemon's `[plan]
//! task`, the profile example and the benches.

use crate::task::{EeTarget, Task};

/// Which experiment of 6.4.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Experiment {
    /// 6.4.2.1: right hand to a pose beyond its reach, 5 kg in each hand.
    SingleEe,
    /// 6.4.2.2: both hands to poses.
    DualEe,
    /// 6.4.2.3: ball to [1, 1] m.
    Base,
    /// 6.4.3.1: right hand to a point within reach.
    NearEe,
    /// 6.4.3.2: right hand to [1.54, 0.97, 1.21] m, beyond reach.
    FarEe,
}

/// The values an experiment's task is built from; [`Experiment::setting`] gives the thesis's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setting {
    /// Knots after the initial one (N) and the time between them (s).
    pub horizon: usize,
    pub dt: f64,
    /// Point payload in each hand (kg).
    pub payload_kg: f64,
    /// `Q_qddot` of the left arm.
    pub left_arm_weight: f64,
    /// `Q_hdot` of the linear and of the angular momentum rate, per unit mass.
    pub momentum_rate_weight: f64,
    pub angular_momentum_rate_weight: f64,
    /// `Q_com`.
    pub com_weight: f64,
    /// `Q_S`: the ball about its target (wb-base) or about its start (the hand tasks).
    pub base_weight: f64,
    /// `Q_psi`: the yaw about its initial heading (beyond 6.8).
    pub heading_weight: f64,
    /// `Q_q` of both arms about their initial joints (beyond 6.8).
    pub arm_posture_weight: f64,
    /// The hand's target (m), or the ball's (x, y) for wb-base; wb-dual-ee mirrors it in y
    /// for the left hand.
    pub target: [f64; 3],
}

impl Experiment {
    pub const ALL: [Experiment; 5] =
        [Experiment::SingleEe, Experiment::DualEe, Experiment::Base, Experiment::NearEe, Experiment::FarEe];

    /// The scenario's name.
    pub fn name(self) -> &'static str {
        match self {
            Experiment::SingleEe => "wb-single-ee",
            Experiment::DualEe => "wb-dual-ee",
            Experiment::Base => "wb-base",
            Experiment::NearEe => "wb-near-ee",
            Experiment::FarEe => "wb-far-ee",
        }
    }

    /// The experiment as the thesis sets it up (6.4), with the two weights beyond 6.8 where
    /// its optimum drifts in the task's null space.
    pub fn setting(self) -> Setting {
        let (payload_kg, left_arm_weight, target) = match self {
            Experiment::SingleEe => (5.0, 1.0, [0.9, -0.3, 1.2]),
            Experiment::DualEe => (0.0, 1.0, [0.7, -0.25, 1.1]),
            Experiment::Base => (0.0, 1.0, [1.0, 1.0, 0.0]),
            Experiment::NearEe => (0.0, 100.0, [0.45, -0.3, 0.95]),
            Experiment::FarEe => (0.0, 100.0, [1.54, 0.97, 1.21]),
        };
        // Q_S is the identity like every weight the thesis does not name (6.4.2.1, 6.4.3),
        // about the ball's start where the task is a hand's; 6.4.2.2 sets Q_b = 0, 6.4.2.3
        // Q_b = 100 about [1, 1].
        let base_weight = match self {
            Experiment::DualEe => 0.0,
            Experiment::Base => 100.0,
            _ => 1.0,
        };
        // 6.8 leaves the arm configurations free: wb-base's optimum drifts its arms 0.79 rad
        // for 0.4% of the cost, and a posture weight holds them (6.4.2.3).
        let arm_posture_weight = if self == Experiment::Base { 1.0 } else { 0.0 };
        // 6.8 leaves the yaw free too: wb-far-ee's optimum turns the body 165 deg to bring the
        // right shoulder to the target, and a heading weight keeps it facing forward, so that
        // the right arm crosses the mid-plane (6.4.3.2).
        let heading_weight = if self == Experiment::FarEe { 100.0 } else { 0.0 };
        Setting {
            horizon: 40,
            dt: 0.1,
            payload_kg,
            left_arm_weight,
            momentum_rate_weight: 1.0,
            angular_momentum_rate_weight: 1.0,
            com_weight: 1.0,
            base_weight,
            heading_weight,
            arm_posture_weight,
            target,
        }
    }

    /// The task of the experiment with setting `s`: the weights of 6.4, all others the
    /// identity.
    pub fn task(self, s: &Setting) -> Task {
        let mut t = Task::new(s.horizon, s.dt);
        let target = s.target;
        t.payload_kg = [s.payload_kg; 2];
        t.weights.acceleration_left_arm = s.left_arm_weight;
        let (linear, angular) = (s.momentum_rate_weight, s.angular_momentum_rate_weight);
        t.weights.momentum_rate = [linear, linear, linear, angular, angular, angular];
        t.weights.com = [s.com_weight; 2];
        t.weights.posture = [s.arm_posture_weight; 2];
        t.weights.heading = s.heading_weight;
        if s.base_weight > 0.0 {
            t.weights.base = [s.base_weight; 2];
            t.targets.base = Some(if self == Experiment::Base { [target[0], target[1]] } else { [0.0; 2] });
        }
        // Hand forward, palm down: the zero-configuration hand pitched up by 1.2 rad.
        let forward = Some([0.0, -1.2, 0.0]);
        match self {
            Experiment::SingleEe => {
                t.weights.ee_position[1] = [100.0; 3];
                t.weights.ee_orientation[1] = [10.0; 3];
                t.targets.ee[1] = Some(EeTarget { position: target, orientation_rpy: forward });
            }
            Experiment::DualEe => {
                for (i, y) in [(0, -target[1]), (1, target[1])] {
                    t.weights.ee_position[i] = [100.0, 100.0, 1000.0];
                    t.weights.ee_orientation[i] = [50.0; 3];
                    t.targets.ee[i] = Some(EeTarget { position: [target[0], y, target[2]], orientation_rpy: forward });
                }
            }
            Experiment::Base => {}
            Experiment::NearEe => {
                t.weights.ee_position[1] = [150.0; 3];
                t.targets.ee[1] = Some(EeTarget { position: target, orientation_rpy: None });
            }
            Experiment::FarEe => {
                t.weights.ee_position[1] = [100.0; 3];
                t.targets.ee[1] = Some(EeTarget { position: target, orientation_rpy: None });
            }
        }
        t
    }

    /// The task at the thesis's setting and horizon `n`.
    pub fn thesis_task(self, n: usize) -> Task {
        self.task(&Setting { horizon: n, ..self.setting() })
    }
}
