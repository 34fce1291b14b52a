//! Trace files: one CSV row per control tick (docs/architecture.md §6). The header starts with the
//! contract columns `tick,t,theta_r,theta_m,theta_l,omega_m,omega_l,shaft_torque,torque,mode`;
//! more follow. Floats are written in Rust's shortest round-trip form, so a trace read
//! back gives the same bits and two traces can be compared as text.

use std::fmt::Write as _;

use crate::metrics::TickRecord;
use crate::wire::{ActuatorSample, CycleSample, NAME_LEN, SensorSample, decode_name, encode_name};

/// The CSV header.
pub const HEADER: &str = "tick,t,theta_r,theta_m,theta_l,omega_m,omega_l,shaft_torque,torque,mode,direction,theta_d,error,omega_m_hat,omega_l_hat,flags,contact_instance,backlash_instance,a_estimate,a_sigma";

/// One tick of a run: truth from the sensor, the supervisor's view, the applied torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// Tick k.
    pub tick: u64,
    /// t_k, s.
    pub t: f64,
    /// θr, rad.
    pub theta_r: f64,
    /// Encoder θm, rad.
    pub theta_m: f64,
    /// Encoder θl, rad.
    pub theta_l: f64,
    /// Truth ωm, rad/s.
    pub omega_m: f64,
    /// Truth ωl, rad/s.
    pub omega_l: f64,
    /// Truth Ts, N·m.
    pub shaft_torque: f64,
    /// Tm applied over [t_k, t_{k+1}), N·m.
    pub torque: f64,
    /// Mode code (0 contact, 1 accelerate, 2 decelerate).
    pub mode: u8,
    /// Direction through the gap (−1, 0, +1).
    pub direction: i8,
    /// Estimated ω̂m, rad/s.
    pub omega_m_hat: f64,
    /// Estimated ω̂l, rad/s.
    pub omega_l_hat: f64,
    /// Actuator flags.
    pub flags: u32,
    /// Instance in charge of the contact slot.
    pub contact_instance: [u8; NAME_LEN],
    /// Instance in charge of the backlash slot.
    pub backlash_instance: [u8; NAME_LEN],
    /// The supervisor's gap estimate â, rad.
    pub a_estimate: f64,
    /// σ of â, rad.
    pub a_sigma: f64,
}

impl TraceRow {
    /// Joins the three samples of one tick.
    pub fn from_parts(s: &SensorSample, c: &CycleSample, a: &ActuatorSample) -> Self {
        Self {
            tick: s.tick,
            t: s.t,
            theta_r: c.theta_r,
            theta_m: s.theta_m,
            theta_l: s.theta_l,
            omega_m: s.truth_omega_m,
            omega_l: s.truth_omega_l,
            shaft_torque: s.truth_shaft_torque,
            torque: a.torque,
            mode: a.mode,
            direction: a.direction,
            omega_m_hat: c.omega_m_hat,
            omega_l_hat: c.omega_l_hat,
            flags: a.flags,
            contact_instance: a.contact_instance,
            backlash_instance: a.backlash_instance,
            a_estimate: c.a_estimate,
            a_sigma: c.a_sigma,
        }
    }

    /// The row of a tick the loop never saw (a deadline-miss burst): the plant's sample
    /// and the torque it applied, θr as the reference published it, the loop's state as
    /// it last was; flagged [`crate::wire::FLAG_MISSED`].
    pub fn missed(s: &SensorSample, theta_r: f64, previous: &TraceRow, torque: f64) -> Self {
        Self {
            tick: s.tick,
            t: s.t,
            theta_r,
            theta_m: s.theta_m,
            theta_l: s.theta_l,
            omega_m: s.truth_omega_m,
            omega_l: s.truth_omega_l,
            shaft_torque: s.truth_shaft_torque,
            torque,
            flags: crate::wire::FLAG_MISSED,
            ..*previous
        }
    }

    /// The row as the metrics see it.
    pub fn record(&self) -> TickRecord {
        TickRecord {
            t: self.t,
            theta_r: self.theta_r,
            theta_m: self.theta_m,
            theta_l: self.theta_l,
            omega_m: self.omega_m,
            omega_l: self.omega_l,
            torque: self.torque,
            backlash_estimate: self.a_estimate,
            mode: self.mode,
            missed: self.flags & crate::wire::FLAG_MISSED != 0,
        }
    }

    /// Appends the row as one CSV line (with newline) to `out`.
    pub fn write_csv(&self, out: &mut String) {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            self.tick,
            self.t,
            self.theta_r,
            self.theta_m,
            self.theta_l,
            self.omega_m,
            self.omega_l,
            self.shaft_torque,
            self.torque,
            self.mode,
            self.direction,
            self.theta_m - self.theta_l,
            self.theta_r - self.theta_l,
            self.omega_m_hat,
            self.omega_l_hat,
            self.flags,
            decode_name(&self.contact_instance).replace(',', ";"),
            decode_name(&self.backlash_instance).replace(',', ";"),
            self.a_estimate,
            self.a_sigma
        );
    }
}

/// A trace that cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceError {
    /// The header does not start with the contract columns.
    #[error("trace header {0:?} does not start with `tick,t,theta_r,...`")]
    Header(String),
    /// A cell is not a number (or not a whole number in range, for integer columns).
    #[error("trace line {line}: cell {cell:?} in column {column} is not a valid number")]
    Cell {
        /// 1-based line number.
        line: usize,
        /// Column name.
        column: &'static str,
        /// The cell text.
        cell: String,
    },
}

