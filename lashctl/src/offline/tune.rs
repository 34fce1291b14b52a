//! `lashctl tune`: a run configuration for an identified drive (docs/commissioning.md).
//!
//! The contact controller is the Bode design of `lashctl design` on the identified plant,
//! its margins judged with the drive's sensor delay in the loop. The settings that no
//! margin can judge — the crossover among those the margins allow, the direction
//! hysteresis, the filtered shaft torque of the landing, the creep speed — are chosen by
//! simulation: every candidate runs the nominal scenario on a robustness grid around the
//! model (each parameter −20 % and +20 %, or its identified 95 % interval where wider,
//! one at a time), and of the candidates no worse than the file's own settings on the
//! identified drive, the one that meets the targets (landing mean 0.05 rad/s, max 0.1
//! rad/s, tracking rms 2e-3 rad) on the most cells wins, then the one whose median cell is
//! furthest inside them, then the one whose worst cell is least far off.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lashless::analysis::{metrics::Metrics, sim};
use lashless::config::Config;
use lashless::control::design::{Margins, design_contact_controller, margins_with_delay};
use lashless_process::runtime::{RunError, stopped};
use rayon::prelude::*;

use crate::common::output::{out, write};

/// The targets a tuned loop is judged by.
pub const TARGET_MEAN_IMPACT: f64 = 0.05;
/// Largest landing speed, rad/s.
pub const TARGET_MAX_IMPACT: f64 = 0.1;
/// Tracking rms of the nominal sine, rad.
pub const TARGET_RMS: f64 = 2e-3;
/// The margins the contact design must keep with the delay in the loop (the 45° / 8 dB
/// commercial tuners aim for).
const MIN_PHASE_MARGIN_DEG: f64 = 45.0;
const MIN_GAIN_MARGIN_DB: f64 = 8.0;
/// The identified drive's cells (noise seeds) at the head of the grid.
const IDENTIFIED_SEEDS: u64 = 3;
/// The smallest spread of the robustness grid, relative.
const GRID_SPREAD: f64 = 0.2;

/// The command line of `lashctl tune`.
#[derive(Debug, Clone)]
pub struct TuneArgs {
    /// The identified drive (`lashctl identify --out`).
    pub model: PathBuf,
    /// The run configuration to write.
    pub out: PathBuf,
    /// Print JSON instead of text.
    pub json: bool,
    /// Threads (default: the machine's).
    pub jobs: Option<usize>,
}

/// One setting of what the simulation chooses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// `contact.crossover_rad_s`.
    pub crossover_rad_s: f64,
    /// `supervisor.direction_hysteresis`, N·m.
    pub direction_hysteresis_nm: f64,
    /// `adaptive.shaft_torque_walk_nm_per_sqrt_s` (0 = off).
    pub shaft_torque_walk: f64,
    /// `adaptive.landing_speed_rad_s`.
    pub landing_speed_rad_s: f64,
}

impl Candidate {
    fn of(cfg: &Config) -> Self {
        Self {
            crossover_rad_s: cfg.contact.crossover_rad_s,
            direction_hysteresis_nm: cfg.supervisor.direction_hysteresis,
            shaft_torque_walk: cfg.adaptive.shaft_torque_walk_nm_per_sqrt_s,
            landing_speed_rad_s: cfg.adaptive.landing_speed_rad_s,
        }
    }

    fn apply(&self, cfg: &Config) -> Config {
        let mut c = cfg.clone();
        c.contact.crossover_rad_s = self.crossover_rad_s;
        c.supervisor.direction_hysteresis = self.direction_hysteresis_nm;
        c.adaptive.shaft_torque_walk_nm_per_sqrt_s = self.shaft_torque_walk;
        c.adaptive.landing_speed_rad_s = self.landing_speed_rad_s;
        c
    }

    fn describe(&self) -> String {
        format!(
            "crossover {} rad/s, direction hysteresis {} N·m, shaft-torque filter {}, creep {} rad/s",
            self.crossover_rad_s,
            self.direction_hysteresis_nm,
            if self.shaft_torque_walk > 0.0 {
                format!("{} N·m/√s", self.shaft_torque_walk)
            } else {
                "off".into()
            },
            self.landing_speed_rad_s
        )
    }
}

