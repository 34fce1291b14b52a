//! Control laws, one per slot, with the lifecycle configure → activate → update per tick
//! → snapshot/restore for handover.
//!
//! Each law reads only the supervisor's [`CycleSample`] (built from encoder angles and
//! the reference), never simulation truth, and returns a [`ControlSample`]. The
//! supervisor composes the motor torque as `u + contact_gain · u_contact`.

use crate::config::{CompensatorGains, Config, LawKind};
use crate::control::design::{ContactDesign, design_contact_controller};
use crate::control::gap::GapEstimate;
use crate::control::landing::{Approach, LandingPlan};
use crate::control::linear::{LinearController, SNAPSHOT_LEN};
use crate::wire::{
    ControlSample, CycleSample, FLAG_CREEP, ModeCode, NAME_LEN, STATE_LEN, Slot, encode_name,
};

const _: () = assert!(SNAPSHOT_LEN + 2 <= STATE_LEN);

/// The torque a law asks for at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LawOutput {
    /// Own contribution, N·m.
    pub u: f64,
    /// Factor on the contact slot's output that the supervisor adds.
    pub contact_gain: f64,
}

/// The paper's backlash compensator, eqs. (9)–(16), for one slot instance.
///
/// Positive movement is written out; negative movement is its mirror image with the
/// remaining gap g = a − d·θd and the gap terms multiplied by the direction d = ±1.
#[derive(Debug, Clone)]
pub struct Compensator {
    gains: CompensatorGains,
    period_s: f64,
    /// eω of the previous tick, for ėω in eq. (14); `None` right after start.
    previous_e_omega: Option<f64>,
}

impl Compensator {
    /// A compensator with the given gains at control period `period_s`.
    pub fn new(gains: CompensatorGains, period_s: f64) -> Self {
        Self { gains, period_s, previous_e_omega: None }
    }

    /// One tick. Real-time path: no allocation.
    pub fn update(&mut self, c: &CycleSample) -> LawOutput {
        let g = &self.gains;
        // eq. (14): eω = ω̂l − ω̂m and its backward difference.
        let e_omega = c.omega_l_hat - c.omega_m_hat;
        let de_omega = self.previous_e_omega.map_or(0.0, |prev| (e_omega - prev) / self.period_s);
        self.previous_e_omega = Some(e_omega);
        let d = f64::from(c.direction.signum());
        let gap = c.a_nominal - d * c.theta_d;
        match ModeCode::from_u8(c.mode) {
            Some(ModeCode::Accelerate) => {
                // eq. (10): U1 = k1(θm − θ′m), captured at entry.
                let u1 = g.k1 * (c.entry_theta_m - c.entry_theta_m_prev);
                // eq. (12): U3 = k3(a − θd), mirrored for negative movement.
                let u3 = d * g.k3 * gap;
                // eq. (9): Tm = −U1 + U2 + U3 with eq. (11) U2 = k2·Ul added by the supervisor.
                LawOutput { u: -u1 + u3, contact_gain: g.k2 }
            }
            Some(ModeCode::Decelerate) => {
                // eq. (15): kp4 = kp·exp(−α·|Δθr|).
                let kp4 = g.kp * (-g.alpha * c.delta_theta_r.abs()).exp();
                // eq. (14): U4 = kp4·eω + kd4·ėω; eq. (16): U5 = k5(a − θd), mirrored.
                let u4 = kp4 * e_omega + g.kd4 * de_omega;
                let u5 = d * g.k5 * gap;
                // eq. (13): Tm = U− = U4 + U5.
                LawOutput { u: u4 + u5, contact_gain: 0.0 }
            }
            _ => LawOutput::default(),
        }
    }
}

/// The rigid-body inverse of the drive in contact: with the teeth engaged the two
/// masses move together, so following θr takes Tm ≈ (Jm+Jl)·θ̈r + (cm+cl)·θ̇r. Fed
/// forward, it gives the contact controller the torque a reversal needs at once — the
/// integrator no longer has to unwind the friction torque of the previous direction,
/// which otherwise keeps demanding the old flank after a landing and sends the motor
/// back through the gap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feedforward {
    inertia: f64,
    friction: f64,
    /// The model's dry friction on both bodies, N·m (0 for the paper's eq. (1)).
    coulomb: f64,
    limit: f64,
}

