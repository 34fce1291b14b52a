//! Stage 4 of the supervisor's tick: compose the laws' outputs into one safe torque
//! (docs/architecture.md §4). The laws themselves run in the controller processes (or
//! the simulator) between the two halves of the tick; this stage takes what the active
//! instances computed: a missing or non-finite value falls back to zero torque, the
//! torque is clipped to the limit, and the active outputs are kept for the standbys'
//! handover.

use crate::config::LawKind;
use crate::control::supervisor::Mode;
use crate::control::tick::TickEvents;
use crate::wire::{
    ControlSample, CycleSample, EventKind, EventSample, FLAG_FALLBACK, FLAG_SATURATED, ModeCode,
    NAME_LEN, STATE_LEN,
};

/// What the active instances computed at the previous tick, for the standbys of this
/// one (the handover fields of the cycle sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Handover {
    /// Per slot (contact, backlash): the active instance's output, N·m (0 if none).
    pub u: [f64; 2],
    /// Per slot: its state snapshot.
    pub state: [[f64; STATE_LEN]; 2],
    /// Per slot: its instance name (zeros if none).
    pub active: [[u8; NAME_LEN]; 2],
    /// Per slot: its law's code (0 if none).
    pub law: [u8; 2],
}

/// The composed torque of a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Composed {
    /// N·m, finite and within the limit.
    pub torque: f64,
    /// `FLAG_FALLBACK` and `FLAG_SATURATED` as they apply.
    pub flags: u32,
}

/// The compose stage.
#[derive(Debug, Clone)]
pub struct Composer {
    torque_limit_nm: f64,
    active_prev: [Option<ControlSample>; 2],
    /// The contact controller's last finite output, N·m.
    demand: f64,
}

/// The U− that (25)/(27)'s |U−| < μ exit tests at this tick: the backlash slot's
/// output when it runs the paper's deceleration law (other laws have no U−).
pub fn deceleration_output(cycle: &CycleSample, backlash: Option<&ControlSample>) -> Option<f64> {
    backlash
        .filter(|b| cycle.mode == ModeCode::Decelerate as u8 && b.law == LawKind::Paper.code())
        .map(|b| b.u)
}

impl Composer {
    /// A composer that clips to `torque_limit_nm`.
    pub fn new(torque_limit_nm: f64) -> Self {
        Self { torque_limit_nm, active_prev: [None; 2], demand: 0.0 }
    }

    /// The law the backlash slot's active instance ran at the previous tick, if any.
    pub fn backlash_law(&self) -> Option<u8> {
        self.active_prev[1].map(|c| c.law)
    }

    /// The contact controller's last finite output, N·m.
    pub fn demand(&self) -> f64 {
        self.demand
    }

    /// The previous tick's active outputs, for this tick's standbys.
    pub fn handover(&self) -> Handover {
        let a = &self.active_prev;
        Handover {
            u: [0, 1].map(|i| a[i].map_or(0.0, |c| c.u)),
            state: [0, 1].map(|i| a[i].map_or([0.0; STATE_LEN], |c| c.state)),
            active: [0, 1].map(|i| a[i].map_or([0; NAME_LEN], |c| c.instance)),
            law: [0, 1].map(|i| a[i].map_or(0, |c| c.law)),
        }
    }

