//! Reading an MCAP log that may be damaged: every record's framing, every chunk's CRC and the
//! summary's message counts checked, damage listed by offset instead of ending the read, and a
//! killed or damaged log rewritten whole ([`recover`]) so that the standard readers open it.
//!
//! The walk is our own (over `mcap::parse_record` for the record kinds a log holds), so that
//! hostile bytes are bounded: no chunk larger than [`MAX_CHUNK_BYTES`] is decompressed, and
//! no record kind the mcap crate slices unchecked is parsed.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use mcap::records::{MessageHeader, Record};

use crate::{Channel, Chunking, LogError, LogOptions, McapLog, Schema};

/// Largest chunk (uncompressed) a scan decompresses; the daemon writes 64 KiB chunks.
pub const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// Name of the metadata record [`recover`] adds: the source and the damage it found.
pub const RECOVERED: &str = "ballbot.recovered";

const MAGIC: &[u8] = mcap::MAGIC;
/// Opcode, then the record's length (u64).
const RECORD_HEAD: usize = 9;
const FOOTER_LEN: usize = RECORD_HEAD + 20;

/// A schema as the log holds it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScannedSchema {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

/// A channel as the log holds it, with its schema.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ScannedChannel {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
    pub schema: Option<ScannedSchema>,
}

/// What is wrong with a log, where.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Damage {
    /// The file does not begin with the MCAP magic.
    NotMcap,
    /// A chunk whose messages cannot be trusted (CRC, decompression, framing inside it).
    BadChunk { offset: u64, reason: String },
    /// Bytes whose record framing is broken; the walk went on at `resumed_at` (from the
    /// summary's chunk index) or not at all.
    Unreadable { offset: u64, resumed_at: Option<u64>, reason: String },
    /// The file ends before its footer at `offset`: a killed or truncated log.
    Cut { offset: u64 },
    /// A section's CRC (`data` or `summary`) differs from the one the file records: damage
    /// outside the chunks (their indexes, the summary).
    SectionCrc { section: &'static str, saved: u32, calculated: u32 },
    /// The summary counts messages the file does not hold.
    Count { topic: String, summary: u64, found: u64 },
    /// Messages outside any chunk that the data section's CRC could not vouch for (it differs,
    /// or the file was cut before it): not read.
    LooseMessages { count: u64 },
    /// The log was rewritten by [`recover`] from a damaged one (the damage it found).
    Recovered { source: String, damage: String },
}

impl fmt::Display for Damage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Damage::NotMcap => write!(f, "not an MCAP file (no magic)"),
            Damage::BadChunk { offset, reason } => write!(f, "chunk at byte {offset} damaged: {reason}"),
            Damage::Unreadable { offset, resumed_at: Some(at), reason } => {
                write!(f, "bytes {offset}..{at} unreadable ({reason})")
            }
            Damage::Unreadable { offset, resumed_at: None, reason } => {
                write!(f, "unreadable from byte {offset} to the end ({reason})")
            }
            Damage::Cut { offset } => {
                write!(f, "the file ends at byte {offset} without its summary (killed or truncated)")
            }
            Damage::SectionCrc { section, saved, calculated } => {
                write!(f, "the {section} section's CRC is {calculated:#010x} where the file records {saved:#010x}")
            }
            Damage::Count { topic, summary, found } => {
                write!(f, "{topic}: the summary counts {summary} messages, the file holds {found}")
            }
            Damage::LooseMessages { count } => {
                write!(f, "{count} messages outside the chunks, unverified by the data section's CRC, not read")
            }
            Damage::Recovered { source, damage } => write!(f, "recovered from {source}, which had: {damage}"),
        }
    }
}

/// What a scan found.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LogScan {
    pub channels: BTreeMap<u16, ScannedChannel>,
    /// Chunks whose messages were read.
    pub chunks: u64,
    pub messages: u64,
    /// Messages read per channel.
    pub counts: BTreeMap<u16, u64>,
    pub damage: Vec<Damage>,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
}

