//! The thesis experiments as scenarios (SPEC.md §6): each declares its parameters (every
//! physical parameter, gain design, payload, timing and switch an override) and builds the
//! simulator, the control stack and the script of references and disturbances.

use ballbot_sim::{Attachment, Payload, SensorConfig, Sim, SimConfig, Variant};

use super::manipulation;
use super::metrics::{self, Metric, Metrics};
use super::params::{Params, Spec};
use super::record::Recorder;
use super::runner::{ScenarioError, Script, Setup};
use super::stack::{ArmPlan, BallbotStack, PayloadSensing, StackConfig};

/// A scenario of the catalog.
pub struct Definition {
    pub name: &'static str,
    /// Where the thesis reports it.
    pub thesis: &'static str,
    pub summary: &'static str,
    /// The thesis figure to match or beat.
    pub target: &'static str,
    specs: fn() -> Vec<Spec>,
    pub build: fn(&Params) -> Result<(Setup, Box<dyn Script>), ScenarioError>,
}

impl Definition {
    /// The parameters with their defaults.
    pub fn params(&self) -> Params {
        let mut specs = common_specs();
        specs.extend((self.specs)());
        Params::new(specs)
    }
}

pub const CATALOG: [Definition; 21] = [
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
        build: |p| lift_2dof(p, LiftShape::Lift),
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
        build: |p| lift_2dof(p, LiftShape::CarryAndYaw),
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
        build: |p| lift_2dof(p, LiftShape::Transport),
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
        build: |p| lift_2dof(p, LiftShape::LiftYawPlace),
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
        build: |p| arms_7dof(p, ArmShape::SingleExtension),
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
        build: |p| arms_7dof(p, ArmShape::DoubleFlexion),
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
        build: |p| arms_7dof(p, ArmShape::Choreography),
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
        build: |p| arms_7dof(p, ArmShape::IncreasingPayload),
    },
    Definition {
        name: "wrench-estimate",
        thesis: "4.6.1.1, Fig. 4.20",
        summary: "on legs, six masses held in turn in the right hand, weighed from the estimated hand wrench",
        target: "force error <= 11% worst, 6.8% mean",
        specs: manipulation::wrench_estimate_specs,
        build: manipulation::wrench_estimate,
    },
    Definition {
        name: "dumbbell-lift",
        thesis: "4.6.1.2, Figs. 4.21-4.22",
        summary: "on legs, the right arm in joint impedance lifts a 6.8 kg dumbbell from hanging over the turret to full extension and turns it at the shoulder",
        target: "joint torques well below the actuator limits (Table 4.3)",
        specs: manipulation::dumbbell_lift_specs,
        build: manipulation::dumbbell_lift,
    },
    Definition {
        name: "box-pick-legs",
        thesis: "4.6.1.3, Fig. 4.23",
        summary: "on legs, the arms in joint impedance reach beside a box, then each arm's task-space admittance on its wrench estimate squeezes and lifts it",
        target: "the box picked up with both arms, not squashed (the arms' compliance bounds the squeeze)",
        specs: manipulation::box_pick_legs_specs,
        build: manipulation::box_pick_legs,
    },
    Definition {
        name: "ee-min-jerk",
        thesis: "5.4.2.1, Figs. 5.5-5.6, Table 5.1",
        summary: "balancing, the right hand follows a minimum-jerk move of 0.27 m with a 90 deg turn in task space",
        target: "error <= 0.01 m, 0.1 rad; final 0.007 m, 0.0277 rad; under 6 s",
        specs: manipulation::ee_min_jerk_specs,
        build: manipulation::ee_min_jerk,
    },
    Definition {
        name: "posture-under-push",
        thesis: "5.4.2.2, Figs. 5.7-5.8, Table 5.2",
        summary: "balancing, both hands hold world poses while pushes move the ball +-0.2 m, then the body yaws +-30 deg",
        target: "pushes: hands within 0.05 m, +-4 deg (x, y); yaw: within 0.1 m",
        specs: manipulation::posture_under_push_specs,
        build: manipulation::posture_under_push,
    },
    Definition {
        name: "wine-glass",
        thesis: "5.5.1, Fig. 5.9",
        summary: "a free glass rests on the right palm while the balancing robot is pushed",
        target: "the glass neither slides nor tips",
        specs: manipulation::wine_glass_specs,
        build: manipulation::wine_glass,
    },
    Definition {
        name: "cup-circle",
        thesis: "5.5.2, Fig. 5.10",
        summary: "the right hand carries a cup of water on a horizontal circle, the left hand holds, the ball station-keeps",
        target: "circle tracked, cup upright (no spill)",
        specs: manipulation::cup_circle_specs,
        build: manipulation::cup_circle,
    },
    Definition {
        name: "box-pick",
        thesis: "5.5.3, Fig. 5.11",
        summary: "balancing, both hands squeeze a box through the object frame (midpoint pose + separation, mirrored hands) and lift it",
        target: "box held and lifted while balancing",
        specs: manipulation::box_pick_specs,
        build: manipulation::box_pick,
    },
    Definition {
        name: "wb-single-ee",
        thesis: "6.4.2.1, Figs. 6.4-6.6",
        summary: "whole-body plan: right hand to a pose beyond its reach with 5 kg in each hand, Q_S = 1 about the start (left_arm_weight: 1 swings the free arm, 1000 keeps it still)",
        target: "plan found (thesis: Ipopt offline, tens of seconds), target reached, balance kept",
        specs: || super::wholebody::specs(super::wholebody::Experiment::SingleEe),
        build: |p| super::wholebody::build(super::wholebody::Experiment::SingleEe, p),
    },
    Definition {
        name: "wb-dual-ee",
        thesis: "6.4.2.2, Figs. 6.7-6.9",
        summary: "whole-body plan: both hands to poses, Q_EE = diag(100, 100, 1000), Q_oEE = 50, Q_b = 0",
        target: "plan found (thesis: 26 s offline), momentum back to zero, targets reached",
        specs: || super::wholebody::specs(super::wholebody::Experiment::DualEe),
        build: |p| super::wholebody::build(super::wholebody::Experiment::DualEe, p),
    },
    Definition {
        name: "wb-base",
        thesis: "6.4.2.3, Figs. 6.10-6.11",
        summary: "whole-body plan: ball to [1, 1] m, Q_b = 100, Q_EE = 0, arms held by a posture weight Q_q = 1 beyond 6.8 (arm_posture_weight=0: the thesis's cost, whose optimum drifts the arms)",
        target: "plan found (thesis: 21 s offline) that mostly leans and barely moves the arms",
        specs: || super::wholebody::specs(super::wholebody::Experiment::Base),
        build: |p| super::wholebody::build(super::wholebody::Experiment::Base, p),
    },
    Definition {
        name: "wb-near-ee",
        thesis: "6.4.3.1, Figs. 6.12-6.13",
        summary: "whole-body plan: right hand to a point within reach, Q_EE = 150, Q_S = 1 about the start, left arm held by a high acceleration weight",
        target: "plan found (thesis: 21 s offline); hardware error < 0.01 m in x-y, < 0.07 m in z",
        specs: || super::wholebody::specs(super::wholebody::Experiment::NearEe),
        build: |p| super::wholebody::build(super::wholebody::Experiment::NearEe, p),
    },
    Definition {
        name: "wb-far-ee",
        thesis: "6.4.3.2, Fig. 6.14",
        summary: "whole-body plan: right hand to [1.54, 0.97, 1.21] m, beyond reach: the robot rolls diagonally and the arm crosses its mid-plane, the body held facing forward by a heading weight Q_psi = 100 beyond 6.8 (heading_weight=0: the thesis's cost, whose optimum turns the body 165 deg)",
        target: "plan found (thesis: 38 s offline), the hand settles at the target once the ball is at rest",
        specs: || super::wholebody::specs(super::wholebody::Experiment::FarEe),
        build: |p| super::wholebody::build(super::wholebody::Experiment::FarEe, p),
    },
];

