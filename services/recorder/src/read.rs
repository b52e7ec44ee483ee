//! Reading MCAP files: `seeker mcap info` (channels, schemas, counts, time range), a full
//! validating read, and recovery of a `.part` a crash left behind into a valid, indexed file.
//!
//! Malformed input is an error naming what is wrong and how far the file could be read; it is
//! never a panic. The `mcap` crate parses untrusted bytes, so as a last line of defence every
//! parse runs under `catch_unwind` and a panic inside it becomes [`ReadError::ReaderPanicked`].

use std::collections::BTreeMap;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};

use mcap::read::Options;
use tracing::{info, warn};

use crate::writer::{McapSink, PART_SUFFIX, WriteError, WriterOptions};

/// Why an MCAP file could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReadError {
    /// The file could not be read from disk.
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path}: not an MCAP file (no MCAP magic at the start)")]
    NotMcap { path: PathBuf },
    /// The file is damaged; `messages` messages could be read before the damage.
    #[error("{path}: malformed MCAP after {messages} messages: {detail}")]
    Malformed {
        path: PathBuf,
        messages: u64,
        detail: String,
    },
    /// The summary's statistics disagree with the messages in the data section.
    #[error("{path}: summary counts {summary} messages, the data section holds {found}")]
    CountMismatch {
        path: PathBuf,
        summary: u64,
        found: u64,
    },
    /// The MCAP parser panicked on this input.
    #[error("{path}: malformed MCAP: the reader gave up ({detail})")]
    ReaderPanicked { path: PathBuf, detail: String },
    /// Writing the recovered file failed.
    #[error("{path}: cannot write the recovered file: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: WriteError,
    },
}

/// One channel of a file, as `seeker mcap info` shows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    /// Schema name and encoding, if the channel has a schema.
    pub schema: Option<(String, String)>,
    pub messages: u64,
}

/// What `seeker mcap info` shows about a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileInfo {
    pub path: PathBuf,
    pub bytes: u64,
    pub messages: u64,
    /// First and last message log time.
    pub time_range_ns: Option<(u64, u64)>,
    pub channels: Vec<ChannelInfo>,
    pub schemas: usize,
    pub chunks: usize,
    /// True when the numbers come from the summary section, false from a scan of the data.
    pub from_summary: bool,
    /// Library that wrote the file, from its header.
    pub library: String,
}

impl FileInfo {
    /// The readable listing.
    pub fn table(&self) -> String {
        let mut s = format!("file:     {}\n", self.path.display());
        s += &format!("size:     {} bytes\n", self.bytes);
        if !self.library.is_empty() {
            s += &format!("library:  {}\n", self.library);
        }
        s += &format!("messages: {}\n", self.messages);
        match self.time_range_ns {
            Some((a, b)) => {
                s += &format!(
                    "start:    {:.9} s\nend:      {:.9} s\nduration: {:.3} s\n",
                    a as f64 / 1e9,
                    b as f64 / 1e9,
                    b.saturating_sub(a) as f64 / 1e9
                )
            }
            None => s += "start:    -\nend:      -\n",
        }
        s += &format!(
            "chunks:   {}\nschemas:  {}\nchannels: {}{}\n",
            self.chunks,
            self.schemas,
            self.channels.len(),
            if self.from_summary {
                ""
            } else {
                "   (no summary: counted by scanning the data)"
            }
        );
        for c in &self.channels {
            let schema = c
                .schema
                .as_ref()
                .map(|(n, e)| format!("{n} [{e}]"))
                .unwrap_or_else(|| "(no schema)".into());
            s += &format!(
                "  ({:>3}) {:<24} {:>8} msgs  {:<10} {}\n",
                c.id, c.topic, c.messages, c.message_encoding, schema
            );
        }
        s
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>, ReadError> {
    std::fs::read(path).map_err(|source| ReadError::Io {
        path: path.to_owned(),
        source,
    })
}

fn guarded<T>(path: &Path, f: impl FnOnce() -> Result<T, ReadError>) -> Result<T, ReadError> {
    match std::panic::catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let detail = p
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "parser panic".into());
            Err(ReadError::ReaderPanicked {
                path: path.to_owned(),
                detail,
            })
        }
    }
}

/// Largest record the reader takes. `mcap` sizes its buffer by a record's claimed length before
/// reading it, and its message stream sets no limit on the records inside chunks: one corrupt
/// length field asked for exabytes and aborted the process, beyond `catch_unwind`. 256 MiB is
/// far above the recorder's 4 MiB chunks.
pub const RECORD_LENGTH_LIMIT: usize = 1 << 28;

