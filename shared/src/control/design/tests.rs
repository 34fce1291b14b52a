use super::*;
use approx::assert_relative_eq;

use super::response::wrap_deg;
use super::sections::{Cx, Sections};
use crate::control::linear::LinearController;

fn nominal() -> PlantParams {
    PlantParams::default()
}

fn default_design() -> ContactDesign {
    design_contact_controller(&nominal(), &ContactDesignSpec::default(), DEFAULT_PERIOD_S)
        .expect("the default spec is designable")
}

fn scaled(k: f64, j: f64) -> PlantParams {
    let p = nominal();
    PlantParams { k: p.k * k, jm: p.jm * j, jl: p.jl * j, ..p }
}

fn cx(p: (f64, f64)) -> Cx {
    Cx::new(p.0, p.1)
}

/// Linear two-mass drive without backlash, eqs. (1) and (6); x = [θm, θl, ωm, ωl].
fn deriv(p: &PlantParams, x: [f64; 4], tm: f64, t_load: f64) -> [f64; 4] {
    let shaft = p.k * (x[0] - x[1]) + p.c * (x[2] - x[3]);
    [x[2], x[3], (tm - p.cm * x[2] - shaft) / p.jm, (shaft - p.cl * x[3] - t_load) / p.jl]
}

fn rk4(p: &PlantParams, x: [f64; 4], tm: f64, t_load: f64, h: f64) -> [f64; 4] {
    let add = |a: [f64; 4], b: [f64; 4], s: f64| {
        [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2], a[3] + s * b[3]]
    };
    let k1 = deriv(p, x, tm, t_load);
    let k2 = deriv(p, add(x, k1, 0.5 * h), tm, t_load);
    let k3 = deriv(p, add(x, k2, 0.5 * h), tm, t_load);
    let k4 = deriv(p, add(x, k3, h), tm, t_load);
    let mut y = x;
    for i in 0..4 {
        y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    y
}

/// Samples at the control ticks: (t, θl, θd, Tm).
struct Trace {
    samples: Vec<(f64, f64, f64, f64)>,
}

impl Trace {
    fn window(&self, t0: f64, t1: f64) -> impl Iterator<Item = &(f64, f64, f64, f64)> {
        self.samples.iter().filter(move |s| s.0 >= t0 && s.0 <= t1)
    }
}

/// Closed loop at Ts = 1 ms with a zero-order hold: the plant is sampled at t_k, the
/// torque computed from e_k = 1 − θl(t_k) is held over [t_k, t_k+1), integrated with 20
/// RK4 sub-steps (50 µs, 1/120 of the 24 ms resonance period).
fn closed_loop(
    truth: &PlantParams,
    design: &ContactDesign,
    duration_s: f64,
    load_torque: impl Fn(f64) -> f64,
) -> Trace {
    let ts = design.period_s;
    let sub = 20;
    let h = ts / sub as f64;
    let mut ctrl = LinearController::new(design);
    let mut x = [0.0; 4];
    let ticks = (duration_s / ts).round() as usize;
    let mut samples = Vec::with_capacity(ticks);
    for tick in 0..ticks {
        let t = tick as f64 * ts;
        let u = ctrl.update(1.0 - x[1]);
        samples.push((t, x[1], x[0] - x[1], u));
        let tl = load_torque(t);
        for _ in 0..sub {
            x = rk4(truth, x, u, tl, h);
        }
    }
    Trace { samples }
}

fn assert_settles(name: &str, trace: &Trace, t_end: f64) {
    let late = (t_end - 2.0, t_end);
    let max_err = trace.window(late.0, late.1).map(|s| (1.0 - s.1).abs()).fold(0.0, f64::max);
    let max_torque = trace.window(late.0, late.1).map(|s| s.3.abs()).fold(0.0, f64::max);
    let td: Vec<f64> = trace.window(late.0, late.1).map(|s| s.2).collect();
    let td_mean = td.iter().sum::<f64>() / td.len() as f64;
    let td_osc = td.iter().map(|v| (v - td_mean).abs()).fold(0.0, f64::max);
    let all_bounded = trace.samples.iter().all(|s| s.1.abs() < 3.0 && s.3.is_finite());
    println!("{name}: max |e| {max_err:.2e}, max |Tm| {max_torque:.2e}, θd ripple {td_osc:.2e}");
    assert!(all_bounded, "{name}: response left ±3 rad");
    assert!(max_err < 1e-4, "{name}: steady-state error {max_err}");
    assert!(td_osc < 1e-6, "{name}: residual shaft oscillation {td_osc} rad");
}

