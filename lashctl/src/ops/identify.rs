//! `lashctl identify`: the drive train's parameters from data, each with a 95 % interval,
//! written as the `[model]` section the loop's `--config` takes (docs/commissioning.md).
//!
//! Online it stands in for the loop against a running plant process, as `check-driver`
//! does: it answers each `sensor` sample with the torque of its own excitation
//! (`lashless::analysis::identify::excite`) on `actuator`, records the readings and the
//! torque the plant reports it applied, and fits. Offline it fits a trace CSV or an MCAP
//! recording of any run.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use lashless::analysis::identify::excite::{Excitation, ExciteSpec};
use lashless::analysis::identify::fit::{self, Estimate, Fit, Record};
use lashless::io::ipc::{self, Endpoint, RECORDER_BUFFER, WaitStrategy, Waiter};
use lashless::io::topics;
use lashless::wire::{ActuatorSample, FLAG_END_OF_RUN, SensorSample, encode_name};
use lashless_process::args::ClockMode;
use lashless_process::runtime::{RunError, stopped};

use crate::common::output::{out, write};

/// How long the plant may be silent once it has started.
const SILENCE: Duration = Duration::from_secs(5);
/// Ticks of zero torque answered after the excitation, waiting for the plant's end of run.
const TAIL_TICKS: u64 = 1000;
/// Zero-torque answers after a runaway, so a lockstep plant applies zero before it is left.
const STOP_TICKS: u64 = 200;

/// The command line of `lashctl identify`.
#[derive(Debug, Clone)]
pub struct IdentifyArgs {
    /// A trace CSV or MCAP recording to fit offline; online when absent.
    pub file: Option<PathBuf>,
    /// Namespace of the plant (online).
    pub namespace: String,
    /// The clock the plant was started with (online).
    pub clock: ClockMode,
    /// Its rate, Hz.
    pub rate_hz: f64,
    /// The largest torque the excitation commands, N·m.
    pub torque_nm: f64,
    /// Loop time of the excitation, s.
    pub duration_s: f64,
    /// Half-width of the load's window, rad.
    pub travel_rad: f64,
    /// Speed bound, rad/s.
    pub max_speed_rad_s: f64,
    /// How long to wait for the plant's first sample, s.
    pub wait_first_s: f64,
    /// Where the `[model]` goes.
    pub out: PathBuf,
    /// Print JSON instead of the table.
    pub json: bool,
}

fn bad(text: String) -> RunError {
    RunError::BadInput(text)
}

/// Checks the online options; the excitation they ask for.
fn spec_of(args: &IdentifyArgs) -> Result<ExciteSpec, RunError> {
    let within = |v: f64, lo: f64, hi: f64| v.is_finite() && v > lo && v <= hi;
    if !within(args.rate_hz, 0.0, 1e6) || args.rate_hz < 1.0 {
        return Err(bad(format!("--rate {} is invalid: use 1 to 1e6 Hz", args.rate_hz)));
    }
    if !within(args.torque_nm, 0.0, 1e4) {
        return Err(bad(format!(
            "--torque {} is invalid: use a bound from 0 (exclusive) to 10000 N·m",
            args.torque_nm
        )));
    }
    let period_s = 1.0 / args.rate_hz;
    let ticks = args.duration_s / period_s;
    if !(args.duration_s.is_finite() && ticks >= 2.0 * fit::MIN_TICKS as f64 && ticks <= 1e7) {
        return Err(bad(format!(
            "--duration {} is invalid: use at least {} ticks ({} s at {} Hz), at most 1e7",
            args.duration_s,
            2 * fit::MIN_TICKS,
            2.0 * fit::MIN_TICKS as f64 * period_s,
            args.rate_hz
        )));
    }
    if !within(args.travel_rad, 0.0, 1e4) {
        return Err(bad(format!(
            "--travel {} is invalid: use a window from 0 (exclusive) to 10000 rad",
            args.travel_rad
        )));
    }
    if !within(args.max_speed_rad_s, 0.0, 1e5) {
        return Err(bad(format!(
            "--max-speed {} is invalid: use a bound from 0 (exclusive) to 1e5 rad/s",
            args.max_speed_rad_s
        )));
    }
    if !within(args.wait_first_s, 0.0, 3600.0) {
        return Err(bad(format!(
            "--wait-first {} is invalid: use 0 (exclusive) to 3600 s",
            args.wait_first_s
        )));
    }
    topics::validate_namespace(&args.namespace).map_err(RunError::BadInput)?;
    Ok(ExciteSpec {
        period_s,
        torque_nm: args.torque_nm,
        duration_s: args.duration_s,
        travel_rad: args.travel_rad,
        max_speed_rad_s: args.max_speed_rad_s,
        seed: 1,
    })
}

