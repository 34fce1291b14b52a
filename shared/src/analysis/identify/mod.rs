//! Commissioning: identifying the drive train from data (`lashctl identify`). [`excite`]
//! designs the motion that shows every parameter, [`fit`] estimates them from any record
//! of torques and encoder readings, online or from a trace.

pub mod excite;
pub mod fit;

#[cfg(test)]
mod tests;

use crate::io::driver::{Driver, SimDriver};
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