/// The scenario called `name`.
pub fn find(name: &str) -> Option<&'static Definition> {
    CATALOG.iter().find(|d| d.name == name)
}

/// Parameters every scenario has: noise, switches, and the design of the balancing gains.
fn common_specs() -> Vec<Spec> {
    let stack = StackConfig::new(Variant::TwoDof);
    vec![
        Spec::count("seed", 0, 0, u64::MAX, "sensor noise seed"),
        Spec::flag("noise", true, "sensor noise, bias and quantisation"),
        Spec::real(
            "lean_bias_deg",
            SensorConfig::default().imu_lean.bias_max.to_degrees(),
            0.0,
            2.0,
            "deg",
            "largest constant error of the IMU lean, drawn per axis from the seed",
        ),
        Spec::flag("com_compensation", true, "COM-lean feed-forward phi_m (the thesis's ablation switch)"),
        Spec::flag("lean_rate_feedback", true, "lean-rate feedback of eq. 4.20"),
        Spec::flag("friction", true, "joint friction in the simulator"),
        Spec::real(
            "settle_s",
            3.0,
            0.0,
            600.0,
            "s",
            "time after the last motion from which the error counts as steady",
        ),
        Spec::real("inner_omega", 10.0, 1.0, 60.0, "rad/s", "lean-loop pole pair natural frequency (gain design)"),
        Spec::real("inner_zeta", 0.7, 0.1, 2.0, "", "lean-loop pole pair damping"),
        Spec::real("outer_omega", 1.0, 0.1, 5.0, "rad/s", "ball-position pole pair natural frequency"),
        Spec::real("outer_zeta", 0.8, 0.1, 2.0, "", "ball-position pole pair damping"),
        Spec::real(
            "outer_integral",
            0.0,
            0.0,
            5.0,
            "rad/s",
            "ball-position integral pole (0: the thesis's pure PD, eq. 3.4)",
        ),
        Spec::real("yaw_omega", 4.0, 0.5, 40.0, "rad/s", "yaw loop triple pole"),
        Spec::real(
            "mass_filter_s",
            stack.mass_filter_tau,
            0.005,
            5.0,
            "s",
            "time constant of the payload mass estimate",
        ),
        Spec::flag(
            "payload_dynamics",
            stack.payload_dynamics,
            "weigh the payload with the measured accelerations (false: the static eq. 3.15)",
        ),
    ]
}

