//! The OpenAI-compatible backend: `POST <base_url>/chat/completions` to any server speaking that
//! API (vLLM, llama.cpp, SGLang, Ollama, hosted services). `https://` URLs need the `tls`
//! feature (rustls with the ring provider; Mozilla's roots, or only those of `ca_file`).
//!
//! The API key is read once from the environment variable the config names; it only ever goes
//! into the `Authorization` header, never into logs, answers, the answer log or the summary.
//! Images go as PNG data URIs; where the answer has a fixed shape the request asks for structured
//! output (`response_format` with a JSON schema; candidate ids as an enum of the offered ids).
//! Every call has a timeout; 5xx, 429, timeouts and connection failures are retried within a
//! retry budget; token usage is read from `usage`.

use std::time::{Duration, Instant};

use serde::Deserialize;
use serde_json::{Value, json};
use tracing::{debug, warn};

use super::{Backend, BackendError, RawAnswer};
use crate::query::{Kind, Query};

/// Settings of the OpenAI-compatible backend (`[settings.openai]`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenAiConfig {
    /// Server base URL, up to and including the API version (`http://127.0.0.1:8000/v1`).
    pub base_url: String,
    pub model: String,
    /// Environment variable holding the API key; empty or unset sends no key.
    pub api_key_env: String,
    /// Timeout of one HTTP call.
    pub timeout_ms: u64,
    /// Further attempts after a retryable failure.
    pub retries: u32,
    /// Wait before a retry.
    pub retry_backoff_ms: u64,
    pub max_tokens: u32,
    pub temperature: f32,
    /// Ask for `response_format` JSON schemas (switch off for servers that refuse them).
    pub structured_output: bool,
    /// Send images (BEV crop, birth views, camera frames).
    pub images: bool,
    /// Largest response body read, bytes.
    pub max_body_bytes: u64,
    /// PEM file of the root certificates to trust instead of Mozilla's (a private CA of an
    /// on-premises server); empty: Mozilla's roots. `tls` feature only.
    pub ca_file: String,
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        Self {
            base_url: "http://127.0.0.1:8000/v1".into(),
            model: "qwen2.5-vl-7b-instruct".into(),
            api_key_env: "OPENAI_API_KEY".into(),
            timeout_ms: 10_000,
            retries: 1,
            retry_backoff_ms: 200,
            max_tokens: 512,
            temperature: 0.0,
            structured_output: true,
            images: true,
            max_body_bytes: 4 << 20,
            ca_file: String::new(),
        }
    }
}

/// A secret that prints as `***`.
#[derive(Clone, Default)]
struct Secret(Option<String>);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "***" } else { "none" })
    }
}

/// The backend of one worker.
#[derive(Debug)]
pub struct OpenAiBackend {
    cfg: OpenAiConfig,
    url: String,
    key: Secret,
    agent: ureq::Agent,
    /// Why the TLS settings could not be built (every call then fails with it).
    tls_error: Option<String>,
}

/// Checks that `cfg`'s URL scheme and CA file can be served by this build (at start, so a bad
/// setting stops the service instead of failing every call).
pub fn check_tls(cfg: &OpenAiConfig) -> Result<(), String> {
    tls::config(cfg).map(|_| ())
}

#[cfg(feature = "tls")]
mod tls {
    use std::sync::Arc;

    use ureq::tls::{Certificate, RootCerts, TlsConfig, TlsProvider, parse_pem};

    use super::OpenAiConfig;

    /// The agent's TLS settings: rustls over ring, the roots of `ca_file` or Mozilla's.
    pub fn config(cfg: &OpenAiConfig) -> Result<TlsConfig, String> {
        let roots = if cfg.ca_file.is_empty() {
            RootCerts::WebPki
        } else {
            let pem = std::fs::read(&cfg.ca_file)
                .map_err(|e| format!("openai.ca_file {}: {e}", cfg.ca_file))?;
            let certs: Vec<Certificate<'static>> = parse_pem(&pem)
                .filter_map(|item| match item {
                    Ok(ureq::tls::PemItem::Certificate(c)) => Some(Ok(c)),
                    Ok(_) => None,
                    Err(e) => Some(Err(e)),
                })
                .collect::<Result<_, _>>()
                .map_err(|e| format!("openai.ca_file {}: {e}", cfg.ca_file))?;
            if certs.is_empty() {
                return Err(format!(
                    "openai.ca_file {}: no certificate in it",
                    cfg.ca_file
                ));
            }
            RootCerts::new_with_certs(&certs)
        };
        // ring over aws-lc-rs although ring has no post-quantum key exchange (hence its
        // deprecation): aws-lc-rs needs cmake and minutes more to build on a robot's computer.
        #[allow(deprecated)]
        let provider = rustls::crypto::ring::default_provider();
        Ok(TlsConfig::builder()
            .provider(TlsProvider::Rustls)
            .unversioned_rustls_crypto_provider(Arc::new(provider))
            .root_certs(roots)
            .build())
    }
}

