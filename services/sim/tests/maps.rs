//! Floor-plan sources against the shared real maps and synthetic edge cases: ROS map_server maps,
//! the IPA benchmark, the procedural generator and room segmentation.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::Instant;

use seeker_sim::rng::Rng;
use seeker_sim::world::generate::{BuildingKind, GenConfig, generate};
use seeker_sim::world::populate::assign_categories;
use seeker_sim::world::segment::{SegmentConfig, room_shapes, segment_rooms};
use seeker_sim::world::{Cell, FloorPlan, MapError, PlanWithRooms, ipa, ros_map};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data");

/// The shared data folder, or None (with a note) where this checkout has none.
fn data(sub: &str) -> Option<PathBuf> {
    let dir = Path::new(DATA).join(sub);
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipping: shared data {} is absent", dir.display());
        None
    }
}

/// A fresh scratch folder for one test, removed when the test ends (passed or panicked).
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn scratch(name: &str) -> Scratch {
    let dir = std::env::temp_dir().join(format!("seeker-maps-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    Scratch(dir)
}

/// Every shared ROS map: folder, yaml, width, height, resolution, origin x, origin y.
const ROS_MAPS: [(&str, &str, usize, usize, f64, f64, f64); 13] = [
    (
        "aachen_umic_first_floor",
        "UMIC_first_floor.yaml",
        2806,
        796,
        0.02,
        -26.46,
        -4.04,
    ),
    (
        "cob_ipa-apartment",
        "map.yaml",
        544,
        768,
        0.05,
        -19.2,
        -19.2,
    ),
    ("hbrs_brsu-c069", "map.yaml", 576, 544, 0.05, -8.0, -8.0),
    ("intel_lab_bwi", "intel.yaml", 579, 581, 0.1, 0.0, 0.0),
    (
        "mit_building_31",
        "building_31.yaml",
        693,
        648,
        0.05,
        -26.0,
        -11.0,
    ),
    (
        "rose2_Sarmis2_map_adj",
        "Sarmis2_map_adj.yaml",
        275,
        248,
        0.05,
        -9.65,
        -7.7,
    ),
    (
        "rose2_movecare_map",
        "movecare_map.yaml",
        416,
        416,
        0.05,
        -16.2,
        -5.0,
    ),
    ("strands_g4s_y2", "g4s_y2.yaml", 657, 731, 0.05, -6.3, -6.55),
    (
        "turtlebot3_world_SIM",
        "map.yaml",
        384,
        384,
        0.05,
        -10.0,
        -10.0,
    ),
    (
        "utexas_gdc_floor_1",
        "1.yaml",
        1857,
        1255,
        0.05,
        -60.45,
        -23.4,
    ),
    (
        "utexas_gdc_floor_2",
        "2.yaml",
        1800,
        1400,
        0.05,
        -53.95,
        -29.15,
    ),
    (
        "willow_garage",
        "willow-2010-02-18-0.10.yaml",
        566,
        608,
        0.1,
        0.0,
        0.0,
    ),
    (
        "yujin_yujin_inno_room",
        "yujin_inno_room.yaml",
        184,
        193,
        0.05,
        0.0,
        0.0,
    ),
];

/// 8-bit greys of a PNG or binary PGM, top row first, decoded here independently of the loader.
fn greys(path: &Path) -> (usize, usize, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap();
    if bytes.starts_with(b"P5") {
        let mut fields = Vec::new();
        let mut pos = 2;
        while fields.len() < 3 {
            while bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if bytes[pos] == b'#' {
                while bytes[pos] != b'\n' {
                    pos += 1;
                }
                continue;
            }
            let start = pos;
            while bytes[pos].is_ascii_digit() {
                pos += 1;
            }
            fields.push(
                std::str::from_utf8(&bytes[start..pos])
                    .unwrap()
                    .parse::<usize>()
                    .unwrap(),
            );
        }
        assert_eq!(fields[2], 255, "{}", path.display());
        let (w, h) = (fields[0], fields[1]);
        return (w, h, bytes[pos + 1..pos + 1 + w * h].to_vec());
    }
    let mut dec = png::Decoder::new(std::io::Cursor::new(bytes));
    dec.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let n = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    let mut out = Vec::with_capacity(w * h);
    for row in buf.chunks(info.line_size).take(h) {
        for x in 0..w {
            let p = &row[x * n..];
            out.push(if n >= 3 {
                ((299 * p[0] as u32 + 587 * p[1] as u32 + 114 * p[2] as u32 + 500) / 1000) as u8
            } else {
                p[0]
            });
        }
    }
    (w, h, out)
}

#[test]
fn every_shared_ros_map_loads_with_its_size_resolution_origin_and_thresholds() {
    let Some(dir) = data("ros_maps") else { return };
    for (folder, yaml, w, h, res, ox, oy) in ROS_MAPS {
        let plan =
            ros_map::load(&dir.join(folder).join(yaml)).unwrap_or_else(|e| panic!("{folder}: {e}"));
        assert_eq!((plan.width, plan.height), (w, h), "{folder}");
        assert_eq!(plan.resolution_m, res, "{folder}");
        assert!(
            (plan.origin_x_m - ox).abs() < 1e-9 && (plan.origin_y_m - oy).abs() < 1e-9,
            "{folder}: origin ({}, {})",
            plan.origin_x_m,
            plan.origin_y_m
        );
        let (free, occ, unknown) = plan.counts();
        let total = (w * h) as f64;
        eprintln!(
            "{folder}: free {:.1} %, occupied {:.1} %, unknown {:.1} %",
            100.0 * free as f64 / total,
            100.0 * occ as f64 / total,
            100.0 * unknown as f64 / total
        );
        assert!(
            free as f64 > 0.02 * total,
            "{folder}: too little free space"
        );
        assert!(occ as f64 > 0.001 * total, "{folder}: too few walls");

        // Every cell against the thresholds, with the image's last row as row 0.
        let (occupied_thresh, free_thresh) = if folder == "intel_lab_bwi" {
            (0.2, 0.05)
        } else {
            (0.65, 0.196)
        };
        let image = std::fs::read_dir(dir.join(folder))
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "pgm" || x == "png"))
            .unwrap();
        let (iw, ih, px) = greys(&image);
        assert_eq!((iw, ih), (w, h));
        for row in 0..h {
            for col in 0..w {
                let p = (255.0 - px[(h - 1 - row) * w + col] as f64) / 255.0;
                let want = if p > occupied_thresh {
                    Cell::Occupied
                } else if p < free_thresh {
                    Cell::Free
                } else {
                    Cell::Unknown
                };
                assert_eq!(
                    plan.get(col as i64, row as i64),
                    want,
                    "{folder} ({col}, {row})"
                );
            }
        }
    }
}

