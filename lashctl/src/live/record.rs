//! `lashctl record`: joins `sensor`, `cycle` and `actuator` by tick into a trace, with
//! the metrics computed on the fly and the events logged.
//!
//! The recorder is a monitor: its subscriptions drop their oldest samples rather than
//! hold a publisher, and their queues are deep ([`RECORDER_BUFFER`]) so that it loses
//! nothing while it is descheduled. It reports every tick it could not join.

use std::collections::{BTreeMap, VecDeque};
use std::fs::File;
use std::io::{BufWriter, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use lashless::analysis::metrics::MetricsAccumulator;
use lashless::analysis::sim::{ReferenceSource, metrics_spec};
use lashless::analysis::trace::{HEADER, TraceRow};
use lashless::config::Config;
use lashless::io::ipc::{PeerWatch, RECORDER_BUFFER, TopicPorts};
use lashless::io::topics::{self, TopicId};
use lashless::wire::{
    ActuatorSample, ControlSample, CycleSample, EventKind, EventSample, FLAG_END_OF_RUN,
    FLAG_MISSED, ReferenceSample, Sample, SensorSample, Slot, decode_name,
};

use crate::common::mcap::{Recording, is_mcap};
use crate::live::source::{Feed, Source};
use lashless_process::runtime::{RunError, stopped};

/// How often the recorder reads its queues.
const POLL: Duration = Duration::from_millis(5);

/// Over zenoh, how long without a plant sample after the first before the recorder takes
/// the loop for gone (a bridge forwards no publisher counts).
const REMOTE_SILENCE: Duration = Duration::from_secs(2);

/// Plant samples queued beyond a tick the loop never completed before the recorder
/// stops waiting for it (the loop is gone or stalled for good): 1 s at 1 kHz.
const GIVE_UP_TICKS: usize = 1000;

/// Where and how long to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Loop namespace.
    pub namespace: String,
    /// The trace: CSV, or an MCAP recording of every topic when it ends in `.mcap`.
    pub out: PathBuf,
    /// Also an MCAP recording of every topic here (`--mcap`).
    pub mcap: Option<PathBuf>,
    /// Metrics JSON.
    pub metrics: Option<PathBuf>,
    /// Events CSV.
    pub events: Option<PathBuf>,
    /// Created once subscribed.
    pub ready_file: Option<PathBuf>,
    /// Wall-clock limit, s (0 = none).
    pub max_seconds: f64,
    /// Loop time to record, s: round(S/Ts) ticks from the first tick joined, then stop
    /// (None = until the run ends).
    pub duration_s: Option<f64>,
    /// Ticks whose samples the recorder itself lost (its queue overflowed): report them
    /// instead of failing.
    pub allow_gaps: bool,
    /// Fail (exit 1) when any tick missed its deadline, too.
    pub strict: bool,
    /// Read from a bridge at this zenoh endpoint instead of shared memory.
    pub zenoh: Option<String>,
}

impl RecordOptions {
    /// The trace CSV, unless `out` is an MCAP file.
    fn trace_csv(&self) -> Option<&Path> {
        (!is_mcap(&self.out)).then_some(self.out.as_path())
    }

    /// The MCAP recording: `out` if it is one, else `--mcap`.
    fn mcap_file(&self) -> Option<&Path> {
        if is_mcap(&self.out) { Some(&self.out) } else { self.mcap.as_deref() }
    }
}

fn io(path: &Path, source: std::io::Error) -> RunError {
    RunError::Write { path: path.into(), source }
}

/// Appends samples newer than the last one queued (repeats from retransmission drop).
fn push_new<T>(q: &mut VecDeque<T>, last: &mut Option<u64>, tick: u64, v: T) {
    if last.is_none_or(|l| tick > l) {
        *last = Some(tick);
        q.push_back(v);
    }
}

