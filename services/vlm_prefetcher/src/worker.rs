//! Worker threads: one per query kind, each owning its backend, so a slow answer of one kind
//! never delays another and the service loop never blocks. A worker takes a [`Query`], calls the
//! backend, parses and validates the text, and sends a [`Done`] back.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::backend::{Backend, BackendError, RawAnswer};
use crate::latency::RunClock;
use crate::parse::{Decision, ParseError, parse};
use crate::query::{Kind, Query};

/// The outcome of one query.
#[derive(Debug, Clone)]
pub struct Done {
    pub kind: Kind,
    pub request_id: u64,
    pub fingerprint: u64,
    /// What the backend returned.
    pub raw: Result<RawAnswer, BackendError>,
    /// The checked answer, when the backend returned text.
    pub decision: Option<Result<Decision, ParseError>>,
    /// Run-clock time of the call, ms.
    pub run_ms: f64,
    pub backend: String,
}

/// Why a query could not be handed to a worker.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum WorkerError {
    /// The worker of this kind has exited (it panicked or was stopped).
    #[error("the {0} worker is gone")]
    Gone(&'static str),
}

/// The worker threads of one service.
pub struct Workers {
    jobs: Vec<Sender<Query>>,
    results: Receiver<Done>,
    handles: Vec<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
}

impl Workers {
    /// Starts one worker per kind; `make` builds each kind's backend.
    pub fn start(
        mut make: impl FnMut(Kind) -> Box<dyn Backend>,
        clock: RunClock,
        stop: Arc<AtomicBool>,
    ) -> std::io::Result<Self> {
        let (done_tx, results) = mpsc::channel();
        let mut jobs = Vec::new();
        let mut handles = Vec::new();
        for kind in Kind::ALL {
            let (tx, rx) = mpsc::channel::<Query>();
            let mut backend = make(kind);
            let done_tx = done_tx.clone();
            let clock = clock.clone();
            let stop = stop.clone();
            let h = std::thread::Builder::new()
                .name(format!("vlm-{}", kind.name()))
                .spawn(move || {
                    while let Ok(q) = rx.recv() {
                        if stop.load(Ordering::Acquire) {
                            break;
                        }
                        let done = run_one(backend.as_mut(), &q, &clock);
                        if done_tx.send(done).is_err() {
                            break;
                        }
                    }
                })?;
            jobs.push(tx);
            handles.push(h);
        }
        Ok(Self {
            jobs,
            results,
            handles,
            stop,
        })
    }

    /// Hands `q` to its kind's worker.
    pub fn submit(&self, q: Query) -> Result<(), WorkerError> {
        let kind = q.kind;
        self.jobs[kind.index()]
            .send(q)
            .map_err(|_| WorkerError::Gone(kind.name()))
    }

    /// Results finished since the last call.
    pub fn finished(&self) -> Vec<Done> {
        let mut out = Vec::new();
        while let Ok(d) = self.results.try_recv() {
            out.push(d);
        }
        out
    }

    /// Waits up to `timeout` for the next result (tests and benches).
    pub fn wait(&self, timeout: Duration) -> Option<Done> {
        self.results.recv_timeout(timeout).ok()
    }

    /// Stops the workers; waits up to `grace` for them, then leaves a worker still blocked in a
    /// backend call to end with the process.
    pub fn shutdown(self, grace: Duration) {
        self.stop.store(true, Ordering::Release);
        drop(self.jobs);
        let until = Instant::now() + grace;
        for h in self.handles {
            while !h.is_finished() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(2));
            }
            if h.is_finished() {
                let _ = h.join();
            }
        }
    }
}

/// Runs one query on `backend` (what a worker does), timing it on `clock`.
pub fn run_one(backend: &mut dyn Backend, q: &Query, clock: &RunClock) -> Done {
    let t0 = clock.now_ns();
    let raw = match seeker_runtime::faults::vlm() {
        None => backend.answer(q),
        Some((mode, value)) => injected(backend, q, mode, value),
    };
    let run_ms = clock.now_ns().saturating_sub(t0) as f64 / 1e6;
    let decision = raw
        .as_ref()
        .ok()
        .map(|a| parse(q.kind, &a.text, &q.options));
    Done {
        kind: q.kind,
        request_id: q.request.request_id,
        fingerprint: q.request.fingerprint(),
        raw,
        decision,
        run_ms,
        backend: backend.name(),
    }
}

