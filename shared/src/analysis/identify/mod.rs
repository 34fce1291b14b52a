//! Commissioning: identifying the drive train from data (`lashctl identify`). [`excite`]
//! designs the motion that shows every parameter, [`fit`] estimates them from any record
//! of torques and encoder readings, online or from a trace.

pub mod excite;
pub mod fit;

#[cfg(test)]
mod tests;

use crate::config::{self, Config};
use crate::io::driver::{Driver, SimDriver};
use crate::model::sensing::SplitMix64;
use excite::{Excitation, ExciteSpec, Runaway};
use fit::Record;

/// Runs the excitation of `spec` against `driver` in process (the drive paced by the
/// excitation, as lockstep): the record, or why it stopped the drive.
pub fn excite_in_process(
    driver: &mut SimDriver,
    spec: ExciteSpec,
) -> Result<Record, (Runaway, Record)> {
    let mut exc = Excitation::new(spec);
    let mut rec = Record { period_s: spec.period_s, ..Record::default() };
    for k in 0.. {
        let s = driver.sense(k);
        match exc.command(k, s.theta_m, s.theta_l) {
            Ok(Some(u)) => {
                rec.theta_m.push(s.theta_m);
                rec.theta_l.push(s.theta_l);
                rec.torque.push(u);
                driver.actuate(u);
            }
            Ok(None) => break,
            Err(why) => {
                driver.actuate(0.0);
                return Err((why, rec));
            }
        }
    }
    Ok(rec)
}

/// The drives commissioning is judged on: seed 0 is the realistic drive (`--scenario
/// drive`); any other seed a random plant around it — every parameter ×0.5–×2
/// (log-uniform), the half gap 0.03–0.3 rad (log-uniform), 0.1–0.4 N·m of dry friction on
/// the motor too, its own noise seed. The same seed gives the same plant everywhere.
pub fn test_plant(seed: u64) -> Config {
    let mut cfg = config::scenario("drive").unwrap_or_default();
    if seed == 0 {
        return cfg;
    }
    let mut r = SplitMix64::new(seed);
    let mut scale = || 2f64.powf(2.0 * r.unit() - 1.0);
    let p = &mut cfg.plant;
    p.inertia_motor_kgm2 *= scale();
    p.friction_motor_nms_per_rad *= scale();
    p.inertia_load_kgm2 *= scale();
    p.friction_load_nms_per_rad *= scale();
    p.stiffness_nm_per_rad *= scale();
    p.damping_nms_per_rad *= scale();
    p.coulomb_load_nm *= scale();
    p.coulomb_motor_nm = 0.2 * scale();
    p.encoder_noise_seed = seed;
    let mut r = SplitMix64::new(seed ^ 0xABCD);
    p.backlash_rad = 0.03 * 10f64.powf(r.unit());
    cfg
}
