//! The OpenAI-compatible backend against a local HTTP server: every query kind, slow answers,
//! timeouts, HTTP errors, truncated and garbage bodies map to the right status, never a panic or
//! a hang; the API key goes only into the Authorization header.

use std::io::Write;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ipc_types::{VlmCandidate, answer_status, candidate_kind};
use seeker_vlm_prefetcher::backend::openai::{OpenAiBackend, OpenAiConfig};
use seeker_vlm_prefetcher::backend::{Backend, BackendError};
use seeker_vlm_prefetcher::fake_server::{FakeVlm, Reply};
use seeker_vlm_prefetcher::images::{FrameRing, Image};
use seeker_vlm_prefetcher::latency::RunClock;
use seeker_vlm_prefetcher::prompt::{self, ImageSources};
use seeker_vlm_prefetcher::query::{Kind, Options, Query, Request};
use seeker_vlm_prefetcher::scene::Scene;
use seeker_vlm_prefetcher::service::answer_of;
use seeker_vlm_prefetcher::worker::run_one;

fn scene() -> Scene {
    use ipc_types::{Name, SceneElement, scene_flag, scene_kind};
    let room = |id, flags| SceneElement {
        kind: scene_kind::ROOM,
        id,
        flags,
        label: Name::new("unknown"),
        max_m: [4.0, 4.0, 0.0],
        ..SceneElement::default()
    };
    let obj = SceneElement {
        kind: scene_kind::OBJECT,
        id: 7,
        parent: 2,
        label: Name::new("toilet"),
        confidence: 0.9,
        ..SceneElement::default()
    };
    Scene::decode(3, 1, &[room(1, scene_flag::EXPLORED), room(2, 0), obj])
}

fn query(kind: Kind, with_images: bool) -> Query {
    let scene = scene();
    let mut ring = FrameRing::new(8);
    ring.push(Image::from_strided(5, 4, 4, 12, &[100; 48], 224).unwrap());
    let request = Request {
        request_id: 11,
        kind_wire: kind.wire(),
        target: "toilet".into(),
        subject_id: 7,
        image_seq: 5,
        candidates: vec![
            VlmCandidate {
                id: 0,
                kind: candidate_kind::FRONTIER,
                birth_frame_seq: 5,
                ..VlmCandidate::default()
            },
            VlmCandidate {
                id: 1,
                kind: candidate_kind::TARGET,
                ref_id: 7,
                ..VlmCandidate::default()
            },
        ],
        ..Request::default()
    };
    let options = Options::of(&request, &scene);
    let images = if with_images {
        ImageSources {
            bev: None,
            frames: Some(&ring),
        }
    } else {
        ImageSources::default()
    };
    let prompt = prompt::build(kind, &scene, &request, &options, 0.0, images);
    Query {
        kind,
        request,
        scene: Arc::new(scene),
        options,
        prompt,
        max_time_s: 0.0,
    }
}

fn config(server: &FakeVlm) -> OpenAiConfig {
    OpenAiConfig {
        base_url: server.base_url(),
        model: "test-model".into(),
        api_key_env: String::new(),
        timeout_ms: 400,
        retries: 1,
        retry_backoff_ms: 10,
        ..OpenAiConfig::default()
    }
}

fn status_of(backend: &mut OpenAiBackend, q: &Query) -> (u32, i32) {
    let d = run_one(backend, q, &RunClock::Wall);
    let a = answer_of(&d);
    (a.status, a.choice)
}

