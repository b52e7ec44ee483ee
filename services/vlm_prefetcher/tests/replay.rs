//! The replay backend: a log written from one run's answers replays to the same answer sequence,
//! twice; a query the log has no answer for is a backend error, not a guess.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use ipc_types::{
    Name, SceneElement, VlmCandidate, answer_status, candidate_kind, scene_flag, scene_kind,
};
use seeker_vlm_prefetcher::answer_log::{AnswerLog, Record, read};
use seeker_vlm_prefetcher::backend::prior::{PriorBackend, PriorConfig, Reasoner};
use seeker_vlm_prefetcher::backend::replay::ReplayBackend;
use seeker_vlm_prefetcher::latency::RunClock;
use seeker_vlm_prefetcher::prompt::{self, ImageSources, Prompt};
use seeker_vlm_prefetcher::query::{Kind, Options, Query, Request};
use seeker_vlm_prefetcher::scene::Scene;
use seeker_vlm_prefetcher::scheduler::Answer;
use seeker_vlm_prefetcher::service::answer_of;
use seeker_vlm_prefetcher::worker::run_one;

fn scene() -> Arc<Scene> {
    let room = |id, flags, x: f32| SceneElement {
        kind: scene_kind::ROOM,
        id,
        flags,
        label: Name::new("unknown"),
        center_m: [x, 0.0, 0.0],
        min_m: [x - 2.0, -2.0, 0.0],
        max_m: [x + 2.0, 2.0, 0.0],
        ..SceneElement::default()
    };
    let obj = |id, parent, label: &str, x| SceneElement {
        kind: scene_kind::OBJECT,
        id,
        parent,
        label: Name::new(label),
        confidence: 0.8,
        center_m: [x, 0.0, 0.5],
        ..SceneElement::default()
    };
    Arc::new(Scene::decode(
        1,
        1,
        &[
            room(1, scene_flag::EXPLORED, 0.0),
            room(2, 0, 4.0),
            room(3, 0, 8.0),
            obj(10, 2, "bed", 4.0),
            obj(11, 3, "toilet", 8.0),
            obj(12, 3, "sink", 8.5),
        ],
    ))
}

/// A varied sequence of queries (kinds, targets, subjects).
fn queries() -> Vec<Query> {
    let scene = scene();
    let mut out = Vec::new();
    for (i, (kind, target, subject)) in [
        (Kind::NextRoom, "toilet", 0),
        (Kind::SelectCandidate, "bed", 0),
        (Kind::VerifyTarget, "toilet", 11),
        (Kind::NextRoom, "bed", 0),
        (Kind::EarlyStop, "toilet", 3),
        (Kind::VerifyTarget, "toilet", 12),
        (Kind::PixelGoal, "toilet", 0),
        (Kind::SelectCandidate, "toilet", 0),
    ]
    .into_iter()
    .enumerate()
    {
        let request = Request {
            request_id: i as u64 + 1,
            kind_wire: kind.wire(),
            target: target.into(),
            subject_id: subject,
            current_room: 1,
            candidates: vec![
                VlmCandidate {
                    id: 0,
                    kind: candidate_kind::FRONTIER,
                    x_m: 4.0,
                    ..VlmCandidate::default()
                },
                VlmCandidate {
                    id: 1,
                    kind: candidate_kind::FRONTIER,
                    x_m: 8.0,
                    ..VlmCandidate::default()
                },
            ],
            ..Request::default()
        };
        let options = Options::of(&request, &scene);
        let prompt: Prompt = prompt::build(
            kind,
            &scene,
            &request,
            &options,
            0.0,
            ImageSources::default(),
        );
        out.push(Query {
            kind,
            request,
            scene: scene.clone(),
            options,
            prompt,
            max_time_s: 0.0,
        });
    }
    out
}

fn replay(log: &[Record]) -> Vec<Answer> {
    let mut backends: Vec<ReplayBackend> = Kind::ALL
        .iter()
        .map(|k| ReplayBackend::new(log, *k, true))
        .collect();
    queries()
        .iter()
        .map(|q| answer_of(&run_one(&mut backends[q.kind.index()], q, &RunClock::Wall)))
        .collect()
}

fn essentials(a: &[Answer]) -> Vec<(u64, u32, i32, String)> {
    a.iter()
        .map(|a| (a.request_id, a.status, a.choice, a.reason.clone()))
        .collect()
}

