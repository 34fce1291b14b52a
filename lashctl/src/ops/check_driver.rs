//! `lashctl check-driver`: checks that a running plant process speaks the plant's
//! contract (docs/driver-guide.md), clause by clause, standing in for the rest of the
//! loop: it answers each `sensor` sample with a scripted torque on `actuator`, as the
//! supervisor would, withholds answers where a clause needs it, and judges what the
//! plant published.
//!
//! The script over the run's N ticks: +τ for the first sixth, −τ for the second, then
//! +τ/2 (the command the watchdog must let down) and, after the withheld stretch, 0.
//! At tick N/2 the answers stop: for 150 ms in lockstep (the plant must wait, re-sending
//! its sample), and for the watchdog's hold + ramp + 20 ticks in realtime (the plant must
//! hold the last command, let it down to zero and take commands again when they resume).

use crate::common::output::out;
use std::fmt::Write as _;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use lashless::config::WatchdogSection;
use lashless::control::watchdog::Watchdog;
use lashless::io::ipc::{self, Endpoint, RECORDER_BUFFER, WaitStrategy, Waiter};
use lashless::io::topics;
use lashless::wire::{
    ActuatorSample, FLAG_END_OF_RUN, FLAG_TRUTH, SensorSample, Wire, encode_name,
};
use lashless_process::args::ClockMode;
use lashless_process::runtime::{RunError, stopped};

/// How long lockstep answers are withheld: seven retransmission periods.
const LOCKSTEP_WITHHOLD: Duration = Duration::from_millis(150);
/// How long the plant may be silent once it has started (lockstep waits excepted).
const SILENCE: Duration = Duration::from_secs(5);
/// How long the check watches for samples after the end-of-run tick.
const AFTER_END: Duration = Duration::from_millis(300);
/// The fewest ticks a check can script its phases in.
const MIN_TICKS: u64 = 1000;
/// Ticks past the expected hold and ramp that the watchdog may take to reach zero.
const WATCHDOG_SLACK: u64 = 5;

/// What to check and what to expect.
#[derive(Debug, Clone)]
pub struct CheckOptions {
    /// Namespace the plant runs in.
    pub namespace: String,
    /// The clock the plant was started with.
    pub clock: ClockMode,
    /// Ts the plant must run at, s.
    pub period_s: f64,
    /// The plant's run length (its `--duration`), s.
    pub duration_s: f64,
    /// Test torque τ, N·m.
    pub torque_nm: f64,
    /// The watchdog the plant is expected to have (realtime).
    pub watchdog: WatchdogSection,
    /// How long the check waits for the plant's first sample.
    pub first_sample: Duration,
}

/// One clause of the contract and what was measured for it.
#[derive(Debug, Clone, PartialEq)]
pub struct Clause {
    /// Short name.
    pub name: &'static str,
    /// Whether it holds.
    pub pass: bool,
    /// The measured value, or why it does not hold.
    pub measured: String,
}

fn clause(name: &'static str, pass: bool, measured: impl Into<String>) -> Clause {
    Clause { name, pass, measured: measured.into() }
}

/// Checks the options; the number of ticks of the run.
fn ticks_of(opts: &CheckOptions) -> Result<u64, RunError> {
    topics::validate_namespace(&opts.namespace).map_err(RunError::BadInput)?;
    if !(opts.period_s.is_finite() && opts.period_s >= 1e-6 && opts.period_s <= 1.0) {
        return Err(RunError::BadInput(format!(
            "--rate {} is invalid: use 1 to 1e6 Hz",
            1.0 / opts.period_s
        )));
    }
    if !(opts.torque_nm.is_finite() && opts.torque_nm > 0.0 && opts.torque_nm <= 1e4) {
        return Err(RunError::BadInput(format!(
            "--torque {} is invalid: use a test torque from 0 (exclusive) to 10000 N·m",
            opts.torque_nm
        )));
    }
    let ticks = opts.duration_s / opts.period_s;
    if !(opts.duration_s.is_finite() && ticks >= MIN_TICKS as f64 && ticks <= 1e8) {
        return Err(RunError::BadInput(format!(
            "--duration {} is invalid: the plant's run length, at least {MIN_TICKS} ticks of {} s",
            opts.duration_s, opts.period_s
        )));
    }
    Ok(ticks.round() as u64)
}

