//! Pins the shared-memory layout of every message. A failure here is a protocol break: bump the
//! type's version (`seeker.<Name>.v<N+1>` and its `SCHEMA_VERSION`) instead of editing the numbers.

use core::mem::{align_of, offset_of, size_of};

use iceoryx2::prelude::ZeroCopySend;
use ipc_types::frontier::Frontier;
use ipc_types::*;

fn pin<T: ZeroCopySend>(size: usize, align: usize, type_name: &str) {
    let name = core::any::type_name::<T>();
    assert_eq!(
        size_of::<T>(),
        size,
        "protocol break: size of {name} changed; bump the version"
    );
    assert_eq!(
        align_of::<T>(),
        align,
        "protocol break: alignment of {name} changed; bump the version"
    );
    // SAFETY: type_name only returns a static string.
    assert_eq!(
        unsafe { <T as ZeroCopySend>::type_name() },
        type_name,
        "protocol break: type name of {name} changed"
    );
}

macro_rules! offsets {
    ($t:ty { $($field:ident : $off:expr),* $(,)? }) => {
        $(assert_eq!(
            offset_of!($t, $field), $off,
            "protocol break: offset of {}::{} changed; bump the version", stringify!($t), stringify!($field)
        );)*
    };
}

#[test]
fn the_common_header_layout_is_pinned() {
    pin::<MsgHeader>(88, 8, "seeker.MsgHeader.v1");
    offsets!(MsgHeader {
        schema_version: 0,
        flags: 4,
        seq: 8,
        stamp_ns: 16,
        frame_id: 24,
        robot_id: 56
    });
    pin::<Name>(32, 1, "seeker.Name.v1");
}

#[test]
fn pose_and_motion_layouts_are_pinned() {
    pin::<Pose3>(56, 8, "seeker.Pose3.v1");
    offsets!(Pose3 {
        x_m: 0,
        y_m: 8,
        z_m: 16,
        qw: 24,
        qx: 32,
        qy: 40,
        qz: 48
    });
    pin::<Twist2>(24, 8, "seeker.Twist2.v1");
    pin::<PoseStamped>(144, 8, "seeker.PoseStamped.v1");
    offsets!(PoseStamped {
        header: 0,
        pose_world_base: 88
    });
    pin::<Odometry>(168, 8, "seeker.Odometry.v1");
    offsets!(Odometry {
        header: 0,
        pose_world_base: 88,
        twist_base: 144
    });
    pin::<VelocityCommand>(112, 8, "seeker.VelocityCommand.v1");
    offsets!(VelocityCommand {
        header: 0,
        twist_base: 88
    });
}

#[test]
fn image_layouts_are_pinned() {
    pin::<CameraIntrinsics>(40, 8, "seeker.CameraIntrinsics.v1");
    offsets!(CameraIntrinsics {
        width: 0,
        height: 4,
        fx_px: 8,
        fy_px: 16,
        cx_px: 24,
        cy_px: 32
    });
    pin::<DepthImage>(192, 8, "seeker.DepthImage.v1");
    offsets!(DepthImage {
        header: 0,
        camera: 88,
        pose_world_camera: 128,
        min_range_m: 184,
        max_range_m: 188
    });
    pin::<RgbImage>(192, 8, "seeker.RgbImage.v1");
    offsets!(RgbImage {
        header: 0,
        camera: 88,
        pose_world_camera: 128,
        stride_bytes: 184
    });
}

#[test]
fn grid_frontier_and_scan_layouts_are_pinned() {
    pin::<GridMap>(136, 8, "seeker.GridMap.v1");
    offsets!(GridMap {
        header: 0,
        width: 88,
        height: 92,
        layer_count: 96,
        resolution_m: 104,
        origin_x_m: 112,
        origin_y_m: 120,
        layer_kinds: 128,
    });
    pin::<Frontier>(32, 8, "seeker.Frontier.v1");
    offsets!(Frontier {
        id: 0,
        size_cells: 4,
        center_x_m: 8,
        center_y_m: 16,
        birth_frame_seq: 24
    });
    pin::<FrontierList>(96, 8, "seeker.FrontierList.v1");
    offsets!(FrontierList {
        header: 0,
        count: 88
    });
    pin::<LaserScan>(168, 8, "seeker.LaserScan.v1");
    offsets!(LaserScan {
        header: 0,
        pose_world_sensor: 88,
        angle_min_rad: 144,
        angle_increment_rad: 148,
        range_min_m: 152,
        range_max_m: 156,
        count: 160,
    });
}

