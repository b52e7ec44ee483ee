//! Episode metrics, defined once (architecture "Metrics"; thesis §3.4 ObjectNav metrics, §4.4 SPT and
//! AT, §5.3 search-behaviour metrics):
//!
//! - SR: share of successful episodes.
//! - SPL = Sᵢ·ℓᵢ / max(pᵢ, ℓᵢ), ℓ the geodesic start-to-goal distance, p the path driven.
//! - SoftSPL = (1 − DTG/ℓ)·ℓ / max(p, ℓ): progress towards the goal instead of binary success.
//! - DTG: geodesic distance from where the episode ended to the goal.
//! - SPT = S·(1 − t / T_timeout) (SysNav §4.4), AT = mean time of the successful episodes.
//! - ECR: share of the reachable free area observed by the camera before the episode ended.
//! - LSR: share of length-6 step windows with < 0.3 m of translation and > 60° of turning.
//! - PMR: share of length-15 windows that move > 1.0 m from their start and end < 0.5 m from it.
//! - RRR: share of steps that add no observed area and come within 0.3 m of an earlier position.
//!
//! A step is one motion quantum of the trajectory (0.25 m or 30°, the HM3D action granularity
//! the thesis counts in; see [`StepSampler`]).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Success weighted by path length for one episode.
pub fn spl(success: bool, geodesic_m: f64, path_m: f64) -> f64 {
    if !success {
        return 0.0;
    }
    let denom = path_m.max(geodesic_m);
    if denom <= 0.0 {
        1.0
    } else {
        geodesic_m / denom
    }
}

/// SoftSPL for one episode: progress (1 − DTG/ℓ, clamped to [0, 1]) weighted by path efficiency.
pub fn soft_spl(geodesic_m: f64, path_m: f64, dtg_m: f64) -> f64 {
    if geodesic_m <= 0.0 {
        return if dtg_m <= 0.0 { 1.0 } else { 0.0 };
    }
    let progress = (1.0 - dtg_m / geodesic_m).clamp(0.0, 1.0);
    progress * geodesic_m / path_m.max(geodesic_m)
}

/// Success penalised by time for one episode (SysNav): S·(1 − t/T), 0 when T is not positive.
pub fn spt(success: bool, time_s: f64, timeout_s: f64) -> f64 {
    if !success || timeout_s <= 0.0 {
        return 0.0;
    }
    (1.0 - time_s / timeout_s).clamp(0.0, 1.0)
}

/// One step of the trajectory for the search metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SearchStep {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    /// Reachable cells observed so far (cumulative, non-decreasing).
    pub observed_cells: u64,
}

/// Window sizes and thresholds of the search metrics (thesis §5.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchParams {
    pub lsr_window: usize,
    pub lsr_max_translation_m: f64,
    pub lsr_min_turn_rad: f64,
    /// Windows starting before this step are left out of LSR (an opening panoramic sweep).
    pub lsr_skip_steps: usize,
    pub pmr_window: usize,
    pub pmr_out_m: f64,
    pub pmr_back_m: f64,
    pub rrr_radius_m: f64,
}

impl Default for SearchParams {
    fn default() -> Self {
        Self {
            lsr_window: 6,
            lsr_max_translation_m: 0.3,
            lsr_min_turn_rad: 60f64.to_radians(),
            lsr_skip_steps: 0,
            pmr_window: 15,
            pmr_out_m: 1.0,
            pmr_back_m: 0.5,
            rrr_radius_m: 0.3,
        }
    }
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let w = a.rem_euclid(t);
    if w > std::f64::consts::PI { w - t } else { w }
}

fn dist(a: &SearchStep, b: &SearchStep) -> f64 {
    (a.x_m - b.x_m).hypot(a.y_m - b.y_m)
}

