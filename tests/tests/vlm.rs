//! vlm_prefetcher as a real process: a requester in the test process sends queries on
//! `vlm/request` against a small scene graph on `graph/scene` and reads `vlm/answer`; with the
//! embedded prior the answers are OK, with a garbage-answering server they are INVALID and the
//! service keeps running.

use std::time::{Duration, Instant};

use ipc_types::{
    Name, SceneElement, SceneGraph, VlmAnswer, VlmCandidate, VlmRequest, answer_status,
    candidate_kind, scene_flag, scene_kind, vlm_kind,
};
use seeker_runtime::{Qos, Runtime, RuntimeOptions, SlicePublisher, Subscriber};
use seeker_vlm_prefetcher::fake_server::{FakeVlm, Reply};
use seeker_vlm_prefetcher::service::{answer_qos, request_qos};

mod harness;

use harness::{TestRun, wait_until};

fn room(id: u32, flags: u32, min: [f32; 2], max: [f32; 2]) -> SceneElement {
    SceneElement {
        kind: scene_kind::ROOM,
        flags,
        id,
        label: Name::new("unknown"),
        center_m: [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0, 0.0],
        min_m: [min[0], min[1], 0.0],
        max_m: [max[0], max[1], 0.0],
        ..SceneElement::default()
    }
}

fn object(id: u32, room: u32, label: &str, at: [f32; 2]) -> SceneElement {
    SceneElement {
        kind: scene_kind::OBJECT,
        id,
        parent: room,
        label: Name::new(label),
        confidence: 0.8,
        center_m: [at[0], at[1], 0.5],
        ..SceneElement::default()
    }
}

/// A bedroom the robot has finished, a bathroom-like room and a kitchen-like room.
fn graph() -> Vec<SceneElement> {
    vec![
        room(
            1,
            scene_flag::EXPLORED | scene_flag::CURRENT,
            [0.0, 0.0],
            [4.0, 4.0],
        ),
        room(2, scene_flag::HAS_FRONTIER, [4.0, 0.0], [7.0, 3.0]),
        room(3, scene_flag::HAS_FRONTIER, [0.0, 4.0], [4.0, 8.0]),
        object(10, 1, "bed", [1.0, 1.0]),
        object(12, 2, "sink", [5.0, 1.0]),
        object(13, 2, "toilet paper", [6.0, 1.0]),
        object(14, 3, "stove", [1.0, 6.0]),
        object(15, 3, "refrigerator", [2.0, 6.0]),
    ]
}

struct Requester {
    _rt: Runtime,
    scene: SlicePublisher<SceneGraph>,
    requests: SlicePublisher<VlmRequest>,
    answers: Subscriber<VlmAnswer>,
}

impl Requester {
    fn new(t: &TestRun) -> Self {
        let rt = Runtime::new(RuntimeOptions::new("requester", t.iso.env.clone())).unwrap();
        Self {
            scene: rt.slice_publisher("graph/scene", Qos::sized(64)).unwrap(),
            requests: rt.slice_publisher("vlm/request", request_qos()).unwrap(),
            answers: rt.subscriber("vlm/answer", answer_qos()).unwrap(),
            _rt: rt,
        }
    }

    fn publish_graph(&mut self) {
        let els = graph();
        let h = SceneGraph {
            revision: 4,
            count: els.len() as u32,
            room_count: 3,
            object_count: 5,
            current_room: 1,
            ..SceneGraph::default()
        };
        self.scene.send_slice(h, &els).unwrap();
    }

    fn ask(&mut self, id: u64, kind: u32, candidates: &[VlmCandidate]) {
        let r = VlmRequest {
            request_id: id,
            kind,
            graph_revision: 4,
            target: Name::new("toilet"),
            current_room: 1,
            robot_x_m: 2.0,
            robot_y_m: 2.0,
            count: candidates.len() as u32,
            deadline_ms: 5000,
            ..VlmRequest::default()
        };
        self.requests.send_slice(r, candidates).unwrap();
    }

