//! The supervisory controller of §3.4 as pure state machines: mode estimation with the
//! jitter threshold β (eqs. 20–23), the switch to deceleration (eqs. 24/26), the return
//! to contact (eqs. 25/27), and the composition of the active instances' outputs into
//! one safe motor torque. Which instance of a slot is active (swaps, failover) is
//! decided in `arbiter`.
//!
//! How this project reads the paper where it is vague:
//! - The direction of movement is the sign of an *indicator*: the paper's e = θr − θl,
//!   the contact controller's torque demand, or (default, [`DirectionSignal::Load`]) the
//!   shaft torque the load needs to follow θr. A hysteresis band keeps the last direction
//!   until the indicator clearly crosses zero. With zero hysteresis and `error`, e ≥ 0
//!   means positive as in (17).
//! - Eqs. (20)–(23) decide *entry* into backlash mode from contact. Once inside,
//!   (24)–(27) govern; a reversed direction mid-gap starts a new episode (if the gap to
//!   the new flank exceeds β) or returns to contact (if that flank is already reached).
//! - (24) and the first part of (25) are evaluated on the measurement of the tick, so a
//!   fast traversal may pass accelerate → decelerate → contact within one tick; the
//!   second part of (25), |U−| < μ, is evaluated on the compensator's output of the
//!   same tick, and then the contact controller's output of that tick is applied.

use crate::config::{Config, DirectionSignal, LawKind, SupervisorSection};
use crate::control::estimate::SpeedEstimator;
use crate::control::gap::{GapEstimate, GapEstimator, GapNews, Phase};
use crate::control::landing::{Approach, LandingPlan};
use crate::control::observe::{DelayProbe, Predictor, Reading, Sensing};
use crate::model::params::PlantParams;
use crate::wire::{
    ActuatorSample, ControlSample, CycleSample, EventKind, EventSample, FLAG_CREEP,
    FLAG_END_OF_RUN, FLAG_FALLBACK, FLAG_PREDICTED, FLAG_SATURATED, ModeCode, NAME_LEN,
    ReferenceSample, STATE_LEN, SensorSample,
};

/// Thresholds of the mode machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeParams {
    /// Nominal half gap a, rad.
    pub a: f64,
    /// β of eqs. (20)–(23), rad.
    pub beta: f64,
    /// γ of eqs. (24)/(26).
    pub gamma: f64,
    /// μ of eqs. (25)/(27), N·m.
    pub mu: f64,
    /// Hysteresis on the direction indicator.
    pub hysteresis: f64,
}

/// One pass through the gap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Episode {
    /// +1 positive movement (toward θd = +a), −1 negative.
    pub direction: i8,
    /// Accelerate (eq. 9) or Decelerate (eq. 13).
    pub phase: ModeCode,
    /// s: the gap to cross at entry, rad (eq. 24).
    pub gap_at_entry: f64,
    /// θm at the entry tick, rad (eq. 10).
    pub entry_theta_m: f64,
    /// θ′m, one sample before entry, rad (eq. 10).
    pub entry_theta_m_prev: f64,
    /// Ticks of this episode spent creeping (adaptive landing), for the stall test.
    pub creep_ticks: u32,
    /// The adaptive landing is creeping onto the flank at this tick (`FLAG_CREEP`).
    pub creeping: bool,
}

/// The estimated mode.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Mode {
    /// Contact: the linear controller acts (§3.2).
    #[default]
    Contact,
    /// Backlash mode (§3.3).
    Backlash(Episode),
}

impl Mode {
    /// The wire code.
    pub fn code(&self) -> ModeCode {
        match self {
            Mode::Contact => ModeCode::Contact,
            Mode::Backlash(e) => e.phase,
        }
    }

    /// Direction through the gap, 0 in contact.
    pub fn direction(&self) -> i8 {
        match self {
            Mode::Contact => 0,
            Mode::Backlash(e) => e.direction,
        }
    }
}

/// Ticks over which the adaptive landing's stall test looks back.
pub const STALL_WINDOW: usize = 16;

/// What one tick shows the mode machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The direction indicator (e, the demand or the load's need).
    pub indicator: f64,
    /// θd = θm − θl, rad.
    pub theta_d: f64,
    /// θm(k), rad.
    pub theta_m: f64,
    /// θm(k−1), rad.
    pub theta_m_prev: f64,
    /// Where the flanks are: fixed at ±a for the paper, the online estimate for adaptive.
    pub gap: GapEstimate,
    /// ω̂d = ω̂m − ω̂l, rad/s (adaptive).
    pub omega_d: f64,
    /// T̂s, the motor-side shaft-torque estimate, N·m (adaptive contact test).
    pub shaft_torque: f64,
    /// Shaft torque above which contact is taken as met, N·m (adaptive).
    pub contact_torque: f64,
    /// θd(k) − θd(k − STALL_WINDOW), rad, or NaN when the history is shorter (adaptive).
    pub theta_d_moved: f64,
}

/// Mode estimation and switching, eqs. (17)–(27), for the paper's strategy (fixed flanks
/// at ±a) and the adaptive one (estimated flanks, the landing profile's phases, contact
/// evidence instead of θd ≥ a).
#[derive(Debug, Clone)]
pub struct ModeMachine {
    params: ModeParams,
    mode: Mode,
    direction: i8,
    /// θd where the last adaptive episode met its flank, for the estimator.
    contact_met: Option<(i8, f64)>,
    /// The direction of the flank an adaptive landing last met: no new episode toward
    /// it until the direction changes (there is no gap left to cross that way).
    landed: Option<i8>,
    /// Ticks left in which the direction is held more firmly after an adaptive landing.
    hold_ticks: u32,
}

