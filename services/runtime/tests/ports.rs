//! Ports and the executor across two iceoryx2 nodes of one namespace: bad messages are refused
//! and the service goes on, stop requests end the loop, the simulated clock drives timers.

use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use ipc_types::{
    CameraIntrinsics, ClockTick, Control, DepthImage, Heartbeat, MsgHeader, Name, ProfileReport,
    RawBytes, control_command,
};
use seeker_runtime::ports::PortError;
use seeker_runtime::testing::IsolatedEnv;
use seeker_runtime::{
    ClockMode, Executor, Qos, ReceiveError, Refusal, Runtime, RuntimeOptions, StopReason, WaitMode,
    topics,
};

fn raw(len: u64, checksum: u64) -> RawBytes {
    RawBytes {
        header: MsgHeader::default(),
        len,
        checksum,
        sent_mono_ns: 0,
    }
}

#[test]
fn a_subscriber_of_another_type_is_refused_at_open_with_a_clear_error() {
    let iso = IsolatedEnv::new("rta");
    let rt = Runtime::new(RuntimeOptions::new("pub", iso.env.clone())).unwrap();
    let _p = rt
        .slice_publisher::<RawBytes>("t/frames", Qos::default())
        .unwrap();
    let rt2 = Runtime::new(RuntimeOptions::new("sub", iso.env.clone())).unwrap();
    let err = rt2
        .slice_subscriber::<DepthImage>("t/frames", Qos::default())
        .unwrap_err();
    assert!(matches!(err, PortError::IncompatibleType { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("t/frames") && msg.contains("DepthImage"),
        "{msg}"
    );
    // Same header type, other element type: also refused.
    let err = rt2
        .subscriber::<RawBytes>("t/frames", Qos::default())
        .unwrap_err();
    assert!(matches!(err, PortError::IncompatibleType { .. }), "{err:?}");
}

#[test]
fn wrong_schema_versions_and_sizes_are_refused_and_later_messages_still_arrive() {
    let iso = IsolatedEnv::new("rtb");
    let rt = Runtime::new(RuntimeOptions::new("pub", iso.env.clone())).unwrap();
    let mut p = rt
        .slice_publisher::<RawBytes>("t/bytes", Qos::sized(64))
        .unwrap();
    let s = rt
        .slice_subscriber::<RawBytes>("t/bytes", Qos::default())
        .unwrap();

    let mut old = raw(4, 0);
    old.header.schema_version = 7;
    p.send_unvalidated(old, &[1, 2, 3, 4]).unwrap();
    match s.receive() {
        Err(ReceiveError::Refused {
            refusal:
                Refusal::SchemaVersion {
                    got: 7,
                    expected: 1,
                },
            ..
        }) => {}
        other => panic!(
            "expected a version refusal, got {:?}",
            other.map(|o| o.is_some())
        ),
    }

    let mut short = raw(100, 0);
    short.header.schema_version = 1;
    p.send_unvalidated(short, &[0; 50]).unwrap();
    match s.receive() {
        Err(ReceiveError::Refused {
            refusal:
                Refusal::Length {
                    got: 50,
                    expected: 100,
                },
            ..
        }) => {}
        other => panic!(
            "expected a length refusal, got {:?}",
            other.map(|o| o.is_some())
        ),
    }

    p.send_slice(raw(3, 6), &[1, 2, 3]).unwrap();
    let good = s.receive().unwrap().expect("the good message arrives");
    assert_eq!(good.payload(), &[1, 2, 3]);
    assert_eq!(good.header().header.schema_version, 1);
    assert!(s.receive().unwrap().is_none());

    // A length mismatch is also caught on the sending side.
    assert!(p.send_slice(raw(5, 0), &[1, 2]).is_err());
}

#[test]
fn a_fixed_message_of_another_schema_version_is_refused() {
    let iso = IsolatedEnv::new("rtc");
    let rt = Runtime::new(RuntimeOptions::new("pub", iso.env.clone())).unwrap();
    let mut p = rt.publisher::<ClockTick>("t/tick", Qos::default()).unwrap();
    let s = rt
        .subscriber::<ClockTick>("t/tick", Qos::default())
        .unwrap();
    let mut t = ClockTick::default();
    t.header.schema_version = 2;
    p.send_unvalidated(t).unwrap();
    assert!(matches!(s.receive(), Err(ReceiveError::Refused { .. })));
    p.send(ClockTick {
        sim_time_ns: 5,
        ..ClockTick::default()
    })
    .unwrap();
    assert_eq!(s.receive().unwrap().unwrap().sim_time_ns, 5);
}

#[test]
fn messages_a_full_queue_lost_are_counted_as_missed_per_publisher() {
    let iso = IsolatedEnv::new("rtg");
    let rt = Runtime::new(RuntimeOptions::new("pub", iso.env.clone())).unwrap();
    let qos = Qos {
        buffer: 2,
        ..Qos::default()
    };
    let s = rt.subscriber::<ClockTick>("t/gap", qos).unwrap();
    let mut p = rt.publisher::<ClockTick>("t/gap", qos).unwrap();
    let tick = |t| ClockTick {
        sim_time_ns: t,
        ..ClockTick::default()
    };
    // Read in step: nothing missed.
    for t in 0..3 {
        p.send(tick(t)).unwrap();
        assert!(s.receive().unwrap().is_some());
    }
    assert_eq!(s.take_missed(), 0);
    // Ten sent while the subscriber is away: its 2-deep queue keeps the newest two.
    for t in 3..13 {
        p.send(tick(t)).unwrap();
    }
    let mut got = Vec::new();
    while let Some(m) = s.receive().unwrap() {
        got.push(m.sim_time_ns);
    }
    assert_eq!(got, vec![11, 12]);
    assert_eq!(s.take_missed(), 8);
    assert_eq!(s.take_missed(), 0, "taken once");
    // A new publisher (a restarted service) starts its own sequence: no gap.
    drop(p);
    let mut p2 = rt.publisher::<ClockTick>("t/gap", qos).unwrap();
    p2.send(tick(20)).unwrap();
    p2.send(tick(21)).unwrap();
    while s.receive().unwrap().is_some() {}
    assert_eq!(s.take_missed(), 0);
}

#[derive(Default)]
struct Counter {
    good: Vec<u64>,
    stop_after: usize,
}

/// Runs a service in a thread that counts `t/in` payload sums and stops after `stop_after`.
fn spawn_counter(
    iso: &IsolatedEnv,
    name: &str,
    mode: WaitMode,
    stop_after: usize,
    qos: Qos,
) -> (
    thread::JoinHandle<(StopReason, Vec<u64>)>,
    mpsc::Receiver<()>,
) {
    let env = iso.env.clone();
    let name = name.to_owned();
    let (ready_tx, ready_rx) = mpsc::channel();
    let h = thread::spawn(move || {
        let rt = Runtime::new(RuntimeOptions::new(&name, env)).unwrap();
        let sub = rt.slice_subscriber::<RawBytes>("t/in", qos).unwrap();
        let mut exec = Executor::new();
        exec.on_slice(sub, mode, |c: &mut Counter, ctx, s| {
            c.good.push(s.payload().iter().map(|&b| b as u64).sum());
            if c.good.len() >= c.stop_after {
                ctx.request_stop();
            }
            Ok(())
        });
        let mut state = Counter {
            stop_after,
            ..Counter::default()
        };
        ready_tx.send(()).unwrap();
        let reason = exec.run(rt, &mut state).unwrap();
        (reason, state.good)
    });
    (h, ready_rx)
}

#[test]
fn the_executor_drops_refused_inputs_counts_them_and_keeps_serving() {
    let iso = IsolatedEnv::new("rtd");
    let rt = Runtime::new(RuntimeOptions::new("driver", iso.env.clone())).unwrap();
    let mut p = rt
        .slice_publisher::<RawBytes>("t/in", Qos::sized(16))
        .unwrap();
    let profiles = rt
        .subscriber::<ProfileReport>(topics::PROFILE, topics::many_to_few())
        .unwrap();
    let mut control = rt
        .publisher::<Control>(topics::CONTROL, topics::many_to_many())
        .unwrap();
    let (h, ready) = spawn_counter(&iso, "counter", WaitMode::Block, usize::MAX, Qos::default());
    ready.recv().unwrap();
    thread::sleep(Duration::from_millis(100));
    let mut bad = raw(4, 0);
    bad.header.schema_version = 9;
    for i in 0..3u8 {
        p.send_unvalidated(bad, &[9; 4]).unwrap();
        p.send_slice(raw(2, 0), &[i, 1]).unwrap();
        thread::sleep(Duration::from_millis(20));
    }
    // Profiles arrive once a second; wait for one that has seen all six messages.
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut seen = None;
    while seen.is_none() && Instant::now() < deadline {
        while let Ok(Some(r)) = profiles.receive() {
            if r.service.as_str() == "counter" && r.entries[0].count + r.entries[0].refused == 6 {
                seen = Some(r);
            }
        }
        thread::sleep(Duration::from_millis(20));
    }
    let r = seen.expect("the service publishes its profile every second");
    assert_eq!(r.entries[0].name.as_str(), "t/in");
    assert_eq!((r.entries[0].count, r.entries[0].refused), (3, 3));
    assert_eq!(r.pid, std::process::id());
    control
        .send(Control {
            command: control_command::SHUTDOWN,
            target: Name::new("*"),
            ..Control::default()
        })
        .unwrap();
    let (reason, good) = h.join().unwrap();
    assert_eq!(reason, StopReason::ShutdownRequested);
    assert_eq!(
        good,
        vec![1, 2, 3],
        "only the valid payloads reach the callback"
    );
}

#[test]
fn low_latency_inputs_receive_every_message() {
    let iso = IsolatedEnv::new("rte");
    let rt = Runtime::new(RuntimeOptions::new("driver", iso.env.clone())).unwrap();
    // A queue for every message: the test is about the spinning wait, and a 2-sample queue
    // loses one whenever the spinner is descheduled for two send periods (a loaded machine),
    // after which the counter would wait for its 40th message forever.
    let qos = Qos {
        buffer: 64,
        ..Qos::sized(1024)
    };
    let mut p = rt.slice_publisher::<RawBytes>("t/in", qos).unwrap();
    let (h, ready) = spawn_counter(&iso, "spinner", WaitMode::low_latency(), 40, qos);
    ready.recv().unwrap();
    thread::sleep(Duration::from_millis(100));
    for i in 0..40u64 {
        p.send_slice(raw(1024, 0), &[(i % 200) as u8; 1024])
            .unwrap();
        thread::sleep(Duration::from_millis(3));
    }
    let (_, good) = h.join().unwrap();
    let expected: Vec<u64> = (0..40u64).map(|i| (i % 200) * 1024).collect();
    assert_eq!(good, expected);
}

#[test]
fn a_shutdown_request_for_this_service_ends_its_loop_and_heartbeats_flow_until_then() {
    let iso = IsolatedEnv::new("rtf");
    let rt = Runtime::new(RuntimeOptions::new("driver", iso.env.clone())).unwrap();
    let mut control = rt
        .publisher::<Control>(topics::CONTROL, topics::many_to_many())
        .unwrap();
    let beats = rt
        .subscriber::<Heartbeat>(topics::HEARTBEAT, topics::many_to_few())
        .unwrap();
    let (h, ready) = spawn_counter(&iso, "worker", WaitMode::Block, usize::MAX, Qos::default());
    ready.recv().unwrap();
    thread::sleep(Duration::from_millis(350));
    let shutdown = |target: &str| Control {
        command: control_command::SHUTDOWN,
        target: Name::new(target),
        ..Control::default()
    };
    control.send(shutdown("someone_else")).unwrap();
    thread::sleep(Duration::from_millis(100));
    assert!(!h.is_finished(), "a request for another service is ignored");
    // Samples of a publisher that is gone cannot be read, so count the heartbeats while it lives.
    let mut n = 0;
    while let Ok(Some(hb)) = beats.receive() {
        assert_eq!(hb.service.as_str(), "worker");
        assert_eq!(hb.pid, std::process::id());
        n += 1;
    }
    assert!(n >= 3, "expected heartbeats every 100 ms, got {n}");
    control.send(shutdown("worker")).unwrap();
    let (reason, _) = h.join().unwrap();
    assert_eq!(reason, StopReason::ShutdownRequested);
}

#[test]
fn timers_follow_the_simulated_clock_not_the_wall() {
    let iso = IsolatedEnv::new("rtg");
    let mut env = iso.env.clone();
    env.clock = ClockMode::Sim;
    let driver = Runtime::new(RuntimeOptions::new("sim", iso.env.clone())).unwrap();
    let mut clock = driver
        .publisher::<ClockTick>(topics::CLOCK, topics::clock())
        .unwrap();
    let (ready_tx, ready_rx) = mpsc::channel();
    let h = thread::spawn(move || {
        let rt = Runtime::new(RuntimeOptions::new("timed", env)).unwrap();
        let mut exec = Executor::new();
        // 100 ms of simulated time per firing.
        exec.every(
            "tick",
            Duration::from_millis(100),
            |fired: &mut Vec<u64>, ctx| {
                fired.push(ctx.now_ns());
                if fired.len() == 10 {
                    ctx.request_stop();
                }
                Ok(())
            },
        );
        let mut fired = Vec::new();
        ready_tx.send(()).unwrap();
        exec.run(rt, &mut fired).unwrap();
        fired
    });
    ready_rx.recv().unwrap();
    thread::sleep(Duration::from_millis(100));
    let started = Instant::now();
    // 1.2 s of simulated time in 50 ms steps, sent as fast as the receiver keeps up.
    for step in 1..=24u64 {
        clock
            .send(ClockTick {
                sim_time_ns: step * 50_000_000,
                real_time_factor: 10.0,
                ..Default::default()
            })
            .unwrap();
        thread::sleep(Duration::from_millis(5));
    }
    let fired = h.join().unwrap();
    assert!(
        started.elapsed() < Duration::from_millis(1000),
        "ran faster than real time"
    );
    assert_eq!(fired.len(), 10);
    for (i, t) in fired.iter().enumerate() {
        assert_eq!(
            *t,
            (i as u64 + 1) * 100_000_000,
            "firing {i} at sim time {t}"
        );
    }
}

#[test]
fn a_depth_image_round_trips_zero_copy_in_place() {
    let iso = IsolatedEnv::new("rth");
    let rt = Runtime::new(RuntimeOptions::new("cam", iso.env.clone())).unwrap();
    let (w, h) = (64u32, 48u32);
    let mut p = rt
        .slice_publisher::<DepthImage>("raw/depth", Qos::sized((w * h) as usize))
        .unwrap();
    let s = rt
        .slice_subscriber::<DepthImage>("raw/depth", Qos::default())
        .unwrap();
    let img = DepthImage {
        camera: CameraIntrinsics {
            width: w,
            height: h,
            fx_px: 50.0,
            fy_px: 50.0,
            cx_px: 32.0,
            cy_px: 24.0,
        },
        min_range_m: 0.5,
        max_range_m: 5.0,
        ..DepthImage::default()
    };
    let mut loan = p.loan(img).unwrap();
    loan.fill_with(|i| if i == 0 { f32::NAN } else { i as f32 * 0.001 });
    loan.send().unwrap();
    let got = s.receive().unwrap().unwrap();
    assert_eq!(got.payload().len(), (w * h) as usize);
    assert!(got.payload()[0].is_nan());
    assert_eq!(got.payload()[100], 0.1);
    assert_eq!(got.header().camera.width, w);
}

#[test]
fn stages_inside_a_callback_are_profiled_and_traced_as_their_own_entries() {
    use ipc_types::{ProfileReport, Span, SpanBatch};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let iso = IsolatedEnv::new("rtst");
    let watcher = Runtime::new(RuntimeOptions::new("watcher", iso.env.clone())).unwrap();
    let profiles = watcher
        .subscriber::<ProfileReport>(topics::PROFILE, topics::many_to_few())
        .unwrap();
    let traces = watcher
        .slice_subscriber::<SpanBatch>(topics::TRACE, topics::trace())
        .unwrap();
    let env = iso.env.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let stop_flag = stop.clone();
    let h = thread::spawn(move || {
        let rt = Runtime::new(RuntimeOptions::new("staged", env)).unwrap();
        let mut exec = Executor::new();
        exec.every("work", Duration::from_millis(20), move |_: &mut (), ctx| {
            ctx.stage("inner", || thread::sleep(Duration::from_millis(2)));
            if stop_flag.load(Ordering::Relaxed) {
                ctx.request_stop();
            }
            Ok(())
        });
        exec.run(rt, &mut ()).unwrap();
    });
    // Samples of a publisher that is gone cannot be read: collect while the service runs.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut profile = None;
    let mut spans: Vec<Span> = Vec::new();
    while Instant::now() < deadline && (profile.is_none() || spans.is_empty()) {
        while let Ok(Some(p)) = profiles.receive() {
            if p.service.as_str() == "staged" {
                profile = Some(p);
            }
        }
        while let Ok(Some(b)) = traces.receive() {
            if b.header().service.as_str() == "staged" {
                spans.extend_from_slice(b.payload());
            }
        }
        thread::sleep(Duration::from_millis(50));
    }
    stop.store(true, Ordering::Relaxed);
    h.join().unwrap();
    let p = profile.expect("a profile within 10 s");
    let entries = &p.entries[..p.entry_count as usize];
    let work = entries
        .iter()
        .position(|e| e.name.as_str() == "work")
        .unwrap();
    let inner = entries
        .iter()
        .position(|e| e.name.as_str() == "stage:inner")
        .expect("the stage has its own entry");
    assert!(entries[inner].count >= 10, "{:?}", entries[inner]);
    assert!(entries[inner].proc_p50_ns >= 2_000_000);
    // The stage is part of the callback that ran it.
    assert!(entries[work].proc_p50_ns >= entries[inner].proc_p50_ns);
    let inner_spans: Vec<_> = spans.iter().filter(|s| s.entry as usize == inner).collect();
    let work_spans: Vec<_> = spans.iter().filter(|s| s.entry as usize == work).collect();
    assert!(!inner_spans.is_empty());
    assert_eq!(inner_spans.len(), work_spans.len());
    // Each stage span lies inside the span of the callback that ran it.
    for (i, w) in inner_spans.iter().zip(&work_spans) {
        assert!(i.start_ns >= w.start_ns);
        assert!(i.start_ns + u64::from(i.dur_ns) <= w.start_ns + u64::from(w.dur_ns) + 1_000);
    }
}
