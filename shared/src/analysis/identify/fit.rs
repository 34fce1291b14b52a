//! The fit: eq. (1) with the dead zone (2) and Coulomb friction as a linear regression on
//! the encoder readings and the applied torques (docs/architecture.md §10).
//!
//! Over two control periods around tick i, the second difference of an angle under a torque
//! held per period is exactly the triangle-weighted mean of the acceleration:
//! (θ[i+1] − 2θ[i] + θ[i−1])/Ts² = ∫ (1 − |s|) θ̈(t_i + s·Ts) ds, and the triangle mean of
//! the zero-order-held motor torque is (u[i−1] + u[i])/2, exactly. The smooth torques (the
//! shaft spring, viscous friction) are taken at the tick with Numerov's (1, 10, 1)/12
//! weights, which match the triangle mean to O((ωTs)⁴): 4e-4 at the 82 Hz resonance of the
//! stiffest drive we test. Per tick that gives two equations, linear in the parameters once
//! the contact side s ∈ {−1, 0, +1} of each tick is known:
//!
//! - motor: Jm·Am + cm·Vm + fcm·sgn(Vm) + k·[s≠0]·θd + c·[s≠0]·θ̇d − (k·a)·s − (k·o)·[s≠0] = ū
//! - both bodies: Jm·Am + cm·Vm + fcm·sgn(Vm) + Jl·Al + cl·Vl + fcl·sgn(Vl) = ū
//!
//! (the second is the sum of the motor's and the load's equations, where the shaft torque
//! cancels: it holds in every mode and, unlike the load's alone, is not solved by zero)
//! with θd = θm − θl read through the encoders' offset o (the reading of θd where the gap is
//! centred). The unknowns (Jm, cm, fcm, Jl, cl, fcl, k, c, k·a, k·o) come out of one least-
//! squares solve; a and o are the last two divided by k. The sides are taken from the
//! current a and o and the solve repeated until they no longer change. The sensor delay is
//! the shift of the readings against the torques that fits best.
//!
//! A second difference of quantised, noisy readings is mostly noise at high frequencies;
//! noise in a regressor biases its coefficient towards zero. Every column of both equations
//! is therefore passed through the same low-pass FIR filter, which keeps each equation exact
//! (it is linear) and leaves a tiny fraction of the noise. A tick enters an equation only
//! where its filter window holds no edge crossing, no tick within the noise of an edge, and
//! no body slower than its speed noise (where dry friction is anywhere in ±fc).
//!
//! The intervals are a delete-one-block jackknife over 20 stretches of the record, which
//! sees the noise, its correlation after the filter and what the model leaves out where it
//! differs between stretches, widened in quadrature by a floor for the bias common to all
//! of them (0.5 %, 0.1 % of a for the gap).

use nalgebra::{DMatrix, DVector};

/// The parameters of the regression, in column order.
const PARAMS: usize = 10;
/// Column indices.
const JM: usize = 0;
const CM: usize = 1;
const FCM: usize = 2;
const JL: usize = 3;
const CL: usize = 4;
const FCL: usize = 5;
const K: usize = 6;
const C: usize = 7;
const KA: usize = 8;
const KO: usize = 9;

/// Half-width of the low-pass filter, taps (13 in all: its window costs 15 ticks around
/// every edge crossing, which a bouncing contact has many of).
const FILTER_HALF: usize = 6;
/// Its cut-off, cycles per tick. The noise of a second difference grows as f⁴, so the
/// band above the dynamics is where it lives: at 80 Hz (1 kHz) the filter keeps 87 % of a
/// 41 Hz resonance and 56 % of the 82 Hz one of the stiffest drive we test (the same
/// gain on every column, so the equations stay exact), and 11 % at 150 Hz. Against the
/// 150 Hz / 17 taps first used it halved the damping's spread over noise draws (worst of
/// 36 runs 38 % → 18 %) and tightened every other estimate; the shorter window costs
/// fewer rows at the edges.
const FILTER_CUTOFF: f64 = 0.08;
/// Stretches of the record for the jackknife.
const BLOCKS: usize = 20;
/// Student's t at 97.5 % with BLOCKS − 1 degrees of freedom.
const T_975: f64 = 2.093;
/// The bias the jackknife cannot see, relative, added in quadrature to its interval: the
/// discretisation (O((ωTs)⁴)), the noise level's estimate in the compensation and, on the
/// wall clock, a command that reaches the drive inside its period leave errors common to
/// every block; 0.5 % covers what simulated drives showed (inertias 0.1–0.6 %).
const MODEL_FLOOR: f64 = 0.005;
/// The same for the half gap and the offset, relative to the half gap.
const MODEL_FLOOR_GAP: f64 = 0.001;
/// Iterations of the contact sides.
const SIDE_ITERATIONS: usize = 12;

