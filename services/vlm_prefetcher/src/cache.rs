//! The answer cache: a query whose backend input is the same as an earlier one's gets the earlier
//! checked answer back at once instead of another VLM call (≈ 1.2 s for a real model, SysNav
//! §B.4). Only answers that parsed and passed their checks are kept; a backend error, a timeout
//! or garbage is never served again.
//!
//! The key is everything the backend reads: kind, backend, the prompt (system and user text, the
//! answer schema, every image's pixels) and the request's fingerprint; for a backend that reasons
//! on the decoded scene rather than the prompt text (the prior), also the scene revision. Bounded
//! by `capacity` (oldest out first) and by age (`ttl_s` on the run clock). Checkpointed to a
//! file so a restarted prefetcher keeps what it learnt; a file that cannot be read is reported
//! and the cache starts empty.

use std::collections::{HashMap, VecDeque};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::backend::RawAnswer;
use crate::query::Query;

/// Cache settings (`[settings.cache]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CacheConfig {
    /// Answers kept; 0 switches the cache off.
    pub capacity: usize,
    /// An answer older than this (run clock) is not served (s).
    pub ttl_s: f64,
    /// Checkpoint file; empty: none. Restored at start when it exists.
    pub checkpoint_path: String,
    /// Period of checkpoint writes (run clock), only when the cache changed (s).
    pub checkpoint_period_s: f64,
}

impl Default for CacheConfig {
    fn default() -> Self {
        Self {
            capacity: 512,
            ttl_s: 300.0,
            checkpoint_path: String::new(),
            checkpoint_period_s: 2.0,
        }
    }
}

/// One kept answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Entry {
    key: u64,
    text: String,
    prompt_tokens: u32,
    completion_tokens: u32,
    stored_ns: u64,
}

/// The checkpoint file's content.
#[derive(Debug, Serialize, Deserialize)]
struct File {
    version: u32,
    entries: Vec<Entry>,
}

const FILE_VERSION: u32 = 1;

/// Why a checkpoint could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CacheFileError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a cache checkpoint: {message}")]
    Format { path: String, message: String },
    #[error("{path}: cache checkpoint version {found}, expected {FILE_VERSION}")]
    Version { path: String, found: u32 },
}

/// Counts of cache use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct CacheCounters {
    pub hits: u64,
    pub misses: u64,
    pub stored: u64,
    pub evicted: u64,
    pub expired: u64,
    pub restored: u64,
}

/// The bounded answer cache.
#[derive(Debug, Default)]
pub struct AnswerCache {
    cfg: CacheConfig,
    entries: HashMap<u64, Entry>,
    /// Keys, oldest first.
    order: VecDeque<u64>,
    dirty: bool,
    pub counters: CacheCounters,
}

/// The key of `q` for a backend named `backend`; `reads_prompt` is false for backends that
/// reason on the decoded scene, whose revision then joins the key.
pub fn key(q: &Query, backend: &str, reads_prompt: bool) -> u64 {
    let mut h = seeker_runtime::checksum::Fnv1a::default();
    h.u32(q.kind.wire());
    for s in [backend, &q.prompt.system, &q.prompt.user] {
        h.bytes(s.as_bytes());
        h.u32(0xff);
    }
    if let Some(schema) = &q.prompt.schema {
        h.bytes(schema.to_string().as_bytes());
    }
    for im in &q.prompt.images {
        h.bytes(im.caption.as_bytes());
        h.u32(im.image.width);
        h.u32(im.image.height);
        let sum = seeker_runtime::checksum::sum64(&im.image.rgb);
        h.u32(sum as u32);
        h.u32((sum >> 32) as u32);
    }
    let f = q.request.fingerprint();
    h.u32(f as u32);
    h.u32((f >> 32) as u32);
    if !reads_prompt {
        h.u32(q.scene.revision as u32);
        h.u32((q.scene.revision >> 32) as u32);
    }
    h.0
}

impl AnswerCache {
    pub fn new(cfg: CacheConfig) -> Self {
        Self {
            cfg,
            ..Self::default()
        }
    }