impl LogScan {
    /// Whole and undamaged: every record framed, every chunk's CRC right, the summary's counts met.
    pub fn intact(&self) -> bool {
        self.damage.is_empty()
    }

    /// The damage, one item per line.
    pub fn damage_text(&self) -> String {
        self.damage.iter().map(Damage::to_string).collect::<Vec<_>>().join("; ")
    }
}

struct Rec<'a> {
    op: u8,
    body: &'a [u8],
    end: usize,
}

/// The record at `off`: opcode, length, body; an error when the framing cannot be right.
fn record_at(bytes: &[u8], off: usize) -> Result<Rec<'_>, String> {
    let head = bytes.get(off..off.saturating_add(RECORD_HEAD)).ok_or("a record header cut short")?;
    let op = head.first().copied().unwrap_or(0);
    if op == 0 || (0x10..0x80).contains(&op) {
        return Err(format!("invalid opcode {op:#04x}"));
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(head.get(1..RECORD_HEAD).unwrap_or(&[0; 8]));
    let len = u64::from_le_bytes(len);
    let start = off + RECORD_HEAD;
    let end = usize::try_from(len).ok().and_then(|l| start.checked_add(l)).filter(|&e| e <= bytes.len());
    let end = end.ok_or_else(|| format!("a record of {len} bytes past the end"))?;
    Ok(Rec { op, body: bytes.get(start..end).unwrap_or(&[]), end })
}

/// The summary section's start, from a well-formed footer at the end of the file, and the
/// summary's CRC checked (`Err`: the CRC differs).
fn summary_start(bytes: &[u8]) -> Option<Result<usize, Damage>> {
    let magic = bytes.len().checked_sub(MAGIC.len())?;
    if bytes.get(magic..)? != MAGIC {
        return None;
    }
    let off = magic.checked_sub(FOOTER_LEN)?;
    let r = record_at(bytes, off).ok()?;
    match mcap::parse_record(r.op, r.body).ok()? {
        Record::Footer(f) => {
            let start = usize::try_from(f.summary_start).ok().filter(|&s| s >= MAGIC.len() && s < off)?;
            // The CRC runs from the summary's start through the footer's summary_offset_start.
            let covered = bytes.get(start..off + RECORD_HEAD + 16)?;
            let calculated = crc32(covered);
            Some(if f.summary_crc == 0 || f.summary_crc == calculated {
                Ok(start)
            } else {
                Err(Damage::SectionCrc { section: "summary", saved: f.summary_crc, calculated })
            })
        }
        _ => None,
    }
}

fn crc32(bytes: &[u8]) -> u32 {
    crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(bytes)
}

/// Chunk offsets from the summary's chunk index, to go on past broken framing.
fn chunk_offsets(bytes: &[u8], summary: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut off = summary;
    while let Ok(r) = record_at(bytes, off) {
        if r.op == mcap::records::op::FOOTER {
            break;
        }
        if r.op == mcap::records::op::CHUNK_INDEX {
            if let Ok(Record::ChunkIndex(i)) = mcap::parse_record(r.op, r.body) {
                out.extend(usize::try_from(i.chunk_start_offset).ok());
            }
        }
        off = r.end;
    }
    out.sort_unstable();
    out
}

struct Walk<'f> {
    scan: LogScan,
    schemas: BTreeMap<u16, ScannedSchema>,
    stats: Option<BTreeMap<u16, u64>>,
    /// Messages outside chunks have no CRC of their own: held until the data section's CRC.
    loose: Vec<(MessageHeader, Vec<u8>)>,
    on_message: &'f mut dyn FnMut(&ScannedChannel, &MessageHeader, &[u8]),
}