/// Where the record came from, for the report and the file's header.
#[derive(Debug, Clone)]
struct Source {
    what: String,
    ticks: usize,
}

/// `lashctl identify`.
pub fn command(args: &IdentifyArgs, stop: &AtomicBool) -> Result<(), RunError> {
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        return Err(bad(format!(
            "--out {}: no directory {}",
            args.out.display(),
            parent.display()
        )));
    }
    let (rec, source) = match &args.file {
        Some(path) => offline(path)?,
        None => online(args, &spec_of(args)?, stop)?,
    };
    let fitted = fit::fit(&rec).map_err(|e| match &args.file {
        Some(p) => bad(format!("{}: {e}", p.display())),
        None => RunError::Runtime(format!("the run cannot be fitted: {e}")),
    })?;
    write(&args.out, &model_toml(&fitted, &source, rec.period_s))?;
    if args.json {
        let peak = rec.torque.iter().fold(0.0f64, |m, u| m.max(u.abs()));
        out!("{}", report_json(&fitted, &source, peak));
    } else {
        out!("{}", report(&fitted, &source).trim_end());
    }
    eprintln!("identify: [model] written to {}", args.out.display());
    Ok(())
}

/// The record of a trace CSV or an MCAP recording: the encoder columns and the torque the
/// loop applied over each period.
fn offline(path: &Path) -> Result<(Record, Source), RunError> {
    let rows = crate::offline::trace::read_trace(path)?;
    let name = path.display();
    if rows.len() < 2 {
        return Err(bad(format!("{name}: {} rows: too short to fit", rows.len())));
    }
    if let Some(w) = rows.windows(2).find(|w| w[1].tick != w[0].tick + 1) {
        return Err(bad(format!(
            "{name}: tick {} follows tick {}: a record with a hole cannot be fitted (every tick, in order)",
            w[1].tick, w[0].tick
        )));
    }
    let (first, last) = (&rows[0], &rows[rows.len() - 1]);
    let period_s = (last.t - first.t) / (last.tick - first.tick) as f64;
    let rec = Record {
        period_s,
        torque: rows.iter().map(|r| r.torque).collect(),
        theta_m: rows.iter().map(|r| r.theta_m).collect(),
        theta_l: rows.iter().map(|r| r.theta_l).collect(),
    };
    Ok((rec, Source { what: format!("{name}"), ticks: rows.len() }))
}

/// Runs the excitation against the plant in `args.namespace`.
fn online(
    args: &IdentifyArgs,
    spec: &ExciteSpec,
    stop: &AtomicBool,
) -> Result<(Record, Source), RunError> {
    let ep = Endpoint::open(&args.namespace, "identify")?;
    let result = (|| {
        let sensor = ep.topic::<topics::Sensor>()?;
        let actuator = ep.topic::<topics::Actuator>()?;
        let rx = sensor.receiver(RECORDER_BUFFER)?;
        let tx = actuator.sender()?;
        let waiter = Waiter::new(WaitStrategy::Event)?;
        let _guard = waiter.attach(rx.listener())?;
        excite(args, spec, &rx, &tx, &waiter, stop)
    })();
    drop(ep);
    leave(&args.namespace);
    let rec = result?;
    let what = format!(
        "namespace {}, {} clock, {} s within ±{} N·m",
        args.namespace,
        match args.clock {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        },
        args.duration_s,
        args.torque_nm
    );
    let ticks = rec.torque.len();
    Ok((rec, Source { what, ticks }))
}

