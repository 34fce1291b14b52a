//! Contact-mode linear controller: Bode-method design on eq. (7), Tustin discretisation,
//! loop margins and the real-time difference equation (paper §3.2, docs/architecture.md §4).
//!
//! # Plant
//!
//! In contact the backlash is closed and the drive is the linear two-mass system of
//! eq. (1) with the shaft torque of eq. (6), `Ts = k·θd + c·θ̇d`. From motor torque to load
//! angle this is eq. (7), `θl/Tm = (c·s + k)/d(s)`, with the quartic `d(s)` of eq. (8).
//! `d(s) = s·p(s)`: one free integrator (rigid-body position), a rigid-body pole at
//! `(cm + cl)/(Jm + Jl)` (≈ 2.7 rad/s for eq. (28)) and a lightly damped pair at the
//! contact resonance `ωn = √(k·(1/Jm + 1/Jl))` (≈ 259 rad/s = 41 Hz, ζ ≈ 0.013 for eq. (28)).
//! Because the load angle is measured on the far side of the spring, the resonance shows as
//! a +32 dB peak with a 180° phase drop and no anti-resonance in front of it.
//!
//! # Controller
//!
//! ```text
//! C(s) = K · (1 + ωi/s) · (1 + s/ωz)/(1 + s/ωp) · N(s) · 1/(1 + s/ωl)
//! N(s) = (s² + 2ζz·ωn·s + ωn²)/(s² + 2ζp·ωn·s + ωn²)
//! ```
//!
//! * the PI `(1 + ωi/s)` removes the steady-state error to constant load torques;
//! * the lead supplies the phase that the plant (≈ −175° at 30 rad/s: integrator plus
//!   rigid-body pole) lacks, with its maximum placed at the crossover;
//! * the notch `N` at `ωn` and the optional low-pass keep the resonance peak well below
//!   0 dB (gain stabilisation), so a wrong stiffness or inertia cannot destabilise it
//!   through its phase.
//!
//! [`design_contact_controller`] derives every number from the plant and a
//! [`ContactDesignSpec`]: `ωi = ωc/integral_ratio`; the notch, the low-pass and the PI are
//! fixed first; the phase they, the plant and the zero-order hold leave at `ωc` gives the
//! lead `φ` needed for the phase margin, hence `α = (1 + sin φ)/(1 − sin φ)`,
//! `ωz = ωc/√α`, `ωp = ωc·√α`; finally `K` makes `|L(jωc)| = 1`. All of this is done on
//! the *discrete* controller, so the crossover and the phase margin come out exactly as
//! specified (see [`margins`]).
//!
//! # Discretisation
//!
//! Tustin (`s = (2/Ts)·(1 − z⁻¹)/(1 + z⁻¹)`) at the control period; the notch section is
//! prewarped at `ωn`, so its bottom sits exactly on the resonance. The controller runs as a
//! cascade of sections in transposed direct form II: gain, trapezoidal integrator (PI),
//! first-order lead, notch biquad, first-order low-pass. [`LinearController::update`] is a
//! fixed sequence of `f64` multiplications and additions, so it is bit-for-bit
//! deterministic on every IEEE-754 machine.

use std::f64::consts::PI;
use std::ops::{Add, Div, Mul, Sub};

use crate::params::{ParamError, PlantParams};

/// Default control period Ts, s: docs/architecture.md §3 (1 ms).
pub const DEFAULT_PERIOD_S: f64 = 1e-3;

/// Largest phase a single lead stage is allowed to provide, degrees.
///
/// At 75° the lead ratio is α ≈ 58: the lead's high-frequency gain is 35 dB above its
/// low-frequency gain (17.6 dB above its gain at the crossover). Beyond that one lead stage
/// amplifies encoder noise and the resonance more than it helps, and the specification
/// should be relaxed instead. (The default design needs ≈ 62°, α ≈ 16.6.)
pub const MAX_LEAD_DEG: f64 = 75.0;

/// Lower edge of the resonance band, as a fraction of the plant's contact resonance ωn.
///
/// 0.7·ωn…1.4·ωn covers the resonance of a plant whose stiffness is 0.49…1.96 times the
/// nominal one, or whose inertias are 0.51…2.0 times nominal (ωn ∝ √(k/J)): more than the
/// ±30 % the design must tolerate (resonance moved by −16 %…+20 %).
pub const RESONANCE_BAND_LOW: f64 = 0.7;

/// Upper edge of the resonance band, as a multiple of the contact resonance ωn
/// (see [`RESONANCE_BAND_LOW`]).
pub const RESONANCE_BAND_HIGH: f64 = 1.4;

/// Lowest frequency of the margin grid, rad/s.
pub const MARGIN_GRID_MIN_RAD_S: f64 = 0.1;

/// Number of log-spaced points of the margin grid between [`MARGIN_GRID_MIN_RAD_S`] and
/// π/Ts. With Ts = 1 ms this is a spacing of 0.05 %, i.e. 0.13 rad/s at 259 rad/s, some
/// fifty points across the resonance's half-power bandwidth (2ζωn ≈ 6.7 rad/s).
pub const MARGIN_GRID_POINTS: usize = 20_000;

/// Number of `f64` values in a [`LinearController`] snapshot.
///
/// Layout: `[integrator, lead, notch s1, notch s2, low-pass, last output, 0, 0]`; the last
/// two slots are spare (written as zero, ignored on restore).
pub const SNAPSHOT_LEN: usize = 8;

// ---------------------------------------------------------------------------------------
// Complex arithmetic (private, tiny).
// ---------------------------------------------------------------------------------------

/// A complex number; just enough arithmetic for frequency responses.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cx {
    re: f64,
    im: f64,
}

impl Cx {
    const ONE: Cx = Cx { re: 1.0, im: 0.0 };

    fn new(re: f64, im: f64) -> Cx {
        Cx { re, im }
    }

    /// `e^{jθ}`.
    fn cis(theta: f64) -> Cx {
        Cx::new(theta.cos(), theta.sin())
    }

    fn scale(self, a: f64) -> Cx {
        Cx::new(self.re * a, self.im * a)
    }

    fn abs(self) -> f64 {
        self.re.hypot(self.im)
    }

    /// Principal argument, rad, in (−π, π].
    fn arg(self) -> f64 {
        self.im.atan2(self.re)
    }

    fn pair(self) -> (f64, f64) {
        (self.re, self.im)
    }
}

impl Add for Cx {
    type Output = Cx;
    fn add(self, o: Cx) -> Cx {
        Cx::new(self.re + o.re, self.im + o.im)
    }
}

