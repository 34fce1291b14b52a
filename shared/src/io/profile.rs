//! Per-tick stamps of the critical path (docs/architecture.md §3, "Stamps"): with
//! `LASHLESS_PROFILE=DIR` in its environment, a loop process stamps
//! each tick's steps on CLOCK_MONOTONIC (one clock for every process of the machine) —
//! the plant when it sends `sensor(k)` and reads `actuator(k)`, the supervisor when it
//! reads `sensor(k)`, sends `cycle(k)`, reads each slot's `control(k)` and sends
//! `actuator(k)`, a controller when it reads `cycle(k)` and sends `control(k)` — and
//! writes them to `DIR/<role>.csv` when its run ends. [`crate::analysis::profile`] joins
//! the files into the timeline.
//!
//! Recording does not disturb what it measures: the table is allocated (and its pages
//! touched) before the first tick, a stamp is a vDSO clock read and a store, and
//! nothing is written until the run is over. Without the variable every call is a
//! branch on an empty table.

use std::path::PathBuf;

/// The environment variable that turns stamping on: the folder to write into.
pub const PROFILE_ENV: &str = "LASHLESS_PROFILE";

/// Most ticks a profile holds (a longer run keeps its first ones).
pub const MAX_PROFILE_TICKS: u64 = 1 << 21;

/// The plant's stamps.
pub const PLANT_COLUMNS: &[&str] = &["sensor_sent", "actuator_read"];
/// The supervisor's stamps.
pub const SUPERVISOR_COLUMNS: &[&str] =
    &["sensor_read", "cycle_sent", "contact_read", "backlash_read", "actuator_sent"];
/// A controller's stamps.
pub const CONTROLLER_COLUMNS: &[&str] = &["cycle_read", "control_sent"];

/// The column indices, by name, of the three stamp tables.
pub mod col {
    /// Plant: just before `sensor(k)` is sent.
    pub const SENSOR_SENT: usize = 0;
    /// Plant: `actuator(k)` read.
    pub const ACTUATOR_READ: usize = 1;
    /// Supervisor: `sensor(k)` read.
    pub const SENSOR_READ: usize = 0;
    /// Supervisor: just before `cycle(k)` is sent.
    pub const CYCLE_SENT: usize = 1;
    /// Supervisor: the first `control/contact(k)` read.
    pub const CONTACT_READ: usize = 2;
    /// Supervisor: the first `control/backlash(k)` read.
    pub const BACKLASH_READ: usize = 3;
    /// Supervisor: just before `actuator(k)` is sent.
    pub const ACTUATOR_SENT: usize = 4;
    /// Controller: `cycle(k)` read.
    pub const CYCLE_READ: usize = 0;
    /// Controller: just before `control(k)` is sent.
    pub const CONTROL_SENT: usize = 1;
}

/// CLOCK_MONOTONIC now, ns: comparable between the processes of one machine.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: a valid clock id and a timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// One process's stamp table.
#[derive(Debug, Default)]
pub struct Profile {
    /// Where the table goes, `None` when stamping is off.
    path: Option<PathBuf>,
    columns: &'static [&'static str],
    /// `ticks × columns` stamps, ns; 0 is "not stamped".
    stamps: Vec<u64>,
}

impl Profile {
    /// Stamping as `LASHLESS_PROFILE` says: into `DIR/<role>.csv` for up to `ticks`
    /// ticks (at most [`MAX_PROFILE_TICKS`]), else off.
    pub fn from_env(role: &str, columns: &'static [&'static str], ticks: Option<u64>) -> Profile {
        match std::env::var_os(PROFILE_ENV) {
            Some(dir) if !dir.is_empty() => {
                Profile::new(PathBuf::from(dir).join(format!("{role}.csv")), columns, ticks)
            }
            _ => Profile { path: None, columns, stamps: Vec::new() },
        }
    }

    /// Stamping into `path`.
    pub fn new(path: PathBuf, columns: &'static [&'static str], ticks: Option<u64>) -> Profile {
        let rows = ticks.unwrap_or(MAX_PROFILE_TICKS).clamp(1, MAX_PROFILE_TICKS) as usize;
        let mut stamps = vec![0u64; rows * columns.len()];
        // Touch every page now, not on the real-time path.
        for page in stamps.chunks_mut(512) {
            page[0] = std::hint::black_box(0);
        }
        Profile { path: Some(path), columns, stamps }
    }

    /// Whether stamps are recorded.
    pub fn on(&self) -> bool {
        !self.stamps.is_empty()
    }

    /// Stamps `column` of tick `k` with now, unless stamped already (a retransmitted or
    /// repeated tick keeps its first stamp). Real-time path: no allocation.
    #[inline]
    pub fn stamp(&mut self, k: u64, column: usize) {
        if self.stamps.is_empty() {
            return;
        }
        let n = self.columns.len();
        let i = (k as usize).saturating_mul(n).saturating_add(column);
        if column < n
            && let Some(slot) = self.stamps.get_mut(i)
            && *slot == 0
        {
            *slot = monotonic_ns();
        }
    }

    /// Writes the stamped ticks (`tick,<columns>`, ns; empty where not stamped). Called
    /// when the run is over.
    pub fn write(&self) -> std::io::Result<()> {
        use std::io::Write as _;
        let Some(path) = &self.path else { return Ok(()) };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(out, "tick,{}", self.columns.join(","))?;
        for (k, row) in self.stamps.chunks(self.columns.len()).enumerate() {
            if row.iter().all(|&s| s == 0) {
                continue;
            }
            write!(out, "{k}")?;
            for &s in row {
                if s == 0 { write!(out, ",")? } else { write!(out, ",{s}")? }
            }
            writeln!(out)?;
        }
        out.flush()
    }

    /// [`Profile::write`], a failure logged (a profile is never worth failing a run for).
    pub fn finish(&self) {
        if let Err(e) = self.write() {
            tracing::warn!(
                path = %self.path.as_ref().map_or(String::new(), |p| p.display().to_string()),
                "cannot write the profile: {e}"
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_profile_keeps_the_first_stamp_of_each_tick_and_writes_the_stamped_ones() {
        let dir = std::env::temp_dir().join(format!("lashless-profile-{}", std::process::id()));
        let path = dir.join("plant.csv");
        let mut p = Profile::new(path.clone(), PLANT_COLUMNS, Some(4));
        p.stamp(1, col::SENSOR_SENT);
        let first = p.stamps[2];
        p.stamp(1, col::SENSOR_SENT);
        assert_eq!(p.stamps[2], first, "kept");
        p.stamp(1, col::ACTUATOR_READ);
        p.stamp(9, col::ACTUATOR_READ); // beyond the table: dropped
        p.write().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "tick,sensor_sent,actuator_read");
        assert_eq!(lines.len(), 2);
        let cells: Vec<u64> = lines[1].split(',').map(|c| c.parse().unwrap()).collect();
        assert_eq!(cells[0], 1);
        assert!(cells[1] > 0 && cells[2] >= cells[1]);
        let _ = std::fs::remove_dir_all(dir);
        assert!(
            !Profile::from_env("x", PLANT_COLUMNS, Some(1)).on()
                || std::env::var_os(PROFILE_ENV).is_some()
        );
    }
}
