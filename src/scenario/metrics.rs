//! The metrics every scenario reports (JSON on stdout), computed from the recorded series.

use std::collections::BTreeMap;

use serde::Serialize;

use super::record::Recorder;

/// One metric value.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Metric {
    Number(f64),
    Flag(bool),
}

pub type Metrics = BTreeMap<String, Metric>;

/// Ball error, lean and fall metrics of a run. `steady_from` is the time after which the
/// error counts as steady state; the transient maximum is over the whole run.
pub fn standard(rec: &Recorder, fell: bool, steady_from: f64) -> Metrics {
    let mut m = Metrics::new();
    let t = rec.channel("t").unwrap_or(&[]);
    let ex = rec.channel("ball_err_x").unwrap_or(&[]);
    let ey = rec.channel("ball_err_y").unwrap_or(&[]);
    let tilt = rec.channel("tilt").unwrap_or(&[]);
    let err = |i: usize| ex.get(i).copied().unwrap_or(0.0).hypot(ey.get(i).copied().unwrap_or(0.0));
    let n = t.len();
    let max_err = (0..n).map(err).fold(0.0, f64::max);
    let steady = (0..n).filter(|&i| t[i] >= steady_from).map(err).fold(0.0, f64::max);
    let lean_max = tilt.iter().copied().fold(0.0, f64::max);
    let cx = rec.channel("com_lean_x").unwrap_or(&[]);
    let cy = rec.channel("com_lean_y").unwrap_or(&[]);
    let com_lean_max = cx.iter().zip(cy).map(|(x, y)| ballbot_model::ballbot::tilt(*x, *y)).fold(0.0, f64::max);
    m.insert("fell".into(), Metric::Flag(fell));
    m.insert("duration_s".into(), Metric::Number(t.last().copied().unwrap_or(0.0)));
    m.insert("ball_error_max_m".into(), Metric::Number(max_err));
    m.insert("ball_error_steady_m".into(), Metric::Number(steady));
    // Per axis, as the thesis's +- bounds are.
    m.insert("ball_error_max_x_m".into(), Metric::Number(ex.iter().fold(0.0, |a, e| a.max(e.abs()))));
    m.insert("ball_error_max_y_m".into(), Metric::Number(ey.iter().fold(0.0, |a, e| a.max(e.abs()))));
    m.insert("lean_max_deg".into(), Metric::Number(lean_max.to_degrees()));
    // The largest lean that balance needs for the arm and payload configuration (phi_m).
    m.insert("com_lean_max_deg".into(), Metric::Number(com_lean_max.to_degrees()));
    m.insert("lean_final_deg".into(), Metric::Number(tilt.last().copied().unwrap_or(0.0).to_degrees()));
    m
}

/// Largest absolute value of a channel over `t >= from`.
pub fn max_abs_after(rec: &Recorder, name: &str, from: f64) -> f64 {
    let (Some(t), Some(c)) = (rec.channel("t"), rec.channel(name)) else { return f64::NAN };
    t.iter().zip(c).filter(|(t, _)| **t >= from).map(|(_, v)| v.abs()).fold(0.0, f64::max)
}

/// Largest norm of the two channels `x`, `y` taken together over `t >= from`.
pub fn max_norm_after(rec: &Recorder, x: &str, y: &str, from: f64) -> f64 {
    let (Some(t), Some(x), Some(y)) = (rec.channel("t"), rec.channel(x), rec.channel(y)) else { return f64::NAN };
    t.iter().zip(x.iter().zip(y)).filter(|(t, _)| **t >= from).map(|(_, (x, y))| x.hypot(*y)).fold(0.0, f64::max)
}

/// Mean of a channel over `from <= t <= to`.
pub fn mean_between(rec: &Recorder, name: &str, from: f64, to: f64) -> f64 {
    let (Some(t), Some(c)) = (rec.channel("t"), rec.channel(name)) else { return f64::NAN };
    let sel: Vec<f64> = t.iter().zip(c).filter(|(t, _)| **t >= from && **t <= to).map(|(_, v)| *v).collect();
    if sel.is_empty() {
        f64::NAN
    } else {
        sel.iter().sum::<f64>() / sel.len() as f64
    }
}
