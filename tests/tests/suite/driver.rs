//! `lashctl check-driver` against real plant processes: plant-proc passes on both clocks;
//! a plant at another rate and a plant without a watchdog fail, naming the clause.

#![allow(clippy::unwrap_used)]

use std::process::{Command, Output};
use std::time::Duration;

use lashless_tests::{Proc, bin, code, eventually, iceoryx_files, namespace, run, scratch};
use serde_json::Value;

const LONG: Duration = Duration::from_secs(60);

/// Runs `plant-proc` with `plant_args` and `check-driver` with `check_args` in a fresh
/// namespace; the checker's output, once both have ended and left nothing behind.
fn check(test: &str, plant_args: &[&str], check_args: &[&str]) -> Output {
    // A plant paced by the wall clock takes the machine's turn; a lockstep one needs none.
    let _turn = plant_args.contains(&"realtime").then(lashless_tests::realtime);
    let ns = namespace(test);
    let mut plant = Command::new(bin("plant-proc"));
    plant.args(["--namespace", &ns, "--duration", "3"]).args(plant_args);
    let plant = Proc::spawn("plant-proc", &mut plant);
    let mut checker = Command::new(bin("lashctl"));
    checker.args(["check-driver", "--namespace", &ns, "--duration", "3"]).args(check_args);
    let out = run("lashctl check-driver", &mut checker, LONG);
    let plant_out = plant.wait(LONG);
    assert!(
        plant_out.status.success(),
        "plant-proc: {}",
        String::from_utf8_lossy(&plant_out.stderr)
    );
    assert!(
        eventually(Duration::from_secs(5), || iceoryx_files(&ns).is_empty()),
        "left: {:?}",
        iceoryx_files(&ns)
    );
    out
}

/// The median period the cadence clause measured, ms (`period p50 1.000 ms, …`).
fn p50_ms(text: &str) -> f64 {
    let rest = text.split("period p50 ").nth(1).unwrap();
    rest.split(' ').next().unwrap().parse().unwrap()
}

fn lines(out: &Output) -> Vec<String> {
    String::from_utf8_lossy(&out.stdout).lines().map(str::to_string).collect()
}

/// Every clause line starts with PASS; there are nine, the summary says so.
fn assert_all_pass(out: &Output, clauses: &[&str]) {
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert_eq!(code(&out.status), 0, "{text}{}", String::from_utf8_lossy(&out.stderr));
    for name in clauses {
        assert!(
            lines(out).iter().any(|l| l.starts_with("PASS") && l.contains(name)),
            "{name} does not pass:\n{text}"
        );
    }
    assert!(!text.contains("FAIL"), "{text}");
    assert!(text.ends_with("check-driver: 9 of 9 clauses pass\n"), "{text}");
}

#[test]
fn plant_proc_in_lockstep_passes_every_clause() {
    let out = check("check-lockstep", &["--clock", "lockstep"], &["--clock", "lockstep"]);
    assert_all_pass(
        &out,
        &[
            "wire types",
            "ticks",
            "cadence",
            "finite",
            "torque echo",
            "encoders move",
            "waits for commands",
            "end of run",
            "truth fields",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("0..2999 consecutive"), "{text}");
    assert!(text.contains("repeated sensor samples, 0 samples of a later tick"), "{text}");
}

#[test]
fn plant_proc_on_the_wall_clock_passes_every_clause_with_its_watchdog_measured() {
    let out = check("check-realtime", &["--clock", "realtime"], &["--clock", "realtime", "--json"]);
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stdout));
    let clauses: Value = serde_json::from_slice(&out.stdout).unwrap();
    let clauses = clauses.as_array().unwrap();
    assert_eq!(clauses.len(), 9);
    assert!(clauses.iter().all(|c| c["pass"] == true), "{clauses:?}");
    let watchdog = clauses.iter().find(|c| c["clause"] == "watchdog").unwrap();
    let said = watchdog["measured"].as_str().unwrap();
    // 50 ms hold, 50 ms ramp at 1 kHz: the project's own watchdog, tick for tick.
    assert!(said.contains("held 0.5 N·m for 50 ticks"), "{said}");
    assert!(said.contains("exactly the project's hold-then-ramp"), "{said}");
    let cadence = clauses.iter().find(|c| c["clause"] == "cadence").unwrap();
    let p50 = p50_ms(cadence["measured"].as_str().unwrap());
    assert!((p50 - 1.0).abs() <= 0.05, "{cadence}");
}

