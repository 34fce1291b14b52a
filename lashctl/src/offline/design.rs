//! `lashctl design`: the contact controller's Bode design and its margins.

use std::path::Path;

use lashless::config::Config;
use lashless::control::design::{ContactDesign, Margins, design_contact_controller, margins};
use lashless::model::params::PlantParams;
use lashless_process::runtime::RunError;

use crate::common::output::out;
use crate::common::plot;

/// `lashctl design`: the contact controller's Bode design and margins, printed as text or
/// JSON, and plotted where asked.
pub fn run(config: Option<&Path>, json: bool, plot: Option<&Path>) -> Result<(), RunError> {
    let cfg = match config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    lashless::control::validate(&cfg)?;
    let plant = cfg.model_params();
    let d = design_contact_controller(&plant, &cfg.contact, cfg.timing.period_s)?;
    let m = margins(&plant, &d);
    if let Some(path) = plot {
        plot_design(&plant, &d, &m, path)?;
    }
    if json {
        let v = serde_json::json!({
            "crossover_rad_s": m.crossover_rad_s,
            "phase_margin_deg": m.phase_margin_deg,
            "gain_margin_db": m.gain_margin_db,
            "phase_crossover_rad_s": m.phase_crossover_rad_s,
            "resonance_rad_s": m.resonance_rad_s,
            "resonance_loop_gain_db": m.resonance_loop_gain_db,
            "design": d,
        });
        out!("{}", serde_json::to_string_pretty(&v).map_err(RunError::runtime)?);
    } else {
        print_design(&d, &m)?;
    }
    Ok(())
}

/// The Bode plot of a contact design (`lashctl design --plot`, the gallery's bode.png):
/// 2000 points from 0.1 rad/s to the Nyquist frequency.
pub(crate) fn plot_design(
    plant: &PlantParams,
    d: &ContactDesign,
    m: &Margins,
    path: &Path,
) -> Result<(), RunError> {
    let points =
        lashless::control::design::bode(plant, d, 0.1, std::f64::consts::PI / d.period_s, 2000);
    let title =
        format!("contact controller: Bode design on eq. (7), Tustin at {} ms", d.period_s * 1e3);
    plot::plot_bode(&points, m, &title, path).map_err(RunError::runtime)
}

/// The text report of `lashctl design`.
fn print_design(d: &ContactDesign, m: &Margins) -> Result<(), RunError> {
    out!("contact controller (Bode design on eq. (7), Tustin at {} s):", d.period_s);
    out!("  gain K               {:.4} N·m/rad", d.gain);
    out!("  PI corner ωi         {:.3} rad/s", d.integral_rad_s);
    out!("  lead zero / pole     {:.3} / {:.3} rad/s", d.lead_zero_rad_s, d.lead_pole_rad_s);
    out!(
        "  notch                {:.2} rad/s, ζ {} / {}",
        d.notch_rad_s,
        d.notch_zeta_zero,
        d.notch_zeta_pole
    );
    out!("  low-pass             {:.2} rad/s", d.lowpass_rad_s);
    out!("margins:");
    out!("  crossover            {:.3} rad/s", m.crossover_rad_s);
    out!("  phase margin         {:.2} deg", m.phase_margin_deg);
    out!(
        "  gain margin          {:.2} dB at {:.2} rad/s",
        m.gain_margin_db,
        m.phase_crossover_rad_s
    );
    out!(
        "  loop gain at resonance {:.2} dB (peak near {:.1} rad/s)",
        m.resonance_loop_gain_db,
        m.resonance_rad_s
    );
    Ok(())
}
