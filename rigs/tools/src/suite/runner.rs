//! `rig test`: run one collected test through the same path as `rig run`
//! ([`rig_run::pipeline::run`]), with its retries, then check its `summary.json`,
//! its trace (a golden) and its `assess.json`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::Value;

use super::collect::TestCase;
use super::golden::check_golden;
use super::report::{Against, Attempt, CheckMargin, Status, TestResult, WorstMargin};
use rig_run::expect::Check;
use rig_run::pipeline::RunPlan;
use rig_run::spec::Mode;

/// What one test run needs besides its case.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub mode_override: Option<Mode>,
    pub sets: Vec<String>,
    pub retries: u32,
    pub out: PathBuf,
    pub update_golden: bool,
    /// `--live`: the Rerun viewer every test streams to (gRPC URL).
    pub live: Option<String>,
    /// `--against MODE`: also run each test in MODE (ideal timing) and
    /// compare the margins; with the `--sensitive-share`.
    pub against: Option<(Mode, f64)>,
}

impl TestCase {
    pub fn mode(&self, cfg: &RunConfig) -> Mode {
        cfg.mode_override.unwrap_or_else(|| self.options.mode())
    }

    /// The run folder of one try.
    fn run_dir(&self, cfg: &RunConfig, attempt: u32) -> PathBuf {
        let stem = self
            .path
            .file_stem()
            .map_or("test".into(), |s| s.to_string_lossy().into_owned());
        let base = format!("{:03}-{stem}", self.index);
        cfg.out.join(if attempt == 0 {
            base
        } else {
            format!("{base}.retry{attempt}")
        })
    }
}

/// Run one test (with its retries) and check it.
pub fn run_test(case: &TestCase, cfg: &RunConfig) -> TestResult {
    let mode = case.mode(cfg);
    let mut result = TestResult {
        id: case.id.clone(),
        index: case.index,
        scenario: case.scenario.clone(),
        controller: case.controller.clone(),
        mode: mode.name().into(),
        status: Status::Skip,
        duration_s: 0.0,
        run_dir: None,
        failures: vec![],
        checks: vec![],
        metrics: Value::Null,
        attempts: vec![],
        worst_margin: None,
        margins: vec![],
        against: None,
    };
    if let Err(why) = case.options.runs_in(mode) {
        result.failures = vec![why];
        return result;
    }
    // Deterministic modes give the same result again: only realtime retries.
    let tries = if mode == Mode::Realtime {
        cfg.retries + 1
    } else {
        1
    };
    for attempt in 0..tries {
        if attempt > 0 && hil_bus::shutdown::requested() {
            break;
        }
        let dir = case.run_dir(cfg, attempt);
        let t0 = Instant::now();
        let (status, failures, checks, metrics, margins) = run_once(case, cfg, mode, &dir);
        let dt = t0.elapsed().as_secs_f64();
        result.duration_s += dt;
        result.attempts.push(Attempt {
            status,
            duration_s: dt,
            run_dir: Some(dir.display().to_string()),
            failures: failures.clone(),
        });
        result.run_dir = Some(dir.display().to_string());
        (result.failures, result.checks, result.metrics) = (failures, checks, metrics);
        result.worst_margin = WorstMargin::of(&margins);
        result.margins = margins;
        if status == Status::Pass {
            break;
        }
    }
    result.status = final_status(&result.attempts);
    if let Some((other, share)) = cfg.against.filter(|(m, _)| *m != mode) {
        if result.status != Status::Skip && !hil_bus::shutdown::requested() {
            let dir = case
                .run_dir(cfg, 0)
                .with_extension(format!("against-{}", other.name()));
            let (status, _, _, _, ideal) = run_once(case, cfg, other, &dir);
            result.against = Some(Against::pair(
                other.name(),
                Some(dir.display().to_string()),
                status,
                share,
                &result.margins,
                &ideal,
            ));
        }
    }
    result
}

/// A test's status from its tries: the last one's, and flaky when it passed
/// only on a retry.
pub fn final_status(attempts: &[Attempt]) -> Status {
    match attempts.last() {
        None => Status::Skip,
        Some(a) if a.status == Status::Pass && attempts.len() > 1 => Status::Flaky,
        Some(a) => a.status,
    }
}

