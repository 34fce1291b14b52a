//! The `adaptive` strategy's traversal of the gap: a speed profile in the relative
//! coordinate, re-planned every tick from the measured state.
//!
//! Inside the gap the load coasts (eq. 3) and the relative coordinate θd = θm − θl obeys
//!
//! ```text
//! θ̈d = (Tm − cm·ωm)/Jm + cl·ωl/Jl
//! ```
//!
//! so the motor torque sets the relative acceleration directly and the traversal is a
//! double integrator with the torque budget as its bound. With g the remaining distance
//! to the estimated flank and v the relative speed toward it, the law asks for the speed
//!
//! ```text
//! v*(g) = min( √(v_c² + 2·A·(g − m)),  v_c + λ·(g − m) )   for g > m
//!       = v_c                                                 within the landing band
//!       = v_s                                                 past it without contact
//! ```
//!
//! A = budget/Jm: braking at the budget (the minimum-time profile); the linear branch, an
//! exponential approach with time constant 1/λ, takes over at low speed so that the last
//! metres per second are shed smoothly over many ticks instead of in one. m, the creep
//! margin, is a minimum distance plus a few σ of the flank's estimate: the motor reaches
//! the creep speed v_c before the earliest place the flank plausibly is, and meets it at
//! that speed wherever it really is inside the band. Past the band without contact the
//! gap is larger than believed, and the motor searches on at v_s, still slow enough to
//! land softly. A relative-speed servo with gain Kv and the profile's own deceleration as
//! feedforward tracks v*; accelerating is the servo saturating at the budget.
//!
//! The supervisor uses the same profile for the phase (decelerate once v ≥ v*, the
//! adaptive form of eq. (24)) and leaves the episode on contact evidence instead of on
//! θd ≥ a (the adaptive form of eq. (25)).

use crate::config::AdaptiveSection;
use crate::gap::GapEstimate;
use crate::params::PlantParams;

/// The traversal profile for one drive and one set of settings. Pure; real-time path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LandingPlan {
    settings: AdaptiveSection,
    jm: f64,
    cm: f64,
    /// cl/Jl, 1/s.
    load_decay: f64,
    /// A = budget/Jm, rad/s².
    accel: f64,
    limit: f64,
    period_s: f64,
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
    /// The approach to the flank of direction `d` for θd, ω̂d and the gap estimate.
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
    /// period.
    pub fn new(
        settings: AdaptiveSection,
        model: &PlantParams,
        torque_limit_nm: f64,
        period_s: f64,
    ) -> Self {
        let budget = settings.budget_nm.min(torque_limit_nm);
        Self {
            settings,
            jm: model.jm,
            cm: model.cm,
            load_decay: model.cl / model.jl,
            accel: budget / model.jm,
            limit: torque_limit_nm,
            period_s,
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

    /// v*: the speed toward the flank the profile asks for at this approach, rad/s.
    pub fn target_speed(&self, ap: &Approach) -> f64 {
        self.profile(ap).0
    }

    /// v* and its rate of change along the profile, dv*/dt = dv*/dg·(−v): −A·v/v* on the
    /// braking branch, −λ·v on the linear one, 0 while creeping or searching.
    fn profile(&self, ap: &Approach) -> (f64, f64) {
        let s = &self.settings;
        let v_c = self.landing_speed(ap.sigma);
        let excess = ap.remaining - self.creep_margin(ap.sigma);
        if excess > 0.0 {
            let braking = (v_c * v_c + 2.0 * self.accel * excess).sqrt();
            let linear = v_c + s.approach_rate_per_s * excess;
            let rate = match (ap.speed > 0.0, braking <= linear) {
                (false, _) => 0.0,
                (true, true) => -self.accel * ap.speed / braking,
                (true, false) => -s.approach_rate_per_s * ap.speed,
            };
            (braking.min(linear), rate)
        } else if ap.remaining >= -self.band(ap.sigma) {
            (v_c, 0.0)
        } else {
            (s.search_speed_rad_s.max(v_c), 0.0)
        }
    }

    /// The relative acceleration toward the flank the law asks for, rad/s²: the servo on
    /// v* with the profile's own deceleration fed forward, bounded by the budget.
    pub fn acceleration(&self, ap: &Approach) -> f64 {
        let (target, feedforward) = self.profile(ap);
        (feedforward + self.settings.speed_gain_per_s * (target - ap.speed))
            .clamp(-self.accel, self.accel)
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
        // θ̈d = (Tm − cm·ωm)/Jm + (cl/Jl)·ωl  ⇒  Tm = Jm·(d·a − (cl/Jl)·ωl) + cm·ωm.
        let tm =
            self.jm * (d * self.acceleration(ap) - self.load_decay * omega_l) + self.cm * omega_m;
        tm.clamp(-self.limit, self.limit)
    }

    /// About how long this profile takes to cross `distance` from rest, s: bang-bang at
    /// the budget to the creep margin, the exponential tail from A/λ down to the creep
    /// speed, and the creep.
    pub fn expected_time(&self, distance: f64, sigma: f64) -> f64 {
        let s = &self.settings;
        let v_c = self.landing_speed(sigma);
        let margin = self.creep_margin(sigma);
        let v_tail = (self.accel / s.approach_rate_per_s).max(v_c);
        self.minimum_time((distance - margin).max(0.0))
            + (v_tail / v_c).ln() / s.approach_rate_per_s
            + margin / v_c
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
    /// loop feeds it (the backward difference of the sampled angle as the speed), until
    /// the true flank at `flank` is met; the law believes it at `estimated` with σ `sigma`.
    /// Returns (time, landing speed).
    fn traverse(p: &LandingPlan, flank: f64, estimated: f64, sigma: f64) -> (f64, f64) {
        let PlantParams { jm, cm, .. } = PlantParams::default();
        let dt = 1e-3;
        let (mut x, mut v, mut x_prev, mut t) = (0.0, 0.0, 0.0, 0.0);
        while t < 10.0 {
            let measured = (x - x_prev) / dt;
            let ap = Approach { direction: 1, remaining: estimated - x, speed: measured, sigma };
            let a = (p.torque(&ap, measured, 0.0) - cm * measured) / jm;
            // Fine steps inside the period (torque held) to find the contact instant.
            for _ in 0..100 {
                let h = dt / 100.0;
                x += v * h + 0.5 * a * h * h;
                v += a * h;
                t += h;
                if x >= flank {
                    return (t, v);
                }
            }
            x_prev = x - v * dt + 0.5 * a * dt * dt;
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
    fn past_the_band_without_contact_the_motor_searches_on_slowly() {
        let p = plan();
        let (_, v) = traverse(&p, 0.13, 0.1, 1e-4);
        let v_s = AdaptiveSection::default().search_speed_rad_s;
        assert!(v <= 1.2 * v_s, "lands at {v} rad/s 30 mrad past the estimate");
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
