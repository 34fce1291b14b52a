//! The `adaptive` strategy's traversal of the gap: a minimum-time profile in the
//! relative coordinate, re-planned every tick from the measured state.
//!
//! Inside the gap the load coasts (eq. 3) and the relative coordinate θd = θm − θl obeys
//!
//! ```text
//! θ̈d = (Tm − cm·ωm − fcm·sgn ωm)/Jm + (cl·ωl + fcl·sgn ωl)/Jl
//! ```
//!
//! (the dry friction of a model that has it, the sign smoothed over ±0.01 rad/s so that
//! a body at rest, whose friction is anywhere in ±fc, counts for nothing and a noisy
//! speed does not flip it), so the motor torque sets the relative acceleration directly and the traversal is a
//! double integrator with the torque budget as its bound. With g the remaining distance
//! to the estimated flank and v the relative speed toward it, the profile is
//!
//! ```text
//! v*(g) = √(v_c² + 2·B·(g − m))   for g > m      (braking at B = share·A)
//!       = v_c                       within the landing band
//!       = v_s                       past it without contact
//! ```
//!
//! A = budget/Jm. The law is deadbeat in discrete time: each tick it picks the constant
//! acceleration over the coming period that puts the next sample exactly on v*(g) — the
//! curve of constant deceleration B is invariant under the exact step of a held torque,
//! so once on it the motor brakes at B and meets the creep margin m at v_c. Below the
//! curve the choice saturates at +A (accelerate at the budget), above it at −A; the
//! share A − B is the authority left to correct what the model misses. m, the creep
//! margin, is a minimum distance plus a few σ of the flank's estimate: the motor is at
//! the creep speed v_c before the earliest place the flank plausibly is, and meets it at
//! that speed wherever it really is inside the band, with a speed servo of gain Kv.
//! Past the band without contact the gap is larger than believed, and the motor searches
//! on at v_s, still slow enough to land softly.
//!
//! The relative speed is the encoders' backward difference, which lags the sampling
//! instant by half a period; at A·Ts ≈ 0.7 rad/s per tick that lag is many times the
//! landing speed, so the law adds the half period of the acceleration the applied torque
//! gave over the last period ([`LandingPlan::relative_speed`]).
//!
//! The supervisor uses the same profile for the phase (decelerate once the law brakes,
//! the adaptive form of eq. (24)) and leaves the episode on contact evidence instead of
//! on θd ≥ a (the adaptive form of eq. (25)).

use crate::config::{AdaptiveSection, Config};
use crate::control::gap::GapEstimate;
use crate::control::observe::dry_sign;
use crate::model::params::PlantParams;
use crate::wire::{CycleSample, FLAG_PREDICTED};

/// The traversal profile for one drive and one set of settings. Pure; real-time path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandingPlan {
    settings: AdaptiveSection,
    jm: f64,
    cm: f64,
    /// cl/Jl, 1/s.
    load_decay: f64,
    /// The motor's dry friction fcm, N·m.
    motor_dry: f64,
    /// The load's dry friction over its inertia, fcl/Jl, rad/s².
    load_dry: f64,
    /// A = budget/Jm, rad/s².
    accel: f64,
    /// B = braking_share·A, rad/s².
    braking: f64,
    limit: f64,
    period_s: f64,
    /// The speeds are raw backward differences (no low-pass): their half-period lag is
    /// known and corrected.
    raw_speeds: bool,
}

/// Where a traversal stands, from the measured state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// Direction of the movement, ±1.
    pub direction: i8,
    /// g: remaining distance to the estimated flank, rad (negative past it).
    pub remaining: f64,
    /// v: relative speed toward the flank, rad/s.
    pub speed: f64,
    /// σ of the flank's estimate, rad.
    pub sigma: f64,
}

impl Approach {
    /// The approach to the flank of direction `d` for θd, the relative speed ωd (at the
    /// sampling instant, [`LandingPlan::relative_speed`]) and the gap estimate.
    pub fn new(d: i8, theta_d: f64, omega_d: f64, est: &GapEstimate) -> Self {
        let s = f64::from(d.signum());
        Self {
            direction: d.signum(),
            remaining: s * (est.flank(d) - theta_d),
            speed: s * omega_d,
            sigma: est.flank_sigma(d),
        }
    }
}

