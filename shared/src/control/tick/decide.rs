//! Stage 3 of the supervisor's tick: decide the mode (docs/architecture.md §4). The
//! direction indicator, the mode machine of eqs. (17)–(27) (the paper's or the adaptive
//! one), a resync tick that holds the mode, and the log of traversals for the events.

use crate::config::{Config, DirectionSignal};
use crate::control::gap::{GapEstimate, Phase};
use crate::control::landing::LandingPlan;
use crate::control::supervisor::{Mode, ModeMachine, ModeParams, Observation};
use crate::control::tick::TickEvents;
use crate::control::tick::intake::Inputs;
use crate::control::tick::observer::Observed;
use crate::wire::{EventKind, EventSample, ModeCode};

/// What the gap estimate says this tick, for the adaptive machine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evidence {
    /// Where the flanks are.
    pub gap: GapEstimate,
    /// T̂s, N·m.
    pub shaft_torque: f64,
    /// The shaft torque above which contact is taken as met, N·m.
    pub contact_torque: f64,
}

/// The mode decided for this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decided {
    /// The mode in force for this tick's controllers.
    pub mode: Mode,
    /// An adaptive landing met its flank in this direction: the gap estimate learns it.
    pub contact_met: Option<i8>,
}

/// The decide-the-mode stage.
#[derive(Debug, Clone)]
pub struct ModeDecision {
    machine: ModeMachine,
    signal: DirectionSignal,
    bandwidth_rad_s: f64,
    load_inertia: f64,
    load_friction: f64,
    /// The model's dry friction on the load, N·m.
    load_coulomb: f64,
    /// The load's need Jl·θ̈r + cl·θ̇r of the previous sample, N·m.
    previous_need: Option<f64>,
    /// Half the expected traversal time, s: how far ahead the adaptive strategy reads
    /// the load's need.
    traversal_lead_s: f64,
    /// The tick being read after a gap in the input, if this one is.
    resync_tick: Option<u64>,
    reported_mode: ModeCode,
    /// The traversal under way: the tick it left contact and its direction.
    traversal: Option<(u64, i8)>,
    /// The largest |ω̂d| while the traversal under way crept onto its flank (`None`
    /// before it creeps): the landing speed it reports.
    creep_speed: Option<f64>,
}

impl ModeDecision {
    /// The mode decision of the run configuration (its `[model]`'s gap and load).
    pub fn new(cfg: &Config) -> Self {
        let s = cfg.supervisor;
        let model = cfg.model_params();
        Self {
            machine: ModeMachine::new(ModeParams {
                a: cfg.model.backlash_rad,
                beta: s.beta_rad,
                gamma: s.gamma,
                mu: s.mu_nm,
                hysteresis: s.direction_hysteresis,
            }),
            signal: s.direction_signal,
            bandwidth_rad_s: s.direction_bandwidth_rad_s,
            load_inertia: model.jl,
            load_friction: model.cl,
            load_coulomb: model.fcl,
            previous_need: None,
            traversal_lead_s: 0.0,
            resync_tick: None,
            reported_mode: ModeCode::Contact,
            traversal: None,
            creep_speed: None,
        }
    }

    /// The mode in force now (after the deceleration exit of the tick, if any).
    pub fn mode(&self) -> Mode {
        self.machine.mode()
    }

    /// The phase in force over the period that ends at this tick's sample: the mode
    /// decided at the previous tick.
    pub fn phase(&self) -> Phase {
        match self.machine.mode() {
            Mode::Contact => Phase::Contact,
            Mode::Backlash(ep) if ep.phase == ModeCode::Accelerate => Phase::Flight,
            Mode::Backlash(_) => Phase::Other,
        }
    }

    /// Whether `tick` is read after a gap in the input: it changes no mode and only
    /// continues what the plant is applying.
    pub fn resync(&self, tick: u64) -> bool {
        self.resync_tick == Some(tick)
    }