#[test]
fn a_500_hz_plant_fails_when_1_khz_is_expected() {
    let out =
        check("check-500hz", &["--clock", "realtime", "--rate", "500"], &["--clock", "realtime"]);
    assert_eq!(code(&out.status), 1);
    let text = String::from_utf8_lossy(&out.stdout);
    for failing in ["FAIL  ticks", "FAIL  cadence"] {
        assert!(text.contains(failing), "{failing}:\n{text}");
    }
    assert!(text.contains("does not run at 1000 Hz"), "{text}");
    assert!((p50_ms(&text) - 2.0).abs() <= 0.1, "{text}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("the plant fails: ticks, cadence"), "{err}");
}

#[test]
fn a_plant_whose_watchdog_is_off_fails_the_watchdog_clause() {
    // A hold of 1000 s: the plant keeps applying the last command when commands stop.
    let cfg = scratch("check-nowatchdog").join("hold.toml");
    std::fs::write(&cfg, "[watchdog]\nhold_s = 1000.0\n").unwrap();
    let cfg = cfg.to_str().unwrap().to_string();
    let out = check(
        "check-nowatchdog",
        &["--clock", "realtime", "--config", &cfg],
        &["--clock", "realtime"],
    );
    assert_eq!(code(&out.status), 1);
    let text = String::from_utf8_lossy(&out.stdout);
    let line = lines(&out).into_iter().find(|l| l.contains("watchdog")).unwrap();
    assert!(line.starts_with("FAIL") && line.contains("never zero (still 0.5 N·m)"), "{text}");
    assert!(text.contains("PASS  ticks"), "{text}");
}

#[test]
fn bad_options_exit_2_naming_them_and_no_plant_exits_1_saying_so() {
    for (args, named) in [
        (&["--duration", "-1"][..], "--duration -1"),
        (&["--duration", "0.5"][..], "--duration 0.5"),
        (&["--torque", "NaN"][..], "--torque NaN"),
        (&["--torque", "0"][..], "--torque 0"),
        (&["--rate", "0"][..], "'0' for '--rate"),
        (&["--clock", "wall"][..], "wall"),
        (&["--namespace", "a b"][..], "a b"),
        (&["--wait-first", "-1"][..], "--wait-first -1"),
        (&["--wait-first", "inf"][..], "--wait-first inf"),
    ] {
        let out = run(
            "lashctl check-driver",
            Command::new(bin("lashctl")).arg("check-driver").args(args),
            LONG,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
    }
    let ns = namespace("check-none");
    let out = run(
        "lashctl check-driver",
        Command::new(bin("lashctl")).args([
            "check-driver",
            "--namespace",
            &ns,
            "--wait-first",
            "1",
        ]),
        LONG,
    );
    assert_eq!(code(&out.status), 1);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("FAIL  samples") && text.contains("no sensor sample in 1 s"), "{text}");
    assert!(text.contains("is a plant running"), "{text}");
    assert!(iceoryx_files(&ns).is_empty(), "left: {:?}", iceoryx_files(&ns));
}

/// `drivers/python/plant.py` as a command line, for check() and launch.sh --plant.
fn python_plant() -> Vec<String> {
    vec![
        lashless_tests::python::python(),
        lashless_tests::root().join("drivers/python/plant.py").to_string_lossy().to_string(),
    ]
}

/// Runs the Python plant with `plant_args` and check-driver with `check_args`.
fn check_python(test: &str, plant_args: &[&str], check_args: &[&str]) -> Output {
    lashless_tests::python::require_python_client();
    let _turn = plant_args.contains(&"realtime").then(lashless_tests::realtime);
    let ns = namespace(test);
    let cmd = python_plant();
    let mut plant = Command::new(&cmd[0]);
    plant
        .arg(&cmd[1])
        .args(["--namespace", &ns, "--duration", "3"])
        .args(plant_args)
        .env("PYTHONPATH", lashless_tests::python::python_path(&[]));
    let plant = Proc::spawn("plant.py", &mut plant);
    let mut checker = Command::new(bin("lashctl"));
    checker.args(["check-driver", "--namespace", &ns, "--duration", "3"]).args(check_args);
    let out = run("lashctl check-driver", &mut checker, LONG);
    let plant_out = plant.wait(LONG);
    assert!(plant_out.status.success(), "plant.py: {}", String::from_utf8_lossy(&plant_out.stderr));
    assert!(
        eventually(Duration::from_secs(5), || iceoryx_files(&ns).is_empty()),
        "left: {:?}",
        iceoryx_files(&ns)
    );
    out
}

#[test]
fn the_python_driver_passes_every_clause_on_both_clocks() {
    let out = check_python("check-py-lockstep", &["--clock", "lockstep"], &["--clock", "lockstep"]);
    assert_all_pass(
        &out,
        &["ticks", "torque echo", "encoders move", "waits for commands", "end of run"],
    );
    let out = check_python("check-py-realtime", &["--clock", "realtime"], &["--clock", "realtime"]);
    assert_all_pass(&out, &["cadence", "torque echo", "watchdog", "end of run"]);
    // Whether the hold lasted exactly the project's 50 ticks or one less depends on the
    // Python process's own timing on a busy machine; the clause's safety (never above the
    // last command, zero by hold + ramp + 5) passed above either way.
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("held 0.5 N·m for"), "{text}");
}