impl Walk<'_> {
    fn schema_or_channel(&mut self, op: u8, body: &[u8]) -> Result<(), String> {
        match mcap::parse_record(op, body).map_err(|e| e.to_string())? {
            Record::Schema { header, data } => {
                let s = ScannedSchema {
                    id: header.id,
                    name: header.name,
                    encoding: header.encoding,
                    data: data.into_owned(),
                };
                self.schemas.insert(s.id, s);
            }
            Record::Channel(c) => {
                let schema = self.schemas.get(&c.schema_id).cloned();
                let c = ScannedChannel {
                    id: c.id,
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                    schema,
                };
                self.scan.channels.insert(c.id, c);
            }
            _ => {}
        }
        Ok(())
    }

    fn emit(&mut self, header: &MessageHeader, data: &[u8]) -> Result<(), String> {
        let channel = self
            .scan
            .channels
            .get(&header.channel_id)
            .ok_or_else(|| format!("a message on channel {} before its channel record", header.channel_id))?;
        (self.on_message)(channel, header, data);
        self.scan.messages += 1;
        *self.scan.counts.entry(header.channel_id).or_insert(0) += 1;
        Ok(())
    }

    fn drop_loose(&mut self, count: usize) {
        if count > 0 {
            self.scan.damage.push(Damage::LooseMessages { count: count as u64 });
        }
    }

    /// A chunk's records, all or none: its messages count only if the whole chunk is sound.
    fn chunk(&mut self, body: &[u8]) -> Result<(), String> {
        let Record::Chunk { header, data } =
            mcap::parse_record(mcap::records::op::CHUNK, body).map_err(|e| e.to_string())?
        else {
            return Err("not a chunk".into());
        };
        if header.uncompressed_size > MAX_CHUNK_BYTES {
            return Err(format!(
                "{} bytes uncompressed, past the {MAX_CHUNK_BYTES} bytes read",
                header.uncompressed_size
            ));
        }
        let size = header.uncompressed_size as usize;
        let records = match header.compression.as_str() {
            "" => data.into_owned(),
            "zstd" => zstd::bulk::decompress(&data, size).map_err(|e| format!("zstd: {e}"))?,
            other => return Err(format!("compression {other:?} is not read")),
        };
        if records.len() != size {
            return Err(format!("{} bytes uncompressed where the header says {size}", records.len()));
        }
        let crc = crc32(&records);
        if header.uncompressed_crc != 0 && crc != header.uncompressed_crc {
            return Err(format!("CRC {crc:#010x} where the header says {:#010x}", header.uncompressed_crc));
        }
        let mut messages = Vec::new();
        let mut off = 0;
        while off < records.len() {
            let r = record_at(&records, off)?;
            match r.op {
                mcap::records::op::SCHEMA | mcap::records::op::CHANNEL => self.schema_or_channel(r.op, r.body)?,
                mcap::records::op::MESSAGE => match mcap::parse_record(r.op, r.body).map_err(|e| e.to_string())? {
                    Record::Message { header, data } => messages.push((header, data.into_owned())),
                    _ => return Err("not a message".into()),
                },
                _ => {}
            }
            off = r.end;
        }
        for (header, data) in &messages {
            self.emit(header, data)?;
        }
        self.scan.chunks += 1;
        Ok(())
    }

    fn record(&mut self, bytes: &[u8], offset: usize, r: &Rec<'_>) {
        use mcap::records::op;
        let result = match r.op {
            op::DATA_END => {
                let mut sound = false;
                if let Ok(Record::DataEnd(d)) = mcap::parse_record(r.op, r.body) {
                    // The CRC covers the file from its magic up to this record.
                    let calculated = crc32(bytes.get(..offset).unwrap_or(&[]));
                    sound = d.data_section_crc == 0 || d.data_section_crc == calculated;
                    if !sound {
                        let saved = d.data_section_crc;
                        self.scan.damage.push(Damage::SectionCrc { section: "data", saved, calculated });
                    }
                }
                let loose = std::mem::take(&mut self.loose);
                if sound {
                    loose.iter().try_for_each(|(header, data)| self.emit(header, data))
                } else {
                    self.drop_loose(loose.len());
                    Ok(())
                }
            }
            op::SCHEMA | op::CHANNEL => self.schema_or_channel(r.op, r.body),
            op::MESSAGE => match mcap::parse_record(r.op, r.body) {
                Ok(Record::Message { header, data }) => {
                    self.loose.push((header, data.into_owned()));
                    Ok(())
                }
                Ok(_) => Ok(()),
                Err(e) => Err(e.to_string()),
            },
            op::CHUNK => self.chunk(r.body),
            op::STATISTICS => match mcap::parse_record(r.op, r.body) {
                Ok(Record::Statistics(s)) => {
                    self.stats = Some(s.channel_message_counts);
                    Ok(())
                }
                Ok(_) => Ok(()),
                Err(e) => Err(e.to_string()),
            },
            op::METADATA => match mcap::parse_record(r.op, r.body) {
                Ok(Record::Metadata(m)) => {
                    self.scan.metadata.push((m.name, m.metadata));
                    Ok(())
                }
                Ok(_) => Ok(()),
                Err(e) => Err(e.to_string()),
            },
            _ => Ok(()),
        };
        if let Err(reason) = result {
            self.scan.damage.push(Damage::BadChunk { offset: offset as u64, reason });
        }
    }
}

