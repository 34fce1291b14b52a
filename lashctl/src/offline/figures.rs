//! `lashctl figures`: the paper's figure set (docs/architecture.md §5: Figs. 4–11) as PNGs, with the
//! metrics of every figure and a table that compares `none`, `pi-p`, `paper` and `adaptive` on
//! every scenario, and the gap-robustness sweep (`robustness.png`, `robustness.md`).

use std::fmt::Write as _;
use std::path::Path;

use lashless::analysis::metrics::Metrics;
use lashless::analysis::sim;
use lashless::analysis::trace::TraceRow;
use lashless::config::{Compensation, Config, Overrides, scenario};
use lashless_process::runtime::RunError;
use serde::Serialize;

use crate::common::output::write;
use crate::common::plot::{TracePlot, plot_lines, plot_trace};
use crate::offline::sweep::{self, Axis, Grid, Param, Value};

/// One figure of the paper and how we reproduce it.
#[derive(Debug, Clone, Copy)]
pub struct Figure {
    /// File stem, e.g. `fig04`.
    pub id: &'static str,
    /// What the paper's figure shows.
    pub caption: &'static str,
    /// The scenario overrides.
    pub compensation: Compensation,
    /// True half gap, rad.
    pub backlash_rad: Option<f64>,
    /// Reference frequency, Hz.
    pub frequency_hz: Option<f64>,
    /// Run length, s.
    pub duration_s: Option<f64>,
    /// Plot only [from, to) s (a zoom on one reversal), or the whole run.
    pub window_s: Option<(f64, f64)>,
}

/// The paper's set, in order, with the project's `adaptive` strategy on the gaps of
/// Figs. 7–8 beside them. Fig. 6 is the run of Fig. 4 zoomed on one reversal in the
/// steady window, where the paper compares it with Fig. 5.
pub const FIGURES: [Figure; 10] = [
    fig(
        "fig04",
        "Fig. 4: sine 0.16 Hz, paper compensation",
        Compensation::Paper,
        None,
        None,
        None,
        None,
    ),
    fig(
        "fig05",
        "Fig. 5: sine 0.16 Hz, without compensation",
        Compensation::None,
        None,
        None,
        None,
        None,
    ),
    fig(
        "fig06",
        "Fig. 6: sine 0.16 Hz, paper compensation, one reversal",
        Compensation::Paper,
        None,
        None,
        None,
        Some((7.3, 8.8)),
    ),
    fig(
        "fig07",
        "Fig. 7: true backlash 0.08 rad (controllers assume 0.1)",
        Compensation::Paper,
        Some(0.08),
        None,
        None,
        None,
    ),
    fig(
        "fig08",
        "Fig. 8: true backlash 0.12 rad (controllers assume 0.1)",
        Compensation::Paper,
        Some(0.12),
        None,
        None,
        None,
    ),
    fig(
        "adaptive08",
        "adaptive compensation, true backlash 0.08 rad (controllers told 0.1)",
        Compensation::Adaptive,
        Some(0.08),
        None,
        None,
        None,
    ),
    fig(
        "adaptive12",
        "adaptive compensation, true backlash 0.12 rad (controllers told 0.1)",
        Compensation::Adaptive,
        Some(0.12),
        None,
        None,
        None,
    ),
    fig(
        "fig09",
        "Fig. 9: sine 1 Hz, paper compensation",
        Compensation::Paper,
        None,
        Some(1.0),
        Some(3.0),
        None,
    ),
    fig(
        "fig10",
        "Fig. 10: sine 5 Hz, paper compensation",
        Compensation::Paper,
        None,
        Some(5.0),
        Some(3.0),
        None,
    ),
    fig(
        "fig11",
        "Fig. 11: sine 10 Hz, paper compensation",
        Compensation::Paper,
        None,
        Some(10.0),
        Some(3.0),
        None,
    ),
];

const fn fig(
    id: &'static str,
    caption: &'static str,
    compensation: Compensation,
    backlash_rad: Option<f64>,
    frequency_hz: Option<f64>,
    duration_s: Option<f64>,
    window_s: Option<(f64, f64)>,
) -> Figure {
    Figure { id, caption, compensation, backlash_rad, frequency_hz, duration_s, window_s }
}

