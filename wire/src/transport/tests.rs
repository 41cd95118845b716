use super::*;
use crate::wire::{CommandMsg, Header, TelemetryMsg, TickMsg};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

fn run_id() -> u64 {
    static N: AtomicU64 = AtomicU64::new(0);
    unique_run_id() ^ (N.fetch_add(1, Ordering::Relaxed) << 32)
}

#[test]
fn wait_strategy_parses() {
    assert_eq!("block".parse::<WaitStrategy>(), Ok(WaitStrategy::Block));
    assert_eq!("spin".parse::<WaitStrategy>(), Ok(WaitStrategy::Spin));
    assert_eq!("yield".parse::<WaitStrategy>(), Ok(WaitStrategy::Yield));
    for w in ["block", "spin", "yield", "hybrid:20"] {
        assert_eq!(
            w.parse::<WaitStrategy>().map(|s| s.to_string()),
            Ok(w.into())
        );
    }
    assert_eq!(
        "hybrid:20".parse::<WaitStrategy>(),
        Ok(WaitStrategy::Hybrid { spin_ns: 20_000 })
    );
    assert!("hybrid:x".parse::<WaitStrategy>().is_err());
    assert!("nap".parse::<WaitStrategy>().is_err());
}

#[test]
fn pubsub_round_trip_and_clean_after_drop() {
    for event in WakeEvent::ALL {
        round_trip_and_clean_after_drop(event);
    }
}

/// Every wait strategy over `event`'s service type; nothing left after the drop.
fn round_trip_and_clean_after_drop(event: WakeEvent) {
    let run = run_id();
    {
        let node = Node::new(run, "test", event).unwrap();
        assert_eq!(node.event(), event);
        let _services = node.create_services(&RunLimits::default()).unwrap();
        let out = node.outbox::<TickMsg>().unwrap();
        let inbox = node.inbox::<TickMsg>().open().unwrap();
        assert!(!leftovers(run).is_empty(), "resources visible while alive");
        for strategy in [
            WaitStrategy::Block,
            WaitStrategy::Spin,
            WaitStrategy::Yield,
            WaitStrategy::Hybrid { spin_ns: 1000 },
            WaitStrategy::Ahead {
                lead_ns: 50_000,
                period_ns: 1_000_000,
            },
        ] {
            for tick in 0..20u64 {
                let msg = TickMsg {
                    header: Header::new(wire::who::ORCHESTRATOR, run, tick, tick as f64 * 0.01),
                    kind: wire::tick_kind::STEP,
                    reserved: 0,
                    arg: [1.0, 2.0, 3.0, 4.0],
                };
                assert_eq!(out.send(msg).unwrap().delivered, 1);
                let got = inbox
                    .recv(strategy, Some(Instant::now() + Duration::from_secs(2)))
                    .unwrap()
                    .expect("sample");
                assert_eq!(got.header.tick, tick);
                assert_eq!(got.header.protocol, wire::PROTOCOL_VERSION);
                assert!(got.header.publish_ns > 0);
                assert_eq!(got.arg, msg.arg);
            }
        }
        // Deadline without sample.
        let t0 = Instant::now();
        let none = inbox
            .recv(WaitStrategy::Block, Some(t0 + Duration::from_millis(20)))
            .unwrap();
        assert!(none.is_none());
        assert!(t0.elapsed() >= Duration::from_millis(20));
    }
    let left = leftovers(run);
    assert!(left.is_empty(), "leftovers after drop: {left:#?}");
    // Tests run one at a time: the domain is idle now, leave /dev/shm empty.
    release_idle_domain();
}

#[test]
fn services_admit_exactly_the_runs_processes_and_observers_apart() {
    let run = run_id();
    {
        let owner = Node::new(run, "orchestrator", WakeEvent::Socket).unwrap();
        let _services = owner.create_services(&RunLimits::default()).unwrap();
        let ticks = owner.outbox::<TickMsg>().unwrap();
        let plant = Node::new(run, "plant", WakeEvent::Socket).unwrap();
        let _inbox = plant.inbox::<TickMsg>().open().unwrap();
        // tick: the orchestrator and the plant, nobody else.
        let foreign = Node::new(run, "foreign", WakeEvent::Socket).unwrap();
        let e = foreign
            .inbox::<TickMsg>()
            .open()
            .err()
            .expect("a third node is refused");
        assert!(
            e.to_string().contains("telemetry"),
            "the refusal names the way in: {e}"
        );
        // Observers have their own lossy service: a full queue never fails the sender.
        let telemetry = owner.outbox::<TelemetryMsg>().unwrap();
        let watch = foreign.inbox::<TelemetryMsg>().open().unwrap();
        for tick in 0..(2 * OBSERVER_BUFFER) as u64 {
            let mut m = TelemetryMsg::default();
            m.header.tick = tick;
            telemetry.send(m).expect("lossy send never overflows");
        }
        let first = watch.try_recv().unwrap().expect("queued");
        assert_eq!(
            first.header.tick, OBSERVER_BUFFER as u64,
            "oldest overwritten"
        );
        drop(ticks);
    }
    assert!(leftovers(run).is_empty());
    release_idle_domain();
}

