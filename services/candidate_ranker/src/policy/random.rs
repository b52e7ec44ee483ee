//! Random frontier exploration (a baseline): a uniformly drawn reachable frontier, from a seeded
//! generator so that a run replays identically.

use super::{Choice, Plan, Policy, Query, Source, World};

/// SplitMix64: small, seedable, good enough to draw baselines.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, n); n > 0.
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A random reachable frontier, kept until reached or gone.
#[derive(Debug, Clone)]
pub struct RandomFrontier {
    seed: u64,
    rng: SplitMix64,
}

impl RandomFrontier {
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            rng: SplitMix64::new(seed),
        }
    }
}

impl Policy for RandomFrontier {
    fn name(&self) -> &'static str {
        "random_frontier"
    }

    fn plan(&mut self, w: &World) -> Plan {
        if !w.arrived
            && let Some(cur) = w
                .current_ref
                .and_then(|r| w.frontiers().find(|c| c.ref_id == r))
        {
            return Plan::Go(Choice::explore(
                cur,
                Source::Geometric,
                "current frontier kept",
            ));
        }
        let options: Vec<_> = w.frontiers().collect();
        if options.is_empty() {
            return Plan::Hold;
        }
        let c = options[self.rng.below(options.len())];
        Plan::Go(Choice::explore(c, Source::Geometric, "random frontier"))
    }

    fn on_answer(&mut self, w: &World, _q: &Query, _c: Option<i32>) -> Plan {
        self.plan(w)
    }

    fn reset(&mut self) {
        self.rng = SplitMix64::new(self.seed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::testing::*;
    use crate::scene::SceneView;
    use std::cell::Cell;

    fn draws(seed: u64) -> Vec<u32> {
        let cands: Vec<_> = (0..8)
            .map(|k| frontier(k, 10 + k, k as f32, 1.0, 1.0))
            .collect();
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let mut w = world(&cands, &scene, &ids);
        w.arrived = true;
        let mut p = RandomFrontier::new(seed);
        (0..20).map(|_| go(&p.plan(&w)).ref_id).collect()
    }

    #[test]
    fn the_same_seed_draws_the_same_frontiers_and_another_seed_others() {
        let a = draws(7);
        assert_eq!(a, draws(7));
        assert_ne!(a, draws(8));
        let distinct: std::collections::HashSet<_> = a.iter().collect();
        assert!(distinct.len() > 3, "{a:?}");
    }

    #[test]
    fn a_reset_replays_the_sequence_and_an_unreached_frontier_is_kept() {
        let cands: Vec<_> = (0..8)
            .map(|k| frontier(k, 10 + k, k as f32, 1.0, 1.0))
            .collect();
        let scene = SceneView::default();
        let ids = Cell::new(0);
        let mut w = world(&cands, &scene, &ids);
        w.arrived = true;
        let mut p = RandomFrontier::new(3);
        let first = go(&p.plan(&w)).ref_id;
        p.reset();
        assert_eq!(go(&p.plan(&w)).ref_id, first);
        w.arrived = false;
        w.current_ref = Some(13);
        assert_eq!(go(&p.plan(&w)).ref_id, 13);
    }
}
