//! Which seeker topics the recorder knows, what they carry, and the MCAP channel and schema each
//! becomes: Foxglove's protobuf schemas where one fits, JSON with a JSON schema otherwise.

use std::borrow::Cow;

use foxglove::Encode;
use seeker_runtime::{Qos, topics};

/// What a recorded topic carries, and therefore how it is subscribed and encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicKind {
    /// `DepthImage` + `[f32]` → `foxglove.RawImage` (`32FC1`, decimated).
    Depth,
    /// `RgbImage` + `[u8]` → `foxglove.RawImage` (`rgb8`).
    Rgb,
    /// `RgbImage` + `[u8]` → `foxglove.CompressedImage` (PNG): small images viewed often, like
    /// the BEV crop the VLM sees (lossless; the camera stays raw, PNG at its rate costs too much).
    RgbPng,
    /// `LaserScan` + `[f32]` → `foxglove.LaserScan`.
    Scan,
    /// `Odometry` → `foxglove.FrameTransform` (world → child frame).
    Odometry,
    /// `PoseStamped` → `foxglove.PosesInFrame`.
    Pose,
    /// `GridMap` + `[u8]` → `foxglove.Grid`, one `uint8` field per layer.
    Grid,
    /// `Detections` + `[Detection]` → JSON.
    Detections,
    /// `ClockTick` → JSON.
    Clock,
    /// `ProfileReport` → JSON.
    Profile,
    /// `Heartbeat` → JSON.
    Heartbeat,
    /// `SpanBatch` + `[Span]` → JSON (`spans` as `[start_ns, dur_ns, entry, flags]` rows).
    Trace,
    /// `SceneGraph` + `[SceneElement]` → `foxglove.SceneUpdate` (rooms, objects, viewpoints, edges).
    Scene,
    /// `FrontierList` + `[Frontier]` → `foxglove.SceneUpdate` (candidate spheres).
    Frontiers,
    /// `VlmRequest` + `[VlmCandidate]` → JSON.
    VlmRequest,
    /// `VlmAnswer` → JSON.
    VlmAnswer,
    /// `RawBytes` + `[u8]` (an answer-log record, JSON) → JSON: what the replay backend needs.
    VlmLog,
    /// `Waypoint` → JSON.
    Waypoint,
    /// `MissionStatus` → JSON.
    MissionStatus,
    /// `Task` → JSON.
    Task,
    /// `SceneEvent` → JSON.
    SceneEvent,
    /// `LogRecord` → `foxglove.Log`.
    Log,
}

/// The kind of a topic the recorder knows, by name.
pub fn kind_of(topic: &str) -> Option<TopicKind> {
    use TopicKind::*;
    Some(match topic {
        "raw/depth" | "sensor/depth" => Depth,
        "raw/rgb" | "sensor/rgb" => Rgb,
        "map/crop" => RgbPng,
        "raw/scan" | "sensor/scan" => Scan,
        "raw/odom" | "sensor/odom" => Odometry,
        "sim/truth_pose" | "sensor/pose" | "decision/goal" => Pose,
        "map/bev" | "graph/rooms" => Grid,
        "graph/scene" => Scene,
        "map/frontiers" => Frontiers,
        "vlm/request" => VlmRequest,
        "vlm/answer" => VlmAnswer,
        "vlm/log" => VlmLog,
        "decision/waypoint" => Waypoint,
        "mission/status" => MissionStatus,
        "mission/task" => Task,
        "graph/events" => SceneEvent,
        "raw/detections" | "sensor/detections" => Detections,
        topics::CLOCK => Clock,
        topics::PROFILE => Profile,
        topics::HEARTBEAT => Heartbeat,
        topics::TRACE => Trace,
        topics::LOG => Log,
        _ => return None,
    })
}

/// The QoS to open `topic` with: the same its publishers use, since iceoryx2 treats QoS on open as
/// minimum requirements and the first opener fixes them.
pub fn qos_of(topic: &str) -> Qos {
    match topic {
        topics::HEARTBEAT | topics::PROFILE | topics::LOG => topics::many_to_few(),
        topics::CLOCK => topics::clock(),
        topics::TRACE => topics::trace(),
        "raw/odom" | "sensor/odom" => topics::odometry(),
        "sim/truth_pose" => Qos {
            buffer: 16,
            ..Qos::default()
        },
        // vlm_prefetcher's `log_qos`: answers can come in bursts (one worker per kind).
        "vlm/log" => Qos {
            buffer: 16,
            ..Qos::default()
        },
        _ => Qos::default(),
    }
}

