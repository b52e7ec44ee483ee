//! The room segmentation benchmark of Bormann et al. (ICRA 2016) on the IPA floor plans: every
//! predicted segment is matched to the ground-truth room it overlaps most (precision = overlap /
//! segment area) and every ground-truth room to the segment it overlaps most (recall = overlap /
//! room area); reported as the mean over rooms and pixel-weighted over the map.

use std::path::{Path, PathBuf};

use seeker_sim::world::MapError;
use seeker_sim::world::ipa;

use seeker_sim::render::camera::{CameraFrame, CameraModel, render_camera};
use seeker_sim::world::{Cell, World};

use crate::roomseg::{RoomSegConfig, segment_cells_with_walls, segment_plan};
use crate::walls::{Evidence, Pinhole, WallLayer, WallParams, level_camera_pose};

/// Scores of one segmentation against its ground truth (fractions in [0, 1]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Scores {
    /// Mean over predicted segments of overlap / segment area.
    pub precision: f64,
    /// Mean over ground-truth rooms of overlap / room area.
    pub recall: f64,
    /// Σ overlap / Σ segment area over segments.
    pub precision_px: f64,
    /// Σ overlap / Σ room area over rooms.
    pub recall_px: f64,
    pub segments: usize,
    pub rooms: usize,
}

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// A map or its ground truth could not be read.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The directory could not be listed.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A label image could not be written.
    #[error("{path}: cannot write PNG: {message}")]
    Png { path: PathBuf, message: String },
    /// Prediction and ground truth differ in size.
    #[error("prediction has {pred} cells, ground truth {gt}")]
    SizeMismatch { pred: usize, gt: usize },
}

/// Scores `pred` against `gt` (both one label per cell, 0 = none).
pub fn score(pred: &[u16], gt: &[u16]) -> Result<Scores, EvalError> {
    if pred.len() != gt.len() {
        return Err(EvalError::SizeMismatch {
            pred: pred.len(),
            gt: gt.len(),
        });
    }
    let np = pred.iter().copied().max().unwrap_or(0) as usize + 1;
    let ng = gt.iter().copied().max().unwrap_or(0) as usize + 1;
    let mut overlap = vec![0u64; np * ng];
    let mut area_p = vec![0u64; np];
    let mut area_g = vec![0u64; ng];
    for (&p, &g) in pred.iter().zip(gt) {
        let (p, g) = (p as usize, g as usize);
        area_p[p] += 1;
        area_g[g] += 1;
        if p != 0 && g != 0 {
            overlap[p * ng + g] += 1;
        }
    }
    let mut s = Scores::default();
    let (mut num_p, mut den_p, mut num_r, mut den_r) = (0u64, 0u64, 0u64, 0u64);
    for p in 1..np {
        if area_p[p] == 0 {
            continue;
        }
        let best = (1..ng).map(|g| overlap[p * ng + g]).max().unwrap_or(0);
        s.precision += best as f64 / area_p[p] as f64;
        s.segments += 1;
        num_p += best;
        den_p += area_p[p];
    }
    for g in 1..ng {
        if area_g[g] == 0 {
            continue;
        }
        let best = (1..np).map(|p| overlap[p * ng + g]).max().unwrap_or(0);
        s.recall += best as f64 / area_g[g] as f64;
        s.rooms += 1;
        num_r += best;
        den_r += area_g[g];
    }
    let ratio = |n: u64, d: u64| if d == 0 { 0.0 } else { n as f64 / d as f64 };
    s.precision = if s.segments == 0 {
        0.0
    } else {
        s.precision / s.segments as f64
    };
    s.recall = if s.rooms == 0 {
        0.0
    } else {
        s.recall / s.rooms as f64
    };
    s.precision_px = ratio(num_p, den_p);
    s.recall_px = ratio(num_r, den_r);
    Ok(s)
}

/// One map's result.
#[derive(Debug, Clone, PartialEq)]
pub struct MapScore {
    pub map: String,
    pub scores: Scores,
    pub millis: f64,
}

/// The benchmark's maps in `dir`: every `<name>.png` that is neither a ground truth nor a
/// furnished variant, sorted by name.
pub fn benchmark_maps(dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let rd = std::fs::read_dir(dir).map_err(|source| EvalError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let mut maps: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            n.ends_with(".png")
                && !n.ends_with("_gt_segmentation.png")
                && !n.ends_with("_furnitures.png")
        })
        .collect();
    maps.sort();
    Ok(maps)
}

