//! Which controller instance of a slot is in charge: the registry of instances seen on
//! `control/<slot>`, their warmth, operator swaps, failover to a warm standby or to
//! the supervisor's built-in fallback law. Pure state machine; supervisor-proc feeds it.

use crate::config::{Config, LawKind};
use crate::control::laws::{ConfigureError, Controller};
use crate::wire::{ControlSample, CycleSample, NAME_LEN, Slot, decode_name, encode_name};

/// Instances tracked per slot: at least the publishers a `control/<slot>` topic admits
/// (supervisor-proc asserts it against the transport's limit).
pub const MAX_INSTANCES: usize = 8;
/// Largest forward step in tick numbers between two answers that keeps a streak.
pub const MAX_TICK_GAP: u64 = 3;
/// Name under which the built-in fallback appears.
pub const FALLBACK: &str = "fallback";

#[derive(Debug, Clone, Copy)]
struct Instance {
    name: [u8; NAME_LEN],
    streak: u32,
    last: ControlSample,
}

/// Why a swap was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SwapRefused {
    /// No instance of that name has published in this slot.
    #[error("unknown instance {0:?} in slot {1}")]
    Unknown(String, &'static str),
    /// The instance has not published a finite output for each of the last W ticks.
    #[error("instance {name:?} is not warm: {streak} of the last {needed} ticks answered")]
    NotWarm {
        /// Instance.
        name: String,
        /// Consecutive finite outputs up to now.
        streak: u32,
        /// W.
        needed: u32,
    },
    /// Its output differs too much from the active one.
    #[error("torque step |Δu| = {du:.4} N·m exceeds the bound {bound} N·m")]
    StepTooLarge {
        /// |Δu|, N·m.
        du: f64,
        /// The bound, N·m.
        bound: f64,
    },
    /// It is already in charge.
    #[error("instance {0:?} is already active")]
    AlreadyActive(String),
}

/// A swap or failover that happened.
#[derive(Debug, Clone, PartialEq)]
pub struct Switch {
    /// From (instance name or `fallback`).
    pub from: String,
    /// To.
    pub to: String,
    /// Torque step between the two outputs of the last tick, N·m.
    pub du: f64,
}

/// One standby as `lashctl status` shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceStatus {
    /// Name.
    pub name: String,
    /// Law code.
    pub law: u8,
    /// Warm: a finite output for each of the last W ticks.
    pub warm: bool,
    /// Whether it is in charge.
    pub active: bool,
}

/// The arbiter of one slot.
#[derive(Debug, Clone)]
pub struct SlotArbiter {
    slot: Slot,
    active: [u8; NAME_LEN],
    instances: [Option<Instance>; MAX_INSTANCES],
    fallback: Controller,
    /// The fallback as built, for a new run.
    fallback_initial: Controller,
    fallback_out: Option<ControlSample>,
    warm_ticks: u32,
    /// Consecutive ticks the active instance missed.
    misses: u32,
    /// Ring of the last published cycle ticks (for warmth across skipped cycles).
    published: [Option<u64>; PUBLISHED],
    next_published: usize,
}

/// Published cycles remembered for warmth.
const PUBLISHED: usize = 16;

impl SlotArbiter {
    /// `active` is the instance expected in charge at start; `warm_ticks` is W.
    pub fn new(
        cfg: &Config,
        slot: Slot,
        active: &str,
        warm_ticks: u32,
    ) -> Result<Self, ConfigureError> {
        // Fallback: the contact controller alone, in every mode (safe without any
        // knowledge of the gap: the paper's "without compensation").
        let law = match slot {
            Slot::Contact => LawKind::Linear,
            Slot::Backlash => LawKind::None,
        };
        let fallback = Controller::new(cfg, slot, law, FALLBACK)?;
        Ok(Self {
            slot,
            active: encode_name(active),
            instances: [None; MAX_INSTANCES],
            fallback_initial: fallback.clone(),
            fallback,
            fallback_out: None,
            warm_ticks: warm_ticks.max(1),
            misses: 0,
            published: [None; PUBLISHED],
            next_published: 0,
        })
    }

    /// A restarted plant counts ticks from 0 again: forget every instance's tick history
    /// (each registers again with its first output of the new run, and warms up again)
    /// and restart the fallback law. The instance in charge stays in charge.
    pub fn new_run(&mut self) {
        self.instances = [None; MAX_INSTANCES];
        self.fallback = self.fallback_initial.clone();
        self.fallback_out = None;
        self.misses = 0;
        self.published = [None; PUBLISHED];
        self.next_published = 0;
    }

