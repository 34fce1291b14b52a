//! Faster references: the adaptive strategy's minimum-time traversal against the
//! baselines at 1–5 Hz, the industrial `inverse` baseline, and the traversal's bad input.

#![allow(clippy::unwrap_used)]

use std::process::Command;
use std::time::Duration;

use lashless_tests::{bin, code, number, run, scratch, sim_json};

const LONG: Duration = Duration::from_secs(120);

/// The targets at 1 Hz/1 rad, 2 Hz/0.5 rad and 5 Hz/0.1 rad: tracking at least as
/// good as no compensation, landings at most 0.1 rad/s and 20× below `none`'s, the whole
/// trace within the torque limit; at 1 Hz a mean traversal of at most 50 ms.
#[test]
fn adaptive_tracks_1_to_5_hz_at_least_as_well_as_none_and_lands_softly() {
    for (freq, amplitude) in [("1", "1"), ("2", "0.5"), ("5", "0.1")] {
        let scenario = ["--freq", freq, "--amplitude", amplitude, "--duration", "5"];
        let none = sim_json(&[&scenario[..], &["--compensation", "none"]].concat());
        let dir = scratch(&format!("frequency-{freq}"));
        let trace = dir.join("trace.csv");
        let adaptive = sim_json(
            &[&scenario[..], &["--compensation", "adaptive", "--out", trace.to_str().unwrap()]]
                .concat(),
        );
        let (rms, rms_none) = (number(&adaptive, "rms_error"), number(&none, "rms_error"));
        assert!(rms <= rms_none, "{freq} Hz: rms {rms} against none's {rms_none}");
        let mean = number(&adaptive, "mean_impact_velocity");
        let mean_none = number(&none, "mean_impact_velocity");
        assert!(mean <= 0.1, "{freq} Hz: mean impact {mean} rad/s");
        assert!(20.0 * mean <= mean_none, "{freq} Hz: {mean} against none's {mean_none}");
        let text = std::fs::read_to_string(&trace).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let column = header.iter().position(|h| *h == "torque").unwrap();
        let peak = lines
            .map(|l| l.split(',').nth(column).unwrap().parse::<f64>().unwrap().abs())
            .fold(0.0, f64::max);
        assert!(peak <= 100.0, "{freq} Hz: torque {peak} N·m over the 100 N·m limit");
        assert!(peak > 80.0, "{freq} Hz: the traversal uses the budget, peak {peak} N·m");
        if freq == "1" {
            let t = number(&adaptive, "mean_traversal_s");
            assert!(t <= 0.05, "1 Hz: mean traversal {t} s");
        }
    }
}

/// The machine-tool baseline runs in the simulator and through the same metrics, lands
/// harder than `adaptive` at the nominal gap (its only brake is the contact controller),
/// and is listed where a wrong compensation is reported.
#[test]
fn inverse_is_a_baseline_adaptive_lands_more_softly_than() {
    let inverse = sim_json(&["--compensation", "inverse"]);
    let adaptive = sim_json(&["--compensation", "adaptive"]);
    let (soft, hard) =
        (number(&adaptive, "mean_impact_velocity"), number(&inverse, "mean_impact_velocity"));
    assert!(hard > 0.0 && soft <= hard, "adaptive {soft} rad/s against inverse {hard}");
    assert!(
        number(&adaptive, "max_impact_velocity") <= number(&inverse, "max_impact_velocity"),
        "{adaptive} against {inverse}"
    );
    let out = run(
        "lashctl sim",
        Command::new(bin("lashctl")).args(["sim", "--compensation", "inverted"]),
        LONG,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(code(&out.status), 2, "{stderr}");
    for kind in ["none", "pi-p", "inverse", "paper", "adaptive"] {
        assert!(stderr.contains(kind), "{kind} not listed: {stderr}");
    }
}

/// A traversal budget or landing speed that cannot drive a traversal exits 2 naming the
/// key and the value, before anything runs.
#[test]
fn a_torque_budget_or_landing_speed_that_is_not_positive_and_finite_exits_2_naming_it() {
    let dir = scratch("frequency-bad");
    let base = run(
        "lashctl scenario",
        Command::new(bin("lashctl")).args(["scenario", "--scenario", "nominal"]),
        LONG,
    );
    assert_eq!(code(&base.status), 0);
    let base = String::from_utf8(base.stdout).unwrap();
    for (key, value) in [
        ("budget_nm", "0.0"),
        ("budget_nm", "-5.0"),
        ("budget_nm", "nan"),
        ("landing_speed_rad_s", "0.0"),
        ("landing_speed_rad_s", "inf"),
        ("braking_share", "1.5"),
    ] {
        let config: String = base
            .lines()
            .map(|l| {
                if l.starts_with(&format!("{key} = ")) {
                    format!("{key} = {value}\n")
                } else {
                    format!("{l}\n")
                }
            })
            .collect();
        assert_ne!(config, base, "{key} is not in the scenario's config");
        let path = dir.join("bad.toml");
        std::fs::write(&path, config).unwrap();
        let out = run(
            "lashctl sim",
            Command::new(bin("lashctl")).arg("sim").arg("--config").arg(&path),
            LONG,
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(code(&out.status), 2, "{key} = {value}: {stderr}");
        assert!(stderr.contains(&format!("adaptive.{key}")), "{key} not named: {stderr}");
        let shown = value.trim_end_matches(".0");
        assert!(stderr.to_lowercase().contains(shown), "{value} not shown: {stderr}");
    }
}
