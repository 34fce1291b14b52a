//! `lashctl echo TOPIC`: prints every sample of one loop topic, one line each, every
//! field named — the `ros2 topic echo` of a Lashless loop.
//!
//! The fields, their names and order are the wire type's field table
//! (`lashless::wire::fields`, derived from the struct): text lines are `name=value`
//! pairs, `--json` prints JSON Lines with the same names.

use std::sync::atomic::AtomicBool;
use std::time::Duration;

use lashless::io::ipc::RECORDER_BUFFER;
use lashless::io::topics::{self, TopicId};
use lashless::wire::ModeCode;
use lashless::wire::fields::{to_json, to_text};
use lashless_process::runtime::{RunError, stopped};

use crate::live::source::Source;

/// The name of a mode code, `?` for one a peer made up (for the monitor too).
pub fn mode_name(code: u8) -> &'static str {
    ModeCode::from_u8(code).map_or("?", ModeCode::name)
}

/// What to echo.
#[derive(Debug, Clone)]
pub struct EchoOptions {
    /// Loop namespace.
    pub namespace: String,
    /// The topic.
    pub topic: TopicId,
    /// Stop after this many samples (None: until Ctrl-C).
    pub count: Option<u64>,
    /// JSON Lines instead of `name=value` text.
    pub json: bool,
    /// Read from a bridge at this zenoh endpoint instead of shared memory.
    pub zenoh: Option<String>,
}

/// Echoes samples until `--count` is reached or `stop`; then removes the iceoryx2 node
/// counter if nothing else of the namespace runs, so an echo that waited for a loop that
/// never came leaves no file behind.
pub fn run(opts: &EchoOptions, stop: &AtomicBool) -> Result<(), RunError> {
    topics::validate_namespace(&opts.namespace).map_err(RunError::BadInput)?;
    if opts.count == Some(0) {
        return Err(RunError::BadInput("--count 0 is invalid: use 1 or more samples".into()));
    }
    let source = Source::open(&opts.namespace, "lashctl-echo", opts.zenoh.as_deref())?;
    let result = echo(&source, opts, stop);
    source.close()?;
    result
}

/// How long an echo over zenoh waits for its first sample before it says so.
const QUIET: Duration = Duration::from_secs(2);

fn echo(source: &Source, opts: &EchoOptions, stop: &AtomicBool) -> Result<(), RunError> {
    // A deep queue rides out a slow terminal; when it overflows anyway the oldest samples
    // are dropped (safe overflow): the loop is never held up by an echo.
    // Polled every POLL (no listener: the loop's publishers wake nobody for an echo).
    let rx = source.feed_fields(opts.topic, RECORDER_BUFFER)?;
    let service = topics::service_name(&opts.namespace, opts.topic.name());
    if let Source::Shm(ep) = source
        && ep.publishers(opts.topic)? == 0
    {
        eprintln!("lashctl echo: nothing publishes {service} yet; waiting (Ctrl-C to stop)");
    }
    let started = std::time::Instant::now();
    let mut told = !source.is_remote();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut seen = 0u64;
    loop {
        if !told && seen == 0 && started.elapsed() >= QUIET {
            told = true;
            eprintln!(
                "lashctl echo: no sample on zenoh key {service} from {} yet; waiting (Ctrl-C to stop)",
                opts.zenoh.as_deref().unwrap_or("?")
            );
        }
        let mut wrote = false;
        while let Some((_, fields)) = rx.try_recv()? {
            let line = if opts.json { to_json(&fields) } else { to_text(&fields) };
            if !write_line(&mut out, &line)? {
                return Ok(());
            }
            wrote = true;
            seen += 1;
            if opts.count.is_some_and(|n| seen >= n) {
                break;
            }
        }
        if wrote && !flush(&mut out)? {
            return Ok(());
        }
        if opts.count.is_some_and(|n| seen >= n) || stopped(stop) {
            return Ok(());
        }
        std::thread::sleep(POLL);
    }
}

/// How often an echo reads its queue: 100 times a second, 10 samples a read at 1 kHz
/// against a 2048-deep queue.
const POLL: Duration = Duration::from_millis(10);

/// Writes one line; `Ok(false)` when the reader went away (`lashctl echo … | head`),
/// which ends the echo successfully.
fn write_line(out: &mut impl std::io::Write, line: &str) -> Result<bool, RunError> {
    match writeln!(out, "{line}") {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(RunError::Runtime(format!("cannot write to stdout: {e}"))),
    }
}

fn flush(out: &mut impl std::io::Write) -> Result<bool, RunError> {
    match out.flush() {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(RunError::Runtime(format!("cannot write to stdout: {e}"))),
    }
}
