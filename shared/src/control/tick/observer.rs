//! Stage 2 of the supervisor's tick: observe (docs/architecture.md §4). Speeds from the
//! readings, the drive's delay measured and predicted across, the gap estimate and its
//! shaft torque, and the stall window of the adaptive landing.

use crate::config::Config;
use crate::control::estimate::SpeedEstimator;
use crate::control::gap::{GapEstimate, GapEstimator, GapNews, Phase};
use crate::control::landing::LandingPlan;
use crate::control::observe::{DelayProbe, Predictor, Reading, Sensing, ShaftObserver};
use crate::control::supervisor::STALL_WINDOW;
use crate::control::tick::intake::Inputs;
use crate::model::params::PlantParams;

/// What a predictor is built from, but the delay.
#[derive(Debug, Clone, Copy)]
struct PredictionSpec {
    model: PlantParams,
    period_s: f64,
    raw_speeds: bool,
    sensing: Option<Sensing>,
    delay_ticks: u32,
}

impl PredictionSpec {
    fn build(&self) -> Option<Predictor> {
        Predictor::new(&self.model, self.period_s, self.delay_ticks, self.raw_speeds, self.sensing)
    }
}

/// The state the controllers act on this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    /// θm, rad: the reading, or its prediction across the delay.
    pub theta_m: f64,
    /// θl, rad.
    pub theta_l: f64,
    /// ω̂m, rad/s.
    pub omega_m: f64,
    /// ω̂l, rad/s.
    pub omega_l: f64,
    /// ω̂d at the sampling instant, rad/s: the prediction's, or the backward
    /// differences' corrected for their lag by the landing profile.
    pub omega_d: f64,
    /// θm, θl and the speeds are the prediction across the drive's delay.
    pub predicted: bool,
    /// θd(k) − θd(k − STALL_WINDOW) of the readings, rad; NaN until the window is full.
    pub theta_d_moved: f64,
}

/// The observe stage.
#[derive(Debug, Clone)]
pub struct Observer {
    speed_m: SpeedEstimator,
    speed_l: SpeedEstimator,
    estimator: GapEstimator,
    /// T̂s filtered, on encoders that are not ideal.
    shaft: Option<ShaftObserver>,
    /// The state at the present tick when the model says the drive reports late.
    predictor: Option<Predictor>,
    prediction: PredictionSpec,
    /// The drive's delay measured from torque steps, and news of it for the events.
    probe: DelayProbe,
    delay_news: Option<(u32, u32)>,
    gap_news: Option<GapNews>,
    /// θd of the last STALL_WINDOW readings (ring), and how many are valid.
    theta_d_history: [f64; STALL_WINDOW],
    /// |ω̂d| of the same readings: the landing speed a traversal reports is their
    /// largest, since contact is confirmed a few ticks after the flank is met.
    speed_history: [f64; STALL_WINDOW],
    history_len: usize,
}

impl Observer {
    /// The observer of the run configuration: of its `[model]`, never of the plant's
    /// truth.
    pub fn new(cfg: &Config) -> Self {
        let model = cfg.model_params();
        let dt = cfg.timing.period_s;
        let s = cfg.supervisor;
        let (counts, noise) = cfg.model_encoders();
        let prediction = PredictionSpec {
            model,
            period_s: dt,
            raw_speeds: s.velocity_filter_hz == 0.0,
            sensing: Sensing::of(counts, noise, cfg.adaptive.observer_torque_sigma_nm),
            delay_ticks: cfg.model_delay_ticks(),
        };
        let shaft_walk = cfg.adaptive.shaft_torque_walk_nm_per_sqrt_s;
        let estimator = GapEstimator::new(cfg.estimator, &model, dt).with_contact_threshold(
            cfg.adaptive.contact_torque_nm,
            0.5 * cfg.adaptive.budget_nm.min(s.torque_limit_nm),
        );
        Self {
            speed_m: SpeedEstimator::new(dt, s.velocity_filter_hz),
            speed_l: SpeedEstimator::new(dt, s.velocity_filter_hz),
            estimator,
            shaft: prediction.sensing.filter(|_| shaft_walk > 0.0).map(|s| {
                ShaftObserver::new(&model, dt, s.reading_sigma_rad, shaft_walk * dt.sqrt())
            }),
            predictor: prediction.build(),
            prediction,
            probe: DelayProbe::new(model.jm, dt),
            delay_news: None,
            gap_news: None,
            theta_d_history: [0.0; STALL_WINDOW],
            speed_history: [0.0; STALL_WINDOW],
            history_len: 0,
        }
    }