/// Walks every record, chunks unpacked, under [`RECORD_LENGTH_LIMIT`]: how many messages come
/// before the first record over it, and why; `None` when no record is (other damage is left to
/// the reader, which stops there first).
fn oversized_record(buf: &[u8]) -> Option<(u64, String)> {
    use mcap::McapError;
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT),
    );
    let (mut rest, mut messages) = (buf, 0u64);
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = need.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
            }
            Ok(LinearReadEvent::Record { opcode, .. }) => {
                messages += u64::from(opcode == mcap::records::op::MESSAGE);
            }
            Err(
                e @ (McapError::RecordTooLarge { .. }
                | McapError::ChunkTooLarge(_)
                | McapError::ChunkBufferTooLarge(_)),
            ) => return Some((messages, e.to_string())),
            Err(_) => return None,
        }
    }
    None
}

/// The messages of `buf` in file order, stopping before a record over [`RECORD_LENGTH_LIMIT`]
/// (reported as an error item) so that the reader never allocates for it.
fn bounded_messages<'a>(
    path: &'a Path,
    buf: &'a [u8],
    ignore_end_magic: bool,
) -> Result<impl Iterator<Item = Result<mcap::Message<'a>, ReadError>> + 'a, ReadError> {
    let malformed = |messages: u64, detail: String| ReadError::Malformed {
        path: path.to_owned(),
        messages,
        detail,
    };
    let oversized = oversized_record(buf);
    let mut stream = if ignore_end_magic {
        mcap::MessageStream::new_with_options(buf, Options::IgnoreEndMagic.into())
    } else {
        mcap::MessageStream::new(buf)
    }
    .map_err(|e| malformed(0, e.to_string()))?;
    let limit = oversized.as_ref().map_or(u64::MAX, |(n, _)| *n);
    let mut n = 0u64;
    let mut tail = oversized.map(|(n, detail)| malformed(n, detail));
    Ok(std::iter::from_fn(move || {
        if n == limit {
            return tail.take().map(Err);
        }
        let m = stream.next()?;
        let item = m.map_err(|e| malformed(n, e.to_string()));
        n += 1;
        Some(item)
    }))
}

/// The bytes every MCAP file starts with.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn check_magic(path: &Path, buf: &[u8]) -> Result<(), ReadError> {
    if !buf.starts_with(MAGIC) {
        return Err(ReadError::NotMcap {
            path: path.to_owned(),
        });
    }
    Ok(())
}

fn library_of(buf: &[u8]) -> String {
    let Ok(mut lr) =
        mcap::read::LinearReader::new_with_options(buf, Options::IgnoreEndMagic.into())
    else {
        return String::new();
    };
    match lr.next() {
        Some(Ok(mcap::records::Record::Header(h))) => h.library,
        _ => String::new(),
    }
}

/// Channels, schemas, counts and time range of `path`: from its summary when it has one, else by
/// scanning every message.
pub fn info(path: &Path) -> Result<FileInfo, ReadError> {
    let buf = read_file(path)?;
    guarded(path, || info_of(path, &buf))
}

fn info_of(path: &Path, buf: &[u8]) -> Result<FileInfo, ReadError> {
    check_magic(path, buf)?;
    let library = library_of(buf);
    let summary = mcap::Summary::read(buf).ok().flatten();
    if let Some(sum) = summary.as_ref().filter(|s| s.stats.is_some()) {
        let stats = sum.stats.as_ref().expect("filtered on stats");
        let mut channels: Vec<ChannelInfo> = sum
            .channels
            .values()
            .map(|c| ChannelInfo {
                id: c.id,
                topic: c.topic.clone(),
                message_encoding: c.message_encoding.clone(),
                schema: c
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.encoding.clone())),
                messages: stats
                    .channel_message_counts
                    .get(&c.id)
                    .copied()
                    .unwrap_or(0),
            })
            .collect();
        channels.sort_by_key(|c| c.id);
        return Ok(FileInfo {
            path: path.to_owned(),
            bytes: buf.len() as u64,
            messages: stats.message_count,
            time_range_ns: (stats.message_count > 0)
                .then_some((stats.message_start_time, stats.message_end_time)),
            channels,
            schemas: sum.schemas.len(),
            chunks: sum.chunk_indexes.len(),
            from_summary: true,
            library,
        });
    }
    let scan = scan(path, buf)?;
    Ok(FileInfo {
        path: path.to_owned(),
        bytes: buf.len() as u64,
        messages: scan.messages,
        time_range_ns: scan.time_range_ns,
        schemas: scan.schemas,
        chunks: scan.chunks,
        channels: scan.channels.into_values().collect(),
        from_summary: false,
        library,
    })
}

