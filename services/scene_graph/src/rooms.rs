//! Room nodes from the growing BEV map (STRIVE app. A.2, SysNav §4.2.1): the explored part of the
//! map is segmented ([`crate::roomseg`]), and each new component takes the id of the previous room
//! it overlaps most, so ids stay stable as the map grows. Frontiers are assigned to rooms and told
//! apart as true or inner (app. A.6).
//!
//! The cost is bounded: only the bounding box of the explored cells (plus a margin) is segmented,
//! and the service calls [`RoomTracker::update`] at a fixed period, only when the map changed.

use std::collections::HashMap;

use ipc_types::Frontier;
use seeker_sim::world::Cell;
use seeker_sim::world::segment::{RoomShape, room_shapes};

use crate::roomseg::{RoomSegConfig, segment_cells_with_walls};
use crate::walls::{Evidence, WallEvidence};

/// A borrowed view of the `map/bev` occupancy and explored layers.
#[derive(Debug, Clone, Copy)]
pub struct GridView<'a> {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    pub occupancy: &'a [u8],
    pub explored: &'a [u8],
}

/// Why a grid was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GridError {
    /// A layer's length is not `width × height`.
    #[error("grid layers of {occupancy} and {explored} cells for a {width}×{height} grid")]
    SizeMismatch {
        width: usize,
        height: usize,
        occupancy: usize,
        explored: usize,
    },
    /// Resolution or origin not finite, or resolution not positive.
    #[error("invalid grid geometry")]
    BadGeometry,
    /// The grid lacks an occupancy or explored layer.
    #[error("grid has no {0} layer")]
    MissingLayer(&'static str),
}

impl GridView<'_> {
    fn check(&self) -> Result<(), GridError> {
        let n = self.width * self.height;
        if self.occupancy.len() != n || self.explored.len() != n {
            return Err(GridError::SizeMismatch {
                width: self.width,
                height: self.height,
                occupancy: self.occupancy.len(),
                explored: self.explored.len(),
            });
        }
        if !(self.resolution_m.is_finite()
            && self.resolution_m > 0.0
            && self.origin_x_m.is_finite()
            && self.origin_y_m.is_finite())
        {
            return Err(GridError::BadGeometry);
        }
        Ok(())
    }
}

/// Tuning of room tracking.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomParams {
    pub segment: RoomSegConfig,
    /// Unknown cells kept around the explored bounding box (m).
    pub crop_margin_m: f64,
    /// A frontier farther than this from every room cell belongs to no room (m).
    pub frontier_search_m: f64,
    /// An unknown pocket enclosed by explored space and at most this large is occlusion behind
    /// furniture: its frontiers are inner (m²).
    pub max_inner_pocket_m2: f64,
}

impl Default for RoomParams {
    fn default() -> Self {
        Self {
            segment: RoomSegConfig::default(),
            crop_margin_m: 0.5,
            frontier_search_m: 0.6,
            max_inner_pocket_m2: 4.0,
        }
    }
}

/// One room node.
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    /// Stable id, from 1.
    pub id: u32,
    pub cells: u32,
    pub area_m2: f32,
    pub center_m: [f64; 2],
    pub min_m: [f64; 2],
    pub max_m: [f64; 2],
    pub first_seen_ns: u64,
    pub last_seen_ns: u64,
    /// The robot has been inside.
    pub visited: bool,
    /// Frontier ids in this room, with `true` for true frontiers.
    pub frontiers: Vec<(u32, bool)>,
    /// It had a frontier at some point (finished = had one and has none now).
    pub had_frontier: bool,
    /// Width and elongation, space not seen yet counted as open: a corridor is told by its shape
    /// long before a piece of furniture says anything.
    pub shape: RoomShape,
}

impl Room {
    pub fn has_true_frontier(&self) -> bool {
        self.frontiers.iter().any(|f| f.1)
    }
    pub fn has_inner_frontier(&self) -> bool {
        self.frontiers.iter().any(|f| !f.1)
    }
    /// Finished: no frontier of either kind left.
    pub fn explored(&self) -> bool {
        self.frontiers.is_empty()
    }
}

