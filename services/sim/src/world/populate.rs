//! Room categories and the objects in each room.
//!
//! Objects are drawn from the HM3D object–room statistics, except for a configurable share
//! (default 20 %) drawn *against* them — categories that rarely occur in the room type (the thesis'
//! "pillow in a bathroom") — so a reasoner that only knows the statistics cannot shortcut the search.

use serde::{Deserialize, Serialize};

use super::catalogue::{self, KINDS, Kind, Placement};
use super::floorplan::{Cell, Door, FloorPlan, RoomMap};
use super::generate::BuildingKind;
use super::segment;
use super::stats::{HALLWAY, ROOM_TYPES, Stats, room_index};
use crate::rng::Rng;

/// Population settings (`[objects]` of a world config).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct PopulateConfig {
    /// Share of objects placed against the statistics.
    pub against_stats_share: f64,
    /// Floor area per object.
    pub m2_per_object: f64,
    pub min_per_room: usize,
    pub max_per_room: usize,
    /// Free space kept around door centres.
    pub door_keepout_m: f64,
    /// The robot that must still pass between objects (footprint radius).
    pub robot_radius_m: f64,
    /// Clearance beyond the footprint on each side that the walkways between doors keep. A
    /// planner keeps a safety margin off obstacles and sees them through a grid that widens each
    /// by up to a cell; a slot only the bare footprint fits through (0.5 m for the wheeled
    /// robot) is not a walkway any real home leaves, and no safe planner would take it.
    pub pass_margin_m: f64,
    /// Every object of a room standing on the floor or hung on a wall can be walked up to (with
    /// the footprint and margin above) within this distance of its footprint: furniture does
    /// not wall off a corner of a room.
    pub approach_m: f64,
}

impl Default for PopulateConfig {
    fn default() -> Self {
        Self {
            against_stats_share: 0.2,
            m2_per_object: 2.5,
            min_per_room: 2,
            max_per_room: 20,
            door_keepout_m: 0.9,
            robot_radius_m: 0.25,
            pass_margin_m: 0.1,
            approach_m: 0.75,
        }
    }
}

/// One room of the world (ground truth: only the simulator's sensors and metrics may read it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoomInfo {
    /// Label in the room map.
    pub label: u16,
    /// One of [`ROOM_TYPES`].
    pub category: String,
    pub area_m2: f64,
    pub centroid_m: [f64; 2],
}

/// One object (ground truth).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Object {
    pub id: u32,
    pub category: String,
    /// Room label it stands in.
    pub room: u16,
    /// Centre of its footprint.
    pub x_m: f64,
    pub y_m: f64,
    /// Height of its bottom above the floor (on a surface or wall-mounted: > 0).
    pub z_m: f64,
    /// Rotation of its footprint; its front faces +x rotated by yaw.
    pub yaw_rad: f64,
    /// Side to side, front to back, height.
    pub size_m: [f64; 3],
    pub colour: String,
    pub material: String,
    /// The object it stands on.
    pub supported_by: Option<u32>,
    /// Placed against the statistics.
    pub against_stats: bool,
}

impl Object {
    /// Footprint corners in the world (counter-clockwise).
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.yaw_rad.sin_cos();
        let (hl, hd) = (self.size_m[0] / 2.0, self.size_m[1] / 2.0);
        // Local frame: x = front (depth axis), y = side (length axis).
        [[-hd, -hl], [hd, -hl], [hd, hl], [-hd, hl]]
            .map(|[lx, ly]| [self.x_m + c * lx - s * ly, self.y_m + s * lx + c * ly])
    }

    /// Whether world point (x, y) lies inside the footprint.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (s, c) = self.yaw_rad.sin_cos();
        let (dx, dy) = (x - self.x_m, y - self.y_m);
        let (lx, ly) = (c * dx + s * dy, -s * dx + c * dy);
        lx.abs() <= self.size_m[1] / 2.0 && ly.abs() <= self.size_m[0] / 2.0
    }

    /// Top height above the floor.
    pub fn top_m(&self) -> f64 {
        self.z_m + self.size_m[2]
    }
}

