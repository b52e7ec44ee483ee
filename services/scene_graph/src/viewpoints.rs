//! Viewpoint nodes (SysNav §4.2.1, app. B.2): the coverage region of a pose is the observed free
//! space within d_cover of it; the pose becomes a new viewpoint when it covers more than ε of area
//! that no earlier viewpoint covers, |C_t \ C_prev| > ε.
//!
//! Coverage is kept on a coarse world-aligned cell set (so it is independent of the BEV window's
//! recentring); with a map the region is cut to its explored, unoccupied cells.

use std::collections::HashSet;

/// Tuning of viewpoint creation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewpointParams {
    /// Coverage distance d_cover (app. B.2: 1.5 m).
    pub cover_m: f64,
    /// Novelty threshold ε (m²).
    pub novelty_m2: f64,
    /// Coverage cell edge (m).
    pub cell_m: f64,
    /// Viewpoints closer than this are neighbours (m).
    pub neighbour_m: f64,
}

impl Default for ViewpointParams {
    fn default() -> Self {
        Self {
            cover_m: 1.5,
            novelty_m2: 2.0,
            cell_m: 0.1,
            neighbour_m: 3.0,
        }
    }
}

/// One viewpoint node.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Viewpoint {
    /// Stable id, from 1.
    pub id: u32,
    pub position_m: [f64; 3],
    /// Coverage cells it added.
    pub cells: u32,
    pub area_m2: f32,
    /// Camera frame taken there.
    pub frame_seq: u64,
    pub stamp_ns: u64,
    /// Object ids seen from it.
    pub objects: Vec<u32>,
    /// Neighbour viewpoint ids.
    pub neighbours: Vec<u32>,
}

/// All viewpoints and the union of their coverage.
#[derive(Debug, Clone, Default)]
pub struct Viewpoints {
    params: ViewpointParams,
    nodes: Vec<Viewpoint>,
    covered: HashSet<(i32, i32)>,
}

impl Viewpoints {
    pub fn new(params: ViewpointParams) -> Self {
        Self {
            params,
            nodes: Vec::new(),
            covered: HashSet::new(),
        }
    }

    pub fn params(&self) -> ViewpointParams {
        self.params
    }

    pub fn nodes(&self) -> &[Viewpoint] {
        &self.nodes
    }

    /// The nodes and the covered cells (sorted), for a checkpoint.
    pub fn export(&self) -> (Vec<Viewpoint>, Vec<(i32, i32)>) {
        let mut covered: Vec<(i32, i32)> = self.covered.iter().copied().collect();
        covered.sort_unstable();
        (self.nodes.clone(), covered)
    }

    /// Replaces the nodes and coverage with a checkpoint's.
    pub fn import(&mut self, nodes: Vec<Viewpoint>, covered: Vec<(i32, i32)>) {
        self.nodes = nodes;
        self.covered = covered.into_iter().collect();
    }

    pub fn clear(&mut self) {
        self.nodes.clear();
        self.covered.clear();
    }