impl Sub for Cx {
    type Output = Cx;
    fn sub(self, o: Cx) -> Cx {
        Cx::new(self.re - o.re, self.im - o.im)
    }
}

impl Mul for Cx {
    type Output = Cx;
    fn mul(self, o: Cx) -> Cx {
        Cx::new(self.re * o.re - self.im * o.im, self.re * o.im + self.im * o.re)
    }
}

impl Div for Cx {
    type Output = Cx;
    fn div(self, o: Cx) -> Cx {
        let d = o.re * o.re + o.im * o.im;
        Cx::new((self.re * o.re + self.im * o.im) / d, (self.im * o.re - self.re * o.im) / d)
    }
}

// ---------------------------------------------------------------------------------------
// Specification, design, errors.
// ---------------------------------------------------------------------------------------

/// What the contact-mode loop should achieve; the input of [`design_contact_controller`].
///
/// In configuration files every field is optional (missing ones take the
/// [`Default`] value) and unknown keys are rejected (docs/architecture.md §6).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactDesignSpec {
    /// Gain-crossover frequency ωc, rad/s: where `|L(jω)| = 1`. Sets the bandwidth.
    pub crossover_rad_s: f64,
    /// Phase margin at ωc, degrees, in (0, 90): `180° + arg L(jωc)`.
    pub phase_margin_deg: f64,
    /// ωc/ωi: how far below the crossover the PI zero ωi sits (> 1). The PI costs
    /// `atan(1/ratio)` of phase at ωc.
    pub integral_ratio: f64,
    /// Damping ratio ζz of the notch zeros (≥ 0, < `notch_zeta_pole`). The notch depth at
    /// ωn is ζz/ζp.
    pub notch_zeta_zero: f64,
    /// Damping ratio ζp of the notch poles (> 0). Sets the notch width, and its phase lag
    /// at the crossover (≈ `atan(2ζp·(ωc/ωn))`).
    pub notch_zeta_pole: f64,
    /// Low-pass pole as a multiple of the contact resonance ωn (pole at `ratio·ωn`);
    /// 0 = no low-pass.
    pub lowpass_ratio: f64,
    /// Add the rigid-body reference feedforward (Jm+Jl)·θ̈r + (cm+cl)·θ̇r to the
    /// feedback (a two-degree-of-freedom design; not part of the loop gain).
    pub feedforward: bool,
    /// During the compensator's deceleration (eq. 13) follow the applied torque, so the
    /// return to this controller (eq. 25) is bumpless.
    pub bumpless_return: bool,
}

impl Default for ContactDesignSpec {
    /// The design docs/architecture.md §4 asks for, for the plant of eq. (28):
    ///
    /// * `crossover_rad_s = 30`: docs/architecture.md §4. It is 8.6× below the 259 rad/s resonance, so
    ///   the rigid-body roll-off (−40 dB/decade) buys ≈ 37 dB before the resonance peak
    ///   (+32 dB at ζ ≈ 0.013), and 30× above the 1 rad/s of the nominal 0.16 Hz reference.
    /// * `phase_margin_deg = 50`: the contract asks for ≥ 45°; 5° of head room for
    ///   the plant/model mismatch (step overshoot ≈ 25 % with the PI zero).
    /// * `integral_ratio = 10`: the classic PI placement, a decade below crossover; it
    ///   costs atan(0.1) = 5.7° at ωc. (The PI zero, 3 rad/s, sits next to the rigid-body
    ///   pole, 2.7 rad/s; for the nominal plant the lead zero keeps the low-frequency
    ///   phase above −180°. With both inertias 30 % higher the pole drops to 2.05 rad/s
    ///   and the loop becomes conditionally stable below 1.3 rad/s, where |L| ≈ +42 dB:
    ///   harmless; a ratio ≥ 12 (ωi ≤ 2.5 rad/s) avoids it at the cost of slower integral action.)
    /// * `notch_zeta_pole = 0.7`: a wide notch. A ±30 % stiffness error moves the resonance
    ///   by −16 %…+14 %; there the notch still takes off ≥ 10 dB, which keeps the moved
    ///   peak below −7 dB. The price is ≈ 9° of lag at ωc, which the lead recovers.
    /// * `notch_zeta_zero = 0.05`: depth ζz/ζp = 1/14 (−23 dB) on the nominal resonance, which
    ///   puts the nominal peak near −20 dB; about 4× the plant's own damping, so the bottom
    ///   is broader than the peak it cancels. A deeper notch only helps exactly at ωn.
    /// * `lowpass_ratio = 3`: a pole at 3·ωn ≈ 780 rad/s caps the lead's high-frequency
    ///   gain (encoder noise, torque chatter) and adds roll-off above the resonance for a
    ///   stiffer plant, for ≈ 2° of lag at ωc.
    fn default() -> Self {
        Self {
            crossover_rad_s: 30.0,
            phase_margin_deg: 50.0,
            integral_ratio: 10.0,
            notch_zeta_zero: 0.05,
            notch_zeta_pole: 0.7,
            lowpass_ratio: 3.0,
            feedforward: true,
            bumpless_return: true,
        }
    }
}

/// A designed contact-mode controller: every parameter of
/// `C(s) = K·(1 + ωi/s)·(1 + s/ωz)/(1 + s/ωp)·N(s)·1/(1 + s/ωl)` and the period it is
/// discretised at. Produced by [`design_contact_controller`], consumed by
/// [`LinearController::new`], [`controller_response`], [`margins`] and [`bode`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ContactDesign {
    /// Overall gain K, N·m/rad. All other sections have unit DC gain, so K is also the
    /// proportional gain of the non-integral path ([`LinearController::proportional_gain`]).
    pub gain: f64,
    /// PI zero ωi, rad/s: `1 + ωi/s`. ωi = ωc/`integral_ratio`.
    pub integral_rad_s: f64,
    /// Lead zero ωz, rad/s. ωz = ωc/√α. Equal to `lead_pole_rad_s` when no lead is needed.
    pub lead_zero_rad_s: f64,
    /// Lead pole ωp, rad/s. ωp = ωc·√α, α = (1 + sin φ)/(1 − sin φ).
    pub lead_pole_rad_s: f64,
    /// Notch centre ωn, rad/s: the plant's contact resonance √(k·(1/Jm + 1/Jl)).
    pub notch_rad_s: f64,
    /// Notch zero damping ζz.
    pub notch_zeta_zero: f64,
    /// Notch pole damping ζp.
    pub notch_zeta_pole: f64,
    /// Low-pass pole ωl, rad/s; 0 = no low-pass.
    pub lowpass_rad_s: f64,
    /// Control period Ts, s, the controller is discretised at.
    pub period_s: f64,
}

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