/// The candidates: the configuration's own first, then the grid. The direction
/// hysteresis is tried in N·m and as shares of the load's friction torque at the nominal
/// sine's peak speed (Coulomb plus viscous), which is what it has to ride over.
fn candidates(base: &Config) -> Vec<Candidate> {
    let model = base.model_params();
    let peak_speed =
        2.0 * std::f64::consts::PI * base.reference.frequency_hz * base.reference.amplitude_rad;
    let friction = model.fcl + model.cl * peak_speed;
    let mut hysteresis = vec![0.05, 0.3, 0.5];
    for share in [0.3, 0.6] {
        let h = (share * friction * 100.0).round() / 100.0;
        if h > 0.0 && !hysteresis.contains(&h) {
            hysteresis.push(h);
        }
    }
    let mut out = vec![Candidate::of(base)];
    for crossover_rad_s in [25.0, 30.0, 35.0] {
        for &direction_hysteresis_nm in &hysteresis {
            for shaft_torque_walk in [0.0, 0.3] {
                for landing_speed_rad_s in [0.02, 0.03] {
                    let c = Candidate {
                        crossover_rad_s,
                        direction_hysteresis_nm,
                        shaft_torque_walk,
                        landing_speed_rad_s,
                    };
                    if !out.contains(&c) {
                        out.push(c);
                    }
                }
            }
        }
    }
    out
}

/// The 95 % intervals `identify` wrote in its comments (`key = v  # unit, 95 %: lo .. hi`).
fn intervals(text: &str) -> Vec<(String, f64, f64)> {
    text.lines()
        .filter_map(|l| {
            let (key, rest) = l.split_once('=')?;
            let (_, interval) = rest.split_once("95 %:")?;
            let (lo, hi) = interval.split_once("..")?;
            Some((key.trim().to_string(), lo.trim().parse().ok()?, hi.trim().parse().ok()?))
        })
        .collect()
}

/// The robustness grid: the identified drive, then each parameter moved down and up by
/// 20 % or to its interval's ends where they are further. The controllers' `[model]` stays
/// the identified one; only the simulated drive moves.
fn grid(base: &Config, text: &str) -> Vec<(String, Config)> {
    let spans = intervals(text);
    // The identified drive with three noise seeds: the loop on noisy encoders is
    // sensitive to the noise it happens to get, and a setting that wins on one draw can
    // land hard on the next (the drive's own noise is not the simulation's).
    let mut out: Vec<(String, Config)> = (0..IDENTIFIED_SEEDS)
        .map(|i| {
            let mut c = base.clone();
            c.plant.encoder_noise_seed = base.plant.encoder_noise_seed.wrapping_add(i);
            (
                if i == 0 {
                    "identified".to_string()
                } else {
                    format!("identified, noise seed +{i}")
                },
                c,
            )
        })
        .collect();
    type Field = fn(&mut Config) -> &mut f64;
    let fields: [(&str, Field); 9] = [
        ("inertia_motor_kgm2", |c| &mut c.plant.inertia_motor_kgm2),
        ("inertia_load_kgm2", |c| &mut c.plant.inertia_load_kgm2),
        ("stiffness_nm_per_rad", |c| &mut c.plant.stiffness_nm_per_rad),
        ("damping_nms_per_rad", |c| &mut c.plant.damping_nms_per_rad),
        ("friction_motor_nms_per_rad", |c| &mut c.plant.friction_motor_nms_per_rad),
        ("friction_load_nms_per_rad", |c| &mut c.plant.friction_load_nms_per_rad),
        ("coulomb_motor_nm", |c| &mut c.plant.coulomb_motor_nm),
        ("coulomb_load_nm", |c| &mut c.plant.coulomb_load_nm),
        ("backlash_rad", |c| &mut c.plant.backlash_rad),
    ];
    for (key, field) in fields {
        let mut probe = base.clone();
        let v = *field(&mut probe);
        if v == 0.0 {
            continue;
        }
        let (lo, hi) =
            spans.iter().find(|(k, _, _)| k == key).map_or((v, v), |(_, lo, hi)| (*lo, *hi));
        let down = (v * (1.0 - GRID_SPREAD)).min(lo).max(0.05 * v);
        let up = (v * (1.0 + GRID_SPREAD)).max(hi);
        for (tag, x) in [("-", down), ("+", up)] {
            let mut c = base.clone();
            *field(&mut c) = x;
            out.push((format!("{key} {tag}{:.0} %", 100.0 * (x / v - 1.0).abs()), c));
        }
    }
    out
}

