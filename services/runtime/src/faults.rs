//! The fault hook: transport and service faults injected into a running service.
//!
//! The orchestrator publishes [`FaultCommand`]s on `sys/fault`; the executor hands the ones
//! addressed to this process to [`apply`], and from then until the fault's duration has passed:
//! - every [`crate::Publisher`] and [`crate::SlicePublisher`] asks [`on_send`] what to do with a
//!   message of its topic — pass, drop, hold for a delay, or corrupt it (bit flips, a wrong size,
//!   NaN floats, a wrong schema version), so the *subscribers'* validation is what gets tested;
//! - the VLM backend asks [`vlm`], the recorder [`disk_full`], the simulator [`take_clock_jump`].
//!
//! With no fault active the cost on the send path is one relaxed atomic load.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use ipc_types::{FaultCommand, corrupt_mode, fault_kind};
use tracing::info;

/// Whether any fault is active in this process (the fast path of every send).
static ARMED: AtomicBool = AtomicBool::new(false);
static TABLE: Mutex<Vec<Active>> = Mutex::new(Vec::new());

#[derive(Debug, Clone)]
struct Active {
    cmd: FaultCommand,
    until: Option<Instant>,
    rng: Rng,
    /// Messages (or calls) the fault hit.
    hits: u64,
    /// A clock jump is consumed once.
    consumed: bool,
}

/// A small deterministic generator (SplitMix64): faults repeat exactly for one seed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9e37_79b9_7f4a_7c15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [0, n).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n.max(1) as u64) as usize
    }
}

/// What a publisher does with one message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    Pass,
    /// Count the message as sent and deliver nothing.
    Drop,
    /// Hold the message this long, then send it.
    Delay(Duration),
    /// Corrupt the message (a [`corrupt_mode`] value) with this generator.
    Corrupt(u32, Rng),
}

fn table() -> std::sync::MutexGuard<'static, Vec<Active>> {
    // A panic while holding the lock leaves plain data behind; keep using it.
    TABLE.lock().unwrap_or_else(|e| e.into_inner())
}

fn matches(pattern: &str, name: &str) -> bool {
    pattern == "*"
        || pattern == name
        || pattern
            .strip_suffix('*')
            .is_some_and(|p| name.starts_with(p))
}

/// Takes a fault command; returns whether it was addressed to `service`.
pub fn apply(cmd: &FaultCommand, service: &str, now: Instant) -> bool {
    if !matches(cmd.target.as_str(), service) {
        return false;
    }
    let mut t = table();
    if cmd.kind == fault_kind::CLEAR {
        t.retain(|a| cmd.fault_id != 0 && a.cmd.fault_id != cmd.fault_id);
        info!(fault = cmd.fault_id, "faults cleared");
    } else {
        info!(
            fault = cmd.fault_id,
            kind = kind_name(cmd.kind),
            topic = cmd.topic.as_str(),
            mode = cmd.mode,
            probability = cmd.probability,
            duration_ms = cmd.duration_ms,
            "fault injected"
        );
        // A repeated command replaces its earlier copy; one fault may span several topics.
        t.retain(|a| a.cmd.fault_id != cmd.fault_id || a.cmd.topic != cmd.topic);
        t.push(Active {
            cmd: *cmd,
            until: (cmd.duration_ms > 0).then(|| now + Duration::from_millis(cmd.duration_ms)),
            rng: Rng::new(
                cmd.seed
                    ^ service
                        .bytes()
                        .fold(0u64, |h, b| h.rotate_left(5) ^ b as u64),
            ),
            hits: 0,
            consumed: false,
        });
    }
    ARMED.store(!t.is_empty(), Ordering::Relaxed);
    true
}