/// Why a contact-mode design could not be made. Every variant names the offending value
/// with the field name used in configuration files.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    /// The plant parameters are not physical (eq. (28) ranges).
    #[error(transparent)]
    Plant(#[from] ParamError),
    /// The control period is not a finite positive number.
    #[error("period_s = {value} is invalid: must be a finite number > 0 (seconds)")]
    Period {
        /// The offending period, s.
        value: f64,
    },
    /// The crossover is NaN, infinite or not positive.
    #[error("crossover_rad_s = {value} is invalid: must be a finite number > 0 (rad/s)")]
    Crossover {
        /// The offending crossover, rad/s.
        value: f64,
    },
    /// The crossover is at or above the Nyquist frequency π/Ts.
    #[error(
        "crossover_rad_s = {value} rad/s is at or above the Nyquist frequency π/Ts = {nyquist_rad_s} rad/s"
    )]
    CrossoverAboveNyquist {
        /// The offending crossover, rad/s.
        value: f64,
        /// π/Ts, rad/s.
        nyquist_rad_s: f64,
    },
    /// The crossover is at or above the contact resonance: this structure gain-stabilises
    /// the resonance and so needs ωc < ωn.
    #[error(
        "crossover_rad_s = {value} rad/s is at or above the contact resonance ωn = {resonance_rad_s} rad/s; the design needs ωc < ωn"
    )]
    CrossoverAboveResonance {
        /// The offending crossover, rad/s.
        value: f64,
        /// The plant's contact resonance ωn, rad/s.
        resonance_rad_s: f64,
    },
    /// The phase margin is not strictly between 0° and 90°.
    #[error("phase_margin_deg = {value} is invalid: must lie strictly between 0 and 90 (degrees)")]
    PhaseMargin {
        /// The offending phase margin, degrees.
        value: f64,
    },
    /// The integral ratio is not a finite number > 1.
    #[error(
        "integral_ratio = {value} is invalid: must be a finite number > 1 (PI zero ωc/ratio below the crossover)"
    )]
    IntegralRatio {
        /// The offending ratio.
        value: f64,
    },
    /// A notch damping ratio is NaN, infinite or out of range.
    #[error("{name} = {value} is invalid: {reason}")]
    NotchDamping {
        /// `notch_zeta_zero` or `notch_zeta_pole`.
        name: &'static str,
        /// The offending damping ratio.
        value: f64,
        /// What a valid value looks like.
        reason: &'static str,
    },
    /// ζz ≥ ζp: the "notch" would not attenuate.
    #[error(
        "notch_zeta_zero = {zeta_zero} must be smaller than notch_zeta_pole = {zeta_pole} for the notch to attenuate"
    )]
    NotchNotAttenuating {
        /// ζz.
        zeta_zero: f64,
        /// ζp.
        zeta_pole: f64,
    },
    /// The contact resonance is at or above π/Ts, so no discrete notch can reach it.
    #[error(
        "the contact resonance ωn = {value} rad/s is at or above the Nyquist frequency π/Ts = {nyquist_rad_s} rad/s; shorten period_s"
    )]
    ResonanceAboveNyquist {
        /// The plant's contact resonance ωn, rad/s.
        value: f64,
        /// π/Ts, rad/s.
        nyquist_rad_s: f64,
    },
    /// The low-pass ratio is NaN, infinite or negative.
    #[error("lowpass_ratio = {value} is invalid: must be a finite number >= 0 (0 = no low-pass)")]
    LowpassRatio {
        /// The offending ratio.
        value: f64,
    },
    /// The low-pass pole would sit at or below the crossover.
    #[error(
        "lowpass_ratio = {value} puts the low-pass pole at {pole_rad_s} rad/s, not above crossover_rad_s = {crossover_rad_s} rad/s"
    )]
    LowpassBelowCrossover {
        /// The offending ratio.
        value: f64,
        /// ratio·ωn, rad/s.
        pole_rad_s: f64,
        /// The crossover, rad/s.
        crossover_rad_s: f64,
    },
    /// Meeting the phase margin at this crossover needs more lead than one stage gives.
    #[error(
        "phase_margin_deg = {phase_margin_deg} at crossover_rad_s = {crossover_rad_s} needs {required_deg}° of phase lead, more than one lead stage gives ({max_deg}°); lower crossover_rad_s or phase_margin_deg"
    )]
    LeadTooLarge {
        /// The requested phase margin, degrees.
        phase_margin_deg: f64,
        /// The requested crossover, rad/s.
        crossover_rad_s: f64,
        /// The lead the loop would need at the crossover, degrees.
        required_deg: f64,
        /// [`MAX_LEAD_DEG`] (as realised by the discrete lead), degrees.
        max_deg: f64,
    },
    /// The loop gain at the crossover is zero or not finite, so no gain K can set it to 1.
    #[error(
        "the uncompensated loop gain at crossover_rad_s = {crossover_rad_s} is {loop_gain}; no finite gain puts the crossover there"
    )]
    GainUndefined {
        /// The requested crossover, rad/s.
        crossover_rad_s: f64,
        /// `|L(jωc)|` with K = 1.
        loop_gain: f64,
    },
}

/// Contact resonance of the plant, rad/s: `ωn = √(k·(1/Jm + 1/Jl))`, the undamped
/// natural frequency of the two inertias on the tooth stiffness (the quadratic factor of
/// eq. (8)). ≈ 258.8 rad/s (41.2 Hz) for eq. (28).
pub fn contact_resonance_rad_s(plant: &PlantParams) -> f64 {
    (plant.k * (1.0 / plant.jm + 1.0 / plant.jl)).sqrt()
}

