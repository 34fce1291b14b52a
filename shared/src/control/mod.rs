//! Everything that decides a torque, as plain state machines stepped once per tick: the
//! laws ([`laws`]), the contact controller's offline Bode design ([`design`]), the
//! supervisor's mode machine and per-tick core ([`supervisor`]), which instance is in
//! charge ([`arbiter`]), the online gap estimate ([`gap`]), the adaptive traversal
//! ([`landing`]), the speed estimates ([`estimate`]), the prediction across the drive's delay
//! ([`observe`]) and the plant's command watchdog
//! ([`watchdog`]). Uses `model`, `config` and `wire`; no clock, no transport.

pub mod arbiter;
pub mod design;
pub mod estimate;
pub mod gap;
pub mod landing;
pub mod laws;
pub mod linear;
pub mod observe;
pub mod supervisor;
pub mod tick;
pub mod watchdog;

use crate::config::{Config, ConfigError};

/// Whether `cfg` can be run: every section in range ([`Config::validate`]) and a contact
/// design its `[contact]` specification can give for its plant and period (the design is
/// made here, a layer above the configuration, so `config` knows nothing of it).
///
/// # Errors
/// The first offending value, naming its key.
pub fn validate(cfg: &Config) -> Result<(), ConfigError> {
    cfg.validate()?;
    design::design_contact_controller(&cfg.model_params(), &cfg.contact, cfg.timing.period_s)
        .map_err(|e| ConfigError::value("contact", "(design)", &e.to_string()))?;
    Ok(())
}
