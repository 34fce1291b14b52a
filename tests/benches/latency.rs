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
//! Environment: `LASHLESS_BENCH_TICKS` (default 100000 per measurement),
//! `LASHLESS_BENCH_SETUPS` (comma-separated `WAIT[+fifo][@CPUS]`, default
//! `event,spin-then-block,event@0,event+fifo,event+fifo@0`: a wait strategy,
//! optionally every process under `chrt -f 50` and pinned with `taskset -c CPUS`; fifo
//! setups are skipped where SCHED_FIFO is not permitted), `LASHLESS_BENCH_RATES` (the
//! zero-miss search, run with the 1 kHz setup that missed least; default
//! `1000,2000,5000,10000`). `spin` is not in the default set: with five busy-polling
//! processes on two cores every hop waits for a 4 ms time slice (the bare chain missed
//! 98.7 % of its ticks, and the Lashless set did not get through 100 s of ticks in 160 s).

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use lashless::io::ipc::{self, Endpoint, LOOP_BUFFER, WaitStrategy};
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
        let line = text.lines().rev().find(|l| l.contains("latency p50"))?;
        let after = |key: &str| -> Option<f64> {
            let i = line.find(key)? + key.len();
            line[i..].split_whitespace().next()?.trim_end_matches(',').parse().ok()
        };
        let before = |key: &str| -> Option<f64> {
            let i = line.find(key)?;
            line[..i].split_whitespace().last()?.parse().ok()
        };
        Some(Stats {
            ticks: before(" ticks")? as u64,
            misses: before(" deadline misses")? as u64,
            p50: after("p50 ")?,
            p99: after("p99 ")?,
            p999: after("p99.9 ")?,
            max: after("max ")?,
        })
    }
}

// ---------------------------------------------------------------------------------
// The chain's roles (this binary re-run with LASHLESS_CHAIN_ROLE set).

struct RoleArgs {
    namespace: String,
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
    let period = Duration::from_secs_f64(1.0 / a.rate);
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
    let t0 = clock.now();
    for k in 1..=a.ticks {
        clock.sleep_until(t0 + period.mul_f64((k - 1) as f64));
        let flags = if k == a.ticks { FLAG_END_OF_RUN } else { 0 };
        sensor_tx.send(SensorSample { tick: k, flags, ..Default::default() }).unwrap();
        let sent = clock.now();
        let deadline = t0 + period.mul_f64(k as f64);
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
            lat.push((clock.now() - sent).as_nanos().min(u32::MAX as u128) as u32);
        } else {
            misses += 1;
        }
    }
    let [p50, p99, p999, max] = lashless::analysis::metrics::latency_percentiles_us(&mut lat);
    println!("{}", Stats { ticks: a.ticks, misses, p50, p99, p999, max }.line());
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
    loop {
        while let Some(s) = sensor_rx.next().unwrap() {
            end |= s.flags & FLAG_END_OF_RUN != 0;
            pending = Some(s.tick);
            cycle_tx
                .send(CycleSample { tick: s.tick, flags: s.flags, ..Default::default() })
                .unwrap();
        }
        for (i, rx) in control_rx.iter().enumerate() {
            while let Some(c) = rx.next().unwrap() {
                answered[i] = Some(c.tick);
            }
        }
        if let Some(k) = pending
            && answered == [Some(k); 2]
        {
            actuator_tx.send(ActuatorSample { tick: k, ..Default::default() }).unwrap();
            pending = None;
            if end {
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
    loop {
        while let Some(c) = cycle_rx.next().unwrap() {
            control_tx.send(ControlSample { tick: c.tick, ..Default::default() }).unwrap();
            if c.flags & FLAG_END_OF_RUN != 0 {
                return;
            }
        }
        waiter.wait(Duration::from_millis(20), || cycle_rx.has_samples()).unwrap();
    }
}

// ---------------------------------------------------------------------------------
// The orchestrator.

#[derive(Debug, Clone)]
struct Setup {
    wait: &'static str,
    fifo: bool,
    cpus: Option<String>,
    rate: f64,
    ticks: u64,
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
        Setup { wait, fifo, cpus, rate, ticks }
    }

    fn label(&self) -> String {
        let mut l = self.wait.to_string();
        if self.fifo {
            l += &format!(", SCHED_FIFO {FIFO_PRIORITY}");
        }
        if let Some(c) = &self.cpus {
            l += &format!(", all on CPU {c}");
        }
        l
    }

    /// Where its processes run: its CPUs, `SCHED_FIFO` if asked.
    fn placement(&self) -> Placement {
        let cpus = self
            .cpus
            .as_deref()
            .map(|c| set::parse_cpus(c).unwrap_or_else(|e| panic!("LASHLESS_BENCH_SETUPS: {e}")));
        let fifo = self.fifo.then(|| FIFO_PRIORITY.parse().unwrap_or(50));
        Placement { cpus, fifo }
    }
}

/// Runs `roles` as one process set, logging into `dir`, until the one named "plant"
/// ends (within `budget`); the others then stop by themselves. The plant's log.
fn run_set(s: &Setup, dir: &std::path::Path, roles: Vec<set::Role>, budget: Duration) -> String {
    let mut procs = ProcessSet::new(s.placement());
    for role in roles {
        let log = dir.join(format!("{}.log", role.name));
        procs.start(role, Some(&log)).unwrap_or_else(|e| panic!("cannot start a process: {e}"));
    }
    let ended = procs.wait_for("plant", budget);
    assert!(ended.is_some(), "the plant did not finish within {budget:?}");
    procs.wait_all(Duration::from_secs(10));
    procs.stop(set::STOP_GRACE);
    std::fs::read_to_string(dir.join("plant.log")).unwrap_or_default()
}

/// Removes what a measurement's processes left in its namespace, also when it panics.
struct Cleanup(String);

impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = Command::new(bin("lashctl")).args(["cleanup", "--namespace", &self.0]).output();
        remove_iceoryx_files(&self.0);
    }
}

