//! The scenario a command runs or reads against: `--config`, `--scenario` and the
//! scenario options (declared once in `lashless::config::options`), resolved into a
//! validated configuration.

use std::path::PathBuf;

use clap::Args;
use lashless::config::{Config, resolve};
use lashless_process::runtime::RunError;

/// A standard scenario, a run configuration and the options on top (docs/architecture.md §5).
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    /// Run configuration (TOML; unknown keys are rejected). Replaces the nominal scenario's defaults (not combinable with `--scenario drive`); flags still override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The scenario and its options.
    #[command(flatten)]
    pub options: lashless::config::ScenarioOptions,
}

/// Resolves `--scenario`/`--config` and the overrides into a validated configuration.
pub fn config(a: &ScenarioArgs) -> Result<Config, RunError> {
    let o = &a.options;
    resolve(a.config.as_deref(), o.scenario.as_deref(), &o.overrides).map_err(RunError::from)
}

/// Deadline misses injected into an in-process run, with the plant's realtime semantics.
#[derive(Debug, Clone, Args)]
pub struct MissArgs {
    /// Replay the deadline misses of a run: its events.csv (rows of kind `deadline_miss`) or any CSV with a `tick` column.
    #[arg(long, value_name = "FILE", conflicts_with = "miss_rate")]
    pub misses: Option<PathBuf>,
    /// Miss this fraction of the ticks, in bursts (0 <= P < 1).
    #[arg(long, value_name = "P", allow_negative_numbers = true)]
    pub miss_rate: Option<f64>,
    /// Mean length of a burst of misses, ticks (>= 1; geometric).
    #[arg(long, value_name = "N", default_value_t = 1.0, allow_negative_numbers = true)]
    pub miss_burst: f64,
    /// Seed of the generated miss pattern.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
}
