//! A whole world: floor plan, rooms, doors, objects and the robot's start, reproducible from
//! (source, seed) and saved as one JSON file.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::floorplan::{Cell, Door, FloorPlan, MapError, RoomMap};
use super::generate::{self, BuildingKind, GenConfig};
use super::populate::{self, Object, PopulateConfig, RoomInfo};
use super::stats::Stats;
use super::{ipa, ros_map, segment};
use crate::rng::Rng;

/// Where a world's floor plan comes from: `generated:<seed>`, `ros:<map.yaml>`, `ipa:<map.png>`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum WorldSource {
    Generated(u64),
    Ros(PathBuf),
    Ipa(PathBuf),
}

impl std::fmt::Display for WorldSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WorldSource::Generated(s) => write!(f, "generated:{s}"),
            WorldSource::Ros(p) => write!(f, "ros:{}", p.display()),
            WorldSource::Ipa(p) => write!(f, "ipa:{}", p.display()),
        }
    }
}

impl From<WorldSource> for String {
    fn from(s: WorldSource) -> String {
        s.to_string()
    }
}

impl TryFrom<String> for WorldSource {
    type Error = WorldError;
    fn try_from(s: String) -> Result<Self, WorldError> {
        s.parse()
    }
}

impl std::str::FromStr for WorldSource {
    type Err = WorldError;
    fn from_str(s: &str) -> Result<Self, WorldError> {
        let bad = || WorldError::Spec(s.to_owned());
        let (kind, arg) = s.split_once(':').ok_or_else(bad)?;
        match kind {
            "generated" => arg.parse().map(WorldSource::Generated).map_err(|_| bad()),
            "ros" if !arg.is_empty() => Ok(WorldSource::Ros(PathBuf::from(arg))),
            "ipa" if !arg.is_empty() => Ok(WorldSource::Ipa(PathBuf::from(arg))),
            _ => Err(bad()),
        }
    }
}

/// World settings (the `[world]` table of the sim config).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Seed of rooms, objects and the start pose (the floor plan's own seed is in the source).
    pub seed: u64,
    /// Building kind for room categories (generated plans use it for the layout too).
    pub kind: BuildingKind,
    pub rooms_min: usize,
    pub rooms_max: usize,
    pub wall_height_m: f64,
    pub objects: PopulateConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            kind: BuildingKind::Home,
            rooms_min: 5,
            rooms_max: 9,
            wall_height_m: 2.6,
            objects: PopulateConfig::default(),
        }
    }
}

/// Why a world could not be built or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum WorldError {
    /// The world spec is not `generated:<seed>`, `ros:<yaml>` or `ipa:<png>`.
    #[error("world spec {0:?}: expected generated:<seed>, ros:<map.yaml> or ipa:<map.png>")]
    Spec(String),
    /// The floor plan could not be loaded.
    #[error(transparent)]
    Map(#[from] MapError),
    /// The plan has no free space to start in.
    #[error("{0}: no free space large enough for the robot")]
    NoFreeSpace(String),
    /// A world file could not be read or written.
    #[error("{path}: {message}")]
    File { path: String, message: String },
}

/// The robot's start pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartPose {
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
}

/// A complete world (ground truth).
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub source: WorldSource,
    pub config: WorldConfig,
    pub plan: FloorPlan,
    pub rooms: RoomMap,
    pub doors: Vec<Door>,
    pub room_info: Vec<RoomInfo>,
    pub objects: Vec<Object>,
    pub start: StartPose,
}

