//! Stage 1 of the supervisor's tick: read and sanitise (docs/architecture.md §4). The
//! angles of a peer's sample, a non-finite one held at the last good value; the ticks
//! since the previous sample; the torque that really reached the motor.

use crate::wire::{ReferenceSample, SensorSample};

/// One tick's inputs, finite and ready for the observer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// The sensor sample's tick.
    pub tick: u64,
    /// θm(k), rad (the last good one when the peer sent a non-finite value).
    pub theta_m: f64,
    /// θl(k), rad.
    pub theta_l: f64,
    /// θr(k), rad.
    pub theta_r: f64,
    /// θr(k) − θr(k−1), rad (0 on the first sample).
    pub delta_theta_r: f64,
    /// θm of the previous sample, rad (θm(k) on the first): the θ′m of eq. (10).
    pub theta_m_prev: f64,
    /// The reference's θ̇r, rad/s (0 if the peer's is not finite).
    pub d_theta_r: f64,
    /// The reference's θ̈r, rad/s² (0 if the peer's is not finite).
    pub dd_theta_r: f64,
    /// Ticks since the previous sample: 1 in lockstep and on time, more after the
    /// machine took the CPU for a while (realtime), 0 on the first sample and when the
    /// plant restarted its run.
    pub elapsed: u64,
    /// The torque that reached the motor over [k−1, k), N·m.
    pub applied: f64,
}

impl Inputs {
    /// Whether this sample follows the previous one directly: differences over one
    /// period, a shaft torque that can be read.
    pub fn contiguous(&self) -> bool {
        self.elapsed == 1
    }
}

/// The read-and-sanitise stage.
#[derive(Debug, Clone, Default)]
pub struct Intake {
    /// Last finite (θm, θl, θr).
    last_good: (f64, f64, f64),
    rejected: bool,
    last_tick: Option<u64>,
    applied: f64,
    previous_theta_r: Option<f64>,
    previous_theta_m: Option<f64>,
}

impl Intake {
    /// Reads one tick's samples. Real-time path.
    pub fn read(&mut self, sensor: &SensorSample, reference: &ReferenceSample) -> Inputs {
        let angles = (sensor.theta_m, sensor.theta_l, reference.theta);
        let (theta_m, theta_l, theta_r) =
            if angles.0.is_finite() && angles.1.is_finite() && angles.2.is_finite() {
                self.last_good = angles;
                angles
            } else {
                self.rejected = true;
                self.last_good
            };
        let elapsed = match self.last_tick {
            Some(last) if sensor.tick > last => sensor.tick - last,
            _ => 0,
        };
        self.last_tick = Some(sensor.tick);
        // The torque that really reached the motor over [k−1, k), as the plant reports
        // it: in lockstep the command of the previous tick, in realtime after a missed
        // deadline the command the plant held instead (or its watchdog's). The
        // shaft-torque estimate and the lag correction of the relative speed read physics,
        // not intent: with the command that never arrived, a held −95 N·m reads as the
        // motor pressing a flank, and a landing would be "met" one tick into a traversal.
        if sensor.applied_torque.is_finite() {
            self.applied = sensor.applied_torque;
        }
        let delta_theta_r = self.previous_theta_r.map_or(0.0, |p| theta_r - p);
        self.previous_theta_r = Some(theta_r);
        let theta_m_prev = self.previous_theta_m.unwrap_or(theta_m);
        self.previous_theta_m = Some(theta_m);
        let finite_or_zero = |x: f64| if x.is_finite() { x } else { 0.0 };
        Inputs {
            tick: sensor.tick,
            theta_m,
            theta_l,
            theta_r,
            delta_theta_r,
            theta_m_prev,
            d_theta_r: finite_or_zero(reference.d_theta),
            dd_theta_r: finite_or_zero(reference.dd_theta),
            elapsed,
            applied: self.applied,
        }
    }

    /// The torque this tick commands: what the motor gets until the plant reports
    /// otherwise.
    pub fn commanded(&mut self, torque: f64) {
        self.applied = torque;
    }

    /// Whether a sample was rejected since the last call.
    pub fn take_rejected(&mut self) -> bool {
        std::mem::take(&mut self.rejected)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensor(tick: u64, theta_m: f64, applied: f64) -> SensorSample {
        SensorSample { tick, theta_m, theta_l: 0.01, applied_torque: applied, ..Default::default() }
    }

    #[test]
    fn a_non_finite_angle_is_held_at_the_last_good_sample_and_reported_once() {
        let mut intake = Intake::default();
        let r = ReferenceSample { theta: 0.3, ..ReferenceSample::default() };
        intake.read(&sensor(0, 0.2, 0.0), &r);
        assert!(!intake.take_rejected());
        let i = intake.read(&sensor(1, f64::NAN, 0.0), &r);
        assert_eq!((i.theta_m, i.theta_l, i.theta_r), (0.2, 0.01, 0.3));
        assert!(intake.take_rejected());
        assert!(!intake.take_rejected(), "reported once");
        let bad_ref = ReferenceSample { theta: f64::INFINITY, d_theta: f64::NAN, ..r };
        let i = intake.read(&sensor(2, 0.25, 0.0), &bad_ref);
        assert_eq!(i.theta_m, 0.2, "a bad reference holds the sensor's angles too");
        assert_eq!(i.d_theta_r, 0.0);
        assert!(intake.take_rejected());
    }

    #[test]
    fn elapsed_counts_the_ticks_since_the_previous_sample_and_zero_on_a_restart() {
        let mut intake = Intake::default();
        let r = ReferenceSample::default();
        assert_eq!(intake.read(&sensor(5, 0.0, 0.0), &r).elapsed, 0, "first sample");
        let i = intake.read(&sensor(6, 0.0, 0.0), &r);
        assert!(i.contiguous());
        assert_eq!(intake.read(&sensor(9, 0.0, 0.0), &r).elapsed, 3, "two ticks missed");
        assert_eq!(intake.read(&sensor(0, 0.0, 0.0), &r).elapsed, 0, "the plant restarted");
    }

    #[test]
    fn the_applied_torque_is_the_plants_report_or_else_the_command() {
        let mut intake = Intake::default();
        let r = ReferenceSample::default();
        intake.commanded(4.0);
        assert_eq!(intake.read(&sensor(0, 0.0, f64::NAN), &r).applied, 4.0);
        intake.commanded(5.0);
        assert_eq!(intake.read(&sensor(1, 0.0, -2.5), &r).applied, -2.5, "the plant held another");
    }

    #[test]
    fn differences_start_at_zero_and_follow_the_samples() {
        let mut intake = Intake::default();
        let r0 = ReferenceSample { theta: 1.0, ..ReferenceSample::default() };
        let i = intake.read(&sensor(0, 0.5, 0.0), &r0);
        assert_eq!((i.delta_theta_r, i.theta_m_prev), (0.0, 0.5));
        let r1 = ReferenceSample { theta: 1.25, ..r0 };
        let i = intake.read(&sensor(1, 0.75, 0.0), &r1);
        assert_eq!((i.delta_theta_r, i.theta_m_prev), (0.25, 0.5));
    }
}
