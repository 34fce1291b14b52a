//! plant-proc: owns the clock and the plant I/O. Publishes `sensor` at every tick and
//! applies the supervisor's `actuator` torque over the following period.
//!
//! - lockstep: tick k+1 is sampled only after `actuator(k)` arrived; `sensor(k)` is sent
//!   again every [`RETRANSMIT`] until then, so the other processes may start in any order.
//! - realtime: ticks follow the wall clock at absolute deadlines t_k = t_0 + k·Ts. A
//!   command that misses its tick is a deadline miss: the plant holds the last command
//!   (zero after `hold_ticks` misses in a row), counts it and reports it on `events`;
//!   late commands are dropped, never applied.

use lashless::io::profile::{self, Profile};
use lashless_process::alloc::SteadyState;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use lashless::analysis::misses::MissPattern;
use lashless::config::Config;
use lashless::io::driver::{Driver, SimDriver};
use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, PeerWatch};
use lashless::io::topics;
use lashless::wire::{ActuatorSample, EventKind, EventSample, FLAG_STALLED, SensorSample};
use lashless_process::runtime::{Clock, PeerGone, RETRANSMIT, RunError, stopped};

pub use lashless_process::args::ClockMode;

pub mod pacing;
pub use pacing::{Pacer, Wait};

/// Options beyond the run configuration.
#[derive(Debug, Clone)]
pub struct PlantOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Pacing.
    pub clock: ClockMode,
    /// Realtime: `--hold-ticks`, consecutive misses during which the last command is held
    /// whatever mode it was given in (overrides `[watchdog]`'s holds).
    pub hold_ticks: Option<u32>,
    /// How to wait for `actuator` samples.
    pub wait: ipc::WaitStrategy,
    /// Deadline misses to inject (`--misses`): the simulator's semantics, so a lockstep
    /// run replays a miss pattern bit for bit like `lashctl sim --misses`.
    pub misses: MissPattern,
}

/// What a finished run reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantSummary {
    /// Ticks the plant advanced.
    pub ticks: u64,
    /// Realtime deadline misses.
    pub deadline_misses: u64,
    /// Lockstep retransmissions of `sensor`.
    pub retransmissions: u64,
    /// Wall time from the end of tick 0 (all peers present) to the end of the run, s.
    pub elapsed_s: f64,
    /// Sensor-to-actuator latency of the answered ticks after tick 0, µs:
    /// p50, p99, p99.9, max (sensor(k) sent → actuator(k) received).
    pub latency_us: [f64; 4],
}

impl std::fmt::Display for PlantSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let rate = if self.elapsed_s > 0.0 {
            self.ticks.saturating_sub(1) as f64 / self.elapsed_s
        } else {
            0.0
        };
        write!(
            f,
            "{} ticks in {:.3} s ({rate:.0} ticks/s), {} deadline misses, {} retransmissions, latency p50 {:.1} us p99 {:.1} us p99.9 {:.1} us max {:.1} us",
            self.ticks,
            self.elapsed_s,
            self.deadline_misses,
            self.retransmissions,
            self.latency_us[0],
            self.latency_us[1],
            self.latency_us[2],
            self.latency_us[3]
        )
    }
}

/// Runs the simulated drive of `cfg` until the configured duration ends or `stop` is
/// raised.
pub fn run(
    cfg: &Config,
    opts: &PlantOptions,
    clock: &dyn Clock,
    stop: &AtomicBool,
) -> Result<PlantSummary, RunError> {
    lashless::control::validate(cfg)?;
    let mut driver = SimDriver::new(cfg)?;
    run_driver(&mut driver, cfg, opts, clock, stop)
}

