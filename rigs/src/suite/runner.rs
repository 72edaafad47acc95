//! `rig test`: collect the scenario files that have expectations, run each
//! through the same path as `rig run` ([`crate::cli::run`]), check its
//! `summary.json` (and trace, for a golden), and report.
//!
//! Scheduling: in-process and lockstep tests run in parallel (`--jobs`), as
//! their results do not depend on machine load; then the realtime tests run
//! one at a time with nothing else running, because they measure deadlines
//! and must not share cores.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::Value;

use super::report::{Attempt, Status, TestResult};
use crate::cli::RunArgs;
use crate::expect::{parse_tables, Check, CheckStatus, Expectations, TestOptions};
use crate::spec::Mode;
use crate::spec::SpecError;

/// One scenario file with expectations, validated.
#[derive(Debug, Clone)]
pub struct TestCase {
    /// The path as collected (the test's name in every report).
    pub id: String,
    pub path: PathBuf,
    /// Position in the sorted suite.
    pub index: usize,
    pub scenario: String,
    pub controller: String,
    pub expect: Expectations,
    pub options: TestOptions,
}

fn file_error(file: &Path, reason: String) -> SpecError {
    SpecError {
        file: file.display().to_string(),
        key: "(file)".into(),
        reason,
    }
}

/// Whether a TOML file has an `[expect]` table (unreadable or invalid TOML
/// is an error: the suite must not silently lose a test).
fn has_expectations(path: &Path) -> Result<bool, SpecError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| file_error(path, plant_rt::params::one_line(&e.to_string())))?;
    let doc: toml::Table = toml::from_str(&text).map_err(|e| {
        let pe = plant_rt::params::toml_error(&text, &e);
        SpecError {
            file: path.display().to_string(),
            key: pe.key,
            reason: pe.reason,
        }
    })?;
    Ok(doc.contains_key("expect"))
}

/// Every scenario file with expectations under `paths` (files, or folders
/// searched recursively for `*.toml`), sorted, without duplicates. A file
/// named explicitly must have an `[expect]` table.
pub fn collect(paths: &[PathBuf]) -> Result<Vec<PathBuf>, SpecError> {
    let mut found = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut stack = vec![p.clone()];
            while let Some(dir) = stack.pop() {
                let rd = std::fs::read_dir(&dir)
                    .map_err(|e| file_error(&dir, plant_rt::params::one_line(&e.to_string())))?;
                for entry in rd.flatten() {
                    let path = entry.path();
                    let hidden = entry.file_name().to_string_lossy().starts_with('.');
                    if hidden {
                        continue;
                    }
                    if path.is_dir() {
                        stack.push(path);
                    } else if path.extension().is_some_and(|x| x == "toml")
                        && has_expectations(&path)?
                    {
                        found.push(path);
                    }
                }
            }
        } else if p.is_file() {
            if !has_expectations(p)? {
                return Err(SpecError {
                    file: p.display().to_string(),
                    key: "expect".into(),
                    reason: "no [expect] table: rig test runs scenarios with expectations".into(),
                });
            }
            found.push(p.clone());
        } else {
            return Err(file_error(p, "no such file or folder".into()));
        }
    }
    let mut ids: Vec<(String, PathBuf)> = found.into_iter().map(|p| (id_of(&p), p)).collect();
    ids.sort();
    ids.dedup_by(|a, b| a.0 == b.0);
    Ok(ids.into_iter().map(|(_, p)| p).collect())
}

/// The test's name: its path without a leading `./`.
pub fn id_of(p: &Path) -> String {
    let s = p.display().to_string();
    s.strip_prefix("./").map(String::from).unwrap_or(s)
}

/// Resolve (validate) a scenario file and read its expectations.
pub fn load(
    path: &Path,
    index: usize,
    sets: &[String],
    require_golden: bool,
) -> Result<TestCase, SpecError> {
    let file = path.display().to_string();
    let spec = crate::expect::resolve(&file, None, sets)?;
    let text = std::fs::read_to_string(path).map_err(|e| file_error(path, e.to_string()))?;
    let doc: toml::Table = toml::from_str(&text)
        .map_err(|e| file_error(path, plant_rt::params::one_line(&e.to_string())))?;
    let table = |k: &str| doc.get(k).and_then(|v| v.as_table());
    let (expect, options) = parse_tables(&file, table("expect"), table("test"), require_golden)?
        .ok_or_else(|| SpecError {
            file: file.clone(),
            key: "expect".into(),
            reason: "no [expect] table".into(),
        })?;
    Ok(TestCase {
        id: id_of(path),
        path: path.to_path_buf(),
        index,
        scenario: spec.0.scenario,
        controller: spec.0.controller,
        expect,
        options,
    })
}

