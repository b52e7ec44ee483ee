//! `seeker bench ipc`: one-way latency of a large payload between two real processes.
//!
//! The publisher (this process) writes the whole payload for every message — in place in shared
//! memory for the zero-copy modes, into a buffer written to the socket otherwise — stamps
//! `CLOCK_MONOTONIC` right before sending, and the receiving process (a child spawned from the same
//! binary) takes the time when the message is in hand: for zero-copy when the seeker runtime's
//! callback starts, for the socket when the last byte has been read. The receiver then checksums
//! every byte, so a lost or torn payload counts as lost. Three modes side by side in one run:
//! - `zero_copy`: iceoryx2 through the seeker runtime, the receiver asleep in its WaitSet;
//! - `low_latency`: the same with the runtime's low-latency wait (bounded spin before due);
//! - `iceoryx2_raw`: plain iceoryx2 without the seeker runtime, the baseline the runtime's own
//!   overhead is measured against;
//! - `socket`: a Unix domain stream socket (the copy every socket-based transport pays).

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use ipc_types::{MsgHeader, RawBytes};
use seeker_runtime::checksum::{sum64, uniform_sum64};
use seeker_runtime::clock::mono_now_ns;
use seeker_runtime::procstat::self_usage;
use seeker_runtime::{
    Executor, Qos, RunEnv, Runtime, RuntimeOptions, SlicePublisher, SliceSample, WaitMode,
};
use serde::{Deserialize, Serialize};

use crate::report::{BenchReport, BenchResult, Ratio};

/// Payload sizes: 640×480 RGB, one 1344² grid layer, two layers, 8 MiB.
pub const DEFAULT_SIZES: [usize; 4] = [640 * 480 * 3, 1344 * 1344, 2 * 1344 * 1344, 8 << 20];

/// Transport under test.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    ZeroCopy,
    LowLatency,
    Socket,
    /// Plain iceoryx2 (no seeker runtime): a subscriber blocked in `WaitSet::wait_and_process`.
    Iceoryx2Raw,
}

impl Mode {
    pub fn name(self) -> &'static str {
        match self {
            Mode::ZeroCopy => "zero_copy",
            Mode::LowLatency => "low_latency",
            Mode::Socket => "socket",
            Mode::Iceoryx2Raw => "iceoryx2_raw",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [
            Mode::ZeroCopy,
            Mode::LowLatency,
            Mode::Socket,
            Mode::Iceoryx2Raw,
        ]
        .into_iter()
        .find(|m| m.name() == s)
    }
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct Options {
    /// Binary that serves `__bench-peer` (the running `seeker`).
    pub exe: PathBuf,
    pub sizes: Vec<usize>,
    /// Measured messages per size and mode.
    pub count: usize,
    /// Time between messages.
    pub period: Duration,
    /// Unmeasured messages first (page faults, connection set-up).
    pub warmup: usize,
}

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    #[error("receiver process: {0}")]
    Peer(String),
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("transport: {0}")]
    Transport(String),
}

/// What the receiver reports back on its stdout (one JSON line).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct PeerResult {
    /// One-way latencies in nanoseconds, measured messages only.
    latencies_ns: Vec<u64>,
    lost: u64,
    cpu_ns: u64,
    wall_ns: u64,
}

/// Flag in [`MsgHeader::flags`] marking a measured (not warm-up) message.
const MEASURED: u32 = 1;

/// Runs every mode at every size and returns the report.
pub fn run(opts: &Options) -> Result<BenchReport, BenchError> {
    let prefix = format!("skb{}_", std::process::id());
    let env = RunEnv::with_prefix(&prefix);
    std::fs::create_dir_all(&env.root)?;
    let result = run_in(opts, &env);
    let _ = std::fs::remove_dir_all(&env.root);
    cleanup_shm(&prefix);
    result
}

