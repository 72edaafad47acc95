//! modelDescription.xml of the exported FMU (FMI 2.0, co-simulation), from
//! the variable table.

use std::fmt::Write;

use super::variables::{guid, units, Causality, Type, Variable};
use crate::params::base_unit;

/// The binary's name inside the FMU: `binaries/linux64/<MODEL_IDENTIFIER>.so`.
pub const MODEL_IDENTIFIER: &str = "clutch_driveline";

/// What the description says about the run it came from.
#[derive(Debug, Clone)]
pub struct About {
    /// ISO 8601 UTC (`2026-12-24T09:30:00Z`).
    pub generated_utc: String,
    /// The plant tick [s] (`sim.tick_s`): the default communication step.
    pub tick_s: f64,
    /// The clutch actuator is inside (the input is the clamp-force command).
    pub with_actuator: bool,
}

impl About {
    fn model_name(&self) -> &'static str {
        if self.with_actuator {
            "clutch_hil.DrivelineWithActuator"
        } else {
            "clutch_hil.Driveline"
        }
    }
    fn description(&self) -> String {
        if self.with_actuator {
            format!("{DESCRIPTION} With the clutch actuator in front (paper 3.7: 0.1 s stroke, first-order lag, dead time): the input is the clamp-force command.")
        } else {
            DESCRIPTION.to_string()
        }
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// What the model is, for both descriptions.
const DESCRIPTION: &str = "Nonlinear dry-clutch driveline of a 1.6 L car (Badrikouhi & Mashadi, section 2; Table 3 parameters): engine envelope, reset-integrator clutch, two-stage damper, gearbox, driveshaft with backlash, Pacejka tire, vehicle. Fixed step: sim.tick_s per tick (RK4 at sim.step_s inside).";

/// `<UnitDefinitions>` (the same element in FMI 2.0 and 3.0).
fn unit_definitions(w: &mut String, vars: &[Variable]) {
    let _ = writeln!(w, "  <UnitDefinitions>");
    for u in units(vars) {
        let ([kg, m, s, rad], factor) = base_unit(u).expect("every unit used has base units");
        let mut attrs = String::new();
        for (name, e) in [("kg", kg), ("m", m), ("s", s), ("rad", rad)] {
            if e != 0 {
                let _ = write!(attrs, r#" {name}="{e}""#);
            }
        }
        if factor != 1.0 {
            let _ = write!(attrs, r#" factor="{}""#, super::variables::real(factor));
        }
        let _ = writeln!(
            w,
            r#"    <Unit name="{}"><BaseUnit{attrs}/></Unit>"#,
            esc(u)
        );
    }
    let _ = writeln!(w, "  </UnitDefinitions>");
}

/// What follows the interface element, the same in FMI 2.0 and 3.0: the
/// units, the log categories and the default experiment.
fn after_interface(w: &mut String, vars: &[Variable], about: &About) {
    unit_definitions(w, vars);
    log_categories(w);
    let _ = writeln!(
        w,
        r#"  <DefaultExperiment startTime="0" stopTime="10" stepSize="{}"/>"#,
        super::variables::real(about.tick_s)
    );
}

/// `<LogCategories>`.
fn log_categories(w: &mut String) {
    let _ = writeln!(w, "  <LogCategories>");
    let _ = writeln!(
        w,
        r#"    <Category name="logStatusError" description="a refused call or a failed step"/>"#
    );
    let _ = writeln!(w, "  </LogCategories>");
}

/// The XML declaration and the opening `<fmiModelDescription>` of FMI
/// `version`, the GUID under `token` (`guid` in 2.0, `instantiationToken`
/// in 3.0).
fn root(w: &mut String, vars: &[Variable], about: &About, version: &str, token: &str) {
    let _ = writeln!(w, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        w,
        r#"<fmiModelDescription fmiVersion="{version}" modelName="{}" {token}="{}" description="{}" author="clutch-hil" version="{}" generationTool="clutch-hil rig fmu export {}" generationDateAndTime="{}" variableNamingConvention="structured" license="MIT OR Apache-2.0">"#,
        about.model_name(),
        guid(vars),
        esc(&about.description()),
        env!("CARGO_PKG_VERSION"),
        env!("CARGO_PKG_VERSION"),
        about.generated_utc,
    );
}

/// The FMI 2.0 model description of `vars`.
pub fn fmi2(vars: &[Variable], about: &About) -> String {
    let mut x = String::new();
    let w = &mut x;
    root(w, vars, about, "2.0", "guid");
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>"#
    );
    after_interface(w, vars, about);
    let _ = writeln!(w, "  <ModelVariables>");
    for v in vars {
        let (causality, variability, initial) = match (v.causality, v.ty) {
            (Causality::Input, Type::Real) => ("input", "continuous", None),
            (Causality::Input, _) => ("input", "discrete", None),
            (Causality::Output, _) => ("output", "continuous", Some("calculated")),
            (Causality::Parameter, _) => ("parameter", "fixed", Some("exact")),
        };
        let _ = write!(
            w,
            r#"    <ScalarVariable name="{}" valueReference="{}" description="{}" causality="{causality}" variability="{variability}""#,
            esc(&v.name),
            v.vr,
            esc(&v.description)
        );
        if let Some(initial) = initial {
            let _ = write!(w, r#" initial="{initial}""#);
        }
        let ty = match v.ty {
            Type::Real => "Real",
            Type::Integer => "Integer",
            Type::Boolean => "Boolean",
            Type::String => "String",
        };
        let mut attrs = String::new();
        if let Some(u) = v.unit {
            let _ = write!(attrs, r#" unit="{}""#, esc(u));
        }
        if let Some(s) = &v.start {
            let _ = write!(attrs, r#" start="{}""#, esc(s));
        }
        let _ = writeln!(w, ">\n      <{ty}{attrs}/>\n    </ScalarVariable>");
    }
    let _ = writeln!(w, "  </ModelVariables>");
    let _ = writeln!(w, "  <ModelStructure>");
    let outputs: Vec<usize> = (0..vars.len())
        .filter(|&i| vars[i].causality == Causality::Output)
        .collect();
    let _ = writeln!(w, "    <Outputs>");
    for i in &outputs {
        let _ = writeln!(w, r#"      <Unknown index="{}"/>"#, i + 1);
    }
    let _ = writeln!(w, "    </Outputs>");
    let _ = writeln!(w, "    <InitialUnknowns>");
    for i in &outputs {
        let _ = writeln!(w, r#"      <Unknown index="{}"/>"#, i + 1);
    }
    let _ = writeln!(w, "    </InitialUnknowns>");
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    x
}

/// The FMI 3.0 model description of `vars` (co-simulation; value
/// reference 0 is the independent variable `time`).
pub fn fmi3(vars: &[Variable], about: &About) -> String {
    let mut x = String::new();
    let w = &mut x;
    root(w, vars, about, "3.0", "instantiationToken");
    let _ = writeln!(
        w,
        r#"  <CoSimulation modelIdentifier="{MODEL_IDENTIFIER}" canHandleVariableCommunicationStepSize="true" fixedInternalStepSize="{}" canGetAndSetFMUState="true" canSerializeFMUState="false" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" canBeInstantiatedOnlyOncePerProcess="false" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="false"/>"#,
        super::variables::real(about.tick_s)
    );
    after_interface(w, vars, about);
    let _ = writeln!(w, "  <ModelVariables>");
    let _ = writeln!(
        w,
        r#"    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" description="simulated time" unit="s"/>"#
    );
    for v in vars {
        let (causality, variability) = match (v.causality, v.ty) {
            (Causality::Input, Type::Real) => ("input", "continuous"),
            (Causality::Input, _) => ("input", "discrete"),
            (Causality::Output, _) => ("output", "continuous"),
            (Causality::Parameter, _) => ("parameter", "fixed"),
        };
        let ty = match v.ty {
            Type::Real => "Float64",
            Type::Integer => "Int32",
            Type::Boolean => "Boolean",
            Type::String => "String",
        };
        let _ = write!(
            w,
            r#"    <{ty} name="{}" valueReference="{}" description="{}" causality="{causality}" variability="{variability}""#,
            esc(&v.name),
            v.vr,
            esc(&v.description)
        );
        if v.causality == Causality::Output {
            let _ = write!(w, r#" initial="calculated""#);
        }
        if let Some(u) = v.unit {
            let _ = write!(w, r#" unit="{}""#, esc(u));
        }
        match (&v.start, v.ty) {
            (Some(s), Type::String) => {
                let _ = writeln!(w, ">\n      <Start value=\"{}\"/>\n    </{ty}>", esc(s));
            }
            (Some(s), _) => {
                let _ = writeln!(w, r#" start="{}"/>"#, esc(s));
            }
            (None, _) => {
                let _ = writeln!(w, "/>");
            }
        }
    }
    let _ = writeln!(w, "  </ModelVariables>");
    let _ = writeln!(w, "  <ModelStructure>");
    for v in vars.iter().filter(|v| v.causality == Causality::Output) {
        let _ = writeln!(w, r#"    <Output valueReference="{}"/>"#, v.vr);
    }
    for v in vars.iter().filter(|v| v.causality == Causality::Output) {
        let _ = writeln!(w, r#"    <InitialUnknown valueReference="{}"/>"#, v.vr);
    }
    let _ = writeln!(w, "  </ModelStructure>");
    let _ = writeln!(w, "</fmiModelDescription>");
    x
}