#[test]
fn intel_lab_greys_between_its_tight_thresholds_are_unknown() {
    let Some(dir) = data("ros_maps/intel_lab_bwi") else {
        return;
    };
    let plan = ros_map::load(&dir.join("intel.yaml")).unwrap();
    let (_, _, px) = greys(&dir.join("intel.pgm"));
    // Grey 230 (p = 0.098) is free under the usual 0.196 but unknown under intel's 0.05.
    let Some(i) = px.iter().position(|&v| (230..=242).contains(&v)) else {
        panic!("no mid grey in intel.pgm")
    };
    let (col, img_row) = (i % plan.width, i / plan.width);
    let row = plan.height - 1 - img_row;
    assert_eq!(plan.get(col as i64, row as i64), Cell::Unknown);
}

#[test]
fn mit_building_31_outside_reads_as_free() {
    let Some(dir) = data("ros_maps/mit_building_31") else {
        return;
    };
    let plan = ros_map::load(&dir.join("building_31.yaml")).unwrap();
    let (_, _, px) = greys(&dir.join("building_31.png"));
    assert_eq!(px[0], 255, "the image's top-left pixel is outside");
    assert_eq!(plan.get(0, plan.height as i64 - 1), Cell::Free);
    let (free, _, _) = plan.counts();
    assert!(free as f64 > 0.5 * (plan.width * plan.height) as f64);
}

