//! Online estimate of the backlash from the two encoders: where the tooth flanks are.
//!
//! In contact on flank s (+1 positive, −1 negative) the dead-zone model of eq. (2) gives
//! Ts = k(θd − s·a) + c·θ̇d, so every sample of confirmed contact measures
//!
//! ```text
//! z = θd − (T̂s − c·ω̂d)/k = δ0 + s·a
//! ```
//!
//! with δ0 the offset between the two encoders' zeros (0 in the simulator, arbitrary on a
//! real drive) and a the half gap. A three-state Kalman filter on x = (δ0, a, ȧ) with the
//! configured nominal gap as its prior fuses them. ȧ is the wear rate: a gap that moves
//! (wear, temperature) is followed without lag, and extrapolated across the stretches
//! where no flank is pressed (a reversal, a traversal), so the motor finds the far flank
//! where it has moved to. Random-walk process noise on all three is the forgetting
//! factor in Kalman form; the covariance is the uncertainty the landing law keeps a
//! margin for. Measuring one flank
//! tells the other through the prior on δ0, so a gap learnt on one side is already known
//! on the other before the motor first gets there.
//!
//! T̂s comes from the motor side, exactly for a torque held over each period:
//! Jm·(ω̄(k) − ω̄(k−1))/Ts is the triangular average of Jm·ω̇m over [k−2, k], so
//!
//! ```text
//! T̂s(k−1) = ½(Tm(k−2) + Tm(k−1)) − cm·½(ω̄m(k) + ω̄m(k−1)) − Jm·(ω̄m(k) − ω̄m(k−1))/Ts
//! ```
//!
//! with ω̄ the encoder backward differences. It also feeds the landing's contact test. On
//! quantised or noisy encoders the contact test may read T̂s from a filter on the motor
//! instead (`adaptive.shaft_torque_walk_nm_per_sqrt_s`, ten times less noise); the twist
//! of every fused sample still comes from the second difference, which does not lag.
//!
//! A sample counts as confirmed contact when the supervisor is in contact mode, the
//! ring-down after the landing has had `settle_s` to decay, the motor presses the flank
//! (s·(Tm − cm·ω̂m) > `min_press_nm`, which skips the torque reversals where the teeth may
//! part), and the shaft carries torque that way (s·T̂s > `min_press_nm`/2: teeth that are
//! still closing carry none, which the supervisor's contact mode, kept within β of a
//! flank, cannot tell). Any remaining ring inflates the sample's variance by (ω̂d/ωr)², ωr the
//! contact resonance, instead of being trusted. The point where an adaptive landing
//! meets its flank ([`GapEstimator::contact_met`]) is fused at once with a wider
//! variance: the fast correction that teaches a smaller gap in its first traversal
//! rather than after the ring-down.

use nalgebra::{Matrix3, RowVector3, Vector3};

use crate::config::EstimatorSection;
use crate::model::params::PlantParams;

/// A filtered T̂s further than this many of its own σ from zero in flight is the ringing
/// of an impact it has not yet followed, not noise.
const FILTERED_NOISE_GATE: f64 = 10.0;

/// What the supervisor was doing over a tick, as the estimator needs to know it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Contact mode: a sample of confirmed contact may be taken.
    Contact,
    /// Accelerating through the gap: the true shaft torque is 0.
    Flight,
    /// Anything else (decelerating toward an uncertain flank).
    Other,
}

/// Ticks of flight skipped before T̂s counts as noise (the teeth part over a tick or two).
const FLIGHT_SKIP: u64 = 5;
/// Weight of one flight sample in the running mean square of T̂s.
const NOISE_WEIGHT: f64 = 0.01;
/// Flight samples before the noise of T̂s is known (and T̂s may signal contact).
const NOISE_MIN_SAMPLES: u64 = 20;

/// The estimate as the loop publishes it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GapEstimate {
    /// â, half gap, rad.
    pub a: f64,
    /// σ of â, rad.
    pub a_sigma: f64,
    /// θd at the negative and positive flank, rad.
    pub flanks: [f64; 2],
    /// σ of each flank position, rad (negative, positive).
    pub flank_sigma: [f64; 2],
}

impl GapEstimate {
    /// The estimate of a fixed, exactly known gap (the `paper` strategy's view).
    pub fn fixed(a: f64) -> Self {
        Self { a, a_sigma: 0.0, flanks: [-a, a], flank_sigma: [0.0; 2] }
    }

