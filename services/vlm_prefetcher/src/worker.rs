//! Worker threads: one per query kind, each owning its backend, so a slow answer of one kind
//! never delays another and the service loop never blocks. A worker takes a [`Query`], calls the
//! backend, parses and validates the text, and sends a [`Done`] back.

use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::backend::{Backend, BackendError, RawAnswer};
use crate::cache::{self, AnswerCache};
use crate::latency::{DUE_UNKNOWN, RunClock};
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
    /// Served from the answer cache, no backend call.
    pub cached: bool,
}

/// Why a query could not be handed to a worker.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum WorkerError {
    /// The worker of this kind has exited (it panicked or was stopped).
    #[error("the {0} worker is gone")]
    Gone(&'static str),
}

/// What a worker shows the service of its progress (for lock-step settling).
#[derive(Debug)]
struct Progress {
    /// Queries handed over and not yet answered.
    in_flight: AtomicU32,
    /// Run-clock instant the running query's answer is due, once its backend sleeps in run time
    /// ([`crate::latency::set_due_slot`]); [`DUE_UNKNOWN`] otherwise.
    due_ns: Arc<AtomicU64>,
}

/// The worker threads of one service.
pub struct Workers {
    jobs: Vec<Sender<Query>>,
    results: Receiver<Done>,
    handles: Vec<JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    progress: Vec<Arc<Progress>>,
}

impl Workers {
    /// Starts one worker per kind; `make` builds each kind's backend. The workers share `cache`.
    pub fn start(
        mut make: impl FnMut(Kind) -> Box<dyn Backend>,
        clock: RunClock,
        stop: Arc<AtomicBool>,
        cache: Arc<Mutex<AnswerCache>>,
    ) -> std::io::Result<Self> {
        let (done_tx, results) = mpsc::channel();
        let mut jobs = Vec::new();
        let mut handles = Vec::new();
        let mut progress = Vec::new();
        for kind in Kind::ALL {
            let (tx, rx) = mpsc::channel::<Query>();
            let mut backend = make(kind);
            let done_tx = done_tx.clone();
            let clock = clock.clone();
            let stop = stop.clone();
            let cache = cache.clone();
            let p = Arc::new(Progress {
                in_flight: AtomicU32::new(0),
                due_ns: Arc::new(AtomicU64::new(DUE_UNKNOWN)),
            });
            let mine = p.clone();
            let h = std::thread::Builder::new()
                .name(format!("vlm-{}", kind.name()))
                .spawn(move || {
                    crate::latency::set_due_slot(mine.due_ns.clone());
                    while let Ok(q) = rx.recv() {
                        if stop.load(Ordering::Acquire) {
                            break;
                        }
                        let done = run_cached(backend.as_mut(), &q, &clock, &cache);
                        let sent = done_tx.send(done);
                        // The result is in the channel before the count drops, so whoever sees
                        // the count fall finds the result.
                        mine.due_ns.store(DUE_UNKNOWN, Ordering::Release);
                        mine.in_flight.fetch_sub(1, Ordering::AcqRel);
                        if sent.is_err() {
                            break;
                        }
                    }
                })?;
            jobs.push(tx);
            handles.push(h);
            progress.push(p);
        }
        Ok(Self {
            jobs,
            results,
            handles,
            stop,
            progress,
        })
    }

    /// Hands `q` to its kind's worker.
    pub fn submit(&self, q: Query) -> Result<(), WorkerError> {
        let kind = q.kind;
        let p = &self.progress[kind.index()];
        p.in_flight.fetch_add(1, Ordering::AcqRel);
        self.jobs[kind.index()].send(q).map_err(|_| {
            p.in_flight.fetch_sub(1, Ordering::AcqRel);
            WorkerError::Gone(kind.name())
        })
    }