/// A row group of the comparison table: (name, true backlash, frequency, duration).
type TableScenario = (&'static str, Option<f64>, Option<f64>, Option<f64>);

/// The scenarios of the comparison table.
const TABLE: [TableScenario; 6] = [
    ("nominal (0.16 Hz, a = 0.1)", None, None, None),
    ("backlash 0.08", Some(0.08), None, None),
    ("backlash 0.12", Some(0.12), None, None),
    ("1 Hz, 3 s", None, Some(1.0), Some(3.0)),
    ("5 Hz, 3 s", None, Some(5.0), Some(3.0)),
    ("10 Hz, 3 s", None, Some(10.0), Some(3.0)),
];

/// The true half gaps G of the robustness sweep, rad: the paper's 0.08 and 0.12 (Figs. 7
/// and 8) and beyond, on both sides of the nominal 0.1 the controllers keep assuming.
pub const ROBUSTNESS_GAPS_RAD: [f64; 6] = [0.05, 0.08, 0.1, 0.12, 0.15, 0.2];

/// A sweep parameter the figures need is not a scenario option any more.
fn missing(flag: &str) -> RunError {
    RunError::Runtime(format!("the figures sweep --{flag}, which is no scenario option"))
}

/// Runs the robustness sweep (true half gap G × compensation on `base`) and writes
/// `DIR/robustness.png` (mean impact speed and rms error against G) and `DIR/robustness.md`.
fn robustness(base: &Config, dir: &Path) -> Result<(), RunError> {
    let grid = Grid {
        axes: vec![Axis {
            param: Param::parse("backlash").ok_or_else(|| missing("backlash"))?,
            values: ROBUSTNESS_GAPS_RAD.iter().map(|&g| Value::Real(g)).collect(),
        }],
        compensations: Compensation::ALL.to_vec(),
    };
    let sweep = sweep::run(&grid, &grid.configs(base)?, None)?;
    let a = base.model.backlash_rad;
    let title = format!("Robustness to the true half gap G (controllers assume a = {a} rad)");
    let mut plot =
        sweep::line_plot(&sweep, title.clone(), &[sweep::MEAN_IMPACT_VELOCITY, sweep::RMS_ERROR]);
    plot.x_desc = "true half gap G (rad)".into();
    plot.x_marker = Some((a, format!("assumed a = {a} rad")));
    plot_lines(&plot, &dir.join("robustness.png")).map_err(RunError::runtime)?;
    let note = format!(
        "`lashctl figures`: the figures' base scenario with the plant's true half gap G swept \
         while every controller keeps the nominal a = {a} rad; metrics over the steady window \
         (docs/architecture.md §5). Rows: G (`backlash`); columns: compensation."
    );
    write(&dir.join("robustness.md"), &sweep::markdown(&sweep, &title, &note))
}

/// The frequency sweep: (frequency Hz, amplitude rad, duration s). Above 1 Hz the
/// amplitude falls so that a 100 N·m drive can follow the sine at all (1 rad at 5 Hz needs
/// (Jm+Jl)·ω²·A ≈ 300 N·m); runs of 5 s leave a 4 s steady window from 1 Hz on.
pub const FREQUENCY_POINTS: [(f64, f64, f64); 6] = [
    (0.16, 1.0, 12.5),
    (0.5, 1.0, 5.0),
    (1.0, 1.0, 5.0),
    (2.0, 0.5, 5.0),
    (5.0, 0.1, 5.0),
    (10.0, 0.03, 5.0),
];

/// Runs the frequency sweep on `base` for every compensation and writes
/// `DIR/frequency.png` (rms error and mean impact speed against frequency) and
/// `DIR/frequency.md`.
fn frequency(base: &Config, dir: &Path) -> Result<(), RunError> {
    let grid = Grid {
        axes: vec![Axis {
            param: Param::parse("freq").ok_or_else(|| missing("freq"))?,
            values: FREQUENCY_POINTS.iter().map(|&(f, _, _)| Value::Real(f)).collect(),
        }],
        compensations: Compensation::ALL.to_vec(),
    };
    // The grid has one axis; each frequency brings its own amplitude and duration.
    let mut configs = grid.configs(base)?;
    for (cfg, key) in configs.iter_mut().zip(grid.cells()) {
        let (_, amplitude, duration) = FREQUENCY_POINTS[key.indices[0]];
        cfg.reference.amplitude_rad = amplitude;
        cfg.timing.duration_s = duration;
        lashless::control::validate(cfg)?;
    }
    let sweep = sweep::run(&grid, &configs, None)?;
    let title = "Tracking and landing against the reference frequency".to_string();
    let mut plot =
        sweep::line_plot(&sweep, title.clone(), &[sweep::RMS_ERROR, sweep::MEAN_IMPACT_VELOCITY]);
    plot.x_desc =
        "reference frequency (Hz); amplitude 1 rad to 1 Hz, 0.5 at 2, 0.1 at 5, 0.03 at 10".into();
    plot.x_log = true;
    plot_lines(&plot, &dir.join("frequency.png")).map_err(RunError::runtime)?;
    let points: Vec<String> =
        FREQUENCY_POINTS.iter().map(|(f, a, d)| format!("{f} Hz: {a} rad, {d} s")).collect();
    let note = format!(
        "`lashctl figures`: the figures' base scenario at each reference frequency with its \
         amplitude and run length ({}); metrics over the steady window (docs/architecture.md §5). At 10 Hz \
         the gap takes most of each half period and the load barely moves under any \
         compensation (rms ≈ the amplitude/√2). Rows: frequency; columns: compensation.",
        points.join("; ")
    );
    write(&dir.join("frequency.md"), &sweep::markdown(&sweep, &title, &note))
}

/// The sensing sweep's delays, ticks, and encoders (counts per revolution, 0 = ideal;
/// the quantised ones with 2e-5 rad of noise, as a real drive's).
pub const SENSING_DELAYS: [u64; 5] = [0, 1, 2, 3, 4];
pub const SENSING_ENCODERS: [u64; 3] = [0, 1 << 17, 1 << 20];
const SENSING_NOISE_RAD: f64 = 2e-5;

/// One axis of `values` of the scenario option `flag`.
fn axis(flag: &str, values: Vec<Value>) -> Result<Axis, RunError> {
    Ok(Axis { param: Param::parse(flag).ok_or_else(|| missing(flag))?, values })
}

/// Runs the sensing sweep (sensor delay × encoders × `none`, `paper`, `adaptive` on
/// `base`, the model told both) and writes `DIR/sensing.png` and `DIR/sensing.md`.
fn sensing(base: &Config, dir: &Path) -> Result<(), RunError> {
    let grid = Grid {
        axes: vec![
            axis("sensor-delay", SENSING_DELAYS.iter().map(|&d| Value::Count(d)).collect())?,
            axis("encoder-counts", SENSING_ENCODERS.iter().map(|&c| Value::Count(c)).collect())?,
        ],
        compensations: vec![Compensation::None, Compensation::Paper, Compensation::Adaptive],
    };
    let mut configs = grid.configs(base)?;
    for cfg in &mut configs {
        if cfg.plant.encoder_counts_per_rev > 0 {
            cfg.plant.encoder_noise_rad = SENSING_NOISE_RAD;
        }
    }
    let sweep = sweep::run(&grid, &configs, None)?;
    let title = "Landing and tracking against the drive's delay and encoders".to_string();
    let mut plot =
        sweep::line_plot(&sweep, title.clone(), &[sweep::MEAN_IMPACT_VELOCITY, sweep::RMS_ERROR]);
    plot.x_desc = "sensor delay (ticks); encoders 0 = ideal, 131072 = 17 bit, 1048576 = 20 bit, \
                   both with 2e-5 rad of noise"
        .into();
    plot_lines(&plot, &dir.join("sensing.png")).map_err(RunError::runtime)?;
    let note = "`lashctl figures`: the figures' base scenario on a drive that reports d ticks \
                late, with ideal encoders or 17- and 20-bit encoders with 2e-5 rad of noise, the \
                model told the delay and the encoders; metrics on truth over the steady window \
                (docs/architecture.md §5). Targets for `adaptive` (the real-drives issue): mean \
                impact ≤ 0.05 rad/s, max ≤ 0.1, rms ≤ 1e-3 rad with ideal encoders and ≤ 2e-3 \
                with quantised ones. Rows: delay, encoders; columns: compensation.";
    write(&dir.join("sensing.md"), &sweep::markdown(&sweep, &title, note))
}

/// The mismatch sweeps: the plant's load inertia and stiffness as multiples of the
/// model's, and Coulomb friction on the load, N·m (the controllers told none of it).
pub const MISMATCH_LOAD: [f64; 5] = [0.5, 0.75, 1.0, 1.5, 2.0];
pub const MISMATCH_STIFFNESS: [f64; 3] = [0.7, 1.0, 1.3];
pub const MISMATCH_COULOMB_NM: [f64; 5] = [0.0, 0.5, 1.0, 1.5, 2.0];

/// Runs the mismatch sweeps (load inertia × stiffness, then Coulomb friction, each with
/// `paper` and `adaptive` on `base`) and writes `DIR/mismatch.png` (the first) and
/// `DIR/mismatch.md` (both).
fn mismatch(base: &Config, dir: &Path) -> Result<(), RunError> {
    let real = |v: &[f64]| v.iter().map(|&x| Value::Real(x)).collect::<Vec<_>>();
    let compensations = vec![Compensation::Paper, Compensation::Adaptive];
    let grid = Grid {
        axes: vec![
            axis("load-inertia-scale", real(&MISMATCH_LOAD))?,
            axis("stiffness-scale", real(&MISMATCH_STIFFNESS))?,
        ],
        compensations: compensations.clone(),
    };
    let sweep = sweep::run(&grid, &grid.configs(base)?, None)?;
    let title = "Landing and tracking on a plant that is not the model".to_string();
    let mut plot =
        sweep::line_plot(&sweep, title.clone(), &[sweep::MEAN_IMPACT_VELOCITY, sweep::RMS_ERROR]);
    plot.x_desc = "the plant's load inertia as a multiple of the model's".into();
    plot.x_marker = Some((1.0, "the model".into()));
    plot_lines(&plot, &dir.join("mismatch.png")).map_err(RunError::runtime)?;
    let note = "`lashctl figures`: the figures' base scenario with the plant's load inertia and \
                shaft stiffness X times the model's, the controllers told nothing; metrics on \
                truth over the steady window (docs/architecture.md §5). Target for `adaptive` \
                (the real-drives issue): mean impact ≤ 0.1 rad/s, rms ≤ 3e-3 rad, never worse \
                than `paper`. Rows: load inertia, stiffness; columns: compensation.";
    let mut text = sweep::markdown(&sweep, &title, note);
    let coulomb =
        Grid { axes: vec![axis("coulomb-friction", real(&MISMATCH_COULOMB_NM))?], compensations };
    let sweep = sweep::run(&coulomb, &coulomb.configs(base)?, None)?;
    let note = "The same with Coulomb friction on the load, the model told none.";
    let coulomb_md = sweep::markdown(&sweep, "Coulomb friction on the load", note);
    text.push('\n');
    text.push_str(&coulomb_md);
    write(&dir.join("mismatch.md"), &text)
}

fn config(base: &Config, o: &Overrides) -> Result<Config, RunError> {
    let mut cfg = base.clone();
    o.apply(&mut cfg);
    lashless::control::validate(&cfg)?;
    Ok(cfg)
}

fn run(cfg: &Config) -> Result<(Vec<TraceRow>, Metrics), RunError> {
    let out = sim::simulate(cfg)?;
    let m = sim::metrics(cfg, &out.rows);
    Ok((out.rows, m))
}

#[derive(Debug, Serialize)]
struct FigureRecord<'a> {
    id: &'a str,
    caption: &'a str,
    file: String,
    compensation: &'a str,
    true_backlash_rad: f64,
    frequency_hz: f64,
    duration_s: f64,
    metrics: Metrics,
}

