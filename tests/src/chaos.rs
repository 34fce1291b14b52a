//! The chaos soak: the realtime loop with hot standbys, run by this harness as a
//! [`ProcessSet`] (each member killed and restarted on its own), while seeded faults are
//! injected — kill -9 and a restart of each process kind, SIGSTOP of 10–500 ms, a second
//! supervisor, operator swaps, monitors attaching and freezing. Everything is checked from the plant's side,
//! on the `sensor` samples (what the motor really got, `applied_torque`) and on the
//! `events` of the loop, which an observer thread of this process reads in full:
//!
//! - every applied torque is finite and within `supervisor.torque_limit_nm`;
//! - every swap and failover steps the composed torque by at most `--max-swap-step`,
//!   both as the supervisor measured it (its event's Δu, against the in-step
//!   prediction) and as the plant saw it (no spike at that tick above the bound plus
//!   the torque's own change on the ticks either side);
//! - every fault of a loop process is answered by the events it must cause (a silent
//!   controller by "stopped answering", a silent supervisor or reference by the plant's
//!   deadline misses, a restarted plant by the supervisor's new run), and the loop is
//!   ticking again within [`RECOVERY`];
//! - the plant's ticks are consecutive within each run: none is lost;
//! - a second supervisor exits 1 naming the one already running;
//! - at the end every process stops cleanly on SIGINT and nothing of the namespace is
//!   left (no process, no iceoryx2 file).
//!
//! The faults come one of each kind first, in a seeded order, then at random until the
//! soak's length has passed. `cargo bench -p lashless-tests --bench chaos` runs it
//! (LASHLESS_CHAOS_S, LASHLESS_CHAOS_SEED); the suite runs the first round
//! (`tests/tests/suite/chaos.rs`).

#![allow(clippy::unwrap_used)] // test support: a failed step is a failed soak

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use lashless::io::{ipc, topics};
use lashless::model::sensing::SplitMix64;
use lashless::wire::{EventKind, EventSample, decode_name};

use crate::{
    FIFO_PRIORITY, Proc, bin, code, eventually, iceoryx_files, namespace, processes_mentioning,
    remove_iceoryx_files, run, scratch,
};
use lashless_process::set::{self, Placement, ProcessSet};

/// How long the loop may take to tick again after a fault ends.
pub const RECOVERY: Duration = Duration::from_secs(10);
/// Ticks the loop must complete after a fault for it to count as survived.
const ALIVE_TICKS: u64 = 200;
/// The swap bound the supervisor runs with (its default), N·m.
pub const MAX_SWAP_STEP: f64 = 0.5;

/// The soak's parameters.
#[derive(Debug, Clone, Copy)]
pub struct Options {
    /// How long faults are injected.
    pub duration: Duration,
    /// The fault schedule's seed.
    pub seed: u64,
}

impl Options {
    /// From `LASHLESS_CHAOS_S` and `LASHLESS_CHAOS_SEED`, else `default_s` and a seed
    /// from the clock. A soak injects one fault of each kind first, then random ones
    /// until `duration` has passed (0: the first round only).
    pub fn from_env(default_s: f64) -> Options {
        let secs = std::env::var("LASHLESS_CHAOS_S")
            .ok()
            .map(|v| v.parse::<f64>().unwrap_or_else(|_| panic!("LASHLESS_CHAOS_S={v:?}")))
            .unwrap_or(default_s);
        assert!(secs.is_finite() && secs >= 0.0, "LASHLESS_CHAOS_S={secs} is not a duration");
        let seed = std::env::var("LASHLESS_CHAOS_SEED")
            .ok()
            .map(|v| v.parse::<u64>().unwrap_or_else(|_| panic!("LASHLESS_CHAOS_SEED={v:?}")))
            .unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(1, |d| d.as_nanos() as u64)
            });
        Options { duration: Duration::from_secs_f64(secs), seed }
    }
}

/// The processes of the loop, each restartable with its own command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Role {
    Plant,
    Reference,
    Supervisor,
    Contact(char),
    Backlash(char),
}

impl Role {
    const ALL: [Role; 7] = [
        Role::Plant,
        Role::Reference,
        Role::Supervisor,
        Role::Contact('a'),
        Role::Contact('b'),
        Role::Backlash('a'),
        Role::Backlash('b'),
    ];

