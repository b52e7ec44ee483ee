//! Frontier candidates from the global map (§C.2, §C.7).
//!
//! A frontier cell is an explored free cell — explored, and not within the robot radius of an
//! obstacle (obstacles are dilated first, §C.7) — in the robot-connected free component (seeded
//! from every free cell within `seed_union_m` of the robot), with an
//! unknown 4-neighbour. Isolated frontier cells are removed (morphological filtering), the rest
//! are grouped into 8-connected pieces, pieces smaller than `min_size_cells` are dropped (unless
//! no larger piece is left), and
//! candidates within `robot_clear_m` of the robot or near the crop border are removed — unless
//! none is left inside the crop: then the pieces beyond it are what there is to explore. At most
//! `max_candidates` remain, the best by size / distance. Ids and birth frames persist while a
//! frontier stays within `match_radius_m` of where it was.
//!
//! [`Frontiers::update`] reworks only the region the last frames wrote (plus whatever newly
//! connects to the robot's component); [`Frontiers::recompute`] rebuilds from scratch and also
//! catches components split by new obstacles.

use ipc_types::Frontier;

use crate::map::{CellBox, GlobalMap};
use crate::mapper::RobotPose;

/// Frontier filtering parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontierParams {
    /// Smallest piece kept, in cells.
    pub min_size_cells: usize,
    /// No candidate closer than this to the robot (§C.7: 0.7 m).
    pub robot_clear_m: f64,
    /// Half the crop edge (§C.2: 22.4 m / 2); candidates must lie inside it ...
    pub crop_half_m: f64,
    /// ... by at least this much (§C.7: none near the crop border).
    pub border_margin_m: f64,
    /// Candidates passed on (§C.2: 32).
    pub max_candidates: usize,
    /// A frontier within this distance of one from the last call keeps its id and birth view.
    pub match_radius_m: f64,
    /// When the robot's own cell is not free (inside the dilation), the component is seeded
    /// from the nearest free cell within this radius.
    pub seed_search_m: f64,
    /// Free cells this close to the robot all join its component.
    pub seed_union_m: f64,
}

impl Default for FrontierParams {
    fn default() -> Self {
        Self {
            min_size_cells: 6,
            robot_clear_m: 0.7,
            crop_half_m: 11.2,
            border_margin_m: 0.5,
            max_candidates: 32,
            match_radius_m: 1.0,
            seed_search_m: 1.0,
            seed_union_m: 0.75,
        }
    }
}

/// Incremental frontier state.
#[derive(Debug, Clone)]
pub struct Frontiers {
    pub params: FrontierParams,
    epoch: Option<u64>,
    comp: Vec<u8>,
    front: Vec<u8>,
    cells: Vec<u32>,
    mark: Vec<u32>,
    mark_gen: u32,
    queue: Vec<u32>,
    tracks: Vec<Frontier>,
    next_id: u32,
}

#[inline]
fn free(map: &GlobalMap, i: usize) -> bool {
    map.explored()[i] != 0 && !map.is_inflated(i)
}

#[inline]
fn has_unknown_neighbour(map: &GlobalMap, i: usize) -> bool {
    let n = map.size();
    let (c, r) = (i % n, i / n);
    let e = map.explored();
    (c > 0 && e[i - 1] == 0)
        || (c + 1 < n && e[i + 1] == 0)
        || (r > 0 && e[i - n] == 0)
        || (r + 1 < n && e[i + n] == 0)
}

impl Frontiers {
    /// Empty state for a map of `size × size` cells.
    pub fn new(params: FrontierParams, size: usize) -> Self {
        Self {
            params,
            epoch: None,
            comp: vec![0; size * size],
            front: vec![0; size * size],
            cells: Vec::new(),
            mark: vec![0; size * size],
            mark_gen: 0,
            queue: Vec::new(),
            tracks: Vec::new(),
            next_id: 0,
        }
    }

    /// Frontier cells (indices into the map) of the robot-connected component.
    pub fn cells(&self) -> &[u32] {
        &self.cells
    }

