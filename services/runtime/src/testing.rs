//! Isolated namespaces for tests: a unique iceoryx2 prefix and root path per test, removed on drop
//! (also when the test fails), so parallel tests never see each other.

use std::sync::atomic::{AtomicU32, Ordering};

use crate::env::RunEnv;

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A namespace of its own; dropping it removes its `/dev/shm` entries and root directory.
#[derive(Debug)]
pub struct IsolatedEnv {
    pub env: RunEnv,
}

impl IsolatedEnv {
    /// A fresh namespace `<tag><pid>x<n>_` (tag: a few lowercase letters).
    pub fn new(tag: &str) -> Self {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let prefix = format!("{tag}{}x{n}_", std::process::id());
        let env = RunEnv::with_prefix(&prefix);
        let _ = std::fs::remove_dir_all(&env.root);
        std::fs::create_dir_all(&env.root).expect("create the test's root path");
        Self { env }
    }

    /// The namespace's prefix.
    pub fn prefix(&self) -> &str {
        &self.env.prefix
    }
}

impl Drop for IsolatedEnv {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.env.root);
        if let Ok(rd) = std::fs::read_dir("/dev/shm") {
            for e in rd.filter_map(Result::ok) {
                if e.file_name()
                    .to_str()
                    .is_some_and(|f| f.starts_with(&self.env.prefix))
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}
