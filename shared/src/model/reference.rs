//! Reference signals θr(t) with their first two time derivatives.
//!
//! `reference-proc` publishes θr, θ̇r and θ̈r keyed to plant ticks (docs/architecture.md §2); the
//! in-process simulator calls the very same [`Signal::at`]. Everything here is pure: no
//! clock, no I/O. A CSV table is parsed from the *contents* of a file
//! ([`parse_table_csv`]); reading the file is the caller's job.
//!
//! Conventions shared by every signal:
//! - angles in rad, times in s, frequencies in Hz;
//! - a negative time is treated as t = 0 (the reference is "not started yet"), so a
//!   caller that starts a little early never sees an extrapolated value;
//! - a signal that passes [`Signal::validate`] never yields a non-finite value from
//!   [`Signal::at`], for any `t_s`.

use std::f64::consts::TAU;

/// A reference signal θr(t).
///
/// Amplitudes may be negative: the signal is then mirrored about its offset (a negative
/// step steps down, a negative sine starts by going negative). This keeps "amplitude"
/// a plain scale factor, which is what scripted sweeps want.
#[derive(Debug, Clone, PartialEq)]
pub enum Signal {
    /// θ = offset + A·sin(2πft + φ).
    Sine {
        /// A, rad.
        amplitude_rad: f64,
        /// f, Hz, > 0.
        frequency_hz: f64,
        /// φ, rad.
        phase_rad: f64,
        /// Constant added to the signal, rad.
        offset_rad: f64,
    },
    /// θ = offset for t < start, offset + A from `start_s` on (derivatives 0).
    ///
    /// The derivatives are reported as 0 everywhere, including at the jump: the step has
    /// no finite derivative there, and feed-forward terms must not see an impulse.
    Step {
        /// A, rad: the size of the jump.
        amplitude_rad: f64,
        /// Time of the jump, s, ≥ 0.
        start_s: f64,
        /// Value before the jump, rad.
        offset_rad: f64,
    },
    /// Square wave: offset + A for the first half of each period, offset − A for the
    /// second half (derivatives 0).
    Square {
        /// A, rad: half the peak-to-peak swing.
        amplitude_rad: f64,
        /// f, Hz, > 0.
        frequency_hz: f64,
        /// Centre line, rad.
        offset_rad: f64,
    },
    /// Triangle wave shaped like a sine: it starts at the offset rising, peaks at
    /// offset + A a quarter period in, reaches offset − A at three quarters.
    /// θ̇ is piecewise constant (±4Af), θ̈ is 0.
    Triangle {
        /// A, rad: peak deviation from the offset.
        amplitude_rad: f64,
        /// f, Hz, > 0.
        frequency_hz: f64,
        /// Centre line, rad.
        offset_rad: f64,
    },
    /// Linear chirp: θ = offset + A·sin φ(t) with φ = 2π(f0·t + (f1 − f0)·t²/(2T)) for
    /// t ≤ T; after the sweep the frequency stays at f1 with continuous phase.
    Chirp {
        /// A, rad.
        amplitude_rad: f64,
        /// f0, Hz, > 0: instantaneous frequency at t = 0.
        start_hz: f64,
        /// f1, Hz, > 0: instantaneous frequency at t = T and after. May be below f0
        /// (a downward sweep).
        end_hz: f64,
        /// T, s, > 0: duration of the sweep.
        sweep_s: f64,
        /// Centre line, rad.
        offset_rad: f64,
    },
    /// A sampled trajectory, linearly interpolated (see [`Table`]).
    Table(Table),
}

/// A sampled trajectory θ(t) with strictly increasing, not necessarily uniform, times.
///
/// Between rows the value is interpolated linearly and θ̇ is the slope of that segment;
/// θ̈ is 0. Before the first row the first value is held, after the last row the last
/// value is held, both with θ̇ = 0, so a table that ends early parks the load instead of
/// extrapolating it away.
///
/// A `Table` can only be built through [`Table::new`] or [`parse_table_csv`], which
/// check it, so every `Table` in existence is valid.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    t: Vec<f64>,
    theta: Vec<f64>,
}

/// One sample of the reference: θr and its first two time derivatives.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RefPoint {
    /// θr, rad.
    pub theta: f64,
    /// θ̇r, rad/s.
    pub d_theta: f64,
    /// θ̈r, rad/s².
    pub dd_theta: f64,
}

