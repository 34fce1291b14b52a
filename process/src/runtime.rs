//! The process edge that is not iceoryx2: the wall clock, exit codes, and the run
//! outcome every process reports. Library loops take a [`Clock`] and a stop flag, so a
//! caller (a test among them) can drive them with another clock and stop them; what the
//! loops decide (supervisor-proc's `Engine`, plant-proc's `Pacer`) takes the time as a
//! value and is unit-tested on a manual clock.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use lashless::analysis::misses::{MissFileError, MissGenError};
use lashless::analysis::sim::SimError;
use lashless::analysis::trace::TraceError;
use lashless::config::ConfigError;
use lashless::control::design::DesignError;
use lashless::control::laws::ConfigureError;
use lashless::io::ipc::IpcError;
use lashless::model::plant::PlantError;
use lashless::model::reference::SignalError;

/// Time source of a loop: monotonic time since an arbitrary origin, and a sleep to an
/// absolute point of that time base (absolute, so per-tick overheads do not add up).
pub trait Clock {
    /// Time since the clock's origin.
    fn now(&self) -> Duration;
    /// Sleeps until `t` (returns at once if `t` has passed).
    fn sleep_until(&self, t: Duration);
}

/// The monotonic wall clock.
#[derive(Debug, Clone, Copy)]
pub struct SystemClock {
    origin: Instant,
}

impl Default for SystemClock {
    fn default() -> Self {
        Self { origin: Instant::now() }
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }

    fn sleep_until(&self, t: Duration) {
        // Sleep coarsely, then spin the last 50 µs: thread::sleep overshoots by tens of µs.
        // The spin yields: on a shared core the loop's other processes finish their tick
        // in it instead of waiting for the spinner's time slice to end.
        const SPIN: Duration = Duration::from_micros(50);
        loop {
            let now = self.now();
            if now >= t {
                return;
            }
            let left = t - now;
            if left > SPIN {
                std::thread::sleep(left - SPIN);
            } else {
                std::thread::yield_now();
            }
        }
    }
}

/// Whether the stop flag is raised.
pub fn stopped(stop: &AtomicBool) -> bool {
    stop.load(Ordering::Relaxed)
}

/// How a process run failed; [`RunError::is_bad_input`] decides the docs/architecture.md
/// §6 exit code (2 for bad input, 1 for a runtime failure). Errors of the layers below
/// keep their type and are the [`source`](std::error::Error::source) of this one.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A configuration key or flag out of range, or a config file that does not parse.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A law or controller instance the configuration cannot build.
    #[error(transparent)]
    Configure(#[from] ConfigureError),
    /// A plant the configuration cannot build.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// A reference signal the configuration cannot build.
    #[error(transparent)]
    Signal(#[from] SignalError),
    /// A deadline-miss file that cannot be used (`--misses`).
    #[error(transparent)]
    Misses(#[from] MissFileError),
    /// Deadline-miss generation settings out of range (`--miss-rate`, `--miss-burst`).
    #[error(transparent)]
    MissSettings(#[from] MissGenError),
    /// A contact design the specification cannot give.
    #[error(transparent)]
    Design(#[from] DesignError),
    /// A simulation the configuration cannot run.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A trace file that cannot be used.
    #[error(transparent)]
    Trace(#[from] TraceError),
    /// The transport failed, or refused a name the user gave.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A peer the process cannot run without is gone for good.
    #[error(transparent)]
    PeerGone(#[from] PeerGone),
    /// A file the user named that cannot be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// An output file that cannot be written.
    #[error("cannot write {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Any other failure, its error kept as the source ([`RunError::input`],
    /// [`RunError::runtime`]).
    #[error("{source}")]
    Failed {
        /// Whether the user's input is at fault.
        bad_input: bool,
        /// The error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Other bad input, described (the message names the offending value).
    #[error("{0}")]
    BadInput(String),
    /// Other runtime failure, described.
    #[error("{0}")]
    Runtime(String),
}

impl RunError {
    /// Whether the user's input is at fault (exit code 2) rather than the run (1).
    pub fn is_bad_input(&self) -> bool {
        match self {
            RunError::Config(_)
            | RunError::Configure(_)
            | RunError::Plant(_)
            | RunError::Signal(_)
            | RunError::Misses(_)
            | RunError::MissSettings(_)
            | RunError::Design(_)
            | RunError::Sim(_)
            | RunError::Trace(_)
            | RunError::Read { .. }
            | RunError::BadInput(_) => true,
            RunError::Ipc(e) => e.is_bad_input(),
            RunError::Failed { bad_input, .. } => *bad_input,
            RunError::PeerGone(_) | RunError::Write { .. } | RunError::Runtime(_) => false,
        }
    }

    /// `e`, the user's input at fault (exit code 2), kept as the source.
    pub fn input(e: impl std::error::Error + Send + Sync + 'static) -> RunError {
        RunError::Failed { bad_input: true, source: Box::new(e) }
    }

    /// `e`, a runtime failure (exit code 1), kept as the source.
    pub fn runtime(e: impl std::error::Error + Send + Sync + 'static) -> RunError {
        RunError::Failed { bad_input: false, source: Box::new(e) }
    }

    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        if self.is_bad_input() { 2 } else { 1 }
    }
}

/// A peer a process cannot run without has no publisher any more.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{process}: the {peer} is gone (no publisher on `{topic}` in namespace {namespace:?}){}; stopping",
    .waiting_for.map(|k| format!(" while waiting for tick {k}")).unwrap_or_default()
)]
pub struct PeerGone {
    /// Who noticed (`plant-proc`, `controller-proc contact-a`, …).
    pub process: String,
    /// The peer (`plant`, `supervisor`).
    pub peer: &'static str,
    /// Its topic that has no publisher.
    pub topic: &'static str,
    /// The loop's namespace.
    pub namespace: String,
    /// The tick the process was waiting for, if any.
    pub waiting_for: Option<u64>,
}

/// How long a peer may stay silent before it counts as gone (the transport's own
/// constant, [`lashless::io::ipc::LIVENESS_PERIOD`]).
pub use lashless::io::ipc::LIVENESS_PERIOD;
/// Lockstep retransmission timeout: a request (sensor, cycle) without answer is sent
/// again, so start-up order does not matter and a lost wake-up cannot stall the loop.
pub const RETRANSMIT: Duration = Duration::from_millis(20);

/// Starts `tracing` output on stderr, filtered by `RUST_LOG` (default `info`, with the
/// zenoh crates' session chatter at warnings and above), with iceoryx2's own log routed
/// through it at warnings and above.
pub fn init_logging() {
    const DEFAULT: &str = "info,zenoh=warn,zenoh_transport=warn,zenoh_link_tcp=warn,\
                           zenoh_config=warn,zenoh_runtime=warn,zenoh_link_commons=warn";
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
    lashless::io::ipc::init_iceoryx_logging();
}

/// The process's one stop flag, raised by SIGINT, SIGTERM and SIGHUP.
pub fn install_stop_flag() -> std::sync::Arc<AtomicBool> {
    let stop = std::sync::Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        tracing::warn!("cannot install the Ctrl-C handler: {e}");
    }
    stop
}

/// Maps a run outcome to the process exit code, printing the error.
pub fn exit<T>(program: &str, result: Result<T, RunError>) -> std::process::ExitCode {
    match result {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{program}: error: {e}");
            std::process::ExitCode::from(e.exit_code() as u8)
        }
    }
}
