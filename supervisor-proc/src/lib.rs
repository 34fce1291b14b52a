//! supervisor-proc: the paper's supervisory controller (§3.4) as a process.
//!
//! Per tick: take `sensor(k)` and `reference(k)`, run [`SupervisorCore::begin_tick`]
//! and publish `cycle(k)`; collect `control/contact(k)` and `control/backlash(k)` from
//! every instance (the active ones and the hot standbys); run
//! [`SupervisorCore::finish_tick`] on the active outputs and publish `actuator(k)` and
//! any events. Between ticks it serves the `command` channel (swap, status).
//!
//! - lockstep: while an active output is missing, `cycle(k)` is re-sent every
//!   [`RETRANSMIT`]; after [`LOCKSTEP_FAILOVER`] without it the slot fails over.
//! - realtime: an active output missing [`REALTIME_FAILOVER`] of a period after
//!   `sensor(k)` arrived is bridged (a second miss in a row fails the slot over), early
//!   enough that the command still makes the plant's deadline at t_{k+1}. A newer
//!   sensor sample ends the wait for an older tick at once.
//!
//! Failover takes a warm standby of the slot (one that answered each of the last W
//! ticks), else the supervisor's built-in fallback (the contact controller alone), which
//! runs in shadow every tick and is therefore always warm.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use lashless::arbiter::{SlotArbiter, Switch};
use lashless::args::ClockMode;
use lashless::config::Config;
use lashless::ipc::{self, Endpoint, LOOP_BUFFER, PeerWatch, Upstream};
use lashless::runtime::{Clock, RETRANSMIT, RunError, stopped};
use lashless::supervisor::SupervisorCore;
use lashless::topics;
use lashless::wire::{
    ActuatorSample, COMMAND_STATUS, COMMAND_SWAP, CommandReply, CommandRequest, ControlSample,
    CycleSample, EventKind, EventSample, FLAG_END_OF_RUN, FLAG_FALLBACK, FLAG_STALLED,
    INSTANCE_ACTIVE, INSTANCE_BACKLASH, INSTANCE_WARM, REPLY_INSTANCES, ReferenceSample,
    SensorSample, Slot, decode_name, encode_name,
};

// The arbiter tracks every instance the control topics admit.
const _: () = assert!(lashless::ipc::MAX_PUBLISHERS <= lashless::arbiter::MAX_INSTANCES);

/// How long lockstep waits for an active output before failing the slot over: long
/// enough that a descheduled controller on a busy 2-core machine is not mistaken for a
/// dead one, short enough that a crash costs a fraction of a second.
pub const LOCKSTEP_FAILOVER: Duration = Duration::from_millis(250);

/// Fraction of a period after `sensor(k)` arrived at which a missing active output is
/// bridged: it leaves a quarter period (250 µs at 1 kHz) for composing and the actuator
/// hop, while a controller woken late on a busy machine still counts.
pub const REALTIME_FAILOVER: f64 = 0.75;

/// How long the first tick waits for the named active instances before failing over.
pub const STARTUP_GRACE: Duration = Duration::from_secs(5);

/// Options beyond the run configuration.
#[derive(Debug, Clone)]
pub struct SupervisorOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Active instance of the contact slot at start.
    pub contact_instance: String,
    /// Active instance of the backlash slot at start.
    pub backlash_instance: String,
    /// Whether the plant runs on the wall clock (sets the failover deadline).
    pub realtime: bool,
    /// W: ticks of finite output that make an instance warm.
    pub warm_ticks: u32,
    /// Largest torque step a swap may cause, N·m.
    pub max_swap_step_nm: f64,
    /// How to wait for samples.
    pub wait: ipc::WaitStrategy,
}

/// What a finished run reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SupervisorSummary {
    /// Ticks completed (actuator published).
    pub ticks: u64,
    /// Ticks abandoned because a newer sensor sample arrived first.
    pub abandoned: u64,
    /// `cycle` retransmissions.
    pub retransmissions: u64,
    /// Failovers (to a standby or to the fallback).
    pub failovers: u64,
    /// Operator swaps done.
    pub swaps: u64,
}