impl LandingPlan {
    /// The profile for the drive the controllers know, the torque limit and the control
    /// period, on raw encoder differences.
    pub fn new(
        settings: AdaptiveSection,
        model: &PlantParams,
        torque_limit_nm: f64,
        period_s: f64,
    ) -> Self {
        let budget = settings.budget_nm.min(torque_limit_nm);
        let accel = budget / model.jm;
        Self {
            settings,
            jm: model.jm,
            cm: model.cm,
            load_decay: model.cl / model.jl,
            motor_dry: model.fcm,
            load_dry: model.fcl / model.jl,
            accel,
            braking: settings.braking_share * accel,
            limit: torque_limit_nm,
            period_s,
            raw_speeds: true,
        }
    }

    /// The profile of a run configuration: its `[adaptive]` settings, the model the
    /// controllers know, the supervisor's torque limit and speed filter, the period.
    pub fn from_config(cfg: &Config) -> Self {
        Self {
            raw_speeds: cfg.supervisor.velocity_filter_hz == 0.0,
            ..Self::new(
                cfg.adaptive,
                &cfg.model_params(),
                cfg.supervisor.torque_limit_nm,
                cfg.timing.period_s,
            )
        }
    }

    /// The control period, s.
    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    /// Ticks after a landing during which the direction needs `landing_hysteresis_nm`
    /// to change.
    pub fn hold_ticks(&self) -> u32 {
        (self.settings.landing_hold_s / self.period_s).round().min(f64::from(u32::MAX)) as u32
    }

    /// The settings.
    pub fn settings(&self) -> &AdaptiveSection {
        &self.settings
    }

    /// ωd at the sampling instant, rad/s, from the speed estimates ω̂m, ω̂l and the torque
    /// applied over the last period. A raw backward difference is the mean speed of that
    /// period, ωd(k) − ½·θ̈d·Ts; in the gap θ̈d follows from the torque (the module's
    /// equation), so the lag is added back. In contact (the first ticks of a traversal)
    /// the correction is wrong by the shaft's share, while the law accelerates at the
    /// budget whatever the speed. Filtered estimates are passed through.
    pub fn relative_speed(&self, omega_m: f64, omega_l: f64, applied_prev: f64) -> f64 {
        let omega_d = omega_m - omega_l;
        if !self.raw_speeds || !applied_prev.is_finite() {
            return omega_d;
        }
        let accel = self.gap_acceleration(applied_prev, omega_m, omega_m, omega_l);
        omega_d + 0.5 * accel * self.period_s
    }

    /// θ̈d in the gap under the motor torque `tm` at the speeds ωm, ωl (the module's
    /// equation); the motor's dry friction is taken at the sign of `motor_heading`.
    fn gap_acceleration(&self, tm: f64, omega_m: f64, motor_heading: f64, omega_l: f64) -> f64 {
        (tm - self.cm * omega_m - self.motor_friction(motor_heading)) / self.jm
            + self.load_decay * omega_l
            + self.load_friction(omega_l)
    }

    /// fcm·sgn ωm, smoothed, N·m; exactly 0 without dry friction in the model.
    fn motor_friction(&self, omega_m: f64) -> f64 {
        if self.motor_dry == 0.0 { 0.0 } else { self.motor_dry * dry_sign(omega_m) }
    }

    /// fcl/Jl·sgn ωl, smoothed, rad/s².
    fn load_friction(&self, omega_l: f64) -> f64 {
        if self.load_dry == 0.0 { 0.0 } else { self.load_dry * dry_sign(omega_l) }
    }

    /// ωd at the sampling instant of `cycle`: its prediction's speeds as they are
    /// (`FLAG_PREDICTED`, instantaneous already), else [`LandingPlan::relative_speed`].
    pub fn cycle_speed(&self, cycle: &CycleSample) -> f64 {
        if cycle.flags & FLAG_PREDICTED != 0 {
            cycle.omega_m_hat - cycle.omega_l_hat
        } else {
            self.relative_speed(cycle.omega_m_hat, cycle.omega_l_hat, cycle.applied_prev)
        }
    }

    /// Half width of the band around the estimated flank where the flank plausibly is.
    fn band(&self, sigma: f64) -> f64 {
        (self.settings.margin_sigmas * sigma).min(self.settings.max_margin_rad)
    }

    /// m: distance before the estimated flank where creeping begins, rad.
    pub fn creep_margin(&self, sigma: f64) -> f64 {
        self.settings.landing_margin_rad + self.band(sigma)
    }

