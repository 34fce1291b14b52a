//! `lashctl up`: starts the process set of one scenario, records every tick, tears it all
//! down — what `scripts/launch.sh` runs (docs/architecture.md §6).
//!
//! The recorder subscribes first, so it sees tick 0; then the controller instances, the
//! reference, the supervisor and the plant (or `--plant CMD`). The run ends when the
//! recorder has the last tick, or early when a fatal role fails (plant, supervisor,
//! reference, recorder: its exit code decides ours, 2 staying bad input); a controller
//! instance that dies does not end it — the supervisor fails its slot over — but the run
//! still exits 1 naming it. SIGINT and SIGTERM stop every process and exit 130 and 143,
//! keeping the partial trace. Earlier results in `--out` are set aside, not deleted: a
//! run that fails before its first tick gives them back (its own logs go to
//! `DIR/failed-start/`).

use crate::common::output::out;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::time::{Duration, Instant};

use clap::ValueEnum as _;
use lashless::io::topics::validate_namespace;
use lashless_process::args::{ClockMode, CommonArgs, WaitMode};
use lashless_process::runtime::{RunError, stopped};
use lashless_process::set::{self, Placement, ProcessSet, Role};

use crate::common::scenario::ScenarioArgs;

/// `lashctl up`'s command line.
#[derive(Debug, Clone, clap::Args)]
pub struct UpArgs {
    /// `realtime`: the plant ticks on the wall clock; `lockstep`: deterministic, bit for bit `lashctl sim`.
    #[arg(long, value_enum, default_value_t = ClockMode::Realtime)]
    pub clock: ClockMode,
    /// Where the results go: trace.csv, metrics.json, events.csv, run.toml, logs/ (and run.mcap with --mcap) [default: $LASHLESS_OUT, else out/latest].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run N independent loops at once, one per axis: namespaces NS-1..NS-N, results in DIR/axis-<i>/ (each axis a whole process set of its own, as this command would start it).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub axes: u32,
    /// Also run hot standbys contact-b and backlash-b, for `lashctl swap`.
    #[arg(long)]
    pub standbys: bool,
    /// Run the laws inside supervisor-proc (as contact-a and backlash-a): two hops a tick instead of four. --standbys still adds contact-b and backlash-b as processes.
    #[arg(long)]
    pub inline_controllers: bool,
    /// Stamp every tick's steps in the plant, supervisor and controllers (CLOCK_MONOTONIC, written when the run ends) into DIR/profile/, and print the timeline of the critical path (`lashctl profile DIR/profile`).
    #[arg(long)]
    pub profile: bool,
    /// Also record every topic to DIR/run.mcap (Foxglove, PlotJuggler).
    #[arg(long)]
    pub mcap: bool,
    /// Pin every process to these CPUs (`0`, `0-1`, `0,2`).
    #[arg(long, value_name = "LIST")]
    pub cpus: Option<String>,
    /// Run the processes SCHED_FIFO at this priority (1-99); `auto` uses 50 where permitted (root or CAP_SYS_NICE) on the wall clock with sleeping waits, `off` never.
    #[arg(long, value_name = "PRIO|auto|off", default_value = "auto")]
    pub fifo: String,
    /// Inject the deadline misses of a recorded run's events.csv into the plant (lockstep replays it bit for bit like `lashctl sim --misses`).
    #[arg(long, value_name = "EVENTS.csv")]
    pub misses: Option<PathBuf>,
    /// Run this command in place of plant-proc (a hardware driver, or drivers/python/plant.py), with `--namespace NS --config DIR/run.toml --clock CLOCK` appended.
    #[arg(long, value_name = "CMD")]
    pub plant: Option<String>,
    /// Give up when no tick has been recorded this long after the start (a plant command that never publishes), s; 0 waits for ever.
    #[arg(long, default_value_t = 60.0, value_name = "S", allow_negative_numbers = true)]
    pub start_timeout: f64,
    /// Loop namespace: services are `lashless/<NS>/<topic>`, files use the prefix `lashless_<NS>_`.
    #[arg(long, default_value = "default", value_name = "NS")]
    pub namespace: String,
    /// How the plant, supervisor and controllers wait for samples: `event` (sleep until notified), `spin` (busy-poll; one core per process) or `spin-then-block` (busy-poll up to --spin-us, then sleep). The reference and the recorder always sleep.
    #[arg(long, value_enum, default_value_t = WaitMode::Event, value_name = "STRATEGY")]
    pub wait: WaitMode,
    /// Spin budget of `--wait spin-then-block`, µs.
    #[arg(long, default_value_t = 200.0, value_name = "US", allow_negative_numbers = true)]
    pub spin_us: f64,
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
}

