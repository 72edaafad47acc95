//! `rig paper`'s flags.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;

use rig_run::spec::Mode;
use rig_tools::paper::PaperRequest;

#[derive(Args, Debug, Clone)]
pub struct PaperArgs {
    /// Output folder (default: runs/paper-<scenario>-<UTC time>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Mode of the Table 4 runs: inprocess (default), lockstep or realtime
    /// (then also in-process, and the differences are shown).
    #[arg(long, value_parser = super::mode_arg(), default_value = "inprocess")]
    pub mode: Mode,
    /// Scenario (default: the paper's tip-in).
    #[arg(long, default_value = "tip-in")]
    pub scenario: String,
    /// Override a parameter of every run: KEY=VALUE (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// `rig paper`.
pub fn paper(a: PaperArgs) -> anyhow::Result<ExitCode> {
    rig_tools::paper::cmd(PaperRequest {
        out: a.out,
        mode: a.mode,
        scenario: a.scenario,
        sets: a.sets,
    })
}