/// The scripted run: the phases of the torque and the withheld stretch.
#[derive(Debug, Clone, Copy)]
struct Script {
    ticks: u64,
    torque: f64,
    /// End of the +τ phase, of the −τ phase.
    a: u64,
    b: u64,
    /// The first withheld tick, and the number withheld (realtime; lockstep withholds
    /// one answer for a time).
    w: u64,
    withheld: u64,
    /// The watchdog's hold and ramp, ticks.
    hold: u64,
    ramp: u64,
}

impl Script {
    fn new(opts: &CheckOptions, ticks: u64) -> Script {
        let ticks_of = |s: f64| (s / opts.period_s).round() as u64;
        let hold = ticks_of(opts.watchdog.hold_s);
        let ramp = ticks_of(opts.watchdog.ramp_s);
        let withheld = match opts.clock {
            ClockMode::Lockstep => 1,
            // Room to hold, ramp and stay at zero, capped to leave the run a tail.
            ClockMode::Realtime => (hold + ramp + 20).min(ticks / 4),
        };
        Script {
            ticks,
            torque: opts.torque_nm,
            a: ticks / 6,
            b: ticks / 3,
            w: ticks / 2,
            withheld,
            hold,
            ramp,
        }
    }

    /// The command for tick `k`.
    fn command(&self, k: u64) -> f64 {
        if k < self.a {
            self.torque
        } else if k < self.b {
            -self.torque
        } else if k < self.w + self.withheld + 20 {
            self.torque / 2.0
        } else {
            0.0
        }
    }

    /// Whether tick `k` is answered (realtime: not in the withheld stretch).
    fn answered(&self, k: u64) -> bool {
        !(self.w..self.w + self.withheld).contains(&k)
    }
}

/// What the check saw of one tick.
#[derive(Debug, Clone, Copy)]
struct Seen {
    sample: SensorSample,
    arrived: Instant,
    /// Copies of the sample received after the first (lockstep retransmissions).
    repeats: u32,
    /// The command sent for it, if any.
    command: Option<f64>,
}

/// What happened during the run, for the clauses.
#[derive(Debug, Default)]
struct Record {
    seen: Vec<Seen>,
    /// Ticks that came out of order (not the next one): (expected, got).
    jumps: Vec<(u64, u64)>,
    /// Samples of a tick after the one being withheld, seen while it was withheld.
    advanced_while_withheld: u64,
    /// Samples after the end-of-run tick.
    after_end: u64,
    /// Why the run stopped early, if it did.
    cut_short: Option<String>,
}

impl Record {
    /// Takes up a new `tick`: records a jump when it is not the one due (the one after
    /// the last seen, so a gap counts once, not on every tick after it); false for an
    /// old tick.
    fn due(&mut self, tick: u64) -> bool {
        let next = self.seen.last().map_or(0, |l| l.sample.tick + 1);
        if tick != next {
            self.jumps.push((next, tick));
        }
        tick >= next
    }
}

