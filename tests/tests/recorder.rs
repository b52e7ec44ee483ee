//! The recorder as a real process: a `kill -9` mid-run leaves a `.part` that `seeker mcap recover`
//! turns into a valid, indexed recording missing at most the last second.

use std::process::Command;
use std::time::Duration;

mod harness;

use harness::{SEEKER, TestRun, wait_until};

#[test]
fn a_recorder_killed_mid_run_leaves_a_part_that_recovers_into_an_indexed_file_losing_at_most_a_second()
 {
    let t = TestRun::new("itrec");
    let rec_dir = t.dir.join("rec");
    let services = format!(
        r#"
[services.talker]
role = "fixture.talker"
settings = {{ topic = "t/data", payload_bytes = 64, rate_hz = 50.0 }}

[services.recorder]
role = "recorder"
after = ["talker"]
settings = {{ out_dir = "{}", name = "crash", topics = ["sys/heartbeat", "sys/profile"], flush_period_ms = 200 }}
restart = {{ policy = "never" }}
"#,
        rec_dir.display()
    );
    t.pipeline("max_duration_s = 60.0", &services);
    let mut run = t.run(&[]);
    let part = rec_dir.join("crash.mcap.part");
    assert!(
        wait_until(Duration::from_secs(30), || t.pid_of("recorder").is_some()
            && part.exists()),
        "the recorder did not start: {}",
        t.log()
    );
    // Record a few seconds of heartbeats (every service, every 100 ms) and profiles.
    std::thread::sleep(Duration::from_millis(2500));
    let pid = t.pid_of("recorder").expect("recorder alive");
    let killed_at_ns = seeker_runtime::clock::wall_now_ns();
    // SAFETY: signalling a pid has no memory preconditions.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    assert!(wait_until(Duration::from_secs(10), || t
        .pid_of("recorder")
        .is_none()));
    run.signal(libc::SIGINT);
    run.wait_timeout(Duration::from_secs(30));
    assert!(part.exists(), "a killed recorder leaves its .part");
    assert!(
        seeker_recorder::read::validate(&part).is_err(),
        "the .part has no summary and no end magic"
    );

    let out = Command::new(SEEKER)
        .args(["mcap", "recover", part.to_str().expect("utf-8 path")])
        .output()
        .expect("run seeker mcap recover");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("recovered"), "{stdout}");
    let file = rec_dir.join("crash.mcap");
    assert!(
        !part.exists(),
        "the .part is replaced by the recovered file"
    );

    let info = seeker_recorder::read::validate(&file).expect("the recovered file is valid");
    assert!(info.from_summary, "the recovered file has a summary");
    assert!(info.chunks >= 1, "the recovered file is chunked");
    let buf = std::fs::read(&file).expect("read the recovered file");
    let summary = mcap::Summary::read(&buf)
        .expect("summary parses")
        .expect("summary present");
    assert!(!summary.chunk_indexes.is_empty(), "chunk indexes present");
    let mut heartbeats = 0u64;
    let mut last_ns = 0u64;
    for m in mcap::MessageStream::new(&buf).expect("stream") {
        let m = m.expect("every recovered message reads");
        if m.channel.topic == "sys/heartbeat" {
            heartbeats += 1;
            last_ns = last_ns.max(m.log_time);
        }
    }
    // Two services (talker, recorder) at 10 Hz for ≥ 2.5 s.
    assert!(heartbeats >= 20, "only {heartbeats} heartbeats recovered");
    let lost_ns = killed_at_ns.saturating_sub(last_ns);
    assert!(
        lost_ns <= 1_000_000_000,
        "the recovered recording ends {} ms before the kill",
        lost_ns / 1_000_000
    );

    // The reference Python reader opens the recovered file too, and counts match.
    if let Some(counts) = python_counts(&file) {
        assert_eq!(counts.get("sys/heartbeat"), Some(&heartbeats), "{counts:?}");
    }

    let info_out = Command::new(SEEKER)
        .args(["mcap", "info", file.to_str().expect("utf-8 path")])
        .output()
        .expect("run seeker mcap info");
    let listing = String::from_utf8_lossy(&info_out.stdout);
    assert!(info_out.status.success(), "{listing}");
    assert!(
        listing.contains("sys/heartbeat") && listing.contains("seeker.Heartbeat"),
        "{listing}"
    );
}

#[test]
fn a_run_with_an_out_directory_ends_with_a_finished_recording_inside_it() {
    let t = TestRun::new("itrec2");
    let services = r#"
[services.talker]
role = "fixture.talker"
settings = { topic = "t/data", payload_bytes = 64, rate_hz = 50.0 }

[services.recorder]
role = "recorder"
after = ["talker"]
settings = { name = "run", topics = ["sys/heartbeat"], replay_topics = [] }
"#;
    t.pipeline("max_duration_s = 3.0", services);
    let mut run = t.run(&[]);
    assert_eq!(run.exit_code(Duration::from_secs(60)), 0, "{}", t.log());
    let dir = t.dir.join("out/recordings");
    let file = dir.join("run.mcap");
    assert!(
        !dir.join("run.mcap.part").exists(),
        "a cooperative stop renames the .part"
    );
    let info =
        seeker_recorder::read::validate(&file).unwrap_or_else(|e| panic!("{e}\n{}", t.log()));
    assert!(info.from_summary);
    assert_eq!(info.channels.len(), 1);
    assert!(info.messages >= 10, "{} heartbeats", info.messages);
    t.assert_nothing_left();
}

