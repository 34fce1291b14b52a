//! The drive's state at the present tick when its encoders report late.
//!
//! A servo drive on a field bus reports at tick k the angles of tick k − d (d = 2–4 in
//! cyclic synchronous torque mode). What happened in between is not unknown: the torques
//! applied over those d periods are exactly the ones the plant reported with its samples
//! (`applied_torque`). The predictor steps the controllers' model of the drive (eq. (1)
//! with the `[model]` parameters) from the late reading over those d torques: the state
//! at the sampling instant of this tick, what the laws would read from a drive without
//! delay (a Smith predictor).
//!
//! Each period is stepped in the mode the supervisor was in for it, never by where the
//! gap estimate puts the flanks — a prediction that placed an unlearnt flank would put
//! the load in motion where it coasts, or stop the motor at a flank that is not there:
//!
//! - in contact the two bodies move as one, eqs. (4)/(5) with a rigid shaft: the common
//!   speed follows (Tm − (cm + cl)·ω)/(Jm + Jl), the twist is held (the shaft's 41 Hz
//!   ringing over a few ms is the contact design's business, as without delay);
//! - in backlash mode the teeth are apart, eq. (3): the motor follows (Tm − cm·ωm)/Jm and
//!   the load coasts, −cl·ωl/Jl. The ticks between a landing and its detection are
//!   stepped in flight: at the creep speed they carry the motor a few µrad past the flank.
//!
//! Each step is exact for a held torque (the first-order flow of a viscous body).
//!
//! The reading's speeds are backward differences, the mean speeds of the period that
//! ends at the reading. The prediction starts from them plus half a period of the
//! acceleration of that period's mode and torque (the landing profile's own lag
//! correction, `control::landing`, for both bodies), so the predicted speeds are
//! instantaneous and carry no lag.
//!
//! The predictor also delays what the gap estimate learns from: the torque and the
//! supervisor's phase of the period that ends at the reading, so that the estimate pairs
//! each late reading with the torque that caused it.

use crate::control::gap::Phase;
use crate::model::params::PlantParams;
use crate::model::plant::PlantState;

/// What the drive reports at tick k about tick k − d.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// θm(k − d), rad.
    pub theta_m: f64,
    /// θl(k − d), rad.
    pub theta_l: f64,
    /// The backward difference of θm over the period ending at k − d, rad/s.
    pub omega_m: f64,
    /// The backward difference of θl over the period ending at k − d, rad/s.
    pub omega_l: f64,
}

/// One body with viscous friction under a held torque over one period, exactly:
/// J·ω̇ = u − c·ω.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Body {
    j: f64,
    c: f64,
    /// e^(−c·T/J).
    decay: f64,
    period_s: f64,
}

impl Body {
    fn new(j: f64, c: f64, period_s: f64) -> Self {
        Self { j, c, decay: (-c * period_s / j).exp(), period_s }
    }

    /// (θ, ω) one period later from (θ, ω) under torque `u`.
    fn step(&self, theta: f64, omega: f64, u: f64) -> (f64, f64) {
        let t = self.period_s;
        if self.c == 0.0 {
            let accel = u / self.j;
            return (theta + omega * t + 0.5 * accel * t * t, omega + accel * t);
        }
        let terminal = u / self.c;
        let excess = omega - terminal;
        let omega_1 = terminal + excess * self.decay;
        (theta + terminal * t + excess * (1.0 - self.decay) * self.j / self.c, omega_1)
    }

    /// ω̇ at speed ω under torque `u`.
    fn accel(&self, omega: f64, u: f64) -> f64 {
        (u - self.c * omega) / self.j
    }
}

/// The state at the present tick from a reading d ticks late and the torques since.
/// Real-time path: the history is allocated once, at construction.
#[derive(Debug, Clone)]
pub struct Predictor {
    /// Motor and load alone (teeth apart), and the two as one (contact).
    motor: Body,
    load: Body,
    rigid: Body,
    period_s: f64,
    /// The speeds are raw backward differences whose half-period lag is corrected.
    raw_speeds: bool,
    /// The torques applied over the last d + 1 periods and the supervisor's phase in
    /// each, a ring: the oldest is the period that ends at the reading.
    torques: Vec<f64>,
    phases: Vec<Phase>,
    /// Where the next period is written.
    next: usize,
    /// How many periods of the ring are valid since the last reset.
    filled: usize,
}

