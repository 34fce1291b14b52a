//! The heap allocations of a run's steady state (docs/architecture.md §3, "No
//! allocation per tick"): every loop binary installs [`CountingAllocator`], and its run
//! notes each tick in a [`SteadyState`], which reports at the end how many allocations
//! its steady state made — Lashless's own and the transport's apart ([`lashless::io::heap`]). The suite holds
//! Lashless's own to zero in every loop process.

pub use lashless::io::heap::CountingAllocator;
use lashless::io::heap::{allocations, transport_allocations, transport_sends};

/// The tick from which a run counts as steady: start-up (peers joining, page faults,
/// the first traversal from the middle of the gap, buffers reaching their size) is over.
pub const STEADY_FROM: u64 = 1000;

/// (tick, all allocations, the transport's, its sends) at a noted tick.
type Mark = (u64, u64, u64, u64);

/// What a steady state allocated over a range of ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Allocations {
    /// First and last tick of the range.
    pub ticks: (u64, u64),
    /// Allocations of Lashless's own code.
    pub own: u64,
    /// Allocations inside the transport's sends (iceoryx2's loans).
    pub transport: u64,
    /// Samples sent.
    pub sends: u64,
}

/// The allocations of a run's steady state, noted once per tick on the real-time path.
#[derive(Debug, Clone, Copy, Default)]
pub struct SteadyState {
    /// When the steady state began.
    start: Option<Mark>,
    /// The last tick noted, and the one before it.
    last: Option<Mark>,
    before_last: Option<Mark>,
}

impl SteadyState {
    /// Nothing noted yet.
    pub fn new() -> SteadyState {
        SteadyState::default()
    }

    /// Notes that the work of tick `k` is done. Real-time path: two atomic loads.
    pub fn tick(&mut self, k: u64) {
        if k < STEADY_FROM {
            return;
        }
        let now = (k, allocations(), transport_allocations(), transport_sends());
        match self.last {
            Some((t, ..)) if t == k => {}
            Some((t, ..)) if k < t => {
                // A new run (the plant restarted): count from its steady state again.
                *self = SteadyState::default();
            }
            last => self.before_last = last,
        }
        self.start.get_or_insert(now);
        self.last = Some(now);
    }

    /// The allocations from the first steady tick to the last but one (the end of a run
    /// allocates by design); `None` before the run had two ticks after [`STEADY_FROM`].
    pub fn allocations(&self) -> Option<Allocations> {
        let (from, all_a, tr_a, sends_a) = self.start?;
        let (to, all_b, tr_b, sends_b) = self.before_last.filter(|b| b.0 > from)?;
        let transport = tr_b - tr_a;
        Some(Allocations {
            ticks: (from, to),
            own: (all_b - all_a) - transport,
            transport,
            sends: sends_b - sends_a,
        })
    }

    /// Logs the count — `steady state: N heap allocations of our own in ticks A..=B
    /// (M in the transport's S sends)` — what the suite reads from every loop process's
    /// log.
    pub fn report(&self) {
        match self.allocations() {
            Some(a) => tracing::info!(
                "steady state: {} heap allocations of our own in ticks {}..={} ({} in the transport's {} sends)",
                a.own,
                a.ticks.0,
                a.ticks.1,
                a.transport,
                a.sends
            ),
            None => tracing::info!("steady state: not reached (tick {STEADY_FROM} is its start)"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_steady_state_counts_from_its_first_tick_to_the_last_but_one() {
        let mut s = SteadyState::new();
        for k in 0..STEADY_FROM + 10 {
            s.tick(k);
            s.tick(k); // a second wake-up in the same tick changes nothing
        }
        let a = s.allocations().expect("reached");
        assert_eq!(a.ticks, (STEADY_FROM, STEADY_FROM + 8));
        // This test binary has no counting allocator: nothing counted.
        assert_eq!((a.own, a.transport, a.sends), (0, 0, 0));
        // A restarted run counts afresh.
        s.tick(5);
        assert_eq!(s.allocations().map(|a| a.ticks.0), Some(STEADY_FROM));
        s.tick(STEADY_FROM);
        s.tick(STEADY_FROM + 1);
        assert_eq!(s.allocations(), None, "a new run needs two ticks after its start");
    }
}