/// The reference speed over which the dry-friction feedforward changes sign, rad/s: a
/// ramp, not a step, so a reversal does not kick the motor (the nominal sine passes it in
/// 20 ms).
pub(crate) const COULOMB_RAMP_RAD_S: f64 = 0.01;

impl Feedforward {
    /// From the nominal model. The feedforward is clipped at a fifth of the torque
    /// limit: a reference that asks for more than the drive can give (1 rad at 10 Hz
    /// needs (Jm+Jl)·ω²·A ≈ 1200 N·m) must not drive the loop into saturation and windup;
    /// feedback keeps the remaining authority.
    pub fn new(p: &crate::model::params::PlantParams, torque_limit_nm: f64) -> Self {
        Self {
            inertia: p.jm + p.jl,
            friction: p.cm + p.cl,
            coulomb: p.fcm + p.fcl,
            limit: 0.2 * torque_limit_nm,
        }
    }

    /// The feedforward torque for the reference of `cycle`, N·m, clipped to ±`limit`:
    /// (Jm+Jl)·θ̈r + (cm+cl)·θ̇r, plus (fcm+fcl)·sgn θ̇r where the model has dry friction
    /// (a model from `lashctl identify`): the integrator then need not wind through it.
    pub fn torque(&self, cycle: &CycleSample) -> f64 {
        let dry = if self.coulomb > 0.0 {
            self.coulomb * (cycle.d_theta_r / COULOMB_RAMP_RAD_S).clamp(-1.0, 1.0)
        } else {
            0.0
        };
        (self.inertia * cycle.dd_theta_r + self.friction * cycle.d_theta_r + dry)
            .clamp(-self.limit, self.limit)
    }
}

/// The industrial baseline `inverse`: the reversal offset of a machine-tool axis.
///
/// A semi-closed-loop axis knows the load only through the motor, θ̂l = θm − σ·a with σ
/// the side of the gap the teeth are on. When the commanded direction (the sign of θ̇r)
/// reverses, the controller shifts σ to the new side over a smoothing ramp, so the
/// motor is driven across the gap by the contact controller itself: its error becomes
///
/// ```text
/// e′ = θr − (θm − σ·a) = e − θd + σ·a
/// ```
///
/// which in contact (θd = ±a plus the shaft's twist) is the load error less the twist.
/// Nothing brakes the motor before the flank but the controller's own damping: the
/// landing speed is about the ramp's 2a/ramp_s. `a` is the configured nominal gap, as on
/// a machine whose backlash was measured once at commissioning. Real-time path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReversalOffset {
    a: f64,
    /// Change of σ per tick.
    step: f64,
    /// σ ∈ [−1, 1].
    sigma: f64,
    /// The commanded direction ±1, 0 before the reference first moved.
    direction: f64,
    /// Reversals of the commanded direction seen (each one starts one ramp).
    shifts: u64,
}

impl ReversalOffset {
    /// For nominal half gap `a`, a −a → +a ramp over `ramp_s`, control period `period_s`.
    pub fn new(a: f64, ramp_s: f64, period_s: f64) -> Self {
        Self { a, step: (2.0 * period_s / ramp_s).min(2.0), sigma: 0.0, direction: 0.0, shifts: 0 }
    }

    /// Follows the commanded direction of `cycle` one tick and returns the shifted
    /// error e′ for the contact controller.
    pub fn error(&mut self, cycle: &CycleSample) -> f64 {
        let commanded = if cycle.d_theta_r != 0.0 { cycle.d_theta_r } else { cycle.delta_theta_r };
        if commanded != 0.0 && commanded.is_finite() && commanded.signum() != self.direction {
            if self.direction != 0.0 {
                self.shifts += 1;
            }
            self.direction = commanded.signum();
        }
        self.sigma += (self.direction - self.sigma).clamp(-self.step, self.step);
        cycle.error - cycle.theta_d + self.sigma * self.a
    }

    /// σ: the shift in units of a.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// How many times the set-point was shifted (reversals of the commanded direction).
    pub fn shifts(&self) -> u64 {
        self.shifts
    }
}

