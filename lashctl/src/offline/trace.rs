//! `lashctl metrics` and `lashctl plot`: what a recorded trace (CSV or MCAP) says.

use std::path::Path;

use lashless::analysis::sim;
use lashless::analysis::trace::{self, TraceRow};
use lashless_process::runtime::RunError;

use crate::common::output::out;
use crate::common::scenario::{self, ScenarioArgs};
use crate::common::{mcap, plot};

/// `lashctl metrics`: the metrics of a trace CSV as JSON.
pub fn metrics(path: &Path, scenario: &ScenarioArgs) -> Result<(), RunError> {
    let cfg = scenario::config(scenario)?;
    let rows = read_trace(path)?;
    let m = sim::metrics(&cfg, &rows);
    // Metrics of no tick would read as a perfect run.
    if m.ticks_in_window == 0 {
        let end = rows.last().map_or(0.0, |r| r.t);
        return Err(RunError::BadInput(format!(
            "{}: no tick in the metrics window: the trace ends at t = {end} s and the window \
             starts at {} s (the second half of a {} s run); give the run's --duration or --config",
            path.display(),
            m.window_start_s,
            cfg.timing.duration_s
        )));
    }
    out!("{}", serde_json::to_string_pretty(&m).map_err(RunError::runtime)?);
    Ok(())
}

/// `lashctl plot`: the standard trace plot of any trace or recording CSV.
pub fn plot(
    file: &Path,
    out: &Path,
    config: Option<std::path::PathBuf>,
    backlash: Option<f64>,
) -> Result<(), RunError> {
    let overrides = lashless::config::Overrides { backlash_rad: backlash, ..Default::default() };
    let options = lashless::config::ScenarioOptions { scenario: None, overrides };
    let args = ScenarioArgs { config, options };
    let cfg = scenario::config(&args)?;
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

/// The trace rows of a CSV trace or an MCAP recording (by the file's extension).
pub(crate) fn read_trace(path: &Path) -> Result<Vec<TraceRow>, RunError> {
    if mcap::is_mcap(path) {
        mcap::read_trace(path).map_err(RunError::input)
    } else {
        Ok(trace::read_csv(path)?)
    }
}
