//! lashctl: the operator tool. Every subcommand is a function here; `main.rs` only
//! parses, starts logging, installs the stop flag and maps the outcome to an exit code.

/// `println!` for lashctl's results: a reader that closed stdout (`lashctl metrics x |
/// head -2`) ends the output quietly instead of a panic; other write errors fail the
/// command (exit 1). Returns from the enclosing function on failure.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::write_stdout(format_args!($($arg)*))?
    };
}

/// Writes one line to stdout; a closed pipe is not an error.
pub(crate) fn write_stdout(args: std::fmt::Arguments<'_>) -> Result<(), RunError> {
    use std::io::Write as _;
    match writeln!(std::io::stdout().lock(), "{args}") {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(RunError::runtime(e)),
        _ => Ok(()),
    }
}

pub mod check_driver;
pub mod cli;
pub mod command;
pub mod echo;
pub mod figures;
pub mod foxglove;
pub mod mcap;
pub mod monitor;
pub mod plot;
pub mod record;
pub mod remote;
pub mod sweep;
pub mod up;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use lashless::analysis::misses::MissPattern;
use lashless::analysis::sim;
use lashless::analysis::trace::{self, TraceRow};
use lashless::config::{Config, resolve};
use lashless::control::design::{ContactDesign, Margins, design_contact_controller, margins};
use lashless::model::params::PlantParams;
use lashless::model::plant::Plant;
use lashless::model::reference::{CsvError, read_csv_columns};
use lashless::wire::{EventKind, decode_name};
use lashless_process::runtime::RunError;

use crate::cli::{Cli, Command, ScenarioArgs};

/// Runs one lashctl command.
pub fn run(cli: Cli, stop: &AtomicBool) -> Result<(), RunError> {
    match cli.command {
        Command::Figures { out, config } => cmd_figures(&out, config.as_deref()),
        Command::Sim { scenario, out, json, plot, events, misses } => {
            cmd_sim(&scenario, out.as_deref(), json, plot.as_deref(), events.as_deref(), &misses)
        }
        Command::Sweep { compensations, params, scenario, out, json, jobs } => {
            sweep::command(&params, compensations.as_deref(), &scenario, &out, json, jobs)
        }
        Command::ReplayPlant { torque, out, backlash, substeps, config } => {
            cmd_replay_plant(&torque, &out, backlash, substeps, config.as_deref())
        }
        Command::Design { config, json, plot } => {
            cmd_design(config.as_deref(), json, plot.as_deref())
        }
        Command::Scenario { scenario, out } => cmd_scenario(&scenario, out.as_deref()),
        Command::Foxglove { namespace, host, port, max_rate, scenario } => {
            let cfg = scenario_config(&scenario)?;
            let opts = foxglove::FoxgloveOptions {
                namespace,
                host,
                port,
                max_rate_hz: max_rate,
                period_s: cfg.timing.period_s,
            };
            tidy(&opts.namespace, foxglove::run(&opts, stop))
        }
        Command::Record {
            namespace,
            scenario,
            out,
            mcap,
            metrics,
            events,
            ready_file,
            max_seconds,
            allow_gaps,
            strict,
            zenoh,
        } => {
            let opts = record::RecordOptions {
                namespace,
                out,
                mcap,
                metrics,
                events,
                ready_file,
                max_seconds,
                duration_s: scenario.options.overrides.duration_s.filter(|&d| d != 0.0),
                allow_gaps,
                strict,
                zenoh,
            };
            cmd_record(&scenario, &opts, stop)
        }
        // With no loop running, a command leaves no iceoryx2 node counter behind.
        Command::Swap { namespace, slot, to, json } => {
            tidy(&namespace, command::swap(&namespace, &slot, &to, json))
        }
        Command::Status { namespace, json } => tidy(&namespace, command::status(&namespace, json)),
        Command::Cleanup { namespace } => cmd_cleanup(&namespace),
        Command::Up(args) => up::run(&args, stop),
        Command::WireLayout => {
            print!("{}", lashless::io::topics::layout_markdown());
            Ok(())
        }
        Command::Echo { topic, namespace, count, json, zenoh } => {
            echo::run(&echo::EchoOptions { namespace, topic, count, json, zenoh }, stop)
        }
        Command::Monitor { namespace, window, zenoh } => {
            monitor::run(&namespace, window, zenoh.as_deref(), stop)
        }
        Command::CheckDriver { namespace, clock, rate, duration, torque, config, json } => {
            cmd_check_driver(
                namespace,
                clock,
                rate,
                duration,
                torque,
                config.as_deref(),
                json,
                stop,
            )
        }
        Command::Bridge { namespace, listen, connect } => {
            remote::bridge(&remote::BridgeOptions { namespace, listen, connect }, stop)
        }
        Command::Plot { file, out, config, backlash } => plot_file(&file, &out, config, backlash),
        Command::Metrics { trace: path, scenario } => cmd_metrics(&path, &scenario),
    }
}