/// What the fit reads: one row per tick.
#[derive(Debug, Clone, Default)]
pub struct Record {
    /// Ts, s.
    pub period_s: f64,
    /// u[k]: the motor torque applied over [t_k, t_{k+1}), N·m.
    pub torque: Vec<f64>,
    /// The motor encoder's reading of sample k (the angle of tick k − d), rad.
    pub theta_m: Vec<f64>,
    /// The load encoder's reading of sample k, rad.
    pub theta_l: Vec<f64>,
}

/// Why a record cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Too short to fit anything.
    #[error("{0} ticks is too short: identification needs at least {MIN_TICKS}")]
    TooShort(usize),
    /// The columns do not have the same length.
    #[error("the record's columns differ in length: {0}")]
    Ragged(String),
    /// A value is not finite.
    #[error("{column} at tick {tick} is {value}: not a finite number")]
    NotFinite {
        /// Column name.
        column: &'static str,
        /// Tick.
        tick: usize,
        /// The value.
        value: f64,
    },
    /// The period is not a number in (0, 1] s.
    #[error("the period {0} s is invalid")]
    Period(f64),
    /// Neither body moved.
    #[error("the encoders did not move: the record holds no motion to fit")]
    NoMotion,
}

/// The fewest ticks a fit needs.
pub const MIN_TICKS: usize = 500;
/// The largest sensor delay searched, ticks.
pub const MAX_DELAY_TICKS: usize = 10;

/// One estimate with its 95 % interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The value.
    pub value: f64,
    /// The lower end of the 95 % interval.
    pub low: f64,
    /// The upper end.
    pub high: f64,
    /// Whether the record determines it (see [`Fit::undetermined`] for why not).
    pub determined: bool,
}

impl Estimate {
    fn exact(value: f64) -> Self {
        Self { value, low: value, high: value, determined: true }
    }

    /// Half the interval's width relative to the value.
    pub fn relative_half_width(&self) -> f64 {
        (self.high - self.low) / 2.0 / self.value.abs().max(f64::MIN_POSITIVE)
    }

    /// Whether `truth` lies inside the interval.
    pub fn covers(&self, truth: f64) -> bool {
        self.low <= truth && truth <= self.high
    }
}

/// The identified drive.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// Jm, kg·m².
    pub inertia_motor: Estimate,
    /// cm, N·m·s/rad.
    pub friction_motor: Estimate,
    /// Motor-side Coulomb friction, N·m.
    pub coulomb_motor: Estimate,
    /// Jl, kg·m².
    pub inertia_load: Estimate,
    /// cl, N·m·s/rad.
    pub friction_load: Estimate,
    /// Load-side Coulomb friction, N·m.
    pub coulomb_load: Estimate,
    /// k, N·m/rad.
    pub stiffness: Estimate,
    /// c, N·m·s/rad.
    pub damping: Estimate,
    /// Half gap a, rad.
    pub backlash: Estimate,
    /// The reading of θd = θm − θl at the centre of the gap, rad.
    pub encoder_offset: Estimate,
    /// Sensor delay d, ticks: the readings of sample k are the angles of tick k − d.
    pub delay_ticks: u32,
    /// Whether the next-best delay fits clearly worse (residual ≥ 1.2× the best's).
    pub delay_decisive: bool,
    /// Mean squared residual per delay 0..=MAX_DELAY_TICKS, N·m².
    pub delay_residuals: Vec<f64>,
    /// Counts per revolution of the encoders, when the readings lie on a lattice.
    pub counts_per_rev: Option<u64>,
    /// RMS noise of one reading, quantisation included, rad.
    pub noise_rad: f64,
    /// Ticks that entered the motor and load equations.
    pub rows: (usize, usize),
    /// RMS residual of the motor and load equations, N·m.
    pub residual_rms: (f64, f64),
    /// Per parameter the record does not determine, its configuration key and why.
    pub undetermined: Vec<(&'static str, String)>,
}

