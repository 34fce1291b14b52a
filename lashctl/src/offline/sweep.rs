//! `lashctl sweep`: a grid of in-process simulations, run in parallel, and its metrics as
//! JSON, Markdown tables and one line plot per metric.
//!
//! Layout:
//! - [`Param`], [`Axis`] and [`Grid`]: what is swept, parsed from `--param NAME=V1,V2,...`
//!   and `--compensation A,B,...`; the grid is the cartesian product of every axis and the
//!   compensations, in a fixed order (the first axis varies slowest, the compensation
//!   fastest);
//! - [`Grid::configs`]: every cell's configuration, validated before anything runs, so a
//!   bad value exits 2 at once instead of after minutes of simulation;
//! - [`run`]: the cells on a rayon pool, results in grid order whatever the scheduling;
//! - [`markdown`], [`line_plot`] and [`write`]: `sweep.json`, `sweep.md`, `<metric>.png`.
//!
//! `lashctl figures` builds its gap-robustness figure from the same pieces.

use crate::common::output::out;
use std::fmt;
use std::fmt::Write as _;
use std::path::Path;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lashless::analysis::metrics::Metrics;
use lashless::analysis::sim;
use lashless::config::{Compensation, Config, ConfigError, OPTIONS, OptionSpec, Overrides};
use lashless_process::runtime::RunError;
use rayon::prelude::*;
use serde::ser::{SerializeMap, SerializeStruct};
use serde::{Serialize, Serializer};

use crate::common::plot::{LinePanel, LinePlot, LineSeries, plot_lines};
use crate::common::scenario::ScenarioArgs;

/// A scenario option a sweep can vary: the `lashctl sim` flag of the same name, from the
/// one table of scenario options ([`lashless::config::OPTIONS`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Param(&'static OptionSpec);

impl Param {
    /// The names [`Param::parse`] accepts, for messages.
    pub fn names() -> String {
        let names: Vec<&str> = OPTIONS.iter().filter(|o| o.sweep).map(|o| o.flag).collect();
        names.join(", ")
    }

    /// Parses a name of [`Param::names`].
    pub fn parse(s: &str) -> Option<Param> {
        OptionSpec::find(s).filter(|o| o.sweep).map(Param)
    }

    /// The command-line name (the flag without `--`).
    pub fn name(self) -> &'static str {
        self.0.flag
    }

    /// The unit of its values.
    pub fn unit(self) -> &'static str {
        self.0.unit
    }

    /// Name and unit, for table headings and axes: `backlash (rad)`.
    pub fn label(self) -> String {
        format!("{} ({})", self.name(), self.unit())
    }

    /// Parses one value of this parameter; the range is checked with the whole cell.
    fn value(self, text: &str) -> Result<Value, SweepError> {
        let bad = |reason: String| SweepError::BadValue {
            param: self.name(),
            value: text.to_string(),
            reason,
        };
        if self.0.count {
            text.trim()
                .parse::<u64>()
                .map(Value::Count)
                .map_err(|_| bad(format!("not a whole number of {}", self.unit())))
        } else {
            text.trim()
                .parse::<f64>()
                .map(Value::Real)
                .map_err(|_| bad(format!("not a number of {}", self.unit())))
        }
    }

    /// Sets this option to `v` in `o`, as the flag would.
    fn set(self, v: Value, o: &mut Overrides) -> Result<(), SweepError> {
        self.0.set(o, &v.to_string()).map_err(|reason| SweepError::BadValue {
            param: self.name(),
            value: v.to_string(),
            reason,
        })
    }
}

/// One value of a swept parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A real value in the parameter's unit.
    Real(f64),
    /// A count (`encoder-counts`).
    Count(u64),
}

impl Value {
    /// The value as a number, for plot axes.
    pub fn as_f64(self) -> f64 {
        match self {
            Value::Real(x) => x,
            Value::Count(n) => n as f64,
        }
    }
}

