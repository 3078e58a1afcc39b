//! Sweeps (`ballbot sweep NAME`): one scenario over a grid of parameter values, or over a
//! random (Latin-hypercube) design of parameter ranges, times noise seeds, one row per run. Any
//! scenario parameter can be swept, the plant's model errors included. Rows are independent and
//! seeded, so a row's metrics do not depend on where or in which order it ran: the local backend
//! runs them on every core (rayon), a remote one (Ray, `bindings/python/ballbot/_ray.py`) on a
//! cluster through [`Journal`], bit for bit the same. Each finished row is appended to a journal
//! beside the table at once, so that an interrupted sweep resumes where it stopped. The table is
//! a CSV in row order; the PNG shows the mean of one metric over the seeds (a heatmap of a grid,
//! a scatter of a random design).

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use plotters::prelude::*;
use plotters::style::register_font;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use rayon::prelude::*;
use serde_json::{json, Value as Json};

use super::{find, run, Metric, Metrics, RunOptions, ScenarioError};

/// One parameter of the grid and its values.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub key: String,
    pub values: Vec<String>,
}

/// One parameter of a random design and the range it is drawn from.
#[derive(Clone, Debug, PartialEq)]
pub struct Range {
    pub key: String,
    pub lo: f64,
    pub hi: f64,
}

/// A Latin hypercube of `points` samples over `ranges`: each range is cut into `points` equal
/// strata and every stratum holds exactly one sample, so few points still cover each range;
/// which stratum pairs with which, and where in its stratum a sample falls, comes from `seed`.
#[derive(Clone, Debug, PartialEq)]
pub struct Design {
    pub ranges: Vec<Range>,
    pub points: usize,
    pub seed: u64,
}

/// A sweep: scenario `scenario` with `fixed` overrides, over the grid of `axes` (every
/// combination) or the random design `random` (not both), each point with seeds `0..seeds`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    pub scenario: String,
    pub fixed: Vec<String>,
    pub axes: Vec<Axis>,
    pub random: Option<Design>,
    pub seeds: u64,
}

/// One run of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Its place in row order (points outer, seeds inner).
    pub index: usize,
    /// The point's values, in key order ([`Sweep::keys`]).
    pub point: Vec<String>,
    pub seed: u64,
    pub metrics: Metrics,
}

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("--grid {0:?}: expected key=v1,v2,... or key=lo:hi:n")]
    Axis(String),
    #[error("--random {0:?}: expected key=lo:hi with finite lo < hi")]
    Range(String),
    #[error("a random design needs at least one --random range and 1..={max} --points, got {ranges} ranges and {points} points", max = MAX_ROWS)]
    Design { ranges: usize, points: usize },
    #[error("a sweep is a grid (--grid) or a random design (--random), not both")]
    Mixed,
    #[error("the sweep has {rows} rows; at most {max}")]
    TooLarge { rows: usize, max: usize },
    #[error("{path}: {reason}")]
    Journal { path: String, reason: String },
    #[error("the sweep's description is not one ballbot writes: {0}")]
    Spec(String),
    #[error("row {index} is not a row of this sweep still to run (it has {rows} rows)")]
    Row { index: usize, rows: usize },
    #[error("{missing} of the sweep's {rows} rows have not finished")]
    Unfinished { missing: usize, rows: usize },
    #[error("{0}")]
    Output(String),
    #[error("stopped by its progress observer after {done} of {rows} rows (resumable from the journal)")]
    Interrupted { done: usize, rows: usize },
}

/// Most rows one sweep runs (a 100 x 100 grid at 10 seeds).
pub const MAX_ROWS: usize = 100_000;

impl Axis {
    /// `key=v1,v2,...`, or `key=lo:hi:n` for `n` values evenly from `lo` to `hi`.
    pub fn parse(text: &str) -> Result<Axis, SweepError> {
        let bad = || SweepError::Axis(text.to_owned());
        let (key, values) = text.split_once('=').ok_or_else(bad)?;
        let parts: Vec<&str> = values.split(':').collect();
        let values = match parts.as_slice() {
            [lo, hi, n] => {
                let (lo, hi): (f64, f64) = (lo.parse().map_err(|_| bad())?, hi.parse().map_err(|_| bad())?);
                let n: usize = n.parse().map_err(|_| bad())?;
                if !(lo.is_finite() && hi.is_finite() && (2..=1000).contains(&n)) {
                    return Err(bad());
                }
                (0..n).map(|k| format!("{}", lo + (hi - lo) * k as f64 / (n - 1) as f64)).collect()
            }
            [list] => list.split(',').map(str::to_owned).collect::<Vec<_>>(),
            _ => return Err(bad()),
        };
        if key.is_empty() || values.iter().any(String::is_empty) {
            return Err(bad());
        }
        Ok(Axis { key: key.to_owned(), values })
    }
}

impl Range {
    /// `key=lo:hi`.
    pub fn parse(text: &str) -> Result<Range, SweepError> {
        let bad = || SweepError::Range(text.to_owned());
        let (key, span) = text.split_once('=').ok_or_else(bad)?;
        let (lo, hi) = span.split_once(':').ok_or_else(bad)?;
        let (lo, hi): (f64, f64) = (lo.parse().map_err(|_| bad())?, hi.parse().map_err(|_| bad())?);
        Range::new(key, lo, hi).ok_or_else(bad)
    }

