//! The supervisor's tick engine, without I/O: what supervisor-proc decides at each
//! wake-up, as a pure state machine driven by the samples that arrived and the time
//! (docs/architecture.md §3). The process loop only moves samples between iceoryx2 and
//! this type — [`Engine::on_sensor`], [`Engine::on_reference`], [`Engine::on_control`],
//! [`Engine::on_command`] in, [`Engine::poll`] out — so the scheduling (the pending tick,
//! the reference ring, the last answer, the deadlines, late and overtaken ticks,
//! restarts) is unit-tested here on a manual clock, without processes.

use std::time::Duration;

use lashless::config::Config;
use lashless::control::arbiter::{Ignored, SlotArbiter, Switch};
use lashless::control::laws::{ConfigureError, Controller};
use lashless::control::tick::SupervisorCore;
use lashless::wire::{
    ActuatorSample, COMMAND_STATUS, COMMAND_SWAP, CommandReply, CommandRequest, ControlSample,
    CycleSample, EventKind, EventSample, FLAG_END_OF_RUN, FLAG_FALLBACK, FLAG_STALLED,
    INSTANCE_ACTIVE, INSTANCE_BACKLASH, INSTANCE_WARM, ModeCode, NAME_LEN, REPLY_INSTANCES,
    ReferenceSample, SensorSample, Slot, decode_name, encode_name,
};
use lashless_process::runtime::RETRANSMIT;

use crate::{
    LOCKSTEP_FAILOVER, REALTIME_FAILOVER, STARTUP_GRACE, SupervisorOptions, SupervisorSummary,
};

/// Reference samples kept by tick (the reference runs one tick ahead; a ring this deep
/// absorbs any start-up order).
const REF_RING: usize = 64;

/// Ignored controller outputs reported (once per slot, name and reason): a bound on
/// what a flood of invented names can make the supervisor log.
const MAX_IGNORED_REPORTS: usize = 64;

/// Shortest realtime wait: below it a wake-up costs more than it saves.
const MIN_WAIT: Duration = Duration::from_micros(20);

/// How soon a sensor sample whose reference has not come is looked at again: the
/// reference sent ahead wakes nobody, so one that lost a race with its sensor sample is
/// found by this poll.
const REFERENCE_POLL: Duration = Duration::from_micros(50);

/// The publisher id the arbiters know the inline instances by: no iceoryx2 publisher has
/// it (their ids are random 128-bit values), so a process under an inline instance's
/// name is refused as an impostor while the inline one answers.
pub const INLINE_ORIGIN: u128 = u128::MAX;

/// What the engine asks the process to publish, in order.
// The samples are held by value in the engine's reused queue: boxing the large ones would
// allocate on every tick.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    /// `cycle(k)`: a tick begun, or its retransmission.
    Cycle(CycleSample),
    /// `actuator(k)`: a tick completed, or the answer to a repeated `sensor(k)`.
    Actuator(ActuatorSample),
    /// An event (mode change, swap, failover, restart, …).
    Event(EventSample),
}

/// A sensor sample the engine refuses: the plant runs another configuration.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "sensor tick {tick} has t = {t} s but this supervisor runs at timing.period_s = {period_s} s; give every process the same --config"
)]
pub struct PeriodMismatch {
    /// The sample's tick.
    pub tick: u64,
    /// The sample's time, s.
    pub t: f64,
    /// This supervisor's period, s.
    pub period_s: f64,
}

/// The tick in flight: begun (`cycle` sent), not yet completed.
#[derive(Debug, Clone, Copy)]
struct Pending {
    sensor: SensorSample,
    cycle: CycleSample,
    /// When its sensor sample was taken up.
    arrived: Duration,
    /// When `cycle` was last sent (lockstep retransmission).
    sent_at: Duration,
    /// A newer sensor sample arrived before this tick was complete: its deadline has
    /// passed, whatever the timers say.
    overtaken: bool,
}

/// The measured loop rate of the status reply, updated about once a second.
#[derive(Debug, Clone, Copy)]
struct Rate {
    since: Duration,
    ticks: u64,
    hz: f64,
}

/// The controller instances run inside the supervisor.
#[derive(Debug)]
struct Inline {
    laws: [Controller; 2],
    initial: [Controller; 2],
}

/// The supervisor's state between wake-ups: the mode machine and laws' core, one arbiter
/// per slot, and the tick schedule.
#[derive(Debug)]
pub struct Engine {
    cfg: Config,
    core: SupervisorCore,
    arbiters: [SlotArbiter; 2],
    realtime: bool,
    /// Realtime: how long after its sensor sample a tick waits for an active output.
    failover_after: Duration,
    max_step: f64,
    /// The nominal half gap the controllers assume (`model.backlash_rad`), rad, for the
    /// status reply.
    a_nominal: f64,
    summary: SupervisorSummary,
    deadline_misses: u64,
    last_tick: Option<u64>,
    rate: Rate,
    started: Duration,
    refs: [Option<ReferenceSample>; REF_RING],
    next_sensor: Option<SensorSample>,
    pending: Option<Pending>,
    last_done: Option<ActuatorSample>,
    ended: bool,
    out: Vec<Output>,
    /// `--inline-controllers`: the active instances' laws run here, on `cycle(k)` as it
    /// is begun, with their state as built for a new run.
    inline: Option<Inline>,
    /// Inline: `cycle(k)` not yet published; it goes out after `actuator(k)`, off the
    /// critical path, for standbys and monitors.
    unsent_cycle: Option<CycleSample>,
    /// The ignored outputs already reported.
    ignored: Vec<(Slot, [u8; NAME_LEN], Ignored)>,
}

