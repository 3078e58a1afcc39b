//! `ballbot.scenario`: the scenario runner of the root package (`ballbot::scenario`, the same
//! code as `ballbot scenario run`) with Python keyword overrides in, a dict of metrics and
//! numpy time series out.
//!
//! An override is any keyword whose name is a parameter of the scenario; its value is a bool,
//! an int, a float or a string in the CLI's `key=value` form. The run itself releases the GIL.

use std::path::PathBuf;

use ballbot::scenario::{self as rs, Metric, Outcome, RunOptions, ScenarioError as RsScenarioError, Value};
use numpy::PyArray1;
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString};

pyo3::create_exception!(
    ballbot,
    ScenarioError,
    pyo3::exceptions::PyValueError,
    "A scenario could not be run (a ValueError): unknown scenario (the message lists the\n\
     scenarios), unknown override key (the message names it and lists the valid keys), a\n\
     value of the wrong type or outside its physical range (the message names the key and the\n\
     range), or a failure of the simulator, controllers, log or plot. A fall is not an error:\n\
     it is the metric ``fell``."
);

fn scenario_err(e: RsScenarioError) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

/// The CLI text of one override value.
fn override_text(key: &str, value: &Bound<'_, PyAny>) -> PyResult<String> {
    if value.is_instance_of::<PyBool>() {
        return Ok(if value.extract::<bool>()? { "true" } else { "false" }.to_owned());
    }
    if value.is_instance_of::<PyInt>() || value.is_instance_of::<PyFloat>() || value.is_instance_of::<PyString>() {
        return Ok(value.str()?.to_string());
    }
    let kind = value.get_type().name().map(|s| s.to_string()).unwrap_or_else(|_| "?".into());
    Err(PyTypeError::new_err(format!(
        "override `{key}` must be a bool, int, float or str, got an object of type {kind}"
    )))
}

fn value_to_py<'py>(py: Python<'py>, v: &Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Real(x) => x.into_pyobject(py)?.into_any(),
        Value::Flag(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Count(n) => n.into_pyobject(py)?.into_any(),
    })
}

fn outcome_to_py<'py>(py: Python<'py>, out: Outcome) -> PyResult<Bound<'py, PyDict>> {
    let metrics = PyDict::new(py);
    for (k, m) in &out.metrics {
        match m {
            Metric::Number(x) => metrics.set_item(k, x)?,
            Metric::Flag(b) => metrics.set_item(k, b)?,
        }
    }
    let series = PyDict::new(py);
    for (name, data) in out.series.names.into_iter().zip(out.series.data) {
        series.set_item(name, PyArray1::from_vec(py, data))?;
    }
    let params = PyDict::new(py);
    for (k, v) in &out.params {
        params.set_item(k, v)?;
    }
    let result = PyDict::new(py);
    result.set_item("name", out.name)?;
    result.set_item("metrics", metrics)?;
    result.set_item("series", series)?;
    result.set_item("params", params)?;
    Ok(result)
}

/// Run the scenario ``name`` on the simulator through the executive, as ``ballbot scenario
/// run`` does, with the keyword overrides (``payload_kg=12.5``, ``com_compensation=False``,
/// ``seed=3``, ...).
///
/// Returns a dict: ``"name"``; ``"metrics"`` (``fell``, ``duration_s``, ``ball_error_max_m``,
/// ``ball_error_steady_m``, ``lean_max_deg``, ``lean_final_deg``, ``mass_true_kg`` and the
/// scenario's own, e.g. ``mass_estimate_kg``); ``"series"`` (channel name -> float64 array, one
/// sample per 2 ms control tick: ``t``, ball position and reference, lean and commanded lean,
/// yaw, payload true and estimated, every arm joint and its reference); ``"params"`` (every
/// parameter as run, key -> text). ``mcap`` and ``plot`` write the MCAP log and the PNG;
/// ``progress`` prints a line to stderr every simulated second.
#[pyfunction]
#[pyo3(signature = (name, *, mcap = None, plot = None, progress = false, **overrides))]
fn scenario_run<'py>(
    py: Python<'py>,
    name: &str,
    mcap: Option<PathBuf>,
    plot: Option<PathBuf>,
    progress: bool,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut texts = Vec::new();
    if let Some(kw) = overrides {
        for (k, v) in kw.iter() {
            let key: String = k.extract()?;
            let text = override_text(&key, &v)?;
            texts.push(format!("{key}={text}"));
        }
    }
    let options = RunOptions { seed: None, mcap, plot, progress };
    let name = name.to_owned();
    let out = py.detach(move || rs::run(&name, &texts, &options)).map_err(scenario_err)?;
    outcome_to_py(py, out)
}

