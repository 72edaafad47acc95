//! The verdicts of [`crate::assess`] (signal assessments, baseline, timing
//! validity) as [`Check`]s: the lines `rig test` reports and the status
//! each contributes.

use serde_json::Value;

use super::{Check, CheckStatus};
use crate::assess::run::RunAssessment;
use crate::assess::validity::Validity;
use crate::assess::Verdict;

/// The checks of a [`RunAssessment`], and its worst status.
pub trait AssessmentChecks {
    /// As `rig test` checks.
    fn checks(&self) -> Vec<Check>;
    /// Human lines (`rig run`, `rig replay`, `rig inspect --assess`).
    fn lines(&self) -> Vec<String>;
    /// The worst verdict: INVALID, then FAIL, then INCONCLUSIVE, else PASS.
    fn overall(&self) -> CheckStatus;
}

impl AssessmentChecks for RunAssessment {
    fn checks(&self) -> Vec<Check> {
        let mut out = Vec::new();
        if let Some(t) = &self.timing {
            let (status, message) = match t.validity {
                Validity::Invalid => (CheckStatus::Invalid, t.reasons.join("; ")),
                _ => (
                    CheckStatus::Pass,
                    t.checked
                        .iter()
                        .map(|c| c.describe())
                        .chain(t.notes.iter().cloned())
                        .collect::<Vec<_>>()
                        .join("; "),
                ),
            };
            out.push(Check {
                expectation: "timing valid ([test.timing])".into(),
                measured: serde_json::to_value(t.validity).unwrap_or(Value::Null),
                status,
                message,
            });
        }
        for o in &self.signals {
            out.push(Check {
                expectation: o.assessment.clone(),
                measured: o.margin.map_or(Value::Null, Value::from),
                status: status_of(o.verdict),
                message: o.describe(),
            });
        }
        if let Some(b) = &self.baseline {
            for s in &b.signals {
                out.push(Check {
                    expectation: format!("{} within baseline {}", s.signal, b.baseline),
                    measured: s.margin.map_or(Value::Null, Value::from),
                    status: if s.pass {
                        CheckStatus::Pass
                    } else if b.verdict == Verdict::Inconclusive && s.violations == 0 {
                        CheckStatus::Inconclusive
                    } else {
                        CheckStatus::Fail
                    },
                    message: s.describe(),
                });
            }
            if b.signals.is_empty() || !b.reason.is_empty() {
                out.push(Check {
                    expectation: format!("trace.rrd within baseline {}", b.baseline),
                    measured: Value::Null,
                    status: status_of(b.verdict),
                    message: b.reason.clone(),
                });
            }
        }
        out
    }

    fn lines(&self) -> Vec<String> {
        self.checks()
            .iter()
            .map(|c| format!("{:<12} {}: {}", c.status.label(), c.expectation, c.message))
            .collect()
    }

    fn overall(&self) -> CheckStatus {
        let checks = self.checks();
        for s in [
            CheckStatus::Invalid,
            CheckStatus::Fail,
            CheckStatus::Inconclusive,
        ] {
            if checks.iter().any(|c| c.status == s) {
                return s;
            }
        }
        CheckStatus::Pass
    }
}

/// The verdicts for a human (`rig run`, `rig replay`, `rig inspect --assess`).
pub fn print(v: &RunAssessment) {
    if v.is_empty() {
        return;
    }
    println!("assessments (rig test turns them into its verdict):");
    for l in v.lines() {
        println!("  {l}");
    }
    if let Some(o) = v.baseline.as_ref().and_then(|b| b.overlay.as_ref()) {
        println!("  overlay of run, baseline and tolerance band: {o}");
    }
}

fn status_of(v: Verdict) -> CheckStatus {
    match v {
        Verdict::Pass => CheckStatus::Pass,
        Verdict::Fail => CheckStatus::Fail,
        Verdict::Inconclusive => CheckStatus::Inconclusive,
    }
}