/// Room ids over a world-aligned window.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelGrid {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    pub origin_x_m: f64,
    pub origin_y_m: f64,
    /// Room id per cell, 0 = none.
    pub ids: Vec<u32>,
    /// Unknown-pocket id per cell (0 = not unknown), see [`RoomParams::max_inner_pocket_m2`].
    pockets: Vec<u32>,
    /// Whether each pocket (by id − 1) is enclosed and small: inner.
    pocket_inner: Vec<bool>,
}

impl LabelGrid {
    /// The cell of a world point, if inside.
    pub fn cell_of(&self, x_m: f64, y_m: f64) -> Option<(usize, usize)> {
        if self.width == 0 {
            return None;
        }
        let c = ((x_m - self.origin_x_m) / self.resolution_m).floor();
        let r = ((y_m - self.origin_y_m) / self.resolution_m).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.width && (r as usize) < self.height)
            .then_some((c as usize, r as usize))
    }

    /// The room id at a world point (0 = none).
    pub fn id_at(&self, x_m: f64, y_m: f64) -> u32 {
        self.cell_of(x_m, y_m)
            .map(|(c, r)| self.ids[r * self.width + c])
            .unwrap_or(0)
    }

    /// The nearest room id within `radius_m` of a point (0 = none).
    pub fn nearest_id(&self, x_m: f64, y_m: f64, radius_m: f64) -> u32 {
        let Some((c, r)) = self.cell_of(x_m, y_m) else {
            return 0;
        };
        let k = (radius_m / self.resolution_m).ceil() as i64;
        let mut best = (i64::MAX, 0);
        for dr in -k..=k {
            for dc in -k..=k {
                let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                if cc < 0 || rr < 0 || cc as usize >= self.width || rr as usize >= self.height {
                    continue;
                }
                let id = self.ids[rr as usize * self.width + cc as usize];
                let d = dc * dc + dr * dr;
                if id != 0 && d <= k * k && d < best.0 {
                    best = (d, id);
                }
            }
        }
        best.1
    }

    /// Whether the unknown space next to a world point is an inner pocket.
    fn inner_pocket_near(&self, x_m: f64, y_m: f64) -> bool {
        let Some((c, r)) = self.cell_of(x_m, y_m) else {
            return false;
        };
        let k = 3i64;
        let mut found_any = false;
        for dr in -k..=k {
            for dc in -k..=k {
                let (cc, rr) = (c as i64 + dc, r as i64 + dr);
                if cc < 0 || rr < 0 || cc as usize >= self.width || rr as usize >= self.height {
                    continue;
                }
                let p = self.pockets[rr as usize * self.width + cc as usize];
                if p != 0 {
                    found_any = true;
                    if !self.pocket_inner[p as usize - 1] {
                        return false;
                    }
                }
            }
        }
        found_any
    }
}

/// What an update changed.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct RoomUpdate {
    pub new_rooms: Vec<u32>,
    pub removed_rooms: Vec<u32>,
}

/// Tracks room nodes across map updates.
#[derive(Debug, Clone)]
pub struct RoomTracker {
    params: RoomParams,
    rooms: Vec<Room>,
    labels: LabelGrid,
    adjacency: Vec<(u32, u32)>,
    next_id: u32,
}

impl RoomTracker {
    pub fn new(params: RoomParams) -> Self {
        Self {
            params,
            rooms: Vec::new(),
            labels: LabelGrid::default(),
            adjacency: Vec::new(),
            next_id: 1,
        }
    }

    pub fn rooms(&self) -> &[Room] {
        &self.rooms
    }

    pub fn room(&self, id: u32) -> Option<&Room> {
        self.rooms.iter().find(|r| r.id == id)
    }

    /// Room pairs (smaller id first) connected through a doorway.
    pub fn adjacency(&self) -> &[(u32, u32)] {
        &self.adjacency
    }

