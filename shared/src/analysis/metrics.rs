//! Tracking and impact metrics of a run (docs/architecture.md §5), computed from simulation
//! truth where the run has it and from the encoder readings where it does not.
//!
//! Every run, in-process or multi-process, ends in the same [`Metrics`] object so the
//! paper's figures can be compared by number. The metrics are taken over a *steady
//! window* that skips the start-up transient (see [`steady_window_start`]); within it:
//!
//! | field | definition |
//! |---|---|
//! | `rms_error` | √mean(e²), e = θr − θl, rad |
//! | `max_error` | max \|e\|, rad |
//! | `impacts` | ticks k with \|θd(k)\| > a_true and \|θd(k−1)\| ≤ a_true (re-engagement, either side) |
//! | `mean_impact_velocity` / `max_impact_velocity` | \|ωm − ωl\| at those ticks, rad/s |
//! | `torque_variation` | mean \|Tm(k) − Tm(k−1)\|, N·m per tick (chatter) |
//!
//! θd = θm − θl. The angles are the truth ones whenever the sensor samples carried them
//! (a simulated drive): an encoder's delay, resolution and noise would otherwise move the
//! impacts they define (found d ticks late after the speed has rung down, or counted at
//! every jitter across the edge). A hardware trace has only the readings, and the metrics
//! say which they rest on ([`Basis`]). The tick before k may lie just before the window start; the very first
//! tick of a trace has no predecessor and so is never an impact and adds no torque
//! step. With no qualifying tick a metric is 0, never NaN.
//!
//! [`MetricsAccumulator`] computes all of this in one pass, tick by tick, for processes
//! that must not keep the whole trace; [`compute`] is the same accumulator run over a
//! slice, so both give bit-identical results.

/// One control tick of simulation truth, as the metrics need it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickRecord {
    /// Tick time t_k = k·Ts, s.
    pub t: f64,
    /// Reference θr, rad.
    pub theta_r: f64,
    /// Motor angle θm, rad: truth when `truth`, else the encoder reading.
    pub theta_m: f64,
    /// Load angle θl, rad: truth when `truth`, else the encoder reading.
    pub theta_l: f64,
    /// The angles are simulation truth.
    pub truth: bool,
    /// Motor speed ωm (truth), rad/s.
    pub omega_m: f64,
    /// Load speed ωl (truth), rad/s.
    pub omega_l: f64,
    /// Motor torque Tm applied over [t_k, t_{k+1}), N·m.
    pub torque: f64,
    /// The supervisor's gap estimate â at this tick, rad (0 or non-finite: none).
    pub backlash_estimate: f64,
    /// The supervisor's mode code (0 contact, 1 accelerate, 2 decelerate).
    pub mode: u8,
    /// The tick's command missed its deadline (the plant's watchdog torque was applied).
    pub missed: bool,
}

/// The metrics object of docs/architecture.md §5, as printed by `lashctl sim --json` and written to
/// `metrics.json`. Field names are the JSON keys.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Metrics {
    /// √mean(e²) over the window, rad.
    pub rms_error: f64,
    /// max |e| over the window, rad.
    pub max_error: f64,
    /// Number of re-engagements (gap closing) in the window.
    pub impacts: u64,
    /// Mean |ωm − ωl| at the impacts, rad/s; 0 when there are none.
    pub mean_impact_velocity: f64,
    /// Max |ωm − ωl| at the impacts, rad/s; 0 when there are none.
    pub max_impact_velocity: f64,
    /// Mean |Tm(k) − Tm(k−1)| over the window, N·m per tick.
    pub torque_variation: f64,
    /// Start of the steady window, s (see [`steady_window_start`]).
    pub window_start_s: f64,
    /// Number of ticks in the window: how much the other numbers rest on.
    pub ticks_in_window: u64,
    /// The gap estimate â at the end of the run, rad (absent when the trace has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backlash_estimate_rad: Option<f64>,
    /// Mean time from leaving contact to landing, over the traversals that began in the
    /// window, s (absent when there were none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_traversal_s: Option<f64>,
    /// The longest such traversal, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_traversal_s: Option<f64>,
    /// Ticks of the whole run whose command missed its deadline.
    #[serde(default)]
    pub deadline_misses: u64,
    /// What the angles of the numbers above are.
    #[serde(default)]
    pub basis: Basis,
}

