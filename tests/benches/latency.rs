//! `cargo bench -p lashless-tests --bench latency`: sensor-to-actuator latency of the
//! realtime loop, measured in the same run as a bare ping-pong chain of the same hop
//! count, for each wait strategy, so the report gives Lashless's overhead as a ratio.
//!
//! The loop is the real process set (plant-proc, supervisor-proc, reference-proc and a
//! contact and a backlash controller-proc) in `--clock realtime`; the plant measures
//! from publishing `sensor(k)` to receiving `actuator(k)` and counts a deadline miss
//! when `actuator(k)` is not there by t_{k+1}.
//!
//! The chain is this bench binary re-run as four processes that do nothing but forward
//! ticks over the same topics, wire types, QoS and wait code (`lashless::io::ipc`, i.e.
//! iceoryx2 publish + notify): plant →sensor→ supervisor →cycle→ 2 controllers
//! →control/contact, control/backlash→ supervisor →actuator→ plant. Four hops with a
//! fan-out of two, paced and timed exactly like plant-proc. What Lashless adds on top
//! is its work per tick (plant integration, mode estimation, control laws, arbitration)
//! and the reference process.
//!
//! Each setup is measured in two shapes: four hops (the controllers as processes), and
//! two hops (`supervisor-proc --inline-controllers`, against a chain whose supervisor
//! answers `sensor(k)` with `actuator(k)` itself).
//!
//! Last, N loops at once (`LASHLESS_BENCH_AXES`, default `1,2,4,8`; empty skips it; the
//! setup `LASHLESS_BENCH_AXES_SETUP`, default `event`): N process sets in namespaces of
//! their own against N bare chains, as a machine that drives N axes runs them.
//!
//! Environment: `LASHLESS_BENCH_ROUNDS` (default 1: each setup and shape measured that
//! many times, bare chain and loop alternated, and the overhead given as the median of
//! the rounds' ratios), `LASHLESS_BENCH_SHAPES` (`four`, `inline`, or both, the default),
//! `LASHLESS_BENCH_TICKS` (default 100000 per measurement), `LASHLESS_BENCH_RATE` (the
//! setups' rate, default 1000 Hz), `LASHLESS_BENCH_SETUPS`
//! (comma-separated `WAIT[+fifo][@CPUS]`, default [`DEFAULT_SETUPS`]: a wait strategy,
//! optionally every process under `chrt -f 50` and pinned with `taskset -c CPUS`; fifo
//! setups are skipped where SCHED_FIFO is not permitted; `@pinned` puts the plant on
//! CPU 0 and the supervisor on CPU 1, each alone with its core, so it is measured with
//! the laws inline only), `LASHLESS_BENCH_RATES` (the zero-miss search, run with the
//! 1 kHz setup that missed least; default `1000,2000,5000,10000`),
//! `LASHLESS_BENCH_LOCKSTEP` (ticks of each lockstep run, bare chains and the loop
//! alternated, default 20000; empty skips it), `LASHLESS_BENCH_TIMELINE` (the setups whose every tick is stamped and shown step by
//! step, `lashless::analysis::profile`; default `event,event@0,spin@pinned`; empty skips
//! it). `spin` for every process is not in the default set: with five busy-polling
//! processes on two cores every hop waits for a 4 ms time slice (the bare chain missed
//! 98.7 % of its ticks, and the Lashless set did not get through 100 s of ticks in
//! 160 s).

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use lashless::analysis::profile::Segment;
use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, WaitStrategy};
use lashless::io::profile::{self, PROFILE_ENV, Profile};
use lashless::io::topics;
use lashless::wire::{
    ActuatorSample, ControlSample, CycleSample, FLAG_END_OF_RUN, SensorSample, Slot,
};
use lashless_process::runtime::{Clock, SystemClock};
use lashless_process::set::{self, Placement, ProcessSet};
use lashless_tests::{
    FIFO_PRIORITY, bin, fifo_permitted, machine, namespace, remove_iceoryx_files, scratch,
};

/// One latency measurement: ticks, deadline misses and the latency percentiles (µs).
#[derive(Debug, Clone, Copy, Default)]
struct Stats {
    ticks: u64,
    misses: u64,
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
    /// Ticks per second: what a lockstep run measures.
    rate: f64,
}

impl Stats {
    fn line(&self) -> String {
        format!(
            "chain: {} ticks, {} deadline misses, latency p50 {:.1} us p99 {:.1} us p99.9 {:.1} us max {:.1} us",
            self.ticks, self.misses, self.p50, self.p99, self.p999, self.max
        )
    }