/// Names of the scenarios, in catalogue order.
#[pyfunction]
fn scenario_list(py: Python<'_>) -> PyResult<Bound<'_, PyList>> {
    PyList::new(py, rs::CATALOG.iter().map(|d| d.name))
}

/// The scenario ``name`` described: ``thesis`` (section and figure), ``summary``, ``target``
/// (the thesis figure to match or beat) and ``params`` (key -> dict of ``default``, ``min``,
/// ``max``, ``unit``, ``help``).
#[pyfunction]
fn scenario_describe<'py>(py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyDict>> {
    let def = rs::find(name).ok_or_else(|| {
        scenario_err(RsScenarioError::UnknownScenario {
            name: name.to_owned(),
            valid: rs::CATALOG.iter().map(|d| d.name.to_owned()).collect(),
        })
    })?;
    let params = PyDict::new(py);
    for spec in def.params().specs() {
        let p = PyDict::new(py);
        p.set_item("default", value_to_py(py, &spec.default)?)?;
        p.set_item("min", spec.min)?;
        p.set_item("max", spec.max)?;
        p.set_item("unit", spec.unit)?;
        p.set_item("help", spec.help)?;
        params.set_item(spec.key, p)?;
    }
    let d = PyDict::new(py);
    d.set_item("name", def.name)?;
    d.set_item("thesis", def.thesis)?;
    d.set_item("summary", def.summary)?;
    d.set_item("target", def.target)?;
    d.set_item("params", params)?;
    Ok(d)
}

/// Run the sweep of ``name`` over ``grid`` (a dict of parameter -> list of values) times seeds
/// ``0..seeds`` with the ``fixed`` overrides, on ``jobs`` threads (0: every core), as ``ballbot
/// sweep`` does: resumed from the journal of ``out`` (the CSV table it writes) and, with
/// ``heatmap``, a PNG beside it of that metric's mean over the seeds. ``progress`` is called with
/// (rows done, rows in all) as rows finish. Returns the rows in grid order: dicts of the grid's
/// values, ``seed`` and ``metrics``.
#[pyfunction]
#[pyo3(signature = (name, grid, out, *, seeds = 10, fixed = None, heatmap = None, jobs = 0, progress = None))]
#[allow(clippy::too_many_arguments)]
fn scenario_sweep<'py>(
    py: Python<'py>,
    name: &str,
    grid: &Bound<'py, PyDict>,
    out: PathBuf,
    seeds: u64,
    fixed: Option<&Bound<'py, PyDict>>,
    heatmap: Option<String>,
    jobs: usize,
    progress: Option<Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyList>> {
    use ballbot::scenario::sweep::{self, Axis, Sweep};
    let mut axes = Vec::new();
    for (k, values) in grid.iter() {
        let key: String = k.extract()?;
        let values: Vec<Bound<'py, PyAny>> = values.extract()?;
        let texts = values.iter().map(|v| override_text(&key, v)).collect::<PyResult<Vec<String>>>()?;
        axes.push(Axis { key, values: texts });
    }
    let mut fixed_texts = Vec::new();
    for (k, v) in fixed.into_iter().flat_map(|d| d.iter()) {
        let key: String = k.extract()?;
        fixed_texts.push(format!("{key}={}", override_text(&key, &v)?));
    }
    let plan = Sweep { scenario: name.to_owned(), fixed: fixed_texts, axes, seeds };
    let callback = progress.map(Bound::unbind);
    let rows = py
        .detach(|| {
            let tick = |done: usize, total: usize| {
                if let Some(cb) = &callback {
                    Python::attach(|py| {
                        let _ = cb.call1(py, (done, total));
                    });
                }
            };
            let rows = sweep::run_local(&plan, &out, jobs, &tick)?;
            sweep::write_csv(&plan, &rows, &out)?;
            if let Some(metric) = &heatmap {
                sweep::heatmap(&plan, &rows, metric, &out.with_extension("png"))?;
            }
            Ok::<_, sweep::SweepError>(rows)
        })
        .map_err(|e| ScenarioError::new_err(e.to_string()))?;
    let list = PyList::empty(py);
    for r in rows {
        let d = PyDict::new(py);
        for (axis, v) in plan.axes.iter().zip(&r.point) {
            d.set_item(&axis.key, v)?;
        }
        d.set_item("seed", r.seed)?;
        let metrics = PyDict::new(py);
        for (k, m) in &r.metrics {
            match m {
                Metric::Number(x) => metrics.set_item(k, x)?,
                Metric::Flag(b) => metrics.set_item(k, b)?,
            }
        }
        d.set_item("metrics", metrics)?;
        list.append(d)?;
    }
    Ok(list)
}

/// Register the scenario functions and `ScenarioError` in `ballbot._native`.
pub(crate) fn add_to_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(scenario_run, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_list, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_describe, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_sweep, m)?)?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    Ok(())
}