/// Segments every map of `dir` (its furnished variant when `furnished`) with `cfg` and scores it
/// against the ground truth.
pub fn evaluate_dir(
    dir: &Path,
    furnished: bool,
    cfg: &RoomSegConfig,
) -> Result<Vec<MapScore>, EvalError> {
    let mut out = Vec::new();
    for plain in benchmark_maps(dir)? {
        let gt = ipa::load(&plain)?;
        let stem = plain
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("")
            .to_owned();
        let input = if furnished {
            plain.with_file_name(format!("{stem}_furnitures.png"))
        } else {
            plain.clone()
        };
        if !input.exists() {
            continue;
        }
        let plan = ipa::load_plan(&input)?;
        let t = std::time::Instant::now();
        let seg = segment_plan(&plan, cfg);
        let millis = t.elapsed().as_secs_f64() * 1e3;
        let scores = score(&seg.labels, &gt.rooms.labels)?;
        out.push(MapScore {
            map: stem,
            scores,
            millis,
        });
    }
    Ok(out)
}

/// Means of the per-map scores (each map counts once).
pub fn mean(scores: &[MapScore]) -> Scores {
    let n = scores.len().max(1) as f64;
    let mut m = Scores::default();
    for s in scores {
        m.precision += s.scores.precision / n;
        m.recall += s.scores.recall / n;
        m.precision_px += s.scores.precision_px / n;
        m.recall_px += s.scores.recall_px / n;
        m.segments += s.scores.segments;
        m.rooms += s.scores.rooms;
    }
    m
}

/// Segments one map image and writes the labels as a 16-bit grey PNG (0 = no room), image row 0
/// at the top like the input. Returns the room count.
pub fn segment_png(map: &Path, out: &Path, cfg: &RoomSegConfig) -> Result<u16, EvalError> {
    let plan = ipa::load_plan(map)?;
    let seg = segment_plan(&plan, cfg);
    write_labels_png(out, seg.width, seg.height, &seg.labels)?;
    Ok(seg.count)
}

/// Writes `labels` (row 0 = minimum y, i.e. the image's last row) as a 16-bit grey PNG.
pub fn write_labels_png(path: &Path, w: usize, h: usize, labels: &[u16]) -> Result<(), EvalError> {
    let err = |message: String| EvalError::Png {
        path: path.to_owned(),
        message,
    };
    let file = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Sixteen);
    let mut writer = enc.write_header().map_err(|e| err(e.to_string()))?;
    let mut data = Vec::with_capacity(w * h * 2);
    for img_row in 0..h {
        let row = h - 1 - img_row;
        for &l in &labels[row * w..(row + 1) * w] {
            data.extend_from_slice(&l.to_be_bytes());
        }
    }
    writer
        .write_image_data(&data)
        .map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_perfect_segmentation_scores_one_and_a_merge_halves_precision() {
        let gt = [1, 1, 2, 2, 0];
        let s = score(&gt, &gt).unwrap();
        assert_eq!(
            (s.precision, s.recall, s.segments, s.rooms),
            (1.0, 1.0, 2, 2)
        );
        let merged = [1, 1, 1, 1, 0];
        let s = score(&merged, &gt).unwrap();
        assert_eq!(s.precision, 0.5);
        assert_eq!(s.recall, 1.0);
        let split = [1, 2, 3, 3, 0];
        let s = score(&split, &gt).unwrap();
        assert_eq!(s.precision, 1.0);
        assert_eq!(s.recall, 0.75);
        assert_eq!(s.recall_px, 0.75);
        assert!(score(&[1], &gt).is_err());
    }

    #[test]
    fn label_pngs_round_trip_with_row_zero_at_the_bottom() {
        let dir = std::env::temp_dir().join(format!("seeker-roomseg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("l.png");
        write_labels_png(&p, 2, 2, &[1, 2, 300, 0]).unwrap();
        let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&p).unwrap()));
        let mut r = dec.read_info().unwrap();
        let mut buf = vec![0; r.output_buffer_size().unwrap()];
        r.next_frame(&mut buf).unwrap();
        let px: Vec<u16> = buf
            .chunks(2)
            .map(|c| u16::from_be_bytes([c[0], c[1]]))
            .collect();
        assert_eq!(px, vec![300, 0, 1, 2]);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Room segmentation of a furnished simulated world from 2D only and with the walls found in 3D.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldScore {
    /// The world's source.
    pub world: String,
    /// Occupancy only (walls and the furniture footprints in the mapper's obstacle band).
    pub plain: Scores,
    /// With the evidence of the depth frames.
    pub walls3d: Scores,
    /// Camera views rendered.
    pub views: usize,
    /// Occupied cells judged wall and low.
    pub wall_cells: usize,
    pub low_cells: usize,
    /// Occupied cells that are furniture (ground truth) and judged wall: should be few.
    pub furniture_as_wall: usize,
    /// Occupied cells that are walls of the plan (ground truth) and judged low: should be none.
    pub wall_as_low: usize,
}

/// Objects lower than this are no obstacle for the map (m), the mapper's floor band (§C.2) ...
const OBSTACLE_BAND_MIN_M: f64 = 0.2;
/// ... and objects higher up than this neither (its obstacle band's top).
const OBSTACLE_BAND_MAX_M: f64 = 1.5;