/// Local Scanning Ratio: windows of `lsr_window` steps whose net translation (first to last step)
/// is below the bound while the accumulated absolute heading change exceeds the turn bound.
pub fn lsr(steps: &[SearchStep], p: &SearchParams) -> f64 {
    let w = p.lsr_window.max(2);
    let starts = p.lsr_skip_steps..(steps.len() + 1).saturating_sub(w);
    let total = starts.len();
    if total == 0 {
        return 0.0;
    }
    let hits = starts
        .filter(|&i| {
            let win = &steps[i..i + w];
            let turn: f64 = win
                .windows(2)
                .map(|s| wrap(s[1].yaw_rad - s[0].yaw_rad).abs())
                .sum();
            dist(&win[0], &win[w - 1]) < p.lsr_max_translation_m && turn > p.lsr_min_turn_rad
        })
        .count();
    hits as f64 / total as f64
}

/// Probing Motion Ratio: windows of `pmr_window` steps that get farther than `pmr_out_m` from
/// their first step and end within `pmr_back_m` of it.
pub fn pmr(steps: &[SearchStep], p: &SearchParams) -> f64 {
    let w = p.pmr_window.max(2);
    if steps.len() < w {
        return 0.0;
    }
    let total = steps.len() + 1 - w;
    let hits = (0..total)
        .filter(|&i| {
            let win = &steps[i..i + w];
            let far = win.iter().map(|s| dist(&win[0], s)).fold(0.0, f64::max);
            far > p.pmr_out_m && dist(&win[0], &win[w - 1]) < p.pmr_back_m
        })
        .count();
    hits as f64 / total as f64
}

/// Redundant Revisit Ratio: steps (after the first) that observe no new area and lie within
/// `rrr_radius_m` of a position visited before the previous step (the previous step itself is
/// always near: one step is 0.25 m).
pub fn rrr(steps: &[SearchStep], p: &SearchParams) -> f64 {
    if steps.len() < 2 {
        return 0.0;
    }
    let hits = (1..steps.len())
        .filter(|&k| {
            let no_new = steps[k].observed_cells <= steps[k - 1].observed_cells;
            no_new
                && steps[..k - 1]
                    .iter()
                    .any(|s| dist(s, &steps[k]) < p.rrr_radius_m)
        })
        .count();
    hits as f64 / (steps.len() - 1) as f64
}

/// Turns a stream of poses into steps of at least `step_m` of translation or `step_rad` of turn.
#[derive(Debug, Clone)]
pub struct StepSampler {
    pub step_m: f64,
    pub step_rad: f64,
    last: Option<(f64, f64, f64)>,
}

impl StepSampler {
    pub fn new(step_m: f64, step_rad: f64) -> Self {
        Self {
            step_m,
            step_rad,
            last: None,
        }
    }

    /// Whether the pose completes a step (the first pose always does).
    pub fn offer(&mut self, x: f64, y: f64, yaw: f64) -> bool {
        let take = match self.last {
            None => true,
            Some((lx, ly, lyaw)) => {
                (x - lx).hypot(y - ly) >= self.step_m || wrap(yaw - lyaw).abs() >= self.step_rad
            }
        };
        if take {
            self.last = Some((x, y, yaw));
        }
        take
    }
}

/// The metrics of one episode (`episode.json`, and one entry of `report.json`'s `episodes`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EpisodeMetrics {
    pub success: bool,
    pub spl: f64,
    pub soft_spl: f64,
    pub dtg_m: f64,
    pub path_length_m: f64,
    pub geodesic_m: f64,
    pub time_s: f64,
    pub spt: f64,
    pub collisions: u64,
    pub vlm_calls: u64,
    pub vlm_wait_s: f64,
    /// VLM calls by kind (`"room"`, `"candidate"`, …), when the VLM service reports them.
    pub vlm_calls_by_kind: std::collections::BTreeMap<String, u64>,
    pub ecr: f64,
    pub lsr: f64,
    pub pmr: f64,
    pub rrr: f64,
    pub steps: u64,
}

impl EpisodeMetrics {
    /// Fills SPL, SoftSPL and SPT from the measured quantities.
    pub fn derive(&mut self, timeout_s: f64) {
        self.spl = spl(self.success, self.geodesic_m, self.path_length_m);
        self.soft_spl = if self.success {
            // A success has no distance left to cover: SoftSPL reduces to SPL.
            self.spl
        } else {
            soft_spl(self.geodesic_m, self.path_length_m, self.dtg_m)
        };
        self.spt = spt(self.success, self.time_s, timeout_s);
    }
}

