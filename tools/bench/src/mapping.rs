//! `seeker bench mapping`: bev_mapper costs on one core — depth frame update (completions and
//! explored marking included), 20 000-beam scan update, frontier extraction (incremental after
//! each frame, and a full recompute), crop render — beside a naive full-map recompute of each
//! measured in the same run, the straightforward per-pixel / per-sample versions
//! ([`seeker_bev_mapper::reference`]) on a second map fed the same frames, and the thesis
//! Table 5.4 numbers.
//!
//! Frames are rendered by the simulator at free poses of a generated world, visited in a random
//! walk so the map grows as it does during exploration.

use std::time::Instant;

use ipc_types::{CameraIntrinsics, DepthImage, LaserScan, MsgHeader, Pose3};
use seeker_bev_mapper::depth::Intrinsics;
use seeker_bev_mapper::frontiers::{self, FrontierParams, Frontiers};
use seeker_bev_mapper::map::GlobalMap;
use seeker_bev_mapper::pose::Rigid;
use seeker_bev_mapper::scan::ScanGeometry;
use seeker_bev_mapper::{Counters, MapParams, Mapper, RobotPose, crop, reference};
use seeker_runtime::robot;
use seeker_sim::render::{self, CameraFrame, CameraModel, LidarModel};
use seeker_sim::rng::Rng;
use seeker_sim::world::{Cell, World, WorldConfig, WorldSource};

use crate::report::{BenchReport, Ratio};
use crate::sim::summarize;

/// Thesis Table 5.4: LiDAR BEV map update.
pub const THESIS_MAP_UPDATE_MS: f64 = 53.7;
/// Thesis Table 5.4: frontier extraction + filtering.
pub const THESIS_FRONTIER_MS: f64 = 68.6;

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct Options {
    pub world: String,
    pub frames: usize,
    pub scan_beams: usize,
}

/// The optical frame of a level camera facing `yaw`, as a wire pose.
pub fn level_camera_pose(x: f64, y: f64, z: f64, yaw: f64) -> Pose3 {
    // q_yaw · q_base, q_base mapping optical (z fwd, x right, y down) to base axes.
    let (h, b) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
    let base = [0.5, -0.5, 0.5, -0.5];
    Pose3 {
        x_m: x,
        y_m: y,
        z_m: z,
        qw: h * base[0] - b * base[3],
        qx: h * base[1] - b * base[2],
        qy: h * base[2] + b * base[1],
        qz: h * base[3] + b * base[0],
    }
}

/// Per-frame full-map binning (the shape of a straightforward port of the thesis mapper): a
/// fresh full-size point-count grid per frame, f64 transforms per pixel, then an OR of the whole
/// grid into the map.
fn naive_depth(
    occ: &mut [u8],
    exp: &mut [u8],
    n: usize,
    origin: (f64, f64),
    img: &DepthImage,
    d: &[f32],
) {
    let mut counts = vec![0u16; 2 * n * n];
    let p = &img.pose_world_camera;
    let (w, x, y, z) = (p.qw, p.qx, p.qy, p.qz);
    let rot = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    let k = &img.camera;
    for v in 0..k.height as usize {
        for u in 0..k.width as usize {
            let dd = d[v * k.width as usize + u] as f64;
            if !(0.51..=4.9).contains(&dd) {
                continue;
            }
            let pc = [
                dd * (u as f64 - k.cx_px) / k.fx_px,
                dd * (v as f64 - k.cy_px) / k.fy_px,
                dd,
            ];
            let pw: Vec<f64> = (0..3)
                .map(|i| {
                    rot[i][0] * pc[0]
                        + rot[i][1] * pc[1]
                        + rot[i][2] * pc[2]
                        + [p.x_m, p.y_m, p.z_m][i]
                })
                .collect();
            let c = ((pw[0] - origin.0) / 0.05).floor();
            let r = ((pw[1] - origin.1) / 0.05).floor();
            if c < 0.0 || r < 0.0 || c >= n as f64 || r >= n as f64 {
                continue;
            }
            let i = r as usize * n + c as usize;
            if pw[2] < 0.2 {
                counts[n * n + i] += 1;
            } else if pw[2] < 1.5 {
                counts[i] += 1;
            }
        }
    }
    for i in 0..n * n {
        if counts[i] > 0 {
            occ[i] = 1;
            exp[i] = 1;
        }
        if counts[n * n + i] > 0 {
            exp[i] = 1;
        }
    }
}

