//! Run configuration: one TOML file with a section per concern, read into a raw struct
//! that rejects unknown keys, then validated into typed values. Every key carries its
//! unit. Each process reads the whole file and uses its sections, so the in-process
//! simulator and the process set run from the very same numbers.
//!
//! ```toml
//! [timing]      period_s, duration_s
//! [plant]       the true drive (eq. 28 by default) and integrator settings
//! [model]       the nominal half gap the controllers assume
//! [reference]   signal and its parameters
//! [contact]     Bode-design targets for the contact controller (§3.2)
//! [compensator] gains of eqs. (9)–(16)
//! [supervisor]  β, γ, μ of eqs. (20)–(27), torque limit, velocity estimation
//! [laws]        which law runs in each slot
//! [estimator]   the online gap estimate: prior, noise, wear
//! [adaptive]    the adaptive strategy's traversal and landing
//! ```

mod options;

pub use options::{OPTIONS, OptionSpec, Overrides, RateHz, Scale, ScenarioOptions};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::model::params::PlantParams;
use crate::model::plant::IntegratorSettings;
use crate::model::reference::{Signal, parse_table_csv};

/// A configuration that cannot be used. Every variant names the key and the value.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// TOML syntax error, unknown key or a value of the wrong type (toml's message names
    /// the key and the line).
    #[error("config file {path}: {message}")]
    Parse {
        /// The file (or `<string>`).
        path: String,
        /// The parser's message.
        message: String,
    },
    /// A value out of its valid range.
    #[error("config key `{key}` = {value} is invalid: {reason}")]
    Value {
        /// Dotted key, e.g. `plant.backlash_rad`.
        key: String,
        /// The value as text.
        value: String,
        /// What a valid value looks like.
        reason: String,
    },
}

impl ConfigError {
    /// A [`ConfigError::Value`]: `key` (a config key or a flag such as `--rate`) had
    /// `value`, and `reason` says what a valid one looks like.
    pub fn value(key: &str, value: impl std::fmt::Display, reason: &str) -> Self {
        let value = crate::files::clipped(&value.to_string());
        ConfigError::Value { key: key.into(), value, reason: reason.into() }
    }
}

/// Longest finite run, ticks: 10⁹ ticks is 11.6 days at 1 kHz; beyond that use an
/// endless run (`duration_s = 0`).
pub const MAX_TICKS: u64 = 1_000_000_000;

/// `[timing]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Timing {
    /// Control period Ts, s. 1 ms: the paper's loop runs well below the 41 Hz contact
    /// resonance and 1 kHz keeps the Tustin controller close to its continuous design.
    pub period_s: f64,
    /// Run length, s; `0` means run until stopped.
    pub duration_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Self { period_s: 0.001, duration_s: 12.5 }
    }
}

impl PlantSection {
    /// How the simulated drive's encoders read the plant.
    pub fn sensing(&self) -> crate::model::sensing::SensingSpec {
        crate::model::sensing::SensingSpec {
            counts_per_rev: self.encoder_counts_per_rev,
            noise_rms_rad: self.encoder_noise_rad,
            noise_seed: self.encoder_noise_seed,
            delay_ticks: self.sensor_delay_ticks,
        }
    }
}

impl Timing {
    /// Number of ticks in the run (`None` for an endless run).
    pub fn ticks(&self) -> Option<u64> {
        (self.duration_s > 0.0).then(|| (self.duration_s / self.period_s).round() as u64)
    }
}

/// The largest half gap a configuration may give, rad: 1 rad (57°) is far past any gear.
pub const MAX_HALF_GAP_RAD: f64 = 1.0;
/// The largest reference angle (amplitude, offset), rad: 1000 rad, 160 turns.
pub const MAX_REFERENCE_RAD: f64 = 1000.0;
/// The largest torque limit, N·m.
pub const MAX_TORQUE_LIMIT_NM: f64 = 1e5;

/// `v` must be at most `max` in magnitude (physically plausible), the unit for the message.
fn at_most(key: &str, v: f64, max: f64, unit: &str) -> Result<(), ConfigError> {
    if v.abs() <= max {
        Ok(())
    } else {
        Err(ConfigError::value(key, v, &format!("must be within ±{max} {unit}")))
    }
}

/// The largest encoder noise a configuration may ask for, rad RMS: 0.01 rad is a tenth
/// of the nominal gap, far past any encoder worth the name.
pub const MAX_ENCODER_NOISE_RAD: f64 = 0.01;
/// The longest sensor delay a configuration may ask for, ticks (1 s at 1 kHz).
pub const MAX_SENSOR_DELAY_TICKS: u32 = 1000;

/// `[plant]`: the true drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantSection {
    /// Jm, kg·m².
    pub inertia_motor_kgm2: f64,
    /// cm, N·m·s/rad.
    pub friction_motor_nms_per_rad: f64,
    /// Jl, kg·m².
    pub inertia_load_kgm2: f64,
    /// cl, N·m·s/rad.
    pub friction_load_nms_per_rad: f64,
    /// k, N·m/rad.
    pub stiffness_nm_per_rad: f64,
    /// c, N·m·s/rad.
    pub damping_nms_per_rad: f64,
    /// True half gap a, rad (may differ from `model.backlash_rad`: Figs. 7–8).
    pub backlash_rad: f64,
    /// Coulomb friction on the motor side, N·m (0 = none).
    pub coulomb_motor_nm: f64,
    /// Coulomb friction on the load side, N·m (0 = none).
    pub coulomb_load_nm: f64,
    /// Integrator substeps per control period.
    pub substeps: u32,
    /// Encoder resolution, counts per revolution; 0 = ideal (no quantisation).
    pub encoder_counts_per_rev: u64,
    /// White noise on each encoder reading, RMS, rad (0 = none); added before quantisation.
    pub encoder_noise_rad: f64,
    /// Seed of the encoder noise.
    pub encoder_noise_seed: u64,
    /// The encoder sample of tick k reports the angles of tick k − d, as a drive bus does.
    pub sensor_delay_ticks: u32,
    /// Wear or temperature: the true half gap moves linearly from `backlash_rad` at the
    /// start to this value at the end of the run, rad (absent = constant).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backlash_drift_to_rad: Option<f64>,
}

impl Default for PlantSection {
    fn default() -> Self {
        let p = PlantParams::default();
        Self {
            inertia_motor_kgm2: p.jm,
            friction_motor_nms_per_rad: p.cm,
            inertia_load_kgm2: p.jl,
            friction_load_nms_per_rad: p.cl,
            stiffness_nm_per_rad: p.k,
            damping_nms_per_rad: p.c,
            backlash_rad: p.a,
            coulomb_motor_nm: p.fcm,
            coulomb_load_nm: p.fcl,
            substeps: IntegratorSettings::default().substeps,
            encoder_counts_per_rev: 0,
            encoder_noise_rad: 0.0,
            encoder_noise_seed: 0,
            sensor_delay_ticks: 0,
            backlash_drift_to_rad: None,
        }
    }
}

impl PlantSection {
    /// The physical parameters of the true plant.
    pub fn params(&self) -> PlantParams {
        PlantParams {
            jm: self.inertia_motor_kgm2,
            cm: self.friction_motor_nms_per_rad,
            jl: self.inertia_load_kgm2,
            cl: self.friction_load_nms_per_rad,
            k: self.stiffness_nm_per_rad,
            c: self.damping_nms_per_rad,
            a: self.backlash_rad,
            fcm: self.coulomb_motor_nm,
            fcl: self.coulomb_load_nm,
        }
    }

    /// The true half gap at `fraction` ∈ [0, 1] of the run, rad: `backlash_rad`, moving
    /// linearly to `backlash_drift_to_rad` when a drift is configured.
    pub fn backlash_at(&self, fraction: f64) -> f64 {
        match self.backlash_drift_to_rad {
            Some(to) => self.backlash_rad + (to - self.backlash_rad) * fraction.clamp(0.0, 1.0),
            None => self.backlash_rad,
        }
    }

    /// Integrator settings with the configured substeps.
    pub fn integrator(&self) -> IntegratorSettings {
        IntegratorSettings { substeps: self.substeps, ..IntegratorSettings::default() }
    }
}

