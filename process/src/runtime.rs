//! The process edge that is not iceoryx2: the wall clock, exit codes, and the run
//! outcome every process reports. Library loops take a [`Clock`] and a stop flag, so
//! tests drive the very same loops.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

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
                std::hint::spin_loop();
            }
        }
    }
}

/// Whether the stop flag is raised.
pub fn stopped(stop: &AtomicBool) -> bool {
    stop.load(Ordering::Relaxed)
}

/// How a process run ended, mapped to the docs/architecture.md §6 exit codes.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Bad input: exit code 2. The message names the offending value.
    #[error("{0}")]
    BadInput(String),
    /// Runtime failure (lost peer, iceoryx2 failure): exit code 1.
    #[error("{0}")]
    Runtime(String),
}

impl RunError {
    /// The process exit code.
    pub fn exit_code(&self) -> i32 {
        match self {
            RunError::BadInput(_) => 2,
            RunError::Runtime(_) => 1,
        }
    }
}

impl From<lashless::io::ipc::IpcError> for RunError {
    fn from(e: lashless::io::ipc::IpcError) -> Self {
        if e.bad_input {
            RunError::BadInput(e.to_string())
        } else {
            RunError::Runtime(e.to_string())
        }
    }
}

impl From<lashless::control::laws::ConfigureError> for RunError {
    fn from(e: lashless::control::laws::ConfigureError) -> Self {
        RunError::BadInput(e.to_string())
    }
}

impl From<lashless::config::ConfigError> for RunError {
    fn from(e: lashless::config::ConfigError) -> Self {
        RunError::BadInput(e.to_string())
    }
}

/// How long a peer may stay silent before it counts as gone (the transport's own
/// constant, [`lashless::io::ipc::LIVENESS_PERIOD`]).
pub use lashless::io::ipc::LIVENESS_PERIOD;
/// Lockstep retransmission timeout: a request (sensor, cycle) without answer is sent
/// again, so start-up order does not matter and a lost wake-up cannot stall the loop.
pub const RETRANSMIT: Duration = Duration::from_millis(20);

/// Starts `tracing` output on stderr, filtered by `RUST_LOG` (default `info`), with
/// iceoryx2's own log routed through it at warnings and above.
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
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
