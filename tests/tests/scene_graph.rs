//! The scene graph on a simulated episode, every service its own process: sim → sensor_ingest →
//! bev_mapper → scene_graph. The robot turns in place (the test drives it), and `graph/scene`
//! must hold rooms and objects whose categories exist in the simulated world.

mod harness;

use std::collections::HashSet;
use std::time::{Duration, Instant};

use harness::{TestRun, wait_until};
use ipc_types::{SceneGraph, Twist2, VelocityCommand, edge_kind};
use seeker_runtime::{Qos, Runtime, RuntimeOptions};
use seeker_scene_graph::{PromptContext, SceneGraphView, to_strive_json};
use seeker_sim::world::World;

fn pipeline(world_file: &str) -> String {
    format!(
        r#"
[services.sim]
role = "sim"
settings = {{ world = "generated:3", robot = "wheeled", speed = 2.0, max_episode_s = 40.0, save_world = "{world_file}" }}

[services.sensor_ingest]
role = "sensor_ingest"
after = ["sim"]

[services.bev_mapper]
role = "bev_mapper"
after = ["sensor_ingest"]
settings = {{ map_period_ms = 500 }}

[services.scene_graph]
role = "scene_graph"
after = ["bev_mapper"]
settings = {{ room_period_ms = 500, publish_period_ms = 250 }}
"#
    )
}

#[test]
fn the_scene_graph_holds_rooms_and_objects_of_the_simulated_world() {
    let t = TestRun::new("itg");
    let world_file = t.dir.join("world.json");
    t.pipeline(
        "clock = \"sim\"\nmax_duration_s = 60.0",
        &pipeline(&world_file.display().to_string()),
    );
    let mut s = t.run(&[]);
    let up = wait_until(Duration::from_secs(30), || {
        t.log().matches("service is up").count() == 4
    });
    assert!(up, "{}", t.log());
    let world = World::load(&world_file).expect("the sim saved its world");
    let categories: HashSet<&str> = world.objects.iter().map(|o| o.category.as_str()).collect();

    let rt = Runtime::new(RuntimeOptions::new("observer", t.iso.env.clone())).unwrap();
    let mut cmd = rt
        .publisher::<VelocityCommand>(
            "cmd/velocity",
            Qos {
                buffer: 4,
                ..Qos::default()
            },
        )
        .unwrap();
    let scene = rt
        .slice_subscriber::<SceneGraph>("graph/scene", Qos::sized(1))
        .unwrap();
    let mut best: Option<(usize, usize, Vec<String>)> = None;
    let mut messages = 0;
    let until = Instant::now() + Duration::from_secs(45);
    while Instant::now() < until {
        // Turn in place so the camera sweeps the room.
        cmd.send(VelocityCommand {
            header: rt.ctx().header("base"),
            twist_base: Twist2 {
                vx_mps: 0.0,
                vy_mps: 0.0,
                wz_radps: 0.6,
            },
        })
        .unwrap();
        while let Ok(Some(sample)) = scene.receive() {
            messages += 1;
            let view = SceneGraphView::from_elements(sample.header(), sample.payload())
                .expect("graph/scene decodes");
            for o in &view.objects {
                assert!(
                    o.parent == 0 || view.room(o.parent).is_some(),
                    "object {} in an unknown room {}",
                    o.id,
                    o.parent
                );
                let rooms = view
                    .edges_of(edge_kind::ROOM_OBJECT)
                    .filter(|(_, ob)| *ob == o.id)
                    .count();
                assert_eq!(rooms, usize::from(o.parent != 0));
            }
            let json = to_strive_json(
                &view,
                &PromptContext {
                    target: "chair",
                    robot_m: [0.0; 3],
                    trajectory_m: &[],
                    step: 0,
                    max_steps: 500,
                },
            );
            assert!(json.contains("\"rooms\""));
            let labels: Vec<String> = view
                .objects
                .iter()
                .map(|o| o.label.as_str().to_owned())
                .collect();
            let (r, o) = (view.rooms.len(), view.objects.len());
            if best
                .as_ref()
                .is_none_or(|(br, bo, _)| (r >= 1, o) > (*br >= 1, *bo))
            {
                best = Some((r, o, labels));
            }
        }
        if best.as_ref().is_some_and(|(r, o, _)| *r >= 1 && *o >= 3) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    drop((cmd, scene, rt));
    let (rooms, objects, labels) = best.unwrap_or_default();
    eprintln!("graph: {rooms} rooms, {objects} objects {labels:?} after {messages} messages");
    assert!(
        rooms >= 1 && objects >= 1,
        "{messages} graph messages; best had {rooms} rooms, {objects} objects: {}",
        t.log()
    );
    // The simulated detector mislabels a share of objects as similar categories and adds false
    // positives of catalogue kinds, so most, not all, labels must be real categories.
    let real = labels
        .iter()
        .filter(|l| categories.contains(l.as_str()))
        .count();
    assert!(
        real * 2 >= labels.len() && real >= 1,
        "labels {labels:?} vs world categories {categories:?}"
    );
    s.signal(libc::SIGINT);
    let _ = s.exit_code(Duration::from_secs(20));
    t.assert_nothing_left();
}