/// A backend call under an injected VLM fault (`sys/fault`): the failure a real server shows,
/// fed through the same parsing and fallbacks as a real one.
fn injected(
    backend: &mut dyn Backend,
    q: &Query,
    mode: u32,
    value: f64,
) -> Result<RawAnswer, BackendError> {
    use ipc_types::vlm_fault;
    match mode {
        vlm_fault::TIMEOUT => {
            // Hold the worker as a hung server would, up to the request's deadline.
            let ms = u64::from(q.request.deadline_ms).clamp(1, 5_000);
            std::thread::sleep(Duration::from_millis(ms));
            Err(BackendError::Timeout(ms))
        }
        vlm_fault::HTTP_500 => Err(BackendError::Http(500)),
        vlm_fault::GARBAGE => Ok(RawAnswer {
            text: "}}{{ as an AI I cannot ]] \\u0000 lorem ipsum 0x7f".into(),
            ..RawAnswer::default()
        }),
        vlm_fault::SLOW => {
            // `value` times the backend's own time; an instant backend counts as 200 ms, the
            // low end of a real model's latency, so that the slow-down is felt.
            let t = Instant::now();
            let raw = backend.answer(q);
            let took = t.elapsed().max(Duration::from_millis(200));
            std::thread::sleep(took.mul_f64((value - 1.0).max(0.0)));
            raw
        }
        _ => backend.answer(q),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prompt::Prompt;
    use crate::query::{Options, Request};
    use crate::scene::Scene;

    /// Answers after `delay`, with a fixed text.
    struct Fixed {
        text: &'static str,
        delay: Duration,
    }

    impl Backend for Fixed {
        fn name(&self) -> String {
            "fixed".into()
        }
        fn answer(&mut self, _q: &Query) -> Result<RawAnswer, BackendError> {
            std::thread::sleep(self.delay);
            Ok(RawAnswer {
                text: self.text.into(),
                ..RawAnswer::default()
            })
        }
    }

    fn query(kind: Kind, id: u64) -> Query {
        Query {
            kind,
            request: Request {
                request_id: id,
                kind_wire: kind.wire(),
                ..Request::default()
            },
            scene: Arc::new(Scene::default()),
            options: Options {
                candidate_ids: vec![0, 1],
                ..Options::default()
            },
            prompt: Prompt::default(),
            max_time_s: 0.0,
        }
    }

    #[test]
    fn a_slow_kind_does_not_hold_up_another() {
        let stop = Arc::new(AtomicBool::new(false));
        let w = Workers::start(
            |k| {
                Box::new(Fixed {
                    text: if k == Kind::NextRoom { "{}" } else { "<id_1>" },
                    delay: if k == Kind::NextRoom {
                        Duration::from_millis(400)
                    } else {
                        Duration::ZERO
                    },
                })
            },
            RunClock::Wall,
            stop,
        )
        .unwrap();
        w.submit(query(Kind::NextRoom, 1)).unwrap();
        w.submit(query(Kind::SelectCandidate, 2)).unwrap();
        let first = w.wait(Duration::from_secs(5)).unwrap();
        assert_eq!(first.request_id, 2);
        assert_eq!(first.decision.unwrap().unwrap().choice, 1);
        let second = w.wait(Duration::from_secs(5)).unwrap();
        assert_eq!(second.request_id, 1);
        assert!(matches!(
            second.decision,
            Some(Err(ParseError::Field("final_answer")))
        ));
        assert!(second.run_ms >= 350.0, "{}", second.run_ms);
        let started = Instant::now();
        w.shutdown(Duration::from_millis(200));
        assert!(started.elapsed() < Duration::from_secs(1));
    }
}
