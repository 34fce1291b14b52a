//! What a drive's encoders report: the true angles quantised to the encoder's counts,
//! with white measurement noise, and late by the drive bus's delay. The simulated drive
//! (`io::driver::SimDriver`) reads its plant through a [`SensorModel`], in the simulator
//! and in plant-proc alike, so both see the same readings bit for bit.

use std::collections::VecDeque;
use std::f64::consts::PI;

/// Quantises an angle to an encoder with `counts_per_rev` counts (0 = ideal): the count
/// the angle lies in, as the angle of its lower edge.
pub fn quantise(theta: f64, counts_per_rev: u64) -> f64 {
    if counts_per_rev == 0 {
        return theta;
    }
    let step = 2.0 * PI / counts_per_rev as f64;
    (theta / step).floor() * step
}

/// SplitMix64: a small, well-mixed generator; enough for reproducible noise and miss
/// patterns (the same seed gives the same sequence on every machine).
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// The generator started at `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// A uniform sample in [0, 1), 53 bits.
    pub fn unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal sample (Box–Muller; the second of each pair is not kept, so a
    /// sample depends only on the two draws before it).
    pub fn gaussian(&mut self) -> f64 {
        // 1 - unit() is in (0, 1]: the logarithm is finite.
        let r = (-2.0 * (1.0 - self.unit()).ln()).sqrt();
        r * (2.0 * PI * self.unit()).cos()
    }
}

/// How the encoder pair of a simulated drive reads the plant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensingSpec {
    /// Counts per revolution of both encoders (0 = ideal).
    pub counts_per_rev: u64,
    /// RMS of the white noise added to each reading before quantisation, rad (0 = none).
    pub noise_rms_rad: f64,
    /// Seed of the noise.
    pub noise_seed: u64,
    /// The reading of tick k reports the angles of tick k − d (a drive bus's latency).
    pub delay_ticks: u32,
}

/// The encoder pair: one reading per tick, in tick order.
#[derive(Debug, Clone)]
pub struct SensorModel {
    spec: SensingSpec,
    rng: SplitMix64,
    /// The readings of the last `delay_ticks + 1` ticks, oldest first.
    recent: VecDeque<[f64; 2]>,
}

impl SensorModel {
    /// The encoders of `spec`, before their first reading.
    pub fn new(spec: SensingSpec) -> Self {
        let depth = spec.delay_ticks as usize + 1;
        Self { spec, rng: SplitMix64::new(spec.noise_seed), recent: VecDeque::with_capacity(depth) }
    }

    /// The encoder readings (θm, θl) of the next tick, given the true angles at it:
    /// each with noise added and quantised, reported `delay_ticks` ticks late (the first
    /// ticks report the first reading: the drive at rest before the run).
    pub fn read(&mut self, theta_m: f64, theta_l: f64) -> [f64; 2] {
        let s = self.spec;
        let mut measure = |theta: f64| {
            let noisy = if s.noise_rms_rad > 0.0 {
                theta + s.noise_rms_rad * self.rng.gaussian()
            } else {
                theta
            };
            quantise(noisy, s.counts_per_rev)
        };
        let reading = [measure(theta_m), measure(theta_l)];
        if self.recent.len() > s.delay_ticks as usize {
            self.recent.pop_front();
        }
        self.recent.push_back(reading);
        // Until d readings have been taken, the oldest one stands for the ticks before.
        self.recent[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_encoders_report_the_truth_at_once() {
        let mut s = SensorModel::new(SensingSpec::default());
        assert_eq!(s.read(0.25, -0.5), [0.25, -0.5]);
        assert_eq!(s.read(0.3, -0.4), [0.3, -0.4]);
    }

    #[test]
    fn a_delay_of_d_ticks_reports_the_angles_of_tick_k_minus_d() {
        let mut s = SensorModel::new(SensingSpec { delay_ticks: 2, ..SensingSpec::default() });
        let got: Vec<f64> = (0..6).map(|k| s.read(k as f64, 0.0)[0]).collect();
        // Ticks 0 and 1 report tick 0 (the drive at rest before the run).
        assert_eq!(got, [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
    }

    #[test]
    fn noise_has_the_asked_rms_zero_mean_and_repeats_with_its_seed() {
        let spec = SensingSpec { noise_rms_rad: 2e-5, noise_seed: 7, ..SensingSpec::default() };
        let mut s = SensorModel::new(spec);
        let n = 20_000;
        let errs: Vec<f64> = (0..n).map(|_| s.read(1.0, 0.0)[1]).collect();
        let mean = errs.iter().sum::<f64>() / n as f64;
        let rms = (errs.iter().map(|e| e * e).sum::<f64>() / n as f64).sqrt();
        assert!(mean.abs() < 1e-6, "mean {mean}");
        assert!((rms / 2e-5 - 1.0).abs() < 0.03, "rms {rms}");
        let mut again = SensorModel::new(spec);
        let repeat: Vec<f64> = (0..100).map(|_| again.read(1.0, 0.0)[1]).collect();
        assert_eq!(repeat, errs[..100]);
        let mut other = SensorModel::new(SensingSpec { noise_seed: 8, ..spec });
        assert_ne!(other.read(1.0, 0.0)[1], errs[0]);
    }

    #[test]
    fn quantisation_floors_to_the_count() {
        let step = 2.0 * PI / 131_072.0;
        assert_eq!(quantise(2.5 * step, 131_072), 2.0 * step);
        assert_eq!(quantise(-0.5 * step, 131_072), -step);
        assert_eq!(quantise(0.123, 0), 0.123);
    }
}