const REF_RING: usize = 64;

struct Pending {
    sensor: SensorSample,
    cycle: CycleSample,
    arrived: Duration,
    sent_at: Duration,
    /// A newer sensor sample arrived before this tick was complete: its deadline has
    /// passed, whatever the timers say.
    overtaken: bool,
}

struct Supervisor<'a> {
    core: SupervisorCore,
    arbiters: [SlotArbiter; 2],
    events_tx: &'a ipc::Sender<EventSample>,
    summary: SupervisorSummary,
    deadline_misses: u64,
    last_tick: Option<u64>,
    rate: (Duration, u64, f64),
    started: Duration,
    max_step: f64,
    /// The nominal half gap the controllers assume (`model.backlash_rad`), rad, for the
    /// status reply.
    a_nominal: f64,
}

impl Supervisor<'_> {
    fn event(&self, tick: u64, kind: EventKind, value: f64, detail: &str) {
        let _ = self.events_tx.send(EventSample::new(tick, kind, value, detail));
    }

    fn switched(&mut self, tick: u64, slot: Slot, kind: EventKind, s: &Switch) {
        let detail = format!("{}: {} -> {} (du {:.4} N*m)", slot.name(), s.from, s.to, s.du);
        tracing::warn!(tick, %detail, "{}", kind.name());
        self.event(tick, kind, s.du, &detail);
    }

    /// Answers one operator command at a tick boundary.
    fn command(&mut self, req: &CommandRequest, now: Duration) -> CommandReply {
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

    fn status(&self, now: Duration) -> CommandReply {
        let gap = self.core.gap_estimate();
        let mut r = CommandReply {
            tick: self.last_tick.unwrap_or(0),
            uptime_s: (now - self.started).as_secs_f64(),
            rate_hz: self.rate.2,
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

/// Runs the supervisor until the plant ends the run, the plant is lost, or `stop`.
pub fn run(
    cfg: &Config,
    opts: &SupervisorOptions,
    clock: &dyn Clock,
    stop: &AtomicBool,
) -> Result<SupervisorSummary, RunError> {
    cfg.validate()?;
    let bad = |e: lashless::control::ConfigureError| RunError::BadInput(e.to_string());
    let arbiters = [
        SlotArbiter::new(cfg, Slot::Contact, &opts.contact_instance, opts.warm_ticks)
            .map_err(bad)?,
        SlotArbiter::new(cfg, Slot::Backlash, &opts.backlash_instance, opts.warm_ticks)
            .map_err(bad)?,
    ];
    let ep = Endpoint::open(&opts.namespace, "supervisor")?;
    let sensor = ep.topic::<SensorSample>(topics::SENSOR)?;
    let sensor_rx = sensor.receiver(LOOP_BUFFER)?;
    let reference = ep.topic::<ReferenceSample>(topics::REFERENCE)?;
    let reference_rx = reference.receiver(LOOP_BUFFER)?;
    let control_rx = [
        ep.topic::<ControlSample>(topics::control(Slot::Contact))?.receiver(LOOP_BUFFER)?,
        ep.topic::<ControlSample>(topics::control(Slot::Backlash))?.receiver(LOOP_BUFFER)?,
    ];
    let cycle_tx = ep.topic::<CycleSample>(topics::CYCLE)?.sender()?;
    let actuator_tx = ep.topic::<ActuatorSample>(topics::ACTUATOR)?.sender()?;
    let events_tx = ep.topic::<EventSample>(topics::EVENTS)?.sender()?;
    let commands = ep.command_service()?;
    let server = commands.server_builder().create().map_err(|e| {
        RunError::Runtime(format!(
            "serving the command channel (is another supervisor running?): {e:?}"
        ))
    })?;
    let waiter = ipc::Waiter::new(opts.wait)?;
    let _g = [
        waiter.attach(sensor_rx.listener())?,
        waiter.attach(reference_rx.listener())?,
        waiter.attach(control_rx[0].listener())?,
        waiter.attach(control_rx[1].listener())?,
        waiter.attach_timer()?,
    ];
    let period = cfg.timing.period_s;
    let failover_after = Duration::from_secs_f64(REALTIME_FAILOVER * period);
    let started = clock.now();
    let mut sup = Supervisor {
        core: SupervisorCore::new(cfg),
        arbiters,
        events_tx: &events_tx,
        summary: SupervisorSummary::default(),
        deadline_misses: 0,
        last_tick: None,
        rate: (started, 0, 0.0),
        started,
        max_step: opts.max_swap_step_nm,
        a_nominal: cfg.model.backlash_rad,
    };
    let mut refs: [Option<ReferenceSample>; REF_RING] = [None; REF_RING];
    let mut next_sensor: Option<SensorSample> = None;
    let mut pending: Option<Pending> = None;
    let mut last_done: Option<ActuatorSample> = None;
    let mut ended = false;
    let mut watch = PeerWatch::new();
    tracing::info!(namespace = %opts.namespace, contact = %opts.contact_instance, backlash = %opts.backlash_instance, realtime = opts.realtime, "supervisor running");
    loop {
        if stopped(stop) {
            tracing::info!("stop requested");
            break;
        }
        let now = clock.now();
        while let Some(s) = sensor_rx.try_recv()? {
            watch.saw_data();
            // Every process must run the same configuration: a plant at another period
            // would silently desynchronise the reference and the discretised laws.
            let expected = s.tick as f64 * period;
            let drift = (s.t - expected).abs();
            if drift.is_nan() || drift > 1e-9 * expected.abs().max(1.0) {
                return Err(RunError::Runtime(format!(
                    "supervisor-proc: sensor tick {} has t = {} s but this supervisor runs at timing.period_s = {period} s; give every process the same --config",
                    s.tick, s.t
                )));
            }
            sup.deadline_misses = sup.deadline_misses.max(s.deadline_misses);
            if s.flags & FLAG_STALLED != 0 {
                // An injected miss burst deems this supervisor stalled at this tick: it
                // never read it (`plant-proc --misses`).
                continue;
            }
            // A restarted plant counts from tick 0 again: start a new run — fresh mode
            // machine and estimators, no tick history — with the instances in charge.
            if s.tick == 0 && sup.last_tick.is_some_and(|t| t > 0) {
                sup.core = SupervisorCore::new(cfg);
                for arb in &mut sup.arbiters {
                    arb.new_run();
                }
                sup.last_tick = None;
                refs = [None; REF_RING];
                pending = None;
                last_done = None;
                ended = false;
                let what = "plant restarted at tick 0; new run";
                tracing::warn!("{what}");
                sup.event(0, EventKind::Rejoined, 0.0, what);
            }
            match last_done {
                Some(a) if s.tick == a.tick => actuator_tx.send(a)?, // the plant asked again
                Some(a) if s.tick < a.tick => {}
                _ => {
                    if let Some(p) = pending.as_mut().filter(|p| s.tick > p.cycle.tick) {
                        // Realtime: its deadline passed. Once the loop runs, the tick is
                        // completed as late below (so a silent instance is failed over
                        // whatever the wake-up timing); before the first tick went round,
                        // peers may still be starting and it is dropped.
                        if sup.last_tick.is_some() {
                            p.overtaken = true;
                        } else {
                            pending = None;
                            sup.summary.abandoned += 1;
                        }
                    }
                    if pending.as_ref().is_none_or(|p| s.tick != p.cycle.tick) {
                        next_sensor = Some(s);
                    }
                }
            }
        }
        while let Some(r) = reference_rx.try_recv()? {
            refs[(r.tick % REF_RING as u64) as usize] = Some(r);
        }
        // A controller's broken connection must not end the motor's supervisor: log it
        // (the arbiter fails that instance over) and carry on.
        for (i, rx) in control_rx.iter().enumerate() {
            loop {
                match rx.try_recv() {
                    Ok(Some(c)) => sup.arbiters[i].observe(&c),
                    Ok(None) => break,
                    Err(e) => {
                        tracing::warn!(%e, "receiving controller outputs failed");
                        break;
                    }
                }
            }
        }
        // Operator commands are served at every wake-up. A swap takes effect with the
        // first tick not yet completed (the reply's `tick`): its output is taken from the
        // new active instance, which, being warm, computes every tick anyway.
        loop {
            match server.receive() {
                Ok(Some(req)) => {
                    let reply = sup.command(req.payload(), now);
                    let _ = req.send_copy(reply);
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = ?e, "command channel");
                    break;
                }
            }
        }
        if pending.is_none()
            && let Some(s) = next_sensor
            && let Some(r) = refs[(s.tick % REF_RING as u64) as usize].filter(|r| r.tick == s.tick)
        {
            next_sensor = None;
            let cycle = sup.core.begin_tick(&s, &r);
            cycle_tx.send(cycle)?;
            for arb in &mut sup.arbiters {
                arb.shadow(&cycle);
            }
            pending =
                Some(Pending { sensor: s, cycle, arrived: now, sent_at: now, overtaken: false });
        }
        if let Some(p) = pending.as_ref() {
            let tick = p.cycle.tick;
            // Until the first tick has gone round, peers may still be starting: no deadline.
            // A start-up grace of STARTUP_GRACE covers an active instance that is named
            // but never comes (a typo): then the slot fails over like any other.
            let late = if sup.last_tick.is_some() {
                p.overtaken
                    || now - p.arrived
                        >= if opts.realtime { failover_after } else { LOCKSTEP_FAILOVER }
            } else {
                now - p.arrived >= STARTUP_GRACE
            };
            let mut outputs = [sup.arbiters[0].output_for(tick), sup.arbiters[1].output_for(tick)];
            if late {
                for (i, slot) in Slot::ALL.iter().enumerate() {
                    if outputs[i].is_none()
                        && let Some((out, switch)) = sup.arbiters[i].missed(tick)
                    {
                        outputs[i] = Some(out);
                        if let Some(s) = switch.filter(|s| s.from != s.to) {
                            sup.summary.failovers += 1;
                            sup.switched(tick, *slot, EventKind::Failover, &s);
                        }
                    }
                }
            }
            if let [Some(c), Some(b)] = outputs {
                let mut bridged = false;
                for (i, arb) in sup.arbiters.iter_mut().enumerate() {
                    if outputs[i].is_some_and(|o| arb.is_active(&o.instance)) {
                        arb.answered();
                    } else {
                        bridged = true;
                    }
                }
                let (mut act, events) = sup.core.finish_tick(&p.cycle, Some(&c), Some(&b));
                // Flagged whenever an output other than the active instance's was applied
                // (the built-in fallback, or a standby bridging one missed tick).
                if bridged || sup.arbiters.iter().any(SlotArbiter::on_fallback) {
                    act.flags |= FLAG_FALLBACK;
                }
                actuator_tx.send(act)?;
                for e in events.iter() {
                    let _ = events_tx.send(*e);
                }
                if p.sensor.flags & FLAG_END_OF_RUN != 0 {
                    ended = true;
                    tracing::info!(tick = act.tick, "end of run");
                }
                last_done = Some(act);
                sup.last_tick = Some(tick);
                for slot in Slot::ALL {
                    if let Some(s) = sup.arbiters[slot as usize].promote_from_fallback(tick) {
                        sup.summary.failovers += 1;
                        sup.switched(tick + 1, slot, EventKind::Failover, &s);
                    }
                }
                sup.summary.ticks += 1;
                let (t0, n0, _) = sup.rate;
                if now - t0 >= Duration::from_secs(1) {
                    sup.rate = (
                        now,
                        sup.summary.ticks,
                        (sup.summary.ticks - n0) as f64 / (now - t0).as_secs_f64(),
                    );
                }
                pending = None;
                continue;
            }
        }
        if pending.as_ref().is_some_and(|p| p.overtaken) {
            // Not even the fallback could complete it: drop it, the newer tick goes on.
            pending = None;
            sup.summary.abandoned += 1;
            continue;
        }
        if let Some(p) = pending.as_mut()
            && (!opts.realtime || sup.last_tick.is_none())
            && now - p.sent_at >= RETRANSMIT
        {
            cycle_tx.send(p.cycle)?;
            p.sent_at = now;
            sup.summary.retransmissions += 1;
        }
        match watch.follow(&ep, &sensor, now, ended, opts.realtime) {
            Upstream::Left => tracing::warn!("the plant is gone; waiting for it to rejoin"),
            Upstream::Ended => {
                tracing::info!(?sup.summary, "plant finished the run; supervisor exits");
                return Ok(sup.summary);
            }
            Upstream::Lost => {
                return Err(RunError::Runtime(format!(
                    "supervisor-proc: the plant is gone (no publisher on `sensor` in namespace {:?}); stopping",
                    ep.namespace()
                )));
            }
            Upstream::Alive | Upstream::Back | Upstream::Waiting => {}
        }
        let wait = match pending.as_ref() {
            Some(p) if opts.realtime => {
                failover_after.saturating_sub(now - p.arrived).max(Duration::from_micros(20))
            }
            _ => RETRANSMIT,
        };
        waiter.wait(wait, || {
            sensor_rx.has_samples()
                || control_rx.iter().any(ipc::Receiver::has_samples)
                || reference_rx.has_samples()
        })?;
    }
    Ok(sup.summary)
}

/// Command line of supervisor-proc.
#[derive(Debug, clap::Parser)]
#[command(
    name = "supervisor-proc",
    version,
    about = "Lashless supervisor: mode estimation and switching (§3.4), arbitration, failover, safety and the command channel."
)]
pub struct Args {
    #[command(flatten)]
    pub common: lashless::args::CommonArgs,
    /// Active instance of the contact slot at start.
    #[arg(long, default_value = lashless::sim::DEFAULT_CONTACT_INSTANCE, value_name = "NAME")]
    pub contact_instance: String,
    /// Active instance of the backlash slot at start.
    #[arg(long, default_value = lashless::sim::DEFAULT_BACKLASH_INSTANCE, value_name = "NAME")]
    pub backlash_instance: String,
    /// |Tm| limit, N·m (overrides supervisor.torque_limit_nm).
    #[arg(long, value_name = "NM", allow_negative_numbers = true)]
    pub torque_limit: Option<f64>,
    /// The plant's clock: `realtime` bridges a silent slot 0.75 of a period after the sensor sample, `lockstep` after 250 ms.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
    /// W: consecutive ticks of finite output that make an instance warm (eligible for swap and failover).
    #[arg(long, default_value_t = 50, value_name = "TICKS")]
    pub warm_ticks: u32,
    /// Largest torque step |Δu| a swap may cause, N·m.
    #[arg(long, default_value_t = 0.5, value_name = "NM", allow_negative_numbers = true)]
    pub max_swap_step: f64,
}

/// Resolves the command line and runs.
pub fn main_with(args: Args, stop: &AtomicBool) -> Result<SupervisorSummary, RunError> {
    let mut cfg = args.common.load()?;
    if let Some(l) = args.torque_limit {
        cfg.supervisor.torque_limit_nm = l;
    }
    cfg.validate()?;
    if !(args.max_swap_step.is_finite() && args.max_swap_step >= 0.0) {
        return Err(RunError::BadInput(format!(
            "--max-swap-step {} is invalid: use N·m >= 0",
            args.max_swap_step
        )));
    }
    let opts = SupervisorOptions {
        wait: args.common.wait_strategy()?,
        namespace: args.common.namespace,
        contact_instance: args.contact_instance,
        backlash_instance: args.backlash_instance,
        realtime: args.clock == ClockMode::Realtime,
        warm_ticks: args.warm_ticks.max(1),
        max_swap_step_nm: args.max_swap_step,
    };
    run(&cfg, &opts, &lashless::runtime::SystemClock::default(), stop)
}