/// The child frame an odometry topic's transform moves, so that raw and filtered odometry do not
/// fight over one frame in the viewer's transform tree.
pub fn odom_child_frame(topic: &str) -> &'static str {
    match topic {
        "raw/odom" => "base_raw_odom",
        _ => "base",
    }
}

/// An MCAP schema: name, encoding and the schema data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaSpec {
    pub name: Cow<'static, str>,
    pub encoding: &'static str,
    pub data: Cow<'static, [u8]>,
}

/// An MCAP channel: topic, message encoding and schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    pub topic: String,
    pub message_encoding: &'static str,
    pub schema: SchemaSpec,
}

fn foxglove_schema<T: Encode>() -> SchemaSpec {
    // Every Foxglove well-known message carries its descriptor; `None` would be a crate bug.
    let s = T::get_schema().expect("foxglove well-known messages have a schema");
    SchemaSpec {
        name: Cow::Owned(s.name),
        encoding: "protobuf",
        data: s.data,
    }
}

fn json_schema(name: &'static str, schema: &'static str) -> SchemaSpec {
    SchemaSpec {
        name: Cow::Borrowed(name),
        encoding: "jsonschema",
        data: Cow::Borrowed(schema.as_bytes()),
    }
}

/// The channel `topic` of `kind` is recorded on.
pub fn channel_spec(topic: &str, kind: TopicKind) -> ChannelSpec {
    use foxglove::messages as fg;
    let (message_encoding, schema) = match kind {
        TopicKind::Depth | TopicKind::Rgb => ("protobuf", foxglove_schema::<fg::RawImage>()),
        TopicKind::RgbPng => ("protobuf", foxglove_schema::<fg::CompressedImage>()),
        TopicKind::Scan => ("protobuf", foxglove_schema::<fg::LaserScan>()),
        TopicKind::Odometry => ("protobuf", foxglove_schema::<fg::FrameTransform>()),
        TopicKind::Pose => ("protobuf", foxglove_schema::<fg::PosesInFrame>()),
        TopicKind::Grid => ("protobuf", foxglove_schema::<fg::Grid>()),
        TopicKind::Detections => ("json", json_schema("seeker.Detections", DETECTIONS_SCHEMA)),
        TopicKind::Clock => ("json", json_schema("seeker.ClockTick", CLOCK_SCHEMA)),
        TopicKind::Profile => ("json", json_schema("seeker.ProfileReport", PROFILE_SCHEMA)),
        TopicKind::Heartbeat => ("json", json_schema("seeker.Heartbeat", HEARTBEAT_SCHEMA)),
        TopicKind::Trace => ("json", json_schema("seeker.SpanBatch", TRACE_SCHEMA)),
        TopicKind::Log => ("protobuf", foxglove_schema::<fg::Log>()),
        TopicKind::Scene | TopicKind::Frontiers => {
            ("protobuf", foxglove_schema::<fg::SceneUpdate>())
        }
        TopicKind::VlmRequest => ("json", json_schema("seeker.VlmRequest", VLM_REQUEST_SCHEMA)),
        TopicKind::VlmAnswer => ("json", json_schema("seeker.VlmAnswer", VLM_ANSWER_SCHEMA)),
        TopicKind::VlmLog => (
            "json",
            json_schema("seeker.VlmAnswerRecord", VLM_LOG_SCHEMA),
        ),
        TopicKind::Waypoint => ("json", json_schema("seeker.Waypoint", WAYPOINT_SCHEMA)),
        TopicKind::MissionStatus => (
            "json",
            json_schema("seeker.MissionStatus", MISSION_STATUS_SCHEMA),
        ),
        TopicKind::Task => ("json", json_schema("seeker.Task", TASK_SCHEMA)),
        TopicKind::SceneEvent => ("json", json_schema("seeker.SceneEvent", SCENE_EVENT_SCHEMA)),
    };
    ChannelSpec {
        topic: topic.to_owned(),
        message_encoding,
        schema,
    }
}

const HEARTBEAT_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.Heartbeat","type":"object","properties":{"stamp_ns":{"type":"integer"},"seq":{"type":"integer"},"service":{"type":"string"},"pid":{"type":"integer"},"state":{"type":"string","enum":["starting","running","stopping","unknown"]},"uptime_ns":{"type":"integer"}},"required":["stamp_ns","seq","service","pid","state","uptime_ns"]}"##;