/// Removes the namespace's files once the plant has gone too (it ends its run after the
/// last answer): iceoryx2's node counter can only go with the last node. Bounded: a plant
/// that runs on keeps its files, and its own exit removes them.
fn leave(namespace: &str) {
    let until = Instant::now() + Duration::from_secs(2);
    while let Ok(report) = ipc::cleanup_namespace(namespace) {
        if report.alive == 0 || Instant::now() >= until {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The loop of the online run: a new sample in, the excitation's torque out; the record.
fn excite(
    args: &IdentifyArgs,
    spec: &ExciteSpec,
    rx: &ipc::Receiver<SensorSample>,
    tx: &ipc::Sender<ActuatorSample>,
    waiter: &Waiter,
    stop: &AtomicBool,
) -> Result<Record, RunError> {
    let mut exc = Excitation::new(*spec);
    let mut rec = Record { period_s: spec.period_s, ..Record::default() };
    let started = Instant::now();
    let mut last_new = Instant::now();
    let mut next: u64 = 0;
    // After the excitation or a runaway: answer zero until this tick, then leave.
    let mut zero_until: Option<(u64, Option<String>)> = None;
    let answer = |k: u64, torque: f64| {
        tx.send(ActuatorSample {
            tick: k,
            torque,
            contact_instance: encode_name("identify"),
            backlash_instance: encode_name("identify"),
            ..ActuatorSample::default()
        })
    };
    loop {
        if stopped(stop) {
            return Err(RunError::Runtime("stopped (Ctrl-C) before the excitation ended".into()));
        }
        waiter.wait(Duration::from_millis(2), || rx.has_samples())?;
        let now = Instant::now();
        while let Some(s) = rx.next()? {
            if s.tick < next {
                continue; // a retransmission or an old sample
            }
            if s.tick != next {
                answer(s.tick, 0.0)?;
                return Err(RunError::Runtime(format!(
                    "lost samples: tick {} came where {next} was due (a record with a hole cannot be fitted); torque set to zero",
                    s.tick
                )));
            }
            last_new = now;
            next = s.tick + 1;
            check_time(&s, spec.period_s)?;
            if let Some((until, why)) = &zero_until {
                answer(s.tick, 0.0)?;
                if s.tick >= *until || s.flags & FLAG_END_OF_RUN != 0 {
                    return match why {
                        Some(w) => Err(RunError::Runtime(format!("{w}; torque set to zero"))),
                        None => Ok(rec),
                    };
                }
                continue;
            }
            // The torque the plant applied over the last period: what the fit needs.
            if let Some(u) = rec.torque.last_mut() {
                *u = s.applied_torque;
            }
            match exc.command(s.tick, s.theta_m, s.theta_l) {
                Ok(Some(u)) => {
                    answer(s.tick, u)?;
                    rec.theta_m.push(s.theta_m);
                    rec.theta_l.push(s.theta_l);
                    rec.torque.push(u);
                    if s.flags & FLAG_END_OF_RUN != 0 {
                        if s.tick + 1 >= exc.ticks() {
                            return Ok(rec); // the plant's run and the excitation end together
                        }
                        return Err(RunError::Runtime(format!(
                            "the plant ended its run at tick {} before the excitation's {} ticks: start it with --duration {} or more",
                            s.tick,
                            exc.ticks(),
                            args.duration_s
                        )));
                    }
                }
                Ok(None) => {
                    answer(s.tick, 0.0)?;
                    if s.flags & FLAG_END_OF_RUN != 0 {
                        return Ok(rec);
                    }
                    zero_until = Some((s.tick + TAIL_TICKS, None));
                }
                Err(why) => {
                    answer(s.tick, 0.0)?;
                    zero_until = Some((s.tick + STOP_TICKS, Some(why.to_string())));
                }
            }
        }
        if next == 0 && now.duration_since(started).as_secs_f64() >= args.wait_first_s {
            return Err(RunError::Runtime(format!(
                "no sensor sample in {} s: is a plant running in namespace {}?",
                args.wait_first_s, args.namespace
            )));
        }
        if next > 0 && now.duration_since(last_new) >= SILENCE {
            if zero_until.as_ref().is_some_and(|(_, why)| why.is_none()) {
                return Ok(rec); // the plant stopped after the excitation: all is recorded
            }
            return Err(RunError::Runtime(format!(
                "the plant went silent after tick {} for {} s",
                next - 1,
                SILENCE.as_secs()
            )));
        }
    }
}

/// The plant's time must be k·Ts at the rate the excitation was designed for.
fn check_time(s: &SensorSample, period_s: f64) -> Result<(), RunError> {
    let want = s.tick as f64 * period_s;
    if (s.t - want).abs() > 1e-6 + 1e-9 * want {
        return Err(RunError::Runtime(format!(
            "the plant's tick {} is at t = {} s, not {want} s: it does not run at {} Hz (pass its --rate)",
            s.tick,
            s.t,
            1.0 / period_s
        )));
    }
    Ok(())
}

/// The estimates in the order of the `[model]` keys: key, estimate, unit.
fn rows(f: &Fit) -> Vec<(&'static str, Estimate, &'static str)> {
    vec![
        ("inertia_motor_kgm2", f.inertia_motor, "kg·m²"),
        ("friction_motor_nms_per_rad", f.friction_motor, "N·m·s/rad"),
        ("coulomb_motor_nm", f.coulomb_motor, "N·m"),
        ("inertia_load_kgm2", f.inertia_load, "kg·m²"),
        ("friction_load_nms_per_rad", f.friction_load, "N·m·s/rad"),
        ("coulomb_load_nm", f.coulomb_load, "N·m"),
        ("stiffness_nm_per_rad", f.stiffness, "N·m/rad"),
        ("damping_nms_per_rad", f.damping, "N·m·s/rad"),
        ("backlash_rad", f.backlash, "rad"),
        ("encoder_offset_rad", f.encoder_offset, "rad"),
    ]
}

/// Why a parameter is not in the model, if it is not.
fn why_not(f: &Fit, key: &str) -> Option<String> {
    f.undetermined.iter().find(|(k, _)| *k == key).map(|(_, w)| w.clone())
}

/// A value as the `[model]` takes it: a friction or damping the noise put below zero is 0.
fn model_value(key: &str, e: &Estimate) -> f64 {
    let non_negative = !key.starts_with("inertia") && !key.starts_with("stiffness");
    if non_negative && key != "encoder_offset_rad" { e.value.max(0.0) } else { e.value }
}

/// The white noise added to each reading before quantisation, as `[plant]` and `[model]`
/// spell it: the measured RMS less the quantisation's q²/12.
fn added_noise(f: &Fit) -> f64 {
    let q2 = f.counts_per_rev.map_or(0.0, |c| (2.0 * std::f64::consts::PI / c as f64).powi(2));
    (f.noise_rad * f.noise_rad - q2 / 12.0).max(0.0).sqrt()
}

/// The keys of one section: the determined estimates (with their intervals in comments
/// when `intervals`), the delay, the encoders.
fn section(f: &Fit, intervals: bool) -> String {
    let mut s = String::new();
    for (key, e, unit) in rows(f) {
        if key == "encoder_offset_rad" {
            if intervals {
                let _ = writeln!(
                    s,
                    "# encoder_offset_rad = {}  # θd read at the gap's centre, {} .. {} rad: not a key, the loop estimates it",
                    sig(e.value),
                    sig(e.low),
                    sig(e.high)
                );
            }
            continue;
        }
        match (why_not(f, key), intervals) {
            (Some(why), true) => {
                let _ = writeln!(
                    s,
                    "# {key}: not determined by this record ({why}); the default stands"
                );
            }
            (Some(_), false) => {}
            (None, true) => {
                let _ = writeln!(
                    s,
                    "{key} = {}  # {unit}, 95 %: {} .. {}",
                    sig(model_value(key, &e)),
                    sig(e.low),
                    sig(e.high)
                );
            }
            (None, false) => {
                let _ = writeln!(s, "{key} = {}", sig(model_value(key, &e)));
            }
        }
    }
    let delay = if !intervals {
        String::new()
    } else if f.delay_decisive {
        "  # exact: every other delay fits clearly worse".into()
    } else {
        "  # not decisive: the next-best delay fits within 20 %".into()
    };
    let _ = writeln!(s, "sensor_delay_ticks = {}{delay}", f.delay_ticks);
    let counts = match (f.counts_per_rev, intervals) {
        (Some(c), true) => format!("{c}  # every reading a whole count of 2π/{c}"),
        (None, true) => {
            "0  # the readings lie on no lattice: ideal (or finer than the noise)".into()
        }
        (c, false) => c.unwrap_or(0).to_string(),
    };
    let _ = writeln!(s, "encoder_counts_per_rev = {counts}");
    let note = if intervals {
        format!("  # added before quantisation; {} rad RMS per reading in all", sig(f.noise_rad))
    } else {
        String::new()
    };
    let _ = writeln!(s, "encoder_noise_rad = {}{note}", sig(added_noise(f)));
    s
}

/// The file `identify` writes: `[model]`, the controllers' belief, with each value's 95 %
/// interval; `[plant]` the same drive, so that `lashctl sim --config` and a simulated
/// launch run the loop on the drive as identified. What the record leaves open stays out
/// (the defaults stand).
fn model_toml(f: &Fit, source: &Source, period_s: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# The drive as `lashctl identify` found it: {}, {} ticks.",
        source.what, source.ticks
    );
    let _ = writeln!(s, "# `--config` takes this file; `lashctl tune --model` starts from it.");
    let _ = writeln!(s, "\n[timing]\nperiod_s = {period_s}");
    let _ = writeln!(
        s,
        "\n[plant]  # the simulator's drive: the identified one\n{}",
        section(f, false)
    );
    let _ = write!(
        s,
        "[model]  # what the controllers believe, with each value's 95 % interval\n{}",
        section(f, true)
    );
    s
}

/// Six significant digits: plain between 1e-3 and 1e5, scientific beyond.
fn sig(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-3..1e5).contains(&a) {
        let text = format!("{v:.5e}");
        text.parse::<f64>().map_or(text, |x| format!("{x}"))
    } else {
        format!("{v:.5e}")
    }
}

/// The human table.
fn report(f: &Fit, source: &Source) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "identify: {}, {} ticks", source.what, source.ticks);
    let _ = writeln!(s, "{:<28} {:>14} {:>30}  unit", "parameter", "estimate", "95 % interval");
    for (key, e, unit) in rows(f) {
        let interval = format!("{} .. {}", sig(e.low), sig(e.high));
        let note = why_not(f, key).map_or(String::new(), |w| format!("  (not determined: {w})"));
        let _ = writeln!(s, "{key:<28} {:>14} {interval:>30}  {unit}{note}", sig(e.value));
    }
    let _ = writeln!(
        s,
        "{:<28} {:>14} {:>30}  ticks{}",
        "sensor_delay_ticks",
        f.delay_ticks,
        "exact",
        if f.delay_decisive { "" } else { "  (not decisive)" }
    );
    let counts = f.counts_per_rev.map_or("none (ideal)".to_string(), |c| c.to_string());
    let _ =
        writeln!(s, "{:<28} {:>14} {:>30}  counts/rev", "encoder_counts_per_rev", counts, "exact");
    let _ = writeln!(s, "{:<28} {:>14} {:>30}  rad", "encoder_noise_rad", sig(f.noise_rad), "");
    let _ = writeln!(
        s,
        "fit: {} motor and {} load equations, residual RMS {:.3} / {:.3} N·m",
        f.rows.0, f.rows.1, f.residual_rms.0, f.residual_rms.1
    );
    s
}

