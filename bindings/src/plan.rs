//! `ballbot.plan(task)`: the whole-body trajectory optimisation of crates/plan (thesis 6.3.1)
//! from a task given as a dict or as TOML text, with numpy arrays out. A task the planner
//! rejects, or a solve that does not converge, raises `ballbot.PlanError` (a ValueError).

use ballbot_model::Model as RsModel;
use ballbot_plan::sqp::SqpSettings;
use ballbot_plan::{Planner, Task};
use ballbot_sim::Variant;
use nalgebra::DMatrix;
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::mat_out;
use crate::progress::Progress;

pyo3::create_exception!(
    ballbot,
    PlanError,
    pyo3::exceptions::PyValueError,
    "The planner rejected the task (zero horizon, NaN, negative or contradictory weights, an\n\
     unreachable target, a bad initial state) before solving, or the SQP solve did not\n\
     converge. The message is the Rust planner's error text and names what was wrong."
);

fn plan_err(e: impl std::fmt::Display) -> PyErr {
    PlanError::new_err(e.to_string())
}

/// Rows of per-knot values as a (knots, n) array.
fn rows<'py>(py: Python<'py>, rows: &[Vec<f64>]) -> Bound<'py, numpy::PyArray2<f64>> {
    let n = rows.first().map_or(0, |r| r.len());
    mat_out(py, &DMatrix::from_fn(rows.len(), n, |i, j| rows[i][j]))
}

/// Solve a whole-body plan (thesis 6.3.1).
///
/// ``task`` is a dict with the keys of a ``ballbot plan`` task file (``horizon``, ``dt``,
/// ``weights``, ``targets`` with ``ee_left`` / ``ee_right`` / ``base``, ``payload_kg``,
/// ``limits``, ``q0``, ``v0``) or the TOML text of one. ``progress`` (None, a bool, a callable
/// ``progress(done, total)`` or a tqdm-like object; see ``ballbot._progress``) is told the SQP
/// iterations done of the most allowed after every iteration; ``on_iteration``, if given, is
/// called after every iteration with a dict (iteration, cost, violation, stationarity, step).
/// An exception either raises is raised when the solve returns (the SQP has no stop hook).
/// Returns a dict: ``t`` (knots,), ``q``, ``v``, ``a`` (knots, nv), ``h``, ``hdot`` (knots, 6,
/// ``[l; k]``), ``com``, ``contact_force``, ``ee_left``, ``ee_right`` (knots, 3), and
/// ``iterations``, ``solve_s``, ``cost``, ``stationarity``, ``violation``.
#[pyfunction]
#[pyo3(signature = (task, variant = "7dof", progress = None, on_iteration = None))]
fn plan<'py>(
    py: Python<'py>,
    task: &Bound<'py, PyAny>,
    variant: &str,
    progress: Option<Bound<'py, PyAny>>,
    on_iteration: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let task: Task = if let Ok(text) = task.cast::<PyString>() {
        Task::from_toml(&text.to_cow()?).map_err(plan_err)?
    } else if task.is_instance_of::<PyDict>() {
        let json = py.import("json")?.call_method1("dumps", (task,))?;
        serde_json::from_str(&json.extract::<String>()?).map_err(|e| plan_err(format!("task: {e}")))?
    } else {
        return Err(pyo3::exceptions::PyTypeError::new_err("task must be a dict or TOML text"));
    };
    let variant =
        Variant::parse(variant).ok_or_else(|| plan_err(format!("unknown variant `{variant}` (7dof or 2dof)")))?;
    let model = RsModel::from_urdf_str(variant.urdf()).map_err(plan_err)?;
    let mut planner = Planner::new(&model, &task).map_err(plan_err)?;
    let reporter = Progress::new(py, progress.as_ref(), "plan", "iterations")?;
    let most = SqpSettings::default().max_iterations;
    let mut callback_error = None;
    let result = planner.solve(None, &mut |it| {
        // After an exception the reporter is not called again (`report` returns false).
        reporter.report(it.iteration.min(most), most);
        if let (Some(f), None) = (&on_iteration, &callback_error) {
            let d = PyDict::new(py);
            let fill = || -> PyResult<()> {
                d.set_item("iteration", it.iteration)?;
                d.set_item("cost", it.cost)?;
                d.set_item("violation", it.violation)?;
                d.set_item("stationarity", it.stationarity)?;
                d.set_item("step", it.step)?;
                f.call1((d.clone(),))?;
                Ok(())
            };
            if let Err(e) = fill() {
                callback_error = Some(e);
            }
        }
    });
    reporter.finish(py, result.is_ok())?;
    if let Some(e) = callback_error {
        return Err(e);
    }
    let p = result.map_err(plan_err)?;
    let out = PyDict::new(py);
    out.set_item("t", PyArray1::from_vec(py, p.knots.iter().map(|k| k.t).collect()))?;
    out.set_item("q", rows(py, &p.knots.iter().map(|k| k.q.clone()).collect::<Vec<_>>()))?;
    out.set_item("v", rows(py, &p.knots.iter().map(|k| k.v.clone()).collect::<Vec<_>>()))?;
    out.set_item("a", rows(py, &p.knots.iter().map(|k| k.a.clone()).collect::<Vec<_>>()))?;
    out.set_item("h", rows(py, &p.knots.iter().map(|k| k.h.to_vec()).collect::<Vec<_>>()))?;
    out.set_item("hdot", rows(py, &p.knots.iter().map(|k| k.hdot.to_vec()).collect::<Vec<_>>()))?;
    out.set_item("com", rows(py, &p.knots.iter().map(|k| k.com.to_vec()).collect::<Vec<_>>()))?;
    out.set_item("contact_force", rows(py, &p.knots.iter().map(|k| k.contact_force.to_vec()).collect::<Vec<_>>()))?;
    out.set_item("ee_left", rows(py, &p.knots.iter().map(|k| k.ee[0].to_vec()).collect::<Vec<_>>()))?;
    out.set_item("ee_right", rows(py, &p.knots.iter().map(|k| k.ee[1].to_vec()).collect::<Vec<_>>()))?;
    out.set_item("iterations", p.iterations)?;
    out.set_item("solve_s", p.solve_s)?;
    out.set_item("cost", p.cost)?;
    out.set_item("stationarity", p.last.stationarity)?;
    out.set_item("violation", p.last.violation)?;
    Ok(out)
}

pub fn add_to_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(plan, m)?)?;
    m.add("PlanError", m.py().get_type::<PlanError>())?;
    Ok(())
}
