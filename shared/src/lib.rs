//! Lashless core: the two-mass backlash plant, reference signals, the contact
//! controller's Bode design, the paper's compensator and supervisor as pure state
//! machines, metrics, the in-process simulator, wire types and topic names.
//!
//! Everything here is plain Rust with no clock and no signal handling; only [`ipc`]
//! touches iceoryx2 beyond the wire-type derives. Equation numbers refer to Ling et al.,
//! "Robust Switching Control Strategy for a Transmission System with Unknown Backlash".

pub mod arbiter;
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