    fn seed(&self, map: &GlobalMap, robot: &RobotPose) -> Option<usize> {
        let (rc, rr) = map.cell_of(robot.x_m, robot.y_m)?;
        let n = map.size();
        let reach = (self.params.seed_search_m / map.resolution_m()).ceil() as isize;
        let mut best: Option<(isize, usize)> = None;
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let d2 = dr * dr + dc * dc;
                if d2 > reach * reach || best.is_some_and(|(b, _)| b <= d2) {
                    continue;
                }
                let (c, r) = (rc as isize + dc, rr as isize + dr);
                if c < 0 || r < 0 || c >= n as isize || r >= n as isize {
                    continue;
                }
                let i = r as usize * n + c as usize;
                if free(map, i) {
                    best = Some((d2, i));
                }
            }
        }
        best.map(|(_, i)| i)
    }

    /// Adds the free cells 4-connected to the queued ones to the component.
    fn flood(&mut self, map: &GlobalMap) {
        let n = map.size();
        while let Some(i) = self.queue.pop() {
            let i = i as usize;
            if has_unknown_neighbour(map, i) && self.front[i] == 0 {
                self.front[i] = 1;
                self.cells.push(i as u32);
            }
            let (c, r) = (i % n, i / n);
            let visit = |j: usize, comp: &mut Vec<u8>, q: &mut Vec<u32>| {
                if comp[j] == 0 && free(map, j) {
                    comp[j] = 1;
                    q.push(j as u32);
                }
            };
            if c > 0 {
                visit(i - 1, &mut self.comp, &mut self.queue);
            }
            if c + 1 < n {
                visit(i + 1, &mut self.comp, &mut self.queue);
            }
            if r > 0 {
                visit(i - n, &mut self.comp, &mut self.queue);
            }
            if r + 1 < n {
                visit(i + n, &mut self.comp, &mut self.queue);
            }
        }
    }

    /// Full recompute: the component from the robot, its frontier cells and the candidates.
    pub fn recompute(
        &mut self,
        map: &mut GlobalMap,
        robot: &RobotPose,
        frame_seq: u64,
    ) -> Vec<Frontier> {
        map.take_dirty();
        self.rebuild(map, robot);
        self.candidates(map, robot, frame_seq)
    }

    fn rebuild(&mut self, map: &GlobalMap, robot: &RobotPose) {
        self.comp.iter_mut().for_each(|v| *v = 0);
        self.front.iter_mut().for_each(|v| *v = 0);
        self.cells.clear();
        self.epoch = Some(map.epoch());
        if let Some(s) = self.seed(map, robot) {
            self.comp[s] = 1;
            self.queue.push(s as u32);
            self.flood(map);
        }
        // Between furniture the robot's own cell can sit in a pocket of the dilated map a few
        // dozen cells large, cut off from the rest by dilation artefacts it can drive through
        // (seen: 64 cells, no frontier, while the house's component was 0.56 m away; the
        // robot then held for 250 s). Every free cell near the robot joins the component.
        let Some((rc, rr)) = map.cell_of(robot.x_m, robot.y_m) else {
            return;
        };
        let n = map.size() as isize;
        let reach = (self.params.seed_union_m / map.resolution_m()).ceil() as isize;
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let (c, r) = (rc as isize + dc, rr as isize + dr);
                if dr * dr + dc * dc > reach * reach || c < 0 || r < 0 || c >= n || r >= n {
                    continue;
                }
                let i = (r * n + c) as usize;
                if self.comp[i] == 0 && free(map, i) {
                    self.comp[i] = 1;
                    self.queue.push(i as u32);
                    self.flood(map);
                }
            }
        }
    }

    /// Incremental update from the map's dirty region, falling back to a full rebuild when the
    /// map moved or the robot left the known component.
    pub fn update(
        &mut self,
        map: &mut GlobalMap,
        robot: &RobotPose,
        frame_seq: u64,
    ) -> Vec<Frontier> {
        let dirty = map.take_dirty();
        let seed = self.seed(map, robot);
        let fresh = self.epoch == Some(map.epoch()) && seed.is_some_and(|s| self.comp[s] != 0);
        if !fresh {
            self.rebuild(map, robot);
        } else if let Some(b) = dirty {
            self.rework(map, b);
        }
        self.candidates(map, robot, frame_seq)
    }

    fn rework(&mut self, map: &GlobalMap, b: CellBox) {
        let n = map.size();
        let b = b.grown(1, n, n);
        // Cells that stopped being free leave the component.
        for r in b.r0..=b.r1 {
            for c in b.c0..=b.c1 {
                let i = r * n + c;
                if self.comp[i] != 0 && !free(map, i) {
                    self.comp[i] = 0;
                    self.front[i] = 0;
                }
            }
        }
        // New free cells touching the component join it (and whatever they connect to).
        for r in b.r0..=b.r1 {
            for c in b.c0..=b.c1 {
                let i = r * n + c;
                if self.comp[i] != 0 || !free(map, i) {
                    continue;
                }
                let touches = (c > 0 && self.comp[i - 1] != 0)
                    || (c + 1 < n && self.comp[i + 1] != 0)
                    || (r > 0 && self.comp[i - n] != 0)
                    || (r + 1 < n && self.comp[i + n] != 0);
                if touches {
                    self.comp[i] = 1;
                    self.queue.push(i as u32);
                    self.flood(map);
                }
            }
        }
        // Frontier status can only have changed inside the box.
        for r in b.r0..=b.r1 {
            for c in b.c0..=b.c1 {
                let i = r * n + c;
                let now = self.comp[i] != 0 && has_unknown_neighbour(map, i);
                if now && self.front[i] == 0 {
                    self.cells.push(i as u32);
                }
                self.front[i] = now as u8;
            }
        }
        let front = &self.front;
        self.cells.retain(|&i| front[i as usize] != 0);
    }

    /// Groups the frontier cells, filters and ranks the pieces, and matches them to the last
    /// call's frontiers for stable ids and birth views.
    fn candidates(&mut self, map: &GlobalMap, robot: &RobotPose, frame_seq: u64) -> Vec<Frontier> {
        let found = cluster(
            map,
            &self.cells,
            &self.front,
            &mut self.mark,
            &mut self.mark_gen,
            &self.params,
            robot,
        );
        let mut used = vec![false; self.tracks.len()];
        let mut out = Vec::with_capacity(found.len());
        for f in found {
            let best = self
                .tracks
                .iter()
                .enumerate()
                .filter(|(k, _)| !used[*k])
                .map(|(k, t)| (k, (t.center_x_m - f.x_m).hypot(t.center_y_m - f.y_m)))
                .filter(|(_, d)| *d <= self.params.match_radius_m)
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let (id, birth) = match best {
                Some((k, _)) => {
                    used[k] = true;
                    (self.tracks[k].id, self.tracks[k].birth_frame_seq)
                }
                None => {
                    self.next_id = self.next_id.wrapping_add(1);
                    (self.next_id, frame_seq)
                }
            };
            out.push(Frontier {
                id,
                size_cells: f.size as u32,
                center_x_m: f.x_m,
                center_y_m: f.y_m,
                birth_frame_seq: birth,
            });
        }
        self.tracks = out.clone();
        out
    }
}

