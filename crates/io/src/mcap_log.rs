//! The one MCAP writer of the project: the daemon's, the scenarios' and the plans' logs and the
//! recovery of a damaged log all write through [`McapLog`]. Channels carry their schema
//! (JSON Schema for `json` messages, a descriptor set for `protobuf` ones), chunks are zstd
//! compressed and the file is indexed, so Foxglove and the Python `mcap` package read it.
//! Message times are Unix nanoseconds ([`LogClock`]), so a log lines up with other recordings.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use thiserror::Error;

#[derive(Debug, Error)]
pub enum LogError {
    #[error("cannot create log {path}: {reason}")]
    Create { path: String, reason: String },
    #[error("log {path} exists: a log is never overwritten (use a new name, or --log-dir)")]
    Exists { path: String },
    #[error("log {path} is locked by another process writing it")]
    Locked { path: String },
    #[error("log {path}: {reason}")]
    Write { path: String, reason: String },
}

/// Channel handle returned by [`McapLog::channel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Channel(u16);

/// A channel's schema: its name, encoding (`jsonschema`, `protobuf`) and body.
#[derive(Clone, Copy, Debug)]
pub struct Schema<'a> {
    pub name: &'a str,
    pub encoding: &'a str,
    pub data: &'a [u8],
}

/// When a chunk is closed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Chunking {
    /// At this many uncompressed bytes.
    Size(u64),
    /// Only at [`McapLog::close_chunk`]: the caller closes chunks where a killed log should end.
    Manual,
}

/// How a log is written.
#[derive(Clone, Copy, Debug)]
pub struct LogOptions<'a> {
    /// The writing program, in the file's header.
    pub library: &'a str,
    pub chunking: Chunking,
}

impl Default for LogOptions<'_> {
    fn default() -> Self {
        LogOptions { library: "ballbot", chunking: Chunking::Size(256 * 1024) }
    }
}

/// The `log_time` of a log's messages: the realtime clock at the run's start plus the run's own
/// time since (the monotonic clock's, or the simulator's), in Unix nanoseconds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogClock {
    start_ns: u64,
}

impl LogClock {
    /// A run starting now on the wall clock.
    pub fn wall() -> LogClock {
        let ns = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        LogClock { start_ns: u64::try_from(ns).unwrap_or(u64::MAX) }
    }

    /// A run starting at this Unix time (ns).
    pub fn at_unix_ns(start_ns: u64) -> LogClock {
        LogClock { start_ns }
    }

    /// The start `SOURCE_DATE_EPOCH` (Unix seconds) names, the reproducible-builds convention a
    /// simulated run's bit-identical log asks for; else now on the wall clock.
    pub fn reproducible() -> LogClock {
        std::env::var("SOURCE_DATE_EPOCH")
            .ok()
            .and_then(|s| s.trim().parse::<u64>().ok())
            .map_or_else(LogClock::wall, |s| LogClock::at_unix_ns(s.saturating_mul(1_000_000_000)))
    }

    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// The log time `offset_s` seconds into the run (negative and NaN offsets are the start).
    pub fn at(&self, offset_s: f64) -> u64 {
        let ns = if offset_s > 0.0 { (offset_s * 1e9).round() as u64 } else { 0 };
        self.start_ns.saturating_add(ns)
    }

    /// The log time `offset_ns` nanoseconds into the run.
    pub fn at_ns(&self, offset_ns: u64) -> u64 {
        self.start_ns.saturating_add(offset_ns)
    }
}

pub struct McapLog {
    writer: mcap::Writer<BufWriter<File>>,
    path: PathBuf,
    sequence: u32,
}

impl McapLog {
    /// Create (or truncate) `path`: the scenarios' and plans' output files.
    pub fn create(path: impl AsRef<Path>) -> Result<McapLog, LogError> {
        let path = path.as_ref();
        let file = File::create(path).map_err(|e| create_error(path, e.to_string()))?;
        McapLog::from_file(file, path, LogOptions::default())
    }

