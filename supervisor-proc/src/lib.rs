//! supervisor-proc: the paper's supervisory controller (§3.4) as a process.
//!
//! Per tick: take `sensor(k)` and `reference(k)`, run [`SupervisorCore::begin_tick`]
//! and publish `cycle(k)`; collect `control/contact(k)` and `control/backlash(k)` from
//! the active instances; run [`SupervisorCore::finish_tick`] and publish `actuator(k)`
//! and any events. While outputs are missing, `cycle(k)` is re-sent every
//! [`RETRANSMIT`] (controllers answer a repeated tick with their stored output). If a
//! newer sensor sample arrives first (realtime: the deadline passed), the pending tick
//! is abandoned and the plant's deadline handling applies.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use lashless::config::Config;
use lashless::ipc::{self, Endpoint, LOOP_BUFFER, PeerWatch};
use lashless::runtime::{Clock, RETRANSMIT, RunError, stopped};
use lashless::supervisor::SupervisorCore;
use lashless::topics;
use lashless::wire::{
    ActuatorSample, ControlSample, CycleSample, EventKind, EventSample, FLAG_END_OF_RUN, NAME_LEN,
    ReferenceSample, SensorSample, Slot, decode_name, encode_name,
};

/// Options beyond the run configuration.
#[derive(Debug, Clone)]
pub struct SupervisorOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Active instance of the contact slot.
    pub contact_instance: String,
    /// Active instance of the backlash slot.
    pub backlash_instance: String,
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
}

const REF_RING: usize = 64;

struct Pending {
    sensor: SensorSample,
    cycle: CycleSample,
    contact: Option<ControlSample>,
    backlash: Option<ControlSample>,
    sent_at: Duration,
    first_sent_at: Duration,
    warned: bool,
}