/// Runs any [`Driver`] (the simulated drive or a hardware implementation): senses,
/// publishes, waits and actuates as the [`Pacer`] says.
pub fn run_driver(
    driver: &mut dyn Driver,
    cfg: &Config,
    opts: &PlantOptions,
    clock: &dyn Clock,
    stop: &AtomicBool,
) -> Result<PlantSummary, RunError> {
    let ep = Endpoint::open(&opts.namespace, "plant")?;
    // One plant per namespace: a second one is refused here, naming the first.
    let sensor_tx = ep.topic::<topics::Sensor>()?.sender()?;
    let actuator = ep.topic::<topics::Actuator>()?;
    let actuator_rx = actuator.receiver(LOOP_BUFFER)?;
    let events_tx = ep.topic::<topics::Events>()?.sender()?;
    let waiter = ipc::Waiter::new(opts.wait)?;
    let _guards = [waiter.attach(actuator_rx.listener())?, waiter.attach_timer()?];
    let mut io = Io {
        ep: &ep,
        sensor_tx: &sensor_tx,
        actuator: &actuator,
        rx: &actuator_rx,
        waiter: &waiter,
        watch: PeerWatch::new(),
        supervisor: None,
        foreign: 0,
    };
    let mut pacer = Pacer::new(cfg, opts, clock.now());
    let mut summary = PlantSummary::default();
    let ticks = pacer.ticks();
    let mut latencies: Vec<u32> =
        Vec::with_capacity(ticks.map_or(1 << 20, |n| n.min(MAX_LATENCY_SAMPLES as u64) as usize));
    let mut first_done = clock.now();
    let mut steady = SteadyState::new();
    let mut profile = Profile::from_env("plant", profile::PLANT_COLUMNS, ticks);
    tracing::info!(namespace = %opts.namespace, clock = ?opts.clock, ticks = ?ticks, "plant running");
    let mut k = 0u64;
    while !pacer.finished(k) {
        if stopped(stop) {
            tracing::info!(tick = k, "stop requested");
            break;
        }
        let sensor = pacer.begin(k, driver.sense(k));
        // Stamped before the send: on a shared core the woken supervisor may run (and the
        // whole tick go round) before the send returns.
        let sent_at = clock.now();
        profile.stamp(k, profile::col::SENSOR_SENT);
        sensor_tx.send(sensor)?;
        let torque = if sensor.flags & FLAG_STALLED != 0 {
            pacer.stalled(k)
        } else {
            let answer = match pacer.wait(k) {
                Wait::Answer => {
                    let Some(a) = io.await_answer(k, &sensor, clock, stop, &mut summary)? else {
                        break; // stopped
                    };
                    Some(a)
                }
                Wait::Until(deadline) => io.await_until(k, clock, deadline)?,
            };
            let now = clock.now();
            if answer.is_some() {
                profile.stamp(k, profile::col::ACTUATOR_READ);
            }
            if k > 0 && answer.is_some() && latencies.len() < latencies.capacity() {
                latencies.push((now - sent_at).as_nanos().min(u32::MAX as u128) as u32);
            }
            match answer {
                Some(a) => pacer.answered(k, &a, now),
                None => {
                    let gone = !pacer.supervisor_lost() && io.watch.gone(&ep, &actuator, now);
                    if gone {
                        io.supervisor = None; // the next supervisor handshakes anew
                    }
                    pacer.missed(k, gone)
                }
            }
        };
        for e in pacer.events() {
            if e.notable {
                log_notable(&e.sample);
            }
            let _ = events_tx.send(e.sample);
        }
        driver.actuate(torque);
        summary.ticks += 1;
        steady.tick(k);
        if k == 0 {
            first_done = clock.now();
        }
        if let Some(t) = pacer.next_tick_at(k) {
            clock.sleep_until(t);
        }
        k += 1;
    }
    steady.report();
    profile.finish();
    summary.deadline_misses = pacer.deadline_misses();
    summary.elapsed_s = (clock.now() - first_done).as_secs_f64();
    summary.latency_us = lashless::analysis::metrics::latency_percentiles_us(&mut latencies);
    tracing::info!(%summary, "plant finished");
    Ok(summary)
}

/// Logs a rare happening (it also goes on `events`, a monitor's view of the plant). The
/// log gets at most one line a second, so a fast loop on a busy machine does not flood
/// stderr with watchdog lines.
fn log_notable(e: &EventSample) {
    static LOGGED: std::sync::Mutex<(Option<std::time::Instant>, u64)> =
        std::sync::Mutex::new((None, 0));
    let kind = EventKind::from_u32(e.kind).map_or("event", EventKind::name);
    let detail = lashless::wire::decode_name(&e.detail);
    let tick = e.tick;
    if let Ok(mut logged) = LOGGED.lock() {
        let (last, suppressed) = &mut *logged;
        if last.is_none_or(|t| t.elapsed() >= std::time::Duration::from_secs(1)) {
            if *suppressed > 0 {
                tracing::warn!(
                    tick,
                    kind,
                    "{detail} ({suppressed} more since the last line; all on `events`)"
                );
            } else {
                tracing::warn!(tick, kind, "{detail}");
            }
            *last = Some(std::time::Instant::now());
            *suppressed = 0;
        } else {
            *suppressed += 1;
        }
    }
}

/// Latency samples kept (ns each; 40 MB at most): beyond that an endless run stops
/// adding to its statistics.
const MAX_LATENCY_SAMPLES: usize = 10_000_000;

/// The plant's side of the transport while it waits for a command.
struct Io<'a> {
    ep: &'a Endpoint,
    sensor_tx: &'a ipc::Sender<SensorSample>,
    actuator: &'a ipc::TopicPorts<ActuatorSample>,
    rx: &'a ipc::Receiver<ActuatorSample>,
    waiter: &'a ipc::Waiter<'a>,
    watch: PeerWatch,
    /// The supervisor the plant takes commands from: the publisher of the first command
    /// it applied (again after that supervisor was gone). Commands of any other
    /// publisher are ignored.
    supervisor: Option<ipc::Origin>,
    /// Commands ignored for coming from another publisher.
    foreign: u64,
}

