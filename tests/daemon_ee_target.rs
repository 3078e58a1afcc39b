//! End-effector targets through the daemon's core (the operator command of `ballbot/command`):
//! refused with the field's reason before balancing and on bad values, accepted while
//! balancing, the hand converges on the simulator, and a re-target re-plans from the current
//! reference without a step.

use ballbot::config::Config;
use ballbot::daemon::core::{CommandError, Core, EeTarget, Record, TickInputs};
use ballbot::daemon::sim_core;
use ballbot::supervisor::{Mode, Request};
use ballbot_arms::Arm;
use ballbot_model::ballbot::MAX_ARM;
use ballbot_sim::SimTransport;

const PERIOD: f64 = 0.002;

/// The orientation `q` (x, y, z, w) turned `angle` about the world z axis.
fn turned(q: [f64; 4], angle: f64) -> [f64; 4] {
    let from = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
    let r = (nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), angle) * from).into_inner();
    [r.i, r.j, r.k, r.w]
}

fn ee(position: [f64; 3], orientation: [f64; 4], duration: f64) -> TickInputs {
    TickInputs { ee: Some(EeTarget { hand: Arm::Right, position, orientation, duration }), ..TickInputs::default() }
}

fn step(core: &mut Core<SimTransport>, inputs: &TickInputs) -> Record {
    core.tick(inputs).unwrap_or_else(|e| panic!("{e}"))
}

/// The right hand's reference position at `t`.
fn reference(core: &Core<SimTransport>, t: f64) -> [f64; 7] {
    let p = core
        .stack()
        .task_space()
        .and_then(|a| a.reference(Arm::Right, t))
        .map(|s| s.pose.position)
        .unwrap_or_else(|| panic!("no reference"));
    [p.x, p.y, p.z, 0.0, 0.0, 0.0, 0.0]
}