    /// The active instance's name (`fallback` when the built-in law is in charge).
    pub fn active_name(&self) -> &str {
        if self.active[0] == 0 { FALLBACK } else { decode_name(&self.active) }
    }

    /// Whether `instance` (raw wire name) is the one in charge.
    pub fn is_active(&self, instance: &[u8; NAME_LEN]) -> bool {
        if self.on_fallback() {
            *instance == encode_name::<NAME_LEN>(FALLBACK)
        } else {
            *instance == self.active
        }
    }

    /// Whether the built-in fallback is in charge.
    pub fn on_fallback(&self) -> bool {
        self.active[0] == 0
    }

    /// Records an instance's output. Real-time path.
    pub fn observe(&mut self, c: &ControlSample) {
        // The built-in law's name is reserved: a peer calling itself `fallback` is ignored.
        if c.slot != self.slot as u8
            || c.instance[0] == 0
            || c.instance == encode_name::<NAME_LEN>(FALLBACK)
        {
            return;
        }
        let finite = c.u.is_finite() && c.contact_gain.is_finite();
        let slot = self.instances.iter().position(|i| i.is_some_and(|i| i.name == c.instance));
        let slot = slot.or_else(|| self.instances.iter().position(Option::is_none));
        let Some(idx) = slot else { return };
        // Warmth counts answered *published* cycles: a realtime supervisor skips a cycle
        // now and then (a late sensor sample), which must not cool anyone down. The
        // streak goes on when the previous answer was for the cycle published just before
        // this one.
        let predecessor = self.published.iter().position(|&t| t == Some(c.tick)).and_then(|at| {
            let before = (at + PUBLISHED - 1) % PUBLISHED;
            self.published[before].filter(|&t| t < c.tick)
        });
        let streak = match self.instances[idx] {
            Some(i) if c.tick <= i.last.tick => return, // a repeat, or stale
            Some(i)
                if finite
                    && (Some(i.last.tick) == predecessor
                        || predecessor.is_none() && c.tick - i.last.tick <= MAX_TICK_GAP) =>
            {
                i.streak.saturating_add(1)
            }
            _ if finite => 1,
            _ => 0,
        };
        self.instances[idx] = Some(Instance { name: c.instance, streak, last: *c });
    }

    /// Runs the fallback law in shadow on this tick's input, so it is always warm.
    pub fn shadow(&mut self, cycle: &CycleSample) {
        let last = self.published[(self.next_published + PUBLISHED - 1) % PUBLISHED];
        if last != Some(cycle.tick) {
            self.published[self.next_published] = Some(cycle.tick);
            self.next_published = (self.next_published + 1) % PUBLISHED;
        }
        self.fallback_out = Some(self.fallback.update(cycle));
    }

    fn find(&self, name: &[u8; NAME_LEN]) -> Option<&Instance> {
        self.instances.iter().flatten().find(|i| &i.name == name)
    }

    /// Warm and holding an output for `tick`: can take over this very tick.
    fn warm_at(&self, i: &Instance, tick: u64) -> bool {
        i.last.tick == tick && i.streak >= self.warm_ticks
    }

    /// Warm as of the boundary after `tick`: a streak of W and an answer for `tick` or
    /// the tick before (a standby's answer may still be on its way).
    fn warm(&self, i: &Instance, tick: u64) -> bool {
        i.streak >= self.warm_ticks && i.last.tick.saturating_add(1) >= tick
    }

    /// The output in charge for `tick`: the active instance's, or the fallback's.
    /// `None` while the active instance has not answered this tick yet.
    pub fn output_for(&self, tick: u64) -> Option<ControlSample> {
        if self.on_fallback() {
            return self.fallback_out.filter(|c| c.tick == tick);
        }
        self.find(&self.active).map(|i| i.last).filter(|c| c.tick == tick && c.u.is_finite())
    }

    /// The active instance answered `tick` in time.
    pub fn answered(&mut self) {
        self.misses = 0;
    }

    /// The active instance missed `tick`. A first miss is bridged: the output of a warm
    /// standby, else of the fallback, is applied for this tick only and nothing switches
    /// (one late wake-up on a busy machine is not a failure). A second miss in a row
    /// fails over for good. Returns the output to apply and the switch, if any.
    pub fn missed(&mut self, tick: u64) -> Option<(ControlSample, Option<Switch>)> {
        self.misses = self.misses.saturating_add(1);
        if self.misses >= 2 || self.on_fallback() {
            return self.failover(tick).map(|(c, s)| (c, Some(s)));
        }
        let standby = self
            .instances
            .iter()
            .flatten()
            .filter(|i| i.name != self.active && self.warm_at(i, tick))
            .max_by_key(|i| i.streak);
        standby.map(|i| i.last).or(self.fallback_out.filter(|c| c.tick == tick)).map(|c| (c, None))
    }

