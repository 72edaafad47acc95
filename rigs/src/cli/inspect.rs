//! `rig inspect`: a recording read back without a display; `--diff`.

use std::process::ExitCode;

use serde_json::json;

use super::InspectArgs;
use rig_run::error::bad;

/// The run spec beside a recording (`run.json` in its folder), or — for a
/// bare `.rrd` with no `run.json` beside it — the built-in tip-in's
/// defaults, with a note saying so. A `run.json` that is there but cannot
/// be read or parsed is bad input (one line naming it), never replaced by
/// defaults: the metrics would be computed with another run's parameters.
pub fn spec_beside(
    trace: &std::path::Path,
) -> anyhow::Result<(rig_run::spec::RunSpec, Option<String>)> {
    let path = trace
        .parent()
        .map(|d| d.join("run.json"))
        .filter(|p| p.exists());
    let Some(path) = path else {
        let spec =
            rig_run::spec::RunSpec::resolve("tip-in", None, &[]).map_err(|e| bad(e.to_string()))?;
        return Ok((
            spec,
            Some(format!(
                "no run.json beside {}: the metrics use the built-in tip-in's parameters",
                trace.display()
            )),
        ));
    };
    let spec = rig_run::spec::RunSpec::read_run_json(&path).map_err(|e| bad(e.to_string()))?;
    Ok((spec, None))
}

pub fn inspect(a: InspectArgs) -> anyhow::Result<ExitCode> {
    if !a.trace.exists() {
        return Err(bad(format!("{}: no such file", a.trace.display())));
    }
    let unreadable = |e: viewer::error::ReadError| {
        bad(format!("{}: not a readable .rrd: {e:#}", a.trace.display()))
    };
    let (spec, defaults_note) = spec_beside(&a.trace)?;
    // Said once the file has read: an unreadable one gets its one line.
    let note = || {
        if let Some(note) = &defaults_note {
            eprintln!("rig inspect: {note}");
        }
    };
    let tolerance_diff = a.lead_ms.is_some() || a.lag_ms.is_some() || a.out.is_some();
    if let (None, Some(other), false) = (&a.assess, &a.diff, tolerance_diff) {
        return plain_diff(&a, other, &note);
    }
    if a.assess.is_some() || a.diff.is_some() {
        let t = viewer::rrd::read_trace(&a.trace).map_err(unreadable)?;
        note();
        if let Some(scenario) = &a.assess {
            return super::inspect_assess::assess(&a, &t, scenario);
        }
        return super::inspect_assess::tolerance_diff(&a, &t);
    }
    if a.out.is_some() || a.lead_ms.is_some() || a.lag_ms.is_some() {
        return Err(bad(
            "--lead-ms, --lag-ms and --out need --diff BASELINE.rrd",
        ));
    }
    // One pass: the summary, the metrics and the link ages (from the
    // consumption map, recordings of bus ABI 2 on), never the whole trace.
    let read = rig_run::read_back::read(&a.trace, &spec).map_err(unreadable)?;
    note();
    let summary = read.summary;
    // Why the metrics could not be computed, as the recording says it.
    let not_computable = read
        .analysis
        .as_ref()
        .err()
        .map(rig_run::error::one_line_error);
    let analysis = read.analysis.ok();
    let metrics = analysis.as_ref().map(|a| &a.metrics);
    let warnings = analysis.as_ref().map(|a| &a.warnings);
    let links = read.links.ok().flatten();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &json!({"summary": summary, "metrics": metrics, "warnings": warnings, "links": links, "metrics_error": not_computable})
            )?
        );
    } else {
        print!("{summary}");
        match &metrics {
            Some(m) => {
                println!("metrics (recomputed from the recording):");
                let v = serde_json::to_value(m)?;
                for (k, val) in v.as_object().into_iter().flatten() {
                    println!("  {k:<24} {val}");
                }
            }
            None => println!(
                "metrics: not computable: {}",
                not_computable.as_deref().unwrap_or("-")
            ),
        }
        if let Some(links) = &links {
            println!("links (age of the consumed sample at use, from the consumption map):");
            for l in rig_run::links::describe(links) {
                println!("  {l}");
            }
        }
        match warnings {
            Some(w) if w.is_empty() => println!("warnings: none"),
            Some(w) => {
                for w in w {
                    println!("WARNING {}: {}", w.kind, w.detail);
                }
            }
            None => {}
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `--diff OTHER`: the two recordings compared signal by signal, exactly or
/// within `--rel-tol` / `--abs-tol`, a window of each at a time
/// ([`viewer::diff_files`]); exit 1 when they differ.
fn plain_diff(
    a: &InspectArgs,
    other: &std::path::Path,
    note: &dyn Fn(),
) -> anyhow::Result<ExitCode> {
    let d = viewer::diff_files(&a.trace, other, a.rel_tol, a.abs_tol).map_err(|e| {
        bad(format!(
            "{}: not a readable .rrd: {e:#}",
            e.path().display()
        ))
    })?;
    note();
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({"equal": d.is_equal(), "report": d.to_string()}))?
        );
    } else {
        print!("{d}");
        println!(
            "{}",
            if d.is_equal() {
                "recordings are equal within tolerance"
            } else {
                "recordings DIFFER"
            }
        );
    }
    Ok(if d.is_equal() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