#[test]
fn every_query_kind_gets_a_checked_answer_with_its_structured_output_schema() {
    let server = FakeVlm::start(|r| {
        let body: serde_json::Value = serde_json::from_str(&r.body).unwrap();
        let name = body.pointer("/response_format/json_schema/name").and_then(|v| v.as_str()).unwrap_or("none");
        Reply::Content(match name {
            "next_room" => "{\"steps\": \"s\", \"final_answer\": 2, \"reason\": \"toilet seen\"}".into(),
            "early_stop" => "{\"steps\": \"s\", \"final_answer\": \"switch\", \"reason\": \"r\"}".into(),
            "verify_target" => "{\"steps\": \"s\", \"final_answer\": \"yes\", \"attribute_match\": null, \"relation_match\": null, \"reason\": \"r\"}".into(),
            "select_candidate" => "{\"candidate\": \"<id_1>\"}".into(),
            _ => "500, 999".into(),
        })
    })
    .unwrap();
    let mut b = OpenAiBackend::new(config(&server));
    assert_eq!(b.name(), "openai:test-model");
    for (kind, choice) in [
        (Kind::NextRoom, 2),
        (Kind::EarlyStop, 1),
        (Kind::VerifyTarget, 1),
        (Kind::SelectCandidate, 1),
        (Kind::PixelGoal, 3),
    ] {
        let d = run_one(&mut b, &query(kind, true), &RunClock::Wall);
        let a = answer_of(&d);
        assert_eq!(
            (a.status, a.choice),
            (answer_status::OK, choice),
            "{kind:?}: {a:?}"
        );
        assert_eq!((a.prompt_tokens, a.completion_tokens), (1200, 12));
    }
    let got = server.received();
    assert_eq!(got.len(), 5);
    assert!(got.iter().all(|r| r.path == "/v1/chat/completions"));
    let sel: serde_json::Value = serde_json::from_str(&got[3].body).unwrap();
    assert_eq!(sel["model"], "test-model");
    assert_eq!(
        sel["response_format"]["json_schema"]["schema"]["properties"]["candidate"]["enum"],
        serde_json::json!(["<id_0>", "<id_1>"])
    );
    let parts = sel["messages"][1]["content"].as_array().unwrap();
    assert!(
        parts.iter().any(|p| p["image_url"]["url"]
            .as_str()
            .is_some_and(|u| u.starts_with("data:image/png;base64,"))),
        "the birth view travels as a data URI"
    );
    let px: serde_json::Value = serde_json::from_str(&got[4].body).unwrap();
    assert!(
        px.get("response_format").is_none(),
        "pixel goals are plain text"
    );
}

#[test]
fn bad_model_answers_are_invalid() {
    let replies = Arc::new(Mutex::new(vec![
        "I think room 2.".to_owned(),
        "{\"final_answer\": 1}".to_owned(),
        "{\"final_answer\": 12}".to_owned(),
        String::new(),
        "\u{fffd}\u{fffd}}{".to_owned(),
    ]));
    let r2 = replies.clone();
    let server = FakeVlm::start(move |_| Reply::Content(r2.lock().unwrap().remove(0))).unwrap();
    let mut b = OpenAiBackend::new(config(&server));
    for _ in 0..5 {
        assert_eq!(
            status_of(&mut b, &query(Kind::NextRoom, false)),
            (answer_status::INVALID, -1)
        );
    }
    let server = FakeVlm::start(|_| Reply::Content("<id_0> <id_1>".into())).unwrap();
    let mut b = OpenAiBackend::new(config(&server));
    assert_eq!(
        status_of(&mut b, &query(Kind::SelectCandidate, false)).0,
        answer_status::INVALID
    );
    let server = FakeVlm::start(|_| Reply::Content("1000, 500".into())).unwrap();
    let mut b = OpenAiBackend::new(config(&server));
    assert_eq!(
        status_of(&mut b, &query(Kind::PixelGoal, true)).0,
        answer_status::INVALID
    );
}

#[test]
fn a_slow_answer_within_the_timeout_is_ok_and_one_past_it_times_out_after_the_retry() {
    let server = FakeVlm::start(|_| {
        Reply::Slow(
            Duration::from_millis(150),
            Box::new(Reply::Content("<id_0>".into())),
        )
    })
    .unwrap();
    let mut b = OpenAiBackend::new(config(&server));
    assert_eq!(
        status_of(&mut b, &query(Kind::SelectCandidate, false)),
        (answer_status::OK, 0)
    );

    let server = FakeVlm::start(|_| {
        Reply::Slow(
            Duration::from_millis(1500),
            Box::new(Reply::Content("<id_0>".into())),
        )
    })
    .unwrap();
    let mut b = OpenAiBackend::new(config(&server));
    let started = Instant::now();
    let d = run_one(
        &mut b,
        &query(Kind::SelectCandidate, false),
        &RunClock::Wall,
    );
    assert!(
        matches!(d.raw, Err(BackendError::Timeout(400))),
        "{:?}",
        d.raw
    );
    assert_eq!(answer_of(&d).status, answer_status::TIMEOUT);
    assert!(
        started.elapsed() < Duration::from_millis(1400),
        "two 400 ms attempts: {:?}",
        started.elapsed()
    );
}