/// `lashctl figures`: the gallery, on the nominal scenario or the given base configuration.
fn cmd_figures(out: &Path, config: Option<&Path>) -> Result<(), RunError> {
    let base = match config {
        Some(p) => {
            let c = Config::from_file(p)?;
            lashless::control::validate(&c)?;
            c
        }
        None => figures::nominal()?,
    };
    figures::write_all(&base, out)?;
    eprintln!(
        "figures, metrics.json, metrics.md, robustness.png/.md and frequency.png/.md written to {}",
        out.display()
    );
    Ok(())
}

/// `lashctl sim`: one in-process run, with its trace, events and plot written where asked
/// and its metrics printed.
fn cmd_sim(
    scenario: &ScenarioArgs,
    out: Option<&Path>,
    json: bool,
    plot: Option<&Path>,
    events: Option<&Path>,
    misses: &cli::MissArgs,
) -> Result<(), RunError> {
    let cfg = scenario_config(scenario)?;
    let pattern = miss_pattern(misses, cfg.timing.ticks().unwrap_or(0))?;
    let result = match out {
        Some(path) if mcap::is_mcap(path) => sim_to_mcap(path, &cfg, &pattern)?,
        _ => sim::simulate_with_misses(&cfg, &pattern)?,
    };
    if let Some(path) = out.filter(|p| !mcap::is_mcap(p)) {
        write(path, &trace::to_csv(&result.rows))?;
    }
    if let Some(path) = events {
        let mut text = String::from("tick,kind,detail\n");
        for e in &result.events {
            let kind = EventKind::from_u32(e.kind).map_or("unknown", |k| k.name());
            let detail = decode_name(&e.detail).replace([',', '\n'], ";");
            text.push_str(&format!("{},{kind},{detail}\n", e.tick));
        }
        write(path, &text)?;
    }
    if let Some(path) = plot {
        let title = format!(
            "{} compensation, sine {} Hz, true a = {} rad (controllers assume {})",
            cfg.laws.backlash.name(),
            cfg.reference.frequency_hz,
            cfg.plant.backlash_rad,
            cfg.model.backlash_rad
        );
        let meta = plot::TracePlot {
            title,
            a_nominal_rad: cfg.model.backlash_rad,
            a_true_rad: cfg.plant.backlash_rad,
        };
        plot::plot_trace(&result.rows, &meta, path).map_err(RunError::runtime)?;
    }
    let m = sim::metrics(&cfg, &result.rows);
    if json {
        out!("{}", serde_json::to_string_pretty(&m).map_err(RunError::runtime)?);
    } else {
        out!(
            "{} ticks: rms_error {:.3e} rad, max_error {:.3e} rad, impacts {}, mean impact velocity {:.3e} rad/s, torque variation {:.3e} N·m/tick",
            result.rows.len(),
            m.rms_error,
            m.max_error,
            m.impacts,
            m.mean_impact_velocity,
            m.torque_variation
        );
    }
    Ok(())
}

