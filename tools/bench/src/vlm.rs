//! `seeker bench vlm`: the VLM layer's own costs and the latency it leaves to the robot.
//!
//! - Query build for a 20-room scene graph (200 objects, 40 viewpoints) with 32 candidates: the
//!   STRIVE JSON scene, the §C.6 prompt and the OpenAI request body, (a) text only (what the
//!   prior backend gets), (b) with the BEV crop and 32 birth views already encoded (steady state:
//!   each frame is encoded once, on first use), (c) with all 33 images encoded in the measured
//!   build (worst case: every birth view new).
//! - Answer time of the prior backend per kind, without a latency model.
//! - A simulated decision loop under the SysNav latency model (log-normal, mean 1,154 ms, p95
//!   2,032 ms), driven through the real [`Scheduler`]. Model: the robot drives at 0.27 m/s to
//!   waypoints 1–5 m away (uniform); the next decision is due 0.5 m before the waypoint or 5 s
//!   after the last one, whichever is first. A prefetching requester sends the next query as
//!   soon as it has a decision and commits it when the decision is due; with probability 0.1
//!   the world changed enough (a new room, a target candidate) that it discards the prefetch
//!   and asks afresh. It waits for the VLM when the answer is not there when the decision is
//!   due. The same loop without prefetching (ask when due) is the baseline.

use std::sync::Arc;
use std::time::Instant;

use ipc_types::{
    Name, SceneElement, VlmCandidate, answer_status, candidate_kind, edge_kind, scene_flag,
    scene_kind, vlm_flag,
};
use seeker_sim::rng::Rng;
use seeker_vlm_prefetcher::backend::openai::{OpenAiBackend, OpenAiConfig};
use seeker_vlm_prefetcher::backend::prior::{PriorConfig, Reasoner, answer_text};
use seeker_vlm_prefetcher::images::{EGO_SIDE_PX, FrameRing, Image};
use seeker_vlm_prefetcher::latency::{LatencyModel, LatencySampler};
use seeker_vlm_prefetcher::prompt::{self, ImageSources};
use seeker_vlm_prefetcher::query::{self, Kind, Query, Request};
use seeker_vlm_prefetcher::scene::Scene;
use seeker_vlm_prefetcher::scheduler::{Action, Answer, Scheduler, SchedulerConfig};

use crate::report::{BenchReport, BenchResult, Ratio};

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct Options {
    /// Measured builds / answers per series.
    pub iterations: usize,
    /// Simulated decisions.
    pub decisions: usize,
}

const ROOMS: u32 = 20;
/// Share of prefetches the requester discards because the world changed (see the module docs).
pub const DISCARD_SHARE: f64 = 0.1;
const CANDIDATES: u32 = 32;

/// A 20-room graph: rooms on a 5×4 grid of 5 m cells, 10 objects and 2 viewpoints per room.
pub fn synthetic_scene() -> Scene {
    let labels = [
        "bed",
        "chair",
        "table",
        "sink",
        "toilet",
        "sofa",
        "tv",
        "lamp",
        "cabinet",
        "plant",
        "stove",
        "refrigerator",
        "desk",
        "shelf",
    ];
    let mut rng = Rng::new(7);
    let mut els = Vec::new();
    let mut edges = Vec::new();
    for r in 0..ROOMS {
        let (x0, y0) = ((r % 5) as f32 * 5.0, (r / 5) as f32 * 5.0);
        els.push(SceneElement {
            kind: scene_kind::ROOM,
            id: r + 1,
            flags: if r < 6 {
                scene_flag::EXPLORED | scene_flag::VISITED
            } else {
                scene_flag::HAS_FRONTIER
            },
            label: Name::new("unknown"),
            center_m: [x0 + 2.5, y0 + 2.5, 0.0],
            min_m: [x0, y0, 0.0],
            max_m: [x0 + 5.0, y0 + 5.0, 0.0],
            area_m2: 25.0,
            ..SceneElement::default()
        });
        for v in 0..2 {
            let id = 1000 + r * 2 + v;
            els.push(SceneElement {
                kind: scene_kind::VIEWPOINT,
                id,
                parent: r + 1,
                flags: if r < 6 { scene_flag::VISITED } else { 0 },
                center_m: [x0 + 1.5 + 2.0 * v as f32, y0 + 2.5, 0.0],
                ..SceneElement::default()
            });
            for o in 0..5 {
                edges.push(SceneElement {
                    kind: scene_kind::EDGE,
                    id,
                    parent: 100 + r * 10 + v * 5 + o,
                    edge_kind: edge_kind::VIEWPOINT_OBJECT,
                    ..SceneElement::default()
                });
            }
        }
        for o in 0..10 {
            let (x, y) = (
                x0 + rng.range_f64(0.3, 4.7) as f32,
                y0 + rng.range_f64(0.3, 4.7) as f32,
            );
            els.push(SceneElement {
                kind: scene_kind::OBJECT,
                id: 100 + r * 10 + o,
                parent: r + 1,
                label: Name::new(labels[rng.range_usize(0, labels.len() - 1)]),
                confidence: rng.range_f64(0.3, 0.95) as f32,
                count: 3,
                center_m: [x, y, 0.5],
                min_m: [x - 0.3, y - 0.3, 0.0],
                max_m: [x + 0.3, y + 0.3, 1.0],
                ..SceneElement::default()
            });
        }
    }
    els.extend(edges);
    Scene::decode(1, 1, &els)
}