impl fmt::Display for Value {
    /// The shortest text that reads back as the same value (`0.05`, `131072`).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Real(x) => write!(f, "{x}"),
            Value::Count(n) => write!(f, "{n}"),
        }
    }
}

impl Serialize for Value {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match *self {
            Value::Real(x) => s.serialize_f64(x),
            Value::Count(n) => s.serialize_u64(n),
        }
    }
}

/// One swept parameter and its values, in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The parameter.
    pub param: Param,
    /// Its values.
    pub values: Vec<Value>,
}

impl Axis {
    /// Parses `NAME=V1,V2,...` (one `--param`).
    pub fn parse(spec: &str) -> Result<Axis, SweepError> {
        let (name, list) =
            spec.split_once('=').ok_or_else(|| SweepError::Syntax(spec.to_string()))?;
        let name = name.trim();
        let param = Param::parse(name).ok_or_else(|| SweepError::UnknownParam(name.into()))?;
        if list.trim().is_empty() {
            return Err(SweepError::Syntax(spec.to_string()));
        }
        let mut values: Vec<Value> = Vec::new();
        for text in list.split(',').map(str::trim) {
            let v = param.value(text)?;
            if values.contains(&v) {
                return Err(SweepError::BadValue {
                    param: param.name(),
                    value: text.to_string(),
                    reason: "given twice".into(),
                });
            }
            values.push(v);
        }
        Ok(Axis { param, values })
    }
}

/// A cell of the grid: the index of its value on every axis and of its compensation.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellKey {
    /// Index into each axis' values, in axis order.
    pub indices: Vec<usize>,
    /// Index into the grid's compensations.
    pub compensation: usize,
}

/// What a sweep varies: the cartesian product of its axes and compensations.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The swept parameters; the first is the plots' horizontal axis.
    pub axes: Vec<Axis>,
    /// The compensations every parameter combination runs with.
    pub compensations: Vec<Compensation>,
}

impl Grid {
    /// Parses the `--param` specs and the `--compensation` list (`None`: every kind of
    /// [`Compensation::ALL`]).
    pub fn parse(params: &[String], compensations: Option<&str>) -> Result<Grid, SweepError> {
        let mut axes: Vec<Axis> = Vec::new();
        for spec in params {
            let axis = Axis::parse(spec)?;
            if axes.iter().any(|a| a.param == axis.param) {
                return Err(SweepError::DuplicateParam(axis.param.name()));
            }
            axes.push(axis);
        }
        if axes.is_empty() {
            return Err(SweepError::NoParam);
        }
        let compensations = match compensations {
            None => Compensation::ALL.to_vec(),
            Some(list) => parse_compensations(list)?,
        };
        let cells = axes.iter().try_fold(compensations.len(), |n, a| n.checked_mul(a.values.len()));
        if cells.is_none_or(|n| n > MAX_CELLS) {
            return Err(SweepError::TooManyCells(cells));
        }
        Ok(Grid { axes, compensations })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product::<usize>() * self.compensations.len()
    }

    /// Whether the grid has no cell (an axis or the compensation list is empty).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every cell in grid order: the first axis varies slowest, the compensation fastest,
    /// so consecutive runs of `compensations.len()` cells share their parameter values.
    pub fn cells(&self) -> Vec<CellKey> {
        let n_comp = self.compensations.len();
        (0..self.len())
            .map(|k| {
                let mut rest = k / n_comp;
                let mut indices = vec![0; self.axes.len()];
                for (j, axis) in self.axes.iter().enumerate().rev() {
                    indices[j] = rest % axis.values.len();
                    rest /= axis.values.len();
                }
                CellKey { indices, compensation: k % n_comp }
            })
            .collect()
    }

    /// The parameter values of a cell, in axis order.
    pub fn values(&self, key: &CellKey) -> Vec<(Param, Value)> {
        self.axes.iter().zip(&key.indices).map(|(a, &i)| (a.param, a.values[i])).collect()
    }