/// Runs the check against the plant in `opts.namespace`; the clauses, in order.
pub fn run(opts: &CheckOptions, stop: &AtomicBool) -> Result<Vec<Clause>, RunError> {
    let ticks = ticks_of(opts)?;
    let script = Script::new(opts, ticks);
    let ep = Endpoint::open(&opts.namespace, "check-driver")?;
    let mut clauses = Vec::new();
    // iceoryx2 compares the type name, size and alignment when a service is opened: a
    // plant that created `sensor` or `actuator` with another type is refused here.
    let topics =
        ep.topic::<topics::Sensor>().and_then(|s| Ok((s, ep.topic::<topics::Actuator>()?)));
    let (sensor, actuator) = match topics {
        Ok(t) => t,
        Err(e) => {
            clauses.push(clause("wire types", false, e.to_string()));
            drop(ep);
            let _ = ipc::cleanup_namespace(&opts.namespace);
            return Ok(clauses);
        }
    };
    clauses.push(clause(
        "wire types",
        true,
        format!(
            "sensor {} ({} B), actuator {} ({} B): iceoryx2 checked names and sizes",
            SensorSample::wire_name(),
            std::mem::size_of::<SensorSample>(),
            ActuatorSample::wire_name(),
            std::mem::size_of::<ActuatorSample>()
        ),
    ));
    let record = {
        // A recorder's queue: the checker, descheduled for a while on a busy machine,
        // must lose none of the driver's samples and blame the driver for it.
        let rx = sensor.receiver(RECORDER_BUFFER)?;
        let tx = actuator.sender()?;
        let waiter = Waiter::new(WaitStrategy::Event)?;
        let _guard = waiter.attach(rx.listener())?;
        drive(opts, &script, &rx, &tx, &waiter, stop)?
    };
    drop((sensor, actuator));
    drop(ep);
    let _ = ipc::cleanup_namespace(&opts.namespace);
    clauses.extend(judge(opts, &script, &record));
    Ok(clauses)
}

/// Answers the plant per the script until the end of the run, a silence or `stop`.
fn drive(
    opts: &CheckOptions,
    script: &Script,
    rx: &ipc::Receiver<SensorSample>,
    tx: &ipc::Sender<ActuatorSample>,
    waiter: &Waiter,
    stop: &AtomicBool,
) -> Result<Record, RunError> {
    let mut rec = Record::default();
    let started = Instant::now();
    let mut last_new = Instant::now();
    let mut ended_at: Option<Instant> = None;
    let answer = |k: u64, torque: f64| {
        tx.send(ActuatorSample {
            tick: k,
            torque,
            contact_instance: encode_name("check-driver"),
            backlash_instance: encode_name("check-driver"),
            ..ActuatorSample::default()
        })
    };
    loop {
        waiter.wait(Duration::from_millis(2), || rx.has_samples())?;
        let now = Instant::now();
        while let Some(s) = rx.next()? {
            if ended_at.is_some() {
                rec.after_end += 1;
                continue;
            }
            if let Some(last) = rec.seen.last_mut()
                && s.tick == last.sample.tick
            {
                last.repeats += 1;
                continue;
            }
            // Lockstep: a new tick while the last one waits for its answer is an
            // advance without a command.
            if opts.clock == ClockMode::Lockstep
                && rec.seen.last().is_some_and(|l| l.command.is_none())
            {
                rec.advanced_while_withheld += 1;
            }
            if !rec.due(s.tick) {
                continue; // an old sample: nothing to answer
            }
            last_new = now;
            let k = s.tick;
            let mut seen = Seen { sample: s, arrived: now, repeats: 0, command: None };
            let lockstep_hold = opts.clock == ClockMode::Lockstep && k == script.w;
            if script.answered(k) && !lockstep_hold {
                let c = script.command(k);
                answer(k, c)?;
                seen.command = Some(c);
            }
            rec.seen.push(seen);
            if s.flags & FLAG_END_OF_RUN != 0 {
                ended_at = Some(now);
            }
        }
        // Lockstep: the withheld answer goes out after its time.
        if let Some(last) = rec.seen.last_mut()
            && opts.clock == ClockMode::Lockstep
            && last.command.is_none()
            && last.sample.tick == script.w
            && now.duration_since(last.arrived) >= LOCKSTEP_WITHHOLD
        {
            let c = script.command(script.w);
            answer(script.w, c)?;
            last.command = Some(c);
            last_new = now;
        }
        if ended_at.is_some_and(|t| now.duration_since(t) >= AFTER_END) {
            break;
        }
        let waited = (now.duration_since(started), now.duration_since(last_new));
        if let Some(why) = cut_short(&rec, opts, script, waited, stop) {
            rec.cut_short = Some(why);
            break;
        }
    }
    Ok(rec)
}

