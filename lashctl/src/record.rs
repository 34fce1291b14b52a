//! `lashctl record`: joins `sensor`, `cycle` and `actuator` by tick into a trace, with
//! the metrics computed on the fly and the events logged.
//!
//! The recorder is a monitor: its subscriptions drop their oldest samples rather than
//! hold a publisher, and their queues are deep ([`RECORDER_BUFFER`]) so that it loses
//! nothing while it is descheduled. It reports every tick it could not join.

use std::collections::VecDeque;
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use lashless::analysis::metrics::MetricsAccumulator;
use lashless::analysis::sim::{ReferenceSource, metrics_spec};
use lashless::analysis::trace::{HEADER, TraceRow};
use lashless::config::Config;
use lashless::io::ipc::{Endpoint, PeerWatch, RECORDER_BUFFER};
use lashless::io::topics;
use lashless::wire::{
    ActuatorSample, CycleSample, EventKind, EventSample, FLAG_END_OF_RUN, FLAG_MISSED,
    ReferenceSample, SensorSample, decode_name,
};
use lashless_process::runtime::{RunError, stopped};

/// How often the recorder reads its queues.
const POLL: Duration = Duration::from_millis(5);

/// Plant samples queued beyond a tick the loop never completed before the recorder
/// stops waiting for it (the loop is gone or stalled for good): 1 s at 1 kHz.
const GIVE_UP_TICKS: usize = 1000;

/// Where and how long to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Loop namespace.
    pub namespace: String,
    /// Trace CSV.
    pub out: PathBuf,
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
}