struct Scan {
    messages: u64,
    time_range_ns: Option<(u64, u64)>,
    channels: BTreeMap<u16, ChannelInfo>,
    schemas: usize,
    chunks: usize,
}

fn scan(path: &Path, buf: &[u8]) -> Result<Scan, ReadError> {
    let stream = bounded_messages(path, buf, false)?;
    let mut out = Scan {
        messages: 0,
        time_range_ns: None,
        channels: BTreeMap::new(),
        schemas: 0,
        chunks: 0,
    };
    let mut schemas = std::collections::BTreeSet::new();
    for m in stream {
        let m = m?;
        out.messages += 1;
        out.time_range_ns = Some(match out.time_range_ns {
            None => (m.log_time, m.log_time),
            Some((a, b)) => (a.min(m.log_time), b.max(m.log_time)),
        });
        if let Some(s) = &m.channel.schema {
            schemas.insert(s.id);
        }
        out.channels
            .entry(m.channel.id)
            .or_insert_with(|| ChannelInfo {
                id: m.channel.id,
                topic: m.channel.topic.clone(),
                message_encoding: m.channel.message_encoding.clone(),
                schema: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| (s.name.clone(), s.encoding.clone())),
                messages: 0,
            })
            .messages += 1;
    }
    out.schemas = schemas.len();
    if let Ok(lr) = mcap::read::LinearReader::new(buf) {
        out.chunks = lr
            .filter(|r| matches!(r, Ok(mcap::records::Record::Chunk { .. })))
            .count();
    }
    Ok(out)
}

/// Calls `f(topic, log_time_ns, data)` for every message of `path` on one of `topics` (all topics
/// when empty), in file order. A file that is not MCAP, truncated or corrupt is refused with the
/// reason after the messages before the damage were delivered; the reader never panics.
pub fn for_each_message(
    path: &Path,
    topics: &[&str],
    mut f: impl FnMut(&str, u64, &[u8]),
) -> Result<u64, ReadError> {
    for_each_record(path, |m, data| {
        if topics.is_empty() || topics.contains(&m.topic) {
            f(m.topic, m.log_time_ns, data);
        }
        true
    })
}

/// What [`for_each_record`] tells about each message besides its bytes.
#[derive(Debug, Clone, Copy)]
pub struct MessageMeta<'a> {
    pub topic: &'a str,
    pub message_encoding: &'a str,
    /// Schema name (empty for a channel without schema).
    pub schema: &'a str,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
}

/// Like [`for_each_message`] for every message, with its channel's encoding and schema; `f`
/// returns `false` to stop early. Returns the messages delivered.
pub fn for_each_record(
    path: &Path,
    mut f: impl FnMut(&MessageMeta<'_>, &[u8]) -> bool,
) -> Result<u64, ReadError> {
    let buf = read_file(path)?;
    guarded(path, || {
        check_magic(path, &buf)?;
        let mut n = 0u64;
        for m in bounded_messages(path, &buf, false)? {
            let m = m?;
            n += 1;
            let meta = MessageMeta {
                topic: &m.channel.topic,
                message_encoding: &m.channel.message_encoding,
                schema: m.channel.schema.as_ref().map_or("", |s| s.name.as_str()),
                log_time_ns: m.log_time,
                publish_time_ns: m.publish_time,
            };
            if !f(&meta, &m.data) {
                break;
            }
        }
        Ok(n)
    })
}

/// Reads every message of `path`, decompressing every chunk, and checks the summary's counts:
/// the file is either fully readable or refused with the reason.
pub fn validate(path: &Path) -> Result<FileInfo, ReadError> {
    let buf = read_file(path)?;
    guarded(path, || {
        check_magic(path, &buf)?;
        let scanned = scan(path, &buf)?;
        let mut info = info_of(path, &buf)?;
        if info.from_summary && info.messages != scanned.messages {
            return Err(ReadError::CountMismatch {
                path: path.to_owned(),
                summary: info.messages,
                found: scanned.messages,
            });
        }
        info.messages = scanned.messages;
        Ok(info)
    })
}

/// What [`recover`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    pub output: PathBuf,
    pub messages: u64,
    pub channels: usize,
    /// Why reading stopped before the end of the input (a crash mid-chunk), if it did.
    pub truncated: Option<String>,
    pub last_log_time_ns: Option<u64>,
}

