//! Recordings written by the recorder read back with the `mcap` crate: counts, channels, schemas,
//! and recovery of a recording cut off mid-chunk.

use std::path::PathBuf;

use ipc_types::{CameraIntrinsics, DepthImage, Heartbeat, Name, Odometry, service_state};
use seeker_recorder::channels::{ChannelSpec, TopicKind, channel_spec};
use seeker_recorder::writer::{Record, Recording, WriterOptions, part_path};
use seeker_recorder::{encode, read};

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("seeker-rec-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn channels() -> Vec<ChannelSpec> {
    vec![
        channel_spec("sensor/depth", TopicKind::Depth),
        channel_spec("sensor/odom", TopicKind::Odometry),
        channel_spec("sys/heartbeat", TopicKind::Heartbeat),
    ]
}

/// `n` rounds of one depth frame, two odometry messages and one heartbeat, 100 ms apart.
fn records(n: u64) -> Vec<Record> {
    let depth = DepthImage {
        camera: CameraIntrinsics {
            width: 64,
            height: 48,
            ..CameraIntrinsics::default()
        },
        ..DepthImage::default()
    };
    let px: Vec<f32> = (0..64 * 48).map(|i| (i % 50) as f32 * 0.1).collect();
    let mut out = Vec::new();
    for i in 0..n {
        let t = i * 100_000_000;
        out.push(Record {
            channel: 0,
            log_time_ns: t,
            publish_time_ns: t,
            data: encode::depth(&depth, &px, 2).unwrap(),
        });
        for k in 0..2 {
            out.push(Record {
                channel: 1,
                log_time_ns: t + k,
                publish_time_ns: t + k,
                data: encode::odometry(&Odometry::default(), "base").unwrap(),
            });
        }
        let hb = Heartbeat {
            service: Name::new("sim"),
            state: service_state::RUNNING,
            ..Heartbeat::default()
        };
        out.push(Record {
            channel: 2,
            log_time_ns: t,
            publish_time_ns: t,
            data: encode::heartbeat(&hb).unwrap(),
        });
    }
    out
}

#[test]
fn a_recording_reads_back_with_its_channels_schemas_and_counts() {
    let dir = temp_dir("roundtrip");
    let path = dir.join("r.mcap");
    let opts = WriterOptions {
        chunk_size_bytes: 16 * 1024,
        ..WriterOptions::default()
    };
    let mut rec = Recording::create(&path, &channels(), &opts).unwrap();
    assert!(part_path(&path).exists(), "written as .part until finished");
    for r in records(50) {
        rec.write(&r).unwrap();
    }
    let done = rec.finish().unwrap();
    assert_eq!(done, path);
    assert!(!part_path(&path).exists(), "the .part is renamed away");

    let buf = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&buf).unwrap().expect("has a summary");
    let stats = summary.stats.as_ref().expect("has statistics");
    assert_eq!(stats.message_count, 200);
    assert!(summary.chunk_indexes.len() > 1, "chunked at 16 KiB");
    let mut topics: Vec<(String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().expect("every channel has a schema");
            (c.topic.clone(), s.name.clone(), s.encoding.clone())
        })
        .collect();
    topics.sort();
    assert_eq!(
        topics,
        [
            (
                "sensor/depth".into(),
                "foxglove.RawImage".into(),
                "protobuf".into()
            ),
            (
                "sensor/odom".into(),
                "foxglove.FrameTransform".into(),
                "protobuf".into()
            ),
            (
                "sys/heartbeat".into(),
                "seeker.Heartbeat".into(),
                "jsonschema".into()
            ),
        ]
    );
    // Every message decompresses and carries its channel.
    let mut per_topic = std::collections::BTreeMap::<String, u64>::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        *per_topic
            .entry(m.unwrap().channel.topic.clone())
            .or_default() += 1;
    }
    assert_eq!(per_topic["sensor/depth"], 50);
    assert_eq!(per_topic["sensor/odom"], 100);
    assert_eq!(per_topic["sys/heartbeat"], 50);

    let info = read::validate(&path).unwrap();
    assert!(info.from_summary);
    assert_eq!(info.messages, 200);
    assert_eq!(info.time_range_ns, Some((0, 49 * 100_000_000 + 1)));
    assert!(info.table().contains("foxglove.RawImage"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_part_cut_off_mid_chunk_recovers_every_flushed_message() {
    let dir = temp_dir("cut");
    let path = dir.join("crashed.mcap");
    let mut rec = Recording::create(&path, &channels(), &WriterOptions::default()).unwrap();
    let all = records(20);
    let (flushed, unflushed) = all.split_at(40);
    for r in flushed {
        rec.write(r).unwrap();
    }
    rec.flush().unwrap();
    let flushed_len = std::fs::metadata(part_path(&path)).unwrap().len();
    for r in unflushed {
        rec.write(r).unwrap();
    }
    rec.flush().unwrap();
    // What a crash during the second chunk's write leaves: the first chunk and half the second.
    let full = std::fs::read(part_path(&path)).unwrap();
    let cut = flushed_len as usize + (full.len() - flushed_len as usize) / 2;
    drop(rec);
    let part = part_path(&dir.join("left.mcap"));
    std::fs::write(&part, &full[..cut]).unwrap();

    let recovered = read::recover(&part).unwrap();
    assert_eq!(recovered.output, dir.join("left.mcap"));
    assert_eq!(recovered.messages, 40);
    assert!(recovered.truncated.is_some(), "the cut chunk is reported");
    assert!(!part.exists(), "the .part is removed once recovered");
    let info = read::validate(&recovered.output).unwrap();
    assert!(info.from_summary, "the recovered file has a summary");
    assert_eq!(info.messages, 40);
    assert!(info.chunks >= 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn leftover_parts_in_the_output_directory_are_recovered_on_start() {
    let dir = temp_dir("leftover");
    let path = dir.join("old.mcap");
    let mut rec = Recording::create(&path, &channels(), &WriterOptions::default()).unwrap();
    for r in records(5) {
        rec.write(&r).unwrap();
    }
    rec.flush().unwrap();
    let bytes = std::fs::read(part_path(&path)).unwrap();
    drop(rec);
    std::fs::remove_file(&path).ok();
    std::fs::write(part_path(&path), bytes).unwrap();
    let done = read::recover_leftovers(&dir);
    assert_eq!(done.len(), 1);
    assert_eq!(done[0].messages, 20);
    assert!(path.exists() && !part_path(&path).exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn garbage_and_empty_files_are_refused_with_a_clear_error() {
    let dir = temp_dir("garbage");
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"this is not an mcap file at all").unwrap();
    let magic_only = dir.join("magic.mcap");
    std::fs::write(&magic_only, b"\x89MCAP0\r\n\x01\xff\xff").unwrap();
    for p in [&empty, &junk] {
        let e = read::info(p).unwrap_err().to_string();
        assert!(e.contains("not an MCAP file"), "{e}");
        assert!(read::recover(p).is_err());
    }
    let e = read::validate(&magic_only).unwrap_err().to_string();
    assert!(e.contains("malformed"), "{e}");
    let missing = read::info(&dir.join("missing.mcap"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("cannot read"), "{missing}");
    let _ = std::fs::remove_dir_all(&dir);
}