    /// (25)/(27), second part, on the paper's compensator output U−.
    pub fn deceleration_exit(&mut self, u_minus: f64) {
        self.machine.check_deceleration_exit(u_minus);
    }

    /// The mode for this tick's controllers; `demand` is the contact controller's last
    /// output (the `demand` direction signal). Real-time path.
    pub fn decide(
        &mut self,
        inp: &Inputs,
        obs: &Observed,
        evidence: &Evidence,
        demand: f64,
        adaptive: bool,
        landing: &LandingPlan,
    ) -> Decided {
        let error = inp.theta_r - obs.theta_l;
        let indicator = self.indicator(inp, error, obs.omega_l, demand, adaptive, landing);
        // After a gap in the input (missed or overtaken ticks) the newest sample is read,
        // but no mode changes on it: its speed is an average over the gap, and the shaft
        // torque is not known across it. The mode waits for a contiguous sample.
        self.resync_tick = (inp.elapsed > 1).then_some(inp.tick);
        if self.resync_tick.is_some() {
            return Decided { mode: self.machine.mode(), contact_met: None };
        }
        let theta_d = obs.theta_m - obs.theta_l;
        if !adaptive {
            let mode = self.machine.observe(indicator, theta_d, obs.theta_m, inp.theta_m_prev);
            return Decided { mode, contact_met: None };
        }
        let observation = Observation {
            indicator,
            theta_d,
            theta_m: obs.theta_m,
            theta_m_prev: inp.theta_m_prev,
            gap: evidence.gap,
            omega_d: obs.omega_d,
            shaft_torque: evidence.shaft_torque,
            contact_torque: evidence.contact_torque,
            theta_d_moved: obs.theta_d_moved,
        };
        let mode = self.machine.observe_with(&observation, Some(landing));
        Decided { mode, contact_met: self.machine.take_contact_met().map(|(d, _)| d) }
    }

    /// After the gap estimate has learnt this tick's landing: how far ahead the next
    /// ticks read the load's need, and the creep speed of the traversal under way.
    /// Returns whether the adaptive landing creeps at this tick.
    pub fn settle(
        &mut self,
        mode: Mode,
        estimate: &GapEstimate,
        omega_d: f64,
        adaptive: bool,
        landing: &LandingPlan,
    ) -> bool {
        let sigma = estimate.flank_sigma[0].max(estimate.flank_sigma[1]);
        self.traversal_lead_s = 0.5 * landing.expected_time(2.0 * estimate.a, sigma);
        let creeping = adaptive && matches!(mode, Mode::Backlash(ep) if ep.creeping);
        if creeping {
            self.creep_speed = Some(self.creep_speed.unwrap_or(0.0).max(omega_d.abs()));
        }
        creeping
    }

    /// The sign whose change moves the load to the other flank (eqs. (17)–(23)'s e, or
    /// the demand, or by default the shaft torque the load needs to follow θr).
    fn indicator(
        &mut self,
        inp: &Inputs,
        error: f64,
        omega_l: f64,
        demand: f64,
        adaptive: bool,
        landing: &LandingPlan,
    ) -> f64 {
        match self.signal {
            DirectionSignal::Error => error,
            DirectionSignal::Demand => demand,
            DirectionSignal::Load => {
                let (jl, cl, wb) = (self.load_inertia, self.load_friction, self.bandwidth_rad_s);
                let (d, dd) = (inp.d_theta_r, inp.dd_theta_r);
                let need = jl * dd + cl * d;
                // Under `adaptive` the flank change is centred on the instant the load's
                // need changes sign: the need is read half a traversal ahead, from its
                // rate of change (the reference's own derivatives, differenced).
                let rate = match self.previous_need {
                    Some(prev) if inp.elapsed > 0 => {
                        (need - prev) / (inp.elapsed as f64 * landing.period_s())
                    }
                    _ => 0.0,
                };
                self.previous_need = Some(need);
                let lead = if adaptive { self.traversal_lead_s } else { 0.0 };
                // A load with dry friction needs fcl·sgn θ̇r besides (ramped as in the
                // feedforward), taken at the reference's speed half a traversal ahead: its
                // sign change, not the smooth part's, is where a load that friction alone
                // brakes harder than the reference asks has to change flanks.
                let dry = if self.load_coulomb > 0.0 {
                    let ahead = (d + lead * dd) / crate::control::laws::COULOMB_RAMP_RAD_S;
                    self.load_coulomb * ahead.clamp(-1.0, 1.0)
                } else {
                    0.0
                };
                need + lead * rate + dry + jl * (wb * wb * error + 2.0 * wb * (d - omega_l))
            }
        }
    }