fn candidates() -> Vec<VlmCandidate> {
    (0..CANDIDATES)
        .map(|k| {
            let a = k as f32 / CANDIDATES as f32 * std::f32::consts::TAU;
            VlmCandidate {
                id: k,
                kind: if k == CANDIDATES - 1 {
                    candidate_kind::TARGET
                } else {
                    candidate_kind::FRONTIER
                },
                ref_id: if k == CANDIDATES - 1 { 104 } else { k },
                x_m: 10.0 + 6.0 * a.cos(),
                y_m: 10.0 + 6.0 * a.sin(),
                geometry: [0.6, a.sin(), a.cos()],
                distance_m: 6.0,
                birth_frame_seq: k as u64 + 1,
                ..VlmCandidate::default()
            }
        })
        .collect()
}

/// A camera-like frame: flat regions with a little texture, like the simulator's renders.
fn frame(seq: u64, w: u32, h: u32, side: u32) -> Image {
    let mut data = vec![0u8; (w * h * 3) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = ((y * w + x) * 3) as usize;
            let region = ((x / 80 + y / 60 + seq as u32) % 5) as u8;
            data[i] = 40 * region + (x % 7) as u8;
            data[i + 1] = 200 - 30 * region;
            data[i + 2] = (y % 11) as u8 * 9;
        }
    }
    Image::from_strided(seq, w, h, w * 3, &data, side).expect("valid geometry")
}

fn request(kind: Kind) -> Request {
    Request {
        request_id: 1,
        kind_wire: kind.wire(),
        target: "toilet".into(),
        instruction: "find the toilet".into(),
        // An object for verification, a newly found room for early stop.
        subject_id: if kind == Kind::EarlyStop { 10 } else { 104 },
        current_room: 1,
        robot_x_m: 10.0,
        robot_y_m: 10.0,
        elapsed_s: 120.0,
        candidates: candidates(),
        ..Request::default()
    }
}

fn build(
    kind: Kind,
    scene: &Arc<Scene>,
    images: ImageSources<'_>,
    body: Option<&OpenAiBackend>,
) -> usize {
    let r = request(kind);
    let options = query::Options::of(&r, scene);
    let p = prompt::build(kind, scene, &r, &options, 300.0, images);
    let n = p.user.len() + p.images.iter().map(|i| i.data_uri().len()).sum::<usize>();
    let q = Query {
        kind,
        request: r,
        scene: scene.clone(),
        options,
        prompt: p,
        max_time_s: 300.0,
    };
    match body {
        Some(b) => b.body(&q).to_string().len(),
        None => n,
    }
}

