//! Strict parsers and validators of model answers, per kind. A model's text either becomes a
//! [`Decision`] the requester can act on, or a [`ParseError`] naming what was wrong (published as
//! status `INVALID`, counted per kind).
//!
//! - NEXT_ROOM (§A.7): JSON `{steps, final_answer: <room idx>, reason}`; the room must be known
//!   and unexplored (among the offered rooms).
//! - EARLY_STOP (SysNav C_es): JSON `{steps, final_answer: "switch" | "stay", reason}`.
//! - VERIFY_TARGET (§A.9): JSON `{steps, final_answer: "yes" | "no", reason}`, plus
//!   `attribute_match` / `relation_match` booleans when the task has such constraints; a "yes"
//!   that denies a constraint is inconsistent and refused.
//! - SELECT_CANDIDATE (§C.6): exactly one distinct `<id_k>` token, `k` among the offered ids.
//! - PIXEL_GOAL (§D.2.2): `XXX, YYY` with both in 0–999, mapped to an action.

use serde_json::Value;

use crate::query::{Kind, Options};

/// Values of `VlmAnswer::choice` for pixel goals.
pub mod pixel_action {
    /// Drive towards the pixel.
    pub const FORWARD: i32 = 0;
    /// (000, 500).
    pub const TURN_LEFT: i32 = 1;
    /// (999, 500).
    pub const TURN_RIGHT: i32 = 2;
    /// (500, 999).
    pub const STOP: i32 = 3;
}

/// A checked answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Room id, offered id k, 1/0 for switch/stay and yes/no, a [`pixel_action`] for pixel goals.
    pub choice: i32,
    /// PIXEL_GOAL: the pixel in the 0–999 grid.
    pub pixel: Option<(i32, i32)>,
    /// The model's stated reason (may be empty).
    pub reason: String,
    /// Confidence in [0, 1] when the answer states one.
    pub confidence: Option<f32>,
}

/// Why an answer was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ParseError {
    /// Nothing but white space.
    #[error("empty answer")]
    Empty,
    /// No JSON object in the text, or one that does not parse.
    #[error("no JSON object in the answer")]
    NoJson,
    /// The JSON lacks a field or it has the wrong type.
    #[error("field `{0}` missing or of the wrong type")]
    Field(&'static str),
    /// The chosen room is not in the scene graph.
    #[error("room {0} does not exist")]
    UnknownRoom(i64),
    /// The chosen room exists but is explored (or was not offered).
    #[error("room {0} is explored or was not offered")]
    RoomNotOffered(i64),
    /// EARLY_STOP: neither switch nor stay.
    #[error("expected switch or stay, got {0:?}")]
    NotSwitchOrStay(String),
    /// VERIFY_TARGET: neither yes nor no.
    #[error("expected yes or no, got {0:?}")]
    NotYesOrNo(String),
    /// VERIFY_TARGET: "yes" while a constraint is reported unmet.
    #[error("answer is yes but {0} is reported unmet")]
    Inconsistent(&'static str),
    /// SELECT_CANDIDATE: no `<id_k>` token.
    #[error("no <id_k> token")]
    NoCandidateId,
    /// SELECT_CANDIDATE: more than one distinct id.
    #[error("more than one candidate id: {0:?}")]
    SeveralCandidateIds(Vec<u32>),
    /// SELECT_CANDIDATE: an id that was not offered.
    #[error("<id_{0}> was not offered")]
    IdNotOffered(u32),
    /// PIXEL_GOAL: not of the form `XXX, YYY`.
    #[error("expected `XXX, YYY`, got {0:?}")]
    PixelFormat(String),
    /// PIXEL_GOAL: a coordinate outside 0–999.
    #[error("pixel ({0}, {1}) outside 0–999")]
    PixelOutOfRange(i64, i64),
}

/// Parses and validates `text`, the answer to a query of `kind` with `options`.
pub fn parse(kind: Kind, text: &str, options: &Options) -> Result<Decision, ParseError> {
    if text.trim().is_empty() {
        return Err(ParseError::Empty);
    }
    match kind {
        Kind::NextRoom => next_room(text, options),
        Kind::EarlyStop => early_stop(text),
        Kind::VerifyTarget => verify(text, options),
        Kind::SelectCandidate => candidate(text, options),
        Kind::PixelGoal => pixel(text),
    }
}

/// The first balanced `{…}` of `text` that parses as a JSON object (code fences and prose around
/// it are ignored).
pub fn extract_json(text: &str) -> Option<serde_json::Map<String, Value>> {
    let bytes = text.as_bytes();
    let mut start = 0;
    while let Some(off) = text[start..].find('{') {
        let s = start + off;
        let (mut depth, mut in_str, mut esc) = (0i32, false, false);
        for (i, &b) in bytes.iter().enumerate().skip(s) {
            if in_str {
                match (esc, b) {
                    (true, _) => esc = false,
                    (false, b'\\') => esc = true,
                    (false, b'"') => in_str = false,
                    _ => {}
                }
                continue;
            }
            match b {
                b'"' => in_str = true,
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        if let Ok(Value::Object(m)) = serde_json::from_str(&text[s..=i]) {
                            return Some(m);
                        }
                        break;
                    }
                }
                _ => {}
            }
        }
        start = s + 1;
    }
    None
}