/// Runs the supervisor until the plant ends the run, a peer is lost, or `stop`.
pub fn run(
    cfg: &Config,
    opts: &SupervisorOptions,
    clock: &dyn Clock,
    stop: &AtomicBool,
) -> Result<SupervisorSummary, RunError> {
    cfg.validate()?;
    let ep = Endpoint::open(&opts.namespace, "supervisor")?;
    let sensor = ep.topic::<SensorSample>(topics::SENSOR)?;
    let sensor_rx = sensor.receiver(LOOP_BUFFER)?;
    let reference = ep.topic::<ReferenceSample>(topics::REFERENCE)?;
    let reference_rx = reference.receiver(LOOP_BUFFER)?;
    let contact = ep.topic::<ControlSample>(topics::control(Slot::Contact))?;
    let contact_rx = contact.receiver(LOOP_BUFFER)?;
    let backlash = ep.topic::<ControlSample>(topics::control(Slot::Backlash))?;
    let backlash_rx = backlash.receiver(LOOP_BUFFER)?;
    let cycle_tx = ep.topic::<CycleSample>(topics::CYCLE)?.sender()?;
    let actuator_tx = ep.topic::<ActuatorSample>(topics::ACTUATOR)?.sender()?;
    let events_tx = ep.topic::<EventSample>(topics::EVENTS)?.sender()?;
    let waitset = ipc::waitset()?;
    let attach = |l| {
        waitset
            .attach_notification(l)
            .map_err(|e| RunError::Runtime(format!("attaching a listener: {e:?}")))
    };
    let _g = [
        attach(sensor_rx.listener())?,
        attach(reference_rx.listener())?,
        attach(contact_rx.listener())?,
        attach(backlash_rx.listener())?,
    ];
    let active: [[u8; NAME_LEN]; 2] =
        [encode_name(&opts.contact_instance), encode_name(&opts.backlash_instance)];
    let mut core = SupervisorCore::new(cfg);
    let mut refs: [Option<ReferenceSample>; REF_RING] = [None; REF_RING];
    let mut next_sensor: Option<SensorSample> = None;
    let mut pending: Option<Pending> = None;
    let mut last_done: Option<(u64, ActuatorSample)> = None;
    let mut ended = false;
    let mut watch = PeerWatch::new();
    let mut watch_inputs = [PeerWatch::new(), PeerWatch::new(), PeerWatch::new()];
    let period = cfg.timing.period_s;
    let mut summary = SupervisorSummary::default();
    tracing::info!(namespace = %opts.namespace, contact = %opts.contact_instance, backlash = %opts.backlash_instance, "supervisor running");
    loop {
        if stopped(stop) {
            tracing::info!("stop requested");
            break;
        }
        while let Some(s) = sensor_rx.try_recv()? {
            watch.saw_data();
            // Every process must run the same configuration: a plant at another period
            // would silently desynchronise the reference and the discretised laws.
            let expected = s.tick as f64 * period;
            if (s.t - expected).abs() > 1e-9 * expected.abs().max(1.0) {
                return Err(RunError::Runtime(format!(
                    "supervisor-proc: sensor tick {} has t = {} s but this supervisor runs at timing.period_s = {period} s; give every process the same --config",
                    s.tick, s.t
                )));
            }
            match last_done {
                Some((t, a)) if s.tick == t => actuator_tx.send(a)?, // the plant asked again
                Some((t, _)) if s.tick < t => {}
                _ => {
                    if pending.as_ref().is_some_and(|p| s.tick > p.cycle.tick) {
                        pending = None; // realtime: its deadline passed
                        summary.abandoned += 1;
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
        for (slot, rx) in [(0usize, &contact_rx), (1, &backlash_rx)] {
            while let Some(c) = rx.try_recv()? {
                if let Some(p) = pending.as_mut()
                    && c.tick == p.cycle.tick
                    && c.instance == active[slot]
                {
                    if slot == 0 { p.contact = Some(c) } else { p.backlash = Some(c) }
                }
            }
        }
        let now = clock.now();
        if pending.is_none()
            && let Some(s) = next_sensor
            && let Some(r) = refs[(s.tick % REF_RING as u64) as usize].filter(|r| r.tick == s.tick)
        {
            next_sensor = None;
            let cycle = core.begin_tick(&s, &r);
            cycle_tx.send(cycle)?;
            pending = Some(Pending {
                sensor: s,
                cycle,
                contact: None,
                backlash: None,
                sent_at: now,
                first_sent_at: now,
                warned: false,
            });
        }
        if let Some(p) = pending.as_ref()
            && p.contact.is_some()
            && p.backlash.is_some()
        {
            let (act, events) = core.finish_tick(&p.cycle, p.contact.as_ref(), p.backlash.as_ref());
            actuator_tx.send(act)?;
            for e in events.iter() {
                let _ = events_tx.send(*e);
            }
            if p.sensor.flags & FLAG_END_OF_RUN != 0 {
                ended = true;
                tracing::info!(tick = act.tick, "end of run");
            }
            last_done = Some((act.tick, act));
            summary.ticks += 1;
            pending = None;
            continue;
        }
        if let Some(p) = pending.as_mut()
            && now - p.sent_at >= RETRANSMIT
        {
            cycle_tx.send(p.cycle)?;
            p.sent_at = now;
            summary.retransmissions += 1;
            if !p.warned && now - p.first_sent_at > Duration::from_secs(2) {
                p.warned = true;
                let missing: Vec<&str> = [(p.contact.is_none(), 0), (p.backlash.is_none(), 1)]
                    .iter()
                    .filter(|(m, _)| *m)
                    .map(|(_, i)| decode_name(&active[*i]))
                    .collect();
                tracing::warn!(
                    tick = p.cycle.tick,
                    ?missing,
                    "still waiting for controller outputs"
                );
                let detail = format!("waiting for {}", missing.join(", "));
                let _ = events_tx.send(EventSample::new(
                    p.cycle.tick,
                    EventKind::RejectedValue,
                    f64::NAN,
                    &detail,
                ));
            }
        }
        let lost = [
            ("reference", watch_inputs[0].gone(&ep, &reference, now)),
            ("contact controller", watch_inputs[1].gone(&ep, &contact, now)),
            ("backlash controller", watch_inputs[2].gone(&ep, &backlash, now)),
        ];
        if !ended && let Some((who, _)) = lost.iter().find(|(_, gone)| *gone) {
            let detail = format!("the {who} is gone");
            let _ = events_tx.send(EventSample::new(
                summary.ticks,
                EventKind::PeerLost,
                f64::NAN,
                &detail,
            ));
            return Err(RunError::Runtime(format!(
                "supervisor-proc: {detail} (no publisher left in namespace {:?}); stopping",
                ep.namespace()
            )));
        }
        if watch.gone(&ep, &sensor, now) {
            if ended {
                tracing::info!(?summary, "plant finished the run; supervisor exits");
                return Ok(summary);
            }
            return Err(RunError::Runtime(format!(
                "supervisor-proc: the plant is gone (no publisher on `sensor` in namespace {:?}); stopping",
                ep.namespace()
            )));
        }
        ipc::wait(&waitset, RETRANSMIT)?;
    }
    Ok(summary)
}

/// Command line of supervisor-proc.
#[derive(Debug, clap::Parser)]
#[command(
    name = "supervisor-proc",
    version,
    about = "Lashless supervisor: mode estimation and switching (§3.4), arbitration and safety."
)]
pub struct Args {
    #[command(flatten)]
    pub common: lashless::config::CommonArgs,
    /// Active instance of the contact slot.
    #[arg(long, default_value = lashless::sim::DEFAULT_CONTACT_INSTANCE, value_name = "NAME")]
    pub contact_instance: String,
    /// Active instance of the backlash slot.
    #[arg(long, default_value = lashless::sim::DEFAULT_BACKLASH_INSTANCE, value_name = "NAME")]
    pub backlash_instance: String,
    /// |Tm| limit, N·m (overrides supervisor.torque_limit_nm).
    #[arg(long, value_name = "NM", allow_negative_numbers = true)]
    pub torque_limit: Option<f64>,
}

/// Resolves the command line and runs.
pub fn main_with(args: Args, stop: &AtomicBool) -> Result<SupervisorSummary, RunError> {
    let mut cfg = args.common.load()?;
    if let Some(l) = args.torque_limit {
        cfg.supervisor.torque_limit_nm = l;
    }
    cfg.validate()?;
    let opts = SupervisorOptions {
        namespace: args.common.namespace,
        contact_instance: args.contact_instance,
        backlash_instance: args.backlash_instance,
    };
    run(&cfg, &opts, &lashless::runtime::SystemClock::default(), stop)
}