fn io(path: &std::path::Path, e: std::io::Error) -> RunError {
    RunError::Runtime(format!("cannot write {}: {e}", path.display()))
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
    let limit = match opts.max_seconds {
        0.0 => None,
        s => Some(Duration::try_from_secs_f64(s).map_err(|_| {
            RunError::BadInput(format!(
                "--max-seconds {s} is invalid: use a finite number of seconds >= 0"
            ))
        })?),
    };
    let wanted_ticks = match opts.duration_s {
        None => None,
        Some(s) if s.is_finite() && s > 0.0 => {
            Some((s / cfg.timing.period_s).round().max(1.0) as u64)
        }
        Some(s) => {
            return Err(RunError::BadInput(format!(
                "--duration {s} is invalid: use a finite number of seconds > 0 (or 0 for the whole run)"
            )));
        }
    };
    let ep = Endpoint::open(&opts.namespace, "recorder")?;
    let sensor = ep.topic::<SensorSample>(topics::SENSOR)?;
    // Polled (no listeners: the loop's publishers wake nobody for the recorder); every
    // POLL the queues, 2048 deep, hold 5 samples of a 1 kHz loop, 25 of a lockstep one.
    let sensor_rx = sensor.poller(RECORDER_BUFFER)?;
    let cycle_rx = ep.topic::<CycleSample>(topics::CYCLE)?.poller(RECORDER_BUFFER)?;
    let actuator = ep.topic::<ActuatorSample>(topics::ACTUATOR)?;
    let actuator_rx = actuator.poller(RECORDER_BUFFER)?;
    let events_rx = ep.topic::<EventSample>(topics::EVENTS)?.poller(RECORDER_BUFFER)?;
    let reference_rx = ep.topic::<ReferenceSample>(topics::REFERENCE)?.poller(RECORDER_BUFFER)?;
    let file = std::fs::File::create(&opts.out).map_err(|e| io(&opts.out, e))?;
    let mut trace = std::io::BufWriter::new(file);
    writeln!(trace, "{HEADER}").map_err(|e| io(&opts.out, e))?;
    let mut events_out = match &opts.events {
        Some(p) => {
            let mut w = std::io::BufWriter::new(std::fs::File::create(p).map_err(|e| io(p, e))?);
            writeln!(w, "tick,kind,detail").map_err(|e| io(p, e))?;
            Some((p.clone(), w))
        }
        None => None,
    };
    if let Some(p) = &opts.ready_file {
        std::fs::write(p, b"ready\n").map_err(|e| io(p, e))?;
    }

    let mut acc = MetricsAccumulator::new(&metrics_spec(cfg));
    let (mut qs, mut qc, mut qa) = (VecDeque::new(), VecDeque::new(), VecDeque::new());
    let (mut ls, mut lc, mut la) = (None, None, None);
    let mut next_tick: Option<u64> = None;
    let mut first_tick: Option<u64> = None;
    let mut lost = 0u64;
    let mut rows = 0u64;
    let mut ended = false;
    let mut duration_done = false;
    let mut line = String::with_capacity(256);
    let mut watch = PeerWatch::new();
    let mut deadline_misses = 0u64;
    let mut missed_rows = 0u64;
    // Always a whole tick's row by the time a missed one inherits from it: the recording
    // starts at the first whole tick.
    let mut previous_row = TraceRow::default();
    let mut refs = std::collections::BTreeMap::new();
    let source = ReferenceSource::new(
        cfg.reference.signal().map_err(|e| RunError::BadInput(e.to_string()))?,
        cfg.timing.period_s,
    );
    let mut counts = [0u64; 2]; // failovers, swaps
    let started = Instant::now();
    let mut why = "stopped";
    loop {
        while let Some(s) = sensor_rx.try_recv()? {
            watch.saw_data();
            deadline_misses = deadline_misses.max(s.deadline_misses);
            push_new(&mut qs, &mut ls, s.tick, s);
        }
        while let Some(c) = cycle_rx.try_recv()? {
            push_new(&mut qc, &mut lc, c.tick, c);
        }
        while let Some(a) = actuator_rx.try_recv()? {
            push_new(&mut qa, &mut la, a.tick, a);
        }
        while let Some(r) = reference_rx.try_recv()? {
            refs.insert(r.tick, r.theta);
        }
        while let Some(e) = events_rx.try_recv()? {
            match EventKind::from_u32(e.kind) {
                Some(EventKind::Failover) => counts[0] += 1,
                Some(EventKind::Swap) => counts[1] += 1,
                _ => {}
            }
            if let Some((p, w)) = events_out.as_mut() {
                let kind = EventKind::from_u32(e.kind).map_or("unknown", |k| k.name());
                let detail = decode_name(&e.detail).replace([',', '\n'], ";");
                writeln!(w, "{},{kind},{detail}", e.tick).map_err(|err| io(p, err))?;
            }
        }
        // One row per tick the plant ran, in tick order, once the plant's next sample
        // told what reached the motor over [k, k+1) (its `applied_torque`) and whether the
        // command of tick k made its deadline (its miss counter). The loop's own samples
        // of the tick fill the row when they came; a tick the loop never completed (a
        // deadline-miss burst) is filled from the plant and flagged missed. The loop
        // completes ticks in order: once it answered a later tick, tick k will not come.
        while let Some(s) = qs.front().copied() {
            let k = s.tick;
            while qc.front().is_some_and(|c: &CycleSample| c.tick < k) {
                qc.pop_front();
            }
            while qa.front().is_some_and(|a: &ActuatorSample| a.tick < k) {
                qa.pop_front();
            }
            let c = qc.front().copied().filter(|c| c.tick == k);
            let a = qa.front().copied().filter(|a| a.tick == k);
            let next = qs.get(1).copied();
            let ready = match next {
                Some(_) => {
                    (c.is_some() && a.is_some())
                        || la.is_some_and(|t| t > k)
                        || qs.len() > GIVE_UP_TICKS
                }
                None => a.is_some_and(|a| a.flags & FLAG_END_OF_RUN != 0) && c.is_some(),
            };
            if !ready {
                break;
            }
            if first_tick.is_none() && (c.is_none() || a.is_none()) {
                // Subscribed mid-run: the recording starts at the first whole tick.
                qs.pop_front();
                continue;
            }
            if let Some(n) = next_tick
                && k > n
            {
                lost += k - n; // the recorder's own queue overflowed
            }
            let missed = next.is_some_and(|n| n.deadline_misses > s.deadline_misses);
            let applied = next.map(|n| n.applied_torque).filter(|t| t.is_finite());
            let row = match (c, a) {
                (Some(c), Some(a)) => {
                    let mut row = TraceRow::from_parts(&s, &c, &a);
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
                        lost += 1; // no miss counted: the recorder lost the loop's samples
                    }
                    // θr as the reference published it, or as the configured signal
                    // gives it when its sample was dropped from a full queue.
                    let theta_r = refs.get(&k).copied().unwrap_or_else(|| source.sample(k).theta);
                    let torque = applied.unwrap_or(previous_row.torque);
                    let mut row = TraceRow::missed(&s, theta_r, &previous_row, torque);
                    if !missed {
                        row.flags &= !FLAG_MISSED;
                    }
                    row
                }
            };
            missed_rows += u64::from(row.flags & FLAG_MISSED != 0);
            previous_row = row;
            next_tick = k.checked_add(1);
            let first = *first_tick.get_or_insert(k);
            line.clear();
            row.write_csv(&mut line);
            trace.write_all(line.as_bytes()).map_err(|e| io(&opts.out, e))?;
            acc.push(&row.record());
            rows += 1;
            ended |= a.is_some_and(|a| a.flags & FLAG_END_OF_RUN != 0);
            qs.pop_front();
            refs.retain(|&t, _| t > k);
            if wanted_ticks.is_some_and(|n| k.saturating_sub(first) + 1 >= n) {
                duration_done = true;
                break;
            }
        }
        if ended {
            why = "end of run";
            break;
        }
        if duration_done {
            why = "duration";
            break;
        }
        if stopped(stop) {
            break;
        }
        if limit.is_some_and(|l| started.elapsed() >= l) {
            why = "time limit";
            break;
        }
        if watch.gone(&ep, &sensor, started.elapsed()) && actuator.publishers() == 0 {
            why = "the loop's producers are gone";
            break;
        }
        std::thread::sleep(POLL);
    }
    trace.flush().map_err(|e| io(&opts.out, e))?;
    if let Some((p, mut w)) = events_out {
        w.flush().map_err(|e| io(&p, e))?;
    }
    let m = acc.finish();
    if let Some(p) = &opts.metrics {
        let mut v = serde_json::to_value(m).map_err(|e| RunError::Runtime(e.to_string()))?;
        if let Some(o) = v.as_object_mut() {
            o.insert("deadline_misses".into(), deadline_misses.into());
            o.insert("failovers".into(), counts[0].into());
            o.insert("swaps".into(), counts[1].into());
            o.insert("lost_ticks".into(), lost.into());
        }
        let json =
            serde_json::to_string_pretty(&v).map_err(|e| RunError::Runtime(e.to_string()))?;
        std::fs::write(p, json + "\n").map_err(|e| io(p, e))?;
    }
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