/// The template a hardware integrator copies runs the whole nominal lockstep scenario
/// through launch.sh --plant, with the rms error of plant-proc's run (== the simulator's)
/// within 10 %.
#[test]
fn the_python_driver_runs_the_nominal_scenario_within_10_percent_of_plant_proc() {
    lashless_tests::python::require_python_client();
    let ns = namespace("py-nominal");
    let dir = scratch("py-nominal");
    let plant = python_plant().join(" ");
    let out = run(
        "launch.sh --plant",
        Command::new(lashless_tests::root().join("scripts/launch.sh"))
            .args(["--clock", "lockstep", "--namespace", &ns, "--plant", &plant, "--out"])
            .arg(&dir)
            .env("LASHLESS_BIN_DIR", lashless_tests::bin_dir())
            .env("PYTHONPATH", lashless_tests::python::python_path(&[])),
        Duration::from_secs(120),
    );
    assert_eq!(code(&out.status), 0, "launch.sh: {}", String::from_utf8_lossy(&out.stderr));
    let py: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let rust = lashless_tests::sim_json(&[]);
    let (a, b) = (py["rms_error"].as_f64().unwrap(), lashless_tests::number(&rust, "rms_error"));
    assert!((a / b - 1.0).abs() <= 0.10, "rms error: Python plant {a}, plant-proc {b}");
    let log = std::fs::read_to_string(dir.join("logs/plant.log")).unwrap();
    assert!(log.contains("plant.py: 12500 ticks"), "{log}");
    assert!(iceoryx_files(&ns).is_empty(), "left: {:?}", iceoryx_files(&ns));
}

#[test]
fn a_plant_command_that_does_not_start_fails_the_launch_and_leaves_nothing_running() {
    for (plant, says) in [
        ("no-such-driver --fast", "cannot run \"no-such-driver\""),
        ("false", "did not start (exit 1)"),
    ] {
        let ns = namespace("py-nostart");
        let out = run(
            "launch.sh --plant",
            Command::new(lashless_tests::root().join("scripts/launch.sh"))
                .args(["--clock", "lockstep", "--namespace", &ns, "--plant", plant, "--out"])
                .arg(scratch("py-nostart"))
                .env("LASHLESS_BIN_DIR", lashless_tests::bin_dir()),
            LONG,
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 1, "{plant}: {err}");
        assert!(err.contains(says), "{plant}: {err}");
        assert!(
            eventually(Duration::from_secs(5), || lashless_tests::processes_mentioning(&ns)
                .is_empty()),
            "{plant}: processes left: {:?}",
            lashless_tests::processes_mentioning(&ns)
        );
        assert!(iceoryx_files(&ns).is_empty(), "{plant}: left {:?}", iceoryx_files(&ns));
    }
}

/// One plant per namespace holds for the Python template too: a second plant.py beside a
/// running plant-proc exits 1 naming it, and the first runs on.
#[test]
fn a_second_python_plant_beside_a_running_plant_is_refused() {
    lashless_tests::python::require_python_client();
    let ns = namespace("py-second");
    let mut first = Command::new(bin("plant-proc"));
    first.args(["--namespace", &ns, "--clock", "lockstep", "--duration", "3"]);
    let first = Proc::spawn("plant-proc", &mut first);
    let sensor = lashless::io::topics::TopicId::Sensor;
    assert!(
        eventually(LONG, || lashless_tests::publishes(&ns, sensor)),
        "plant-proc did not start"
    );
    let cmd = python_plant();
    let out = run(
        "plant.py",
        Command::new(&cmd[0])
            .arg(&cmd[1])
            .args(["--namespace", &ns, "--clock", "lockstep", "--duration", "3"])
            .env("PYTHONPATH", lashless_tests::python::python_path(&[])),
        LONG,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 1, "{err}");
    assert!(err.contains("another plant already runs"), "{err}");
    // The first plant still serves its run: check-driver passes it.
    let mut checker = Command::new(bin("lashctl"));
    checker.args(["check-driver", "--namespace", &ns, "--duration", "3"]);
    let out = run("lashctl check-driver", &mut checker, LONG);
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stdout));
    assert!(first.wait(LONG).status.success());
    assert!(
        eventually(Duration::from_secs(5), || iceoryx_files(&ns).is_empty()),
        "left: {:?}",
        iceoryx_files(&ns)
    );
}