impl Engine {
    /// An engine for a validated `cfg`, started at `now`.
    ///
    /// # Errors
    /// An instance name or law the controllers cannot be built for.
    pub fn new(
        cfg: &Config,
        opts: &SupervisorOptions,
        now: Duration,
    ) -> Result<Self, ConfigureError> {
        let arbiters = [
            SlotArbiter::new(cfg, Slot::Contact, &opts.contact_instance, opts.warm_ticks)?,
            SlotArbiter::new(cfg, Slot::Backlash, &opts.backlash_instance, opts.warm_ticks)?,
        ];
        let inline = if opts.inline_controllers {
            let laws = [
                Controller::new(cfg, Slot::Contact, cfg.laws.contact, &opts.contact_instance)?,
                Controller::new(cfg, Slot::Backlash, cfg.laws.backlash, &opts.backlash_instance)?,
            ];
            Some(Inline { initial: laws.clone(), laws })
        } else {
            None
        };
        Ok(Engine {
            cfg: cfg.clone(),
            core: SupervisorCore::new(cfg),
            arbiters,
            realtime: opts.realtime,
            failover_after: Duration::from_secs_f64(REALTIME_FAILOVER * cfg.timing.period_s),
            max_step: opts.max_swap_step_nm,
            a_nominal: cfg.model.backlash_rad,
            summary: SupervisorSummary::default(),
            deadline_misses: 0,
            last_tick: None,
            rate: Rate { since: now, ticks: 0, hz: 0.0 },
            started: now,
            refs: [None; REF_RING],
            next_sensor: None,
            pending: None,
            last_done: None,
            ended: false,
            out: Vec::with_capacity(16),
            inline,
            unsent_cycle: None,
            ignored: Vec::with_capacity(MAX_IGNORED_REPORTS),
        })
    }

    /// What the run did so far.
    pub fn summary(&self) -> SupervisorSummary {
        self.summary
    }

    /// Whether the plant flagged the end of the run and its last tick was answered.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// The last completed tick.
    pub fn last_tick(&self) -> Option<u64> {
        self.last_tick
    }

    /// Takes up a sensor sample.
    ///
    /// # Errors
    /// [`PeriodMismatch`] when its time is not `tick·Ts` of this configuration: every
    /// process must run the same one, or the reference and the discretised laws would
    /// silently desynchronise.
    pub fn on_sensor(&mut self, s: SensorSample) -> Result<(), PeriodMismatch> {
        let period_s = self.cfg.timing.period_s;
        let expected = s.tick as f64 * period_s;
        let drift = (s.t - expected).abs();
        if drift.is_nan() || drift > 1e-9 * expected.abs().max(1.0) {
            return Err(PeriodMismatch { tick: s.tick, t: s.t, period_s });
        }
        self.deadline_misses = self.deadline_misses.max(s.deadline_misses);
        if s.flags & FLAG_STALLED != 0 {
            // An injected miss burst deems this supervisor stalled at this tick: it never
            // read it (`plant-proc --misses`).
            return Ok(());
        }
        // A restarted plant counts from tick 0 again: start a new run — fresh mode machine
        // and estimators, no tick history — with the instances in charge.
        if s.tick == 0 && self.last_tick.is_some_and(|t| t > 0) {
            self.new_run();
        }
        match self.last_done {
            Some(a) if s.tick == a.tick => self.out.push(Output::Actuator(a)), // asked again
            Some(a) if s.tick < a.tick => {}
            _ => {
                if let Some(p) = self.pending.as_mut().filter(|p| s.tick > p.cycle.tick) {
                    // Realtime: its deadline passed. Once the loop runs, the tick is
                    // completed as late (so a silent instance is failed over whatever the
                    // wake-up timing); before the first tick went round, peers may still
                    // be starting and it is dropped.
                    if self.last_tick.is_some() {
                        p.overtaken = true;
                    } else {
                        self.pending = None;
                        self.summary.abandoned += 1;
                    }
                }
                if self.pending.as_ref().is_none_or(|p| s.tick != p.cycle.tick) {
                    self.next_sensor = Some(s);
                }
            }
        }
        Ok(())
    }

    /// Takes up a reference sample.
    pub fn on_reference(&mut self, r: ReferenceSample) {
        self.refs[(r.tick % REF_RING as u64) as usize] = Some(r);
    }

    /// Takes up a controller output (of any instance of `slot`, active or standby) from
    /// the publisher `origin`. One the arbiter does not know (a second process under a
    /// live instance's name, a wrong slot, a reserved name, a full registry) is ignored,
    /// with a `rejected` event the first time for each name and reason.
    pub fn on_control(&mut self, slot: Slot, c: &ControlSample, origin: u128) {
        let Err(why) = self.arbiters[slot as usize].observe(c, origin) else { return };
        let key = (slot, c.instance, why);
        if self.ignored.contains(&key) || self.ignored.len() >= MAX_IGNORED_REPORTS {
            return;
        }
        self.ignored.push(key);
        let name = decode_name(&c.instance);
        let tick = self.last_tick.map_or(0, |t| t + 1);
        let e = self.event(
            tick,
            EventKind::RejectedValue,
            c.u,
            format_args!("control/{}: output of {name:?} ignored: {why}", slot.name()),
        );
        tracing::warn!(tick = c.tick, detail = e.detail(), "unknown controller output");
    }

