//! The optimised depth, scan and crop updates against the straightforward per-pixel / per-sample
//! versions of [`seeker_bev_mapper::reference`], on frames the simulator renders along a random
//! path through a generated home: the depth update and the crop must give the very same cells
//! and pixels; the scan update the same cells but for samples within micrometres of a cell edge.

use ipc_types::Pose3;
use seeker_bev_mapper::crop::{self, CROP_PX};
use seeker_bev_mapper::depth::{self, DepthScratch, Intrinsics};
use seeker_bev_mapper::pose::Rigid;
use seeker_bev_mapper::scan::{self, ScanGeometry, ScanScratch};
use seeker_bev_mapper::{Counters, GlobalMap, MapParams, RobotPose, reference};
use seeker_runtime::robot;
use seeker_sim::render::{self, CameraFrame, CameraModel, LidarModel};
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

/// Random free poses of generated home 1: (x, y, yaw).
fn poses(count: usize, seed: u64) -> (World, Vec<(f64, f64, f64)>) {
    let world = World::build(&WorldSource::Generated(1), &WorldConfig::default()).unwrap();
    let plan = &world.plan;
    let free: Vec<usize> = (0..plan.cells.len())
        .filter(|&i| plan.cells[i] == Cell::Free)
        .collect();
    let mut rng = Rng::new(seed);
    let out = (0..count)
        .map(|_| {
            let i = free[rng.range_usize(0, free.len() - 1)];
            let (x, y) = plan.center_of((i % plan.width) as i64, (i / plan.width) as i64);
            (x, y, rng.range_f64(-3.1, 3.1))
        })
        .collect();
    (world, out)
}

fn params() -> MapParams {
    MapParams {
        robot_radius_m: robot::resolve("wheeled").unwrap().footprint_radius_m,
        ..MapParams::default()
    }
}

fn differing(a: &[u8], b: &[u8]) -> usize {
    a.iter().zip(b).filter(|(x, y)| x != y).count()
}

#[test]
fn the_optimised_depth_update_marks_exactly_the_cells_of_the_per_pixel_update() {
    let (world, path) = poses(30, 11);
    let wheeled = robot::resolve("wheeled").unwrap();
    let cam = CameraModel::from_mount(&wheeled.camera);
    let mut frame = CameraFrame::new(&cam);
    let k = Intrinsics {
        width: cam.width,
        height: cam.height,
        fx: cam.fx,
        fy: cam.fy,
        cx: cam.cx,
        cy: cam.cy,
    };
    let (mut fast, mut slow) = (GlobalMap::new(params()), GlobalMap::new(params()));
    let (mut cf, mut cs) = (Counters::default(), Counters::default());
    let mut scratch = DepthScratch::default();
    for &(x, y, yaw) in &path {
        render::render_camera(&world, x, y, yaw, &cam, &mut frame);
        // A few corrupt samples so the counters are compared too.
        frame.depth_m[1000] = f32::NAN;
        frame.depth_m[2000] = -1.0;
        frame.depth_m[3000] = f32::INFINITY;
        let (s, c) = yaw.sin_cos();
        let pose = Rigid::from_pose3(&level_camera_pose(
            x + c * cam.mount_m[0] - s * cam.mount_m[1],
            y + s * cam.mount_m[0] + c * cam.mount_m[1],
            cam.mount_m[2],
            yaw,
        ))
        .unwrap();
        fast.ensure_contains(x, y, 16.2);
        slow.ensure_contains(x, y, 16.2);
        let a = depth::integrate(
            &mut fast,
            &k,
            &pose,
            &frame.depth_m,
            0.0,
            &mut scratch,
            &mut cf,
        );
        let b = reference::depth_integrate(&mut slow, &k, &pose, &frame.depth_m, 0.0, &mut cs);
        assert_eq!(a, b, "per-frame statistics");
        assert_eq!(fast.take_dirty(), slow.take_dirty(), "dirty region");
    }
    assert_eq!(differing(fast.occupancy(), slow.occupancy()), 0);
    assert_eq!(differing(fast.explored(), slow.explored()), 0);
    assert_eq!(fast.occupied_count(), slow.occupied_count());
    assert!(fast.occupied_count() > 1000, "the path saw walls");
    assert_eq!(format!("{cf:?}"), format!("{cs:?}"), "counters");
}