/// `[model]`: what the controllers believe about the drive, with the key names of
/// `[plant]`. A key left out means "as in `[plant]`" (the belief is the truth), except
/// `backlash_rad`, whose nominal stays the paper's 0.1 whatever the true gap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// Nominal half gap a the controllers assume, rad (the paper's "standard size").
    pub backlash_rad: f64,
    /// Jm, kg·m².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_motor_kgm2: Option<f64>,
    /// cm, N·m·s/rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub friction_motor_nms_per_rad: Option<f64>,
    /// Jl, kg·m².
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_load_kgm2: Option<f64>,
    /// cl, N·m·s/rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub friction_load_nms_per_rad: Option<f64>,
    /// k, N·m/rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stiffness_nm_per_rad: Option<f64>,
    /// c, N·m·s/rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub damping_nms_per_rad: Option<f64>,
    /// Motor-side Coulomb friction, N·m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coulomb_motor_nm: Option<f64>,
    /// Load-side Coulomb friction, N·m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coulomb_load_nm: Option<f64>,
    /// The drive's sensor delay the controllers assume, ticks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sensor_delay_ticks: Option<u32>,
    /// The encoders' resolution the controllers assume, counts per revolution (0 = ideal).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_counts_per_rev: Option<u64>,
    /// The RMS noise of each encoder reading the controllers assume, rad.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_noise_rad: Option<f64>,
}

impl Default for ModelSection {
    fn default() -> Self {
        Self {
            backlash_rad: PlantParams::default().a,
            inertia_motor_kgm2: None,
            friction_motor_nms_per_rad: None,
            inertia_load_kgm2: None,
            friction_load_nms_per_rad: None,
            stiffness_nm_per_rad: None,
            damping_nms_per_rad: None,
            coulomb_motor_nm: None,
            coulomb_load_nm: None,
            sensor_delay_ticks: None,
            encoder_counts_per_rev: None,
            encoder_noise_rad: None,
        }
    }
}

/// Reference signal kinds on the command line and in `[reference] signal`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SignalKind {
    /// θr = offset + A sin(2πft + φ).
    Sine,
    /// A step of height A at `start_s`.
    Step,
    /// ±A square wave.
    Square,
    /// Triangle wave of peak A.
    Triangle,
    /// Linear chirp from `chirp_start_hz` to `chirp_end_hz` over `sweep_s`.
    Chirp,
    /// Table from the CSV `file` (header `t,theta`).
    File,
}

/// `[reference]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceSection {
    /// Which signal.
    pub signal: SignalKind,
    /// A, rad.
    pub amplitude_rad: f64,
    /// f, Hz (sine, square, triangle).
    pub frequency_hz: f64,
    /// φ, rad (sine).
    pub phase_rad: f64,
    /// Constant offset, rad.
    pub offset_rad: f64,
    /// Step time, s.
    pub start_s: f64,
    /// Chirp start frequency, Hz.
    pub chirp_start_hz: f64,
    /// Chirp end frequency, Hz.
    pub chirp_end_hz: f64,
    /// Chirp sweep duration, s.
    pub sweep_s: f64,
    /// CSV table for `signal = "file"`.
    pub file: Option<PathBuf>,
}

impl Default for ReferenceSection {
    fn default() -> Self {
        Self {
            signal: SignalKind::Sine,
            amplitude_rad: 1.0,
            frequency_hz: 0.16,
            phase_rad: 0.0,
            offset_rad: 0.0,
            start_s: 0.0,
            chirp_start_hz: 0.1,
            chirp_end_hz: 5.0,
            sweep_s: 10.0,
            file: None,
        }
    }
}

impl ReferenceSection {
    /// The signal this section describes; reads the CSV table for `file`.
    pub fn signal(&self) -> Result<Signal, ConfigError> {
        let (a, o) = (self.amplitude_rad, self.offset_rad);
        let signal = match self.signal {
            SignalKind::Sine => Signal::Sine {
                amplitude_rad: a,
                frequency_hz: self.frequency_hz,
                phase_rad: self.phase_rad,
                offset_rad: o,
            },
            SignalKind::Step => {
                Signal::Step { amplitude_rad: a, start_s: self.start_s, offset_rad: o }
            }
            SignalKind::Square => {
                Signal::Square { amplitude_rad: a, frequency_hz: self.frequency_hz, offset_rad: o }
            }
            SignalKind::Triangle => Signal::Triangle {
                amplitude_rad: a,
                frequency_hz: self.frequency_hz,
                offset_rad: o,
            },
            SignalKind::Chirp => Signal::Chirp {
                amplitude_rad: a,
                start_hz: self.chirp_start_hz,
                end_hz: self.chirp_end_hz,
                sweep_s: self.sweep_s,
                offset_rad: o,
            },
            SignalKind::File => {
                let path = self.file.as_ref().ok_or_else(|| {
                    ConfigError::value(
                        "reference.file",
                        "(missing)",
                        "signal = \"file\" needs a CSV path",
                    )
                })?;
                let text = crate::files::read_limited(path, crate::files::MAX_TABLE_BYTES)
                    .map_err(|source| ConfigError::Read { path: path.clone(), source })?;
                let table = parse_table_csv(&text).map_err(|e| {
                    ConfigError::value("reference.file", path.display(), &e.to_string())
                })?;
                Signal::Table(table)
            }
        };
        signal.validate().map_err(|e| {
            ConfigError::value("reference", format!("{:?}", self.signal), &e.to_string())
        })?;
        Ok(signal)
    }

    /// The fundamental frequency for the metrics' steady window (None if aperiodic).
    pub fn periodic_frequency_hz(&self) -> Option<f64> {
        match self.signal {
            SignalKind::Sine | SignalKind::Square | SignalKind::Triangle => Some(self.frequency_hz),
            _ => None,
        }
    }
}

/// `[compensator]`: gains of the paper's backlash compensator, eqs. (9)–(16).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompensatorGains {
    /// k1 of eq. (10), N·m/rad on θm − θ′m (one sample of motor travel at entry).
    pub k1: f64,
    /// k2 ∈ (0, 1) of eq. (11): share of the contact controller's output.
    pub k2: f64,
    /// k3 of eq. (12), N·m/rad on the remaining gap.
    pub k3: f64,
    /// kp of eq. (15), N·m·s/rad: relative-speed gain at low reference frequency.
    pub kp: f64,
    /// kd4 of eq. (14), N·m·s²/rad.
    pub kd4: f64,
    /// α of eq. (15), 1/rad: how fast kp4 falls with the reference step Δθr.
    pub alpha: f64,
    /// k5 of eq. (16), N·m/rad on the remaining gap.
    pub k5: f64,
}

impl CompensatorGains {
    /// The gains derived from the drive's physics (Jm the motor inertia, Jl the load
    /// inertia, a the nominal half gap, Ts the period), with the reasoning of each:
    ///
    /// * Acceleration, eq. (9). With the load decoupled the motor sees only Jm, and the
    ///   gap term U3 = k3·g makes Jm·g″ = −k3·g a spring of ω3 = √(k3/Jm). k3 = 100 N·m/rad
    ///   gives ω3 = 26.7 rad/s: the first half of a full 2a = 0.2 rad gap is crossed in
    ///   acos(γ)/ω3 ≈ 39 ms with a peak torque k3·2a = 20 N·m, a fifth of the limit.
    /// * k1 = √(k3·Jm)/Ts ≈ 3742: U1 = k1(θm − θ′m) = k1·Ts·ω0 removes the entry speed ω0
    ///   (eq. 10) on the same time scale 1/ω3, so neither term dominates the other.
    /// * k2 = Jm/(Jm + Jl) ≈ 0.467 (eq. 11): in the gap the contact controller's torque
    ///   drives Jm alone instead of Jm + Jl; scaling it by the inertia ratio gives the motor
    ///   the acceleration the contact controller asked of the whole drive.
    /// * Deceleration, eq. (13): with the load coasting, g = a − d·θd obeys
    ///   Jm·g″ + kp4·g′ + k5·g = 0 (docs/architecture.md §4). ζ = 1 lands without overshooting into the
    ///   flank as long as the closing speed at the switch, v0, is below ωn·g0; the
    ///   acceleration phase delivers v0 = ω3·√(s² − (γs)²) ≈ 4.6 rad/s at g0 = γs = 0.1 rad,
    ///   so ωn = 60 rad/s (≥ v0/g0 = 46 with 30 % margin): k5 = Jm·ωn² = 504 N·m/rad,
    ///   kp = 2ζ·ωn·Jm = 16.8 N·m·s/rad.
    /// * kd4 = 0: ėω is a second difference of encoder angles (noise × 1/Ts²), and it only
    ///   adds kd4 to the apparent inertia of the oscillator above, which ωn and ζ already set.
    /// * α = 50 1/rad (eq. 15): kp4 stays ≥ 95 % of kp for reference steps up to 1 mrad per
    ///   tick (the nominal 0.16 Hz, 1 rad sine peaks at 1.0 mrad), halves at 14 mrad
    ///   (≈ 2.2 Hz at 1 rad), and is below 5 % at the 10 Hz of Fig. 11, where a braking
    ///   term built for slow reversals would reverse the motor.
    pub fn derived(jm: f64, jl: f64, period_s: f64) -> Self {
        let k3 = 100.0;
        let omega_n = 60.0;
        Self {
            k1: (k3 * jm).sqrt() / period_s,
            k2: jm / (jm + jl),
            k3,
            kp: 2.0 * omega_n * jm,
            kd4: 0.0,
            alpha: 50.0,
            k5: jm * omega_n * omega_n,
        }
    }
}

