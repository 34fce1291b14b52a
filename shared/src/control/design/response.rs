//! Frequency responses of the plant (eq. (7)), the discrete controller and the loop;
//! the loop's stability margins and Bode data.

use std::f64::consts::PI;

use super::sections::{Cx, Sections, pair};
use super::{
    ContactDesign, MARGIN_GRID_MIN_RAD_S, MARGIN_GRID_POINTS, RESONANCE_BAND_HIGH,
    RESONANCE_BAND_LOW, contact_resonance_rad_s,
};
use crate::model::params::PlantParams;

/// Stability margins and resonance attenuation of the discrete loop (see [`margins`]).
///
/// Non-finite values mean "does not exist": `crossover_rad_s` NaN with
/// `phase_margin_deg = +inf` when `|L|` never crosses 1 on the grid, `phase_crossover_rad_s`
/// NaN with `gain_margin_db = +inf` when the loop never crosses the negative real axis.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Margins {
    /// Gain-crossover frequency, rad/s: where `|L| = 1`. Of several crossings (a resonance
    /// peak above 0 dB adds two), the one whose phase is closest to −180°.
    pub crossover_rad_s: f64,
    /// Phase margin, degrees: `180° + arg L` at `crossover_rad_s`, wrapped into (−180, 180].
    /// Its magnitude is the phase change at that frequency that would put the loop on −1.
    pub phase_margin_deg: f64,
    /// Gain margin, dB: `−20·log10|L|` at the crossing of the negative real axis where this
    /// is smallest in magnitude, i.e. the gain change that first puts a crossing on −1.
    /// Positive: the gain may grow by that much; negative: a crossing with `|L| > 1` (a
    /// conditionally stable loop may lose that much gain; a loop with only that crossing
    /// above the crossover is unstable).
    pub gain_margin_db: f64,
    /// Frequency of the crossing that sets `gain_margin_db`, rad/s.
    pub phase_crossover_rad_s: f64,
    /// Frequency of the largest loop gain in the resonance band
    /// [`RESONANCE_BAND_LOW`]·ωn … [`RESONANCE_BAND_HIGH`]·ωn of the plant analysed, rad/s.
    pub resonance_rad_s: f64,
    /// That largest loop gain, dB. Below −6 dB means the resonance is gain-stabilised with
    /// room for a ±30 % stiffness or inertia error.
    pub resonance_loop_gain_db: f64,
}

/// `p(jω)` where `d(s) = s·p(s)`, eq. (8).
pub(super) fn plant_p(plant: &PlantParams, w: f64) -> Cx {
    let PlantParams { jm, cm, jl, cl, k, c, .. } = *plant;
    let a3 = jm * jl;
    let a2 = cl * jm + c * jm + jl * cm + c * jl;
    let a1 = jm * k + cm * cl + cm * c + cl * c + jl * k;
    let a0 = cm * k + cl * k;
    let w2 = w * w;
    Cx::new(a0 - a2 * w2, w * (a1 - a3 * w2))
}

pub(super) fn plant_cx(plant: &PlantParams, w: f64) -> Cx {
    let num = Cx::new(plant.k, plant.c * w);
    let p = plant_p(plant, w);
    // d(jω) = jω·p(jω)
    let d = Cx::new(-w * p.im, w * p.re);
    num / d
}

/// Continuous (unwrapped) phase of eq. (7), rad. `p(s)` is a Hurwitz cubic for a damped
/// plant, so `arg p(jω)` rises monotonically from 0 to 270° (Mikhailov) and leaves the
/// upper half-plane only after its real part has turned negative: adding 2π whenever
/// `Im p < 0` unwraps it exactly, at any single frequency.
pub(super) fn plant_phase_rad(plant: &PlantParams, w: f64) -> f64 {
    let num = (plant.c * w).atan2(plant.k);
    let p = plant_p(plant, w);
    let mut arg_p = p.arg();
    if p.im < 0.0 {
        arg_p += 2.0 * PI;
    }
    num - 0.5 * PI - arg_p
}

