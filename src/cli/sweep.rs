//! `ballbot sweep NAME`: a scenario over a grid of parameters, or a random design of their
//! ranges, times seeds, on every core or on a Ray cluster, with a progress bar, resumable, into
//! a CSV table and a PNG.

use std::ffi::{OsStr, OsString};
use std::io::Write;
use std::path::Path;
use std::process::{Command, Stdio};

use indicatif::{ProgressBar, ProgressStyle};

use super::{EXIT_BAD_INPUT, EXIT_OK};
use crate::scenario::sweep::{plot, run_local, write_csv, Axis, Design, Range, Sweep, SweepError};

/// Where the rows run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// Threads of this process (rayon).
    Local,
    /// Tasks on a Ray cluster, driven by `python3 -m ballbot._ray`.
    Ray,
}

/// What `ballbot sweep` was asked.
pub struct Args<'a> {
    pub name: &'a str,
    pub grid: &'a [String],
    pub random: &'a [String],
    pub points: Option<usize>,
    pub design_seed: u64,
    pub seeds: u64,
    pub set: &'a [String],
    pub out: &'a Path,
    pub heatmap: Option<&'a str>,
    pub jobs: usize,
    pub backend: Backend,
    pub address: Option<&'a str>,
    pub quiet: bool,
}

/// The environment variable naming the Python interpreter of `--backend ray`.
pub const PYTHON_ENV: &str = "BALLBOT_PYTHON";

fn plan(a: &Args<'_>) -> Result<Sweep, SweepError> {
    let axes = a.grid.iter().map(|g| Axis::parse(g)).collect::<Result<Vec<_>, _>>()?;
    let random = if a.random.is_empty() {
        None
    } else {
        let ranges = a.random.iter().map(|r| Range::parse(r)).collect::<Result<Vec<_>, _>>()?;
        Some(Design { ranges, points: a.points.unwrap_or(0), seed: a.design_seed })
    };
    let sweep = Sweep { scenario: a.name.to_owned(), fixed: a.set.to_vec(), axes, random, seeds: a.seeds };
    sweep.rows()?;
    Ok(sweep)
}

pub fn run(a: &Args<'_>, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    if a.address.is_some() && a.backend == Backend::Local {
        let _ = writeln!(err, "error: --address names a Ray cluster: it needs --backend ray");
        return EXIT_BAD_INPUT;
    }
    let sweep = match plan(a) {
        Ok(sweep) => sweep,
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    match a.backend {
        Backend::Local => local(&sweep, a, out, err),
        Backend::Ray => {
            let python = std::env::var_os(PYTHON_ENV).unwrap_or_else(|| OsString::from("python3"));
            ray(&python, &sweep, a, out, err)
        }
    }
}

