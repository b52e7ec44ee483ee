//! candidate_ranker: decides where the robot goes next. It builds the candidate set (frontiers
//! and target hypotheses with agent-centric geometry, IntentNav §5.2.1), chooses with one of five
//! policies — nearest or random frontier, IntentNav candidate selection (§5.2.3), SysNav room-level
//! navigation with in-room coverage (§4.2.2, §B.4), STRIVE room selection with penalized distance
//! (§3.3.2) — asks the VLM where a policy wants it and falls back to geometry when the answer is
//! late, refused or never comes, and takes target hypotheses through the detection buffer,
//! localisation and two verifications before it commits the stop (§C.4, §A.9–A.10).
//!
//! Everything but [`service`] is pure: plain values in, messages out, tested alone.
//!
//! # Layout
//! - [`geometry`]: planar poses, eq. 5.4 geometry, eq. 3.1 penalized distance.
//! - [`grid`]: the navigation window of `map/bev` and the path-distance field.
//! - [`scene`]: rooms, viewpoints and objects decoded from `graph/scene`.
//! - [`candidates`]: the ≤ 32 candidates of one decision.
//! - [`coverage`]: SysNav in-room coverage: ray-cast gains, stochastic selection, TSP.
//! - [`policy`]: the [`policy::Policy`] trait and the five policies.
//! - [`targets`]: detection buffer, localisation, retreat, persistence, verification stages.
//! - [`ranker`]: the decision cycle: triggers, VLM bookkeeping, target handling.
//! - [`stats`]: per-run counters and the `ranker.json` summary.
//! - [`config`]: the typed config.
//! - [`service`]: the process adapter ([`main`]) and its topics.

pub mod candidates;
pub mod config;
pub mod coverage;
pub mod geometry;
pub mod grid;
pub mod policy;
pub mod ranker;
pub mod scene;
pub mod service;
pub mod stats;
pub mod targets;

pub use config::{Config, PolicyKind};
pub use ranker::{Out, Ranker, RankerParams};
pub use service::main;
