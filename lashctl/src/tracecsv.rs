//! Reads a trace or a recording for `lashctl plot`, by column name.
//!
//! `lashctl sim --out`, `launch.sh` and `lashctl record` all write the trace header of
//! docs/architecture.md §6, but a trace edited in a spreadsheet, cut with `cut`, or written by another
//! tool may order or omit columns differently. So this reader looks columns up by header
//! name and needs only what the standard plot draws: `t`, `theta_r`, `theta_l`, `theta_m`
//! (or `theta_d`), `torque` and `mode`. `shaft_torque` and `direction` are drawn when
//! present. Every problem names the file, the line and the column.

use std::path::Path;

use lashless::trace::TraceRow;
use lashless::wire::encode_name;

/// Why a trace could not be read; the message names the file, line and column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceCsvError {
    /// The file could not be read.
    #[error("cannot read {file}: {message}")]
    Read {
        /// The file.
        file: String,
        /// The I/O error.
        message: String,
    },
    /// The file has no header line.
    #[error("{file} is empty: expected a trace header such as `tick,t,theta_r,...`")]
    Empty {
        /// The file.
        file: String,
    },
    /// A column the plot needs is not in the header.
    #[error(
        "{file}: the header has no column `{column}`, which the plot needs (header: {header:?})"
    )]
    MissingColumn {
        /// The file.
        file: String,
        /// The column.
        column: &'static str,
        /// The header as found.
        header: String,
    },
    /// A cell is missing, not a number, or (for `mode`) not a mode code.
    #[error("{file} line {line}: cell {cell:?} in column `{column}` is not {expected}")]
    Cell {
        /// The file.
        file: String,
        /// 1-based line.
        line: usize,
        /// The column.
        column: &'static str,
        /// The cell text (empty when the row is too short).
        cell: String,
        /// What was expected.
        expected: &'static str,
    },
    /// A header without data rows.
    #[error("{file} has a header but no data rows")]
    NoRows {
        /// The file.
        file: String,
    },
}

/// Reads `path` into trace rows for plotting.
pub fn read(path: &Path) -> Result<Vec<TraceRow>, TraceCsvError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| TraceCsvError::Read { file: file.clone(), message: e.to_string() })?;
    parse(&text, &file)
}