/// A law in a slot.
#[derive(Debug, Clone)]
pub enum Law {
    /// Contact slot, §3.2: the Bode-designed controller on e, always running (so that
    /// eq. (11)'s U2 = k2·Ul has a live Ul inside the gap too), plus the reference
    /// feedforward when configured.
    Linear {
        /// The feedback part.
        c: LinearController,
        /// The rigid-body feedforward, if enabled.
        feedforward: Option<Feedforward>,
        /// Follow the applied torque during deceleration.
        bumpless: bool,
        /// The `inverse` baseline's shifted error in place of e, if this is that law.
        reversal: Option<ReversalOffset>,
    },
    /// Contact slot of the `pi-p` baseline: the same controller, integrator frozen
    /// outside contact.
    PiPContact(LinearController),
    /// Backlash slot, eqs. (9)–(16).
    Paper(Compensator),
    /// Backlash slot of `adaptive`: the soft-landing traversal on the estimated flank.
    Adaptive(LandingPlan),
    /// Backlash slot of the `pi-p` baseline: u = Kp·e with the linear controller's
    /// proportional gain.
    PiPGap {
        /// N·m/rad.
        kp: f64,
    },
    /// Backlash slot without compensation: pass the contact controller through.
    None,
}

/// Why a law cannot run in a slot.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "law `{law}` cannot run in slot `{slot}` (contact: linear, pi-p, inverse; backlash: paper, adaptive, pi-p, none)"
)]
pub struct LawSlotError {
    /// The law's name.
    pub law: &'static str,
    /// The slot's name.
    pub slot: &'static str,
}

/// One controller instance: a law in a slot under a name.
#[derive(Debug, Clone)]
pub struct Controller {
    slot: Slot,
    kind: LawKind,
    instance: [u8; NAME_LEN],
    law: Law,
    last_ff: f64,
}

impl Controller {
    /// Configures the instance from the run configuration (designs the contact
    /// controller from `[contact]` and the nominal model).
    pub fn new(
        cfg: &Config,
        slot: Slot,
        kind: LawKind,
        instance: &str,
    ) -> Result<Self, ConfigureError> {
        let design =
            design_contact_controller(&cfg.model_params(), &cfg.contact, cfg.timing.period_s)?;
        let law = Self::law(&design, cfg, slot, kind)?;
        Ok(Self { slot, kind, instance: encode_name(instance), law, last_ff: 0.0 })
    }

    fn law(
        design: &ContactDesign,
        cfg: &Config,
        slot: Slot,
        kind: LawKind,
    ) -> Result<Law, LawSlotError> {
        let lin = || LinearController::new(design);
        let feedforward = || {
            cfg.contact
                .feedforward
                .then(|| Feedforward::new(&cfg.model_params(), cfg.supervisor.torque_limit_nm))
        };
        Ok(match (slot, kind) {
            (Slot::Contact, LawKind::Linear) => Law::Linear {
                c: lin(),
                feedforward: feedforward(),
                bumpless: cfg.contact.bumpless_return,
                reversal: None,
            },
            (Slot::Contact, LawKind::Inverse) => Law::Linear {
                c: lin(),
                feedforward: feedforward(),
                bumpless: false,
                reversal: Some(ReversalOffset::new(
                    cfg.model.backlash_rad,
                    cfg.inverse.ramp_s,
                    cfg.timing.period_s,
                )),
            },
            (Slot::Contact, LawKind::PiP) => Law::PiPContact(lin()),
            (Slot::Backlash, LawKind::Paper) => {
                Law::Paper(Compensator::new(cfg.compensator, cfg.timing.period_s))
            }
            (Slot::Backlash, LawKind::Adaptive) => Law::Adaptive(LandingPlan::from_config(cfg)),
            (Slot::Backlash, LawKind::PiP) => Law::PiPGap { kp: lin().proportional_gain() },
            (Slot::Backlash, LawKind::None) => Law::None,
            (slot, kind) => return Err(LawSlotError { law: kind.name(), slot: slot.name() }),
        })
    }

    /// The slot this instance serves.
    pub fn slot(&self) -> Slot {
        self.slot
    }

