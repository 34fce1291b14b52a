//! The in-process simulator: the very objects the processes run, called in the same
//! order as the lockstep process set, so `lashctl sim` and a lockstep multi-process run
//! of the same configuration give the same trace bit for bit.
//!
//! Per tick k: plant `sense(k)` → reference(k) → supervisor `begin_tick` → contact and
//! backlash controllers `update` → supervisor `finish_tick` → plant `actuate`.

use crate::config::Config;
use crate::control::{ConfigureError, Controller};
use crate::driver::{Driver, SimDriver};
use crate::metrics::{Metrics, MetricsSpec, compute};
use crate::plant::PlantError;
use crate::reference::Signal;
use crate::supervisor::SupervisorCore;
use crate::trace::TraceRow;
use crate::wire::{EventSample, FLAG_END_OF_RUN, ReferenceSample, Slot};

/// Default instance names, as launch.sh starts them.
pub const DEFAULT_CONTACT_INSTANCE: &str = "contact-a";
/// Default backlash instance name.
pub const DEFAULT_BACKLASH_INSTANCE: &str = "backlash-a";

/// The reference generator: θr at plant ticks.
#[derive(Debug, Clone)]
pub struct ReferenceSource {
    signal: Signal,
    period_s: f64,
}

impl ReferenceSource {
    /// A source for `signal` at control period `period_s`.
    pub fn new(signal: Signal, period_s: f64) -> Self {
        Self { signal, period_s }
    }

    /// The reference sample for tick k. Real-time path.
    pub fn sample(&self, tick: u64) -> ReferenceSample {
        let t = tick as f64 * self.period_s;
        let p = self.signal.at(t);
        ReferenceSample {
            tick,
            t,
            theta: p.theta,
            d_theta: p.d_theta,
            dd_theta: p.dd_theta,
            flags: 0,
            reserved: 0,
        }
    }
}

