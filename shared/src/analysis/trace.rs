//! Trace files: one CSV row per control tick (docs/architecture.md §6). The header starts with the
//! contract columns `tick,t,theta_r,theta_m,theta_l,omega_m,omega_l,shaft_torque,torque,mode`;
//! more follow, the last two the truth angles of a simulated run (`truth_theta_m`,
//! `truth_theta_l`: empty cells where the drive has no truth). Floats are written in Rust's shortest round-trip form, so a trace read
//! back gives the same bits and two traces can be compared as text. One reader,
//! [`parse_csv`] / [`read_csv`], takes columns by name for `lashctl plot` and `lashctl
//! metrics` alike.

use std::fmt::Write as _;

use crate::analysis::metrics::TickRecord;
use crate::wire::{ActuatorSample, CycleSample, NAME_LEN, SensorSample, decode_name, encode_name};

/// The CSV header.
pub const HEADER: &str = "tick,t,theta_r,theta_m,theta_l,omega_m,omega_l,shaft_torque,torque,mode,direction,theta_d,error,omega_m_hat,omega_l_hat,flags,contact_instance,backlash_instance,a_estimate,a_sigma,truth_theta_m,truth_theta_l";

/// One tick of a run: truth from the sensor, the supervisor's view, the applied torque.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
    /// Truth θm and θl, rad, where the sample carried them ([`crate::wire::FLAG_TRUTH`]):
    /// the angles the metrics judge by.
    pub truth: Option<[f64; 2]>,
}

/// The truth angles of a sensor sample, when it has them.
fn truth_of(s: &SensorSample) -> Option<[f64; 2]> {
    (s.flags & crate::wire::FLAG_TRUTH != 0).then_some([s.truth_theta_m, s.truth_theta_l])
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
            truth: truth_of(s),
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
            truth: truth_of(s),
            ..*previous
        }
    }

    /// The row as the metrics see it: on truth where the row has it, else on the
    /// encoder readings.
    pub fn record(&self) -> TickRecord {
        let [theta_m, theta_l] = self.truth.unwrap_or([self.theta_m, self.theta_l]);
        TickRecord {
            t: self.t,
            theta_r: self.theta_r,
            theta_m,
            theta_l,
            truth: self.truth.is_some(),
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
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},",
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
        // The truth cells, empty without truth.
        if let Some([m, l]) = self.truth {
            let _ = write!(out, "{m},{l}");
        } else {
            out.push(',');
        }
        out.push('\n');
    }
}

/// Why a trace could not be read; the message names the file, line and column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceError {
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

/// Reads the trace CSV at `path` (see [`parse_csv`]).
pub fn read_csv(path: &std::path::Path) -> Result<Vec<TraceRow>, TraceError> {
    let file = path.display().to_string();
    let text = crate::files::read_limited(path, crate::files::MAX_TRACE_BYTES)
        .map_err(|e| TraceError::Read { file: file.clone(), message: e.to_string() })?;
    parse_csv(&text, &file)
}

/// Parses trace text by column name; `file` names it in errors.
///
/// `lashctl sim --out`, launch.sh and `lashctl record` write [`HEADER`], but a trace edited
/// in a spreadsheet, cut with `cut`, or written by another tool may order or omit columns
/// differently. Required: `t`, `theta_r`, `theta_l`, `theta_m` (or `theta_d`), `torque`
/// and `mode`; every other column of [`HEADER`] is read when present (NaN, 0 or empty
/// otherwise). Every problem names the file, the line and the column.
pub fn parse_csv(text: &str, file: &str) -> Result<Vec<TraceRow>, TraceError> {
    let mut lines = text.lines().enumerate();
    let header = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() => continue,
            Some((_, l)) => break l.trim().trim_start_matches('\u{feff}'),
            None => return Err(TraceError::Empty { file: file.into() }),
        }
    };
    let columns = Columns::of(header, file)?;
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let row = columns.row(line, i + 1, rows.len() as u64, file)?;
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(TraceError::NoRows { file: file.into() });
    }
    Ok(rows)
}

