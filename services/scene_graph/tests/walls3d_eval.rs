//! Rooms of furnished simulated worlds, segmented from the occupancy alone and with the walls
//! found in rendered depth frames (STRIVE app. A.2): the 3D evidence must help where furniture
//! misleads the 2D rules, and never take a wall of the plan for low furniture.

use std::path::PathBuf;

use seeker_scene_graph::eval::{WorldScore, evaluate_world};
use seeker_scene_graph::service::Config;
use seeker_scene_graph::walls::WallParams;
use seeker_sim::render::camera::CameraModel;
use seeker_sim::world::{World, WorldConfig, WorldSource};

/// The wheeled robot's camera at a quarter of its resolution (same field of view).
fn camera() -> CameraModel {
    let body = seeker_runtime::robot::resolve("wheeled").unwrap();
    CameraModel::from_mount(&body.camera).reduced(4)
}

fn evaluate(spec: &str) -> WorldScore {
    let src: WorldSource = spec.parse().unwrap();
    let world = World::build(&src, &WorldConfig::default()).unwrap();
    let cfg = Config::default();
    let walls = WallParams {
        decimate_px: 1,
        ..cfg.walls.clone()
    };
    let s = evaluate_world(&world, &camera(), 1.0, &cfg.segment, &walls);
    eprintln!(
        "{spec}: 2D {:.1} / {:.1} %, 3D {:.1} / {:.1} %; {} wall, {} low cells; \
         {} furniture cells as wall, {} wall cells as low",
        100.0 * s.plain.precision,
        100.0 * s.plain.recall,
        100.0 * s.walls3d.precision,
        100.0 * s.walls3d.recall,
        s.wall_cells,
        s.low_cells,
        s.furniture_as_wall,
        s.wall_as_low
    );
    s
}

#[test]
fn a_generated_home_keeps_its_rooms_and_its_walls() {
    let s = evaluate("generated:1");
    assert!(
        s.views > 100 && s.wall_cells > 300 && s.low_cells > 300,
        "{s:?}"
    );
    assert_eq!(s.wall_as_low, 0, "a wall of the plan judged low: {s:?}");
    // Cabinets, beds and counters stand with their backs to the walls and hide some of them
    // from every view (94 furniture cells read as wall, recall 97.6 % measured); the 3D
    // evidence must still do no worse than the occupancy alone.
    assert!(
        s.walls3d.precision >= 0.98
            && s.walls3d.recall >= 0.97
            && s.walls3d.recall >= s.plain.recall,
        "{s:?}"
    );
}

#[test]
fn furniture_seen_low_gives_back_the_room_area_on_an_office_plan() {
    let plan = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/ipa_room_seg/office_e.png");
    if !plan.exists() {
        eprintln!("skipping: ../shared/data/ipa_room_seg not present beside the workspace");
        return;
    }
    let s = evaluate(&format!("ipa:{}", plan.display()));
    // Measured: recall 95.9 % from 2D, 99.6 % with the 3D walls; precision 98.7 / 98.6 %
    // (92.0 / 99.8 % before wall-standing furniture was placed: furniture in mid-room misled
    // the 2D rules more).
    assert!(
        s.walls3d.recall >= 0.99 && s.walls3d.recall >= s.plain.recall + 0.02,
        "{s:?}"
    );
    assert!(s.walls3d.precision >= s.plain.precision - 0.005, "{s:?}");
    assert!(s.wall_as_low <= 2, "{s:?}");
}
