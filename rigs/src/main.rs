//! `rig`: the clutch-hil orchestrator. A thin binary: parse, dispatch, map
//! errors to exit codes (0 ok, 2 bad input, 1 a run that failed).

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rigs::cli;

#[derive(Parser)]
#[command(
    name = "rig",
    version,
    about = "clutch-hil: real-time HIL rig for driveline shunt and shuffle control by a dry clutch"
)]
struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run a scenario (default: the whole rig in realtime).
    Run(cli::RunArgs),
    /// Run several controllers on one scenario and tabulate them (paper Table 4, measured).
    Compare(cli::CompareArgs),
    /// Sweep one parameter (paper fig. 20).
    Sweep(cli::SweepArgs),
    /// The paper's section 4 reproduced: Table 4 side by side, figures, every claim with its metric, the studies.
    Paper(cli::PaperArgs),
    /// The simplified model of section 2.6: eq. 37-41 and the shuffle mode.
    Model(cli::ModelArgs),
    /// Timing benchmark: bare loop, iceoryx2 round trip, full rig realtime and lockstep.
    Bench(cli::BenchArgs),
    /// Inspect a recorded trace.rrd without a display.
    Inspect(cli::InspectArgs),
    /// Open a recording (run folder or .rrd) in the Rerun viewer: a window, or --web for a browser.
    View(cli::ViewArgs),
    /// Re-execute a recorded run deterministically from its consumption map.
    Replay(cli::ReplayArgs),
    /// The ECU host's side of a run whose rig is elsewhere (`rig run --remote-listen`): its bus here, bridged.
    Remote(cli::RemoteArgs),
    /// Export a recording (run folder or .rrd) for measurement tools: ASAM MDF 4.
    Export(cli::ExportArgs),
    /// FMI: export the driveline as a co-simulation FMU (an FMU as the plant: `[plant] fmu` in a scenario).
    Fmu(cli::FmuArgs),
    /// List scenarios, controllers and parameters.
    List,
    /// Print the resolved run spec (JSON) the processes read with --spec.
    Resolve(cli::ResolveArgs),
    /// Run the scenarios that have expectations ([expect]) as a test suite; `rig test merge` joins reports.
    Test(cli::TestArgs),
    /// Falsify a scenario's [expect] over link faults and parameters, shrink the failure, keep it as a regression case; --boundary: the tolerance boundary.
    Search(cli::SearchArgs),
    #[command(name = "__bench-pong", hide = true)]
    BenchPong {
        #[arg(long)]
        instance: String,
        #[arg(long)]
        mode: String,
    },
}

fn main() -> ExitCode {
    // Like any Unix filter: `rig inspect … | head` ends quietly on a closed pipe.
    // SAFETY: called first in main, before any thread exists; SIG_DFL
    // installs no handler of ours.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let args = match Args::try_parse() {
        Ok(a) => a,
        // --help, --version, and the help shown for a bare `rig`.
        Err(e)
            if !e.use_stderr()
                || e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand =>
        {
            e.exit()
        }
        Err(e) => {
            // Bad flags: one line, exit 2 (clap's own message spans several).
            eprintln!("{}", one_line_clap_error(&e.render().to_string()));
            return ExitCode::from(2);
        }
    };
    let result = match args.cmd {
        Cmd::Run(a) => cli::run(a),
        Cmd::Compare(a) => cli::compare(a),
        Cmd::Sweep(a) => cli::sweep(a),
        Cmd::Paper(a) => cli::paper(a),
        Cmd::Model(a) => cli::model(a),
        Cmd::Bench(a) => cli::bench(a),
        Cmd::Inspect(a) => cli::inspect(a),
        Cmd::View(a) => cli::view(a),
        Cmd::Replay(a) => cli::replay(a),
        Cmd::Remote(a) => cli::remote(a),
        Cmd::Export(a) => cli::export(a),
        Cmd::Fmu(a) => cli::fmu(a),
        Cmd::List => cli::list(),
        Cmd::Resolve(a) => cli::resolve(a),
        Cmd::Test(a) => cli::test(a),
        Cmd::Search(a) => cli::search(a),
        Cmd::BenchPong { instance, mode } => cli::bench_pong(&instance, &mode),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", rig_run::error::one_line_error(&e));
            rig_run::error::exit_code_for(&e)
        }
    }
}

/// clap's multi-line error as one line, without its usage and help hints.
fn one_line_clap_error(text: &str) -> String {
    let kept: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| {
            !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information")
        })
        .collect();
    plant_rt::params::one_line(&kept.join(" "))
}
