//! The replay reader on mutated daemon logs (issue 16, item 10): bit flips, zeroed spans and
//! cuts of a real log never panic the replay; a damaged log is refused unless gaps are
//! allowed, and then what it replays is true: every replayed command equals the logged one
//! bit for bit, and every tick is replayed, missing or after the first gap.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ballbot::config::Config;
use ballbot::daemon::core::TickInputs;
use ballbot::daemon::replay::{replay, ReplayError, ReplayOptions};
use ballbot::daemon::sim_core;
use ballbot::supervisor::Request;
use proptest::prelude::*;

const TICKS: u64 = 800;

fn dir() -> PathBuf {
    std::env::temp_dir().join(format!("ballbot-replay-fuzz-{}", std::process::id()))
}

/// One balancing run's log, small chunks so that damage costs a few ticks, made once.
fn original() -> &'static [u8] {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| {
        let config = Config::embedded().unwrap_or_else(|e| panic!("{e}"));
        let mut core = sim_core(&config).unwrap_or_else(|e| panic!("{e}"));
        let _ = std::fs::create_dir_all(dir());
        let path = dir().join("original.mcap");
        let _ = std::fs::remove_file(&path);
        let (mut sink, writer) = ballbot::daemon::log::start(
            ballbot::daemon::log::Outputs::file(&path),
            ballbot::config::DEFAULT_TOML,
            8,
            4096,
        )
        .unwrap_or_else(|e| panic!("{e}"));
        for k in 0..TICKS {
            let request = (k == 0).then_some(Request::Balance);
            let r = core.tick(&TickInputs { request, ..TickInputs::default() }).unwrap_or_else(|e| panic!("{e}"));
            while !sink.push(&r) {
                std::thread::sleep(std::time::Duration::from_micros(100));
            }
        }
        writer.finish(sink).unwrap_or_else(|e| panic!("{e}"));
        std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"))
    })
}

fn write_case(bytes: &[u8], case: u64) -> PathBuf {
    let path = dir().join(format!("case-{case}.mcap"));
    std::fs::write(&path, bytes).unwrap_or_else(|e| panic!("{e}"));
    path
}

fn remove(path: &Path) {
    let _ = std::fs::remove_file(path);
}

#[test]
fn the_unmutated_log_replays_whole() {
    let path = write_case(original(), u64::MAX);
    let r = replay(&path, ReplayOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    remove(&path);
    assert_eq!((r.ticks, r.logged_ticks, r.differing, r.mode_differences), (TICKS, TICKS, 0, 0), "{r:?}");
    assert!(r.problems.is_empty() && r.missing.is_empty());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 150, failure_persistence: None, rng_seed: proptest::test_runner::RngSeed::Fixed(16), ..ProptestConfig::default() })]

    #[test]
    fn a_mutated_log_never_panics_the_replay_and_what_it_replays_is_true(
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 0u8..8), 0..8),
        zero in proptest::option::of((any::<prop::sample::Index>(), 1usize..3000)),
        cut in proptest::option::of(any::<prop::sample::Index>()),
        case in any::<u64>(),
    ) {
        let mut bytes = original().to_vec();
        for (at, bit) in &flips {
            let i = at.index(bytes.len());
            if let Some(b) = bytes.get_mut(i) {
                *b ^= 1 << bit;
            }
        }
        if let Some((at, len)) = zero {
            let from = at.index(bytes.len());
            for b in bytes.iter_mut().skip(from).take(len) {
                *b = 0;
            }
        }
        if let Some(at) = cut {
            let n = at.index(bytes.len());
            bytes.truncate(n);
        }
        let path = write_case(&bytes, case);
        let strict = replay(&path, ReplayOptions::default());
        let lenient = replay(&path, ReplayOptions { allow_gaps: true });
        remove(&path);
        if let Ok(r) = &strict {
            // Accepted whole: the mutation touched nothing a tick depends on.
            prop_assert!(r.problems.is_empty() && r.ticks == TICKS, "{r:?}");
            prop_assert_eq!((r.differing, r.mode_differences), (0, 0));
        }
        match lenient {
            Ok(r) => {
                prop_assert_eq!((r.differing, r.mode_differences), (0, 0), "{:?}", r);
                let missing: u64 = r.missing.iter().map(|(a, b)| b - a + 1).sum();
                prop_assert_eq!(r.ticks + missing + r.after_gap, r.logged_ticks, "{:?}", r);
                prop_assert!(r.ticks <= TICKS);
                prop_assert!(strict.is_ok() || !r.problems.is_empty(), "a refused log reports its problems");
            }
            // The /config message (or the file itself) lost: nothing to replay, said so.
            Err(e) => prop_assert!(
                matches!(e, ReplayError::Format { .. } | ReplayError::Config(_)),
                "{e}"
            ),
        }
    }
}