    /// Lock-step settling: waits until every worker is idle or sleeping towards an instant after
    /// `now_ns` (run clock), at most `cap` of wall time. Then [`Workers::finished`] holds exactly
    /// the answers due by `now_ns`, whatever the threads' scheduling — so a replay publishes each
    /// answer at the same tick every time. Returns false when `cap` ran out (an answer that takes
    /// wall time, such as an HTTP call, longer than that).
    pub fn settle(&self, now_ns: u64, cap: Duration) -> bool {
        let until = Instant::now() + cap;
        for p in &self.progress {
            loop {
                if p.in_flight.load(Ordering::Acquire) == 0 {
                    break;
                }
                let due = p.due_ns.load(Ordering::Acquire);
                if due != DUE_UNKNOWN && due > now_ns {
                    break;
                }
                if Instant::now() >= until {
                    return false;
                }
                std::thread::sleep(Duration::from_micros(100));
            }
        }
        true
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

/// Answers `q` from `cache` when it holds the answer, else runs it on `backend` and keeps a
/// checked answer. While a VLM fault is injected the cache is bypassed, so that the fault reaches
/// every query.
pub fn run_cached(
    backend: &mut dyn Backend,
    q: &Query,
    clock: &RunClock,
    cache: &Mutex<AnswerCache>,
) -> Done {
    let faulted = seeker_runtime::faults::vlm().is_some();
    let name = backend.name();
    let key = cache::key(q, &name, backend.reads_prompt());
    // A poisoned lock (a worker panicked holding it) leaves the cache out, not the query.
    if !faulted {
        let hit = cache
            .lock()
            .ok()
            .and_then(|mut c| c.get(key, clock.now_ns()));
        if let Some(raw) = hit {
            let decision = parse(q.kind, &raw.text, &q.options);
            // Checked again against this query's options; a kept answer that no longer fits
            // (it cannot, with the same key, but the file may be old) goes to the backend.
            if decision.is_ok() {
                return Done {
                    kind: q.kind,
                    request_id: q.request.request_id,
                    fingerprint: q.request.fingerprint(),
                    raw: Ok(raw),
                    decision: Some(decision),
                    run_ms: 0.0,
                    backend: name,
                    cached: true,
                };
            }
        }
    }
    let done = run_one(backend, q, clock);
    if !faulted
        && let (Ok(raw), Some(Ok(_))) = (&done.raw, &done.decision)
        && let Ok(mut c) = cache.lock()
    {
        c.put(key, raw, clock.now_ns());
    }
    done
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
        cached: false,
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
            Arc::new(Mutex::new(AnswerCache::default())),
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

    /// Sleeps `run_ms` of run time (publishing when it is due), then answers `<id_1>`.
    struct RunTimed {
        clock: RunClock,
        run_ms: f64,
    }

    impl Backend for RunTimed {
        fn name(&self) -> String {
            "run-timed".into()
        }
        fn answer(&mut self, _q: &Query) -> Result<RawAnswer, BackendError> {
            self.clock.sleep_ms(
                self.run_ms,
                &AtomicBool::new(false),
                Duration::from_secs(10),
            );
            Ok(RawAnswer {
                text: "<id_1>".into(),
                ..RawAnswer::default()
            })
        }
    }

    #[test]
    fn settling_waits_for_answers_due_by_now_and_not_for_those_due_later() {
        let t = Arc::new(AtomicU64::new(1_000));
        let clock = RunClock::Shared(t.clone());
        let c = clock.clone();
        let w = Workers::start(
            move |k| -> Box<dyn Backend> {
                match k {
                    // Due 500 ms of run time after it is asked.
                    Kind::NextRoom => Box::new(RunTimed {
                        clock: c.clone(),
                        run_ms: 500.0,
                    }),
                    // No run-time latency, wall time only: due at once.
                    _ => Box::new(Fixed {
                        text: "<id_1>",
                        delay: Duration::from_millis(if k == Kind::VerifyTarget {
                            400
                        } else {
                            30
                        }),
                    }),
                }
            },
            clock.clone(),
            Arc::new(AtomicBool::new(false)),
            Arc::new(Mutex::new(AnswerCache::default())),
        )
        .unwrap();
        let cap = Duration::from_secs(5);
        w.submit(query(Kind::NextRoom, 1)).unwrap();
        w.submit(query(Kind::SelectCandidate, 2)).unwrap();
        assert!(w.settle(1_000, cap));
        // However the threads ran: the wall-time answer is in, the run-time one is not.
        let ids: Vec<u64> = w.finished().iter().map(|d| d.request_id).collect();
        assert_eq!(ids, [2]);
        // 499 ms later it is still not due; at 500 ms it is, and settling waits for it.
        clock.observe(1_000 + 499_000_000);
        assert!(w.settle(1_000 + 499_000_000, cap));
        assert!(w.finished().is_empty());
        clock.observe(1_000 + 500_000_000);
        assert!(w.settle(1_000 + 500_000_000, cap));
        let ids: Vec<u64> = w.finished().iter().map(|d| d.request_id).collect();
        assert_eq!(ids, [1]);
        // An answer taking longer than the cap is given up on, not waited for.
        w.submit(query(Kind::VerifyTarget, 3)).unwrap();
        assert!(!w.settle(t.load(Ordering::Acquire), Duration::from_millis(5)));
        assert!(w.settle(t.load(Ordering::Acquire), cap));
        assert_eq!(w.finished().len(), 1);
        w.shutdown(Duration::from_millis(200));
    }

    /// Counts its calls; answers `text`.
    struct Counting {
        text: &'static str,
        calls: usize,
    }

    impl Backend for Counting {
        fn name(&self) -> String {
            "counting".into()
        }
        fn answer(&mut self, _q: &Query) -> Result<RawAnswer, BackendError> {
            self.calls += 1;
            Ok(RawAnswer {
                text: self.text.into(),
                ..RawAnswer::default()
            })
        }
    }

    #[test]
    fn a_repeated_query_is_answered_from_the_cache_and_garbage_is_never_kept() {
        let cache = Mutex::new(AnswerCache::default());
        let mut b = Counting {
            text: "<id_1>",
            calls: 0,
        };
        let q = query(Kind::SelectCandidate, 1);
        let first = run_cached(&mut b, &q, &RunClock::Wall, &cache);
        assert!(!first.cached);
        let again = run_cached(
            &mut b,
            &query(Kind::SelectCandidate, 2),
            &RunClock::Wall,
            &cache,
        );
        assert!(again.cached);
        assert_eq!(again.request_id, 2);
        assert_eq!(again.decision.unwrap().unwrap().choice, 1);
        assert_eq!(b.calls, 1);
        // The scene moved on: a backend reasoning on the scene is asked again.
        let mut newer = query(Kind::SelectCandidate, 3);
        newer.scene = Arc::new(Scene {
            revision: 7,
            ..Scene::default()
        });
        assert!(!run_cached(&mut b, &newer, &RunClock::Wall, &cache).cached);
        assert_eq!(b.calls, 2);

        let mut bad = Counting {
            text: "no id here",
            calls: 0,
        };
        let mut q = query(Kind::SelectCandidate, 4);
        q.scene = Arc::new(Scene {
            revision: 9,
            ..Scene::default()
        });
        for _ in 0..2 {
            let d = run_cached(&mut bad, &q, &RunClock::Wall, &cache);
            assert!(!d.cached);
            assert!(matches!(d.decision, Some(Err(_))));
        }
        assert_eq!(bad.calls, 2);
        assert_eq!(cache.lock().unwrap().counters.hits, 1);
    }
}