    /// Advances the schedule to `now` and returns what to publish, in order: a tick
    /// begun when its sensor and reference samples are both here and none is in
    /// flight; the tick in flight completed when both slots answered, or — once late —
    /// with the missing slot bridged or failed over; an overtaken tick dropped if even
    /// that is impossible; a lockstep retransmission of `cycle`.
    pub fn poll(&mut self, now: Duration) -> std::vec::Drain<'_, Output> {
        loop {
            self.begin_ready_tick(now);
            if !self.complete_pending(now) {
                break;
            }
        }
        // An inline tick still waiting (an instance in charge is a process): its cycle
        // must go out now.
        if let Some(c) = self.unsent_cycle.take() {
            self.out.push(Output::Cycle(c));
        }
        self.retransmit(now);
        self.out.drain(..)
    }

    /// How long the process may sleep before it must poll again when nothing arrives:
    /// realtime, until the pending tick's failover deadline; otherwise the retransmission
    /// period.
    pub fn timeout(&self, now: Duration) -> Duration {
        match self.pending.as_ref() {
            Some(p) if self.realtime => {
                self.failover_after.saturating_sub(now.saturating_sub(p.arrived)).max(MIN_WAIT)
            }
            // A sensor sample waits for its reference, which reference-proc sends ahead
            // without a notification: look again soon.
            None if self.next_sensor.is_some() => REFERENCE_POLL,
            _ => RETRANSMIT,
        }
    }

    /// The contact output of this tick if resolved, else of the last one.
    fn contact_u(&self, resolved: Option<ControlSample>) -> f64 {
        resolved.or_else(|| self.arbiters[0].last_output()).map_or(0.0, |c| c.u)
    }

    /// Queues an event, its detail formatted in place (no allocation); returns it.
    fn event(
        &mut self,
        tick: u64,
        kind: EventKind,
        value: f64,
        detail: std::fmt::Arguments<'_>,
    ) -> EventSample {
        let e = EventSample::formatted(tick, kind, value, detail);
        self.out.push(Output::Event(e));
        e
    }

    fn switched(&mut self, tick: u64, slot: Slot, kind: EventKind, s: &Switch) {
        let detail = format_args!("{}: {} -> {} (du {:.4} N*m)", slot.name(), s.from, s.to, s.du);
        let e = self.event(tick, kind, s.du, detail);
        tracing::warn!(tick, detail = e.detail(), "{}", kind.name());
    }

    fn new_run(&mut self) {
        self.core = SupervisorCore::new(&self.cfg);
        for arb in &mut self.arbiters {
            arb.new_run();
        }
        self.last_tick = None;
        self.refs = [None; REF_RING];
        self.pending = None;
        self.last_done = None;
        self.ended = false;
        self.unsent_cycle = None;
        if let Some(inline) = self.inline.as_mut() {
            inline.laws.clone_from(&inline.initial);
        }
        let what = "plant restarted at tick 0; new run";
        tracing::warn!("{what}");
        self.event(0, EventKind::Rejoined, 0.0, format_args!("{what}"));
    }

    /// Begins the next tick when nothing is in flight and both its samples are here.
    fn begin_ready_tick(&mut self, now: Duration) {
        if self.pending.is_some() {
            return;
        }
        let Some(s) = self.next_sensor else { return };
        let Some(r) = self.refs[(s.tick % REF_RING as u64) as usize].filter(|r| r.tick == s.tick)
        else {
            return;
        };
        self.next_sensor = None;
        let cycle = self.core.begin_tick(&s, &r);
        for arb in &mut self.arbiters {
            arb.shadow(&cycle);
        }
        if let Some(inline) = self.inline.as_mut() {
            // The same laws a controller-proc runs, on the same input, once per tick.
            let outs = inline.laws.each_mut().map(|law| law.update(&cycle));
            if let Some(c) = self.unsent_cycle.replace(cycle) {
                self.out.push(Output::Cycle(c));
            }
            for (slot, out) in Slot::ALL.into_iter().zip(outs) {
                self.on_control(slot, &out, INLINE_ORIGIN);
            }
        } else {
            self.out.push(Output::Cycle(cycle));
        }
        self.pending =
            Some(Pending { sensor: s, cycle, arrived: now, sent_at: now, overtaken: false });
    }

    /// Whether the tick in flight is late at `now`. Until the first tick has gone round
    /// peers may still be starting: no deadline but [`STARTUP_GRACE`], which covers an
    /// active instance that is named but never comes (a typo).
    fn late(&self, p: &Pending, now: Duration) -> bool {
        let waited = now.saturating_sub(p.arrived);
        if self.last_tick.is_none() {
            return waited >= STARTUP_GRACE;
        }
        p.overtaken || waited >= if self.realtime { self.failover_after } else { LOCKSTEP_FAILOVER }
    }

    /// Completes (or drops) the tick in flight if it can; true when it is gone.
    fn complete_pending(&mut self, now: Duration) -> bool {
        let Some(p) = self.pending else { return false };
        let tick = p.cycle.tick;
        let mut outputs = [self.arbiters[0].output_for(tick), self.arbiters[1].output_for(tick)];
        // What a switch's step is measured on: in contact the motor gets the contact
        // output alone; off contact the backlash output composed with it.
        let in_contact = p.cycle.mode == ModeCode::Contact as u8;
        if self.late(&p, now) {
            for slot in Slot::ALL {
                let i = slot as usize;
                // The contact output the backlash slot's step composes with (resolved first).
                let contact_u = (!in_contact).then(|| self.contact_u(outputs[0]));
                if outputs[i].is_none()
                    && let Some((out, switch)) =
                        self.arbiters[i].missed(tick, self.max_step, contact_u)
                {
                    outputs[i] = Some(out);
                    if let Some(s) = switch.filter(|s| s.from != s.to) {
                        self.summary.failovers += 1;
                        self.switched(tick, slot, EventKind::Failover, &s);
                    }
                }
            }
        }
        let [Some(c), Some(b)] = outputs else {
            if p.overtaken {
                // Not even the fallback could complete it: drop it, the newer tick goes on.
                self.pending = None;
                self.summary.abandoned += 1;
                return true;
            }
            return false;
        };
        let mut bridged = false;
        for (i, arb) in self.arbiters.iter_mut().enumerate() {
            if outputs[i].is_some_and(|o| arb.is_active(&o.instance)) {
                arb.answered();
            } else {
                bridged = true;
            }
        }
        let (mut act, events) = self.core.finish_tick(&p.cycle, Some(&c), Some(&b));
        // Flagged whenever an output other than the active instance's was applied (the
        // built-in fallback, or a standby bridging one missed tick).
        if bridged || self.arbiters.iter().any(SlotArbiter::on_fallback) {
            act.flags |= FLAG_FALLBACK;
        }
        self.out.push(Output::Actuator(act));
        if let Some(c) = self.unsent_cycle.take_if(|c| c.tick == tick) {
            self.out.push(Output::Cycle(c));
        }
        self.out.extend(events.iter().map(|e| Output::Event(*e)));
        if p.sensor.flags & FLAG_END_OF_RUN != 0 {
            self.ended = true;
            tracing::info!(tick = act.tick, "end of run");
        }
        self.last_done = Some(act);
        self.last_tick = Some(tick);
        for slot in Slot::ALL {
            let contact_u = (!in_contact).then_some(c.u);
            let promoted =
                self.arbiters[slot as usize].promote_from_fallback(tick, self.max_step, contact_u);
            if let Some(s) = promoted {
                self.summary.failovers += 1;
                self.switched(tick + 1, slot, EventKind::Failover, &s);
            }
        }
        for slot in Slot::ALL {
            for (name, stopped) in self.arbiters[slot as usize].liveness(tick).into_iter().flatten()
            {
                let name = decode_name(&name);
                let (kind, what) = if stopped {
                    (EventKind::PeerLost, "stopped answering")
                } else {
                    (EventKind::Rejoined, "answers again")
                };
                let detail = format_args!("control/{}: {name} {what}", slot.name());
                let e = self.event(tick, kind, 0.0, detail);
                tracing::info!(tick, detail = e.detail(), "{}", kind.name());
            }
        }
        self.summary.ticks += 1;
        if now.saturating_sub(self.rate.since) >= Duration::from_secs(1) {
            let ticks = self.summary.ticks - self.rate.ticks;
            let hz = ticks as f64 / (now - self.rate.since).as_secs_f64();
            self.rate = Rate { since: now, ticks: self.summary.ticks, hz };
        }
        self.pending = None;
        true
    }

    /// Lockstep (and realtime before the first tick): `cycle` again every [`RETRANSMIT`]
    /// while the tick waits, so start-up order does not matter and a lost wake-up cannot
    /// stall the loop.
    fn retransmit(&mut self, now: Duration) {
        let first = self.last_tick.is_none();
        if let Some(p) = self.pending.as_mut()
            && (!self.realtime || first)
            && now.saturating_sub(p.sent_at) >= RETRANSMIT
        {
            self.out.push(Output::Cycle(p.cycle));
            p.sent_at = now;
            self.summary.retransmissions += 1;
        }
    }

    /// Answers one operator command at a tick boundary.
    pub fn on_command(&mut self, req: &CommandRequest, now: Duration) -> CommandReply {
        let next = self.last_tick.map_or(0, |t| t + 1);
        let mut reply = self.status(now);
        match req.kind {
            COMMAND_SWAP => {
                let Some(slot) = Slot::ALL.get(req.slot as usize).copied() else {
                    reply.accepted = 0;
                    reply.reason = encode_name(&format!("unknown slot {}", req.slot));
                    return reply;
                };
                let target = decode_name(&req.target).to_string();
                let contact_u = self.arbiters[0].last_output().map_or(0.0, |c| c.u);
                reply.slot = slot as u32;
                reply.from = encode_name(self.arbiters[slot as usize].active_name());
                reply.to = req.target;
                reply.tick = next;
                match self.arbiters[slot as usize].swap(
                    &target,
                    self.last_tick.unwrap_or(0),
                    self.max_step,
                    contact_u,
                ) {
                    Ok(s) => {
                        reply.accepted = 1;
                        reply.du = s.du;
                        self.summary.swaps += 1;
                        self.switched(next, slot, EventKind::Swap, &s);
                    }
                    Err(e) => {
                        reply.accepted = 0;
                        reply.reason = encode_name(&e.to_string());
                        tracing::info!(%e, "swap refused");
                    }
                }
            }
            COMMAND_STATUS => {}
            other => {
                reply.accepted = 0;
                reply.reason = encode_name(&format!("unknown command kind {other}"));
            }
        }
        reply
    }

    /// The status reply (`lashctl status`) at `now`.
    pub fn status(&self, now: Duration) -> CommandReply {
        let gap = self.core.gap_estimate();
        let mut r = CommandReply {
            tick: self.last_tick.unwrap_or(0),
            uptime_s: now.saturating_sub(self.started).as_secs_f64(),
            rate_hz: self.rate.hz,
            deadline_misses: self.deadline_misses,
            failovers: self.summary.failovers,
            swaps: self.summary.swaps,
            a_estimate: gap.a,
            a_sigma: gap.a_sigma,
            a_nominal: self.a_nominal,
            accepted: 1,
            ..CommandReply::default()
        };
        let tick = self.last_tick.unwrap_or(0);
        let mut n = 0;
        for (i, arb) in self.arbiters.iter().enumerate() {
            r.active[i] = encode_name(arb.active_name());
            for s in arb.status(tick) {
                if n == REPLY_INSTANCES {
                    break;
                }
                r.instances[n] = encode_name(&s.name);
                r.instance_law[n] = s.law;
                r.instance_flags[n] = if i == 1 { INSTANCE_BACKLASH } else { 0 }
                    | if s.warm { INSTANCE_WARM } else { 0 }
                    | if s.active { INSTANCE_ACTIVE } else { 0 };
                n += 1;
            }
        }
        r
    }
}

