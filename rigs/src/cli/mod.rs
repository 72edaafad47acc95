//! The `rig` subcommands. Each returns an exit code or an error; bad input
//! is a [`rig_run::error::BadInput`] (exit 2), everything else a failed run (exit 1).

use std::path::PathBuf;
use std::process::ExitCode;

mod bench;
mod compare;
mod fmu;
mod inspect;
mod inspect_assess;
mod paper;
mod remote;
mod replay;
mod search_cmd;
mod test_cmd;
mod view;

use clap::Args;
use controller_rt::ControllerKind;
use plant_rt::{DrivelineParams, SimplifiedModel};

use rig_run::error::bad;
use rig_run::pipeline::RunPlan;
use rig_run::spec::{self, Mode};

/// `--mode`: the run-mode names (listed by `--help`), parsed by [`Mode`]'s
/// one parser (`FromStr`); the run-mode type itself knows no clap.
pub fn mode_arg() -> impl clap::builder::TypedValueParser<Value = Mode> {
    use clap::builder::TypedValueParser as _;
    clap::builder::PossibleValuesParser::new(Mode::ALL.map(Mode::name))
        .map(|s| s.parse::<Mode>().expect("one of Mode::ALL's names"))
}

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Built-in scenario name or path to a scenario TOML file.
    pub scenario: String,
    /// Controller (default: the scenario's, else gain-scheduled).
    #[arg(long)]
    pub controller: Option<String>,
    #[arg(long, value_parser = crate::cli::mode_arg(), default_value = "realtime")]
    pub mode: Mode,
    /// Output folder of this run (default: runs/<scenario>-<controller>-<time>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a parameter: KEY=VALUE (repeatable), e.g. model.backlash=off, controller.gain=800.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Also write CSV files.
    #[arg(long)]
    pub csv: bool,
    /// Also write PNG figures (with vs without controller, paper layout).
    #[arg(long)]
    pub plots: bool,
    /// iceoryx2 instance id (namespace) of this rig (realtime/lockstep).
    #[arg(long)]
    pub instance: Option<String>,
    /// What to do when a process dies: "continue" (finish the run) or "halt".
    #[arg(long, default_value = "continue")]
    pub on_death: String,
    /// Fault injection: SIGKILL this process at this simulated time (e.g. controller@6.05).
    #[arg(long, value_name = "PROCESS@T_S")]
    pub kill: Option<String>,
    /// Restart a killed process after this many seconds (with --kill).
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    pub restart_after: Option<f64>,
    /// Suppress the progress bar and the human summary.
    #[arg(long)]
    pub quiet: bool,
    /// Do not spawn this process: an external one (a real ECU, a bench
    /// actuator) attaches over the bus (see connect.json, docs/bus.md).
    /// controller | actuator, repeatable.
    #[arg(long, value_name = "PROCESS", value_delimiter = ',')]
    pub external: Vec<String>,
    /// How long to wait for the external process's ports [s].
    #[arg(
        long,
        value_name = "S",
        default_value_t = 30.0,
        allow_negative_numbers = true
    )]
    pub connect_timeout: f64,
    /// Realtime: do not request the RT layout (SCHED_FIFO, mlockall) even
    /// where it is permitted (as `[timing] rt = "off"`).
    #[arg(long)]
    pub no_rt: bool,
    /// Also write the recording as ASAM MDF 4 (`trace.mf4`; see `rig export`).
    #[arg(long)]
    pub mdf4: bool,
    /// Serve the ECU's services on this address for an ECU on another host
    /// (`rig remote --connect` there; implies --external controller), e.g.
    /// tcp/10.0.0.1:7447. Never every interface.
    #[arg(long, value_name = "tcp/ADDR:PORT")]
    pub remote_listen: Option<String>,
    /// A zenoh config file (JSON5) for --remote-listen: TLS, authentication.
    #[arg(long, value_name = "FILE", requires = "remote_listen")]
    pub zenoh_config: Option<PathBuf>,
    /// How often, once a sensor sample is due, the realtime bridge looks for it [µs].
    #[arg(
        long,
        value_name = "US",
        default_value_t = 50,
        requires = "remote_listen"
    )]
    pub remote_poll_us: u64,
    /// Also stream the run to a Rerun viewer while trace.rrd is written:
    /// to the viewer or gRPC server at URL (rerun+http://HOST:PORT/proxy or
    /// HOST:PORT), or, without URL, to one the rig starts (native window,
    /// else the web viewer; its address is printed).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "")]
    pub live: Option<String>,
}

