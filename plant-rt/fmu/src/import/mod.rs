//! Import: an FMI 2.0 co-simulation FMU as the plant's model. The `fmi`
//! crate unpacks the archive, parses the model description and loads the
//! binary; this module checks the FMU against the rig's signals before any
//! run (a wrong FMU is bad input, named), maps its variables, initializes it
//! in the scenario's start and steps it one plant tick per `fmi2DoStep`.
//!
//! The mapping (`[plant.fmu_map]`, rig name → FMU variable) defaults to the
//! rig's own names ([`crate::signals`]), which an FMU written by `rig fmu
//! export` uses; parameters whose names are the rig's parameter paths
//! (`clutch.mu_slip`) are set from the run's parameters.

mod check;
mod log_capture;

use std::collections::BTreeMap;
use std::ffi::CString;
use std::path::{Path, PathBuf};

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use plant_rt::{
    DriveScenario, DrivelineParams, ModelFault, ModelInputs, ModelOutputs, PlantModel, Speeds,
};

pub use check::{Mapping, PlantFmuError};

/// What an FMU lacks of the rig's plant interface (none for an FMU written
/// by `rig fmu export`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Gaps {
    /// Outputs it does not give: NaN in the trace (flags 0), metrics null.
    pub missing: Vec<&'static str>,
    /// Inputs it does not take.
    pub ignored_inputs: Vec<&'static str>,
}

impl Gaps {
    pub fn is_empty(&self) -> bool {
        self.missing.is_empty() && self.ignored_inputs.is_empty()
    }
}

use crate::params::{self, Value};
use crate::signals::{Get, Set, OUTPUTS};

/// An FMU stepping as the plant.
pub struct FmuPlant {
    /// The unpacked archive (the binary is loaded from it).
    _import: Fmi2Import,
    instance: InstanceCS,
    /// File name, for messages.
    name: String,
    /// Real inputs set every tick: (value reference, which) —
    /// 0 demand, 1 clamp force, 2 gradient.
    real_inputs: Vec<(u32, usize)>,
    real_input_vrs: Vec<u32>,
    real_input_values: Vec<f64>,
    /// Outputs read every tick, and where each goes.
    output_vrs: Vec<u32>,
    output_sets: Vec<Set>,
    output_values: Vec<f64>,
    /// engine, wheel, vehicle speed.
    speed_vrs: [u32; 3],
    gear: u32,
    /// The first failed call, ending the run.
    fault: Option<ModelFault>,
}

/// The FMU named in a run and how its variables map to the rig's signals.
#[derive(Debug, Clone, PartialEq)]
pub struct FmuSource {
    pub path: PathBuf,
    pub map: BTreeMap<String, String>,
    /// The FMU's own parameters to set.
    pub params: BTreeMap<String, f64>,
}

impl FmuSource {
    /// The FMU a run's `[plant]` section names, if any.
    pub fn of(section: &hil_core::run_file::PlantSection) -> Option<FmuSource> {
        section.fmu.as_ref().map(|p| FmuSource {
            path: PathBuf::from(p),
            map: section.fmu_map.clone(),
            params: section.fmu_params.clone(),
        })
    }
}

