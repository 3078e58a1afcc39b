//! The daemon's run marker, in its state directory (systemd's `StateDirectory=`): there while
//! a run is under way, removed when a run ends stopped with the legs down. A start that finds
//! it follows a run that did not end so (a crash, a kill, an e-stop, a failure): that start
//! waits on the legs for an operator, whatever `balance_on_start` says, so that a restart by
//! the service manager never balances on its own.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::run::DaemonError;

/// The marker of the run under way.
pub struct RunMarker {
    path: PathBuf,
}

/// The marker's name in the state directory.
pub const MARKER: &str = "run-under-way";

impl RunMarker {
    /// Mark a run under way in `dir`; returns the marker and what an earlier run left in it
    /// (its pid and start), if it left one.
    pub fn start(dir: &Path) -> Result<(RunMarker, Option<String>), DaemonError> {
        let path = dir.join(MARKER);
        let fail = |e: std::io::Error| DaemonError::Setup(format!("run marker {}: {e}", path.display()));
        let left = match std::fs::read_to_string(&path) {
            Ok(text) => Some(text.trim().to_owned()),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(fail(e)),
        };
        let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
        let mut file = std::fs::File::create(&path).map_err(fail)?;
        writeln!(file, "pid {} started {since} s after the epoch", std::process::id()).map_err(fail)?;
        file.sync_all().map_err(fail)?;
        Ok((RunMarker { path }, left))
    }

    /// The run ended stopped with the legs down: the next start may balance on its own.
    pub fn clear(self) -> Result<(), DaemonError> {
        std::fs::remove_file(&self.path)
            .map_err(|e| DaemonError::Setup(format!("run marker {}: {e}", self.path.display())))
    }
}
