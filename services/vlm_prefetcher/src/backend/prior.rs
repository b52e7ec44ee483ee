//! The embedded backend: a commonsense reasoner over the HM3D object–room statistics
//! (`configs/semantics/hm3d_object_room.tsv`, read by `seeker_sim::world::stats`). No network,
//! deterministic; answers every kind but pixel goals, in the same text format a model would, so
//! its answers go through the same validators.
//!
//! - Room categories are inferred from the objects seen in a room: naive Bayes with
//!   P(object | room type) from the table (add-one smoothed) and P(room type) from the table's
//!   column totals; a category the scene graph gives is mixed in by its confidence.
//! - Where the target lives: w_t(r) ∝ votes_t(r) / column_total(r), normalised over room types;
//!   a room's semantic score is Σ_r P(r | objects) · w_t(r), or near 1 when an object matching the
//!   target (not rejected) is already in it.
//! - Utility of a room or candidate: score / (1 + d / D) with d the penalized distance of eq. 3.1
//!   (rooms) or the candidate's distance, D = `distance_scale_m`; candidates also gain for lying
//!   ahead (cos of the bearing, eq. 5.4's third component) and for keeping the robot's course:
//!   the goal it is driving to (`candidate_flag::CURRENT_GOAL`) and the options in its direction
//!   gain up to `course_bonus`, spread by the von Mises kernel of eq. 5.5
//!   exp(κ(cos Δθ − 1)), κ = σ⁻², σ = `course_sigma_deg` (25° in the thesis): the labelled
//!   intent of §5.2.4 is a direction, not one waypoint.
//! - Verification: the label must name the target (open vocabulary, [`crate::text_match`]), the
//!   detector confidence must reach a floor, and the context plausibility
//!   Σ_r P(r | other objects) · w_t(r) / max_r w_t(r) must reach a floor unless the detection
//!   evidence is strong (several consistent observations at a high mean confidence: objects do
//!   stand where the statistics do not expect them, and a VLM looking at the image would see it);
//!   constraints are checked where the graph carries them, and the reason says when it does not.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use ipc_types::{candidate_flag, candidate_kind};
use seeker_sim::world::stats::{HALLWAY, ROOM_TYPES, Stats, room_index};
use serde::Deserialize;
use serde_json::json;

use super::{Backend, BackendError, RawAnswer};
use crate::latency::{LatencyModel, LatencySampler, RunClock};
use crate::prompt::room_distance;
use crate::query::{Kind, Query};
use crate::scene::{Object, Room, Scene};
use crate::text_match::{Match, Matcher, normalise};

const N_TYPES: usize = ROOM_TYPES.len();

/// Settings of the embedded backend (`[settings.prior]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PriorConfig {
    /// Seed of the latency model.
    pub seed: u64,
    /// Latency added to every answer, in the run's time.
    pub latency: LatencyModel,
    /// D of the utility score / (1 + d / D), metres.
    pub distance_scale_m: f32,
    /// Weight of facing a candidate (0 = heading ignored).
    pub heading_weight: f32,
    /// Least detector confidence a verified target needs.
    pub verify_min_confidence: f32,
    /// Least context plausibility (0–1) a verified target needs ...
    pub verify_min_context: f32,
    /// ... unless it was observed at least this often at this mean confidence or more.
    pub verify_strong_observations: u32,
    pub verify_strong_confidence: f32,
    /// Share of a room's score still to gain when only inner frontiers are left (early stop).
    pub inner_frontier_share: f32,
    /// Share of the target's mass in rooms not seen yet that a frontier at the edge of a known
    /// room keeps: the frontier may open onto such a room, however unlikely its own room is
    /// (0 = a frontier is worth only its room). Without it, once every frontier borders a
    /// room that does not suit the target, their near-zero scores (0.003 against 0.006) decide
    /// over distance and the robot crosses the house between equally hopeless rooms.
    pub frontier_opening_share: f32,
    /// Most a candidate's utility gains for lying in the direction of the goal being driven
    /// (the goal itself gains all of it; 0 = every answer starts afresh). Without it two
    /// options of near-equal promise on opposite sides win in turn as the robot moves, and it
    /// drives back and forth between them.
    pub course_bonus: f32,
    /// σ of the kernel spreading the course bonus over bearings, degrees.
    pub course_sigma_deg: f32,
    /// Weigh an enclosed pocket by its share of its room's floor: the robot has seen the rest
    /// of the room without the target, so the room's score s is updated by Bayes' rule for a
    /// target placed uniformly over the floor, s·q / (1 − s·(1 − q)) with q the pocket's share
    /// (false = a pocket is worth its whole room). Without it every pocket behind a desk is
    /// worth as much as an unseen room of the same type, and on a floor of many offices the
    /// robot searches each room's corners before it looks into the next room.
    pub pockets_by_area: bool,
    /// A frontier of a hallway opens onto a room not seen yet: its opening share rises from
    /// `frontier_opening_share` to 1 with the room's probability of being a hallway, and a
    /// hallway with a true frontier is worth as much as a next room (false = every room's
    /// frontiers keep `frontier_opening_share`, and a room is worth its own score). Without it a
    /// corridor's frontiers, the way to every room off it, are worth a quarter of a patch of
    /// floor of unknown type.
    pub hallway_frontiers_open: bool,
    /// Open-vocabulary matching after exact names and synonyms: character trigrams, or
    /// all-MiniLM-L6-v2 embeddings first (builds with the `minilm` feature).
    pub text_match: TextMatch,
    /// The MiniLM model directory; empty: `SEEKER_MINILM_DIR`.
    pub minilm_dir: String,
    /// Least embedding cosine of a match.
    pub minilm_min_similarity: f32,
}

/// How names outside the table are matched to its categories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TextMatch {
    Trigram,
    Minilm,
}

impl Default for PriorConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            latency: LatencyModel::None,
            distance_scale_m: 6.0,
            heading_weight: 0.25,
            verify_min_confidence: 0.3,
            verify_min_context: 0.1,
            verify_strong_observations: 2,
            verify_strong_confidence: 0.6,
            inner_frontier_share: 0.35,
            frontier_opening_share: 0.25,
            course_bonus: 0.3,
            course_sigma_deg: 25.0,
            pockets_by_area: true,
            hallway_frontiers_open: true,
            text_match: TextMatch::Trigram,
            minilm_dir: String::new(),
            minilm_min_similarity: 0.55,
        }
    }
}

/// The reasoning part, shared by the per-kind backends.
#[derive(Debug)]
pub struct Reasoner {
    stats: Stats,
    matcher: Matcher,
    column_total: [f64; N_TYPES],
    type_prior: [f64; N_TYPES],
    vocabulary: f64,
}

/// A room type distribution.
pub type TypeDist = [f64; N_TYPES];