/// A simulation that could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The plant rejected its parameters.
    #[error(transparent)]
    Plant(#[from] PlantError),
    /// A controller could not be configured.
    #[error(transparent)]
    Controller(#[from] ConfigureError),
    /// An endless run cannot be simulated in process.
    #[error("timing.duration_s = 0 (endless) cannot be simulated in process; give --duration")]
    Endless,
}

/// What a simulation yields.
#[derive(Debug, Clone)]
pub struct SimOutput {
    /// One row per tick.
    pub rows: Vec<TraceRow>,
    /// Supervisor events in order.
    pub events: Vec<EventSample>,
}

/// Runs the configuration in one process.
pub fn simulate(cfg: &Config) -> Result<SimOutput, SimError> {
    cfg.validate()?;
    let ticks = cfg.timing.ticks().ok_or(SimError::Endless)?;
    let mut driver = SimDriver::new(cfg)?;
    let reference = ReferenceSource::new(cfg.reference.signal()?, cfg.timing.period_s);
    let mut supervisor = SupervisorCore::new(cfg);
    let mut contact =
        Controller::new(cfg, Slot::Contact, cfg.laws.contact, DEFAULT_CONTACT_INSTANCE)?;
    let mut backlash =
        Controller::new(cfg, Slot::Backlash, cfg.laws.backlash, DEFAULT_BACKLASH_INSTANCE)?;
    let mut rows = Vec::with_capacity(ticks.min(1 << 20) as usize);
    let mut events = Vec::new();
    for k in 0..ticks {
        let mut sensor = driver.sense(k);
        if k + 1 == ticks {
            sensor.flags |= FLAG_END_OF_RUN;
        }
        let r = reference.sample(k);
        let cycle = supervisor.begin_tick(&sensor, &r);
        let c = contact.update(&cycle);
        let b = backlash.update(&cycle);
        let (act, ev) = supervisor.finish_tick(&cycle, Some(&c), Some(&b));
        events.extend(ev.iter().copied());
        rows.push(TraceRow::from_parts(&sensor, &cycle, &act));
        driver.actuate(act.torque);
    }
    Ok(SimOutput { rows, events })
}

/// The metrics specification of a run configuration (true backlash, reference period).
pub fn metrics_spec(cfg: &Config) -> MetricsSpec {
    MetricsSpec {
        true_backlash_rad: cfg.plant.backlash_rad,
        reference_frequency_hz: cfg.reference.periodic_frequency_hz(),
        duration_s: cfg.timing.ticks().unwrap_or(0) as f64 * cfg.timing.period_s,
        backlash_drift_to_rad: cfg.plant.backlash_drift_to_rad,
    }
}

/// DESIGN §5 metrics of a trace of `cfg`.
pub fn metrics(cfg: &Config, rows: &[TraceRow]) -> Metrics {
    let records: Vec<_> = rows.iter().map(TraceRow::record).collect();
    compute(&records, &metrics_spec(cfg))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Compensation, Overrides, scenario};
    use crate::wire::ModeCode;

    fn run(c: Compensation) -> (Vec<TraceRow>, Metrics) {
        let mut cfg = scenario("nominal").unwrap();
        Overrides { compensation: Some(c), ..Overrides::default() }.apply(&mut cfg);
        let out = simulate(&cfg).unwrap();
        let m = metrics(&cfg, &out.rows);
        (out.rows, m)
    }

    /// The targets on the standard scenario (0.16 Hz, true backlash 0.1): the
    /// paper's strategy against the same contact controller without compensation, and
    /// against the PI/P switching of the paper's reference [3].
    #[test]
    fn on_the_nominal_scenario_paper_beats_none_and_pi_p() {
        let (_, none) = run(Compensation::None);
        let (_, pip) = run(Compensation::PiP);
        let (_, paper) = run(Compensation::Paper);
        assert!(
            paper.mean_impact_velocity * 20.0 <= none.mean_impact_velocity,
            "impact velocity: paper {} vs none {}",
            paper.mean_impact_velocity,
            none.mean_impact_velocity
        );
        assert!(
            paper.rms_error * 4.0 <= none.rms_error,
            "rms: paper {} vs none {}",
            paper.rms_error,
            none.rms_error
        );
        assert!(paper.mean_impact_velocity < pip.mean_impact_velocity);
    }

    /// Regression pin for the tuning: in the steady window (one period of the 0.16 Hz
    /// sine, two reversals) the supervisor crosses the gap exactly once per reversal. The
    /// bounce cycles this replaced came from the contact controller slamming the motor
    /// into the flank after eq. (25) and from an integrator-driven direction indicator.
    #[test]
    fn the_nominal_run_crosses_the_gap_once_per_reversal() {
        let (rows, _) = run(Compensation::Paper);
        let episodes = rows
            .windows(2)
            .filter(|w| {
                w[0].t >= 6.25
                    && w[0].mode == ModeCode::Contact as u8
                    && w[1].mode == ModeCode::Accelerate as u8
            })
            .count();
        assert_eq!(episodes, 2);
    }

    fn run_gap(c: Compensation, gap: f64) -> (Vec<TraceRow>, Metrics) {
        let mut cfg = scenario("nominal").unwrap();
        Overrides { compensation: Some(c), backlash_rad: Some(gap), ..Overrides::default() }
            .apply(&mut cfg);
        let out = simulate(&cfg).unwrap();
        let m = metrics(&cfg, &out.rows);
        (out.rows, m)
    }

    /// The adaptive strategy, like the paper's on its nominal gap, crosses once per
    /// reversal in the steady window — on every gap of the issue, none of which it was
    /// told. Regression: a landing's kick to the load's speed used to flip the direction
    /// signal and send the motor back across the gap two or three times per reversal
    /// (`adaptive.landing_hysteresis_nm`).
    #[test]
    fn adaptive_crosses_every_gap_once_per_reversal() {
        for gap in [0.05, 0.08, 0.1, 0.12, 0.15, 0.2] {
            let (rows, _) = run_gap(Compensation::Adaptive, gap);
            let episodes = rows
                .windows(2)
                .filter(|w| {
                    w[0].t >= 6.25
                        && w[0].mode != ModeCode::Accelerate as u8
                        && w[1].mode == ModeCode::Accelerate as u8
                })
                .count();
            assert_eq!(episodes, 2, "G = {gap}");
        }
    }

    /// Far outside the prior (a fifth and three times the nominal gap) the loop stays
    /// safe: the torque within its limit, no worse than no compensation.
    #[test]
    fn adaptive_stays_safe_and_beats_none_on_gaps_far_outside_its_prior() {
        let limit = Config::default().supervisor.torque_limit_nm;
        for gap in [0.02, 0.3] {
            let (rows, adaptive) = run_gap(Compensation::Adaptive, gap);
            let (_, none) = run_gap(Compensation::None, gap);
            assert!(rows.iter().all(|r| r.torque.abs() <= limit), "G = {gap}");
            assert!(adaptive.rms_error <= none.rms_error, "G = {gap}: {adaptive:?} vs {none:?}");
            assert!(
                adaptive.mean_impact_velocity <= none.mean_impact_velocity,
                "G = {gap}: {adaptive:?} vs {none:?}"
            );
        }
    }

    #[test]
    fn simulation_is_deterministic() {
        let (a, _) = run(Compensation::Paper);
        let (b, _) = run(Compensation::Paper);
        assert!(a.iter().zip(&b).all(|(x, y)| x.theta_l.to_bits() == y.theta_l.to_bits()
            && x.torque.to_bits() == y.torque.to_bits()));
    }
}