/// Designs the contact-mode controller for `plant` (eq. (7)) by the Bode method (§3.2) and
/// discretises it at `period_s` (Tustin).
///
/// Steps, all on the discrete controller with the zero-order-hold delay so that what is
/// designed is what runs:
///
/// 1. validate the plant (eq. (28) ranges), the period and the spec;
/// 2. notch at `ωn = √(k(1/Jm + 1/Jl))` with the spec's ζz, ζp; low-pass at
///    `lowpass_ratio·ωn`; PI zero `ωi = ωc/integral_ratio`;
/// 3. the phase of plant × PI × notch × low-pass × `e^{−jωTs/2}` at ωc gives the lead
///    needed for the phase margin; with `α = (1 + sin φ)/(1 − sin φ)`, `ωz = ωc/√α`,
///    `ωp = ωc·√α` (maximum lead at ωc). Tustin shifts the discrete lead's maximum a little,
///    so `φ` is solved (bisection) such that the *discrete* lead gives the needed phase
///    exactly. If no lead is needed, the lead is the identity (`ωz = ωp = ωc`) and the
///    phase margin exceeds the target;
/// 4. `K = 1/|L(jωc)|` with K = 1, so the crossover is at ωc.
///
/// # Errors
/// A [`DesignError`] naming the offending value when the plant or the spec is invalid, or
/// when the spec cannot be met by this structure (crossover above the resonance, more than
/// [`MAX_LEAD_DEG`] of lead needed).
pub fn design_contact_controller(
    plant: &PlantParams,
    spec: &ContactDesignSpec,
    period_s: f64,
) -> Result<ContactDesign, DesignError> {
    plant.validate()?;
    if !(period_s.is_finite() && period_s > 0.0) {
        return Err(DesignError::Period { value: period_s });
    }
    let nyquist = PI / period_s;
    let wc = spec.crossover_rad_s;
    if !(wc.is_finite() && wc > 0.0) {
        return Err(DesignError::Crossover { value: wc });
    }
    if wc >= nyquist {
        return Err(DesignError::CrossoverAboveNyquist { value: wc, nyquist_rad_s: nyquist });
    }
    let pm = spec.phase_margin_deg;
    if !(pm.is_finite() && pm > 0.0 && pm < 90.0) {
        return Err(DesignError::PhaseMargin { value: pm });
    }
    let ratio = spec.integral_ratio;
    if !(ratio.is_finite() && ratio > 1.0) {
        return Err(DesignError::IntegralRatio { value: ratio });
    }
    let (zz, zp) = (spec.notch_zeta_zero, spec.notch_zeta_pole);
    if !(zz.is_finite() && zz >= 0.0) {
        return Err(DesignError::NotchDamping {
            name: "notch_zeta_zero",
            value: zz,
            reason: "must be a finite number >= 0",
        });
    }
    if !(zp.is_finite() && zp > 0.0) {
        return Err(DesignError::NotchDamping {
            name: "notch_zeta_pole",
            value: zp,
            reason: "must be a finite number > 0",
        });
    }
    if zz >= zp {
        return Err(DesignError::NotchNotAttenuating { zeta_zero: zz, zeta_pole: zp });
    }
    let lr = spec.lowpass_ratio;
    if !(lr.is_finite() && lr >= 0.0) {
        return Err(DesignError::LowpassRatio { value: lr });
    }
    let wn = contact_resonance_rad_s(plant);
    if wn.is_nan() || wn >= nyquist {
        return Err(DesignError::ResonanceAboveNyquist { value: wn, nyquist_rad_s: nyquist });
    }
    if wc >= wn {
        return Err(DesignError::CrossoverAboveResonance { value: wc, resonance_rad_s: wn });
    }
    let wl = lr * wn;
    if lr > 0.0 && wl <= wc {
        return Err(DesignError::LowpassBelowCrossover {
            value: lr,
            pole_rad_s: wl,
            crossover_rad_s: wc,
        });
    }

    // Everything but the lead and the gain.
    let mut design = ContactDesign {
        gain: 1.0,
        integral_rad_s: wc / ratio,
        lead_zero_rad_s: wc,
        lead_pole_rad_s: wc,
        notch_rad_s: wn,
        notch_zeta_zero: zz,
        notch_zeta_pole: zp,
        lowpass_rad_s: wl,
        period_s,
    };
    let base_phase = loop_phase_rad(plant, &design, wc);
    let required = (-PI + pm.to_radians()) - base_phase;

    if required > 0.0 {
        let lead_phase = |phi: f64| {
            let (wz, wp) = lead_corners(wc, phi);
            FirstOrder::tustin(Some(wz), wp, period_s).response(wc, period_s).arg()
        };
        let max = MAX_LEAD_DEG.to_radians();
        let max_realised = lead_phase(max);
        if required.is_nan() || required > max_realised {
            return Err(DesignError::LeadTooLarge {
                phase_margin_deg: pm,
                crossover_rad_s: wc,
                required_deg: required.to_degrees(),
                max_deg: max_realised.to_degrees(),
            });
        }
        // The discrete lead's phase at ωc grows monotonically with φ: bisect.
        let (mut lo, mut hi) = (0.0_f64, max);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if lead_phase(mid) < required {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let (wz, wp) = lead_corners(wc, 0.5 * (lo + hi));
        design.lead_zero_rad_s = wz;
        design.lead_pole_rad_s = wp;
    }

    let loop_gain = loop_cx(plant, &design, wc).abs();
    if !(loop_gain.is_finite() && loop_gain > 0.0) {
        return Err(DesignError::GainUndefined { crossover_rad_s: wc, loop_gain });
    }
    design.gain = 1.0 / loop_gain;
    Ok(design)
}

/// Lead corners for a maximum lead `phi` (rad) at `wc`: α = (1 + sin φ)/(1 − sin φ),
/// ωz = ωc/√α, ωp = ωc·√α.
fn lead_corners(wc: f64, phi: f64) -> (f64, f64) {
    let s = phi.sin();
    let alpha = (1.0 + s) / (1.0 - s);
    let r = alpha.sqrt();
    (wc / r, wc * r)
}

// ---------------------------------------------------------------------------------------
// Frequency responses.
// ---------------------------------------------------------------------------------------

/// `p(jω)` where `d(s) = s·p(s)`, eq. (8).
fn plant_p(plant: &PlantParams, w: f64) -> Cx {
    let PlantParams { jm, cm, jl, cl, k, c, .. } = *plant;
    let a3 = jm * jl;
    let a2 = cl * jm + c * jm + jl * cm + c * jl;
    let a1 = jm * k + cm * cl + cm * c + cl * c + jl * k;
    let a0 = cm * k + cl * k;
    let w2 = w * w;
    Cx::new(a0 - a2 * w2, w * (a1 - a3 * w2))
}

fn plant_cx(plant: &PlantParams, w: f64) -> Cx {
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
fn plant_phase_rad(plant: &PlantParams, w: f64) -> f64 {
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
    plant_cx(plant, w).pair()
}

/// `(re, im)` of the discrete controller `C_d(e^{jωTs})`, N·m/rad, at `w` rad/s, computed
/// from the very coefficients [`LinearController`] runs (Ts = `design.period_s`).
pub fn controller_response(design: &ContactDesign, w: f64) -> (f64, f64) {
    Sections::new(design).response(w).pair()
}

/// `(re, im)` of the loop `L(jω) = C_d(e^{jωTs})·G(jω)·e^{−jωTs/2}`: discrete controller,
/// continuous plant eq. (7), and the half-sample delay by which the zero-order hold lags
/// (dimensionless).
pub fn loop_response(plant: &PlantParams, design: &ContactDesign, w: f64) -> (f64, f64) {
    loop_cx(plant, design, w).pair()
}

fn loop_cx(plant: &PlantParams, design: &ContactDesign, w: f64) -> Cx {
    loop_cx_with(plant, &Sections::new(design), w)
}

fn loop_cx_with(plant: &PlantParams, sections: &Sections, w: f64) -> Cx {
    sections.response(w) * plant_cx(plant, w) * Cx::cis(-0.5 * w * sections.ts)
}

/// Unwrapped loop phase, rad: plant phase + controller phase − ωTs/2.
fn loop_phase_rad(plant: &PlantParams, design: &ContactDesign, w: f64) -> f64 {
    let s = Sections::new(design);
    plant_phase_rad(plant, w) + s.phase_rad(w) - 0.5 * w * s.ts
}

// ---------------------------------------------------------------------------------------
// Margins and Bode.
// ---------------------------------------------------------------------------------------

/// Wraps an angle in degrees into (−180, 180].
fn wrap_deg(a: f64) -> f64 {
    let mut x = a % 360.0;
    if x > 180.0 {
        x -= 360.0;
    } else if x <= -180.0 {
        x += 360.0;
    }
    x
}

/// Bisection on a sign change of `f` between `a` and `b` (geometric midpoints, rad/s).
fn bisect(mut a: f64, mut b: f64, f: impl Fn(f64) -> f64) -> f64 {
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
    let sections = Sections::new(design);
    let nyquist = PI / design.period_s;
    let mut out = Margins::NONE;
    if !(nyquist.is_finite() && nyquist > MARGIN_GRID_MIN_RAD_S) {
        return out;
    }
    let l = |w: f64| loop_cx_with(plant, &sections, w);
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
        if (la.abs() > 1.0) != (lb.abs() > 1.0) {
            let w = bisect(wa, wb, |w| l(w).abs().ln());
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
                let gm = -20.0 * lw.abs().log10();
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
            if w >= lo && w <= hi && best.is_none_or(|(_, g)| lw.abs() > g) {
                best = Some((i, lw.abs()));
            }
        }
        // Golden-section refinement between the neighbours of the best grid point.
        let (mut a, mut b) = match best {
            Some((i, _)) => {
                (grid[i.saturating_sub(1)].0.max(lo), grid[(i + 1).min(n - 1)].0.min(hi))
            }
            None => (lo, hi),
        };
        let g = |w: f64| l(w).abs();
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
                plant_db: 20.0 * g.abs().log10(),
                plant_deg,
                controller_db: 20.0 * c.abs().log10(),
                controller_deg,
                loop_db: 20.0 * l.abs().log10(),
                loop_deg: plant_deg + controller_deg - (0.5 * w * sections.ts).to_degrees(),
            }
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Discrete sections.
// ---------------------------------------------------------------------------------------

/// First-order section `(b0 + b1 z⁻¹)/(1 + a1 z⁻¹)`, transposed direct form II.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FirstOrder {
    b0: f64,
    b1: f64,
    a1: f64,
}

impl FirstOrder {
    const IDENTITY: FirstOrder = FirstOrder { b0: 1.0, b1: 0.0, a1: 0.0 };

    /// Tustin image of `(1 + s/zero)/(1 + s/pole)` (`zero = None`: `1/(1 + s/pole)`).
    fn tustin(zero: Option<f64>, pole: f64, ts: f64) -> FirstOrder {
        let c = 2.0 / ts;
        let a0 = 1.0 + c / pole;
        let (n0, n1) = match zero {
            Some(z) => (1.0 + c / z, 1.0 - c / z),
            None => (1.0, 1.0),
        };
        FirstOrder { b0: n0 / a0, b1: n1 / a0, a1: (1.0 - c / pole) / a0 }
    }

    fn response(&self, w: f64, ts: f64) -> Cx {
        let q = Cx::cis(-w * ts);
        (Cx::new(self.b0, 0.0) + q.scale(self.b1)) / (Cx::ONE + q.scale(self.a1))
    }

    fn dc(&self) -> f64 {
        (self.b0 + self.b1) / (1.0 + self.a1)
    }

    /// One sample: returns (output, new state).
    #[inline]
    fn step(&self, x: f64, s: f64) -> (f64, f64) {
        let y = self.b0 * x + s;
        (y, self.b1 * x - self.a1 * y)
    }

    /// The state of the section after a long constant input `v` (output `v`: unit DC gain).
    fn steady(&self, v: f64) -> f64 {
        (self.b1 - self.a1) * v
    }
}

/// Biquad `(b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²)`, transposed direct form II.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Biquad {
    b0: f64,
    b1: f64,
    b2: f64,
    a1: f64,
    a2: f64,
}