fn room_areas(plan: &FloorPlan, rooms: &RoomMap) -> Vec<(f64, [f64; 2])> {
    let n = rooms.count as usize;
    let mut acc = vec![(0usize, 0.0, 0.0); n];
    for r in 0..plan.height {
        for c in 0..plan.width {
            let l = rooms.labels[r * plan.width + c] as usize;
            if l > 0 && l <= n {
                let (x, y) = plan.center_of(c as i64, r as i64);
                acc[l - 1].0 += 1;
                acc[l - 1].1 += x;
                acc[l - 1].2 += y;
            }
        }
    }
    let cell = plan.resolution_m * plan.resolution_m;
    acc.into_iter()
        .map(|(k, sx, sy)| {
            let k1 = k.max(1) as f64;
            (k as f64 * cell, [sx / k1, sy / k1])
        })
        .collect()
}

/// Gives every room a category: the generator's hint when it has one, else by size and building
/// kind (a home gets its living room, kitchen, bedroom and bathroom first).
pub fn assign_categories(
    plan: &FloorPlan,
    rooms: &RoomMap,
    hints: &[Option<String>],
    kind: BuildingKind,
    rng: &mut Rng,
) -> Vec<RoomInfo> {
    let areas = room_areas(plan, rooms);
    let n = areas.len();
    let mut category: Vec<Option<&str>> = (0..n)
        // Hints name rooms like `living_room`; ones outside the statistics (a closet) get a category by size.
        .map(|i| {
            hints
                .get(i)
                .cloned()
                .flatten()
                .and_then(|h| room_index(&h.replace('_', " ")))
                .map(|k| ROOM_TYPES[k])
        })
        .collect();
    // A corridor of a floor plan without room names is a hallway: furnishing it as the living
    // room (it is the largest room of most floors) puts sofas and beds along the corridors.
    let shapes = segment::room_shapes(
        &rooms.labels,
        rooms.width,
        rooms.height,
        plan.resolution_m,
        |_| false,
    );
    for (i, c) in category.iter_mut().enumerate() {
        if c.is_none() && shapes.get(i + 1).is_some_and(|s| s.is_corridor()) {
            *c = Some(ROOM_TYPES[HALLWAY]);
        }
    }
    let mut free: Vec<usize> = (0..n)
        .filter(|&i| category[i].is_none() && areas[i].0 > 0.5)
        .collect();
    // Largest first.
    free.sort_by(|&a, &b| areas[b].0.total_cmp(&areas[a].0).then(a.cmp(&b)));
    let required: &[&str] = match kind {
        BuildingKind::Home => &["living room", "kitchen", "bedroom", "bathroom"],
        BuildingKind::Office => &["office", "kitchen", "bathroom", "office"],
    };
    for &want in required {
        if free.is_empty() {
            break;
        }
        // Bathrooms take the smallest room, the rest the largest left.
        let pick = if want == "bathroom" {
            free.len() - 1
        } else {
            0
        };
        let i = free.remove(pick);
        category[i] = Some(want);
    }
    for i in free {
        let small = areas[i].0 < 8.0;
        let options: &[(&str, f64)] = match (kind, small) {
            (BuildingKind::Home, true) => &[
                ("bathroom", 3.0),
                ("laundry room", 1.5),
                ("office", 1.0),
                ("bedroom", 1.0),
            ],
            (BuildingKind::Home, false) => &[
                ("bedroom", 4.0),
                ("dining room", 1.5),
                ("office", 1.0),
                ("rec room", 0.7),
                ("garage", 0.4),
            ],
            (BuildingKind::Office, true) => {
                &[("office", 3.0), ("bathroom", 1.0), ("laundry room", 0.3)]
            }
            (BuildingKind::Office, false) => {
                &[("office", 4.0), ("rec room", 1.0), ("dining room", 0.7)]
            }
        };
        let w: Vec<f64> = options.iter().map(|o| o.1).collect();
        category[i] = Some(options[rng.weighted(&w).unwrap_or(0)].0);
    }
    (0..n)
        .map(|i| RoomInfo {
            label: i as u16 + 1,
            category: category[i].unwrap_or("hallway").to_owned(),
            area_m2: areas[i].0,
            centroid_m: areas[i].1,
        })
        .collect()
}

/// Occupancy of placed objects at plan resolution, for overlap and passage checks.
struct Footprints {
    width: usize,
    height: usize,
    cells: Vec<bool>,
}

