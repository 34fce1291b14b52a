//! The drive's state at the present tick when its encoders report late.
//!
//! A servo drive on a field bus reports at tick k the angles of tick k − d (d = 2–4 in
//! cyclic synchronous torque mode). What happened in between is not unknown: the torques
//! applied over those d periods are exactly the ones the plant reported with its samples
//! (`applied_torque`). The predictor steps the controllers' model of the drive (eq. (1)
//! with the `[model]` parameters) from the late reading over those d torques: the state
//! at the sampling instant of this tick, what the laws would read from a drive without
//! delay (a Smith predictor).
//!
//! Each period is stepped in the mode the supervisor was in for it, never by where the
//! gap estimate puts the flanks — a prediction that placed an unlearnt flank would put
//! the load in motion where it coasts, or stop the motor at a flank that is not there:
//!
//! - in contact the two bodies move as one, eqs. (4)/(5) with a rigid shaft: the common
//!   speed follows (Tm − (cm + cl)·ω)/(Jm + Jl), the twist is held (the shaft's 41 Hz
//!   ringing over a few ms is the contact design's business, as without delay);
//! - in backlash mode the teeth are apart, eq. (3): the motor follows (Tm − cm·ωm)/Jm and
//!   the load coasts, −cl·ωl/Jl. The ticks between a landing and its detection are
//!   stepped in flight: at the creep speed they carry the motor a few µrad past the flank.
//!
//! Each step is exact for a held torque (the first-order flow of a viscous body).
//!
//! The state at the reading. With ideal encoders it is the reading itself, its speeds
//! the backward differences (the mean speeds of the period that ends at the reading) plus
//! half a period of the acceleration of that period's mode and torque (the landing
//! profile's own lag correction, `control::landing`, for both bodies), so the predicted
//! speeds are instantaneous and carry no lag. With quantised or noisy encoders (the
//! model's `encoder_counts_per_rev`, `encoder_noise_rad`) a count of a 17-bit encoder
//! per tick is 0.05 rad/s, more than twice the creep speed, and a difference cannot see
//! the landing: the state at the reading is then filtered, a steady-state Kalman filter
//! per body on (θ, ω) whose prediction is the same per-mode flow driven by the applied
//! torque, corrected by each encoder with its resolution (q²/12 + σn²) against the
//! torque the model does not know (`adaptive.observer_torque_sigma_nm`: friction,
//! payload, the shaft's ringing in contact).
//!
//! The predictor also delays what the gap estimate learns from: the torque and the
//! supervisor's phase of the period that ends at the reading, so that the estimate pairs
//! each late reading with the torque that caused it.

use nalgebra::{Matrix3, Vector3};

use crate::control::gap::Phase;
use crate::model::params::PlantParams;
use crate::model::plant::PlantState;

/// The speed below which a body counts as at rest for its dry friction, rad/s: the
/// half width of the smoothed sign (a body at rest has its friction anywhere in ±fc, and
/// a noisy speed must not flip it).
pub(crate) const DRY_SPEED_RAD_S: f64 = 0.01;

/// sgn ω, linear within ±[`DRY_SPEED_RAD_S`].
pub(crate) fn dry_sign(omega: f64) -> f64 {
    (omega / DRY_SPEED_RAD_S).clamp(-1.0, 1.0)
}

/// What the drive reports at tick k about tick k − d.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// θm(k − d), rad.
    pub theta_m: f64,
    /// θl(k − d), rad.
    pub theta_l: f64,
    /// The backward difference of θm over the period ending at k − d, rad/s.
    pub omega_m: f64,
    /// The backward difference of θl over the period ending at k − d, rad/s.
    pub omega_l: f64,
}

/// One body with viscous friction under a held torque over one period, exactly:
/// J·ω̇ = u − c·ω; with the dry friction fc of a model that has it, less fc·sgn ω at the
/// period's start, the sign smoothed ([`dry_sign`]: a body at rest counts none of it, and
/// the ±0.01 rad/s ramp is a damping that one period cannot overshoot).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Body {
    j: f64,
    c: f64,
    /// fc, N·m.
    dry: f64,
    /// e^(−c·T/J).
    decay: f64,
    period_s: f64,
}

impl Body {
    fn new(j: f64, c: f64, dry: f64, period_s: f64) -> Self {
        Self { j, c, dry, decay: (-c * period_s / j).exp(), period_s }
    }

    /// The torque on the body besides friction's viscous part: `u` less its dry friction.
    fn net(&self, omega: f64, u: f64) -> f64 {
        if self.dry == 0.0 { u } else { u - self.dry * dry_sign(omega) }
    }

    /// (θ, ω) one period later from (θ, ω) under torque `u`.
    fn step(&self, theta: f64, omega: f64, u: f64) -> (f64, f64) {
        let u = self.net(omega, u);
        let t = self.period_s;
        if self.c == 0.0 {
            let accel = u / self.j;
            return (theta + omega * t + 0.5 * accel * t * t, omega + accel * t);
        }
        let terminal = u / self.c;
        let excess = omega - terminal;
        let omega_1 = terminal + excess * self.decay;
        (theta + terminal * t + excess * (1.0 - self.decay) * self.j / self.c, omega_1)
    }