impl UpArgs {
    /// The results folder (resolved by [`run`]).
    fn dir(&self) -> &Path {
        self.out.as_deref().unwrap_or(Path::new("out/latest"))
    }
}

/// The results a run writes into `--out`, set aside while a new run starts.
const RESULTS: [&str; 7] =
    ["trace.csv", "metrics.json", "events.csv", "run.mcap", "run.toml", "logs", "profile"];

/// The last SIGINT or SIGTERM received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    SIGNAL.store(sig, Ordering::Relaxed);
}

/// Notes SIGINT and SIGTERM in [`SIGNAL`], so the run can say which one stopped it.
pub(crate) fn catch_signals() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: the handler only stores into an atomic, which is async-signal-safe.
        unsafe {
            libc::signal(sig, on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t);
        }
    }
}

/// The folder of results and what is set aside in it.
struct Results {
    out: PathBuf,
    aside: PathBuf,
    started: bool,
}

impl Results {
    /// Sets earlier results aside and makes `DIR/logs`.
    fn prepare(out: &Path) -> Result<Results, RunError> {
        let io = |e: std::io::Error| RunError::Runtime(format!("{}: {e}", out.display()));
        let aside = out.join(".previous-run");
        std::fs::create_dir_all(out).map_err(io)?;
        let _ = std::fs::remove_dir_all(&aside);
        let _ = std::fs::remove_file(out.join(".recorder-ready"));
        for f in RESULTS {
            if out.join(f).exists() {
                std::fs::create_dir_all(&aside).map_err(io)?;
                std::fs::rename(out.join(f), aside.join(f)).map_err(io)?;
            }
        }
        std::fs::create_dir_all(out.join("logs")).map_err(io)?;
        Ok(Results { out: out.to_path_buf(), aside, started: false })
    }

    /// The run has started once the recorder wrote its first row; the set-aside results
    /// are then dropped.
    fn check_started(&mut self) -> bool {
        if !self.started {
            let text = std::fs::read(self.out.join("trace.csv")).unwrap_or_default();
            if text.iter().filter(|&&b| b == b'\n').count() >= 2 {
                self.started = true;
                let _ = std::fs::remove_dir_all(&self.aside);
            }
        }
        self.started
    }

    /// Where the logs are: `DIR/logs`, or `DIR/failed-start/logs` once settled unstarted.
    fn logs(&self) -> PathBuf {
        if self.started { self.out.join("logs") } else { self.out.join("failed-start/logs") }
    }

    /// On every way out: a start that never recorded a tick gives DIR back.
    fn settle(&mut self) {
        if self.check_started() {
            return;
        }
        let failed = self.out.join("failed-start");
        let _ = std::fs::remove_dir_all(&failed);
        let _ = std::fs::create_dir_all(&failed);
        for f in RESULTS {
            let _ = std::fs::rename(self.out.join(f), failed.join(f));
        }
        if self.aside.is_dir() {
            for f in RESULTS {
                let _ = std::fs::rename(self.aside.join(f), self.out.join(f));
            }
            let _ = std::fs::remove_dir_all(&self.aside);
            eprintln!(
                "lashctl up: the run did not start; the previous results in {} are kept, this start's logs are in {}",
                self.out.display(),
                self.logs().display()
            );
        }
    }
}

/// A checked command line: what every check before anything is touched resolved.
struct Plan {
    cfg_text: String,
    placement: Placement,
    plant: Option<Vec<String>>,
    misses: Option<PathBuf>,
}

/// Every check of the command line that [`run`] makes before it touches anything.
pub(crate) fn check(args: &UpArgs) -> Result<(), RunError> {
    plan(args).map(drop)
}