impl Default for CompensatorGains {
    /// [`CompensatorGains::derived`] for eq. (28) at 1 ms, rounded to the figures quoted
    /// in its documentation.
    fn default() -> Self {
        Self { k1: 3742.0, k2: 0.467, k3: 100.0, kp: 16.8, kd4: 0.0, alpha: 50.0, k5: 504.0 }
    }
}

/// How the supervisor decides the direction of movement in eqs. (17)–(23).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DirectionSignal {
    /// The paper literally: the sign of e = θr − θl.
    Error,
    /// The sign of the contact controller's torque demand at the previous tick. With an
    /// integrating contact controller e is in phase opposition to θr at low frequency
    /// (e ≈ −θr/|L|), so its sign no longer tells which tooth flank must carry the load;
    /// the demanded torque does.
    Demand,
    /// The sign of the shaft torque the load needs to follow θr: the rigid-body
    /// feedforward Jl·θ̈r + cl·θ̇r plus a load-side PD correction
    /// Jl·(ωb²·e + 2ωb·(θ̇r − ω̂l)) with ωb = `direction_bandwidth_rad_s`.
    Load,
}

/// `[supervisor]`: mode estimation (§3.4), switching and safety.
///
/// * β = 0.01 rad (eqs. 20–23): 2.5× the tooth compression under the largest
///   compensator torque (k3·2a/k = 4 mrad) and above the micro-gaps of a landing's
///   bounces, yet a tenth of a, so real reversals are never mistaken for jitter.
/// * γ = 0.5 (eqs. 24/26): accelerate over the first half of the gap and brake over the
///   second, the split for which the ζ = 1 landing of the compensator gains has its 30 %
///   margin.
/// * μ = 0.5 N·m (eqs. 25/27): near the flank U− ≈ k5·g, so the compensator hands over
///   once the motor is within μ/k5 ≈ 1 mrad of where it expects the flank; the contact
///   controller then continues bumplessly from U−. A larger μ (to catch a smaller true
///   gap) hands over early and costs more at the nominal gap than it gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorSection {
    /// β of eqs. (20)–(23), rad: gaps smaller than this at entry are jitter, not backlash.
    pub beta_rad: f64,
    /// γ ∈ (0, 1) of eqs. (24)/(26): decelerate when the remaining gap is below γ·s.
    pub gamma: f64,
    /// μ of eqs. (25)/(27), N·m: leave deceleration when |U−| falls below it.
    pub mu_nm: f64,
    /// |Tm| limit, N·m; larger requests are clipped and flagged.
    pub torque_limit_nm: f64,
    /// Direction indicator for eqs. (17)–(23).
    pub direction_signal: DirectionSignal,
    /// Hysteresis on the direction indicator (rad for `error`, N·m for `demand`/`load`).
    /// 0.05 N·m is a tenth of the load friction torque at the nominal peak speed
    /// (cl·ω ≈ 0.5 N·m): it ignores numerical dither around zero demand but is far below
    /// the demand swing of a real reversal.
    pub direction_hysteresis: f64,
    /// ωb of the `load` direction signal, rad/s. 10 rad/s, a third of the contact
    /// crossover: the indicator follows what the reference asks of the load, not the
    /// contact loop's own transients at ωc, which would otherwise flip it after every
    /// landing.
    pub direction_bandwidth_rad_s: f64,
    /// First-order low-pass cutoff on the encoder-difference speed estimate, Hz; 0 = raw
    /// backward difference.
    pub velocity_filter_hz: f64,
}

impl Default for SupervisorSection {
    fn default() -> Self {
        Self {
            beta_rad: 0.01,
            gamma: 0.5,
            mu_nm: 0.5,
            torque_limit_nm: 100.0,
            direction_signal: DirectionSignal::Load,
            direction_hysteresis: 0.05,
            direction_bandwidth_rad_s: 10.0,
            velocity_filter_hz: 0.0,
        }
    }
}

/// `[estimator]`: the online gap estimate (module `gap`), prior and noise.
///
/// * `prior_sigma_ratio` = 0.1: the nominal half gap is trusted to ±10 % (1σ) before the
///   first contact; the paper's own variations (0.08, 0.12) are 2σ.
/// * `offset_prior_sigma_rad` = 0.5 mrad: how well the two encoders' zeros agree. The
///   simulator's agree exactly; on hardware set it to what the assembly guarantees. A
///   small value lets a gap learnt on one flank predict the other.
/// * `measurement_sigma_rad` = 0.1 mrad: one contact sample's error beyond encoder ring
///   (model error of the twist term T̂s/k: 0.5 N·m of T̂s error is 0.1 mrad at k = 5000).
/// * `wear_walk_rad_per_sqrt_s` = 50 µrad/√s: the random walk that lets â move at all.
///   At one sample a tick the filter's gain on a is then ≈ √(Q/R) ≈ 0.016: it averages
///   ≈ 60 samples, and alone it would follow a gap drifting at 2.4 mrad/s (0.1 → 0.13 over
///   12.5 s) with a lag of ≈ 0.15 mrad — and freeze it through every reversal, where no
///   flank is pressed (measured: 1.7 mrad behind at the next landing, which met the flank
///   past its band at the search speed).
/// * `wear_rate_prior_sigma_rad_per_s` = 5 mrad/s, `wear_rate_walk_rad_per_s_per_sqrt_s` =
///   0.1 mrad/s/√s: the wear rate ȧ is a state of its own, so a steady drift is followed
///   without lag and carried across the reversals (measured: â = 0.12999 at the end of
///   0.1 → 0.13); the prior admits twice the issue's drift rate.
/// * `settle_s` = 50 ms after each landing is ring-down and not used (two periods of the
///   41 Hz contact resonance, the contact loop's damping having taken most of it by then).
/// * `min_press_nm` = 0.1 N·m: the motor must press the flank by a fifth of the load's
///   friction torque at peak speed for the teeth to count as closed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSection {
    /// σ of the prior on a, as a fraction of the nominal `model.backlash_rad`.
    pub prior_sigma_ratio: f64,
    /// σ of the prior on the encoder offset δ0, rad.
    pub offset_prior_sigma_rad: f64,
    /// σ of one confirmed-contact sample, rad.
    pub measurement_sigma_rad: f64,
    /// Random walk of a, rad/√s: how fast wear may move the gap.
    pub wear_walk_rad_per_sqrt_s: f64,
    /// Random walk of δ0, rad/√s.
    pub offset_walk_rad_per_sqrt_s: f64,
    /// σ of the prior on the wear rate ȧ, rad/s.
    pub wear_rate_prior_sigma_rad_per_s: f64,
    /// Random walk of the wear rate, rad/s/√s.
    pub wear_rate_walk_rad_per_s_per_sqrt_s: f64,
    /// Ring-down time skipped after each landing, s.
    pub settle_s: f64,
    /// Least torque pressing the flank for a sample to count, N·m.
    pub min_press_nm: f64,
    /// σ of a landing's contact point, fused at once, rad.
    pub impact_sigma_rad: f64,
    /// Plausible range of â: [nominal/f, nominal·f]; outside it the estimate falls back
    /// to the nominal prior with an event.
    pub plausible_factor: f64,
}

