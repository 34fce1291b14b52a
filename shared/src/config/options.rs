//! The scenario options, declared once ([`options!`]): each option's flag, value, unit,
//! help and its effect on a [`Config`]. Every command that runs or resolves a scenario
//! (`lashctl sim`, `sweep`, `scenario`, `record`, `plant-proc`, the launcher) flattens
//! [`Overrides`] into its command line (with the `clap` feature), and `sweep` varies the
//! same options through [`OPTIONS`], so an option added here reaches all of them.

use std::fmt;
use std::str::FromStr;

use super::{Compensation, Config};

/// One scenario option as a table row: what `sweep` varies and messages list.
#[derive(Debug, Clone, Copy)]
pub struct OptionSpec {
    /// The flag without `--`: `backlash`, `sensor-delay`.
    pub flag: &'static str,
    /// The unit of its values (`rad`, `Hz`, `ticks`).
    pub unit: &'static str,
    /// The help text (the field's doc comment).
    pub help: &'static str,
    /// Whether `lashctl sweep --param` may vary it.
    pub sweep: bool,
    /// Whether its values are whole numbers.
    pub count: bool,
    set: fn(&mut Overrides, &str) -> Result<(), String>,
}

impl OptionSpec {
    /// Sets the option in `o` from its command-line text, as the flag would; the error
    /// says why the text is not a value of the option.
    pub fn set(&self, o: &mut Overrides, text: &str) -> Result<(), String> {
        (self.set)(o, text)
    }

    /// The option of flag `flag` (without `--`).
    pub fn find(flag: &str) -> Option<&'static OptionSpec> {
        OPTIONS.iter().find(|o| o.flag == flag)
    }
}

impl PartialEq for OptionSpec {
    fn eq(&self, other: &Self) -> bool {
        self.flag == other.flag
    }
}

/// A control rate, Hz: a finite number > 0 (the run's period is its inverse).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateHz(pub f64);

impl FromStr for RateHz {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().parse::<f64>() {
            Ok(hz) if hz.is_finite() && hz > 0.0 => Ok(RateHz(hz)),
            _ => Err("must be a finite number of Hz > 0".into()),
        }
    }
}

/// How many times the model's value the plant's is: a finite number from 0.01 to 100.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale(pub f64);

impl FromStr for Scale {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().parse::<f64>() {
            Ok(x) if x.is_finite() && (0.01..=100.0).contains(&x) => Ok(Scale(x)),
            _ => Err("must be a finite factor from 0.01 to 100".into()),
        }
    }
}

impl fmt::Display for Scale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl fmt::Display for RateHz {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl FromStr for Compensation {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Compensation::parse(s).ok_or_else(|| format!("use {}", Compensation::NAMES))
    }
}

#[cfg(feature = "clap")]
impl clap::ValueEnum for Compensation {
    fn value_variants<'a>() -> &'a [Self] {
        &Compensation::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()))
    }
}

/// Declares the scenario options: the [`Overrides`] struct (a clap `Args` with the
/// `clap` feature), its [`Overrides::apply`] and the [`OPTIONS`] table.
macro_rules! options {
    ($(
        $(#[doc = $doc:literal])+
        $field:ident: $ty:ty = $flag:literal, $value_name:literal, $unit:literal,
            sweep $sweep:literal, count $count:literal, |$cfg:ident, $v:ident| $apply:expr;
    )*) => {
        /// The scenario options given on a command line (each `None` when not given),
        /// applied on top of a standard scenario or a `--config` file.
        #[derive(Debug, Clone, Default, PartialEq)]
        #[cfg_attr(feature = "clap", derive(clap::Args))]
        pub struct Overrides {
            $(
                $(#[doc = $doc])+
                #[cfg_attr(
                    feature = "clap",
                    arg(long = $flag, value_name = $value_name, allow_negative_numbers = true)
                )]
                pub $field: Option<$ty>,
            )*
        }

        impl Overrides {
            /// Applies the options given on top of `cfg`.
            pub fn apply(&self, cfg: &mut Config) {
                $(
                    if let Some($v) = self.$field.clone() {
                        let $cfg = &mut *cfg;
                        $apply;
                    }
                )*
            }
        }

        /// Every scenario option, in the order help and messages list them.
        pub const OPTIONS: &[OptionSpec] = &[$(
            OptionSpec {
                flag: $flag,
                unit: $unit,
                help: concat!($($doc),+),
                sweep: $sweep,
                count: $count,
                set: |o, text| {
                    o.$field = Some(text.trim().parse::<$ty>().map_err(|e| e.to_string())?);
                    Ok(())
                },
            },
        )*];
    };
}