fn plan(args: &UpArgs) -> Result<Plan, RunError> {
    validate_namespace(&args.namespace).map_err(RunError::BadInput)?;
    let t = args.start_timeout;
    if !(t.is_finite() && (0.0..=86_400.0).contains(&t)) {
        return Err(RunError::BadInput(format!(
            "--start-timeout {t} is invalid: use 0 (wait for ever) to 86400 s"
        )));
    }
    if !(1..=super::axes::MAX_AXES).contains(&args.axes) {
        return Err(RunError::BadInput(format!(
            "--axes {} is invalid: use 1-{}",
            args.axes,
            super::axes::MAX_AXES
        )));
    }
    let common = CommonArgs {
        namespace: args.namespace.clone(),
        config: None,
        wait: args.wait,
        spin_us: args.spin_us,
    };
    let wait = common.wait_strategy()?;
    let spinning = !matches!(wait, lashless::io::ipc::WaitStrategy::Event);
    let cpus = args.cpus.as_deref().map(set::parse_cpus).transpose().map_err(RunError::BadInput)?;
    let fifo = match args.fifo.as_str() {
        "off" | "0" => None,
        "auto" => (args.clock == ClockMode::Realtime && !spinning && set::fifo_permitted(50))
            .then_some(50),
        p => match p.parse::<i32>() {
            Ok(n) if (1..=99).contains(&n) => Some(n),
            _ => {
                return Err(RunError::BadInput(format!(
                    "--fifo {p:?} is invalid: use a priority 1-99, auto or off"
                )));
            }
        },
    };
    let plant = match &args.plant {
        None => None,
        Some(cmd) => {
            let words: Vec<String> = cmd.split_whitespace().map(String::from).collect();
            if words.first().is_none_or(|w| !runnable(w)) {
                return Err(RunError::Runtime(format!(
                    "--plant {cmd:?}: cannot run {:?} (not found or not executable); nothing was started",
                    words.first().map_or("", String::as_str)
                )));
            }
            if args.misses.is_some() {
                return Err(RunError::BadInput(
                    "--misses is plant-proc's; it cannot be given with --plant".into(),
                ));
            }
            Some(words)
        }
    };
    let misses = match &args.misses {
        None => None,
        Some(p) => {
            Some(std::fs::canonicalize(p).ok().filter(|p| p.is_file()).ok_or_else(|| {
                RunError::BadInput(format!("--misses {}: no such readable file", p.display()))
            })?)
        }
    };
    // Every process runs this one resolved configuration, so the run can be reproduced
    // bit for bit with `lashctl sim --config run.toml`.
    let cfg_text = crate::common::scenario::config(&args.scenario)?.to_toml();
    Ok(Plan { cfg_text, placement: Placement { cpus, fifo }, plant, misses })
}

/// Whether `program` names an executable file, directly or on `PATH`.
fn runnable(program: &str) -> bool {
    use std::os::unix::fs::PermissionsExt;
    let exec =
        |p: &Path| p.metadata().is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0);
    if program.contains('/') {
        return exec(Path::new(program));
    }
    std::env::var_os("PATH")
        .is_some_and(|path| std::env::split_paths(&path).any(|d| exec(&d.join(program))))
}

/// Runs the process set; exits the process with 130 or 143 when interrupted.
pub fn run(args: &UpArgs, stop: &AtomicBool) -> Result<(), RunError> {
    let mut args = args.clone();
    let out = args.out.take().or_else(|| std::env::var_os("LASHLESS_OUT").map(PathBuf::from));
    args.out = Some(out.unwrap_or_else(|| PathBuf::from("out/latest")));
    let args = &args;
    if args.axes > 1 {
        // This command's own arguments, after the subcommand's name.
        let argv: Vec<OsString> = std::env::args_os().skip_while(|a| a != "up").skip(1).collect();
        return super::axes::run(args, &argv, args.dir());
    }
    let plan = plan(args)?;
    let bin = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .ok_or_else(|| RunError::Runtime("cannot tell where lashctl is installed".into()))?;
    catch_signals();
    let mut results = Results::prepare(args.dir())?;
    let run_toml = args.dir().join("run.toml");
    std::fs::write(&run_toml, &plan.cfg_text)
        .map_err(|e| RunError::Write { path: run_toml.clone(), source: e })?;
    let mut procs = ProcessSet::new(plan.placement.clone());
    let outcome = supervise(args, &plan, &bin, &mut procs, &mut results, stop);
    // What failed by itself, before the stragglers are stopped (their SIGTERM is ours).
    let failures = procs.failures();
    procs.stop(set::STOP_GRACE);
    // Removes what a killed process left, and iceoryx2's per-prefix node counter.
    let _ = lashless::io::ipc::cleanup_namespace(&args.namespace);
    results.settle();
    match outcome {
        Outcome::Interrupted(sig) => {
            if results.started {
                eprintln!(
                    "lashctl up: partial trace in {}",
                    args.dir().join("trace.csv").display()
                );
            }
            std::process::exit(128 + sig);
        }
        Outcome::Failed(e) => Err(e),
        Outcome::Ended { wall_s } => report(args, &failures, &results, wall_s),
    }
}

