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
settings = { name = "run", topics = ["sys/heartbeat"] }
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