/// Records until the run ends (the end-of-run tick was joined), the loop's producers
/// are gone, the time limit passes, or `stop`. Fails if ticks were lost.
pub fn run(cfg: &Config, opts: &RecordOptions, stop: &AtomicBool) -> Result<(), RunError> {
    let limit = time_limit(opts.max_seconds)?;
    let wanted_ticks = wanted_ticks(opts.duration_s, cfg.timing.period_s)?;
    let subs =
        Subscriptions::open(&opts.namespace, opts.zenoh.as_deref(), opts.mcap_file().is_some())?;
    let mut out = Outputs::create(opts, cfg)?;
    let mut watch = PeerWatch::new();
    let mut joiner = Joiner::new(cfg, wanted_ticks)?;
    let started = Instant::now();
    let why = loop {
        joiner.receive(&subs, &mut watch, &mut out)?;
        let duration_done = joiner.join(&mut out)?;
        if joiner.ended {
            break "end of run";
        }
        if duration_done {
            break "duration";
        }
        if stopped(stop) {
            break "stopped";
        }
        if limit.is_some_and(|l| started.elapsed() >= l) {
            break "time limit";
        }
        if subs.producers_gone(&mut watch, started.elapsed()) {
            break "the loop's producers are gone";
        }
        std::thread::sleep(POLL);
    };
    out.flush()?;
    let tally = joiner.tally;
    if let Some(p) = &opts.metrics {
        write_metrics(p, &joiner.acc, &tally)?;
    }
    report(&tally, why, opts)
}

/// `--max-seconds` as a wall-clock limit (0: none).
fn time_limit(max_seconds: f64) -> Result<Option<Duration>, RunError> {
    match max_seconds {
        0.0 => Ok(None),
        s => Duration::try_from_secs_f64(s).map(Some).map_err(|_| {
            RunError::BadInput(format!(
                "--max-seconds {s} is invalid: use a finite number of seconds >= 0"
            ))
        }),
    }
}

/// `--duration` as a number of ticks of `period_s` (none: until the run ends).
fn wanted_ticks(duration_s: Option<f64>, period_s: f64) -> Result<Option<u64>, RunError> {
    match duration_s {
        None => Ok(None),
        Some(s) if s.is_finite() && s > 0.0 => Ok(Some((s / period_s).round().max(1.0) as u64)),
        Some(s) => Err(RunError::BadInput(format!(
            "--duration {s} is invalid: use a finite number of seconds > 0 (or 0 for the whole run)"
        ))),
    }
}

/// The loop's topics as the recorder polls them. The fields drop in their order: the
/// ports first, the source they came from last.
struct Subscriptions {
    /// `control/contact` and `control/backlash`, for an MCAP recording only.
    control_rx: Option<[Feed<ControlSample>; 2]>,
    reference_rx: Feed<ReferenceSample>,
    events_rx: Feed<EventSample>,
    actuator_rx: Feed<ActuatorSample>,
    cycle_rx: Feed<CycleSample>,
    sensor_rx: Feed<SensorSample>,
    /// The plant's and the actuator's services, to tell when they are gone (shared
    /// memory; over zenoh the loop is gone when the plant has been silent).
    producers: Option<(TopicPorts<SensorSample>, TopicPorts<ActuatorSample>)>,
    source: Source,
}

impl Subscriptions {
    fn open(
        namespace: &str,
        zenoh: Option<&str>,
        controls: bool,
    ) -> Result<Subscriptions, RunError> {
        let source = Source::open(namespace, "recorder", zenoh)?;
        // Polled (no listeners: the loop's publishers wake nobody for the recorder); every
        // POLL the queues, 2048 deep, hold 5 samples of a 1 kHz loop, 25 of a lockstep one.
        const N: usize = RECORDER_BUFFER;
        let control_rx = if controls {
            Some([
                source.feed::<topics::ControlContact>(N)?,
                source.feed::<topics::ControlBacklash>(N)?,
            ])
        } else {
            None
        };
        let producers = match &source {
            Source::Shm(ep) => {
                Some((ep.topic::<topics::Sensor>()?, ep.topic::<topics::Actuator>()?))
            }
            Source::Zenoh { .. } => None,
        };
        Ok(Subscriptions {
            control_rx,
            reference_rx: source.feed::<topics::Reference>(N)?,
            events_rx: source.feed::<topics::Events>(N)?,
            actuator_rx: source.feed::<topics::Actuator>(N)?,
            cycle_rx: source.feed::<topics::Cycle>(N)?,
            sensor_rx: source.feed::<topics::Sensor>(N)?,
            producers,
            source,
        })
    }