enum Outcome {
    /// The recorder has the last tick (or a fatal role failed: [`report`] says).
    Ended { wall_s: f64 },
    /// SIGINT or SIGTERM.
    Interrupted(i32),
    /// A start that failed.
    Failed(RunError),
}

/// The SIGINT or SIGTERM received since [`catch_signals`], if any.
pub(crate) fn signal_received() -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

fn interrupted(stop: &AtomicBool) -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 if stopped(stop) => Some(libc::SIGTERM),
        0 => None,
        s => Some(s),
    }
}

/// The arguments every loop process of a run is given, and where its logs go.
struct Launch<'a> {
    args: &'a UpArgs,
    plan: &'a Plan,
    bin: &'a Path,
    logs: PathBuf,
    /// `--namespace NS --config DIR/run.toml`.
    cfg: Vec<OsString>,
    /// `--clock CLOCK`.
    clock: Vec<OsString>,
    /// `--wait STRATEGY --spin-us US`.
    wait: Vec<OsString>,
}

impl<'a> Launch<'a> {
    fn new(args: &'a UpArgs, plan: &'a Plan, bin: &'a Path) -> Launch<'a> {
        let out = args.dir();
        let wait_name =
            args.wait.to_possible_value().map_or_else(String::new, |v| v.get_name().to_string());
        Launch {
            args,
            plan,
            bin,
            logs: out.join("logs"),
            cfg: vec![
                "--namespace".into(),
                args.namespace.as_str().into(),
                "--config".into(),
                out.join("run.toml").into(),
            ],
            clock: vec!["--clock".into(), args.clock.as_str().into()],
            wait: vec![
                "--wait".into(),
                wait_name.into(),
                "--spin-us".into(),
                args.spin_us.to_string().into(),
            ],
        }
    }

    fn start(&self, procs: &mut ProcessSet, role: Role) -> Result<(), RunError> {
        let log = self.logs.join(format!("{}.log", role.name));
        let name = role.name.clone();
        procs
            .start(role, Some(&log))
            .map_err(|e| RunError::Runtime(format!("cannot start {name}: {e}")))
    }

    /// The recorder, which writes `ready` once it has subscribed to every topic.
    fn recorder(&self, ready: &Path) -> Role {
        let out = self.args.dir();
        let path = |name: &str| out.join(name).into_os_string();
        let mut recorder = Role::new("recorder", self.bin.join("lashctl"), true)
            .args(["record".into()].into_iter().chain(self.cfg.clone()))
            .args(["--out".into(), path("trace.csv")])
            .args(["--metrics".into(), path("metrics.json")])
            .args(["--events".into(), path("events.csv")])
            .args(["--ready-file".into(), ready.as_os_str().to_os_string()]);
        if self.args.clock == ClockMode::Realtime {
            recorder = recorder.args(["--allow-gaps"]);
        }
        if self.args.mcap {
            recorder = recorder.args(["--mcap".into(), path("run.mcap")]);
        }
        recorder
    }

    /// The loop's processes in start order: the controller instances, the reference, the
    /// supervisor, the plant.
    fn loop_roles(&self) -> Vec<Role> {
        let roles = self.unprofiled_roles();
        if !self.args.profile {
            return roles;
        }
        let dir = self.args.dir().join("profile");
        roles
            .into_iter()
            .map(|r| r.env(lashless::io::profile::PROFILE_ENV, dir.as_os_str()))
            .collect()
    }

    fn unprofiled_roles(&self) -> Vec<Role> {
        let controller = |instance: &str, slot: &str| {
            Role::new(instance, self.bin.join("controller-proc"), false)
                .args(self.cfg.clone())
                .args(self.clock.clone())
                .args(self.wait.clone())
                .args(["--slot", slot, "--instance", instance])
        };
        let mut roles = Vec::new();
        if !self.args.inline_controllers {
            roles.push(controller("contact-a", "contact"));
            roles.push(controller("backlash-a", "backlash"));
        }
        if self.args.standbys {
            roles.push(controller("contact-b", "contact"));
            roles.push(controller("backlash-b", "backlash"));
        }
        roles.push(
            Role::new("reference", self.bin.join("reference-proc"), true)
                .args(self.cfg.clone())
                .args(self.clock.clone()),
        );
        let mut supervisor = Role::new("supervisor", self.bin.join("supervisor-proc"), true)
            .args(self.cfg.clone())
            .args(self.clock.clone())
            .args(self.wait.clone());
        if self.args.inline_controllers {
            supervisor = supervisor.args(["--inline-controllers"]);
        }
        roles.push(supervisor);
        roles.push(match &self.plan.plant {
            // The command's own words, then what every plant is given (not --wait: a
            // driver of another kind need not know plant-proc's wait strategies).
            Some(words) => Role::new("plant", &words[0], true)
                .args(words[1..].iter().cloned())
                .args(self.cfg.clone())
                .args(self.clock.clone()),
            None => {
                let mut plant = Role::new("plant", self.bin.join("plant-proc"), true)
                    .args(self.cfg.clone())
                    .args(self.clock.clone())
                    .args(self.wait.clone());
                if let Some(m) = &self.plan.misses {
                    plant = plant.args(["--misses".into(), m.clone().into_os_string()]);
                }
                plant
            }
        });
        roles
    }
}

/// Starts the recorder and waits until it has subscribed, so it sees tick 0.
fn start_recorder(
    launch: &Launch<'_>,
    procs: &mut ProcessSet,
    stop: &AtomicBool,
) -> Result<(), Outcome> {
    let ready = launch.args.dir().join(".recorder-ready");
    launch.start(procs, launch.recorder(&ready)).map_err(Outcome::Failed)?;
    let until = Instant::now() + Duration::from_secs(5);
    while !ready.exists() {
        if let Some(sig) = interrupted(stop) {
            return Err(Outcome::Interrupted(sig));
        }
        if Instant::now() >= until || procs.running() == 0 {
            return Err(Outcome::Failed(RunError::Runtime(format!(
                "the recorder did not start (see {}/recorder.log)",
                launch.args.dir().join("failed-start/logs").display()
            ))));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = std::fs::remove_file(&ready);
    Ok(())
}

/// Starts the roles in order and watches them until the run ends.
fn supervise(
    args: &UpArgs,
    plan: &Plan,
    bin: &Path,
    procs: &mut ProcessSet,
    results: &mut Results,
    stop: &AtomicBool,
) -> Outcome {
    let launch = Launch::new(args, plan, bin);
    if let Err(outcome) = start_recorder(&launch, procs, stop) {
        return outcome;
    }
    let began = Instant::now();
    for role in launch.loop_roles() {
        if let Err(e) = launch.start(procs, role) {
            return Outcome::Failed(e);
        }
    }
    if let Some(cmd) = &args.plant
        && let Some(e) = plant_start_failure(procs, cmd, &launch.logs, stop)
    {
        return Outcome::Failed(e);
    }
    // Watch every process until the recorder has the last tick or the loop fails.
    let mut told = false;
    loop {
        if let Some(sig) = interrupted(stop) {
            eprintln!("lashctl up: interrupted; stopping the process set");
            return Outcome::Interrupted(sig);
        }
        for e in procs.reap() {
            if e.code != 0 && !e.fatal {
                eprintln!("lashctl up: {} exited with {}; the loop runs on", e.name, e.code);
            }
        }
        if !results.check_started() {
            let waited = began.elapsed();
            let plant = args.plant.as_deref().map_or("plant-proc".into(), |c| format!("{c:?}"));
            if !told && waited >= START_NOTICE {
                told = true;
                eprintln!(
                    "lashctl up: no tick after {} s; waiting for the plant {plant} (its log: {})",
                    START_NOTICE.as_secs(),
                    launch.logs.join("plant.log").display()
                );
            }
            if args.start_timeout > 0.0 && waited.as_secs_f64() >= args.start_timeout {
                return Outcome::Failed(RunError::Runtime(format!(
                    "no tick in {} s (--start-timeout): the plant {plant} has published no sensor sample; a plant command must speak the loop's topics (docs/driver-guide.md)",
                    args.start_timeout
                )));
            }
        }
        if procs.ended("recorder").is_some() || procs.failures().iter().any(|e| e.fatal) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let wall_s = began.elapsed().as_secs_f64();
    // The others end by themselves after the last tick; give them a moment.
    procs.wait_all(set::STOP_GRACE);
    Outcome::Ended { wall_s }
}

/// When a start without a tick is said to be waiting.
const START_NOTICE: Duration = Duration::from_secs(10);

/// A `--plant` command that exits at once with an error (a bad interpreter, a missing
/// module) never started: the error, with the end of its log.
fn plant_start_failure(
    procs: &mut ProcessSet,
    cmd: &str,
    logs: &Path,
    stop: &AtomicBool,
) -> Option<RunError> {
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until && !stopped(stop) {
        procs.reap();
        if let Some(code) = procs.ended("plant") {
            if code == 0 {
                return None;
            }
            let log = std::fs::read_to_string(logs.join("plant.log")).unwrap_or_default();
            let tail: Vec<&str> = log.lines().rev().take(5).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            return Some(RunError::Runtime(format!(
                "the plant command {cmd:?} did not start (exit {code}):\n{}",
                tail.join("\n")
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// The run's outcome: the failures named with their logs' errors, or the summary.
fn report(
    args: &UpArgs,
    failures: &[set::Ended],
    results: &Results,
    wall_s: f64,
) -> Result<(), RunError> {
    if let Some(first) = failures.first() {
        let named: Vec<String> =
            failures.iter().map(|e| format!("{} (exit {})", e.name, e.code)).collect();
        let logs = results.logs();
        let mut errors = String::new();
        for e in failures {
            let text = std::fs::read_to_string(logs.join(format!("{}.log", e.name)));
            for line in text.unwrap_or_default().lines().filter(|l| l.contains("error")) {
                errors.push('\n');
                errors.push_str(line);
            }
        }
        let message =
            format!("the run failed: {}; logs in {}{errors}", named.join(", "), logs.display());
        return Err(if first.code == 2 {
            RunError::BadInput(message)
        } else {
            RunError::Runtime(message)
        });
    }
    let out = args.dir();
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap_or_default();
    let ticks = trace.lines().count().saturating_sub(1);
    out!(
        "lashless: {ticks} ticks ({}) in {wall_s:.2}s wall, namespace {}",
        args.clock.as_str(),
        args.namespace
    );
    let metrics: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("metrics.json")).unwrap_or_default(),
    )
    .unwrap_or_default();
    // The metrics in the order metrics.json has them, then the loop's counters.
    for key in [
        "impacts",
        "max_error",
        "max_impact_velocity",
        "mean_impact_velocity",
        "rms_error",
        "torque_variation",
        "deadline_misses",
        "failovers",
        "swaps",
        "basis",
    ] {
        if let Some(v) = metrics.get(key) {
            out!("  {key} = {}", v.as_str().map_or_else(|| v.to_string(), str::to_string));
        }
    }
    let mcap = if args.mcap {
        format!("  recording: {}", out.join("run.mcap").display())
    } else {
        String::new()
    };
    out!(
        "  trace: {}  metrics: {}  events: {}{mcap}",
        out.join("trace.csv").display(),
        out.join("metrics.json").display(),
        out.join("events.csv").display()
    );
    if args.profile {
        let dir = out.join("profile");
        match lashless::analysis::profile::timeline(&dir) {
            Ok(segments) => {
                out!("timeline of a tick (lashctl profile {}):", dir.display());
                for line in lashless::analysis::profile::markdown(&segments).lines() {
                    out!("{line}");
                }
            }
            Err(e) => eprintln!("lashctl up: no timeline: {e}"),
        }
    }
    Ok(())
}