/// Runs the benchmark.
pub fn run(opts: &Options) -> BenchReport {
    let n = opts.iterations.max(1);
    let scene = Arc::new(synthetic_scene());
    let openai = OpenAiBackend::new(OpenAiConfig {
        api_key_env: String::new(),
        ..OpenAiConfig::default()
    });
    let mut results = Vec::new();
    let mut notes = Vec::new();
    let time = |f: &mut dyn FnMut() -> usize| -> (Vec<u64>, usize) {
        let mut out = Vec::with_capacity(n);
        let mut size = 0;
        for _ in 0..n {
            let t = Instant::now();
            size = std::hint::black_box(f());
            out.push(t.elapsed().as_nanos() as u64);
        }
        (out, size)
    };

    let (s, size) = time(&mut || {
        build(
            Kind::SelectCandidate,
            &scene,
            ImageSources::default(),
            Some(&openai),
        )
    });
    results.push(BenchResult::from_ns(
        "build select_candidate, text only (32 candidates)",
        "ms",
        &s,
    ));
    notes.push(format!(
        "select_candidate body without images: {size} bytes"
    ));
    let (s, size) = time(&mut || {
        build(
            Kind::NextRoom,
            &scene,
            ImageSources::default(),
            Some(&openai),
        )
    });
    results.push(BenchResult::from_ns(
        "build next_room, 20-room JSON scene",
        "ms",
        &s,
    ));
    notes.push(format!("next_room body: {size} bytes"));

    let bev = Arc::new(frame(0, 448, 448, u32::MAX));
    let mut ring = FrameRing::new(64);
    for seq in 1..=CANDIDATES as u64 {
        ring.push(frame(seq, 640, 480, EGO_SIDE_PX));
    }
    let warm_images = ImageSources {
        bev: Some(&bev),
        frames: Some(&ring),
    };
    let _ = build(Kind::SelectCandidate, &scene, warm_images, Some(&openai));
    let (s, size) = time(&mut || build(Kind::SelectCandidate, &scene, warm_images, Some(&openai)));
    let warm = BenchResult::from_ns(
        "build select_candidate + BEV + 32 birth views, images cached",
        "ms",
        &s,
    );
    notes.push(format!(
        "select_candidate body with 33 images: {size} bytes"
    ));
    let warm_p50 = warm.p50;
    results.push(warm);
    let cold_n = n.min(50);
    let mut cold = Vec::with_capacity(cold_n);
    for _ in 0..cold_n {
        let bev = Arc::new(frame(0, 448, 448, u32::MAX));
        let mut ring = FrameRing::new(64);
        for seq in 1..=CANDIDATES as u64 {
            ring.push(frame(seq, 640, 480, EGO_SIDE_PX));
        }
        let t = Instant::now();
        std::hint::black_box(build(
            Kind::SelectCandidate,
            &scene,
            ImageSources {
                bev: Some(&bev),
                frames: Some(&ring),
            },
            Some(&openai),
        ));
        cold.push(t.elapsed().as_nanos() as u64);
    }
    let cold = BenchResult::from_ns(
        "build select_candidate + BEV + 32 birth views, all 33 encoded",
        "ms",
        &cold,
    );
    let one_png = {
        let img = frame(99, 640, 480, EGO_SIDE_PX);
        let t = Instant::now();
        std::hint::black_box(img.data_uri());
        t.elapsed().as_nanos() as u64
    };
    notes.push(format!(
        "one 224x168 birth view to a PNG data URI: {:.3} ms",
        one_png as f64 / 1e6
    ));
    let cold_p50 = cold.p50;
    results.push(cold);

    let reasoner = Reasoner::builtin();
    let cfg = PriorConfig::default();
    for kind in [
        Kind::NextRoom,
        Kind::SelectCandidate,
        Kind::VerifyTarget,
        Kind::EarlyStop,
    ] {
        let r = request(kind);
        let options = query::Options::of(&r, &scene);
        let q = Query {
            kind,
            request: r,
            scene: scene.clone(),
            options,
            prompt: Default::default(),
            max_time_s: 300.0,
        };
        let (s, _) = time(&mut || {
            answer_text(&reasoner, &cfg, &q)
                .map(|t| t.len())
                .unwrap_or(0)
        });
        results.push(BenchResult::from_ns(
            &format!("prior answer {}", kind.name()),
            "ms",
            &s,
        ));
    }

    let (with, without) = decision_loop(opts.decisions.max(1), DISCARD_SHARE);
    let (no_discards, _) = decision_loop(opts.decisions.max(1), 0.0);
    let wait_with = BenchResult::from_ns(
        "sysnav model: robot wait per decision, prefetching",
        "ms",
        &with,
    );
    let wait_without = BenchResult::from_ns(
        "sysnav model: robot wait per decision, asking when due",
        "ms",
        &without,
    );
    let share =
        |v: &[u64]| v.iter().filter(|w| **w > 100_000_000).count() as f64 / v.len() as f64 * 100.0;
    let ratios = vec![
        Ratio {
            name: "decisions waiting > 100 ms, prefetching (%)".into(),
            value: share(&with),
        },
        Ratio {
            name: "decisions waiting > 100 ms, prefetching, no discards (%)".into(),
            value: share(&no_discards),
        },
        Ratio {
            name: "decisions waiting > 100 ms, asking when due (%)".into(),
            value: share(&without),
        },
        Ratio {
            name: "query build with images cached, p50 ms (target <= 5)".into(),
            value: warm_p50,
        },
        Ratio {
            name: "query build encoding all 33 images, p50 ms".into(),
            value: cold_p50,
        },
    ];
    results.push(wait_with);
    results.push(wait_without);
    notes.push(format!(
        "{} simulated decisions; model in `seeker_bench::vlm` docs",
        opts.decisions
    ));
    let mut ratios = ratios;
    ratios.extend(text_matching(n, &reasoner, &mut results, &mut notes));
    BenchReport {
        bench: "vlm".into(),
        results,
        ratios,
        notes,
    }
}