impl ModeMachine {
    /// Starts in contact with positive direction (the paper's e ≥ 0 includes e = 0).
    pub fn new(params: ModeParams) -> Self {
        Self {
            params,
            mode: Mode::Contact,
            direction: 1,
            contact_met: None,
            landed: None,
            hold_ticks: 0,
        }
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Where the adaptive episode that ended at the last observation met its flank
    /// (direction, θd), once.
    pub fn take_contact_met(&mut self) -> Option<(i8, f64)> {
        self.contact_met.take()
    }

    /// The direction the indicator asks for, with hysteresis.
    fn direction_from(&mut self, indicator: f64, landing: Option<&LandingPlan>) -> i8 {
        let mut h = self.params.hysteresis;
        let held = self.hold_ticks > 0;
        self.hold_ticks = self.hold_ticks.saturating_sub(1);
        // An adaptive traversal under way, or just landed, turns back only on a clear
        // need: crossing the gap again costs the load a traversal without torque, which a
        // few mrad of error or a landing's kick to the load's speed do not justify.
        if let Some(plan) = landing
            && (held || matches!(self.mode, Mode::Backlash(_)))
        {
            h = h.max(plan.settings().landing_hysteresis_nm);
        }
        if h == 0.0 {
            self.direction = if indicator >= 0.0 { 1 } else { -1 };
        } else if indicator > h {
            self.direction = 1;
        } else if indicator < -h {
            self.direction = -1;
        }
        self.direction
    }

    /// The paper's strategy: evaluates the measurement of a tick — `indicator` (e or the
    /// demand), θd, θm(k) and θm(k−1) — against flanks fixed at ±a. Returns the mode in
    /// force for the controllers of this tick. Real-time path.
    pub fn observe(
        &mut self,
        indicator: f64,
        theta_d: f64,
        theta_m: f64,
        theta_m_prev: f64,
    ) -> Mode {
        let obs = Observation {
            indicator,
            theta_d,
            theta_m,
            theta_m_prev,
            gap: GapEstimate::fixed(self.params.a),
            omega_d: 0.0,
            shaft_torque: 0.0,
            contact_torque: f64::INFINITY,
            theta_d_moved: f64::NAN,
        };
        self.observe_with(&obs, None)
    }

    /// One tick, with the landing profile for the adaptive strategy (`None`: the paper's
    /// (24)/(25) on the flanks of `obs.gap`). Real-time path.
    pub fn observe_with(&mut self, obs: &Observation, landing: Option<&LandingPlan>) -> Mode {
        let p = self.params;
        let theta_d = obs.theta_d;
        let dir = self.direction_from(obs.indicator, landing);
        let d = f64::from(dir);
        // Remaining gap to the flank in the demanded direction: a − θd for positive
        // movement, a + θd for negative (the left sides of (20)/(21) and (24)/(26)),
        // with the flanks where the gap estimate puts them.
        let gap = d * (obs.gap.flank(dir) - theta_d);
        // (17)/(18): not yet past that flank; (20)/(21): and the gap exceeds β.
        if self.landed.is_some_and(|l| l != dir) {
            self.landed = None;
        }
        let enters = gap >= 0.0 && gap > p.beta && self.landed != Some(dir);
        let entry = Episode {
            direction: dir,
            phase: ModeCode::Accelerate,
            gap_at_entry: gap,
            entry_theta_m: obs.theta_m,
            entry_theta_m_prev: obs.theta_m_prev,
            creep_ticks: 0,
            creeping: false,
        };
        self.mode = match self.mode {
            // (19), (22), (23): otherwise stay in contact.
            Mode::Contact if enters => Mode::Backlash(entry),
            Mode::Contact => Mode::Contact,
            Mode::Backlash(ep) if ep.direction != dir => {
                if enters {
                    Mode::Backlash(entry)
                } else {
                    Mode::Contact
                }
            }
            Mode::Backlash(ep) => match landing {
                None => Self::paper_step(ep, gap, d * theta_d, p),
                Some(plan) => {
                    let (mode, met) = Self::adaptive_step(ep, obs, plan);
                    if met {
                        self.contact_met = Some((dir, theta_d));
                        self.landed = Some(dir);
                        self.hold_ticks = plan.hold_ticks();
                    }
                    mode
                }
            },
        };
        self.mode
    }

    /// (24)–(27) inside an episode of the paper's strategy.
    fn paper_step(mut ep: Episode, gap: f64, along: f64, p: ModeParams) -> Mode {
        // (24)/(26): decelerate when the remaining gap is below γ·s.
        if ep.phase == ModeCode::Accelerate && gap < p.gamma * ep.gap_at_entry {
            ep.phase = ModeCode::Decelerate;
        }
        // (25)/(27), first part: the flank is reached.
        if ep.phase == ModeCode::Decelerate && along >= p.a {
            Mode::Contact
        } else {
            Mode::Backlash(ep)
        }
    }

    /// The adaptive episode: decelerate once the approach reaches the landing profile
    /// (the adaptive (24)); back to contact on evidence of contact rather than on a
    /// flank position that is only estimated (the adaptive (25)): the shaft-torque
    /// estimate pressing toward the flank, or, while creeping, θd no longer advancing.
    /// Returns the mode and whether contact was met.
    fn adaptive_step(mut ep: Episode, obs: &Observation, plan: &LandingPlan) -> (Mode, bool) {
        let d = f64::from(ep.direction);
        let ap = Approach::new(ep.direction, obs.theta_d, obs.omega_d, &obs.gap);
        if ep.phase == ModeCode::Accelerate && plan.brakes(&ap) {
            ep.phase = ModeCode::Decelerate;
        }
        ep.creeping = ep.phase == ModeCode::Decelerate && plan.creeping(&ap);
        if ep.creeping {
            ep.creep_ticks = ep.creep_ticks.saturating_add(1);
        }
        let pressed = d * obs.shaft_torque > obs.contact_torque;
        // Creeping at v_c the motor covers v_c·N·Ts over the window; a third of that
        // means the flank holds it.
        let v_c = plan.settings().landing_speed_rad_s;
        let window = STALL_WINDOW as f64;
        let stalled = ep.creep_ticks as usize >= STALL_WINDOW
            && d * obs.theta_d_moved < v_c * window * plan.period_s() / 3.0;
        if pressed || stalled { (Mode::Contact, true) } else { (Mode::Backlash(ep), false) }
    }

    /// (25)/(27), second part: during deceleration, |U−| < μ ends the episode (the true
    /// gap may be smaller than the nominal one). Returns true if it switched to contact.
    pub fn check_deceleration_exit(&mut self, u_minus: f64) -> bool {
        if let Mode::Backlash(ep) = self.mode
            && ep.phase == ModeCode::Decelerate
            && u_minus.abs() < self.params.mu
        {
            self.mode = Mode::Contact;
            return true;
        }
        false
    }
}

/// Up to six events produced in one tick, without allocation.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickEvents {
    buf: [Option<EventSample>; 6],
}

