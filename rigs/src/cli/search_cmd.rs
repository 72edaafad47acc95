//! `rig search`'s flags (the command is [`rig_tools::search`]).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Subcommand};

use rig_tools::search::strategy::Strategy;
use rig_tools::search::{bench, report, SearchRequest};
use rig_tools::suite::partition::Partition;

#[derive(Args, Debug, Clone)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SearchArgs {
    #[command(subcommand)]
    pub cmd: Option<SearchCmd>,
    /// Scenario file with an [expect] table (and optionally [search]).
    #[arg(required = true)]
    pub scenario: Option<String>,
    #[arg(long)]
    pub controller: Option<String>,
    /// Override a parameter of every candidate: KEY=VALUE (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Candidates to run (default: [search] budget, else 200).
    #[arg(long, value_name = "N")]
    pub budget: Option<usize>,
    /// Stop after this much wall time [s] (then not deterministic: how many ran depends on the machine).
    #[arg(long, value_name = "S")]
    pub time: Option<f64>,
    /// Seed of the search (default: [search] seed, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// How candidates are picked: cmaes (CMA-ES on the robustness margin),
    /// guided (sparse sampling, then mutation of the closest) or random
    /// (every knob uniform: the baseline).
    #[arg(long, default_value_t = Strategy::default())]
    pub strategy: Strategy,
    /// Threads (default: one per core).
    #[arg(long, short = 'j')]
    pub jobs: Option<usize>,
    /// Output folder (default: runs/search-<scenario>-<UTC time>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Instead of falsifying: the tolerance boundary of one or two knobs (KEY[,KEY]).
    #[arg(long, value_name = "KNOB[,KNOB]", value_delimiter = ',')]
    pub boundary: Vec<String>,
    /// Grid points per knob of the boundary map (default 41 for one knob, 11 for two).
    #[arg(long, value_name = "N", requires = "boundary")]
    pub grid: Option<usize>,
    /// Re-run the smallest failing case (and boundary points) on the real processes:
    /// lockstep (default), realtime[:N], or none.
    #[arg(long, default_value = "lockstep")]
    pub confirm: String,
    /// Run slice K of N (see `rig search merge`).
    #[arg(long, value_name = "K/N")]
    pub partition: Option<Partition>,
    #[arg(long)]
    pub quiet: bool,
    /// Write the outcome and the confirmation runs as one self-contained HTML page.
    #[arg(long, value_name = "PATH")]
    pub html: Option<PathBuf>,
}

#[derive(Subcommand, Debug, Clone)]
pub enum SearchCmd {
    /// Join the search.json of several partitions into one report.
    Merge(SearchMergeArgs),
    /// The falsification benchmark: every requirement of DIR with each
    /// strategy for N seeds (ARCH-COMP's table).
    Bench(BenchArgs),
}

#[derive(Args, Debug, Clone)]
pub struct SearchMergeArgs {
    /// search.json files of the partitions.
    #[arg(required = true, value_name = "SEARCH_JSON")]
    pub reports: Vec<PathBuf>,
    /// Write the merged report here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

#[derive(Args, Debug, Clone)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub cmd: Option<BenchCmd>,
    /// Folder of requirement files (e.g. rigs/falsification).
    #[arg(required = true)]
    pub dir: Option<PathBuf>,
    /// Seeds per requirement and strategy.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Simulations per search (ARCH-COMP: 1500).
    #[arg(long, default_value_t = 1500)]
    pub budget: usize,
    /// Strategies to compare.
    #[arg(long, value_delimiter = ',', default_value = "random,guided,cmaes")]
    pub strategies: Vec<Strategy>,
    /// Only these requirements (file stems, e.g. CL3,CL4).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Threads per search (default: one per core).
    #[arg(long, short = 'j')]
    pub jobs: Option<usize>,
    /// Run slice K of N of the (requirement, strategy, seed) runs.
    #[arg(long, value_name = "K/N")]
    pub partition: Option<Partition>,
    /// Output folder for bench.json and bench.md (default: runs/search-bench-<UTC time>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub quiet: bool,
}

#[derive(Subcommand, Debug, Clone)]
pub enum BenchCmd {
    /// Join the bench.json of several partitions into one table.
    Merge(BenchMergeArgs),
}

#[derive(Args, Debug, Clone)]
pub struct BenchMergeArgs {
    #[arg(required = true)]
    pub reports: Vec<PathBuf>,
    /// Output folder for the joined bench.json and bench.md (default: .).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `rig search`, `rig search merge`, `rig search bench [merge]`.
pub fn search(a: SearchArgs) -> anyhow::Result<ExitCode> {
    match a.cmd {
        Some(SearchCmd::Merge(m)) => report::merge(report::MergeRequest {
            reports: m.reports,
            json: m.json,
        }),
        Some(SearchCmd::Bench(b)) => match b.cmd {
            Some(BenchCmd::Merge(m)) => bench::merge(bench::MergeRequest {
                reports: m.reports,
                out: m.out,
            }),
            None => bench::cmd(bench::BenchRequest {
                dir: b.dir.expect("clap requires a folder"),
                runs: b.runs,
                budget: b.budget,
                strategies: b.strategies,
                only: b.only,
                jobs: b.jobs,
                partition: b.partition,
                out: b.out,
                quiet: b.quiet,
            }),
        },
        None => rig_tools::search::cmd(SearchRequest {
            scenario: a.scenario.expect("clap requires a scenario"),
            controller: a.controller,
            sets: a.sets,
            budget: a.budget,
            time: a.time,
            seed: a.seed,
            strategy: a.strategy,
            jobs: a.jobs,
            out: a.out,
            boundary: a.boundary,
            grid: a.grid,
            confirm: a.confirm,
            partition: a.partition,
            quiet: a.quiet,
            html: a.html,
        }),
    }
}
