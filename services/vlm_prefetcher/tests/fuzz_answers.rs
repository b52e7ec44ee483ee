//! Hostile model output: whatever an OpenAI-compatible server sends back (garbage, a truncated
//! body, a near-miss of a valid answer), the completion parser, the answer parsers and the answer
//! log either give a value or a typed error, and never panic. Accepted answers stay within the
//! options offered, and valid answers round-trip.

use proptest::prelude::*;
use proptest::sample::Index;
use seeker_testkit::Scratch;
use seeker_testkit::{ByteEdit as Edit, apply, byte_edits};
use seeker_vlm_prefetcher::answer_log::{self, AnswerLog, LogError, Record};
use seeker_vlm_prefetcher::backend::openai::parse_completion;
use seeker_vlm_prefetcher::backend::{BackendError, RawAnswer};
use seeker_vlm_prefetcher::parse::{Decision, ParseError, extract_json, parse};
use seeker_vlm_prefetcher::query::{Kind, Options};

fn options() -> Options {
    Options {
        rooms: vec![2, 3, 7],
        known_rooms: vec![1, 2, 3, 5, 7],
        candidate_ids: vec![0, 1, 4, 9],
        has_attribute: true,
        has_relation: true,
    }
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    byte_edits(b"{}[]\",:<>_0123456789 \n\\", 6)
}

/// The properties every accepted answer has, whatever text it came from.
fn check_decision(kind: Kind, o: &Options, d: &Decision) {
    if let Some(c) = d.confidence {
        assert!((0.0..=1.0).contains(&c), "confidence {c}");
    }
    match kind {
        Kind::NextRoom => assert!(o.rooms.contains(&(d.choice as u32)), "{d:?}"),
        Kind::EarlyStop | Kind::VerifyTarget => assert!(d.choice == 0 || d.choice == 1, "{d:?}"),
        Kind::SelectCandidate => assert!(o.candidate_ids.contains(&(d.choice as u32)), "{d:?}"),
        Kind::PixelGoal => {
            let (x, y) = d.pixel.expect("a pixel goal has a pixel");
            assert!((0..=999).contains(&x) && (0..=999).contains(&y), "{d:?}");
        }
    }
}

fn parse_as_every_kind(text: &str) {
    let o = options();
    // The JSON extractor is public on its own: hostile text reaches it first.
    let _ = extract_json(text);
    for kind in Kind::ALL {
        match parse(kind, text, &o) {
            Ok(d) => check_decision(kind, &o, &d),
            Err(ParseError::Empty) => assert!(text.trim().is_empty()),
            Err(_) => {}
        }
    }
}

/// Answers the parsers accept, one or more per kind.
const VALID_ANSWERS: &[&str] = &[
    "Sure!\n```json\n{\"steps\": \"kitchen {likely}\", \"final_answer\": 3, \"reason\": \"fridge\", \"confidence\": 0.7}\n```",
    "{\"final_answer\": \"Room 7\", \"reason\": \"the \\\"bed\\\" is there\"}",
    "{\"steps\": [\"a\", \"b\"], \"final_answer\": \"switch\", \"reason\": \"new room\"}",
    "{\"final_answer\": \"yes\", \"attribute_match\": true, \"relation_match\": null, \"confidence\": 1}",
    "{\"candidate\": \"<id_4>\", \"reason\": \"door\"}",
    "I pick <id_9>.",
    "(512, 300)",
    "999, 500\n",
];

