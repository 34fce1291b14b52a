//! `lashless::io::ipc::Waiter` on real iceoryx2 services in this process: a wake-up
//! consumes the notifications of the listeners that fired, a silent send wakes nobody,
//! and the deadline timer fires once per deadline. (What it saves in syscalls per tick is
//! measured in docs/benchmarks.md; here, what it must not break.)

#![allow(clippy::unwrap_used)]

use std::time::Duration;

use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, WaitStrategy};
use lashless::io::topics;
use lashless::wire::ReferenceSample;
use lashless_tests::{namespace, remove_iceoryx_files};

fn sample(tick: u64) -> ReferenceSample {
    ReferenceSample { tick, ..ReferenceSample::default() }
}

/// Three notified samples: one wake-up, all three read with `next`, and the next wait
/// finds nothing left to wake it — the waiter consumed the notifications once, so a
/// receiver read without `try_recv`'s drain does not wake its process again for nothing.
/// Then a silent sample: no wake-up, but there for the next read.
#[test]
fn a_wake_up_consumes_the_notifications_that_fired_and_a_silent_send_wakes_nobody() {
    let ns = namespace("waiter");
    {
        let ep = Endpoint::open(&ns, "waiter").unwrap();
        let topic = ep.topic::<topics::Reference>().unwrap();
        let rx = topic.receiver(LOOP_BUFFER).unwrap();
        let tx = topic.sender().unwrap();
        let waiter = ipc::Waiter::new(WaitStrategy::Event).unwrap();
        let _g = [waiter.attach(rx.listener()).unwrap(), waiter.attach_timer().unwrap()];
        for k in 0..3 {
            tx.send(sample(k)).unwrap();
        }
        assert!(waiter.wait(Duration::from_secs(5), || rx.has_samples()).unwrap());
        let read: Vec<u64> = std::iter::from_fn(|| rx.next().unwrap()).map(|s| s.tick).collect();
        assert_eq!(read, [0, 1, 2]);
        assert!(
            !waiter.wait(Duration::from_millis(20), || rx.has_samples()).unwrap(),
            "woken again by notifications already consumed"
        );
        tx.send_silent(sample(3)).unwrap();
        assert!(
            !waiter.wait(Duration::from_millis(20), || rx.has_samples()).unwrap(),
            "a silent sample woke the waiter"
        );
        assert_eq!(rx.next().unwrap().map(|s| s.tick), Some(3));
        assert_eq!(rx.next().unwrap(), None);
    }
    remove_iceoryx_files(&ns);
}

/// A sub-millisecond deadline is the timer's: the wait ends by it (fired), and so does
/// the next one — the timer that fired was consumed and is armed again, and one kept
/// across waits for the same deadline still fires.
#[test]
fn the_deadline_timer_ends_each_wait_on_its_deadline() {
    let waiter = ipc::Waiter::new(WaitStrategy::Event).unwrap();
    let _g = waiter.attach_timer().unwrap();
    for _ in 0..3 {
        assert!(waiter.wait(Duration::from_micros(300), || false).unwrap());
    }
    // A whole-millisecond wait needs no timer: nothing fires early.
    assert!(!waiter.wait(Duration::from_millis(2), || false).unwrap());
}
