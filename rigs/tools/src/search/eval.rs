//! One candidate of `rig search`: the scenario with the candidate's `--set`
//! overrides, run in process, its summary checked against the scenario's
//! `[expect]` exactly as `rig test` checks it, and the run's robustness: the
//! smallest margin of any expectation, each in units of its bound's scale
//! (a margin < 0 is a failed expectation).

use serde::{Deserialize, Serialize};
use serde_json::Value;

use rig_run::assess::{Outcome, Recorded, Verdict};
use rig_run::expect::{lookup, CheckStatus, Expectations};
use rig_run::spec::RunSpec;
use rig_run::summary::Summary;

/// What is searched: a scenario file, its expectations and the overrides
/// every candidate starts from.
#[derive(Debug, Clone)]
pub struct Target {
    /// Scenario file path (or built-in name).
    pub scenario: String,
    pub controller: Option<String>,
    /// `--set` overrides of the command line, applied before the candidate's.
    pub base_sets: Vec<String>,
    pub expect: Expectations,
}

/// The verdict on one candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Some expectation failed (the candidate falsifies the scenario).
    pub fails: bool,
    /// The smallest normalised margin over the expectations (< 0: failed).
    pub margin: f64,
    /// The expectation the margin stands on.
    pub decided_by: String,
    /// Failed expectations, as `rig test` words them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<String>,
    /// The run could not be made (e.g. a value the links reject): neither
    /// pass nor fail.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A pass/fail expectation that is not a number (outcome, faults,
/// warnings) counts as this margin: fully inside or fully outside.
const BOOLEAN_MARGIN: f64 = 1.0;

impl Target {
    /// The run spec of a candidate.
    pub fn spec(&self, sets: &[String]) -> Result<RunSpec, rig_run::spec::SpecError> {
        let all: Vec<String> = self.base_sets.iter().chain(sets).cloned().collect();
        RunSpec::resolve(&self.scenario, self.controller.as_deref(), &all)
    }

    /// Runs and judges one candidate (in process: deterministic; the same
    /// sets give the same evaluation, bit for bit).
    pub fn evaluate(&self, sets: &[String]) -> Evaluation {
        let failed = |e: String| Evaluation {
            fails: false,
            margin: f64::NAN,
            decided_by: String::new(),
            failures: vec![],
            error: Some(e),
        };
        let spec = match self.spec(sets) {
            Ok(s) => s,
            Err(e) => return failed(e.to_string()),
        };
        let (summary, signals) =
            match rig_run::pipeline::run_inprocess(&spec).and_then(|(trace, analysis)| {
                // `[[expect.signal]]` on the run's own signals, as `rig test` does.
                let signals = if self.expect.signals.is_empty() {
                    vec![]
                } else {
                    let rec = Recorded::from_run(&trace, spec.drive.duration_s);
                    rig_run::assess::evaluate(&rec, &self.expect.signals)
                };
                let summary =
                    Summary::of_inprocess(&spec, &trace, analysis).map_err(anyhow::Error::msg)?;
                Ok((summary, signals))
            }) {
                Ok(s) => s,
                Err(e) => return failed(rig_run::error::one_line_error(&e)),
            };
        match as_written(&summary) {
            Ok(v) => with_signals(judge(&self.expect, &v), &signals),
            Err(e) => failed(e.to_string()),
        }
    }
}

/// Adds the signal assessments' verdicts and normalised margins
/// ([`rig_run::assess::Outcome::robustness`]) to a summary's evaluation. An
/// inconclusive assessment (the run never reached its window) fails, as in
/// `rig test`, with the boolean margin.
pub fn with_signals(mut ev: Evaluation, outcomes: &[Outcome]) -> Evaluation {
    for o in outcomes {
        let fails = o.verdict != Verdict::Pass;
        let m = match o.robustness() {
            Some(r) if o.verdict != Verdict::Inconclusive => r.normalised(),
            _ if fails => -BOOLEAN_MARGIN,
            _ => BOOLEAN_MARGIN,
        };
        let m = signed(m, fails);
        if fails {
            ev.failures.push(format!(
                "{}: {:?}, {}",
                o.assessment,
                o.verdict,
                o.describe()
            ));
            ev.fails = true;
        }
        if m < ev.margin {
            ev.margin = m;
            ev.decided_by = o.assessment.clone();
        }
    }
    ev
}

