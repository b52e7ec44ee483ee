//! Per-callback processing time and message age, as HDR histograms, summarised into
//! [`ProfileReport`]s for `sys/profile`; and every callback run as a [`Span`] for `sys/trace`.

use std::time::{Instant, SystemTime, UNIX_EPOCH};

use hdrhistogram::Histogram;
use ipc_types::{
    Name, PROFILE_MAX_ENTRIES, ProfileEntry, ProfileReport, SPAN_BATCH_MAX, Span, span_flag,
};

/// Largest value a histogram tracks (60 s); larger ones are clamped.
const MAX_TRACKED_NS: u64 = 60_000_000_000;

/// Statistics of one callback.
#[derive(Debug, Clone)]
pub struct CallbackStats {
    name: String,
    proc_ns: Histogram<u64>,
    age_ns: Histogram<u64>,
    errors: u64,
    refused: u64,
    missed: u64,
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, MAX_TRACKED_NS, 3).expect("static histogram bounds are valid")
}

impl CallbackStats {
    fn new(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            proc_ns: histogram(),
            age_ns: histogram(),
            errors: 0,
            refused: 0,
            missed: 0,
        }
    }

    fn entry(&self) -> ProfileEntry {
        let q = |h: &Histogram<u64>, q: f64| {
            if h.is_empty() {
                0
            } else {
                h.value_at_quantile(q)
            }
        };
        ProfileEntry {
            name: Name::new(&self.name),
            count: self.proc_ns.len(),
            errors: self.errors,
            refused: self.refused,
            proc_p50_ns: q(&self.proc_ns, 0.5),
            proc_p90_ns: q(&self.proc_ns, 0.9),
            proc_p99_ns: q(&self.proc_ns, 0.99),
            proc_max_ns: self.proc_ns.max(),
            age_p50_ns: q(&self.age_ns, 0.5),
            age_p90_ns: q(&self.age_ns, 0.9),
            age_p99_ns: q(&self.age_ns, 0.99),
            age_max_ns: self.age_ns.max(),
            missed: self.missed,
        }
    }
}

/// Index of a callback in a [`Profiler`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CallbackId(usize);

/// Collects statistics for every callback of a service, plus their sum.
#[derive(Debug, Clone)]
pub struct Profiler {
    total: CallbackStats,
    callbacks: Vec<CallbackStats>,
    /// Spans since the last [`Profiler::take_spans`], at most [`SPAN_BATCH_MAX`].
    spans: Vec<Span>,
    spans_dropped: u32,
    /// A monotonic instant and the wall clock at that instant: spans are timed monotonically and
    /// stamped in wall time, so traces of different processes line up.
    epoch: (Instant, u64),
}

impl Default for Profiler {
    fn default() -> Self {
        let wall_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        Self {
            total: CallbackStats::new("total"),
            callbacks: Vec::new(),
            spans: Vec::with_capacity(SPAN_BATCH_MAX),
            spans_dropped: 0,
            epoch: (Instant::now(), wall_ns),
        }
    }
}

impl Profiler {
    /// Registers a callback by name (topic or timer).
    pub fn register(&mut self, name: &str) -> CallbackId {
        self.callbacks.push(CallbackStats::new(name));
        CallbackId(self.callbacks.len() - 1)
    }

    /// The entry of stage `name` (`stage:<name>`), registered on first use.
    pub fn stage(&mut self, name: &str) -> CallbackId {
        let known = self
            .callbacks
            .iter()
            .position(|c| c.name.strip_prefix("stage:") == Some(name));
        match known {
            Some(i) => CallbackId(i),
            None => self.register(&format!("stage:{name}")),
        }
    }

    /// Records one callback run; `age_ns` is the message age at receipt, if it has one.
    pub fn record(&mut self, id: CallbackId, proc_ns: u64, age_ns: Option<u64>, failed: bool) {
        let proc_ns = proc_ns.clamp(1, MAX_TRACKED_NS);
        for s in [&mut self.callbacks[id.0], &mut self.total] {
            s.proc_ns.saturating_record(proc_ns);
            if let Some(age) = age_ns {
                s.age_ns.saturating_record(age.clamp(1, MAX_TRACKED_NS));
            }
            if failed {
                s.errors += 1;
            }
        }
    }