// Reported with `cargo test -- --nocapture` (Ts = 1 ms, eq. (28)):
// K 66.283 N·m/rad, ωi 3.000, ωz 7.370, ωp 122.11, notch 258.77 (ζz 0.05, ζp 0.7),
// low-pass 776.3 rad/s; crossover 30.000 rad/s, PM 50.00°, GM 13.91 dB at 109.1 rad/s,
// resonance peak −20.58 dB at 258.5 rad/s.
#[test]
fn default_design_meets_the_targets() {
    let d = default_design();
    let m = margins(&nominal(), &d);
    println!("{d:?}\n{m:?}");
    assert!(m.phase_margin_deg >= 45.0, "{m:?}");
    assert!(m.gain_margin_db >= 6.0, "{m:?}");
    assert!((m.crossover_rad_s - 30.0).abs() <= 0.2 * 30.0, "{m:?}");
    assert!(m.resonance_loop_gain_db <= -6.0, "{m:?}");
    // Designed on the discrete loop, so the spec is met exactly.
    assert_relative_eq!(m.crossover_rad_s, 30.0, max_relative = 1e-9);
    assert_relative_eq!(m.phase_margin_deg, 50.0, max_relative = 1e-9);
    // Derived, not hard-coded: ωi = ωc/10, lead maximum at ωc, notch on ωn.
    assert_relative_eq!(d.integral_rad_s, 3.0, max_relative = 1e-12);
    assert_relative_eq!((d.lead_zero_rad_s * d.lead_pole_rad_s).sqrt(), 30.0, max_relative = 1e-12);
    assert_relative_eq!(d.notch_rad_s, contact_resonance_rad_s(&nominal()));
    assert_relative_eq!(d.lowpass_rad_s, 3.0 * d.notch_rad_s);
}

// k×0.7: PM 49.9°, resonance −7.9 dB; k×1.3: PM 50.0°, −12.7 dB; J×0.7: crossover
// 40.9 rad/s, PM 46.3°, GM 11.5 dB, −10.8 dB; J×1.3: crossover 23.8 rad/s, PM 50.2°,
// −10.6 dB (conditionally stable there: the low-frequency crossing at 1.3 rad/s has
// |L| = +42.5 dB, see `margins`).
#[test]
fn default_design_gain_stabilises_the_resonance_under_thirty_percent_errors() {
    let d = default_design();
    for (name, p) in [
        ("k*0.7", scaled(0.7, 1.0)),
        ("k*1.3", scaled(1.3, 1.0)),
        ("J*0.7", scaled(1.0, 0.7)),
        ("J*1.3", scaled(1.0, 1.3)),
    ] {
        let m = margins(&p, &d);
        println!("{name}: {m:?}");
        assert!(m.resonance_loop_gain_db < -6.0, "{name}: {m:?}");
        assert!(m.phase_margin_deg > 45.0, "{name}: {m:?}");
        assert!(m.gain_margin_db > 6.0, "{name}: {m:?}");
    }
}

#[test]
fn margins_are_consistent_with_the_loop_at_the_reported_frequencies() {
    let p = nominal();
    let d = default_design();
    let m = margins(&p, &d);
    let lc = cx(loop_response(&p, &d, m.crossover_rad_s));
    assert_relative_eq!(lc.norm(), 1.0, max_relative = 1e-9);
    let phase = lc.arg().to_degrees();
    assert_relative_eq!(wrap_deg(phase - (-180.0 + m.phase_margin_deg)), 0.0, epsilon = 1e-9);
    let lp = cx(loop_response(&p, &d, m.phase_crossover_rad_s));
    assert!(lp.re < 0.0);
    assert!(lp.im.abs() < 1e-9 * lp.norm(), "{lp:?}");
    assert_relative_eq!(20.0 * lp.norm().log10(), -m.gain_margin_db, epsilon = 1e-9);
    let lr = cx(loop_response(&p, &d, m.resonance_rad_s));
    assert_relative_eq!(20.0 * lr.norm().log10(), m.resonance_loop_gain_db, epsilon = 1e-12);
    // An independent brute-force scan (linear grid, 1 mrad/s) finds no larger loop gain
    // in the band and the same gain crossing.
    let wn = contact_resonance_rad_s(&p);
    let mut w = RESONANCE_BAND_LOW * wn;
    let mut peak: f64 = 0.0;
    while w <= RESONANCE_BAND_HIGH * wn {
        peak = peak.max(cx(loop_response(&p, &d, w)).norm());
        w += 1e-3;
    }
    assert!(20.0 * peak.log10() <= m.resonance_loop_gain_db + 1e-9);
    assert!(20.0 * peak.log10() >= m.resonance_loop_gain_db - 1e-4);
    let mut w = 20.0;
    while cx(loop_response(&p, &d, w)).norm() > 1.0 {
        w += 1e-4;
    }
    assert!((w - m.crossover_rad_s).abs() < 2e-4, "{w} vs {}", m.crossover_rad_s);
}