    /// ω̇ at speed ω under torque `u`.
    fn accel(&self, omega: f64, u: f64) -> f64 {
        (self.net(omega, u) - self.c * omega) / self.j
    }
}

/// How the encoders are trusted: their measurement noise and the model's torque error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensing {
    /// σ of one reading, rad: √(q²/12 + σn²) for a resolution q and white noise σn.
    pub reading_sigma_rad: f64,
    /// σ of the torque the model does not know, N·m, on each body.
    pub torque_sigma_nm: f64,
}

impl Sensing {
    /// The encoders of `counts_per_rev` (0 = ideal) with white noise `noise_rad`;
    /// `None` when they are ideal (the reading is the truth, nothing to filter).
    pub fn of(counts_per_rev: u64, noise_rad: f64, torque_sigma_nm: f64) -> Option<Self> {
        let q = if counts_per_rev == 0 {
            0.0
        } else {
            2.0 * std::f64::consts::PI / counts_per_rev as f64
        };
        let sigma = (q * q / 12.0 + noise_rad * noise_rad).sqrt();
        (sigma > 0.0).then_some(Self { reading_sigma_rad: sigma, torque_sigma_nm })
    }
}

/// The steady-state Kalman gain (on θ, on ω per unit of θ innovation) of a body whose
/// angle is read with σ `sigma_v` and whose acceleration is known up to white noise of σ
/// `sigma_a`, sampled every `t`: the fixed point of the Riccati recursion for
/// x = (θ, ω), F = [1 T; 0 1], Q = σa²·[T⁴/4 T³/2; T³/2 T²], R = σv².
fn steady_gain(t: f64, sigma_a: f64, sigma_v: f64) -> (f64, f64) {
    let qa = sigma_a * sigma_a;
    let q = [t.powi(4) / 4.0 * qa, t.powi(3) / 2.0 * qa, t * t * qa];
    let r = sigma_v * sigma_v;
    // P = [p0 p1; p1 p2], symmetric.
    let mut p = [r, 0.0, r / (t * t)];
    let mut gain = (0.0, 0.0);
    for _ in 0..100_000 {
        // Predict: F P Fᵀ + Q.
        let m0 = p[0] + 2.0 * t * p[1] + t * t * p[2] + q[0];
        let m1 = p[1] + t * p[2] + q[1];
        let m2 = p[2] + q[2];
        let s = m0 + r;
        let next = (m0 / s, m1 / s);
        // Update: (I − K H) M.
        p = [(1.0 - next.0) * m0, (1.0 - next.0) * m1, m2 - next.1 * m1];
        let settled = (next.0 - gain.0).abs() < 1e-15 && (next.1 - gain.1).abs() < 1e-12;
        gain = next;
        if settled {
            break;
        }
    }
    gain
}

/// The state at the present tick from a reading d ticks late and the torques since.
/// Real-time path: the history is allocated once, at construction.
#[derive(Debug, Clone)]
pub struct Predictor {
    /// Motor and load alone (teeth apart), and the two as one (contact).
    motor: Body,
    load: Body,
    rigid: Body,
    period_s: f64,
    /// The speeds are raw backward differences whose half-period lag is corrected.
    raw_speeds: bool,
    /// The torques applied over the last d + 1 periods and the supervisor's phase in
    /// each, a ring: the oldest is the period that ends at the reading.
    torques: Vec<f64>,
    phases: Vec<Phase>,
    /// Where the next period is written.
    next: usize,
    /// How many periods of the ring are valid since the last reset.
    filled: usize,
    /// The filter's gains (θ, ω) for [motor, load] in contact and apart; `None` with
    /// ideal encoders.
    gains: Option<[[(f64, f64); 2]; 2]>,
    /// The filtered state at the reading, once started.
    filtered: Option<PlantState>,
}

impl Predictor {
    /// A predictor across `delay_ticks` for the drive `model` at `period_s`, on raw
    /// backward differences (`raw_speeds`) or filtered speeds, filtering the readings of
    /// encoders that are not ideal (`sensing`); `None` with no delay and ideal encoders
    /// (the readings are the present).
    pub fn new(
        model: &PlantParams,
        period_s: f64,
        delay_ticks: u32,
        raw_speeds: bool,
        sensing: Option<Sensing>,
    ) -> Option<Self> {
        if delay_ticks == 0 && sensing.is_none() {
            return None;
        }
        let depth = delay_ticks as usize + 1;
        let gains = sensing.map(|s| {
            let gain = |j: f64| steady_gain(period_s, s.torque_sigma_nm / j, s.reading_sigma_rad);
            let rigid = gain(model.jm + model.jl);
            [[rigid, rigid], [gain(model.jm), gain(model.jl)]]
        });
        Some(Self {
            motor: Body::new(model.jm, model.cm, model.fcm, period_s),
            load: Body::new(model.jl, model.cl, model.fcl, period_s),
            rigid: Body::new(
                model.jm + model.jl,
                model.cm + model.cl,
                model.fcm + model.fcl,
                period_s,
            ),
            period_s,
            raw_speeds,
            torques: vec![0.0; depth],
            phases: vec![Phase::Other; depth],
            next: 0,
            filled: 0,
            gains,
            filtered: None,
        })
    }