options! {
    /// Compensation: `none` (contact controller in every mode), `pi-p` (PI in contact, P in
    /// the gap), `inverse` (the machine-tool baseline: the set-point shifted by ±a at each
    /// reversal of the command), `paper` (the paper's strategy on the fixed nominal gap) or
    /// `adaptive` (the project's own: online gap estimate, soft landing).
    compensation: Compensation = "compensation", "KIND", "", sweep false, count false,
        |cfg, v| cfg.laws = v.laws();
    /// True half gap of the plant, rad, 0 (exclusive) to 1 (the controllers keep assuming
    /// the nominal 0.1).
    backlash_rad: f64 = "backlash", "RAD", "rad", sweep true, count false,
        |cfg, v| cfg.plant.backlash_rad = v;
    /// The true half gap drifts linearly from --backlash to this value over the run, rad
    /// (wear, temperature).
    backlash_drift_to_rad: f64 = "backlash-drift-to", "RAD", "rad", sweep true, count false,
        |cfg, v| cfg.plant.backlash_drift_to_rad = Some(v);
    /// Encoder resolution of both encoders, counts per revolution (0 = ideal; 131072 is
    /// 17 bit).
    encoder_counts: u64 = "encoder-counts", "N", "counts/rev", sweep true, count true,
        |cfg, v| cfg.plant.encoder_counts_per_rev = v;
    /// White noise on both encoder readings, RMS, rad (0 to 0.01; added before
    /// quantisation).
    encoder_noise_rad: f64 = "encoder-noise", "RAD", "rad rms", sweep true, count false,
        |cfg, v| cfg.plant.encoder_noise_rad = v;
    /// Seed of the encoder noise (the same seed, the same readings).
    noise_seed: u64 = "noise-seed", "N", "", sweep false, count true,
        |cfg, v| cfg.plant.encoder_noise_seed = v;
    /// The encoder sample of tick k reports the angles of tick k − d, as a drive bus does
    /// (0 to 1000 ticks).
    sensor_delay_ticks: u32 = "sensor-delay", "TICKS", "ticks", sweep true, count true,
        |cfg, v| cfg.plant.sensor_delay_ticks = v;
    /// The sensor delay the controllers assume, ticks (default: the plant's): what the
    /// adaptive strategy predicts across (0 to 1000).
    model_delay_ticks: u32 = "model-delay", "TICKS", "ticks", sweep true, count true,
        |cfg, v| cfg.model.sensor_delay_ticks = Some(v);
    /// The plant's load inertia is X times the model's: a payload the controllers are not
    /// told of (0.01 to 100).
    load_inertia_scale: Scale = "load-inertia-scale", "X", "×", sweep true, count false,
        |cfg, v| {
            let model = cfg.model.inertia_load_kgm2.unwrap_or(cfg.plant.inertia_load_kgm2);
            cfg.model.inertia_load_kgm2 = Some(model);
            cfg.plant.inertia_load_kgm2 = v.0 * model;
        };
    /// The plant's shaft stiffness is X times the model's (0.01 to 100).
    stiffness_scale: Scale = "stiffness-scale", "X", "×", sweep true, count false,
        |cfg, v| {
            let model = cfg.model.stiffness_nm_per_rad.unwrap_or(cfg.plant.stiffness_nm_per_rad);
            cfg.model.stiffness_nm_per_rad = Some(model);
            cfg.plant.stiffness_nm_per_rad = v.0 * model;
        };
    /// Coulomb friction on the plant's load side, N·m, ≥ 0 (the controllers are not told).
    coulomb_friction_nm: f64 = "coulomb-friction", "NM", "N·m", sweep true, count false,
        |cfg, v| {
            cfg.model.coulomb_load_nm =
                Some(cfg.model.coulomb_load_nm.unwrap_or(cfg.plant.coulomb_load_nm));
            cfg.plant.coulomb_load_nm = v;
        };
    /// Reference frequency, Hz.
    frequency_hz: f64 = "freq", "HZ", "Hz", sweep true, count false,
        |cfg, v| cfg.reference.frequency_hz = v;
    /// Reference amplitude, rad (within ±1000).
    amplitude_rad: f64 = "amplitude", "RAD", "rad", sweep true, count false,
        |cfg, v| cfg.reference.amplitude_rad = v;
    /// Run length, s (0 = endless, for process sets stopped by Ctrl-C).
    duration_s: f64 = "duration", "S", "s", sweep true, count false,
        |cfg, v| cfg.timing.duration_s = v;
    /// Control rate, Hz (sets timing.period_s = 1/rate).
    rate: RateHz = "rate", "HZ", "Hz", sweep true, count false,
        |cfg, v| cfg.timing.period_s = 1.0 / v.0;
}

