//! The plant's pacing without I/O: which tick comes when, what to wait for, and what
//! torque to apply when the command came, came too late, or the loop is deemed stalled
//! (docs/architecture.md §3). The process loop senses, publishes, waits and actuates as
//! [`Pacer`] says; the decisions — the end-of-run flag, injected misses, the realtime
//! deadlines anchored after tick 0, the watchdog and its events — are unit-tested here
//! on a manual clock, without processes.

use std::time::Duration;

use lashless::analysis::misses::{Miss, MissPattern};
use lashless::config::Config;
use lashless::control::watchdog::{Stage, Watchdog};
use lashless::wire::{
    ActuatorSample, EventKind, EventSample, FLAG_END_OF_RUN, FLAG_STALLED, SensorSample,
};

use crate::{ClockMode, PlantOptions};

/// How the plant waits for `actuator(k)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// Until it comes, re-sending `sensor(k)` (lockstep, and realtime's tick 0, which
    /// goes round the whole loop before the clock starts, so start-up never counts as
    /// deadline misses).
    Answer,
    /// Until this time; a later command is dropped, never applied.
    Until(Duration),
}

/// An event for `events`; `notable` ones are also logged (rate-limited).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantEvent {
    /// The sample to publish.
    pub sample: EventSample,
    /// Also worth a log line.
    pub notable: bool,
}

/// The plant's tick schedule and watchdog.
#[derive(Debug)]
pub struct Pacer {
    clock: ClockMode,
    /// The plant's own torque limit, N·m (defence in depth: the supervisor limits too).
    limit: f64,
    ticks: Option<u64>,
    period: Duration,
    watchdog: Watchdog,
    misses: MissPattern,
    deadline_misses: u64,
    /// Whether the current tick carries an injected miss (`--misses`).
    injected: bool,
    supervisor_lost: bool,
    /// Realtime: t_k = t0 + k·Ts, t0 set when tick 0 has gone round.
    t0: Duration,
    events: Vec<PlantEvent>,
}

impl Pacer {
    /// The pacing of a validated `cfg` with `opts`, the clock reading `now`.
    pub fn new(cfg: &Config, opts: &PlantOptions, now: Duration) -> Pacer {
        let mut settings = cfg.watchdog;
        if let Some(h) = opts.hold_ticks {
            settings.hold_s = f64::from(h) * cfg.timing.period_s;
            settings.traversal_hold_s = settings.hold_s;
        }
        Pacer {
            clock: opts.clock,
            limit: cfg.supervisor.torque_limit_nm,
            ticks: cfg.timing.ticks(),
            period: Duration::from_secs_f64(cfg.timing.period_s),
            watchdog: Watchdog::from_settings(&settings, cfg.timing.period_s),
            misses: opts.misses.clone(),
            deadline_misses: 0,
            injected: false,
            supervisor_lost: false,
            t0: now,
            events: Vec::with_capacity(4),
        }
    }

    /// Ticks of the run (`None`: until stopped).
    pub fn ticks(&self) -> Option<u64> {
        self.ticks
    }

    /// Whether tick `k` is past the run's end.
    pub fn finished(&self, k: u64) -> bool {
        self.ticks.is_some_and(|n| k >= n)
    }

    /// Deadline misses so far (real and injected).
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Whether the supervisor was reported gone and has not answered since.
    pub fn supervisor_lost(&self) -> bool {
        self.supervisor_lost
    }

    /// Prepares `sensor`, the sample of tick `k`, for publishing: the miss count, the
    /// end-of-run flag on the last tick, and [`FLAG_STALLED`] when an injected burst
    /// deems the loop stalled at `k` (then call [`Pacer::stalled`], not wait). An
    /// injected miss is never the last tick, which ends the run: the first tick of a
    /// burst goes round the loop and its command is dropped.
    pub fn begin(&mut self, k: u64, mut sensor: SensorSample) -> SensorSample {
        sensor.deadline_misses = self.deadline_misses;
        if self.ticks == Some(k + 1) {
            sensor.flags |= FLAG_END_OF_RUN;
        }
        let miss = self.misses.at(k, self.ticks.unwrap_or(u64::MAX));
        self.injected = miss.is_some();
        if miss == Some(Miss::Stalled) {
            sensor.flags |= FLAG_STALLED;
        }
        sensor
    }

    /// How to wait for `actuator(k)`.
    pub fn wait(&self, k: u64) -> Wait {
        match self.clock {
            ClockMode::Realtime if k > 0 => Wait::Until(self.tick_end(k)),
            _ => Wait::Answer,
        }
    }

    /// Realtime: when tick `k` ends (the next one is sampled); `None` in lockstep.
    pub fn next_tick_at(&self, k: u64) -> Option<Duration> {
        (self.clock == ClockMode::Realtime).then(|| self.tick_end(k))
    }

    fn tick_end(&self, k: u64) -> Duration {
        self.t0 + self.period.mul_f64((k + 1) as f64)
    }

