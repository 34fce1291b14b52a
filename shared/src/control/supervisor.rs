//! The supervisory controller of §3.4 as pure state machines: mode estimation with the
//! jitter threshold β (eqs. 20–23), the switch to deceleration (eqs. 24/26), the return
//! to contact (eqs. 25/27), and the composition of the active instances' outputs into
//! one safe motor torque (the tick's stages are in `tick`). Which instance of a slot is active (swaps, failover) is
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

use crate::control::gap::GapEstimate;
use crate::control::landing::{Approach, LandingPlan};
use crate::wire::ModeCode;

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

#[cfg(test)]
impl Episode {
    /// An episode just entered in `direction`, 0.2 rad to cross: for the tick stages' tests.
    pub(crate) fn entered(direction: i8) -> Self {
        Episode {
            direction,
            phase: ModeCode::Accelerate,
            gap_at_entry: 0.2,
            entry_theta_m: 0.0,
            entry_theta_m_prev: 0.0,
            creep_ticks: 0,
            creeping: false,
        }
    }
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
    /// The direction of the flank an adaptive landing last met and θd there: no new
    /// episode toward it until the direction changes (there is no gap left to cross that
    /// way) or the teeth part from it by more than β.
    landed: Option<(i8, f64)>,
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
        if self.landed.is_some_and(|(l, met)| l != dir || d * (met - theta_d) > p.beta) {
            self.landed = None;
        }
        let enters = gap >= 0.0 && gap > p.beta && self.landed.is_none_or(|(l, _)| l != dir);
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
                        self.landed = Some((dir, theta_d));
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

#[cfg(test)]
mod tests {
    use super::*;

    const A: f64 = 0.1;

    fn machine() -> ModeMachine {
        ModeMachine::new(ModeParams { a: A, beta: 0.01, gamma: 0.5, mu: 0.5, hysteresis: 0.0 })
    }

    fn in_backlash_after(m: &mut ModeMachine, obs: &Observation, plan: &LandingPlan) -> Episode {
        m.observe_with(obs, Some(plan));
        in_backlash(m)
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
        let cfg = crate::config::Config::default();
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
        // Teeth that part from the flank met by more than β are in the gap again.
        let mut parted = m.clone();
        let away = adaptive_observation(0.08 - 0.011, 0.0, 0.0);
        assert_eq!(in_backlash_after(&mut parted, &away, &plan).direction, 1);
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
}
