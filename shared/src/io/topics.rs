//! Topic (service) names. Every loop lives under `lashless/<namespace>/`.
//!
//! | topic | publisher | subscribers |
//! |---|---|---|
//! | `sensor` | plant-proc or a hardware driver | supervisor, reference-proc, monitors |
//! | `reference` | reference-proc | supervisor, monitors |
//! | `cycle` | supervisor-proc | every controller-proc, monitors |
//! | `control/contact`, `control/backlash` | every controller instance of the slot | supervisor, monitors |
//! | `actuator` | supervisor-proc | plant-proc or the driver, monitors |
//! | `events` | supervisor-proc, plant-proc | monitors, launch.sh's recorder |
//!
//! Each pub-sub topic has an event service of the same name that the publisher
//! notifies after every send, so consumers sleep in a WaitSet instead of polling.

use crate::wire::Slot;

/// Plant → supervisor, reference: encoder angles (and truth) at tick k.
pub const SENSOR: &str = "sensor";
/// Reference-proc → supervisor: θr at tick k.
pub const REFERENCE: &str = "reference";
/// Supervisor → controllers: the per-tick controller input.
pub const CYCLE: &str = "cycle";
/// Supervisor → plant: the motor torque for tick k.
pub const ACTUATOR: &str = "actuator";
/// Supervisor and plant → monitors: noteworthy happenings.
pub const EVENTS: &str = "events";

/// Controllers of `slot` → supervisor.
pub fn control(slot: Slot) -> &'static str {
    match slot {
        Slot::Contact => "control/contact",
        Slot::Backlash => "control/backlash",
    }
}

/// Every loop topic, in data-flow order (for monitors and cleanup).
pub const ALL: [&str; 7] =
    [SENSOR, REFERENCE, CYCLE, "control/contact", "control/backlash", ACTUATOR, EVENTS];

/// The full service name of `topic` in `namespace`: `lashless/<namespace>/<topic>`.
pub fn service_name(namespace: &str, topic: &str) -> String {
    format!("lashless/{namespace}/{topic}")
}

/// Checks a namespace: 1–64 characters of `[A-Za-z0-9_-]`, so it is safe both in
/// service names and in file-name prefixes.
pub fn validate_namespace(ns: &str) -> Result<(), String> {
    let ok = !ns.is_empty()
        && ns.len() <= 64
        && ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "namespace {ns:?} is invalid: use 1-64 characters from A-Z, a-z, 0-9, '-' and '_'"
        ))
    }
}
