//! What can be known about an FMU before it runs: that it is an FMI 2.0
//! co-simulation FMU with a binary for this platform, and that its
//! variables give the rig's signals (by the mapping) with fitting
//! causality, type and unit. Each refusal names the FMU and the variable.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use fmi::fmi2::import::Fmi2Import;
use fmi::schema::fmi2::{Causality, ScalarVariableElement};
use fmi::schema::traits::FmiModelDescription;
use fmi::traits::FmiImport;

use crate::signals::{same_unit, INPUTS, OUTPUTS};

/// Why an FMU cannot be the plant.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantFmuError {
    #[error("{fmu}: not an FMU ({reason})")]
    NotAnFmu { fmu: String, reason: String },
    #[error("{fmu}: FMI {version} is not supported (the rig imports FMI 2.0 co-simulation FMUs)")]
    Version { fmu: String, version: String },
    #[error("{fmu}: model exchange only (the rig steps co-simulation FMUs: export one for co-simulation)")]
    NoCoSimulation { fmu: String },
    #[error("{fmu}: no binary for this platform ({expected}; the FMU has: {has})")]
    NoBinary {
        fmu: String,
        expected: String,
        has: String,
    },
    #[error("{fmu}: variable {variable}: {reason}")]
    Variable {
        fmu: String,
        variable: String,
        reason: String,
    },
    #[error("plant.fmu_map.{key}: not a plant signal (inputs: {inputs}; outputs: {outputs})")]
    UnknownKey {
        key: String,
        inputs: String,
        outputs: String,
    },
    #[error("{fmu}: {call} failed ({status}){}", if log.is_empty() { String::new() } else { format!(": {log}") })]
    Call {
        fmu: String,
        call: String,
        status: String,
        log: String,
    },
}

impl PlantFmuError {
    /// The variable or map key the error is about, if any.
    pub fn variable(&self) -> Option<&str> {
        match self {
            PlantFmuError::Variable { variable, .. } => Some(variable),
            PlantFmuError::UnknownKey { key, .. } => Some(key),
            _ => None,
        }
    }
}

/// Unpacks `path` and checks the archive, the version, the interface and
/// the binary.
pub fn import(path: &Path) -> Result<Fmi2Import, PlantFmuError> {
    let fmu = path.display().to_string();
    let not = |reason: String| PlantFmuError::NotAnFmu {
        fmu: fmu.clone(),
        reason,
    };
    if !path.is_file() {
        return Err(not("no such file".into()));
    }
    let peek = fmi::import::peek_descr_path(path).map_err(|e| {
        not(format!(
            "no readable modelDescription.xml in a zip archive: {}",
            one_line(&e.to_string())
        ))
    })?;
    let version = peek.version_string().to_string();
    if !(version == "2.0" || version.starts_with("2.0.")) {
        return Err(PlantFmuError::Version { fmu, version });
    }
    let import: Fmi2Import = fmi::import::from_path(path).map_err(|e| {
        not(format!(
            "modelDescription.xml: {}",
            one_line(&e.to_string())
        ))
    })?;
    let md = import.model_description();
    let Some(cs) = &md.co_simulation else {
        return Err(PlantFmuError::NoCoSimulation { fmu });
    };
    let expected = format!("binaries/linux64/{}.so", cs.model_identifier);
    if !import.archive_path().join(&expected).is_file() {
        let has = std::fs::read_dir(import.archive_path().join("binaries"))
            .map(|d| {
                let mut v: Vec<String> = d
                    .filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect();
                v.sort();
                v.join(", ")
            })
            .unwrap_or_default();
        return Err(PlantFmuError::NoBinary {
            fmu,
            expected,
            has: if has.is_empty() { "none".into() } else { has },
        });
    }
    Ok(import)
}

/// The FMU's variables for the rig's signals.
#[derive(Debug, Clone, Default)]
pub struct Mapping {
    /// (index in `INPUTS`, value reference).
    pub inputs: Vec<(usize, u32)>,
    /// (index in `OUTPUTS`, value reference).
    pub outputs: Vec<(usize, u32)>,
    /// Rig outputs the FMU does not give.
    pub missing: Vec<&'static str>,
    /// Rig inputs the FMU does not take.
    pub ignored_inputs: Vec<&'static str>,
    /// The FMU's parameters by name: value reference and type.
    parameters: HashMap<String, (u32, ParamType)>,
}

/// An FMU parameter's type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamType {
    Real,
    Integer,
    Boolean,
    String,
}