impl Io<'_> {
    /// The next command of the supervisor the plant handshook with (the first publisher
    /// whose command for `k` it applies); others' are counted and dropped.
    fn next_command(&mut self, k: u64) -> Result<Option<ActuatorSample>, RunError> {
        while let Some((a, from)) = self.rx.next_from()? {
            match self.supervisor {
                Some(s) if s != from => {
                    self.foreign += 1;
                    if self.foreign == 1 || self.foreign.is_multiple_of(1000) {
                        tracing::warn!(
                            ignored = self.foreign,
                            "an actuator command from a publisher other than the supervisor the plant handshook with; ignored"
                        );
                    }
                }
                _ if a.tick == k => {
                    self.supervisor = Some(from);
                    return Ok(Some(a));
                }
                // Another tick (late, dropped, never applied), or a repeat.
                _ => {}
            }
        }
        Ok(None)
    }

    /// Waits for `actuator(k)`, re-sending `sensor` every [`RETRANSMIT`] while none
    /// comes. `None` if stopped.
    fn await_answer(
        &mut self,
        k: u64,
        sensor: &SensorSample,
        clock: &dyn Clock,
        stop: &AtomicBool,
        summary: &mut PlantSummary,
    ) -> Result<Option<ActuatorSample>, RunError> {
        let mut last_send = clock.now();
        loop {
            if let Some(a) = self.next_command(k)? {
                self.watch.saw_data();
                return Ok(Some(a));
            }
            if stopped(stop) {
                return Ok(None);
            }
            self.waiter.wait(RETRANSMIT, || self.rx.has_samples())?;
            let now = clock.now();
            if now - last_send >= RETRANSMIT {
                self.sensor_tx.send(*sensor)?;
                summary.retransmissions += 1;
                last_send = now;
                if self.watch.gone(self.ep, self.actuator, now) {
                    return Err(PeerGone {
                        process: "plant-proc".into(),
                        peer: "supervisor",
                        topic: topics::TopicId::Actuator.name(),
                        namespace: self.ep.namespace().into(),
                        waiting_for: Some(k),
                    }
                    .into());
                }
            }
        }
    }

    /// Waits for `actuator(k)` until `deadline`; later commands are dropped.
    fn await_until(
        &mut self,
        k: u64,
        clock: &dyn Clock,
        deadline: Duration,
    ) -> Result<Option<ActuatorSample>, RunError> {
        loop {
            if let Some(a) = self.next_command(k)? {
                self.watch.saw_data();
                return Ok(Some(a));
            }
            let now = clock.now();
            if now >= deadline {
                return Ok(None);
            }
            self.waiter.wait(deadline - now, || self.rx.has_samples())?;
        }
    }
}

/// Command line of plant-proc.
#[derive(Debug, clap::Parser)]
#[command(
    name = "plant-proc",
    version,
    about = "Lashless plant process: owns the clock and the plant I/O (publishes `sensor`, applies `actuator`)."
)]
pub struct Args {
    #[command(flatten)]
    pub common: lashless_process::args::CommonArgs,
    /// Plant driver: `sim` integrates the two-mass backlash model of eqs. (1)–(5).
    #[arg(long, default_value = "sim", value_parser = ["sim"])]
    pub driver: String,
    /// `lockstep`: advance when the tick's command arrived (deterministic, as fast as possible); `realtime`: tick on the wall clock.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
    /// The scenario and its options (the plant uses its `[plant]` and `[timing]`).
    #[command(flatten)]
    pub scenario: lashless::config::ScenarioOptions,
    /// Inject the deadline misses of a run: its events.csv (rows of kind `deadline_miss`) or any CSV with a `tick` column, with `lashctl sim --misses`'s semantics (a lockstep run replays it bit for bit).
    #[arg(long, value_name = "FILE")]
    pub misses: Option<std::path::PathBuf>,
    /// Realtime: consecutive deadline misses during which the last command is held, in contact or in a traversal (default: the config's `[watchdog]`, 50 ms for a contact command, 3 ms for a traversal one); then a contact command ramps to zero over `watchdog.ramp_s`.
    #[arg(long, value_name = "N")]
    pub hold_ticks: Option<u32>,
}

/// Resolves the command line and runs on the wall clock.
pub fn main_with(args: Args, stop: &AtomicBool) -> Result<PlantSummary, RunError> {
    let cfg = args.common.resolve(&args.scenario)?;
    lashless::control::validate(&cfg)?;
    let clock = args.clock;
    let misses = match &args.misses {
        Some(path) => {
            let text = lashless::files::read_limited(path, lashless::files::MAX_TABLE_BYTES)
                .map_err(|e| RunError::BadInput(format!("--misses {}: {e}", path.display())))?;
            MissPattern::from_events_csv(&text, &path.display().to_string())?
        }
        None => MissPattern::default(),
    };
    let opts = PlantOptions {
        wait: args.common.wait_strategy()?,
        namespace: args.common.namespace,
        clock,
        hold_ticks: args.hold_ticks,
        misses,
    };
    run(&cfg, &opts, &lashless_process::runtime::SystemClock::default(), stop)
}
