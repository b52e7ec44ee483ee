//! The latency budget of a run: each stage of the thesis' Table 5.4 (IntentNav on an RTX 4090
//! laptop, real robot) beside what this run measured, from the services' final profiles.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use crate::report::ServiceReport;

/// One stage: where seeker measures it and the thesis figure.
struct Stage {
    name: &'static str,
    thesis_ms: f64,
    thesis_sd_ms: f64,
    /// `(role, profile entry)` pairs whose p50s add up to the stage (any missing → not measured).
    parts: &'static [(&'static str, &'static str)],
    /// Part of the blocking decision cycle (summed into its total).
    in_cycle: bool,
}

const STAGES: &[Stage] = &[
    Stage {
        name: "map update (depth frame)",
        thesis_ms: 53.7,
        thesis_sd_ms: 10.6,
        parts: &[("bev_mapper", "stage:map_update")],
        in_cycle: true,
    },
    Stage {
        name: "frontier extraction + filtering",
        thesis_ms: 68.6,
        thesis_sd_ms: 20.0,
        parts: &[("bev_mapper", "stage:frontiers")],
        in_cycle: true,
    },
    Stage {
        name: "BEV RGB rendering",
        thesis_ms: 3.0,
        thesis_sd_ms: 0.7,
        parts: &[("bev_mapper", "stage:crop")],
        in_cycle: true,
    },
    Stage {
        name: "VLM inference",
        thesis_ms: 1279.1,
        thesis_sd_ms: 148.3,
        parts: &[("vlm_prefetcher", "stage:vlm_inference")],
        in_cycle: true,
    },
    Stage {
        name: "target detector (parallel)",
        thesis_ms: 11.5,
        thesis_sd_ms: 4.6,
        parts: &[("sim", "stage:detector")],
        in_cycle: false,
    },
    Stage {
        name: "camera pipeline (parallel)",
        thesis_ms: 3.7,
        thesis_sd_ms: 1.8,
        parts: &[("sensor_ingest", "raw/depth"), ("sensor_ingest", "raw/rgb")],
        in_cycle: false,
    },
];

/// Thesis total decision cycle (BEV update + frontier extraction + rendering + VLM inference).
const THESIS_CYCLE_MS: (f64, f64) = (1404.4, 182.6);

/// One row of the budget table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BudgetRow {
    pub stage: String,
    pub thesis_ms: f64,
    pub thesis_sd_ms: f64,
    /// Median and p99 of this run; `None` when a service that measures the stage did not run.
    pub seeker_p50_ms: Option<f64>,
    pub seeker_p99_ms: Option<f64>,
    /// Thesis mean / seeker median: how many times faster seeker is.
    pub speedup: Option<f64>,
    /// Where the figure comes from (`role/entry`).
    pub measured_by: String,
}

fn part(services: &BTreeMap<String, ServiceReport>, role: &str, entry: &str) -> Option<(f64, f64)> {
    services
        .values()
        .filter(|s| s.role == role)
        .find_map(|s| s.callbacks_by_name.get(entry))
        .filter(|c| c.count > 0)
        .map(|c| (c.latency_ms.p50, c.latency_ms.p99))
}

/// The budget of a run from its services' final profiles.
pub fn budget(services: &BTreeMap<String, ServiceReport>) -> Vec<BudgetRow> {
    let mut rows = Vec::new();
    let mut cycle = Some((0.0, 0.0));
    for st in STAGES {
        let parts: Option<Vec<(f64, f64)>> = st
            .parts
            .iter()
            .map(|(role, entry)| part(services, role, entry))
            .collect();
        let sum = parts.map(|p| {
            p.iter()
                .fold((0.0, 0.0), |(a, b), (p50, p99)| (a + p50, b + p99))
        });
        if st.in_cycle {
            cycle = cycle.zip(sum).map(|(c, s)| (c.0 + s.0, c.1 + s.1));
        }
        rows.push(row(st.name, st.thesis_ms, st.thesis_sd_ms, sum, st.parts));
    }
    let cycle_parts: Vec<(&str, &str)> = STAGES
        .iter()
        .filter(|s| s.in_cycle)
        .flat_map(|s| s.parts.iter().copied())
        .collect();
    let mut total = row(
        "total decision cycle (sum of the above)",
        THESIS_CYCLE_MS.0,
        THESIS_CYCLE_MS.1,
        cycle,
        &cycle_parts,
    );
    total.measured_by = "sum of the four stages above".into();
    rows.insert(4, total);
    rows
}