    /// d, ticks.
    pub fn delay_ticks(&self) -> u32 {
        (self.torques.len() - 1) as u32
    }

    /// The history no longer joins up (a new run, or ticks lost to a stall, whose torques
    /// were never reported): predictions wait for d + 1 consecutive periods again.
    pub fn reset(&mut self) {
        self.filled = 0;
        self.filtered = None;
    }

    /// Notes the period that ends at this tick: the torque the plant applied over it and
    /// the supervisor's phase for it. Real-time path.
    pub fn push(&mut self, applied: f64, phase: Phase) {
        let n = self.torques.len();
        self.torques[self.next] = if applied.is_finite() { applied } else { 0.0 };
        self.phases[self.next] = phase;
        self.next = (self.next + 1) % n;
        self.filled = (self.filled + 1).min(n);
    }

    /// Whether the history covers the reading's period and the d after it.
    pub fn ready(&self) -> bool {
        self.filled == self.torques.len()
    }

    /// The torque and the phase of the period that ends at the reading, once
    /// [`Predictor::ready`]: what the gap estimate pairs with the late reading.
    pub fn at_reading(&self) -> Option<(f64, Phase)> {
        self.ready().then(|| (self.torques[self.next], self.phases[self.next]))
    }

    /// The state at this tick from `reading` (d ticks late), or `None` before the history
    /// is [`Predictor::ready`] or on a non-finite reading; the filter, if any, takes the
    /// reading in. Call once per tick, after [`Predictor::push`]. Real-time path: no
    /// allocation; d + 1 steps of two first-order flows.
    pub fn update(&mut self, reading: &Reading) -> Option<PlantState> {
        let r = reading;
        let finite = [r.theta_m, r.theta_l, r.omega_m, r.omega_l].iter().all(|v| v.is_finite());
        if !(self.ready() && finite) {
            return None;
        }
        let n = self.torques.len();
        let (u, phase) = (self.torques[self.next], self.phases[self.next]);
        let mut x = match (self.gains, self.filtered) {
            (Some(gains), Some(before)) => {
                // One period of the model from the last filtered state, then each
                // encoder's innovation with its body's gain in that period's mode.
                let mut x = self.step(&before, u, phase);
                let [gm, gl] = gains[usize::from(phase != Phase::Contact)];
                let (em, el) = (r.theta_m - x.theta_m, r.theta_l - x.theta_l);
                x.theta_m += gm.0 * em;
                x.omega_m += gm.1 * em;
                x.theta_l += gl.0 * el;
                x.omega_l += gl.1 * el;
                x
            }
            _ => self.at_sampling_instant(r, u, phase),
        };
        if self.gains.is_some() {
            self.filtered = Some(x);
        }
        for i in 1..n {
            let slot = (self.next + i) % n;
            x = self.step(&x, self.torques[slot], self.phases[slot]);
        }
        Some(x)
    }

    /// The state at the reading from the reading alone: its angles, and its speeds at
    /// the sampling instant (see the module doc).
    fn at_sampling_instant(&self, r: &Reading, u: f64, phase: Phase) -> PlantState {
        let mut x = PlantState {
            theta_m: r.theta_m,
            theta_l: r.theta_l,
            omega_m: r.omega_m,
            omega_l: r.omega_l,
        };
        if self.raw_speeds {
            // Mean speeds over the period → speeds at its end: half a period of the
            // acceleration of that period's mode and torque.
            let (am, al) = self.accelerations(&x, u, phase);
            x.omega_m += 0.5 * self.period_s * am;
            x.omega_l += 0.5 * self.period_s * al;
        }
        x
    }

    /// The two bodies' accelerations at `x` under torque `u` in `phase`'s mode.
    fn accelerations(&self, x: &PlantState, u: f64, phase: Phase) -> (f64, f64) {
        if phase == Phase::Contact {
            let a = self.rigid.accel(self.common_speed(x), u);
            (a, a)
        } else {
            (self.motor.accel(x.omega_m, u), self.load.accel(x.omega_l, 0.0))
        }
    }

    /// The speed of the two bodies' common motion (their momentum over their inertia).
    fn common_speed(&self, x: &PlantState) -> f64 {
        (self.motor.j * x.omega_m + self.load.j * x.omega_l) / self.rigid.j
    }

    /// One period of torque `u` in `phase`'s mode.
    fn step(&self, x: &PlantState, u: f64, phase: Phase) -> PlantState {
        if phase == Phase::Contact {
            // The common motion moves both; each body keeps its speed relative to it.
            let w = self.common_speed(x);
            let (moved, w_1) = self.rigid.step(0.0, w, u);
            let t = self.period_s;
            PlantState {
                theta_m: x.theta_m + moved + (x.omega_m - w) * t,
                theta_l: x.theta_l + moved + (x.omega_l - w) * t,
                omega_m: x.omega_m + (w_1 - w),
                omega_l: x.omega_l + (w_1 - w),
            }
        } else {
            let (theta_m, omega_m) = self.motor.step(x.theta_m, x.omega_m, u);
            let (theta_l, omega_l) = self.load.step(x.theta_l, x.omega_l, 0.0);
            PlantState { theta_m, theta_l, omega_m, omega_l }
        }
    }
}

