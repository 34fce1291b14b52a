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

use lashless::config::Config;
use lashless::ipc::{self, Endpoint, PeerWatch, RECORDER_BUFFER};
use lashless::metrics::MetricsAccumulator;
use lashless::runtime::{RunError, stopped};
use lashless::sim::metrics_spec;
use lashless::topics;
use lashless::trace::{HEADER, TraceRow};
use lashless::wire::{
    ActuatorSample, CycleSample, EventKind, EventSample, FLAG_END_OF_RUN, SensorSample, decode_name,
};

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
    /// Realtime runs: ticks whose command missed its deadline have no actuator sample;
    /// report them instead of failing.
    pub allow_gaps: bool,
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
    let sensor_rx = sensor.receiver(RECORDER_BUFFER)?;
    let cycle_rx = ep.topic::<CycleSample>(topics::CYCLE)?.receiver(RECORDER_BUFFER)?;
    let actuator = ep.topic::<ActuatorSample>(topics::ACTUATOR)?;
    let actuator_rx = actuator.receiver(RECORDER_BUFFER)?;
    let events_rx = ep.topic::<EventSample>(topics::EVENTS)?.receiver(RECORDER_BUFFER)?;
    let waitset = ipc::waitset()?;
    let attach = |l| {
        waitset
            .attach_notification(l)
            .map_err(|e| RunError::Runtime(format!("attaching a listener: {e:?}")))
    };
    let _g = [
        attach(sensor_rx.listener())?,
        attach(actuator_rx.listener())?,
        attach(events_rx.listener())?,
    ];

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
        // Join the three queues by tick; a tick missing from any queue is lost.
        while let (Some(s), Some(c), Some(a)) = (qs.front(), qc.front(), qa.front()) {
            let tick = s.tick.max(c.tick).max(a.tick);
            if s.tick < tick {
                qs.pop_front();
                continue;
            }
            if c.tick < tick {
                qc.pop_front();
                continue;
            }
            if a.tick < tick {
                qa.pop_front();
                continue;
            }
            let row = TraceRow::from_parts(s, c, a);
            if let Some(n) = next_tick
                && tick > n
            {
                lost += tick - n;
            }
            next_tick = tick.checked_add(1);
            let first = *first_tick.get_or_insert(tick);
            line.clear();
            row.write_csv(&mut line);
            trace.write_all(line.as_bytes()).map_err(|e| io(&opts.out, e))?;
            acc.push(&row.record());
            rows += 1;
            ended |= a.flags & FLAG_END_OF_RUN != 0;
            qs.pop_front();
            qc.pop_front();
            qa.pop_front();
            if wanted_ticks.is_some_and(|n| tick.saturating_sub(first) + 1 >= n) {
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
        ipc::wait(&waitset, Duration::from_millis(20))?;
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
    tracing::info!(rows, lost, why, "recorder finished");
    if lost > 0 && opts.allow_gaps {
        eprintln!(
            "lashctl record: {lost} ticks had no complete sample set (realtime deadline misses); trace has {rows} rows"
        );
    } else if lost > 0 {
        return Err(RunError::Runtime(format!(
            "recorder: {lost} ticks could not be joined from sensor, cycle and actuator (trace has {rows} rows)"
        )));
    }
    Ok(())
}