/// The sides of the contact per tick, from θd, a and o: +1 past the positive flank, −1
/// past the negative one, 0 in the gap, and `None` within `margin` of a flank (the noise
/// cannot tell).
fn sides(theta_d: &[f64], a: f64, o: f64, margin: f64) -> Vec<Option<i8>> {
    theta_d
        .iter()
        .map(|&x| {
            let r = x - o;
            if (r.abs() - a).abs() <= margin {
                None
            } else if r > a {
                Some(1)
            } else if r < -a {
                Some(-1)
            } else {
                Some(0)
            }
        })
        .collect()
}

/// The low-pass FIR: a Hann-windowed sinc with unit gain at DC.
fn filter_taps() -> Vec<f64> {
    let m = FILTER_HALF as f64;
    let mut h: Vec<f64> = (0..=2 * FILTER_HALF)
        .map(|j| {
            let x = j as f64 - m;
            let sinc = if x == 0.0 {
                2.0 * FILTER_CUTOFF
            } else {
                (2.0 * std::f64::consts::PI * FILTER_CUTOFF * x).sin() / (std::f64::consts::PI * x)
            };
            let w = 0.5 + 0.5 * (std::f64::consts::PI * x / (m + 1.0)).cos();
            sinc * w
        })
        .collect();
    let sum: f64 = h.iter().sum();
    h.iter_mut().for_each(|v| *v /= sum);
    h
}

/// The regressors of both equations for one delay and one set of sides, filtered, with the
/// ticks each equation may use.
struct Columns {
    /// Per equation (motor, load): the filtered rows.
    rows: [Vec<Row>; 2],
}

/// One filtered equation at one tick.
struct Row {
    /// The regressors.
    x: [f64; PARAMS],
    /// The target.
    y: f64,
    /// The tick.
    i: usize,
    /// Whether the teeth are in contact over its window.
    contact: bool,
}

/// Angles aligned to the torques for delay `d`: θ[i] = reading[i + d].
struct Aligned<'a> {
    u: &'a [f64],
    m: &'a [f64],
    l: &'a [f64],
}

impl<'a> Aligned<'a> {
    fn new(rec: &'a Record, d: usize) -> Self {
        let n = rec.torque.len() - d;
        Self { u: &rec.torque[..n], m: &rec.theta_m[d..], l: &rec.theta_l[d..] }
    }

    fn len(&self) -> usize {
        self.u.len()
    }
}

/// Builds the filtered rows. `vmin`: the speed below which a body's dry friction is unknown.
fn columns(al: &Aligned, side: &[Option<i8>], ts: f64, vmin: f64) -> Columns {
    let n = al.len();
    let ts2 = ts * ts;
    // Raw rows and whether each equation holds at them.
    let mut raw_m = vec![[0.0; PARAMS + 1]; n];
    let mut raw_l = vec![[0.0; PARAMS + 1]; n];
    let mut ok_m = vec![false; n];
    let mut ok_l = vec![false; n];
    let mut in_contact = vec![false; n];
    for i in 1..n.saturating_sub(1) {
        let (Some(s0), Some(s1), Some(s2)) = (side[i - 1], side[i], side[i + 1]) else {
            continue;
        };
        if s0 != s1 || s1 != s2 {
            continue;
        }
        let s = f64::from(s1);
        let c = if s1 != 0 { 1.0 } else { 0.0 };
        let am = (al.m[i + 1] - 2.0 * al.m[i] + al.m[i - 1]) / ts2;
        let vm = (al.m[i + 1] - al.m[i - 1]) / (2.0 * ts);
        let a_l = (al.l[i + 1] - 2.0 * al.l[i] + al.l[i - 1]) / ts2;
        let vl = (al.l[i + 1] - al.l[i - 1]) / (2.0 * ts);
        let d = |j: usize| al.m[j] - al.l[j];
        // eq. (2): Ts = k (θd − o − a·s) + c θ̇d in contact, Numerov-weighted.
        let spring = c * (d(i - 1) + 10.0 * d(i) + d(i + 1)) / 12.0;
        let rate = c * (d(i + 1) - d(i - 1)) / (2.0 * ts);
        let u = (al.u[i - 1] + al.u[i]) / 2.0;
        raw_m[i] = [am, vm, vm.signum(), 0.0, 0.0, 0.0, spring, rate, -s, -c, u];
        raw_l[i] = [am, vm, vm.signum(), a_l, vl, vl.signum(), 0.0, 0.0, 0.0, 0.0, u];
        in_contact[i] = s1 != 0;
        ok_m[i] = vm.abs() > vmin;
        ok_l[i] = ok_m[i] && vl.abs() > vmin;
    }
    let h = filter_taps();
    let w = FILTER_HALF;
    let filt = |raw: &[[f64; PARAMS + 1]], ok: &[bool]| {
        let mut out = Vec::new();
        // `bad` counts the unusable ticks in the window.
        let mut bad = ok.iter().take(2 * w + 1).filter(|o| !**o).count();
        for i in w..n.saturating_sub(w) {
            if i > w {
                bad += usize::from(!ok[i + w]);
                bad -= usize::from(!ok[i - w - 1]);
            }
            if bad > 0 {
                continue;
            }
            let mut acc = [0.0; PARAMS + 1];
            for (j, hj) in h.iter().enumerate() {
                let r = &raw[i + j - w];
                for (a, v) in acc.iter_mut().zip(r) {
                    *a += hj * v;
                }
            }
            let mut x = [0.0; PARAMS];
            x.copy_from_slice(&acc[..PARAMS]);
            out.push(Row { x, y: acc[PARAMS], i, contact: in_contact[i] });
        }
        out
    };
    Columns { rows: [filt(&raw_m, &ok_m), filt(&raw_l, &ok_l)] }
}