/// `(re, im)` of the plant eq. (7), `θl/Tm = (c·s + k)/d(s)` with `d(s)` of eq. (8), at
/// `s = jω`, rad/(N·m). `w` in rad/s; at `w = 0` the free integrator makes it infinite.
pub fn plant_response(plant: &PlantParams, w: f64) -> (f64, f64) {
    pair(plant_cx(plant, w))
}

/// `(re, im)` of the discrete controller `C_d(e^{jωTs})`, N·m/rad, at `w` rad/s, computed
/// from the very coefficients [`LinearController`] runs (Ts = `design.period_s`).
pub fn controller_response(design: &ContactDesign, w: f64) -> (f64, f64) {
    pair(Sections::new(design).response(w))
}

/// `(re, im)` of the loop `L(jω) = C_d(e^{jωTs})·G(jω)·e^{−jωTs/2}`: discrete controller,
/// continuous plant eq. (7), and the half-sample delay by which the zero-order hold lags
/// (dimensionless).
pub fn loop_response(plant: &PlantParams, design: &ContactDesign, w: f64) -> (f64, f64) {
    pair(loop_cx(plant, design, w))
}

pub(super) fn loop_cx(plant: &PlantParams, design: &ContactDesign, w: f64) -> Cx {
    loop_cx_with(plant, &Sections::new(design), w)
}

pub(super) fn loop_cx_with(plant: &PlantParams, sections: &Sections, w: f64) -> Cx {
    sections.response(w) * plant_cx(plant, w) * Cx::cis(-0.5 * w * sections.ts)
}

/// Unwrapped loop phase, rad: plant phase + controller phase − ωTs/2.
pub(super) fn loop_phase_rad(plant: &PlantParams, design: &ContactDesign, w: f64) -> f64 {
    let s = Sections::new(design);
    plant_phase_rad(plant, w) + s.phase_rad(w) - 0.5 * w * s.ts
}

// ---------------------------------------------------------------------------------------
// Margins and Bode.
// ---------------------------------------------------------------------------------------

/// Wraps an angle in degrees into (−180, 180].
pub(super) fn wrap_deg(a: f64) -> f64 {
    let mut x = a % 360.0;
    if x > 180.0 {
        x -= 360.0;
    } else if x <= -180.0 {
        x += 360.0;
    }
    x
}

/// Bisection on a sign change of `f` between `a` and `b` (geometric midpoints, rad/s).
pub(super) fn bisect(mut a: f64, mut b: f64, f: impl Fn(f64) -> f64) -> f64 {
    let fa_pos = f(a) > 0.0;
    for _ in 0..80 {
        let m = (a * b).sqrt();
        if (f(m) > 0.0) == fa_pos {
            a = m;
        } else {
            b = m;
        }
    }
    (a * b).sqrt()
}

impl Margins {
    /// Nothing found: no crossover (NaN), infinite margins, no resonance peak (NaN).
    pub const NONE: Margins = Margins {
        crossover_rad_s: f64::NAN,
        phase_margin_deg: f64::INFINITY,
        gain_margin_db: f64::INFINITY,
        phase_crossover_rad_s: f64::NAN,
        resonance_rad_s: f64::NAN,
        resonance_loop_gain_db: f64::NAN,
    };
}