impl TickEvents {
    fn push(&mut self, e: EventSample) {
        if let Some(slot) = self.buf.iter_mut().find(|s| s.is_none()) {
            *slot = Some(e);
        }
    }

    /// The events, in order.
    pub fn iter(&self) -> impl Iterator<Item = &EventSample> {
        self.buf.iter().flatten()
    }
}

/// The angles, speeds and errors of one tick as the controllers read them.
#[derive(Debug, Clone, Copy)]
struct TickState {
    theta_r: f64,
    delta_theta_r: f64,
    theta_m: f64,
    theta_l: f64,
    omega_m_hat: f64,
    omega_l_hat: f64,
    error: f64,
    theta_d: f64,
    /// θm, θl and the speeds are the prediction across the drive's delay.
    predicted: bool,
}

/// The supervisor's per-tick computation, shared by supervisor-proc and the in-process
/// simulator so both produce the same bits.
#[derive(Debug, Clone)]
pub struct SupervisorCore {
    settings: SupervisorSection,
    a_nominal: f64,
    machine: ModeMachine,
    speed_m: SpeedEstimator,
    speed_l: SpeedEstimator,
    previous_theta_r: Option<f64>,
    previous_theta_m: Option<f64>,
    applied_prev: f64,
    contact_prev: f64,
    reported_mode: ModeCode,
    /// Last finite (θm, θl, θr), held when a peer sends a non-finite value.
    last_good: (f64, f64, f64),
    rejected_input: bool,
    load_inertia: f64,
    load_friction: f64,
    active_prev: [Option<ControlSample>; 2],
    estimator: GapEstimator,
    landing: LandingPlan,
    /// Whether the backlash slot runs `adaptive` before any output has been seen.
    adaptive_configured: bool,
    /// θd of the last STALL_WINDOW ticks (ring), and how many are valid.
    theta_d_history: [f64; STALL_WINDOW],
    /// |ω̂d| of the same ticks: the landing speed a traversal reports is their largest,
    /// since contact is confirmed a few ticks after the flank is met.
    speed_history: [f64; STALL_WINDOW],
    /// The tick being read after a gap in the input, if this one is (see `begin_tick`).
    resync_tick: Option<u64>,
    /// The largest |ω̂d| while the traversal under way crept onto its flank (`None`
    /// before it creeps): the landing speed it reports.
    creep_speed: Option<f64>,
    history_len: usize,
    gap_news: Option<GapNews>,
    /// The tick of the previous sensor sample, if any.
    last_tick: Option<u64>,
    /// The load's need Jl·θ̈r + cl·θ̇r of the previous sample, N·m.
    previous_need: Option<f64>,
    /// The traversal under way: the tick it left contact and its direction.
    traversal: Option<(u64, i8)>,
    /// Half the expected traversal time, s: how far ahead the adaptive strategy reads
    /// the load's need.
    traversal_lead_s: f64,
    /// The state at the present tick when the model says the drive reports late.
    predictor: Option<Predictor>,
    /// How to build the predictor for another delay, and the delay it assumes.
    prediction: PredictionSpec,
    /// The drive's delay measured from torque steps, and news of it for the events.
    probe: DelayProbe,
    delay_news: Option<(u32, u32)>,
}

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

impl SupervisorCore {
    /// A supervisor for the run configuration.
    pub fn new(cfg: &Config) -> Self {
        let s = cfg.supervisor;
        // The belief, never the truth: `[plant]` is the simulator's.
        let model = cfg.model_params();
        let params = ModeParams {
            a: cfg.model.backlash_rad,
            beta: s.beta_rad,
            gamma: s.gamma,
            mu: s.mu_nm,
            hysteresis: s.direction_hysteresis,
        };
        let dt = cfg.timing.period_s;
        let (counts, noise) = cfg.model_encoders();
        let prediction = PredictionSpec {
            model,
            period_s: dt,
            raw_speeds: s.velocity_filter_hz == 0.0,
            sensing: Sensing::of(counts, noise, cfg.adaptive.observer_torque_sigma_nm),
            delay_ticks: cfg.model_delay_ticks(),
        };
        Self {
            settings: s,
            a_nominal: cfg.model.backlash_rad,
            machine: ModeMachine::new(params),
            speed_m: SpeedEstimator::new(dt, s.velocity_filter_hz),
            speed_l: SpeedEstimator::new(dt, s.velocity_filter_hz),
            previous_theta_r: None,
            previous_theta_m: None,
            applied_prev: 0.0,
            contact_prev: 0.0,
            reported_mode: ModeCode::Contact,
            last_good: (0.0, 0.0, 0.0),
            rejected_input: false,
            load_inertia: model.jl,
            load_friction: model.cl,
            active_prev: [None; 2],
            estimator: GapEstimator::new(cfg.estimator, &model, dt).with_contact_threshold(
                cfg.adaptive.contact_torque_nm,
                0.5 * cfg.adaptive.budget_nm.min(s.torque_limit_nm),
            ),
            landing: LandingPlan::from_config(cfg),
            adaptive_configured: cfg.laws.backlash == LawKind::Adaptive,
            theta_d_history: [0.0; STALL_WINDOW],
            speed_history: [0.0; STALL_WINDOW],
            creep_speed: None,
            resync_tick: None,
            history_len: 0,
            gap_news: None,
            last_tick: None,
            previous_need: None,
            traversal: None,
            traversal_lead_s: 0.0,
            predictor: prediction.build(),
            prediction,
            probe: DelayProbe::new(model.jm, dt),
            delay_news: None,
        }
    }

    /// Whether the adaptive strategy is in charge: the active backlash instance runs
    /// `adaptive` (or, before any output, the configuration says so), so a live swap
    /// between `paper` and `adaptive` changes the mode machine with the law.
    fn adaptive(&self) -> bool {
        self.active_prev[1].map_or(self.adaptive_configured, |c| c.law == LawKind::Adaptive.code())
    }

    /// The gap estimate now.
    pub fn gap_estimate(&self) -> GapEstimate {
        self.estimator.estimate()
    }