    /// The estimate a cycle sample carries.
    pub fn from_cycle(c: &crate::wire::CycleSample) -> Self {
        Self { a: c.a_estimate, a_sigma: c.a_sigma, flanks: c.flank, flank_sigma: c.flank_sigma }
    }

    /// δ̂0: θd halfway between the flanks (the encoders' offset), rad.
    pub fn offset(&self) -> f64 {
        0.5 * (self.flanks[0] + self.flanks[1])
    }

    /// θd at the flank of direction `d` (+1 positive, −1 negative).
    pub fn flank(&self, d: i8) -> f64 {
        self.flanks[usize::from(d > 0)]
    }

    /// σ of the flank of direction `d`.
    pub fn flank_sigma(&self, d: i8) -> f64 {
        self.flank_sigma[usize::from(d > 0)]
    }
}

/// Something the estimator reports once, for the `events` topic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GapNews {
    /// σ of â fell below 1 % of â for the first time: the estimate is settled.
    Settled(f64),
    /// â moved by more than 1 % from the last value reported.
    Moved(f64),
    /// â left the plausible range or became non-finite: reset to the nominal prior.
    Diverged(f64),
}

/// The two-state Kalman filter on (δ0, a). Pure; real-time path throughout (no
/// allocation).
#[derive(Debug, Clone)]
pub struct GapEstimator {
    settings: EstimatorSection,
    nominal: f64,
    jm: f64,
    cm: f64,
    k: f64,
    c: f64,
    /// Contact resonance ωr = √(k(Jm+Jl)/(Jm·Jl)), rad/s.
    omega_r: f64,
    period_s: f64,
    /// (δ0, a, ȧ): rad, rad, rad/s.
    x: Vector3<f64>,
    p: Matrix3<f64>,
    /// One tick of the constant-rate model: a += ȧ·Ts.
    f: Matrix3<f64>,
    /// Per-tick random-walk covariance.
    q: Matrix3<f64>,
    /// Ticks the supervisor has been in contact mode without a break.
    contact_ticks: u64,
    /// Applied torques Tm(k−2), Tm(k−1) and encoder speeds ω̄m(k−1); θd(k−1), ω̂d(k−1).
    torque_prev: [f64; 2],
    omega_m_prev: Option<f64>,
    theta_d_prev: f64,
    omega_d_prev: f64,
    shaft_torque: f64,
    /// T̂s from the second difference, whichever feeds the tests: the contact point of a
    /// landing is taken with it, since a filtered T̂s lags the twist of an impact.
    differenced_torque: f64,
    /// Mean square of the differenced T̂s in flight (the same as `shaft_noise_ms` when
    /// it is the one that feeds the tests).
    differenced_noise_ms: f64,
    /// Mean square of T̂s while the motor flies through the gap, where the true shaft
    /// torque is 0: the noise of T̂s (encoder quantisation through a second difference).
    shaft_noise_ms: f64,
    flight_ticks: u64,
    /// Flight samples behind `shaft_noise_ms` (its average starts as a plain mean).
    noise_samples: u64,
    /// Shaft torque that signals contact once the noise is known, at least, N·m.
    contact_floor_nm: f64,
    /// Shaft torque that signals contact before the noise is known, N·m.
    contact_ceiling_nm: f64,
    settled: bool,
    reported: f64,
}

impl GapEstimator {
    /// An estimator with the nominal half gap `nominal` as prior, for the drive `model`
    /// at control period `period_s`.
    pub fn new(settings: EstimatorSection, model: &PlantParams, period_s: f64) -> Self {
        let q = Matrix3::from_diagonal(&Vector3::new(
            settings.offset_walk_rad_per_sqrt_s.powi(2) * period_s,
            settings.wear_walk_rad_per_sqrt_s.powi(2) * period_s,
            settings.wear_rate_walk_rad_per_s_per_sqrt_s.powi(2) * period_s,
        ));
        #[rustfmt::skip]
        let f = Matrix3::new(
            1.0, 0.0, 0.0,
            0.0, 1.0, period_s,
            0.0, 0.0, 1.0,
        );
        let mut est = Self {
            settings,
            nominal: model.a,
            jm: model.jm,
            cm: model.cm,
            k: model.k,
            c: model.c,
            omega_r: (model.k * (model.jm + model.jl) / (model.jm * model.jl)).sqrt(),
            period_s,
            x: Vector3::new(0.0, model.a, 0.0),
            p: Matrix3::zeros(),
            f,
            q,
            contact_ticks: 0,
            torque_prev: [0.0; 2],
            omega_m_prev: None,
            theta_d_prev: 0.0,
            omega_d_prev: 0.0,
            shaft_torque: 0.0,
            differenced_torque: 0.0,
            differenced_noise_ms: 0.0,
            shaft_noise_ms: 0.0,
            flight_ticks: 0,
            noise_samples: 0,
            contact_floor_nm: 0.0,
            contact_ceiling_nm: f64::INFINITY,
            settled: false,
            reported: model.a,
        };
        est.reset_to_prior();
        est
    }

