//! A run (or any recording) judged by its scenario's assessments: signal
//! assessments, the baseline comparison and the timing-validity verdict,
//! as one [`RunAssessment`] (`assess.json`). What `rig run`, `rig test`,
//! `rig replay` and `rig inspect --assess` all call.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::baseline::{compare, Baseline, SignalComparison, Tolerance};
use super::validity::{judge, TimingBudget, TimingVerdict};
use super::{evaluate, Assessment, Outcome, Recorded, Robustness, Verdict};
use crate::spec::{Mode, RunSpec};

/// File name of the verdicts in a run folder.
pub const FILE: &str = "assess.json";
/// File name of the overlay recording of a baseline comparison.
pub const OVERLAY: &str = "compare.rrd";

/// A run against its baseline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineReport {
    /// The baseline recording, as written.
    pub baseline: String,
    pub verdict: Verdict,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub reason: String,
    pub signals: Vec<SignalComparison>,
    /// The overlay recording written, if any.
    #[serde(default)]
    pub overlay: Option<String>,
}

/// Every verdict of one run beyond its summary.json bounds.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RunAssessment {
    pub signals: Vec<Outcome>,
    #[serde(default)]
    pub baseline: Option<BaselineReport>,
    #[serde(default)]
    pub timing: Option<TimingVerdict>,
}

/// One check's signed robustness margin, named as the check is reported.
#[derive(Debug, Clone, PartialEq)]
pub struct Margin {
    /// The check, e.g. `never /actuator/clamp_force < 500 N`,
    /// `/vehicle/vehicle_accel within baseline golden/x.rrd`, `timing: plant: deadline misses`.
    pub check: String,
    /// The unit of `robustness.margin` and `.scale`.
    pub unit: String,
    pub robustness: Robustness,
}

impl RunAssessment {
    pub fn is_empty(&self) -> bool {
        self.signals.is_empty() && self.baseline.is_none() && self.timing.is_none()
    }

    /// Every check's signed margin (> 0: passes by that much; < 0: fails
    /// by that much), each with its natural scale, so `margin / scale`
    /// ranks checks of different units: signal assessments, baseline
    /// signals, timing assumptions. Checks with nothing evaluated are left
    /// out.
    pub fn margins(&self) -> Vec<Margin> {
        let mut out: Vec<Margin> = self
            .signals
            .iter()
            .filter_map(|o| {
                Some(Margin {
                    check: o.assessment.clone(),
                    unit: o.unit.clone(),
                    robustness: o.robustness()?,
                })
            })
            .collect();
        if let Some(b) = &self.baseline {
            out.extend(b.signals.iter().filter_map(|s| {
                Some(Margin {
                    check: format!("{} within baseline {}", s.signal, b.baseline),
                    unit: s.unit.clone(),
                    robustness: s.robustness()?,
                })
            }));
        }
        if let Some(t) = &self.timing {
            out.extend(t.checked.iter().filter_map(|c| {
                Some(Margin {
                    check: format!("timing: {}", c.check),
                    unit: c.unit.clone(),
                    robustness: c.robustness()?,
                })
            }));
        }
        out
    }

    /// The smallest normalised margin over every check (what a search
    /// minimises); `None` when no check has one.
    pub fn worst_normalised(&self) -> Option<f64> {
        self.margins()
            .iter()
            .map(|m| m.robustness.normalised())
            .min_by(f64::total_cmp)
    }
}

fn read(path: &Path) -> Result<viewer::rrd::Trace, String> {
    viewer::rrd::read_trace(path).map_err(|e| {
        format!(
            "{}: {}",
            path.display(),
            plant_rt::params::one_line(&format!("{e:#}"))
        )
    })
}