impl Footprints {
    fn mark(&mut self, plan: &FloorPlan, o: &Object, value: bool) {
        for (c, r) in footprint_cells(plan, o, 0.0) {
            if c >= 0 && r >= 0 && (c as usize) < self.width && (r as usize) < self.height {
                self.cells[r as usize * self.width + c as usize] = value;
            }
        }
    }
    fn get(&self, c: i64, r: i64) -> bool {
        c >= 0
            && r >= 0
            && (c as usize) < self.width
            && (r as usize) < self.height
            && self.cells[r as usize * self.width + c as usize]
    }
}

/// Cells covered by an object's footprint grown by `margin_m`.
fn footprint_cells(plan: &FloorPlan, o: &Object, margin_m: f64) -> Vec<(i64, i64)> {
    let grown = Object {
        size_m: [
            o.size_m[0] + 2.0 * margin_m,
            o.size_m[1] + 2.0 * margin_m,
            o.size_m[2],
        ],
        ..o.clone()
    };
    let cs = grown.corners();
    let (minx, maxx) = cs
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[0]), b.max(p[0])));
    let (miny, maxy) = cs
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[1]), b.max(p[1])));
    let (c0, r0) = plan.cell_of(minx, miny);
    let (c1, r1) = plan.cell_of(maxx, maxy);
    let mut out = Vec::new();
    for r in r0..=r1 {
        for c in c0..=c1 {
            let (x, y) = plan.center_of(c, r);
            if grown.contains(x, y) {
                out.push((c, r));
            }
        }
    }
    out
}

fn colour_and_material(k: &Kind, rng: &mut Rng) -> (String, String) {
    let c = k.colours[rng.range_usize(0, k.colours.len() - 1)];
    let m = k.materials[rng.range_usize(0, k.materials.len() - 1)];
    (c.to_owned(), m.to_owned())
}

/// Unit vector from a free cell to the nearest wall among the four axis directions within `reach`.
fn wall_direction(plan: &FloorPlan, c: i64, r: i64, reach: i64) -> Option<(f64, f64)> {
    let mut best: Option<(i64, (f64, f64))> = None;
    for (dc, dr) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
        for k in 1..=reach {
            if plan.get(c + dc * k, r + dr * k) != Cell::Free {
                if best.is_none_or(|(d, _)| k < d) {
                    best = Some((k, (dc as f64, dr as f64)));
                }
                break;
            }
        }
    }
    best.map(|(_, d)| d)
}

