//! The plant-driver interface and the simulated drive behind `plant-proc --driver sim`.
//!
//! A hardware driver is one more implementation of [`Driver`] (or a separate process
//! that publishes `sensor` and consumes `actuator` with the same wire types).

use crate::config::Config;
use crate::model::plant::{ContactMode, Plant, PlantError};
use crate::model::sensing::SensorModel;
use crate::wire::{FLAG_TRUTH, SensorSample};

/// What plant-proc needs from a drive: sample the encoders at a tick, apply a torque
/// over the following period.
pub trait Driver {
    /// Samples the drive at t_k = k·Ts. Real-time path.
    fn sense(&mut self, tick: u64) -> SensorSample;
    /// Applies `torque_nm` over [t_k, t_{k+1}) and advances to t_{k+1}. Real-time path.
    fn actuate(&mut self, torque_nm: f64);
}

/// The two-mass backlash model of eqs. (1)–(5), read through its encoders (counts,
/// noise, bus delay: `model::sensing`).
#[derive(Debug, Clone)]
pub struct SimDriver {
    plant: Plant,
    encoders: SensorModel,
    period_s: f64,
    applied: f64,
    /// (start, end, ticks) of a linear drift of the true half gap over the run.
    drift: Option<(f64, f64, u64)>,
}

impl SimDriver {
    /// The simulated drive of the run configuration, at rest.
    pub fn new(cfg: &Config) -> Result<Self, PlantError> {
        let plant = Plant::new(cfg.plant.params(), cfg.plant.integrator(), cfg.timing.period_s)?;
        Ok(Self {
            plant,
            encoders: SensorModel::new(cfg.plant.sensing()),
            period_s: cfg.timing.period_s,
            applied: 0.0,
            drift: cfg
                .plant
                .backlash_drift_to_rad
                .zip(cfg.timing.ticks())
                .map(|(to, ticks)| (cfg.plant.backlash_rad, to, ticks.max(1))),
        })
    }

    /// The underlying plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }
}

impl Driver for SimDriver {
    fn sense(&mut self, tick: u64) -> SensorSample {
        if let Some((from, to, ticks)) = self.drift {
            // The same law as `PlantSection::backlash_at`, per tick.
            let fraction = (tick as f64 / ticks as f64).min(1.0);
            self.plant.set_backlash(from + (to - from) * fraction);
        }
        let s = self.plant.state();
        // Once per tick, in tick order (the noise and the delay line advance with it).
        let [theta_m, theta_l] = self.encoders.read(s.theta_m, s.theta_l);
        SensorSample {
            tick,
            t: tick as f64 * self.period_s,
            theta_m,
            theta_l,
            truth_theta_m: s.theta_m,
            truth_theta_l: s.theta_l,
            truth_omega_m: s.omega_m,
            truth_omega_l: s.omega_l,
            truth_shaft_torque: self.plant.shaft_torque(),
            applied_torque: self.applied,
            deadline_misses: 0,
            truth_contact: match self.plant.mode() {
                ContactMode::Gap => 0,
                ContactMode::Positive => 1,
                ContactMode::Negative => -1,
            },
            flags: FLAG_TRUTH,
        }
    }

    fn actuate(&mut self, torque_nm: f64) {
        self.applied = torque_nm;
        self.plant.step(torque_nm);
    }
}
