//! Hostile `sys/profile` and `sys/trace` payloads in a recording: whatever JSON a service (or a
//! corrupt file) put there, `seeker profile` loads what it can, counts the rest as skipped and
//! writes its report and trace without panicking.

use proptest::prelude::*;
use proptest::sample::Index;
use seeker_profile::{ProfileError, chrome_trace, load, markdown};
use seeker_recorder::channels::{TopicKind, channel_spec};
use seeker_recorder::read::write_to_vec;
use seeker_recorder::writer::{Record, WriterOptions};
use seeker_testkit::Scratch;

const PROFILE: &str = r#"{"service":"bev_mapper","pid":42,"cpu_time_ns":5000000,"max_rss_kb":2048,"entries":[{"name":"sensor/depth","count":10,"errors":1,"refused":0,"proc_p99_ns":900000}]}"#;
const TRACE: &str = r#"{"service":"bev_mapper","pid":42,"dropped":3,"spans":[[1000000000,5000,0,0],[1000010000,7000,0,1]]}"#;

/// Loads a recording of `payloads` (channel 0 = `sys/profile`, 1 = `sys/trace`) and renders it.
fn load_payloads(payloads: &[(u16, Vec<u8>)]) {
    let channels = [
        channel_spec("sys/profile", TopicKind::Profile),
        channel_spec("sys/trace", TopicKind::Trace),
    ];
    let records: Vec<Record> = payloads
        .iter()
        .enumerate()
        .map(|(i, (channel, data))| Record {
            channel: usize::from(*channel),
            log_time_ns: i as u64 * 1_000_000,
            publish_time_ns: i as u64 * 1_000_000,
            data: data.clone(),
        })
        .collect();
    let bytes = write_to_vec(&channels, &records, &WriterOptions::default()).unwrap();
    let dir = Scratch::new("fuzz-profile");
    let path = dir.path().join("r.mcap");
    std::fs::write(&path, bytes).unwrap();
    match load(&path) {
        Ok(rec) => {
            assert!(rec.skipped <= payloads.len() as u64 + rec.spans().count() as u64);
            let _ = markdown(&rec);
            let _ = chrome_trace(&rec);
        }
        Err(ProfileError::NoProfiles { .. }) => assert!(payloads.is_empty()),
        Err(other) => panic!("unexpected error {other:?}"),
    }
}

/// Numbers that are valid JSON but hostile as counts, times and indices.
const HOSTILE_NUMBERS: &[&str] = &[
    "0",
    "-1",
    "18446744073709551615",
    "18446744073709551616",
    "4294967295",
    "65535",
    "65536",
    "1e30",
    "0.5",
    "null",
    "\"7\"",
];

fn mutate_numbers(text: &str, edits: &[(Index, &str)]) -> String {
    // Numbers of the payload, by byte range.
    let mut spans = Vec::new();
    let bytes = text.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() {
            let start = i;
            while i < bytes.len() && bytes[i].is_ascii_digit() {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    let mut out = text.to_owned();
    for (which, value) in edits {
        let (a, b) = spans[which.index(spans.len())];
        let mut s = out.clone();
        if b <= s.len() {
            s.replace_range(a..b, value);
        }
        // Later spans shift; only the first edit lands exactly, the rest land somewhere.
        out = s;
    }
    out
}

proptest! {
    #![proptest_config(seeker_testkit::config_with_cases(64))]

    #[test]
    fn any_payload_bytes_are_loaded_or_skipped(
        payloads in prop::collection::vec(
            (0u16..2, prop::collection::vec(any::<u8>(), 0..80)),
            1..6,
        ),
    ) {
        load_payloads(&payloads);
    }

    #[test]
    fn profiles_and_traces_with_hostile_numbers_are_loaded_or_skipped(
        profile_edits in prop::collection::vec((any::<Index>(), prop::sample::select(HOSTILE_NUMBERS)), 0..3),
        trace_edits in prop::collection::vec((any::<Index>(), prop::sample::select(HOSTILE_NUMBERS)), 0..3),
        repeats in 1usize..4,
    ) {
        let profile = mutate_numbers(PROFILE, &profile_edits).into_bytes();
        let trace = mutate_numbers(TRACE, &trace_edits).into_bytes();
        let payloads: Vec<(u16, Vec<u8>)> = (0..repeats)
            .flat_map(|_| [(0, profile.clone()), (1, trace.clone())])
            .collect();
        load_payloads(&payloads);
    }
}

mod regressions {
    //! Inputs the properties above once failed on, kept as plain tests.

    use super::*;

    /// Dropped-span counts were added up unchecked: two traces claiming `u64::MAX` overflowed,
    /// and the panic surfaced as the MCAP reader's `ReaderPanicked`.
    #[test]
    fn dropped_span_counts_near_u64_max_saturate() {
        let trace = TRACE.replace("\"dropped\":3", "\"dropped\":18446744073709551615");
        load_payloads(&[(1, trace.clone().into_bytes()), (1, trace.into_bytes())]);
    }
}