impl Default for EstimatorSection {
    fn default() -> Self {
        Self {
            prior_sigma_ratio: 0.1,
            offset_prior_sigma_rad: 5e-4,
            measurement_sigma_rad: 1e-4,
            wear_walk_rad_per_sqrt_s: 5e-5,
            offset_walk_rad_per_sqrt_s: 1e-6,
            wear_rate_prior_sigma_rad_per_s: 5e-3,
            wear_rate_walk_rad_per_s_per_sqrt_s: 1e-4,
            settle_s: 0.05,
            min_press_nm: 0.1,
            impact_sigma_rad: 1e-3,
            plausible_factor: 10.0,
        }
    }
}

impl EstimatorSection {
    fn validate(&self) -> Result<(), ConfigError> {
        for (k, v) in [
            ("estimator.prior_sigma_ratio", self.prior_sigma_ratio),
            ("estimator.offset_prior_sigma_rad", self.offset_prior_sigma_rad),
            ("estimator.measurement_sigma_rad", self.measurement_sigma_rad),
            ("estimator.impact_sigma_rad", self.impact_sigma_rad),
        ] {
            positive(k, v)?;
        }
        for (k, v) in [
            ("estimator.wear_walk_rad_per_sqrt_s", self.wear_walk_rad_per_sqrt_s),
            ("estimator.offset_walk_rad_per_sqrt_s", self.offset_walk_rad_per_sqrt_s),
            ("estimator.wear_rate_prior_sigma_rad_per_s", self.wear_rate_prior_sigma_rad_per_s),
            (
                "estimator.wear_rate_walk_rad_per_s_per_sqrt_s",
                self.wear_rate_walk_rad_per_s_per_sqrt_s,
            ),
            ("estimator.settle_s", self.settle_s),
            ("estimator.min_press_nm", self.min_press_nm),
        ] {
            non_negative(k, v)?;
        }
        if !(self.plausible_factor.is_finite() && self.plausible_factor > 1.0) {
            return Err(ConfigError::value(
                "estimator.plausible_factor",
                self.plausible_factor,
                "must be a finite number > 1",
            ));
        }
        Ok(())
    }
}

/// `[adaptive]`: the `adaptive` strategy's traversal (module `landing`) and its contact
/// test.
///
/// * `budget_nm` = 95 N·m of the 100 N·m limit: A = 679 rad/s², the whole 0.2 rad gap
///   in ≥ 2·√(0.2/A) = 34 ms (the bang-bang bound); the last 5 N·m are the motor's own
///   friction (cm·ωm at the 11 rad/s peak is 3.3 N·m) and the load-decay term, so the
///   clamp at the limit never cuts the planned acceleration.
/// * `braking_share` = 0.85: the braking curve plans with 85 % of the budget, the rest is
///   authority to correct what the model misses; at 1.0 nothing is left and a braking
///   that falls short cannot be caught. Costs 4 % on the bound (√((1 + 1/0.85)/2)).
/// * `landing_speed_rad_s` = 0.02 rad/s: the creep speed the motor meets the flank with,
///   a fraction of the 0.05 rad/s target for mean impact speed. 0.03–0.04 rad/s cut 2 ms
///   off a traversal but bounced the motor off the flank at the nominal 0.16 Hz (max
///   impacts 0.36 rad/s after the landing, when the load's need is near zero).
/// * `landing_margin_rad` = 0.1 mrad: the creep distance before the estimated flank when
///   the estimate is certain, 5 ms at the creep speed: the deadbeat law puts the motor
///   on the creep speed at the margin to within a tick, so the margin only has to cover
///   the model's error over a few ticks (0.5 mrad cost 20 ms a traversal).
/// * `margin_sigmas` = 3, `max_margin_rad` = 5 mrad: the landing band is ±3σ of the
///   flank's estimate, at most ±5 mrad (so a first traversal with the 10 % prior creeps
///   0.25 s, not seconds).
/// * `max_creep_s` = 50 ms: the longest creep through the band; a wide band (the 10 %
///   prior before the first contact: ±5 mrad) is crossed at up to 0.22 rad/s instead.
/// * `search_speed_rad_s` = 0.1 rad/s, `search_accel_rad_s2` = 2 rad/s²: past the band
///   without contact the gap is larger than believed; the motor searches on at 0.1 rad/s,
///   faster the farther it goes (√(v_s² + 2·A_s·d) at d past the band: 0.2 rad/s 7 mrad
///   past, 0.64 rad/s 0.1 rad past). At a constant 0.1 rad/s a gap twice the prior took
///   1 s to find, longer than a reversal of a 1 Hz reference: the load never moved.
/// * `speed_gain_per_s` = 200 1/s: the relative-speed servo, 0.2 per tick, well inside
///   the stability bound set by the 1.5-tick delay of encoder differencing, and faster
///   than the approach it tracks.
/// * `contact_torque_nm` = 0.3 N·m: the shaft torque estimate that signals contact,
///   reached 3 ms after a 0.02 rad/s landing (k·v_c = 100 N·m/s); never below 6× the
///   estimate's own noise, measured in flight (quantised encoders), and before that noise
///   is known only a hit above half the budget counts. 0.5 N·m cost 5 ms a traversal.
/// * `landing_hold_s` = 0.2 s, `landing_hysteresis_nm` = 0.3 N·m: a traversal under way
///   or just landed turns back only on a need of 0.3 N·m (the load's friction torque at
///   0.6 rad/s). A landing kicks the load's speed by a few 0.01 rad/s, which the
///   direction signal's speed term (Jl·2ωb = 3.2 N·m·s/rad) reads as 0.1–0.2 N·m, and
///   the contact loop's recovery after a long traversal overshoots by a few mrad (16 N·m
///   per rad in the error term); at the default 0.05 N·m either sent the motor back across
///   the gap two or three times per reversal. 0.15 s is the shortest hold that crosses
///   once per reversal on every gap from 0.05 to 0.2 rad; 0.2 s leaves a margin, and at
///   1 Hz the reference's own need passes 0.3 N·m within 8 ms of changing sign.
/// * `shaft_torque_walk_nm_per_sqrt_s` = 0 (off): > 0 filters T̂s of quantised or noisy
///   encoders on the motor (`control::observe::ShaftObserver`; ≈ 0.7 N·m of noise with
///   17-bit encoders and 2e-5 rad, against ≈ 9 N·m of the second difference), so the
///   contact test fires at 4–7 N·m instead of 20–50 and a landing is confirmed by torque
///   rather than by the stall test. Opt-in: at 30 N·m/√s the drive scenario lands at
///   0.036 rad/s instead of 0.106 and 46 of 48 noisy cells at ≤ 0.05 (median 0.011,
///   against 9 of 48 and 0.057), but 4 cells land at 0.11–1.2 rad/s, where the faster
///   landings meet a flank the gap estimate places a fraction of a mrad too far with too
///   small a σ (docs/results.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveSection {
    /// Torque budget of the traversal, N·m.
    pub budget_nm: f64,
    /// Creep (landing) speed, rad/s.
    pub landing_speed_rad_s: f64,
    /// Creep distance before the estimated flank, rad.
    pub landing_margin_rad: f64,
    /// Half width of the landing band in σ of the flank estimate.
    pub margin_sigmas: f64,
    /// Largest half width of the landing band, rad.
    pub max_margin_rad: f64,
    /// Longest creep through the landing band, s: a wide band (an unlearnt gap) is
    /// crossed faster than the creep speed.
    pub max_creep_s: f64,
    /// Speed past the band without contact, rad/s.
    pub search_speed_rad_s: f64,
    /// How fast the search past the band speeds up with the distance, rad/s².
    pub search_accel_rad_s2: f64,
    /// Share of the budget the braking curve plans with; the rest corrects what the
    /// model misses.
    pub braking_share: f64,
    /// Kv of the relative-speed servo, 1/s.
    pub speed_gain_per_s: f64,
    /// Shaft-torque estimate that signals contact, N·m.
    pub contact_torque_nm: f64,
    /// Time after a landing during which the direction signal must exceed
    /// `landing_hysteresis_nm` to send the motor back across the gap, s.
    pub landing_hold_s: f64,
    /// The direction hysteresis during `landing_hold_s`, N·m.
    pub landing_hysteresis_nm: f64,
    /// σ of the torque the model does not know on each body, N·m: how far the observer
    /// of quantised or noisy encoders trusts its model over a reading
    /// (`control::observe`).
    pub observer_torque_sigma_nm: f64,
    /// How fast the filtered shaft torque of quantised or noisy encoders may change, a
    /// random walk, N·m/√s; 0 takes the second difference of the readings instead
    /// (`control::observe::ShaftObserver`).
    pub shaft_torque_walk_nm_per_sqrt_s: f64,
}