    fn reset_to_prior(&mut self) {
        self.x = Vector3::new(0.0, self.nominal, 0.0);
        self.p = Matrix3::from_diagonal(&Vector3::new(
            self.settings.offset_prior_sigma_rad.powi(2),
            (self.settings.prior_sigma_ratio * self.nominal).powi(2),
            self.settings.wear_rate_prior_sigma_rad_per_s.powi(2),
        ));
        self.settled = false;
        self.reported = self.nominal;
    }

    /// Variance of z = δ0 + s·a under the current covariance.
    fn flank_variance(&self, s: f64) -> f64 {
        let h = RowVector3::new(1.0, s, 0.0);
        (h * self.p * h.transpose())[(0, 0)].max(0.0)
    }

    /// The current estimate.
    pub fn estimate(&self) -> GapEstimate {
        let (d0, a) = (self.x[0], self.x[1]);
        GapEstimate {
            a,
            a_sigma: self.p[(1, 1)].max(0.0).sqrt(),
            flanks: [d0 - a, d0 + a],
            flank_sigma: [self.flank_variance(-1.0).sqrt(), self.flank_variance(1.0).sqrt()],
        }
    }

    /// T̂s at the previous tick, N·m (see the module doc): the motor-side shaft torque.
    pub fn shaft_torque(&self) -> f64 {
        self.shaft_torque
    }

    /// Sets the contact test of [`GapEstimator::contact_threshold`]: `floor_nm` at least,
    /// `ceiling_nm` while the noise of T̂s is unknown.
    pub fn with_contact_threshold(mut self, floor_nm: f64, ceiling_nm: f64) -> Self {
        self.contact_floor_nm = floor_nm;
        self.contact_ceiling_nm = ceiling_nm;
        self
    }

    /// The shaft torque T̂s above which the teeth are taken to have met, N·m: clear of
    /// T̂s's own noise (6× its rms, at least the floor) once that is known, the ceiling
    /// before — only a hard hit counts then, which is what meets a gap much smaller than
    /// the prior (17-bit encoders give T̂s noise peaks of ≈ 25 N·m).
    pub fn contact_threshold(&self) -> f64 {
        self.shaft_noise()
            .map_or(self.contact_ceiling_nm, |noise| self.contact_floor_nm.max(6.0 * noise))
    }

    /// RMS noise of T̂s, N·m, as measured in flight through the gap (0 with ideal
    /// encoders; ≈ 9 N·m with 17-bit encoders at 1 kHz); `None` until enough flight has
    /// been seen to tell.
    pub fn shaft_noise(&self) -> Option<f64> {
        (self.noise_samples >= NOISE_MIN_SAMPLES).then(|| self.shaft_noise_ms.sqrt())
    }

