//! `viewer`: the clutch-hil logger process. Subscribes to every topic of one
//! rig instance and writes `trace.rrd`; see [`viewer::process`].
//!
//! ```text
//! viewer --instance ID --session N --out PATH/trace.rrd --mode realtime|lockstep
//!        [--status PATH/viewer.json] [--recording-id ID] [--idle-timeout-s 5]
//!        [--live rerun+http://HOST:PORT/proxy] [--no-footer]
//! ```
//!
//! Prints nothing on success. Exit codes: 0 the run ended and the trace was
//! finished (stop, SIGINT/SIGTERM, idle, orphaned); 1 the bus or the trace
//! file could not be opened, or writing failed (one line on stderr); 2 bad
//! flags.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::builder::TypedValueParser as _;
use clap::Parser;
use viewer::process::{self, Mode, Options};

/// Logs every signal of a clutch-hil rig instance to a Rerun .rrd file.
#[derive(Debug, Parser)]
#[command(name = "viewer", version)]
struct Cli {
    /// Rig instance id (iceoryx2 namespace): 1..=32 of [A-Za-z0-9_-].
    #[arg(long)]
    instance: String,
    /// Session id; messages of other sessions are rejected and counted.
    #[arg(long)]
    session: u64,
    /// The .rrd file to write (truncated; its folder is created).
    #[arg(long)]
    out: PathBuf,
    /// Rig mode; lockstep enables the flow control so nothing is lost.
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(Mode::PROCESS.map(Mode::name))
        .map(|s| s.parse::<Mode>().expect("one of Mode::PROCESS's names")))]
    mode: Mode,
    /// Write the end-of-run status JSON here (samples, drops, rejects).
    #[arg(long)]
    status: Option<PathBuf>,
    /// Rerun recording id (default: the session id).
    #[arg(long)]
    recording_id: Option<String>,
    /// Rerun recording name, e.g. "tip-in / gain-scheduled / realtime / 20261215-041500".
    #[arg(long)]
    recording_name: Option<String>,
    /// End the run when no data arrived for this long after data had started [s].
    #[arg(long, default_value_t = 5.0, value_parser = positive_seconds)]
    idle_timeout_s: f64,
    /// Plant ticks per ECU step (`controller.period_ms` / tick).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=100))]
    controller_every_ticks: u64,
    /// Also stream the trace live to this Rerun viewer (rerun+http://HOST:PORT/proxy or HOST:PORT).
    #[arg(long, value_parser = live_url)]
    live: Option<String>,
    /// Write the trace without Rerun's footer (its chunk manifest grows in
    /// memory for the whole run; `rig` passes this for runs over 10 minutes).
    #[arg(long)]
    no_footer: bool,
    /// Leave out the paper figures' copies of their series (`[trace]
    /// figure_copies = false`): the figure panels plot the signal groups.
    #[arg(long)]
    no_figure_copies: bool,
}

fn live_url(s: &str) -> Result<String, String> {
    viewer::live::parse_url(s).map(|_| s.to_owned())
}

fn positive_seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("\"{s}\" is not a number"))?;
    if v.is_finite() && v > 0.0 && v < 1e9 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number of seconds"))
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse(); // bad flags: clap prints the error, exit code 2
    if let Err(e) = hil_bus::services::validate_instance_id(&cli.instance) {
        eprintln!("viewer: --instance: {e}");
        return ExitCode::from(2);
    }
    let mut opts = Options::new(cli.instance, cli.session, cli.out, cli.mode);
    opts.status = cli.status;
    opts.recording_id = cli.recording_id;
    opts.recording_name = cli.recording_name;
    opts.idle_timeout = Duration::from_secs_f64(cli.idle_timeout_s);
    opts.controller_every_ticks = cli.controller_every_ticks;
    opts.live = cli.live;
    opts.footer = !cli.no_footer;
    opts.figure_copies = !cli.no_figure_copies;
    match process::run(&opts) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("viewer: {e:#}");
            ExitCode::from(1)
        }
    }
}