impl Default for AdaptiveSection {
    fn default() -> Self {
        Self {
            budget_nm: 95.0,
            landing_speed_rad_s: 0.02,
            landing_margin_rad: 1e-4,
            margin_sigmas: 3.0,
            max_margin_rad: 5e-3,
            max_creep_s: 0.05,
            search_speed_rad_s: 0.1,
            search_accel_rad_s2: 2.0,
            braking_share: 0.85,
            speed_gain_per_s: 200.0,
            contact_torque_nm: 0.3,
            landing_hold_s: 0.2,
            landing_hysteresis_nm: 0.3,
            observer_torque_sigma_nm: 1.0,
            shaft_torque_walk_nm_per_sqrt_s: 0.0,
        }
    }
}

impl AdaptiveSection {
    fn validate(&self) -> Result<(), ConfigError> {
        for (k, v) in [
            ("adaptive.budget_nm", self.budget_nm),
            ("adaptive.landing_speed_rad_s", self.landing_speed_rad_s),
            ("adaptive.search_speed_rad_s", self.search_speed_rad_s),
            ("adaptive.speed_gain_per_s", self.speed_gain_per_s),
            ("adaptive.max_creep_s", self.max_creep_s),
            ("adaptive.contact_torque_nm", self.contact_torque_nm),
            ("adaptive.observer_torque_sigma_nm", self.observer_torque_sigma_nm),
        ] {
            positive(k, v)?;
        }
        for (k, v) in [
            ("adaptive.landing_margin_rad", self.landing_margin_rad),
            ("adaptive.search_accel_rad_s2", self.search_accel_rad_s2),
            ("adaptive.landing_hold_s", self.landing_hold_s),
            ("adaptive.landing_hysteresis_nm", self.landing_hysteresis_nm),
            ("adaptive.margin_sigmas", self.margin_sigmas),
            ("adaptive.max_margin_rad", self.max_margin_rad),
            ("adaptive.shaft_torque_walk_nm_per_sqrt_s", self.shaft_torque_walk_nm_per_sqrt_s),
        ] {
            non_negative(k, v)?;
        }
        let share = self.braking_share;
        if !(share.is_finite() && share > 0.0 && share <= 1.0) {
            return Err(ConfigError::value(
                "adaptive.braking_share",
                share,
                "must be in (0, 1]: the braking curve plans with that share of the budget",
            ));
        }
        Ok(())
    }
}

/// `[watchdog]`: what the plant applies when a command misses its deadline (module
/// `watchdog`; the same in the simulator's miss injection).
///
/// * `hold_s` = 50 ms: a command given in contact is held this long. The load's need
///   changes slowly (the nominal sine's by 0.06 N·m in 50 ms, the 1 Hz one's by 5 N·m),
///   so the held torque keeps the load carried through the bursts this VM produces (up
///   to 72 ticks measured); stepping to zero after 3 ticks, as before, dropped the load
///   into the gap on every burst. Long enough for a stall, short enough that a lost
///   supervisor's last torque does not drive the load far (5 N·m for 50 ms moves the
///   drive 21 mrad).
/// * `ramp_s` = 50 ms: then the contact torque ramps to zero over two periods of the
///   41 Hz contact resonance, so the shaft unloads without ringing.
/// * `traversal_hold_s` = 3 ms: a command given in a traversal is a step of the budget
///   plan: 95 N·m held for 3 ms adds A·t = 2 rad/s of relative speed nobody planned,
///   about what the plan's 15 % braking reserve sheds over the rest of a traversal; then
///   zero at once (ramping a budget torque would keep accelerating the motor).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchdogSection {
    /// How long a command given in contact is held, s.
    pub hold_s: f64,
    /// How long a contact command then takes to ramp to zero, s (0: step to zero).
    pub ramp_s: f64,
    /// How long a command given in a traversal is held before zero, s.
    pub traversal_hold_s: f64,
}

impl Default for WatchdogSection {
    fn default() -> Self {
        Self { hold_s: 0.05, ramp_s: 0.05, traversal_hold_s: 0.003 }
    }
}

/// `[inverse]`: the industrial baseline's reversal offset.
///
/// `ramp_s` is the time over which the set-point shift goes from −a to +a when the
/// commanded direction reverses. The shift drives the motor across the gap at about
/// 2a/ramp_s (4 rad/s at the default 0.05 s and a = 0.1 rad) with the contact
/// controller alone, which does not brake before the flank: a shorter ramp crosses
/// faster and lands harder, a longer one lands softer and leaves the load behind the
/// reference longer. 50 ms is the order machine-tool controllers use for their
/// reversal compensation ramps and about the time the gap takes at the torque budget.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InverseSection {
    /// Time of the −a → +a ramp of the set-point shift, s.
    pub ramp_s: f64,
}

impl Default for InverseSection {
    fn default() -> Self {
        Self { ramp_s: 0.05 }
    }
}

/// Control laws a controller-proc can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LawKind {
    /// Contact slot: the Bode-designed linear controller (§3.2).
    Linear,
    /// Backlash slot: the paper's compensator, eqs. (9)–(16).
    Paper,
    /// Contact slot: the linear controller with its integrator frozen outside contact;
    /// backlash slot: proportional only (the paper's reference \[3\]).
    PiP,
    /// Backlash slot: no compensation, the contact controller acts in every mode (Fig. 5).
    None,
    /// Backlash slot: the project's own strategy — the paper's switching driven by the
    /// online gap estimate, with a soft-landing traversal (`landing`).
    Adaptive,
    /// Contact slot: the industrial baseline — the linear controller on the motor-side
    /// load position θm − σ·a, σ ramped to the commanded direction at every reversal
    /// (`control::ReversalOffset`).
    Inverse,
}

impl crate::wire::fields::WireCode for crate::wire::LawCode {
    fn code_name(raw: u64) -> Option<&'static str> {
        if raw == 0 {
            return Some("none-yet");
        }
        u8::try_from(raw).ok().and_then(LawKind::from_code).map(LawKind::name)
    }
}

impl LawKind {
    /// Every law, in wire-code order.
    pub const ALL: [LawKind; 6] = [
        LawKind::Linear,
        LawKind::Paper,
        LawKind::PiP,
        LawKind::None,
        LawKind::Adaptive,
        LawKind::Inverse,
    ];

    /// The law of a wire code, `None` for a code this build does not know.
    pub fn from_code(code: u8) -> Option<LawKind> {
        LawKind::ALL.into_iter().find(|l| l.code() == code)
    }

    /// The name of a wire code, `?` for a code this build does not know.
    pub fn name_of(code: u8) -> &'static str {
        LawKind::from_code(code).map_or("?", LawKind::name)
    }

    /// Wire code of the law.
    pub fn code(self) -> u8 {
        match self {
            LawKind::Linear => 1,
            LawKind::Paper => 2,
            LawKind::PiP => 3,
            LawKind::None => 4,
            LawKind::Adaptive => 5,
            LawKind::Inverse => 6,
        }
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            LawKind::Linear => "linear",
            LawKind::Paper => "paper",
            LawKind::PiP => "pi-p",
            LawKind::None => "none",
            LawKind::Adaptive => "adaptive",
            LawKind::Inverse => "inverse",
        }
    }

    /// Parses a command-line name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "linear" => LawKind::Linear,
            "paper" => LawKind::Paper,
            "pi-p" => LawKind::PiP,
            "none" => LawKind::None,
            "adaptive" => LawKind::Adaptive,
            "inverse" => LawKind::Inverse,
            _ => return None,
        })
    }
}

/// `[laws]`: the law in each slot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LawsSection {
    /// Contact slot law: `linear`, `pi-p` or `inverse`.
    pub contact: LawKind,
    /// Backlash slot law: `paper`, `adaptive`, `pi-p` or `none`.
    pub backlash: LawKind,
}

impl Default for LawsSection {
    /// The project's own strategy, `adaptive`: it lands softly on every gap the paper's
    /// fixed-gap strategy misses (docs/results.md, "Unknown backlash"); `paper` stays one flag away.
    fn default() -> Self {
        Self { contact: LawKind::Linear, backlash: LawKind::Adaptive }
    }
}