impl Mapping {
    pub fn output_vr(&self, name: &str) -> Option<u32> {
        self.outputs
            .iter()
            .find(|(i, _)| OUTPUTS[*i].name == name)
            .map(|o| o.1)
    }
    pub fn parameter_vr(&self, name: &str) -> Option<u32> {
        self.parameters.get(name).map(|p| p.0)
    }
    pub fn parameter(&self, name: &str) -> Option<(u32, ParamType)> {
        self.parameters.get(name).copied()
    }
}

/// Maps the rig's signals onto `import`'s variables through `map` (rig name
/// → FMU name; a signal not in it is looked up by its own name), and checks
/// the FMU's own parameters the run sets.
pub fn mapping(
    import: &Fmi2Import,
    fmu: &str,
    map: &BTreeMap<String, String>,
    own_params: &BTreeMap<String, f64>,
) -> Result<Mapping, PlantFmuError> {
    check_map_keys(map)?;
    let md = import.model_description();
    let xml = std::fs::read_to_string(import.archive_path().join("modelDescription.xml"))
        .unwrap_or_default();
    let lookup = Lookup {
        fmu,
        map,
        vars: md
            .model_variables
            .variables
            .iter()
            .map(|v| (v.name.as_str(), v))
            .collect(),
        units: units_of(&xml),
    };
    let mut m = Mapping {
        parameters: parameters_of(md),
        ..Mapping::default()
    };
    for (name, value) in own_params {
        let whole = value.fract() == 0.0 && value.abs() <= f64::from(i32::MAX);
        let fits = match m.parameter(name).map(|p| p.1) {
            None => Err("not a parameter of the FMU (plant.fmu_params names it)".to_string()),
            Some(ParamType::Real) => Ok(()),
            Some(ParamType::Integer) if whole => Ok(()),
            Some(ParamType::Boolean) if *value == 0.0 || *value == 1.0 => Ok(()),
            Some(ParamType::String) => {
                Err("a String parameter (plant.fmu_params sets numbers)".into())
            }
            Some(t) => Err(format!("a {t:?} parameter, and {value} is not one")),
        };
        fits.map_err(|reason| lookup.err(name, reason))?;
    }
    for (i, p) in INPUTS.iter().enumerate() {
        let integer = p.what == crate::signals::Input::Gear;
        match lookup.port(p.name, p.unit, p.required, true, integer)? {
            Some(vr) => m.inputs.push((i, vr)),
            None => m.ignored_inputs.push(p.name),
        }
    }
    for (i, p) in OUTPUTS.iter().enumerate() {
        match lookup.port(p.name, p.unit, p.required, false, false)? {
            Some(vr) => m.outputs.push((i, vr)),
            None => m.missing.push(p.name),
        }
    }
    Ok(m)
}

/// Every key of `[plant.fmu_map]` must be a rig signal.
fn check_map_keys(map: &BTreeMap<String, String>) -> Result<(), PlantFmuError> {
    let names =
        |ports: &mut dyn Iterator<Item = &'static str>| ports.collect::<Vec<_>>().join(", ");
    match map.keys().find(|key| {
        !(INPUTS.iter().any(|p| p.name == key.as_str())
            || OUTPUTS.iter().any(|p| p.name == key.as_str()))
    }) {
        None => Ok(()),
        Some(key) => Err(PlantFmuError::UnknownKey {
            key: key.clone(),
            inputs: names(&mut INPUTS.iter().map(|p| p.name)),
            outputs: names(&mut OUTPUTS.iter().map(|p| p.name)),
        }),
    }
}

/// The FMU's parameters by name: value reference and type.
fn parameters_of(
    md: &fmi::schema::fmi2::Fmi2ModelDescription,
) -> HashMap<String, (u32, ParamType)> {
    md.model_variables
        .variables
        .iter()
        .filter(|v| v.causality == Causality::Parameter)
        .map(|v| {
            let ty = match v.elem {
                ScalarVariableElement::Real(_) => ParamType::Real,
                ScalarVariableElement::Integer(_) | ScalarVariableElement::Enumeration => {
                    ParamType::Integer
                }
                ScalarVariableElement::Boolean(_) => ParamType::Boolean,
                ScalarVariableElement::String => ParamType::String,
            };
            (v.name.clone(), (v.value_reference, ty))
        })
        .collect()
}

/// The FMU's variables, by name, for the rig's ports.
struct Lookup<'a> {
    fmu: &'a str,
    map: &'a BTreeMap<String, String>,
    vars: HashMap<&'a str, &'a fmi::schema::fmi2::ScalarVariable>,
    units: HashMap<String, String>,
}

