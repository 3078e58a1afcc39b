//! The joint-limit safety check (4.4.1) in the daemon on the simulator: an end-effector target
//! the arm can only chase into its joint limits, and a joint reference beyond a limit, leave
//! every arm joint inside its URDF limits by `HELD_OFF` for the whole run, and each approach is
//! a logged supervisor event; with the check switched off the same commands drive a joint past
//! its limit (the ablation that shows the check does it).

use ballbot::config::Config;
use ballbot::daemon::core::{Core, EeTarget, TickInputs};
use ballbot::daemon::sim_core;
use ballbot::supervisor::{EventKind, Mode, Request};
use ballbot_arms::Arm;
use ballbot_model::ballbot::NB;
use ballbot_sim::SimTransport;

/// How far inside its hard limit every joint stays with the check on (rad). The check cuts a
/// joint's outward drive wholly halfway into its 0.1 rad zone, where a joint driven into it
/// comes to rest 0.05 rad inside its limit; the approach overshoots that by up to 8 mrad.
const HELD_OFF: f64 = 0.04;

struct Run {
    /// Smallest distance of any arm joint inside its hard limits over the run (rad; negative:
    /// past a limit), and which joint.
    closest: f64,
    joint: usize,
    /// Joint-limit events logged (arm, joint).
    events: Vec<(Arm, u8)>,
}

fn core(safety_check: bool) -> Core<SimTransport> {
    let mut config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    config.control.safety_check = safety_check;
    sim_core(&config).unwrap_or_else(|e| panic!("{e}"))
}

/// Balance for 3 s, then `command` once, then `seconds` more, measuring the true joints.
fn run(safety_check: bool, seconds: f64, command: impl FnOnce(&mut Core<SimTransport>) -> TickInputs) -> Run {
    let mut core = core(safety_check);
    let mut out = Run { closest: f64::INFINITY, joint: 0, events: Vec::new() };
    let model = core.transport().sim().plant().model().clone();
    let ticks = (3.0 / 0.002) as usize;
    let mut command = Some(command);
    for k in 0..ticks + (seconds / 0.002) as usize {
        let inputs = match k {
            0 => TickInputs { request: Some(Request::Balance), ..TickInputs::default() },
            k if k == ticks => command.take().map(|c| c(&mut core)).unwrap_or_default(),
            _ => TickInputs::default(),
        };
        let r = core.tick(&inputs).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.input_result, None, "tick {k}");
        assert!(k < ticks || r.mode == Mode::Balancing, "tick {k}: {:?}", r.mode);
        for e in r.events.iter().flatten() {
            if let EventKind::JointLimit { arm, joint } = e.kind {
                out.events.push((arm, joint));
            }
        }
        let q = &core.transport().sim().state().q;
        for (i, j) in model.joints().iter().enumerate().skip(NB) {
            let inside = (q[i] - j.lower).min(j.upper - q[i]);
            if inside < out.closest {
                (out.closest, out.joint) = (inside, i - NB);
            }
        }
    }
    out
}

/// The right hand 0.12 m in front of its shoulder, 0.05 m below: inside the reach sphere, but
/// only an elbow and a wrist folded past their limits would put the hand there.
fn ee_near_the_shoulder(core: &mut Core<SimTransport>) -> TickInputs {
    let arms = core.stack().task_space().unwrap_or_else(|| panic!("no task-space arms"));
    let model = core.stack().model();
    let mut data = ballbot_model::Data::new(model);
    let q = &core.transport().sim().state().q;
    model.forward_kinematics(&mut data, &q.as_slice()[..model.nv()]).unwrap_or_else(|e| panic!("{e}"));
    let shoulder = model.frame("right_link2").unwrap_or_else(|e| panic!("{e}"));
    let s = data.frame_placement(shoulder).map(|p| p.trans).unwrap_or_else(|| panic!("shoulder"));
    let hand = arms.hand_pose(Arm::Right).orientation.coords;
    TickInputs {
        ee: Some(EeTarget {
            hand: Arm::Right,
            position: [s.x + 0.12, s.y, s.z - 0.05],
            orientation: [hand.x, hand.y, hand.z, hand.w],
            duration: 1.5,
        }),
        ..TickInputs::default()
    }
}

/// The left elbow (J4) referenced 0.5 rad beyond its lower limit (-30 deg).
fn elbow_beyond_its_limit(core: &mut Core<SimTransport>) -> TickInputs {
    let lower = core.transport().sim().plant().model().joints()[NB + 3].lower;
    core.stack_mut().references_mut().arm_q[3] = lower - 0.5;
    TickInputs::default()
}

/// Held at its soft limit a joint crosses in and out; each joint's one approach is one event.
fn one_event_per_approach(events: &[(Arm, u8)]) {
    for (i, e) in events.iter().enumerate() {
        assert!(!events[..i].contains(e), "{e:?} raised twice: {events:?}");
    }
}

fn report(name: &str, on: &Run, off: &Run) {
    println!(
        "{name}: with the check the closest joint (arm joint {}) stays {:.4} rad inside its limits, {} events {:?}; \
         without it arm joint {} reaches {:.4} rad",
        on.joint,
        on.closest,
        on.events.len(),
        on.events,
        off.joint,
        off.closest
    );
}

#[test]
fn an_end_effector_target_into_the_joint_limits_is_held_off_them() {
    let on = run(true, 4.0, ee_near_the_shoulder);
    let off = run(false, 4.0, ee_near_the_shoulder);
    report("ee target at the shoulder", &on, &off);
    assert!(on.closest >= HELD_OFF, "arm joint {} came within {} rad of its limit", on.joint, on.closest);
    assert!(on.events.iter().any(|(arm, _)| *arm == Arm::Right), "no joint-limit event: {:?}", on.events);
    assert!(on.events.iter().all(|(arm, _)| *arm == Arm::Right), "an event of the idle arm: {:?}", on.events);
    one_event_per_approach(&on.events);
    assert!(off.closest < 0.0, "without the check arm joint {} stayed {} rad inside", off.joint, off.closest);
    assert!(off.events.is_empty());
}

#[test]
fn a_joint_reference_beyond_its_limit_is_held_off_it() {
    let on = run(true, 3.0, elbow_beyond_its_limit);
    let off = run(false, 3.0, elbow_beyond_its_limit);
    report("elbow reference 0.5 rad past its limit", &on, &off);
    assert!(on.closest >= HELD_OFF, "arm joint {} came within {} rad of its limit", on.joint, on.closest);
    assert_eq!(on.events, [(Arm::Left, 4)], "one event, for left_j4");
    assert!(off.closest < 0.0 && off.joint == 3, "without the check: arm joint {} at {}", off.joint, off.closest);
}