impl Reasoner {
    /// A reasoner over `stats`.
    pub fn new(stats: Stats) -> Self {
        let mut column_total = [0.0; N_TYPES];
        for c in &stats.categories {
            for (t, v) in column_total.iter_mut().zip(c.votes) {
                *t += v as f64;
            }
        }
        let sum: f64 = column_total.iter().sum::<f64>().max(1.0);
        let type_prior = column_total.map(|t| t / sum);
        let names: Vec<String> = stats
            .categories
            .iter()
            .map(|c| c.category.clone())
            .collect();
        Self {
            matcher: Matcher::new(&names),
            vocabulary: stats.categories.len().max(1) as f64,
            stats,
            column_total,
            type_prior,
        }
    }

    /// The reasoner over the committed table.
    pub fn builtin() -> Self {
        Self::new(Stats::builtin())
    }

    /// The reasoner over the committed table with the text matching `cfg` asks for (the MiniLM
    /// model is loaded and the table's categories embedded now, once per process).
    pub fn from_config(cfg: &PriorConfig) -> Result<Self, String> {
        let reasoner = Self::builtin();
        match cfg.text_match {
            TextMatch::Trigram => Ok(reasoner),
            TextMatch::Minilm => reasoner.with_minilm(cfg),
        }
    }

    #[cfg(feature = "minilm")]
    fn with_minilm(mut self, cfg: &PriorConfig) -> Result<Self, String> {
        use crate::minilm::{MiniLm, model_dir};
        let dir = model_dir(&cfg.minilm_dir).map_err(|e| e.to_string())?;
        let t0 = std::time::Instant::now();
        let model = MiniLm::load(&dir).map_err(|e| e.to_string())?;
        self.matcher = self
            .matcher
            .with_embedder(Arc::new(model), cfg.minilm_min_similarity)?;
        tracing::info!(
            dir = %dir.display(),
            categories = self.stats.categories.len(),
            ms = t0.elapsed().as_secs_f64() * 1e3,
            "MiniLM loaded, table categories embedded"
        );
        Ok(self)
    }

    #[cfg(not(feature = "minilm"))]
    fn with_minilm(self, _: &PriorConfig) -> Result<Self, String> {
        Err(
            "prior.text_match = \"minilm\" needs a build with the `minilm` feature \
             (cargo build --release --features minilm)"
                .into(),
        )
    }

    /// The open-vocabulary matcher over the table's categories.
    pub fn matcher(&self) -> &Matcher {
        &self.matcher
    }

    /// The table category of `name`, if any is similar enough.
    pub fn category(&self, name: &str) -> Option<Match> {
        self.matcher.find(name)
    }

    /// Where a target lives: w_t(r), normalised; uniform for an unknown target.
    pub fn target_affinity(&self, target: Option<&Match>) -> TypeDist {
        let Some(m) = target else {
            return [1.0 / N_TYPES as f64; N_TYPES];
        };
        let c = &self.stats.categories[m.index];
        let mut w = [0.0; N_TYPES];
        for ((x, votes), total) in w.iter_mut().zip(c.votes).zip(self.column_total) {
            *x = (votes as f64 + 0.5) / total.max(1.0);
        }
        let s: f64 = w.iter().sum();
        w.map(|x| x / s)
    }

    /// P(room type | labels seen, graph category with its confidence).
    pub fn room_types<'a>(
        &self,
        labels: impl Iterator<Item = &'a str>,
        graph_label: &str,
        graph_conf: f32,
    ) -> TypeDist {
        let mut logp = self.type_prior.map(|p| p.max(1e-12).ln());
        for label in labels.take(40) {
            let Some(m) = self.matcher.find(label) else {
                continue;
            };
            let c = &self.stats.categories[m.index];
            for ((l, votes), total) in logp.iter_mut().zip(c.votes).zip(self.column_total) {
                *l += ((votes as f64 + 1.0) / (total + self.vocabulary)).ln();
            }
        }
        let max = logp.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let mut p = logp.map(|l| (l - max).exp());
        let s: f64 = p.iter().sum();
        p = p.map(|x| x / s);
        if let Some(gi) = room_index(graph_label) {
            let c = graph_conf.clamp(0.0, 1.0) as f64;
            for (r, x) in p.iter_mut().enumerate() {
                *x = (1.0 - c) * *x + if r == gi { c } else { 0.0 };
            }
        }
        p
    }

    /// The most likely room type and its probability.
    pub fn best_type(p: &TypeDist) -> (&'static str, f64) {
        let (i, v) = p
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .expect("ten room types");
        (ROOM_TYPES[i], *v)
    }

    fn room_dist(&self, scene: &Scene, room: &Room, except: Option<u32>) -> TypeDist {
        self.room_types(
            scene
                .objects_in(room.id)
                .filter(|o| Some(o.id) != except && !o.rejected)
                .map(|o| o.label.as_str()),
            &room.label,
            room.confidence,
        )
    }

    /// A room's semantic score for the target and a phrase saying why: 0.95 where the target
    /// was credibly seen, else how well the room's likely type suits it.
    pub fn room_score(
        &self,
        scene: &Scene,
        room: &Room,
        target: &str,
        affinity: &TypeDist,
    ) -> (f64, String) {
        if let Some(o) = scene
            .objects_in(room.id)
            .find(|o| credible_sighting(o) && self.matcher.same(&o.label, target))
        {
            return (
                0.95,
                format!("a {} (object {}) was already seen there", o.label, o.id),
            );
        }
        self.room_type_score(scene, room, affinity)
    }

    /// How well the room's likely type suits the target, from the labels seen there (a
    /// sighting of the target counts as one more label) and the graph's category.
    pub fn room_type_score(
        &self,
        scene: &Scene,
        room: &Room,
        affinity: &TypeDist,
    ) -> (f64, String) {
        let (score, why, _) = self.room_type_score_and_types(scene, room, affinity);
        (score, why)
    }

    /// [`Self::room_type_score`] and the room type distribution it came from.
    fn room_type_score_and_types(
        &self,
        scene: &Scene,
        room: &Room,
        affinity: &TypeDist,
    ) -> (f64, String, TypeDist) {
        let p = self.room_dist(scene, room, None);
        let score: f64 = p.iter().zip(affinity).map(|(a, b)| a * b).sum();
        let (ty, tp) = Self::best_type(&p);
        let objects = scene.objects_in(room.id).count();
        let why = if objects == 0 && room_index(&room.label).is_none() {
            "nothing seen there yet".to_owned()
        } else {
            format!("likely a {ty} (p={tp:.2}) from {objects} objects")
        };
        (score, why, p)
    }
}

/// The share q of its room's floor an enclosed pocket of `pocket_m2` unseen floor (a
/// [`VlmCandidate::pocket_m2`]) is, the room having `room_m2` of floor seen; `None` when the
/// room's floor is not measured.
fn pocket_share(pocket_m2: f32, room_m2: f32) -> Option<f64> {
    (room_m2 > 0.0 && room_m2.is_finite())
        .then(|| pocket_m2 as f64 / (pocket_m2 as f64 + room_m2 as f64))
}