/// Normal equations per block.
struct Normal {
    blocks: Vec<(DMatrix<f64>, DVector<f64>)>,
    rows: (usize, usize),
}

/// The noise each column of equation `eq` carries in a row, per unit reading noise: the
/// coefficients on the motor's and the load's reading noise over the row's window (the
/// filter convolved with each column's stencil). Dry-friction signs, sides and torques
/// carry none.
fn noise_gains(eq: usize, contact: bool, ts: f64) -> [[Vec<f64>; 2]; PARAMS] {
    let h = filter_taps();
    let conv = |stencil: [f64; 3]| -> Vec<f64> {
        let mut g = vec![0.0; h.len() + 2];
        for (j, hj) in h.iter().enumerate() {
            for (q, sq) in stencil.iter().enumerate() {
                g[j + q] += hj * sq;
            }
        }
        g
    };
    let zero = || vec![0.0; h.len() + 2];
    let neg = |v: Vec<f64>| v.into_iter().map(|x| -x).collect::<Vec<f64>>();
    let acc = conv([1.0 / (ts * ts), -2.0 / (ts * ts), 1.0 / (ts * ts)]);
    let vel = conv([-1.0 / (2.0 * ts), 0.0, 1.0 / (2.0 * ts)]);
    let numerov = conv([1.0 / 12.0, 10.0 / 12.0, 1.0 / 12.0]);
    let mut g: [[Vec<f64>; 2]; PARAMS] = std::array::from_fn(|_| [zero(), zero()]);
    // Both equations carry the motor's acceleration and speed; the sum the load's too.
    g[JM][0] = acc.clone();
    g[CM][0] = vel.clone();
    if eq == 1 {
        g[JL][1] = acc;
        g[CL][1] = vel;
    } else if contact {
        // The spring and its rate on θd = θm − θl: the motor's noise enters with +, the
        // load's with −.
        g[K] = [numerov.clone(), neg(numerov)];
        g[C] = [vel.clone(), neg(vel)];
    }
    g
}

/// The noise covariance of a row's columns, σ² G Gᵀ.
fn noise_covariance(eq: usize, contact: bool, ts: f64, sigma: f64) -> DMatrix<f64> {
    let g = noise_gains(eq, contact, ts);
    DMatrix::from_fn(PARAMS, PARAMS, |r, c| {
        let dot = |x: &Vec<f64>, y: &Vec<f64>| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
        sigma * sigma * (dot(&g[r][0], &g[c][0]) + dot(&g[r][1], &g[c][1]))
    })
}

