//! `ballbot plan TASK.toml`: solve a whole-body plan (6.3.1) from a task file, print every SQP
//! iteration, and write the plan to MCAP (one message per knot) and a PNG of the centroidal
//! momentum (as Figs. 6.5 and 6.9), the end-effector paths and the ball and lean.

use std::io::Write;
use std::path::Path;

use ballbot_io::{LogClock, McapLog};
use ballbot_model::Model;
use ballbot_plan::{Plan, Planner, Task};
use ballbot_sim::Variant;

use crate::messages as msg;
use crate::scenario::plot::{plot, Panel};
use crate::scenario::Recorder;

/// Solve the task in `text` on the robot `variant`, printing progress to `err`.
pub fn solve(text: &str, variant: Variant, err: &mut dyn Write) -> Result<(Task, Plan), String> {
    let task = Task::from_toml(text).map_err(|e| e.to_string())?;
    let model = Model::from_urdf_str(variant.urdf()).map_err(|e| e.to_string())?;
    let mut planner = Planner::new(&model, &task).map_err(|e| e.to_string())?;
    let _ = writeln!(
        err,
        "{:>4} {:>12} {:>10} {:>10} {:>10} {:>7} {:>9} {:>4}",
        "it", "cost", "violation", "stationar", "compl", "step", "|d|", "qp"
    );
    let plan = planner
        .solve(None, &mut |it| {
            let _ = writeln!(
                err,
                "{:>4} {:>12.5e} {:>10.2e} {:>10.2e} {:>10.2e} {:>7.4} {:>9.2e} {:>4}",
                it.iteration,
                it.cost,
                it.violation,
                it.stationarity,
                it.complementarity,
                it.step,
                it.step_norm,
                it.qp_iterations
            );
        })
        .map_err(|e| e.to_string())?;
    Ok((task, plan))
}

/// The plan as an MCAP log: `/plan/knot` per knot, `/plan/report` once; times from the start
/// (the reproducible `SOURCE_DATE_EPOCH` if set, else the wall clock) at the plan's time.
pub fn write_mcap(plan: &Plan, path: &Path) -> Result<(), String> {
    let write = || -> Result<(), ballbot_io::LogError> {
        let clock = LogClock::reproducible();
        let mut log = McapLog::create(path)?;
        let knot = msg::channel::<msg::PlanKnot>(&mut log)?;
        let report = msg::channel::<msg::PlanReport>(&mut log)?;
        for k in &plan.knots {
            let m = msg::PlanKnot {
                t: k.t,
                q: &k.q,
                v: &k.v,
                a: &k.a,
                h: k.h,
                hdot: k.hdot,
                com: k.com,
                contact_force: k.contact_force,
                ee_left: k.ee[0],
                ee_right: k.ee[1],
            };
            msg::write(&mut log, knot, clock.at(k.t), &m)?;
        }
        let m = msg::PlanReport {
            iterations: plan.iterations,
            solve_s: plan.solve_s,
            cost: plan.cost,
            stationarity: plan.last.stationarity,
            violation: plan.last.violation,
        };
        msg::write(&mut log, report, clock.at(0.0), &m)?;
        log.finish()
    };
    write().map_err(|e| e.to_string())
}

/// The plan's knots as recorder channels.
pub fn series(plan: &Plan) -> Recorder {
    let names = [
        "t",
        "l_x",
        "l_y",
        "l_z",
        "k_x",
        "k_y",
        "k_z",
        "ee_left_x",
        "ee_left_y",
        "ee_left_z",
        "ee_right_x",
        "ee_right_y",
        "ee_right_z",
        "ball_x",
        "ball_y",
        "lean_x",
        "lean_y",
    ];
    let mut rec = Recorder::new(&names);
    for k in &plan.knots {
        let mut row = vec![k.t];
        row.extend_from_slice(&k.h);
        row.extend_from_slice(&k.ee[0]);
        row.extend_from_slice(&k.ee[1]);
        row.extend_from_slice(&[k.q[0], k.q[1], k.q[2].to_degrees(), k.q[3].to_degrees()]);
        rec.push(&row);
    }
    rec
}

/// PNG of the centroidal momentum (Figs. 6.5, 6.9), the end-effector paths (Fig. 6.8) and
/// the ball and lean (Fig. 6.10).
pub fn write_plot(plan: &Plan, title: &str, path: &Path) -> Result<(), String> {
    let rec = series(plan);
    let panels = [
        Panel {
            title: "linear momentum",
            y_label: "l (kg m/s)",
            series: vec![("l_x", "l x", 1.0), ("l_y", "l y", 1.0), ("l_z", "l z", 1.0)],
        },
        Panel {
            title: "angular momentum about the COM",
            y_label: "k (kg m^2/s)",
            series: vec![("k_x", "k x", 1.0), ("k_y", "k y", 1.0), ("k_z", "k z", 1.0)],
        },
        Panel {
            title: "end-effector positions",
            y_label: "position (m)",
            series: vec![
                ("ee_left_x", "left x", 1.0),
                ("ee_left_y", "left y", 1.0),
                ("ee_left_z", "left z", 1.0),
                ("ee_right_x", "right x", 1.0),
                ("ee_right_y", "right y", 1.0),
                ("ee_right_z", "right z", 1.0),
            ],
        },
        Panel {
            title: "ball (m) and lean (deg)",
            y_label: "",
            series: vec![
                ("ball_x", "ball x", 1.0),
                ("ball_y", "ball y", 1.0),
                ("lean_x", "lean x", 1.0),
                ("lean_y", "lean y", 1.0),
            ],
        },
    ];
    plot(&rec, title, &panels, path)
}