impl Lookup<'_> {
    fn err(&self, variable: &str, reason: String) -> PlantFmuError {
        PlantFmuError::Variable {
            fmu: self.fmu.to_string(),
            variable: variable.to_string(),
            reason,
        }
    }

    /// The value reference of the FMU variable for rig port `rig`, checked
    /// for causality, type and unit; `None` when the FMU has none and the
    /// port is optional (an error when required or named in the map).
    fn port(
        &self,
        rig: &'static str,
        unit: Option<&str>,
        required: bool,
        input: bool,
        integer: bool,
    ) -> Result<Option<u32>, PlantFmuError> {
        let mapped = self.map.get(rig);
        let name = mapped.map_or(rig, String::as_str);
        let Some(v) = self.vars.get(name) else {
            let how = match mapped {
                Some(_) => format!("not in the FMU (plant.fmu_map.{rig} names it)"),
                None if required => format!(
                    "not in the FMU, and the rig needs {rig} (map it: [plant.fmu_map] {rig} = \"<the FMU's name>\")"
                ),
                None => return Ok(None),
            };
            return Err(self.err(name, how));
        };
        let causality_ok = if input {
            v.causality == Causality::Input
        } else {
            matches!(v.causality, Causality::Output | Causality::Local)
        };
        if !causality_ok {
            let how = if input { "sets" } else { "reads" };
            return Err(self.err(
                name,
                format!("causality {:?}, but the rig {how} it as {rig}", v.causality),
            ));
        }
        let type_ok = match &v.elem {
            ScalarVariableElement::Real(_) => !integer,
            ScalarVariableElement::Integer(_) | ScalarVariableElement::Enumeration => integer,
            _ => false,
        };
        if !type_ok {
            let want = if integer { "an Integer" } else { "a Real" };
            return Err(self.err(name, format!("type {:?}, but {rig} is {want}", v.elem)));
        }
        if let (Some(want), Some(has)) = (unit, self.units.get(name)) {
            if !same_unit(want, has) {
                return Err(self.err(
                    name,
                    format!("unit \"{has}\" does not fit {rig}, which is in {want}"),
                ));
            }
        }
        Ok(Some(v.value_reference))
    }
}

/// Each variable's unit (its own, or its declared type's), from the XML:
/// the `fmi` crate's schema does not keep units.
fn units_of(xml: &str) -> HashMap<String, String> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(xml);
    let mut type_units: HashMap<String, String> = HashMap::new();
    let mut declared: Vec<(String, String)> = Vec::new();
    let mut units = HashMap::new();
    let mut simple_type: Option<String> = None;
    let mut variable: Option<String> = None;
    loop {
        let e = match reader.read_event() {
            Ok(Event::Start(e)) | Ok(Event::Empty(e)) => e,
            Ok(Event::End(e)) => {
                match e.name().as_ref() {
                    b"SimpleType" => simple_type = None,
                    b"ScalarVariable" => variable = None,
                    _ => {}
                }
                continue;
            }
            Ok(Event::Eof) | Err(_) => break,
            Ok(_) => continue,
        };
        let attr = |key: &[u8]| {
            e.attributes()
                .filter_map(|a| a.ok())
                .find(|a| a.key.as_ref() == key)
                .and_then(|a| a.unescape_value().ok().map(|v| v.into_owned()))
        };
        match e.name().as_ref() {
            b"SimpleType" => simple_type = attr(b"name"),
            b"ScalarVariable" => variable = attr(b"name"),
            b"Real" => {
                if let (Some(t), Some(u)) = (&simple_type, attr(b"unit")) {
                    type_units.insert(t.clone(), u);
                }
                if let Some(v) = &variable {
                    if let Some(u) = attr(b"unit") {
                        units.insert(v.clone(), u);
                    } else if let Some(t) = attr(b"declaredType") {
                        declared.push((v.clone(), t));
                    }
                }
            }
            _ => {}
        }
    }
    for (v, t) in declared {
        if let Some(u) = type_units.get(&t) {
            units.insert(v, u.clone());
        }
    }
    units
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::units_of;

    #[test]
    fn units_come_from_the_variable_or_its_declared_type() {
        let xml = r#"<fmiModelDescription><TypeDefinitions><SimpleType name="T"><Real unit="rpm"/></SimpleType></TypeDefinitions>
            <ModelVariables><ScalarVariable name="a"><Real unit="N.m"/></ScalarVariable>
            <ScalarVariable name="b"><Real declaredType="T"/></ScalarVariable>
            <ScalarVariable name="c"><Real/></ScalarVariable></ModelVariables></fmiModelDescription>"#;
        let u = units_of(xml);
        assert_eq!(u.get("a").map(String::as_str), Some("N.m"));
        assert_eq!(u.get("b").map(String::as_str), Some("rpm"));
        assert_eq!(u.get("c"), None);
    }
}
