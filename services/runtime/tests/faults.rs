//! The fault hook end to end: a service's executor takes fault commands from `sys/fault` and its
//! publishers then drop, hold or corrupt messages, which the subscribers refuse or see late; the
//! fault ends on time and the stream is whole again.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use ipc_types::{ClockTick, FaultCommand, MsgHeader, Name, RawBytes, corrupt_mode, fault_kind};
use seeker_runtime::testing::IsolatedEnv;
use seeker_runtime::{
    Executor, Publisher, Qos, ReceiveError, Refusal, Runtime, RuntimeOptions, SlicePublisher,
    topics,
};

struct Talker {
    tick: Publisher<ClockTick>,
    raw: SlicePublisher<RawBytes>,
    t0: Instant,
}

/// Starts a service "talker" that sends a `ClockTick` (stamped with its send time) on `t/tick`
/// and 64 bytes on `t/raw` every 10 ms until `stop` is set.
fn talker(iso: &IsolatedEnv, stop: Arc<AtomicBool>, t0: Instant) -> thread::JoinHandle<()> {
    let env = iso.env.clone();
    thread::spawn(move || {
        let rt = Runtime::new(RuntimeOptions::new("talker", env)).unwrap();
        let mut state = Talker {
            tick: rt.publisher("t/tick", Qos::default()).unwrap(),
            raw: rt.slice_publisher("t/raw", Qos::sized(64)).unwrap(),
            t0,
        };
        let mut exec = Executor::new();
        exec.every(
            "talk",
            Duration::from_millis(10),
            move |s: &mut Talker, ctx| {
                let sent = s.t0.elapsed().as_nanos() as u64;
                s.tick
                    .send(ClockTick {
                        sim_time_ns: sent,
                        ..ClockTick::default()
                    })
                    .unwrap();
                let msg = RawBytes {
                    header: MsgHeader::default(),
                    len: 64,
                    sent_mono_ns: sent,
                    checksum: 0,
                };
                s.raw.send_slice(msg, &[1u8; 64]).unwrap();
                if stop.load(Ordering::Relaxed) {
                    ctx.request_stop();
                }
                Ok(())
            },
        );
        exec.run(rt, &mut state).unwrap();
    })
}

fn fault(id: u32, kind: u32, topic: &str) -> FaultCommand {
    FaultCommand {
        fault_id: id,
        kind,
        target: Name::new("talker"),
        topic: Name::new(topic),
        probability: 1.0,
        duration_ms: 600,
        seed: 1,
        ..FaultCommand::default()
    }
}

#[derive(Debug, Default)]
struct Seen {
    ticks: usize,
    raws: usize,
    refused_version: usize,
    refused_length: usize,
    /// Largest send → receive delay of a tick.
    max_tick_delay_ms: f64,
}

fn collect(
    ticks: &seeker_runtime::Subscriber<ClockTick>,
    raws: &seeker_runtime::SliceSubscriber<RawBytes>,
    t0: Instant,
    for_: Duration,
) -> Seen {
    let mut seen = Seen::default();
    let until = Instant::now() + for_;
    while Instant::now() < until {
        loop {
            match ticks.receive() {
                Ok(Some(t)) => {
                    seen.ticks += 1;
                    let now = t0.elapsed().as_nanos() as u64;
                    let d = now.saturating_sub(t.sim_time_ns) as f64 / 1e6;
                    seen.max_tick_delay_ms = seen.max_tick_delay_ms.max(d);
                }
                Ok(None) => break,
                Err(ReceiveError::Refused {
                    refusal: Refusal::SchemaVersion { .. },
                    ..
                }) => seen.refused_version += 1,
                Err(e) => panic!("{e}"),
            }
        }
        loop {
            match raws.receive() {
                Ok(Some(_)) => seen.raws += 1,
                Ok(None) => break,
                Err(ReceiveError::Refused {
                    refusal: Refusal::Length { .. },
                    ..
                }) => seen.refused_length += 1,
                Err(ReceiveError::Refused {
                    refusal: Refusal::SchemaVersion { .. },
                    ..
                }) => seen.refused_version += 1,
                Err(e) => panic!("{e}"),
            }
        }
        thread::sleep(Duration::from_millis(5));
    }
    seen
}