/// Scores the room segmentation of `world`'s fully explored map, furniture included as the
/// mapper would see it, against the world's rooms: once from the occupancy alone, once with the
/// walls found in the depth frames of `cam` rendered every `spacing_m` over the free space (8
/// headings each). Only cells free of walls and furniture count, so that both see the same room
/// areas.
pub fn evaluate_world(
    world: &World,
    cam: &CameraModel,
    spacing_m: f64,
    cfg: &RoomSegConfig,
    walls: &WallParams,
) -> WorldScore {
    let plan = &world.plan;
    let (w, h, res) = (plan.width, plan.height, plan.resolution_m);
    let centre = |i: usize| {
        (
            plan.origin_x_m + ((i % w) as f64 + 0.5) * res,
            plan.origin_y_m + ((i / w) as f64 + 0.5) * res,
        )
    };
    // Furniture footprints in the obstacle band, cell by cell.
    let mut furniture = vec![false; w * h];
    for o in &world.objects {
        if o.z_m >= OBSTACLE_BAND_MAX_M || o.top_m() <= OBSTACLE_BAND_MIN_M {
            continue;
        }
        let c = o.corners();
        let (x0, x1) = c
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p[0]), a.1.max(p[0])));
        let (y0, y1) = c
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p[1]), a.1.max(p[1])));
        let (c0, r0) = plan.cell_of(x0, y0);
        let (c1, r1) = plan.cell_of(x1, y1);
        for r in r0.max(0)..=r1.min(h as i64 - 1) {
            for cc in c0.max(0)..=c1.min(w as i64 - 1) {
                let i = r as usize * w + cc as usize;
                let (x, y) = centre(i);
                if plan.cells[i] == Cell::Free && o.contains(x, y) {
                    furniture[i] = true;
                }
            }
        }
    }
    let cell = |i: usize| match plan.cells[i] {
        Cell::Free if furniture[i] => Cell::Occupied,
        c => c,
    };
    // Views: free cells on a grid, clear of walls and furniture by the camera's distance.
    let step = ((spacing_m / res).round() as usize).max(1);
    let clear = (0.3 / res).ceil() as i64;
    let mut layer = WallLayer::new(walls.clone());
    let mut frame = CameraFrame::new(cam);
    let k = Pinhole::from(cam);
    let mut views = 0;
    for r in (step / 2..h).step_by(step) {
        for c in (step / 2..w).step_by(step) {
            let free = (-clear..=clear).all(|dr| {
                (-clear..=clear).all(|dc| {
                    let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                    cc >= 0
                        && rr >= 0
                        && (cc as usize) < w
                        && (rr as usize) < h
                        && cell(rr as usize * w + cc as usize) == Cell::Free
                })
            });
            if !free {
                continue;
            }
            let (x, y) = centre(r * w + c);
            for j in 0..8 {
                let yaw = j as f64 * std::f64::consts::FRAC_PI_4;
                render_camera(world, x, y, yaw, cam, &mut frame);
                let (sy, cy) = yaw.sin_cos();
                let pose = level_camera_pose(
                    x + cy * cam.mount_m[0] - sy * cam.mount_m[1],
                    y + sy * cam.mount_m[0] + cy * cam.mount_m[1],
                    cam.mount_m[2],
                    yaw,
                );
                let range = (cam.min_depth_m as f32, cam.max_depth_m as f32);
                layer.observe(&frame.depth_m, &k, &pose, range);
                views += 1;
            }
        }
    }
    let evidence = layer.evidence();
    let judged: Vec<Evidence> = (0..w * h)
        .map(|i| {
            if cell(i) == Cell::Occupied {
                let (x, y) = centre(i);
                evidence.at(x, y)
            } else {
                Evidence::Unknown
            }
        })
        .collect();
    let plain = segment_cells_with_walls(w, h, res, cell, None::<fn(usize) -> Evidence>, cfg);
    let with = segment_cells_with_walls(w, h, res, cell, Some(|i: usize| judged[i]), cfg);
    // Scored on the cells free of walls and furniture.
    let masked = |labels: &[u16]| -> Vec<u16> {
        labels
            .iter()
            .enumerate()
            .map(|(i, &l)| if cell(i) == Cell::Free { l } else { 0 })
            .collect()
    };
    let gt = masked(&world.rooms.labels);
    let count = |e: Evidence, f: &dyn Fn(usize) -> bool| {
        (0..w * h).filter(|&i| judged[i] == e && f(i)).count()
    };
    WorldScore {
        world: world.source.to_string(),
        plain: score(&masked(&plain.labels), &gt).unwrap_or_default(),
        walls3d: score(&masked(&with.labels), &gt).unwrap_or_default(),
        views,
        wall_cells: count(Evidence::Wall, &|_| true),
        low_cells: count(Evidence::Low, &|_| true),
        furniture_as_wall: count(Evidence::Wall, &|i| furniture[i]),
        wall_as_low: count(Evidence::Low, &|i| plan.cells[i] == Cell::Occupied),
    }
}
