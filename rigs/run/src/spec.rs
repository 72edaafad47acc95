//! Scenarios: built-in TOML files or user files, `--set KEY=VALUE`
//! overrides, and validation into a resolved [`RunSpec`].
//!
//! Every error names the file, the key and the reason, on one line.

use hil_core::error::FieldError;
use std::path::{Path, PathBuf};

use actuator_model::ActuatorParams;
use controller_rt::{ControllerKind, ControllerParams};
use hil_bus::config::TimingSpec;
use hil_core::link::Links;
use hil_core::run_file::PlantSection;
pub use hil_core::run_file::{ExternalSpec, RunFile, EXTERNAL_CONTROLLER};
pub use hil_core::run_mode::RunMode as Mode;
use plant_rt::params::{
    apply_override, deserialize_named, merge, one_line, toml_error, DrivelineParams,
};
use plant_rt::DriveScenario;
use serde::{Deserialize, Serialize};

/// The built-in scenarios, by name.
pub const BUILTIN: [(&str, &str); 5] = [
    ("tip-in", include_str!("../../scenarios/tip-in.toml")),
    (
        "validation-ramp",
        include_str!("../../scenarios/validation-ramp.toml"),
    ),
    ("tip-out", include_str!("../../scenarios/tip-out.toml")),
    (
        "tip-in-latency",
        include_str!("../../scenarios/tip-in-latency.toml"),
    ),
    (
        "endurance",
        include_str!("../../scenarios/endurance-tip-cycles.toml"),
    ),
];

/// Driveline sections that `--set` accepts without the `params.` prefix.
const DRIVELINE_SECTIONS: [&str; 10] = [
    "engine",
    "clutch",
    "damper",
    "transmission",
    "driveshaft",
    "wheel",
    "tire",
    "vehicle",
    "model",
    "sim",
];

/// A bad scenario, parameter or flag: file, key, reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {reason}")]
pub struct SpecError {
    pub file: String,
    pub key: String,
    pub reason: String,
}

/// Everything one run needs, resolved and validated: `run.json` with every
/// section typed ([`RunFile`], the one home of its keys; the processes read
/// the same type with the sections they need). Serialised to `run.json`
/// exactly as the [`RunFile`] it wraps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RunSpec(
    pub RunFile<DriveScenario, DrivelineParams, ControllerParams, ActuatorParams, TimingSpec>,
);

impl std::ops::Deref for RunSpec {
    type Target =
        RunFile<DriveScenario, DrivelineParams, ControllerParams, ActuatorParams, TimingSpec>;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for RunSpec {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: Option<String>,
    #[serde(default)]
    description: String,
    drive: DriveScenario,
    #[serde(default)]
    params: toml::Table,
    #[serde(default)]
    controller: toml::Table,
    #[serde(default)]
    actuator: ActuatorParams,
    /// The plant's model: an FMU instead of the rig's driveline.
    #[serde(default)]
    plant: PlantSection,
    #[serde(default)]
    links: Links,
    #[serde(default)]
    timing: TimingSpec,
    #[serde(default)]
    trace: hil_core::run_file::TraceSection,
    /// `rig test`: expectations and how to run the test (see `crate::expect`).
    #[serde(default)]
    expect: Option<toml::Table>,
    #[serde(default)]
    test: Option<toml::Table>,
    /// `rig search`: the perturbations to search over (see `crate::search`).
    #[serde(default)]
    search: Option<toml::Table>,
}

/// The `[expect]` and `[test]` tables of a scenario file, as written
/// (checked by [`crate::expect::parse_tables`]).
#[derive(Debug, Clone, Default)]
pub struct ScenarioTables {
    /// The file they came from (for error messages).
    pub file: String,
    pub expect: Option<toml::Table>,
    pub test: Option<toml::Table>,
    pub search: Option<toml::Table>,
}

impl RunSpec {
    /// The built-in controller (not for a run with an external ECU: see
    /// [`RunSpec::has_external_controller`]).
    pub fn kind(&self) -> ControllerKind {
        controller_rt::resolve_controller(&self.controller)
            .expect("validated at resolve time (an external controller has no kind)")
            .0
    }

