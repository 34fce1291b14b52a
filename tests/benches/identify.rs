//! `cargo bench -p lashless-tests --bench identify`: `lashctl identify` on the whole range
//! the commissioning issue names — the realistic drive and the five random plants of
//! `lashless::analysis::identify::test_plant`, each simulated by plant-proc and by
//! `drivers/python/plant.py`, each on the lockstep and the wall clock (24 runs of 20 s
//! within 50 N·m). Prints, per run, every estimate's error against the truth and how
//! many of the printed 95 % intervals hold it, then the tally against the targets
//! (inertias and stiffness 5 %, the half gap 1 %, frictions and damping 25 %, the delay
//! and the encoders exactly, ≥ 90 % of the intervals), and the machine. The wall-clock
//! runs are each a new draw of the timing; the lockstep ones repeat.

#![allow(clippy::unwrap_used)]

use std::fmt::Write as _;
use std::process::Command;
use std::time::Duration;

use lashless::analysis::identify::test_plant;
use lashless_tests::{Proc, bin, code, machine, namespace, python, run, scratch};
use serde_json::Value;

const LONG: Duration = Duration::from_secs(300);

/// (configuration key, column, tolerance): relative, or absolute where the truth is 0.
const ESTIMATES: [(&str, &str, f64); 9] = [
    ("inertia_motor_kgm2", "Jm", 0.05),
    ("inertia_load_kgm2", "Jl", 0.05),
    ("stiffness_nm_per_rad", "k", 0.05),
    ("backlash_rad", "a", 0.01),
    ("friction_motor_nms_per_rad", "cm", 0.25),
    ("friction_load_nms_per_rad", "cl", 0.25),
    ("coulomb_load_nm", "fcl", 0.25),
    ("damping_nms_per_rad", "c", 0.25),
    ("coulomb_motor_nm", "fcm", 0.25),
];

fn main() {
    python::require_python_client();
    let dir = scratch("bench-identify");
    let mut table = String::new();
    let head: Vec<&str> = ESTIMATES.iter().map(|e| e.1).collect();
    let _ = writeln!(
        table,
        "| drive | driver | clock | {} | delay | counts | intervals hold the truth |",
        head.join(" | ")
    );
    let _ = writeln!(table, "|---|---|---|{}---|---|---|", "---|".repeat(ESTIMATES.len()));
    let (mut within, mut judged, mut inside, mut intervals, mut exact, mut runs) =
        (0, 0, 0, 0, 0, 0);
    for seed in 0..6 {
        let cfg = test_plant(seed);
        let truth = cfg.plant.params();
        let config = dir.join(format!("plant-{seed}.toml"));
        std::fs::write(&config, cfg.to_toml()).unwrap();
        for driver in ["plant-proc", "plant.py"] {
            for clock in ["lockstep", "realtime"] {
                let tag = if driver == "plant-proc" { "pp" } else { "py" };
                let ns = namespace(&format!("id-{seed}-{tag}-{clock}"));
                let common = ["--namespace", &ns, "--clock", clock, "--duration", "20"];
                let mut c = if driver == "plant-proc" {
                    let mut c = Command::new(bin("plant-proc"));
                    c.args(common).arg("--config").arg(&config);
                    c
                } else {
                    let mut c = Command::new(python::python());
                    c.arg(lashless_tests::root().join("drivers/python/plant.py"))
                        .args(common)
                        .arg("--config")
                        .arg(&config)
                        .env("PYTHONPATH", python::python_path(&[]));
                    c
                };
                let plant = Proc::spawn(driver, &mut c);
                let out = run(
                    "lashctl identify",
                    Command::new(bin("lashctl"))
                        .arg("identify")
                        .args(common)
                        .args(["--torque", "50", "--json", "--out"])
                        .arg(dir.join("model.toml")),
                    LONG,
                );
                plant.wait(LONG);
                assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
                let report: Value = serde_json::from_slice(&out.stdout).unwrap();
                let est = &report["estimates"];
                let name =
                    if seed == 0 { "realistic".to_string() } else { format!("random {seed}") };
                let _ = write!(table, "| {name} | {driver} | {clock} |");
                let (mut held, mut total) = (0, 0);
                for (key, _, tol) in ESTIMATES {
                    let value = match key {
                        "inertia_motor_kgm2" => truth.jm,
                        "inertia_load_kgm2" => truth.jl,
                        "stiffness_nm_per_rad" => truth.k,
                        "backlash_rad" => truth.a,
                        "friction_motor_nms_per_rad" => truth.cm,
                        "friction_load_nms_per_rad" => truth.cl,
                        "coulomb_load_nm" => truth.fcl,
                        "damping_nms_per_rad" => truth.c,
                        _ => truth.fcm,
                    };
                    let e = &est[key];
                    let (v, lo, hi) = (
                        e["value"].as_f64().unwrap(),
                        e["low"].as_f64().unwrap(),
                        e["high"].as_f64().unwrap(),
                    );
                    // No dry friction on the realistic drive's motor: within 0.05 N·m of 0.
                    let (ok, cell) = if value == 0.0 {
                        (v.abs() <= 0.05, format!("{v:+.3} N·m"))
                    } else {
                        let rel = v / value - 1.0;
                        (rel.abs() <= tol, format!("{:+.2} %", 100.0 * rel))
                    };
                    within += usize::from(ok);
                    judged += 1;
                    let covers = lo <= value && value <= hi;
                    held += usize::from(covers);
                    total += 1;
                    let mark = if ok { "" } else { " ✗" };
                    let _ = write!(table, " {cell}{mark}{} |", if covers { "" } else { " (out)" });
                }
                let delay = est["sensor_delay_ticks"]["value"].as_f64().unwrap();
                let counts = est["encoder_counts_per_rev"]["value"].as_f64().unwrap_or(0.0);
                let right = delay == f64::from(truth_delay(&cfg)) && counts == 131072.0;
                exact += usize::from(right);
                runs += 1;
                let _ = writeln!(table, " {delay} | {counts} | {held} of {total} |");
                inside += held;
                intervals += total;
                eprintln!("{name} {driver} {clock}: done");
            }
        }
    }
    println!("{table}");
    println!(
        "within target: {within} of {judged} estimates; delay and counts exact in {exact} of {runs} runs; the truth inside {inside} of {intervals} intervals ({:.1} %)",
        100.0 * inside as f64 / intervals as f64
    );
    println!(
        "(identified − true in %; ✗ outside the target, (out) the truth outside the interval)"
    );
    println!("machine: {}", machine());
}

fn truth_delay(cfg: &lashless::config::Config) -> u32 {
    cfg.plant.sensor_delay_ticks
}