    /// A cell as text for messages: `backlash=0.08, compensation=paper`.
    pub fn describe(&self, key: &CellKey) -> String {
        let mut s = String::new();
        for (p, v) in self.values(key) {
            let _ = write!(s, "{}={v}, ", p.name());
        }
        s + "compensation=" + self.compensations[key.compensation].name()
    }

    /// Every cell's configuration: `base` with the cell's compensation and values, as the
    /// flags of `lashctl sim` would set them. Each is validated and must have an end, so
    /// a bad value is reported, naming its cell, before any simulation starts.
    pub fn configs(&self, base: &Config) -> Result<Vec<Config>, SweepError> {
        self.cells()
            .iter()
            .map(|key| {
                let mut o = Overrides {
                    compensation: Some(self.compensations[key.compensation]),
                    ..Overrides::default()
                };
                for (p, v) in self.values(key) {
                    p.set(v, &mut o)?;
                }
                let mut cfg = base.clone();
                o.apply(&mut cfg);
                lashless::control::validate(&cfg)
                    .map_err(|source| SweepError::Cell { cell: self.describe(key), source })?;
                if cfg.timing.ticks().is_none() {
                    return Err(SweepError::Endless(self.describe(key)));
                }
                Ok(cfg)
            })
            .collect()
    }
}

/// Parses a comma-separated list of compensations (`none,pi-p,inverse,paper,adaptive`).
pub fn parse_compensations(list: &str) -> Result<Vec<Compensation>, SweepError> {
    let mut out: Vec<Compensation> = Vec::new();
    for name in list.split(',').map(str::trim) {
        let c = Compensation::parse(name)
            .ok_or_else(|| SweepError::UnknownCompensation(name.to_string()))?;
        if out.contains(&c) {
            return Err(SweepError::DuplicateCompensation(c.name()));
        }
        out.push(c);
    }
    Ok(out)
}

/// A sweep that cannot run as given: bad input, exit code 2.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A `--param` that is not `NAME=V1,V2,...`.
    #[error("--param {0:?} must be NAME=V1,V2,... (NAME one of {names})", names = Param::names())]
    Syntax(String),
    /// A `--param` name that is no scenario option.
    #[error("--param {0:?} is not a scenario option: use {names}", names = Param::names())]
    UnknownParam(String),
    /// The same parameter in two `--param`s.
    #[error("--param {0} is given twice")]
    DuplicateParam(&'static str),
    /// No `--param` at all.
    #[error("a sweep needs at least one --param NAME=V1,V2,... (NAME one of {names})", names = Param::names())]
    NoParam,
    /// A value that does not parse, is given twice, or is out of range.
    #[error("--param {param}={value:?} is invalid: {reason}")]
    BadValue {
        /// The parameter.
        param: &'static str,
        /// The value as given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A compensation name that `Compensation::parse` does not know.
    #[error("--compensation {0:?} is invalid: use {names}", names = Compensation::NAMES)]
    UnknownCompensation(String),
    /// The same compensation twice in the list.
    #[error("--compensation {0} is given twice")]
    DuplicateCompensation(&'static str),
    /// A cell whose configuration the validation rejects.
    #[error("sweep cell {cell}: {source}")]
    Cell {
        /// The cell, e.g. `backlash=-1, compensation=paper`.
        cell: String,
        /// Why its configuration is invalid (names the key and the value).
        source: ConfigError,
    },
    /// A cell without an end (duration 0).
    #[error("sweep cell {0}: duration 0 runs forever; a sweep needs a duration > 0 s")]
    Endless(String),
    /// `--jobs 0`.
    #[error("--jobs 0 is invalid: must be at least 1 thread")]
    NoThreads,
    /// `--jobs` above [`MAX_JOBS`].
    #[error("--jobs {0} is invalid: use at most {MAX_JOBS} threads")]
    TooManyThreads(usize),
    /// A grid of more than [`MAX_CELLS`] cells (`None`: more than `usize` can count).
    #[error(
        "the grid has {} cells: a sweep runs at most {MAX_CELLS} (each cell holds a run configuration); split it into several sweeps",
        .0.map_or_else(|| "too many".to_string(), |n| n.to_string())
    )]
    TooManyCells(Option<usize>),
}

