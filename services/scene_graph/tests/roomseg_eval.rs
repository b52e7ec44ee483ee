//! The room segmentation benchmark on the IPA floor plans (`../shared/data/ipa_room_seg`, beside
//! the workspace), with the one parameter set of the service config. Skips when the data is absent.

use std::path::PathBuf;

use seeker_scene_graph::eval::{evaluate_dir, mean};
use seeker_scene_graph::service::Config;

fn data_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/ipa_room_seg");
    dir.is_dir().then_some(dir)
}

fn run(furnished: bool) -> Option<(f64, f64)> {
    let Some(dir) = data_dir() else {
        eprintln!("skipping: ../shared/data/ipa_room_seg not present beside the workspace");
        return None;
    };
    let scores = evaluate_dir(&dir, furnished, &Config::default().segment).unwrap();
    assert_eq!(scores.len(), 10, "the benchmark has 10 maps");
    for s in &scores {
        eprintln!(
            "{:<28} precision {:5.1} % recall {:5.1} % ({} segments, {} rooms)",
            s.map,
            100.0 * s.scores.precision,
            100.0 * s.scores.recall,
            s.scores.segments,
            s.scores.rooms
        );
    }
    let m = mean(&scores);
    eprintln!(
        "mean precision {:.1} % recall {:.1} %",
        100.0 * m.precision,
        100.0 * m.recall
    );
    Some((m.precision, m.recall))
}

#[test]
fn plain_maps_segment_above_the_floor() {
    if let Some((p, r)) = run(false) {
        // Measured: 96.2 % / 98.8 % (ROSE², 2022: 93.3 % / 97.6 %); the goal: 96 % / 98.5 %.
        assert!(p >= 0.96 && r >= 0.985, "precision {p:.3}, recall {r:.3}");
    }
}

#[test]
fn furnished_maps_segment_above_the_floor() {
    if let Some((p, r)) = run(true) {
        // Measured: 96.3 % / 93.3 % (ROSE², 2022: 93.5 % / 91.0 %); the goal: 95 % / 93 %.
        assert!(p >= 0.95 && r >= 0.93, "precision {p:.3}, recall {r:.3}");
    }
}
