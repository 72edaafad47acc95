//! The spec a replay runs: the recorded one (run.json), with `--set`
//! controller changes applied (a what-if).

use crate::error::bad as bad_input;
use crate::spec::RunSpec;

/// The recorded spec, with `--set` controller changes applied:
/// `controller.KEY=VALUE` changes a parameter of the recorded controller;
/// `controller=NAME` replaces the recorded controller (an external one
/// included) by a built-in one on the recorded schedule.
pub fn replay_spec(run_dir: &std::path::Path, sets: &[String]) -> anyhow::Result<(RunSpec, bool)> {
    let spec = RunSpec::read_run_json(&run_dir.join(crate::spec::RUN_JSON))
        .map_err(|e| bad_input(e.to_string()))?;
    if sets.is_empty() {
        return Ok((spec, true));
    }
    let mut replacement: Option<String> = None;
    let mut params = Vec::new();
    for s in sets {
        let (key, value) = s.split_once('=').unwrap_or((s.as_str(), ""));
        if key == "controller" {
            let name = value.trim().trim_matches('"').to_string();
            if controller_rt::resolve_controller(&name).is_none() {
                return Err(bad_input(format!(
                    "--set {s}: unknown controller \"{name}\" (known: {})",
                    crate::spec::controller_names()
                )));
            }
            replacement = Some(name);
            continue;
        }
        if !key.starts_with("controller.")
            || key == "controller.name"
            || key == "controller.period_ms"
        {
            return Err(bad_input(format!(
                "--set {s}: replay can change the controller (controller=NAME) and its parameters (controller.KEY=VALUE) only, not its period: the recording fixes the rest"
            )));
        }
        params.push(s.clone());
    }
    let name = replacement
        .clone()
        .unwrap_or_else(|| spec.controller.clone());
    if spec.has_external_controller() && replacement.is_none() {
        return Err(bad_input(format!(
            "--set {}: the recorded controller is external (its outputs replay as recorded): replace it with --set controller=NAME to change parameters",
            params.join(" ")
        )));
    }
    let scenario = if spec.source == "built-in" {
        spec.scenario.clone()
    } else {
        spec.source.clone()
    };
    let mut all = spec.overrides.clone();
    all.extend(params.iter().cloned());
    let changed = RunSpec::resolve(&scenario, Some(&name), &all)?;
    if changed.controller_params.period_ms != spec.controller_params.period_ms {
        return Err(bad_input(format!(
            "--set controller={name}: its period ({} ms) differs from the recorded schedule's ({} ms)",
            changed.controller_params.period_ms, spec.controller_params.period_ms
        )));
    }
    let mut out = spec;
    out.controller = name;
    out.controller_params = changed.0.controller_params;
    out.overrides = all;
    out.overrides
        .extend(replacement.map(|n| format!("controller={n}")));
    Ok((out, false))
}
