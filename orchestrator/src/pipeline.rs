//! `configs/pipeline.toml`: which services a run starts, in which order, and how they are kept
//! alive. Parsed once into typed values; errors name the file and the key.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Duration;

use seeker_runtime::config::{ConfigError, parse_config};
use seeker_runtime::{ClockMode, RunEnv};
use serde::Deserialize;
use toml::{Table, Value};

/// The default pipeline, embedded so that `seeker run` works from any directory.
pub const DEFAULT_PIPELINE: &str = include_str!("../../configs/pipeline.toml");
/// Name the embedded default reports as its file.
pub const DEFAULT_PIPELINE_NAME: &str = "configs/pipeline.toml (embedded)";

/// The whole pipeline file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineConfig {
    #[serde(default)]
    pub run: RunConfig,
    /// Services by instance name.
    #[serde(default)]
    pub services: BTreeMap<String, ServiceSpec>,
}

/// Run-wide settings (`[run]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Name of the run (logs, report).
    pub name: String,
    /// iceoryx2 prefix: `[a-z0-9]+` followed by `_`; namespaces every shared-memory entry of the run.
    pub ipc_prefix: String,
    /// iceoryx2 root path; empty = `/dev/shm/seeker/<prefix>/` (tmpfs: see `env::ROOT_BASE`).
    pub ipc_root: String,
    /// Clock the services read.
    pub clock: ClockMode,
    /// A running service that sends no heartbeat for this long is considered frozen.
    pub heartbeat_timeout_ms: u64,
    /// A started service that sends no first heartbeat within this is considered hung.
    pub startup_timeout_ms: u64,
    /// Shutdown: time between the cooperative request and SIGTERM.
    pub stop_timeout_ms: u64,
    /// Shutdown: time between SIGTERM and SIGKILL.
    pub term_timeout_ms: u64,
    /// End the run after this many seconds (0 = no limit).
    pub max_duration_s: f64,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            name: "seeker".into(),
            ipc_prefix: "seeker_".into(),
            ipc_root: String::new(),
            clock: ClockMode::Wall,
            heartbeat_timeout_ms: 1000,
            startup_timeout_ms: 5000,
            stop_timeout_ms: 2000,
            term_timeout_ms: 1000,
            max_duration_s: 0.0,
        }
    }
}

/// One service instance (`[services.<name>]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSpec {
    /// Role from the registry (`seeker roles` lists them), e.g. `"bev_mapper"`.
    pub role: String,
    /// The service's own TOML config, relative to the pipeline file.
    #[serde(default)]
    pub config: Option<PathBuf>,
    /// Inline settings applied on top of `config` (same keys).
    #[serde(default)]
    pub settings: Table,
    /// Services that must be running (first heartbeat seen) before this one starts.
    #[serde(default)]
    pub after: Vec<String>,
    #[serde(default)]
    pub restart: RestartConfig,
}

/// When to restart a service that ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Never restart.
    Never,
    /// Restart after a non-zero exit, a signal or a heartbeat timeout.
    OnFailure,
    /// Restart whenever it ends (except at shutdown).
    Always,
}

/// Restart policy with exponential backoff, bounded per window (`[services.<name>.restart]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RestartConfig {
    pub policy: RestartPolicy,
    /// Delay before the first restart; doubles with every restart in the window.
    pub backoff_ms: u64,
    /// Upper bound of the delay.
    pub backoff_max_ms: u64,
    /// More restarts than this within `window_s` and the run gives up on the service.
    pub max_restarts: u32,
    pub window_s: f64,
}

impl Default for RestartConfig {
    fn default() -> Self {
        Self {
            policy: RestartPolicy::OnFailure,
            backoff_ms: 100,
            backoff_max_ms: 5000,
            max_restarts: 5,
            window_s: 30.0,
        }
    }
}

impl RestartConfig {
    /// Delay before restart number `n` (0-based) within the window.
    pub fn backoff(&self, n: u32) -> Duration {
        let ms = self
            .backoff_ms
            .saturating_mul(1u64 << n.min(20))
            .min(self.backoff_max_ms);
        Duration::from_millis(ms)
    }
}

/// A validated pipeline: services in start order, paths resolved.
#[derive(Debug, Clone)]
pub struct Pipeline {
    /// Where it came from (for messages).
    pub source: PathBuf,
    pub run: RunConfig,
    /// Services in start order (dependencies first, then by name).
    pub services: Vec<(String, ServiceSpec)>,
}

