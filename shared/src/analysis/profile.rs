//! The timeline of a tick's critical path, from the stamp tables a profiled run writes
//! ([`crate::io::profile`]): each hop and each process's work, p50 and p99 over the
//! ticks every stamp of that step is there for, the segments in the order a tick goes
//! round (docs/architecture.md §3).

use std::collections::BTreeMap;
use std::path::Path;

use crate::io::profile::{CONTROLLER_COLUMNS, PLANT_COLUMNS, SUPERVISOR_COLUMNS, col};

/// One step of the tick: its duration's percentiles over `ticks` ticks, µs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Segment {
    /// What the step is.
    pub name: &'static str,
    /// Ticks measured.
    pub ticks: usize,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
}

/// A run's stamp tables, by role: tick → stamps (ns; 0 not stamped).
type Table = BTreeMap<u64, Vec<u64>>;

fn read(dir: &Path, role: &str, columns: &[&str]) -> Result<Option<Table>, String> {
    let path = dir.join(format!("{role}.csv"));
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let mut lines = text.lines();
    let header = format!("tick,{}", columns.join(","));
    if lines.next() != Some(header.as_str()) {
        return Err(format!(
            "{}: not a stamp table (expected the header {header:?})",
            path.display()
        ));
    }
    let mut table = Table::new();
    for (i, line) in lines.enumerate() {
        let bad = || format!("{} line {}: {line:?} is not a row of stamps", path.display(), i + 2);
        let mut cells = line.split(',');
        let tick: u64 = cells.next().and_then(|c| c.parse().ok()).ok_or_else(bad)?;
        let stamps: Vec<u64> = cells
            .map(|c| if c.is_empty() { Ok(0) } else { c.parse().map_err(|_| bad()) })
            .collect::<Result<_, _>>()?;
        if stamps.len() != columns.len() {
            return Err(bad());
        }
        table.insert(tick, stamps);
    }
    Ok(Some(table))
}

/// p50 and p99 of `values` (ns), µs.
fn segment(name: &'static str, mut values: Vec<i64>) -> Segment {
    values.sort_unstable();
    let at = |q: f64| {
        if values.is_empty() {
            f64::NAN
        } else {
            values[((values.len() - 1) as f64 * q).round() as usize] as f64 / 1e3
        }
    };
    Segment { name, ticks: values.len(), p50_us: at(0.5), p99_us: at(0.99) }
}

/// The timeline of the stamp tables in `dir`: `plant.csv`, `supervisor.csv` and, for a
/// loop of four hops, `contact-a.csv` and `backlash-a.csv` (without them, the laws ran
/// inside the supervisor). Tick 0 (the handshake) is left out.
///
/// # Errors
/// A missing plant or supervisor table, or a file that is not a stamp table.
pub fn timeline(dir: &Path) -> Result<Vec<Segment>, String> {
    let need = |role: &str, columns: &[&str]| {
        read(dir, role, columns)?
            .ok_or_else(|| format!("{}: no {role}.csv (was the run profiled?)", dir.display()))
    };
    let (plant, sup) = (need("plant", PLANT_COLUMNS)?, need("supervisor", SUPERVISOR_COLUMNS)?);
    let (plant, sup) = (&plant, &sup);
    let contact = read(dir, "contact-a", CONTROLLER_COLUMNS)?;
    let backlash = read(dir, "backlash-a", CONTROLLER_COLUMNS)?;
    let at = |t: &Table, k: u64, c: usize| t.get(&k).map_or(0, |r| r[c]);
    // The differences b − a over the ticks that have both stamps.
    let span = |name, from: &dyn Fn(u64) -> u64, to: &dyn Fn(u64) -> u64| {
        let values = plant
            .keys()
            .filter(|&&k| k > 0)
            .filter_map(|&k| {
                let (a, b) = (from(k), to(k));
                (a > 0 && b > 0).then(|| b as i64 - a as i64)
            })
            .collect();
        segment(name, values)
    };
    let p = |c| move |k| at(plant, k, c);
    let s = |c| move |k| at(sup, k, c);
    let mut out =
        vec![span("plant → supervisor (sensor)", &p(col::SENSOR_SENT), &s(col::SENSOR_READ))];
    match (&contact, &backlash) {
        (Some(ct), Some(bl)) => {
            let c = |c| move |k| at(ct, k, c);
            let b = |c| move |k| at(bl, k, c);
            // When both slots' controls were read (the later one), else 0.
            let both = |k| {
                let (c, b) = (at(sup, k, col::CONTACT_READ), at(sup, k, col::BACKLASH_READ));
                if c == 0 || b == 0 { 0 } else { c.max(b) }
            };
            out.extend([
                span("supervisor: sensor → cycle", &s(col::SENSOR_READ), &s(col::CYCLE_SENT)),
                span("supervisor → contact (cycle)", &s(col::CYCLE_SENT), &c(col::CYCLE_READ)),
                span("supervisor → backlash (cycle)", &s(col::CYCLE_SENT), &b(col::CYCLE_READ)),
                span("contact: law", &c(col::CYCLE_READ), &c(col::CONTROL_SENT)),
                span("backlash: law", &b(col::CYCLE_READ), &b(col::CONTROL_SENT)),
                span(
                    "contact → supervisor (control)",
                    &c(col::CONTROL_SENT),
                    &s(col::CONTACT_READ),
                ),
                span(
                    "backlash → supervisor (control)",
                    &b(col::CONTROL_SENT),
                    &s(col::BACKLASH_READ),
                ),
                span("supervisor: cycle → both controls read", &s(col::CYCLE_SENT), &both),
                span("supervisor: last control → actuator", &both, &s(col::ACTUATOR_SENT)),
            ]);
        }
        _ => out.push(span(
            "supervisor: sensor → actuator (laws inline)",
            &s(col::SENSOR_READ),
            &s(col::ACTUATOR_SENT),
        )),
    }
    out.push(span("supervisor → plant (actuator)", &s(col::ACTUATOR_SENT), &p(col::ACTUATOR_READ)));
    out.push(span(
        "total: sensor sent → actuator read",
        &p(col::SENSOR_SENT),
        &p(col::ACTUATOR_READ),
    ));
    Ok(out)
}

