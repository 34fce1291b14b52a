//! reference-proc: publishes θr keyed to plant ticks.
//!
//! On `sensor(k)` it publishes `reference(k)` (unless already sent) and, one tick ahead,
//! `reference(k+1)`, so in steady state the supervisor already holds θr(k) when
//! `sensor(k)` arrives and the reference costs no hop on the critical path. The sample
//! ahead is sent without a notification: the supervisor reads it when `sensor(k+1)`
//! wakes it, instead of being woken for it in the middle of tick k. On the wall clock,
//! once a run's first 200 ticks have come, it reads the plant's ticks once a period (or a
//! millisecond, at rates above 1 kHz), half a period after one, and sends θr that far
//! ahead and one tick more: its wake-up is off the critical path, where
//! it would compete with the supervisor for the CPU the same sample woke both on.

use lashless_process::alloc::SteadyState;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use lashless::analysis::sim::ReferenceSource;
use lashless::config::Config;
use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, PeerWatch, Upstream};
use lashless::io::topics;
use lashless::wire::FLAG_END_OF_RUN;
use lashless_process::args::ClockMode;
use lashless_process::runtime::{Clock, PeerGone, RETRANSMIT, RunError, stopped};

/// Ticks of a run after which a polled reference reads the plant's ticks by its own
/// timer: the plant's first ticks wait for its peers, so their arrival is not the phase
/// of the ticks after them.
const SETTLE_TICKS: u64 = 200;

/// How many ticks ahead of the sensor sample it reads a reference woken by every one
/// sends θr: θr(k+1..) goes out without a notification, so a reference that falls behind
/// the supervisor (both woken by `sensor(k)`; on one core it often runs last) by less
/// than this never makes the supervisor wait for its poll. With a lead of one, a
/// lockstep loop on one core fell into that phase half of the time: 25 000 ticks/s
/// instead of 44 000.
const WOKEN_LEAD: u64 = 4;

/// The most often a polled reference wakes.
const POLL_AT_MOST: Duration = Duration::from_millis(1);

/// Options beyond the run configuration.
#[derive(Debug, Clone)]
pub struct ReferenceOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Realtime loops: wait for a lost plant to be restarted instead of exiting.
    pub wait_for_peers: bool,
    /// Realtime loops: from the first sensor sample on, read the plant's ticks once a
    /// period, half a period after them, instead of waking with every `sensor(k)` —
    /// when the supervisor, woken by the same sample, is on the loop's critical path.
    pub polled: bool,
    /// How to wait for `sensor` samples.
    pub wait: ipc::WaitStrategy,
}

/// Runs until the plant ends the run, is lost, or `stop`. Returns the samples sent.
pub fn run(
    cfg: &Config,
    opts: &ReferenceOptions,
    clock: &dyn Clock,
    stop: &AtomicBool,
) -> Result<u64, RunError> {
    lashless::control::validate(cfg)?;
    let source = ReferenceSource::new(cfg.reference.signal()?, cfg.timing.period_s);
    let ep = Endpoint::open(&opts.namespace, "reference")?;
    let sensor = ep.topic::<topics::Sensor>()?;
    let sensor_rx = sensor.receiver(LOOP_BUFFER)?;
    let reference_tx = ep.topic::<topics::Reference>()?.sender()?;
    let waiter = ipc::Waiter::new(opts.wait)?;
    let _timer = waiter.attach_timer()?;
    let mut woken_by_sensor = Some(waiter.attach(sensor_rx.listener())?);
    let period = Duration::from_secs_f64(cfg.timing.period_s);
    // Polled, it wakes every `every` ticks (once a millisecond at most, so that at
    // 10 kHz it disturbs one tick in ten, not each) and sends θr one tick further ahead
    // than that: a poll late by up to a period still finds the supervisor holding θr(k)
    // when sensor(k) comes. The supervisor's queue holds LOOP_BUFFER samples.
    let every = ((POLL_AT_MOST.as_secs_f64() / cfg.timing.period_s).ceil() as u64)
        .clamp(1, LOOP_BUFFER as u64 - 2);
    let lead = if opts.polled { every + 1 } else { WOKEN_LEAD };
    let poll_period = Duration::from_secs_f64(cfg.timing.period_s) * every as u32;
    let mut next_poll: Option<Duration> = None;
    let mut ahead: Option<u64> = None; // highest tick published
    let mut seen: Option<u64> = None; // highest sensor tick seen
    let mut sent = 0u64;
    let mut ended = false;
    let mut watch = PeerWatch::new();
    let mut steady = SteadyState::new();
    tracing::info!(namespace = %opts.namespace, signal = ?cfg.reference.signal, "reference running");
    while !stopped(stop) {
        loop {
            // Woken by the listener, the waiter consumed its wake-up; polled, the
            // notifications the plant still sends are drained here, once a period.
            let next =
                if woken_by_sensor.is_some() { sensor_rx.next()? } else { sensor_rx.try_recv()? };
            let Some(s) = next else { break };
            watch.saw_data();
            if s.tick == u64::MAX {
                tracing::warn!("ignoring a sensor sample with tick u64::MAX");
                continue;
            }
            // A restarted plant counts from tick 0 again: a new run.
            if s.tick == 0 && seen.is_some_and(|last| last > 0) {
                tracing::warn!(
                    "sensor 0 after tick {}: the plant restarted; new run",
                    seen.unwrap_or(0)
                );
                seen = None;
                ahead = None;
                ended = false;
                // The new run's timeline: woken by its samples until it settles.
                if woken_by_sensor.is_none() {
                    woken_by_sensor = Some(waiter.attach(sensor_rx.listener())?);
                    next_poll = None;
                }
            }
            // A repeated sensor(k) means a consumer may have joined late: send θr(k) again.
            let repeat = seen.is_some_and(|last| s.tick <= last);
            let first = match ahead {
                Some(a) if !repeat && a >= s.tick => a + 1,
                _ => s.tick,
            };
            for k in first..=s.tick + lead {
                // θr(k+1) is read with sensor(k+1): it wakes nobody now, when the
                // supervisor is busy with tick k (a wake-up there costs the critical
                // path). One the supervisor may be waiting for is notified.
                if k > s.tick {
                    reference_tx.send_silent(source.sample(k))?;
                } else {
                    reference_tx.send(source.sample(k))?;
                }
                sent += 1;
            }
            seen = Some(seen.map_or(s.tick, |last| last.max(s.tick)));
            ahead = Some(ahead.map_or(s.tick + lead, |a| a.max(s.tick + lead)));
            ended |= s.flags & FLAG_END_OF_RUN != 0;
            steady.tick(s.tick);
        }
        // Polled once the plant's timeline has settled (its first ticks wait for the
        // peers), phased half a period after the sample just read on its wake-up.
        if opts.polled && woken_by_sensor.is_some() && seen.is_some_and(|t| t >= SETTLE_TICKS) {
            woken_by_sensor = None;
            next_poll = Some(clock.now() + period / 2);
        }
        match watch.follow(&ep, &sensor, clock.now(), ended, opts.wait_for_peers) {
            Upstream::Left => tracing::warn!("the plant is gone; waiting for it to rejoin"),
            Upstream::Ended => {
                steady.report();
                tracing::info!(sent, "run ended; reference exits");
                return Ok(sent);
            }
            Upstream::Lost => {
                return Err(PeerGone {
                    process: "reference-proc".into(),
                    peer: "plant",
                    topic: topics::TopicId::Sensor.name(),
                    namespace: ep.namespace().into(),
                    waiting_for: None,
                }
                .into());
            }
            Upstream::Alive | Upstream::Back | Upstream::Waiting => {}
        }
        let timeout = match next_poll {
            Some(at) => {
                let now = clock.now();
                let at = if at > now {
                    at
                } else {
                    let behind = (now - at).as_nanos() / poll_period.as_nanos().max(1);
                    at + poll_period * (behind as u32 + 1)
                };
                next_poll = Some(at);
                at - now
            }
            None => RETRANSMIT,
        };
        waiter.wait(timeout, || woken_by_sensor.is_some() && sensor_rx.has_samples())?;
    }
    steady.report();
    Ok(sent)
}