/// Walk the whole log, calling `on_message` for every message of every sound chunk, in file
/// order; never fails and never panics: what cannot be read is listed in [`LogScan::damage`].
pub fn scan(bytes: &[u8], on_message: &mut dyn FnMut(&ScannedChannel, &MessageHeader, &[u8])) -> LogScan {
    let mut w = Walk { scan: LogScan::default(), schemas: BTreeMap::new(), stats: None, loose: Vec::new(), on_message };
    if !bytes.starts_with(MAGIC) {
        w.scan.damage.push(Damage::NotMcap);
        return w.scan;
    }
    let summary = match summary_start(bytes) {
        Some(Ok(start)) => Some(start),
        Some(Err(damage)) => {
            w.scan.damage.push(damage);
            None
        }
        None => None,
    };
    let mut resume_points: Option<Vec<usize>> = None;
    let mut off = MAGIC.len();
    let mut footer = false;
    while off < bytes.len() {
        // A footer ends the file; one anywhere else is a damaged opcode (a chunk's 0x06 with
        // one bit flipped is a footer's 0x02), never the end of the read.
        let step = record_at(bytes, off).and_then(|r| match r.op {
            mcap::records::op::FOOTER if r.end + MAGIC.len() != bytes.len() => {
                Err("a footer record before the end of the file".to_owned())
            }
            _ => Ok(r),
        });
        match step {
            Ok(r) => {
                w.record(bytes, off, &r);
                off = r.end;
                if r.op == mcap::records::op::FOOTER {
                    footer = true;
                    break;
                }
            }
            Err(reason) => {
                let points =
                    resume_points.get_or_insert_with(|| summary.map(|s| chunk_offsets(bytes, s)).unwrap_or_default());
                let next = points.iter().copied().find(|&p| p > off).or(summary.filter(|&s| s > off));
                match next {
                    Some(n) => {
                        w.scan.damage.push(Damage::Unreadable {
                            offset: off as u64,
                            resumed_at: Some(n as u64),
                            reason,
                        });
                        off = n;
                    }
                    // Broken framing with no summary to go on by: the file was cut there.
                    None if summary.is_none() => break,
                    None => {
                        w.scan.damage.push(Damage::Unreadable { offset: off as u64, resumed_at: None, reason });
                        break;
                    }
                }
            }
        }
    }
    if !footer && !matches!(w.scan.damage.last(), Some(Damage::Unreadable { resumed_at: None, .. })) {
        w.scan.damage.push(Damage::Cut { offset: off as u64 });
    }
    let loose = std::mem::take(&mut w.loose);
    w.drop_loose(loose.len());
    if let Some(stats) = w.stats.take() {
        for (id, &summary) in &stats {
            let found = w.scan.counts.get(id).copied().unwrap_or(0);
            if found != summary {
                let topic = w.scan.channels.get(id).map_or_else(|| format!("channel {id}"), |c| c.topic.clone());
                w.scan.damage.push(Damage::Count { topic, summary, found });
            }
        }
    }
    for (name, m) in &w.scan.metadata {
        if name == RECOVERED {
            let get = |k: &str| m.get(k).cloned().unwrap_or_default();
            w.scan.damage.push(Damage::Recovered { source: get("source"), damage: get("damage") });
        }
    }
    w.scan
}