    fn name(self) -> String {
        match self {
            Role::Plant => "plant".into(),
            Role::Reference => "reference".into(),
            Role::Supervisor => "supervisor".into(),
            Role::Contact(c) => format!("contact-{c}"),
            Role::Backlash(c) => format!("backlash-{c}"),
        }
    }

    fn kind(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Reference => "reference",
            Role::Supervisor => "supervisor",
            Role::Contact(_) | Role::Backlash(_) => "controller",
        }
    }

    /// Its process: as `lashctl up --cpus 0` deploys a loop on this machine (the
    /// harness, its observer and the monitors have the other CPU), with the placement of
    /// [`placement`].
    fn role(self, ns: &str, cfg: &Path) -> set::Role {
        let (exe, extra): (&str, Vec<String>) = match self {
            Role::Plant => ("plant-proc", vec![]),
            Role::Reference => ("reference-proc", vec![]),
            Role::Supervisor => ("supervisor-proc", vec![]),
            Role::Contact(_) => (
                "controller-proc",
                vec!["--slot".into(), "contact".into(), "--instance".into(), self.name()],
            ),
            Role::Backlash(_) => (
                "controller-proc",
                vec!["--slot".into(), "backlash".into(), "--instance".into(), self.name()],
            ),
        };
        set::Role::new(&self.name(), bin(exe), true)
            .args(["--namespace", ns, "--config"])
            .args([cfg])
            .args(["--clock", "realtime"])
            .args(extra)
    }
}

/// CPU 0, `SCHED_FIFO` where permitted.
fn placement() -> Placement {
    let fifo = set::fifo_permitted(FIFO_PRIORITY.parse().unwrap_or(50));
    Placement { cpus: Some(vec![0]), fifo: fifo.then(|| FIFO_PRIORITY.parse().unwrap_or(50)) }
}

/// What the observer saw, in arrival order.
#[derive(Debug, Default)]
struct Seen {
    /// (when, tick, applied torque) of every sensor sample.
    sensor: Vec<(Instant, u64, f64)>,
    /// (arrival, tick, mode) of every actuator sample.
    actuator: Vec<(Instant, u64, u8)>,
    events: Vec<(Instant, EventSample)>,
}

