//! The supervisor's tick as a pipeline of named stages (docs/architecture.md §4), shared
//! by supervisor-proc and the in-process simulator so both produce the same bits:
//!
//! 1. [`intake`]: read and sanitise the sensor and reference samples;
//! 2. [`observer`]: speeds, the prediction across the drive's delay, the gap estimate;
//! 3. [`decide`]: the direction and the mode of eqs. (17)–(27);
//!
//! then the cycle sample goes to the controllers, which run the laws, and with their
//! outputs
//!
//! 4. [`compose`]: one safe torque from the active instances' outputs;
//! 5. [`horizon`]: the adaptive traversal's plan carried ahead for the plant's watchdog.
//!
//! [`SupervisorCore`] owns the stages and passes each tick's values from one to the next;
//! no stage reads another's state.

pub mod compose;
pub mod decide;
pub mod horizon;
pub mod intake;
pub mod observer;

use crate::config::{Config, LawKind};
use crate::control::gap::{GapEstimate, GapNews};
use crate::control::landing::LandingPlan;
use crate::wire::{
    ActuatorSample, ControlSample, CycleSample, EventKind, EventSample, FLAG_CREEP,
    FLAG_END_OF_RUN, FLAG_FALLBACK, FLAG_PREDICTED, ReferenceSample, SensorSample,
};
use compose::Composer;
use decide::{Evidence, ModeDecision};
use intake::{Inputs, Intake};
use observer::{Observed, Observer};

/// Up to six events produced in one tick, without allocation.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickEvents {
    buf: [Option<EventSample>; 6],
}

impl TickEvents {
    pub(crate) fn push(&mut self, e: EventSample) {
        if let Some(slot) = self.buf.iter_mut().find(|s| s.is_none()) {
            *slot = Some(e);
        }
    }

    /// The events, in order.
    pub fn iter(&self) -> impl Iterator<Item = &EventSample> {
        self.buf.iter().flatten()
    }
}

/// The supervisor's per-tick computation: [`begin_tick`](Self::begin_tick) before the
/// controllers run, [`finish_tick`](Self::finish_tick) on their outputs.
#[derive(Debug, Clone)]
pub struct SupervisorCore {
    intake: Intake,
    observer: Observer,
    decision: ModeDecision,
    composer: Composer,
    landing: LandingPlan,
    a_nominal: f64,
    /// Whether the backlash slot runs `adaptive` before any output has been seen.
    adaptive_configured: bool,
}

impl SupervisorCore {
    /// A supervisor for the run configuration: its `[model]`, never the plant's truth.
    pub fn new(cfg: &Config) -> Self {
        Self {
            intake: Intake::default(),
            observer: Observer::new(cfg),
            decision: ModeDecision::new(cfg),
            composer: Composer::new(cfg.supervisor.torque_limit_nm),
            landing: LandingPlan::from_config(cfg),
            a_nominal: cfg.model.backlash_rad,
            adaptive_configured: cfg.laws.backlash == LawKind::Adaptive,
        }
    }

    /// Whether the adaptive strategy is in charge: the active backlash instance runs
    /// `adaptive` (or, before any output, the configuration says so), so a live swap
    /// between `paper` and `adaptive` changes the mode machine with the law.
    fn adaptive(&self) -> bool {
        self.composer
            .backlash_law()
            .map_or(self.adaptive_configured, |law| law == LawKind::Adaptive.code())
    }

    /// The gap estimate now.
    pub fn gap_estimate(&self) -> GapEstimate {
        self.observer.estimate()
    }

    /// First half of a tick: read, observe and decide the mode; returns the
    /// controllers' input. Real-time path.
    pub fn begin_tick(
        &mut self,
        sensor: &SensorSample,
        reference: &ReferenceSample,
    ) -> CycleSample {
        let inputs = self.intake.read(sensor, reference);
        let adaptive = self.adaptive();
        let observed =
            self.observer.observe(&inputs, self.decision.phase(), adaptive, &self.landing);
        let evidence = Evidence {
            gap: self.observer.estimate(),
            shaft_torque: self.observer.shaft_torque(),
            contact_torque: self.observer.contact_threshold(),
        };
        let demand = self.composer.demand();
        let decided =
            self.decision.decide(&inputs, &observed, &evidence, demand, adaptive, &self.landing);
        let mut estimate = evidence.gap;
        if let Some(d) = decided.contact_met {
            // The landing's contact point moves the estimate.
            self.observer.contact_met(d);
            estimate = self.observer.estimate();
        }
        let creeping = self.decision.settle(
            decided.mode,
            &estimate,
            observed.omega_d,
            adaptive,
            &self.landing,
        );
        let flags = (sensor.flags & FLAG_END_OF_RUN)
            | if creeping { FLAG_CREEP } else { 0 }
            | if observed.predicted { FLAG_PREDICTED } else { 0 };
        self.cycle_sample(&inputs, &observed, &estimate, decided.mode, sensor.t, flags)
    }

