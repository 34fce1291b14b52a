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
//! ticks) whose composed torque is within `--max-swap-step` of the prediction, else the
//! supervisor's built-in fallback: its own copy of the active law, run in shadow every
//! tick from the active's handover state, therefore always warm and in step — the
//! prediction itself (`lashless::control::arbiter`).

use lashless::io::profile::{self, Profile};
use lashless_process::alloc::SteadyState;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use lashless::config::Config;
use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, PeerWatch, Upstream};
use lashless::io::topics;
use lashless::wire::{ActuatorSample, ControlSample, CycleSample, EventSample, Slot};
use lashless_process::args::ClockMode;
use lashless_process::runtime::{Clock, PeerGone, RunError, stopped};

pub mod engine;
pub use engine::{Engine, Output};

// The arbiter tracks every instance the control topics admit.
const _: () =
    assert!(lashless::io::ipc::MAX_PUBLISHERS <= lashless::control::arbiter::MAX_INSTANCES);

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
    /// Run the instances named active at start inside this process (two hops a tick
    /// instead of four); controller-proc instances may still join as standbys.
    pub inline_controllers: bool,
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

/// Runs the supervisor until the plant ends the run, the plant is lost, or `stop`: moves
/// samples between iceoryx2 and the [`Engine`], which decides.
pub fn run(
    cfg: &Config,
    opts: &SupervisorOptions,
    clock: &dyn Clock,
    stop: &AtomicBool,
) -> Result<SupervisorSummary, RunError> {
    lashless::control::validate(cfg)?;
    let mut engine = Engine::new(cfg, opts, clock.now())?;
    let ep = Endpoint::open(&opts.namespace, "supervisor")?;
    let sensor = ep.topic::<topics::Sensor>()?;
    let sensor_rx = sensor.receiver(LOOP_BUFFER)?;
    let reference_rx = ep.topic::<topics::Reference>()?.receiver(LOOP_BUFFER)?;
    let control_rx = [
        ep.control_topic(Slot::Contact)?.receiver(LOOP_BUFFER)?,
        ep.control_topic(Slot::Backlash)?.receiver(LOOP_BUFFER)?,
    ];
    // One supervisor per namespace: the motor's commands have one writer.
    let actuator_tx = ep.topic::<topics::Actuator>()?.sender()?;
    let cycle_tx = ep.topic::<topics::Cycle>()?.sender()?;
    let events_tx = ep.topic::<topics::Events>()?.sender()?;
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
    let mut watch = PeerWatch::new();
    let mut steady = SteadyState::new();
    let mut profile =
        Profile::from_env("supervisor", profile::SUPERVISOR_COLUMNS, cfg.timing.ticks());
    tracing::info!(namespace = %opts.namespace, contact = %opts.contact_instance, backlash = %opts.backlash_instance, realtime = opts.realtime, "supervisor running");
    while !stopped(stop) {
        let now = clock.now();
        while let Some(s) = sensor_rx.next()? {
            profile.stamp(s.tick, profile::col::SENSOR_READ);
            watch.saw_data();
            engine.on_sensor(s).map_err(|e| RunError::Runtime(format!("supervisor-proc: {e}")))?;
        }
        while let Some(r) = reference_rx.next()? {
            engine.on_reference(r);
        }
        drain_controls(&mut engine, &control_rx, &mut profile);
        // Operator commands are served at every wake-up. A swap takes effect with the
        // first tick not yet completed (the reply's `tick`): its output is taken from the
        // new active instance, which, being warm, computes every tick anyway.
        loop {
            match server.receive() {
                Ok(Some(req)) => {
                    let reply = engine.on_command(req.payload(), now);
                    let _ = req.send_copy(reply);
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(error = ?e, "command channel");
                    break;
                }
            }
        }
        for out in engine.poll(now) {
            publish(out, &cycle_tx, &actuator_tx, &events_tx, &mut profile)?;
        }
        if let Some(k) = engine.last_tick() {
            steady.tick(k);
        }
        match watch.follow(&ep, &sensor, now, engine.ended(), opts.realtime) {
            Upstream::Left => tracing::warn!("the plant is gone; waiting for it to rejoin"),
            Upstream::Ended => {
                steady.report();
                profile.finish();
                let summary = engine.summary();
                tracing::info!(?summary, "plant finished the run; supervisor exits");
                return Ok(summary);
            }
            Upstream::Lost => {
                return Err(PeerGone {
                    process: "supervisor-proc".into(),
                    peer: "plant",
                    topic: topics::TopicId::Sensor.name(),
                    namespace: ep.namespace().into(),
                    waiting_for: None,
                }
                .into());
            }
            Upstream::Alive | Upstream::Back | Upstream::Waiting => {}
        }
        waiter.wait(engine.timeout(now), || {
            sensor_rx.has_samples()
                || control_rx.iter().any(ipc::Receiver::has_samples)
                || reference_rx.has_samples()
        })?;
    }
    steady.report();
    profile.finish();
    tracing::info!("stop requested");
    Ok(engine.summary())
}

