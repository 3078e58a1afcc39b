//! The registry of the scenarios (SPEC.md §6): the thesis experiments by name, where the
//! thesis reports them and what they must match; each declares its parameters (every physical
//! parameter, gain design, payload, timing and switch an override) on top of the common ones,
//! and its experiment (`experiments/`) builds the simulator, the control stack and the script
//! of references and disturbances.

use ballbot_plan::experiments::Experiment;

use super::experiments::arms_7dof::ArmShape;
use super::experiments::payload_2dof::{self, LiftShape};
use super::experiments::{arms_7dof, box_pick, dumbbell, ee_min_jerk, hold, wholebody, wrench};
use super::params::{Params, Spec};
use super::script::Build;
use super::setup::common_specs;

/// A scenario of the catalog.
pub struct Definition {
    pub name: &'static str,
    /// Where the thesis reports it.
    pub thesis: &'static str,
    pub summary: &'static str,
    /// The thesis figure to match or beat.
    pub target: &'static str,
    specs: fn() -> Vec<Spec>,
    pub build: Build,
}

impl Definition {
    /// The parameters with their defaults.
    pub fn params(&self) -> Params {
        let mut specs = common_specs();
        specs.extend((self.specs)());
        Params::new(specs)
    }
}

pub const CATALOG: [Definition; 22] = [
    Definition {
        name: "lift-10kg-2dof",
        thesis: "3.3.1, Fig. 3.7",
        summary: "2-DOF arms lift an unknown 10 kg payload 0 -> 80 deg in 2.5 s while station keeping",
        target: "ball error <= 0.045 m transient, <= 0.02 m steady; without COM-lean ~0.74 m (86% worse)",
        specs: || {
            vec![
                Spec::real("payload_kg", 10.0, 0.0, 20.0, "kg", "payload held in both hands"),
                Spec::real("lift_deg", 80.0, 0.0, 120.0, "deg", "final arm angle alpha"),
                Spec::real("lift_s", 2.5, 0.2, 30.0, "s", "duration of the lift"),
                Spec::real("lift_start_s", 2.0, 0.0, 60.0, "s", "time the payload is grasped and the lift starts"),
                Spec::real("duration_s", 10.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| payload_2dof::lift_2dof(p, LiftShape::Lift),
    },
    Definition {
        name: "max-payload-2dof",
        thesis: "3.3.1, Fig. 3.9",
        summary: "2-DOF arms carry 15 kg at alpha = 90 deg and yaw at 10 deg/s",
        target: "15 kg carried, 6.2 deg lean back",
        specs: || {
            vec![
                Spec::real("payload_kg", 15.0, 0.0, 25.0, "kg", "payload held in both hands"),
                Spec::real("lift_deg", 90.0, 0.0, 120.0, "deg", "final arm angle alpha"),
                Spec::real("lift_s", 4.0, 0.2, 30.0, "s", "duration of the lift"),
                Spec::real("lift_start_s", 2.0, 0.0, 60.0, "s", "time the payload is grasped and the lift starts"),
                Spec::real("yaw_deg", 90.0, -720.0, 720.0, "deg", "in-place yaw after the lift"),
                Spec::real("yaw_rate_deg_s", 10.0, 0.1, 90.0, "deg/s", "yaw rate"),
                Spec::real("duration_s", 22.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| payload_2dof::lift_2dof(p, LiftShape::CarryAndYaw),
    },
    Definition {
        name: "transport-handover-2dof",
        thesis: "3.3.2, Fig. 3.10",
        summary: "carry 10 kg over 3 m at 0.166 m/s with the flat planner, then the payload is taken away",
        target: "ball within 0.02 m of the plan after the removal; mass estimate within 0.5 kg",
        specs: || {
            vec![
                Spec::real("payload_kg", 10.0, 0.0, 20.0, "kg", "payload held in both hands"),
                Spec::real("lift_deg", 80.0, 0.0, 120.0, "deg", "arm angle while carrying"),
                Spec::real("distance_m", 3.0, 0.0, 20.0, "m", "transport distance (x)"),
                Spec::real("speed_m_s", 0.166, 0.01, 1.0, "m/s", "mean transport speed"),
                Spec::real("lift_s", 2.5, 0.2, 30.0, "s", "duration of the lift before the transport"),
                Spec::real("lift_start_s", 1.0, 0.0, 60.0, "s", "time the payload is grasped and the lift starts"),
                Spec::real("release_delay_s", 4.0, 0.5, 60.0, "s", "time after arrival at which the human takes the payload"),
                // The thesis measured its hand-offs, from touching the hands to letting go, at
                // 5 s on average (3.3.2).
                Spec::real("release_s", 5.0, 0.0, 10.0, "s", "time the human takes to take the weight (0: a sudden drop)"),
                Spec::real("duration_s", 40.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| payload_2dof::lift_2dof(p, LiftShape::Transport),
    },
    Definition {
        name: "lift-yaw-place-2dof",
        thesis: "3.3.3, Fig. 3.12",
        summary: "lift 10 kg in 8 s, yaw 90 deg in place, set it down",
        target: "station kept through lift, yaw and placement",
        specs: || {
            vec![
                Spec::real("payload_kg", 10.0, 0.0, 20.0, "kg", "payload held in both hands"),
                Spec::real("lift_deg", 80.0, 0.0, 120.0, "deg", "final arm angle alpha"),
                Spec::real("lift_s", 8.0, 0.2, 30.0, "s", "duration of the lift and of the set-down"),
                Spec::real("lift_start_s", 2.0, 0.0, 60.0, "s", "time the payload is grasped and the lift starts"),
                Spec::real("yaw_deg", 90.0, -720.0, 720.0, "deg", "in-place yaw"),
                Spec::real("yaw_rate_deg_s", 10.0, 0.1, 90.0, "deg/s", "yaw rate"),
                Spec::real("duration_s", 34.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| payload_2dof::lift_2dof(p, LiftShape::LiftYawPlace),
    },
    Definition {
        name: "push-recovery-2dof",
        thesis: "1.1 (no figure)",
        summary: "the 2-DOF robot holding a payload lifted to 80 deg is pushed on the body, 0.1 s at 1 m above the ball centre",
        target: "not upset by a strong push (1.1): recovered, the largest push held in docs/ROBUSTNESS.md",
        specs: || {
            vec![
                Spec::real("payload_kg", 0.0, 0.0, 20.0, "kg", "payload held in both hands"),
                Spec::real("lift_deg", 80.0, 0.0, 120.0, "deg", "final arm angle alpha"),
                Spec::real("lift_s", 2.5, 0.2, 30.0, "s", "duration of the lift"),
                Spec::real("lift_start_s", 1.0, 0.0, 60.0, "s", "time the payload is grasped and the lift starts"),
                Spec::real("push_ns", 20.0, 0.0, 500.0, "N s", "impulse of the push"),
                Spec::real("push_s", 0.1, 0.01, 2.0, "s", "duration of the push (a constant force)"),
                Spec::real("push_height_m", 1.0, 0.0, 1.7, "m", "height of the push above the ball centre"),
                Spec::real("push_dir_deg", 0.0, -180.0, 180.0, "deg", "direction of the push from +x toward +y"),
                Spec::real("push_delay_s", 2.0, 0.0, 60.0, "s", "time from the end of the lift to the push"),
                Spec::real("duration_s", 12.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| payload_2dof::lift_2dof(p, LiftShape::Push),
    },
    Definition {
        name: "single-arm-extension",
        thesis: "4.6.2.1, Fig. 4.25",
        summary: "one 7-DOF arm from straight down to full forward extension, the other at zero",
        target: "~87% less ball error with COM-lean; steady <= 0.15 m (motion axis), <= 0.05 m (other)",
        specs: || {
            vec![
                Spec::real("move_s", 3.0, 0.5, 30.0, "s", "duration of the extension"),
                Spec::real("move_start_s", 2.0, 0.0, 60.0, "s", "start of the motion"),
                Spec::real("flexion_deg", 90.0, 0.0, 180.0, "deg", "shoulder flexion at full extension"),
                Spec::real("duration_s", 14.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| arms_7dof::arms_7dof(p, ArmShape::SingleExtension),
    },
    Definition {
        name: "double-arm-flexion",
        thesis: "4.6.2.2, Fig. 4.26",
        summary: "both 7-DOF arms from straight down to 90 deg elbow flexion",
        target: "~85% less ball error with COM-lean; steady <= 0.15 m",
        specs: || {
            vec![
                Spec::real("move_s", 3.0, 0.5, 30.0, "s", "duration of the flexion"),
                Spec::real("move_start_s", 2.0, 0.0, 60.0, "s", "start of the motion"),
                Spec::real("elbow_deg", 90.0, 0.0, 160.0, "deg", "elbow flexion"),
                Spec::real("duration_s", 14.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| arms_7dof::arms_7dof(p, ArmShape::DoubleFlexion),
    },
    Definition {
        name: "choreography",
        thesis: "4.6.2.3, Fig. 4.27",
        summary: "an arm choreography through multi-joint configurations while station keeping",
        target: "lean <= 2 deg, ball within 0.05 m",
        specs: || {
            vec![
                Spec::real("speed_scale", 1.0, 0.2, 3.0, "", "speed of the choreography (1: 0.6 rad/s peaks at amplitude 1)"),
                // The thesis gives no poses, only that balancing them takes up to 2 deg of lean
                // (4.6.2.3); at 0.45 ours take 1.85 deg, at 1 they take 3.0 deg.
                Spec::real("amplitude", 0.45, 0.0, 1.5, "", "scale of every joint angle of the choreography's poses"),
                Spec::real("duration_s", 40.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| arms_7dof::arms_7dof(p, ArmShape::Choreography),
    },
    Definition {
        name: "lift-increasing-payload",
        thesis: "4.6.2.4, Fig. 4.30",
        summary: "weights added on a plank across both forearms (elbows at 90 deg, 0.8 of the way to the wrists) up to 15 kg",
        target: "up to 15 kg: ball within 0.2 m, 4.6 deg lean; 21 kg max at 5.3 deg",
        specs: || {
            vec![
                Spec::real("payload_kg", 15.0, 0.0, 30.0, "kg", "final payload on the plank"),
                Spec::real("step_kg", 2.5, 0.1, 30.0, "kg", "mass of each added weight"),
                Spec::real("step_every_s", 3.0, 0.5, 60.0, "s", "time between weights"),
                Spec::real("elbow_deg", 90.0, 0.0, 160.0, "deg", "elbow flexion holding the plank"),
                // The thesis gives no plank position: its 15 kg lean of 4.6 deg puts the plank
                // 0.8 of the way to the wrists.
                Spec::real("plank_at", 0.8, 0.0, 1.0, "", "where the plank rests along the forearms, from the elbow (0) to the wrist (1)"),
                Spec::real("move_start_s", 1.0, 0.0, 60.0, "s", "start of the forearm raise"),
                Spec::real("move_s", 3.0, 0.5, 30.0, "s", "duration of the forearm raise"),
                Spec::real("first_weight_after_s", 3.0, 0.0, 60.0, "s", "time after the raise at which the first weight goes on"),
                Spec::real("duration_s", 34.0, 1.0, 600.0, "s", "simulated time"),
            ]
        },
        build: |p, _| arms_7dof::arms_7dof(p, ArmShape::IncreasingPayload),
    },
    Definition {
        name: "wrench-estimate",
        thesis: "4.6.1.1, Fig. 4.20",
        summary: "on legs, six masses held in turn in the right hand, weighed from the estimated hand wrench",
        target: "force error <= 11% worst, 6.8% mean",
        specs: wrench::wrench_estimate_specs,
        build: wrench::wrench_estimate,
    },
    Definition {
        name: "dumbbell-lift",
        thesis: "4.6.1.2, Figs. 4.21-4.22",
        summary: "on legs, the right arm in joint impedance lifts a 6.8 kg dumbbell from hanging over the turret to full extension and turns it at the shoulder",
        target: "joint torques well below the actuator limits (Table 4.3)",
        specs: dumbbell::dumbbell_lift_specs,
        build: |p, _| dumbbell::dumbbell_lift(p),
    },
    Definition {
        name: "box-pick-legs",
        thesis: "4.6.1.3, Fig. 4.23",
        summary: "on legs, the arms in joint impedance reach beside a box, then each arm's task-space admittance on its wrench estimate squeezes and lifts it",
        target: "the box picked up with both arms, not squashed (the arms' compliance bounds the squeeze)",
        specs: box_pick::box_pick_legs_specs,
        build: box_pick::box_pick_legs,
    },
    Definition {
        name: "ee-min-jerk",
        thesis: "5.4.2.1, Figs. 5.5-5.6, Table 5.1",
        summary: "balancing, the right hand follows a minimum-jerk move of 0.27 m with a 90 deg turn in task space",
        target: "error <= 0.01 m, 0.1 rad; final 0.007 m, 0.0277 rad; under 6 s",
        specs: ee_min_jerk::ee_min_jerk_specs,
        build: ee_min_jerk::ee_min_jerk,
    },
    Definition {
        name: "posture-under-push",
        thesis: "5.4.2.2, Figs. 5.7-5.8, Table 5.2",
        summary: "balancing, both hands hold world poses while pushes move the ball +-0.2 m, then the body yaws +-30 deg",
        target: "pushes: hands within 0.05 m, +-4 deg (x, y); yaw: within 0.1 m",
        specs: hold::posture_under_push_specs,
        build: hold::posture_under_push,
    },
    Definition {
        name: "wine-glass",
        thesis: "5.5.1, Fig. 5.9",
        summary: "a free glass rests on the right palm while the balancing robot is pushed",
        target: "the glass neither slides nor tips",
        specs: hold::wine_glass_specs,
        build: hold::wine_glass,
    },
    Definition {
        name: "cup-circle",
        thesis: "5.5.2, Fig. 5.10",
        summary: "the right hand carries a cup of water on a horizontal circle, the left hand holds, the ball station-keeps",
        target: "circle tracked, cup upright (no spill)",
        specs: hold::cup_circle_specs,
        build: hold::cup_circle,
    },
    Definition {
        name: "box-pick",
        thesis: "5.5.3, Fig. 5.11",
        summary: "balancing, both hands squeeze a box through the object frame (midpoint pose + separation, mirrored hands) and lift it",
        target: "box held and lifted while balancing",
        specs: box_pick::box_pick_specs,
        build: box_pick::box_pick,
    },
    Definition {
        name: "wb-single-ee",
        thesis: "6.4.2.1, Figs. 6.4-6.6",
        summary: "whole-body plan: right hand to a pose beyond its reach with 5 kg in each hand, Q_S = 1 about the start (left_arm_weight: 1 swings the free arm, 1000 keeps it still)",
        target: "plan found (thesis: Ipopt offline, tens of seconds), target reached, balance kept",
        specs: || wholebody::specs(Experiment::SingleEe),
        build: |p, _| wholebody::build(Experiment::SingleEe, p),
    },
    Definition {
        name: "wb-dual-ee",
        thesis: "6.4.2.2, Figs. 6.7-6.9",
        summary: "whole-body plan: both hands to poses, Q_EE = diag(100, 100, 1000), Q_oEE = 50, Q_b = 0",
        target: "plan found (thesis: 26 s offline), momentum back to zero, targets reached",
        specs: || wholebody::specs(Experiment::DualEe),
        build: |p, _| wholebody::build(Experiment::DualEe, p),
    },
    Definition {
        name: "wb-base",
        thesis: "6.4.2.3, Figs. 6.10-6.11",
        summary: "whole-body plan: ball to [1, 1] m, Q_b = 100, Q_EE = 0, arms held by a posture weight Q_q = 1 beyond 6.8 (arm_posture_weight=0: the thesis's cost, whose optimum drifts the arms)",
        target: "plan found (thesis: 21 s offline) that mostly leans and barely moves the arms",
        specs: || wholebody::specs(Experiment::Base),
        build: |p, _| wholebody::build(Experiment::Base, p),
    },
    Definition {
        name: "wb-near-ee",
        thesis: "6.4.3.1, Figs. 6.12-6.13",
        summary: "whole-body plan: right hand to a point within reach, Q_EE = 150, Q_S = 1 about the start, left arm held by a high acceleration weight",
        target: "plan found (thesis: 21 s offline); hardware error < 0.01 m in x-y, < 0.07 m in z",
        specs: || wholebody::specs(Experiment::NearEe),
        build: |p, _| wholebody::build(Experiment::NearEe, p),
    },
    Definition {
        name: "wb-far-ee",
        thesis: "6.4.3.2, Fig. 6.14",
        summary: "whole-body plan: right hand to [1.54, 0.97, 1.21] m, beyond reach: the robot rolls diagonally and the arm crosses its mid-plane, the body held facing forward by a heading weight Q_psi = 100 beyond 6.8 (heading_weight=0: the thesis's cost, whose optimum turns the body 165 deg)",
        target: "plan found (thesis: 38 s offline), the hand settles at the target once the ball is at rest",
        specs: || wholebody::specs(Experiment::FarEe),
        build: |p, _| wholebody::build(Experiment::FarEe, p),
    },
];

/// The scenario called `name`.
pub fn find(name: &str) -> Option<&'static Definition> {
    CATALOG.iter().find(|d| d.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_scenario_names_each_parameter_once() {
        for def in &CATALOG {
            let params = def.params();
            let keys: Vec<&str> = params.specs().iter().map(|s| s.key).collect();
            for (i, key) in keys.iter().enumerate() {
                assert!(!keys[..i].contains(key), "{}: `{key}` twice", def.name);
            }
        }
    }
}
