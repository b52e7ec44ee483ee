//! Map quality against the simulator's ground truth: depth frames rendered along a path through a
//! generated home are fed to the mapper, and its explored-free cells are compared with the
//! world's true free space inside the explored region, its occupied cells with the true walls,
//! and the true walls it saw with its occupied cells.

use ipc_types::{CameraIntrinsics, DepthImage, MsgHeader, Pose3};
use seeker_bev_mapper::{MapParams, Mapper, RobotPose};
use seeker_runtime::robot;
use seeker_sim::render::{self, CameraFrame, CameraModel};
use seeker_sim::rng::Rng;
use seeker_sim::world::{Cell, World, WorldConfig, WorldSource};

/// The optical frame of a level camera facing `yaw` (z forward, x right, y down).
fn level_camera_pose(x: f64, y: f64, z: f64, yaw: f64) -> Pose3 {
    let (h, b) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
    let q = [0.5, -0.5, 0.5, -0.5];
    Pose3 {
        x_m: x,
        y_m: y,
        z_m: z,
        qw: h * q[0] - b * q[3],
        qx: h * q[1] - b * q[2],
        qy: h * q[2] + b * q[1],
        qz: h * q[3] + b * q[0],
    }
}

#[test]
fn explored_free_space_matches_the_true_free_space_of_a_generated_home() {
    let mut world = World::build(&WorldSource::Generated(1), &WorldConfig::default()).unwrap();
    // Objects stand on free floor cells of the plan; without them the plan is the whole truth.
    world.objects.clear();
    let wheeled = robot::resolve("wheeled").unwrap();
    let cam = CameraModel::from_mount(&wheeled.camera);
    let mut frame = CameraFrame::new(&cam);
    let mut mapper = Mapper::new(MapParams {
        robot_radius_m: wheeled.footprint_radius_m,
        ..MapParams::default()
    });
    let plan = &world.plan;
    let free: Vec<usize> = (0..plan.cells.len())
        .filter(|&i| plan.cells[i] == Cell::Free)
        .collect();
    let mut rng = Rng::new(3);
    let mut seq = 0u64;
    for _ in 0..40 {
        let i = free[rng.range_usize(0, free.len() - 1)];
        let (x, y) = plan.center_of((i % plan.width) as i64, (i / plan.width) as i64);
        for turn in 0..4 {
            let yaw = turn as f64 * std::f64::consts::FRAC_PI_2 + rng.range_f64(-0.3, 0.3);
            mapper.set_robot(RobotPose {
                x_m: x,
                y_m: y,
                z_m: 0.0,
                yaw_rad: yaw,
            });
            render::render_camera(&world, x, y, yaw, &cam, &mut frame);
            let (s, c) = yaw.sin_cos();
            let img = DepthImage {
                header: MsgHeader {
                    seq,
                    // Far apart in time: the path jumps between random poses.
                    stamp_ns: seq * 60_000_000_000,
                    ..MsgHeader::default()
                },
                camera: CameraIntrinsics {
                    width: cam.width as u32,
                    height: cam.height as u32,
                    fx_px: cam.fx,
                    fy_px: cam.fy,
                    cx_px: cam.cx,
                    cy_px: cam.cy,
                },
                pose_world_camera: level_camera_pose(
                    x + c * cam.mount_m[0] - s * cam.mount_m[1],
                    y + s * cam.mount_m[0] + c * cam.mount_m[1],
                    cam.mount_m[2],
                    yaw,
                ),
                min_range_m: 0.5,
                max_range_m: 5.0,
            };
            mapper.on_depth(&img, &frame.depth_m).unwrap();
            seq += 1;
        }
    }
    let m = &mapper.map;
    let n = m.size();
    let (mut inter, mut union, mut occ_total, mut occ_near_wall) = (0usize, 0usize, 0usize, 0usize);
    for r in 0..n {
        for c in 0..n {
            let i = r * n + c;
            if m.explored()[i] == 0 {
                continue;
            }
            let (x, y) = m.center_of(c, r);
            let map_free = m.occupancy()[i] == 0;
            let true_free = plan.at(x, y) == Cell::Free;
            inter += (map_free && true_free) as usize;
            union += (map_free || true_free) as usize;
            if !map_free {
                occ_total += 1;
                let near = [
                    (-0.06, 0.0),
                    (0.06, 0.0),
                    (0.0, -0.06),
                    (0.0, 0.06),
                    (0.0, 0.0),
                ]
                .iter()
                .any(|(dx, dy)| plan.at(x + dx, y + dy) != Cell::Free);
                occ_near_wall += near as usize;
            }
        }
    }
    let iou = inter as f64 / union.max(1) as f64;
    eprintln!(
        "IoU {iou:.4} over {union} cells; {occ_near_wall}/{occ_total} obstacles at true walls"
    );
    assert!(
        union > 20_000,
        "the path explored too little: {union} cells"
    );
    assert!(iou >= 0.95, "IoU {iou:.4}");
    assert!(occ_total > 1000);
    assert!(occ_near_wall as f64 >= 0.95 * occ_total as f64);

    // Recall: a true wall cell with explored, truly free floor beside it faced the camera, so
    // the map marks it occupied, or the cell beside it (the simulator's wall faces lie on cell
    // edges, where either side is right).
    let (occ, exp) = (m.occupancy(), m.explored());
    let (mut seen, mut marked) = (0usize, 0usize);
    for r in 1..n - 1 {
        for c in 1..n - 1 {
            let (x, y) = m.center_of(c, r);
            if plan.at(x, y) != Cell::Occupied {
                continue;
            }
            let floor_beside =
                [(c - 1, r), (c + 1, r), (c, r - 1), (c, r + 1)]
                    .iter()
                    .any(|&(cc, rr)| {
                        let (xx, yy) = m.center_of(cc, rr);
                        let j = rr * n + cc;
                        exp[j] != 0 && occ[j] == 0 && plan.at(xx, yy) == Cell::Free
                    });
            if !floor_beside {
                continue;
            }
            seen += 1;
            let hit = (r - 1..=r + 1).any(|rr| (c - 1..=c + 1).any(|cc| occ[rr * n + cc] != 0));
            marked += hit as usize;
        }
    }
    eprintln!("{marked}/{seen} seen wall cells marked occupied");
    assert!(seen > 500, "the path saw few walls: {seen} cells");
    assert!(
        marked as f64 >= 0.95 * seen as f64,
        "{marked} of {seen} seen wall cells marked occupied"
    );
}