/// Hands every queued controller output to the engine. A controller's broken connection
/// must not end the motor's supervisor: it is logged (the arbiter fails that instance
/// over) and the loop carries on. Real-time path.
fn drain_controls(
    engine: &mut Engine,
    control_rx: &[ipc::Receiver<ControlSample>; 2],
    profile: &mut Profile,
) {
    for (slot, rx) in Slot::ALL.into_iter().zip(control_rx) {
        let column = match slot {
            Slot::Contact => profile::col::CONTACT_READ,
            Slot::Backlash => profile::col::BACKLASH_READ,
        };
        loop {
            match rx.next_from() {
                Ok(Some((c, from))) => {
                    profile.stamp(c.tick, column);
                    engine.on_control(slot, &c, from.key());
                }
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!(%e, "receiving controller outputs failed");
                    break;
                }
            }
        }
    }
}

/// Publishes one output of the engine; a lost event is not worth stopping the loop for.
/// Real-time path.
fn publish(
    out: Output,
    cycle_tx: &ipc::Sender<CycleSample>,
    actuator_tx: &ipc::Sender<ActuatorSample>,
    events_tx: &ipc::Sender<EventSample>,
    profile: &mut Profile,
) -> Result<(), RunError> {
    match out {
        Output::Cycle(c) => {
            profile.stamp(c.tick, profile::col::CYCLE_SENT);
            cycle_tx.send(c)?;
        }
        Output::Actuator(a) => {
            profile.stamp(a.tick, profile::col::ACTUATOR_SENT);
            actuator_tx.send(a)?;
        }
        Output::Event(e) => {
            let _ = events_tx.send(e);
        }
    }
    Ok(())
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
    pub common: lashless_process::args::CommonArgs,
    /// Active instance of the contact slot at start.
    #[arg(long, default_value = lashless::analysis::sim::DEFAULT_CONTACT_INSTANCE, value_name = "NAME")]
    pub contact_instance: String,
    /// Active instance of the backlash slot at start.
    #[arg(long, default_value = lashless::analysis::sim::DEFAULT_BACKLASH_INSTANCE, value_name = "NAME")]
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
    /// Run the config's `[laws]` inside this process as the instances --contact-instance and --backlash-instance: two hops a tick instead of four. controller-proc instances may still join as standbys and be swapped to (and back).
    #[arg(long)]
    pub inline_controllers: bool,
}

/// Resolves the command line and runs.
pub fn main_with(args: Args, stop: &AtomicBool) -> Result<SupervisorSummary, RunError> {
    let mut cfg = args.common.load()?;
    if let Some(l) = args.torque_limit {
        cfg.supervisor.torque_limit_nm = l;
    }
    lashless::control::validate(&cfg)?;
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
        inline_controllers: args.inline_controllers,
    };
    run(&cfg, &opts, &lashless_process::runtime::SystemClock::default(), stop)
}
