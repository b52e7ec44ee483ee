//! The run's shared-memory footprint: iceoryx2 nodes of its namespace, `/dev/shm` entries with its
//! prefix and its root directory. Removed before a run starts, after every crash and at the end.

use std::path::{Path, PathBuf};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use seeker_runtime::RunEnv;
use seeker_runtime::env::EnvError;
use tracing::{debug, warn};

/// Where POSIX shared memory lives on Linux.
const SHM_DIR: &str = "/dev/shm";

/// A live node of the namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AliveNode {
    pub name: String,
    pub pid: i32,
}

/// Live nodes of the namespace (other than ones whose pid is `except`).
pub fn alive_nodes(env: &RunEnv, except: Option<i32>) -> Result<Vec<AliveNode>, EnvError> {
    let cfg = env.ipc_config()?;
    let mut alive = Vec::new();
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Alive(view) = state {
            let (name, pid) = match view.details() {
                Some(d) => (d.name().to_string(), d.process_id().value()),
                None => ("<unknown>".to_owned(), -1),
            };
            if Some(pid) != except {
                alive.push(AliveNode { name, pid });
            }
        }
        CallbackProgression::Continue
    });
    Ok(alive)
}

/// Removes the resources of every dead node of the namespace; returns how many were removed.
pub fn remove_dead_nodes(env: &RunEnv) -> Result<usize, EnvError> {
    let cfg = env.ipc_config()?;
    let mut dead = Vec::new();
    let _ = Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let mut removed = 0;
    for view in dead {
        let id = format!("{:?}", view.id());
        match view.try_remove_stale_resources() {
            Ok(_) => removed += 1,
            Err(e) => warn!(node = id, error = ?e, "could not remove a dead node's resources"),
        }
    }
    if removed > 0 {
        debug!(removed, "removed dead nodes");
    }
    Ok(removed)
}

/// Whether `/dev/shm/<file>` belongs to the namespace with `prefix`. iceoryx2 names every entry
/// `<prefix><40 hex digits>` followed by `_…` or `.…`; requiring the digest right after the prefix
/// keeps another run's longer prefix (`seeker_t1_…` when ours is `seeker_`) out, since prefixes are
/// at most 24 characters.
pub fn shm_entry_is_ours(prefix: &str, file: &str) -> bool {
    let Some(rest) = file.strip_prefix(prefix) else {
        return false;
    };
    let digest = rest.bytes().take_while(u8::is_ascii_hexdigit).count();
    digest == 40 && matches!(rest.as_bytes().get(40), None | Some(b'_') | Some(b'.'))
}

/// `/dev/shm` entries of the namespace.
pub fn shm_entries(env: &RunEnv) -> Vec<PathBuf> {
    let Ok(dir) = std::fs::read_dir(SHM_DIR) else {
        return Vec::new();
    };
    dir.filter_map(Result::ok)
        .filter(|e| {
            e.file_name()
                .to_str()
                .is_some_and(|f| shm_entry_is_ours(&env.prefix, f))
        })
        .map(|e| e.path())
        .collect()
}

/// What is left of the namespace on disk: `/dev/shm` entries and files under the root path.
pub fn leftovers(env: &RunEnv) -> Vec<PathBuf> {
    let mut out = shm_entries(env);
    collect_files(&env.root, &mut out);
    out
}

fn collect_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            collect_files(&p, out);
        } else {
            out.push(p);
        }
    }
}

/// Makes the namespace's shared memory owner-only: iceoryx2 creates a few entries (the global
/// node registry) readable and writable by everyone, whatever the umask. Returns how many it
/// changed.
pub fn restrict_to_owner(env: &RunEnv) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let mut n = 0;
    for p in shm_entries(env) {
        let Ok(meta) = std::fs::metadata(&p) else {
            continue;
        };
        let mode = meta.permissions().mode();
        if mode & 0o077 != 0 {
            match std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode & 0o700)) {
                Ok(()) => n += 1,
                Err(e) => warn!(path = %p.display(), error = %e, "cannot restrict shared memory"),
            }
        }
    }
    n
}

/// Removes everything the namespace left on disk. Only call when no process of the run is alive.
pub fn remove_leftovers(env: &RunEnv) -> usize {
    let _ = remove_dead_nodes(env);
    let mut n = 0;
    for p in shm_entries(env) {
        match std::fs::remove_file(&p) {
            Ok(()) => n += 1,
            Err(e) => warn!(path = %p.display(), error = %e, "could not remove shared memory"),
        }
    }
    if env.root.exists() {
        let mut files = Vec::new();
        collect_files(&env.root, &mut files);
        n += files.len();
        if let Err(e) = std::fs::remove_dir_all(&env.root) {
            warn!(path = %env.root.display(), error = %e, "could not remove the run's root path");
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shm_entries_of_a_longer_prefix_are_not_ours() {
        let digest = "9204dd183d1c4d8e1ff592a30766ffa6765aa8b5";
        assert!(shm_entry_is_ours(
            "seeker_",
            &format!("seeker_{digest}_node.0_10_0.global_mgmt")
        ));
        assert!(shm_entry_is_ours(
            "seeker_",
            &format!("seeker_{digest}_1584564952.data")
        ));
        assert!(shm_entry_is_ours("seeker_", &format!("seeker_{digest}")));
        assert!(!shm_entry_is_ours(
            "seeker_",
            &format!("seeker_t1_{digest}_1.data")
        ));
        assert!(!shm_entry_is_ours(
            "seeker_",
            &format!("seeker_abc_{digest}.data")
        ));
        assert!(!shm_entry_is_ours(
            "seeker_",
            &format!("iox2_{digest}.data")
        ));
    }
}