    /// The range, if `key` is a name and `lo < hi` are finite.
    pub fn new(key: &str, lo: f64, hi: f64) -> Option<Range> {
        (!key.is_empty() && lo.is_finite() && hi.is_finite() && lo < hi).then(|| Range { key: key.to_owned(), lo, hi })
    }
}

/// SplitMix64: a small generator whose stream is fixed by its definition, so a design seed
/// means the same points on every platform and in every version.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n (n >= 1).
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next()) * n as u128) >> 64) as usize
    }
}

impl Design {
    /// The design's points, each a value per range in range order: range k's strata are dealt
    /// to the points by a random permutation, then each value is drawn uniformly in its stratum.
    pub fn samples(&self) -> Vec<Vec<f64>> {
        let n = self.points;
        let mut rng = SplitMix(self.seed);
        let mut points = vec![Vec::with_capacity(self.ranges.len()); n];
        for r in &self.ranges {
            let mut strata: Vec<usize> = (0..n).collect();
            for i in (1..n).rev() {
                strata.swap(i, rng.below(i + 1));
            }
            for (p, stratum) in points.iter_mut().zip(strata) {
                let x = r.lo + (r.hi - r.lo) * (stratum as f64 + rng.unit()) / n as f64;
                p.push(x.min(r.hi));
            }
        }
        points
    }
}

/// The metrics of scenario `scenario` run once with `overrides` and noise seed `seed`: the one
/// row runner of every backend, so that the same row gives the same bits wherever it ran.
pub fn run_overrides(scenario: &str, overrides: &[String], seed: u64) -> Result<Metrics, ScenarioError> {
    let options = RunOptions { seed: Some(seed), ..RunOptions::default() };
    Ok(run(scenario, overrides, &options)?.metrics)
}

impl Sweep {
    /// The swept parameters: the grid's axes or the design's ranges, in order.
    pub fn keys(&self) -> Vec<&str> {
        match &self.random {
            Some(d) => d.ranges.iter().map(|r| r.key.as_str()).collect(),
            None => self.axes.iter().map(|a| a.key.as_str()).collect(),
        }
    }

    /// The points, each a value per key, as the overrides' text (a sampled value's shortest
    /// text that parses back to the same f64).
    fn points(&self) -> Result<Vec<Vec<String>>, SweepError> {
        if let Some(d) = &self.random {
            if !self.axes.is_empty() {
                return Err(SweepError::Mixed);
            }
            if d.ranges.is_empty() || !(1..=MAX_ROWS).contains(&d.points) {
                return Err(SweepError::Design { ranges: d.ranges.len(), points: d.points });
            }
            return Ok(d.samples().into_iter().map(|p| p.iter().map(|x| format!("{x}")).collect()).collect());
        }
        let mut points: Vec<Vec<String>> = vec![Vec::new()];
        for axis in &self.axes {
            points = points
                .into_iter()
                .flat_map(|p| axis.values.iter().map(move |v| [p.clone(), vec![v.clone()]].concat()))
                .collect();
            if points.len() > MAX_ROWS {
                return Err(SweepError::TooLarge { rows: points.len(), max: MAX_ROWS });
            }
        }
        Ok(points)
    }

    /// Every row to run, in row order, each override checked against the scenario's
    /// parameters before anything runs.
    pub fn rows(&self) -> Result<Vec<(Vec<String>, u64)>, SweepError> {
        let def = find(&self.scenario).ok_or_else(|| ScenarioError::UnknownScenario {
            name: self.scenario.clone(),
            valid: super::CATALOG.iter().map(|d| d.name.to_owned()).collect(),
        })?;
        let points = self.points()?;
        let rows = points.len().saturating_mul(usize::try_from(self.seeds).unwrap_or(usize::MAX));
        if rows > MAX_ROWS {
            return Err(SweepError::TooLarge { rows, max: MAX_ROWS });
        }
        for point in &points {
            let mut params = def.params();
            for o in self.overrides(point) {
                params.apply(&o).map_err(ScenarioError::from)?;
            }
        }
        Ok(points.into_iter().flat_map(|p| (0..self.seeds).map(move |s| (p.clone(), s))).collect())
    }

    /// The overrides of the row at `point`: the fixed ones, then one per key.
    pub fn overrides(&self, point: &[String]) -> Vec<String> {
        let mut o = self.fixed.clone();
        o.extend(self.keys().iter().zip(point).map(|(k, v)| format!("{k}={v}")));
        o
    }

    /// The metrics of one row.
    pub fn run_row(&self, point: &[String], seed: u64) -> Result<Metrics, ScenarioError> {
        run_overrides(&self.scenario, &self.overrides(point), seed)
    }

    /// What identifies the sweep in its journal, and describes it to another process
    /// ([`Sweep::from_identity`]): the scenario, the fixed overrides, the grid or the design
    /// (its ranges, points and seed), the seeds.
    pub fn identity(&self) -> Json {
        let axes: Vec<Json> = self.axes.iter().map(|a| json!({ "key": a.key, "values": a.values })).collect();
        let random = self.random.as_ref().map(|d| {
            let ranges: Vec<Json> = d.ranges.iter().map(|r| json!({ "key": r.key, "lo": r.lo, "hi": r.hi })).collect();
            json!({ "ranges": ranges, "points": d.points, "seed": d.seed })
        });
        json!({ "scenario": self.scenario, "fixed": self.fixed, "axes": axes, "random": random, "seeds": self.seeds })
    }