/// Why a signal, a table or a CSV file was rejected. Every variant names the offending
/// field or cell and its value so the operator can fix the input without guessing.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignalError {
    /// A parameter is NaN or infinite.
    #[error("{field} must be finite, got {value}")]
    NotFinite {
        /// Parameter name, e.g. `frequency_hz`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A parameter that must be strictly positive (a frequency, a sweep time) is not.
    #[error("{field} must be > 0, got {value}")]
    NotPositive {
        /// Parameter name.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A parameter that must be ≥ 0 (a start time) is negative.
    #[error("{field} must be >= 0, got {value}")]
    Negative {
        /// Parameter name.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The parameters are finite but the signal's peak value or derivative overflows
    /// f64 (e.g. a huge amplitude at a high frequency), so `at` could return infinity.
    #[error(
        "peak {quantity} of the signal overflows f64; reduce the amplitude, offset or frequency"
    )]
    PeakOverflow {
        /// `theta`, `d_theta` or `dd_theta`.
        quantity: &'static str,
    },
    /// [`Table::new`] was given columns of different lengths.
    #[error("table columns differ in length: {t_len} times, {theta_len} values")]
    TableLengthMismatch {
        /// Number of times.
        t_len: usize,
        /// Number of values.
        theta_len: usize,
    },
    /// A table needs at least two rows to define a segment.
    #[error("table needs at least 2 rows, got {rows}")]
    TableTooShort {
        /// Number of rows given.
        rows: usize,
    },
    /// A table cell is NaN or infinite.
    #[error("table row {row}: {column} = {value} is not finite")]
    TableNotFinite {
        /// 0-based row index.
        row: usize,
        /// `t` or `theta`.
        column: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// Table times are not strictly increasing.
    #[error("table row {row}: t = {value} is not greater than the previous t = {previous}")]
    TableNotIncreasing {
        /// 0-based row index of the offending row.
        row: usize,
        /// t of the row before.
        previous: f64,
        /// t of this row.
        value: f64,
    },
    /// The segment ending at this row is so steep that its slope overflows f64.
    #[error("table row {row}: the slope from the previous row overflows f64")]
    TableSlopeOverflow {
        /// 0-based row index of the segment's end.
        row: usize,
    },
    /// The CSV text is not a `t,theta` table of finite numbers.
    #[error(transparent)]
    Csv(#[from] CsvError),
    /// A time is not greater than the time on the previous data line.
    #[error(
        "line {line}: cell \"{cell}\" in column t is not greater than the previous t {previous}"
    )]
    CsvNotIncreasing {
        /// 1-based line number, counting the header.
        line: usize,
        /// The cell text (trimmed).
        cell: String,
        /// The previous row's t.
        previous: f64,
    },
    /// The segment ending on this line is so steep that its slope overflows f64.
    #[error("line {line}: the slope from the previous row overflows f64")]
    CsvSlopeOverflow {
        /// 1-based line number, counting the header.
        line: usize,
    },
    /// Fewer than two data rows follow the header.
    #[error("line {line}: file ends after {rows} data row(s), at least 2 are needed")]
    CsvTooFewRows {
        /// 1-based number of the last line of the file.
        line: usize,
        /// Number of data rows found.
        rows: usize,
    },
}

impl Signal {
    /// Checks that the signal is well defined: every parameter finite, frequencies and
    /// the sweep time > 0, a step's start ≥ 0, and the peak |θ|, |θ̇|, |θ̈| representable.
    ///
    /// Call it once when the signal is configured; afterwards [`Signal::at`] is
    /// guaranteed to return finite values, which is what lets the real-time path skip
    /// checks.
    pub fn validate(&self) -> Result<(), SignalError> {
        match *self {
            Signal::Sine { amplitude_rad, frequency_hz, phase_rad, offset_rad } => {
                finite("amplitude_rad", amplitude_rad)?;
                positive("frequency_hz", frequency_hz)?;
                finite("phase_rad", phase_rad)?;
                finite("offset_rad", offset_rad)?;
                let w = TAU * frequency_hz;
                peaks(
                    offset_rad.abs() + amplitude_rad.abs(),
                    amplitude_rad.abs() * w,
                    amplitude_rad.abs() * w * w,
                )
            }
            Signal::Step { amplitude_rad, start_s, offset_rad } => {
                finite("amplitude_rad", amplitude_rad)?;
                finite("start_s", start_s)?;
                if start_s < 0.0 {
                    return Err(SignalError::Negative { field: "start_s", value: start_s });
                }
                finite("offset_rad", offset_rad)?;
                peaks(offset_rad.abs() + amplitude_rad.abs(), 0.0, 0.0)
            }
            Signal::Square { amplitude_rad, frequency_hz, offset_rad } => {
                finite("amplitude_rad", amplitude_rad)?;
                positive("frequency_hz", frequency_hz)?;
                finite("offset_rad", offset_rad)?;
                peaks(offset_rad.abs() + amplitude_rad.abs(), 0.0, 0.0)
            }
            Signal::Triangle { amplitude_rad, frequency_hz, offset_rad } => {
                finite("amplitude_rad", amplitude_rad)?;
                positive("frequency_hz", frequency_hz)?;
                finite("offset_rad", offset_rad)?;
                peaks(
                    offset_rad.abs() + amplitude_rad.abs(),
                    4.0 * amplitude_rad.abs() * frequency_hz,
                    0.0,
                )
            }
            Signal::Chirp { amplitude_rad, start_hz, end_hz, sweep_s, offset_rad } => {
                finite("amplitude_rad", amplitude_rad)?;
                positive("start_hz", start_hz)?;
                positive("end_hz", end_hz)?;
                positive("sweep_s", sweep_s)?;
                finite("offset_rad", offset_rad)?;
                let a = amplitude_rad.abs();
                let w_max = TAU * start_hz.max(end_hz);
                let sweep_rate = TAU * (end_hz - start_hz).abs() / sweep_s;
                peaks(offset_rad.abs() + a, a * w_max, a * (w_max * w_max + sweep_rate))
            }
            // A Table is checked when it is built and cannot be changed afterwards.
            Signal::Table(_) => Ok(()),
        }
    }