/// Sightings the §C.4 detection buffer would pass (two positives): a single frame's label, a
/// confusion or a false positive, does not make a room "where the target was seen".
const CREDIBLE_OBSERVATIONS: u32 = 2;

/// Whether a scene object is evidence enough that its label is really there.
fn credible_sighting(o: &Object) -> bool {
    !o.rejected && !o.contested && (o.verified || o.observations >= CREDIBLE_OBSERVATIONS)
}

/// The embedded backend of one query kind.
pub struct PriorBackend {
    reasoner: Arc<Reasoner>,
    cfg: PriorConfig,
    latency: LatencySampler,
    clock: RunClock,
    stop: Arc<AtomicBool>,
}

impl PriorBackend {
    /// A backend for one worker; `salt` separates the latency streams of the workers.
    pub fn new(
        reasoner: Arc<Reasoner>,
        cfg: PriorConfig,
        salt: u64,
        clock: RunClock,
        stop: Arc<AtomicBool>,
    ) -> Self {
        Self {
            latency: LatencySampler::new(
                cfg.latency,
                cfg.seed ^ salt.wrapping_mul(0x9e37_79b9_7f4a_7c15),
            ),
            reasoner,
            cfg,
            clock,
            stop,
        }
    }
}

fn match_note(reasoner: &Reasoner, target: &str) -> (Option<Match>, String) {
    match reasoner.category(target) {
        Some(m) => {
            let note = m.describe(target);
            (Some(m), note)
        }
        None => (
            None,
            format!("'{target}' matches no table category; room priors are uniform"),
        ),
    }
}

impl Backend for PriorBackend {
    fn name(&self) -> String {
        "prior".to_owned()
    }

    fn answer(&mut self, q: &Query) -> Result<RawAnswer, BackendError> {
        let text = answer_text(&self.reasoner, &self.cfg, q)?;
        let ms = self.latency.sample_ms(q.request.candidates.len());
        if !self.clock.sleep_ms(ms, &self.stop, Duration::from_secs(60)) {
            return Err(BackendError::Stopped);
        }
        Ok(RawAnswer {
            text,
            prompt_tokens: 0,
            completion_tokens: 0,
        })
    }
}

