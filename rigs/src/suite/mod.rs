//! HIL test suites: `[expect]` in scenario files, `rig test`, JSON and
//! JUnit reports, partitions for CI, `rig test merge`.
//!
//! - `crate::expect`: the `[expect]` and `[test]` tables (parsed when a
//!   scenario is resolved), checked against summary.json
//! - [`runner`]: collecting, running (through `rig run`'s code path), retries
//! - [`report`], [`junit`]: the reports; [`partition`]: `--partition K/N`

pub mod junit;
pub mod partition;
pub mod report;
pub mod runner;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use clap::{Args, Subcommand};

use crate::error::bad;
use crate::spec::Mode;
use partition::Partition;
use report::{Counts, Status, SuiteReport, TestResult, FORMAT};
use runner::{RunConfig, TestCase};

#[derive(Args, Debug, Clone)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct TestArgs {
    #[command(subcommand)]
    pub cmd: Option<TestCmd>,
    /// Scenario files and folders (searched recursively for *.toml files with an [expect] table).
    #[arg(required = true, value_name = "PATH")]
    pub paths: Vec<PathBuf>,
    /// Run every test in this mode instead of its own ([test] mode, default realtime).
    #[arg(long, value_parser = crate::cli::mode_arg())]
    pub mode: Option<Mode>,
    /// In-process and lockstep tests run in parallel on this many threads (default: one per core).
    #[arg(long, short = 'j')]
    pub jobs: Option<usize>,
    /// Re-run a failed realtime test up to N times; a pass on a retry is reported as flaky.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub retries: u32,
    /// Run only slice K of N (tests by index in sorted order: test i is in slice i mod N + 1).
    #[arg(long, value_name = "K/N")]
    pub partition: Option<Partition>,
    /// Only the tests whose path contains this text (repeatable: any of them).
    #[arg(long, value_name = "TEXT")]
    pub filter: Vec<String>,
    /// Write a JUnit XML report.
    #[arg(long, value_name = "PATH")]
    pub junit: Option<PathBuf>,
    /// Write a JSON report.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Folder for the run folders (default: runs/test-<UTC time>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a parameter in every test: KEY=VALUE (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// List the tests (of the partition) and exit without running them.
    #[arg(long)]
    pub list: bool,
    /// Rewrite each golden recording from this run instead of comparing.
    #[arg(long)]
    pub update_golden: bool,
}

#[derive(Subcommand, Debug, Clone)]
pub enum TestCmd {
    /// Join partial reports (JSON or JUnit, e.g. one per partition) into one.
    Merge(MergeArgs),
}

#[derive(Args, Debug, Clone)]
pub struct MergeArgs {
    /// Reports written by `rig test --json` or `--junit`.
    #[arg(required = true, value_name = "REPORT")]
    pub reports: Vec<PathBuf>,
    /// Write the merged JSON report.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Write the merged JUnit XML report.
    #[arg(long, value_name = "PATH")]
    pub junit: Option<PathBuf>,
}