fn reason_of(m: &serde_json::Map<String, Value>) -> String {
    m.get("reason")
        .and_then(Value::as_str)
        .unwrap_or_default()
        .to_owned()
}

fn confidence_of(m: &serde_json::Map<String, Value>) -> Option<f32> {
    m.get("confidence")
        .and_then(Value::as_f64)
        .filter(|c| (0.0..=1.0).contains(c))
        .map(|c| c as f32)
}

fn word_answer(m: &serde_json::Map<String, Value>) -> Result<String, ParseError> {
    match m.get("final_answer") {
        Some(Value::String(s)) => Ok(s.trim().trim_matches('.').to_ascii_lowercase()),
        Some(Value::Bool(b)) => Ok(if *b { "yes" } else { "no" }.to_owned()),
        _ => Err(ParseError::Field("final_answer")),
    }
}

fn next_room(text: &str, options: &Options) -> Result<Decision, ParseError> {
    let m = extract_json(text).ok_or(ParseError::NoJson)?;
    let idx: i64 = match m.get("final_answer") {
        Some(Value::Number(n)) => n.as_i64().ok_or(ParseError::Field("final_answer"))?,
        Some(Value::String(s)) => {
            let t = s.trim().to_ascii_lowercase();
            let t = t.strip_prefix("room").unwrap_or(&t).trim();
            t.parse().map_err(|_| ParseError::Field("final_answer"))?
        }
        _ => return Err(ParseError::Field("final_answer")),
    };
    let id = u32::try_from(idx).map_err(|_| ParseError::UnknownRoom(idx))?;
    if !options.known_rooms.contains(&id) {
        return Err(ParseError::UnknownRoom(idx));
    }
    if !options.rooms.contains(&id) {
        return Err(ParseError::RoomNotOffered(idx));
    }
    Ok(Decision {
        choice: id as i32,
        pixel: None,
        reason: reason_of(&m),
        confidence: confidence_of(&m),
    })
}

fn early_stop(text: &str) -> Result<Decision, ParseError> {
    let m = extract_json(text).ok_or(ParseError::NoJson)?;
    let choice = match word_answer(&m)?.as_str() {
        "switch" => 1,
        "stay" => 0,
        other => return Err(ParseError::NotSwitchOrStay(other.to_owned())),
    };
    Ok(Decision {
        choice,
        pixel: None,
        reason: reason_of(&m),
        confidence: confidence_of(&m),
    })
}

fn verify(text: &str, options: &Options) -> Result<Decision, ParseError> {
    let m = extract_json(text).ok_or(ParseError::NoJson)?;
    let choice = match word_answer(&m)?.as_str() {
        "yes" => 1,
        "no" => 0,
        other => return Err(ParseError::NotYesOrNo(other.to_owned())),
    };
    for (wanted, field, what) in [
        (options.has_attribute, "attribute_match", "the attribute"),
        (options.has_relation, "relation_match", "the relation"),
    ] {
        if !wanted {
            continue;
        }
        match m.get(field) {
            Some(Value::Bool(false)) if choice == 1 => return Err(ParseError::Inconsistent(what)),
            Some(Value::Bool(_)) | None | Some(Value::Null) => {}
            Some(_) => return Err(ParseError::Field(field)),
        }
    }
    Ok(Decision {
        choice,
        pixel: None,
        reason: reason_of(&m),
        confidence: confidence_of(&m),
    })
}