    /// Feeds tick k: θd(k), the encoder speeds ω̄m(k) and ω̄d(k) = ω̄m − ω̄l, the torque
    /// applied over [k−1, k), and the phase the supervisor was in for it (contact: samples
    /// may be taken; accelerate: the motor flies through the gap and T̂s shows its noise).
    /// `shaft_torque` is T̂s and its σ from a filter of its own (e.g.
    /// [`ShaftObserver`](crate::control::observe::ShaftObserver) on quantised or noisy
    /// encoders) for the contact test, `None` for the second difference. Returns news
    /// worth an event. Real-time path.
    pub fn update(
        &mut self,
        theta_d: f64,
        omega_m: f64,
        omega_d: f64,
        applied_prev: f64,
        phase: Phase,
        shaft_torque: Option<(f64, f64)>,
    ) -> Option<GapNews> {
        let in_contact = phase == Phase::Contact;
        let inputs_finite = theta_d.is_finite() && omega_m.is_finite() && omega_d.is_finite();
        let applied = if applied_prev.is_finite() { applied_prev } else { 0.0 };
        // Predict one tick: a moves at the wear rate; all three walk.
        self.x = self.f * self.x;
        self.p = self.f * self.p * self.f.transpose() + self.q;
        let torque_mean = 0.5 * (self.torque_prev[1] + applied);
        if let Some(w_prev) = self.omega_m_prev.filter(|_| inputs_finite) {
            self.differenced_torque = torque_mean
                - self.cm * 0.5 * (omega_m + w_prev)
                - self.jm * (omega_m - w_prev) / self.period_s;
            self.shaft_torque = shaft_torque.map_or(self.differenced_torque, |(t, _)| t);
        }
        self.contact_ticks = if in_contact { self.contact_ticks.saturating_add(1) } else { 0 };
        self.flight_ticks =
            if phase == Phase::Flight { self.flight_ticks.saturating_add(1) } else { 0 };
        // The first ticks after leaving a flank may still carry shaft torque, and a flight
        // that meets a flank sooner than believed (a smaller gap) shows contact, not noise.
        if self.flight_ticks > FLIGHT_SKIP
            && inputs_finite
            && self.shaft_torque.abs() <= self.contact_threshold()
            && shaft_torque.is_none_or(|(t, sigma)| t.abs() <= FILTERED_NOISE_GATE * sigma)
        {
            let t2 = self.shaft_torque * self.shaft_torque;
            self.noise_samples = self.noise_samples.saturating_add(1);
            let weight = (1.0 / self.noise_samples as f64).max(NOISE_WEIGHT);
            self.shaft_noise_ms += weight * (t2 - self.shaft_noise_ms);
            let d2 = self.differenced_torque * self.differenced_torque;
            self.differenced_noise_ms += weight * (d2 - self.differenced_noise_ms);
        }
        let settle_ticks = (self.settings.settle_s / self.period_s).ceil() as u64;
        // The sample of tick k−1, which T̂s belongs to.
        let (theta_d1, omega_d1) = (self.theta_d_prev, self.omega_d_prev);
        let side = if theta_d1 - self.x[0] >= 0.0 { 1.0 } else { -1.0 };
        let press = side * (self.torque_prev[1] - self.cm * self.omega_m_prev.unwrap_or(0.0));
        let mut news = None;
        if inputs_finite
            && self.omega_m_prev.is_some()
            && self.contact_ticks > settle_ticks
            && press > self.settings.min_press_nm
            && side * self.shaft_torque > 0.5 * self.settings.min_press_nm
        {
            // The twist from the differenced T̂s: noisier than a filtered one, but
            // without its lag, which would bias every sample of a changing shaft torque.
            let z = theta_d1 - (self.differenced_torque - self.c * omega_d1) / self.k;
            let ring = omega_d1 / self.omega_r;
            let r = self.settings.measurement_sigma_rad.powi(2)
                + ring * ring
                + self.differenced_noise_ms / (self.k * self.k);
            news = self.fuse(side, z, r);
        }
        self.torque_prev = [self.torque_prev[1], applied];
        if inputs_finite {
            self.omega_m_prev = Some(omega_m);
            self.theta_d_prev = theta_d;
            self.omega_d_prev = omega_d;
        }
        news
    }

    /// A landing met flank `d` at the last tick: the contact point of the previous tick,
    /// θd(k−1) less the twist its T̂s explains, is fused at once (variance
    /// `impact_sigma_rad`²), without waiting for the ring-down. When the flank came earlier
    /// than predicted this is the fast one-sided correction that teaches a smaller gap in
    /// its first traversal; when the estimate is already good it barely moves it.
    /// Real-time path.
    pub fn contact_met(&mut self, d: i8) -> Option<GapNews> {
        // Before two consecutive samples there is no T̂s to take the twist from.
        self.omega_m_prev?;
        if !self.differenced_torque.is_finite() {
            return None;
        }
        let z = self.theta_d_prev - (self.differenced_torque - self.c * self.omega_d_prev) / self.k;
        let s = f64::from(d.signum());
        self.fuse(s, z, self.settings.impact_sigma_rad.powi(2))
    }

