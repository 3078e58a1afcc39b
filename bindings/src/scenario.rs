//! `ballbot.scenario`: the scenario runner of the root package (`ballbot::scenario`, the same
//! code as `ballbot scenario run`) with Python keyword overrides in, a dict of metrics and
//! numpy time series out.
//!
//! An override is any keyword whose name is a parameter of the scenario; its value is a bool,
//! an int, a float or a string in the CLI's `key=value` form. The run itself releases the GIL.

use std::path::PathBuf;

use ballbot::scenario::sweep;
use ballbot::scenario::{self as rs, Metric, Outcome, RunOptions, ScenarioError as RsScenarioError, Value};
use numpy::PyArray1;

use crate::progress::Progress;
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
    let metrics = metrics_to_py(py, &out.metrics)?;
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
/// ``progress`` (None, a bool, a callable ``progress(done, total)`` or a tqdm-like object; see
/// ``ballbot._progress``) is told the simulated seconds run after every simulated second.
#[pyfunction]
#[pyo3(signature = (name, *, mcap = None, plot = None, progress = None, **overrides))]
fn scenario_run<'py>(
    py: Python<'py>,
    name: &str,
    mcap: Option<PathBuf>,
    plot: Option<PathBuf>,
    progress: Option<Bound<'py, PyAny>>,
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
    let reporter = Progress::new(py, progress.as_ref(), name, "s")?;
    let options = RunOptions { seed: None, mcap, plot, progress: false, ..RunOptions::default() };
    let name = name.to_owned();
    let out = py.detach(|| rs::run_observed(&name, &texts, &options, &mut |t, total| reporter.report(t, total)));
    // The callback's exception first: it is why an interrupted run stopped.
    reporter.finish(py, out.is_ok())?;
    outcome_to_py(py, out.map_err(scenario_err)?)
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

fn sweep_err(e: ballbot::scenario::sweep::SweepError) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

/// The metrics as a dict: numbers as floats, flags as bools.
fn metrics_to_py<'py>(py: Python<'py>, metrics: &rs::Metrics) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, m) in metrics {
        match m {
            Metric::Number(x) => d.set_item(k, x)?,
            Metric::Flag(b) => d.set_item(k, b)?,
        }
    }
    Ok(d)
}

/// The metrics of a dict made by [`metrics_to_py`] (after a trip through Ray): a float is the
/// same f64, so a row keeps its bits.
fn metrics_of_py(metrics: &Bound<'_, PyDict>) -> PyResult<rs::Metrics> {
    let mut m = rs::Metrics::new();
    for (k, v) in metrics.iter() {
        let key: String = k.extract()?;
        let metric = if v.is_instance_of::<PyBool>() {
            Metric::Flag(v.extract()?)
        } else {
            Metric::Number(v.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "metric `{key}` must be a float or a bool, got {}",
                    v.repr().map(|r| r.to_string()).unwrap_or_default()
                ))
            })?)
        };
        m.insert(key, metric);
    }
    Ok(m)
}

/// A sweep's plan and journal, opened on its table ``out``: the rows still to run after a
/// resume (``todo``), each finished row journalled as it arrives (``record``), then the table,
/// the PNG and the rows (``finish``). The local backend runs the rows on threads
/// (``run_local``); ``ballbot._ray`` runs them as Ray tasks with :func:`sweep_run_row`.
#[pyclass(name = "SweepPlan", module = "ballbot")]
struct PySweepPlan {
    journal: Option<sweep::Journal>,
    out: PathBuf,
}

impl PySweepPlan {
    fn journal(&mut self) -> PyResult<&mut sweep::Journal> {
        self.journal.as_mut().ok_or_else(|| ScenarioError::new_err("the sweep has finished: make another SweepPlan"))
    }

    fn open(plan: sweep::Sweep, out: PathBuf) -> PyResult<Self> {
        let journal = sweep::Journal::open(plan, &out).map_err(sweep_err)?;
        Ok(PySweepPlan { journal: Some(journal), out })
    }
}

