//! vlm_prefetcher: owns every VLM query of the navigation stack (SysNav §B.4, IntentNav §5.3.4).
//!
//! Requesters (the candidate ranker) name *what* to decide on `vlm/request`; this service builds the
//! prompt from the latest scene graph, BEV crop and camera frames, asks a backend on a worker thread
//! (one per query kind, so the service loop never blocks), checks the answer strictly, and publishes
//! it on `vlm/answer`. Prefetched answers are held until committed or discarded (§B.4).
//!
//! Everything but [`service`] and [`worker`] is pure and unit-tested alone.
//!
//! # Layout
//! - [`query`]: query kinds, the request as plain values, the options an answer may choose from.
//! - [`scene`]: the `graph/scene` element list decoded into rooms, viewpoints, objects and edges,
//!   and its STRIVE JSON form (Figure A.1).
//! - [`images`]: a bounded ring of recent camera frames by sequence number (birth views) and PNG
//!   data URIs.
//! - [`prompt`]: the prompt of every kind, after the thesis templates (§A.7, SysNav C_rq/C_es,
//!   §A.9–A.10, §C.6, §D.2.2).
//! - [`parse`]: strict parsers and validators of model answers, per kind.
//! - [`text_match`]: open-vocabulary matching of target names to the statistics' categories.
//! - `minilm` (feature `minilm`): all-MiniLM-L6-v2 sentence embeddings for that matching.
//! - [`backend`]: the [`backend::Backend`] trait and the `prior`, `openai` and `replay` backends.
//! - [`latency`]: latency models of the embedded backend (none, IntentNav, SysNav).
//! - [`scheduler`]: one query per kind in flight, prefetch hold / commit / discard, deadlines,
//!   stale answers.
//! - [`accounting`]: per-kind calls, latency percentiles, tokens, prefetch hits, fallbacks.
//! - [`answer_log`]: the JSON-lines answer log the replay backend reads.
//! - [`worker`]: the worker threads that run the blocking backends.
//! - [`fake_server`]: a local OpenAI-compatible server with chosen faults, for tests and benches.
//! - [`service`]: the process adapter ([`main`]), its config and topics.

pub mod accounting;
pub mod answer_log;
pub mod backend;
pub mod cache;
pub mod fake_server;
pub mod images;
pub mod latency;
#[cfg(feature = "minilm")]
pub mod minilm;
pub mod parse;
pub mod prompt;
pub mod query;
pub mod scene;
pub mod scheduler;
pub mod service;
pub mod text_match;
pub mod worker;

pub use service::main;