fn local(sweep: &Sweep, a: &Args<'_>, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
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
    let rows = match run_local(sweep, a.out, a.jobs, &tick) {
        Ok(rows) => rows,
        Err(e) => {
            bar.abandon();
            let _ = writeln!(err, "error: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    bar.finish();
    if let Err(e) = write_csv(sweep, &rows, a.out) {
        let _ = writeln!(err, "error: {e}");
        return EXIT_BAD_INPUT;
    }
    let _ = writeln!(out, "{}: {} rows", a.out.display(), rows.len());
    if let Some(metric) = a.heatmap {
        let png = a.out.with_extension("png");
        if let Err(e) = plot(sweep, &rows, metric, &png) {
            let _ = writeln!(err, "error: {e}");
            return EXIT_BAD_INPUT;
        }
        let _ = writeln!(out, "{}: mean {metric} over {} seeds", png.display(), a.seeds);
    }
    EXIT_OK
}

/// Finds the modules `--backend ray` needs without importing them (ray takes seconds to
/// import): prints the missing ones and exits 3 if any is.
const PROBE: &str = "import importlib.util as u, sys\n\
    missing = [n for n in ('ballbot', 'ray') if u.find_spec(n) is None]\n\
    print(' '.join(missing))\n\
    sys.exit(3 if missing else 0)";

/// Run the sweep on Ray through the Python driver (`ballbot._ray`) of interpreter `python`,
/// which holds the same plan and journal through the bindings: it is handed the sweep's
/// identity, the table and the options, prints the progress itself, and its exit code is
/// this one's.
fn ray(python: &OsStr, sweep: &Sweep, a: &Args<'_>, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let shown = python.to_string_lossy().into_owned();
    match Command::new(python).args(["-c", PROBE]).stdin(Stdio::null()).output() {
        Err(e) => {
            let _ = writeln!(
                err,
                "error: --backend ray runs its rows through Python, and `{shown}` cannot be run ({e}); \
                 install Python 3 or name the interpreter in {PYTHON_ENV}"
            );
            return EXIT_BAD_INPUT;
        }
        Ok(o) if !o.status.success() => {
            let missing = String::from_utf8_lossy(&o.stdout).trim().to_owned();
            let why = if missing.is_empty() {
                format!("it failed: {}", String::from_utf8_lossy(&o.stderr).trim())
            } else {
                format!("it lacks the Python packages {missing} (pip install './bindings[ray]' in this repository)")
            };
            let _ = writeln!(err, "error: --backend ray runs its rows through `{shown}`, and {why}");
            return EXIT_BAD_INPUT;
        }
        Ok(_) => {}
    }
    let mut cmd = Command::new(python);
    cmd.args(["-m", "ballbot._ray", "--spec"]).arg(sweep.identity().to_string()).arg("--out").arg(a.out).args([
        "--jobs",
        &a.jobs.to_string(),
        "--expect-version",
        env!("CARGO_PKG_VERSION"),
    ]);
    if let Some(metric) = a.heatmap {
        cmd.args(["--heatmap", metric]);
    }
    if let Some(address) = a.address {
        cmd.args(["--address", address]);
    }
    if a.quiet {
        cmd.arg("--quiet");
    }
    let output = match cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::inherit()).output() {
        Ok(o) => o,
        Err(e) => {
            let _ = writeln!(err, "error: `{shown} -m ballbot._ray` could not be run: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let _ = out.write_all(&output.stdout);
    match output.status.code() {
        Some(0) => EXIT_OK,
        Some(code) => u8::try_from(code).unwrap_or(1),
        None => {
            let _ = writeln!(err, "error: `{shown} -m ballbot._ray` was killed ({})", output.status);
            1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(backend: Backend, address: Option<&'static str>) -> Args<'static> {
        Args {
            name: "lift-10kg-2dof",
            grid: &[],
            random: &[],
            points: None,
            design_seed: 0,
            seeds: 1,
            set: &[],
            out: Path::new("/nonexistent/sweep.csv"),
            heatmap: None,
            jobs: 1,
            backend,
            address,
            quiet: true,
        }
    }

    #[test]
    fn the_ray_backend_without_python_ballbot_or_ray_says_what_is_missing_as_bad_input() {
        let a = args(Backend::Ray, None);
        let sweep = plan(&a).unwrap_or_else(|e| panic!("{e}"));
        let (mut out, mut err) = (Vec::new(), Vec::new());
        assert_eq!(ray(OsStr::new("/nonexistent/python3"), &sweep, &a, &mut out, &mut err), EXIT_BAD_INPUT);
        let said = String::from_utf8_lossy(&err).into_owned();
        assert!(said.contains("/nonexistent/python3") && said.contains(PYTHON_ENV), "{said}");
        // An interpreter whose probe finds neither package.
        let dir = std::env::temp_dir().join(format!("ballbot-cli-sweep-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let fake = dir.join("python3");
        std::fs::write(&fake, "#!/bin/sh\necho ballbot ray\nexit 3\n").unwrap_or_else(|e| panic!("{e}"));
        let executable = std::os::unix::fs::PermissionsExt::from_mode(0o755);
        std::fs::set_permissions(&fake, executable).unwrap_or_else(|e| panic!("{e}"));
        let mut err = Vec::new();
        assert_eq!(ray(fake.as_os_str(), &sweep, &a, &mut out, &mut err), EXIT_BAD_INPUT);
        let said = String::from_utf8_lossy(&err).into_owned();
        assert!(said.contains("lacks the Python packages ballbot ray") && said.contains("bindings[ray]"), "{said}");
    }

    #[test]
    fn an_address_without_the_ray_backend_and_a_bad_design_are_bad_input() {
        let (mut out, mut err) = (Vec::new(), Vec::new());
        assert_eq!(run(&args(Backend::Local, Some("ray://x:10001")), &mut out, &mut err), EXIT_BAD_INPUT);
        assert!(String::from_utf8_lossy(&err).contains("--address"));
        let random = ["plant_body_mass_scale=0.9:1.1".to_owned()];
        let a = Args { random: &random, ..args(Backend::Ray, None) };
        let mut err = Vec::new();
        assert_eq!(run(&a, &mut out, &mut err), EXIT_BAD_INPUT, "a design without --points");
        assert!(String::from_utf8_lossy(&err).contains("points"));
    }
}
