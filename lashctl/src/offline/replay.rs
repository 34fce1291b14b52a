//! `lashctl replay-plant`: the plant driven open loop by a torque table.

use std::path::Path;

use lashless::config::Config;
use lashless::model::plant::Plant;
use lashless::model::reference::{CsvError, read_csv_columns};
use lashless_process::runtime::RunError;

use crate::common::output::{read, write};

/// `lashctl replay-plant`: the plant driven open loop by a torque table.
pub fn run(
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