    /// Records one callback run that started at `started`: its statistics and its span.
    pub fn record_span(
        &mut self,
        id: CallbackId,
        started: Instant,
        proc_ns: u64,
        age_ns: Option<u64>,
        failed: bool,
    ) {
        self.record(id, proc_ns, age_ns, failed);
        if self.spans.len() >= SPAN_BATCH_MAX {
            self.spans_dropped = self.spans_dropped.saturating_add(1);
            return;
        }
        let since_epoch = started.saturating_duration_since(self.epoch.0).as_nanos() as u64;
        self.spans.push(Span {
            start_ns: self.epoch.1 + since_epoch,
            dur_ns: proc_ns.min(u32::MAX as u64) as u32,
            entry: id.0.min(u16::MAX as usize) as u16,
            flags: if failed { span_flag::FAILED } else { 0 },
        });
    }

    /// Hands the spans recorded since the previous call, and how many did not fit, to `f`; then
    /// starts a new batch.
    pub fn drain_spans<R>(&mut self, f: impl FnOnce(&[Span], u32) -> R) -> R {
        let r = f(&self.spans, self.spans_dropped);
        self.spans.clear();
        self.spans_dropped = 0;
        r
    }

    /// Counts messages of a callback's input that never reached it (sequence gaps).
    pub fn record_missed(&mut self, id: CallbackId, n: u64) {
        if n > 0 {
            self.callbacks[id.0].missed += n;
            self.total.missed += n;
        }
    }

    /// Counts a message refused before its callback.
    pub fn record_refused(&mut self, id: CallbackId) {
        self.callbacks[id.0].refused += 1;
        self.total.refused += 1;
    }

    /// The summary of the callback named `name`, if registered.
    pub fn entry(&self, name: &str) -> Option<ProfileEntry> {
        self.callbacks
            .iter()
            .find(|c| c.name == name)
            .map(CallbackStats::entry)
    }

    /// Fills a report's statistics (the first 16 callbacks; the total covers all).
    pub fn fill(&self, report: &mut ProfileReport) {
        report.total = self.total.entry();
        let n = self.callbacks.len().min(PROFILE_MAX_ENTRIES);
        for (slot, cb) in report.entries.iter_mut().zip(&self.callbacks[..n]) {
            *slot = cb.entry();
        }
        report.entry_count = n as u32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spans_carry_wall_start_duration_and_entry_and_the_excess_is_counted() {
        let mut p = Profiler::default();
        let a = p.register("a");
        let b = p.register("b");
        let t0 = Instant::now();
        p.record_span(a, t0, 1_000, None, false);
        p.record_span(
            b,
            t0 + std::time::Duration::from_micros(5),
            2_000,
            Some(10),
            true,
        );
        p.drain_spans(|spans, dropped| {
            assert_eq!(dropped, 0);
            assert_eq!(spans.len(), 2);
            assert_eq!(
                (spans[0].entry, spans[0].dur_ns, spans[0].flags),
                (0, 1_000, 0)
            );
            assert_eq!((spans[1].entry, spans[1].flags), (1, span_flag::FAILED));
            assert_eq!(spans[1].start_ns - spans[0].start_ns, 5_000);
            // Wall-clock stamps: after 2020-01-01.
            assert!(spans[0].start_ns > 1_577_836_800_000_000_000);
        });
        for _ in 0..SPAN_BATCH_MAX + 3 {
            p.record_span(a, t0, 1, None, false);
        }
        p.drain_spans(|spans, dropped| {
            assert_eq!(spans.len(), SPAN_BATCH_MAX);
            assert_eq!(dropped, 3);
        });
        p.drain_spans(|spans, dropped| assert_eq!((spans.len(), dropped), (0, 0)));
        // Statistics still count every run.
        assert_eq!(p.entry("a").unwrap().count, 1 + SPAN_BATCH_MAX as u64 + 3);
    }

    #[test]
    fn percentiles_and_counts_reach_the_report() {
        let mut p = Profiler::default();
        let a = p.register("sensor/frame");
        let b = p.register("tick");
        for i in 1..=100u64 {
            p.record(a, i * 1_000, Some(i * 10_000), i == 100);
        }
        p.record(b, 5, None, false);
        p.record_refused(a);
        let mut r = ProfileReport::default();
        p.fill(&mut r);
        assert_eq!(r.entry_count, 2);
        let e = r.entries[0];
        assert_eq!(e.name.as_str(), "sensor/frame");
        assert_eq!((e.count, e.errors, e.refused), (100, 1, 1));
        assert!(
            (49_000..=51_000).contains(&e.proc_p50_ns),
            "{}",
            e.proc_p50_ns
        );
        assert!((99_000..=100_100).contains(&e.proc_max_ns));
        assert!(
            (980_000..=1_001_000).contains(&e.age_p99_ns),
            "{}",
            e.age_p99_ns
        );
        assert_eq!(r.total.count, 101);
        assert_eq!(r.entries[1].age_max_ns, 0, "a timer has no message age");
    }
}