    /// True when the plant (as `watch` follows it) and the actuator have no publisher,
    /// or, over zenoh, when no plant sample came for [`REMOTE_SILENCE`] after the first.
    fn producers_gone(&self, watch: &mut PeerWatch, now: Duration) -> bool {
        match (&self.producers, &self.source) {
            (Some((sensor, actuator)), Source::Shm(ep)) => {
                watch.gone(ep, sensor, now) && actuator.publishers() == 0
            }
            _ => watch.silent_for().is_some_and(|quiet| quiet >= REMOTE_SILENCE),
        }
    }
}

/// The files written while recording: the trace (CSV, MCAP or both) and, when asked
/// for, the events.
struct Outputs<'o> {
    trace: Option<(&'o Path, BufWriter<File>)>,
    events: Option<(&'o Path, BufWriter<File>)>,
    mcap: Option<Recording>,
    /// Ts, s: a sample's log time in the MCAP recording is its tick's time.
    period_s: f64,
}

impl<'o> Outputs<'o> {
    /// Creates the trace, the MCAP recording, the events and the metrics file, then the
    /// ready file.
    fn create(opts: &'o RecordOptions, cfg: &Config) -> Result<Outputs<'o>, RunError> {
        // The metrics are written when the recording ends; a path that cannot take them
        // is refused now, like the other outputs, not after the run.
        if let Some(p) = &opts.metrics {
            File::create(p).map_err(|e| io(p, e))?;
        }
        let trace = match opts.trace_csv() {
            Some(p) => {
                let mut w = BufWriter::new(File::create(p).map_err(|e| io(p, e))?);
                writeln!(w, "{HEADER}").map_err(|e| io(p, e))?;
                Some((p, w))
            }
            None => None,
        };
        let mcap = match opts.mcap_file() {
            Some(p) => {
                let meta = [
                    ("source", "lashctl record".to_string()),
                    ("namespace", opts.namespace.clone()),
                    ("period_s", cfg.timing.period_s.to_string()),
                ];
                Some(Recording::create(p, &meta).map_err(RunError::runtime)?)
            }
            None => None,
        };
        let events = match &opts.events {
            Some(p) => {
                let mut w = BufWriter::new(File::create(p).map_err(|e| io(p, e))?);
                writeln!(w, "tick,kind,detail").map_err(|e| io(p, e))?;
                Some((p.as_path(), w))
            }
            None => None,
        };
        if let Some(p) = &opts.ready_file {
            std::fs::write(p, b"ready\n").map_err(|e| io(p, e))?;
        }
        Ok(Outputs { trace, events, mcap, period_s: cfg.timing.period_s })
    }

    /// Writes a trace row: its CSV `line` and, to the recording, the row.
    fn write_row(&mut self, line: &str, row: &TraceRow) -> Result<(), RunError> {
        if let Some((p, w)) = self.trace.as_mut() {
            w.write_all(line.as_bytes()).map_err(|e| io(p, e))?;
        }
        if let Some(rec) = self.mcap.as_mut() {
            rec.write_trace_line(row.t, line).map_err(RunError::runtime)?;
        }
        Ok(())
    }

    /// A loop sample of `tick`, to the recording if there is one.
    fn sample<S: Sample>(&mut self, topic: TopicId, v: &S) -> Result<(), RunError> {
        if let Some(rec) = self.mcap.as_mut() {
            let t = v.tick() as f64 * self.period_s;
            rec.write_sample(topic, t, v).map_err(RunError::runtime)?;
        }
        Ok(())
    }

    /// Logs an event to the events file and the recording, where there are ones.
    fn write_event(&mut self, e: &EventSample) -> Result<(), RunError> {
        if let Some((p, w)) = self.events.as_mut() {
            let kind = EventKind::from_u32(e.kind).map_or("unknown", |k| k.name());
            let detail = decode_name(&e.detail).replace([',', '\n'], ";");
            writeln!(w, "{},{kind},{detail}", e.tick).map_err(|err| io(p, err))?;
        }
        self.sample(TopicId::Events, e)
    }

    /// Flushes and closes the trace, the recording and the events.
    fn flush(self) -> Result<(), RunError> {
        if let Some((p, mut w)) = self.trace {
            w.flush().map_err(|e| io(p, e))?;
        }
        if let Some(rec) = self.mcap {
            rec.finish().map_err(RunError::runtime)?;
        }
        if let Some((p, mut w)) = self.events {
            w.flush().map_err(|e| io(p, e))?;
        }
        Ok(())
    }
}

/// What the recorder counted.
#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    /// Rows written.
    rows: u64,
    /// Ticks whose loop samples the recorder lost.
    lost: u64,
    /// Rows of ticks that missed their deadline.
    missed_rows: u64,
    /// The plant's deadline-miss counter, highest seen.
    deadline_misses: u64,
    failovers: u64,
    swaps: u64,
}

/// The join of the loop's samples by tick into trace rows.
struct Joiner {
    /// Ticks to record from the first one joined (none: until the run ends).
    wanted_ticks: Option<u64>,
    /// θr of a tick whose reference sample was dropped from a full queue.
    source: ReferenceSource,
    acc: MetricsAccumulator,
    /// The plant's, the loop's and the actuator's samples not joined yet.
    qs: VecDeque<SensorSample>,
    qc: VecDeque<CycleSample>,
    qa: VecDeque<ActuatorSample>,
    /// The tick last queued in `qs`, `qc` and `qa`.
    ls: Option<u64>,
    lc: Option<u64>,
    la: Option<u64>,
    /// θr by tick as the reference published it, for the rows not joined yet.
    refs: BTreeMap<u64, f64>,
    next_tick: Option<u64>,
    first_tick: Option<u64>,
    /// Always a whole tick's row by the time a missed one inherits from it: the recording
    /// starts at the first whole tick.
    previous_row: TraceRow,
    /// The CSV line of a row, reused.
    line: String,
    /// The end-of-run tick was joined.
    ended: bool,
    tally: Tally,
}

impl Joiner {
    fn new(cfg: &Config, wanted_ticks: Option<u64>) -> Result<Joiner, RunError> {
        let acc = MetricsAccumulator::new(&metrics_spec(cfg));
        let source = ReferenceSource::new(cfg.reference.signal()?, cfg.timing.period_s);
        Ok(Joiner {
            wanted_ticks,
            source,
            acc,
            qs: VecDeque::new(),
            qc: VecDeque::new(),
            qa: VecDeque::new(),
            ls: None,
            lc: None,
            la: None,
            refs: BTreeMap::new(),
            next_tick: None,
            first_tick: None,
            previous_row: TraceRow::default(),
            line: String::with_capacity(256),
            ended: false,
            tally: Tally::default(),
        })
    }

    /// Takes everything queued on the topics: the samples to join, the reference, and the
    /// events, counted and logged.
    fn receive(
        &mut self,
        subs: &Subscriptions,
        watch: &mut PeerWatch,
        out: &mut Outputs<'_>,
    ) -> Result<(), RunError> {
        while let Some(s) = subs.sensor_rx.try_recv()? {
            watch.saw_data();
            out.sample(TopicId::Sensor, &s)?;
            self.tally.deadline_misses = self.tally.deadline_misses.max(s.deadline_misses);
            push_new(&mut self.qs, &mut self.ls, s.tick, s);
        }
        while let Some(c) = subs.cycle_rx.try_recv()? {
            out.sample(TopicId::Cycle, &c)?;
            push_new(&mut self.qc, &mut self.lc, c.tick, c);
        }
        while let Some(a) = subs.actuator_rx.try_recv()? {
            out.sample(TopicId::Actuator, &a)?;
            push_new(&mut self.qa, &mut self.la, a.tick, a);
        }
        while let Some(r) = subs.reference_rx.try_recv()? {
            out.sample(TopicId::Reference, &r)?;
            self.refs.insert(r.tick, r.theta);
        }
        for (slot, rx) in Slot::ALL.into_iter().zip(subs.control_rx.iter().flatten()) {
            while let Some(c) = rx.try_recv()? {
                out.sample(TopicId::control(slot), &c)?;
            }
        }
        while let Some(e) = subs.events_rx.try_recv()? {
            match EventKind::from_u32(e.kind) {
                Some(EventKind::Failover) => self.tally.failovers += 1,
                Some(EventKind::Swap) => self.tally.swaps += 1,
                _ => {}
            }
            out.write_event(&e)?;
        }
        Ok(())
    }

    /// Writes the rows that are ready; true once the wanted ticks are recorded.
    ///
    /// One row per tick the plant ran, in tick order, once the plant's next sample
    /// told what reached the motor over [k, k+1) (its `applied_torque`) and whether the
    /// command of tick k made its deadline (its miss counter). The loop's own samples
    /// of the tick fill the row when they came; a tick the loop never completed (a
    /// deadline-miss burst) is filled from the plant and flagged missed. The loop
    /// completes ticks in order: once it answered a later tick, tick k will not come.
    fn join(&mut self, out: &mut Outputs<'_>) -> Result<bool, RunError> {
        while let Some(s) = self.qs.front().copied() {
            let k = s.tick;
            while self.qc.front().is_some_and(|c: &CycleSample| c.tick < k) {
                self.qc.pop_front();
            }
            while self.qa.front().is_some_and(|a: &ActuatorSample| a.tick < k) {
                self.qa.pop_front();
            }
            let c = self.qc.front().copied().filter(|c| c.tick == k);
            let a = self.qa.front().copied().filter(|a| a.tick == k);
            let next = self.qs.get(1).copied();
            let ready = match next {
                Some(_) => {
                    (c.is_some() && a.is_some())
                        || self.la.is_some_and(|t| t > k)
                        || self.qs.len() > GIVE_UP_TICKS
                }
                None => a.is_some_and(|a| a.flags & FLAG_END_OF_RUN != 0) && c.is_some(),
            };
            if !ready {
                break;
            }
            if self.first_tick.is_none() && (c.is_none() || a.is_none()) {
                // Subscribed mid-run: the recording starts at the first whole tick.
                self.qs.pop_front();
                continue;
            }
            if let Some(n) = self.next_tick
                && k > n
            {
                self.tally.lost += k - n; // the recorder's own queue overflowed
            }
            let row = self.row(&s, c, a, next);
            self.tally.missed_rows += u64::from(row.flags & FLAG_MISSED != 0);
            self.previous_row = row;
            self.next_tick = k.checked_add(1);
            let first = *self.first_tick.get_or_insert(k);
            self.line.clear();
            row.write_csv(&mut self.line);
            out.write_row(&self.line, &row)?;
            self.acc.push(&row.record());
            self.tally.rows += 1;
            self.ended |= a.is_some_and(|a| a.flags & FLAG_END_OF_RUN != 0);
            self.qs.pop_front();
            self.refs.retain(|&t, _| t > k);
            if self.wanted_ticks.is_some_and(|n| k.saturating_sub(first) + 1 >= n) {
                return Ok(true);
            }
        }
        Ok(false)
    }

    /// The row of the plant's sample `s`: joined with the loop's samples `c` and `a` of its
    /// tick when both came, else filled from the plant (and counted lost unless the tick
    /// missed its deadline); `next` is the plant's sample of the tick after.
    fn row(
        &mut self,
        s: &SensorSample,
        c: Option<CycleSample>,
        a: Option<ActuatorSample>,
        next: Option<SensorSample>,
    ) -> TraceRow {
        let k = s.tick;
        let missed = next.is_some_and(|n| n.deadline_misses > s.deadline_misses);
        let applied = next.map(|n| n.applied_torque).filter(|t| t.is_finite());
        match (c, a) {
            (Some(c), Some(a)) => {
                let mut row = TraceRow::from_parts(s, &c, &a);
                if let Some(t) = applied {
                    row.torque = t;
                }
                if missed {
                    row.flags |= FLAG_MISSED;
                }
                row
            }
            _ => {
                if !missed {
                    self.tally.lost += 1; // no miss counted: the recorder lost the loop's samples
                }
                // θr as the reference published it, or as the configured signal
                // gives it when its sample was dropped from a full queue.
                let theta_r =
                    self.refs.get(&k).copied().unwrap_or_else(|| self.source.sample(k).theta);
                let torque = applied.unwrap_or(self.previous_row.torque);
                let mut row = TraceRow::missed(s, theta_r, &self.previous_row, torque);
                if !missed {
                    row.flags &= !FLAG_MISSED;
                }
                row
            }
        }
    }
}

/// Writes the metrics JSON with the recorder's counts added.
fn write_metrics(path: &Path, acc: &MetricsAccumulator, tally: &Tally) -> Result<(), RunError> {
    let m = acc.finish();
    let mut v = serde_json::to_value(m).map_err(RunError::runtime)?;
    if let Some(o) = v.as_object_mut() {
        o.insert("deadline_misses".into(), tally.deadline_misses.into());
        o.insert("failovers".into(), tally.failovers.into());
        o.insert("swaps".into(), tally.swaps.into());
        o.insert("lost_ticks".into(), tally.lost.into());
    }
    let json = serde_json::to_string_pretty(&v).map_err(RunError::runtime)?;
    std::fs::write(path, json + "\n").map_err(|e| io(path, e))
}

/// Logs the end of the recording, reports missed and lost ticks, and fails when ticks
/// were lost (unless `--allow-gaps`) or, with `--strict`, missed.
fn report(tally: &Tally, why: &str, opts: &RecordOptions) -> Result<(), RunError> {
    let Tally { rows, lost, missed_rows, .. } = *tally;
    tracing::info!(rows, lost, missed_rows, why, "recorder finished");
    if missed_rows > 0 {
        eprintln!(
            "lashctl record: {missed_rows} of {rows} ticks missed their deadline; their rows hold the torque the plant's watchdog applied (flag `missed`)"
        );
    }
    if lost > 0 && !opts.allow_gaps {
        return Err(RunError::Runtime(format!(
            "recorder: {lost} ticks of the loop's samples were lost by the recorder (trace has {rows} rows, filled from the plant's samples)"
        )));
    } else if lost > 0 {
        eprintln!("lashctl record: {lost} ticks of the loop's samples lost by the recorder");
    }
    if opts.strict && missed_rows > 0 {
        return Err(RunError::Runtime(format!(
            "recorder: --strict and {missed_rows} ticks missed their deadline"
        )));
    }
    Ok(())
}
/// `lashctl record`: records a running loop, then removes the node counter a recorder
/// that waited for a loop that never came leaves behind.
pub fn command(
    scenario: &crate::common::scenario::ScenarioArgs,
    opts: &RecordOptions,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    let cfg = crate::common::scenario::config(scenario)?;
    let result = run(&cfg, opts, stop);
    // A recorder that waited for a loop that never came leaves no node counter.
    if opts.zenoh.is_none() {
        let _ = lashless::io::ipc::cleanup_namespace(&opts.namespace);
    }
    result
}