/// The shaft torque seen from the motor, filtered: a steady-state Kalman filter on
/// (θm, ωm, Ts) with the motor's eq. (1), Jm·ω̇m = Tm − cm·ωm − Ts (less fcm·sgn ω̂m where the
/// model has dry friction on the motor), driven by the applied
/// torque and corrected by each θm reading with its resolution; Ts walks at random by
/// `rate_sigma_nm` per tick. On quantised or noisy encoders this replaces the second
/// difference of the readings (`control::gap`), whose noise (≈ 9 N·m with a 17-bit
/// encoder at 1 kHz) would hide any landing but a hard one.
#[derive(Debug, Clone, Copy)]
pub struct ShaftObserver {
    f: Matrix3<f64>,
    b: Vector3<f64>,
    gain: Vector3<f64>,
    /// σ of T̂s in steady state, N·m.
    sigma_nm: f64,
    /// The motor's dry friction fcm, N·m: known, it is not shaft torque.
    dry: f64,
    x: Option<Vector3<f64>>,
}

impl ShaftObserver {
    /// The observer of the motor `model` at `period_s`, readings of σ `reading_sigma_rad`.
    pub fn new(
        model: &PlantParams,
        period_s: f64,
        reading_sigma_rad: f64,
        rate_sigma_nm: f64,
    ) -> Self {
        let (t, jm, cm) = (period_s, model.jm, model.cm);
        #[rustfmt::skip]
        let f = Matrix3::new(
            1.0, t, -t * t / (2.0 * jm),
            0.0, 1.0 - cm * t / jm, -t / jm,
            0.0, 0.0, 1.0,
        );
        let b = Vector3::new(t * t / (2.0 * jm), t / jm, 0.0);
        let q = Matrix3::from_diagonal(&Vector3::new(0.0, 0.0, rate_sigma_nm * rate_sigma_nm));
        let r = reading_sigma_rad * reading_sigma_rad;
        let mut p = Matrix3::from_diagonal(&Vector3::new(r, r / (t * t), 1e4));
        let mut gain = Vector3::zeros();
        for _ in 0..100_000 {
            let m = f * p * f.transpose() + q;
            let next = m.column(0) / (m[(0, 0)] + r);
            p = m - next * m.row(0);
            let settled = (next - gain).amax() < 1e-12 * (1.0 + next.amax());
            gain = next;
            if settled {
                break;
            }
        }
        Self { f, b, gain, sigma_nm: p[(2, 2)].max(0.0).sqrt(), dry: model.fcm, x: None }
    }

    /// T̂s after the reading `theta_m` of the period over which `applied` was held, N·m
    /// (0 on the first reading after a reset). Real-time path.
    pub fn update(&mut self, theta_m: f64, applied: f64) -> f64 {
        let x = match self.x {
            Some(before) => {
                // A model with dry friction on the motor: fcm·sgn ω̂m of the applied torque
                // goes to friction (unexplained, it would read as shaft torque pressing
                // against the motion — contact, to a creep as slow as the landing's).
                let net = if self.dry == 0.0 {
                    applied
                } else {
                    applied - self.dry * dry_sign(before[1])
                };
                let predicted = self.f * before + self.b * net;
                predicted + self.gain * (theta_m - predicted[0])
            }
            None => Vector3::new(theta_m, 0.0, 0.0),
        };
        self.x = Some(x);
        x[2]
    }

    /// σ of T̂s in steady state on readings alone, N·m (the filter's own covariance; a
    /// model that misses part of the motor's torque shows more).
    pub fn sigma_nm(&self) -> f64 {
        self.sigma_nm
    }

    /// The readings no longer join up: start over at the next one.
    pub fn reset(&mut self) {
        self.x = None;
    }
}

/// A torque step smaller than this is not a probe of the delay, N·m.
const PROBE_STEP_NM: f64 = 20.0;
/// Share of a step's acceleration the readings must show at the response's first tick
/// (half of it in the gap, where the reading of that tick saw half a period of it; a
/// quarter while the teeth still touch and the load takes its part) and at the two after.
const PROBE_ONSET: f64 = 0.15;
const PROBE_SHARE: f64 = 0.3;
/// Probes in a row that must agree on the delay.
const PROBE_VOTES: usize = 3;
/// Ticks after a step within which its response must show; a probe's step must also be
/// the first torque change for this long, and the torque must hold until the response.
const PROBE_WINDOW: u64 = 32;
/// A torque change this large disturbs a probe, N·m.
const PROBE_QUIET_NM: f64 = 5.0;

/// Measures the drive's delay from the data: a step of the applied torque changes the
/// motor's acceleration at once (by Δu/Jm, or Δu/(Jm + Jl) while the teeth still touch),
/// and the encoder readings show it d ticks later. A response counts when the readings'
/// second difference departs from its value before the step, in the step's direction, by
/// a share of the acceleration the step gives, and stays so on the two ticks after (one
/// reading of a quantised, noisy encoder can jump that far; a sustained acceleration does
/// not stop). Three probes in a row that agree give the delay. Real-time path: no
/// allocation.
#[derive(Debug, Clone)]
pub struct DelayProbe {
    jm: f64,
    period_s: f64,
    /// The last three motor readings, newest last, and how many are valid.
    theta: [f64; 3],
    valid: usize,
    /// The applied torque of the previous period.
    torque_prev: Option<f64>,
    /// A step under way: its tick, the acceleration it gives (signed, rad/tick²) and the
    /// readings' second difference before it.
    step: Option<(u64, f64, f64)>,
    /// The response's share of the last three ticks, oldest first (NaN: none yet).
    shares: [f64; 3],
    /// The readings' second difference of the previous tick.
    second_prev: Option<f64>,
    /// The tick of the last torque change of at least `PROBE_QUIET_NM`.
    changed: Option<u64>,
    /// The delays the last probes measured, newest last, and how many.
    votes: [u32; PROBE_VOTES],
    voted: usize,
}