/// One frontier piece before id matching.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Piece {
    pub size: usize,
    pub x_m: f64,
    pub y_m: f64,
    pub score: f64,
}

/// Groups frontier cells (`front[i] != 0` for each listed cell) into filtered, ranked pieces.
pub fn cluster(
    map: &GlobalMap,
    cells: &[u32],
    front: &[u8],
    mark: &mut [u32],
    mark_gen: &mut u32,
    p: &FrontierParams,
    robot: &RobotPose,
) -> Vec<Piece> {
    let n = map.size();
    *mark_gen = mark_gen.wrapping_add(1);
    if *mark_gen == 0 {
        mark.iter_mut().for_each(|m| *m = 0);
        *mark_gen = 1;
    }
    let g = *mark_gen;
    let neighbours = |i: usize, out: &mut [usize; 8]| -> usize {
        let (c, r) = ((i % n) as isize, (i / n) as isize);
        let mut k = 0;
        for dr in -1..=1isize {
            for dc in -1..=1isize {
                if dr == 0 && dc == 0 {
                    continue;
                }
                let (cc, rr) = (c + dc, r + dr);
                if cc >= 0 && rr >= 0 && cc < n as isize && rr < n as isize {
                    let j = rr as usize * n + cc as usize;
                    if front[j] != 0 {
                        out[k] = j;
                        k += 1;
                    }
                }
            }
        }
        k
    };
    let mut pieces = Vec::new();
    let mut small = Vec::new();
    let (mut beyond, mut beyond_small) = (Vec::new(), Vec::new());
    let mut stack = Vec::new();
    let mut members = Vec::new();
    let mut nb = [0usize; 8];
    let limit = p.crop_half_m - p.border_margin_m;
    for &start in cells {
        let start = start as usize;
        if mark[start] == g || front[start] == 0 {
            continue;
        }
        // Morphological filtering: an isolated frontier cell is noise.
        if neighbours(start, &mut nb) == 0 {
            mark[start] = g;
            continue;
        }
        mark[start] = g;
        stack.push(start);
        members.clear();
        let (mut sx, mut sy) = (0.0f64, 0.0f64);
        while let Some(i) = stack.pop() {
            members.push(i);
            sx += (i % n) as f64;
            sy += (i / n) as f64;
            let k = neighbours(i, &mut nb);
            for &j in &nb[..k] {
                if mark[j] != g {
                    mark[j] = g;
                    stack.push(j);
                }
            }
        }
        // The member nearest the centroid: a curved frontier's centroid may lie in free space
        // or behind a wall, its nearest member is on the frontier itself.
        let (mx, my) = (sx / members.len() as f64, sy / members.len() as f64);
        let centre = members
            .iter()
            .copied()
            .min_by(|&a, &b| {
                let da = ((a % n) as f64 - mx).powi(2) + ((a / n) as f64 - my).powi(2);
                let db = ((b % n) as f64 - mx).powi(2) + ((b / n) as f64 - my).powi(2);
                da.total_cmp(&db)
            })
            .unwrap_or(start);
        let (x, y) = map.center_of(centre % n, centre / n);
        let (dx, dy) = (x - robot.x_m, y - robot.y_m);
        let d = dx.hypot(dy);
        if d < p.robot_clear_m {
            continue;
        }
        let piece = Piece {
            size: members.len(),
            x_m: x,
            y_m: y,
            score: members.len() as f64 / d.max(p.robot_clear_m),
        };
        let (large, few) = if dx.abs() > limit || dy.abs() > limit {
            (&mut beyond, &mut beyond_small)
        } else {
            (&mut pieces, &mut small)
        };
        if members.len() < p.min_size_cells {
            few.push(piece);
        } else {
            large.push(piece);
        }
    }
    // Small pieces are dropped as clutter while larger ones remain; with none left they are
    // what there is to explore — a doorway half hidden behind a sofa shows only a few frontier
    // cells, and dropping them would end the search with rooms unseen.
    let or_small = |large: Vec<Piece>, small| if large.is_empty() { small } else { large };
    let mut pieces = or_small(pieces, small);
    if pieces.is_empty() {
        // Nothing inside the crop: on a floor plan the rest of the search can lie farther
        // than its half edge (a corridor's far rooms, 11 m off). The crop image does not show
        // them, but leaving them out would hold the robot for good with space known to be
        // unexplored (seen: a 300 s episode held from 52 s on).
        pieces = or_small(beyond, beyond_small);
    }
    pieces.sort_by(|a, b| b.score.total_cmp(&a.score));
    pieces.truncate(p.max_candidates);
    pieces
}