/// Open-vocabulary names no table category spells: trigram matching against, with the `minilm`
/// feature and a model in `SEEKER_MINILM_DIR`, MiniLM embeddings (one text, and a whole match
/// with the name not yet memoised) side by side.
fn text_matching(
    n: usize,
    reasoner: &Reasoner,
    results: &mut Vec<BenchResult>,
    notes: &mut Vec<String>,
) -> Vec<Ratio> {
    #[cfg_attr(not(feature = "minilm"), allow(unused_mut))]
    let mut ratios = Vec::new();
    let trigram = reasoner.matcher();
    let names = |i: usize| format!("espresso machine number {i}");
    let mut samples = Vec::with_capacity(n);
    for i in 0..n {
        let name = names(i);
        let t = Instant::now();
        std::hint::black_box(trigram.find(&name));
        samples.push(t.elapsed().as_nanos() as u64);
    }
    let trigram_p50 = BenchResult::from_ns("open-vocabulary match, trigram", "ms", &samples);
    #[cfg(feature = "minilm")]
    {
        use seeker_vlm_prefetcher::minilm::{MiniLm, model_dir};
        let loaded = model_dir("")
            .map_err(|e| e.to_string())
            .and_then(|d| MiniLm::load(&d).map_err(|e| e.to_string()));
        match loaded {
            Ok(model) => {
                let model = Arc::new(model);
                let mut one = Vec::with_capacity(n);
                for i in 0..n {
                    let name = names(i);
                    let t = Instant::now();
                    std::hint::black_box(model.embed_batch(&[&name]).ok());
                    one.push(t.elapsed().as_nanos() as u64);
                }
                let t = Instant::now();
                let cats: Vec<String> = seeker_sim::world::stats::Stats::builtin()
                    .categories
                    .iter()
                    .map(|c| c.category.clone())
                    .collect();
                let m = seeker_vlm_prefetcher::text_match::Matcher::new(&cats)
                    .with_embedder(model, 0.55)
                    .expect("the model embeds the table");
                notes.push(format!(
                    "MiniLM: {} table categories embedded at start in {:.0} ms",
                    cats.len(),
                    t.elapsed().as_secs_f64() * 1e3
                ));
                let mut whole = Vec::with_capacity(n);
                for i in 0..n {
                    let name = names(n + i);
                    let t = Instant::now();
                    std::hint::black_box(m.find(&name));
                    whole.push(t.elapsed().as_nanos() as u64);
                }
                let one = BenchResult::from_ns("MiniLM embedding, one text", "ms", &one);
                let whole = BenchResult::from_ns("open-vocabulary match, MiniLM", "ms", &whole);
                ratios.push(Ratio {
                    name: "MiniLM one text p50 ms (≈ 8 expected on a CPU)".into(),
                    value: one.p50,
                });
                ratios.push(Ratio {
                    name: "open-vocabulary match MiniLM / trigram, p50".into(),
                    value: whole.p50 / trigram_p50.p50.max(1e-9),
                });
                results.push(one);
                results.push(whole);
            }
            Err(e) => notes.push(format!("MiniLM not measured: {e}")),
        }
    }
    #[cfg(not(feature = "minilm"))]
    notes.push("MiniLM not measured: built without the `minilm` feature".into());
    results.push(trigram_p50);
    ratios
}