#[cfg(test)]
mod tests {
    //! The engine on a manual clock: every `now` is given, so deadlines are exact.
    #![allow(clippy::unwrap_used)]

    use super::*;
    use lashless::analysis::sim::{
        DEFAULT_BACKLASH_INSTANCE, DEFAULT_CONTACT_INSTANCE, ReferenceSource,
    };
    use lashless::config::{LawKind, LawsSection};
    use lashless::control::arbiter::FALLBACK;
    use lashless::control::laws::Controller;
    use lashless::io::driver::{Driver, SimDriver};
    use lashless::io::ipc::WaitStrategy;

    const MS: Duration = Duration::from_millis(1);

    /// The engine with the real plant, reference and controllers of the nominal scenario
    /// around it, stepped by hand.
    struct Rig {
        engine: Engine,
        driver: SimDriver,
        reference: ReferenceSource,
        contact: Controller,
        backlash: Controller,
    }

    impl Rig {
        fn new(realtime: bool) -> Rig {
            Rig::with(realtime, Config::default())
        }

        fn with(realtime: bool, cfg: Config) -> Rig {
            Rig::shaped(realtime, cfg, false)
        }

        fn shaped(realtime: bool, cfg: Config, inline_controllers: bool) -> Rig {
            let opts = SupervisorOptions {
                namespace: "test".into(),
                contact_instance: DEFAULT_CONTACT_INSTANCE.into(),
                backlash_instance: DEFAULT_BACKLASH_INSTANCE.into(),
                realtime,
                warm_ticks: 50,
                max_swap_step_nm: 0.5,
                inline_controllers,
                wait: WaitStrategy::Event,
            };
            Rig {
                engine: Engine::new(&cfg, &opts, Duration::ZERO).unwrap(),
                driver: SimDriver::new(&cfg).unwrap(),
                reference: ReferenceSource::new(cfg.reference.signal().unwrap(), 1e-3),
                contact: Controller::new(&cfg, Slot::Contact, cfg.laws.contact, "contact-a")
                    .unwrap(),
                backlash: Controller::new(&cfg, Slot::Backlash, cfg.laws.backlash, "backlash-a")
                    .unwrap(),
            }
        }

