//! The in-process simulator: the very objects the processes run, called in the same
//! order as the lockstep process set, so `lashctl sim` and a lockstep multi-process run
//! of the same configuration give the same trace bit for bit.
//!
//! Per tick k: plant `sense(k)` → reference(k) → supervisor `begin_tick` → contact and
//! backlash controllers `update` → supervisor `finish_tick` → plant `actuate`.

use crate::analysis::metrics::{Metrics, MetricsSpec, compute};
use crate::analysis::misses::{Miss, MissPattern};
use crate::analysis::trace::TraceRow;
use crate::config::Config;
use crate::control::laws::{ConfigureError, Controller};
use crate::control::tick::SupervisorCore;
use crate::control::watchdog::{Stage, Watchdog};
use crate::io::driver::{Driver, SimDriver};
use crate::model::plant::PlantError;
use crate::model::reference::Signal;
use crate::wire::{
    ActuatorSample, ControlSample, CycleSample, EventKind, EventSample, FLAG_END_OF_RUN,
    FLAG_MISSED, ReferenceSample, SensorSample, Slot,
};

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
    /// More ticks than the in-memory trace may hold.
    #[error(
        "timing.duration_s = {duration_s} s is {ticks} ticks: an in-process run keeps its trace in memory, at most {MAX_TRACE_BYTES_TEXT} ({max} ticks of {row_bytes} bytes); shorten the run or run the process set (`lashctl up`), which records as it goes"
    )]
    TooLong {
        /// The configured duration, s.
        duration_s: f64,
        /// Its ticks.
        ticks: u64,
        /// The most ticks allowed.
        max: u64,
        /// Bytes of one trace row.
        row_bytes: usize,
    },
}

/// The most memory an in-process run's trace may take: a run of 10⁸ ticks (`--duration
/// 100000` at 1 kHz) would need 24 GB and be killed by the kernel instead.
pub const MAX_TRACE_BYTES: u64 = 2 << 30;
const MAX_TRACE_BYTES_TEXT: &str = "2 GiB";

/// The most ticks an in-process run may have ([`MAX_TRACE_BYTES`] of rows).
pub fn max_ticks() -> u64 {
    MAX_TRACE_BYTES / std::mem::size_of::<TraceRow>() as u64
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
    simulate_with_misses(cfg, &MissPattern::default())
}

/// Runs the configuration in one process with the plant's realtime semantics at the
/// ticks of `misses`: the command of a missed tick does not arrive in time and the plant
/// applies its watchdog's torque ([`Watchdog`], `[watchdog]`). The first tick of a burst
/// is one the loop computed too late (its command is dropped); the loop sees none of the
/// burst's other ticks and resumes on the sample after it, over the ticks that passed —
/// the view a stalled supervisor has when it catches up on the newest sample. Every tick
/// has a trace row; a missed one carries [`FLAG_MISSED`] and the torque that was applied.
pub fn simulate_with_misses(cfg: &Config, misses: &MissPattern) -> Result<SimOutput, SimError> {
    simulate_observed(cfg, misses, &mut |_| {})
}

/// The samples of one simulated tick, as the loop's topics would carry them.
#[derive(Debug, Clone, Copy)]
pub struct TickSamples<'a> {
    /// `sensor(k)`.
    pub sensor: &'a SensorSample,
    /// `reference(k)`.
    pub reference: &'a ReferenceSample,
    /// `cycle(k)`; `None` when the loop was stalled and never saw tick k.
    pub cycle: Option<&'a CycleSample>,
    /// `control/contact(k)` and `control/backlash(k)`, when the loop saw tick k.
    pub control: Option<[&'a ControlSample; 2]>,
    /// `actuator(k)`, when the loop saw tick k.
    pub actuator: Option<&'a ActuatorSample>,
}