    /// The torque for tick `k`, whose command `a` came in time (at `now`).
    pub fn answered(&mut self, k: u64, a: &ActuatorSample, now: Duration) -> f64 {
        if self.clock == ClockMode::Realtime && k == 0 {
            self.t0 = now; // the clock starts when the whole loop is there
        }
        if self.injected {
            // Computed, but deemed too late: the watchdog's torque instead.
            return self.stalled(k);
        }
        if self.clock == ClockMode::Realtime && k > 0 {
            if self.watchdog.misses_in_row() > self.watchdog.hold_ticks() {
                self.notable(k, EventKind::Watchdog, a.torque, "commands resumed");
            }
            self.supervisor_lost = false;
        }
        // Every torque the plant applies is within its own limit, the plan's too; a
        // non-finite command is no command (the watchdog's case).
        if !a.torque.is_finite() {
            return self.missed(k, false);
        }
        let mut a = *a;
        let l = self.limit;
        a.torque = a.torque.clamp(-l, l);
        for t in a.horizon.iter_mut() {
            *t = t.clamp(-l, l);
        }
        self.watchdog.command_sample(&a)
    }

    /// The torque for tick `k`, whose command did not come by its deadline;
    /// `supervisor_gone`: the supervisor's publisher is gone (reported once).
    pub fn missed(&mut self, k: u64, supervisor_gone: bool) -> f64 {
        if !self.supervisor_lost && supervisor_gone {
            // Realtime keeps ticking safely (hold, then let the load down) so a restarted
            // supervisor can take over; say so once.
            self.supervisor_lost = true;
            let what = "the supervisor is gone; holding, then ramping to zero";
            self.notable(k, EventKind::PeerLost, 0.0, what);
        }
        self.deadline_misses += 1;
        // The watchdog: hold, then ramp a contact command to zero; a traversal command
        // drops to zero after its short hold.
        let (torque, stage) = self.watchdog.miss();
        if !matches!(stage, Stage::Hold | Stage::Plan)
            && self.watchdog.misses_in_row() == self.watchdog.hold_ticks() + 1
        {
            let what = "no fresh command; letting the load down";
            self.notable(k, EventKind::Watchdog, torque, what);
        }
        self.event(k, EventKind::DeadlineMiss, torque, stage.detail());
        torque
    }

    /// The torque for tick `k` when an injected miss deems the loop stalled or the
    /// command too late: counted, reported, the watchdog's torque.
    pub fn stalled(&mut self, k: u64) -> f64 {
        self.deadline_misses += 1;
        let (torque, stage) = self.watchdog.miss();
        self.event(k, EventKind::DeadlineMiss, torque, stage.detail());
        torque
    }

    /// The events since the last call, in order.
    pub fn events(&mut self) -> std::vec::Drain<'_, PlantEvent> {
        self.events.drain(..)
    }

    fn event(&mut self, tick: u64, kind: EventKind, value: f64, detail: &str) {
        let sample = EventSample::new(tick, kind, value, detail);
        self.events.push(PlantEvent { sample, notable: false });
    }

    fn notable(&mut self, tick: u64, kind: EventKind, value: f64, detail: &str) {
        let sample = EventSample::new(tick, kind, value, detail);
        self.events.push(PlantEvent { sample, notable: true });
    }
}

#[cfg(test)]
mod tests {
    //! The pacing on a manual clock: every `now` is given, so deadlines are exact.
    #![allow(clippy::unwrap_used)]

    use super::*;
    use lashless::io::ipc::WaitStrategy;
    use lashless::wire::ModeCode;

    const MS: Duration = Duration::from_millis(1);

    fn pacer(clock: ClockMode, ticks: u64, hold_ticks: Option<u32>, misses: &str) -> Pacer {
        let mut cfg = Config::default();
        cfg.timing.duration_s = ticks as f64 * cfg.timing.period_s;
        let opts = PlantOptions {
            namespace: "test".into(),
            clock,
            hold_ticks,
            wait: WaitStrategy::Event,
            misses: if misses.is_empty() {
                MissPattern::default()
            } else {
                MissPattern::from_events_csv(misses, "test").unwrap()
            },
        };
        Pacer::new(&cfg, &opts, Duration::ZERO)
    }

    fn command(tick: u64, torque: f64) -> ActuatorSample {
        ActuatorSample { tick, torque, mode: ModeCode::Contact as u8, ..ActuatorSample::default() }
    }

    fn kinds(p: &mut Pacer) -> Vec<(u64, EventKind, bool)> {
        p.events()
            .map(|e| (e.sample.tick, EventKind::from_u32(e.sample.kind).unwrap(), e.notable))
            .collect()
    }

    #[test]
    fn a_command_beyond_the_plants_limit_is_clamped_and_a_non_finite_one_is_no_command() {
        let mut p = pacer(ClockMode::Realtime, 10, None, "");
        p.answered(0, &command(0, 0.0), Duration::ZERO);
        // The default torque limit is 100 N·m.
        assert_eq!(p.answered(1, &command(1, 1e6), MS), 100.0);
        assert_eq!(p.answered(2, &command(2, -250.0), 2 * MS), -100.0);
        let misses = p.deadline_misses();
        // NaN: the watchdog holds the last (clamped) command, and it counts as a miss.
        assert_eq!(p.answered(3, &command(3, f64::NAN), 3 * MS), -100.0);
        assert_eq!(p.deadline_misses(), misses + 1);
    }