/// The decision loop of the module docs, discarding `p_discard` of the prefetches; returns the robot's wait per decision (ns), with and
/// without prefetching.
pub fn decision_loop(decisions: usize, p_discard: f64) -> (Vec<u64>, Vec<u64>) {
    const SPEED_MPS: f64 = 0.27;
    const TRIGGER_M: f64 = 0.5;
    const TIMER_S: f64 = 5.0;
    const MS: u64 = 1_000_000;
    let mut world = Rng::new(11);
    let mut lat = LatencySampler::new(LatencyModel::Sysnav, 5);
    let mut sched = Scheduler::new(SchedulerConfig {
        default_deadline_ms: 60_000,
        prefetch_deadline_ms: 60_000,
        ..SchedulerConfig::default()
    });
    let kind = Kind::SelectCandidate;
    let mk = |id: u64, flags: u32| Request {
        request_id: id,
        kind_wire: kind.wire(),
        flags,
        ..Request::default()
    };
    let ok = |id: u64| Answer {
        request_id: id,
        kind: kind.wire(),
        status: answer_status::OK,
        ..Answer::default()
    };
    let published = |a: Vec<Action>| {
        a.into_iter().find_map(|a| match a {
            Action::Publish(a) if a.status == answer_status::OK => Some(a),
            _ => None,
        })
    };
    let interval = |rng: &mut Rng| {
        let d = rng.range_f64(1.0, 5.0);
        (((d - TRIGGER_M) / SPEED_MPS).min(TIMER_S) * 1e9) as u64
    };
    let mut with = Vec::with_capacity(decisions);
    let mut now: u64 = 0;
    for id in 1..=decisions as u64 {
        // The prefetch for the next decision leaves as soon as this one is made.
        sched.on_request(&mk(id, vlm_flag::PREFETCH), now, 1);
        let ready = now + (lat.sample_ms(32) * MS as f64) as u64;
        let due = now + interval(&mut world);
        let wait = if world.chance(p_discard) {
            // The world changed: drop the prefetch (its result is discarded) and ask afresh.
            sched.on_request(&mk(id, vlm_flag::DISCARD), due, 1);
            sched.on_result(kind, ok(id), ready, 1);
            let fresh = id + 1_000_000_000;
            let start = due.max(ready);
            sched.on_request(&mk(fresh, 0), start, 1);
            let fresh_ready = start + (lat.sample_ms(32) * MS as f64) as u64;
            published(sched.on_result(kind, ok(fresh), fresh_ready, 1)).expect("fresh answer");
            fresh_ready - due
        } else if ready <= due {
            sched.on_result(kind, ok(id), ready, 1);
            let a = published(sched.on_request(&mk(id, vlm_flag::COMMIT), due, 1))
                .expect("held answer");
            (a.latency_ms as f64 * 1e6) as u64
        } else {
            sched.on_request(&mk(id, vlm_flag::COMMIT), due, 1);
            let a = published(sched.on_result(kind, ok(id), ready, 1)).expect("committed answer");
            (a.latency_ms as f64 * 1e6) as u64
        };
        with.push(wait.max(1));
        now = due + wait;
    }
    let mut lat = LatencySampler::new(LatencyModel::Sysnav, 5);
    let without = (0..decisions)
        .map(|_| (lat.sample_ms(32) * MS as f64) as u64)
        .collect();
    (with, without)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_synthetic_scene_has_twenty_rooms_and_the_loop_measures_every_decision() {
        let s = synthetic_scene();
        assert_eq!(
            (s.rooms.len(), s.objects.len(), s.viewpoints.len()),
            (20, 200, 40)
        );
        let (with, without) = decision_loop(300, DISCARD_SHARE);
        assert_eq!((with.len(), without.len()), (300, 300));
        let share = |v: &[u64]| v.iter().filter(|w| **w > 100_000_000).count();
        assert!(
            share(&with) < share(&without) / 2,
            "prefetching hides most of the latency"
        );
    }
}
