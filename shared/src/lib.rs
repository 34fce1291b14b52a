//! Lashless core: the two-mass backlash plant, reference signals, the contact
//! controller's Bode design, the paper's compensator and the project's adaptive strategy,
//! the supervisor as pure state machines, metrics, the in-process simulator, wire types,
//! topic names and the iceoryx2 transport. Equation numbers refer to Ling et al., "Robust Switching Control
//! Strategy for a Transmission System with Unknown Backlash"; the design is in
//! `docs/architecture.md`.
//!
//! # Layout
//!
//! Folders are layers; dependencies point down this list and there is no module cycle.
//!
//! - [`wire`] — the samples on the wire (`#[repr(C)]`, the field-by-field contract of
//!   docs/architecture.md §2). Plain data, used by every layer; depends on nothing.
//! - [`model`] — the plant ([`model::plant`]), its parameters ([`model::params`]) and
//!   the reference signals ([`model::reference`]).
//! - [`config`] — every section of a run configuration and its range checks
//!   ([`control::validate`] adds whether the contact design can be made).
//! - [`control`] — the laws, the contact controller's design and its real-time form,
//!   the supervisor, the arbiter, the gap estimate, the adaptive traversal, speed
//!   estimates, the plant's watchdog.
//! - [`io`] — the plant driver, topic names and iceoryx2 (the only module with a
//!   transport and timers).
//! - [`analysis`] — the in-process simulator, metrics, trace files, miss patterns.
//!
//! Everything below `io` is plain Rust that a test drives tick by tick: no clock, no
//! signals, no transport. The processes' command line, clock, stop signal and exit codes
//! are the `lashless-process` crate (`process/`), above this one. With the `clap`
//! feature, [`wire::Slot`] and [`config::LawKind`] are clap value enums.

// The field-table derive names this crate `::lashless`, inside it as well as outside.
extern crate self as lashless;

pub mod analysis;
pub mod config;
pub mod control;
pub mod files;
pub mod io;
pub mod model;
pub mod wire;