#[derive(Debug, Serialize)]
struct TableRecord<'a> {
    scenario: &'a str,
    compensation: &'a str,
    metrics: Metrics,
}

/// Writes `DIR/figNN.png` for Figs. 4–11, `DIR/bode.png`, `DIR/metrics.json` and `DIR/metrics.md`,
/// starting from `base` (the nominal scenario unless `--config` says otherwise).
/// Progress goes to stderr.
pub fn write_all(base: &Config, dir: &Path) -> Result<(), RunError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| RunError::Runtime(format!("cannot create {}: {e}", dir.display())))?;
    let total = FIGURES.len() + TABLE.len() * Compensation::ALL.len() + 2;
    let mut done = 0;
    let mut progress = |what: &str| {
        done += 1;
        eprintln!("[{done:>2}/{total}] {what}");
    };
    let mut figures = Vec::new();
    for f in FIGURES {
        let o = Overrides {
            compensation: Some(f.compensation),
            backlash_rad: f.backlash_rad,
            frequency_hz: f.frequency_hz,
            duration_s: f.duration_s,
            ..Overrides::default()
        };
        let cfg = config(base, &o)?;
        let (rows, metrics) = run(&cfg)?;
        let shown: Vec<TraceRow> = match f.window_s {
            Some((a, b)) => rows.iter().copied().filter(|r| r.t >= a && r.t < b).collect(),
            None => rows,
        };
        let file = format!("{}.png", f.id);
        let meta = TracePlot {
            title: f.caption.to_string(),
            a_nominal_rad: cfg.model.backlash_rad,
            a_true_rad: cfg.plant.backlash_rad,
        };
        plot_trace(&shown, &meta, &dir.join(&file)).map_err(RunError::runtime)?;
        progress(&format!("{file}  {}", f.caption));
        figures.push(FigureRecord {
            id: f.id,
            caption: f.caption,
            file,
            compensation: f.compensation.name(),
            true_backlash_rad: cfg.plant.backlash_rad,
            frequency_hz: cfg.reference.frequency_hz,
            duration_s: cfg.timing.duration_s,
            metrics,
        });
    }
    let mut table = Vec::new();
    for (name, backlash_rad, frequency_hz, duration_s) in TABLE {
        for c in Compensation::ALL {
            let o = Overrides {
                compensation: Some(c),
                backlash_rad,
                frequency_hz,
                duration_s,
                ..Overrides::default()
            };
            let (_, metrics) = run(&config(base, &o)?)?;
            progress(&format!("table: {name}, {}", c.name()));
            table.push(TableRecord { scenario: name, compensation: c.name(), metrics });
        }
    }
    let plant = base.model_params();
    let design = lashless::control::design::design_contact_controller(
        &plant,
        &base.contact,
        base.timing.period_s,
    )?;
    let margins = lashless::control::design::margins(&plant, &design);
    crate::offline::design::plot_design(&plant, &design, &margins, &dir.join("bode.png"))?;
    progress("bode.png  contact loop");
    robustness(base, dir)?;
    frequency(base, dir)?;
    sensing(base, dir)?;
    mismatch(base, dir)?;
    eprintln!(
        "[{total:>2}/{total}] robustness, frequency, sensing and mismatch .png/.md  true half gap G, reference frequency, delay × encoders, plant vs model"
    );
    let json = serde_json::json!({ "figures": figures, "comparison": table, "design": { "crossover_rad_s": margins.crossover_rad_s, "phase_margin_deg": margins.phase_margin_deg, "gain_margin_db": margins.gain_margin_db, "resonance_loop_gain_db": margins.resonance_loop_gain_db } });
    let text = serde_json::to_string_pretty(&json).map_err(RunError::runtime)?;
    write(&dir.join("metrics.json"), &(text + "\n"))?;
    write(&dir.join("metrics.md"), &markdown(&table))?;
    Ok(())
}