impl Biquad {
    const IDENTITY: Biquad = Biquad { b0: 1.0, b1: 0.0, b2: 0.0, a1: 0.0, a2: 0.0 };

    /// Tustin image of the notch `(s² + 2ζz·ωn·s + ωn²)/(s² + 2ζp·ωn·s + ωn²)`, prewarped
    /// at ωn: `s = (ωn/t)·(1 − z⁻¹)/(1 + z⁻¹)`, `t = tan(ωn·Ts/2)`, so that the discrete
    /// notch has its bottom exactly at ωn.
    fn notch(wn: f64, zeta_zero: f64, zeta_pole: f64, ts: f64) -> Biquad {
        let t = (0.5 * wn * ts).tan();
        let t2 = t * t;
        let a0 = 1.0 + 2.0 * zeta_pole * t + t2;
        Biquad {
            b0: (1.0 + 2.0 * zeta_zero * t + t2) / a0,
            b1: 2.0 * (t2 - 1.0) / a0,
            b2: (1.0 - 2.0 * zeta_zero * t + t2) / a0,
            a1: 2.0 * (t2 - 1.0) / a0,
            a2: (1.0 - 2.0 * zeta_pole * t + t2) / a0,
        }
    }

    fn response(&self, w: f64, ts: f64) -> Cx {
        let q = Cx::cis(-w * ts);
        let q2 = q * q;
        (Cx::new(self.b0, 0.0) + q.scale(self.b1) + q2.scale(self.b2))
            / (Cx::ONE + q.scale(self.a1) + q2.scale(self.a2))
    }