/// Every `<id_k>` token of `text`, in order.
pub fn candidate_ids(text: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(p) = rest.find("<id_") {
        let after = &rest[p + 4..];
        let digits: String = after.chars().take_while(char::is_ascii_digit).collect();
        if !digits.is_empty()
            && after[digits.len()..].starts_with('>')
            && let Ok(k) = digits.parse::<u32>()
        {
            out.push(k);
        }
        rest = after;
    }
    out
}

fn candidate(text: &str, options: &Options) -> Result<Decision, ParseError> {
    let mut ids = candidate_ids(text);
    ids.dedup();
    let mut distinct = ids.clone();
    distinct.sort_unstable();
    distinct.dedup();
    let k = match distinct.as_slice() {
        [] => return Err(ParseError::NoCandidateId),
        [k] => *k,
        _ => return Err(ParseError::SeveralCandidateIds(distinct)),
    };
    if !options.candidate_ids.contains(&k) {
        return Err(ParseError::IdNotOffered(k));
    }
    // Structured output wraps the token in JSON; a reason may come with it.
    let (reason, confidence) = match extract_json(text) {
        Some(m) => (reason_of(&m), confidence_of(&m)),
        None => (String::new(), None),
    };
    Ok(Decision {
        choice: k as i32,
        pixel: None,
        reason,
        confidence,
    })
}