/// A full-map frontier pass: dilation over every cell, flood fill, a scan of every cell for
/// frontier cells, then the same clustering and filtering.
fn naive_frontiers(map: &GlobalMap, robot: &RobotPose) -> usize {
    let n = map.size();
    let (occ, exp) = (map.occupancy(), map.explored());
    let rad = map.disc_radius() as isize;
    let mut blocked = vec![0u8; n * n];
    for (i, _) in occ.iter().enumerate().filter(|(_, v)| **v != 0) {
        let (c, r) = ((i % n) as isize, (i / n) as isize);
        for dr in -rad..=rad {
            for dc in -rad..=rad {
                let (cc, rr) = (c + dc, r + dr);
                if dr * dr + dc * dc <= rad * rad
                    && cc >= 0
                    && rr >= 0
                    && cc < n as isize
                    && rr < n as isize
                {
                    blocked[rr as usize * n + cc as usize] = 1;
                }
            }
        }
    }
    let free = |i: usize| exp[i] != 0 && blocked[i] == 0;
    let mut comp = vec![0u8; n * n];
    let Some((rc, rr)) = map.cell_of(robot.x_m, robot.y_m) else {
        return 0;
    };
    let mut q = vec![rr * n + rc];
    if free(rr * n + rc) {
        comp[rr * n + rc] = 1;
    } else {
        q.clear();
    }
    while let Some(i) = q.pop() {
        let (c, r) = (i % n, i / n);
        for (ok, j) in [
            (c > 0, i.wrapping_sub(1)),
            (c + 1 < n, i + 1),
            (r > 0, i.wrapping_sub(n)),
            (r + 1 < n, i + n),
        ] {
            if ok && comp[j] == 0 && free(j) {
                comp[j] = 1;
                q.push(j);
            }
        }
    }
    let mut front = vec![0u8; n * n];
    let mut cells = Vec::new();
    for i in 0..n * n {
        let (c, r) = (i % n, i / n);
        let unknown_nb = (c > 0 && exp[i - 1] == 0)
            || (c + 1 < n && exp[i + 1] == 0)
            || (r > 0 && exp[i - n] == 0)
            || (r + 1 < n && exp[i + n] == 0);
        if comp[i] != 0 && unknown_nb {
            front[i] = 1;
            cells.push(i as u32);
        }
    }
    let mut mark = vec![0u32; n * n];
    let mut g = 0;
    frontiers::cluster(
        map,
        &cells,
        &front,
        &mut mark,
        &mut g,
        &FrontierParams::default(),
        robot,
    )
    .len()
}

fn ns(t: Instant) -> u64 {
    t.elapsed().as_nanos() as u64
}

