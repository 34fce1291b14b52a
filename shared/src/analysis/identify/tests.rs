#![allow(clippy::unwrap_used)]

use super::excite::{Excitation, ExciteSpec};
use super::fit::{Estimate, Fit, fit};
use super::*;
use crate::config::Config;

fn plant(seed: u64) -> Config {
    test_plant(seed)
}

fn identify(cfg: &Config, spec: ExciteSpec) -> Fit {
    let mut driver = SimDriver::new(cfg).unwrap();
    let rec = excite_in_process(&mut driver, spec).map_err(|(e, _)| e).unwrap();
    fit(&rec).unwrap()
}

/// Relative error of an estimate against the truth.
fn err(e: &Estimate, truth: f64) -> f64 {
    (e.value / truth - 1.0).abs()
}

/// The targets of the commissioning issue, on the realistic drive and five random plants
/// around it, each identified from 20 s of loop time within 50 N·m: inertias and stiffness
/// within 5 %, the half gap within 1 %, the delay and the encoders exactly, frictions and
/// damping within 25 %, the truth inside ≥ 90 % of the printed 95 % intervals.
#[test]
fn identify_finds_the_drive_and_five_random_plants_within_the_targets() {
    let (mut inside, mut total) = (0, 0);
    for seed in 0..6 {
        let cfg = plant(seed);
        let p = cfg.plant.params();
        let f = identify(&cfg, ExciteSpec { torque_nm: 50.0, ..ExciteSpec::default() });
        assert_eq!(f.delay_ticks, 2, "seed {seed}");
        assert!(f.delay_decisive, "seed {seed}: {:?}", f.delay_residuals);
        assert_eq!(f.counts_per_rev, Some(1 << 17), "seed {seed}");
        assert!(f.undetermined.is_empty(), "seed {seed}: {:?}", f.undetermined);
        for (name, e, truth, tol) in [
            ("Jm", &f.inertia_motor, p.jm, 0.05),
            ("Jl", &f.inertia_load, p.jl, 0.05),
            ("k", &f.stiffness, p.k, 0.05),
            ("a", &f.backlash, p.a, 0.01),
            ("cm", &f.friction_motor, p.cm, 0.25),
            ("cl", &f.friction_load, p.cl, 0.25),
            ("fcl", &f.coulomb_load, p.fcl, 0.25),
            ("c", &f.damping, p.c, 0.25),
        ] {
            assert!(err(e, truth) <= tol, "seed {seed}: {name} {e:?}, truth {truth}");
            inside += usize::from(e.covers(truth));
            total += 1;
        }
        // The motor's dry friction: the drive has none (the interval must say it may be
        // zero), the random plants 0.1–0.4 N·m.
        if p.fcm == 0.0 {
            assert!(f.coulomb_motor.value.abs() < 0.05, "seed {seed}: {:?}", f.coulomb_motor);
        } else {
            assert!(err(&f.coulomb_motor, p.fcm) <= 0.25, "seed {seed}: {:?}", f.coulomb_motor);
        }
        inside +=
            usize::from(f.coulomb_motor.covers(p.fcm)) + usize::from(f.encoder_offset.covers(0.0));
        total += 2;
    }
    assert!(inside as f64 >= 0.9 * total as f64, "{inside} of {total} intervals hold the truth");
}

#[test]
fn the_delay_is_found_exactly_from_none_to_four_ticks() {
    for d in 0..=4 {
        let mut cfg = plant(0);
        cfg.plant.sensor_delay_ticks = d;
        let f = identify(
            &cfg,
            ExciteSpec { torque_nm: 30.0, duration_s: 8.0, ..ExciteSpec::default() },
        );
        assert_eq!(f.delay_ticks, d, "{:?}", f.delay_residuals);
        assert!(f.delay_decisive, "{:?}", f.delay_residuals);
    }
}

/// Ideal encoders (no noise, no counts): nothing to compensate, the fit is as good.
#[test]
fn ideal_encoders_give_the_paper_drive_and_no_resolution() {
    let cfg = Config::default();
    let p = cfg.plant.params();
    let f =
        identify(&cfg, ExciteSpec { torque_nm: 30.0, duration_s: 10.0, ..ExciteSpec::default() });
    assert_eq!(f.counts_per_rev, None);
    assert!(f.noise_rad < 1e-9, "{}", f.noise_rad);
    assert_eq!(f.delay_ticks, 0);
    for (e, truth, tol) in [
        (&f.inertia_motor, p.jm, 0.01),
        (&f.inertia_load, p.jl, 0.01),
        (&f.stiffness, p.k, 0.01),
        (&f.backlash, p.a, 0.001),
    ] {
        assert!(err(e, truth) <= tol, "{e:?}, truth {truth}");
    }
}

