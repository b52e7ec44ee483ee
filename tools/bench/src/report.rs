//! The result shape every benchmark prints.

use hdrhistogram::Histogram;
use serde::Serialize;

/// One measured series.
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    pub name: String,
    pub unit: String,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
    pub mean: f64,
    /// Samples measured.
    pub n: u64,
    /// CPU share of the measuring (receiving) process while measuring, in percent of one core.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpu_pct: Option<f64>,
    /// Messages lost or failing verification.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lost: Option<u64>,
}

impl BenchResult {
    /// Percentiles of a histogram of nanoseconds, reported in `unit` (`"us"` or `"ms"`); an empty
    /// histogram reports zeros.
    pub fn from_histogram(name: &str, unit: &str, h: &Histogram<u64>) -> Self {
        let scale = if unit == "us" { 1e3 } else { 1e6 };
        let q = |q: f64| {
            if h.is_empty() {
                0.0
            } else {
                h.value_at_quantile(q) as f64 / scale
            }
        };
        Self {
            name: name.to_owned(),
            unit: unit.to_owned(),
            p50: q(0.5),
            p90: q(0.9),
            p99: q(0.99),
            max: h.max() as f64 / scale,
            mean: h.mean() / scale,
            n: h.len(),
            cpu_pct: None,
            lost: None,
        }
    }

    /// Percentiles of samples in nanoseconds, reported in `unit` (`"us"` or `"ms"`).
    pub fn from_ns(name: &str, unit: &str, samples_ns: &[u64]) -> Self {
        let mut h =
            Histogram::<u64>::new_with_bounds(1, 600_000_000_000, 3).expect("static bounds");
        for &s in samples_ns {
            h.saturating_record(s.max(1));
        }
        Self::from_histogram(name, unit, &h)
    }
}

/// A ratio between two series measured in the same run.
#[derive(Debug, Clone, Serialize)]
pub struct Ratio {
    pub name: String,
    pub value: f64,
}

/// A whole benchmark.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub bench: String,
    pub results: Vec<BenchResult>,
    pub ratios: Vec<Ratio>,
    /// Free-form notes (machine, parameters).
    pub notes: Vec<String>,
}

impl BenchReport {
    /// The readable table.
    pub fn table(&self) -> String {
        let mut s = format!("bench {}\n", self.bench);
        s += &format!(
            "{:<28} {:>6} {:>10} {:>10} {:>10} {:>10} {:>7} {:>6} {:>5}\n",
            "name", "unit", "p50", "p90", "p99", "max", "cpu%", "n", "lost"
        );
        for r in &self.results {
            s += &format!(
                "{:<28} {:>6} {:>10.1} {:>10.1} {:>10.1} {:>10.1} {:>7} {:>6} {:>5}\n",
                r.name,
                r.unit,
                r.p50,
                r.p90,
                r.p99,
                r.max,
                r.cpu_pct
                    .map(|c| format!("{c:.1}"))
                    .unwrap_or_else(|| "-".into()),
                r.n,
                r.lost.map(|l| l.to_string()).unwrap_or_else(|| "-".into()),
            );
        }
        if !self.ratios.is_empty() {
            s += "\nratios (p50)\n";
            for r in &self.ratios {
                s += &format!("{:<40} {:>8.2}\n", r.name, r.value);
            }
        }
        for n in &self.notes {
            s += &format!("note: {n}\n");
        }
        s
    }
}
