//! Stage 5 of the supervisor's tick: plan the horizon (docs/architecture.md §4). A
//! traversal of the adaptive strategy carries the torques of its plan ahead in the
//! actuator sample, for the plant's watchdog to follow should the next commands miss
//! their deadlines (module `watchdog`). The stage holds no state of its own: it reads the
//! landing plan and the tick's cycle sample.

use crate::control::gap::GapEstimate;
use crate::control::landing::{Approach, LandingPlan};
use crate::control::supervisor::Mode;
use crate::wire::{ActuatorSample, CycleSample};

/// Writes the plan ahead of `torque`, the command of this tick, into `actuator` when an
/// adaptive traversal is under way in `mode`; leaves it empty otherwise. Real-time path.
pub fn plan_horizon(
    landing: &LandingPlan,
    cycle: &CycleSample,
    mode: Mode,
    torque: f64,
    actuator: &mut ActuatorSample,
) {
    let Mode::Backlash(_) = mode else { return };
    let est = GapEstimate::from_cycle(cycle);
    let speed = landing.cycle_speed(cycle);
    let ap = Approach::new(mode.direction(), cycle.theta_d, speed, &est);
    let n =
        landing.horizon(&ap, cycle.omega_m_hat, cycle.omega_l_hat, torque, &mut actuator.horizon);
    actuator.horizon_len = n as u32;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::control::supervisor::Episode;

    fn traversal(direction: i8) -> Mode {
        Mode::Backlash(Episode::entered(direction))
    }

    fn cycle(theta_d: f64) -> CycleSample {
        let a = Config::default().model.backlash_rad;
        CycleSample { theta_d, a_estimate: a, flank: [-a, a], ..CycleSample::default() }
    }

    #[test]
    fn a_traversal_from_a_flank_plans_torques_toward_the_other_and_stops_short_of_it() {
        let cfg = Config::default();
        let landing = LandingPlan::from_config(&cfg);
        let a = cfg.model.backlash_rad;
        for d in [1i8, -1] {
            let mut act = ActuatorSample::default();
            plan_horizon(&landing, &cycle(-f64::from(d) * a), traversal(d), 0.0, &mut act);
            let plan = act.plan();
            assert!(!plan.is_empty(), "direction {d}");
            assert!(f64::from(d) * plan[0] > 0.0, "direction {d}: accelerates toward the flank");
            assert!(plan.iter().all(|u| u.abs() <= cfg.supervisor.torque_limit_nm));
            // A millimetre short of the flank the plan creeps there and stops.
            let mut near = ActuatorSample::default();
            plan_horizon(&landing, &cycle(f64::from(d) * (a - 1e-3)), traversal(d), 0.0, &mut near);
            assert!(near.plan().len() < near.horizon.len(), "direction {d}: {:?}", near.plan());
        }
    }

    #[test]
    fn in_contact_no_plan_is_carried() {
        let cfg = Config::default();
        let mut act = ActuatorSample::default();
        plan_horizon(&LandingPlan::from_config(&cfg), &cycle(0.1), Mode::Contact, 5.0, &mut act);
        assert!(act.plan().is_empty());
    }
}
