//! The MCAP writer: chunked, zstd-compressed, indexed, with a summary; crash-tolerant by writing
//! `<name>.mcap.part`, closing a chunk and flushing at least once per flush period, and renaming
//! to `<name>.mcap` only once the summary is written.
//!
//! [`McapSink`] is the writer over any seekable byte sink (tests use failing sinks);
//! [`Recording`] adds the file naming and the final rename; [`spawn_writer`] runs a recording on
//! its own thread behind a bounded queue so that a slow disk drops messages instead of slowing
//! the subscribers (and through them, nobody: iceoryx2 never back-pressures a publisher).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};
use tracing::{error, info, warn};

use crate::channels::ChannelSpec;

/// Suffix of a recording that is still being written (or was left by a crash).
pub const PART_SUFFIX: &str = ".part";

/// One encoded message for channel `channel` (an index into the recording's channel list).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Record {
    pub channel: usize,
    /// When the recorder received it, on the run clock.
    pub log_time_ns: u64,
    /// When it was measured (its header stamp).
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// How chunks are cut, compressed and flushed.
#[derive(Debug, Clone, Copy)]
pub struct WriterOptions {
    /// Longest time written data may stay unflushed.
    pub flush_period: Duration,
    /// Uncompressed size at which a chunk is closed early.
    pub chunk_size_bytes: u64,
    pub zstd_level: u32,
    /// `fsync` on every flush.
    pub fsync: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            flush_period: Duration::from_millis(500),
            chunk_size_bytes: 4 * 1024 * 1024,
            zstd_level: 1,
            fsync: false,
        }
    }
}

/// Why writing a recording failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WriteError {
    /// The output directory could not be created.
    #[error("{path}: cannot create the output directory: {source}")]
    CreateDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The output file could not be created.
    #[error("{path}: cannot create: {source}")]
    Create {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Writing MCAP records failed (disk full, I/O error).
    #[error("writing MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// The finished file could not be renamed into place.
    #[error("{from} -> {to}: cannot rename: {source}")]
    Rename {
        from: PathBuf,
        to: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A record names a channel the recording does not have.
    #[error("no channel {0}")]
    UnknownChannel(usize),
    /// An earlier write failed; the file is abandoned (its `.part` stays for recovery).
    #[error("the recording failed earlier and takes no more messages")]
    Failed,
}

/// Counters of one recording, shared between the subscribers and the writer thread.
#[derive(Debug, Default)]
pub struct Stats {
    /// Messages the subscribers handed to the writer queue.
    pub queued: AtomicU64,
    /// Messages dropped because the writer queue was full (the disk did not keep up).
    pub dropped_queue_full: AtomicU64,
    /// Messages dropped because the output failed (unwritable).
    pub dropped_write_failed: AtomicU64,
    /// Messages dropped while the disk was full (the recording goes on once there is room).
    pub dropped_disk_full: AtomicU64,
    /// Messages that could not be encoded (malformed payloads).
    pub encode_errors: AtomicU64,
    /// Messages written.
    pub written: AtomicU64,
    /// Message payload bytes written (before compression).
    pub bytes: AtomicU64,
    /// Flushes (closed chunks pushed to the file).
    pub flushes: AtomicU64,
    /// Write failures.
    pub write_errors: AtomicU64,
}

impl Stats {
    fn add(c: &AtomicU64, n: u64) {
        c.fetch_add(n, Ordering::Relaxed);
    }

    /// A plain copy of the counters.
    pub fn snapshot(&self) -> StatsSnapshot {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        StatsSnapshot {
            queued: g(&self.queued),
            dropped_queue_full: g(&self.dropped_queue_full),
            dropped_write_failed: g(&self.dropped_write_failed),
            dropped_disk_full: g(&self.dropped_disk_full),
            encode_errors: g(&self.encode_errors),
            written: g(&self.written),
            bytes: g(&self.bytes),
            flushes: g(&self.flushes),
            write_errors: g(&self.write_errors),
        }
    }
}

/// A copy of [`Stats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StatsSnapshot {
    pub queued: u64,
    pub dropped_queue_full: u64,
    pub dropped_write_failed: u64,
    pub dropped_disk_full: u64,
    pub encode_errors: u64,
    pub written: u64,
    pub bytes: u64,
    pub flushes: u64,
    pub write_errors: u64,
}

