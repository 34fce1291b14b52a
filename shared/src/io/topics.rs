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

/// The longest namespace, bytes. iceoryx2 0.10 wakes listeners through Unix datagram
/// sockets named `<root>/<prefix><listener id>.event`: root `/tmp/iceoryx2/` (14 bytes),
/// prefix `lashless_<ns>_` (10 + ns), a listener id printed in decimal (a u128: up to 39
/// digits) and `.event` (6), and a socket path must fit `sun_path`, 108 bytes with its
/// NUL: 14 + 10 + ns + 39 + 6 ≤ 107 leaves 38. (Longer ones worked or failed by the luck
/// of the id's digits: 48 bytes failed on `control/backlash` with ResourceCreationFailed.)
pub const MAX_NAMESPACE_LEN: usize = 38;

/// Checks a namespace: 1–[`MAX_NAMESPACE_LEN`] characters of `[A-Za-z0-9_-]`, so it is
/// safe in service names, in file-name prefixes and in iceoryx2's socket paths.
pub fn validate_namespace(ns: &str) -> Result<(), String> {
    let ok = !ns.is_empty()
        && ns.len() <= MAX_NAMESPACE_LEN
        && ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(format!(
            "namespace {:?} is invalid: use 1-{MAX_NAMESPACE_LEN} characters from A-Z, a-z, 0-9, '-' and '_'",
            crate::files::clipped(ns)
        ))
    }
}
