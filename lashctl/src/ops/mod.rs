//! The operations commands: start a process set (`up`, and one per axis: `axes`), command a running one (`swap`,
//! `status`), check a plant driver (`check-driver`), identify a drive (`identify`), clean a
//! namespace (`cleanup`).

pub mod axes;
pub mod check_driver;
pub mod cleanup;
pub mod command;
pub mod identify;
pub mod up;