/// What one test run needs besides its case.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub mode_override: Option<Mode>,
    pub sets: Vec<String>,
    pub retries: u32,
    pub out: PathBuf,
    pub update_golden: bool,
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
        let (status, failures, checks, metrics) = run_once(case, cfg, mode, &dir);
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
        if status == Status::Pass {
            break;
        }
    }
    result.status = final_status(&result.attempts);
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
) -> (Status, Vec<String>, Vec<Check>, Value) {
    let error = |msg: String| (Status::Error, vec![msg], vec![], Value::Null);
    if let Err(e) = std::fs::create_dir_all(dir) {
        return error(format!(
            "cannot create the run folder {}: {e}",
            dir.display()
        ));
    }
    let args = RunArgs {
        scenario: case.path.display().to_string(),
        controller: None,
        mode,
        out: Some(dir.to_path_buf()),
        sets: cfg.sets.clone(),
        csv: false,
        plots: false,
        instance: None,
        on_death: case
            .options
            .on_death
            .clone()
            .unwrap_or_else(|| "continue".into()),
        kill: case.options.kill.clone(),
        restart_after: case.options.restart_after,
        quiet: true,
        external: vec![],
        connect_timeout: 30.0,
        no_rt: false,
        mdf4: false,
    };
    // The exit code only says whether the outcome was "completed"; the
    // expectations decide (a test may expect "halted").
    if let Err(e) = crate::cli::run(args) {
        return error(crate::error::one_line_error(&e));
    }
    let summary: Value = match std::fs::read_to_string(dir.join("summary.json"))
        .map_err(|e| e.to_string())
        .and_then(|t| serde_json::from_str(&t).map_err(|e| e.to_string()))
    {
        Ok(v) => v,
        Err(e) => {
            return error(format!(
                "{}: unreadable: {e}",
                dir.join("summary.json").display()
            ))
        }
    };
    let mut checks = case.expect.check(&summary);
    if let Some(g) = &case.expect.golden {
        checks.push(check_golden(g, &dir.join("trace.rrd"), cfg.update_golden));
    }
    // Signal assessments, baseline and timing validity: what the run
    // itself judged (`rig run` writes assess.json, crate::assess).
    match assessed_checks(case, cfg, dir) {
        Ok(more) => checks.extend(more),
        Err(e) => return error(e),
    }
    let failures = TestResult::failure_lines(&checks);
    let status = TestResult::status_of(&checks);
    (
        status,
        failures,
        checks,
        summary.get("metrics").cloned().unwrap_or(Value::Null),
    )
}

/// The checks of the run's `assess.json`; with `--update-golden` the
/// baseline is rewritten from the run instead of compared.
fn assessed_checks(case: &TestCase, cfg: &RunConfig, dir: &Path) -> Result<Vec<Check>, String> {
    use crate::expect::assessed::AssessmentChecks as _;
    let path = dir.join(crate::assess::run::FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut a: crate::assess::run::RunAssessment =
        serde_json::from_str(&text).map_err(|e| format!("{}: unreadable: {e}", path.display()))?;
    let mut extra = Vec::new();
    if let (true, Some(b)) = (cfg.update_golden, &case.expect.baseline) {
        a.baseline = None;
        let golden = crate::expect::Golden {
            shown: b.shown.clone(),
            path: b.path.clone(),
            rel_tol: 0.0,
            abs_tol: 0.0,
        };
        extra.push(check_golden(&golden, &dir.join("trace.rrd"), true));
    }
    let mut checks = a.checks();
    checks.extend(extra);
    Ok(checks)
}

/// The run's trace against a golden recording, signal by signal (as
/// `rig inspect --diff`).
fn check_golden(g: &crate::expect::Golden, trace: &Path, update: bool) -> Check {
    let expectation = format!(
        "trace.rrd == golden {} (rel_tol {:e}, abs_tol {:e})",
        g.shown, g.rel_tol, g.abs_tol
    );
    if update {
        if let Some(parent) = g.path.parent() {
            let _ = std::fs::create_dir_all(parent);
        }
        return match std::fs::copy(trace, &g.path) {
            Ok(_) => Check {
                expectation,
                measured: Value::from("updated"),
                status: CheckStatus::Pass,
                message: format!(
                    "golden {} rewritten from this run (--update-golden)",
                    g.path.display()
                ),
            },
            Err(e) => Check::new(
                expectation,
                Value::Null,
                false,
                format!("--update-golden: cannot write {}: {e}", g.path.display()),
            ),
        };
    }
    let read = |p: &Path| {
        viewer::rrd::read_trace(p).map_err(|e| {
            format!(
                "{}: {}",
                p.display(),
                plant_rt::params::one_line(&format!("{e:#}"))
            )
        })
    };
    let (a, b) = match (read(trace), read(&g.path)) {
        (Ok(a), Ok(b)) => (a, b),
        (Err(e), _) | (_, Err(e)) => {
            return Check::new(
                expectation,
                Value::Null,
                false,
                format!("cannot compare: {e}"),
            )
        }
    };
    let mut d = viewer::diff::diff(&a, &b, g.rel_tol, g.abs_tol);
    // The loops' timing reports (realtime and lockstep only) and the bus
    // bookkeeping (`/bus/*`: the senders' own clocks, unstamped in-process)
    // are not signals.
    let signal = |entity: &str| !entity.starts_with("/timing") && !entity.starts_with("/bus");
    d.series.retain(|s| signal(&s.entity));
    d.missing_in_a.retain(|m| signal(m));
    d.missing_in_b.retain(|m| signal(m));
    let differing: Vec<&viewer::diff::SeriesDiff> = d.differing().collect();
    let measured = Value::from(format!(
        "{} of {} series differ",
        differing.len(),
        d.series.len()
    ));
    if d.is_equal() {
        return Check::new(expectation, measured, true, String::new());
    }
    let mut why: Vec<String> = differing
        .iter()
        .take(3)
        .map(|s| match s.worst {
            Some(w) if s.out_of_tolerance > 0 => format!(
                "{}/{}: max |Δ| {:e} at {:.3} s",
                s.entity,
                s.series,
                s.max_abs_diff,
                w.sim_time_ns as f64 * 1e-9
            ),
            _ => format!(
                "{}/{}: {} vs {} samples",
                s.entity, s.series, s.len_a, s.len_b
            ),
        })
        .collect();
    if differing.len() > 3 {
        why.push(format!("{} more", differing.len() - 3));
    }
    if !d.missing_in_a.is_empty() || !d.missing_in_b.is_empty() {
        why.push(format!(
            "{} series only in the run, {} only in the golden",
            d.missing_in_b.len(),
            d.missing_in_a.len()
        ));
    }
    Check::new(expectation, measured, false, why.join("; "))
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