    /// The samples stop being consecutive (ticks lost to a stall, or a new run): the
    /// differences T̂s is built from are not valid across the gap, so they start over,
    /// the ring-down wait restarts, and until two fresh samples T̂s is NaN — no contact
    /// test can fire on it. The filter's own state is kept. Real-time path.
    pub fn interrupt(&mut self) {
        self.omega_m_prev = None;
        self.shaft_torque = f64::NAN;
        self.differenced_torque = f64::NAN;
        self.contact_ticks = 0;
        self.flight_ticks = 0;
    }

    /// Kalman update with z = δ0 + s·a + noise of variance r.
    fn fuse(&mut self, s: f64, z: f64, r: f64) -> Option<GapNews> {
        let h = RowVector3::new(1.0, s, 0.0);
        let ph = self.p * h.transpose();
        let innovation_var = (h * ph)[(0, 0)] + r;
        let gain = ph / innovation_var;
        let innovation = z - (h * self.x)[(0, 0)];
        self.x += gain * innovation;
        // Joseph form: keeps P symmetric and positive over millions of updates.
        let i_kh = Matrix3::identity() - gain * h;
        self.p = i_kh * self.p * i_kh.transpose() + gain * gain.transpose() * r;
        self.news()
    }

    fn news(&mut self) -> Option<GapNews> {
        let a = self.x[1];
        let (lo, hi) = (
            self.nominal / self.settings.plausible_factor,
            self.nominal * self.settings.plausible_factor,
        );
        if !(self.x.iter().all(|v| v.is_finite()) && (lo..=hi).contains(&a)) {
            self.reset_to_prior();
            return Some(GapNews::Diverged(a));
        }
        let sigma = self.p[(1, 1)].max(0.0).sqrt();
        if !self.settled && sigma < 0.01 * a {
            self.settled = true;
            self.reported = a;
            return Some(GapNews::Settled(a));
        }
        if self.settled && (a - self.reported).abs() > 0.01 * self.reported {
            self.reported = a;
            return Some(GapNews::Moved(a));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TS: f64 = 1e-3;

    fn estimator(nominal: f64) -> GapEstimator {
        let model = PlantParams { a: nominal, ..PlantParams::default() };
        GapEstimator::new(EstimatorSection::default(), &model, TS)
    }

    /// Feeds `ticks` ticks of quasi-static contact on flank `s` of a gap of half width
    /// `a` (no encoder offset), the motor pressing with `press` N·m. θd sits at the
    /// flank plus the twist press/k.
    fn press(est: &mut GapEstimator, s: f64, a: f64, press: f64, ticks: usize) -> Vec<GapNews> {
        let k = PlantParams::default().k;
        let mut news = Vec::new();
        for _ in 0..ticks {
            let theta_d = s * a + s * press / k;
            news.extend(est.update(theta_d, 0.0, 0.0, s * press, Phase::Contact, None));
        }
        news
    }

    #[test]
    fn it_converges_to_the_true_gap_from_a_wrong_prior() {
        let mut est = estimator(0.1);
        press(&mut est, 1.0, 0.12, 0.5, 500);
        press(&mut est, -1.0, 0.12, 0.5, 500);
        let e = est.estimate();
        assert!((e.a - 0.12).abs() < 1e-4, "â = {}", e.a);
        assert!(e.offset().abs() < 1e-4, "δ̂0 = {}", e.offset());
        assert!(e.a_sigma < 1e-3, "σ = {}", e.a_sigma);
    }

    #[test]
    fn one_flank_already_tells_the_other_through_the_offset_prior() {
        let mut est = estimator(0.1);
        press(&mut est, 1.0, 0.08, 0.5, 300);
        let e = est.estimate();
        assert!((e.flank(-1) + 0.08).abs() < 2e-3, "negative flank {}", e.flank(-1));
    }

    #[test]
    fn it_follows_a_wearing_gap() {
        let mut est = estimator(0.1);
        let k = PlantParams::default().k;
        // 0.1 → 0.13 over 12.5 s, alternating flanks every 3 s.
        let ticks = 12_500;
        for i in 0..ticks {
            let a = 0.1 + 0.03 * i as f64 / ticks as f64;
            let s = if (i / 3000) % 2 == 0 { 1.0 } else { -1.0 };
            est.update(s * a + s * 0.5 / k, 0.0, 0.0, s * 0.5, Phase::Contact, None);
        }
        let e = est.estimate();
        assert!((e.a - 0.13).abs() < 0.02 * 0.13, "â = {} after the ramp", e.a);
    }

    #[test]
    fn the_ring_down_after_an_impact_is_not_taken_for_the_flank() {
        let mut est = estimator(0.1);
        press(&mut est, 1.0, 0.1, 0.5, 400);
        let before = est.estimate().a;
        // A landing: contact mode restarts, θd rings at the contact resonance with 2 mrad
        // amplitude, decaying within the settle time.
        est.update(0.05, 0.0, 0.0, 0.0, Phase::Other, None);
        let wr = est.omega_r;
        for i in 0..40 {
            let t = i as f64 * TS;
            let ring = 2e-3 * (wr * t).sin() * (-t / 0.01).exp();
            let omega = 2e-3 * wr * (wr * t).cos() * (-t / 0.01).exp();
            est.update(0.1 + ring, 0.0, omega, 0.5, Phase::Contact, None);
        }
        assert!((est.estimate().a - before).abs() < 1e-5, "{} vs {before}", est.estimate().a);
    }

    #[test]
    fn contact_met_earlier_than_predicted_corrects_at_once() {
        let mut est = estimator(0.1);
        // The motor meets the positive flank at 0.06 at speed (the previous tick's θd
        // and a shaft torque just building up).
        est.update(0.0595, 1.0, 0.5, 0.0, Phase::Other, None);
        est.update(0.06, 1.0, 0.5, 0.0, Phase::Other, None);
        est.contact_met(1);
        let e = est.estimate();
        assert!((e.flank(1) - 0.06).abs() < 2e-3, "positive flank {}", e.flank(1));
        assert!((e.a - 0.06).abs() < 3e-3, "â = {}", e.a);
    }

    #[test]
    fn a_diverging_estimate_falls_back_to_the_nominal_with_news() {
        let mut est = estimator(0.1);
        // A glitching encoder claims contact 5 rad out.
        est.update(5.0, 0.0, 0.0, 0.0, Phase::Other, None);
        est.update(5.0, 0.0, 0.0, 0.0, Phase::Other, None);
        let news = est.contact_met(1);
        assert!(matches!(news, Some(GapNews::Diverged(a)) if a > 1.0), "{news:?}");
        let e = est.estimate();
        assert_eq!(e.a, 0.1);
        assert!(e.a.is_finite() && e.a_sigma.is_finite());
    }

    /// Regression: a realtime loop that lost the CPU for 25 ticks saw the motor speed
    /// jump by the distance of 25 ticks in one; T̂s read that as 50 N·m of shaft torque,
    /// a landing was "detected" mid-gap and its contact point fused as a flank (â fell
    /// from 0.100 to 0.095). Across a gap T̂s is unknown and nothing is fused.
    #[test]
    fn after_lost_ticks_nothing_is_fused_until_two_consecutive_samples() {
        let mut est = estimator(0.1);
        press(&mut est, 1.0, 0.1, 0.5, 200);
        let before = est.estimate();
        est.interrupt();
        assert!(est.shaft_torque().is_nan());
        assert_eq!(est.contact_met(1), None);
        est.update(0.0, 25.0, 25.0, 50.0, Phase::Contact, None);
        assert!(est.shaft_torque().is_nan(), "one sample after the gap is not enough");
        assert_eq!(est.contact_met(1), None);
        assert_eq!(est.estimate().a, before.a);
    }

    #[test]
    fn non_finite_inputs_never_reach_the_estimate() {
        let mut est = estimator(0.1);
        press(&mut est, 1.0, 0.1, 0.5, 100);
        for _ in 0..100 {
            est.update(f64::NAN, 0.0, 0.0, f64::INFINITY, Phase::Contact, None);
        }
        let e = est.estimate();
        assert!(e.a.is_finite() && e.offset().is_finite() && e.a_sigma.is_finite());
    }

    #[test]
    fn it_announces_when_the_estimate_settles() {
        let mut est = estimator(0.1);
        let news = press(&mut est, 1.0, 0.1, 0.5, 2000);
        assert!(matches!(news.first(), Some(GapNews::Settled(_))), "{news:?}");
    }
}