#[test]
fn a_recorded_run_profiles_into_a_report_plots_and_a_perfetto_trace() {
    let t = TestRun::new("itprof");
    let services = r#"
[services.talker]
role = "fixture.talker"
settings = { topic = "t/data", payload_bytes = 64, rate_hz = 50.0 }

[services.recorder]
role = "recorder"
after = ["talker"]
settings = { name = "run", topics = ["sys/profile", "sys/trace"] }
"#;
    t.pipeline("max_duration_s = 3.0", services);
    let mut run = t.run(&[]);
    assert_eq!(run.exit_code(Duration::from_secs(60)), 0, "{}", t.log());
    let file = t.dir.join("out/recordings/run.mcap");
    let out = t.dir.join("profile");
    let o = std::process::Command::new(SEEKER)
        .arg("profile")
        .arg(&file)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("seeker profile runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let md = std::fs::read_to_string(out.join("profile.md")).unwrap();
    assert!(
        md.contains("## talker") && md.contains("## recorder"),
        "{md}"
    );
    // The talker's publish timer ran about 50 times a second for ~2 s; its spans are counted.
    let trace: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("trace.json")).unwrap()).unwrap();
    let events = trace["traceEvents"].as_array().unwrap();
    let talker_runs = events
        .iter()
        .filter(|e| e["ph"] == "X" && e["cat"] == "talker")
        .count();
    assert!(talker_runs >= 40, "{talker_runs} talker spans");
    assert!(
        events
            .iter()
            .filter(|e| e["ph"] == "X")
            .all(|e| e["dur"].as_f64().unwrap() >= 0.0 && e["ts"].as_f64().unwrap() >= 0.0)
    );
    for png in ["latency.png", "cpu.png", "timeline.png"] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{png}");
    }
    t.assert_nothing_left();
}

#[test]
fn profiling_a_file_that_is_not_a_recording_fails_with_the_reason() {
    let dir = std::env::temp_dir().join(format!("seeker-prof-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, b"\x89MCAP0\r\n garbage that is not a record").unwrap();
    let text = dir.join("notes.mcap");
    std::fs::write(&text, b"hello").unwrap();
    for f in [&bad, &text] {
        let o = std::process::Command::new(SEEKER)
            .arg("profile")
            .arg(f)
            .arg("--out")
            .arg(dir.join("out"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(
            err.contains("seeker profile:") && !err.contains("panicked"),
            "{err}"
        );
    }
    // A valid MCAP without profiles (another tool's file) is refused as such.
    let shared = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/mcap/mcap_crate_testdata/compressed.mcap");
    if shared.exists() {
        let o = std::process::Command::new(SEEKER)
            .arg("profile")
            .arg(&shared)
            .arg("--out")
            .arg(dir.join("out2"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("no sys/profile"), "{err}");
    } else {
        eprintln!("skipping the foreign-file case: ../shared/data is absent");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Decodes every message of `file` with the Python `mcap` reader and `mcap-protobuf-support`
/// (`tests/python/read_mcap.py`) and returns the messages per topic; `None`, with a message, where
/// no Python with both packages is available (`.ci/run` installs them in a venv and sets
/// `SEEKER_PYTHON`).
fn python_counts(file: &std::path::Path) -> Option<std::collections::BTreeMap<String, u64>> {
    let python = std::env::var("SEEKER_PYTHON").unwrap_or_else(|_| "python3".into());
    let probe = Command::new(&python)
        .args(["-c", "import mcap, mcap_protobuf"])
        .output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!(
            "skipping the Python MCAP check: {python} with the mcap and mcap-protobuf-support \
             packages is unavailable (set SEEKER_PYTHON)"
        );
        return None;
    }
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("python/read_mcap.py");
    let out = Command::new(&python)
        .arg(script)
        .arg(file)
        .output()
        .expect("run the Python reader");
    assert!(
        out.status.success(),
        "the Python MCAP reader refused {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("the reader prints JSON");
    Some(
        v["counts"]
            .as_object()
            .expect("counts")
            .iter()
            .map(|(k, n)| (k.clone(), n.as_u64().expect("count")))
            .collect(),
    )
}

#[test]
fn a_recording_of_the_sensor_pipeline_decodes_in_the_python_reader_with_matching_counts() {
    let t = TestRun::new("itrecpy");
    let services = r#"
[services.sim]
role = "sim"
settings = { world = "generated:1", robot = "wheeled", speed = 1.0, max_episode_s = 3.0 }

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]
settings = { robot = "wheeled" }

[services.recorder]
role = "recorder"
after = ["sensor_ingest"]
settings = { name = "py" }
"#;
    t.pipeline("max_duration_s = 30.0\nclock = \"sim\"", services);
    let mut run = t.run(&[]);
    assert_eq!(run.exit_code(Duration::from_secs(60)), 0, "{}", t.log());
    let file = t.dir.join("out/recordings/py.mcap");
    let info = seeker_recorder::read::validate(&file).unwrap_or_else(|e| panic!("{e}"));
    let Some(counts) = python_counts(&file) else {
        return;
    };
    for c in &info.channels {
        // Channels without messages (topics nobody publishes in this pipeline) count zero.
        let python = counts.get(&c.topic).copied().unwrap_or(0);
        assert_eq!(python, c.messages, "{}: {counts:?}", c.topic);
    }
    // Foxglove protobuf channels (images, scans, transforms, poses) were among them.
    for topic in [
        "sensor/depth",
        "sensor/rgb",
        "sensor/scan",
        "sensor/odom",
        "sim/truth_pose",
    ] {
        assert!(
            counts.get(topic).is_some_and(|&n| n > 0),
            "{topic}: {counts:?}"
        );
    }
    t.assert_nothing_left();
}
