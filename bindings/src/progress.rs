//! The `progress=` argument of the long calls (`scenario_run`, `SweepPlan.run_local`, `plan`),
//! normalised once by `ballbot._progress.reporter` (None, a bool, a callable `progress(done,
//! total)` or a tqdm-like object) and called from the Rust loops with the GIL. An exception
//! the callback raises is kept, the loop is told to stop, and [`Progress::finish`] raises it.

use std::sync::Mutex;

use pyo3::prelude::*;

/// A normalised progress reporter, callable from threads that do not hold the GIL.
pub(crate) struct Progress {
    reporter: Option<Py<PyAny>>,
    error: Mutex<Option<PyErr>>,
}

impl Progress {
    /// The reporter of `progress` (None: silent), labelled `desc` and `unit` for `True`'s bar.
    pub(crate) fn new(py: Python<'_>, progress: Option<&Bound<'_, PyAny>>, desc: &str, unit: &str) -> PyResult<Self> {
        let reporter = match progress {
            None => None,
            Some(p) if p.is_none() => None,
            Some(p) => {
                let r = py.import("ballbot._progress")?.getattr("reporter")?.call1((p, desc, unit))?;
                (!r.is_none()).then(|| r.unbind())
            }
        };
        Ok(Progress { reporter, error: Mutex::new(None) })
    }

    /// Report `done` of `total`; false once the callback has raised (the caller stops).
    pub(crate) fn report<T>(&self, done: T, total: T) -> bool
    where
        T: for<'py> IntoPyObject<'py>,
    {
        let Some(r) = &self.reporter else { return true };
        let mut error = self.error.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        if error.is_some() {
            return false;
        }
        Python::attach(|py| match r.call1(py, (done, total)) {
            Ok(_) => true,
            Err(e) => {
                *error = Some(e);
                false
            }
        })
    }

    /// End of the call: raise the callback's exception if it raised, else close the reporter
    /// (`complete`: the call ran to its end, so the reporter shows `total`).
    pub(crate) fn finish(self, py: Python<'_>, complete: bool) -> PyResult<()> {
        let error = self.error.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner);
        if let Some(r) = &self.reporter {
            let closed = r.call_method1(py, "close", (complete && error.is_none(),));
            if error.is_none() {
                closed?;
            }
        }
        match error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
