//! Hostile recordings for `seeker mcap info`, validate, recover and the profile reader: garbage,
//! a valid recording written by the recorder's own writer then truncated or bit-flipped. Every
//! read returns a value or a typed [`ReadError`] and never panics; a truncated recording is
//! refused; recovery keeps a clean prefix of the messages and writes a file that validates.

use std::path::Path;
use std::sync::OnceLock;

use ipc_types::{Heartbeat, Name, Odometry, service_state};
use proptest::prelude::*;
use proptest::sample::Index;
use seeker_recorder::channels::{ChannelSpec, TopicKind, channel_spec};
use seeker_recorder::read::{self, ReadError};
use seeker_recorder::writer::{Record, WriterOptions};
use seeker_recorder::{encode, read::write_to_vec};
use seeker_testkit::Scratch;
use seeker_testkit::{ByteEdit as Edit, apply, byte_edits};

fn channels() -> Vec<ChannelSpec> {
    vec![
        channel_spec("sensor/odom", TopicKind::Odometry),
        channel_spec("sys/heartbeat", TopicKind::Heartbeat),
    ]
}

/// `n` rounds of two odometry messages and a heartbeat, 100 ms apart.
fn records(n: u64) -> Vec<Record> {
    let mut out = Vec::new();
    for i in 0..n {
        let t = i * 100_000_000;
        for k in 0..2 {
            out.push(Record {
                channel: 0,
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
            channel: 1,
            log_time_ns: t,
            publish_time_ns: t,
            data: encode::heartbeat(&hb).unwrap(),
        });
    }
    out
}

const MESSAGES: u64 = 30;

/// A small recording from the recorder's own writer: 30 messages in several zstd chunks.
fn recording() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let opts = WriterOptions {
            chunk_size_bytes: 1024,
            ..WriterOptions::default()
        };
        write_to_vec(&channels(), &records(MESSAGES / 3), &opts).unwrap()
    })
}

/// Every message of `path` as (topic, log time, data), in file order.
fn messages(path: &Path) -> Result<Vec<(String, u64, Vec<u8>)>, ReadError> {
    let mut out = Vec::new();
    read::for_each_message(path, &[], |t, ns, d| {
        out.push((t.to_owned(), ns, d.to_vec()))
    })?;
    Ok(out)
}

/// The reader's errors for damaged input (the file itself is always readable here).
fn is_refusal(e: &ReadError) -> bool {
    matches!(
        e,
        ReadError::NotMcap { .. } | ReadError::Malformed { .. } | ReadError::CountMismatch { .. }
    )
}

/// Runs every read on `bytes`; returns whether `validate` accepted them.
fn read_all(bytes: &[u8]) -> bool {
    let dir = Scratch::new("fuzz-mcap");
    let path = dir.write("r.mcap", bytes);
    let check = |r: Result<(), ReadError>| {
        if let Err(e) = r {
            // The `mcap` crate panicking is caught and typed, but it means that crate has a bug
            // on this input: the properties insist on a plain refusal.
            assert!(is_refusal(&e), "{e:?}");
        }
    };
    check(read::info(&path).map(|i| {
        let _ = i.table();
    }));
    check(messages(&path).map(drop));
    let valid = read::validate(&path);
    let ok = valid.is_ok();
    check(valid.map(drop));
    match read::recover(&path) {
        Ok(r) => {
            // What recovery writes is a complete file with exactly what it kept.
            let info = read::validate(&r.output).unwrap();
            assert_eq!(info.messages, r.messages);
            assert!(info.from_summary);
        }
        Err(e) => assert!(is_refusal(&e), "{e:?}"),
    }
    ok
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    byte_edits(b"", 4)
}

proptest! {
    #![proptest_config(seeker_testkit::config_with_cases(64))]

    #[test]
    fn any_bytes_with_or_without_the_mcap_magic_are_refused_with_a_typed_error(
        magic in any::<bool>(),
        bytes in prop::collection::vec(any::<u8>(), 0..400),
    ) {
        let mut file = if magic { b"\x89MCAP0\r\n".to_vec() } else { Vec::new() };
        file.extend(bytes);
        read_all(&file);
    }

    #[test]
    fn a_truncated_recording_is_refused_and_recovers_a_prefix_of_its_messages(cut in any::<Index>()) {
        let full = recording();
        let at = cut.index(full.len());
        let dir = Scratch::new("fuzz-mcap");
        let path = dir.write("cut.mcap", &full[..at]);
        match read::validate(&path) {
            Err(e) => prop_assert!(is_refusal(&e), "{:?}", e),
            Ok(info) => panic!("a recording cut at {at} of {} validated: {info:?}", full.len()),
        }
        let all = messages(&dir.write("full.mcap", full)).unwrap();
        match read::recover(&path) {
            Ok(r) => {
                let kept = messages(&r.output).unwrap();
                prop_assert_eq!(kept.len() as u64, r.messages);
                prop_assert_eq!(&kept[..], &all[..kept.len()]);
            }
            Err(e) => prop_assert!(is_refusal(&e), "{:?}", e),
        }
    }

    #[test]
    fn a_bit_flipped_recording_is_read_or_refused_with_a_typed_error(edits in edits()) {
        read_all(&apply(recording().to_vec(), &edits));
    }
}

#[test]
fn the_valid_recording_validates_with_every_message() {
    let dir = Scratch::new("fuzz-mcap");
    let path = dir.write("r.mcap", recording());
    let info = read::validate(&path).unwrap();
    assert_eq!(info.messages, MESSAGES);
    assert!(info.chunks > 1, "{info:?}");
    assert!(read_all(recording()));
}

mod regressions {
    //! Inputs the properties above once failed on, kept as plain tests.

    use super::*;

    /// One flipped bit in a chunk's zstd data decoded to a record claiming 8 EB; the `mcap`
    /// reader allocated it up front and the process aborted, past the `catch_unwind` guard.
    #[test]
    fn a_chunk_decoding_to_a_huge_record_is_refused_without_allocating_it() {
        let mut bytes = recording().to_vec();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let first_chunk = summary.chunk_indexes[0].chunk_start_offset as usize;
        bytes[first_chunk + 62] ^= 1 << 4;
        let dir = Scratch::new("fuzz-mcap");
        let path = dir.write("flipped.mcap", &bytes);
        for r in [read::validate(&path).map(drop), messages(&path).map(drop)] {
            let e = r.unwrap_err();
            assert!(matches!(e, ReadError::Malformed { .. }), "{e:?}");
        }
        let r = read::recover(&path).unwrap();
        assert_eq!(read::validate(&r.output).unwrap().messages, r.messages);
    }
}