#[test]
fn system_layouts_are_pinned() {
    pin::<Heartbeat>(136, 8, "seeker.Heartbeat.v1");
    offsets!(Heartbeat {
        header: 0,
        service: 88,
        pid: 120,
        state: 124,
        uptime_ns: 128
    });
    pin::<Control>(136, 8, "seeker.Control.v1");
    offsets!(Control {
        header: 0,
        command: 88,
        target: 96,
        arg: 128
    });
    pin::<StepDone>(152, 8, "seeker.StepDone.v1");
    offsets!(StepDone {
        header: 0,
        service: 88,
        t_ns: 120,
        next_due_ns: 128,
        published_topics: 136,
        input_topics: 144
    });
    pin::<ClockTick>(104, 8, "seeker.ClockTick.v1");
    offsets!(ClockTick {
        header: 0,
        sim_time_ns: 88,
        real_time_factor: 96
    });
    pin::<ProfileEntry>(128, 8, "seeker.ProfileEntry.v2");
    offsets!(ProfileEntry {
        name: 0,
        count: 32,
        errors: 40,
        refused: 48,
        proc_p50_ns: 56,
        age_max_ns: 112,
        missed: 120
    });
    pin::<ProfileReport>(2320, 8, "seeker.ProfileReport.v2");
    offsets!(ProfileReport {
        header: 0,
        service: 88,
        pid: 120,
        entry_count: 124,
        cpu_time_ns: 128,
        max_rss_kb: 136,
        total: 144,
        entries: 272,
    });
    pin::<RawBytes>(112, 8, "seeker.RawBytes.v1");
    offsets!(RawBytes {
        header: 0,
        len: 88,
        sent_mono_ns: 96,
        checksum: 104
    });
}

#[test]
fn schema_versions_start_at_one() {
    assert_eq!(DepthImage::SCHEMA_VERSION, 1);
    assert_eq!(GridMap::SCHEMA_VERSION, 1);
    assert_eq!(Heartbeat::SCHEMA_VERSION, 1);
}

#[test]
fn slice_lengths_follow_the_header_layout_fields() {
    let d = DepthImage {
        camera: CameraIntrinsics {
            width: 640,
            height: 480,
            ..Default::default()
        },
        ..Default::default()
    };
    assert_eq!(d.expected_len(), 640 * 480);
    let r = RgbImage {
        camera: CameraIntrinsics {
            width: 640,
            height: 480,
            ..Default::default()
        },
        stride_bytes: 1920,
        ..Default::default()
    };
    assert_eq!(r.expected_len(), 1920 * 480);
    let g = GridMap {
        width: 1344,
        height: 1344,
        layer_count: 2,
        ..Default::default()
    };
    assert_eq!(g.expected_len(), 2 * 1344 * 1344);
    assert_eq!(
        FrontierList {
            count: 32,
            ..Default::default()
        }
        .expected_len(),
        32
    );
    assert_eq!(
        LaserScan {
            count: 720,
            ..Default::default()
        }
        .expected_len(),
        720
    );
}

#[test]
fn detection_layouts_are_pinned() {
    pin::<Detection>(64, 4, "seeker.Detection.v1");
    offsets!(Detection {
        label: 0,
        instance_id: 32,
        confidence: 36,
        x0_px: 40,
        y1_px: 52,
        mask_pixels: 56
    });
    pin::<Detections>(104, 8, "seeker.Detections.v1");
    offsets!(Detections {
        header: 0,
        image_seq: 88,
        count: 96
    });
    pin::<InstanceMask>(104, 8, "seeker.InstanceMask.v1");
    offsets!(InstanceMask {
        header: 0,
        image_seq: 88,
        width: 96,
        height: 100
    });
}