/// What a run's metrics rest on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Basis {
    /// Simulation truth on every tick.
    Truth,
    /// The encoder readings (on some tick or all: a hardware drive, or a trace without
    /// the truth columns).
    #[default]
    Readings,
}

/// What the metrics need to know about the run besides the trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MetricsSpec {
    /// Half-gap of the *plant* (not the controllers' nominal a), rad, ≥ 0: an impact is
    /// |θd| crossing it outwards.
    pub true_backlash_rad: f64,
    /// Fundamental frequency of the reference, Hz; `None` for non-periodic signals
    /// (step, chirp, table). A value that is not finite and > 0 counts as `None`.
    pub reference_frequency_hz: Option<f64>,
    /// Length of the run, s.
    pub duration_s: f64,
    /// The true half gap at the end of the run when it drifts linearly from
    /// `true_backlash_rad` over the run, rad.
    pub backlash_drift_to_rad: Option<f64>,
}

/// Ticks whose time lies at most this far below the window start still belong to the
/// window. Tick times are computed as k·Ts in floating point, so the tick that is meant
/// to sit exactly on the start (6250 × 1 ms for a 0.16 Hz period) can land a rounding
/// error below it; 1 ns is far below any control period, so it never admits a tick
/// that is really earlier.
const WINDOW_TOLERANCE_S: f64 = 1e-9;

/// Start of the steady window, s.
///
/// One reference period when the reference is slower than 1 Hz, else 1 s: the
/// transient of the contact loop (crossover ≈ 30 rad/s) is over well within 1 s, while a
/// slow reference needs a whole period to pass through every phase once. A
/// non-periodic reference (`None`) is treated like f ≥ 1 Hz, i.e. 1 s.
///
/// When the run is not longer than that start, the window is the second half of the run
/// (t ≥ duration/2), as docs/architecture.md §5 says: a run of *exactly* the start length
/// falls back too, because its ticks end at or just before t = duration and the window
/// would otherwise hold at most one tick.
pub fn steady_window_start(spec: &MetricsSpec) -> f64 {
    let nominal = match spec.reference_frequency_hz {
        Some(f) if f > 0.0 && f < 1.0 => 1.0 / f,
        _ => 1.0,
    };
    if spec.duration_s <= nominal { 0.5 * spec.duration_s } else { nominal }
}

/// The metrics of a whole trace (records in tick order). Same as feeding every record
/// to a [`MetricsAccumulator`].
pub fn compute(records: &[TickRecord], spec: &MetricsSpec) -> Metrics {
    let mut acc = MetricsAccumulator::new(spec);
    for r in records {
        acc.push(r);
    }
    acc.finish()
}

/// Streaming form of [`compute`]: push ticks in order as they happen, read the metrics
/// at the end. Constant memory, so a long-running process can keep one.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsAccumulator {
    backlash: f64,
    /// (end value, duration) of a linear drift of the true half gap.
    drift: Option<(f64, f64)>,
    /// The last gap estimate seen.
    estimate: Option<f64>,
    /// Start time of the traversal under way, s.
    traversal_start: Option<f64>,
    traversals: u64,
    /// Missed ticks of the whole run.
    misses: u64,
    /// Ticks pushed, and those of them on truth.
    pushed: u64,
    on_truth: u64,
    sum_traversal: f64,
    max_traversal: f64,
    window_start: f64,
    /// The previous tick pushed, in or out of the window: re-engagement and torque
    /// steps at the first window tick compare against it.
    previous: Option<TickRecord>,
    ticks: u64,
    sum_e2: f64,
    max_e: f64,
    impacts: u64,
    sum_impact_v: f64,
    max_impact_v: f64,
    torque_steps: u64,
    sum_torque_step: f64,
}

impl MetricsAccumulator {
    /// An empty accumulator for a run described by `spec`.
    pub fn new(spec: &MetricsSpec) -> Self {
        MetricsAccumulator {
            backlash: spec.true_backlash_rad,
            drift: spec.backlash_drift_to_rad.map(|to| (to, spec.duration_s)),
            estimate: None,
            traversal_start: None,
            traversals: 0,
            misses: 0,
            pushed: 0,
            on_truth: 0,
            sum_traversal: 0.0,
            max_traversal: 0.0,
            window_start: steady_window_start(spec),
            previous: None,
            ticks: 0,
            sum_e2: 0.0,
            max_e: 0.0,
            impacts: 0,
            sum_impact_v: 0.0,
            max_impact_v: 0.0,
            torque_steps: 0,
            sum_torque_step: 0.0,
        }
    }