    /// Takes a warm standby that answered `tick`, else the fallback, for good. Returns
    /// the output to apply and what switched.
    pub fn failover(&mut self, tick: u64) -> Option<(ControlSample, Switch)> {
        self.misses = 0;
        if self.on_fallback() {
            return self
                .fallback_out
                .filter(|c| c.tick == tick)
                .map(|c| (c, Switch { from: FALLBACK.into(), to: FALLBACK.into(), du: 0.0 }));
        }
        let from = self.active_name().to_string();
        let standby = self
            .instances
            .iter()
            .flatten()
            .filter(|i| i.name != self.active && self.warm_at(i, tick))
            .max_by_key(|i| i.streak)
            .copied();
        let fallback = self.fallback_out.filter(|c| c.tick == tick);
        let (out, to) = match standby {
            Some(i) => {
                self.active = i.name;
                (i.last, decode_name(&i.name).to_string())
            }
            None => {
                let out = fallback?;
                self.active = [0; NAME_LEN];
                (out, FALLBACK.to_string())
            }
        };
        let du = fallback.map_or(0.0, |f| out.u - f.u);
        Some((out, Switch { from, to, du }))
    }

    /// The output in charge at the last tick it answered (for the composed swap step).
    pub fn last_output(&self) -> Option<ControlSample> {
        if self.on_fallback() { self.fallback_out } else { self.find(&self.active).map(|i| i.last) }
    }

    /// While the fallback is in charge, hands the slot to the warmest standby as soon as
    /// one is warm at the boundary after `tick` (the fallback is a stop-gap, not a choice).
    pub fn promote_from_fallback(&mut self, tick: u64) -> Option<Switch> {
        if !self.on_fallback() {
            return None;
        }
        let best = self
            .instances
            .iter()
            .flatten()
            .filter(|i| self.warm(i, tick))
            .max_by_key(|i| i.streak)
            .copied()?;
        let du = self.fallback_out.map_or(0.0, |f| best.last.u - f.u);
        self.active = best.name;
        self.misses = 0;
        Some(Switch { from: FALLBACK.into(), to: decode_name(&best.name).into(), du })
    }

    /// Operator swap to `to` at the boundary after `tick` (the last completed tick):
    /// the target must be known, warm (a finite output for each of the last W ticks up to
    /// `tick`) and within `max_du` of the active output of `tick`.
    pub fn swap(
        &mut self,
        to: &str,
        tick: u64,
        max_du: f64,
        contact_u: f64,
    ) -> Result<Switch, SwapRefused> {
        let from = self.active_name().to_string();
        if to == from {
            return Err(SwapRefused::AlreadyActive(to.into()));
        }
        let active = if self.on_fallback() {
            self.fallback_out
        } else {
            self.find(&self.active).map(|i| i.last)
        };
        let (target, name) = if to == FALLBACK {
            (self.fallback_out, [0; NAME_LEN])
        } else {
            let name = encode_name(to);
            let i = self
                .find(&name)
                .ok_or_else(|| SwapRefused::Unknown(to.into(), self.slot.name()))?;
            if !self.warm(i, tick) {
                let streak = if i.last.tick.saturating_add(1) >= tick { i.streak } else { 0 };
                return Err(SwapRefused::NotWarm {
                    name: to.into(),
                    streak,
                    needed: self.warm_ticks,
                });
            }
            (Some(i.last), name)
        };
        // The step of the composed torque u + contact_gain·u_contact (what reaches the
        // motor), not of u alone: swapping backlash laws changes the contact share too.
        let du = match (target, active) {
            (Some(t), Some(a)) => (t.u - a.u) + (t.contact_gain - a.contact_gain) * contact_u,
            _ => 0.0,
        };
        if du.abs() > max_du {
            return Err(SwapRefused::StepTooLarge { du: du.abs(), bound: max_du });
        }
        self.active = name;
        self.misses = 0;
        Ok(Switch { from, to: to.into(), du })
    }

