//! What the orchestrator hands every service process: the run's iceoryx2 namespace and clock.

use std::path::PathBuf;

use iceoryx2::prelude::{Config, FileName, Path, SemanticString};

/// Environment variable carrying the run's iceoryx2 prefix (namespaces `/dev/shm` entries).
pub const ENV_PREFIX: &str = "SEEKER_IPC_PREFIX";
/// Environment variable carrying the run's iceoryx2 root path (node and service files).
pub const ENV_ROOT: &str = "SEEKER_IPC_ROOT";
/// Environment variable selecting the clock: `wall` or `sim`.
pub const ENV_CLOCK: &str = "SEEKER_CLOCK";
/// Environment variable carrying the run's output directory (`seeker run --out DIR`), where
/// services put the run's artefacts (recordings); unset when the run has none.
pub const ENV_RUN_OUT: &str = "SEEKER_RUN_OUT";

/// Where a service reads time from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// System wall clock (a real robot).
    #[default]
    Wall,
    /// The simulator's `sys/clock` topic (may run faster than real time).
    Sim,
    /// `sys/clock`, stepped (repeatable replays): a service reads its inputs only when a tick
    /// addressed to it (`frame_id` = its name) arrives, then fires its timers and acknowledges the
    /// step on `sys/sync`; the clock source hands each tick to the services one after another.
    Lockstep,
}

/// The run's shared-memory namespace: every process of one run uses the same prefix and root path,
/// so parallel runs and tests never see each other.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunEnv {
    /// Prefix of every iceoryx2 resource of the run, e.g. `"seeker_"`.
    pub prefix: String,
    /// Root directory of the run's iceoryx2 files; must be short (socket paths < 108 bytes).
    pub root: PathBuf,
    /// Clock the run's services read.
    pub clock: ClockMode,
}

/// Errors building the run's iceoryx2 configuration.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EnvError {
    /// The prefix is not a valid file name (empty, too long, or with `/`).
    #[error("invalid iceoryx2 prefix {0:?}: must be a short file name")]
    InvalidPrefix(String),
    /// The root path is not an absolute, short path ending in `/`.
    #[error("invalid iceoryx2 root path {0:?}: must be absolute and shorter than 80 bytes")]
    InvalidRoot(PathBuf),
    /// `SEEKER_CLOCK` has a value other than `wall` or `sim`.
    #[error("invalid {ENV_CLOCK}={0:?}: expected `wall`, `sim` or `lockstep`")]
    InvalidClock(String),
}

/// Where a run's iceoryx2 files (node details, service configs, port tags, event sockets) live by
/// default: `<ROOT_BASE>/<prefix>/`. iceoryx2 `fsync`s every such file it writes — several per port
/// opened and per node cleaned up — and on a disk-backed `/tmp` each is a journal commit (~8 ms on
/// a loaded VM), which made a restart's port set-up and dead-node clean-up take hundreds of
/// milliseconds. They are run-time state, like the shared memory beside them: tmpfs, where `fsync`
/// is free and nothing outlives a reboot.
pub const ROOT_BASE: &str = "/dev/shm/seeker";

impl RunEnv {
    /// A namespace with the given prefix rooted at `<ROOT_BASE>/<prefix>/`.
    pub fn with_prefix(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_owned(),
            root: PathBuf::from(format!("{ROOT_BASE}/{prefix}/")),
            clock: ClockMode::Wall,
        }
    }

    /// Reads the namespace from the environment the orchestrator set; defaults to prefix `seeker_`.
    pub fn from_env() -> Result<Self, EnvError> {
        let prefix = std::env::var(ENV_PREFIX).unwrap_or_else(|_| "seeker_".to_owned());
        let mut env = Self::with_prefix(&prefix);
        if let Ok(root) = std::env::var(ENV_ROOT) {
            env.root = PathBuf::from(root);
        }
        env.clock = match std::env::var(ENV_CLOCK).as_deref() {
            Err(_) | Ok("wall") => ClockMode::Wall,
            Ok("sim") => ClockMode::Sim,
            Ok("lockstep") => ClockMode::Lockstep,
            Ok(other) => return Err(EnvError::InvalidClock(other.to_owned())),
        };
        Ok(env)
    }

    /// The variables a child process needs to join this run.
    pub fn to_vars(&self) -> [(&'static str, String); 3] {
        let clock = match self.clock {
            ClockMode::Wall => "wall",
            ClockMode::Sim => "sim",
            ClockMode::Lockstep => "lockstep",
        };
        [
            (ENV_PREFIX, self.prefix.clone()),
            (ENV_ROOT, self.root.display().to_string()),
            (ENV_CLOCK, clock.to_owned()),
        ]
    }

    /// The iceoryx2 configuration of this run (no `iceoryx2.toml` lookup).
    pub fn ipc_config(&self) -> Result<Config, EnvError> {
        let mut cfg = Config::default();
        cfg.global.prefix = FileName::new(self.prefix.as_bytes())
            .map_err(|_| EnvError::InvalidPrefix(self.prefix.clone()))?;
        let mut root = self.root.display().to_string();
        if !root.ends_with('/') {
            root.push('/');
        }
        if !root.starts_with('/') || root.len() >= 80 {
            return Err(EnvError::InvalidRoot(self.root.clone()));
        }
        let path =
            Path::new(root.as_bytes()).map_err(|_| EnvError::InvalidRoot(self.root.clone()))?;
        cfg.global.set_root_path(&path);
        Ok(cfg)
    }
}

/// Everything a service process is started with (`seeker service <role> --name … --config …`).
#[derive(Debug, Clone)]
pub struct ServiceArgs {
    /// Instance name in the pipeline (heartbeats, profiles and logs carry it).
    pub name: String,
    /// The service's TOML config file, if any.
    pub config: Option<PathBuf>,
    /// `dotted.key=value` overrides applied on top of the file.
    pub overrides: Vec<String>,
    /// The run's namespace.
    pub env: RunEnv,
}

impl ServiceArgs {
    /// The config file errors should name: the file given, or `<defaults>` when the service runs
    /// on its defaults (the name [`crate::load_config`] parses them under).
    pub fn config_file(&self) -> &std::path::Path {
        self.config
            .as_deref()
            .unwrap_or_else(|| std::path::Path::new(crate::config::DEFAULTS_NAME))
    }
}