#[test]
fn overflow_is_reported_not_overwritten() {
    let run = run_id();
    {
        let node = Node::new(run, "test", WakeEvent::Socket).unwrap();
        let _services = node.create_services(&RunLimits::default()).unwrap();
        let out = node.outbox::<CommandMsg>().unwrap();
        let inbox = node.inbox::<CommandMsg>().open().unwrap();
        let mut msg = CommandMsg::default();
        for tick in 0..SUBSCRIBER_BUFFER as u64 {
            msg.header.tick = tick;
            out.send(msg).unwrap();
        }
        msg.header.tick = 999;
        let e = out.send(msg).unwrap_err();
        assert!(
            matches!(
                e,
                TransportError::Overflow {
                    delivered: 0,
                    subscribers: 1,
                    ..
                }
            ),
            "{e}"
        );
        // The queued samples are intact and in order; the overflowing one is absent.
        for tick in 0..SUBSCRIBER_BUFFER as u64 {
            assert_eq!(inbox.try_recv().unwrap().unwrap().header.tick, tick);
        }
        assert!(inbox.try_recv().unwrap().is_none());
    }
    assert!(leftovers(run).is_empty());
    release_idle_domain();
}

/// Same layout as `TickMsg`, but the type identity of another protocol version.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("quadpipe.v0.TickMsg")]
struct OldTickMsg {
    header: Header,
    kind: u32,
    reserved: u32,
    arg: [f64; 4],
}

#[test]
fn version_mismatch_is_refused() {
    let run = run_id();
    {
        let node = Node::new(run, "test", WakeEvent::Socket).unwrap();
        let _services = node.create_services(&RunLimits::default()).unwrap();
        let _current = node.outbox::<TickMsg>().unwrap();
        let name = wire::service_name(run, Topic::Tick);
        let err = on_event!(&node.node, |n| open_pubsub::<_, OldTickMsg>(n, &name)
            .map(|_| ()))
        .expect_err("must be refused");
        // iceoryx2's own error is kept, typed, as the source.
        assert!(
            matches!(
                err,
                TransportError::Open {
                    source: PublishSubscribeOpenError::IncompatibleTypes,
                    ..
                }
            ),
            "{err:?}"
        );
        let source = std::error::Error::source(&err).expect("a source");
        assert_eq!(
            source.downcast_ref::<PublishSubscribeOpenError>(),
            Some(&PublishSubscribeOpenError::IncompatibleTypes)
        );
        let text = err.to_string();
        eprintln!("version mismatch error: {text}");
        assert!(text.contains("IncompatibleTypes"), "{text}");
        assert!(text.contains("quadpipe.v0.TickMsg"), "{text}");
        assert!(text.contains(&name), "{text}");
    }
    assert!(leftovers(run).is_empty());
    release_idle_domain();
}

/// A notification reaches the receiver's listener with either event (the
/// wake-up a blocked receiver sleeps for), one per sample sent with notify
/// on and none with notify off: counted on the listener, not timed.
#[test]
fn each_notified_sample_reaches_the_listener_with_either_event() {
    for event in WakeEvent::ALL {
        let run = run_id();
        {
            let owner = Node::new(run, "orchestrator", event).unwrap();
            let _services = owner.create_services(&RunLimits::default()).unwrap();
            let mut out = owner.outbox::<TickMsg>().unwrap();
            let plant = Node::new(run, "plant", event).unwrap();
            let inbox = plant.inbox::<TickMsg>().open().unwrap();
            assert_eq!(inbox.take_wakeups().unwrap(), 0, "{event}: none yet");
            for tick in 0..3 {
                out.send(TickMsg {
                    header: Header::new(wire::who::ORCHESTRATOR, run, tick, 0.0),
                    ..Default::default()
                })
                .unwrap();
            }
            assert_eq!(inbox.take_wakeups().unwrap(), 3, "{event}: one per sample");
            out.set_notify(false);
            out.send(TickMsg {
                header: Header::new(wire::who::ORCHESTRATOR, run, 3, 0.0),
                ..Default::default()
            })
            .unwrap();
            assert_eq!(inbox.take_wakeups().unwrap(), 0, "{event}: notify off");
            let ticks: Vec<u64> = std::iter::from_fn(|| inbox.try_recv().unwrap())
                .map(|m| m.header.tick)
                .collect();
            assert_eq!(ticks, [0, 1, 2, 3], "{event}");
        }
        let left = leftovers(run);
        assert!(left.is_empty(), "{event}: leftovers after drop: {left:#?}");
    }
    release_idle_domain();
}