    /// Every instance seen, with warmth as of `tick`.
    pub fn status(&self, tick: u64) -> impl Iterator<Item = InstanceStatus> + '_ {
        self.instances.iter().flatten().map(move |i| InstanceStatus {
            name: decode_name(&i.name).to_string(),
            law: i.last.law,
            warm: self.warm_at(i, tick)
                || (i.last.tick.checked_add(1) == Some(tick) && i.streak >= self.warm_ticks),
            active: i.name == self.active,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(name: &str, tick: u64, u: f64) -> ControlSample {
        ControlSample {
            tick,
            u,
            instance: encode_name(name),
            slot: 0,
            law: LawKind::Linear.code(),
            ..ControlSample::default()
        }
    }

    fn arbiter() -> SlotArbiter {
        SlotArbiter::new(&Config::default(), Slot::Contact, "a", 5).unwrap()
    }

    #[test]
    fn swap_refuses_an_unknown_instance_and_one_that_is_not_warm() {
        let mut arb = arbiter();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0));
        }
        arb.observe(&sample("b", 8, 1.0));
        arb.observe(&sample("b", 9, 1.0));
        assert!(matches!(arb.swap("zz", 9, 1.0, 0.0), Err(SwapRefused::Unknown(..))));
        assert!(matches!(arb.swap("b", 9, 1.0, 0.0), Err(SwapRefused::NotWarm { streak: 2, .. })));
    }

    #[test]
    fn swap_to_a_warm_close_standby_switches_and_reports_the_step() {
        let mut arb = arbiter();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0));
            arb.observe(&sample("b", k, 1.01));
        }
        assert!(matches!(arb.swap("b", 9, 0.001, 0.0), Err(SwapRefused::StepTooLarge { .. })));
        let s = arb.swap("b", 9, 0.1, 0.0).unwrap();
        assert_eq!((s.from.as_str(), s.to.as_str()), ("a", "b"));
        assert!((s.du - 0.01).abs() < 1e-12);
        assert_eq!(arb.active_name(), "b");
        arb.observe(&sample("b", 10, 2.0));
        assert_eq!(arb.output_for(10).map(|c| c.u), Some(2.0));
    }

    #[test]
    fn failover_prefers_a_warm_standby_then_the_fallback() {
        let mut arb = arbiter();
        let cycle = CycleSample::default();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0));
            arb.observe(&sample("b", k, 1.0));
        }
        arb.observe(&sample("b", 10, 1.5));
        arb.shadow(&CycleSample { tick: 10, ..cycle });
        assert_eq!(arb.output_for(10), None, "the active has not answered tick 10");
        let (out, sw) = arb.failover(10).unwrap();
        assert_eq!((out.u, sw.to.as_str()), (1.5, "b"));
        // b dies too: the fallback takes over.
        arb.shadow(&CycleSample { tick: 11, ..cycle });
        let (out, sw) = arb.failover(11).unwrap();
        assert_eq!(sw.to, FALLBACK);
        assert_eq!(decode_name(&out.instance), FALLBACK);
        assert!(arb.on_fallback());
        assert!(arb.output_for(11).is_some());
    }

    #[test]
    fn a_new_run_takes_outputs_from_tick_0_again_and_warms_up_afresh() {
        let mut arb = arbiter();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0));
            arb.observe(&sample("b", k, 1.0));
        }
        arb.observe(&sample("a", 0, 3.0));
        assert_eq!(arb.output_for(0), None, "without a new run tick 0 is stale");
        arb.new_run();
        arb.observe(&sample("a", 0, 3.0));
        arb.observe(&sample("b", 0, 3.0));
        assert_eq!(arb.output_for(0).map(|c| c.u), Some(3.0));
        assert_eq!(arb.active_name(), "a");
        assert!(matches!(arb.swap("b", 0, 1.0, 0.0), Err(SwapRefused::NotWarm { streak: 1, .. })));
    }

    #[test]
    fn the_swap_step_is_that_of_the_composed_torque() {
        let mut arb = SlotArbiter::new(&Config::default(), Slot::Backlash, "p", 5).unwrap();
        for k in 0..10 {
            let mut p = sample("p", k, 1.0);
            p.slot = Slot::Backlash as u8;
            p.contact_gain = 0.5;
            let mut n = sample("n", k, 1.0);
            n.slot = Slot::Backlash as u8;
            n.contact_gain = 1.0;
            arb.observe(&p);
            arb.observe(&n);
        }
        // Same u, but the contact share grows from 0.5 to 1.0 of a 4 N·m contact output.
        assert!(matches!(arb.swap("n", 9, 1.0, 4.0), Err(SwapRefused::StepTooLarge { .. })));
        let s = arb.swap("n", 9, 2.5, 4.0).unwrap();
        assert!((s.du - 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_non_finite_output_resets_warmth() {
        let mut arb = arbiter();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0));
            arb.observe(&sample("b", k, if k == 7 { f64::NAN } else { 1.0 }));
        }
        assert!(matches!(arb.swap("b", 9, 1.0, 0.0), Err(SwapRefused::NotWarm { streak: 2, .. })));
    }
}