fn pixel(text: &str) -> Result<Decision, ParseError> {
    let t = text
        .trim()
        .trim_start_matches('(')
        .trim_end_matches(')')
        .trim();
    let bad = || ParseError::PixelFormat(text.chars().take(40).collect());
    let (xs, ys) = t.split_once(',').ok_or_else(bad)?;
    let (xs, ys) = (xs.trim(), ys.trim());
    let digits = |s: &str| !s.is_empty() && s.len() <= 4 && s.bytes().all(|b| b.is_ascii_digit());
    if !digits(xs) || !digits(ys) {
        return Err(bad());
    }
    let (x, y): (i64, i64) = (
        xs.parse().map_err(|_| bad())?,
        ys.parse().map_err(|_| bad())?,
    );
    if !(0..=999).contains(&x) || !(0..=999).contains(&y) {
        return Err(ParseError::PixelOutOfRange(x, y));
    }
    let action = match (x, y) {
        (0, 500) => pixel_action::TURN_LEFT,
        (999, 500) => pixel_action::TURN_RIGHT,
        (500, 999) => pixel_action::STOP,
        _ => pixel_action::FORWARD,
    };
    Ok(Decision {
        choice: action,
        pixel: Some((x as i32, y as i32)),
        reason: String::new(),
        confidence: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> Options {
        Options {
            rooms: vec![2, 3],
            known_rooms: vec![1, 2, 3],
            candidate_ids: vec![0, 1, 2, 5],
            has_attribute: true,
            has_relation: false,
        }
    }

    #[test]
    fn a_next_room_answer_in_fenced_json_is_accepted() {
        let t = "Sure!\n```json\n{\"steps\": \"kitchen {likely}\", \"final_answer\": 3, \"reason\": \"fridge\"}\n```";
        let d = parse(Kind::NextRoom, t, &opts()).unwrap();
        assert_eq!((d.choice, d.reason.as_str()), (3, "fridge"));
        let d = parse(Kind::NextRoom, "{\"final_answer\": \"Room 2\"}", &opts()).unwrap();
        assert_eq!(d.choice, 2);
    }

    #[test]
    fn next_room_answers_naming_explored_unknown_or_no_room_are_refused() {
        let o = opts();
        for (t, e) in [
            ("{\"final_answer\": 1}", ParseError::RoomNotOffered(1)),
            ("{\"final_answer\": 9}", ParseError::UnknownRoom(9)),
            ("{\"final_answer\": -4}", ParseError::UnknownRoom(-4)),
            ("{\"final_answer\": 2.5}", ParseError::Field("final_answer")),
            (
                "{\"final_answer\": \"the kitchen\"}",
                ParseError::Field("final_answer"),
            ),
            ("{\"steps\": \"x\"}", ParseError::Field("final_answer")),
            ("I would go to room 2", ParseError::NoJson),
            ("{\"final_answer\": 2", ParseError::NoJson),
            ("   \n", ParseError::Empty),
            ("\u{0}\u{1}garbage{{{", ParseError::NoJson),
        ] {
            assert_eq!(parse(Kind::NextRoom, t, &o), Err(e), "{t:?}");
        }
    }

    #[test]
    fn early_stop_reads_switch_or_stay_only() {
        let o = opts();
        assert_eq!(
            parse(Kind::EarlyStop, "{\"final_answer\": \"Switch.\"}", &o)
                .unwrap()
                .choice,
            1
        );
        assert_eq!(
            parse(Kind::EarlyStop, "{\"final_answer\": \"stay\"}", &o)
                .unwrap()
                .choice,
            0
        );
        assert_eq!(
            parse(Kind::EarlyStop, "{\"final_answer\": \"maybe\"}", &o),
            Err(ParseError::NotSwitchOrStay("maybe".into()))
        );
    }

    #[test]
    fn verification_reads_yes_no_and_refuses_a_yes_that_denies_a_constraint() {
        let o = opts();
        let d = parse(
            Kind::VerifyTarget,
            "{\"final_answer\": \"yes\", \"attribute_match\": true, \"confidence\": 0.8}",
            &o,
        )
        .unwrap();
        assert_eq!((d.choice, d.confidence), (1, Some(0.8)));
        assert_eq!(
            parse(Kind::VerifyTarget, "{\"final_answer\": false}", &o)
                .unwrap()
                .choice,
            0
        );
        assert_eq!(
            parse(
                Kind::VerifyTarget,
                "{\"final_answer\": \"yes\", \"attribute_match\": false}",
                &o
            ),
            Err(ParseError::Inconsistent("the attribute"))
        );
        assert_eq!(
            parse(
                Kind::VerifyTarget,
                "{\"final_answer\": \"yes\", \"attribute_match\": \"red\"}",
                &o
            ),
            Err(ParseError::Field("attribute_match"))
        );
        assert_eq!(
            parse(Kind::VerifyTarget, "{\"final_answer\": \"probably\"}", &o),
            Err(ParseError::NotYesOrNo("probably".into()))
        );
    }

    #[test]
    fn candidate_selection_needs_exactly_one_offered_id() {
        let o = opts();
        assert_eq!(
            parse(Kind::SelectCandidate, "<id_5>", &o).unwrap().choice,
            5
        );
        assert_eq!(
            parse(
                Kind::SelectCandidate,
                "{\"candidate\": \"<id_2>\", \"reason\": \"door\"}",
                &o
            )
            .unwrap()
            .reason,
            "door"
        );
        assert_eq!(
            parse(Kind::SelectCandidate, "<id_1> … <id_1>", &o)
                .unwrap()
                .choice,
            1
        );
        for (t, e) in [
            ("<id_3>", ParseError::IdNotOffered(3)),
            ("<id_40>", ParseError::IdNotOffered(40)),
            (
                "<id_0> or <id_1>",
                ParseError::SeveralCandidateIds(vec![0, 1]),
            ),
            ("id_0", ParseError::NoCandidateId),
            ("<id_>", ParseError::NoCandidateId),
            ("<id_x1>", ParseError::NoCandidateId),
        ] {
            assert_eq!(parse(Kind::SelectCandidate, t, &o), Err(e), "{t:?}");
        }
        assert_eq!(candidate_ids("<id_99999999999>"), Vec::<u32>::new());
    }

    #[test]
    fn pixel_goals_map_the_reserved_coordinates_to_actions() {
        let o = opts();
        let p = |t: &str| parse(Kind::PixelGoal, t, &o);
        assert_eq!(p("000, 500").unwrap().choice, pixel_action::TURN_LEFT);
        assert_eq!(p("999, 500").unwrap().choice, pixel_action::TURN_RIGHT);
        assert_eq!(p("(500, 999)").unwrap().choice, pixel_action::STOP);
        let f = p("512,300\n").unwrap();
        assert_eq!(
            (f.choice, f.pixel),
            (pixel_action::FORWARD, Some((512, 300)))
        );
        assert_eq!(p("1000, 5"), Err(ParseError::PixelOutOfRange(1000, 5)));
        for t in ["-1, 5", "12 34", "a, b", "1.5, 2", "12, 34, 56", ", 3"] {
            assert!(matches!(p(t), Err(ParseError::PixelFormat(_))), "{t:?}");
        }
    }
}
