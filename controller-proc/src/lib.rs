//! controller-proc: runs one control law in one slot under an instance name.
//!
//! Every `cycle(k)` is answered with one `control/<slot>(k)` sample. A repeated tick
//! (the supervisor re-sent it) is answered with the stored output, never recomputed,
//! so the law sees every tick exactly once and lockstep stays deterministic.

use lashless::io::profile::{self, Profile};
use lashless_process::alloc::SteadyState;
use std::sync::atomic::AtomicBool;

use lashless::config::{Config, LawKind};
use lashless::control::laws::Controller;
use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, PeerWatch, Upstream};
use lashless::io::topics;
use lashless::wire::{ControlSample, FLAG_END_OF_RUN, Slot};
use lashless_process::args::ClockMode;
use lashless_process::runtime::{Clock, PeerGone, RETRANSMIT, RunError, stopped};

/// Options beyond the run configuration.
#[derive(Debug, Clone)]
pub struct ControllerOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Slot served.
    pub slot: Slot,
    /// Law (default: the configuration's `[laws]` entry for the slot).
    pub law: Option<LawKind>,
    /// Instance name (unique per slot).
    pub instance: String,
    /// Realtime loops: wait for a lost supervisor to be restarted instead of exiting.
    pub wait_for_peers: bool,
    /// How to wait for `cycle` samples.
    pub wait: ipc::WaitStrategy,
}

/// What a finished run reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControllerSummary {
    /// Ticks computed.
    pub ticks: u64,
    /// Repeated ticks answered from the stored output.
    pub repeats: u64,
}

/// Runs the instance until the supervisor ends the run, is lost, or `stop`.
pub fn run(
    cfg: &Config,
    opts: &ControllerOptions,
    clock: &dyn Clock,
    stop: &AtomicBool,
) -> Result<ControllerSummary, RunError> {
    lashless::control::validate(cfg)?;
    let law = opts.law.unwrap_or(match opts.slot {
        Slot::Contact => cfg.laws.contact,
        Slot::Backlash => cfg.laws.backlash,
    });
    let mut controller = Controller::new(cfg, opts.slot, law, &opts.instance)?;
    let node_name = format!("controller-{}-{}", opts.slot.name(), opts.instance);
    let ep = Endpoint::open(&opts.namespace, &node_name)?;
    let cycle = ep.topic::<topics::Cycle>()?;
    let cycle_rx = cycle.receiver(LOOP_BUFFER)?;
    let control_tx = ep.control_topic(opts.slot)?.sender()?;
    let waiter = ipc::Waiter::new(opts.wait)?;
    let _g = [waiter.attach(cycle_rx.listener())?, waiter.attach_timer()?];
    let mut last: Option<ControlSample> = None;
    let mut ended = false;
    let mut watch = PeerWatch::new();
    let mut summary = ControllerSummary::default();
    let mut steady = SteadyState::new();
    let mut profile =
        Profile::from_env(&opts.instance, profile::CONTROLLER_COLUMNS, cfg.timing.ticks());
    tracing::info!(namespace = %opts.namespace, slot = opts.slot.name(), law = law.name(), instance = %opts.instance, "controller running");
    while !stopped(stop) {
        // Answers to a backlog of cycles (a controller that fell behind) go out silently
        // but the last, whose notification wakes the supervisor once for all of them:
        // a wake-up per stale answer keeps a shared core overloaded (docs/architecture.md §3).
        let mut unnotified = false;
        while let Some(c) = cycle_rx.next()? {
            profile.stamp(c.tick, profile::col::CYCLE_READ);
            watch.saw_data();
            // A restarted plant counts from tick 0 again: a new run, the law from rest.
            if c.tick == 0 && last.is_some_and(|l| l.tick > 0) {
                tracing::warn!(
                    "cycle 0 after tick {}: the plant restarted; new run",
                    last.map_or(0, |l| l.tick)
                );
                controller = Controller::new(cfg, opts.slot, law, &opts.instance)?;
                last = None;
                ended = false;
            }
            let out = match last {
                Some(l) if l.tick == c.tick => {
                    summary.repeats += 1;
                    l
                }
                Some(l) if c.tick < l.tick => continue, // stale
                _ => {
                    summary.ticks += 1;
                    controller.update(&c)
                }
            };
            profile.stamp(out.tick, profile::col::CONTROL_SENT);
            unnotified = cycle_rx.has_samples();
            if unnotified {
                control_tx.send_silent(out)?;
            } else {
                control_tx.send(out)?;
            }
            last = Some(out);
            ended |= c.flags & FLAG_END_OF_RUN != 0;
            steady.tick(c.tick);
        }
        if unnotified {
            control_tx.notify()?;
        }
        match watch.follow(&ep, &cycle, clock.now(), ended, opts.wait_for_peers) {
            Upstream::Left => tracing::warn!("the supervisor is gone; waiting for one to rejoin"),
            Upstream::Back => tracing::info!("a supervisor is back; rejoined as {}", opts.instance),
            Upstream::Ended => {
                steady.report();
                profile.finish();
                tracing::info!(?summary, "run ended; controller exits");
                return Ok(summary);
            }
            Upstream::Lost => {
                return Err(PeerGone {
                    process: format!("controller-proc {}", opts.instance),
                    peer: "supervisor",
                    topic: topics::TopicId::Cycle.name(),
                    namespace: ep.namespace().into(),
                    waiting_for: None,
                }
                .into());
            }
            Upstream::Alive | Upstream::Waiting => {}
        }
        waiter.wait(RETRANSMIT, || cycle_rx.has_samples())?;
    }
    steady.report();
    profile.finish();
    tracing::info!("stop requested");
    Ok(summary)
}

/// Command line of controller-proc.
#[derive(Debug, clap::Parser)]
#[command(
    name = "controller-proc",
    version,
    about = "Lashless controller: one control law in one slot under an instance name."
)]
pub struct Args {
    #[command(flatten)]
    pub common: lashless_process::args::CommonArgs,
    /// Slot served: `contact` or `backlash`.
    #[arg(long, value_name = "SLOT", value_enum)]
    pub slot: Slot,
    /// Law: contact slot `linear`, `pi-p` or `inverse`; backlash slot `paper`, `adaptive`, `pi-p` or `none` (default: the config's `[laws]`).
    #[arg(long, value_name = "LAW", value_enum)]
    pub law: Option<LawKind>,
    /// Instance name, unique per slot (default `<slot>-a`).
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
    /// The loop's clock: with `realtime` a lost supervisor is waited for (it may be restarted) instead of ending this process.
    #[arg(long, value_enum, default_value_t = ClockMode::Lockstep)]
    pub clock: ClockMode,
}

/// Resolves the command line and runs.
pub fn main_with(args: Args, stop: &AtomicBool) -> Result<ControllerSummary, RunError> {
    let cfg = args.common.load()?;
    lashless::control::validate(&cfg)?;
    let (slot, law) = (args.slot, args.law);
    let instance = args.instance.unwrap_or_else(|| format!("{}-a", slot.name()));
    if instance.is_empty() || instance.len() > lashless::wire::NAME_LEN {
        return Err(RunError::BadInput(format!(
            "--instance {instance:?} is invalid: use 1-32 bytes"
        )));
    }
    let wait_for_peers = args.clock == ClockMode::Realtime;
    let wait = args.common.wait_strategy()?;
    let opts = ControllerOptions {
        namespace: args.common.namespace,
        slot,
        law,
        instance,
        wait_for_peers,
        wait,
    };
    run(&cfg, &opts, &lashless_process::runtime::SystemClock::default(), stop)
}