    fn dc(&self) -> f64 {
        (self.b0 + self.b1 + self.b2) / (1.0 + self.a1 + self.a2)
    }

    /// One sample: returns (output, new s1, new s2).
    #[inline]
    fn step(&self, x: f64, s1: f64, s2: f64) -> (f64, f64, f64) {
        let y = self.b0 * x + s1;
        (y, self.b1 * x - self.a1 * y + s2, self.b2 * x - self.a2 * y)
    }

    /// The states after a long constant input `v` (output `v`: unit DC gain).
    fn steady(&self, v: f64) -> (f64, f64) {
        let s2 = (self.b2 - self.a2) * v;
        ((self.b1 - self.a1) * v + s2, s2)
    }
}

/// The coefficients of the whole cascade, shared by the real-time controller and the
/// frequency-response functions so the two can never disagree.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sections {
    /// Overall gain K.
    k: f64,
    /// Trapezoidal integrator gain ωi·Ts/2: `g·(1 + z⁻¹)/(1 − z⁻¹)`.
    g_int: f64,
    lead: FirstOrder,
    notch: Biquad,
    lowpass: FirstOrder,
    ts: f64,
}

impl Sections {
    /// Builds the sections. Degenerate entries give identity sections rather than NaNs:
    /// ωi ≤ 0 → no integrator, ωz = ωp or either ≤ 0 → no lead, ωn ≤ 0 or ≥ π/Ts → no
    /// notch, ωl ≤ 0 → no low-pass.
    fn new(d: &ContactDesign) -> Sections {
        let ts = d.period_s;
        let pos = |x: f64| x.is_finite() && x > 0.0;
        let g_int = if pos(d.integral_rad_s) { 0.5 * d.integral_rad_s * ts } else { 0.0 };
        let lead = if pos(d.lead_zero_rad_s)
            && pos(d.lead_pole_rad_s)
            && d.lead_zero_rad_s != d.lead_pole_rad_s
        {
            FirstOrder::tustin(Some(d.lead_zero_rad_s), d.lead_pole_rad_s, ts)
        } else {
            FirstOrder::IDENTITY
        };
        let notch = if pos(d.notch_rad_s)
            && d.notch_rad_s * ts < PI
            && d.notch_zeta_zero.is_finite()
            && d.notch_zeta_zero >= 0.0
            && pos(d.notch_zeta_pole)
        {
            Biquad::notch(d.notch_rad_s, d.notch_zeta_zero, d.notch_zeta_pole, ts)
        } else {
            Biquad::IDENTITY
        };
        let lowpass = if pos(d.lowpass_rad_s) {
            FirstOrder::tustin(None, d.lowpass_rad_s, ts)
        } else {
            FirstOrder::IDENTITY
        };
        Sections { k: d.gain, g_int, lead, notch, lowpass, ts }
    }

    /// PI section `1 + g·(1 + z⁻¹)/(1 − z⁻¹)` at `z = e^{jωTs}`; equals `1 − j·g·cot(ωTs/2)`.
    fn pi_response(&self, w: f64) -> Cx {
        let q = Cx::cis(-w * self.ts);
        Cx::ONE + (Cx::ONE + q).scale(self.g_int) / (Cx::ONE - q)
    }

    fn response(&self, w: f64) -> Cx {
        let c = self.pi_response(w)
            * self.lead.response(w, self.ts)
            * self.notch.response(w, self.ts)
            * self.lowpass.response(w, self.ts);
        c.scale(self.k)
    }

    /// Unwrapped phase, rad: each section's phase stays inside (−90°, 90°) (PI: real part
    /// 1; lead, low-pass, notch: images of continuous sections with real poles/zeros or a
    /// notch), so the sum of principal arguments is continuous.
    fn phase_rad(&self, w: f64) -> f64 {
        let k = if self.k < 0.0 { PI } else { 0.0 };
        k + self.pi_response(w).arg()
            + self.lead.response(w, self.ts).arg()
            + self.notch.response(w, self.ts).arg()
            + self.lowpass.response(w, self.ts).arg()
    }
}

// ---------------------------------------------------------------------------------------
// Real-time controller.
// ---------------------------------------------------------------------------------------

/// Discrete contact controller, the thing that runs every tick.
///
/// `error → ×K → PI (trapezoidal integrator) → lead → notch → low-pass → torque`, each
/// section in transposed direct form II (states in N·m, because the gain comes first: the
/// integrator state is the integral torque, convenient for bumpless hand-over).
///
/// [`update`](Self::update) is allocation-free, lock-free, panic-free and bit-for-bit
/// deterministic. A non-finite error sample is ignored: the state is left untouched and the
/// previous output is returned again; the same happens if a (finite but absurdly large)
/// input would overflow any state to ±inf/NaN. So the state is never poisoned and the next
/// finite sample continues as if the bad one had not arrived.
#[derive(Debug, Clone)]
pub struct LinearController {
    sections: Sections,
    /// TDF-II integrator state: integrator output of the last tick plus `g·x` of that tick.
    integ: f64,
    lead: f64,
    notch: [f64; 2],
    lowpass: f64,
    last: f64,
}

impl LinearController {
    /// Builds the controller for `design` (normally from [`design_contact_controller`]), all
    /// states zero. Degenerate design entries give identity sections (see the field docs of
    /// [`ContactDesign`]); a non-finite gain or period gives a controller that outputs 0.
    pub fn new(design: &ContactDesign) -> LinearController {
        LinearController {
            sections: Sections::new(design),
            integ: 0.0,
            lead: 0.0,
            notch: [0.0; 2],
            lowpass: 0.0,
            last: 0.0,
        }
    }

    /// One control tick: `error_rad = θr − θl` (rad) in, motor torque (N·m) out, to be held
    /// over the coming period. Non-finite input: ignored, previous output returned.
    pub fn update(&mut self, error_rad: f64) -> f64 {
        self.step(error_rad, false)
    }

    /// Like [`update`](Self::update) but with the PI integrator held: its state is not
    /// advanced and it contributes its stored value (the integral up to the previous tick
    /// plus half that tick's trapezoid) unchanged. The lead, notch and low-pass still run.
    /// Used by the `pi-p` baseline inside the gap (docs/architecture.md §4: P only, integrator frozen).
    pub fn update_integrator_frozen(&mut self, error_rad: f64) -> f64 {
        self.step(error_rad, true)
    }

