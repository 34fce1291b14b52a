//! The discrete sections of the contact controller (Tustin images of the PI, lead, notch
//! and low-pass) and their frequency responses: the coefficients the real-time
//! [`LinearController`](crate::control::linear::LinearController) runs and the design
//! analyses, so the two can never disagree.

use std::f64::consts::PI;

use super::ContactDesign;

/// A complex number (nalgebra's, i.e. num-complex's).
pub(crate) type Cx = nalgebra::Complex<f64>;

/// `(re, im)` of a complex number.
pub(crate) fn pair(c: Cx) -> (f64, f64) {
    (c.re, c.im)
}

/// First-order section `(b0 + b1 z⁻¹)/(1 + a1 z⁻¹)`, transposed direct form II.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FirstOrder {
    pub(crate) b0: f64,
    pub(crate) b1: f64,
    pub(crate) a1: f64,
}

impl FirstOrder {
    pub(crate) const IDENTITY: FirstOrder = FirstOrder { b0: 1.0, b1: 0.0, a1: 0.0 };

    /// Tustin image of `(1 + s/zero)/(1 + s/pole)` (`zero = None`: `1/(1 + s/pole)`).
    pub(crate) fn tustin(zero: Option<f64>, pole: f64, ts: f64) -> FirstOrder {
        let c = 2.0 / ts;
        let a0 = 1.0 + c / pole;
        let (n0, n1) = match zero {
            Some(z) => (1.0 + c / z, 1.0 - c / z),
            None => (1.0, 1.0),
        };
        FirstOrder { b0: n0 / a0, b1: n1 / a0, a1: (1.0 - c / pole) / a0 }
    }

    pub(crate) fn response(&self, w: f64, ts: f64) -> Cx {
        let q = Cx::cis(-w * ts);
        (Cx::new(self.b0, 0.0) + q.scale(self.b1)) / (Cx::new(1.0, 0.0) + q.scale(self.a1))
    }

    pub(crate) fn dc(&self) -> f64 {
        (self.b0 + self.b1) / (1.0 + self.a1)
    }

    /// One sample: returns (output, new state).
    #[inline]
    pub(crate) fn step(&self, x: f64, s: f64) -> (f64, f64) {
        let y = self.b0 * x + s;
        (y, self.b1 * x - self.a1 * y)
    }

    /// The state of the section after a long constant input `v` (output `v`: unit DC gain).
    pub(crate) fn steady(&self, v: f64) -> f64 {
        (self.b1 - self.a1) * v
    }
}

/// Biquad `(b0 + b1 z⁻¹ + b2 z⁻²)/(1 + a1 z⁻¹ + a2 z⁻²)`, transposed direct form II.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Biquad {
    pub(crate) b0: f64,
    pub(crate) b1: f64,
    pub(crate) b2: f64,
    pub(crate) a1: f64,
    pub(crate) a2: f64,
}

impl Biquad {
    pub(crate) const IDENTITY: Biquad = Biquad { b0: 1.0, b1: 0.0, b2: 0.0, a1: 0.0, a2: 0.0 };

    /// Tustin image of the notch `(s² + 2ζz·ωn·s + ωn²)/(s² + 2ζp·ωn·s + ωn²)`, prewarped
    /// at ωn: `s = (ωn/t)·(1 − z⁻¹)/(1 + z⁻¹)`, `t = tan(ωn·Ts/2)`, so that the discrete
    /// notch has its bottom exactly at ωn.
    pub(crate) fn notch(wn: f64, zeta_zero: f64, zeta_pole: f64, ts: f64) -> Biquad {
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

    pub(crate) fn response(&self, w: f64, ts: f64) -> Cx {
        let q = Cx::cis(-w * ts);
        let q2 = q * q;
        (Cx::new(self.b0, 0.0) + q.scale(self.b1) + q2.scale(self.b2))
            / (Cx::new(1.0, 0.0) + q.scale(self.a1) + q2.scale(self.a2))
    }

    pub(crate) fn dc(&self) -> f64 {
        (self.b0 + self.b1 + self.b2) / (1.0 + self.a1 + self.a2)
    }

    /// One sample: returns (output, new s1, new s2).
    #[inline]
    pub(crate) fn step(&self, x: f64, s1: f64, s2: f64) -> (f64, f64, f64) {
        let y = self.b0 * x + s1;
        (y, self.b1 * x - self.a1 * y + s2, self.b2 * x - self.a2 * y)
    }

    /// The states after a long constant input `v` (output `v`: unit DC gain).
    pub(crate) fn steady(&self, v: f64) -> (f64, f64) {
        let s2 = (self.b2 - self.a2) * v;
        ((self.b1 - self.a1) * v + s2, s2)
    }
}

/// The coefficients of the whole cascade, shared by the real-time controller and the
/// frequency-response functions so the two can never disagree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Sections {
    /// Overall gain K.
    pub(crate) k: f64,
    /// Trapezoidal integrator gain ωi·Ts/2: `g·(1 + z⁻¹)/(1 − z⁻¹)`.
    pub(crate) g_int: f64,
    pub(crate) lead: FirstOrder,
    pub(crate) notch: Biquad,
    pub(crate) lowpass: FirstOrder,
    pub(crate) ts: f64,
}

impl Sections {
    /// Builds the sections. Degenerate entries give identity sections rather than NaNs:
    /// ωi ≤ 0 → no integrator, ωz = ωp or either ≤ 0 → no lead, ωn ≤ 0 or ≥ π/Ts → no
    /// notch, ωl ≤ 0 → no low-pass.
    pub(crate) fn new(d: &ContactDesign) -> Sections {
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
    pub(crate) fn pi_response(&self, w: f64) -> Cx {
        let q = Cx::cis(-w * self.ts);
        Cx::new(1.0, 0.0) + (Cx::new(1.0, 0.0) + q).scale(self.g_int) / (Cx::new(1.0, 0.0) - q)
    }

    pub(crate) fn response(&self, w: f64) -> Cx {
        let c = self.pi_response(w)
            * self.lead.response(w, self.ts)
            * self.notch.response(w, self.ts)
            * self.lowpass.response(w, self.ts);
        c.scale(self.k)
    }

    /// Unwrapped phase, rad: each section's phase stays inside (−90°, 90°) (PI: real part
    /// 1; lead, low-pass, notch: images of continuous sections with real poles/zeros or a
    /// notch), so the sum of principal arguments is continuous.
    pub(crate) fn phase_rad(&self, w: f64) -> f64 {
        let k = if self.k < 0.0 { PI } else { 0.0 };
        k + self.pi_response(w).arg()
            + self.lead.response(w, self.ts).arg()
            + self.notch.response(w, self.ts).arg()
            + self.lowpass.response(w, self.ts).arg()
    }
}
