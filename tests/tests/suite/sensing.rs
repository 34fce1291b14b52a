//! Realistic sensing on the simulated drive: encoder quantisation, white noise and a
//! drive bus's delay, in the simulator and in plant-proc alike.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use lashless_tests::{bin, code, lockstep_matches_sim, namespace, number, run, sim_json};

const LONG: Duration = Duration::from_secs(120);

/// Noise and delay reach plant-proc through launch.sh's run.toml, and the seeded noise
/// makes the lockstep process set the simulator bit for bit; the noise shows in the
/// recorded angles (not on the count grid any more), the delay in the first ticks.
#[test]
fn a_noisy_delayed_encoder_pair_in_lockstep_matches_in_process_simulation_bit_for_bit() {
    let dir = lockstep_matches_sim(
        "sensing",
        &[
            "--encoder-counts",
            "131072",
            "--encoder-noise",
            "2e-5",
            "--noise-seed",
            "11",
            "--sensor-delay",
            "2",
            "--compensation",
            "paper",
            "--duration",
            "2",
        ],
    );
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 2001);
    // The sim with another seed gives other readings.
    let other = dir.join("other.csv");
    let out = run(
        "lashctl sim",
        Command::new(bin("lashctl"))
            .arg("sim")
            .args(["--encoder-counts", "131072", "--encoder-noise", "2e-5", "--noise-seed", "12"])
            .args(["--sensor-delay", "2", "--compensation", "paper", "--duration", "2", "--out"])
            .arg(&other),
        LONG,
    );
    assert_eq!(code(&out.status), 0, "{}", String::from_utf8_lossy(&out.stderr));
    assert_ne!(std::fs::read_to_string(&other).unwrap(), trace, "the seed changes the noise");
}

/// The adaptive strategy predicts across the delay and filters the quantised readings in
/// supervisor-proc as in the simulator: the lockstep process set matches bit for bit.
#[test]
fn an_adaptive_loop_predicting_across_a_late_quantised_drive_matches_the_simulator() {
    let args = ["--scenario", "drive", "--compensation", "adaptive", "--duration", "2"];
    let dir = lockstep_matches_sim("predicted", &args);
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 2001);
}

/// A drive that reports 1–4 ticks late, the model told: the adaptive strategy lands as
/// softly as without delay and tracks as well, two orders of magnitude below `none`.
#[test]
fn adaptive_lands_softly_across_every_delay_the_model_knows() {
    for d in ["1", "2", "3", "4"] {
        let m = sim_json(&["--sensor-delay", d]);
        let none = sim_json(&["--sensor-delay", d, "--compensation", "none"]);
        let (mean, max) = (number(&m, "mean_impact_velocity"), number(&m, "max_impact_velocity"));
        let rms = number(&m, "rms_error");
        let below = number(&none, "mean_impact_velocity") / mean;
        assert!(mean <= 0.05 && max <= 0.1, "delay {d}: mean {mean}, max {max} rad/s");
        assert!(rms <= 1e-3, "delay {d}: rms {rms} rad");
        assert!(below >= 100.0, "delay {d}: only {below}× below none");
    }
}

/// A delay the model is not told (plant 2 ticks, model 0) is measured from the torque
/// steps of the traversals, reported once as an event naming it, and predicted across:
/// the landings are soft again. Runs with no delay report none.
#[test]
fn a_delay_the_model_was_not_told_is_measured_reported_and_handled() {
    let dir = lashless_tests::scratch("sensing-unknown-delay");
    let events = dir.join("events.csv");
    let mut args = vec!["--sensor-delay", "2", "--model-delay", "0", "--events"];
    let path = events.to_str().unwrap();
    args.push(path);
    let m = sim_json(&args);
    let text = std::fs::read_to_string(&events).unwrap();
    let found: Vec<&str> = text.lines().filter(|l| l.contains(",sensor_delay,")).collect();
    assert_eq!(found.len(), 1, "one measurement, stable: {found:?}");
    assert!(found[0].contains("reports 2 ticks late"), "{}", found[0]);
    let mean = number(&m, "mean_impact_velocity");
    assert!(mean <= 0.1, "mean impact {mean} rad/s once the delay is known");
    for quiet in [&[][..], &["--encoder-counts", "131072", "--encoder-noise", "2e-5"][..]] {
        let mut args = quiet.to_vec();
        args.extend(["--events", path]);
        sim_json(&args);
        let text = std::fs::read_to_string(&events).unwrap();
        assert!(!text.contains(",sensor_delay,"), "{quiet:?}: a delay where there is none");
    }
}

