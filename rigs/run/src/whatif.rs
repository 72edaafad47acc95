//! The answer of a what-if replay (`rig replay RUN --set controller.K=V`):
//! the recorded and the what-if metrics side by side with the change in %,
//! the what-if's own `summary.json`, and the scenario's `[expect]` checked
//! on it.
//!
//! Both sides are computed by the same code from signals (the files read
//! back in windows, [`crate::read_back`]: the recording with the recorded
//! parameters, the replay with the changed ones), so a difference is the
//! parameter's and nothing else's.
//! The what-if runs the recorded schedule in one thread: its summary has
//! `mode = "inprocess"` (no real-time loops, so timing bounds are SKIP), the
//! link ages of that schedule, and the recorded outcome and faults (a kill or
//! a fail-safe is part of the schedule it replays).

use std::path::Path;

use serde_json::{json, Value};

use crate::expect::{Check, CheckStatus};
use crate::metrics::Analysis;
use crate::spec::RunSpec;
use crate::summary::{Summary, TimingBlock, TraceInfo};

/// What the caller needs from [`answer`].
#[derive(Debug, Clone)]
pub struct Answer {
    /// Metric name → (recorded, what-if, change in % of the recorded value).
    pub rows: Vec<Row>,
    /// The scenario's `[expect]` on the what-if (empty: it has none).
    pub checks: Vec<Check>,
}

impl Answer {
    /// No expectation failed.
    pub fn holds(&self) -> bool {
        self.checks.iter().all(|c| c.status != CheckStatus::Fail)
    }
}

/// One metric, recorded vs what-if.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    pub metric: String,
    pub recorded: Option<f64>,
    pub what_if: Option<f64>,
}

impl Row {
    /// (what-if − recorded) / |recorded| in %; `None` where either is null
    /// or the recorded value is 0.
    pub fn change_pct(&self) -> Option<f64> {
        match (self.recorded, self.what_if) {
            (Some(a), Some(b)) if a != 0.0 => Some(100.0 * (b - a) / a.abs()),
            _ => None,
        }
    }
}

/// Every metric of both runs, in alphabetical order of name.
pub fn rows(recorded: &crate::metrics::Metrics, what_if: &crate::metrics::Metrics) -> Vec<Row> {
    let (a, b) = (json!(recorded), json!(what_if));
    let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else {
        return Vec::new();
    };
    a.iter()
        .map(|(k, va)| Row {
            metric: k.clone(),
            recorded: va.as_f64(),
            what_if: b.get(k).and_then(Value::as_f64),
        })
        .collect()
}

fn cell(v: Option<f64>) -> String {
    match v {
        None => "null".into(),
        Some(x) if x != 0.0 && (x.abs() >= 1e4 || x.abs() < 1e-3) => format!("{x:.3e}"),
        Some(x) => format!("{x:.4}"),
    }
}

/// The side-by-side table as printed.
pub fn table(rows: &[Row]) -> String {
    let mut out = format!(
        "{:<26} {:>12} {:>12} {:>9}\n",
        "metric", "recorded", "what-if", "change"
    );
    for r in rows {
        let change = match r.change_pct() {
            Some(p) => format!("{p:+.1} %"),
            None if r.recorded == r.what_if => "=".into(),
            None => "-".into(),
        };
        out += &format!(
            "{:<26} {:>12} {:>12} {:>9}\n",
            r.metric,
            cell(r.recorded),
            cell(r.what_if),
            change
        );
    }
    out
}

/// The recorded run's `summary.json` (`None`: the run wrote none); a
/// damaged one is bad input naming it.
fn recorded_summary(run_dir: &Path) -> anyhow::Result<Option<Summary>> {
    Summary::read_if_there(&run_dir.join("summary.json"))
        .map_err(|e| crate::error::bad(e.to_string()))
}

/// Everything [`answer`] works from.
pub struct WhatIf<'a> {
    pub run_dir: &'a Path,
    pub out: &'a Path,
    /// The `--set` changes.
    pub sets: &'a [String],
    /// The changed spec.
    pub spec: &'a RunSpec,
    /// The recording's metrics (with the recorded spec) and the replay's
    /// (with the changed one), and the replay's link ages and plant rows.
    pub before: &'a Analysis,
    pub after: &'a Analysis,
    pub replayed_links: std::collections::BTreeMap<String, crate::links::LinkAges>,
    pub replayed_samples: u64,
    pub quiet: bool,
}

