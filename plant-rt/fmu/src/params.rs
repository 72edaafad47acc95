//! The driveline parameters as FMU parameters: every leaf of
//! [`DrivelineParams`] (its TOML form, so the keys are the documented ones)
//! becomes one scalar variable named by its path: `clutch.mu_slip`,
//! `transmission.gear_ratios[2]`, `engine.full_load_torque_nm[3,2]` (FMI's
//! structured names, 1-based indices). Setting one writes the leaf back, and
//! the whole table is validated as a scenario's would be.

use plant_rt::{DrivelineParams, ParamError};

/// A parameter's value, by FMI type.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Real(f64),
    Integer(i64),
    String(String),
}

/// One scalar leaf of the parameter table.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// FMI name (`clutch.mu_slip`, `transmission.gear_ratios[1]`).
    pub name: String,
    /// Where it lives in the TOML table: keys and (0-based) indices.
    path: Vec<Step>,
    pub value: Value,
}

#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

/// Every leaf of `params`, in the table's order.
pub fn flatten(params: &DrivelineParams) -> Vec<Param> {
    let value = toml::Value::try_from(params).expect("the parameters serialise");
    let mut out = Vec::new();
    walk(&value, &mut Vec::new(), &mut out);
    out
}

fn walk(v: &toml::Value, path: &mut Vec<Step>, out: &mut Vec<Param>) {
    let leaf = |value| Param {
        name: name_of(path),
        path: path.clone(),
        value,
    };
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                path.push(Step::Key(k.clone()));
                walk(v, path, out);
                path.pop();
            }
        }
        toml::Value::Array(a) => {
            for (i, v) in a.iter().enumerate() {
                path.push(Step::Index(i));
                walk(v, path, out);
                path.pop();
            }
        }
        toml::Value::Float(x) => out.push(leaf(Value::Real(*x))),
        toml::Value::Integer(i) => out.push(leaf(Value::Integer(*i))),
        toml::Value::String(s) => out.push(leaf(Value::String(s.clone()))),
        toml::Value::Boolean(b) => out.push(leaf(Value::Integer(i64::from(*b)))),
        toml::Value::Datetime(d) => out.push(leaf(Value::String(d.to_string()))),
    }
}