/// Places the objects of every room.
pub fn populate(
    plan: &FloorPlan,
    rooms: &RoomMap,
    infos: &[RoomInfo],
    doors: &[Door],
    stats: &Stats,
    cfg: &PopulateConfig,
    rng: &mut Rng,
) -> Vec<Object> {
    let mut objects: Vec<Object> = Vec::new();
    // Ids while placing never repeat (objects are removed on the way, so the list's length
    // would give a later object the id of an earlier one and its support references would
    // point at the wrong object); they become positions in the final list at the end.
    let mut next_id = 0u32;
    let mut fp = Footprints {
        width: plan.width,
        height: plan.height,
        cells: vec![false; plan.width * plan.height],
    };
    let names: Vec<&str> = KINDS.iter().map(|k| k.name).collect();
    // Free cells of each room, for sampling positions.
    let mut room_cells: Vec<Vec<(i64, i64)>> = vec![Vec::new(); infos.len()];
    for r in 0..plan.height {
        for c in 0..plan.width {
            let l = rooms.labels[r * plan.width + c] as usize;
            if l > 0 && l <= infos.len() && plan.cells[r * plan.width + c] == Cell::Free {
                room_cells[l - 1].push((c as i64, r as i64));
            }
        }
    }
    for (ri, info) in infos.iter().enumerate() {
        let Some(room_type) = room_index(&info.category) else {
            continue;
        };
        if room_cells[ri].is_empty() {
            continue;
        }
        let mut rrng = rng.fork(info.label as u64);
        let n = ((info.area_m2 / cfg.m2_per_object).round() as usize)
            .clamp(cfg.min_per_room, cfg.max_per_room);
        let prior = stats.weights_in_room(room_type, &names);
        // "Against the statistics": kinds whose share of sightings in this room type is low.
        let against: Vec<f64> = names
            .iter()
            .map(|nm| match stats.get(nm) {
                Some(s) if s.room_share(room_type) < 0.05 => 1.0,
                _ => 0.0,
            })
            .collect();
        let first_in_room = objects.len();
        let mut per_kind = vec![0u8; KINDS.len()];
        // The share against the statistics is fixed per room up front (stochastic rounding), so
        // that harder-to-place kinds do not erode it.
        let want_against = (n as f64 * cfg.against_stats_share + rrng.f64()).floor() as usize;
        let mut attempts = 0;
        let mut placed = 0;
        let mut placed_against = 0;
        while placed < n && attempts < n * 8 {
            attempts += 1;
            let against_stats = placed_against < want_against;
            let weights: Vec<f64> = (0..KINDS.len())
                .map(|k| {
                    if per_kind[k] >= KINDS[k].max_per_room {
                        0.0
                    } else if against_stats {
                        against[k]
                    } else {
                        prior[k]
                    }
                })
                .collect();
            let Some(k) = rrng.weighted(&weights) else {
                continue;
            };
            let kind = &KINDS[k];
            let jitter = |r: &mut Rng| r.range_f64(0.9, 1.1);
            let size = [
                kind.size_m[0] * jitter(&mut rrng),
                kind.size_m[1] * jitter(&mut rrng),
                kind.size_m[2] * jitter(&mut rrng),
            ];
            let (colour, material) = colour_and_material(kind, &mut rrng);
            let id = next_id;
            next_id += 1;
            let base = Object {
                id,
                category: kind.name.to_owned(),
                room: info.label,
                x_m: 0.0,
                y_m: 0.0,
                z_m: 0.0,
                yaw_rad: 0.0,
                size_m: size,
                colour,
                material,
                supported_by: None,
                against_stats,
            };
            let obj = match kind.placement {
                Placement::OnSurface => {
                    place_on_surface(base, &objects[first_in_room..], &mut rrng)
                }
                Placement::WallMounted(cm) => place_on_wall(
                    plan,
                    rooms,
                    &room_cells[ri],
                    base,
                    cm as f64 / 100.0,
                    &mut rrng,
                ),
                Placement::Floor | Placement::AgainstWall => place_on_floor(
                    plan,
                    rooms,
                    &fp,
                    &room_cells[ri],
                    doors,
                    cfg,
                    base,
                    kind.placement,
                    &mut rrng,
                ),
            };
            if let Some(o) = obj {
                if o.z_m == 0.0 {
                    fp.mark(plan, &o, true);
                }
                per_kind[k] += 1;
                placed_against += o.against_stats as usize;
                objects.push(o);
                placed += 1;
            }
        }
        // The robot must still get from every door of the room to every other, into the room
        // and up to every floor object: drop floor objects, last first, until it can.
        let pass = Passage {
            radius_m: cfg.robot_radius_m + cfg.pass_margin_m,
            approach_m: cfg.approach_m,
        };
        loop {
            let placed = &objects[first_in_room..];
            let check = room_check(plan, rooms, &fp, info.label, doors, placed, pass);
            if check.doors_joined && check.unreachable.is_empty() {
                break;
            }
            // An object hung on a wall out of reach blocks nothing: it goes itself. Otherwise the
            // last floor object goes (the newest is the likeliest to have closed a passage).
            let hung = check
                .unreachable
                .iter()
                .copied()
                .find(|&i| placed[i].z_m > 0.0);
            let Some(pos) = hung.or_else(|| placed.iter().rposition(|o| o.z_m == 0.0)) else {
                break;
            };
            let removed = objects.remove(first_in_room + pos);
            if removed.z_m == 0.0 {
                fp.mark(plan, &removed, false);
            }
            objects.retain(|o| o.supported_by != Some(removed.id));
        }
    }
    // Ids are positions in the final list; fix up support references after removals.
    let old_ids: Vec<u32> = objects.iter().map(|o| o.id).collect();
    for (i, o) in objects.iter_mut().enumerate() {
        o.id = i as u32;
    }
    for o in &mut objects {
        if let Some(s) = o.supported_by {
            o.supported_by = old_ids.iter().position(|&x| x == s).map(|p| p as u32);
        }
    }
    objects
}

/// A floor object keeps this much free space from walls and other footprints.
const FLOOR_CLEARANCE_M: f64 = 0.05;

