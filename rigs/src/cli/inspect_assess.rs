//! `rig inspect TRACE.rrd --assess SCENARIO.toml` (a recording judged by a
//! scenario's assessments, e.g. a run with an external ECU or an older
//! recording) and `rig inspect A.rrd --diff B.rrd --lead-ms X --lag-ms Y
//! --out compare.rrd` (A against the baseline B with engineering tolerances).

use std::process::ExitCode;

use super::InspectArgs;
use rig_run::assess::baseline::Tolerance;
use rig_run::assess::run::{compare_traces, judge_trace};
use rig_run::assess::{expr, Recorded};
use rig_run::error::bad;
use rig_run::expect::assessed::AssessmentChecks as _;
use rig_run::expect::CheckStatus;

fn ms(name: &str, v: Option<f64>) -> anyhow::Result<f64> {
    match v {
        None => Ok(0.0),
        Some(x) if x.is_finite() && x >= 0.0 => Ok(x * 1e-3),
        Some(x) => Err(bad(format!("{name}: must be a number of ms >= 0, got {x}"))),
    }
}

pub fn assess(a: &InspectArgs, t: &viewer::rrd::Trace, scenario: &str) -> anyhow::Result<ExitCode> {
    let (spec, tables) = rig_run::expect::resolve_tables(scenario, None, &[])?;
    let Some((expect, test)) = tables else {
        return Err(bad(format!(
            "--assess {scenario}: no [expect] table (nothing to assess)"
        )));
    };
    let mut asked = expect.asked(&test);
    // The recording's own summary.json, when beside it, gives the timing verdict.
    // None beside a bare recording; a damaged one is bad input naming it.
    let summary = match a.trace.parent().map(|d| d.join("summary.json")) {
        Some(p) => rig_run::summary::Summary::read_if_there(&p).map_err(|e| bad(e.to_string()))?,
        None => None,
    };
    let mode = summary
        .as_ref()
        .and_then(|s| rig_run::expect::parse_mode(&s.mode));
    let summary = summary.map(|s| serde_json::to_value(&s)).transpose()?;
    if mode.is_none() {
        asked.timing = None;
    }
    let v = judge_trace(t, &spec, mode, summary.as_ref(), &asked, a.out.as_deref());
    if a.json {
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("{} assessed by {scenario}:", a.trace.display());
        if asked.timing.is_none() {
            println!("  timing validity: not judged (no summary.json beside the recording)");
        }
        rig_run::expect::assessed::print(&v);
    }
    Ok(if v.overall() == CheckStatus::Pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

pub fn tolerance_diff(a: &InspectArgs, t: &viewer::rrd::Trace) -> anyhow::Result<ExitCode> {
    let other = a.diff.as_ref().expect("called with --diff");
    let b = viewer::rrd::read_trace(other)
        .map_err(|e| bad(format!("{}: not a readable .rrd: {e:#}", other.display())))?;
    let (lead_s, lag_s) = (ms("--lead-ms", a.lead_ms)?, ms("--lag-ms", a.lag_ms)?);
    for (name, x) in [("--rel-tol", a.rel_tol), ("--abs-tol", a.abs_tol)] {
        if !(x.is_finite() && x >= 0.0) {
            return Err(bad(format!("{name}: must be >= 0, got {x}")));
        }
    }
    let (ra, rb) = (Recorded::from_trace(t, 0.0), Recorded::from_trace(&b, 0.0));
    // Every signal both recordings hold; --abs-tol in each signal's own unit.
    let tolerances: Vec<Tolerance> = expr::all_signals()
        .into_iter()
        .filter(|s| ra.get(s).is_some() && rb.get(s).is_some())
        .map(|signal| Tolerance {
            signal,
            abs: a.abs_tol,
            rel: a.rel_tol,
            lead_s,
            lag_s,
        })
        .collect();
    if tolerances.is_empty() {
        return Err(bad(format!(
            "{} and {}: no signal in common",
            a.trace.display(),
            other.display()
        )));
    }
    // The run's own span is its nominal length here: a bare recording says no more.
    let duration = ra.reach_s();
    let report = compare_traces(
        t,
        &b,
        &other.display().to_string(),
        &tolerances,
        duration,
        a.out.as_deref(),
    );
    let failing: Vec<_> = report.signals.iter().filter(|s| !s.pass).collect();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "{} against baseline {} (lead {} ms, lag {} ms, abs {}, rel {}): {} of {} signals within the band",
            a.trace.display(),
            other.display(),
            lead_s * 1e3,
            lag_s * 1e3,
            a.abs_tol,
            a.rel_tol,
            report.signals.len() - failing.len(),
            report.signals.len()
        );
        for s in &failing {
            println!("  FAIL {}", s.describe());
        }
        if !report.reason.is_empty() {
            println!("  {}", report.reason);
        }
        if let Some(o) = &report.overlay {
            println!("overlay (both runs and the tolerance bands): {o}");
        }
        println!("{}", report.verdict.label());
    }
    Ok(if report.verdict == rig_run::assess::Verdict::Pass {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
