//! Driveline parameters: the TOML file `params/driveline.toml` (paper Tables 2–3
//! plus documented assumptions), `key=value` overrides, and validation.
//!
//! Two stages, as ripgrep does with its arguments: raw TOML (+ overrides) is
//! deserialised into [`DrivelineParams`] (unknown keys are errors), then
//! [`DrivelineParams::validate`] rejects physically impossible values, naming
//! the key.

use serde::{Deserialize, Serialize};

// DrivelineParams::validate, one check per section.
mod validate;

/// The defaults shipped with the project (compiled in, so any working
/// directory works).
pub const DEFAULT_PARAMS_TOML: &str = include_str!("../params/driveline.toml");

/// A parameter problem, always naming the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ParamError {
    /// Dotted key, e.g. `clutch.radius_m`.
    pub key: String,
    pub reason: String,
}

impl ParamError {
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        ParamError {
            key: key.into(),
            reason: reason.into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EngineParams {
    /// Engine + flywheel inertia I_f [kg·m²].
    pub flywheel_inertia_kg_m2: f64,
    /// The torque envelope below ("on"), or any requested torque delivered ("off").
    pub envelope: Switch,
    /// Full-load torque curve, `[rpm, Nm]` points sorted by rpm.
    pub full_load_torque_nm: Vec<[f64; 2]>,
    /// Closed-throttle (friction + pumping) torque curve, `[rpm, Nm]`, Nm ≤ 0.
    pub motoring_torque_nm: Vec<[f64; 2]>,
    /// Idle speed the idle governor holds [rpm].
    pub idle_speed_rpm: f64,
    /// Idle governor: torque per speed error below idle [Nm per rad/s].
    pub idle_governor_gain_nm_per_rad_s: f64,
    /// Fuel cut (rev limiter) at this speed [rpm] ...
    pub rev_limit_rpm: f64,
    /// ... faded in over this band below it [rpm].
    pub rev_limit_band_rpm: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClutchParams {
    /// Effective friction radius r_c [m].
    pub radius_m: f64,
    /// Number of friction faces.
    pub faces: u32,
    /// Nominal (fully engaged) clamp force N_0 [N].
    pub nominal_clamp_force_n: f64,
    /// Clutch disc inertia [kg·m²].
    pub disc_inertia_kg_m2: f64,
    /// Coulomb friction coefficient f_slip [-].
    pub mu_slip: f64,
    /// Stiction coefficient f_stick [-].
    pub mu_stick: f64,
    /// Stribeck constant astrib [rad/s] (eq. 3).
    pub stribeck_speed_rad_s: f64,
    /// Viscous friction coefficient f_v [s/rad].
    pub mu_viscous_s_per_rad: f64,
    /// Reset-integrator deflection threshold z_0 [rad].
    pub stick_deflection_rad: f64,
    /// Damping ratio of the stuck bristle mode [-].
    pub stick_damping_ratio: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DamperParams {
    pub stiffness1_nm_per_rad: f64,
    pub stiffness2_nm_per_rad: f64,
    pub stage1_limit_rad: f64,
    pub stop_angle_rad: f64,
    pub stop_stiffness_nm_per_rad: f64,
    pub damping_nm_s_per_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransmissionParams {
    /// Overall ratios (gearbox × final drive) of gears 1..=5.
    pub gear_ratios: Vec<f64>,
    /// Transmission inertia I_t (output side) [kg·m²].
    pub inertia_kg_m2: f64,
    /// Transmission damping b_t [Nm·s/rad].
    pub damping_nm_s_per_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveshaftParams {
    pub stiffness_nm_per_rad: f64,
    pub damping_nm_s_per_rad: f64,
    /// Total lash 2α [rad].
    pub backlash_rad: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelParams {
    /// Inertia of each of the two driven wheels I_w [kg·m²].
    pub inertia_kg_m2: f64,
    /// Rolling radius r_w [m].
    pub radius_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TireParams {
    pub pacejka_b: f64,
    pub pacejka_c: f64,
    pub pacejka_d: f64,
    pub pacejka_e: f64,
    /// Longitudinal relaxation length σ [m].
    pub relaxation_length_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub frontal_area_m2: f64,
    pub drag_coefficient: f64,
    pub rolling_resistance: f64,
    pub air_density_kg_m3: f64,
    pub driven_axle_load_fraction: f64,
    pub gravity_mps2: f64,
    pub rolling_speed_threshold_mps: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClutchModel {
    /// Reset-integrator friction interface + two-stage damper.
    Friction,
    /// Locked clutch, no damper compliance.
    Rigid,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Switch {
    On,
    Off,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TireModel {
    /// Pacejka with relaxation-length slip.
    Slip,
    /// No slip: v = r_w·ω_w.
    Rigid,
}

/// Switchable simplifications (SPEC §4). All four "simple" values together
/// reduce the plant to the paper's 3-state model of section 2.6.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSwitches {
    pub clutch: ClutchModel,
    pub backlash: Switch,
    pub tire: TireModel,
    pub resistance: Switch,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    /// Internal integration step [s].
    pub step_s: f64,
    /// Plant tick [s].
    pub tick_s: f64,
}

/// All driveline parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DrivelineParams {
    pub engine: EngineParams,
    pub clutch: ClutchParams,
    pub damper: DamperParams,
    pub transmission: TransmissionParams,
    pub driveshaft: DriveshaftParams,
    pub wheel: WheelParams,
    pub tire: TireParams,
    pub vehicle: VehicleParams,
    pub model: ModelSwitches,
    pub sim: SimParams,
}

impl Default for DrivelineParams {
    fn default() -> Self {
        Self::from_toml_str(DEFAULT_PARAMS_TOML).expect("shipped defaults are valid")
    }
}

impl DrivelineParams {
    /// Parse and validate a complete parameter document.
    pub fn from_toml_str(text: &str) -> Result<Self, ParamError> {
        let value: toml::Value = toml::from_str(text)
            .map_err(|e| ParamError::new("(file)", one_line(&e.to_string())))?;
        Self::from_value(value)
    }

    /// Deserialise from a TOML value (defaults already merged) and validate.
    pub fn from_value(value: toml::Value) -> Result<Self, ParamError> {
        let params: DrivelineParams = deserialize_named(value)?;
        params.validate()?;
        Ok(params)
    }

    /// The defaults as a TOML value, to merge overrides into.
    pub fn default_value() -> toml::Value {
        toml::from_str(DEFAULT_PARAMS_TOML).expect("shipped defaults parse")
    }

    /// Overall ratio n of `gear` (1-based).
    pub fn gear_ratio(&self, gear: u32) -> Result<f64, ParamError> {
        let ratios = &self.transmission.gear_ratios;
        if gear == 0 || gear as usize > ratios.len() {
            return Err(ParamError::new(
                "gear",
                format!("must be 1..={}, got {gear}", ratios.len()),
            ));
        }
        Ok(ratios[gear as usize - 1])
    }

    /// Friction torque per unit μ and per newton of clamp force: r_c·faces [m].
    pub fn clutch_torque_per_mu_n(&self) -> f64 {
        self.clutch.radius_m * self.clutch.faces as f64
    }
}

/// Deserialise a TOML value into `T`, reporting the failing key path.
pub fn deserialize_named<T: serde::de::DeserializeOwned>(
    value: toml::Value,
) -> Result<T, ParamError> {
    // Round-tripping through text lets the toml deserializer report the key.
    let text =
        toml::to_string(&value).map_err(|e| ParamError::new("(file)", one_line(&e.to_string())))?;
    toml::from_str::<T>(&text).map_err(|e| toml_error(&text, &e))
}

/// Turn a toml error into a key-naming one-liner.
pub fn toml_error(text: &str, e: &toml::de::Error) -> ParamError {
    let mut msg = one_line(e.message());
    // toml gives no message for some syntax errors (e.g. `key =` at the
    // end of the file): say where, never an empty reason.
    if msg.is_empty() {
        let at = e.span().map_or(text.len(), |s| s.start).min(text.len());
        let line = text[..at].matches('\n').count() + 1;
        msg = format!("not valid TOML at line {line} (a key without a value?)");
    }
    let key = e
        .span()
        .and_then(|span| key_at(text, span.start))
        .filter(|k| !k.is_empty())
        .unwrap_or_else(|| "(file)".to_string());
    ParamError::new(key, msg)
}

/// Best-effort dotted key of the TOML entry at byte offset `pos`.
fn key_at(text: &str, pos: usize) -> Option<String> {
    let mut section = String::new();
    let mut found = None;
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let trimmed = line.trim();
        if trimmed.starts_with('[') {
            section = trimmed
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string();
            if offset + line.len() > pos {
                return Some(section);
            }
        } else if let Some((k, _)) = trimmed.split_once('=') {
            if offset + line.len() > pos {
                let k = k.trim().trim_matches('"');
                // A line without a key ("= 1") names its section, if any.
                found = Some(match (section.is_empty(), k.is_empty()) {
                    (false, false) => format!("{section}.{k}"),
                    (false, true) => section.clone(),
                    (true, _) => k.to_string(),
                });
                break;
            }
        }
        offset += line.len();
        if offset > pos {
            break;
        }
    }
    found.or(if section.is_empty() {
        None
    } else {
        Some(section)
    })
}

/// Collapse a multi-line message into one line.
pub fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Apply a `key=value` override (dotted key) to a TOML document. The value is
/// parsed as a TOML literal (number, bool, array, quoted string); anything
/// else is taken as a bare string (`model.clutch=rigid`).
pub fn apply_override(doc: &mut toml::Value, assignment: &str) -> Result<(), ParamError> {
    let (key, raw) = assignment
        .split_once('=')
        .ok_or_else(|| ParamError::new(assignment, "expected KEY=VALUE"))?;
    let key = key.trim();
    let raw = raw.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(ParamError::new(assignment, "expected a dotted KEY=VALUE"));
    }
    let value = parse_literal(raw);
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = doc;
    for (i, part) in parts.iter().enumerate() {
        let table = node.as_table_mut().ok_or_else(|| {
            ParamError::new(key, format!("'{}' is not a table", parts[..i].join(".")))
        })?;
        if i + 1 == parts.len() {
            table.insert(part.to_string(), value);
            return Ok(());
        }
        node = table
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()));
    }
    unreachable!("loop returns on the last part")
}

fn parse_literal(raw: &str) -> toml::Value {
    #[derive(Deserialize)]
    struct Wrap {
        v: toml::Value,
    }
    match toml::from_str::<Wrap>(&format!("v = {raw}")) {
        Ok(w) => w.v,
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

/// Recursively merge `overlay` into `base` (tables merge, other values replace).
pub fn merge(base: &mut toml::Value, overlay: toml::Value) {
    match (base, overlay) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(existing) => merge(existing, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (b, o) => *b = o,
    }
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_toml_error_without_a_message_still_gives_a_reason() {
        for (text, line) in [("[timing]\ntimer_slack_ns =", 2), ("a=", 1), ("a =", 1)] {
            let e = toml::from_str::<toml::Value>(text).unwrap_err();
            let p = super::toml_error(text, &e);
            assert!(
                !p.reason.is_empty() && p.reason.contains(&format!("line {line}")),
                "{text:?}: {p:?} (toml: {:?}, span {:?})",
                e.message(),
                e.span()
            );
        }
    }

    use super::*;

    #[test]
    fn defaults_are_the_paper_values() {
        let p = DrivelineParams::default();
        assert_eq!(p.gear_ratio(2).unwrap(), 7.65);
        assert_eq!(p.driveshaft.stiffness_nm_per_rad, 6420.0);
        assert_eq!(p.clutch.mu_stick, 0.30);
        // Stick capacity at N_0 ≈ 214 Nm (SPEC table).
        let cap = p.clutch.mu_stick * p.clutch.nominal_clamp_force_n * p.clutch_torque_per_mu_n();
        assert!((cap - 213.6).abs() < 0.1, "{cap}");
    }

    #[test]
    fn override_changes_value_and_bad_values_name_the_key() {
        let mut doc = DrivelineParams::default_value();
        apply_override(&mut doc, "vehicle.mass_kg=1500").unwrap();
        apply_override(&mut doc, "model.clutch=rigid").unwrap();
        let p = DrivelineParams::from_value(doc).unwrap();
        assert_eq!(p.vehicle.mass_kg, 1500.0);
        assert_eq!(p.model.clutch, ClutchModel::Rigid);

        let mut doc = DrivelineParams::default_value();
        apply_override(&mut doc, "vehicle.mass_kg=-3").unwrap();
        let e = DrivelineParams::from_value(doc).unwrap_err();
        assert_eq!(e.key, "vehicle.mass_kg");

        let mut doc = DrivelineParams::default_value();
        apply_override(&mut doc, "vehicle.masss_kg=3").unwrap();
        let e = DrivelineParams::from_value(doc).unwrap_err();
        assert!(e.key.starts_with("vehicle"), "{e}");
        assert!(e.reason.contains("masss_kg"), "{e}");

        let mut doc = DrivelineParams::default_value();
        apply_override(&mut doc, "model.tire=squishy").unwrap();
        let e = DrivelineParams::from_value(doc).unwrap_err();
        assert!(e.to_string().contains("model"), "{e}");

        let mut doc = DrivelineParams::default_value();
        apply_override(&mut doc, "sim.step_s=0.002").unwrap();
        assert_eq!(
            DrivelineParams::from_value(doc).unwrap_err().key,
            "sim.step_s"
        );
        assert!(apply_override(&mut DrivelineParams::default_value(), "novalue").is_err());
    }
}