impl World {
    /// Builds the world of `source` with `cfg`; the same inputs give the same world.
    pub fn build(source: &WorldSource, cfg: &WorldConfig) -> Result<Self, WorldError> {
        let pwr = match source {
            WorldSource::Generated(seed) => {
                let g = GenConfig {
                    kind: cfg.kind,
                    rooms_min: cfg.rooms_min,
                    rooms_max: cfg.rooms_max,
                    ..GenConfig::default()
                };
                generate::generate(*seed, &g)
            }
            WorldSource::Ros(yaml) => {
                let plan = ros_map::load(yaml)?;
                segment::segment_rooms(&plan, &segment::SegmentConfig::default())
            }
            WorldSource::Ipa(png) => ipa::load(png)?,
        };
        let rng = Rng::new(cfg.seed ^ 0x5eed_5eed);
        let room_info = populate::assign_categories(
            &pwr.plan,
            &pwr.rooms,
            &pwr.room_kinds,
            cfg.kind,
            &mut rng.fork(1),
        );
        let stats = Stats::builtin();
        let objects = populate::populate(
            &pwr.plan,
            &pwr.rooms,
            &room_info,
            &pwr.doors,
            &stats,
            &cfg.objects,
            &mut rng.fork(2),
        );
        let start = start_pose(
            &pwr.plan,
            &objects,
            cfg.objects.robot_radius_m,
            &mut rng.fork(3),
        )
        .ok_or_else(|| WorldError::NoFreeSpace(source.to_string()))?;
        Ok(Self {
            source: source.clone(),
            config: cfg.clone(),
            plan: pwr.plan,
            rooms: pwr.rooms,
            doors: pwr.doors,
            room_info,
            objects,
            start,
        })
    }

    /// The room label at a world point (0 = none).
    pub fn room_at(&self, x_m: f64, y_m: f64) -> u16 {
        let (c, r) = self.plan.cell_of(x_m, y_m);
        self.rooms.get(c, r)
    }

