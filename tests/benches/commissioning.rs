//! `cargo bench -p lashless-tests --bench commissioning`: the commissioning path on the
//! drives of the commissioning issue — the paper's plant, the realistic drive and five
//! random plants around it (`lashless::analysis::identify::test_plant`) — with the real
//! processes: plant-proc simulating the drive in lockstep, `lashctl identify` against it
//! (20 s of loop time within 50 N·m), `lashctl tune` on what it found. Then the nominal
//! scenario on the true drive, once with the hand settings and the paper's model (what a
//! user has before commissioning) and once with the tuned run configuration. Prints the
//! README's table (markdown) and the machine.

#![allow(clippy::unwrap_used)]

use std::fmt::Write as _;
use std::process::Command;
use std::time::Duration;

use lashless::analysis::identify::test_plant;
use lashless::analysis::metrics::Metrics;
use lashless::analysis::sim;
use lashless::config::Config;
use lashless_tests::{Proc, bin, code, machine, namespace, run, scratch};
use serde_json::Value;

const LONG: Duration = Duration::from_secs(600);

fn metrics(cfg: &Config) -> Metrics {
    let out = sim::simulate(cfg).unwrap();
    sim::metrics(cfg, &out.rows)
}

fn cell(m: &Metrics) -> String {
    format!("{:.3} / {:.3} / {:.1e}", m.mean_impact_velocity, m.max_impact_velocity, m.rms_error)
}

/// What the controllers believe before commissioning: the paper's drive of
/// config/default.toml, every key spelt out (a key left out would mean "as in [plant]",
/// the truth).
fn paper_model() -> lashless::config::ModelSection {
    let p = Config::default().plant;
    lashless::config::ModelSection {
        backlash_rad: p.backlash_rad,
        inertia_motor_kgm2: Some(p.inertia_motor_kgm2),
        friction_motor_nms_per_rad: Some(p.friction_motor_nms_per_rad),
        inertia_load_kgm2: Some(p.inertia_load_kgm2),
        friction_load_nms_per_rad: Some(p.friction_load_nms_per_rad),
        stiffness_nm_per_rad: Some(p.stiffness_nm_per_rad),
        damping_nms_per_rad: Some(p.damping_nms_per_rad),
        coulomb_motor_nm: Some(0.0),
        coulomb_load_nm: Some(0.0),
        sensor_delay_ticks: Some(0),
        encoder_counts_per_rev: Some(0),
        encoder_noise_rad: Some(0.0),
    }
}

fn main() {
    let dir = scratch("bench-commissioning");
    let mut table = String::new();
    let _ = writeln!(
        table,
        "| drive | Jm | Jl | k | a | c | delay | hand: mean / max rad/s / rms rad | tuned: mean / max / rms | tuned meets grid cells |"
    );
    let _ = writeln!(table, "|---|---|---|---|---|---|---|---|---|---|");
    // The paper's plant (ideal encoders), then the realistic drive (seed 0), then five.
    let drives: Vec<(String, Config)> =
        std::iter::once(("paper's plant".to_string(), Config::default()))
            .chain((0..6).map(|s| {
                (
                    if s == 0 { "realistic drive".to_string() } else { format!("random {s}") },
                    test_plant(s),
                )
            }))
            .collect();
    for (i, (name, truth)) in drives.iter().enumerate() {
        let ns = namespace(&format!("commission-{i}"));
        let plant_toml = dir.join(format!("plant-{i}.toml"));
        std::fs::write(&plant_toml, truth.to_toml()).unwrap();
        let model = dir.join(format!("model-{i}.toml"));
        let run_toml = dir.join(format!("run-{i}.toml"));
        let mut p = Command::new(bin("plant-proc"));
        p.args(["--namespace", &ns, "--clock", "lockstep", "--duration", "20", "--config"])
            .arg(&plant_toml);
        let plant = Proc::spawn("plant-proc", &mut p);
        let id = run(
            "lashctl identify",
            Command::new(bin("lashctl"))
                .args(["identify", "--namespace", &ns, "--torque", "50", "--json", "--out"])
                .arg(&model),
            LONG,
        );
        plant.wait(LONG);
        assert_eq!(code(&id.status), 0, "{}", String::from_utf8_lossy(&id.stderr));
        let report: Value = serde_json::from_slice(&id.stdout).unwrap();
        let tune = run(
            "lashctl tune",
            Command::new(bin("lashctl"))
                .args(["tune", "--json", "--model"])
                .arg(&model)
                .arg("--out")
                .arg(&run_toml),
            LONG,
        );
        assert_eq!(code(&tune.status), 0, "{}", String::from_utf8_lossy(&tune.stderr));
        let tuned_report: Value = serde_json::from_slice(&tune.stdout).unwrap();
        // On the true drive: the hand settings believing the paper's model, and the tuned.
        let mut hand = truth.clone();
        hand.model = paper_model();
        let mut tuned = Config::from_file(&run_toml).unwrap();
        tuned.plant = truth.plant;
        let est = |k: &str| report["estimates"][k]["value"].as_f64().unwrap();
        let t = truth.plant.params();
        let err = |k: &str, v: f64| format!("{:+.2} %", 100.0 * (est(k) / v - 1.0));
        let _ = writeln!(
            table,
            "| {name} | {} | {} | {} | {} | {} | {} ({}) | {} | {} | {} of {} |",
            err("inertia_motor_kgm2", t.jm),
            err("inertia_load_kgm2", t.jl),
            err("stiffness_nm_per_rad", t.k),
            err("backlash_rad", t.a),
            err("damping_nms_per_rad", t.c),
            est("sensor_delay_ticks"),
            truth.plant.sensor_delay_ticks,
            cell(&metrics(&hand)),
            cell(&metrics(&tuned)),
            tuned_report["tuned"]["cells_meeting_targets"],
            tuned_report["grid"].as_array().map_or(0, Vec::len)
        );
        eprintln!("{name}: done");
    }
    println!("{table}");
    println!(
        "(identified − true in %, the delay identified (true); the nominal scenario on the true drive)"
    );
    println!("machine: {}", machine());
}
