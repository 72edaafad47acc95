//! `rig replay`'s flags.

use std::process::ExitCode;

use rig_run::replay_command::ReplayRequest;

/// `rig replay RUN_DIR [--out DIR] [--set controller.KEY=VALUE] [--profile]`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// The recorded run's folder (run.json, trace.rrd, summary.json).
    pub run_dir: std::path::PathBuf,
    /// Output folder (default: RUN_DIR/replay).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Change a controller parameter (controller.KEY=VALUE, repeatable) or
    /// replace the controller (controller=NAME, e.g. a built-in one instead
    /// of a recorded external ECU): a what-if on the recorded schedule, no
    /// longer bit-exact.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Also write the measured link ages as a `[links.*]` scenario section
    /// (OUT/links-profile.toml).
    #[arg(long)]
    pub profile: bool,
    #[arg(long)]
    pub quiet: bool,
}

/// `rig replay`.
pub fn replay(a: ReplayArgs) -> anyhow::Result<ExitCode> {
    rig_run::replay_command::cmd(ReplayRequest {
        run_dir: a.run_dir,
        out: a.out,
        sets: a.sets,
        profile: a.profile,
        quiet: a.quiet,
    })
}
