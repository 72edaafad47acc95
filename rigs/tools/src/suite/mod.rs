//! HIL test suites: `[expect]` in scenario files, `rig test`, JSON and
//! JUnit reports, partitions for CI, `rig test merge`.
//!
//! - `rig_run::expect`: the `[expect]` and `[test]` tables (parsed when a
//!   scenario is resolved), checked against summary.json
//! - this file: the `rig test` command (its flags are `cli/test.rs`)
//! - [`collect`]: the suite's test cases; [`schedule`]: which run in
//!   parallel, which alone; [`runner`]: one test through `rig run`'s code
//!   path, with retries; [`golden`]: the golden-recording check
//! - [`report`], [`junit`]: the reports; [`partition`]: `--partition K/N`;
//!   [`merge`]: `rig test merge`

pub mod collect;
mod golden;
pub mod html;
pub mod junit;
mod merge;
pub mod partition;
pub mod report;
pub mod runner;
mod schedule;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use collect::TestCase;
pub use merge::{merge, merge_reports, missing_partitions, read_report};
use partition::Partition;
use report::{Counts, SuiteReport, FORMAT};
use rig_run::error::bad;
use rig_run::spec::Mode;
use runner::RunConfig;
use schedule::run_all;

/// What `rig test` was asked (the command line's flags, `cli/test_cmd.rs`).
#[derive(Debug, Clone)]
pub struct TestRequest {
    /// Scenario files and folders (searched recursively for *.toml files with an [expect] table).
    pub paths: Vec<PathBuf>,
    /// Run every test in this mode instead of its own ([test] mode, default realtime).
    pub mode: Option<Mode>,
    /// In-process and lockstep tests run in parallel on this many threads (default: one per core).
    pub jobs: Option<usize>,
    /// Re-run a failed realtime test up to N times; a pass on a retry is reported as flaky.
    pub retries: u32,
    /// Run only slice K of N (tests by index in sorted order: test i is in slice i mod N + 1).
    pub partition: Option<Partition>,
    /// Only the tests whose path contains this text (repeatable: any of them).
    pub filter: Vec<String>,
    /// Write a JUnit XML report.
    pub junit: Option<PathBuf>,
    /// Write a JSON report.
    pub json: Option<PathBuf>,
    /// Write the report as one self-contained HTML page (counts, every
    /// test, a figure of what decided each failing one).
    pub html: Option<PathBuf>,
    /// Folder for the run folders (default: runs/test-<UTC time>/).
    pub out: Option<PathBuf>,
    /// Override a parameter in every test: KEY=VALUE (repeatable).
    pub sets: Vec<String>,
    /// List the tests (of the partition) and exit without running them.
    pub list: bool,
    /// Rewrite each golden recording from this run instead of comparing.
    pub update_golden: bool,
    /// Stream every test's run to a Rerun viewer, each its own recording:
    /// the one at URL (rerun+http://HOST:PORT/proxy or HOST:PORT), or,
    /// without URL, one the rig starts (its address is printed).
    pub live: Option<String>,
    /// Also run each test in this mode (lockstep or inprocess: ideal,
    /// deterministic timing) and report every margin both ways, flagging
    /// the timing-sensitive ones.
    pub against: Option<Mode>,
    /// With --against: a margin that moved by more than this share of its
    /// ideal-timing value is timing-sensitive.
    pub sensitive_share: f64,
}

/// What `rig test merge` was asked.
#[derive(Debug, Clone)]
pub struct MergeRequest {
    /// Reports written by `rig test --json` or `--junit`.
    pub reports: Vec<PathBuf>,
    /// Write the merged JSON report.
    pub json: Option<PathBuf>,
    /// Write the merged JUnit XML report.
    pub junit: Option<PathBuf>,
    /// Write the merged report as one self-contained HTML page.
    pub html: Option<PathBuf>,
}

/// `rig test`.
pub fn test(a: TestRequest) -> anyhow::Result<ExitCode> {
    if a.jobs == Some(0) {
        return Err(bad("--jobs: must be at least 1"));
    }
    for p in [&a.junit, &a.json, &a.html].into_iter().flatten() {
        check_writable(p)?;
    }
    // Everything is read and validated before anything runs.
    let (selected, suite_size) = select_cases(&a)?;
    let mut cfg = run_config(&a)?;
    if a.list {
        for c in &selected {
            println!("{:<9} {}", c.mode(&cfg).name(), c.id);
        }
        return Ok(ExitCode::SUCCESS);
    }
    std::fs::create_dir_all(&cfg.out)
        .map_err(|e| bad(format!("--out {}: cannot create: {e}", cfg.out.display())))?;
    let _ = hil_bus::shutdown::install();
    let live_viewer = match rig_run::rerun_viewer::live_arg(a.live.as_deref())? {
        (_, true) => {
            let v = rig_run::rerun_viewer::Viewer::start_for_live()?;
            cfg.live = Some(v.grpc_url.clone());
            Some(v)
        }
        _ => None,
    };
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
    let code = finish(&report, &a.json, &a.junit, &a.html, Some(cfg.out.as_path()));
    if let Some(v) = live_viewer {
        v.keep_until_enter();
    }
    code
}

/// The suite's cases under `a.paths`, filtered and partitioned, and the
/// size of the filtered suite before partitioning.
fn select_cases(a: &TestRequest) -> anyhow::Result<(Vec<TestCase>, usize)> {
    let files = collect::collect(&a.paths)?;
    let cases: Vec<TestCase> = files
        .iter()
        .enumerate()
        .map(|(i, p)| collect::load(p, i, &a.sets, !a.update_golden))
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
    Ok((selected, suite_size))
}

/// What every test run needs from the flags, checked.
fn run_config(a: &TestRequest) -> anyhow::Result<RunConfig> {
    Ok(RunConfig {
        mode_override: a.mode,
        sets: a.sets.clone(),
        retries: a.retries,
        out: match &a.out {
            Some(d) => d.clone(),
            None => PathBuf::from("runs").join(format!("test-{}", rig_run::ui::timestamp())),
        },
        update_golden: a.update_golden,
        against: match a.against {
            None => None,
            Some(Mode::Realtime) => {
                return Err(bad(
                    "--against: lockstep or inprocess (a mode with ideal timing), not realtime",
                ))
            }
            Some(_) if !(a.sensitive_share.is_finite() && a.sensitive_share > 0.0) => {
                return Err(bad(format!(
                    "--sensitive-share: a positive share, got {}",
                    a.sensitive_share
                )))
            }
            Some(m) => Some((m, a.sensitive_share)),
        },
        live: rig_run::rerun_viewer::live_arg(a.live.as_deref())?.0,
    })
}

/// Print the table, write the reports, pick the exit code.
pub(super) fn finish(
    report: &SuiteReport,
    json: &Option<PathBuf>,
    junit: &Option<PathBuf>,
    html: &Option<PathBuf>,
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
    if let Some(p) = html {
        html::write(report, p).map_err(|e| anyhow::anyhow!("--html {e:#}"))?;
        println!("report: {}", p.display());
    }
    Ok(ExitCode::from(report.exit_code()))
}

pub(super) fn check_writable(p: &Path) -> anyhow::Result<()> {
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

/// ISO 8601 UTC, e.g. 2026-12-15T01:02:03Z.
fn utc_now() -> String {
    let t = rig_run::ui::timestamp(); // 20261215-010203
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
