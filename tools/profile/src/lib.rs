//! `seeker profile <rec.mcap> --out DIR`: what every service spent its time on during a recorded
//! run, from the recording alone.
//!
//! Inputs are two system channels every service publishes and the recorder records by default:
//! `sys/profile` (cumulative HDR summaries once a second: callback names, counts, errors, CPU
//! time, peak RSS) and `sys/trace` (every callback run as a span: wall start, duration, callback
//! index). Outputs:
//! - `profile.md`: per service CPU share, peak RSS and a per-callback table with exact
//!   percentiles from the spans;
//! - `latency.png` (duration histograms per service and callback), `cpu.png` (CPU per service
//!   over time), `timeline.png` (spans of every service on one time axis: the decision cycle);
//! - `trace.json`: the spans as Chrome trace events, which Perfetto and `chrome://tracing` open.

mod load;
mod plots;
mod report;

pub use load::{Callback, ProfileError, Recording, Service, SpanRec, load};
pub use report::{chrome_trace, markdown, percentile};

use std::path::{Path, PathBuf};

/// Writes every output of [`load`]ed `rec` into `out_dir` and returns the paths written.
pub fn write_all(rec: &Recording, out_dir: &Path) -> Result<Vec<PathBuf>, ProfileError> {
    let io = |path: &Path, source| ProfileError::Io {
        path: path.to_owned(),
        source,
    };
    std::fs::create_dir_all(out_dir).map_err(|e| io(out_dir, e))?;
    let mut written = Vec::new();
    let md = out_dir.join("profile.md");
    std::fs::write(&md, markdown(rec)).map_err(|e| io(&md, e))?;
    written.push(md);
    let trace = out_dir.join("trace.json");
    let json = serde_json::to_vec(&chrome_trace(rec)).expect("a JSON value always serialises");
    std::fs::write(&trace, json).map_err(|e| io(&trace, e))?;
    written.push(trace);
    for (name, draw) in [
        (
            "latency.png",
            plots::latency as fn(&Recording) -> plots::Image,
        ),
        ("cpu.png", plots::cpu),
        ("timeline.png", plots::timeline),
    ] {
        let path = out_dir.join(name);
        draw(rec).write_png(&path)?;
        written.push(path);
    }
    Ok(written)
}