/// How far a cell is from the targets: the largest of its metrics over its target (≤ 1
/// meets all three).
fn score(m: &Metrics) -> f64 {
    (m.mean_impact_velocity / TARGET_MEAN_IMPACT)
        .max(m.max_impact_velocity / TARGET_MAX_IMPACT)
        .max(m.rms_error / TARGET_RMS)
}

/// One candidate's grid.
#[derive(Debug, Clone)]
struct Judged {
    candidate: Candidate,
    margins: Margins,
    /// Per grid cell, its metrics (`None` where the run failed).
    cells: Vec<Option<Metrics>>,
}

impl Judged {
    fn worst(&self) -> f64 {
        self.cells.iter().map(|c| c.as_ref().map_or(f64::INFINITY, score)).fold(0.0, f64::max)
    }

    /// The median cell's distance from the targets.
    fn median(&self) -> f64 {
        let mut v: Vec<f64> =
            self.cells.iter().map(|c| c.as_ref().map_or(f64::INFINITY, score)).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    }

    /// Cells that meet all three targets.
    fn met(&self) -> usize {
        self.cells.iter().filter(|c| c.as_ref().is_some_and(|m| score(m) <= 1.0)).count()
    }

    /// The worst of the identified drive's cells.
    fn nominal(&self) -> f64 {
        self.identified().map(|c| c.as_ref().map_or(f64::INFINITY, score)).fold(0.0, f64::max)
    }

    fn identified(&self) -> impl Iterator<Item = &Option<Metrics>> {
        self.cells.iter().take(IDENTIFIED_SEEDS as usize)
    }

    /// The worst of each metric over the identified drive's cells (`None` if one failed).
    fn identified_worst(&self) -> Option<[f64; 3]> {
        self.identified().try_fold([0.0f64; 3], |w, c| {
            let m = c.as_ref()?;
            Some([
                w[0].max(m.mean_impact_velocity),
                w[1].max(m.max_impact_velocity),
                w[2].max(m.rms_error),
            ])
        })
    }

    fn metric(&self, f: fn(&Metrics) -> f64) -> (f64, f64) {
        let mut v: Vec<f64> =
            self.cells.iter().map(|c| c.as_ref().map_or(f64::INFINITY, f)).collect();
        v.sort_by(f64::total_cmp);
        (v[v.len() / 2], v[v.len() - 1])
    }
}

/// The margins of a candidate's contact design with the delay, or why it has none.
fn design_margins(cfg: &Config) -> Result<Margins, String> {
    let plant = cfg.model_params();
    let d = design_contact_controller(&plant, &cfg.contact, cfg.timing.period_s)
        .map_err(|e| e.to_string())?;
    let m = margins_with_delay(&plant, &d, cfg.model_delay_ticks());
    if m.phase_margin_deg < MIN_PHASE_MARGIN_DEG || m.gain_margin_db < MIN_GAIN_MARGIN_DB {
        return Err(format!(
            "margins {:.1}° / {:.1} dB with the {}-tick delay, below {MIN_PHASE_MARGIN_DEG}° / {MIN_GAIN_MARGIN_DB} dB",
            m.phase_margin_deg,
            m.gain_margin_db,
            cfg.model_delay_ticks()
        ));
    }
    Ok(m)
}

/// `lashctl tune`.
pub fn command(args: &TuneArgs, stop: &AtomicBool) -> Result<(), RunError> {
    let text = crate::common::output::read(&args.model)?;
    let base = Config::from_toml(&text, &args.model.display().to_string())?;
    lashless::control::validate(&base)?;
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty())
        && !parent.is_dir()
    {
        return Err(RunError::BadInput(format!(
            "--out {}: no directory {}",
            args.out.display(),
            parent.display()
        )));
    }
    let cells = grid(&base, &text);
    let mut refused = Vec::new();
    let mut kept = Vec::new();
    for c in candidates(&base) {
        match design_margins(&c.apply(&base)) {
            Ok(m) => kept.push((c, m)),
            Err(why) => refused.push((c, why)),
        }
    }
    if kept.is_empty() {
        return Err(RunError::Runtime(format!(
            "no contact design keeps {MIN_PHASE_MARGIN_DEG}° / {MIN_GAIN_MARGIN_DB} dB on this drive: {}",
            refused.first().map_or(String::new(), |(c, w)| format!("{}: {w}", c.describe()))
        )));
    }
    let judged = simulate(&kept, &cells, args.jobs, stop)?;
    let hand = judged.iter().find(|j| j.candidate == Candidate::of(&base));
    let best = choose(&judged, hand);
    let tuned = best.candidate.apply(&base);
    write(&args.out, &run_toml(&tuned, &args.model, best))?;
    let names: Vec<&str> = cells.iter().map(|(n, _)| n.as_str()).collect();
    if args.json {
        out!("{}", report_json(best, hand, &names, &refused));
    } else {
        out!("{}", report(best, hand, &names, &refused, judged.len()).trim_end());
    }
    eprintln!("tune: run configuration written to {}", args.out.display());
    Ok(())
}