impl Predictor {
    /// A predictor across `delay_ticks` for the drive `model` at `period_s`, on raw
    /// backward differences (`raw_speeds`) or filtered speeds; `None` with no delay (the
    /// readings are the present).
    pub fn new(
        model: &PlantParams,
        period_s: f64,
        delay_ticks: u32,
        raw_speeds: bool,
    ) -> Option<Self> {
        if delay_ticks == 0 {
            return None;
        }
        let depth = delay_ticks as usize + 1;
        Some(Self {
            motor: Body::new(model.jm, model.cm, period_s),
            load: Body::new(model.jl, model.cl, period_s),
            rigid: Body::new(model.jm + model.jl, model.cm + model.cl, period_s),
            period_s,
            raw_speeds,
            torques: vec![0.0; depth],
            phases: vec![Phase::Other; depth],
            next: 0,
            filled: 0,
        })
    }

    /// d, ticks.
    pub fn delay_ticks(&self) -> u32 {
        (self.torques.len() - 1) as u32
    }

    /// The history no longer joins up (a new run, or ticks lost to a stall, whose torques
    /// were never reported): predictions wait for d + 1 consecutive periods again.
    pub fn reset(&mut self) {
        self.filled = 0;
    }

    /// Notes the period that ends at this tick: the torque the plant applied over it and
    /// the supervisor's phase for it. Real-time path.
    pub fn push(&mut self, applied: f64, phase: Phase) {
        let n = self.torques.len();
        self.torques[self.next] = if applied.is_finite() { applied } else { 0.0 };
        self.phases[self.next] = phase;
        self.next = (self.next + 1) % n;
        self.filled = (self.filled + 1).min(n);
    }

    /// Whether the history covers the reading's period and the d after it.
    pub fn ready(&self) -> bool {
        self.filled == self.torques.len()
    }

    /// The torque and the phase of the period that ends at the reading, once
    /// [`Predictor::ready`]: what the gap estimate pairs with the late reading.
    pub fn at_reading(&self) -> Option<(f64, Phase)> {
        self.ready().then(|| (self.torques[self.next], self.phases[self.next]))
    }

    /// The state at this tick from `reading` (d ticks late), or `None` before the history
    /// is [`Predictor::ready`] or on a non-finite reading. Real-time path: no allocation;
    /// d steps of two first-order flows.
    pub fn predict(&self, reading: &Reading) -> Option<PlantState> {
        let r = reading;
        let finite = [r.theta_m, r.theta_l, r.omega_m, r.omega_l].iter().all(|v| v.is_finite());
        if !(self.ready() && finite) {
            return None;
        }
        let n = self.torques.len();
        let mut x = PlantState {
            theta_m: r.theta_m,
            theta_l: r.theta_l,
            omega_m: r.omega_m,
            omega_l: r.omega_l,
        };
        if self.raw_speeds {
            // Mean speeds over the period → speeds at its end: half a period of the
            // acceleration of that period's mode and torque.
            let (u, phase) = (self.torques[self.next], self.phases[self.next]);
            let (am, al) = self.accelerations(&x, u, phase);
            x.omega_m += 0.5 * self.period_s * am;
            x.omega_l += 0.5 * self.period_s * al;
        }
        for i in 1..n {
            let slot = (self.next + i) % n;
            x = self.step(&x, self.torques[slot], self.phases[slot]);
        }
        Some(x)
    }

    /// The two bodies' accelerations at `x` under torque `u` in `phase`'s mode.
    fn accelerations(&self, x: &PlantState, u: f64, phase: Phase) -> (f64, f64) {
        if phase == Phase::Contact {
            let a = self.rigid.accel(self.common_speed(x), u);
            (a, a)
        } else {
            (self.motor.accel(x.omega_m, u), self.load.accel(x.omega_l, 0.0))
        }
    }