impl Pipeline {
    /// Reads and validates a pipeline file; `None` = the embedded default.
    pub fn load(file: Option<&Path>, overrides: &[String]) -> Result<Self, ConfigError> {
        let (source, text) = match file {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                    file: path.to_owned(),
                    source,
                })?;
                (path.to_owned(), text)
            }
            None => (
                PathBuf::from(DEFAULT_PIPELINE_NAME),
                DEFAULT_PIPELINE.to_owned(),
            ),
        };
        Self::parse(&source, &text, overrides)
    }

    /// Parses and validates pipeline text read from `source`.
    pub fn parse(source: &Path, text: &str, overrides: &[String]) -> Result<Self, ConfigError> {
        let cfg: PipelineConfig = parse_config(source, text, overrides)?;
        let invalid = |key: &str, message: String| ConfigError::Invalid {
            file: source.to_owned(),
            key: key.to_owned(),
            message,
        };
        let p = &cfg.run.ipc_prefix;
        let body = p.strip_suffix('_').unwrap_or("");
        if body.is_empty()
            || p.len() > 24
            || !body
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
        {
            return Err(invalid(
                "run.ipc_prefix",
                format!("{p:?}: must be 1-23 of [a-z0-9] followed by `_`"),
            ));
        }
        if cfg.run.heartbeat_timeout_ms < 200 {
            return Err(invalid(
                "run.heartbeat_timeout_ms",
                "must be at least 200 (two heartbeat periods)".into(),
            ));
        }
        if cfg.run.max_duration_s.is_nan() || cfg.run.max_duration_s < 0.0 {
            return Err(invalid("run.max_duration_s", "must be ≥ 0".into()));
        }
        for (name, spec) in &cfg.services {
            if name.is_empty() || name.len() > 32 || name.contains(['/', ' ', '.']) {
                return Err(invalid(
                    &format!("services.{name}"),
                    "a service name is 1-32 characters without '/', '.' or spaces".into(),
                ));
            }
            for dep in &spec.after {
                if !cfg.services.contains_key(dep) {
                    return Err(invalid(
                        &format!("services.{name}.after"),
                        format!("unknown service {dep:?}"),
                    ));
                }
            }
            if let Some(key) = non_bare_key(&spec.settings) {
                return Err(invalid(
                    &format!("services.{name}.settings"),
                    format!(
                        "key {key:?}: settings keys are bare (letters, digits, `_`, `-`): they \
                         reach the service as `dotted.key=value` overrides"
                    ),
                ));
            }
            if spec.restart.window_s.is_nan() || spec.restart.window_s <= 0.0 {
                return Err(invalid(
                    &format!("services.{name}.restart.window_s"),
                    "must be > 0".into(),
                ));
            }
        }
        let order = start_order(&cfg.services)
            .map_err(|cycle| invalid("services", format!("dependency cycle through {cycle:?}")))?;
        let base = source.parent().unwrap_or(Path::new("."));
        let services = order
            .into_iter()
            .map(|name| {
                let mut spec = cfg.services[&name].clone();
                if let Some(c) = &spec.config
                    && c.is_relative()
                {
                    spec.config = Some(base.join(c));
                }
                (name, spec)
            })
            .collect();
        Ok(Self {
            source: source.to_owned(),
            run: cfg.run,
            services,
        })
    }

    /// The run's iceoryx2 namespace.
    pub fn env(&self) -> RunEnv {
        let mut env = RunEnv::with_prefix(&self.run.ipc_prefix);
        if !self.run.ipc_root.is_empty() {
            env.root = PathBuf::from(&self.run.ipc_root);
        }
        env.clock = self.run.clock;
        env
    }
}

/// The first key of `t`, at any depth, that is not a bare TOML key (`"a.b"`, `"x=y"`, `""`).
fn non_bare_key(t: &Table) -> Option<String> {
    t.iter().find_map(|(k, v)| {
        let bare = !k.is_empty()
            && k.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        match v {
            _ if !bare => Some(k.clone()),
            Value::Table(inner) => non_bare_key(inner).map(|i| format!("{k}.{i}")),
            _ => None,
        }
    })
}

