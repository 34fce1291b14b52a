//! `lashctl identify` against real plant processes (plant-proc and the Python driver, both
//! clocks) on the realistic drive and random plants around it, offline from a launch.sh
//! trace and recording, and its refusals: bad options, no plant, a plant that runs away.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use lashless::analysis::identify::test_plant;
use lashless::model::params::PlantParams;
use lashless_tests::{Proc, bin, code, eventually, iceoryx_files, namespace, run, scratch};
use serde_json::Value;

const LONG: Duration = Duration::from_secs(120);

/// Which plant process to run.
#[derive(Clone, Copy)]
enum Driver {
    PlantProc,
    Python,
}

/// The plant process for `config` in `ns`, running `duration` s on `clock`.
fn plant(driver: Driver, ns: &str, config: &Path, clock: &str, duration: &str) -> Proc {
    let common = ["--namespace", ns, "--clock", clock, "--duration", duration];
    match driver {
        Driver::PlantProc => {
            let mut c = Command::new(bin("plant-proc"));
            c.args(common).arg("--config").arg(config);
            Proc::spawn("plant-proc", &mut c)
        }
        Driver::Python => {
            lashless_tests::python::require_python_client();
            let mut c = Command::new(lashless_tests::python::python());
            c.arg(lashless_tests::root().join("drivers/python/plant.py"))
                .args(common)
                .arg("--config")
                .arg(config)
                .env("PYTHONPATH", lashless_tests::python::python_path(&[]));
            Proc::spawn("plant.py", &mut c)
        }
    }
}

/// Runs `identify` online against `driver` simulating test plant `seed`; the JSON report,
/// the plant's truth and the model file, once both processes ended and left nothing.
fn identify_online(
    test: &str,
    driver: Driver,
    seed: u64,
    clock: &str,
    duration: &str,
) -> (Value, PlantParams, PathBuf) {
    let _turn = (clock == "realtime").then(lashless_tests::realtime);
    let ns = namespace(test);
    let dir = scratch(test);
    let cfg = test_plant(seed);
    let config = dir.join("plant.toml");
    std::fs::write(&config, cfg.to_toml()).unwrap();
    let model = dir.join("model.toml");
    let plant = plant(driver, &ns, &config, clock, duration);
    let out = run(
        "lashctl identify",
        Command::new(bin("lashctl"))
            .args(["identify", "--namespace", &ns, "--clock", clock, "--duration", duration])
            .args(["--torque", "50", "--json", "--out"])
            .arg(&model),
        LONG,
    );
    let plant_out = plant.wait(LONG);
    assert_eq!(code(&out.status), 0, "identify: {}", String::from_utf8_lossy(&out.stderr));
    assert!(plant_out.status.success(), "plant: {}", String::from_utf8_lossy(&plant_out.stderr));
    assert!(
        eventually(Duration::from_secs(5), || iceoryx_files(&ns).is_empty()),
        "left: {:?}",
        iceoryx_files(&ns)
    );
    (serde_json::from_slice(&out.stdout).unwrap(), cfg.plant.params(), model)
}

/// Checks every estimate against the truth by the targets, on both clocks (the
/// wall clock is a new draw of the noise's effect every run: the damping, the loosest,
/// spread 18 % at worst over 36 in-process draws); the count of intervals that hold the
/// truth and of intervals judged.
fn judge(report: &Value, truth: &PlantParams, what: &str) -> (usize, usize) {
    let est = &report["estimates"];
    let (mut inside, mut total) = (0, 0);
    for (key, value, tol) in [
        ("inertia_motor_kgm2", truth.jm, 0.05),
        ("inertia_load_kgm2", truth.jl, 0.05),
        ("stiffness_nm_per_rad", truth.k, 0.05),
        ("backlash_rad", truth.a, 0.01),
        ("friction_motor_nms_per_rad", truth.cm, 0.25),
        ("friction_load_nms_per_rad", truth.cl, 0.25),
        ("coulomb_load_nm", truth.fcl, 0.25),
        ("damping_nms_per_rad", truth.c, 0.25),
        ("coulomb_motor_nm", truth.fcm, 0.25),
        ("encoder_offset_rad", 0.0, 0.0),
    ] {
        let e = &est[key];
        let (v, lo, hi) =
            (e["value"].as_f64().unwrap(), e["low"].as_f64().unwrap(), e["high"].as_f64().unwrap());
        if value == 0.0 {
            // No dry friction on the motor, a centred gap: within a hair of zero.
            let hair = if key == "coulomb_motor_nm" { 0.05 } else { 1e-4 };
            assert!(v.abs() <= hair, "{what}: {key} = {v}, truth 0");
        } else {
            assert!((v / value - 1.0).abs() <= tol, "{what}: {key} = {v}, truth {value}");
        }
        assert_eq!(e["determined"], true, "{what}: {key}");
        if lo <= value && value <= hi {
            inside += 1;
        } else {
            eprintln!("{what}: {key} = {v} in [{lo}, {hi}], truth {value}: outside");
        }
        total += 1;
    }
    assert_eq!(est["sensor_delay_ticks"]["value"], 2.0, "{what}");
    assert_eq!(est["encoder_counts_per_rev"]["value"], 131072.0, "{what}");
    assert_eq!(report["delay_decisive"], true, "{what}");
    let peak = report["peak_applied_nm"].as_f64().unwrap();
    assert!(peak <= 50.0 && peak > 20.0, "{what}: the plant applied up to {peak} N·m");
    (inside + 2, total + 2)
}

