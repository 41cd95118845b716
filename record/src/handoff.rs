//! The record's hand-off between two of its threads: a bounded lock-free
//! single-producer single-consumer queue (`rtrb`) whose producer, when it
//! finds the queue full, parks until the consumer has freed `refill`
//! entries and wakes it.
//!
//! One wake-up per refill, and none at all while there is room: the
//! producer makes no system call for the hand-off until the queue is full.
//! A producer polling with short sleeps instead would wake on the
//! consumer's core many times a millisecond, and a consumer at a lower nice
//! value would lose the core each time.
//!
//! A consumer that finds the queue empty parks itself for at most its own
//! time-out ([`Receiver::idle`]); the producer wakes it early once `wake`
//! entries wait (and its owner at the end, [`std::thread::Thread::unpark`]),
//! so that a sleeping consumer never leaves a long backlog to the end of the
//! flight, when it would be work nothing else overlaps.

use std::sync::atomic::{fence, AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::Thread;
use std::time::Duration;

/// Busy polls of a full queue before the producer parks.
const SPINS: u32 = 64;
/// Longest park of a full producer: a wake-up lost to a race costs at most this.
const PARK: Duration = Duration::from_millis(1);

/// What the two sides share: whether either waits, and which threads they are.
struct Room {
    waiting: AtomicBool,
    producer: Mutex<Option<Thread>>,
    sleeping: AtomicBool,
    consumer: Mutex<Option<Thread>>,
    capacity: usize,
    refill: usize,
    wake: usize,
}

/// Unpark the thread in `slot`, if any.
fn unpark(slot: &Mutex<Option<Thread>>) {
    if let Some(t) = slot.lock().unwrap_or_else(PoisonError::into_inner).as_ref() {
        t.unpark();
    }
}

/// The producing side.
pub(crate) struct Sender<T> {
    queue: rtrb::Producer<T>,
    room: Arc<Room>,
}

/// The consuming side.
pub(crate) struct Receiver<T> {
    queue: rtrb::Consumer<T>,
    room: Arc<Room>,
}

/// A queue of `capacity` entries whose full producer waits for `refill`
/// free ones, and whose sleeping consumer is woken once `wake` entries wait
/// (both `1 ..= capacity`).
pub(crate) fn channel<T>(capacity: usize, refill: usize, wake: usize) -> (Sender<T>, Receiver<T>) {
    let (tx, rx) = rtrb::RingBuffer::new(capacity);
    let room = Arc::new(Room {
        waiting: AtomicBool::new(false),
        producer: Mutex::new(None),
        sleeping: AtomicBool::new(false),
        consumer: Mutex::new(None),
        capacity,
        refill: refill.clamp(1, capacity),
        wake: wake.clamp(1, capacity),
    });
    let theirs = Arc::clone(&room);
    (
        Sender { queue: tx, room },
        Receiver {
            queue: rx,
            room: theirs,
        },
    )
}

impl<T> Sender<T> {
    /// Hand `v` over. A full queue is polled [`SPINS`] times, then the
    /// calling thread parks until `refill` entries are free. `Ok(true)`: it
    /// had to wait; `Err(v)`: `gone()` said the consumer has stopped.
    pub(crate) fn push(&mut self, v: T, gone: impl Fn() -> bool) -> Result<bool, T> {
        let mut v = match self.queue.push(v) {
            Ok(()) => {
                self.wake_consumer();
                return Ok(false);
            }
            Err(rtrb::PushError::Full(back)) => back,
        };
        let mut spins = 0u32;
        loop {
            if gone() {
                return Err(v);
            }
            if spins < SPINS {
                spins += 1;
                std::hint::spin_loop();
            } else {
                self.park();
            }
            v = match self.queue.push(v) {
                Ok(()) => return Ok(true),
                Err(rtrb::PushError::Full(back)) => back,
            };
        }
    }

    /// Wake a sleeping consumer once `wake` entries wait for it (one
    /// relaxed load otherwise: no fence on the producer's path, so a wake-up
    /// lost to a race costs at most the consumer's own time-out).
    #[inline]
    fn wake_consumer(&self) {
        let room = &self.room;
        if room.sleeping.load(Ordering::Relaxed)
            && room.capacity - self.queue.slots() >= room.wake
            && room.sleeping.swap(false, Ordering::SeqCst)
        {
            unpark(&room.consumer);
        }
    }

    /// Park until the consumer has made room for `refill` entries (or for
    /// [`PARK`] at most), after telling it who waits.
    fn park(&self) {
        let room = &self.room;
        *room.producer.lock().unwrap_or_else(PoisonError::into_inner) =
            Some(std::thread::current());
        room.waiting.store(true, Ordering::SeqCst);
        // Pairs with the fence in `Receiver::pop`: either the consumer sees
        // the flag, or this sees the room it made.
        fence(Ordering::SeqCst);
        if self.queue.slots() < room.refill {
            std::thread::park_timeout(PARK);
        }
        room.waiting.store(false, Ordering::SeqCst);
    }
}

impl<T> Receiver<T> {
    /// Hand at most `max` of the waiting entries, in order, to `f` where
    /// they lie in the queue (no copy), then free their slots, and wake a
    /// waiting producer once `refill` entries are free; how many there were.
    pub(crate) fn drain_with(&mut self, max: usize, mut f: impl FnMut(&T)) -> usize {
        let n = self.queue.slots().min(max);
        let Some(chunk) = self.queue.read_chunk(n).ok().filter(|_| n > 0) else {
            return 0;
        };
        let (a, b) = chunk.as_slices();
        a.iter().chain(b).for_each(&mut f);
        chunk.commit_all();
        self.wake_producer();
        n
    }

    /// Wake a waiting producer once `refill` entries are free.
    fn wake_producer(&self) {
        let room = &self.room;
        fence(Ordering::SeqCst);
        if room.waiting.load(Ordering::Relaxed)
            && room.capacity - self.queue.slots() >= room.refill
            && room.waiting.swap(false, Ordering::SeqCst)
        {
            unpark(&room.producer);
        }
    }

    /// Sleep for at most `timeout`, or until the producer has queued `wake`
    /// entries (or its owner unparks the thread).
    pub(crate) fn idle(&self, timeout: Duration) {
        let room = &self.room;
        *room.consumer.lock().unwrap_or_else(PoisonError::into_inner) =
            Some(std::thread::current());
        room.sleeping.store(true, Ordering::SeqCst);
        if self.queue.slots() < room.wake {
            std::thread::park_timeout(timeout);
        }
        room.sleeping.store(false, Ordering::SeqCst);
    }

    /// Whether the producer is gone and every entry was taken.
    pub(crate) fn is_done(&self) -> bool {
        self.queue.is_abandoned() && self.queue.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A slow consumer and a fast producer: every value arrives, in order,
    /// and the producer reports that it waited; taken one or a few at a
    /// time, in place (across the ring's wrap).
    #[test]
    fn a_full_queue_makes_the_producer_wait_and_loses_nothing() {
        for batch in [1, 3] {
            full_queue_with(batch);
        }
    }

    fn full_queue_with(batch: usize) {
        let (mut tx, mut rx) = channel::<u64>(16, 4, 4);
        let consumer = std::thread::spawn(move || {
            let mut got = Vec::new();
            loop {
                match rx.drain_with(batch, |v| got.push(*v)) {
                    0 if rx.is_done() => return got,
                    0 => rx.idle(Duration::from_millis(1)),
                    _ => std::thread::sleep(Duration::from_micros(20)),
                }
            }
        });
        let mut waits = 0;
        for v in 0..500u64 {
            if tx.push(v, || false).expect("consumer alive") {
                waits += 1;
            }
        }
        drop(tx);
        let got = consumer.join().expect("consumer");
        assert_eq!(got, (0..500).collect::<Vec<_>>(), "{batch} at a time");
        assert!(
            waits > 0,
            "a 16-entry queue never filled ({batch} at a time)"
        );
    }

    /// A consumer that stops leaves the producer with its value, not stuck.
    #[test]
    fn a_gone_consumer_gives_the_value_back() {
        let (mut tx, rx) = channel::<u8>(2, 1, 2);
        tx.push(1, || false).expect("room");
        tx.push(2, || false).expect("room");
        drop(rx);
        assert_eq!(tx.push(3, || true), Err(3));
    }
}