    /// First half of a tick: estimate speeds and the mode from the encoder angles and
    /// the reference, and build the controllers' input. Real-time path.
    pub fn begin_tick(
        &mut self,
        sensor: &SensorSample,
        reference: &ReferenceSample,
    ) -> CycleSample {
        let (theta_m, theta_l, theta_r) = self.good_angles(sensor, reference);
        let elapsed = self.note_sample(sensor);
        let contiguous = elapsed == 1;
        let adaptive = self.adaptive();
        let omega_m_hat = self.speed_m.update_over(theta_m, elapsed);
        let omega_l_hat = self.speed_l.update_over(theta_l, elapsed);
        let delta_theta_r = self.previous_theta_r.map_or(0.0, |p| theta_r - p);
        self.previous_theta_r = Some(theta_r);
        let theta_m_prev = self.previous_theta_m.unwrap_or(theta_m);
        self.previous_theta_m = Some(theta_m);
        // The gap estimate learns from the reading, the torque applied over the period
        // that ends at it and the mode that was in force for that period: [k−1, k), or
        // d periods earlier when the drive reports d ticks late.
        let phase = match self.machine.mode() {
            Mode::Contact => Phase::Contact,
            Mode::Backlash(ep) if ep.phase == ModeCode::Accelerate => Phase::Flight,
            Mode::Backlash(_) => Phase::Other,
        };
        let (torque_at_reading, phase_at_reading) = self.delay_line(contiguous, phase);
        // The adaptive strategy acts on the present: a late reading predicted across the
        // delay. ω̂d at the sampling instant: the prediction's, or the landing profile's
        // own correction of the backward difference's lag. The filter takes in every
        // reading, so that a swap to `adaptive` finds it warm.
        let reading = Reading { theta_m, theta_l, omega_m: omega_m_hat, omega_l: omega_l_hat };
        let predicted = self.predictor.as_mut().and_then(|p| p.update(&reading));
        // The gap estimate reads the readings themselves (its shaft torque is built for
        // backward differences and its contact test for their noise, measured in flight).
        let theta_d_moved = self.learn(
            contiguous,
            theta_m - theta_l,
            omega_m_hat,
            omega_m_hat - omega_l_hat,
            torque_at_reading,
            phase_at_reading,
        );
        let mut estimate = self.estimator.estimate();
        let present = predicted.filter(|_| adaptive);
        let (theta_m, theta_l, omega_m_hat, omega_l_hat, relative_speed) = match present {
            Some(s) => (s.theta_m, s.theta_l, s.omega_m, s.omega_l, s.omega_m - s.omega_l),
            None => (
                theta_m,
                theta_l,
                omega_m_hat,
                omega_l_hat,
                self.landing.relative_speed(omega_m_hat, omega_l_hat, self.applied_prev),
            ),
        };
        let error = theta_r - theta_l;
        let theta_d = theta_m - theta_l;
        let indicator = self.direction_indicator(reference, error, omega_l_hat, elapsed, adaptive);
        // After a gap in the input (missed or overtaken ticks) the newest sample is read,
        // but no mode changes on it: its speed is an average over the gap, and the shaft
        // torque is not known across it. The mode waits for a contiguous sample, and this
        // tick only continues what the plant is applying (`finish_tick`).
        self.resync_tick = (elapsed > 1).then_some(sensor.tick);
        let obs = Observation {
            indicator,
            theta_d,
            theta_m,
            theta_m_prev,
            gap: estimate,
            omega_d: relative_speed,
            shaft_torque: self.estimator.shaft_torque(),
            // T̂s must stand clear of its own noise to signal contact; before that noise
            // has been seen in flight only a hard hit does (the stall test still can).
            contact_torque: self.estimator.contact_threshold(),
            theta_d_moved,
        };
        let mode = self.decide_mode(&obs, adaptive, &mut estimate);
        let sigma = estimate.flank_sigma[0].max(estimate.flank_sigma[1]);
        self.traversal_lead_s = 0.5 * self.landing.expected_time(2.0 * estimate.a, sigma);
        let creeping = adaptive && matches!(mode, Mode::Backlash(ep) if ep.creeping);
        if creeping {
            self.creep_speed = Some(self.creep_speed.unwrap_or(0.0).max(relative_speed.abs()));
        }
        let state = TickState {
            theta_r,
            delta_theta_r,
            theta_m,
            theta_l,
            omega_m_hat,
            omega_l_hat,
            error,
            theta_d,
            predicted: present.is_some(),
        };
        self.cycle_sample(sensor, reference, &state, &estimate, mode, creeping)
    }

    /// The mode in force for this tick's controllers: held through a resync tick, else
    /// the adaptive machine's on `obs` (a landing that met its flank moves `estimate`) or
    /// the paper's.
    fn decide_mode(
        &mut self,
        obs: &Observation,
        adaptive: bool,
        estimate: &mut GapEstimate,
    ) -> Mode {
        if self.resync_tick.is_some() {
            self.machine.mode()
        } else if adaptive {
            self.observe_adaptive(obs, estimate)
        } else {
            self.machine.observe(obs.indicator, obs.theta_d, obs.theta_m, obs.theta_m_prev)
        }
    }

    /// The controllers' input of this tick.
    fn cycle_sample(
        &self,
        sensor: &SensorSample,
        reference: &ReferenceSample,
        s: &TickState,
        estimate: &GapEstimate,
        mode: Mode,
        creeping: bool,
    ) -> CycleSample {
        let (entry_theta_m, entry_theta_m_prev, entry_gap) = match mode {
            Mode::Backlash(ep) => (ep.entry_theta_m, ep.entry_theta_m_prev, ep.gap_at_entry),
            Mode::Contact => (0.0, 0.0, 0.0),
        };
        CycleSample {
            tick: sensor.tick,
            t: sensor.t,
            theta_r: s.theta_r,
            delta_theta_r: s.delta_theta_r,
            d_theta_r: if reference.d_theta.is_finite() { reference.d_theta } else { 0.0 },
            dd_theta_r: if reference.dd_theta.is_finite() { reference.dd_theta } else { 0.0 },
            theta_m: s.theta_m,
            theta_l: s.theta_l,
            omega_m_hat: s.omega_m_hat,
            omega_l_hat: s.omega_l_hat,
            error: s.error,
            theta_d: s.theta_d,
            a_nominal: self.a_nominal,
            a_estimate: estimate.a,
            a_sigma: estimate.a_sigma,
            flank: estimate.flanks,
            flank_sigma: estimate.flank_sigma,
            entry_theta_m,
            entry_theta_m_prev,
            entry_gap,
            applied_prev: self.applied_prev,
            handover_u: [0, 1].map(|i| self.active_prev[i].map_or(0.0, |c| c.u)),
            handover_state: [0, 1]
                .map(|i| self.active_prev[i].map_or([0.0; STATE_LEN], |c| c.state)),
            active: [0, 1].map(|i| self.active_prev[i].map_or([0; NAME_LEN], |c| c.instance)),
            mode: mode.code() as u8,
            direction: mode.direction(),
            active_law: [0, 1].map(|i| self.active_prev[i].map_or(0, |c| c.law)),
            flags: (sensor.flags & FLAG_END_OF_RUN)
                | if creeping { FLAG_CREEP } else { 0 }
                | if s.predicted { FLAG_PREDICTED } else { 0 },
        }
    }