/// The model file is a configuration the loop takes: `lashctl sim --config` runs it.
fn assert_loads(model: &Path) {
    let sim = run(
        "lashctl sim --config model.toml",
        Command::new(bin("lashctl"))
            .args(["sim", "--json", "--duration", "2", "--config"])
            .arg(model),
        LONG,
    );
    assert_eq!(code(&sim.status), 0, "{}", String::from_utf8_lossy(&sim.stderr));
}

#[test]
fn identify_finds_the_drive_and_two_random_plants_through_plant_proc_in_lockstep() {
    let (mut inside, mut total) = (0, 0);
    for seed in [0, 1, 2] {
        let (report, truth, model) = identify_online(
            &format!("identify-pp-{seed}"),
            Driver::PlantProc,
            seed,
            "lockstep",
            "20",
        );
        let (i, t) = judge(&report, &truth, &format!("plant-proc, plant {seed}"));
        (inside, total) = (inside + i, total + t);
        if seed == 0 {
            assert_loads(&model);
        }
    }
    assert!(inside as f64 >= 0.9 * total as f64, "{inside} of {total} intervals hold the truth");
}

#[test]
fn identify_finds_the_drive_through_plant_proc_on_the_wall_clock() {
    let (report, truth, _) =
        identify_online("identify-pp-rt", Driver::PlantProc, 0, "realtime", "20");
    let (inside, total) = judge(&report, &truth, "plant-proc realtime");
    assert!(inside + 1 >= total, "{inside} of {total} intervals hold the truth");
}

#[test]
fn identify_finds_a_random_plant_through_the_python_driver_on_both_clocks() {
    let (mut inside, mut total) = (0, 0);
    for clock in ["lockstep", "realtime"] {
        let (report, truth, _) =
            identify_online(&format!("identify-py-{clock}"), Driver::Python, 3, clock, "20");
        let (i, t) = judge(&report, &truth, &format!("plant.py {clock}"));
        (inside, total) = (inside + i, total + t);
    }
    assert!(inside as f64 >= 0.9 * total as f64, "{inside} of {total} intervals hold the truth");
}

/// A launch.sh run of the nominal scenario, fitted from its trace and its MCAP recording:
/// the gap within 1 %, and the same fit from both files.
#[test]
fn identify_offline_fits_a_launch_trace_and_its_recording_alike() {
    let ns = namespace("identify-offline");
    let dir = scratch("identify-offline");
    let out = run(
        "launch.sh",
        Command::new(lashless_tests::root().join("scripts/launch.sh"))
            .args(["--clock", "lockstep", "--namespace", &ns, "--mcap", "--out"])
            .arg(&dir)
            .env("LASHLESS_BIN_DIR", lashless_tests::bin_dir()),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "launch.sh: {}", String::from_utf8_lossy(&out.stderr));
    let mcap = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .unwrap();
    let mut reports = Vec::new();
    for file in [dir.join("trace.csv"), mcap] {
        let model = dir.join("model.toml");
        let out = run(
            "lashctl identify FILE",
            Command::new(bin("lashctl"))
                .arg("identify")
                .arg(&file)
                .arg("--json")
                .arg("--out")
                .arg(&model),
            LONG,
        );
        assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
        let r: Value = serde_json::from_slice(&out.stdout).unwrap();
        let a = r["estimates"]["backlash_rad"]["value"].as_f64().unwrap();
        assert!((a / 0.1 - 1.0).abs() <= 0.01, "{}: a = {a}", file.display());
        assert_eq!(r["estimates"]["sensor_delay_ticks"]["value"], 0.0);
        let text = std::fs::read_to_string(&model).unwrap();
        assert!(text.contains("backlash_rad = "), "{text}");
        reports.push(r["estimates"].clone());
    }
    assert_eq!(reports[0], reports[1], "the trace and the recording give one fit");
}