/// [`simulate_with_misses`], showing `observe` every tick's samples as they are made
/// (what `lashctl sim --out FILE.mcap` records as the loop's topics).
pub fn simulate_observed(
    cfg: &Config,
    misses: &MissPattern,
    observe: &mut dyn FnMut(&TickSamples<'_>),
) -> Result<SimOutput, SimError> {
    crate::control::validate(cfg)?;
    let ticks = cfg.timing.ticks().ok_or(SimError::Endless)?;
    if ticks > max_ticks() {
        return Err(SimError::TooLong {
            duration_s: cfg.timing.duration_s,
            ticks,
            max: max_ticks(),
            row_bytes: std::mem::size_of::<TraceRow>(),
        });
    }
    let mut driver = SimDriver::new(cfg)?;
    let reference = ReferenceSource::new(cfg.reference.signal()?, cfg.timing.period_s);
    let mut supervisor = SupervisorCore::new(cfg);
    let mut contact =
        Controller::new(cfg, Slot::Contact, cfg.laws.contact, DEFAULT_CONTACT_INSTANCE)?;
    let mut backlash =
        Controller::new(cfg, Slot::Backlash, cfg.laws.backlash, DEFAULT_BACKLASH_INSTANCE)?;
    let mut watchdog = Watchdog::from_settings(&cfg.watchdog, cfg.timing.period_s);
    let mut rows: Vec<TraceRow> = Vec::with_capacity(ticks.min(1 << 20) as usize);
    let mut events = Vec::new();
    let mut missed_so_far = 0u64;
    for k in 0..ticks {
        let mut sensor = driver.sense(k);
        sensor.deadline_misses = missed_so_far;
        if k + 1 == ticks {
            sensor.flags |= FLAG_END_OF_RUN;
        }
        let r = reference.sample(k);
        let miss = misses.at(k, ticks);
        let missed = miss.is_some();
        // Inside a burst (never its first tick, so there is a row before it).
        let stalled = rows.last().copied().filter(|_| miss == Some(Miss::Stalled));
        let torque = if let Some(previous) = stalled {
            // The loop is stalled: it never sees this tick.
            let (torque, stage) = watchdog.miss();
            observe(&TickSamples {
                sensor: &sensor,
                reference: &r,
                cycle: None,
                control: None,
                actuator: None,
            });
            rows.push(TraceRow::missed(&sensor, r.theta, &previous, torque));
            events.push(miss_event(k, torque, stage));
            torque
        } else {
            let cycle = supervisor.begin_tick(&sensor, &r);
            let c = contact.update(&cycle);
            let b = backlash.update(&cycle);
            let (act, ev) = supervisor.finish_tick(&cycle, Some(&c), Some(&b));
            observe(&TickSamples {
                sensor: &sensor,
                reference: &r,
                cycle: Some(&cycle),
                control: Some([&c, &b]),
                actuator: Some(&act),
            });
            events.extend(ev.iter().copied());
            let mut row = TraceRow::from_parts(&sensor, &cycle, &act);
            if missed {
                // Computed, but too late: the plant never applied it.
                let (torque, stage) = watchdog.miss();
                row.torque = torque;
                row.flags |= FLAG_MISSED;
                events.push(miss_event(k, torque, stage));
            } else {
                watchdog.command_sample(&act);
            }
            let torque = row.torque;
            rows.push(row);
            torque
        };
        missed_so_far += u64::from(missed);
        driver.actuate(torque);
    }
    Ok(SimOutput { rows, events })
}

/// The plant's `deadline_miss` event for a missed tick.
fn miss_event(tick: u64, torque: f64, stage: Stage) -> EventSample {
    EventSample::new(tick, EventKind::DeadlineMiss, torque, stage.detail())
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

/// docs/architecture.md §5 metrics of a trace of `cfg`.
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
    /// told. A landing kicks the load's speed; without the hysteresis on the direction
    /// signal (`adaptive.landing_hysteresis_nm`) that kick would flip it and send the
    /// motor back across the gap two or three times per reversal.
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

    /// A nominal run of `c` with the ticks `burst` missed: its rows, metrics and the
    /// ticks at which the mode changed.
    fn run_missing(
        c: Compensation,
        burst: std::ops::Range<u64>,
    ) -> (Vec<TraceRow>, Metrics, Vec<u64>) {
        let mut cfg = scenario("nominal").unwrap();
        Overrides { compensation: Some(c), ..Overrides::default() }.apply(&mut cfg);
        let text: String = std::iter::once("tick".to_string())
            .chain(burst.map(|k| k.to_string()))
            .collect::<Vec<_>>()
            .join("\n");
        let misses = MissPattern::from_events_csv(&text, "burst").unwrap();
        let out = simulate_with_misses(&cfg, &misses).unwrap();
        let m = metrics(&cfg, &out.rows);
        let changes = out
            .events
            .iter()
            .filter(|e| e.kind == EventKind::ModeChange as u32)
            .map(|e| e.tick)
            .collect();
        (out.rows, m, changes)
    }

    /// The ticks at which a traversal of the miss-free run begins in the steady window.
    fn traversal_starts(rows: &[TraceRow]) -> Vec<u64> {
        rows.windows(2)
            .filter(|w| w[0].mode == 0 && w[1].mode != 0 && w[1].t >= 6.25)
            .map(|w| w[1].tick)
            .collect()
    }

    /// A 20-tick stall 12 ticks into an adaptive traversal (the motor at full budget
    /// torque): the plant follows the plan the last command carried, and the traversal
    /// lands as softly as without the stall, with no extra mode change. (Before the plan,
    /// the watchdog held the budget torque 3 ticks and then coasted: 9.7 rad/s.)
    #[test]
    fn a_burst_of_misses_during_a_traversal_is_bridged_by_the_planned_horizon() {
        let (rows, clean, _) = run_missing(Compensation::Adaptive, 0..0);
        let start = traversal_starts(&rows)[0];
        let (rows, stalled, changes) = run_missing(Compensation::Adaptive, start + 12..start + 32);
        assert_eq!(stalled.deadline_misses, 20);
        assert_eq!(rows.len(), 12_500, "every tick has a row");
        assert_eq!(rows.iter().filter(|r| r.flags & FLAG_MISSED != 0).count(), 20);
        assert!(
            stalled.max_impact_velocity <= clean.max_impact_velocity.max(0.05),
            "landing {} rad/s against {} without the stall",
            stalled.max_impact_velocity,
            clean.max_impact_velocity
        );
        assert_eq!(stalled.impacts, clean.impacts);
        let (_, _, clean_changes) = run_missing(Compensation::Adaptive, 0..0);
        assert_eq!(changes.len(), clean_changes.len(), "{changes:?} against {clean_changes:?}");
    }

    /// A 20-tick stall in contact: the watchdog holds the contact command, the loop
    /// resumes on the newest sample without a mode change, and tracking is as good.
    #[test]
    fn a_burst_of_misses_in_contact_changes_no_mode_and_costs_next_to_nothing() {
        for c in [Compensation::Adaptive, Compensation::Paper] {
            let (_, clean, clean_changes) = run_missing(c, 0..0);
            let (rows, stalled, changes) = run_missing(c, 9000..9020);
            assert!(rows[9000..9020].iter().all(|r| r.mode == 0), "{c:?}: in contact");
            assert_eq!(changes, clean_changes, "{c:?}");
            assert!(stalled.rms_error <= 1.5 * clean.rms_error, "{c:?}: {stalled:?} vs {clean:?}");
            assert!(
                stalled.mean_impact_velocity <= 2.0 * clean.mean_impact_velocity,
                "{c:?}: {stalled:?} vs {clean:?}"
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