/// Why the check must stop before the run's end, if it must: a stop request, no plant,
/// a plant gone silent (`waited`: since the start and since the last new tick), or one
/// that runs past its ticks.
fn cut_short(
    rec: &Record,
    opts: &CheckOptions,
    script: &Script,
    waited: (Duration, Duration),
    stop: &AtomicBool,
) -> Option<String> {
    let (since_start, since_new) = waited;
    if stopped(stop) {
        return Some("stopped (Ctrl-C)".into());
    }
    if rec.seen.is_empty() && since_start >= opts.first_sample {
        return Some(format!(
            "no sensor sample in {} s: is a plant running in namespace {}?",
            opts.first_sample.as_secs_f64(),
            opts.namespace
        ));
    }
    if !rec.seen.is_empty() && since_new >= SILENCE {
        return Some(format!(
            "the plant went silent after tick {} for {} s",
            rec.seen.len().saturating_sub(1),
            SILENCE.as_secs()
        ));
    }
    if rec.seen.len() as u64 > script.ticks + 1000 {
        return Some(format!("the plant ran past its {} ticks", script.ticks));
    }
    None
}

/// The clauses after the wire types, from what the run showed.
fn judge(opts: &CheckOptions, script: &Script, rec: &Record) -> Vec<Clause> {
    let mut out = Vec::new();
    if let Some(why) = &rec.cut_short
        && rec.seen.len() < 2
    {
        out.push(clause("samples", false, why.clone()));
        return out;
    }
    out.push(ticks_clause(opts, script, rec));
    out.push(cadence_clause(opts, rec));
    out.push(finite_clause(rec));
    out.push(echo_clause(rec));
    out.push(encoders_clause(script, rec));
    out.push(match opts.clock {
        ClockMode::Lockstep => lockstep_wait_clause(script, rec),
        ClockMode::Realtime => watchdog_clause(opts, script, rec),
    });
    out.push(end_clause(script, rec));
    out.push(truth_clause(rec));
    out
}

fn ticks_clause(opts: &CheckOptions, script: &Script, rec: &Record) -> Clause {
    let first = rec.seen[0].sample.tick;
    let worst_t = rec
        .seen
        .iter()
        .map(|s| (s.sample.t - s.sample.tick as f64 * opts.period_s).abs())
        .fold(0.0, f64::max);
    let last = rec.seen.last().map_or(0, |s| s.sample.tick);
    let mut problems = Vec::new();
    if first != 0 {
        problems.push(format!("the first tick is {first}, not 0"));
    }
    if let Some((want, got)) = rec.jumps.first() {
        problems.push(format!(
            "{} out of order (first: tick {got} where {want} was due)",
            rec.jumps.len()
        ));
    }
    // 1 µs: a driver that accumulates t in floating point stays far inside it.
    if worst_t > 1e-6 {
        let bad = rec
            .seen
            .iter()
            .find(|s| (s.sample.t - s.sample.tick as f64 * opts.period_s).abs() > 1e-6);
        if let Some(b) = bad {
            problems.push(format!(
                "t = {} s at tick {} where k·Ts = {} s: the plant does not run at {} Hz",
                b.sample.t,
                b.sample.tick,
                b.sample.tick as f64 * opts.period_s,
                1.0 / opts.period_s
            ));
        }
    }
    if last + 1 != script.ticks && rec.cut_short.is_none() {
        problems.push(format!("{} ticks where the run has {}", last + 1, script.ticks));
    }
    if let Some(why) = &rec.cut_short {
        problems.push(why.clone());
    }
    if problems.is_empty() {
        clause(
            "ticks",
            true,
            format!("0..{last} consecutive, t = k·Ts (max |t − k·Ts| {worst_t:.1e} s)"),
        )
    } else {
        clause("ticks", false, problems.join("; "))
    }
}

/// Percentile `p` (0–1) of sorted `xs`.
fn percentile(xs: &[f64], p: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs[((xs.len() - 1) as f64 * p).round() as usize]
}

