//! `ballbot sweep NAME`: a scenario over a grid of parameters times seeds on every core, with a
//! progress bar, resumable, into a CSV table and a heatmap PNG.

use std::io::Write;
use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};

use super::{EXIT_BAD_INPUT, EXIT_OK};
use crate::scenario::sweep::{heatmap, run_local, write_csv, Axis, Sweep};

/// What `ballbot sweep` was asked.
pub struct Args<'a> {
    pub name: &'a str,
    pub grid: &'a [String],
    pub seeds: u64,
    pub set: &'a [String],
    pub out: &'a Path,
    pub heatmap: Option<&'a str>,
    pub jobs: usize,
    pub quiet: bool,
}

pub fn run(a: &Args<'_>, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let axes: Result<Vec<Axis>, _> = a.grid.iter().map(|g| Axis::parse(g)).collect();
    let axes = match axes {
        Ok(axes) => axes,
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let sweep = Sweep { scenario: a.name.to_owned(), fixed: a.set.to_vec(), axes, seeds: a.seeds };
    let bar = if a.quiet { ProgressBar::hidden() } else { ProgressBar::new(0) };
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} rows, {elapsed} elapsed, {eta} left")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("sweep {}", a.name));
    let tick = |done: usize, total: usize| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    };
    let rows = match run_local(&sweep, a.out, a.jobs, &tick) {
        Ok(rows) => rows,
        Err(e) => {
            bar.abandon();
            let _ = writeln!(err, "error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    bar.finish();
    if let Err(e) = write_csv(&sweep, &rows, a.out) {
        let _ = writeln!(err, "error: {e}");
        return EXIT_BAD_INPUT;
    }
    let _ = writeln!(out, "{}: {} rows", a.out.display(), rows.len());
    if let Some(metric) = a.heatmap {
        let png = a.out.with_extension("png");
        if let Err(e) = heatmap(&sweep, &rows, metric, &png) {
            let _ = writeln!(err, "error: {e}");
            return EXIT_BAD_INPUT;
        }
        let _ = writeln!(out, "{}: mean {metric} over {} seeds", png.display(), a.seeds);
    }
    EXIT_OK
}
