//! Integration harness: locates (building once) the release binaries of the workspace,
//! gives every test its own loop namespace, kills child processes on drop, and checks
//! for leftover processes and iceoryx2 files.

pub mod chaos;
pub mod docs;
pub mod live_loop;
pub mod pty;
pub mod python;
pub mod threads;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().map(Path::to_path_buf).unwrap_or_default()
}

/// Directory of the release binaries, built once per test process (or, as for
/// `scripts/launch.sh`, prebuilt ones named by `LASHLESS_BIN_DIR`).
pub fn bin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        default_signal_dispositions();
        // The Python packages install (once, on a fresh clone) while the binaries build
        // and the first tests run: a test that needs them waits only for the rest.
        std::thread::spawn(|| drop(std::panic::catch_unwind(python::site)));
        if let Some(dir) = std::env::var_os("LASHLESS_BIN_DIR") {
            return PathBuf::from(dir);
        }
        let status = Command::new(env!("CARGO"))
            // `--tests` too: the same targets and features as `cargo test --workspace --release`,
            // so nothing the test build compiled is compiled again with other features.
            .args(["build", "--release", "--workspace", "--bins", "--tests", "-q"])
            .current_dir(root())
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building the workspace binaries failed");
        let target = std::env::var_os("CARGO_TARGET_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| root().join("target"));
        target.join("release")
    })
}

/// Gives this test process the default disposition of the signals a test sends its
/// children, which inherit it through `exec`. A test binary started from a background job
/// of a non-interactive shell has SIGINT and SIGQUIT ignored, and an ignored signal stays
/// ignored in every child (bash cannot even trap it): a Ctrl-C test would then see the
/// process run on instead of stopping with 130.
pub fn default_signal_dispositions() {
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGQUIT, libc::SIGHUP] {
        // SAFETY: setting a signal to its default action has no memory effects; the
        // test harness installs no handler of its own for these signals.
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
        }
    }
}

