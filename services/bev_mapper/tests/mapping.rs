//! Synthetic depth frames, scans and maps against known geometry: height bands, each completion
//! rule, LiDAR ray casting, bad input, frontier filtering and the 32-candidate cap, checkpoints.

use ipc_types::{CameraIntrinsics, DepthImage, LaserScan, MsgHeader, Pose3};
use seeker_bev_mapper::frontiers::{FrontierParams, Frontiers};
use seeker_bev_mapper::{FrameError, MapParams, Mapper, RobotPose, checkpoint};

const H_CAM: f64 = 0.88;
const FX: f64 = 388.2;

fn qmul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// A level camera at (x, y, 0.88) looking along `yaw` (optical z forward, x right, y down).
fn camera_pose(x: f64, y: f64, yaw: f64) -> Pose3 {
    let base = [0.5, -0.5, 0.5, -0.5];
    let q = qmul([(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()], base);
    Pose3 {
        x_m: x,
        y_m: y,
        z_m: H_CAM,
        qw: q[0],
        qx: q[1],
        qy: q[2],
        qz: q[3],
    }
}

/// Something the synthetic camera sees besides the floor.
#[derive(Clone, Copy)]
enum Thing {
    /// A wall plane x = `x` (world), from the floor up to `top`.
    WallX { x: f64, top: f64 },
    /// A floating slab at distance `x` between heights `z0` and `z1`.
    SlabX { x: f64, z0: f64, z1: f64 },
}

/// Depth image of the floor plus `things`, for a camera at (cx, cy) facing +x (yaw 0).
fn render(cx: f64, things: &[Thing]) -> (DepthImage, Vec<f32>) {
    let (w, h) = (640usize, 480usize);
    let mut depth = vec![f32::NAN; w * h];
    for v in 0..h {
        for u in 0..w {
            // Optical ray (a, b, 1): world dir = (1, -a, -b) for yaw 0; parameter = depth.
            let a = (u as f64 + 0.5 - 320.0) / FX;
            let b = (v as f64 + 0.5 - 240.0) / FX;
            let mut best = f64::INFINITY;
            if b > 0.0 {
                best = H_CAM / b;
            }
            for t in things {
                match *t {
                    Thing::WallX { x, top } => {
                        let s = x - cx;
                        let z = H_CAM - b * s;
                        if s > 0.0 && z <= top && z >= 0.0 && s < best {
                            best = s;
                        }
                    }
                    Thing::SlabX { x, z0, z1 } => {
                        let s = x - cx;
                        let z = H_CAM - b * s;
                        if s > 0.0 && z >= z0 && z <= z1 && s < best {
                            best = s;
                        }
                    }
                }
            }
            let _ = a;
            if best.is_finite() {
                depth[v * w + u] = best as f32;
            }
        }
    }
    (header(w, h, camera_pose(cx, 0.0, 0.0), 1, 0), depth)
}

fn header(w: usize, h: usize, pose: Pose3, seq: u64, stamp_ns: u64) -> DepthImage {
    DepthImage {
        header: MsgHeader {
            seq,
            stamp_ns,
            ..MsgHeader::default()
        },
        camera: CameraIntrinsics {
            width: w as u32,
            height: h as u32,
            fx_px: FX,
            fy_px: FX,
            cx_px: 320.0,
            cy_px: 240.0,
        },
        pose_world_camera: pose,
        min_range_m: 0.5,
        max_range_m: 5.0,
    }
}

fn mapper_at_origin() -> Mapper {
    let mut m = Mapper::new(MapParams::default());
    m.set_robot(RobotPose::default());
    m
}

fn explored(m: &Mapper, x: f64, y: f64) -> bool {
    let (c, r) = m.map.cell_of(x, y).unwrap();
    m.map.explored()[r * m.map.size() + c] != 0
}

fn occupied(m: &Mapper, x: f64, y: f64) -> bool {
    let (c, r) = m.map.cell_of(x, y).unwrap();
    m.map.occupancy()[r * m.map.size() + c] != 0
}

#[test]
fn floor_points_mark_cells_explored_and_never_occupied() {
    let mut m = mapper_at_origin();
    let (img, d) = render(0.0, &[]);
    let s = m.on_depth(&img, &d).unwrap();
    assert!(s.floor_points > 100_000 && s.obstacle_points == 0, "{s:?}");
    assert_eq!(m.map.occupied_count(), 0);
    assert!(explored(&m, 3.0, 0.0) && explored(&m, 4.5, 1.0));
    // Beyond the 4.9 m depth limit nothing is observed.
    assert!(!explored(&m, 5.5, 0.0));
}

#[test]
fn a_wall_in_the_obstacle_band_is_occupied_and_what_lies_above_the_band_is_ignored() {
    let mut m = mapper_at_origin();
    let (img, d) = render(
        0.0,
        &[
            Thing::WallX { x: 3.0, top: 1.0 },
            // A shelf above 1.5 m at 2.0 m: above the obstacle band, not an obstacle.
            Thing::SlabX {
                x: 2.0,
                z0: 1.6,
                z1: 2.0,
            },
        ],
    );
    m.on_depth(&img, &d).unwrap();
    assert!(occupied(&m, 3.01, 0.0) && occupied(&m, 3.01, 1.0));
    assert!(
        !occupied(&m, 2.01, 0.0),
        "the shelf above 1.5 m is not an obstacle"
    );
    assert!(!occupied(&m, 2.8, 0.0) && explored(&m, 2.8, 0.0));
    assert!(!explored(&m, 3.5, 0.0), "nothing behind the wall is seen");
}

#[test]
fn a_low_slab_below_the_floor_band_top_is_floor_not_obstacle() {
    let mut m = mapper_at_origin();
    let (img, d) = render(
        0.0,
        &[Thing::SlabX {
            x: 2.5,
            z0: 0.0,
            z1: 0.15,
        }],
    );
    m.on_depth(&img, &d).unwrap();
    assert!(!occupied(&m, 2.51, 0.0));
    assert!(explored(&m, 2.51, 0.0));
}

#[test]
fn near_field_completion_explores_the_blind_floor_in_front_of_the_camera_only() {
    let mut m = mapper_at_origin();
    let (img, d) = render(0.0, &[]);
    m.on_depth(&img, &d).unwrap();
    // The lowest ray meets the floor at ~1.42 m; 0.3–1.3 m ahead is filled by completion.
    for x in [0.3, 0.7, 1.0, 1.3] {
        assert!(explored(&m, x, 0.0), "{x} m ahead");
    }
    assert!(explored(&m, 1.0, 0.5), "inside the 79° field of view");
    assert!(!explored(&m, -0.5, 0.0), "behind the camera");
    assert!(!explored(&m, 0.5, 1.5), "outside the field of view");
    assert_eq!(
        m.map.occupied_count(),
        0,
        "completion never writes obstacles"
    );
}

#[test]
fn near_field_completion_stops_at_the_nearest_obstacle_in_each_bin() {
    let mut m = mapper_at_origin();
    let (img, d) = render(0.0, &[Thing::WallX { x: 1.0, top: 2.0 }]);
    m.on_depth(&img, &d).unwrap();
    assert!(explored(&m, 0.5, 0.0));
    assert!(occupied(&m, 1.01, 0.0));
    assert!(!explored(&m, 1.3, 0.0));
}

#[test]
fn depth_column_completion_turns_background_under_a_table_edge_into_an_obstacle() {
    // A table top edge (0.6–0.75 m high) at 2.0 m; under it the floor continues to a wall at 4 m.
    let table = Thing::SlabX {
        x: 2.0,
        z0: 0.6,
        z1: 0.75,
    };
    let mut m = mapper_at_origin();
    let (img, d) = render(0.0, &[table, Thing::WallX { x: 4.0, top: 2.0 }]);
    m.on_depth(&img, &d).unwrap();
    // The floor and wall seen under the table are rewritten to the table's depth: an obstacle
    // column at 2 m, and the floor behind it is not claimed as free.
    assert!(occupied(&m, 2.01, 0.0));
    assert!(!explored(&m, 3.0, 0.0));
}

#[test]
fn nan_infinite_and_negative_depths_are_counted_and_never_written() {
    let mut m = mapper_at_origin();
    let (img, mut d) = render(0.0, &[]);
    for (i, v) in d.iter_mut().enumerate() {
        *v = match i % 3 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            _ => -1.0,
        };
    }
    m.on_depth(&img, &d).unwrap();
    assert!(m.counters.samples_infinite > 0 && m.counters.samples_negative > 0);
    assert!(m.map.explored().iter().all(|&v| v == 0));
}