/// The whole run configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `[timing]`.
    pub timing: Timing,
    /// `[plant]`.
    pub plant: PlantSection,
    /// `[model]`.
    pub model: ModelSection,
    /// `[reference]`.
    pub reference: ReferenceSection,
    /// `[contact]`.
    pub contact: ContactDesignSpec,
    /// `[compensator]`.
    pub compensator: CompensatorGains,
    /// `[supervisor]`.
    pub supervisor: SupervisorSection,
    /// `[laws]`.
    pub laws: LawsSection,
    /// `[estimator]`.
    pub estimator: EstimatorSection,
    /// `[adaptive]`.
    pub adaptive: AdaptiveSection,
    /// `[inverse]`.
    pub inverse: InverseSection,
    /// `[watchdog]`.
    pub watchdog: WatchdogSection,
}

fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() { Ok(()) } else { Err(ConfigError::value(key, v, "must be a finite number")) }
}

fn positive(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::value(key, v, "must be a finite number > 0"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::value(key, v, "must be a finite number >= 0"))
    }
}

impl Config {
    /// Parses TOML text; `origin` names the source in error messages.
    pub fn from_toml(text: &str, origin: &str) -> Result<Config, ConfigError> {
        // toml's message quotes the offending line: each of its lines is clipped.
        toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.into(),
            message: e
                .to_string()
                .lines()
                .map(crate::files::clipped)
                .collect::<Vec<_>>()
                .join("\n"),
        })
    }

    /// Reads and parses a TOML file (not yet validated: flags may still override it).
    pub fn from_file(path: &Path) -> Result<Config, ConfigError> {
        let text = crate::files::read_limited(path, crate::files::MAX_CONFIG_BYTES)
            .map_err(|source| ConfigError::Read { path: path.to_path_buf(), source })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// The resolved configuration as TOML (exact: floats print in shortest round-trip form).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise config: {e}\n"))
    }

    /// `[timing]`: the period and the run's length in ticks.
    fn validate_timing(&self) -> Result<(), ConfigError> {
        let t = &self.timing;
        positive("timing.period_s", t.period_s)?;
        if t.period_s > 0.1 {
            return Err(ConfigError::value("timing.period_s", t.period_s, "must be at most 0.1 s"));
        }
        non_negative("timing.duration_s", t.duration_s)?;
        if t.duration_s > 0.0 {
            let ticks = t.duration_s / t.period_s;
            if !(0.5..=MAX_TICKS as f64).contains(&ticks) {
                return Err(ConfigError::value(
                    "timing.duration_s",
                    t.duration_s,
                    &format!(
                        "must give between 1 and {MAX_TICKS} ticks of {} s (0 = endless)",
                        t.period_s
                    ),
                ));
            }
        }
        Ok(())
    }

    /// `[plant]` and the model's half gap.
    fn validate_plant(&self) -> Result<(), ConfigError> {
        let t = &self.timing;
        let p = &self.plant;
        self.plant
            .params()
            .validate()
            .map_err(|e| ConfigError::value(&format!("plant.{}", e.name), e.value, e.reason))?;
        if p.substeps == 0 || p.substeps > 4096 {
            return Err(ConfigError::value("plant.substeps", p.substeps, "must be in 1..=4096"));
        }
        if p.encoder_counts_per_rev == 1 {
            return Err(ConfigError::value(
                "plant.encoder_counts_per_rev",
                1,
                "must be 0 (ideal) or at least 2",
            ));
        }
        if !(p.encoder_noise_rad.is_finite()
            && (0.0..=MAX_ENCODER_NOISE_RAD).contains(&p.encoder_noise_rad))
        {
            return Err(ConfigError::value(
                "plant.encoder_noise_rad",
                p.encoder_noise_rad,
                &format!("must be a finite RMS from 0 to {MAX_ENCODER_NOISE_RAD} rad"),
            ));
        }
        if p.sensor_delay_ticks > MAX_SENSOR_DELAY_TICKS {
            return Err(ConfigError::value(
                "plant.sensor_delay_ticks",
                p.sensor_delay_ticks,
                &format!("must be 0 to {MAX_SENSOR_DELAY_TICKS} ticks"),
            ));
        }
        if p.backlash_rad <= 0.0 {
            return Err(ConfigError::value(
                "plant.backlash_rad",
                p.backlash_rad,
                "must be a finite number > 0 (the half gap)",
            ));
        }
        if let Some(to) = p.backlash_drift_to_rad {
            positive("plant.backlash_drift_to_rad", to)?;
            if t.duration_s == 0.0 {
                return Err(ConfigError::value(
                    "plant.backlash_drift_to_rad",
                    to,
                    "a drift runs over the run's duration; give a finite timing.duration_s",
                ));
            }
        }
        positive("model.backlash_rad", self.model.backlash_rad)?;
        self.model_params()
            .validate()
            .map_err(|e| ConfigError::value(&format!("model.{}", e.name), e.value, e.reason))?;
        if let Some(d) = self.model.sensor_delay_ticks
            && d > MAX_SENSOR_DELAY_TICKS
        {
            return Err(ConfigError::value(
                "model.sensor_delay_ticks",
                d,
                &format!("must be 0 to {MAX_SENSOR_DELAY_TICKS} ticks"),
            ));
        }
        if self.model.encoder_counts_per_rev == Some(1) {
            return Err(ConfigError::value(
                "model.encoder_counts_per_rev",
                1,
                "must be 0 (ideal) or at least 2",
            ));
        }
        if let Some(n) = self.model.encoder_noise_rad
            && !(n.is_finite() && (0.0..=MAX_ENCODER_NOISE_RAD).contains(&n))
        {
            return Err(ConfigError::value(
                "model.encoder_noise_rad",
                n,
                &format!("must be a finite RMS from 0 to {MAX_ENCODER_NOISE_RAD} rad"),
            ));
        }
        for (k, v) in [
            ("plant.backlash_rad", p.backlash_rad),
            ("plant.backlash_drift_to_rad", p.backlash_drift_to_rad.unwrap_or(0.0)),
            ("model.backlash_rad", self.model.backlash_rad),
        ] {
            at_most(k, v, MAX_HALF_GAP_RAD, "rad")?;
        }
        Ok(())
    }

    /// `[reference]`: finite angles, the signal's frequencies, below Nyquist.
    fn validate_reference(&self) -> Result<(), ConfigError> {
        let t = &self.timing;
        let r = &self.reference;
        for (k, v) in [
            ("reference.amplitude_rad", r.amplitude_rad),
            ("reference.phase_rad", r.phase_rad),
            ("reference.offset_rad", r.offset_rad),
            ("reference.start_s", r.start_s),
        ] {
            finite(k, v)?;
        }
        at_most("reference.amplitude_rad", r.amplitude_rad, MAX_REFERENCE_RAD, "rad")?;
        at_most("reference.offset_rad", r.offset_rad, MAX_REFERENCE_RAD, "rad")?;
        match r.signal {
            SignalKind::Sine | SignalKind::Square | SignalKind::Triangle => {
                positive("reference.frequency_hz", r.frequency_hz)?
            }
            SignalKind::Chirp => {
                positive("reference.chirp_start_hz", r.chirp_start_hz)?;
                positive("reference.chirp_end_hz", r.chirp_end_hz)?;
                positive("reference.sweep_s", r.sweep_s)?;
            }
            SignalKind::Step | SignalKind::File => {}
        }
        let nyquist = 0.5 / t.period_s;
        if r.periodic_frequency_hz().is_some() && r.frequency_hz >= nyquist {
            return Err(ConfigError::value(
                "reference.frequency_hz",
                r.frequency_hz,
                &format!("must be below the Nyquist frequency {nyquist} Hz"),
            ));
        }
        Ok(())
    }

    /// `[compensator]`: the gains of eqs. (9)–(15).
    fn validate_compensator(&self) -> Result<(), ConfigError> {
        let c = &self.compensator;
        for (k, v) in [
            ("compensator.k1", c.k1),
            ("compensator.k3", c.k3),
            ("compensator.kp", c.kp),
            ("compensator.kd4", c.kd4),
            ("compensator.alpha", c.alpha),
            ("compensator.k5", c.k5),
        ] {
            non_negative(k, v)?;
        }
        if !(c.k2.is_finite() && (0.0..=1.0).contains(&c.k2)) {
            return Err(ConfigError::value("compensator.k2", c.k2, "must be in [0, 1]"));
        }
        Ok(())
    }

    /// `[supervisor]` (its thresholds against the nominal gap) and `[laws]`.
    fn validate_supervisor(&self) -> Result<(), ConfigError> {
        let s = &self.supervisor;
        let a = self.model.backlash_rad;
        if !(s.beta_rad.is_finite() && s.beta_rad >= 0.0 && s.beta_rad <= 2.0 * a) {
            return Err(ConfigError::value(
                "supervisor.beta_rad",
                s.beta_rad,
                &format!("must be in [0, 2a] = [0, {}]", 2.0 * a),
            ));
        }
        if !(s.gamma.is_finite() && s.gamma > 0.0 && s.gamma < 1.0) {
            return Err(ConfigError::value("supervisor.gamma", s.gamma, "must be in (0, 1)"));
        }
        positive("supervisor.mu_nm", s.mu_nm)?;
        positive("supervisor.torque_limit_nm", s.torque_limit_nm)?;
        at_most("supervisor.torque_limit_nm", s.torque_limit_nm, MAX_TORQUE_LIMIT_NM, "N·m")?;
        non_negative("supervisor.direction_hysteresis", s.direction_hysteresis)?;
        non_negative("supervisor.velocity_filter_hz", s.velocity_filter_hz)?;
        if !matches!(self.laws.contact, LawKind::Linear | LawKind::PiP | LawKind::Inverse) {
            return Err(ConfigError::value(
                "laws.contact",
                self.laws.contact.name(),
                "the contact slot runs `linear`, `pi-p` or `inverse`",
            ));
        }
        if !matches!(
            self.laws.backlash,
            LawKind::Paper | LawKind::Adaptive | LawKind::PiP | LawKind::None
        ) {
            return Err(ConfigError::value(
                "laws.backlash",
                self.laws.backlash.name(),
                "the backlash slot runs `paper`, `adaptive`, `pi-p` or `none`",
            ));
        }
        Ok(())
    }

    /// Checks every value's range; the error names the key and the value. Whether the
    /// contact design can be made is `control::validate`'s part (a layer above).
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.validate_timing()?;
        self.validate_plant()?;
        self.validate_reference()?;
        self.validate_compensator()?;
        self.validate_supervisor()?;
        self.estimator.validate()?;
        self.adaptive.validate()?;
        positive("inverse.ramp_s", self.inverse.ramp_s)?;
        non_negative("watchdog.hold_s", self.watchdog.hold_s)?;
        non_negative("watchdog.ramp_s", self.watchdog.ramp_s)?;
        non_negative("watchdog.traversal_hold_s", self.watchdog.traversal_hold_s)?;
        self.reference.signal()?;
        Ok(())
    }

    /// The drive as the controllers know it: `[model]`'s values, each one left out taken
    /// from `[plant]` (the paper treats only the gap as unknown), with the nominal half gap.
    pub fn model_params(&self) -> PlantParams {
        let (m, p) = (&self.model, self.plant.params());
        PlantParams {
            jm: m.inertia_motor_kgm2.unwrap_or(p.jm),
            cm: m.friction_motor_nms_per_rad.unwrap_or(p.cm),
            jl: m.inertia_load_kgm2.unwrap_or(p.jl),
            cl: m.friction_load_nms_per_rad.unwrap_or(p.cl),
            k: m.stiffness_nm_per_rad.unwrap_or(p.k),
            c: m.damping_nms_per_rad.unwrap_or(p.c),
            a: m.backlash_rad,
            fcm: m.coulomb_motor_nm.unwrap_or(p.fcm),
            fcl: m.coulomb_load_nm.unwrap_or(p.fcl),
        }
    }

    /// The sensor delay the controllers assume, ticks: `[model]`'s, else the plant's.
    pub fn model_delay_ticks(&self) -> u32 {
        self.model.sensor_delay_ticks.unwrap_or(self.plant.sensor_delay_ticks)
    }

    /// The encoders the controllers assume: counts per revolution (0 = ideal) and the RMS
    /// noise of a reading, rad; `[model]`'s, else the plant's.
    pub fn model_encoders(&self) -> (u64, f64) {
        let (m, p) = (&self.model, &self.plant);
        (
            m.encoder_counts_per_rev.unwrap_or(p.encoder_counts_per_rev),
            m.encoder_noise_rad.unwrap_or(p.encoder_noise_rad),
        )
    }
}

