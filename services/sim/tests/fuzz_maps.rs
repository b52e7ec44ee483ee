//! Hostile floor plans: ROS map YAML and its PGM / PNG image, IPA map PNGs and saved world files,
//! garbage or near-misses of valid ones. Each loads into a consistent plan or fails with a
//! [`MapError`] / [`WorldError`]; none panics or allocates what the file merely claims.

use std::sync::OnceLock;

use proptest::prelude::*;
use seeker_sim::world::{
    Cell, FloorPlan, MapError, World, WorldConfig, WorldError, WorldSource, ipa, ros_map,
};
use seeker_testkit::Scratch;
use seeker_testkit::{ByteEdit as Edit, apply, byte_edits};

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    byte_edits(b" \n-:[],#'\"0123456789e.", 6)
}

const YAML: &str = "image: m.pgm\nresolution: 0.05\norigin: [-1.5, 2.0, 0.0]\nnegate: 0\n\
                    occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n";

/// A 6 × 4 binary PGM: free border, a wall, an unknown patch.
fn pgm_p5() -> Vec<u8> {
    let mut bytes = b"P5\n# fuzz\n6 4\n255\n".to_vec();
    bytes.extend([
        254, 254, 254, 254, 254, 254, //
        254, 0, 0, 205, 205, 254, //
        254, 0, 0, 205, 205, 254, //
        254, 254, 254, 254, 254, 254,
    ]);
    bytes
}

fn pgm_p2() -> Vec<u8> {
    b"P2\n3 2\n# max\n65535\n0 32768 65535\n65535 0 100\n".to_vec()
}

/// A PNG of `w × h` greys (`free` ≥ 250 on a border, walls inside) in the given colour type.
fn png(w: u32, h: u32, color: png::ColorType, depth: png::BitDepth) -> Vec<u8> {
    let samples = color.samples()
        * if depth == png::BitDepth::Sixteen {
            2
        } else {
            1
        };
    let mut data = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let border = x == 0 || y == 0 || x + 1 == w || y + 1 == h;
            let v = if border || (x + y) % 3 != 0 { 255 } else { 0 };
            data.extend(std::iter::repeat_n(v, samples));
        }
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut wr = enc.write_header().unwrap();
        wr.write_image_data(&data).unwrap();
    }
    out
}

fn some_png() -> impl Strategy<Value = Vec<u8>> {
    (
        1u32..24,
        1u32..24,
        prop::sample::select(vec![
            (png::ColorType::Grayscale, png::BitDepth::Eight),
            (png::ColorType::Grayscale, png::BitDepth::Sixteen),
            (png::ColorType::Rgb, png::BitDepth::Eight),
            (png::ColorType::Rgba, png::BitDepth::Sixteen),
            (png::ColorType::GrayscaleAlpha, png::BitDepth::Eight),
        ]),
    )
        .prop_map(|(w, h, (c, d))| png(w, h, c, d))
}

/// What every loaded plan promises.
fn check_plan(p: &FloorPlan) {
    assert!(p.width > 0 && p.height > 0);
    assert_eq!(p.cells.len(), p.width * p.height);
    assert!(p.resolution_m.is_finite() && p.resolution_m > 0.0);
    assert!(p.origin_x_m.is_finite() && p.origin_y_m.is_finite());
}

fn is_map_error(e: &MapError) -> bool {
    matches!(
        e,
        MapError::Io { .. }
            | MapError::Yaml { .. }
            | MapError::Image { .. }
            | MapError::Invalid { .. }
    )
}

fn load_ros(yaml: &[u8], image_name: &str, image: &[u8]) {
    let dir = Scratch::new("fuzz-maps");
    dir.write(image_name, image);
    let path = dir.write("m.yaml", yaml);
    match ros_map::load(&path) {
        Ok(p) => check_plan(&p),
        Err(e) => assert!(is_map_error(&e), "{e:?}"),
    }
}