    /// The sweep that [`Sweep::identity`] describes.
    pub fn from_identity(v: &Json) -> Result<Sweep, SweepError> {
        let bad = |what: &str| SweepError::Spec(format!("{what} missing or of the wrong type"));
        let text = |v: &Json, what: &str| v.as_str().map(str::to_owned).ok_or_else(|| bad(what));
        let texts = |v: &Json, what: &str| -> Result<Vec<String>, SweepError> {
            v.as_array().ok_or_else(|| bad(what))?.iter().map(|x| text(x, what)).collect()
        };
        let number = |v: &Json, what: &str| v.as_f64().ok_or_else(|| bad(what));
        let axes = v["axes"]
            .as_array()
            .ok_or_else(|| bad("axes"))?
            .iter()
            .map(|a| Ok(Axis { key: text(&a["key"], "axes.key")?, values: texts(&a["values"], "axes.values")? }))
            .collect::<Result<Vec<_>, SweepError>>()?;
        let random = match &v["random"] {
            Json::Null => None,
            d => Some(Design {
                ranges: d["ranges"]
                    .as_array()
                    .ok_or_else(|| bad("random.ranges"))?
                    .iter()
                    .map(|r| {
                        let key = text(&r["key"], "random.ranges.key")?;
                        let (lo, hi) = (number(&r["lo"], "random.ranges.lo")?, number(&r["hi"], "random.ranges.hi")?);
                        Range::new(&key, lo, hi).ok_or_else(|| bad("random.ranges (lo < hi)"))
                    })
                    .collect::<Result<Vec<_>, SweepError>>()?,
                points: d["points"]
                    .as_u64()
                    .and_then(|p| usize::try_from(p).ok())
                    .ok_or_else(|| bad("random.points"))?,
                seed: d["seed"].as_u64().ok_or_else(|| bad("random.seed"))?,
            }),
        };
        Ok(Sweep {
            scenario: text(&v["scenario"], "scenario")?,
            fixed: texts(&v["fixed"], "fixed")?,
            axes,
            random,
            seeds: v["seeds"].as_u64().ok_or_else(|| bad("seeds"))?,
        })
    }
}

fn metrics_json(m: &Metrics) -> Json {
    let map: serde_json::Map<String, Json> = m
        .iter()
        .map(|(k, v)| {
            let v = match v {
                Metric::Number(x) => json!(x),
                Metric::Flag(b) => json!(b),
            };
            (k.clone(), v)
        })
        .collect();
    Json::Object(map)
}

fn metrics_of(v: &Json) -> Metrics {
    v.as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, v)| {
            let m = match v {
                Json::Bool(b) => Metric::Flag(*b),
                other => Metric::Number(other.as_f64()?),
            };
            Some((k.clone(), m))
        })
        .collect()
}

/// The journal of the table at `out`: the sweep's identity, then one finished row per line.
pub fn journal_path(out: &Path) -> PathBuf {
    let mut p = out.as_os_str().to_owned();
    p.push(".journal");
    PathBuf::from(p)
}

/// The rows an earlier, interrupted run of the same sweep finished (a line cut short by the
/// interruption is dropped); a journal of another sweep is an error.
fn resume(sweep: &Sweep, rows: &[(Vec<String>, u64)], journal: &Path) -> Result<BTreeMap<usize, Row>, SweepError> {
    let fail = |reason: String| SweepError::Journal { path: journal.display().to_string(), reason };
    let Ok(file) = File::open(journal) else { return Ok(BTreeMap::new()) };
    let mut lines = BufReader::new(file).lines();
    let head: Json = match lines.next() {
        Some(Ok(l)) => serde_json::from_str(&l).map_err(|e| fail(e.to_string()))?,
        _ => return Ok(BTreeMap::new()),
    };
    if head != sweep.identity() {
        return Err(fail("the journal is of another sweep (remove it to start this one)".into()));
    }
    let mut done = BTreeMap::new();
    for line in lines.map_while(Result::ok) {
        let Ok(v) = serde_json::from_str::<Json>(&line) else { continue };
        let (Some(index), Some(seed), Some(point)) = (v["index"].as_u64(), v["seed"].as_u64(), v["point"].as_array())
        else {
            continue;
        };
        let point: Vec<String> = point.iter().filter_map(|p| p.as_str().map(str::to_owned)).collect();
        let index = usize::try_from(index).unwrap_or(usize::MAX);
        // Only a row of this sweep, at its place: a forged or foreign line is not taken.
        if rows.get(index).is_some_and(|(p, s)| *p == point && *s == seed) {
            done.insert(index, Row { index, point, seed, metrics: metrics_of(&v["metrics"]) });
        }
    }
    Ok(done)
}

/// A sweep's rows and its journal, opened once per run: the rows still to run after a resume,
/// each finished row journalled as it arrives, from whichever backend ran it.
pub struct Journal {
    sweep: Sweep,
    rows: Vec<(Vec<String>, u64)>,
    done: BTreeMap<usize, Row>,
    file: File,
    path: PathBuf,
}