/// A test's hold on the machine's CPU 0, where the harness pins its loops.
#[derive(Debug)]
pub enum Turn {
    /// Alone: no other loop runs.
    Alone(#[allow(dead_code)] std::sync::RwLockWriteGuard<'static, ()>),
    /// Beside other loops that share too.
    Shared(#[allow(dead_code)] std::sync::RwLockReadGuard<'static, ()>),
}

static TURN: std::sync::RwLock<()> = std::sync::RwLock::new(());

/// The machine alone: for a test that judges timing (deadlines, cadence, a swap's tick,
/// recovery times) or runs a loop flat out on CPU 0 (an endless lockstep loop). The
/// offline tests and the short lockstep runs go on beside it; no other loop does. A
/// failed holder does not block the rest.
pub fn realtime() -> Turn {
    Turn::Alone(TURN.write().unwrap_or_else(std::sync::PoisonError::into_inner))
}

/// The machine shared: for a test whose realtime loop (SCHED_FIFO on CPU 0, a few per
/// cent of it at 1 kHz) must run but whose verdict no deadline can change (what a
/// monitor, a bridge or a command prints, masked where the run decides). It waits while
/// a [`realtime`] test runs or waits.
pub fn beside() -> Turn {
    Turn::Shared(TURN.read().unwrap_or_else(std::sync::PoisonError::into_inner))
}

/// A binary of the workspace.
pub fn bin(name: &str) -> PathBuf {
    bin_dir().join(name)
}

/// A loop namespace unique to one test in this test process.
pub fn namespace(test: &str) -> String {
    format!("t{}-{test}", std::process::id())
}

/// A scratch directory for one test, removed and recreated.
pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lashless-tests-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// A child process that is killed when dropped, so a failing test leaves nothing behind.
/// Its stdout and stderr are read as they come (a chatty process never blocks on a full
/// pipe), and what it has said so far can be looked at while it runs.
#[derive(Debug)]
pub struct Proc {
    child: Option<Child>,
    name: String,
    stdout: Option<Drained>,
    stderr: Option<Drained>,
}

/// A pipe read to its end by a thread of its own, into a buffer the test can look at.
#[derive(Debug)]
struct Drained {
    buf: std::sync::Arc<std::sync::Mutex<Vec<u8>>>,
    thread: std::thread::JoinHandle<()>,
}

impl Drained {
    fn new(pipe: Option<impl std::io::Read + Send + 'static>) -> Option<Drained> {
        let mut pipe = pipe?;
        let buf = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let into = buf.clone();
        let thread = std::thread::spawn(move || {
            let mut chunk = [0u8; 4096];
            while let Ok(n @ 1..) = pipe.read(&mut chunk) {
                into.lock().unwrap_or_else(std::sync::PoisonError::into_inner).extend(&chunk[..n]);
            }
        });
        Some(Drained { buf, thread })
    }

    fn now(d: Option<&Drained>) -> String {
        d.map(|d| {
            String::from_utf8_lossy(
                &d.buf.lock().unwrap_or_else(std::sync::PoisonError::into_inner),
            )
            .into_owned()
        })
        .unwrap_or_default()
    }

    fn take(d: Option<Drained>) -> Vec<u8> {
        d.map(|d| {
            let _ = d.thread.join();
            std::mem::take(&mut *d.buf.lock().unwrap_or_else(std::sync::PoisonError::into_inner))
        })
        .unwrap_or_default()
    }
}

impl Proc {
    /// Spawns `cmd` with stdout and stderr captured.
    pub fn spawn(name: &str, cmd: &mut Command) -> Proc {
        let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
        let stdout = Drained::new(child.stdout.take());
        let stderr = Drained::new(child.stderr.take());
        Proc { child: Some(child), name: name.into(), stdout, stderr }
    }

    /// What the process has written to stdout so far.
    pub fn stdout_now(&self) -> String {
        Drained::now(self.stdout.as_ref())
    }

    /// What the process has written to stderr so far.
    pub fn stderr_now(&self) -> String {
        Drained::now(self.stderr.as_ref())
    }

    fn output(&mut self, status: ExitStatus) -> Output {
        Output {
            status,
            stdout: Drained::take(self.stdout.take()),
            stderr: Drained::take(self.stderr.take()),
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Sends `signal` (libc number) to the process.
    pub fn signal(&self, signal: i32) {
        // SAFETY: kill(2) on our own child's pid has no memory effects.
        unsafe {
            libc::kill(self.pid() as i32, signal);
        }
    }

    /// Sends `signal` to the process's whole process group (as a terminal's Ctrl-C does).
    pub fn signal_group(&self, signal: i32) {
        // SAFETY: as above; a negative pid addresses the process group.
        unsafe {
            libc::kill(-(self.pid() as i32), signal);
        }
    }

    /// Waits up to `timeout` for exit; returns the output, or panics naming the process.
    pub fn wait(mut self, timeout: Duration) -> Output {
        let start = Instant::now();
        let mut child = self.child.take().expect("child");
        loop {
            if let Some(status) = child.try_wait().expect("try_wait") {
                return self.output(status);
            }
            if start.elapsed() > timeout {
                let _ = child.kill();
                let status = child.wait().expect("wait");
                let out = self.output(status);
                panic!(
                    "{} did not exit within {timeout:?}; stderr:\n{}",
                    self.name,
                    String::from_utf8_lossy(&out.stderr)
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Whether the process is still running.
    pub fn running(&mut self) -> bool {
        self.child.as_mut().is_some_and(|c| matches!(c.try_wait(), Ok(None)))
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs `cmd` to completion (with a timeout) and returns its output.
pub fn run(name: &str, cmd: &mut Command, timeout: Duration) -> Output {
    Proc::spawn(name, cmd).wait(timeout)
}

/// `lashctl sim --json ARGS`: the run's metrics; panics (with its stderr) unless it
/// exits 0.
pub fn sim_json(args: &[&str]) -> serde_json::Value {
    let out = run(
        "lashctl sim",
        Command::new(bin("lashctl")).args(["sim", "--json"]).args(args),
        Duration::from_secs(120),
    );
    assert_eq!(code(&out.status), 0, "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("lashctl sim --json prints JSON")
}

/// A numeric metric of a metrics object; panics naming it when absent.
pub fn number(metrics: &serde_json::Value, key: &str) -> f64 {
    metrics[key].as_f64().unwrap_or_else(|| panic!("{key} missing in {metrics}"))
}

/// Runs `scenario` as a lockstep process set through launch.sh and in process, asserts
/// the two traces are the same bit for bit, and returns the process set's output folder.
pub fn lockstep_matches_sim(test: &str, scenario: &[&str]) -> std::path::PathBuf {
    let ns = namespace(test);
    let dir = scratch(test);
    let out = run(
        "launch.sh",
        Command::new(root().join("scripts/launch.sh"))
            .args(["--clock", "lockstep", "--namespace", &ns, "--out"])
            .arg(&dir)
            .args(scenario)
            .env("LASHLESS_BIN_DIR", bin_dir()),
        Duration::from_secs(120),
    );
    assert_eq!(code(&out.status), 0, "launch.sh failed:\n{}", String::from_utf8_lossy(&out.stderr));
    let sim_path = dir.join("sim.csv");
    let sim = run(
        "lashctl sim",
        Command::new(bin("lashctl")).arg("sim").args(scenario).arg("--out").arg(&sim_path),
        Duration::from_secs(120),
    );
    assert_eq!(code(&sim.status), 0, "{}", String::from_utf8_lossy(&sim.stderr));
    let trace = std::fs::read_to_string(dir.join("trace.csv")).expect("trace file");
    let sim_trace = std::fs::read_to_string(&sim_path).expect("trace file");
    if let Some((i, (a, b))) =
        trace.lines().zip(sim_trace.lines()).enumerate().find(|(_, (a, b))| a != b)
    {
        panic!("traces differ at line {}:\n process set: {a}\n in process:  {b}", i + 1);
    }
    assert_eq!(trace, sim_trace);
    assert!(iceoryx_files(&ns).is_empty(), "iceoryx2 files left: {:?}", iceoryx_files(&ns));
    dir
}

/// Exit code of a finished process (-1 if killed by a signal).
pub fn code(status: &ExitStatus) -> i32 {
    status.code().unwrap_or(-1)
}

/// Pids of running processes whose command line mentions `needle` (e.g. a namespace).
pub fn processes_mentioning(needle: &str) -> Vec<u32> {
    let mut out = Vec::new();
    let me = std::process::id();
    if let Ok(entries) = std::fs::read_dir("/proc") {
        for e in entries.flatten() {
            let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
                continue;
            };
            if pid == me {
                continue;
            }
            let Ok(cmdline) = std::fs::read(e.path().join("cmdline")) else { continue };
            let state = std::fs::read_to_string(e.path().join("stat")).unwrap_or_default();
            let zombie = state.rsplit(')').next().is_some_and(|r| r.trim_start().starts_with('Z'));
            let text = String::from_utf8_lossy(&cmdline).replace('\0', " ");
            if !zombie && text.contains(needle) {
                out.push(pid);
            }
        }
    }
    out
}

/// iceoryx2 files of `namespace` still present (including the node counter).
pub fn iceoryx_files(namespace: &str) -> Vec<PathBuf> {
    lashless::io::ipc::leftover_files(namespace)
}

/// Polls `cond` every 20 ms until it holds or `timeout` passes.
pub fn eventually(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    cond()
}

/// Whether a process publishes `topic` in `namespace` now (a probe node of this process
/// looks; it is gone again when this returns).
pub fn publishes(namespace: &str, topic: lashless::io::topics::TopicId) -> bool {
    lashless::io::ipc::Endpoint::open(namespace, "harness-probe")
        .and_then(|ep| ep.publishers(topic))
        .is_ok_and(|n| n > 0)
}

/// The node-monitor files of a namespace: one per iceoryx2 node (live, or dead and not
/// yet cleaned).
pub fn nodes(namespace: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = iceoryx_files(namespace)
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(".node_monitor"))
        .collect();
    v.sort();
    v
}

/// Removes whatever files a test's namespace left (so one failure does not leak into the next run).
pub fn remove_iceoryx_files(namespace: &str) {
    for f in iceoryx_files(namespace) {
        let _ = std::fs::remove_file(&f).or_else(|_| std::fs::remove_dir_all(&f));
    }
}

/// Tears down a process set that a failing test left running: kills `launch`'s whole
/// process group, then removes what the killed processes left in `namespace`.
pub fn kill_set(launch: Proc, namespace: &str) {
    launch.signal_group(libc::SIGKILL);
    drop(launch);
    std::thread::sleep(Duration::from_millis(200));
    let _ = Command::new(bin("lashctl")).args(["cleanup", "--namespace", namespace]).output();
    remove_iceoryx_files(namespace);
}

/// The machine a benchmark ran on: CPU model, cores and kernel, for its report.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    format!("{cpu}, {cores} cores, Linux {}", kernel.trim())
}

/// The SCHED_FIFO priority launch.sh's `--fifo auto` uses.
pub const FIFO_PRIORITY: &str = "50";

/// Whether this machine lets us run processes under SCHED_FIFO (launch.sh's `--fifo auto`
/// test).
pub fn fifo_permitted() -> bool {
    Command::new("chrt").args(["-f", FIFO_PRIORITY, "true"]).status().is_ok_and(|s| s.success())
}

/// Each `lashctl sim ARGS` of `cases` exits 2 with a message naming its value; then
/// plant-proc in namespace `ns` with `plant_args` does too, naming `plant_named` (the
/// plant process checks the same values itself).
pub fn assert_bad_scenario_values(
    cases: &[(&[&str], &str)],
    ns: &str,
    plant_args: &[&str],
    plant_named: &str,
) {
    let long = Duration::from_secs(120);
    for (args, named) in cases {
        let out = run("lashctl sim", Command::new(bin("lashctl")).arg("sim").args(*args), long);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{args:?}: {stderr}");
        assert!(stderr.contains(named), "{args:?}: the message does not name {named}: {stderr}");
    }
    let out = run(
        "plant-proc",
        Command::new(bin("plant-proc")).args(["--namespace", ns]).args(plant_args),
        long,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 2, "{stderr}");
    assert!(stderr.contains(plant_named), "{stderr}");
}