    /// The creep speed through the landing band, rad/s: v_c, or faster when the band is
    /// so wide (an unlearnt gap) that creeping through it at v_c would take longer than
    /// `max_creep_s`.
    pub fn landing_speed(&self, sigma: f64) -> f64 {
        let s = &self.settings;
        let width = self.creep_margin(sigma) + self.band(sigma);
        s.landing_speed_rad_s.max(width / s.max_creep_s)
    }

    /// v*: the speed toward the flank the profile asks for at distance `remaining`, rad/s.
    pub fn target_speed(&self, ap: &Approach) -> f64 {
        let v_c = self.landing_speed(ap.sigma);
        let excess = ap.remaining - self.creep_margin(ap.sigma);
        if excess > 0.0 {
            (v_c * v_c + 2.0 * self.braking * excess).sqrt()
        } else if ap.remaining >= -self.band(ap.sigma) {
            v_c
        } else {
            // Past the band the gap is larger than believed, by an amount nobody knows:
            // the search speeds up the farther it goes beyond the widest band (an
            // estimate a few σ off is searched for slowly), so that a gap twice the prior
            // is found within a reversal of a 1 Hz reference.
            let past =
                (-ap.remaining - self.band(ap.sigma) - self.settings.max_margin_rad).max(0.0);
            let v_s = self.settings.search_speed_rad_s.max(v_c);
            (v_s * v_s + 2.0 * self.settings.search_accel_rad_s2 * past).sqrt()
        }
    }

    /// The relative acceleration toward the flank the law asks for over the coming
    /// period, rad/s², bounded by the budget: deadbeat onto the braking curve outside the
    /// band, the speed servo inside it.
    pub fn acceleration(&self, ap: &Approach) -> f64 {
        let t = self.period_s;
        let v_c = self.landing_speed(ap.sigma);
        let m = self.creep_margin(ap.sigma);
        let (g, v) = (ap.remaining, ap.speed);
        let wanted = if g > m {
            // The next sample on the curve: v′² = v_c² + 2B·(g′ − m) with g′ = g − ½(v + v′)T
            // for a held torque, so v′ = (√(B²T² + 4(v_c² + 2B(g − m) − BTv)) − BT)/2. No
            // root at or above v_c: the band is reached within this period, at v_c.
            let b = self.braking;
            let disc = b * b * t * t + 4.0 * (v_c * v_c + 2.0 * b * (g - m) - b * t * v);
            let next = if disc > 0.0 { 0.5 * (disc.sqrt() - b * t) } else { v_c };
            (next.max(v_c) - v) / t
        } else {
            self.settings.speed_gain_per_s * (self.target_speed(ap) - v)
        };
        wanted.clamp(-self.accel, self.accel)
    }

    /// Whether the law brakes: the deceleration phase of the traversal.
    pub fn brakes(&self, ap: &Approach) -> bool {
        self.acceleration(ap) < 0.0
    }

    /// Whether the profile is creeping (within the landing band or searching past it).
    pub fn creeping(&self, ap: &Approach) -> bool {
        ap.remaining <= self.creep_margin(ap.sigma)
    }

    /// The motor torque for this approach, N·m, given the estimated motor and load
    /// speeds: [`LandingPlan::acceleration`] turned into torque through the gap dynamics.
    /// Real-time path.
    pub fn torque(&self, ap: &Approach, omega_m: f64, omega_l: f64) -> f64 {
        let d = f64::from(ap.direction);
        // The module's equation solved for Tm; the motor's friction at the sign of the
        // speed the profile steers it to (in the slow creep the reading's noise is as
        // large as the speed, and a creep slowed by the friction must not count less of
        // it).
        let a = self.acceleration(ap);
        let heading = omega_l + d * self.target_speed(ap);
        let tm = self.jm * (d * a - self.load_decay * omega_l - self.load_friction(omega_l))
            + self.cm * omega_m
            + self.motor_friction(heading);
        tm.clamp(-self.limit, self.limit)
    }

