//! Draws a world as a PNG: walls black, unknown grey, each room tinted by its category, objects
//! as filled footprints in their colour with a dark outline, the start as a red disc.

use std::path::Path;

use super::catalogue;
use super::floorplan::Cell;
use super::model::{World, WorldError};
use super::segment;

/// Tint of a room category (also printed in the legend).
pub fn category_tint(category: &str) -> [u8; 3] {
    match category {
        "bathroom" => [190, 225, 245],
        "bedroom" => [225, 205, 240],
        "dining room" => [250, 225, 190],
        "garage" => [210, 210, 210],
        "hallway" => [240, 240, 215],
        "kitchen" => [250, 245, 180],
        "laundry room" => [200, 240, 230],
        "living room" => [215, 240, 200],
        "office" => [205, 215, 245],
        "rec room" => [245, 205, 205],
        _ => [255, 255, 255],
    }
}

/// Renders the world at `px_per_m` pixels per metre into RGB rows (top row = maximum y).
pub fn render(world: &World, px_per_m: f64) -> (u32, u32, Vec<u8>) {
    let plan = &world.plan;
    let scale = px_per_m * plan.resolution_m; // pixels per cell
    let w = ((plan.width as f64 * scale).ceil() as u32).max(1);
    let h = ((plan.height as f64 * scale).ceil() as u32).max(1);
    let mut img = vec![0u8; (w * h * 3) as usize];
    let to_world = |px: u32, py: u32| {
        let x = plan.origin_x_m + (px as f64 + 0.5) / px_per_m;
        let y = plan.origin_y_m + (h as f64 - py as f64 - 0.5) / px_per_m;
        (x, y)
    };
    for py in 0..h {
        for px in 0..w {
            let (x, y) = to_world(px, py);
            let rgb = match plan.at(x, y) {
                Cell::Occupied => [0, 0, 0],
                Cell::Unknown => [128, 128, 128],
                Cell::Free => {
                    let l = world.room_at(x, y) as usize;
                    world
                        .room_info
                        .get(l.wrapping_sub(1))
                        .map(|r| category_tint(&r.category))
                        .unwrap_or([255, 255, 255])
                }
            };
            let i = ((py * w + px) * 3) as usize;
            img[i..i + 3].copy_from_slice(&rgb);
        }
    }
    // Objects, lowest first so things on surfaces stay visible.
    let mut order: Vec<usize> = (0..world.objects.len()).collect();
    order.sort_by(|&a, &b| world.objects[a].z_m.total_cmp(&world.objects[b].z_m));
    for oi in order {
        let o = &world.objects[oi];
        let fill = catalogue::rgb(&o.colour);
        let cs = o.corners();
        let (minx, maxx) = cs
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[0]), b.max(p[0])));
        let (miny, maxy) = cs
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[1]), b.max(p[1])));
        let px0 = ((minx - plan.origin_x_m) * px_per_m).floor().max(0.0) as u32;
        let px1 = (((maxx - plan.origin_x_m) * px_per_m).ceil() as u32).min(w);
        let py0 = ((h as f64 - (maxy - plan.origin_y_m) * px_per_m)
            .floor()
            .max(0.0)) as u32;
        let py1 = ((h as f64 - (miny - plan.origin_y_m) * px_per_m)
            .ceil()
            .max(0.0) as u32)
            .min(h);
        let edge = 1.5 / px_per_m;
        for py in py0..py1 {
            for px in px0..px1 {
                let (x, y) = to_world(px, py);
                if !o.contains(x, y) {
                    continue;
                }
                let inner = super::populate::Object {
                    size_m: [
                        o.size_m[0] - 2.0 * edge,
                        o.size_m[1] - 2.0 * edge,
                        o.size_m[2],
                    ],
                    ..o.clone()
                };
                let rgb = if inner.contains(x, y) {
                    fill
                } else {
                    [40, 40, 40]
                };
                let i = ((py * w + px) * 3) as usize;
                img[i..i + 3].copy_from_slice(&rgb);
            }
        }
    }
    let (sx, sy) = (world.start.x_m, world.start.y_m);
    let r = (0.25 * px_per_m).max(2.0);
    for py in 0..h {
        for px in 0..w {
            let (x, y) = to_world(px, py);
            if ((x - sx) * px_per_m).hypot((y - sy) * px_per_m) <= r {
                let i = ((py * w + px) * 3) as usize;
                img[i..i + 3].copy_from_slice(&[230, 20, 20]);
            }
        }
    }
    (w, h, img)
}

/// Writes an RGB image as PNG.
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), WorldError> {
    let err = |e: &dyn std::fmt::Display| WorldError::File {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let file = std::fs::File::create(path).map_err(|e| err(&e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(|e| err(&e))?;
    writer.write_image_data(rgb).map_err(|e| err(&e))?;
    writer.finish().map_err(|e| err(&e))
}

/// A text legend: rooms with category, area and tint, and the object count per category.
pub fn legend(world: &World) -> String {
    let mut s = format!(
        "world {} — {} rooms, {} objects\n",
        world.source,
        world.room_info.len(),
        world.objects.len()
    );
    let rooms = &world.rooms;
    let shapes = segment::room_shapes(
        &rooms.labels,
        rooms.width,
        rooms.height,
        world.plan.resolution_m,
        |_| false,
    );
    for r in &world.room_info {
        let n = world.objects.iter().filter(|o| o.room == r.label).count();
        let t = category_tint(&r.category);
        let shape = shapes.get(r.label as usize).copied().unwrap_or_default();
        s += &format!(
            "  room {:>2}  {:<13} {:>6.1} m²  {:>4.1} m wide  {:>5.1}:1  {:>2} objects  tint #{:02x}{:02x}{:02x}\n",
            r.label,
            r.category,
            r.area_m2,
            shape.width_m(),
            shape.elongation(),
            n,
            t[0],
            t[1],
            t[2]
        );
    }
    let against = world.objects.iter().filter(|o| o.against_stats).count();
    s += &format!("  {against} objects placed against the statistics\n");
    s
}