/// Reads `sensor`, `actuator` and `events` of the namespace in full until `stop`.
fn observe(ns: String, seen: Arc<Mutex<Seen>>, stop: Arc<AtomicBool>, up: Arc<AtomicBool>) {
    let ep = ipc::Endpoint::open(&ns, "chaos-observer").unwrap();
    let sensor = ep.topic::<topics::Sensor>().unwrap();
    let sensor_rx = sensor.receiver(ipc::RECORDER_BUFFER).unwrap();
    let actuator_rx =
        ep.topic::<topics::Actuator>().unwrap().receiver(ipc::RECORDER_BUFFER).unwrap();
    let events_rx = ep.topic::<topics::Events>().unwrap().receiver(ipc::RECORDER_BUFFER).unwrap();
    up.store(true, Ordering::SeqCst);
    while !stop.load(Ordering::SeqCst) {
        {
            let mut s = seen.lock().unwrap();
            let now = Instant::now();
            while let Ok(Some(x)) = sensor_rx.try_recv() {
                s.sensor.push((now, x.tick, x.applied_torque));
            }
            while let Ok(Some(a)) = actuator_rx.try_recv() {
                s.actuator.push((now, a.tick, a.mode));
            }
            while let Ok(Some(e)) = events_rx.try_recv() {
                s.events.push((now, e));
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// One injected fault.
#[derive(Debug, Clone)]
enum Fault {
    Kill(Role),
    Stop(Role, Duration),
    SecondSupervisor,
    Swap(&'static str),
    Monitor(Duration),
}

impl Fault {
    fn label(&self) -> String {
        match self {
            Fault::Kill(r) => format!("kill -9 + restart: {}", r.kind()),
            Fault::Stop(r, _) => format!("SIGSTOP 10-500 ms: {}", r.kind()),
            Fault::SecondSupervisor => "second supervisor".into(),
            Fault::Swap(_) => "operator swap".into(),
            Fault::Monitor(_) => "monitor attached, frozen".into(),
        }
    }

    /// One fault of every kind, on each process kind (contact and backlash controllers
    /// both) and each swap slot, in a seeded order (the last is injected first).
    fn one_of_each(rng: &mut SplitMix64) -> Vec<Fault> {
        let roles = [
            Role::Plant,
            Role::Reference,
            Role::Supervisor,
            Role::Contact('a'),
            Role::Backlash('b'),
        ];
        let ms = |rng: &mut SplitMix64, lo: u64, hi: u64| {
            Duration::from_millis(lo + (rng.unit() * (hi - lo) as f64) as u64)
        };
        let mut plan: Vec<Fault> = roles.iter().map(|&r| Fault::Kill(r)).collect();
        for r in roles {
            plan.push(Fault::Stop(r, ms(rng, 10, 500)));
        }
        plan.extend([Fault::SecondSupervisor, Fault::Swap("contact"), Fault::Swap("backlash")]);
        plan.push(Fault::Monitor(ms(rng, 200, 1000)));
        for i in (1..plan.len()).rev() {
            plan.swap(i, ((rng.unit() * (i + 1) as f64) as usize).min(i));
        }
        plan
    }

    fn draw(rng: &mut SplitMix64) -> Fault {
        let pick = |rng: &mut SplitMix64, n: usize| ((rng.unit() * n as f64) as usize).min(n - 1);
        let role = Role::ALL[pick(rng, Role::ALL.len())];
        match pick(rng, 10) {
            0..=3 => Fault::Kill(role),
            4..=6 => Fault::Stop(role, Duration::from_millis(10 + pick(rng, 491) as u64)),
            7 => Fault::SecondSupervisor,
            8 => Fault::Swap(if pick(rng, 2) == 0 { "contact" } else { "backlash" }),
            _ => Fault::Monitor(Duration::from_millis(200 + pick(rng, 801) as u64)),
        }
    }
}

/// One row of the report.
#[derive(Debug, Clone, Default)]
pub struct Row {
    /// Faults injected.
    pub injected: u32,
    /// Faults after which the loop ticked again within [`RECOVERY`], with their events.
    pub survived: u32,
    /// Violations attributed to this kind of fault.
    pub violations: u32,
}

/// What a soak found.
#[derive(Debug, Clone)]
pub struct Report {
    /// The seed of the fault schedule.
    pub seed: u64,
    /// How long faults were injected.
    pub duration: Duration,
    /// Per fault kind.
    pub rows: BTreeMap<String, Row>,
    /// Every violation, described.
    pub violations: Vec<String>,
    /// Sensor samples seen (plant ticks), runs (plant starts), deadline misses reported.
    pub ticks: u64,
    /// Plant runs (a restarted plant begins a new one).
    pub runs: u64,
    /// Failover and swap events seen.
    pub switches: u64,
    /// Of those, the ones whose tick the plant-side step check could see whole (all
    /// neighbouring ticks there, no mode change around it).
    pub switches_checked: u64,
    /// The largest |Δu| of a swap or failover event, N·m.
    pub max_switch_du: f64,
    /// The largest |applied torque|, N·m.
    pub max_torque: f64,
    /// Where the soak's record is: `faults.csv` (what was injected when, and how it
    /// ended), `sensor.csv` (every plant sample seen: tick, applied torque) and
    /// `events.csv`.
    pub dir: PathBuf,
}

impl Report {
    /// Faults injected in all.
    pub fn faults(&self) -> u32 {
        self.rows.values().map(|r| r.injected).sum()
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "chaos soak: seed {} ({} s of faults)",
            self.seed,
            self.duration.as_secs_f64()
        )?;
        writeln!(f, "| fault | injected | survived | violations |")?;
        writeln!(f, "|---|---:|---:|---:|")?;
        let (mut i, mut s) = (0, 0);
        for (k, r) in &self.rows {
            writeln!(f, "| {k} | {} | {} | {} |", r.injected, r.survived, r.violations)?;
            i += r.injected;
            s += r.survived;
        }
        writeln!(f, "| **all** | **{i}** | **{s}** | **{}** |", self.violations.len())?;
        writeln!(
            f,
            "plant ticks seen {} in {} runs; {} swaps and failovers ({} checked at the plant), largest |du| {:.4} N*m; largest |applied torque| {:.3} N*m",
            self.ticks,
            self.runs,
            self.switches,
            self.switches_checked,
            self.max_switch_du,
            self.max_torque
        )?;
        writeln!(f, "record: {}/{{faults,sensor,events}}.csv", self.dir.display())?;
        for v in &self.violations {
            writeln!(f, "VIOLATION: {v}")?;
        }
        Ok(())
    }
}

struct Soak {
    ns: String,
    cfg: PathBuf,
    /// The loop's processes, each logging to `logs/NAME.log` of the soak's folder.
    procs: ProcessSet,
    logs: PathBuf,
    seen: Arc<Mutex<Seen>>,
    /// The last swap accepted, as its event begins ("contact: contact-a -> contact-b").
    swapped: Option<String>,
}

impl Soak {
    fn spawn(&mut self, role: Role) {
        let log = self.logs.join(format!("{}.log", role.name()));
        self.procs.start(role.role(&self.ns, &self.cfg), Some(&log)).unwrap();
    }

    fn lashctl(&self, args: &[&str]) -> std::process::Output {
        let mut c = Command::new(bin("lashctl"));
        c.args(&args[..1]).args(["--namespace", &self.ns]).args(&args[1..]);
        run("lashctl", &mut c, Duration::from_secs(30))
    }

    /// Whether the supervisor reports every instance of [`Role::ALL`] warm.
    fn all_warm(&self) -> bool {
        let status = self.lashctl(&["status", "--json"]);
        let v: serde_json::Value = serde_json::from_slice(&status.stdout).unwrap_or_default();
        v["instances"]
            .as_array()
            .is_some_and(|i| i.len() == 4 && i.iter().all(|i| i["warm"] == true))
    }

    /// Sensor samples and actuator samples seen so far.
    fn counts(&self) -> (usize, usize) {
        let s = self.seen.lock().unwrap();
        (s.sensor.len(), s.actuator.len())
    }

    /// Whether the loop completes [`ALIVE_TICKS`] ticks (the plant samples, the
    /// supervisor commands) within [`RECOVERY`] of now.
    fn ticks_again(&self) -> bool {
        let (s0, a0) = self.counts();
        let n = ALIVE_TICKS as usize;
        eventually(RECOVERY, || {
            let (s, a) = self.counts();
            s >= s0 + n && a >= a0 + n
        })
    }

    /// Events seen since `since` that answer the fault.
    fn answered(&self, fault: &Fault, since: Instant) -> bool {
        let s = self.seen.lock().unwrap();
        let evs = s.events.iter().filter(|(t, _)| *t >= since).map(|(_, e)| e);
        let kinds_of = |e: &EventSample| EventKind::from_u32(e.kind);
        let mut evs = evs.map(|e| (kinds_of(e), decode_name(&e.detail).to_string()));
        match fault {
            Fault::Kill(role) | Fault::Stop(role, _) => match role {
                // A silent controller: the supervisor says so (and, if it was in charge,
                // fails it over).
                Role::Contact(_) | Role::Backlash(_) => {
                    let who = format!("{} stopped answering", role.name());
                    evs.any(|(_, d)| d.contains(&who))
                }
                // A silent supervisor or reference: no command by the deadline, which the
                // plant reports (and, gone for good, the supervisor's loss).
                Role::Supervisor | Role::Reference => evs
                    .any(|(k, _)| matches!(k, Some(EventKind::DeadlineMiss | EventKind::PeerLost))),
                // A restarted plant is a new run; a stalled one misses its deadlines.
                Role::Plant => evs.any(|(k, d)| {
                    matches!(k, Some(EventKind::DeadlineMiss))
                        || k == Some(EventKind::Rejoined) && d.contains("plant restarted")
                }),
            },
            // An accepted swap is a swap event naming both instances.
            Fault::Swap(_) => self.swapped.as_ref().is_none_or(|what| {
                evs.any(|(k, d)| k == Some(EventKind::Swap) && d.starts_with(what.as_str()))
            }),
            // Refused at start (checked by `inject`), or a reader the loop never waits for.
            Fault::SecondSupervisor | Fault::Monitor(_) => true,
        }
    }

    /// Injects one fault; `Err` describes what went wrong at once.
    fn inject(&mut self, fault: &Fault, rng: &mut SplitMix64) -> Result<(), String> {
        match fault {
            Fault::Kill(role) => {
                let name = role.name();
                self.procs.signal(&name, libc::SIGKILL);
                if self.procs.wait_for(&name, Duration::from_secs(10)).is_none() {
                    return Err(format!("{name} did not die of SIGKILL"));
                }
                // Down for a while (part of the fault), then back.
                std::thread::sleep(Duration::from_millis(50 + (rng.unit() * 250.0) as u64));
                self.procs.restart(&name).map_err(|e| format!("restarting {name}: {e}"))?;
            }
            Fault::Stop(role, d) => {
                self.procs.signal(&role.name(), libc::SIGSTOP);
                std::thread::sleep(*d); // the stall is the fault
                self.procs.signal(&role.name(), libc::SIGCONT);
            }
            Fault::SecondSupervisor => {
                let second = Role::Supervisor.role(&self.ns, &self.cfg);
                let out = run(
                    "second supervisor",
                    Command::new(&second.program).args(&second.args),
                    Duration::from_secs(30),
                );
                let err = String::from_utf8_lossy(&out.stderr);
                if code(&out.status) != 1 || !err.contains("another supervisor already runs") {
                    return Err(format!("a second supervisor exited {}: {err}", code(&out.status)));
                }
            }
            Fault::Swap(slot) => {
                let status = self.lashctl(&["status", "--json"]);
                let v: serde_json::Value =
                    serde_json::from_slice(&status.stdout).unwrap_or_default();
                let active = v["active"][*slot].as_str().unwrap_or("").to_string();
                let to =
                    if active.ends_with("-a") { format!("{slot}-b") } else { format!("{slot}-a") };
                let out = self.lashctl(&["swap", "--slot", slot, "--to", &to, "--json"]);
                self.swapped =
                    (code(&out.status) == 0).then(|| format!("{slot}: {active} -> {to}"));
                // Accepted (0) or refused with a reason (1, e.g. not warm yet after a
                // restart): either is the swap working.
                if !matches!(code(&out.status), 0 | 1) {
                    return Err(format!(
                        "lashctl swap exited {}: {}",
                        code(&out.status),
                        String::from_utf8_lossy(&out.stderr)
                    ));
                }
            }
            Fault::Monitor(d) => {
                let mut c = Command::new(bin("lashctl"));
                c.args(["echo", "sensor", "--namespace", &self.ns]);
                let m = Proc::spawn("lashctl echo", &mut c);
                if !eventually(Duration::from_secs(10), || m.stdout_now().contains("tick")) {
                    return Err("the monitor printed no sample within 10 s".into());
                }
                m.signal(libc::SIGSTOP);
                std::thread::sleep(*d); // frozen for as long as the fault says
                m.signal(libc::SIGCONT);
                m.signal(libc::SIGINT);
                let out = m.wait(Duration::from_secs(10));
                if code(&out.status) != 0 {
                    return Err(format!(
                        "the frozen monitor exited {}: {}",
                        code(&out.status),
                        String::from_utf8_lossy(&out.stderr)
                    ));
                }
            }
        }
        Ok(())
    }
}

/// Runs a soak and reports; panics only when the harness itself cannot run.
pub fn soak(opts: Options) -> Report {
    let ns = namespace("chaos");
    let dir = scratch("chaos");
    let cfg = dir.join("run.toml");
    let out = run(
        "lashctl scenario",
        Command::new(bin("lashctl")).args(["scenario", "--duration", "0", "--out"]).arg(&cfg),
        Duration::from_secs(30),
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    let limit = lashless::config::Config::default().supervisor.torque_limit_nm;
    let seen = Arc::new(Mutex::new(Seen::default()));
    let (stop, up) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
    let observer = {
        let (ns, seen, stop, up) = (ns.clone(), seen.clone(), stop.clone(), up.clone());
        std::thread::spawn(move || observe(ns, seen, stop, up))
    };
    assert!(eventually(Duration::from_secs(10), || up.load(Ordering::SeqCst)));
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).unwrap();
    let procs = ProcessSet::new(placement());
    let mut soak = Soak { ns: ns.clone(), cfg, procs, logs, seen: seen.clone(), swapped: None };
    for role in Role::ALL {
        soak.spawn(role);
    }
    let mut violations = Vec::new();
    let mut rows: BTreeMap<String, Row> = BTreeMap::new();
    if !soak.ticks_again() {
        violations.push("the loop did not start".to_string());
    }
    // Past the first traversal and warm-up: every instance warm.
    if !eventually(RECOVERY, || soak.all_warm()) {
        violations.push("the standbys did not become warm".to_string());
    }
    let mut rng = SplitMix64::new(opts.seed);
    let mut plan = Fault::one_of_each(&mut rng);
    let start = Instant::now();
    let mut n = 0u32;
    let mut log = String::from("fault,at_s,what,survived\n");
    while !plan.is_empty() || start.elapsed() < opts.duration {
        let fault = plan.pop().unwrap_or_else(|| Fault::draw(&mut rng));
        n += 1;
        let row = rows.entry(fault.label()).or_default();
        row.injected += 1;
        let at = Instant::now();
        let mut ok = true;
        if let Err(e) = soak.inject(&fault, &mut rng) {
            violations.push(format!("fault {n} ({fault:?}): {e}"));
            ok = false;
        }
        let alive = soak.ticks_again();
        if !alive {
            violations.push(format!(
                "fault {n} ({fault:?}): the loop did not tick again within {RECOVERY:?}"
            ));
        }
        // Events come from the observer's polling: give the last ones a moment.
        let answered = eventually(Duration::from_secs(2), || soak.answered(&fault, at));
        if !answered {
            violations.push(format!("fault {n} ({fault:?}): no event answers it"));
        }
        let what = format!("{fault:?}").replace(',', ";");
        let at_s = at.duration_since(start).as_secs_f64();
        log += &format!("{n},{at_s:.3},{what},{}\n", ok && alive && answered);
        let row = rows.get_mut(&fault.label()).unwrap();
        if ok && alive && answered {
            row.survived += 1;
        } else {
            row.violations += 1;
        }
        // The loop runs undisturbed a while before the next fault (the schedule's gap).
        std::thread::sleep(Duration::from_millis(100 + (rng.unit() * 400.0) as u64));
    }
    // The end: every process stops cleanly on SIGINT, nothing is left.
    for role in Role::ALL {
        let name = role.name();
        soak.procs.signal(&name, libc::SIGINT);
        let code = soak.procs.wait_for(&name, Duration::from_secs(15));
        if code != Some(0) {
            let log = std::fs::read(soak.logs.join(format!("{name}.log"))).unwrap_or_default();
            violations.push(format!("{name} exited {code:?} on SIGINT: {}", tail(&log)));
        }
    }
    soak.procs.stop(set::STOP_GRACE);
    stop.store(true, Ordering::SeqCst);
    observer.join().unwrap();
    let _ = Command::new(bin("lashctl")).args(["cleanup", "--namespace", &ns]).output();
    if !eventually(Duration::from_secs(5), || processes_mentioning(&ns).is_empty()) {
        violations.push(format!("processes left: {:?}", processes_mentioning(&ns)));
    }
    if !eventually(Duration::from_secs(5), || iceoryx_files(&ns).is_empty()) {
        violations.push(format!("iceoryx2 files left: {:?}", iceoryx_files(&ns)));
        remove_iceoryx_files(&ns);
    }
    let seen = std::mem::take(&mut *seen.lock().unwrap());
    let mut sensor_csv = String::from("tick,applied_torque\n");
    for (_, tick, torque) in &seen.sensor {
        sensor_csv += &format!("{tick},{torque}\n");
    }
    let mut events_csv = String::from("tick,kind,value,detail\n");
    for (_, e) in &seen.events {
        let kind = EventKind::from_u32(e.kind).map_or("?", EventKind::name);
        let detail = decode_name(&e.detail).replace([',', '\n'], ";");
        events_csv += &format!("{},{kind},{},{detail}\n", e.tick, e.value);
    }
    for (name, text) in
        [("faults.csv", log), ("sensor.csv", sensor_csv), ("events.csv", events_csv)]
    {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let mut report = Report {
        seed: opts.seed,
        duration: opts.duration,
        rows,
        violations,
        ticks: seen.sensor.len() as u64,
        runs: 0,
        switches: 0,
        switches_checked: 0,
        max_switch_du: 0.0,
        max_torque: 0.0,
        dir,
    };
    check_plant_side(&seen, limit, &mut report);
    report
}

/// The checks on what the plant applied and the events, over the whole soak.
fn check_plant_side(seen: &Seen, limit: f64, report: &mut Report) {
    let mut v = Vec::new();
    // Applied torques, and ticks consecutive within each run.
    let mut previous: Option<u64> = None;
    for &(_, tick, torque) in &seen.sensor {
        if !torque.is_finite() || torque.abs() > limit + 1e-9 {
            v.push(format!("tick {tick}: applied torque {torque} (limit {limit})"));
        }
        report.max_torque = report.max_torque.max(torque.abs());
        match previous {
            None => report.runs += 1,
            Some(0) if tick == 0 => {} // tick 0 sent again until the loop answers
            Some(_) if tick == 0 => report.runs += 1, // a restarted plant
            Some(p) if tick == p + 1 => {}
            Some(p) => {
                v.push(format!("plant ticks {p} -> {tick}: {} lost", tick.saturating_sub(p + 1)))
            }
        }
        previous = Some(tick);
    }
    // Swaps and failovers: the supervisor's Δu, and the plant's view of that tick. The
    // torque applied over [k, k+1) is reported with the sample of tick k+1; map per run
    // by arrival order (a tick number repeats after a restart).
    for (at, e) in &seen.events {
        if !matches!(EventKind::from_u32(e.kind), Some(EventKind::Failover | EventKind::Swap)) {
            continue;
        }
        report.switches += 1;
        let detail = decode_name(&e.detail).to_string();
        if e.value.is_finite() {
            report.max_switch_du = report.max_switch_du.max(e.value.abs());
        }
        if e.value.is_nan() || e.value.abs() > MAX_SWAP_STEP + 1e-9 {
            v.push(format!(
                "tick {}: {detail}: |du| {} above the bound {MAX_SWAP_STEP}",
                e.tick, e.value
            ));
        }
        let spike = plant_step_at(seen, e.tick, *at);
        report.switches_checked += u64::from(spike.is_some());
        if let Some(spike) = spike
            && spike > MAX_SWAP_STEP + 1e-9
        {
            v.push(format!(
                "tick {}: {detail}: the applied torque stepped {spike:.4} N*m more than on the ticks either side"
            , e.tick));
        }
    }
    report.violations.extend(v);
}

/// At the switch tick `k` (the first tick of the new output): how much more the applied
/// torque stepped from k−1 to k than on the neighbouring ticks, in the run the event
/// (seen at `at`) belongs to; `None` when those ticks are not all there, or the mode
/// changed around k (a mode switch steps the torque by design).
fn plant_step_at(seen: &Seen, k: u64, at: Instant) -> Option<f64> {
    if k < 2 {
        return None;
    }
    // The sensor sample of tick k+2 nearest before the event arrived or just after.
    let idx = seen
        .sensor
        .iter()
        .rposition(|&(t, tick, _)| tick == k + 2 && t <= at + Duration::from_secs(1))?;
    if idx < 4 {
        return None;
    }
    let w = &seen.sensor[idx - 4..=idx]; // ticks k−2 .. k+2: applied over k−3 .. k+1
    if w.windows(2).any(|p| p[1].1 != p[0].1 + 1) {
        return None;
    }
    let applied: Vec<f64> = w.iter().map(|s| s.2).collect(); // over k−3, k−2, k−1, k, k+1
    // The modes of the same run: a restarted plant repeats the tick numbers later.
    let modes: Vec<u8> = (k - 1..=k + 1)
        .filter_map(|t| {
            let late = at + Duration::from_secs(1);
            seen.actuator.iter().rev().find(|a| a.1 == t && a.0 <= late).map(|a| a.2)
        })
        .collect();
    if modes.len() < 3 || modes.windows(2).any(|m| m[0] != m[1]) {
        return None;
    }
    let d = |i: usize| (applied[i] - applied[i - 1]).abs();
    let (before, at_switch, after) = (d(2), d(3), d(4));
    Some(at_switch - before.max(after))
}

fn tail(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    let lines: Vec<&str> = s.lines().collect();
    lines[lines.len().saturating_sub(3)..].join(" | ")
}

#[cfg(test)]
mod tests {
    //! The plant-side checks on made-up observations: each finds what it must.
    use super::*;
    use lashless::wire::EventSample;

    /// A run of `n` ticks whose applied torque ramps by 0.01 N·m a tick, in contact.
    fn ramp(n: u64) -> Seen {
        let t0 = Instant::now();
        Seen {
            sensor: (0..n).map(|k| (t0, k, 0.01 * k as f64)).collect(),
            actuator: (0..n).map(|k| (t0, k, 0)).collect(),
            events: Vec::new(),
        }
    }

    fn report() -> Report {
        Report {
            seed: 0,
            duration: Duration::ZERO,
            rows: BTreeMap::new(),
            violations: Vec::new(),
            ticks: 0,
            runs: 0,
            switches: 0,
            switches_checked: 0,
            max_switch_du: 0.0,
            max_torque: 0.0,
            dir: PathBuf::new(),
        }
    }

    fn failover_at(seen: &mut Seen, tick: u64, du: f64) {
        let at = seen.sensor[0].0;
        let e = EventSample::new(tick, EventKind::Failover, du, "contact: a -> b");
        seen.events.push((at, e));
    }

    #[test]
    fn a_smooth_run_with_a_bumpless_failover_passes() {
        let mut seen = ramp(100);
        failover_at(&mut seen, 50, 0.0);
        let mut r = report();
        check_plant_side(&seen, 100.0, &mut r);
        assert!(r.violations.is_empty(), "{:?}", r.violations);
        assert_eq!((r.runs, r.switches, r.switches_checked), (1, 1, 1));
    }

    #[test]
    fn a_torque_step_at_a_failover_a_large_du_a_lost_tick_and_an_over_limit_torque_are_found() {
        let mut seen = ramp(100);
        // Applied over [50, 51) is reported by the sample of tick 51: 0.8 N·m more from 50 on.
        for s in seen.sensor.iter_mut().filter(|s| s.1 >= 51) {
            s.2 += 0.8;
        }
        failover_at(&mut seen, 50, 0.7);
        seen.sensor.remove(80);
        seen.sensor[90].2 = f64::NAN;
        seen.sensor[91].2 = 150.0;
        let mut r = report();
        check_plant_side(&seen, 100.0, &mut r);
        let v = r.violations.join("\n");
        assert!(v.contains("tick 50: contact: a -> b: the applied torque stepped 0.8000"), "{v}");
        assert!(v.contains("|du| 0.7 above the bound"), "{v}");
        assert!(v.contains("plant ticks 79 -> 81: 1 lost"), "{v}");
        assert!(v.contains("applied torque NaN") && v.contains("applied torque 150"), "{v}");
        assert_eq!(r.violations.len(), 5, "{v}");
    }

    #[test]
    fn a_mode_change_at_the_switch_is_not_judged_and_a_restart_is_a_new_run() {
        let mut seen = ramp(100);
        seen.actuator[50].2 = 1;
        failover_at(&mut seen, 50, 0.0);
        let t = seen.sensor[0].0;
        seen.sensor.extend([(t, 0, 0.0), (t, 0, 0.0), (t, 1, 0.0)]);
        let mut r = report();
        check_plant_side(&seen, 100.0, &mut r);
        assert!(r.violations.is_empty(), "{:?}", r.violations);
        assert_eq!((r.runs, r.switches_checked), (2, 0));
    }

    #[test]
    fn a_switch_is_judged_by_the_modes_of_its_own_run_not_a_later_one() {
        // A traversal starts at the failover's tick (the torque jumps, the mode changes);
        // a second run after a plant restart, long after, repeats the ticks in contact.
        let mut seen = ramp(100);
        for s in seen.sensor.iter_mut().filter(|s| s.1 >= 51) {
            s.2 += 80.0;
        }
        seen.actuator[50].2 = 1;
        failover_at(&mut seen, 50, 0.0);
        let later = seen.sensor[0].0 + Duration::from_secs(5);
        seen.sensor.extend((0..100).map(|k| (later, k, 0.0)));
        seen.actuator.extend((0..100).map(|k| (later, k, 0)));
        let mut r = report();
        check_plant_side(&seen, 100.0, &mut r);
        assert!(r.violations.is_empty(), "{:?}", r.violations);
    }
}