impl RunArgs {
    /// The run this command line asks for, as plain values.
    pub fn plan(&self) -> RunPlan {
        RunPlan {
            scenario: self.scenario.clone(),
            controller: self.controller.clone(),
            mode: self.mode,
            out: self.out.clone(),
            sets: self.sets.clone(),
            csv: self.csv,
            plots: self.plots,
            mdf4: self.mdf4,
            instance: self.instance.clone(),
            on_death: self.on_death.clone(),
            kill: self.kill.clone(),
            restart_after: self.restart_after,
            quiet: self.quiet,
            external: self.external.clone(),
            connect_timeout: self.connect_timeout,
            no_rt: self.no_rt,
            remote_listen: self.remote_listen.clone(),
            zenoh_config: self.zenoh_config.clone(),
            remote_poll_us: self.remote_poll_us,
            live: self.live.clone(),
        }
    }
}

#[derive(Args, Debug, Clone)]
pub struct CompareArgs {
    pub scenario: String,
    /// Comma-separated controllers (default: all).
    #[arg(long, value_delimiter = ',')]
    pub controllers: Vec<String>,
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, value_parser = crate::cli::mode_arg(), default_value = "inprocess")]
    pub mode: Mode,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    pub scenario: String,
    #[arg(long)]
    pub controller: String,
    /// KEY=FROM:TO:STEP, e.g. controller.gain=200:1200:100.
    #[arg(long)]
    pub param: String,
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, value_parser = crate::cli::mode_arg(), default_value = "inprocess")]
    pub mode: Mode,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

#[derive(Args, Debug, Clone)]
pub struct ModelArgs {
    #[arg(long, default_value_t = 2)]
    pub gear: u32,
    #[arg(long)]
    pub json: bool,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// Seconds per measurement.
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub seconds: f64,
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[arg(long)]
    pub rt_priority: Option<i32>,
    #[arg(long, default_value_t = 0)]
    pub spin_us: u64,
    /// CPU list for the loops, e.g. 1 or 0,1.
    #[arg(long, value_delimiter = ',')]
    pub cpu: Vec<usize>,
    /// Run everything under N busy threads of CPU load.
    #[arg(long, default_value_t = 0)]
    pub load: usize,
    /// Output folder for the rig runs of the bench.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override a key of the rig runs (e.g. a layout: `timing.controller.phase_us=0`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Also measure the network bridge's round trip to an ECU host (which
    /// runs `rig remote --connect … --echo`), served on this address.
    #[arg(long, value_name = "tcp/ADDR:PORT")]
    pub remote: Option<String>,
    /// How long to wait for the ECU host's echo to attach [s].
    #[arg(long, value_name = "S", default_value_t = 60.0, requires = "remote")]
    pub remote_timeout: f64,
    /// Only the bare loop, for `--seconds` (as cyclictest beside a
    /// workload): run beside a long `rig run`, it is that run's floor of the
    /// same hour. Writes `floor.json` to `--out` (or `--json`).
    #[arg(long, conflicts_with_all = ["remote", "load"])]
    pub floor_only: bool,
}

#[derive(Args, Debug, Clone)]
pub struct InspectArgs {
    pub trace: PathBuf,
    /// Compare with another recording, signal by signal.
    #[arg(long)]
    pub diff: Option<PathBuf>,
    /// Relative tolerance for --diff.
    #[arg(long, default_value_t = 0.0)]
    pub rel_tol: f64,
    /// Absolute tolerance for --diff.
    #[arg(long, default_value_t = 0.0)]
    pub abs_tol: f64,
    /// With --diff: OTHER is a baseline the trace may lead by this much
    /// (Simulink Test baseline criteria; with --lag-ms or --out: a tolerance
    /// comparison of every signal, not an exact diff).
    #[arg(long, value_name = "MS")]
    pub lead_ms: Option<f64>,
    /// With --diff: the trace may lag the baseline by this much.
    #[arg(long, value_name = "MS")]
    pub lag_ms: Option<f64>,
    /// With --diff: write the overlay recording (both runs and the
    /// tolerance band per signal) here, e.g. compare.rrd.
    #[arg(long, value_name = "PATH")]
    pub out: Option<PathBuf>,
    /// Judge the recording by a scenario file's signal assessments and
    /// baseline ([[expect.signal]], [expect.baseline]); exit 1 unless all pass.
    #[arg(long, value_name = "SCENARIO")]
    pub assess: Option<String>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug, Clone)]