/// Simulates `cfg` into an MCAP recording with the channels a recording of the process
/// set has: the samples the loop's topics would carry, tick by tick, then the events and
/// the trace rows.
fn sim_to_mcap(
    path: &Path,
    cfg: &Config,
    pattern: &MissPattern,
) -> Result<sim::SimOutput, RunError> {
    use lashless::io::topics::TopicId;
    let period = cfg.timing.period_s;
    let meta = [("source", "lashctl sim".to_string()), ("period_s", period.to_string())];
    let mut rec = mcap::Recording::create(path, &meta).map_err(RunError::runtime)?;
    let mut failed = None;
    let result = sim::simulate_observed(cfg, pattern, &mut |s| {
        if failed.is_some() {
            return;
        }
        let t = s.sensor.tick as f64 * period;
        let mut write = || -> Result<(), mcap::McapError> {
            rec.write_sample(TopicId::Sensor, t, s.sensor)?;
            rec.write_sample(TopicId::Reference, t, s.reference)?;
            if let Some(c) = s.cycle {
                rec.write_sample(TopicId::Cycle, t, c)?;
            }
            if let Some([c, b]) = s.control {
                rec.write_sample(TopicId::ControlContact, t, c)?;
                rec.write_sample(TopicId::ControlBacklash, t, b)?;
            }
            if let Some(a) = s.actuator {
                rec.write_sample(TopicId::Actuator, t, a)?;
            }
            Ok(())
        };
        if let Err(e) = write() {
            failed = Some(e);
        }
    })?;
    if let Some(e) = failed {
        return Err(RunError::runtime(e));
    }
    for e in &result.events {
        rec.write_sample(TopicId::Events, e.tick as f64 * period, e).map_err(RunError::runtime)?;
    }
    for row in &result.rows {
        rec.write_row(row).map_err(RunError::runtime)?;
    }
    rec.finish().map_err(RunError::runtime)?;
    Ok(result)
}

/// The trace rows of a CSV trace or an MCAP recording (by the file's extension).
fn read_trace(path: &Path) -> Result<Vec<TraceRow>, RunError> {
    if mcap::is_mcap(path) {
        mcap::read_trace(path).map_err(RunError::input)
    } else {
        Ok(trace::read_csv(path)?)
    }
}

/// `lashctl replay-plant`: the plant driven open loop by a torque table.
fn cmd_replay_plant(
    torque: &Path,
    out: &Path,
    backlash: Option<f64>,
    substeps: Option<u32>,
    config: Option<&Path>,
) -> Result<(), RunError> {
    let mut cfg = match config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if let Some(a) = backlash {
        cfg.plant.backlash_rad = a;
    }
    if let Some(n) = substeps {
        cfg.plant.substeps = n;
    }
    // The flags get the configuration's bounds (substeps 1..=4096, the gap's range).
    cfg.validate()?;
    let text = read(torque)?;
    let rows = parse_torque_csv(&text)
        .map_err(|e| RunError::BadInput(format!("{}: {e}", torque.display())))?;
    let csv = replay(&cfg, &rows)?;
    write(out, &csv)
}

/// `lashctl design`: the contact controller's Bode design and margins, printed as text or
/// JSON, and plotted where asked.
fn cmd_design(config: Option<&Path>, json: bool, plot: Option<&Path>) -> Result<(), RunError> {
    let cfg = match config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    lashless::control::validate(&cfg)?;
    let plant = cfg.model_params();
    let d = design_contact_controller(&plant, &cfg.contact, cfg.timing.period_s)?;
    let m = margins(&plant, &d);
    if let Some(path) = plot {
        plot_design(&plant, &d, &m, path)?;
    }
    if json {
        let v = serde_json::json!({
            "crossover_rad_s": m.crossover_rad_s,
            "phase_margin_deg": m.phase_margin_deg,
            "gain_margin_db": m.gain_margin_db,
            "phase_crossover_rad_s": m.phase_crossover_rad_s,
            "resonance_rad_s": m.resonance_rad_s,
            "resonance_loop_gain_db": m.resonance_loop_gain_db,
            "design": d,
        });
        out!("{}", serde_json::to_string_pretty(&v).map_err(RunError::runtime)?);
    } else {
        print_design(&d, &m)?;
    }
    Ok(())
}