/// The target: 17-bit encoders with 2e-5 rad of noise, the nominal scenario and
/// the default compensation: mean impact at most 0.1 rad/s, rms error at most 0.01 rad.
#[test]
fn the_default_compensation_on_noisy_17_bit_encoders_lands_softly_and_tracks() {
    let m = sim_json(&["--encoder-counts", "131072", "--encoder-noise", "2e-5"]);
    let (impact, rms) = (number(&m, "mean_impact_velocity"), number(&m, "rms_error"));
    assert!(impact <= 0.1, "mean impact {impact} rad/s");
    assert!(rms <= 0.01, "rms error {rms} rad");
}

/// Opt-in, `adaptive.shaft_torque_walk_nm_per_sqrt_s`: the shaft torque filtered on the
/// motor brings the realistic drive's mean landing (the `drive` scenario's flags) under
/// the 0.05 rad/s target and its hardest under 0.1, nominal and 1 Hz, at least twice
/// below the second difference's mean (0.07–0.11 rad/s). The default keeps the second
/// difference (docs/results.md: a few noisy cells still crash with the filter).
#[test]
fn a_filtered_shaft_torque_lands_the_realistic_drive_softly() {
    let dir = lashless_tests::scratch("sensing-shaft-observer");
    let config = dir.join("filtered.toml");
    std::fs::write(&config, "[adaptive]\nshaft_torque_walk_nm_per_sqrt_s = 30.0\n").unwrap();
    let drive = [
        "--sensor-delay",
        "2",
        "--encoder-counts",
        "131072",
        "--encoder-noise",
        "2e-5",
        "--coulomb-friction",
        "1",
        "--load-inertia-scale",
        "1.5",
    ];
    for reference in [&[][..], &["--freq", "1", "--amplitude", "1"][..]] {
        let mut args = vec!["--config", config.to_str().unwrap()];
        args.extend(drive);
        args.extend(reference);
        let filtered = sim_json(&args);
        let mut plain = drive.to_vec();
        plain.extend(reference);
        let differenced = sim_json(&plain);
        let (mean, max) =
            (number(&filtered, "mean_impact_velocity"), number(&filtered, "max_impact_velocity"));
        let before = number(&differenced, "mean_impact_velocity");
        assert!(mean <= 0.05 && max <= 0.1, "{reference:?}: mean {mean}, max {max} rad/s");
        assert!(before >= 2.0 * mean, "{reference:?}: {mean} rad/s against {before} before");
    }
}

#[test]
fn noise_or_delay_out_of_range_exits_2_naming_the_value() {
    let cases = [
        (&["--encoder-noise", "-0.00001"][..], "-0.00001"),
        (&["--encoder-noise", "NaN"][..], "NaN"),
        (&["--encoder-noise", "inf"][..], "inf"),
        (&["--encoder-noise", "0.5"][..], "encoder_noise_rad"),
        (&["--sensor-delay", "5000"][..], "sensor_delay_ticks"),
        (&["--sensor-delay", "-1"][..], "-1"),
        (&["--sensor-delay", "1.5"][..], "1.5"),
        (&["--noise-seed", "-3"][..], "-3"),
    ];
    lashless_tests::assert_bad_scenario_values(
        &cases,
        &namespace("sensing-bad"),
        &["--encoder-noise", "-2"],
        "-2",
    );
}