/// The whole trace as CSV text with header.
pub fn to_csv(rows: &[TraceRow]) -> String {
    let mut out = String::with_capacity(64 + rows.len() * 200);
    out.push_str(HEADER);
    out.push('\n');
    for r in rows {
        r.write_csv(&mut out);
    }
    out
}

/// Reads a trace written by [`to_csv`] (or anything with the contract columns first).
pub fn parse_csv(text: &str) -> Result<Vec<TraceRow>, TraceError> {
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("").trim();
    let contract = "tick,t,theta_r,theta_m,theta_l,omega_m,omega_l,shaft_torque,torque,mode";
    if !header.starts_with(contract) {
        return Err(TraceError::Header(header.into()));
    }
    let names: Vec<&str> = header.split(',').collect();
    let col = |n: &str| names.iter().position(|c| *c == n);
    let (dir_col, wm_col, wl_col, flags_col) =
        (col("direction"), col("omega_m_hat"), col("omega_l_hat"), col("flags"));
    let (est_col, sigma_col) = (col("a_estimate"), col("a_sigma"));
    const COLS: [&str; 10] = [
        "tick",
        "t",
        "theta_r",
        "theta_m",
        "theta_l",
        "omega_m",
        "omega_l",
        "shaft_torque",
        "torque",
        "mode",
    ];
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let line_no = i + 2;
        if line.trim().is_empty() {
            continue;
        }
        let cells: Vec<&str> = line.trim().split(',').collect();
        let num = |idx: usize, column: &'static str| -> Result<f64, TraceError> {
            let cell = cells.get(idx).copied().unwrap_or("");
            cell.trim().parse::<f64>().map_err(|_| TraceError::Cell {
                line: line_no,
                column,
                cell: cell.into(),
            })
        };
        let mut v = [0.0; 10];
        for (j, name) in COLS.iter().enumerate() {
            v[j] = num(j, name)?;
        }
        let opt = |c: Option<usize>, name: &'static str| c.map(|j| num(j, name)).transpose();
        // Integer columns must hold whole numbers in range.
        let int = |v: f64,
                   idx: usize,
                   column: &'static str,
                   lo: f64,
                   hi: f64|
         -> Result<f64, TraceError> {
            if v.fract() == 0.0 && (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                let cell = cells.get(idx).copied().unwrap_or("").to_string();
                Err(TraceError::Cell { line: line_no, column, cell })
            }
        };
        int(v[0], 0, "tick", 0.0, 2f64.powi(53))?;
        int(v[9], 9, "mode", 0.0, 2.0)?;
        rows.push(TraceRow {
            tick: v[0] as u64,
            t: v[1],
            theta_r: v[2],
            theta_m: v[3],
            theta_l: v[4],
            omega_m: v[5],
            omega_l: v[6],
            shaft_torque: v[7],
            torque: v[8],
            mode: v[9] as u8,
            direction: opt(dir_col, "direction")?.unwrap_or(0.0).clamp(-1.0, 1.0) as i8,
            omega_m_hat: opt(wm_col, "omega_m_hat")?.unwrap_or(0.0),
            omega_l_hat: opt(wl_col, "omega_l_hat")?.unwrap_or(0.0),
            flags: opt(flags_col, "flags")?.unwrap_or(0.0).clamp(0.0, u32::MAX as f64) as u32,
            contact_instance: encode_name(
                col("contact_instance").and_then(|j| cells.get(j)).copied().unwrap_or(""),
            ),
            backlash_instance: encode_name(
                col("backlash_instance").and_then(|j| cells.get(j)).copied().unwrap_or(""),
            ),
            a_estimate: opt(est_col, "a_estimate")?.unwrap_or(0.0),
            a_sigma: opt(sigma_col, "a_sigma")?.unwrap_or(0.0),
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trace_round_trips_through_csv_bit_for_bit() {
        let row = TraceRow {
            tick: 3,
            t: 0.003,
            theta_r: 0.1 + 0.2,
            theta_m: -1.0 / 3.0,
            theta_l: 1e-300,
            omega_m: -0.0,
            omega_l: 12345.678901234567,
            shaft_torque: 0.0,
            torque: -99.99999999999999,
            mode: 2,
            direction: -1,
            omega_m_hat: 1.5,
            omega_l_hat: -2.5,
            flags: 4,
            contact_instance: encode_name("contact-a"),
            backlash_instance: encode_name("backlash-b"),
            a_estimate: 0.0999,
            a_sigma: 1e-5,
        };
        let back = parse_csv(&to_csv(&[row])).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].theta_m.to_bits(), row.theta_m.to_bits());
        assert_eq!(back[0], row);
    }

    #[test]
    fn a_fractional_tick_or_an_unknown_mode_is_rejected() {
        let text = format!("{HEADER}\n0.5,0,0,0,0,0,0,0,0,0\n");
        assert!(parse_csv(&text).unwrap_err().to_string().contains("tick"));
        let text = format!("{HEADER}\n0,0,0,0,0,0,0,0,0,7\n");
        assert!(parse_csv(&text).unwrap_err().to_string().contains("mode"));
    }

    #[test]
    fn a_non_numeric_cell_names_line_column_and_text() {
        let text = format!("{HEADER}\n0,0,x,0,0,0,0,0,0,0\n");
        let err = parse_csv(&text).unwrap_err().to_string();
        assert!(
            err.contains("line 2") && err.contains("theta_r") && err.contains("\"x\""),
            "{err}"
        );
    }
}
