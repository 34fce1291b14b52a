//! The offline commands: runs in one process and what they write (sim, sweep, figures,
//! design, replay-plant, scenario, metrics, plot). No loop, no shared memory.

pub mod design;
pub mod figures;
pub mod replay;
pub mod sim;
pub mod sweep;
pub mod trace;
pub mod tune;