#[allow(clippy::too_many_arguments)] // one call site; a struct would only rename the arguments
fn place_on_floor(
    plan: &FloorPlan,
    rooms: &RoomMap,
    fp: &Footprints,
    cells: &[(i64, i64)],
    doors: &[Door],
    cfg: &PopulateConfig,
    mut o: Object,
    placement: Placement,
    rng: &mut Rng,
) -> Option<Object> {
    let reach = ((o.size_m[0].max(o.size_m[1]) / 2.0 + 0.3) / plan.resolution_m).ceil() as i64;
    for _ in 0..60 {
        let (c, r) = cells[rng.range_usize(0, cells.len() - 1)];
        let (cx, cy) = plan.center_of(c, r);
        if placement == Placement::AgainstWall {
            // A cell away from every wall is no spot for this kind: draw another (most cells of a
            // large room are such, so giving up here would leave beds and toilets unplaced).
            let Some((dx, dy)) = wall_direction(plan, c, r, reach) else {
                continue;
            };
            // Back to the wall: the front faces away from it.
            o.yaw_rad = (-dy).atan2(-dx);
            // Slide until the back touches the wall.
            let mut k = 0;
            while plan.get(c + (dx as i64) * (k + 1), r + (dy as i64) * (k + 1)) == Cell::Free {
                k += 1;
            }
            let wall_x = cx + dx * (k as f64 + 0.5) * plan.resolution_m;
            let wall_y = cy + dy * (k as f64 + 0.5) * plan.resolution_m;
            // The gap must exceed the clearance the footprint test below keeps from walls,
            // else the wall cell behind the back fails it and no such object is ever placed.
            let back = o.size_m[1] / 2.0 + FLOOR_CLEARANCE_M + 0.01;
            o.x_m = wall_x - dx * back;
            o.y_m = wall_y - dy * back;
        } else {
            o.yaw_rad = rng.range_usize(0, 3) as f64 * std::f64::consts::FRAC_PI_2
                + rng.range_f64(-0.2, 0.2);
            o.x_m = cx;
            o.y_m = cy;
        }
        let ok = footprint_cells(plan, &o, FLOOR_CLEARANCE_M)
            .iter()
            .all(|&(fc, fr)| {
                plan.get(fc, fr) == Cell::Free && rooms.get(fc, fr) == o.room && !fp.get(fc, fr)
            })
            && doors.iter().all(|d| {
                (d.x_m - o.x_m).hypot(d.y_m - o.y_m)
                    > cfg.door_keepout_m + o.size_m[0].max(o.size_m[1]) / 2.0
            });
        if ok {
            return Some(o);
        }
    }
    None
}

fn place_on_wall(
    plan: &FloorPlan,
    rooms: &RoomMap,
    cells: &[(i64, i64)],
    mut o: Object,
    z: f64,
    rng: &mut Rng,
) -> Option<Object> {
    for _ in 0..40 {
        let (c, r) = cells[rng.range_usize(0, cells.len() - 1)];
        let Some((dx, dy)) = wall_direction(plan, c, r, 1) else {
            continue;
        };
        let (cx, cy) = plan.center_of(c, r);
        o.yaw_rad = (-dy).atan2(-dx);
        o.x_m = cx + dx * (0.5 * plan.resolution_m - o.size_m[1] / 2.0);
        o.y_m = cy + dy * (0.5 * plan.resolution_m - o.size_m[1] / 2.0);
        o.z_m = z;
        // Wall behind the whole width, inside the room: a spot drawn near a doorway or a
        // corner would otherwise hang the object across the opening (seen: a TV 1.1 m up
        // reaching 0.34 m into a 0.9 m door, which the robot's obstacle band then closed) or
        // through the next wall.
        let inside = footprint_cells(plan, &o, 0.0)
            .iter()
            .all(|&(fc, fr)| plan.get(fc, fr) == Cell::Free && rooms.get(fc, fr) == o.room);
        // Points half a cell behind the back, every half cell along the width.
        let res = plan.resolution_m;
        let behind = o.size_m[1] / 2.0 + 0.5 * res;
        let steps = (o.size_m[0] / (0.5 * res)).ceil() as i64;
        let flush = (0..=steps).all(|k| {
            let t = -o.size_m[0] / 2.0 + o.size_m[0] * k as f64 / steps.max(1) as f64;
            let (x, y) = (o.x_m + dx * behind - dy * t, o.y_m + dy * behind + dx * t);
            let (bc, br) = plan.cell_of(x, y);
            plan.get(bc, br) != Cell::Free
        });
        if inside && flush {
            return Some(o);
        }
    }
    None
}