fn cleanup_shm(prefix: &str) {
    if let Ok(rd) = std::fs::read_dir("/dev/shm") {
        for e in rd.filter_map(Result::ok) {
            if e.file_name()
                .to_str()
                .is_some_and(|f| f.starts_with(prefix))
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}

fn run_in(opts: &Options, env: &RunEnv) -> Result<BenchReport, BenchError> {
    let mut results = Vec::new();
    let mut ratios = Vec::new();
    for &size in &opts.sizes {
        let mut p50 = std::collections::HashMap::new();
        for mode in [
            Mode::ZeroCopy,
            Mode::LowLatency,
            Mode::Iceoryx2Raw,
            Mode::Socket,
        ] {
            let peer = match mode {
                Mode::Socket => run_socket(opts, env, size)?,
                _ => run_shm(opts, env, size, mode)?,
            };
            let r = summarize(&format!("{} {size} B", mode.name()), &peer);
            p50.insert(mode, r.p50);
            results.push(r);
        }
        let ratio = |a: Mode, b: Mode| {
            let (x, y) = (p50[&a], p50[&b]);
            if y > 0.0 { x / y } else { f64::NAN }
        };
        ratios.push(Ratio {
            name: format!("socket/zero_copy {size} B"),
            value: ratio(Mode::Socket, Mode::ZeroCopy),
        });
        ratios.push(Ratio {
            name: format!("socket/low_latency {size} B"),
            value: ratio(Mode::Socket, Mode::LowLatency),
        });
        ratios.push(Ratio {
            name: format!("zero_copy/iceoryx2_raw {size} B"),
            value: ratio(Mode::ZeroCopy, Mode::Iceoryx2Raw),
        });
    }
    // Flatness: the largest payload's zero-copy p50 over the smallest's.
    let zc: Vec<&BenchResult> = results
        .iter()
        .filter(|r| r.name.starts_with("zero_copy "))
        .collect();
    if let (Some(first), Some(last)) = (zc.first(), zc.last())
        && first.p50 > 0.0
    {
        ratios.push(Ratio {
            name: format!("zero_copy p50 {} / {}", last.name, first.name),
            value: last.p50 / first.p50,
        });
    }
    Ok(BenchReport {
        bench: "ipc".into(),
        results,
        ratios,
        notes: vec![format!(
            "{} measured + {} warm-up messages per row, one every {} us; latency = receiver has the \
             message in hand (socket: last byte read); the receiver then checksums every byte",
            opts.count,
            opts.warmup,
            opts.period.as_micros()
        )],
    })
}

fn summarize(name: &str, peer: &PeerResult) -> BenchResult {
    BenchResult {
        cpu_pct: (peer.wall_ns > 0).then(|| peer.cpu_ns as f64 / peer.wall_ns as f64 * 100.0),
        lost: Some(peer.lost),
        ..BenchResult::from_ns(name, "us", &peer.latencies_ns)
    }
}

fn spawn_peer(
    opts: &Options,
    env: &RunEnv,
    args: &[String],
) -> Result<std::process::Child, BenchError> {
    let mut cmd = Command::new(&opts.exe);
    cmd.arg("__bench-peer")
        .args(args)
        .stdout(Stdio::piped())
        .stdin(Stdio::null());
    for (k, v) in env.to_vars() {
        cmd.env(k, v);
    }
    Ok(cmd.spawn()?)
}

fn collect_peer(child: std::process::Child) -> Result<PeerResult, BenchError> {
    let out = child.wait_with_output()?;
    if !out.status.success() {
        return Err(BenchError::Peer(format!("exited with {}", out.status)));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("");
    serde_json::from_str(line).map_err(|e| BenchError::Peer(format!("bad result {line:?}: {e}")))
}

fn pattern(seq: u64) -> u8 {
    (seq % 251) as u8 + 1
}

fn pace(next: &mut Instant, period: Duration) {
    *next += period;
    let now = Instant::now();
    if *next > now {
        std::thread::sleep(*next - now);
    } else {
        *next = now;
    }
}

fn run_shm(
    opts: &Options,
    env: &RunEnv,
    size: usize,
    mode: Mode,
) -> Result<PeerResult, BenchError> {
    let topic = format!("bench/{}_{size}", mode.name());
    let rt = Runtime::new(RuntimeOptions::new("bench_pub", env.clone()))
        .map_err(|e| BenchError::Transport(e.to_string()))?;
    let mut publisher: SlicePublisher<RawBytes> = rt
        .slice_publisher(&topic, Qos::sized(size))
        .map_err(|e| BenchError::Transport(e.to_string()))?;
    let args = vec![
        "--mode".into(),
        mode.name().into(),
        "--topic".into(),
        topic.clone(),
        "--count".into(),
        opts.count.to_string(),
    ];
    let child = spawn_peer(opts, env, &args)?;
    let mut send = |seq: u64, measured: bool| -> Result<usize, BenchError> {
        let byte = pattern(seq);
        let msg = RawBytes {
            header: MsgHeader {
                flags: if measured { MEASURED } else { 0 },
                ..MsgHeader::default()
            },
            len: size as u64,
            checksum: uniform_sum64(size, byte),
            sent_mono_ns: 0,
        };
        let mut loan = publisher
            .loan(msg)
            .map_err(|e| BenchError::Transport(e.to_string()))?;
        loan.fill_with(|_| byte);
        loan.header_mut().sent_mono_ns = mono_now_ns();
        loan.send()
            .map_err(|e| BenchError::Transport(e.to_string()))
    };
    // Wait until the receiver is subscribed (a send reaches it).
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut seq = 0u64;
    while send(seq, false)? == 0 {
        seq += 1;
        if Instant::now() > deadline {
            return Err(BenchError::Peer("receiver never subscribed".into()));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut next = Instant::now();
    for _ in 0..opts.warmup {
        seq += 1;
        pace(&mut next, opts.period);
        send(seq, false)?;
    }
    for _ in 0..opts.count {
        seq += 1;
        pace(&mut next, opts.period);
        send(seq, true)?;
    }
    collect_peer(child)
}

fn run_socket(opts: &Options, env: &RunEnv, size: usize) -> Result<PeerResult, BenchError> {
    let path = env.root.join(format!("bench_{size}.sock"));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    let args = vec![
        "--mode".into(),
        "socket".into(),
        "--socket".into(),
        path.display().to_string(),
        "--count".into(),
        opts.count.to_string(),
    ];
    let child = spawn_peer(opts, env, &args)?;
    let (mut stream, _) = listener.accept()?;
    let mut buf = vec![0u8; size];
    let mut send = |seq: u64, measured: bool| -> Result<(), BenchError> {
        let byte = pattern(seq);
        buf.fill(byte);
        let mut head = [0u8; 32];
        let sent = mono_now_ns();
        head[0..8].copy_from_slice(&sent.to_le_bytes());
        head[8..16].copy_from_slice(&(size as u64).to_le_bytes());
        head[16..24].copy_from_slice(&uniform_sum64(size, byte).to_le_bytes());
        head[24..32].copy_from_slice(&u64::from(measured).to_le_bytes());
        stream.write_all(&head)?;
        stream.write_all(&buf)?;
        Ok(())
    };
    let mut next = Instant::now();
    let mut seq = 0u64;
    for _ in 0..opts.warmup {
        seq += 1;
        pace(&mut next, opts.period);
        send(seq, false)?;
    }
    for _ in 0..opts.count {
        seq += 1;
        pace(&mut next, opts.period);
        send(seq, true)?;
    }
    drop(stream);
    let r = collect_peer(child);
    let _ = std::fs::remove_file(&path);
    r
}

/// Receiving side, in the child process: `__bench-peer --mode M (--topic T | --socket P) --count N`.
/// Prints one JSON line with the measured latencies.
pub fn peer_main(args: &[String]) -> Result<(), BenchError> {
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let mode = get("--mode")
        .and_then(|m| Mode::parse(&m))
        .ok_or_else(|| BenchError::Peer("--mode".into()))?;
    let count: usize = get("--count")
        .and_then(|c| c.parse().ok())
        .ok_or_else(|| BenchError::Peer("--count".into()))?;
    let result = match mode {
        Mode::Socket => {
            let path = get("--socket").ok_or_else(|| BenchError::Peer("--socket".into()))?;
            peer_socket(&path, count)?
        }
        Mode::Iceoryx2Raw => {
            let topic = get("--topic").ok_or_else(|| BenchError::Peer("--topic".into()))?;
            peer_raw(&topic, count)?
        }
        _ => {
            let topic = get("--topic").ok_or_else(|| BenchError::Peer("--topic".into()))?;
            peer_shm(&topic, count, mode)?
        }
    };
    let line = serde_json::to_string(&result).map_err(|e| BenchError::Peer(e.to_string()))?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    Ok(())
}

struct ShmPeer {
    count: usize,
    latencies: Vec<u64>,
    lost: u64,
    last_seq: Option<u64>,
    started: Option<(Instant, u64)>,
    ended: Option<(Instant, u64)>,
}

impl ShmPeer {
    fn on_sample(
        &mut self,
        ctx: &mut seeker_runtime::Ctx,
        s: &SliceSample<RawBytes>,
    ) -> seeker_runtime::CallbackResult {
        let now = mono_now_ns();
        let h = *s.header();
        let sum = sum64(s.payload());
        if h.header.flags & MEASURED == 0 {
            self.last_seq = Some(h.header.seq);
            return Ok(());
        }
        if self.started.is_none() {
            self.started = Some((Instant::now(), self_usage().cpu_time_ns));
        }
        if let Some(last) = self.last_seq
            && h.header.seq > last + 1
        {
            self.lost += h.header.seq - last - 1;
        }
        self.last_seq = Some(h.header.seq);
        if sum != h.checksum {
            self.lost += 1;
        } else {
            self.latencies.push(now.saturating_sub(h.sent_mono_ns));
        }
        if self.latencies.len() as u64 + self.lost >= self.count as u64 {
            self.ended = Some((Instant::now(), self_usage().cpu_time_ns));
            ctx.request_stop();
        }
        Ok(())
    }
}

fn peer_shm(topic: &str, count: usize, mode: Mode) -> Result<PeerResult, BenchError> {
    let env = RunEnv::from_env().map_err(|e| BenchError::Peer(e.to_string()))?;
    let rt = Runtime::new(RuntimeOptions::new("bench_sub", env))
        .map_err(|e| BenchError::Transport(e.to_string()))?;
    let sub = rt
        .slice_subscriber::<RawBytes>(topic, Qos::default())
        .map_err(|e| BenchError::Transport(e.to_string()))?;
    let wait = if mode == Mode::LowLatency {
        WaitMode::low_latency()
    } else {
        WaitMode::Block
    };
    let mut state = ShmPeer {
        count,
        latencies: Vec::with_capacity(count),
        lost: 0,
        last_seq: None,
        started: None,
        ended: None,
    };
    let mut exec = Executor::new();
    exec.on_slice(sub, wait, ShmPeer::on_sample);
    // The publisher gives up if we never subscribe; a silent publisher ends us via this timer.
    exec.every(
        "watchdog",
        Duration::from_secs(60),
        |_: &mut ShmPeer, ctx| {
            ctx.fail("no data for 60 s");
            Ok(())
        },
    );
    exec.run(rt, &mut state)
        .map_err(|e| BenchError::Transport(e.to_string()))?;
    let (t0, c0) = state.started.unwrap_or((Instant::now(), 0));
    let (t1, c1) = state.ended.unwrap_or((Instant::now(), c0));
    Ok(PeerResult {
        latencies_ns: state.latencies,
        lost: state.lost,
        cpu_ns: c1.saturating_sub(c0),
        wall_ns: (t1 - t0).as_nanos() as u64,
    })
}

fn peer_socket(path: &str, count: usize) -> Result<PeerResult, BenchError> {
    let stream = UnixStream::connect(path)?;
    let mut reader = BufReader::with_capacity(1 << 16, stream);
    let mut latencies = Vec::with_capacity(count);
    let mut lost = 0u64;
    let mut buf = Vec::new();
    let mut started = None;
    let mut head = [0u8; 32];
    loop {
        if reader.fill_buf()?.is_empty() {
            break;
        }
        reader.read_exact(&mut head)?;
        let word =
            |i: usize| u64::from_le_bytes(head[i * 8..i * 8 + 8].try_into().expect("8 bytes"));
        let (sent, len, checksum, measured) = (word(0), word(1) as usize, word(2), word(3) == 1);
        buf.resize(len, 0);
        reader.read_exact(&mut buf)?;
        let now = mono_now_ns();
        if !measured {
            continue;
        }
        if started.is_none() {
            started = Some((Instant::now(), self_usage().cpu_time_ns));
        }
        let sum = sum64(&buf);
        if sum == checksum {
            latencies.push(now.saturating_sub(sent));
        } else {
            lost += 1;
        }
    }
    let (t0, c0) = started.unwrap_or((Instant::now(), 0));
    let c1 = self_usage().cpu_time_ns;
    lost += (count as u64).saturating_sub(latencies.len() as u64 + lost);
    Ok(PeerResult {
        latencies_ns: latencies,
        lost,
        cpu_ns: c1.saturating_sub(c0),
        wall_ns: t0.elapsed().as_nanos() as u64,
    })
}

/// Plain iceoryx2 receiver: the same topic QoS, a listener in a WaitSet, no seeker runtime.
fn peer_raw(topic: &str, count: usize) -> Result<PeerResult, BenchError> {
    use iceoryx2::prelude::*;
    let t = |e: &dyn std::fmt::Debug| BenchError::Transport(format!("{e:?}"));
    let env = RunEnv::from_env().map_err(|e| BenchError::Peer(e.to_string()))?;
    let cfg = env
        .ipc_config()
        .map_err(|e| BenchError::Peer(e.to_string()))?;
    let node = NodeBuilder::new()
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(|e| t(&e))?;
    let name = ServiceName::new(topic).map_err(|e| t(&e))?;
    let q = Qos::default();
    let svc = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<RawBytes>()
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .subscriber_max_buffer_size(q.buffer)
        .subscriber_max_borrowed_samples(q.borrowed)
        .history_size(q.history)
        .max_nodes(q.max_nodes)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| t(&e))?;
    let sub = svc
        .subscriber_builder()
        .buffer_size(q.buffer)
        .create()
        .map_err(|e| t(&e))?;
    let events = node
        .service_builder(&name)
        .event()
        .max_notifiers(q.max_publishers)
        .max_listeners(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .notifier_dead_event(EventId::new(2))
        .open_or_create()
        .map_err(|e| t(&e))?;
    let listener = events.listener_builder().create().map_err(|e| t(&e))?;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| t(&e))?;
    let guard = waitset.attach_notification(&listener).map_err(|e| t(&e))?;
    let mut latencies = Vec::with_capacity(count);
    let mut lost = 0u64;
    let mut last_seq: Option<u64> = None;
    let mut started = None;
    waitset
        .wait_and_process(|id| {
            if !id.has_event_from(&guard) {
                return CallbackProgression::Continue;
            }
            let _ = listener.try_wait(|_| {});
            while let Ok(Some(sample)) = sub.receive() {
                let now = mono_now_ns();
                let h = *sample.user_header();
                let sum = sum64(sample.payload());
                if h.header.flags & MEASURED == 0 {
                    last_seq = Some(h.header.seq);
                    continue;
                }
                started.get_or_insert_with(|| (Instant::now(), self_usage().cpu_time_ns));
                if let Some(last) = last_seq
                    && h.header.seq > last + 1
                {
                    lost += h.header.seq - last - 1;
                }
                last_seq = Some(h.header.seq);
                if sum == h.checksum {
                    latencies.push(now.saturating_sub(h.sent_mono_ns));
                } else {
                    lost += 1;
                }
                if latencies.len() as u64 + lost >= count as u64 {
                    return CallbackProgression::Stop;
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|e| t(&e))?;
    let (t0, c0) = started.unwrap_or((Instant::now(), 0));
    Ok(PeerResult {
        latencies_ns: latencies,
        lost,
        cpu_ns: self_usage().cpu_time_ns.saturating_sub(c0),
        wall_ns: t0.elapsed().as_nanos() as u64,
    })
}
