//! Fuzzing the config loader (issue 16, item 10): the embedded default `deploy/ballbotd.toml`
//! (on the simulator, and on UDP with its 15 boards), mutated line by line (deleted,
//! duplicated, swapped, values replaced by random numbers, strings, huge, negative and
//! NaN-like values, random bytes), never panics the loader; it is either a typed error that
//! names what is wrong, or a config that keeps every safety range `validate` documents.
//! Fixed seed; `PROPTEST_CASES=N` for a longer run.

use ballbot::config::{Config, ConfigError, TransportKind, DEFAULT_TOML};
use ballbot_testkit::toml_mutation::{apply, edits};
use proptest::prelude::*;
use proptest::strategy::ValueTree;
use proptest::test_runner::{RngSeed, TestRunner};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES").ok().and_then(|c| c.parse().ok()).unwrap_or(cases),
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(0x5eed_c0f1),
        ..ProptestConfig::default()
    }
}

/// Strings of the config's vocabulary, as TOML text.
const WORDS: &[&str] = &[
    "\"\"",
    "\"sim\"",
    "\"udp\"",
    "\"7dof\"",
    "\"2dof\"",
    "\"wb-base\"",
    "\"wb-moon\"",
    "\"ballbot\"",
    "\"a b\"",
    "\"127.0.0.1:0\"",
    "\"0.0.0.0:47000\"",
    "\"127.0.0.1:47000\"",
    "\"127.0.0.1:47100\"",
    "\"127.0.0.1:47114\"",
    "\"[::1]:47100\"",
    "\"nan\"",
    "\"base\"",
    "\"left_arm\"",
    "\"right_arm\"",
    "\"left_j1\"",
    "\"left_j3\"",
    "\"right_j7\"",
    "\"right_j8\"",
];

/// The default, on the simulator or on UDP (where the board layout is validated too).
fn base(udp: bool) -> String {
    if udp {
        DEFAULT_TOML.replace("kind = \"sim\"", "kind = \"udp\"")
    } else {
        DEFAULT_TOML.to_owned()
    }
}

/// The safety ranges of `validate` (src/config.rs), on an accepted config.
fn check_accepted(c: &Config) -> Result<(), TestCaseError> {
    let s = &c.supervisor;
    prop_assert!((1..=50).contains(&s.max_lost_frames), "max_lost_frames {}", s.max_lost_frames);
    prop_assert!(
        0.0 < s.lean_limit_deg && s.lean_limit_deg < s.estop_lean_deg && s.estop_lean_deg < s.imu_lean_range_deg,
        "lean limit {} < e-stop {} < IMU range {}",
        s.lean_limit_deg,
        s.estop_lean_deg,
        s.imu_lean_range_deg
    );
    prop_assert!(s.imu_lean_range_deg < 90.0);
    prop_assert!(s.imu_rate_range.is_finite() && s.imu_rate_range > 0.0);
    prop_assert!((2..=250).contains(&s.imu_stuck_ticks) && (1..=250).contains(&s.saturation_ticks));
    prop_assert!((1..=500).contains(&s.overrun_streak) && (1..=10).contains(&s.mpc_fault_streak));
    prop_assert!((5.0..=1000.0).contains(&s.stall_ms), "stall_ms {}", s.stall_ms);
    prop_assert!((0.0..=60.0).contains(&s.hold_s) && (0.0..=60.0).contains(&s.transition_s));
    prop_assert!((10.0..=10_000.0).contains(&c.control.rate_hz), "rate_hz {}", c.control.rate_hz);
    prop_assert!((1..=100).contains(&c.control.arm_divider));
    prop_assert!(c.realtime.priority <= 99);
    let u = &c.transport.udp;
    prop_assert!(0.0 < u.assembly_ms && u.assembly_ms <= u.timeout_ms && u.timeout_ms <= 1000.0);
    prop_assert!(u.bind.port() != 0 && !u.bind.ip().is_unspecified());
    prop_assert!(["7dof", "2dof"].contains(&c.sim.variant.as_str()));
    if c.transport.kind == TransportKind::Udp {
        let layout = c.udp_layout().map_err(|e| TestCaseError::fail(format!("accepted, but its layout: {e}")))?;
        prop_assert!((1..=16).contains(&layout.len()));
        prop_assert!(layout.iter().all(|d| d.id < 16 && d.address != u.bind && d.address.port() != 0));
    }
    Ok(())
}

/// A refusal names what is wrong: the key it names is in the text.
fn check_refused(e: &ConfigError, text: &str) -> Result<(), TestCaseError> {
    let named = match e {
        ConfigError::Invalid { key, .. } => key.rsplit('.').next().unwrap_or(key),
        ConfigError::Driver { key, .. } => key,
        ConfigError::Unowned { .. } => "drivers",
        ConfigError::Parse(m) => {
            prop_assert!(!m.is_empty());
            return Ok(());
        }
        ConfigError::Read { .. } => return Err(TestCaseError::fail("a read error from text")),
        ConfigError::Key(_) => return Err(TestCaseError::fail("a key file read from text")),
        ConfigError::Override { .. } => return Err(TestCaseError::fail("an override from text")),
        ConfigError::Layer { .. } => return Err(TestCaseError::fail("a config file's layer from text")),
    };
    prop_assert!(text.contains(named), "{} names `{}`, which the text does not have", e, named);
    Ok(())
}

proptest! {
    #![proptest_config(config(10_000))]

    #[test]
    fn mutated_configs_are_a_typed_error_or_keep_the_safety_ranges(
        udp in any::<bool>(),
        edits in edits(WORDS),
    ) {
        let text = apply(&base(udp), &edits);
        match Config::from_toml(&text) {
            Ok(c) => check_accepted(&c)?,
            Err(e) => check_refused(&e, &text)?,
        }
    }
}

/// The mutator is not vacuous: it reaches every kind of refusal of the deep validation, and
/// leaves configs that are accepted with a value changed.
#[test]
fn the_mutator_reaches_the_validation_and_accepted_changes() {
    let mut runner = TestRunner::new(config(0));
    let strategy = (any::<bool>(), edits(WORDS));
    let (mut parse, mut invalid, mut driver, mut changed) = (0, 0, 0, 0);
    let n = 3000;
    for _ in 0..n {
        let (udp, edits) = strategy.new_tree(&mut runner).unwrap_or_else(|e| panic!("{e}")).current();
        let text = apply(&base(udp), &edits);
        match Config::from_toml(&text) {
            Ok(c) if Config::from_toml(&base(udp)).as_ref().ok() != Some(&c) => changed += 1,
            Ok(_) => {}
            Err(ConfigError::Parse(_)) => parse += 1,
            Err(ConfigError::Invalid { .. }) => invalid += 1,
            Err(ConfigError::Driver { .. } | ConfigError::Unowned { .. }) => driver += 1,
            Err(e) => panic!("{e}"),
        }
    }
    println!("{n} mutated configs: {parse} parse errors, {invalid} invalid values, {driver} bad layouts, {changed} accepted changed");
    assert!(
        parse > n / 10 && invalid > n / 20 && driver > 20 && changed > n / 20,
        "{parse} {invalid} {driver} {changed}"
    );
}