    /// Resolve a scenario (built-in name or path) with overrides; an explicit
    /// `controller` replaces the scenario's. Its `[expect]`/`[test]` tables
    /// are not checked here: commands that run a scenario use
    /// [`crate::expect::resolve`].
    pub fn resolve(
        scenario: &str,
        controller: Option<&str>,
        sets: &[String],
    ) -> Result<RunSpec, SpecError> {
        Self::resolve_with_tables(scenario, controller, sets).map(|(spec, _)| spec)
    }

    /// [`RunSpec::resolve`], also returning the file's test tables.
    pub fn resolve_with_tables(
        scenario: &str,
        controller: Option<&str>,
        sets: &[String],
    ) -> Result<(RunSpec, ScenarioTables), SpecError> {
        let (file, mut doc, source) = scenario_document(scenario)?;
        let err = |key: &str, reason: String| SpecError {
            file: file.clone(),
            key: key.to_string(),
            reason,
        };
        apply_sets(&mut doc, sets)?;
        if let Some(c) = controller {
            apply_override(&mut doc, &format!("controller.name=\"{c}\"")).map_err(|e| {
                SpecError {
                    file: "--controller".into(),
                    key: e.key,
                    reason: e.reason,
                }
            })?;
        }
        let f: ScenarioFile = deserialize_named(doc).map_err(|e| err(&e.key, e.reason))?;
        let tables = ScenarioTables {
            file: file.clone(),
            expect: f.expect.clone(),
            test: f.test.clone(),
            search: f.search.clone(),
        };
        f.drive
            .validate()
            .map_err(|e| err(&format!("drive.{}", e.key), e.reason))?;

        let mut params_doc = DrivelineParams::default_value();
        merge(&mut params_doc, toml::Value::Table(f.params));
        let params = DrivelineParams::from_value(params_doc)
            .map_err(|e| err(&format!("params.{}", e.key), e.reason))?;
        params
            .gear_ratio(f.drive.gear)
            .map_err(|e| err("drive.gear", e.reason))?;

        let (name, kind, controller_params) = controller_section(f.controller, &file)?;
        controller_params
            .validate()
            .map_err(|e| field_err(&file, e))?;
        f.actuator
            .validate(params.clutch.nominal_clamp_force_n)
            .map_err(|e| field_err(&file, e))?;
        f.links.validate().map_err(|e| field_err(&file, e))?;
        // A phase must fit in its loop's period (the ECU's is `controller.period_ms`).
        let plant_period_ns = hil_core::run_file::tick_ns(params.sim.tick_s);
        let controller_period_ns = controller_params
            .period_ticks(params.sim.tick_s)
            .map_err(|e| field_err(&file, e))?
            * plant_period_ns;
        f.timing
            .validate_with_periods(plant_period_ns, controller_period_ns)
            .map_err(|e| field_err(&file, e))?;
        if (f.actuator.tick_s - params.sim.tick_s).abs() > 1e-12 {
            return Err(err(
                "actuator.tick_s",
                format!("must equal params.sim.tick_s ({} s)", params.sim.tick_s),
            ));
        }
        // Delays must fit the links' in-flight buffers (same sizes in every mode).
        check_links(&f.links, params.sim.tick_s).map_err(|e| field_err(&file, e))?;
        let plant = checked_plant(
            plant_section(f.plant, scenario, &source, sets),
            &params,
            &f.drive,
            &file,
        )?;
        controller_rt::Ecu::new(kind, &controller_params, &params, f.drive.gear)
            .map_err(|e| field_err(&file, e))?;
        let spec = RunSpec(RunFile {
            scenario: f.name.unwrap_or_else(|| {
                Path::new(scenario)
                    .file_stem()
                    .map_or(scenario.to_string(), |s| s.to_string_lossy().into_owned())
            }),
            description: f.description,
            source,
            drive: f.drive,
            params,
            controller: name,
            controller_params,
            actuator: f.actuator,
            plant,
            links: f.links,
            timing: f.timing,
            overrides: sets.to_vec(),
            external: Vec::new(),
            trace: f.trace,
        });
        Ok((spec, tables))
    }
}

/// `[controller]`: its name (default gain-scheduled), the law it names and
/// its options, a named variant's settings filled in where the scenario
/// and `--set` leave them.
fn controller_section(
    mut ctrl: toml::Table,
    file: &str,
) -> Result<(String, controller_rt::ControllerKind, ControllerParams), SpecError> {
    let err = |key: &str, reason: String| SpecError {
        file: file.to_string(),
        key: key.to_string(),
        reason,
    };
    let name = match ctrl.remove("name") {
        None => "gain-scheduled".to_string(),
        Some(toml::Value::String(s)) => s,
        Some(other) => {
            return Err(err(
                "controller.name",
                format!("must be a string, got {other}"),
            ))
        }
    };
    let Some((kind, variant_sets)) = controller_rt::resolve_controller(&name) else {
        return Err(err(
            "controller.name",
            format!(
                "unknown controller \"{name}\" (known: {})",
                controller_names()
            ),
        ));
    };
    // A named variant sets its options unless the scenario or --set does.
    for (key, value) in variant_sets {
        if !ctrl.contains_key(*key) {
            let v: toml::Table =
                toml::from_str(&format!("v = {value}")).expect("variant values are TOML");
            ctrl.insert(key.to_string(), v["v"].clone());
        }
    }
    let controller_params: ControllerParams = deserialize_named(toml::Value::Table(ctrl))
        .map_err(|e| err(&format!("controller.{}", e.key), e.reason))?;
    Ok((name, kind, controller_params))
}

/// The plant must start: the rig's driveline in its initial operating
/// point (e.g. a cruise speed), or the FMU checked, mapped and initialized
/// there. The section comes back with what the FMU lacks and ignores.
fn checked_plant(
    mut plant: PlantSection,
    params: &DrivelineParams,
    drive: &DriveScenario,
    file: &str,
) -> Result<PlantSection, SpecError> {
    let err = |key: &str, reason: String| SpecError {
        file: file.to_string(),
        key: key.to_string(),
        reason,
    };
    let fmu = plant_fmu::import::FmuSource::of(&plant);
    let (_, gaps) = plant_fmu::plant_task(params, drive, fmu.as_ref(), 0).map_err(|e| match e {
        plant_fmu::PlantError::Param(e) => {
            let key = e
                .key
                .strip_prefix("scenario.")
                .map(|k| format!("drive.{k}"))
                .unwrap_or(e.key);
            err(&key, e.reason)
        }
        plant_fmu::PlantError::Fmu(e) => {
            let key = match e.variable() {
                Some(_) if matches!(e, plant_fmu::import::PlantFmuError::UnknownKey { .. }) => {
                    "plant.fmu_map".to_string()
                }
                _ => "plant.fmu".to_string(),
            };
            err(&key, e.to_string())
        }
    })?;
    plant.missing = gaps.missing.iter().map(|s| s.to_string()).collect();
    plant.ignored_inputs = gaps.ignored_inputs.iter().map(|s| s.to_string()).collect();
    Ok(plant)
}

/// The `[plant]` section with its FMU's path made absolute: a path given
/// with `--set` (or in a built-in scenario) is relative to the current
/// folder, one written in a scenario file to that file's folder.
fn plant_section(
    mut plant: PlantSection,
    scenario: &str,
    source: &str,
    sets: &[String],
) -> PlantSection {
    if let Some(fmu) = plant.fmu.take() {
        let path = Path::new(&fmu);
        // `plant.fmu=…` itself (not `plant.fmu_map.…`, which leaves the path where it was written).
        let from_set = sets.iter().any(|s| {
            s.split_once('=')
                .is_some_and(|(k, _)| k.trim() == "plant.fmu")
        });
        let base = match Path::new(scenario).parent() {
            Some(dir) if !from_set && source != "built-in" && path.is_relative() => {
                dir.to_path_buf()
            }
            _ => PathBuf::new(),
        };
        let joined = base.join(path);
        plant.fmu = Some(plant_fmu::import::absolute(&joined).display().to_string());
    }
    plant
}

/// A scenario's TOML document as written (built-in name or path), with the
/// name error messages use and its source ("built-in" or the path).
pub fn scenario_document(scenario: &str) -> Result<(String, toml::Value, String), SpecError> {
    let (file, text, source) = match BUILTIN.iter().find(|(n, _)| *n == scenario) {
        Some((name, text)) => (
            format!("{name} (built-in)"),
            text.to_string(),
            "built-in".to_string(),
        ),
        None => {
            let path = Path::new(scenario);
            let text = std::fs::read_to_string(path).map_err(|e| SpecError {
                file: scenario.to_string(),
                key: "(file)".into(),
                reason: if path.exists() {
                    one_line(&e.to_string())
                } else {
                    format!(
                        "no such file, and not a built-in scenario ({})",
                        builtin_names()
                    )
                },
            })?;
            (scenario.to_string(), text, scenario.to_string())
        }
    };
    let err = |key: &str, reason: String| SpecError {
        file: file.clone(),
        key: key.to_string(),
        reason,
    };
    let doc: toml::Value = toml::from_str(&text).map_err(|e| {
        let pe = toml_error(&text, &e);
        err(&pe.key, pe.reason)
    })?;
    Ok((file, doc, source))
}

/// Where a `--set` key's value lives in the resolved [`RunSpec`]'s JSON
/// (`run.json`): `controller.gain` → `controller_params.gain`,
/// `clutch.mu_slip` → `params.clutch.mu_slip`, the rest as written.
pub fn spec_path(key: &str) -> String {
    match key.split_once('.') {
        Some(("controller", rest)) => format!("controller_params.{rest}"),
        Some((first, _)) if DRIVELINE_SECTIONS.contains(&first) => format!("params.{key}"),
        _ => key.to_string(),
    }
}

/// Applies `--set KEY=VALUE` overrides to a scenario document (driveline keys
/// may omit the `params.` prefix), as [`RunSpec::resolve`] does.
pub fn apply_sets(doc: &mut toml::Value, sets: &[String]) -> Result<(), SpecError> {
    for set in sets {
        let mapped = match set.split_once('.') {
            Some((first, _)) if DRIVELINE_SECTIONS.contains(&first) => format!("params.{set}"),
            _ => set.clone(),
        };
        apply_override(doc, &mapped).map_err(|e| SpecError {
            file: "--set".into(),
            key: e.key,
            reason: e.reason,
        })?;
    }
    Ok(())
}

/// Builds every link as the loops do, so a delay longer than a link holds is
/// bad input up front, not a process failing at start-up.
fn check_links(links: &Links, tick_s: f64) -> Result<(), FieldError> {
    use hil_core::link::{ActuatorLink, CommandLink, SensorLink};
    fn named(name: &'static str) -> impl Fn(FieldError) -> FieldError {
        move |e| e.under(&format!("links.{name}"))
    }
    SensorLink::new(&links.sensors_controller, tick_s).map_err(named("sensors_controller"))?;
    CommandLink::new(&links.controller_actuator, tick_s).map_err(named("controller_actuator"))?;
    ActuatorLink::new(&links.actuator_plant, tick_s).map_err(named("actuator_plant"))?;
    CommandLink::new(&links.controller_plant, tick_s).map_err(named("controller_plant"))?;
    Ok(())
}

/// A typed validation error of the bus's run-spec sections → SpecError.
fn field_err(file: &str, e: FieldError) -> SpecError {
    SpecError {
        file: file.to_string(),
        key: e.key,
        reason: e.reason,
    }
}

pub fn builtin_names() -> String {
    BUILTIN
        .iter()
        .map(|(n, _)| *n)
        .collect::<Vec<_>>()
        .join(", ")
}

pub fn controller_names() -> String {
    ControllerKind::ALL
        .iter()
        .map(|k| k.name())
        .chain(controller_rt::VARIANTS.iter().map(|v| v.name))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The run spec's file in a run folder. Written once per run, atomically
/// (`rig run` in-process; the orchestrator for the processes, which read it
/// with `--spec`), and read back through [`RunSpec`].
pub const RUN_JSON: &str = "run.json";

impl RunSpec {
    /// Writes `DIR/run.json` atomically ([`hil_bus::files::write_atomic`]).
    pub fn write_run_json(
        &self,
        dir: &Path,
    ) -> Result<std::path::PathBuf, hil_bus::files::FileError> {
        let path = dir.join(RUN_JSON);
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| hil_bus::files::FileError::new(&path, "serialise", e.into()))?;
        hil_bus::files::write_atomic(&path, text.as_bytes())?;
        Ok(path)
    }

    /// Reads a `run.json` back; the error names the file.
    pub fn read_run_json(path: &Path) -> Result<RunSpec, hil_bus::files::ReadError> {
        use hil_bus::files::ReadError;
        let text = std::fs::read_to_string(path).map_err(|e| ReadError::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| ReadError::parse(path, format!("not a run spec: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_resolve() {
        for (name, _) in BUILTIN {
            let s = RunSpec::resolve(name, None, &[]).unwrap();
            assert_eq!(s.scenario, name);
        }
        let s = RunSpec::resolve(
            "tip-in",
            Some("linear"),
            &["controller.gain=800".into(), "model.backlash=off".into()],
        )
        .unwrap();
        assert_eq!(s.controller, "linear");
        assert_eq!(s.controller_params.gain, 800.0);
        assert_eq!(s.params.model.backlash, plant_rt::params::Switch::Off);
    }

    #[test]
    fn errors_name_file_and_key() {
        let e = RunSpec::resolve("tip-in", None, &["vehicle.mass_kg=-1".into()]).unwrap_err();
        assert_eq!(e.key, "params.vehicle.mass_kg");
        assert!(e.file.contains("tip-in"));
        let e = RunSpec::resolve("tip-in", Some("pid"), &[]).unwrap_err();
        assert_eq!(e.key, "controller.name");
        let e = RunSpec::resolve("nope.toml", None, &[]).unwrap_err();
        assert_eq!(e.file, "nope.toml");
        let e = RunSpec::resolve("tip-in", None, &["drive.gear=9".into()]).unwrap_err();
        assert_eq!(e.key, "drive.gear");
        let e = RunSpec::resolve(
            "tip-in",
            None,
            &["links.controller_actuator.drop_prob=2".into()],
        )
        .unwrap_err();
        assert_eq!(e.key, "links.controller_actuator.drop_prob", "{e}");
    }

    /// run.json is written atomically (nothing half-written, no temporary
    /// left) and read back as the same spec; a damaged one names the file.
    #[test]
    fn run_json_round_trips_and_a_damaged_one_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let spec = RunSpec::resolve(
            "tip-in",
            Some("gain-scheduled"),
            &["controller.gain=300".into()],
        )
        .unwrap();
        let path = spec.write_run_json(dir.path()).unwrap();
        assert_eq!(path, dir.path().join(RUN_JSON));
        assert!(!hil_bus::files::temp_path(&path).exists());
        let back = RunSpec::read_run_json(&path).unwrap();
        assert_eq!(
            serde_json::to_value(&back).unwrap(),
            serde_json::to_value(&spec).unwrap()
        );
        std::fs::write(&path, "{\"scenario\": 3}").unwrap();
        let e = RunSpec::read_run_json(&path).unwrap_err().to_string();
        assert!(e.contains("run.json: not valid: not a run spec"), "{e}");
    }

    /// The rig's `run.json` is read back by each process's typed view of the
    /// one schema ([`RunFile`]), with the values the rig resolved.
    #[test]
    fn every_process_reads_the_rigs_run_json_through_its_view() {
        for (name, _) in BUILTIN {
            let spec = RunSpec::resolve(name, None, &["controller.period_ms=5".into()]).unwrap();
            let text = serde_json::to_string_pretty(&spec).unwrap();
            let tick_s = spec.params.sim.tick_s;
            let ecu_ticks = spec.ecu_period_ticks(tick_s).unwrap();
            assert_eq!(ecu_ticks, 5);

            let plant: plant_rt::PlantRun<TimingSpec> = serde_json::from_str(&text).unwrap();
            assert_eq!((&plant.params, &plant.drive), (&spec.params, &spec.drive));
            assert_eq!(plant.ecu_period_ticks(tick_s), Ok(ecu_ticks), "{name}");
            assert_eq!((&plant.links, &plant.timing), (&spec.links, &spec.timing));

            let act: actuator_model::ActuatorRun<TimingSpec> = serde_json::from_str(&text).unwrap();
            assert_eq!((&act.actuator, &act.params), (&spec.actuator, &spec.params));
            assert_eq!(act.ecu_period_ticks(tick_s), Ok(ecu_ticks), "{name}");

            let ecu: controller_rt::ControllerRun<TimingSpec> =
                serde_json::from_str(&text).unwrap();
            assert_eq!(ecu.controller, spec.controller);
            assert_eq!(ecu.controller_params, spec.controller_params);
            assert_eq!(ecu.drive.gear, spec.drive.gear);

            let back: RunSpec = serde_json::from_str(&text).unwrap();
            assert_eq!(back, spec, "{name}: the rig reads its own run.json back");
        }
    }
}
