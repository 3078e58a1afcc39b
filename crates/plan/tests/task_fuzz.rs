//! Fuzzing the task loader of `ballbot plan` (issue 16, item 10): task TOML mutated line by
//! line (deleted, duplicated, swapped, values replaced by random, huge, negative and NaN-like
//! numbers, arrays of any length, random bytes) never panics the reading, the validation or the
//! planner's set-up; a task accepted keeps its bounds: 1..=MAX_PLAN_HORIZON knots, two finite
//! non-negative payloads, finite numbers, an initial state of the model's size. Fixed seed;
//! `PROPTEST_CASES=N` for a longer run.

use ballbot_model::Model;
use ballbot_plan::{Planner, Task, MAX_PLAN_HORIZON};
use ballbot_testkit::toml_mutation::{apply, edits};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::{RngSeed, TestRunner};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(cases),
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(0x5eed_7a5c),
        ..ProptestConfig::default()
    }
}

/// Every key of a task file: a right-hand reach (6.4.2) and a base move from a given state.
const TASKS: [&str; 2] = [
    r#"horizon = 40
dt = 0.1
payload_kg = [5.0, 5.0]
terminal_momentum = true
[weights]
ee_position = [[0.0, 0.0, 0.0], [100.0, 100.0, 100.0]]
ee_orientation = [[0.0, 0.0, 0.0], [10.0, 10.0, 10.0]]
base = [0.0, 0.0]
com = [1.0, 1.0]
momentum_rate = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
acceleration_base = 1.0
acceleration_left_arm = 1.0
acceleration_right_arm = 1.0
posture = [0.0, 0.0]
heading = 0.0
[targets.ee_right]
position = [0.9, -0.3, 1.2]
orientation_rpy = [0.0, -1.2, 0.0]
[limits]
lean_rad = 0.15
ball_acceleration = 2.0
lean_acceleration = 4.0
yaw_acceleration = 4.0
arm_acceleration = 8.0
velocity_fraction = 0.8
acceleration_hard = true
"#,
    r#"horizon = 30
dt = 0.1
payload_kg = [0.0, 2.5]
q0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
v0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
[weights]
base = [100.0, 100.0]
heading = 1.0
[targets]
base = [0.5, 0.3]
"#,
];

/// A task file has no string values: strings stand in for numbers and arrays.
const WORDS: &[&str] = &["\"\"", "\"1.0\"", "\"nan\"", "\"left\""];

fn model() -> Model {
    Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/../../robots/cmu_ballbot_7dof.urdf"))
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Read, validate and set up a planner: the path of `ballbot plan` up to its solve. Whether
/// the task was accepted.
fn load(text: &str, model: &Model) -> Result<bool, TestCaseError> {
    let Ok(task) = Task::from_toml(text) else { return Ok(false) };
    if task.validate(model).is_err() {
        return Ok(false);
    }
    prop_assert!((1..=MAX_PLAN_HORIZON).contains(&task.horizon), "horizon {}", task.horizon);
    prop_assert!(task.dt > 0.0 && task.dt <= 1.0, "dt {}", task.dt);
    prop_assert!(task.payload_kg.iter().all(|m| m.is_finite() && *m >= 0.0), "payloads {:?}", task.payload_kg);
    for x in [&task.q0, &task.v0].into_iter().flatten() {
        prop_assert!(x.len() == model.nv() && x.iter().all(|v| v.is_finite()), "{:?}", x);
    }
    let l = &task.limits;
    prop_assert!(l.lean_rad > 0.0 && l.velocity_fraction > 0.0 && l.velocity_fraction <= 1.0);
    let planner = Planner::new(model, &task);
    prop_assert!(planner.is_ok(), "valid, but the planner refused it: {:?}", planner.err());
    Ok(true)
}

proptest! {
    #![proptest_config(config(2_000))]

    #[test]
    fn mutated_tasks_never_panic_and_an_accepted_one_keeps_its_bounds(
        which in 0..TASKS.len(),
        edits in edits(WORDS),
    ) {
        let model = model();
        load(&apply(TASKS[which], &edits), &model)?;
    }

    #[test]
    fn a_task_takes_exactly_two_payloads(
        which in 0..TASKS.len(),
        payloads in prop::collection::vec(0.0f64..20.0, 0..6),
    ) {
        let list: Vec<String> = payloads.iter().map(|m| format!("{m:?}")).collect();
        let line = format!("payload_kg = [{}]", list.join(", "));
        let text = TASKS[which].lines().map(|l| if l.starts_with("payload_kg") { line.as_str() } else { l }).collect::<Vec<_>>().join("\n");
        let read = Task::from_toml(&text);
        prop_assert_eq!(read.is_ok(), payloads.len() == 2, "{}: {:?}", line, read.err());
        if let Ok(task) = read {
            prop_assert_eq!(task.payload_kg.to_vec(), payloads);
            prop_assert!(load(&text, &model())?, "two payloads in 0..20 kg are a valid task");
        }
    }
}

/// The mutator is not vacuous: it leaves tasks that are read but refused by the validation,
/// and tasks that are accepted with a value changed.
#[test]
fn the_mutator_reaches_the_validation_and_accepted_changes() {
    let model = model();
    let mut runner = TestRunner::new(config(0));
    let strategy = (0..TASKS.len(), edits(WORDS));
    let (mut unread, mut refused, mut changed) = (0, 0, 0);
    let n = 1000;
    for _ in 0..n {
        let (which, edits) = strategy.new_tree(&mut runner).unwrap_or_else(|e| panic!("{e}")).current();
        match Task::from_toml(&apply(TASKS[which], &edits)) {
            Err(_) => unread += 1,
            Ok(t) if t.validate(&model).is_err() => refused += 1,
            Ok(t) if Task::from_toml(TASKS[which]).as_ref().ok() != Some(&t) => changed += 1,
            Ok(_) => {}
        }
    }
    println!("{n} mutated tasks: {unread} unreadable, {refused} refused by the validation, {changed} accepted changed");
    assert!(unread > n / 10 && refused > n / 20 && changed > n / 20, "{unread} {refused} {changed}");
}