/// Every kept candidate on every grid cell, on a rayon pool with a progress bar.
fn simulate(
    kept: &[(Candidate, Margins)],
    cells: &[(String, Config)],
    jobs: Option<usize>,
    stop: &AtomicBool,
) -> Result<Vec<Judged>, RunError> {
    let threads = match jobs {
        Some(0) => return Err(RunError::BadInput("--jobs 0 is invalid: use at least 1".into())),
        Some(n) if n > 256 => {
            return Err(RunError::BadInput(format!("--jobs {n} is invalid: use at most 256")));
        }
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| RunError::Runtime(format!("cannot start {threads} threads: {e}")))?;
    let work: Vec<(usize, usize)> =
        (0..kept.len()).flat_map(|c| (0..cells.len()).map(move |p| (c, p))).collect();
    let bar = ProgressBar::with_draw_target(Some(work.len() as u64), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("tune {bar:40} {pos}/{len} simulations, {elapsed} (eta {eta})")
    {
        bar.set_style(style);
    }
    let results: Vec<Option<Metrics>> = pool.install(|| {
        work.par_iter()
            .map(|&(c, p)| {
                if stopped(stop) {
                    return None;
                }
                let cfg = kept[c].0.apply(&cells[p].1);
                let m = sim::simulate(&cfg).ok().map(|out| sim::metrics(&cfg, &out.rows));
                bar.inc(1);
                m
            })
            .collect()
    });
    bar.finish_and_clear();
    if stopped(stop) {
        return Err(RunError::Runtime("stopped (Ctrl-C) before the grid was done".into()));
    }
    Ok(kept
        .iter()
        .enumerate()
        .map(|(c, (candidate, margins))| Judged {
            candidate: *candidate,
            margins: *margins,
            cells: results[c * cells.len()..(c + 1) * cells.len()].to_vec(),
        })
        .collect())
}

/// The winner: never worse than the configuration's own settings (`hand`) on the
/// identified drive in any metric; among those, the one that meets the targets on the most
/// cells of the grid, then the one whose median cell is furthest inside them, then the
/// smallest worst cell. (The worst cell alone does not choose well: where one corner of
/// the grid defeats every candidate — a motor 20 % heavier than identified made every
/// setting chatter on the realistic drive — it picks among failures by chance.)
fn choose<'a>(judged: &'a [Judged], hand: Option<&Judged>) -> &'a Judged {
    let key = |j: &Judged| (std::cmp::Reverse(j.met()), j.median(), j.worst());
    judged
        .iter()
        .filter(|j| hand.is_none_or(|h| no_worse(j, h)))
        .min_by(|a, b| {
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1)).then(ka.2.total_cmp(&kb.2))
        })
        .unwrap_or(&judged[0])
}

/// Whether `j` is no worse than `hand` on the identified drive in each metric (the worst
/// of its noise seeds): within 5 % of it, or below a tenth of the metric's target (where
/// a difference means nothing).
fn no_worse(j: &Judged, hand: &Judged) -> bool {
    let (Some(a), Some(h)) = (j.identified_worst(), hand.identified_worst()) else {
        return j.identified_worst().is_some() || hand.identified_worst().is_none();
    };
    let within = |x: f64, y: f64, target: f64| x <= (1.05 * y).max(0.1 * target);
    within(a[0], h[0], TARGET_MEAN_IMPACT)
        && within(a[1], h[1], TARGET_MAX_IMPACT)
        && within(a[2], h[2], TARGET_RMS)
}

/// The run configuration: the identified drive as `[plant]` and `[model]`, the tuned
/// settings, everything else as the model file had it.
fn run_toml(cfg: &Config, model: &Path, best: &Judged) -> String {
    format!(
        "# Tuned by `lashctl tune --model {}`: {}.\n# Worst cell of its robustness grid at {:.2} of the targets (≤ 1 meets all); `--config` takes this file.\n\n{}",
        model.display(),
        best.candidate.describe(),
        best.worst(),
        cfg.to_toml()
    )
}