    /// Parses the latency part of a plant-proc summary or of [`Stats::line`].
    fn parse(text: &str) -> Option<Stats> {
        // The last such line: a log has the logged summary before the printed one.
        let line =
            text.lines().rev().find(|l| l.contains("latency p50") || l.contains(" ticks/s)"))?;
        let after = |key: &str| -> Option<f64> {
            let i = line.find(key)? + key.len();
            line[i..].split_whitespace().next()?.trim_end_matches(',').parse().ok()
        };
        let before = |key: &str| -> Option<f64> {
            let i = line.find(key)?;
            line[..i].split_whitespace().last()?.parse().ok()
        };
        let rate = || {
            before(" ticks/s)").or_else(|| line.split('(').nth(1)?.split(' ').next()?.parse().ok())
        };
        if !line.contains("latency p50") {
            return Some(Stats {
                ticks: before(" ticks")? as u64,
                rate: rate()?,
                ..Stats::default()
            });
        }
        Some(Stats {
            ticks: before(" ticks")? as u64,
            misses: before(" deadline misses")? as u64,
            p50: after("p50 ")?,
            p99: after("p99 ")?,
            p999: after("p99.9 ")?,
            max: after("max ")?,
            rate: rate().unwrap_or(f64::NAN),
        })
    }
}

// ---------------------------------------------------------------------------------
// The chain's roles (this binary re-run with LASHLESS_CHAIN_ROLE set).

struct RoleArgs {
    namespace: String,
    /// Two hops: the supervisor answers itself.
    inline: bool,
    wait: WaitStrategy,
    rate: f64,
    ticks: u64,
}

fn role_args() -> RoleArgs {
    let var = |k: &str| std::env::var(k).unwrap();
    let spin =
        Duration::from_secs_f64(var("LASHLESS_CHAIN_SPIN_US").parse::<f64>().unwrap() * 1e-6);
    RoleArgs {
        namespace: var("LASHLESS_CHAIN_NS"),
        inline: std::env::var("LASHLESS_CHAIN_INLINE").is_ok(),
        wait: WaitStrategy::parse(&var("LASHLESS_CHAIN_WAIT"), spin).unwrap(),
        rate: var("LASHLESS_CHAIN_RATE").parse().unwrap(),
        ticks: var("LASHLESS_CHAIN_TICKS").parse().unwrap(),
    }
}

/// The chain's plant: paces ticks on the wall clock like plant-proc (tick 0 is a
/// handshake that waits for the whole chain), timing sensor → actuator.
fn chain_plant(a: &RoleArgs) {
    let ep = Endpoint::open(&a.namespace, "chain-plant").unwrap();
    let sensor_tx = ep.topic::<topics::Sensor>().unwrap().sender().unwrap();
    let actuator_rx = ep.topic::<topics::Actuator>().unwrap().receiver(LOOP_BUFFER).unwrap();
    let waiter = ipc::Waiter::new(a.wait).unwrap();
    let _g = [waiter.attach(actuator_rx.listener()).unwrap(), waiter.attach_timer().unwrap()];
    let clock = SystemClock::default();
    let period = Duration::from_secs_f64(1.0 / a.rate.max(1e-9));
    // Handshake: resend tick 0 until it comes back (start-up order is free).
    'handshake: loop {
        sensor_tx.send(SensorSample { tick: 0, ..Default::default() }).unwrap();
        let until = clock.now() + Duration::from_millis(20);
        while clock.now() < until {
            while let Some(s) = actuator_rx.next().unwrap() {
                if s.tick == 0 {
                    break 'handshake;
                }
            }
            waiter.wait(Duration::from_millis(5), || actuator_rx.has_samples()).unwrap();
        }
    }
    let mut lat = Vec::with_capacity(a.ticks as usize);
    let mut misses = 0;
    let mut profile = Profile::from_env("plant", profile::PLANT_COLUMNS, Some(a.ticks + 1));
    let t0 = clock.now();
    // Lockstep (rate 0): each tick as soon as the last one's actuator sample is here.
    let lockstep = a.rate == 0.0;
    for k in 1..=a.ticks {
        if !lockstep {
            clock.sleep_until(t0 + period.mul_f64((k - 1) as f64));
        }
        let flags = if k == a.ticks { FLAG_END_OF_RUN } else { 0 };
        // Stamped before the send, as plant-proc does.
        let sent = clock.now();
        profile.stamp(k, profile::col::SENSOR_SENT);
        sensor_tx.send(SensorSample { tick: k, flags, ..Default::default() }).unwrap();
        let deadline =
            if lockstep { sent + Duration::from_secs(10) } else { t0 + period.mul_f64(k as f64) };
        let got = 'wait: loop {
            while let Some(s) = actuator_rx.next().unwrap() {
                if s.tick == k {
                    break 'wait true;
                }
            }
            let now = clock.now();
            if now >= deadline {
                break false;
            }
            waiter.wait(deadline - now, || actuator_rx.has_samples()).unwrap();
        };
        if got {
            profile.stamp(k, profile::col::ACTUATOR_READ);
            lat.push((clock.now() - sent).as_nanos().min(u32::MAX as u128) as u32);
        } else {
            misses += 1;
        }
    }
    profile.finish();
    if lockstep {
        let wall = (clock.now() - t0).as_secs_f64();
        assert_eq!(misses, 0, "a lockstep chain lost {misses} ticks");
        println!("chain: {} ticks in {wall:.3} s ({:.0} ticks/s)", a.ticks, a.ticks as f64 / wall);
        return;
    }
    let [p50, p99, p999, max] = lashless::analysis::metrics::latency_percentiles_us(&mut lat);
    println!("{}", Stats { ticks: a.ticks, misses, p50, p99, p999, max, rate: f64::NAN }.line());
}

