//! The command line: roles, one-off services, and the shape of `seeker bench ipc --json`.

use std::process::Command;

mod harness;

use harness::SEEKER;

#[test]
fn roles_lists_the_fixture_services() {
    let out = Command::new(SEEKER).arg("roles").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for role in [
        "fixture.talker",
        "fixture.listener",
        "fixture.crash_after_n",
        "fixture.ignore_sigterm",
    ] {
        assert!(text.lines().any(|l| l == role), "{role} missing in {text}");
    }
}

#[test]
fn a_service_with_a_bad_override_exits_non_zero_naming_the_key() {
    let iso = seeker_runtime::testing::IsolatedEnv::new("clia");
    let out = Command::new(SEEKER)
        .args(["service", "fixture.talker", "--set", "rate_hz=fast"])
        .envs(iso.env.to_vars())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("rate_hz"), "{err}");
}

#[test]
fn bench_ipc_json_reports_every_mode_and_the_ratios() {
    let out = Command::new(SEEKER)
        .args([
            "bench",
            "ipc",
            "--json",
            "--count",
            "40",
            "--period-us",
            "1000",
            "--sizes",
            "65536",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["bench"], "ipc");
    let results = v["results"].as_array().unwrap();
    for name in ["zero_copy 65536 B", "low_latency 65536 B", "socket 65536 B"] {
        let r = results
            .iter()
            .find(|r| r["name"] == name)
            .unwrap_or_else(|| panic!("{name} missing: {v}"));
        assert_eq!(r["unit"], "us");
        // Every message is either measured or counted lost (a loaded machine may overflow the
        // receiver's queue, which drops the oldest by design).
        let (n, lost) = (r["n"].as_u64().unwrap(), r["lost"].as_u64().unwrap());
        assert_eq!(n + lost, 40, "{r}");
        assert!(n >= 20, "{r}");
        let (p50, p99, max) = (
            r["p50"].as_f64().unwrap(),
            r["p99"].as_f64().unwrap(),
            r["max"].as_f64().unwrap(),
        );
        assert!(p50 > 0.0 && p50 <= p99 && p99 <= max, "{r}");
    }
    let ratios = v["ratios"].as_array().unwrap();
    assert!(
        ratios
            .iter()
            .any(|r| r["name"] == "socket/zero_copy 65536 B" && r["value"].as_f64().unwrap() > 0.0)
    );
}