    /// The answer to `id`, waiting up to `timeout`.
    fn answer(&mut self, id: u64, timeout: Duration) -> Option<VlmAnswer> {
        let until = Instant::now() + timeout;
        while Instant::now() < until {
            while let Ok(Some(a)) = self.answers.receive() {
                if a.request_id == id {
                    return Some(a);
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        None
    }
}

fn frontiers() -> Vec<VlmCandidate> {
    let f = |id, x, y| VlmCandidate {
        id,
        kind: candidate_kind::FRONTIER,
        ref_id: 100 + id,
        x_m: x,
        y_m: y,
        distance_m: 3.0,
        ..VlmCandidate::default()
    };
    vec![f(0, 5.5, 2.0), f(1, 2.0, 7.0)]
}

fn start(t: &TestRun, settings: &str) -> harness::Seeker {
    start_with_restart(t, settings, "{ policy = \"never\" }")
}

/// [`start`] with the service's `restart` table.
fn start_with_restart(t: &TestRun, settings: &str, restart: &str) -> harness::Seeker {
    t.pipeline(
        "max_duration_s = 60.0",
        &format!("[services.vlm_prefetcher]\nrole = \"vlm_prefetcher\"\nsettings = {settings}\nrestart = {restart}\n"),
    );
    let s = t.run(&[]);
    assert!(
        wait_until(Duration::from_secs(20), || t
            .log()
            .contains("service is up")),
        "{}",
        t.log()
    );
    s
}

#[test]
fn the_prior_backend_answers_candidate_and_next_room_queries_against_the_published_graph() {
    let t = TestRun::new("itvlm");
    let mut run = start(&t, "{ backend = \"prior\" }");
    let mut q = Requester::new(&t);
    // The graph has no history: publish until the service has it (its answer names room 2).
    let mut next_room = None;
    for id in 1..=40u64 {
        q.publish_graph();
        std::thread::sleep(Duration::from_millis(50));
        q.ask(id, vlm_kind::NEXT_ROOM, &[]);
        if let Some(a) = q.answer(id, Duration::from_secs(5))
            && a.status == answer_status::OK
        {
            next_room = Some(a);
            break;
        }
    }
    let a = next_room.unwrap_or_else(|| panic!("no OK next-room answer: {}", t.log()));
    assert_eq!(
        (a.kind, a.choice, a.backend.as_str()),
        (vlm_kind::NEXT_ROOM, 2, "prior"),
        "{a:?}"
    );
    assert!(a.reason.as_str().contains("toilet"), "{}", a.reason);

    q.ask(100, vlm_kind::SELECT_CANDIDATE, &frontiers());
    let a = q
        .answer(100, Duration::from_secs(5))
        .unwrap_or_else(|| panic!("no candidate answer: {}", t.log()));
    assert_eq!(
        (a.status, a.choice),
        (answer_status::OK, 0),
        "the frontier into the bathroom-like room: {a:?}"
    );

    q.ask(101, vlm_kind::PIXEL_GOAL, &[]);
    let a = q.answer(101, Duration::from_secs(5)).unwrap();
    assert_eq!((a.status, a.choice), (answer_status::UNSUPPORTED, -1));

    run.signal(libc::SIGINT);
    assert!(
        run.wait_timeout(Duration::from_secs(20)).is_some(),
        "{}",
        t.log()
    );
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(t.dir.join("out/vlm.json"))
            .unwrap_or_else(|e| panic!("vlm.json: {e}\n{}", t.log())),
    )
    .unwrap();
    assert_eq!(summary["backend"], "prior");
    assert_eq!(summary["kinds"]["select_candidate"]["calls"], 1);
    assert!(summary["kinds"]["next_room"]["answers"]["ok"].as_u64() >= Some(1));
    assert_eq!(summary["kinds"]["pixel_goal"]["answers"]["unsupported"], 1);
    assert_eq!(
        t.report()["vlm"]["backend"],
        "prior",
        "report.json includes the VLM summary"
    );
    // Each query kind's inference time is a profile entry of its own.
    let by_name = &t.report()["services"]["vlm_prefetcher"]["callbacks_by_name"];
    assert_eq!(
        by_name["stage:vlm:select_candidate"]["count"], 1,
        "{by_name:#}"
    );
    assert!(by_name["stage:vlm:next_room"]["count"].as_u64() >= Some(1));
    let log = std::fs::read_to_string(t.dir.join("out/vlm_answers.jsonl")).unwrap();
    assert!(log.lines().count() >= 3, "{log}");
}

#[test]
fn garbage_from_an_openai_server_is_invalid_and_the_service_keeps_answering() {
    let server =
        FakeVlm::start(|_| Reply::Content("As an AI, I like all rooms equally.".into())).unwrap();
    let t = TestRun::new("itvlmg");
    let settings = format!(
        "{{ backend = \"openai\", openai = {{ base_url = \"{}\", model = \"garbage\", api_key_env = \"\", timeout_ms = 2000, retries = 0 }} }}",
        server.base_url()
    );
    let mut run = start(&t, &settings);
    let mut q = Requester::new(&t);
    let mut got = Vec::new();
    for id in 1..=40u64 {
        q.publish_graph();
        std::thread::sleep(Duration::from_millis(50));
        q.ask(id, vlm_kind::SELECT_CANDIDATE, &frontiers());
        if let Some(a) = q.answer(id, Duration::from_secs(5)) {
            got.push(a);
            if got.len() == 2 {
                break;
            }
        }
    }
    assert_eq!(got.len(), 2, "{}", t.log());
    for a in &got {
        assert_eq!(
            (a.status, a.choice, a.backend.as_str()),
            (answer_status::INVALID, -1, "openai:garbage"),
            "{a:?}"
        );
        assert!(
            a.reason.as_str().contains("no <id_k> token"),
            "{}",
            a.reason
        );
    }
    assert!(
        t.pid_of("vlm_prefetcher").is_some(),
        "the service still runs"
    );
    assert!(server.received().len() >= 2);
    run.signal(libc::SIGINT);
    run.wait_timeout(Duration::from_secs(20));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(t.dir.join("out/vlm.json")).unwrap()).unwrap();
    assert_eq!(
        summary["kinds"]["select_candidate"]["answers"]["invalid"],
        2
    );
    assert_eq!(summary["kinds"]["select_candidate"]["fallbacks"], 2);
}

#[test]
fn with_sysnav_latency_a_deadline_gives_timeout_then_busy_and_a_committed_prefetch_arrives_prefetched()
 {
    let t = TestRun::new("itvlmp");
    let mut run = start(
        &t,
        "{ backend = \"prior\", prior = { latency = \"sysnav\", seed = 3 } }",
    );
    let mut q = Requester::new(&t);
    for _ in 0..6 {
        q.publish_graph();
        std::thread::sleep(Duration::from_millis(50));
    }
    // A 100 ms deadline against a ≈ 1.15 s model: TIMEOUT at the deadline, the worker still busy.
    let mut r = VlmRequest {
        request_id: 1,
        kind: vlm_kind::NEXT_ROOM,
        graph_revision: 4,
        target: Name::new("toilet"),
        deadline_ms: 100,
        ..VlmRequest::default()
    };
    let sent = Instant::now();
    q.requests.send_slice(r, &[]).unwrap();
    let a = q
        .answer(1, Duration::from_secs(5))
        .unwrap_or_else(|| panic!("{}", t.log()));
    assert_eq!(a.status, answer_status::TIMEOUT, "{a:?}");
    assert!(
        sent.elapsed() < Duration::from_millis(900),
        "published at the deadline: {:?}",
        sent.elapsed()
    );
    r.request_id = 2;
    q.requests.send_slice(r, &[]).unwrap();
    assert_eq!(
        q.answer(2, Duration::from_secs(5)).map(|a| a.status),
        Some(answer_status::BUSY)
    );

    // A prefetch is held back; its commit releases it as soon as it is ready.
    let cands = frontiers();
    let mut p = VlmRequest {
        request_id: 10,
        kind: vlm_kind::SELECT_CANDIDATE,
        flags: ipc_types::vlm_flag::PREFETCH,
        graph_revision: 4,
        target: Name::new("toilet"),
        count: 2,
        ..VlmRequest::default()
    };
    q.requests.send_slice(p, &cands).unwrap();
    assert!(
        q.answer(10, Duration::from_millis(200)).is_none(),
        "a prefetch answer is held"
    );
    p.flags = ipc_types::vlm_flag::COMMIT;
    q.requests.send_slice(p, &cands).unwrap();
    let a = q
        .answer(10, Duration::from_secs(10))
        .unwrap_or_else(|| panic!("{}", t.log()));
    assert_eq!(
        (a.status, a.choice, a.prefetched),
        (answer_status::OK, 0, 1),
        "{a:?}"
    );
    assert!(a.latency_ms < 5000.0, "{a:?}");
    run.signal(libc::SIGINT);
    run.wait_timeout(Duration::from_secs(20));
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(t.dir.join("out/vlm.json")).unwrap()).unwrap();
    assert_eq!(summary["scheduling"]["prefetch_hits"], 1);
    assert_eq!(summary["scheduling"]["timeouts"], 1);
    assert_eq!(summary["scheduling"]["busy"], 1);
}