    /// θr, θ̇r and θ̈r at time `t_s` (s).
    ///
    /// Real-time path: called once per control tick; it does not allocate, block or log.
    /// A negative or NaN `t_s` gives the t = 0 value. The signal should have passed
    /// [`Signal::validate`]; for an unvalidated signal the result may be non-finite.
    ///
    /// Periodic signals reduce the elapsed cycles to a fraction of a period before
    /// multiplying by 2π, so the phase keeps full precision over long runs; when f·t is
    /// so large that even the cycle count overflows (t = +∞), the phase-zero value is
    /// returned rather than NaN.
    pub fn at(&self, t_s: f64) -> RefPoint {
        // `!(t >= 0)` also catches NaN.
        let t = if t_s >= 0.0 { t_s } else { 0.0 };
        match *self {
            Signal::Sine { amplitude_rad: a, frequency_hz: f, phase_rad, offset_rad } => {
                let w = TAU * f;
                let phase = TAU * cycle_fraction(f * t) + phase_rad;
                let (s, c) = phase.sin_cos();
                RefPoint { theta: offset_rad + a * s, d_theta: a * w * c, dd_theta: -a * w * w * s }
            }
            Signal::Step { amplitude_rad, start_s, offset_rad } => RefPoint {
                theta: if t >= start_s { offset_rad + amplitude_rad } else { offset_rad },
                d_theta: 0.0,
                dd_theta: 0.0,
            },
            Signal::Square { amplitude_rad, frequency_hz, offset_rad } => {
                let x = cycle_fraction(frequency_hz * t);
                let level = if x < 0.5 { 1.0 } else { -1.0 };
                RefPoint { theta: offset_rad + amplitude_rad * level, d_theta: 0.0, dd_theta: 0.0 }
            }
            Signal::Triangle { amplitude_rad: a, frequency_hz: f, offset_rad } => {
                let x = cycle_fraction(f * t);
                // tri(x): 0 → 1 over the first quarter, 1 → −1 over the middle half,
                // −1 → 0 over the last quarter; slope ±4 per period.
                let (tri, slope) = if x < 0.25 {
                    (4.0 * x, 4.0)
                } else if x < 0.75 {
                    (2.0 - 4.0 * x, -4.0)
                } else {
                    (4.0 * x - 4.0, 4.0)
                };
                RefPoint { theta: offset_rad + a * tri, d_theta: a * f * slope, dd_theta: 0.0 }
            }
            Signal::Chirp {
                amplitude_rad: a,
                start_hz: f0,
                end_hz: f1,
                sweep_s: sweep,
                offset_rad,
            } => {
                // Phase in cycles, its rate (Hz) and its acceleration (Hz/s).
                let (cycles, freq, freq_rate) = if t <= sweep {
                    let rate = (f1 - f0) / sweep;
                    (f0 * t + 0.5 * rate * t * t, f0 + rate * t, rate)
                } else {
                    // Cycles completed during the sweep: the mean frequency times T.
                    // Reduce it separately so a long hold at f1 keeps its precision.
                    let swept = cycle_fraction(0.5 * (f0 + f1) * sweep);
                    (swept + cycle_fraction(f1 * (t - sweep)), f1, 0.0)
                };
                let phase = TAU * cycle_fraction(cycles);
                let w = TAU * freq;
                let w_rate = TAU * freq_rate;
                let (s, c) = phase.sin_cos();
                RefPoint {
                    theta: offset_rad + a * s,
                    d_theta: a * w * c,
                    dd_theta: a * (w_rate * c - w * w * s),
                }
            }
            Signal::Table(ref table) => table.at(t),
        }
    }

    /// The signal's fundamental frequency in Hz for periodic signals (sine, square,
    /// triangle), `None` for the others (step, chirp, table).
    ///
    /// This is what `MetricsSpec::reference_frequency_hz` (metrics module) wants: the
    /// steady-state window of the metrics depends on the reference period.
    pub fn fundamental_frequency_hz(&self) -> Option<f64> {
        match *self {
            Signal::Sine { frequency_hz, .. }
            | Signal::Square { frequency_hz, .. }
            | Signal::Triangle { frequency_hz, .. } => Some(frequency_hz),
            Signal::Step { .. } | Signal::Chirp { .. } | Signal::Table(_) => None,
        }
    }
}

impl Table {
    /// Builds a table from its time column (s) and value column (rad).
    ///
    /// Requires equal lengths, at least 2 rows, finite cells, strictly increasing
    /// times, and segment slopes that fit in f64. Errors name the 0-based row.
    pub fn new(t: Vec<f64>, theta: Vec<f64>) -> Result<Table, SignalError> {
        if t.len() != theta.len() {
            return Err(SignalError::TableLengthMismatch {
                t_len: t.len(),
                theta_len: theta.len(),
            });
        }
        if t.len() < 2 {
            return Err(SignalError::TableTooShort { rows: t.len() });
        }
        if let Some((row, fault)) = first_fault(&t, &theta) {
            return Err(match fault {
                RowFault::NotFinite(column) => SignalError::TableNotFinite {
                    row,
                    column: column.name(),
                    value: match column {
                        Column::T => t[row],
                        Column::Theta => theta[row],
                    },
                },
                RowFault::NotIncreasing => {
                    SignalError::TableNotIncreasing { row, previous: t[row - 1], value: t[row] }
                }
                RowFault::SlopeOverflow => SignalError::TableSlopeOverflow { row },
            });
        }
        Ok(Table { t, theta })
    }

    /// The time column, s, strictly increasing.
    pub fn times(&self) -> &[f64] {
        &self.t
    }

    /// The value column, rad.
    pub fn values(&self) -> &[f64] {
        &self.theta
    }

    /// Number of rows (always ≥ 2).
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Always `false`: a table has at least two rows. Present for API symmetry with
    /// [`Table::len`].
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Time of the last row, s: from then on the last value is held.
    pub fn end_s(&self) -> f64 {
        self.t[self.t.len() - 1]
    }