/// `rig test`.
pub fn test(a: TestArgs) -> anyhow::Result<ExitCode> {
    if let Some(TestCmd::Merge(m)) = a.cmd {
        return merge(m);
    }
    if a.jobs == Some(0) {
        return Err(bad("--jobs: must be at least 1"));
    }
    for p in [&a.junit, &a.json].into_iter().flatten() {
        check_writable(p)?;
    }
    // Everything is read and validated before anything runs.
    let files = runner::collect(&a.paths)?;
    let cases: Vec<TestCase> = files
        .iter()
        .enumerate()
        .map(|(i, p)| runner::load(p, i, &a.sets, !a.update_golden))
        .collect::<Result<_, _>>()?;
    if cases.is_empty() {
        return Err(bad(format!(
            "no scenario file with an [expect] table under {}",
            a.paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let filtered: Vec<TestCase> = cases
        .into_iter()
        .filter(|c| a.filter.is_empty() || a.filter.iter().any(|f| c.id.contains(f.as_str())))
        .collect();
    let suite_size = filtered.len();
    let selected = match a.partition {
        Some(p) => p.select(&filtered),
        None => filtered,
    };
    let cfg = RunConfig {
        mode_override: a.mode,
        sets: a.sets.clone(),
        retries: a.retries,
        out: match &a.out {
            Some(d) => d.clone(),
            None => PathBuf::from("runs").join(format!("test-{}", crate::ui::timestamp())),
        },
        update_golden: a.update_golden,
    };
    if a.list {
        for c in &selected {
            println!("{:<9} {}", c.mode(&cfg).name(), c.id);
        }
        return Ok(ExitCode::SUCCESS);
    }
    std::fs::create_dir_all(&cfg.out)
        .map_err(|e| bad(format!("--out {}: cannot create: {e}", cfg.out.display())))?;
    let _ = hil_bus::shutdown::install();
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let started_utc = utc_now();
    let t0 = Instant::now();
    match a.partition {
        Some(p) => println!(
            "rig test: {} of {} tests (partition {p}), run folders in {}",
            selected.len(),
            suite_size,
            cfg.out.display()
        ),
        None => println!(
            "rig test: {} tests, run folders in {}",
            selected.len(),
            cfg.out.display()
        ),
    }
    let mut tests = run_all(&selected, &cfg, jobs);
    tests.sort_by_key(|t| t.index);
    let report = SuiteReport {
        format: FORMAT.into(),
        partition: a.partition,
        merged_partitions: vec![],
        suite_size,
        mode_override: a.mode.map(|m| m.name().to_string()),
        started_utc,
        duration_s: t0.elapsed().as_secs_f64(),
        counts: Counts::of(&tests),
        tests,
    };
    finish(&report, &a.json, &a.junit, Some(cfg.out.as_path()))
}

/// Print the table, write the reports, pick the exit code.
fn finish(
    report: &SuiteReport,
    json: &Option<PathBuf>,
    junit: &Option<PathBuf>,
    out: Option<&Path>,
) -> anyhow::Result<ExitCode> {
    println!();
    print!("{}", report.table());
    let text = report.to_json();
    if let Some(dir) = out {
        std::fs::write(dir.join("report.json"), &text)?;
    }
    if let Some(p) = json {
        std::fs::write(p, &text).map_err(|e| anyhow::anyhow!("--json {}: {e}", p.display()))?;
    }
    if let Some(p) = junit {
        std::fs::write(p, junit::write(report))
            .map_err(|e| anyhow::anyhow!("--junit {}: {e}", p.display()))?;
    }
    Ok(if report.all_passed() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn check_writable(p: &Path) -> anyhow::Result<()> {
    let dir = p
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(bad(format!(
            "{}: no such folder {}",
            p.display(),
            dir.display()
        )));
    }
    Ok(())
}

/// Run the tests: in-process and lockstep in parallel, then realtime ones
/// by one, alone. A live progress line on a terminal; one line per finished
/// test always.
fn run_all(cases: &[TestCase], cfg: &RunConfig, jobs: usize) -> Vec<TestResult> {
    let pb = crate::ui::progress_bar(cases.len() as u64, "rig test");
    let (parallel, serial): (Vec<&TestCase>, Vec<&TestCase>) =
        cases.iter().partition(|c| c.mode(cfg) != Mode::Realtime);
    let (tx, rx) = crossbeam_channel::unbounded::<TestResult>();
    let mut results = Vec::with_capacity(cases.len());
    let failed = AtomicUsize::new(0);
    let report = |r: TestResult, results: &mut Vec<TestResult>| {
        if r.status.is_bad() {
            failed.fetch_add(1, Ordering::Relaxed);
        }
        pb.suspend(|| {
            println!(
                "{:>6} [{:>7.2} s] {} ({})",
                r.status.label(),
                r.duration_s,
                r.id,
                r.mode
            );
            if r.status != Status::Pass {
                for f in &r.failures {
                    println!("         {f}");
                }
            }
        });
        pb.inc(1);
        pb.set_message(format!("{} failed", failed.load(Ordering::Relaxed)));
        results.push(r);
    };
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(parallel.len()) {
            let tx = tx.clone();
            let (next, parallel) = (&next, &parallel);
            scope.spawn(move || loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(case) = parallel.get(i) else { break };
                let r = if hil_bus::shutdown::requested() {
                    interrupted(case, cfg)
                } else {
                    runner::run_test(case, cfg)
                };
                if tx.send(r).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        for r in rx.iter() {
            report(r, &mut results);
        }
    });
    for case in serial {
        pb.set_message(format!(
            "{} failed, running {} (realtime)",
            failed.load(Ordering::Relaxed),
            case.id
        ));
        let r = if hil_bus::shutdown::requested() {
            interrupted(case, cfg)
        } else {
            runner::run_test(case, cfg)
        };
        report(r, &mut results);
    }
    pb.finish_and_clear();
    results
}

fn interrupted(case: &TestCase, cfg: &RunConfig) -> TestResult {
    TestResult {
        id: case.id.clone(),
        index: case.index,
        scenario: case.scenario.clone(),
        controller: case.controller.clone(),
        mode: case.mode(cfg).name().into(),
        status: Status::Skip,
        duration_s: 0.0,
        run_dir: None,
        failures: vec!["not run: interrupted (Ctrl-C)".into()],
        checks: vec![],
        metrics: serde_json::Value::Null,
        attempts: vec![],
    }
}

/// ISO 8601 UTC, e.g. 2026-12-15T01:02:03Z.
fn utc_now() -> String {
    let t = crate::ui::timestamp(); // 20261215-010203
    if t.len() == 15 {
        format!(
            "{}-{}-{}T{}:{}:{}Z",
            &t[0..4],
            &t[4..6],
            &t[6..8],
            &t[9..11],
            &t[11..13],
            &t[13..15]
        )
    } else {
        t
    }
}

/// Read one partial report, JSON or JUnit (by its first character).
pub fn read_report(path: &Path) -> anyhow::Result<SuiteReport> {
    let text =
        std::fs::read_to_string(path).map_err(|e| bad(format!("{}: {e}", path.display())))?;
    if text.trim_start().starts_with('<') {
        junit::parse(&text).map_err(|e| {
            bad(format!(
                "{}: not a JUnit report of rig test: {e}",
                path.display()
            ))
        })
    } else {
        let r: SuiteReport = serde_json::from_str(&text).map_err(|e| {
            bad(format!(
                "{}: not a JSON report of rig test: {}",
                path.display(),
                plant_rt::params::one_line(&e.to_string())
            ))
        })?;
        if r.format != FORMAT {
            return Err(bad(format!(
                "{}: format \"{}\", expected \"{FORMAT}\"",
                path.display(),
                r.format
            )));
        }
        Ok(r)
    }
}

/// Join partial reports: every test once, in suite order.
pub fn merge_reports(parts: &[(String, SuiteReport)]) -> anyhow::Result<SuiteReport> {
    let mut tests: Vec<TestResult> = Vec::new();
    let mut seen: std::collections::BTreeMap<String, &str> = Default::default();
    let mut partitions: Vec<Partition> = Vec::new();
    let mut suite_size = 0;
    for (name, r) in parts {
        for t in &r.tests {
            if let Some(other) = seen.insert(t.id.clone(), name) {
                return Err(bad(format!(
                    "{name}: test {} is also in {other} (overlapping partitions?)",
                    t.id
                )));
            }
            tests.push(t.clone());
        }
        partitions.extend(r.partition);
        partitions.extend(r.merged_partitions.iter().copied());
        suite_size = suite_size.max(r.suite_size);
    }
    partitions.sort_by_key(|p| (p.n, p.k));
    partitions.dedup();
    tests.sort_by(|a, b| (a.index, &a.id).cmp(&(b.index, &b.id)));
    let started_utc = parts
        .iter()
        .map(|(_, r)| r.started_utc.clone())
        .filter(|s| !s.is_empty())
        .min()
        .unwrap_or_default();
    Ok(SuiteReport {
        format: FORMAT.into(),
        partition: None,
        merged_partitions: partitions,
        suite_size,
        mode_override: parts.iter().find_map(|(_, r)| r.mode_override.clone()),
        started_utc,
        duration_s: parts.iter().map(|(_, r)| r.duration_s).sum(),
        counts: Counts::of(&tests),
        tests,
    })
}

/// Partitions of K/N not among `have` (if they all share one N).
pub fn missing_partitions(have: &[Partition]) -> Vec<Partition> {
    let Some(n) = have.first().map(|p| p.n) else {
        return vec![];
    };
    if have.iter().any(|p| p.n != n) {
        return vec![];
    }
    (1..=n)
        .map(|k| Partition { k, n })
        .filter(|p| !have.contains(p))
        .collect()
}

/// `rig test merge`.
pub fn merge(m: MergeArgs) -> anyhow::Result<ExitCode> {
    for p in [&m.junit, &m.json].into_iter().flatten() {
        check_writable(p)?;
    }
    let parts: Vec<(String, SuiteReport)> = m
        .reports
        .iter()
        .map(|p| -> anyhow::Result<(String, SuiteReport)> {
            Ok((p.display().to_string(), read_report(p)?))
        })
        .collect::<anyhow::Result<_>>()?;
    let merged = merge_reports(&parts)?;
    let missing = missing_partitions(&merged.merged_partitions);
    if !missing.is_empty() {
        eprintln!(
            "warning: partitions missing from the merge: {}",
            missing
                .iter()
                .map(|p| p.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if merged.tests.len() < merged.suite_size && missing.is_empty() {
        eprintln!(
            "warning: the merged reports hold {} of the suite's {} tests",
            merged.tests.len(),
            merged.suite_size
        );
    }
    finish(&merged, &m.json, &m.junit, None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(k: usize, n: usize, ids: &[(&str, usize, Status)]) -> SuiteReport {
        let tests: Vec<TestResult> = ids
            .iter()
            .map(|(id, index, status)| TestResult {
                id: id.to_string(),
                index: *index,
                scenario: "s".into(),
                controller: "c".into(),
                mode: "inprocess".into(),
                status: *status,
                duration_s: 1.0,
                run_dir: None,
                failures: vec![],
                checks: vec![],
                metrics: serde_json::Value::Null,
                attempts: vec![],
            })
            .collect();
        SuiteReport {
            format: FORMAT.into(),
            partition: Some(Partition { k, n }),
            merged_partitions: vec![],
            suite_size: 5,
            mode_override: None,
            started_utc: format!("2026-12-15T00:00:0{k}Z"),
            duration_s: 2.0,
            counts: Counts::of(&tests),
            tests,
        }
    }

    #[test]
    fn merge_joins_in_suite_order_and_rejects_overlaps() {
        let a = part(
            1,
            2,
            &[
                ("a", 0, Status::Pass),
                ("c", 2, Status::Fail),
                ("e", 4, Status::Pass),
            ],
        );
        let b = part(2, 2, &[("b", 1, Status::Flaky), ("d", 3, Status::Pass)]);
        let m =
            merge_reports(&[("b.json".into(), b.clone()), ("a.json".into(), a.clone())]).unwrap();
        assert_eq!(
            m.tests.iter().map(|t| t.id.as_str()).collect::<Vec<_>>(),
            ["a", "b", "c", "d", "e"]
        );
        assert_eq!(
            m.counts,
            Counts {
                total: 5,
                passed: 3,
                flaky: 1,
                failed: 1,
                errors: 0,
                skipped: 0,
                invalid: 0,
                inconclusive: 0,
            }
        );
        assert_eq!(
            m.merged_partitions,
            [Partition { k: 1, n: 2 }, Partition { k: 2, n: 2 }]
        );
        assert!(missing_partitions(&m.merged_partitions).is_empty());
        assert_eq!(m.duration_s, 4.0);
        assert_eq!(m.started_utc, "2026-12-15T00:00:01Z");
        assert!(!m.all_passed());
        assert_eq!(
            missing_partitions(&[Partition { k: 2, n: 3 }]),
            [Partition { k: 1, n: 3 }, Partition { k: 3, n: 3 }]
        );
        let e =
            merge_reports(&[("a.json".into(), a.clone()), ("again.json".into(), a)]).unwrap_err();
        assert!(e.to_string().contains("overlapping"), "{e}");
    }
}