/// The Bode plot of a contact design (`lashctl design --plot`, the gallery's bode.png):
/// 2000 points from 0.1 rad/s to the Nyquist frequency.
pub(crate) fn plot_design(
    plant: &PlantParams,
    d: &ContactDesign,
    m: &Margins,
    path: &Path,
) -> Result<(), RunError> {
    let points =
        lashless::control::design::bode(plant, d, 0.1, std::f64::consts::PI / d.period_s, 2000);
    let title =
        format!("contact controller: Bode design on eq. (7), Tustin at {} ms", d.period_s * 1e3);
    plot::plot_bode(&points, m, &title, path).map_err(RunError::runtime)
}

/// The text report of `lashctl design`.
fn print_design(d: &ContactDesign, m: &Margins) -> Result<(), RunError> {
    out!("contact controller (Bode design on eq. (7), Tustin at {} s):", d.period_s);
    out!("  gain K               {:.4} N·m/rad", d.gain);
    out!("  PI corner ωi         {:.3} rad/s", d.integral_rad_s);
    out!("  lead zero / pole     {:.3} / {:.3} rad/s", d.lead_zero_rad_s, d.lead_pole_rad_s);
    out!(
        "  notch                {:.2} rad/s, ζ {} / {}",
        d.notch_rad_s,
        d.notch_zeta_zero,
        d.notch_zeta_pole
    );
    out!("  low-pass             {:.2} rad/s", d.lowpass_rad_s);
    out!("margins:");
    out!("  crossover            {:.3} rad/s", m.crossover_rad_s);
    out!("  phase margin         {:.2} deg", m.phase_margin_deg);
    out!(
        "  gain margin          {:.2} dB at {:.2} rad/s",
        m.gain_margin_db,
        m.phase_crossover_rad_s
    );
    out!(
        "  loop gain at resonance {:.2} dB (peak near {:.1} rad/s)",
        m.resonance_loop_gain_db,
        m.resonance_rad_s
    );
    Ok(())
}

/// `lashctl scenario`: the resolved configuration as TOML, to a file or stdout.
fn cmd_scenario(scenario: &ScenarioArgs, out: Option<&Path>) -> Result<(), RunError> {
    let cfg = scenario_config(scenario)?;
    let text = cfg.to_toml();
    match out {
        Some(p) => write(p, &text),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}

/// `lashctl record`: records a running loop, then removes the node counter a recorder
/// that waited for a loop that never came leaves behind.
fn cmd_record(
    scenario: &ScenarioArgs,
    opts: &record::RecordOptions,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    let cfg = scenario_config(scenario)?;
    let result = record::run(&cfg, opts, stop);
    // A recorder that waited for a loop that never came leaves no node counter.
    if opts.zenoh.is_none() {
        let _ = lashless::io::ipc::cleanup_namespace(&opts.namespace);
    }
    result
}

/// `result`, after removing the namespace's iceoryx2 node counter when nothing of it
/// runs (a command against no loop must leave no file).
fn tidy<T>(namespace: &str, result: Result<T, RunError>) -> Result<T, RunError> {
    if lashless::io::topics::validate_namespace(namespace).is_ok() {
        let _ = lashless::io::ipc::cleanup_namespace(namespace);
    }
    result
}

/// `lashctl check-driver`: the contract clauses of the plant in `namespace`, printed; exit
/// 1 when one fails.
#[allow(clippy::too_many_arguments)]
fn cmd_check_driver(
    namespace: String,
    clock: lashless_process::args::ClockMode,
    rate: Option<lashless::config::RateHz>,
    duration_s: f64,
    torque_nm: f64,
    config: Option<&Path>,
    json: bool,
    stop: &AtomicBool,
) -> Result<(), RunError> {
    let cfg = match config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    let period_s = rate.map_or(cfg.timing.period_s, |r| 1.0 / r.0);
    let opts = check_driver::CheckOptions {
        namespace,
        clock,
        period_s,
        duration_s,
        torque_nm,
        watchdog: cfg.watchdog,
    };
    let clauses = check_driver::run(&opts, stop)?;
    if json {
        out!("{}", check_driver::report_json(&clauses));
    } else {
        out!("{}", check_driver::report(&clauses).trim_end());
    }
    let failed: Vec<&str> = clauses.iter().filter(|c| !c.pass).map(|c| c.name).collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(RunError::Runtime(format!("the plant fails: {}", failed.join(", "))))
    }
}