pub(super) fn sim_config(p: &Params, variant: Variant) -> SimConfig {
    let mut c = SimConfig::new(variant);
    c.seed = p.count("seed");
    c.sensors.noise = p.flag("noise");
    c.sensors.imu_lean.bias_max = p.real("lean_bias_deg").to_radians();
    c.friction = p.flag("friction");
    c
}

pub(super) fn stack_config(p: &Params, variant: Variant, payload: PayloadSensing) -> StackConfig {
    let mut c = StackConfig::new(variant);
    c.com_compensation = p.flag("com_compensation");
    c.lean_rate_feedback = p.flag("lean_rate_feedback");
    c.design.inner.omega = p.real("inner_omega");
    c.design.inner.zeta = p.real("inner_zeta");
    c.design.outer.omega = p.real("outer_omega");
    c.design.outer.zeta = p.real("outer_zeta");
    c.design.outer_integral = p.real("outer_integral");
    c.design.yaw_omega = p.real("yaw_omega");
    c.mass_filter_tau = p.real("mass_filter_s");
    c.payload_dynamics = p.flag("payload_dynamics");
    c.payload = payload;
    c
}

#[derive(Clone, Copy, PartialEq)]
enum LiftShape {
    Lift,
    CarryAndYaw,
    Transport,
    LiftYawPlace,
}

/// The 2-DOF scenarios of 3.3: a payload of unknown mass held in both hands, the arms lifted
/// together (alpha = shoulder flexion), estimated every tick from the joint torques (3.2.3.1).
struct Lift2Dof {
    shape: LiftShape,
    payload_kg: f64,
    plan: ArmPlan,
    t_grasp: f64,
    t_release: f64,
    yaw_start: f64,
    yaw_end: f64,
    yaw: f64,
    grasped: bool,
    released: bool,
    /// The human takes the weight over this time (s).
    release_s: f64,
    transport: Option<(f64, f64, f64)>,
}

