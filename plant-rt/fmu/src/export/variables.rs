//! The exported FMU's variables, in one table: value reference, name, type,
//! causality, unit, start. The model description is written from it
//! (`description.rs`) and the binary's get/set dispatch on it
//! (`instance.rs`), so the two cannot disagree; the GUID is its hash.

use actuator_model::ActuatorParams;
use plant_rt::DrivelineParams;

use crate::params::{self, Param, Value};
use crate::signals::{INPUTS, OUTPUTS, SENSOR_OUTPUTS};

/// FMI scalar type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    Real,
    Integer,
    Boolean,
    String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Input,
    Output,
    Parameter,
}

/// What a variable is, for get/set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// `INPUTS[i]`.
    Input(usize),
    /// `OUTPUTS[i]`.
    Output(usize),
    /// `SENSOR_OUTPUTS[i]`.
    Sensor(usize),
    /// The i-th leaf of the parameter table ([`params::flatten`]).
    Param(usize),
    /// The clamp force the actuator applies (with the actuator inside).
    AppliedClampForce,
    /// The i-th leaf of the actuator's parameters (with the actuator inside).
    ActuatorParam(usize),
    /// Start at the scenario's initial speed rather than the cruise speed.
    InitialSpeedGiven,
    /// The initial vehicle speed [m/s] (when given).
    InitialSpeed,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub vr: u32,
    pub name: String,
    pub ty: Type,
    pub causality: Causality,
    pub unit: Option<&'static str>,
    pub description: String,
    /// Start value as written in the XML (inputs and parameters).
    pub start: Option<String>,
    pub role: Role,
}

/// Value references: inputs from 1, outputs from 100, the initial-speed
/// parameters at 900, the driveline's parameters from 1000, the actuator's
/// from 3000.
const INPUT_VR: u32 = 1;
const OUTPUT_VR: u32 = 100;
const SENSOR_VR: u32 = 200;
const APPLIED_CLAMP_VR: u32 = 300;
const INITIAL_VR: u32 = 900;
const PARAM_VR: u32 = 1000;
const ACTUATOR_PARAM_VR: u32 = 3000;

/// Which plant an FMU holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// The driveline: the clamp force is an input.
    Plant,
    /// The clutch actuator (0.1 s engagement, paper §3.7) in front of the
    /// driveline: the clamp-force command is the input.
    WithActuator,
}

/// The clamp-force command input of [`Variant::WithActuator`] (in the place
/// of `clamp_force`).
pub const CLAMP_FORCE_CMD: &str = "clamp_force_cmd";

/// The variables of the FMU exported with `defaults` (their start values).
pub fn variables(defaults: &DrivelineParams, variant: Variant) -> Vec<Variable> {
    let actuator = variant == Variant::WithActuator;
    let mut v = input_variables(defaults, actuator);
    v.extend(output_variables(actuator));
    v.extend(initial_speed_variables());
    v.extend(parameter_variables(defaults, actuator));
    v
}

/// The inputs, started at the defaults (with the actuator inside, the
/// clamp force is its command).
fn input_variables(defaults: &DrivelineParams, actuator: bool) -> Vec<Variable> {
    let mut v = Vec::new();
    for (i, p) in INPUTS.iter().enumerate() {
        let (name, description) = match p.what {
            crate::signals::Input::ClampForce if actuator => (
                CLAMP_FORCE_CMD,
                "clamp-force command to the clutch actuator (its stroke, lag and dead time apply inside), held over the step",
            ),
            _ => (p.name, p.description),
        };
        let (ty, start) = match p.what {
            crate::signals::Input::Gear => (Type::Integer, "2".to_string()),
            crate::signals::Input::ClampForce => {
                (Type::Real, real(defaults.clutch.nominal_clamp_force_n))
            }
            crate::signals::Input::EngineTorqueDemand => (Type::Real, "10".to_string()),
            crate::signals::Input::RoadGradient => (Type::Real, "0".to_string()),
        };
        v.push(Variable {
            vr: INPUT_VR + i as u32,
            name: name.into(),
            ty,
            causality: Causality::Input,
            unit: p.unit,
            description: description.into(),
            start: Some(start),
            role: Role::Input(i),
        });
    }
    v
}

/// The outputs: the plant's signals, its sensors, and with the actuator
/// inside the clamp force it applies.
fn output_variables(actuator: bool) -> Vec<Variable> {
    let mut v = Vec::new();
    for (i, p) in OUTPUTS.iter().enumerate() {
        v.push(Variable {
            vr: OUTPUT_VR + i as u32,
            name: p.name.into(),
            ty: Type::Real,
            causality: Causality::Output,
            unit: p.unit,
            description: p.description.into(),
            start: None,
            role: Role::Output(i),
        });
    }
    for (i, (name, unit, description)) in SENSOR_OUTPUTS.iter().enumerate() {
        v.push(Variable {
            vr: SENSOR_VR + i as u32,
            name: (*name).into(),
            ty: Type::Real,
            causality: Causality::Output,
            unit: *unit,
            description: (*description).into(),
            start: None,
            role: Role::Sensor(i),
        });
    }
    if actuator {
        v.push(Variable {
            vr: APPLIED_CLAMP_VR,
            name: "clamp_force".into(),
            ty: Type::Real,
            causality: Causality::Output,
            unit: Some("N"),
            description: "the clamp force the actuator applies over the step".into(),
            start: None,
            role: Role::AppliedClampForce,
        });
    }
    v
}