    /// The law's kind.
    pub fn kind(&self) -> LawKind {
        self.kind
    }

    /// Computes the output for `cycle`. A hot standby (not the active instance of its
    /// slot) first loads the active instance's state from the cycle's handover when the
    /// law is the same, so it produces the active's output bit for bit and can take over
    /// without a torque step. Real-time path: no allocation, no logging.
    pub fn update(&mut self, cycle: &CycleSample) -> ControlSample {
        let slot = self.slot as usize;
        let active = cycle.active[slot];
        if active[0] != 0 && active != self.instance && cycle.active_law[slot] == self.kind.code() {
            self.restore(&cycle.handover_state[slot]);
        }
        let in_contact = cycle.mode == ModeCode::Contact as u8;
        let out = match &mut self.law {
            Law::Linear { c, feedforward, bumpless, reversal } => {
                let ff = feedforward.map_or(0.0, |f| f.torque(cycle));
                let error = reversal.as_mut().map_or(cycle.error, |r| r.error(cycle));
                // Bumpless return: while the compensator decelerates the motor (eq. 13) the
                // contact controller follows the torque actually applied, so that when the
                // supervisor hands back to it (eq. 25) it continues from U− instead of
                // slamming the motor into the flank with the error it saw in the gap. Under
                // `adaptive` only the creep onto the flank counts (its braking at the budget
                // is no torque to continue from when a smaller gap ends it early), and the
                // controller starts fresh — an empty integrator, the proportional demand —
                // whenever that presses the flank at least as hard as the creep: continuing
                // from the creep torque left the integrator at −ff, which unwound with the
                // 0.33 s PI corner (at 2 Hz, rms 0.115 against 0.039 rad fresh). A fresh
                // start that would pull the motor off the flank continues from the creep.
                let adaptive =
                    cycle.active_law[Slot::Backlash as usize] == LawKind::Adaptive.code();
                if *bumpless && cycle.mode == ModeCode::Decelerate as u8 {
                    if adaptive {
                        if cycle.flags & FLAG_CREEP != 0 {
                            let d = f64::from(cycle.direction.signum());
                            let fresh = c.fresh_output(cycle.error) + ff;
                            if d * fresh >= d * cycle.applied_prev {
                                c.start_fresh(cycle.error);
                            } else {
                                c.start_at(cycle.applied_prev - ff, cycle.error);
                            }
                        }
                    } else if (cycle.applied_prev - (c.last_output() + self.last_ff)).abs() > 1e-12
                    {
                        c.start_at(cycle.applied_prev - ff, cycle.error);
                    }
                }
                // Anti-windup: in contact, a previous output that did not reach the motor
                // as computed was clipped at the torque limit; integrating on would wind up.
                let clipped = in_contact
                    && (cycle.applied_prev - (c.last_output() + self.last_ff)).abs() > 1e-9;
                self.last_ff = ff;
                let u = if clipped { c.update_integrator_frozen(error) } else { c.update(error) };
                LawOutput { u: u + ff, contact_gain: 0.0 }
            }
            Law::PiPContact(c) => {
                let u = if in_contact {
                    c.update(cycle.error)
                } else {
                    c.update_integrator_frozen(cycle.error)
                };
                LawOutput { u, contact_gain: 0.0 }
            }
            Law::Paper(c) => c.update(cycle),
            Law::Adaptive(plan) => match ModeCode::from_u8(cycle.mode) {
                Some(ModeCode::Accelerate | ModeCode::Decelerate) => {
                    let est = GapEstimate::from_cycle(cycle);
                    let omega_d = plan.cycle_speed(cycle);
                    let ap = Approach::new(cycle.direction, cycle.theta_d, omega_d, &est);
                    LawOutput {
                        u: plan.torque(&ap, cycle.omega_m_hat, cycle.omega_l_hat),
                        contact_gain: 0.0,
                    }
                }
                _ => LawOutput::default(),
            },
            Law::PiPGap { kp } => LawOutput { u: *kp * cycle.error, contact_gain: 0.0 },
            Law::None => LawOutput { u: 0.0, contact_gain: 1.0 },
        };
        ControlSample {
            tick: cycle.tick,
            u: out.u,
            contact_gain: out.contact_gain,
            state: self.snapshot(),
            instance: self.instance,
            slot: self.slot as u8,
            law: self.kind.code(),
            reserved: [0; 2],
            flags: 0,
        }
    }

