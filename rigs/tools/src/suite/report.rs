//! The result of `rig test`: one [`SuiteReport`] per run (or per partition),
//! written as JSON (`--json`) and JUnit XML (`--junit`), printed as a table,
//! and joined by `rig test merge`.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::partition::Partition;
use rig_run::expect::{Check, CheckStatus};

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
    /// Every check's signed margin in the last attempt (`[expect]` bounds,
    /// signal assessments, baseline, timing).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub margins: Vec<CheckMargin>,
    /// `--against MODE`: the same test in a mode with ideal timing, and
    /// what the real timing changed in each margin.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub against: Option<Against>,
}

/// One check's signed margin in one run: > 0 passes by that much, < 0 fails
/// by that much, in `unit`; `scale` is the bound's natural size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckMargin {
    /// The check as reported (`metrics.x < 0.2`, an assessment, `timing: …`).
    pub check: String,
    pub unit: String,
    pub margin: f64,
    pub scale: f64,
}

impl CheckMargin {
    pub fn normalised(&self) -> f64 {
        self.margin / self.scale
    }
}

/// `--against`: the test run once more in `mode` (lockstep: ideal,
/// deterministic timing) and each margin of both runs side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Against {
    pub mode: String,
    pub run_dir: Option<String>,
    pub status: Status,
    /// A margin is timing-sensitive when it moved by more than this share
    /// of the ideal-timing margin (`--sensitive-share`).
    pub sensitive_share: f64,
    pub margins: Vec<MarginPair>,
    /// The timing-sensitive checks.
    pub timing_sensitive: Vec<String>,
}

/// One check's margin in the test's mode and in the `--against` mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarginPair {
    pub check: String,
    pub unit: String,
    /// In the test's own mode (e.g. realtime).
    pub margin: f64,
    /// In the `--against` mode (e.g. lockstep).
    pub against: f64,
    /// `margin − against` [`unit`]: what the timing took (< 0) or gave.
    pub difference: f64,
    /// `|difference| / max(|against|, 1 % of the bound's scale)`.
    pub share: f64,
    pub timing_sensitive: bool,
}

impl Against {
    /// Pairs the checks both runs have margins for (the realtime-only
    /// timing checks have none in lockstep).
    pub fn pair(
        mode: &str,
        run_dir: Option<String>,
        status: Status,
        sensitive_share: f64,
        real: &[CheckMargin],
        ideal: &[CheckMargin],
    ) -> Against {
        let margins: Vec<MarginPair> = real
            .iter()
            .filter_map(|r| {
                let i = ideal.iter().find(|i| i.check == r.check)?;
                let difference = r.margin - i.margin;
                let share = difference.abs()
                    / i.margin
                        .abs()
                        .max(0.01 * i.scale.abs())
                        .max(f64::MIN_POSITIVE);
                Some(MarginPair {
                    check: r.check.clone(),
                    unit: r.unit.clone(),
                    margin: r.margin,
                    against: i.margin,
                    difference,
                    share,
                    timing_sensitive: share > sensitive_share,
                })
            })
            .collect();
        Against {
            mode: mode.into(),
            run_dir,
            status,
            sensitive_share,
            timing_sensitive: margins
                .iter()
                .filter(|m| m.timing_sensitive)
                .map(|m| m.check.clone())
                .collect(),
            margins,
        }
    }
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
    /// The smallest normalised margin of a run's checks.
    pub fn of(margins: &[CheckMargin]) -> Option<WorstMargin> {
        margins
            .iter()
            .filter(|m| m.normalised().is_finite())
            .min_by(|x, y| x.normalised().total_cmp(&y.normalised()))
            .map(|m| WorstMargin {
                check: m.check.clone(),
                margin: m.margin,
                unit: m.unit.clone(),
                normalised: m.normalised(),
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
        for t in &self.tests {
            let Some(a) = &t.against else { continue };
            let _ = writeln!(
                s,
                "\n{}: margins in {} vs {} (difference = {} − {}; timing-sensitive when it moved more than {:.0} % of the {} margin)",
                t.id, t.mode, a.mode, t.mode, a.mode, a.sensitive_share * 100.0, a.mode
            );
            let _ = writeln!(
                s,
                "  {:<17} {:>11} {:>11} {:>11} {:>8}  check [unit]",
                "", t.mode, a.mode, "difference", "share"
            );
            for m in &a.margins {
                let _ = writeln!(
                    s,
                    "  {:<17} {:>11} {:>11} {:>11} {:>6.0} %  {}{}",
                    if m.timing_sensitive {
                        "TIMING-SENSITIVE"
                    } else {
                        ""
                    },
                    fmt_margin(m.margin),
                    fmt_margin(m.against),
                    fmt_margin(m.difference),
                    m.share * 100.0,
                    m.check,
                    if m.unit.is_empty() {
                        String::new()
                    } else {
                        format!(" [{}]", m.unit)
                    }
                );
            }
        }
        let _ = writeln!(s, "\n{}", self.totals_line());
        s
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }
}

/// A margin with the digits that show it (4 significant).
fn fmt_margin(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    if x.abs() < 1e-4 {
        return format!("{x:+.3e}");
    }
    let digits = (3 - x.abs().log10().floor() as i32).clamp(0, 9) as usize;
    format!("{x:+.digits$}")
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

    fn m(check: &str, margin: f64, scale: f64) -> CheckMargin {
        CheckMargin {
            check: check.into(),
            unit: "m/s²".into(),
            margin,
            scale,
        }
    }

    #[test]
    fn a_margin_that_moved_more_than_the_share_is_timing_sensitive() {
        let real = [
            m("a", 0.050, 0.1),
            m("b", 0.0570, 0.1),
            m("timing: plant", 3.0, 10.0),
            m("c", 0.0005, 4000.0),
        ];
        let ideal = [m("a", 0.058, 0.1), m("b", 0.058, 0.1), m("c", 0.0, 4000.0)];
        let a = Against::pair("lockstep", None, Status::Pass, 0.1, &real, &ideal);
        // The realtime-only timing check has nothing to pair with.
        assert_eq!(
            a.margins
                .iter()
                .map(|p| p.check.as_str())
                .collect::<Vec<_>>(),
            ["a", "b", "c"]
        );
        // a: moved 0.008 of 0.058 (13.8 %); b: 0.001 (1.7 %).
        assert!(a.margins[0].timing_sensitive && !a.margins[1].timing_sensitive);
        assert!((a.margins[0].difference + 0.008).abs() < 1e-12);
        // c: an ideal margin of 0 is measured against 1 % of the bound's scale (40 N), not 0.
        assert!(!a.margins[2].timing_sensitive, "{:?}", a.margins[2]);
        assert_eq!(a.timing_sensitive, ["a"]);
    }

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
