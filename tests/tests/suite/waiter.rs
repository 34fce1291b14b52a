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

/// A controller that finds a backlog of cycles (it fell behind: five sent while it
/// slept) answers every one, in order, and wakes the supervisor once for all of them —
/// not once per stale answer, which on a shared core keeps the loop behind. (At most
/// twice: its idle timeout may end a wait while the five are being sent.)
#[test]
fn a_controller_behind_answers_each_cycle_and_wakes_the_supervisor_once() {
    use lashless::wire::{CycleSample, Slot};
    use lashless_process::runtime::SystemClock;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};

    /// Stops the controller and removes the namespace's files, also when a check fails.
    struct Teardown(Arc<AtomicBool>, String);
    impl Drop for Teardown {
        fn drop(&mut self) {
            self.0.store(true, Ordering::SeqCst);
            remove_iceoryx_files(&self.1);
        }
    }
    let ns = namespace("behind");
    let cfg = lashless::config::scenario("nominal").unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let teardown = Teardown(stop.clone(), ns.clone());
    let controller = {
        let (cfg, stop) = (cfg.clone(), stop.clone());
        let opts = controller_proc::ControllerOptions {
            namespace: ns.clone(),
            slot: Slot::Contact,
            law: None,
            instance: "contact-a".into(),
            wait_for_peers: true,
            wait: WaitStrategy::Event,
        };
        std::thread::spawn(move || {
            controller_proc::run(&cfg, &opts, &SystemClock::default(), &stop).map(drop)
        })
    };
    {
        let ep = Endpoint::open(&ns, "behind").unwrap();
        let cycle_tx = ep.topic::<topics::Cycle>().unwrap().sender().unwrap();
        let control = ep.control_topic(Slot::Contact).unwrap();
        let control_rx = control.receiver(LOOP_BUFFER).unwrap();
        // A second subscriber whose listener only counts the controller's notifications.
        let counter = control.receiver(LOOP_BUFFER).unwrap();
        let waiter = ipc::Waiter::new(WaitStrategy::Event).unwrap();
        let _g = [waiter.attach(control_rx.listener()).unwrap(), waiter.attach_timer().unwrap()];
        let cycle = |tick| CycleSample { tick, ..CycleSample::default() };
        // Ticks of the answers read until `last` is among them (or `within` passes).
        let answers_until = |last: u64, within: Duration| {
            let mut ticks = Vec::new();
            let until = std::time::Instant::now() + within;
            while !ticks.contains(&last) && std::time::Instant::now() < until {
                while let Some(c) = control_rx.next().unwrap() {
                    ticks.push(c.tick);
                }
                if !ticks.contains(&last) {
                    waiter.wait(Duration::from_millis(20), || control_rx.has_samples()).unwrap();
                }
            }
            ticks
        };
        // Tick 0 until it is answered: the controller is up and subscribed.
        let mut up = Vec::new();
        for _ in 0..100 {
            cycle_tx.send(cycle(0)).unwrap();
            up = answers_until(0, Duration::from_millis(100));
            if up.contains(&0) {
                break;
            }
        }
        assert!(up.contains(&0), "the controller never answered cycle 0");
        let notified = |l: &ipc::Receiver<_>, within| {
            let n = l.listener().timed_wait(|_| {}, within).unwrap();
            n + l.listener().try_wait(|_| {}).unwrap()
        };
        assert!(notified(&counter, Duration::from_secs(5)) >= 1, "answer 0 woke nobody");
        while counter.next().unwrap().is_some() {}
        for k in 1..=5 {
            cycle_tx.send_silent(cycle(k)).unwrap();
        }
        cycle_tx.notify().unwrap();
        let ticks = answers_until(5, Duration::from_secs(10));
        assert_eq!(ticks, [1, 2, 3, 4, 5], "the answers to the backlog");
        // The last answer's notification may reach the counter after its sample.
        let notifications = notified(&counter, Duration::from_secs(5));
        assert!(
            (1..=2).contains(&notifications),
            "{notifications} notifications for five answers to one backlog"
        );
        stop.store(true, Ordering::SeqCst);
    }
    controller.join().unwrap().unwrap();
    drop(teardown);
}