    /// The law's internal state, for handover to another instance.
    pub fn snapshot(&self) -> [f64; STATE_LEN] {
        let handover = match &self.law {
            Law::Linear { c, reversal, .. } => Handover::Contact {
                sections: c.snapshot(),
                last_feedforward: self.last_ff,
                reversal_sigma: reversal.map_or(0.0, |r| r.sigma),
            },
            Law::PiPContact(c) => Handover::Contact {
                sections: c.snapshot(),
                last_feedforward: 0.0,
                reversal_sigma: 0.0,
            },
            Law::Paper(c) => Handover::Paper { previous_e_omega: c.previous_e_omega },
            Law::Adaptive(_) | Law::PiPGap { .. } | Law::None => Handover::Stateless,
        };
        handover.to_wire()
    }

    /// Takes over another instance's state (same law) for a bumpless switch.
    pub fn restore(&mut self, state: &[f64; STATE_LEN]) {
        match &mut self.law {
            Law::Linear { c, reversal, .. } => {
                let (sections, last_ff, sigma) = Handover::contact_from_wire(state);
                c.restore(&sections);
                if last_ff.is_finite() {
                    self.last_ff = last_ff;
                }
                if let Some(r) = reversal
                    && sigma.is_finite()
                {
                    r.sigma = sigma.clamp(-1.0, 1.0);
                }
            }
            Law::PiPContact(c) => c.restore(&Handover::contact_from_wire(state).0),
            Law::Paper(c) => c.previous_e_omega = Handover::paper_from_wire(state),
            Law::Adaptive(_) | Law::PiPGap { .. } | Law::None => {}
        }
    }
}

/// A law instance's handover state, by name; the one place that knows where each value
/// sits in `ControlSample::state` (docs/architecture.md §4, "bumpless handover").
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Handover {
    /// The contact controller (`linear`, `inverse`, `pi-p` in contact): its sections in
    /// slots 0–5, the linear law's feedforward of the previous tick (its anti-windup and
    /// bumpless tests use it) in slot 6, the `inverse` shift σ in slot 7 (the direction
    /// it ramps to each standby reads from the same cycle).
    Contact {
        /// [`LinearController::snapshot`].
        sections: [f64; SNAPSHOT_LEN],
        /// N·m.
        last_feedforward: f64,
        /// In [−1, 1].
        reversal_sigma: f64,
    },
    /// The paper's compensator: e_ω of the previous tick (eq. 13) in slot 0, NaN for none.
    Paper {
        /// rad/s.
        previous_e_omega: Option<f64>,
    },
    /// A law with nothing to hand over (`adaptive` reads all it needs from the cycle).
    Stateless,
}

impl Handover {
    const LAST_FEEDFORWARD: usize = SNAPSHOT_LEN;
    const REVERSAL_SIGMA: usize = SNAPSHOT_LEN + 1;
    const PREVIOUS_E_OMEGA: usize = 0;

    /// The wire form; unused slots are zero.
    pub fn to_wire(&self) -> [f64; STATE_LEN] {
        let mut out = [0.0; STATE_LEN];
        match *self {
            Handover::Contact { sections, last_feedforward, reversal_sigma } => {
                out[..SNAPSHOT_LEN].copy_from_slice(&sections);
                out[Self::LAST_FEEDFORWARD] = last_feedforward;
                out[Self::REVERSAL_SIGMA] = reversal_sigma;
            }
            Handover::Paper { previous_e_omega } => {
                out[Self::PREVIOUS_E_OMEGA] = previous_e_omega.unwrap_or(f64::NAN);
            }
            Handover::Stateless => {}
        }
        out
    }

    /// The contact controller's part of a wire state: sections, feedforward, σ (as sent;
    /// the receiving law decides what a non-finite value means).
    fn contact_from_wire(state: &[f64; STATE_LEN]) -> ([f64; SNAPSHOT_LEN], f64, f64) {
        let mut sections = [0.0; SNAPSHOT_LEN];
        sections.copy_from_slice(&state[..SNAPSHOT_LEN]);
        (sections, state[Self::LAST_FEEDFORWARD], state[Self::REVERSAL_SIGMA])
    }

