//! The contact controller as it runs every tick: the cascade of
//! [`design`](crate::control::design) sections in transposed direct form II, with
//! snapshots for bumpless hand-over (paper §3.2, docs/architecture.md §4).

use crate::control::design::ContactDesign;
use crate::control::design::sections::Sections;

/// Number of `f64` values in a [`LinearController`] snapshot.
///
/// Layout: `[integrator, lead, notch s1, notch s2, low-pass, last output]`.
pub const SNAPSHOT_LEN: usize = 6;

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
        [self.integ, self.lead, self.notch[0], self.notch[1], self.lowpass, self.last]
    }

    /// Loads a state produced by [`snapshot`](Self::snapshot). Non-finite entries are
    /// replaced by 0 so a corrupted snapshot cannot poison the controller.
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
mod tests {
    use super::*;
    use crate::control::design::{ContactDesignSpec, DEFAULT_PERIOD_S, design_contact_controller};
    use crate::model::params::PlantParams;
    use approx::assert_relative_eq;

    fn default_design() -> ContactDesign {
        design_contact_controller(
            &PlantParams::default(),
            &ContactDesignSpec::default(),
            DEFAULT_PERIOD_S,
        )
        .expect("the default spec is designable")
    }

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
}