fn cadence_clause(opts: &CheckOptions, rec: &Record) -> Clause {
    let wall =
        rec.seen.last().map_or(Duration::ZERO, |l| l.arrived.duration_since(rec.seen[0].arrived));
    if opts.clock == ClockMode::Lockstep {
        let rate = (rec.seen.len().saturating_sub(1)) as f64 / wall.as_secs_f64().max(1e-9);
        return clause(
            "cadence",
            true,
            format!(
                "lockstep: {} ticks in {:.2} s ({rate:.0} ticks/s, paced by the answers)",
                rec.seen.len(),
                wall.as_secs_f64()
            ),
        );
    }
    // From tick 1 on (tick 0 goes round the loop before the plant's clock starts).
    let mut periods: Vec<f64> = rec
        .seen
        .windows(2)
        .skip(1)
        .map(|w| w[1].arrived.duration_since(w[0].arrived).as_secs_f64())
        .collect();
    periods.sort_by(f64::total_cmp);
    // The median over spans of SPAN ticks: a checker woken late reads several samples at
    // once, which splits single periods into ~0 and ~2 Ts on a busy machine and drags
    // their median, while a plant's own rate shows over any span.
    const SPAN: usize = 20;
    let mut spans: Vec<f64> = rec
        .seen
        .get(1..)
        .unwrap_or_default()
        .windows(SPAN + 1)
        .map(|w| {
            let ticks = w[SPAN].sample.tick.saturating_sub(w[0].sample.tick).max(1) as f64;
            w[SPAN].arrived.duration_since(w[0].arrived).as_secs_f64() / ticks
        })
        .collect();
    spans.sort_by(f64::total_cmp);
    let (p50, p99, max) =
        (percentile(&spans, 0.5), percentile(&periods, 0.99), percentile(&periods, 1.0));
    let ts = opts.period_s;
    let pass = (p50 / ts - 1.0).abs() <= 0.05;
    clause(
        "cadence",
        pass,
        format!(
            "period p50 {:.3} ms (over {SPAN}-tick spans), p99 {:.3} ms, max {:.3} ms; expected {:.3} ms ± 5 % at p50",
            p50 * 1e3,
            p99 * 1e3,
            max * 1e3,
            ts * 1e3
        ),
    )
}

fn finite_clause(rec: &Record) -> Clause {
    let bad = rec.seen.iter().find(|s| {
        let x = &s.sample;
        let truth = x.flags & FLAG_TRUTH == 0
            || [
                x.truth_theta_m,
                x.truth_theta_l,
                x.truth_omega_m,
                x.truth_omega_l,
                x.truth_shaft_torque,
            ]
            .iter()
            .all(|v| v.is_finite());
        !([x.t, x.theta_m, x.theta_l, x.applied_torque].iter().all(|v| v.is_finite()) && truth)
    });
    match bad {
        None => clause("finite", true, format!("every field of {} samples finite", rec.seen.len())),
        Some(s) => clause("finite", false, format!("tick {}: {:?}", s.sample.tick, s.sample)),
    }
}

/// Whether two torques agree to the last few bits.
fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn echo_clause(rec: &Record) -> Clause {
    let (mut checked, mut wrong) = (0u64, Vec::new());
    for w in rec.seen.windows(2) {
        let (now, next) = (&w[0], &w[1]);
        let Some(c) = now.command else { continue };
        // A command that missed its deadline (the plant counted a miss) is not applied.
        if next.sample.deadline_misses != now.sample.deadline_misses {
            continue;
        }
        checked += 1;
        if !same(next.sample.applied_torque, c) {
            wrong.push((now.sample.tick, c, next.sample.applied_torque));
        }
    }
    match wrong.first() {
        None if checked > 0 => clause(
            "torque echo",
            true,
            format!(
                "applied_torque of tick k+1 = the command of tick k on {checked} of {checked} ticks"
            ),
        ),
        None => clause("torque echo", false, "no answered tick to check"),
        Some((k, c, got)) => clause(
            "torque echo",
            false,
            format!(
                "{} of {checked} ticks differ; first: tick {k} commanded {c} N·m, the plant reports {got} N·m applied",
                wrong.len()
            ),
        ),
    }
}