#[test]
fn http_errors_truncated_and_garbage_bodies_are_backend_errors_and_5xx_is_retried() {
    for (reply, attempts) in [
        (Reply::Status(500), 2),
        (Reply::Status(503), 2),
        (Reply::Status(429), 2),
        (Reply::Status(404), 1),
        (Reply::Status(401), 1),
        (Reply::Truncated, 1),
        (Reply::Body("<html>bad gateway</html>".into()), 1),
        (Reply::Body("{\"choices\": []}".into()), 1),
        (Reply::Hang, 1),
    ] {
        let r = reply.clone();
        let server = FakeVlm::start(move |_| r.clone()).unwrap();
        let mut b = OpenAiBackend::new(config(&server));
        let d = run_one(&mut b, &query(Kind::NextRoom, false), &RunClock::Wall);
        assert_eq!(
            answer_of(&d).status,
            answer_status::BACKEND_ERROR,
            "{reply:?}: {:?}",
            d.raw
        );
        assert!(
            server.received().len() <= attempts,
            "{reply:?}: {} attempts",
            server.received().len()
        );
        if let Reply::Status(s) = reply {
            assert_eq!(d.raw, Err(BackendError::Http(s)));
            assert_eq!(server.received().len(), attempts, "{reply:?}");
        }
    }
}

#[test]
fn an_unreachable_server_is_a_backend_error() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let cfg = OpenAiConfig {
        base_url: format!("http://127.0.0.1:{port}/v1"),
        retries: 0,
        timeout_ms: 300,
        api_key_env: String::new(),
        ..OpenAiConfig::default()
    };
    let mut b = OpenAiBackend::new(cfg);
    let d = run_one(&mut b, &query(Kind::NextRoom, false), &RunClock::Wall);
    assert_eq!(
        answer_of(&d).status,
        answer_status::BACKEND_ERROR,
        "{:?}",
        d.raw
    );
}

/// Collects every formatted log line.
#[derive(Clone, Default)]
struct Capture(Arc<Mutex<Vec<u8>>>);

impl Write for Capture {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn the_api_key_goes_only_into_the_authorization_header() {
    const VAR: &str = "SEEKER_TEST_VLM_KEY_ONLY_HERE";
    const KEY: &str = "sk-test-3f9a1c77d2";
    // SAFETY: no other test reads or writes this variable.
    unsafe { std::env::set_var(VAR, KEY) };
    let capture = Capture::default();
    let sub = tracing_subscriber::fmt()
        .with_max_level(tracing::Level::TRACE)
        .with_writer({
            let c = capture.clone();
            move || c.clone()
        })
        .finish();
    let mut n = 0;
    let server = FakeVlm::start(move |_| {
        n += 1;
        if n == 1 {
            Reply::Status(500)
        } else {
            Reply::Content("not json".into())
        }
    })
    .unwrap();
    let answers = tracing::subscriber::with_default(sub, || {
        let mut b = OpenAiBackend::new(OpenAiConfig {
            api_key_env: VAR.into(),
            ..config(&server)
        });
        tracing::info!(backend = ?b, "backend built");
        let d = run_one(&mut b, &query(Kind::NextRoom, false), &RunClock::Wall);
        let a = answer_of(&d);
        let record =
            seeker_vlm_prefetcher::answer_log::Record::of(Kind::NextRoom, 1, 1, &d.raw, d.run_ms);
        format!("{a:?} {d:?} {}", serde_json::to_string(&record).unwrap())
    });
    let logs = String::from_utf8(capture.0.lock().unwrap().clone()).unwrap();
    assert!(logs.contains("retrying"), "the retry was logged: {logs}");
    assert!(!logs.contains(KEY), "key in logs: {logs}");
    assert!(!answers.contains(KEY), "key in answers or records");
    let got = server.received();
    assert_eq!(got.len(), 2);
    for r in &got {
        assert!(
            r.headers
                .iter()
                .any(|h| h.eq_ignore_ascii_case(&format!("authorization: Bearer {KEY}"))),
            "{:?}",
            r.headers
        );
        assert!(!r.body.contains(KEY));
    }
}