    /// The room-id window of the last update.
    pub fn labels(&self) -> &LabelGrid {
        &self.labels
    }

    /// Forgets every room (a new episode).
    pub fn clear(&mut self) {
        *self = Self::new(self.params.clone());
    }

    /// Re-segments `grid` and matches the result to the previous rooms.
    pub fn update(&mut self, grid: &GridView<'_>, stamp_ns: u64) -> Result<RoomUpdate, GridError> {
        self.update_with_walls(grid, None, stamp_ns)
    }

    /// [`Self::update`] with the walls found in 3D: obstacles seen to be low are free space, and
    /// an obstacle blob with a cell seen to be wall never passes for furniture (STRIVE app. A.2).
    pub fn update_with_walls(
        &mut self,
        grid: &GridView<'_>,
        walls: Option<&WallEvidence>,
        stamp_ns: u64,
    ) -> Result<RoomUpdate, GridError> {
        grid.check()?;
        let (w, h) = (grid.width, grid.height);
        // Bounding box of explored cells.
        let (mut c0, mut r0, mut c1, mut r1) = (usize::MAX, usize::MAX, 0, 0);
        for r in 0..h {
            let row = &grid.explored[r * w..(r + 1) * w];
            if let Some(first) = row.iter().position(|&e| e != 0) {
                let last = row.iter().rposition(|&e| e != 0).unwrap_or(first);
                c0 = c0.min(first);
                c1 = c1.max(last);
                r0 = r0.min(r);
                r1 = r1.max(r);
            }
        }
        if c0 == usize::MAX {
            let removed = self.rooms.iter().map(|r| r.id).collect();
            self.rooms.clear();
            self.adjacency.clear();
            self.labels = LabelGrid::default();
            return Ok(RoomUpdate {
                new_rooms: Vec::new(),
                removed_rooms: removed,
            });
        }
        let m = (self.params.crop_margin_m / grid.resolution_m).ceil() as usize;
        let (c0, r0) = (c0.saturating_sub(m), r0.saturating_sub(m));
        let (c1, r1) = ((c1 + m).min(w - 1), (r1 + m).min(h - 1));
        let (cw, ch) = (c1 - c0 + 1, r1 - r0 + 1);
        let walls = walls.filter(|w| !w.cells.is_empty());
        let evidence = |c: usize, r: usize| {
            walls.map_or(Evidence::Unknown, |w| {
                w.at(
                    grid.origin_x_m + (c as f64 + 0.5) * grid.resolution_m,
                    grid.origin_y_m + (r as f64 + 0.5) * grid.resolution_m,
                )
            })
        };
        let cell_of = |i: usize| {
            let (c, r) = (c0 + i % cw, r0 + i / cw);
            let j = r * w + c;
            if grid.occupancy[j] != 0 {
                Cell::Occupied
            } else if grid.explored[j] != 0 {
                Cell::Free
            } else {
                Cell::Unknown
            }
        };
        let seen_of = walls.map(|_| {
            |i: usize| {
                let (c, r) = (c0 + i % cw, r0 + i / cw);
                if grid.occupancy[r * w + c] != 0 {
                    evidence(c, r)
                } else {
                    Evidence::Unknown
                }
            }
        });
        let seg = segment_cells_with_walls(
            cw,
            ch,
            grid.resolution_m,
            cell_of,
            seen_of,
            &self.params.segment,
        );
        let origin = (
            grid.origin_x_m + c0 as f64 * grid.resolution_m,
            grid.origin_y_m + r0 as f64 * grid.resolution_m,
        );

        // Overlap of each new label with the previous ids, cell by cell in world alignment.
        let old = &self.labels;
        let mut overlap: HashMap<(u16, u32), u32> = HashMap::new();
        let res = grid.resolution_m;
        if old.width > 0 && (old.resolution_m - res).abs() < 1e-9 {
            let dc = ((origin.0 - old.origin_x_m) / res).round() as i64;
            let dr = ((origin.1 - old.origin_y_m) / res).round() as i64;
            for (i, &l) in seg.labels.iter().enumerate() {
                if l == 0 {
                    continue;
                }
                let (oc, or) = ((i % cw) as i64 + dc, (i / cw) as i64 + dr);
                if oc < 0 || or < 0 || oc as usize >= old.width || or as usize >= old.height {
                    continue;
                }
                let id = old.ids[or as usize * old.width + oc as usize];
                if id != 0 {
                    *overlap.entry((l, id)).or_default() += 1;
                }
            }
        }
        let mut pairs: Vec<((u16, u32), u32)> = overlap.into_iter().collect();
        pairs.sort_unstable_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut id_of = vec![0u32; seg.count as usize + 1];
        let mut taken: Vec<u32> = Vec::new();
        for ((l, id), _) in pairs {
            if id_of[l as usize] == 0 && !taken.contains(&id) {
                id_of[l as usize] = id;
                taken.push(id);
            }
        }
        let mut update = RoomUpdate::default();
        for id in id_of.iter_mut().skip(1) {
            if *id == 0 {
                *id = self.next_id;
                self.next_id += 1;
                update.new_rooms.push(*id);
            }
        }

        // Room geometry.
        let mut acc: HashMap<u32, (u32, f64, f64, [f64; 4])> = HashMap::new();
        let ids: Vec<u32> = seg.labels.iter().map(|&l| id_of[l as usize]).collect();
        for (i, &id) in ids.iter().enumerate() {
            if id == 0 {
                continue;
            }
            let x = origin.0 + ((i % cw) as f64 + 0.5) * res;
            let y = origin.1 + ((i / cw) as f64 + 0.5) * res;
            let e =
                acc.entry(id)
                    .or_insert((0, 0.0, 0.0, [f64::MAX, f64::MAX, f64::MIN, f64::MIN]));
            e.0 += 1;
            e.1 += x;
            e.2 += y;
            e.3 = [e.3[0].min(x), e.3[1].min(y), e.3[2].max(x), e.3[3].max(y)];
        }
        let shapes = room_shapes(&seg.labels, cw, ch, res, |i| cell_of(i) == Cell::Unknown);
        let previous = std::mem::take(&mut self.rooms);
        for (l, id) in id_of.iter().copied().enumerate().skip(1) {
            let Some(&(n, sx, sy, b)) = acc.get(&id) else {
                continue;
            };
            let prev = previous.iter().find(|r| r.id == id);
            let half = res / 2.0;
            self.rooms.push(Room {
                id,
                cells: n,
                area_m2: (n as f64 * res * res) as f32,
                center_m: [sx / n as f64, sy / n as f64],
                min_m: [b[0] - half, b[1] - half],
                max_m: [b[2] + half, b[3] + half],
                first_seen_ns: prev.map_or(stamp_ns, |p| p.first_seen_ns),
                last_seen_ns: stamp_ns,
                visited: prev.is_some_and(|p| p.visited),
                frontiers: prev.map(|p| p.frontiers.clone()).unwrap_or_default(),
                had_frontier: prev.is_some_and(|p| p.had_frontier),
                shape: shapes.get(l).copied().unwrap_or_default(),
            });
        }
        self.rooms.sort_by_key(|r| r.id);
        update.removed_rooms = previous
            .iter()
            .map(|r| r.id)
            .filter(|id| !self.rooms.iter().any(|r| r.id == *id))
            .collect();
        let mut adj: Vec<(u32, u32)> = seg
            .doors
            .iter()
            .map(|&(a, b)| {
                let (a, b) = (id_of[a as usize], id_of[b as usize]);
                (a.min(b), a.max(b))
            })
            .filter(|(a, b)| a != b)
            .collect();
        adj.sort_unstable();
        adj.dedup();
        self.adjacency = adj;

        // Unknown pockets: 4-connected unknown regions of the crop; enclosed (not touching the
        // crop border) and small ones are occlusion behind furniture (app. A.6).
        let unknown: Vec<bool> = (0..cw * ch).map(|i| cell_of(i) == Cell::Unknown).collect();
        let (pockets, inner) = pockets(
            &unknown,
            cw,
            ch,
            self.params.max_inner_pocket_m2 / (res * res),
        );
        self.labels = LabelGrid {
            width: cw,
            height: ch,
            resolution_m: res,
            origin_x_m: origin.0,
            origin_y_m: origin.1,
            ids,
            pockets,
            pocket_inner: inner,
        };
        Ok(update)
    }