    #[test]
    fn lockstep_waits_for_every_answer_and_flags_only_the_last_tick_end_of_run() {
        let mut p = pacer(ClockMode::Lockstep, 5, None, "");
        for k in 0..5 {
            assert!(!p.finished(k));
            assert_eq!(p.wait(k), Wait::Answer);
            assert_eq!(p.next_tick_at(k), None);
            let s = p.begin(k, SensorSample { tick: k, ..SensorSample::default() });
            assert_eq!(s.flags & FLAG_END_OF_RUN != 0, k == 4, "tick {k}");
            assert_eq!(p.answered(k, &command(k, 1.5), Duration::ZERO), 1.5);
        }
        assert!(p.finished(5));
        assert_eq!(p.deadline_misses(), 0);
        assert!(kinds(&mut p).is_empty());
    }

    #[test]
    fn realtime_starts_its_clock_when_tick_0_has_gone_round() {
        let mut p = pacer(ClockMode::Realtime, 100, None, "");
        assert_eq!(p.wait(0), Wait::Answer, "tick 0 waits for the whole loop");
        let t0 = Duration::from_secs(3);
        p.answered(0, &command(0, 0.0), t0);
        assert_eq!(p.next_tick_at(0), Some(t0 + MS));
        assert_eq!(p.wait(1), Wait::Until(t0 + 2 * MS));
        assert_eq!(p.wait(41), Wait::Until(t0 + 42 * MS));
    }

    #[test]
    fn a_silent_supervisor_is_held_then_ramped_to_zero_reported_once_and_resumed() {
        // hold 3 ticks, then the default ramp of 50 ms (50 ticks) to zero
        let mut p = pacer(ClockMode::Realtime, 1000, Some(3), "");
        p.answered(0, &command(0, 0.0), Duration::ZERO);
        p.answered(1, &command(1, 2.0), MS);
        let torques: Vec<f64> = (2..60).map(|k| p.missed(k, true)).collect();
        assert_eq!(torques[..3], [2.0; 3], "held");
        assert!(torques[3] < 2.0 && torques[3] > 1.9, "then ramped: {}", torques[3]);
        assert!(torques.windows(2).all(|w| w[1] <= w[0]), "monotonically");
        assert_eq!(*torques.last().unwrap(), 0.0, "to zero");
        assert_eq!(p.deadline_misses(), 58);
        let events = kinds(&mut p);
        let notable: Vec<_> = events.iter().filter(|e| e.2).collect();
        assert_eq!(
            notable,
            [&(2, EventKind::PeerLost, true), &(5, EventKind::Watchdog, true)],
            "the loss and the let-down once each"
        );
        assert_eq!(events.iter().filter(|e| e.1 == EventKind::DeadlineMiss).count(), 58);
        assert!(p.supervisor_lost());
        assert_eq!(p.answered(60, &command(60, -1.0), 60 * MS), -1.0);
        assert_eq!(kinds(&mut p), [(60, EventKind::Watchdog, true)], "commands resumed");
        assert!(!p.supervisor_lost());
    }

    #[test]
    fn an_injected_burst_drops_its_first_command_and_stalls_the_rest() {
        let mut p = pacer(ClockMode::Lockstep, 20, Some(10), "tick\n5\n6\n7\n19\n");
        for k in 0..5 {
            let s = p.begin(k, SensorSample::default());
            assert_eq!(s.flags & FLAG_STALLED, 0);
            p.answered(k, &command(k, 0.5), Duration::ZERO);
        }
        // Tick 5 goes round the loop, but its command is deemed too late: the last one held.
        let s = p.begin(5, SensorSample::default());
        assert_eq!(s.flags & FLAG_STALLED, 0);
        assert_eq!(p.answered(5, &command(5, 9.0), Duration::ZERO), 0.5);
        // Ticks 6 and 7: the loop is deemed stalled; the plant does not wait.
        for k in [6, 7] {
            let s = p.begin(k, SensorSample::default());
            assert_ne!(s.flags & FLAG_STALLED, 0, "tick {k}");
            assert_eq!(p.stalled(k), 0.5);
        }
        let s = p.begin(8, SensorSample::default());
        assert_eq!((s.flags & FLAG_STALLED, s.deadline_misses), (0, 3));
        assert_eq!(p.answered(8, &command(8, 1.0), Duration::ZERO), 1.0);
        // The last tick never misses: it ends the run.
        let s = p.begin(19, SensorSample::default());
        assert_eq!(s.flags & (FLAG_STALLED | FLAG_END_OF_RUN), FLAG_END_OF_RUN);
        assert_eq!(p.answered(19, &command(19, 1.0), Duration::ZERO), 1.0);
        let misses: Vec<u64> = p.events().map(|e| e.sample.tick).collect();
        assert_eq!(misses, [5, 6, 7]);
    }
}