/// An MCAP writer over `W` with a fixed list of channels.
pub struct McapSink<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channel_ids: Vec<u16>,
    sequences: Vec<u32>,
    failed: bool,
}

impl<W: Write + Seek> McapSink<W> {
    /// Starts an MCAP stream on `w` and registers `channels` with their schemas.
    pub fn new(w: W, channels: &[ChannelSpec], opts: &WriterOptions) -> Result<Self, WriteError> {
        let mut writer = WriteOptions::new()
            .profile("")
            .library(concat!("seeker-recorder ", env!("CARGO_PKG_VERSION")))
            .compression(Some(Compression::Zstd))
            .compression_level(opts.zstd_level)
            .chunk_size(Some(opts.chunk_size_bytes))
            .create(w)?;
        let mut channel_ids = Vec::with_capacity(channels.len());
        for c in channels {
            let schema = writer.add_schema(&c.schema.name, c.schema.encoding, &c.schema.data)?;
            let id = writer.add_channel(schema, &c.topic, c.message_encoding, &BTreeMap::new())?;
            channel_ids.push(id);
        }
        Ok(Self {
            writer,
            sequences: vec![0; channel_ids.len()],
            channel_ids,
            failed: false,
        })
    }

    /// Writes one message into the current chunk.
    pub fn write(&mut self, r: &Record) -> Result<(), WriteError> {
        if self.failed {
            return Err(WriteError::Failed);
        }
        let id = *self
            .channel_ids
            .get(r.channel)
            .ok_or(WriteError::UnknownChannel(r.channel))?;
        let seq = &mut self.sequences[r.channel];
        let header = MessageHeader {
            channel_id: id,
            sequence: *seq,
            log_time: r.log_time_ns,
            publish_time: r.publish_time_ns,
        };
        *seq = seq.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, &r.data)
            .map_err(|e| self.fail(e))
    }

    /// Closes the current chunk (with its message index) and flushes it to `W`.
    pub fn flush(&mut self) -> Result<(), WriteError> {
        if self.failed {
            return Err(WriteError::Failed);
        }
        self.writer.flush().map_err(|e| self.fail(e))
    }

    /// Writes the summary (schemas, channels, statistics, chunk indexes) and the footer.
    pub fn finish(mut self) -> Result<W, WriteError> {
        if self.failed {
            return Err(WriteError::Failed);
        }
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }

    fn fail(&mut self, e: mcap::McapError) -> WriteError {
        self.failed = true;
        WriteError::Mcap(e)
    }
}

/// A buffered file whose `flush` also reaches the disk when asked to (`fsync`).
pub struct OutputFile {
    inner: BufWriter<File>,
    fsync: bool,
}

impl Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        if self.fsync {
            self.inner.get_ref().sync_data()?;
        }
        Ok(())
    }
}

impl Seek for OutputFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// A recording on disk: written to `<path>.part`, renamed to `<path>` by [`Recording::finish`].
pub struct Recording {
    sink: McapSink<OutputFile>,
    path: PathBuf,
    part: PathBuf,
}

/// `<path>.part`.
pub fn part_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(PART_SUFFIX);
    PathBuf::from(s)
}

/// The first of `<dir>/<name>.mcap`, `<dir>/<name>-1.mcap`, … for which neither the file nor its
/// `.part` exists.
pub fn free_path(dir: &Path, name: &str) -> PathBuf {
    let mut n = 0u32;
    loop {
        let file = if n == 0 {
            format!("{name}.mcap")
        } else {
            format!("{name}-{n}.mcap")
        };
        let p = dir.join(file);
        if !p.exists() && !part_path(&p).exists() {
            return p;
        }
        n += 1;
    }
}