    /// Interpolated sample at `t` (s). Real-time path: a binary search, no allocation.
    fn at(&self, t: f64) -> RefPoint {
        let last = self.t.len() - 1;
        // `Signal::at` has already mapped NaN to 0, so `t` is ordered.
        if t <= self.t[0] {
            // Before (or at) the first row.
            let slope = if t == self.t[0] { self.slope(0) } else { 0.0 };
            return RefPoint { theta: self.theta[0], d_theta: slope, dd_theta: 0.0 };
        }
        if t >= self.t[last] {
            return RefPoint { theta: self.theta[last], d_theta: 0.0, dd_theta: 0.0 };
        }
        // Index of the segment start: the last row with t_i <= t. The segment that
        // starts at a knot owns it, so θ̇ is right-continuous.
        let i = self.t.partition_point(|&ti| ti <= t) - 1;
        let slope = self.slope(i);
        RefPoint { theta: self.theta[i] + slope * (t - self.t[i]), d_theta: slope, dd_theta: 0.0 }
    }

    fn slope(&self, i: usize) -> f64 {
        (self.theta[i + 1] - self.theta[i]) / (self.t[i + 1] - self.t[i])
    }
}

/// Why a two-column `t,<value>` CSV table was rejected (the reference table, the torque
/// table of `lashctl replay-plant`). Every variant names the 1-based line (the header is
/// line 1) and, where there is one, the cell.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CsvError {
    /// The text has no header line.
    #[error("line 1: file is empty, expected the header \"t,{value}\"")]
    Empty {
        /// The value column's name.
        value: &'static str,
    },
    /// The first non-blank line is not `t,<value>`.
    #[error("line {line}: header must be \"t,{value}\", found \"{found}\"")]
    Header {
        /// 1-based line number.
        line: usize,
        /// The value column's name.
        value: &'static str,
        /// The header line as found (trimmed).
        found: String,
    },
    /// A data line does not have exactly two cells.
    #[error("line {line}: expected 2 cells (t,{value}), found {found}")]
    CellCount {
        /// 1-based line number, counting the header.
        line: usize,
        /// The value column's name.
        value: &'static str,
        /// Number of comma-separated cells on the line.
        found: usize,
    },
    /// A cell does not parse as a number.
    #[error("line {line}: cell \"{cell}\" in column {column} is not a number")]
    NotANumber {
        /// 1-based line number, counting the header.
        line: usize,
        /// `t` or the value column.
        column: &'static str,
        /// The cell text (trimmed).
        cell: String,
    },
    /// A cell parses as NaN or infinity.
    #[error("line {line}: cell \"{cell}\" in column {column} is not finite")]
    NotFinite {
        /// 1-based line number, counting the header.
        line: usize,
        /// `t` or the value column.
        column: &'static str,
        /// The cell text (trimmed).
        cell: String,
    },
}

/// One data row of a `t,<value>` CSV table.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvRow {
    /// 1-based line number, counting the header.
    pub line: usize,
    /// The time cell as written (trimmed), for messages.
    pub t_cell: String,
    /// t, s.
    pub t: f64,
    /// The value.
    pub value: f64,
}

/// The data rows of a two-column CSV table with the header `t,<value>` (cells may carry
/// surrounding whitespace), every cell a finite number. CRLF line ends, a leading UTF-8
/// byte-order mark and blank lines are accepted. The one reader of this format: the
/// callers check what their table needs beyond it (increasing times, a uniform period).
pub fn read_csv_columns(text: &str, value: &'static str) -> Result<Vec<CsvRow>, CsvError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    // `lines()` strips "\n" and "\r\n"; blank lines are skipped but still counted.
    let mut lines =
        text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())).filter(|(_, l)| !l.is_empty());
    let (header_line, header) = lines.next().ok_or(CsvError::Empty { value })?;
    let mut names = header.split(',').map(str::trim);
    if !(names.next() == Some("t") && names.next() == Some(value) && names.next().is_none()) {
        return Err(CsvError::Header { line: header_line, value, found: header.to_owned() });
    }
    let cell = |line: usize, column: &'static str, cell: &str| -> Result<f64, CsvError> {
        let x: f64 = cell.parse().map_err(|_| CsvError::NotANumber {
            line,
            column,
            cell: cell.to_owned(),
        })?;
        if x.is_finite() {
            Ok(x)
        } else {
            Err(CsvError::NotFinite { line, column, cell: cell.to_owned() })
        }
    };
    let mut rows = Vec::new();
    for (line, content) in lines {
        let cells: Vec<&str> = content.split(',').map(str::trim).collect();
        if cells.len() != 2 {
            return Err(CsvError::CellCount { line, value, found: cells.len() });
        }
        let t = cell(line, "t", cells[0])?;
        let v = cell(line, value, cells[1])?;
        rows.push(CsvRow { line, t_cell: cells[0].to_owned(), t, value: v });
    }
    Ok(rows)
}

