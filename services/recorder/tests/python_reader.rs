//! An independent reader: the Python `mcap` package (PyPI) opens a recording and counts the same
//! messages per topic. Uses `$SEEKER_MCAP_PYTHON` (default `python3`); skipped with a message
//! where that interpreter or its `mcap` package is missing.

use std::path::PathBuf;
use std::process::Command;

use ipc_types::{Heartbeat, Name, Odometry, service_state};
use seeker_recorder::channels::{TopicKind, channel_spec};
use seeker_recorder::encode;
use seeker_recorder::writer::{Record, Recording, WriterOptions};

const COUNT_SCRIPT: &str = r#"
import json, sys
from mcap.reader import make_reader
counts = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.message_encoding == "json":
            json.loads(message.data)
print(json.dumps({"counts": counts, "indexed": len(summary.chunk_indexes)}))
"#;

fn python() -> Option<String> {
    let py = std::env::var("SEEKER_MCAP_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py)
        .args(["-c", "import mcap.reader"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then_some(py)
}

#[test]
fn the_python_mcap_reader_reads_every_message_of_a_recording() {
    let Some(py) = python() else {
        eprintln!("skipped: no Python with the `mcap` package (set SEEKER_MCAP_PYTHON)");
        return;
    };
    let dir: PathBuf = std::env::temp_dir().join(format!("seeker-rec-py-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let path = dir.join("py.mcap");
    let channels = [
        channel_spec("sensor/odom", TopicKind::Odometry),
        channel_spec("sys/heartbeat", TopicKind::Heartbeat),
    ];
    let mut rec = Recording::create(&path, &channels, &WriterOptions::default()).unwrap();
    for i in 0..30u64 {
        let data = encode::odometry(&Odometry::default(), "base").unwrap();
        rec.write(&Record {
            channel: 0,
            log_time_ns: i,
            publish_time_ns: i,
            data,
        })
        .unwrap();
        if i % 3 == 0 {
            let hb = Heartbeat {
                service: Name::new("sim"),
                state: service_state::RUNNING,
                ..Heartbeat::default()
            };
            rec.write(&Record {
                channel: 1,
                log_time_ns: i,
                publish_time_ns: i,
                data: encode::heartbeat(&hb).unwrap(),
            })
            .unwrap();
        }
        if i == 15 {
            rec.flush().unwrap();
        }
    }
    rec.finish().unwrap();
    let out = Command::new(&py)
        .args(["-c", COUNT_SCRIPT, path.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["counts"]["sensor/odom"], 30);
    assert_eq!(v["counts"]["sys/heartbeat"], 10);
    assert!(v["indexed"].as_u64().unwrap() >= 2, "{v}");
    let _ = std::fs::remove_dir_all(&dir);
}