impl Recording {
    /// Creates `<path>.part` (and its directory) and writes the MCAP header and channels.
    pub fn create(
        path: &Path,
        channels: &[ChannelSpec],
        opts: &WriterOptions,
    ) -> Result<Self, WriteError> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|source| WriteError::CreateDir {
                path: dir.to_owned(),
                source,
            })?;
        }
        let part = part_path(path);
        let file = File::create(&part).map_err(|source| WriteError::Create {
            path: part.clone(),
            source,
        })?;
        let out = OutputFile {
            inner: BufWriter::with_capacity(1 << 20, file),
            fsync: opts.fsync,
        };
        let mut sink = McapSink::new(out, channels, opts)?;
        // The header and channels reach the file at once: a crash before the first flush still
        // leaves a `.part` that recovery recognises as MCAP.
        sink.flush()?;
        Ok(Self {
            sink,
            path: path.to_owned(),
            part,
        })
    }

    /// Where the finished recording will be.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file being written.
    pub fn part(&self) -> &Path {
        &self.part
    }

    /// See [`McapSink::write`].
    pub fn write(&mut self, r: &Record) -> Result<(), WriteError> {
        self.sink.write(r)
    }

    /// See [`McapSink::flush`].
    pub fn flush(&mut self) -> Result<(), WriteError> {
        self.sink.flush()
    }

    /// Writes the summary, flushes and renames `<path>.part` to `<path>`.
    pub fn finish(self) -> Result<PathBuf, WriteError> {
        let mut out = self.sink.finish()?;
        out.fsync = true;
        out.flush().map_err(|e| WriteError::Mcap(e.into()))?;
        drop(out);
        std::fs::rename(&self.part, &self.path).map_err(|source| WriteError::Rename {
            from: self.part.clone(),
            to: self.path.clone(),
            source,
        })?;
        Ok(self.path)
    }
}

/// What a writer thread writes into: a [`Recording`], or a fake in tests.
pub trait Output: Send + 'static {
    /// Writes one message.
    fn write(&mut self, r: &Record) -> Result<(), WriteError>;
    /// Pushes everything written so far to the file.
    fn flush(&mut self) -> Result<(), WriteError>;
    /// Completes the output; returns where it is.
    fn finish(self) -> Result<PathBuf, WriteError>;
    /// The file being written, for messages.
    fn describe(&self) -> String;
}

impl Output for Recording {
    fn write(&mut self, r: &Record) -> Result<(), WriteError> {
        Recording::write(self, r)
    }
    fn flush(&mut self) -> Result<(), WriteError> {
        Recording::flush(self)
    }
    fn finish(self) -> Result<PathBuf, WriteError> {
        Recording::finish(self)
    }
    fn describe(&self) -> String {
        self.part.display().to_string()
    }
}

/// A recording that continues in a new file (`<name>-1.mcap`, `<name>-2.mcap`, …) once the file
/// being written reaches `max_bytes`: every file is a complete, indexed recording of its stretch,
/// and a long run never grows one file past what a disk or a viewer handles. The size is checked
/// at each flush, so a file ends within one flush period's data past the limit.
pub struct Rotating {
    current: Recording,
    dir: PathBuf,
    name: String,
    channels: Vec<ChannelSpec>,
    opts: WriterOptions,
    max_bytes: u64,
    /// Messages in the file being written.
    in_current: u64,
    /// Files already finished, oldest first.
    pub finished: Vec<PathBuf>,
}

impl Rotating {
    /// Starts the first file; `max_bytes = 0` never rotates.
    pub fn create(
        dir: &Path,
        name: &str,
        channels: &[ChannelSpec],
        opts: &WriterOptions,
        max_bytes: u64,
    ) -> Result<Self, WriteError> {
        let current = Recording::create(&free_path(dir, name), channels, opts)?;
        Ok(Self {
            current,
            dir: dir.to_owned(),
            name: name.to_owned(),
            channels: channels.to_vec(),
            opts: *opts,
            max_bytes,
            in_current: 0,
            finished: Vec::new(),
        })
    }

    /// The file being written.
    pub fn part(&self) -> &Path {
        self.current.part()
    }