/// The normal equations of the weighted rows per block, with the reading noise's share of
/// ΦᵀΦ taken out (bias-compensated least squares): noise in a regressor would otherwise
/// pull its coefficient towards zero, by (noise / signal)² — 10–30 % for the load's
/// inertia, whose acceleration is small beside the noise of a second difference.
fn normal(cols: &Columns, n: usize, weights: [f64; 2], noise: (f64, f64)) -> Normal {
    let (ts, sigma) = noise;
    let mut blocks = vec![(DMatrix::zeros(PARAMS, PARAMS), DVector::zeros(PARAMS)); BLOCKS];
    for (eq, rows) in cols.rows.iter().enumerate() {
        let w2 = weights[eq] * weights[eq];
        let mut counts = vec![[0usize; 2]; BLOCKS];
        for row in rows {
            let b = (row.i * BLOCKS / n.max(1)).min(BLOCKS - 1);
            counts[b][usize::from(row.contact)] += 1;
            let (ata, atb) = &mut blocks[b];
            let x = &row.x;
            for r in 0..PARAMS {
                if x[r] == 0.0 {
                    continue;
                }
                atb[r] += w2 * x[r] * row.y;
                for c in 0..PARAMS {
                    ata[(r, c)] += w2 * x[r] * x[c];
                }
            }
        }
        if sigma > 0.0 {
            let cov = [false, true].map(|c| noise_covariance(eq, c, ts, sigma));
            for (b, cnt) in counts.iter().enumerate() {
                for (c, m) in cov.iter().enumerate() {
                    blocks[b].0 -= m * (w2 * cnt[c] as f64);
                }
            }
        }
    }
    Normal { blocks, rows: (cols.rows[0].len(), cols.rows[1].len()) }
}

/// Solves the scaled normal equations by SVD, dropping directions the data does not
/// determine (singular values below 1e-9 of the largest); the parameters and the mask of
/// columns that had any excitation.
fn solve(ata: &DMatrix<f64>, atb: &DVector<f64>) -> DVector<f64> {
    let scale: Vec<f64> =
        (0..PARAMS).map(|j| if ata[(j, j)] > 0.0 { ata[(j, j)].sqrt() } else { 1.0 }).collect();
    let mut a = ata.clone();
    let mut b = atb.clone();
    for r in 0..PARAMS {
        b[r] /= scale[r];
        for c in 0..PARAMS {
            a[(r, c)] /= scale[r] * scale[c];
        }
    }
    // nalgebra's SVD does not return on non-finite input.
    if a.iter().chain(b.iter()).any(|v| !v.is_finite()) {
        return DVector::from_element(PARAMS, f64::NAN);
    }
    let svd = a.svd(true, true);
    let tol = svd.singular_values.max() * 1e-9;
    let x = svd.solve(&b, tol).unwrap_or_else(|_| DVector::zeros(PARAMS));
    DVector::from_iterator(PARAMS, (0..PARAMS).map(|j| x[j] / scale[j]))
}

fn total(nrm: &Normal, skip: Option<usize>) -> (DMatrix<f64>, DVector<f64>) {
    let mut ata = DMatrix::zeros(PARAMS, PARAMS);
    let mut atb = DVector::zeros(PARAMS);
    for (b, (m, v)) in nrm.blocks.iter().enumerate() {
        if Some(b) != skip {
            ata += m;
            atb += v;
        }
    }
    (ata, atb)
}

/// Mean squared residual of each equation at `p`.
fn residuals(cols: &Columns, p: &DVector<f64>) -> [f64; 2] {
    let mut out = [0.0; 2];
    for (eq, rows) in cols.rows.iter().enumerate() {
        let mut sum = 0.0;
        for row in rows {
            let pred: f64 = row.x.iter().zip(p.iter()).map(|(a, b)| a * b).sum();
            sum += (pred - row.y) * (pred - row.y);
        }
        out[eq] = if rows.is_empty() { 0.0 } else { sum / rows.len() as f64 };
    }
    out
}