#[pymethods]
impl PySweepPlan {
    /// The sweep of scenario ``name`` over ``grid`` (parameter -> list of values; every
    /// combination) or over the random design ``random`` (parameter -> (lo, hi); a Latin
    /// hypercube of ``points`` points drawn from ``design_seed``), times seeds ``0..seeds``, with
    /// the ``fixed`` overrides; its table is ``out`` and its journal ``out.journal``.
    #[new]
    #[pyo3(signature = (name, out, *, grid = None, random = None, points = None, design_seed = 0, seeds = 10, fixed = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        name: &str,
        out: PathBuf,
        grid: Option<&Bound<'_, PyDict>>,
        random: Option<&Bound<'_, PyDict>>,
        points: Option<usize>,
        design_seed: u64,
        seeds: u64,
        fixed: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let mut axes = Vec::new();
        for (k, values) in grid.into_iter().flat_map(|d| d.iter()) {
            let key: String = k.extract()?;
            let values: Vec<Bound<'_, PyAny>> = values.extract()?;
            let texts = values.iter().map(|v| override_text(&key, v)).collect::<PyResult<Vec<String>>>()?;
            axes.push(sweep::Axis { key, values: texts });
        }
        let mut ranges = Vec::new();
        for (k, span) in random.into_iter().flat_map(|d| d.iter()) {
            let key: String = k.extract()?;
            let (lo, hi): (f64, f64) = span
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("random range `{key}` must be a (lo, hi) pair of floats")))?;
            ranges.push(sweep::Range::new(&key, lo, hi).ok_or_else(|| {
                ScenarioError::new_err(format!("random range `{key}`: expected finite lo < hi, got ({lo}, {hi})"))
            })?);
        }
        let mut fixed_texts = Vec::new();
        for (k, v) in fixed.into_iter().flat_map(|d| d.iter()) {
            let key: String = k.extract()?;
            fixed_texts.push(format!("{key}={}", override_text(&key, &v)?));
        }
        let design = (random.is_some() || points.is_some()).then(|| sweep::Design {
            ranges,
            points: points.unwrap_or(0),
            seed: design_seed,
        });
        let plan = sweep::Sweep { scenario: name.to_owned(), fixed: fixed_texts, axes, random: design, seeds };
        Self::open(plan, out)
    }

    /// The sweep described by ``spec`` (the JSON identity ``ballbot sweep`` hands its Ray
    /// driver, :attr:`spec`) on the table ``out``.
    #[staticmethod]
    fn from_spec(spec: &str, out: PathBuf) -> PyResult<Self> {
        let v: serde_json::Value =
            serde_json::from_str(spec).map_err(|e| ScenarioError::new_err(format!("the sweep's description: {e}")))?;
        Self::open(sweep::Sweep::from_identity(&v).map_err(sweep_err)?, out)
    }

    /// The sweep's identity, as JSON (the journal's first line).
    #[getter]
    fn spec(&mut self) -> PyResult<String> {
        Ok(self.journal()?.sweep().identity().to_string())
    }

    /// The scenario's name.
    #[getter]
    fn scenario(&mut self) -> PyResult<String> {
        Ok(self.journal()?.sweep().scenario.clone())
    }

    /// Rows in all.
    #[getter]
    fn total(&mut self) -> PyResult<usize> {
        Ok(self.journal()?.total())
    }

    /// Rows finished, those resumed from the journal included.
    #[getter]
    fn done(&mut self) -> PyResult<usize> {
        Ok(self.journal()?.done())
    }

    /// The rows still to run, in row order: (index, overrides, seed), the overrides in the
    /// ``key=value`` form :func:`sweep_run_row` takes.
    fn todo(&mut self) -> PyResult<Vec<(usize, Vec<String>, u64)>> {
        let j = self.journal()?;
        let todo = j.todo();
        Ok(todo.into_iter().map(|(i, point, seed)| (i, j.sweep().overrides(&point), seed)).collect())
    }

    /// Journal the finished row ``index`` with its ``metrics`` (what :func:`sweep_run_row`
    /// returned). A row that is not still to run raises :class:`ScenarioError`.
    fn record(&mut self, index: usize, metrics: &Bound<'_, PyDict>) -> PyResult<()> {
        let m = metrics_of_py(metrics)?;
        self.journal()?.record(index, m).map_err(sweep_err)
    }

    /// Run the rows still to run on ``jobs`` threads (0: every core), the GIL released;
    /// ``progress`` (None, a bool, a callable ``progress(done, total)`` or a tqdm-like object;
    /// see ``ballbot._progress``) is told the rows done as they finish. An exception it raises
    /// stops the sweep (the rows running finish and are journalled) and propagates.
    #[pyo3(signature = (jobs = 0, progress = None))]
    fn run_local(&mut self, py: Python<'_>, jobs: usize, progress: Option<Bound<'_, PyAny>>) -> PyResult<()> {
        let desc = format!("sweep {}", self.journal()?.sweep().scenario);
        let reporter = Progress::new(py, progress.as_ref(), &desc, "rows")?;
        let journal = self.journal()?;
        let ran = py.detach(|| sweep::run_journal_while(journal, jobs, &|done, total| reporter.report(done, total)));
        reporter.finish(py, ran.is_ok())?;
        ran.map_err(sweep_err)
    }

    /// Once every row has finished: write the CSV table and, with ``heatmap``, the PNG of that
    /// metric's mean over the seeds beside it (a heatmap of a grid, a scatter of a random
    /// design), and return the rows in row order: dicts of the swept values (as text),
    /// ``seed`` and ``metrics``.
    #[pyo3(signature = (heatmap = None))]
    fn finish<'py>(&mut self, py: Python<'py>, heatmap: Option<String>) -> PyResult<Bound<'py, PyList>> {
        let j = self.journal.take().ok_or_else(|| ScenarioError::new_err("the sweep has finished already"))?;
        let plan = j.sweep().clone();
        let out = self.out.clone();
        let rows = py
            .detach(|| {
                let rows = j.finish()?;
                sweep::write_csv(&plan, &rows, &out)?;
                if let Some(metric) = &heatmap {
                    sweep::plot(&plan, &rows, metric, &out.with_extension("png"))?;
                }
                Ok::<_, sweep::SweepError>(rows)
            })
            .map_err(sweep_err)?;
        let list = PyList::empty(py);
        for r in rows {
            let d = PyDict::new(py);
            for (key, v) in plan.keys().into_iter().zip(&r.point) {
                d.set_item(key, v)?;
            }
            d.set_item("seed", r.seed)?;
            d.set_item("metrics", metrics_to_py(py, &r.metrics)?)?;
            list.append(d)?;
        }
        Ok(list)
    }
}

/// The metrics of one sweep row: scenario ``scenario`` with ``overrides`` (``key=value`` texts,
/// as :meth:`SweepPlan.todo` gives them) and noise seed ``seed``, the GIL released; the same
/// row runner as the local backend's, so a row gives the same bits wherever it ran.
#[pyfunction]
fn sweep_run_row<'py>(
    py: Python<'py>,
    scenario: &str,
    overrides: Vec<String>,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let scenario = scenario.to_owned();
    let metrics = py.detach(move || sweep::run_overrides(&scenario, &overrides, seed)).map_err(scenario_err)?;
    metrics_to_py(py, &metrics)
}

/// Register the scenario functions, `SweepPlan` and `ScenarioError` in `ballbot._native`.
pub(crate) fn add_to_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(scenario_run, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_list, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_describe, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_run_row, m)?)?;
    m.add_class::<PySweepPlan>()?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    Ok(())
}