#[test]
fn the_optimised_scan_update_marks_the_cells_of_the_per_sample_update_but_for_cell_edge_ties() {
    let (world, path) = poses(30, 12);
    let wheeled = robot::resolve("wheeled").unwrap();
    // The last case explores along the camera-facing sector only (§C.7).
    for (beams, explore_deg) in [(360usize, 0.0f32), (20_000, 0.0), (360, 79.0)] {
        let mut mount = wheeled.lidar.clone();
        mount.beams = beams as u32;
        let lidar = LidarModel::from_mount(&mount, 0.0);
        let g = ScanGeometry {
            angle_min_rad: lidar.angle_min_rad as f32,
            angle_increment_rad: lidar.angle_increment_rad as f32,
            range_min_m: lidar.min_range_m as f32,
            range_max_m: lidar.max_range_m as f32,
        };
        let p = MapParams {
            scan_explore_sector_deg: explore_deg,
            ..params()
        };
        let (mut fast, mut slow) = (GlobalMap::new(p), GlobalMap::new(p));
        let (mut cf, mut cs) = (Counters::default(), Counters::default());
        let mut scratch = ScanScratch::default();
        let mut rng = Rng::new(1);
        let mut ranges = Vec::new();
        let mut hits = (0, 0);
        for &(x, y, yaw) in &path {
            render::render_scan(&world, x, y, yaw, &lidar, &mut rng, &mut ranges);
            ranges[7] = f32::NAN;
            let pose = Rigid::from_pose3(&Pose3 {
                x_m: x,
                y_m: y,
                z_m: lidar.mount_m[2],
                qw: (yaw / 2.0).cos(),
                qz: (yaw / 2.0).sin(),
                ..Pose3::default()
            })
            .unwrap();
            fast.ensure_contains(x, y, 16.2);
            slow.ensure_contains(x, y, 16.2);
            let a = scan::integrate(
                &mut fast,
                &g,
                &pose,
                &ranges,
                0.0,
                yaw,
                &mut scratch,
                &mut cf,
            );
            let b = reference::scan_integrate(&mut slow, &g, &pose, &ranges, 0.0, yaw, &mut cs);
            hits.0 += a.hits;
            hits.1 += b.hits;
        }
        assert_eq!(hits.0, hits.1, "{beams} beams: in-band hits");
        assert_eq!(
            format!("{cf:?}"),
            format!("{cs:?}"),
            "{beams} beams: counters"
        );
        let explored = slow.explored().iter().filter(|&&v| v != 0).count();
        let (d_occ, d_exp) = (
            differing(fast.occupancy(), slow.occupancy()),
            differing(fast.explored(), slow.explored()),
        );
        eprintln!(
            "{beams} beams: {d_occ} occupied and {d_exp} of {explored} explored cells differ"
        );
        assert!(explored > 10_000, "{beams} beams: the path saw little");
        // An endpoint on a wall that lies exactly on a cell edge (the simulator's walls do) may
        // fall on either side of it; it must never land farther than the next cell.
        let n = slow.size();
        let near = |m: &GlobalMap, i: usize| {
            let (c, r) = ((i % n) as i64, (i / n) as i64);
            (-1..=1).any(|dr| {
                (-1..=1).any(|dc| {
                    let (cc, rr) = (c + dc, r + dr);
                    cc >= 0
                        && rr >= 0
                        && (cc as usize) < n
                        && (rr as usize) < n
                        && m.occupancy()[rr as usize * n + cc as usize] != 0
                })
            })
        };
        for i in 0..n * n {
            if fast.occupancy()[i] != slow.occupancy()[i] {
                let other = if fast.occupancy()[i] != 0 {
                    &slow
                } else {
                    &fast
                };
                assert!(
                    near(other, i),
                    "{beams} beams: occupied cell {i} has no twin"
                );
            }
        }
        assert!(
            d_occ * 20 <= slow.occupied_count(),
            "{beams} beams: {d_occ} of {} occupied cells differ",
            slow.occupied_count()
        );
        assert!(
            d_exp * 200 <= explored,
            "{beams} beams: {d_exp} explored cells differ"
        );
    }
}

#[test]
fn the_table_driven_crop_draws_the_map_layer_pixel_for_pixel_as_the_per_pixel_one() {
    let (world, path) = poses(12, 13);
    let wheeled = robot::resolve("wheeled").unwrap();
    let cam = CameraModel::from_mount(&wheeled.camera);
    let mut frame = CameraFrame::new(&cam);
    let k = Intrinsics {
        width: cam.width,
        height: cam.height,
        fx: cam.fx,
        fy: cam.fy,
        cx: cam.cx,
        cy: cam.cy,
    };
    let mut m = GlobalMap::new(params());
    let mut scratch = DepthScratch::default();
    let mut c = Counters::default();
    for &(x, y, yaw) in &path {
        render::render_camera(&world, x, y, yaw, &cam, &mut frame);
        let pose = Rigid::from_pose3(&level_camera_pose(x, y, cam.mount_m[2], yaw)).unwrap();
        m.ensure_contains(x, y, 16.2);
        depth::integrate(&mut m, &k, &pose, &frame.depth_m, 0.0, &mut scratch, &mut c);
    }
    let (ox, oy) = m.origin_m();
    let size = m.size() as f64 * m.resolution_m();
    // Inside the window, and near its corners where the crop leaves it.
    let (x0, y0, _) = path[0];
    for (x, y) in [
        (x0, y0),
        (ox + 1.0, oy + 2.0),
        (ox + size - 0.3, oy + size - 5.0),
    ] {
        let (mut a, mut b) = (
            vec![0u8; CROP_PX * CROP_PX * 3],
            vec![1u8; CROP_PX * CROP_PX * 3],
        );
        let robot = RobotPose {
            x_m: x,
            y_m: y,
            ..RobotPose::default()
        };
        crop::render_map_layer(&m, &robot, &mut a);
        reference::crop_map_layer(&m, x, y, &mut b);
        assert_eq!(differing(&a, &b), 0, "crop at ({x}, {y})");
    }
}