    /// Offers the robot pose at (x, y, z); `observed_free(x, y)` says whether a point is observed
    /// free space. Returns the new viewpoint's id when the coverage rule creates one.
    pub fn offer(
        &mut self,
        position_m: [f64; 3],
        frame_seq: u64,
        stamp_ns: u64,
        observed_free: impl Fn(f64, f64) -> bool,
    ) -> Option<u32> {
        if !position_m.iter().all(|v| v.is_finite()) {
            return None;
        }
        let p = &self.params;
        let k = (p.cover_m / p.cell_m).ceil() as i32;
        let (cx, cy) = (
            (position_m[0] / p.cell_m).floor() as i32,
            (position_m[1] / p.cell_m).floor() as i32,
        );
        let mut region = Vec::new();
        for dy in -k..=k {
            for dx in -k..=k {
                let cell = (cx + dx, cy + dy);
                let (x, y) = (
                    (cell.0 as f64 + 0.5) * p.cell_m,
                    (cell.1 as f64 + 0.5) * p.cell_m,
                );
                let d2 = (x - position_m[0]).powi(2) + (y - position_m[1]).powi(2);
                if d2 <= p.cover_m * p.cover_m && observed_free(x, y) {
                    region.push(cell);
                }
            }
        }
        let novel: Vec<(i32, i32)> = region
            .into_iter()
            .filter(|c| !self.covered.contains(c))
            .collect();
        let novel_m2 = novel.len() as f64 * p.cell_m * p.cell_m;
        if novel_m2 <= p.novelty_m2 {
            return None;
        }
        self.covered.extend(novel.iter().copied());
        let id = self.nodes.len() as u32 + 1;
        let neighbour_m = p.neighbour_m;
        let mut neighbours: Vec<u32> = self
            .nodes
            .iter()
            .filter(|v| dist2(v.position_m, position_m) <= neighbour_m * neighbour_m)
            .map(|v| v.id)
            .collect();
        // The previous viewpoint is always a neighbour: the robot drove from it.
        if let Some(last) = self.nodes.last()
            && !neighbours.contains(&last.id)
        {
            neighbours.push(last.id);
        }
        for n in &neighbours {
            if let Some(v) = self.nodes.iter_mut().find(|v| v.id == *n) {
                v.neighbours.push(id);
            }
        }
        self.nodes.push(Viewpoint {
            id,
            position_m,
            cells: novel.len() as u32,
            area_m2: novel_m2 as f32,
            frame_seq,
            stamp_ns,
            objects: Vec::new(),
            neighbours,
        });
        Some(id)
    }

    /// Records that `object` was seen from a camera at (x, y): the nearest viewpoint within d_cover
    /// gets a visibility edge to it.
    pub fn saw(&mut self, camera_xy: [f64; 2], object: u32) -> Option<u32> {
        let r2 = self.params.cover_m * self.params.cover_m;
        let v = self
            .nodes
            .iter_mut()
            .map(|v| {
                let d = dist2(v.position_m, [camera_xy[0], camera_xy[1], v.position_m[2]]);
                (d, v)
            })
            .filter(|(d, _)| *d <= r2)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, v)| v)?;
        if !v.objects.contains(&object) {
            v.objects.push(object);
        }
        Some(v.id)
    }
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_viewpoint_is_added_only_when_enough_new_area_is_covered() {
        let mut v = Viewpoints::new(ViewpointParams::default());
        let free = |_: f64, _: f64| true;
        assert_eq!(v.offer([0.0, 0.0, 0.0], 1, 1, free), Some(1));
        assert_eq!(
            v.offer([0.2, 0.0, 0.0], 2, 2, free),
            None,
            "little new area"
        );
        assert_eq!(v.offer([2.0, 0.0, 0.0], 3, 3, free), Some(2));
        assert_eq!(v.nodes()[1].neighbours, vec![1]);
        assert_eq!(v.nodes()[0].neighbours, vec![2]);
        // Revisiting the first place adds nothing.
        assert_eq!(v.offer([0.0, 0.0, 0.0], 4, 4, free), None);
        // Coverage is limited to observed free space: nothing observed, nothing covered.
        assert_eq!(v.offer([10.0, 0.0, 0.0], 5, 5, |_, _| false), None);
        let a = v.nodes()[0].area_m2 as f64;
        assert!((a - std::f64::consts::PI * 1.5 * 1.5).abs() < 0.3, "{a}");
    }

    #[test]
    fn objects_attach_to_the_nearest_viewpoint_within_d_cover() {
        let mut v = Viewpoints::new(ViewpointParams::default());
        v.offer([0.0, 0.0, 0.0], 1, 1, |_, _| true);
        v.offer([3.0, 0.0, 0.0], 2, 2, |_, _| true);
        assert_eq!(v.saw([2.5, 0.0], 7), Some(2));
        assert_eq!(v.saw([2.5, 0.0], 7), Some(2));
        assert_eq!(v.nodes()[1].objects, vec![7]);
        assert_eq!(v.saw([10.0, 0.0], 8), None);
    }
}