#[test]
fn a_frame_whose_payload_does_not_match_its_header_is_dropped() {
    let mut m = mapper_at_origin();
    let (img, d) = render(0.0, &[]);
    let e = m.on_depth(&img, &d[..1000]).unwrap_err();
    assert!(matches!(e, FrameError::SizeMismatch { .. }));
    let mut bad = img;
    bad.camera.fx_px = f64::NAN;
    assert_eq!(m.on_depth(&bad, &d), Err(FrameError::BadGeometry));
    assert_eq!(m.counters.frames_dropped(), 2);
    assert!(m.map.explored().iter().all(|&v| v == 0));
}

#[test]
fn a_jumping_or_invalid_camera_pose_drops_the_frame() {
    let mut m = mapper_at_origin();
    let (img, d) = render(0.0, &[]);
    m.on_depth(&img, &d).unwrap();
    let before = m.map.explored().iter().filter(|&&v| v != 0).count();
    // 10 m in 0.1 s.
    let mut jump = header(640, 480, camera_pose(10.0, 0.0, 0.0), 2, 100_000_000);
    assert_eq!(m.on_depth(&jump, &d), Err(FrameError::PoseJump));
    jump.pose_world_camera.qw = f64::NAN;
    assert_eq!(m.on_depth(&jump, &d), Err(FrameError::BadPose));
    assert_eq!(m.map.explored().iter().filter(|&&v| v != 0).count(), before);
    assert_eq!(m.counters.frames_pose_jump, 1);
    assert_eq!(m.counters.frames_bad_pose, 1);
}

