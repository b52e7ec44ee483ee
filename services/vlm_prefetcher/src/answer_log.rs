//! The answer log: one JSON line per backend answer (kind, request fingerprint, request id, the
//! raw model text or the failure, tokens), appended to `vlm_answers.jsonl` in the run's output
//! directory. The replay backend answers from it. It never holds credentials: only what the
//! backend returned.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::backend::{BackendError, RawAnswer};
use crate::query::Kind;

/// One logged answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Record {
    /// [`Kind::name`].
    pub kind: String,
    /// [`crate::query::Request::fingerprint`], hex.
    pub fingerprint: String,
    pub request_id: u64,
    /// The backend's text; absent when the backend failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text: Option<String>,
    /// The failure, when the backend gave no text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(default)]
    pub prompt_tokens: u32,
    #[serde(default)]
    pub completion_tokens: u32,
    /// Run-clock latency of the call, ms.
    #[serde(default)]
    pub latency_ms: f64,
}

impl Record {
    /// The record of one backend call.
    pub fn of(
        kind: Kind,
        fingerprint: u64,
        request_id: u64,
        result: &Result<RawAnswer, BackendError>,
        latency_ms: f64,
    ) -> Self {
        let (text, error, p, c) = match result {
            Ok(a) => (
                Some(a.text.clone()),
                None,
                a.prompt_tokens,
                a.completion_tokens,
            ),
            Err(e) => (None, Some(e.to_string()), 0, 0),
        };
        Self {
            kind: kind.name().to_owned(),
            fingerprint: format!("{fingerprint:016x}"),
            request_id,
            text,
            error,
            prompt_tokens: p,
            completion_tokens: c,
            latency_ms,
        }
    }
}

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LogError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}:{line}: {message}")]
    Line {
        path: String,
        line: usize,
        message: String,
    },
}

/// Appends records to a log file.
#[derive(Debug)]
pub struct AnswerLog {
    file: std::io::BufWriter<std::fs::File>,
}

impl AnswerLog {
    /// Opens `path` for appending (creating its directory).
    pub fn open(path: &Path) -> std::io::Result<Self> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)?;
        Ok(Self {
            file: std::io::BufWriter::new(file),
        })
    }

    /// Writes one record as a line and flushes it (a crash loses no answer).
    pub fn append(&mut self, r: &Record) -> std::io::Result<()> {
        let line = serde_json::to_vec(r).map_err(std::io::Error::other)?;
        self.append_line(&line)
    }

    /// Writes one serialised record (JSON without a newline) as a line and flushes it.
    pub fn append_line(&mut self, line: &[u8]) -> std::io::Result<()> {
        self.file.write_all(line)?;
        self.file.write_all(b"\n")?;
        self.file.flush()
    }
}

/// The recording channel the service publishes every record on (`vlm/log`), one JSON record
/// per message.
pub const MCAP_CHANNEL: &str = "vlm/log";

/// Reads every record of a log: a `vlm_answers.jsonl`, or a recording (`.mcap`) with a
/// [`MCAP_CHANNEL`] channel. A malformed line or message is an error naming it; a truncated last
/// line (a crash) is skipped, and a damaged recording gives the records before the damage.
pub fn read(path: &Path) -> Result<Vec<Record>, LogError> {
    let p = path.display().to_string();
    let io = |source| LogError::Io {
        path: p.clone(),
        source,
    };
    // Only the magic decides: a recording is read once, by the MCAP reader.
    let mut head = [0u8; 8];
    let n =
        std::io::Read::read(&mut std::fs::File::open(path).map_err(io)?, &mut head).map_err(io)?;
    if head[..n].starts_with(seeker_recorder::read::MAGIC) {
        return read_mcap(path);
    }
    let bytes = std::fs::read(path).map_err(io)?;
    // Split bytes, not text: a crash can cut the last line inside a multi-byte character, and
    // that line is skipped like any other truncated one instead of failing the whole read.
    let mut lines: Vec<&[u8]> = bytes.split(|&b| b == b'\n').collect();
    if bytes.is_empty() || bytes.ends_with(b"\n") {
        lines.pop();
    }
    let n = lines.len();
    let mut out = Vec::new();
    for (i, raw) in lines.iter().enumerate() {
        let last = i + 1 == n;
        let line = match std::str::from_utf8(raw.strip_suffix(b"\r").unwrap_or(raw)) {
            Ok(line) => line,
            Err(_) if last => break,
            Err(e) => {
                return Err(LogError::Line {
                    path: p,
                    line: i + 1,
                    message: format!("not UTF-8: {e}"),
                });
            }
        };
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<Record>(line) {
            Ok(r) if Kind::from_name(&r.kind).is_some() => out.push(r),
            Ok(r) => {
                return Err(LogError::Line {
                    path: p,
                    line: i + 1,
                    message: format!("unknown kind {:?}", r.kind),
                });
            }
            Err(_) if last => break,
            Err(e) => {
                return Err(LogError::Line {
                    path: p,
                    line: i + 1,
                    message: e.to_string(),
                });
            }
        }
    }
    Ok(out)
}