    /// Assigns frontiers to rooms (true or inner, app. A.6); returns rooms that became finished
    /// (had a frontier, have none now).
    pub fn assign_frontiers(&mut self, frontiers: &[Frontier]) -> Vec<u32> {
        let mut per_room: HashMap<u32, Vec<(u32, bool)>> = HashMap::new();
        for f in frontiers {
            if !(f.center_x_m.is_finite() && f.center_y_m.is_finite()) {
                continue;
            }
            let id =
                self.labels
                    .nearest_id(f.center_x_m, f.center_y_m, self.params.frontier_search_m);
            if id == 0 {
                continue;
            }
            let inner = self.labels.inner_pocket_near(f.center_x_m, f.center_y_m);
            per_room.entry(id).or_default().push((f.id, !inner));
        }
        let mut finished = Vec::new();
        for r in &mut self.rooms {
            let new = per_room.remove(&r.id).unwrap_or_default();
            if !new.is_empty() {
                r.had_frontier = true;
            } else if !r.frontiers.is_empty() {
                finished.push(r.id);
            }
            r.frontiers = new;
        }
        finished
    }

    /// Marks the room at the robot's position visited; returns its id (0 = none).
    pub fn locate_robot(&mut self, x_m: f64, y_m: f64) -> u32 {
        let id = self
            .labels
            .nearest_id(x_m, y_m, self.params.frontier_search_m);
        if let Some(r) = self.rooms.iter_mut().find(|r| r.id == id) {
            r.visited = true;
        }
        id
    }
}