        /// The plant's and the reference's samples of tick `k` arrive.
        fn samples(&mut self, k: u64) {
            self.engine.on_sensor(self.driver.sense(k)).unwrap();
            self.engine.on_reference(self.reference.sample(k));
        }

        fn poll(&mut self, now: Duration) -> Vec<Output> {
            self.engine.poll(now).collect()
        }

        /// The controllers answer `cycle`; `contact` false keeps the contact one silent.
        fn answer(&mut self, cycle: &CycleSample, contact: bool) {
            let c = self.contact.update(cycle);
            let b = self.backlash.update(cycle);
            if contact {
                self.engine.on_control(Slot::Contact, &c, 0);
            }
            self.engine.on_control(Slot::Backlash, &b, 0);
        }

        /// One whole tick at `now`, every peer answering; returns the actuator sample.
        fn tick(&mut self, k: u64, now: Duration) -> ActuatorSample {
            self.samples(k);
            let cycle = only_cycle(&self.poll(now));
            assert_eq!(cycle.tick, k);
            self.answer(&cycle, true);
            let act = actuator(&self.poll(now)).unwrap();
            self.driver.actuate(act.torque);
            act
        }
    }

    fn only_cycle(out: &[Output]) -> CycleSample {
        match out {
            [Output::Cycle(c)] => *c,
            other => panic!("expected one cycle sample, got {other:?}"),
        }
    }

    fn actuator(out: &[Output]) -> Option<ActuatorSample> {
        out.iter().find_map(|o| if let Output::Actuator(a) = o { Some(*a) } else { None })
    }