/// The most threads a sweep starts (`--jobs`), as `lashctl tune` allows.
pub const MAX_JOBS: usize = 256;

/// The most cells a sweep runs: each holds its configuration (a few kB) until the
/// results are written, so 10⁶ cells would take gigabytes before the first run.
pub const MAX_CELLS: usize = 10_000;

impl From<SweepError> for RunError {
    fn from(e: SweepError) -> Self {
        RunError::input(e)
    }
}

/// The result of one cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// Where it sits in the grid.
    pub key: CellKey,
    /// Its metrics over the steady window (docs/architecture.md §5).
    pub metrics: Metrics,
}

/// A finished sweep: the grid and every cell's metrics, in grid order. Serialises as
/// `sweep.json`: `{"params": [names], "compensations": [names], "cells": [{"params":
/// {name: value}, "compensation": name, "metrics": {...}}]}`.
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep {
    /// What was swept.
    pub grid: Grid,
    /// One per cell of [`Grid::cells`], in that order.
    pub cells: Vec<Cell>,
}

impl Serialize for Sweep {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let params: Vec<&str> = self.grid.axes.iter().map(|a| a.param.name()).collect();
        let compensations: Vec<&str> = self.grid.compensations.iter().map(|c| c.name()).collect();
        let cells: Vec<CellJson<'_>> =
            self.cells.iter().map(|cell| CellJson { grid: &self.grid, cell }).collect();
        let mut st = s.serialize_struct("Sweep", 3)?;
        st.serialize_field("params", &params)?;
        st.serialize_field("compensations", &compensations)?;
        st.serialize_field("cells", &cells)?;
        st.end()
    }
}

struct CellJson<'a> {
    grid: &'a Grid,
    cell: &'a Cell,
}

impl Serialize for CellJson<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut st = s.serialize_struct("Cell", 3)?;
        st.serialize_field("params", &ParamsJson(self.grid.values(&self.cell.key)))?;
        st.serialize_field(
            "compensation",
            self.grid.compensations[self.cell.key.compensation].name(),
        )?;
        st.serialize_field("metrics", &self.cell.metrics)?;
        st.end()
    }
}

/// A cell's parameters as a JSON object in axis order (a `serde_json::Map` would sort them).
struct ParamsJson(Vec<(Param, Value)>);

impl Serialize for ParamsJson {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (p, v) in &self.0 {
            map.serialize_entry(p.name(), v)?;
        }
        map.end()
    }
}

/// Runs every cell (`configs` from [`Grid::configs`]) on `jobs` threads (default: the
/// available parallelism), with a progress bar on stderr when it is a terminal.
pub fn run(grid: &Grid, configs: &[Config], jobs: Option<usize>) -> Result<Sweep, RunError> {
    let threads = match jobs {
        Some(0) => return Err(SweepError::NoThreads.into()),
        Some(n) if n > MAX_JOBS => return Err(SweepError::TooManyThreads(n).into()),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let keys = grid.cells();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| RunError::Runtime(format!("cannot start {threads} sweep threads: {e}")))?;
    let bar = progress_bar(configs.len());
    let metrics: Result<Vec<Metrics>, RunError> = pool.install(|| {
        configs
            .par_iter()
            .zip(&keys)
            .map(|(cfg, key)| {
                let out = sim::simulate(cfg).map_err(|e| {
                    RunError::BadInput(format!("sweep cell {}: {e}", grid.describe(key)))
                })?;
                let m = sim::metrics(cfg, &out.rows);
                bar.inc(1);
                Ok(m)
            })
            .collect()
    });
    bar.finish_and_clear();
    let cells =
        keys.into_iter().zip(metrics?).map(|(key, metrics)| Cell { key, metrics }).collect();
    Ok(Sweep { grid: grid.clone(), cells })
}