/// 4-connected unknown pockets of `unknown` (ids from 1) and whether each is inner: not touching
/// the border and at most `max_inner_cells`.
fn pockets(unknown: &[bool], w: usize, h: usize, max_inner_cells: f64) -> (Vec<u32>, Vec<bool>) {
    let mut ids = vec![0u32; w * h];
    let mut inner = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if !unknown[start] || ids[start] != 0 {
            continue;
        }
        let id = inner.len() as u32 + 1;
        let (mut size, mut border) = (0usize, false);
        ids[start] = id;
        stack.push(start);
        while let Some(i) = stack.pop() {
            size += 1;
            let (c, r) = (i % w, i / w);
            if c == 0 || r == 0 || c == w - 1 || r == h - 1 {
                border = true;
            }
            let mut visit = |j: usize| {
                if unknown[j] && ids[j] == 0 {
                    ids[j] = id;
                    stack.push(j);
                }
            };
            if c > 0 {
                visit(i - 1);
            }
            if c + 1 < w {
                visit(i + 1);
            }
            if r > 0 {
                visit(i - w);
            }
            if r + 1 < h {
                visit(i + w);
            }
        }
        inner.push(!border && size as f64 <= max_inner_cells);
    }
    (ids, inner)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) const RES: f64 = 0.05;

    /// A 200 × 100 map: two 4.5 m × 4 m rooms with a doorway, fully explored; `explored_cols`
    /// limits the explored part to columns below it.
    pub(crate) struct TestMap {
        pub w: usize,
        pub h: usize,
        pub occ: Vec<u8>,
        pub exp: Vec<u8>,
    }

    impl TestMap {
        pub(crate) fn two_rooms(explored_cols: usize) -> Self {
            let (w, h) = (200, 100);
            let mut occ = vec![0u8; w * h];
            let mut exp = vec![0u8; w * h];
            for r in 5..95 {
                for c in 5..195 {
                    let wall = r == 5 || r == 94 || c == 5 || c == 194 || (99..=101).contains(&c);
                    let door = (99..=101).contains(&c) && (40..58).contains(&r);
                    if c < explored_cols {
                        if wall && !door {
                            occ[r * w + c] = 1;
                        }
                        exp[r * w + c] = 1;
                    }
                }
            }
            Self { w, h, occ, exp }
        }

        pub(crate) fn view(&self) -> GridView<'_> {
            GridView {
                width: self.w,
                height: self.h,
                resolution_m: RES,
                origin_x_m: -1.0,
                origin_y_m: -2.0,
                occupancy: &self.occ,
                explored: &self.exp,
            }
        }
    }

    #[test]
    fn a_growing_map_keeps_room_ids_and_adds_the_new_room() {
        let mut t = RoomTracker::new(RoomParams::default());
        let m = TestMap::two_rooms(110);
        let u = t.update(&m.view(), 1).unwrap();
        assert_eq!(u.new_rooms, vec![1], "{:?}", t.rooms());
        let left = t.labels().id_at(1.0, 0.5);
        assert_eq!(left, 1);
        let full = TestMap::two_rooms(200);
        let u = t.update(&full.view(), 2).unwrap();
        assert_eq!(u.new_rooms, vec![2]);
        assert_eq!(t.labels().id_at(1.0, 0.5), 1, "the first room keeps its id");
        assert_eq!(t.labels().id_at(7.0, 0.5), 2);
        assert_eq!(t.adjacency(), &[(1, 2)]);
        assert_eq!(t.room(1).unwrap().first_seen_ns, 1);
        let area = t.room(2).unwrap().area_m2;
        assert!((area - 4.4 * 4.4).abs() < 3.0, "{area}");
        // Same map again: nothing new.
        assert!(t.update(&full.view(), 3).unwrap().new_rooms.is_empty());
    }

    #[test]
    fn a_corridor_room_has_a_corridor_shape_and_the_room_off_it_not() {
        // A 1.5 m × 9.5 m corridor along the bottom, a 4 m × 3.2 m room above its middle
        // through a 0.9 m door; all explored.
        let (w, h) = (200, 100);
        let mut occ = vec![0u8; w * h];
        let mut exp = vec![0u8; w * h];
        for r in 5..100 {
            for c in 5..195 {
                let corridor = r <= 36;
                let room = (60..140).contains(&c) && r > 36;
                if !corridor && !room {
                    continue;
                }
                exp[r * w + c] = 1;
                let wall = r == 5
                    || c == 5
                    || c == 194
                    || (r == 36 && !(95..113).contains(&c))
                    || (room && (c == 60 || c == 139 || r == 99));
                if wall {
                    occ[r * w + c] = 1;
                }
            }
        }
        let m = TestMap { w, h, occ, exp };
        let mut t = RoomTracker::new(RoomParams::default());
        t.update(&m.view(), 1).unwrap();
        assert_eq!(t.rooms().len(), 2, "{:?}", t.rooms());
        let hall = t.room(t.labels().id_at(1.0, -1.0)).unwrap();
        let room = t.room(t.labels().id_at(4.0, 1.5)).unwrap();
        assert!(hall.shape.is_corridor(), "{:?}", hall.shape);
        assert!(!room.shape.is_corridor(), "{:?}", room.shape);
    }

    #[test]
    fn furniture_seen_low_in_3d_no_longer_cuts_a_room_in_two() {
        // The right room of the full map with a 1.5 m × 3.6 m block (a bed and a wardrobe side
        // by side, too large for clutter) across it, 0.2 m gaps at either end: in 2D it parts the
        // room.
        let mut m = TestMap::two_rooms(200);
        let block = |c: usize, r: usize| (140..170).contains(&c) && (10..90).contains(&r);
        for r in 0..m.h {
            for c in 0..m.w {
                if block(c, r) {
                    m.occ[r * m.w + c] = 1;
                }
            }
        }
        let mut plain = RoomTracker::new(RoomParams::default());
        plain.update(&m.view(), 1).unwrap();
        let (west, east) = ((5.0, 0.5), (8.5, 0.5));
        let id = |t: &RoomTracker, (x, y): (f64, f64)| t.labels().id_at(x, y);
        assert_ne!(id(&plain, west), id(&plain, east), "{:?}", plain.rooms());
        // The depth frames saw over the block: low; the same with its cells judged wall splits.
        let mut low = WallEvidence {
            cell_m: RES,
            cells: Default::default(),
        };
        let mut wall = low.clone();
        for r in 0..m.h {
            for c in 0..m.w {
                if block(c, r) {
                    let (x, y) = (-1.0 + (c as f64 + 0.5) * RES, -2.0 + (r as f64 + 0.5) * RES);
                    let key = ((x / RES).floor() as i32, (y / RES).floor() as i32);
                    low.cells.insert(key, Evidence::Low);
                    wall.cells.insert(key, Evidence::Wall);
                }
            }
        }
        let mut t = RoomTracker::new(RoomParams::default());
        t.update_with_walls(&m.view(), Some(&low), 1).unwrap();
        assert_eq!(t.rooms().len(), 2, "{:?}", t.rooms());
        assert_eq!(id(&t, west), id(&t, east));
        assert_ne!(id(&t, west), 0);
        let mut t = RoomTracker::new(RoomParams::default());
        t.update_with_walls(&m.view(), Some(&wall), 1).unwrap();
        assert_ne!(id(&t, west), id(&t, east));
    }

    #[test]
    fn frontiers_at_the_map_edge_are_true_and_pockets_behind_furniture_inner() {
        let mut m = TestMap::two_rooms(110);
        // An unexplored 0.5 m pocket in the left room behind a "sofa".
        for r in 20..30 {
            for c in 30..40 {
                m.exp[r * m.w + c] = 0;
            }
        }
        let mut t = RoomTracker::new(RoomParams::default());
        t.update(&m.view(), 1).unwrap();
        let at =
            |c: usize, r: usize| (-1.0 + (c as f64 + 0.5) * RES, -2.0 + (r as f64 + 0.5) * RES);
        let (ex, ey) = at(109, 50); // edge of the explored part, in the doorway region
        let (ix, iy) = at(29, 25); // beside the pocket
        let f = |id, (x, y): (f64, f64)| Frontier {
            id,
            size_cells: 10,
            center_x_m: x,
            center_y_m: y,
            birth_frame_seq: 1,
        };
        let finished = t.assign_frontiers(&[f(7, (ex, ey)), f(8, (ix, iy))]);
        assert!(finished.is_empty());
        let all: Vec<(u32, bool)> = t.rooms().iter().flat_map(|r| r.frontiers.clone()).collect();
        assert!(all.contains(&(7, true)), "{all:?}");
        assert!(all.contains(&(8, false)), "{all:?}");
        let room = t.room(t.labels().id_at(ix, iy)).unwrap();
        assert!(room.has_inner_frontier() && !room.explored());
        let room_id = room.id;
        // All frontiers resolved: that room is finished.
        let finished = t.assign_frontiers(&[]);
        assert!(finished.contains(&room_id));
        assert!(t.rooms().iter().all(|r| r.explored()));
    }

    #[test]
    fn mismatched_layers_are_refused() {
        let m = TestMap::two_rooms(200);
        let mut v = m.view();
        v.explored = &m.exp[..10];
        let mut t = RoomTracker::new(RoomParams::default());
        assert!(matches!(
            t.update(&v, 1),
            Err(GridError::SizeMismatch { .. })
        ));
        let mut v = m.view();
        v.resolution_m = f64::NAN;
        assert_eq!(t.update(&v, 1), Err(GridError::BadGeometry));
    }
}