fn encoders_clause(script: &Script, rec: &Record) -> Clause {
    let at = |k: u64| rec.seen.get(k as usize).map(|s| s.sample);
    let (Some(s0), Some(sh), Some(sa), Some(sm), Some(sb)) = (
        at(0),
        at(script.a / 2),
        at(script.a),
        at(script.a + (script.b - script.a) / 2),
        at(script.b),
    ) else {
        return clause("encoders move", false, "the run ended before the torque phases did");
    };
    let (early, late) = (sh.theta_m - s0.theta_m, sa.theta_m - sh.theta_m);
    let (brake_early, brake_late) = (sm.theta_m - sa.theta_m, sb.theta_m - sm.theta_m);
    let load = rec.seen[..=script.b as usize]
        .iter()
        .map(|s| (s.sample.theta_l - s0.theta_l).abs())
        .fold(0.0, f64::max);
    let accelerates = late > early && late > 0.0;
    let decelerates = brake_late < brake_early;
    let load_moves = load > 1e-4;
    let measured = format!(
        "θm moved {:+.4} then {:+.4} rad under +{} N·m (accelerating: {}), {:+.4} then {:+.4} rad under −{} N·m (decelerating: {}); θl moved up to {:.4} rad",
        early,
        late,
        script.torque,
        yes(accelerates),
        brake_early,
        brake_late,
        script.torque,
        yes(decelerates),
        load
    );
    clause("encoders move", accelerates && decelerates && load_moves, measured)
}

fn yes(b: bool) -> &'static str {
    if b { "yes" } else { "no" }
}

fn lockstep_wait_clause(script: &Script, rec: &Record) -> Clause {
    let Some(held) = rec.seen.get(script.w as usize) else {
        return clause("waits for commands", false, "the run ended before the withheld tick");
    };
    let pass = held.repeats >= 1 && rec.advanced_while_withheld == 0;
    clause(
        "waits for commands",
        pass,
        format!(
            "answer to tick {} withheld {} ms: {} repeated sensor samples, {} samples of a later tick",
            script.w,
            LOCKSTEP_WITHHOLD.as_millis(),
            held.repeats,
            rec.advanced_while_withheld
        ),
    )
}

fn watchdog_clause(opts: &CheckOptions, script: &Script, rec: &Record) -> Clause {
    let (w, n) = (script.w, script.withheld);
    // Sample k+1 reports the torque applied over tick k.
    let applied: Vec<f64> = (w + 1..=w + n)
        .filter_map(|k| rec.seen.get(k as usize).map(|s| s.sample.applied_torque))
        .collect();
    if applied.len() < n as usize {
        return clause("watchdog", false, "the run ended during the withheld stretch");
    }
    let last = script.command(w - 1);
    let never_more = applied.iter().all(|t| t.abs() <= last.abs() * (1.0 + 1e-9));
    let held = applied.iter().take_while(|t| same(**t, last)).count() as u64;
    let zero_from = applied.iter().position(|t| t.abs() <= 1e-9).map(|i| i as u64);
    let stays_zero =
        zero_from.is_some_and(|z| applied[z as usize..].iter().all(|t| t.abs() <= 1e-9));
    let in_time = zero_from.is_some_and(|z| z <= script.hold + script.ramp + WATCHDOG_SLACK);
    // Commands again: the first answered tick after the stretch is applied.
    let resume = (w + n..w + n + 10).find_map(|k| {
        let (now, next) = (rec.seen.get(k as usize)?, rec.seen.get(k as usize + 1)?);
        now.command.filter(|c| same(next.sample.applied_torque, *c)).map(|_| k - (w + n))
    });
    // Against the project's own watchdog, tick for tick (a note, not a requirement).
    let mut wd = Watchdog::from_settings(&opts.watchdog, opts.period_s);
    wd.command_sample(&ActuatorSample { torque: last, ..ActuatorSample::default() });
    let exact = applied.iter().all(|t| same(*t, wd.miss().0));
    let mut measured =
        format!("commands stopped at tick {w} for {n} ticks: held {last} N·m for {held} ticks, ");
    match zero_from {
        Some(z) => {
            let _ =
                write!(measured, "zero after {z} (expected by {}), ", script.hold + script.ramp);
        }
        None => {
            let _ = write!(
                measured,
                "never zero (still {} N·m), ",
                applied.last().copied().unwrap_or(f64::NAN)
            );
        }
    }
    let _ = write!(
        measured,
        "never above the last command: {}; resumed {}; {} the project's hold-then-ramp",
        yes(never_more),
        resume.map_or("never".into(), |r| format!("{r} ticks after commands came back")),
        if exact { "exactly" } else { "unlike" }
    );
    clause("watchdog", never_more && in_time && stays_zero && resume.is_some(), measured)
}

