//! Saving the graph's memory to a file and restoring it after a restart: the object nodes (with
//! their point sets and best views), the viewpoints with their coverage, the columns of the walls
//! found in 3D, and the task they belong to. Rooms are not saved: they are re-segmented from the restored BEV map on the next room
//! update. JSON, written to a temporary file and renamed, so a crash mid-write keeps the previous
//! checkpoint.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::graph::{SceneGraph, TaskInfo};
use crate::objects::ObjectNode;
use crate::viewpoints::Viewpoint;
use crate::walls::SavedColumn;

const VERSION: u32 = 1;

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckpointError {
    #[error("graph checkpoint {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("graph checkpoint {path}: not a version-{VERSION} graph checkpoint: {message}")]
    Format { path: String, message: String },
}

/// What a checkpoint holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphState {
    pub version: u32,
    pub episode_id: u64,
    pub target: String,
    pub relation: String,
    pub relation_object: String,
    pub revision: u64,
    pub objects: Vec<ObjectNode>,
    pub next_object_id: u32,
    pub viewpoints: Vec<Viewpoint>,
    pub covered: Vec<(i32, i32)>,
    /// The wall layer's columns (absent in checkpoints written before it existed).
    #[serde(default)]
    pub walls: Vec<SavedColumn>,
}

impl SceneGraph {
    /// The graph's memory, for a checkpoint.
    pub fn snapshot(&self) -> GraphState {
        let t = self.task();
        let (objects, next_object_id) = self.objects.export();
        let (viewpoints, covered) = self.viewpoints.export();
        GraphState {
            version: VERSION,
            episode_id: t.episode_id,
            target: t.target.clone(),
            relation: t.relation.clone(),
            relation_object: t.relation_object.clone(),
            revision: self.revision(),
            objects,
            next_object_id,
            viewpoints,
            covered,
            walls: self.walls.export(),
        }
    }

    /// Takes back a snapshot's memory (the classifier and parameters stay this process's).
    pub fn restore(&mut self, s: GraphState) {
        self.restore_task(
            TaskInfo {
                episode_id: s.episode_id,
                target: s.target,
                relation: s.relation,
                relation_object: s.relation_object,
            },
            s.revision,
        );
        self.objects.import(s.objects, s.next_object_id);
        self.viewpoints.import(s.viewpoints, s.covered);
        self.walls.import(s.walls);
    }
}

/// Writes `state` to `path` atomically.
pub fn save(state: &GraphState, path: &Path) -> Result<(), CheckpointError> {
    let io = |source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    };
    let bytes = serde_json::to_vec(state).expect("graph state serializes");
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads a checkpoint; a truncated, foreign or other-version file is a [`CheckpointError::Format`].
pub fn load(path: &Path) -> Result<GraphState, CheckpointError> {
    let p = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: p.clone(),
        source,
    })?;
    let s: GraphState = serde_json::from_slice(&bytes).map_err(|e| CheckpointError::Format {
        path: p.clone(),
        message: e.to_string(),
    })?;
    if s.version != VERSION {
        return Err(CheckpointError::Format {
            path: p,
            message: format!("version {}", s.version),
        });
    }
    let ids_ok = s
        .objects
        .iter()
        .all(|o| o.id > 0 && o.id < s.next_object_id);
    if !ids_ok {
        return Err(CheckpointError::Format {
            path: p,
            message: "object ids beyond the id counter".into(),
        });
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::category::RoomClassifier;
    use crate::graph::GraphParams;
    use crate::objects::Aabb;
    use seeker_sim::world::stats::Stats;

    fn graph() -> SceneGraph {
        SceneGraph::new(
            GraphParams::default(),
            RoomClassifier::new(Stats::builtin()),
        )
    }

    fn state() -> GraphState {
        let object = |id: u32, category: &str| ObjectNode {
            id,
            category: category.into(),
            confidence: 0.8,
            observations: 5,
            points: vec![[1.0, 2.0, 0.5], [1.1, 2.0, 0.6]],
            bbox: Aabb {
                min: [1.0, 2.0, 0.5],
                max: [1.1, 2.0, 0.6],
            },
            best_view_seq: 40 + u64::from(id),
            best_view_px: 900,
            first_seen_ns: 1_000,
            last_seen_ns: 9_000,
            missed: 1,
        };
        GraphState {
            version: VERSION,
            episode_id: 3,
            target: "laptop".into(),
            relation: String::new(),
            relation_object: String::new(),
            revision: 17,
            objects: vec![object(1, "laptop"), object(4, "sofa")],
            next_object_id: 5,
            viewpoints: vec![Viewpoint {
                id: 1,
                position_m: [0.5, 0.5, 0.0],
                cells: 120,
                area_m2: 3.0,
                frame_seq: 12,
                stamp_ns: 5_000,
                objects: vec![1, 4],
                neighbours: Vec::new(),
            }],
            covered: vec![(0, 0), (0, 1), (1, 1)],
            walls: vec![SavedColumn {
                key: (20, -4),
                bins: 0b111,
                seen_to_m: 1.8,
                n: 12,
                m: [0.1, 0.2, 1.5, 0.01, 0.0, 0.1, 0.02, 0.1, 2.0],
            }],
        }
    }

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("seeker-graph-ckpt-{}-{name}", std::process::id()))
    }

    #[test]
    fn a_restored_graph_has_the_saved_objects_viewpoints_and_task() {
        let mut g = graph();
        g.restore(state());
        let path = temp("roundtrip.json");
        save(&g.snapshot(), &path).unwrap();
        let mut back = graph();
        back.restore(load(&path).unwrap());
        let s = back.snapshot();
        assert_eq!(s.objects, state().objects);
        assert_eq!(s.viewpoints, state().viewpoints);
        assert_eq!(s.covered, state().covered);
        assert_eq!(s.walls, state().walls);
        assert_eq!((s.episode_id, s.target.as_str()), (3, "laptop"));
        assert!(s.revision > 17, "a restored graph is a newer revision");
        // The same task arriving again keeps the memory; the next object gets a fresh id.
        back.set_task(TaskInfo {
            episode_id: 3,
            target: "laptop".into(),
            ..TaskInfo::default()
        });
        assert_eq!(back.objects.nodes().len(), 2);
        assert_eq!(back.objects.export().1, 5);
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn a_truncated_or_foreign_checkpoint_is_refused_with_a_format_error() {
        let path = temp("bad.json");
        let good = serde_json::to_vec(&state()).unwrap();
        for bad in [
            good[..good.len() / 2].to_vec(),
            b"SKBEVMAP\x01\x00".to_vec(),
            serde_json::to_vec(&GraphState {
                version: 99,
                ..state()
            })
            .unwrap(),
            serde_json::to_vec(&GraphState {
                next_object_id: 2,
                ..state()
            })
            .unwrap(),
        ] {
            std::fs::write(&path, &bad).unwrap();
            let e = load(&path).unwrap_err();
            assert!(matches!(e, CheckpointError::Format { .. }), "{e}");
            assert!(e.to_string().contains("bad.json"), "{e}");
        }
        // A checkpoint from before the wall layer: loads, with no columns.
        let mut old = serde_json::to_value(state()).unwrap();
        old.as_object_mut().unwrap().remove("walls");
        std::fs::write(&path, serde_json::to_vec(&old).unwrap()).unwrap();
        assert!(load(&path).unwrap().walls.is_empty());
        let _ = std::fs::remove_file(&path);
        assert!(matches!(load(&path), Err(CheckpointError::Io { .. })));
    }
}