/// Topological order (dependencies first, ties by name); `Err(name)` names a service on a cycle.
fn start_order(services: &BTreeMap<String, ServiceSpec>) -> Result<Vec<String>, String> {
    let mut done: BTreeSet<&str> = BTreeSet::new();
    let mut order = Vec::new();
    while order.len() < services.len() {
        let next = services.iter().find(|(n, s)| {
            !done.contains(n.as_str()) && s.after.iter().all(|d| done.contains(d.as_str()))
        });
        match next {
            Some((n, _)) => {
                done.insert(n);
                order.push(n.clone());
            }
            None => {
                let stuck = services
                    .keys()
                    .find(|n| !done.contains(n.as_str()))
                    .cloned();
                return Err(stuck.unwrap_or_default());
            }
        }
    }
    Ok(order)
}

/// Flattens inline settings into `dotted.key=value` overrides for the service process.
pub fn settings_overrides(settings: &Table) -> Vec<String> {
    fn walk(prefix: &str, t: &Table, out: &mut Vec<String>) {
        for (k, v) in t {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                // An empty table is a value too (`prior = {}`): dropping it would change the config.
                Value::Table(inner) if inner.is_empty() => out.push(format!("{key}={{}}")),
                Value::Table(inner) => walk(&key, inner, out),
                other => out.push(format!("{key}={other}")),
            }
        }
    }
    let mut out = Vec::new();
    walk("", settings, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: &str = r#"
[run]
ipc_prefix = "t1_"
[services.b]
role = "fixture.listener"
after = ["a"]
settings = { topic = "x", nested = { n = 3 } }
[services.a]
role = "fixture.talker"
restart = { policy = "always", backoff_ms = 50 }
"#;

    #[test]
    fn services_start_after_their_dependencies() {
        let p = Pipeline::parse(Path::new("p.toml"), P, &[]).unwrap();
        let names: Vec<_> = p.services.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        assert_eq!(p.services[0].1.restart.policy, RestartPolicy::Always);
        let mut ov = settings_overrides(&p.services[1].1.settings);
        ov.sort();
        assert_eq!(ov, ["nested.n=3", "topic=\"x\""]);
    }

    #[test]
    fn overrides_reach_nested_service_keys() {
        let p = Pipeline::parse(
            Path::new("p.toml"),
            P,
            &[
                "services.a.restart.policy=never".into(),
                "run.max_duration_s=2.5".into(),
            ],
        )
        .unwrap();
        assert_eq!(p.services[0].1.restart.policy, RestartPolicy::Never);
        assert_eq!(p.run.max_duration_s, 2.5);
    }

    #[test]
    fn an_unknown_key_fails_naming_file_and_key() {
        let err =
            Pipeline::parse(Path::new("bad.toml"), "[run]\nheartbeat_ms = 5\n", &[]).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("bad.toml") && msg.contains("heartbeat_ms"),
            "{msg}"
        );
        let err = Pipeline::parse(
            Path::new("bad.toml"),
            "[services.a]\nrole = \"x\"\nrestart = { policy = \"sometimes\" }\n",
            &[],
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("services.a.restart.policy"),
            "{err}"
        );
    }

    #[test]
    fn cycles_unknown_dependencies_and_bad_prefixes_are_refused() {
        let cyc =
            "[services.a]\nrole=\"r\"\nafter=[\"b\"]\n[services.b]\nrole=\"r\"\nafter=[\"a\"]\n";
        assert!(
            Pipeline::parse(Path::new("c.toml"), cyc, &[])
                .unwrap_err()
                .to_string()
                .contains("cycle")
        );
        let unk = "[services.a]\nrole=\"r\"\nafter=[\"zz\"]\n";
        assert!(
            Pipeline::parse(Path::new("u.toml"), unk, &[])
                .unwrap_err()
                .to_string()
                .contains("zz")
        );
        let pre = "[run]\nipc_prefix = \"Bad-Prefix\"\n";
        let e = Pipeline::parse(Path::new("p.toml"), pre, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("run.ipc_prefix"), "{e}");
    }

    #[test]
    fn the_embedded_default_pipeline_is_valid() {
        let p = Pipeline::load(None, &[]).unwrap();
        assert!(!p.services.is_empty());
    }

    #[test]
    fn backoff_doubles_up_to_its_bound() {
        let r = RestartConfig {
            backoff_ms: 100,
            backoff_max_ms: 350,
            ..RestartConfig::default()
        };
        assert_eq!(r.backoff(0), Duration::from_millis(100));
        assert_eq!(r.backoff(1), Duration::from_millis(200));
        assert_eq!(r.backoff(2), Duration::from_millis(350));
        assert_eq!(r.backoff(60), Duration::from_millis(350));
    }
}