impl Journal {
    /// Check `sweep`'s rows and open the journal of the table `out`, keeping the rows it holds
    /// if it is this sweep's and starting it afresh if there is none.
    pub fn open(sweep: Sweep, out: &Path) -> Result<Journal, SweepError> {
        let rows = sweep.rows()?;
        let path = journal_path(out);
        let done = resume(&sweep, &rows, &path)?;
        let fail = |e: std::io::Error| SweepError::Journal { path: path.display().to_string(), reason: e.to_string() };
        // The table's directory is made, as `--log-dir`'s is: `--out out/mass.csv` on a fresh checkout.
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(fail)?;
        }
        let mut file = OpenOptions::new().create(true).append(true).open(&path).map_err(fail)?;
        if done.is_empty() {
            file.set_len(0).map_err(fail)?;
            writeln!(file, "{}", sweep.identity()).map_err(fail)?;
        }
        Ok(Journal { sweep, rows, done, file, path })
    }

    pub fn sweep(&self) -> &Sweep {
        &self.sweep
    }

    /// Rows in all.
    pub fn total(&self) -> usize {
        self.rows.len()
    }

    /// Rows finished, resumed ones included.
    pub fn done(&self) -> usize {
        self.done.len()
    }

    /// The rows still to run, in row order: (index, point, seed).
    pub fn todo(&self) -> Vec<(usize, Vec<String>, u64)> {
        let left = self.rows.iter().enumerate().filter(|(i, _)| !self.done.contains_key(i));
        left.map(|(i, (point, seed))| (i, point.clone(), *seed)).collect()
    }

    /// Journal the finished row `index` with its `metrics` (flushed at once, so that an
    /// interruption loses no finished row).
    pub fn record(&mut self, index: usize, metrics: Metrics) -> Result<(), SweepError> {
        let (point, seed) = match self.rows.get(index) {
            Some(row) if !self.done.contains_key(&index) => row.clone(),
            _ => return Err(SweepError::Row { index, rows: self.rows.len() }),
        };
        let row = Row { index, point, seed, metrics };
        let line =
            json!({ "index": row.index, "point": row.point, "seed": row.seed, "metrics": metrics_json(&row.metrics) });
        writeln!(self.file, "{line}")
            .and_then(|()| self.file.flush())
            .map_err(|e| SweepError::Journal { path: self.path.display().to_string(), reason: e.to_string() })?;
        self.done.insert(index, row);
        Ok(())
    }

    /// Every row in row order, once all have finished.
    pub fn finish(self) -> Result<Vec<Row>, SweepError> {
        if self.done.len() < self.rows.len() {
            return Err(SweepError::Unfinished { missing: self.rows.len() - self.done.len(), rows: self.rows.len() });
        }
        Ok(self.done.into_values().collect())
    }
}