/// Where the initial equilibrium starts: a given speed, or the cruise speed.
fn initial_speed_variables() -> [Variable; 2] {
    [
        Variable {
            vr: INITIAL_VR,
            name: "initial_speed_given".into(),
            ty: Type::Boolean,
            causality: Causality::Parameter,
            unit: None,
            description: "true: start at initial_vehicle_speed; false: at the cruise speed of the initial engine torque demand (both in the initial equilibrium)".into(),
            start: Some("false".into()),
            role: Role::InitialSpeedGiven,
        },
        Variable {
            vr: INITIAL_VR + 1,
            name: "initial_vehicle_speed".into(),
            ty: Type::Real,
            causality: Causality::Parameter,
            unit: Some("m/s"),
            description: "initial vehicle speed (used when initial_speed_given)".into(),
            start: Some("10".into()),
            role: Role::InitialSpeed,
        },
    ]
}

/// One parameter per leaf of the driveline's parameters, and with the
/// actuator inside of its parameters, started at the defaults.
fn parameter_variables(defaults: &DrivelineParams, actuator: bool) -> Vec<Variable> {
    let mut v = Vec::new();
    for (i, p) in params::flatten(defaults).into_iter().enumerate() {
        v.push(param_variable(PARAM_VR, Role::Param(i), i, p));
    }
    if actuator {
        let leaves = params::flatten_section("actuator", &actuator_defaults(defaults));
        for (i, p) in leaves.into_iter().enumerate() {
            v.push(param_variable(
                ACTUATOR_PARAM_VR,
                Role::ActuatorParam(i),
                i,
                p,
            ));
        }
    }
    v
}

/// The actuator's defaults, on the driveline's tick.
pub fn actuator_defaults(defaults: &DrivelineParams) -> ActuatorParams {
    ActuatorParams {
        tick_s: defaults.sim.tick_s,
        ..ActuatorParams::default()
    }
}

fn param_variable(base: u32, role: Role, i: usize, p: Param) -> Variable {
    let (ty, start) = match &p.value {
        Value::Real(x) => (Type::Real, real(*x)),
        Value::Integer(n) => (Type::Integer, n.to_string()),
        Value::String(s) => (Type::String, s.clone()),
    };
    Variable {
        vr: base + i as u32,
        unit: if ty == Type::Real {
            params::unit_of(&p.name)
        } else {
            None
        },
        description: match role {
            Role::ActuatorParam(_) => {
                format!("actuator parameter {} (a scenario's [actuator])", p.name)
            }
            _ => format!("driveline parameter {} (params/driveline.toml)", p.name),
        },
        name: p.name,
        ty,
        causality: Causality::Parameter,
        start: Some(start),
        role,
    }
}

/// A real as the XML writes it: the shortest text that reads back exactly.
pub fn real(x: f64) -> String {
    format!("{x:?}")
}

/// Every unit the variables use, sorted, each once.
pub fn units(vars: &[Variable]) -> Vec<&'static str> {
    let mut u: Vec<&'static str> = vars.iter().filter_map(|v| v.unit).collect();
    u.sort();
    u.dedup();
    u
}

/// The FMU's GUID: a hash of the variable table's interface (names,
/// references, types, causalities) and the crate version, in GUID form. The
/// binary computes the same at instantiation and refuses another.
pub fn guid(vars: &[Variable]) -> String {
    // FNV-1a, 128 bits: stable across builds and platforms.
    let mut h: u128 = 0x6c62272e07bb014262b821756295c58d;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u128::from(*b);
            h = h.wrapping_mul(0x0000000001000000000000000000013B);
        }
    };
    eat(env!("CARGO_PKG_VERSION").as_bytes());
    for v in vars {
        eat(format!("{}|{}|{:?}|{:?};", v.vr, v.name, v.ty, v.causality).as_bytes());
    }
    let x = format!("{h:032x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &x[0..8],
        &x[8..12],
        &x[12..16],
        &x[16..20],
        &x[20..32]
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_references_and_names_are_unique() {
        let vars = variables(&DrivelineParams::default(), Variant::Plant);
        let mut vrs: Vec<u32> = vars.iter().map(|v| v.vr).collect();
        let mut names: Vec<&str> = vars.iter().map(|v| v.name.as_str()).collect();
        vrs.sort();
        vrs.dedup();
        names.sort();
        names.dedup();
        assert_eq!(vrs.len(), vars.len());
        assert_eq!(names.len(), vars.len());
        assert!(vars
            .iter()
            .all(|v| v.vr < SENSOR_VR || v.role != Role::Output(0)));
    }

    #[test]
    fn the_guid_follows_the_table() {
        let p = DrivelineParams::default();
        let a = guid(&variables(&p, Variant::Plant));
        assert_eq!(a, guid(&variables(&p, Variant::Plant)));
        let mut q = variables(&p, Variant::Plant);
        q[0].name = "another".into();
        assert_ne!(a, guid(&q));
        assert_eq!(a.len(), 38);
    }
}