    /// The torque of this tick in `mode` from the active outputs (`None` = missing). On
    /// a resync tick (`hold`: the torque the plant reported applying) that is continued
    /// instead. Real-time path.
    pub fn compose(
        &mut self,
        cycle: &CycleSample,
        mode: Mode,
        contact: Option<&ControlSample>,
        backlash: Option<&ControlSample>,
        hold: Option<f64>,
        events: &mut TickEvents,
    ) -> Composed {
        let mut flags = 0;
        let u_c = contact.map(|c| c.u);
        let requested = match mode {
            Mode::Contact => u_c,
            Mode::Backlash(_) => match (backlash, u_c) {
                (Some(b), Some(uc)) => Some(b.u + b.contact_gain * uc),
                (Some(b), None) if b.contact_gain == 0.0 => Some(b.u),
                _ => None,
            },
        };
        let torque = match requested {
            Some(u) if u.is_finite() => u,
            other => {
                flags |= FLAG_FALLBACK;
                let (value, what) = match other {
                    Some(u) => (u, "non-finite controller output; zero torque"),
                    None => (f64::NAN, "controller output missing; zero torque"),
                };
                events.push(EventSample::new(cycle.tick, EventKind::RejectedValue, value, what));
                0.0
            }
        };
        let torque = hold.unwrap_or(torque);
        let limit = self.torque_limit_nm;
        let torque = if torque.abs() > limit {
            flags |= FLAG_SATURATED;
            torque.signum() * limit
        } else {
            torque
        };
        if let Some(uc) = u_c.filter(|u| u.is_finite()) {
            self.demand = uc;
        }
        self.active_prev = [
            contact.filter(|c| c.u.is_finite()).copied(),
            backlash.filter(|c| c.u.is_finite()).copied(),
        ];
        Composed { torque, flags }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::supervisor::Episode;

    fn out(u: f64, contact_gain: f64) -> ControlSample {
        ControlSample { u, contact_gain, ..ControlSample::default() }
    }

    fn backlash_mode() -> Mode {
        Mode::Backlash(Episode::entered(1))
    }

    #[test]
    fn in_the_gap_the_backlash_output_adds_its_share_of_the_contact_output() {
        let mut c = Composer::new(100.0);
        let cycle = CycleSample::default();
        let mut ev = TickEvents::default();
        let got = c.compose(
            &cycle,
            backlash_mode(),
            Some(&out(4.0, 0.0)),
            Some(&out(10.0, 0.5)),
            None,
            &mut ev,
        );
        assert_eq!(got, Composed { torque: 12.0, flags: 0 });
        let got = c.compose(&cycle, backlash_mode(), None, Some(&out(10.0, 0.0)), None, &mut ev);
        assert_eq!(got.torque, 10.0, "a backlash law that needs no contact output");
        let got = c.compose(&cycle, backlash_mode(), None, Some(&out(10.0, 0.5)), None, &mut ev);
        assert_eq!(got, Composed { torque: 0.0, flags: FLAG_FALLBACK }, "one that needs it");
        assert_eq!(ev.iter().count(), 1);
    }

    #[test]
    fn the_torque_is_clipped_and_a_resync_tick_holds_the_plants_torque() {
        let mut c = Composer::new(50.0);
        let cycle = CycleSample::default();
        let mut ev = TickEvents::default();
        let got = c.compose(&cycle, Mode::Contact, Some(&out(-80.0, 0.0)), None, None, &mut ev);
        assert_eq!(got, Composed { torque: -50.0, flags: FLAG_SATURATED });
        let got =
            c.compose(&cycle, Mode::Contact, Some(&out(-80.0, 0.0)), None, Some(7.0), &mut ev);
        assert_eq!(got, Composed { torque: 7.0, flags: 0 });
        assert_eq!(ev.iter().count(), 0);
    }

    #[test]
    fn only_finite_active_outputs_are_handed_over_and_kept_as_the_demand() {
        let mut c = Composer::new(100.0);
        let cycle = CycleSample::default();
        let mut ev = TickEvents::default();
        let paper =
            ControlSample { law: LawKind::Paper.code(), u: 3.0, ..ControlSample::default() };
        c.compose(&cycle, Mode::Contact, Some(&out(6.0, 0.0)), Some(&paper), None, &mut ev);
        let h = c.handover();
        assert_eq!((h.u, h.law), ([6.0, 3.0], [0, LawKind::Paper.code()]));
        assert_eq!(c.demand(), 6.0);
        c.compose(&cycle, Mode::Contact, Some(&out(f64::NAN, 0.0)), None, None, &mut ev);
        assert_eq!(c.handover().u, [0.0, 0.0]);
        assert_eq!(c.demand(), 6.0, "a non-finite output is no demand");
        assert_eq!(c.backlash_law(), None);
    }

    #[test]
    fn the_mu_exit_reads_only_the_papers_deceleration_output() {
        let paper =
            ControlSample { law: LawKind::Paper.code(), u: 0.2, ..ControlSample::default() };
        let none = ControlSample { law: LawKind::None.code(), ..ControlSample::default() };
        let decel = CycleSample { mode: ModeCode::Decelerate as u8, ..CycleSample::default() };
        let accel = CycleSample { mode: ModeCode::Accelerate as u8, ..CycleSample::default() };
        assert_eq!(deceleration_output(&decel, Some(&paper)), Some(0.2));
        assert_eq!(deceleration_output(&decel, Some(&none)), None);
        assert_eq!(deceleration_output(&accel, Some(&paper)), None);
        assert_eq!(deceleration_output(&decel, None), None);
    }
}
