//! `[expect]` checked against a finished run's summary.json: one [`Check`]
//! an expectation, each with what the run measured.

use std::collections::BTreeSet;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{Expectations, WarningRule};

impl Expectations {
    /// Check a finished run. `summary` is its summary.json.
    pub fn check(&self, summary: &Value) -> Vec<Check> {
        let outcome = summary
            .get("outcome")
            .and_then(Value::as_str)
            .unwrap_or("(none)");
        let mut out = vec![
            Check::new(
                format!("outcome == {}", self.outcome),
                Value::from(outcome),
                self.outcome == outcome,
                String::new(),
            ),
            self.faults_check(&kinds(summary, "faults")),
        ];
        out.extend(self.warnings_check(&kinds(summary, "warnings")));
        let inprocess = summary.get("mode").and_then(Value::as_str) == Some("inprocess");
        out.extend(
            self.bounds
                .iter()
                .map(|b| bound_check(b, summary, inprocess)),
        );
        out
    }

    /// The run's faults against `faults` (must occur) and `allow_faults`
    /// (may occur).
    fn faults_check(&self, faults: &BTreeSet<String>) -> Check {
        let must: BTreeSet<String> = self.faults.iter().map(|k| k.to_string()).collect();
        let allowed: BTreeSet<String> = self.allow_faults.iter().map(|k| k.to_string()).collect();
        let missing: Vec<&String> = must.difference(faults).collect();
        let unexpected: Vec<&String> = faults
            .iter()
            .filter(|k| !must.contains(*k) && !allowed.contains(*k))
            .collect();
        let mut why = Vec::new();
        if !missing.is_empty() {
            why.push(format!("missing {}", list(&missing)));
        }
        if !unexpected.is_empty() {
            why.push(format!("unexpected {}", list(&unexpected)));
        }
        let names =
            |k: &[crate::summary::FaultKind]| list(&k.iter().map(|k| k.name()).collect::<Vec<_>>());
        let mut expectation = format!("faults == [{}]", names(&self.faults));
        if !self.allow_faults.is_empty() {
            expectation += &format!(" (allowed: {})", names(&self.allow_faults));
        }
        Check::new(
            expectation,
            Value::from(faults.iter().cloned().collect::<Vec<_>>()),
            why.is_empty(),
            why.join("; "),
        )
    }

    /// The run's warnings against `warnings` (exactly) or `allow_warnings`.
    fn warnings_check(&self, warnings: &BTreeSet<String>) -> Option<Check> {
        let warning_list = || Value::from(warnings.iter().cloned().collect::<Vec<_>>());
        match &self.warnings {
            WarningRule::NotChecked => None,
            WarningRule::Exactly(want) => {
                let want: BTreeSet<String> = want.iter().cloned().collect();
                let ok = want == *warnings;
                let miss: Vec<&String> = want.difference(warnings).collect();
                let extra: Vec<&String> = warnings.difference(&want).collect();
                let why = [
                    (!miss.is_empty()).then(|| format!("missing {}", list(&miss))),
                    (!extra.is_empty()).then(|| format!("unexpected {}", list(&extra))),
                ]
                .into_iter()
                .flatten()
                .collect::<Vec<_>>()
                .join("; ");
                Some(Check::new(
                    format!("warnings == [{}]", list(&want.iter().collect::<Vec<_>>())),
                    warning_list(),
                    ok,
                    why,
                ))
            }
            WarningRule::Allow(allowed) => {
                let extra: Vec<&String> =
                    warnings.iter().filter(|w| !allowed.contains(w)).collect();
                Some(Check::new(
                    format!("warnings within [{}]", list(allowed)),
                    warning_list(),
                    extra.is_empty(),
                    if extra.is_empty() {
                        String::new()
                    } else {
                        format!("unexpected {}", list(&extra))
                    },
                ))
            }
        }
    }
}

/// The kinds in `summary[list]` (`faults` or `warnings`).
fn kinds(summary: &Value, list: &str) -> BTreeSet<String> {
    summary
        .get(list)
        .and_then(Value::as_array)
        .into_iter()
        .flatten()
        .filter_map(|f| f.get("kind").and_then(Value::as_str).map(String::from))
        .collect()
}

/// One `[expect]` bound against the figure at its path.
fn bound_check(b: &super::FigureBound, summary: &Value, inprocess: bool) -> Check {
    let expectation = format!("{} {}", b.path, b.bound);
    match lookup(summary, &b.path) {
        Some(Value::Number(n)) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            let ok = b.bound.holds(x);
            Check::new(
                expectation,
                Value::Number(n.clone()),
                ok,
                if ok {
                    String::new()
                } else {
                    format!("measured {x}")
                },
            )
        }
        // Inprocess runs have no real-time loops, hence no timing.
        None | Some(Value::Null) if inprocess && b.path.starts_with("timing.") => Check {
            expectation,
            measured: Value::Null,
            status: CheckStatus::Skip,
            message: "not applicable: no timing in inprocess mode".into(),
        },
        Some(Value::Null) => Check::new(
            expectation,
            Value::Null,
            false,
            format!(
                "{} is null (not measured in this run: nothing to compare)",
                b.path
            ),
        ),
        None => Check::new(
            expectation,
            Value::Null,
            false,
            format!("{} is absent from summary.json", b.path),
        ),
        Some(other) => Check::new(
            expectation,
            other.clone(),
            false,
            format!("{} is not a number: {other}", b.path),
        ),
    }
}

fn list<S: AsRef<str>>(items: &[S]) -> String {
    items
        .iter()
        .map(|s| format!("\"{}\"", s.as_ref()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A value at a dotted path of a JSON document.
pub fn lookup<'a>(doc: &'a Value, path: &str) -> Option<&'a Value> {
    let mut here = doc;
    for part in path.split('.') {
        here = match here {
            Value::Object(o) => o.get(part)?,
            Value::Null => return Some(here),
            _ => return None,
        };
    }
    Some(here)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CheckStatus {
    Pass,
    Fail,
    /// Not applicable to this run (timing in inprocess mode).
    Skip,
    /// The run did not reach what decides it (cut short, killed, Ctrl-C).
    Inconclusive,
    /// The run's own timing broke the test's assumptions (`[test.timing]`).
    Invalid,
}

/// One expectation checked against one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// e.g. "metrics.accel_p2p_first_mps2 < 0.2".
    pub expectation: String,
    /// What the run measured.
    pub measured: Value,
    pub status: CheckStatus,
    /// Why it failed (or was skipped).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub message: String,
}

impl CheckStatus {
    pub fn label(self) -> &'static str {
        match self {
            CheckStatus::Pass => "PASS",
            CheckStatus::Fail => "FAIL",
            CheckStatus::Skip => "SKIP",
            CheckStatus::Inconclusive => "INCONCLUSIVE",
            CheckStatus::Invalid => "INVALID",
        }
    }
}

impl Check {
    pub fn new(expectation: String, measured: Value, ok: bool, message: String) -> Check {
        Check {
            expectation,
            measured,
            status: if ok {
                CheckStatus::Pass
            } else {
                CheckStatus::Fail
            },
            message,
        }
    }

    /// "expectation: measured VALUE (why)".
    pub fn describe(&self) -> String {
        let mut s = format!("{}: measured {}", self.expectation, self.measured);
        if !self.message.is_empty() && !self.message.starts_with("measured ") {
            s += &format!(" ({})", self.message);
        }
        s
    }
}