fn load_ipa(map: &[u8], ground_truth: Option<&[u8]>) {
    let dir = Scratch::new("fuzz-maps");
    let path = dir.write("m.png", map);
    if let Some(gt) = ground_truth {
        dir.write("m_gt_segmentation.png", gt);
    }
    match ipa::load(&path) {
        Ok(p) => {
            check_plan(&p.plan);
            assert_eq!(p.rooms.labels.len(), p.plan.cells.len());
            assert!(p.rooms.labels.iter().all(|&l| l <= p.rooms.count));
        }
        Err(e) => assert!(is_map_error(&e), "{e:?}"),
    }
}

/// A small generated world, saved once.
fn saved_world() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let cfg = WorldConfig {
            rooms_min: 2,
            rooms_max: 3,
            ..WorldConfig::default()
        };
        let w = World::build(&WorldSource::Generated(3), &cfg).unwrap();
        let dir = Scratch::new("fuzz-maps");
        let path = dir.path().join("w.json");
        w.save(&path).unwrap();
        std::fs::read_to_string(&path).unwrap()
    })
}

fn load_world(bytes: &[u8]) {
    let dir = Scratch::new("fuzz-maps");
    let path = dir.write("w.json", bytes);
    match World::load(&path) {
        Ok(w) => {
            assert_eq!(w.plan.cells.len(), w.plan.width * w.plan.height);
            assert_eq!(w.rooms.labels.len(), w.plan.cells.len());
        }
        Err(WorldError::File { path: p, .. }) => assert!(p.ends_with("w.json")),
        Err(other) => panic!("unexpected error {other:?}"),
    }
}

/// `text` with the number after `"key":` replaced by `value`.
fn with_field(text: &str, key: &str, value: &str) -> String {
    let pat = format!("\"{key}\":");
    let Some(at) = text.find(&pat) else {
        return text.to_owned();
    };
    let start = at + pat.len();
    let end = start
        + text[start..]
            .find([',', '}', ']'])
            .unwrap_or(text.len() - start);
    format!("{}{value}{}", &text[..start], &text[end..])
}