#[test]
fn the_ahead_window_follows_the_upstream_phase() {
    use super::ports::ahead_window;
    let (lead, period) = (100_000, 1_000_000);
    // Not settled, or no sample yet: block.
    assert_eq!(ahead_window(0, 5, lead, period), None);
    assert_eq!(ahead_window(1_000, 5, 0, period), None);
    assert_eq!(ahead_window(1_000, 5, lead, 0), None);
    // Right after the last sample (published at 10 ms): the window opens
    // 0.9 ms later and closes 1.2 ms later.
    let last = 10_000_000;
    assert_eq!(
        ahead_window(last, last, lead, period),
        Some((900_000, 1_200_000))
    );
    // A receiver that took its sample late (0.5 ms after its publish) still
    // wakes for the next one's due time, not one period after its own lateness.
    assert_eq!(
        ahead_window(last, last + 500_000, lead, period),
        Some((400_000, 700_000))
    );
    // Inside the window: open; past it: both 0 (block).
    assert_eq!(
        ahead_window(last, last + 950_000, lead, period),
        Some((0, 250_000))
    );
    assert_eq!(
        ahead_window(last, last + 2_000_000, lead, period),
        Some((0, 0))
    );
}

#[test]
fn an_ahead_wait_wakes_for_a_sample_that_comes_before_its_window() {
    for event in WakeEvent::ALL {
        let run = run_id();
        let node = Node::new(run, "test", event).unwrap();
        let _services = node.create_services(&RunLimits::default()).unwrap();
        let inbox = node.inbox::<TickMsg>().open().unwrap();
        let sender = std::thread::spawn(move || {
            let node = Node::new(run, "sender", event).unwrap();
            let out = node.outbox::<TickMsg>().unwrap();
            while out.subscribers() == 0 {
                std::thread::sleep(Duration::from_millis(1));
            }
            for tick in 0..2u64 {
                let msg = TickMsg {
                    header: Header::new(wire::who::ORCHESTRATOR, run, tick, 0.0),
                    ..Default::default()
                };
                out.send(msg).unwrap();
                std::thread::sleep(Duration::from_millis(30));
            }
        });
        // Due one minute after the first sample: the second, 30 ms after
        // the first, must end the wait (the event wakes the block phase)
        // long before the window or the 10 s deadline.
        let ahead = WaitStrategy::Ahead {
            lead_ns: 1_000_000,
            period_ns: 60_000_000_000,
        };
        let limit = Some(Instant::now() + Duration::from_secs(10));
        let first = inbox.recv(ahead, limit).unwrap().expect("first sample");
        let t0 = Instant::now();
        let second = inbox.recv(ahead, limit).unwrap().expect("second sample");
        assert_eq!((first.header.tick, second.header.tick), (0, 1), "{event}");
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "{event}: {:?}",
            t0.elapsed()
        );
        sender.join().unwrap();
    }
}

/// The run id (hex) the child half of
/// [`a_dead_futex_listener_is_removed_by_the_clean_up`] creates its node in.
const DEAD_LISTENER_RUN: &str = "QUADPIPE_TEST_DEAD_LISTENER_RUN";

/// Not a test: the child process of
/// [`a_dead_futex_listener_is_removed_by_the_clean_up`], run by it with
/// `--ignored`. A futex-event node with a listener, then `_exit` (as a
/// SIGKILL would end it: nothing dropped, everything left behind).
#[test]
#[ignore = "the child half of a_dead_futex_listener_is_removed_by_the_clean_up"]
fn child_leaves_a_futex_listener_behind() {
    let run = std::env::var(DEAD_LISTENER_RUN).expect("run by its parent test");
    let run = u64::from_str_radix(&run, 16).expect("hex run id");
    let node = Node::new(run, "dying", WakeEvent::Futex).unwrap();
    let _services = node.create_services(&RunLimits::default()).unwrap();
    let _inbox = node.inbox::<TickMsg>().open().unwrap();
    // SAFETY: ends the process at once, as a kill would.
    unsafe { libc::_exit(0) };
}

/// A process of a futex-event run killed with its listener open leaves the
/// listener's semaphore segments; iceoryx2 removes a dead node's listener
/// events only with the cleaning node's own service type, so the clean-up
/// must remove them by the dead pid (seen: 17 `iox2_*.event_mgmt` left in
/// /dev/shm by futex runs that failed under contention).
#[test]
fn a_dead_futex_listener_is_removed_by_the_clean_up() {
    let run = run_id();
    let exe = std::env::current_exe().expect("the test binary");
    let mut child = std::process::Command::new(exe)
        .args([
            "--ignored",
            "--exact",
            "transport::tests::child_leaves_a_futex_listener_behind",
        ])
        .env(DEAD_LISTENER_RUN, format!("{run:x}"))
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("spawn the child");
    let pid = child.id();
    assert!(child.wait().expect("child status").success());
    let pids = super::clean::listener_event_pids::<Futex>;
    assert!(
        pids().contains(&pid),
        "the dead child's listener event exists"
    );
    cleanup_dead_nodes();
    assert!(!pids().contains(&pid), "its listener event is removed");
    let left = leftovers(run);
    assert!(left.is_empty(), "leftovers of the dead run: {left:#?}");
}