    /// One tick. `phase` is the mode in force over the period that ends now; `adaptive`
    /// whether the adaptive strategy is in charge (it alone acts on the prediction).
    /// Real-time path.
    pub fn observe(
        &mut self,
        inp: &Inputs,
        phase: Phase,
        adaptive: bool,
        landing: &LandingPlan,
    ) -> Observed {
        let omega_m = self.speed_m.update_over(inp.theta_m, inp.elapsed);
        let omega_l = self.speed_l.update_over(inp.theta_l, inp.elapsed);
        // The gap estimate learns from the reading, the torque applied over the period
        // that ends at it and the mode that was in force for that period: [k−1, k), or
        // d periods earlier when the drive reports d ticks late.
        let (torque_at_reading, phase_at_reading) = self.delay_line(inp, phase, adaptive);
        // The adaptive strategy acts on the present: a late reading predicted across the
        // delay. The filter takes in every reading, so that a swap to `adaptive` finds it
        // warm.
        let reading = Reading { theta_m: inp.theta_m, theta_l: inp.theta_l, omega_m, omega_l };
        let predicted = self.predictor.as_mut().and_then(|p| p.update(&reading));
        // The gap estimate reads the readings themselves (its shaft torque is built for
        // backward differences and its contact test for their noise, measured in flight);
        // with `adaptive.shaft_torque_walk_nm_per_sqrt_s` its contact test reads T̂s from
        // the motor filter instead.
        let shaft_torque = self.shaft.as_mut().map(|o| {
            if !inp.contiguous() {
                o.reset();
            }
            (o.update(inp.theta_m, torque_at_reading), o.sigma_nm())
        });
        let theta_d_moved = self.learn(
            inp.contiguous(),
            shaft_torque,
            inp.theta_m - inp.theta_l,
            omega_m,
            omega_m - omega_l,
            torque_at_reading,
            phase_at_reading,
        );
        match predicted.filter(|_| adaptive) {
            Some(s) => Observed {
                theta_m: s.theta_m,
                theta_l: s.theta_l,
                omega_m: s.omega_m,
                omega_l: s.omega_l,
                omega_d: s.omega_m - s.omega_l,
                predicted: true,
                theta_d_moved,
            },
            None => Observed {
                theta_m: inp.theta_m,
                theta_l: inp.theta_l,
                omega_m,
                omega_l,
                omega_d: landing.relative_speed(omega_m, omega_l, inp.applied),
                predicted: false,
                theta_d_moved,
            },
        }
    }

    /// The gap estimate now.
    pub fn estimate(&self) -> GapEstimate {
        self.estimator.estimate()
    }

    /// T̂s, the motor-side shaft-torque estimate, N·m.
    pub fn shaft_torque(&self) -> f64 {
        self.estimator.shaft_torque()
    }

    /// The shaft torque above which contact is taken as met, N·m: clear of T̂s's own
    /// noise; before that noise has been seen in flight only a hard hit is.
    pub fn contact_threshold(&self) -> f64 {
        self.estimator.contact_threshold()
    }

    /// An adaptive landing met its flank in direction `d`: the estimate learns the
    /// contact point.
    pub fn contact_met(&mut self, d: i8) {
        if let Some(news) = self.estimator.contact_met(d) {
            self.gap_news = Some(news);
        }
    }

    /// The largest |ω̂d| of the stall window, rad/s.
    pub fn recent_peak_speed(&self) -> f64 {
        self.speed_history.iter().fold(0.0, |m: f64, &v| m.max(v))
    }

    /// News of a delay measured that the model did not assume: (measured, assumed), once.
    pub fn take_delay_news(&mut self) -> Option<(u32, u32)> {
        self.delay_news.take()
    }

    /// News of the gap estimate, once.
    pub fn take_gap_news(&mut self) -> Option<GapNews> {
        self.gap_news.take()
    }

    /// Notes the period that ends at this tick in the predictor's history (started over
    /// after a gap in the input, whose torques were never reported); returns the torque
    /// and the phase of the period that ends at the reading.
    fn delay_line(&mut self, inp: &Inputs, phase: Phase, adaptive: bool) -> (f64, Phase) {
        // A step that starts an adaptive traversal probes the delay.
        self.measure_delay(inp, phase == Phase::Flight && adaptive);
        let Some(p) = &mut self.predictor else {
            return (inp.applied, phase);
        };
        if !inp.contiguous() {
            p.reset();
        }
        p.push(inp.applied, phase);
        p.at_reading().unwrap_or((inp.applied, phase))
    }

    /// Feeds the delay probe; a delay measured that the model does not assume is taken
    /// from now on (the predictor rebuilt for it, once per change) and reported.
    fn measure_delay(&mut self, inp: &Inputs, armed: bool) {
        if !inp.contiguous() {
            self.probe.interrupt();
            return;
        }
        if let Some(d) = self.probe.update(inp.tick, inp.applied, inp.theta_m, armed)
            && d != self.prediction.delay_ticks
        {
            self.delay_news = Some((d, self.prediction.delay_ticks));
            self.prediction.delay_ticks = d;
            self.predictor = self.prediction.build();
        }
    }

