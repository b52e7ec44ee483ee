//! The orchestrator supervising real service processes: bring-up, restarts, freezes, shutdown
//! ladder, crash loops, and that a run leaves no process and no shared memory behind.

use std::time::Duration;

mod harness;

use harness::{TestRun, wait_until};

const TALKER: &str = r#"
[services.talker]
role = "fixture.talker"
settings = { topic = "t/data", payload_bytes = 4096, rate_hz = 100.0 }
restart = { policy = "on-failure", backoff_ms = 50, max_restarts = 5, window_s = 30.0 }
"#;

const LISTENER: &str = r#"
[services.listener]
role = "fixture.listener"
after = ["talker"]
settings = { topic = "t/data" }
"#;

#[test]
fn a_pipeline_runs_to_its_end_writes_its_report_and_leaves_nothing_behind() {
    let t = TestRun::new("ita");
    t.pipeline("max_duration_s = 30.0", &format!("{TALKER}{LISTENER}"));
    // The mission end comes from a --set override of a service setting.
    let mut s = t.run(&["--set", "services.listener.settings.end_run_after=50"]);
    assert_eq!(s.exit_code(Duration::from_secs(30)), 0, "{}", t.log());
    let r = t.report();
    assert_eq!(r["run"]["outcome"], "completed");
    assert!(
        r["run"]["reason"]
            .as_str()
            .unwrap()
            .contains("listener ended the run")
    );
    for name in ["talker", "listener"] {
        let svc = &r["services"][name];
        assert_eq!(svc["restarts"], 0, "{name}");
        assert_eq!(svc["exit_status"], "exit 0", "{name}");
        assert!(svc["cpu_s"].as_f64().unwrap() > 0.0, "{name}");
        assert!(svc["max_rss_mb"].as_f64().unwrap() > 1.0, "{name}");
        assert!(svc["latency_ms"]["p50"].as_f64().is_some(), "{name}");
        assert!(
            svc["latency_ms"]["p99"].as_f64().unwrap()
                >= svc["latency_ms"]["p50"].as_f64().unwrap()
        );
    }
    assert!(r["services"]["listener"]["callbacks"].as_u64().unwrap() >= 40);
    t.assert_nothing_left();
}

#[test]
fn a_crashing_publisher_is_restarted_and_its_subscriber_receives_again() {
    let t = TestRun::new("itb");
    let services = r#"
[services.talker]
role = "fixture.crash_after_n"
settings = { topic = "t/data", payload_bytes = 4096, rate_hz = 100.0, crash_after = 15 }
restart = { policy = "on-failure", backoff_ms = 50, max_restarts = 10, window_s = 30.0 }

[services.listener]
role = "fixture.listener"
after = ["talker"]
settings = { topic = "t/data", end_run_after = 40 }
"#;
    t.pipeline("max_duration_s = 30.0", services);
    let mut s = t.run(&[]);
    assert_eq!(s.exit_code(Duration::from_secs(30)), 0, "{}", t.log());
    let r = t.report();
    assert_eq!(r["run"]["outcome"], "completed", "{}", t.log());
    let talker = &r["services"]["talker"];
    assert!(talker["restarts"].as_u64().unwrap() >= 2, "{talker}");
    assert!(
        talker["recovery_ms"].as_array().unwrap().len() >= 2,
        "{talker}"
    );
    assert_eq!(r["services"]["listener"]["restarts"], 0);
    assert!(
        t.log().contains("signal 6 (SIGABRT)"),
        "the crash is logged with its signal"
    );
    t.assert_nothing_left();
}

#[test]
fn a_frozen_service_is_found_by_its_missing_heartbeats_killed_and_restarted() {
    let t = TestRun::new("itc");
    t.pipeline("heartbeat_timeout_ms = 400\nmax_duration_s = 30.0", TALKER);
    let mut s = t.run(&[]);
    assert!(
        wait_until(Duration::from_secs(10), || t.pid_of("talker").is_some()),
        "{}",
        t.log()
    );
    let frozen = t.pid_of("talker").unwrap();
    // Let it send heartbeats first, then freeze it.
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: signalling a child of the test's run.
    unsafe { libc::kill(frozen, libc::SIGSTOP) };
    let back = wait_until(Duration::from_secs(10), || {
        t.pid_of("talker").is_some_and(|p| p != frozen) && t.log().contains("service is back")
    });
    assert!(back, "the frozen talker was not replaced: {}", t.log());
    s.signal(libc::SIGINT);
    assert_eq!(s.exit_code(Duration::from_secs(20)), 130);
    let r = t.report();
    assert_eq!(r["run"]["outcome"], "interrupted");
    let talker = &r["services"]["talker"];
    assert_eq!(talker["heartbeat_timeouts"], 1, "{talker}");
    assert_eq!(talker["restarts"], 1, "{talker}");
    assert!(t.log().contains("heartbeat timeout"));
    t.assert_nothing_left();
}

#[test]
fn a_service_that_ignores_sigterm_is_killed_at_shutdown() {
    let t = TestRun::new("itd");
    let services = r#"
[services.stubborn]
role = "fixture.ignore_sigterm"
"#;
    t.pipeline("stop_timeout_ms = 300\nterm_timeout_ms = 300", services);
    let mut s = t.run(&["--max-duration", "1.5"]);
    assert_eq!(s.exit_code(Duration::from_secs(20)), 0, "{}", t.log());
    let r = t.report();
    assert_eq!(r["run"]["outcome"], "max_duration");
    assert_eq!(
        r["services"]["stubborn"]["exit_status"],
        "signal 9 (SIGKILL)"
    );
    let log = t.log();
    assert!(
        log.contains("sending SIGTERM") && log.contains("sending SIGKILL"),
        "{log}"
    );
    t.assert_nothing_left();
}