fn lift_2dof(p: &Params, shape: LiftShape) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::TwoDof;
    let sim = Sim::new(sim_config(p, variant))?;
    let stack = BallbotStack::new(stack_config(p, variant, PayloadSensing::TwoDofTorque))?;
    let alpha = p.real("lift_deg").to_radians();
    let duration = p.real("duration_s");
    let payload_kg = p.real("payload_kg");
    let t0 = p.real("lift_start_s");
    let lift = p.real("lift_s");
    let mut plan = ArmPlan::new(variant);
    let mut t_release = f64::INFINITY;
    let (mut yaw_start, mut yaw_end, mut yaw) = (f64::INFINITY, f64::INFINITY, 0.0);
    let mut transport = None;
    let mut last_motion = t0 + lift;
    // Every 2-DOF scenario grasps the payload at t0 and lifts both arms (alpha = joint 1).
    plan.both_arms_joint(t0, 0, alpha, lift)?;
    match shape {
        LiftShape::Lift => {}
        LiftShape::CarryAndYaw | LiftShape::LiftYawPlace => {
            yaw = p.real("yaw_deg").to_radians();
            yaw_start = t0 + lift + 1.0;
            yaw_end = yaw_start + yaw.abs() / p.real("yaw_rate_deg_s").to_radians();
            last_motion = yaw_end;
            if shape == LiftShape::LiftYawPlace {
                let down = yaw_end + 1.0;
                plan.both_arms_joint(down, 0, 0.0, lift)?;
                t_release = down + lift + 0.5;
                last_motion = t_release;
            }
        }
        LiftShape::Transport => {
            // Then transport it with the flat planner.
            let start = t0 + lift + 2.5;
            let dist = p.real("distance_m");
            let time = (dist / p.real("speed_m_s")).max(0.5);
            transport = Some((start, time, dist));
            t_release = start + time + p.real("release_delay_s");
            last_motion = t_release + p.real("release_s");
        }
    }
    let steady_from = (last_motion + p.real("settle_s")).min(duration);
    let mut stack = stack;
    stack.initialise_arms(&plan.sample(0.0).0);
    let script = Lift2Dof {
        shape,
        payload_kg,
        plan,
        t_grasp: t0,
        t_release,
        yaw_start,
        yaw_end,
        yaw,
        grasped: false,
        released: false,
        release_s: if shape == LiftShape::Transport { p.real("release_s") } else { 0.0 },
        transport,
    };
    Ok((Setup { sim, stack, duration, steady_from }, Box::new(script)))
}