/// The chain's supervisor: sensor(k) → cycle(k); control(k) of both slots → actuator(k).
fn chain_supervisor(a: &RoleArgs) {
    let ep = Endpoint::open(&a.namespace, "chain-supervisor").unwrap();
    let sensor_rx = ep.topic::<topics::Sensor>().unwrap().receiver(LOOP_BUFFER).unwrap();
    let control_rx = Slot::ALL.map(|s| ep.control_topic(s).unwrap().receiver(LOOP_BUFFER).unwrap());
    let cycle_tx = ep.topic::<topics::Cycle>().unwrap().sender().unwrap();
    let actuator_tx = ep.topic::<topics::Actuator>().unwrap().sender().unwrap();
    let waiter = ipc::Waiter::new(a.wait).unwrap();
    let _g = [
        waiter.attach(sensor_rx.listener()).unwrap(),
        waiter.attach(control_rx[0].listener()).unwrap(),
        waiter.attach(control_rx[1].listener()).unwrap(),
        waiter.attach_timer().unwrap(),
    ];
    let mut pending: Option<u64> = None;
    let mut answered = [None; 2];
    let mut end = false;
    let mut profile =
        Profile::from_env("supervisor", profile::SUPERVISOR_COLUMNS, Some(a.ticks + 1));
    loop {
        while let Some(s) = sensor_rx.next().unwrap() {
            profile.stamp(s.tick, profile::col::SENSOR_READ);
            end |= s.flags & FLAG_END_OF_RUN != 0;
            pending = Some(s.tick);
            if a.inline {
                answered = [Some(s.tick); 2];
            } else {
                profile.stamp(s.tick, profile::col::CYCLE_SENT);
                cycle_tx
                    .send(CycleSample { tick: s.tick, flags: s.flags, ..Default::default() })
                    .unwrap();
            }
        }
        for (i, rx) in control_rx.iter().enumerate() {
            while let Some(c) = rx.next().unwrap() {
                let column = [profile::col::CONTACT_READ, profile::col::BACKLASH_READ][i];
                profile.stamp(c.tick, column);
                answered[i] = Some(c.tick);
            }
        }
        if let Some(k) = pending
            && answered == [Some(k); 2]
        {
            profile.stamp(k, profile::col::ACTUATOR_SENT);
            actuator_tx.send(ActuatorSample { tick: k, ..Default::default() }).unwrap();
            pending = None;
            if end {
                profile.finish();
                return;
            }
        }
        waiter
            .wait(Duration::from_millis(20), || {
                sensor_rx.has_samples() || control_rx.iter().any(ipc::Receiver::has_samples)
            })
            .unwrap();
    }
}

/// The chain's controller: cycle(k) → control/<slot>(k).
fn chain_controller(a: &RoleArgs, slot: Slot) {
    let ep = Endpoint::open(&a.namespace, &format!("chain-{}", slot.name())).unwrap();
    let cycle_rx = ep.topic::<topics::Cycle>().unwrap().receiver(LOOP_BUFFER).unwrap();
    let control_tx = ep.control_topic(slot).unwrap().sender().unwrap();
    let waiter = ipc::Waiter::new(a.wait).unwrap();
    let _g = [waiter.attach(cycle_rx.listener()).unwrap(), waiter.attach_timer().unwrap()];
    let role = format!("{}-a", slot.name());
    let mut profile = Profile::from_env(&role, profile::CONTROLLER_COLUMNS, Some(a.ticks + 1));
    loop {
        while let Some(c) = cycle_rx.next().unwrap() {
            profile.stamp(c.tick, profile::col::CYCLE_READ);
            profile.stamp(c.tick, profile::col::CONTROL_SENT);
            control_tx.send(ControlSample { tick: c.tick, ..Default::default() }).unwrap();
            if c.flags & FLAG_END_OF_RUN != 0 {
                profile.finish();
                return;
            }
        }
        waiter.wait(Duration::from_millis(20), || cycle_rx.has_samples()).unwrap();
    }
}

// ---------------------------------------------------------------------------------
// The orchestrator.