/// Bad options exit 2 naming the value; no plant exits 1 after the bounded wait.
#[test]
fn identify_refuses_bad_options_and_gives_up_on_a_missing_plant() {
    let dir = scratch("identify-bad");
    let model = dir.join("m.toml");
    let model = model.to_str().unwrap();
    let missing = dir.join("none.csv");
    let empty = dir.join("empty.csv");
    std::fs::write(&empty, format!("{}\n", lashless::analysis::trace::HEADER)).unwrap();
    // A trace with tick 500 cut out.
    let holes = dir.join("holes.csv");
    let sim = run(
        "lashctl sim",
        Command::new(bin("lashctl")).args(["sim", "--duration", "1", "--out"]).arg(&holes),
        LONG,
    );
    assert_eq!(code(&sim.status), 0, "{}", String::from_utf8_lossy(&sim.stderr));
    let text = std::fs::read_to_string(&holes).unwrap();
    let cut: Vec<&str> =
        text.lines().enumerate().filter(|(i, _)| *i != 501).map(|(_, l)| l).collect();
    std::fs::write(&holes, cut.join("\n") + "\n").unwrap();
    for (args, says) in [
        (vec!["--torque", "-5"], "--torque -5 is invalid"),
        (vec!["--torque", "nan"], "--torque NaN is invalid"),
        (vec!["--duration", "0.2"], "--duration 0.2 is invalid"),
        (vec!["--travel", "0"], "--travel 0 is invalid"),
        (vec!["--max-speed", "inf"], "--max-speed inf is invalid"),
        (vec!["--rate", "0.5"], "--rate 0.5 is invalid"),
        (vec!["--namespace", "a/b"], "a/b"),
        (vec![missing.to_str().unwrap()], "none.csv"),
        (vec![empty.to_str().unwrap()], "has a header but no data rows"),
        (vec![holes.to_str().unwrap()], "tick 501 follows tick 499"),
    ] {
        let out = run(
            "lashctl identify",
            Command::new(bin("lashctl")).arg("identify").args(&args).args(["--out", model]),
            LONG,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    let ns = namespace("identify-none");
    let out = run(
        "lashctl identify",
        Command::new(bin("lashctl")).args([
            "identify",
            "--namespace",
            &ns,
            "--wait-first",
            "1",
            "--out",
            model,
        ]),
        LONG,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 1, "{err}");
    assert!(err.contains("no sensor sample in 1 s"), "{err}");
    assert!(iceoryx_files(&ns).is_empty(), "left: {:?}", iceoryx_files(&ns));
}

/// A plant with negative damping runs away under any excitation: identify ends at the
/// speed bound with exit 1, and the last command the plant got is zero.
#[test]
fn a_plant_that_runs_away_ends_with_torque_zero_and_exit_1() {
    let ns = namespace("identify-runaway");
    let dir = scratch("identify-runaway");
    let config = dir.join("runaway.toml");
    std::fs::write(
        &config,
        "[plant]\nfriction_motor_nms_per_rad = -4.0\nfriction_load_nms_per_rad = -4.0\n",
    )
    .unwrap();
    let plant = plant(Driver::Python, &ns, &config, "lockstep", "20");
    let mut echo = Command::new(bin("lashctl"));
    echo.args(["echo", "actuator", "--json", "--namespace", &ns]);
    let echo = Proc::spawn("lashctl echo", &mut echo);
    let out = run(
        "lashctl identify",
        Command::new(bin("lashctl"))
            .args(["identify", "--namespace", &ns, "--out"])
            .arg(dir.join("m.toml")),
        LONG,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 1, "{err}");
    assert!(err.contains("rad/s, above the bound of 20 rad/s; torque set to zero"), "{err}");
    assert!(!dir.join("m.toml").exists(), "no model from a run that was stopped");
    // The plant, left by its supervisor in lockstep, exits on its own; echo on Ctrl-C.
    let _ = plant.wait(LONG);
    echo.signal(libc::SIGINT);
    let echoed = echo.wait(LONG);
    let lines = String::from_utf8_lossy(&echoed.stdout).to_string();
    let last: Value = serde_json::from_str(lines.lines().last().unwrap()).unwrap();
    assert_eq!(last["torque"], 0.0, "{last}");
    let peak = lines
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter_map(|v| v["torque"].as_f64())
        .fold(0.0f64, |m, t| m.max(t.abs()));
    assert!(peak <= 20.0, "commanded {peak} N·m with --torque 20");
    lashless_tests::remove_iceoryx_files(&ns);
}