    /// The speed of the two bodies' common motion (their momentum over their inertia).
    fn common_speed(&self, x: &PlantState) -> f64 {
        (self.motor.j * x.omega_m + self.load.j * x.omega_l) / self.rigid.j
    }

    /// One period of torque `u` in `phase`'s mode.
    fn step(&self, x: &PlantState, u: f64, phase: Phase) -> PlantState {
        if phase == Phase::Contact {
            // The common motion moves both; each body keeps its speed relative to it.
            let w = self.common_speed(x);
            let (moved, w_1) = self.rigid.step(0.0, w, u);
            let t = self.period_s;
            PlantState {
                theta_m: x.theta_m + moved + (x.omega_m - w) * t,
                theta_l: x.theta_l + moved + (x.omega_l - w) * t,
                omega_m: x.omega_m + (w_1 - w),
                omega_l: x.omega_l + (w_1 - w),
            }
        } else {
            let (theta_m, omega_m) = self.motor.step(x.theta_m, x.omega_m, u);
            let (theta_l, omega_l) = self.load.step(x.theta_l, x.omega_l, 0.0);
            PlantState { theta_m, theta_l, omega_m, omega_l }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::plant::{ContactMode, IntegratorSettings, Plant};
    use crate::model::sensing::{SensingSpec, SensorModel};

    const T: f64 = 1e-3;

    /// A true drive (the model itself) read `d` ticks late, and a predictor fed as the
    /// supervisor feeds it, with the phase of each period the truth's mode at its start.
    /// Returns the worst errors (θd rad, ωd rad/s) of the prediction while the teeth stay
    /// apart from the reading's period to the present, of the prediction anywhere, and
    /// of the raw late reading, against the truth at the present tick: a traversal of the
    /// gap at ±40 N·m, a landing, then pressing the flank.
    fn run(d: u32) -> [[f64; 2]; 3] {
        let model = PlantParams::default();
        let mut truth = Plant::new(model, IntegratorSettings::default(), T).unwrap();
        let mut encoders = SensorModel::new(SensingSpec { delay_ticks: d, ..Default::default() });
        let mut predictor = Predictor::new(&model, T, d, true).unwrap();
        let mut worst = [[0.0f64; 2]; 3];
        let mut modes = std::collections::VecDeque::new();
        let mut previous: Option<[f64; 2]> = None;
        let (mut applied, mut phase) = (0.0, Phase::Other);
        for k in 0..400 {
            let s = truth.state();
            modes.push_front(truth.mode());
            modes.truncate(d as usize + 2);
            let apart = modes.iter().all(|m| *m == ContactMode::Gap);
            let together = modes.iter().all(|m| *m == ContactMode::Positive);
            let [tm, tl] = encoders.read(s.theta_m, s.theta_l);
            let [wm, wl] = previous.map_or([0.0; 2], |[pm, pl]| [(tm - pm) / T, (tl - pl) / T]);
            previous = Some([tm, tl]);
            predictor.push(applied, phase);
            let reading = Reading { theta_m: tm, theta_l: tl, omega_m: wm, omega_l: wl };
            if let Some(p) = predictor.predict(&reading)
                && k > 2 * d as usize + 2
            {
                let (td, wd) = (s.theta_m - s.theta_l, s.omega_m - s.omega_l);
                let e_pred =
                    [(p.theta_m - p.theta_l - td).abs(), (p.omega_m - p.omega_l - wd).abs()];
                // The common motion's speed: θl and ωl.
                let e_common = [(p.theta_l - s.theta_l).abs(), (p.omega_l - s.omega_l).abs()];
                let e_raw = [(tl - s.theta_l).abs(), (wl - s.omega_l).abs()];
                for i in 0..2 {
                    if apart {
                        worst[0][i] = worst[0][i].max(e_pred[i]);
                    }
                    if together {
                        worst[1][i] = worst[1][i].max(e_common[i]);
                        worst[2][i] = worst[2][i].max(e_raw[i]);
                    }
                }
            }
            applied = match k {
                0..120 => 40.0,
                120..200 => -40.0,
                _ => 5.0,
            };
            phase = if truth.mode() == ContactMode::Gap { Phase::Other } else { Phase::Contact };
            truth.step(applied);
        }
        worst
    }

    #[test]
    fn no_delay_needs_no_prediction() {
        assert!(Predictor::new(&PlantParams::default(), T, 0, true).is_none());
    }

    #[test]
    fn a_prediction_waits_for_the_reading_period_and_the_d_after_it() {
        let mut p = Predictor::new(&PlantParams::default(), T, 2, true).unwrap();
        let r = Reading { theta_m: 0.0, theta_l: 0.0, omega_m: 0.0, omega_l: 0.0 };
        for _ in 0..2 {
            p.push(1.0, Phase::Flight);
            assert!(p.predict(&r).is_none());
            assert!(p.at_reading().is_none());
        }
        p.push(2.0, Phase::Contact);
        assert!(p.predict(&r).is_some());
        // The oldest of the three periods is the one that ends at the reading.
        assert_eq!(p.at_reading(), Some((1.0, Phase::Flight)));
        p.push(3.0, Phase::Other);
        assert_eq!(p.at_reading(), Some((1.0, Phase::Flight)));
        p.push(4.0, Phase::Other);
        assert_eq!(p.at_reading(), Some((2.0, Phase::Contact)));
        p.reset();
        assert!(p.predict(&r).is_none());
        let bad = Reading { theta_m: f64::NAN, ..r };
        for _ in 0..3 {
            p.push(0.0, Phase::Contact);
        }
        assert!(p.predict(&r).is_some() && p.predict(&bad).is_none());
    }

    #[test]
    fn the_prediction_is_the_present_state_for_every_delay() {
        for d in 1..=4 {
            let [gap, together, raw] = run(d);
            // The late reading is off by d ticks of motion: mrad and rad/s.
            assert!(raw[0] > 1e-2 && raw[1] > 1.0, "d = {d}: raw errors {raw:?}");
            // Teeth apart each step is exact and the lag correction nearly so (measured:
            // 6e-8·d rad, 6e-5 rad/s).
            assert!(gap[0] < 1e-6 && gap[1] < 1e-3, "d = {d}: in the gap {gap:?}");
            // Pressed together after a hard landing the shaft rings at 41 Hz, which the
            // rigid model leaves out: θl still ≥ 6× closer than the reading (measured
            // 17× at d = 1, 6.6× at d = 4), ωl closer.
            assert!(together[0] < raw[0] / 6.0, "d = {d}: {together:?} {raw:?}");
            assert!(together[1] < raw[1], "d = {d}: {together:?} {raw:?}");
        }
    }

    #[test]
    fn in_contact_the_bodies_move_as_one_and_apart_the_load_coasts() {
        let model = PlantParams::default();
        let mut p = Predictor::new(&model, T, 1, false).unwrap();
        let at_rest = Reading { theta_m: 0.1, theta_l: 0.0, omega_m: 0.0, omega_l: 0.0 };
        p.push(0.0, Phase::Contact);
        p.push(50.0, Phase::Contact);
        let pushed = p.predict(&at_rest).unwrap();
        assert!(pushed.omega_l > 0.0 && pushed.omega_l == pushed.omega_m, "{pushed:?}");
        let twist = pushed.theta_m - pushed.theta_l;
        assert!((twist - 0.1).abs() < 1e-15, "{twist}");
        p.push(50.0, Phase::Flight);
        let flying = p.predict(&at_rest).unwrap();
        assert_eq!((flying.theta_l, flying.omega_l), (0.0, 0.0));
        // The motor alone takes the torque: Jm instead of Jm + Jl.
        let ratio = flying.omega_m / pushed.omega_m;
        let expected = (model.jm + model.jl) / model.jm;
        assert!((ratio / expected - 1.0).abs() < 1e-3, "{ratio} vs {expected}");
    }
}