#[test]
fn an_absolute_image_path_from_another_machine_falls_back_to_the_file_beside_the_yaml() {
    let Some(dir) = data("ros_maps/rose2_movecare_map") else {
        return;
    };
    let text = std::fs::read_to_string(dir.join("movecare_map.yaml")).unwrap();
    assert!(
        text.contains("image: /"),
        "the shared yaml names an absolute path"
    );
    assert!(ros_map::load(&dir.join("movecare_map.yaml")).is_ok());
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

const YAML: &str = "resolution: 0.5\norigin: [1.0, -2.0, 0.0]\noccupied_thresh: 0.65\n\
                    free_thresh: 0.196\n";

#[test]
fn an_ascii_pgm_map_parses_with_its_last_row_first() {
    let dir = scratch("p2");
    write(
        &dir,
        "m.pgm",
        b"P2\n# by hand\n3 2\n255\n0 205 254\n# second row\n255 0 0\n",
    );
    let yaml = write(
        &dir,
        "m.yaml",
        format!("image: m.pgm\nnegate: 0\n{YAML}").as_bytes(),
    );
    let plan = ros_map::load(&yaml).unwrap();
    assert_eq!((plan.width, plan.height, plan.resolution_m), (3, 2, 0.5));
    assert_eq!((plan.origin_x_m, plan.origin_y_m), (1.0, -2.0));
    assert_eq!(
        plan.cells,
        vec![
            Cell::Free,
            Cell::Occupied,
            Cell::Occupied,
            Cell::Occupied,
            Cell::Unknown,
            Cell::Free
        ]
    );
    assert_eq!(
        plan.at(1.1, -1.9),
        Cell::Free,
        "world (1.1, -1.9) is the image's lower-left"
    );
}

#[test]
fn a_negated_map_reads_black_as_free() {
    let dir = scratch("negate");
    write(&dir, "m.pgm", b"P5 3 1 255\n\x00\xcd\xff");
    let yaml = write(
        &dir,
        "m.yaml",
        format!("image: m.pgm\nnegate: 1\n{YAML}").as_bytes(),
    );
    let plan = ros_map::load(&yaml).unwrap();
    // p = v/255: 0 → 0 free, 205 → 0.80 occupied, 255 → 1 occupied.
    assert_eq!(plan.cells, vec![Cell::Free, Cell::Occupied, Cell::Occupied]);
}

#[test]
fn a_sixteen_bit_pgm_map_scales_by_its_maxval() {
    let dir = scratch("p5wide");
    let mut pgm = b"P5 2 1 65535\n".to_vec();
    pgm.extend_from_slice(&[0xff, 0xff, 0x00, 0x10]);
    write(&dir, "m.pgm", &pgm);
    let yaml = write(
        &dir,
        "m.yaml",
        format!("image: m.pgm\nnegate: 0\n{YAML}").as_bytes(),
    );
    assert_eq!(
        ros_map::load(&yaml).unwrap().cells,
        vec![Cell::Free, Cell::Occupied]
    );
}

#[test]
fn a_truncated_pgm_is_an_image_error_naming_the_file() {
    let dir = scratch("truncated");
    write(&dir, "m.pgm", b"P5\n10 10\n255\n\x00\x00\x00");
    let yaml = write(
        &dir,
        "m.yaml",
        format!("image: m.pgm\nnegate: 0\n{YAML}").as_bytes(),
    );
    let e = ros_map::load(&yaml).unwrap_err();
    assert!(matches!(e, MapError::Image { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(msg.contains("m.pgm") && msg.contains("truncated"), "{msg}");
}

#[test]
fn a_missing_key_is_a_yaml_error_naming_the_key() {
    let dir = scratch("missing-key");
    write(&dir, "m.pgm", b"P5 1 1 255\n\x00");
    let yaml = write(&dir, "m.yaml", format!("image: m.pgm\n{YAML}").as_bytes());
    let e = ros_map::load(&yaml).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, MapError::Yaml { ref key, .. } if key == "negate"),
        "{msg}"
    );
    assert!(msg.contains("m.yaml") && msg.contains("missing"), "{msg}");
}

#[test]
fn a_missing_image_is_an_io_error_naming_the_image() {
    let dir = scratch("missing-image");
    let yaml = write(
        &dir,
        "m.yaml",
        format!("image: gone.pgm\nnegate: 0\n{YAML}").as_bytes(),
    );
    let e = ros_map::load(&yaml).unwrap_err();
    assert!(matches!(e, MapError::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("gone.pgm"), "{e}");
}

#[test]
fn a_rotated_map_is_refused() {
    let dir = scratch("rotated");
    write(&dir, "m.pgm", b"P5 1 1 255\n\x00");
    let text = format!("image: m.pgm\nnegate: 0\n{YAML}").replace("0.0]", "1.57]");
    let yaml = write(&dir, "m.yaml", text.as_bytes());
    let e = ros_map::load(&yaml).unwrap_err().to_string();
    assert!(e.contains("origin") && e.contains("rotated"), "{e}");
}

/// Stems of the IPA benchmark's plain maps and their ground-truth room counts (regions over
/// 100 px, verified by [`gt_room_count`]).
const IPA_MAPS: [(&str, usize); 10] = [
    ("Freiburg52_scan", 10),
    ("lab_a_scan", 46),
    ("lab_c_scan", 17),
    ("lab_f_scan", 63),
    ("lab_ipa", 10),
    ("office_a", 27),
    ("office_c", 34),
    ("office_e", 32),
    ("office_g", 36),
    ("office_i", 27),
];

/// Ground-truth rooms counted independently: 8-connected grey ≥ 250 regions over 100 px
/// (union–find over the image as stored, no row flip).
fn gt_room_count(path: &Path) -> usize {
    let (w, h, px) = greys(path);
    let mut parent: Vec<usize> = (0..w * h).collect();
    fn root(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let free = |i: usize| px[i] >= 250;
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !free(i) {
                continue;
            }
            let mut join = |j: usize| {
                if free(j) {
                    let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                    parent[a.max(b)] = a.min(b);
                }
            };
            if x > 0 {
                join(i - 1);
            }
            if y > 0 {
                join(i - w);
                if x > 0 {
                    join(i - w - 1);
                }
                if x + 1 < w {
                    join(i - w + 1);
                }
            }
        }
    }
    let mut size = vec![0usize; w * h];
    for i in 0..w * h {
        if free(i) {
            let r = root(&mut parent, i);
            size[r] += 1;
        }
    }
    size.iter().filter(|&&s| s > 100).count()
}

#[test]
fn every_ipa_map_has_as_many_rooms_as_its_ground_truth_regions() {
    let Some(dir) = data("ipa_room_seg") else {
        return;
    };
    for (stem, pinned) in IPA_MAPS {
        let t = Instant::now();
        let p = ipa::load(&dir.join(format!("{stem}.png"))).unwrap_or_else(|e| panic!("{e}"));
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let want = gt_room_count(&dir.join(format!("{stem}_gt_segmentation.png")));
        let mut widths: Vec<f64> = p.doors.iter().map(|d| d.width_m).collect();
        widths.sort_by(f64::total_cmp);
        eprintln!(
            "{stem}: {} rooms, {} doors (widths {:.2}/{:.2}/{:.2} m min/median/max), {ms:.0} ms",
            p.rooms.count,
            p.doors.len(),
            widths.first().unwrap_or(&0.0),
            widths.get(widths.len() / 2).unwrap_or(&0.0),
            widths.last().unwrap_or(&0.0),
        );
        assert_eq!(want, pinned, "{stem}: ground truth changed");
        assert_eq!(p.rooms.count as usize, want, "{stem}");
        assert_eq!(p.plan.resolution_m, 0.05);
        assert_eq!((p.plan.origin_x_m, p.plan.origin_y_m), (0.0, 0.0));
        assert_eq!(p.room_kinds.len(), want);
        assert!(p.room_kinds.iter().all(Option::is_none));
        assert_eq!(
            p.plan.counts().2,
            0,
            "{stem}: IPA maps have no unknown cells"
        );
        assert!(!p.doors.is_empty(), "{stem}: no doors");
        for d in &p.doors {
            assert_ne!(d.rooms.0, d.rooms.1, "{stem}: {d:?}");
            assert!(
                d.rooms.0 >= 1 && d.rooms.1 <= p.rooms.count,
                "{stem}: {d:?}"
            );
            assert!(d.width_m >= 0.3 && d.width_m < 10.0, "{stem}: {d:?}");
            assert!(
                near_label(&p, d.x_m, d.y_m, d.rooms.0, 1.0),
                "{stem}: {d:?}"
            );
            assert!(
                near_label(&p, d.x_m, d.y_m, d.rooms.1, 1.0),
                "{stem}: {d:?}"
            );
        }
    }
}

#[test]
fn an_ipa_map_without_ground_truth_is_segmented() {
    let Some(dir) = data("ipa_room_seg") else {
        return;
    };
    let tmp = scratch("ipa-no-gt");
    std::fs::copy(dir.join("lab_ipa.png"), tmp.join("lab_ipa.png")).unwrap();
    let p = ipa::load(&tmp.join("lab_ipa.png")).unwrap();
    eprintln!(
        "lab_ipa segmented: {} rooms, {} doors",
        p.rooms.count,
        p.doors.len()
    );
    assert!(p.rooms.count >= 2);
    assert_eq!(p.room_kinds.len(), p.rooms.count as usize);
}

/// Whether a cell labelled `room` lies within `radius_m` of (x, y).
fn near_label(p: &PlanWithRooms, x: f64, y: f64, room: u16, radius_m: f64) -> bool {
    let (c, r) = p.plan.cell_of(x, y);
    let k = (radius_m / p.plan.resolution_m).ceil() as i64;
    (-k..=k).any(|dr| (-k..=k).any(|dc| p.rooms.get(c + dc, r + dr) == room))
}

/// Labels reached by a 4-connected walk over free cells from the first free cell of room 1,
/// and whether every free cell was reached.
fn reachable_rooms(p: &PlanWithRooms) -> (Vec<bool>, bool) {
    let (w, h) = (p.plan.width, p.plan.height);
    let start = p.rooms.labels.iter().position(|&l| l == 1).unwrap();
    let mut seen = vec![false; w * h];
    let mut rooms = vec![false; p.rooms.count as usize + 1];
    let mut queue = VecDeque::from([start]);
    seen[start] = true;
    while let Some(i) = queue.pop_front() {
        rooms[p.rooms.labels[i] as usize] = true;
        let (c, r) = ((i % w) as i64, (i / w) as i64);
        for (dc, dr) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            let (nc, nr) = (c + dc, r + dr);
            if p.plan.get(nc, nr) == Cell::Free {
                let j = nr as usize * w + nc as usize;
                if !seen[j] {
                    seen[j] = true;
                    queue.push_back(j);
                }
            }
        }
    }
    let all_free = p
        .plan
        .cells
        .iter()
        .zip(&seen)
        .all(|(c, &s)| *c != Cell::Free || s);
    (rooms, all_free)
}

fn configs() -> Vec<GenConfig> {
    let mut out = Vec::new();
    for kind in [BuildingKind::Home, BuildingKind::Office] {
        for (lo, hi) in [(3, 3), (5, 9), (3, 20), (20, 20), (10, 14)] {
            out.push(GenConfig {
                kind,
                rooms_min: lo,
                rooms_max: hi,
                ..GenConfig::default()
            });
        }
    }
    out
}

#[test]
fn the_generator_gives_the_same_building_for_the_same_seed() {
    for cfg in configs() {
        for seed in [0, 1, 42, u64::MAX] {
            assert_eq!(
                generate(seed, &cfg),
                generate(seed, &cfg),
                "{cfg:?} seed {seed}"
            );
        }
        assert_ne!(generate(1, &cfg).plan, generate(2, &cfg).plan, "{cfg:?}");
    }
}

#[test]
fn generated_buildings_respect_the_room_count_bounds_and_size() {
    for cfg in configs() {
        let mut seen = std::collections::BTreeSet::new();
        for seed in 0..150 {
            let p = generate(seed, &cfg);
            let n = p.rooms.count as usize;
            assert!(
                (cfg.rooms_min..=cfg.rooms_max).contains(&n),
                "{cfg:?} seed {seed}: {n}"
            );
            seen.insert(n);
            assert_eq!(p.room_kinds.len(), n);
            let (w_m, h_m) = p.plan.size_m();
            assert!(
                w_m <= 60.0 && h_m <= 60.0,
                "{cfg:?} seed {seed}: {w_m} × {h_m} m"
            );
            assert_eq!(p.plan.resolution_m, 0.05);
            assert_eq!(*p.rooms.labels.iter().max().unwrap() as usize, n);
        }
        assert_eq!(
            seen.len(),
            cfg.rooms_max - cfg.rooms_min + 1,
            "{cfg:?}: {seen:?}"
        );
    }
}

#[test]
fn every_generated_room_is_reachable_from_every_other() {
    for cfg in configs() {
        for seed in 0..60 {
            let p = generate(seed, &cfg);
            let (rooms, all_free) = reachable_rooms(&p);
            assert!(
                rooms[1..].iter().all(|&r| r),
                "{cfg:?} seed {seed}: {rooms:?}"
            );
            assert!(all_free, "{cfg:?} seed {seed}: unreachable free cells");
        }
    }
}

#[test]
fn generated_rooms_are_livable_and_walled_in() {
    for cfg in configs() {
        for seed in 0..60 {
            let p = generate(seed, &cfg);
            let cell_m2 = p.plan.resolution_m * p.plan.resolution_m;
            let mut area = vec![0usize; p.rooms.count as usize + 1];
            for &l in &p.rooms.labels {
                area[l as usize] += 1;
            }
            for (i, kind) in p.room_kinds.iter().enumerate() {
                let m2 = area[i + 1] as f64 * cell_m2;
                let small = matches!(kind.as_deref(), Some("bathroom") | Some("closet"));
                let min = if small { 3.0 } else { 6.0 };
                assert!(
                    m2 >= min,
                    "{cfg:?} seed {seed}: room {} {kind:?} {m2:.1} m²",
                    i + 1
                );
            }
            assert!(p.room_kinds.iter().any(|k| k.as_deref() == Some("hallway")));
            let (w, h) = (p.plan.width as i64, p.plan.height as i64);
            for c in 0..w {
                assert_eq!(p.plan.get(c, 0), Cell::Unknown);
                assert_eq!(p.plan.get(c, h - 1), Cell::Unknown);
            }
            // No free cell touches unknown space: the outer wall is closed.
            for r in 0..h {
                for c in 0..w {
                    if p.plan.get(c, r) == Cell::Free {
                        for (dc, dr) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                            assert_ne!(p.plan.get(c + dc, r + dr), Cell::Unknown);
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn generated_doors_lie_on_free_cells_between_two_different_rooms() {
    for cfg in configs() {
        for seed in 0..60 {
            let p = generate(seed, &cfg);
            assert!(
                p.doors.len() + 1 >= p.rooms.count as usize,
                "{cfg:?} seed {seed}"
            );
            for d in &p.doors {
                assert_ne!(d.rooms.0, d.rooms.1);
                assert_eq!(
                    p.plan.at(d.x_m, d.y_m),
                    Cell::Free,
                    "{cfg:?} seed {seed}: {d:?}"
                );
                assert!((0.85..=0.95).contains(&d.width_m), "{d:?}");
                assert!(near_label(&p, d.x_m, d.y_m, d.rooms.0, 0.2), "{d:?}");
                assert!(near_label(&p, d.x_m, d.y_m, d.rooms.1, 0.2), "{d:?}");
            }
        }
    }
}

#[test]
fn twenty_rooms_generate_quickly() {
    let cfg = GenConfig {
        kind: BuildingKind::Office,
        rooms_min: 20,
        rooms_max: 20,
        ..GenConfig::default()
    };
    for kind in [BuildingKind::Home, BuildingKind::Office] {
        let cfg = GenConfig {
            kind,
            ..cfg.clone()
        };
        let t = Instant::now();
        let n = 20;
        for seed in 0..n {
            std::hint::black_box(generate(seed, &cfg));
        }
        let ms = t.elapsed().as_secs_f64() * 1e3 / n as f64;
        eprintln!("{kind:?}, 20 rooms: {ms:.2} ms per building");
        if !cfg!(debug_assertions) {
            assert!(ms < 50.0, "{ms} ms");
        }
    }
}

/// A 10 m × 5 m plan at 0.05 m: two 4.9 m × 4.8 m rooms split by a wall with a 0.9 m doorway.
fn two_room_plan() -> FloorPlan {
    let mut plan = FloorPlan::new(200, 100, 0.05, Cell::Occupied);
    for r in 2..98 {
        for c in 2..198 {
            let wall = (98..102).contains(&c) && !(40..58).contains(&r);
            if !wall {
                plan.set(c, r, Cell::Free);
            }
        }
    }
    plan
}

#[test]
fn segmenting_two_rooms_with_one_doorway_finds_two_rooms_and_one_door() {
    let p = segment_rooms(&two_room_plan(), &SegmentConfig::default());
    assert_eq!(p.rooms.count, 2);
    assert_eq!(p.doors.len(), 1, "{:?}", p.doors);
    let d = p.doors[0];
    assert_eq!(d.rooms, (1, 2));
    assert!(
        (d.x_m - 5.0).abs() < 0.2 && (d.y_m - 2.45).abs() < 0.1,
        "{d:?}"
    );
    assert!((d.width_m - 0.9).abs() < 0.11, "{d:?}");
    let (rooms, all_free) = reachable_rooms(&p);
    assert!(rooms[1] && rooms[2] && all_free);
    // Every free cell belongs to a room.
    for (c, l) in p.plan.cells.iter().zip(&p.rooms.labels) {
        assert_eq!(*c == Cell::Free, *l != 0);
    }
}

#[test]
fn segmenting_a_generated_building_recovers_about_its_rooms() {
    let cfg = GenConfig::default();
    for seed in 0..10 {
        let truth = generate(seed, &cfg);
        let p = segment_rooms(&truth.plan, &SegmentConfig::default());
        let n = truth.rooms.count as i64;
        eprintln!("seed {seed}: {n} rooms, segmented {}", p.rooms.count);
        assert!((p.rooms.count as i64 - n).abs() <= n / 2 + 1, "seed {seed}");
    }
}

#[test]
fn segmentation_is_deterministic_and_finds_rooms_in_every_ros_map() {
    let Some(dir) = data("ros_maps") else { return };
    for (folder, yaml, ..) in ROS_MAPS {
        let plan = ros_map::load(&dir.join(folder).join(yaml)).unwrap();
        let t = Instant::now();
        let p = segment_rooms(&plan, &SegmentConfig::default());
        let ms = t.elapsed().as_secs_f64() * 1e3;
        eprintln!(
            "{folder} ({} × {}): {} rooms, {} doors, {ms:.0} ms",
            plan.width,
            plan.height,
            p.rooms.count,
            p.doors.len()
        );
        assert!(p.rooms.count >= 1, "{folder}");
        assert_eq!(p.room_kinds.len(), p.rooms.count as usize);
        for d in &p.doors {
            assert_ne!(d.rooms.0, d.rooms.1);
        }
        if !cfg!(debug_assertions) {
            assert!(ms < 2000.0, "{folder}: {ms} ms");
        }
        if folder == "yujin_yujin_inno_room" {
            assert_eq!(segment_rooms(&plan, &SegmentConfig::default()), p);
        }
    }
}

#[test]
fn every_ipa_floor_has_its_corridor_as_a_hallway_and_no_compact_room_as_one() {
    let Some(dir) = data("ipa_room_seg") else {
        return;
    };
    for (stem, _) in IPA_MAPS {
        let p = ipa::load(&dir.join(format!("{stem}.png"))).unwrap_or_else(|e| panic!("{e}"));
        let info = assign_categories(
            &p.plan,
            &p.rooms,
            &p.room_kinds,
            BuildingKind::Home,
            &mut Rng::new(7),
        );
        let shapes = room_shapes(
            &p.rooms.labels,
            p.rooms.width,
            p.rooms.height,
            p.plan.resolution_m,
            |_| false,
        );
        let halls: Vec<_> = info.iter().filter(|r| r.category == "hallway").collect();
        let largest = halls.iter().map(|r| r.area_m2).fold(0.0, f64::max);
        eprintln!(
            "{stem}: {} hallways, the largest {largest:.0} m²",
            halls.len()
        );
        // Every floor of the benchmark is rooms off corridors.
        assert!(largest >= 20.0, "{stem}: no corridor became a hallway");
        for r in &info {
            let s = shapes[r.label as usize];
            assert_eq!(
                r.category == "hallway",
                s.is_corridor(),
                "{stem}: room {} ({}, {s:?})",
                r.label,
                r.category
            );
        }
        // The home's living room, kitchen, bedroom and bathroom still find rooms.
        for want in ["living room", "kitchen", "bedroom", "bathroom"] {
            assert!(info.iter().any(|r| r.category == want), "{stem}: no {want}");
        }
    }
}
