//! `lashctl sim` and `lashctl scenario`: one scenario in one process, and its resolved
//! configuration.

use std::path::Path;

use lashless::analysis::misses::MissPattern;
use lashless::analysis::sim;
use lashless::analysis::trace;
use lashless::config::Config;
use lashless::wire::{EventKind, decode_name};
use lashless_process::runtime::RunError;

use crate::common::output::{out, write};
use crate::common::scenario::{self, MissArgs, ScenarioArgs};
use crate::common::{mcap, plot};

/// `lashctl sim`: one in-process run, with its trace, events and plot written where asked
/// and its metrics printed.
pub fn run(
    scenario: &ScenarioArgs,
    out: Option<&Path>,
    json: bool,
    plot: Option<&Path>,
    events: Option<&Path>,
    misses: &MissArgs,
) -> Result<(), RunError> {
    let cfg = scenario::config(scenario)?;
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
            "{} ticks: rms_error {:.3e} rad, max_error {:.3e} rad, impacts {}, mean impact velocity {:.3e} rad/s, torque variation {:.3e} N·m/tick (on {})",
            result.rows.len(),
            m.rms_error,
            m.max_error,
            m.impacts,
            m.mean_impact_velocity,
            m.torque_variation,
            match m.basis {
                lashless::analysis::metrics::Basis::Truth => "truth",
                lashless::analysis::metrics::Basis::Readings => "the encoder readings",
            }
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

/// `lashctl scenario`: the resolved configuration as TOML, to a file or stdout.
pub fn print_scenario(scenario: &ScenarioArgs, out: Option<&Path>) -> Result<(), RunError> {
    let cfg = scenario::config(scenario)?;
    let text = cfg.to_toml();
    match out {
        Some(p) => write(p, &text),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}

/// The miss pattern `lashctl sim` injects: replayed from a file, generated, or none.
fn miss_pattern(args: &MissArgs, ticks: u64) -> Result<MissPattern, RunError> {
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