    pub fn enabled(&self) -> bool {
        self.cfg.capacity > 0
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn ttl_ns(&self) -> u64 {
        (self.cfg.ttl_s.max(0.0) * 1e9) as u64
    }

    /// The kept answer of `key` at run-clock time `now_ns`, if any and fresh.
    pub fn get(&mut self, key: u64, now_ns: u64) -> Option<RawAnswer> {
        if !self.enabled() {
            return None;
        }
        let ttl = self.ttl_ns();
        match self.entries.get(&key) {
            Some(e) if now_ns >= e.stored_ns && now_ns - e.stored_ns <= ttl => {
                self.counters.hits += 1;
                Some(RawAnswer {
                    text: e.text.clone(),
                    prompt_tokens: e.prompt_tokens,
                    completion_tokens: e.completion_tokens,
                })
            }
            Some(_) => {
                // Too old, or stored under a clock that has since been reset.
                self.entries.remove(&key);
                self.order.retain(|&k| k != key);
                self.counters.expired += 1;
                self.counters.misses += 1;
                self.dirty = true;
                None
            }
            None => {
                self.counters.misses += 1;
                None
            }
        }
    }

    /// Keeps a checked answer.
    pub fn put(&mut self, key: u64, raw: &RawAnswer, now_ns: u64) {
        if !self.enabled() {
            return;
        }
        self.insert(Entry {
            key,
            text: raw.text.clone(),
            prompt_tokens: raw.prompt_tokens,
            completion_tokens: raw.completion_tokens,
            stored_ns: now_ns,
        });
        self.counters.stored += 1;
    }

    /// Adds `e`, replacing an entry of its key, and evicts the oldest beyond the capacity.
    fn insert(&mut self, e: Entry) {
        let key = e.key;
        if self.entries.insert(key, e).is_some() {
            self.order.retain(|&k| k != key);
        }
        self.order.push_back(key);
        while self.entries.len() > self.cfg.capacity {
            let Some(old) = self.order.pop_front() else {
                break;
            };
            self.entries.remove(&old);
            self.counters.evicted += 1;
        }
        self.dirty = true;
    }

    /// Whether the cache changed since the last [`Self::save`].
    pub fn dirty(&self) -> bool {
        self.dirty
    }

    /// Writes the cache to `path` (a temporary file, then renamed: a crash leaves the previous
    /// checkpoint).
    pub fn save(&mut self, path: &Path) -> Result<(), CacheFileError> {
        let io = |source| CacheFileError::Io {
            path: path.display().to_string(),
            source,
        };
        let file = File {
            version: FILE_VERSION,
            entries: self
                .order
                .iter()
                .filter_map(|k| self.entries.get(k).cloned())
                .collect(),
        };
        let bytes = serde_json::to_vec(&file).map_err(|e| CacheFileError::Format {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, bytes).map_err(io)?;
        std::fs::rename(&tmp, path).map_err(io)?;
        self.dirty = false;
        Ok(())
    }

    /// Restores a checkpoint written by [`Self::save`]; entries stored after `now_ns` (another
    /// run's clock) or past the age limit are left out. Returns the entries restored.
    pub fn load(&mut self, path: &Path, now_ns: u64) -> Result<usize, CacheFileError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| CacheFileError::Io {
            path: p.clone(),
            source,
        })?;
        let file: File = serde_json::from_slice(&bytes).map_err(|e| CacheFileError::Format {
            path: p.clone(),
            message: e.to_string(),
        })?;
        if file.version != FILE_VERSION {
            return Err(CacheFileError::Version {
                path: p,
                found: file.version,
            });
        }
        let ttl = self.ttl_ns();
        let mut n = 0;
        if self.enabled() {
            for e in file.entries {
                if e.stored_ns <= now_ns && now_ns - e.stored_ns <= ttl {
                    self.insert(e);
                    n += 1;
                }
            }
        }
        self.counters.restored += n as u64;
        self.dirty = false;
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(text: &str) -> RawAnswer {
        RawAnswer {
            text: text.into(),
            prompt_tokens: 7,
            completion_tokens: 3,
        }
    }

    #[test]
    fn answers_are_served_until_too_old_and_the_oldest_leave_first() {
        let mut c = AnswerCache::new(CacheConfig {
            capacity: 2,
            ttl_s: 10.0,
            ..CacheConfig::default()
        });
        c.put(1, &raw("a"), 0);
        c.put(2, &raw("b"), 1_000_000_000);
        assert_eq!(c.get(1, 5_000_000_000).unwrap().text, "a");
        c.put(3, &raw("c"), 2_000_000_000);
        assert!(c.get(1, 2_000_000_000).is_none(), "evicted");
        assert_eq!(c.get(2, 2_000_000_000).unwrap().prompt_tokens, 7);
        assert!(c.get(3, 13_000_000_000).is_none(), "expired");
        assert!(
            c.get(2, 500_000_000).is_none(),
            "stored after now: another clock"
        );
        assert_eq!(c.counters.evicted, 1);
        assert_eq!(c.counters.expired, 2);
        assert_eq!(c.len(), 0);
    }

    #[test]
    fn capacity_zero_keeps_nothing() {
        let mut c = AnswerCache::new(CacheConfig {
            capacity: 0,
            ..CacheConfig::default()
        });
        c.put(1, &raw("a"), 0);
        assert!(c.get(1, 0).is_none());
        assert!(c.is_empty());
    }

    #[test]
    fn a_checkpoint_round_trips_and_bad_files_are_refused() {
        let dir = std::env::temp_dir().join(format!("seeker-vlm-cache-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("cache.json");
        let mut c = AnswerCache::new(CacheConfig::default());
        c.put(11, &raw("{\"final_answer\": 2}"), 1_000);
        c.put(12, &raw("<id_3>"), 2_000);
        assert!(c.dirty());
        c.save(&path).unwrap();
        assert!(!c.dirty());
        let mut back = AnswerCache::new(CacheConfig::default());
        assert_eq!(back.load(&path, 5_000).unwrap(), 2);
        assert_eq!(back.get(12, 5_000).unwrap().text, "<id_3>");
        assert_eq!(back.counters.restored, 2);
        // Loaded under an earlier clock: nothing is fresh.
        let mut early = AnswerCache::new(CacheConfig::default());
        assert_eq!(early.load(&path, 1_500).unwrap(), 1);

        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let mut t = AnswerCache::new(CacheConfig::default());
        assert!(matches!(
            t.load(&path, 5_000),
            Err(CacheFileError::Format { .. })
        ));
        assert!(t.is_empty());
        std::fs::write(&path, br#"{"version": 9, "entries": []}"#).unwrap();
        assert!(matches!(
            t.load(&path, 5_000),
            Err(CacheFileError::Version { found: 9, .. })
        ));
        assert!(matches!(
            t.load(&dir.join("absent.json"), 0),
            Err(CacheFileError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