/// The setups measured unless `LASHLESS_BENCH_SETUPS` says otherwise.
const DEFAULT_SETUPS: &str = "event,spin-then-block,event@0,event+fifo,event+fifo@0,spin@pinned";

/// The loop's shape: the controllers as processes, or inside the supervisor.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    FourHops,
    Inline,
}

impl Shape {
    fn systems(self) -> [&'static str; 2] {
        match self {
            Shape::FourHops => ["bare chain", "Lashless"],
            Shape::Inline => ["bare chain, 2 hops", "Lashless, inline"],
        }
    }
}

#[derive(Debug, Clone)]
struct Setup {
    wait: &'static str,
    fifo: bool,
    cpus: Option<String>,
    rate: f64,
    ticks: u64,
    /// Stamp every tick (`LASHLESS_PROFILE`) and give the timeline.
    profile: bool,
    /// Lockstep: every tick as soon as the last one is done, the rate measured.
    lockstep: bool,
}

impl Setup {
    /// Parses `WAIT[+fifo][@CPUS]`.
    fn parse(text: &str, rate: f64, ticks: u64) -> Setup {
        let (rest, cpus) = match text.split_once('@') {
            Some((r, c)) => (r, Some(c.to_string())),
            None => (text, None),
        };
        let (wait, fifo) = match rest.strip_suffix("+fifo") {
            Some(w) => (w, true),
            None => (rest, false),
        };
        let wait = *WaitStrategy::NAMES
            .iter()
            .find(|n| **n == wait)
            .unwrap_or_else(|| panic!("LASHLESS_BENCH_SETUPS: unknown wait strategy {wait:?}"));
        Setup { wait, fifo, cpus, rate, ticks, profile: false, lockstep: false }
    }

    fn label(&self) -> String {
        let mut l = self.wait.to_string();
        if self.fifo {
            l += &format!(", SCHED_FIFO {FIFO_PRIORITY}");
        }
        if self.pinned() {
            l += ", plant on CPU 0, supervisor on CPU 1";
        } else if let Some(c) = &self.cpus {
            l += &format!(", all on CPU {c}");
        }
        l
    }

    /// `@pinned`: the plant and the supervisor each on a core of its own (CPU 0 and 1),
    /// the reference sleeping beside the plant — two critical processes, so the laws run
    /// inline.
    fn pinned(&self) -> bool {
        self.cpus.as_deref() == Some("pinned")
    }

    /// The shapes of `shapes` this setup can run: a pinned one needs a core per critical
    /// process, so two of them, the laws inline.
    fn shapes<'s>(&self, shapes: &'s [Shape]) -> &'s [Shape] {
        match shapes.iter().position(|&s| s == Shape::Inline) {
            Some(i) if self.pinned() => &shapes[i..=i],
            _ if self.pinned() => &[],
            _ => shapes,
        }
    }

    /// Pins `role` (plant, supervisor, or another) as a pinned setup places it.
    fn pin(&self, name: &str, role: set::Role) -> set::Role {
        match name {
            _ if !self.pinned() => role,
            "supervisor" => role.pinned(vec![1]),
            _ => role.pinned(vec![0]),
        }
    }

    /// Where its processes run: its CPUs, `SCHED_FIFO` if asked.
    fn placement(&self) -> Placement {
        let cpus =
            self.cpus.as_deref().filter(|_| !self.pinned()).map(|c| {
                set::parse_cpus(c).unwrap_or_else(|e| panic!("LASHLESS_BENCH_SETUPS: {e}"))
            });
        let fifo = self.fifo.then(|| FIFO_PRIORITY.parse().unwrap_or(50));
        Placement { cpus, fifo }
    }
}

/// Runs each of `sets` (a folder and its roles) as a process set of its own, all at
/// once, logging into its folder, until the ones named "plant" end (within `budget`);
/// the others then stop by themselves. Each set's plant log.
fn run_sets(s: &Setup, sets: Vec<(PathBuf, Vec<set::Role>)>, budget: Duration) -> Vec<String> {
    let mut running = Vec::new();
    for (dir, roles) in sets {
        let mut procs = ProcessSet::new(s.placement());
        for role in roles {
            let log = dir.join(format!("{}.log", role.name));
            procs.start(role, Some(&log)).unwrap_or_else(|e| panic!("cannot start a process: {e}"));
        }
        running.push((dir, procs));
    }
    let until = std::time::Instant::now() + budget;
    let mut logs = Vec::new();
    for (dir, procs) in &mut running {
        let left = until.saturating_duration_since(std::time::Instant::now());
        let ended = procs.wait_for("plant", left);
        assert!(ended.is_some(), "a plant did not finish within {budget:?}");
        logs.push(std::fs::read_to_string(dir.join("plant.log")).unwrap_or_default());
    }
    for (_, procs) in &mut running {
        procs.wait_all(Duration::from_secs(10));
        procs.stop(set::STOP_GRACE);
    }
    logs
}

