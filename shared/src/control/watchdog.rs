//! The plant's watchdog: what reaches the motor when no fresh command arrived by the
//! deadline. Shared by plant-proc's realtime loop and the in-process simulator's miss
//! injection, so a replayed miss pattern costs in the simulator exactly what it cost on
//! the wall clock.
//!
//! A command given in contact is held for `hold` missed ticks, then ramped linearly to
//! zero over `ramp` ticks: in contact the torque the load needs changes slowly, so the
//! held command is nearly right, and the ramp lets the load down instead of dropping it
//! into the gap. A command given in a traversal is one step of a plan that is only
//! valid for its tick: it is held for `traversal_hold` ticks and then drops to zero at
//! once (ramping a budget torque down would keep accelerating the motor toward the flank
//! at full authority).

use crate::wire::{ActuatorSample, HORIZON, ModeCode};

/// What the watchdog applied on a missed tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stage {
    /// Following the plan the last command carried (`ActuatorSample::horizon`).
    Plan,
    /// Holding the last command.
    Hold,
    /// Ramping the contact torque toward zero.
    Ramp,
    /// Zero torque.
    Zero,
}

impl Stage {
    /// The detail of the plant's `deadline_miss` event for this stage.
    pub fn detail(self) -> &'static str {
        match self {
            Stage::Plan => "no actuator command by the deadline; following the planned traversal",
            Stage::Hold => "no actuator command by the deadline; holding the last one",
            Stage::Ramp => "no actuator command by the deadline; ramping to zero (watchdog)",
            Stage::Zero => "no actuator command by the deadline; zero torque (watchdog)",
        }
    }
}

/// Hold-then-ramp watchdog. Pure; real-time path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watchdog {
    plan: [f64; HORIZON],
    plan_len: u32,
    hold: u32,
    traversal_hold: u32,
    ramp: u32,
    last: f64,
    last_in_contact: bool,
    misses_in_row: u32,
}

impl Watchdog {
    /// Holds a contact command for `hold_ticks` and then ramps it over `ramp_ticks` (0:
    /// steps to zero); holds a traversal command for `traversal_hold_ticks`, then zero.
    pub fn new(hold_ticks: u32, ramp_ticks: u32, traversal_hold_ticks: u32) -> Self {
        Self {
            plan: [0.0; HORIZON],
            plan_len: 0,
            hold: hold_ticks,
            traversal_hold: traversal_hold_ticks,
            ramp: ramp_ticks,
            last: 0.0,
            last_in_contact: true,
            misses_in_row: 0,
        }
    }

    /// From the `[watchdog]` settings at control period `period_s`.
    pub fn from_settings(w: &crate::config::WatchdogSection, period_s: f64) -> Self {
        let ticks = |s: f64| (s / period_s).round().clamp(0.0, f64::from(u32::MAX)) as u32;
        Self::new(ticks(w.hold_s), ticks(w.ramp_s), ticks(w.traversal_hold_s))
    }

    /// A fresh command arrived in time: it is applied and remembered. `mode` is the
    /// supervisor's mode code of the command (`ActuatorSample::mode`).
    pub fn command(&mut self, torque_nm: f64, mode: u8) -> f64 {
        self.misses_in_row = 0;
        self.last = torque_nm;
        self.last_in_contact = mode == ModeCode::Contact as u8;
        self.plan_len = 0;
        torque_nm
    }

    /// A fresh command with the torques planned after it (`ActuatorSample`): on missed
    /// ticks the plan is followed first, then its last torque is held and ramped down as a
    /// contact command (a plan ends where the flank is met).
    pub fn command_sample(&mut self, a: &ActuatorSample) -> f64 {
        let torque = self.command(a.torque, a.mode);
        let plan = a.plan();
        if plan.iter().all(|t| t.is_finite()) {
            self.plan[..plan.len()].copy_from_slice(plan);
            self.plan_len = plan.len() as u32;
        }
        torque
    }

