//! The result of `rig test`: one [`SuiteReport`] per run (or per partition),
//! written as JSON (`--json`) and JUnit XML (`--junit`), printed as a table,
//! and joined by `rig test merge`.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::partition::Partition;
use crate::expect::{Check, CheckStatus};

/// `format` of the JSON report.
pub const FORMAT: &str = "clutch-hil rig test report v1";

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Pass,
    /// Failed first, passed on a retry (counts as a pass for the exit code).
    Flaky,
    Fail,
    /// Could not run or could not be checked (a crash, no summary.json).
    Error,
    /// Not run (e.g. a fault-injection test forced to inprocess).
    Skip,
    /// A realtime run whose own timing broke the test's assumptions
    /// (`[test.timing]`): neither pass nor fail; retried by `--retries`.
    Invalid,
    /// The run did not reach what decides a signal assessment or the
    /// baseline (cut short, killed, Ctrl-C): never a pass.
    Inconclusive,
}

impl Status {
    pub fn label(self) -> &'static str {
        match self {
            Status::Pass => "PASS",
            Status::Flaky => "FLAKY",
            Status::Fail => "FAIL",
            Status::Error => "ERROR",
            Status::Skip => "SKIP",
            Status::Invalid => "INVALID",
            Status::Inconclusive => "INCONCLUSIVE",
        }
    }

    pub fn is_bad(self) -> bool {
        matches!(
            self,
            Status::Fail | Status::Error | Status::Invalid | Status::Inconclusive
        )
    }
}

/// One run of a test (the first, or a retry).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    pub status: Status,
    pub duration_s: f64,
    #[serde(default)]
    pub run_dir: Option<String>,
    /// The failed expectations (or the error), one line each.
    #[serde(default)]
    pub failures: Vec<String>,
}

/// One test: a scenario file with expectations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestResult {
    /// The scenario file, as collected (unique in a suite).
    pub id: String,
    /// Position in the whole sorted suite (before partitioning).
    pub index: usize,
    pub scenario: String,
    pub controller: String,
    pub mode: String,
    pub status: Status,
    /// Of every attempt together [s].
    pub duration_s: f64,
    /// The run folder of the last attempt.
    #[serde(default)]
    pub run_dir: Option<String>,
    /// Failed expectations of the last attempt, the error, or why skipped.
    #[serde(default)]
    pub failures: Vec<String>,
    /// Every expectation of the last attempt, with what was measured.
    #[serde(default)]
    pub checks: Vec<Check>,
    /// `metrics` of the last attempt's summary.json.
    #[serde(default)]
    pub metrics: Value,
    #[serde(default)]
    pub attempts: Vec<Attempt>,
    /// The smallest margin of the last attempt's assessments (signal,
    /// baseline, timing), by margin / scale; absent when none has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_margin: Option<WorstMargin>,
}

/// The check a test passed (or failed) by the least, and by how much.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorstMargin {
    /// The check as reported, e.g. `always |vehicle_accel - final| < 0.1 m/s² from event + 0.5 s to end`.
    pub check: String,
    /// Signed: > 0 passes by that much, < 0 fails by that much [`unit`].
    pub margin: f64,
    pub unit: String,
    /// `margin / scale` (scale: the bound's natural size), what compares checks of different units.
    pub normalised: f64,
}

impl WorstMargin {
    /// The smallest normalised margin of a run's assessments.
    pub fn of(a: &crate::assess::run::RunAssessment) -> Option<WorstMargin> {
        a.margins()
            .into_iter()
            .filter(|m| m.robustness.normalised().is_finite())
            .min_by(|x, y| {
                x.robustness
                    .normalised()
                    .total_cmp(&y.robustness.normalised())
            })
            .map(|m| WorstMargin {
                check: m.check,
                margin: m.robustness.margin,
                unit: m.unit,
                normalised: m.robustness.normalised(),
            })
    }
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    pub total: usize,
    pub passed: usize,
    pub flaky: usize,
    pub failed: usize,
    pub errors: usize,
    pub skipped: usize,
    #[serde(default)]
    pub invalid: usize,
    #[serde(default)]
    pub inconclusive: usize,
}