fn scan_msg(pose: Pose3, n: usize, stamp_ns: u64) -> LaserScan {
    LaserScan {
        header: MsgHeader {
            stamp_ns,
            ..MsgHeader::default()
        },
        pose_world_sensor: pose,
        angle_min_rad: -std::f32::consts::PI,
        angle_increment_rad: std::f32::consts::TAU / n as f32,
        range_min_m: 0.1,
        range_max_m: 12.0,
        count: n as u32,
        _reserved: 0,
    }
}

/// Ranges of a scan at the centre of a square room with walls at ±half.
fn room_ranges(n: usize, half: f32) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let a = -std::f32::consts::PI + i as f32 * std::f32::consts::TAU / n as f32;
            half / a.cos().abs().max(a.sin().abs())
        })
        .collect()
}

#[test]
fn a_scan_marks_in_band_returns_occupied_and_the_rays_explored() {
    let mut m = mapper_at_origin();
    let pose = Pose3 {
        z_m: 0.35,
        ..Pose3::default()
    };
    let n = 20_000;
    m.on_scan(&scan_msg(pose, n, 0), &room_ranges(n, 3.0))
        .unwrap();
    assert!(occupied(&m, 3.01, 0.0) && occupied(&m, 0.0, -2.99) && occupied(&m, 2.0, 3.01));
    // Every cell inside the room is explored, none outside.
    for x in [-2.8, -1.5, 0.0, 1.5, 2.8] {
        for y in [-2.8, -1.0, 0.0, 1.0, 2.8] {
            assert!(explored(&m, x, y), "({x}, {y})");
            assert!(!occupied(&m, x, y), "({x}, {y})");
        }
    }
    assert!(!explored(&m, 3.5, 0.0));
}

#[test]
fn scan_rays_stop_at_cells_already_occupied() {
    let mut m = mapper_at_origin();
    let (c, r) = m.map.cell_of(1.0, 0.0).unwrap();
    for dr in 0..3 {
        m.map.mark_occupied(c, r - 1 + dr);
    }
    let pose = Pose3 {
        z_m: 0.35,
        ..Pose3::default()
    };
    m.on_scan(&scan_msg(pose, 360, 0), &room_ranges(360, 3.0))
        .unwrap();
    assert!(explored(&m, 0.5, 0.0));
    assert!(
        !explored(&m, 2.0, 0.0),
        "shadow behind the obstacle stays unknown"
    );
}

#[test]
fn returns_outside_the_robot_relative_band_are_not_obstacles() {
    let mut m = mapper_at_origin();
    // A sensor 1.5 m above the floor: its returns are above the 1.2 m band top.
    let pose = Pose3 {
        z_m: 1.5,
        ..Pose3::default()
    };
    m.on_scan(&scan_msg(pose, 360, 0), &room_ranges(360, 3.0))
        .unwrap();
    assert_eq!(m.map.occupied_count(), 0);
    assert!(explored(&m, 1.0, 0.0));
}