    fn rotate_if_full(&mut self) -> Result<(), WriteError> {
        if self.max_bytes == 0 {
            return Ok(());
        }
        let size = std::fs::metadata(self.current.part()).map_or(0, |m| m.len());
        if size < self.max_bytes {
            return Ok(());
        }
        // The next file exists before the full one is finished, so nothing waits on the rename.
        let next = Recording::create(
            &free_path(&self.dir, &self.name),
            &self.channels,
            &self.opts,
        )?;
        let full = std::mem::replace(&mut self.current, next);
        self.in_current = 0;
        let path = full.finish()?;
        info!(path = %path.display(), bytes = size, next = %self.current.part().display(), "recording rotated");
        self.finished.push(path);
        Ok(())
    }
}

impl Output for Rotating {
    fn write(&mut self, r: &Record) -> Result<(), WriteError> {
        self.current.write(r)?;
        self.in_current += 1;
        Ok(())
    }
    fn flush(&mut self) -> Result<(), WriteError> {
        self.current.flush()?;
        self.rotate_if_full()
    }
    fn finish(mut self) -> Result<PathBuf, WriteError> {
        // A file opened by a rotation right before the end holds nothing: it goes.
        if self.in_current == 0
            && let Some(last) = self.finished.pop()
        {
            let part = self.current.part().to_owned();
            drop(self.current);
            let _ = std::fs::remove_file(part);
            return Ok(last);
        }
        self.current.finish()
    }
    fn describe(&self) -> String {
        self.current.part().display().to_string()
    }
}

/// The sending side of a writer thread's queue: never blocks, drops and counts when full.
#[derive(Clone)]
pub struct RecordQueue {
    tx: SyncSender<Record>,
    stats: Arc<Stats>,
}

impl RecordQueue {
    /// Queues `r`; returns false (and counts a drop) when the writer is behind or gone.
    pub fn push(&self, r: Record) -> bool {
        match self.tx.try_send(r) {
            Ok(()) => {
                Stats::add(&self.stats.queued, 1);
                true
            }
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                Stats::add(&self.stats.dropped_queue_full, 1);
                false
            }
        }
    }

    /// The shared counters.
    pub fn stats(&self) -> &Arc<Stats> {
        &self.stats
    }
}

/// A writer thread: drops its queue's sender to finish it, then join for the final path.
pub struct WriterThread {
    pub queue: RecordQueue,
    pub handle: JoinHandle<Result<PathBuf, WriteError>>,
}

/// Runs `rec` on its own thread behind a queue of `capacity` records.
pub fn spawn_writer<O: Output>(
    rec: O,
    capacity: usize,
    flush_period: Duration,
    stats: Arc<Stats>,
) -> std::io::Result<WriterThread> {
    let (tx, rx) = std::sync::mpsc::sync_channel(capacity.max(1));
    let thread_stats = Arc::clone(&stats);
    let handle = std::thread::Builder::new()
        .name("mcap-writer".into())
        .spawn(move || writer_loop(rec, rx, flush_period, &thread_stats))?;
    Ok(WriterThread {
        queue: RecordQueue { tx, stats },
        handle,
    })
}