/// The reading noise: the fourth difference of a smooth angle is negligible, that of white
/// noise has 70 times its variance. A torque that changes every tick gives the angle a
/// fourth difference of its own (Ts²·Δ²u/J, as large as the noise), so the estimate is
/// taken over the stretches of 200 ticks where the torque is smoothest (the rests, the
/// quiet segments of the excitation, a loop's slow motion): the mean square there, less
/// the odd impact at an edge. (The median, scaled as for a normal variable, read 5 % high:
/// the fourth difference of quantised readings is not normal.)
fn reading_noise(theta: &[f64], torque: &[f64]) -> f64 {
    const SPAN: usize = 200;
    let n = theta.len().min(torque.len());
    if n < 5 {
        return 0.0;
    }
    let d4 = |i: usize| {
        let w = &theta[i..i + 5];
        w[0] - 4.0 * w[1] + 6.0 * w[2] - 4.0 * w[3] + w[4]
    };
    let d2u = |i: usize| torque[i] - 2.0 * torque[i + 1] + torque[i + 2];
    let spans: Vec<(f64, usize)> = (0..(n - 4) / SPAN.min(n - 4))
        .map(|s| {
            let r = s * SPAN..(s + 1) * SPAN;
            let rough = r.clone().map(|i| d2u(i).abs()).fold(0.0, f64::max);
            (rough, s)
        })
        .collect();
    let smoothest = spans.iter().map(|x| x.0).fold(f64::INFINITY, f64::min);
    let mut sq: Vec<f64> = spans
        .iter()
        .filter(|(rough, _)| {
            *rough <= 0.01 * spans.iter().map(|x| x.0).fold(0.0, f64::max) || *rough <= smoothest
        })
        .flat_map(|(_, s)| (s * SPAN..(s + 1) * SPAN).map(|i| d4(i) * d4(i)))
        .collect();
    if sq.is_empty() {
        return 0.0;
    }
    sq.sort_by(f64::total_cmp);
    // The mean, without the impacts (beyond 20 times the median square, 4.4 σ).
    let cut = 20.0 * sq[sq.len() / 2];
    let kept: Vec<f64> = sq.into_iter().filter(|x| *x <= cut).collect();
    (kept.iter().sum::<f64>() / kept.len() as f64 / 70.0).sqrt()
}

/// The encoder's count, when every reading is a whole number of one step: the smallest
/// difference between distinct readings, checked against all of them.
fn resolution(readings: &[&[f64]]) -> Option<u64> {
    let mut v: Vec<f64> = readings.iter().flat_map(|r| r.iter().copied()).collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    let step = v.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).fold(f64::INFINITY, f64::min);
    if !step.is_finite() || v.len() < 10 {
        return None;
    }
    let counts = (2.0 * std::f64::consts::PI / step).round();
    if !(1.0..=1e12).contains(&counts) {
        return None;
    }
    let q = 2.0 * std::f64::consts::PI / counts;
    let on_lattice = v.iter().all(|x| {
        let n = x / q;
        (n - n.round()).abs() < 1e-6
    });
    on_lattice.then_some(counts as u64)
}

/// Three significant digits.
fn sig3(v: f64) -> String {
    let text = format!("{v:.2e}");
    text.parse::<f64>().map_or(text, |x| format!("{x}"))
}

/// The state of one fit at a delay and its sides.
struct Solved {
    cols: Columns,
    mse: [f64; 2],
    weights: [f64; 2],
}

/// Each equation weighted by the inverse of its residual's RMS.
fn equation_weights(mse: [f64; 2]) -> [f64; 2] {
    mse.map(|m| if m.is_finite() && m > 0.0 { 1.0 / m.sqrt() } else { 1.0 })
}

/// Solves at delay `d` from a first guess of a and o, iterating the sides.
fn solve_at(
    rec: &Record,
    d: usize,
    guess: (f64, f64),
    margin: f64,
    vmin: f64,
    noise: f64,
) -> Solved {
    let al = Aligned::new(rec, d);
    let theta_d = d_of(&al);
    let (mut a, mut o) = guess;
    let mut weights = [1.0, 1.0];
    let mut last_sides: Option<Vec<Option<i8>>> = None;
    let mut out = None;
    for _ in 0..SIDE_ITERATIONS {
        let sd = sides(&theta_d, a, o, margin);
        let cols = columns(&al, &sd, rec.period_s, vmin);
        let nrm = normal(&cols, al.len(), weights, (rec.period_s, noise));
        let (ata, atb) = total(&nrm, None);
        let p = solve(&ata, &atb);
        let mse = residuals(&cols, &p);
        weights = equation_weights(mse);
        let same = last_sides.as_ref() == Some(&sd);
        if p[K] > 0.0 {
            let (na, no) = (p[KA] / p[K], p[KO] / p[K]);
            if na.is_finite() && na > 0.0 && no.is_finite() {
                a = na;
                o = no;
            }
        }
        out = Some(Solved { cols, mse, weights });
        if same {
            break;
        }
        last_sides = Some(sd);
    }
    out.unwrap_or_else(|| unreachable!("SIDE_ITERATIONS > 0"))
}