fn run_chain(s: &Setup, tag: &str) -> Stats {
    let ns = namespace(tag);
    let _cleanup = Cleanup(ns.clone());
    let dir = scratch(tag);
    let exe = std::env::current_exe().unwrap();
    let role = |name: &str| {
        set::Role::new(name, &exe, true)
            .env("LASHLESS_CHAIN_ROLE", name)
            .env("LASHLESS_CHAIN_NS", &ns)
            .env("LASHLESS_CHAIN_WAIT", s.wait)
            .env("LASHLESS_CHAIN_SPIN_US", "200")
            .env("LASHLESS_CHAIN_RATE", s.rate.to_string())
            .env("LASHLESS_CHAIN_TICKS", s.ticks.to_string())
    };
    let roles = ["contact", "backlash", "supervisor", "plant"].map(role).to_vec();
    let budget = Duration::from_secs_f64(s.ticks as f64 / s.rate + 60.0);
    let text = run_set(s, &dir, roles, budget);
    remove_iceoryx_files(&ns);
    let _ = std::fs::remove_dir_all(&dir);
    Stats::parse(&text).unwrap_or_else(|| panic!("chain plant printed no stats: {text}"))
}

fn run_lashless(s: &Setup, tag: &str) -> Stats {
    let ns = namespace(tag);
    let _cleanup = Cleanup(ns.clone());
    let dir = scratch(tag);
    let cfg = dir.join("run.toml");
    let duration = s.ticks as f64 / s.rate;
    let status = Command::new(bin("lashctl"))
        .args(["scenario", "--duration", &duration.to_string(), "--rate", &s.rate.to_string()])
        .arg("--out")
        .arg(&cfg)
        .status()
        .unwrap();
    assert!(status.success(), "lashctl scenario failed");
    let role = |name: &str, exe: &str, args: &[&str]| {
        set::Role::new(name, bin(exe), true)
            .args(["--namespace", &ns, "--config"])
            .args([&cfg])
            .args(["--clock", "realtime", "--wait", s.wait])
            .args(args.iter().copied())
    };
    let roles = vec![
        role("contact", "controller-proc", &["--slot", "contact", "--instance", "contact-a"]),
        role("backlash", "controller-proc", &["--slot", "backlash", "--instance", "backlash-a"]),
        role("reference", "reference-proc", &[]),
        role("supervisor", "supervisor-proc", &[]),
        role("plant", "plant-proc", &[]),
    ];
    let text = run_set(s, &dir, roles, Duration::from_secs_f64(duration + 60.0));
    remove_iceoryx_files(&ns);
    let _ = std::fs::remove_dir_all(&dir);
    Stats::parse(&text).unwrap_or_else(|| panic!("plant-proc printed no stats: {text}"))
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
    let fifo_ok = fifo_permitted();
    let setups: Vec<Setup> =
        env("LASHLESS_BENCH_SETUPS", "event,spin-then-block,event@0,event+fifo,event+fifo@0")
            .split(',')
            .map(|t| Setup::parse(t, 1000.0, ticks))
            .filter(|s| {
                if s.fifo && !fifo_ok {
                    println!("skipping {}: SCHED_FIFO is not permitted here", s.label());
                }
                !s.fifo || fifo_ok
            })
            .collect();
    let rates: Vec<f64> = env("LASHLESS_BENCH_RATES", "1000,2000,5000,10000")
        .split(',')
        .map(|r| r.parse().unwrap())
        .collect();
    let _ = bin("plant-proc"); // builds the binaries before anything is timed
    let header = || {
        println!(
            "| setup | rate | system | ticks | deadline misses | p50 us | p99 us | p99.9 us | max us |"
        );
        println!("|---|---|---|---|---|---|---|---|---|");
    };
    println!("machine: {}", machine());
    println!("1 kHz, {ticks} ticks per measurement, spin budget 200 us:");
    header();
    let mut results = Vec::new();
    for (i, s) in setups.iter().enumerate() {
        let chain = run_chain(s, &format!("chain{i}"));
        row(&s.label(), s.rate, "bare chain", &chain);
        let ours = run_lashless(s, &format!("loop{i}"));
        row(&s.label(), s.rate, "Lashless", &ours);
        results.push((s.clone(), chain, ours));
    }
    println!("overhead (Lashless / bare chain, same run):");
    for (s, chain, ours) in &results {
        println!(
            "  {}: p50 x{:.2}, p99 x{:.2}, misses {} vs {}",
            s.label(),
            ours.p50 / chain.p50,
            ours.p99 / chain.p99,
            ours.misses,
            chain.misses
        );
    }
    let Some((best, _, _)) = results
        .iter()
        .min_by(|a, b| (a.2.misses, a.2.p99).partial_cmp(&(b.2.misses, b.2.p99)).unwrap())
    else {
        return;
    };
    println!("rate sweep with the setup that missed least at 1 kHz ({}):", best.label());
    header();
    let mut highest: [Option<f64>; 2] = [None, None];
    for (i, &rate) in rates.iter().enumerate() {
        let s = Setup { rate, ..best.clone() };
        let chain = run_chain(&s, &format!("rchain{i}"));
        row(&s.label(), rate, "bare chain", &chain);
        let ours = run_lashless(&s, &format!("rloop{i}"));
        row(&s.label(), rate, "Lashless", &ours);
        for (h, st) in highest.iter_mut().zip([chain, ours]) {
            if st.misses == 0 {
                *h = Some(h.map_or(rate, |x: f64| x.max(rate)));
            }
        }
    }
    let show =
        |h: Option<f64>| h.map_or("none of those tried".to_string(), |r| format!("{r:.0} Hz"));
    println!(
        "highest zero-miss rate: bare chain {}, Lashless {}",
        show(highest[0]),
        show(highest[1])
    );
}