#[test]
fn a_repeated_query_is_served_from_the_cache_and_the_cache_survives_a_kill() {
    let server = FakeVlm::start(|_| Reply::Content("<id_1>".into())).unwrap();
    let t = TestRun::new("itvlmc");
    let ckpt = t.dir.join("vlm_cache.json");
    let settings = format!(
        "{{ backend = \"openai\", openai = {{ base_url = \"{}\", model = \"m\", api_key_env = \"\", timeout_ms = 2000, retries = 0 }}, cache = {{ checkpoint_path = \"{}\", checkpoint_period_s = 0.2 }} }}",
        server.base_url(),
        ckpt.display()
    );
    let mut run = start_with_restart(
        &t,
        &settings,
        "{ policy = \"on-failure\", backoff_ms = 100, max_restarts = 3, window_s = 60.0 }",
    );
    let mut q = Requester::new(&t);
    // Publish the graph until the service holds it, then ask once: one server call.
    for _ in 0..10 {
        q.publish_graph();
        std::thread::sleep(Duration::from_millis(50));
    }
    q.ask(1, vlm_kind::SELECT_CANDIDATE, &frontiers());
    let a = q.answer(1, Duration::from_secs(5)).expect("an answer");
    assert_eq!((a.status, a.choice), (answer_status::OK, 1), "{a:?}");
    let calls = server.received().len();
    assert_eq!(calls, 1);
    // The same query again: from the cache, no call.
    q.ask(2, vlm_kind::SELECT_CANDIDATE, &frontiers());
    let a = q.answer(2, Duration::from_secs(5)).expect("an answer");
    assert_eq!((a.status, a.choice), (answer_status::OK, 1), "{a:?}");
    assert_eq!(
        server.received().len(),
        calls,
        "the repeat reached the server"
    );

    // Kill it once the checkpoint holds the answer; the restarted service restores it.
    assert!(
        wait_until(Duration::from_secs(5), || ckpt.exists()),
        "no cache checkpoint: {}",
        t.log()
    );
    let old = t.pid_of("vlm_prefetcher").expect("vlm_prefetcher runs");
    // SAFETY: signalling a pid has no memory preconditions.
    unsafe { libc::kill(old, libc::SIGKILL) };
    assert!(
        wait_until(Duration::from_secs(20), || t
            .log()
            .contains("answer cache restored")),
        "{}",
        t.log()
    );
    assert!(t.pid_of("vlm_prefetcher").is_some_and(|p| p != old));
    std::thread::sleep(Duration::from_millis(300));
    for _ in 0..10 {
        q.publish_graph();
        std::thread::sleep(Duration::from_millis(50));
    }
    q.ask(3, vlm_kind::SELECT_CANDIDATE, &frontiers());
    let a = q
        .answer(3, Duration::from_secs(5))
        .expect("an answer after the restart");
    assert_eq!((a.status, a.choice), (answer_status::OK, 1), "{a:?}");
    assert_eq!(
        server.received().len(),
        calls,
        "the restarted service asked the server again: {}",
        t.log()
    );
    run.signal(libc::SIGINT);
    assert!(
        run.wait_timeout(Duration::from_secs(20)).is_some(),
        "{}",
        t.log()
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(t.dir.join("out/vlm.json")).unwrap()).unwrap();
    let cache = &summary["inputs"]["cache"];
    assert!(cache["restored"].as_u64() >= Some(1), "{summary:#}");
    assert!(cache["hits"].as_u64() >= Some(1), "{summary:#}");
}