impl FmuPlant {
    /// Opens, checks and initializes `source` in the scenario's start; also
    /// the rig signals the FMU does not give (recorded NaN, flags 0).
    pub fn open(
        source: &FmuSource,
        params: &DrivelineParams,
        scenario: &DriveScenario,
    ) -> Result<(FmuPlant, Gaps), PlantFmuError> {
        let name = source.path.display().to_string();
        let import = check::import(&source.path)?;
        let m = check::mapping(&import, &name, &source.map, &source.params)?;
        log_capture::install();
        let fail = |call: &str, e: fmi::fmi2::Fmi2Error| PlantFmuError::Call {
            fmu: name.clone(),
            call: call.to_string(),
            status: e.to_string(),
            log: log_capture::take("plant"),
        };
        let mut instance =
            import
                .instantiate_cs("plant", false, true)
                .map_err(|e| PlantFmuError::Call {
                    fmu: name.clone(),
                    call: "fmi2Instantiate".into(),
                    status: e.to_string(),
                    log: log_capture::take("plant"),
                })?;
        instance
            .setup_experiment(None, 0.0, None)
            .map_err(|e| fail("fmi2SetupExperiment", e))?;
        set_parameters(&mut instance, &m, params, scenario, &source.params)
            .map_err(|e| fail("fmi2Set* (parameters)", e))?;
        instance
            .enter_initialization_mode()
            .map_err(|e| fail("fmi2EnterInitializationMode", e))?;
        let initial = [
            scenario.engine_torque.initial(),
            params.clutch.nominal_clamp_force_n,
            scenario.road_gradient_rad,
        ];
        let real_inputs: Vec<(u32, usize)> = m
            .inputs
            .iter()
            .filter_map(|(i, vr)| (*i < 3).then_some((*vr, *i)))
            .collect();
        let vrs: Vec<u32> = real_inputs.iter().map(|r| r.0).collect();
        let values: Vec<f64> = real_inputs.iter().map(|r| initial[r.1]).collect();
        instance
            .set_real(&vrs, &values)
            .map_err(|e| fail("fmi2SetReal (inputs)", e))?;
        if let Some((_, vr)) = m.inputs.iter().find(|(i, _)| *i == 3) {
            instance
                .set_integer(&[*vr], &[scenario.gear as i32])
                .map_err(|e| fail("fmi2SetInteger (gear)", e))?;
        }
        instance
            .exit_initialization_mode()
            .map_err(|e| fail("fmi2ExitInitializationMode", e))?;
        let outputs: Vec<(u32, Set)> = m
            .outputs
            .iter()
            .map(|(i, vr)| (*vr, OUTPUTS[*i].what.1))
            .collect();
        let speed = |n: &str| m.output_vr(n).expect("required outputs are mapped");
        Ok((
            FmuPlant {
                real_input_values: values,
                real_input_vrs: vrs,
                real_inputs,
                output_vrs: outputs.iter().map(|o| o.0).collect(),
                output_sets: outputs.iter().map(|o| o.1).collect(),
                output_values: vec![0.0; outputs.len()],
                speed_vrs: [
                    speed("engine_speed"),
                    speed("wheel_speed"),
                    speed("vehicle_speed"),
                ],
                gear: scenario.gear,
                fault: None,
                instance,
                _import: import,
                name,
            },
            Gaps {
                missing: m.missing,
                ignored_inputs: m.ignored_inputs,
            },
        ))
    }

    fn set_inputs(&mut self, u: &ModelInputs) -> Result<(), fmi::fmi2::Fmi2Error> {
        let all = [
            u.engine_torque_request_nm,
            u.clamp_force_n,
            u.road_gradient_rad,
        ];
        for (v, (_, which)) in self.real_input_values.iter_mut().zip(&self.real_inputs) {
            *v = all[*which];
        }
        self.instance
            .set_real(&self.real_input_vrs, &self.real_input_values)
            .map(|_| ())
    }

    fn record(&mut self, call: &str, t_s: Option<f64>, e: fmi::fmi2::Fmi2Error) {
        if self.fault.is_none() {
            let at = t_s.map_or(String::new(), |t| format!(" at t = {t:.3} s"));
            let log = log_capture::take("plant");
            self.fault = Some(ModelFault(format!(
                "plant FMU {}: {call}{at} returned {e}{}",
                self.name,
                if log.is_empty() {
                    String::new()
                } else {
                    format!(": {log}")
                }
            )));
        }
    }
}

impl PlantModel for FmuPlant {
    fn outputs(&mut self, u: &ModelInputs) -> ModelOutputs {
        let mut o = ModelOutputs {
            clamp_force_n: u.clamp_force_n.max(0.0),
            ..nan_outputs()
        };
        if let Err(e) = self.set_inputs(u) {
            self.record("fmi2SetReal", None, e);
            return o;
        }
        if let Err(e) = self
            .instance
            .get_real(&self.output_vrs, &mut self.output_values)
        {
            self.record("fmi2GetReal", None, e);
            return o;
        }
        for (set, v) in self.output_sets.iter().zip(&self.output_values) {
            set(&mut o, *v);
        }
        o
    }