/// Runs the benchmark.
pub fn run(opts: &Options) -> Result<BenchReport, String> {
    let source: WorldSource = opts.world.parse().map_err(|e| format!("{e}"))?;
    let world = World::build(&source, &WorldConfig::default()).map_err(|e| e.to_string())?;
    let robot = robot::resolve("wheeled").map_err(|e| e.to_string())?;
    let cam = CameraModel::from_mount(&robot.camera);
    let mut lidar_mount = robot.lidar.clone();
    lidar_mount.beams = opts.scan_beams as u32;
    let lidar = LidarModel::from_mount(&lidar_mount, 0.0);
    let mut frame = CameraFrame::new(&cam);
    let mut rng = Rng::new(5);
    let free: Vec<usize> = (0..world.plan.cells.len())
        .filter(|&i| world.plan.cells[i] == Cell::Free)
        .collect();
    if free.is_empty() {
        return Err("world has no free cells".into());
    }
    let params = MapParams {
        robot_radius_m: robot.footprint_radius_m,
        ..MapParams::default()
    };
    let mut mapper = Mapper::new(params);
    let mut fr = Frontiers::new(FrontierParams::default(), params.size_cells);
    let mut naive_map: Option<(Vec<u8>, Vec<u8>)> = None;
    let mut ref_map = GlobalMap::new(params);
    let mut ref_counters = Counters::default();
    let (mut t_ref_depth, mut t_ref_scan, mut t_ref_crop) = (vec![], vec![], vec![]);
    let (
        mut t_depth,
        mut t_naive_depth,
        mut t_scan,
        mut t_inc,
        mut t_full,
        mut t_naive_f,
        mut t_crop,
    ) = (vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut px = vec![0u8; crop::CROP_PX * crop::CROP_PX * 3];
    let mut ranges = Vec::new();
    let mut at = free[rng.range_usize(0, free.len() - 1)];
    let mut yaw = 0.0f64;
    let mut candidates = 0usize;
    for k in 0..opts.frames {
        // Random walk: a nearby free cell (within ~1 m) and a turn.
        for _ in 0..50 {
            let i = free[rng.range_usize(0, free.len() - 1)];
            let (a, b) = (
                world
                    .plan
                    .center_of((i % world.plan.width) as i64, (i / world.plan.width) as i64),
                world.plan.center_of(
                    (at % world.plan.width) as i64,
                    (at / world.plan.width) as i64,
                ),
            );
            if (a.0 - b.0).hypot(a.1 - b.1) < 1.0 {
                at = i;
                break;
            }
        }
        yaw += rng.range_f64(-0.8, 0.8);
        let (x, y) = world.plan.center_of(
            (at % world.plan.width) as i64,
            (at / world.plan.width) as i64,
        );
        let stamp = k as u64 * 1_000_000_000;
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
                seq: k as u64,
                stamp_ns: stamp,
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
            min_range_m: cam.min_depth_m as f32,
            max_range_m: cam.max_depth_m as f32,
        };
        let t = Instant::now();
        mapper
            .on_depth(&img, &frame.depth_m)
            .map_err(|e| e.to_string())?;
        t_depth.push(ns(t));
        let n = mapper.map.size();
        let (occ, exp) = naive_map.get_or_insert_with(|| (vec![0; n * n], vec![0; n * n]));
        let t = Instant::now();
        naive_depth(occ, exp, n, mapper.map.origin_m(), &img, &frame.depth_m);
        t_naive_depth.push(ns(t));
        let cam_pose = Rigid::from_pose3(&img.pose_world_camera).ok_or("bad camera pose")?;
        let k_px = Intrinsics {
            width: cam.width,
            height: cam.height,
            fx: cam.fx,
            fy: cam.fy,
            cx: cam.cx,
            cy: cam.cy,
        };
        ref_map.ensure_contains(x, y, seeker_bev_mapper::mapper::RECENTRE_MARGIN_M);
        let t = Instant::now();
        reference::depth_integrate(
            &mut ref_map,
            &k_px,
            &cam_pose,
            &frame.depth_m,
            0.0,
            &mut ref_counters,
        );
        t_ref_depth.push(ns(t));

        render::render_scan(&world, x, y, yaw, &lidar, &mut rng, &mut ranges);
        let scan = LaserScan {
            header: MsgHeader {
                seq: k as u64,
                stamp_ns: stamp,
                ..MsgHeader::default()
            },
            pose_world_sensor: Pose3 {
                x_m: x,
                y_m: y,
                z_m: lidar.mount_m[2],
                qw: (yaw / 2.0).cos(),
                qz: (yaw / 2.0).sin(),
                ..Pose3::default()
            },
            angle_min_rad: lidar.angle_min_rad as f32,
            angle_increment_rad: lidar.angle_increment_rad as f32,
            range_min_m: lidar.min_range_m as f32,
            range_max_m: lidar.max_range_m as f32,
            count: ranges.len() as u32,
            _reserved: 0,
        };
        let t = Instant::now();
        mapper.on_scan(&scan, &ranges).map_err(|e| e.to_string())?;
        t_scan.push(ns(t));
        let scan_pose = Rigid::from_pose3(&scan.pose_world_sensor).ok_or("bad scan pose")?;
        let g = ScanGeometry {
            angle_min_rad: scan.angle_min_rad,
            angle_increment_rad: scan.angle_increment_rad,
            range_min_m: scan.range_min_m,
            range_max_m: scan.range_max_m,
        };
        let t = Instant::now();
        reference::scan_integrate(
            &mut ref_map,
            &g,
            &scan_pose,
            &ranges,
            0.0,
            yaw,
            &mut ref_counters,
        );
        t_ref_scan.push(ns(t));

        let rp = mapper.robot().unwrap_or_default();
        let t = Instant::now();
        let f = fr.update(&mut mapper.map, &rp, k as u64);
        t_inc.push(ns(t));
        candidates = f.len();
        let t = Instant::now();
        let mut full = fr.clone();
        let clone_ns = ns(t);
        let t = Instant::now();
        std::hint::black_box(full.recompute(&mut mapper.map, &rp, k as u64));
        t_full.push(ns(t));
        let _ = clone_ns;
        let t = Instant::now();
        std::hint::black_box(naive_frontiers(&mapper.map, &rp));
        t_naive_f.push(ns(t));
        let traj = mapper.trajectory().to_vec();
        let t = Instant::now();
        crop::render(
            &mapper.map,
            &crop::Overlay {
                robot: rp,
                frontiers: &f,
                trajectory: &traj,
                hfov_rad: mapper.last_hfov_rad,
                goal: None,
            },
            &mut px,
        );
        t_crop.push(ns(t));
        let t = Instant::now();
        reference::crop_map_layer(&ref_map, rp.x_m, rp.y_m, &mut px);
        t_ref_crop.push(ns(t));
    }
    let results = vec![
        summarize("depth frame update", &t_depth),
        summarize("depth naive full-map", &t_naive_depth),
        summarize(&format!("scan update {} beams", opts.scan_beams), &t_scan),
        summarize("frontiers incremental", &t_inc),
        summarize("frontiers full recompute", &t_full),
        summarize("frontiers naive full-map", &t_naive_f),
        summarize("crop render 448x448", &t_crop),
        summarize("depth per-pixel reference", &t_ref_depth),
        summarize("scan per-sample reference", &t_ref_scan),
        summarize("crop per-pixel reference (map only)", &t_ref_crop),
    ];
    let p50 = |i: usize| results[i].p50.max(1e-6);
    let explored = mapper.map.explored().iter().filter(|&&v| v != 0).count();
    let ratios = vec![
        Ratio {
            name: "thesis map update / depth update".into(),
            value: THESIS_MAP_UPDATE_MS / p50(0),
        },
        Ratio {
            name: "thesis map update / scan update".into(),
            value: THESIS_MAP_UPDATE_MS / p50(2),
        },
        Ratio {
            name: "naive depth / depth update".into(),
            value: p50(1) / p50(0),
        },
        Ratio {
            name: "per-pixel reference / depth update".into(),
            value: p50(7) / p50(0),
        },
        Ratio {
            name: "per-sample reference / scan update".into(),
            value: p50(8) / p50(2),
        },
        Ratio {
            name: "per-pixel reference map / crop render".into(),
            value: p50(9) / p50(6),
        },
        Ratio {
            name: "thesis frontiers / incremental".into(),
            value: THESIS_FRONTIER_MS / p50(3),
        },
        Ratio {
            name: "thesis frontiers / full recompute".into(),
            value: THESIS_FRONTIER_MS / p50(4),
        },
        Ratio {
            name: "naive frontiers / incremental".into(),
            value: p50(5) / p50(3),
        },
        Ratio {
            name: "naive frontiers / full recompute".into(),
            value: p50(5) / p50(4),
        },
    ];
    Ok(BenchReport {
        bench: "mapping".into(),
        results,
        ratios,
        notes: vec![
            format!(
                "{} frames {}x{} + {}-beam scans on a random walk in {}, one core; final map {} explored cells, {} candidates",
                opts.frames,
                cam.width,
                cam.height,
                opts.scan_beams,
                world.source,
                explored,
                candidates
            ),
            format!(
                "thesis Table 5.4: map update {THESIS_MAP_UPDATE_MS} ms, frontier extraction {THESIS_FRONTIER_MS} ms"
            ),
        ],
    })
}
