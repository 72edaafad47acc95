//! The plant's signals at the FMU boundary, written once: the inputs the rig
//! sets and the outputs it reads, each with its rig name (the key of
//! `[plant.fmu_map]`, and the variable name in an FMU written by `rig fmu
//! export`), its unit and where it lives in [`ModelOutputs`]. The export's
//! variable table and the import's mapping both read these tables.

use plant_rt::ModelOutputs;

/// One input the rig sets on the model every tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Input {
    /// The engine torque requested [Nm] (the model applies its envelope).
    EngineTorqueDemand,
    /// Clutch clamp force [N].
    ClampForce,
    /// Road gradient [rad].
    RoadGradient,
    /// Gear (an integer, fixed after initialization).
    Gear,
}

/// A rig-side signal: its name, its unit as the rig writes it (FMI unit
/// name), a description, and whether an imported FMU must provide it.
#[derive(Debug, Clone, Copy)]
pub struct Port<T: 'static> {
    pub name: &'static str,
    /// FMI unit name (`N.m`, `rad/s`, `m/s2`); `None` for dimensionless.
    pub unit: Option<&'static str>,
    pub description: &'static str,
    pub required: bool,
    pub what: T,
}

/// The model's inputs, in value-reference order.
pub const INPUTS: [Port<Input>; 4] = [
    Port {
        name: "engine_torque_demand",
        unit: Some("N.m"),
        description: "engine torque requested (the driver's demand, or the ECU's engine-torque limit where lower); the engine's envelope applies inside",
        required: true,
        what: Input::EngineTorqueDemand,
    },
    Port {
        name: "clamp_force",
        unit: Some("N"),
        description: "clutch clamp force (from the actuator), held over the step",
        required: true,
        what: Input::ClampForce,
    },
    Port {
        name: "road_gradient",
        unit: Some("rad"),
        description: "road gradient, positive uphill",
        required: false,
        what: Input::RoadGradient,
    },
    Port {
        name: "gear",
        unit: None,
        description: "gear (1-based); read at initialization (the driveline has no gearshift model)",
        required: false,
        what: Input::Gear,
    },
];

/// Reads one signal from [`ModelOutputs`].
pub type Get = fn(&ModelOutputs) -> f64;
/// Writes it (the import fills [`ModelOutputs`] from the FMU).
pub type Set = fn(&mut ModelOutputs, f64);

macro_rules! out {
    ($name:literal, $field:ident, $unit:expr, $req:expr, $desc:literal) => {
        Port {
            name: $name,
            unit: $unit,
            description: $desc,
            required: $req,
            what: (
                (|o: &ModelOutputs| o.$field) as Get,
                (|o: &mut ModelOutputs, v: f64| o.$field = v) as Set,
            ),
        }
    };
}

/// The model's outputs: every physical signal of the plant's state. The
/// names are the rig's signal names (`signals.rs` of hil-core) except
/// `clamp_force`, which is the input (the rig logs it as applied, ≥ 0).
/// Required: what the sensors (so the ECU) cannot do without; the bus
/// accepts NaN ("not provided") in the plant state's other fields only.
pub const OUTPUTS: [Port<(Get, Set)>; 21] = [
    out!(
        "engine_torque",
        engine_torque_nm,
        Some("N.m"),
        true,
        "engine torque delivered (within the envelope)"
    ),
    out!(
        "engine_speed",
        engine_speed_rad_s,
        Some("rad/s"),
        true,
        "engine (flywheel) speed"
    ),
    out!(
        "clutch_disc_speed",
        clutch_disc_speed_rad_s,
        Some("rad/s"),
        false,
        "clutch disc speed"
    ),
    out!(
        "clutch_slip_speed",
        clutch_slip_speed_rad_s,
        Some("rad/s"),
        false,
        "clutch slip speed (engine − disc)"
    ),
    out!(
        "clutch_friction_torque",
        clutch_friction_torque_nm,
        Some("N.m"),
        false,
        "torque through the friction interface"
    ),
    out!(
        "clutch_capacity",
        clutch_capacity_nm,
        Some("N.m"),
        false,
        "slip friction capacity mu_slip·N·r_c·faces (0 for a rigid clutch)"
    ),
    out!(
        "damper_twist",
        damper_twist_rad,
        Some("rad"),
        false,
        "clutch damper twist"
    ),
    out!(
        "damper_torque",
        damper_torque_nm,
        Some("N.m"),
        false,
        "clutch damper torque"
    ),
    out!(
        "transmission_speed",
        transmission_speed_rad_s,
        Some("rad/s"),
        false,
        "gearbox output speed"
    ),
    out!(
        "shaft_twist",
        shaft_twist_rad,
        Some("rad"),
        false,
        "driveshaft twist"
    ),
    out!(
        "shaft_torque",
        shaft_torque_nm,
        Some("N.m"),
        false,
        "driveshaft torque"
    ),
    out!(
        "wheel_speed",
        wheel_speed_rad_s,
        Some("rad/s"),
        true,
        "driven wheel speed"
    ),
    out!(
        "tire_slip",
        tire_slip,
        None,
        false,
        "longitudinal tire slip"
    ),
    out!(
        "tire_force",
        tire_force_n,
        Some("N"),
        false,
        "driven-axle tire force"
    ),
    out!(
        "vehicle_speed",
        vehicle_speed_mps,
        Some("m/s"),
        true,
        "vehicle speed"
    ),
    out!(
        "vehicle_accel",
        vehicle_accel_mps2,
        Some("m/s2"),
        false,
        "vehicle longitudinal acceleration"
    ),
    out!(
        "vehicle_position",
        vehicle_position_m,
        Some("m"),
        false,
        "distance travelled"
    ),
    out!(
        "clutch_work",
        clutch_work_j,
        Some("J"),
        false,
        "friction work dissipated in the clutch"
    ),
    out!(
        "clutch_slip_angle",
        clutch_slip_angle_rad,
        Some("rad"),
        false,
        "accumulated slip angle"
    ),
    out!(
        "clutch_stuck",
        clutch_stuck,
        None,
        false,
        "1 while the clutch sticks, else 0"
    ),
    out!(
        "backlash_contact",
        backlash_contact,
        None,
        false,
        "1 while the driveshaft backlash is in contact, else 0"
    ),
];

