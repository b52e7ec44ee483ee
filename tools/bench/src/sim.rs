//! `seeker bench sim`: cost of rendering one camera frame (depth + RGB + instances, then the
//! simulated detector) and one LiDAR scan, on one core, at poses spread over a generated world.

use std::time::Instant;

use seeker_runtime::robot;
use seeker_sim::render::{self, CameraFrame, CameraModel, DetectorConfig, LidarModel};
use seeker_sim::rng::Rng;
use seeker_sim::world::{Cell, World, WorldConfig, WorldSource};

use crate::report::{BenchReport, BenchResult};

/// Percentiles in milliseconds of samples in nanoseconds.
pub(crate) fn summarize(name: &str, samples_ns: &[u64]) -> BenchResult {
    BenchResult::from_ns(name, "ms", samples_ns)
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct Options {
    pub world: String,
    pub robot: String,
    pub frames: usize,
}

/// Runs the benchmark.
pub fn run(opts: &Options) -> Result<BenchReport, String> {
    let source: WorldSource = opts.world.parse().map_err(|e| format!("{e}"))?;
    let world = World::build(&source, &WorldConfig::default()).map_err(|e| e.to_string())?;
    let robot = robot::resolve(&opts.robot).map_err(|e| e.to_string())?;
    let cam = CameraModel::from_mount(&robot.camera);
    let lidar = LidarModel::from_mount(&robot.lidar, 0.01);
    let mut frame = CameraFrame::new(&cam);
    let mut rng = Rng::new(11);
    let free: Vec<usize> = (0..world.plan.cells.len())
        .filter(|&i| world.plan.cells[i] == Cell::Free)
        .collect();
    let (mut camera, mut detector, mut scan) = (Vec::new(), Vec::new(), Vec::new());
    let mut ranges = Vec::new();
    let det_cfg = DetectorConfig::default();
    for _ in 0..opts.frames {
        let i = free[rng.range_usize(0, free.len() - 1)];
        let (x, y) = world
            .plan
            .center_of((i % world.plan.width) as i64, (i / world.plan.width) as i64);
        let yaw = rng.range_f64(-std::f64::consts::PI, std::f64::consts::PI);
        let t = Instant::now();
        render::render_camera(&world, x, y, yaw, &cam, &mut frame);
        camera.push(t.elapsed().as_nanos() as u64);
        let t = Instant::now();
        let dets = render::detect(
            &world,
            &frame.instances,
            cam.width,
            cam.height,
            &det_cfg,
            &mut rng,
        );
        detector.push(t.elapsed().as_nanos() as u64);
        std::hint::black_box(dets);
        let t = Instant::now();
        render::render_scan(&world, x, y, yaw, &lidar, &mut rng, &mut ranges);
        scan.push(t.elapsed().as_nanos() as u64);
    }
    let total: Vec<u64> = camera.iter().zip(&detector).map(|(a, b)| a + b).collect();
    Ok(BenchReport {
        bench: "sim".into(),
        results: vec![
            summarize(
                &format!("camera {}x{} depth+rgb+instances", cam.width, cam.height),
                &camera,
            ),
            summarize("detector", &detector),
            summarize("camera+detector frame", &total),
            summarize(&format!("lidar {} beams", lidar.beams), &scan),
        ],
        ratios: vec![],
        notes: vec![format!(
            "{} frames at random free poses of {} ({} objects), one core",
            opts.frames,
            world.source,
            world.objects.len()
        )],
    })
}