/// Means over episodes (`summary` of `report.json`, rows of `seeker bench nav`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub episodes: usize,
    pub sr: f64,
    pub spl: f64,
    pub soft_spl: f64,
    pub dtg_m: f64,
    pub spt: f64,
    /// Mean time of the successful episodes (NaN-free: 0 without successes).
    pub at_s: f64,
    pub path_length_m: f64,
    pub time_s: f64,
    /// Total collisions.
    pub collisions: u64,
    pub ecr: f64,
    pub lsr: f64,
    pub pmr: f64,
    pub rrr: f64,
    pub vlm_calls: f64,
    /// VLM calls per minute of episode time.
    pub vlm_calls_per_min: f64,
    pub vlm_wait_s: f64,
    /// The success rate had the time budget been each of [`SR_BUDGETS_S`] seconds: the share
    /// of episodes that succeeded by then. Exact for a policy that does not read the budget
    /// (all but strive, whose eq. 3.1 does): its run is the same up to that time. Small homes
    /// rarely outlast the default 300 s, so SR there says little about how fast a policy finds
    /// the target; this does.
    #[serde(default)]
    pub sr_within: BTreeMap<u32, f64>,
    /// The success rate had the step budget been each of [`SR_BUDGETS_STEPS`] steps (0.25 m of
    /// translation or 30° of turn each): the thesis's ObjectNav protocol allows 500 (§3.4),
    /// which is where a random candidate choice falls behind (Table 5.2). Exact for every
    /// policy: none reads the step budget.
    #[serde(default)]
    pub sr_within_steps: BTreeMap<u32, f64>,
}

/// Time budgets (s) of [`Summary::sr_within`].
pub const SR_BUDGETS_S: [u32; 3] = [60, 90, 120];

/// Step budgets of [`Summary::sr_within_steps`].
pub const SR_BUDGETS_STEPS: [u32; 1] = [500];