const TRACE_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.SpanBatch","type":"object","properties":{"stamp_ns":{"type":"integer"},"seq":{"type":"integer"},"service":{"type":"string"},"pid":{"type":"integer"},"dropped":{"type":"integer"},"spans":{"type":"array","description":"[start_ns (wall, Unix epoch), dur_ns, entry index into the service's profile entries, flags (1 = failed)]","items":{"type":"array","items":{"type":"integer"},"minItems":4,"maxItems":4}}},"required":["stamp_ns","service","pid","spans"]}"##;

const VLM_REQUEST_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.VlmRequest","type":"object","properties":{"stamp_ns":{"type":"integer"},"request_id":{"type":"integer"},"kind":{"type":"integer","description":"1 next-room, 2 early-stop, 3 verify-target, 4 select-candidate, 5 pixel-goal"},"flags":{"type":"integer"},"graph_revision":{"type":"integer"},"image_seq":{"type":"integer"},"target":{"type":"string"},"attribute":{"type":"string"},"relation":{"type":"string"},"relation_object":{"type":"string"},"instruction":{"type":"string"},"subject_id":{"type":"integer"},"current_room":{"type":"integer"},"robot":{"type":"array","items":{"type":"number"}},"elapsed_s":{"type":"number"},"deadline_ms":{"type":"integer"},"candidates":{"type":"array","items":{"type":"object","properties":{"id":{"type":"integer"},"kind":{"type":"integer"},"ref_id":{"type":"integer"},"flags":{"type":"integer","description":"1 inner frontier, 2 current goal"},"x_m":{"type":"number"},"y_m":{"type":"number"},"geometry":{"type":"array","items":{"type":"number"}},"distance_m":{"type":"number"},"birth_frame_seq":{"type":"integer"},"unknown_m2":{"type":"number","description":"area of an inner frontier's enclosed pocket, 0 = not measured"}}}}},"required":["stamp_ns","request_id","kind","candidates"]}"##;

const VLM_LOG_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.VlmAnswerRecord","description":"One backend answer as the replay backend reads it (a line of vlm_answers.jsonl)","type":"object","properties":{"kind":{"type":"string","enum":["next_room","early_stop","verify_target","select_candidate","pixel_goal"]},"fingerprint":{"type":"string","description":"request fingerprint, 16 hex digits"},"request_id":{"type":"integer"},"text":{"type":"string","description":"the model's raw answer"},"error":{"type":"string","description":"the failure, when there was no answer"},"prompt_tokens":{"type":"integer"},"completion_tokens":{"type":"integer"},"latency_ms":{"type":"number"}},"required":["kind","fingerprint","request_id"]}"##;

const VLM_ANSWER_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.VlmAnswer","type":"object","properties":{"stamp_ns":{"type":"integer"},"request_id":{"type":"integer"},"kind":{"type":"integer"},"status":{"type":"integer","description":"1 ok, 2 invalid, 3 timeout, 4 backend error, 5 stale, 6 unsupported, 7 busy"},"choice":{"type":"integer"},"pixel":{"type":"array","items":{"type":"integer"}},"prefetched":{"type":"boolean"},"latency_ms":{"type":"number"},"confidence":{"type":"number"},"prompt_tokens":{"type":"integer"},"completion_tokens":{"type":"integer"},"backend":{"type":"string"},"reason":{"type":"string"}},"required":["stamp_ns","request_id","kind","status","choice"]}"##;

const WAYPOINT_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.Waypoint","type":"object","properties":{"stamp_ns":{"type":"integer"},"decision_id":{"type":"integer"},"kind":{"type":"integer","description":"1 explore, 2 approach target, 3 stop at target, 4 hold"},"ref_id":{"type":"integer"},"x_m":{"type":"number"},"y_m":{"type":"number"},"tolerance_m":{"type":"number"},"yaw_rad":{"type":["number","null"]},"policy":{"type":"string"},"source":{"type":"string"}},"required":["stamp_ns","decision_id","kind","x_m","y_m"]}"##;

const MISSION_STATUS_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.MissionStatus","type":"object","properties":{"stamp_ns":{"type":"integer"},"state":{"type":"integer","description":"1 idle, 2 driving, 3 arrived, 4 stopped at target, 5 stale input, 6 no path"},"decision_id":{"type":"integer"},"remaining_m":{"type":["number","null"]},"travelled_m":{"type":["number","null"]},"map_age_ms":{"type":["number","null"]},"pose_age_ms":{"type":["number","null"]}},"required":["stamp_ns","state"]}"##;

const TASK_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.Task","type":"object","properties":{"stamp_ns":{"type":"integer"},"episode_id":{"type":"integer"},"target":{"type":"string"},"attribute":{"type":"string"},"relation":{"type":"string"},"relation_object":{"type":"string"},"instruction":{"type":"string"},"max_time_s":{"type":"number"},"max_steps":{"type":"integer"}},"required":["stamp_ns","episode_id","target"]}"##;

const SCENE_EVENT_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.SceneEvent","type":"object","properties":{"stamp_ns":{"type":"integer"},"kind":{"type":"integer","description":"1 room finished, 2 new room, 3 target candidate"},"id":{"type":"integer"},"label":{"type":"string"},"position_m":{"type":"array","items":{"type":"number"}},"confidence":{"type":"number"},"revision":{"type":"integer"}},"required":["stamp_ns","kind","id"]}"##;

const CLOCK_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.ClockTick","type":"object","properties":{"stamp_ns":{"type":"integer"},"seq":{"type":"integer"},"sim_time_ns":{"type":"integer"},"real_time_factor":{"type":"number"}},"required":["stamp_ns","seq","sim_time_ns","real_time_factor"]}"##;

const PROFILE_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.ProfileReport","type":"object","$defs":{"entry":{"type":"object","properties":{"name":{"type":"string"},"count":{"type":"integer"},"errors":{"type":"integer"},"refused":{"type":"integer"},"proc_p50_ns":{"type":"integer"},"proc_p90_ns":{"type":"integer"},"proc_p99_ns":{"type":"integer"},"proc_max_ns":{"type":"integer"},"age_p50_ns":{"type":"integer"},"age_p90_ns":{"type":"integer"},"age_p99_ns":{"type":"integer"},"age_max_ns":{"type":"integer"},"missed":{"type":"integer"}}}},"properties":{"stamp_ns":{"type":"integer"},"seq":{"type":"integer"},"service":{"type":"string"},"pid":{"type":"integer"},"cpu_time_ns":{"type":"integer"},"max_rss_kb":{"type":"integer"},"total":{"$ref":"#/$defs/entry"},"entries":{"type":"array","items":{"$ref":"#/$defs/entry"}}},"required":["stamp_ns","service","pid","total","entries"]}"##;

const DETECTIONS_SCHEMA: &str = r##"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"seeker.Detections","type":"object","properties":{"stamp_ns":{"type":"integer"},"seq":{"type":"integer"},"frame_id":{"type":"string"},"image_seq":{"type":"integer"},"detections":{"type":"array","items":{"type":"object","properties":{"label":{"type":"string"},"instance_id":{"type":"integer"},"confidence":{"type":"number"},"x0_px":{"type":"integer"},"y0_px":{"type":"integer"},"x1_px":{"type":"integer"},"y1_px":{"type":"integer"},"mask_pixels":{"type":"integer"}}}}},"required":["stamp_ns","image_seq","detections"]}"##;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_default_topic_has_a_kind_and_a_schema() {
        for t in crate::config::DEFAULT_TOPICS {
            let kind = kind_of(t).unwrap_or_else(|| panic!("{t} has no kind"));
            let spec = channel_spec(t, kind);
            assert!(!spec.schema.data.is_empty(), "{t}");
        }
    }

    #[test]
    fn json_schemas_are_json() {
        for s in [
            HEARTBEAT_SCHEMA,
            CLOCK_SCHEMA,
            PROFILE_SCHEMA,
            TRACE_SCHEMA,
            VLM_REQUEST_SCHEMA,
            VLM_ANSWER_SCHEMA,
            VLM_LOG_SCHEMA,
            WAYPOINT_SCHEMA,
            MISSION_STATUS_SCHEMA,
            TASK_SCHEMA,
            SCENE_EVENT_SCHEMA,
            DETECTIONS_SCHEMA,
        ] {
            serde_json::from_str::<serde_json::Value>(s).unwrap();
        }
    }

    #[test]
    fn images_use_the_foxglove_raw_image_schema() {
        let s = channel_spec("sensor/depth", TopicKind::Depth).schema;
        assert_eq!(s.name, "foxglove.RawImage");
        assert_eq!(s.encoding, "protobuf");
    }
}
