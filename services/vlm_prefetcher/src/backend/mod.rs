//! Backends answer a [`Query`] with the model's raw text; the service parses and validates it
//! ([`crate::parse`]) whatever the backend, so the embedded reasoner, a remote model and a replay
//! go through the same checks.
//!
//! Backends block: each runs on a worker thread of its own kind ([`crate::worker`]).

pub mod openai;
pub mod prior;
pub mod replay;

use crate::query::Query;

/// What a backend returned.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RawAnswer {
    /// The model's text, parsed by [`crate::parse::parse`].
    pub text: String,
    pub prompt_tokens: u32,
    pub completion_tokens: u32,
}

/// Why a backend gave no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BackendError {
    /// The backend cannot answer this kind.
    #[error("{backend} cannot answer {kind} queries")]
    Unsupported {
        backend: &'static str,
        kind: &'static str,
    },
    /// No answer within the backend's timeout.
    #[error("no answer within {0} ms")]
    Timeout(u64),
    /// The server answered with an HTTP error status.
    #[error("HTTP status {0}")]
    Http(u16),
    /// The server could not be reached.
    #[error("cannot connect: {0}")]
    Connect(String),
    /// The response body is not the expected JSON (truncated, garbage, no message content).
    #[error("malformed response: {0}")]
    BadResponse(String),
    /// The replay log has no answer left for this query.
    #[error("replay log has no answer left for {0} queries")]
    ReplayExhausted(&'static str),
    /// The recorded answer was itself a failure (replayed as such).
    #[error("recorded failure: {0}")]
    Recorded(String),
    /// The backend was asked to stop.
    #[error("stopped")]
    Stopped,
}

/// A VLM backend. `answer` may block (network, simulated latency); it is never called on the
/// service's loop thread.
pub trait Backend: Send {
    /// Name in answers and summaries (`"prior"`, `"openai:<model>"`, `"replay"`).
    fn name(&self) -> String;
    /// True when prompts should carry images (PNG data URIs).
    fn wants_images(&self) -> bool {
        false
    }
    /// True when the answer depends on the prompt alone (a model behind an API); false for
    /// backends that reason on the decoded scene, so the answer cache keys on its revision too.
    fn reads_prompt(&self) -> bool {
        false
    }
    /// Answers one query.
    fn answer(&mut self, query: &Query) -> Result<RawAnswer, BackendError>;
}