    /// The torques this plan would command over the next ticks if no sample arrived,
    /// written to `out`; returns how many (it stops where the flank is predicted met). The
    /// approach is predicted forward with the gap dynamics from `ap`, the speeds ω̂m, ω̂l
    /// and `torque`, the command already given for the coming period; the load coasts
    /// (eq. 3). What the plant's watchdog applies, tick by tick, should the commands of a
    /// traversal stop arriving (module `watchdog`). Real-time path: no allocation.
    pub fn horizon(
        &self,
        ap: &Approach,
        omega_m: f64,
        omega_l: f64,
        torque: f64,
        out: &mut [f64],
    ) -> usize {
        let (t, d) = (self.period_s, f64::from(ap.direction));
        let (mut ap, mut omega_l, mut omega_m, mut tm) = (*ap, omega_l, omega_m, torque);
        let mut n = 0;
        while n < out.len() {
            // One period of the held torque: the relative acceleration toward the flank.
            let accel = d * self.gap_acceleration(tm, omega_m, omega_m, omega_l);
            ap.remaining -= ap.speed * t + 0.5 * accel * t * t;
            ap.speed += accel * t;
            if !(ap.remaining > 0.0 && ap.speed.is_finite()) {
                break;
            }
            // The load coasts to rest under its friction, and stays there.
            let coasted = omega_l - (self.load_decay * omega_l + self.load_friction(omega_l)) * t;
            omega_l = if coasted * omega_l < 0.0 { 0.0 } else { coasted };
            omega_m = omega_l + d * ap.speed;
            tm = self.torque(&ap, omega_m, omega_l);
            out[n] = tm;
            n += 1;
        }
        n
    }

    /// About how long this profile takes to cross `distance` from rest, s: accelerating
    /// at A and braking at B to the creep margin, then the creep.
    pub fn expected_time(&self, distance: f64, sigma: f64) -> f64 {
        let v_c = self.landing_speed(sigma);
        let margin = self.creep_margin(sigma);
        let d = (distance - margin).max(0.0);
        // Peak speed of the two-slope profile: d = v²/2A + v²/2B.
        let peak = (2.0 * d * self.accel * self.braking / (self.accel + self.braking)).sqrt();
        peak / self.accel + peak / self.braking + margin / v_c
    }

