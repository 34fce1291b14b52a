//! The process edge of Lashless, above the core crate `lashless`: what every process of
//! the loop and `lashctl` share and the core must not know — the common command line
//! ([`args`]: `--namespace`, `--config`, `--wait`, `--clock`), the wall clock, the stop
//! signal, logging and the exit codes of docs/architecture.md §6 ([`runtime`]).
//!
//! Library loops take a [`runtime::Clock`] and a stop flag, so tests drive the very same
//! loops; the decisions inside them take the time as a value (see [`runtime`]).

pub mod alloc;
pub mod args;
pub mod runtime;
pub mod set;
