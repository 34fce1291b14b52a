//! Control laws, one per slot, with the lifecycle configure → activate → update per tick
//! → snapshot/restore for handover.
//!
//! Each law reads only the supervisor's [`CycleSample`] (built from encoder angles and
//! the reference), never simulation truth, and returns a [`ControlSample`]. The
//! supervisor composes the motor torque as `u + contact_gain · u_contact`.

use crate::config::{CompensatorGains, Config, LawKind};
use crate::design::{ContactDesign, LinearController, SNAPSHOT_LEN, design_contact_controller};
use crate::gap::GapEstimate;
use crate::landing::{Approach, LandingPlan};
use crate::wire::{
    ControlSample, CycleSample, FLAG_CREEP, ModeCode, NAME_LEN, STATE_LEN, Slot, encode_name,
};

const _: () = assert!(SNAPSHOT_LEN <= STATE_LEN);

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
    limit: f64,
}

impl Feedforward {
    /// From the nominal model. The feedforward is clipped at a fifth of the torque
    /// limit: a reference that asks for more than the drive can give (1 rad at 10 Hz
    /// needs (Jm+Jl)·ω²·A ≈ 1200 N·m) must not drive the loop into saturation and windup;
    /// feedback keeps the remaining authority.
    pub fn new(p: &crate::params::PlantParams, torque_limit_nm: f64) -> Self {
        Self { inertia: p.jm + p.jl, friction: p.cm + p.cl, limit: 0.2 * torque_limit_nm }
    }

    /// The feedforward torque for the reference of `cycle`, N·m, clipped to ±`limit`.
    pub fn torque(&self, cycle: &CycleSample) -> f64 {
        (self.inertia * cycle.dd_theta_r + self.friction * cycle.d_theta_r)
            .clamp(-self.limit, self.limit)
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
    "law `{law}` cannot run in slot `{slot}` (contact: linear, pi-p; backlash: paper, adaptive, pi-p, none)"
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
            design_contact_controller(&cfg.model_params(), &cfg.contact, cfg.timing.period_s)
                .map_err(|e| ConfigureError::Design(e.to_string()))?;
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
        Ok(match (slot, kind) {
            (Slot::Contact, LawKind::Linear) => Law::Linear {
                c: lin(),
                feedforward: cfg
                    .contact
                    .feedforward
                    .then(|| Feedforward::new(&cfg.model_params(), cfg.supervisor.torque_limit_nm)),
                bumpless: cfg.contact.bumpless_return,
            },
            (Slot::Contact, LawKind::PiP) => Law::PiPContact(lin()),
            (Slot::Backlash, LawKind::Paper) => {
                Law::Paper(Compensator::new(cfg.compensator, cfg.timing.period_s))
            }
            (Slot::Backlash, LawKind::Adaptive) => Law::Adaptive(LandingPlan::new(
                cfg.adaptive,
                &cfg.model_params(),
                cfg.supervisor.torque_limit_nm,
                cfg.timing.period_s,
            )),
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
            Law::Linear { c, feedforward, bumpless } => {
                let ff = feedforward.map_or(0.0, |f| f.torque(cycle));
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
                let u = if clipped {
                    c.update_integrator_frozen(cycle.error)
                } else {
                    c.update(cycle.error)
                };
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
                    let omega_d = cycle.omega_m_hat - cycle.omega_l_hat;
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
        let mut out = [0.0; STATE_LEN];
        match &self.law {
            Law::Linear { c, .. } | Law::PiPContact(c) => {
                out[..SNAPSHOT_LEN].copy_from_slice(&c.snapshot())
            }
            Law::Paper(c) => out[0] = c.previous_e_omega.unwrap_or(f64::NAN),
            Law::Adaptive(_) | Law::PiPGap { .. } | Law::None => {}
        }
        // The feedforward of the previous tick is part of the linear law's state (its
        // anti-windup and bumpless tests use it); the design's snapshot leaves slot 6 spare.
        if matches!(self.law, Law::Linear { .. }) {
            out[6] = self.last_ff;
        }
        out
    }

    /// Takes over another instance's state (same law) for a bumpless switch.
    pub fn restore(&mut self, state: &[f64; STATE_LEN]) {
        if matches!(self.law, Law::Linear { .. }) && state[6].is_finite() {
            self.last_ff = state[6];
        }
        match &mut self.law {
            Law::Linear { c, .. } | Law::PiPContact(c) => {
                let mut s = [0.0; SNAPSHOT_LEN];
                s.copy_from_slice(&state[..SNAPSHOT_LEN]);
                c.restore(&s);
            }
            Law::Paper(c) => c.previous_e_omega = state[0].is_finite().then_some(state[0]),
            Law::Adaptive(_) | Law::PiPGap { .. } | Law::None => {}
        }
    }
}

/// Why a controller instance could not be configured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigureError {
    /// The contact controller design failed.
    #[error("contact controller design failed: {0}")]
    Design(String),
    /// The law does not fit the slot.
    #[error(transparent)]
    Slot(#[from] LawSlotError),
}

#[cfg(test)]
mod tests {
    use super::*;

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