/// A bar of `len` cells on stderr; indicatif draws nothing when stderr is not a terminal
/// (tests, pipes, CI logs).
fn progress_bar(len: usize) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("sweep {bar:40} {pos}/{len} cells, {elapsed} (eta {eta})")
    {
        bar.set_style(style);
    }
    bar
}

/// A metric of the tables and plots.
#[derive(Debug, Clone, Copy)]
pub struct Metric {
    /// The key in the metrics JSON, and the plot's file stem.
    pub key: &'static str,
    /// What it is, with its unit, for headings and axes.
    pub label: &'static str,
    /// Plotted on a log axis: across compensations the values span decades (impact
    /// speeds run from 0.02 to 20 rad/s).
    pub log: bool,
    /// A count, printed as a whole number.
    pub count: bool,
    /// Its value in a run's metrics; none when the run has none (no gap estimate).
    pub value: fn(&Metrics) -> Option<f64>,
}

/// `rms_error`: √mean(e²), rad.
pub const RMS_ERROR: Metric = Metric {
    key: "rms_error",
    label: "rms error (rad)",
    log: true,
    count: false,
    value: |m| Some(m.rms_error),
};

/// `mean_impact_velocity`: mean |ωm − ωl| at the impacts, rad/s.
pub const MEAN_IMPACT_VELOCITY: Metric = Metric {
    key: "mean_impact_velocity",
    label: "mean impact speed (rad/s)",
    log: true,
    count: false,
    value: |m| Some(m.mean_impact_velocity),
};

/// Every metric of `sweep.md` and of the sweep's plots, in table order.
pub const METRICS: [Metric; 8] = [
    RMS_ERROR,
    Metric {
        key: "max_error",
        label: "max error (rad)",
        log: true,
        count: false,
        value: |m| Some(m.max_error),
    },
    Metric {
        key: "impacts",
        label: "impacts",
        log: false,
        count: true,
        value: |m| Some(m.impacts as f64),
    },
    MEAN_IMPACT_VELOCITY,
    Metric {
        key: "max_impact_velocity",
        label: "max impact speed (rad/s)",
        log: true,
        count: false,
        value: |m| Some(m.max_impact_velocity),
    },
    Metric {
        key: "torque_variation",
        label: "torque variation (N·m/tick)",
        log: true,
        count: false,
        value: |m| Some(m.torque_variation),
    },
    Metric {
        key: "backlash_estimate_rad",
        label: "gap estimate â at the end (rad)",
        log: false,
        count: false,
        value: |m| m.backlash_estimate_rad,
    },
    Metric {
        key: "mean_traversal_s",
        label: "mean traversal time (s)",
        log: false,
        count: false,
        value: |m| m.mean_traversal_s,
    },
];

/// A metric's value as the tables print it: `2.800e-3` (as metrics.md), counts whole,
/// `—` where the run has none.
fn fmt_metric(metric: &Metric, m: &Metrics) -> String {
    match (metric.value)(m) {
        None => "—".into(),
        Some(v) if metric.count => format!("{v:.0}"),
        Some(v) => format!("{v:.3e}"),
    }
}

/// The sweep as Markdown: `# title`, the note, then one table per metric of [`METRICS`]
/// with one row per parameter combination and one column per compensation.
pub fn markdown(sweep: &Sweep, title: &str, note: &str) -> String {
    let grid = &sweep.grid;
    let mut s = format!("# {title}\n\n{note}\n");
    let n_comp = grid.compensations.len().max(1);
    for metric in &METRICS {
        let _ = write!(s, "\n## {}\n\n|", metric.label);
        for axis in &grid.axes {
            let _ = write!(s, " {} |", axis.param.label());
        }
        for c in &grid.compensations {
            let _ = write!(s, " `{}` |", c.name());
        }
        s.push_str("\n|");
        s.push_str(&"---|".repeat(grid.axes.len() + grid.compensations.len()));
        s.push('\n');
        for row in sweep.cells.chunks(n_comp) {
            s.push('|');
            if let Some(first) = row.first() {
                for (_, v) in grid.values(&first.key) {
                    let _ = write!(s, " {v} |");
                }
            }
            for cell in row {
                let _ = write!(s, " {} |", fmt_metric(metric, &cell.metrics));
            }
            s.push('\n');
        }
    }
    s
}

