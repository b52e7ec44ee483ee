//! Reading `sys/profile` and `sys/trace` out of a recording.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use seeker_recorder::read::{ReadError, for_each_message};
use serde::Deserialize;

/// Why a recording could not be profiled.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(
        "{path}: no sys/profile or sys/trace messages; record them (the recorder's default topics include both)"
    )]
    NoProfiles { path: PathBuf },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: cannot encode PNG: {detail}")]
    Png { path: PathBuf, detail: String },
}

/// One callback run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SpanRec {
    /// Wall clock, nanoseconds since the Unix epoch.
    pub start_ns: u64,
    pub dur_ns: u64,
    pub failed: bool,
}

/// One callback (input topic or timer) of a service.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Callback {
    pub name: String,
    /// Runs, errors and refused inputs over the whole run (from the last profile).
    pub count: u64,
    pub errors: u64,
    pub refused: u64,
    /// Input messages that never reached it (sequence gaps).
    pub missed: u64,
    /// p99 processing time from the service's own histogram, for comparison with the spans.
    pub hdr_p99_ns: u64,
    pub spans: Vec<SpanRec>,
}

/// Everything recorded about one service.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Service {
    pub name: String,
    pub pid: u32,
    /// By callback index (registration order, as in spans).
    pub callbacks: Vec<Callback>,
    /// `(log time ns, cumulative CPU time ns)` per profile message.
    pub cpu: Vec<(u64, u64)>,
    pub max_rss_kb: u64,
    /// Spans the service could not carry (more than a batch per second).
    pub spans_dropped: u64,
}

impl Service {
    /// Mean CPU use over the recording, in cores (1.0 = one core busy).
    pub fn mean_cpu_cores(&self) -> f64 {
        match (self.cpu.first(), self.cpu.last()) {
            (Some(a), Some(b)) if b.0 > a.0 => b.1.saturating_sub(a.1) as f64 / (b.0 - a.0) as f64,
            _ => 0.0,
        }
    }

    fn callback_mut(&mut self, index: usize) -> &mut Callback {
        if self.callbacks.len() <= index {
            self.callbacks.resize_with(index + 1, Callback::default);
        }
        &mut self.callbacks[index]
    }
}

/// The profiles of every service of a recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    pub path: PathBuf,
    pub services: BTreeMap<String, Service>,
    /// Messages that were not valid profile or trace JSON (skipped).
    pub skipped: u64,
}

impl Recording {
    /// Earliest span start (wall ns), if any span was recorded.
    pub fn first_span_ns(&self) -> Option<u64> {
        self.spans().map(|(_, _, s)| s.start_ns).min()
    }

    /// Every span with its service and callback.
    pub fn spans(&self) -> impl Iterator<Item = (&Service, &Callback, &SpanRec)> {
        self.services.values().flat_map(|s| {
            s.callbacks
                .iter()
                .flat_map(move |c| c.spans.iter().map(move |sp| (s, c, sp)))
        })
    }
}

#[derive(Deserialize)]
struct EntryJson {
    name: String,
    count: u64,
    errors: u64,
    refused: u64,
    /// Absent in profiles recorded before the field existed.
    #[serde(default)]
    missed: u64,
    proc_p99_ns: u64,
}

#[derive(Deserialize)]
struct ProfileJson {
    service: String,
    pid: u32,
    cpu_time_ns: u64,
    max_rss_kb: u64,
    entries: Vec<EntryJson>,
}

#[derive(Deserialize)]
struct TraceJson {
    service: String,
    pid: u32,
    #[serde(default)]
    dropped: u64,
    spans: Vec<[u64; 4]>,
}

/// Reads the profiles and traces of `path`. Malformed messages are skipped and counted; a file
/// that is not a readable MCAP is refused with the reader's reason.
pub fn load(path: &Path) -> Result<Recording, ProfileError> {
    let mut rec = Recording {
        path: path.to_owned(),
        ..Recording::default()
    };
    let mut seen = 0u64;
    for_each_message(
        path,
        &["sys/profile", "sys/trace"],
        |topic, log_ns, data| {
            seen += 1;
            let ok = match topic {
                "sys/profile" => serde_json::from_slice::<ProfileJson>(data)
                    .map(|p| add_profile(&mut rec, log_ns, p))
                    .is_ok(),
                _ => serde_json::from_slice::<TraceJson>(data)
                    .map(|t| add_trace(&mut rec, t))
                    .is_ok(),
            };
            if !ok {
                rec.skipped += 1;
            }
        },
    )?;
    if seen == 0 {
        return Err(ProfileError::NoProfiles {
            path: path.to_owned(),
        });
    }
    for s in rec.services.values_mut() {
        for c in &mut s.callbacks {
            c.spans.sort_by_key(|sp| sp.start_ns);
        }
        for (i, c) in s.callbacks.iter_mut().enumerate() {
            if c.name.is_empty() {
                c.name = format!("callback #{i}");
            }
        }
    }
    Ok(rec)
}

fn service<'a>(rec: &'a mut Recording, name: &str, pid: u32) -> &'a mut Service {
    let s = rec
        .services
        .entry(name.to_owned())
        .or_insert_with(|| Service {
            name: name.to_owned(),
            ..Service::default()
        });
    s.pid = pid;
    s
}

fn add_profile(rec: &mut Recording, log_ns: u64, p: ProfileJson) {
    let s = service(rec, &p.service, p.pid);
    s.cpu.push((log_ns, p.cpu_time_ns));
    s.max_rss_kb = s.max_rss_kb.max(p.max_rss_kb);
    // Profiles are cumulative: the latest one holds the run's totals.
    for (i, e) in p.entries.into_iter().enumerate() {
        let c = s.callback_mut(i);
        c.name = e.name;
        c.count = e.count;
        c.errors = e.errors;
        c.refused = e.refused;
        c.missed = e.missed;
        c.hdr_p99_ns = e.proc_p99_ns;
    }
}

fn add_trace(rec: &mut Recording, t: TraceJson) {
    // A corrupt count must not overflow the total (a panic in a debug build).
    let s = service(rec, &t.service, t.pid);
    s.spans_dropped = s.spans_dropped.saturating_add(t.dropped);
    for [start_ns, dur_ns, entry, flags] in t.spans {
        // The runtime numbers callbacks with a u16; anything larger is corruption, not a callback.
        if entry > u64::from(u16::MAX) {
            rec.skipped += 1;
            continue;
        }
        let s = rec.services.get_mut(&t.service).expect("inserted above");
        s.callback_mut(entry as usize).spans.push(SpanRec {
            start_ns,
            dur_ns,
            failed: flags & 1 != 0,
        });
    }
}
