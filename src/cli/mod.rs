//! The `ballbot` command line: clap definitions and dispatch. The binary (`src/bin/ballbot.rs`)
//! only parses and calls [`run`]; each subcommand's work and formatting lives in its own module
//! so that it can be unit tested without a process.

pub mod log;
pub mod model_info;
pub mod plan;
pub mod sweep;

use std::io::Write;
use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Exit code of a command that ran and succeeded.
pub const EXIT_OK: u8 = 0;
/// Exit code of bad input (an invalid URDF, an unreadable file); clap uses 2 for usage errors.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Command-line tools of the CMU ballbot controller.
#[derive(Debug, Parser)]
#[command(name = "ballbot", version, about, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level subcommands. `plan` and `replay` (SPEC.md §7) join here.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect robot models (URDF).
    Model {
        #[command(subcommand)]
        action: ModelCommand,
    },
    /// The thesis experiments on the simulator.
    Scenario {
        #[command(subcommand)]
        action: ScenarioCommand,
    },
    /// Verify a ballbotd MCAP log, re-run the controllers on its sensor data and report
    /// differences.
    Replay {
        /// The log (`ballbotd --log F.mcap`).
        file: PathBuf,
        /// Replay the ticks before the first gap or damage and report what was skipped,
        /// instead of refusing the log.
        #[arg(long)]
        allow_gaps: bool,
    },
    /// Check and recover MCAP logs.
    Log {
        #[command(subcommand)]
        action: LogCommand,
    },
    /// A scenario over a grid of parameters or a random (Latin-hypercube) design of their
    /// ranges (the plant's model errors included) times noise seeds, on every core or on a Ray
    /// cluster: a CSV table (resumed from its journal after an interruption) and a PNG of one
    /// metric's mean over the seeds.
    Sweep {
        name: String,
        /// An axis of the grid: `key=v1,v2,...` or `key=lo:hi:n` (repeatable; the first two make
        /// the heatmap's columns and rows).
        #[arg(long)]
        grid: Vec<String>,
        /// A range of the random design instead of a grid: `key=lo:hi` (repeatable; the first two
        /// are the scatter's axes).
        #[arg(long, conflicts_with = "grid", requires = "points")]
        random: Vec<String>,
        /// Points of the random design (a Latin hypercube over the --random ranges).
        #[arg(long)]
        points: Option<usize>,
        /// Seed of the random design (the points; the noise seeds are --seeds).
        #[arg(long, default_value_t = 0)]
        design_seed: u64,
        /// Noise seeds per point (0..N).
        #[arg(long, default_value_t = 10)]
        seeds: u64,
        /// A fixed override: key=value (repeatable).
        #[arg(long)]
        set: Vec<String>,
        /// The CSV table to write.
        #[arg(long)]
        out: PathBuf,
        /// The metric whose mean over the seeds the PNG shows (written beside the table, .png).
        #[arg(long)]
        heatmap: Option<String>,
        /// Threads (0: every core); on a local Ray, its CPUs (0: every core).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Where the rows run: `local` (threads) or `ray` (a Ray cluster, through Python:
        /// `pip install ./bindings[ray]`; the interpreter is $BALLBOT_PYTHON, else python3).
        #[arg(long, value_enum, default_value_t = sweep::Backend::Local)]
        backend: sweep::Backend,
        /// The Ray cluster to join (`ray.init(address=...)`); without it a local Ray is started.
        #[arg(long)]
        address: Option<String>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// The motor-driver link's key (crates/io/PROTOCOL.md v3, authentication).
    Link {
        #[command(subcommand)]
        action: LinkCommand,
    },
    /// Solve a whole-body plan (thesis 6.3.1) from a TOML task file.
    Plan {
        /// Task file (horizon, dt, weights, targets, payload_kg, limits, q0, v0).
        task: PathBuf,
        /// Robot variant: 7dof or 2dof.
        #[arg(long, default_value = "7dof")]
        variant: String,
        /// Write the plan to an MCAP file (one message per knot).
        #[arg(long)]
        mcap: Option<PathBuf>,
        /// Write a PNG of the centroidal momentum, end-effector paths, ball and lean.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Print the summary as one line of JSON.
        #[arg(long)]
        json: bool,
    },
    /// Print the balancing gains designed from the linearised model and the closed-loop poles.
    Gains {
        /// Robot variant: 7dof or 2dof.
        #[arg(long, default_value = "7dof")]
        variant: String,
    },
}