    /// The deadline passed without a command: the torque to apply, and the stage.
    pub fn miss(&mut self) -> (f64, Stage) {
        self.misses_in_row = self.misses_in_row.saturating_add(1);
        if self.misses_in_row <= self.plan_len {
            return (self.plan[self.misses_in_row as usize - 1], Stage::Plan);
        }
        let planned = self.plan_len > 0;
        let (last, in_contact) = if planned {
            (self.plan[self.plan_len as usize - 1], true)
        } else {
            (self.last, self.last_in_contact)
        };
        let missed = self.misses_in_row - self.plan_len;
        let hold = if in_contact { self.hold } else { self.traversal_hold };
        if missed <= hold {
            return (last, Stage::Hold);
        }
        let into_ramp = missed - hold;
        if in_contact && into_ramp < self.ramp {
            let left = 1.0 - f64::from(into_ramp) / f64::from(self.ramp);
            (last * left, Stage::Ramp)
        } else {
            (0.0, Stage::Zero)
        }
    }

    /// Consecutive missed ticks so far (0 after a command).
    pub fn misses_in_row(&self) -> u32 {
        self.misses_in_row
    }

    /// Ticks after the last command before the watchdog lets the load down: its plan,
    /// then the hold (which depends on the mode the command was given in).
    pub fn hold_ticks(&self) -> u32 {
        let hold =
            if self.last_in_contact || self.plan_len > 0 { self.hold } else { self.traversal_hold };
        self.plan_len + hold
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_contact_command_is_held_then_ramped_to_zero_without_a_step() {
        let mut w = Watchdog::new(3, 4, 1);
        assert_eq!(w.command(8.0, ModeCode::Contact as u8), 8.0);
        let torques: Vec<f64> = (0..9).map(|_| w.miss().0).collect();
        assert_eq!(torques, [8.0, 8.0, 8.0, 6.0, 4.0, 2.0, 0.0, 0.0, 0.0]);
        // The largest step of the ramp is a quarter of the held torque, not all of it.
        let steps = torques.windows(2).map(|p| (p[0] - p[1]).abs()).fold(0.0, f64::max);
        assert_eq!(steps, 2.0);
        assert_eq!(w.misses_in_row(), 9);
        assert_eq!(w.command(1.0, ModeCode::Contact as u8), 1.0);
        assert_eq!(w.miss(), (1.0, Stage::Hold));
    }

    #[test]
    fn a_traversal_command_is_held_then_dropped_at_once() {
        let mut w = Watchdog::new(40, 50, 2);
        w.command(95.0, ModeCode::Accelerate as u8);
        assert_eq!(w.miss(), (95.0, Stage::Hold));
        assert_eq!(w.miss(), (95.0, Stage::Hold));
        assert_eq!(w.miss(), (0.0, Stage::Zero));
    }

    #[test]
    fn a_planned_traversal_is_followed_then_held_and_ramped_as_contact() {
        let mut w = Watchdog::new(2, 2, 0);
        let mut a = ActuatorSample {
            torque: 95.0,
            mode: ModeCode::Accelerate as u8,
            horizon_len: 3,
            ..ActuatorSample::default()
        };
        a.horizon[..3].copy_from_slice(&[-80.0, -80.0, 0.5]);
        w.command_sample(&a);
        let got: Vec<(f64, Stage)> = (0..6).map(|_| w.miss()).collect();
        assert_eq!(
            got,
            [
                (-80.0, Stage::Plan),
                (-80.0, Stage::Plan),
                (0.5, Stage::Plan),
                (0.5, Stage::Hold),
                (0.5, Stage::Hold),
                (0.25, Stage::Ramp)
            ]
        );
        // A fresh command without a plan forgets the old one.
        w.command(1.0, ModeCode::Accelerate as u8);
        assert_eq!(w.miss(), (0.0, Stage::Zero));
    }

    #[test]
    fn no_ramp_steps_to_zero_after_the_hold() {
        let settings =
            crate::config::WatchdogSection { hold_s: 0.003, ramp_s: 0.0, traversal_hold_s: 0.0 };
        let mut w = Watchdog::from_settings(&settings, 1e-3);
        w.command(-4.0, ModeCode::Contact as u8);
        let stages: Vec<Stage> = (0..4).map(|_| w.miss().1).collect();
        assert_eq!(stages, [Stage::Hold, Stage::Hold, Stage::Hold, Stage::Zero]);
    }
}