/// The speed sensors' means the exported FMU also gives (what the ECU reads).
pub const SENSOR_OUTPUTS: [(&str, Option<&str>, &str); 3] = [
    (
        "sensor_engine_speed",
        Some("rad/s"),
        "engine speed as the ECU reads it: the mean over the last 10 ticks",
    ),
    (
        "sensor_wheel_speed",
        Some("rad/s"),
        "wheel speed as the ECU reads it: the mean over the last 10 ticks",
    ),
    (
        "sensor_vehicle_speed",
        Some("m/s"),
        "vehicle speed as the ECU reads it: the mean over the last 10 ticks",
    ),
];

/// Whether an FMU's unit `fmu_unit` is the rig's `rig_unit` (spelled
/// another way, or with the same SI base-unit exponents and factor 1).
pub fn same_unit(rig_unit: &str, fmu_unit: &str) -> bool {
    spellings(rig_unit).contains(&fmu_unit)
}

/// The ways FMUs spell each unit the rig uses.
fn spellings(unit: &str) -> &'static [&'static str] {
    match unit {
        "N.m" => &["N.m", "Nm", "N*m", "N·m"],
        "N" => &["N"],
        "rad" => &["rad"],
        "rad/s" => &["rad/s", "1/s"],
        "m/s" => &["m/s"],
        "m/s2" => &["m/s2", "m/s^2", "m/s²", "m/(s*s)"],
        "m" => &["m"],
        "J" => &["J", "N.m", "Nm", "W.s"],
        _ => &[],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_output_reads_and_writes_its_own_field() {
        for (i, p) in OUTPUTS.iter().enumerate() {
            let mut o = ModelOutputs::default();
            (p.what.1)(&mut o, i as f64 + 0.5);
            assert_eq!((p.what.0)(&o), i as f64 + 0.5, "{}", p.name);
            for (j, q) in OUTPUTS.iter().enumerate() {
                if j != i {
                    assert_eq!((q.what.0)(&o), 0.0, "{} wrote {}", p.name, q.name);
                }
            }
        }
    }

    #[test]
    fn names_are_unique_across_inputs_and_outputs() {
        let mut names: Vec<&str> = INPUTS.iter().map(|p| p.name).collect();
        names.extend(OUTPUTS.iter().map(|p| p.name));
        names.extend(SENSOR_OUTPUTS.iter().map(|s| s.0));
        let n = names.len();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), n);
    }

    #[test]
    fn every_rig_unit_has_its_own_spelling() {
        for u in INPUTS
            .iter()
            .map(|p| p.unit)
            .chain(OUTPUTS.iter().map(|p| p.unit))
            .flatten()
        {
            assert!(same_unit(u, u), "{u}");
        }
        assert!(!same_unit("rad/s", "rpm"));
    }
}