/// Where each column of a trace is (`None`: the trace does not have it).
struct Columns {
    t: usize,
    theta_r: usize,
    theta_l: usize,
    /// θm, or θd = θm − θl when only that was kept.
    theta_m: Option<usize>,
    theta_d: Option<usize>,
    torque: usize,
    mode: usize,
    shaft_torque: Option<usize>,
    direction: Option<usize>,
    tick: Option<usize>,
    contact_instance: Option<usize>,
    backlash_instance: Option<usize>,
    a_estimate: Option<usize>,
    a_sigma: Option<usize>,
    omega_m: Option<usize>,
    omega_l: Option<usize>,
    omega_m_hat: Option<usize>,
    omega_l_hat: Option<usize>,
    flags: Option<usize>,
    truth_theta_m: Option<usize>,
    truth_theta_l: Option<usize>,
}

impl Columns {
    /// The columns of `header`; the required ones must be there.
    fn of(header: &str, file: &str) -> Result<Columns, TraceError> {
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let col = |n: &str| names.iter().position(|c| *c == n);
        let need = |column: &'static str| {
            col(column).ok_or_else(|| TraceError::MissingColumn {
                file: file.into(),
                column,
                header: header.into(),
            })
        };
        let (t, theta_r, theta_l) = (need("t")?, need("theta_r")?, need("theta_l")?);
        let (theta_m, theta_d) = (col("theta_m"), col("theta_d"));
        if theta_m.is_none() && theta_d.is_none() {
            need("theta_m")?;
        }
        Ok(Columns {
            t,
            theta_r,
            theta_l,
            theta_m,
            theta_d,
            torque: need("torque")?,
            mode: need("mode")?,
            shaft_torque: col("shaft_torque"),
            direction: col("direction"),
            tick: col("tick"),
            contact_instance: col("contact_instance"),
            backlash_instance: col("backlash_instance"),
            a_estimate: col("a_estimate"),
            a_sigma: col("a_sigma"),
            omega_m: col("omega_m"),
            omega_l: col("omega_l"),
            omega_m_hat: col("omega_m_hat"),
            omega_l_hat: col("omega_l_hat"),
            flags: col("flags"),
            truth_theta_m: col("truth_theta_m"),
            truth_theta_l: col("truth_theta_l"),
        })
    }

    /// The row of `line` (line number `line_no`; `index` rows before it, its tick when
    /// the trace has no tick column).
    fn row(
        &self,
        line: &str,
        line_no: usize,
        index: u64,
        file: &str,
    ) -> Result<TraceRow, TraceError> {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let cell_err =
            |column: &'static str, idx: usize, expected: &'static str| TraceError::Cell {
                file: file.into(),
                line: line_no,
                column,
                cell: cells.get(idx).copied().unwrap_or("").into(),
                expected,
            };
        // A number; NaN is "not available" (an optional column of a hardware trace), an
        // infinity is nothing a trace can hold.
        let num = |idx: usize, column: &'static str| -> Result<f64, TraceError> {
            match cells.get(idx).and_then(|c| c.parse::<f64>().ok()) {
                Some(v) if v.is_infinite() => Err(cell_err(column, idx, "a finite number")),
                Some(v) => Ok(v),
                None => Err(cell_err(column, idx, "a number")),
            }
        };
        // What every metric and plot is computed from: always measured, so finite.
        let measured = |idx: usize, column: &'static str| -> Result<f64, TraceError> {
            num(idx, column).and_then(|v| {
                if v.is_nan() { Err(cell_err(column, idx, "a finite number")) } else { Ok(v) }
            })
        };
        let opt =
            |idx: Option<usize>, column: &'static str| idx.map(|j| num(j, column)).transpose();
        let theta_l = measured(self.theta_l, "theta_l")?;
        let theta_m = match (self.theta_m, self.theta_d) {
            (Some(j), _) => measured(j, "theta_m")?,
            (None, Some(j)) => measured(j, "theta_d")? + theta_l,
            (None, None) => f64::NAN,
        };
        let mode = num(self.mode, "mode")?;
        if !(mode.fract() == 0.0 && (0.0..=2.0).contains(&mode)) {
            return Err(cell_err("mode", self.mode, "a mode code 0, 1 or 2"));
        }
        let tick = match opt(self.tick, "tick")? {
            Some(v) if v.fract() == 0.0 && (0.0..=2f64.powi(53)).contains(&v) => v as u64,
            Some(_) => return Err(cell_err("tick", self.tick.unwrap_or(0), "a whole tick number")),
            None => index,
        };
        let direction = opt(self.direction, "direction")?.unwrap_or(0.0);
        // Both truth cells or neither: a row of a hardware trace leaves them empty.
        let blank = |c: Option<usize>| c.and_then(|j| cells.get(j)).is_none_or(|v| v.is_empty());
        let truth = if blank(self.truth_theta_m) && blank(self.truth_theta_l) {
            None
        } else {
            Some([
                opt(self.truth_theta_m, "truth_theta_m")?.unwrap_or(f64::NAN),
                opt(self.truth_theta_l, "truth_theta_l")?.unwrap_or(f64::NAN),
            ])
        };
        let name =
            |c: Option<usize>| encode_name(c.and_then(|j| cells.get(j)).copied().unwrap_or(""));
        Ok(TraceRow {
            tick,
            t: measured(self.t, "t")?,
            theta_r: measured(self.theta_r, "theta_r")?,
            theta_m,
            theta_l,
            omega_m: opt(self.omega_m, "omega_m")?.unwrap_or(f64::NAN),
            omega_l: opt(self.omega_l, "omega_l")?.unwrap_or(f64::NAN),
            // A trace without Ts (a hardware recording) simply has no Ts line.
            shaft_torque: opt(self.shaft_torque, "shaft_torque")?.unwrap_or(f64::NAN),
            torque: measured(self.torque, "torque")?,
            mode: mode as u8,
            direction: if direction.is_nan() { 0 } else { direction.clamp(-1.0, 1.0) as i8 },
            omega_m_hat: opt(self.omega_m_hat, "omega_m_hat")?.unwrap_or(f64::NAN),
            omega_l_hat: opt(self.omega_l_hat, "omega_l_hat")?.unwrap_or(f64::NAN),
            flags: match opt(self.flags, "flags")? {
                Some(v) if v.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&v) => v as u32,
                Some(_) => return Err(cell_err("flags", self.flags.unwrap_or(0), "flag bits")),
                None => 0,
            },
            contact_instance: name(self.contact_instance),
            backlash_instance: name(self.backlash_instance),
            a_estimate: opt(self.a_estimate, "a_estimate")?.unwrap_or(f64::NAN),
            a_sigma: opt(self.a_sigma, "a_sigma")?.unwrap_or(f64::NAN),
            truth,
        })
    }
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
            truth: Some([-0.3333333333333333, 2e-300]),
        };
        let hardware = TraceRow { tick: 4, truth: None, ..row };
        let back = parse_csv(&to_csv(&[row, hardware]), "t.csv").unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!(back[0].theta_m.to_bits(), row.theta_m.to_bits());
        assert_eq!(back, [row, hardware]);
    }

    #[test]
    fn the_metrics_read_truth_where_a_row_has_it_and_the_encoders_where_not() {
        let read = TraceRow { theta_m: 0.2, theta_l: 0.1, ..TraceRow::default() };
        let r = read.record();
        assert!(!r.truth);
        assert_eq!([r.theta_m, r.theta_l], [0.2, 0.1]);
        let r = TraceRow { truth: Some([0.25, 0.05]), ..read }.record();
        assert!(r.truth);
        assert_eq!([r.theta_m, r.theta_l], [0.25, 0.05]);
    }

    #[test]
    fn a_row_with_one_truth_cell_blank_is_rejected() {
        let row = TraceRow { truth: Some([1.0, 2.0]), ..TraceRow::default() };
        let text = to_csv(&[row]).replace(",1,2\n", ",1,\n");
        let err = parse_csv(&text, "t.csv").unwrap_err().to_string();
        assert!(err.contains("truth_theta_l"), "{err}");
    }

    #[test]
    fn a_fractional_tick_or_an_unknown_mode_is_rejected() {
        let short = &HEADER[..HEADER.find(",direction").unwrap()];
        let text = format!("{short}\n0.5,0,0,0,0,0,0,0,0,0\n");
        assert!(parse_csv(&text, "t.csv").unwrap_err().to_string().contains("tick"));
        let text = format!("{short}\n0,0,0,0,0,0,0,0,0,7\n");
        assert!(parse_csv(&text, "t.csv").unwrap_err().to_string().contains("mode"));
    }

    #[test]
    fn a_non_numeric_cell_names_line_column_and_text() {
        let text =
            format!("{}\n0,0,x,0,0,0,0,0,0,0\n", &HEADER[..HEADER.find(",direction").unwrap()]);
        let err = parse_csv(&text, "t.csv").unwrap_err().to_string();
        assert!(
            err.contains("line 2") && err.contains("theta_r") && err.contains("\"x\""),
            "{err}"
        );
    }

    mod by_name {
        use super::super::*;
        use crate::wire::encode_name;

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
                truth: None,
            }
        }

        #[test]
        fn a_standard_trace_reads_back_what_the_plot_draws() {
            let rows = parse_csv(&to_csv(&[row(0), row(1)]), "x.csv").unwrap();
            assert_eq!(rows.len(), 2);
            let r = &rows[1];
            assert_eq!((r.tick, r.t, r.theta_r, r.theta_m, r.theta_l), (1, 1e-3, 0.5, 0.25, 0.2));
            assert_eq!((r.shaft_torque, r.torque, r.mode, r.direction), (3.0, -4.0, 1, -1));
        }

        #[test]
        fn columns_are_found_by_name_in_any_order_and_theta_d_stands_in_for_theta_m() {
            let text = "mode,torque,theta_d,theta_l,theta_r,t\n2,1.5,0.05,0.25,0.3,0.01\n";
            let rows = parse_csv(text, "cut.csv").unwrap();
            assert!((rows[0].theta_m - 0.3).abs() < 1e-15);
            assert_eq!((rows[0].mode, rows[0].tick, rows[0].t), (2, 0, 0.01));
            assert!(rows[0].shaft_torque.is_nan(), "no Ts column: no Ts line");
        }

        #[test]
        fn a_missing_column_names_the_file_and_the_column() {
            let e = parse_csv("tick,t,theta_r,theta_m,theta_l,mode\n0,0,0,0,0,0\n", "run.csv")
                .unwrap_err()
                .to_string();
            assert!(e.contains("run.csv") && e.contains("`torque`"), "{e}");
            let e = parse_csv("t,theta_r,theta_l,torque,mode\n", "a.csv").unwrap_err().to_string();
            assert!(e.contains("`theta_m`"), "{e}");
            assert!(parse_csv("", "e.csv").unwrap_err().to_string().contains("e.csv is empty"));
            let e = parse_csv(&format!("{HEADER}\n"), "h.csv").unwrap_err().to_string();
            assert!(e.contains("no data rows"), "{e}");
        }

        #[test]
        fn a_bad_cell_names_file_line_column_and_text() {
            let mut text = to_csv(&[row(0), row(1)]);
            text = text.replacen("-4", "oops", 1);
            let e = parse_csv(&text, "r.csv").unwrap_err().to_string();
            assert!(
                e.contains("r.csv line 2") && e.contains("`torque`") && e.contains("\"oops\""),
                "{e}"
            );
            let e = parse_csv("t,theta_r,theta_m,theta_l,torque,mode\n0,0,0,0,0,7\n", "m.csv")
                .unwrap_err()
                .to_string();
            assert!(e.contains("`mode`") && e.contains("mode code"), "{e}");
            let e = parse_csv("t,theta_r,theta_m,theta_l,torque,mode\n0,0,0\n", "s.csv")
                .unwrap_err()
                .to_string();
            assert!(e.contains("s.csv line 2") && e.contains("`theta_l`"), "{e}");
        }
    }
}