    /// Notes the period that ends at this tick in the predictor's history (started over
    /// after a gap in the input, whose torques were never reported); returns the torque
    /// and the phase of the period that ends at the reading.
    fn delay_line(&mut self, contiguous: bool, phase: Phase) -> (f64, Phase) {
        // A step that starts an adaptive traversal probes the delay.
        let armed = phase == Phase::Flight && self.adaptive();
        self.measure_delay(contiguous, armed);
        let Some(p) = &mut self.predictor else {
            return (self.applied_prev, phase);
        };
        if !contiguous {
            p.reset();
        }
        p.push(self.applied_prev, phase);
        p.at_reading().unwrap_or((self.applied_prev, phase))
    }

    /// Feeds the delay probe; a delay measured that the model does not assume is taken
    /// from now on (the predictor rebuilt for it, once per change) and reported.
    fn measure_delay(&mut self, contiguous: bool, armed: bool) {
        let Some(tick) = self.last_tick.filter(|_| contiguous) else {
            self.probe.interrupt();
            return;
        };
        let theta_m = self.last_good.0;
        if let Some(d) = self.probe.update(tick, self.applied_prev, theta_m, armed)
            && d != self.prediction.delay_ticks
        {
            self.delay_news = Some((d, self.prediction.delay_ticks));
            self.prediction.delay_ticks = d;
            self.predictor = self.prediction.build();
        }
    }

