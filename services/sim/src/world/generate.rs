//! Seeded procedural floor plans: homes and offices of 3–20 rooms.
//!
//! Both kinds share one layout, a *spine*: a hall (home) or corridor (office) runs along the
//! building; rooms are strips off both of its sides, each with a door onto it; a strip may be split
//! across into a near room on the hall and a far room (or closet) behind it, reached through the
//! near one; an end room (a home's living room, sometimes an office's meeting room) spans the
//! building's full depth at one end of the spine. Doors thus form a tree rooted at the spine, so
//! every room reaches every other; a few extra doors add loops. The layout is then mirrored and
//! transposed at random.
//!
//! Geometry is planned in whole cells (walls ≈ 0.1 m, doorways ≈ 0.9 m: a 0.5 m-diameter robot
//! passes with 0.2 m to spare each side), so the plan has no rounding seams. Outside the outer
//! wall is unknown. Door cells are free and carry room label 0.
//!
//! Every draw comes from [`Rng`] seeded by the caller: the same seed and config always give the
//! same plan.

use serde::Deserialize;

use super::floorplan::{Cell, Door, FloorPlan, PlanWithRooms, RoomMap};
use crate::rng::Rng;

/// Which kind of building to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BuildingKind {
    /// A hall with bedrooms, bathrooms, closets and a living room.
    #[default]
    Home,
    /// A corridor lined with offices.
    Office,
}

/// What to generate.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GenConfig {
    /// Home or office.
    pub kind: BuildingKind,
    /// Fewest rooms, hall or corridor included (clamped to 3..=20).
    pub rooms_min: usize,
    /// Most rooms (clamped to `rooms_min..=20`).
    pub rooms_max: usize,
    /// Cell size (m, clamped to 0.01..=0.2).
    pub resolution_m: f64,
}

impl Default for GenConfig {
    fn default() -> Self {
        Self {
            kind: BuildingKind::Home,
            rooms_min: 5,
            rooms_max: 9,
            resolution_m: 0.05,
        }
    }
}

/// Fewest and most rooms the layout supports.
pub const ROOMS_RANGE: (usize, usize) = (3, 20);
const WALL_M: f64 = 0.1;
const DOOR_M: f64 = 0.9;
/// Least wall between a door and a room corner.
const JAMB_M: f64 = 0.15;
/// Unknown space around the building.
const MARGIN_M: f64 = 0.5;
/// Shortest spine: with a 1.2 m hall, still a 6 m² room.
const MIN_SPINE_M: f64 = 5.0;
/// Rooms smaller than this (m²) are closets.
const CLOSET_BELOW_M2: f64 = 6.0;

/// Sizes (m) and odds that give each kind its character.
struct Style {
    spine_width_m: (f64, f64),
    strip_width_m: (f64, f64),
    bath_width_m: (f64, f64),
    bath_chance: f64,
    side_depth_m: (f64, f64),
    split_side_depth_m: (f64, f64),
    near_depth_min_m: f64,
    far_depth_min_m: f64,
    end_room_chance: f64,
    end_width_m: (f64, f64),
    end_kind: Option<&'static str>,
    /// Most strips split, as a share of the rooms off the spine.
    split_share: f64,
    /// Chance of an extra door between neighbouring strips.
    loop_chance: f64,
}

const HOME: Style = Style {
    spine_width_m: (1.2, 1.6),
    strip_width_m: (2.6, 4.2),
    bath_width_m: (1.7, 2.2),
    bath_chance: 0.2,
    side_depth_m: (3.2, 4.8),
    split_side_depth_m: (5.0, 6.5),
    near_depth_min_m: 2.6,
    far_depth_min_m: 1.3,
    end_room_chance: 1.0,
    end_width_m: (4.0, 6.0),
    end_kind: Some("living_room"),
    split_share: 0.34,
    loop_chance: 0.1,
};

const OFFICE: Style = Style {
    spine_width_m: (1.8, 2.4),
    strip_width_m: (2.8, 4.8),
    bath_width_m: (1.8, 2.2),
    bath_chance: 0.1,
    side_depth_m: (4.0, 6.0),
    split_side_depth_m: (6.0, 7.5),
    near_depth_min_m: 3.0,
    far_depth_min_m: 1.5,
    end_room_chance: 0.5,
    end_width_m: (4.0, 7.0),
    end_kind: None,
    split_share: 0.2,
    loop_chance: 0.15,
};

/// A rectangle of cells `[u0, u1) × [v0, v1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    u0: usize,
    v0: usize,
    u1: usize,
    v1: usize,
}

impl Rect {
    fn area(&self) -> usize {
        (self.u1 - self.u0) * (self.v1 - self.v0)
    }
}

/// What a strip off the spine holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Strip {
    Room,
    Bath,
    Split,
}