    /// The least time any traversal of `distance` from rest to rest can take at the
    /// budget: bang-bang, T = 2·√(distance/A). A planned traversal is never shorter.
    pub fn minimum_time(&self, distance: f64) -> f64 {
        2.0 * (distance.max(0.0) / self.accel).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> LandingPlan {
        LandingPlan::new(AdaptiveSection::default(), &PlantParams::default(), 100.0, 1e-3)
    }

    fn approach(remaining: f64, speed: f64) -> Approach {
        Approach { direction: 1, remaining, speed, sigma: 0.0 }
    }

    /// Integrates the motor through the gap with the load at rest, the law fed what the
    /// loop feeds it (the backward difference of the sampled angle, corrected by
    /// [`LandingPlan::relative_speed`]), until the true flank at `flank` is met; the law
    /// believes it at `estimated` with σ `sigma`. Returns (time, landing speed).
    fn traverse(p: &LandingPlan, flank: f64, estimated: f64, sigma: f64) -> (f64, f64) {
        traverse_dry(p, flank, estimated, sigma, 0.0)
    }

    /// [`traverse`] with `fcm` N·m of dry friction on the motor: stuck while the torque
    /// stays within it, sliding against it.
    fn traverse_dry(
        p: &LandingPlan,
        flank: f64,
        estimated: f64,
        sigma: f64,
        fcm: f64,
    ) -> (f64, f64) {
        let PlantParams { jm, cm, .. } = PlantParams::default();
        let dt = 1e-3;
        let (mut x, mut v, mut x_prev, mut t, mut applied) = (0.0, 0.0_f64, 0.0, 0.0, 0.0);
        while t < 10.0 {
            let measured = (x - x_prev) / dt;
            let speed = p.relative_speed(measured, 0.0, applied);
            let ap = Approach { direction: 1, remaining: estimated - x, speed, sigma };
            applied = p.torque(&ap, measured, 0.0);
            x_prev = x;
            // Fine steps inside the period (torque held, friction on the true speed) to
            // find the contact instant.
            for _ in 0..100 {
                let h = dt / 100.0;
                let dry = if v != 0.0 { fcm * v.signum() } else { applied.clamp(-fcm, fcm) };
                let a = (applied - cm * v - dry) / jm;
                x += v * h + 0.5 * a * h * h;
                let next = v + a * h;
                // Sliding friction stops a body; it does not reverse it.
                v = if fcm > 0.0 && v != 0.0 && next * v < 0.0 { 0.0 } else { next };
                t += h;
                if x >= flank {
                    return (t, v);
                }
            }
        }
        (t, v)
    }

    #[test]
    fn a_planned_traversal_is_never_shorter_than_the_minimum_time_bound() {
        let p = plan();
        for distance in [0.02, 0.05, 0.1, 0.2, 0.4] {
            let (t, v) = traverse(&p, distance, distance, 0.0);
            let bound = p.minimum_time(distance);
            assert!(t >= bound, "{distance} rad in {t} s, bound {bound} s");
            assert!(t <= 3.0 * bound + 0.05, "{distance} rad in {t} s, bound {bound} s");
            let v_c = AdaptiveSection::default().landing_speed_rad_s;
            assert!((v - v_c).abs() <= 0.5 * v_c, "{distance} rad: lands at {v} rad/s");
        }
    }

    /// The creep is a speed servo: a motor whose dry friction the plan did not count would
    /// creep at v_c − fcm/(Jm·Kv), which for 0.3 N·m on eq. (28)'s motor is below zero —
    /// it would stall short of the flank.
    #[test]
    fn with_the_motors_dry_friction_in_the_model_the_creep_still_lands_at_its_speed() {
        let model = PlantParams { fcm: 0.3, ..PlantParams::default() };
        let p = LandingPlan::new(AdaptiveSection::default(), &model, 100.0, 1e-3);
        let v_c = AdaptiveSection::default().landing_speed_rad_s;
        for distance in [0.05, 0.2] {
            let (t, v) = traverse_dry(&p, distance, distance, 0.0, 0.3);
            assert!(t <= 3.0 * p.minimum_time(distance) + 0.05, "{distance} rad in {t} s");
            assert!((v - v_c).abs() <= 0.5 * v_c, "{distance} rad: lands at {v} rad/s");
        }
    }

    #[test]
    fn the_models_dry_friction_enters_the_torque_at_the_sign_the_bodies_move() {
        let dry = PlantParams { fcm: 0.3, fcl: 1.0, ..PlantParams::default() };
        let settings = AdaptiveSection::default();
        let with = LandingPlan::new(settings, &dry, 100.0, 1e-3);
        let without = LandingPlan::new(settings, &PlantParams::default(), 100.0, 1e-3);
        let creeping = approach(with.creep_margin(0.0) * 0.5, settings.landing_speed_rad_s);
        // The load at rest (its friction anywhere in ±fcl: nothing counted), the motor
        // creeping forward: +fcm.
        let extra = with.torque(&creeping, 0.02, 0.0) - without.torque(&creeping, 0.02, 0.0);
        assert!((extra - 0.3).abs() < 1e-9, "{extra}");
        // The load sliding forward at 1 rad/s: its friction brakes it by fcl/Jl, which the
        // motor need not supply toward the flank.
        let extra = with.torque(&creeping, 1.02, 1.0) - without.torque(&creeping, 1.02, 1.0);
        let jm_over_jl = dry.jm / dry.jl;
        assert!((extra - (0.3 - jm_over_jl * 1.0)).abs() < 1e-9, "{extra}");
        // Backward, mirrored.
        let back = Approach { direction: -1, ..creeping };
        let extra = with.torque(&back, -0.02, 0.0) - without.torque(&back, -0.02, 0.0);
        assert!((extra + 0.3).abs() < 1e-9, "{extra}");
    }

    #[test]
    fn the_whole_nominal_gap_is_crossed_within_a_fifth_above_the_minimum_time_bound() {
        // Accelerating at A and braking at 0.85·A takes √((1 + 1/0.85)/2) = 1.04× the
        // bang-bang bound; the creep through the last 0.1 mrad at 0.02 rad/s adds 5 ms.
        let p = plan();
        let (t, v) = traverse(&p, 0.2, 0.2, 0.0);
        let bound = p.minimum_time(0.2);
        assert!(t <= 1.2 * bound, "0.2 rad in {t} s, bound {bound} s");
        assert!(v <= 0.025, "lands at {v} rad/s");
        let expected = p.expected_time(0.2, 0.0);
        assert!((expected - t).abs() < 3e-3, "{t} s, expected {expected} s");
    }

    /// The horizon continues the traversal open loop: applied from the middle of the
    /// acceleration instead of the commands, it still brakes and meets the flank softly.
    #[test]
    fn the_planned_horizon_alone_finishes_a_traversal_softly() {
        let p = plan();
        let PlantParams { jm, cm, .. } = PlantParams::default();
        let dt = 1e-3;
        // 10 ticks into a traversal of 0.2 rad from rest: at A for 10 ms.
        let accel = p.accel;
        let (mut x, mut v) = (0.5 * accel * 1e-4, accel * 1e-2);
        let ap = Approach { direction: 1, remaining: 0.2 - x, speed: v, sigma: 0.0 };
        let first = p.torque(&ap, v, 0.0);
        let mut out = [0.0; 64];
        let n = p.horizon(&ap, v, 0.0, first, &mut out);
        assert!(n > 20 && n < 64, "{n} ticks planned");
        for &tm in std::iter::once(&first).chain(&out[..n]) {
            for _ in 0..100 {
                let h = dt / 100.0;
                let a = (tm - cm * v) / jm;
                x += v * h + 0.5 * a * h * h;
                v += a * h;
            }
        }
        // At the end of the plan the motor creeps within a few 0.1 mrad of the flank.
        assert!((0.2 - x).abs() < 5e-4, "{} rad short", 0.2 - x);
        assert!(v.abs() < 0.1, "moving at {v} rad/s at the flank");
    }

    #[test]
    fn the_landing_speed_is_the_creep_speed_wherever_the_flank_lies_in_the_band() {
        let p = plan();
        for sigma in [1e-4, 1e-3] {
            let band = p.band(sigma);
            let v_c = p.landing_speed(sigma);
            for offset in [-0.9 * band, 0.0, 0.9 * band] {
                let (_, v) = traverse(&p, 0.1 + offset, 0.1, sigma);
                assert!((v - v_c).abs() < 0.5 * v_c, "σ {sigma}, flank {offset}: lands at {v}");
            }
        }
    }

    #[test]
    fn past_the_band_without_contact_the_motor_searches_on_faster_the_farther_it_goes() {
        let p = plan();
        let s = AdaptiveSection::default();
        // A few mrad past the estimate (a flank estimate a few σ off): slowly.
        let (_, v) = traverse(&p, 0.103, 0.1, 1e-4);
        assert!(v <= 1.2 * s.search_speed_rad_s, "lands at {v} rad/s 3 mrad past the estimate");
        // A gap twice the estimate: found within a reversal of a 1 Hz reference, at
        // less than the search's speed a full 0.1 rad past.
        let (t, v) = traverse(&p, 0.2, 0.1, 1e-4);
        let bound = (s.search_speed_rad_s.powi(2) + 2.0 * s.search_accel_rad_s2 * 0.1).sqrt();
        assert!(v <= 1.2 * bound, "lands at {v} rad/s 0.1 rad past the estimate");
        assert!(t < 0.45, "a gap twice the estimate is found in {t} s, half a period 0.5 s");
    }

    #[test]
    fn the_profile_brakes_above_its_curve_and_accelerates_below_it() {
        let p = plan();
        assert!(!p.brakes(&approach(0.1, 0.5)));
        assert!(p.brakes(&approach(0.01, 5.0)));
        assert!(p.torque(&approach(0.1, 0.0), 0.0, 0.0) > 0.0);
        assert!(p.torque(&approach(0.01, 5.0), 5.0, 0.0) < 0.0);
    }

    #[test]
    fn the_torque_never_exceeds_the_budget_or_the_limit() {
        let p = plan();
        let budget = AdaptiveSection::default().budget_nm;
        for g in [-0.1, 0.0, 0.001, 0.05, 0.3] {
            for v in [-20.0, -1.0, 0.0, 1.0, 20.0] {
                let tm = p.torque(&approach(g, v), v, 0.0);
                // cm·ωm on top of the budget is the motor's own friction.
                assert!(tm.abs() <= budget + 0.3 * 20.0 + 1e-9, "g {g} v {v}: {tm}");
            }
        }
    }

    #[test]
    fn negative_movement_mirrors_the_torque() {
        let p = plan();
        let up = Approach { direction: 1, remaining: 0.05, speed: 1.0, sigma: 0.0 };
        let down = Approach { direction: -1, ..up };
        assert_eq!(p.torque(&up, 1.0, 0.0), -p.torque(&down, -1.0, 0.0));
    }
}