    #[inline]
    fn step(&mut self, e: f64, frozen: bool) -> f64 {
        if !e.is_finite() {
            return self.last;
        }
        let s = &self.sections;
        let x = s.k * e;
        let (yi, integ) = if frozen {
            (self.integ, self.integ)
        } else {
            let yi = s.g_int * x + self.integ;
            (yi, s.g_int * x + yi)
        };
        let (v, lead) = s.lead.step(x + yi, self.lead);
        let (v, n1, n2) = s.notch.step(v, self.notch[0], self.notch[1]);
        let (u, lowpass) = s.lowpass.step(v, self.lowpass);
        if u.is_finite()
            && integ.is_finite()
            && lead.is_finite()
            && n1.is_finite()
            && n2.is_finite()
            && lowpass.is_finite()
        {
            self.integ = integ;
            self.lead = lead;
            self.notch = [n1, n2];
            self.lowpass = lowpass;
            self.last = u;
            u
        } else {
            self.last
        }
    }

    /// DC gain of the non-integral path, N·m/rad: K times the DC gains of lead, notch and
    /// low-pass (each 1 by construction, so this is K up to rounding). The `pi-p` baseline's
    /// P gain.
    pub fn proportional_gain(&self) -> f64 {
        let s = &self.sections;
        s.k * s.lead.dc() * s.notch.dc() * s.lowpass.dc()
    }

    /// The full internal state, layout in [`SNAPSHOT_LEN`]. Restoring it (into a
    /// controller built from the same design) reproduces the following outputs bit for bit.
    pub fn snapshot(&self) -> [f64; SNAPSHOT_LEN] {
        [self.integ, self.lead, self.notch[0], self.notch[1], self.lowpass, self.last, 0.0, 0.0]
    }

    /// Loads a state produced by [`snapshot`](Self::snapshot). Non-finite entries are
    /// replaced by 0 so a corrupted snapshot cannot poison the controller; the spare slots
    /// are ignored.
    pub fn restore(&mut self, s: &[f64; SNAPSHOT_LEN]) {
        let f = |x: f64| if x.is_finite() { x } else { 0.0 };
        self.integ = f(s[0]);
        self.lead = f(s[1]);
        self.notch = [f(s[2]), f(s[3])];
        self.lowpass = f(s[4]);
        self.last = f(s[5]);
    }

    /// Bumpless start: puts the controller in the steady state in which it outputs
    /// `torque_nm` for a constant `error_rad`, so its next [`update`](Self::update) with
    /// that error returns `torque_nm` (up to rounding). This is how a controller takes
    /// over from another law without a torque step.
    pub fn start_at(&mut self, torque_nm: f64, error_rad: f64) {
        if !(torque_nm.is_finite() && error_rad.is_finite()) {
            return;
        }
        let s = &self.sections;
        let x = s.k * error_rad;
        // Chain input x + yi = T with yi = g·x + integ on the next tick.
        self.integ = torque_nm - x - s.g_int * x;
        self.lead = s.lead.steady(torque_nm);
        let (n1, n2) = s.notch.steady(torque_nm);
        self.notch = [n1, n2];
        self.lowpass = s.lowpass.steady(torque_nm);
        self.last = torque_nm;
    }

    /// The output of a fresh start at `error_rad` (see [`Self::start_fresh`]), N·m.
    pub fn fresh_output(&self, error_rad: f64) -> f64 {
        self.sections.k * error_rad * (1.0 + self.sections.g_int)
    }

    /// Fresh start at the current error: the steady state with an empty integrator, so
    /// the output is the proportional demand k·(1 + g)·e and the integral action builds
    /// from there.
    pub fn start_fresh(&mut self, error_rad: f64) {
        if error_rad.is_finite() {
            self.start_at(self.fresh_output(error_rad), error_rad);
        }
    }

    /// The last output, N·m.
    pub fn last_output(&self) -> f64 {
        self.last
    }

    /// The PI integrator's state: its contribution to the steady output, N·m (the lead,
    /// notch and low-pass all have unit DC gain).
    pub fn integrator(&self) -> f64 {
        self.integ
    }

    /// Sets the PI integrator's state (non-finite values are ignored).
    pub fn set_integrator(&mut self, value: f64) {
        if value.is_finite() {
            self.integ = value;
        }
    }

    /// Clears every state (as after [`new`](Self::new)).
    pub fn reset(&mut self) {
        self.integ = 0.0;
        self.lead = 0.0;
        self.notch = [0.0; 2];
        self.lowpass = 0.0;
        self.last = 0.0;
    }
}

#[cfg(test)]
mod start_at_tests {
    use super::*;

