//! Offline work on runs: the in-process simulator ([`sim`]), the metrics of
//! docs/architecture.md §5 ([`metrics`]), trace files ([`trace`]), deadline-miss
//! patterns ([`misses`]) and the critical path's timeline ([`profile`]). Uses the layers below and the simulated driver; no transport.

pub mod identify;
pub mod metrics;
pub mod misses;
pub mod profile;
pub mod sim;
pub mod trace;