/// Parses trace text; `file` names it in errors.
pub fn parse(text: &str, file: &str) -> Result<Vec<TraceRow>, TraceCsvError> {
    let mut lines = text.lines().enumerate();
    let header = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) => break l.trim().trim_start_matches('\u{feff}'),
            None => return Err(TraceCsvError::Empty { file: file.into() }),
        }
    };
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |n: &str| names.iter().position(|c| *c == n);
    let need = |column: &'static str| {
        col(column).ok_or_else(|| TraceCsvError::MissingColumn {
            file: file.into(),
            column,
            header: header.into(),
        })
    };
    let c_t = need("t")?;
    let c_r = need("theta_r")?;
    let c_l = need("theta_l")?;
    // θm, or θd = θm − θl when only that was kept.
    let (c_m, c_d) = (col("theta_m"), col("theta_d"));
    if c_m.is_none() && c_d.is_none() {
        need("theta_m")?;
    }
    let c_torque = need("torque")?;
    let c_mode = need("mode")?;
    let (c_ts, c_dir, c_tick) = (col("shaft_torque"), col("direction"), col("tick"));
    let (c_ci, c_bi) = (col("contact_instance"), col("backlash_instance"));
    let (c_est, c_sigma) = (col("a_estimate"), col("a_sigma"));

    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let line_no = i + 1;
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let cell_err =
            |column: &'static str, idx: usize, expected: &'static str| TraceCsvError::Cell {
                file: file.into(),
                line: line_no,
                column,
                cell: cells.get(idx).copied().unwrap_or("").into(),
                expected,
            };
        let num = |idx: usize, column: &'static str| -> Result<f64, TraceCsvError> {
            cells
                .get(idx)
                .and_then(|c| c.parse::<f64>().ok())
                .ok_or_else(|| cell_err(column, idx, "a number"))
        };
        let opt =
            |idx: Option<usize>, column: &'static str| idx.map(|j| num(j, column)).transpose();
        let theta_l = num(c_l, "theta_l")?;
        let theta_m = match (c_m, c_d) {
            (Some(j), _) => num(j, "theta_m")?,
            (None, Some(j)) => num(j, "theta_d")? + theta_l,
            (None, None) => f64::NAN,
        };
        let mode = num(c_mode, "mode")?;
        if !(mode.fract() == 0.0 && (0.0..=2.0).contains(&mode)) {
            return Err(cell_err("mode", c_mode, "a mode code 0, 1 or 2"));
        }
        let tick = match opt(c_tick, "tick")? {
            Some(v) if v.fract() == 0.0 && (0.0..=2f64.powi(53)).contains(&v) => v as u64,
            Some(_) => return Err(cell_err("tick", c_tick.unwrap_or(0), "a whole tick number")),
            None => rows.len() as u64,
        };
        let direction = opt(c_dir, "direction")?.unwrap_or(0.0);
        let name =
            |c: Option<usize>| encode_name(c.and_then(|j| cells.get(j)).copied().unwrap_or(""));
        rows.push(TraceRow {
            tick,
            t: num(c_t, "t")?,
            theta_r: num(c_r, "theta_r")?,
            theta_m,
            theta_l,
            omega_m: f64::NAN,
            omega_l: f64::NAN,
            // A trace without Ts (a hardware recording) simply has no Ts line.
            shaft_torque: opt(c_ts, "shaft_torque")?.unwrap_or(f64::NAN),
            torque: num(c_torque, "torque")?,
            mode: mode as u8,
            direction: if direction.is_nan() { 0 } else { direction.clamp(-1.0, 1.0) as i8 },
            omega_m_hat: f64::NAN,
            omega_l_hat: f64::NAN,
            flags: 0,
            contact_instance: name(c_ci),
            backlash_instance: name(c_bi),
            a_estimate: opt(c_est, "a_estimate")?.unwrap_or(f64::NAN),
            a_sigma: opt(c_sigma, "a_sigma")?.unwrap_or(f64::NAN),
        });
    }
    if rows.is_empty() {
        return Err(TraceCsvError::NoRows { file: file.into() });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use lashless::trace::{HEADER, to_csv};

    fn row(tick: u64) -> TraceRow {
        TraceRow {
            tick,
            t: tick as f64 * 1e-3,
            theta_r: 0.5,
            theta_m: 0.25,
            theta_l: 0.2,
            omega_m: 1.0,
            omega_l: 2.0,
            shaft_torque: 3.0,
            torque: -4.0,
            mode: 1,
            direction: -1,
            omega_m_hat: 0.0,
            omega_l_hat: 0.0,
            flags: 0,
            contact_instance: encode_name("contact-a"),
            backlash_instance: encode_name("backlash-a"),
            a_estimate: 0.1,
            a_sigma: 1e-4,
        }
    }

    #[test]
    fn a_standard_trace_reads_back_what_the_plot_draws() {
        let rows = parse(&to_csv(&[row(0), row(1)]), "x.csv").unwrap();
        assert_eq!(rows.len(), 2);
        let r = &rows[1];
        assert_eq!((r.tick, r.t, r.theta_r, r.theta_m, r.theta_l), (1, 1e-3, 0.5, 0.25, 0.2));
        assert_eq!((r.shaft_torque, r.torque, r.mode, r.direction), (3.0, -4.0, 1, -1));
    }

    #[test]
    fn columns_are_found_by_name_in_any_order_and_theta_d_stands_in_for_theta_m() {
        let text = "mode,torque,theta_d,theta_l,theta_r,t\n2,1.5,0.05,0.25,0.3,0.01\n";
        let rows = parse(text, "cut.csv").unwrap();
        assert!((rows[0].theta_m - 0.3).abs() < 1e-15);
        assert_eq!((rows[0].mode, rows[0].tick, rows[0].t), (2, 0, 0.01));
        assert!(rows[0].shaft_torque.is_nan(), "no Ts column: no Ts line");
    }

    #[test]
    fn a_missing_column_names_the_file_and_the_column() {
        let e = parse("tick,t,theta_r,theta_m,theta_l,mode\n0,0,0,0,0,0\n", "run.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("run.csv") && e.contains("`torque`"), "{e}");
        let e = parse("t,theta_r,theta_l,torque,mode\n", "a.csv").unwrap_err().to_string();
        assert!(e.contains("`theta_m`"), "{e}");
        assert!(parse("", "e.csv").unwrap_err().to_string().contains("e.csv is empty"));
        let e = parse(&format!("{HEADER}\n"), "h.csv").unwrap_err().to_string();
        assert!(e.contains("no data rows"), "{e}");
    }

    #[test]
    fn a_bad_cell_names_file_line_column_and_text() {
        let mut text = to_csv(&[row(0), row(1)]);
        text = text.replacen("-4", "oops", 1);
        let e = parse(&text, "r.csv").unwrap_err().to_string();
        assert!(
            e.contains("r.csv line 2") && e.contains("`torque`") && e.contains("\"oops\""),
            "{e}"
        );
        let e = parse("t,theta_r,theta_m,theta_l,torque,mode\n0,0,0,0,0,7\n", "m.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("`mode`") && e.contains("mode code"), "{e}");
        let e = parse("t,theta_r,theta_m,theta_l,torque,mode\n0,0,0\n", "s.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.csv line 2") && e.contains("`theta_l`"), "{e}");
    }
}
