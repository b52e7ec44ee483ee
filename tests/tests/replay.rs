//! `seeker replay`: a recording of a short closed-loop episode, replayed into a fresh pipeline of
//! real processes, drives the mapper and the ranker to decisions, the same decisions on every
//! replay under the lock-step clock; damaged and unreplayable recordings get a clear answer.

use std::time::Duration;

mod harness;

use harness::TestRun;

/// The sensing half of the short episodes: simulator, ingest and mapper.
const SENSING: &str = r#"
[services.sim]
role = "sim"
settings = { world = "generated:1", robot = "wheeled", speed = 2.0, max_episode_s = 8.0 }

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]
settings = { robot = "wheeled" }

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]
"#;

/// The driving half: planner and recorder.
const DRIVING: &str = r#"
[services.local_planner]
role = "local_planner"
after = ["candidate_ranker"]

[services.recorder]
role = "recorder"
after = ["local_planner"]
settings = { name = "episode" }
"#;

/// A short episode: simulator, ingest, mapper, a geometric ranker (no VLM), planner, recorder.
fn episode() -> String {
    format!(
        "{SENSING}
[services.candidate_ranker]
role = \"candidate_ranker\"
after = [\"bev_mapper\"]
settings = {{ policy = \"nearest_frontier\" }}
{DRIVING}"
    )
}

/// Replays `file` twice through `services` under the lock-step clock into `out/1` and `out/2`,
/// and checks that both took the same, non-empty sequence of decisions, stamps included (each
/// decision at the same run-clock instant). Returns the replay's output.
fn replay_twice_in_lockstep(
    t: &TestRun,
    file: &std::path::Path,
    services: &str,
    out: &str,
) -> String {
    let args = [
        "--services",
        services,
        "--speed",
        "0",
        "--lockstep",
        "--repeat",
        "2",
        "--out",
        out,
    ];
    let (code, text) = t.replay(file, &args);
    assert_eq!(code, 0, "{text}");
    assert!(text.contains("2 replays took the same"), "{text}");
    let read = |n: u32| {
        seeker_recorder::replay::read_decisions(&t.dir.join(format!("{out}/{n}/decisions.jsonl")))
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let (a, b) = (read(1), read(2));
    assert!(!a.is_empty(), "{text}");
    assert_eq!(a, b, "{text}");
    text
}

/// The number after `key=` in the replay's summary line.
fn logged(text: &str, key: &str) -> Option<u64> {
    let line = text
        .lines()
        .rev()
        .find(|l| l.contains("recording replayed"))?;
    let at = line.find(&format!("{key}="))? + key.len() + 1;
    line[at..]
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()
}

#[test]
fn a_recorded_episode_replays_into_a_fresh_pipeline_that_decides_again() {
    let t = TestRun::new("itreplay");
    t.pipeline("max_duration_s = 40.0\nclock = \"sim\"", &episode());
    let mut run = t.run(&[]);
    assert_eq!(run.exit_code(Duration::from_secs(90)), 0, "{}", t.log());
    let file = t.dir.join("out/recordings/episode.mcap");
    let info = seeker_recorder::read::validate(&file).unwrap_or_else(|e| panic!("{e}"));
    let recorded: u64 = info
        .channels
        .iter()
        .filter(|c| {
            c.topic.starts_with("replay/")
                // The planner runs in the replay, so its recorded status is not published.
                && c.topic != "replay/mission/status"
        })
        .map(|c| c.messages)
        .sum();
    for topic in [
        "replay/sensor/depth",
        "replay/sensor/scan",
        "replay/sensor/odom",
    ] {
        let c = info.channels.iter().find(|c| c.topic == topic);
        assert!(
            c.is_some_and(|c| c.messages > 0),
            "{topic}: {:?}",
            info.channels
        );
    }
    t.assert_nothing_left();

    let (code, text) = t.replay(
        &file,
        &[
            "--services",
            "bev_mapper,candidate_ranker,local_planner",
            "--speed",
            "4",
            "--out",
            "replayed",
        ],
    );
    assert_eq!(code, 0, "{text}");
    // Every replay record went out, none was damaged.
    assert_eq!(logged(&text, "published"), Some(recorded), "{text}");
    assert_eq!(logged(&text, "damaged"), Some(0), "{text}");
    // The replayed map produced frontiers and the ranker decided on them.
    let decisions =
        seeker_recorder::replay::read_decisions(&t.dir.join("replayed/decisions.jsonl"))
            .unwrap_or_else(|e| panic!("{e}"));
    assert!(!decisions.is_empty(), "no decisions: {text}");
    assert!(decisions.iter().all(|d| d.policy == "nearest_frontier"));
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(t.dir.join("replayed/report.json")).expect("report"),
    )
    .expect("report is JSON");
    assert_eq!(report["run"]["exit_code"], 0, "{report}");
    t.assert_nothing_left();

    // Under the lock-step clock two replays take the very same decisions.
    let text = replay_twice_in_lockstep(
        &t,
        &file,
        "bev_mapper,candidate_ranker,local_planner",
        "lockstep",
    );
    assert_eq!(logged(&text, "step_timeouts"), Some(0), "{text}");
    t.assert_nothing_left();

    // A service that stops acknowledging (here: one that hangs in a callback) is no longer
    // waited for; the others are stepped to the end.
    t.pipeline(
        "max_duration_s = 60.0\nclock = \"sim\"",
        &format!(
            "{}\n[services.stuck]\nrole = \"fixture.hang_after_init\"\nsettings = {{ hang_after_ms = 1000 }}\nrestart = {{ policy = \"never\" }}\n",
            episode()
        ),
    );
    let (code, text) = t.replay(
        &file,
        &[
            "--services",
            "bev_mapper,candidate_ranker,stuck",
            "--speed",
            "0",
            "--lockstep",
            "--out",
            "stuck",
        ],
    );
    assert_eq!(code, 0, "{text}");
    // Without the planner its recorded status is published too: every replay record.
    let all: u64 = info
        .channels
        .iter()
        .filter(|c| c.topic.starts_with("replay/"))
        .map(|c| c.messages)
        .sum();
    assert_eq!(logged(&text, "published"), Some(all), "{text}");
    assert!(
        logged(&text, "step_timeouts").is_some_and(|n| n >= 1),
        "{text}"
    );
    assert!(text.contains("not waited for"), "{text}");
    t.assert_nothing_left();

    // A recording cut mid-file (a crash without recovery) replays up to the cut.
    let bytes = std::fs::read(&file).expect("read recording");
    let cut = t.dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).expect("write cut file");
    let (code, text) = t.replay(
        &cut,
        &["--services", "bev_mapper", "--speed", "0", "--out", "cut"],
    );
    assert_eq!(code, 0, "{text}");
    let published = logged(&text, "published").expect("summary line");
    assert!(
        published > 0 && published < recorded,
        "{published} of {recorded}: {text}"
    );
    assert!(text.contains("replaying what can be read"), "{text}");
    t.assert_nothing_left();
}

#[test]
fn files_that_cannot_be_replayed_are_refused_with_the_reason() {
    let t = TestRun::new("itreplaybad");
    t.pipeline("max_duration_s = 20.0", "");
    let junk = t.dir.join("junk.mcap");
    std::fs::write(&junk, b"definitely not an mcap file").expect("write");
    let (code, text) = t.replay(&junk, &[]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("not an MCAP file"), "{text}");

    // A valid recording without replay channels: refused before any process starts.
    let rec_dir = t.dir.join("rec");
    let services = format!(
        r#"
[services.talker]
role = "fixture.talker"
settings = {{ topic = "t/data", payload_bytes = 64, rate_hz = 50.0 }}

[services.recorder]
role = "recorder"
after = ["talker"]
settings = {{ out_dir = "{}", name = "plain", topics = ["sys/heartbeat"], replay_topics = [] }}
"#,
        rec_dir.display()
    );
    t.pipeline("max_duration_s = 2.0", &services);
    let mut run = t.run(&[]);
    assert_eq!(run.exit_code(Duration::from_secs(30)), 0, "{}", t.log());
    let plain = rec_dir.join("plain.mcap");
    t.pipeline(
        "max_duration_s = 20.0",
        "[services.idle]\nrole = \"fixture.listener\"\nsettings = { topic = \"t/none\" }\n",
    );
    let (code, text) = t.replay(&plain, &[]);
    assert_eq!(code, 2, "{text}");
    assert!(text.contains("no replay channels"), "{text}");
    t.assert_nothing_left();
}

/// [`episode`] with the VLM choosing the candidates (IntentNav) through the embedded prior and
/// its IntentNav latency model, so that answers come due ticks after they are asked.
fn vlm_episode() -> String {
    format!(
        "{SENSING}
[services.vlm_prefetcher]
role = \"vlm_prefetcher\"
settings = {{ prior = {{ latency = \"intentnav\" }} }}

[services.candidate_ranker]
role = \"candidate_ranker\"
after = [\"bev_mapper\", \"vlm_prefetcher\"]
# Straight to the VLM's choices (no opening sweep): the short episode must ask for candidates.
settings = {{ policy = \"intentnav\", opening_sweep_turns = 0 }}
{DRIVING}"
    )
}

#[test]
fn with_the_vlm_answering_from_the_recording_two_lockstep_replays_decide_alike_stamps_included() {
    let t = TestRun::new("itreplayvlm");
    t.pipeline("max_duration_s = 40.0\nclock = \"sim\"", &vlm_episode());
    let mut run = t.run(&[]);
    assert_eq!(run.exit_code(Duration::from_secs(90)), 0, "{}", t.log());
    // The recording alone, away from the run's answer log: its `vlm/log` channel answers.
    let alone = t.dir.join("alone.mcap");
    std::fs::copy(t.dir.join("out/recordings/episode.mcap"), &alone).expect("copy recording");
    let recorded =
        seeker_vlm_prefetcher::answer_log::read(&alone).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        recorded.iter().any(|r| r.kind == "select_candidate"),
        "no candidate answers recorded: {recorded:?}\n{}",
        t.log()
    );
    t.assert_nothing_left();

    // The VLM's answers land at the same ticks in both replays.
    replay_twice_in_lockstep(
        &t,
        &alone,
        "bev_mapper,vlm_prefetcher,candidate_ranker,local_planner",
        "vlm",
    );
    // The candidates were put to the VLM, which answered from the recording's log (whether
    // an answer fits the replayed query depends on the recorded run, which ran in real time).
    let vlm: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(t.dir.join("vlm/1/vlm.json")).expect("vlm.json of the replay"),
    )
    .expect("vlm.json is JSON");
    assert_eq!(vlm["backend"], "replay", "{vlm:#}");
    assert!(
        vlm["kinds"]["select_candidate"]["calls"].as_u64() >= Some(1),
        "{vlm:#}"
    );
    t.assert_nothing_left();
}
