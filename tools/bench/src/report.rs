//! The result shape every benchmark prints.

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