/// Ends faults whose duration has passed; logs what each did.
pub fn expire(now: Instant) {
    if !ARMED.load(Ordering::Relaxed) {
        return;
    }
    let mut t = table();
    t.retain(|a| {
        let live = a.until.is_none_or(|u| now < u);
        if !live {
            info!(
                fault = a.cmd.fault_id,
                kind = kind_name(a.cmd.kind),
                hits = a.hits,
                "fault ended"
            );
        }
        live
    });
    ARMED.store(!t.is_empty(), Ordering::Relaxed);
}

/// Whether any fault is active (cheap).
#[inline]
pub fn armed() -> bool {
    ARMED.load(Ordering::Relaxed)
}

/// Ends every fault (tests).
pub fn clear_all() {
    table().clear();
    ARMED.store(false, Ordering::Relaxed);
}

/// Name of a [`fault_kind`] value.
pub fn kind_name(kind: u32) -> &'static str {
    match kind {
        fault_kind::DROP => "drop",
        fault_kind::DELAY => "delay",
        fault_kind::CORRUPT => "corrupt",
        fault_kind::VLM => "vlm",
        fault_kind::DISK_FULL => "disk_full",
        fault_kind::CLOCK_JUMP => "clock_jump",
        fault_kind::CLEAR => "clear",
        _ => "unknown",
    }
}

/// Runs `f` on the first live fault of one of `kinds` that applies to `topic` and whose
/// probability draw hits.
fn first_hit<R>(kinds: &[u32], topic: &str, mut f: impl FnMut(&mut Active) -> R) -> Option<R> {
    let now = Instant::now();
    let mut t = table();
    for a in t.iter_mut() {
        if !kinds.contains(&a.cmd.kind)
            || a.until.is_some_and(|u| now >= u)
            || !matches(a.cmd.topic.as_str(), topic)
        {
            continue;
        }
        if a.rng.unit() < a.cmd.probability {
            a.hits += 1;
            return Some(f(a));
        }
    }
    None
}

/// What to do with a message about to be sent on `topic`.
pub fn on_send(topic: &str) -> Action {
    if !armed() {
        return Action::Pass;
    }
    // The system topics carry the fault machinery's own evidence; leave them alone.
    if topic.starts_with("sys/") && topic != crate::topics::CLOCK {
        return Action::Pass;
    }
    first_hit(
        &[fault_kind::DROP, fault_kind::DELAY, fault_kind::CORRUPT],
        topic,
        |a| match a.cmd.kind {
            fault_kind::DROP => Action::Drop,
            fault_kind::DELAY => Action::Delay(Duration::from_millis(a.cmd.delay_ms)),
            _ => {
                let rng = Rng::new(a.rng.next_u64());
                Action::Corrupt(a.cmd.mode, rng)
            }
        },
    )
    .unwrap_or(Action::Pass)
}

/// The VLM fault to apply to this call, if any: `(vlm_fault mode, value)`.
pub fn vlm() -> Option<(u32, f64)> {
    if !armed() {
        return None;
    }
    first_hit(&[fault_kind::VLM], "*", |a| (a.cmd.mode, a.cmd.value))
}

/// Whether the disk refuses writes now.
pub fn disk_full() -> bool {
    armed() && first_hit(&[fault_kind::DISK_FULL], "*", |_| ()).is_some()
}

/// A pending clock jump in seconds, consumed by the call.
pub fn take_clock_jump() -> Option<f64> {
    if !armed() {
        return None;
    }
    let mut t = table();
    t.iter_mut()
        .find(|a| a.cmd.kind == fault_kind::CLOCK_JUMP && !a.consumed)
        .map(|a| {
            a.consumed = true;
            a.hits += 1;
            a.cmd.value
        })
}

/// Flips one random bit in every 64 bytes of `bytes` (at least one).
pub fn flip_bits(bytes: &mut [u8], rng: &mut Rng) {
    if bytes.is_empty() {
        return;
    }
    for _ in 0..bytes.len().div_ceil(64) {
        let i = rng.below(bytes.len());
        bytes[i] ^= 1 << rng.below(8);
    }
}

