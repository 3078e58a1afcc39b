//! Sweeps (`ballbot sweep NAME`): one scenario over a grid of parameter values (any scenario
//! parameter, the plant's model errors included) times noise seeds, one row per run. Rows are
//! independent and seeded, so a row's metrics do not depend on where or in which order it ran.
//! The local backend runs them on every core (rayon); each finished row is appended to a journal
//! beside the table at once, so that an interrupted sweep resumes where it stopped. The table is
//! a CSV in grid order; a heatmap PNG shows the mean of one metric over the seeds.

use std::collections::BTreeMap;
use std::fs::OpenOptions;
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

/// A sweep: scenario `scenario` with `fixed` overrides, over the grid of `axes` (every
/// combination), each point with seeds `0..seeds`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sweep {
    pub scenario: String,
    pub fixed: Vec<String>,
    pub axes: Vec<Axis>,
    pub seeds: u64,
}

/// One run of the sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    /// Its place in grid order (points outer, seeds inner).
    pub index: usize,
    /// The axes' values, in axis order.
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
    #[error("the sweep has {rows} rows; at most {max}")]
    TooLarge { rows: usize, max: usize },
    #[error("{path}: {reason}")]
    Journal { path: String, reason: String },
    #[error("{0}")]
    Output(String),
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

impl Sweep {
    /// Every row to run, in grid order, each override checked against the scenario's
    /// parameters before anything runs.
    pub fn rows(&self) -> Result<Vec<(Vec<String>, u64)>, SweepError> {
        let def = find(&self.scenario).ok_or_else(|| ScenarioError::UnknownScenario {
            name: self.scenario.clone(),
            valid: super::CATALOG.iter().map(|d| d.name.to_owned()).collect(),
        })?;
        let mut points: Vec<Vec<String>> = vec![Vec::new()];
        for axis in &self.axes {
            points = points
                .into_iter()
                .flat_map(|p| axis.values.iter().map(move |v| [p.clone(), vec![v.clone()]].concat()))
                .collect();
        }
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

    fn overrides(&self, point: &[String]) -> Vec<String> {
        let mut o = self.fixed.clone();
        o.extend(self.axes.iter().zip(point).map(|(a, v)| format!("{}={v}", a.key)));
        o
    }

    /// The metrics of one row.
    pub fn run_row(&self, point: &[String], seed: u64) -> Result<Metrics, ScenarioError> {
        let options = RunOptions { seed: Some(seed), ..RunOptions::default() };
        Ok(run(&self.scenario, &self.overrides(point), &options)?.metrics)
    }

    /// What identifies the sweep in its journal.
    fn identity(&self) -> Json {
        let axes: Vec<Json> = self.axes.iter().map(|a| json!({ "key": a.key, "values": a.values })).collect();
        json!({ "scenario": self.scenario, "fixed": self.fixed, "axes": axes, "seeds": self.seeds })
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
fn resume(sweep: &Sweep, journal: &Path) -> Result<BTreeMap<usize, Row>, SweepError> {
    let fail = |reason: String| SweepError::Journal { path: journal.display().to_string(), reason };
    let Ok(file) = std::fs::File::open(journal) else { return Ok(BTreeMap::new()) };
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
        let point = point.iter().filter_map(|p| p.as_str().map(str::to_owned)).collect();
        let index = usize::try_from(index).unwrap_or(usize::MAX);
        done.insert(index, Row { index, point, seed, metrics: metrics_of(&v["metrics"]) });
    }
    Ok(done)
}

/// Run `sweep` on `jobs` threads (0: every core), resuming from the journal of `out`; `tick`
/// is called after each row with (rows done, rows in all). Returns every row in grid order.
pub fn run_local(
    sweep: &Sweep,
    out: &Path,
    jobs: usize,
    tick: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<Row>, SweepError> {
    let rows = sweep.rows()?;
    let journal = journal_path(out);
    let mut done = resume(sweep, &journal)?;
    let fail = |e: std::io::Error| SweepError::Journal { path: journal.display().to_string(), reason: e.to_string() };
    let mut file = OpenOptions::new().create(true).append(true).open(&journal).map_err(fail)?;
    if done.is_empty() {
        file.set_len(0).map_err(fail)?;
        writeln!(file, "{}", sweep.identity()).map_err(fail)?;
    }
    let file = Mutex::new(file);
    let total = rows.len();
    let count = std::sync::atomic::AtomicUsize::new(done.len());
    tick(done.len(), total);
    let todo: Vec<(usize, &(Vec<String>, u64))> =
        rows.iter().enumerate().filter(|(i, _)| !done.contains_key(i)).collect();
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(jobs).build().map_err(|e| SweepError::Output(e.to_string()))?;
    let fresh: Vec<Row> = pool.install(|| {
        todo.par_iter()
            .map(|(index, (point, seed))| {
                let metrics = sweep.run_row(point, *seed)?;
                let row = Row { index: *index, point: point.clone(), seed: *seed, metrics };
                let line = json!({ "index": row.index, "point": row.point, "seed": row.seed, "metrics": metrics_json(&row.metrics) });
                let mut f = file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                writeln!(f, "{line}").and_then(|()| f.flush()).map_err(fail)?;
                drop(f);
                tick(count.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, total);
                Ok(row)
            })
            .collect::<Result<Vec<Row>, SweepError>>()
    })?;
    done.extend(fresh.into_iter().map(|r| (r.index, r)));
    Ok(done.into_values().collect())
}

/// The table: the axes, the seed, then every metric (flags as 0/1), one row per run in grid
/// order.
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
        sweep.axes.iter().map(|a| a.key.clone()).chain(["seed".to_owned()]).chain(keys.iter().cloned()).collect();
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
        let value = match r.metrics.get(metric) {
            Some(Metric::Number(x)) => *x,
            Some(Metric::Flag(b)) => f64::from(u8::from(*b)),
            None => continue,
        };
        if let Some(cell) = sum.get_mut(at(1)).and_then(|row| row.get_mut(at(0))) {
            cell.0 += value;
            cell.1 += 1;
        }
    }
    sum.into_iter()
        .map(|row| row.into_iter().map(|(s, n)| if n == 0 { f64::NAN } else { s / f64::from(n) }).collect())
        .collect()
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
            seeds: 2,
        }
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
        let cut = format!("{}\n{}", lines[..6].join("\n"), &lines[6][..10]);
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
}