impl Script for Lift2Dof {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        if !self.grasped && t >= self.t_grasp && self.payload_kg > 0.0 {
            sim.add_payload(Attachment::BothHands, Payload::point(self.payload_kg))?;
            self.grasped = true;
        }
        if !self.released && t >= self.t_release {
            let left = 1.0 - (t - self.t_release) / self.release_s.max(1e-9);
            if left <= 1e-9 {
                sim.remove_payload(Attachment::BothHands)?;
                self.released = true;
            } else {
                sim.set_payload_mass(Attachment::BothHands, self.payload_kg * left)?;
            }
        }
        let (q, qd) = self.plan.sample(t);
        let r = stack.references_mut();
        r.arm_q = q;
        r.arm_qd = qd;
        if self.yaw_start.is_finite() {
            let s = ((t - self.yaw_start) / (self.yaw_end - self.yaw_start)).clamp(0.0, 1.0);
            let (pos, vel) = min_jerk(s);
            r.yaw = self.yaw * pos;
            r.yaw_rate = self.yaw * vel / (self.yaw_end - self.yaw_start);
        }
        if let Some((start, time, dist)) = self.transport {
            stack.plan_ball_move(t, start, time, [dist, 0.0])?;
        }
        Ok(())
    }

    fn finish(&self, rec: &Recorder, m: &mut Metrics) {
        let end = rec.channel("t").and_then(|t| t.last().copied()).unwrap_or(0.0);
        m.insert("mass_true_kg".into(), Metric::Number(if self.released { 0.0 } else { self.payload_kg }));
        if self.shape == LiftShape::Transport {
            // The estimate while carrying, and the ball error after the sudden removal.
            let carry_end = self.t_release - 0.5;
            let est = metrics::mean_between(rec, "payload_est_kg", carry_end - 2.0, carry_end);
            m.insert("mass_estimate_kg".into(), Metric::Number(est));
            m.insert("mass_true_kg".into(), Metric::Number(self.payload_kg));
            m.insert(
                "ball_error_after_release_m".into(),
                Metric::Number(metrics::max_abs_after(rec, "ball_err_x", self.t_release).max(metrics::max_abs_after(
                    rec,
                    "ball_err_y",
                    self.t_release,
                ))),
            );
        } else {
            let est = metrics::mean_between(rec, "payload_est_kg", end - 1.0, end);
            m.insert("mass_estimate_kg".into(), Metric::Number(est));
        }
        let lean = metrics::mean_between(rec, "lean_x", end - 1.0, end);
        m.insert("lean_steady_deg".into(), Metric::Number(lean.to_degrees()));
        if self.yaw_start.is_finite() {
            // The lean while carrying, before the yaw turns it into the other plane.
            let carry = metrics::mean_between(rec, "tilt", self.yaw_start - 1.0, self.yaw_start);
            m.insert("lean_carry_deg".into(), Metric::Number(carry.to_degrees()));
            let yaw = metrics::mean_between(rec, "yaw", end - 0.5, end);
            m.insert("yaw_final_deg".into(), Metric::Number(yaw.to_degrees()));
        }
    }
}

/// Normalised minimum-jerk profile: position and velocity (per unit time) at `s` in [0, 1].
fn min_jerk(s: f64) -> (f64, f64) {
    let s = s.clamp(0.0, 1.0);
    (s * s * s * (10.0 - 15.0 * s + 6.0 * s * s), 30.0 * s * s * (1.0 - s) * (1.0 - s))
}

#[derive(Clone, Copy, PartialEq)]
enum ArmShape {
    SingleExtension,
    DoubleFlexion,
    Choreography,
    IncreasingPayload,
}

struct Arms7Dof {
    plan: ArmPlan,
    shape: ArmShape,
    weights: Vec<(f64, f64)>,
    next_weight: usize,
    motion_axis_from: f64,
}

/// Joint indices of one 7-DOF arm (Table 4.3): shoulder flexion, elbow flexion.
const SHOULDER_FLEXION: usize = 0;
const ELBOW: usize = 3;