fn place_on_surface(mut o: Object, room_objects: &[Object], rng: &mut Rng) -> Option<Object> {
    let supporters: Vec<&Object> = room_objects
        .iter()
        .filter(|s| {
            s.z_m == 0.0
                && catalogue::kind(&s.category).is_some_and(|k| k.surface)
                && s.size_m[0] >= o.size_m[0] + 0.05
                && s.size_m[1] >= o.size_m[1] + 0.05
        })
        .collect();
    if supporters.is_empty() {
        return None;
    }
    let s = supporters[rng.range_usize(0, supporters.len() - 1)];
    let (ux, uy) = (
        (s.size_m[1] - o.size_m[1]) / 2.0,
        (s.size_m[0] - o.size_m[0]) / 2.0,
    );
    let (lx, ly) = (rng.range_f64(-ux, ux), rng.range_f64(-uy, uy));
    let (sn, cs) = s.yaw_rad.sin_cos();
    o.x_m = s.x_m + cs * lx - sn * ly;
    o.y_m = s.y_m + sn * lx + cs * ly;
    o.z_m = s.top_m();
    o.yaw_rad = s.yaw_rad;
    o.supported_by = Some(s.id);
    Some(o)
}

/// What a room must leave passable: a robot of `radius_m` moves between its doors and comes
/// within `approach_m` of each object not standing on another.
#[derive(Debug, Clone, Copy)]
struct Passage {
    radius_m: f64,
    approach_m: f64,
}

/// What [`room_check`] found.
struct RoomCheck {
    /// Every door of the room reaches every other through the room.
    doors_joined: bool,
    /// Indices into `placed` of the objects (on the floor or on a wall) no one can walk up to.
    unreachable: Vec<usize>,
}

/// Whether a robot can move between every door of room `label`, into it, and up to each of its
/// objects among `placed` that stands on the floor or hangs on a wall.
fn room_check(
    plan: &FloorPlan,
    rooms: &RoomMap,
    fp: &Footprints,
    label: u16,
    doors: &[Door],
    placed: &[Object],
    pass: Passage,
) -> RoomCheck {
    let rad = (pass.radius_m / plan.resolution_m).ceil() as i64;
    let clear = |c: i64, r: i64| {
        for dr in -rad..=rad {
            for dc in -rad..=rad {
                if dc * dc + dr * dr <= rad * rad
                    && (plan.get(c + dc, r + dr) == Cell::Occupied || fp.get(c + dc, r + dr))
                {
                    return false;
                }
            }
        }
        true
    };
    let in_room = |c: i64, r: i64| {
        rooms.get(c, r) == label || (rooms.get(c, r) == 0 && plan.get(c, r) == Cell::Free)
    };
    let door_cells: Vec<(i64, i64)> = doors
        .iter()
        .filter(|d| d.rooms.0 == label || d.rooms.1 == label)
        .map(|d| plan.cell_of(d.x_m, d.y_m))
        .collect();
    if door_cells.is_empty() {
        return RoomCheck {
            doors_joined: true,
            unreachable: Vec::new(),
        };
    }
    // Flood from the first door through clear cells of the room (door cells themselves count as room).
    let (w, h) = (plan.width, plan.height);
    let mut seen = vec![false; w * h];
    let mut stack = vec![door_cells[0]];
    let idx = |c: i64, r: i64| r as usize * w + c as usize;
    let inside = |c: i64, r: i64| c >= 0 && r >= 0 && (c as usize) < w && (r as usize) < h;
    while let Some((c, r)) = stack.pop() {
        if !inside(c, r) || seen[idx(c, r)] {
            continue;
        }
        let is_door = door_cells
            .iter()
            .any(|&(dc, dr)| (dc - c).abs() <= 1 && (dr - r).abs() <= 1);
        let passable = is_door || (in_room(c, r) && clear(c, r));
        if !passable {
            continue;
        }
        seen[idx(c, r)] = true;
        stack.extend([(c + 1, r), (c - 1, r), (c, r + 1), (c, r - 1)]);
    }
    let doors_joined = door_cells
        .iter()
        .all(|&(c, r)| inside(c, r) && seen[idx(c, r)]);
    let unreachable = placed
        .iter()
        .enumerate()
        .filter(|(_, o)| o.supported_by.is_none())
        .filter(|(_, o)| {
            !footprint_cells(plan, o, pass.approach_m)
                .into_iter()
                .any(|(c, r)| inside(c, r) && seen[idx(c, r)])
        })
        .map(|(i, _)| i)
        .collect();
    RoomCheck {
        doors_joined,
        unreachable,
    }
}