/// Writes NaN into a random tenth (at least one) of `values`.
pub fn poison_floats(values: &mut [f32], rng: &mut Rng) {
    if values.is_empty() {
        return;
    }
    for _ in 0..(values.len() / 10).max(1) {
        let i = rng.below(values.len());
        values[i] = f32::NAN;
    }
}

/// Name of a [`corrupt_mode`] value.
pub fn corrupt_name(mode: u32) -> &'static str {
    match mode {
        corrupt_mode::BIT_FLIP => "bit_flip",
        corrupt_mode::WRONG_SIZE => "wrong_size",
        corrupt_mode::NAN => "nan",
        corrupt_mode::WRONG_VERSION => "wrong_version",
        _ => "unknown",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Name;

    /// The table is process-global; tests that use it run one at a time.
    static SERIAL: Mutex<()> = Mutex::new(());

    fn cmd(kind: u32, target: &str, topic: &str, p: f64) -> FaultCommand {
        FaultCommand {
            fault_id: 1,
            kind,
            target: Name::new(target),
            topic: Name::new(topic),
            probability: p,
            seed: 7,
            ..FaultCommand::default()
        }
    }

    #[test]
    fn a_fault_for_another_service_is_ignored() {
        let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        clear_all();
        assert!(!apply(
            &cmd(fault_kind::DROP, "mapper", "*", 1.0),
            "planner",
            Instant::now()
        ));
        assert!(!armed());
        assert_eq!(on_send("map/bev"), Action::Pass);
    }

    #[test]
    fn a_drop_fault_drops_about_its_probability_and_only_on_its_topic() {
        let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        clear_all();
        assert!(apply(
            &cmd(fault_kind::DROP, "*", "sensor/*", 0.3),
            "ingest",
            Instant::now()
        ));
        let dropped = (0..10_000)
            .filter(|_| on_send("sensor/depth") == Action::Drop)
            .count();
        assert!((2_700..3_300).contains(&dropped), "{dropped} of 10000");
        assert_eq!(on_send("map/bev"), Action::Pass);
        // The fault machinery's own topics are never touched.
        assert!(apply(
            &cmd(fault_kind::DROP, "*", "*", 1.0),
            "ingest",
            Instant::now()
        ));
        assert_eq!(on_send("sys/heartbeat"), Action::Pass);
        clear_all();
    }

    #[test]
    fn a_fault_ends_after_its_duration_and_clear_ends_it_early() {
        let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        clear_all();
        let t0 = Instant::now();
        let mut c = cmd(fault_kind::DELAY, "*", "*", 1.0);
        c.delay_ms = 50;
        c.duration_ms = 100;
        apply(&c, "x", t0);
        assert_eq!(on_send("a/b"), Action::Delay(Duration::from_millis(50)));
        expire(t0 + Duration::from_millis(150));
        assert!(!armed());
        c.duration_ms = 0;
        apply(&c, "x", t0);
        assert!(armed());
        apply(&cmd(fault_kind::CLEAR, "*", "*", 0.0), "x", t0);
        assert!(!armed());
    }

    #[test]
    fn a_clock_jump_is_taken_once() {
        let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        clear_all();
        let mut c = cmd(fault_kind::CLOCK_JUMP, "sim", "*", 1.0);
        c.value = 5.0;
        apply(&c, "sim", Instant::now());
        assert_eq!(take_clock_jump(), Some(5.0));
        assert_eq!(take_clock_jump(), None);
        clear_all();
    }

    #[test]
    fn one_seed_corrupts_the_same_way_every_time() {
        let run = || {
            let mut v = vec![0u8; 640];
            flip_bits(&mut v, &mut Rng::new(3));
            v
        };
        let a = run();
        assert_eq!(a, run());
        assert!(a.iter().any(|&b| b != 0));
        let mut f = vec![1.0f32; 100];
        poison_floats(&mut f, &mut Rng::new(3));
        let nans = f.iter().filter(|v| v.is_nan()).count();
        assert!((1..=10).contains(&nans), "{nans}");
    }
}