/// Stability margins of the loop `L = C_d(e^{jωTs})·G(jω)·e^{−jωTs/2}`
/// (see [`loop_response`]) for `plant`, which need not be the plant the controller was
/// designed for (robustness checks).
///
/// `L` is evaluated on [`MARGIN_GRID_POINTS`] log-spaced frequencies from
/// [`MARGIN_GRID_MIN_RAD_S`] to π/Ts; every sign change of `|L| − 1` (gain crossing) and of
/// `Im L` with `Re L < 0` (crossing of the negative real axis, i.e. phase −180° mod 360°) is
/// refined by bisection.
///
/// * phase margin: `180° + arg L` (wrapped into (−180°, 180°]) at the gain crossing where
///   it is smallest in magnitude, i.e. the crossing closest in phase to −1, and its
///   frequency. Normally there is one crossing, near ωc; a resonance poking above 0 dB adds
///   two more. There the sign is no stability verdict (a phase-stabilised resonance can
///   show −47° and be stable); the magnitude is the phase error that makes it marginal;
/// * gain margin: `−20·log10|L|` at the negative-real-axis crossing where it is smallest
///   in magnitude, and its frequency. Taking the smallest *magnitude* rather than the
///   smallest value matters for conditionally stable loops: with the default spec and both
///   inertias 30 % above nominal, the rigid-body pole (cm + cl)/(Jm + Jl) drops below ωi,
///   the phase dips under −180° below 1.3 rad/s where `|L|` ≈ +42 dB, and the smallest
///   value would be −42 dB (a 42 dB gain *reduction* tolerated) although the margin that
///   binds is the +15 dB gain increase at ≈ 110 rad/s;
/// * resonance: the peak of `|L|` in [`RESONANCE_BAND_LOW`]·ωn…[`RESONANCE_BAND_HIGH`]·ωn,
///   ωn of *this* plant, refined by golden-section search.
///
/// See [`Margins`] for the values used when a crossing does not exist.
pub fn margins(plant: &PlantParams, design: &ContactDesign) -> Margins {
    margins_with_delay(plant, design, 0)
}

/// [`margins`] of the loop with the drive's sensor delay: the readings `delay_ticks`
/// periods late put e^(−jω·d·Ts) into the loop, a phase lag that grows with frequency and
/// costs phase margin at the crossover and gain margin where the phase reaches −180°.
pub fn margins_with_delay(
    plant: &PlantParams,
    design: &ContactDesign,
    delay_ticks: u32,
) -> Margins {
    let sections = Sections::new(design);
    let nyquist = PI / design.period_s;
    let mut out = Margins::NONE;
    if !(nyquist.is_finite() && nyquist > MARGIN_GRID_MIN_RAD_S) {
        return out;
    }
    let lag = f64::from(delay_ticks) * design.period_s;
    let l = |w: f64| loop_cx_with(plant, &sections, w) * Cx::cis(-w * lag);
    let n = MARGIN_GRID_POINTS;
    let span = (nyquist / MARGIN_GRID_MIN_RAD_S).ln();
    let grid: Vec<(f64, Cx)> = (0..n)
        .map(|i| {
            let w = if i + 1 == n {
                nyquist
            } else {
                MARGIN_GRID_MIN_RAD_S * (span * i as f64 / (n - 1) as f64).exp()
            };
            (w, l(w))
        })
        .collect();

    for pair in grid.windows(2) {
        let [(wa, la), (wb, lb)] = [pair[0], pair[1]];
        // Gain crossing.
        if (la.norm() > 1.0) != (lb.norm() > 1.0) {
            let w = bisect(wa, wb, |w| l(w).norm().ln());
            let pm = wrap_deg(180.0 + l(w).arg().to_degrees());
            if pm.abs() < out.phase_margin_deg.abs() || out.crossover_rad_s.is_nan() {
                out.phase_margin_deg = pm;
                out.crossover_rad_s = w;
            }
        }
        // Crossing of the negative real axis.
        if (la.im > 0.0) != (lb.im > 0.0) && (la.re < 0.0 || lb.re < 0.0) {
            let w = bisect(wa, wb, |w| l(w).im);
            let lw = l(w);
            if lw.re < 0.0 {
                let gm = -20.0 * lw.norm().log10();
                if gm.abs() < out.gain_margin_db.abs() || out.phase_crossover_rad_s.is_nan() {
                    out.gain_margin_db = gm;
                    out.phase_crossover_rad_s = w;
                }
            }
        }
    }

    // Resonance band of this plant.
    let wn = contact_resonance_rad_s(plant);
    let lo = (RESONANCE_BAND_LOW * wn).max(MARGIN_GRID_MIN_RAD_S);
    let hi = (RESONANCE_BAND_HIGH * wn).min(nyquist);
    if lo < hi {
        let mut best: Option<(usize, f64)> = None;
        for (i, &(w, lw)) in grid.iter().enumerate() {
            if w >= lo && w <= hi && best.is_none_or(|(_, g)| lw.norm() > g) {
                best = Some((i, lw.norm()));
            }
        }
        // Golden-section refinement between the neighbours of the best grid point.
        let (mut a, mut b) = match best {
            Some((i, _)) => {
                (grid[i.saturating_sub(1)].0.max(lo), grid[(i + 1).min(n - 1)].0.min(hi))
            }
            None => (lo, hi),
        };
        let g = |w: f64| l(w).norm();
        let r = 0.5 * (5.0_f64.sqrt() - 1.0);
        let mut c = b - r * (b - a);
        let mut d = a + r * (b - a);
        for _ in 0..60 {
            if g(c) > g(d) {
                b = d;
            } else {
                a = c;
            }
            c = b - r * (b - a);
            d = a + r * (b - a);
        }
        let mut w = 0.5 * (a + b);
        let mut peak = g(w);
        if let Some((i, gi)) = best
            && gi > peak
        {
            w = grid[i].0;
            peak = gi;
        }
        out.resonance_rad_s = w;
        out.resonance_loop_gain_db = 20.0 * peak.log10();
    }
    out
}

