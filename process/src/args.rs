//! The processes' common command-line arguments (`--namespace`, `--config`, `--wait`,
//! `--spin-us`): the process edge of the core. The configuration (`config`) knows
//! nothing of command lines or transports; this module joins them.

use std::path::PathBuf;

use lashless::config::{Config, ConfigError, ScenarioOptions};
use lashless::io::ipc::WaitStrategy;
use lashless::io::topics::validate_namespace;

/// `--namespace` and `--config`, common to every process.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Loop namespace: services are `lashless/<NS>/<topic>`, files use the prefix `lashless_<NS>_`.
    #[arg(long, default_value = "default", value_name = "NS")]
    pub namespace: String,
    /// Run configuration (TOML, unknown keys rejected; see `lashctl scenario`). Flags override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// How the process waits for samples: `event` (sleep until notified), `spin` (busy-poll; one core per process) or `spin-then-block` (busy-poll up to --spin-us, then sleep).
    #[arg(long, value_enum, default_value_t = WaitMode::Event, value_name = "STRATEGY")]
    pub wait: WaitMode,
    /// Spin budget of `--wait spin-then-block`, µs.
    #[arg(long, default_value_t = 200.0, value_name = "US", allow_negative_numbers = true)]
    pub spin_us: f64,
}

impl CommonArgs {
    /// The wait strategy of the command line (exit 2 naming a bad --spin-us).
    pub fn wait_strategy(&self) -> Result<WaitStrategy, ConfigError> {
        if !(self.spin_us.is_finite() && (0.0..=1e6).contains(&self.spin_us)) {
            return Err(ConfigError::value(
                "--spin-us",
                self.spin_us,
                "must be between 0 and 1000000 µs",
            ));
        }
        let spin = std::time::Duration::from_secs_f64(self.spin_us * 1e-6);
        Ok(match self.wait {
            WaitMode::Event => WaitStrategy::Event,
            WaitMode::Spin => WaitStrategy::Spin,
            WaitMode::SpinThenBlock => WaitStrategy::SpinThenBlock(spin),
        })
    }

    /// The configuration file or the standard scenario, with the scenario options on top,
    /// validated (exit 2 naming a bad value).
    pub fn resolve(&self, scenario: &ScenarioOptions) -> Result<Config, ConfigError> {
        validate_namespace(&self.namespace)
            .map_err(|m| ConfigError::value("--namespace", &self.namespace, &m))?;
        lashless::config::resolve(
            self.config.as_deref(),
            scenario.scenario.as_deref(),
            &scenario.overrides,
        )
    }

    /// The configuration file, or the defaults (the nominal scenario), not yet validated.
    pub fn load(&self) -> Result<Config, ConfigError> {
        validate_namespace(&self.namespace)
            .map_err(|m| ConfigError::value("--namespace", &self.namespace, &m))?;
        match &self.config {
            Some(p) => Config::from_file(p),
            None => Ok(Config::default()),
        }
    }
}

/// `--wait`: how a process waits for samples (the [`WaitStrategy`] without its spin
/// budget, which is `--spin-us`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum WaitMode {
    /// Sleep until notified.
    Event,
    /// Busy-poll.
    Spin,
    /// Busy-poll up to `--spin-us`, then sleep.
    SpinThenBlock,
}

/// How a process set is paced: `--clock` of every process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ClockMode {
    /// The plant advances when the tick's command arrived: deterministic, as fast as
    /// the processes allow, bit for bit the in-process simulator.
    Lockstep,
    /// The plant ticks on the wall clock; peers wait for a restarted process.
    Realtime,
}

impl ClockMode {
    /// The command-line name.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockMode::Lockstep => "lockstep",
            ClockMode::Realtime => "realtime",
        }
    }
}