/// A pipeline of vlm_prefetcher with `settings` and a recorder of its answers.
fn start_recorded(t: &TestRun, settings: &str) -> harness::Seeker {
    t.pipeline(
        "max_duration_s = 60.0",
        &format!(
            "[services.vlm_prefetcher]\nrole = \"vlm_prefetcher\"\nsettings = {settings}\nrestart = {{ policy = \"never\" }}\n\
             [services.recorder]\nrole = \"recorder\"\nafter = [\"vlm_prefetcher\"]\n\
             settings = {{ name = \"vlm\", topics = [\"vlm/answer\", \"vlm/log\"], replay_topics = [] }}\n"
        ),
    );
    let s = t.run(&[]);
    assert!(
        wait_until(Duration::from_secs(20), || t
            .log()
            .matches("service is up")
            .count()
            >= 2),
        "{}",
        t.log()
    );
    s
}

/// Two candidate queries that differ (two and three frontiers); their answers.
fn ask_two(q: &mut Requester, first_id: u64) -> Vec<VlmAnswer> {
    for _ in 0..10 {
        q.publish_graph();
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut three = frontiers();
    three.push(VlmCandidate {
        id: 2,
        ref_id: 102,
        x_m: 4.0,
        ..three[0]
    });
    [frontiers(), three]
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let id = first_id + i as u64;
            q.ask(id, vlm_kind::SELECT_CANDIDATE, c);
            q.answer(id, Duration::from_secs(5)).expect("an answer")
        })
        .collect()
}