#[test]
fn a_service_crashing_in_a_loop_is_given_up_on_and_the_run_ends_with_the_reason() {
    let t = TestRun::new("ite");
    let services = r#"
[services.crasher]
role = "fixture.crash_after_n"
settings = { topic = "t/data", payload_bytes = 64, rate_hz = 100.0, crash_after = 1 }
restart = { policy = "on-failure", backoff_ms = 20, max_restarts = 2, window_s = 30.0 }
"#;
    t.pipeline("max_duration_s = 30.0", services);
    let mut s = t.run(&[]);
    assert_eq!(s.exit_code(Duration::from_secs(30)), 3, "{}", t.log());
    let r = t.report();
    assert_eq!(r["run"]["outcome"], "failed");
    let reason = r["run"]["reason"].as_str().unwrap();
    assert!(
        reason.contains("crasher") && reason.contains("giving up"),
        "{reason}"
    );
    assert_eq!(r["services"]["crasher"]["restarts"], 2);
    assert!(t.log().contains("giving up"));
    t.assert_nothing_left();
}

#[test]
fn ctrl_c_stops_every_service_cooperatively_and_cleans_up() {
    let t = TestRun::new("itf");
    t.pipeline("max_duration_s = 30.0", &format!("{TALKER}{LISTENER}"));
    let mut s = t.run(&[]);
    let up = wait_until(Duration::from_secs(10), || {
        t.log().matches("service is up").count() == 2
    });
    assert!(up, "{}", t.log());
    s.signal(libc::SIGINT);
    assert_eq!(s.exit_code(Duration::from_secs(20)), 130, "{}", t.log());
    let log = t.log();
    assert_eq!(
        log.matches("stopped reason=ShutdownRequested").count(),
        2,
        "{log}"
    );
    // Reverse order: the listener (started last) stops first.
    let stop_of = |svc: &str| {
        log.lines()
            .position(|l| l.contains(&format!("service={svc}")) && l.contains("stopped reason"))
            .unwrap_or_else(|| panic!("{svc} did not stop: {log}"))
    };
    assert!(stop_of("listener") < stop_of("talker"));
    assert!(!log.contains("SIGKILL"), "{log}");
    assert_eq!(t.report()["run"]["outcome"], "interrupted");
    t.assert_nothing_left();
}

#[test]
fn a_killed_orchestrator_takes_its_services_along_and_the_next_run_reclaims_the_namespace() {
    let t = TestRun::new("itg");
    t.pipeline("max_duration_s = 30.0", &format!("{TALKER}{LISTENER}"));
    let s = t.run(&[]);
    let up = wait_until(Duration::from_secs(10), || {
        t.log().matches("service is up").count() == 2
    });
    assert!(up, "{}", t.log());
    s.signal(libc::SIGKILL);
    drop(s);
    assert!(
        wait_until(Duration::from_secs(5), || t.processes().is_empty()),
        "orphans: {:?}",
        t.processes()
    );
    assert!(
        !t.leftovers().is_empty(),
        "a killed run leaves shared memory behind"
    );
    let mut s = t.run(&["--max-duration", "1"]);
    assert_eq!(s.exit_code(Duration::from_secs(20)), 0, "{}", t.log());
    assert!(
        t.log().contains("removed stale shared memory"),
        "{}",
        t.log()
    );
    t.assert_nothing_left();
}

#[test]
fn a_bad_key_in_the_pipeline_fails_start_up_naming_the_file_and_the_key() {
    let t = TestRun::new("ith");
    t.pipeline("heartbeat_ms = 100", TALKER);
    let mut s = t.run(&[]);
    assert_eq!(s.exit_code(Duration::from_secs(10)), 2);
    let log = t.log();
    assert!(
        log.contains("pipeline.toml") && log.contains("run.heartbeat_ms"),
        "{log}"
    );
    assert!(t.processes().is_empty());
}

#[test]
fn a_bad_key_in_a_service_config_is_named_and_the_service_is_given_up_on() {
    let t = TestRun::new("iti");
    let services = r#"
[services.talker]
role = "fixture.talker"
settings = { topic = "t/data", payload_bytez = 64 }
restart = { policy = "on-failure", backoff_ms = 20, max_restarts = 1, window_s = 30.0 }
"#;
    t.pipeline("", services);
    let mut s = t.run(&[]);
    assert_eq!(s.exit_code(Duration::from_secs(20)), 3, "{}", t.log());
    let log = t.log();
    assert!(
        log.contains("payload_bytez") && log.contains("unknown field"),
        "{log}"
    );
    t.assert_nothing_left();
}

#[test]
fn an_unknown_role_is_refused_before_anything_starts() {
    let t = TestRun::new("itj");
    t.pipeline("", "[services.x]\nrole = \"no_such_role\"\n");
    let mut s = t.run(&[]);
    assert_eq!(s.exit_code(Duration::from_secs(10)), 2);
    assert!(
        t.log().contains("unknown role \"no_such_role\""),
        "{}",
        t.log()
    );
}