/// The reasoner's answer to `q`, as model text.
pub fn answer_text(
    reasoner: &Reasoner,
    cfg: &PriorConfig,
    q: &Query,
) -> Result<String, BackendError> {
    let (target_match, note) = match_note(reasoner, &q.request.target);
    let affinity = reasoner.target_affinity(target_match.as_ref());
    let scene = &q.scene;
    let r = &q.request;
    let utility = |score: f64, d: f32| {
        score / (1.0 + d.max(0.0) as f64 / cfg.distance_scale_m.max(0.1) as f64)
    };
    // The target's score in a room of unknown type (the table's room-type prior).
    let unseen: f64 = affinity
        .iter()
        .zip(reasoner.type_prior)
        .map(|(a, b)| a * b)
        .sum();
    // How likely a room of type distribution `p` is a hallway, whose way on opens onto rooms
    // not seen yet.
    let hallway = |p: &TypeDist| {
        if cfg.hallway_frontiers_open {
            p[HALLWAY]
        } else {
            0.0
        }
    };
    let v = match q.kind {
        Kind::NextRoom => {
            let mut scored: Vec<(u32, f64, String)> = q
                .options
                .rooms
                .iter()
                .filter_map(|id| scene.room(*id))
                .map(|room| {
                    let (mut s, mut why) = reasoner.room_score(scene, room, &r.target, &affinity);
                    // A corridor still open is worth the rooms it leads to, as its frontiers are.
                    let beyond = if room.true_frontier {
                        hallway(&reasoner.room_dist(scene, room, None)) * unseen
                    } else {
                        0.0
                    };
                    if beyond > s {
                        s = beyond;
                        why += ", a hallway leading on to rooms not seen yet";
                    }
                    let d = room_distance(scene, r, room, q.max_time_s);
                    let u = utility(s, d.penalized_m);
                    (
                        room.id,
                        u,
                        format!(
                            "room {}: {why}, score {s:.3}, distance {:.1} m, utility {u:.3}",
                            room.id, d.penalized_m
                        ),
                    )
                })
                .collect();
            scored.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let steps: Vec<&str> = scored.iter().map(|s| s.2.as_str()).collect();
            match scored.first() {
                Some((id, u, why)) => {
                    let total: f64 = scored.iter().map(|s| s.1).sum::<f64>().max(1e-12);
                    json!({"steps": steps.join("; "), "final_answer": id, "reason": format!("{why}; {note}"), "confidence": (u / total).min(1.0)})
                }
                None => {
                    json!({"steps": "", "final_answer": null, "reason": "no partially explored room to choose"})
                }
            }
        }
        Kind::EarlyStop => {
            let current = if r.current_room != 0 {
                r.current_room
            } else {
                scene.current_room
            };
            match (scene.room(r.subject_id), scene.room(current)) {
                (Some(new), cur) => {
                    let (s_new, why_new) = reasoner.room_score(scene, new, &r.target, &affinity);
                    let u_new = utility(
                        s_new,
                        room_distance(scene, r, new, q.max_time_s).penalized_m,
                    );
                    let (u_cur, why_cur) = match cur {
                        Some(c) if !c.explored => {
                            let (s, why) = reasoner.room_score(scene, c, &r.target, &affinity);
                            let share = if c.true_frontier {
                                1.0
                            } else {
                                cfg.inner_frontier_share as f64
                            };
                            (
                                s * share,
                                format!("{why}, {:.0} % of it left to gain", share * 100.0),
                            )
                        }
                        _ => (0.0, "the current room is explored".to_owned()),
                    };
                    let switch = u_new > u_cur;
                    json!({
                        "steps": format!("new room {}: {why_new}, utility {u_new:.3}; current room {current}: {why_cur}, utility {u_cur:.3}", new.id),
                        "final_answer": if switch { "switch" } else { "stay" },
                        "reason": format!("{} ({note})", if switch { "the new room is more promising" } else { "the current room is still more promising" }),
                        "confidence": (u_new.max(u_cur) / (u_new + u_cur).max(1e-12)),
                    })
                }
                (None, _) => {
                    json!({"steps": "", "final_answer": "stay", "reason": format!("room {} is not in the scene graph", r.subject_id)})
                }
            }
        }
        Kind::VerifyTarget => verify(reasoner, cfg, q, target_match.as_ref(), &affinity, &note),
        Kind::SelectCandidate => {
            let bearing =
                |c: &ipc_types::VlmCandidate| (c.y_m - r.robot_y_m).atan2(c.x_m - r.robot_x_m);
            let course = r
                .candidates
                .iter()
                .find(|c| c.flags & candidate_flag::CURRENT_GOAL != 0)
                .map(|c| (c.kind, bearing(c)));
            let kappa = 1.0 / (cfg.course_sigma_deg.max(1.0) as f64).to_radians().powi(2);
            let mut best: Option<(u32, f64, String)> = None;
            let mut steps = Vec::new();
            for c in &r.candidates {
                let (score, why) = match c.kind {
                    candidate_kind::TARGET => match scene.object(c.ref_id) {
                        Some(o) if o.verified => (1.0, format!("verified {}", o.label)),
                        Some(o) if o.rejected => (0.0, format!("rejected {}", o.label)),
                        Some(o) if reasoner.matcher.same(&o.label, &r.target) => (
                            0.6 + 0.3 * o.confidence.clamp(0.0, 1.0) as f64,
                            format!("unverified {} ({:.2})", o.label, o.confidence),
                        ),
                        Some(o) => (0.05, format!("a {}, not the target", o.label)),
                        None => (0.3, "a target hypothesis not in the scene graph".to_owned()),
                    },
                    candidate_kind::ROOM => match scene.room(c.ref_id) {
                        Some(room) => reasoner.room_score(scene, room, &r.target, &affinity),
                        None => (0.1, "an unknown room".to_owned()),
                    },
                    // A frontier leads to space not seen yet: a target already seen in its room
                    // is offered as its own candidate when the ranker holds it, so here the
                    // sighting tells only what kind of room the frontier opens. An inner
                    // frontier (an enclosed pocket behind furniture) opens onto no other room:
                    // it is worth what its own room is, or the share of it the pocket can hide
                    // (§3.3.2: the small occluded regions of a room that does not suit the
                    // target are not worth the detour).
                    _ => match scene.room_at(c.x_m, c.y_m) {
                        Some(room) => {
                            let (s, why, types) =
                                reasoner.room_type_score_and_types(scene, room, &affinity);
                            let f = if room.explored { 0.3 } else { 1.0 };
                            let own = s * f;
                            if c.flags & candidate_flag::INNER_FRONTIER != 0 {
                                match c
                                    .pocket_m2()
                                    .and_then(|m2| pocket_share(m2, room.area_m2))
                                    .filter(|_| cfg.pockets_by_area)
                                {
                                    Some(q) => (
                                        own * q / (1.0 - own * (1.0 - q)).max(1e-9),
                                        format!(
                                            "an enclosed pocket of {:.1} m² inside room {} ({why}), {:.0} % of its floor",
                                            c.unknown_m2,
                                            room.id,
                                            q * 100.0
                                        ),
                                    ),
                                    None => (
                                        own,
                                        format!(
                                            "an enclosed pocket inside room {} ({why})",
                                            room.id
                                        ),
                                    ),
                                }
                            } else {
                                let base = (cfg.frontier_opening_share as f64).clamp(0.0, 1.0);
                                let hall = hallway(&types);
                                let opening = (base + (1.0 - base) * hall) * unseen;
                                if opening > own {
                                    (
                                        opening,
                                        format!(
                                            "borders room {} ({why}), {} onto a room not seen yet",
                                            room.id,
                                            if hall >= 0.5 { "opens" } else { "may open" }
                                        ),
                                    )
                                } else {
                                    (own, format!("borders room {} ({why})", room.id))
                                }
                            }
                        }
                        None => (unseen, "no room known there".to_owned()),
                    },
                };
                let d = if c.distance_m > 0.0 {
                    c.distance_m
                } else {
                    (c.x_m - r.robot_x_m).hypot(c.y_m - r.robot_y_m)
                };
                let cos = if c.geometry == [0.0; 3] {
                    (bearing(c) - r.robot_yaw_rad).cos()
                } else {
                    c.geometry[2]
                };
                // A target hypothesis keeps only its own course; frontiers share theirs with
                // the frontiers in the same direction.
                let along = match course {
                    _ if c.flags & candidate_flag::CURRENT_GOAL != 0 => 1.0,
                    Some((candidate_kind::FRONTIER, theta))
                        if c.kind == candidate_kind::FRONTIER =>
                    {
                        (kappa * ((bearing(c) - theta) as f64).cos() - kappa).exp()
                    }
                    _ => 0.0,
                };
                let u = utility(score, d)
                    * (1.0 + cfg.heading_weight as f64 * (cos as f64 + 1.0) / 2.0)
                    * (1.0 + cfg.course_bonus.max(0.0) as f64 * along);
                // Ids are written without angle brackets here: only the answer carries a token.
                let on_course = if along >= 0.01 {
                    format!(", on course {along:.2}")
                } else {
                    String::new()
                };
                steps.push(format!(
                    "id {}: {why}, {d:.1} m{on_course}, utility {u:.3}",
                    c.id
                ));
                if best.as_ref().is_none_or(|b| u > b.1) {
                    best = Some((c.id, u, why));
                }
            }
            match best {
                Some((id, u, why)) => {
                    json!({"candidate": format!("<id_{id}>"), "steps": steps.join("; "), "reason": format!("{why}; {note}"), "confidence": u.min(1.0)})
                }
                None => json!({"candidate": "", "reason": "no candidate offered"}),
            }
        }
        Kind::PixelGoal => {
            return Err(BackendError::Unsupported {
                backend: "prior",
                kind: Kind::PixelGoal.name(),
            });
        }
    };
    Ok(v.to_string())
}