/// The timeline as a Markdown table.
pub fn markdown(segments: &[Segment]) -> String {
    let mut s = String::from("| step | ticks | p50 µs | p99 µs |\n|---|---|---|---|\n");
    for g in segments {
        s += &format!("| {} | {} | {:.1} | {:.1} |\n", g.name, g.ticks, g.p50_us, g.p99_us);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, role: &str, header: &str, rows: &[&str]) {
        let mut text = format!("tick,{header}\n");
        for r in rows {
            text += r;
            text.push('\n');
        }
        std::fs::write(dir.join(format!("{role}.csv")), text).unwrap();
    }

    #[test]
    fn the_timeline_takes_each_step_from_the_stamps_of_its_two_ends() {
        let dir = std::env::temp_dir().join(format!("lashless-timeline-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Two ticks, 1 and 2, each going round in 100 µs.
        write(
            &dir,
            "plant",
            "sensor_sent,actuator_read",
            &["0,1,2", "1,1000,101000", "2,2001000,2101000"],
        );
        write(
            &dir,
            "supervisor",
            "sensor_read,cycle_sent,contact_read,backlash_read,actuator_sent",
            &["1,11000,12000,50000,60000,70000", "2,2011000,2012000,2050000,2060000,2070000"],
        );
        write(
            &dir,
            "contact-a",
            "cycle_read,control_sent",
            &["1,20000,30000", "2,2020000,2030000"],
        );
        write(
            &dir,
            "backlash-a",
            "cycle_read,control_sent",
            &["1,22000,32000", "2,2022000,2032000"],
        );
        let t = timeline(&dir).unwrap();
        let get = |name: &str| t.iter().find(|s| s.name == name).unwrap().p50_us;
        assert_eq!(get("plant → supervisor (sensor)"), 10.0);
        assert_eq!(get("contact: law"), 10.0);
        assert_eq!(get("backlash → supervisor (control)"), 28.0);
        assert_eq!(get("supervisor: last control → actuator"), 10.0);
        assert_eq!(get("supervisor → plant (actuator)"), 31.0);
        assert_eq!(get("total: sensor sent → actuator read"), 100.0);
        assert!(t.iter().all(|s| s.ticks == 2), "tick 0 is left out: {t:?}");
        // Without controller tables the laws ran inline.
        std::fs::remove_file(dir.join("contact-a.csv")).unwrap();
        let t = timeline(&dir).unwrap();
        assert_eq!(t[1].name, "supervisor: sensor → actuator (laws inline)");
        assert_eq!(t[1].p50_us, 59.0);
        std::fs::write(dir.join("plant.csv"), "tick,x\n").unwrap();
        assert!(timeline(&dir).unwrap_err().contains("not a stamp table"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