/// `lashctl cleanup`: removes what crashed processes of a namespace left behind.
fn cmd_cleanup(namespace: &str) -> Result<(), RunError> {
    lashless::io::topics::validate_namespace(namespace).map_err(RunError::BadInput)?;
    let r = lashless::io::ipc::cleanup_namespace(namespace)?;
    out!(
        "namespace {namespace}: removed {} dead node(s); {} alive; node counter {}",
        r.dead_removed,
        r.alive,
        if r.counter_removed { "removed" } else { "kept" }
    );
    Ok(())
}

/// `lashctl metrics`: the metrics of a trace CSV as JSON.
fn cmd_metrics(path: &Path, scenario: &ScenarioArgs) -> Result<(), RunError> {
    let cfg = scenario_config(scenario)?;
    let rows = read_trace(path)?;
    let m = sim::metrics(&cfg, &rows);
    out!("{}", serde_json::to_string_pretty(&m).map_err(RunError::runtime)?);
    Ok(())
}

/// `lashctl plot`: the standard trace plot of any trace or recording CSV.
fn plot_file(
    file: &Path,
    out: &Path,
    config: Option<std::path::PathBuf>,
    backlash: Option<f64>,
) -> Result<(), RunError> {
    let overrides = lashless::config::Overrides { backlash_rad: backlash, ..Default::default() };
    let options = lashless::config::ScenarioOptions { scenario: None, overrides };
    let args = ScenarioArgs { config, options };
    let cfg = scenario_config(&args)?;
    let rows = read_trace(file)?;
    let name =
        file.file_name().map_or_else(|| file.display().to_string(), |n| n.to_string_lossy().into());
    let tick = |r: Option<&lashless::analysis::trace::TraceRow>| r.map_or(0, |r| r.tick);
    let (first, last) = (tick(rows.first()), tick(rows.last()));
    let title = format!(
        "{name}: {} ticks ({first}..{last}), a = {} rad{}",
        rows.len(),
        cfg.model.backlash_rad,
        if cfg.plant.backlash_rad == cfg.model.backlash_rad {
            String::new()
        } else {
            format!(" (true {})", cfg.plant.backlash_rad)
        }
    );
    let meta = plot::TracePlot {
        title,
        a_nominal_rad: cfg.model.backlash_rad,
        a_true_rad: cfg.plant.backlash_rad,
    };
    plot::plot_trace(&rows, &meta, out).map_err(|e| match e {
        plot::PlotError::EmptyTrace { .. } => {
            RunError::BadInput(format!("{}: {e}", file.display()))
        }
        e => RunError::runtime(e),
    })?;
    eprintln!("plot of {} written to {}", file.display(), out.display());
    Ok(())
}

/// Resolves `--scenario`/`--config` and the overrides into a validated configuration.
pub fn scenario_config(a: &ScenarioArgs) -> Result<Config, RunError> {
    let o = &a.options;
    resolve(a.config.as_deref(), o.scenario.as_deref(), &o.overrides).map_err(RunError::from)
}

/// A table the user named (at most `files::MAX_TABLE_BYTES`).
fn read(path: &Path) -> Result<String, RunError> {
    lashless::files::read_limited(path, lashless::files::MAX_TABLE_BYTES)
        .map_err(|source| RunError::Read { path: path.into(), source })
}