fn metrics_line(j: &Judged) -> String {
    let (rm, rw) = j.metric(|m| m.rms_error);
    let (mm, mw) = j.metric(|m| m.mean_impact_velocity);
    let (xm, xw) = j.metric(|m| m.max_impact_velocity);
    format!(
        "rms {rm:.2e} / {rw:.2e} rad, landing mean {mm:.3} / {mw:.3}, max {xm:.3} / {xw:.3} rad/s (median / worst)"
    )
}

/// The text report.
fn report(
    best: &Judged,
    hand: Option<&Judged>,
    names: &[&str],
    refused: &[(Candidate, String)],
    tried: usize,
) -> String {
    let mut s = String::new();
    let m = &best.margins;
    let _ = writeln!(s, "tuned: {}", best.candidate.describe());
    let _ = writeln!(
        s,
        "  contact design with the delay: crossover {:.1} rad/s, phase margin {:.1}°, gain margin {:.1} dB, loop gain at the resonance {:.1} dB",
        m.crossover_rad_s, m.phase_margin_deg, m.gain_margin_db, m.resonance_loop_gain_db
    );
    let _ = writeln!(s, "  grid of {} drives: {}", names.len(), metrics_line(best));
    let worst_cell = best
        .cells
        .iter()
        .enumerate()
        .max_by(|a, b| {
            let f = |c: &Option<Metrics>| c.as_ref().map_or(f64::INFINITY, score);
            f(a.1).total_cmp(&f(b.1))
        })
        .map_or("", |(i, _)| names[i]);
    let _ = writeln!(
        s,
        "  meets the targets (mean ≤ {TARGET_MEAN_IMPACT}, max ≤ {TARGET_MAX_IMPACT} rad/s, rms ≤ {TARGET_RMS} rad) on {} of {} drives; on the identified one at {:.2} of them; worst cell: {worst_cell} at {:.2}",
        best.met(),
        names.len(),
        best.nominal(),
        best.worst()
    );
    if let Some(h) = hand {
        let _ = writeln!(s, "hand settings: {}", h.candidate.describe());
        let _ = writeln!(
            s,
            "  grid: {}; meets the targets on {} drives; on the identified one at {:.2}; worst cell at {:.2}",
            metrics_line(h),
            h.met(),
            h.nominal(),
            h.worst()
        );
    }
    let _ = writeln!(
        s,
        "{tried} candidates simulated on {} drives each; {} refused by the margins",
        names.len(),
        refused.len()
    );
    s
}

fn judged_json(j: &Judged) -> serde_json::Value {
    let (rm, rw) = j.metric(|m| m.rms_error);
    let (mm, mw) = j.metric(|m| m.mean_impact_velocity);
    let (xm, xw) = j.metric(|m| m.max_impact_velocity);
    serde_json::json!({
        "crossover_rad_s": j.candidate.crossover_rad_s,
        "direction_hysteresis": j.candidate.direction_hysteresis_nm,
        "shaft_torque_walk_nm_per_sqrt_s": j.candidate.shaft_torque_walk,
        "landing_speed_rad_s": j.candidate.landing_speed_rad_s,
        "margins": {"crossover_rad_s": j.margins.crossover_rad_s, "phase_margin_deg": j.margins.phase_margin_deg,
            "gain_margin_db": j.margins.gain_margin_db},
        "cells_meeting_targets": j.met(),
        "worst_score": j.worst(),
        "identified_score": j.nominal(),
        "median": {"rms_error": rm, "mean_impact_velocity": mm, "max_impact_velocity": xm},
        "worst": {"rms_error": rw, "mean_impact_velocity": mw, "max_impact_velocity": xw},
    })
}

/// The JSON report.
fn report_json(
    best: &Judged,
    hand: Option<&Judged>,
    names: &[&str],
    refused: &[(Candidate, String)],
) -> String {
    let refused: Vec<serde_json::Value> = refused
        .iter()
        .map(|(c, w)| serde_json::json!({"candidate": c.describe(), "why": w}))
        .collect();
    serde_json::json!({
        "tuned": judged_json(best),
        "hand": hand.map(judged_json),
        "grid": names,
        "refused": refused,
        "targets": {"mean_impact_velocity": TARGET_MEAN_IMPACT, "max_impact_velocity": TARGET_MAX_IMPACT,
            "rms_error": TARGET_RMS},
    })
    .to_string()
}