/// A standard scenario and the options on top of it: what every command that runs or
/// resolves a scenario flattens into its command line.
#[derive(Debug, Clone, Default, PartialEq)]
#[cfg_attr(feature = "clap", derive(clap::Args))]
pub struct ScenarioOptions {
    /// Standard scenario: `nominal` (sine 1 rad, 0.16 Hz, 12.5 s, true backlash 0.1 rad,
    /// adaptive compensation) or `drive` (nominal on a realistic servo drive: 2 ticks of
    /// delay, 17-bit encoders with 2e-5 rad of noise, 1 N·m of Coulomb friction on the
    /// load, a load 1.5× the model's).
    #[cfg_attr(feature = "clap", arg(long, value_name = "NAME"))]
    pub scenario: Option<String>,
    /// The options.
    #[cfg_attr(feature = "clap", command(flatten))]
    pub overrides: Overrides,
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn every_option_sets_from_its_text_and_applies_as_its_flag_would() {
        let mut o = Overrides::default();
        for (flag, text) in [
            ("compensation", "paper"),
            ("backlash", "0.08"),
            ("backlash-drift-to", "0.12"),
            ("encoder-counts", "131072"),
            ("encoder-noise", "2e-5"),
            ("noise-seed", "7"),
            ("sensor-delay", "2"),
            ("model-delay", "1"),
            ("load-inertia-scale", "1.5"),
            ("stiffness-scale", "0.7"),
            ("coulomb-friction", "1"),
            ("freq", "1"),
            ("amplitude", "0.5"),
            ("duration", "3"),
            ("rate", "2000"),
        ] {
            OptionSpec::find(flag).unwrap().set(&mut o, text).unwrap();
        }
        assert_eq!(OPTIONS.len(), 15, "the test names every option");
        let mut cfg = Config::default();
        o.apply(&mut cfg);
        assert_eq!(cfg.laws, Compensation::Paper.laws());
        assert_eq!(cfg.plant.backlash_rad, 0.08);
        assert_eq!(cfg.plant.backlash_drift_to_rad, Some(0.12));
        assert_eq!(cfg.plant.encoder_counts_per_rev, 131072);
        assert_eq!(cfg.plant.encoder_noise_rad, 2e-5);
        assert_eq!(cfg.plant.encoder_noise_seed, 7);
        assert_eq!((cfg.plant.sensor_delay_ticks, cfg.model_delay_ticks()), (2, 1));
        // The plant departs from the model; the model keeps what it believed.
        let nominal = Config::default();
        assert_eq!(cfg.plant.inertia_load_kgm2, 1.5 * nominal.plant.inertia_load_kgm2);
        assert_eq!(cfg.model_params().jl, nominal.plant.inertia_load_kgm2);
        assert_eq!(cfg.plant.stiffness_nm_per_rad, 0.7 * nominal.plant.stiffness_nm_per_rad);
        assert_eq!(cfg.model_params().k, nominal.plant.stiffness_nm_per_rad);
        assert_eq!((cfg.plant.coulomb_load_nm, cfg.model_params().fcl), (1.0, 0.0));
        assert_eq!(cfg.reference.frequency_hz, 1.0);
        assert_eq!(cfg.reference.amplitude_rad, 0.5);
        assert_eq!(cfg.timing.duration_s, 3.0);
        assert_eq!(cfg.timing.period_s, 0.0005);
    }

    #[test]
    fn a_bad_value_says_why_and_sets_nothing() {
        let mut o = Overrides::default();
        for (flag, text, says) in [
            ("rate", "0", "finite number of Hz > 0"),
            ("rate", "inf", "finite number of Hz > 0"),
            ("compensation", "magic", "none, pi-p"),
            ("sensor-delay", "-1", "invalid digit"),
            ("backlash", "wide", "invalid float"),
            ("load-inertia-scale", "0", "from 0.01 to 100"),
            ("stiffness-scale", "NaN", "from 0.01 to 100"),
        ] {
            let e = OptionSpec::find(flag).unwrap().set(&mut o, text).unwrap_err();
            assert!(e.contains(says), "{flag} {text}: {e}");
        }
        assert_eq!(o, Overrides::default());
    }
}