/// Where [`recover`] writes: `x.mcap.part` → `x.mcap`, anything else → `x.recovered.mcap`; a
/// name already taken gets `.recovered` inserted.
pub fn recovered_path(input: &Path) -> PathBuf {
    let s = input.to_string_lossy();
    let target = match s.strip_suffix(PART_SUFFIX) {
        Some(base) => PathBuf::from(base),
        None => {
            let stem = s.strip_suffix(".mcap").unwrap_or(&s);
            PathBuf::from(format!("{stem}.recovered.mcap"))
        }
    };
    if target.exists() {
        let t = target.to_string_lossy();
        let stem = t.strip_suffix(".mcap").unwrap_or(&t);
        return PathBuf::from(format!("{stem}.recovered.mcap"));
    }
    target
}

/// Turns `input` (a `.part` a crash left, or any damaged MCAP) into a valid, chunked, indexed
/// file with a summary, keeping every message that can be read; a `.part` input is removed once
/// its recovered file is in place.
pub fn recover(input: &Path) -> Result<Recovered, ReadError> {
    let buf = read_file(input)?;
    let output = recovered_path(input);
    let rec = guarded(input, || recover_into(input, &buf, &output))?;
    if input.to_string_lossy().ends_with(PART_SUFFIX)
        && let Err(e) = std::fs::remove_file(input)
    {
        warn!(path = %input.display(), error = %e, "recovered, but cannot remove the .part");
    }
    info!(
        input = %input.display(),
        output = %rec.output.display(),
        messages = rec.messages,
        truncated = rec.truncated.as_deref().unwrap_or("no"),
        "recording recovered"
    );
    Ok(rec)
}

fn recover_into(input: &Path, buf: &[u8], output: &Path) -> Result<Recovered, ReadError> {
    check_magic(input, buf)?;
    let write_err = |source: WriteError| ReadError::Write {
        path: output.to_owned(),
        source,
    };
    // Recovery reads to the first damaged record: a crashed writer leaves no end magic and
    // usually half a chunk.
    let stream = bounded_messages(input, buf, true)?;
    let tmp = crate::writer::part_path(&output.with_extension("recovering"));
    let file = std::fs::File::create(&tmp).map_err(|source| ReadError::Write {
        path: tmp.clone(),
        source: WriteError::Create {
            path: tmp.clone(),
            source,
        },
    })?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .library(concat!(
            "seeker-recorder ",
            env!("CARGO_PKG_VERSION"),
            " (recovered)"
        ))
        .create(std::io::BufWriter::new(file))
        .map_err(|e| write_err(e.into()))?;
    let mut out = Recovered {
        output: output.to_owned(),
        messages: 0,
        channels: 0,
        truncated: None,
        last_log_time_ns: None,
    };
    let mut channels = std::collections::BTreeSet::new();
    for m in stream {
        match m {
            Ok(m) => {
                writer.write(&m).map_err(|e| write_err(e.into()))?;
                channels.insert(m.channel.id);
                out.messages += 1;
                out.last_log_time_ns = Some(out.last_log_time_ns.unwrap_or(0).max(m.log_time));
            }
            Err(ReadError::Malformed { detail, .. }) => {
                out.truncated = Some(detail);
                break;
            }
            Err(e) => return Err(e),
        }
    }
    out.channels = channels.len();
    writer.finish().map_err(|e| write_err(e.into()))?;
    drop(writer);
    std::fs::rename(&tmp, output).map_err(|source| {
        write_err(WriteError::Rename {
            from: tmp.clone(),
            to: output.to_owned(),
            source,
        })
    })?;
    Ok(out)
}

/// Recovers every `*.mcap.part` in `dir` (left by a crash of an earlier run); returns what it did.
/// A `.part` that cannot be recovered is logged and left in place.
pub fn recover_leftovers(dir: &Path) -> Vec<Recovered> {
    recover_all(leftovers(dir))
}

/// The `*.mcap.part` files in `dir`, sorted.
pub fn leftovers(dir: &Path) -> Vec<PathBuf> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut parts: Vec<PathBuf> = rd
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(".mcap.part"))
        .collect();
    parts.sort();
    parts
}

/// Recovers each of `parts`; one that cannot be recovered is logged and left in place.
pub fn recover_all(parts: Vec<PathBuf>) -> Vec<Recovered> {
    let mut done = Vec::new();
    for p in parts {
        match recover(&p) {
            Ok(r) => done.push(r),
            Err(e) => warn!(error = %e, "leftover recording not recovered"),
        }
    }
    done
}

/// A convenience for tests and benches: an in-memory recording of `records` on `channels`.
pub fn write_to_vec(
    channels: &[crate::channels::ChannelSpec],
    records: &[crate::writer::Record],
    opts: &WriterOptions,
) -> Result<Vec<u8>, WriteError> {
    let mut sink = McapSink::new(std::io::Cursor::new(Vec::new()), channels, opts)?;
    for r in records {
        sink.write(r)?;
    }
    Ok(sink.finish()?.into_inner())
}