    /// The controllers' input of this tick.
    fn cycle_sample(
        &self,
        inp: &Inputs,
        obs: &Observed,
        estimate: &GapEstimate,
        mode: crate::control::supervisor::Mode,
        t: f64,
        flags: u32,
    ) -> CycleSample {
        use crate::control::supervisor::Mode;
        let (entry_theta_m, entry_theta_m_prev, entry_gap) = match mode {
            Mode::Backlash(ep) => (ep.entry_theta_m, ep.entry_theta_m_prev, ep.gap_at_entry),
            Mode::Contact => (0.0, 0.0, 0.0),
        };
        let handover = self.composer.handover();
        CycleSample {
            tick: inp.tick,
            t,
            theta_r: inp.theta_r,
            delta_theta_r: inp.delta_theta_r,
            d_theta_r: inp.d_theta_r,
            dd_theta_r: inp.dd_theta_r,
            theta_m: obs.theta_m,
            theta_l: obs.theta_l,
            omega_m_hat: obs.omega_m,
            omega_l_hat: obs.omega_l,
            error: inp.theta_r - obs.theta_l,
            theta_d: obs.theta_m - obs.theta_l,
            a_nominal: self.a_nominal,
            a_estimate: estimate.a,
            a_sigma: estimate.a_sigma,
            flank: estimate.flanks,
            flank_sigma: estimate.flank_sigma,
            entry_theta_m,
            entry_theta_m_prev,
            entry_gap,
            applied_prev: inp.applied,
            handover_u: handover.u,
            handover_state: handover.state,
            active: handover.active,
            mode: mode.code() as u8,
            direction: mode.direction(),
            active_law: handover.law,
            flags,
        }
    }

    /// Second half of a tick: apply eq. (25)'s |U−| < μ exit, compose the torque from
    /// the active instances' outputs (`None` = missing) and plan the horizon. Real-time
    /// path.
    pub fn finish_tick(
        &mut self,
        cycle: &CycleSample,
        contact: Option<&ControlSample>,
        backlash: Option<&ControlSample>,
    ) -> (ActuatorSample, TickEvents) {
        let mut events = TickEvents::default();
        self.report_inputs(cycle.tick, &mut events);
        if let Some(u_minus) = compose::deceleration_output(cycle, backlash) {
            self.decision.deceleration_exit(u_minus);
        }
        let mode = self.decision.mode();
        // The first tick after a gap continues the torque the plant reported applying
        // (its watchdog's, or the plan it followed) instead of acting on the jump.
        let hold = (self.decision.resync(cycle.tick) && cycle.applied_prev.is_finite())
            .then_some(cycle.applied_prev);
        let composed = self.composer.compose(cycle, mode, contact, backlash, hold, &mut events);
        self.intake.commanded(composed.torque);
        let peak = self.observer.recent_peak_speed();
        self.decision.report(cycle.tick, mode, peak, self.landing.period_s(), &mut events);
        let mut actuator = ActuatorSample {
            tick: cycle.tick,
            torque: composed.torque,
            contact_instance: contact.map(|c| c.instance).unwrap_or_default(),
            backlash_instance: backlash.map(|c| c.instance).unwrap_or_default(),
            mode: mode.code() as u8,
            direction: mode.direction(),
            flags: composed.flags | (cycle.flags & FLAG_END_OF_RUN),
            ..ActuatorSample::default()
        };
        if self.adaptive() && hold.is_none() && composed.flags & FLAG_FALLBACK == 0 {
            horizon::plan_horizon(&self.landing, cycle, mode, composed.torque, &mut actuator);
        }
        (actuator, events)
    }

    /// The events of this tick's inputs: a rejected sensor or reference sample, a delay
    /// measured, news of the gap estimate.
    fn report_inputs(&mut self, tick: u64, events: &mut TickEvents) {
        if self.intake.take_rejected() {
            let what = "non-finite sensor or reference sample; held the last good one";
            events.push(EventSample::new(tick, EventKind::RejectedValue, f64::NAN, what));
        }
        if let Some((measured, assumed)) = self.observer.take_delay_news() {
            events.push(EventSample::formatted(
                tick,
                EventKind::SensorDelay,
                f64::from(measured),
                format_args!(
                    "the drive reports {measured} ticks late, the model said {assumed}; predicting across {measured}"
                ),
            ));
        }
        if let Some(news) = self.observer.take_gap_news() {
            let event = |a: f64, detail: std::fmt::Arguments<'_>| {
                EventSample::formatted(tick, EventKind::GapEstimate, a, detail)
            };
            events.push(match news {
                GapNews::Settled(a) => event(a, format_args!("settled at {a:.5} rad")),
                GapNews::Moved(a) => event(a, format_args!("moved to {a:.5} rad")),
                GapNews::Diverged(a) => event(
                    a,
                    format_args!(
                        "diverged ({a:.4e} rad); back to the nominal {} rad",
                        self.a_nominal
                    ),
                ),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{FLAG_SATURATED, ModeCode};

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
