//! Lashless core: the two-mass backlash plant, reference signals, the contact
//! controller's Bode design, the paper's compensator and the project's adaptive strategy,
//! the supervisor as pure state machines, metrics, the in-process simulator, wire types
//! and topic names. Equation numbers refer to Ling et al., "Robust Switching Control
//! Strategy for a Transmission System with Unknown Backlash"; the design is in
//! `docs/architecture.md`.
//!
//! # Layout
//!
//! Dependencies point down this list and there is no module cycle; the one upward use is
//! `config`'s of `design`, whose settings and check it holds.
//!
//! - **io and processes** — [`args`] (the processes' common command line), [`runtime`]
//!   (clock, stop signal, exit codes), [`ipc`] (iceoryx2 topics, waits, timers: the only
//!   module that touches the transport), [`topics`], [`wire`] (the samples on the wire).
//! - **analysis** — [`sim`] (the in-process simulator), [`metrics`], [`trace`],
//!   [`misses`] (deadline-miss patterns).
//! - **control** — [`supervisor`] (mode machine and the per-tick core), [`arbiter`]
//!   (which instance is in charge), [`control`] (the laws), [`landing`] (the adaptive
//!   traversal), [`gap`] (the online gap estimate), [`estimate`] (speeds), [`design`]
//!   (the contact controller's Bode design and its real-time form), [`watchdog`].
//! - **model and configuration** — [`config`] (every section and its validation),
//!   [`driver`], [`plant`], [`params`], [`mod@reference`].
//!
//! Only `args`, `runtime` and `ipc` have a clock, signals or a transport; everything else
//! is plain Rust that a test drives tick by tick.

pub mod arbiter;
pub mod args;
pub mod config;
pub mod control;
pub mod design;
pub mod driver;
pub mod estimate;
pub mod gap;
pub mod ipc;
pub mod landing;
pub mod metrics;
pub mod misses;
pub mod params;
pub mod plant;
pub mod reference;
pub mod runtime;
pub mod sim;
pub mod supervisor;
pub mod topics;
pub mod trace;
pub mod watchdog;
pub mod wire;