fn markdown(table: &[TableRecord<'_>]) -> String {
    let mut s = String::from(
        "| scenario | compensation | rms error (rad) | max error (rad) | impacts | mean impact speed (rad/s) | max impact speed (rad/s) | torque variation (N·m/tick) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for r in table {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "| {} | `{}` | {:.3e} | {:.3e} | {} | {:.3e} | {:.3e} | {:.3e} |",
            r.scenario,
            r.compensation,
            m.rms_error,
            m.max_error,
            m.impacts,
            m.mean_impact_velocity,
            m.max_impact_velocity,
            m.torque_variation
        );
    }
    s
}

/// The standard scenario as the base of the figure set.
pub fn nominal() -> Result<Config, RunError> {
    Ok(scenario("nominal")?)
}

/// `lashctl figures`: the gallery, on the nominal scenario or the given base configuration.
pub fn command(out: &Path, config: Option<&Path>) -> Result<(), RunError> {
    let base = match config {
        Some(p) => {
            let c = Config::from_file(p)?;
            lashless::control::validate(&c)?;
            c
        }
        None => nominal()?,
    };
    write_all(&base, out)?;
    eprintln!(
        "figures, metrics.json, metrics.md, robustness, frequency, sensing and mismatch .png/.md written to {}",
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_writes_every_promised_file_and_the_pngs_decode() {
        let dir = std::env::temp_dir().join(format!("lashless-figures-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        write_all(&nominal().unwrap(), &dir).unwrap();
        for f in FIGURES {
            let path = dir.join(format!("{}.png", f.id));
            let decoder =
                png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path).unwrap()));
            let reader = decoder.read_info().unwrap();
            assert_eq!(
                (reader.info().width, reader.info().height),
                crate::common::plot::TRACE_SIZE,
                "{}",
                path.display()
            );
        }
        let bode = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(dir.join("bode.png")).unwrap(),
        ));
        assert_eq!(bode.read_info().unwrap().info().width, crate::common::plot::BODE_SIZE.0);
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap())
                .unwrap();
        assert_eq!(json["figures"].as_array().unwrap().len(), FIGURES.len());
        assert_eq!(
            json["comparison"].as_array().unwrap().len(),
            TABLE.len() * Compensation::ALL.len()
        );
        assert!(json["figures"][0]["metrics"]["mean_impact_velocity"].is_number());
        let md = std::fs::read_to_string(dir.join("metrics.md")).unwrap();
        assert_eq!(md.lines().count(), 2 + TABLE.len() * Compensation::ALL.len());
        let robustness = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(dir.join("robustness.png")).unwrap(),
        ))
        .read_info()
        .unwrap();
        let info = robustness.info();
        assert_eq!((info.width, info.height), crate::common::plot::line_plot_size(2));
        let md = std::fs::read_to_string(dir.join("robustness.md")).unwrap();
        for g in ROBUSTNESS_GAPS_RAD {
            assert!(md.contains(&format!("\n| {g} | ")), "G = {g} missing:\n{md}");
        }
        for heading in ["mean impact speed", "max impact speed", "rms error", "torque variation"] {
            assert!(md.contains(heading), "{heading} missing:\n{md}");
        }
        assert!(
            md.contains("| backlash (rad) | `none` | `pi-p` | `inverse` | `paper` | `adaptive` |"),
            "{md}"
        );
        let frequency = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(dir.join("frequency.png")).unwrap(),
        ))
        .read_info()
        .unwrap();
        assert_eq!(frequency.info().width, crate::common::plot::line_plot_size(2).0);
        let md = std::fs::read_to_string(dir.join("frequency.md")).unwrap();
        for (f, _, _) in FREQUENCY_POINTS {
            assert!(md.contains(&format!("\n| {f} | ")), "{f} Hz missing:\n{md}");
        }
        for name in ["sensing", "mismatch"] {
            let png = png::Decoder::new(std::io::BufReader::new(
                std::fs::File::open(dir.join(format!("{name}.png"))).unwrap(),
            ));
            assert_eq!(
                png.read_info().unwrap().info().width,
                crate::common::plot::line_plot_size(2).0
            );
        }
        let md = std::fs::read_to_string(dir.join("sensing.md")).unwrap();
        for d in SENSING_DELAYS {
            for c in SENSING_ENCODERS {
                assert!(md.contains(&format!("\n| {d} | {c} | ")), "{d}, {c} missing:\n{md}");
            }
        }
        let md = std::fs::read_to_string(dir.join("mismatch.md")).unwrap();
        for x in MISMATCH_LOAD {
            assert!(md.contains(&format!("\n| {x} | 0.7 | ")), "load ×{x} missing:\n{md}");
        }
        for f in MISMATCH_COULOMB_NM {
            assert!(md.contains(&format!("\n| {f} | ")), "Coulomb {f} missing:\n{md}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