    /// Feeds one sample to the gap estimate (reset across a gap in the input) and the
    /// stall window; returns how far θd moved over the window (NaN until it is full).
    #[allow(clippy::too_many_arguments)]
    fn learn(
        &mut self,
        contiguous: bool,
        shaft_torque: Option<(f64, f64)>,
        theta_d: f64,
        omega_m: f64,
        omega_d: f64,
        torque: f64,
        phase: Phase,
    ) -> f64 {
        if !contiguous {
            self.estimator.interrupt();
            self.history_len = 0;
        } else if let Some(news) =
            self.estimator.update(theta_d, omega_m, omega_d, torque, phase, shaft_torque)
        {
            self.gap_news = Some(news);
        }
        let slot = self.history_len % STALL_WINDOW;
        let theta_d_moved = if self.history_len >= STALL_WINDOW {
            theta_d - self.theta_d_history[slot]
        } else {
            f64::NAN
        };
        self.theta_d_history[slot] = theta_d;
        self.speed_history[slot] = omega_d.abs();
        self.history_len = self.history_len.saturating_add(1);
        theta_d_moved
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::plant::{IntegratorSettings, Plant};
    use crate::model::sensing::{SensingSpec, SensorModel};

    fn inputs(tick: u64, theta_m: f64, theta_l: f64, applied: f64) -> Inputs {
        Inputs {
            tick,
            theta_m,
            theta_l,
            theta_r: 0.0,
            delta_theta_r: 0.0,
            theta_m_prev: theta_m,
            d_theta_r: 0.0,
            dd_theta_r: 0.0,
            elapsed: 1,
            applied,
        }
    }

    #[test]
    fn the_stall_window_fills_before_it_measures_and_starts_over_after_a_gap() {
        let cfg = Config::default();
        let landing = LandingPlan::from_config(&cfg);
        let mut obs = Observer::new(&cfg);
        let step = 1e-3;
        for k in 0..STALL_WINDOW as u64 {
            let o =
                obs.observe(&inputs(k, k as f64 * step, 0.0, 0.0), Phase::Flight, true, &landing);
            assert!(o.theta_d_moved.is_nan(), "tick {k}: the window is not full");
        }
        let k = STALL_WINDOW as u64;
        let o = obs.observe(&inputs(k, k as f64 * step, 0.0, 0.0), Phase::Flight, true, &landing);
        assert!((o.theta_d_moved - STALL_WINDOW as f64 * step).abs() < 1e-12);
        assert!((obs.recent_peak_speed() - step / cfg.timing.period_s).abs() < 1e-6);
        let gap = Inputs { elapsed: 3, ..inputs(k + 3, 0.0, 0.0, 0.0) };
        assert!(obs.observe(&gap, Phase::Flight, true, &landing).theta_d_moved.is_nan());
    }

    /// A drive read 2 ticks late under a model that assumes none, stepped ±60 N·m in
    /// flight: the observer measures the delay, says so once, and predicts across it.
    #[test]
    fn a_delay_the_model_does_not_assume_is_measured_reported_once_and_predicted_across() {
        let cfg = Config::default();
        assert_eq!(cfg.model_delay_ticks(), 0);
        let landing = LandingPlan::from_config(&cfg);
        let mut obs = Observer::new(&cfg);
        let model = cfg.model_params();
        let dt = cfg.timing.period_s;
        let mut truth = Plant::new(model, IntegratorSettings::default(), dt).unwrap();
        let mut encoders =
            SensorModel::new(SensingSpec { delay_ticks: 2, ..SensingSpec::default() });
        let (mut applied, mut news, mut predicted) = (0.0, Vec::new(), 0);
        for k in 0..2000u64 {
            let s = truth.state();
            let [tm, tl] = encoders.read(s.theta_m, s.theta_l);
            let o = obs.observe(&inputs(k, tm, tl, applied), Phase::Flight, true, &landing);
            predicted += usize::from(o.predicted);
            news.extend(obs.take_delay_news());
            applied = if (k / 100) % 2 == 1 { 60.0 } else { -60.0 } - 0.3 * s.omega_m;
            truth.step(applied);
        }
        assert_eq!(news, [(2, 0)]);
        assert!(predicted > 1000, "{predicted} predicted ticks");
    }

    #[test]
    fn only_the_adaptive_strategy_acts_on_the_prediction() {
        let mut cfg = Config::default();
        cfg.plant.sensor_delay_ticks = 2;
        let landing = LandingPlan::from_config(&cfg);
        for adaptive in [false, true] {
            let mut obs = Observer::new(&cfg);
            let mut last = None;
            for k in 0..10 {
                last = Some(obs.observe(
                    &inputs(k, 0.0, 0.0, 1.0),
                    Phase::Contact,
                    adaptive,
                    &landing,
                ));
            }
            assert_eq!(last.unwrap().predicted, adaptive);
        }
    }
}