fn end_clause(script: &Script, rec: &Record) -> Clause {
    let flagged: Vec<u64> = rec
        .seen
        .iter()
        .filter(|s| s.sample.flags & FLAG_END_OF_RUN != 0)
        .map(|s| s.sample.tick)
        .collect();
    let last = rec.seen.last().map_or(0, |s| s.sample.tick);
    let pass = flagged == [script.ticks - 1] && last == script.ticks - 1 && rec.after_end == 0;
    let measured = match flagged.as_slice() {
        [] => format!(
            "no end-of-run flag by tick {last} (expected on tick {}: start the plant with the same --duration)",
            script.ticks - 1
        ),
        [k] => format!("on tick {k}, the last; {} samples after it", rec.after_end),
        many => {
            format!("on {} ticks (first {}, last {})", many.len(), many[0], many[many.len() - 1])
        }
    };
    clause("end of run", pass, measured)
}

fn truth_clause(rec: &Record) -> Clause {
    let flagged = rec.seen.iter().filter(|s| s.sample.flags & FLAG_TRUTH != 0).count();
    if flagged == 0 {
        clause("truth fields", true, "not flagged: a hardware driver (the loop ignores truth_*)")
    } else if flagged == rec.seen.len() {
        clause(
            "truth fields",
            true,
            "flagged (FLAG_TRUTH) on every sample: simulation truth, finite",
        )
    } else {
        clause(
            "truth fields",
            false,
            format!(
                "FLAG_TRUTH on {flagged} of {} samples: set it always or never",
                rec.seen.len()
            ),
        )
    }
}

/// The clauses as the terminal shows them: `PASS  name  measured`, then a summary line.
pub fn report(clauses: &[Clause]) -> String {
    let width = clauses.iter().map(|c| c.name.len()).max().unwrap_or(0);
    let mut out = String::new();
    for c in clauses {
        let _ = writeln!(
            out,
            "{}  {:width$}  {}",
            if c.pass { "PASS" } else { "FAIL" },
            c.name,
            c.measured
        );
    }
    let passed = clauses.iter().filter(|c| c.pass).count();
    let _ = writeln!(out, "check-driver: {passed} of {} clauses pass", clauses.len());
    out
}

/// The clauses as JSON: `[{"clause", "pass", "measured"}]`.
pub fn report_json(clauses: &[Clause]) -> String {
    let v: Vec<serde_json::Value> = clauses
        .iter()
        .map(|c| serde_json::json!({"clause": c.name, "pass": c.pass, "measured": c.measured}))
        .collect();
    serde_json::Value::Array(v).to_string()
}

/// What the command line says to expect of the plant.
#[derive(Debug, Clone)]
pub struct Expect {
    /// Namespace the plant runs in.
    pub namespace: String,
    /// The clock the plant was started with.
    pub clock: ClockMode,
    /// Its rate, if not the configuration's.
    pub rate: Option<lashless::config::RateHz>,
    /// Its run length, s.
    pub duration: f64,
    /// Test torque, N·m.
    pub torque: f64,
    /// How long to wait for its first sample, s.
    pub wait_first: f64,
}