#[cfg(not(feature = "tls"))]
mod tls {
    use super::OpenAiConfig;

    /// Plain HTTP only: an `https://` URL or a CA file is refused, naming the feature.
    pub fn config(cfg: &OpenAiConfig) -> Result<(), String> {
        if !cfg.base_url.starts_with("http://") {
            return Err(format!(
                "openai.base_url {:?}: this build speaks plain http:// only (build with --features tls for https://)",
                cfg.base_url
            ));
        }
        if !cfg.ca_file.is_empty() {
            return Err("openai.ca_file needs a build with --features tls".into());
        }
        Ok(())
    }
}

impl OpenAiBackend {
    /// A backend; the key is read from `cfg.api_key_env` now.
    pub fn new(cfg: OpenAiConfig) -> Self {
        let key = (!cfg.api_key_env.is_empty())
            .then(|| std::env::var(&cfg.api_key_env).ok())
            .flatten()
            .filter(|k| !k.is_empty());
        let builder = ureq::Agent::config_builder()
            .timeout_global(Some(Duration::from_millis(cfg.timeout_ms.max(1))))
            .http_status_as_error(false)
            .max_redirects(0);
        let (builder, tls_error) = match tls::config(&cfg) {
            #[cfg(feature = "tls")]
            Ok(t) => (builder.tls_config(t), None),
            #[cfg(not(feature = "tls"))]
            Ok(()) => (builder, None),
            Err(e) => (builder, Some(e)),
        };
        Self {
            url: format!("{}/chat/completions", cfg.base_url.trim_end_matches('/')),
            key: Secret(key),
            agent: builder.build().into(),
            tls_error,
            cfg,
        }
    }

    /// The request body of `q`.
    pub fn body(&self, q: &Query) -> Value {
        let mut content = vec![json!({"type": "text", "text": q.prompt.user})];
        if self.cfg.images {
            for img in &q.prompt.images {
                content.push(json!({"type": "text", "text": format!("[{}]", img.caption)}));
                content.push(json!({"type": "image_url", "image_url": {"url": &*img.data_uri()}}));
            }
        }
        let mut body = json!({
            "model": self.cfg.model,
            "messages": [
                {"role": "system", "content": q.prompt.system},
                {"role": "user", "content": content},
            ],
            "max_tokens": self.cfg.max_tokens,
            "temperature": self.cfg.temperature,
        });
        if self.cfg.structured_output
            && let Some(schema) = &q.prompt.schema
        {
            body["response_format"] = json!({
                "type": "json_schema",
                "json_schema": {"name": q.kind.name(), "strict": true, "schema": schema},
            });
        }
        body
    }

    fn call_once(&self, body: &str) -> Result<RawAnswer, BackendError> {
        if let Some(e) = &self.tls_error {
            return Err(BackendError::Connect(e.clone()));
        }
        let mut req = self
            .agent
            .post(&self.url)
            .header("Content-Type", "application/json");
        if let Some(k) = &self.key.0 {
            req = req.header("Authorization", format!("Bearer {k}"));
        }
        let mut resp = req
            .send(body)
            .map_err(|e| map_error(e, self.cfg.timeout_ms))?;
        let status = resp.status().as_u16();
        let text = resp
            .body_mut()
            .with_config()
            .limit(self.cfg.max_body_bytes)
            .read_to_string()
            .map_err(|e| match map_error(e, self.cfg.timeout_ms) {
                BackendError::Timeout(t) => BackendError::Timeout(t),
                other => BackendError::BadResponse(format!("body: {other}")),
            })?;
        if status >= 400 {
            return Err(BackendError::Http(status));
        }
        parse_completion(&text)
    }
}

fn map_error(e: ureq::Error, timeout_ms: u64) -> BackendError {
    match e {
        ureq::Error::Timeout(_) => BackendError::Timeout(timeout_ms),
        ureq::Error::StatusCode(s) => BackendError::Http(s),
        ureq::Error::Io(io)
            if io.kind() == std::io::ErrorKind::TimedOut
                || io.kind() == std::io::ErrorKind::WouldBlock =>
        {
            BackendError::Timeout(timeout_ms)
        }
        ureq::Error::Io(io)
            if matches!(
                io.kind(),
                std::io::ErrorKind::ConnectionRefused
                    | std::io::ErrorKind::ConnectionReset
                    | std::io::ErrorKind::NotConnected
            ) =>
        {
            BackendError::Connect(io.kind().to_string())
        }
        ureq::Error::ConnectionFailed | ureq::Error::HostNotFound => {
            BackendError::Connect(e.to_string())
        }
        other => BackendError::BadResponse(other.to_string()),
    }
}