fn verify(
    reasoner: &Reasoner,
    cfg: &PriorConfig,
    q: &Query,
    target: Option<&Match>,
    affinity: &TypeDist,
    note: &str,
) -> serde_json::Value {
    let r = &q.request;
    let scene = &q.scene;
    let Some(o) = scene.object(r.subject_id) else {
        return json!({"steps": "", "final_answer": "no", "attribute_match": null, "relation_match": null, "reason": format!("object {} is not in the scene graph", r.subject_id)});
    };
    let mut steps = Vec::new();
    let mut yes = true;
    let mut confidence = o.confidence.clamp(0.0, 1.0) as f64;
    if o.rejected {
        yes = false;
        steps.push("it was rejected before".to_owned());
    }
    if o.contested {
        // What a model looking at the best view would see: the thing the box mostly shows.
        yes = false;
        steps.push(format!(
            "the same object is seen far more often as something other than a {}",
            o.label
        ));
    }
    let label_ok = reasoner.matcher.same(&o.label, &r.target)
        || target.is_some_and(|t| {
            reasoner
                .category(&o.label)
                .is_some_and(|m| m.index == t.index)
        });
    if !label_ok {
        yes = false;
        steps.push(format!(
            "'{}' does not name the target '{}'",
            o.label, r.target
        ));
    }
    if o.confidence < cfg.verify_min_confidence {
        yes = false;
        steps.push(format!(
            "detector confidence {:.2} below {:.2}",
            o.confidence, cfg.verify_min_confidence
        ));
    }
    // Context: the room's category and the other objects in it.
    let (plausibility, ctx) = match scene.room(o.room) {
        Some(room) => {
            let p = reasoner.room_dist(scene, room, Some(o.id));
            let (ty, tp) = Reasoner::best_type(&p);
            let max_w = affinity.iter().cloned().fold(0.0, f64::max).max(1e-12);
            let pl: f64 = p.iter().zip(affinity).map(|(a, b)| a * b).sum::<f64>() / max_w;
            let others: Vec<&str> = scene
                .objects_in(room.id)
                .filter(|x| x.id != o.id)
                .map(|x| x.label.as_str())
                .take(8)
                .collect();
            (
                pl,
                format!(
                    "room {} looks like a {ty} (p={tp:.2}) with {}",
                    room.id,
                    if others.is_empty() {
                        "nothing else seen".to_owned()
                    } else {
                        others.join(", ")
                    }
                ),
            )
        }
        None => (1.0, "no room context".to_owned()),
    };
    steps.push(format!("{ctx}; context plausibility {plausibility:.2}"));
    if target.is_some() && plausibility < cfg.verify_min_context as f64 {
        if o.observations >= cfg.verify_strong_observations
            && o.confidence >= cfg.verify_strong_confidence
        {
            steps.push(format!(
                "a {} is unusual there, but {} observations at confidence {:.2} outweigh the context",
                r.target, o.observations, o.confidence
            ));
        } else {
            yes = false;
            steps.push(format!("a {} is implausible there", r.target));
        }
    }
    confidence *= plausibility.clamp(0.0, 1.0).sqrt();
    let attribute_match = if q.options.has_attribute {
        let a = normalise(&r.attribute);
        if normalise(&o.label).split(' ').any(|w| w == a) {
            Some(true)
        } else {
            steps.push(format!(
                "attribute '{}' is not available in the scene graph, unverified",
                r.attribute
            ));
            confidence *= 0.5;
            None
        }
    } else {
        None
    };
    let relation_match = if q.options.has_relation {
        let rels: Vec<(&str, u32)> = scene.relations_of(o.id).collect();
        if rels.is_empty() {
            steps.push(format!(
                "relation '{} {}' is not available in the scene graph, unverified",
                r.relation, r.relation_object
            ));
            confidence *= 0.5;
            None
        } else {
            let ok = rels.iter().any(|(rel, other)| {
                normalise(rel) == normalise(&r.relation)
                    && scene
                        .object(*other)
                        .is_some_and(|x| reasoner.matcher.same(&x.label, &r.relation_object))
            });
            if !ok {
                yes = false;
                steps.push(format!(
                    "no '{} {}' relation",
                    r.relation, r.relation_object
                ));
            }
            Some(ok)
        }
    } else {
        None
    };
    json!({
        "steps": steps.join("; "),
        "final_answer": if yes { "yes" } else { "no" },
        "attribute_match": attribute_match,
        "relation_match": relation_match,
        // A rejection says why (the failed checks), so a log or recording explains it.
        "reason": if yes {
            format!("label, confidence and context agree ({note})")
        } else {
            format!("rejected: {} ({note})", steps.join("; "))
        },
        "confidence": confidence.clamp(0.0, 1.0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(not(feature = "minilm"))]
    #[test]
    fn minilm_matching_without_the_feature_is_refused_naming_it() {
        let cfg = PriorConfig {
            text_match: TextMatch::Minilm,
            ..PriorConfig::default()
        };
        let e = Reasoner::from_config(&cfg).unwrap_err();
        assert!(e.contains("--features minilm"), "{e}");
    }
    use crate::parse::parse;
    use crate::prompt::Prompt;
    use crate::query::{Options, Request};
    use crate::scene::tests::{object, room, two_rooms};
    use ipc_types::{VlmCandidate, scene_flag};
    use std::sync::OnceLock;

    fn reasoner() -> &'static Reasoner {
        static R: OnceLock<Reasoner> = OnceLock::new();
        R.get_or_init(Reasoner::builtin)
    }

    fn query(kind: Kind, scene: Scene, r: Request) -> Query {
        let options = Options::of(&r, &scene);
        Query {
            kind,
            request: r,
            scene: Arc::new(scene),
            options,
            prompt: Prompt::default(),
            max_time_s: 0.0,
        }
    }

    fn ask(q: &Query) -> crate::parse::Decision {
        ask_with(&PriorConfig::default(), q)
    }

    fn ask_with(cfg: &PriorConfig, q: &Query) -> crate::parse::Decision {
        let text = answer_text(reasoner(), cfg, q).unwrap();
        parse(q.kind, &text, &q.options).unwrap_or_else(|e| panic!("{e}: {text}"))
    }

    fn req(kind: Kind, target: &str) -> Request {
        Request {
            kind_wire: kind.wire(),
            target: target.into(),
            robot_x_m: 2.0,
            robot_y_m: 2.0,
            current_room: 1,
            ..Request::default()
        }
    }

    #[test]
    fn room_types_follow_the_objects_seen() {
        let r = reasoner();
        let p = r.room_types(
            ["toilet", "sink", "shower curtain"].into_iter(),
            "unknown",
            0.0,
        );
        assert_eq!(Reasoner::best_type(&p).0, "bathroom");
        let p = r.room_types(["stove", "refrigerator"].into_iter(), "unknown", 0.0);
        assert_eq!(Reasoner::best_type(&p).0, "kitchen");
        let p = r.room_types(std::iter::empty(), "garage", 0.9);
        assert_eq!(
            Reasoner::best_type(&p).0,
            "garage",
            "a confident graph category wins"
        );
    }

    #[test]
    fn the_next_room_for_a_toilet_is_the_bathroom_like_one_and_for_a_fridge_the_kitchen() {
        let scene = Scene::decode(1, 1, &two_rooms());
        let d = ask(&query(
            Kind::NextRoom,
            scene.clone(),
            req(Kind::NextRoom, "toilet"),
        ));
        assert_eq!(d.choice, 2, "{d:?}");
        assert!(d.reason.contains("table category"), "{}", d.reason);
        let d = ask(&query(Kind::NextRoom, scene, req(Kind::NextRoom, "fridge")));
        assert_eq!(d.choice, 3, "{d:?}");
    }

    #[test]
    fn a_far_room_loses_to_a_near_one_of_equal_promise() {
        let els = vec![
            room(1, "unknown", scene_flag::EXPLORED, [0.0, 0.0], [4.0, 4.0]),
            room(2, "unknown", 0, [4.0, 0.0], [6.0, 4.0]),
            room(3, "unknown", 0, [40.0, 0.0], [42.0, 4.0]),
        ];
        let d = ask(&query(
            Kind::NextRoom,
            Scene::decode(1, 1, &els),
            req(Kind::NextRoom, "bed"),
        ));
        assert_eq!(d.choice, 2);
    }

    #[test]
    fn open_vocabulary_targets_say_how_they_were_matched() {
        let scene = Scene::decode(1, 1, &two_rooms());
        let d = ask(&query(
            Kind::NextRoom,
            scene.clone(),
            req(Kind::NextRoom, "television"),
        ));
        assert!(d.reason.contains("synonym"), "{}", d.reason);
        let d = ask(&query(Kind::NextRoom, scene, req(Kind::NextRoom, "qqxxzz")));
        assert!(
            d.reason.contains("matches no table category"),
            "{}",
            d.reason
        );
    }

    #[test]
    fn verification_uses_label_confidence_and_context() {
        let mut els = two_rooms();
        els.push(object(20, 2, "toilet", [6.5, 2.0], 0.8));
        els.push(object(21, 1, "toilet", [3.0, 3.0], 0.8));
        els.push(object(22, 2, "toilet", [6.5, 2.5], 0.1));
        let scene = Scene::decode(1, 1, &els);
        let mut r = req(Kind::VerifyTarget, "toilet");
        r.subject_id = 20;
        assert_eq!(
            ask(&query(Kind::VerifyTarget, scene.clone(), r.clone())).choice,
            1,
            "a toilet beside a sink"
        );
        r.subject_id = 22;
        assert_eq!(
            ask(&query(Kind::VerifyTarget, scene.clone(), r.clone())).choice,
            0,
            "too unsure"
        );
        r.subject_id = 12;
        assert_eq!(
            ask(&query(Kind::VerifyTarget, scene.clone(), r.clone())).choice,
            0,
            "a sink is not a toilet"
        );
        r.subject_id = 99;
        assert_eq!(
            ask(&query(Kind::VerifyTarget, scene.clone(), r.clone())).choice,
            0
        );
        let cfg = PriorConfig {
            verify_min_context: 0.5,
            ..PriorConfig::default()
        };
        r.subject_id = 21;
        let q = query(Kind::VerifyTarget, scene, r.clone());
        let text = answer_text(reasoner(), &cfg, &q).unwrap();
        assert_eq!(
            parse(q.kind, &text, &q.options).unwrap().choice,
            1,
            "a toilet beside a bed, seen 3 times at 0.8: {text}"
        );
        assert!(text.contains("outweigh the context"), "{text}");
        // Seen once, the same toilet beside a bed is refused on its context.
        let mut once = two_rooms();
        let mut toilet = object(21, 1, "toilet", [3.0, 3.0], 0.8);
        toilet.count = 1;
        once.push(toilet);
        let q = query(Kind::VerifyTarget, Scene::decode(1, 1, &once), r);
        let text = answer_text(reasoner(), &cfg, &q).unwrap();
        assert_eq!(
            parse(q.kind, &text, &q.options).unwrap().choice,
            0,
            "a toilet beside a bed, seen once: {text}"
        );
    }

    #[test]
    fn a_label_the_same_box_mostly_shows_as_something_else_is_refused() {
        let mut els = two_rooms();
        els.push(object(20, 2, "toilet", [6.5, 2.0], 0.8));
        let scene = Scene::decode(1, 1, &els);
        let mut r = req(Kind::VerifyTarget, "toilet");
        r.subject_id = 20;
        assert_eq!(ask(&query(Kind::VerifyTarget, scene, r.clone())).choice, 1);
        els.last_mut().unwrap().flags |= scene_flag::CONTESTED;
        let d = ask(&query(Kind::VerifyTarget, Scene::decode(1, 1, &els), r));
        assert_eq!(d.choice, 0, "{d:?}");
        assert!(d.reason.contains("far more often"), "{}", d.reason);
    }

    #[test]
    fn constraints_the_graph_does_not_carry_are_reported_unverified() {
        let scene = Scene::decode(
            1,
            1,
            &[two_rooms(), vec![object(20, 2, "toilet", [6.5, 2.0], 0.8)]].concat(),
        );
        let mut r = req(Kind::VerifyTarget, "toilet");
        r.subject_id = 20;
        r.attribute = "white".into();
        let q = query(Kind::VerifyTarget, scene, r);
        let text = answer_text(reasoner(), &PriorConfig::default(), &q).unwrap();
        assert!(text.contains("not available in the scene graph"), "{text}");
        assert!(text.contains("\"attribute_match\":null"), "{text}");
    }

    #[test]
    fn candidate_selection_prefers_a_verified_target_then_promising_frontiers() {
        let mut els = two_rooms();
        els.push(SceneElementExt::verified(object(
            30,
            2,
            "toilet",
            [6.0, 2.0],
            0.9,
        )));
        let scene = Scene::decode(1, 1, &els);
        let mut r = req(Kind::SelectCandidate, "toilet");
        let f = |id, x, y| VlmCandidate {
            id,
            kind: candidate_kind::FRONTIER,
            x_m: x,
            y_m: y,
            ..VlmCandidate::default()
        };
        r.candidates = vec![f(0, 5.5, 2.5), f(1, 2.0, 7.0)];
        assert_eq!(
            ask(&query(Kind::SelectCandidate, scene.clone(), r.clone())).choice,
            0,
            "the frontier into the bathroom-like room"
        );
        r.candidates.push(VlmCandidate {
            id: 2,
            kind: candidate_kind::TARGET,
            ref_id: 30,
            x_m: 6.0,
            y_m: 2.0,
            ..VlmCandidate::default()
        });
        assert_eq!(ask(&query(Kind::SelectCandidate, scene, r)).choice, 2);
    }

    /// Room 3 (kitchen-like) with a toilet seen `count` times.
    fn toilet_in_the_kitchen(count: u32) -> Scene {
        let mut toilet = object(20, 3, "toilet", [3.0, 7.0], 0.5);
        toilet.count = count;
        Scene::decode(1, 1, &[two_rooms(), vec![toilet]].concat())
    }

    #[test]
    fn a_target_label_seen_once_does_not_make_its_room_the_next_one() {
        let d = ask(&query(
            Kind::NextRoom,
            toilet_in_the_kitchen(1),
            req(Kind::NextRoom, "toilet"),
        ));
        assert_eq!(d.choice, 2, "one frame's label is not a sighting: {d:?}");
        let d = ask(&query(
            Kind::NextRoom,
            toilet_in_the_kitchen(3),
            req(Kind::NextRoom, "toilet"),
        ));
        assert_eq!(d.choice, 3, "a buffered sighting is: {d:?}");
        assert!(d.reason.contains("already seen there"), "{}", d.reason);
        let mut contested = toilet_in_the_kitchen(3);
        contested.objects.last_mut().unwrap().contested = true;
        let d = ask(&query(
            Kind::NextRoom,
            contested,
            req(Kind::NextRoom, "toilet"),
        ));
        assert_eq!(d.choice, 2, "a contested label is not a sighting: {d:?}");
    }

    #[test]
    fn a_frontier_is_scored_by_its_room_type_not_by_a_target_seen_in_that_room() {
        // Both frontiers 2.5 m from the robot at (2, 2): one at the kitchen's edge, where a
        // toilet was seen (the ranker does not hold it as a hypothesis), one into the
        // bathroom-like room.
        let f = |id, x, y| VlmCandidate {
            id,
            kind: candidate_kind::FRONTIER,
            x_m: x,
            y_m: y,
            distance_m: 2.5,
            ..VlmCandidate::default()
        };
        let mut r = req(Kind::SelectCandidate, "toilet");
        r.candidates = vec![f(0, 2.0, 4.5), f(1, 4.5, 2.0)];
        let text = answer_text(
            reasoner(),
            &PriorConfig::default(),
            &query(Kind::SelectCandidate, toilet_in_the_kitchen(3), r.clone()),
        )
        .unwrap();
        assert!(!text.contains("already seen there"), "{text}");
        let d = ask(&query(Kind::SelectCandidate, toilet_in_the_kitchen(3), r));
        assert_eq!(d.choice, 1, "the frontier into the bathroom-like room");
    }

    #[test]
    fn frontiers_of_rooms_that_do_not_suit_the_target_are_told_apart_by_distance() {
        // A toilet; one frontier at the kitchen's edge (room 3), one at the explored
        // bedroom's (room 1), both straight ahead: neither room suits a toilet, so the nearer
        // one is the better bet, whichever it is.
        let f = |id, x, y, d| frontier(id, x, y, d, 0);
        let pick = |cfg: &PriorConfig, candidates: Vec<VlmCandidate>| {
            let mut r = req(Kind::SelectCandidate, "toilet");
            r.candidates = candidates;
            let scene = Scene::decode(1, 1, &two_rooms());
            ask_with(cfg, &query(Kind::SelectCandidate, scene, r)).choice
        };
        let kitchen_bedroom = |dk: f32, db: f32| vec![f(0, 2.0, 6.5, dk), f(1, 1.0, 3.5, db)];
        let cfg = PriorConfig::default();
        assert_eq!(
            pick(&cfg, kitchen_bedroom(2.0, 2.5)),
            0,
            "the kitchen's is nearer"
        );
        assert_eq!(
            pick(&cfg, kitchen_bedroom(2.5, 2.0)),
            1,
            "the bedroom's is nearer"
        );
        // Worth only their rooms, one of the two wins at either distance.
        let bare = PriorConfig {
            frontier_opening_share: 0.0,
            ..PriorConfig::default()
        };
        assert_eq!(
            pick(&bare, kitchen_bedroom(2.0, 2.5)),
            pick(&bare, kitchen_bedroom(2.5, 2.0))
        );
        // A frontier into the bathroom-like room (room 2) still beats a nearer one.
        assert_eq!(
            pick(&cfg, vec![f(0, 2.0, 6.5, 1.0), f(1, 5.5, 2.5, 4.0)]),
            1
        );
        // An enclosed pocket in the kitchen leads nowhere else: the kitchen's farther frontier,
        // which may open onto another room, wins over it ...
        let inner = |mut c: VlmCandidate| {
            c.flags = candidate_flag::INNER_FRONTIER;
            c
        };
        let kitchen_pocket = vec![inner(f(0, 2.0, 6.5, 1.0)), f(1, 2.2, 6.8, 3.0)];
        assert_eq!(pick(&cfg, kitchen_pocket), 1);
        let unflagged = vec![f(0, 2.0, 6.5, 1.0), f(1, 2.2, 6.8, 3.0)];
        assert_eq!(pick(&cfg, unflagged), 0, "unmarked, the nearer one");
        // ... while a pocket of the bathroom-like room keeps that room's worth.
        let bathroom_pocket = vec![inner(f(0, 5.5, 2.5, 1.5)), f(1, 2.2, 6.8, 1.5)];
        assert_eq!(pick(&cfg, bathroom_pocket), 0);
    }

    /// A frontier option straight ahead of the robot, `d` metres away by path.
    fn frontier(id: u32, x: f32, y: f32, d: f32, flags: u32) -> VlmCandidate {
        VlmCandidate {
            id,
            kind: candidate_kind::FRONTIER,
            flags,
            x_m: x,
            y_m: y,
            distance_m: d,
            geometry: [0.2, 0.0, 1.0],
            ..VlmCandidate::default()
        }
    }

    #[test]
    fn a_hallway_frontier_opens_onto_rooms_not_seen_yet() {
        // A bathtub; a corridor (room 4, a hallway by its shape) runs east of the bedroom, its open
        // end 2 m away; 1 m away a frontier at the kitchen's edge (room 3) may open onto another
        // room.
        let mut elements = two_rooms();
        elements.push(ipc_types::SceneElement {
            confidence: 0.9,
            ..room(
                4,
                "hallway",
                scene_flag::HAS_FRONTIER | scene_flag::TRUE_FRONTIER,
                [7.0, 0.0],
                [17.0, 2.0],
            )
        });
        elements.push(object(16, 4, "picture", [9.0, 1.9], 0.8));
        let ask_pick = |cfg: &PriorConfig| {
            let mut r = req(Kind::SelectCandidate, "bathtub");
            r.candidates = vec![
                frontier(0, 16.5, 1.0, 2.0, 0),
                frontier(1, 2.0, 7.5, 1.0, 0),
            ];
            let scene = Scene::decode(1, 1, &elements);
            ask_with(cfg, &query(Kind::SelectCandidate, scene, r))
        };
        let d = ask_pick(&PriorConfig::default());
        assert_eq!(d.choice, 0, "{d:?}");
        assert!(
            d.reason.contains("opens onto a room not seen yet"),
            "{}",
            d.reason
        );
        // Worth the kitchen's quarter of the unknown, the corridor loses to the nearer frontier.
        let closed = PriorConfig {
            hallway_frontiers_open: false,
            ..PriorConfig::default()
        };
        let d = ask_pick(&closed);
        assert_eq!(d.choice, 1, "{d:?}");
        // As a room to explore next, the corridor is worth the rooms it leads to as well.
        let next = |cfg: &PriorConfig, target: &str| {
            let scene = Scene::decode(1, 1, &elements);
            ask_with(
                cfg,
                &query(Kind::NextRoom, scene, req(Kind::NextRoom, target)),
            )
        };
        let on = next(&PriorConfig::default(), "bed");
        assert_eq!(on.choice, 4, "{on:?}");
        assert!(
            on.reason
                .contains("leading on to rooms not seen yet, score 0.111"),
            "{}",
            on.reason
        );
        let off = next(&closed, "bed");
        assert!(
            off.reason
                .contains("hallway (p=0.90) from 1 objects, score 0.039"),
            "{}",
            off.reason
        );
        // ... but not above a room that suits the target.
        assert_eq!(next(&PriorConfig::default(), "oven").choice, 3);
    }

    #[test]
    fn a_pocket_is_worth_the_share_of_its_room_it_hides() {
        // A pocket behind the kitchen's stove (room 3, 16 m² seen) 2 m away, or behind the
        // bathroom's sink (room 2, 9 m²); 4 m away a frontier opens onto space no room is
        // known in.
        let f = |id, x, y, d, flags, m2| VlmCandidate {
            unknown_m2: m2,
            ..frontier(id, x, y, d, flags)
        };
        let ask_pick = |cfg: &PriorConfig, target: &str, at: [f32; 2], pocket_m2: f32| {
            let mut r = req(Kind::SelectCandidate, target);
            r.candidates = vec![
                f(
                    0,
                    at[0],
                    at[1],
                    2.0,
                    candidate_flag::INNER_FRONTIER,
                    pocket_m2,
                ),
                f(1, 12.0, 12.0, 4.0, 0, 0.0),
            ];
            let scene = Scene::decode(1, 1, &two_rooms());
            ask_with(cfg, &query(Kind::SelectCandidate, scene, r))
        };
        let cfg = PriorConfig::default();
        let kitchen = [2.0, 6.5];
        // A chair may be in a kitchen, but the rest of it was seen without one: 0.8 m² behind
        // the stove is a poor bet against new space ...
        let d = ask_pick(&cfg, "chair", kitchen, 0.8);
        assert_eq!(d.choice, 1, "{d:?}");
        // ... which it was not while a pocket was worth its whole room.
        let whole = PriorConfig {
            pockets_by_area: false,
            ..PriorConfig::default()
        };
        assert_eq!(ask_pick(&whole, "chair", kitchen, 0.8).choice, 0);
        for unmeasured in [0.0, -1.0, f32::NAN] {
            let d = ask_pick(&cfg, "chair", kitchen, unmeasured);
            assert_eq!(d.choice, 0, "{unmeasured}: {d:?}");
            assert!(!d.reason.contains("m²"), "{}", d.reason);
        }
        // A bathroom without a visible toilet hides it somewhere: Bayes' rule keeps even a
        // small pocket of it the better bet.
        let d = ask_pick(&cfg, "toilet", [5.5, 2.5], 0.5);
        assert_eq!(d.choice, 0, "{d:?}");
        assert!(
            d.reason.contains("0.5 m²") && d.reason.contains("5 % of its floor"),
            "{}",
            d.reason
        );
        // Bad values are not measurements.
        let inner = candidate_flag::INNER_FRONTIER;
        assert_eq!(f(0, 5.5, 2.5, 2.0, inner, f32::NAN).pocket_m2(), None);
        assert_eq!(f(0, 5.5, 2.5, 2.0, inner, 0.5).pocket_m2(), Some(0.5));
        assert_eq!(f(0, 5.5, 2.5, 2.0, 0, 0.5).pocket_m2(), None, "not inner");
        assert_eq!(pocket_share(1.0, 0.0), None);
        assert_eq!(pocket_share(1.0, f32::NAN), None);
        assert!((pocket_share(1.0, 9.0).unwrap() - 0.1).abs() < 1e-9);
    }

    #[test]
    fn the_goal_being_driven_and_its_direction_are_kept_over_a_slightly_better_option() {
        // A toilet; the robot at (2, 2), no room known yet: every frontier is equally
        // promising (west at 5 m, east at 7 m, east-north-east at 7 m, far east at 10 m). The
        // heading term is the same for all.
        let f = frontier;
        let pick_in = |els: &[ipc_types::SceneElement], cfg: &PriorConfig, candidates| {
            let mut r = req(Kind::SelectCandidate, "toilet");
            r.candidates = candidates;
            let scene = Scene::decode(1, 1, els);
            ask_with(cfg, &query(Kind::SelectCandidate, scene, r)).choice
        };
        let pick = |cfg: &PriorConfig, candidates| pick_in(&[], cfg, candidates);
        const CUR: u32 = candidate_flag::CURRENT_GOAL;
        let cfg = PriorConfig::default();
        let west_east = |east_flags| vec![f(0, -3.0, 2.0, 5.0, 0), f(1, 9.0, 2.0, 7.0, east_flags)];
        assert_eq!(pick(&cfg, west_east(0)), 0, "afresh, the nearer");
        assert_eq!(pick(&cfg, west_east(CUR)), 1, "the course is kept");
        let fresh = PriorConfig {
            course_bonus: 0.0,
            ..PriorConfig::default()
        };
        assert_eq!(pick(&fresh, west_east(CUR)), 0, "no bonus: afresh");
        // The bonus spreads over the course's direction: the option 7° off it wins over the
        // farther current goal and the nearer option behind.
        let spread = |far_flags| {
            vec![
                f(0, -3.0, 2.0, 5.0, 0),
                f(1, 9.0, 2.9, 7.0, 0),
                f(2, 12.0, 2.0, 10.0, far_flags),
            ]
        };
        assert_eq!(pick(&cfg, spread(0)), 0);
        assert_eq!(pick(&cfg, spread(CUR)), 1);
        let mut r = req(Kind::SelectCandidate, "toilet");
        r.candidates = spread(CUR);
        let text = answer_text(
            reasoner(),
            &cfg,
            &query(Kind::SelectCandidate, Scene::decode(1, 1, &[]), r),
        )
        .unwrap();
        assert!(text.contains("10.0 m, on course 1.00"), "{text}");
        assert!(!text.contains("5.0 m, on course"), "{text}");
        // A clearly better option still wins: in the two rooms, the frontier into the
        // bathroom-like room over the kitchen's nearer one being driven.
        assert_eq!(
            pick_in(
                &two_rooms(),
                &cfg,
                vec![f(0, 2.0, 6.5, 1.0, CUR), f(1, 5.5, 2.5, 4.0, 0)]
            ),
            1
        );
    }

    #[test]
    fn early_stop_switches_only_to_a_more_promising_room() {
        let mut els = two_rooms();
        els[0].flags = scene_flag::CURRENT | scene_flag::INNER_FRONTIER;
        let scene = Scene::decode(1, 1, &els);
        let mut r = req(Kind::EarlyStop, "toilet");
        r.subject_id = 2;
        assert_eq!(
            ask(&query(Kind::EarlyStop, scene.clone(), r.clone())).choice,
            1
        );
        r.target = "bed".into();
        r.subject_id = 3;
        assert_eq!(
            ask(&query(Kind::EarlyStop, scene, r)).choice,
            0,
            "the bed room beats a kitchen"
        );
    }

    #[test]
    fn pixel_goals_are_unsupported() {
        let q = query(Kind::PixelGoal, Scene::default(), req(Kind::PixelGoal, "x"));
        assert!(matches!(
            answer_text(reasoner(), &PriorConfig::default(), &q),
            Err(BackendError::Unsupported { .. })
        ));
    }

    #[test]
    fn answers_are_identical_for_identical_queries() {
        let scene = Scene::decode(1, 1, &two_rooms());
        let q = query(Kind::NextRoom, scene, req(Kind::NextRoom, "toilet"));
        let a = answer_text(reasoner(), &PriorConfig::default(), &q).unwrap();
        let b = answer_text(reasoner(), &PriorConfig::default(), &q).unwrap();
        assert_eq!(a, b);
    }

    struct SceneElementExt;
    impl SceneElementExt {
        fn verified(mut e: ipc_types::SceneElement) -> ipc_types::SceneElement {
            e.flags |= scene_flag::VERIFIED;
            e
        }
    }
}
