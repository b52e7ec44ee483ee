//! Latency models of the embedded backend, so a run without a model still sees a VLM's timing.
//!
//! - `intentnav`: 59.7 ms per candidate + 712 ms (IntentNav §5.3.4), with Table 5.4's spread
//!   (1279 ± 148 ms at its candidate count) as a normal jitter of σ = 148 ms, floored at 30 % of
//!   the mean.
//! - `sysnav`: log-normal fitted to SysNav §B.4's 1,000 calls: mean 1,154 ms and p95 2,032 ms, i.e.
//!   σ = 0.390 and μ = ln(1154) − σ²/2 in log-milliseconds; heavy-tailed like Figure B.1.

use seeker_sim::rng::Rng;
use serde::Deserialize;

/// Which latency to add to the embedded backend's answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LatencyModel {
    /// Answer as fast as the reasoner runs.
    #[default]
    None,
    /// Linear in the candidate count (IntentNav).
    Intentnav,
    /// Heavy-tailed (SysNav).
    Sysnav,
}

/// SysNav §B.4: mean latency, ms.
pub const SYSNAV_MEAN_MS: f64 = 1154.0;
/// SysNav §B.4: 95th percentile, ms.
pub const SYSNAV_P95_MS: f64 = 2032.0;
/// IntentNav §5.3.4: per-candidate cost and fixed cost, ms; Table 5.4 spread.
pub const INTENTNAV_PER_CANDIDATE_MS: f64 = 59.7;
pub const INTENTNAV_FIXED_MS: f64 = 712.0;
pub const INTENTNAV_SD_MS: f64 = 148.0;

/// z of the 95th percentile of a standard normal.
const Z95: f64 = 1.644_853_6;

/// (μ, σ) of the log-normal with the given mean and 95th percentile: from
/// ln p95 − ln mean = z·σ − σ²/2, the smaller root.
pub fn lognormal_fit(mean: f64, p95: f64) -> (f64, f64) {
    let c = p95.ln() - mean.ln();
    let sigma = Z95 - (Z95 * Z95 - 2.0 * c).sqrt();
    (mean.ln() - sigma * sigma / 2.0, sigma)
}

/// Draws latencies of one model from a seeded generator.
#[derive(Debug, Clone)]
pub struct LatencySampler {
    model: LatencyModel,
    rng: Rng,
    mu: f64,
    sigma: f64,
}

impl LatencySampler {
    /// A sampler for `model`, reproducible from `seed`.
    pub fn new(model: LatencyModel, seed: u64) -> Self {
        let (mu, sigma) = lognormal_fit(SYSNAV_MEAN_MS, SYSNAV_P95_MS);
        Self {
            model,
            rng: Rng::new(seed),
            mu,
            sigma,
        }
    }