/// `run` against `baseline` per signal; writes the overlay to `overlay`
/// when given. `run_complete`: the run reached its end (else a clean
/// comparison is INCONCLUSIVE).
pub fn compare_traces(
    run: &viewer::rrd::Trace,
    baseline: &viewer::rrd::Trace,
    shown: &str,
    tolerances: &[Tolerance],
    duration_s: f64,
    overlay: Option<&Path>,
) -> BaselineReport {
    let (r, b) = (
        Recorded::from_trace(run, duration_s),
        Recorded::from_trace(baseline, duration_s),
    );
    let mut report = BaselineReport {
        baseline: shown.to_string(),
        verdict: Verdict::Pass,
        reason: String::new(),
        signals: vec![],
        overlay: None,
    };
    let mut missing = Vec::new();
    let mut compared_tols = Vec::new();
    for tol in tolerances {
        match (r.get(&tol.signal), b.get(&tol.signal)) {
            (Some(x), Some(y)) => {
                report.signals.push(compare(x, y, tol));
                compared_tols.push(*tol);
            }
            (None, _) => missing.push(format!("{} not in the run", tol.signal)),
            (_, None) => missing.push(format!("{} not in the baseline", tol.signal)),
        }
    }
    let failed = report.signals.iter().any(|s| !s.pass && s.violations > 0) || !missing.is_empty();
    let short_base = b.reach_s() < r.reach_s().min(duration_s) - 1e-9;
    report.verdict = if failed {
        Verdict::Fail
    } else if !r.complete() {
        report.reason = format!(
            "the run ended at {:.3} s of {duration_s} s: the rest is not compared",
            r.reach_s()
        );
        Verdict::Inconclusive
    } else if short_base {
        report.reason = format!(
            "the baseline ends at {:.3} s, the run at {:.3} s",
            b.reach_s(),
            r.reach_s()
        );
        Verdict::Fail
    } else if report.signals.iter().any(|s| !s.pass) {
        Verdict::Fail
    } else {
        Verdict::Pass
    };
    if !missing.is_empty() {
        report.reason = missing.join("; ");
    }
    if let Some(path) = overlay {
        let compared: Vec<viewer::overlay::ComparedSignal> = compared_tols
            .iter()
            .zip(&report.signals)
            .filter_map(|(tol, cmp)| {
                let e = run.entity(tol.signal.entity)?;
                let col = e.index_of(tol.signal.name)?;
                let violations = (0..e.len())
                    .filter(|&i| {
                        let (x, lo, hi) = (e.values[col][i], cmp.band.lower[i], cmp.band.upper[i]);
                        !lo.is_nan() && (x.is_nan() || x < lo || x > hi)
                    })
                    .map(|i| (e.sim_time_ns[i], e.tick[i], e.values[col][i]))
                    .collect();
                Some(viewer::overlay::ComparedSignal {
                    entity: tol.signal.entity,
                    series: e.series_names[col].clone(),
                    sim_time_ns: e.sim_time_ns.clone(),
                    tick: e.tick.clone(),
                    lower: cmp.band.lower.clone(),
                    upper: cmp.band.upper.clone(),
                    violations,
                })
            })
            .collect();
        let name = format!(
            "{} vs baseline {}",
            run.recording_name.as_deref().unwrap_or("run"),
            baseline.recording_name.as_deref().unwrap_or(shown)
        );
        match viewer::overlay::write_overlay(path, &name, run, baseline, &compared) {
            Ok(()) => report.overlay = Some(path.display().to_string()),
            Err(e) => {
                report.reason = [report.reason.clone(), format!("overlay not written: {e}")]
                    .into_iter()
                    .filter(|s| !s.is_empty())
                    .collect::<Vec<_>>()
                    .join("; ")
            }
        }
    }
    report
}

/// What a scenario asks of a recording, parsed from its tables.
#[derive(Debug, Clone, Default)]
pub struct Asked {
    pub signals: Vec<Assessment>,
    pub baseline: Option<Baseline>,
    /// `Some` for a test (a scenario with `[expect]`): its timing budget.
    pub timing: Option<TimingBudget>,
}

impl Asked {
    pub fn is_empty(&self) -> bool {
        self.signals.is_empty() && self.baseline.is_none() && self.timing.is_none()
    }
}

/// Judges a recording (`trace`, read back) of a run of `spec` in `mode`:
/// the signal assessments, the baseline (overlay written to `overlay`),
/// and with a `summary` (its summary.json) the timing validity.
pub fn judge_trace(
    trace: &viewer::rrd::Trace,
    spec: &RunSpec,
    mode: Option<Mode>,
    summary: Option<&Value>,
    asked: &Asked,
    overlay: Option<&Path>,
) -> RunAssessment {
    let duration = spec.drive.duration_s;
    let rec = Recorded::from_trace(trace, duration);
    RunAssessment {
        signals: evaluate(&rec, &asked.signals),
        baseline: asked.baseline.as_ref().map(|b| match read(&b.path) {
            Ok(base) => compare_traces(trace, &base, &b.shown, &b.signals, duration, overlay),
            Err(e) => BaselineReport {
                baseline: b.shown.clone(),
                verdict: Verdict::Fail,
                reason: format!("cannot compare: {e}"),
                signals: vec![],
                overlay: None,
            },
        }),
        timing: match (&asked.timing, mode, summary) {
            (Some(budget), Some(mode), Some(s)) => Some(judge(budget, spec, mode, s)),
            _ => None,
        },
    }
}

/// Judges the run in `dir` (its trace.rrd; summary.json for the timing),
/// writing `dir/compare.rrd` with a baseline; [`write_assess_json`] then keeps the
/// verdicts as `dir/assess.json`.
pub fn judge_run(
    dir: &Path,
    spec: &RunSpec,
    mode: Option<Mode>,
    summary: Option<&Value>,
    asked: &Asked,
) -> RunAssessment {
    let trace_path = dir.join("trace.rrd");
    match read(&trace_path) {
        Ok(t) => judge_trace(&t, spec, mode, summary, asked, Some(&dir.join(OVERLAY))),
        Err(e) => {
            // No readable recording: nothing over time is decided.
            let rec = Recorded {
                duration_s: spec.drive.duration_s,
                ..Default::default()
            };
            let mut a = RunAssessment {
                signals: evaluate(&rec, &asked.signals),
                baseline: asked.baseline.as_ref().map(|b| BaselineReport {
                    baseline: b.shown.clone(),
                    verdict: Verdict::Inconclusive,
                    reason: format!("cannot compare: {e}"),
                    signals: vec![],
                    overlay: None,
                }),
                timing: (asked.timing.as_ref().zip(mode.zip(summary)))
                    .map(|(b, (mode, summary))| judge(b, spec, mode, summary)),
            };
            for o in &mut a.signals {
                o.reason = format!("no recording: {e}");
            }
            a
        }
    }
}

/// Writes `dir/assess.json` (atomically, as every result file), unless
/// there is nothing in it.
pub fn write_assess_json(dir: &Path, a: &RunAssessment) -> Result<(), hil_bus::files::FileError> {
    if a.is_empty() {
        return Ok(());
    }
    let text = serde_json::to_string_pretty(a).unwrap_or_default() + "\n";
    hil_bus::files::write_atomic(&dir.join(FILE), text.as_bytes())
}