fn read_mcap(path: &Path) -> Result<Vec<Record>, LogError> {
    let p = path.display().to_string();
    let mut out = Vec::new();
    let mut bad: Option<LogError> = None;
    let mut n = 0usize;
    let result = seeker_recorder::read::for_each_message(path, &[MCAP_CHANNEL], |_, _, data| {
        n += 1;
        if bad.is_some() {
            return;
        }
        match serde_json::from_slice::<Record>(data) {
            Ok(r) if Kind::from_name(&r.kind).is_some() => out.push(r),
            Ok(r) => {
                bad = Some(LogError::Line {
                    path: p.clone(),
                    line: n,
                    message: format!("{MCAP_CHANNEL} message {n}: unknown kind {:?}", r.kind),
                })
            }
            Err(e) => {
                bad = Some(LogError::Line {
                    path: p.clone(),
                    line: n,
                    message: format!("{MCAP_CHANNEL} message {n}: {e}"),
                })
            }
        }
    });
    if let Some(e) = bad {
        return Err(e);
    }
    match result {
        Ok(_) => {}
        // A recording cut by a crash replays up to the damage, as its sensor streams do.
        Err(e @ seeker_recorder::read::ReadError::Malformed { .. }) => {
            tracing::warn!(error = %e, records = out.len(), "recording damaged; replaying the answers before the damage");
        }
        Err(e) => {
            return Err(LogError::Io {
                path: p,
                source: std::io::Error::other(e.to_string()),
            });
        }
    }
    if out.is_empty() && n == 0 {
        tracing::warn!(path = %p, "recording holds no {MCAP_CHANNEL} messages; nothing to replay");
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_s_answer_channel_reads_like_the_log_file_and_damage_is_handled() {
        use seeker_recorder::channels::{TopicKind, channel_spec};
        use seeker_recorder::read::write_to_vec;
        use seeker_recorder::writer::{Record as McapRecord, WriterOptions};
        let recs = [
            Record::of(
                Kind::NextRoom,
                0xab,
                1,
                &Ok(RawAnswer {
                    text: "{\"final_answer\": 1}".into(),
                    prompt_tokens: 9,
                    completion_tokens: 3,
                }),
                40.0,
            ),
            Record::of(
                Kind::SelectCandidate,
                0xcd,
                2,
                &Err(BackendError::Timeout(500)),
                500.0,
            ),
        ];
        let channels = [
            channel_spec("vlm/answer", TopicKind::VlmAnswer),
            channel_spec(MCAP_CHANNEL, TopicKind::VlmLog),
        ];
        let msg = |channel, t, data: Vec<u8>| McapRecord {
            channel,
            log_time_ns: t,
            publish_time_ns: t,
            data,
        };
        let mut msgs = vec![msg(0, 1, b"{}".to_vec())];
        msgs.extend(
            recs.iter()
                .enumerate()
                .map(|(i, r)| msg(1, 2 + i as u64, serde_json::to_vec(r).unwrap())),
        );
        let bytes = write_to_vec(&channels, &msgs, &WriterOptions::default()).unwrap();
        let dir = std::env::temp_dir().join(format!("vlm-log-mcap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.mcap");
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(read(&path).unwrap(), recs.to_vec());
        // A record the service could not have written is refused, naming the message.
        msgs.push(msg(
            1,
            9,
            b"{\"kind\": \"dance\", \"fingerprint\": \"0\", \"request_id\": 1}".to_vec(),
        ));
        std::fs::write(
            &path,
            write_to_vec(&channels, &msgs, &WriterOptions::default()).unwrap(),
        )
        .unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(
            e.contains("vlm/log message 3") && e.contains("dance"),
            "{e}"
        );
        // A recording cut short gives what it holds before the cut, never a panic.
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let cut = read(&path).unwrap();
        assert!(cut.len() <= recs.len());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn records_round_trip_and_a_truncated_last_line_is_skipped() {
        let dir = std::env::temp_dir().join(format!("vlm-log-{}", std::process::id()));
        let path = dir.join("a/vlm_answers.jsonl");
        let mut log = AnswerLog::open(&path).unwrap();
        let ok = Record::of(
            Kind::NextRoom,
            0xabc,
            1,
            &Ok(RawAnswer {
                text: "{\"final_answer\": 2}".into(),
                prompt_tokens: 5,
                completion_tokens: 2,
            }),
            12.0,
        );
        let err = Record::of(
            Kind::SelectCandidate,
            1,
            2,
            &Err(BackendError::Http(503)),
            3.0,
        );
        log.append(&ok).unwrap();
        log.append(&err).unwrap();
        drop(log);
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        f.write_all(b"{\"kind\": \"next_ro").unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back, vec![ok, err.clone()]);
        assert_eq!(err.error.as_deref(), Some("HTTP status 503"));
        std::fs::write(&path, "garbage\n{}\n").unwrap();
        assert!(matches!(read(&path), Err(LogError::Line { line: 1, .. })));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