/// Run the subcommand; exit code as `super::run`.
pub fn run(
    task: &Path,
    variant: &str,
    mcap: Option<&Path>,
    png: Option<&Path>,
    json: bool,
    out: &mut dyn Write,
    err: &mut dyn Write,
) -> u8 {
    let Some(variant) = Variant::parse(variant) else {
        let _ = writeln!(err, "error: unknown variant `{variant}` (7dof or 2dof)");
        return super::EXIT_BAD_INPUT;
    };
    let text = match std::fs::read_to_string(task) {
        Ok(t) => t,
        Err(e) => {
            let _ = writeln!(err, "error: cannot read {}: {e}", task.display());
            return super::EXIT_BAD_INPUT;
        }
    };
    let (task, plan) = match solve(&text, variant, err) {
        Ok(x) => x,
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            return super::EXIT_BAD_INPUT;
        }
    };
    if let Some(path) = mcap {
        if let Err(e) = write_mcap(&plan, path) {
            let _ = writeln!(err, "error: {}: {e}", path.display());
            return super::EXIT_BAD_INPUT;
        }
    }
    if let Some(path) = png {
        if let Err(e) = write_plot(&plan, "whole-body plan", path) {
            let _ = writeln!(err, "error: {}: {e}", path.display());
            return super::EXIT_BAD_INPUT;
        }
    }
    let errors = plan.ee_error(&task);
    let summary = serde_json::json!({
        "iterations": plan.iterations,
        "solve_s": plan.solve_s,
        "cost": plan.cost,
        "stationarity": plan.last.stationarity,
        "violation": plan.last.violation,
        "knots": plan.knots.len(),
        "ee_error_left_m": if errors[0].is_finite() { serde_json::json!(errors[0]) } else { serde_json::Value::Null },
        "ee_error_right_m": if errors[1].is_finite() { serde_json::json!(errors[1]) } else { serde_json::Value::Null },
        "final_ball": [plan.knots.last().map(|k| k.q[0]).unwrap_or(0.0), plan.knots.last().map(|k| k.q[1]).unwrap_or(0.0)],
        "profile_s": {"derivatives": plan.profile.derivatives_s, "assembly": plan.profile.assembly_s, "qp": plan.profile.qp_s, "line_search": plan.profile.line_search_s},
    });
    let text = if json { summary.to_string() } else { serde_json::to_string_pretty(&summary).unwrap_or_default() };
    let _ = writeln!(out, "{text}");
    super::EXIT_OK
}

#[cfg(test)]
mod tests {
    use super::*;

    const TASK: &str = "horizon = 30\ndt = 0.1\n[weights]\nbase = [100.0, 100.0]\n[targets]\nbase = [0.3, 0.0]\n";

    #[test]
    fn plans_from_a_task_file_and_writes_mcap_and_png() {
        let dir = std::env::temp_dir().join(format!("ballbot-plan-cli-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let task = dir.join("task.toml");
        std::fs::write(&task, TASK).unwrap();
        let (mcap, png) = (dir.join("plan.mcap"), dir.join("plan.png"));
        let (mut out, mut err) = (Vec::new(), Vec::new());
        let code = run(&task, "7dof", Some(&mcap), Some(&png), true, &mut out, &mut err);
        assert_eq!(code, crate::cli::EXIT_OK, "{}", String::from_utf8_lossy(&err));
        let summary: serde_json::Value = serde_json::from_slice(&out).unwrap();
        assert!(summary["iterations"].as_u64().unwrap() >= 1);
        assert!((summary["final_ball"][0].as_f64().unwrap() - 0.3).abs() < 0.05);
        // One progress line per iteration after the header.
        let progress = String::from_utf8_lossy(&err);
        assert!(progress.lines().count() >= 2, "{progress}");
        assert!(std::fs::metadata(&mcap).unwrap().len() > 0 && std::fs::metadata(&png).unwrap().len() > 0);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn the_example_task_file_is_the_thesis_single_end_effector_experiment() {
        let text = include_str!("../../examples/plan-single-ee.toml");
        let task = Task::from_toml(text).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(task, ballbot_plan::experiments::Experiment::SingleEe.thesis_task(40));
    }

    #[test]
    fn a_bad_task_is_bad_input() {
        let dir = std::env::temp_dir().join(format!("ballbot-plan-cli-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let task = dir.join("task.toml");
        std::fs::write(&task, "horizon = 0\ndt = 0.1\n").unwrap();
        let (mut out, mut err) = (Vec::new(), Vec::new());
        assert_eq!(run(&task, "7dof", None, None, false, &mut out, &mut err), crate::cli::EXIT_BAD_INPUT);
        assert!(String::from_utf8_lossy(&err).contains("N = 0"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