/// Removes what a measurement's processes left in its namespace, also when it panics.
struct Cleanup(String);

impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = Command::new(bin("lashctl")).args(["cleanup", "--namespace", &self.0]).output();
        remove_iceoryx_files(&self.0);
    }
}

/// What one loop of a measurement gave: the plant's stats, and the timeline when the
/// setup is profiled.
type Measured = (Stats, Option<Vec<Segment>>);

/// `axes` loops at once, each in its own namespace and folder: what `roles(ns, dir)`
/// starts for one, run by [`run_sets`]; each plant's stats.
fn run_axes(
    s: &Setup,
    tag: &str,
    axes: u32,
    what: &str,
    roles: impl Fn(&str, &Path) -> Vec<set::Role>,
) -> Vec<Measured> {
    let mut cleanups = Vec::new();
    let mut sets = Vec::new();
    for i in 0..axes {
        let axis = if axes == 1 { tag.to_string() } else { format!("{tag}-{i}") };
        let ns = namespace(&axis);
        let dir = scratch(&axis);
        let mut set = roles(&ns, &dir);
        if s.profile {
            set = set.into_iter().map(|r| r.env(PROFILE_ENV, dir.join("profile"))).collect();
        }
        sets.push((dir.clone(), set));
        cleanups.push((Cleanup(ns), dir));
    }
    let budget = Duration::from_secs_f64(s.ticks as f64 / s.rate + 60.0);
    let logs = run_sets(s, sets, budget);
    let mut timelines = Vec::new();
    for (cleanup, dir) in &cleanups {
        timelines.push(s.profile.then(|| {
            lashless::analysis::profile::timeline(&dir.join("profile"))
                .unwrap_or_else(|e| panic!("{what}: {e}"))
        }));
        remove_iceoryx_files(&cleanup.0);
        let _ = std::fs::remove_dir_all(dir);
    }
    logs.iter()
        .map(|text| Stats::parse(text).unwrap_or_else(|| panic!("{what} printed no stats: {text}")))
        .zip(timelines)
        .collect()
}

fn run_chain(s: &Setup, shape: Shape, tag: &str, axes: u32) -> Vec<Measured> {
    let exe = std::env::current_exe().unwrap();
    run_axes(s, tag, axes, "the chain's plant", |ns, _| {
        let role = |name: &str| {
            let r = s.pin(name, set::Role::new(name, &exe, true));
            let r = if shape == Shape::Inline { r.env("LASHLESS_CHAIN_INLINE", "1") } else { r };
            r.env("LASHLESS_CHAIN_ROLE", name)
                .env("LASHLESS_CHAIN_NS", ns)
                .env("LASHLESS_CHAIN_WAIT", s.wait)
                .env("LASHLESS_CHAIN_SPIN_US", "200")
                .env(
                    "LASHLESS_CHAIN_RATE",
                    if s.lockstep { "0".into() } else { s.rate.to_string() },
                )
                .env("LASHLESS_CHAIN_TICKS", s.ticks.to_string())
        };
        let names: &[&str] = match shape {
            Shape::FourHops => &["contact", "backlash", "supervisor", "plant"],
            Shape::Inline => &["supervisor", "plant"],
        };
        names.iter().map(|n| role(n)).collect()
    })
}

fn run_lashless(s: &Setup, shape: Shape, tag: &str, axes: u32) -> Vec<Measured> {
    let duration = s.ticks as f64 / s.rate;
    run_axes(s, tag, axes, "plant-proc", |ns, dir| {
        let cfg = dir.join("run.toml");
        let status = Command::new(bin("lashctl"))
            .args(["scenario", "--duration", &duration.to_string()])
            .args(["--rate", &s.rate.to_string(), "--out"])
            .arg(&cfg)
            .status()
            .unwrap();
        assert!(status.success(), "lashctl scenario failed");
        let role = |name: &str, exe: &str, args: &[&str]| {
            // The reference sleeps whatever the others do (as `lashctl up` runs it).
            let wait = if name == "reference" { "event" } else { s.wait };
            s.pin(
                name,
                set::Role::new(name, bin(exe), true)
                    .args(["--namespace", ns, "--config"])
                    .args([&cfg])
                    .args(["--clock", if s.lockstep { "lockstep" } else { "realtime" }])
                    .args(["--wait", wait])
                    .args(args.iter().copied()),
            )
        };
        let mut roles = Vec::new();
        if shape == Shape::FourHops {
            roles.push(role("contact", "controller-proc", &["--slot", "contact"]));
            roles.push(role("backlash", "controller-proc", &["--slot", "backlash"]));
        }
        roles.push(role("reference", "reference-proc", &[]));
        roles.push(match shape {
            Shape::FourHops => role("supervisor", "supervisor-proc", &[]),
            Shape::Inline => role("supervisor", "supervisor-proc", &["--inline-controllers"]),
        });
        roles.push(role("plant", "plant-proc", &[]));
        roles
    })
}