/// A line plot of `metrics` (one panel each) against the first parameter: one line per
/// compensation and combination of the other parameters' values. When the horizontal axis
/// is the true half gap, the gap estimate's panel also shows the true value as a dashed
/// line.
pub fn line_plot(sweep: &Sweep, title: String, metrics: &[Metric]) -> LinePlot {
    let grid = &sweep.grid;
    let Some(x_axis) = grid.axes.first() else {
        return LinePlot {
            title,
            x_desc: String::new(),
            x_marker: None,
            x_log: false,
            panels: Vec::new(),
        };
    };
    // The combinations of the other axes' values, in grid order.
    let mut others: Vec<&[usize]> = Vec::new();
    for cell in &sweep.cells {
        let other = &cell.key.indices[1..];
        if !others.contains(&other) {
            others.push(other);
        }
    }
    let panels = metrics
        .iter()
        .map(|metric| {
            let mut series = Vec::new();
            for (oi, other) in others.iter().enumerate() {
                for (ci, c) in grid.compensations.iter().enumerate() {
                    // A compensation keeps its colour from sweep to sweep; further
                    // combinations of the other parameters take the next four.
                    let rank = Compensation::ALL.iter().position(|k| k == c).unwrap_or(ci);
                    let colour = rank + Compensation::ALL.len() * oi;
                    let mut label = c.name().to_string();
                    for (axis, &i) in grid.axes[1..].iter().zip(*other) {
                        let _ = write!(
                            label,
                            ", {} = {} {}",
                            axis.param.name(),
                            axis.values[i],
                            axis.param.unit()
                        );
                    }
                    let points = sweep
                        .cells
                        .iter()
                        .filter(|cell| {
                            cell.key.compensation == ci && cell.key.indices[1..] == **other
                        })
                        .map(|cell| {
                            let x = x_axis.values[cell.key.indices[0]].as_f64();
                            (x, (metric.value)(&cell.metrics).unwrap_or(f64::NAN))
                        })
                        .collect();
                    series.push(LineSeries { label, points, colour, dashed: false });
                }
            }
            if metric.key == "backlash_estimate_rad" && x_axis.param.name() == "backlash" {
                let points = x_axis.values.iter().map(|v| (v.as_f64(), v.as_f64())).collect();
                let label = "true half gap".to_string();
                series.push(LineSeries { label, points, colour: 0, dashed: true });
            }
            LinePanel { y_desc: metric.label.to_string(), log_y: metric.log, series }
        })
        .collect();
    LinePlot { title, x_desc: x_axis.param.label(), x_marker: None, x_log: false, panels }
}

/// Writes `dir/sweep.json`, `dir/sweep.md` and `dir/<metric>.png` for every metric of
/// [`METRICS`] that some cell has; returns the PNGs' file names.
pub fn write(sweep: &Sweep, dir: &Path) -> Result<Vec<String>, RunError> {
    crate::common::output::write(&dir.join("sweep.json"), &(to_json(sweep)? + "\n"))?;
    let n = sweep.cells.len();
    let note = format!(
        "{n} in-process runs (`lashctl sweep`); metrics over the steady window (docs/architecture.md §5). \
         Rows: {}; columns: compensation.",
        sweep.grid.axes.iter().map(|a| a.param.name()).collect::<Vec<_>>().join(" × ")
    );
    crate::common::output::write(&dir.join("sweep.md"), &markdown(sweep, "Sweep", &note))?;
    let mut pngs = Vec::new();
    for metric in &METRICS {
        if !sweep.cells.iter().any(|c| (metric.value)(&c.metrics).is_some()) {
            continue;
        }
        let x = sweep.grid.axes.first().map_or("", |a| a.param.name());
        let plot = line_plot(sweep, format!("sweep: {} against {x}", metric.label), &[*metric]);
        let file = format!("{}.png", metric.key);
        plot_lines(&plot, &dir.join(&file)).map_err(RunError::runtime)?;
        pngs.push(file);
    }
    Ok(pngs)
}