    /// Create `path` new and hold it under an exclusive lock while it is written: an existing
    /// file (a previous run's log, another daemon's) is refused, never truncated.
    pub fn create_new(path: impl AsRef<Path>, options: LogOptions<'_>) -> Result<McapLog, LogError> {
        let path = path.as_ref();
        let p = path.display().to_string();
        let file = OpenOptions::new().write(true).create_new(true).open(path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                LogError::Exists { path: p.clone() }
            } else {
                LogError::Create { path: p.clone(), reason: e.to_string() }
            }
        })?;
        match file.try_lock() {
            Ok(()) => McapLog::from_file(file, path, options),
            Err(std::fs::TryLockError::WouldBlock) => Err(LogError::Locked { path: p }),
            Err(std::fs::TryLockError::Error(e)) => Err(LogError::Create { path: p, reason: format!("lock: {e}") }),
        }
    }

    fn from_file(file: File, path: &Path, options: LogOptions<'_>) -> Result<McapLog, LogError> {
        let chunk_size = match options.chunking {
            Chunking::Size(bytes) => Some(bytes),
            Chunking::Manual => None,
        };
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(chunk_size)
            .profile("")
            .library(options.library)
            .create(BufWriter::new(file))
            .map_err(|e| create_error(path, e.to_string()))?;
        Ok(McapLog { writer, path: path.to_path_buf(), sequence: 0 })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn error(&self, e: mcap::McapError) -> LogError {
        LogError::Write { path: self.path.display().to_string(), reason: e.to_string() }
    }

    /// A channel of `message_encoding` messages (`json`, `protobuf`) described by `schema`
    /// (`None`: schemaless).
    pub fn channel(
        &mut self,
        topic: &str,
        schema: Option<&Schema<'_>>,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> Result<Channel, LogError> {
        let s = match schema {
            Some(schema) => {
                self.writer.add_schema(schema.name, schema.encoding, schema.data).map_err(|e| self.error(e))?
            }
            None => 0,
        };
        let id = self.writer.add_channel(s, topic, message_encoding, metadata).map_err(|e| self.error(e))?;
        Ok(Channel(id))
    }

    /// A channel of JSON messages described by a JSON schema.
    pub fn json_channel(&mut self, topic: &str, schema_name: &str, json_schema: &[u8]) -> Result<Channel, LogError> {
        let schema = Schema { name: schema_name, encoding: "jsonschema", data: json_schema };
        self.channel(topic, Some(&schema), "json", &BTreeMap::new())
    }

    /// Write one message logged and published at `time_ns` (Unix ns, [`LogClock`]).
    pub fn write(&mut self, channel: Channel, time_ns: u64, message: &[u8]) -> Result<(), LogError> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel.0,
            sequence: self.sequence,
            log_time: time_ns,
            publish_time: time_ns,
        };
        self.write_header(channel, &header, message)
    }

    /// Write one message under a header of the caller's (a recovered log keeps its own).
    pub fn write_header(
        &mut self,
        channel: Channel,
        header: &mcap::records::MessageHeader,
        message: &[u8],
    ) -> Result<(), LogError> {
        let header = mcap::records::MessageHeader { channel_id: channel.0, ..*header };
        self.writer.write_to_known_channel(&header, message).map_err(|e| self.error(e))
    }

    /// Close the open chunk: what is written so far survives a kill.
    pub fn close_chunk(&mut self) -> Result<(), LogError> {
        self.writer.flush().map_err(|e| self.error(e))
    }

    /// A metadata record.
    pub fn metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<(), LogError> {
        let record = mcap::records::Metadata { name: name.to_owned(), metadata };
        self.writer.write_metadata(&record).map_err(|e| self.error(e))
    }

    /// Flush the last chunk and write the summary and index.
    pub fn finish(mut self) -> Result<(), LogError> {
        self.writer.finish().map(|_| ()).map_err(|e| self.error(e))
    }
}

fn create_error(path: &Path, reason: String) -> LogError {
    LogError::Create { path: path.display().to_string(), reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ballbot-mcap-test-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::create_dir_all(&dir);
        dir
    }

    #[test]
    fn a_written_log_reads_back_with_its_times() {
        let dir = scratch("read");
        let path = dir.join("t.mcap");
        let mut log = McapLog::create(&path).unwrap_or_else(|e| panic!("{e}"));
        let ch = log
            .json_channel("/state", "ballbot.State", br#"{"type":"object","properties":{"t":{"type":"number"}}}"#)
            .unwrap_or_else(|e| panic!("{e}"));
        let clock = LogClock::at_unix_ns(1_766_000_000_000_000_000);
        for k in 0..1000 {
            let msg = format!(r#"{{"t":{}}}"#, k as f64 * 0.002);
            log.write(ch, clock.at(k as f64 * 0.002), msg.as_bytes()).unwrap_or_else(|e| panic!("{e}"));
        }
        log.finish().unwrap_or_else(|e| panic!("{e}"));
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
        let times: Vec<u64> = mcap::MessageStream::new(&bytes)
            .unwrap_or_else(|e| panic!("{e}"))
            .map(|m| m.map(|m| m.log_time).unwrap_or(0))
            .collect();
        assert_eq!(times.len(), 1000);
        assert_eq!(times.first().copied(), Some(1_766_000_000_000_000_000));
        assert_eq!(times.last().copied(), Some(1_766_000_000_000_000_000 + 1_998_000_000));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_new_log_never_overwrites_a_file() {
        let dir = scratch("new");
        let path = dir.join("t.mcap");
        std::fs::write(&path, b"a previous run").unwrap_or_else(|e| panic!("{e}"));
        let refused = McapLog::create_new(&path, LogOptions::default());
        assert!(matches!(refused, Err(LogError::Exists { .. })), "{:?}", refused.err());
        assert_eq!(std::fs::read(&path).ok().as_deref(), Some(&b"a previous run"[..]));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn log_times_start_at_the_clock_and_never_go_before_it() {
        let c = LogClock::at_unix_ns(5_000_000_000);
        assert_eq!(
            (c.at(0.0), c.at(-1.0), c.at(f64::NAN), c.at(1.5)),
            (5e9 as u64, 5e9 as u64, 5e9 as u64, 6.5e9 as u64)
        );
        assert_eq!(c.at_ns(7), 5_000_000_007);
        assert!(LogClock::wall().start_ns() > 1_700_000_000_000_000_000, "the wall clock is after 2023");
    }
}