/// The message text and token usage of a chat-completions response body.
pub fn parse_completion(body: &str) -> Result<RawAnswer, BackendError> {
    let v: Value = serde_json::from_str(body)
        .map_err(|e| BackendError::BadResponse(format!("not JSON: {e}")))?;
    let msg = v
        .pointer("/choices/0/message")
        .ok_or_else(|| BackendError::BadResponse("no choices[0].message".into()))?;
    let text = match msg.get("content") {
        Some(Value::String(s)) => s.clone(),
        // Content parts: concatenate the text parts.
        Some(Value::Array(parts)) => parts
            .iter()
            .filter_map(|p| p.get("text").and_then(Value::as_str))
            .collect::<Vec<_>>()
            .join(""),
        _ => match msg.get("refusal").and_then(Value::as_str) {
            Some(r) => {
                return Err(BackendError::BadResponse(format!(
                    "refused: {}",
                    r.chars().take(80).collect::<String>()
                )));
            }
            None => return Err(BackendError::BadResponse("message has no content".into())),
        },
    };
    let tokens = |k: &str| {
        v.pointer(&format!("/usage/{k}"))
            .and_then(Value::as_u64)
            .unwrap_or(0)
            .min(u32::MAX as u64) as u32
    };
    Ok(RawAnswer {
        text,
        prompt_tokens: tokens("prompt_tokens"),
        completion_tokens: tokens("completion_tokens"),
    })
}

fn retryable(e: &BackendError) -> bool {
    match e {
        BackendError::Http(s) => *s == 429 || *s >= 500,
        BackendError::Timeout(_) | BackendError::Connect(_) => true,
        _ => false,
    }
}

impl Backend for OpenAiBackend {
    fn name(&self) -> String {
        format!("openai:{}", self.cfg.model)
    }

    fn wants_images(&self) -> bool {
        self.cfg.images
    }

    fn reads_prompt(&self) -> bool {
        true
    }

    fn answer(&mut self, q: &Query) -> Result<RawAnswer, BackendError> {
        if q.kind == Kind::PixelGoal && q.prompt.images.is_empty() {
            return Err(BackendError::BadResponse(
                "no camera frame to ask about".into(),
            ));
        }
        let body = self.body(q).to_string();
        let mut attempt = 0;
        loop {
            let started = Instant::now();
            match self.call_once(&body) {
                Ok(a) => {
                    debug!(
                        kind = q.kind.name(),
                        ms = started.elapsed().as_millis() as u64,
                        prompt_tokens = a.prompt_tokens,
                        "answer"
                    );
                    return Ok(a);
                }
                Err(e) if retryable(&e) && attempt < self.cfg.retries => {
                    attempt += 1;
                    warn!(kind = q.kind.name(), error = %e, attempt, "VLM call failed; retrying");
                    std::thread::sleep(Duration::from_millis(self.cfg.retry_backoff_ms));
                }
                Err(e) => return Err(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn completions_give_their_text_and_usage_and_malformed_bodies_are_errors() {
        let a = parse_completion(r#"{"choices":[{"message":{"role":"assistant","content":"<id_3>"}}],"usage":{"prompt_tokens":812,"completion_tokens":4}}"#).unwrap();
        assert_eq!(
            (a.text.as_str(), a.prompt_tokens, a.completion_tokens),
            ("<id_3>", 812, 4)
        );
        let parts = parse_completion(r#"{"choices":[{"message":{"content":[{"type":"text","text":"12, "},{"type":"text","text":"34"}]}}]}"#).unwrap();
        assert_eq!((parts.text.as_str(), parts.prompt_tokens), ("12, 34", 0));
        for body in [
            "",
            "<html>502</html>",
            "{\"choices\": []}",
            "{\"choices\":[{\"message\":{}}]}",
            "{\"choices\":[{\"message\":{\"content\":\"x\"}}",
            "{\"choices\":[{\"message\":{\"content\":null,\"refusal\":\"no\"}}]}",
        ] {
            assert!(
                matches!(parse_completion(body), Err(BackendError::BadResponse(_))),
                "{body:?}"
            );
        }
    }

    #[test]
    fn the_key_never_prints() {
        let s = Secret(Some("sk-very-secret".into()));
        assert_eq!(format!("{s:?}"), "***");
    }
}