    /// Adds one tick. Real-time path: constant time, no allocation.
    ///
    /// Non-finite values are not filtered: a diverged run shows up as NaN or ∞ in the
    /// metrics instead of being hidden.
    pub fn push(&mut self, r: &TickRecord) {
        let previous = self.previous.replace(*r);
        self.misses += u64::from(r.missed);
        self.pushed += 1;
        self.on_truth += u64::from(r.truth);
        if r.backlash_estimate.is_finite() && r.backlash_estimate > 0.0 {
            self.estimate = Some(r.backlash_estimate);
        }
        let was_contact = previous.is_none_or(|p| p.mode == 0);
        if was_contact && r.mode != 0 {
            self.traversal_start = Some(r.t);
        } else if !was_contact
            && r.mode == 0
            && let Some(start) = self.traversal_start.take()
            && start >= self.window_start - WINDOW_TOLERANCE_S
        {
            let d = r.t - start;
            self.traversals += 1;
            self.sum_traversal += d;
            self.max_traversal = self.max_traversal.max(d);
        }
        if r.t < self.window_start - WINDOW_TOLERANCE_S {
            return;
        }
        self.ticks += 1;

        let e = (r.theta_r - r.theta_l).abs();
        self.sum_e2 += e * e;
        self.max_e = nan_sticky_max(self.max_e, e);

        let Some(prev) = previous else {
            // The first tick of the trace: nothing to compare against.
            return;
        };
        let a = match self.drift {
            Some((to, duration)) if duration > 0.0 => {
                self.backlash + (to - self.backlash) * (r.t / duration).clamp(0.0, 1.0)
            }
            _ => self.backlash,
        };
        let gap_closed_now = (r.theta_m - r.theta_l).abs() > a;
        let gap_open_before = (prev.theta_m - prev.theta_l).abs() <= a;
        if gap_closed_now && gap_open_before {
            let v = (r.omega_m - r.omega_l).abs();
            self.impacts += 1;
            self.sum_impact_v += v;
            self.max_impact_v = nan_sticky_max(self.max_impact_v, v);
        }
        self.torque_steps += 1;
        self.sum_torque_step += (r.torque - prev.torque).abs();
    }

    /// The metrics of everything pushed so far. Does not consume the accumulator, so a
    /// monitor may read intermediate values.
    pub fn finish(&self) -> Metrics {
        Metrics {
            rms_error: mean(self.sum_e2, self.ticks).sqrt(),
            max_error: self.max_e,
            impacts: self.impacts,
            mean_impact_velocity: mean(self.sum_impact_v, self.impacts),
            max_impact_velocity: self.max_impact_v,
            torque_variation: mean(self.sum_torque_step, self.torque_steps),
            window_start_s: self.window_start,
            ticks_in_window: self.ticks,
            backlash_estimate_rad: self.estimate,
            mean_traversal_s: (self.traversals > 0)
                .then(|| self.sum_traversal / self.traversals as f64),
            max_traversal_s: (self.traversals > 0).then_some(self.max_traversal),
            deadline_misses: self.misses,
            basis: if self.pushed > 0 && self.on_truth == self.pushed {
                Basis::Truth
            } else {
                Basis::Readings
            },
        }
    }
}

/// sum/n, and 0 for an empty set rather than 0/0 = NaN.
fn mean(sum: f64, n: u64) -> f64 {
    if n == 0 { 0.0 } else { sum / n as f64 }
}

/// max that keeps a NaN once seen (`f64::max` would silently drop it).
fn nan_sticky_max(current: f64, x: f64) -> f64 {
    if current.is_nan() || x.is_nan() { f64::NAN } else { current.max(x) }
}