/// The JSON report: `{"estimates": {key: {"value", "low", "high", "determined"}}, …}`,
/// with the largest torque the record holds (online: what the plant reported applying).
fn report_json(f: &Fit, source: &Source, peak_applied_nm: f64) -> String {
    let mut est = serde_json::Map::new();
    for (key, e, unit) in rows(f) {
        est.insert(
            key.into(),
            serde_json::json!({"value": e.value, "low": e.low, "high": e.high, "unit": unit,
                "determined": why_not(f, key).is_none()}),
        );
    }
    let exact = |v: f64, unit: &str| serde_json::json!({"value": v, "low": v, "high": v, "unit": unit, "determined": true});
    est.insert("sensor_delay_ticks".into(), exact(f64::from(f.delay_ticks), "ticks"));
    if let Some(c) = f.counts_per_rev {
        est.insert("encoder_counts_per_rev".into(), exact(c as f64, "counts/rev"));
    }
    let undetermined: Vec<serde_json::Value> =
        f.undetermined.iter().map(|(k, w)| serde_json::json!({"key": k, "why": w})).collect();
    serde_json::json!({
        "source": source.what,
        "ticks": source.ticks,
        "estimates": est,
        "encoder_noise_rad": f.noise_rad,
        "peak_applied_nm": peak_applied_nm,
        "delay_decisive": f.delay_decisive,
        "delay_residuals": f.delay_residuals,
        "rows": {"motor": f.rows.0, "load": f.rows.1},
        "residual_rms_nm": {"motor": f.residual_rms.0, "load": f.residual_rms.1},
        "undetermined": undetermined,
    })
    .to_string()
}