    /// Notes the sample's tick and applied torque; returns the ticks since the previous
    /// sample this core saw: 1 in lockstep and on time, more after the machine took the
    /// CPU for a while (realtime), 0 when the plant restarted its run. Differences are
    /// taken over the time that really passed, and the gap estimate and the landing's
    /// contact tests skip a tick they cannot read.
    fn note_sample(&mut self, sensor: &SensorSample) -> u64 {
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
            self.applied_prev = sensor.applied_torque;
        }
        elapsed
    }

    /// θm, θl and θr of this tick; a non-finite value from a peer is replaced by the last
    /// good one and reported.
    fn good_angles(
        &mut self,
        sensor: &SensorSample,
        reference: &ReferenceSample,
    ) -> (f64, f64, f64) {
        let angles = (sensor.theta_m, sensor.theta_l, reference.theta);
        if angles.0.is_finite() && angles.1.is_finite() && angles.2.is_finite() {
            self.last_good = angles;
            angles
        } else {
            self.rejected_input = true;
            self.last_good
        }
    }

    /// The adaptive mode machine's step on `obs`; a landing that met the flank moves the
    /// gap estimate, and `estimate` is then re-read.
    fn observe_adaptive(&mut self, obs: &Observation, estimate: &mut GapEstimate) -> Mode {
        let mode = self.machine.observe_with(obs, Some(&self.landing));
        if let Some((d, _)) = self.machine.take_contact_met() {
            if let Some(news) = self.estimator.contact_met(d) {
                self.gap_news = Some(news);
            }
            // The landing's contact point has moved the estimate.
            *estimate = self.estimator.estimate();
        }
        mode
    }

    /// The events of this tick's inputs: a rejected sensor or reference sample, news of
    /// the gap estimate.
    fn report_inputs(&mut self, tick: u64, events: &mut TickEvents) {
        if std::mem::take(&mut self.rejected_input) {
            let what = "non-finite sensor or reference sample; held the last good one";
            events.push(EventSample::new(tick, EventKind::RejectedValue, f64::NAN, what));
        }
        if let Some((measured, assumed)) = self.delay_news.take() {
            let detail = format!(
                "the drive reports {measured} ticks late, the model said {assumed}; predicting across {measured}"
            );
            events.push(EventSample::new(
                tick,
                EventKind::SensorDelay,
                f64::from(measured),
                &detail,
            ));
        }
        if let Some(news) = self.gap_news.take() {
            let (value, detail) = match news {
                GapNews::Settled(a) => (a, format!("settled at {a:.5} rad")),
                GapNews::Moved(a) => (a, format!("moved to {a:.5} rad")),
                GapNews::Diverged(a) => (
                    a,
                    format!("diverged ({a:.4e} rad); back to the nominal {} rad", self.a_nominal),
                ),
            };
            events.push(EventSample::new(tick, EventKind::GapEstimate, value, &detail));
        }
    }

    /// A change of the reported mode: its event, and a traversal's (from leaving contact
    /// to being back, with the relative speed the encoders saw at the landing).
    fn report_mode(&mut self, tick: u64, mode: Mode, events: &mut TickEvents) {
        let code = mode.code();
        if code != self.reported_mode {
            // A traversal: from leaving contact to being back, with the relative speed
            // the encoders saw at the landing.
            match (self.reported_mode, code) {
                (ModeCode::Contact, _) => {
                    self.traversal = Some((tick, mode.direction()));
                    self.creep_speed = None;
                }
                (_, ModeCode::Contact) => {
                    if let Some((start, direction)) = self.traversal.take() {
                        let duration = tick.saturating_sub(start) as f64 * self.landing.period_s();
                        // The creep's speed if it crept; a flank met before the band
                        // (a smaller gap) by the largest speed of the last ticks.
                        let landing = self.creep_speed.take().unwrap_or_else(|| {
                            self.speed_history.iter().fold(0.0, |m: f64, &v| m.max(v))
                        });
                        let detail = format!(
                            "{direction:+} in {duration:.4} s; landing at <= {landing:.4} rad/s"
                        );
                        events.push(EventSample::new(
                            tick,
                            EventKind::Traversal,
                            duration,
                            &detail,
                        ));
                    }
                }
                _ => {}
            }
            let detail = format!("{} -> {}", self.reported_mode.name(), code.name());
            events.push(EventSample::new(
                tick,
                EventKind::ModeChange,
                f64::from(mode.direction()),
                &detail,
            ));
            self.reported_mode = code;
        }
    }

    /// The sign whose change moves the load to the other flank (eqs. (17)–(23)'s e, or
    /// the demand, or by default the shaft torque the load needs to follow θr).
    fn direction_indicator(
        &mut self,
        reference: &ReferenceSample,
        error: f64,
        omega_l_hat: f64,
        elapsed: u64,
        adaptive: bool,
    ) -> f64 {
        match self.settings.direction_signal {
            DirectionSignal::Error => error,
            DirectionSignal::Demand => self.contact_prev,
            DirectionSignal::Load => {
                let (jl, cl) = (self.load_inertia, self.load_friction);
                let wb = self.settings.direction_bandwidth_rad_s;
                let (d, dd) = (reference.d_theta, reference.dd_theta);
                let (d, dd) =
                    (if d.is_finite() { d } else { 0.0 }, if dd.is_finite() { dd } else { 0.0 });
                let need = jl * dd + cl * d;
                // Under `adaptive` the flank change is centred on the instant the load's
                // need changes sign: the need is read half a traversal ahead, from its
                // rate of change (the reference's own derivatives, differenced).
                let rate = match self.previous_need {
                    Some(prev) if elapsed > 0 => {
                        (need - prev) / (elapsed as f64 * self.landing.period_s())
                    }
                    _ => 0.0,
                };
                self.previous_need = Some(need);
                let lead = if adaptive { self.traversal_lead_s } else { 0.0 };
                need + lead * rate + jl * (wb * wb * error + 2.0 * wb * (d - omega_l_hat))
            }
        }
    }

    /// Feeds one sample to the gap estimate (reset across a gap in the input) and the
    /// stall window; returns how far θd moved over the window (NaN until it is full).
    fn learn(
        &mut self,
        contiguous: bool,
        theta_d: f64,
        omega_m_hat: f64,
        omega_d_hat: f64,
        torque: f64,
        phase: Phase,
    ) -> f64 {
        if !contiguous {
            self.estimator.interrupt();
            self.history_len = 0;
        } else if let Some(news) =
            self.estimator.update(theta_d, omega_m_hat, omega_d_hat, torque, phase)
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
        self.speed_history[slot] = omega_d_hat.abs();
        self.history_len = self.history_len.saturating_add(1);
        theta_d_moved
    }

    /// Second half of a tick: compose the torque from the active instances' outputs
    /// (`None` = missing), apply eq. (25)'s |U−| < μ exit, and enforce safety: a
    /// non-finite or missing value falls back to zero torque, and the torque is clipped
    /// to the limit. Real-time path.
    pub fn finish_tick(
        &mut self,
        cycle: &CycleSample,
        contact: Option<&ControlSample>,
        backlash: Option<&ControlSample>,
    ) -> (ActuatorSample, TickEvents) {
        let mut events = TickEvents::default();
        let mut flags = 0;
        self.report_inputs(cycle.tick, &mut events);
        let u_c = contact.map(|c| c.u);
        // (25)'s |U−| < μ concerns the paper's deceleration law only; other backlash-slot
        // laws (`none`, `pi-p`) have no U−.
        if let Some(b) = backlash
            && cycle.mode == ModeCode::Decelerate as u8
            && b.law == LawKind::Paper.code()
        {
            self.machine.check_deceleration_exit(b.u);
        }
        let mode = self.machine.mode();
        let requested = match mode {
            Mode::Contact => u_c,
            Mode::Backlash(_) => match (backlash, u_c) {
                (Some(b), Some(uc)) => Some(b.u + b.contact_gain * uc),
                (Some(b), None) if b.contact_gain == 0.0 => Some(b.u),
                _ => None,
            },
        };
        let torque = match requested {
            Some(u) if u.is_finite() => u,
            other => {
                flags |= FLAG_FALLBACK;
                let (value, what) = match other {
                    Some(u) => (u, "non-finite controller output; zero torque"),
                    None => (f64::NAN, "controller output missing; zero torque"),
                };
                events.push(EventSample::new(cycle.tick, EventKind::RejectedValue, value, what));
                0.0
            }
        };
        // The first tick after a gap continues the torque the plant reported applying
        // (its watchdog's, or the plan it followed) instead of acting on the jump.
        let resync = self.resync_tick == Some(cycle.tick) && cycle.applied_prev.is_finite();
        let torque = if resync { cycle.applied_prev } else { torque };
        let limit = self.settings.torque_limit_nm;
        let torque = if torque.abs() > limit {
            flags |= FLAG_SATURATED;
            torque.signum() * limit
        } else {
            torque
        };
        if let Some(uc) = u_c.filter(|u| u.is_finite()) {
            self.contact_prev = uc;
        }
        // What the active instances computed, for the standbys' handover next tick.
        self.active_prev = [
            contact.filter(|c| c.u.is_finite()).copied(),
            backlash.filter(|c| c.u.is_finite()).copied(),
        ];
        self.applied_prev = torque;
        let code = mode.code();
        self.report_mode(cycle.tick, mode, &mut events);
        let mut actuator = ActuatorSample {
            tick: cycle.tick,
            torque,
            contact_instance: contact.map(|c| c.instance).unwrap_or_default(),
            backlash_instance: backlash.map(|c| c.instance).unwrap_or_default(),
            mode: code as u8,
            direction: mode.direction(),
            flags: flags | (cycle.flags & FLAG_END_OF_RUN),
            ..ActuatorSample::default()
        };
        // A traversal of the adaptive strategy carries its plan ahead, for the plant to
        // follow should the next commands miss their deadlines (module `watchdog`).
        if self.adaptive()
            && matches!(mode, Mode::Backlash(_))
            && !resync
            && flags & FLAG_FALLBACK == 0
        {
            let est = GapEstimate::from_cycle(cycle);
            let speed = self.landing.cycle_speed(cycle);
            let ap = Approach::new(mode.direction(), cycle.theta_d, speed, &est);
            let n = self.landing.horizon(
                &ap,
                cycle.omega_m_hat,
                cycle.omega_l_hat,
                torque,
                &mut actuator.horizon,
            );
            actuator.horizon_len = n as u32;
        }
        (actuator, events)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const A: f64 = 0.1;

    fn machine() -> ModeMachine {
        ModeMachine::new(ModeParams { a: A, beta: 0.01, gamma: 0.5, mu: 0.5, hysteresis: 0.0 })
    }

    fn in_backlash(m: &ModeMachine) -> Episode {
        match m.mode() {
            Mode::Backlash(ep) => ep,
            Mode::Contact => panic!("expected backlash mode"),
        }
    }

    #[test]
    fn entering_the_gap_by_less_than_beta_is_jitter_and_stays_in_contact() {
        let mut m = machine();
        // Positive contact, e ≥ 0, θd just below a: (22) holds.
        assert_eq!(m.observe(0.01, A - 0.005, 0.0, 0.0), Mode::Contact);
        // Negative contact mirrored: (23).
        assert_eq!(m.observe(-0.01, -A + 0.005, 0.0, 0.0), Mode::Contact);
    }

    #[test]
    fn positive_movement_enters_backlash_with_the_entry_data_of_eq_10() {
        let mut m = machine();
        // Load must move positive (e ≥ 0) while the motor sits on the negative flank.
        m.observe(0.02, -A, 0.3, 0.3005);
        let ep = in_backlash(&m);
        assert_eq!(ep.direction, 1);
        assert_eq!(ep.phase, ModeCode::Accelerate);
        assert!((ep.gap_at_entry - 2.0 * A).abs() < 1e-12);
        assert_eq!((ep.entry_theta_m, ep.entry_theta_m_prev), (0.3, 0.3005));
    }

    #[test]
    fn gamma_switches_to_deceleration_when_the_remaining_gap_is_small() {
        let mut m = machine();
        m.observe(0.02, -A, 0.0, 0.0); // s = 0.2
        m.observe(0.02, 0.0, 0.0, 0.0); // remaining 0.1 = γ·s: not yet (strict <)
        assert_eq!(in_backlash(&m).phase, ModeCode::Accelerate);
        m.observe(0.02, 0.001, 0.0, 0.0); // remaining 0.099 < 0.1
        assert_eq!(in_backlash(&m).phase, ModeCode::Decelerate);
        // The entry data stays that of the entry tick.
        assert!((in_backlash(&m).gap_at_entry - 0.2).abs() < 1e-12);
    }

    #[test]
    fn deceleration_ends_when_the_flank_is_reached() {
        let mut m = machine();
        m.observe(0.02, -A, 0.0, 0.0);
        m.observe(0.02, 0.05, 0.0, 0.0);
        assert_eq!(in_backlash(&m).phase, ModeCode::Decelerate);
        assert_eq!(m.observe(0.02, A, 0.0, 0.0), Mode::Contact); // (25): θd ≥ a
    }

    #[test]
    fn deceleration_ends_when_the_compensator_output_is_below_mu() {
        let mut m = machine();
        m.observe(0.02, -A, 0.0, 0.0);
        m.observe(0.02, 0.05, 0.0, 0.0);
        assert!(!m.check_deceleration_exit(0.6)); // |U−| ≥ μ: keep decelerating
        assert_eq!(in_backlash(&m).phase, ModeCode::Decelerate);
        assert!(m.check_deceleration_exit(-0.4)); // (25): |U−| < μ
        assert_eq!(m.mode(), Mode::Contact);
    }

    #[test]
    fn the_mu_exit_does_not_apply_during_acceleration() {
        let mut m = machine();
        m.observe(0.02, -A, 0.0, 0.0);
        assert!(!m.check_deceleration_exit(0.0));
        assert_eq!(in_backlash(&m).phase, ModeCode::Accelerate);
    }

    #[test]
    fn negative_movement_mirrors_every_transition() {
        let mut m = machine();
        m.observe(-0.02, A, 0.0, 0.0); // (21): e < 0, θd ≥ −a, a + θd = 0.2 > β
        let ep = in_backlash(&m);
        assert_eq!((ep.direction, ep.phase), (-1, ModeCode::Accelerate));
        m.observe(-0.02, 0.0, 0.0, 0.0);
        assert_eq!(in_backlash(&m).phase, ModeCode::Accelerate); // a + θd = γ·s
        m.observe(-0.02, -0.001, 0.0, 0.0); // (26)
        assert_eq!(in_backlash(&m).phase, ModeCode::Decelerate);
        assert_eq!(m.observe(-0.02, -A, 0.0, 0.0), Mode::Contact); // (27): θd ≤ −a
        // And the μ exit mirrored.
        m.observe(0.02, -A, 0.0, 0.0);
        m.observe(-0.02, A, 0.0, 0.0);
        m.observe(-0.02, -0.05, 0.0, 0.0);
        assert!(m.check_deceleration_exit(0.1));
    }

    #[test]
    fn a_fast_traversal_may_pass_both_phases_in_one_tick() {
        let mut m = machine();
        m.observe(0.02, -A, 0.0, 0.0);
        assert_eq!(m.observe(0.02, A + 0.01, 0.0, 0.0), Mode::Contact);
    }

    #[test]
    fn a_reversed_demand_mid_gap_starts_a_new_episode() {
        let mut m = machine();
        m.observe(0.02, -A, 0.0, 0.0);
        m.observe(-0.02, 0.0, 0.2, 0.19);
        let ep = in_backlash(&m);
        assert_eq!(ep.direction, -1);
        assert!((ep.gap_at_entry - A).abs() < 1e-12);
        assert_eq!(ep.entry_theta_m, 0.2);
    }

    fn adaptive_observation(theta_d: f64, omega_d: f64, shaft_torque: f64) -> Observation {
        Observation {
            indicator: 1.0,
            theta_d,
            theta_m: theta_d,
            theta_m_prev: theta_d,
            gap: GapEstimate::fixed(A),
            omega_d,
            shaft_torque,
            contact_torque: 0.5,
            theta_d_moved: f64::NAN,
        }
    }

    fn landing_plan() -> LandingPlan {
        let cfg = Config::default();
        LandingPlan::new(cfg.adaptive, &cfg.model_params(), 100.0, 1e-3)
    }

    #[test]
    fn an_adaptive_episode_ends_on_shaft_torque_not_on_the_estimated_flank() {
        let mut m = machine();
        let plan = landing_plan();
        m.observe_with(&adaptive_observation(-A, 0.0, 0.0), Some(&plan));
        assert_eq!(in_backlash(&m).direction, 1);
        // Past the estimated flank without contact: the gap is larger, keep going.
        m.observe_with(&adaptive_observation(A + 0.01, 0.02, 0.0), Some(&plan));
        assert!(matches!(m.mode(), Mode::Backlash(_)), "{:?}", m.mode());
        // The shaft torque estimate presses the positive flank: contact, reported once.
        assert_eq!(
            m.observe_with(&adaptive_observation(A + 0.02, 0.0, 1.0), Some(&plan)),
            Mode::Contact
        );
        assert_eq!(m.take_contact_met(), Some((1, A + 0.02)));
        assert_eq!(m.take_contact_met(), None);
    }

    /// Regression: a gap 20 % smaller than the estimate put the landed motor β inside the
    /// flank the estimate still predicted, so the machine started a new episode toward it
    /// every tick and the estimator, which learns in contact mode, never saw contact. The
    /// flank a landing met is not crossed toward again until the direction changes.
    #[test]
    fn after_an_adaptive_landing_no_episode_starts_toward_the_flank_just_met() {
        let mut m = machine();
        let plan = landing_plan();
        m.observe_with(&adaptive_observation(-A, 0.0, 0.0), Some(&plan));
        m.observe_with(&adaptive_observation(0.08, 0.0, 1.0), Some(&plan));
        assert_eq!(m.mode(), Mode::Contact);
        // Still believed at 0.1: 0.02 > β of "gap" left, but it was just met.
        assert_eq!(
            m.observe_with(&adaptive_observation(0.08, 0.0, 0.3), Some(&plan)),
            Mode::Contact
        );
        // The load asks for the other flank: a new episode, negative.
        let back = Observation { indicator: -1.0, ..adaptive_observation(0.08, 0.0, 0.3) };
        m.observe_with(&back, Some(&plan));
        assert_eq!(in_backlash(&m).direction, -1);
    }

    #[test]
    fn hysteresis_keeps_the_direction_until_the_indicator_clearly_crosses_zero() {
        let mut m = ModeMachine::new(ModeParams {
            a: A,
            beta: 0.01,
            gamma: 0.5,
            mu: 0.5,
            hysteresis: 0.05,
        });
        // Positive contact; a small negative demand is within the band: no episode.
        assert_eq!(m.observe(-0.03, A + 0.001, 0.0, 0.0), Mode::Contact);
        // A clear negative demand starts negative movement.
        m.observe(-0.06, A + 0.001, 0.0, 0.0);
        assert_eq!(in_backlash(&m).direction, -1);
    }

    #[test]
    fn a_non_finite_sensor_sample_is_held_at_the_last_good_value_and_reported() {
        let mut core = SupervisorCore::new(&Config::default());
        let good = SensorSample { theta_m: 0.2, theta_l: 0.05, ..SensorSample::default() };
        let reference = ReferenceSample { theta: 0.1, ..ReferenceSample::default() };
        let c0 = core.begin_tick(&good, &reference);
        core.finish_tick(&c0, None, None);
        let bad = SensorSample { tick: 1, theta_m: f64::NAN, ..good };
        let c1 = core.begin_tick(&bad, &reference);
        assert_eq!((c1.theta_m, c1.theta_l), (0.2, 0.05));
        assert!(c1.omega_m_hat.is_finite());
        let (_, ev) = core.finish_tick(&c1, None, None);
        assert!(
            ev.iter().any(|e| crate::wire::decode_name(&e.detail).contains("non-finite sensor"))
        );
    }

    #[test]
    fn the_mu_exit_applies_only_to_the_papers_deceleration_law() {
        let cfg = Config { laws: crate::config::Compensation::None.laws(), ..Config::default() };
        let mut core = SupervisorCore::new(&cfg);
        let reference = ReferenceSample { theta: 1.0, ..ReferenceSample::default() };
        // Positive movement from the negative flank, then into the deceleration window.
        let s0 = SensorSample { theta_m: -0.1, ..SensorSample::default() };
        let c0 = core.begin_tick(&s0, &reference);
        let none = ControlSample {
            law: LawKind::None.code(),
            contact_gain: 1.0,
            ..ControlSample::default()
        };
        let contact = ControlSample { u: 1.0, ..ControlSample::default() };
        core.finish_tick(&c0, Some(&contact), Some(&none));
        let s1 = SensorSample { tick: 1, theta_m: 0.05, ..SensorSample::default() };
        let c1 = core.begin_tick(&s1, &reference);
        assert_eq!(c1.mode, ModeCode::Decelerate as u8);
        let (act, _) = core.finish_tick(&c1, Some(&contact), Some(&none));
        assert_eq!(act.mode, ModeCode::Decelerate as u8, "u = 0 of `none` is not |U−| < μ");
        let paper = ControlSample { law: LawKind::Paper.code(), ..ControlSample::default() };
        let c2 = core.begin_tick(&SensorSample { tick: 2, ..s1 }, &reference);
        let (act, _) = core.finish_tick(&c2, Some(&contact), Some(&paper));
        assert_eq!(act.mode, ModeCode::Contact as u8);
    }

    #[test]
    fn missing_or_non_finite_outputs_fall_back_to_zero_and_the_limit_clips() {
        let cfg = Config::default();
        let mut core = SupervisorCore::new(&cfg);
        let sensor = SensorSample { theta_m: 0.2, ..SensorSample::default() };
        let reference = ReferenceSample::default();
        let cycle = core.begin_tick(&sensor, &reference); // θd = 0.2 > a: contact
        assert_eq!(cycle.mode, ModeCode::Contact as u8);
        let bad = ControlSample { u: f64::NAN, ..ControlSample::default() };
        let (act, ev) = core.finish_tick(&cycle, Some(&bad), None);
        assert_eq!(act.torque, 0.0);
        assert_ne!(act.flags & FLAG_FALLBACK, 0);
        assert_eq!(ev.iter().next().map(|e| e.kind), Some(EventKind::RejectedValue as u32));
        let big = ControlSample { u: 1e6, ..ControlSample::default() };
        let (act, _) = core.finish_tick(&cycle, Some(&big), None);
        assert_eq!(act.torque, cfg.supervisor.torque_limit_nm);
        assert_ne!(act.flags & FLAG_SATURATED, 0);
    }
}