/// The compensation variants of docs/architecture.md §5.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compensation {
    /// Contact controller in every mode (Fig. 5).
    None,
    /// The paper's switching strategy.
    Paper,
    /// PI in contact, P in the gap (reference \[3\]).
    PiP,
    /// The project's own: the switching strategy on the online gap estimate, with a
    /// soft-landing traversal.
    Adaptive,
    /// The industrial baseline: the reversal offset of a machine tool's axis, the
    /// contact controller in every mode.
    Inverse,
}

impl Compensation {
    /// Every kind, in the order tables list them.
    pub const ALL: [Compensation; 5] = [
        Compensation::None,
        Compensation::PiP,
        Compensation::Inverse,
        Compensation::Paper,
        Compensation::Adaptive,
    ];

    /// The names `parse` accepts, for messages.
    pub const NAMES: &'static str = "none, pi-p, inverse, paper, adaptive";

    /// Parses `none|pi-p|inverse|paper|adaptive`.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "none" => Compensation::None,
            "paper" => Compensation::Paper,
            "pi-p" => Compensation::PiP,
            "adaptive" => Compensation::Adaptive,
            "inverse" => Compensation::Inverse,
            _ => return None,
        })
    }

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Compensation::None => "none",
            Compensation::Paper => "paper",
            Compensation::PiP => "pi-p",
            Compensation::Adaptive => "adaptive",
            Compensation::Inverse => "inverse",
        }
    }

    /// The laws in each slot for this variant.
    pub fn laws(self) -> LawsSection {
        match self {
            Compensation::None => LawsSection { contact: LawKind::Linear, backlash: LawKind::None },
            Compensation::Paper => {
                LawsSection { contact: LawKind::Linear, backlash: LawKind::Paper }
            }
            Compensation::PiP => LawsSection { contact: LawKind::PiP, backlash: LawKind::PiP },
            Compensation::Adaptive => {
                LawsSection { contact: LawKind::Linear, backlash: LawKind::Adaptive }
            }
            Compensation::Inverse => {
                LawsSection { contact: LawKind::Inverse, backlash: LawKind::None }
            }
        }
    }
}

/// Names of the standard scenarios.
pub const SCENARIOS: [&str; 2] = ["nominal", "drive"];

/// `drive`: the nominal run on a drive as real servo drives are. The bus reports the angles
/// 2 ticks late (EtherCAT drives in cyclic synchronous torque mode report 2–4 cycles
/// after the command), 17-bit encoders with 2e-5 rad of noise, 1 N·m of Coulomb friction
/// on the load, and a load 1.5× heavier than the model believes (a payload). The model is
/// told the delay and the resolution, not the friction or the payload.
fn drive() -> Config {
    let mut cfg = Config::default();
    let p = cfg.plant;
    cfg.plant.sensor_delay_ticks = 2;
    cfg.plant.encoder_counts_per_rev = 1 << 17;
    cfg.plant.encoder_noise_rad = 2e-5;
    cfg.plant.coulomb_load_nm = 1.0;
    cfg.plant.inertia_load_kgm2 = 1.5 * p.inertia_load_kgm2;
    cfg.model.inertia_load_kgm2 = Some(p.inertia_load_kgm2);
    cfg.model.coulomb_load_nm = Some(0.0);
    cfg
}

/// The configuration of a standard scenario: `nominal` is the paper's Fig. 4/6 run —
/// sine 1 rad at 0.16 Hz for 12.5 s, true backlash 0.1 rad, 1 ms — with the default
/// `adaptive` compensation (the figures set `paper` explicitly); `drive` is it on a realistic servo drive.
pub fn scenario(name: &str) -> Result<Config, ConfigError> {
    match name {
        "nominal" => Ok(Config::default()),
        "drive" => Ok(drive()),
        other => Err(ConfigError::value(
            "scenario",
            format!("{other:?}"),
            &format!("unknown scenario; known: {}", SCENARIOS.join(", ")),
        )),
    }
}