proptest! {
    #![proptest_config(seeker_testkit::config())]

    #[test]
    fn any_text_as_any_kind_of_answer_is_a_decision_or_a_typed_error(text in any::<String>()) {
        parse_as_every_kind(&text);
    }

    #[test]
    fn text_made_of_json_and_token_characters_is_a_decision_or_a_typed_error(
        text in "[{}\\[\\]\":,<>_id0-9 a-z\\\\.\n-]{0,80}"
    ) {
        parse_as_every_kind(&text);
    }

    #[test]
    fn mutated_valid_answers_are_decisions_within_the_options_or_typed_errors(
        which in any::<Index>(),
        edits in edits(),
    ) {
        let valid = VALID_ANSWERS[which.index(VALID_ANSWERS.len())];
        let bytes = apply(valid.as_bytes().to_vec(), &edits);
        parse_as_every_kind(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn a_next_room_answer_round_trips_its_room_reason_and_confidence(
        room in prop::sample::select(vec![2u32, 3, 7]),
        reason in any::<String>(),
        confidence in 0.0f64..=1.0,
        prose in "[^{}]{0,20}",
    ) {
        let json = serde_json::json!({
            "steps": "{ not the object }",
            "final_answer": room,
            "reason": reason,
            "confidence": confidence,
        });
        let text = format!("{prose}\n```json\n{json}\n```\n{prose}");
        let d = parse(Kind::NextRoom, &text, &options()).unwrap();
        prop_assert_eq!(d.choice, room as i32);
        prop_assert_eq!(d.reason, reason);
        prop_assert_eq!(d.confidence, Some(confidence as f32));
    }

    #[test]
    fn a_pixel_answer_in_range_round_trips_its_coordinates(x in 0i32..=999, y in 0i32..=999) {
        let d = parse(Kind::PixelGoal, &format!("({x:03}, {y:03})"), &options()).unwrap();
        prop_assert_eq!(d.pixel, Some((x, y)));
    }

    #[test]
    fn any_completion_body_is_an_answer_or_a_bad_response(body in any::<String>()) {
        match parse_completion(&body) {
            Ok(_) | Err(BackendError::BadResponse(_)) => {}
            Err(other) => panic!("unexpected error kind {other:?}"),
        }
    }

    #[test]
    fn mutated_completion_bodies_are_answers_or_bad_responses(edits in edits()) {
        let valid = r#"{"id":"c1","choices":[{"index":0,"message":{"role":"assistant","content":[{"type":"text","text":"<id_"},{"type":"text","text":"4>"}]}}],"usage":{"prompt_tokens":812,"completion_tokens":4}}"#;
        let body = String::from_utf8_lossy(&apply(valid.as_bytes().to_vec(), &edits)).into_owned();
        match parse_completion(&body) {
            Ok(a) => parse_as_every_kind(&a.text),
            Err(BackendError::BadResponse(_)) => {}
            Err(other) => panic!("unexpected error kind {other:?}"),
        }
    }

    #[test]
    fn a_completion_round_trips_its_text_and_token_counts(
        text in any::<String>(),
        prompt_tokens in any::<u32>(),
        completion_tokens in any::<u32>(),
    ) {
        let body = serde_json::json!({
            "choices": [{"message": {"role": "assistant", "content": text}}],
            "usage": {"prompt_tokens": prompt_tokens, "completion_tokens": completion_tokens},
        })
        .to_string();
        let a = parse_completion(&body).unwrap();
        prop_assert_eq!(a, RawAnswer { text, prompt_tokens, completion_tokens });
    }

    #[test]
    fn any_bytes_as_an_answer_log_are_records_or_a_typed_error(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let dir = Scratch::new("fuzz-vlm");
        let path = dir.path().join("vlm_answers.jsonl");
        std::fs::write(&path, &bytes).unwrap();
        match answer_log::read(&path) {
            Ok(records) => {
                for r in records {
                    prop_assert!(Kind::from_name(&r.kind).is_some());
                }
            }
            Err(LogError::Io { .. } | LogError::Line { .. }) => {}
            Err(other) => panic!("unexpected error kind {other:?}"),
        }
    }

    #[test]
    fn an_answer_log_cut_anywhere_reads_back_every_complete_line(
        texts in prop::collection::vec(any::<String>(), 1..5),
        cut in any::<Index>(),
    ) {
        let dir = Scratch::new("fuzz-vlm");
        let path = dir.path().join("vlm_answers.jsonl");
        let records = log_of(&path, &texts);
        let full = std::fs::read(&path).unwrap();
        // A crash can stop the writer after any byte, inside a multi-byte character too.
        let at = cut.index(full.len() + 1);
        std::fs::write(&path, &full[..at]).unwrap();
        let complete = full[..at].iter().filter(|&&b| b == b'\n').count();
        // A line cut just before its newline is still whole.
        let whole = complete + usize::from(at > 0 && at < full.len() && full[at] == b'\n');
        let back = answer_log::read(&path).unwrap();
        prop_assert_eq!(back, records[..whole].to_vec());
    }
}

/// Writes one record per text through the real log writer; returns them.
fn log_of(path: &std::path::Path, texts: &[String]) -> Vec<Record> {
    let mut log = AnswerLog::open(path).unwrap();
    let records: Vec<Record> = texts
        .iter()
        .enumerate()
        .map(|(i, t)| {
            let answer = RawAnswer {
                text: t.clone(),
                prompt_tokens: 3,
                completion_tokens: 1,
            };
            Record::of(
                Kind::ALL[i % Kind::ALL.len()],
                i as u64,
                i as u64,
                &Ok(answer),
                1.5,
            )
        })
        .collect();
    for r in &records {
        log.append(r).unwrap();
    }
    records
}

mod regressions {
    //! Inputs the properties above once failed on, kept as plain tests.

    use super::*;

    /// The log was read as text, so a last line cut inside a multi-byte character (a crash while
    /// writing a non-ASCII answer) failed the whole read instead of being skipped.
    #[test]
    fn a_log_cut_inside_a_multi_byte_character_keeps_the_lines_before_it() {
        let dir = Scratch::new("fuzz-vlm");
        let path = dir.path().join("vlm_answers.jsonl");
        let records = log_of(&path, &["first".into(), "®￼Ἐ𐐀𞅎".into()]);
        let full = std::fs::read(&path).unwrap();
        let second_line = full.iter().position(|&b| b == b'\n').unwrap() + 1;
        let first_wide = second_line + full[second_line..].iter().position(|&b| b >= 0x80).unwrap();
        std::fs::write(&path, &full[..first_wide + 1]).unwrap();
        assert_eq!(answer_log::read(&path).unwrap(), records[..1].to_vec());
    }

    #[test]
    fn a_line_that_is_not_utf8_before_the_last_is_an_error_naming_it() {
        let dir = Scratch::new("fuzz-vlm");
        let path = dir.path().join("vlm_answers.jsonl");
        log_of(&path, &["first".into()]);
        let mut bytes = b"{\"kind\": \"\xff\"}\n".to_vec();
        bytes.extend(std::fs::read(&path).unwrap());
        std::fs::write(&path, &bytes).unwrap();
        assert!(matches!(
            answer_log::read(&path),
            Err(LogError::Line { line: 1, .. })
        ));
    }
}
