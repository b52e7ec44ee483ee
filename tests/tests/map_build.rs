//! `seeker map build` on the real Intel Research Lab CARMEN log (`../shared/data/carmen`, beside
//! the workspace; skipped with a message when absent): the map has the lab's free area, thin
//! walls, and far fewer obstacles than the same scans accumulated with misaligned poses.

mod harness;

use std::path::PathBuf;
use std::time::Duration;

use harness::TestRun;
use seeker_bev_mapper::WholeMap;
use seeker_orchestrator::map_build::{self, BuildOptions};
use seeker_sensor_ingest::carmen::{self, Record};

fn intel_log() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/carmen/intel-corrected.log.gz");
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipping: {} not present", p.display());
        None
    }
}

/// Occupied cells whose 8 neighbours are all occupied: the inside of a smeared, thick wall.
fn interior_occupied(m: &WholeMap) -> usize {
    let (w, h) = (m.width, m.height);
    let mut count = 0;
    for r in 1..h - 1 {
        for c in 1..w - 1 {
            let all = (-1..=1i64).all(|dr| {
                (-1..=1i64).all(|dc| {
                    let i = (r as i64 + dr) as usize * w + (c as i64 + dc) as usize;
                    m.cells[i] == WholeMap::OCCUPIED
                })
            });
            count += all as usize;
        }
    }
    count
}

#[test]
fn the_intel_lab_map_has_its_free_area_and_thin_walls_and_aligned_scans_do_not_smear() {
    let Some(path) = intel_log() else {
        return;
    };
    let built = map_build::build_file(&path, &BuildOptions::default()).unwrap();
    assert!(built.scans > 800, "{} scans", built.scans);
    assert_eq!(built.refused, 0, "the corrected poses never jump");
    let m = built.mapper.map.whole();
    let (free, occ) = (m.count(WholeMap::FREE), m.count(WholeMap::OCCUPIED));
    let interior = interior_occupied(&m);
    eprintln!("intel: {free} free, {occ} occupied, {interior} interior occupied cells");
    // The lab is about 29 m × 29 m with a courtyard it does not see into: 350–650 m² free.
    let free_m2 = free as f64 * m.resolution_m * m.resolution_m;
    assert!((350.0..650.0).contains(&free_m2), "{free_m2:.0} m² free");
    // Walls one or two cells thick: few occupied cells have only occupied neighbours, and
    // obstacles are a small share of what the robot saw.
    assert!(
        interior * 6 < occ,
        "{interior} of {occ} occupied cells are interior"
    );
    assert!(occ * 5 < free, "{occ} occupied vs {free} free");

    // The same scans with every other pose turned by 3°: what accumulating unaligned scans gives.
    let mut log = carmen::open(&path).unwrap();
    for (k, rec) in log.records.iter_mut().enumerate() {
        if let Record::Laser(l) = rec
            && k % 2 == 0
        {
            l.theta_rad += 3f64.to_radians();
        }
    }
    let smeared = map_build::build(&log, &BuildOptions::default())
        .mapper
        .map
        .whole();
    let occ_smeared = smeared.count(WholeMap::OCCUPIED);
    eprintln!("misaligned: {occ_smeared} occupied cells");
    assert!(
        occ * 10 < occ_smeared * 7,
        "aligned {occ} vs misaligned {occ_smeared} occupied cells"
    );
}

#[test]
fn seeker_map_build_writes_a_gray_png_of_the_intel_lab() {
    let Some(path) = intel_log() else {
        return;
    };
    let t = TestRun::new("itm");
    let out = t.dir.join("intel.png");
    let mut s = t.start(&[
        "map",
        "build",
        "--carmen",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(s.exit_code(Duration::from_secs(120)), 0, "{}", t.log());
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width, height (big-endian), bit depth 8, colour type 0 (gray).
    let dim = |o: usize| u32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
    assert!(dim(16) >= 1344 && dim(20) >= 1344);
    assert_eq!((bytes[24], bytes[25]), (8, 0));
    assert!(t.log().contains("0 refused"), "{}", t.log());
}