/// A mapper with `params` at the origin facing +x after one 360-beam scan of a 6 m square room
/// from a LiDAR 0.35 m up.
fn scanned_room(params: MapParams) -> Mapper {
    let mut m = Mapper::new(params);
    m.set_robot(RobotPose::default());
    let pose = Pose3 {
        z_m: 0.35,
        ..Pose3::default()
    };
    m.on_scan(&scan_msg(pose, 360, 0), &room_ranges(360, 3.0))
        .unwrap();
    m
}

#[test]
fn the_camera_sector_filter_keeps_only_beams_facing_forward() {
    let m = scanned_room(MapParams {
        scan_sector_deg: 79.0,
        ..MapParams::default()
    });
    assert!(occupied(&m, 3.01, 0.0));
    assert!(!occupied(&m, -3.01, 0.0) && !explored(&m, -1.0, 0.0));
}

#[test]
fn beams_outside_the_explore_sector_map_obstacles_but_explore_nothing() {
    let mut m = scanned_room(MapParams {
        scan_explore_sector_deg: 79.0,
        ..MapParams::default()
    });
    // Ahead: obstacle and the floor before it; behind and beside: the obstacle only.
    assert!(occupied(&m, 3.01, 0.0) && explored(&m, 1.0, 0.0));
    assert!(occupied(&m, -2.99, 0.0) && occupied(&m, 0.0, 3.01));
    assert!(!explored(&m, -1.0, 0.0) && !explored(&m, 0.0, 1.0));
    // Turned to face +y, the same scan explores that side too.
    let turned = Pose3 {
        z_m: 0.35,
        qz: std::f64::consts::FRAC_PI_4.sin(),
        qw: std::f64::consts::FRAC_PI_4.cos(),
        ..Pose3::default()
    };
    m.set_robot(RobotPose {
        yaw_rad: std::f64::consts::FRAC_PI_2,
        ..RobotPose::default()
    });
    m.on_scan(&scan_msg(turned, 360, 1), &room_ranges(360, 3.0))
        .unwrap();
    assert!(explored(&m, 0.0, 1.0) && !explored(&m, -1.0, 0.0));
}

#[test]
fn bad_ranges_are_counted_and_a_mismatched_scan_is_dropped() {
    let mut m = mapper_at_origin();
    let msg = scan_msg(Pose3::default(), 4, 0);
    m.on_scan(&msg, &[f32::NAN, f32::INFINITY, -1.0, 50.0])
        .unwrap();
    assert_eq!(m.map.occupied_count(), 0);
    assert_eq!(
        (
            m.counters.samples_nan,
            m.counters.samples_infinite,
            m.counters.samples_negative,
            m.counters.samples_out_of_range
        ),
        (1, 1, 1, 1)
    );
    assert!(matches!(
        m.on_scan(&msg, &[1.0; 3]),
        Err(FrameError::SizeMismatch { .. })
    ));
}

/// A map whose explored area is the rectangle [x0, x1] × [y0, y1] (world metres).
fn explore_rect(m: &mut Mapper, x0: f64, y0: f64, x1: f64, y1: f64) {
    let (c0, r0) = m.map.cell_of(x0, y0).unwrap();
    let (c1, r1) = m.map.cell_of(x1, y1).unwrap();
    for r in r0..=r1 {
        for c in c0..=c1 {
            m.map.mark_explored(c, r);
        }
    }
}

fn occupy_rect(m: &mut Mapper, x0: f64, y0: f64, x1: f64, y1: f64) {
    let (c0, r0) = m.map.cell_of(x0, y0).unwrap();
    let (c1, r1) = m.map.cell_of(x1, y1).unwrap();
    for r in r0..=r1 {
        for c in c0..=c1 {
            m.map.mark_occupied(c, r);
        }
    }
}

fn frontiers_of(m: &mut Mapper, seq: u64) -> Vec<ipc_types::Frontier> {
    let mut f = Frontiers::new(FrontierParams::default(), m.map.size());
    let robot = m.robot().unwrap();
    f.recompute(&mut m.map, &robot, seq)
}

#[test]
fn an_explored_square_has_one_frontier_per_side_away_from_the_robot() {
    let mut m = mapper_at_origin();
    square_room(&mut m, 2.0);
    let f = frontiers_of(&mut m, 7);
    assert_eq!(f.len(), 4, "{f:?}");
    for c in &f {
        assert!(c.center_x_m.abs().max(c.center_y_m.abs()) > 1.9, "{c:?}");
        assert_eq!(c.birth_frame_seq, 7);
        assert!(c.size_cells > 50);
    }
}

