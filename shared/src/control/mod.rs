//! Everything that decides a torque, as plain state machines stepped once per tick: the
//! laws ([`laws`]), the contact controller's offline Bode design ([`design`]), the
//! supervisor's mode machine and per-tick core ([`supervisor`]), which instance is in
//! charge ([`arbiter`]), the online gap estimate ([`gap`]), the adaptive traversal
//! ([`landing`]), the speed estimates ([`estimate`]) and the plant's command watchdog
//! ([`watchdog`]). Uses `model`, `config` and `wire`; no clock, no transport.

pub mod arbiter;
pub mod design;
pub mod estimate;
pub mod gap;
pub mod landing;
pub mod laws;
pub mod linear;
pub mod supervisor;
pub mod watchdog;
