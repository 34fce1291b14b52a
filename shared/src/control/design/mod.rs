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
//! first-order lead, notch biquad, first-order low-pass. [`LinearController::update`](crate::control::linear::LinearController::update) is a
//! fixed sequence of `f64` multiplications and additions, so it is bit-for-bit
//! deterministic on every IEEE-754 machine.

use std::f64::consts::PI;

pub use crate::config::ContactDesignSpec;
use crate::model::params::{ParamError, PlantParams};

mod response;
pub(crate) mod sections;
#[cfg(test)]
mod tests;

pub use response::{
    BodePoint, Margins, bode, controller_response, loop_response, margins, margins_with_delay,
    plant_response,
};
use response::{loop_cx, loop_phase_rad};
use sections::FirstOrder;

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

    let loop_gain = loop_cx(plant, &design, wc).norm();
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