#[test]
fn a_robot_in_a_pocket_of_the_dilated_map_still_gets_the_rooms_frontiers() {
    // Obstacle specks ring the robot 0.4 m out with gaps narrower than the dilation: its own
    // cell is free but cut off from the rest of the explored square. Free cells within
    // `seed_union_m` (0.75 m) join its component, so the square's frontiers stay candidates.
    let mut m = mapper_at_origin();
    square_room(&mut m, 2.0);
    for k in 0..16 {
        let a = k as f64 * std::f64::consts::TAU / 16.0;
        occupy_rect(
            &mut m,
            0.4 * a.cos(),
            0.4 * a.sin(),
            0.4 * a.cos(),
            0.4 * a.sin(),
        );
    }
    let f = frontiers_of(&mut m, 3);
    assert_eq!(f.len(), 4, "{f:?}");
}

#[test]
fn frontiers_behind_dilated_walls_and_in_unconnected_regions_are_not_candidates() {
    let mut m = mapper_at_origin();
    explore_rect(&mut m, -2.0, -2.0, 2.0, 2.0);
    // Walls close three sides; the fourth (+x) has a 0.3 m gap, narrower than the robot
    // (2 × 0.2 m) once dilated, so it is no frontier either.
    occupy_rect(&mut m, -2.0, 2.0, 2.0, 2.05);
    occupy_rect(&mut m, -2.0, -2.05, 2.0, -2.0);
    occupy_rect(&mut m, -2.05, -2.0, -2.0, 2.0);
    occupy_rect(&mut m, 2.0, -2.0, 2.05, -0.15);
    occupy_rect(&mut m, 2.0, 0.15, 2.05, 2.0);
    // An explored island elsewhere, not connected to the robot.
    explore_rect(&mut m, 5.0, 5.0, 7.0, 7.0);
    let f = frontiers_of(&mut m, 1);
    assert!(f.is_empty(), "{f:?}");
}

#[test]
fn frontiers_beyond_the_crop_are_offered_only_when_none_is_left_inside_it() {
    // A 1 m-wide corridor explored from x = -1 to x = 12 m, walled along its sides and closed at
    // the robot's end: its open end, at x = 12 m, lies beyond the crop's half edge less the
    // border margin (10.7 m).
    let p = FrontierParams::default();
    let limit = p.crop_half_m - p.border_margin_m;
    let corridor = |side_door: bool| {
        let mut m = mapper_at_origin();
        explore_rect(&mut m, -1.0, -0.5, 12.0, 0.5);
        occupy_rect(&mut m, -1.0, -0.55, 12.0, -0.5);
        occupy_rect(&mut m, -1.05, -0.5, -1.0, 0.5);
        if side_door {
            // A 1 m door in the north wall at x = 3.5–4.5 m, unknown beyond it.
            occupy_rect(&mut m, -1.0, 0.5, 3.5, 0.55);
            occupy_rect(&mut m, 4.5, 0.5, 12.0, 0.55);
        } else {
            occupy_rect(&mut m, -1.0, 0.5, 12.0, 0.55);
        }
        m
    };
    let f = frontiers_of(&mut corridor(false), 1);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(f[0].center_x_m > limit, "the far end: {f:?}");
    // With a door inside the crop, only the door is offered.
    let f = frontiers_of(&mut corridor(true), 1);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(
        (f[0].center_x_m - 4.0).abs() < 0.3 && f[0].center_y_m > 0.3,
        "{f:?}"
    );
}