fn distance(a: &[f64; 7], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn ee_targets_are_validated_reached_and_re_planned_without_a_jump() {
    let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    let mut core = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
    let mut tick = |inputs: &TickInputs| -> Record { step(&mut core, inputs) };
    let first = tick(&TickInputs::default());
    let hand0 = first.hands[1];
    let q0 = [hand0[3], hand0[4], hand0[5], hand0[6]];
    // On legs: refused, whatever the values.
    let r = tick(&ee([hand0[0], hand0[1], hand0[2]], q0, 2.0));
    assert_eq!(r.input_result, Some(CommandError::NotBalancing));
    assert_eq!(r.task_mode, [false, false]);
    tick(&TickInputs { request: Some(Request::Balance), ..TickInputs::default() });
    // The right elbow bent, out of the straight, singular hanging pose from which the task law
    // would fold it backward into its -30 deg limit, where the safety check holds it.
    core.stack_mut().references_mut().arm_q[MAX_ARM / 2 + 3] = 1.2;
    let mut tick = |inputs: &TickInputs| -> Record { step(&mut core, inputs) };
    let mut last = tick(&TickInputs::default());
    for _ in 0..1500 {
        last = tick(&TickInputs::default());
    }
    assert_eq!(last.mode, Mode::Balancing);
    let hand = last.hands[1];
    let q = [hand[3], hand[4], hand[5], hand[6]];
    // Bad values, each refused with the field named, the arm left in joint control.
    let far = [hand[0] + 2.0, hand[1], hand[2]];
    let cases = [
        (ee([f64::NAN, 0.0, 0.0], q, 2.0), CommandError::EeNonFinite { field: "position" }),
        (ee([hand[0], hand[1], hand[2]], [0.0, 0.0, 0.0, 0.9], 2.0), CommandError::NonUnitQuaternion),
        (ee([hand[0], hand[1], hand[2]], q, 0.0), CommandError::BadDuration),
        (ee([hand[0], hand[1], hand[2]], q, 31.0), CommandError::BadDuration),
        (ee(far, q, 2.0), CommandError::OutOfReach { hand: "right" }),
        // 0.18 m in a microsecond (it would command 86 N m); a 1 rad turn in 0.3 s (6 rad/s).
        (
            ee([hand[0] + 0.15, hand[1], hand[2] + 0.10], q, 1e-6),
            CommandError::EeTooFast { hand: "right", quantity: "speed" },
        ),
        (
            ee([hand[0], hand[1], hand[2]], turned(q, 1.0), 0.3),
            CommandError::EeTooFast { hand: "right", quantity: "rate" },
        ),
    ];
    for (inputs, expected) in &cases {
        let r = tick(inputs);
        assert_eq!(r.input_result, Some(*expected));
        assert!(expected.to_string().contains("ee."), "{expected}");
        assert_eq!(r.task_mode, [false, false]);
    }
    // Forward 0.15 m and up 0.10 m in 2 s, the orientation kept.
    let goal = [hand[0] + 0.15, hand[1], hand[2] + 0.10];
    let r = step(&mut core, &ee(goal, q, 2.0));
    assert_eq!(r.input_result, None);
    assert_eq!(r.task_mode, [false, true]);
    // The move starts at the measured hand (the switch to task space holds it).
    let start = reference(&core, r.t);
    assert!(
        distance(&start, &[hand[0], hand[1], hand[2]]) < 0.01,
        "reference starts {} m off the hand",
        distance(&start, &[hand[0], hand[1], hand[2]])
    );
    let mut worst_tracking = 0.0f64;
    let mut worst_ref_step = 0.0f64;
    let mut previous_ref = start;
    let mut errors = Vec::new();
    for k in 0..2500 {
        // Half-way through, a new target: the move re-plans from where the reference is.
        let inputs =
            if k == 500 { ee([hand[0] + 0.10, hand[1] - 0.05, hand[2] + 0.15], q, 2.0) } else { TickInputs::default() };
        let r = step(&mut core, &inputs);
        assert_eq!(r.input_result, None);
        assert_eq!(r.mode, Mode::Balancing, "tick {k}");
        let rf = reference(&core, r.t);
        worst_tracking = worst_tracking.max(distance(&r.hands[1], &[rf[0], rf[1], rf[2]]));
        worst_ref_step = worst_ref_step.max(distance(&rf, &[previous_ref[0], previous_ref[1], previous_ref[2]]));
        previous_ref = rf;
        errors.push(r.hands[1]);
    }
    let goal = [hand[0] + 0.10, hand[1] - 0.05, hand[2] + 0.15];
    let final_error = errors.iter().rev().take(250).map(|h| distance(h, &goal)).fold(0.0, f64::max);
    println!("hand: final error {final_error:.4} m over the last 0.5 s, tracking error up to {worst_tracking:.4} m, largest step of the reference {worst_ref_step:.5} m a tick");
    // A move at the Table 5.1 gains settles to a few centimetres (5.4.2.1 measured 2.5 cm).
    assert!(final_error < 0.03, "hand {final_error} m from the target");
    // No transient on the switch from the joint controller: the hand stays near its reference.
    assert!(worst_tracking < 0.03, "the hand strayed {worst_tracking} m from its reference");
    // The reference moves at most 0.3 m/s: no step on the switch or the re-target.
    assert!(worst_ref_step < 0.3 * PERIOD, "the reference stepped {worst_ref_step} m in one tick");
}

#[test]
fn a_log_with_end_effector_targets_replays_bit_for_bit() {
    let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
    let mut core = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
    let dir = std::env::temp_dir().join(format!("ballbotd-ee-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("ee.mcap");
    let (mut sink, writer) = ballbot::daemon::log::start(
        ballbot::daemon::log::Outputs::file(&path),
        ballbot::config::DEFAULT_TOML,
        64,
        4096,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let mut hand = [0.0; 7];
    for k in 0..2500u64 {
        let inputs = match k {
            0 => TickInputs { request: Some(Request::Balance), ..TickInputs::default() },
            1500 => ee([hand[0] + 0.1, hand[1], hand[2] + 0.1], [hand[3], hand[4], hand[5], hand[6]], 1.0),
            1600 => ee([hand[0], hand[1], hand[2]], [0.0, 0.0, 0.0, 3.0], 1.0),
            _ => TickInputs::default(),
        };
        let r = step(&mut core, &inputs);
        if k == 1500 {
            assert_eq!(r.input_result, None);
        }
        hand = r.hands[1];
        while !sink.push(&r) {
            std::thread::sleep(std::time::Duration::from_micros(100));
        }
    }
    writer.finish(sink).unwrap_or_else(|e| panic!("{e}"));
    let r = ballbot::daemon::replay::replay(&path, Default::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(r.ticks, 2500);
    assert_eq!((r.differing, r.mode_differences), (0, 0), "{r:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