#[test]
fn injected_drops_delays_and_corruption_reach_subscribers_and_end_on_time() {
    let iso = IsolatedEnv::new("rfa");
    let t0 = Instant::now();
    let stop = Arc::new(AtomicBool::new(false));
    let h = talker(&iso, stop.clone(), t0);

    let rt = Runtime::new(RuntimeOptions::new("checker", iso.env.clone())).unwrap();
    let ticks = rt
        .subscriber::<ClockTick>("t/tick", Qos::default())
        .unwrap();
    let raws = rt
        .slice_subscriber::<RawBytes>("t/raw", Qos::default())
        .unwrap();
    let mut faults = rt
        .publisher::<FaultCommand>(topics::FAULT, topics::many_to_many())
        .unwrap();
    let settle = Duration::from_millis(250);
    let window = Duration::from_millis(300);

    let clean = collect(&ticks, &raws, t0, Duration::from_millis(400));
    assert!(clean.ticks > 10 && clean.raws > 10, "{clean:?}");

    // Drop every message of one topic: that topic goes quiet, the other does not.
    faults.send(fault(1, fault_kind::DROP, "t/raw")).unwrap();
    collect(&ticks, &raws, t0, settle);
    let dropped = collect(&ticks, &raws, t0, window);
    assert_eq!(dropped.raws, 0, "{dropped:?}");
    assert!(dropped.ticks > 10, "{dropped:?}");
    // The fault ends by itself after its 600 ms.
    collect(&ticks, &raws, t0, Duration::from_millis(300));
    let after = collect(&ticks, &raws, t0, window);
    assert!(after.raws > 10, "the stream came back: {after:?}");

    // A wrong schema version on the fixed topic and a wrong size on the slice topic are refused.
    let mut wrong_version = fault(2, fault_kind::CORRUPT, "t/tick");
    wrong_version.mode = corrupt_mode::WRONG_VERSION;
    let mut wrong_size = fault(3, fault_kind::CORRUPT, "t/raw");
    wrong_size.mode = corrupt_mode::WRONG_SIZE;
    faults.send(wrong_version).unwrap();
    faults.send(wrong_size).unwrap();
    collect(&ticks, &raws, t0, settle);
    let corrupt = collect(&ticks, &raws, t0, window);
    assert_eq!((corrupt.ticks, corrupt.raws), (0, 0), "{corrupt:?}");
    assert!(
        corrupt.refused_version > 10 && corrupt.refused_length > 10,
        "{corrupt:?}"
    );
    // Clearing ends both at once.
    faults
        .send(FaultCommand {
            kind: fault_kind::CLEAR,
            target: Name::new("*"),
            ..FaultCommand::default()
        })
        .unwrap();
    collect(&ticks, &raws, t0, settle);
    let cleared = collect(&ticks, &raws, t0, window);
    assert!(cleared.ticks > 10 && cleared.raws > 10, "{cleared:?}");
    assert_eq!(cleared.refused_version + cleared.refused_length, 0);

    // A 150 ms delay: every tick arrives, late.
    let mut delay = fault(4, fault_kind::DELAY, "t/tick");
    delay.delay_ms = 150;
    faults.send(delay).unwrap();
    collect(&ticks, &raws, t0, settle);
    let late = collect(&ticks, &raws, t0, window);
    assert!(late.ticks > 10, "{late:?}");
    assert!(late.max_tick_delay_ms >= 140.0, "{late:?}");
    assert!(cleared.max_tick_delay_ms < 140.0, "{cleared:?}");

    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
}
