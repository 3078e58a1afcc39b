//! `ballbot log check` and `ballbot log recover`: a log's damage by offset, and a killed or
//! damaged log rewritten whole.

use std::io::Write;
use std::path::{Path, PathBuf};

use ballbot_io::mcap_scan;

use super::{EXIT_BAD_INPUT, EXIT_OK, EXIT_REPLAY_DIFFERS};

fn read(file: &Path, err: &mut dyn Write) -> Option<Vec<u8>> {
    if let Err(e) = crate::daemon::log::check_unlocked(file) {
        let _ = writeln!(err, "error: {e}");
        return None;
    }
    match std::fs::read(file) {
        Ok(b) => Some(b),
        Err(e) => {
            let _ = writeln!(err, "error: cannot read {}: {e}", file.display());
            None
        }
    }
}

/// Exit 0 for a whole log, [`EXIT_REPLAY_DIFFERS`] for a damaged one, each damage on a line.
pub fn check(file: &Path, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let Some(bytes) = read(file, err) else { return EXIT_BAD_INPUT };
    let s = mcap_scan::scan(&bytes, &mut |_, _, _| {});
    let _ = writeln!(
        out,
        "{}: {} messages in {} chunks on {} channels",
        file.display(),
        s.messages,
        s.chunks,
        s.channels.len()
    );
    if s.intact() {
        let _ = writeln!(out, "whole: every record framed, every CRC right, the summary's counts met");
        return EXIT_OK;
    }
    for d in &s.damage {
        let _ = writeln!(out, "damaged: {d}");
    }
    EXIT_REPLAY_DIFFERS
}

/// The default name of a recovered log: `F.mcap` -> `F.recovered.mcap`.
fn recovered_name(file: &Path) -> PathBuf {
    let stem = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    file.with_file_name(format!("{stem}.recovered.mcap"))
}

pub fn recover(file: &Path, to: Option<&Path>, out: &mut dyn Write, err: &mut dyn Write) -> u8 {
    let Some(bytes) = read(file, err) else { return EXIT_BAD_INPUT };
    let target = to.map_or_else(|| recovered_name(file), Path::to_path_buf);
    match mcap_scan::recover(&bytes, &file.display().to_string(), &target) {
        Ok(r) => {
            let _ = writeln!(out, "{}: {} messages in {} chunks recovered", target.display(), r.messages, r.chunks);
            if r.damage.is_empty() {
                let _ = writeln!(out, "the source was whole: a plain copy");
            }
            for d in &r.damage {
                let _ = writeln!(out, "lost: {d}");
            }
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

    #[test]
    fn a_recovered_log_is_named_beside_its_source() {
        assert_eq!(
            recovered_name(Path::new("/var/log/ballbot/run.mcap")),
            PathBuf::from("/var/log/ballbot/run.recovered.mcap")
        );
    }
}