fn arms_7dof(p: &Params, shape: ArmShape) -> Result<(Setup, Box<dyn Script>), ScenarioError> {
    let variant = Variant::SevenDof;
    let sensing =
        if shape == ArmShape::IncreasingPayload { PayloadSensing::ForearmTorque } else { PayloadSensing::None };
    let (mut sim_config, mut stack_config) = (sim_config(p, variant), stack_config(p, variant, sensing));
    if shape == ArmShape::IncreasingPayload {
        // The simulated plank and the site the stack weighs it at are the same.
        sim_config.plank_at = p.real("plank_at");
        stack_config.plank_at = p.real("plank_at");
    }
    let sim = Sim::new(sim_config)?;
    let mut stack = BallbotStack::new(stack_config)?;
    let duration = p.real("duration_s");
    let mut plan = ArmPlan::new(variant);
    let mut weights = Vec::new();
    let last_motion = match shape {
        ArmShape::SingleExtension => {
            let (t0, dur) = (p.real("move_start_s"), p.real("move_s"));
            plan.arm_joint(t0, 1, SHOULDER_FLEXION, p.real("flexion_deg").to_radians(), dur)?;
            t0 + dur
        }
        ArmShape::DoubleFlexion => {
            let (t0, dur) = (p.real("move_start_s"), p.real("move_s"));
            plan.both_arms_joint(t0, ELBOW, p.real("elbow_deg").to_radians(), dur)?;
            t0 + dur
        }
        ArmShape::Choreography => {
            let k = 1.0 / p.real("speed_scale");
            let amplitude = p.real("amplitude");
            let d = |deg: f64| amplitude * deg.to_radians();
            // Poses (left arm; the right arm mirrors or counters), each reached in a move
            // whose peak speed is about 0.6 rad/s at speed_scale 1 and amplitude 1.
            let poses: [[f64; 7]; 6] = [
                [d(20.0), d(15.0), 0.0, d(50.0), 0.0, 0.0, 0.0],
                [d(30.0), d(30.0), d(30.0), d(30.0), d(45.0), d(30.0), 0.0],
                [d(10.0), d(45.0), d(-20.0), d(70.0), d(-45.0), d(-30.0), d(20.0)],
                [d(35.0), d(10.0), d(45.0), d(40.0), 0.0, d(20.0), 0.0],
                [d(20.0), d(40.0), 0.0, d(80.0), d(60.0), 0.0, d(-20.0)],
                [0.0; 7],
            ];
            let mut t = 2.0;
            for (i, pose) in poses.iter().enumerate() {
                // Asymmetric: on odd poses the right arm stays one pose behind; both arms end
                // at zero.
                let last = i + 1 == poses.len();
                let right = if i % 2 == 1 && !last { &poses[i - 1] } else { pose };
                let dur = 3.0 * k;
                plan.arms_to(t, pose, right, dur)?;
                t += dur + 1.5 * k;
            }
            t
        }
        ArmShape::IncreasingPayload => {
            // The robot balances with its arms hanging, raises the forearms to hold the plank
            // (Fig. 4.29 a), and the weights go on once it has settled.
            let (t0, dur) = (p.real("move_start_s"), p.real("move_s"));
            plan.both_arms_joint(t0, ELBOW, p.real("elbow_deg").to_radians(), dur)?;
            let (step, every, total) = (p.real("step_kg"), p.real("step_every_s"), p.real("payload_kg"));
            let mut m = 0.0;
            let mut t = t0 + dur + p.real("first_weight_after_s");
            while m < total - 1e-9 {
                m = (m + step).min(total);
                weights.push((t, m));
                t += every;
            }
            t
        }
    };
    stack.initialise_arms(&plan.sample(0.0).0);
    let steady_from = (last_motion + p.real("settle_s")).min(duration);
    let script = Arms7Dof { plan, shape, weights, next_weight: 0, motion_axis_from: steady_from };
    Ok((Setup { sim, stack, duration, steady_from }, Box::new(script)))
}

impl Script for Arms7Dof {
    fn tick(&mut self, t: f64, sim: &mut Sim, stack: &mut BallbotStack) -> Result<(), ScenarioError> {
        while let Some(&(at, mass)) = self.weights.get(self.next_weight) {
            if t < at {
                break;
            }
            sim.add_payload(
                Attachment::Forearms,
                Payload::solid_box(mass, [0.6, 0.3, 0.03], nalgebra::Vector3::zeros()),
            )?;
            self.next_weight += 1;
        }
        let (q, qd) = self.plan.sample(t);
        let r = stack.references_mut();
        r.arm_q = q;
        r.arm_qd = qd;
        Ok(())
    }

    fn finish(&self, rec: &Recorder, m: &mut Metrics) {
        let from = self.motion_axis_from;
        m.insert("ball_error_steady_x_m".into(), Metric::Number(metrics::max_abs_after(rec, "ball_err_x", from)));
        m.insert("ball_error_steady_y_m".into(), Metric::Number(metrics::max_abs_after(rec, "ball_err_y", from)));
        if self.shape == ArmShape::IncreasingPayload {
            let end = rec.channel("t").and_then(|t| t.last().copied()).unwrap_or(0.0);
            let final_mass = self.weights.last().map_or(0.0, |w| w.1);
            m.insert("mass_true_kg".into(), Metric::Number(final_mass));
            m.insert(
                "mass_estimate_kg".into(),
                Metric::Number(metrics::mean_between(rec, "payload_est_kg", end - 1.0, end)),
            );
            m.insert(
                "lean_steady_deg".into(),
                Metric::Number(metrics::mean_between(rec, "lean_x", end - 1.0, end).to_degrees()),
            );
        }
    }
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
