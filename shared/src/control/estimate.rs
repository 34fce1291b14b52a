//! Speed estimation from encoder angles. Controllers never read simulation truth, so
//! ω̂m and ω̂l come from differencing θm and θl, optionally smoothed.

use std::f64::consts::PI;

/// Backward-difference speed estimate with an optional first-order low-pass.
///
/// ω̂(k) = λ·ω̂(k−1) + (1 − λ)·(θ(k) − θ(k−1))/Ts with λ = exp(−2π·fc·Ts); fc = 0 gives
/// the raw difference (λ = 0). The raw difference lags the true speed by half a sample,
/// which is what a real encoder pair gives; a filter only helps against quantisation.
#[derive(Debug, Clone)]
pub struct SpeedEstimator {
    period_s: f64,
    lambda: f64,
    previous: Option<f64>,
    estimate: f64,
}

impl SpeedEstimator {
    /// `cutoff_hz = 0` disables the filter.
    pub fn new(period_s: f64, cutoff_hz: f64) -> Self {
        let lambda = if cutoff_hz > 0.0 { (-2.0 * PI * cutoff_hz * period_s).exp() } else { 0.0 };
        Self { period_s, lambda, previous: None, estimate: 0.0 }
    }

    /// Feeds the angle of the next tick and returns the speed estimate, rad/s. The first
    /// sample has no predecessor and yields 0. Real-time path: no allocation.
    pub fn update(&mut self, theta: f64) -> f64 {
        self.update_over(theta, 1)
    }

    /// Feeds the angle `ticks` ticks after the previous one (a realtime loop that lost
    /// CPU skips the ticks in between; 0 = a new run: start over) and returns the speed
    /// estimate, rad/s: the difference is over the time that really passed. Real-time
    /// path: no allocation.
    pub fn update_over(&mut self, theta: f64, ticks: u64) -> f64 {
        // A non-finite angle (a glitching encoder or peer) is skipped: one bad sample
        // must not poison the estimate for the rest of the run.
        if !theta.is_finite() {
            return self.estimate;
        }
        if ticks == 0 {
            self.previous = None;
            self.estimate = 0.0;
        }
        if let Some(prev) = self.previous {
            let raw = (theta - prev) / (ticks as f64 * self.period_s);
            self.estimate = self.lambda * self.estimate + (1.0 - self.lambda) * raw;
        }
        self.previous = Some(theta);
        self.estimate
    }

    /// The angle of the previous tick, if any.
    pub fn previous(&self) -> Option<f64> {
        self.previous
    }
}

/// Encoder quantisation, where the encoders are modelled.
pub use crate::model::sensing::quantise;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_difference_recovers_a_constant_speed_exactly_after_one_sample() {
        let mut est = SpeedEstimator::new(0.001, 0.0);
        assert_eq!(est.update(0.0), 0.0);
        for k in 1..10 {
            let w = est.update(2.0 * k as f64 * 0.001);
            assert!((w - 2.0).abs() < 1e-9, "tick {k}: {w}");
        }
    }

    #[test]
    fn filtered_estimate_converges_to_a_constant_speed() {
        let mut est = SpeedEstimator::new(0.001, 50.0);
        let mut w = 0.0;
        for k in 0..1000 {
            w = est.update(3.0 * k as f64 * 0.001);
        }
        assert!((w - 3.0).abs() < 1e-6);
    }

    #[test]
    fn a_non_finite_angle_is_skipped_without_poisoning_the_estimate() {
        let mut est = SpeedEstimator::new(0.001, 0.0);
        est.update(0.0);
        est.update(0.001);
        assert_eq!(est.update(f64::NAN), 1.0);
        assert!((est.update(0.002) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_skipped_stretch_of_ticks_is_differenced_over_the_time_that_passed() {
        let mut est = SpeedEstimator::new(0.001, 0.0);
        est.update(0.0);
        assert!((est.update_over(0.025, 25) - 1.0).abs() < 1e-9, "25 ticks at 1 rad/s");
        assert_eq!(est.update_over(5.0, 0), 0.0, "a new run starts over");
        assert!((est.update(5.002) - 2.0).abs() < 1e-9);
    }

    #[test]
    fn quantisation_floors_to_whole_counts() {
        let step = 2.0 * PI / 4096.0;
        assert_eq!(quantise(2.5 * step, 4096), 2.0 * step);
        assert_eq!(quantise(0.123, 0), 0.123);
    }
}
