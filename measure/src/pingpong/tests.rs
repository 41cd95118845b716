//! The ping-pong's plan and stamps, and its sender and relays live.

use std::time::{Duration, Instant};

use quad_wire::transport::{self, WaitStrategy, WakeEvent};
use quad_wire::wire::{who, CommandMsg, Header, MeasurementMsg, TickMsg};

use super::*;

#[test]
fn a_plan_ends_at_its_count_its_time_or_after_its_minimum() {
    let now = Instant::now();
    let p = Plan::within(3, Duration::from_secs(60));
    assert!(p.more(0, now) && p.more(2, now));
    assert!(!p.more(3, now), "three rounds at most");
    let late = now + Duration::from_secs(61);
    assert!(!p.more(0, late), "the budget is spent");
    let p = Plan {
        max_rounds: u64::MAX,
        until: now,
        min_rounds: 10,
        hard_until: now + Duration::from_secs(1),
        pace: None,
    };
    assert!(p.more(9, now), "past `until`, short of the minimum");
    assert!(!p.more(10, now), "the minimum done");
    assert!(
        !p.more(0, now + Duration::from_secs(2)),
        "past `hard_until`"
    );
}

#[test]
fn a_round_reads_its_hops_from_both_clocks() {
    let mut answer = Header::new(who::CONTROLLER, 1, 0, 0.0);
    answer.recv_ns = 1_500;
    answer.publish_ns = 1_700;
    let r = Round {
        k: 0,
        began: Instant::now(),
        sent_ns: 1_000,
        answer,
        back_ns: 2_000,
    };
    assert_eq!(r.hops(), [500, 300]);
    assert_eq!(r.round_ns(), 1_000);
    // Clocks that do not agree give 1 ns, never an underflow.
    answer.recv_ns = 900;
    let skewed = Round { answer, ..r };
    assert_eq!(skewed.hops()[0], 1);
}

fn patience() -> Patience {
    Patience {
        connect: Duration::from_secs(10),
        answer: Duration::from_secs(10),
        relay: Duration::from_secs(10),
    }
}

/// One relay on a thread answers every tick with a command of the same
/// tick, stamped with its arrival.
#[test]
fn a_relay_thread_answers_every_tick() {
    let block = Side {
        core: None,
        wait: WaitStrategy::Block,
    };
    let sides = Sides {
        ping: block,
        pong: block,
        event: WakeEvent::Socket,
    };
    let mut ticks = Vec::new();
    let ran = in_thread(
        "pingpong-test",
        sides,
        patience(),
        (40, Duration::from_secs(60)),
        |r| {
            assert!(r.answer.recv_ns >= r.sent_ns && r.back_ns >= r.answer.publish_ns);
            assert_eq!(r.answer.stage, who::CONTROLLER);
            ticks.push(r.answer.tick);
            Ok::<(), PingError>(())
        },
    )
    .expect("ping-pong");
    assert_eq!(ran.rounds, 40);
    assert_eq!(ticks, (0..40).collect::<Vec<u64>>());
}

/// Two relays in a chain: the STOP goes round and comes back, and the
/// relays end.
#[test]
fn the_stop_goes_round_a_chain_of_relays() {
    let run_id = transport::unique_run_id();
    let ping = Ping::open(run_id, "chain-test-ping", WakeEvent::Socket).expect("ping");
    let first = std::thread::spawn(move || {
        Relay::<TickMsg, MeasurementMsg>::open(
            run_id,
            "chain-test-a",
            WakeEvent::Socket,
            who::PLANT,
        )
        .expect("relay a")
        .serve(WaitStrategy::Block, Duration::from_secs(10))
    });
    let second = std::thread::spawn(move || {
        Relay::<MeasurementMsg, CommandMsg>::open(
            run_id,
            "chain-test-b",
            WakeEvent::Socket,
            who::CONTROLLER,
        )
        .expect("relay b")
        .serve(WaitStrategy::Block, Duration::from_secs(10))
    });
    // Each relay opens its input before its output: both ends attached
    // to the sender means the whole chain is.
    ping.connect(Duration::from_secs(10)).expect("connected");
    let ran = ping
        .rounds(
            &Plan::within(10, Duration::from_secs(60)),
            WaitStrategy::Block,
            Duration::from_secs(10),
            |r| {
                assert_eq!(r.answer.tick, r.k);
                Ok::<(), PingError>(())
            },
        )
        .expect("rounds");
    assert_eq!(ran.rounds, 10);
    ping.stop_and_drain(WaitStrategy::Block, Duration::from_secs(10))
        .expect("the STOP came back");
    first
        .join()
        .expect("relay a")
        .expect("relay a ended at the STOP");
    second
        .join()
        .expect("relay b")
        .expect("relay b ended at the STOP");
    drop(ping);
    let left = transport::leftovers(run_id);
    assert!(left.is_empty(), "left behind: {left:?}");
}
