//! Scenario metrics for the scenario tests: run a scenario with overrides and read its metrics.

use ballbot::scenario::{run, Metric, Metrics, RunOptions};

/// Run scenario `name` with `key=value` overrides (noise on, seed 0) and return its metrics.
pub fn metrics(name: &str, overrides: &[&str]) -> Metrics {
    let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    match run(name, &o, &RunOptions::default()) {
        Ok(out) => out.metrics,
        Err(e) => panic!("{name}: {e}"),
    }
}

/// A numeric metric; panics naming the key if it is missing or not a number.
pub fn num(m: &Metrics, key: &str) -> f64 {
    match m.get(key) {
        Some(Metric::Number(x)) => *x,
        other => panic!("metric {key}: {other:?}"),
    }
}

/// Whether the robot fell.
pub fn fell(m: &Metrics) -> bool {
    matches!(m.get("fell"), Some(Metric::Flag(true)))
}
