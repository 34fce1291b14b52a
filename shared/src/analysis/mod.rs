//! Offline work on runs: the in-process simulator ([`sim`]), the metrics of
//! docs/architecture.md §5 ([`metrics`]), trace files ([`trace`]) and deadline-miss
//! patterns ([`misses`]). Uses the layers below and the simulated driver; no transport.

pub mod identify;
pub mod metrics;
pub mod misses;
pub mod sim;
pub mod trace;