#[test]
fn the_graph_vlm_and_mission_layouts_are_pinned() {
    pin::<Text>(256, 1, "seeker.Text.v1");
    pin::<SceneElement>(128, 8, "seeker.SceneElement.v1");
    offsets!(SceneElement {
        kind: 0,
        flags: 4,
        id: 8,
        parent: 12,
        edge_kind: 16,
        count: 20,
        label: 24,
        confidence: 56,
        area_m2: 60,
        center_m: 64,
        min_m: 76,
        max_m: 88,
        best_view_seq: 104,
        first_seen_ns: 112
    });
    pin::<SceneGraph>(120, 8, "seeker.SceneGraph.v1");
    offsets!(SceneGraph {
        header: 0,
        revision: 88,
        count: 96,
        room_count: 100,
        viewpoint_count: 104,
        object_count: 108,
        edge_count: 112,
        current_room: 116
    });
    pin::<SceneEvent>(152, 8, "seeker.SceneEvent.v1");
    offsets!(SceneEvent {
        header: 0,
        kind: 88,
        id: 92,
        label: 96,
        position_m: 128,
        confidence: 140,
        revision: 144
    });
    pin::<VlmCandidate>(56, 8, "seeker.VlmCandidate.v2");
    offsets!(VlmCandidate {
        id: 0,
        kind: 4,
        ref_id: 8,
        flags: 12,
        x_m: 16,
        y_m: 20,
        geometry: 24,
        distance_m: 36,
        birth_frame_seq: 40,
        unknown_m2: 48
    });
    pin::<VlmRequest>(536, 8, "seeker.VlmRequest.v1");
    offsets!(VlmRequest {
        header: 0,
        request_id: 88,
        kind: 96,
        flags: 100,
        graph_revision: 104,
        image_seq: 112,
        target: 120,
        attribute: 152,
        relation: 184,
        relation_object: 216,
        instruction: 248,
        subject_id: 504,
        current_room: 508,
        robot_x_m: 512,
        robot_y_m: 516,
        robot_yaw_rad: 520,
        elapsed_s: 524,
        deadline_ms: 528,
        count: 532
    });
    pin::<VlmAnswer>(424, 8, "seeker.VlmAnswer.v1");
    offsets!(VlmAnswer {
        header: 0,
        request_id: 88,
        kind: 96,
        status: 100,
        choice: 104,
        pixel_x: 108,
        pixel_y: 112,
        prefetched: 116,
        latency_ms: 120,
        confidence: 124,
        prompt_tokens: 128,
        completion_tokens: 132,
        backend: 136,
        reason: 168
    });
    pin::<Task>(488, 8, "seeker.Task.v1");
    offsets!(Task {
        header: 0,
        episode_id: 88,
        target: 96,
        attribute: 128,
        relation: 160,
        relation_object: 192,
        instruction: 224,
        max_time_s: 480,
        max_steps: 484
    });
    pin::<Waypoint>(192, 8, "seeker.Waypoint.v1");
    offsets!(Waypoint {
        header: 0,
        decision_id: 88,
        kind: 96,
        ref_id: 100,
        x_m: 104,
        y_m: 112,
        tolerance_m: 120,
        yaw_rad: 124,
        policy: 128,
        source: 160
    });
    pin::<MissionStatus>(120, 8, "seeker.MissionStatus.v1");
    offsets!(MissionStatus {
        header: 0,
        state: 88,
        decision_id: 96,
        remaining_m: 104,
        travelled_m: 108,
        map_age_ms: 112,
        pose_age_ms: 116
    });
}

#[test]
fn the_trace_layouts_are_pinned() {
    pin::<Span>(16, 8, "seeker.Span.v1");
    offsets!(Span {
        start_ns: 0,
        dur_ns: 8,
        entry: 12,
        flags: 14
    });
    pin::<SpanBatch>(136, 8, "seeker.SpanBatch.v1");
    offsets!(SpanBatch {
        header: 0,
        service: 88,
        pid: 120,
        count: 124,
        dropped: 128
    });
    assert_eq!(SPAN_BATCH_MAX, 4096);
}

#[test]
fn the_log_layout_is_pinned() {
    pin::<LogRecord>(416, 8, "seeker.LogRecord.v1");
    offsets!(LogRecord {
        header: 0,
        level: 88,
        line: 92,
        service: 96,
        target: 128,
        message: 160
    });
}

#[test]
fn the_fault_command_layout_is_pinned() {
    pin::<FaultCommand>(208, 8, "seeker.FaultCommand.v1");
    offsets!(FaultCommand {
        header: 0,
        fault_id: 88,
        kind: 92,
        target: 96,
        topic: 128,
        mode: 160,
        probability: 168,
        delay_ms: 176,
        duration_ms: 184,
        value: 192,
        seed: 200
    });
}