/// `a.b[1,2]`: keys joined by dots, consecutive indices in one bracket.
fn name_of(path: &[Step]) -> String {
    let mut s = String::new();
    let mut in_index = false;
    for step in path {
        match step {
            Step::Key(k) => {
                if in_index {
                    s.push(']');
                    in_index = false;
                }
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Step::Index(i) => {
                s.push(if in_index { ',' } else { '[' });
                s.push_str(&(i + 1).to_string());
                in_index = true;
            }
        }
    }
    if in_index {
        s.push(']');
    }
    s
}

/// The leaves of a section `T` whose names start with `section.`
/// (`actuator.stroke_time_s`).
pub fn flatten_section<T: serde::Serialize>(section: &str, value: &T) -> Vec<Param> {
    let mut table = toml::Table::new();
    table.insert(
        section.to_string(),
        toml::Value::try_from(value).expect("the section serialises"),
    );
    let mut out = Vec::new();
    walk(&toml::Value::Table(table), &mut Vec::new(), &mut out);
    out
}

/// `default` with the leaves of [`flatten_section`] written back.
pub fn unflatten_section<T: serde::Serialize + serde::de::DeserializeOwned>(
    section: &str,
    default: &T,
    params: &[Param],
) -> Result<T, ParamError> {
    let mut table = toml::Table::new();
    table.insert(
        section.to_string(),
        toml::Value::try_from(default).expect("the section serialises"),
    );
    let mut value = toml::Value::Table(table);
    write_back(&mut value, params)?;
    let inner = value
        .get(section)
        .cloned()
        .expect("the section is where it was put");
    inner
        .try_into()
        .map_err(|e: toml::de::Error| ParamError::new(section, one_line(&e.to_string())))
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The parameters with `params`' values written back, validated.
pub fn unflatten(params: &[Param]) -> Result<DrivelineParams, ParamError> {
    let mut value = DrivelineParams::default_value();
    write_back(&mut value, params)?;
    DrivelineParams::from_value(value)
}

fn write_back(value: &mut toml::Value, params: &[Param]) -> Result<(), ParamError> {
    for p in params {
        let slot = p.path.iter().try_fold(&mut *value, |v, step| match step {
            Step::Key(k) => v.get_mut(k.as_str()),
            Step::Index(i) => v.get_mut(*i),
        });
        let Some(slot) = slot else {
            return Err(ParamError::new(&p.name, "not a parameter of this table"));
        };
        *slot = match &p.value {
            Value::Real(x) => toml::Value::Float(*x),
            Value::Integer(i) => toml::Value::Integer(*i),
            Value::String(s) => toml::Value::String(s.clone()),
        };
    }
    Ok(())
}

/// The FMI unit of a parameter, from the unit its key ends in
/// (`_nm_per_rad` → `N.m/rad`); `None` where the key names none.
pub fn unit_of(name: &str) -> Option<&'static str> {
    let key = name.split('[').next().unwrap_or(name);
    // Longest suffix first: `_nm_s_per_rad` before `_per_rad`, `_rad_s` before `_s`.
    const SUFFIXES: [(&str, &str); 18] = [
        ("_nm_s_per_rad", "N.m.s/rad"),
        ("_nm_per_rad_s", "N.m.s/rad"),
        ("_nm_per_rad", "N.m/rad"),
        ("_s_per_rad", "s/rad"),
        ("_kg_m2", "kg.m2"),
        ("_kg_m3", "kg/m3"),
        ("_rad_s", "rad/s"),
        ("_mps2", "m/s2"),
        ("_mps", "m/s"),
        ("_m2", "m2"),
        ("_rpm", "rpm"),
        ("_rad", "rad"),
        ("_kg", "kg"),
        ("_nm", "N.m"),
        ("_n", "N"),
        ("_m", "m"),
        ("_s", "s"),
        ("_j", "J"),
    ];
    // A curve of [rpm, Nm] points has two units: none is declared.
    if key.ends_with("_torque_nm") && name.contains('[') {
        return None;
    }
    SUFFIXES
        .iter()
        .find(|(suffix, _)| key.ends_with(suffix))
        .map(|&(_, unit)| unit)
}

/// SI base-unit exponents (kg, m, s, rad) and factor of each unit [`unit_of`]
/// and the signals use, for the FMU's UnitDefinitions.
pub fn base_unit(unit: &str) -> Option<([i32; 4], f64)> {
    Some(match unit {
        "N.m.s/rad" => ([1, 2, -1, -1], 1.0),
        "N.m/rad" => ([1, 2, -2, -1], 1.0),
        "s/rad" => ([0, 0, 1, -1], 1.0),
        "kg.m2" => ([1, 2, 0, 0], 1.0),
        "kg/m3" => ([1, -3, 0, 0], 1.0),
        "rad/s" => ([0, 0, -1, 1], 1.0),
        "m/s2" => ([0, 1, -2, 0], 1.0),
        "m/s" => ([0, 1, -1, 0], 1.0),
        "m2" => ([0, 2, 0, 0], 1.0),
        "rpm" => ([0, 0, -1, 1], std::f64::consts::PI / 30.0),
        "rad" => ([0, 0, 0, 1], 1.0),
        "kg" => ([1, 0, 0, 0], 1.0),
        "N.m" => ([1, 2, -2, 0], 1.0),
        "N" => ([1, 1, -2, 0], 1.0),
        "m" => ([0, 1, 0, 0], 1.0),
        "s" => ([0, 0, 1, 0], 1.0),
        "J" => ([1, 2, -2, 0], 1.0),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flatten_then_unflatten_is_the_identity() {
        let p = DrivelineParams::default();
        let flat = flatten(&p);
        assert!(flat.len() > 40, "{}", flat.len());
        assert_eq!(unflatten(&flat).unwrap(), p);
    }

    #[test]
    fn names_are_paths_with_one_based_indices() {
        let flat = flatten(&DrivelineParams::default());
        let names: Vec<&str> = flat.iter().map(|p| p.name.as_str()).collect();
        assert!(names.contains(&"clutch.mu_slip"));
        assert!(names.contains(&"transmission.gear_ratios[1]"));
        assert!(names.contains(&"engine.full_load_torque_nm[1,2]"));
        assert!(names.contains(&"model.clutch"));
    }

    #[test]
    fn a_changed_leaf_is_written_back_and_validated() {
        let mut flat = flatten(&DrivelineParams::default());
        let mu = flat
            .iter_mut()
            .find(|p| p.name == "clutch.mu_slip")
            .unwrap();
        mu.value = Value::Real(0.29);
        assert_eq!(unflatten(&flat).unwrap().clutch.mu_slip, 0.29);
        let mu = flat
            .iter_mut()
            .find(|p| p.name == "clutch.mu_slip")
            .unwrap();
        mu.value = Value::Real(-1.0);
        assert_eq!(unflatten(&flat).unwrap_err().key, "clutch.mu_slip");
    }

    #[test]
    fn units_follow_the_key_suffix_and_every_unit_has_base_units() {
        assert_eq!(unit_of("clutch.stribeck_speed_rad_s"), Some("rad/s"));
        assert_eq!(unit_of("damper.damping_nm_s_per_rad"), Some("N.m.s/rad"));
        assert_eq!(unit_of("clutch.nominal_clamp_force_n"), Some("N"));
        assert_eq!(unit_of("engine.full_load_torque_nm[1,2]"), None);
        assert_eq!(unit_of("tire.pacejka_b"), None);
        for p in flatten(&DrivelineParams::default()) {
            if let Some(u) = unit_of(&p.name) {
                assert!(base_unit(u).is_some(), "{u}");
            }
        }
    }
}