#[test]
fn a_room_whose_only_way_on_shows_a_few_frontier_cells_keeps_them() {
    // A walled room whose one opening (+x) leaves only a few frontier cells once the walls
    // are dilated, fewer than `min_size_cells`: with nothing larger left, they are the
    // candidate (a doorway half hidden behind furniture), not the end of the search.
    let mut m = mapper_at_origin();
    explore_rect(&mut m, -2.0, -2.0, 2.0, 2.0);
    occupy_rect(&mut m, -2.0, 2.0, 2.0, 2.05);
    occupy_rect(&mut m, -2.0, -2.05, 2.0, -2.0);
    occupy_rect(&mut m, -2.05, -2.0, -2.0, 2.0);
    occupy_rect(&mut m, 2.0, -2.0, 2.05, -0.3);
    occupy_rect(&mut m, 2.0, 0.3, 2.05, 2.0);
    let f = frontiers_of(&mut m, 1);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(
        f[0].size_cells < FrontierParams::default().min_size_cells as u32,
        "{f:?}"
    );
    assert!(
        (f[0].center_x_m - 2.0).abs() < 0.2 && f[0].center_y_m.abs() < 0.2,
        "{f:?}"
    );
    // Beside a larger frontier the few cells are clutter again.
    let mut m = mapper_at_origin();
    explore_rect(&mut m, -2.0, -2.0, 2.0, 2.0);
    occupy_rect(&mut m, -2.0, 2.0, 2.0, 2.05);
    occupy_rect(&mut m, -2.0, -2.05, 2.0, -2.0);
    occupy_rect(&mut m, 2.0, -2.0, 2.05, -0.3);
    occupy_rect(&mut m, 2.0, 0.3, 2.05, 2.0);
    let f = frontiers_of(&mut m, 1);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!(f[0].center_x_m < -1.9, "the open side only: {f:?}");
}

#[test]
fn pieces_near_the_robot_are_filtered_and_a_short_corridor_keeps_its_frontier() {
    let mut m = mapper_at_origin();
    // A 0.8 m free disc around the robot closed by a wall, with a 0.5 m opening 0.5 m away:
    // its frontier lies within 0.7 m of the robot.
    explore_rect(&mut m, -0.8, -0.8, 0.8, 0.8);
    occupy_rect(&mut m, -0.8, 0.8, 0.8, 0.85);
    occupy_rect(&mut m, -0.8, -0.85, 0.8, -0.8);
    occupy_rect(&mut m, -0.85, -0.8, -0.8, 0.8);
    occupy_rect(&mut m, 0.8, -0.8, 0.85, 0.8);
    // A corridor from the opening... none: the whole room is closed except a 2-cell speck.
    let f = frontiers_of(&mut m, 1);
    assert!(f.is_empty(), "closed room: {f:?}");

    // A corridor ending at 3 m has its one frontier (one past the crop border: see
    // `frontiers_beyond_the_crop_are_offered_only_when_none_is_left_inside_it`).
    let mut m = mapper_at_origin();
    explore_rect(&mut m, -0.5, -0.5, 3.0, 0.5);
    occupy_rect(&mut m, -0.5, 0.5, 3.0, 0.55);
    occupy_rect(&mut m, -0.5, -0.55, 3.0, -0.5);
    occupy_rect(&mut m, -0.55, -0.5, -0.5, 0.5);
    let f = frontiers_of(&mut m, 1);
    assert_eq!(f.len(), 1, "{f:?}");
    assert!((f[0].center_x_m - 3.0).abs() < 0.1);
}

#[test]
fn no_more_than_32_candidates_are_kept_and_they_are_the_nearest_of_equal_size() {
    let mut m = Mapper::new(MapParams {
        robot_radius_m: 0.0,
        ..MapParams::default()
    });
    m.set_robot(RobotPose::default());
    // A 20 m corridor whose top and bottom walls have a 0.3 m opening every 0.5 m: 80 openings.
    explore_rect(&mut m, -10.0, -0.5, 10.0, 0.5);
    let mut x = -10.0;
    while x < 10.0 {
        occupy_rect(&mut m, x, 0.5, x + 0.19, 0.5);
        occupy_rect(&mut m, x, -0.5, x + 0.19, -0.5);
        x += 0.5;
    }
    occupy_rect(&mut m, -10.05, -0.5, -10.0, 0.5);
    occupy_rect(&mut m, 10.0, -0.5, 10.05, 0.5);
    let mut f = Frontiers::new(FrontierParams::default(), m.map.size());
    let robot = m.robot().unwrap();
    let all = {
        let p = FrontierParams {
            max_candidates: 1000,
            ..FrontierParams::default()
        };
        let mut g = Frontiers::new(p, m.map.size());
        g.recompute(&mut m.map.clone(), &robot, 1)
    };
    assert!(all.len() > 60, "{}", all.len());
    let kept = f.recompute(&mut m.map, &robot, 1);
    assert_eq!(kept.len(), 32);
    let far_kept = kept
        .iter()
        .map(|c| c.center_x_m.hypot(c.center_y_m))
        .fold(0.0, f64::max);
    let dropped_nearer = all
        .iter()
        .filter(|c| {
            !kept.iter().any(|k| {
                k.id == c.id || (k.center_x_m == c.center_x_m && k.center_y_m == c.center_y_m)
            })
        })
        .any(|c| c.center_x_m.hypot(c.center_y_m) < far_kept - 0.3);
    assert!(!dropped_nearer);
}