#[test]
fn two_replays_of_one_log_give_the_recorded_answers_in_order() {
    let dir = std::env::temp_dir().join(format!("vlm-replay-{}", std::process::id()));
    let path = dir.join("vlm_answers.jsonl");
    let _ = std::fs::remove_file(&path);
    let reasoner = Arc::new(Reasoner::builtin());
    let stop = Arc::new(AtomicBool::new(false));
    let mut prior: Vec<PriorBackend> = Kind::ALL
        .iter()
        .map(|k| {
            PriorBackend::new(
                reasoner.clone(),
                PriorConfig::default(),
                k.wire() as u64,
                RunClock::Wall,
                stop.clone(),
            )
        })
        .collect();
    let mut log = AnswerLog::open(&path).unwrap();
    let mut original = Vec::new();
    for q in queries() {
        let d = run_one(&mut prior[q.kind.index()], &q, &RunClock::Wall);
        log.append(&Record::of(
            d.kind,
            d.fingerprint,
            d.request_id,
            &d.raw,
            d.run_ms,
        ))
        .unwrap();
        original.push(answer_of(&d));
    }
    drop(log);
    let records = read(&path).unwrap();
    assert_eq!(records.len(), 8);
    let (a, b) = (replay(&records), replay(&records));
    assert_eq!(essentials(&a), essentials(&b));
    let strip = |v: Vec<(u64, u32, i32, String)>| {
        v.into_iter()
            .map(|(i, s, c, _)| (i, s, c))
            .collect::<Vec<_>>()
    };
    let orig = strip(essentials(&original));
    let rep = strip(essentials(&a));
    // The recorded failure (pixel goals on the prior) replays as a failure, the rest exactly.
    for (o, r) in orig.iter().zip(&rep) {
        if o.1 == answer_status::UNSUPPORTED {
            assert_eq!(r.1, answer_status::BACKEND_ERROR);
        } else {
            assert_eq!(o, r);
        }
    }
    assert!(
        a.iter().filter(|x| x.status == answer_status::OK).count() >= 6,
        "{a:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_replay_with_no_answer_left_is_a_backend_error() {
    let q = &queries()[0];
    let mut b = ReplayBackend::new(&[], Kind::NextRoom, true);
    let a = answer_of(&run_one(&mut b, q, &RunClock::Wall));
    assert_eq!(a.status, answer_status::BACKEND_ERROR);
    assert!(a.reason.contains("no answer left"), "{}", a.reason);
}

#[test]
fn with_recorded_latency_an_answer_comes_after_the_recorded_run_time() {
    use std::sync::atomic::{AtomicU64, Ordering};
    let q = &queries()[1];
    let rec = Record::of(
        Kind::SelectCandidate,
        q.request.fingerprint(),
        1,
        &Ok(seeker_vlm_prefetcher::backend::RawAnswer {
            text: "<id_1>".into(),
            prompt_tokens: 0,
            completion_tokens: 0,
        }),
        300.0,
    );
    let t = Arc::new(AtomicU64::new(1_000));
    let clock = RunClock::Shared(t.clone());
    let stop = Arc::new(AtomicBool::new(false));
    let mut b = ReplayBackend::new(std::slice::from_ref(&rec), Kind::SelectCandidate, true)
        .with_recorded_latency(clock.clone(), stop);
    // Run time advances in 50 ms steps beside the call, as the service's clock would.
    let ticker = std::thread::spawn(move || {
        for _ in 0..100 {
            std::thread::sleep(std::time::Duration::from_millis(2));
            t.fetch_add(50_000_000, Ordering::AcqRel);
        }
    });
    let d = run_one(&mut b, q, &clock);
    ticker.join().unwrap();
    assert_eq!(answer_of(&d).choice, 1);
    // Not before the recorded 300 ms of run time (the clock moves in 50 ms steps).
    assert!(
        d.run_ms >= 300.0,
        "answered after {} ms of run time",
        d.run_ms
    );
    // Without it, at once.
    let mut fast = ReplayBackend::new(&[rec], Kind::SelectCandidate, true);
    let d = run_one(&mut fast, q, &RunClock::Shared(Arc::new(AtomicU64::new(5))));
    assert_eq!((answer_of(&d).choice, d.run_ms), (1, 0.0));
}