/// Command line of reference-proc.
#[derive(Debug, clap::Parser)]
#[command(
    name = "reference-proc",
    version,
    about = "Lashless reference: publishes θr, θ̇r, θ̈r keyed to plant ticks."
)]
pub struct Args {
    #[command(flatten)]
    pub common: lashless_process::args::CommonArgs,
    /// Signal: sine, step, square, triangle, chirp or file.
    #[arg(long, value_name = "KIND", value_parser = ["sine", "step", "square", "triangle", "chirp", "file"])]
    pub signal: Option<String>,
    /// Amplitude, rad.
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub amplitude: Option<f64>,
    /// Frequency, Hz (sine, square, triangle).
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub freq: Option<f64>,
    /// Phase, rad (sine).
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub phase: Option<f64>,
    /// Offset, rad.
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    pub offset: Option<f64>,
    /// Step time, s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub start: Option<f64>,
    /// Chirp start frequency, Hz.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub chirp_start: Option<f64>,
    /// Chirp end frequency, Hz.
    #[arg(long, value_name = "HZ", allow_negative_numbers = true)]
    pub chirp_end: Option<f64>,
    /// Chirp sweep time, s.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub sweep: Option<f64>,
    /// CSV table `t,theta` for `--signal file`.
    #[arg(long, value_name = "FILE")]
    pub file: Option<std::path::PathBuf>,
    /// The loop's clock: with `realtime` a lost plant is waited for instead of ending this process.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
}

/// Resolves the command line and runs.
pub fn main_with(args: Args, stop: &AtomicBool) -> Result<u64, RunError> {
    let mut cfg = args.common.load()?;
    let r = &mut cfg.reference;
    if let Some(s) = args.signal {
        r.signal = toml::Value::String(s.clone())
            .try_into()
            .map_err(|_| RunError::BadInput(format!("--signal {s:?} is invalid")))?;
    }
    for (dst, src) in [
        (&mut r.amplitude_rad, args.amplitude),
        (&mut r.frequency_hz, args.freq),
        (&mut r.phase_rad, args.phase),
        (&mut r.offset_rad, args.offset),
        (&mut r.start_s, args.start),
        (&mut r.chirp_start_hz, args.chirp_start),
        (&mut r.chirp_end_hz, args.chirp_end),
        (&mut r.sweep_s, args.sweep),
    ] {
        if let Some(v) = src {
            *dst = v;
        }
    }
    if args.file.is_some() {
        r.file = args.file;
    }
    lashless::control::validate(&cfg)?;
    let opts = ReferenceOptions {
        wait: args.common.wait_strategy()?,
        namespace: args.common.namespace,
        wait_for_peers: args.clock == ClockMode::Realtime,
        polled: args.clock == ClockMode::Realtime,
    };
    run(&cfg, &opts, &lashless_process::runtime::SystemClock::default(), stop)
}
