//! Physical parameters of the two-mass drive with backlash, eqs. (1)–(2), with the
//! paper's values (28) as defaults.

use thiserror::Error;

/// Two-mass drive parameters in SI units. Defaults are the paper's eq. (28).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Motor-side (driving gear) inertia Jm, kg·m².
    pub jm: f64,
    /// Motor-side viscous friction cm, N·m·s/rad.
    pub cm: f64,
    /// Load-side (driven gear) inertia Jl, kg·m².
    pub jl: f64,
    /// Load-side viscous friction cl, N·m·s/rad.
    pub cl: f64,
    /// Contact stiffness k of the tooth junction, N·m/rad.
    pub k: f64,
    /// Contact damping c of the tooth junction, N·m·s/rad.
    pub c: f64,
    /// Half the gap a, rad: the teeth touch when |θm − θl| = a (eq. 2).
    pub a: f64,
    /// Motor-side Coulomb (dry) friction, N·m: the paper's eq. (1) has none; a real
    /// gearbox does. At rest the motor sticks while the torque on it stays within it;
    /// sliding, it opposes the motion by this much.
    pub fcm: f64,
    /// Load-side Coulomb friction, N·m.
    pub fcl: f64,
}

impl Default for PlantParams {
    /// eq. (28): Jm 0.14, cm 0.3, Jl 0.16, cl 0.5, k 5000, c 0.5, a 0.1; no Coulomb
    /// friction.
    fn default() -> Self {
        Self { jm: 0.14, cm: 0.3, jl: 0.16, cl: 0.5, k: 5000.0, c: 0.5, a: 0.1, fcm: 0.0, fcl: 0.0 }
    }
}

/// A parameter that cannot describe a physical drive.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("plant parameter `{name}` = {value} is invalid: {reason}")]
pub struct ParamError {
    /// The parameter's name as it appears in configuration files.
    pub name: &'static str,
    /// The offending value.
    pub value: f64,
    /// What a valid value looks like.
    pub reason: &'static str,
}

impl PlantParams {
    /// Checks that every value is finite, inertias and stiffness are positive and
    /// friction, damping and backlash are non-negative.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("inertia_motor_kgm2", self.jm),
            ("inertia_load_kgm2", self.jl),
            ("stiffness_nm_per_rad", self.k),
        ];
        let non_negative = [
            ("friction_motor_nms_per_rad", self.cm),
            ("friction_load_nms_per_rad", self.cl),
            ("damping_nms_per_rad", self.c),
            ("backlash_rad", self.a),
            ("coulomb_motor_nm", self.fcm),
            ("coulomb_load_nm", self.fcl),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError { name, value, reason: "must be a finite number > 0" });
            }
        }
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ParamError { name, value, reason: "must be a finite number >= 0" });
            }
        }
        Ok(())
    }
}