    /// Saves the world as JSON (plan and room map run-length encoded).
    pub fn save(&self, path: &Path) -> Result<(), WorldError> {
        let file = WorldFile {
            format: WORLD_FORMAT.to_owned(),
            source: self.source.clone(),
            config: self.config.clone(),
            width: self.plan.width,
            height: self.plan.height,
            resolution_m: self.plan.resolution_m,
            origin_m: [self.plan.origin_x_m, self.plan.origin_y_m],
            cells_rle: rle(self.plan.cells.iter().map(|c| *c as u16)),
            rooms_rle: rle(self.rooms.labels.iter().copied()),
            room_count: self.rooms.count,
            doors: self.doors.clone(),
            rooms: self.room_info.clone(),
            objects: self.objects.clone(),
            start: self.start,
        };
        let err = |e: &dyn std::fmt::Display| WorldError::File {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let json = serde_json::to_string(&file).map_err(|e| err(&e))?;
        std::fs::write(path, json).map_err(|e| err(&e))
    }

    /// Loads a world saved by [`World::save`].
    pub fn load(path: &Path) -> Result<Self, WorldError> {
        let err = |m: String| WorldError::File {
            path: path.display().to_string(),
            message: m,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let f: WorldFile =
            serde_json::from_str(&text).map_err(|e| err(format!("not a world file: {e}")))?;
        if f.format != WORLD_FORMAT {
            return Err(err(format!(
                "format {:?}, this build reads {WORLD_FORMAT:?}",
                f.format
            )));
        }
        let n = f
            .width
            .checked_mul(f.height)
            .filter(|&n| n <= MAX_WORLD_CELLS)
            .ok_or_else(|| {
                err(format!(
                    "map of {} x {} cells, more than the {MAX_WORLD_CELLS} a world may have",
                    f.width, f.height
                ))
            })?;
        let cells = unrle(&f.cells_rle, n)
            .ok_or_else(|| err("cell data does not match the map size".into()))?;
        let labels = unrle(&f.rooms_rle, n)
            .ok_or_else(|| err("room data does not match the map size".into()))?;
        let cells = cells
            .into_iter()
            .map(|v| match v {
                0 => Ok(Cell::Free),
                1 => Ok(Cell::Occupied),
                2 => Ok(Cell::Unknown),
                other => Err(err(format!("invalid cell value {other}"))),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let plan = FloorPlan {
            width: f.width,
            height: f.height,
            resolution_m: f.resolution_m,
            origin_x_m: f.origin_m[0],
            origin_y_m: f.origin_m[1],
            cells,
        };
        Ok(Self {
            source: f.source,
            config: f.config,
            rooms: RoomMap {
                width: f.width,
                height: f.height,
                labels,
                count: f.room_count,
            },
            plan,
            doors: f.doors,
            room_info: f.rooms,
            objects: f.objects,
            start: f.start,
        })
    }
}

const WORLD_FORMAT: &str = "seeker.world.v1";

/// Most cells a saved world may have (16384², 819 m square at 5 cm): a few bytes of run-length
/// data can claim terabytes.
pub const MAX_WORLD_CELLS: usize = 1 << 28;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorldFile {
    format: String,
    source: WorldSource,
    config: WorldConfig,
    width: usize,
    height: usize,
    resolution_m: f64,
    origin_m: [f64; 2],
    cells_rle: Vec<[u32; 2]>,
    rooms_rle: Vec<[u32; 2]>,
    room_count: u16,
    doors: Vec<Door>,
    rooms: Vec<RoomInfo>,
    objects: Vec<Object>,
    start: StartPose,
}

fn rle(values: impl Iterator<Item = u16>) -> Vec<[u32; 2]> {
    let mut out: Vec<[u32; 2]> = Vec::new();
    for v in values {
        match out.last_mut() {
            Some([last, n]) if *last == v as u32 => *n += 1,
            _ => out.push([v as u32, 1]),
        }
    }
    out
}

fn unrle(runs: &[[u32; 2]], n: usize) -> Option<Vec<u16>> {
    // The runs are checked to cover exactly `n` cells before anything is allocated.
    let total = runs
        .iter()
        .try_fold(0usize, |sum, &[_, k]| sum.checked_add(k as usize))?;
    if total != n || runs.iter().any(|&[v, _]| v > u16::MAX as u32) {
        return None;
    }
    let mut out = Vec::with_capacity(n);
    for &[v, k] in runs {
        out.extend(std::iter::repeat_n(v as u16, k as usize));
    }
    Some(out)
}

/// A start in free space with the most clearance among a few hundred samples (deterministic).
fn start_pose(
    plan: &FloorPlan,
    objects: &[Object],
    radius: f64,
    rng: &mut Rng,
) -> Option<StartPose> {
    let free: Vec<usize> = (0..plan.cells.len())
        .filter(|&i| plan.cells[i] == Cell::Free)
        .collect();
    if free.is_empty() {
        return None;
    }
    let reach = (1.0 / plan.resolution_m) as i64;
    let mut best: Option<(f64, (f64, f64))> = None;
    for _ in 0..400 {
        let i = free[rng.range_usize(0, free.len() - 1)];
        let (c, r) = ((i % plan.width) as i64, (i / plan.width) as i64);
        let (x, y) = plan.center_of(c, r);
        if objects.iter().any(|o| o.z_m < 1.0 && o.contains(x, y)) {
            continue;
        }
        // Clearance to the nearest non-free cell, up to 1 m.
        let mut clear = reach;
        'ring: for d in 1..=reach {
            for k in -d..=d {
                for (dc, dr) in [(k, d), (k, -d), (d, k), (-d, k)] {
                    if plan.get(c + dc, r + dr) != Cell::Free {
                        clear = d;
                        break 'ring;
                    }
                }
            }
        }
        let obj_clear = objects
            .iter()
            .filter(|o| o.z_m < 1.0)
            .map(|o| (o.x_m - x).hypot(o.y_m - y) - o.size_m[0].max(o.size_m[1]) / 2.0)
            .fold(f64::MAX, f64::min);
        let clearance = (clear as f64 * plan.resolution_m).min(obj_clear);
        if best.is_none_or(|(b, _)| clearance > b) {
            best = Some((clearance, (x, y)));
        }
    }
    let (clearance, (x, y)) = best?;
    if clearance <= radius + 0.1 {
        return None;
    }
    // Face the most open of 16 directions (a random offset keeps starts varied): the first view
    // then shows the room rather than the nearest wall.
    let offset = rng.range_f64(0.0, std::f64::consts::TAU / 16.0);
    let yaw = (0..16)
        .map(|k| offset + k as f64 * std::f64::consts::TAU / 16.0)
        .max_by(|&a, &b| {
            let open = |t: f64| {
                crate::render::raycast::wall_distance(plan, x, y, t.cos(), t.sin(), 20.0)
                    .unwrap_or(20.0)
            };
            open(a).total_cmp(&open(b))
        })
        .unwrap_or(0.0);
    Some(StartPose {
        x_m: x,
        y_m: y,
        yaw_rad: crate::motion::wrap(yaw),
    })
}