impl Summary {
    /// Means of `eps` (all zero for none).
    pub fn of(eps: &[EpisodeMetrics]) -> Self {
        let n = eps.len();
        if n == 0 {
            return Self::default();
        }
        let mean = |f: &dyn Fn(&EpisodeMetrics) -> f64| eps.iter().map(f).sum::<f64>() / n as f64;
        let succ: Vec<&EpisodeMetrics> = eps.iter().filter(|e| e.success).collect();
        let total_min: f64 = eps.iter().map(|e| e.time_s).sum::<f64>() / 60.0;
        let calls: u64 = eps.iter().map(|e| e.vlm_calls).sum();
        // The share of all episodes that succeeded within a budget.
        let share_by = |within: &dyn Fn(&EpisodeMetrics) -> bool| {
            succ.iter().filter(|e| within(e)).count() as f64 / n as f64
        };
        Self {
            episodes: n,
            sr: succ.len() as f64 / n as f64,
            spl: mean(&|e| e.spl),
            soft_spl: mean(&|e| e.soft_spl),
            dtg_m: mean(&|e| e.dtg_m),
            spt: mean(&|e| e.spt),
            at_s: if succ.is_empty() {
                0.0
            } else {
                succ.iter().map(|e| e.time_s).sum::<f64>() / succ.len() as f64
            },
            path_length_m: mean(&|e| e.path_length_m),
            time_s: mean(&|e| e.time_s),
            collisions: eps.iter().map(|e| e.collisions).sum(),
            ecr: mean(&|e| e.ecr),
            lsr: mean(&|e| e.lsr),
            pmr: mean(&|e| e.pmr),
            rrr: mean(&|e| e.rrr),
            vlm_calls: mean(&|e| e.vlm_calls as f64),
            vlm_calls_per_min: if total_min > 0.0 {
                calls as f64 / total_min
            } else {
                0.0
            },
            vlm_wait_s: mean(&|e| e.vlm_wait_s),
            sr_within: SR_BUDGETS_S
                .iter()
                .map(|&t| (t, share_by(&|e| e.time_s <= f64::from(t))))
                .collect(),
            sr_within_steps: SR_BUDGETS_STEPS
                .iter()
                .map(|&k| (k, share_by(&|e| e.steps <= u64::from(k))))
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn st(x: f64, y: f64, yaw_deg: f64, observed: u64) -> SearchStep {
        SearchStep {
            x_m: x,
            y_m: y,
            yaw_rad: yaw_deg.to_radians(),
            observed_cells: observed,
        }
    }

    #[test]
    fn spl_soft_spl_and_spt_match_hand_computed_values() {
        // ℓ = 4 m, p = 5 m: SPL = 0.8 on success, 0 on failure.
        assert!((spl(true, 4.0, 5.0) - 0.8).abs() < 1e-12);
        assert_eq!(spl(false, 4.0, 5.0), 0.0);
        // A path shorter than the geodesic (stopped inside the success radius) counts as 1.
        assert_eq!(spl(true, 4.0, 3.0), 1.0);
        // Failed 1 m short of a 4 m goal after 8 m: (1 − 1/4)·4/8 = 0.375.
        assert!((soft_spl(4.0, 8.0, 1.0) - 0.375).abs() < 1e-12);
        // Ended farther away than it started: no progress.
        assert_eq!(soft_spl(4.0, 8.0, 6.0), 0.0);
        // 60 s of a 300 s budget: 0.8.
        assert!((spt(true, 60.0, 300.0) - 0.8).abs() < 1e-12);
        assert_eq!(spt(false, 60.0, 300.0), 0.0);
        assert_eq!(spt(true, 400.0, 300.0), 0.0);
    }

    #[test]
    fn derive_fills_the_per_episode_scores() {
        let mut m = EpisodeMetrics {
            success: true,
            geodesic_m: 4.0,
            path_length_m: 5.0,
            time_s: 30.0,
            ..EpisodeMetrics::default()
        };
        m.derive(300.0);
        assert!((m.spl - 0.8).abs() < 1e-12 && (m.soft_spl - 0.8).abs() < 1e-12);
        assert!((m.spt - 0.9).abs() < 1e-12);
    }

    #[test]
    fn lsr_counts_windows_of_turning_on_the_spot() {
        let p = SearchParams::default();
        // 6 steps turning 30° each at the origin: one window, 150° of turn, no translation.
        let spin: Vec<SearchStep> = (0..6).map(|k| st(0.0, 0.0, 30.0 * k as f64, 0)).collect();
        assert_eq!(lsr(&spin, &p), 1.0);
        // 6 steps straight ahead 0.25 m each: translation 1.25 m, no turn.
        let line: Vec<SearchStep> = (0..6).map(|k| st(0.25 * k as f64, 0.0, 0.0, 0)).collect();
        assert_eq!(lsr(&line, &p), 0.0);
        // Spin then drive (11 steps, 6 windows): the first window (150°, 0 m) and the second
        // (120°, 0.25 m) qualify; from the third on the translation is 0.5 m or more.
        let mut both = spin.clone();
        both.extend((1..6).map(|k| st(0.25 * k as f64, 0.0, 150.0, 0)));
        assert!(
            (lsr(&both, &p) - 2.0 / 6.0).abs() < 1e-12,
            "{}",
            lsr(&both, &p)
        );
        // Skipping the opening sweep leaves it out.
        let skip = SearchParams {
            lsr_skip_steps: 2,
            ..p
        };
        assert_eq!(lsr(&both, &skip), 0.0);
        assert_eq!(lsr(&spin[..3], &p), 0.0, "shorter than a window");
    }

    #[test]
    fn pmr_counts_out_and_back_probes() {
        let p = SearchParams::default();
        // Out 1.5 m in 6 steps, back in 6, then 3 steps of standing: 15 steps, one window.
        let mut probe: Vec<SearchStep> = (0..7).map(|k| st(0.25 * k as f64, 0.0, 0.0, 0)).collect();
        probe.extend((1..7).map(|k| st(1.5 - 0.25 * k as f64, 0.0, 180.0, 0)));
        probe.extend((0..2).map(|_| st(0.0, 0.0, 180.0, 0)));
        assert_eq!(probe.len(), 15);
        assert_eq!(pmr(&probe, &p), 1.0);
        // Straight on for 15 steps: never back.
        let line: Vec<SearchStep> = (0..15).map(|k| st(0.25 * k as f64, 0.0, 0.0, 0)).collect();
        assert_eq!(pmr(&line, &p), 0.0);
    }

    #[test]
    fn rrr_counts_revisits_that_add_no_area() {
        let p = SearchParams::default();
        // 0 → 0.25 → 0.5 (new area each), back to 0.25 (no new area, near step 1), back to 0
        // (no new area, near step 0), on to -0.25 (new area).
        let steps = [
            st(0.0, 0.0, 0.0, 10),
            st(0.25, 0.0, 0.0, 20),
            st(0.5, 0.0, 0.0, 30),
            st(0.25, 0.0, 180.0, 30),
            st(0.0, 0.0, 180.0, 30),
            st(-0.25, 0.0, 180.0, 40),
        ];
        // Step 3 is near step 1 (k − 2) → counted; step 4 near step 0 → counted. 2 of 5.
        assert!((rrr(&steps, &p) - 0.4).abs() < 1e-12, "{}", rrr(&steps, &p));
        assert_eq!(rrr(&steps[..1], &p), 0.0);
    }

    #[test]
    fn the_step_sampler_quantises_by_distance_or_turn() {
        let mut s = StepSampler::new(0.25, 30f64.to_radians());
        assert!(s.offer(0.0, 0.0, 0.0));
        assert!(!s.offer(0.1, 0.0, 0.0));
        assert!(s.offer(0.26, 0.0, 0.0));
        assert!(!s.offer(0.26, 0.0, 0.4));
        assert!(s.offer(0.26, 0.0, 0.6));
    }

    #[test]
    fn the_summary_averages_and_at_uses_only_successes() {
        let a = EpisodeMetrics {
            success: true,
            spl: 0.8,
            time_s: 60.0,
            collisions: 1,
            vlm_calls: 6,
            ..EpisodeMetrics::default()
        };
        let b = EpisodeMetrics {
            success: false,
            spl: 0.0,
            time_s: 120.0,
            collisions: 2,
            vlm_calls: 3,
            ..EpisodeMetrics::default()
        };
        let s = Summary::of(&[a, b]);
        assert_eq!(s.episodes, 2);
        assert!((s.sr - 0.5).abs() < 1e-12 && (s.spl - 0.4).abs() < 1e-12);
        assert!((s.at_s - 60.0).abs() < 1e-12);
        assert_eq!(s.collisions, 3);
        // 9 calls in 3 minutes.
        assert!((s.vlm_calls_per_min - 3.0).abs() < 1e-12);
        assert_eq!(Summary::of(&[]), Summary::default());
    }

    #[test]
    fn the_success_rate_within_a_budget_counts_successes_by_then() {
        let ep = |success: bool, time_s: f64, steps: u64| EpisodeMetrics {
            success,
            time_s,
            steps,
            ..EpisodeMetrics::default()
        };
        // Successes at 45 s, 90 s and 150 s (the last after 501 steps); a failure that ran out
        // the budget within 500 steps.
        let s = Summary::of(&[
            ep(true, 45.0, 180),
            ep(true, 90.0, 500),
            ep(true, 150.0, 501),
            ep(false, 300.0, 400),
        ]);
        let got: Vec<(u32, f64)> = s.sr_within.iter().map(|(t, r)| (*t, *r)).collect();
        assert_eq!(got, vec![(60, 0.25), (90, 0.5), (120, 0.5)]);
        let got: Vec<(u32, f64)> = s.sr_within_steps.iter().map(|(k, r)| (*k, *r)).collect();
        assert_eq!(got, vec![(500, 0.5)]);
        assert!((s.sr - 0.75).abs() < 1e-12);
        // A report written before the field existed still reads.
        let mut v = serde_json::to_value(&s).unwrap();
        v.as_object_mut().unwrap().remove("sr_within");
        v.as_object_mut().unwrap().remove("sr_within_steps");
        let back: Summary = serde_json::from_value(v).unwrap();
        assert!(back.sr_within.is_empty() && back.sr_within_steps.is_empty());
    }
}