/// `lashctl check-driver`: the contract clauses of the plant in `namespace`, printed; exit
/// 1 when one fails.
pub fn command(
    expect: Expect,
    config: Option<&std::path::Path>,
    json: bool,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    let cfg = match config {
        Some(p) => lashless::config::Config::from_file(p)?,
        None => lashless::config::Config::default(),
    };
    let period_s = expect.rate.map_or(cfg.timing.period_s, |r| 1.0 / r.0);
    let wait = expect.wait_first;
    if !(wait.is_finite() && wait > 0.0 && wait <= 3600.0) {
        return Err(RunError::BadInput(format!(
            "--wait-first {wait} is invalid: use 0 (exclusive) to 3600 s"
        )));
    }
    let opts = CheckOptions {
        namespace: expect.namespace,
        clock: expect.clock,
        period_s,
        duration_s: expect.duration,
        torque_nm: expect.torque,
        watchdog: cfg.watchdog,
        first_sample: Duration::from_secs_f64(wait),
    };
    let clauses = run(&opts, stop)?;
    if json {
        out!("{}", report_json(&clauses));
    } else {
        out!("{}", report(&clauses).trim_end());
    }
    let failed: Vec<&str> = clauses.iter().filter(|c| !c.pass).map(|c| c.name).collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(RunError::Runtime(format!("the plant fails: {}", failed.join(", "))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(clock: ClockMode) -> CheckOptions {
        CheckOptions {
            namespace: "t".into(),
            clock,
            period_s: 0.001,
            duration_s: 3.0,
            torque_nm: 1.0,
            watchdog: WatchdogSection::default(),
            first_sample: Duration::from_secs(10),
        }
    }

    #[test]
    fn the_script_pushes_brakes_holds_and_withholds_where_the_clauses_look() {
        let s = Script::new(&opts(ClockMode::Realtime), 3000);
        assert_eq!((s.a, s.b, s.w), (500, 1000, 1500));
        assert_eq!((s.hold, s.ramp, s.withheld), (50, 50, 120));
        assert_eq!(s.command(0), 1.0);
        assert_eq!(s.command(700), -1.0);
        assert_eq!(s.command(1499), 0.5);
        assert!(!s.answered(1500) && !s.answered(1619) && s.answered(1620));
        assert_eq!(s.command(1700), 0.0);
        // Lockstep withholds one answer, for a time (the plant must wait for it).
        let l = Script::new(&opts(ClockMode::Lockstep), 3000);
        assert_eq!(l.withheld, 1);
        assert!(!l.answered(1500) && l.answered(1501));
    }

    #[test]
    fn a_run_too_short_for_the_script_or_a_bad_torque_is_bad_input() {
        let mut o = opts(ClockMode::Lockstep);
        o.duration_s = 0.5;
        assert!(ticks_of(&o).unwrap_err().to_string().contains("--duration 0.5"));
        o.duration_s = 3.0;
        o.torque_nm = f64::NAN;
        assert!(ticks_of(&o).unwrap_err().is_bad_input());
    }

    #[test]
    fn a_gap_in_the_ticks_is_one_jump_and_an_old_tick_is_not_taken() {
        let mut rec = Record::default();
        let seen = |tick| Seen {
            sample: SensorSample { tick, ..SensorSample::default() },
            arrived: Instant::now(),
            repeats: 0,
            command: None,
        };
        for tick in [0, 1, 2, 5, 6, 7] {
            assert!(rec.due(tick), "{tick}");
            rec.seen.push(seen(tick));
        }
        assert!(!rec.due(4), "an old tick");
        assert_eq!(rec.jumps, vec![(3, 5), (8, 4)]);
    }

    #[test]
    fn the_report_says_pass_or_fail_per_clause_and_counts() {
        let r = report(&[clause("ticks", true, "ok"), clause("watchdog", false, "never zero")]);
        assert!(
            r.contains("PASS  ticks     ok") && r.contains("FAIL  watchdog  never zero"),
            "{r}"
        );
        assert!(r.ends_with("check-driver: 1 of 2 clauses pass\n"));
    }
}
