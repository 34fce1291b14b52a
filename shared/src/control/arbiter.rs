//! Which controller instance of a slot is in charge: the registry of instances seen on
//! `control/<slot>`, their warmth, operator swaps, failover to a warm standby or to
//! the supervisor's built-in fallback law. Pure state machine; supervisor-proc feeds it.
//!
//! The fallback is the supervisor's own copy of the law in charge: every tick it loads
//! the active instance's handover state from the cycle and computes the same law on the
//! same input, so its output is the active's bit for bit — the prediction of what the
//! active instance would have answered (docs/architecture.md §3). Every switch is
//! measured against it: a standby whose composed torque differs from the prediction by
//! more than the swap bound is not in step and never takes over; the fallback, which is,
//! does. Before any active law is known (start-up) it runs the slot's safe law, the
//! contact controller alone (the paper's "without compensation").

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
    /// The publisher the name is bound to (its transport id).
    origin: u128,
    /// Reported as no longer answering (by [`SlotArbiter::liveness`]).
    silent: bool,
    streak: u32,
    last: ControlSample,
}

/// Why a controller output was ignored: it is not from an instance the arbiter knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Ignored {
    /// The sample names another slot than the topic it came on.
    #[error("it names slot {0}, not this topic's")]
    WrongSlot(u8),
    /// An empty name, or the built-in law's reserved `fallback`.
    #[error("the name is empty or reserved")]
    Reserved,
    /// Every place of the registry is taken by a live instance.
    #[error("{MAX_INSTANCES} instances already publish in this slot")]
    Full,
    /// Another publisher holds the name and still answers: two processes claim it.
    #[error("another publisher holds that instance name and still answers")]
    Impostor,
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
    /// The built-in copy of every law the slot takes, under the name `fallback`, built
    /// once (no design computation on the tick path).
    laws: Vec<Controller>,
    /// The laws as built, for a new run.
    laws_initial: Vec<Controller>,
    /// Which of `laws` the fallback runs: the active instance's law, else `safe`.
    law: usize,
    /// The slot's safe law, run until an active law is known.
    safe: usize,
    /// Whether the fallback's output of the last shadowed tick is the active law's
    /// prediction (it ran the active instance's law from its handover state).
    in_step: bool,
    fallback_out: Option<ControlSample>,
    /// The fallback's output of the tick before `fallback_out`'s.
    fallback_prev: Option<ControlSample>,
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
        let safe_law = match slot {
            Slot::Contact => LawKind::Linear,
            Slot::Backlash => LawKind::None,
        };
        let mut laws = Vec::new();
        for law in LawKind::ALL {
            match Controller::new(cfg, slot, law, FALLBACK) {
                Ok(c) => laws.push(c),
                Err(ConfigureError::Slot(_)) => {} // not a law of this slot
                Err(e) => return Err(e),
            }
        }
        let safe = laws.iter().position(|c| c.kind() == safe_law).unwrap_or(0);
        Ok(Self {
            slot,
            active: encode_name(active),
            instances: [None; MAX_INSTANCES],
            laws_initial: laws.clone(),
            laws,
            law: safe,
            safe,
            in_step: false,
            fallback_out: None,
            fallback_prev: None,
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
        self.laws.clone_from(&self.laws_initial);
        self.law = self.safe;
        self.in_step = false;
        self.fallback_out = None;
        self.fallback_prev = None;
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

    /// Records an instance's output, published by `origin` (the transport's publisher
    /// id). A name is bound to the publisher that first used it; a restarted instance
    /// (a new publisher) takes its name over once the old one has missed
    /// [`MAX_TICK_GAP`] published cycles, and until then its outputs are refused as an
    /// impostor's. Real-time path.
    ///
    /// # Errors
    /// [`Ignored`]: the output is not taken up (repeats and stale ticks are, silently).
    pub fn observe(&mut self, c: &ControlSample, origin: u128) -> Result<(), Ignored> {
        if c.slot != self.slot as u8 {
            return Err(Ignored::WrongSlot(c.slot));
        }
        // The built-in law's name is reserved: a peer calling itself `fallback` is ignored.
        if c.instance[0] == 0 || c.instance == encode_name::<NAME_LEN>(FALLBACK) {
            return Err(Ignored::Reserved);
        }
        let latest = self.published[(self.next_published + PUBLISHED - 1) % PUBLISHED];
        let expired = |i: &Instance| latest.is_some_and(|t| t > i.last.tick + MAX_TICK_GAP);
        let known = self.instances.iter().position(|i| i.is_some_and(|i| i.name == c.instance));
        if let Some(i) = known.and_then(|at| self.instances[at])
            && i.origin != origin
            && !expired(&i)
        {
            return Err(Ignored::Impostor);
        }
        let finite = c.u.is_finite() && c.contact_gain.is_finite();
        // A new name takes a free place, else that of an instance long silent.
        let slot =
            known.or_else(|| self.instances.iter().position(Option::is_none)).or_else(|| {
                self.instances
                    .iter()
                    .position(|i| i.is_some_and(|i| expired(&i) && i.name != self.active))
            });
        let Some(idx) = slot else { return Err(Ignored::Full) };
        if known != Some(idx) {
            self.instances[idx] = None;
        }
        // Warmth counts answered *published* cycles: a realtime supervisor skips a cycle
        // now and then (a late sensor sample), which must not cool anyone down. The
        // streak goes on when the previous answer was for the cycle published just before
        // this one.
        let predecessor = self.published.iter().position(|&t| t == Some(c.tick)).and_then(|at| {
            let before = (at + PUBLISHED - 1) % PUBLISHED;
            self.published[before].filter(|&t| t < c.tick)
        });
        let streak = match self.instances[idx] {
            Some(i) if i.origin != origin => u32::from(finite), // a restart takes the name over
            Some(i) if c.tick <= i.last.tick => return Ok(()),  // a repeat, or stale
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
        let silent = self.instances[idx].is_some_and(|i| i.silent);
        self.instances[idx] = Some(Instance { name: c.instance, origin, silent, streak, last: *c });
        Ok(())
    }

    /// The instances that stopped answering (no answer for more than [`MAX_TICK_GAP`]
    /// ticks up to `tick`: true) or answer again (false) since the last call, each
    /// transition once. Real-time path: no allocation.
    pub fn liveness(&mut self, tick: u64) -> [Option<([u8; NAME_LEN], bool)>; MAX_INSTANCES] {
        let mut out = [None; MAX_INSTANCES];
        for (slot, i) in out.iter_mut().zip(self.instances.iter_mut().flatten()) {
            let silent = tick > i.last.tick + MAX_TICK_GAP;
            if silent != i.silent {
                i.silent = silent;
                *slot = Some((i.name, silent));
            }
        }
        out
    }

    /// Runs the fallback in shadow on this tick's input, so it is always warm: the law
    /// the cycle says the active instance ran at the last tick, from its handover state
    /// (the same computation as the active's, hence its prediction), else the law it
    /// ran before.
    pub fn shadow(&mut self, cycle: &CycleSample) {
        let last = self.published[(self.next_published + PUBLISHED - 1) % PUBLISHED];
        if last != Some(cycle.tick) {
            self.published[self.next_published] = Some(cycle.tick);
            self.next_published = (self.next_published + 1) % PUBLISHED;
        }
        let i = self.slot as usize;
        let handed_over = cycle.active[i][0] != 0;
        if handed_over
            && let Some(law) = self.laws.iter().position(|c| c.kind().code() == cycle.active_law[i])
        {
            self.law = law;
        }
        // In step: the law is the active's and its state is the active's (handed over
        // now, or its own continued from a tick that was).
        self.in_step = handed_over && self.laws[self.law].kind().code() == cycle.active_law[i]
            || !handed_over && self.in_step;
        if self.fallback_out.is_some_and(|c| c.tick != cycle.tick) {
            self.fallback_prev = self.fallback_out;
        }
        self.fallback_out = Some(self.laws[self.law].update(cycle));
    }

    /// The fallback's output for `tick`, if it is one of the last two.
    fn fallback_at(&self, tick: u64) -> Option<ControlSample> {
        [self.fallback_out, self.fallback_prev].into_iter().flatten().find(|c| c.tick == tick)
    }

    /// The step of what reaches the motor from `from` to `to` at one tick. Off contact
    /// (`contact_u` the contact slot's output) the motor gets u + contact_gain·u_c, so a
    /// backlash law's contact share counts too; in contact (`None`) it gets the contact
    /// output alone, and a backlash output changes nothing.
    fn step(&self, to: &ControlSample, from: &ControlSample, contact_u: Option<f64>) -> f64 {
        match (self.slot, contact_u) {
            (Slot::Backlash, None) => 0.0,
            (_, u_c) => {
                (to.u - from.u) + (to.contact_gain - from.contact_gain) * u_c.unwrap_or(0.0)
            }
        }
    }

    /// The warmest standby that answered `tick` and is in step: its composed torque
    /// within `max_du` of the fallback's prediction for `tick` (when there is one).
    fn in_step_standby(&self, tick: u64, max_du: f64, contact_u: Option<f64>) -> Option<Instance> {
        let prediction = self.fallback_out.filter(|c| c.tick == tick);
        self.instances
            .iter()
            .flatten()
            .filter(|i| i.name != self.active && self.warm_at(i, tick))
            .filter(|i| {
                prediction.is_none_or(|f| self.step(&i.last, &f, contact_u).abs() <= max_du)
            })
            .max_by_key(|i| i.streak)
            .copied()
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
    /// fails over for good. Either way the output is that of a standby in step (within
    /// `max_du` of the prediction, composed with the contact output `contact_u`), else the
    /// fallback's. Returns the output to apply and the switch, if any.
    pub fn missed(
        &mut self,
        tick: u64,
        max_du: f64,
        contact_u: Option<f64>,
    ) -> Option<(ControlSample, Option<Switch>)> {
        self.misses = self.misses.saturating_add(1);
        if self.misses >= 2 || self.on_fallback() {
            return self.failover(tick, max_du, contact_u).map(|(c, s)| (c, Some(s)));
        }
        let standby = self.in_step_standby(tick, max_du, contact_u);
        standby.map(|i| i.last).or(self.fallback_out.filter(|c| c.tick == tick)).map(|c| (c, None))
    }

    /// Takes a standby in step that answered `tick`, else the fallback, for good. Returns
    /// the output to apply and what switched; `du` is the step from the prediction.
    pub fn failover(
        &mut self,
        tick: u64,
        max_du: f64,
        contact_u: Option<f64>,
    ) -> Option<(ControlSample, Switch)> {
        self.misses = 0;
        if self.on_fallback() {
            return self
                .fallback_out
                .filter(|c| c.tick == tick)
                .map(|c| (c, Switch { from: FALLBACK.into(), to: FALLBACK.into(), du: 0.0 }));
        }
        let from = self.active_name().to_string();
        let standby = self.in_step_standby(tick, max_du, contact_u);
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
        let du = fallback.map_or(0.0, |f| self.step(&out, &f, contact_u));
        Some((out, Switch { from, to, du }))
    }

    /// The fallback's output of the last shadowed tick: while [`in_step`](Self::in_step),
    /// what the active instance computes for that tick.
    pub fn prediction(&self) -> Option<ControlSample> {
        self.fallback_out
    }

    /// Whether the fallback's last output is the prediction of the active law.
    pub fn in_step(&self) -> bool {
        self.in_step
    }

    /// The output in charge at the last tick it answered (for the composed swap step).
    pub fn last_output(&self) -> Option<ControlSample> {
        if self.on_fallback() { self.fallback_out } else { self.find(&self.active).map(|i| i.last) }
    }

    /// While the fallback is in charge, hands the slot to the warmest standby as soon as
    /// one is warm at the boundary after `tick` and in step — its last answer within
    /// `max_du` of the fallback's output for the same tick (the fallback is a stop-gap,
    /// not a choice).
    pub fn promote_from_fallback(
        &mut self,
        tick: u64,
        max_du: f64,
        contact_u: Option<f64>,
    ) -> Option<Switch> {
        if !self.on_fallback() {
            return None;
        }
        // A standby's answer may still be on its way when the fallback completes a tick
        // at once: it is compared with the fallback's output of the tick it answered.
        let step =
            |i: &Instance| self.fallback_at(i.last.tick).map(|f| self.step(&i.last, &f, contact_u));
        let best = self
            .instances
            .iter()
            .flatten()
            .filter(|i| self.warm(i, tick) && step(i).is_some_and(|du| du.abs() <= max_du))
            .max_by_key(|i| i.streak)
            .copied()?;
        let du = step(&best).unwrap_or(0.0);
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
            arb.observe(&sample("a", k, 1.0), 0).unwrap();
        }
        arb.observe(&sample("b", 8, 1.0), 0).unwrap();
        arb.observe(&sample("b", 9, 1.0), 0).unwrap();
        assert!(matches!(arb.swap("zz", 9, 1.0, 0.0), Err(SwapRefused::Unknown(..))));
        assert!(matches!(arb.swap("b", 9, 1.0, 0.0), Err(SwapRefused::NotWarm { streak: 2, .. })));
    }

    #[test]
    fn swap_to_a_warm_close_standby_switches_and_reports_the_step() {
        let mut arb = arbiter();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0), 0).unwrap();
            arb.observe(&sample("b", k, 1.01), 0).unwrap();
        }
        assert!(matches!(arb.swap("b", 9, 0.001, 0.0), Err(SwapRefused::StepTooLarge { .. })));
        let s = arb.swap("b", 9, 0.1, 0.0).unwrap();
        assert_eq!((s.from.as_str(), s.to.as_str()), ("a", "b"));
        assert!((s.du - 0.01).abs() < 1e-12);
        assert_eq!(arb.active_name(), "b");
        arb.observe(&sample("b", 10, 2.0), 0).unwrap();
        assert_eq!(arb.output_for(10).map(|c| c.u), Some(2.0));
    }

    #[test]
    fn failover_prefers_a_warm_standby_then_the_fallback() {
        let mut arb = arbiter();
        let cycle = CycleSample::default();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0), 0).unwrap();
            arb.observe(&sample("b", k, 1.0), 0).unwrap();
        }
        arb.observe(&sample("b", 10, 1.5), 0).unwrap();
        arb.shadow(&CycleSample { tick: 10, ..cycle });
        assert_eq!(arb.output_for(10), None, "the active has not answered tick 10");
        let (out, sw) = arb.failover(10, f64::INFINITY, Some(0.0)).unwrap();
        assert_eq!((out.u, sw.to.as_str()), (1.5, "b"));
        // b dies too: the fallback takes over.
        arb.shadow(&CycleSample { tick: 11, ..cycle });
        let (out, sw) = arb.failover(11, f64::INFINITY, Some(0.0)).unwrap();
        assert_eq!(sw.to, FALLBACK);
        assert_eq!(decode_name(&out.instance), FALLBACK);
        assert!(arb.on_fallback());
        assert!(arb.output_for(11).is_some());
    }

    #[test]
    fn a_standby_out_of_step_with_the_prediction_is_never_taken_and_the_fallback_is() {
        let mut arb = arbiter();
        let cycle = CycleSample { error: 0.01, ..CycleSample::default() };
        for k in 0..10 {
            arb.shadow(&CycleSample { tick: k, ..cycle });
            let predicted = arb.fallback_out.unwrap().u;
            arb.observe(&sample("a", k, predicted), 0).unwrap();
            arb.observe(&sample("b", k, predicted + 0.3), 0).unwrap();
        }
        arb.shadow(&CycleSample { tick: 10, ..cycle });
        let predicted = arb.fallback_out.unwrap().u;
        arb.observe(&sample("b", 10, predicted + 0.3), 0).unwrap();
        // b is warm but 0.3 N·m off the prediction: within a 0.5 bound it takes over with
        // that step, outside a 0.2 bound the fallback does, with none.
        let (out, sw) = arb.clone().failover(10, 0.5, Some(0.0)).unwrap();
        assert_eq!(sw.to, "b");
        assert!((sw.du - 0.3).abs() < 1e-12 && (out.u - predicted - 0.3).abs() < 1e-12);
        let (out, sw) = arb.failover(10, 0.2, Some(0.0)).unwrap();
        assert_eq!((sw.to.as_str(), sw.du, out.u), (FALLBACK, 0.0, predicted));
        // Nor is it promoted from the fallback while it stays out of step.
        arb.shadow(&CycleSample { tick: 11, ..cycle });
        let predicted = arb.fallback_out.unwrap().u;
        arb.observe(&sample("b", 11, predicted + 0.3), 0).unwrap();
        assert_eq!(arb.promote_from_fallback(11, 0.2, Some(0.0)), None);
        arb.shadow(&CycleSample { tick: 12, ..cycle });
        let predicted = arb.fallback_out.unwrap().u;
        arb.observe(&sample("b", 12, predicted + 0.1), 0).unwrap();
        let sw = arb.promote_from_fallback(12, 0.2, Some(0.0)).unwrap();
        assert_eq!(sw.to, "b");
        assert!((sw.du - 0.1).abs() < 1e-12);
    }

    #[test]
    fn outputs_of_an_unknown_or_second_publisher_a_wrong_slot_or_a_reserved_name_are_ignored() {
        let mut arb = arbiter();
        let cycle = CycleSample::default();
        for k in 0..10 {
            arb.shadow(&CycleSample { tick: k, ..cycle });
            arb.observe(&sample("a", k, 1.0), 7).unwrap();
            // A second process calling itself "a" while the first still answers.
            assert_eq!(arb.observe(&sample("a", k, 50.0), 8), Err(Ignored::Impostor));
        }
        assert_eq!(arb.output_for(9).map(|c| c.u), Some(1.0));
        let mut wrong = sample("b", 9, 1.0);
        wrong.slot = Slot::Backlash as u8;
        assert_eq!(arb.observe(&wrong, 9), Err(Ignored::WrongSlot(1)));
        assert_eq!(arb.observe(&sample(FALLBACK, 9, 1.0), 9), Err(Ignored::Reserved));
        assert_eq!(arb.observe(&sample("", 9, 1.0), 9), Err(Ignored::Reserved));
        for (n, name) in ["b", "c", "d", "e", "f", "g", "h"].into_iter().enumerate() {
            arb.observe(&sample(name, 9, 1.0), 10 + n as u128).unwrap();
        }
        assert_eq!(arb.observe(&sample("i", 9, 1.0), 20), Err(Ignored::Full));
        // "a" restarted: a new publisher takes the name over once the old one has been
        // silent for more than MAX_TICK_GAP published cycles.
        for k in 10..10 + MAX_TICK_GAP {
            arb.shadow(&CycleSample { tick: k, ..cycle });
            assert_eq!(arb.observe(&sample("a", k, 2.0), 30), Err(Ignored::Impostor), "{k}");
        }
        let k = 10 + MAX_TICK_GAP;
        arb.shadow(&CycleSample { tick: k, ..cycle });
        arb.observe(&sample("a", k, 2.0), 30).unwrap();
        assert_eq!(arb.output_for(k).map(|c| c.u), Some(2.0));
        // And a long-silent standby's place goes to a newcomer.
        arb.observe(&sample("i", k, 1.0), 20).unwrap();
    }

    #[test]
    fn an_instance_that_stops_answering_and_one_that_answers_again_are_reported_once() {
        let mut arb = arbiter();
        for k in 0..=10 {
            arb.shadow(&CycleSample { tick: k, ..CycleSample::default() });
            if k == 10 {
                break;
            }
            arb.observe(&sample("a", k, 1.0), 1).unwrap();
            if k < 5 {
                arb.observe(&sample("b", k, 1.0), 2).unwrap();
            }
            let changes: Vec<_> = arb.liveness(k).into_iter().flatten().collect();
            let expect =
                if k == 5 + MAX_TICK_GAP { vec![(encode_name("b"), true)] } else { vec![] };
            assert_eq!(changes, expect, "tick {k}");
        }
        arb.observe(&sample("b", 10, 1.0), 3).unwrap(); // restarted: a new publisher
        let changes: Vec<_> = arb.liveness(10).into_iter().flatten().collect();
        assert_eq!(changes, vec![(encode_name("b"), false)]);
        assert!(arb.liveness(10).iter().all(Option::is_none));
    }

    #[test]
    fn a_new_run_takes_outputs_from_tick_0_again_and_warms_up_afresh() {
        let mut arb = arbiter();
        for k in 0..10 {
            arb.observe(&sample("a", k, 1.0), 0).unwrap();
            arb.observe(&sample("b", k, 1.0), 0).unwrap();
        }
        arb.observe(&sample("a", 0, 3.0), 0).unwrap();
        assert_eq!(arb.output_for(0), None, "without a new run tick 0 is stale");
        arb.new_run();
        arb.observe(&sample("a", 0, 3.0), 0).unwrap();
        arb.observe(&sample("b", 0, 3.0), 0).unwrap();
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
            arb.observe(&p, 0).unwrap();
            arb.observe(&n, 0).unwrap();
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
            arb.observe(&sample("a", k, 1.0), 0).unwrap();
            arb.observe(&sample("b", k, if k == 7 { f64::NAN } else { 1.0 }), 0).unwrap();
        }
        assert!(matches!(arb.swap("b", 9, 1.0, 0.0), Err(SwapRefused::NotWarm { streak: 2, .. })));
    }
}