/// Run `sweep` on `jobs` threads (0: every core), resuming from the journal of `out`; `tick`
/// is called after each row with (rows done, rows in all). Returns every row in row order.
pub fn run_local(
    sweep: &Sweep,
    out: &Path,
    jobs: usize,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Row>, SweepError> {
    let mut journal = Journal::open(sweep.clone(), out)?;
    run_journal(&mut journal, jobs, tick)?;
    journal.finish()
}

/// Run the rows `journal` has still to run on `jobs` threads (0: every core), journalling each
/// as it finishes; `tick` is called first and after each row with (rows done, rows in all).
pub fn run_journal(journal: &mut Journal, jobs: usize, tick: &(dyn Fn(usize, usize) + Sync)) -> Result<(), SweepError> {
    run_journal_while(journal, jobs, &|done, total| {
        tick(done, total);
        true
    })
}

/// [`run_journal`] with a `tick` that may stop the sweep: once it returns false no further row
/// starts (the rows running finish and are journalled) and the sweep ends with
/// [`SweepError::Interrupted`]; a later run resumes from the journal.
pub fn run_journal_while(
    journal: &mut Journal,
    jobs: usize,
    tick: &(dyn Fn(usize, usize) -> bool + Sync),
) -> Result<(), SweepError> {
    let total = journal.total();
    if !tick(journal.done(), total) {
        return Err(SweepError::Interrupted { done: journal.done(), rows: total });
    }
    let todo = journal.todo();
    let sweep = journal.sweep().clone();
    let journal = Mutex::new(journal);
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(jobs).build().map_err(|e| SweepError::Output(e.to_string()))?;
    pool.install(|| {
        // One row per task: a row takes a tenth of a second or more, so rayon's splitting
        // costs nothing and every thread stays busy to the last row.
        todo.par_iter().with_max_len(1).try_for_each(|(index, point, seed)| {
            let metrics = sweep.run_row(point, *seed)?;
            let mut j = journal.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            j.record(*index, metrics)?;
            let done = j.done();
            drop(j);
            if tick(done, total) {
                Ok(())
            } else {
                Err(SweepError::Interrupted { done, rows: total })
            }
        })
    })
}

/// The table: the swept keys, the seed, then every metric (flags as 0/1), one row per run in
/// row order.
pub fn write_csv(sweep: &Sweep, rows: &[Row], path: &Path) -> Result<(), SweepError> {
    let fail = |e: &dyn std::fmt::Display| SweepError::Output(format!("{}: {e}", path.display()));
    let keys: Vec<String> = rows
        .iter()
        .flat_map(|r| r.metrics.keys().cloned())
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    let mut w = csv::Writer::from_path(path).map_err(|e| fail(&e))?;
    let header: Vec<String> =
        sweep.keys().into_iter().map(str::to_owned).chain(["seed".to_owned()]).chain(keys.iter().cloned()).collect();
    w.write_record(&header).map_err(|e| fail(&e))?;
    for r in rows {
        let metrics = keys.iter().map(|k| match r.metrics.get(k) {
            Some(Metric::Number(x)) => format!("{x}"),
            Some(Metric::Flag(b)) => u8::from(*b).to_string(),
            None => String::new(),
        });
        let record: Vec<String> = r.point.iter().cloned().chain([r.seed.to_string()]).chain(metrics).collect();
        w.write_record(&record).map_err(|e| fail(&e))?;
    }
    w.flush().map_err(|e| fail(&e))
}

fn metric_value(r: &Row, metric: &str) -> Option<f64> {
    match r.metrics.get(metric) {
        Some(Metric::Number(x)) => Some(*x),
        Some(Metric::Flag(b)) => Some(f64::from(u8::from(*b))),
        None => None,
    }
}

/// The mean of `metric` over the seeds at each grid point: rows of the second axis (or one row),
/// columns of the first.
pub fn cell_means(sweep: &Sweep, rows: &[Row], metric: &str) -> Vec<Vec<f64>> {
    let nx = sweep.axes.first().map_or(1, |a| a.values.len());
    let ny = sweep.axes.get(1).map_or(1, |a| a.values.len());
    let mut sum = vec![vec![(0.0, 0u32); nx]; ny];
    for r in rows {
        let at = |k: usize| {
            sweep
                .axes
                .get(k)
                .and_then(|a| r.point.get(k).and_then(|v| a.values.iter().position(|x| x == v)))
                .unwrap_or(0)
        };
        let Some(value) = metric_value(r, metric) else { continue };
        if let Some(cell) = sum.get_mut(at(1)).and_then(|row| row.get_mut(at(0))) {
            cell.0 += value;
            cell.1 += 1;
        }
    }
    sum.into_iter()
        .map(|row| row.into_iter().map(|(s, n)| if n == 0 { f64::NAN } else { s / f64::from(n) }).collect())
        .collect()
}

/// The mean of `metric` over the seeds at each point of a random design, in point order: the
/// point's values (one per range) and the mean.
pub fn point_means(sweep: &Sweep, rows: &[Row], metric: &str) -> Vec<(Vec<f64>, f64)> {
    let seeds = usize::try_from(sweep.seeds.max(1)).unwrap_or(usize::MAX);
    let mut points: BTreeMap<usize, (Vec<f64>, f64, u32)> = BTreeMap::new();
    for r in rows {
        let values = r.point.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect();
        let p = points.entry(r.index / seeds).or_insert((values, 0.0, 0));
        if let Some(v) = metric_value(r, metric) {
            p.1 += v;
            p.2 += 1;
        }
    }
    points.into_values().map(|(x, s, n)| (x, if n == 0 { f64::NAN } else { s / f64::from(n) })).collect()
}

/// The PNG of `metric`'s mean over the seeds: a heatmap of a grid ([`heatmap`]), a scatter of
/// a random design ([`scatter`]).
pub fn plot(sweep: &Sweep, rows: &[Row], metric: &str, path: &Path) -> Result<(), SweepError> {
    if sweep.random.is_some() {
        scatter(sweep, rows, metric, path)
    } else {
        heatmap(sweep, rows, metric, path)
    }
}
/// A heatmap PNG of `metric`'s mean over the seeds on the first two axes, each cell labelled.
pub fn heatmap(sweep: &Sweep, rows: &[Row], metric: &str, path: &Path) -> Result<(), SweepError> {
    let fail = |e: &dyn std::fmt::Display| SweepError::Output(format!("{}: {e}", path.display()));
    register_font("sans-serif", FontStyle::Normal, super::plot::FONT)
        .map_err(|_| fail(&"the shipped font does not parse"))?;
    let means = cell_means(sweep, rows, metric);
    let (ny, nx) = (means.len(), means.first().map_or(0, Vec::len));
    let finite: Vec<f64> = means.iter().flatten().copied().filter(|v| v.is_finite()).collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let root = BitMapBackend::new(path, (160 + 110 * nx as u32, 140 + 70 * ny as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let title = format!("{}: mean {metric} over {} seeds", sweep.scenario, sweep.seeds);
    let x_label = sweep.axes.first().map_or("", |a| a.key.as_str());
    let y_label = sweep.axes.get(1).map_or("", |a| a.key.as_str());
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(45)
        .y_label_area_size(90)
        .build_cartesian_2d((0..nx).into_segmented(), (0..ny).into_segmented())
        .map_err(|e| fail(&e))?;
    let label = |axis: usize| {
        move |k: &SegmentValue<usize>| match k {
            SegmentValue::CenterOf(k) => {
                sweep.axes.get(axis).and_then(|a| a.values.get(*k)).cloned().unwrap_or_default()
            }
            _ => String::new(),
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(&label(0))
        .y_label_formatter(&label(1))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| fail(&e))?;
    let span = if hi > lo { hi - lo } else { 1.0 };
    let cells = means.iter().enumerate().flat_map(|(y, row)| row.iter().enumerate().map(move |(x, v)| (x, y, *v)));
    chart
        .draw_series(cells.clone().map(|(x, y, v)| {
            let c = if v.is_finite() { ViridisRGB::get_color((v - lo) / span) } else { RGBColor(200, 200, 200) };
            let corner = |x: usize, y: usize| (SegmentValue::Exact(x), SegmentValue::Exact(y));
            Rectangle::new([corner(x, y), corner(x + 1, y + 1)], c.filled())
        }))
        .map_err(|e| fail(&e))?;
    let style = ("sans-serif", 14).into_font().color(&WHITE).pos(Pos::new(HPos::Center, VPos::Center));
    chart
        .draw_series(cells.map(|(x, y, v)| {
            Text::new(format!("{v:.4}"), (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y)), style.clone())
        }))
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}

/// A scatter PNG of a random design: each point at its first two ranges' values, coloured by
/// `metric`'s mean over the seeds on a colour bar; with one range, the mean (and each seed's
/// value, in grey) against the value.
pub fn scatter(sweep: &Sweep, rows: &[Row], metric: &str, path: &Path) -> Result<(), SweepError> {
    let fail = |e: &dyn std::fmt::Display| SweepError::Output(format!("{}: {e}", path.display()));
    let design = sweep.random.as_ref().ok_or_else(|| fail(&"a scatter plots a random design"))?;
    let xr = design.ranges.first().ok_or_else(|| fail(&"the design has no range"))?;
    register_font("sans-serif", FontStyle::Normal, super::plot::FONT)
        .map_err(|_| fail(&"the shipped font does not parse"))?;
    let means = point_means(sweep, rows, metric);
    let finite: Vec<f64> = means.iter().map(|m| m.1).filter(|v| v.is_finite()).collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if finite.is_empty() {
        (0.0, 1.0)
    } else if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, lo + 0.5)
    };
    let colour = |v: f64| {
        if v.is_finite() {
            ViridisRGB::get_color((v - lo) / (hi - lo))
        } else {
            RGBColor(200, 200, 200)
        }
    };
    let title = format!("{}: mean {metric} over {} seeds, {} points", sweep.scenario, sweep.seeds, design.points);
    let root = BitMapBackend::new(path, (820, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(&e))?;
    let Some(yr) = design.ranges.get(1) else {
        let pad = 0.05 * (hi - lo);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(xr.lo..xr.hi, (lo - pad)..(hi + pad))
            .map_err(|e| fail(&e))?;
        chart
            .configure_mesh()
            .x_desc(xr.key.as_str())
            .y_desc(format!("mean {metric}"))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(|e| fail(&e))?;
        let each = rows.iter().filter_map(|r| Some((r.point.first()?.parse::<f64>().ok()?, metric_value(r, metric)?)));
        chart
            .draw_series(each.map(|(x, v)| Circle::new((x, v), 2, RGBColor(170, 170, 170).filled())))
            .map_err(|e| fail(&e))?;
        let points = means.iter().filter_map(|(p, v)| Some((*p.first()?, *v)));
        chart.draw_series(points.map(|(x, v)| Circle::new((x, v), 5, BLUE.filled()))).map_err(|e| fail(&e))?;
        return root.present().map_err(|e| fail(&e));
    };
    let (main, bar) = root.split_horizontally(690);
    let mut chart = ChartBuilder::on(&main)
        .caption(title, ("sans-serif", 18))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(80)
        .build_cartesian_2d(xr.lo..xr.hi, yr.lo..yr.hi)
        .map_err(|e| fail(&e))?;
    chart
        .configure_mesh()
        .x_desc(xr.key.as_str())
        .y_desc(yr.key.as_str())
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(|e| fail(&e))?;
    let points = means.iter().filter_map(|(p, v)| Some((*p.first()?, *p.get(1)?, *v)));
    chart.draw_series(points.map(|(x, y, v)| Circle::new((x, y), 7, colour(v).filled()))).map_err(|e| fail(&e))?;
    let mut legend = ChartBuilder::on(&bar)
        .margin_top(48)
        .margin_bottom(60)
        .margin_right(10)
        .right_y_label_area_size(75)
        .build_cartesian_2d(0.0..1.0, lo..hi)
        .map_err(|e| fail(&e))?;
    legend
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_desc(metric)
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(|e| fail(&e))?;
    let steps = 100;
    let band = |k: usize| lo + (hi - lo) * k as f64 / steps as f64;
    legend
        .draw_series((0..steps).map(|k| Rectangle::new([(0.0, band(k)), (1.0, band(k + 1))], colour(band(k)).filled())))
        .map_err(|e| fail(&e))?;
    root.present().map_err(|e| fail(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep() -> Sweep {
        Sweep {
            scenario: "lift-10kg-2dof".into(),
            fixed: vec!["duration_s=4".into(), "lift_start_s=1".into(), "settle_s=1".into()],
            axes: vec![
                Axis::parse("plant_body_mass_scale=0.9,1.1").unwrap_or_else(|e| panic!("{e}")),
                Axis::parse("plant_drive_delay_ms=0:8:3").unwrap_or_else(|e| panic!("{e}")),
            ],
            random: None,
            seeds: 2,
        }
    }

    fn design(points: usize, seed: u64) -> Design {
        let ranges = vec![
            Range::parse("plant_body_mass_scale=0.8:1.2").unwrap_or_else(|e| panic!("{e}")),
            Range::parse("plant_drive_delay_ms=0:8").unwrap_or_else(|e| panic!("{e}")),
        ];
        Design { ranges, points, seed }
    }

    fn random(points: usize, seed: u64, seeds: u64) -> Sweep {
        Sweep { axes: Vec::new(), random: Some(design(points, seed)), seeds, ..sweep() }
    }

    #[test]
    fn a_tick_that_returns_false_stops_the_sweep_and_it_resumes_from_the_journal() {
        let s = random(3, 2, 1);
        let dir = std::env::temp_dir().join(format!("ballbot-sweep-stop-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let out = dir.join("stop.csv");
        let mut journal = Journal::open(s.clone(), &out).unwrap_or_else(|e| panic!("{e}"));
        let stopped = run_journal_while(&mut journal, 1, &|done, _| done < 1);
        assert!(matches!(stopped, Err(SweepError::Interrupted { done: 1, rows: 3 })), "{stopped:?}");
        drop(journal);
        let mut journal = Journal::open(s, &out).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(journal.done(), 1, "the finished row is journalled");
        run_journal_while(&mut journal, 1, &|_, _| true).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(journal.finish().map(|rows| rows.len()).ok(), Some(3));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn axes_parse_as_lists_or_ranges_and_bad_ones_are_named() {
        let values = |t: &str| Axis::parse(t).map(|a| a.values).map_err(|e| e.to_string());
        assert_eq!(values("a=0:1:3"), Ok(vec!["0".to_owned(), "0.5".to_owned(), "1".to_owned()]));
        assert_eq!(values("seed_like=1,2"), Ok(vec!["1".to_owned(), "2".to_owned()]));
        for bad in ["a", "=1,2", "a=", "a=1,,2", "a=0:1:1", "a=0:x:3", "a=0:1:2:3"] {
            assert!(values(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_sweep_is_the_grid_times_the_seeds_and_resumes_bit_for_bit_where_it_stopped() {
        let s = sweep();
        let rows = s.rows().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rows.len(), 2 * 3 * 2);
        assert_eq!(rows[0], (vec!["0.9".to_owned(), "0".to_owned()], 0));
        assert_eq!(rows[11], (vec!["1.1".to_owned(), "8".to_owned()], 1));
        let dir = std::env::temp_dir().join(format!("ballbot-sweep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let out = dir.join("sweep.csv");
        let whole = run_local(&s, &out, 2, &|_, _| {}).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(whole.len(), 12);
        // Interrupted after 5 rows and a line cut short: the resumed sweep runs the other 7 and
        // its table is the whole one's.
        let journal = std::fs::read_to_string(journal_path(&out)).unwrap_or_else(|e| panic!("{e}"));
        let lines: Vec<&str> = journal.lines().collect();
        // Forged lines besides: a row beyond the sweep's, and row 7 under another point; neither
        // is taken, so row 7 runs and the table is still the whole one's.
        let forged = [
            r#"{"index": 999, "point": ["9", "9"], "seed": 0, "metrics": {"fell": true}}"#,
            r#"{"index": 7, "point": ["9", "9"], "seed": 1, "metrics": {"fell": true}}"#,
        ];
        let cut = format!("{}\n{}\n{}", lines[..6].join("\n"), forged.join("\n"), &lines[6][..10]);
        std::fs::write(journal_path(&out), cut).unwrap_or_else(|e| panic!("{e}"));
        let ran = std::sync::atomic::AtomicUsize::new(0);
        let resumed = run_local(&s, &out, 1, &|done, _| {
            ran.store(done, std::sync::atomic::Ordering::Relaxed);
        })
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(resumed, whole, "bit for bit, in grid order, on 1 thread as on 2");
        assert_eq!(ran.load(std::sync::atomic::Ordering::Relaxed), 12);
        write_csv(&s, &resumed, &out).unwrap_or_else(|e| panic!("{e}"));
        let table = std::fs::read_to_string(&out).unwrap_or_else(|e| panic!("{e}"));
        assert!(table.starts_with("plant_body_mass_scale,plant_drive_delay_ms,seed,"), "{table}");
        assert_eq!(table.lines().count(), 13);
        let means = cell_means(&s, &resumed, "ball_error_steady_m");
        assert_eq!((means.len(), means[0].len()), (3, 2));
        assert!(means.iter().flatten().all(|m| m.is_finite() && *m > 0.0));
        heatmap(&s, &resumed, "ball_error_steady_m", &dir.join("sweep.png")).unwrap_or_else(|e| panic!("{e}"));
        assert!(std::fs::metadata(dir.join("sweep.png")).map(|m| m.len() > 1000).unwrap_or(false));
        // Another sweep does not take this one's journal.
        let other = Sweep { seeds: 3, ..sweep() };
        assert!(matches!(run_local(&other, &out, 1, &|_, _| {}), Err(SweepError::Journal { .. })));
    }

    #[test]
    fn ranges_parse_as_lo_hi_and_bad_ones_are_named() {
        assert_eq!(Range::parse("a=-1:2.5").ok(), Some(Range { key: "a".into(), lo: -1.0, hi: 2.5 }));
        for bad in ["a", "=0:1", "a=1", "a=1:1", "a=2:1", "a=0:x", "a=0:inf", "a=0:1:3"] {
            assert!(matches!(Range::parse(bad), Err(SweepError::Range(t)) if t == bad), "{bad}");
        }
    }

    #[test]
    fn a_latin_hypercube_is_fixed_by_its_seed_stays_in_range_and_fills_every_stratum_once() {
        let d = design(50, 7);
        let a = d.samples();
        assert_eq!(a, design(50, 7).samples(), "the same seed, the same points");
        assert_ne!(a, design(50, 8).samples(), "another seed, other points");
        assert_eq!(a.len(), 50);
        for (k, r) in d.ranges.iter().enumerate() {
            let mut strata: Vec<usize> = a
                .iter()
                .map(|p| {
                    assert!((r.lo..=r.hi).contains(&p[k]), "{} = {} outside {}..{}", r.key, p[k], r.lo, r.hi);
                    (((p[k] - r.lo) / (r.hi - r.lo) * 50.0).floor() as usize).min(49)
                })
                .collect();
            strata.sort_unstable();
            assert_eq!(strata, (0..50).collect::<Vec<_>>(), "{}: one sample per stratum", r.key);
        }
        // The ranges are not paired in order (the strata are dealt at random).
        let paired = a.iter().filter(|p| ((p[0] - 0.8) / 0.4 * 50.0).floor() == (p[1] / 8.0 * 50.0).floor()).count();
        assert!(paired < 10, "{paired}");
    }

    #[test]
    fn a_random_design_is_its_points_times_the_seeds_described_in_full_by_its_identity() {
        let s = random(3, 11, 2);
        let rows = s.rows().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rows.len(), 6);
        let samples = design(3, 11).samples();
        for (i, (point, seed)) in rows.iter().enumerate() {
            assert_eq!(*seed, i as u64 % 2);
            let values: Vec<f64> = point.iter().map(|v| v.parse().unwrap_or(f64::NAN)).collect();
            assert_eq!(values, samples[i / 2], "the text of a value parses back to its bits");
        }
        assert_eq!(s.keys(), vec!["plant_body_mass_scale", "plant_drive_delay_ms"]);
        for s in [s, sweep()] {
            let back = Sweep::from_identity(&s.identity()).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(back, s);
        }
        assert!(matches!(Sweep::from_identity(&json!({ "scenario": 1 })), Err(SweepError::Spec(_))));
        let mixed = Sweep { random: Some(design(3, 1)), ..sweep() };
        assert!(matches!(mixed.rows(), Err(SweepError::Mixed)));
        assert!(matches!(random(0, 1, 1).rows(), Err(SweepError::Design { points: 0, .. })));
        let out_of_range = Sweep {
            random: Some(Design {
                ranges: vec![Range { key: "payload_kg".into(), lo: -5.0, hi: 1.0 }],
                points: 4,
                seed: 0,
            }),
            ..random(1, 1, 1)
        };
        assert!(matches!(out_of_range.rows(), Err(SweepError::Scenario(_))));
    }

    #[test]
    fn a_random_sweep_journals_its_design_and_plots_a_scatter() {
        let dir = std::env::temp_dir().join(format!("ballbot-sweep-random-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let out = dir.join("random.csv");
        let s = random(3, 5, 1);
        let rows = run_local(&s, &out, 2, &|_, _| {}).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rows.len(), 3);
        write_csv(&s, &rows, &out).unwrap_or_else(|e| panic!("{e}"));
        let table = std::fs::read_to_string(&out).unwrap_or_else(|e| panic!("{e}"));
        let first = table.lines().nth(1).unwrap_or_default();
        assert!(first.starts_with(&format!("{},{},0,", rows[0].point[0], rows[0].point[1])), "{first}");
        let means = point_means(&s, &rows, "ball_error_max_m");
        assert_eq!(means.len(), 3);
        assert!(means.iter().all(|(p, m)| p.len() == 2 && m.is_finite()));
        for (one, name) in [(false, "two.png"), (true, "one.png")] {
            let mut s = s.clone();
            if let (true, Some(d)) = (one, s.random.as_mut()) {
                d.ranges.truncate(1);
            }
            plot(&s, &rows, "ball_error_max_m", &dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
            assert!(std::fs::metadata(dir.join(name)).map(|m| m.len() > 1000).unwrap_or(false));
        }
        // Another design seed is another sweep; the same one resumes with nothing to run.
        assert!(matches!(run_local(&random(3, 6, 1), &out, 1, &|_, _| {}), Err(SweepError::Journal { .. })));
        let journal = Journal::open(s.clone(), &out).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((journal.done(), journal.total(), journal.todo().len()), (3, 3, 0));
    }

    #[test]
    fn a_journal_takes_each_row_once_and_finishes_only_when_all_are_in() {
        let dir = std::env::temp_dir().join(format!("ballbot-sweep-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let out = dir.join("j.csv");
        let mut j = Journal::open(random(2, 1, 1), &out).unwrap_or_else(|e| panic!("{e}"));
        let todo = j.todo();
        assert_eq!(todo.iter().map(|t| t.0).collect::<Vec<_>>(), vec![0, 1]);
        let m: Metrics = [("x".to_owned(), Metric::Number(0.1 + 0.2))].into_iter().collect();
        j.record(1, m.clone()).unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(j.record(1, m.clone()), Err(SweepError::Row { index: 1, rows: 2 })));
        assert!(matches!(j.record(2, m.clone()), Err(SweepError::Row { index: 2, .. })));
        drop(j);
        let mut j = Journal::open(random(2, 1, 1), &out).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(j.todo().iter().map(|t| t.0).collect::<Vec<_>>(), vec![0], "row 1 resumed");
        j.record(0, m.clone()).unwrap_or_else(|e| panic!("{e}"));
        let rows = j.finish().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(rows[1].metrics, m, "a journalled number keeps its bits");
        let unfinished = Journal::open(random(2, 2, 1), &dir.join("k.csv")).unwrap_or_else(|e| panic!("{e}"));
        assert!(matches!(unfinished.finish(), Err(SweepError::Unfinished { missing: 2, rows: 2 })));
        // A table in a directory not made yet: the directory is made.
        assert!(Journal::open(random(2, 1, 1), &dir.join("new").join("j.csv")).is_ok());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