impl Counts {
    pub fn of(tests: &[TestResult]) -> Counts {
        let n = |s: Status| tests.iter().filter(|t| t.status == s).count();
        Counts {
            total: tests.len(),
            passed: n(Status::Pass),
            flaky: n(Status::Flaky),
            failed: n(Status::Fail),
            errors: n(Status::Error),
            skipped: n(Status::Skip),
            invalid: n(Status::Invalid),
            inconclusive: n(Status::Inconclusive),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuiteReport {
    pub format: String,
    /// The slice this report covers (`None`: the whole suite, or a merge).
    #[serde(default)]
    pub partition: Option<Partition>,
    /// Partitions joined into this report by `rig test merge`.
    #[serde(default)]
    pub merged_partitions: Vec<Partition>,
    /// Tests in the whole suite, before partitioning.
    pub suite_size: usize,
    /// `--mode`, if given.
    #[serde(default)]
    pub mode_override: Option<String>,
    pub started_utc: String,
    /// Wall time (of a merge: the sum over the parts) [s].
    pub duration_s: f64,
    pub counts: Counts,
    pub tests: Vec<TestResult>,
}

/// `rig test`'s exit codes, so a CI job can tell a violated requirement
/// from a test the rig's timing broke from one the run could not decide;
/// the most severe present wins (2 is bad input, as for every command).
pub mod exit {
    /// Every test passed (flaky and skipped ones count as passed).
    pub const PASSED: u8 = 0;
    /// A requirement was violated (FAIL), or a test could not run (ERROR).
    pub const FAILED: u8 = 1;
    /// No FAIL or ERROR, but a realtime run's timing broke a test's budget
    /// (INVALID): rerun where the timing holds.
    pub const INVALID: u8 = 3;
    /// No FAIL, ERROR or INVALID, but a run did not reach what decides a
    /// requirement (INCONCLUSIVE).
    pub const INCONCLUSIVE: u8 = 4;
}

impl SuiteReport {
    /// Whether every test passed (exit code 0).
    pub fn all_passed(&self) -> bool {
        !self.tests.iter().any(|t| t.status.is_bad())
    }

    /// The exit code ([`exit`]): the most severe status present.
    pub fn exit_code(&self) -> u8 {
        let any = |f: fn(Status) -> bool| self.tests.iter().any(|t| f(t.status));
        if any(|s| matches!(s, Status::Fail | Status::Error)) {
            exit::FAILED
        } else if any(|s| s == Status::Invalid) {
            exit::INVALID
        } else if any(|s| s == Status::Inconclusive) {
            exit::INCONCLUSIVE
        } else {
            exit::PASSED
        }
    }

    /// "12 tests: 10 passed, 1 flaky, 1 failed, 0 errors, 0 skipped, 0 invalid, 0 inconclusive in 3.4 s".
    pub fn totals_line(&self) -> String {
        let c = &self.counts;
        format!(
            "{} tests: {} passed, {} flaky, {} failed, {} errors, {} skipped, {} invalid, {} inconclusive in {:.1} s",
            c.total,
            c.passed,
            c.flaky,
            c.failed,
            c.errors,
            c.skipped,
            c.invalid,
            c.inconclusive,
            self.duration_s
        )
    }

    /// The final table: one row per test, then each failure with the
    /// expectation, the measured value and the bound.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let width = self
            .tests
            .iter()
            .map(|t| t.id.len())
            .max()
            .unwrap_or(4)
            .max(4);
        let _ = writeln!(
            s,
            "{:<6} {:>9}  {:<9}  {:<width$}  run folder",
            "status", "time", "mode", "test"
        );
        for t in &self.tests {
            let tries = if t.attempts.len() > 1 {
                format!(" ({} tries)", t.attempts.len())
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                "{:<6} {:>7.2} s  {:<9}  {:<width$}  {}{tries}",
                t.status.label(),
                t.duration_s,
                t.mode,
                t.id,
                t.run_dir.as_deref().unwrap_or("-")
            );
        }
        let bad: Vec<&TestResult> = self
            .tests
            .iter()
            .filter(|t| t.status.is_bad() || t.status == Status::Flaky || t.status == Status::Skip)
            .collect();
        if !bad.is_empty() {
            s += "\n";
            for t in bad {
                let _ = writeln!(s, "{} {}", t.status.label(), t.id);
                let lines: Vec<String> = if t.status == Status::Flaky {
                    t.attempts
                        .iter()
                        .enumerate()
                        .filter(|(_, a)| a.status != Status::Pass)
                        .flat_map(|(i, a)| {
                            a.failures
                                .iter()
                                .map(move |f| format!("try {}: {f}", i + 1))
                        })
                        .collect()
                } else {
                    t.failures.clone()
                };
                for l in lines {
                    let _ = writeln!(s, "    {l}");
                }
            }
        }
        let _ = writeln!(s, "\n{}", self.totals_line());
        s
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }
}

impl TestResult {
    /// The failed (invalid, inconclusive) checks of a finished run, as
    /// lines; the invalid ones first (they void the others).
    pub fn failure_lines(checks: &[Check]) -> Vec<String> {
        let mut lines: Vec<String> = checks
            .iter()
            .filter(|c| c.status == CheckStatus::Invalid)
            .map(|c| format!("INVALID {}", c.describe()))
            .collect();
        lines.extend(checks.iter().filter_map(|c| match c.status {
            CheckStatus::Fail => Some(c.describe()),
            CheckStatus::Inconclusive => Some(format!("INCONCLUSIVE {}", c.describe())),
            _ => None,
        }));
        lines
    }

    /// A finished run's status from its checks: INVALID voids the rest,
    /// then FAIL, then INCONCLUSIVE, else PASS.
    pub fn status_of(checks: &[Check]) -> Status {
        let any = |s: CheckStatus| checks.iter().any(|c| c.status == s);
        if any(CheckStatus::Invalid) {
            Status::Invalid
        } else if any(CheckStatus::Fail) {
            Status::Fail
        } else if any(CheckStatus::Inconclusive) {
            Status::Inconclusive
        } else {
            Status::Pass
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn suite(statuses: &[Status]) -> SuiteReport {
        let tests: Vec<TestResult> = statuses
            .iter()
            .enumerate()
            .map(|(i, s)| {
                serde_json::from_value(serde_json::json!({
                    "id": format!("t{i}.toml"), "index": i, "scenario": "tip-in",
                    "controller": "linear", "mode": "realtime", "status": s, "duration_s": 1.0,
                }))
                .unwrap()
            })
            .collect();
        SuiteReport {
            format: FORMAT.into(),
            partition: None,
            merged_partitions: vec![],
            suite_size: tests.len(),
            mode_override: None,
            started_utc: "2026-12-24T00:00:00Z".into(),
            duration_s: 1.0,
            counts: Counts::of(&tests),
            tests,
        }
    }

    #[test]
    fn the_exit_code_tells_a_violation_from_broken_timing_from_undecided() {
        use Status::*;
        assert_eq!(suite(&[Pass, Flaky, Skip]).exit_code(), exit::PASSED);
        assert_eq!(suite(&[Pass, Inconclusive]).exit_code(), exit::INCONCLUSIVE);
        assert_eq!(suite(&[Inconclusive, Invalid]).exit_code(), exit::INVALID);
        assert_eq!(
            suite(&[Invalid, Fail, Inconclusive]).exit_code(),
            exit::FAILED
        );
        assert_eq!(suite(&[Error, Pass]).exit_code(), exit::FAILED);
        // Never the bad-input code of every command.
        assert!(![
            exit::PASSED,
            exit::FAILED,
            exit::INVALID,
            exit::INCONCLUSIVE
        ]
        .contains(&2));
    }
}