pub(crate) fn write(path: &Path, text: &str) -> Result<(), RunError> {
    std::fs::write(path, text).map_err(|source| RunError::Write { path: path.into(), source })
}

/// A torque table that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TorqueCsvError {
    /// Not a `t,torque` table of finite numbers.
    #[error(transparent)]
    Csv(#[from] CsvError),
    /// Fewer than two rows: no period.
    #[error("the table needs at least 2 rows to define its period, found {0}")]
    TooShort(usize),
    /// Row times not uniform.
    #[error("line {line}: t = {t} breaks the uniform period {period} s of the first rows")]
    NotUniform {
        /// 1-based line.
        line: usize,
        /// The time found.
        t: f64,
        /// The period of the first two rows.
        period: f64,
    },
}

/// A uniform torque table.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueTable {
    /// Time of the first row, s.
    pub t0: f64,
    /// Row period, s.
    pub period: f64,
    /// Torque of each row, N·m.
    pub torques: Vec<f64>,
}

/// Parses `t,torque` rows (the reference table's reader); checks they are uniform.
pub fn parse_torque_csv(text: &str) -> Result<TorqueTable, TorqueCsvError> {
    let rows = read_csv_columns(text, "torque")?;
    let ts: Vec<(usize, f64)> = rows.iter().map(|r| (r.line, r.t)).collect();
    let torques: Vec<f64> = rows.iter().map(|r| r.value).collect();
    if ts.len() < 2 {
        return Err(TorqueCsvError::TooShort(ts.len()));
    }
    let period = ts[1].1 - ts[0].1;
    if period.is_nan() || period <= 0.0 {
        return Err(TorqueCsvError::NotUniform { line: ts[1].0, t: ts[1].1, period });
    }
    for (j, &(line, t)) in ts.iter().enumerate() {
        let expected = ts[0].1 + j as f64 * period;
        if (t - expected).abs() > 1e-6 * period.max(1e-12) + 1e-12 * t.abs() {
            return Err(TorqueCsvError::NotUniform { line, t, period });
        }
    }
    Ok(TorqueTable { t0: ts[0].1, period, torques })
}

/// Replays a torque table on the plant of `cfg` from rest; returns the output CSV.
pub fn replay(cfg: &Config, table: &TorqueTable) -> Result<String, RunError> {
    let (period, torques) = (&table.period, &table.torques);
    cfg.plant.params().validate().map_err(|e| {
        RunError::BadInput(format!("plant.{} = {} is invalid: {}", e.name, e.value, e.reason))
    })?;
    let mut plant = Plant::new(cfg.plant.params(), cfg.plant.integrator(), *period)?;
    let mut out = String::with_capacity(torques.len() * 120);
    out.push_str("t,theta_m,theta_l,omega_m,omega_l,shaft_torque\n");
    for (k, &u) in torques.iter().enumerate() {
        plant.step(u);
        let s = plant.state();
        let t = table.t0 + (k + 1) as f64 * period;
        out.push_str(&format!(
            "{t},{},{},{},{},{}\n",
            s.theta_m,
            s.theta_l,
            s.omega_m,
            s.omega_l,
            plant.shaft_torque()
        ));
    }
    Ok(out)
}

/// The miss pattern `lashctl sim` injects: replayed from a file, generated, or none.
fn miss_pattern(args: &cli::MissArgs, ticks: u64) -> Result<MissPattern, RunError> {
    if let Some(path) = &args.misses {
        let text = lashless::files::read_limited(path, lashless::files::MAX_TABLE_BYTES)
            .map_err(|e| RunError::BadInput(format!("--misses {}: {e}", path.display())))?;
        return Ok(MissPattern::from_events_csv(&text, &path.display().to_string())?);
    }
    match args.miss_rate {
        Some(rate) => Ok(MissPattern::generate(rate, args.miss_burst, args.seed, ticks)?),
        None if args.miss_burst != 1.0 => {
            Err(RunError::BadInput(format!("--miss-burst {} needs --miss-rate", args.miss_burst)))
        }
        None => Ok(MissPattern::default()),
    }
}
