//! The `rig` subcommands. Each returns an exit code or an error; bad input
//! is a [`crate::error::BadInput`] (exit 2), everything else a failed run (exit 1).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use controller_rt::ControllerKind;
use plant_rt::{DrivelineParams, SimplifiedModel};

use crate::error::bad;
use crate::inprocess;
use crate::metrics::Analysis;
use crate::orchestrate::RunOptions;
use crate::spec::{self, Mode, RunSpec};
use crate::summary::{Outcome, Summary, TraceInfo};
use crate::trace::{write_rrd, RunTrace};
use crate::ui::timestamp;

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Built-in scenario name or path to a scenario TOML file.
    pub scenario: String,
    /// Controller (default: the scenario's, else gain-scheduled).
    #[arg(long)]
    pub controller: Option<String>,
    #[arg(long, value_enum, default_value = "realtime")]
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
}

impl RunArgs {
    /// The validated options of a realtime/lockstep run (bad input is
    /// rejected here, before anything runs, in every mode).
    pub fn options(&self) -> anyhow::Result<RunOptions> {
        RunOptions {
            mode: self.mode,
            instance: self.instance.clone(),
            on_death: self.on_death.parse()?,
            kill: self.kill.as_deref().map(str::parse).transpose()?,
            restart_after_s: self.restart_after,
            quiet: self.quiet,
            external: crate::external::parse(&self.external, self.connect_timeout)?,
            connect_timeout_s: self.connect_timeout,
        }
        .validated()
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
    #[arg(long, value_enum, default_value = "inprocess")]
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
    #[arg(long, value_enum, default_value = "inprocess")]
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

fn out_dir(out: &Option<PathBuf>, what: &str) -> anyhow::Result<PathBuf> {
    let dir = match out {
        Some(d) => d.clone(),
        None => PathBuf::from("runs").join(format!("{what}-{}", timestamp())),
    };
    std::fs::create_dir_all(&dir)
        .map_err(|e| bad(format!("--out {}: cannot create: {e}", dir.display())))?;
    Ok(dir)
}

/// One in-process run with its metrics and warnings.
pub fn run_inprocess(spec: &RunSpec) -> anyhow::Result<(RunTrace, Analysis)> {
    let trace = inprocess::run(spec, 1)?;
    let analysis = trace.analyse(spec);
    Ok((trace, analysis))
}

pub fn run(a: RunArgs) -> anyhow::Result<ExitCode> {
    let spec = RunSpec::resolve(&a.scenario, a.controller.as_deref(), &a.sets)?;
    let opts = a.options()?;
    let dir = out_dir(&a.out, &format!("{}-{}", spec.scenario, spec.controller))?;
    std::fs::write(dir.join("run.json"), serde_json::to_string_pretty(&spec)?)?;
    let started = Instant::now();
    let (summary, trace) = match a.mode {
        Mode::Inprocess => {
            let (trace, analysis) = run_inprocess(&spec)?;
            let mut s = Summary::new(&spec, "inprocess");
            s.metrics = analysis.metrics;
            s.warnings = analysis.warnings;
            let samples = write_rrd(
                &trace,
                &dir.join("trace.rrd"),
                &format!("{}-{}", spec.scenario, spec.controller),
            )?;
            s.trace = TraceInfo {
                path: "trace.rrd".into(),
                samples,
                dropped: 0,
                topics: Default::default(),
            };
            s.wall_s = started.elapsed().as_secs_f64();
            (s, Some(trace))
        }
        Mode::Realtime | Mode::Lockstep => {
            let outcome = crate::orchestrate::run(&spec, &dir, &opts)?;
            (outcome, None)
        }
    };
    summary.write(&dir.join("summary.json"))?;
    if a.csv || a.plots {
        let trace = match trace {
            Some(t) => t,
            None => crate::trace::trace_from_rrd(&dir.join("trace.rrd"))?,
        };
        if a.csv {
            crate::export::write_csv(&trace, &dir)?;
        }
        if a.plots {
            let mut baseline_spec = spec.clone();
            baseline_spec.controller = "none".into();
            let (baseline, _) = run_inprocess(&baseline_spec)?;
            let title = format!("{}: {} vs none", spec.scenario, spec.controller);
            let runs: Vec<(&str, &RunTrace)> =
                vec![("none", &baseline), (spec.controller.as_str(), &trace)];
            crate::export::plot_run(
                &dir.join("figure.png"),
                &title,
                &runs,
                &crate::export::PlotOptions::around_event(&trace, 1.0, 3.0),
            )?;
        }
    }
    if !a.quiet {
        print_human(&summary, &dir);
    }
    Ok(if summary.outcome == Outcome::Completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

fn fmt_opt(v: Option<f64>, prec: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.prec$}"))
}

fn print_human(s: &Summary, dir: &Path) {
    let m = &s.metrics;
    println!(
        "{} / {} / {}: {} in {:.2} s wall",
        s.scenario, s.controller, s.mode, s.outcome, s.wall_s
    );
    println!(
        "  accel: first p2p {} m/s², overshoot {} %, max jerk {} m/s³, shuffle {} Hz, settling {} s, delay {} s",
        fmt_opt(m.accel_p2p_first_mps2, 3), fmt_opt(m.accel_overshoot_pct, 1), fmt_opt(m.jerk_max_mps3, 1),
        fmt_opt(m.shuffle_freq_hz, 2), fmt_opt(m.settling_time_s, 2), fmt_opt(m.response_delay_s, 3)
    );
    println!(
        "  clutch wear: work {:.1} J, slip {:.2} rad, max slip {:.1} rad/s",
        m.clutch_work_j, m.clutch_slip_rad, m.max_slip_speed_rad_s
    );
    if let Some(t) = &s.timing {
        for (name, p) in [
            ("plant", &t.plant),
            ("actuator", &t.actuator),
            ("controller", &t.controller),
        ] {
            if let Some(p) = p {
                println!(
                    "  {name:<10} cycles {:>6}  misses {:>3} (max run {})  wake-late p99 {:>7.1} µs max {:>8.1} µs  exec p99 {:>6.1} µs",
                    p.cycles, p.deadline_misses, p.max_consecutive_misses, p.wake_late_us.p99, p.wake_late_us.max, p.exec_us.p99
                );
            }
        }
        if let Some(e) = &t.e2e_latency_us {
            println!(
                "  sensor→actuation latency p50 {:.1} µs  p99 {:.1} µs  max {:.1} µs",
                e.p50, e.p99, e.max
            );
        }
    }
    if let (Some(r), Some(l)) = (m.ecu_repeated_samples, m.ecu_late_samples) {
        println!(
            "  clutch: work active {} J / hand-back {} J, lock-up {} s after the event, final slip {} rad/s, engine flare {} rad/s; ECU samples repeated {r}, late {l}",
            fmt_opt(m.clutch_work_active_j, 1), fmt_opt(m.clutch_work_handback_j, 1), fmt_opt(m.lockup_time_s, 2),
            fmt_opt(m.final_slip_rad_s, 2), fmt_opt(m.engine_flare_rad_s, 1)
        );
    }
    if s.warnings.is_empty() {
        println!("  warnings: none");
    }
    for w in &s.warnings {
        println!("  WARNING {}: {}", w.kind, w.detail);
    }
    println!(
        "  trace: {} samples, {} dropped; faults: {}",
        s.trace.samples,
        s.trace.dropped,
        s.faults.len()
    );
    for (name, t) in s.trace.topics.iter().filter(|(_, t)| t.dropped > 0) {
        println!(
            "    {name}: sent {}, logged {}, dropped {}",
            t.sent, t.logged, t.dropped
        );
    }
    for f in &s.faults {
        println!("    t={:.3} s {} {} {}", f.t_s, f.process, f.kind, f.detail);
    }
    println!("  written to {}", dir.display());
}

fn controllers_for(list: &[String]) -> anyhow::Result<Vec<String>> {
    if list.is_empty() {
        return Ok(ControllerKind::ALL
            .iter()
            .map(|k| k.name())
            .chain(controller_rt::VARIANTS.iter().map(|v| v.name))
            .map(str::to_string)
            .collect());
    }
    for c in list {
        if controller_rt::resolve_controller(c).is_none() {
            return Err(bad(format!(
                "--controllers: unknown controller \"{c}\" (known: {})",
                spec::controller_names()
            )));
        }
    }
    Ok(list.to_vec())
}

/// Runs of several specs, in parallel over the cores for inprocess.
fn run_many(
    specs: &[RunSpec],
    mode: Mode,
    dir: &Path,
) -> anyhow::Result<Vec<(RunTrace, Analysis)>> {
    match mode {
        Mode::Inprocess => {
            let threads = std::thread::available_parallelism()
                .map_or(1, |n| n.get())
                .min(specs.len().max(1));
            let mut results: Vec<Option<anyhow::Result<(RunTrace, Analysis)>>> =
                (0..specs.len()).map(|_| None).collect();
            std::thread::scope(|scope| {
                let chunks: Vec<_> = results
                    .chunks_mut(specs.len().div_ceil(threads))
                    .enumerate()
                    .collect();
                let size = specs.len().div_ceil(threads);
                for (ci, chunk) in chunks {
                    scope.spawn(move || {
                        for (j, slot) in chunk.iter_mut().enumerate() {
                            *slot = Some(run_inprocess(&specs[ci * size + j]));
                        }
                    });
                }
            });
            results
                .into_iter()
                .map(|r| r.expect("every slot ran"))
                .collect()
        }
        Mode::Lockstep | Mode::Realtime => specs
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let sub = dir.join(format!("{:02}-{}", i, s.controller));
                std::fs::create_dir_all(&sub)?;
                let opts = RunOptions {
                    quiet: true,
                    ..RunOptions::new(mode)
                };
                let summary = crate::orchestrate::run(s, &sub, &opts)?;
                summary.write(&sub.join("summary.json"))?;
                let trace = crate::trace::trace_from_rrd(&sub.join("trace.rrd"))?;
                Ok((
                    trace,
                    Analysis {
                        metrics: summary.metrics,
                        warnings: summary.warnings,
                    },
                ))
            })
            .collect(),
    }
}

pub fn compare(a: CompareArgs) -> anyhow::Result<ExitCode> {
    let names = controllers_for(&a.controllers)?;
    let specs: Vec<RunSpec> = names
        .iter()
        .map(|c| RunSpec::resolve(&a.scenario, Some(c), &a.sets))
        .collect::<Result<_, _>>()?;
    let dir = out_dir(&a.out, &format!("compare-{}", specs[0].scenario))?;
    let results = run_many(&specs, a.mode, &dir)?;
    let rows: Vec<(String, &Analysis)> = names
        .iter()
        .cloned()
        .zip(results.iter().map(|r| &r.1))
        .collect();
    let claims = crate::claims::evaluate(&a.scenario, &a.sets, &rows)?;
    let mut table = crate::report::compare_markdown(&specs[0].scenario, a.mode.name(), &rows);
    table += &crate::report::claims_markdown(&claims);
    std::fs::write(dir.join("compare.md"), &table)?;
    let json = crate::report::compare_json(&specs[0].scenario, a.mode.name(), &rows, &claims);
    std::fs::write(
        dir.join("compare.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    let runs: Vec<(&str, &RunTrace)> = names
        .iter()
        .map(|s| s.as_str())
        .zip(results.iter().map(|r| &r.0))
        .collect();
    crate::export::plot_run(
        &dir.join("compare.png"),
        &format!("{}: controllers compared", specs[0].scenario),
        &runs,
        &crate::export::PlotOptions::around_event(&results[0].0, 1.0, 3.0),
    )?;
    print!("{table}");
    println!("written to {}", dir.display());
    Ok(ExitCode::SUCCESS)
}

/// Parse KEY=FROM:TO:STEP into the key and the values.
pub fn parse_sweep(param: &str) -> anyhow::Result<(String, Vec<f64>)> {
    let err = |why: &str| {
        bad(format!(
            "--param {param}: {why} (expected KEY=FROM:TO:STEP)"
        ))
    };
    let (key, range) = param.split_once('=').ok_or_else(|| err("missing '='"))?;
    let parts: Vec<&str> = range.split(':').collect();
    if parts.len() != 3 {
        return Err(err("need three numbers"));
    }
    let nums: Vec<f64> = parts
        .iter()
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| err("not a number"))?;
    let (from, to, step) = (nums[0], nums[1], nums[2]);
    if !(from.is_finite() && to.is_finite() && step.is_finite()) || step <= 0.0 || to < from {
        return Err(err("need FROM <= TO and STEP > 0"));
    }
    let n = ((to - from) / step + 1e-9).floor() as usize + 1;
    if n > 1000 {
        return Err(err("more than 1000 points"));
    }
    Ok((
        key.trim().to_string(),
        (0..n).map(|i| from + i as f64 * step).collect(),
    ))
}

pub fn sweep(a: SweepArgs) -> anyhow::Result<ExitCode> {
    let (key, values) = parse_sweep(&a.param)?;
    let specs: Vec<RunSpec> = values
        .iter()
        .map(|v| {
            let mut sets = a.sets.clone();
            sets.push(format!("{key}={v}"));
            RunSpec::resolve(&a.scenario, Some(&a.controller), &sets)
        })
        .collect::<Result<_, _>>()?;
    let dir = out_dir(
        &a.out,
        &format!("sweep-{}-{}", specs[0].scenario, a.controller),
    )?;
    let results = run_many(&specs, a.mode, &dir)?;
    let points: Vec<(f64, &crate::metrics::Metrics)> = values
        .iter()
        .copied()
        .zip(results.iter().map(|r| &r.1.metrics))
        .collect();
    let json = crate::report::sweep_json(
        &specs[0].scenario,
        &a.controller,
        &key,
        a.mode.name(),
        &points,
    );
    std::fs::write(
        dir.join("sweep.json"),
        serde_json::to_string_pretty(&json)? + "\n",
    )?;
    let md = crate::report::sweep_markdown(&specs[0].scenario, &a.controller, &key, &points);
    std::fs::write(dir.join("sweep.md"), &md)?;
    let plot: Vec<(f64, f64, f64)> = points
        .iter()
        .map(|(v, m)| (*v, m.accel_overshoot_pct.unwrap_or(0.0), m.clutch_work_j))
        .collect();
    crate::export::plot_sweep(
        &dir.join("sweep.png"),
        &format!("{} / {}: sweep of {key}", specs[0].scenario, a.controller),
        &key,
        &plot,
        ("first-peak overshoot [%]", "clutch friction work [J]"),
    )?;
    print!("{md}");
    println!("written to {}", dir.display());
    Ok(ExitCode::SUCCESS)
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
        let s = RunSpec::resolve(name, None, &[])?;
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
    println!("\nParameters (--set KEY=VALUE; driveline keys with or without the params. prefix):");
    println!(
        "{}",
        plant_rt::params::DEFAULT_PARAMS_TOML
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| format!("  {l}"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let c = toml::to_string(&controller_rt::ControllerParams::default())?;
    println!(
        "\n  [controller]   # plus name = \"...\"\n{}",
        c.lines()
            .map(|l| format!("  {l}"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let act = toml::to_string(&actuator_model::ActuatorParams::default())?;
    println!(
        "\n  [actuator]\n{}",
        act.lines()
            .map(|l| format!("  {l}"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    println!(
        "\n  [links.<sensors_controller|controller_actuator|actuator_plant|controller_plant>]"
    );
    println!("  delay_ms, jitter_ms, jitter_dist (uniform|normal|exponential), drop_prob, stuck_from_s, offset, noise_std, seed");
    println!("\n  [timing]\n  rt_priority, cpus, mlockall, timer_slack_ns, spin_us, overrun (ignore | \"tolerate N\" | halt), grace_cycles");
    Ok(ExitCode::SUCCESS)
}

pub fn resolve(a: ResolveArgs) -> anyhow::Result<ExitCode> {
    let spec = RunSpec::resolve(&a.scenario, a.controller.as_deref(), &a.sets)?;
    println!("{}", serde_json::to_string_pretty(&spec)?);
    Ok(ExitCode::SUCCESS)
}

pub fn inspect(a: InspectArgs) -> anyhow::Result<ExitCode> {
    crate::report::inspect(&a)
}

pub fn bench(a: BenchArgs) -> anyhow::Result<ExitCode> {
    crate::report::bench(&a)
}

pub fn bench_pong(instance: &str, mode: &str) -> anyhow::Result<ExitCode> {
    let mode: crate::bench::RoundTripMode =
        mode.parse().map_err(|e| bad(format!("--mode: {e}")))?;
    crate::bench::pong_main(instance, mode)?;
    Ok(ExitCode::SUCCESS)
}