proptest! {
    #![proptest_config(seeker_testkit::config_with_cases(64))]

    #[test]
    fn any_text_as_a_map_yaml_is_a_plan_or_a_map_error(yaml in any::<String>()) {
        load_ros(yaml.as_bytes(), "m.pgm", &pgm_p5());
    }

    #[test]
    fn a_mutated_map_yaml_is_a_plan_or_a_map_error(edits in edits()) {
        load_ros(&apply(YAML.as_bytes().to_vec(), &edits), "m.pgm", &pgm_p5());
    }

    #[test]
    fn any_bytes_as_a_map_image_are_a_plan_or_a_map_error(
        magic in prop::sample::select(vec![&b"P5"[..], b"P2", b"\x89PNG\r\n\x1a\n", b""]),
        bytes in prop::collection::vec(any::<u8>(), 0..300),
    ) {
        let mut image = magic.to_vec();
        image.extend(bytes);
        load_ros(YAML.as_bytes(), "m.pgm", &image);
    }

    #[test]
    fn a_mutated_pgm_is_a_plan_or_a_map_error(ascii in any::<bool>(), edits in edits()) {
        let pgm = if ascii { pgm_p2() } else { pgm_p5() };
        load_ros(YAML.as_bytes(), "m.pgm", &apply(pgm, &edits));
    }

    #[test]
    fn a_pgm_header_claiming_any_size_is_a_plan_or_a_map_error(
        ascii in any::<bool>(),
        width in prop_oneof![0..8usize, any::<usize>()],
        height in prop_oneof![0..8usize, any::<usize>()],
        maxval in prop_oneof![Just(255usize), Just(65535), any::<usize>()],
        data in prop::collection::vec(any::<u8>(), 0..100),
    ) {
        let mut pgm = format!("P{} {width} {height} {maxval}\n", if ascii { 2 } else { 5 }).into_bytes();
        pgm.extend(data);
        load_ros(YAML.as_bytes(), "m.pgm", &pgm);
    }

    #[test]
    fn a_mutated_png_is_a_plan_or_a_map_error(image in some_png(), edits in edits()) {
        let yaml = YAML.replace("m.pgm", "m.png");
        load_ros(yaml.as_bytes(), "m.png", &apply(image, &edits));
    }

    #[test]
    fn a_valid_png_map_loads_with_its_size(image in some_png()) {
        let dir = Scratch::new("fuzz-maps");
        dir.write("m.png", &image);
        let path = dir.write("m.yaml", YAML.replace("m.pgm", "m.png").as_bytes());
        let plan = ros_map::load(&path).unwrap();
        check_plan(&plan);
        prop_assert_eq!(plan.cells.iter().filter(|&&c| c == Cell::Unknown).count(), 0);
    }

    #[test]
    fn a_mutated_ipa_map_and_ground_truth_are_rooms_or_a_map_error(
        map_edits in edits(),
        gt_edits in prop::option::of(edits()),
    ) {
        let map = png(30, 20, png::ColorType::Grayscale, png::BitDepth::Eight);
        let gt = gt_edits.map(|e| apply(map.clone(), &e));
        load_ipa(&apply(map, &map_edits), gt.as_deref());
    }

    #[test]
    fn any_bytes_as_a_world_file_are_refused_naming_the_file(
        bytes in prop::collection::vec(any::<u8>(), 0..300),
    ) {
        load_world(&bytes);
    }

    #[test]
    fn a_mutated_world_file_is_a_consistent_world_or_refused(edits in edits()) {
        load_world(&apply(saved_world().as_bytes().to_vec(), &edits));
    }

    #[test]
    fn a_world_file_claiming_any_size_is_a_consistent_world_or_refused(
        key in prop::sample::select(vec!["width", "height", "room_count", "resolution_m"]),
        value in prop::sample::select(vec![
            "0", "1", "-1", "4294967296", "18446744073709551615", "1e300", "null", "\"7\"",
            "1099511627776",
        ]),
    ) {
        load_world(with_field(saved_world(), key, value).as_bytes());
    }
}

mod regressions {
    //! Inputs the properties above once failed on, kept as plain tests.

    use super::*;

    fn load_error(text: &str) -> String {
        let dir = Scratch::new("fuzz-maps");
        let path = dir.write("w.json", text.as_bytes());
        match World::load(&path) {
            Err(e @ WorldError::File { .. }) => e.to_string(),
            other => panic!("expected a File error, got {:?}", other.map(|_| "a world")),
        }
    }

    /// The cell buffer was allocated for `width × height` before the runs were checked: a file
    /// of a few bytes claiming 2^40 cells aborted the process on the allocation.
    #[test]
    fn a_world_file_claiming_a_huge_map_is_refused_without_allocating_it() {
        let text = with_field(saved_world(), "width", "1099511627776");
        let msg = load_error(&with_field(&text, "height", "256"));
        assert!(msg.contains("a world may have"), "{msg}");
    }

    /// `width × height` overflowed (a panic in a debug build, a wrong size in a release one).
    #[test]
    fn a_world_file_whose_size_overflows_is_refused() {
        let text = with_field(saved_world(), "width", "18446744073709551615");
        let msg = load_error(&with_field(&text, "height", "2"));
        assert!(msg.contains("a world may have"), "{msg}");
    }

    /// With the size check moved before the allocation, runs that add up to far more cells than
    /// the map has must still be refused before they are expanded.
    #[test]
    fn run_length_data_longer_than_the_map_is_refused() {
        let text = saved_world();
        let at = text.find("\"cells_rle\":[").unwrap() + "\"cells_rle\":[".len();
        let bomb = "[0,4294967295],".repeat(64);
        let msg = load_error(&format!("{}{bomb}{}", &text[..at], &text[at..]));
        assert!(msg.contains("cell data does not match"), "{msg}");
    }
}
