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
        let line = serde_json::to_string(r).map_err(std::io::Error::other)?;
        self.file.write_all(line.as_bytes())?;
        self.file.write_all(b"\n")?;
        self.file.flush()
    }
}

/// Reads every record of a log; a malformed line is an error naming it (a truncated last line,
/// from a crash, is skipped).
pub fn read(path: &Path) -> Result<Vec<Record>, LogError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: p.clone(),
        source,
    })?;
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

#[cfg(test)]
mod tests {
    use super::*;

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