/// Parses a reference table from the text of a CSV file.
///
/// Format: the header `t,theta` (cells may carry surrounding whitespace), then one
/// `t,theta` row per line, t in s strictly increasing, theta in rad, at least two rows.
/// CRLF line ends, a leading UTF-8 byte-order mark and blank lines are accepted. Errors
/// name the 1-based line number (the header is line 1) and the offending cell.
pub fn parse_table_csv(text: &str) -> Result<Table, SignalError> {
    let rows = read_csv_columns(text, "theta")?;
    let mut t = Vec::with_capacity(rows.len());
    let mut theta = Vec::with_capacity(rows.len());
    for row in &rows {
        // Both cells are finite here, so `<=` is the exact negation of "increasing".
        if let Some(&previous) = t.last()
            && row.t <= previous
        {
            return Err(SignalError::CsvNotIncreasing {
                line: row.line,
                cell: row.t_cell.clone(),
                previous,
            });
        }
        t.push(row.t);
        theta.push(row.value);
    }
    if t.len() < 2 {
        return Err(SignalError::CsvTooFewRows {
            line: text.lines().count().max(1),
            rows: t.len(),
        });
    }
    // Finiteness and ordering were checked row by row above; what is left is the
    // slope check, shared with `Table::new`.
    if let Some((row, _)) = first_fault(&t, &theta) {
        return Err(SignalError::CsvSlopeOverflow { line: rows[row].line });
    }
    Ok(Table { t, theta })
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Column {
    T,
    Theta,
}

impl Column {
    fn name(self) -> &'static str {
        match self {
            Column::T => "t",
            Column::Theta => "theta",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum RowFault {
    NotFinite(Column),
    NotIncreasing,
    SlopeOverflow,
}

/// The first row that breaks a table rule, so `Table::new` and the CSV parser enforce
/// the same rules and differ only in how they name the place.
fn first_fault(t: &[f64], theta: &[f64]) -> Option<(usize, RowFault)> {
    for i in 0..t.len() {
        if !t[i].is_finite() {
            return Some((i, RowFault::NotFinite(Column::T)));
        }
        if !theta[i].is_finite() {
            return Some((i, RowFault::NotFinite(Column::Theta)));
        }
        if i > 0 {
            // Both times are finite (checked above), so `<=` is safe against NaN.
            if t[i] <= t[i - 1] {
                return Some((i, RowFault::NotIncreasing));
            }
            let slope = (theta[i] - theta[i - 1]) / (t[i] - t[i - 1]);
            if !slope.is_finite() {
                return Some((i, RowFault::SlopeOverflow));
            }
        }
    }
    None
}

/// Fractional part of a cycle count in [0, 1); 0 when the count is not finite.
fn cycle_fraction(cycles: f64) -> f64 {
    let x = cycles - cycles.floor();
    // `floor` can round x up to exactly 1.0 for tiny negative inputs; fold it back.
    if x.is_finite() && x < 1.0 { x } else { 0.0 }
}

fn finite(field: &'static str, value: f64) -> Result<(), SignalError> {
    if value.is_finite() { Ok(()) } else { Err(SignalError::NotFinite { field, value }) }
}

fn positive(field: &'static str, value: f64) -> Result<(), SignalError> {
    finite(field, value)?;
    if value > 0.0 { Ok(()) } else { Err(SignalError::NotPositive { field, value }) }
}

/// Rejects a signal whose bound on |θ|, |θ̇| or |θ̈| overflows.
fn peaks(theta: f64, d_theta: f64, dd_theta: f64) -> Result<(), SignalError> {
    for (quantity, bound) in [("theta", theta), ("d_theta", d_theta), ("dd_theta", dd_theta)] {
        if !bound.is_finite() {
            return Err(SignalError::PeakOverflow { quantity });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    const H: f64 = 1e-5;

    fn sine() -> Signal {
        Signal::Sine { amplitude_rad: 1.3, frequency_hz: 0.7, phase_rad: 0.4, offset_rad: -0.2 }
    }

    fn chirp() -> Signal {
        Signal::Chirp {
            amplitude_rad: 0.8,
            start_hz: 0.5,
            end_hz: 4.0,
            sweep_s: 3.0,
            offset_rad: 0.1,
        }
    }

    /// Checks θ̇ and θ̈ against central differences of θ and θ̇ at `t`. The tolerance
    /// scales with the signal's own derivative sizes, since FD error is O(h²·θ''').
    fn assert_derivatives_match_differences(s: &Signal, t: f64, tol: f64) {
        let p = s.at(t);
        let fd_d = (s.at(t + H).theta - s.at(t - H).theta) / (2.0 * H);
        let fd_dd = (s.at(t + H).d_theta - s.at(t - H).d_theta) / (2.0 * H);
        assert!(
            (p.d_theta - fd_d).abs() <= tol * (1.0 + p.d_theta.abs()),
            "d_theta at t={t}: {} vs finite difference {fd_d}",
            p.d_theta
        );
        assert!(
            (p.dd_theta - fd_dd).abs() <= tol * (1.0 + p.dd_theta.abs()),
            "dd_theta at t={t}: {} vs finite difference {fd_dd}",
            p.dd_theta
        );
    }

    #[test]
    fn sine_derivatives_match_finite_differences() {
        for i in 0..50 {
            assert_derivatives_match_differences(&sine(), 0.013 + 0.37 * f64::from(i), 1e-6);
        }
    }

    #[test]
    fn chirp_derivatives_match_finite_differences_during_and_after_the_sweep() {
        // Skip a small neighbourhood of T = 3 s, where θ̈ jumps by A·2π(f1−f0)/T·cos φ.
        for i in 0..80 {
            let t = 0.011 + 0.071 * f64::from(i);
            if (t - 3.0).abs() > 1e-3 {
                assert_derivatives_match_differences(&chirp(), t, 1e-5);
            }
        }
    }

    #[test]
    fn triangle_derivatives_match_finite_differences_away_from_corners() {
        let s = Signal::Triangle { amplitude_rad: 2.0, frequency_hz: 1.5, offset_rad: 0.3 };
        for i in 0..60 {
            let t = 0.003 + 0.0517 * f64::from(i);
            let x = (1.5 * t).fract();
            let near_corner = [0.25, 0.75].iter().any(|c| (x - c).abs() < 1e-3);
            if !near_corner {
                assert_derivatives_match_differences(&s, t, 1e-6);
            }
        }
    }

    #[test]
    fn table_derivative_is_the_slope_of_the_segment() {
        let table = Table::new(vec![0.0, 1.0, 1.5, 4.0], vec![0.0, 2.0, 1.0, 1.0]).unwrap();
        let s = Signal::Table(table);
        for t in [0.2, 0.9, 1.2, 1.4, 2.0, 3.9] {
            assert_derivatives_match_differences(&s, t, 1e-6);
        }
        assert_relative_eq!(s.at(0.5).d_theta, 2.0);
        assert_relative_eq!(s.at(1.25).d_theta, -2.0);
        assert_relative_eq!(s.at(1.25).theta, 1.5);
    }

    #[test]
    fn sine_has_the_configured_amplitude_offset_and_period() {
        let s = sine();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..100_000 {
            let t = f64::from(k) * 1e-4 * (1.0 / 0.7);
            let th = s.at(t).theta;
            lo = lo.min(th);
            hi = hi.max(th);
            // One period later the signal repeats.
            assert_relative_eq!(s.at(t + 1.0 / 0.7).theta, th, epsilon = 1e-9);
        }
        assert_relative_eq!(hi, -0.2 + 1.3, epsilon = 1e-6);
        assert_relative_eq!(lo, -0.2 - 1.3, epsilon = 1e-6);
        assert_relative_eq!(s.at(0.0).theta, -0.2 + 1.3 * 0.4f64.sin(), epsilon = 1e-12);
    }

    /// Instantaneous frequency of offset + A·sin φ from one sample: θ̇ = A·φ'·cos φ and
    /// θ − offset = A·sin φ give φ' = |θ̇| / sqrt(A² − (θ − offset)²).
    fn instantaneous_hz(s: &Signal, t: f64, amplitude: f64, offset: f64) -> f64 {
        let p = s.at(t);
        let y = p.theta - offset;
        p.d_theta.abs() / (amplitude * amplitude - y * y).sqrt() / TAU
    }

    #[test]
    fn chirp_starts_at_start_hz_and_ends_at_end_hz() {
        // T = 3.1 s keeps every probe away from a crest of sin φ, where the estimator
        // divides by ≈ 0.
        let s = Signal::Chirp {
            amplitude_rad: 0.8,
            start_hz: 0.5,
            end_hz: 4.0,
            sweep_s: 3.1,
            offset_rad: 0.1,
        };
        assert_relative_eq!(instantaneous_hz(&s, 0.0, 0.8, 0.1), 0.5, epsilon = 1e-12);
        // Mid-sweep the linear law gives f0 + (f1 − f0)·t/T.
        assert_relative_eq!(instantaneous_hz(&s, 1.55, 0.8, 0.1), 2.25, epsilon = 1e-9);
        assert_relative_eq!(instantaneous_hz(&s, 3.1, 0.8, 0.1), 4.0, epsilon = 1e-9);
        assert_relative_eq!(instantaneous_hz(&s, 7.25, 0.8, 0.1), 4.0, epsilon = 1e-9);
    }

    #[test]
    fn chirp_holds_end_hz_after_the_sweep_with_continuous_phase() {
        let s = chirp();
        // Continuous at T: the jump over 2 µs is what the slope predicts.
        let before = s.at(3.0 - 1e-6);
        let after = s.at(3.0 + 1e-6);
        assert_relative_eq!(after.theta - before.theta, 2e-6 * s.at(3.0).d_theta, epsilon = 1e-9);
        // After T, the signal is a plain sine at f1: it repeats every 1/f1.
        for i in 0..20 {
            let t = 3.1 + 0.13 * f64::from(i);
            assert_relative_eq!(s.at(t).theta, s.at(t + 0.25).theta, epsilon = 1e-9);
        }
    }

    #[test]
    fn step_switches_from_offset_to_offset_plus_amplitude_at_start() {
        let s = Signal::Step { amplitude_rad: -0.5, start_s: 2.0, offset_rad: 1.0 };
        assert_eq!(s.at(1.999).theta, 1.0);
        assert_eq!(s.at(2.0).theta, 0.5);
        assert_eq!(s.at(100.0), RefPoint { theta: 0.5, d_theta: 0.0, dd_theta: 0.0 });
    }

    #[test]
    fn square_is_high_for_the_first_half_period_then_low() {
        let s = Signal::Square { amplitude_rad: 1.0, frequency_hz: 2.0, offset_rad: 0.5 };
        assert_eq!(s.at(0.0).theta, 1.5);
        assert_eq!(s.at(0.2499).theta, 1.5);
        assert_eq!(s.at(0.25).theta, -0.5);
        assert_eq!(s.at(0.4999).theta, -0.5);
        assert_eq!(s.at(0.5).theta, 1.5);
        assert_eq!(s.at(0.3).d_theta, 0.0);
    }

    #[test]
    fn triangle_rises_from_offset_and_peaks_at_a_quarter_period() {
        let s = Signal::Triangle { amplitude_rad: 2.0, frequency_hz: 0.5, offset_rad: 1.0 };
        assert_eq!(s.at(0.0).theta, 1.0);
        assert!(s.at(0.0).d_theta > 0.0);
        assert_relative_eq!(s.at(0.5).theta, 3.0);
        assert_relative_eq!(s.at(1.0).theta, 1.0);
        assert_relative_eq!(s.at(1.5).theta, -1.0);
        assert_relative_eq!(s.at(2.0).theta, 1.0);
        // Slope ±4·A·f.
        assert_relative_eq!(s.at(0.2).d_theta, 4.0);
        assert_relative_eq!(s.at(1.0).d_theta, -4.0);
        assert_eq!(s.at(1.0).dd_theta, 0.0);
    }

    #[test]
    fn negative_and_nan_times_give_the_value_at_zero() {
        let signals = [
            sine(),
            chirp(),
            Signal::Step { amplitude_rad: 1.0, start_s: 0.0, offset_rad: 0.0 },
            Signal::Table(Table::new(vec![-1.0, 1.0], vec![0.0, 2.0]).unwrap()),
        ];
        for s in &signals {
            assert_eq!(s.at(-3.0), s.at(0.0));
            assert_eq!(s.at(f64::NAN), s.at(0.0));
        }
        // The table starts before 0, so t = 0 is interpolated, not the first row.
        assert_relative_eq!(signals[3].at(-5.0).theta, 1.0);
    }

    #[test]
    fn table_holds_its_first_and_last_values_outside_its_time_span() {
        let s = Signal::Table(Table::new(vec![1.0, 2.0, 3.0], vec![5.0, 6.0, 4.0]).unwrap());
        assert_eq!(s.at(0.5), RefPoint { theta: 5.0, d_theta: 0.0, dd_theta: 0.0 });
        assert_eq!(s.at(3.0), RefPoint { theta: 4.0, d_theta: 0.0, dd_theta: 0.0 });
        assert_eq!(s.at(1e9).theta, 4.0);
        assert_relative_eq!(s.at(2.0).theta, 6.0);
        assert_relative_eq!(s.at(2.0).d_theta, -2.0);
        assert_relative_eq!(s.at(1.0).d_theta, 1.0);
    }

    #[test]
    fn validate_names_the_offending_field() {
        let bad = Signal::Sine {
            amplitude_rad: 1.0,
            frequency_hz: -2.0,
            phase_rad: 0.0,
            offset_rad: 0.0,
        };
        assert_eq!(
            bad.validate(),
            Err(SignalError::NotPositive { field: "frequency_hz", value: -2.0 })
        );
        assert_eq!(bad.validate().unwrap_err().to_string(), "frequency_hz must be > 0, got -2");
        let nan = Signal::Square { amplitude_rad: f64::NAN, frequency_hz: 1.0, offset_rad: 0.0 };
        assert!(matches!(
            nan.validate(),
            Err(SignalError::NotFinite { field: "amplitude_rad", .. })
        ));
        let no_sweep = Signal::Chirp {
            amplitude_rad: 1.0,
            start_hz: 1.0,
            end_hz: 2.0,
            sweep_s: 0.0,
            offset_rad: 0.0,
        };
        assert_eq!(
            no_sweep.validate(),
            Err(SignalError::NotPositive { field: "sweep_s", value: 0.0 })
        );
        let early = Signal::Step { amplitude_rad: 1.0, start_s: -1.0, offset_rad: 0.0 };
        assert_eq!(early.validate(), Err(SignalError::Negative { field: "start_s", value: -1.0 }));
    }

    #[test]
    fn validate_rejects_a_sine_whose_acceleration_overflows() {
        let s = Signal::Sine {
            amplitude_rad: 1e300,
            frequency_hz: 1e10,
            phase_rad: 0.0,
            offset_rad: 0.0,
        };
        assert_eq!(s.validate(), Err(SignalError::PeakOverflow { quantity: "d_theta" }));
    }

    #[test]
    fn validate_accepts_negative_amplitudes() {
        let s = Signal::Step { amplitude_rad: -1.0, start_s: 0.5, offset_rad: 0.0 };
        assert_eq!(s.validate(), Ok(()));
        assert_eq!(s.at(1.0).theta, -1.0);
    }

    #[test]
    fn fundamental_frequency_is_reported_only_for_periodic_signals() {
        assert_eq!(sine().fundamental_frequency_hz(), Some(0.7));
        assert_eq!(chirp().fundamental_frequency_hz(), None);
    }

    #[test]
    fn csv_table_parses_with_whitespace_crlf_bom_and_blank_lines() {
        let text = "\u{feff} t , theta \r\n0,0\r\n\r\n 0.5 , 1.0\r\n2,-1e-1\r\n";
        let table = parse_table_csv(text).unwrap();
        assert_eq!(table.times(), &[0.0, 0.5, 2.0]);
        assert_eq!(table.values(), &[0.0, 1.0, -0.1]);
        assert_eq!(table.len(), 3);
        assert_eq!(table.end_s(), 2.0);
    }

    #[test]
    fn csv_non_numeric_cell_names_line_column_and_text() {
        let text = "t,theta\n0,0\n0.1,0\n0.2,0\n0.3,0\n0.4,0\n0.5,abc\n";
        let err = parse_table_csv(text).unwrap_err();
        assert_eq!(err.to_string(), "line 7: cell \"abc\" in column theta is not a number");
    }

    #[test]
    fn csv_wrong_header_is_rejected_with_what_was_found() {
        let err = parse_table_csv("time,theta\n0,0\n1,1\n").unwrap_err();
        assert_eq!(err.to_string(), "line 1: header must be \"t,theta\", found \"time,theta\"");
        // A header with an extra column is not "exactly t,theta".
        assert!(matches!(
            parse_table_csv("t,theta,x\n0,0\n1,1\n"),
            Err(SignalError::Csv(CsvError::Header { line: 1, .. }))
        ));
        assert_eq!(parse_table_csv(""), Err(SignalError::Csv(CsvError::Empty { value: "theta" })));
    }

    #[test]
    fn csv_non_increasing_time_names_the_line_and_cell() {
        let err = parse_table_csv("t,theta\n0,0\n0.5,1\n0.5,2\n").unwrap_err();
        assert_eq!(
            err.to_string(),
            "line 4: cell \"0.5\" in column t is not greater than the previous t 0.5"
        );
    }

    #[test]
    fn csv_nan_cell_is_rejected_as_not_finite() {
        let err = parse_table_csv("t,theta\n0,0\n1,NaN\n").unwrap_err();
        assert_eq!(err.to_string(), "line 3: cell \"NaN\" in column theta is not finite");
        assert!(matches!(
            parse_table_csv("t,theta\ninf,0\n1,1\n"),
            Err(SignalError::Csv(CsvError::NotFinite { line: 2, column: "t", .. }))
        ));
    }

    #[test]
    fn csv_with_fewer_than_two_rows_is_rejected() {
        let err = parse_table_csv("t,theta\n0,0\n").unwrap_err();
        assert_eq!(err.to_string(), "line 2: file ends after 1 data row(s), at least 2 are needed");
        assert_eq!(
            parse_table_csv("t,theta"),
            Err(SignalError::CsvTooFewRows { line: 1, rows: 0 })
        );
    }

    #[test]
    fn csv_row_with_wrong_cell_count_is_rejected() {
        assert_eq!(
            parse_table_csv("t,theta\n0,0\n1\n"),
            Err(SignalError::Csv(CsvError::CellCount { line: 3, value: "theta", found: 1 }))
        );
        assert_eq!(
            parse_table_csv("t,theta\n0,0,0\n1,1\n"),
            Err(SignalError::Csv(CsvError::CellCount { line: 2, value: "theta", found: 3 }))
        );
    }

    #[test]
    fn csv_slope_overflow_names_the_line() {
        assert_eq!(
            parse_table_csv("t,theta\n0,-1e308\n1e-300,1e308\n"),
            Err(SignalError::CsvSlopeOverflow { line: 3 })
        );
    }

    #[test]
    fn table_new_checks_the_same_rules_as_the_csv_parser() {
        assert_eq!(
            Table::new(vec![0.0, 1.0], vec![0.0]),
            Err(SignalError::TableLengthMismatch { t_len: 2, theta_len: 1 })
        );
        assert_eq!(Table::new(vec![0.0], vec![0.0]), Err(SignalError::TableTooShort { rows: 1 }));
        assert_eq!(
            Table::new(vec![0.0, 2.0, 1.0], vec![0.0, 0.0, 0.0]),
            Err(SignalError::TableNotIncreasing { row: 2, previous: 2.0, value: 1.0 })
        );
        assert!(matches!(
            Table::new(vec![0.0, 1.0], vec![0.0, f64::INFINITY]),
            Err(SignalError::TableNotFinite { row: 1, column: "theta", .. })
        ));
    }

    #[test]
    fn at_is_finite_even_at_infinite_time() {
        for s in [sine(), chirp()] {
            let p = s.at(f64::INFINITY);
            assert!(p.theta.is_finite() && p.d_theta.is_finite() && p.dd_theta.is_finite());
        }
    }

    fn any_signal() -> impl Strategy<Value = Signal> {
        let amp = -1e3..1e3f64;
        let off = -1e3..1e3f64;
        let freq = 1e-3..1e3f64;
        prop_oneof![
            (amp.clone(), freq.clone(), -10.0..10.0f64, off.clone()).prop_map(|(a, f, p, o)| {
                Signal::Sine { amplitude_rad: a, frequency_hz: f, phase_rad: p, offset_rad: o }
            }),
            (amp.clone(), 0.0..1e4f64, off.clone()).prop_map(|(a, s, o)| Signal::Step {
                amplitude_rad: a,
                start_s: s,
                offset_rad: o,
            }),
            (amp.clone(), freq.clone(), off.clone()).prop_map(|(a, f, o)| Signal::Square {
                amplitude_rad: a,
                frequency_hz: f,
                offset_rad: o,
            }),
            (amp.clone(), freq.clone(), off.clone()).prop_map(|(a, f, o)| Signal::Triangle {
                amplitude_rad: a,
                frequency_hz: f,
                offset_rad: o,
            }),
            (amp.clone(), freq.clone(), freq, 1e-3..1e4f64, off.clone()).prop_map(
                |(a, f0, f1, t, o)| Signal::Chirp {
                    amplitude_rad: a,
                    start_hz: f0,
                    end_hz: f1,
                    sweep_s: t,
                    offset_rad: o,
                }
            ),
            any_table().prop_map(Signal::Table),
        ]
    }

    /// Tables with 2–20 rows, positive time steps from 1 µs to 10 s, values ±1000 rad.
    fn any_table() -> impl Strategy<Value = Table> {
        prop::collection::vec((1e-6..10.0f64, -1e3..1e3f64), 2..20).prop_map(|steps| {
            let mut t = Vec::new();
            let mut theta = Vec::new();
            let mut now = 0.0;
            for (dt, v) in steps {
                now += dt;
                t.push(now);
                theta.push(v);
            }
            Table::new(t, theta).expect("generated table is valid")
        })
    }

    proptest! {
        #[test]
        fn valid_signals_are_finite_everywhere(s in any_signal(), t in 0.0..1e4f64) {
            prop_assert_eq!(s.validate(), Ok(()));
            let p = s.at(t);
            prop_assert!(p.theta.is_finite(), "theta {} at t={}", p.theta, t);
            prop_assert!(p.d_theta.is_finite(), "d_theta {} at t={}", p.d_theta, t);
            prop_assert!(p.dd_theta.is_finite(), "dd_theta {} at t={}", p.dd_theta, t);
        }

        #[test]
        fn table_interpolation_stays_within_the_table_values(
            table in any_table(),
            t in 0.0..200.0f64,
        ) {
            let theta = Signal::Table(table.clone()).at(t).theta;
            let (lo, hi) = table
                .values()
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| (l.min(v), h.max(v)));
            prop_assert!(theta >= lo - 1e-9 && theta <= hi + 1e-9);
        }
    }
}