    #[test]
    fn start_at_makes_the_next_output_the_requested_torque() {
        let p = PlantParams::default();
        let d = design_contact_controller(&p, &ContactDesignSpec::default(), 0.001).unwrap();
        let mut c = LinearController::new(&d);
        for k in 0..200 {
            c.update(0.01 * (k as f64 * 0.05).sin());
        }
        c.start_at(-2.5, 0.004);
        let u = c.update(0.004);
        assert!((u + 2.5).abs() < 1e-9, "{u}");
        // and it stays there while the error stays (steady state), drifting only by the integral
        let u2 = c.update(0.004);
        assert!((u2 - u).abs() < 0.05, "{u2}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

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
        println!(
            "{name}: max |e| {max_err:.2e}, max |Tm| {max_torque:.2e}, θd ripple {td_osc:.2e}"
        );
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
        assert_relative_eq!(
            (d.lead_zero_rad_s * d.lead_pole_rad_s).sqrt(),
            30.0,
            max_relative = 1e-12
        );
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
        assert_relative_eq!(lc.abs(), 1.0, max_relative = 1e-9);
        let phase = lc.arg().to_degrees();
        assert_relative_eq!(wrap_deg(phase - (-180.0 + m.phase_margin_deg)), 0.0, epsilon = 1e-9);
        let lp = cx(loop_response(&p, &d, m.phase_crossover_rad_s));
        assert!(lp.re < 0.0);
        assert!(lp.im.abs() < 1e-9 * lp.abs(), "{lp:?}");
        assert_relative_eq!(20.0 * lp.abs().log10(), -m.gain_margin_db, epsilon = 1e-9);
        let lr = cx(loop_response(&p, &d, m.resonance_rad_s));
        assert_relative_eq!(20.0 * lr.abs().log10(), m.resonance_loop_gain_db, epsilon = 1e-12);
        // An independent brute-force scan (linear grid, 1 mrad/s) finds no larger loop gain
        // in the band and the same gain crossing.
        let wn = contact_resonance_rad_s(&p);
        let mut w = RESONANCE_BAND_LOW * wn;
        let mut peak: f64 = 0.0;
        while w <= RESONANCE_BAND_HIGH * wn {
            peak = peak.max(cx(loop_response(&p, &d, w)).abs());
            w += 1e-3;
        }
        assert!(20.0 * peak.log10() <= m.resonance_loop_gain_db + 1e-9);
        assert!(20.0 * peak.log10() >= m.resonance_loop_gain_db - 1e-4);
        let mut w = 20.0;
        while cx(loop_response(&p, &d, w)).abs() > 1.0 {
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
            let sn = Cx::new(
                0.0,
                d.notch_rad_s / (0.5 * d.notch_rad_s * ts).tan() * (0.5 * w * ts).tan(),
            );
            let wn2 = Cx::new(d.notch_rad_s * d.notch_rad_s, 0.0);
            let pi = Cx::ONE + Cx::new(d.integral_rad_s, 0.0) / s;
            let lead = (Cx::ONE + s.scale(1.0 / d.lead_zero_rad_s))
                / (Cx::ONE + s.scale(1.0 / d.lead_pole_rad_s));
            let notch = (sn * sn + sn.scale(2.0 * d.notch_zeta_zero * d.notch_rad_s) + wn2)
                / (sn * sn + sn.scale(2.0 * d.notch_zeta_pole * d.notch_rad_s) + wn2);
            let lp = Cx::ONE / (Cx::ONE + s.scale(1.0 / d.lowpass_rad_s));
            let expect = (pi * lead * notch * lp).scale(d.gain);
            let got = cx(controller_response(&d, w));
            assert!((got - expect).abs() <= 1e-9 * expect.abs(), "w {w}: {got:?} vs {expect:?}");
        }
        // The discrete notch bottom is exactly on ωn: depth ζz/ζp.
        let at_wn = Sections::new(&d).notch.response(d.notch_rad_s, ts).abs();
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
                got.abs(),
                got.arg().to_degrees(),
                expect.abs(),
                expect.arg().to_degrees()
            );
            assert!((got - expect).abs() <= 1e-6 * expect.abs(), "w {w}: {got:?} vs {expect:?}");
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
    fn frozen_integrator_keeps_the_integrator_state_while_update_changes_it() {
        let d = default_design();
        let mut c = LinearController::new(&d);
        for i in 0..50 {
            c.update(0.01 * (i as f64).sin() + 0.02);
        }
        let before = c.snapshot();
        for i in 0..50 {
            c.update_integrator_frozen(0.03 + 0.001 * i as f64);
            assert_eq!(c.snapshot()[0].to_bits(), before[0].to_bits());
        }
        assert_ne!(c.snapshot()[1..6], before[1..6], "the other sections keep running");
        c.update(0.03);
        assert_ne!(c.snapshot()[0], before[0]);
    }

    #[test]
    fn frozen_integrator_from_rest_is_a_pure_proportional_gain_at_dc() {
        let d = default_design();
        let mut c = LinearController::new(&d);
        assert_relative_eq!(c.proportional_gain(), d.gain, max_relative = 1e-12);
        let mut u = 0.0;
        for _ in 0..5000 {
            u = c.update_integrator_frozen(0.1);
        }
        assert_relative_eq!(u, 0.1 * c.proportional_gain(), max_relative = 1e-9);
    }

    #[test]
    fn snapshot_and_restore_round_trip_to_bit_identical_outputs() {
        let d = default_design();
        let input = |i: usize| 0.3 * (0.05 * i as f64).sin() + 0.01 * ((i * 7919) % 13) as f64;
        let mut a = LinearController::new(&d);
        for i in 0..300 {
            a.update(input(i));
        }
        let snap = a.snapshot();
        let first: Vec<u64> = (300..600).map(|i| a.update(input(i)).to_bits()).collect();
        // Into a fresh controller, and back into the used one.
        let mut b = LinearController::new(&d);
        b.restore(&snap);
        assert_eq!(b.snapshot(), snap);
        let second: Vec<u64> = (300..600).map(|i| b.update(input(i)).to_bits()).collect();
        a.restore(&snap);
        let third: Vec<u64> = (300..600).map(|i| a.update(input(i)).to_bits()).collect();
        assert_eq!(first, second);
        assert_eq!(first, third);
        // Reset equals new.
        a.reset();
        assert_eq!(a.snapshot(), LinearController::new(&d).snapshot());
    }

    #[test]
    fn non_finite_input_is_ignored_and_leaves_the_state_clean() {
        let d = default_design();
        let mut a = LinearController::new(&d);
        let mut b = LinearController::new(&d);
        for i in 0..100 {
            let e = 0.01 * i as f64;
            let (ua, ub) = (a.update(e), b.update(e));
            assert_eq!(ua.to_bits(), ub.to_bits());
        }
        let last = a.snapshot()[5];
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(a.update(bad).to_bits(), last.to_bits());
            assert_eq!(a.update_integrator_frozen(bad).to_bits(), last.to_bits());
        }
        // A finite input so large the states would overflow is rejected as well.
        assert_eq!(a.update(1e306).to_bits(), last.to_bits());
        assert_eq!(a.snapshot(), b.snapshot());
        for i in 0..100 {
            assert_eq!(
                a.update(0.5 - 0.01 * i as f64).to_bits(),
                b.update(0.5 - 0.01 * i as f64).to_bits()
            );
        }
        // A corrupted snapshot cannot poison it either.
        let mut s = a.snapshot();
        s[0] = f64::NAN;
        a.restore(&s);
        assert!(a.update(0.1).is_finite());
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
            assert_relative_eq!(b.loop_db, 20.0 * l.abs().log10(), epsilon = 1e-9);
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
            (
                ContactDesignSpec { crossover_rad_s: f64::NAN, ..base },
                p,
                ts,
                "crossover_rad_s = NaN",
            ),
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
            (
                ContactDesignSpec { phase_margin_deg: f64::NAN, ..base },
                p,
                ts,
                "phase_margin_deg = NaN",
            ),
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
            let err =
                design_contact_controller(&plant, &spec, period).expect_err(needle).to_string();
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
}