    /// The paper compensator's part: e_ω, `None` if not finite.
    fn paper_from_wire(state: &[f64; STATE_LEN]) -> Option<f64> {
        let e = state[Self::PREVIOUS_E_OMEGA];
        e.is_finite().then_some(e)
    }
}

/// Why a controller instance could not be configured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigureError {
    /// The contact controller design failed.
    #[error("contact controller design failed: {0}")]
    Design(#[from] crate::control::design::DesignError),
    /// The law does not fit the slot.
    #[error(transparent)]
    Slot(#[from] LawSlotError),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_handover_layout_puts_each_value_in_its_documented_slot() {
        let sections = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let contact =
            Handover::Contact { sections, last_feedforward: 7.0, reversal_sigma: 0.5 }.to_wire();
        assert_eq!(contact, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 0.5]);
        assert_eq!(Handover::contact_from_wire(&contact), (sections, 7.0, 0.5));
        let paper = Handover::Paper { previous_e_omega: Some(0.25) }.to_wire();
        assert_eq!(paper, [0.25, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(Handover::paper_from_wire(&paper), Some(0.25));
        let none = Handover::Paper { previous_e_omega: None }.to_wire();
        assert!(none[0].is_nan());
        assert_eq!(Handover::paper_from_wire(&none), None);
        assert_eq!(Handover::Stateless.to_wire(), [0.0; STATE_LEN]);
    }

    /// An identified model's dry friction rides with the reference speed's sign, ramped
    /// over ±0.01 rad/s; the paper's model (none) gives the rigid-body terms alone, as
    /// before.
    #[test]
    fn the_feedforward_carries_the_models_dry_friction_with_the_reference_speed() {
        let paper = crate::model::params::PlantParams::default();
        let dry = crate::model::params::PlantParams { fcm: 0.2, fcl: 1.0, ..paper };
        let at =
            |v: f64, a: f64| CycleSample { d_theta_r: v, dd_theta_r: a, ..CycleSample::default() };
        let rigid = |v: f64, a: f64| (paper.jm + paper.jl) * a + (paper.cm + paper.cl) * v;
        let (plain, with) = (Feedforward::new(&paper, 100.0), Feedforward::new(&dry, 100.0));
        for (v, a) in [(0.5, 1.0), (-0.5, 0.3), (0.0, -1.0), (0.004, 0.0)] {
            assert_eq!(plain.torque(&at(v, a)), rigid(v, a));
        }
        assert!((with.torque(&at(0.5, 1.0)) - (rigid(0.5, 1.0) + 1.2)).abs() < 1e-12);
        assert!((with.torque(&at(-0.5, 0.0)) - (rigid(-0.5, 0.0) - 1.2)).abs() < 1e-12);
        // Halfway up the ramp: half the friction.
        assert!((with.torque(&at(0.005, 0.0)) - (rigid(0.005, 0.0) + 0.6)).abs() < 1e-12);
        // Clipped at a fifth of the limit, as before.
        assert_eq!(with.torque(&at(0.5, 1000.0)), 20.0);
    }

    fn cycle(mode: ModeCode, direction: i8, theta_d: f64) -> CycleSample {
        CycleSample {
            mode: mode as u8,
            direction,
            theta_d,
            a_nominal: 0.1,
            entry_theta_m: 0.5,
            entry_theta_m_prev: 0.5005,
            ..CycleSample::default()
        }
    }

    #[test]
    fn acceleration_pushes_toward_the_far_flank_in_both_directions() {
        let gains = CompensatorGains::default();
        let mut pos = Compensator::new(gains, 0.001);
        let mut neg = Compensator::new(gains, 0.001);
        let up = pos.update(&cycle(ModeCode::Accelerate, 1, -0.1));
        let mut mirrored = cycle(ModeCode::Accelerate, -1, 0.1);
        mirrored.entry_theta_m_prev = 0.4995;
        let down = neg.update(&mirrored);
        // eq. (9): U+ = −k1(θm − θ′m) + k3(a − θd); θm fell by 0.5 mrad at entry.
        let expected = -gains.k1 * (0.5 - 0.5005) + gains.k3 * 0.2;
        assert!((up.u - expected).abs() < 1e-9);
        assert_eq!(up.contact_gain, gains.k2);
        assert!((down.u + expected).abs() < 1e-9, "mirror: {} vs {}", down.u, -expected);
    }

    #[test]
    fn deceleration_brakes_the_relative_speed_and_pulls_in_the_gap() {
        let gains = CompensatorGains { kd4: 0.0, ..CompensatorGains::default() };
        let mut comp = Compensator::new(gains, 0.001);
        let mut c = cycle(ModeCode::Decelerate, 1, 0.05);
        c.omega_m_hat = 2.0;
        c.omega_l_hat = 0.0;
        let out = comp.update(&c);
        // eq. (13)–(16) with Δθr = 0: U− = kp·(ωl − ωm) + k5·(a − θd).
        let expected = gains.kp * -2.0 + gains.k5 * 0.05;
        assert!((out.u - expected).abs() < 1e-9);
        assert_eq!(out.contact_gain, 0.0);
    }

    #[test]
    fn kp4_decays_with_the_reference_step() {
        let gains = CompensatorGains { k5: 0.0, kd4: 0.0, ..CompensatorGains::default() };
        let mut comp = Compensator::new(gains, 0.001);
        let mut c = cycle(ModeCode::Decelerate, 1, 0.1);
        c.omega_m_hat = 1.0;
        c.delta_theta_r = 0.01;
        let out = comp.update(&c);
        let kp4 = gains.kp * (-gains.alpha * 0.01f64).exp(); // eq. (15)
        assert!((out.u + kp4).abs() < 1e-12);
    }

    #[test]
    fn compensator_is_silent_in_contact() {
        let mut comp = Compensator::new(CompensatorGains::default(), 0.001);
        assert_eq!(comp.update(&cycle(ModeCode::Contact, 0, 0.12)), LawOutput::default());
    }

    /// Regression pin for the adaptive hand-over: continuing from the creep torque left
    /// the PI integrator at −ff and cost 2 Hz tracking 3×; a fresh start that would pull the
    /// motor off the flank it lands on must not be taken either.
    #[test]
    fn an_adaptive_landing_hands_over_fresh_unless_that_pulls_off_the_flank() {
        let cfg = Config::default();
        let creep = |error: f64| CycleSample {
            mode: ModeCode::Decelerate as u8,
            direction: 1,
            flags: crate::wire::FLAG_CREEP,
            active_law: [LawKind::Linear.code(), LawKind::Adaptive.code()],
            applied_prev: 0.1,
            error,
            ..CycleSample::default()
        };
        // Load behind the reference: the fresh demand presses the positive flank harder
        // than the 0.1 N·m creep, and the output is that demand, not the creep torque.
        let mut pressing = Controller::new(&cfg, Slot::Contact, LawKind::Linear, "a").unwrap();
        let u = pressing.update(&creep(0.01)).u;
        assert!(u > 0.5, "fresh proportional demand expected, got {u}");
        // Load ahead of the reference: fresh would pull the motor back off the flank;
        // the hand-over continues from the creep torque instead.
        let mut pulling = Controller::new(&cfg, Slot::Contact, LawKind::Linear, "b").unwrap();
        let u = pulling.update(&creep(-0.01)).u;
        assert!((u - 0.1).abs() < 1e-6, "the creep torque expected, got {u}");
    }

    /// The reference of a sine with amplitude 1 rad at `hz`, one cycle per tick.
    fn sine_cycles(hz: f64, seconds: f64) -> impl Iterator<Item = CycleSample> {
        let w = 2.0 * std::f64::consts::PI * hz;
        (0..(seconds * 1000.0) as u64).map(move |k| {
            let t = k as f64 * 1e-3;
            CycleSample {
                tick: k,
                theta_r: (w * t).sin(),
                d_theta_r: w * (w * t).cos(),
                delta_theta_r: (w * t).sin() - (w * (t - 1e-3)).sin(),
                ..CycleSample::default()
            }
        })
    }

    #[test]
    fn inverse_shifts_the_set_point_exactly_once_per_reversal() {
        // 3.2 periods of a 1 Hz sine reverse at 0.25, 0.75, …, 2.75 s: six reversals.
        let mut r = ReversalOffset::new(0.1, 0.05, 1e-3);
        let mut ramps = 0;
        let mut previous_sigma = 0.0;
        let mut was_ramping = false;
        for c in sine_cycles(1.0, 3.2) {
            r.error(&c);
            let ramping = r.sigma() != previous_sigma && c.tick > 0;
            // A ramp that starts (not one that continues) is one shift of the set-point.
            if ramping && !was_ramping && previous_sigma.abs() == 1.0 {
                ramps += 1;
            }
            was_ramping = ramping;
            previous_sigma = r.sigma();
        }
        assert_eq!(r.shifts(), 6);
        assert_eq!(ramps, 6);
        // A step reference (no derivative, one increment, then still) shifts once.
        let mut step = ReversalOffset::new(0.1, 0.05, 1e-3);
        for k in 0..200 {
            let delta = if k == 10 { 0.5 } else { 0.0 };
            step.error(&CycleSample { delta_theta_r: delta, ..CycleSample::default() });
            if k == 20 {
                step.error(&CycleSample { delta_theta_r: -0.5, ..CycleSample::default() });
            }
        }
        assert_eq!(step.shifts(), 1);
        assert_eq!(step.sigma(), -1.0);
    }

    #[test]
    fn inverse_ramps_the_shift_over_its_time_and_shifts_the_error_by_it() {
        let mut r = ReversalOffset::new(0.1, 0.05, 1e-3);
        let up = CycleSample { d_theta_r: 1.0, error: 0.01, theta_d: -0.1, ..Default::default() };
        let mut e = 0.0;
        for _ in 0..25 {
            e = r.error(&up);
        }
        // 25 ticks of a 50-tick −1 → +1 ramp from σ = 0: at the top already.
        assert_eq!(r.sigma(), 1.0);
        // e′ = e − θd + σ·a: the motor still on the far flank sees the whole gap.
        assert!((e - (0.01 + 0.1 + 0.1)).abs() < 1e-12, "{e}");
        let down = CycleSample { d_theta_r: -1.0, ..up };
        r.error(&down);
        assert!((r.sigma() - 0.96).abs() < 1e-12, "one tick of the ramp: {}", r.sigma());
    }

    #[test]
    fn an_inverse_standby_takes_over_the_shift_bumplessly() {
        let cfg = Config { laws: crate::config::Compensation::Inverse.laws(), ..Config::default() };
        let mut a = Controller::new(&cfg, Slot::Contact, LawKind::Inverse, "a").unwrap();
        let mut b = Controller::new(&cfg, Slot::Contact, LawKind::Inverse, "b").unwrap();
        let cycles: Vec<_> = sine_cycles(1.0, 0.6).collect();
        for c in &cycles[..300] {
            a.update(c);
        }
        b.restore(&a.snapshot());
        for c in &cycles[300..] {
            assert_eq!(a.update(c).u.to_bits(), b.update(c).u.to_bits(), "tick {}", c.tick);
        }
    }

    #[test]
    fn laws_refuse_the_wrong_slot() {
        let cfg = Config::default();
        let err = Controller::new(&cfg, Slot::Contact, LawKind::Paper, "x").unwrap_err();
        assert!(err.to_string().contains("paper"));
        assert!(Controller::new(&cfg, Slot::Backlash, LawKind::Linear, "x").is_err());
    }

    #[test]
    fn snapshot_restore_hands_over_bumplessly() {
        let cfg = Config::default();
        let mut a = Controller::new(&cfg, Slot::Contact, LawKind::Linear, "a").unwrap();
        let mut b = Controller::new(&cfg, Slot::Contact, LawKind::Linear, "b").unwrap();
        let mut c = CycleSample::default();
        for k in 0..50 {
            c.tick = k;
            c.error = 0.01 * (k as f64 * 0.1).sin();
            a.update(&c);
        }
        b.restore(&a.snapshot());
        c.tick = 50;
        c.error = 0.003;
        assert_eq!(a.update(&c).u.to_bits(), b.update(&c).u.to_bits());
    }
}