fn row(label: &str, rate: f64, what: &str, s: &Stats) {
    println!(
        "| {label} | {rate:.0} Hz | {what} | {} | {} ({:.3} %) | {:.1} | {:.1} | {:.1} | {:.1} |",
        s.ticks,
        s.misses,
        100.0 * s.misses as f64 / s.ticks.max(1) as f64,
        s.p50,
        s.p99,
        s.p999,
        s.max
    );
}

fn main() {
    if let Ok(role) = std::env::var("LASHLESS_CHAIN_ROLE") {
        let a = role_args();
        match role.as_str() {
            "plant" => chain_plant(&a),
            "supervisor" => chain_supervisor(&a),
            "contact" => chain_controller(&a, Slot::Contact),
            "backlash" => chain_controller(&a, Slot::Backlash),
            other => panic!("unknown chain role {other}"),
        }
        return;
    }
    if std::env::args().any(|a| a == "--list" || a == "--test") {
        return; // `cargo test --benches` probing: nothing to list.
    }
    let env = |k: &str, d: &str| std::env::var(k).unwrap_or_else(|_| d.to_string());
    let ticks: u64 = env("LASHLESS_BENCH_TICKS", "100000").parse().unwrap();
    let base_rate: f64 = env("LASHLESS_BENCH_RATE", "1000").parse().unwrap();
    let fifo_ok = fifo_permitted();
    let setups: Vec<Setup> = env("LASHLESS_BENCH_SETUPS", DEFAULT_SETUPS)
        .split(',')
        .filter(|t| !t.is_empty())
        .map(|t| Setup::parse(t, base_rate, ticks))
        .filter(|s| {
            if s.fifo && !fifo_ok {
                println!("skipping {}: SCHED_FIFO is not permitted here", s.label());
            }
            !s.fifo || fifo_ok
        })
        .collect();
    let rates: Vec<f64> = env("LASHLESS_BENCH_RATES", "1000,2000,5000,10000")
        .split(',')
        .filter(|t| !t.is_empty())
        .map(|r| r.parse().unwrap())
        .collect();
    let _ = bin("plant-proc"); // builds the binaries before anything is timed
    let header = || {
        println!(
            "| setup | rate | system | ticks | deadline misses | p50 us | p99 us | p99.9 us | max us |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
    };
    let shapes: Vec<Shape> = env("LASHLESS_BENCH_SHAPES", "four,inline")
        .split(',')
        .map(|t| match t {
            "four" => Shape::FourHops,
            "inline" => Shape::Inline,
            other => panic!("LASHLESS_BENCH_SHAPES: unknown shape {other:?} (four, inline)"),
        })
        .collect();
    println!("machine: {}", machine());
    println!("{base_rate} Hz, {ticks} ticks per measurement, spin budget 200 us:");
    header();
    // (setup, shape, bare chain, Lashless), the shapes of a setup measured in turn.
    let rounds: usize = env("LASHLESS_BENCH_ROUNDS", "1").parse().unwrap();
    let mut results = Vec::new();
    for (i, s) in setups.iter().enumerate() {
        for &shape in s.shapes(&shapes) {
            // Rounds alternate the bare chain and the loop: the machine's drift between
            // them is what the median of the rounds' ratios rides out.
            for r in 0..rounds {
                let [bare, ours] = measure(s, shape, &format!("{i}-{r}"));
                results.push((s.clone(), shape, bare, ours));
            }
        }
    }
    let mut keys: Vec<(String, Shape)> = Vec::new();
    for r in &results {
        if !keys.contains(&(r.0.label(), r.1)) {
            keys.push((r.0.label(), r.1));
        }
    }
    let of = |label: &str, shape: Shape| -> Vec<&(Setup, Shape, Stats, Stats)> {
        results.iter().filter(|r| r.0.label() == label && r.1 == shape).collect()
    };
    let list = |v: &[f64]| v.iter().map(|x| format!("x{x:.2}")).collect::<Vec<_>>().join(" ");
    println!(
        "overhead (Lashless / bare chain of the same shape, same run{}):",
        if rounds > 1 { "; the median of the rounds' ratios, then each round's" } else { "" }
    );
    for (label, shape) in &keys {
        let rs = of(label, *shape);
        let p50: Vec<f64> = rs.iter().map(|r| r.3.p50 / r.2.p50).collect();
        let p99: Vec<f64> = rs.iter().map(|r| r.3.p99 / r.2.p99).collect();
        let misses: Vec<String> =
            rs.iter().map(|r| format!("{} vs {}", r.3.misses, r.2.misses)).collect();
        let each = if rounds > 1 {
            format!(" (p50 {}; p99 {})", list(&p50), list(&p99))
        } else {
            String::new()
        };
        println!(
            "  {label} ({}): p50 x{:.2}, p99 x{:.2}, misses {}{each}",
            shape.systems()[1],
            median_of(&p50),
            median_of(&p99),
            misses.join(", ")
        );
    }
    if shapes.len() == 2 {
        println!("inline controllers / four hops, Lashless, same run (medians of the rounds):");
        for (label, _) in keys.iter().filter(|k| k.1 == Shape::FourHops) {
            let (four, inline) = (of(label, Shape::FourHops), of(label, Shape::Inline));
            if inline.is_empty() {
                continue;
            }
            let m = |v: &[&(Setup, Shape, Stats, Stats)], f: fn(&Stats) -> f64| {
                median_of(&v.iter().map(|r| f(&r.3)).collect::<Vec<_>>())
            };
            println!(
                "  {label}: p50 x{:.2}, p99 x{:.2}",
                m(&inline, |s| s.p50) / m(&four, |s| s.p50),
                m(&inline, |s| s.p99) / m(&four, |s| s.p99)
            );
        }
    }
    let best = results
        .iter()
        .filter(|r| r.1 == shapes[0] && !r.0.pinned())
        .min_by(|a, b| (a.3.misses, a.3.p99).partial_cmp(&(b.3.misses, b.3.p99)).unwrap());
    if let Some((best, _, _, _)) = best {
        sweep(best, &rates, &shapes, &header);
    }
    lockstep(&env("LASHLESS_BENCH_LOCKSTEP", "20000"), rounds.max(3), &shapes);
    timelines(&env("LASHLESS_BENCH_TIMELINE", "event,event@0,spin@pinned"), ticks, &shapes);
    axes(&env("LASHLESS_BENCH_AXES", "1,2,4,8"), &env("LASHLESS_BENCH_AXES_SETUP", "event"), ticks);
}

/// The zero-miss search: each rate of `rates` with the setup `best`, both shapes.
fn sweep(best: &Setup, rates: &[f64], shapes: &[Shape], header: &dyn Fn()) {
    println!("rate sweep with the setup that missed least at 1 kHz ({}):", best.label());
    header();
    // (shape, system) -> the highest rate without a miss.
    let mut highest: Vec<(Shape, &str, Option<f64>)> = Vec::new();
    for (i, &rate) in rates.iter().enumerate() {
        let s = Setup { rate, ..best.clone() };
        for &shape in shapes {
            let stats = measure(&s, shape, &format!("r{i}"));
            for (system, st) in shape.systems().into_iter().zip(stats) {
                let at = match highest.iter().position(|h| h.0 == shape && h.1 == system) {
                    Some(at) => at,
                    None => {
                        highest.push((shape, system, None));
                        highest.len() - 1
                    }
                };
                if st.misses == 0 {
                    highest[at].2 = Some(highest[at].2.map_or(rate, |x: f64| x.max(rate)));
                }
            }
        }
    }
    let show =
        |h: Option<f64>| h.map_or("none of those tried".to_string(), |r| format!("{r:.0} Hz"));
    for (_, system, h) in highest {
        println!("highest zero-miss rate, {system}: {}", show(h));
    }
}

/// Lockstep rates (`LASHLESS_BENCH_LOCKSTEP` ticks a run; empty skips it): the bare
/// chain of each shape and the loop, alternated `rounds` times, on both cores and on
/// one. The bare chain's rate is the ceiling of any loop of that many hops that waits
/// on events.
fn lockstep(ticks: &str, rounds: usize, shapes: &[Shape]) {
    if ticks.is_empty() {
        return;
    }
    let ticks: u64 = ticks.parse().unwrap_or_else(|_| panic!("LASHLESS_BENCH_LOCKSTEP: {ticks:?}"));
    println!("lockstep, {ticks} ticks a run, medians of {rounds} alternated runs:");
    println!("| setup | shape | bare chain ticks/s | Lashless ticks/s | Lashless / bare |");
    println!("|---|---|---|---|---|");
    for (i, text) in ["event", "event@0"].into_iter().enumerate() {
        let s = Setup { lockstep: true, ..Setup::parse(text, 1000.0, ticks) };
        for &shape in shapes {
            let (mut bare, mut ours) = (Vec::new(), Vec::new());
            for r in 0..rounds {
                let tag = format!("l{i}{r}{}", if shape == Shape::Inline { "i" } else { "" });
                bare.push(run_chain(&s, shape, &format!("chain{tag}"), 1)[0].0.rate);
                ours.push(run_lashless(&s, shape, &format!("loop{tag}"), 1)[0].0.rate);
            }
            let (b, o) = (median_of(&bare), median_of(&ours));
            let shape_name = match shape {
                Shape::FourHops => "four hops",
                Shape::Inline => "two hops (inline)",
            };
            println!(
                "| {} | {shape_name} | {b:.0} | {o:.0} | x{:.2} |  runs: bare {bare:.0?}, Lashless {ours:.0?}",
                s.label(),
                o / b
            );
        }
    }
}

/// The critical path step by step (every tick stamped, `LASHLESS_PROFILE`), the bare
/// chain beside the loop, for each setup of `list` and each shape.
fn timelines(list: &str, ticks: u64, shapes: &[Shape]) {
    for (i, text) in list.split(',').filter(|t| !t.is_empty()).enumerate() {
        let s = Setup { profile: true, ..Setup::parse(text, 1000.0, ticks) };
        for &shape in s.shapes(shapes) {
            let tag = format!("t{i}{}", if shape == Shape::Inline { "i" } else { "" });
            let bare = run_chain(&s, shape, &format!("chain{tag}"), 1).remove(0);
            let ours = run_lashless(&s, shape, &format!("loop{tag}"), 1).remove(0);
            let [bare_name, ours_name] = shape.systems();
            println!(
                "timeline of a tick, {} ({ours_name}), 1 kHz, {ticks} ticks stamped:",
                s.label()
            );
            println!("| step | {bare_name} p50 us | p99 us | {ours_name} p50 us | p99 us |");
            println!("|---|---|---|---|---|");
            let (b, o) = (bare.1.unwrap_or_default(), ours.1.unwrap_or_default());
            for seg in &o {
                let twin = b.iter().find(|g| g.name == seg.name);
                let (bp50, bp99) = twin.map_or((f64::NAN, f64::NAN), |g| (g.p50_us, g.p99_us));
                println!(
                    "| {} | {bp50:.1} | {bp99:.1} | {:.1} | {:.1} |",
                    seg.name, seg.p50_us, seg.p99_us
                );
            }
        }
    }
}

/// N loops at 1 kHz at once (four hops, each its own namespace) against N bare chains,
/// for each N of `list`: misses summed over the axes, the axes' median p50, their median
/// and worst p99.
fn axes(list: &str, setup: &str, ticks: u64) {
    let counts: Vec<u32> = list
        .split(',')
        .filter(|t| !t.is_empty())
        .map(|t| t.parse().unwrap_or_else(|_| panic!("LASHLESS_BENCH_AXES: {t:?} is no count")))
        .collect();
    if counts.is_empty() {
        return;
    }
    let s = Setup::parse(setup, 1000.0, ticks);
    println!("N loops at once ({}, 1 kHz, {ticks} ticks per axis, four hops):", s.label());
    println!(
        "| axes | system | ticks | deadline misses | p50 us (median axis) | p99 us (median axis) | p99 us (worst axis) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut ratios = Vec::new();
    for n in counts {
        let first = |m: Vec<Measured>| m.into_iter().map(|m| m.0).collect::<Vec<_>>();
        let bare = first(run_chain(&s, Shape::FourHops, &format!("achain{n}"), n));
        let ours = first(run_lashless(&s, Shape::FourHops, &format!("aloop{n}"), n));
        let mut misses = [0; 2];
        for (i, (system, stats)) in
            [("bare chains", &bare), ("Lashless", &ours)].into_iter().enumerate()
        {
            let ticks: u64 = stats.iter().map(|s| s.ticks).sum();
            misses[i] = stats.iter().map(|s| s.misses).sum::<u64>();
            let median = |f: fn(&Stats) -> f64| {
                let mut v: Vec<f64> = stats.iter().map(f).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let worst = stats.iter().map(|s| s.p99).fold(0.0, f64::max);
            println!(
                "| {n} | {system} | {ticks} | {} ({:.3} %) | {:.1} | {:.1} | {worst:.1} |",
                misses[i],
                100.0 * misses[i] as f64 / ticks.max(1) as f64,
                median(|s| s.p50),
                median(|s| s.p99)
            );
        }
        ratios.push((n, misses));
    }
    for (n, [bare, ours]) in ratios {
        println!(
            "  {n} axes: misses Lashless {ours} vs bare chains {bare} (x{:.2})",
            ours as f64 / bare.max(1) as f64
        );
    }
}

/// The median of `v` (the upper one of an even count).
fn median_of(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The bare chain and the Lashless loop of one shape, one after the other: their rows.
fn measure(s: &Setup, shape: Shape, tag: &str) -> [Stats; 2] {
    let short = if shape == Shape::Inline { "i" } else { "" };
    let [bare_name, ours_name] = shape.systems();
    let bare = run_chain(s, shape, &format!("chain{short}{tag}"), 1)[0].0;
    row(&s.label(), s.rate, bare_name, &bare);
    let ours = run_lashless(s, shape, &format!("loop{short}{tag}"), 1)[0].0;
    row(&s.label(), s.rate, ours_name, &ours);
    [bare, ours]
}