/// The planned rooms and doors, before drawing.
struct Layout {
    size: (usize, usize),
    building: Rect,
    rooms: Vec<(Rect, Option<&'static str>)>,
    /// Door cells and the two rooms (indices into `rooms`) they join.
    doors: Vec<(Rect, usize, usize)>,
}

/// Generates a building for `seed`.
pub fn generate(seed: u64, cfg: &GenConfig) -> PlanWithRooms {
    let res = cfg.resolution_m.clamp(0.01, 0.2);
    let lo = cfg.rooms_min.clamp(ROOMS_RANGE.0, ROOMS_RANGE.1);
    let hi = cfg.rooms_max.clamp(lo, ROOMS_RANGE.1);
    let mut rng = Rng::new(seed);
    let rooms = rng.range_usize(lo, hi);
    let style = match cfg.kind {
        BuildingKind::Home => &HOME,
        BuildingKind::Office => &OFFICE,
    };
    let layout = plan_layout(&mut rng, style, rooms, res);
    let out = draw(&mut rng, &layout, res);
    tracing::debug!(
        seed,
        rooms = out.rooms.count,
        doors = out.doors.len(),
        "generated floor plan"
    );
    out
}

/// Cells in `m` metres, at least one.
fn cells(m: f64, res: f64) -> usize {
    ((m / res).round() as usize).max(1)
}

fn draw_cells(rng: &mut Rng, range_m: (f64, f64), res: f64) -> usize {
    cells(rng.range_f64(range_m.0, range_m.1), res)
}

/// Plans `n` rooms in the unrotated (u along the spine, v across) frame.
fn plan_layout(rng: &mut Rng, style: &Style, n: usize, res: f64) -> Layout {
    let t = cells(WALL_M, res);
    let margin = cells(MARGIN_M, res);

    let has_end = rng.chance(style.end_room_chance);
    let rest = n - 1 - usize::from(has_end);
    let max_splits = ((rest as f64 * style.split_share) as usize).min(rest / 2);
    let splits = rng.range_usize(0, max_splits);
    let strip_count = rest - splits;
    let mut strips: Vec<Strip> = (0..strip_count)
        .map(|i| {
            if i < splits {
                Strip::Split
            } else if rng.chance(style.bath_chance) {
                Strip::Bath
            } else {
                Strip::Room
            }
        })
        .collect();
    shuffle(rng, &mut strips);
    let top_count = strip_count.div_ceil(2);
    let (top, bottom) = strips.split_at(top_count);

    let mut side_depth = |side: &[Strip]| -> usize {
        if side.is_empty() {
            0
        } else if side.contains(&Strip::Split) {
            draw_cells(rng, style.split_side_depth_m, res)
        } else {
            draw_cells(rng, style.side_depth_m, res)
        }
    };
    let depth_top = side_depth(top);
    let depth_bottom = side_depth(bottom);
    let spine_w = draw_cells(rng, style.spine_width_m, res);

    let mut widths = |side: &[Strip]| -> Vec<usize> {
        side.iter()
            .map(|s| match s {
                Strip::Bath => draw_cells(rng, style.bath_width_m, res),
                Strip::Room | Strip::Split => draw_cells(rng, style.strip_width_m, res),
            })
            .collect()
    };
    let mut w_top = widths(top);
    let mut w_bottom = widths(bottom);
    let run = |w: &[usize]| w.iter().sum::<usize>() + w.len().saturating_sub(1) * t;
    let spine_len = run(&w_top).max(run(&w_bottom)).max(cells(MIN_SPINE_M, res));
    stretch(&mut w_top, spine_len, t);
    stretch(&mut w_bottom, spine_len, t);

    // u: margin | wall | [end room | wall] | spine | wall | margin
    let end_w = if has_end {
        draw_cells(rng, style.end_width_m, res)
    } else {
        0
    };
    let u_spine = margin + t + if has_end { end_w + t } else { 0 };
    let u_end = u_spine + spine_len;
    let width = u_end + t + margin;
    // v: margin | wall | [bottom side | wall] | spine | [wall | top side] | wall | margin
    let v_bottom = margin + t;
    let v_spine = v_bottom
        + if depth_bottom > 0 {
            depth_bottom + t
        } else {
            0
        };
    let v_top = v_spine + spine_w + t;
    let v_end = if depth_top > 0 {
        v_top + depth_top
    } else {
        v_spine + spine_w
    };
    let height = v_end + t + margin;

    let mut rooms: Vec<(Rect, Option<&'static str>)> = Vec::new();
    let mut doors: Vec<(Rect, usize, usize)> = Vec::new();
    let spine = Rect {
        u0: u_spine,
        v0: v_spine,
        u1: u_end,
        v1: v_spine + spine_w,
    };
    rooms.push((spine, Some("hallway")));
    if has_end {
        let end = Rect {
            u0: margin + t,
            v0: v_bottom,
            u1: margin + t + end_w,
            v1: v_end,
        };
        rooms.push((end, style.end_kind));
        push_door(rng, &mut doors, &rooms, 1, 0, t, res);
    }

    let geometry = [
        (top, &w_top, v_top, v_top + depth_top, true),
        (bottom, &w_bottom, v_bottom, v_bottom + depth_bottom, false),
    ];
    for (side, widths, v0, v1, is_top) in geometry {
        let mut u = u_spine;
        let mut previous: Option<usize> = None;
        for (&kind, &w) in side.iter().zip(widths.iter()) {
            let full = Rect {
                u0: u,
                v0,
                u1: u + w,
                v1,
            };
            u += w + t;
            let near_idx = rooms.len();
            if kind == Strip::Split {
                let depth = v1 - v0;
                let near_min = cells(style.near_depth_min_m, res);
                let far_min = cells(style.far_depth_min_m, res);
                let near_d =
                    rng.range_usize(near_min, depth.saturating_sub(t + far_min).max(near_min));
                let far_d = depth - near_d - t;
                let (near, far) = if is_top {
                    (
                        Rect {
                            v1: v0 + near_d,
                            ..full
                        },
                        Rect {
                            v0: v0 + near_d + t,
                            ..full
                        },
                    )
                } else {
                    (
                        Rect {
                            v0: v1 - near_d,
                            ..full
                        },
                        Rect {
                            v1: v0 + far_d,
                            ..full
                        },
                    )
                };
                rooms.push((near, None));
                rooms.push((far, closet_if_small(far, res)));
                push_door(rng, &mut doors, &rooms, near_idx, 0, t, res);
                push_door(rng, &mut doors, &rooms, near_idx + 1, near_idx, t, res);
            } else {
                let hint = match kind {
                    Strip::Bath => Some("bathroom"),
                    _ => closet_if_small(full, res),
                };
                rooms.push((full, hint));
                push_door(rng, &mut doors, &rooms, near_idx, 0, t, res);
            }
            let near_is_bath = rooms[near_idx].1 == Some("bathroom");
            match previous {
                None if has_end && !near_is_bath && rng.chance(0.5) => {
                    push_door(rng, &mut doors, &rooms, near_idx, 1, t, res);
                }
                Some(p) if !near_is_bath && rng.chance(style.loop_chance) => {
                    push_door(rng, &mut doors, &rooms, near_idx, p, t, res);
                }
                _ => {}
            }
            previous = (!near_is_bath).then_some(near_idx);
        }
    }
    Layout {
        size: (width, height),
        building: Rect {
            u0: margin,
            v0: margin,
            u1: width - margin,
            v1: height - margin,
        },
        rooms,
        doors,
    }
}

fn closet_if_small(r: Rect, res: f64) -> Option<&'static str> {
    ((r.area() as f64) * res * res < CLOSET_BELOW_M2).then_some("closet")
}

/// Fisher–Yates with the world's generator.
fn shuffle<T>(rng: &mut Rng, items: &mut [T]) {
    for i in (1..items.len()).rev() {
        let j = rng.range_usize(0, i);
        items.swap(i, j);
    }
}

/// Widens strips evenly (remainder to the first ones) so the side runs exactly `len` cells.
fn stretch(widths: &mut [usize], len: usize, t: usize) {
    if widths.is_empty() {
        return;
    }
    let run = widths.iter().sum::<usize>() + (widths.len() - 1) * t;
    let extra = len - run;
    let (each, rem) = (extra / widths.len(), extra % widths.len());
    for (i, w) in widths.iter_mut().enumerate() {
        *w += each + usize::from(i < rem);
    }
}

/// Adds a door between rooms `a` and `b` through the wall (`t` cells) they share, if it is long
/// enough for a doorway with jambs.
fn push_door(
    rng: &mut Rng,
    doors: &mut Vec<(Rect, usize, usize)>,
    rooms: &[(Rect, Option<&'static str>)],
    a: usize,
    b: usize,
    t: usize,
    res: f64,
) {
    let (ra, rb) = (rooms[a].0, rooms[b].0);
    let door = cells(DOOR_M, res);
    let jamb = cells(JAMB_M, res);
    let place = |rng: &mut Rng, lo: usize, hi: usize| -> Option<usize> {
        (hi >= lo + door + 2 * jamb).then(|| rng.range_usize(lo + jamb, hi - jamb - door))
    };
    let rect = if ra.u1 + t == rb.u0 || rb.u1 + t == ra.u0 {
        let u0 = ra.u1.min(rb.u1);
        place(rng, ra.v0.max(rb.v0), ra.v1.min(rb.v1)).map(|v| Rect {
            u0,
            v0: v,
            u1: u0 + t,
            v1: v + door,
        })
    } else if ra.v1 + t == rb.v0 || rb.v1 + t == ra.v0 {
        let v0 = ra.v1.min(rb.v1);
        place(rng, ra.u0.max(rb.u0), ra.u1.min(rb.u1)).map(|u| Rect {
            u0: u,
            v0,
            u1: u + door,
            v1: v0 + t,
        })
    } else {
        None
    };
    if let Some(r) = rect {
        doors.push((r, a, b));
    }
}

/// Rasterises the layout after a random mirror and transpose.
fn draw(rng: &mut Rng, layout: &Layout, res: f64) -> PlanWithRooms {
    let (mirror_u, mirror_v, transpose) = (rng.chance(0.5), rng.chance(0.5), rng.chance(0.5));
    let (w0, h0) = layout.size;
    let place = |r: Rect| -> Rect {
        let (mut u0, mut u1, mut v0, mut v1) = (r.u0, r.u1, r.v0, r.v1);
        if mirror_u {
            (u0, u1) = (w0 - u1, w0 - u0);
        }
        if mirror_v {
            (v0, v1) = (h0 - v1, h0 - v0);
        }
        if transpose {
            Rect {
                u0: v0,
                v0: u0,
                u1: v1,
                v1: u1,
            }
        } else {
            Rect { u0, v0, u1, v1 }
        }
    };
    let (width, height) = if transpose { (h0, w0) } else { (w0, h0) };
    let mut plan = FloorPlan::new(width, height, res, Cell::Unknown);
    let mut labels = vec![0u16; width * height];
    let mut fill = |r: Rect, cell: Cell, label: u16| {
        for row in r.v0..r.v1 {
            let span = row * width + r.u0..row * width + r.u1;
            plan.cells[span.clone()].fill(cell);
            labels[span].fill(label);
        }
    };
    fill(place(layout.building), Cell::Occupied, 0);
    for (i, (r, _)) in layout.rooms.iter().enumerate() {
        fill(place(*r), Cell::Free, i as u16 + 1);
    }
    let mut doors = Vec::with_capacity(layout.doors.len());
    for &(r, a, b) in &layout.doors {
        let p = place(r);
        fill(p, Cell::Free, 0);
        let (du, dv) = (p.u1 - p.u0, p.v1 - p.v0);
        let (a, b) = (a as u16 + 1, b as u16 + 1);
        doors.push(Door {
            x_m: (p.u0 + p.u1) as f64 * 0.5 * res,
            y_m: (p.v0 + p.v1) as f64 * 0.5 * res,
            width_m: du.max(dv) as f64 * res,
            rooms: (a.min(b), a.max(b)),
        });
    }
    let count = layout.rooms.len();
    PlanWithRooms {
        plan,
        rooms: RoomMap {
            width,
            height,
            labels,
            count: count as u16,
        },
        doors,
        room_kinds: layout
            .rooms
            .iter()
            .map(|(_, k)| k.map(str::to_string))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stretching_fills_the_run_exactly() {
        let mut w = vec![10, 20, 30];
        stretch(&mut w, 70, 2);
        assert_eq!(w.iter().sum::<usize>() + 4, 70);
        assert_eq!(w, vec![12, 22, 32]);
        let mut w = vec![10, 10];
        stretch(&mut w, 23, 2);
        assert_eq!(w, vec![11, 10]);
    }

    #[test]
    fn a_door_goes_through_the_shared_wall_only() {
        let mut rng = Rng::new(1);
        let a = Rect {
            u0: 0,
            v0: 0,
            u1: 40,
            v1: 40,
        };
        let b = Rect {
            u0: 42,
            v0: 10,
            u1: 80,
            v1: 60,
        };
        let rooms = [(a, None), (b, None)];
        let mut doors = Vec::new();
        push_door(&mut rng, &mut doors, &rooms, 0, 1, 2, 0.05);
        let (d, _, _) = doors[0];
        assert_eq!((d.u0, d.u1), (40, 42));
        assert!(d.v0 >= 13 && d.v1 <= 37 && d.v1 - d.v0 == 18, "{d:?}");
        // Rooms that share no wall get no door.
        let c = Rect {
            u0: 100,
            v0: 0,
            u1: 120,
            v1: 20,
        };
        push_door(&mut rng, &mut doors, &[(a, None), (c, None)], 0, 1, 2, 0.05);
        assert_eq!(doors.len(), 1);
    }

    #[test]
    fn room_configs_deserialize_with_defaults() {
        let cfg: GenConfig =
            serde_json::from_str(r#"{"kind": "office", "rooms_max": 12}"#).unwrap();
        assert_eq!(cfg.kind, BuildingKind::Office);
        assert_eq!((cfg.rooms_min, cfg.rooms_max), (5, 12));
        assert!(serde_json::from_str::<GenConfig>(r#"{"room": 3}"#).is_err());
    }
}