/// Resolves a run configuration the way every command does: the `--config` file if
/// given (missing keys take the defaults), otherwise the standard `scenario` (default
/// `nominal`); then the command-line overrides; then validation.
pub fn resolve(
    path: Option<&Path>,
    scenario_name: Option<&str>,
    overrides: &Overrides,
) -> Result<Config, ConfigError> {
    let mut cfg = match path {
        Some(p) => Config::from_file(p)?,
        None => scenario(scenario_name.unwrap_or("nominal"))?,
    };
    if let (Some(p), Some(name)) = (path, scenario_name) {
        scenario(name)?; // still reject an unknown name
        // The file replaces the scenario's settings: any but the defaults' would be lost.
        if name != "nominal" {
            let reason = format!(
                "cannot be combined with --config {}: the file replaces the scenario's settings \
                 (`lashctl scenario --scenario {name}` prints them to start a file from)",
                p.display()
            );
            return Err(ConfigError::value("--scenario", name, &reason));
        }
    }
    overrides.apply(&mut cfg);
    cfg.validate()?;
    Ok(cfg)
}

/// What the contact-mode loop should achieve; the input of the contact design
/// (`control::design::design_contact_controller`).
///
/// In configuration files every field is optional (missing ones take the
/// [`Default`] value) and unknown keys are rejected (docs/architecture.md §6).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ContactDesignSpec {
    /// Gain-crossover frequency ωc, rad/s: where `|L(jω)| = 1`. Sets the bandwidth.
    pub crossover_rad_s: f64,
    /// Phase margin at ωc, degrees, in (0, 90): `180° + arg L(jωc)`.
    pub phase_margin_deg: f64,
    /// ωc/ωi: how far below the crossover the PI zero ωi sits (> 1). The PI costs
    /// `atan(1/ratio)` of phase at ωc.
    pub integral_ratio: f64,
    /// Damping ratio ζz of the notch zeros (≥ 0, < `notch_zeta_pole`). The notch depth at
    /// ωn is ζz/ζp.
    pub notch_zeta_zero: f64,
    /// Damping ratio ζp of the notch poles (> 0). Sets the notch width, and its phase lag
    /// at the crossover (≈ `atan(2ζp·(ωc/ωn))`).
    pub notch_zeta_pole: f64,
    /// Low-pass pole as a multiple of the contact resonance ωn (pole at `ratio·ωn`);
    /// 0 = no low-pass.
    pub lowpass_ratio: f64,
    /// Add the rigid-body reference feedforward (Jm+Jl)·θ̈r + (cm+cl)·θ̇r to the
    /// feedback (a two-degree-of-freedom design; not part of the loop gain).
    pub feedforward: bool,
    /// During the compensator's deceleration (eq. 13) follow the applied torque, so the
    /// return to this controller (eq. 25) is bumpless.
    pub bumpless_return: bool,
}

impl Default for ContactDesignSpec {
    /// The design docs/architecture.md §4 asks for, for the plant of eq. (28):
    ///
    /// * `crossover_rad_s = 30`: docs/architecture.md §4. It is 8.6× below the 259 rad/s resonance, so
    ///   the rigid-body roll-off (−40 dB/decade) buys ≈ 37 dB before the resonance peak
    ///   (+32 dB at ζ ≈ 0.013), and 30× above the 1 rad/s of the nominal 0.16 Hz reference.
    /// * `phase_margin_deg = 50`: the contract asks for ≥ 45°; 5° of head room for
    ///   the plant/model mismatch (step overshoot ≈ 25 % with the PI zero).
    /// * `integral_ratio = 10`: the classic PI placement, a decade below crossover; it
    ///   costs atan(0.1) = 5.7° at ωc. (The PI zero, 3 rad/s, sits next to the rigid-body
    ///   pole, 2.7 rad/s; for the nominal plant the lead zero keeps the low-frequency
    ///   phase above −180°. With both inertias 30 % higher the pole drops to 2.05 rad/s
    ///   and the loop becomes conditionally stable below 1.3 rad/s, where |L| ≈ +42 dB:
    ///   harmless; a ratio ≥ 12 (ωi ≤ 2.5 rad/s) avoids it at the cost of slower integral action.)
    /// * `notch_zeta_pole = 0.7`: a wide notch. A ±30 % stiffness error moves the resonance
    ///   by −16 %…+14 %; there the notch still takes off ≥ 10 dB, which keeps the moved
    ///   peak below −7 dB. The price is ≈ 9° of lag at ωc, which the lead recovers.
    /// * `notch_zeta_zero = 0.05`: depth ζz/ζp = 1/14 (−23 dB) on the nominal resonance, which
    ///   puts the nominal peak near −20 dB; about 4× the plant's own damping, so the bottom
    ///   is broader than the peak it cancels. A deeper notch only helps exactly at ωn.
    /// * `lowpass_ratio = 3`: a pole at 3·ωn ≈ 780 rad/s caps the lead's high-frequency
    ///   gain (encoder noise, torque chatter) and adds roll-off above the resonance for a
    ///   stiffer plant, for ≈ 2° of lag at ωc.
    fn default() -> Self {
        Self {
            crossover_rad_s: 30.0,
            phase_margin_deg: 50.0,
            integral_ratio: 10.0,
            notch_zeta_zero: 0.05,
            notch_zeta_pole: 0.7,
            lowpass_ratio: 3.0,
            feedforward: true,
            bumpless_return: true,
        }
    }
}

/// On the command line under the name it has everywhere else (`--slot`, `--law`).
#[cfg(feature = "clap")]
impl clap::ValueEnum for LawKind {
    fn value_variants<'a>() -> &'a [Self] {
        &LawKind::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_key_left_out_is_the_plants_and_one_given_is_the_controllers_belief() {
        let text = "[plant]\ninertia_load_kgm2 = 0.3\ncoulomb_load_nm = 1.0\n\
                    [model]\nstiffness_nm_per_rad = 4000.0\nsensor_delay_ticks = 2\n";
        let cfg = Config::from_toml(text, "t.toml").unwrap();
        cfg.validate().unwrap();
        let m = cfg.model_params();
        assert_eq!((m.jl, m.fcl, m.k, m.a), (0.3, 1.0, 4000.0, 0.1));
        assert_eq!((cfg.plant.stiffness_nm_per_rad, cfg.model_delay_ticks()), (5000.0, 2));
        assert_eq!(Config::default().model_params(), PlantParams::default());
        // The run file keeps exactly what was given, so it runs the same belief again.
        let back = Config::from_toml(&cfg.to_toml(), "run.toml").unwrap();
        assert_eq!(back, cfg);
        let table: toml::Table = cfg.to_toml().parse().unwrap();
        let mut keys: Vec<&str> =
            table["model"].as_table().unwrap().keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(keys, ["backlash_rad", "sensor_delay_ticks", "stiffness_nm_per_rad"]);
        let bad = Config::from_toml("[model]\ninertia_motor_kgm2 = -1.0\n", "b.toml").unwrap();
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("model.inertia_motor_kgm2") && e.contains("-1"), "{e}");
    }

    #[test]
    fn the_drive_scenario_is_a_realistic_drive_the_model_half_knows() {
        let cfg = scenario("drive").unwrap();
        cfg.validate().unwrap();
        let (p, m) = (cfg.plant, cfg.model_params());
        assert_eq!((p.sensor_delay_ticks, cfg.model_delay_ticks()), (2, 2));
        assert_eq!((p.encoder_counts_per_rev, p.encoder_noise_rad), (131072, 2e-5));
        assert_eq!((p.coulomb_load_nm, m.fcl), (1.0, 0.0));
        assert_eq!(p.inertia_load_kgm2, 1.5 * m.jl);
        assert_eq!(m.jl, PlantParams::default().jl);
    }

    #[test]
    fn the_default_gains_are_the_derived_ones_rounded() {
        let p = PlantParams::default();
        let d = CompensatorGains::derived(p.jm, p.jl, 0.001);
        let r = CompensatorGains::default();
        for (x, y) in [
            (d.k1, r.k1),
            (d.k2, r.k2),
            (d.k3, r.k3),
            (d.kp, r.kp),
            (d.kd4, r.kd4),
            (d.alpha, r.alpha),
            (d.k5, r.k5),
        ] {
            assert!((x - y).abs() <= 1e-3 * x.abs().max(1.0), "derived {x} vs default {y}");
        }
    }

    #[test]
    fn the_commented_default_config_file_is_the_default_configuration() {
        let text = include_str!("../../../config/default.toml");
        let cfg = Config::from_toml(text, "config/default.toml").unwrap();
        assert_eq!(cfg, Config::default());
    }

    #[test]
    fn a_resolved_configuration_round_trips_through_toml_exactly() {
        let mut cfg = Config::default();
        cfg.reference.frequency_hz = 0.1 + 0.2;
        let back = Config::from_toml(&cfg.to_toml(), "x").unwrap();
        assert_eq!(back, cfg);
    }
}
