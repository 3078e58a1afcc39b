//! MCAP log writer: JSON messages on channels with JSON schemas, chunked (zstd) and indexed,
//! readable by Foxglove and the Python `mcap` package.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum LogError {
    #[error("cannot create log {path}: {reason}")]
    Create { path: String, reason: String },
    #[error("MCAP write failed: {0}")]
    Write(String),
}

/// Channel handle returned by [`McapLog::channel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Channel(u16);

pub struct McapLog {
    writer: mcap::Writer<BufWriter<File>>,
    sequence: u32,
}

impl McapLog {
    pub fn create(path: impl AsRef<Path>) -> Result<McapLog, LogError> {
        let path = path.as_ref();
        let create = |reason: String| LogError::Create { path: path.display().to_string(), reason };
        let file = File::create(path).map_err(|e| create(e.to_string()))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(256 * 1024))
            .profile("")
            .create(BufWriter::new(file))
            .map_err(|e| create(e.to_string()))?;
        Ok(McapLog { writer, sequence: 0 })
    }

    /// A channel of JSON messages described by a JSON schema.
    pub fn channel(&mut self, topic: &str, schema_name: &str, json_schema: &str) -> Result<Channel, LogError> {
        let schema = self
            .writer
            .add_schema(schema_name, "jsonschema", json_schema.as_bytes())
            .map_err(|e| LogError::Write(e.to_string()))?;
        let id = self
            .writer
            .add_channel(schema, topic, "json", &BTreeMap::new())
            .map_err(|e| LogError::Write(e.to_string()))?;
        Ok(Channel(id))
    }

    /// Write one message at time `t` (s).
    pub fn write(&mut self, channel: Channel, t: f64, json: &[u8]) -> Result<(), LogError> {
        let ns = (t.max(0.0) * 1e9).round() as u64;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: channel.0,
            sequence: self.sequence,
            log_time: ns,
            publish_time: ns,
        };
        self.writer.write_to_known_channel(&header, json).map_err(|e| LogError::Write(e.to_string()))
    }

    /// Flush the last chunk and write the summary and index.
    pub fn finish(mut self) -> Result<(), LogError> {
        self.writer.finish().map(|_| ()).map_err(|e| LogError::Write(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_log_reads_back() {
        let dir = std::env::temp_dir().join(format!("ballbot-mcap-test-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("t.mcap");
        let mut log = McapLog::create(&path).unwrap_or_else(|e| panic!("{e}"));
        let ch = log
            .channel("/state", "ballbot.State", r#"{"type":"object","properties":{"t":{"type":"number"}}}"#)
            .unwrap_or_else(|e| panic!("{e}"));
        for k in 0..1000 {
            let msg = format!(r#"{{"t":{}}}"#, k as f64 * 0.002);
            log.write(ch, k as f64 * 0.002, msg.as_bytes()).unwrap_or_else(|e| panic!("{e}"));
        }
        log.finish().unwrap_or_else(|e| panic!("{e}"));
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{e}"));
        let n = mcap::MessageStream::new(&bytes).unwrap_or_else(|e| panic!("{e}")).count();
        assert_eq!(n, 1000);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