/// p50, p99, p99.9 and max of nanosecond samples, in µs (zeros when empty).
pub fn latency_percentiles_us(samples: &mut [u32]) -> [f64; 4] {
    if samples.is_empty() {
        return [0.0; 4];
    }
    samples.sort_unstable();
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    [at(0.5), at(0.99), at(0.999), at(1.0)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    const TS: f64 = 1e-3;

    /// `n` ticks at 1 ms with perfect tracking, contact on the positive side
    /// (θd = 0.15 > a = 0.1) and zero torque; tests edit the ticks they care about.
    fn quiet_trace(n: u32) -> Vec<TickRecord> {
        (0..n)
            .map(|k| TickRecord { t: f64::from(k) * TS, theta_m: 0.15, ..TickRecord::default() })
            .collect()
    }

    fn spec(frequency_hz: Option<f64>, duration_s: f64) -> MetricsSpec {
        MetricsSpec {
            true_backlash_rad: 0.1,
            reference_frequency_hz: frequency_hz,
            duration_s,
            backlash_drift_to_rad: None,
        }
    }

    #[test]
    fn window_starts_after_one_period_below_one_hertz() {
        assert_relative_eq!(steady_window_start(&spec(Some(0.16), 12.5)), 6.25);
    }

    #[test]
    fn window_starts_at_one_second_at_or_above_one_hertz() {
        assert_eq!(steady_window_start(&spec(Some(1.0), 3.0)), 1.0);
        assert_eq!(steady_window_start(&spec(Some(10.0), 3.0)), 1.0);
    }

    #[test]
    fn non_periodic_reference_is_treated_as_above_one_hertz() {
        assert_eq!(steady_window_start(&spec(None, 3.0)), 1.0);
        assert_eq!(steady_window_start(&spec(Some(f64::NAN), 3.0)), 1.0);
        assert_eq!(steady_window_start(&spec(Some(0.0), 3.0)), 1.0);
    }

    #[test]
    fn short_run_uses_its_second_half() {
        // 0.16 Hz needs 6.25 s, the run has 4 s.
        assert_eq!(steady_window_start(&spec(Some(0.16), 4.0)), 2.0);
        assert_eq!(steady_window_start(&spec(Some(5.0), 0.6)), 0.3);
        // Exactly one start long: fallback too, or the window would hold ≤ 1 tick.
        assert_eq!(steady_window_start(&spec(Some(5.0), 1.0)), 0.5);
    }

    #[test]
    fn short_run_metrics_cover_only_the_second_half() {
        let mut trace = quiet_trace(600);
        // An error of 1 in the first half must not count.
        for r in &mut trace[..300] {
            r.theta_r = 1.0;
        }
        let m = compute(&trace, &spec(Some(5.0), 0.6));
        assert_eq!(m.window_start_s, 0.3);
        assert_eq!(m.ticks_in_window, 300);
        assert_eq!(m.max_error, 0.0);
    }

    #[test]
    fn one_impact_at_a_known_tick_reports_its_relative_speed() {
        let mut trace = quiet_trace(2000);
        // Inside the gap from 1.2 s, re-engaging at tick 1500 with ωm − ωl = 0.37 rad/s.
        for r in &mut trace[1200..1500] {
            r.theta_m = 0.05;
        }
        trace[1500].omega_m = 0.5;
        trace[1500].omega_l = 0.13;
        let m = compute(&trace, &spec(None, 2.0));
        assert_eq!(m.impacts, 1);
        assert_eq!(m.mean_impact_velocity, (0.5f64 - 0.13).abs());
        assert_eq!(m.max_impact_velocity, (0.5f64 - 0.13).abs());
    }

    #[test]
    fn re_engagement_on_the_negative_side_counts() {
        let mut trace = quiet_trace(2000);
        // Contact positive, cross the gap, hit the negative flank at tick 1600.
        for r in &mut trace[1200..1600] {
            r.theta_m = 0.0;
        }
        for r in &mut trace[1600..] {
            r.theta_m = -0.12;
        }
        trace[1600].omega_m = -0.8;
        trace[1600].omega_l = 0.1;
        let m = compute(&trace, &spec(None, 2.0));
        assert_eq!(m.impacts, 1);
        assert_relative_eq!(m.max_impact_velocity, 0.9);
    }

    #[test]
    fn impacts_average_and_max_over_several_events() {
        let mut trace = quiet_trace(2000);
        for (start, v) in [(1100usize, 0.2), (1400, 0.6), (1700, 1.0)] {
            for r in &mut trace[start - 50..start] {
                r.theta_m = 0.0;
            }
            trace[start].omega_m = v;
        }
        let m = compute(&trace, &spec(None, 2.0));
        assert_eq!(m.impacts, 3);
        assert_relative_eq!(m.mean_impact_velocity, 0.6);
        assert_eq!(m.max_impact_velocity, 1.0);
    }

    #[test]
    fn impact_at_the_first_window_tick_compares_with_the_tick_before_the_window() {
        let mut trace = quiet_trace(2000);
        // Tick 999 (outside) is in the gap, tick 1000 (the first inside) in contact.
        trace[999].theta_m = 0.0;
        trace[1000].omega_m = 0.25;
        let m = compute(&trace, &spec(None, 2.0));
        assert_eq!(m.impacts, 1);
        assert_eq!(m.max_impact_velocity, 0.25);
    }

    #[test]
    fn ticks_before_the_window_are_excluded() {
        let mut trace = quiet_trace(2000);
        for r in &mut trace[..1000] {
            r.theta_r = 3.0;
            r.torque = if r.t < 0.5 { 1.0 } else { -1.0 };
        }
        trace[500].theta_m = 0.0; // an impact at tick 501, before the window
        let m = compute(&trace, &spec(None, 2.0));
        assert_eq!(m.window_start_s, 1.0);
        assert_eq!(m.ticks_in_window, 1000);
        assert_eq!(m.rms_error, 0.0);
        assert_eq!(m.max_error, 0.0);
        assert_eq!(m.impacts, 0);
        // Only the step from tick 999 (−1) to 1000 (0) lands in the window.
        assert_relative_eq!(m.torque_variation, 1.0 / 1000.0);
    }

    #[test]
    fn tick_a_rounding_error_below_the_window_start_is_inside() {
        let mut trace = quiet_trace(3);
        trace[0].t = 0.0;
        trace[1].t = 6.25 - 1e-12;
        trace[2].t = 6.251;
        let m = compute(&trace, &spec(Some(0.16), 12.5));
        assert_eq!(m.ticks_in_window, 2);
    }

    #[test]
    fn constant_error_gives_equal_rms_and_max() {
        let mut trace = quiet_trace(2000);
        for r in &mut trace {
            r.theta_r = r.theta_l + 0.05;
        }
        let m = compute(&trace, &spec(None, 2.0));
        assert_relative_eq!(m.rms_error, 0.05, epsilon = 1e-15);
        assert_relative_eq!(m.max_error, 0.05, epsilon = 1e-15);
    }

    #[test]
    fn negative_error_counts_by_magnitude() {
        let mut trace = quiet_trace(2000);
        trace[1500].theta_l = 0.3;
        let m = compute(&trace, &spec(None, 2.0));
        assert_eq!(m.max_error, 0.3);
        assert_relative_eq!(m.rms_error, (0.09f64 / 1000.0).sqrt());
    }

    #[test]
    fn alternating_torque_chatter_has_variation_two() {
        let mut trace = quiet_trace(2000);
        for (k, r) in trace.iter_mut().enumerate() {
            r.torque = if k % 2 == 0 { 1.0 } else { -1.0 };
        }
        let m = compute(&trace, &spec(None, 2.0));
        assert_eq!(m.torque_variation, 2.0);
    }

    #[test]
    fn traversals_that_begin_in_the_window_are_timed_from_leaving_contact_to_landing() {
        let mut trace = quiet_trace(10_000);
        // One before the window (t = 2 s, 50 ms), two inside: 40 ms and 120 ms.
        for (from, to) in [(2000, 2050), (7000, 7040), (9000, 9120)] {
            for r in &mut trace[from..to] {
                r.mode = 1;
            }
        }
        let m = compute(&trace, &spec(Some(0.2), 10.0));
        assert_eq!(m.window_start_s, 5.0);
        assert_relative_eq!(m.mean_traversal_s.unwrap(), 0.08, epsilon = 1e-9);
        assert_relative_eq!(m.max_traversal_s.unwrap(), 0.12, epsilon = 1e-9);
        assert_eq!(compute(&quiet_trace(100), &spec(None, 0.1)).mean_traversal_s, None);
    }

    #[test]
    fn empty_trace_gives_zeros() {
        let m = compute(&[], &spec(Some(0.16), 12.5));
        assert_eq!(
            m,
            Metrics {
                rms_error: 0.0,
                max_error: 0.0,
                impacts: 0,
                mean_impact_velocity: 0.0,
                max_impact_velocity: 0.0,
                torque_variation: 0.0,
                window_start_s: 6.25,
                ticks_in_window: 0,
                backlash_estimate_rad: None,
                mean_traversal_s: None,
                max_traversal_s: None,
                deadline_misses: 0,
                basis: Basis::Readings,
            }
        );
    }

    #[test]
    fn one_tick_trace_gives_zeros_not_nan() {
        // The lone tick is in the window (duration 0 → window from 0) but has no
        // predecessor: no torque step, no impact, even though |θd| > a.
        let trace = [TickRecord { theta_m: 0.5, torque: 3.0, ..TickRecord::default() }];
        let m = compute(&trace, &spec(None, 0.0));
        assert_eq!(m.ticks_in_window, 1);
        assert_eq!(m.impacts, 0);
        assert_eq!(m.torque_variation, 0.0);
        assert_eq!(m.mean_impact_velocity, 0.0);
        assert_eq!(m.rms_error, 0.0);
    }

    #[test]
    fn the_basis_is_truth_only_when_every_tick_is() {
        let mut trace: Vec<_> =
            quiet_trace(10).into_iter().map(|r| TickRecord { truth: true, ..r }).collect();
        let m = compute(&trace, &spec(None, 0.01));
        assert_eq!(m.basis, Basis::Truth);
        assert_eq!(serde_json::to_value(m).unwrap()["basis"], "truth");
        trace[3].truth = false;
        let m = compute(&trace, &spec(None, 0.01));
        assert_eq!(serde_json::to_value(m).unwrap()["basis"], "readings");
        assert_eq!(compute(&[], &spec(None, 0.01)).basis, Basis::Readings);
    }

    #[test]
    fn nan_in_the_window_is_reported_not_hidden() {
        let mut trace = quiet_trace(2000);
        trace[1500].theta_l = f64::NAN;
        let m = compute(&trace, &spec(None, 2.0));
        assert!(m.rms_error.is_nan());
        assert!(m.max_error.is_nan());
    }

    #[test]
    fn metrics_fields_are_the_design_keys() {
        // serde's derive names the JSON keys after the fields, and scripts read those
        // keys (docs/architecture.md §5). Destructuring every field by name makes a rename a compile
        // error here, next to this reminder, rather than a silent change of the format.
        let Metrics {
            rms_error,
            max_error,
            impacts,
            mean_impact_velocity,
            max_impact_velocity,
            torque_variation,
            window_start_s,
            ticks_in_window,
            backlash_estimate_rad: _,
            mean_traversal_s: _,
            max_traversal_s: _,
            deadline_misses: _,
            basis: _,
        } = compute(&[], &spec(None, 3.0));
        assert_eq!(
            (rms_error, max_error, mean_impact_velocity, max_impact_velocity, torque_variation),
            (0.0, 0.0, 0.0, 0.0, 0.0)
        );
        assert_eq!((impacts, ticks_in_window, window_start_s), (0, 0, 1.0));
    }

    /// The metrics straight from the docs/architecture.md §5 definitions, with the whole trace in
    /// hand: an independent check on the streaming accumulator.
    fn metrics_by_definition(records: &[TickRecord], spec: &MetricsSpec) -> Metrics {
        let start = steady_window_start(spec);
        let a = spec.true_backlash_rad;
        let in_window: Vec<usize> =
            (0..records.len()).filter(|&k| records[k].t >= start - WINDOW_TOLERANCE_S).collect();
        let errors: Vec<f64> =
            in_window.iter().map(|&k| (records[k].theta_r - records[k].theta_l).abs()).collect();
        let impact_speeds: Vec<f64> = in_window
            .iter()
            .filter(|&&k| k > 0)
            .filter(|&&k| {
                let d = |r: &TickRecord| (r.theta_m - r.theta_l).abs();
                d(&records[k]) > a && d(&records[k - 1]) <= a
            })
            .map(|&k| (records[k].omega_m - records[k].omega_l).abs())
            .collect();
        let steps: Vec<f64> = in_window
            .iter()
            .filter(|&&k| k > 0)
            .map(|&k| (records[k].torque - records[k - 1].torque).abs())
            .collect();
        let mean = |v: &[f64]| {
            if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
        };
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let squares: Vec<f64> = errors.iter().map(|e| e * e).collect();
        Metrics {
            rms_error: mean(&squares).sqrt(),
            max_error: max(&errors),
            impacts: impact_speeds.len() as u64,
            mean_impact_velocity: mean(&impact_speeds),
            max_impact_velocity: max(&impact_speeds),
            torque_variation: mean(&steps),
            window_start_s: start,
            ticks_in_window: in_window.len() as u64,
            backlash_estimate_rad: None,
            mean_traversal_s: None,
            max_traversal_s: None,
            deadline_misses: 0,
            basis: Basis::Readings,
        }
    }

    /// Random traces that wander in and out of a 0.1 rad gap on both sides.
    fn any_trace() -> impl Strategy<Value = Vec<TickRecord>> {
        prop::collection::vec(
            (-1.0..1.0f64, -0.2..0.2f64, -2.0..2.0f64, -2.0..2.0f64, -5.0..5.0f64),
            0..400,
        )
        .prop_map(|rows| {
            rows.into_iter()
                .enumerate()
                .map(|(k, (e, theta_d, omega_m, omega_l, torque))| {
                    let theta_l = (k as f64 * 0.01).sin();
                    TickRecord {
                        t: k as f64 * 0.01,
                        theta_r: theta_l + e,
                        theta_m: theta_l + theta_d,
                        theta_l,
                        omega_m,
                        omega_l,
                        torque,
                        backlash_estimate: 0.0,
                        mode: 0,
                        missed: false,
                        truth: false,
                    }
                })
                .collect()
        })
    }

    proptest! {
        #[test]
        fn accumulator_matches_the_definitions(
            trace in any_trace(),
            frequency in prop::option::of(0.05..20.0f64),
            duration in 0.0..5.0f64,
        ) {
            let spec = MetricsSpec {
                true_backlash_rad: 0.1,
                reference_frequency_hz: frequency,
                duration_s: duration,
                backlash_drift_to_rad: None,
            };
            let got = compute(&trace, &spec);
            let want = metrics_by_definition(&trace, &spec);
            prop_assert_eq!(got.impacts, want.impacts);
            prop_assert_eq!(got.ticks_in_window, want.ticks_in_window);
            prop_assert_eq!(got.window_start_s, want.window_start_s);
            prop_assert_eq!(got.max_error, want.max_error);
            prop_assert_eq!(got.max_impact_velocity, want.max_impact_velocity);
            for (g, w) in [
                (got.rms_error, want.rms_error),
                (got.mean_impact_velocity, want.mean_impact_velocity),
                (got.torque_variation, want.torque_variation),
            ] {
                prop_assert!((g - w).abs() <= 1e-12 * (1.0 + w.abs()), "{} vs {}", g, w);
            }
        }

        #[test]
        fn streaming_tick_by_tick_equals_compute_bit_for_bit(
            trace in any_trace(),
            duration in 0.0..5.0f64,
        ) {
            let spec = MetricsSpec {
                true_backlash_rad: 0.1,
                reference_frequency_hz: Some(0.5),
                duration_s: duration,
                backlash_drift_to_rad: None,
            };
            let mut acc = MetricsAccumulator::new(&spec);
            for r in &trace {
                acc.push(r);
            }
            prop_assert_eq!(acc.finish(), compute(&trace, &spec));
        }

        #[test]
        fn metrics_of_finite_traces_are_finite_and_consistent(
            trace in any_trace(),
            duration in 0.0..5.0f64,
        ) {
            let m = compute(&trace, &MetricsSpec {
                backlash_drift_to_rad: None,
                true_backlash_rad: 0.1,
                reference_frequency_hz: None,
                duration_s: duration,
            });
            for x in [m.rms_error, m.max_error, m.mean_impact_velocity,
                      m.max_impact_velocity, m.torque_variation] {
                prop_assert!(x.is_finite() && x >= 0.0);
            }
            prop_assert!(m.rms_error <= m.max_error + 1e-12);
            prop_assert!(m.mean_impact_velocity <= m.max_impact_velocity + 1e-12);
            prop_assert!(m.impacts <= m.ticks_in_window);
        }
    }
}