/// `sweep.json`'s text (pretty-printed).
pub fn to_json(sweep: &Sweep) -> Result<String, RunError> {
    serde_json::to_string_pretty(sweep).map_err(RunError::runtime)
}

/// `lashctl sweep`: parses and validates the whole grid, runs it and writes `out`.
/// `scenario` is the base of every cell; `compensations` is the comma-separated list.
pub fn command(
    params: &[String],
    compensations: Option<&str>,
    scenario: &ScenarioArgs,
    out: &Path,
    json: bool,
    jobs: Option<usize>,
) -> Result<(), RunError> {
    match jobs {
        Some(0) => return Err(SweepError::NoThreads.into()),
        Some(n) if n > MAX_JOBS => return Err(SweepError::TooManyThreads(n).into()),
        _ => {}
    }
    let grid = Grid::parse(params, compensations)?;
    let base = crate::common::scenario::config(scenario)?;
    let configs = grid.configs(&base)?;
    std::fs::create_dir_all(out)
        .map_err(|e| RunError::Runtime(format!("cannot create {}: {e}", out.display())))?;
    let sweep = run(&grid, &configs, jobs)?;
    let pngs = write(&sweep, out)?;
    if json {
        out!("{}", to_json(&sweep)?);
    }
    eprintln!(
        "sweep: {} cells; sweep.json, sweep.md and {} plots written to {}",
        sweep.cells.len(),
        pngs.len(),
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn specs(s: &[&str]) -> Vec<String> {
        s.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn the_grid_is_the_product_of_the_params_and_compensations_first_param_slowest() {
        let grid = Grid::parse(
            &specs(&["backlash=0.08, 0.12", "encoder-counts=0,131072"]),
            Some("paper,adaptive"),
        )
        .unwrap();
        assert_eq!(grid.axes[0].values, [Value::Real(0.08), Value::Real(0.12)]);
        assert_eq!(grid.axes[1].values, [Value::Count(0), Value::Count(131072)]);
        assert_eq!(grid.compensations, [Compensation::Paper, Compensation::Adaptive]);
        assert_eq!(grid.len(), 8);
        let described: Vec<String> = grid.cells().iter().map(|k| grid.describe(k)).collect();
        assert_eq!(
            described[..3],
            [
                "backlash=0.08, encoder-counts=0, compensation=paper",
                "backlash=0.08, encoder-counts=0, compensation=adaptive",
                "backlash=0.08, encoder-counts=131072, compensation=paper",
            ]
        );
        assert_eq!(described[7], "backlash=0.12, encoder-counts=131072, compensation=adaptive");
        let configs = grid.configs(&Config::default()).unwrap();
        assert_eq!(configs.len(), 8);
        assert_eq!(configs[7].plant.backlash_rad, 0.12);
        assert_eq!(configs[7].plant.encoder_counts_per_rev, 131072);
        assert_eq!(configs[7].laws, Compensation::Adaptive.laws());
        assert_eq!(configs[0].laws, Compensation::Paper.laws());
    }

    #[test]
    fn without_a_compensation_list_every_kind_runs() {
        let grid = Grid::parse(&specs(&["rate=500,1000"]), None).unwrap();
        assert_eq!(grid.compensations, Compensation::ALL);
        let configs = grid.configs(&Config::default()).unwrap();
        assert_eq!(configs[0].timing.period_s, 1.0 / 500.0);
    }

    #[test]
    fn bad_specs_are_refused_naming_the_bad_part() {
        let cases: [(&[&str], Option<&str>, &str); 8] = [
            (&["nonsense=1"], None, "\"nonsense\""),
            (&["backlash=abc"], None, "\"abc\""),
            (&["backlash"], None, "NAME=V1,V2"),
            (&["backlash="], None, "NAME=V1,V2"),
            (&["backlash=0.1,0.1"], None, "given twice"),
            (&["freq=1", "freq=2"], None, "freq is given twice"),
            (&["encoder-counts=1.5"], None, "\"1.5\""),
            (&["backlash=0.1"], Some("paper,foo"), "\"foo\""),
        ];
        for (params, comps, needle) in cases {
            let err = Grid::parse(&specs(params), comps).unwrap_err().to_string();
            assert!(err.contains(needle), "{params:?} {comps:?}: {err}");
        }
        let err = Grid::parse(&specs(&["nonsense=1"]), None).unwrap_err().to_string();
        assert!(err.contains(&Param::names()), "{err}");
        let err = Grid::parse(&specs(&["backlash=1"]), Some("foo")).unwrap_err().to_string();
        assert!(err.contains(Compensation::NAMES), "{err}");
    }

    #[test]
    fn a_cell_the_config_validation_rejects_is_named_before_anything_runs() {
        let grid = Grid::parse(&specs(&["backlash=0.1,-1"]), Some("paper")).unwrap();
        let err = grid.configs(&Config::default()).unwrap_err().to_string();
        assert!(err.contains("backlash=-1") && err.contains("backlash_rad"), "{err}");
        let grid = Grid::parse(&specs(&["rate=0"]), None).unwrap();
        assert!(grid.configs(&Config::default()).unwrap_err().to_string().contains("rate=\"0\""));
        let grid = Grid::parse(&specs(&["duration=0"]), None).unwrap();
        assert!(grid.configs(&Config::default()).unwrap_err().to_string().contains("forever"));
    }

    #[test]
    fn a_sweep_serialises_in_grid_order_with_its_params_in_axis_order() {
        let grid = Grid::parse(&specs(&["freq=0.5", "backlash=0.08"]), Some("none,paper")).unwrap();
        let m = |x: f64| Metrics {
            rms_error: x,
            max_error: 0.0,
            impacts: 0,
            mean_impact_velocity: 0.0,
            max_impact_velocity: 0.0,
            torque_variation: 0.0,
            window_start_s: 0.0,
            ticks_in_window: 0,
            backlash_estimate_rad: None,
            mean_traversal_s: None,
            max_traversal_s: None,
            deadline_misses: 0,
            basis: lashless::analysis::metrics::Basis::Truth,
        };
        let cells = grid
            .cells()
            .into_iter()
            .enumerate()
            .map(|(i, key)| Cell { key, metrics: m(i as f64) })
            .collect();
        let sweep = Sweep { grid, cells };
        let text = to_json(&sweep).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["params"], serde_json::json!(["freq", "backlash"]));
        assert_eq!(v["compensations"], serde_json::json!(["none", "paper"]));
        assert_eq!(v["cells"][1]["compensation"], "paper");
        assert_eq!(v["cells"][1]["metrics"]["rms_error"], 1.0);
        // Axis order, not alphabetical.
        assert!(text.find("\"freq\": 0.5").unwrap() < text.find("\"backlash\": 0.08").unwrap());
        let md = markdown(&sweep, "t", "n");
        assert!(md.contains("| freq (Hz) | backlash (rad) | `none` | `paper` |"), "{md}");
        assert!(md.contains("| 0.5 | 0.08 | 0.000e0 | 1.000e0 |"), "{md}");
        assert!(md.contains("| 0.5 | 0.08 | — | — |"), "{md}");
    }
}