/// `summary` as `rig test` reads it back from summary.json: through the
/// text, so a figure parsed one ulp off is judged (and compared with a
/// lockstep confirmation) exactly as a real run's summary.json is.
pub fn as_written<T: Serialize>(summary: &T) -> serde_json::Result<Value> {
    serde_json::from_str(&serde_json::to_string(summary)?)
}

/// A margin with the verdict's sign: a failed check is below 0 even where
/// its figure sits exactly on a strict bound (margin 0), a passed one >= 0.
fn signed(m: f64, fails: bool) -> f64 {
    if fails {
        m.min(-f64::MIN_POSITIVE)
    } else {
        m.max(0.0)
    }
}

/// The evaluation of a summary.json against expectations.
pub fn judge(expect: &Expectations, summary: &Value) -> Evaluation {
    let checks = expect.check(summary);
    let mut margin = f64::INFINITY;
    let mut decided_by = String::new();
    let mut failures = Vec::new();
    for c in &checks {
        if c.status == CheckStatus::Skip {
            continue;
        }
        let bound = expect
            .bounds
            .iter()
            .find(|b| format!("{} {}", b.path, b.bound) == c.expectation);
        let x = bound.and_then(|b| lookup(summary, &b.path).and_then(Value::as_f64));
        let m = match (bound, x) {
            (Some(b), Some(x)) => b.bound.margin(x) / b.bound.scale(),
            _ if c.status == CheckStatus::Pass => BOOLEAN_MARGIN,
            _ => -BOOLEAN_MARGIN,
        };
        let m = signed(m, c.status == CheckStatus::Fail);
        if c.status == CheckStatus::Fail {
            failures.push(c.describe());
        }
        if m < margin {
            margin = m;
            decided_by = c.expectation.clone();
        }
    }
    Evaluation {
        fails: !failures.is_empty(),
        margin,
        decided_by,
        failures,
        error: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn expect(text: &str) -> Expectations {
        let t: toml::Table = toml::from_str(text).unwrap();
        Expectations::parse("t.toml", Path::new("."), &t, false).unwrap()
    }

    fn summary(p2p: f64, lockup: Option<f64>) -> Value {
        serde_json::json!({
            "mode": "inprocess",
            "outcome": "completed",
            "faults": [],
            "warnings": [],
            "metrics": { "accel_p2p_first_mps2": p2p, "lockup_time_s": lockup },
            "timing": { "plant": null },
        })
    }

    #[test]
    fn the_margin_is_the_closest_expectation_in_its_bounds_scale() {
        let e = expect(
            "accel_p2p_first_mps2 = \"< 0.2\"\nlockup_time_s = \"< 2.0\"\n\"timing.plant.deadline_misses\" = \"<= 10\"",
        );
        // 0.15 of 0.2 → 0.25 of the scale; 1.0 of 2.0 → 0.5; timing skipped in process.
        let ev = judge(&e, &summary(0.15, Some(1.0)));
        assert!(!ev.fails);
        assert!((ev.margin - 0.25).abs() < 1e-12, "{}", ev.margin);
        assert_eq!(ev.decided_by, "metrics.accel_p2p_first_mps2 < 0.2");
        let ev = judge(&e, &summary(0.3, Some(1.0)));
        assert!(ev.fails);
        assert!((ev.margin + 0.5).abs() < 1e-12, "{}", ev.margin);
        assert_eq!(ev.failures.len(), 1);
    }

    #[test]
    fn a_null_figure_and_a_failed_verdict_count_as_fully_outside() {
        let e = expect("lockup_time_s = \"< 2.0\"");
        let ev = judge(&e, &summary(0.1, None));
        assert!(ev.fails);
        assert_eq!(ev.margin, -BOOLEAN_MARGIN);
        let mut s = summary(0.1, Some(1.0));
        s["outcome"] = "halted".into();
        let ev = judge(&e, &s);
        assert!(ev.fails);
        assert_eq!(ev.decided_by, "outcome == completed");
    }

    #[test]
    fn a_strict_bound_met_with_equality_fails_below_zero() {
        let ev = judge(
            &expect("accel_p2p_first_mps2 = \"< 0.2\""),
            &summary(0.2, Some(1.0)),
        );
        assert!(ev.fails);
        assert!(ev.margin < 0.0);
    }
}