/// A first guess of a and o: the spread of θd bounds the gap from above (the teeth touch
/// at its ends, pressed in by up to τ/k), so the half gap is searched below half the spread
/// for the one whose sides fit best, o at the spread's middle.
fn guess_gap(rec: &Record, margin: f64, vmin: f64, noise: f64) -> (f64, f64) {
    let mut d: Vec<f64> = rec.theta_m.iter().zip(&rec.theta_l).map(|(m, l)| m - l).collect();
    d.sort_by(f64::total_cmp);
    let at = |p: f64| d[((d.len() - 1) as f64 * p).round() as usize];
    let (lo, hi) = (at(0.01), at(0.99));
    let (half, mid) = ((hi - lo) / 2.0, (hi + lo) / 2.0);
    let al = Aligned::new(rec, 0);
    let score = |a: f64| {
        let sd = sides(&d_of(&al), a, mid, margin);
        let cols = columns(&al, &sd, rec.period_s, vmin);
        let nrm = normal(&cols, al.len(), [1.0, 1.0], (rec.period_s, noise));
        let (ata, atb) = total(&nrm, None);
        let p = solve(&ata, &atb);
        let mse = residuals(&cols, &p);
        // Rows that a wrong side throws out must not make it look better: the mean over
        // the ticks of the record, a discarded row counting as the worst seen.
        let worst = mse[0].max(mse[1]);
        let used = cols.rows[0].len() + cols.rows[1].len();
        (mse[0] * cols.rows[0].len() as f64
            + mse[1] * cols.rows[1].len() as f64
            + worst * (2 * al.len() - used) as f64)
            / (2 * al.len()) as f64
    };
    let best = (1..=40)
        .map(|i| half * (0.2 + 0.8 * f64::from(i) / 40.0))
        .map(|a| (a, score(a)))
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map_or(half, |(a, _)| a);
    (best, mid)
}

fn d_of(al: &Aligned) -> Vec<f64> {
    al.m.iter().zip(al.l).map(|(m, l)| m - l).collect()
}

fn check(rec: &Record) -> Result<(), FitError> {
    let n = rec.torque.len();
    if rec.theta_m.len() != n || rec.theta_l.len() != n {
        return Err(FitError::Ragged(format!(
            "{n} torques, {} motor and {} load readings",
            rec.theta_m.len(),
            rec.theta_l.len()
        )));
    }
    if n < MIN_TICKS {
        return Err(FitError::TooShort(n));
    }
    if !(rec.period_s.is_finite() && rec.period_s > 0.0 && rec.period_s <= 1.0) {
        return Err(FitError::Period(rec.period_s));
    }
    for (column, v) in
        [("torque", &rec.torque), ("theta_m", &rec.theta_m), ("theta_l", &rec.theta_l)]
    {
        if let Some((tick, value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(FitError::NotFinite { column, tick, value: *value });
        }
    }
    let moved = |v: &[f64]| v.iter().any(|x| (x - v[0]).abs() > 1e-9);
    if !moved(&rec.theta_m) && !moved(&rec.theta_l) {
        return Err(FitError::NoMotion);
    }
    Ok(())
}

/// Fits the drive to `rec`.
pub fn fit(rec: &Record) -> Result<Fit, FitError> {
    check(rec)?;
    let noise =
        reading_noise(&rec.theta_m, &rec.torque).max(reading_noise(&rec.theta_l, &rec.torque));
    let noise_d = noise * std::f64::consts::SQRT_2;
    let margin = 3.0 * noise_d;
    // The speed noise of a central difference, σ·√2 / (2 Ts), six times.
    let vmin = (6.0 * noise_d / (2.0 * rec.period_s)).max(1e-3);
    let guess = guess_gap(rec, margin, vmin, noise);
    let max_d = MAX_DELAY_TICKS.min(rec.torque.len() - MIN_TICKS);
    let mut by_delay: Vec<(usize, Solved)> = Vec::new();
    let mut delay_residuals = Vec::new();
    for d in 0..=max_d {
        let s = solve_at(rec, d, guess, margin, vmin, noise);
        // The weighted residual per row of both equations together.
        let score = s.mse[0] + s.mse[1];
        delay_residuals.push(score);
        by_delay.push((d, s));
    }
    let best =
        delay_residuals.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1)).map_or(0, |(d, _)| d);
    let second = delay_residuals
        .iter()
        .enumerate()
        .filter(|(d, _)| *d != best)
        .map(|(_, r)| *r)
        .fold(f64::INFINITY, f64::min);
    let delay_decisive = second >= 1.2 * delay_residuals[best];
    let (_, solved) = by_delay.swap_remove(best);
    let n = rec.torque.len() - best;
    Ok(finish(rec, solved, n, best, delay_decisive, delay_residuals, noise))
}