pub struct ResolveArgs {
    pub scenario: String,
    #[arg(long)]
    pub controller: Option<String>,
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// `rig run`: the run pipeline ([`rig_run::pipeline::run`]); exit 1 unless
/// the run completed.
pub fn run(a: RunArgs) -> anyhow::Result<ExitCode> {
    let plan = a.plan();
    Ok(if rig_run::pipeline::run(&plan)? {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

pub fn model(a: ModelArgs) -> anyhow::Result<ExitCode> {
    let mut doc = DrivelineParams::default_value();
    for s in &a.sets {
        plant_rt::params::apply_override(&mut doc, s).map_err(|e| bad(format!("--set: {e}")))?;
    }
    let params = DrivelineParams::from_value(doc).map_err(|e| bad(format!("--set: {e}")))?;
    let m =
        SimplifiedModel::new(&params, a.gear).map_err(|e| bad(format!("--gear: {}", e.reason)))?;
    let r = m.report();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let te = &r.tf_engine;
        let tl = &r.tf_load;
        println!(
            "Simplified driveline (paper section 2.6), gear {} (n = {}), I_c = {:.3} kg·m²",
            r.gear, r.ratio, r.lumped_inertia_kg_m2
        );
        println!(
            "  eq. 37  y/T_f = ({:.6} s + {:.4}) / (s² + {:.4} s + {:.3})",
            te.num[0], te.num[1], te.den[1], te.den[2]
        );
        println!(
            "  eq. 38  y/T_t = ({:.6} s² + {:.6} s + {:.5}) / (s² + {:.4} s + {:.3})",
            tl.num[0], tl.num[1], tl.num[2], tl.den[1], tl.den[2]
        );
        println!(
            "  eq. 39  DC gain engine = {:.6} rad/s² per Nm",
            r.dc_gain_engine
        );
        println!(
            "  eq. 40  DC gain load   = {:.6} rad/s² per Nm",
            r.dc_gain_load
        );
        println!(
            "  eq. 41  θ̈_d = {:.4}·T_f {:+.4}·T_t  [rad/s²]",
            r.dc_gain_engine, r.dc_gain_load
        );
        println!(
            "  shuffle mode: {:.3} Hz damped ({:.3} Hz natural), damping ratio {:.3}",
            r.shuffle_freq_hz, r.shuffle_natural_freq_hz, r.shuffle_damping
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn list() -> anyhow::Result<ExitCode> {
    println!("Scenarios (built-in; or pass a path to a TOML file):");
    for (name, _) in spec::BUILTIN {
        let s = rig_run::expect::resolve(name, None, &[])?;
        println!("  {name:<16} {}", s.description);
    }
    println!("\nControllers (--controller):");
    for k in ControllerKind::ALL {
        println!("  {:<24} {}", k.name(), k.describe());
    }
    println!("\nNamed variants (deviations from the paper, each compared side by side with `rig compare`):");
    for v in controller_rt::VARIANTS {
        let sets = v
            .sets
            .iter()
            .map(|(k, val)| format!("{k}={val}"))
            .collect::<Vec<_>>()
            .join(", ");
        println!(
            "  {:<24} {} [{} + {sets}]",
            v.name,
            v.describe,
            v.kind.name()
        );
    }
    println!("\nRig additions (not in the paper; the default ECU has them, `controller.ecu = \"paper\"` removes all three):");
    for (name, keys, what) in controller_rt::RIG_ADDITIONS {
        println!("  {name:<24} {what} [{keys}]");
    }
    println!("\nPlant models ([plant] in a scenario, or --set plant.fmu=PATH):");
    println!(
        "  {:<24} the paper's section 2 driveline, Table 3 parameters (the default)",
        "built-in"
    );
    println!("  {:<24} an FMI 2.0 co-simulation FMU stepped one tick per fmi2DoStep; `rig fmu export` writes the built-in one as an FMU", "fmu = \"PATH\"");
    let names = |ports: &mut dyn Iterator<Item = (&'static str, bool)>| {
        ports
            .map(|(n, required)| {
                if required {
                    format!("{n} (required)")
                } else {
                    n.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    use plant_fmu::signals::{INPUTS, OUTPUTS};
    println!(
        "  FMU inputs  ([plant.fmu_map] keys): {}",
        names(&mut INPUTS.iter().map(|p| (p.name, p.required)))
    );
    println!(
        "  FMU outputs ([plant.fmu_map] keys): {}",
        names(&mut OUTPUTS.iter().map(|p| (p.name, p.required)))
    );
    println!("\nParameters (--set KEY=VALUE; driveline keys with or without the params. prefix):");
    // Every line indented by two spaces (blank lines of the defaults dropped).
    let indented = |text: &str| {
        text.lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| format!("  {l}"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    println!("{}", indented(plant_rt::params::DEFAULT_PARAMS_TOML));
    let c = toml::to_string(&controller_rt::ControllerParams::default())?;
    println!("\n  [controller]   # plus name = \"...\"\n{}", indented(&c));
    let act = toml::to_string(&actuator_model::ActuatorParams::default())?;
    println!("\n  [actuator]\n{}", indented(&act));
    println!(
        "\n  [links.<sensors_controller|controller_actuator|actuator_plant|controller_plant>]"
    );
    println!("  delay_ms, jitter_ms, jitter_dist (uniform|normal|exponential), drop_prob, stuck_from_s, offset, noise_std, seed");
    println!("\n  [timing]\n  rt_priority, cpus, placement (unpinned | \"quiet-cpu\": the loops on the CPU the device interrupts spare), mlockall, timer_slack_ns, spin_us, overrun (ignore | \"tolerate N\" | halt), grace_cycles");
    println!("\n  [trace]   # the rig's addition: what trace.rrd holds beside every signal");
    println!("  figure_copies = true   # the paper figures' own copies of their series (legends with just their curves); false: the panels plot the signal groups, the trace about half the size (the endurance scenario)");
    Ok(ExitCode::SUCCESS)
}

#[derive(Args, Debug, Clone)]
pub struct ExportArgs {
    /// A run folder (its trace.rrd, with run.json's parameters in the header) or any .rrd.
    pub input: PathBuf,
    /// Write ASAM MDF 4 (.mf4) for asammdf, CANape, INCA, MATLAB.
    #[arg(long)]
    pub mdf4: bool,
    /// Output file (default: RUN_DIR/trace.mf4, or the .rrd with .mf4).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `rig export RUN_DIR|TRACE.rrd --mdf4 [--out FILE]`.
pub fn export(a: ExportArgs) -> anyhow::Result<ExitCode> {
    if !a.mdf4 {
        return Err(bad("rig export: say which format: --mdf4"));
    }
    if !a.input.exists() {
        return Err(bad(format!(
            "{}: no such run folder or .rrd",
            a.input.display()
        )));
    }
    let out = a.out.clone().unwrap_or_else(|| {
        if a.input.is_dir() {
            a.input.join("trace.mf4")
        } else {
            a.input.with_extension("mf4")
        }
    });
    let groups = rig_run::export::mdf4::export_run(&a.input, &out)?;
    println!(
        "{}: {} channel groups ({})",
        out.display(),
        groups.len(),
        groups.join(", ")
    );
    Ok(ExitCode::SUCCESS)
}

pub fn resolve(a: ResolveArgs) -> anyhow::Result<ExitCode> {
    let spec = rig_run::expect::resolve(&a.scenario, a.controller.as_deref(), &a.sets)?;
    println!("{}", serde_json::to_string_pretty(&spec)?);
    Ok(ExitCode::SUCCESS)
}

pub use bench::bench;
pub use compare::{compare, parse_sweep, sweep};
pub use fmu::{fmu, FmuArgs};
pub use inspect::inspect;
pub use paper::{paper, PaperArgs};
pub use remote::{remote, RemoteArgs};
pub use replay::{replay, ReplayArgs};
pub use search_cmd::{search, SearchArgs};
pub use test_cmd::{test, TestArgs};
pub use view::{view, ViewArgs};

pub fn bench_pong(instance: &str, mode: &str) -> anyhow::Result<ExitCode> {
    let mode: rig_tools::bench::RoundTripMode =
        mode.parse().map_err(|e| bad(format!("--mode: {e}")))?;
    rig_tools::bench::pong_main(instance, mode)?;
    Ok(ExitCode::SUCCESS)
}
