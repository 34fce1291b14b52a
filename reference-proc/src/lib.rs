//! reference-proc: publishes θr keyed to plant ticks.
//!
//! On `sensor(k)` it publishes `reference(k)` (unless already sent) and, one tick ahead,
//! `reference(k+1)`, so in steady state the supervisor already holds θr(k) when
//! `sensor(k)` arrives and the reference costs no hop on the critical path.

use std::sync::atomic::AtomicBool;

use lashless::analysis::sim::ReferenceSource;
use lashless::config::Config;
use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, PeerWatch, Upstream};
use lashless::io::topics;
use lashless::wire::FLAG_END_OF_RUN;
use lashless_process::args::ClockMode;
use lashless_process::runtime::{Clock, PeerGone, RETRANSMIT, RunError, stopped};

/// Options beyond the run configuration.
#[derive(Debug, Clone)]
pub struct ReferenceOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Realtime loops: wait for a lost plant to be restarted instead of exiting.
    pub wait_for_peers: bool,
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
    let _g = [waiter.attach(sensor_rx.listener())?, waiter.attach_timer()?];
    let mut ahead: Option<u64> = None; // highest tick published
    let mut seen: Option<u64> = None; // highest sensor tick seen
    let mut sent = 0u64;
    let mut ended = false;
    let mut watch = PeerWatch::new();
    tracing::info!(namespace = %opts.namespace, signal = ?cfg.reference.signal, "reference running");
    while !stopped(stop) {
        while let Some(s) = sensor_rx.try_recv()? {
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
            }
            // A repeated sensor(k) means a consumer may have joined late: send θr(k) again.
            let repeat = seen.is_some_and(|last| s.tick <= last);
            let first =
                if !repeat && ahead.is_some_and(|a| a >= s.tick) { s.tick + 1 } else { s.tick };
            for k in first..=s.tick + 1 {
                reference_tx.send(source.sample(k))?;
                sent += 1;
            }
            seen = Some(seen.map_or(s.tick, |last| last.max(s.tick)));
            ahead = Some(ahead.map_or(s.tick + 1, |a| a.max(s.tick + 1)));
            ended |= s.flags & FLAG_END_OF_RUN != 0;
        }
        match watch.follow(&ep, &sensor, clock.now(), ended, opts.wait_for_peers) {
            Upstream::Left => tracing::warn!("the plant is gone; waiting for it to rejoin"),
            Upstream::Ended => {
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
        waiter.wait(RETRANSMIT, || sensor_rx.has_samples())?;
    }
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
    };
    run(&cfg, &opts, &lashless_process::runtime::SystemClock::default(), stop)
}