fn writer_loop<O: Output>(
    mut rec: O,
    rx: Receiver<Record>,
    flush_period: Duration,
    stats: &Stats,
) -> Result<PathBuf, WriteError> {
    // Deadline of the oldest unflushed message; none while everything is on disk.
    let mut flush_due: Option<Instant> = None;
    let mut failure: Option<WriteError> = None;
    loop {
        let timeout = flush_due
            .map(|t| t.saturating_duration_since(Instant::now()))
            .unwrap_or(Duration::from_secs(1));
        match rx.recv_timeout(timeout) {
            Ok(r) => {
                if failure.is_some() {
                    Stats::add(&stats.dropped_write_failed, 1);
                } else if seeker_runtime::faults::disk_full() {
                    // Refused before a byte reaches the file, so the recording stays valid and
                    // resumes when there is room again; the gap is counted.
                    if stats.dropped_disk_full.fetch_add(1, Ordering::Relaxed) == 0 {
                        warn!(part = %rec.describe(), "disk full; dropping messages until there is room");
                    }
                } else {
                    let len = r.data.len() as u64;
                    match rec.write(&r) {
                        Ok(()) => {
                            Stats::add(&stats.written, 1);
                            Stats::add(&stats.bytes, len);
                            flush_due.get_or_insert_with(|| Instant::now() + flush_period);
                        }
                        Err(e) => {
                            error!(error = %e, part = %rec.describe(), "recording failed; dropping from now on");
                            Stats::add(&stats.write_errors, 1);
                            Stats::add(&stats.dropped_write_failed, 1);
                            failure = Some(e);
                        }
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if failure.is_none() && flush_due.is_some_and(|t| Instant::now() >= t) {
            flush_due = None;
            match rec.flush() {
                Ok(()) => Stats::add(&stats.flushes, 1),
                Err(e) => {
                    error!(error = %e, part = %rec.describe(), "recording failed; dropping from now on");
                    Stats::add(&stats.write_errors, 1);
                    failure = Some(e);
                }
            }
        }
    }
    if let Some(e) = failure {
        return Err(e);
    }
    let path = rec.finish()?;
    info!(path = %path.display(), "recording finished");
    Ok(path)
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use super::*;
    use crate::channels::{TopicKind, channel_spec};

    /// A sink that accepts `limit` bytes and then fails like a full disk.
    struct FullDisk {
        inner: Cursor<Vec<u8>>,
        limit: usize,
    }

    impl Write for FullDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.inner.position() as usize + buf.len() > self.limit {
                return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
            }
            self.inner.write(buf)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for FullDisk {
        fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(pos)
        }
    }

    fn channels() -> Vec<ChannelSpec> {
        vec![channel_spec("sys/heartbeat", TopicKind::Heartbeat)]
    }

    #[test]
    fn a_full_disk_is_an_error_and_later_writes_are_refused_not_a_panic() {
        let disk = FullDisk {
            inner: Cursor::new(Vec::new()),
            limit: 4096,
        };
        let mut sink = McapSink::new(disk, &channels(), &WriterOptions::default()).unwrap();
        let mut failed = false;
        for i in 0..1000u64 {
            let r = Record {
                channel: 0,
                log_time_ns: i,
                publish_time_ns: i,
                data: vec![7; 100],
            };
            let res = sink.write(&r).and_then(|()| sink.flush());
            if res.is_err() {
                failed = true;
                break;
            }
        }
        assert!(failed, "a 4 KiB disk must fill up");
        assert!(matches!(
            sink.write(&Record {
                channel: 0,
                log_time_ns: 0,
                publish_time_ns: 0,
                data: vec![]
            }),
            Err(WriteError::Failed)
        ));
        assert!(sink.finish().is_err());
    }

    /// An output that accepts `ok` messages, then fails like a full disk.
    struct FillsUp {
        ok: usize,
    }

    impl Output for FillsUp {
        fn write(&mut self, _: &Record) -> Result<(), WriteError> {
            if self.ok == 0 {
                return Err(WriteError::Mcap(
                    std::io::Error::from_raw_os_error(28).into(),
                ));
            }
            self.ok -= 1;
            Ok(())
        }
        fn flush(&mut self) -> Result<(), WriteError> {
            Ok(())
        }
        fn finish(self) -> Result<PathBuf, WriteError> {
            Ok(PathBuf::from("fake.mcap"))
        }
        fn describe(&self) -> String {
            "fake".into()
        }
    }

    #[test]
    fn a_disk_that_fills_up_mid_run_is_reported_and_its_drops_counted() {
        let stats = Arc::new(Stats::default());
        let w = spawn_writer(
            FillsUp { ok: 10 },
            1000,
            Duration::from_millis(50),
            Arc::clone(&stats),
        )
        .unwrap();
        for i in 0..25 {
            assert!(w.queue.push(Record {
                channel: 0,
                log_time_ns: i,
                publish_time_ns: i,
                data: vec![1, 2, 3],
            }));
        }
        drop(w.queue);
        let result = w.handle.join().expect("the writer thread does not panic");
        assert!(matches!(result, Err(WriteError::Mcap(_))), "{result:?}");
        let s = stats.snapshot();
        assert_eq!(s.written, 10);
        assert_eq!(s.write_errors, 1);
        assert_eq!(s.dropped_write_failed, 15);
    }

    #[test]
    fn a_long_recording_rotates_into_valid_files_that_together_hold_every_message() {
        let dir = std::env::temp_dir().join(format!("seeker-rec-rotate-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let opts = WriterOptions {
            chunk_size_bytes: 16 * 1024,
            ..WriterOptions::default()
        };
        let mut rec = Rotating::create(&dir, "r", &channels(), &opts, 64 * 1024).unwrap();
        // Incompressible payloads, so the files really grow.
        let mut x = 0x2545_f491_4f6c_dd1du64;
        for i in 0..400u64 {
            let data = (0..1024)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                    x as u8
                })
                .collect();
            rec.write(&Record {
                channel: 0,
                log_time_ns: i,
                publish_time_ns: i,
                data,
            })
            .unwrap();
            if i % 20 == 19 {
                rec.flush().unwrap();
            }
        }
        let mut files = rec.finished.clone();
        let last = rec.finish().unwrap();
        if files.last() != Some(&last) {
            files.push(last);
        }
        // No empty file is left behind by a rotation at the very end.
        let on_disk = std::fs::read_dir(&dir).unwrap().count();
        assert_eq!(on_disk, files.len());
        assert!(files.len() >= 4, "{files:?}");
        let mut total = 0;
        let mut last_end = None;
        for f in &files {
            let info = crate::read::validate(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            total += info.messages;
            let (start, end) = info.time_range_ns.unwrap();
            // Each file continues where the previous ended.
            if let Some(prev) = last_end {
                assert_eq!(start, prev + 1, "{}", f.display());
            }
            last_end = Some(end);
        }
        assert_eq!(total, 400);
        assert_eq!(files[0], dir.join("r.mcap"));
        assert_eq!(files[1], dir.join("r-1.mcap"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_full_queue_drops_and_counts_instead_of_blocking() {
        let stats = Arc::new(Stats::default());
        // No writer thread drains this queue: every push past its capacity must return at once.
        let (tx, _rx) = std::sync::mpsc::sync_channel(4);
        let q = RecordQueue {
            tx,
            stats: Arc::clone(&stats),
        };
        let pushed = (0..10)
            .filter(|&i| {
                q.push(Record {
                    channel: 0,
                    log_time_ns: i,
                    publish_time_ns: i,
                    data: vec![],
                })
            })
            .count();
        assert_eq!(pushed, 4);
        assert_eq!(stats.snapshot().dropped_queue_full, 6);
    }

    #[test]
    fn an_unknown_channel_is_refused() {
        let mut sink = McapSink::new(
            Cursor::new(Vec::new()),
            &channels(),
            &WriterOptions::default(),
        )
        .unwrap();
        let r = Record {
            channel: 5,
            log_time_ns: 0,
            publish_time_ns: 0,
            data: vec![],
        };
        assert!(matches!(sink.write(&r), Err(WriteError::UnknownChannel(5))));
    }

    #[test]
    fn free_path_skips_finished_and_partial_recordings() {
        let dir = std::env::temp_dir().join(format!("seeker-rec-free-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        assert_eq!(free_path(&dir, "r"), dir.join("r.mcap"));
        std::fs::write(dir.join("r.mcap"), b"").unwrap();
        std::fs::write(dir.join("r-1.mcap.part"), b"").unwrap();
        assert_eq!(free_path(&dir, "r"), dir.join("r-2.mcap"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_output_directory_that_is_a_file_is_a_clear_error() {
        let file = std::env::temp_dir().join(format!("seeker-rec-notdir-{}", std::process::id()));
        std::fs::write(&file, b"x").unwrap();
        let err = Recording::create(&file.join("r.mcap"), &channels(), &WriterOptions::default())
            .err()
            .expect("cannot create a recording under a file");
        assert!(
            matches!(
                err,
                WriteError::CreateDir { .. } | WriteError::Create { .. }
            ),
            "{err}"
        );
        let _ = std::fs::remove_file(&file);
    }
}