/// What [`recover`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Recovered {
    pub messages: u64,
    pub chunks: u64,
    /// The source's damage (empty: it was intact, and the copy is a plain rewrite).
    pub damage: Vec<Damage>,
}

/// Rewrite the readable part of the log `bytes` (read from `source`) as a new, whole MCAP
/// at `out`, with its summary and indexes and a [`RECOVERED`] metadata record naming the
/// damage; `out` must not exist.
pub fn recover(bytes: &[u8], source: &str, out: &Path) -> Result<Recovered, LogError> {
    let options = LogOptions { library: "ballbot log recover", chunking: Chunking::Size(256 * 1024) };
    let mut log = McapLog::create_new(out, options)?;
    let mut ids: BTreeMap<u16, Channel> = BTreeMap::new();
    let mut failure: Option<LogError> = None;
    let scanned = scan(bytes, &mut |channel, header, data| {
        if failure.is_some() {
            return;
        }
        if let Err(e) = copy(&mut log, &mut ids, channel, header, data) {
            failure = Some(e);
        }
    });
    if let Some(e) = failure {
        return Err(e);
    }
    let damage = scanned.damage_text();
    let note = BTreeMap::from([
        ("source".to_owned(), source.to_owned()),
        ("damage".to_owned(), if damage.is_empty() { "none".into() } else { damage }),
        ("messages".to_owned(), scanned.messages.to_string()),
    ]);
    log.metadata(RECOVERED, note)?;
    log.finish()?;
    Ok(Recovered { messages: scanned.messages, chunks: scanned.chunks, damage: scanned.damage })
}