    fn speeds(&mut self) -> Speeds {
        let mut v = [f64::NAN; 3];
        if let Err(e) = self.instance.get_real(&self.speed_vrs, &mut v) {
            self.record("fmi2GetReal", None, e);
        }
        Speeds {
            engine_rad_s: v[0],
            wheel_rad_s: v[1],
            vehicle_mps: v[2],
        }
    }

    fn step(&mut self, u: &ModelInputs, t_s: f64, h_s: f64) -> Result<(), ModelFault> {
        if let Some(f) = &self.fault {
            return Err(f.clone());
        }
        if let Err(e) = self.set_inputs(u) {
            self.record("fmi2SetReal", Some(t_s), e);
        } else if let Err(e) = self.instance.do_step(t_s, h_s, true) {
            self.record("fmi2DoStep", Some(t_s), e);
        }
        match &self.fault {
            Some(f) => Err(f.clone()),
            None => Ok(()),
        }
    }

    fn gear(&self) -> u32 {
        self.gear
    }
}

/// The warning for what the FMU at `fmu` lacks: the outputs `missing`
/// and the inputs `ignored` (either list may be empty, not both).
pub fn gaps_warning<A: AsRef<str>, B: AsRef<str>>(
    fmu: &str,
    missing: &[A],
    ignored: &[B],
) -> String {
    fn join<S: AsRef<str>>(v: &[S]) -> String {
        v.iter()
            .map(AsRef::as_ref)
            .collect::<Vec<&str>>()
            .join(", ")
    }
    let mut parts = Vec::new();
    if !missing.is_empty() {
        parts.push(format!(
            "gives no {} (recorded as NaN, flags as 0; the metrics on {} are null)",
            join(missing),
            if missing.len() == 1 { "it" } else { "them" }
        ));
    }
    if !ignored.is_empty() {
        parts.push(format!(
            "takes no {} input (the scenario's value does not reach it)",
            join(ignored)
        ));
    }
    format!("the plant FMU {fmu} {}", parts.join("; it "))
}

/// Every output NaN: what a model that gives nothing reports.
fn nan_outputs() -> ModelOutputs {
    let mut o = ModelOutputs::default();
    for p in &OUTPUTS {
        let (_, set): (Get, Set) = p.what;
        set(&mut o, f64::NAN);
    }
    o
}

/// Sets the FMU's parameters that carry the rig's names: the driveline's
/// (by path) and, for an FMU written by `rig fmu export`, the initial speed.
fn set_parameters(
    instance: &mut InstanceCS,
    m: &Mapping,
    params: &DrivelineParams,
    scenario: &DriveScenario,
    own: &BTreeMap<String, f64>,
) -> Result<(), fmi::fmi2::Fmi2Error> {
    for p in params::flatten(params) {
        let Some(vr) = m.parameter_vr(&p.name) else {
            continue;
        };
        match p.value {
            Value::Real(x) => instance.set_real(&[vr], &[x]).map(|_| ())?,
            Value::Integer(n) => instance.set_integer(&[vr], &[n as i32]).map(|_| ())?,
            Value::String(s) => {
                let s = CString::new(s).map_err(|_| fmi::fmi2::Fmi2Error::Error)?;
                instance.set_string(&[vr], &[s])?
            }
        }
    }
    if let (Some(given), Some(speed)) = (
        m.parameter_vr("initial_speed_given"),
        m.parameter_vr("initial_vehicle_speed"),
    ) {
        instance.set_boolean(&[given], &[i32::from(scenario.initial_speed_mps.is_some())])?;
        if let Some(v) = scenario.initial_speed_mps {
            instance.set_real(&[speed], &[v])?;
        }
    }
    for (name, value) in own {
        let Some((vr, ty)) = m.parameter(name) else {
            continue; // checked in `check::mapping`
        };
        match ty {
            check::ParamType::Real => instance.set_real(&[vr], &[*value]).map(|_| ())?,
            check::ParamType::Integer => {
                instance.set_integer(&[vr], &[*value as i32]).map(|_| ())?
            }
            check::ParamType::Boolean => {
                instance.set_boolean(&[vr], &[*value as i32]).map(|_| ())?
            }
            check::ParamType::String => {}
        }
    }
    Ok(())
}

/// `path` as a run names it: absolute (the processes run elsewhere).
pub fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}
