//! What the plot tests share: temporary PNG files, decoding and ink measures, a synthetic
//! trace and the default design's Bode data.

use std::path::{Path, PathBuf};

use lashless::analysis::trace::TraceRow;
use lashless::control::design::{
    BodePoint, ContactDesignSpec, Margins, bode, design_contact_controller, margins,
};
use lashless::model::params::PlantParams;

use super::TracePlot;

/// A file in the temporary directory that is removed when the test ends.
pub(super) struct TempPng(pub(super) PathBuf);

impl TempPng {
    pub(super) fn new(name: &str) -> TempPng {
        TempPng(
            std::env::temp_dir().join(format!("lashctl-plot-{}-{name}.png", std::process::id())),
        )
    }
}

impl Drop for TempPng {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Decodes a PNG: width, height, RGB bytes.
pub(super) fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// Share of pixels in rows `y0..y1` that are not white.
pub(super) fn ink(rgb: &[u8], width: u32, y0: u32, y1: u32) -> f64 {
    let row = width as usize * 3;
    let band = &rgb[y0 as usize * row..y1 as usize * row];
    let inked = band.chunks_exact(3).filter(|p| p != &[255, 255, 255]).count();
    inked as f64 / (band.len() / 3) as f64
}

pub(super) fn meta(title: &str) -> TracePlot {
    TracePlot { title: title.into(), a_nominal_rad: 0.1, a_true_rad: 0.12 }
}

/// A trace with sines, a gap that opens and closes, and all three modes in both
/// directions, `n` rows at 1 ms.
pub(super) fn synthetic(n: u64) -> Vec<TraceRow> {
    (0..n)
        .map(|k| {
            let t = k as f64 * 1e-3;
            let theta_r = (std::f64::consts::TAU * 0.5 * t).sin();
            let theta_l = theta_r - 0.02 * (5.0 * t).cos();
            let gap = 0.11 * (std::f64::consts::TAU * 0.5 * t).cos().clamp(-1.0, 1.0);
            let phase = (k / 250) % 4;
            TraceRow {
                tick: k,
                t,
                theta_r,
                theta_m: theta_l + gap,
                theta_l,
                omega_m: 0.0,
                omega_l: 0.0,
                shaft_torque: if gap.abs() >= 0.1 { 3.0 * gap.signum() } else { 0.0 },
                torque: 4.0 * (3.0 * t).sin() + if k % 700 == 0 { 6.0 } else { 0.0 },
                mode: [0, 1, 2, 0][phase as usize],
                direction: if (k / 1000) % 2 == 0 { 1 } else { -1 },
                omega_m_hat: 0.0,
                omega_l_hat: 0.0,
                flags: 0,
                contact_instance: [0; lashless::wire::NAME_LEN],
                backlash_instance: [0; lashless::wire::NAME_LEN],
                a_estimate: 0.1,
                a_sigma: 1e-4,
                truth: None,
            }
        })
        .collect()
}

pub(super) fn default_bode() -> (Vec<BodePoint>, Margins) {
    let plant = PlantParams::default();
    let design = design_contact_controller(&plant, &ContactDesignSpec::default(), 0.001).unwrap();
    (bode(&plant, &design, 0.1, 3000.0, 400), margins(&plant, &design))
}
