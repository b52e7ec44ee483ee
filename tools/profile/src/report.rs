//! The markdown report and the Chrome/Perfetto trace.

use std::fmt::Write as _;

use serde_json::{Value, json};

use crate::load::Recording;

/// The `q`-quantile (0–1) of `sorted` by the nearest-rank rule; 0 for an empty slice.
pub fn percentile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (q.clamp(0.0, 1.0) * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// The per-service report: CPU, peak RSS, and every callback's runs and exact percentiles.
pub fn markdown(rec: &Recording) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Profile of `{}`\n", rec.path.display());
    let _ = writeln!(
        s,
        "Percentiles are exact, from every callback run recorded on `sys/trace`; `hdr p99` is the \
         service's own histogram over the whole run, for comparison.\n"
    );
    let _ = writeln!(
        s,
        "| service | pid | CPU (cores, mean) | peak RSS (MiB) | spans | dropped |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for svc in rec.services.values() {
        let spans: usize = svc.callbacks.iter().map(|c| c.spans.len()).sum();
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.1} | {} | {} |",
            svc.name,
            svc.pid,
            svc.mean_cpu_cores(),
            svc.max_rss_kb as f64 / 1024.0,
            spans,
            svc.spans_dropped
        );
    }
    for svc in rec.services.values() {
        let _ = writeln!(s, "\n## {}\n", svc.name);
        let _ = writeln!(
            s,
            "| callback | runs | errors | refused | missed | p50 ms | p90 ms | p99 ms | max ms | hdr p99 ms |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
        for c in &svc.callbacks {
            let mut d: Vec<u64> = c.spans.iter().map(|sp| sp.dur_ns).collect();
            d.sort_unstable();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                c.name,
                c.count.max(c.spans.len() as u64),
                c.errors,
                c.refused,
                c.missed,
                ms(percentile(&d, 0.5)),
                ms(percentile(&d, 0.9)),
                ms(percentile(&d, 0.99)),
                ms(d.last().copied().unwrap_or(0)),
                ms(c.hdr_p99_ns),
            );
        }
    }
    if rec.skipped > 0 {
        let _ = writeln!(
            s,
            "\n{} profile or trace messages were malformed and skipped.",
            rec.skipped
        );
    }
    s
}

/// The spans as Chrome trace events (`ph: "X"`, microseconds from the first span), one process
/// per service named by metadata events; Perfetto and `chrome://tracing` open it.
pub fn chrome_trace(rec: &Recording) -> Value {
    let t0 = rec.first_span_ns().unwrap_or(0);
    let mut events = Vec::new();
    for svc in rec.services.values() {
        events.push(json!({
            "name": "process_name", "ph": "M", "pid": svc.pid, "tid": svc.pid,
            "args": { "name": svc.name },
        }));
        for c in &svc.callbacks {
            for sp in &c.spans {
                events.push(json!({
                    "name": c.name,
                    "cat": svc.name,
                    "ph": "X",
                    "ts": (sp.start_ns - t0) as f64 / 1e3,
                    "dur": sp.dur_ns as f64 / 1e3,
                    "pid": svc.pid,
                    "tid": svc.pid,
                    "args": { "failed": sp.failed },
                }));
            }
        }
    }
    json!({ "traceEvents": events, "displayTimeUnit": "ms" })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::load::{Callback, Service, SpanRec};

    fn rec() -> Recording {
        let mut r = Recording::default();
        let spans = (1..=100)
            .map(|i| SpanRec {
                start_ns: 1_000_000_000 + i * 1_000,
                dur_ns: i * 1_000,
                failed: i == 100,
            })
            .collect();
        r.services.insert(
            "bev_mapper".into(),
            Service {
                name: "bev_mapper".into(),
                pid: 42,
                callbacks: vec![Callback {
                    name: "sensor/depth".into(),
                    count: 100,
                    spans,
                    ..Callback::default()
                }],
                cpu: vec![(0, 0), (2_000_000_000, 1_000_000_000)],
                ..Service::default()
            },
        );
        r
    }

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(percentile(&v, 0.5), 50);
        assert_eq!(percentile(&v, 0.99), 99);
        assert_eq!(percentile(&v, 1.0), 100);
        assert_eq!(percentile(&v, 0.0), 1);
        assert_eq!(percentile(&[], 0.5), 0);
    }

    #[test]
    fn the_report_has_exact_percentiles_and_cpu() {
        let md = markdown(&rec());
        assert!(md.contains("| bev_mapper | 42 | 0.500 |"), "{md}");
        // p50 = 50 µs, p99 = 99 µs, max = 100 µs.
        assert!(
            md.contains("| sensor/depth | 100 | 0 | 0 | 0 | 0.050 | 0.090 | 0.099 | 0.100 |"),
            "{md}"
        );
    }

    #[test]
    fn the_trace_has_one_complete_event_per_span_relative_to_the_first() {
        let t = chrome_trace(&rec());
        let ev = t["traceEvents"].as_array().unwrap();
        let x: Vec<&Value> = ev.iter().filter(|e| e["ph"] == "X").collect();
        assert_eq!(x.len(), 100);
        assert_eq!(x[0]["ts"], 0.0);
        assert_eq!(x[1]["ts"], 1.0);
        assert_eq!(x[99]["dur"], 100.0);
        assert_eq!(x[99]["args"]["failed"], true);
        assert!(
            ev.iter()
                .any(|e| e["ph"] == "M" && e["args"]["name"] == "bev_mapper")
        );
    }
}