#[test]
fn a_recording_alone_carries_the_answers_the_replay_backend_gives_back_and_never_the_key() {
    use seeker_vlm_prefetcher::answer_log;
    // The server names the last offered candidate: <id_1> of two, <id_2> of three.
    let server = FakeVlm::start(|r| {
        Reply::Content(
            if r.body.contains("<id_2>") {
                "<id_2>"
            } else {
                "<id_1>"
            }
            .into(),
        )
    })
    .unwrap();
    let t = TestRun::new("itvlmr");
    // The services inherit the key from this process's environment, as from a robot's.
    const KEY_VAR: &str = "SEEKER_TEST_ITVLMR_KEY";
    const KEY: &str = "sk-itvlmr-5d0c93aa71";
    // SAFETY: no other test reads or writes this variable.
    unsafe { std::env::set_var(KEY_VAR, KEY) };
    let mut run = start_recorded(
        &t,
        &format!(
            "{{ backend = \"openai\", openai = {{ base_url = \"{}\", model = \"m\", api_key_env = \"{KEY_VAR}\", timeout_ms = 2000, retries = 0 }} }}",
            server.base_url()
        ),
    );
    let mut q = Requester::new(&t);
    let live = ask_two(&mut q, 1);
    assert_eq!(
        live.iter()
            .map(|a| (a.status, a.choice))
            .collect::<Vec<_>>(),
        [(answer_status::OK, 1), (answer_status::OK, 2)],
        "{live:?}"
    );
    std::thread::sleep(Duration::from_millis(300));
    run.signal(libc::SIGINT);
    assert!(
        run.wait_timeout(Duration::from_secs(20)).is_some(),
        "{}",
        t.log()
    );
    drop(q);
    let mcap = t.dir.join("out/recordings/vlm.mcap");
    let from_mcap = answer_log::read(&mcap).unwrap_or_else(|e| panic!("{e}\n{}", t.log()));
    let from_file = answer_log::read(&t.dir.join("out/vlm_answers.jsonl")).unwrap();
    assert_eq!(from_mcap.len(), 2, "{from_mcap:?}");
    assert_eq!(
        from_mcap, from_file,
        "the recording holds the log, record for record"
    );
    // The key went to the server, and nowhere else: not into the logs, the answer log, the
    // summaries or any recorded message (read decompressed).
    assert!(server.received().iter().all(|r| {
        r.headers
            .iter()
            .any(|h| h.eq_ignore_ascii_case(&format!("authorization: Bearer {KEY}")))
    }));
    assert!(!t.log().contains(KEY), "key in the logs");
    for f in ["out/vlm_answers.jsonl", "out/vlm.json", "out/report.json"] {
        let text = std::fs::read_to_string(t.dir.join(f)).unwrap_or_default();
        assert!(!text.contains(KEY), "key in {f}");
    }
    let mut recorded = 0;
    seeker_recorder::read::for_each_message(&mcap, &[], |topic, _, data| {
        recorded += 1;
        assert!(
            !String::from_utf8_lossy(data).contains(KEY),
            "key recorded on {topic}"
        );
    })
    .unwrap();
    assert!(recorded >= 4, "{recorded} messages recorded");
    t.assert_nothing_left();

    // A fresh service replays from the recording alone: same answers, no server call.
    let calls = server.received().len();
    let replay = t.dir.join("replay.mcap");
    std::fs::rename(&mcap, &replay).unwrap();
    std::fs::remove_dir_all(t.dir.join("out")).unwrap();
    let mut run = start(
        &t,
        &format!(
            "{{ backend = \"replay\", replay = {{ log = \"{}\" }} }}",
            replay.display()
        ),
    );
    let mut q = Requester::new(&t);
    let replayed = ask_two(&mut q, 11);
    assert_eq!(
        replayed
            .iter()
            .map(|a| (a.status, a.choice, a.backend.as_str().to_owned()))
            .collect::<Vec<_>>(),
        [
            (answer_status::OK, 1, "replay".to_owned()),
            (answer_status::OK, 2, "replay".to_owned())
        ],
        "{replayed:?}"
    );
    assert_eq!(server.received().len(), calls);
    run.signal(libc::SIGINT);
    assert!(
        run.wait_timeout(Duration::from_secs(20)).is_some(),
        "{}",
        t.log()
    );
}