    /// The next latency in milliseconds for a query with `candidates` options.
    pub fn sample_ms(&mut self, candidates: usize) -> f64 {
        match self.model {
            LatencyModel::None => 0.0,
            LatencyModel::Intentnav => {
                let mean = INTENTNAV_PER_CANDIDATE_MS * candidates as f64 + INTENTNAV_FIXED_MS;
                (mean + INTENTNAV_SD_MS * self.rng.normal()).max(0.3 * mean)
            }
            LatencyModel::Sysnav => (self.mu + self.sigma * self.rng.normal()).exp(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(model: LatencyModel, candidates: usize) -> (f64, f64) {
        let mut s = LatencySampler::new(model, 7);
        let mut v: Vec<f64> = (0..20_000).map(|_| s.sample_ms(candidates)).collect();
        v.sort_by(f64::total_cmp);
        (
            v.iter().sum::<f64>() / v.len() as f64,
            v[v.len() * 95 / 100],
        )
    }

    #[test]
    fn the_sysnav_model_reproduces_the_measured_mean_and_p95() {
        let (mean, p95) = stats(LatencyModel::Sysnav, 0);
        assert!((mean - SYSNAV_MEAN_MS).abs() < 25.0, "mean {mean}");
        assert!((p95 - SYSNAV_P95_MS).abs() < 60.0, "p95 {p95}");
    }

    #[test]
    fn the_intentnav_model_is_linear_in_the_candidate_count() {
        let (m10, _) = stats(LatencyModel::Intentnav, 10);
        let (m20, _) = stats(LatencyModel::Intentnav, 20);
        assert!((m10 - 1309.0).abs() < 10.0, "{m10}");
        assert!((m20 - m10 - 597.0).abs() < 15.0, "{}", m20 - m10);
        assert_eq!(stats(LatencyModel::None, 32), (0.0, 0.0));
    }

    #[test]
    fn one_seed_gives_one_sequence() {
        let mut a = LatencySampler::new(LatencyModel::Sysnav, 3);
        let mut b = LatencySampler::new(LatencyModel::Sysnav, 3);
        for _ in 0..10 {
            assert_eq!(a.sample_ms(0), b.sample_ms(0));
        }
    }
}

/// A run-clock instant nobody has published yet (see [`set_due_slot`]).
pub const DUE_UNKNOWN: u64 = u64::MAX;

thread_local! {
    /// Where this (worker) thread publishes the run-clock instant its current answer is due.
    static DUE_SLOT: std::cell::RefCell<Option<std::sync::Arc<std::sync::atomic::AtomicU64>>> =
        const { std::cell::RefCell::new(None) };
}

/// Makes every [`RunClock::sleep_ms`] on this thread publish the instant it sleeps until into
/// `slot`, so that a lock-stepped service can tell an answer that is due (wait for it) from one
/// that is still sleeping in run time (go on) — the same on every replay.
pub fn set_due_slot(slot: std::sync::Arc<std::sync::atomic::AtomicU64>) {
    DUE_SLOT.with(|s| *s.borrow_mut() = Some(slot));
}

fn publish_due(until_ns: u64) {
    DUE_SLOT.with(|s| {
        if let Some(slot) = s.borrow().as_ref() {
            slot.store(until_ns, std::sync::atomic::Ordering::Release);
        }
    });
}

/// The run clock as the worker threads see it: wall time, or the simulated time the service loop
/// last saw (it stores every value it reads), so a modelled latency passes in the run's time and a
/// faster-than-real-time simulation waits proportionally less wall time.
#[derive(Debug, Clone)]
pub enum RunClock {
    /// The system clock.
    Wall,
    /// Shared simulated time in ns, advanced by the service loop.
    Shared(std::sync::Arc<std::sync::atomic::AtomicU64>),
}

impl RunClock {
    /// Now, in ns of the run clock.
    pub fn now_ns(&self) -> u64 {
        match self {
            RunClock::Wall => seeker_runtime::clock::wall_now_ns(),
            RunClock::Shared(t) => t.load(std::sync::atomic::Ordering::Acquire),
        }
    }

    /// Advances a shared clock (never backwards).
    pub fn observe(&self, now_ns: u64) {
        if let RunClock::Shared(t) = self {
            t.fetch_max(now_ns, std::sync::atomic::Ordering::AcqRel);
        }
    }

    /// Sleeps `ms` of run time, polling every millisecond; returns false when `stop` was raised.
    /// A clock that stands still (the simulation ended) is given up after `wall_cap`.
    pub fn sleep_ms(
        &self,
        ms: f64,
        stop: &std::sync::atomic::AtomicBool,
        wall_cap: std::time::Duration,
    ) -> bool {
        if ms <= 0.0 {
            return true;
        }
        let until = self.now_ns().saturating_add((ms * 1e6) as u64);
        publish_due(until);
        let started = std::time::Instant::now();
        loop {
            if stop.load(std::sync::atomic::Ordering::Acquire) {
                return false;
            }
            let now = self.now_ns();
            if now >= until || started.elapsed() >= wall_cap {
                return true;
            }
            let left = std::time::Duration::from_nanos(until - now);
            std::thread::sleep(left.min(std::time::Duration::from_millis(1)));
        }
    }
}

#[cfg(test)]
mod clock_tests {
    use super::*;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64};
    use std::time::{Duration, Instant};

    #[test]
    fn a_shared_clock_sleep_ends_when_run_time_has_passed_not_wall_time() {
        let t = Arc::new(AtomicU64::new(1_000_000_000));
        let clock = RunClock::Shared(t.clone());
        let stop = AtomicBool::new(false);
        let c2 = clock.clone();
        let h = std::thread::spawn(move || {
            // A simulation at 10× real time: 500 ms of run time in ~50 ms.
            for i in 1..=60 {
                std::thread::sleep(Duration::from_millis(1));
                c2.observe(1_000_000_000 + i * 10_000_000);
            }
        });
        let started = Instant::now();
        assert!(clock.sleep_ms(500.0, &stop, Duration::from_secs(5)));
        assert!(
            started.elapsed() < Duration::from_millis(400),
            "{:?}",
            started.elapsed()
        );
        h.join().unwrap();
        assert!(clock.now_ns() >= 1_500_000_000);
    }

    #[test]
    fn a_stop_request_or_a_stalled_clock_ends_the_sleep() {
        let clock = RunClock::Shared(Arc::new(AtomicU64::new(5)));
        let stop = AtomicBool::new(true);
        assert!(!clock.sleep_ms(10_000.0, &stop, Duration::from_secs(60)));
        let stop = AtomicBool::new(false);
        let started = Instant::now();
        assert!(clock.sleep_ms(10_000.0, &stop, Duration::from_millis(30)));
        assert!(started.elapsed() < Duration::from_secs(2));
    }
}