fn row(
    stage: &str,
    thesis_ms: f64,
    thesis_sd_ms: f64,
    measured: Option<(f64, f64)>,
    parts: &[(&str, &str)],
) -> BudgetRow {
    BudgetRow {
        stage: stage.to_owned(),
        thesis_ms,
        thesis_sd_ms,
        seeker_p50_ms: measured.map(|m| m.0),
        seeker_p99_ms: measured.map(|m| m.1),
        speedup: measured.filter(|m| m.0 > 0.0).map(|m| thesis_ms / m.0),
        measured_by: parts
            .iter()
            .map(|(r, e)| format!("{r}/{e}"))
            .collect::<Vec<_>>()
            .join(" + "),
    }
}

/// The budget as a text table for the end of `seeker run`.
pub fn table(rows: &[BudgetRow]) -> String {
    let mut s = String::from(
        "latency budget (thesis Table 5.4 vs this run)\n\
         stage                                      thesis ms          seeker p50   p99 ms   speedup\n",
    );
    let f = |v: Option<f64>| v.map_or("—".to_owned(), |v| format!("{v:.2}"));
    for r in rows {
        let _ = writeln!(
            s,
            "{:<42} {:>8.1} ± {:<6.1} {:>10} {:>8} {:>9}",
            r.stage,
            r.thesis_ms,
            r.thesis_sd_ms,
            f(r.seeker_p50_ms),
            f(r.seeker_p99_ms),
            r.speedup.map_or("—".to_owned(), |v| format!("{v:.0}×")),
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::{CallbackReport, Percentiles};

    fn svc(role: &str, entries: &[(&str, f64, f64)]) -> ServiceReport {
        let mut s = ServiceReport::new(role);
        for (name, p50, p99) in entries {
            s.callbacks_by_name.insert(
                (*name).to_owned(),
                CallbackReport {
                    count: 10,
                    latency_ms: Percentiles {
                        p50: *p50,
                        p99: *p99,
                        ..Percentiles::default()
                    },
                    ..CallbackReport::default()
                },
            );
        }
        s
    }

    #[test]
    fn stages_come_from_roles_and_the_cycle_sums_only_when_all_are_measured() {
        let mut services = BTreeMap::new();
        services.insert(
            "mapper".to_owned(),
            svc(
                "bev_mapper",
                &[
                    ("stage:map_update", 2.0, 3.0),
                    ("stage:frontiers", 1.0, 2.0),
                    ("stage:crop", 0.5, 0.6),
                ],
            ),
        );
        services.insert(
            "ingest".to_owned(),
            svc(
                "sensor_ingest",
                &[("raw/depth", 0.4, 0.5), ("raw/rgb", 0.2, 0.3)],
            ),
        );
        let rows = budget(&services);
        let get = |name: &str| rows.iter().find(|r| r.stage.starts_with(name)).unwrap();
        assert_eq!(get("map update").seeker_p50_ms, Some(2.0));
        assert!((get("map update").speedup.unwrap() - 26.85).abs() < 0.01);
        assert!((get("camera pipeline").seeker_p50_ms.unwrap() - 0.6).abs() < 1e-9);
        // No VLM service ran: neither its stage nor the cycle total is claimed.
        assert_eq!(get("VLM inference").seeker_p50_ms, None);
        assert_eq!(get("total decision cycle").seeker_p50_ms, None);

        services.insert(
            "vlm".to_owned(),
            svc("vlm_prefetcher", &[("stage:vlm_inference", 1000.0, 2000.0)]),
        );
        let rows = budget(&services);
        let total = rows.iter().find(|r| r.stage.starts_with("total")).unwrap();
        assert_eq!(total.seeker_p50_ms, Some(1003.5));
        assert_eq!(total.seeker_p99_ms, Some(2005.6));
        let t = table(&rows);
        assert!(t.contains("VLM inference") && t.contains("1003.50"), "{t}");
    }
}