fn copy(
    log: &mut McapLog,
    ids: &mut BTreeMap<u16, Channel>,
    channel: &ScannedChannel,
    header: &MessageHeader,
    data: &[u8],
) -> Result<(), LogError> {
    let id = match ids.get(&channel.id) {
        Some(&id) => id,
        None => {
            let schema =
                channel.schema.as_ref().map(|s| Schema { name: &s.name, encoding: &s.encoding, data: &s.data });
            let id = log.channel(&channel.topic, schema.as_ref(), &channel.message_encoding, &channel.metadata)?;
            ids.insert(channel.id, id);
            id
        }
    };
    log.write_header(id, header, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A log of `n` messages on one channel, one chunk per 50 messages.
    fn log(n: u64) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        {
            let mut w = mcap::WriteOptions::new()
                .compression(Some(mcap::Compression::Zstd))
                .chunk_size(None)
                .create(&mut out)
                .unwrap_or_else(|e| panic!("{e}"));
            let s = w.add_schema("t", "jsonschema", b"{}").unwrap_or_else(|e| panic!("{e}"));
            let c = w.add_channel(s, "/t", "json", &BTreeMap::new()).unwrap_or_else(|e| panic!("{e}"));
            for k in 0..n {
                let h = MessageHeader { channel_id: c, sequence: k as u32, log_time: k, publish_time: k };
                w.write_to_known_channel(&h, format!("{{\"tick\":{k}}}").as_bytes()).unwrap_or_else(|e| panic!("{e}"));
                if k % 50 == 49 {
                    w.flush().unwrap_or_else(|e| panic!("{e}"));
                }
            }
            w.finish().unwrap_or_else(|e| panic!("{e}"));
        }
        out.into_inner()
    }

    fn ticks(bytes: &[u8]) -> (Vec<u64>, LogScan) {
        let mut seen = Vec::new();
        let s = scan(bytes, &mut |_, h, _| seen.push(h.log_time));
        (seen, s)
    }

    #[test]
    fn an_intact_log_reads_whole() {
        let (seen, s) = ticks(&log(500));
        assert!(s.intact(), "{:?}", s.damage);
        assert_eq!((seen.len(), s.chunks), (500, 10));
        assert!(seen.iter().copied().eq(0..500));
    }

    /// The offsets of the log's top-level records of kind `op`.
    fn offsets_of(bytes: &[u8], op: u8) -> Vec<usize> {
        let mut out = Vec::new();
        let mut off = MAGIC.len();
        while let Ok(r) = record_at(bytes, off) {
            if r.op == op {
                out.push(off);
            }
            off = r.end;
        }
        out
    }

    #[test]
    fn a_flipped_bit_in_a_chunk_loses_that_chunk_and_says_where() {
        let mut bytes = log(500);
        let chunk = offsets_of(&bytes, mcap::records::op::CHUNK).get(4).copied().unwrap_or(0);
        // Inside the compressed messages, past the chunk's header.
        if let Some(b) = bytes.get_mut(chunk + 80) {
            *b ^= 0x10;
        }
        let (seen, s) = ticks(&bytes);
        assert_eq!((seen.len(), s.chunks), (450, 9), "{:?}", s.damage);
        assert!(!seen.contains(&200) && seen.contains(&199) && seen.contains(&250));
        assert!(s.damage.iter().any(|d| matches!(d, Damage::BadChunk { offset, .. } if *offset == chunk as u64)));
        assert!(s.damage.iter().any(|d| matches!(d, Damage::Count { summary: 500, found: 450, .. })), "{:?}", s.damage);
    }

    #[test]
    fn a_flipped_bit_outside_the_chunks_fails_the_section_crc() {
        let mut bytes = log(500);
        let index = offsets_of(&bytes, mcap::records::op::MESSAGE_INDEX).get(3).copied().unwrap_or(0);
        if let Some(b) = bytes.get_mut(index + 20) {
            *b ^= 0x01;
        }
        let (seen, s) = ticks(&bytes);
        assert_eq!(seen.len(), 500, "every chunk is sound");
        assert!(matches!(s.damage.as_slice(), [Damage::SectionCrc { section: "data", .. }]), "{:?}", s.damage);
        let mut bytes = log(500);
        let stats = offsets_of(&bytes, mcap::records::op::STATISTICS).first().copied().unwrap_or(0);
        if let Some(b) = bytes.get_mut(stats + 12) {
            *b ^= 0x01;
        }
        let (_, s) = ticks(&bytes);
        assert!(s.damage.iter().any(|d| matches!(d, Damage::SectionCrc { section: "summary", .. })), "{:?}", s.damage);
    }

    #[test]
    fn a_zeroed_block_is_skipped_by_the_chunk_index_and_the_rest_is_read() {
        let mut bytes = log(500);
        let from = bytes.len() / 4;
        for b in bytes.iter_mut().skip(from).take(600) {
            *b = 0;
        }
        let (seen, s) = ticks(&bytes);
        assert!(seen.len() >= 300 && seen.len() < 500, "{} messages: {:?}", seen.len(), s.damage);
        assert!(seen.last() == Some(&499), "the chunks after the block are read");
        assert!(s.damage.iter().any(|d| matches!(d, Damage::Unreadable { resumed_at: Some(_), .. })), "{:?}", s.damage);
    }

    #[test]
    fn a_cut_log_reads_to_its_last_whole_chunk_and_recovers_to_a_whole_one() {
        let bytes = log(500);
        let cut = bytes.get(..bytes.len() * 3 / 5).unwrap_or(&[]);
        let (seen, s) = ticks(cut);
        assert!(matches!(
            s.damage.last(),
            Some(Damage::Cut { .. }) | Some(Damage::Unreadable { resumed_at: None, .. })
        ));
        assert_eq!(seen.len() % 50, 0, "whole chunks only");
        let dir = std::env::temp_dir().join(format!("ballbot-scan-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let out = dir.join("recovered.mcap");
        let _ = std::fs::remove_file(&out);
        let r = recover(cut, "cut.mcap", &out).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.messages, seen.len() as u64);
        let again = std::fs::read(&out).unwrap_or_else(|e| panic!("{e}"));
        let n = mcap::MessageStream::new(&again).unwrap_or_else(|e| panic!("{e}")).filter(Result::is_ok).count();
        assert_eq!(n, seen.len(), "the standard reader reads every recovered message");
        assert!(mcap::Summary::read(&again).ok().flatten().is_some(), "with a summary");
        let (_, s2) = ticks(&again);
        assert!(
            matches!(s2.damage.as_slice(), [Damage::Recovered { source, .. }] if source == "cut.mcap"),
            "{:?}",
            s2.damage
        );
        assert!(recover(cut, "cut.mcap", &out).is_err(), "never overwrites");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn garbage_is_no_mcap_and_a_huge_chunk_is_not_decompressed() {
        assert_eq!(ticks(b"hello").1.damage, vec![Damage::NotMcap]);
        let mut bytes = MAGIC.to_vec();
        // Chunk header: start and end times, uncompressed size and CRC, compression, compressed size.
        let mut body = Vec::new();
        body.extend_from_slice(&[0u8; 16]);
        body.extend_from_slice(&u64::MAX.to_le_bytes());
        body.extend_from_slice(&0u32.to_le_bytes());
        body.extend_from_slice(&4u32.to_le_bytes());
        body.extend_from_slice(b"zstd");
        body.extend_from_slice(&4u64.to_le_bytes());
        body.extend_from_slice(&[1, 2, 3, 4]);
        bytes.push(mcap::records::op::CHUNK);
        bytes.extend_from_slice(&(body.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&body);
        let (seen, s) = ticks(&bytes);
        assert!(seen.is_empty());
        assert!(
            matches!(s.damage.first(), Some(Damage::BadChunk { reason, .. }) if reason.contains("past the")),
            "{:?}",
            s.damage
        );
    }

    #[test]
    fn a_chunk_whose_opcode_reads_as_a_footer_is_damage_not_the_end() {
        let mut bytes = log(300);
        let last_chunk = offsets_of(&bytes, mcap::records::op::CHUNK).last().copied().unwrap_or(0);
        bytes[last_chunk] ^= 0x04;
        let (seen, s) = ticks(&bytes);
        assert_eq!(seen.len(), 250, "the chunks before it");
        assert!(
            s.damage.iter().any(|d| matches!(d, Damage::Unreadable { reason, .. } if reason.contains("footer"))),
            "{:?}",
            s.damage
        );
        assert!(s.damage.iter().any(|d| matches!(d, Damage::Count { summary: 300, found: 250, .. })), "{:?}", s.damage);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 2000,
            failure_persistence: None,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0010),
            ..Default::default()
        })]

        /// Bit flips, zeroed spans and cuts anywhere: no panic, and every message read is one
        /// the log holds, in order (a damaged chunk's messages are dropped, never altered).
        #[test]
        fn a_mutated_log_never_panics_and_yields_only_true_messages(
            flips in proptest::collection::vec((0usize..1 << 20, 0u8..8), 0..12),
            zero in proptest::option::of((0usize..1 << 20, 1usize..2000)),
            cut in proptest::option::of(0usize..1 << 20),
        ) {
            let original = log(300);
            let mut bytes = original.clone();
            for (at, bit) in flips {
                let n = bytes.len();
                if let Some(b) = bytes.get_mut(at % n) {
                    *b ^= 1 << bit;
                }
            }
            if let Some((at, len)) = zero {
                let n = bytes.len();
                for b in bytes.iter_mut().skip(at % n).take(len) {
                    *b = 0;
                }
            }
            if let Some(at) = cut {
                let n = bytes.len();
                bytes.truncate(at % n);
            }
            let mut seen: Vec<(u64, Vec<u8>)> = Vec::new();
            let s = scan(&bytes, &mut |_, h, d| seen.push((h.log_time, d.to_vec())));
            let mut last = None;
            for (t, d) in &seen {
                let expected = format!("{{\"tick\":{t}}}");
                proptest::prop_assert_eq!(d.as_slice(), expected.as_bytes());
                proptest::prop_assert!(last.is_none_or(|l| l < *t), "in order");
                last = Some(*t);
            }
            if bytes != original {
                proptest::prop_assert!(!s.intact() || seen.len() == 300, "damage is seen or harmless");
            }
        }
    }
}