    fn events(out: &[Output], kind: EventKind) -> Vec<EventSample> {
        out.iter()
            .filter_map(|o| match o {
                Output::Event(e) if e.kind == kind as u32 => Some(*e),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_tick_begins_with_both_samples_completes_with_both_answers_and_is_resent_when_asked_again()
    {
        let mut rig = Rig::new(false);
        let s0 = rig.driver.sense(0);
        rig.engine.on_sensor(s0).unwrap();
        assert!(rig.poll(Duration::ZERO).is_empty(), "no reference yet: nothing begins");
        rig.engine.on_reference(rig.reference.sample(0));
        let cycle = only_cycle(&rig.poll(MS));
        assert_eq!(cycle.tick, 0);
        let c = rig.contact.update(&cycle);
        rig.engine.on_control(Slot::Contact, &c, 0);
        assert!(rig.poll(MS).is_empty(), "the backlash slot has not answered");
        let b = rig.backlash.update(&cycle);
        rig.engine.on_control(Slot::Backlash, &b, 0);
        let act = actuator(&rig.poll(MS)).unwrap();
        assert_eq!(act.tick, 0);
        assert_eq!(act.flags & FLAG_FALLBACK, 0);
        assert_eq!(rig.engine.last_tick(), Some(0));
        // The plant asks again (its sample crossed our answer): the same answer, no new tick.
        rig.engine.on_sensor(s0).unwrap();
        assert_eq!(rig.poll(2 * MS), vec![Output::Actuator(act)]);
        assert_eq!(rig.engine.summary().ticks, 1);
    }

    #[test]
    fn lockstep_retransmits_the_cycle_every_20_ms_and_bridges_a_silent_slot_after_250_ms() {
        let mut rig = Rig::new(false);
        for k in 0..60 {
            rig.tick(k, Duration::ZERO);
        }
        let t0 = Duration::from_secs(1);
        rig.samples(60);
        let cycle = only_cycle(&rig.poll(t0));
        rig.answer(&cycle, false);
        assert_eq!(rig.engine.timeout(t0), RETRANSMIT);
        // Polled every millisecond until the deadline: a retransmission every 20 ms, no answer.
        let mut resent = Vec::new();
        for ms in 1..250 {
            let out = rig.poll(t0 + ms * MS);
            assert!(actuator(&out).is_none(), "no actuator before the deadline ({ms} ms)");
            if !out.is_empty() {
                assert_eq!(out, vec![Output::Cycle(cycle)]);
                resent.push(ms);
            }
        }
        assert_eq!(resent, (1..=12).map(|i| 20 * i).collect::<Vec<u32>>());
        let out = rig.poll(t0 + LOCKSTEP_FAILOVER);
        let act = actuator(&out).unwrap();
        assert_eq!(act.tick, 60);
        assert_ne!(act.flags & FLAG_FALLBACK, 0, "bridged by the fallback");
        assert!(events(&out, EventKind::Failover).is_empty(), "a first miss switches nothing");
        assert_eq!(rig.engine.summary().retransmissions, 12);
        assert_eq!(LOCKSTEP_FAILOVER, 250 * MS, "the loop above assumes it");
    }

    #[test]
    fn realtime_bridges_a_silent_slot_at_three_quarters_of_a_period_and_fails_it_over_on_the_second()
     {
        let mut rig = Rig::new(true);
        for k in 0..60 {
            rig.tick(k, k as u32 * MS);
        }
        let deadline = Duration::from_secs_f64(REALTIME_FAILOVER * 1e-3);
        for (k, expect_failover) in [(60u64, false), (61, true)] {
            let t = k as u32 * MS;
            rig.samples(k);
            let cycle = only_cycle(&rig.poll(t));
            rig.answer(&cycle, false);
            assert_eq!(rig.engine.timeout(t), deadline);
            assert!(rig.poll(t + deadline - Duration::from_micros(1)).is_empty(), "no retransmit");
            let out = rig.poll(t + deadline);
            let act = actuator(&out).unwrap();
            rig.driver.actuate(act.torque);
            assert_ne!(act.flags & FLAG_FALLBACK, 0);
            let failovers = events(&out, EventKind::Failover);
            assert_eq!(failovers.len(), usize::from(expect_failover), "tick {k}: {failovers:?}");
        }
        let status = rig.engine.status(Duration::from_secs(1));
        assert_eq!(decode_name(&status.active[0]), FALLBACK);
        assert_eq!(rig.engine.summary().failovers, 1);
    }

    #[test]
    fn a_newer_sensor_sample_overtakes_the_pending_tick_which_completes_late_at_once() {
        let mut rig = Rig::new(true);
        for k in 0..10 {
            rig.tick(k, k as u32 * MS);
        }
        rig.samples(10);
        let cycle10 = only_cycle(&rig.poll(10 * MS));
        rig.answer(&cycle10, false);
        // Tick 11's sample arrives long before tick 10's deadline (a stalled wake-up).
        rig.samples(11);
        let out = rig.poll(10 * MS + Duration::from_micros(100));
        let act = actuator(&out).unwrap();
        assert_eq!(act.tick, 10, "completed at once, bridged");
        assert_ne!(act.flags & FLAG_FALLBACK, 0);
        let begun: Vec<u64> = out
            .iter()
            .filter_map(|o| if let Output::Cycle(c) = o { Some(c.tick) } else { None })
            .collect();
        assert_eq!(begun, vec![11], "then tick 11 begins");
        assert_eq!(rig.engine.summary().abandoned, 0);
    }

    #[test]
    fn before_the_first_tick_only_the_start_up_grace_is_a_deadline() {
        let mut rig = Rig::new(true);
        rig.samples(0);
        let cycle = only_cycle(&rig.poll(Duration::ZERO));
        // Realtime retransmits while nothing has gone round yet (peers may be starting).
        assert_eq!(rig.poll(RETRANSMIT), vec![Output::Cycle(cycle)]);
        assert!(actuator(&rig.poll(STARTUP_GRACE - MS)).is_none());
        rig.answer(&cycle, false);
        let act = actuator(&rig.poll(STARTUP_GRACE)).unwrap();
        assert_eq!(act.tick, 0);
        assert_ne!(act.flags & FLAG_FALLBACK, 0, "the named contact instance never came");
    }

    #[test]
    fn a_plant_restarting_at_tick_0_starts_a_new_run_with_a_rejoined_event() {
        let mut rig = Rig::new(false);
        for k in 0..5 {
            rig.tick(k, Duration::ZERO);
        }
        let mut fresh = Rig::new(false);
        rig.engine.on_sensor(fresh.driver.sense(0)).unwrap();
        rig.engine.on_reference(fresh.reference.sample(0));
        let out = rig.poll(MS);
        assert_eq!(events(&out, EventKind::Rejoined).len(), 1, "{out:?}");
        let cycle = out
            .iter()
            .find_map(|o| if let Output::Cycle(c) = o { Some(*c) } else { None })
            .unwrap();
        // The new run's first cycle is what a fresh supervisor would send, bit for bit.
        fresh.samples(0);
        assert_eq!(cycle, only_cycle(&fresh.poll(MS)));
        assert_eq!(rig.engine.last_tick(), None);
    }

    /// A 1 Hz sine: a traversal of the gap every half second.
    fn fast_config(contact: LawKind, backlash: LawKind) -> Config {
        let mut cfg = Config::default();
        cfg.reference.frequency_hz = 1.0;
        cfg.laws = LawsSection { contact, backlash };
        cfg
    }

    const LAW_PAIRS: [(LawKind, LawKind); 7] = [
        (LawKind::Linear, LawKind::Adaptive),
        (LawKind::Linear, LawKind::Paper),
        (LawKind::Linear, LawKind::None),
        (LawKind::PiP, LawKind::PiP),
        (LawKind::Inverse, LawKind::None),
        (LawKind::Linear, LawKind::PiP),
        (LawKind::Inverse, LawKind::Paper),
    ];

    /// What makes every failover bumpless: the built-in fallback runs the active's law
    /// from its handover state, so its output is the active's, bit for bit, on every tick
    /// of every mode, for every law.
    #[test]
    fn the_fallback_predicts_the_active_output_bit_for_bit_for_every_law_through_traversals() {
        for (contact, backlash) in LAW_PAIRS {
            let mut rig = Rig::with(false, fast_config(contact, backlash));
            let mut traversal_ticks = 0;
            for k in 0..2500 {
                rig.samples(k);
                let cycle = only_cycle(&rig.poll(Duration::ZERO));
                let c = rig.contact.update(&cycle);
                let b = rig.backlash.update(&cycle);
                if k > 0 {
                    for (slot, out) in [(Slot::Contact, c), (Slot::Backlash, b)] {
                        let arb = &rig.engine.arbiters[slot as usize];
                        let p = arb.prediction().unwrap();
                        assert!(arb.in_step(), "{contact:?}/{backlash:?} tick {k}");
                        assert_eq!(
                            (p.tick, p.u.to_bits(), p.contact_gain.to_bits(), p.law),
                            (k, out.u.to_bits(), out.contact_gain.to_bits(), out.law),
                            "{contact:?}/{backlash:?} {} at tick {k}",
                            slot.name()
                        );
                    }
                }
                rig.engine.on_control(Slot::Contact, &c, 0);
                rig.engine.on_control(Slot::Backlash, &b, 0);
                let act = actuator(&rig.poll(Duration::ZERO)).unwrap();
                traversal_ticks += u32::from(act.mode != ModeCode::Contact as u8);
                rig.driver.actuate(act.torque);
            }
            assert!(
                traversal_ticks > 50,
                "{contact:?}/{backlash:?}: {traversal_ticks} ticks off contact"
            );
        }
    }

    /// A realtime run in which the active backlash instance falls silent at `silent_from`
    /// (for good), with a standby `standby` beside it; returns the torques applied and the
    /// failover events.
    fn run_with_a_silent_backlash_instance(
        cfg: &Config,
        standby: Option<LawKind>,
        silent_from: u64,
        ticks: u64,
    ) -> (Vec<f64>, Vec<EventSample>) {
        let mut rig = Rig::with(true, cfg.clone());
        let mut b2 =
            standby.map(|law| Controller::new(cfg, Slot::Backlash, law, "backlash-b").unwrap());
        let (mut torques, mut failovers) = (Vec::new(), Vec::new());
        for k in 0..ticks {
            let t = k as u32 * MS;
            rig.samples(k);
            let cycle = only_cycle(&rig.poll(t));
            let c = rig.contact.update(&cycle);
            let b = rig.backlash.update(&cycle);
            rig.engine.on_control(Slot::Contact, &c, 0);
            if k < silent_from {
                rig.engine.on_control(Slot::Backlash, &b, 0);
            }
            if let Some(b2) = b2.as_mut() {
                rig.engine.on_control(Slot::Backlash, &b2.update(&cycle), 0);
            }
            let mut out = rig.poll(t);
            if actuator(&out).is_none() {
                out = rig.poll(t + Duration::from_secs_f64(REALTIME_FAILOVER * 1e-3));
            }
            failovers.extend(events(&out, EventKind::Failover));
            let act = actuator(&out).unwrap();
            rig.driver.actuate(act.torque);
            torques.push(act.torque);
        }
        (torques, failovers)
    }

    /// A stall mid-traversal: a failover must not step the torque. The standby of the same
    /// law takes over with the very torques the silent instance would have applied; one
    /// of another law, out of step mid-traversal, is passed over for the fallback, which
    /// is in step; either way the run is the undisturbed one, bit for bit.
    #[test]
    fn a_failover_mid_traversal_applies_the_torques_of_the_undisturbed_run_bit_for_bit() {
        for backlash in [LawKind::Paper, LawKind::Adaptive] {
            let cfg = fast_config(LawKind::Linear, backlash);
            let (undisturbed, none) =
                run_with_a_silent_backlash_instance(&cfg, None, u64::MAX, 1500);
            assert!(none.is_empty());
            // The first tick off contact after 0.4 s: the silence begins two ticks later.
            let mut rig = Rig::with(true, cfg.clone());
            let first = (0..1500u64)
                .find(|&k| {
                    let act = rig.tick(k, k as u32 * MS);
                    k > 400 && act.mode != ModeCode::Contact as u8
                })
                .unwrap();
            for (standby, to) in
                [(Some(backlash), "backlash-b"), (Some(LawKind::None), FALLBACK), (None, FALLBACK)]
            {
                let (torques, failovers) =
                    run_with_a_silent_backlash_instance(&cfg, standby, first + 2, 1500);
                let detail = decode_name(&failovers[0].detail).to_string();
                assert_eq!(failovers[0].tick, first + 3, "{detail}");
                assert!(detail.contains(&format!("-> {to} (du 0.0000")), "{detail}");
                // A standby of another law is promoted later, once its composed torque is
                // within the bound of the fallback's; until then the run is undisturbed.
                let same = failovers.get(1).map_or(torques.len(), |p| p.tick as usize);
                assert!(standby != Some(backlash) || same == torques.len(), "{failovers:?}");
                assert!(same > first as usize + 3);
                assert!(failovers.iter().all(|f| f.value.abs() <= 0.5), "{failovers:?}");
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&torques[..same]),
                    bits(&undisturbed[..same]),
                    "{backlash:?} → {standby:?}"
                );
            }
        }
    }

    /// Found by the CI: a slot on the fallback's safe law (here: the backlash instance
    /// came late, after the start-up grace) must be handed back in contact, where its
    /// output does not reach the motor, however far the laws' outputs differ.
    #[test]
    fn a_late_backlash_instance_takes_the_slot_from_the_safe_fallback_in_contact() {
        let mut rig = Rig::new(false);
        // Ticks 0 and 1 without it: bridged, then failed over to the fallback.
        for (k, begin, end) in [
            (0u64, Duration::ZERO, STARTUP_GRACE),
            (1, STARTUP_GRACE, STARTUP_GRACE + LOCKSTEP_FAILOVER),
        ] {
            rig.samples(k);
            let cycle = only_cycle(&rig.poll(begin));
            let c = rig.contact.update(&cycle);
            rig.engine.on_control(Slot::Contact, &c, 0);
            let act = actuator(&rig.poll(end)).unwrap();
            rig.driver.actuate(act.torque);
        }
        assert!(rig.engine.arbiters[1].on_fallback());
        let mut promoted = None;
        for k in 2..3000u64 {
            let act = rig.tick(k, Duration::ZERO);
            if promoted.is_none() && !rig.engine.arbiters[1].on_fallback() {
                promoted = Some((k, act.mode));
            }
        }
        let (k, mode) = promoted.expect("backlash-a never took the slot back");
        assert_eq!(mode, ModeCode::Contact as u8);
        assert!(k < 1000, "only at tick {k}");
        assert_eq!(decode_name(&rig.engine.status(Duration::ZERO).active[1]), "backlash-a");
    }

    /// reference-proc sends θr(k+1) without a notification: a sensor sample that came
    /// before its reference is looked at again within REFERENCE_POLL, in both clocks,
    /// and the tick begins as soon as the reference is there.
    #[test]
    fn a_sensor_sample_waiting_for_its_reference_is_looked_at_again_soon() {
        for realtime in [false, true] {
            let mut rig = Rig::new(realtime);
            let now = Duration::from_millis(1);
            rig.engine.on_sensor(rig.driver.sense(0)).unwrap();
            assert!(rig.poll(now).is_empty(), "no tick without θr(0)");
            assert_eq!(rig.engine.timeout(now), REFERENCE_POLL, "realtime {realtime}");
            rig.engine.on_reference(rig.reference.sample(0));
            assert_eq!(only_cycle(&rig.poll(now)).tick, 0);
            assert_ne!(rig.engine.timeout(now), REFERENCE_POLL, "realtime {realtime}");
        }
    }

    #[test]
    fn a_sensor_sample_at_another_period_is_refused_naming_both() {
        let mut rig = Rig::new(false);
        let mut s = rig.driver.sense(10);
        s.t = 10.0 * 2e-3;
        let e = rig.engine.on_sensor(s).unwrap_err();
        assert_eq!(e, PeriodMismatch { tick: 10, t: 0.02, period_s: 1e-3 });
        assert!(e.to_string().contains("timing.period_s = 0.001"), "{e}");
    }

    #[test]
    fn inline_controllers_complete_a_tick_in_one_poll_and_publish_the_actuator_before_the_cycle() {
        // Beside it, the four-hop engine answered by hand by the same laws, on the same
        // samples: the same torque bit for bit.
        let mut rig = Rig::shaped(true, Config::default(), true);
        let mut hops = Rig::new(true);
        for k in 0..300u64 {
            let now = MS * k as u32;
            let (s, r) = (rig.driver.sense(k), rig.reference.sample(k));
            for e in [&mut rig.engine, &mut hops.engine] {
                e.on_sensor(s).unwrap();
                e.on_reference(r);
            }
            let out = rig.poll(now);
            let (act, cycle) = match out.as_slice() {
                [Output::Actuator(a), Output::Cycle(c), ..] => (*a, *c),
                other => panic!("tick {k}: expected actuator then cycle, got {other:?}"),
            };
            assert_eq!((act.tick, cycle.tick), (k, k));
            assert_eq!(act.flags & FLAG_FALLBACK, 0, "tick {k}: the inline instances answered");
            let hop_cycle = only_cycle(&hops.poll(now));
            assert_eq!(hop_cycle, cycle, "tick {k}");
            hops.answer(&hop_cycle, true);
            let expected = actuator(&hops.poll(now)).unwrap();
            assert_eq!(act, expected, "tick {k}");
            rig.driver.actuate(act.torque);
        }
        assert_eq!(rig.engine.summary().ticks, 300);
    }
}