/// The estimates, their jackknife intervals and what the record leaves open.
fn finish(
    rec: &Record,
    solved: Solved,
    n: usize,
    delay: usize,
    delay_decisive: bool,
    delay_residuals: Vec<f64>,
    noise: f64,
) -> Fit {
    let nrm = normal(&solved.cols, n, solved.weights, (rec.period_s, noise));
    let (ata, atb) = total(&nrm, None);
    let p = solve(&ata, &atb);
    let derived = |p: &DVector<f64>| -> [f64; PARAMS] {
        let mut v = [0.0; PARAMS];
        v.copy_from_slice(p.as_slice());
        // a and o in place of k·a and k·o.
        v[KA] = p[KA] / p[K];
        v[KO] = p[KO] / p[K];
        v
    };
    let full = derived(&p);
    let reps: Vec<[f64; PARAMS]> = (0..BLOCKS)
        .filter(|b| nrm.blocks[*b].0.diagonal().iter().any(|x| *x > 0.0))
        .map(|b| {
            let (m, v) = total(&nrm, Some(b));
            derived(&solve(&m, &v))
        })
        .collect();
    let g = reps.len() as f64;
    let mut est = [Estimate::exact(0.0); PARAMS];
    let mut undetermined = Vec::new();
    for j in 0..PARAMS {
        let mean = reps.iter().map(|r| r[j]).sum::<f64>() / g;
        let var = reps.iter().map(|r| (r[j] - mean).powi(2)).sum::<f64>() * (g - 1.0) / g;
        let value = full[j];
        // What the blocks cannot see, because every block has it: the fit's own bias.
        let floor = match j {
            KA => MODEL_FLOOR_GAP * value.abs(),
            KO => MODEL_FLOOR_GAP * full[KA].abs(),
            _ => MODEL_FLOOR * value.abs(),
        };
        let half = (T_975 * T_975 * var + floor * floor).sqrt();
        let excited = ata[(j, j)] > 0.0;
        let determined = excited && value.is_finite() && half.is_finite();
        est[j] = Estimate { value, low: value - half, high: value + half, determined };
    }
    let names = [
        "inertia_motor_kgm2",
        "friction_motor_nms_per_rad",
        "coulomb_motor_nm",
        "inertia_load_kgm2",
        "friction_load_nms_per_rad",
        "coulomb_load_nm",
        "stiffness_nm_per_rad",
        "damping_nms_per_rad",
        "backlash_rad",
        "encoder_offset_rad",
    ];
    for (j, e) in est.iter_mut().enumerate() {
        // A parameter the data leaves open: never excited, or known to no better than ±50 %
        // (frictions and offsets may be near zero: judged against the interval's reach).
        // Frictions and damping may truly be near zero: they are open when the interval is
        // wider than the value itself and than a twentieth of a unit (N·m, N·m·s/rad).
        let near_zero = matches!(j, CM | FCM | CL | FCL | C);
        let half = (e.high - e.low) / 2.0;
        if !e.determined {
            undetermined.push((names[j], "the record never excites it".to_string()));
        } else if near_zero && half > e.value.abs().max(0.05) {
            e.determined = false;
            undetermined.push((names[j], format!("known only to ±{}", sig3(half))));
        } else if !near_zero && j != KO && e.relative_half_width() > 0.5 {
            e.determined = false;
            undetermined.push((
                names[j],
                format!("known only to ±{:.0} %", 100.0 * e.relative_half_width()),
            ));
        }
    }
    let counts_per_rev = resolution(&[&rec.theta_m, &rec.theta_l]);
    let mse = residuals(&solved.cols, &p);
    Fit {
        inertia_motor: est[JM],
        friction_motor: est[CM],
        coulomb_motor: est[FCM],
        inertia_load: est[JL],
        friction_load: est[CL],
        coulomb_load: est[FCL],
        stiffness: est[K],
        damping: est[C],
        backlash: est[KA],
        encoder_offset: est[KO],
        delay_ticks: delay as u32,
        delay_decisive,
        delay_residuals,
        counts_per_rev,
        noise_rad: noise,
        rows: nrm.rows,
        residual_rms: (mse[0].sqrt(), mse[1].sqrt()),
        undetermined,
    }
}