/// With every section but the gain removed and a stiff spring, the loop is
/// `K/(s·(J·s + b))·e^{−sTs/2}` (J = Jm + Jl, b = cm + cl) whose margins follow by hand:
/// `|L| = 1` at `ω² = (√(b⁴ + 4J²K²) − b²)/(2J²)`, `PM = 90° − atan(Jω/b) − ωTs/2`, and
/// the phase reaches −180° where `atan(Jω/b) + ωTs/2 = 90°`.
#[test]
fn margins_match_a_hand_computed_rigid_body_loop() {
    let p = PlantParams { k: 1e9, c: 0.0, ..nominal() };
    let (j, b, ts, k) = (p.jm + p.jl, p.cm + p.cl, 1e-3, 270.0);
    let d = ContactDesign {
        gain: k,
        integral_rad_s: 0.0,
        lead_zero_rad_s: 1.0,
        lead_pole_rad_s: 1.0,
        notch_rad_s: 0.0,
        notch_zeta_zero: 0.0,
        notch_zeta_pole: 0.0,
        lowpass_rad_s: 0.0,
        period_s: ts,
    };
    let wc = (((b.powi(4) + 4.0 * j * j * k * k).sqrt() - b * b) / (2.0 * j * j)).sqrt();
    let pm = 90.0 - (j * wc / b).atan().to_degrees() - (0.5 * wc * ts).to_degrees();
    // Phase crossover by hand: f(ω) = atan(Jω/b) + ωTs/2 − π/2 rises through 0.
    let (mut lo, mut hi) = (1.0_f64, 1000.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if (j * mid / b).atan() + 0.5 * mid * ts < 0.5 * PI {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let wpc = lo;
    let gm = 20.0 * (wpc * (j * j * wpc * wpc + b * b).sqrt() / k).log10();
    let m = margins(&p, &d);
    println!("hand: wc {wc}, pm {pm}, wpc {wpc}, gm {gm}\n{m:?}");
    assert_relative_eq!(m.crossover_rad_s, wc, max_relative = 1e-5);
    assert_relative_eq!(m.phase_margin_deg, pm, max_relative = 1e-5);
    assert_relative_eq!(m.phase_crossover_rad_s, wpc, max_relative = 1e-5);
    assert_relative_eq!(m.gain_margin_db, gm, max_relative = 1e-5);
}

#[test]
fn without_the_notch_the_resonance_is_not_gain_stabilised() {
    let p = nominal();
    let d = ContactDesign { notch_rad_s: 0.0, ..default_design() };
    let m = margins(&p, &d);
    println!("{m:?}");
    // The peak is at +2.3 dB; the loop is stable only because of the resonance's phase
    // (PM −47° at its 254 rad/s crossing, GM 12.9 dB at 219 rad/s): margins() reports
    // the resonance crossing, not the comfortable one at 30 rad/s.
    assert!(m.resonance_loop_gain_db > 0.0, "{m:?}");
    assert!(m.crossover_rad_s > 200.0 && m.phase_margin_deg.abs() < 50.0, "{m:?}");
}

#[test]
fn margins_report_no_crossing_as_nan_frequency_and_infinite_margin() {
    let d = ContactDesign { gain: 1e-3, ..default_design() };
    let m = margins(&nominal(), &d);
    assert!(m.crossover_rad_s.is_nan());
    assert_eq!(m.phase_margin_deg, f64::INFINITY);
    assert!(m.resonance_loop_gain_db < -60.0);
}

/// The discrete sections are the continuous ones at the Tustin-warped frequency
/// `(2/Ts)·tan(ωTs/2)` (the notch: prewarped, `(ωn/tan(ωnTs/2))·tan(ωTs/2)`).
#[test]
fn controller_response_equals_the_continuous_sections_at_the_warped_frequency() {
    let d = default_design();
    let ts = d.period_s;
    for w in [0.3, 3.0, 30.0, 122.0, 258.77, 700.0, 3000.0] {
        let s = Cx::new(0.0, 2.0 / ts * (0.5 * w * ts).tan());
        let sn =
            Cx::new(0.0, d.notch_rad_s / (0.5 * d.notch_rad_s * ts).tan() * (0.5 * w * ts).tan());
        let wn2 = Cx::new(d.notch_rad_s * d.notch_rad_s, 0.0);
        let pi = Cx::new(1.0, 0.0) + Cx::new(d.integral_rad_s, 0.0) / s;
        let lead = (Cx::new(1.0, 0.0) + s.scale(1.0 / d.lead_zero_rad_s))
            / (Cx::new(1.0, 0.0) + s.scale(1.0 / d.lead_pole_rad_s));
        let notch = (sn * sn + sn.scale(2.0 * d.notch_zeta_zero * d.notch_rad_s) + wn2)
            / (sn * sn + sn.scale(2.0 * d.notch_zeta_pole * d.notch_rad_s) + wn2);
        let lp = Cx::new(1.0, 0.0) / (Cx::new(1.0, 0.0) + s.scale(1.0 / d.lowpass_rad_s));
        let expect = (pi * lead * notch * lp).scale(d.gain);
        let got = cx(controller_response(&d, w));
        assert!((got - expect).norm() <= 1e-9 * expect.norm(), "w {w}: {got:?} vs {expect:?}");
    }
    // The discrete notch bottom is exactly on ωn: depth ζz/ζp.
    let at_wn = Sections::new(&d).notch.response(d.notch_rad_s, ts).norm();
    assert_relative_eq!(at_wn, d.notch_zeta_zero / d.notch_zeta_pole, max_relative = 1e-9);
}

/// Least-squares fit of y ≈ A·sin + B·cos + C (the constant absorbs the integrator's
/// offset from starting the sine at zero).
fn fit_sine(w: f64, ts: f64, samples: &[(usize, f64)]) -> Cx {
    let mut m = [[0.0; 3]; 3];
    let mut r = [0.0; 3];
    for &(k, y) in samples {
        let t = k as f64 * ts;
        let phi = [(w * t).sin(), (w * t).cos(), 1.0];
        for i in 0..3 {
            r[i] += phi[i] * y;
            for j in 0..3 {
                m[i][j] += phi[i] * phi[j];
            }
        }
    }
    // Cramer's rule on the 3×3 normal equations.
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let with_column = |c: usize| {
        let mut a = m;
        for (row, rhs) in a.iter_mut().zip(r) {
            row[c] = rhs;
        }
        det(a)
    };
    let d = det(m);
    let x = [with_column(0) / d, with_column(1) / d];
    // y = |C|·sin(ωt + ∠C) = Re C·sin(ωt) + Im C·cos(ωt).
    Cx::new(x[0], x[1])
}

#[test]
fn discrete_controller_frequency_response_matches_simulated_sinusoidal_steady_state() {
    let d = default_design();
    let ts = d.period_s;
    for w in [5.0, 30.0, 100.0, 258.77, 800.0, 2500.0] {
        let mut ctrl = LinearController::new(&d);
        let (settle, fit) = (2000, 3000);
        let mut samples = Vec::with_capacity(fit);
        for k in 0..settle + fit {
            let u = ctrl.update((w * k as f64 * ts).sin());
            if k >= settle {
                samples.push((k, u));
            }
        }
        let got = fit_sine(w, ts, &samples);
        let expect = cx(controller_response(&d, w));
        println!(
            "w {w}: sim |C| {:.6} ∠{:.4}°, response |C| {:.6} ∠{:.4}°",
            got.norm(),
            got.arg().to_degrees(),
            expect.norm(),
            expect.arg().to_degrees()
        );
        assert!((got - expect).norm() <= 1e-6 * expect.norm(), "w {w}: {got:?} vs {expect:?}");
    }
}

#[test]
fn closed_loop_tracks_a_step_without_steady_state_error_and_without_resonance() {
    let d = default_design();
    let trace = closed_loop(&nominal(), &d, 10.0, |_| 0.0);
    assert_settles("nominal", &trace, 10.0);
    let overshoot = trace.samples.iter().map(|s| s.1).fold(f64::MIN, f64::max) - 1.0;
    println!("overshoot {:.1} %", 100.0 * overshoot);
    assert!(overshoot < 0.5, "overshoot {overshoot}");
}

#[test]
fn closed_loop_stays_stable_with_stiffness_and_inertia_off_by_thirty_percent() {
    let d = default_design();
    for (name, p) in [
        ("k*0.7", scaled(0.7, 1.0)),
        ("k*1.3", scaled(1.3, 1.0)),
        ("J*0.7", scaled(1.0, 0.7)),
        ("J*1.3", scaled(1.0, 1.3)),
    ] {
        let trace = closed_loop(&p, &d, 10.0, |_| 0.0);
        assert_settles(name, &trace, 10.0);
    }
}

#[test]
fn closed_loop_integrator_removes_the_error_of_a_constant_load_torque() {
    let d = default_design();
    let trace = closed_loop(&nominal(), &d, 20.0, |t| if t >= 5.0 { 2.0 } else { 0.0 });
    assert_settles("load 2 N·m", &trace, 20.0);
    let torque_end = trace.samples.last().map(|s| s.3).unwrap_or(f64::NAN);
    // The steady torque balances the load (no velocity, so no friction).
    assert_relative_eq!(torque_end, 2.0, max_relative = 1e-3);
}

#[test]
fn bode_phases_are_unwrapped_and_consistent() {
    let p = nominal();
    let d = default_design();
    let pts = bode(&p, &d, 0.1, PI / d.period_s, 4000);
    assert_eq!(pts.len(), 4000);
    assert_relative_eq!(pts[0].w_rad_s, 0.1);
    assert_relative_eq!(pts[0].plant_deg, -90.0, epsilon = 3.0);
    assert_relative_eq!(pts[0].controller_deg, -90.0, epsilon = 3.0);
    for w in pts.windows(2) {
        assert!((w[1].plant_deg - w[0].plant_deg).abs() < 45.0, "{:?}", w);
        assert!((w[1].controller_deg - w[0].controller_deg).abs() < 45.0, "{:?}", w);
        assert!((w[1].loop_deg - w[0].loop_deg).abs() < 45.0, "{:?}", w);
    }
    for b in &pts {
        let l = cx(loop_response(&p, &d, b.w_rad_s));
        assert_relative_eq!(b.loop_db, 20.0 * l.norm().log10(), epsilon = 1e-9);
        assert_relative_eq!(wrap_deg(b.loop_deg - l.arg().to_degrees()), 0.0, epsilon = 1e-9);
        assert_relative_eq!(b.loop_db, b.plant_db + b.controller_db, epsilon = 1e-9);
    }
    // Past the resonance the plant has lost another 180°: −360° + the zero's lead.
    let last = pts.last().map(|b| b.plant_deg).unwrap_or(f64::NAN);
    assert!(last < -300.0 && last > -360.0, "{last}");
    // The loop is at −180° + PM at the crossover, on the same branch.
    let pc = bode(&p, &d, 30.0, 30.0, 1)[0].loop_deg;
    assert_relative_eq!(pc, -130.0, epsilon = 1e-6);
    assert!(bode(&p, &d, 10.0, 1.0, 10).is_empty());
    assert!(bode(&p, &d, 1.0, 10.0, 0).is_empty());
    assert!(bode(&p, &d, f64::NAN, 10.0, 5).is_empty());
}

#[test]
fn bad_specs_return_errors_naming_the_value() {
    let p = nominal();
    let base = ContactDesignSpec::default();
    let ts = DEFAULT_PERIOD_S;
    let cases: Vec<(ContactDesignSpec, PlantParams, f64, &str)> = vec![
        (ContactDesignSpec { crossover_rad_s: f64::NAN, ..base }, p, ts, "crossover_rad_s = NaN"),
        (ContactDesignSpec { crossover_rad_s: -3.0, ..base }, p, ts, "crossover_rad_s = -3"),
        (
            ContactDesignSpec { crossover_rad_s: 4000.0, ..base },
            p,
            ts,
            "crossover_rad_s = 4000 rad/s is at or above the Nyquist",
        ),
        (
            ContactDesignSpec { crossover_rad_s: 300.0, ..base },
            p,
            ts,
            "crossover_rad_s = 300 rad/s is at or above the contact resonance",
        ),
        (ContactDesignSpec { phase_margin_deg: 0.0, ..base }, p, ts, "phase_margin_deg = 0"),
        (ContactDesignSpec { phase_margin_deg: 90.0, ..base }, p, ts, "phase_margin_deg = 90"),
        (ContactDesignSpec { phase_margin_deg: f64::NAN, ..base }, p, ts, "phase_margin_deg = NaN"),
        (
            ContactDesignSpec { phase_margin_deg: 85.0, ..base },
            p,
            ts,
            "phase_margin_deg = 85 at crossover_rad_s = 30 needs",
        ),
        (ContactDesignSpec { integral_ratio: 0.5, ..base }, p, ts, "integral_ratio = 0.5"),
        (
            ContactDesignSpec { integral_ratio: f64::INFINITY, ..base },
            p,
            ts,
            "integral_ratio = inf",
        ),
        (ContactDesignSpec { notch_zeta_zero: -0.1, ..base }, p, ts, "notch_zeta_zero = -0.1"),
        (ContactDesignSpec { notch_zeta_pole: 0.0, ..base }, p, ts, "notch_zeta_pole = 0"),
        (
            ContactDesignSpec { notch_zeta_zero: 0.8, ..base },
            p,
            ts,
            "notch_zeta_zero = 0.8 must be smaller than notch_zeta_pole = 0.7",
        ),
        (ContactDesignSpec { lowpass_ratio: -1.0, ..base }, p, ts, "lowpass_ratio = -1"),
        (
            ContactDesignSpec { lowpass_ratio: 0.1, ..base },
            p,
            ts,
            "lowpass_ratio = 0.1 puts the low-pass pole",
        ),
        (base, PlantParams { jm: -1.0, ..p }, ts, "inertia_motor_kgm2` = -1"),
        (base, PlantParams { k: f64::NAN, ..p }, ts, "stiffness_nm_per_rad` = NaN"),
        (base, p, 0.0, "period_s = 0"),
        (base, p, f64::NAN, "period_s = NaN"),
        (base, p, 0.02, "contact resonance ωn = 258.77"),
    ];
    for (spec, plant, period, needle) in cases {
        let err = design_contact_controller(&plant, &spec, period).expect_err(needle).to_string();
        assert!(err.contains(needle), "`{err}` does not contain `{needle}`");
    }
}

#[test]
fn no_low_pass_and_other_periods_still_meet_the_targets() {
    let p = nominal();
    for (spec, ts) in [
        (ContactDesignSpec { lowpass_ratio: 0.0, ..Default::default() }, 1e-3),
        (ContactDesignSpec::default(), 0.5e-3),
        (ContactDesignSpec::default(), 2e-3),
    ] {
        let d = design_contact_controller(&p, &spec, ts).expect("designable");
        let m = margins(&p, &d);
        println!("{spec:?} Ts {ts}: {d:?}\n  {m:?}");
        assert_relative_eq!(m.phase_margin_deg, spec.phase_margin_deg, max_relative = 1e-9);
        assert!(m.gain_margin_db >= 6.0 && m.resonance_loop_gain_db <= -6.0, "{m:?}");
    }
}

#[test]
fn spec_deserialises_with_defaults_and_rejects_unknown_keys() {
    fn from_pairs(v: &[(&str, f64)]) -> Result<ContactDesignSpec, serde::de::value::Error> {
        use serde::de::IntoDeserializer;
        let map: std::collections::BTreeMap<String, f64> =
            v.iter().map(|(k, x)| (k.to_string(), *x)).collect();
        ContactDesignSpec::deserialize(map.into_deserializer())
    }
    use serde::Deserialize;
    let s = from_pairs(&[("crossover_rad_s", 25.0)]).expect("partial spec");
    assert_eq!(s, ContactDesignSpec { crossover_rad_s: 25.0, ..Default::default() });
    let err = from_pairs(&[("crossover", 25.0)]).expect_err("unknown key").to_string();
    assert!(err.contains("crossover"), "{err}");
}