impl DelayProbe {
    /// A probe for a motor of inertia `jm` at `period_s`.
    pub fn new(jm: f64, period_s: f64) -> Self {
        Self {
            jm,
            period_s,
            theta: [0.0; 3],
            valid: 0,
            torque_prev: None,
            step: None,
            shares: [f64::NAN; 3],
            second_prev: None,
            changed: None,
            votes: [0; PROBE_VOTES],
            voted: 0,
        }
    }

    /// The samples stop being consecutive: nothing measured across the gap.
    pub fn interrupt(&mut self) {
        self.changed = None;
        self.valid = 0;
        self.torque_prev = None;
        self.step = None;
        self.shares = [f64::NAN; 3];
        self.second_prev = None;
    }

    /// Feeds tick `tick`: the torque applied over the period that ended at it, the
    /// motor's reading, and whether a step of that period may start a probe (`armed`: the
    /// supervisor knows it for the start of an adaptive traversal, a clean step to the
    /// budget held for many ticks; other laws step and then change the torque every tick).
    /// Returns the delay, ticks, when the last probes agree on it. Real-time path.
    pub fn update(&mut self, tick: u64, applied: f64, theta_m: f64, armed: bool) -> Option<u32> {
        if !(applied.is_finite() && theta_m.is_finite()) {
            self.interrupt();
            return None;
        }
        self.theta = [self.theta[1], self.theta[2], theta_m];
        self.valid = (self.valid + 1).min(3);
        let second = (self.valid == 3).then(|| self.theta[2] - 2.0 * self.theta[1] + self.theta[0]);
        let step = self.torque_prev.map_or(0.0, |prev| applied - prev);
        self.torque_prev = Some(applied);
        let second_prev = std::mem::replace(&mut self.second_prev, second);
        let quiet = self.changed.is_none_or(|c| tick >= c + PROBE_WINDOW);
        if step.abs() >= PROBE_QUIET_NM {
            self.changed = Some(tick);
            // Another change before the response: it would be read as the response.
            self.step = None;
        }
        if step.abs() >= PROBE_STEP_NM && quiet && armed {
            // The torque of the period [k−1, k) changed: with no delay the reading of
            // tick k shows half its acceleration already, against the second difference
            // of tick k − 1 from before it.
            let accel = step / self.jm * self.period_s * self.period_s;
            self.step = second_prev.map(|before| (tick - 1, accel, before));
            self.shares = [f64::NAN; 3];
        }
        let ((start, accel, before), second) = (self.step?, second?);
        self.shares = [self.shares[1], self.shares[2], (second - before) / accel];
        let [onset, next, after] = self.shares;
        if onset >= PROBE_ONSET && next >= PROBE_SHARE && after >= PROBE_SHARE {
            self.step = None;
            // The response began two ticks ago; a step in the period from j shows first
            // in the reading of j + 1 + d.
            let first = tick - 2;
            let delay = first.checked_sub(start + 1).and_then(|d| u32::try_from(d).ok())?;
            self.votes.rotate_left(1);
            self.votes[PROBE_VOTES - 1] = delay;
            self.voted = (self.voted + 1).min(PROBE_VOTES);
            let agreed = self.voted == PROBE_VOTES && self.votes.iter().all(|&v| v == delay);
            return agreed.then_some(delay);
        }
        if tick > start + PROBE_WINDOW {
            self.step = None;
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::plant::{ContactMode, IntegratorSettings, Plant};
    use crate::model::sensing::{SensingSpec, SensorModel};

    const T: f64 = 1e-3;

    /// A true drive (the model itself) read `d` ticks late, and a predictor fed as the
    /// supervisor feeds it, with the phase of each period the truth's mode at its start.
    /// Returns the worst errors (θd rad, ωd rad/s) of the prediction while the teeth stay
    /// apart from the reading's period to the present, of the prediction anywhere, and
    /// of the raw late reading, against the truth at the present tick: a traversal of the
    /// gap at ±40 N·m, a landing, then pressing the flank.
    fn run(d: u32) -> [[f64; 2]; 3] {
        run_on(d, PlantParams::default(), PlantParams::default())
    }

    /// [`run`] of the drive `drive` predicted with the model `model`.
    fn run_on(d: u32, drive: PlantParams, model: PlantParams) -> [[f64; 2]; 3] {
        let mut truth = Plant::new(drive, IntegratorSettings::default(), T).unwrap();
        let mut encoders = SensorModel::new(SensingSpec { delay_ticks: d, ..Default::default() });
        let mut predictor = Predictor::new(&model, T, d, true, None).unwrap();
        let mut worst = [[0.0f64; 2]; 3];
        let mut modes = std::collections::VecDeque::new();
        let mut previous: Option<[f64; 2]> = None;
        let (mut applied, mut phase) = (0.0, Phase::Other);
        for k in 0..400 {
            let s = truth.state();
            modes.push_front(truth.mode());
            modes.truncate(d as usize + 2);
            let apart = modes.iter().all(|m| *m == ContactMode::Gap);
            let together = modes.iter().all(|m| *m == ContactMode::Positive);
            let [tm, tl] = encoders.read(s.theta_m, s.theta_l);
            let [wm, wl] = previous.map_or([0.0; 2], |[pm, pl]| [(tm - pm) / T, (tl - pl) / T]);
            previous = Some([tm, tl]);
            predictor.push(applied, phase);
            let reading = Reading { theta_m: tm, theta_l: tl, omega_m: wm, omega_l: wl };
            if let Some(p) = predictor.update(&reading)
                && k > 2 * d as usize + 2
            {
                let (td, wd) = (s.theta_m - s.theta_l, s.omega_m - s.omega_l);
                let e_pred =
                    [(p.theta_m - p.theta_l - td).abs(), (p.omega_m - p.omega_l - wd).abs()];
                // The common motion's speed: θl and ωl.
                let e_common = [(p.theta_l - s.theta_l).abs(), (p.omega_l - s.omega_l).abs()];
                let e_raw = [(tl - s.theta_l).abs(), (wl - s.omega_l).abs()];
                for i in 0..2 {
                    if apart {
                        worst[0][i] = worst[0][i].max(e_pred[i]);
                    }
                    if together {
                        worst[1][i] = worst[1][i].max(e_common[i]);
                        worst[2][i] = worst[2][i].max(e_raw[i]);
                    }
                }
            }
            applied = match k {
                0..120 => 40.0,
                120..200 => -40.0,
                _ => 5.0,
            };
            phase = if truth.mode() == ContactMode::Gap { Phase::Other } else { Phase::Contact };
            truth.step(applied);
        }
        worst
    }

    /// The excitation of [`run`] on a drive with dry friction on both bodies: predicted
    /// with the friction in the model, the relative speed apart (what the traversal
    /// steers) is within 2e-3 rad/s across 3 ticks; without it the friction's d·T·fc/J
    /// goes unpredicted (2.4e-2, more than the creep speed).
    #[test]
    fn the_models_dry_friction_is_predicted_as_the_drive_has_it() {
        let dry = PlantParams { fcm: 0.3, fcl: 1.0, ..PlantParams::default() };
        let known = run_on(3, dry, dry);
        let unknown = run_on(3, dry, PlantParams::default());
        assert!(known[0][1] < 2e-3, "apart: {known:?}");
        assert!(unknown[0][1] > 10.0 * known[0][1], "apart: {known:?} vs {unknown:?}");
    }

    #[test]
    fn no_delay_needs_no_prediction() {
        assert!(Predictor::new(&PlantParams::default(), T, 0, true, None).is_none());
    }

    #[test]
    fn a_prediction_waits_for_the_reading_period_and_the_d_after_it() {
        let mut p = Predictor::new(&PlantParams::default(), T, 2, true, None).unwrap();
        let r = Reading { theta_m: 0.0, theta_l: 0.0, omega_m: 0.0, omega_l: 0.0 };
        for _ in 0..2 {
            p.push(1.0, Phase::Flight);
            assert!(p.update(&r).is_none());
            assert!(p.at_reading().is_none());
        }
        p.push(2.0, Phase::Contact);
        assert!(p.update(&r).is_some());
        // The oldest of the three periods is the one that ends at the reading.
        assert_eq!(p.at_reading(), Some((1.0, Phase::Flight)));
        p.push(3.0, Phase::Other);
        assert_eq!(p.at_reading(), Some((1.0, Phase::Flight)));
        p.push(4.0, Phase::Other);
        assert_eq!(p.at_reading(), Some((2.0, Phase::Contact)));
        p.reset();
        assert!(p.update(&r).is_none());
        let bad = Reading { theta_m: f64::NAN, ..r };
        for _ in 0..3 {
            p.push(0.0, Phase::Contact);
        }
        assert!(p.update(&r).is_some() && p.update(&bad).is_none());
    }

    #[test]
    fn the_prediction_is_the_present_state_for_every_delay() {
        for d in 1..=4 {
            let [gap, together, raw] = run(d);
            // The late reading is off by d ticks of motion: mrad and rad/s.
            assert!(raw[0] > 1e-2 && raw[1] > 1.0, "d = {d}: raw errors {raw:?}");
            // Teeth apart each step is exact and the lag correction nearly so (measured:
            // 6e-8·d rad, 6e-5 rad/s).
            assert!(gap[0] < 1e-6 && gap[1] < 1e-3, "d = {d}: in the gap {gap:?}");
            // Pressed together after a hard landing the shaft rings at 41 Hz, which the
            // rigid model leaves out: θl still ≥ 6× closer than the reading (measured
            // 17× at d = 1, 6.6× at d = 4), ωl closer.
            assert!(together[0] < raw[0] / 6.0, "d = {d}: {together:?} {raw:?}");
            assert!(together[1] < raw[1], "d = {d}: {together:?} {raw:?}");
        }
    }

    #[test]
    fn in_contact_the_bodies_move_as_one_and_apart_the_load_coasts() {
        let model = PlantParams::default();
        let mut p = Predictor::new(&model, T, 1, false, None).unwrap();
        let at_rest = Reading { theta_m: 0.1, theta_l: 0.0, omega_m: 0.0, omega_l: 0.0 };
        p.push(0.0, Phase::Contact);
        p.push(50.0, Phase::Contact);
        let pushed = p.update(&at_rest).unwrap();
        assert!(pushed.omega_l > 0.0 && pushed.omega_l == pushed.omega_m, "{pushed:?}");
        let twist = pushed.theta_m - pushed.theta_l;
        assert!((twist - 0.1).abs() < 1e-15, "{twist}");
        p.push(50.0, Phase::Flight);
        let flying = p.update(&at_rest).unwrap();
        assert_eq!((flying.theta_l, flying.omega_l), (0.0, 0.0));
        // The motor alone takes the torque: Jm instead of Jm + Jl.
        let ratio = flying.omega_m / pushed.omega_m;
        let expected = (model.jm + model.jl) / model.jm;
        assert!((ratio / expected - 1.0).abs() < 1e-3, "{ratio} vs {expected}");
    }

    /// The rms error of ωd at the present tick over a slow flight through the gap (a
    /// creep at ≈ 0.05 rad/s, as a landing ends) on 17-bit encoders with 2e-5 rad of
    /// noise read 2 ticks late: filtered, and from lag-corrected differences.
    fn creep_errors() -> (f64, f64) {
        let model = PlantParams::default();
        let spec = SensingSpec {
            counts_per_rev: 1 << 17,
            noise_rms_rad: 2e-5,
            noise_seed: 3,
            delay_ticks: 2,
        };
        let sensing = Sensing::of(spec.counts_per_rev, spec.noise_rms_rad, 1.0);
        assert!(sensing.is_some() && Sensing::of(0, 0.0, 1.0).is_none());
        let mut truth = Plant::new(model, IntegratorSettings::default(), T).unwrap();
        let mut encoders = SensorModel::new(spec);
        let mut filtered = Predictor::new(&model, T, 2, true, sensing).unwrap();
        let mut differenced = Predictor::new(&model, T, 2, true, None).unwrap();
        let (mut previous, mut applied) = (None::<[f64; 2]>, 0.0);
        let (mut sq_f, mut sq_d, mut n) = (0.0, 0.0, 0.0);
        for k in 0..600 {
            let s = truth.state();
            let [tm, tl] = encoders.read(s.theta_m, s.theta_l);
            let [wm, wl] = previous.map_or([0.0; 2], |[pm, pl]| [(tm - pm) / T, (tl - pl) / T]);
            previous = Some([tm, tl]);
            let reading = Reading { theta_m: tm, theta_l: tl, omega_m: wm, omega_l: wl };
            filtered.push(applied, Phase::Other);
            differenced.push(applied, Phase::Other);
            let (f, d) = (filtered.update(&reading), differenced.update(&reading));
            if let (Some(f), Some(d)) = (f, d)
                && k >= 100
            {
                let wd = s.omega_m - s.omega_l;
                sq_f += (f.omega_m - f.omega_l - wd).powi(2);
                sq_d += (d.omega_m - d.omega_l - wd).powi(2);
                n += 1.0;
            }
            // The motor's friction at 0.05 rad/s, and a slow wobble on it.
            applied = model.cm * 0.05 + 0.02 * (k as f64 * 0.05).sin();
            truth.step(applied);
        }
        ((sq_f / n).sqrt(), (sq_d / n).sqrt())
    }

    #[test]
    fn on_quantised_noisy_encoders_the_filter_sees_a_creep_that_differences_cannot() {
        let (filtered, differenced) = creep_errors();
        // A count of a 17-bit encoder per tick is 0.048 rad/s: differences are off by
        // about that; the filter, driven by the known torque, by a small part of it.
        assert!(differenced > 0.02, "differences: {differenced} rad/s");
        assert!(filtered < differenced / 5.0, "filtered {filtered} vs {differenced} rad/s");
    }

    /// A motor with 0.3 N·m of dry friction creeping at 0.03 rad/s in the gap (no shaft
    /// torque), read by a 17-bit encoder: the observer that knows the friction reads
    /// about none; one that does not reads the friction as 0.3 N·m of shaft torque against
    /// the motion — a landing's contact, to the adaptive traversal's test.
    #[test]
    fn the_shaft_observer_does_not_read_the_motors_dry_friction_as_shaft_torque() {
        let dry = PlantParams { fcm: 0.3, ..PlantParams::default() };
        let motor = Body::new(dry.jm, dry.cm, dry.fcm, T);
        let sigma = Sensing::of(1 << 17, 2e-5, 1.0).unwrap().reading_sigma_rad;
        let mean_estimate = |model: &PlantParams| {
            let spec =
                SensingSpec { counts_per_rev: 1 << 17, noise_rms_rad: 2e-5, ..Default::default() };
            let mut encoder = SensorModel::new(spec);
            let mut observer = ShaftObserver::new(model, T, sigma, 30.0 * T.sqrt());
            let (mut theta, mut omega, mut sum) = (0.0, 0.03, 0.0);
            let u = dry.cm * 0.03 + dry.fcm;
            for k in 0..800 {
                let [reading, _] = encoder.read(theta, 0.0);
                let estimate = observer.update(reading, u);
                if k >= 400 {
                    sum += estimate;
                }
                (theta, omega) = motor.step(theta, omega, u);
            }
            sum / 400.0
        };
        let known = mean_estimate(&dry);
        let unknown = mean_estimate(&PlantParams::default());
        assert!(known.abs() < 0.05, "with fcm in the model: {known} N·m");
        assert!((unknown - 0.3).abs() < 0.05, "without: {unknown} N·m");
    }

    /// A motor alone under a swept torque, read by a 17-bit encoder with 2e-5 rad of
    /// noise, a shaft torque of 10 N·m from tick 500: the filter follows the step within
    /// 20 ticks and is quieter than the second difference by an order of magnitude.
    #[test]
    fn the_shaft_observer_follows_a_step_far_quieter_than_second_differences() {
        let model = PlantParams::default();
        let motor = Body::new(model.jm, model.cm, 0.0, T);
        let spec =
            SensingSpec { counts_per_rev: 1 << 17, noise_rms_rad: 2e-5, ..Default::default() };
        let mut encoder = SensorModel::new(spec);
        let sigma = Sensing::of(1 << 17, 2e-5, 1.0).unwrap().reading_sigma_rad;
        let mut observer = ShaftObserver::new(&model, T, sigma, 30.0 * T.sqrt());
        let (mut theta, mut omega) = (0.0, 0.0);
        let (mut readings, mut filtered_sq, mut differenced_sq, mut after) =
            (Vec::new(), 0.0, 0.0, Vec::new());
        for k in 0..1000 {
            let u = 20.0 * (k as f64 * 0.01).sin();
            let ts = if k >= 500 { 10.0 } else { 0.0 };
            let [reading, _] = encoder.read(theta, 0.0);
            readings.push(reading);
            // The torque of the period that ends at this reading: the previous tick's.
            let applied = if k == 0 { 0.0 } else { 20.0 * ((k - 1) as f64 * 0.01).sin() };
            let estimate = observer.update(reading, applied);
            if (100..500).contains(&k) {
                filtered_sq += estimate * estimate;
                let n = readings.len();
                let acc = (readings[n - 1] - 2.0 * readings[n - 2] + readings[n - 3]) / (T * T);
                let diff = applied - model.cm * omega - model.jm * acc;
                differenced_sq += diff * diff;
            }
            if k >= 520 {
                after.push(estimate);
            }
            (theta, omega) = motor.step(theta, omega, u - ts);
        }
        let filtered = (filtered_sq / 400.0).sqrt();
        let differenced = (differenced_sq / 400.0).sqrt();
        assert!(filtered < differenced / 5.0, "filtered {filtered} N·m, differenced {differenced}");
        assert!(filtered < 1.5, "filtered noise {filtered} N·m");
        let mean = after.iter().sum::<f64>() / after.len() as f64;
        assert!((mean - 10.0).abs() < 0.5, "follows the step to {mean} N·m");
    }

    /// A motor read `d` ticks late takes torque steps of ±60 N·m now and then.
    fn probe_run(d: u32, spec: SensingSpec) -> Vec<u32> {
        let model = PlantParams::default();
        let mut truth = Plant::new(model, IntegratorSettings::default(), T).unwrap();
        let mut encoders = SensorModel::new(SensingSpec { delay_ticks: d, ..spec });
        let mut probe = DelayProbe::new(model.jm, T);
        let (mut found, mut applied) = (Vec::new(), 0.0);
        for k in 0..2000u64 {
            let s = truth.state();
            let [tm, _] = encoders.read(s.theta_m, s.theta_l);
            found.extend(probe.update(k, applied, tm, true));
            applied = if (k / 100) % 2 == 1 { 60.0 } else { -60.0 } - 0.3 * s.omega_m;
            truth.step(applied);
        }
        found
    }

    #[test]
    fn a_torque_step_measures_the_delay_on_ideal_and_on_17_bit_noisy_encoders() {
        let noisy =
            SensingSpec { counts_per_rev: 1 << 17, noise_rms_rad: 2e-5, ..Default::default() };
        for d in 0..=4 {
            for spec in [SensingSpec::default(), noisy] {
                let found = probe_run(d, spec);
                assert!(!found.is_empty(), "d = {d}: nothing measured");
                assert!(found.iter().all(|&f| f == d), "d = {d}: measured {found:?}");
            }
        }
    }

    #[test]
    fn a_probe_needs_a_step_and_consecutive_samples() {
        let mut probe = DelayProbe::new(0.14, T);
        // No step, no measurement; a NaN reading starts over.
        for k in 0..100 {
            assert_eq!(probe.update(k, 1.0, 0.0, true), None);
        }
        assert_eq!(probe.update(100, 50.0, f64::NAN, true), None);
        assert!(probe.step.is_none() && probe.valid == 0);
        // A step it is not armed for starts no probe.
        for k in 101..104 {
            probe.update(k, 1.0, 0.0, true);
        }
        probe.update(200, 60.0, 0.0, false);
        assert!(probe.step.is_none());
    }
}
