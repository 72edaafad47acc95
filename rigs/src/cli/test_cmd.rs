//! `rig test`'s flags (the command is [`rig_tools::suite`]).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};

use rig_run::spec::Mode;
use rig_tools::suite::partition::Partition;
use rig_tools::suite::{MergeRequest, TestRequest};

#[derive(Args, Debug, Clone)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct TestArgs {
    #[command(subcommand)]
    pub cmd: Option<TestCmd>,
    /// Scenario files and folders (searched recursively for *.toml files with an [expect] table).
    #[arg(required = true, value_name = "PATH")]
    pub paths: Vec<PathBuf>,
    /// Run every test in this mode instead of its own ([test] mode, default realtime).
    #[arg(long, value_parser = super::mode_arg())]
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
    /// Write the report as one self-contained HTML page (counts, every
    /// test, a figure of what decided each failing one).
    #[arg(long, value_name = "PATH")]
    pub html: Option<PathBuf>,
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
    /// Stream every test's run to a Rerun viewer, each its own recording:
    /// the one at URL (rerun+http://HOST:PORT/proxy or HOST:PORT), or,
    /// without URL, one the rig starts (its address is printed).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "")]
    pub live: Option<String>,
    /// Also run each test in this mode (lockstep or inprocess: ideal,
    /// deterministic timing) and report every margin both ways, flagging
    /// the timing-sensitive ones.
    #[arg(long, value_name = "MODE", value_parser = super::mode_arg())]
    pub against: Option<Mode>,
    /// With --against: a margin that moved by more than this share of its
    /// ideal-timing value is timing-sensitive.
    #[arg(
        long,
        value_name = "SHARE",
        default_value_t = 0.1,
        requires = "against"
    )]
    pub sensitive_share: f64,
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
    /// Write the merged report as one self-contained HTML page.
    #[arg(long, value_name = "PATH")]
    pub html: Option<PathBuf>,
}

/// `rig test` and `rig test merge`.
pub fn test(a: TestArgs) -> anyhow::Result<ExitCode> {
    if let Some(TestCmd::Merge(m)) = a.cmd {
        return rig_tools::suite::merge(MergeRequest {
            reports: m.reports,
            json: m.json,
            junit: m.junit,
            html: m.html,
        });
    }
    rig_tools::suite::test(TestRequest {
        paths: a.paths,
        mode: a.mode,
        jobs: a.jobs,
        retries: a.retries,
        partition: a.partition,
        filter: a.filter,
        junit: a.junit,
        json: a.json,
        html: a.html,
        out: a.out,
        sets: a.sets,
        list: a.list,
        update_golden: a.update_golden,
        live: a.live,
        against: a.against,
        sensitive_share: a.sensitive_share,
    })
}