/// `ballbot scenario ...`
#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// List the scenarios with their thesis section and target figure.
    List {
        /// Also list every scenario's parameters.
        #[arg(long)]
        params: bool,
    },
    /// Run a scenario and print its metrics.
    Run {
        name: String,
        /// Override a parameter: key=value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Sensor noise seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Print the metrics as JSON (the default prints a table).
        #[arg(long)]
        json: bool,
        /// Write an MCAP log of every tick.
        #[arg(long)]
        mcap: Option<PathBuf>,
        /// Write a PNG plot.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// No progress on stderr.
        #[arg(long)]
        quiet: bool,
    },
}

/// `ballbot log ...`
#[derive(Debug, Subcommand)]
pub enum LogCommand {
    /// Verify a log: record framing, chunk and section CRCs, the summary's counts.
    Check { file: PathBuf },
    /// Rewrite a killed or damaged log's readable messages as a new, whole MCAP (footer,
    /// summary, indexes) that the standard readers open.
    Recover {
        file: PathBuf,
        /// Where to write it (default: FILE with `.recovered.mcap`); never overwritten.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

/// `ballbot link ...`
#[derive(Debug, Subcommand)]
pub enum LinkCommand {
    /// Make a new link key: 16 bytes of the OS's entropy as 32 hex digits, in a new file of
    /// mode 0600 (never overwritten). Give the boards the same key.
    Keygen { file: PathBuf },
    /// Check that a key file is one the daemon accepts (its mode and its form).
    Check { file: PathBuf },
}

/// `ballbot model ...`
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Load a URDF and print its kinematic tree, dimensions, mass and centre of mass.
    Info {
        /// Path of the URDF file.
        urdf: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Run a parsed command, writing results to `out` and errors to `err`; returns the exit code.
/// Write errors (e.g. a closed pipe) are ignored: there is nobody left to tell.
pub fn run(cli: &Cli, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    match &cli.command {
        Command::Model { action: ModelCommand::Info { urdf, json } } => match model_info::ModelInfo::from_file(urdf) {
            Ok(info) => {
                let text = if *json { info.to_json_string() } else { info.to_text() };
                let _ = out.write_all(text.as_bytes());
                let _ = out.flush();
                EXIT_OK
            }
            Err(e) => {
                let _ = writeln!(err, "error: {e}");
                EXIT_BAD_INPUT
            }
        },
        Command::Scenario { action } => scenario_command(action, out, err),
        Command::Gains { variant } => gains(variant, out, err),
        Command::Plan { task, variant, mcap, plot, json } => {
            plan::run(task, variant, mcap.as_deref(), plot.as_deref(), *json, out, err)
        }
        Command::Replay { file, allow_gaps } => replay(file, *allow_gaps, out, err),
        Command::Log { action: LogCommand::Check { file } } => log::check(file, out, err),
        Command::Log { action: LogCommand::Recover { file, out: to } } => log::recover(file, to.as_deref(), out, err),
        Command::Link { action } => link(action, out, err),
        Command::Sweep {
            name,
            grid,
            random,
            points,
            design_seed,
            seeds,
            set,
            out: table,
            heatmap,
            jobs,
            backend,
            address,
            quiet,
        } => {
            let args = sweep::Args {
                name,
                grid,
                random,
                points: *points,
                design_seed: *design_seed,
                seeds: *seeds,
                set,
                out: table,
                heatmap: heatmap.as_deref(),
                jobs: *jobs,
                backend: *backend,
                address: address.as_deref(),
                quiet: *quiet,
            };
            sweep::run(&args, out, err)
        }
    }
}

fn link(action: &LinkCommand, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    use ballbot_io::auth::LinkKey;
    let (result, file, done) = match action {
        LinkCommand::Keygen { file } => (LinkKey::generate(file), file, "a new link key, mode 0600"),
        LinkCommand::Check { file } => (LinkKey::load(file), file, "a valid link key, owner-only"),
    };
    match result {
        Ok(_) => {
            let _ = writeln!(out, "{}: {done}", file.display());
            EXIT_OK
        }
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            EXIT_BAD_INPUT
        }
    }
}

/// Exit code of a replay whose commands differ from the log, or of a log that is damaged
/// or has gaps.
pub const EXIT_REPLAY_DIFFERS: u8 = 3;

fn replay(file: &std::path::Path, allow_gaps: bool, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let options = crate::daemon::replay::ReplayOptions { allow_gaps };
    match crate::daemon::replay::replay(file, options) {
        Ok(r) => {
            let _ = writeln!(out, "replayed {} of the {} ticks of {}", r.ticks, r.logged_ticks, file.display());
            let gaps = !r.problems.is_empty();
            for p in &r.problems {
                let _ = writeln!(out, "skipped: {p}");
            }
            if gaps {
                let missing: u64 = r.missing.iter().map(|(a, b)| b - a + 1).sum();
                let _ = writeln!(
                    out,
                    "not replayed: {} ticks ({missing} missing, {} logged after the first gap)",
                    r.logged_ticks - r.ticks,
                    r.after_gap
                );
            }
            if r.differing == 0 && r.mode_differences == 0 {
                let replayed = if gaps { "every replayed command" } else { "every command" };
                let _ = writeln!(out, "identical: {replayed} bit for bit, every supervisor mode");
                EXIT_OK
            } else {
                let first = r.first_difference.map_or("-".to_owned(), |k| k.to_string());
                let _ = writeln!(
                    out,
                    "DIFFERENT: {} ticks' commands (first at tick {first}, largest {:.3e} N m), {} ticks' modes",
                    r.differing, r.max_difference, r.mode_differences
                );
                EXIT_REPLAY_DIFFERS
            }
        }
        Err(e @ crate::daemon::replay::ReplayError::Damaged { .. }) => {
            let _ = writeln!(err, "error: {e}");
            EXIT_REPLAY_DIFFERS
        }
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            EXIT_BAD_INPUT
        }
    }
}

fn scenario_command(action: &ScenarioCommand, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    use crate::scenario::{self, Metric, RunOptions};
    match action {
        ScenarioCommand::List { params } => {
            for d in &scenario::CATALOG {
                let _ = writeln!(out, "{:26} {:22} {}", d.name, d.thesis, d.summary);
                let _ = writeln!(out, "{:26} {:22} target: {}", "", "", d.target);
                if *params {
                    for (spec, value) in d.params().iter() {
                        let _ = writeln!(
                            out,
                            "{:30} {:>18} = {:<8} {:6} {}",
                            "",
                            spec.key,
                            value.to_string(),
                            spec.unit,
                            spec.help
                        );
                    }
                }
            }
            EXIT_OK
        }
        ScenarioCommand::Run { name, set, seed, json, mcap, plot, quiet } => {
            let options = RunOptions {
                seed: *seed,
                mcap: mcap.clone(),
                plot: plot.clone(),
                progress: !quiet,
                ..RunOptions::default()
            };
            match scenario::run(name, set, &options) {
                Ok(outcome) => {
                    if *json {
                        let mut map = serde_json::Map::new();
                        map.insert("scenario".into(), serde_json::Value::from(outcome.name.clone()));
                        for (k, v) in &outcome.metrics {
                            let value = match v {
                                Metric::Number(x) => serde_json::Number::from_f64(*x)
                                    .map_or(serde_json::Value::Null, serde_json::Value::Number),
                                Metric::Flag(b) => serde_json::Value::Bool(*b),
                            };
                            map.insert(k.clone(), value);
                        }
                        let params: serde_json::Map<String, serde_json::Value> = outcome
                            .params
                            .iter()
                            .map(|(k, v)| (k.clone(), serde_json::Value::from(v.clone())))
                            .collect();
                        map.insert("params".into(), serde_json::Value::Object(params));
                        let _ = writeln!(out, "{}", serde_json::Value::Object(map));
                    } else {
                        let _ = writeln!(out, "scenario {}", outcome.name);
                        for (k, v) in &outcome.metrics {
                            let text = match v {
                                Metric::Number(x) => format!("{x:.4}"),
                                Metric::Flag(b) => b.to_string(),
                            };
                            let _ = writeln!(out, "  {k:30} {text}");
                        }
                    }
                    EXIT_OK
                }
                Err(e) => {
                    let _ = writeln!(err, "error: {e}");
                    EXIT_BAD_INPUT
                }
            }
        }
    }
}

fn gains(variant: &str, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let Some(v) = ballbot_sim::Variant::parse(variant) else {
        let _ = writeln!(err, "error: unknown variant `{variant}` (7dof or 2dof)");
        return EXIT_BAD_INPUT;
    };
    let report = ballbot_model::Model::from_urdf_str(v.urdf()).map_err(|e| e.to_string()).and_then(|m| {
        ballbot_balance::report(&m, &vec![0.0; m.nv()], &ballbot_balance::DesignSpec::default())
            .map_err(|e| e.to_string())
    });
    match report {
        Ok(text) => {
            let _ = writeln!(out, "{text}");
            EXIT_OK
        }
        Err(e) => {
            let _ = writeln!(err, "error: {e}");
            EXIT_BAD_INPUT
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn clap_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn parses_model_info() {
        let cli = Cli::try_parse_from(["ballbot", "model", "info", "--json", "r.urdf"]).expect("parses");
        match cli.command {
            Command::Model { action: ModelCommand::Info { urdf, json } } => {
                assert_eq!(urdf, PathBuf::from("r.urdf"));
                assert!(json);
            }
            other => panic!("parsed as {other:?}"),
        }
        assert!(Cli::try_parse_from(["ballbot", "model", "info"]).is_err());
    }

    #[test]
    fn parses_scenario_run_and_rejects_an_unknown_scenario() {
        let cli = Cli::try_parse_from([
            "ballbot",
            "scenario",
            "run",
            "choreography",
            "--set",
            "speed_scale=2",
            "--seed",
            "3",
            "--json",
        ])
        .expect("parses");
        match &cli.command {
            Command::Scenario { action: ScenarioCommand::Run { name, set, seed, json, .. } } => {
                assert_eq!(name, "choreography");
                assert_eq!(set, &["speed_scale=2".to_string()]);
                assert_eq!(*seed, Some(3));
                assert!(*json);
            }
            other => panic!("parsed as {other:?}"),
        }
        let cli = Cli::try_parse_from(["ballbot", "scenario", "run", "nope", "--quiet"]).expect("parses");
        let (mut out, mut err) = (Vec::new(), Vec::new());
        assert_eq!(run(&cli, &mut out, &mut err), EXIT_BAD_INPUT);
        assert!(String::from_utf8_lossy(&err).contains("lift-10kg-2dof"));
    }

    #[test]
    fn gains_prints_the_design_and_its_poles() {
        let cli = Cli::try_parse_from(["ballbot", "gains", "--variant", "2dof"]).expect("parses");
        let (mut out, mut err) = (Vec::new(), Vec::new());
        assert_eq!(run(&cli, &mut out, &mut err), EXIT_OK);
        let text = String::from_utf8_lossy(&out).to_lowercase();
        assert!(text.contains("pole"), "{text}");
    }

    #[test]
    fn missing_file_is_bad_input() {
        let cli = Cli::try_parse_from(["ballbot", "model", "info", "/nonexistent/robot.urdf"]).expect("parses");
        let (mut out, mut err) = (Vec::new(), Vec::new());
        assert_eq!(run(&cli, &mut out, &mut err), EXIT_BAD_INPUT);
        assert!(out.is_empty());
        let msg = String::from_utf8_lossy(&err);
        assert!(msg.starts_with("error: cannot read URDF file /nonexistent/robot.urdf"), "{msg}");
    }

    #[test]
    fn link_keygen_makes_a_key_the_daemon_accepts_and_never_overwrites_it() {
        let dir = std::env::temp_dir().join(format!("ballbot-cli-link-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch");
        let file = dir.join("link.key");
        let path = file.to_str().expect("utf-8");
        let go = |args: &[&str]| {
            let cli = Cli::try_parse_from(args).expect("parses");
            let (mut out, mut err) = (Vec::new(), Vec::new());
            let code = run(&cli, &mut out, &mut err);
            (code, String::from_utf8_lossy(&out).into_owned() + &String::from_utf8_lossy(&err))
        };
        assert_eq!(go(&["ballbot", "link", "keygen", path]).0, EXIT_OK);
        assert_eq!(go(&["ballbot", "link", "check", path]).0, EXIT_OK);
        let (code, text) = go(&["ballbot", "link", "keygen", path]);
        assert_eq!(code, EXIT_BAD_INPUT);
        assert!(text.contains("exists: a key is never overwritten"), "{text}");
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o644)).expect("chmod");
        let (code, text) = go(&["ballbot", "link", "check", path]);
        assert_eq!(code, EXIT_BAD_INPUT);
        assert!(text.contains("mode 0644"), "{text}");
    }
}