/// Compares, writes `OUT/summary.json` and `OUT/whatif.json`, checks
/// `[expect]`, prints the table and the checks (unless quiet).
pub fn answer(w: &WhatIf) -> anyhow::Result<Answer> {
    let (before, after) = (w.before, w.after);
    let rows = rows(&before.metrics, &after.metrics);

    let recorded = recorded_summary(w.run_dir)?;
    let mut s = Summary::new(w.spec, "inprocess");
    s.metrics = after.metrics.clone();
    s.warnings = after.warnings.clone();
    s.timing = Some(TimingBlock {
        links: crate::links::LinksBlock::from_map(w.replayed_links.clone()),
        ..Default::default()
    });
    s.trace = TraceInfo {
        path: "trace.rrd".into(),
        samples: w.replayed_samples,
        dropped: 0,
        topics: Default::default(),
        live: None,
    };
    if let Some(r) = &recorded {
        s.outcome = r.outcome;
        s.faults = r.faults.clone();
    }
    let mut doc = serde_json::to_value(&s)?;
    doc["what_if"] = json!({
        "recording": w.run_dir.display().to_string(),
        "recorded_mode": recorded.as_ref().map(|r| r.mode.clone()),
        "sets": w.sets,
    });
    hil_bus::files::write_atomic(
        &w.out.join("summary.json"),
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;

    let checks = expectations(w.spec, &doc)?;
    let report = json!({
        "recording": w.run_dir.display().to_string(),
        "sets": w.sets,
        "metrics": rows.iter().map(|r| (r.metric.clone(), json!({
            "recorded": r.recorded, "what_if": r.what_if, "change_pct": r.change_pct(),
        }))).collect::<serde_json::Map<_, _>>(),
        "warnings": { "recorded": before.warnings, "what_if": after.warnings },
        "checks": checks,
    });
    hil_bus::files::write_atomic(
        &w.out.join("whatif.json"),
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )?;
    let a = Answer { rows, checks };
    if !w.quiet {
        println!("what-if {}:", w.sets.join(" "));
        print!("{}", table(&a.rows));
        let kinds = |v: &[crate::metrics::Warning]| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.iter()
                    .map(|w| w.kind.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            }
        };
        println!(
            "warnings: recorded {}; what-if {}",
            kinds(&before.warnings),
            kinds(&after.warnings)
        );
        if a.checks.is_empty() {
            println!("[expect]: the scenario has none");
        } else {
            println!("[expect] on the what-if:");
            for c in &a.checks {
                println!("  {} {}", c.status.label(), c.describe());
            }
        }
        println!("what-if summary: {}", w.out.join("summary.json").display());
    }
    Ok(a)
}

/// The scenario's `[expect]` checked on the what-if's summary; a golden
/// comparison is not applicable (a what-if changes the trace on purpose).
fn expectations(spec: &RunSpec, summary: &Value) -> anyhow::Result<Vec<Check>> {
    let scenario = if spec.source == "built-in" {
        spec.scenario.clone()
    } else {
        spec.source.clone()
    };
    let (_, tables) = RunSpec::resolve_with_tables(&scenario, Some(&spec.controller), &[])?;
    let Some((expect, _)) = crate::expect::parse_tables(
        &tables.file,
        tables.expect.as_ref(),
        tables.test.as_ref(),
        false,
    )?
    else {
        return Ok(Vec::new());
    };
    let mut checks = expect.check(summary);
    if let Some(g) = &expect.golden {
        checks.push(Check {
            expectation: format!("trace.rrd == golden {}", g.shown),
            measured: Value::Null,
            status: CheckStatus::Skip,
            message: "not applicable: a what-if changes the trace on purpose".into(),
        });
    }
    Ok(checks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn change_is_relative_to_the_recorded_value() {
        let r = |a, b| Row {
            metric: "m".into(),
            recorded: a,
            what_if: b,
        };
        assert_eq!(r(Some(200.0), Some(300.0)).change_pct(), Some(50.0));
        assert_eq!(r(Some(-2.0), Some(-1.0)).change_pct(), Some(50.0));
        assert_eq!(r(Some(0.0), Some(1.0)).change_pct(), None);
        assert_eq!(r(None, Some(1.0)).change_pct(), None);
        let t = table(&[r(Some(224.0), Some(1126.0)), r(None, None)]);
        assert!(t.contains("+402.7 %"), "{t}");
        assert!(t.lines().nth(2).unwrap().ends_with('='), "{t}");
    }
}
