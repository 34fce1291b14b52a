//! `cargo bench -p lashless-tests --bench loop_rate`: the in-process simulation speed
//! (simulated seconds per wall second, nominal scenario) and the lockstep multi-process
//! rate (ticks per second, the real binaries over iceoryx2: four hops a tick, and two
//! with `supervisor-proc --inline-controllers` where the binaries have it), reported as
//! medians of repeated runs in the same invocation, with the machine they ran on.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::{Duration, Instant};

use lashless::analysis::sim::simulate;
use lashless::config::scenario;
use lashless_tests::{Proc, bin, machine, namespace, remove_iceoryx_files, scratch};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One lockstep run of the real process set (the laws inside the supervisor when
/// `inline`); returns the plant's ticks per second.
fn lockstep_rate(ns: &str, cfg: &std::path::Path, inline: bool) -> f64 {
    let spawn = |name: &str, exe: &str, args: &[&str]| {
        let mut c = Command::new(bin(exe));
        c.args(["--namespace", ns, "--config"]).arg(cfg).args(args);
        Proc::spawn(name, &mut c)
    };
    let mut others = Vec::new();
    if inline {
        others.push(spawn("supervisor", "supervisor-proc", &["--inline-controllers"]));
    } else {
        others.push(spawn("contact", "controller-proc", &["--slot", "contact"]));
        others.push(spawn("backlash", "controller-proc", &["--slot", "backlash"]));
        others.push(spawn("supervisor", "supervisor-proc", &[]));
    }
    others.push(spawn("reference", "reference-proc", &[]));
    let out = spawn("plant", "plant-proc", &["--clock", "lockstep"]).wait(Duration::from_secs(300));
    for p in others {
        p.wait(Duration::from_secs(10));
    }
    // "plant-proc: N ticks in S s (R ticks/s), ..."
    let text = String::from_utf8_lossy(&out.stdout);
    let rate = text
        .split('(')
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|r| r.parse().ok());
    rate.unwrap_or_else(|| panic!("no rate in plant output: {text}"))
}

fn main() {
    let cfg = scenario("nominal").unwrap();
    let simulated = cfg.timing.duration_s;
    let mut speeds = Vec::new();
    for _ in 0..9 {
        let start = Instant::now();
        let out = simulate(&cfg).unwrap();
        let wall = start.elapsed().as_secs_f64();
        assert_eq!(out.rows.len(), 12_500);
        speeds.push(simulated / wall);
    }

    let dir = scratch("bench");
    let path = dir.join("run.toml");
    let mut long = cfg.clone();
    long.timing.duration_s = 20.0;
    std::fs::write(&path, long.to_toml()).unwrap();
    let ns = namespace("bench");
    let rates: Vec<f64> = (0..5).map(|_| lockstep_rate(&ns, &path, false)).collect();
    // Binaries from before `--inline-controllers` (an old tree's, LASHLESS_BIN_DIR) have
    // one shape only.
    let help = Command::new(bin("supervisor-proc")).arg("--help").output().unwrap();
    let inline = String::from_utf8_lossy(&help.stdout).contains("--inline-controllers");
    let inline_rates: Vec<f64> =
        (0..5).filter(|_| inline).map(|_| lockstep_rate(&ns, &path, true)).collect();
    remove_iceoryx_files(&ns);

    println!("machine: {}", machine());
    println!("| benchmark | median | runs |");
    println!("|---|---|---|");
    println!(
        "| in-process simulation, nominal 12.5 s | {:.0} simulated s per wall s ({:.2} M ticks/s) | {} |",
        median(speeds.clone()),
        median(speeds.clone()) / cfg.timing.period_s / 1e6,
        speeds.len()
    );
    println!(
        "| lockstep process set, 20 000 ticks | {:.0} ticks/s | {} |",
        median(rates.clone()),
        rates.len()
    );
    if !inline_rates.is_empty() {
        println!(
            "| lockstep process set, laws inline (two hops), 20 000 ticks | {:.0} ticks/s | {} |",
            median(inline_rates.clone()),
            inline_rates.len()
        );
    }
    println!("all runs: sim {speeds:.0?}; lockstep {rates:.0?}; inline {inline_rates:.0?}");
}
