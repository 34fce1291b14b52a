//! The edges of the core: the plant behind the [`driver::Driver`] trait (the simulated
//! drive, or a hardware driver), the loop's topic names ([`topics`]) and iceoryx2
//! ([`ipc`]: topics, waits, timers, the command service — the only module that touches
//! the transport), the heap allocations a loop process counts ([`heap`]) and the
//! per-tick stamps of a profiled run ([`profile`]).

pub mod driver;
pub mod heap;
pub mod ipc;
pub mod profile;
pub mod topics;