/// One frequency of a Bode plot ([`bode`]). Magnitudes in dB, phases in degrees,
/// unwrapped (continuous in frequency, anchored at their low-frequency asymptotes).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct BodePoint {
    /// Frequency, rad/s.
    pub w_rad_s: f64,
    /// `20·log10|G(jω)|` of eq. (7), dB re 1 rad/(N·m).
    pub plant_db: f64,
    /// `arg G(jω)`, degrees (−90° at low frequency).
    pub plant_deg: f64,
    /// `20·log10|C_d(e^{jωTs})|`, dB re 1 N·m/rad.
    pub controller_db: f64,
    /// `arg C_d(e^{jωTs})`, degrees (−90° at low frequency: the PI integrator).
    pub controller_deg: f64,
    /// `20·log10|L|`, dB, L as in [`loop_response`].
    pub loop_db: f64,
    /// `arg L` = plant + controller − ωTs/2, degrees.
    pub loop_deg: f64,
}

/// Bode data of plant, discrete controller and loop at `points` log-spaced frequencies
/// from `w_min` to `w_max` rad/s (both included; one point = `w_min` only).
///
/// The phases are unwrapped exactly, frequency by frequency (per-section arguments and the
/// Hurwitz property of eq. (8)), so they are right however coarse the grid is. Returns an
/// empty vector when `points` is 0 or the range is not `0 < w_min ≤ w_max < ∞`.
pub fn bode(
    plant: &PlantParams,
    design: &ContactDesign,
    w_min: f64,
    w_max: f64,
    points: usize,
) -> Vec<BodePoint> {
    if points == 0 || !(w_min > 0.0 && w_min <= w_max && w_max.is_finite()) {
        return Vec::new();
    }
    let sections = Sections::new(design);
    let span = (w_max / w_min).ln();
    (0..points)
        .map(|i| {
            let w = if points == 1 {
                w_min
            } else if i + 1 == points {
                w_max
            } else {
                w_min * (span * i as f64 / (points - 1) as f64).exp()
            };
            let g = plant_cx(plant, w);
            let c = sections.response(w);
            let l = c * g * Cx::cis(-0.5 * w * sections.ts);
            let plant_deg = plant_phase_rad(plant, w).to_degrees();
            let controller_deg = sections.phase_rad(w).to_degrees();
            BodePoint {
                w_rad_s: w,
                plant_db: 20.0 * g.norm().log10(),
                plant_deg,
                controller_db: 20.0 * c.norm().log10(),
                controller_deg,
                loop_db: 20.0 * l.norm().log10(),
                loop_deg: plant_deg + controller_deg - (0.5 * w * sections.ts).to_degrees(),
            }
        })
        .collect()
}