#[test]
fn the_excitation_stays_within_its_torque_and_keeps_its_stroke_inside_the_window() {
    let cfg = plant(0);
    let mut driver = SimDriver::new(&cfg).unwrap();
    let spec = ExciteSpec { torque_nm: 12.0, duration_s: 6.0, ..ExciteSpec::default() };
    let rec = excite_in_process(&mut driver, spec).map_err(|(e, _)| e).unwrap();
    let peak = rec.torque.iter().fold(0.0f64, |m, u| m.max(u.abs()));
    assert!(peak <= 12.0 && peak > 6.0, "peak {peak}");
    assert_eq!(rec.torque.len(), 6000);
    // The stroke shrinks with the window: a ±0.2 rad window is kept.
    let mut driver = SimDriver::new(&cfg).unwrap();
    let spec = ExciteSpec { travel_rad: 0.2, duration_s: 6.0, ..ExciteSpec::default() };
    let Ok(rec) = excite_in_process(&mut driver, spec) else { panic!("left a ±0.2 rad window") };
    assert_eq!(rec.torque.len(), 6000);
}

/// Readings beyond the window or the speed bound end the excitation with the reason (the
/// caller commands zero); a motor that does not move in its first second, too.
#[test]
fn the_excitation_refuses_to_go_on_past_its_bounds() {
    let spec = ExciteSpec::default();
    let mut e = Excitation::new(spec);
    assert_eq!(e.command(0, 0.0, 1.0), Ok(Some(0.0)));
    let why = e.command(1, 0.0, 4.5).unwrap_err();
    assert!(
        why.to_string().contains(
            "reached 4.500 rad, outside the --travel window ±3 rad around its start 1.000 rad"
        ),
        "{why}"
    );
    let mut e = Excitation::new(spec);
    for k in 0..4 {
        e.command(k, 0.0, 0.0).unwrap();
    }
    // 0.1 rad in four ticks: 25 rad/s.
    let why = e.command(4, 0.1, 0.0).unwrap_err();
    assert!(
        why.to_string().contains("the motor reached 25.00 rad/s, above the bound of 20 rad/s"),
        "{why}"
    );
    let mut e = Excitation::new(spec);
    let still = (0..2000).find_map(|k| e.command(k, 0.0, 0.0).err()).unwrap();
    assert!(matches!(still, Runaway::Still { .. }), "{still}");
}

#[test]
fn a_record_that_cannot_be_fitted_says_why() {
    let rec = |n: usize| fit::Record {
        period_s: 0.001,
        torque: vec![0.0; n],
        theta_m: vec![0.0; n],
        theta_l: vec![0.0; n],
    };
    assert_eq!(fit(&rec(100)).unwrap_err(), fit::FitError::TooShort(100));
    assert_eq!(fit(&rec(1000)).unwrap_err(), fit::FitError::NoMotion);
    let mut r = rec(1000);
    r.theta_l[7] = f64::NAN;
    assert!(fit(&r).unwrap_err().to_string().contains("theta_l at tick 7"));
    let mut r = rec(1000);
    r.torque.pop();
    assert!(matches!(fit(&r).unwrap_err(), fit::FitError::Ragged(_)));
}

/// What identify is for: a loop that knows its drive. On the random plants whose load's
/// dry friction brakes it harder than the nominal sine asks (1.7 and 1.1 N·m against
/// Jl·θ̈r ≈ 0.5 N·m at the peaks), settings of the kind `lashctl tune` picks (the filtered
/// shaft torque, a direction hysteresis of 0.6 of the load's friction torque at the peak
/// speed) believing the true drive meet the commissioning targets: the direction waits for
/// the reference to turn, the traversal counts the friction. (Without the first, the first
/// drive tracked at 2.6e-3 rad rms; without the second, the second landed at 0.14 rad/s.)
#[test]
fn a_loop_that_knows_a_dry_friction_drive_lands_softly_and_tracks_it() {
    for seed in [1, 2] {
        let mut cfg = plant(seed);
        cfg.model = crate::config::ModelSection {
            backlash_rad: cfg.plant.backlash_rad,
            ..crate::config::ModelSection::default()
        };
        let p = cfg.plant.params();
        let peak_speed =
            2.0 * std::f64::consts::PI * cfg.reference.frequency_hz * cfg.reference.amplitude_rad;
        cfg.supervisor.direction_hysteresis = 0.6 * (p.fcl + p.cl * peak_speed);
        cfg.adaptive.shaft_torque_walk_nm_per_sqrt_s = 0.3;
        cfg.adaptive.landing_speed_rad_s = 0.03;
        let out = crate::analysis::sim::simulate(&cfg).unwrap();
        let m = crate::analysis::sim::metrics(&cfg, &out.rows);
        assert!(m.impacts >= 2, "seed {seed}: {m:?}");
        assert!(m.mean_impact_velocity <= 0.05, "seed {seed}: {m:?}");
        assert!(m.max_impact_velocity <= 0.1, "seed {seed}: {m:?}");
        assert!(m.rms_error <= 2e-3, "seed {seed}: {m:?}");
    }
}