/// One run through `rig run`'s own code path, then the checks.
fn run_once(
    case: &TestCase,
    cfg: &RunConfig,
    mode: Mode,
    dir: &Path,
) -> (Status, Vec<String>, Vec<Check>, Value, Vec<CheckMargin>) {
    let error = |msg: String| (Status::Error, vec![msg], vec![], Value::Null, vec![]);
    if let Err(e) = std::fs::create_dir_all(dir) {
        return error(format!(
            "cannot create the run folder {}: {e}",
            dir.display()
        ));
    }
    let plan = RunPlan {
        out: Some(dir.to_path_buf()),
        sets: cfg.sets.clone(),
        on_death: case
            .options
            .on_death
            .clone()
            .unwrap_or_else(|| "continue".into()),
        kill: case.options.kill.clone(),
        restart_after: case.options.restart_after,
        quiet: true,
        live: cfg.live.clone(),
        ..RunPlan::new(case.path.display().to_string(), mode)
    };
    // Whether the outcome was "completed" does not decide: the
    // expectations do (a test may expect "halted").
    if let Err(e) = rig_run::pipeline::run(&plan) {
        return error(rig_run::error::one_line_error(&e));
    }
    // Through the type that wrote it; the checks then address its figures
    // by their dotted paths in the same document.
    let summary = match rig_run::summary::Summary::read(&dir.join("summary.json")) {
        Ok(s) => s,
        Err(e) => return error(e.to_string()),
    };
    let summary = match serde_json::to_value(&summary) {
        Ok(v) => v,
        Err(e) => return error(format!("{}: {e}", dir.join("summary.json").display())),
    };
    let metrics = summary["metrics"].clone();
    let mut checks = case.expect.check(&summary);
    if let Some(g) = &case.expect.golden {
        checks.push(check_golden(g, &dir.join("trace.rrd"), cfg.update_golden));
    }
    // Signal assessments, baseline and timing validity: what the run
    // itself judged (`rig run` writes assess.json, rig_run::assess).
    let mut margins = bound_margins(case, &summary);
    match assessed_checks(case, cfg, dir) {
        Ok((more, assessed)) => {
            checks.extend(more);
            margins.extend(assessed);
        }
        Err(e) => return error(e),
    }
    let failures = TestResult::failure_lines(&checks);
    let status = TestResult::status_of(&checks);
    (status, failures, checks, metrics, margins)
}

/// The margins of the `[expect]` bounds on summary.json figures that the
/// run measured (a bound on an absent or null figure has none).
fn bound_margins(case: &TestCase, summary: &Value) -> Vec<CheckMargin> {
    case.expect
        .bounds
        .iter()
        .filter_map(|b| {
            let x = rig_run::expect::lookup(summary, &b.path)?.as_f64()?;
            Some(CheckMargin {
                check: format!("{} {}", b.path, b.bound),
                unit: String::new(),
                margin: b.bound.margin(x),
                scale: b.bound.scale(),
            })
        })
        .collect()
}

/// The checks of the run's `assess.json`; with `--update-golden` the
/// baseline is rewritten from the run instead of compared.
fn assessed_checks(
    case: &TestCase,
    cfg: &RunConfig,
    dir: &Path,
) -> Result<(Vec<Check>, Vec<CheckMargin>), String> {
    use rig_run::expect::assessed::AssessmentChecks as _;
    let path = dir.join(rig_run::assess::run::FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut a: rig_run::assess::run::RunAssessment =
        serde_json::from_str(&text).map_err(|e| format!("{}: unreadable: {e}", path.display()))?;
    let mut extra = Vec::new();
    if let (true, Some(b)) = (cfg.update_golden, &case.expect.baseline) {
        a.baseline = None;
        let golden = rig_run::expect::Golden {
            shown: b.shown.clone(),
            path: b.path.clone(),
            rel_tol: 0.0,
            abs_tol: 0.0,
        };
        extra.push(check_golden(&golden, &dir.join("trace.rrd"), true));
    }
    let mut checks = a.checks();
    checks.extend(extra);
    let margins = a
        .margins()
        .into_iter()
        .map(|m| CheckMargin {
            check: m.check,
            unit: m.unit,
            margin: m.robustness.margin,
            scale: m.robustness.scale,
        })
        .collect();
    Ok((checks, margins))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tries(s: &[Status]) -> Vec<Attempt> {
        s.iter()
            .map(|&status| Attempt {
                status,
                duration_s: 1.0,
                run_dir: None,
                failures: vec![],
            })
            .collect()
    }

    #[test]
    fn a_pass_on_a_retry_is_flaky() {
        assert_eq!(final_status(&tries(&[Status::Pass])), Status::Pass);
        assert_eq!(
            final_status(&tries(&[Status::Fail, Status::Pass])),
            Status::Flaky
        );
        assert_eq!(
            final_status(&tries(&[Status::Error, Status::Fail, Status::Pass])),
            Status::Flaky
        );
        assert_eq!(
            final_status(&tries(&[Status::Fail, Status::Fail])),
            Status::Fail
        );
        assert_eq!(
            final_status(&tries(&[Status::Fail, Status::Error])),
            Status::Error
        );
        assert_eq!(final_status(&[]), Status::Skip);
    }
}
