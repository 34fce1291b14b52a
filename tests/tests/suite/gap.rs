//! The unknown gap: the adaptive strategy as a process set against the in-process
//! simulator, and the bad values of the gap's scenario options.

#![allow(clippy::unwrap_used)]

use lashless_tests::{lockstep_matches_sim, namespace, sim_json};

/// A gap 20 % smaller than the controllers assume, drifting wider over the run, on
/// 17-bit encoders: every option of the gap reaches plant-proc and the supervisor through
/// launch.sh's run.toml, and the lockstep process set is still bit for bit the
/// simulator, estimate column included.
#[test]
fn adaptive_lockstep_run_on_a_smaller_gap_matches_in_process_simulation_bit_for_bit() {
    let dir = lockstep_matches_sim(
        "gap-lockstep",
        &[
            "--compensation",
            "adaptive",
            "--backlash",
            "0.08",
            "--backlash-drift-to",
            "0.09",
            "--encoder-counts",
            "131072",
            "--duration",
            "6",
        ],
    );
    let trace = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert_eq!(trace.lines().count(), 6001);
    assert!(
        trace.lines().next().unwrap().ends_with(",a_estimate,a_sigma,truth_theta_m,truth_theta_l")
    );

    // The run learnt the gap: the end of the drift is 0.09, the estimate must be near it.
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    let estimate = metrics["backlash_estimate_rad"].as_f64().unwrap();
    assert!((estimate - 0.09).abs() < 0.02 * 0.09, "estimate {estimate} at the end of 0.08 → 0.09");
    let events = std::fs::read_to_string(dir.join("events.csv")).unwrap();
    assert!(events.contains("gap_estimate"), "no gap_estimate event:\n{events}");
}

/// At 1 Hz the adaptive strategy reads the load's need half a traversal ahead and lands
/// every traversal: on the loop's threads (`lashless_tests::threads`, lockstep) every
/// traversal is reported as an event, and the metrics time them (the same run equals the
/// simulator bit for bit: `threads::on_threads_the_lockstep_loop_is_the_simulation_bit_for_bit`).
#[test]
fn adaptive_at_1_hz_reports_and_times_every_traversal_and_lands_it_softly() {
    use lashless::wire::{EventKind, decode_name};
    let mut overrides = lashless::config::Overrides::default();
    for (flag, value) in [("freq", "1"), ("duration", "3")] {
        let spec = lashless::config::OPTIONS.iter().find(|s| s.flag == flag).unwrap();
        spec.set(&mut overrides, value).unwrap();
    }
    let cfg = lashless::config::resolve(None, None, &overrides).unwrap();
    let ns = namespace("gap-1hz");
    let run = lashless_tests::threads::lockstep(&cfg, &ns).unwrap();
    let _ = lashless::io::ipc::cleanup_namespace(&ns);
    let traversals: Vec<String> = run
        .events
        .iter()
        .filter(|e| EventKind::from_u32(e.kind) == Some(EventKind::Traversal))
        .map(|e| decode_name(&e.detail).to_string())
        .collect();
    // 1 Hz for 3 s: two reversals a period, one traversal each (and the first from the
    // middle of the gap at start).
    assert!((6..=9).contains(&traversals.len()), "{} traversals: {traversals:?}", traversals.len());
    // Landings at the creep speed (the first, from the middle of the gap on an unlearnt
    // flank, may be harder).
    let landing = |l: &String| -> f64 {
        l.rsplit("<= ").next().unwrap().trim_end_matches(" rad/s").parse().unwrap()
    };
    assert!(traversals.iter().skip(2).all(|l| landing(l) < 0.1), "{traversals:?}");
    assert!(traversals.iter().rev().take(3).all(|l| landing(l) < 0.05), "{traversals:?}");
    let metrics = lashless::analysis::sim::metrics(&cfg, &run.rows);
    let (mean, max) = (metrics.mean_traversal_s.unwrap(), metrics.max_traversal_s.unwrap());
    assert!(0.0 < mean && mean <= max && max < 0.1, "traversals: mean {mean}, max {max}");
}

/// The targets pinned on the two gaps the paper shows (Figs. 7–8): the adaptive
/// strategy lands at the creep speed and learns the gap; `paper` on the fixed nominal
/// hits the flank at about 1 rad/s on both.
#[test]
fn adaptive_lands_softly_on_the_gaps_of_figs_7_and_8_where_paper_does_not() {
    for gap in ["0.08", "0.12"] {
        let adaptive = sim_json(&["--compensation", "adaptive", "--backlash", gap]);
        let paper = sim_json(&["--compensation", "paper", "--backlash", gap]);
        let g: f64 = gap.parse().unwrap();
        let mean = adaptive["mean_impact_velocity"].as_f64().unwrap();
        let max = adaptive["max_impact_velocity"].as_f64().unwrap();
        let rms = adaptive["rms_error"].as_f64().unwrap();
        let estimate = adaptive["backlash_estimate_rad"].as_f64().unwrap();
        assert!(mean <= 0.05 && max <= 0.1, "G = {gap}: impacts mean {mean}, max {max} rad/s");
        assert!(rms <= 0.006, "G = {gap}: rms {rms}");
        assert!((estimate - g).abs() <= 0.02 * g, "G = {gap}: estimate {estimate}");
        let paper_mean = paper["mean_impact_velocity"].as_f64().unwrap();
        assert!(paper_mean > 10.0 * mean, "G = {gap}: paper {paper_mean} vs adaptive {mean}");
    }
}

#[test]
fn a_gap_drift_target_or_encoder_resolution_that_makes_no_sense_exits_2_naming_it() {
    let cases = [
        (&["--backlash", "-0.1"][..], "-0.1"),
        (&["--backlash", "0"][..], "backlash_rad"),
        (&["--backlash", "NaN"][..], "NaN"),
        (&["--backlash-drift-to", "0"][..], "backlash_drift_to_rad"),
        (&["--backlash-drift-to", "-0.2"][..], "-0.2"),
        (&["--backlash-drift-to", "inf"][..], "inf"),
        (&["--backlash-drift-to", "0.13", "--duration", "0"][..], "duration"),
        (&["--encoder-counts", "-5"][..], "-5"),
        (&["--encoder-counts", "1"][..], "encoder_counts_per_rev"),
        (&["--encoder-counts", "2.5"][..], "2.5"),
        (&["--compensation", "adaptiv"][..], "adaptive"),
    ];
    lashless_tests::assert_bad_scenario_values(
        &cases,
        &namespace("gap-bad"),
        &["--backlash-drift-to", "-1"],
        "-1",
    );
}