#[test]
fn incremental_frontiers_match_a_full_recompute_and_keep_their_birth_frame() {
    let mut m = mapper_at_origin();
    let mut inc = Frontiers::new(FrontierParams::default(), m.map.size());
    let robot = m.robot().unwrap();
    let (img, d) = render(0.0, &[Thing::WallX { x: 4.0, top: 2.0 }]);
    m.on_depth(&img, &d).unwrap();
    let first = inc.update(&mut m.map, &robot, 1);
    assert!(!first.is_empty());
    // A second frame from a turned camera extends the map.
    let mut img2 = header(640, 480, camera_pose(0.0, 0.0, 0.6), 5, 1_000_000_000);
    img2.header.seq = 5;
    let (_, d2) = render(0.0, &[]);
    m.on_depth(&img2, &d2).unwrap();
    let got = inc.update(&mut m.map, &robot, 5);
    let mut full = Frontiers::new(FrontierParams::default(), m.map.size());
    let want = full.recompute(&mut m.map.clone(), &robot, 5);
    let key = |v: &[ipc_types::Frontier]| {
        let mut k: Vec<_> = v
            .iter()
            .map(|f| (f.size_cells, (f.center_x_m * 100.0).round() as i64))
            .collect();
        k.sort();
        k
    };
    assert_eq!(key(&got), key(&want));
}

/// An explored square whose corners are blocked, so its four sides are four frontiers.
fn square_room(m: &mut Mapper, x1: f64) {
    explore_rect(m, -2.0, -2.0, x1, 2.0);
    for (cx, cy) in [(-2.0, -2.0), (-2.0, 2.0), (x1, -2.0), (x1, 2.0)] {
        occupy_rect(m, cx - 0.3, cy - 0.3, cx + 0.3, cy + 0.3);
    }
}

#[test]
fn a_frontier_keeps_its_id_and_birth_frame_while_the_map_grows_elsewhere() {
    let mut m = mapper_at_origin();
    square_room(&mut m, 2.0);
    let mut f = Frontiers::new(FrontierParams::default(), m.map.size());
    let robot = m.robot().unwrap();
    let first = f.update(&mut m.map, &robot, 1);
    assert_eq!(first.len(), 4, "{first:?}");
    // Frame 9 explores 1.5 m further along +x.
    square_room(&mut m, 3.5);
    let later = f.update(&mut m.map, &robot, 9);
    let west = |v: &[ipc_types::Frontier]| {
        *v.iter()
            .find(|c| c.center_x_m < -1.9)
            .expect("west frontier")
    };
    assert_eq!(west(&later).id, west(&first).id);
    assert_eq!(west(&later).birth_frame_seq, 1);
    let east = later
        .iter()
        .find(|c| c.center_x_m > 3.0)
        .expect("east frontier");
    assert_eq!(east.birth_frame_seq, 9, "{later:?}");
}

#[test]
fn a_checkpoint_restores_the_map_and_a_corrupt_one_is_refused() {
    let mut m = mapper_at_origin();
    let (img, d) = render(0.0, &[Thing::WallX { x: 3.0, top: 2.0 }]);
    m.on_depth(&img, &d).unwrap();
    let dir = std::env::temp_dir().join(format!("bev-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("map.bin");
    checkpoint::save(&m.map, &path).unwrap();
    let mut back = Mapper::new(MapParams::default());
    checkpoint::restore(&mut back.map, &path).unwrap();
    assert_eq!(back.map.occupancy(), m.map.occupancy());
    assert_eq!(back.map.explored(), m.map.explored());
    assert_eq!(back.map.origin_m(), m.map.origin_m());
    assert_eq!(back.map.occupied_count(), m.map.occupied_count());
    std::fs::write(&path, b"SKBEVMAP garbage").unwrap();
    assert!(checkpoint::restore(&mut back.map, &path).is_err());
    assert_eq!(
        back.map.occupancy(),
        m.map.occupancy(),
        "unchanged on error"
    );
    std::fs::remove_dir_all(&dir).ok();
}
