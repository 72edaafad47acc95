//! `rig compare` and `rig sweep`: several runs of one scenario, tabulated.

use std::process::ExitCode;

use controller_rt::ControllerKind;

use super::{CompareArgs, SweepArgs};
use rig_run::error::bad;
use rig_run::metrics::Analysis;
use rig_run::pipeline::{out_dir, run_many};
use rig_run::spec::{self, RunSpec};
use rig_run::trace::RunTrace;

fn controllers_for(list: &[String]) -> anyhow::Result<Vec<String>> {
    if list.is_empty() {
        return Ok(ControllerKind::ALL
            .iter()
            .map(|k| k.name())
            .chain(controller_rt::VARIANTS.iter().map(|v| v.name))
            .map(str::to_string)
            .collect());
    }
    for c in list {
        if controller_rt::resolve_controller(c).is_none() {
            return Err(bad(format!(
                "--controllers: unknown controller \"{c}\" (known: {})",
                spec::controller_names()
            )));
        }
    }
    Ok(list.to_vec())
}

pub fn compare(a: CompareArgs) -> anyhow::Result<ExitCode> {
    let names = controllers_for(&a.controllers)?;
    let specs: Vec<RunSpec> = names
        .iter()
        .map(|c| rig_run::expect::resolve(&a.scenario, Some(c), &a.sets))
        .collect::<Result<_, _>>()?;
    let dir = out_dir(&a.out, &format!("compare-{}", specs[0].scenario))?;
    let results = run_many(&specs, a.mode, &dir)?;
    let rows: Vec<(String, &Analysis)> = names
        .iter()
        .cloned()
        .zip(results.iter().map(|r| &r.1))
        .collect();
    let claims = rig_run::claims::evaluate(&a.scenario, &a.sets, &rows)?;
    let mut table = rig_run::report::compare_markdown(&specs[0].scenario, a.mode.name(), &rows);
    table += &rig_run::report::claims_markdown(&claims);
    std::fs::write(dir.join("compare.md"), &table)?;
    let json = rig_run::report::compare_json(&specs[0].scenario, a.mode.name(), &rows, &claims);
    std::fs::write(
        dir.join("compare.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    let runs: Vec<(&str, &RunTrace)> = names
        .iter()
        .map(|s| s.as_str())
        .zip(results.iter().map(|r| &r.0))
        .collect();
    rig_run::export::plot_run(
        &dir.join("compare.png"),
        &format!("{}: controllers compared", specs[0].scenario),
        &runs,
        &rig_run::export::PlotOptions::around_event(&results[0].0, 1.0, 3.0),
    )?;
    print!("{table}");
    println!("written to {}", dir.display());
    Ok(ExitCode::SUCCESS)
}

/// Parse KEY=FROM:TO:STEP into the key and the values.
pub fn parse_sweep(param: &str) -> anyhow::Result<(String, Vec<f64>)> {
    let err = |why: &str| {
        bad(format!(
            "--param {param}: {why} (expected KEY=FROM:TO:STEP)"
        ))
    };
    let (key, range) = param.split_once('=').ok_or_else(|| err("missing '='"))?;
    let parts: Vec<&str> = range.split(':').collect();
    if parts.len() != 3 {
        return Err(err("need three numbers"));
    }
    let nums: Vec<f64> = parts
        .iter()
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| err("not a number"))?;
    let (from, to, step) = (nums[0], nums[1], nums[2]);
    if !(from.is_finite() && to.is_finite() && step.is_finite()) || step <= 0.0 || to < from {
        return Err(err("need FROM <= TO and STEP > 0"));
    }
    let n = ((to - from) / step + 1e-9).floor() as usize + 1;
    if n > 1000 {
        return Err(err("more than 1000 points"));
    }
    Ok((
        key.trim().to_string(),
        (0..n).map(|i| from + i as f64 * step).collect(),
    ))
}

pub fn sweep(a: SweepArgs) -> anyhow::Result<ExitCode> {
    let (key, values) = parse_sweep(&a.param)?;
    let specs: Vec<RunSpec> = values
        .iter()
        .map(|v| {
            let mut sets = a.sets.clone();
            sets.push(format!("{key}={v}"));
            rig_run::expect::resolve(&a.scenario, Some(&a.controller), &sets)
        })
        .collect::<Result<_, _>>()?;
    let dir = out_dir(
        &a.out,
        &format!("sweep-{}-{}", specs[0].scenario, a.controller),
    )?;
    let results = run_many(&specs, a.mode, &dir)?;
    let points: Vec<(f64, &rig_run::metrics::Metrics)> = values
        .iter()
        .copied()
        .zip(results.iter().map(|r| &r.1.metrics))
        .collect();
    let json = rig_run::report::sweep_json(
        &specs[0].scenario,
        &a.controller,
        &key,
        a.mode.name(),
        &points,
    );
    std::fs::write(
        dir.join("sweep.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    let md = rig_run::report::sweep_markdown(&specs[0].scenario, &a.controller, &key, &points);
    std::fs::write(dir.join("sweep.md"), &md)?;
    let plot: Vec<(f64, f64, f64)> = points
        .iter()
        .map(|(v, m)| (*v, m.shunt_overshoot_pct.unwrap_or(0.0), m.clutch_work_j))
        .collect();
    rig_run::export::plot_sweep(
        &dir.join("sweep.png"),
        &format!("{} / {}: sweep of {key}", specs[0].scenario, a.controller),
        &key,
        &plot,
        (
            "shunt overshoot, active phase [%]",
            "clutch friction work [J]",
        ),
    )?;
    print!("{md}");
    println!("written to {}", dir.display());
    Ok(ExitCode::SUCCESS)
}