    /// A change of the reported mode: its event, and a traversal's (from leaving contact
    /// to being back, with the relative speed the encoders saw at the landing;
    /// `peak_speed` is the largest of the last ticks, for a flank met before the creep).
    pub fn report(
        &mut self,
        tick: u64,
        mode: Mode,
        peak_speed: f64,
        period_s: f64,
        events: &mut TickEvents,
    ) {
        let code = mode.code();
        if code == self.reported_mode {
            return;
        }
        match (self.reported_mode, code) {
            (ModeCode::Contact, _) => {
                self.traversal = Some((tick, mode.direction()));
                self.creep_speed = None;
            }
            (_, ModeCode::Contact) => {
                if let Some((start, direction)) = self.traversal.take() {
                    let duration = tick.saturating_sub(start) as f64 * period_s;
                    let landing = self.creep_speed.take().unwrap_or(peak_speed);
                    events.push(EventSample::formatted(
                        tick,
                        EventKind::Traversal,
                        duration,
                        format_args!(
                            "{direction:+} in {duration:.4} s; landing at <= {landing:.4} rad/s"
                        ),
                    ));
                }
            }
            _ => {}
        }
        events.push(EventSample::formatted(
            tick,
            EventKind::ModeChange,
            f64::from(mode.direction()),
            format_args!("{} -> {}", self.reported_mode.name(), code.name()),
        ));
        self.reported_mode = code;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::supervisor::Episode;
    use crate::wire::decode_name;

    fn inputs(tick: u64, elapsed: u64, theta_r: f64) -> Inputs {
        Inputs {
            tick,
            theta_m: 0.0,
            theta_l: 0.0,
            theta_r,
            delta_theta_r: 0.0,
            theta_m_prev: 0.0,
            d_theta_r: 0.0,
            dd_theta_r: 0.0,
            elapsed,
            applied: 0.0,
        }
    }

    fn observed(theta_m: f64) -> Observed {
        Observed {
            theta_m,
            theta_l: 0.0,
            omega_m: 0.0,
            omega_l: 0.0,
            omega_d: 0.0,
            predicted: false,
            theta_d_moved: f64::NAN,
        }
    }

    fn paper_config() -> Config {
        let mut cfg = Config::default();
        cfg.supervisor.direction_signal = DirectionSignal::Error;
        cfg.supervisor.direction_hysteresis = 0.0;
        cfg
    }

    fn evidence(cfg: &Config) -> Evidence {
        Evidence {
            gap: GapEstimate::fixed(cfg.model.backlash_rad),
            shaft_torque: 0.0,
            contact_torque: f64::INFINITY,
        }
    }

    #[test]
    fn the_error_signal_enters_the_gap_toward_the_reference_as_in_eq_20() {
        let cfg = paper_config();
        let (landing, ev) = (LandingPlan::from_config(&cfg), evidence(&cfg));
        let mut m = ModeDecision::new(&cfg);
        let a = cfg.model.backlash_rad;
        // On the negative flank, θr above θl: positive movement into the gap.
        let d = m.decide(&inputs(1, 1, 0.5), &observed(-a), &ev, 0.0, false, &landing);
        assert!(matches!(d.mode, Mode::Backlash(Episode { direction: 1, .. })));
        assert_eq!(m.phase(), Phase::Flight);
        assert_eq!(d.contact_met, None);
    }

    /// Approaching the peak of a sine, the smooth part of the load's need (Jl·θ̈r + cl·θ̇r)
    /// turns negative before θ̇r does; a load whose dry friction brakes it harder than
    /// that needs no push back until θ̇r changes sign: with the model's fcl the indicator
    /// stays positive up to the reversal.
    #[test]
    fn the_loads_dry_friction_holds_the_direction_until_the_reference_turns() {
        let landing = LandingPlan::from_config(&Config::default());
        let need = |fcl: f64, d: f64| {
            let mut cfg = Config::default();
            cfg.model.coulomb_load_nm = Some(fcl);
            let mut m = ModeDecision::new(&cfg);
            let inp = Inputs { d_theta_r: d, dd_theta_r: -1.0, ..inputs(1, 1, 0.0) };
            m.indicator(&inp, 0.0, d, 0.0, false, &landing)
        };
        // Jl·θ̈r + cl·θ̇r = −0.16 + 0.5·0.05: negative.
        assert!(need(0.0, 0.05) < -0.1, "{}", need(0.0, 0.05));
        assert!(need(1.0, 0.05) > 0.8, "{}", need(1.0, 0.05));
        assert!(need(1.0, -0.05) < -1.0, "{}", need(1.0, -0.05));
    }

    #[test]
    fn a_sample_after_a_gap_in_the_input_holds_the_mode() {
        let cfg = paper_config();
        let (landing, ev) = (LandingPlan::from_config(&cfg), evidence(&cfg));
        let mut m = ModeDecision::new(&cfg);
        let a = cfg.model.backlash_rad;
        let d = m.decide(&inputs(4, 4, 0.5), &observed(-a), &ev, 0.0, false, &landing);
        assert_eq!(d.mode, Mode::Contact, "three ticks were missed: no change on their average");
        assert!(m.resync(4));
        let d = m.decide(&inputs(5, 1, 0.5), &observed(-a), &ev, 0.0, false, &landing);
        assert!(matches!(d.mode, Mode::Backlash(_)));
        assert!(!m.resync(5));
    }

    #[test]
    fn the_demand_signal_follows_the_contact_controllers_output() {
        let mut cfg = paper_config();
        cfg.supervisor.direction_signal = DirectionSignal::Demand;
        let (landing, ev) = (LandingPlan::from_config(&cfg), evidence(&cfg));
        let a = cfg.model.backlash_rad;
        let mut m = ModeDecision::new(&cfg);
        // On the positive flank, θr above θl but the demand negative: negative movement.
        let d = m.decide(&inputs(1, 1, 0.5), &observed(a), &ev, -3.0, false, &landing);
        assert!(matches!(d.mode, Mode::Backlash(Episode { direction: -1, .. })));
    }

    #[test]
    fn a_traversal_is_reported_with_its_duration_and_landing_speed() {
        let cfg = paper_config();
        let mut m = ModeDecision::new(&cfg);
        let ep = Episode::entered(1);
        let mut events = TickEvents::default();
        m.report(10, Mode::Backlash(ep), 0.0, 1e-3, &mut events);
        assert_eq!(events.iter().count(), 1, "the mode change");
        m.report(11, Mode::Backlash(ep), 0.0, 1e-3, &mut events);
        assert_eq!(events.iter().count(), 1, "no change, no event");
        let mut events = TickEvents::default();
        m.report(60, Mode::Contact, 0.02, 1e-3, &mut events);
        let traversal = events.iter().find(|e| e.kind == EventKind::Traversal as u32).unwrap();
        assert!((traversal.value - 0.05).abs() < 1e-12);
        assert!(decode_name(&traversal.detail).contains("landing at <= 0.0200"));
    }
}
