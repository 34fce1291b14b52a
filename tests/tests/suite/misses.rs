//! Deadline misses injected into the in-process simulator: a pattern recorded on this VM
//! replayed against the miss-free run, and the miss options' bad input.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use lashless_tests::{
    bin, bin_dir, code, iceoryx_files, lockstep_matches_sim, namespace, number, root, run, scratch,
    sim_json,
};

const LONG: Duration = Duration::from_secs(120);

/// The mode changes of a run's events file, with their ticks.
fn mode_changes(path: &std::path::Path) -> Vec<(u64, String)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.contains(",mode,"))
        .map(|l| (l.split(',').next().unwrap().parse().unwrap(), l.to_owned()))
        .collect()
}

/// `tests/data/misses-vm.csv` is the events.csv of a realtime nominal run on this VM
/// (177 deadline misses, the longest burst 72 ticks, in contact). Replayed into the
/// nominal simulation it costs at most 1.5× the rms error and 2× the mean impact speed,
/// for the paper's strategy and the default; no mode changes inside a burst or on the
/// sample that ends it that the miss-free run does not have, and the same mode changes
/// over the steady window.
#[test]
fn a_recorded_miss_pattern_costs_little_and_changes_no_mode() {
    let path = root().join("tests/data/misses-vm.csv");
    let file = path.to_str().unwrap();
    let dir = scratch("misses-replay");
    for compensation in ["paper", "adaptive"] {
        let clean_events = dir.join(format!("{compensation}-clean.csv"));
        let missed_events = dir.join(format!("{compensation}-missed.csv"));
        let clean =
            sim_json(&["--compensation", compensation, "--events", clean_events.to_str().unwrap()]);
        let missed = sim_json(&[
            "--compensation",
            compensation,
            "--misses",
            file,
            "--events",
            missed_events.to_str().unwrap(),
        ]);
        assert_eq!(missed["deadline_misses"], 177, "{missed}");
        assert_eq!(clean["deadline_misses"], 0, "{clean}");
        let (rms, rms0) = (number(&missed, "rms_error"), number(&clean, "rms_error"));
        assert!(rms <= 1.5 * rms0, "{compensation}: rms {rms} against {rms0}");
        let (v, v0) =
            (number(&missed, "mean_impact_velocity"), number(&clean, "mean_impact_velocity"));
        assert!(v <= 2.0 * v0, "{compensation}: mean impact {v} against {v0}");
        let (with, without) = (mode_changes(&missed_events), mode_changes(&clean_events));
        let missed_ticks: std::collections::BTreeSet<u64> = std::fs::read_to_string(&path)
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').next().unwrap().parse().unwrap())
            .collect();
        for (tick, change) in &with {
            let in_burst = missed_ticks.contains(tick) || missed_ticks.contains(&(tick - 1));
            assert!(
                !in_burst || without.iter().any(|(_, c)| c == change),
                "{compensation}: {change} inside a burst, not in the miss-free run"
            );
        }
        let steady = |v: &[(u64, String)]| -> Vec<String> {
            v.iter().filter(|(t, _)| *t >= 6250).map(|(_, c)| c.clone()).collect()
        };
        assert_eq!(steady(&with), steady(&without), "{compensation}");
        let events = std::fs::read_to_string(&missed_events).unwrap();
        assert_eq!(events.lines().filter(|l| l.contains(",deadline_miss,")).count(), 177);
    }
}

/// A generated pattern is reproducible from its seed and has about the asked rate.
#[test]
fn a_generated_miss_pattern_repeats_with_its_seed() {
    let args = ["--miss-rate", "0.02", "--miss-burst", "15", "--seed", "3"];
    let a = sim_json(&args);
    let b = sim_json(&args);
    assert_eq!(a, b);
    let misses = a["deadline_misses"].as_u64().unwrap();
    assert!((100..=400).contains(&misses), "{misses} misses of 12 500 ticks at 2 %");
}

#[test]
fn a_miss_file_or_rate_that_makes_no_sense_exits_2_naming_it() {
    let dir = scratch("misses-bad");
    let no_tick = dir.join("no-tick.csv");
    std::fs::write(&no_tick, "time,kind\n5,deadline_miss\n").unwrap();
    let bad_tick = dir.join("bad-tick.csv");
    std::fs::write(&bad_tick, "tick,kind,detail\n5,deadline_miss,x\nfive,deadline_miss,y\n")
        .unwrap();
    let (no_tick, bad_tick) = (no_tick.to_str().unwrap(), bad_tick.to_str().unwrap());
    for (args, named) in [
        (vec!["--misses", no_tick], vec![no_tick, "line 1", "`tick`"]),
        (vec!["--misses", bad_tick], vec![bad_tick, "line 3", "`tick`", "\"five\""]),
        (vec!["--misses", "/nonexistent/events.csv"], vec!["/nonexistent/events.csv"]),
        (vec!["--miss-rate", "-0.1"], vec!["--miss-rate", "-0.1"]),
        (vec!["--miss-rate", "1.5"], vec!["--miss-rate", "1.5"]),
        (vec!["--miss-rate", "0.1", "--miss-burst", "-2"], vec!["--miss-burst", "-2"]),
        (vec!["--miss-burst", "5"], vec!["--miss-burst", "--miss-rate"]),
    ] {
        let out = run("lashctl sim", Command::new(bin("lashctl")).arg("sim").args(&args), LONG);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{args:?}: {stderr}");
        for n in named {
            assert!(stderr.contains(n), "{args:?}: {n} not named: {stderr}");
        }
    }
    // The plant and launch.sh read the same files and refuse the same way, before
    // anything runs.
    let ns = namespace("misses-bad");
    let out = run(
        "plant-proc",
        Command::new(bin("plant-proc")).args(["--namespace", &ns, "--misses", bad_tick]),
        LONG,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 2, "{stderr}");
    assert!(stderr.contains("line 3") && stderr.contains("\"five\""), "{stderr}");
    let out = run(
        "launch.sh",
        Command::new(root().join("scripts/launch.sh"))
            .args(["--namespace", &ns, "--misses", "/nonexistent/events.csv"])
            .env("LASHLESS_BIN_DIR", bin_dir()),
        LONG,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 2, "{stderr}");
    assert!(stderr.contains("/nonexistent/events.csv"), "{stderr}");
    assert!(iceoryx_files(&ns).is_empty());
}

/// The plant replays the same pattern (`launch.sh --misses`, lockstep): the process set's
/// trace equals the simulator's bit for bit, a row for every tick, the missed ones flagged.
#[test]
fn a_lockstep_process_set_replays_a_miss_pattern_bit_for_bit_like_the_simulator() {
    let misses = root().join("tests/data/misses-vm.csv");
    let dir = lockstep_matches_sim("misses-lockstep", &["--misses", misses.to_str().unwrap()]);
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 12_501, "a row for every tick");
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics["deadline_misses"], 177, "{metrics}");
}
